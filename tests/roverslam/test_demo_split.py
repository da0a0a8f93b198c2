"""The demo's bench split over two processes (``run_bench``'s ``beside``, ``run_part``): the
variants that need scans in one, the others here, give the metrics of a single run."""

from __future__ import annotations

from concurrent.futures import Future

import pytest
from roverslam.datasets.config import Scenario

from roverslam.bench import run_bench
from roverslam.bench.run import run_part, scan_variants
from roverslam.synthetic import synthetic_dataset

NAMES = ["dr", "ekf-lo", "ekf", "kiss-icp-noground-odom", "lm"]
VOLATILE = ("runtime", "_s", "_ms", "rss", "files")


def _stable(x):
    """``x`` without wall/CPU times, memory and file lists (they differ run to run)."""
    if isinstance(x, dict):
        return {k: _stable(v) for k, v in x.items() if not any(w in k for w in VOLATILE)}
    return [_stable(v) for v in x] if isinstance(x, list) else x


def _done(value) -> Future:
    f: Future = Future()
    f.set_result(value)
    return f


@pytest.fixture(scope="module")
def dataset():
    site = {"extent_m": (-60, 60, -20, 100), "rocks": {"count": 80}}
    sc = Scenario.model_validate({"site": site})
    return synthetic_dataset(
        sc,
        seed=2,
        scans=True,
        n_epochs=5,
        scan_kwargs={"n_rings": 16, "n_azimuth": 180, "elevation_deg": (-35.0, 15.0)},
        waypoints=((0.0, 200.0),),
    )


@pytest.mark.parametrize("scans", [pytest.param(True, marks=pytest.mark.slow), False])  # 3 runs
def test_a_split_run_gives_the_single_runs_metrics_in_its_order(dataset, scans) -> None:
    ds = dataset if scans else synthetic_dataset(n_epochs=5)  # without scans: skips merged
    whole = run_bench(ds, NAMES, seed=4, association="jcbb", figures=False)
    for part in (scan_variants(NAMES), ["lm", "dr"]):  # the frame pass beside, or here
        done = _done(run_part(ds, NAMES, part, seed=4, association="jcbb"))
        split = run_bench(ds, NAMES, seed=4, association="jcbb", figures=False, beside=(part, done))
        assert list(split["variants"]) == list(whole["variants"])
        assert list(split["skipped"]) == list(whole["skipped"])
        assert _stable(split) == _stable(whole)
    assert scans == ("kiss-icp-noground-odom" in whole["variants"])


def test_a_part_holds_every_variant_that_needs_scans_or_none(dataset) -> None:
    with pytest.raises(ValueError, match="every variant that needs scans"):
        run_part(dataset, NAMES, ["kiss-icp-noground-odom"])


def test_a_slip_table_built_in_one_process_serves_another(monkeypatch) -> None:
    # demo_side_start builds the bench's slip table beside the traverse; the main process
    # remembers it (sim.slip_prediction.remember_tables) instead of building it again
    import roverslam.sim.slip_prediction as sp

    monkeypatch.setattr(sp, "_CACHE", {})
    monkeypatch.setattr(sp, "build_slip_table", lambda *a, **k: object())
    sc = Scenario()
    built = sp.slip_table(sc, tilt_sigma_deg=0.1)
    tables = sp.memoised_tables()
    monkeypatch.setattr(sp, "_CACHE", {})

    def fail(*a, **k):
        raise AssertionError("built again")

    monkeypatch.setattr(sp, "build_slip_table", fail)
    sp.remember_tables(tables)
    assert sp.slip_table(sc, tilt_sigma_deg=0.1) is built
    with pytest.raises(AssertionError, match="built again"):
        sp.slip_table(sc, tilt_sigma_deg=0.2)  # other parameters: not that table
