"""The covariance and map files a bench run writes beside its poses: write-read round trips and
the readers' refusals, each naming the file and the line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from roverslam.datasets.errors import DatasetError
from roverslam.datasets.estimate_io import covariance_csv, map_csv, read_covariance_csv
from roverslam.datasets.trajectory_io import read_landmark_map


def _covariances(n: int, rng: np.random.Generator) -> np.ndarray:
    A = rng.normal(size=(n, 3, 3))
    return A @ A.transpose(0, 2, 1) + 1e-3 * np.eye(3)


def test_covariances_round_trip_exactly(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    t, P = np.cumsum(rng.uniform(0.1, 60.0, 7)), _covariances(7, rng)
    path = tmp_path / "ekf_cov.csv"
    path.write_text(covariance_csv(t, P))
    t2, P2 = read_covariance_csv(path)
    assert_array_equal(t2, t)
    assert_array_equal(P2, P)  # repr floats: the same doubles
    assert_array_equal(P2, P2.transpose(0, 2, 1))


def test_the_map_reads_back_through_the_score_reader(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    xy = rng.normal(size=(5, 2)) * 30.0
    C = _covariances(5, rng)[:, :2, :2]
    path = tmp_path / "ekf_map.csv"
    path.write_text(map_csv(xy, C))
    m = read_landmark_map(path)
    assert_array_equal(m.xy, xy)
    assert_array_equal(m.covariances, C)
    path.write_text(map_csv(xy))
    assert read_landmark_map(path).covariances is None


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("t,cxx\n", "line 1: expected header"),
        ("t_s,cxx,cxy,cxpsi,cyy,cypsi,cpsipsi\n0,1,0,0,1,0\n", "line 2"),
        ("t_s,cxx,cxy,cxpsi,cyy,cypsi,cpsipsi\n0,1,0,0,1,0,1\n0,nan,0,0,1,0,1\n", "line 3"),
        ("t_s,cxx,cxy,cxpsi,cyy,cypsi,cpsipsi\n1,1,0,0,1,0,1\n1,1,0,0,1,0,1\n", "line 3"),
        ("t_s,cxx,cxy,cxpsi,cyy,cypsi,cpsipsi\n0,1,0,0,-1,0,1\n", "line 2"),
    ],
)
def test_a_bad_covariance_file_names_its_line(tmp_path: Path, text: str, says: str) -> None:
    path = tmp_path / "x_cov.csv"
    path.write_text(text)
    with pytest.raises(DatasetError, match=says) as err:
        read_covariance_csv(path)
    assert str(path) in str(err.value)


def test_shapes_are_checked_on_writing() -> None:
    with pytest.raises(ValueError):
        covariance_csv(np.zeros(2), np.zeros((3, 3, 3)))
    with pytest.raises(ValueError):
        map_csv(np.zeros((2, 2)), np.zeros((1, 2, 2)))
