"""Numba kernels of the renderer: ray generation and the per-return effects, fused.

Pure functions of arrays (no state, no I/O). They exist because the naive numpy version spent
more time around ``cast_rays`` than inside it (issue 4's goal: a full scan within 1.25x the bare
cast). Random numbers come from the caller's ``numpy.random.Generator`` as raw 64-bit words
(``bit_generator.random_raw``), so the same seed gives the same bits; each word gives two
Gaussians by Box-Muller (Box & Muller 1958) from two 24-bit uniforms (tails cut at 5.8 sigma).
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


@nb.njit(cache=True)
def select_returns(
    t_hit,
    normals,
    rays,
    geometry,
    albedo,
    rmin,
    rmax,
    cos_graze,
    min_intensity,
    r_ref2,
    idx,
    intensity,
):  # pragma: no cover - numba
    """Indices of the rays that hit within [rmin, rmax] and pass the grazing-angle
    (|cos incidence| >= cos_graze) and intensity (>= min_intensity) cuts, written to the front
    of ``idx``; returns their count. intensity[i] is the Lambertian albedo * |cos| * r_ref^2 /
    r^2 clipped to 1 (renderer module docstring), set for the selected rays."""
    n = 0
    for i in range(t_hit.shape[0]):
        r = t_hit[i]
        if not (r >= rmin and r <= rmax):
            continue
        c = abs(
            normals[i, 0] * rays[i, 3] + normals[i, 1] * rays[i, 4] + normals[i, 2] * rays[i, 5]
        )
        inten = min(albedo[geometry[i]] * c * r_ref2 / (r * r), np.float32(1.0))
        if c >= cos_graze and inten >= min_intensity:
            intensity[i] = inten
            idx[n] = i
            n += 1
    return n


@nb.njit(cache=True)
def dropout_mask(raw, prob):  # pragma: no cover - numba
    """(N,) bool: True where the return survives (top 24 bits of each raw word as a uniform)."""
    n = raw.shape[0]
    alive = np.empty(n, dtype=np.bool_)
    thr = np.uint64(int(prob * 16777216.0))
    for i in range(n):
        alive[i] = (raw[i] >> np.uint64(40)) >= thr
    return alive


@nb.njit(cache=True)
def gather_returns(
    idx,
    t_hit,
    geometry,
    primitive,
    intensity_all,
    dirs_nominal,
    rays,
    label_table,
    label_offset,
    ring_all,
    time_all,
    raw,
    sigma_r,
    points,
    r_true,
    intensity,
    ring,
    time_offset,
    label,
    want_truth,
    truth_local,
):  # pragma: no cover - numba
    """Compact the kept rays ``idx`` into the scan arrays, adding Gaussian range noise.

    points = nominal direction * (r + sigma_r * z); raw word j gives z for returns 2j and
    2j + 1 (Box-Muller's pair, float32); ``raw`` empty: no noise. truth_local = local-frame
    surface point (origin + world direction * r).
    """
    n = idx.shape[0]
    noisy = raw.shape[0] == (n + 1) // 2 and sigma_r > 0.0
    c0 = np.float32(0.0)
    s0 = np.float32(0.0)
    for j in range(n):
        i = idx[j]
        r = t_hit[i]
        rm = r
        if noisy:
            if (j & 1) == 0:
                w = raw[j >> 1]
                u1 = np.float32((w >> np.uint64(40)) + np.uint64(1)) * np.float32(_U24)
                u2 = np.float32(w & np.uint64(0xFFFFFF)) * np.float32(_U24)
                rho = np.float32(sigma_r) * np.sqrt(np.float32(-2.0) * np.log(u1))
                ang = np.float32(_TWO_PI) * u2
                c0 = rho * np.cos(ang)
                s0 = rho * np.sin(ang)
                rm = r + c0
            else:
                rm = r + s0
        for k in range(3):
            points[j, k] = dirs_nominal[i, k] * rm
        if want_truth:
            for k in range(3):
                truth_local[j, k] = rays[i, k] + rays[i, 3 + k] * r
        r_true[j] = r
        intensity[j] = intensity_all[i]
        ring[j] = ring_all[i]
        time_offset[j] = time_all[i]
        label[j] = label_table[label_offset[geometry[i]] + primitive[i]]
