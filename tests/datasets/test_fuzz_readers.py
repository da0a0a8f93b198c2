"""Property-based fuzzing of every reader (Hypothesis): random bytes, truncations and mutations
of valid files must give a valid result or the reader's documented error (DatasetError, or
ConfigError for configurations and baselines), never another exception, within the deadline.

``ROVERSLAM_FUZZ_EXAMPLES`` sets the examples per reader (default 200; ``make fuzz``: 2,000).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("hypothesis", reason="the fuzz suite needs hypothesis (the dev extra)")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from roverslam.datasets import tables
from roverslam.datasets.config import Scenario, load_scenario
from roverslam.datasets.errors import ConfigError, DatasetError
from roverslam.datasets.format import read_manifest, read_marker, write_dataset
from roverslam.datasets.loaders import _read_scenario
from roverslam.datasets.site_io import read_landmarks_csv
from roverslam.slam.gates import read_metrics

from .conftest import make_tiny_dataset

pytestmark = pytest.mark.slow  # 200 examples a reader, 1-5 s each
EXAMPLES = int(os.environ.get("ROVERSLAM_FUZZ_EXAMPLES", "200"))
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=timedelta(seconds=2),
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


def _valid_folder() -> Path:
    out = Path(tempfile.mkdtemp(prefix="roverslam-fuzz-")) / "ds"
    write_dataset(make_tiny_dataset(), out, Scenario.model_validate({"name": "tiny", "seed": 11}))
    return out


VALID = _valid_folder()
WORK = Path(tempfile.mkdtemp(prefix="roverslam-fuzz-work-"))
N_FRAMES = 4
MARKER = {
    "index": 0,
    "t": 20.1,
    "points": 60,
    "observations": [[20.1, 5.0, 0.3, 0.01, 0.0, 0.0, 1e-4]],
    "ideal_observations": [[20.1, 5.1, 0.31, 0.0004, 0.0, 0.0, 3e-5]],
    "observation_ids": [None],
    "ideal_observation_ids": [2],
    "slip": 0.05,
}
BASELINE = json.loads((Path(__file__).parents[2] / "scenarios" / "ci_baseline.json").read_text())


@pytest.fixture(scope="module", autouse=True)
def _cleanup():
    yield
    shutil.rmtree(VALID.parent, ignore_errors=True)
    shutil.rmtree(WORK, ignore_errors=True)


# --- the inputs: random bytes, truncations, byte and token mutations of a valid file ---------

TOKENS = [b"nan", b"inf", b"-inf", b"-1", b"0", b"1e308", b"-0.0", b"", b"x", b",", b" ", b"\n"]
TOKENS += [b"\xff", b"null", b"true", b"[", b"{", b'"', b"*a", b"&a", b": ", b"- ", b"1e-300"]


def inputs(valid: bytes) -> st.SearchStrategy[bytes]:
    n = len(valid)
    cut = st.integers(0, n).map(lambda k: valid[:k])
    flips = st.lists(st.tuples(st.integers(0, max(n - 1, 0)), st.integers(0, 255)), max_size=8)

    def flip(edits: list[tuple[int, int]]) -> bytes:
        b = bytearray(valid)
        for i, v in edits:
            if b:
                b[i % len(b)] = v
        return bytes(b)

    spans = st.lists(
        st.tuples(st.integers(0, n), st.integers(0, 12), st.sampled_from(TOKENS)), max_size=5
    )

    def splice(edits: list[tuple[int, int, bytes]]) -> bytes:
        b = valid
        for i, width, token in edits:
            i = min(i, len(b))
            b = b[:i] + token + b[i + width :]
        return b

    def swap_lines(pair: tuple[int, int]) -> bytes:
        lines = valid.split(b"\n")
        i, j = (k % max(len(lines), 1) for k in pair)
        lines[i], lines[j] = lines[j], lines[i]
        return b"\n".join(lines)

    return st.one_of(
        st.binary(max_size=2 * n + 64),
        cut,
        flips.map(flip),
        spans.map(splice),
        st.tuples(st.integers(0, 1000), st.integers(0, 1000)).map(swap_lines),
        st.just(valid),
    )


def _write(name: str, data: bytes) -> Path:
    path = WORK / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


def _only(errors: tuple[type[Exception], ...], fn: Callable[[], object]) -> object | None:
    """``fn()``'s result, or None when it raised one of ``errors`` with a message; any other
    exception fails the example."""
    try:
        return fn()
    except errors as err:
        assert str(err), "an error without a message"
        return None


# --- one property per reader -----------------------------------------------------------------


def _valid(name: str) -> bytes:
    return (VALID / name).read_bytes()


@FUZZ
@given(inputs(_valid("groundtruth.tum")))
def test_tum(data: bytes) -> None:
    out = _only((DatasetError,), lambda: tables.read_tum(_write("gt.tum", data)))
    if out is not None:
        t, T = out
        assert np.isfinite(T).all() and np.isfinite(t).all() and (np.diff(t) > 0).all()
        R = T[:, :3, :3]
        assert np.allclose(np.swapaxes(R, 1, 2) @ R, np.eye(3), atol=1e-9)


@FUZZ
@given(inputs(_valid("poses.txt")))
def test_kitti_poses(data: bytes) -> None:
    T = _only((DatasetError,), lambda: tables.read_kitti_poses(_write("poses.txt", data)))
    if T is not None:
        assert np.isfinite(T).all() and (np.linalg.det(T[:, :3, :3]) > 0).all()


@FUZZ
@given(inputs(_valid("times.txt")))
def test_times(data: bytes) -> None:
    t = _only((DatasetError,), lambda: tables.read_times(_write("times.txt", data)))
    if t is not None:
        assert np.isfinite(t).all() and (t >= 0).all() and (np.diff(t) > 0).all()


@FUZZ
@given(inputs(_valid("calib.txt")))
def test_calib(data: bytes) -> None:
    def read():
        path = _write("calib.txt", data)
        return tables.calib_mount(tables.read_calib(path), path)

    T = _only((DatasetError,), read)
    if T is not None:
        assert np.isfinite(T).all()


@FUZZ
@given(inputs(_valid("observations.csv")))
def test_observations(data: bytes) -> None:
    path = _write("observations.csv", data)
    out = _only((DatasetError,), lambda: tables.read_observations(path, N_FRAMES))
    for frame in out or ():
        for zs in frame.values():
            for z in zs:
                assert z.range > 0 and np.isfinite([z.t, z.range, z.bearing]).all()
                assert np.isfinite(z.covariance).all() and z.covariance[0, 0] >= 0


@FUZZ
@given(inputs(_valid("odometry.csv")))
def test_odometry(data: bytes) -> None:
    odo, imu = _write("odometry.csv", data), _write("imu.csv", _valid("imu.csv"))
    steps = _only((DatasetError,), lambda: tables.read_odometry(odo, imu))
    if steps:
        t = np.array([s.t for s in steps])
        assert np.isfinite(t).all() and (np.diff(t) > 0).all()
        assert all(np.isfinite([s.dt, s.distance, s.yaw]).all() for s in steps)


@FUZZ
@given(inputs(_valid("imu.csv")))
def test_imu(data: bytes) -> None:
    odo, imu = _write("odometry.csv", _valid("odometry.csv")), _write("imu.csv", data)
    steps = _only((DatasetError,), lambda: tables.read_odometry(odo, imu))
    for s in steps or ():
        assert np.isfinite(s.yaw) and not np.isinf([s.roll, s.pitch]).any()


@FUZZ
@given(inputs(_valid("landmarks.csv")))
def test_landmarks(data: bytes) -> None:
    rocks = _only((DatasetError,), lambda: read_landmarks_csv(_write("landmarks.csv", data)))
    for r in rocks or ():
        assert np.isfinite(r.centre).all() and r.radius > 0


@FUZZ
@given(inputs(_valid("slip.csv")))
def test_slip(data: bytes) -> None:
    _only((DatasetError,), lambda: tables.read_slip(_write("slip.csv", data), N_FRAMES))


@FUZZ
@given(inputs(_valid("observation_ids.csv")))
def test_observation_ids(data: bytes) -> None:
    path = _write("observation_ids.csv", data)
    _only((DatasetError,), lambda: tables.read_observation_ids(path, N_FRAMES))


@FUZZ
@given(inputs(_valid("manifest.json")))
def test_manifest(data: bytes) -> None:
    folder = WORK / "manifest"
    _write("manifest/manifest.json", data)
    m = _only((DatasetError,), lambda: read_manifest(folder))
    if m is not None:
        assert all(isinstance(e["bytes"], int) for e in m["files"].values())


@FUZZ
@given(inputs(json.dumps(MARKER).encode()))
def test_resume_marker(data: bytes) -> None:
    rec = read_marker(_write(".partial/000000.json", data))  # never raises: None is "redo"
    assert rec is None or (rec["index"] == 0 and isinstance(rec["observations"], list))


@FUZZ
@given(inputs(_valid("scenario.yaml")))
def test_scenario_yaml(data: bytes) -> None:
    path = _write("s.yaml", data)
    sc = _only((ConfigError,), lambda: load_scenario(path))
    assert sc is None or isinstance(sc, Scenario)
    _only((DatasetError,), lambda: _read_scenario(path))  # a dataset's scenario.yaml


@FUZZ
@given(inputs(json.dumps(BASELINE).encode()))
def test_baseline_json(data: bytes) -> None:
    base = _only((ConfigError, DatasetError), lambda: read_metrics(_write("base.json", data)))
    if base is not None:
        assert base["variants"] and all(isinstance(v, dict) for v in base["variants"].values())
