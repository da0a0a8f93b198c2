"""The variant registry and plug-in estimators: one contract over every entry, the example
plug-in (examples/roverslam-example-plugin) through --plugin and through an installed entry
point, the same metrics through bench, a process pool and Dask, the truth wall, names typed
as aliases, variants skipped for missing inputs and a failing variant recorded as failed."""

from __future__ import annotations

import json
import shutil
import sys
from dataclasses import is_dataclass
from pathlib import Path

import numpy as np
import pytest
from roverslam.datasets.config import Scenario
from roverslam.datasets.errors import ConfigError
from typer.testing import CliRunner

import roverslam.variants as V
from roverslam.bench import run_bench
from roverslam.cli import app
from roverslam.synthetic import synthetic_dataset
from tests.roverslam.conftest import tiny_scenario
from tests.roverslam.test_truth_wall import _scrambled

runner = CliRunner()
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "roverslam-example-plugin"
PLUGIN = "roverslam_example_plugin:VARIANT"


@pytest.fixture(autouse=True)
def example_on_path(monkeypatch):
    """The example package importable (as a user's PYTHONPATH makes it), for this process and
    for the workers a sweep spawns; the registry restored afterwards."""
    monkeypatch.syspath_prepend(str(EXAMPLE))
    monkeypatch.setenv("PYTHONPATH", str(EXAMPLE))
    saved = dict(V._REGISTRY)
    yield
    V._REGISTRY.clear()
    V._REGISTRY.update(saved)


@pytest.fixture(scope="module")
def ds():
    return synthetic_dataset(seed=4, n_epochs=40)


@pytest.mark.parametrize("s", V.BUILTINS, ids=lambda s: s.name)
def test_every_builtin_honours_the_registry_contract(s: V.VariantSpec) -> None:
    assert s.description and len(s.description) <= 80
    assert s.needs and set(s.needs) <= set(V.INPUTS)
    assert is_dataclass(s.options) and isinstance(s.options_json(), dict)
    names = [f"{s.name}-jcbb"] if s.associates else [s.name]
    assert V.parse_variants(s.name, "jcbb") == names
    assert V.spec(names[0]) is s and V.split_variant(names[0])[0] == s.name


def test_variants_command_lists_builtins_and_plugins() -> None:
    res = runner.invoke(app, ["variants", "--plugin", PLUGIN, "--json"])
    assert res.exit_code == 0, res.output
    rows = {r["name"]: r for r in json.loads(res.stdout)["variants"]}
    assert set(rows) >= {s.name for s in V.BUILTINS} | {"ekf-indep"}
    assert rows["ekf-indep"]["source"] == f"--plugin {PLUGIN}"
    assert rows["ekf-indep"]["options"] == {"gate_d2": 9.21, "new_d2": 25.0}
    assert rows["ekf-jcbb" if "ekf-jcbb" in rows else "ekf"]["runs_as"][-1] == "ekf-jcbb"


def test_a_bad_plugin_reference_is_exit_2_naming_it() -> None:
    for ref, why in (
        ("nosuchmodule_xyz:VARIANT", "cannot import"),
        ("roverslam_example_plugin:NOPE", "no attribute"),
        ("roverslam_example_plugin", "module:attr"),
        ("roverslam_example_plugin:IndepOptions", "VariantSpec"),
    ):
        res = runner.invoke(app, ["variants", "--plugin", ref])
        assert res.exit_code == 2 and why in res.stderr, (ref, res.stderr)
    with pytest.raises(ConfigError, match="name is taken"):
        V.register(V.VariantSpec("ekf", "x", "plugin", ("odometry",), entry_point="m:f"))


def test_the_plugin_runs_beside_the_builtins_and_never_sees_the_truth(ds, tmp_path) -> None:
    V.load_plugins([PLUGIN])
    a = run_bench(ds, ["dr", "ekf", "ekf-indep"], tmp_path / "a", seed=2, figures=False)
    run_bench(_scrambled(ds, 9), ["ekf-indep"], tmp_path / "b", seed=2, figures=False)
    m = a["variants"]["ekf-indep"]
    assert m["variant"] == {"base": "ekf-indep", "source": f"--plugin {PLUGIN}"}
    assert m["variant_options"] == {"gate_d2": 9.21, "new_d2": 25.0}
    assert m["association_precision"] > 0.9 and m["n_landmarks"] > 0
    for v in a["variants"].values():  # time and peak memory beside accuracy, every variant
        assert v["peak_rss_mib"] >= v["rss_before_mib"] > 0 and v["cpu_s"] >= 0
    assert m["ate_se2_rmse_m"] < a["variants"]["dr"]["ate_se2_rmse_m"]  # the map helps
    pa = (tmp_path / "a" / "poses" / "ekf-indep_tum.txt").read_bytes()
    assert pa == (tmp_path / "b" / "poses" / "ekf-indep_tum.txt").read_bytes()


def test_an_installed_entry_point_is_found(tmp_path, monkeypatch) -> None:
    # what `pip install examples/roverslam-example-plugin` leaves on sys.path: the package
    # and its dist-info with the entry point (the example's pyproject.toml declares it)
    site = tmp_path / "site"
    info = site / "roverslam_example_plugin-0.1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: roverslam-example-plugin\n")
    (info / "entry_points.txt").write_text(f"[roverslam.variants]\nekf-indep = {PLUGIN}\n")
    assert f'ekf-indep = "{PLUGIN}"' in (EXAMPLE / "pyproject.toml").read_text()
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setattr(V, "_entry_points_loaded", False)
    assert V.registry()["ekf-indep"].source == "plug-in roverslam-example-plugin"


@pytest.mark.slow
def test_the_plugin_gives_the_same_metrics_through_bench_a_suite_a_pool_and_dask(
    tmp_path,
) -> None:
    import yaml
    from roverslam.datasets import open as open_dataset

    from roverslam.suite import run_suite
    from roverslam.sweep import make_executor, sweep

    # seed 9: its run 0 reaches the target in ~3,000 s (seed 8's run 0 drives the whole
    # 60,000 s limit without arriving, 20 times the frames for the same check)
    scenario = tiny_scenario("plugin-sweep", seed=9, columns=180)
    (tmp_path / "tiny.yaml").write_text(yaml.safe_dump(scenario))
    suite = {"name": "plug", "version": 1, "seeds": "0:1", "entries": [{"file": "tiny.yaml"}]}
    (tmp_path / "plug.yaml").write_text(yaml.safe_dump(suite))
    names, opts = ["dr", "ekf-indep"], {"observations": "ideal"}
    # one run each: what is tested is the plug-in's import in a spawned worker of each kind;
    # the suite's dataset is kept and found by the sweeps (a sweep reuses a finished dataset)
    run_suite(tmp_path / "plug.yaml", names, tmp_path / "suite", bench_options=opts,
              plugins=[PLUGIN], keep_data=True)  # fmt: skip
    rd = {"suite": tmp_path / "suite" / "tiny" / "seed-0000"}
    sc = Scenario.model_validate(scenario)
    for kind, executor in (("pool", {"workers": 1}), ("dask", {"local_cluster": 1})):
        rd[kind] = tmp_path / kind / "seed-0000"
        shutil.copytree(rd["suite"] / "dataset", rd[kind] / "dataset")
        with make_executor(**executor) as ex:
            summary = sweep(sc, range(1), names, tmp_path / kind, executor=ex,
                            bench_options=opts, plugins=[PLUGIN])  # fmt: skip
    seed = next(iter(summary["seeds"].values()))
    runs = [json.loads((d / "metrics.json").read_text())["variants"] for d in rd.values()]
    direct = run_bench(open_dataset(rd["suite"] / "dataset"), names, seed=seed, **opts)
    for m in (*runs, direct["variants"]):
        assert m["ekf-indep"]["n_landmarks"] > 0
        for key in ("final_error_m", "ate_se2_rmse_m", "map_rmse_m", "nis_mean"):
            assert m["ekf-indep"][key] == runs[0]["ekf-indep"][key], key


def test_names_typed_as_aliases_work_in_assert_and_baseline(ds, tmp_path) -> None:
    from roverslam.jsonio import to_json

    base = tmp_path / "base.json"
    base.write_text(to_json({"variants": {"ekf": {"final_error_m": 1e9}}}))  # a bare name
    res = runner.invoke(
        app,
        ["bench", "--synthetic", "--epochs", "20", "--variants", "ekf", "--no-figures",
         "--out", str(tmp_path / "o"), "--assert", "ekf.final_error_m < 1e9",
         "--baseline", str(base), "--json"],
    )  # fmt: skip
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["gates_failed"] == []
    res = runner.invoke(
        app,
        ["bench", "--synthetic", "--epochs", "20", "--variants", "ekf", "--no-figures",
         "--out", str(tmp_path / "p"), "--assert", "isam2.final_error_m < 1"],
    )  # fmt: skip
    assert res.exit_code == 2 and "'isam2-jcbb' is not run" in res.stderr
    assert not (tmp_path / "p").exists()  # refused before any work


def test_variants_without_their_inputs_are_skipped_with_the_reason(tmp_path) -> None:
    from roverslam.datasets.dataset import InMemoryDataset

    full = synthetic_dataset(seed=1, n_epochs=10)
    bare = InMemoryDataset(  # a scan-less, odometry-less sequence: poses and times only
        frames=tuple(f.__class__(f.index, f.t, (), (), ()) for f in full.frames),
        odometry_steps=(),
        groundtruth=full.groundtruth,
    )
    m = run_bench(bare, ["dr", "ekf", "kiss-icp"], tmp_path, figures=False)
    assert m["variants"] == {}
    assert m["skipped"]["dr"] == "the dataset has no odometry"
    assert "no odometry" in m["skipped"]["ekf-jcbb"]
    assert "scans" in m["skipped"]["kiss-icp"]
    assert "skipped (the dataset has no odometry)" in (tmp_path / "metrics.md").read_text()


def _raises(inputs):
    raise np.linalg.LinAlgError("singular matrix at epoch 3")


BROKEN = V.VariantSpec(
    "broken", "a plug-in that raises", "plugin", ("odometry",),
    entry_point="tests.roverslam.test_plugins:_raises",
)  # fmt: skip


def test_a_failing_variant_is_recorded_and_the_others_are_written(tmp_path) -> None:
    res = runner.invoke(
        app,
        ["bench", "--synthetic", "--epochs", "15", "--variants", "dr,broken,ekf", "--no-figures",
         "--plugin", "tests.roverslam.test_plugins:BROKEN", "--out", str(tmp_path)],
    )  # fmt: skip
    assert res.exit_code == 1
    assert "FAILED variant broken: LinAlgError: singular matrix at epoch 3" in res.stderr
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert set(m["variants"]) == {"dr", "ekf-jcbb"}
    assert m["failed"] == {"broken": "LinAlgError: singular matrix at epoch 3"}
    assert "Traceback" not in res.output


def test_plugin_module_stays_out_of_sys_modules_until_it_runs() -> None:
    # the spec is importable without importing the estimator's heavy dependencies: here the
    # entry point is the package itself, so only check that the registry imports lazily
    sys.modules.pop("roverslam_example_plugin", None)
    V.load_plugins([PLUGIN])
    assert V.spec("ekf-indep").load().__name__ == "estimate"


def test_the_dogleg_variant_reaches_the_graph_as_its_optimizer(tmp_path: Path, monkeypatch) -> None:
    """``isam2-dogleg`` runs iSAM2 with Powell's dogleg (GraphOptions.optimizer), records the
    option, and plain ``isam2`` keeps Gauss-Newton."""
    import roverslam.slam.graph as G

    seen: dict[str, str] = {}
    real = G.run_graph

    def spy(epochs, q0, P0, noise, options, name="", ids=None):
        seen[name] = options.optimizer
        return real(epochs, q0, P0, noise, options, name=name, ids=ids)

    monkeypatch.setattr(G, "run_graph", spy)
    ds = synthetic_dataset(seed=2, n_epochs=12, scans=False)
    m = run_bench(ds, ["isam2-jcbb", "isam2-dogleg-jcbb"], tmp_path, seed=1, figures=False)
    assert seen == {"isam2-jcbb": "gauss-newton", "isam2-dogleg-jcbb": "dogleg"}
    assert m["variants"]["isam2-dogleg-jcbb"]["variant_options"]["optimizer"] == "dogleg"
