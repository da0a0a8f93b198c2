"""Sweeps: seeds from SeedSequence.spawn, the same table on a process pool and on Dask,
finished runs skipped on restart, the summary statistics, the CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from roverslam.datasets.config import Scenario
from roverslam.datasets.errors import ConfigError
from scipy.stats import chi2
from typer.testing import CliRunner

from roverslam.cli import app
from roverslam.resources import COST_METRICS
from roverslam.sweep import make_executor, parse_seeds, run_one, run_seeds, summarise, sweep
from tests.roverslam.conftest import tiny_scenario

runner = CliRunner()
TINY = tiny_scenario("tiny-sweep", seed=21, columns=180)
VARIANTS = ["dr", "ekf"]
TIMING = COST_METRICS


def _without_timing(table: dict) -> dict:
    return {v: {k: s for k, s in per.items() if k not in TIMING} for v, per in table.items()}


def test_seeds_are_the_children_of_the_root_sequence() -> None:
    children = np.random.SeedSequence(7).spawn(5)
    want = [int(c.generate_state(1, dtype=np.uint32)[0]) for c in children]
    assert run_seeds(7, range(5)) == want
    assert run_seeds(7, range(2, 5)) == want[2:]  # run i is run i whatever the range
    assert parse_seeds("3:6") == range(3, 6) and parse_seeds("4") == range(0, 4)
    for bad in ("5:2", "x", "-1:3"):
        with pytest.raises(ConfigError, match="--seeds"):
            parse_seeds(bad)


def test_summary_statistics_by_hand() -> None:
    runs = [
        {"variants": {"ekf": {"final_error_m": v, "notes": {}, "ok": True}}}
        for v in (1.0, 2.0, 6.0, math.nan)
    ]
    st = summarise(runs)["ekf"]["final_error_m"]
    assert st == {
        "mean": 3.0,
        "median": 2.0,
        "std": pytest.approx(math.sqrt(7.0)),
        "min": 1.0,
        "max": 6.0,
        "n": 3,
    }
    assert set(summarise(runs)["ekf"]) == {"final_error_m"}  # dicts and booleans left out


@pytest.mark.slow
def test_two_seeds_give_the_same_table_on_the_pool_and_on_dask(tmp_path: Path) -> None:
    sc = Scenario.model_validate(TINY)
    with make_executor(2) as pool:
        a = sweep(sc, range(2), VARIANTS, tmp_path / "pool", executor=pool)
    with make_executor(local_cluster=2, processes=False) as dask:
        b = sweep(sc, range(2), VARIANTS, tmp_path / "dask", executor=dask)
    assert a["seeds"] == b["seeds"] and len(a["seeds"]) == 2
    assert _without_timing(a["table"]) == _without_timing(b["table"])
    assert a["table"]["ekf-jcbb"]["final_error_m"]["n"] == 2
    assert a["variants"] == ["dr", "ekf-jcbb"]
    for d in ("pool", "dask"):
        for i in range(2):
            run = tmp_path / d / f"seed-{i:04d}"
            assert json.loads((run / "metrics.json").read_text())["variants"].keys() == {
                "dr",
                "ekf-jcbb",
            }
            assert not (run / "dataset").exists()  # --keep-data off
        assert (tmp_path / d / "error_vs_distance.png").stat().st_size > 0
        assert (tmp_path / d / "summary.csv").read_text().startswith("variant,metric,mean")
    # Monte Carlo consistency over the two runs: per-epoch ANEES with its chi^2(3 M) / M band
    c = a["consistency"]["ekf-jcbb"]
    assert c["runs"] == 2 and 0.0 <= c["anees_pose"]["fraction_inside"] <= 1.0
    lo, hi = chi2.ppf([0.025, 0.975], 3 * 2) / 2
    series = json.loads((tmp_path / "pool" / "consistency.json").read_text())["ekf-jcbb"]
    assert series["anees_pose"]["lo"][0] == pytest.approx(lo)
    assert series["anees_pose"]["hi"][0] == pytest.approx(hi)
    assert (tmp_path / "pool" / "anees.png").stat().st_size > 0
    assert (
        "nees_bounds"
        not in json.loads((tmp_path / "pool" / "seed-0000" / "metrics.json").read_text())[
            "variants"
        ]["ekf-jcbb"]
    )  # no single-run bounds: they do not apply
    # restart: every run is found finished and skipped, the table is unchanged
    again = sweep(sc, range(2), VARIANTS, tmp_path / "pool")
    assert again["skipped"] == 2 and again["table"] == a["table"]


def test_cli_sweep_validates_its_options(tmp_path: Path) -> None:
    res = runner.invoke(app, ["sweep", "--out", str(tmp_path), "--seeds", "3:1"])
    assert res.exit_code == 2 and "--seeds" in res.stderr
    res = runner.invoke(
        app, ["sweep", "--out", str(tmp_path), "--scheduler", "tcp://x:1", "--local-cluster", "2"]
    )
    assert res.exit_code == 2 and "name one" in res.stderr


def test_a_named_scheduler_is_used_through_its_executor() -> None:
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        with make_executor(scheduler=cluster.scheduler_address) as ex:
            assert ex.submit(pow, 2, 5).result() == 32


@pytest.mark.slow
def test_cli_sweep_runs_and_prints_the_table(tmp_path: Path) -> None:
    sc = tmp_path / "tiny.yaml"
    sc.write_text(Scenario.model_validate(TINY).to_yaml())
    args = ["sweep", str(sc), "--seeds", "1", "--variants", "dr", "--out", str(tmp_path / "mc")]
    res = runner.invoke(app, [*args, "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["table"]["dr"]["final_error_m"]["n"] == 1
    res = runner.invoke(app, args)  # the finished run is skipped, the table printed
    assert res.exit_code == 0 and "ate-se2" in res.stdout and "1 already done" in res.stdout
    assert res.stdout.rstrip().splitlines()[-1].startswith(f"wrote {(tmp_path / 'mc').resolve()}")
    assert (
        max(map(len, res.stdout.splitlines()[:-1])) <= 100
    )  # the table fits; the path is the path


def test_sweep_rejects_a_bad_variant_before_any_run(tmp_path) -> None:
    from typer.testing import CliRunner

    from roverslam.cli import app

    res = CliRunner().invoke(
        app, ["sweep", "--seeds", "1", "--variants", "dr,foo", "--out", str(tmp_path / "mc")]
    )
    assert res.exit_code == 2 and "--variants: unknown foo" in res.stderr
    assert not (tmp_path / "mc" / "seed-0000").exists()


@pytest.mark.slow
def test_a_run_keeps_scans_only_where_they_are_needed(tmp_path: Path) -> None:
    from roverslam.datasets.format import read_manifest

    sc = Scenario.model_validate(TINY)
    seed = run_seeds(sc.seed, range(1))[0]
    kept = run_one(sc, 0, seed, ["dr"], tmp_path / "kept", {}, keep_data=True)
    assert read_manifest(tmp_path / "kept" / "seed-0000" / "dataset")["point_files"]
    # scanless data of the same seed: the same observations, so the same metrics
    light = run_one(sc, 0, seed, ["dr"], tmp_path / "light", {}, keep_data=False)
    assert _without_timing(light["metrics"]["variants"]) == _without_timing(
        kept["metrics"]["variants"]
    )
    # a scan-based variant gets its scans (the dataset is then deleted as usual)
    kiss = run_one(sc, 0, seed, ["dr", "kiss-icp"], tmp_path / "kiss", {}, keep_data=False)
    assert "kiss-icp" in kiss["metrics"]["variants"] and not kiss["metrics"]["skipped"]
    assert not (tmp_path / "kiss" / "seed-0000" / "dataset").exists()
    # the deletion takes only what generate wrote: a file of the user's in the folder stays
    rd = tmp_path / "kept" / "seed-0000"
    for done in ("metrics.json", "coverage.json"):
        (rd / done).unlink()  # the run is redone on its finished dataset, this time not kept
    (rd / "dataset" / "notes.txt").write_text("mine")
    run_one(sc, 0, seed, ["dr"], tmp_path / "kept", {}, keep_data=False)
    assert sorted(p.name for p in (rd / "dataset").iterdir()) == ["notes.txt"]


@pytest.mark.slow
def test_a_kept_dataset_of_another_extractor_is_made_again(tmp_path: Path, monkeypatch) -> None:
    from roverslam.datasets.format import read_manifest

    from roverslam.generate import extraction_stamp

    sc = Scenario.model_validate(TINY)
    seed = run_seeds(sc.seed, range(1))[0]
    run_one(sc, 0, seed, ["dr"], tmp_path / "mc", {}, keep_data=True)
    rd = tmp_path / "mc" / "seed-0000"
    before = (rd / "dataset" / "manifest.json").stat().st_mtime_ns
    (rd / "metrics.json").unlink()  # a rebench after an extractor change
    monkeypatch.setattr("roverslam.perception.landmarks.EXTRACTOR_VERSION", 999)
    run_one(sc, 0, seed, ["dr"], tmp_path / "mc", {}, keep_data=True)
    assert read_manifest(rd / "dataset")["extraction"] == extraction_stamp() == {"version": 999}
    assert (rd / "dataset" / "manifest.json").stat().st_mtime_ns != before


@pytest.mark.slow
def test_a_kept_run_is_repeated_by_bench_with_its_manifests_seed(tmp_path: Path) -> None:
    sc = Scenario.model_validate(TINY)
    sweep(sc, range(1), ["ekf"], tmp_path / "mc", keep_data=True)
    run = tmp_path / "mc" / "seed-0000"
    want = json.loads((run / "metrics.json").read_text())["variants"]["ekf-jcbb"]
    seed = json.loads((run / "dataset" / "manifest.json").read_text())["seed"]

    def bench(*extra: str) -> dict:
        out = tmp_path / f"bench{len(extra)}"
        args = ["bench", str(run / "dataset"), "--variants", "ekf", "--no-figures", "-o", str(out)]
        res = runner.invoke(app, [*args, *extra])
        assert res.exit_code == 0, res.output
        return json.loads((out / "metrics.json").read_text())["variants"]["ekf-jcbb"]

    got = bench("--seed", str(seed))
    for key in ("final_error_m", "final_error_origin_m", "ate_rmse_m"):
        assert got[key] == want[key]  # the same bits
    assert bench()["final_error_origin_m"] != want["final_error_origin_m"]  # --seed 0: another
