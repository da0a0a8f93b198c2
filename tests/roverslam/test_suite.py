"""Suites: the file's model and its errors, the shipped suites, and a tiny suite on
scenarios/ci.yaml through the CLI (statistics, pairs, box plots, resuming a killed run)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from roverslam.datasets.errors import ConfigError
from typer.testing import CliRunner

from roverslam.cli import app
from roverslam.suite import (
    RESOURCES,
    SUITES_DIR,
    apply_overrides,
    entry_runs,
    entry_scenario,
    list_suites,
    load_suite,
    measure_call,
)

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[2]
CI = ROOT / "scenarios" / "ci.yaml"
PNG = b"\x89PNG\r\n\x1a\n"
# scenarios/ci.yaml cut to a 15 m drive with a coarse LIDAR every 300 s, as the sweep tests
# keep their runs short (tests/roverslam/conftest.py: tiny_scenario)
TINY = f"""\
name: tiny
version: 3
description: two seeds of a shortened CI scenario
seeds: 2
entries:
  - name: ci-small
    file: {CI}
    set:
      sensors.lidar.columns: 180
      sensors.lidar.period_s: 300.0
      mission.target_m: [0.0, 15.0]
"""


def _suite(tmp_path: Path, text: str, name: str = "tiny.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_every_public_name_is_importable_from_the_package() -> None:
    # the file, the run, the statistics and the outputs live in modules under roverslam/suite/
    import roverslam.suite as suite

    assert {"run_suite", "load_suite", "markdown", "measure_call"} <= set(suite.__all__)
    for name in suite.__all__:
        assert getattr(suite, name) is not None, name
    assert SUITES_DIR == ROOT / "scenarios" / "suites" and SUITES_DIR.is_dir()


def test_every_shipped_suite_validates_with_its_scenarios() -> None:
    rows = list_suites(SUITES_DIR)
    assert {r.get("name") for r in rows} >= {"paper", "ci", "lidars", "dense", "slope"}
    assert not [r for r in rows if "error" in r]
    lidars = load_suite(SUITES_DIR / "lidars.yaml")
    presets = [entry_scenario(SUITES_DIR / "lidars.yaml", lidars, i) for i in range(2)]
    assert [p.sensors.lidar.preset for p in presets] == ["VLP-16", "OS1-128"]
    assert entry_runs(lidars, lidars.entries[0]) == range(0, 10)
    assert entry_runs(lidars, lidars.entries[0], "3:5") == range(3, 5)  # --seeds wins


def test_seeds_overrides_and_names_in_the_file(tmp_path: Path) -> None:
    # YAML 1.1 reads an unquoted 2:5 as the base-60 integer 125: the suite reads the string
    path = _suite(tmp_path, "name: s\nversion: 1\nentries:\n  - {name: a, seeds: 2:5}\n")
    s = load_suite(path)
    assert entry_runs(s, s.entries[0]) == range(2, 5)
    data = apply_overrides({"site": {"rocks": {"count": 3}}}, {"site.rocks.count": 9}, "x")
    assert data == {"site": {"rocks": {"count": 9}}}
    assert apply_overrides({}, {"a.b": 1}, "x") == {"a": {"b": 1}}
    with pytest.raises(ConfigError, match=r"x: set.site.soil.k: site.soil is not a mapping"):
        apply_overrides({"site": {"soil": "drift"}}, {"site.soil.k": 1}, "x")
    dup = _suite(tmp_path, "name: s\nversion: 1\nentries: [{}, {}]\n", "dup.yaml")
    with pytest.raises(ConfigError, match=r"dup.yaml: .*a second entry named 'paper'"):
        load_suite(dup)


@pytest.mark.parametrize(
    ("text", "field"),
    [
        (
            "name: s\nversion: 1\nentries:\n  - {sedes: 2}\n",
            "entries.0.sedes: unknown field (misspelled key?) (did you mean seeds?)",
        ),
        ("name: s\nversion: 1\nentries:\n  - {seeds: '5:2'}\n", "entries.0.seeds"),
        ("name: s\nversion: 1\nentries: []\n", "entries"),
        ("version: 1\nentries: [{}]\n", "name"),
        ("name: s\nversion: 1\nentries:\n  - {set: {site.rocks.cont: 3}}\n", "site.rocks.cont"),
        ("name: s\nversion: 1\nentries:\n  - {file: nope.yaml}\n", "nope.yaml: cannot read"),
    ],
)
def test_a_bad_suite_file_is_exit_2_naming_the_file_and_field(
    tmp_path: Path, text: str, field: str
) -> None:
    path = _suite(tmp_path, text, "bad.yaml")
    res = runner.invoke(app, ["suite", "run", str(path), "--variants", "dr", "-o", str(tmp_path)])
    assert res.exit_code == 2, res.output
    assert str(path) in res.stderr and field in res.stderr
    assert "Traceback" not in res.stderr and not list(tmp_path.glob("*/seed-*"))


def test_bad_pairs_and_foreign_outputs_stop_before_any_run(tmp_path: Path) -> None:
    path = _suite(tmp_path, TINY)
    out = tmp_path / "out"
    args = ["suite", "run", str(path), "--variants", "dr,ekf", "-o", str(out)]
    res = runner.invoke(app, [*args, "--pair", "isam2:dr"])
    assert res.exit_code == 2 and "isam2-jcbb is not among the variants" in res.stderr
    out.mkdir()
    (out / "suite.json").write_text('{"mine": true}\n')
    res = runner.invoke(app, args)
    assert res.exit_code == 2 and "refusing to overwrite" in res.stderr
    assert (out / "suite.json").read_text() == '{"mine": true}\n'
    assert not (out / "ci-small").exists()
    # a sweep's folder where an entry's would go: runs the suite did not record
    (out / "suite.json").unlink()
    (out / "ci-small" / "seed-0000").mkdir(parents=True)
    res = runner.invoke(app, args)
    assert res.exit_code == 2 and "holds runs this suite did not record" in res.stderr
    bad = _suite(tmp_path, "name: s\nversion: 1\nvariants: [dr, foo]\nentries: [{}]\n", "v.yaml")
    res = runner.invoke(app, ["suite", "run", str(bad), "-o", str(tmp_path / "v")])
    assert res.exit_code == 2 and f"{bad}: variants: --variants: unknown foo" in res.stderr


def _fake_run(out: Path, index: int, mib: int) -> dict:
    block = np.ones(mib * 2**20 // 8)  # touched: resident
    return {"index": index, "skipped": False, "sum": float(block[:10].sum())}


@pytest.mark.skipif(sys.platform != "linux", reason="the peak is reset through /proc")
def test_each_runs_peak_memory_is_its_own(tmp_path: Path) -> None:
    # a 300 MiB run, then a 1 MiB run in the same process: the second's peak is not the first's
    peaks = []
    for i, mib in enumerate((300, 1)):
        (tmp_path / f"seed-{i:04d}").mkdir()
        measure_call(_fake_run, tmp_path, i, mib=mib)
        rec = json.loads((tmp_path / f"seed-{i:04d}" / RESOURCES).read_text())
        assert rec["peak_rss_method"] == "VmHWM reset before the run" and rec["cpu_s"] >= 0.0
        peaks.append(rec["peak_rss_mib"])
    assert peaks[0] - peaks[1] > 250.0
    # a run already finished (its metrics.json there) is not measured again
    (tmp_path / "seed-0001" / "metrics.json").write_text("{}")
    before = (tmp_path / "seed-0001" / RESOURCES).read_bytes()
    measure_call(_fake_run, tmp_path, 1, mib=50)
    assert (tmp_path / "seed-0001" / RESOURCES).read_bytes() == before
    assert measure_call(pow, 2, 5) == 32  # anything else passes through unmeasured


def _run_values(out: Path, variant: str, metric: str) -> np.ndarray:
    return np.array(
        [
            json.loads((out / "ci-small" / f"seed-{i:04d}" / "metrics.json").read_text())[
                "variants"
            ][variant][metric]
            for i in range(2)
        ]
    )


@pytest.mark.slow
def test_a_tiny_suite_runs_scores_and_resumes(tmp_path: Path, monkeypatch) -> None:
    path = _suite(tmp_path, TINY)
    out = tmp_path / "out"
    args = ["suite", "run", str(path), "--variants", "dr,ekf", "--out", str(out), "--json"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    got = json.loads((out / "suite.json").read_text())
    assert json.loads(res.stdout)["entries"].keys() == got["entries"].keys() == {"ci-small"}
    assert got["suite"]["name"] == "tiny" and got["suite"]["version"] == 3
    assert got["variants"] == ["dr", "ekf-jcbb"] and got["ranking_metric"] == "ate_se2_rmse_m"
    e = got["entries"]["ci-small"]
    assert e["runs"] == [0, 2] and e["skipped"] == 0
    # the statistics against the runs' own metrics.json
    for metric in ("ate_se2_rmse_m", "final_error_origin_m"):
        x = _run_values(out, "ekf-jcbb", metric)
        st = e["stats"]["ekf-jcbb"][metric]
        assert st["n"] == 2 and st["median"] == pytest.approx(np.median(x), rel=1e-12)
        assert st["iqr"] == pytest.approx(np.percentile(x, 75) - np.percentile(x, 25))
        lo, hi = st["ci95"]
        assert x.min() <= lo <= st["median"] <= hi <= x.max()  # medians of resamples of x
    want = (
        "ekf-jcbb"
        if e["stats"]["ekf-jcbb"]["ate_se2_rmse_m"]["median"]
        < (e["stats"]["dr"]["ate_se2_rmse_m"]["median"])
        else "dr"
    )
    assert e["ranking"][0] == want
    # the default pair: each variant against the first, on both pair metrics, by run
    pairs = {p["metric"]: p for p in e["pairs"]}
    assert set(pairs) == {"ate_se2_rmse_m", "final_error_origin_m"}
    for metric, p in pairs.items():
        a, b = _run_values(out, "ekf-jcbb", metric), _run_values(out, "dr", metric)
        assert (p["a"], p["b"], p["n"], p["dropped"]) == ("ekf-jcbb", "dr", 2, 0)
        assert (p["wins_a"], p["wins_b"]) == (int((a < b).sum()), int((a > b).sum()))
        assert p["ties"] == int((a == b).sum())  # a run where the EKF saw nothing is dr's
        # the exact two-sided p of k <= 2 differing pairs: 2 / 2^k when they share a sign
        # (T = 0 is the most extreme of the 2^k equally likely sign patterns), else 1
        k = p["wins_a"] + p["wins_b"]
        if k == 0:
            assert p["p_value"] is None  # NaN in the kernel, null in JSON: nothing to test
        else:
            one_sign = 0 in (p["wins_a"], p["wins_b"])
            assert p["p_value"] == pytest.approx(min(1.0, 2.0 / 2**k) if one_sign else 1.0)
    # run time per variant; peak memory measured around each run in its worker
    assert e["resources"]["runtime_s"]["ekf-jcbb"]["total"] > 0.0
    rss = e["resources"]["peak_rss_mib"]
    assert rss["n"] == 2 and 10.0 < rss["median"] <= rss["max"] < 64_000.0
    assert rss["method"] == "VmHWM reset before the run" or sys.platform != "linux"
    for m in ("ate_se2_rmse_m", "final_error_origin_m", "runtime_s"):
        assert (out / f"box_{m}.png").read_bytes().startswith(PNG)
    assert (out / "report.html").read_text().count("ci-small") >= 1  # roverslam/report/
    md = (out / "suite.md").read_text()
    assert "Ranked by `ate_se2_rmse_m`" in md and "| 1 | " + want + " |" in md
    # a killed suite: one run's results lost; the rerun redoes that run only
    first = out / "ci-small" / "seed-0000" / "metrics.json"
    stamp = first.stat().st_mtime_ns
    (out / "ci-small" / "seed-0001" / "metrics.json").unlink()
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    again = json.loads((out / "suite.json").read_text())
    assert again["entries"]["ci-small"]["skipped"] == 1 and first.stat().st_mtime_ns == stamp
    # the same runs, the same bootstrap seed: the same statistics, bit for bit
    assert (
        again["entries"]["ci-small"]["stats"]["ekf-jcbb"]["ate_se2_rmse_m"]
        == (e["stats"]["ekf-jcbb"]["ate_se2_rmse_m"])
    )
    res = runner.invoke(app, args[:-1])  # text: the table, nothing rerun
    assert res.exit_code == 0 and "2 runs (2 already done)" in res.stdout
    assert first.stat().st_mtime_ns == stamp
    # the entry changed (a denser site) or another setting: its finished runs are not reused
    _suite(tmp_path, TINY + "      site.rocks.count: 60\n")
    res = runner.invoke(app, args)
    assert res.exit_code == 2 and "suite-entry.json: scenario_digest was" in res.stderr
    _suite(tmp_path, TINY)
    res = runner.invoke(app, [*args, "--association", "nn"])
    assert res.exit_code == 2 and "suite-entry.json: setting was" in res.stderr
    # runs made by another extractor (their observations moved): not reused either
    monkeypatch.setattr("roverslam.perception.landmarks.EXTRACTOR_VERSION", 999)
    res = runner.invoke(app, args)
    assert res.exit_code == 2 and "suite-entry.json: extraction was" in res.stderr
    assert first.stat().st_mtime_ns == stamp
