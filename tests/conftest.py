"""Shared fixtures: small scenarios that build in well under a second."""

from __future__ import annotations

import numpy as np
import pytest
from roverslam.datasets.config import Scenario


def numerical_jacobian(f, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian of f at x (used by every Jacobian test)."""
    x = np.asarray(x, dtype=np.float64)
    f0 = np.asarray(f(x))
    J = np.zeros((f0.size, x.size))
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = eps
        J[:, i] = (np.asarray(f(x + d)).ravel() - np.asarray(f(x - d)).ravel()) / (2 * eps)
    return J


@pytest.fixture
def small_scenario() -> Scenario:
    """A 60 m x 60 m site at 0.5 m with 20 rocks: same code paths as the paper's, tiny."""
    return Scenario.model_validate(
        {
            "name": "small",
            "site": {
                "extent_m": (-10.0, 50.0, -10.0, 50.0),
                "resolution_m": 0.5,
                "roughness_m": 0.05,
                "rocks": {"count": 20, "on_path": 2},
            },
            "mission": {"target_m": (30.0, 40.0)},
            "seed": 3,
        }
    )
