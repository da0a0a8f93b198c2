"""The paper suite's headline: ten seeds of the paper's scenario, ranked on the SE(2)-aligned
ATE, with bootstrap intervals and paired Wilcoxon tests; its figures are the README's
headline table (``<!-- gen: suite suite_paper -->``, made by benchmarks/docs.py).

    OPENBLAS_NUM_THREADS=1 python -m benchmarks.bench_suite            # run (resumes), check
    OPENBLAS_NUM_THREADS=1 python -m benchmarks.bench_suite --update   # re-measure: write
        benchmarks/results/suite_paper.json from this run, then the docs' tables from it

The command it runs is printed first (``roverslam suite run paper ...``). The gate: every
variant's median of each reported metric lies inside the 95 % bootstrap interval that the
committed results file holds (so a run on another machine passes when its figures fall
inside the spread the suite measured, not within a fixed tolerance); the docs' tables equal
the ones made from the results files; the pairs asked for are reported with their p-values.
Exit 1 on a miss.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from roverslam.perception.landmarks import EXTRACTOR_VERSION

from benchmarks import docs  # the pages' tables from the results files
from benchmarks.common import ROOT, results_path, write_json

RESULTS = results_path("suite_paper")
VARIANTS = "dr,ekf,ekf-all,ekf-fej,ekf-all-fej,isam2"
PAIRS = ("ekf-all-fej:ekf", "isam2:ekf-all-fej", "ekf-all-fej:dr")
METRICS = (  # the ranking metric first: no estimator's unobservable start gauge moves it
    ("ate_se2_rmse_m", "ATE, SE(2)-aligned [m]"),
    ("final_error_origin_m", "final error, origin-aligned [m]"),
)


def command(out: Path, workers: int) -> list[str]:
    roverslam = str(Path(sys.executable).with_name("roverslam"))
    cmd = [roverslam, "suite", "run", "paper", "--variants", VARIANTS]
    for p in PAIRS:
        cmd += ["--pair", p]
    return cmd + ["--workers", str(workers), "--out", str(out), "--json"]


def figures(suite: dict) -> dict:
    """What the results file keeps: per variant and metric median, IQR, interval; the pairs;
    and the ``"figures"`` the docs quote (``VARIANT.METRIC``: the median; ``.lo``, ``.hi``: its
    interval; ``A:B.METRIC.p``: a pair's Wilcoxon p-value)."""
    entry = suite["entries"]["paper"]
    keep = {
        "suite": suite["suite"],
        "setting": suite.get("setting"),
        "ranking_metric": suite["ranking_metric"],
        "runs": entry["runs"],
        "ranking": entry["ranking"],
        "variants": {
            v: {m: entry["stats"][v][m] for m, _ in METRICS if m in entry["stats"][v]}
            for v in entry["ranking"]
        },
        "pairs": [p for p in entry["pairs"] if p["metric"] in dict(METRICS)],
        "precision": entry.get("precision"),
    }
    figs = {}
    for v, per in keep["variants"].items():
        for m, st in per.items():
            figs[f"{v}.{m}"], (figs[f"{v}.{m}.lo"], figs[f"{v}.{m}.hi"]) = st["median"], st["ci95"]
    for p in keep["pairs"]:
        figs[f"{p['a']}:{p['b']}.{p['metric']}.p"] = p["p_value"]
    keep["figures"] = figs
    return json.loads(json.dumps(keep))


def _g(x: float) -> str:
    return f"{x:.3g}" if abs(x) >= 0.001 else f"{x:.2g}"


def table(res: dict) -> str:
    """The headline table, made from the results file (benchmarks/docs.py puts it in the
    pages)."""
    runs = res["runs"][1] - res["runs"][0]
    head = " | ".join(f"{label}: median [95 % CI]" for _, label in METRICS)
    lines = [
        f"Paper suite, {runs} seeds; {res['setting']}; ranked by `{res['ranking_metric']}`:",
        "",
        f"| variant | {head} |",
        "|---" * (len(METRICS) + 1) + "|",
    ]
    for v in res["ranking"]:
        cells = []
        for m, _ in METRICS:
            s = res["variants"][v].get(m)
            cells.append(
                "–" if s is None else f"{_g(s['median'])} [{_g(s['ci95'][0])}, {_g(s['ci95'][1])}]"
            )
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    lines += ["", "| A against B (paired by seed) | metric | A wins | B wins | Wilcoxon p |"]
    lines.append("|---|---|---|---|---|")
    for p in res["pairs"]:
        lines.append(
            f"| {p['a']} against {p['b']} | `{p['metric']}` | {p['wins_a']} | {p['wins_b']} "
            f"| {_g(p['p_value'])} |"
        )
    return "\n".join(lines) + "\n"


def check(now: dict, committed: dict) -> list[str]:
    misses = []
    for v, per in committed["variants"].items():
        for m, s in per.items():
            got = now["variants"].get(v, {}).get(m, {}).get("median")
            lo, hi = s["ci95"]
            ok = got is not None and lo <= got <= hi
            shown = "-" if got is None else f"{got:.4g}"
            print(
                f"  {v:20s} {m:22s} {shown:>9s} in [{lo:.4g}, {hi:.4g}]  {'OK' if ok else 'MISSED'}"
            )
            if not ok:
                misses.append(f"{v}.{m} median {shown} outside the suite's [{lo:.4g}, {hi:.4g}]")
    asked = {tuple(p.split(":")) for p in PAIRS}
    got_pairs = {(p["a"].rsplit("-jcbb", 1)[0], p["b"].rsplit("-jcbb", 1)[0]) for p in now["pairs"]}
    for a, b in sorted(asked - got_pairs):
        misses.append(f"pair {a}:{b} not reported")
    return misses


def main() -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_suite", description=__doc__.split("\n\n")[0]
    )
    # a folder per extractor: the suite refuses to resume runs another one made
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / f"suite-paper-x{EXTRACTOR_VERSION}")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--update", action="store_true", help="write the results file and docs")
    args = ap.parse_args()
    cmd = command(args.out, args.workers)
    print("$ roverslam " + " ".join(cmd[1:]), flush=True)
    env = dict(os.environ, OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    run = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if run.returncode != 0:
        print(run.stderr[-4000:], file=sys.stderr)
        return 1
    now = figures(json.loads(run.stdout))
    for p in now["pairs"]:
        print(
            f"  {p['a']} against {p['b']} on {p['metric']}: wins {p['wins_a']}-{p['wins_b']}, "
            f"p = {p['p_value']:.3g}"
        )
    if args.update:
        write_json(RESULTS, now)
        print(f"wrote {RESULTS.relative_to(ROOT)}")
        return docs.run(check=False)
    if not RESULTS.exists():
        print(f"{RESULTS}: missing; run with --update", file=sys.stderr)
        return 1
    committed = json.loads(RESULTS.read_text())
    misses = check(now, committed)
    if docs.run(check=True):
        misses.append("the docs' tables are not the ones made from the results files")
    for m in misses:
        print("MISSED " + m)
    print("bench_suite: " + ("all figures inside their intervals" if not misses else "FAILED"))
    return 1 if misses else 0


if __name__ == "__main__":
    sys.exit(main())
