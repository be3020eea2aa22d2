"""The `reachkit` command line, through typer's CliRunner."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from reachkit import experiments, plants
from reachkit.cli import app, default_q0

runner = CliRunner(env={"COLUMNS": "200"})


def invoke(*args: str):
    return runner.invoke(app, list(args))


def test_models_lists_every_model_with_its_dimensions():
    result = invoke("models")
    assert result.exit_code == 0, result.output
    for name in plants.names():
        assert name in result.output
    assert "LinearPlant" in result.output and "Chain" in result.output
    assert "n=3" in result.output  # planar_family's default parameter


def test_list_shows_exactly_the_registered_experiments():
    result = invoke("list")
    assert result.exit_code == 0, result.output
    rows = [line.split("│") for line in result.output.splitlines() if line.startswith("│")]
    listed = [row[1].strip() for row in rows if row[1].strip()]  # folded titles leave blanks
    assert listed == experiments.ids() and "demo-nf-circle" in listed


def test_run_writes_checks_and_figures_and_prints_the_tables(tmp_path):
    # nf-fig4-table5: the fastest real experiment at quick size (no rollout).
    result = invoke("run", "nf-fig4-table5", "--quick", "--out", str(tmp_path))
    assert result.exit_code == 0, result.output
    folder = tmp_path / "nf-fig4-table5"
    records = json.loads((folder / "checks.json").read_text())
    assert records and all(r["passed"] for r in records if r["kind"] == "invariant")
    assert (folder / "fig4.png").stat().st_size > 0 and (folder / "arrays.npz").exists()
    assert "convergence points" in result.output and "all invariants passed" in result.output


# `reproduce` on toy experiments: tests/experiments/test_framework.py; on two real ones
# with the report parsed: tests/report/test_reproduce.py.


@pytest.mark.slow
def test_reproduce_runs_all_experiments(tmp_path):
    result = invoke("reproduce", "--quick", "--out", str(tmp_path))
    assert result.exit_code == 0, result.output
    summary = json.loads((tmp_path / "summary.json").read_text())
    listed = [e["id"] for group in summary["groups"] for e in group["experiments"]]
    assert listed == experiments.ordered_ids()
    for experiment_id in experiments.ids():
        assert (tmp_path / experiment_id / "checks.json").exists()
        provenance = json.loads((tmp_path / experiment_id / "provenance.json").read_text())
        assert provenance["options"]["size"] == "quick" and provenance["complete"] is True
    assert (tmp_path / "report.html").exists() and (tmp_path / "report.md").exists()


def test_run_unknown_experiment_exits_cleanly():
    result = invoke("run", "nope")
    assert result.exit_code == 1
    assert "known experiments: demo-nf-circle" in result.output
    assert "Traceback" not in result.output


def test_simulate_writes_trajectory_and_figure(tmp_path):
    result = invoke(
        "simulate",
        "nori_frezza_arm",
        "--target",
        "0.5,0.4",
        "--duration",
        "0.3",
        "--out",
        str(tmp_path),
    )
    assert result.exit_code == 0, result.output
    with np.load(tmp_path / "trajectory.npz") as trajectory:
        assert set(trajectory) == {"times", "states", "controls", "outputs", "targets", "finite"}
        assert trajectory["states"].shape == (301, 4) and trajectory["finite"].all()
        error = np.linalg.norm(trajectory["outputs"][-1] - [0.5, 0.4])
    assert error < 1e-4  # computed torque with the exact model, 0.3 s movement
    assert (tmp_path / "trajectory.png").stat().st_size > 0
    assert "endpoint error" in result.output


def test_simulate_unknown_model_lists_the_known_ones(tmp_path):
    result = invoke("simulate", "nope", "--target", "0.1,0.2", "--out", str(tmp_path))
    assert result.exit_code != 0
    assert "unknown model 'nope'" in result.output
    for name in plants.names():
        assert name in result.output
    assert "Traceback" not in result.output and not (tmp_path / "trajectory.npz").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["double_integrator", "--target", "1"], "need a chain model"),
        (["nori_frezza_arm", "--target", "1,2,3"], "ny = 2, got 3"),
        (["nori_frezza_arm", "--target", "0.5,0.45"], "outside the workspace: farther than 0.67 m"),
        (["nori_frezza_arm", "--target", "a,b"], "comma-separated numbers"),
        (["nori_frezza_arm", "--target", "0.5,0.4", "--dt", "0"], "--dt must be a positive number"),
        (["nori_frezza_arm", "--target", "0.5,0.4", "--duration", "-1"], "duration"),
        (["nori_frezza_arm", "--target", "0.5,0.4", "--q0", "1,2,3"], "needs 2 joint positions"),
        (["planar_family", "--param", "m=2", "--target", "0.5,0.4"], "unexpected keyword"),
        (["nori_frezza_arm", "--controller", "pd", "--space", "output", "--target", "1,1"], "pd"),
    ],
)
def test_simulate_bad_arguments_exit_cleanly(tmp_path, args, message):
    result = invoke("simulate", *args, "--out", str(tmp_path))
    assert result.exit_code == 1 and message in result.output.replace("\n", " ")
    assert "Traceback" not in result.output


def test_default_q0_stays_inside_the_joint_limits():
    np.testing.assert_allclose(default_q0(plants.get("planar_family", n=4)), 0.4)
    hoap2 = plants.get("hoap2_arm")
    q = default_q0(hoap2)
    assert np.all(q > np.asarray(hoap2.lower)) and np.all(q < np.asarray(hoap2.upper))


def test_bench_runs_the_installed_benchmarks(monkeypatch):
    from reachkit.benchmarks import runner

    calls = []
    monkeypatch.setattr(runner, "main", lambda argv: calls.append(argv) or 3)
    result = invoke("bench", "--quick")
    assert calls == [["--quick"]]
    assert result.exit_code == 3
