"""The truth wall: no estimator input carries the truth, tested by scrambling the truth stream.

Every non-oracle variant runs twice on the same sensor stream, once with the truth stream's ids
permuted and its point labels shuffled; the poses they write must be the same bytes. The oracle
variants, which are allowed to read the truth, must notice the same scramble (so the test can
tell a variant that reads the truth from one that does not).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from roverslam.datasets.dataset import InMemoryDataset

from roverslam.bench import run_bench
from roverslam.synthetic import synthetic_dataset
from roverslam.variants import BUILTINS


def _scrambled(ds: InMemoryDataset, seed: int) -> InMemoryDataset:
    """The same sensor stream; ids permuted among the rocks, then shuffled within each frame
    (which breaks the ids' meaning: what an oracle reads), point labels shuffled."""
    rng = np.random.default_rng(seed)
    ids = sorted({r.id for r in ds.landmarks})
    perm = dict(zip(ids, rng.permutation(ids).tolist(), strict=True))

    def scramble(t: tuple) -> tuple:
        out = [None if i is None else perm[i] for i in t]
        return tuple(rng.permutation(np.array(out, dtype=object)).tolist()) if out else ()

    truths = []
    for tr in ds.truths:
        labels = None if tr.point_labels is None else rng.permutation(tr.point_labels)
        truths.append(
            replace(
                tr,
                observation_ids=scramble(tr.observation_ids),
                ideal_observation_ids=scramble(tr.ideal_observation_ids),
                point_labels=labels,
            )
        )
    return replace(ds, truths=tuple(truths))


@pytest.fixture(scope="module")
def data() -> tuple[InMemoryDataset, InMemoryDataset]:
    ds = synthetic_dataset(seed=5, n_epochs=25, scans=True, scan_kwargs={"n_azimuth": 180})
    return ds, _scrambled(ds, 11)


def _poses(ds: InMemoryDataset, variants: list[str], out: Path) -> dict[str, bytes]:
    run_bench(ds, variants, out, seed=3, figures=False)
    return {p.name: p.read_bytes() for p in sorted((out / "poses").glob("*_tum.txt"))}


def _all(assoc: tuple[str, ...]) -> list[str]:
    names = []
    for s in BUILTINS:
        if s.associates:
            names += [f"{s.name}-{a}" for a in assoc]
        elif "oracle" not in assoc:
            names.append(s.name)
    return names


@pytest.mark.slow
def test_non_oracle_estimates_ignore_the_truth_stream(data, tmp_path: Path) -> None:
    ds, scrambled = data
    names = _all(("nn", "jcbb"))
    a = _poses(ds, names, tmp_path / "a")
    b = _poses(scrambled, names, tmp_path / "b")
    assert len(a) == len(names)  # every variant ran, KISS-ICP included (the data has scans)
    assert a == b


@pytest.mark.slow
def test_oracle_variants_do_read_the_truth_stream(data, tmp_path: Path) -> None:
    ds, scrambled = data
    names = _all(("oracle",))
    a = _poses(ds, names, tmp_path / "a")
    b = _poses(scrambled, names, tmp_path / "b")
    assert len(a) == len(names)
    assert all(a[k] != b[k] for k in a)
