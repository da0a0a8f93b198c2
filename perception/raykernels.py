"""Numba kernels of the renderer: ray generation and the per-return effects, fused.

Pure functions of arrays (no state, no I/O). They exist because the naive numpy version spent
more time around ``cast_rays`` than inside it (the goal, benchmarks/bench_lidar.py: a full scan
within 1.25x the bare cast, 1.35x with a pose per column). Random numbers come from
counter-based splitmix64 streams (Steele, Lea & Flood 2014, "Fast splittable pseudorandom
number generators") whose keys the renderer draws from the caller's
``numpy.random.Generator``, so the same seed gives the same bits; each word gives two
Gaussians by Box-Muller (Box & Muller 1958) from two 24-bit uniforms (tails cut at 5.8 sigma),
with glibc's float32 logarithm, sine and cosine written out (``_logf``, ``_sincosf``: the bits
of glibc's FMA builds, which the kernels called before, on any CPU; and a loop of them
vectorises, where a loop of calls did not).

The renderer splits the work into contiguous chunks that its threads take in turn, whichever
thread comes first (``rays_in_chunks``, ``returns_in_chunks``: atomic counters, the kernels
release the GIL, so a thread that starts late takes fewer): the rays by columns, the returns in
two passes, ``select_returns`` (which rays of a chunk return) over every chunk, then
``write_returns`` (each chunk from its first place in the scan on). Every random word is indexed
by the ray (dropout) or by the return's place in the scan (noise), never by the order of
evaluation, so any split gives the same bits.
"""

from __future__ import annotations

import math
import sys
from typing import NamedTuple

import numba as nb
import numpy as np
from llvmlite import ir
from numba.core import cgutils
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
    # each column's directions first, into buffers of their own (that loop vectorises), then
    # the rows of ``rays``, six floats each
    dx, dy, dz = np.empty(B, np.float32), np.empty(B, np.float32), np.empty(B, np.float32)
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
            dx[b] = r00 * x + r01 * y + r02 * z
            dy[b] = r10 * x + r11 * y + r12 * z
            dz[b] = r20 * x + r21 * y + r22 * z
        for b in range(B):
            i = c * B + b
            rays[i, 0], rays[i, 1], rays[i, 2] = o0, o1, o2
            rays[i, 3], rays[i, 4], rays[i, 5] = dx[b], dy[b], dz[b]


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


@intrinsic
def _f32_bits(typingctx, x):  # pragma: no cover - numba
    """The IEEE 754 bits of float32 ``x`` as a uint32."""
    sig = nb.types.uint32(nb.types.float32)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(32))

    return sig, codegen


@intrinsic
def _bits_f32(typingctx, b):  # pragma: no cover - numba
    """The float32 whose IEEE 754 bits are uint32 ``b``."""
    sig = nb.types.float32(nb.types.uint32)

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.FloatType())

    return sig, codegen


def _f64(words: str) -> np.ndarray:
    """float64 values from their bits, written as hexadecimal words."""
    return np.array([int(w, 16) for w in words.split()], np.uint64).view(np.float64)


# glibc's logf (sysdeps/ieee754/flt-32/e_logf.c and e_logf_data.c, from Arm's
# optimized-routines): 1/c and log(c) of 16 subintervals, ln 2 and the log1p polynomial
_LOGF_TABLE = _f64(
    "3ff661ec79f8f3be bfd57bf7808caade 3ff571ed4aaf883d bfd2bef0a7c06ddb "
    "3ff49539f0f010b0 bfd01eae7f513a67 3ff3c995b0b80385 bfcb31d8a68224e9 "
    "3ff30d190c8864a5 bfc6574f0ac07758 3ff25e227b0b8ea0 bfc1aa2bc79c8100 "
    "3ff1bb4a4a1a343f bfba4e76ce8c0e5e 3ff12358f08ae5ba bfb1973c5a611ccc "
    "3ff0953f419900a7 bfa252f438e10c1e 3ff0000000000000 0000000000000000 "
    "3fee608cfd9a47ac 3faaa5aa5df25984 3feca4b31f026aa0 3fbc5e53aa362eb4 "
    "3feb2036576afce6 3fc526e57720db08 3fe9c2d163a1aa2d 3fcbc2860d224770 "
    "3fe886e6037841ed 3fd1058bc8a07ee1 3fe767dcf5534862 3fd4043057b6ee09"
).reshape(16, 2)
_LOGF_INVC = np.ascontiguousarray(_LOGF_TABLE[:, 0])
_LOGF_LOGC = np.ascontiguousarray(_LOGF_TABLE[:, 1])
_LOGF_LN2, _LOGF_A0, _LOGF_A1, _LOGF_A2 = _f64(
    "3fe62e42fefa39ef bfd00ea348b88334 3fd5575b0be00b6a bfdffffef20a4123"
)
# glibc's sincosf (sysdeps/ieee754/flt-32/s_sincosf.c, sincosf.h and sincosf_data.c):
# 2/pi * 2^24, pi/2 and the polynomials' coefficients of its first table (the second, for
# quadrants 2 and 3, negates the cosine's)
_SC_HPI_INV, _SC_HPI, _SC_C0, _SC_C1, _SC_S1, _SC_C2, _SC_S2, _SC_C3, _SC_S3, _SC_C4 = _f64(
    "41645f306dc9c883 3ff921fb54442d18 3ff0000000000000 bfdffffffd0c621c bfc555545995a603 "
    "3fa55553e1068f19 3f81107605230bc4 bf56c087e89a359d bf2994eb3774cf24 3ef99343027bf8c3"
)


@nb.njit(cache=True, inline="always")
def _logf(x):  # pragma: no cover - numba
    """log(x) for float32 ``x`` in [2^-126, 2^128) (normal, positive): glibc's ``logf`` as its
    x86-64 build for FMA hardware computes it (the same operations, fused where that build
    fuses them), so the same bits, on any CPU and without a call (the loop vectorises)."""
    ix = _f32_bits(x)
    tmp = ix - np.uint32(0x3F330000)
    i = (tmp >> np.uint32(19)) & np.uint32(15)
    k = np.int32(tmp) >> np.int32(23)
    z = np.float64(_bits_f32(ix - (tmp & np.uint32(0xFF800000))))
    r = _fma(z, _LOGF_INVC[i], -1.0)
    y0 = _fma(np.float64(k), _LOGF_LN2, _LOGF_LOGC[i])
    r2 = r * r
    y = _fma(r2, _LOGF_A0, _fma(r, _LOGF_A1, _LOGF_A2))
    y = _fma(r2, y, r + y0)
    return np.float32(0.0) if ix == np.uint32(0x3F800000) else np.float32(y)


@nb.njit(cache=True, inline="always")
def _sincosf(y):  # pragma: no cover - numba
    """(sin y, cos y) for float32 ``y``, |y| < 120 (glibc's fast reduction): glibc's
    ``sincosf`` (the same for ``sinf`` and ``cosf``) as its x86-64 build for FMA hardware
    computes it, as ``_logf`` is glibc's ``logf``."""
    top = (_f32_bits(y) >> np.uint32(20)) & np.uint32(0x7FF)
    x = np.float64(y)
    small = top < np.uint32(0x3F4)  # |y| < 0.75: no reduction
    n = np.int32(0) if small else (np.int32(x * _SC_HPI_INV) + np.int32(0x800000)) >> np.int32(24)
    xr = x if small else _fma(-np.float64(n), _SC_HPI, x)  # y - n pi/2
    q = n & 3
    xs = xr if q == 0 or q == 3 else -xr  # the sine's sign in quadrant q
    f = 1.0 if (n & 2) == 0 else -1.0  # the cosine's
    x2 = xr * xr
    x3 = x2 * xs
    x4 = x2 * x2
    s1 = _fma(x2, _SC_S3, _SC_S2)
    c2 = _fma(x2, _SC_C4 * f, _SC_C3 * f)
    c1 = _fma(x2, _SC_C1 * f, _SC_C0 * f)
    ps = np.float32(_fma(x2 * x3, s1, _fma(x3, _SC_S1, xs)))
    pc = np.float32(_fma(x2 * x4, c2, _fma(x4, _SC_C2 * f, c1)))
    if top <= np.uint32(0x397):  # |y| < 2^-12
        return y, np.float32(1.0)
    return (pc, ps) if (n & 1) == 1 else (ps, pc)


@nb.njit(cache=True, nogil=True)
def gaussian_pairs(key, j0, sigma_r, gc, gs):  # pragma: no cover - numba
    """sigma_r times the two Gaussians of words ``j0`` to ``j0 + len(gc)`` of stream ``key``
    (Box-Muller, Box & Muller 1958: u1 from the word's top 24 bits, plus one, and u2 from its
    low 24 bits, over 2^24; rho = sigma_r sqrt(-2 log u1), cos then sin of 2 pi u2, in float32)
    into ``gc`` and ``gs`` (float32). The logarithm, sine and cosine are ``_logf`` and
    ``_sincosf``: the bits of glibc's ``logf`` and ``sincosf`` on FMA hardware, which the
    kernels called until they were written out here (tests/perception/test_renderer.py checks
    them on all 2^24 inputs of each)."""
    for j in range(gc.shape[0]):
        w = _splitmix(key, j0 + j)
        u1 = np.float32((w >> np.uint64(40)) + np.uint64(1)) * np.float32(_U24)
        u2 = np.float32(w & np.uint64(0xFFFFFF)) * np.float32(_U24)
        rho = sigma_r * np.sqrt(np.float32(-2.0) * _logf(u1))
        sn, cs = _sincosf(np.float32(_TWO_PI) * u2)
        gc[j] = rho * cs
        gs[j] = rho * sn


_NOISE_BLOCK = 256  # noise words drawn at a time by write_returns (its buffers stay in L1)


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
    m = ray.shape[0]
    if m == 0:
        return
    o0, o1, o2 = truth_offset[0], truth_offset[1], truth_offset[2]
    R00, R01, R02 = R_ref[0, 0], R_ref[0, 1], R_ref[0, 2]
    R10, R11, R12 = R_ref[1, 0], R_ref[1, 1], R_ref[1, 2]
    R20, R21, R22 = R_ref[2, 0], R_ref[2, 1], R_ref[2, 2]
    gc = np.zeros(_NOISE_BLOCK, np.float32)
    gs = np.zeros(_NOISE_BLOCK, np.float32)
    j0, j1 = n0 >> 1, ((n0 + m - 1) >> 1) + 1  # the noise words of returns n0 to n0 + m
    for jb in range(j0, j1, _NOISE_BLOCK):
        nw = min(_NOISE_BLOCK, j1 - jb)
        if sigma_r > 0:  # a block of words first: that loop vectorises
            gaussian_pairs(noise_key, jb, sigma_r, gc[:nw], gs[:nw])
        for n in range(max(2 * jb, n0), min(2 * (jb + nw), n0 + m)):
            q = n - n0
            i = ray[q]
            r = t_hit[i]
            # return n: the first Gaussian of word n // 2 for even n, the second for odd n
            rm = r + (gs[(n >> 1) - jb] if (n & 1) == 1 else gc[(n >> 1) - jb])
            if sigma_r <= 0:
                rm = r
            for k in range(3):
                points[n, k] = dirs_nominal[i, k] * rm
            if want_truth:  # x @ R_ref, summed as rotate_rows sums it
                x0 = np.float64(rays[i, 0] + rays[i, 3] * r) + o0
                x1 = np.float64(rays[i, 1] + rays[i, 4] * r) + o1
                x2 = np.float64(rays[i, 2] + rays[i, 5] * r) + o2
                undistorted[n, 0] = _fma(x2, R20, _fma(x1, R10, x0 * R00))
                undistorted[n, 1] = _fma(x2, R21, _fma(x1, R11, x0 * R01))
                undistorted[n, 2] = _fma(x2, R22, _fma(x1, R12, x0 * R02))
            r_true[n] = r
            intensity_out[n] = intensity[q]
            ring[n] = ring_all[i]
            time_offset[n] = time_all[i]
            g = geometry[i]
            u = label_uniform[g]
            label[n] = u if u >= 0 else label_table[label_offset[g] + primitive[i]]


# --- chunks taken in turn by the renderer's threads ---


def _array_item_pointer(context, builder, aryty, ary, idx):  # pragma: no cover - numba
    return cgutils.get_item_pointer(
        context, builder, aryty, context.make_array(aryty)(context, builder, ary), [idx]
    )


@intrinsic
def _atomic_add(typingctx, arr, idx, val):  # pragma: no cover - numba
    """arr[idx] += val (int64) atomically (sequentially consistent); the value before."""
    sig = nb.types.int64(arr, idx, val)

    def codegen(context, builder, signature, args):
        ptr = _array_item_pointer(context, builder, signature.args[0], args[0], args[1])
        return builder.atomic_rmw("add", ptr, args[2], "seq_cst")

    return sig, codegen


@intrinsic
def _atomic_load(typingctx, arr, idx):  # pragma: no cover - numba
    """arr[idx] (int64), an acquiring load: what was written before the add that wrote it is
    seen after it."""
    sig = nb.types.int64(arr, idx)

    def codegen(context, builder, signature, args):
        ptr = _array_item_pointer(context, builder, signature.args[0], args[0], args[1])
        return builder.load_atomic(ptr, "acquire", 8)

    return sig, codegen


if sys.platform != "win32":

    @intrinsic
    def _sched_yield(typingctx):  # pragma: no cover - numba
        """POSIX ``sched_yield()``: the core to another thread while a chunk another thread
        holds is finished (a call to the C library's symbol, so the kernels stay cacheable)."""
        sig = nb.types.int32()

        def codegen(context, builder, signature, args):
            fnty = ir.FunctionType(ir.IntType(32), [])
            fn = cgutils.get_or_insert_function(builder.module, fnty, "sched_yield")
            return builder.call(fn, [])

        return sig, codegen

else:  # pragma: no cover - Windows

    @nb.njit(cache=True)
    def _sched_yield():
        return np.int32(0)


@nb.njit(cache=True, inline="always")
def _wait_for(state, idx, target):  # pragma: no cover - numba
    """Until state[idx] >= target: spins, then yields the core at each look."""
    looks = 0
    while _atomic_load(state, idx) < target:
        looks += 1
        if looks > 200:
            _sched_yield()


@nb.njit(cache=True, nogil=True)
def rays_in_chunks(keys, beams, chunk, state, last):  # pragma: no cover - numba
    """The sweep's rays, ``chunk`` columns at a time, the chunks taken in turn by the threads
    that run this: each chunk its columns' poses (``column_poses(*keys, c0, c1)``, moving;
    ``keys`` None, static) then ``make_rays(*beams, c0, c1)``. ``state`` (2,) int64 zeros: the next
    chunk, the chunks done. The caller's thread passes ``last`` True: it returns when every
    chunk is done (a thread that comes after finds none left and returns at once)."""
    C = beams[0].shape[0]
    K = (C + chunk - 1) // chunk
    while True:
        k = _atomic_add(state, 0, np.int64(1))
        if k >= K:
            break
        c0, c1 = k * chunk, min(C, (k + 1) * chunk)
        if keys is not None:
            column_poses(*keys, c0, c1)
        make_rays(*beams, c0, c1)
        _atomic_add(state, 1, np.int64(1))
    if last:
        _wait_for(state, 1, K)


@nb.njit(cache=True, nogil=True)
def returns_in_chunks(
    hits,
    tables,
    fx,
    want_truth,
    truth_offset,
    R_ref,
    ray,
    intensity,
    chunk,
    state,
    counts,
    out,
    last,
):  # pragma: no cover - numba
    """``scan_returns`` over the cast's rays in chunks of ``chunk`` rays taken in turn by the
    threads that run this: ``select_returns`` of each chunk into ``ray``/``intensity`` from the
    chunk's first ray (its count into ``counts`` (K,) int64), then, once every chunk is selected,
    ``write_returns`` of each chunk from its first place in the scan (the counts of the chunks
    before it). ``state`` (4,) int64 zeros: the next chunk to select, the chunks selected, the
    next to write, the chunks written. The caller's thread passes ``last`` True: it returns when
    every chunk is written (a thread that comes after finds none left and returns at once,
    touching nothing but ``state``); the scan's count."""
    R = hits[0].shape[0]
    K = counts.shape[0]
    while True:
        k = _atomic_add(state, 0, np.int64(1))
        if k >= K:
            break
        i0, i1 = k * chunk, min(R, (k + 1) * chunk)
        counts[k] = select_returns(hits, tables, fx, i0, i1, ray[i0:i1], intensity[i0:i1])
        _atomic_add(state, 1, np.int64(1))
    _wait_for(state, 1, K)
    while True:
        k = _atomic_add(state, 2, np.int64(1))
        if k >= K:
            break
        n0 = 0
        for q in range(k):
            n0 += counts[q]
        i0, m = k * chunk, counts[k]
        write_returns(
            hits,
            tables,
            fx,
            want_truth,
            truth_offset,
            R_ref,
            ray[i0 : i0 + m],
            intensity[i0 : i0 + m],
            n0,
            out,
        )
        _atomic_add(state, 3, np.int64(1))
    if last:
        _wait_for(state, 3, K)
    return counts.sum()
