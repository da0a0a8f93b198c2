from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from roverslam.datasets.errors import DatasetError
from roverslam.datasets.ply import read_points_ply, write_mesh_ply, write_points_ply
from roverslam.datasets.records import Mesh
from roverslam.datasets.site_io import landmarks_csv, read_landmarks_csv, write_site


def test_points_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(100, 3)).astype(np.float32)
    inten = rng.random(100).astype(np.float32)
    label = rng.integers(0, 5, 100).astype(np.uint32)
    write_points_ply(tmp_path / "a.ply", pts, intensity=inten, label=label)
    back = read_points_ply(tmp_path / "a.ply")
    assert np.array_equal(back["x"], pts[:, 0]) and np.array_equal(back["label"], label)
    assert np.array_equal(back["intensity"], inten)
    assert not list(tmp_path.glob(".*tmp"))


def test_truncated_ply_names_the_file(tmp_path: Path) -> None:
    p = tmp_path / "t.ply"
    write_points_ply(p, np.zeros((10, 3), np.float32))
    p.write_bytes(p.read_bytes()[:-7])
    with pytest.raises(DatasetError, match="t.ply: truncated"):
        read_points_ply(p)
    p.write_bytes(b"garbage")
    with pytest.raises(DatasetError, match="t.ply: not a PLY"):
        read_points_ply(p)


def test_mesh_ply_reads_in_trimesh(tmp_path: Path) -> None:
    import trimesh

    mesh = Mesh(
        np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float),
        np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], np.int32),
        np.array([1, 1, 2, 2], np.int32),
    )
    write_mesh_ply(tmp_path / "m.ply", mesh)
    tm = trimesh.load(tmp_path / "m.ply", process=False)
    assert tm.faces.shape == (4, 3) and np.array_equal(tm.faces, mesh.triangles)


def test_site_files_round_trip(tmp_path: Path, small_scenario) -> None:
    from roverslam.sim.terrain import build_site

    site = build_site(small_scenario)
    files = write_site(site, tmp_path / "site")
    back = read_landmarks_csv(files["landmarks"])
    assert [r.id for r in back] == [r.id for r in site.rocks]
    np.testing.assert_allclose(np.stack([r.centre for r in back]), site.rock_centres, atol=1e-6)
    assert landmarks_csv(back).splitlines()[0] == "id,x_m,y_m,z_m,radius_m"
