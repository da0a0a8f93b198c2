"""Numba kernels of the renderer: ray generation and the per-return effects, fused.

Pure functions of arrays (no state, no I/O). They exist because the naive numpy version spent
more time around ``cast_rays`` than inside it (the goal, benchmarks/bench_lidar.py: a full scan
within 1.25x the bare cast, 1.35x with a pose per column). Random numbers come from
counter-based splitmix64 streams (Steele, Lea & Flood 2014, "Fast splittable pseudorandom
number generators") whose keys the renderer draws from the caller's
``numpy.random.Generator``, so the same seed gives the same bits; each word gives two
Gaussians by Box-Muller (Box & Muller 1958) from two 24-bit uniforms (tails cut at 5.8 sigma).

The renderer splits each kernel's work into contiguous parts run on its own threads (the
kernels release the GIL): ``make_rays`` by columns, the returns in two passes, ``select_returns``
(which rays return, per part) then ``write_returns`` (each part from its first place in the scan
on). Every random word is indexed by the ray (dropout) or by the return's place in the scan
(noise), never by the order of evaluation, so any split gives the same bits.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np
from llvmlite import ir
from numba.extending import intrinsic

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
    label_uniform: np.ndarray  # (G,) int64 the label of every triangle of a geometry, -1 if
    # they differ (the terrain: one label, so its returns skip the look-up, a cache miss each)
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
    undistorted: np.ndarray  # (R or 0, 3) float32 [m] surface point in the lidar frame at the
    # sweep start (the reference pose)


@intrinsic
def _fma(typingctx, a, b, c):  # pragma: no cover - numba
    """a * b + c rounded once (IEEE 754 fusedMultiplyAdd), on any CPU (``llvm.fma``)."""
    f64 = nb.types.float64
    sig = f64(f64, f64, f64)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.DoubleType(), [ir.DoubleType()] * 3)
        fn = builder.module.declare_intrinsic("llvm.fma", [ir.DoubleType()], fnty)
        return builder.call(fn, args)

    return sig, codegen


@nb.njit(cache=True)
def rotate_rows(x, R, out):  # pragma: no cover - numba
    """out = x @ R for x (N, 3) and R (3, 3) float64, each entry summed as
    fma(x2, R2j, fma(x1, R1j, x0 * R0j)): the order of OpenBLAS's dgemm kernels on FMA
    hardware, so it has the bits numpy's ``x @ R`` gives there, on any CPU. The renderer's
    undistorted points are this product, written in ``scan_returns``."""
    for i in range(x.shape[0]):
        for j in range(3):
            out[i, j] = _fma(x[i, 2], R[2, j], _fma(x[i, 1], R[1, j], x[i, 0] * R[0, j]))


@nb.njit(cache=True, nogil=True)
def make_rays(cos_az, sin_az, ce, se, cd, sd, R, o, rays, c0, c1):  # pragma: no cover - numba
    """Fill rows ``c0 * B`` to ``c1 * B`` of ``rays`` (C*B, 6) float32 (columns c0 to c1) with
    local-frame origins and world directions.

    cos_az, sin_az: (C, B) nominal beam azimuths; ce, se: (B,) cos/sin of the (jittered)
    elevations; cd, sd: (B,) cos/sin of the azimuth jitter; R: (K, 3, 3) and o: (K, 3) the
    pose of each column (K = C, moving) or of all (K = 1, static).
    """
    B = cos_az.shape[1]
    K = R.shape[0]
    for c in range(c0, c1):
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


@nb.njit(cache=True, nogil=True)
def column_poses(
    tt, times_k, pos_k, R_k, R9k, RK9k, RK29k, theta, origin, T, R, o, c0, c1
):  # pragma: no cover - numba
    """Poses of columns ``c0`` to ``c1`` at times ``tt`` (C,) [s] (clipped to the keys' span),
    as ``renderer.interpolate_poses`` computes them (the same arithmetic, in the same order,
    so the same bits): into T (C, 4, 4) float64 (its [:3] rows), R (C, 3, 3) float32 and
    o (C, 3) float32 = position - ``origin``. Keys: times_k (K,), pos_k (K, 3), R_k
    (K, 3, 3); slerp terms per key interval (K-1, 9) and theta (K-1,), as
    ``renderer._slerp_keys`` gives them (R9k unused, and K >= 1, with one key).
    Positions as ``numpy.interp`` (its key interval, slope * (t - t_j) + y_j)."""
    K = times_k.shape[0]
    for c in range(c0, c1):
        x = tt[c]
        j = np.searchsorted(times_k, x, side="right") - 1
        for k in range(3):
            if j < 0:
                v = pos_k[0, k]
            elif j >= K - 1:
                v = pos_k[K - 1, k]
            elif times_k[j] == x:
                v = pos_k[j, k]
            else:
                slope = (pos_k[j + 1, k] - pos_k[j, k]) / (times_k[j + 1] - times_k[j])
                v = slope * (x - times_k[j]) + pos_k[j, k]
                if np.isnan(v):  # numpy.interp's retry from the other end
                    v = slope * (x - times_k[j + 1]) + pos_k[j + 1, k]
                    if np.isnan(v) and pos_k[j, k] == pos_k[j + 1, k]:
                        v = pos_k[j, k]
            T[c, k, 3] = v
            o[c, k] = v - origin[k]
        if K == 1:
            for a in range(3):
                for b in range(3):
                    T[c, a, b] = R_k[0, a, b]
                    R[c, a, b] = R_k[0, a, b]
            continue
        jr = min(max(j, 0), K - 2)
        f = (x - times_k[jr]) / (times_k[jr + 1] - times_k[jr])
        ang = f * theta[jr]
        sa, ca = np.sin(ang), 1.0 - np.cos(ang)
        for e in range(9):
            v = R9k[jr, e] + sa * RK9k[jr, e] + ca * RK29k[jr, e]
            T[c, e // 3, e % 3] = v
            R[c, e // 3, e % 3] = v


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


@nb.njit(cache=True, inline="always")
def _kept(i, hits, tables, fx):  # pragma: no cover - numba
    """Whether ray ``i`` returns (range gate, grazing and intensity cuts, random dropout: see
    ``scan_returns``), and its intensity."""
    t_hit, normals, rays, geometry, _ = hits
    albedo = tables[0]
    rmin, rmax, cos_graze, min_intensity, r_ref2 = fx[0], fx[1], fx[2], fx[3], fx[4]
    drop_thr, drop_key = fx[5], fx[6]
    r = t_hit[i]
    if not (r >= rmin and r <= rmax):
        return False, np.float32(0.0)
    c = abs(normals[i, 0] * rays[i, 3] + normals[i, 1] * rays[i, 4] + normals[i, 2] * rays[i, 5])
    inten = min(albedo[geometry[i]] * c * r_ref2 / (r * r), np.float32(1.0))
    if c < cos_graze or inten < min_intensity:
        return False, inten
    if drop_thr > 0 and (_splitmix(drop_key, i) >> np.uint64(40)) < drop_thr:
        return False, inten
    return True, inten


@nb.njit(cache=True, inline="always")
def _gaussians(key, j, sigma_r):  # pragma: no cover - numba
    """sigma_r times the two Gaussians of word ``j`` of stream ``key`` (Box-Muller)."""
    w = _splitmix(key, j)
    u1 = np.float32((w >> np.uint64(40)) + np.uint64(1)) * np.float32(_U24)
    u2 = np.float32(w & np.uint64(0xFFFFFF)) * np.float32(_U24)
    rho = sigma_r * np.sqrt(np.float32(-2.0) * np.log(u1))
    ang = np.float32(_TWO_PI) * u2
    return rho * np.cos(ang), rho * np.sin(ang)


@nb.njit(cache=True, inline="always")
def _noisy(r, n, c0, s0, sigma_r, noise_key):  # pragma: no cover - numba
    """Measured range of return ``n`` at true range ``r``: r + the Gaussian of return n (the
    first of word n // 2 for even n, computed then; the second, ``s0``, for odd n), with the
    pair (c0, s0) to carry to the next return."""
    if sigma_r > 0:
        if (n & 1) == 0:
            c0, s0 = _gaussians(noise_key, n >> 1, sigma_r)
            return r + c0, c0, s0
        return r + s0, c0, s0
    return r, c0, s0


@nb.njit(cache=True, nogil=True)
def scan_returns(hits, tables, fx, want_truth, truth_offset, R_ref, out):  # pragma: no cover
    """One pass over the cast rays (``Hits``): keep a ray if it hit within [rmin, rmax],
    passes the grazing-angle (|cos incidence| >= cos_graze) and intensity (>= min_intensity)
    cuts and survives random dropout (its word of stream ``drop_key`` >= drop_thr of 2^24), and
    write it to the front of ``out`` (``Returns``); returns the count. ``fx``: ``Effects``.

    intensity = albedo * |cos| * r_ref^2 / r^2 clipped to 1 (renderer module docstring);
    points = nominal direction * (r + sigma_r * z), z by Box-Muller from word n // 2 of stream
    ``noise_key`` for return n (two Gaussians per word, 24-bit uniforms); if ``want_truth``,
    undistorted = (the local-frame surface point, origin + world direction * r in float32, +
    ``truth_offset`` ((3,) float64 [m]: the scene origin from the reference position)) @
    ``R_ref`` ((3, 3) float64: the reference pose's rotation), summed as ``rotate_rows``.
    ``select_returns`` then ``write_returns`` over any split of the rays give the same bits
    (it is those two, over all the rays, in buffers of its own).
    """
    R = hits[0].shape[0]
    ray, intensity = np.empty(R, np.int32), np.empty(R, np.float32)
    n = select_returns(hits, tables, fx, 0, R, ray, intensity)
    write_returns(hits, tables, fx, want_truth, truth_offset, R_ref, ray[:n], intensity[:n], 0, out)
    return n


@nb.njit(cache=True, nogil=True)
def select_returns(hits, tables, fx, i0, i1, ray, intensity):  # pragma: no cover - numba
    """Rays ``i0`` to ``i1`` of the cast that return (as ``scan_returns`` keeps them): their
    indices into ``ray`` (int32) and intensities into ``intensity`` (float32), from 0; returns
    the count."""
    m = 0
    for i in range(i0, i1):
        keep, inten = _kept(i, hits, tables, fx)
        if keep:
            ray[m] = i
            intensity[m] = inten
            m += 1
    return m


@nb.njit(cache=True, nogil=True)
def write_returns(
    hits, tables, fx, want_truth, truth_offset, R_ref, ray, intensity, n0, out
):  # pragma: no cover - numba
    """Returns ``n0`` to ``n0 + len(ray)`` of the scan into ``out``, from the rays ``ray`` that
    ``select_returns`` kept with their ``intensity``: what ``scan_returns`` writes there, the
    one writer of the scan's returns. The arrays are taken out of ``Hits``, ``Tables`` and
    ``Returns`` once, before the loop (taken out in it, each array's reference count went up
    and down, atomically, at every return: most of the kernel's time)."""
    t_hit, _, rays, geometry, primitive = hits
    _, label_table, label_offset, label_uniform, dirs_nominal, ring_all, time_all = tables
    points, r_true, intensity_out, ring, time_offset, label, undistorted = out
    sigma_r, noise_key = fx[7], fx[8]
    c0 = s0 = np.float32(0.0)
    if sigma_r > 0 and (n0 & 1) == 1:  # starts on the second Gaussian of a word
        c0, s0 = _gaussians(noise_key, n0 >> 1, sigma_r)
    for q in range(ray.shape[0]):
        i, n = ray[q], n0 + q
        r = t_hit[i]
        rm, c0, s0 = _noisy(r, n, c0, s0, sigma_r, noise_key)
        for k in range(3):
            points[n, k] = dirs_nominal[i, k] * rm
        if want_truth:
            x0 = np.float64(rays[i, 0] + rays[i, 3] * r) + truth_offset[0]
            x1 = np.float64(rays[i, 1] + rays[i, 4] * r) + truth_offset[1]
            x2 = np.float64(rays[i, 2] + rays[i, 5] * r) + truth_offset[2]
            for k in range(3):  # x @ R_ref, summed as rotate_rows sums it
                undistorted[n, k] = _fma(x2, R_ref[2, k], _fma(x1, R_ref[1, k], x0 * R_ref[0, k]))
        r_true[n] = r
        intensity_out[n] = intensity[q]
        ring[n] = ring_all[i]
        time_offset[n] = time_all[i]
        g, u = geometry[i], label_uniform[geometry[i]]
        label[n] = u if u >= 0 else label_table[label_offset[g] + primitive[i]]
