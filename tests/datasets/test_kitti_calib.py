"""calib.txt and poses.txt as the KITTI odometry devkit defines them, read by KITTI's readers.

The devkit (``readme.txt`` of the odometry benchmark): calib.txt holds ``P0``-``P3``, the 3x4
projections of the rectified cameras, and ``Tr``, velodyne -> camera 0; poses.txt holds
camera-0 poses, which readers turn into velodyne poses as Tr^-1 T Tr. Ours: the LIDAR is
camera 0, ``Tr`` the identity, the mount under ``Tr_base_lidar``.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import roverslam.datasets as rd
from numpy.testing import assert_allclose, assert_array_equal
from roverslam.datasets import tables
from roverslam.datasets.config import Scenario
from roverslam.datasets.dataset import InMemoryDataset
from roverslam.datasets.format import MANIFEST, sha256_file, write_dataset
from roverslam.datasets.geometry import invert


def _calib_lines(path: Path) -> dict[str, list[float]]:
    """calib.txt read the devkit's way (``KEY: v1 v2 ...``), without our reader."""
    out = {}
    for line in path.read_text().splitlines():
        key, _, rest = line.partition(": ")
        out[key] = [float(v) for v in rest.split(" ")]
    return out


@pytest.fixture
def written(tmp_path: Path, tiny_dataset: InMemoryDataset) -> Path:
    write_dataset(tiny_dataset, tmp_path / "ds", Scenario(name="tiny"))
    return tmp_path / "ds"


def test_calib_has_the_devkit_keys_with_the_lidar_as_camera_0(
    written: Path, tiny_dataset: InMemoryDataset
) -> None:
    calib = _calib_lines(written / "calib.txt")
    assert list(calib) == ["P0", "P1", "P2", "P3", "Tr", "Tr_base_lidar"]
    assert all(len(v) == 12 for v in calib.values())
    P = {k: np.array(calib[k]).reshape(3, 4) for k in ("P0", "P1", "P2", "P3")}
    for name, Pi in P.items():  # the devkit's rectified form P_i = K [I | t_i]
        K = Pi[:, :3]
        assert K[0, 0] == K[1, 1] == 700.0 and (K[0, 2], K[1, 2]) == (620.0, 188.0), name
        assert K[2].tolist() == [0.0, 0.0, 1.0] and K[1, 0] == K[0, 1] == 0.0
        assert Pi[1:, 3].tolist() == [0.0, 0.0]
    assert P["P0"][0, 3] == P["P2"][0, 3] == 0.0
    assert P["P1"][0, 3] == P["P3"][0, 3] == pytest.approx(-700.0 * 0.54)  # -f b
    assert_array_equal(np.array(calib["Tr"]).reshape(3, 4), np.eye(4)[:3])
    mount = np.array(calib["Tr_base_lidar"]).reshape(3, 4)
    assert_array_equal(mount, tiny_dataset.T_base_lidar[:3])


def test_poses_are_the_lidar_poses_under_the_devkit_reading(
    written: Path, tiny_dataset: InMemoryDataset
) -> None:
    Tr = np.eye(4)
    Tr[:3] = np.array(_calib_lines(written / "calib.txt")["Tr"]).reshape(3, 4)
    C = np.tile(np.eye(4), (len(tiny_dataset), 1, 1))
    C[:, :3] = np.loadtxt(written / "poses.txt").reshape(-1, 3, 4)
    velo = np.linalg.inv(Tr) @ C @ Tr  # the devkit: camera-0 poses -> velodyne poses
    T_wl = tiny_dataset.groundtruth.poses @ tiny_dataset.T_base_lidar
    assert_allclose(velo, invert(T_wl[0]) @ T_wl, atol=1e-12)


def test_kiss_icps_own_kitti_dataloader_returns_our_poses(
    tmp_path: Path, written: Path, tiny_dataset: InMemoryDataset
) -> None:
    """KISS-ICP's KITTI loader wants the devkit tree: sequences/NN/{velodyne,calib.txt} and
    poses/NN.txt; it reads calib.txt with its own parser and applies inv(Tr) T Tr."""
    kitti = pytest.importorskip("kiss_icp.datasets.kitti")
    seq = tmp_path / "kitti" / "sequences" / "00"
    shutil.copytree(written, seq)
    (tmp_path / "kitti" / "poses").mkdir()
    shutil.copy(written / "poses.txt", tmp_path / "kitti" / "poses" / "00.txt")
    ds = kitti.KITTIOdometryDataset(str(tmp_path / "kitti"), "00")
    assert len(ds) == len(tiny_dataset)
    assert ds.calibration["P0"].shape == (12,) and ds.calibration["P3"].shape == (12,)
    T_wl = tiny_dataset.groundtruth.poses @ tiny_dataset.T_base_lidar
    assert_allclose(ds.gt_poses, invert(T_wl[0]) @ T_wl, atol=1e-12)
    assert_allclose(ds.get_frames_timestamps().ravel(), tiny_dataset.times)


def test_our_loaders_read_the_mount_back(written: Path, tiny_dataset: InMemoryDataset) -> None:
    mount = tiny_dataset.T_base_lidar
    assert_array_equal(rd.open(written).T_base_lidar, mount)
    kitti = rd.open(written, format="kitti")
    assert_array_equal(kitti.T_base_lidar, mount)
    # the KITTI loader's truth: T_world_base, the world the first LIDAR pose's frame
    T_wl = tiny_dataset.groundtruth.poses @ mount
    assert_allclose(kitti.groundtruth.poses @ mount, invert(T_wl[0]) @ T_wl, atol=1e-12)
    # and read as a foreign KITTI folder (camera poses through Tr), the same: Tr is the identity
    foreign = rd.open(written, format="kitti", lidar_poses=False)
    assert_allclose(foreign.groundtruth.poses, kitti.groundtruth.poses, atol=1e-15)


def _rewrite_calib(root: Path, text: str) -> None:
    """Replace calib.txt, its manifest entry updated to match."""
    (root / "calib.txt").write_text(text)
    manifest = json.loads((root / MANIFEST).read_text())
    manifest["files"]["calib.txt"] = {
        "bytes": (root / "calib.txt").stat().st_size,
        "sha256": sha256_file(root / "calib.txt"),
    }
    (root / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")


def test_folders_written_before_stay_readable(written: Path, tiny_dataset: InMemoryDataset) -> None:
    """Before P0-P3, calib.txt had one line: ``Tr``, the mount."""
    mount = tiny_dataset.T_base_lidar
    _rewrite_calib(written, tables.calib_text({"Tr": mount}))
    ds = rd.open(written)
    assert_array_equal(ds.T_base_lidar, mount)
    assert_allclose(ds.groundtruth.poses, tiny_dataset.groundtruth.poses, atol=1e-12)
    kitti = rd.open(written, format="kitti")  # the mount was in Tr: LIDAR poses, as before
    T_wl = tiny_dataset.groundtruth.poses @ mount
    assert_allclose(kitti.groundtruth.poses, invert(T_wl[0]) @ T_wl, atol=1e-12)
    assert_array_equal(kitti.T_base_lidar, np.eye(4))


def test_a_calib_without_the_mount_is_named(written: Path) -> None:
    _rewrite_calib(written, tables.calib_text(tables.nominal_projections()))
    with pytest.raises(rd.DatasetError, match=r"calib.txt: no Tr_base_lidar line"):
        rd.open(written)
