"""A kinematic traverse: the paper-like synthetic scenario without the dynamics.

What the synthetic dataset (roverslam/synthetic.py) simulates, after the seed paper's
Sec. III-IV, so estimators can be developed and tested without the terramechanics and the
LIDAR renderer:

- path: constant speed, rate-limited steering towards waypoints, no slip, each step an exact
  circular arc; by default through waypoints that bend around the straight line to the target
  (100, 350) m, as in the paper's Fig. 3;
- rocks: ``n`` rocks uniform over the site, at least ``clearance_m`` plus their radius from
  the path;
- relief: a sum of sinusoids (the ground the synthetic scans see);
- odometry: per sample of ``period_s``, distance = true arc length + N(0, sigma_d) (no slip);
  IMU yaw ``"increment"``: a random walk started from the IMU's own reading at t = 0 (a
  reference sample with dt = 0: true heading + N(0, sigma_psi)), each sample adds the true
  increment + N(0, sigma_psi); ``"absolute"``: true heading + N(0, sigma_psi).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from roverslam.datasets.geometry import wrap_angle
from roverslam.datasets.records import Landmark, OdometryStep

PAPER_WAYPOINTS = ((0.0, 60.0), (55.0, 170.0), (70.0, 260.0), (100.0, 350.0))


@dataclass(frozen=True, slots=True)
class Relief:
    """Terrain relief for synthetic scans: a sum of sinusoids (height [m] at (x, y) [m])."""

    amplitude_m: float = 0.4
    wavelengths_m: tuple[float, ...] = (37.0, 17.0, 9.0)
    seed: int = 7

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        rng = np.random.default_rng(self.seed)
        z = np.zeros(np.broadcast(x, y).shape)
        for lam in self.wavelengths_m:
            a = rng.uniform(0.0, 2 * np.pi)
            ph = rng.uniform(0.0, 2 * np.pi)
            k = 2 * np.pi / lam
            z += (
                self.amplitude_m
                * (lam / self.wavelengths_m[0]) ** 0.5
                * np.sin(k * (np.cos(a) * x + np.sin(a) * y) + ph)
            )
        return z


def waypoint_path(
    start: tuple[float, float],
    heading: float,
    waypoints: tuple[tuple[float, float], ...],
    speed_m_s: float,
    dt_s: float,
    max_rate_rad_s: float,
    t_max_s: float,
    gain: float = 0.02,
) -> tuple[np.ndarray, np.ndarray]:
    """Times (N,) and planar states (N, 3): constant speed, yaw rate = clip(gain * heading error).

    Each step is an exact circular arc; the run ends at the last waypoint or ``t_max_s``.
    """
    x, y, psi = float(start[0]), float(start[1]), float(heading)
    out, wp = [(x, y, psi)], 0
    n_max = int(np.ceil(t_max_s / dt_s))
    for _ in range(n_max):
        gx, gy = waypoints[wp]
        if np.hypot(gx - x, gy - y) < 2.0 * speed_m_s * dt_s + 0.5:
            wp += 1
            if wp == len(waypoints):
                break
            gx, gy = waypoints[wp]
        err = float(wrap_angle(np.arctan2(gy - y, gx - x) - psi))
        w = float(np.clip(err * gain, -max_rate_rad_s, max_rate_rad_s))
        ds = speed_m_s * dt_s
        dpsi = w * dt_s
        chord = ds if abs(dpsi) < 1e-12 else 2.0 * ds / dpsi * np.sin(dpsi / 2.0)
        x += chord * np.cos(psi + dpsi / 2.0)
        y += chord * np.sin(psi + dpsi / 2.0)
        psi = float(wrap_angle(psi + dpsi))
        out.append((x, y, psi))
    states = np.array(out)
    return np.arange(len(states)) * dt_s, states


def scatter_rocks(
    n: int,
    extent: tuple[float, float, float, float],
    path_xy: np.ndarray,
    rng: np.random.Generator,
    clearance_m: float = 2.0,
    diameter_m: tuple[float, float] = (0.4, 2.0),
) -> tuple[Landmark, ...]:
    """``n`` rocks uniform over ``extent``, at least ``clearance_m`` + radius from the path."""
    x0, x1, y0, y1 = extent
    sub = path_xy[:: max(1, len(path_xy) // 2000)]
    rocks: list[Landmark] = []
    while len(rocks) < n:
        c = rng.uniform([x0, y0], [x1, y1], size=(4 * n, 2))
        r = 0.5 * rng.uniform(*diameter_m, size=4 * n)
        d = np.min(np.linalg.norm(c[:, None, :] - sub[None, :, :], axis=2), axis=1)
        for ci, ri in zip(c[d > clearance_m + r], r[d > clearance_m + r], strict=True):
            if len(rocks) == n:
                break
            rocks.append(
                Landmark(
                    id=len(rocks) + 1, centre=np.array([ci[0], ci[1], 0.5 * ri]), radius=float(ri)
                )
            )
    return tuple(rocks)


def kinematic_odometry(
    states: np.ndarray,
    dt_s: float,
    t_end_s: float,
    period_s: float,
    sigma_d_m: float,
    sigma_yaw_rad: float,
    yaw_mode: str,
    rng: np.random.Generator,
) -> tuple[OdometryStep, ...]:
    """The IMU's reference sample at t = 0, then a sample every ``period_s`` up to ``t_end_s``,
    from the dense planar states (N, 3) sampled every ``dt_s`` (see the module doc)."""
    arc = np.r_[0.0, np.cumsum(np.hypot(*np.diff(states[:, :2], axis=0).T))]
    yaw_unwrapped = np.unwrap(states[:, 2])

    def at(t: float) -> int:
        return int(round(t / dt_s))

    yaw_meas = states[0, 2] + sigma_yaw_rad * rng.standard_normal()  # the IMU's reading at t = 0
    steps = [OdometryStep(t=0.0, dt=0.0, distance=0.0, yaw=float(wrap_angle(yaw_meas)))]
    for j in range(1, int(round(t_end_s / period_s)) + 1):
        ta, tb = (j - 1) * period_s, j * period_s
        ia, ib = at(ta), at(tb)
        dist = arc[ib] - arc[ia] + sigma_d_m * rng.standard_normal()
        if yaw_mode == "increment":
            yaw_meas = (
                yaw_meas
                + (yaw_unwrapped[ib] - yaw_unwrapped[ia])
                + sigma_yaw_rad * rng.standard_normal()
            )
        else:
            yaw_meas = states[ib, 2] + sigma_yaw_rad * rng.standard_normal()
        steps.append(
            OdometryStep(t=tb, dt=period_s, distance=float(dist), yaw=float(wrap_angle(yaw_meas)))
        )
    return tuple(steps)
