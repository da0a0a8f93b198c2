"""The one registry of SLAM variants: every built-in and every plug-in is one ``VariantSpec``.

A spec names a variant, says in one line what it is, which sensor inputs it needs
(``INPUTS``: odometry, observations, scans), carries its options (a frozen dataclass, recorded
in ``metrics.json``) and, for plug-ins, the ``module:attr`` of its estimator, imported only
when it runs (as Gymnasium's ``register(id, entry_point=...)``). ``roverslam bench``,
``sweep``, ``suite``, the real-data benchmarks and ``benchmarks/`` all read it, so a name
means one thing everywhere.

Landmark back ends (``associates``) are run with an association and named with it:
``ekf-jcbb``, ``isam2-oracle``. A bare name the user types (``ekf``) is an alias that takes the
run's association; ``parse_variants`` resolves it, and ``resolve_name`` does the same for the
names inside ``--assert`` gates and baselines.

Plug-ins come from the entry-point group ``roverslam.variants`` of any installed package (the
entry point loads a ``VariantSpec`` or a sequence of them) or from ``--plugin module:attr``
(``load_plugins``). A plug-in estimator is a callable ``estimate(inputs: EstimatorInputs) ->
Estimate`` (``roverslam.slam.estimate``): it gets the sensor stream and the scenario's noise
settings, never the truth.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from typing import Any, Literal

from roverslam.datasets.errors import ConfigError
from roverslam.plugins import import_attr, load_entry_points, load_refs

log = logging.getLogger(__name__)

ENTRY_POINT_GROUP = "roverslam.variants"
INPUTS = ("odometry", "observations", "scans")
ASSOCIATIONS = ("oracle", "nn", "jcbb")
Family = Literal["dr", "ekf", "graph", "kiss", "plugin"]


@dataclass(frozen=True)
class NoOptions:
    """A variant without options of its own."""


@dataclass(frozen=True)
class EkfVariant:
    """An EKF-SLAM variant's switches (slam/ekf.py ``EkfOptions``); None takes the run's."""

    update: Literal["random", "all"] = "random"  # one random re-observed landmark, or all
    fej: bool = False  # first-estimates Jacobians (Huang, Mourikis & Roumeliotis 2010)
    slip_state: bool = False  # the slip ratio in the state
    joseph: bool | None = None  # Joseph-form update (None: the run's --joseph)
    order: Literal["update-first", "insert-first"] | None = None  # None: the run's --order
    motion: Literal["pose", "fuse"] | None = None  # LIDAR odometry: pose measurement or input


@dataclass(frozen=True)
class GraphVariant:
    """A GTSAM factor-graph variant (slam/graph/ ``run_graph``)."""

    solver: Literal["isam2", "lm"] = "isam2"
    lm_init: Literal["dead-reckoning", "isam2"] = "dead-reckoning"  # LM's initial values
    # iSAM2's step: Gauss-Newton, or Powell's dogleg (a trust region: RISE, Rosen et al. 2012)
    optimizer: Literal["gauss-newton", "dogleg"] = "gauss-newton"


@dataclass(frozen=True)
class KissVariant:
    """A KISS-ICP stream's switches over its preset (slam/lidar_odometry/ ``KissOptions``);
    None keeps the preset's value (and the scenario's ``estimation.lidar_odometry``)."""

    preset: Literal["rover", "car"] = "rover"
    no_ground: bool | None = None
    guess: Literal["odometry", "wheel"] | None = None
    max_points_per_voxel: int | None = None
    max_deviation_m: float | None = None
    max_deviation_deg: float | None = None
    tilt_gate_sigma: float | None = None

    def switches(self) -> dict[str, Any]:
        """The fields set (not None), the preset left out."""
        return {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if f.name != "preset" and getattr(self, f.name) is not None
        }


@dataclass(frozen=True)
class VariantSpec:
    """One registry entry (module doc)."""

    name: str  # the base name; landmark back ends are run as NAME-oracle|nn|jcbb
    description: str  # one line, shown by ``roverslam variants`` and in tables
    family: Family
    needs: tuple[str, ...]  # of INPUTS: what the dataset must carry for it to run
    options: Any = field(default_factory=NoOptions)  # a frozen dataclass
    associates: bool = False  # a landmark back end (takes an association suffix)
    entry_point: str | None = None  # plug-ins: "module:attr" of the estimator callable
    source: str = "built-in"  # built-in | the plug-in's package | --plugin

    def options_json(self) -> dict[str, Any]:
        """The options as metrics.json records them."""
        return asdict(self.options) if is_dataclass(self.options) else {}

    def load(self) -> Callable[..., Any]:
        """The plug-in's estimator callable (ConfigError naming the entry point)."""
        if self.entry_point is None:
            raise ConfigError(f"variant {self.name!r} has no entry point")
        return import_attr(self.entry_point, f"variant {self.name!r}")


_LM = "landmarks (range/bearing to rocks)"
BUILTINS: tuple[VariantSpec, ...] = (
    VariantSpec(
        "dr", "dead reckoning: wheel odometry and IMU yaw (paper Eqs. 6-7)", "dr", ("odometry",)
    ),
    VariantSpec(
        "ekf",
        "the paper's EKF-SLAM: one random re-observed landmark an epoch",
        "ekf",
        ("odometry", "observations"),
        EkfVariant(),
        True,
    ),
    VariantSpec(
        "ekf-all",
        "EKF-SLAM updating with every re-observed landmark",
        "ekf",
        ("odometry", "observations"),
        EkfVariant(update="all"),
        True,
    ),
    VariantSpec(
        "ekf-fej",
        "ekf with first-estimates Jacobians",
        "ekf",
        ("odometry", "observations"),
        EkfVariant(fej=True),
        True,
    ),
    VariantSpec(
        "ekf-all-fej",
        "ekf-all with first-estimates Jacobians",
        "ekf",
        ("odometry", "observations"),
        EkfVariant(update="all", fej=True),
        True,
    ),
    VariantSpec(
        "ekf-slip",
        "ekf-all-fej with the slip ratio in the state",
        "ekf",
        ("odometry", "observations"),
        EkfVariant(update="all", fej=True, slip_state=True),
        True,
    ),
    VariantSpec(
        "ekf-joseph",
        "ekf with Joseph-form updates",
        "ekf",
        ("odometry", "observations"),
        EkfVariant(joseph=True),
        True,
    ),
    VariantSpec(
        "ekf-update-first",
        "ekf updating before inserting new landmarks",
        "ekf",
        ("odometry", "observations"),
        EkfVariant(order="update-first"),
        True,
    ),
    VariantSpec(
        "isam2",
        "GTSAM iSAM2 factor graph over poses and " + _LM,
        "graph",
        ("odometry", "observations"),
        GraphVariant("isam2"),
        True,
    ),
    # a trust-region step where Gauss-Newton's overshoots: a sparse rock field's weakly
    # constrained directions (scenarios/long_1km.yaml; docs/design/graph_walk.md), at several
    # times the cost
    VariantSpec(
        "isam2-dogleg",
        "isam2 with Powell's dogleg steps (a trust region), for sparse landmarks",
        "graph",
        ("odometry", "observations"),
        GraphVariant("isam2", optimizer="dogleg"),
        True,
    ),
    # LM starts from iSAM2's solution of the same graph: from dead reckoning (~100 m off on
    # the paper's traverse) it can stop in a local minimum
    VariantSpec(
        "lm",
        "GTSAM batch Levenberg-Marquardt, started from iSAM2's solution",
        "graph",
        ("odometry", "observations"),
        GraphVariant("lm", "isam2"),
        True,
    ),
    # LIDAR odometry: KISS-ICP with the rover preset, its car default (what tuning buys),
    # without the ground, its constant velocity corrected by the odometry and IMU (2 map
    # points a voxel, for the demo's time budget: ``bench_kiss.py`` compares), seeded by the
    # odometry alone (slam/lidar_odometry/)
    VariantSpec(
        "kiss-icp",
        "KISS-ICP on whole scans, rover preset, constant velocity",
        "kiss",
        ("scans",),
        KissVariant(no_ground=False),
    ),
    VariantSpec(
        "kiss-icp-car",
        "KISS-ICP with its own car defaults",
        "kiss",
        ("scans",),
        KissVariant(preset="car"),
    ),
    VariantSpec(
        "kiss-icp-noground",
        "KISS-ICP on the rocks alone (ground removed)",
        "kiss",
        ("scans",),
        KissVariant(no_ground=True),
    ),
    VariantSpec(
        "kiss-icp-odom",
        "KISS-ICP seeded by wheel odometry and IMU",
        "kiss",
        ("scans", "odometry"),
        KissVariant(guess="odometry", max_points_per_voxel=2),
    ),
    VariantSpec(
        "kiss-icp-wheel",
        "KISS-ICP seeded by the wheels, deviations bounded",
        "kiss",
        ("scans", "odometry"),
        KissVariant(guess="wheel", max_deviation_m=0.15, max_deviation_deg=4.0),
    ),
    # the rocks alone, seeded like kiss-icp-odom; its tilt held within 3 sigma of the IMU's
    # (a few rock returns hardly constrain it)
    VariantSpec(
        "kiss-icp-noground-odom",
        "KISS-ICP on the rocks, seeded by wheels and IMU, tilt gated by the IMU",
        "kiss",
        ("scans", "odometry"),
        KissVariant(no_ground=True, guess="odometry", tilt_gate_sigma=3.0),
    ),
    # the EKF with kiss-icp-noground-odom's poses as measurements in their drifting map frame
    # (slam/lo_pose.py), on the wheels' motion
    VariantSpec(
        "ekf-lo",
        "ekf with the rock registrations' heading in their map frame",
        "ekf",
        ("odometry", "observations", "scans"),
        EkfVariant(motion="pose"),
        True,
    ),
    # the same increments fused with the wheel's as the motion input (slam/increment.py)
    VariantSpec(
        "ekf-lo-inc",
        "ekf with the rock registrations fused as motion increments",
        "ekf",
        ("odometry", "observations", "scans"),
        EkfVariant(motion="fuse"),
        True,
    ),
)
DEFAULT_VARIANTS = (
    "dr",
    "ekf",
    "ekf-all",
    "ekf-fej",
    "ekf-all-fej",
    "isam2",
    "lm",
    "kiss-icp-noground-odom",
    "ekf-lo",
)  # one KISS-ICP stream (kiss-icp-noground-odom, which ekf-lo takes); the other KISS-ICP
# streams beside it: ``benchmarks/bench_kiss.py``

_REGISTRY: dict[str, VariantSpec] = {s.name: s for s in BUILTINS}
_entry_points_loaded = False


def register(spec: VariantSpec, *, replace: bool = False) -> VariantSpec:
    """Add a plug-in's spec; a name already taken (a built-in or another plug-in) is a
    ConfigError unless ``replace`` (the same plug-in loaded again)."""
    if not isinstance(spec, VariantSpec):
        raise ConfigError(f"a plug-in must give VariantSpec objects, got {type(spec).__name__}")
    bad = [i for i in spec.needs if i not in INPUTS]
    if bad or not spec.name or not spec.name.replace("-", "").replace("_", "").isalnum():
        raise ConfigError(
            f"plug-in variant {spec.name!r}: "
            + (f"unknown inputs {bad} (known: {', '.join(INPUTS)})" if bad else "bad name")
        )
    old = _REGISTRY.get(spec.name)
    taken = old is not None and (old.source == "built-in" or not replace)
    if taken and old != spec:
        raise ConfigError(f"plug-in variant {spec.name!r}: the name is taken ({old.source})")
    if spec.family != "plugin" or spec.entry_point is None:
        raise ConfigError(
            f"plug-in variant {spec.name!r}: needs family 'plugin' and an entry_point"
        )
    if spec.associates:
        raise ConfigError(f"plug-in variant {spec.name!r}: plug-ins associate on their own")
    _REGISTRY[spec.name] = spec
    return spec


def load_plugins(refs: Iterable[str]) -> list[str]:
    """Register the specs of each ``--plugin module:attr`` (a VariantSpec, a sequence of them,
    or a function returning either: roverslam/plugins.py); returns the names registered."""
    return load_refs(refs, VariantSpec, lambda s: register(s, replace=True))


def _load_entry_points() -> None:
    """Register the installed packages' ``roverslam.variants`` entry points, once."""
    global _entry_points_loaded
    if not _entry_points_loaded:
        _entry_points_loaded = True
        load_entry_points(ENTRY_POINT_GROUP, VariantSpec, lambda s: register(s, replace=True))


def registry() -> dict[str, VariantSpec]:
    """Every variant, built-ins first, then the installed and ``--plugin`` plug-ins."""
    _load_entry_points()
    return dict(_REGISTRY)


def spec(name: str) -> VariantSpec:
    """The spec of a resolved or bare variant name; ConfigError if unknown."""
    return registry()[split_variant(name)[0]]


def split_variant(name: str) -> tuple[str, str | None]:
    """(base, association) of a resolved or bare variant name; ConfigError if unknown."""
    reg = registry()
    for assoc in ASSOCIATIONS:
        base = name.removesuffix(f"-{assoc}")
        if base != name and base in reg and reg[base].associates:
            return base, assoc
    if name in reg:
        return name, None
    raise ConfigError(
        f"unknown variant {name!r} (known: {', '.join(reg)}; each landmark back end also as "
        "NAME-oracle|nn|jcbb; `roverslam variants` lists them)"
    )


def variant_family(name: str) -> str:
    """The family (dr, ekf, graph, kiss, plugin) of a variant name."""
    return spec(name).family


def known_variants() -> list[str]:
    """Every runnable name: plain ones, and each landmark back end with every association."""
    out = []
    for base, s in registry().items():
        out += [f"{base}-{a}" for a in ASSOCIATIONS] if s.associates else [base]
    return out


def resolve_name(name: str, association: str) -> str:
    """The name as run: a bare landmark back end takes ``association`` (``ekf`` ->
    ``ekf-jcbb``); ConfigError if unknown."""
    base, assoc = split_variant(name)
    return f"{base}-{assoc or association}" if registry()[base].associates else base


def parse_variants(text: str | Sequence[str], association: str = "jcbb") -> list[str]:
    """Variant names, resolved (``resolve_name``), duplicates dropped; unknown names are a
    ConfigError naming them and the known ones."""
    if association not in ASSOCIATIONS:
        raise ConfigError(f"--association: {association!r} is not one of {', '.join(ASSOCIATIONS)}")
    if isinstance(text, str):
        raw = text.split(",")
    elif isinstance(text, (list, tuple)) and all(isinstance(v, str) for v in text):
        raw = list(text)
    else:
        raise ConfigError(f"--variants: expected names, got {type(text).__name__}")
    names = [v.strip() for v in raw if v.strip()]
    out, bad = [], []
    for v in names:
        try:
            out.append(resolve_name(v, association))
        except ConfigError:
            bad.append(v)
    if bad or not names:
        raise ConfigError(
            f"--variants: unknown {', '.join(bad) or '(none given)'} "
            f"(known: {', '.join(registry())}, each landmark back end also as "
            "NAME-oracle|nn|jcbb; `roverslam variants` lists them)"
        )
    return list(dict.fromkeys(out))


def paper_variants(names: Sequence[str]) -> list[str]:
    """The variants of ``names`` to run in the paper's setting beside them: every landmark
    back end with the oracle, dead reckoning as it is; the LIDAR-odometry variants (KISS-ICP,
    ekf-lo) and plug-ins left out (the paper's EKF has wheel odometry)."""
    out = []
    for n in names:
        s = spec(n)
        if s.family in ("kiss", "plugin") or "scans" in s.needs:
            continue
        out.append(f"{s.name}-oracle" if s.associates else s.name)
    return list(dict.fromkeys(out))


def missing_inputs(name: str, available: Iterable[str]) -> str | None:
    """Why variant ``name`` cannot run on a dataset carrying ``available`` inputs (None: it
    can)."""
    have = set(available)
    lack = [i for i in spec(name).needs if i not in have]
    return f"the dataset has no {' and no '.join(lack)}" if lack else None


def describe() -> list[dict[str, Any]]:
    """One row per variant for ``roverslam variants``: name, names it runs as, description,
    needs, source, options."""
    rows = []
    for s in registry().values():
        rows.append(
            {
                "name": s.name,
                "runs_as": [f"{s.name}-{a}" for a in ASSOCIATIONS] if s.associates else [s.name],
                "description": s.description,
                "needs": list(s.needs),
                "source": s.source,
                "default": s.name in DEFAULT_VARIANTS,
                "options": s.options_json(),
            }
        )
    return rows


def resolve_gates(gates: Sequence[str], association: str, names: Sequence[str]) -> list[str]:
    """``--assert`` gates with their variant names as run (``ekf.final_error_m`` ->
    ``ekf-jcbb.final_error_m``), checked before anything runs: a variant that is unknown or
    not among ``names`` is a ConfigError naming the gate."""
    from roverslam.slam.gates import parse_assertion

    out = []
    for g in gates:
        left, op, right = parse_assertion(g)
        sides = []
        for operand in (left, right):
            variant, dot, metric = operand.partition(".")
            if dot and not _is_number(operand):
                try:
                    variant = resolve_name(variant, association)
                except ConfigError:
                    raise ConfigError(f"--assert {g!r}: unknown variant {variant!r}") from None
                if variant not in names:
                    raise ConfigError(
                        f"--assert {g!r}: {variant!r} is not run (running: {', '.join(names)})"
                    )
                operand = f"{variant}.{metric}"
            sides.append(operand)
        out.append(f"{sides[0]} {op} {sides[1]}")
    return out


def resolve_metrics_names(metrics: dict[str, Any], association: str) -> dict[str, Any]:
    """A metrics.json (a baseline) with its variant names as run: a file written with bare
    names (``ekf``) compares with this run's ``ekf-jcbb``; names no registry knows (an
    uninstalled plug-in) are kept as they are."""
    variants = metrics.get("variants")
    if not isinstance(variants, dict):
        return metrics
    renamed = {}
    for name, m in variants.items():
        try:
            key = resolve_name(str(name), association)
        except ConfigError:
            key = name
        renamed.setdefault(key, m)
    return metrics | {"variants": renamed}


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
