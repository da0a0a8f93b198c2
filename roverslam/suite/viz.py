"""Suite plots: one box per variant for a metric, one panel per suite entry."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from roverslam.slam.colors import variant_color  # noqa: E402


def plot_boxes(per_entry: dict[str, dict[str, np.ndarray]], metric: str, path: Path) -> Path:
    """``path``: for each entry a panel, in it one box per variant of ``metric`` over the runs
    (median line, quartile box, whiskers to 1.5 IQR, every run a point; non-finite values left
    out, the count under each box; the points in the variant's colour of slam/colors.py).
    Written through a temporary name."""
    entries = [e for e, per in per_entry.items() if per]
    fig, axes = plt.subplots(
        1,
        max(len(entries), 1),
        figsize=(
            1.2 + 1.1 * max((len(per_entry[e]) for e in entries), default=1) * max(len(entries), 1),
            4.0,
        ),
        squeeze=False,
        constrained_layout=True,
    )
    for ax, entry in zip(axes[0], entries, strict=False):
        names = list(per_entry[entry])
        data = [np.asarray(per_entry[entry][v], float) for v in names]
        data = [x[np.isfinite(x)] for x in data]
        ax.boxplot(data, showfliers=False)
        for j, (v, x) in enumerate(zip(names, data, strict=True), 1):  # every run, in its colour
            ax.plot(np.full(x.size, j), x, "o", color=variant_color(v), ms=3, alpha=0.6)
        ax.set_xticks(range(1, len(names) + 1))
        ax.set_xticklabels(
            [f"{v}\n(n={len(x)})" for v, x in zip(names, data, strict=True)],
            rotation=30,
            ha="right",
            fontsize=7,
        )
        ax.set_title(entry, fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
    axes[0, 0].set_ylabel(metric)
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        fig.savefig(tmp, dpi=110, format="png")
        os.replace(tmp, path)
    except OSError as err:
        from roverslam.datasets.errors import DatasetError

        raise DatasetError(f"{path}: cannot write: {err.strerror or err}") from None
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return path
