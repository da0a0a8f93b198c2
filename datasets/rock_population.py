"""The Golombek & Rapp (1997) size-frequency law of rocks at Mars landing sites ("Size-frequency
distributions of rocks on Mars and Earth analog sites", JGR 102(E2)): the cumulative fractional
area covered by rocks of diameter >= D is F_k(D) = k exp(-q(k) D), q(k) = 1.79 + 0.152 / k.

The simulator draws its rocks from it (``sim.terrain``) and the landmark extractor takes its
prior on a rock's size from it (``perception.landmarks``); both read it here.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def golombek_rapp_q(k: float) -> float:
    """q(k) [1/m] of F_k(D) = k exp(-q D) for rock abundance k."""
    return 1.79 + 0.152 / k


def golombek_rapp_density(D: ArrayLike, k: float) -> NDArray[np.float64]:
    """Rocks per m^2 per m of diameter at diameter D [m] for rock abundance k: -dF_k/dD over a
    rock's area pi D^2 / 4."""
    D = np.asarray(D, dtype=np.float64)
    q = golombek_rapp_q(k)
    return k * q * np.exp(-q * D) / (np.pi * D**2 / 4.0)
