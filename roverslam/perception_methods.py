"""The one registry of perception methods: ground segmenters and rock detectors, built-in or
plug-in, each one ``PerceptionMethodSpec``.

A spec names a method, says in one line what it is, its ``kind`` (``ground``: a ground mask
per scan; ``rocks``: rock detections per scan), carries its options (a frozen dataclass,
recorded in ``metrics.json``), the Python modules it needs beyond roverslam's own
(``requires``: a method whose module is absent is skipped with that reason) and the
``module:attr`` of its factory, imported only when it runs (as Gymnasium's
``register(id, entry_point=...)``, and as ``roverslam/variants.py`` does for SLAM back ends).

The factory is called once per run as ``factory(options)`` and returns the method: a callable
``method(inputs: PerceptionInputs)`` that returns, for ``ground``, the (N,) bool mask of the
ground returns, and for ``rocks``, a list of detections, each with ``centre`` ((3,) [m] level
frame), ``cov_xy`` ((2, 2) [m^2] its horizontal covariance) and ``support`` (the indices of its
returns in the scan), as ``roverslam.perception.landmarks.Detection``. A method gets the sensor
stream only (the scan, levelled by the IMU's roll and pitch, and the sensor model), never the
truth's labels or poses.

Plug-ins come from the entry-point group ``roverslam.perception`` of any installed package
(the entry point loads a ``PerceptionMethodSpec`` or a sequence of them) or from
``load_plugins(["module:attr"])``.
"""

from __future__ import annotations

import importlib.util
import logging
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field, is_dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from roverslam.datasets.errors import ConfigError
from roverslam.datasets.records import Scan
from roverslam.perception.clustering import EuclideanParams
from roverslam.perception.ground import GroundParams
from roverslam.perception.landmarks import ExtractParams
from roverslam.perception.lidar import LidarModel
from roverslam.perception.patchwork import PatchworkParams
from roverslam.plugins import import_attr, load_entry_points, load_refs
from roverslam.variants import NoOptions

log = logging.getLogger(__name__)

ENTRY_POINT_GROUP = "roverslam.perception"
KINDS = ("ground", "rocks")
Kind = Literal["ground", "rocks"]


@dataclass(frozen=True, slots=True)
class PerceptionInputs:
    """One scan as a perception method sees it: the sensor stream only."""

    scan: Scan  # the returns, lidar frame
    T_level_lidar: NDArray[np.float64]  # (4, 4) lidar -> level frame (z up, x along the
    # heading, no translation), from the IMU's roll and pitch and the mount
    points_level: NDArray[np.float64]  # (N, 3) [m] the returns in the level frame (sensor at
    # the origin): scan.points rotated by T_level_lidar
    model: LidarModel  # the sensor (beam table, columns, range noise)
    sensor_height_m: float  # [m] the LIDAR above the ground under the rover (the mount)


def perception_inputs(
    scan: Scan, T_level_lidar: NDArray[np.float64], model: LidarModel, sensor_height_m: float
) -> PerceptionInputs:
    """What a method gets of one scan: the scan, its returns rotated into the level frame by
    ``T_level_lidar`` (e.g. ``perception.landmarks.level_from_attitude``), the sensor model and
    the mount height [m]."""
    pts = scan.points.astype(np.float64) @ np.asarray(T_level_lidar)[:3, :3].T
    return PerceptionInputs(scan, T_level_lidar, pts, model, sensor_height_m)


@dataclass(frozen=True)
class PerceptionMethodSpec:
    """One registry entry (module doc)."""

    name: str
    description: str  # one line
    kind: Kind
    entry_point: str  # "module:attr" of the factory: factory(options) -> method
    options: Any = field(default_factory=NoOptions)  # a frozen dataclass
    requires: tuple[str, ...] = ()  # importable modules the method needs (optional extras)
    source: str = "built-in"  # built-in | the plug-in's package | the --plugin reference

    def options_json(self) -> dict[str, Any]:
        return asdict(self.options) if is_dataclass(self.options) else {}

    def missing(self) -> str | None:
        """Why the method cannot run here (a required module absent), None when it can."""
        lack = [m for m in self.requires if importlib.util.find_spec(m) is None]
        if lack:
            return f"{', '.join(lack)} not installed (pip install {' '.join(lack)})"
        return None

    def make(self) -> Callable[[PerceptionInputs], Any]:
        """The method: the factory imported and called with the options (ConfigError naming
        the entry point when it cannot be imported)."""
        return import_attr(self.entry_point, f"perception method {self.name!r}")(self.options)


# -- the built-ins' factories (each imports its module when called) ---------------------------


def _ours_ground(options: GroundParams) -> Callable[[PerceptionInputs], NDArray[np.bool_]]:
    from roverslam.perception.ground import ground_mask

    return lambda inputs: ground_mask(inputs.points_level, options)


def _patchwork_ground(options: PatchworkParams) -> Callable[[PerceptionInputs], NDArray[np.bool_]]:
    from roverslam.perception.patchwork import PatchworkSegmenter

    made: dict[float, PatchworkSegmenter] = {}

    def method(inputs: PerceptionInputs) -> NDArray[np.bool_]:
        h = round(float(inputs.sensor_height_m), 6)
        if h not in made:  # one instance per mount height (one per run in practice)
            made[h] = PatchworkSegmenter(h, options)
        return made[h](inputs.points_level, inputs.scan.intensity)

    return method


def _ours_rocks(options: ExtractParams) -> Callable[[PerceptionInputs], list]:
    from roverslam.perception.landmarks import detect_rocks

    return lambda inputs: detect_rocks(inputs.scan, inputs.model, options, inputs.T_level_lidar)


def _euclidean_rocks(options: EuclideanParams) -> Callable[[PerceptionInputs], list]:
    from roverslam.perception.clustering import detect_euclidean
    from roverslam.perception.ground import ground_mask

    def method(inputs: PerceptionInputs) -> list:
        ground = ground_mask(inputs.points_level)
        return detect_euclidean(inputs.points_level, ground, options)

    return method


_HERE = "roverslam.perception_methods"
BUILTINS: tuple[PerceptionMethodSpec, ...] = (
    PerceptionMethodSpec(
        "ours-ground",
        "local-plane grid ground segmentation (perception/ground.py)",
        "ground",
        f"{_HERE}:_ours_ground",
        GroundParams(),
    ),
    # the same pyramid from 1 m cells (1, 2, 4 m): a quarter of the fine cells, but planes too
    # wide for rough relief (benchmarks/bench_perception.py shows what the 0.5 m level buys)
    PerceptionMethodSpec(
        "ours-ground-coarse",
        "ours-ground from 1 m cells (no 0.5 m level)",
        "ground",
        f"{_HERE}:_ours_ground",
        GroundParams(cell_m=1.0, levels=3),
    ),
    PerceptionMethodSpec(
        "patchworkpp",
        "Patchwork++ (Lee et al. 2022), its defaults with the mount's sensor height",
        "ground",
        f"{_HERE}:_patchwork_ground",
        PatchworkParams(),
        requires=("pypatchworkpp",),
    ),
    PerceptionMethodSpec(
        "ours-rocks",
        "range-image clusters and sphere fits (perception/landmarks.py)",
        "rocks",
        f"{_HERE}:_ours_rocks",
        ExtractParams(),
    ),
    # the same with the low-clutter tests on (``ExtractParams.clutter_budget``): rocks of one
    # to four returns, and low ones, where the scan's terrain raises few clusters as high,
    # each placed behind its returns at the depth their height leaves; their covariance
    # scale calibrated on the scenes of ``covariance_scale``
    # (docs/design/perception.md, "Rocks of few returns where the clutter allows")
    PerceptionMethodSpec(
        "ours-rocks-low-clutter",
        "ours-rocks, and rocks of fewer returns where the scan's clutter floor allows them",
        "rocks",
        f"{_HERE}:_ours_rocks",
        ExtractParams(
            clutter_budget=1.0, low_clutter_covariance_scale=1.2, height_aware_depth=True
        ),
    ),
    PerceptionMethodSpec(
        "euclidean",
        "Euclidean clusters of the non-ground returns at their centroids (Rusu 2010)",
        "rocks",
        f"{_HERE}:_euclidean_rocks",
        EuclideanParams(),
    ),
)
DEFAULT_METHODS = (
    "ours-ground",
    "patchworkpp",
    "ours-rocks",
    "ours-rocks-low-clutter",
    "euclidean",
)

_REGISTRY: dict[str, PerceptionMethodSpec] = {s.name: s for s in BUILTINS}
_entry_points_loaded = False


def register(spec: PerceptionMethodSpec, *, replace_: bool = False) -> PerceptionMethodSpec:
    """Add a plug-in's spec; a name already taken is a ConfigError unless ``replace_`` (the
    same plug-in loaded again); so are an unknown kind and a bad name."""
    if not isinstance(spec, PerceptionMethodSpec):
        raise ConfigError(
            f"a perception plug-in must give PerceptionMethodSpec objects, got "
            f"{type(spec).__name__}"
        )
    if spec.kind not in KINDS:
        raise ConfigError(
            f"perception method {spec.name!r}: kind {spec.kind!r} is not one of {', '.join(KINDS)}"
        )
    if not spec.name or not spec.name.replace("-", "").replace("_", "").isalnum():
        raise ConfigError(f"perception method {spec.name!r}: bad name")
    old = _REGISTRY.get(spec.name)
    taken = old is not None and (old.source == "built-in" or not replace_)
    if taken and old != spec:
        raise ConfigError(f"perception method {spec.name!r}: the name is taken ({old.source})")
    _REGISTRY[spec.name] = spec
    return spec


def load_plugins(refs: Iterable[str]) -> list[str]:
    """Register the specs of each ``module:attr`` (a spec, a sequence of them, or a function
    returning either: roverslam/plugins.py); returns the names registered."""
    return load_refs(refs, PerceptionMethodSpec, lambda s: register(s, replace_=True))


def _load_entry_points() -> None:
    """Register the installed packages' ``roverslam.perception`` entry points, once."""
    global _entry_points_loaded
    if not _entry_points_loaded:
        _entry_points_loaded = True
        load_entry_points(
            ENTRY_POINT_GROUP, PerceptionMethodSpec, lambda s: register(s, replace_=True)
        )


def registry() -> dict[str, PerceptionMethodSpec]:
    """Every perception method: built-ins first, then the plug-ins."""
    _load_entry_points()
    return dict(_REGISTRY)


def parse_methods(text: str | Sequence[str]) -> list[PerceptionMethodSpec]:
    """The specs of comma-separated (or listed) method names, duplicates dropped; unknown or
    no names are a ConfigError naming them and the known ones."""
    raw = text.split(",") if isinstance(text, str) else list(text)
    names = list(dict.fromkeys(n.strip() for n in raw if n.strip()))
    reg = registry()
    bad = [n for n in names if n not in reg]
    if bad or not names:
        raise ConfigError(
            f"--methods: unknown {', '.join(bad) or '(none given)'} (known: {', '.join(reg)})"
        )
    return [reg[n] for n in names]


def describe() -> list[dict[str, Any]]:
    """One row per method: name, kind, description, source, options, and why it cannot run
    here (None when it can)."""
    return [
        {
            "name": s.name,
            "kind": s.kind,
            "description": s.description,
            "source": s.source,
            "options": s.options_json(),
            "unavailable": s.missing(),
        }
        for s in registry().values()
    ]
