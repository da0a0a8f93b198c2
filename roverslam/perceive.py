"""The perception benchmark behind ``roverslam perceive``: every method of the perception
registry on the same scans, scored against the truth's point labels and rocks.

Each scan reaches a method as the sensor stream (``PerceptionInputs``: the scan levelled by the
IMU's roll and pitch, the sensor model, the mount height); the truth (point labels, rocks, the
true LIDAR pose) reaches only the scoring (``roverslam.perception.scoring``). Library functions
a notebook can call; the command (roverslam/cli/cmd_perceive.py) prints.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from roverslam.datasets.errors import DatasetError
from roverslam.datasets.io import atomic_write_bytes
from roverslam.datasets.records import Landmark, Scan
from roverslam.perception.evaluation import score_scan
from roverslam.perception.lidar import LidarModel
from roverslam.perception.scoring import (
    MethodScores,
    ground_counts,
    instance_counts,
    instances_from_supports,
    rock_point_counts,
)
from roverslam.perception_methods import PerceptionMethodSpec, perception_inputs

Array = NDArray[np.float64]
METRICS_NAME, TABLE_NAME, FIGURE_NAME = "metrics.json", "metrics.md", "perception.png"


@dataclass(frozen=True, slots=True)
class ScoredScan:
    """One scan with its truth: the sensor side (scan, model, levelling, mount height) goes
    to the methods, the truth side (labels, rocks, true LIDAR pose) to the scoring only."""

    index: int
    scan: Scan
    model: LidarModel
    T_level_lidar: Array  # (4, 4) from the IMU's roll and pitch and the mount
    sensor_height_m: float  # [m]
    labels: NDArray[np.uint32]  # truth: (N,) 0 ground, k rock k
    rocks: tuple[Landmark, ...]  # truth: every rock of the site
    T_world_lidar: Array  # truth: (4, 4)


def dataset_scans(
    path: Path, every: int = 1, preset: str | None = None
) -> tuple[Iterator[ScoredScan], int]:
    """The scans of the dataset at ``path`` (every ``every``-th frame that has a scan and
    point labels), and how many frames they are drawn from; DatasetError when the dataset has
    no scans, labels, ground truth or rocks to score against."""
    from roverslam.datasets import open as open_dataset
    from roverslam.datasets.config import Scenario
    from roverslam.generate import attitude_at
    from roverslam.perception.landmarks import level_from_attitude
    from roverslam.scan_pipeline import lidar_for

    ds = open_dataset(path)
    if ds.groundtruth is None or not ds.landmarks:
        raise DatasetError(f"{path}: no ground truth or landmarks to score against")
    if "scans" not in ds.sensor_streams:
        raise DatasetError(f"{path}: the dataset has no scans (velodyne/, labels/) to score")
    model = lidar_for(ds.scenario or Scenario(), preset)
    mount = ds.T_base_lidar
    odo = ds.odometry
    odo_t = np.array([s.t for s in odo])

    def frames() -> Iterator[ScoredScan]:
        for i in range(0, len(ds), every):
            frame, truth = ds[i], ds.frame_truth(i)
            if frame.scan is None or truth.point_labels is None:
                continue
            roll, pitch = attitude_at(odo, frame.t, odo_t)  # the IMU's, not the truth's
            yield ScoredScan(
                i,
                frame.scan,
                model,
                level_from_attitude(roll, pitch, mount),
                float(mount[2, 3]),
                truth.point_labels,
                ds.landmarks,
                ds.groundtruth.poses[i] @ mount,
            )

    return frames(), len(ds)


def scenario_scans(
    scenario: Any, n_scans: int, seed: int | None = None, preset: str | None = None
) -> Iterator[ScoredScan]:
    """``n_scans`` scans rendered along the scenario's straight start -> target line (evenly
    spaced, ends included), each seeded from ``SeedSequence(seed).spawn``; levelled by the
    rover's true roll and pitch (an IMU without noise: there is no traverse to draw one from)."""
    from roverslam.perception.landmarks import level_from_attitude
    from roverslam.perception.lidar import mount_from_config
    from roverslam.perception.renderer import LidarRenderer
    from roverslam.perception.scene import LidarScene
    from roverslam.scan_pipeline import lidar_for, straight_line_end_s, straight_line_pose
    from roverslam.sim.terrain import build_site

    model = lidar_for(scenario, preset)
    site = build_site(scenario)
    renderer = LidarRenderer(LidarScene.from_site(site), model)
    mount = mount_from_config(scenario)
    end = straight_line_end_s(scenario)
    root = np.random.SeedSequence(scenario.seed if seed is None else seed)
    for k, (t, ss) in enumerate(
        zip(np.linspace(0.0, end, n_scans), root.spawn(n_scans), strict=True)
    ):
        T_wb = straight_line_pose(scenario, site.heightfield, float(t))
        T_wl = T_wb @ mount
        res = renderer.render_full(T_wl, float(t), np.random.default_rng(ss), truth=False)
        R = T_wb[:3, :3]  # ZYX Euler angles, as the IMU's
        roll, pitch = math.atan2(R[2, 1], R[2, 2]), math.asin(-float(np.clip(R[2, 0], -1, 1)))
        yield ScoredScan(
            k,
            res.scan,
            model,
            level_from_attitude(roll, pitch, mount),
            float(mount[2, 3]),
            res.labels,
            site.rocks,
            T_wl,
        )


def run_methods(
    scans: Iterable[ScoredScan],
    methods: Sequence[PerceptionMethodSpec],
    warm_up: bool = True,
    repeat: int = 1,
) -> tuple[dict[str, MethodScores], dict[str, str]]:
    """Every runnable method on every scan: (scores by method name, {skipped name: why}).

    With ``warm_up`` each method first runs once, untimed and unscored, on the first scan (a
    JIT compile or a library's set-up is not a scan's cost). A scan's time is the best of
    ``repeat`` runs (on a shared machine the best is the least disturbed); the last is
    scored."""
    skipped = {s.name: why for s in methods if (why := s.missing()) is not None}
    runs = {s.name: (s, s.make()) for s in methods if s.name not in skipped}
    scores = {n: MethodScores(s.kind) for n, (s, _) in runs.items()}
    for k, sc in enumerate(scans):
        inputs = perception_inputs(sc.scan, sc.T_level_lidar, sc.model, sc.sensor_height_m)
        pts = inputs.points_level
        rng_m = np.hypot(pts[:, 0], pts[:, 1])
        if warm_up and k == 0:
            for _, method in runs.values():
                method(inputs)
        for name, (s, method) in runs.items():
            ms = math.inf
            for _ in range(max(1, repeat)):
                t0 = time.perf_counter()
                result = method(inputs)
                ms = min(ms, (time.perf_counter() - t0) * 1e3)
            acc = scores[name]
            acc.times_ms.append(ms)
            row: dict[str, Any] = {"index": sc.index, "points": len(pts), "time_ms": ms}
            if s.kind == "ground":
                mask = np.asarray(result, bool)
                if mask.shape != (len(pts),):
                    raise DatasetError(
                        f"perception method {name!r}: ground mask of shape {mask.shape} for a "
                        f"scan of {len(pts)} points (frame {sc.index})"
                    )
                c = ground_counts(mask, sc.labels, rng_m)
                acc.ground = c if acc.ground is None else acc.ground + c
                row |= {k: v for k, v in c.scores().items() if k != "by_range"}
            else:
                dets = list(result)
                supports = [np.asarray(d.support, np.int64) for d in dets]
                inst = instances_from_supports(supports, len(pts))
                rc = rock_point_counts(inst >= 0, sc.labels, rng_m)
                ic = instance_counts(inst, sc.labels)
                acc.rock_points = rc if acc.rock_points is None else acc.rock_points + rc
                acc.instances = ic if acc.instances is None else acc.instances + ic
                truth = score_scan(dets, sc.labels, sc.rocks, sc.T_world_lidar, sc.T_level_lidar)
                acc.detections.append(truth)
                row |= {
                    "detections": len(dets),
                    "matched": int(truth.det_matched.sum()),
                    "rocks_with_returns": int((truth.rock_returns >= 1).sum()),
                    "rock_point_iou": rc.scores()["iou"],
                    "instance_recall": ic.scores()["recall"],
                }
            acc.per_scan.append(row)
    return scores, skipped


def summarise_methods(
    scores: dict[str, MethodScores], skipped: dict[str, str], specs: Sequence[PerceptionMethodSpec]
) -> dict[str, Any]:
    """metrics.json's body: per method its pooled figures, options and per-scan rows, and a
    flat ``variants`` table (the leaderboard of ``roverslam.report``)."""
    by_name = {s.name: s for s in specs}
    methods, flat = {}, {}
    for name, acc in scores.items():
        s = by_name[name]
        m = acc.summary() | {
            "description": s.description,
            "source": s.source,
            "options": s.options_json(),
            "per_scan": acc.per_scan,
        }
        methods[name] = m
        row: dict[str, Any] = {"kind": s.kind, "time_ms_median": m["time_ms_median"]}
        if "ground" in m:
            row |= {f"ground_{k}": m["ground"][k] for k in ("f1", "precision", "recall", "iou")}
        if "detection" in m:
            d = m["detection"]
            row |= {
                "rock_recall": d["recall"],
                "rock_precision": d["precision"],
                "rock_recall_5_9_returns": d["by_returns"][1]["recall"],
                "rock_recall_5plus_returns": d["recall_min_returns"]["5"],
                "rock_recall_10plus_returns": d["recall_min_returns"]["10"],
                "centre_error_median_m": d["centre_error_median_m"],
                "nees_mean": d["nees_mean"],
                "nees_mean_in_gate": d["nees_mean_in_gate"],
                "rock_point_iou": m["rock_points"]["iou"],
                "instance_recall": m["instances"]["recall"],
                "instance_precision": m["instances"]["precision"],
            }
        flat[name] = row
    return {"methods": methods, "variants": flat, "skipped": skipped}


def _ratio_text(v: float | None, digits: int = 4) -> str:
    return "n/a" if v is None else f"{v:.{digits}f}"


def metrics_table(metrics: dict[str, Any]) -> str:
    """metrics.md: a table of the ground methods and one of the rock methods, then recall by
    range and by number of returns (Markdown)."""
    out = [f"# Perception: {metrics.get('dataset', '')}", ""]
    ms = metrics["methods"]
    ground = {n: m for n, m in ms.items() if "ground" in m}
    rocks = {n: m for n, m in ms.items() if "detection" in m}
    if ground:
        out += _ground_table(ground)
    if rocks:
        out += _rock_table(rocks) + _recall_tables(rocks)
    if metrics.get("skipped"):
        out += ["Skipped: " + "; ".join(f"{n} ({w})" for n, w in metrics["skipped"].items()), ""]
    return "\n".join(out)


def _ground_table(ground: dict[str, Any]) -> list[str]:
    """The Markdown lines of the ground methods' table (and a blank line)."""
    out = [
        "| ground method | F1 | precision | recall | IoU | ms / scan (median) |",
        "|---|---|---|---|---|---|",
    ]
    for n, m in ground.items():
        g = m["ground"]
        out.append(
            f"| {n} | {_ratio_text(g['f1'])} | {_ratio_text(g['precision'])} | "
            f"{_ratio_text(g['recall'])} | {_ratio_text(g['iou'])} | "
            f"{_ratio_text(m['time_ms_median'], 2)} |"
        )
    out.append("")
    return out


def _rock_table(rocks: dict[str, Any]) -> list[str]:
    """The Markdown lines of the rock methods' table (and a blank line)."""
    out = [
        "| rock method | recall | precision | point IoU | instance recall | centre error "
        "median [m] | NEES mean (2 dof) | ms / scan (median) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for n, m in rocks.items():
        d = m["detection"]
        out.append(
            f"| {n} | {_ratio_text(d['recall'], 3)} | {_ratio_text(d['precision'], 3)} | "
            f"{_ratio_text(m['rock_points']['iou'], 3)} | "
            f"{_ratio_text(m['instances']['recall'], 3)} | "
            f"{_ratio_text(d['centre_error_median_m'], 3)} | "
            f"{_ratio_text(d['nees_mean'], 2)} | {_ratio_text(m['time_ms_median'], 2)} |"
        )
    out.append("")
    return out


def _recall_tables(rocks: dict[str, Any]) -> list[str]:
    """The Markdown lines of the rock methods' recall by range and by number of returns, the
    bins those of the first method."""
    out: list[str] = []
    first = next(iter(rocks.values()))["detection"]
    tables = (
        ("range [m]", "by_range", [f"{r['lo']:g}-{r['hi']:g}" for r in first["by_range"]]),
        (
            "number of returns",
            "by_returns",
            [
                f"{r['lo']:g}-{r['hi'] - 1:g}" if r["hi"] is not None else f">= {r['lo']:g}"
                for r in first["by_returns"]
            ],
        ),
    )
    for what, key, heads in tables:
        out += [
            f"Recall by {what}, rocks with any return (rocks in brackets):",
            "",
            "| method | " + " | ".join(heads) + " |",
            "|---|" + "---|" * len(heads),
        ]
        for n, m in rocks.items():
            rows = m["detection"][key]
            pairs = (
                [(r["recall_any_return"], r["rocks_any_return"]) for r in rows]
                if key == "by_range"
                else [(r["recall"], r["rocks"]) for r in rows]
            )
            cells = [f"{_ratio_text(v, 2)} ({k})" for v, k in pairs]
            out.append(f"| {n} | " + " | ".join(cells) + " |")
        out.append("")
    out += _by_range_table(
        rocks,
        "by_range",
        "Mean range error of the found centres by range [mm] (+- its standard error): a bias "
        "along the line of sight",
        lambda r: _mm_text(r.get("range_error_mean_m"), r.get("range_error_se_m")),
    )
    out += _by_range_table(
        rocks,
        "nees_by_range",
        "NEES of the matched detections by range: mean inside the chi^2_2 0.999 gate (2 when "
        "the covariance is right) / share beyond it (0.001 when Gaussian) (detections in "
        "brackets)",
        lambda r: (
            f"{_ratio_text(r['nees_mean_in_gate'], 2)} / "
            f"{_ratio_text(r['beyond_gate'], 3)} ({r['detections']})"
        ),
    )
    return out


def _by_range_table(rocks: dict[str, Any], key: str, title: str, cell) -> list[str]:
    """The Markdown lines of one by-range table of the rock methods (``detection[key]`` rows,
    ``cell(row)`` each; the bins those of the first method), none where it has no such rows."""
    first = next(iter(rocks.values()))["detection"].get(key, [])
    if not first:
        return []
    heads = [f"{r['lo']:g}-{r['hi']:g}" for r in first]
    out = [title, "", "| method | " + " | ".join(heads) + " |", "|---|" + "---|" * len(heads)]
    for n, m in rocks.items():
        out.append(f"| {n} | " + " | ".join(cell(r) for r in m["detection"].get(key, [])) + " |")
    out.append("")
    return out


def _mm_text(mean: float | None, se: float | None) -> str:
    if mean is None:
        return "n/a"
    return f"{1e3 * mean:+.1f}" + ("" if se is None else f" +- {1e3 * se:.1f}")


def perceive(
    scans: Iterable[ScoredScan],
    methods: Sequence[PerceptionMethodSpec],
    out: Path | None = None,
    *,
    dataset: str = "",
    extra: dict[str, Any] | None = None,
    report: bool = True,
    figure: bool = True,
) -> dict[str, Any]:
    """Run and score ``methods`` on ``scans``; with ``out`` write metrics.json, metrics.md,
    perception.png (recall by range and by returns) and report.html there; ``extra``: keys
    recorded beside the figures (e.g. the frames drawn from)."""
    scores, skipped = run_methods(scans, methods)
    metrics = {"dataset": dataset} | (extra or {}) | summarise_methods(scores, skipped, methods)
    metrics["scans"] = max((m["scans"] for m in metrics["methods"].values()), default=0)
    if out is None:
        return metrics
    from roverslam.jsonio import to_json

    files = {"metrics": out / METRICS_NAME, "table": out / TABLE_NAME}
    if figure and metrics["methods"]:
        from roverslam.perception.viz import plot_perception_scores

        files["figure"] = plot_perception_scores(metrics["methods"], out / FIGURE_NAME)
    metrics["files"] = {k: str(v) for k, v in files.items()}
    atomic_write_bytes(files["metrics"], to_json(metrics).encode())
    atomic_write_bytes(files["table"], metrics_table(metrics).encode())
    if report:
        from roverslam.report import write_report

        page = write_report(
            out,
            {k: v for k, v in metrics.items() if k != "methods"},
            title=f"roverslam perceive: {dataset}",
            kind="bench",
        )
        metrics["files"]["report"] = str(page)
    return metrics
