"""report.html: one self-contained static page of a run's results (bench, score, sweep, suite).

Presentation only: it reads the dict a run wrote as metrics.json or summary.json and the PNG
figures that dict names, and writes ``out/report.html`` with everything inline (CSS, a few lines
of JavaScript for sorting tables, the figures as base64 ``data:`` URIs), so the page opens from
a file, offline, and can be mailed or archived as one file.

Shapes read (every key optional, extra keys shown or ignored, None and non-finite numbers shown
as such):

- bench / score: ``variants`` {name: {metric: value, "notes": {...}}}, ``skipped`` {name:
  reason} (or a count), ``options``, ``dataset``, ``ratios``, ``files`` (figure paths, nested).
- sweep: ``table`` (and ``table_paper``) {variant: {metric: {mean, median, std, min, max, n}}},
  ``plot`` / ``consistency_plot`` figure paths.
- suite: the same statistics tables with ``median``, ``iqr`` and ``ci95`` ([lo, hi]), at any
  depth (one per entry), and ``pairs``: [{a, b, metric, wins_a, wins_b, p_value}].

The leaderboard ranks by ``ate_se2_rmse_m`` (the SE(2)-aligned ATE: no error of the
unobservable start pose can move it), then shows ``final_error_origin_m``,
``ate_origin_rmse_m``, segment drift, then the rest. Every string from the input is escaped
with ``html.escape`` (variant names and notes come from users' plug-ins); no input reaches the
script. Same input, same bytes: nothing is stamped unless ``stamp`` is passed.

The modules: ``page`` (the writer and its overwrite check), ``leaderboard``, ``stats``, ``pairs``,
``notes`` and ``figures`` (the sections), ``values`` (how a value is shown), ``assets`` (CSS and
JavaScript), ``chromium`` (the headless browser the tests and benchmarks load a page with).
Every public name is importable from here.
"""

from .assets import CSS, JS
from .chromium import CHROMIUM, CHROMIUM_FLAGS, run_chromium
from .figures import PNG_MAGIC, collect_figures
from .leaderboard import DRIFT, RANKING, column_order
from .page import GENERATOR, KINDS, REPORT_NAME, render_report, write_report
from .stats import STAT_KEYS, STAT_MARKERS
from .values import MAX_DEPTH, MAX_ITEMS, MAX_TEXT, fmt

__all__ = [
    "CHROMIUM",
    "CHROMIUM_FLAGS",
    "CSS",
    "DRIFT",
    "GENERATOR",
    "JS",
    "KINDS",
    "MAX_DEPTH",
    "MAX_ITEMS",
    "MAX_TEXT",
    "PNG_MAGIC",
    "RANKING",
    "REPORT_NAME",
    "STAT_KEYS",
    "STAT_MARKERS",
    "collect_figures",
    "column_order",
    "fmt",
    "render_report",
    "run_chromium",
    "write_report",
]
