"""roverslam: planetary-rover navigation research toolkit.

Domain packages: ``roverslam.sim`` (ground truth), ``roverslam.perception`` (LIDAR and
landmarks), ``roverslam.slam`` (estimators and metrics), ``roverslam.datasets`` (records and
formats). This package is the composition root: the CLI and the pipelines.
"""

__version__ = "0.1.0"
