"""A paper-like synthetic dataset: a planned path, rocks, odometry, ideal range/bearing, scans.

No simulator: the path is integrated kinematically (constant speed, rate-limited steering
towards waypoints, no slip), so estimators can be developed and tested on the seed paper's
scenario without the dynamics and LIDAR packages. What it models, after the paper's Sec. III-IV:

- path: start (0, 0) heading north, 38 m/h, through waypoints that bend around the straight
  line to the target (100, 350) m, as in the paper's Fig. 3 (about 370 m, ~580 epochs at 60 s);
- rocks: ``site.rocks.count`` rocks uniform over the site, at least ``clearance_m`` from the path;
- odometry (``sensors.odometry``, ``sensors.imu``): per sample of ``period_s``, distance = true
  arc length + N(0, sigma_d) (no slip); IMU yaw ``"increment"``: a random walk started from the
  IMU's own reading at t = 0 (a reference sample with dt = 0: true heading + N(0, sigma_psi)),
  each sample adds the true increment + N(0, sigma_psi); ``"absolute"``: true heading +
  N(0, sigma_psi);
- ideal observations (the paper's sensor): every rock centre within [min_range, max_range] of
  the LIDAR (planar position = the rover's), range + N(0, sigma_r), bearing + N(0, sigma_beta),
  no occlusion; ``Frame.observations`` holds the same list (nothing is extracted here); the
  true rock ids go to the truth stream (``FrameTruth``), never into the observations;
- scans (optional): a level LIDAR ``lidar_height_m`` above a sinusoidal relief with spherical
  rocks, ray-marched in numpy (rings x azimuths), undistorted (time_offset = 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import Lidar, Scenario
from .dataset import Frame, InMemoryDataset
from .geometry import se3_from_planar, wrap_angle
from .records import FrameTruth, Landmark, OdometryStep, RangeBearing, Scan, Trajectory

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


def ideal_range_bearing(
    q: np.ndarray,
    rocks: tuple[Landmark, ...],
    t: float,
    lid: Lidar,
    rng: np.random.Generator,
    noise_free: bool = False,
) -> tuple[tuple[RangeBearing, ...], tuple[int, ...]]:
    """The paper's ideal sensor: every rock centre within ``lid``'s range gate, with Gaussian
    range/bearing noise of sigma_r, sigma_beta (none if ``noise_free``); the reported
    covariance is always the sensor's. Returns the observations and, apart (truth), the rock
    id of each."""
    sigma_r, sigma_b = lid.sigma_r_m, np.deg2rad(lid.sigma_beta_deg)
    cov_sigma = (sigma_r, sigma_b)
    if noise_free:
        sigma_r = sigma_b = 0.0
    min_range, max_range = lid.min_range_m, lid.max_range_m
    if not rocks:
        return (), ()
    c = np.array([r.centre[:2] for r in rocks])
    d = c - q[:2]
    rng_true = np.hypot(d[:, 0], d[:, 1])
    vis = np.flatnonzero((rng_true >= min_range) & (rng_true <= max_range))
    cov = np.diag([cov_sigma[0] ** 2, cov_sigma[1] ** 2])
    noise = rng.standard_normal((len(vis), 2)) * [sigma_r, sigma_b]
    out = []
    for k, i in enumerate(vis):
        b = np.arctan2(d[i, 1], d[i, 0]) - q[2]
        out.append(
            RangeBearing(
                t=t,
                range=float(rng_true[i] + noise[k, 0]),
                bearing=float(wrap_angle(b + noise[k, 1])),
                covariance=cov,
            )
        )
    return tuple(out), tuple(int(rocks[i].id) for i in vis)


def render_scan(
    q: np.ndarray,
    t: float,
    rocks: tuple[Landmark, ...],
    relief: Relief,
    lidar_height_m: float,
    n_rings: int = 16,
    n_azimuth: int = 360,
    elevation_deg: tuple[float, float] = (-30.0, 10.0),
    max_range_m: float = 80.0,
    min_range_m: float = 0.5,
    sigma_r_m: float = 0.0,
    rng: np.random.Generator | None = None,
) -> tuple[Scan, np.ndarray]:
    """A level LIDAR at planar pose q over the relief and spherical rocks (ray marching).
    Returns the scan and, apart (truth), each point's label (0 ground, k rock k)."""
    z0 = float(relief.height(np.array(q[0]), np.array(q[1]))) + lidar_height_m
    el = np.deg2rad(np.linspace(*elevation_deg, n_rings))
    az = np.linspace(-np.pi, np.pi, n_azimuth, endpoint=False)
    E, A = np.meshgrid(el, az, indexing="ij")
    ring = np.repeat(np.arange(n_rings), n_azimuth).astype(np.uint16)
    dirs_l = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
    c, s = np.cos(q[2]), np.sin(q[2])
    dirs = dirs_l @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]).T
    origin = np.array([q[0], q[1], z0])
    steps = np.arange(min_range_m, max_range_m + 0.5, 0.5)
    hit_t = np.full(len(dirs), np.inf)
    down = np.flatnonzero(dirs[:, 2] < 0.05)
    P = origin + steps[None, :, None] * dirs[down, None, :]
    above = P[..., 2] - relief.height(P[..., 0], P[..., 1]) > 0
    first = np.argmax(~above, axis=1)
    ok = ~above[np.arange(len(down)), first] & (first > 0)
    lo, hi = steps[first[ok] - 1], steps[first[ok]]
    d = dirs[down[ok]]
    for _ in range(12):  # bisection on the height difference
        mid = 0.5 * (lo + hi)
        p = origin + mid[:, None] * d
        a = p[:, 2] - relief.height(p[:, 0], p[:, 1]) > 0
        lo, hi = np.where(a, mid, lo), np.where(a, hi, mid)
    hit_t[down[ok]] = 0.5 * (lo + hi)
    label = np.zeros(len(dirs), np.uint32)
    for rk in rocks:
        cz = float(relief.height(np.array(rk.centre[0]), np.array(rk.centre[1])))
        oc = origin - np.array([rk.centre[0], rk.centre[1], cz])
        if np.linalg.norm(oc) > max_range_m + rk.radius:
            continue
        b = dirs @ oc
        disc = b * b - (oc @ oc - rk.radius**2)
        tt = -b - np.sqrt(np.maximum(disc, 0.0))
        closer = (disc > 0) & (tt > min_range_m) & (tt < hit_t)
        hit_t[closer], label[closer] = tt[closer], rk.id
    keep = np.isfinite(hit_t) & (hit_t <= max_range_m)
    r = hit_t[keep]
    if sigma_r_m > 0 and rng is not None:
        r = r + sigma_r_m * rng.standard_normal(len(r))
    pts = (dirs_l[keep] * r[:, None]).astype(np.float32)
    n = len(pts)
    scan = Scan(
        t=t,
        points=pts,
        intensity=np.ones(n, np.float32),
        ring=ring[keep],
        time_offset=np.zeros(n, np.float32),
    )
    return scan, label[keep]


def synthetic_dataset(
    scenario: Scenario | None = None,
    *,
    seed: int = 0,
    waypoints=PAPER_WAYPOINTS,
    rocks: tuple[Landmark, ...] | None = None,
    n_epochs: int | None = None,
    noise_free: bool = False,
    scans: bool = False,
    relief: Relief = Relief(),
    scan_kwargs: dict | None = None,
    max_rate_deg_s: float = 0.05,
) -> InMemoryDataset:
    """The paper-like dataset of ``scenario`` (default the paper's), seeded; see module doc."""
    sc = scenario or Scenario()
    rng = np.random.default_rng(seed)
    odo, imu, lid = sc.sensors.odometry, sc.sensors.imu, sc.sensors.lidar
    speed = sc.mission.v0_m_per_h / 3600.0
    dt = min(1.0, odo.period_s, lid.period_s)
    t_max = (n_epochs * lid.period_s) if n_epochs else 3.0e5
    times, fine = waypoint_path(
        sc.mission.start_m,
        np.deg2rad(sc.mission.start_heading_deg),
        tuple(waypoints),
        speed,
        dt,
        np.deg2rad(max_rate_deg_s),
        t_max,
    )
    if rocks is None:
        rocks = scatter_rocks(
            sc.site.rocks.count,
            sc.site.extent_m,
            fine[:, :2],
            rng,
            diameter_m=(sc.site.rocks.min_diameter_m, sc.site.rocks.max_diameter_m),
        )
    arc = np.r_[0.0, np.cumsum(np.hypot(*np.diff(fine[:, :2], axis=0).T))]
    yaw_unwrapped = np.unwrap(fine[:, 2])

    def at(t: float) -> int:
        return int(round(t / dt))

    s_d = 0.0 if noise_free else odo.sigma_d_m
    s_y = 0.0 if noise_free else np.deg2rad(imu.sigma_yaw_deg)
    n_frames = int(times[-1] // lid.period_s) + 1
    if n_epochs:
        n_frames = min(n_frames, n_epochs + 1)
    t_end = (n_frames - 1) * lid.period_s
    yaw_meas = fine[0, 2] + s_y * rng.standard_normal()  # the IMU's reading at t = 0
    steps = [OdometryStep(t=0.0, dt=0.0, distance=0.0, yaw=float(wrap_angle(yaw_meas)))]
    for j in range(1, int(round(t_end / odo.period_s)) + 1):
        ta, tb = (j - 1) * odo.period_s, j * odo.period_s
        ia, ib = at(ta), at(tb)
        dist = arc[ib] - arc[ia] + s_d * rng.standard_normal()
        if imu.yaw_mode == "increment":
            yaw_meas = (
                yaw_meas + (yaw_unwrapped[ib] - yaw_unwrapped[ia]) + s_y * rng.standard_normal()
            )
        else:
            yaw_meas = fine[ib, 2] + s_y * rng.standard_normal()
        steps.append(
            OdometryStep(
                t=tb, dt=odo.period_s, distance=float(dist), yaw=float(wrap_angle(yaw_meas))
            )
        )
    kw = dict(scan_kwargs or {})
    frames, truth, truths = [], [], []
    k_odo = 0
    for k in range(n_frames):
        t = k * lid.period_s
        q = fine[at(t)]
        truth.append(q)
        mine = []
        while k_odo < len(steps) and steps[k_odo].t <= t + 1e-9:
            mine.append(steps[k_odo])
            k_odo += 1
        obs, ids = ideal_range_bearing(q, rocks, t, lid, rng, noise_free)
        scan = labels = None
        if scans:
            kw.setdefault("max_range_m", lid.max_range_m)
            scan, labels = render_scan(q, t, rocks, relief, sc.rover.lidar_height_m, rng=rng, **kw)
        T_q = se3_from_planar(q[0:1], q[1:2], q[2:3])[0]
        truths.append(FrameTruth(k, T_q, ids, ids, labels))
        frames.append(
            Frame(
                index=k,
                t=t,
                odometry=tuple(mine),
                observations=obs,
                ideal_observations=obs,
                scan=scan,
            )
        )
    truth = np.array(truth)
    T = se3_from_planar(truth[:, 0], truth[:, 1], truth[:, 2])
    mount = np.eye(4)
    mount[2, 3] = sc.rover.lidar_height_m
    return InMemoryDataset(
        frames=tuple(frames),
        odometry_steps=tuple(steps),
        truth=Trajectory(times=np.array([f.t for f in frames]), poses=T),
        rocks=tuple(rocks),
        mount=mount,
        source_scenario=sc,
        truths=tuple(truths),
    )


def square_loop_dataset(
    side_m: float = 10.0,
    step_m: float = 1.0,
    scenario: Scenario | None = None,
    seed: int = 0,
    noise_free: bool = True,
) -> InMemoryDataset:
    """A square loop, counter-clockwise from the origin heading east: straight legs of
    ``step_m`` samples and 90 deg turns in place (one sample of zero distance), an odometry
    sample and a LIDAR epoch every step, eight landmarks around the square (ids 1..8)."""
    sc = scenario or Scenario()
    rng = np.random.default_rng(seed)
    period = 60.0
    h = side_m / 2
    rocks = tuple(
        Landmark(id=i + 1, centre=np.array([x, y, 0.2]), radius=0.3)
        for i, (x, y) in enumerate(
            [
                (-3, -3),
                (h, -4),
                (side_m + 3, -3),
                (side_m + 4, h),
                (side_m + 3, side_m + 3),
                (h, side_m + 4),
                (-3, side_m + 3),
                (-4, h),
            ]
        )
    )
    states = [np.zeros(3)]
    for leg in range(4):
        psi = leg * np.pi / 2
        for _ in range(int(round(side_m / step_m))):
            x, y, _ = states[-1]
            states.append(np.array([x + step_m * np.cos(psi), y + step_m * np.sin(psi), psi]))
        if leg < 3:
            states.append(np.array([*states[-1][:2], psi + np.pi / 2]))
    imu, lid = sc.sensors.imu, sc.sensors.lidar
    s_d = 0.0 if noise_free else sc.sensors.odometry.sigma_d_m
    s_y = 0.0 if noise_free else np.deg2rad(imu.sigma_yaw_deg)
    yaw_meas = s_y * rng.standard_normal()  # the IMU's reading at t = 0 (a reference sample)
    frames, steps, truths = [], [OdometryStep(0.0, 0.0, 0.0, float(yaw_meas))], []
    for k, q in enumerate(states):
        t = k * period
        odo: tuple[OdometryStep, ...] = (steps[0],) if k == 0 else ()
        if k:
            prev = states[k - 1]
            d = float(np.hypot(*(q[:2] - prev[:2]))) + s_d * rng.standard_normal()
            if imu.yaw_mode == "increment":
                yaw_meas += q[2] - prev[2] + s_y * rng.standard_normal()
            else:
                yaw_meas = q[2] + s_y * rng.standard_normal()
            odo = (OdometryStep(t=t, dt=period, distance=d, yaw=float(wrap_angle(yaw_meas))),)
            steps.extend(odo)
        obs, ids = ideal_range_bearing(q, rocks, t, lid, rng, noise_free)
        frames.append(Frame(index=k, t=t, odometry=odo, observations=obs, ideal_observations=obs))
        truths.append(FrameTruth(k, se3_from_planar(q[0:1], q[1:2], q[2:3])[0], ids, ids))
    S = np.array(states)
    T = se3_from_planar(S[:, 0], S[:, 1], S[:, 2])
    return InMemoryDataset(
        frames=tuple(frames),
        odometry_steps=tuple(steps),
        truth=Trajectory(times=np.arange(len(S)) * period, poses=T),
        rocks=rocks,
        source_scenario=sc,
        truths=tuple(truths),
    )
