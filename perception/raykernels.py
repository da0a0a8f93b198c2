"""Numba kernels of the renderer: ray generation and the per-return effects, fused.

Pure functions of arrays (no state, no I/O). They exist because the naive numpy version spent
more time around ``cast_rays`` than inside it (the goal, benchmarks/bench_lidar.py: a full scan
within 1.25x the bare cast, 1.35x with a pose per column). Random numbers come from
counter-based splitmix64 streams (Steele, Lea & Flood 2014, "Fast splittable pseudorandom
number generators") whose keys the renderer draws from the caller's
``numpy.random.Generator``, so the same seed gives the same bits; each word gives two
Gaussians by Box-Muller (Box & Muller 1958) from two 24-bit uniforms (tails cut at 5.8 sigma).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

_TWO_PI = 2.0 * math.pi
_U24 = 1.0 / (1 << 24)


class Hits(NamedTuple):
    """What ``cast_rays`` returned for the R rays of one sweep."""

    t_hit: np.ndarray  # (R,) float32 [m] along the unit ray, inf on a miss
    normals: np.ndarray  # (R, 3) float32 unit normal of the triangle hit, world frame
    rays: np.ndarray  # (R, 6) float32 local-frame origin and world direction
    geometry: np.ndarray  # (R,) uint32 Open3D geometry id
    primitive: np.ndarray  # (R,) uint32 triangle index within that geometry


class Tables(NamedTuple):
    """Per-geometry and per-ray constants of the renderer and its scene."""

    albedo: np.ndarray  # (G,) float32 reflectance of each geometry
    label_table: np.ndarray  # (T,) uint32 label of every triangle, geometries concatenated
    label_offset: np.ndarray  # (G,) uint32 start of each geometry in ``label_table``
    dirs_nominal: np.ndarray  # (R, 3) float32 un-jittered beam directions, lidar frame
    ring: np.ndarray  # (R,) uint16 beam index of each ray
    time: np.ndarray  # (R,) float32 [s] firing time of each ray after the sweep start


class Effects(NamedTuple):
    """The sweep's return effects, typed as the kernel reads them (0 switches a cut off)."""

    rmin: np.float32  # [m] range gate
    rmax: np.float32  # [m]
    cos_graze: np.float32  # keep |cos incidence| >= this
    min_intensity: np.float32  # keep intensity >= this
    r_ref2: np.float32  # [m^2] intensity normalisation range, squared
    drop_thr: np.uint64  # drop a ray whose 24-bit word of ``drop_key`` is below this
    drop_key: np.uint64
    sigma_r: np.float32  # [m] Gaussian range noise
    noise_key: np.uint64


class Returns(NamedTuple):
    """Output buffers sized for every ray; the kernel fills the first n."""

    points: np.ndarray  # (R, 3) float32 [m], lidar frame at the firing time
    r_true: np.ndarray  # (R,) float32 [m] noise-free range
    intensity: np.ndarray  # (R,) float32
    ring: np.ndarray  # (R,) uint16
    time_offset: np.ndarray  # (R,) float32 [s]
    label: np.ndarray  # (R,) uint32 truth label
    truth_ref: np.ndarray  # (R or 0, 3) float64 [m] surface point from the reference pose's
    # position, world axes: the scene-local point (float32) plus ``truth_offset``


@nb.njit(cache=True)
def make_rays(cos_az, sin_az, ce, se, cd, sd, R, o, rays):  # pragma: no cover - numba
    """Fill ``rays`` (C*B, 6) float32 with local-frame origins and world directions.

    cos_az, sin_az: (C, B) nominal beam azimuths; ce, se: (B,) cos/sin of the (jittered)
    elevations; cd, sd: (B,) cos/sin of the azimuth jitter; R: (K, 3, 3) and o: (K, 3) the
    pose of each column (K = C, moving) or of all (K = 1, static).
    """
    C, B = cos_az.shape
    K = R.shape[0]
    for c in range(C):
        k = c if K > 1 else c - c
        # the column's pose in locals: the compiler cannot tell that ``rays`` does not alias
        # ``R`` and ``o``, and would reload them after every store
        r00, r01, r02 = R[k, 0, 0], R[k, 0, 1], R[k, 0, 2]
        r10, r11, r12 = R[k, 1, 0], R[k, 1, 1], R[k, 1, 2]
        r20, r21, r22 = R[k, 2, 0], R[k, 2, 1], R[k, 2, 2]
        o0, o1, o2 = o[k, 0], o[k, 1], o[k, 2]
        for b in range(B):
            ca = cos_az[c, b] * cd[b] - sin_az[c, b] * sd[b]
            sa = sin_az[c, b] * cd[b] + cos_az[c, b] * sd[b]
            x, y, z = ce[b] * ca, ce[b] * sa, se[b]
            i = c * B + b
            rays[i, 0], rays[i, 1], rays[i, 2] = o0, o1, o2
            rays[i, 3] = r00 * x + r01 * y + r02 * z
            rays[i, 4] = r10 * x + r11 * y + r12 * z
            rays[i, 5] = r20 * x + r21 * y + r22 * z


_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


@nb.njit(cache=True, inline="always")
def _splitmix(key, i):  # pragma: no cover - numba
    """Word ``i`` of the counter-based stream ``key`` (splitmix64, Steele et al. 2014)."""
    z = key + (np.uint64(i) + np.uint64(1)) * _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@nb.njit(cache=True)
def scan_returns(hits, tables, fx, want_truth, truth_offset, out):  # pragma: no cover - numba
    """One pass over the cast rays (``Hits``): keep a ray if it hit within [rmin, rmax],
    passes the grazing-angle (|cos incidence| >= cos_graze) and intensity (>= min_intensity)
    cuts and survives random dropout (its word of stream ``drop_key`` >= drop_thr of 2^24), and
    write it to the front of ``out`` (``Returns``); returns the count. ``fx``: ``Effects``.

    intensity = albedo * |cos| * r_ref^2 / r^2 clipped to 1 (renderer module docstring);
    points = nominal direction * (r + sigma_r * z), z by Box-Muller from word j // 2 of stream
    ``noise_key`` (two Gaussians per word, 24-bit uniforms); truth_ref = the local-frame
    surface point (origin + world direction * r, float32) + ``truth_offset`` ((3,) float64
    [m]: the scene origin from the reference position), written if ``want_truth``.
    """
    t_hit, normals, rays, geometry, primitive = hits
    albedo, label_table, label_offset, dirs_nominal, ring_all, time_all = tables
    rmin, rmax, cos_graze, min_intensity, r_ref2 = fx[0], fx[1], fx[2], fx[3], fx[4]
    drop_thr, drop_key, sigma_r, noise_key = fx[5], fx[6], fx[7], fx[8]
    points, r_true, intensity, ring, time_offset, label, truth_ref = out
    n = 0
    c0 = np.float32(0.0)
    s0 = np.float32(0.0)
    for i in range(t_hit.shape[0]):
        r = t_hit[i]
        if not (r >= rmin and r <= rmax):
            continue
        c = abs(
            normals[i, 0] * rays[i, 3] + normals[i, 1] * rays[i, 4] + normals[i, 2] * rays[i, 5]
        )
        g = geometry[i]
        inten = min(albedo[g] * c * r_ref2 / (r * r), np.float32(1.0))
        if c < cos_graze or inten < min_intensity:
            continue
        if drop_thr > 0 and (_splitmix(drop_key, i) >> np.uint64(40)) < drop_thr:
            continue
        rm = r
        if sigma_r > 0:
            if (n & 1) == 0:
                w = _splitmix(noise_key, n >> 1)
                u1 = np.float32((w >> np.uint64(40)) + np.uint64(1)) * np.float32(_U24)
                u2 = np.float32(w & np.uint64(0xFFFFFF)) * np.float32(_U24)
                rho = sigma_r * np.sqrt(np.float32(-2.0) * np.log(u1))
                ang = np.float32(_TWO_PI) * u2
                c0 = rho * np.cos(ang)
                s0 = rho * np.sin(ang)
                rm = r + c0
            else:
                rm = r + s0
        for k in range(3):
            points[n, k] = dirs_nominal[i, k] * rm
        if want_truth:
            for k in range(3):
                truth_ref[n, k] = np.float64(rays[i, k] + rays[i, 3 + k] * r) + truth_offset[k]
        r_true[n] = r
        intensity[n] = inten
        ring[n] = ring_all[i]
        time_offset[n] = time_all[i]
        label[n] = label_table[label_offset[g] + primitive[i]]
        n += 1
    return n
