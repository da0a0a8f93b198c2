"""The dataset card: ``README.md`` inside every dataset folder.

What the scenario is, the files and their conventions, how to load the data with and without
roverslam, and its figures. Everything in it is a function of the data (no wall-clock times),
so a resumed run writes the same bytes as an uninterrupted one.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .config import Scenario
from .records import Landmark, Trajectory
from .scan_io import GROUND_CLASS, ROCK_CLASS

FILES = (
    ("scenario.yaml", "the resolved scenario; `roverslam generate scenario.yaml` remakes this"),
    ("manifest.json", "format version, package versions, root seed, config hash, SHA-256s"),
    ("velodyne/NNNNNN.bin", "KITTI scans: float32 x, y, z [m], intensity [0, 1], LIDAR frame"),
    (
        "labels/NNNNNN.label",
        f"truth: SemanticKITTI uint32, lower 16 bits the class ({GROUND_CLASS} "
        f'ground "terrain", {ROCK_CLASS} rock "other-object"), upper 16 bits the rock id',
    ),
    ("rings/NNNNNN.bin", "per point: uint16 beam index, float32 firing time after the scan [s]"),
    ("poses.txt", "KITTI 3x4 true LIDAR poses T_lidar0_lidar(k), relative to the first scan"),
    (
        "calib.txt",
        "KITTI devkit keys with the LIDAR as camera 0: `P0`-`P3` a nominal stereo pair (no "
        "camera is simulated: do not project with them), `Tr` the identity (poses.txt are the "
        "LIDAR poses), `Tr_base_lidar` the LIDAR -> base mount T_base_lidar (maps LIDAR points "
        "into base)",
    ),
    ("times.txt", "scan times [s] (mission time)"),
    ("groundtruth.tum", "true T_world_base at the scan times: `t x y z qx qy qz qw` [s, m]"),
    ("odometry.csv", "wheel odometry per sample: `t_s, dt_s, distance_m` (blind to slip)"),
    (
        "imu.csv",
        "IMU attitude per sample: `t_s, yaw_rad, roll_rad, pitch_rad` (heading from east, CCW; "
        "the first row, at t = 0, is the IMU's reference reading)",
    ),
    ("landmarks.csv", "true rock centres [m] and radii [m]"),
    (
        "observations.csv",
        "range [m] / bearing [rad] per frame; `source` extracted (from the "
        "scan) or ideal; covariance terms (no true id: estimators read this file)",
    ),
    (
        "observation_ids.csv",
        "truth: the rock id of each `observations.csv` row (empty: clutter), for scoring and "
        "oracle variants only",
    ),
)


POINT_FILES = ("velodyne/NNNNNN.bin", "labels/NNNNNN.label", "rings/NNNNNN.bin")
NO_POINT_FILES = (
    "\n**No point files.** This folder was generated without its scans (`point_files: false` "
    "in manifest.json): the observations, odometry and truth are here, the velodyne, labels "
    "and rings files are not, so KISS-ICP and the exporters cannot run on it. The observations "
    "are the same as a full dataset's of the same scenario and seed.\n"
)


def _file_table(point_files: bool = True) -> str:
    rows = "".join(
        f"| `{name}` | {what} |\n" for name, what in FILES if point_files or name not in POINT_FILES
    )
    return "| file | content |\n|---|---|\n" + rows


def card_figures(
    truth: Trajectory,
    points_per_scan: Sequence[int],
    n_rocks: int,
    n_extracted: int,
    n_ideal: int,
    n_odometry: int,
) -> dict[str, float | int]:
    """The figures the card reports, from the data itself."""
    xyz = truth.positions_xyz
    pts = np.asarray(points_per_scan, dtype=np.float64)
    return {
        "frames": len(truth),
        "duration_s": float(truth.times[-1] - truth.times[0]) if len(truth) else 0.0,
        "path_length_m": float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum()),
        "points_per_scan_mean": float(pts.mean()) if pts.size else 0.0,
        "points_per_scan_min": int(pts.min()) if pts.size else 0,
        "rocks": n_rocks,
        "extracted_observations": n_extracted,
        "ideal_observations": n_ideal,
        "odometry_samples": n_odometry,
    }


# How to read a dataset, with roverslam and without: the end of every card
USING = """\
World frame: x east, y north, z up; bearings are counter-clockwise from the rover heading.

## Loading

```python
import roverslam.datasets as rd
ds = rd.open("THIS_FOLDER")            # checks every file against manifest.json
frame = ds[0]                          # scan, odometry since the last frame, observations
truth = ds.groundtruth                 # T_world_base at the frame times, its own stream
```

Without roverslam: `numpy.fromfile("velodyne/000000.bin", "<f4").reshape(-1, 4)`,
`numpy.fromfile("labels/000000.label", "<u4")`, `numpy.loadtxt("poses.txt").reshape(-1, 3, 4)`.

## Other tools

```bash
kiss_icp_pipeline velodyne/                     # KISS-ICP's generic loader reads the bins
evo_traj tum groundtruth.tum --plot             # evo: pip install evo (GPL, not ours)
evo_ape kitti poses.txt results/latest/velodyne_poses_kitti.txt -a   # KISS-ICP vs truth
roverslam export THIS_FOLDER --format rosbag2 --out bag   # rosbag2 v9 (MCAP), ROS 2 Jazzy types
ros2 bag info bag                               # ROS 2 Jazzy or later; Foxglove opens bag/*.mcap
roverslam bench THIS_FOLDER --out bench                   # the SLAM variants on this data
```
"""


def dataset_card(
    scenario: Scenario,
    seed: int,
    figures: dict[str, float | int],
    rocks: Sequence[Landmark] = (),
    point_files: bool = True,
) -> str:
    """The card's Markdown text (``point_files`` False: a folder without its scans)."""
    s = scenario
    lid = s.sensors.lidar
    f = figures
    return (
        f"""# roverslam dataset: {s.name}

A synthetic planetary-rover traverse generated by `roverslam generate` (seed {seed}, config
hash `{s.digest()[:16]}`): a {s.rover.mass_kg:g} kg, {s.rover.n_wheels}-wheel rover on
{s.site.soil} soil (slope {s.site.slope_deg:g} deg) drives from {tuple(s.mission.start_m)} m
towards {tuple(s.mission.target_m)} m at {s.mission.v0_m_per_h:g} m/h among
{f["rocks"]} rocks. A LIDAR (`{lid.preset}` beams, {lid.max_range_m:g} m range,
sigma_r {lid.sigma_r_m:g} m) on a {s.rover.lidar_height_m:g} m mast scans every
{lid.period_s:g} s; wheel odometry (sigma_d {s.sensors.odometry.sigma_d_m:g} m) and IMU yaw
(sigma {s.sensors.imu.sigma_yaw_deg:g} deg, mode `{s.sensors.imu.yaw_mode}`) every
{s.sensors.odometry.period_s:g} s.

## Figures

| figure | value |
|---|---|
| frames (LIDAR scans) | {f["frames"]} |
| duration | {f["duration_s"]:.1f} s |
| true path length | {f["path_length_m"]:.2f} m |
| points per scan (mean / min) | {f["points_per_scan_mean"]:.0f} / {f["points_per_scan_min"]} |
| rocks (landmarks) | {f["rocks"]} |
| extracted / ideal observations | {f["extracted_observations"]} / {f["ideal_observations"]} |
| odometry + IMU samples | {f["odometry_samples"]} |

## Files
{"" if point_files else NO_POINT_FILES}
{_file_table(point_files)}
"""
        + USING
    )
