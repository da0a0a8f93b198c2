"""``run_bench``, the library function behind ``roverslam bench`` (and the sweep's runs): read the
dataset, run each variant (its time and peak memory measured; a failure kept apart from the
others), score them and write the results.

It is the only place that reads ground truth: to set the start (a draw from P0 around the true
first pose, seeded, or the true pose itself), to hand the ids to ``*-oracle`` variants and to
compute the metrics. Estimators see the epochs (odometry, IMU yaw, observations) and the scans.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from concurrent.futures import Future
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from roverslam.bench.detect import detected_ids
from roverslam.bench.estimators import VariantRunner
from roverslam.bench.inputs import BenchInputs, read_inputs, truth_stream
from roverslam.bench.output import clean_json, write_outputs
from roverslam.bench.scoring import observations_used, ratios, score, used_association
from roverslam.bench.settings import noise_json, setting_label
from roverslam.datasets.dataset import Dataset
from roverslam.resources import measured
from roverslam.slam.association import Gating
from roverslam.slam.estimate import Estimate
from roverslam.variants import DEFAULT_VARIANTS, parse_variants, spec, split_variant

log = logging.getLogger("roverslam.bench")  # the package's logger, as the CLI's log lines name it


@dataclass
class BenchPart:
    """The variants of a bench run that ran in another process (``run_part``): what the run
    read for all its variants (the skips, the frame pass's cost) and what the part's variants
    gave (estimates, failures, costs), for ``run_bench``'s ``beside`` to merge."""

    skipped: dict[str, str]  # the whole run's, in its order
    pass_cost: dict[str, Any]  # time and peak memory of the frame pass (KISS-ICP's)
    estimates: dict[str, Estimate]
    failed: dict[str, str]
    costs: dict[str, dict[str, Any]]
    wall_s: float = 0.0  # [s] the part's run, opening the dataset included
    cpu_s: float = 0.0  # [s] its process's CPU time meanwhile


def scan_variants(names: Sequence[str]) -> list[str]:
    """The variants of ``names`` that read scans (``VariantSpec.needs``): KISS-ICP's and those
    fusing LIDAR odometry (``LO_STREAM``), from the frame pass, and plug-ins that ask for
    them; the others read no scan."""
    return [n for n in names if "scans" in spec(n).needs]


def run_bench(
    dataset: Dataset,
    variants: list[str] | str = DEFAULT_VARIANTS,
    out: Path | None = None,
    *,
    seed: int = 0,
    observations: str = "extracted",
    association: Literal["oracle", "nn", "jcbb"] = "jcbb",
    start: Literal["sampled", "truth"] = "sampled",
    order: Literal["update-first", "insert-first"] = "insert-first",
    joseph: bool = False,
    gating: Gating | None = None,
    slip_model: bool = True,
    figures: bool = True,
    progress: bool = False,
    beside: tuple[Sequence[str], Future] | None = None,
    landmark_walk_m: float | None = None,
) -> dict[str, Any]:
    """Run ``variants`` on ``dataset``; write metrics.json, metrics.md, poses and figures into
    ``out`` (nothing written when None); return the metrics.json content. ``slip_model``
    False: the paper's odometry noise (no slip expected), else the scenario's ``estimation``.
    ``observations``: extracted, ideal or ``rocks:NAME`` (re-detected: bench/detect.py).
    ``landmark_walk_m`` [m]: the EKF's and graphs' landmark walk in place of the scenario's
    (``read_inputs``); metrics.json's ``options.landmark_walk_m`` is the one used.

    Estimators get the sensor stream only (``read_epochs``; plug-ins an ``EstimatorInputs``).
    The truth stream is read here for three things, each named: the start pose (a draw from P0
    around the true first pose, or the truth itself), the ids handed to ``*-oracle`` variants,
    and the scoring. A variant whose inputs (``VariantSpec.needs``) the dataset lacks is listed
    under ``skipped`` with the reason; one that raises, or returns no finite pose per epoch,
    under ``failed`` with its error, the others' results written all the same.

    ``beside`` (part, future): the variants ``part`` run elsewhere, the future's result their
    ``BenchPart`` (``run_part`` on this dataset with the same variants and settings); the
    others run here meanwhile, the frame pass left to the part when it holds every variant
    that needs scans (``scan_variants``: then ``dataset`` may come without its scans, opened
    with ``scans=False``). Each result is the one a single run gives."""
    names = parse_variants(variants, association)
    part = _resolved(beside[0], association) if beside is not None else set()
    mine = [n for n in names if n not in part]
    part_reads = _part_reads(names, part)
    inp = read_inputs(
        dataset,
        mine if part_reads else names,
        seed=seed,
        observations=observations,
        start=start,
        slip_model=slip_model,
        progress=progress,
        walk_m=landmark_walk_m,
    )
    true_ids, true_slip = _truth(dataset, observations, inp)
    rocks = dataset.landmarks
    rocks_xy = np.array([r.centre[:2] for r in rocks]).reshape(-1, 2)
    runner = _runner(inp, dataset, mine, gating or Gating(), order, joseph, association)
    estimates, failed, costs = run_variants(runner, mine, inp.skipped, true_ids)
    if beside is not None:
        done = beside[1].result()  # the part's variants, run meanwhile elsewhere
        merged = _merged(names, inp, done, part_reads, estimates, failed, costs)
        inp, estimates, failed, costs = merged
    options = {
        "setting": setting_label(observations, association, slip_model),
        "seed": seed,
        "observations": observations,
        "association": association,
        "start": start,
        "order": order,
        "joseph": joseph,
        "landmark_walk_m": inp.walk,
    } | _run_inputs(inp)
    scored = {
        n: _entry(inp, n, e, observations, rocks_xy, true_ids, true_slip, costs)
        for n, e in estimates.items()
    }
    metrics = _metrics(dataset, len(rocks), inp, options, scored, failed, association)
    if out is not None:
        write_outputs(Path(out), metrics, estimates, inp.truth, rocks_xy, figures)
    return metrics


def run_part(
    dataset: Dataset | Path,
    variants: list[str],
    part: Sequence[str],
    *,
    seed: int = 0,
    observations: str = "extracted",
    association: Literal["oracle", "nn", "jcbb"] = "jcbb",
    start: Literal["sampled", "truth"] = "sampled",
    order: Literal["update-first", "insert-first"] = "insert-first",
    joseph: bool = False,
    gating: Gating | None = None,
    slip_model: bool = True,
    landmark_walk_m: float | None = None,
) -> BenchPart:
    """The ``part`` of a ``run_bench`` of ``variants`` (same settings), for its ``beside``: the
    inputs read for all ``variants`` (their skips; the frame pass's registrations where any
    of ``part`` needs them), only ``part`` run. ``dataset`` a folder: opened here, sizes
    checked (a process of its own)."""
    t0, c0 = time.perf_counter(), time.process_time()
    if not isinstance(dataset, Dataset):
        from roverslam.datasets.loaders import open as open_dataset

        dataset = open_dataset(dataset, verify="sizes")
    names = parse_variants(variants, association)
    part = _resolved(part, association)
    mine = [n for n in names if n in part]
    inp = read_inputs(
        dataset,
        names if _part_reads(names, part) else mine,
        seed=seed,
        observations=observations,
        start=start,
        slip_model=slip_model,
        progress=False,
        walk_m=landmark_walk_m,
    )
    true_ids, _ = _truth(dataset, observations, inp)
    runner = _runner(inp, dataset, mine, gating or Gating(), order, joseph, association)
    estimates, failed, costs = run_variants(runner, mine, inp.skipped, true_ids)
    took = (time.perf_counter() - t0, time.process_time() - c0)
    return BenchPart(inp.skipped, inp.pass_cost, estimates, failed, costs, *took)


def _resolved(part: Sequence[str], association: str) -> set[str]:
    """A part's variant names as the run resolves them (``parse_variants``; none: empty)."""
    return set(parse_variants(list(part), association)) if part else set()


def _part_reads(names: list[str], part: set[str]) -> bool:
    """Whether a ``BenchPart`` of ``part`` reads the inputs of the whole run (its frame pass
    and skips): it holds the run's variants that need scans (then the other side reads only
    its own variants' inputs). ValueError when it holds some of them, not all."""
    scans = [n in part for n in scan_variants(names)]
    if any(scans) and not all(scans):
        raise ValueError("a bench part holds every variant that needs scans, or none of them")
    return any(scans)


def _merged(
    names: list[str],
    inp: BenchInputs,
    part: BenchPart,
    part_reads: bool,
    estimates: dict[str, Estimate],
    failed: dict[str, str],
    costs: dict[str, dict[str, Any]],
) -> tuple[BenchInputs, dict[str, Estimate], dict[str, str], dict[str, dict[str, Any]]]:
    """This process's inputs and results with a ``BenchPart``'s, in the run's order ``names``;
    the whole run's skips and frame pass from the side that read them (``part_reads``)."""
    if part_reads:
        specs = {n: spec(n) for n in names}
        inp = replace(
            inp,
            specs=specs,
            kiss=[n for n in names if specs[n].family == "kiss"],
            lo=[n for n in names if getattr(specs[n].options, "motion", None) is not None],
            skipped=part.skipped,
            pass_cost=part.pass_cost,
        )
    est, fail = estimates | part.estimates, failed | part.failed
    return (
        inp,
        {n: est[n] for n in names if n in est},
        {n: fail[n] for n in names if n in fail},
        costs | part.costs,
    )


def _truth(
    dataset: Dataset, observations: str, inp: BenchInputs
) -> tuple[list[tuple[int | None, ...]], np.ndarray]:
    """The truth stream's ids and slip (``truth_stream``); for ``rocks:NAME`` the ids of the
    re-detections (``detect.detected_ids``: their supports' point labels)."""
    ids, slip = truth_stream(dataset, observations)
    if inp.detector is not None:
        ids = detected_ids(dataset, inp.detector.supports)
    return ids, slip


def _run_inputs(inp: BenchInputs) -> dict[str, Any]:
    """metrics.json's record of what the run read: the start pose, the odometry noise and,
    for observations ``rocks:NAME``, the detector that made them (its options included)."""
    out = {"initial_pose": inp.q0.tolist(), "noise": noise_json(inp.noise)}
    return out | ({"detector": inp.detector.summary()} if inp.detector is not None else {})


def _runner(
    inp: BenchInputs,
    dataset: Dataset,
    names: list[str],
    gating: Gating,
    order: str,
    joseph: bool,
    association: str,
) -> VariantRunner:
    """What every variant of the run shares: the sensor stream, the start and the settings
    (the EKF's ``order`` and ``joseph`` with the run's landmark walk)."""
    return VariantRunner(
        epochs=inp.epochs,
        q0=inp.q0,
        P0=inp.P0,
        noise=inp.noise,
        gating=gating,
        ekf_options={"order": order, "joseph": joseph, "landmark_walk_m": inp.walk},
        choice_seed=inp.choice_seed,
        kiss_runs=inp.kiss_runs,
        lidar=inp.lidar,
        lidar_poses=inp.lidar_poses,
        names=tuple(names),
        dataset=dataset,
        association=association,
    )


def _drive(dataset: Dataset) -> dict[str, Any]:
    """``{"drive": ...}`` for a dataset driven in the closed loop (its manifest's ``drive``,
    ``roverslam generate --navigate``: the loop's map and pose modes), else empty."""
    drive = (getattr(dataset, "manifest", None) or {}).get("drive")
    return {"drive": drive} if drive is not None else {}


def _metrics(
    dataset: Dataset,
    n_rocks: int,
    inp: BenchInputs,
    options: dict[str, Any],
    scored: dict[str, Any],
    failed: dict[str, str],
    association: str,
) -> dict[str, Any]:
    """The metrics.json content: the dataset (``n_rocks``: its rocks), the options, each
    variant's entry, the skipped and failed variants and the ratios, made valid JSON
    (``clean_json``)."""
    sc = dataset.scenario
    metrics: dict[str, Any] = {
        "dataset": {
            "frames": len(inp.epochs),
            "scenario": sc.name if sc else None,
            "has_truth": inp.truth is not None,
            "n_rocks": n_rocks,
        }
        | _drive(dataset),
        "options": options,
        "variants": scored,
        "skipped": inp.skipped,
    }
    if failed:
        metrics["failed"] = failed
    return clean_json(metrics | ratios(metrics["variants"], association, inp.truth))


def run_variants(
    runner: VariantRunner, names: list[str], skipped: dict[str, str], true_ids: list
) -> tuple[dict[str, Estimate], dict[str, str], dict[str, dict[str, Any]]]:
    """Each variant not ``skipped`` run in turn, its time and peak memory measured
    (roverslam/resources.py); only ``*-oracle`` variants get ``true_ids``. Returns the
    estimates, the failures (variant -> why: it raised, returned no Estimate, or not one
    finite pose per epoch; the others run all the same) and the costs, by variant."""
    estimates: dict[str, Estimate] = {}
    failed: dict[str, str] = {}
    costs: dict[str, dict[str, Any]] = {}  # time and peak memory of each variant's run
    for n in names:
        if n in skipped:
            continue
        t0 = time.perf_counter()
        try:
            with measured() as costs[n]:
                # only oracle variants see the truth's ids
                est = runner.variant(n, true_ids if split_variant(n)[1] == "oracle" else None)
        except Exception as err:  # one variant's failure must not take the others' results
            log.warning("%s failed: %s: %s", n, type(err).__name__, err)
            failed[n] = f"{type(err).__name__}: {err}"
            continue
        if not isinstance(est, Estimate):
            failed[n] = f"returned {type(est).__name__}, not an Estimate"
            continue
        bad = estimate_problem(est, len(runner.epochs))
        if bad is not None:
            failed[n] = bad
            continue
        est.name = n
        estimates[n] = est
        log.info("%s: %.3f s", n, time.perf_counter() - t0)
    return estimates, failed, costs


def _entry(
    inp: BenchInputs,
    n: str,
    est: Estimate,
    observations: str,
    rocks_xy: np.ndarray,
    true_ids: list,
    true_slip: np.ndarray,
    costs: dict[str, dict[str, Any]],
) -> dict[str, Any]:
    """Variant ``n``'s metrics.json entry: its observations, the scores, its association, its
    registry entry and its peak memory (KISS-ICP's: the frame pass's)."""
    s = inp.specs[n]
    return (
        {"observations": observations_used(s, observations)}
        | score(est, inp.truth, rocks_xy, true_ids, true_slip)
        | {
            "association": used_association(est),
            "variant": {"base": s.name, "source": s.source},
            "variant_options": s.options_json(),
        }
        | memory(inp.pass_cost if s.family == "kiss" else costs.get(n, {}))
    )


def memory(cost: dict[str, Any]) -> dict[str, Any]:
    """A variant's peak memory as metrics.json records it (roverslam/resources.py): the
    process's peak while it ran and what the process held before [MiB]; KISS-ICP's are those
    of the frame pass it registers in."""
    if "peak_rss_mib" not in cost:
        return {}
    return {
        "peak_rss_mib": cost["peak_rss_mib"],
        "rss_before_mib": cost["rss_before_mib"],
        "cpu_s": cost["cpu_s"],
    }


def estimate_problem(est: Estimate, n_epochs: int) -> str | None:
    """Why an estimate cannot be scored (a plug-in's contract: one finite pose per epoch)."""
    poses = np.asarray(est.poses, dtype=float) if est.poses is not None else np.zeros((0, 3))
    if poses.shape != (n_epochs, 3):
        return f"poses of shape {poses.shape}, expected ({n_epochs}, 3): one (x, y, psi) an epoch"
    if not np.all(np.isfinite(poses)):
        k = int(np.argmin(np.all(np.isfinite(poses), axis=1)))
        return f"a non-finite pose at epoch {k}"
    return None
