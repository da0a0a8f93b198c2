"""The walk calibration's verdicts (benchmarks/bench_walk_calibration.py): per scenario, the
default walk against the best walk of each variant, and the graph against the filter there."""

import pytest

from benchmarks.bench_walk_calibration import FILTER, GRAPH, summary, walk_name


def _rows(scen, walk, filt, graph):
    return [
        {"scenario": scen, "seed": s, "walk_m": walk, "variant": v, "ate_se2_rmse_m": x,
         "nees_mean": 3.0, "wall_s": 1.0}
        for v, xs in ((FILTER, filt), (GRAPH, graph)) for s, x in zip((1, 2, 3), xs, strict=True)
    ]  # fmt: skip


def test_walk_names_have_no_dot():
    assert walk_name(0.0) == "w0mm" and walk_name(0.005) == "w5mm"
    assert walk_name(0.0025) == "w2p5mm"


def test_the_default_walk_is_held_to_the_best_and_the_graph_to_the_filter():
    rows = [
        *_rows("a", 0.002, [0.10, 0.20, 0.30], [0.10, 0.19, 0.40]),  # medians 0.20, 0.19
        *_rows("a", 0.005, [0.20, 0.21, 0.50], [0.25, 0.30, 0.10]),  # medians 0.21, 0.25
    ]
    figures, targets = summary(rows, {"a": 0.005}, tolerance=0.10)
    assert figures[f"a.w2mm.{GRAPH}.ate_se2_rmse_m"] == pytest.approx(0.19)
    assert figures[f"a.w5mm.{FILTER}.s3.ate_se2_rmse_m"] == 0.50
    met = [t["met"] for t in targets]
    # the filter's 0.21 is within 10 % of its best 0.20; the graph's 0.25 is not within 10 % of
    # 0.19; and at 5 mm the graph's 0.25 is worse than the filter's 0.21
    assert met == [True, False, False]
    assert "at 2 mm" in targets[1]["target"] and "at 5 mm" in targets[2]["target"]


def test_a_scenario_run_without_its_default_walk_has_no_verdict_on_it():
    rows = _rows("a", 0.002, [0.1, 0.1, 0.1], [0.1, 0.1, 0.1])
    _, targets = summary(rows, {"a": 0.005}, tolerance=0.1)
    assert targets == []


def test_kept_rows_are_the_other_walks_of_the_scenarios_run(tmp_path):
    import json

    from benchmarks.bench_walk_calibration import kept_rows

    path = tmp_path / "walk_calibration.json"
    assert kept_rows(path, ["a"], {0.005}) == []
    rows = [*_rows("a", 0.002, [1, 1, 1], [1, 1, 1]), *_rows("a", 0.005, [2, 2, 2], [2, 2, 2])]
    rows += _rows("b", 0.002, [3, 3, 3], [3, 3, 3])
    path.write_text(json.dumps({"rows": rows}))
    kept = kept_rows(path, ["a"], {0.005, 0.004})
    assert {(r["scenario"], r["walk_m"]) for r in kept} == {("a", 0.002)}


@pytest.mark.parametrize(
    "args, named",
    [
        (["--walks", "2"], "--walks"),
        (["--walks", ","], "--walks"),
        (["--scenarios", "mars"], "mars"),
    ],
)
def test_a_bad_option_exits_2_naming_it_before_any_run(monkeypatch, capsys, tmp_path, args, named):
    import sys

    from benchmarks import bench_walk_calibration as wc

    monkeypatch.setattr(wc, "generated", lambda *a, **k: pytest.fail("ran"))
    monkeypatch.setattr(sys, "argv", ["x", *args, "--json", str(tmp_path / "w.json")])
    assert wc.main() == 2
    assert named in capsys.readouterr().err and not (tmp_path / "w.json").exists()
