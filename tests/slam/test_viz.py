"""The SLAM figures read from their data, not their pixels: one colour per variant in every
figure (slam/colors.py), errors below the floor left out of the log axis, Fig. 6's ellipses
named in its legend."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import to_hex
from roverslam.slam import viz
from roverslam.slam.colors import (
    FALLBACK,
    TRUTH_COLOR,
    VARIANT_COLORS,
    base_name,
    variant_color,
    variant_style,
)
from roverslam.slam.estimate import Estimate


@pytest.fixture
def figures(monkeypatch) -> list:
    """The figures the plotting functions make, kept open to be read."""
    kept: list = []
    close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: kept.append(fig))
    yield kept
    close("all")


def _colours(fig) -> dict[str, str]:
    return {line.get_label(): to_hex(line.get_color()) for line in fig.axes[0].get_lines()}


def test_every_built_in_variant_has_its_own_colour_none_the_truths() -> None:
    from roverslam.variants import registry

    names = list(registry())
    colours = [variant_color(n) for n in names]
    assert len(set(colours)) == len(names)
    assert to_hex(TRUTH_COLOR) not in colours
    assert set(VARIANT_COLORS) >= set(names)


@pytest.mark.parametrize("name", ["ekf-lo", "ekf-all-fej", "isam2", "kiss-icp-noground-odom"])
def test_the_association_is_the_line_style_the_base_the_colour(name: str) -> None:
    styles = {a: variant_style(f"{name}-{a}") for a in ("jcbb", "nn", "oracle")}
    assert {s["color"] for s in styles.values()} == {variant_color(name)}
    assert [s["linestyle"] for s in styles.values()] == ["-", "--", ":"]
    assert base_name(f"{name}-jcbb") == name and base_name(name) == name


def test_a_plug_in_keeps_its_colour_whatever_runs_beside_it() -> None:
    assert variant_color("my-slam") == variant_color("my-slam-jcbb") in FALLBACK


def test_one_colour_per_variant_across_fig_7a_and_7b(figures, tmp_path: Path) -> None:
    d = np.linspace(0.0, 100.0, 50)
    errs = {"dr": d / 10 + 1, "ekf-lo-jcbb": d / 100 + 0.1, "ekf-all-fej-jcbb": d / 50 + 0.1}
    viz.plot_error_vs_distance(d, errs, tmp_path / "a.png")
    # Fig. 7b with a different set of variants: ekf-lo-jcbb keeps its colour
    viz.plot_sqrt_det(d, {"ekf-lo-jcbb": d + 1, "isam2-jcbb": d + 2}, tmp_path / "b.png")
    a, b = (_colours(f) for f in figures)
    assert a["ekf-lo-jcbb"] == b["ekf-lo-jcbb"] == variant_color("ekf-lo-jcbb")
    assert a == {n: variant_color(n) for n in errs}


def test_fig_7a_leaves_the_errors_below_the_floor_out(figures, tmp_path: Path) -> None:
    d = np.linspace(0.0, 100.0, 11)
    origin = np.r_[1e-16, np.linspace(0.05, 1.0, 10)]  # origin-aligned: zero at the start
    viz.plot_error_vs_distance(d, {"ekf-jcbb": origin}, tmp_path / "a.png")
    (line,) = figures[0].axes[0].get_lines()
    y = np.asarray(line.get_ydata(), float)
    assert np.isnan(y[0]) and np.all(y[1:] == origin[1:])
    assert figures[0].axes[0].get_ylim()[0] > 1e-4  # the axis not spent down to 1e-16


def test_fig_6_names_its_ellipses(figures, tmp_path: Path) -> None:
    n = 20
    poses = np.c_[np.arange(n, dtype=float), np.zeros(n), np.zeros(n)]
    est = Estimate(
        "ekf-jcbb",
        np.arange(n, dtype=float),
        poses,
        covariances=np.tile(np.eye(3) * 0.01, (n, 1, 1)),
        landmark_xy=np.array([[1.0, 2.0], [3.0, 4.0]]),
        landmark_cov=np.tile(np.eye(2) * 0.02, (2, 1, 1)),
    )
    viz.plot_slam(est, poses, np.array([[1.0, 2.1]]), tmp_path / "fig6.png", n_ellipses=5)
    ax = figures[0].axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "vehicle 95 % ellipse (5 poses)" in labels and "landmark 95 % ellipses" in labels
    assert to_hex(ax.get_lines()[1].get_color()) == variant_color("ekf-jcbb")
