"""A dataset records the extractor that made its observations; a run resumes only its own."""

from __future__ import annotations

import json

import numpy as np
import pytest
from roverslam.datasets.config import Scenario
from roverslam.datasets.errors import DatasetError
from roverslam.datasets.format import DatasetWriter


def _writer(out, extraction):
    return DatasetWriter(out, Scenario(), seed=0, mount=np.eye(4), extraction=extraction)


def test_the_manifest_records_the_extraction_and_resumes_only_the_same(tmp_path) -> None:
    out = tmp_path / "ds"
    _writer(out, {"version": 2}).begin()
    head = json.loads((out / "manifest.json").read_text())
    assert head["extraction"] == {"version": 2} and head["complete"] is False
    assert _writer(out, {"version": 2}).begin() == set()  # the same extractor resumes
    with pytest.raises(DatasetError, match="extracted"):
        _writer(out, {"version": 3}).begin()  # another one never mixes into it
