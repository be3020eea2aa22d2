"""Experiment framework: checks and their comparisons, registry and discovery, run_experiment
outputs (checks, provenance, figures), exit codes, chunked runs."""

from __future__ import annotations

import importlib
import io
import json
import os
import pkgutil
import platform
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import ClassVar

import jax
import numpy as np
import pytest
from matplotlib.figure import Figure
from rich.console import Console
from typer.testing import CliRunner

import reachkit
from reachkit import experiments
from reachkit.cli import app
from reachkit.experiments import (
    Check,
    Experiment,
    ExperimentConfig,
    chunk_path,
    invariant,
    run_chunks,
    seed,
)
from reachkit.experiments import base as experiments_base
from reachkit.experiments.base import count_check
from reachkit.report import (
    FIELDS,
    format_requirement,
    git_state,
    read_checks,
    read_provenance,
    run_experiment,
    write_checks,
)
from reachkit.report.provenance import parameters as provenance_parameters


@dataclass(frozen=True)
class Toy(Experiment):
    """A tiny experiment whose invariant and seed check pass or fail on demand, and
    whose plot can raise."""

    id: ClassVar[str] = "toy"
    title: ClassVar[str] = "a toy experiment"
    seed: ClassVar[str] = "none (test)"

    invariant_passes: bool = True
    seed_passes: bool = True
    plot_raises: bool = False

    def run(self, config: ExperimentConfig) -> dict[str, np.ndarray]:
        return {"x": np.arange(3.0), "scale": np.asarray(2.0), "out": np.asarray(str(config.out))}

    def checks(self, result):
        expected = 3.0 if self.invariant_passes else 4.0
        return [
            invariant("sum of x", "sum(x) = 3", result["x"].sum(), "==", 1e-12, expected=expected),
            seed(
                "printed value",
                "the seed prints 6.0",
                3.0,
                "in range",
                (2.5, 3.5) if self.seed_passes else (5.5, 6.5),
                note="the seed's table prints twice the value",
            ),
        ]

    def plot(self, result, folder: Path) -> list[Path]:
        if self.plot_raises:
            raise RuntimeError("no display for the toy")
        figure = Figure()
        figure.subplots().plot(result["x"])
        path = folder / "x.png"
        figure.savefig(path)
        return [path]

    def tables(self, result):
        return {"toy table": {"x [m]": result["x"], "2x [m]": result["scale"] * result["x"]}}


@pytest.fixture
def registry(monkeypatch):
    """An empty experiment registry for the test (the global one is restored after)."""
    monkeypatch.setattr(experiments_base, "_REGISTRY", {})
    return experiments_base


def recording_console() -> Console:
    return Console(file=io.StringIO(), width=150)


# ------------------------------------------------------------------ checks


@pytest.mark.parametrize(
    ("comparison", "tolerance", "expected", "passing", "failing"),
    [
        ("<=", 1.0, None, (0.5, 1.0, -np.inf), (1.0 + 1e-15, 2.0, np.inf)),
        (">=", 0.05, None, (0.05, 0.06, np.inf), (0.0499, -1.0, -np.inf)),
        ("==", 0.25, 0.5, (0.5, 0.25, 0.75), (0.2499, 0.7501, -0.5)),  # exact in binary
        ("==", 0, 8, (8, 8.0), (7, 9)),
        ("in range", (-1.0, 2.0), None, (-1.0, 0.0, 2.0), (-1.01, 2.01)),
    ],
)
def test_passed_is_decided_by_the_comparison(comparison, tolerance, expected, passing, failing):
    for measured, passed in [(m, True) for m in passing] + [(m, False) for m in failing]:
        for make in (invariant, seed):
            check = make("c", "claim", measured, comparison, tolerance, expected=expected)
            assert check.passed is passed, (comparison, measured)


@pytest.mark.parametrize("comparison", ["<=", ">=", "in range"])
def test_a_nan_measurement_never_passes(comparison):
    tolerance = (-np.inf, np.inf) if comparison == "in range" else 0.0
    assert not invariant("c", "claim", np.nan, comparison, tolerance).passed
    assert not invariant("c", "claim", np.nan, "==", np.inf, expected=0.0).passed


def test_check_helpers_make_plain_values():
    check = invariant(
        "error", "error <= 1 mm", np.float64(0.5), "<=", np.float32(1.0), note="a remark"
    )
    assert check == Check("error", "invariant", "error <= 1 mm", 0.5, "<=", 1.0, None, "a remark")
    assert type(check.measured) is float and type(check.tolerance) is float
    assert type(check.passed) is bool and check.passed
    count = invariant("count", "all finite", np.int64(3), "==", 0, expected=np.int64(3))
    assert (count.measured, count.tolerance, count.expected) == (3.0, 0.0, 3.0)
    assert type(count.expected) is float
    ranged = seed("r", "claim", 1, "in range", np.array([0, 2]))
    assert ranged.tolerance == (0.0, 2.0) and ranged.kind == "seed"


def test_count_check_counts_the_flags_that_hold():
    check = count_check("seed", "peaks", "one peak each", np.array([[True, False], [True, True]]))
    assert (check.measured, check.comparison, check.expected, check.tolerance) == (3, "==", 4, 0)
    assert check.kind == "seed" and not check.passed
    assert count_check("invariant", "finite", "all finite", [True] * 3, note="n").passed


def test_passed_cannot_be_given():
    with pytest.raises(TypeError):
        Check("x", "invariant", "claim", 1.0, "<=", 2.0, None, "", True)
    with pytest.raises(TypeError):
        invariant("x", "claim", 1.0, "<=", 2.0, passed=True)


@pytest.mark.parametrize(
    ("args", "kwargs", "error", "message"),
    [
        (("invariant", "claim", 1.0, "<", 2.0), {}, ValueError, "comparison must be one of"),
        (("sometimes", "claim", 1.0, "<=", 2.0), {}, ValueError, "kind must be one of"),
        (("invariant", "claim", "3/3 finite", "<=", 2.0), {}, TypeError, "measured value"),
        (("invariant", "claim", None, "<=", 2.0), {}, TypeError, "measured value"),
        (("invariant", "claim", np.ones(2), "<=", 2.0), {}, TypeError, "measured value"),
        (("invariant", "claim", 1j, "<=", 2.0), {}, TypeError, "measured value"),
        (("invariant", "claim", 1.0, "<=", "1 each"), {}, TypeError, "tolerance"),
        (("invariant", "claim", 1.0, "<=", None), {}, TypeError, "tolerance"),
        (("invariant", "claim", 1.0, "<=", np.nan), {}, ValueError, "NaN"),
        (("invariant", "claim", 1.0, "==", 0.1), {}, ValueError, "needs the expected value"),
        (("invariant", "claim", 1.0, "==", -0.1), {"expected": 1.0}, ValueError, ">= 0"),
        (("invariant", "claim", 1.0, "==", 0.1), {"expected": np.nan}, ValueError, "NaN"),
        (("invariant", "claim", 1.0, "<=", 2.0), {"expected": 1.0}, ValueError, "only an '=='"),
        (("invariant", "claim", 1.0, "in range", 2.0), {}, ValueError, "(low, high)"),
        (("invariant", "claim", 1.0, "in range", (2.0, 1.0)), {}, ValueError, "low <= high"),
        (("invariant", "claim", 1.0, "in range", "ab"), {}, ValueError, "(low, high)"),
    ],
)
def test_check_rejects_what_no_comparison_can_decide(args, kwargs, error, message):
    with pytest.raises(error, match=re.escape(message)):
        Check("x", *args, **kwargs)


def test_checks_json_round_trip_with_non_finite_values(tmp_path):
    checks = [
        invariant("nan", "finite", float("nan"), "<=", 1.0),
        seed("inf", "bounded", float("inf"), "<=", 1.0, note="diverges"),
        invariant("count", "all finite", 3, "==", 0, expected=3, note="3 of 3"),
        seed("range", "in range", 0.5, "in range", (-np.inf, 1.0)),
    ]
    path = write_checks(checks, tmp_path / "checks.json")
    records = json.loads(path.read_text())  # strict JSON: no NaN literal
    assert [list(r) for r in records] == [list(FIELDS)] * 4
    assert records[0]["measured"] == "nan" and records[1]["measured"] == "inf"
    assert records[3]["tolerance"] == ["-inf", 1.0]
    assert [r["passed"] for r in records] == [False, False, True, True]
    assert records[2]["comparison"] == "==" and records[2]["expected"] == 3.0
    stored = read_checks(path)
    assert stored[1:] == checks[1:]
    assert np.isnan(stored[0].measured) and not stored[0].passed


def test_read_checks_refuses_a_record_whose_status_disagrees(tmp_path):
    path = write_checks([invariant("error", "claim", 2.0, "<=", 1.0)], tmp_path / "checks.json")
    records = json.loads(path.read_text())
    records[0]["passed"] = True
    path.write_text(json.dumps(records))
    with pytest.raises(ValueError, match="records passed = True"):
        read_checks(path)


def test_requirements_are_printed_with_the_comparison():
    assert format_requirement(invariant("c", "claim", 1.0, "<=", 2.0)) == "<= 2"
    assert format_requirement(invariant("c", "claim", 1.0, ">=", 0.05)) == ">= 0.05"
    assert format_requirement(invariant("c", "c", 8, "==", 0, expected=8)) == "= 8 +- 0"
    assert format_requirement(seed("c", "claim", 1.0, "in range", (0, 1.5))) == "in [0, 1.5]"


# ---------------------------------------------------------------- registry


def test_registry_register_get_ids(registry):
    toy = registry.register(Toy())
    assert registry.ids() == ["toy"] and registry.get("toy") is toy
    assert registry.register(toy) is toy  # registering the same object again is harmless
    with pytest.raises(ValueError, match="already registered"):
        registry.register(Toy(invariant_passes=False))
    with pytest.raises(TypeError):
        registry.register("toy")


def test_unknown_experiment_lists_the_known_ones(registry):
    registry.register(Toy())
    with pytest.raises(ValueError, match=r"unknown experiment 'nope'; known experiments: toy"):
        experiments.get("nope")


def seed_package_modules() -> dict[str, list[str]]:
    """The modules of every seed sub-package, by package, as found on disk."""
    modules = {}
    for package_name in experiments.SEED_PACKAGES:
        package = importlib.import_module(f"reachkit.experiments.{package_name}")
        modules[package_name] = [
            f"{package.__name__}.{m.name}" for m in pkgutil.iter_modules(package.__path__)
        ]
    return modules


def test_every_module_of_the_seed_packages_registers_its_experiments():
    by_module = {}
    for experiment_id in experiments.ids():
        module = type(experiments.get(experiment_id)).__module__
        by_module.setdefault(module, []).append(experiment_id)
    modules = [m for found in seed_package_modules().values() for m in found]
    assert all(modules for modules in seed_package_modules().values())
    assert set(by_module) == set(modules)  # every module registers, nothing else does
    assert "demo-nf-circle" in by_module["reachkit.experiments.demo.demo_reach"]


DROPPED = """
from dataclasses import dataclass
from typing import ClassVar

from reachkit.experiments.base import Experiment, register


@dataclass(frozen=True)
class Dropped(Experiment):
    id: ClassVar[str] = "nf-dropped-in"
    title: ClassVar[str] = "a module dropped into the seed package"
    seed: ClassVar[str] = "none (test)"

    def run(self, config):
        return {}

    def checks(self, result):
        return []

    def plot(self, result, folder):
        return []


register(Dropped())
"""


def test_a_module_dropped_into_a_seed_package_is_registered(tmp_path, monkeypatch):
    from reachkit.experiments import nori_frezza

    (tmp_path / "nf_dropped_in.py").write_text(DROPPED)
    monkeypatch.setattr(nori_frezza, "__path__", [*nori_frezza.__path__, str(tmp_path)])
    monkeypatch.setattr(experiments_base, "_REGISTRY", dict(experiments_base._REGISTRY))
    name = "reachkit.experiments.nori_frezza.nf_dropped_in"
    assert "nf-dropped-in" not in experiments.ids()
    importlib.invalidate_caches()
    try:
        experiments._import_experiment_modules()  # what importing reachkit.experiments does
        assert "nf-dropped-in" in experiments.ids()
        assert type(experiments.get("nf-dropped-in")).__module__ == name
    finally:
        sys.modules.pop(name, None)


# ---------------------------------------------------------- run_experiment


def test_run_experiment_writes_arrays_checks_provenance_and_figures(registry, tmp_path):
    registry.register(Toy())
    console = recording_console()
    outcome = run_experiment("toy", tmp_path, quick=True, console=console)
    folder = tmp_path / "toy"
    assert outcome.folder == folder and outcome.passed and outcome.plot_error is None
    assert outcome.figures == [folder / "x.png"] and (folder / "x.png").stat().st_size > 0
    assert outcome.provenance == folder / "provenance.json"
    with np.load(folder / "arrays.npz") as arrays:
        np.testing.assert_array_equal(arrays["x"], [0.0, 1.0, 2.0])
        assert str(arrays["out"]) == str(folder)  # the config's out is the experiment's folder
    records = json.loads((folder / "checks.json").read_text())
    assert [list(r) for r in records] == [list(FIELDS)] * 2
    assert records[0] == {
        "name": "sum of x",
        "kind": "invariant",
        "claim": "sum(x) = 3",
        "measured": 3.0,
        "comparison": "==",
        "tolerance": 1e-12,
        "expected": 3.0,
        "passed": True,
        "note": "",
    }
    assert records[1]["tolerance"] == [2.5, 3.5] and records[1]["expected"] is None
    text = console.file.getvalue()
    assert "toy table" in text and "x [m]" in text  # brackets are not eaten as markup
    assert "= 3 +- 1e-12" in text and "in [2.5, 3.5]" in text
    assert "NOT reproduced" not in text and "FAILED" not in text


def test_provenance_records_versions_options_and_times(registry, tmp_path):
    registry.register(Toy(seed_passes=False))
    before = datetime.now(UTC)
    outcome = run_experiment("toy", tmp_path, quick=True, console=recording_console())
    after = datetime.now(UTC)
    record = read_provenance(outcome.folder)
    assert record == json.loads((tmp_path / "toy" / "provenance.json").read_text())
    assert record["experiment"] == "toy" and record["reachkit"] == reachkit.__version__
    assert record["python"] == platform.python_version()
    assert (record["jax"], record["numpy"]) == (jax.__version__, np.__version__)
    assert record["platform"] == {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processors": os.cpu_count(),
    }
    assert record["options"] == {
        "quick": True,
        "parameters": {"invariant_passes": True, "seed_passes": False, "plot_raises": False},
    }
    started = datetime.fromisoformat(record["started_utc"])
    assert started.utcoffset() == timedelta(0)
    assert before <= started <= after
    assert 0 <= record["wall_seconds"] <= (after - before).total_seconds()
    assert record["git"] == git_state()


def test_git_state_of_the_source_tree_and_of_a_folder_outside_git(tmp_path, monkeypatch):
    source = Path(reachkit.__file__).parent
    state = git_state(source)
    if shutil.which("git") and (source.parents[1] / ".git").exists():
        assert len(state["commit"]) == 40 and isinstance(state["dirty"], bool)
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=source, capture_output=True, text=True
        )
        assert state["commit"] == head.stdout.strip()
    outside = tmp_path / "not_a_checkout"
    outside.mkdir()
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path))
    assert git_state(outside) == {"commit": "unknown", "dirty": "unknown"}
    monkeypatch.setenv("PATH", str(outside))  # no git executable at all
    assert git_state(source) == {"commit": "unknown", "dirty": "unknown"}


def test_parameters_that_json_cannot_hold_are_named_by_type():
    @dataclass(frozen=True)
    class WithModel(Toy):
        model: object = None
        gains: tuple = (np.float64(1.5), np.array([2, 3]), float("inf"))

    parameters = provenance_parameters(WithModel(model=Toy()))
    assert parameters["model"] == "<Toy>"
    assert parameters["gains"] == [1.5, [2, 3], "inf"]
    json.dumps(parameters)


def test_a_plotting_error_keeps_the_checks_and_fails_the_outcome(registry, tmp_path):
    registry.register(Toy(plot_raises=True))
    console = recording_console()
    outcome = run_experiment("toy", tmp_path, console=console)
    folder = tmp_path / "toy"
    assert outcome.plot_error == "RuntimeError: no display for the toy"
    assert not outcome.passed and not outcome.failed_invariants and outcome.figures == []
    assert [c.name for c in read_checks(folder / "checks.json")] == ["sum of x", "printed value"]
    assert (folder / "arrays.npz").exists() and (folder / "provenance.json").exists()
    text = console.file.getvalue()
    assert "plotting FAILED" in text and "no display for the toy" in text
    assert "Invariants" in text  # the checks are printed all the same


@pytest.mark.parametrize("command", ["run", "reproduce"])
def test_a_plotting_error_fails_the_exit_code(registry, tmp_path, command):
    registry.register(Toy(plot_raises=True))
    args = [command, "toy"] if command == "run" else [command]
    result = CliRunner().invoke(app, [*args, "--quick", "--out", str(tmp_path)])
    assert result.exit_code == 1, result.output
    assert "figures FAILED" in result.output and "invariant(s) FAILED" not in result.output
    assert (tmp_path / "toy" / "checks.json").exists()


def test_the_global_registry_gets_a_throwaway_experiment_back_out(tmp_path):
    # Register in the real module-level registry (as an experiment module would) and
    # unregister after, so that no other test sees it.
    toy = Toy(plot_raises=True)
    experiments.register(toy)
    try:
        outcome = run_experiment("toy", tmp_path, console=recording_console())
        assert outcome.plot_error is not None and (tmp_path / "toy" / "checks.json").exists()
    finally:
        del experiments_base._REGISTRY["toy"]
    assert "toy" not in experiments.ids()


def test_unreproduced_seed_claim_is_shown_but_does_not_gate(registry, tmp_path):
    registry.register(Toy(seed_passes=False))
    console = recording_console()
    outcome = run_experiment("toy", tmp_path, console=console)
    assert outcome.passed and [c.name for c in outcome.unreproduced] == ["printed value"]
    text = console.file.getvalue()
    assert "seed claims NOT reproduced (1)" in text
    assert "the seed's table prints twice the value" in text


def test_failed_invariant_fails_the_outcome(registry, tmp_path):
    registry.register(Toy(invariant_passes=False))
    console = recording_console()
    outcome = run_experiment("toy", tmp_path, console=console)
    assert not outcome.passed and [c.name for c in outcome.failed_invariants] == ["sum of x"]
    assert "invariants FAILED (1)" in console.file.getvalue()
    assert json.loads((tmp_path / "toy" / "checks.json").read_text())[0]["passed"] is False


@pytest.mark.parametrize(
    ("invariant_passes", "seed_passes", "exit_code"),
    [(True, True, 0), (True, False, 0), (False, True, 1)],
)
@pytest.mark.parametrize("command", ["run", "reproduce"])
def test_exit_code_follows_the_invariants(
    registry, tmp_path, command, invariant_passes, seed_passes, exit_code
):
    registry.register(Toy(invariant_passes=invariant_passes, seed_passes=seed_passes))
    args = [command, "toy"] if command == "run" else [command]
    result = CliRunner().invoke(app, [*args, "--quick", "--out", str(tmp_path)])
    assert result.exit_code == exit_code, result.output
    assert (tmp_path / "toy" / "checks.json").exists()
    assert ("NOT reproduced" in result.output) == (not seed_passes)


# --------------------------------------------------------------- chunked runs


def squares(chunk: np.ndarray) -> dict[str, np.ndarray]:
    return {"square": chunk**2, "index": chunk.astype(int)}


class Interrupt(Exception):
    pass


def test_interrupted_run_resumes_and_equals_an_uninterrupted_one(tmp_path):
    items = np.arange(10.0)
    calls = []

    def flaky(chunk):
        calls.append(chunk[0])
        if len(calls) == 3:
            raise Interrupt
        return squares(chunk)

    with pytest.raises(Interrupt):
        run_chunks(items, flaky, tmp_path / "run", 3, config={"power": 2})
    assert sorted(p.name for p in (tmp_path / "run").glob("chunk_*")) == [
        "chunk_00000.npz",
        "chunk_00001.npz",
    ]
    calls.clear()
    progress = []
    resumed = run_chunks(
        items,
        flaky,
        tmp_path / "run",
        3,
        config={"power": 2},
        on_chunk=lambda done, total: progress.append((done, total)),
    )
    assert calls == [6.0, 9.0]  # only the chunks that were missing
    assert progress == [(1, 4), (2, 4), (3, 4), (4, 4)]
    uninterrupted = run_chunks(items, squares, tmp_path / "clean", 3, config={"power": 2})
    assert resumed.keys() == uninterrupted.keys() == {"square", "index"}
    for key in resumed:
        np.testing.assert_array_equal(resumed[key], uninterrupted[key])
    np.testing.assert_array_equal(resumed["square"], items**2)
    assert chunk_path(tmp_path / "run", 3).exists()


def test_changed_config_or_items_do_not_reuse_stale_chunks(tmp_path):
    folder = tmp_path / "run"
    run_chunks(np.arange(4.0), squares, folder, 2, config={"power": 2})
    with pytest.raises(ValueError, match="config"):
        run_chunks(np.arange(4.0), squares, folder, 2, config={"power": 3})
    with pytest.raises(ValueError, match="items_sha256"):
        run_chunks(np.arange(1.0, 5.0), squares, folder, 2, config={"power": 2})
    with pytest.raises(ValueError, match="chunk_size"):
        run_chunks(np.arange(4.0), squares, folder, 1, config={"power": 2})
    restarted = run_chunks(np.arange(1.0, 5.0), squares, folder, 2, config={"p": 2}, restart=True)
    np.testing.assert_array_equal(restarted["square"], np.arange(1.0, 5.0) ** 2)
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["config"] == {"p": 2} and manifest["n_items"] == 4


def test_chunks_of_named_items(tmp_path):
    items = {"a": np.arange(5.0), "b": np.ones((5, 2))}
    out = run_chunks(items, lambda c: {"s": c["a"][:, None] + c["b"]}, tmp_path, 2)
    np.testing.assert_array_equal(out["s"], np.arange(5.0)[:, None] + np.ones((5, 2)))


def test_chunk_function_must_keep_the_chunk_length(tmp_path):
    with pytest.raises(ValueError, match="leading with the chunk length 2"):
        run_chunks(np.arange(4.0), lambda c: {"sum": c.sum()}, tmp_path, 2)
    with pytest.raises(ValueError, match="chunk_size"):
        run_chunks(np.arange(4.0), squares, tmp_path, 0)
    with pytest.raises(TypeError, match="JSON"):
        run_chunks(np.arange(4.0), squares, tmp_path / "x", 2, config={"f": squares})
