"""LIDAR rendering: the full renderer (``LidarRenderer.render_full``: ray generation, per-column
poses, the cast, noise, effects, labels, the undistorted truth) against the bare Open3D
``cast_rays`` of the same rays, on the paper's site.

Targets, on the OS1-128 and paper presets: a full scan within 1.25x the bare cast for a static
pose and within 1.35x for a moving one (a pose per column). Each time is the best of
``--repeat`` rounds, the renderer and its bare cast timed in turn within each round (these
machines are shared: a burst of load hits both alike), both on one thread, so the ratio is the
renderer's own work per ray (its kernels are single-threaded numba) whatever the core count.
The gated ratio is of CPU time (the process's: on one thread, the time it ran, not the time
another process held the core); the wall-time ratio is printed beside it. Exits 1 on a miss.
Also printed, not gated: the same on every core (Open3D's default, where the ratio grows with
the core count), rays/s of every preset, and the scene's memory (resident-set growth while
the scene is built and its BVH committed).

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_lidar.py [--repeat 40]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
from common import report
from roverslam.datasets.config import Scenario
from roverslam.datasets.geometry import se3_from_planar
from roverslam.datasets.records import Trajectory
from roverslam.perception.lidar import PRESETS
from roverslam.perception.renderer import LidarRenderer
from roverslam.perception.scene import LidarScene
from roverslam.sim.terrain import build_site, terrain_height

TARGETS = {"static": 1.25, "moving": 1.35}  # full scan / bare cast, one thread each
GATED = ("OS1-128", "paper")


def interleaved(fns, repeat: int = 15) -> tuple[list[float], list[float]]:
    """Best wall time and best CPU time [s] of each function (CPU time: the process's, all
    threads), the functions timed in turn within each round, so that a burst of load from
    other processes hits them alike (these machines are shared)."""
    wall, cpu = [float("inf")] * len(fns), [float("inf")] * len(fns)
    for f in fns:
        f()
    for _ in range(repeat):
        for k, f in enumerate(fns):
            t0, c0 = time.perf_counter(), time.process_time()
            f()
            cpu[k] = min(cpu[k], time.process_time() - c0)
            wall[k] = min(wall[k], time.perf_counter() - t0)
    return wall, cpu


def rss_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def paper_scene() -> tuple[LidarScene, np.ndarray, Trajectory]:
    """The paper site's scene, a static pose on its straight line among rocks, and a moving
    trajectory from that pose (0.3 m and 0.01 rad in 1 s)."""
    site = build_site(Scenario())
    before = rss_mib()
    scene = LidarScene.from_site(site)
    # Embree builds its BVH on the first query: count it in the scene's memory
    scene.cast(np.zeros((1, 3)) + scene.origin, np.array([[0.0, 0.0, -1.0]]))
    print(
        f"paper site: {scene.n_triangles:,} triangles ({len(site.rocks)} rocks); scene "
        f"+{rss_mib() - before:.0f} MiB resident"
    )
    x, y = 30.0, 105.0
    z = float(terrain_height(site.heightfield, x, y)) + 1.8
    T = se3_from_planar(x, y, np.arctan2(350, 100), z)
    traj = Trajectory(np.array([0.0, 1.0]), np.stack([T, T @ se3_from_planar(0.3, 0, 0.01)]))
    return scene, T, traj


def ratios(scene: LidarScene, name: str, poses: dict, nthreads: int, repeat: int) -> dict:
    """{case: (wall, cpu)}, each a (full, bare) pair of best times [s] of ``render_full`` and
    of the bare cast of the rays it cast, per pose case, timed interleaved on ``nthreads``
    (0: every core)."""
    renderer = LidarRenderer(scene, PRESETS[name], nthreads=nthreads)
    rng = np.random.default_rng(0)
    fns = []
    for pose in poses.values():
        renderer.render_full(pose, 0.0, rng)  # compiles/loads the kernels, fills the rays
        rays = renderer._rays.copy()  # the rays of this pose case
        fns += [
            lambda f=renderer.render_full, p=pose, g=rng: f(p, 0.0, g),
            lambda r=rays: scene.cast_local(r, nthreads),
        ]
    wall, cpu = interleaved(fns, repeat)
    return {
        case: ((wall[2 * k], wall[2 * k + 1]), (cpu[2 * k], cpu[2 * k + 1]))
        for k, case in enumerate(poses)
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=40, help="rounds; each time is the best")
    a = ap.parse_args()
    print(
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}"
    )
    scene, T, traj = paper_scene()
    poses = {"static": T, "moving": traj}
    checks = []
    for name in ("VLP-16", "OS1-128", "paper", "HDL-64E"):
        n_rays = PRESETS[name].n_rays
        one = ratios(scene, name, poses, 1, a.repeat if name in GATED else 5)
        every = ratios(scene, name, poses, 0, 10)
        (t_full, t_cast), _ = every["static"]
        print(
            f"{name}: {n_rays:,} rays; every core: bare cast_rays {n_rays / t_cast / 1e6:.2f} "
            f"M rays/s, full scan {n_rays / t_full / 1e6:.2f} M rays/s"
        )
        for case, ((w_full, w_cast), (c_full, c_cast)) in one.items():
            report(f"  {name} {case}, one thread, CPU time", c_full, "bare cast", c_cast)
            report(f"  {name} {case}, one thread, wall time", w_full, "bare cast", w_cast)
            if name in GATED:
                checks.append((f"{name} {case}", c_full / c_cast, w_full / w_cast, TARGETS[case]))
        for case, ((w_full, w_cast), _) in every.items():
            report(f"  {name} {case}, every core, wall time", w_full, "bare cast", w_cast)
    print(f"\n== targets (one thread, CPU time, best of {a.repeat}; wall time beside) ==")
    for label, ratio, wall_ratio, target in checks:
        ok = "OK" if ratio <= target else "MISSED"
        print(
            f"  {label:16s} {ratio:5.2f}x bare cast (wall {wall_ratio:5.2f}x)   "
            f"target <= {target:.2f}x   {ok}"
        )
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    return 0 if all(r <= t for _, r, _, t in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
