"""Each variant family of a bench run called on the run's shared sensor stream: dead reckoning,
the EKF (with its LIDAR-odometry inputs), the graph (``isam2`` and ``lm`` sharing one front-end
pass), KISS-ICP (its runs come from the frame pass) and the plug-ins (``EstimatorInputs``)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from roverslam.bench.settings import LO_FLOOR, LO_POSE, LO_STREAM
from roverslam.datasets.dataset import Dataset
from roverslam.slam.association import Gating
from roverslam.slam.dead_reckoning import run_dead_reckoning
from roverslam.slam.ekf import EkfOptions, run_ekf
from roverslam.slam.estimate import Epoch, Estimate
from roverslam.variants import spec, split_variant


def graph_options(opts: Any, association: str | None, gating: Gating, landmark_walk_m: float):
    """A graph variant's ``GraphOptions`` (slam/graph/options.py): its solver, LM start and
    iSAM2 step (``variants.GraphVariant`` ``opts``) with the run's association, gating and
    landmark walk [m] (what a bench run and the closed loop's ``--pose`` both build)."""
    from roverslam.slam.graph import GraphOptions

    return GraphOptions(
        opts.solver,
        association=association,  # type: ignore[arg-type]
        gating=gating,
        lm_init=opts.lm_init,
        optimizer=opts.optimizer,
        landmark_walk_m=landmark_walk_m,
    )


@dataclass
class VariantRunner:
    """What every variant of one bench run shares: the sensor stream and the settings."""

    epochs: list[Epoch]
    q0: np.ndarray
    P0: np.ndarray
    noise: Any
    gating: Gating
    ekf_options: dict[str, Any]
    choice_seed: int
    kiss_runs: dict[str, Estimate]
    lidar: list
    lidar_poses: np.ndarray | None = None  # LO_STREAM's base poses in its map frame
    names: tuple[str, ...] = ()  # the run's variants
    dataset: Dataset | None = None  # for the scans a plug-in asks for (read lazily)
    association: str = "jcbb"  # the run's association setting
    graph_pair: dict[str, Estimate] = field(default_factory=dict)  # the pair's other estimate

    def variant(self, n: str, ids: Any) -> Estimate | None:
        """The estimate of variant ``n`` (None: it cannot run on this dataset)."""
        base, assoc = split_variant(n)
        s = spec(n)
        if s.family == "dr":
            return run_dead_reckoning(self.epochs, self.q0, self.P0, self.noise)
        if s.family == "ekf":
            opts = {k: v for k, v in asdict(s.options).items() if v is not None}
            return self._ekf(n, opts, assoc, ids)
        if s.family == "graph":
            return self._graph(n, base, s.options, assoc, ids)
        if s.family == "plugin":
            return self._plugin(n, s)
        return self.kiss_runs.get(n)

    def _plugin(self, n: str, s: Any) -> Estimate:
        """A plug-in's estimate from the sensor stream (``EstimatorInputs``), never the truth."""
        from roverslam.slam.estimate import EstimatorInputs

        sc = self.dataset.scenario if self.dataset is not None else None
        inputs = EstimatorInputs(
            name=n,
            epochs=tuple(self.epochs),
            q0=self.q0.copy(),
            P0=self.P0.copy(),
            noise=self.noise,
            association=self.association,
            seed=self.choice_seed,
            T_base_lidar=np.array(self.dataset.T_base_lidar) if self.dataset else np.eye(4),
            scans=LazyScans(self.dataset) if "scans" in s.needs and self.dataset else None,
            options=s.options,
            sensors=sc.sensors.model_copy(deep=True) if sc is not None else None,
        )
        t0 = time.perf_counter()
        est = s.load()(inputs)
        if isinstance(est, Estimate) and not est.runtime_s:
            est.runtime_s = time.perf_counter() - t0
        if isinstance(est, Estimate) and not est.n_steps:
            est.n_steps = len(self.epochs)
        return est

    def _graph(self, n: str, base: str, opts: Any, assoc: str | None, ids: Any) -> Estimate:
        """A graph variant; ``isam2`` and ``lm`` in one run share one front-end pass
        (``run_isam2_and_lm``: each estimate as its own run would give it)."""
        from roverslam.slam.graph import GraphOptions, run_graph, run_isam2_and_lm

        if n in self.graph_pair:
            return self.graph_pair.pop(n)
        kw = {
            "association": assoc,
            "gating": self.gating,
            "landmark_walk_m": self.ekf_options["landmark_walk_m"],
        }
        pair = {"isam2": f"lm-{assoc}", "lm": f"isam2-{assoc}"}.get(base)
        if pair in self.names:
            lm_init = spec("lm").options.lm_init
            isam2, lm = run_isam2_and_lm(
                self.epochs, self.q0, self.P0, self.noise, GraphOptions(lm_init=lm_init, **kw), ids
            )
            mine, other = (isam2, lm) if base == "isam2" else (lm, isam2)
            self.graph_pair[pair] = other
            return mine
        o = graph_options(opts, **kw)
        return run_graph(self.epochs, self.q0, self.P0, self.noise, o, name=n, ids=ids)

    def _ekf(self, n: str, opts: dict, assoc: str | None, ids: Any) -> Estimate | None:
        o = self.ekf_options | opts | {"association": assoc}
        fusion = o.pop("motion", None)
        increments = lo_poses = None
        if fusion is not None:  # LIDAR odometry: a pose measurement or the motion input
            if LO_STREAM not in self.kiss_runs:
                return None
            from roverslam.slam.increment import (
                AGREEMENT_D2,
                lidar_motion_inputs,
                lidar_pose_inputs,
            )

            q_yaw = float(self.q0[2])
            if fusion == "pose":
                o["lo_frame"] = True
                lo_poses = lidar_pose_inputs(
                    self.epochs, self.lidar, self.lidar_poses, self.noise, q_yaw, LO_POSE
                )
                used = {"lidar_poses": sum(p.y is not None for p in lo_poses)}
                model = LO_POSE.notes()
            else:
                increments = lidar_motion_inputs(self.epochs, self.lidar, self.noise, q_yaw, fusion)
                used = {"lidar_increments": sum(i is not None for i in increments)}
                model = {
                    "floor": [LO_FLOOR[0], LO_FLOOR[1], float(np.rad2deg(LO_FLOOR[2]))],
                    "floor_units": ["m", "m", "deg"],
                }
        est = run_ekf(
            self.epochs,
            self.q0,
            self.P0,
            self.noise,
            EkfOptions(gating=self.gating, **o),
            seed=self.choice_seed,
            name=n,
            ids=ids,
            increments=increments,
            lo_poses=lo_poses,
        )
        if fusion is not None:  # what the LIDAR input was made of
            est.notes["lidar_registered"] = sum(i is not None for i in self.lidar)
            est.notes.update(used)
            est.notes["lidar_odometry"] = {
                "stream": LO_STREAM,
                "fusion": fusion,
                **model,
                "agreement_d2": AGREEMENT_D2,
            }
        return est


class LazyScans(Sequence):
    """A dataset's point clouds, read one at a time when a plug-in asks (no truth in a Scan)."""

    def __init__(self, dataset: Dataset) -> None:
        self._ds = dataset

    def __len__(self) -> int:
        return len(self._ds)

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        return self._ds[i].scan
