"""The tiny end-to-end scenario shared by the generate, sweep and demo tests."""

from __future__ import annotations


def tiny_scenario(name: str, seed: int, columns: int = 360) -> dict:
    """A 40 m x 40 m site, 12 rocks, a VLP-16 every 300 s: a whole pipeline in seconds."""
    return {
        "name": name,
        "site": {
            "extent_m": (-10.0, 30.0, -10.0, 30.0),
            "resolution_m": 0.5,
            "roughness_m": 0.05,
            "rocks": {"count": 12, "on_path": 1},
        },
        "mission": {"target_m": (8.0, 14.0)},
        "sensors": {
            "lidar": {
                "preset": "VLP-16",
                "columns": columns,
                "period_s": 300.0,
                "max_range_m": 40.0,
            }
        },
        "seed": seed,
    }
