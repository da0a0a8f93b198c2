"""report.html: the page's content from bench, sweep and suite results, its escaping, its
robustness to missing and non-finite values, its determinism, and (where Debian's Chromium is
installed) the page as a real browser renders it and sorts it."""

from __future__ import annotations

import json
import math
import struct
from html.parser import HTMLParser
from pathlib import Path

import pytest
from roverslam.datasets.errors import ConfigError, DatasetError

from roverslam.report import CHROMIUM as CHROMIUM_PATH
from roverslam.report import (
    column_order,
    fmt,
    render_report,
    run_chromium,
    write_report,
)

CHROMIUM = Path(CHROMIUM_PATH)
EVIL = "<script>alert('x')</script>"
NAN = float("nan")


def _variant(se2: float, origin: float, **extra) -> dict:
    """One variant's metrics.json entry, in bench's shape (roverslam/bench/scoring.py ``score``)."""
    return {
        "observations": "extracted",
        "runtime_s": 0.25,
        "n_steps": 49,
        "final_error_m": 8.4,
        "final_error_origin_m": origin,
        "ate_rmse_m": 8.5,
        "ate_origin_rmse_m": origin * 0.8,
        "ate_se2_rmse_m": se2,
        "drift_t_pct_10m": 0.8,
        "drift_t_pct": 0.7,
        "drift_r_deg_per_m": 0.03,
        "error_vs_distance": {"distance_m": [0.0, 10.0], "error_m": [0.1, 0.2]},
        "nees_mean": None,
        "notes": {"gate": 9.21, "why": "a note"},
        "association": "jcbb",
        **extra,
    }


def bench_metrics(out: Path | None = None) -> dict:
    """A bench metrics.json: four variants (one with a NaN ranking metric), a skipped one."""
    m = {
        "dataset": {"frames": 49, "scenario": "ci", "has_truth": True, "n_rocks": 40},
        "options": {"setting": "full chain (extracted observations)", "seed": 0},
        "variants": {
            "dr": _variant(0.197, 3.36, nees_mean=1.2),
            "ekf-jcbb": _variant(0.104, 1.18),
            "isam2-jcbb": _variant(0.0628, 0.0729),
            "broken": _variant(NAN, math.inf),
        },
        "skipped": {"kiss-icp": "the dataset has no scans"},
        "ratios": {"reference": "ekf-jcbb", "dr_over_ekf_final_error": 0.757},
        "files": {"poses": {"dr": {"tum": "poses/dr_tum.txt"}}, "consistency": "c.json"},
    }
    if out is not None:
        m["files"]["fig5"] = str(_png(out / "fig5_dead_reckoning.png"))
    return m


RANKED = ["isam2-jcbb", "ekf-jcbb", "dr", "broken"]  # by ate_se2_rmse_m, NaN last


def _png(path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1, 2], [0.0, 0.4, 0.3])
    fig.savefig(path, dpi=60)
    plt.close(fig)
    return path


class _Dom(HTMLParser):
    """The tables of a page: per table id its header cells' titles/text, its body rows'
    ``data-variant``, its attributes; and every element's attributes by tag."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, dict] = {}
        self.attrs: list[tuple[str, dict]] = []
        self._table: dict | None = None
        self._in_head = False
        self._th: list[str] | None = None

    def handle_starttag(self, tag: str, attrs: list) -> None:
        a = dict(attrs)
        self.attrs.append((tag, a))
        if tag == "table" and "sortable" in (a.get("class") or ""):
            self._table = {"attrs": a, "head": [], "types": [], "rows": []}
            self.tables[a.get("id", "")] = self._table
        elif self._table is not None:
            if tag == "thead":
                self._in_head = True
            elif tag == "th" and self._in_head:
                self._table["types"].append(a.get("data-type"))
                self._th = [a.get("title") or ""]
            elif tag == "tr" and not self._in_head and "data-variant" in a:
                self._table["rows"].append(a["data-variant"])

    def handle_data(self, data: str) -> None:
        if self._th is not None and not self._th[0]:
            self._th.append(data)

    def handle_endtag(self, tag: str) -> None:
        if tag == "th" and self._th is not None and self._table is not None:
            self._table["head"].append(self._th[0] or "".join(self._th[1:]))
            self._th = None
        elif tag == "thead":
            self._in_head = False
        elif tag == "table":
            self._table = None


def dom(text: str) -> _Dom:
    d = _Dom()
    d.feed(text)
    return d


# -- pure Python ----------------------------------------------------------------------------


def test_every_public_name_is_importable_from_the_package() -> None:
    # the writer, the sections and the assets live in their own modules under roverslam/report/
    import roverslam.report as report

    assert {"write_report", "render_report", "fmt", "column_order", "KINDS"} <= set(report.__all__)
    for name in report.__all__:
        assert getattr(report, name) is not None, name
    assert report.render_report.__module__ == "roverslam.report.page"


def test_a_script_in_a_variant_name_note_or_reason_is_escaped(tmp_path: Path) -> None:
    m = bench_metrics()
    m["variants"][EVIL] = _variant(0.5, 0.5, notes={EVIL: EVIL, "nested": {"x": EVIL}})
    m["skipped"][EVIL] = EVIL
    m["options"]["setting"] = EVIL
    page = render_report(m, title=EVIL, kind="bench")
    assert "<script>alert" not in page and "</script>alert" not in page
    assert page.count("<script>") == 1  # the page's own sorting script, and only it
    assert html_escaped(EVIL) in page
    assert dom(page).tables["table-1"]["rows"].count(EVIL) == 1  # the row is there, as text


def html_escaped(s: str) -> str:
    import html

    return html.escape(s, quote=True)


def test_the_leaderboard_ranks_by_se2_ate_and_every_header_sorts() -> None:
    page = render_report(bench_metrics(), title="t")
    board = dom(page).tables["table-1"]
    assert board["rows"] == RANKED  # ascending, the NaN row last
    # rank, name, then the ranking metric, the origin-aligned errors, the segment drift
    assert board["head"][:7] == [
        "rank",
        "variant",
        "ate_se2_rmse_m",
        "final_error_origin_m",
        "ate_origin_rmse_m",
        "drift_t_pct",
        "drift_r_deg_per_m",
    ]
    assert all(t in ("num", "text") for t in board["types"])  # every header is a sort key
    assert board["types"][board["head"].index("association")] == "text"
    assert "error_vs_distance" not in board["head"] and "notes" not in board["head"]
    assert 'data-v="0.0628"' in page and ">0.0628<" in page
    assert ">NaN<" in page and ">∞<" in page and ">–<" in page  # nan, inf, None shown as such


def test_numbers_have_four_significant_figures() -> None:
    assert fmt(0.123456) == "0.1235"
    assert fmt(3.14159e-5) == "3.142e-05"
    assert fmt(12345.678) == "1.235e+04"
    assert fmt(49) == "49" and fmt(True) == "true" and fmt(None) == "–"
    assert fmt(NAN) == "NaN" and fmt(-math.inf) == "−∞"


def test_column_order_puts_the_ranking_metric_first() -> None:
    keys = ["runtime_s", "drift_t_pct_10m", "ate_origin_rmse_m", "drift_t_pct", "ate_se2_rmse_m"]
    assert column_order(keys) == [
        "ate_se2_rmse_m",
        "ate_origin_rmse_m",
        "drift_t_pct",
        "runtime_s",
        "drift_t_pct_10m",
    ]


@pytest.mark.parametrize(
    "metrics",
    [
        {},
        {"variants": {}},
        {"variants": None, "skipped": 3, "options": None},
        {"variants": {"a": None, "b": {"ate_se2_rmse_m": None, "notes": None}}},
        {"variants": {"a": {"x": [1, {"y": NAN}], "notes": "text"}}, "extra": {"k": object()}},
        {"variants": {"a": {"notes": {"deep": {"deeper": {"deepest": {(1, 2): 3}}}}}}},
        {"table": {"a": {"ate_se2_rmse_m": {"median": None, "n": 0}}}, "pairs": [{"a": "x"}]},
        [],  # not even a dict
    ],
)
def test_missing_keys_none_and_extra_keys_are_tolerated(metrics, tmp_path: Path) -> None:
    path = write_report(tmp_path, metrics, title="robust", kind="bench")
    assert path.read_text().endswith("</html>\n")


def test_the_same_input_gives_the_same_bytes(tmp_path: Path) -> None:
    m = bench_metrics(tmp_path)
    first = write_report(tmp_path, m, title="t").read_bytes()
    second = write_report(tmp_path, json.loads(json.dumps(m)), title="t").read_bytes()
    assert first == second
    stamped = write_report(tmp_path, m, title="t", stamp="2024-05-01 12:00 UTC").read_bytes()
    assert stamped != first and b"2024-05-01 12:00 UTC" in stamped


def test_figures_are_embedded_and_never_read_outside_the_folder(tmp_path: Path) -> None:
    out = tmp_path / "run"
    m = bench_metrics(out)
    outside = _png(tmp_path / "secret.png")
    (out / "link.png").symlink_to(outside)  # a symlink out of the folder: not followed
    m["files"]["link"] = str(out / "link.png")
    m["files"]["gone"] = str(out / "gone.png")
    extra = _png(tmp_path / "elsewhere" / "passed.png")
    page = write_report(out, m, title="t", figures={"passed": extra}).read_text()
    assert page.count('src="data:image/png;base64,') == 2  # fig5 and the passed one
    assert "fig5_dead_reckoning.png" in page and "passed.png" in page
    assert "secret.png" not in page
    assert str(out / "link.png") in page and str(out / "gone.png") in page  # listed as missing
    with pytest.raises(DatasetError, match="not a readable PNG"):
        write_report(out, m, title="t", figures={"bad": tmp_path / "nothing.png"})


def test_a_sweep_summary_shows_medians_and_every_statistic() -> None:
    stats = {"mean": 0.2, "median": 0.19, "std": 0.05, "min": 0.1, "max": 0.4, "n": 10}
    table = {
        "dr": {"ate_se2_rmse_m": stats, "runtime_s": stats},
        "ekf-jcbb": {"ate_se2_rmse_m": stats | {"median": 0.09}, "runtime_s": stats},
    }
    summary = {"root_seed": 3, "runs": [0, 10], "setting": "full chain", "table": table}
    page = render_report(summary, title="sweep", kind="sweep")
    tables = dom(page).tables
    assert tables["table-1"]["rows"] == ["ekf-jcbb", "dr"]  # ranked by the median
    assert "median over 10 runs" in page
    assert tables["table-2"]["head"][:3] == ["variant", "metric", "median"]
    assert tables["table-2"]["rows"] == ["dr", "ekf-jcbb"]  # the ranking metric of each


def test_a_suite_summary_shows_iqr_bootstrap_interval_and_pairs() -> None:
    st = {"median": 0.19, "iqr": 0.04, "ci95": [0.15, 0.23], "n": 10}
    suite = {
        "name": "paper",
        "entries": {  # as roverslam/suite/run.py writes suite.json
            "paper": {
                "scenario": "paper-scenario",
                "stats": {"dr": {"ate_se2_rmse_m": st}, "ekf": {"ate_se2_rmse_m": st}},
            },
            "dense": {"dr": {"ate_se2_rmse_m": st}},
        },
        "pairs": [
            {"a": "ekf", "b": "dr", "metric": "ate_se2_rmse_m", "wins_a": 9, "wins_b": 1,
             "p_value": 0.0039}
        ],
    }  # fmt: skip
    page = render_report(suite, title="suite", kind="suite")
    assert "Statistics: paper<" in page and "Statistics: dense<" in page
    assert "About paper" in page and "paper-scenario" in page  # the entry's other fields
    assert "0.15 – 0.23" in page and ">IQR<" in page and ">95 % CI<" in page
    assert "Pairwise comparisons" in page and ">0.0039<" in page


def test_a_suite_of_listed_entries_is_found_at_any_depth() -> None:
    st = {"median": 0.19, "iqr": 0.04, "ci95": [0.15, 0.23], "n": 3}
    suite = {
        "name": "lidars",
        "variants": ["dr", "ekf"],  # a sweep's or suite's list of names: shown under "Run"
        "entries": [
            {"name": "vlp16", "variants": {"dr": {"ate_se2_rmse_m": st}}, "pairs": [{"a": 1}]},
            {"name": "os1-128", "variants": {"ekf": {"ate_se2_rmse_m": st}}},
        ],
    }
    page = render_report(suite, title="suite", kind="suite")
    assert "Statistics: vlp16<" in page and "Statistics: os1-128<" in page
    assert "<h3>vlp16</h3>" in page  # its pairs
    run = page[page.index('<section id="run">') :]
    assert "[dr, ekf]" in run and "vlp16" not in run  # the entries are not shown twice


def test_only_a_page_roverslam_wrote_is_replaced(tmp_path: Path) -> None:
    (tmp_path / "report.html").write_text("<html>a user's own page</html>")
    with pytest.raises(DatasetError, match="not written by roverslam"):
        write_report(tmp_path, {}, title="t")
    assert (tmp_path / "report.html").read_text() == "<html>a user's own page</html>"
    other = tmp_path / "other"
    other.mkdir()
    (other / "report.html").symlink_to(tmp_path / "report.html")
    with pytest.raises(DatasetError, match="symlink"):
        write_report(other, {}, title="t")
    with pytest.raises(ConfigError, match="kind"):
        write_report(tmp_path / "new", {}, title="t", kind="html")
    write_report(tmp_path / "new", {}, title="t")
    write_report(tmp_path / "new", {"variants": {"a": {}}}, title="t")  # its own: replaced
    assert not [p for p in (tmp_path / "new").iterdir() if p.name != "report.html"]


# -- Debian's headless Chromium -------------------------------------------------------------

needs_chromium = pytest.mark.skipif(
    not CHROMIUM.exists(),
    reason="no /usr/bin/chromium: install Debian's browser with `sudo apt-get install -y "
    "chromium` to run the rendered-page test",
)
# appended to a copy of the page: records any script error, then clicks the ranking metric's
# header twice and the name header once, writing each resulting row order onto <html>
CLICKS = """<script>
document.documentElement.setAttribute('data-js-error', window.__err || '');
(function(){var t=document.getElementById('table-1'),h=t.tHead.rows[0].cells;
function order(){return Array.prototype.map.call(t.tBodies[0].rows,
  function(r){return r.getAttribute('data-variant');});}
var out={};h[2].click();out.asc=order();h[2].click();out.desc=order();
h[1].click();out.name=order();
document.documentElement.setAttribute('data-orders', JSON.stringify(out));})();
</script>"""
TRAP = "<script>window.addEventListener('error',function(e){window.__err=e.message;});</script>"


def chromium(url: str, *extra: str, timeout_s: float = 60.0) -> tuple[str, float]:
    """Run headless Chromium on ``url`` with a fresh profile: (stdout, wall time [s])."""
    res, wall = run_chromium(url, *extra, timeout_s=timeout_s)
    assert res.returncode == 0, res.stderr[-2000:]
    return res.stdout, wall


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR", path
    return struct.unpack(">II", data[16:24])


@pytest.mark.slow
@needs_chromium
def test_the_rendered_page_has_every_row_and_sorts(tmp_path: Path) -> None:
    out = tmp_path / "run"
    page = write_report(out, bench_metrics(out), title="bench", kind="bench")
    rendered, wall = chromium(page.as_uri(), "--dump-dom")
    print(f"report.html ({page.stat().st_size / 1e3:.0f} kB) loaded in {wall:.2f} s")
    d = dom(rendered)
    assert d.tables, "no sortable table in the rendered DOM"
    assert all(t["attrs"].get("data-ready") == "1" for t in d.tables.values())
    assert d.tables["table-1"]["rows"] == RANKED
    assert [tag for tag, a in d.attrs if tag == "img" and a["src"].startswith("data:")] == ["img"]

    # the sort, clicked in the browser: ascending, descending (NaN last both ways), by name
    text = (
        page.read_text().replace("<head>", "<head>" + TRAP).replace("</body>", CLICKS + "</body>")
    )
    clicked = tmp_path / "clicked.html"
    clicked.write_text(text)
    rendered, _ = chromium(clicked.as_uri(), "--dump-dom")
    html_attrs = next(a for tag, a in dom(rendered).attrs if tag == "html")
    assert html_attrs.get("data-js-error") == ""
    orders = json.loads(html_attrs["data-orders"])
    assert orders["asc"] == RANKED
    assert orders["desc"] == ["dr", "ekf-jcbb", "isam2-jcbb", "broken"]
    assert orders["name"] == sorted(RANKED)

    shot = tmp_path / "shot.png"
    chromium(page.as_uri(), f"--screenshot={shot}", "--window-size=1280,2000")
    assert shot.stat().st_size > 10_000 and png_size(shot) == (1280, 2000)
