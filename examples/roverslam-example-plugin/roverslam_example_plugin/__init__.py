"""An example roverslam plug-in: EKF localisation on an independent-landmark map (README)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from roverslam.slam.dead_reckoning import DeadReckoning
from roverslam.slam.estimate import Estimate, EstimatorInputs
from roverslam.slam.motion import insert, insertion_jacobians, observe_many

from roverslam.variants import VariantSpec


@dataclass(frozen=True)
class IndepOptions:
    gate_d2: float = 9.21  # chi-square 99 % quantile, 2 dof: association gate
    new_d2: float = 25.0  # farther than this from every landmark: a new one


def estimate(inputs: EstimatorInputs) -> Estimate:
    """Pose EKF on wheel odometry and IMU yaw, updated by range/bearing to landmarks mapped
    as independent Gaussians (nearest neighbour within ``gate_d2``)."""
    opt = inputs.options
    dr = DeadReckoning(inputs.q0, inputs.P0, inputs.noise)
    L: list[np.ndarray] = []  # landmark means (2,)
    C: list[np.ndarray] = []  # their covariances (2, 2)
    poses, covs, assoc, nis = [], [], [], []
    for ep in inputs.epochs:
        dr.predict(ep.odometry)
        labels = []
        for o in ep.observations:
            z, R = np.array([o.range, o.bearing]), np.asarray(o.covariance)
            best, best_d2 = -1, np.inf
            if L:  # every landmark's innovation and its covariance at once
                Lm, Cm = np.array(L), np.array(C)
                zh, H_qs, H_ls = observe_many(dr.q, Lm)
                Ss = H_qs @ dr.P @ H_qs.transpose(0, 2, 1) + H_ls @ Cm @ H_ls.transpose(0, 2, 1)
                Ss = Ss + R
                vs = z - zh
                vs[:, 1] = (vs[:, 1] + np.pi) % (2 * np.pi) - np.pi
                d2s = np.einsum("ni,ni->n", vs, np.linalg.solve(Ss, vs[..., None])[..., 0])
                best = int(np.argmin(d2s))
                best_d2 = float(d2s[best])
                best_fit = (H_qs[best], H_ls[best], Ss[best], vs[best])
            if best >= 0 and best_d2 < opt.gate_d2:
                H_q, H_l, S, v = best_fit
                K = dr.P @ H_q.T @ np.linalg.inv(S)  # the pose's update
                dr.q = dr.q + K @ v
                dr.P = (np.eye(3) - K @ H_q) @ dr.P
                Kl = C[best] @ H_l.T @ np.linalg.inv(S)  # then the landmark's own
                L[best] = L[best] + Kl @ v
                C[best] = (np.eye(2) - Kl @ H_l) @ C[best]
                labels.append(best)
                nis.append(best_d2)
            elif best_d2 > opt.new_d2:
                G_q, G_z = insertion_jacobians(dr.q, z)
                L.append(insert(dr.q, z))
                C.append(G_q @ dr.P @ G_q.T + G_z @ R @ G_z.T)
                labels.append(len(L) - 1)
            else:  # ambiguous: between the gate and a new landmark
                labels.append(-1)
        poses.append(dr.q.copy())
        covs.append(dr.P.copy())
        assoc.append(np.array(labels, dtype=np.int64))
    poses_a, covs_a = np.array(poses).reshape(-1, 3), np.array(covs).reshape(-1, 3, 3)
    return Estimate(
        name=inputs.name,
        times=np.array([e.t for e in inputs.epochs]),
        poses=poses_a,
        covariances=covs_a,
        online=poses_a,
        online_covariances=covs_a,
        landmark_xy=np.array(L).reshape(-1, 2),
        landmark_cov=np.array(C).reshape(-1, 2, 2),
        associations=assoc,
        nis=np.array(nis),
        notes={"association": "nn", "landmarks": len(L)},
    )


VARIANT = VariantSpec(
    name="ekf-indep",
    description="example plug-in: EKF localisation on an independent-landmark map",
    family="plugin",
    needs=("odometry", "observations"),
    options=IndepOptions(),
    entry_point="roverslam_example_plugin:estimate",
)
