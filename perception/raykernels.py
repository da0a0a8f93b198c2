"""Numba kernels of the renderer: ray generation and the per-return effects, fused.

Pure functions of arrays (no state, no I/O). They exist because the naive numpy version spent
more time around ``cast_rays`` than inside it (the goal, benchmarks/bench_lidar.py: a full scan
within 1.25x the bare cast). Random numbers come from counter-based splitmix64 streams (Steele,
Lea & Flood 2014, "Fast splittable pseudorandom number generators") whose keys the renderer
draws from the caller's ``numpy.random.Generator``, so the same seed gives the same bits; each
word gives two Gaussians by Box-Muller (Box & Muller 1958) from two 24-bit uniforms (tails cut
at 5.8 sigma).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_TWO_PI = 2.0 * math.pi
_U24 = 1.0 / (1 << 24)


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
        for b in range(B):
            ca = cos_az[c, b] * cd[b] - sin_az[c, b] * sd[b]
            sa = sin_az[c, b] * cd[b] + cos_az[c, b] * sd[b]
            x, y, z = ce[b] * ca, ce[b] * sa, se[b]
            i = c * B + b
            for j in range(3):
                rays[i, j] = o[k, j]
                rays[i, 3 + j] = R[k, j, 0] * x + R[k, j, 1] * y + R[k, j, 2] * z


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
def scan_returns(
    t_hit,
    normals,
    rays,
    geometry,
    primitive,
    albedo,
    rmin,
    rmax,
    cos_graze,
    min_intensity,
    r_ref2,
    drop_thr,
    drop_key,
    sigma_r,
    noise_key,
    dirs_nominal,
    label_table,
    label_offset,
    ring_all,
    time_all,
    want_truth,
    points,
    r_true,
    intensity,
    ring,
    time_offset,
    label,
    truth_local,
):  # pragma: no cover - numba
    """One pass over the cast rays: keep a ray if it hit within [rmin, rmax], passes the
    grazing-angle (|cos incidence| >= cos_graze) and intensity (>= min_intensity) cuts and
    survives random dropout (its word of stream ``drop_key`` >= drop_thr of 2^24), and write
    it to the front of the outputs; returns the count.

    intensity = albedo * |cos| * r_ref^2 / r^2 clipped to 1 (renderer module docstring);
    points = nominal direction * (r + sigma_r * z), z by Box-Muller from word j // 2 of stream
    ``noise_key`` (two Gaussians per word, 24-bit uniforms); truth_local = the local-frame
    surface point (origin + world direction * r), written if ``want_truth``.
    """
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
                truth_local[n, k] = rays[i, k] + rays[i, 3 + k] * r
        r_true[n] = r
        intensity[n] = inten
        ring[n] = ring_all[i]
        time_offset[n] = time_all[i]
        label[n] = label_table[label_offset[g] + primitive[i]]
        n += 1
    return n
