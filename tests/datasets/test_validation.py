"""Every reader refuses what it cannot trust, naming the file and the line (datasets/validate.py):
non-finite numbers, times out of order or repeated, rotations that are not, zero quaternions,
bad covariances, non-regular or oversized or non-UTF-8 files, corrupt manifests and markers."""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import numpy as np
import pytest
from roverslam.datasets import tables, validate
from roverslam.datasets.errors import DatasetError
from roverslam.datasets.format import read_manifest, read_marker, write_dataset
from roverslam.datasets.site_io import read_landmarks_csv

from .conftest import make_tiny_dataset


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A complete dataset folder written by roverslam (its files are the valid originals)."""
    from roverslam.datasets.config import Scenario

    out = tmp_path_factory.mktemp("valid") / "ds"
    write_dataset(make_tiny_dataset(), out, Scenario.model_validate({"name": "tiny", "seed": 11}))
    return out


def _edit(src: Path, dst: Path, line: int, field: int, value: str, sep: str = " ") -> Path:
    """``src`` copied to ``dst`` with field ``field`` of line ``line`` (1-based) set to
    ``value``."""
    lines = src.read_text().splitlines()
    parts = lines[line - 1].split(sep)
    parts[field] = value
    lines[line - 1] = sep.join(parts)
    dst.write_text("\n".join(lines) + "\n")
    return dst


def _refused(match: str, fn, *args) -> str:
    with pytest.raises(DatasetError, match=match) as info:
        fn(*args)
    return str(info.value)


def test_the_valid_files_read(folder: Path) -> None:
    """The originals pass every check, so each refusal below is the one edit's."""
    n = len(tables.read_times(folder / "times.txt"))
    assert n == 4 and len(tables.read_kitti_poses(folder / "poses.txt")) == n
    assert len(tables.read_tum(folder / "groundtruth.tum")[0]) == n
    assert len(tables.read_observations(folder / "observations.csv", n)) == n
    assert tables.read_odometry(folder / "odometry.csv", folder / "imu.csv")
    assert len(read_landmarks_csv(folder / "landmarks.csv")) == 3
    assert read_manifest(folder)["n_frames"] == n


# --- observations.csv ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value", "reason"),
    [
        (3, "nan", r"range_m is nan \(not finite\)"),
        (3, "inf", r"range_m is inf \(not finite\)"),
        (3, "-1.5", r"range_m is -1.5 \(must be > 0\)"),
        (3, "0.0", r"range_m is 0.0 \(must be > 0\)"),
        (4, "nan", r"bearing_rad is nan"),
        (2, "inf", r"t_s is inf"),
        (5, "nan", r"cov_rr_m2 is nan"),
        (7, "-1e-4", r"cov_bb_rad2 is -0.0001 \(must be >= 0\)"),
        (6, "10.0", r"not positive semi-definite"),
    ],
)
def test_observations_refuse_bad_ranges_and_covariances(
    folder: Path, tmp_path: Path, field: int, value: str, reason: str
) -> None:
    bad = _edit(folder / "observations.csv", tmp_path / "observations.csv", 3, field, value, ",")
    msg = _refused(reason, tables.read_observations, bad, 4)
    assert msg.startswith(f"{bad}: line 3: ")


# --- times.txt, poses.txt, groundtruth.tum ---------------------------------------------------


@pytest.mark.parametrize(
    ("line", "value", "reason"),
    [
        (3, "20.1", r"line 3: time 20.1 is not after the previous row's 40.1"),  # out of order
        (3, "40.1", r"line 3: time 40.1 is not after"),  # repeated
        (2, "nan", r"line 2: time is nan \(not finite\)"),
        (1, "-1.0", r"line 1: time is -1.0 \(must be >= 0\)"),
    ],
)
def test_times_must_be_finite_non_negative_and_strictly_increasing(
    folder: Path, tmp_path: Path, line: int, value: str, reason: str
) -> None:
    bad = _edit(folder / "times.txt", tmp_path / "times.txt", line, 0, value)
    _refused(reason, tables.read_times, bad)


def test_kitti_poses_must_be_rotations(folder: Path, tmp_path: Path) -> None:
    bad = _edit(folder / "poses.txt", tmp_path / "poses.txt", 2, 0, "1.5")
    msg = _refused(r"line 2: the rotation is not orthonormal", tables.read_kitti_poses, bad)
    assert "tolerance 0.0001" in msg
    text = (folder / "poses.txt").read_text().splitlines()
    row = np.array(text[0].split(), dtype=float)
    row[[0, 5, 10]] = -row[[0, 5, 10]]  # -R of a near-identity: orthonormal, det -1
    (tmp_path / "flip.txt").write_text(" ".join(repr(float(v)) for v in row) + "\n")
    flip = tmp_path / "flip.txt"
    _refused(r"line 1: the rotation is a reflection", tables.read_kitti_poses, flip)
    bad = _edit(folder / "poses.txt", tmp_path / "nan.txt", 4, 3, "nan")
    _refused(r"line 4: t03 is nan", tables.read_kitti_poses, bad)


def test_kitti_rounding_within_the_tolerance_passes(folder: Path, tmp_path: Path) -> None:
    # KITTI's devkit writes 6 significant digits (e.g. 9.999996e-01): that must still read
    P = tables.read_kitti_poses(folder / "poses.txt")
    text = "".join(" ".join(f"{v:e}" for v in T[:3, :4].ravel()) + "\n" for T in P)
    (tmp_path / "poses.txt").write_text(text)
    np.testing.assert_allclose(tables.read_kitti_poses(tmp_path / "poses.txt"), P, atol=1e-5)


@pytest.mark.parametrize(
    ("field", "value", "reason"),
    [
        (4, "0.0", None),  # qx..qw all zero: set below
        (1, "nan", r"line 3: tx is nan"),
        (0, "nan", r"line 3: timestamp is nan"),
        (7, "2.0", r"line 3: quaternion norm"),
    ],
)
def test_tum_refuses_zero_quaternions_and_non_finite_numbers(
    folder: Path, tmp_path: Path, field: int, value: str, reason: str | None
) -> None:
    bad = _edit(folder / "groundtruth.tum", tmp_path / "gt.tum", 3, field, value)
    if reason is None:
        for f in (4, 5, 6, 7):
            bad = _edit(bad, bad, 3, f, "0.0")
        reason = r"line 3: quaternion norm 0 \(must be 1 within 0.01\)"
    _refused(reason, tables.read_tum, bad)


def test_tum_times_must_increase(folder: Path, tmp_path: Path) -> None:
    first = (folder / "groundtruth.tum").read_text().splitlines()[1].split()[0]
    bad = _edit(folder / "groundtruth.tum", tmp_path / "gt.tum", 4, 0, first)
    _refused(r"line 4: timestamp .* is not after", tables.read_tum, bad)


# --- odometry.csv, imu.csv, landmarks.csv, calib.txt -----------------------------------------


@pytest.mark.parametrize(
    ("name", "field", "value", "reason"),
    [
        ("odometry.csv", 2, "nan", r"odometry.csv: line 4: distance_m is nan"),
        ("odometry.csv", 1, "-10.0", r"odometry.csv: line 4: dt_s is -10.0 \(must be >= 0\)"),
        ("odometry.csv", 0, "0.0", r"odometry.csv: line 4: t_s 0.0 is not after"),
        ("imu.csv", 1, "nan", r"imu.csv: line 4: yaw_rad is nan"),
        ("imu.csv", 2, "inf", r"imu.csv: line 4: roll_rad is inf"),
    ],
)
def test_odometry_and_imu_refuse_non_finite_and_disordered_rows(
    folder: Path, tmp_path: Path, name: str, field: int, value: str, reason: str
) -> None:
    for f in ("odometry.csv", "imu.csv"):
        (tmp_path / f).write_bytes((folder / f).read_bytes())
    _edit(folder / name, tmp_path / name, 4, field, value, ",")
    _refused(reason, tables.read_odometry, tmp_path / "odometry.csv", tmp_path / "imu.csv")


def test_imu_tilt_may_be_nan_meaning_not_measured(folder: Path, tmp_path: Path) -> None:
    (tmp_path / "odometry.csv").write_bytes((folder / "odometry.csv").read_bytes())
    _edit(folder / "imu.csv", tmp_path / "imu.csv", 4, 2, "nan", ",")
    steps = tables.read_odometry(tmp_path / "odometry.csv", tmp_path / "imu.csv")
    assert np.isnan(steps[2].roll) and np.isfinite(steps[2].pitch)


@pytest.mark.parametrize(("field", "value"), [(1, "nan"), (3, "inf"), (4, "nan"), (4, "-0.5")])
def test_landmarks_refuse_non_finite_centres_and_bad_radii(
    folder: Path, tmp_path: Path, field: int, value: str
) -> None:
    bad = _edit(folder / "landmarks.csv", tmp_path / "landmarks.csv", 3, field, value, ",")
    msg = _refused(r"line 3: ", read_landmarks_csv, bad)
    assert msg.startswith(str(bad))


def test_calib_refuses_non_finite_numbers(folder: Path, tmp_path: Path) -> None:
    text = (folder / "calib.txt").read_text().replace("1.0", "nan", 1)
    (tmp_path / "calib.txt").write_text(text)
    _refused(r"calib.txt: line \d+: .* non-finite", tables.read_calib, tmp_path / "calib.txt")


# --- the file itself -------------------------------------------------------------------------


def test_a_binary_file_is_named_with_its_line_not_a_unicode_error(tmp_path: Path) -> None:
    bad = tmp_path / "times.txt"
    bad.write_bytes(b"0.0\n1.0\n\xff\xfe2.0\n")
    _refused(r"times.txt: line 3: not UTF-8 text \(byte 0xff at offset 8\)", tables.read_times, bad)


def test_devices_pipes_and_folders_are_refused_before_reading(tmp_path: Path) -> None:
    if Path("/dev/zero").exists():
        _refused(r"/dev/zero: is not a regular file", tables.read_times, Path("/dev/zero"))
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)  # opening it for reading must not block
    _refused(r"fifo: is not a regular file", tables.read_times, fifo)
    _refused(r"is a folder", tables.read_times, tmp_path)
    _refused(r"nothing.txt: missing", tables.read_times, tmp_path / "nothing.txt")


def test_an_oversized_file_is_refused_by_its_size(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(validate, "MAX_TABLE_BYTES", 16)
    big = tmp_path / "times.txt"
    big.write_text("0.0\n" * 5)
    _refused(r"too large \(20 bytes; the limit is 16 bytes\)", tables.read_times, big)


# --- manifest.json and the resume markers ----------------------------------------------------


@pytest.mark.parametrize(
    ("edit", "reason"),
    [
        (lambda m: m["files"]["times.txt"].update(bytes="332"), r"times.txt.bytes is '332'"),
        (lambda m: m["files"]["times.txt"].update(bytes=None), r"times.txt.bytes is None"),
        (lambda m: m["files"]["times.txt"].update(bytes=True), r"times.txt.bytes is True"),
        (lambda m: m["files"]["times.txt"].update(bytes=-1), r"times.txt.bytes is -1"),
        (lambda m: m["files"]["times.txt"].update(sha256=7), r"times.txt.sha256 is not 64"),
        (lambda m: m.update(n_frames="4"), r"n_frames is '4', not a count"),
    ],
)
def test_a_corrupt_manifest_names_the_field(folder: Path, tmp_path: Path, edit, reason) -> None:
    manifest = json.loads((folder / "manifest.json").read_text())
    edit(manifest)
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    msg = _refused(reason, read_manifest, tmp_path)
    assert msg.startswith(f"{tmp_path / 'manifest.json'}: corrupt")


def test_a_manifest_that_is_not_json_or_too_deep_is_corrupt(tmp_path: Path) -> None:
    (tmp_path / "manifest.json").write_bytes(b"\x00\x01binary")
    _refused(r"manifest.json: corrupt \(not valid JSON", read_manifest, tmp_path)
    (tmp_path / "manifest.json").write_text("[" * 100_000 + "]" * 100_000)
    _refused(r"manifest.json: corrupt \(JSON nested too deeply\)", read_manifest, tmp_path)


@pytest.mark.parametrize(
    "damage",
    [
        "{}",
        '{"index": 0}',
        '{"index": 0, "observations": [[1, 2]], "ideal_observations": [], '
        '"observation_ids": [null], "ideal_observation_ids": []}',
        "[]",
        "not json",
        '{"index": 1, "observations": [], "ideal_observations": [], "observation_ids": [], '
        '"ideal_observation_ids": []}',  # index not its name's
    ],
)
def test_a_damaged_resume_marker_is_redone_with_a_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, damage: str
) -> None:
    marker = tmp_path / "000000.json"
    marker.write_text(damage)
    with caplog.at_level(logging.WARNING):
        assert read_marker(marker) is None
    assert str(marker) in caplog.text and "made again" in caplog.text


def test_a_sound_marker_reads(tmp_path: Path) -> None:
    marker = tmp_path / "000002.json"
    rec = {
        "index": 2,
        "t": 1.0,
        "points": 60,
        "observations": [[1.0, 5.0, 0.1, 0.01, 0.0, 0.0, 1e-4]],
        "ideal_observations": [],
        "observation_ids": [None],
        "ideal_observation_ids": [],
        "slip": None,
    }
    marker.write_text(json.dumps(rec))
    assert read_marker(marker) == rec


def test_a_damaged_marker_makes_the_frame_again_on_resume(tmp_path: Path) -> None:
    from roverslam.datasets.config import Scenario

    ds, sc = make_tiny_dataset(), Scenario.model_validate({"name": "tiny", "seed": 11})
    ref = write_dataset(ds, tmp_path / "ref", sc)
    out = tmp_path / "ds"
    assert write_dataset(ds, out, sc, stop_after=2) is None
    (out / ".partial" / "000000.json").write_text('{"index": 0, "observations": 3}')
    resumed = write_dataset(ds, out, sc)
    assert resumed["files"] == ref["files"]  # same bytes as the uninterrupted run
