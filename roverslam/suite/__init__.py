"""Suites: a named, versioned list of scenarios x seeds, run as one sweep per entry, scored
with medians, bootstrap intervals and paired tests (slam/statistics.py).

A suite is a YAML file (``scenarios/suites/*.yaml``)::

    name: lidars
    version: 1
    description: the paper's scenario under two LIDARs
    seeds: "0:10"                       # default for the entries ("A:B" or N)
    variants: [dr, ekf, isam2]          # default for ``--variants``
    entries:
      - name: vlp16
        set: {sensors.lidar.preset: VLP-16}   # no ``file``: the paper's scenario
      - name: dense
        file: ../ci.yaml                     # relative to the suite file
        set: {site.rocks.count: 400}         # dotted overrides of the scenario's keys
        seeds: 3

Each entry is swept by ``roverslam.sweep.sweep`` into ``DIR/<entry>/`` (resumable: a finished
run is skipped), then every run's metrics.json is read back and ``DIR/suite.json`` written:
per entry, variant and metric the median, interquartile range and percentile-bootstrap 95 %
interval of the median; the variants ranked by ``ate_se2_rmse_m``; paired comparisons (wins
and the Wilcoxon signed-rank p-value) on ``PAIR_METRICS``; each run's peak resident memory,
measured around ``run_one`` in its worker process (``measure_call``: ``resources.json``).
Each entry folder records what its runs were made with (``suite-entry.json``: scenario
digest, setting, root seed, variants); a rerun that differs is refused, since the sweep would
reuse the finished runs as they are.

The modules: ``file`` (the suite file's model, reading, finding, listing; each entry's scenario
and runs), ``run`` (the checks before the first run, the sweeps, suite.json's record),
``measure`` (peak memory around each run), ``stats`` (the statistics over an entry's runs),
``output`` (box plots, suite.md, suite.json), ``viz`` (the box plots' figure). Every public
name is importable from here.
"""

from .file import (
    SUITES_DIR,
    Suite,
    SuiteEntry,
    apply_overrides,
    entry_runs,
    entry_scenario,
    find_suite,
    list_suites,
    load_suite,
)
from .measure import RESOURCES, MeasuredExecutor, measure_call
from .output import BOX_METRICS, markdown
from .run import DEFAULT_VARIANTS, ENTRY_RECORD, MARKER, parse_pairs, run_suite
from .stats import (
    PAIR_METRICS,
    PRECISION,
    RANKING_METRIC,
    entry_pairs,
    entry_statistics,
    precision_table,
    ranking,
    resources,
    run_values,
)

__all__ = [
    "BOX_METRICS",
    "DEFAULT_VARIANTS",
    "ENTRY_RECORD",
    "MARKER",
    "PAIR_METRICS",
    "PRECISION",
    "RANKING_METRIC",
    "RESOURCES",
    "SUITES_DIR",
    "MeasuredExecutor",
    "Suite",
    "SuiteEntry",
    "apply_overrides",
    "entry_pairs",
    "entry_runs",
    "entry_scenario",
    "entry_statistics",
    "find_suite",
    "list_suites",
    "load_suite",
    "markdown",
    "measure_call",
    "parse_pairs",
    "precision_table",
    "ranking",
    "resources",
    "run_suite",
    "run_values",
]
