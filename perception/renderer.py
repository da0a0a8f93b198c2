"""The LIDAR renderer: one sweep of a ``LidarModel`` raycast in a ``LidarScene`` -> ``Scan``.

Per sweep (every effect seeded through ``rng`` and switchable on the model):

1. Ray directions from the beam table, with per-beam angular jitter (each beam's elevation and
   azimuth pointing error, N(0, sigma_angle), drawn once per sweep).
2. Pose: a fixed ``T_world_lidar``, or, with a ``Trajectory`` and ``motion_distortion`` on,
   each column cast from the pose interpolated at its firing time (linear in position,
   slerp in rotation). The sensor reports each point in its frame *at the firing time*, so a
   moving sensor's cloud is skewed; ``RenderResult.undistorted`` is the same returns expressed
   in the frame at the sweep start ``t`` (the truth a deskewing method should recover).
3. Open3D ``cast_rays``; misses and returns outside [min_range, max_range] are dropped.
   Steps 1 and 4-5 run on as many threads as the cast (``nthreads``), with the same bits.
4. Intensity, a Lambertian return over range squared (the LIDAR equation, e.g. Jelalian 1992,
   "Laser Radar Systems"): I = albedo * cos(incidence) * (r_ref / r)^2, clipped to [0, 1],
   with r_ref = 10 m. Returns below ``min_intensity``, steeper than
   ``grazing_max_incidence_deg`` or lost at random (``dropout_prob``) are dropped.
5. Gaussian range noise N(0, sigma_r) on the range; the point is the nominal (un-jittered)
   direction times the measured range, as a real sensor reports it.
"""

from __future__ import annotations

import math
import os
import threading
import weakref
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from roverslam.datasets.records import Scan, Trajectory
from scipy.spatial.transform import Rotation

from . import raykernels as rk
from .lidar import LidarModel, beam_angles, ray_times
from .scene import LidarScene

Array = NDArray[np.float64]
R_REF_M = 10.0  # intensity normalisation range [m]
# the fewest rays per thread worth a helper: handing work to another thread costs a wake-up
MIN_PART_RAYS = 8192
# the rays of a chunk the threads take in turn (of the rays and of the returns): a chunk's
# arrays fit in the core's L2, and a thread that starts late takes fewer
CHUNK_RAYS = 4096


@dataclass(frozen=True, slots=True)
class RenderResult:
    """A scan plus its truth: each point's label, the undistorted points, the noise-free ranges."""

    scan: Scan
    labels: NDArray[np.uint32]  # (N,) per scan point: 0 ground, k rock k (truth stream)
    undistorted: NDArray[np.float32]  # (N, 3) [m], returns in the lidar frame at scan.t
    range_true_m: NDArray[np.float32]  # (N,) [m], noise-free range along the jittered ray


def interpolate_poses(traj: Trajectory, times: Array) -> Array:
    """(M, 4, 4) poses of ``traj`` at ``times`` [s]: linear position, slerp rotation; held
    constant outside the trajectory's time span."""
    tt = np.clip(np.asarray(times, dtype=np.float64), traj.times[0], traj.times[-1])
    out = np.zeros((len(tt), 4, 4))
    out[:, 3, 3] = 1.0
    if len(tt) == 0:
        return out
    times_k, pos_k, R_k, terms = _slerp_keys(traj, tt)
    for k in range(3):
        out[:, k, 3] = np.interp(tt, times_k, pos_k[:, k])
    if terms is None:
        out[:, :3, :3] = R_k[0]
        return out
    R9k, RK9k, RK29k, theta = terms
    j = np.clip(np.searchsorted(times_k, tt, side="right") - 1, 0, len(times_k) - 2)
    f = (tt - times_k[j]) / (times_k[j + 1] - times_k[j])
    ang = f * theta[j]
    # R_j + sin * RK_j + (1 - cos) * RK2_j, laid out (9, M) so that numpy's inner loops run
    # over the M poses (over a 3 x 3 block each, they cost more than the arithmetic)
    R9, RK9, RK29 = (A.T[:, j] for A in (R9k, RK9k, RK29k))
    out[:, :3, :3] = (R9 + np.sin(ang) * RK9 + (1.0 - np.cos(ang)) * RK29).T.reshape(-1, 3, 3)
    return out


def _slerp_keys(traj: Trajectory, tt: Array) -> tuple:
    """The key poses of ``traj`` around the (clipped, non-empty) times ``tt``: their times
    (K,), positions (K, 3) and rotations (K, 3, 3), and the slerp's terms per key interval, None
    for one key: R_j, R_j [w_j]x and R_j [w_j]x^2 as (K-1, 9) rows and |w_j| (K-1,), w_j the
    rotation vector from key j to key j + 1 (Rodrigues: R_j exp(f [w_j]x) at fraction f)."""
    # only the key poses around the queried span (a sweep is short, trajectories are long)
    lo = max(int(np.searchsorted(traj.times, tt.min(), side="right")) - 1, 0)
    hi = min(int(np.searchsorted(traj.times, tt.max(), side="left")) + 1, len(traj))
    times_k, poses_k = traj.times[lo:hi], traj.poses[lo:hi]
    R = poses_k[:, :3, :3]
    if len(times_k) == 1:
        return times_k, poses_k[:, :3, 3], R, None
    w = _rotvecs(np.swapaxes(R[:-1], 1, 2) @ R[1:])  # (K-1, 3)
    theta = np.linalg.norm(w, axis=1)
    axis = w / np.where(theta > 0, theta, 1.0)[:, None]
    K = np.zeros((len(w), 3, 3))  # [axis]x per key interval (a sweep spans one or two)
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = axis[:, 2], -axis[:, 1], axis[:, 0]
    RK, RK2 = R[:-1] @ K, R[:-1] @ K @ K
    terms = tuple(np.ascontiguousarray(A.reshape(len(A), 9)) for A in (R[:-1], RK, RK2))
    return times_k, poses_k[:, :3, 3], R, (*terms, theta)


def _rotvecs(M: Array) -> Array:
    """(K, 3) rotation vectors of the (K, 3, 3) rotation matrices ``M``, as scipy's
    ``Rotation.from_matrix(M).as_rotvec()``. scipy checks that each matrix is orthogonal (and
    re-orthogonalises one that is not) unless told they are valid, and the check is most of the
    call; it is made here instead, stricter than scipy's (|M M^T - I| <= 1e-13 against its
    1e-12, and det > 0), and scipy's skipped when it passes: the same result."""
    dev = np.abs(M @ np.swapaxes(M, 1, 2) - np.eye(3)).max(initial=0.0)
    valid = dev <= 1e-13 and bool(np.all(np.linalg.det(M) > 0))
    return Rotation.from_matrix(M, assume_valid=valid).as_rotvec()


class LidarRenderer:
    """Renders sweeps of ``model`` in ``scene``; precomputes the beam geometry once.

    ``nthreads``: Open3D's casting threads, and the threads the ray generation and the
    returns run on, this one and helpers from a shared pool taking chunks of the work in turn
    (0: every core this process may run on; 1: this thread alone, in one part). The scan's
    bits do not depend on it.
    A renderer renders one sweep at a time (its ray buffers are its own): one per thread.
    """

    def __init__(self, scene: LidarScene, model: LidarModel, nthreads: int = 0) -> None:
        self.scene, self.model, self.nthreads = scene, model, nthreads
        C, B = model.columns, model.n_beams
        el, az = beam_angles(model)
        self._el = el.reshape(C, B)
        self._az = az.reshape(C, B)
        ce = np.cos(self._el)
        self._dirs_flat = (
            np.stack([ce * np.cos(self._az), ce * np.sin(self._az), np.sin(self._el)], axis=-1)
            .astype(np.float32)
            .reshape(-1, 3)
        )
        self._cos_az = np.cos(self._az).astype(np.float32)
        self._sin_az = np.sin(self._az).astype(np.float32)
        self._ring = np.tile(np.arange(B, dtype=np.uint16), C)
        self._time = ray_times(model).astype(np.float32)
        self._rays = np.empty((C * B, 6), dtype=np.float32)
        self._cos_graze = math.cos(math.radians(model.grazing_max_incidence_deg))
        self._beam_tables = (self._dirs_flat, self._ring, self._time)
        # the kept rays and their intensities, each chunk's packed from the chunk's first ray
        self._kept = (np.empty(C * B, np.int32), np.empty(C * B, np.float32))
        self._parts = nthreads if nthreads > 0 else _cores()
        self._chunk_cols = max(1, CHUNK_RAYS // B)  # columns of a chunk of rays
        self._fx = {random: self._effects_template(random) for random in (False, True)}
        self._uniform: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    def _beam_factors(self, rng: np.random.Generator | None):
        """cos/sin of each beam's elevation and of its azimuth error, with this sweep's jitter
        (each beam's pointing error drawn once per sweep)."""
        m = self.model
        el, da = m.elevation_rad, np.zeros(m.n_beams)
        if m.angular_jitter and m.sigma_angle_rad > 0 and rng is not None:
            de, da = rng.normal(0.0, m.sigma_angle_rad, (2, m.n_beams))
            el = el + de
        f32 = np.float32
        return (
            np.cos(el).astype(f32),
            np.sin(el).astype(f32),
            np.cos(da).astype(f32),
            np.sin(da).astype(f32),
        )

    def render(
        self, pose: Array | Trajectory, t: float = 0.0, rng: np.random.Generator | None = None
    ) -> Scan:
        """One sweep starting at mission time ``t`` from ``T_world_lidar`` (4, 4) or from a
        ``Trajectory`` of T_world_lidar; ``rng`` None renders without random effects."""
        return self.render_full(pose, t, rng, truth=False).scan

    def _poses(self, pose: Array | Trajectory, t: float) -> tuple[Array, Array]:
        """(K, 4, 4) pose of each column (K = C, moving) or of all (K = 1, static), and the
        sweep's reference pose: column 0 fires at ``t``, so its pose is the reference."""
        if isinstance(pose, Trajectory) and self.model.motion_distortion:
            T_cols = interpolate_poses(pose, t + self.model.column_times())
            return T_cols, T_cols[0]
        if isinstance(pose, Trajectory):
            T_ref = interpolate_poses(pose, np.array([t]))[0]
        else:
            T_ref = np.asarray(pose, dtype=np.float64)
        return T_ref[None], T_ref

    def _effects(self, rng: np.random.Generator | None) -> rk.Effects:
        """The sweep's return effects; the random ones keyed from ``rng`` (same seed, same
        bits), off without it."""
        if rng is None:
            return self._fx[False]
        keys = rng.integers(0, 2**63, size=2, dtype=np.uint64)
        return self._fx[True]._replace(drop_key=keys[0], noise_key=keys[1])

    def _effects_template(self, random: bool) -> rk.Effects:
        """The sweep's effects, typed for the kernels, with or without a generator (keys 0)."""
        m = self.model
        drop = m.dropout and m.dropout_prob > 0 and random
        noisy = m.range_noise and m.sigma_r_m > 0 and random
        return rk.Effects(
            rmin=np.float32(m.min_range_m),
            rmax=np.float32(m.max_range_m),
            cos_graze=np.float32(self._cos_graze if m.grazing_dropout else 0.0),
            min_intensity=np.float32(m.min_intensity if m.intensity_dropout else 0.0),
            r_ref2=np.float32(R_REF_M**2),
            drop_thr=np.uint64(int(m.dropout_prob * 2**24) if drop else 0),
            drop_key=np.uint64(0),
            sigma_r=np.float32(m.sigma_r_m if noisy else 0.0),
            noise_key=np.uint64(0),
        )

    def _tables(self, scene: LidarScene) -> rk.Tables:
        """The kernels' tables: the scene's (the scene in use: SceneTiles swaps it) and the
        beams'."""
        uniform = self._uniform.get(scene)
        if uniform is None:
            uniform = self._uniform[scene] = uniform_labels(scene)
        return rk.Tables(
            scene.albedo_table,
            scene.label_table,
            scene.label_offsets,
            uniform,
            *self._beam_tables,
        )

    def render_full(
        self,
        pose: Array | Trajectory,
        t: float = 0.0,
        rng: np.random.Generator | None = None,
        truth: bool = True,
    ) -> RenderResult:
        """``render`` plus the undistorted points and the noise-free ranges (truth; the
        undistorted points are left empty when ``truth`` is False)."""
        scene, P, rays = self.scene, self._parts, self._rays
        C, B = self.model.columns, self.model.n_beams
        threads = min(P, max(1, C * B // MIN_PART_RAYS))
        state = np.zeros(2, np.int64)  # rays_in_chunks' counters
        if isinstance(pose, Trajectory) and self.model.motion_distortion:
            # a pose per column, each chunk interpolating its own columns' (as _poses would)
            tt = np.clip(t + self.model.column_times(), pose.times[0], pose.times[-1])
            times_k, pos_k, R_k, terms = _slerp_keys(pose, tt)
            terms = terms or (np.zeros((0, 9)),) * 3 + (np.zeros(0),)
            T_cols = np.zeros((C, 4, 4))
            T_cols[:, 3, 3] = 1.0
            R, o = np.empty((C, 3, 3), np.float32), np.empty((C, 3), np.float32)
            keys = (tt, times_k, pos_k, R_k, *terms, scene.origin, T_cols, R, o)
            beams = (self._cos_az, self._sin_az, *self._beam_factors(rng), R, o, rays)
            _in_chunks(rk.rays_in_chunks, (keys, beams, self._chunk_cols, state), threads)
            T_ref = T_cols[0]
        else:
            T_cols, T_ref = self._poses(pose, t)
            R = np.ascontiguousarray(T_cols[:, :3, :3], dtype=np.float32)
            o = np.ascontiguousarray(T_cols[:, :3, 3] - scene.origin, dtype=np.float32)
            beams = (self._cos_az, self._sin_az, *self._beam_factors(rng), R, o, rays)
            _in_chunks(rk.rays_in_chunks, (None, beams, self._chunk_cols, state), threads)
        # what the returns need but the hits, before the cast (the draws in the same order):
        # the Python between the cast and the returns runs on the caches the cast emptied
        fx = self._effects(rng)
        tables = self._tables(scene)
        frame = (truth, scene.origin - T_ref[:3, 3], T_ref[:3, :3])
        out = _returns(len(rays), truth)  # sized for every ray, cut to the first n after
        P = min(P, max(1, len(rays) // MIN_PART_RAYS))
        counters = np.zeros(4, np.int64), np.zeros(-(-len(rays) // CHUNK_RAYS), np.int64)
        hit = scene.cast_local(rays, self.nthreads)
        hits = rk.Hits(
            hit["t_hit"], hit["primitive_normals"], rays, hit["geometry_ids"], hit["primitive_ids"]
        )
        head = (hits, tables, fx, *frame)
        if P == 1:  # the two passes on this thread, in the renderer's buffers
            ray, inten = self._kept
            n = rk.select_returns(hits, tables, fx, 0, len(rays), ray, inten)
            rk.write_returns(*head, ray[:n], inten[:n], 0, out)
        else:  # chunks taken in turn by this thread and P - 1 helpers (returns_in_chunks)
            args = (*head, *self._kept, CHUNK_RAYS, *counters, out)
            n = int(_in_chunks(rk.returns_in_chunks, args, P))
        for a in out:  # shrunk in place (realloc): no copy, and the tail's memory released
            if len(a):
                a.resize((n, *a.shape[1:]), refcheck=False)
        scan = Scan(
            t=float(t),
            points=out.points,
            intensity=out.intensity,
            ring=out.ring,
            time_offset=out.time_offset,
        )
        undist = out.undistorted if truth else np.zeros((0, 3), np.float32)
        return RenderResult(scan, out.label, undist, out.r_true)


def uniform_labels(scene: LidarScene) -> NDArray[np.int64]:
    """(G,) int64 per geometry of ``scene``: the label all its triangles carry, or -1 where
    they differ (or it has none)."""
    out = np.full(len(scene.label_offsets), -1, np.int64)
    ends = [*scene.label_offsets[1:], len(scene.label_table) - 1]  # the table ends in a pad
    for g, (a, b) in enumerate(zip(scene.label_offsets, ends, strict=True)):
        labels = scene.label_table[a:b]
        if len(labels) and np.all(labels == labels[0]):
            out[g] = labels[0]
    return out


def _returns(n: int, truth: bool) -> rk.Returns:
    """Output buffers for ``n`` returns (the undistorted points only with ``truth``)."""
    return rk.Returns(
        points=np.empty((n, 3), np.float32),
        r_true=np.empty(n, np.float32),
        intensity=np.empty(n, np.float32),
        ring=np.empty(n, np.uint16),
        time_offset=np.empty(n, np.float32),
        label=np.empty(n, np.uint32),
        undistorted=np.empty((n if truth else 0, 3), np.float32),
    )


def _cores() -> int:
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


_POOL: ThreadPoolExecutor | None = None
_POOL_WORKERS = 0
_POOL_LOCK = threading.Lock()


def _in_chunks(kernel, args: tuple, threads: int):
    """``kernel(*args, last)`` on this thread (``last`` True) and on ``threads - 1`` threads of
    a shared pool (False), at once; this thread's result. ``kernel`` is a chunk kernel
    (``rk.rays_in_chunks``, ``rk.returns_in_chunks``): the threads take its chunks in turn and
    this thread returns when every chunk is done, without waiting for a helper that took none
    (it finds none left when it starts, and returns). The pool's threads sleep while they wait:
    numba's OpenMP threads spin after each parallel region, which took a core from the next
    ``cast_rays``."""
    if threads > 1:
        global _POOL, _POOL_WORKERS
        with _POOL_LOCK:
            if _POOL is None or _POOL_WORKERS < threads - 1:
                if _POOL is not None:
                    _POOL.shutdown(wait=False)  # its threads finish what they hold, then exit
                _POOL_WORKERS = max(threads, _cores()) - 1
                _POOL = ThreadPoolExecutor(_POOL_WORKERS, thread_name_prefix="roverslam-render")
            pool = _POOL
        for _ in range(threads - 1):
            pool.submit(kernel, *args, False)
    return kernel(*args, True)
