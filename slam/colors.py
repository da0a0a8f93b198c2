"""One colour per variant across every figure (bench's Figs. 5-7, sweep's and suite's plots).

A variant's colour is its base estimator's (the name without its association suffix), so
``ekf-lo-jcbb`` is the same colour in Fig. 7a, Fig. 7b and the sweep's plot, whatever else
was run beside it; its data association is the line style (JCBB solid, NN dashed, oracle
dotted). Built-in bases have fixed colours from matplotlib's tab10/tab20 palettes, none of
them the green of the true trajectory (Figs. 5, 6); any other name (a plug-in) takes a colour
of a second palette chosen by a CRC-32 of its name, so it too is the same in every figure.
"""

from __future__ import annotations

import zlib

TRUTH_COLOR = "green"  # the simulated trajectory (the paper's Figs. 5, 6)
# base estimator -> colour (hex); dead reckoning blue and the EKF red as in the paper's figures
VARIANT_COLORS: dict[str, str] = {
    "dr": "#1f77b4",
    "ekf": "#d62728",
    "ekf-all": "#ff7f0e",
    "ekf-fej": "#e377c2",
    "ekf-all-fej": "#9467bd",
    "ekf-slip": "#8c564b",
    "ekf-joseph": "#bcbd22",
    "ekf-update-first": "#7f7f7f",
    "ekf-lo": "#843c39",
    "ekf-lo-inc": "#637939",
    "isam2": "#17becf",
    "isam2-dogleg": "#9edae5",
    "lm": "#393b79",
    "kiss-icp": "#6b6ecf",
    "kiss-icp-car": "#ffbb78",
    "kiss-icp-noground": "#c5b0d5",
    "kiss-icp-odom": "#c49c94",
    "kiss-icp-wheel": "#f7b6d2",
    "kiss-icp-noground-odom": "#8c6d31",
}
# tab20b without the greens: the colours of names not in the table
FALLBACK = ("#5254a3", "#9c9ede", "#bd9e39", "#e7ba52", "#ad494a", "#d6616b", "#7b4173", "#a55194")
ASSOCIATION_STYLES = {"jcbb": "-", "nn": "--", "oracle": ":"}


def base_name(name: str) -> str:
    """``name`` without its association suffix (``ekf-all-jcbb`` -> ``ekf-all``)."""
    head, _, tail = name.rpartition("-")
    return head if head and tail in ASSOCIATION_STYLES else name


def variant_color(name: str) -> str:
    """The variant's colour (hex), the same in every figure."""
    base = base_name(name)
    if base in VARIANT_COLORS:
        return VARIANT_COLORS[base]
    return FALLBACK[zlib.crc32(base.encode()) % len(FALLBACK)]


def variant_style(name: str) -> dict[str, str]:
    """``color`` and ``linestyle`` keyword arguments of the variant's lines."""
    tail = name.rpartition("-")[2]
    return {"color": variant_color(name), "linestyle": ASSOCIATION_STYLES.get(tail, "-")}
