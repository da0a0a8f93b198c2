"""The long-traverse benchmark's ranking over seeds (benchmarks/bench_long_seeds.py): each graph
against the filter of the best median, by the median over the seeds, per observation setting."""

from pathlib import Path

from benchmarks.bench_long_seeds import summary


def _row(variant, seed, ate, obs="extracted", failed=None):
    return {
        "variant": variant, "seed": seed, "observations": obs, "failed": failed,
        "ate_se2_rmse_m": ate, "nees_mean": 3.0, "cpu_s": 1.0, "wall_s": 2.0, "peak_rss_mib": 9.0,
    }  # fmt: skip


def test_the_graph_is_ranked_by_its_median_against_the_best_filter_median():
    rows = [
        *(_row("ekf-a", s, x) for s, x in enumerate([0.2, 0.1, 0.5])),  # median 0.2
        *(_row("ekf-b", s, x) for s, x in enumerate([0.3, 0.9, 0.15])),  # median 0.3
        # better than ekf-a on one seed only, but its median (0.25) is worse
        *(_row("isam2-x", s, x) for s, x in enumerate([0.25, 0.35, 0.1])),
        *(_row("lm-x", s, x) for s, x in enumerate([0.19, 0.2, 0.3])),  # median 0.2: ties
    ]
    figures, targets = summary(rows)
    assert figures["extracted.ekf-a.ate_se2_rmse_m"] == 0.2
    assert figures["extracted.isam2-x.s1.ate_se2_rmse_m"] == 0.35
    assert figures["extracted.lm-x.seeds"] == 3.0
    verdict = {t["target"].split(" ")[1]: t["met"] for t in targets}
    assert verdict == {"isam2-x": False, "lm-x": True}
    assert all("ekf-a's 0.200 m" in t["target"] for t in targets)


def test_each_observation_setting_is_ranked_apart_and_a_failed_run_misses():
    rows = [
        _row("ekf-a", 0, 0.5),
        _row("isam2-x", 0, 0.4),
        _row("ekf-a", 0, 0.05, obs="ideal"),
        _row("isam2-x", 0, None, obs="ideal", failed="exit 1: boom"),
    ]
    _, targets = summary(rows)
    met = {t["target"]: t["met"] for t in targets}
    assert met == {
        "extracted: isam2-x median ATE SE(2) <= ekf-a's 0.500 m": True,
        "ideal: isam2-x runs to the end": False,
    }


def test_a_dataset_is_generated_unless_its_manifest_says_complete(tmp_path, monkeypatch):
    import json

    from benchmarks import common
    from roverslam.generate import extraction_stamp

    calls = []
    monkeypatch.setattr(common, "roverslam", lambda args, echo=True: calls.append(args))
    done, killed, new = tmp_path / "done", tmp_path / "killed", tmp_path / "new"
    old = tmp_path / "old"  # complete, but made by an earlier extractor
    stamp = extraction_stamp()
    for d, head in (
        (done, {"complete": True, "extraction": stamp}),
        (killed, {"complete": False, "extraction": stamp}),
        (old, {"complete": True}),
    ):
        d.mkdir()
        (d / "manifest.json").write_text(json.dumps(head))
    assert common.generated(None, 0, done) == done and calls == []
    common.generated(Path("s.yaml"), 3, killed, workers=1)  # resumed by the same command
    common.generated(None, 0, new)
    common.generated(None, 1, old)
    assert calls == [
        ["generate", "s.yaml", "--seed", "3", "--no-point-files", "--out", str(killed), "-j", "1"],
        ["generate", "--seed", "0", "--no-point-files", "--out", str(new)],
        ["generate", "--seed", "1", "--no-point-files", "--out", str(old), "--force"],
    ]


def test_settings_name_each_walk_and_refuse_a_bad_one():
    import pytest

    from benchmarks.bench_long_seeds import settings

    runs = settings("extracted,walk:0,walk:0.0025", "ekf-a,isam2-x", "ekf-a")
    assert [(n, opts) for n, opts, _ in runs] == [
        ("extracted", []),
        ("walk0mm", ["--landmark-walk", "0.0"]),
        ("walk2p5mm", ["--landmark-walk", "0.0025"]),  # no dot: figures are OBS.VARIANT.KEY
    ]
    assert settings("ideal", "x", "ekf-a") == [("ideal", ["--observations", "ideal"], "ekf-a")]
    for bad in ("walk:abc", "walk:-1", "walk:2", "paper"):
        with pytest.raises(ValueError, match=bad.split(":")[0]):
            settings(bad, "x", "y")


def test_kept_rows_are_the_other_settings_of_the_earlier_run(tmp_path):
    import json

    from benchmarks.bench_long_seeds import kept_rows

    path = tmp_path / "long_seeds.json"
    assert kept_rows(path, {"walk0mm"}) == []
    rows = [
        _row("ekf-a", 0, 0.2),
        _row("ekf-a", 0, 0.1, obs="walk0mm"),
        _row("ekf-a", 0, 0.05, obs="ideal"),
    ]
    path.write_text(json.dumps({"rows": rows}))
    assert [r["observations"] for r in kept_rows(path, {"walk0mm"})] == ["extracted", "ideal"]


def test_the_scenario_names_the_cached_datasets_of_its_seeds(tmp_path, monkeypatch):
    import argparse

    from benchmarks import bench_long_seeds

    made = []
    monkeypatch.setattr(
        bench_long_seeds, "generated", lambda sc, s, out: made.append((sc, s, out)) or out
    )
    sc = Path("scenarios/long_1km.yaml")
    a = argparse.Namespace(data=None, scenario=sc, seeds=2, cache=tmp_path)
    got = bench_long_seeds.datasets(a)
    assert got == [tmp_path / "long_1km_s0", tmp_path / "long_1km_s1"]
    assert made == [(sc, 0, got[0]), (sc, 1, got[1])]
    given = [tmp_path / "mine"]
    assert bench_long_seeds.datasets(argparse.Namespace(data=given)) == given
