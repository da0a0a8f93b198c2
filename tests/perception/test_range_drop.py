"""The range drop along a ring (landmarks.range_drop), the ground fit that leaves such returns
out (ground.segment_ground's exclude), and the rocks found on its evidence."""

from __future__ import annotations

import math

import numpy as np
import pytest
from roverslam.datasets.geometry import se3
from roverslam.perception.ground import GroundParams, segment_ground
from roverslam.perception.landmarks import (
    ExtractParams,
    _window_max,
    behind_centroid,
    detect_rocks,
    expected_rings,
    range_drop,
)
from roverslam.perception.lidar import PRESETS
from roverslam.perception.renderer import LidarRenderer
from roverslam.perception.scene import LidarScene

from tests.perception.conftest import fan_model, plane_mesh, sphere_mesh

H_M = 1.8
EL_DEG = -10.0


def _ring(columns: int, height_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One ring at EL_DEG over flat ground H_M below the sensor, each column's return
    ``height_m`` (C,) above the ground (the beam stops there): (points, ring, col)."""
    az = np.arange(columns) * (2.0 * np.pi / columns)
    a = math.radians(-EL_DEG)
    r = (H_M - np.asarray(height_m, float)) / math.sin(a)
    p = np.column_stack(
        [r * math.cos(a) * np.cos(az), r * math.cos(a) * np.sin(az), -r * math.sin(a)]
    )
    return p, np.zeros(columns, np.intp), np.arange(columns)


def _drop(columns: int, height_m, params: ExtractParams | None = None, keep=None):
    model = fan_model([EL_DEG], columns=columns)
    p, ring, col = _ring(columns, height_m)
    keep = np.ones(columns, bool) if keep is None else keep
    p, ring, col = p[keep], ring[keep], col[keep]
    return range_drop(p, p, ring, col, model, params or ExtractParams()), col, model


def test_a_body_in_front_of_flat_ground_drops_the_range_by_its_height() -> None:
    h = np.zeros(720)
    h[100:106] = 0.3  # [m] a body six columns wide
    drop, _, model = _drop(720, h)
    noise = 3.0 * math.sqrt(2.0) * model.sigma_r_m * math.sin(math.radians(-EL_DEG))
    assert drop[100:106] == pytest.approx(0.3 - noise, abs=1e-9)
    assert (np.delete(drop, range(100, 106)) == 0.0).all()  # the ground around it: none


def test_a_gentle_swell_drops_no_range_and_a_side_without_returns_takes_the_other() -> None:
    c = np.arange(720)
    # a 0.3 m swell 30 m across at 10 m range (the ring's 63 m): the ground rises into it
    x = (c - 360) * (2.0 * np.pi * H_M / math.sin(math.radians(-EL_DEG)) / 720)
    h = np.where(np.abs(x) < 15.0, 0.3 * np.cos(0.5 * np.pi * x / 15.0) ** 2, 0.0)
    drop, _, _ = _drop(720, h)
    assert drop.max() < ExtractParams().drop_gate_m
    body = np.zeros(720)
    body[100:106] = 0.3
    keep = np.ones(720, bool)
    keep[106:140] = False  # no returns past the body's edge on one side (dropouts, sky)
    drop, col, _ = _drop(720, body, keep=keep)
    assert drop[col == 105][0] > 0.25  # its edge return takes the other side's ground
    assert _drop(720, body, ExtractParams(drop_width_m=0.0))[0].max() == 0.0  # switched off


@pytest.mark.parametrize("columns", [720, 2048])
def test_the_search_width_is_metres_whatever_the_column_count(columns: int) -> None:
    # a body 1 m across at the ring's ~10 m: drop_width_m (2 m) converts to columns per
    # sensor, so its middle sees the ground on both sides at 720 and at 2048 columns; a
    # search narrower than half the body does not, at either
    spacing = 2.0 * np.pi * (H_M / math.tan(math.radians(-EL_DEG))) / columns
    n = int(round(1.0 / spacing))
    h = np.zeros(columns)
    h[200 : 200 + n] = 0.3
    drop, _, _ = _drop(columns, h)
    assert (drop[200 : 200 + n] > 0.25).all()
    narrow, _, _ = _drop(columns, h, ExtractParams(drop_width_m=0.3))
    assert narrow[200 + n // 2] == 0.0


def test_returns_left_out_of_the_ground_fit_take_their_plane_from_around_them() -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(-10.0, 10.0, (8000, 2))
    z = np.zeros(len(xy))
    top = (np.abs(xy[:, 0] - 4.0) < 2.5) & (np.abs(xy[:, 1]) < 2.5)
    z[top] = 0.3  # a 5 m platform: wide enough that the local planes climb onto it
    pts = np.column_stack([xy, z - H_M])
    params = GroundParams(min_spread=0.75)
    mask, height = segment_ground(pts, params)
    m0, h0 = segment_ground(pts, params, exclude=np.zeros(len(pts), bool))
    assert (mask == m0).all() and (height == h0).all()  # nothing left out: the same bits
    assert mask[top].mean() > 0.5  # the planes follow it: mostly "ground"
    mask_x, height_x = segment_ground(pts, params, exclude=top)
    assert not mask_x[top].any()
    assert np.median(height_x[top]) == pytest.approx(0.3, abs=0.05)
    assert mask_x[~top].mean() > 0.99
    with pytest.raises(ValueError, match="exclude"):
        segment_ground(pts, params, exclude=top[:10])


def test_too_few_returns_for_a_sphere_sit_behind_their_centroid_along_the_ray() -> None:
    P = np.array([[30.0, 0.1, -1.5], [30.0, -0.1, -1.5]])
    c, R, rms, cov = behind_centroid(P, 0.3, 0.1, 0.05)
    # returns 0.1 m either side of the ray lie sqrt(0.3^2 - 0.1^2) in front of the centre
    depth = np.sqrt(0.3**2 - 0.1**2)
    assert c[:2] == pytest.approx([30.0 + depth, 0.0]) and R == 0.3 and rms == 0.0
    assert cov[:2, :2] == pytest.approx(np.diag([0.1**2, 0.05**2]))
    P2 = P @ np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # at 90 deg
    c2, _, _, cov2 = behind_centroid(P2, 0.3, 0.1, 0.05)
    assert c2[:2] == pytest.approx([0.0, 30.0 + depth], abs=1e-12)
    assert cov2[:2, :2] == pytest.approx(np.diag([0.05**2, 0.1**2]), abs=1e-12)


def test_a_far_rock_of_two_returns_is_found_on_its_range_drop() -> None:
    # an OS1-128 (0.35 deg rings) puts two returns on a 0.6 m rock at 45 m: below every
    # cluster size but min_points_tall, which their range drop (a body standing up) allows
    model = PRESETS["OS1-128"]
    c = np.array([45.0, 2.0, 0.15])
    scene = LidarScene([plane_mesh(0.0), sphere_mesh(c, 0.3, 1, subdivisions=3)])
    res = LidarRenderer(scene, model).render_full(
        se3(t=[0, 0, H_M]), rng=np.random.default_rng(0), truth=False
    )
    (det,) = detect_rocks(res.scan, model)
    assert len(det.support) == 2 and (res.labels[det.support] == 1).all()
    assert np.hypot(*(det.centre[:2] - c[:2])) < 0.2
    assert detect_rocks(res.scan, model, ExtractParams(min_points_tall=99)) == []
    assert detect_rocks(res.scan, model, ExtractParams(drop_width_m=0.0)) == []


def _ring_at(model, rho_m: float, h_m: float = H_M) -> int:
    """The ring whose beam meets flat ground ``h_m`` below the sensor nearest ``rho_m``."""
    return int(np.argmin(np.abs(model.elevation_rad + math.atan2(h_m, rho_m))))


@pytest.mark.parametrize(
    ("preset", "rho_m", "sparse"),
    [("paper", 45.0, False), ("paper", 70.0, False), ("OS1-128", 45.0, True),
     ("OS1-128", 15.0, False), ("VLP-16", 10.0, True)],
)  # fmt: skip
def test_where_two_returns_may_make_a_rock_follows_the_beam_table(preset, rho_m, sparse) -> None:
    # the paper preset's rings crowd toward the horizon (ground intercepts in a geometric
    # series), so a 0.4 m body spans more than two of them at any range; the OS1-128's are
    # uniform (0.35 deg) and thin out far away; the VLP-16's 2 deg are sparse already at 10 m
    model = PRESETS[preset]
    ring = np.array([_ring_at(model, rho_m)])
    n = expected_rings(model, ring, np.array([rho_m]), ExtractParams().tall_rock_m)[0]
    assert (n < 2.0) == sparse
    step = np.diff(model.elevation_rad)[ring[0]]
    assert n == pytest.approx(0.4 / (rho_m * step), rel=0.2)  # the local spacing, not a mean


def test_the_window_maximum_is_the_brute_force_maximum_around_the_ring() -> None:
    rng = np.random.default_rng(7)
    B, C, n = 5, 64, 200
    image = np.full((B, C), np.nan)
    ring, col = rng.integers(0, B, n), rng.integers(0, C, n).astype(np.intp)
    image[ring, col] = rng.uniform(1.0, 80.0, n)
    image[2] = np.nan  # a ring without returns: -inf on both sides
    ring[:5] = 2
    reach = rng.integers(1, C // 4 + 1, n).astype(np.intp)
    got = _window_max(image, reach, ring, col)
    filled = np.where(np.isnan(image), -np.inf, image)
    for i in range(n):
        after = filled[ring[i], (col[i] + np.arange(1, reach[i] + 1)) % C].max()
        before = filled[ring[i], (col[i] - np.arange(1, reach[i] + 1)) % C].max()
        assert (got[0, i], got[1, i]) == (after, before), i
    assert np.all(got[:, :5] == -np.inf)
