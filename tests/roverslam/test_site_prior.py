"""The scenario's rock population is the landmark extractor's size prior."""

from __future__ import annotations

from roverslam.datasets.config import Scenario, scenario_from_dict
from roverslam.perception.landmarks import ExtractParams

from roverslam.scan_pipeline import extract_params_for, site_prior


def test_the_scenarios_rocks_are_the_extractors_prior() -> None:
    data = Scenario().model_dump(mode="json")
    data["site"]["rocks"] |= {
        "model": "golombek",
        "abundance_k": 0.15,
        "min_diameter_m": 0.3,
        "max_diameter_m": 1.5,
        "burial_fraction": 0.1,
    }
    p = extract_params_for(scenario_from_dict(data, "dense"))
    assert p.population_k == 0.15
    assert p.population_diameter_m == (0.3, 1.5)
    assert p.population_burial_fraction == 0.1
    assert p.covariance_scale == ExtractParams().covariance_scale  # the rest as the defaults


def test_a_population_the_user_set_stays() -> None:
    mine = ExtractParams(population_k=0.2)
    assert site_prior(mine, Scenario()) is mine
    assert site_prior(ExtractParams(), Scenario()) == ExtractParams()  # the defaults' site
