"""roverslam.datasets: records, geometry, scenario configuration and on-disk formats.

The floor of the package star: ``sim``, ``perception`` and ``slam`` import this and never each
other.
"""

from .config import SOIL_PRESETS, Scenario, Soil, dump_yaml, load_scenario, scenario_from_dict
from .dataset import Dataset, Frame, InMemoryDataset
from .errors import ConfigError, DatasetError, RoverslamError
from .format import DatasetWriter, write_dataset
from .loaders import LOADERS, open, register
from .records import (
    GROUND_LABEL,
    Heightfield,
    Landmark,
    Mesh,
    OdometryStep,
    RangeBearing,
    Scan,
    Site,
    SoilMap,
    Trajectory,
)

__all__ = [
    "GROUND_LABEL",
    "LOADERS",
    "SOIL_PRESETS",
    "ConfigError",
    "Dataset",
    "DatasetError",
    "DatasetWriter",
    "Frame",
    "Heightfield",
    "InMemoryDataset",
    "Landmark",
    "Mesh",
    "OdometryStep",
    "RangeBearing",
    "RoverslamError",
    "Scan",
    "Scenario",
    "Site",
    "Soil",
    "SoilMap",
    "Trajectory",
    "dump_yaml",
    "load_scenario",
    "open",
    "register",
    "scenario_from_dict",
    "write_dataset",
]
