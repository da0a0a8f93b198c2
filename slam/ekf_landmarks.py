"""The EKF's landmark book: which state slots hold which landmark, provisional or confirmed.

Each landmark in the state, in state order, has a stable uid, its epoch of first sighting,
how often it was associated, whether it is confirmed (the M-of-N rule of tentative.py:
``confirm_hits`` associations within ``confirm_window`` epochs), and its first estimate (the
FEJ linearisation point, Huang, Mourikis & Roumeliotis 2010). The filter (ekf.py) owns the
state and covariance; this book owns the rest and says which slots to drop.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .estimate import Array


@dataclass
class LandmarkBook:
    """Per landmark slot j (state order): ``uid``, ``confirmed``, ``first`` (epoch), ``hits``
    and ``l_fe`` (first estimate (2,) [m], world frame); ``counts`` for the notes."""

    confirm_hits: int
    confirm_window: int
    uid: list[int] = field(default_factory=list)
    confirmed: list[bool] = field(default_factory=list)
    first: list[int] = field(default_factory=list)
    hits: list[int] = field(default_factory=list)
    l_fe: list[Array] = field(default_factory=list)
    next_uid: int = 0
    counts: dict[str, int] = field(
        default_factory=lambda: {"tentative_started": 0, "confirmed": 0, "expired": 0}
    )

    def add(self, k: int, at_once: bool, l_first: Array) -> int:
        """A new landmark appended at epoch ``k`` (confirmed ``at_once`` or provisional) with
        its first estimate; returns its uid."""
        u = self.next_uid
        self.uid.append(u)
        self.confirmed.append(at_once)
        self.first.append(k)
        self.hits.append(1)
        self.l_fe.append(l_first)
        self.next_uid += 1
        self.counts["tentative_started"] += int(not at_once)
        self.counts["confirmed"] += int(at_once)
        return u

    def hit(self, j: int) -> bool:
        """Slot ``j`` was associated once more; True when it is confirmed (now or before)."""
        self.hits[j] += 1
        if not self.confirmed[j] and self.hits[j] >= self.confirm_hits:
            self.confirmed[j] = True
            self.counts["confirmed"] += 1
        return self.confirmed[j]

    def expired(self, k: int) -> list[int]:
        """The provisional slots not confirmed within the window at epoch ``k``, forgotten
        here (the caller drops their rows and columns)."""
        gone = [
            j
            for j in range(len(self.uid))
            if not self.confirmed[j] and k - self.first[j] >= self.confirm_window
        ]
        if gone:
            self.counts["expired"] += len(gone)
            drop = set(gone)
            for lst in (self.uid, self.confirmed, self.first, self.hits, self.l_fe):
                lst[:] = [v for j, v in enumerate(lst) if j not in drop]
        return gone

    def indices(
        self, associations: list[NDArray[np.int64]]
    ) -> tuple[NDArray[np.int64], list[NDArray[np.int64]]]:
        """The confirmed landmarks' slots, and ``associations`` (uids per epoch) as indices
        into them (-1 for sightings of landmarks never confirmed)."""
        slots = np.array([j for j in range(len(self.uid)) if self.confirmed[j]], dtype=np.int64)
        index = {self.uid[j]: n for n, j in enumerate(slots)}
        assoc = [np.array([index.get(int(u), -1) for u in a], dtype=np.int64) for a in associations]
        return slots, assoc
