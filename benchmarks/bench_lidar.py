"""LIDAR rendering: a full scan (ray generation, noise, effects, labels) against the bare Open3D
``cast_rays`` of the same rays, side by side (the goal: within 1.25x), on the paper's site.

Also reports rays/s and the scene's memory (resident-set growth while the scene is built and
its BVH committed). ``cast_rays`` uses every core (Open3D's default); the renderer's own work is
single-threaded numba, so the ratio grows on machines with more cores.
"""

from __future__ import annotations

import os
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


def interleaved(fns, repeat: int = 15) -> list[float]:
    """Best wall time [s] of each function, the functions timed in turn within each round, so
    that a burst of load from other processes hits them alike (these machines are shared)."""
    best = [float("inf")] * len(fns)
    for f in fns:
        f()
    for _ in range(repeat):
        for k, f in enumerate(fns):
            t0 = time.perf_counter()
            f()
            best[k] = min(best[k], time.perf_counter() - t0)
    return best


def rss_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


sc = Scenario()
site = build_site(sc)
before = rss_mib()
scene = LidarScene.from_site(site)
# Embree builds its BVH on the first query: count it in the scene's memory
scene.cast(np.zeros((1, 3)) + scene.origin, np.array([[0.0, 0.0, -1.0]]))
scene_mib = rss_mib() - before
print(
    f"paper site: {scene.n_triangles:,} triangles ({len(site.rocks)} rocks); scene "
    f"+{scene_mib:.0f} MiB resident; OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}"
)

x, y = 30.0, 105.0  # on the paper's straight line, among rocks
T = se3_from_planar(x, y, np.arctan2(350, 100), float(terrain_height(site.heightfield, x, y)) + 1.8)
for name in ("VLP-16", "OS1-128", "paper", "HDL-64E"):
    model = PRESETS[name]
    renderer = LidarRenderer(scene, model)
    rng = np.random.default_rng(0)
    scan = renderer.render(T, 0.0, rng)  # compiles/loads the kernels, fills the ray buffer
    rays = renderer._rays.copy()
    traj = Trajectory(np.array([0.0, 1.0]), np.stack([T, T @ se3_from_planar(0.3, 0, 0.01)]))
    one = LidarRenderer(scene, model, nthreads=1)
    t_cast, t_full, t_move, t_cast1, t_full1 = interleaved(
        [
            lambda r=rays: scene.cast_local(r),
            lambda f=renderer.render, g=rng: f(T, 0.0, g),
            lambda f=renderer.render, g=rng, p=traj: f(p, 0.0, g),
            lambda r=rays: scene.cast_local(r, 1),
            lambda f=one.render, g=rng: f(T, 0.0, g),
        ]
    )
    print(
        f"{name}: {model.n_rays:,} rays, {len(scan):,} returns; bare cast_rays "
        f"{model.n_rays / t_cast / 1e6:.2f} M rays/s, full scan {model.n_rays / t_full / 1e6:.2f}"
        f" M rays/s"
    )
    report(f"  {name} full scan (static pose)", t_full, "bare cast_rays", t_cast)
    report(f"  {name} full scan (moving, per-column poses)", t_move, "bare cast_rays", t_cast)
    # the same on one thread each: steadier when other processes load the machine
    report(f"  {name} full scan, one thread", t_full1, "bare cast_rays, one thread", t_cast1)
