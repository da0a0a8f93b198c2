"""CI accuracy gates on a metrics.json: ``--assert`` expressions and a baseline comparison.

An assertion is ``OPERAND OP OPERAND`` with OP one of < <= > >= == != and each operand a number
or ``VARIANT.METRIC`` (e.g. ``ekf.final_error_m < 0.5``, ``isam2.ate_rmse_m <= ekf.ate_rmse_m``).
A baseline gate fails a variant's error metric (``metric_names.BASELINE_METRICS``) that grew
by more than the tolerance over the baseline's (lower is better; NEES/NIS, which are two-sided,
and run times, which are machine noise, are not compared). Malformed gates raise ConfigError
(the CLI's exit 2); each failed gate yields one message naming the gate and its figures (the
CLI's exit 1).

A baseline is read strictly (``read_metrics``): a regular UTF-8 file of at most
``MAX_JSON_BYTES`` holding a JSON object whose ``variants`` maps at least one name to an object
of metrics, each compared metric a finite number or null (null: not measured, so not
compared). A NaN or infinite baseline figure, a metric given as a string, a variant given as
a number are refused naming the file and the field. ``--tolerance``: a fraction in [0, 1]
(``0.1``) or a percentage (``10%``, any finite value >= 0, ``150%`` included); a bare number
above 1 is refused, since ``10`` would be read as 1000 %.
"""

from __future__ import annotations

import json
import math
import operator
import re
from pathlib import Path

from roverslam.datasets import validate
from roverslam.datasets.errors import ConfigError, DatasetError

from .metric_names import BASELINE_METRICS

OPS = {
    "<=": operator.le,
    ">=": operator.ge,
    "==": operator.eq,
    "!=": operator.ne,
    "<": operator.lt,
    ">": operator.gt,
}
_OPERAND = r"\s*([A-Za-z_][\w-]*\.[A-Za-z_]\w*|[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*"
_GATE = re.compile(rf"^{_OPERAND}(<=|>=|==|!=|<|>){_OPERAND}$")


def parse_assertion(text: str) -> tuple[str, str, str]:
    """(left, op, right) of a gate; ConfigError naming the gate when malformed."""
    m = _GATE.match(text)
    if not m:
        raise ConfigError(
            f"--assert {text!r}: malformed gate (expected 'VARIANT.METRIC OP VALUE' with OP one of "
            "<, <=, >, >=, ==, !=)"
        )
    return m.group(1), m.group(2), m.group(3)


def _value(operand: str, metrics: dict, gate: str) -> float:
    try:
        return float(operand)
    except ValueError:
        pass
    variant, metric = operand.split(".", 1)
    variants = metrics.get("variants", {})
    if variant not in variants:
        raise ConfigError(
            f"--assert {gate!r}: no variant {variant!r} in this run "
            f"(ran: {', '.join(variants) or 'none'})"
        )
    if metric not in variants[variant]:
        raise ConfigError(f"--assert {gate!r}: variant {variant!r} has no metric {metric!r}")
    v = variants[variant][metric]
    return float("nan") if v is None else float(v)


def assertion_verdicts(gates: list[str], metrics: dict) -> list[tuple[bool, str]]:
    """(passed, one line naming the gate and its figures) per gate, in order (a NaN figure
    fails its gate); every gate is parsed before any is checked."""
    parsed = [(g, *parse_assertion(g)) for g in gates]  # all malformed ones fail before any check
    verdicts = []
    for g, left, op, right in parsed:
        a, b = _value(left, metrics, g), _value(right, metrics, g)
        ok = not (math.isnan(a) or math.isnan(b)) and OPS[op](a, b)
        word = "ok" if ok else "FAILED"
        verdicts.append((ok, f"{word} --assert '{g}': {left} = {a:.6g}, {right} = {b:.6g}"))
    return verdicts


def check_assertions(gates: list[str], metrics: dict) -> list[str]:
    """Messages for the failed gates (a NaN figure fails its gate)."""
    return [line for ok, line in assertion_verdicts(gates, metrics) if not ok]


def parse_tolerance(text: str) -> float:
    """'10%' -> 0.10, '0.1' -> 0.1; ConfigError unless a finite fraction in [0, 1] or a finite
    percentage >= 0 ('150%' for more than 1)."""
    t = text.strip()
    percent = t.endswith("%")
    try:
        v = float(t[:-1]) / 100.0 if percent else float(t)
    except ValueError:
        raise ConfigError(
            f"--tolerance {text[:40]!r}: expected a fraction or a percentage"
        ) from None
    if not math.isfinite(v):
        raise ConfigError(f"--tolerance {text[:40]!r}: must be a finite number")
    if v < 0:
        raise ConfigError(f"--tolerance {text[:40]!r}: must be >= 0")
    if not percent and v > 1.0:
        raise ConfigError(
            f"--tolerance {text[:40]!r}: a bare number is a fraction and must be at most 1 "
            f"(100 %); write {v:g}% for {v:g} percent, or {v * 100:g}% if you meant that"
        )
    return v


MAX_JSON_BYTES = validate.MAX_JSON_BYTES


def read_metrics(path: Path) -> dict:
    """A metrics.json used as a baseline, checked as the module says; ConfigError naming the
    file and the field (DatasetError when it cannot be read at all)."""
    text = validate.read_text_file(path, MAX_JSON_BYTES, DatasetError, "baseline")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise ConfigError(f"{path}: baseline is not valid JSON: {err}") from None
    except RecursionError:
        raise ConfigError(f"{path}: baseline is nested too deeply") from None
    if not validate.json_depth_ok(data):
        raise ConfigError(f"{path}: baseline is nested too deeply")
    if not isinstance(data, dict) or not isinstance(data.get("variants"), dict):
        raise ConfigError(f"{path}: baseline has no 'variants' mapping")
    if not data["variants"]:
        raise ConfigError(f"{path}: baseline lists no variants (nothing to compare against)")
    for name, figures in data["variants"].items():
        where = f"{path}: variants.{name[:60]}"
        if not isinstance(figures, dict):
            raise ConfigError(f"{where}: expected an object of metrics, got {_kind(figures)}")
        for key in BASELINE_METRICS:
            v = figures.get(key)
            if v is None:
                continue
            if not validate.is_number(v):
                raise ConfigError(f"{where}.{key}: expected a number or null, got {_kind(v)}")
            if not math.isfinite(v):
                raise ConfigError(
                    f"{where}.{key}: {v} is not a finite figure (a baseline must hold what it "
                    "guards; null marks a metric not measured)"
                )
    return data


def _kind(v: object) -> str:
    names = {bool: "a boolean", str: "a string", list: "a list", dict: "an object"}
    return names.get(type(v), "a number" if validate.is_number(v) else type(v).__name__)


def baseline_changes(
    metrics: dict, baseline: dict, abs_tol_m: float = 1e-9
) -> list[tuple[str, str, float, float]]:
    """(variant, metric, baseline, now) of every error metric that moved, improvements too,
    for the report (``check_baseline`` decides which of them fail)."""
    rows = []
    for name, old in baseline["variants"].items():
        new = metrics.get("variants", {}).get(name) or {}
        for key in BASELINE_METRICS:
            a, b = new.get(key), old.get(key)
            if a is None or b is None or (isinstance(b, float) and math.isnan(b)):
                continue
            if math.isnan(a) or abs(a - b) > abs_tol_m:
                rows.append((name, key, float(b), float(a)))
    return rows


def check_baseline(
    metrics: dict, baseline: dict, tolerance: float, abs_tol_m: float = 1e-9
) -> list[str]:
    """Messages for each error metric more than ``tolerance`` (fraction) above the baseline,
    and for each baseline variant that this run did not run (a gate that silently skips what
    it was asked to guard guards nothing)."""
    ran = metrics.get("variants", {})
    failures = [
        f"FAILED baseline {name}: not in this run (ran: {', '.join(ran) or 'none'})"
        for name in baseline["variants"]
        if name not in ran
    ]
    for name, old in baseline["variants"].items():
        new = ran.get(name)
        if isinstance(new, dict):
            failures += [
                f"FAILED baseline {name}.{key}: {old[key]:.6g} in the baseline, not measured "
                "in this run"
                for key in BASELINE_METRICS
                if old.get(key) is not None and new.get(key) is None
            ]
    for name, key, b, a in baseline_changes(metrics, baseline, abs_tol_m):
        limit = b * (1.0 + tolerance) + abs_tol_m
        if math.isnan(a) or a > limit:
            failures.append(
                f"FAILED baseline {name}.{key}: {a:.6g} > {b:.6g} * (1 + {tolerance:g}) "
                f"= {limit:.6g}"
            )
    return failures


def baseline_report(
    metrics: dict, baseline: dict, tolerance: float, abs_tol_m: float = 1e-9
) -> tuple[list[str], str]:
    """What a person reads of the baseline gate: a line for each compared figure that moved
    by more than ``tolerance`` either way (``check_baseline``'s failures for the worse ones,
    ``improved`` lines for the better), and one closing verdict line."""
    failures = check_baseline(metrics, baseline, tolerance, abs_tol_m)
    compared = sum(
        1
        for name, old in baseline["variants"].items()
        for key in BASELINE_METRICS
        if old.get(key) is not None
        and (metrics.get("variants", {}).get(name) or {}).get(key) is not None
    )
    worse, improved = 0, []
    for name, key, b, a in baseline_changes(metrics, baseline, abs_tol_m):
        if math.isnan(a) or a > b * (1.0 + tolerance) + abs_tol_m:
            worse += 1
        elif a < b * (1.0 - tolerance) - abs_tol_m:
            rel = (a - b) / b if b else float("-inf")
            improved.append(f"improved baseline {name}.{key}: {b:.6g} -> {a:.6g} ({rel:+.1%})")
    head = "FAILED" if failures else "ok"
    verdict = (
        f"{head} baseline: {compared - worse - len(improved)} of {compared} figures within "
        f"{tolerance * 100:g}%, {len(improved)} improved beyond it, "
        f"{len(failures)} failed"
    )
    return failures + improved, verdict
