"""The records that flow between roverslam's packages.

Frozen, slotted dataclasses; each field comment gives shape, dtype, unit and frame. Ground truth
is its own stream (``FrameTruth``, ``Dataset.frame_truth``): no scan, observation or odometry
sample carries a true pose, id or label. Arrays are not copied on construction;
treat them as read-only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .geometry import planar_from_se3

Array = NDArray[np.float64]
GROUND_LABEL = 0  # Mesh/Scan label of the terrain; rock k carries label k (k >= 1)


@dataclass(frozen=True, slots=True)
class Trajectory:
    """Timed SE(3) poses ``T_world_body`` of one body (rover base or LIDAR)."""

    times: Array  # (N,) float64 [s], strictly increasing
    poses: Array  # (N, 4, 4) float64, T_world_body

    def __post_init__(self) -> None:
        if self.poses.ndim != 3 or self.poses.shape[1:] != (4, 4):
            raise ValueError(f"poses must be (N, 4, 4), got {self.poses.shape}")
        if self.times.shape != (self.poses.shape[0],):
            raise ValueError(f"times must be ({self.poses.shape[0]},), got {self.times.shape}")

    def __len__(self) -> int:
        return int(self.times.shape[0])

    @property
    def positions_xyz(self) -> Array:
        """(N, 3) [m] positions in the world frame."""
        return self.poses[:, :3, 3]

    @property
    def planar(self) -> Array:
        """(N, 3) (x [m], y [m], yaw [rad]) planar view."""
        return planar_from_se3(self.poses)


@dataclass(frozen=True, slots=True)
class Mesh:
    """A triangle mesh with a per-triangle label (0 ground, k > 0 rock k)."""

    vertices: Array  # (V, 3) float64 [m], world frame
    triangles: NDArray[
        np.int32
    ]  # (T, 3) int32, vertex indices, counter-clockwise seen from outside
    labels: NDArray[np.int32]  # (T,) int32, 0 ground, k rock k

    def __post_init__(self) -> None:
        if self.vertices.ndim != 2 or self.vertices.shape[1] != 3:
            raise ValueError(f"vertices must be (V, 3), got {self.vertices.shape}")
        if self.triangles.ndim != 2 or self.triangles.shape[1] != 3:
            raise ValueError(f"triangles must be (T, 3), got {self.triangles.shape}")
        if self.labels.shape != (self.triangles.shape[0],):
            raise ValueError("labels must have one entry per triangle")


@dataclass(frozen=True, slots=True)
class Landmark:
    """A rock as a point landmark: its true centre and bounding radius."""

    id: int  # >= 1, equals the rock's mesh/scan label
    centre: Array  # (3,) float64 [m], world frame
    radius: float  # [m], nominal radius of the rock


@dataclass(frozen=True, slots=True)
class Heightfield:
    """A regular grid of terrain heights; triangulated with the diagonal (i, j)-(i+1, j+1)."""

    origin: Array  # (2,) float64 [m], world (x, y) of heights[0, 0]
    resolution: float  # [m], grid spacing in x and y
    heights: Array  # (ny, nx) float64 [m], heights[j, i] at (x0 + i*res, y0 + j*res)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) [m]."""
        ny, nx = self.heights.shape
        x0, y0 = float(self.origin[0]), float(self.origin[1])
        return (x0, x0 + (nx - 1) * self.resolution, y0, y0 + (ny - 1) * self.resolution)


@dataclass(frozen=True, slots=True)
class SoilMap:
    """Soil type per heightfield cell, as indices into ``names``."""

    names: tuple[str, ...]  # soil preset names, e.g. ("cloddy",)
    index: NDArray[np.uint8]  # (ny - 1, nx - 1) uint8, cell (j, i) -> names[index[j, i]]


@dataclass(frozen=True, slots=True)
class Site:
    """A simulated site: terrain, rocks and soils, in the local world frame (x east, y north)."""

    terrain: Mesh  # the ground triangulated from ``heightfield``, labels all 0
    heightfield: Heightfield  # the same ground as a grid, for fast height/normal queries
    rocks: tuple[Landmark, ...]  # true rock centres and radii, ids 1..K
    rock_mesh: Mesh  # every rock as a closed mesh, triangle labels = rock id
    soil_map: SoilMap
    extent: tuple[float, float, float, float]  # (x_min, x_max, y_min, y_max) [m]

    @property
    def rock_centres(self) -> Array:
        """(K, 3) [m] true rock centres."""
        if not self.rocks:
            return np.zeros((0, 3))
        return np.stack([r.centre for r in self.rocks])

    @property
    def rock_radii(self) -> Array:
        """(K,) [m] nominal rock radii."""
        return np.array([r.radius for r in self.rocks], dtype=np.float64)


@dataclass(frozen=True, slots=True)
class Scan:
    """One LIDAR sweep, points in the sensor frame at the sweep's reference time ``t``."""

    t: float  # [s] mission time of the sweep start (reference time of the sensor frame)
    points: NDArray[np.float32]  # (N, 3) float32 [m], lidar frame
    intensity: NDArray[np.float32]  # (N,) float32, normalised reflectance in [0, 1]
    ring: NDArray[np.uint16]  # (N,) uint16, beam index
    time_offset: NDArray[np.float32]  # (N,) float32 [s], firing time after ``t``

    def __len__(self) -> int:
        return int(self.points.shape[0])


@dataclass(frozen=True, slots=True)
class OdometryStep:
    """Proprioception over one sample period (wheel odometry and IMU), as the rover measures it."""

    t: float  # [s] mission time at the end of the sample
    dt: float  # [s] sample period
    distance: float  # [m] distance the wheels' angular speeds imply (blind to slip), noisy
    yaw: float  # [rad] IMU yaw (heading) at t in the world frame, noisy
    roll: float = float("nan")  # [rad] IMU roll at t (gravity-referenced), noisy; NaN: none
    pitch: float = float("nan")  # [rad] IMU pitch at t, noisy; NaN: not measured


@dataclass(frozen=True, slots=True)
class RangeBearing:
    """A planar range/bearing observation of a landmark (the paper's z = (r, beta))."""

    t: float  # [s] mission time of the observation
    range: float  # [m] horizontal range from the rover base (the state q) to the landmark centre
    bearing: float  # [rad] bearing relative to the rover heading, counter-clockwise
    covariance: Array = field(repr=False)  # (2, 2) [m^2, m rad; m rad, rad^2]


@dataclass(frozen=True, slots=True)
class FrameTruth:
    """What only the simulator (or a dataset's reference) knows about one frame.

    The truth stream: read by scoring, and by variants whose name says ``oracle``. Nothing in a
    ``Frame`` (scan, observations, odometry) carries any of it.
    """

    index: int  # the frame's index
    T_world_base: Array | None = field(default=None, repr=False)  # (4, 4) true base pose
    observation_ids: tuple[int | None, ...] = ()  # true rock id per Frame.observations (None:
    # clutter, e.g. a ground patch taken for a rock)
    ideal_observation_ids: tuple[int | None, ...] = ()  # per Frame.ideal_observations
    point_labels: NDArray[np.uint32] | None = field(default=None, repr=False)  # (N,) per
    # Frame.scan point: 0 ground, k rock k
    slip: float = float("nan")  # mean longitudinal slip (Eq. 5) of the wheels since the
    # previous frame; NaN while not driving forward
