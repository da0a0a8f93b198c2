"""KISS-ICP driven one scan at a time (``KissOdometry``), with an initial guess that can be
given, the checks of a seeded registration and the tilt gate.

KISS-ICP (Vizzo et al. 2023, RA-L 8(2); ``kiss_icp.kiss_icp.KissICP``, KISS-ICP 1.3) composes
a preprocessor, a voxel hash map, an adaptive threshold and point-to-point ICP, and hard-codes
its constant-velocity prediction (``last_pose @ last_delta``) inside ``register_frame``. Its
components are public attributes, so the same steps are composed here rather than patched.
Poses are T_lidar0_lidark (4, 4): scan k's lidar frame in the first scan's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from kiss_icp.config import KISSConfig
from kiss_icp.kiss_icp import KissICP
from roverslam.datasets.dataset import Frame
from roverslam.datasets.geometry import invert, rpy_to_matrix
from roverslam.datasets.records import OdometryStep

from ..estimate import Array
from .checks import Registration, check_registration
from .options import KissOptions, kiss_config
from .preprocess import GroundMask, deskew_stamps, remove_ground
from .seeding import InitialGuess
from .tilt import TiltGate


def _orthonormal(T: Array) -> Array:
    """T (4, 4) with its rotation replaced by the nearest rotation matrix (SVD, polar)."""
    U, _, Vt = np.linalg.svd(T[:3, :3])
    out = np.array(T, dtype=np.float64, copy=True)
    out[:3, :3] = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return out


class KissOdometry:
    """KISS-ICP over a sequence of scans; poses T_lidar0_lidark (4, 4).

    ``register`` runs KISS-ICP's own steps (deskew, voxelise, adaptive threshold,
    point-to-point ICP against the voxel map, map and threshold update) on its components,
    with the initial increment given by ``options.guess`` (``seeding.InitialGuess``). With
    no guess the result is KISS-ICP's ``register_frame`` to the bit. A seeded registration
    is checked (``checks.check_registration``) and replaced by its guess where rejected;
    every pose passes the tilt gate (``tilt.TiltGate``; off by default).

    ``ground_mask`` (required for ``no_ground``, else ValueError): takes the scan's points
    (N, 3) in a level frame (z up, origin at the sensor) and returns the (N,) ground mask.
    A no-ground scan left with fewer than ``MIN_POINTS`` is not registered: the pose moves by
    the odometry increment, or KISS-ICP's prediction without one (``fallbacks``).
    ``T_base_lidar`` (4, 4; None: identity): the mount, to level the points (with the IMU's
    roll and pitch where given) and to turn odometry into LIDAR motion. ``deskew``: pass the
    per-point times to KISS-ICP (``preprocess.needs_deskew`` says when).
    """

    MIN_POINTS = 30  # 5 returns per degree of freedom

    def __init__(
        self,
        options: KissOptions = KissOptions(),  # noqa: B008 (frozen)
        deskew: bool = False,
        *,
        ground_mask: GroundMask | None = None,
        T_base_lidar: Array | None = None,
    ) -> None:
        if options.no_ground and ground_mask is None:
            raise ValueError("no_ground needs a ground_mask callable")
        self.opt = options
        self.deskew = deskew
        self.ground_mask = ground_mask
        self.T_base_lidar = np.eye(4) if T_base_lidar is None else np.asarray(T_base_lidar)
        self.icp = KissICP(config=kiss_config(options, deskew))
        self.guess = InitialGuess(options, self.T_base_lidar)
        self.tilt = TiltGate(options.tilt_gate_sigma, options.imu_tilt_sigma_deg, self.T_base_lidar)
        self.fallbacks = 0  # no-ground scans left unregistered
        self.odometry_fallbacks = 0  # registrations replaced by their guess
        self.registrations: list[Registration | None] = []  # per scan; None: not checked
        self.source_points: list[int] = []  # registration points per scan (after voxelising)
        self._target: tuple[Array, object] | None = None  # previous scan's points and tree

    @property
    def seed_switches(self) -> dict[str, int]:
        """Seeds that took the odometry's rotation or translation (``guess="odometry"``)."""
        return self.guess.switches

    @property
    def tilt_resets(self) -> int:
        """Poses given the IMU's roll and pitch by the tilt gate."""
        return self.tilt.resets

    @property
    def last_registration(self) -> Registration | None:
        """The last scan's checked registration (None: unchecked), for ``planar_motion``."""
        return self.registrations[-1] if self.registrations else None

    @property
    def config(self) -> KISSConfig:
        """KISS-ICP's own configuration object in use."""
        return self.icp.config

    def level(self, roll_pitch: tuple[float, float] | None = None) -> Array:
        """(3, 3) R_level_lidar: the mount's rotation, with the base's roll and pitch [rad]."""
        R = self.T_base_lidar[:3, :3]
        if roll_pitch is not None and all(math.isfinite(a) for a in roll_pitch):
            R = rpy_to_matrix(roll_pitch[0], roll_pitch[1], 0.0) @ R
        return R

    def odometry_guess(self, steps: Sequence[OdometryStep]) -> Array | None:
        """The LIDAR's motion (4, 4) over the odometry samples since the previous scan (None
        before the first scan); keeps the last sample for the next call."""
        first = not self.registrations and not self.source_points
        return self.guess.odometry(steps, first)

    def register(
        self,
        points: Array,
        time_offset: Array | None = None,
        t: float | None = None,
        initial_guess: Array | None = None,
        roll_pitch: tuple[float, float] | None = None,
    ) -> Array:
        """Register one scan (N, 3) [m], lidar frame, with per-point times [s] and taken at
        ``t`` [s]; returns T_lidar0_lidark (4, 4). ``initial_guess``: the odometry's LIDAR
        motion since the previous scan, T_lidar_prev_lidar (4, 4), or None (KISS-ICP's
        constant velocity). ``roll_pitch``: the base's IMU roll and pitch [rad]."""
        pts = np.asarray(points, dtype=np.float64)
        ts = None if time_offset is None else np.asarray(time_offset, dtype=np.float64)
        if self.opt.no_ground:
            assert self.ground_mask is not None
            R_level = self.level(roll_pitch)
            pts, ts = remove_ground(pts, ts, self.ground_mask, R_level, self.opt.max_range_m)
            if len(pts) < self.MIN_POINTS:  # nothing to register on: the prediction stands
                self.fallbacks += 1
                self._predict(initial_guess, roll_pitch)
                return self.icp.last_pose.copy()
        self._register_frame(pts, deskew_stamps(ts, self.deskew), initial_guess, roll_pitch)
        return self.icp.last_pose.copy()

    def register_frame(self, frame: Frame) -> Array:
        """One frame's scan registered with its odometry samples as the guess (guess modes
        other than ``velocity``) and the last moving sample's IMU roll and pitch;
        T_lidar0_lidark (4, 4). The frame must hold a scan."""
        assert frame.scan is not None
        moving = [s for s in frame.odometry if s.dt > 0.0] or list(frame.odometry)
        rp = (moving[-1].roll, moving[-1].pitch) if moving else None
        guess = self.odometry_guess(frame.odometry) if self.opt.guess != "velocity" else None
        scan = frame.scan
        return self.register(scan.points, scan.time_offset, float(frame.t), guess, rp)

    def _predict(
        self, increment: Array | None, roll_pitch: tuple[float, float] | None = None
    ) -> None:
        """A scan left unregistered: the pose moves by the odometry increment (the rover
        dead-reckons), or by KISS-ICP's prediction without one; the map and the adaptive
        threshold stay as they were."""
        icp = self.icp
        step = icp.last_delta if increment is None else _orthonormal(increment)
        self.source_points.append(0)
        self.registrations.append(None)
        self.guess.track(increment, step)
        pose = _orthonormal(icp.last_pose @ step)
        levelled = self._levelled(pose, roll_pitch)
        if levelled is not pose:
            step, pose = invert(icp.last_pose) @ levelled, levelled
        icp.last_delta = step
        icp.last_pose = pose

    def _register_frame(
        self,
        pts: Array,
        stamps: Array,
        increment: Array | None,
        roll_pitch: tuple[float, float] | None = None,
    ) -> None:
        """KissICP.register_frame with an optional initial increment (see the class notes)."""
        icp = self.icp
        odometry, increment = increment, self.guess.seed(icp.last_delta, increment)
        frame = icp.preprocessor.preprocess(pts, stamps, icp.last_delta)
        source, frame_downsample = icp.voxelize(frame)
        self.source_points.append(len(source))
        sigma = icp.adaptive_threshold.get_threshold()
        guess = icp.last_pose @ (icp.last_delta if increment is None else increment)
        if increment is not None:  # products of IMU rotations drift off SO(3),
            guess = _orthonormal(guess)  # past what KISS-ICP's Sophus accepts
        new_pose = icp.registration.align_points_to_map(
            points=source,
            voxel_map=icp.local_map,
            initial_guess=guess,
            max_correspondance_distance=3 * sigma,
            kernel=sigma,
        )
        if increment is not None:
            new_pose = self._checked(new_pose, guess, source, 3 * sigma)
        else:
            self.registrations.append(None)
        new_pose = self._levelled(new_pose, roll_pitch)
        self.guess.track(odometry, invert(icp.last_pose) @ new_pose)
        icp.adaptive_threshold.update_model_deviation(np.linalg.inv(guess) @ new_pose)
        icp.local_map.update(frame_downsample, new_pose)
        icp.last_delta = np.linalg.inv(icp.last_pose) @ new_pose
        icp.last_pose = new_pose
        if self.opt.guess != "velocity" or increment is not None:
            from scipy.spatial import cKDTree

            self._target = (frame_downsample, cKDTree(frame_downsample))

    def _levelled(self, pose: Array, roll_pitch: tuple[float, float] | None) -> Array:
        """``pose`` through the tilt gate (``TiltGate.level``)."""
        return self.tilt.level(pose, roll_pitch)

    def _checked(self, pose: Array, guess: Array, source: Array, max_d: float) -> Array:
        """The registered pose, or the guess where ``check_registration`` rejects it; the
        first checked scan has no previous scan to check against and is kept."""
        if self._target is None:
            self.registrations.append(None)
            return pose
        target, tree = self._target
        reg = check_registration(
            pose, guess, self.icp.last_pose, source, target, tree, max_d, self.opt
        )
        self.registrations.append(reg)
        if reg.fallback:
            self.odometry_fallbacks += 1
            return guess
        return pose
