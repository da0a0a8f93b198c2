"""Outputs that cannot destroy: ``--force`` replaces only what roverslam wrote, links are never
followed, temporary names are unique, and readers keep to their folder.

Each refusal is checked three ways: the CLI exits 2 (or the library raises DatasetError), the
message names the foreign entry, and every file under the test's folder, inside the output and
out of it, has the bytes it had before (``_tree``)."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest
import roverslam.datasets as rd
from roverslam.datasets.config import Scenario
from roverslam.datasets.dataset import InMemoryDataset
from roverslam.datasets.exporters import export
from roverslam.datasets.format import DatasetWriter, write_dataset
from roverslam.datasets.io import Marker, atomic_write_bytes, prepare_output
from typer.testing import CliRunner

from roverslam.cli import app

runner = CliRunner()


def _tree(root: Path) -> dict[str, str]:
    """Every entry under ``root``: a file's SHA-256, a folder, a link's target (not followed)."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if p.is_symlink():
            out[rel] = f"-> {os.readlink(p)}"
        elif p.is_dir():
            out[rel] = "/"
        else:
            out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _kitti(folder: Path) -> Path:
    """A KITTI sequence folder roverslam did not write: a card, poses and scans."""
    (folder / "velodyne").mkdir(parents=True)
    (folder / "README.md").write_text("my sequence\n")
    (folder / "poses.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n")
    for k in range(3):
        (folder / "velodyne" / f"{k:06d}.bin").write_bytes(bytes(16 * (k + 1)))
    return folder


@pytest.fixture
def scenario_file(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.yaml"
    path.write_text(Scenario.model_validate({"name": "tiny", "seed": 11}).to_yaml())
    return path


@pytest.fixture
def data(tmp_path: Path, tiny_dataset: InMemoryDataset, tiny_scenario: Scenario) -> Path:
    """A dataset folder of ours (with scans), the input of the export cases."""
    write_dataset(tiny_dataset, tmp_path / "data", tiny_scenario)
    return tmp_path / "data"


def _refused(args: list[str], *names: str) -> str:
    res = runner.invoke(app, args)
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output and len(res.stderr.strip().splitlines()) == 1
    for name in names:
        assert name in res.stderr, (name, res.stderr)
    return res.stderr


# --- generate --------------------------------------------------------------------------------


def test_generate_into_a_kitti_folder_is_refused_with_and_without_force(
    tmp_path: Path, scenario_file: Path
) -> None:
    seq = _kitti(tmp_path / "seq")
    before = _tree(tmp_path)
    msg = _refused(["generate", str(scenario_file), "--out", str(seq)], "README.md", "velodyne/")
    assert "--force" not in msg  # no advice that would destroy the folder
    msg = _refused(["generate", str(scenario_file), "--out", str(seq), "--force"], "poses.txt")
    assert "not written by roverslam" in msg and "nothing removed" in msg
    assert _tree(tmp_path) == before


def test_force_refuses_a_dataset_of_ours_holding_a_file_of_the_user(
    tmp_path: Path, data: Path, scenario_file: Path
) -> None:
    (data / "notes.txt").write_text("mine\n")
    (data / "velodyne" / "extra").mkdir()
    before = _tree(tmp_path)
    _refused(
        ["generate", str(scenario_file), "--out", str(data), "--force"],
        "notes.txt",
        "velodyne/extra/",
    )
    assert _tree(tmp_path) == before


def test_generate_into_the_current_folder_or_above_is_refused(
    tmp_path: Path, scenario_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    work = _kitti(tmp_path / "work")
    monkeypatch.chdir(work)
    before = _tree(tmp_path)
    for out in (".", str(work), "..", "/"):
        _refused(["generate", str(scenario_file), "--out", out, "--force"], "current")
    assert _tree(tmp_path) == before


def test_force_into_a_read_only_folder_is_a_clean_error(
    tmp_path: Path, data: Path, scenario_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    before = _tree(tmp_path)

    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    # root ignores the mode bits: the refusal the kernel gives anyone else, given here
    data.chmod(0o555)
    monkeypatch.setattr(os, "unlink", denied)
    monkeypatch.setattr(os, "rmdir", denied)
    try:
        msg = _refused(["generate", str(scenario_file), "--out", str(data), "--force"], str(data))
    finally:
        monkeypatch.undo()
        data.chmod(0o755)
    assert "cannot remove" in msg and "Permission denied" in msg
    assert _tree(tmp_path) == before


def test_force_clears_a_dataset_of_ours_and_what_a_killed_write_left(
    tmp_path: Path, data: Path, tiny_scenario: Scenario, tiny_dataset: InMemoryDataset
) -> None:
    (data / "labels" / ".000002.label.4242-7.tmp").write_bytes(b"torn")  # a killed write
    (data / ".README.md.tmp").write_bytes(b"torn")  # one of the old fixed names
    writer = DatasetWriter(data, tiny_scenario, seed=1, mount=tiny_dataset.T_base_lidar, force=True)
    assert writer.begin() == set()
    assert sorted(_tree(data)) == [
        ".partial",
        "labels",
        "manifest.json",
        "rings",
        "scenario.yaml",
        "velodyne",
    ]


def test_a_symlink_in_the_output_folder_is_refused(
    tmp_path: Path, scenario_file: Path, tiny_dataset: InMemoryDataset, tiny_scenario: Scenario
) -> None:
    victim = tmp_path / "victim"
    victim.mkdir()
    (tmp_path / "victim2.txt").write_text("keep me\n")
    out = tmp_path / "ds"
    write_dataset(tiny_dataset, out, tiny_scenario, stop_after=1)  # an unfinished run
    for d in ("velodyne",):
        for p in (out / d).iterdir():
            p.unlink()
        (out / d).rmdir()
        (out / d).symlink_to(victim, target_is_directory=True)
    (out / ".scenario.yaml.tmp").symlink_to(tmp_path / "victim2.txt")
    before = _tree(tmp_path)
    for force in (False, True):
        with pytest.raises(rd.DatasetError, match="symbolic links") as err:
            write_dataset(tiny_dataset, out, tiny_scenario, force=force)
        assert "velodyne" in str(err.value) and ".scenario.yaml.tmp" in str(err.value)
    msg = _refused(["generate", str(scenario_file), "--out", str(out)], "velodyne")
    assert "symbolic link" in msg
    assert _tree(tmp_path) == before and not list(victim.iterdir())


def test_an_output_folder_that_is_a_symlink_is_refused(
    tmp_path: Path, data: Path, scenario_file: Path
) -> None:
    elsewhere = _kitti(tmp_path / "elsewhere")
    (tmp_path / "link").symlink_to(elsewhere, target_is_directory=True)
    before = _tree(tmp_path)
    _refused(["generate", str(scenario_file), "--out", str(tmp_path / "link"), "--force"], "link")
    _refused(["export", str(data), "--out", str(tmp_path / "link"), "--force"], "symbolic link")
    assert _tree(tmp_path) == before


# --- atomic writes ---------------------------------------------------------------------------


def test_atomic_writes_take_a_unique_name_and_never_write_through_a_link(tmp_path: Path) -> None:
    victim = tmp_path / "victim2.txt"
    victim.write_text("keep me\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / ".scenario.yaml.tmp").symlink_to(victim)  # the old fixed temporary name, planted
    atomic_write_bytes(out / "scenario.yaml", b"name: x\n")
    assert (out / "scenario.yaml").read_bytes() == b"name: x\n"
    assert victim.read_text() == "keep me\n"
    assert sorted(p.name for p in out.iterdir()) == [".scenario.yaml.tmp", "scenario.yaml"]
    (out / "link.txt").symlink_to(victim)
    with pytest.raises(rd.DatasetError, match="symbolic link") as err:
        atomic_write_bytes(out / "link.txt", b"x")
    assert str(out / "link.txt") in str(err.value) and victim.read_text() == "keep me\n"
    atomic_write_bytes(out / "nosync.bin", b"abc", fsync=False)
    assert (out / "nosync.bin").read_bytes() == b"abc"


def test_atomic_writes_keep_the_umask_mode(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        atomic_write_bytes(tmp_path / "f.txt", b"x")
    finally:
        os.umask(old)
    assert (tmp_path / "f.txt").stat().st_mode & 0o777 == 0o644  # as open() would make it


# --- export ----------------------------------------------------------------------------------


def test_export_force_into_a_folder_with_a_metadata_yaml_among_other_files(
    tmp_path: Path, data: Path
) -> None:
    mine = tmp_path / "mine"
    (mine / "src").mkdir(parents=True)
    (mine / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (mine / "precious.txt").write_text("thesis\n")
    (mine / "src" / "main.c").write_text("int main(void) { return 0; }\n")
    before = _tree(tmp_path)
    _refused(["export", str(data), "--out", str(mine), "--force"], "precious.txt", "src/main.c")
    assert _tree(tmp_path) == before


def test_export_force_refuses_a_bag_roverslam_did_not_write(tmp_path: Path, data: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  relative_file_paths: [bag.mcap]\n"
    )
    (bag / "bag.mcap").write_bytes(b"recorded on the rover")
    before = _tree(tmp_path)
    msg = _refused(["export", str(data), "--out", str(bag), "--force"], "not written by roverslam")
    assert "metadata.yaml" in msg
    assert _tree(tmp_path) == before


def test_export_into_the_current_folder_is_refused(
    tmp_path: Path, data: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    work = tmp_path / "work"
    work.mkdir()
    (work / "keep.txt").write_text("x")
    monkeypatch.chdir(work)
    before = _tree(tmp_path)
    for fmt in ("rosbag2", "ply"):
        for out in (".", ".."):
            _refused(["export", str(data), "-f", fmt, "--out", out, "--force"], "current")
    assert _tree(tmp_path) == before


def test_ply_force_never_removes_a_folder_or_a_ply_of_someone_else(
    tmp_path: Path, data: Path, tiny_dataset: InMemoryDataset
) -> None:
    out = tmp_path / "ply"
    export(tiny_dataset, out, "ply")
    (out / "notes.ply").mkdir()
    (out / "notes.ply" / "todo.md").write_text("x")
    before = _tree(tmp_path)
    _refused(["export", str(data), "-f", "ply", "--out", str(out), "--force"], "notes.ply/")
    assert _tree(tmp_path) == before
    (out / "notes.ply" / "todo.md").unlink()
    (out / "notes.ply").rmdir()
    (out / "000009.ply").write_bytes(b"ply\nformat ascii 1.0\nend_header\n")  # not ours
    before = _tree(tmp_path)
    _refused(["export", str(data), "-f", "ply", "--out", str(out), "--force"], "000009.ply")
    assert _tree(tmp_path) == before


def test_force_replaces_its_own_exports(tmp_path: Path, data: Path) -> None:
    for fmt, out in (("rosbag2", tmp_path / "bag"), ("ply", tmp_path / "ply")):
        args = ["export", str(data), "-f", fmt, "--out", str(out)]
        assert runner.invoke(app, args).exit_code == 0
        first = _tree(out)
        res = runner.invoke(app, args)
        assert res.exit_code == 2 and "--force" in res.stderr  # the advice holds: it works
        res = runner.invoke(app, [*args, "--force"])
        assert res.exit_code == 0, res.output
        assert _tree(out) == first  # the same bytes again, nothing left of the first
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_force_replaces_a_bag_of_the_old_hidden_layout(tmp_path: Path, data: Path) -> None:
    old = tmp_path / "bag"
    old.mkdir()
    (old / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  relative_file_paths: [.bag.tmp.mcap]\n"
    )
    (old / ".bag.tmp.mcap").write_bytes(b"an export of an earlier roverslam")
    res = runner.invoke(app, ["export", str(data), "--out", str(old), "--force"])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in old.iterdir()) == ["bag.mcap", "metadata.yaml"]


# --- the guard, as other commands call it -----------------------------------------------------


def test_prepare_output_empties_only_a_marked_folder_of_its_own_entries(tmp_path: Path) -> None:
    ours = {"metrics.json", "poses/", "poses/*_tum.txt"}
    marker = Marker("metrics.json", lambda b: json.loads(b).get("tool") == "us")
    out = tmp_path / "run"
    assert prepare_output(out, force=False, ours=ours, marker=marker).is_dir()
    (out / "poses").mkdir()
    (out / "poses" / "ekf_tum.txt").write_text("0 0 0 0 0 0 0 1\n")
    (out / "metrics.json").write_text('{"tool": "someone else"}')
    with pytest.raises(rd.DatasetError, match="not written by roverslam"):
        prepare_output(out, force=True, ours=ours, marker=marker)
    (out / "metrics.json").write_text('{"tool": "us"}')
    with pytest.raises(rd.DatasetError, match="use --force"):
        prepare_output(out, force=False, ours=ours, marker=marker)
    prepare_output(out, force=True, ours=ours, marker=marker)
    assert out.is_dir() and not list(out.iterdir())


# --- readers ---------------------------------------------------------------------------------


@pytest.mark.parametrize("entry", ["../../x", "/etc/passwd", "velodyne/../../outside.bin"])
def test_a_manifest_entry_leaving_the_folder_is_refused(
    tmp_path: Path, data: Path, entry: str
) -> None:
    m = json.loads((data / "manifest.json").read_text())
    m["files"][entry] = {"bytes": 1, "sha256": "0" * 64}
    (data / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(rd.DatasetError, match="leaves the dataset folder") as err:
        rd.open(data)
    assert entry in str(err.value) and "manifest.json" in str(err.value)


def test_a_listed_file_that_links_out_of_the_folder_is_refused(tmp_path: Path, data: Path) -> None:
    name = "velodyne/000001.bin"
    outside = tmp_path / "outside.bin"
    outside.write_bytes((data / name).read_bytes())  # the same bytes: only the link is wrong
    (data / name).unlink()
    (data / name).symlink_to(outside)
    with pytest.raises(rd.DatasetError, match="leads out of the dataset folder") as err:
        rd.open(data)
    assert name in str(err.value)
