"""Tentative landmarks: a new detection joins the map only once it is confirmed.

A detection that no map landmark explains and that is individually far from all of them
(association.py: ``NEW``) may be a rock seen for the first time or clutter (a ground patch, a
spurious cluster). It starts a *tentative* landmark; the tentative becomes a map landmark when
it has been seen ``confirm_hits`` times within ``confirm_window`` epochs of its first sighting,
and is dropped otherwise (the M-of-N track initiation of Bar-Shalom & Fortmann 1988; the
provisional landmark list of Bailey & Durrant-Whyte 2006, part II, Sec. IV).

Frame. Tentatives are held in the rover's frame at the current epoch and carried from epoch to
epoch by the odometry increment (Eqs. 6-7 composed, ``motion.compose_odometry``), with that
increment's covariance. Their gate therefore holds only the sensor noise and the relative motion
since first sight, not the metres of absolute pose uncertainty (P0) that pose and a world-frame
position would share: a world-frame gate would add those metres twice and let clutter and
neighbouring rocks in. Matching is one-to-one, greedy by the planar Mahalanobis distance
D^2 = d^T (C_obs + C_tent)^-1 d inside chi^2_2(gate_prob), d the difference of the detection's
point (Eq. 8 from the origin of the rover frame) and the tentative's position; a hit fuses the
two in the plane (a 2-D Kalman update).

One implementation for every back end: the EKF inserts the confirmed landmark from the
confirming detection (Eqs. 8-10); the graphs add a factor for every hit (their poses are in the
graph).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.stats import chi2

from .estimate import Array
from .motion import OdometryNoise, insertion_jacobians

Hit = tuple[int, int]  # (epoch index, observation index within that epoch)


def into_next_frame(p: Array, rel: Array) -> Array:
    """Point p (2,) of the previous rover frame seen from the next one, the rover having moved
    by rel = (dx, dy, dpsi) (3,) expressed in the previous frame: R(dpsi)^T (p - t)."""
    c, s = np.cos(rel[2]), np.sin(rel[2])
    dx, dy = p[0] - rel[0], p[1] - rel[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy])


def into_next_frame_jacobians(p: Array, rel: Array) -> tuple[Array, Array]:
    """A = d(into_next_frame)/dp (2, 2) and B = d/d(rel) (2, 3)."""
    c, s = np.cos(rel[2]), np.sin(rel[2])
    dx, dy = p[0] - rel[0], p[1] - rel[1]
    A = np.array([[c, s], [-s, c]])
    B = np.array([[-c, -s, -s * dx + c * dy], [s, -c, -c * dx - s * dy]])
    return A, B


def increment_noise(noise: OdometryNoise) -> OdometryNoise:
    """The noise of yaw increments: as given in increment mode; in absolute mode the difference
    of two independent readings, sigma_psi sqrt(2)."""
    if noise.yaw_mode == "increment":
        return noise
    return replace(
        noise, sigma_yaw_rad=noise.sigma_yaw_rad * float(np.sqrt(2.0)), yaw_mode="increment"
    )


@dataclass(slots=True)
class Tentative:
    """A tentative landmark in the current rover frame."""

    xy: Array  # (2,) [m], current rover frame
    cov: Array  # (2, 2) [m^2]
    first: int  # epoch index of the first sighting
    hits: list[Hit] = field(default_factory=list)


class TentativeMap:
    """The tentative landmarks of one estimator (see module doc)."""

    def __init__(self, confirm_hits: int, confirm_window: int, gate_prob: float) -> None:
        if confirm_hits < 1 or confirm_window < confirm_hits:
            raise ValueError("need 1 <= confirm_hits <= confirm_window")
        self.confirm_hits, self.confirm_window = int(confirm_hits), int(confirm_window)
        self.gate = float(chi2.ppf(gate_prob, 2))
        self.items: list[Tentative] = []
        self.counts = {"tentative_started": 0, "confirmed": 0, "expired": 0}

    def move(self, rel: Array, C_rel: Array) -> None:
        """Carry every tentative into the next rover frame (rel, C_rel: the odometry increment
        (3,) and its covariance (3, 3), both in the previous frame)."""
        for t in self.items:
            A, B = into_next_frame_jacobians(t.xy, rel)
            t.xy = into_next_frame(t.xy, rel)
            t.cov = A @ t.cov @ A.T + B @ C_rel @ B.T

    def observe(self, k: int, index: list[int], Z: Array, R: Array) -> list[list[Hit]]:
        """Epoch k's new detections: observation indices ``index`` with Z (n, 2) = (r, beta)
        and covariances R (n, 2, 2). Returns the hits of each tentative confirmed now (in
        time order; the last is the confirming detection of epoch k)."""
        alive = [t for t in self.items if k - t.first < self.confirm_window]
        self.counts["expired"] += len(self.items) - len(alive)
        self.items = alive
        n = len(index)
        if n == 0:
            return []
        pts = np.column_stack([Z[:, 0] * np.cos(Z[:, 1]), Z[:, 0] * np.sin(Z[:, 1])])
        C = np.empty((n, 2, 2))
        for a in range(n):
            _, G_z = insertion_jacobians(np.zeros(3), Z[a])
            C[a] = G_z @ R[a] @ G_z.T
        matched = np.full(n, -1, dtype=np.int64)
        if self.items:
            T = np.array([t.xy for t in self.items])
            TC = np.array([t.cov for t in self.items])
            d = pts[:, None, :] - T[None, :, :]
            S = C[:, None] + TC[None, :]
            det = S[..., 0, 0] * S[..., 1, 1] - S[..., 0, 1] * S[..., 1, 0]
            if not np.all(det > 0):
                raise np.linalg.LinAlgError("singular tentative innovation covariance")
            x, y = d[..., 0], d[..., 1]
            D2 = (S[..., 1, 1] * x * x - 2 * S[..., 0, 1] * x * y + S[..., 0, 0] * y * y) / det
            taken: set[int] = set()
            for flat in np.argsort(D2, axis=None):
                a, j = divmod(int(flat), len(self.items))
                if not D2[a, j] < self.gate:
                    break
                if matched[a] >= 0 or j in taken:
                    continue
                matched[a] = j
                taken.add(j)
        confirmed: list[list[Hit]] = []
        done: set[int] = set()
        for a in range(n):
            j = int(matched[a])
            if j < 0 and self.confirm_hits == 1:
                self.counts["tentative_started"] += 1
                confirmed.append([(k, index[a])])
                continue
            if j < 0:
                self.items.append(Tentative(pts[a].copy(), C[a].copy(), k, [(k, index[a])]))
                self.counts["tentative_started"] += 1
                continue
            t = self.items[j]
            K = t.cov @ np.linalg.inv(t.cov + C[a])
            t.xy = t.xy + K @ (pts[a] - t.xy)
            t.cov = (np.eye(2) - K) @ t.cov
            t.cov = 0.5 * (t.cov + t.cov.T)
            t.hits.append((k, index[a]))
            if len(t.hits) >= self.confirm_hits:
                confirmed.append(list(t.hits))
                done.add(j)
        self.counts["confirmed"] += len(confirmed)
        self.items = [t for j, t in enumerate(self.items) if j not in done]
        return confirmed
