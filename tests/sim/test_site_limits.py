"""The site builder refuses a heightfield grid past the memory limit, before allocating it."""

from __future__ import annotations

import numpy as np
import pytest
from roverslam.datasets.config import Scenario
from roverslam.datasets.errors import ConfigError
from roverslam.sim.terrain import build_site, make_heightfield


def test_a_config_changed_past_validation_is_refused_naming_the_fields() -> None:
    """``model_copy(update=...)`` skips validation; the builder checks again."""
    sc = Scenario()
    huge = sc.site.model_copy(update={"resolution_m": 0.0001})
    with pytest.raises(ConfigError) as info:
        make_heightfield(huge, np.random.default_rng(0))
    msg = str(info.value)
    assert msg.startswith("site: extent_m 400 m x 400 m at resolution_m 0.0001 m")
    assert "4,000,001 x 4,000,001" in msg and "limit is 4 GiB" in msg
    with pytest.raises(ConfigError, match="resolution_m"):
        build_site(sc.model_copy(update={"site": huge}))


def test_a_site_within_the_limit_builds(small_scenario) -> None:
    hf = make_heightfield(small_scenario.site, np.random.default_rng(0))
    assert hf.heights.shape == (121, 121)
