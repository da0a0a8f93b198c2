"""The closed loop's Monte Carlo: 2 settings x 2 seeds of the tiny scenario through the
process pool, the table's counts and Wilson bounds, resume (nothing reruns; a run killed
before its metrics.json reruns alone, to the same bits in this process), bad --vary values
and foreign files exit 2 naming them, with nothing run or written."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import yaml
from roverslam.datasets.config import Scenario
from roverslam.datasets.errors import ConfigError
from roverslam.slam.statistics import wilson_interval
from typer.testing import CliRunner

from roverslam.cli import app
from roverslam.navigate_sweep import (
    make_settings,
    navigate_sweep,
    parse_vary,
    run_entries,
    short_names,
    summarise,
    summary_csv,
)
from tests.roverslam.conftest import tiny_scenario

runner = CliRunner()
# the tiny mission takes about 3000 s: stopped at 1000 s it fails, at 20000 s it arrives
VARY = ["--vary", "dynamics.max_time_s=1000,20000"]
SLUGS = ("max_time_s=1000", "max_time_s=20000")


@pytest.fixture(scope="module")
def tiny_yaml(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("scenario") / "tiny.yaml"
    path.write_text(yaml.safe_dump(tiny_scenario("tiny", seed=3)))
    return path


@pytest.fixture(scope="module")
def swept(tiny_yaml: Path, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "out"
    args = ["navigate-sweep", str(tiny_yaml), "--out", str(out), "--seeds", "2", *VARY]
    res = runner.invoke(app, [*args, "--workers", "2"])  # through the process pool
    assert res.exit_code == 0, res.output
    return args, out, res.stdout, json.loads((out / "summary.json").read_text())


def test_the_table_counts_and_wilson_bounds(swept) -> None:
    _, out, printed, summary = swept
    rows = {r["slug"]: r for r in summary["settings"]}
    assert list(rows) == list(SLUGS) and summary["ran"] == 4 and summary["skipped"] == 0
    stopped, arrived = rows[SLUGS[0]], rows[SLUGS[1]]
    assert (stopped["runs"], stopped["successes"], arrived["successes"]) == (2, 0, 2)
    assert (stopped["wilson95_lo"], stopped["wilson95_hi"]) == wilson_interval(0, 2)
    assert (arrived["wilson95_lo"], arrived["wilson95_hi"]) == wilson_interval(2, 2)
    assert arrived["success_rate"] == 1.0 and arrived["spl_mean"] > 0.9
    assert stopped["arrival_error_median_m"] > 1.0 > arrived["arrival_error_median_m"]
    lines = printed.splitlines()
    assert all(len(line) <= 100 for line in lines[:-1])  # the table; then where it wrote
    table = [line.split() for line in lines if line.split()[:1] in (["1000"], ["20000"])]
    assert table[0][1:5] == ["2", "0", "0", "0.00-0.66"]  # runs, successes, rate, interval
    assert table[1][1:5] == ["2", "2", "1", "0.34-1.00"]
    assert lines[-1].startswith(f"wrote {out.resolve()}: summary.json, summary.csv")
    csv_rows = (out / "summary.csv").read_text().splitlines()
    assert csv_rows[0].startswith("setting,dynamics.max_time_s,runs,successes,success_rate")
    assert csv_rows[1].startswith("max_time_s=1000,1000,2,0,0.0,0.0,")
    for slug in SLUGS:
        for i in range(2):
            m = json.loads((out / slug / f"seed-{i:04d}" / "metrics.json").read_text())
            assert m["seed"] == summary["seeds"][f"seed-{i:04d}"]  # the same seeds everywhere


def test_resume_runs_nothing_then_only_the_killed_run_to_the_same_bits(swept) -> None:
    args, out, _, first = swept
    again = runner.invoke(app, [*args, "--json"])
    assert again.exit_code == 0, again.output
    resumed = json.loads(again.stdout)
    assert (resumed["ran"], resumed["skipped"]) == (0, 4)
    assert resumed["settings"] == first["settings"]
    # a run killed before it wrote metrics.json (written last), mid-write of it
    killed = out / SLUGS[1] / "seed-0001"
    (killed / "metrics.json").unlink()
    (killed / ".metrics.json.999-0.tmp").write_text("{")
    others = [out / s / f"seed-{i:04d}" / "metrics.json" for s in SLUGS for i in range(2)]
    stamps = {p: p.stat().st_mtime_ns for p in others if p.exists()}
    settings = make_settings(Scenario.model_validate(tiny_scenario("tiny", seed=3)),
                             parse_vary([VARY[1]]))  # fmt: skip
    rerun = navigate_sweep(settings, range(2), out)  # in this process, not the pool
    assert (rerun["ran"], rerun["skipped"]) == (1, 3)
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    assert rerun["settings"] == first["settings"]  # the pool's bits, run here again


@pytest.mark.parametrize(
    ("vary", "named"),
    [
        ("site.rocks.abundanc_k=0.1", "site.rocks.abundanc_k: unknown field"),
        ("site.slope_deg=0,70", "site.slope_deg: Input should be less than 60"),
        ("site.slope_deg=0,steep", "site.slope_deg: Input should be a valid number"),
        ("site.slope_deg=0,,10", "--vary site.slope_deg: '' is not a value"),
        ("site.slope_deg=5,5.0", "--vary site.slope_deg: 5.0 given twice"),
        ("site.rocks.abundance_k=0.1,0.2", "--vary site.rocks.abundance_k: without effect"),
        ("seed=1,2", "--vary seed: not varied here"),
        ("site.slope_deg", "expected FIELD=V1,V2"),
    ],
)
def test_a_bad_vary_exits_2_naming_the_field(
    tiny_yaml: Path, tmp_path: Path, vary: str, named: str
) -> None:
    out = tmp_path / "out"
    args = ["navigate-sweep", str(tiny_yaml), "--out", str(out), "--seeds", "1", "--vary", vary]
    res = runner.invoke(app, args)
    assert res.exit_code == 2, res.output
    assert named in res.output and "Traceback" not in res.output
    assert not out.exists()


def test_foreign_files_and_other_runs_are_refused_before_any_run(swept, tmp_path: Path) -> None:
    args, out, _, _ = swept
    other = runner.invoke(app, [*args, "--pose", "dr"])
    assert other.exit_code == 2 and "another setting" in other.output
    mine = tmp_path / "mine"
    (mine / SLUGS[0] / "seed-0000").mkdir(parents=True)
    (mine / SLUGS[0] / "seed-0000" / "notes.txt").write_text("not roverslam's")
    (mine / "summary.json").write_text("{}")
    for refused in ("summary.json", "seed-0000"):
        res = runner.invoke(app, [*args[:3], str(mine), *args[4:]])
        assert res.exit_code == 2 and refused in res.output and "Traceback" not in res.output
        assert not (mine / SLUGS[1]).exists()  # nothing ran
        (mine / "summary.json").unlink(missing_ok=True)
    assert (mine / SLUGS[0] / "seed-0000" / "notes.txt").read_text() == "not roverslam's"


def test_settings_are_the_product_with_short_unique_names() -> None:
    base = Scenario.model_validate(tiny_scenario("tiny", seed=3))
    vary = parse_vary(["site.rocks.model=golombek", "site.rocks.abundance_k=0.05,0.1",
                       "site.slope_deg=0,10"])  # fmt: skip
    settings = make_settings(base, vary)
    assert [s.slug for s in settings][:2] == [
        "model=golombek_abundance_k=0.05_slope_deg=0",
        "model=golombek_abundance_k=0.05_slope_deg=10",
    ]
    assert len(settings) == 4 and settings[3].scenario.site.rocks.abundance_k == 0.1
    assert settings[3].scenario.site.slope_deg == 10.0 and base.site.slope_deg == 0.0
    assert short_names(["site.rocks.count", "x.count", "site.slope_deg"]) == [
        "rocks.count",
        "x.count",
        "slope_deg",
    ]
    assert [s.slug for s in make_settings(base, [])] == ["scenario"]
    with pytest.raises(ConfigError, match="given twice"):
        parse_vary(["site.slope_deg=0", "site.slope_deg=10"])
    assert "metrics.json" in run_entries() and "error.json" in run_entries()
    row = {"slug": "g", "values": {"site.rocks.model": "golombek"}, **summarise([])}
    csv_text = summary_csv({"vary": {"site.rocks.model": ["golombek"]}, "settings": [row]})
    assert csv_text.splitlines()[1].startswith("g,golombek,0,0,,0.0,1.0,")  # words unquoted


def test_list_values_vary_list_fields_and_whole_floats_name_one_folder() -> None:
    base = Scenario.model_validate(tiny_scenario("tiny", seed=3))
    vary = parse_vary(["mission.target_m=[5,12],[8.5,20]", "site.slope_deg=5.0"])
    assert vary == [("mission.target_m", [[5, 12], [8.5, 20]]), ("site.slope_deg", [5.0])]
    settings = make_settings(base, vary)
    slugs = ["target_m=5x12_slope_deg=5", "target_m=8.5x20_slope_deg=5"]
    assert [s.slug for s in settings] == slugs
    assert settings[1].scenario.mission.target_m == (8.5, 20.0)
    row = {"slug": "g", "values": {"mission.target_m": [8.5, 20]}, **summarise([])}
    csv_text = summary_csv({"vary": {"mission.target_m": [[8.5, 20]]}, "settings": [row]})
    assert csv_text.splitlines()[1].startswith('g,"[8.5, 20]",0,')
    for bad, named in (("mission.target_m=[5,12],[5.0,12]", "given twice"),
                       ("mission.target_m=[5,[1]]", "is not a value"),
                       ("mission.target_m=[]", "is not a value")):  # fmt: skip
        with pytest.raises(ConfigError, match=re.escape(named)):
            parse_vary([bad])


def test_a_run_the_loop_cannot_run_is_counted_apart_and_not_rerun(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    import roverslam.navigate
    from roverslam.cli.cmd_navigate_sweep import _print

    def no_path(*args, **kwargs):
        raise ConfigError("planner: no rock-free path from the start to the target")

    monkeypatch.setattr(roverslam.navigate, "navigate", no_path)
    base = Scenario.model_validate(tiny_scenario("tiny", seed=3))
    settings = make_settings(base, parse_vary(["site.slope_deg=5"]))
    out = tmp_path / "out"
    s = navigate_sweep(settings, range(1), out)
    row = s["settings"][0]
    assert (row["runs"], row["errors"], row["success_rate"]) == (0, 1, None)
    assert (row["wilson95_lo"], row["wilson95_hi"]) == (0.0, 1.0)
    assert "no rock-free path" in row["run_errors"]["seed-0000"]
    assert json.loads((out / "slope_deg=5" / "seed-0000" / "error.json").read_text())["seed"]
    again = navigate_sweep(settings, range(1), out)
    assert (again["ran"], again["skipped"]) == (0, 1) and again["settings"] == s["settings"]
    assert (out / "summary.csv").read_text().splitlines()[1] == "slope_deg=5,5,0,0,,0.0,1.0,0,1,,,"
    _print(again, out)
    assert capsys.readouterr().out.splitlines()[2].split() == "5 0 0 - 0.00-1.00 0 1 - - -".split()
