"""The sweep's, the coverage's and bench's figures read from their data: variants in their
colours of slam/colors.py, the sweep's error plot titled and floored (no line to 1e-16),
coverage counts readable on empty bars, the landmarks summary naming an empty population,
and bench's Fig. 7a origin-aligned."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import to_hex
from roverslam.perception.viz import LABEL_COLOR, count_labels, plot_coverage
from roverslam.slam.colors import variant_color
from roverslam.slam.viz import FLOOR_M

from roverslam.cli.console import landmarks_line
from roverslam.sweep_viz import plot_error_vs_distance


@pytest.fixture
def figures(monkeypatch) -> list:
    """The figures the plotting functions make, kept open to be read."""
    kept: list = []
    close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: kept.append(fig))
    yield kept
    close("all")


def _runs(scale: float, n: int = 3) -> list[tuple[np.ndarray, np.ndarray]]:
    d = np.arange(0.0, 110.0, 10.0)
    # origin-aligned errors: 0 (or 1e-15) at the start by construction
    return [(d, np.r_[k * 1e-15, scale * (1 + 0.1 * k) * d[1:] / 100]) for k in range(n)]


def test_the_sweep_error_plot_is_titled_coloured_and_floored(figures, tmp_path: Path) -> None:
    series = {"dr": _runs(5.0), "ekf-lo-jcbb": _runs(0.2)}
    plot_error_vs_distance(series, tmp_path / "evd.png")
    ax = figures[0].axes[0]
    assert "3 runs" in ax.get_title()
    lines = ax.get_lines()
    ys = np.concatenate([np.asarray(line.get_ydata(), float) for line in lines])
    # no line dives to the start's zero error: every drawn point at or above the floor
    assert np.nanmin(ys) >= FLOOR_M and ax.get_ylim()[0] > 1e-4
    medians = {line.get_label(): line for line in lines if "median" in line.get_label()}
    for name in series:
        (line,) = [v for k, v in medians.items() if k.startswith(name + " ")]
        assert to_hex(line.get_color()) == variant_color(name)
        assert np.asarray(line.get_xdata())[0] >= 10.0  # the median starts at the first sample


def test_coverage_counts_show_on_empty_bars(figures, tmp_path: Path) -> None:
    rows = [
        {"lo": 0.0, "hi": 10.0, "recall": 0.9, "visible": 12},
        {"lo": 10.0, "hi": 20.0, "recall": None, "visible": 0},
        {"lo": 20.0, "hi": 40.0, "recall": 0.0, "visible": 5},
    ]
    labels = count_labels(rows)
    assert [t for _, _, t in labels] == ["12", "0", "5"]
    assert labels[0][1] > 0.9 and all(y > 0 for _, y, _ in labels)
    cov = {"by_range": rows, "by_size": rows, "near_m": 20.0, "frames": 3, "clutter": 1}
    plot_coverage(cov, tmp_path / "coverage.png")
    texts = [t for t in figures[0].axes[0].texts]
    assert [t.get_text() for t in texts] == ["12", "0", "5"]
    # dark on the white axes, not white on a bar that is not there
    assert {to_hex(t.get_color()) for t in texts} == {to_hex(LABEL_COLOR)} != {"#ffffff"}


def test_the_landmarks_summary_names_an_empty_population() -> None:
    # what the CI scenario's VLP-16 gives: no rock with 20 returns, 13 detections
    summary = {
        "scans": 7,
        "recall": None,
        "precision": 1.0,
        "centre_error_median_m": None,
        "centre_error_p95_m": None,
        "population": {
            "min_diameter_m": 0.3,
            "max_range_m": 40.0,
            "min_returns": 20,
            "rocks": 0,
            "detections": 13,
        },
        "by_range": [
            {"lo": 0.0, "hi": 10.0, "rocks_any_return": 19, "recall_any_return": 10 / 19},
            {"lo": 10.0, "hi": 40.0, "rocks_any_return": 81, "recall_any_return": 3 / 81},
            {"lo": 40.0, "hi": 60.0, "rocks_any_return": 7, "recall_any_return": 1.0},
        ],
    }
    first, second = landmarks_line(summary).splitlines()
    assert "0 rock sightings scored (rocks >= 0.3 m within 40 m with >= 20 returns)" in first
    assert "of the 100 sightings with any return, recall 0.130" in first
    assert "n/a" not in first and second.startswith("13 detections within 40 m: precision 1.000")


def test_bench_fig_7a_is_origin_aligned_by_default(monkeypatch, tmp_path: Path) -> None:
    from roverslam.slam import viz

    from roverslam.bench import run_bench
    from roverslam.synthetic import synthetic_dataset

    calls = {}
    plot = viz.plot_error_vs_distance

    def record(distance, errors, path, **kw):
        calls[Path(path).name] = (errors, kw.get("title", ""))
        return plot(distance, errors, path, **kw)

    monkeypatch.setattr(viz, "plot_error_vs_distance", record)
    ds = synthetic_dataset(seed=0, n_epochs=20)
    run_bench(ds, ["dr"], tmp_path, seed=0)
    errors, title = calls["fig7a_error.png"]
    assert errors["dr"][0] == pytest.approx(0.0, abs=1e-9)  # moved onto the true start
    assert "origin-aligned" in title
    unaligned, _ = calls["fig7a_error_unaligned.png"]
    assert unaligned["dr"][0] > 0.01  # the sampled start's offset
