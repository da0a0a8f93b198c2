"""The SLAM benchmark: run estimator variants on a dataset, score them, write files and figures.

``run_bench`` (run.py) is the library function behind ``roverslam bench``. The package's rooms:
settings.py (noise, P0, the CLI's setting), inputs.py (the dataset read once: epochs, KISS-ICP
runs, start pose; the truth stream apart), estimators.py (each variant family called on the
shared stream), run.py (the run: skips, failures, resources), scoring.py (the one scorer, also
``roverslam score``'s) and output.py (metrics.json/md, poses, figures, the --out folder's check).
Every public name is re-exported here, with the variant registry's names as bench users know them.
"""

from roverslam.bench.inputs import dataset_inputs, kiss_options, read_epochs, truth_stream
from roverslam.bench.output import (
    RESULT_ENTRIES,
    clean_json,
    markdown_table,
    prepare_results,
    write_figures,
    write_outputs,
    write_poses,
)
from roverslam.bench.run import run_bench
from roverslam.bench.scoring import consistency_series, score
from roverslam.bench.settings import (
    FULL_CHAIN,
    LO_FLOOR,
    LO_POSE,
    LO_STREAM,
    PAPER_SETTING,
    initial_covariance,
    noise_from_scenario,
    resolve_setting,
    setting_label,
)
from roverslam.variants import (
    ASSOCIATIONS,
    DEFAULT_VARIANTS,
    known_variants,
    missing_inputs,
    paper_variants,
    parse_variants,
    spec,
    split_variant,
    variant_family,
)

__all__ = [
    "ASSOCIATIONS",
    "DEFAULT_VARIANTS",
    "FULL_CHAIN",
    "LO_FLOOR",
    "LO_POSE",
    "LO_STREAM",
    "PAPER_SETTING",
    "RESULT_ENTRIES",
    "clean_json",
    "consistency_series",
    "dataset_inputs",
    "initial_covariance",
    "kiss_options",
    "known_variants",
    "markdown_table",
    "missing_inputs",
    "noise_from_scenario",
    "paper_variants",
    "parse_variants",
    "prepare_results",
    "read_epochs",
    "resolve_setting",
    "run_bench",
    "score",
    "setting_label",
    "spec",
    "split_variant",
    "truth_stream",
    "variant_family",
    "write_figures",
    "write_outputs",
    "write_poses",
]
