"""Experiment framework: checks and their comparisons (errata included), sizes, registry,
groups and discovery, run_experiment outputs (checks, provenance, figures) and failure
containment, reading finished runs back (resume), the reproduce and show commands on toy
experiments (selection, reuse, exit codes, 80 columns), chunked runs."""

from __future__ import annotations

import dataclasses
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
from reachkit import cli, experiments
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
    environment,
    format_requirement,
    git_state,
    load_outcome,
    read_checks,
    read_outcome,
    read_provenance,
    run_experiment,
    select_ids,
    source_digest,
    write_checks,
)
from reachkit.report import runner as report_runner
from reachkit.report.provenance import parameters as provenance_parameters


@dataclass(frozen=True)
class Toy(Experiment):
    """A tiny experiment whose invariant and seed check pass or fail on demand, whose
    run, checks or plot can raise, and whose `label` is a parameter nothing reads."""

    id: ClassVar[str] = "toy"
    title: ClassVar[str] = "a toy experiment"
    seed: ClassVar[str] = "none (test)"
    description: ClassVar[str] = "A toy: one invariant and one seed check on three numbers."

    invariant_passes: bool = True
    seed_passes: bool = True
    plot_raises: bool = False
    raises: str = ""  # "run", "checks" or "interrupt" (KeyboardInterrupt in run)
    label: str = ""

    def run(self, config: ExperimentConfig) -> dict[str, np.ndarray]:
        if self.raises == "interrupt":
            raise KeyboardInterrupt
        if self.raises == "run":
            return {"x": np.arange(3.0) / _zero()}
        return {"x": np.arange(3.0), "scale": np.asarray(2.0), "out": np.asarray(str(config.out))}

    def checks(self, result):
        if self.raises == "checks":
            raise ValueError("the toy's checks cannot decide")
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


def _zero() -> float:
    return 1 // 0  # ZeroDivisionError, one frame below the toy's run


def toy(experiment_id: str, module: str = __name__, **fields) -> Toy:
    """A Toy registered under its own id, its class defined in `module` (which decides
    its group)."""
    namespace = {"id": experiment_id, "__module__": module}
    return type(f"Toy_{experiment_id.replace('-', '_')}", (Toy,), namespace)(**fields)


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
    description: ClassVar[str] = "A module dropped into a seed package registers itself."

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
    outcome = run_experiment("toy", tmp_path, "quick", console=console)
    folder = tmp_path / "toy"
    assert outcome.folder == folder and outcome.passed and outcome.plot_error is None
    assert (outcome.id, outcome.size, outcome.group, outcome.reused) == (
        "toy",
        "quick",
        "other",
        False,
    )
    assert outcome.description == Toy.description and outcome.error is None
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
        "erratum": "",
    }
    assert records[1]["tolerance"] == [2.5, 3.5] and records[1]["expected"] is None
    text = console.file.getvalue()
    assert "toy table" in text and "x [m]" in text  # brackets are not eaten as markup
    assert "= 3 +- 1e-12" in text and "in [2.5, 3.5]" in text
    assert "NOT reproduced" not in text and "FAILED" not in text


def test_provenance_records_versions_options_and_times(registry, tmp_path):
    registry.register(Toy(seed_passes=False))
    before = datetime.now(UTC)
    outcome = run_experiment("toy", tmp_path, "quick")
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
        "size": "quick",
        "parameters": {
            "invariant_passes": True,
            "seed_passes": False,
            "plot_raises": False,
            "raises": "",
            "label": "",
        },
    }
    started = datetime.fromisoformat(record["started_utc"])
    finished = datetime.fromisoformat(record["finished_utc"])
    assert started.utcoffset() == finished.utcoffset() == timedelta(0)
    assert before <= started <= finished <= after
    assert 0 <= record["wall_seconds"] <= (after - before).total_seconds()
    assert abs((finished - started).total_seconds() - record["wall_seconds"]) <= 1e-6
    assert record["git"] == git_state() and record["source_sha256"] == source_digest()
    assert (record["figures"], record["plot_error"], record["error"]) == (["x.png"], None, None)
    assert record["complete"] is True and outcome.seconds == record["wall_seconds"]
    assert list(record)[1:9] == list(environment())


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
    if command == "run":  # the full tables
        assert ("NOT reproduced" in result.output) == (not seed_passes)
    else:  # one compact line per experiment
        line = f"toy  inv {int(invariant_passes)}/1    seed {int(seed_passes)}/1"
        assert line in result.output


def test_console_none_prints_nothing(registry, tmp_path, capsys):
    registry.register(Toy(seed_passes=False, invariant_passes=False))
    run_experiment("toy", tmp_path)
    assert capsys.readouterr() == ("", "")


def test_provenance_is_written_last(registry, tmp_path):
    registry.register(Toy())
    folder = run_experiment("toy", tmp_path).folder
    order = ["arrays.npz", "checks.json", "x.png", "provenance.json"]
    stamps = [(folder / name).stat().st_mtime_ns for name in order]
    assert stamps == sorted(stamps)


# ----------------------------------------------------------- failure containment


@pytest.mark.parametrize(
    ("raises", "exception", "arrays_written"),
    [
        ("run", "ZeroDivisionError: integer division or modulo by zero", False),
        ("checks", "ValueError: the toy's checks cannot decide", True),
    ],
)
def test_an_experiment_that_raises_is_contained(
    registry, tmp_path, raises, exception, arrays_written
):
    registry.register(Toy(raises=raises))
    console = recording_console()
    outcome = run_experiment("toy", tmp_path, console=console)
    folder = tmp_path / "toy"
    assert not outcome.passed and outcome.checks == [] and outcome.figures == []
    assert outcome.error.startswith("Traceback (most recent call last; the last ")
    assert outcome.error.rstrip().endswith(exception) and "test_framework.py" in outcome.error
    assert (folder / "error.txt").read_text() == outcome.error
    assert (folder / "arrays.npz").exists() == arrays_written
    assert not (folder / "checks.json").exists() and not (folder / "x.png").exists()
    record = read_provenance(folder)
    assert record["complete"] is False and record["error"] == outcome.error
    assert "the experiment raised" in console.file.getvalue()
    assert exception in console.file.getvalue()
    assert (
        read_outcome("toy", tmp_path) is None and load_outcome("toy", tmp_path, "default") is None
    )


def test_a_keyboard_interrupt_is_not_contained(registry, tmp_path):
    registry.register(Toy(raises="interrupt"))
    with pytest.raises(KeyboardInterrupt):
        run_experiment("toy", tmp_path)


def test_the_traceback_summary_keeps_the_last_frames():
    def deep(n):
        if n == 0:
            raise RuntimeError("at the bottom")
        deep(n - 1)

    with pytest.raises(RuntimeError) as raised:
        deep(10)
    text = report_runner.traceback_summary(raised.value)
    frames = report_runner.TRACEBACK_FRAMES
    assert text.startswith(f"Traceback (most recent call last; the last {frames} frames):\n")
    assert text.count('  File "') == frames and text.endswith("RuntimeError: at the bottom\n")
    assert text.count("deep(n - 1)") == frames - 1  # the innermost frame is the raise


def test_a_new_run_removes_the_files_of_the_last_one(registry, tmp_path):
    registry.register(Toy(raises="run"))
    run_experiment("toy", tmp_path)
    registry._REGISTRY["toy"] = Toy()
    outcome = run_experiment("toy", tmp_path)
    assert outcome.passed and not (tmp_path / "toy" / "error.txt").exists()
    registry._REGISTRY["toy"] = Toy(raises="checks")
    run_experiment("toy", tmp_path)
    assert not (tmp_path / "toy" / "checks.json").exists()  # not the earlier run's


# ------------------------------------------------------- reading finished runs back


def test_a_finished_run_is_read_back_as_it_was_run(registry, tmp_path):
    registry.register(Toy(seed_passes=False))
    ran = run_experiment("toy", tmp_path, "quick")
    for loaded in (load_outcome("toy", tmp_path, "quick"), read_outcome("toy", tmp_path)):
        assert loaded == dataclasses.replace(ran, reused=True)
    before = (tmp_path / "toy" / "provenance.json").read_text()
    reused = run_experiment("toy", tmp_path, "quick", reuse=True)
    assert reused.reused and (tmp_path / "toy" / "provenance.json").read_text() == before
    assert not run_experiment("toy", tmp_path, "default", reuse=True).reused


def _edit_checks(folder: Path) -> None:
    records = json.loads((folder / "checks.json").read_text())
    records[0]["note"] = "edited by hand"  # still consistent for read_checks
    (folder / "checks.json").write_text(json.dumps(records))


def _edit_arrays(folder: Path) -> None:
    np.savez(folder / "arrays.npz", x=np.arange(4.0), scale=np.asarray(2.0))


def _set_provenance(folder: Path, **fields) -> None:
    record = read_provenance(folder)
    (folder / "provenance.json").write_text(json.dumps({**record, **fields}))


STALE = {
    "another size": lambda folder, registry, monkeypatch: "default",
    "changed parameters": lambda folder, registry, monkeypatch: registry._REGISTRY.update(
        toy=Toy(label="changed")
    ),
    "figure missing": lambda folder, registry, monkeypatch: (folder / "x.png").unlink(),
    "arrays missing": lambda folder, registry, monkeypatch: (folder / "arrays.npz").unlink(),
    "checks missing": lambda folder, registry, monkeypatch: (folder / "checks.json").unlink(),
    "provenance missing": lambda f, registry, monkeypatch: (f / "provenance.json").unlink(),
    "checks edited": lambda folder, registry, monkeypatch: _edit_checks(folder),
    "arrays changed": lambda folder, registry, monkeypatch: _edit_arrays(folder),
    "incomplete": lambda folder, registry, monkeypatch: _set_provenance(folder, complete=False),
    "plot error": lambda folder, registry, monkeypatch: _set_provenance(folder, plot_error="E"),
    "another version": lambda folder, registry, monkeypatch: monkeypatch.setattr(
        report_runner, "__version__", "0.0.0-other"
    ),
    "another commit": lambda folder, registry, monkeypatch: monkeypatch.setattr(
        report_runner, "git_state", lambda: {"commit": "f" * 40, "dirty": False}
    ),
    "another source": lambda folder, registry, monkeypatch: monkeypatch.setattr(
        report_runner, "source_digest", lambda: "0" * 64
    ),
}


@pytest.mark.parametrize("change", STALE)
def test_a_stale_or_damaged_run_is_not_reused(registry, tmp_path, monkeypatch, change):
    registry.register(Toy())
    folder = run_experiment("toy", tmp_path, "quick").folder
    assert load_outcome("toy", tmp_path, "quick") is not None
    size = STALE[change](folder, registry, monkeypatch)
    assert load_outcome("toy", tmp_path, size or "quick") is None


def test_show_reads_runs_of_any_size_but_not_edited_ones(registry, tmp_path):
    registry.register(Toy())
    folder = run_experiment("toy", tmp_path, "quick").folder
    registry._REGISTRY["toy"] = Toy(label="changed")
    assert read_outcome("toy", tmp_path).size == "quick"  # what show prints
    records = json.loads((folder / "checks.json").read_text())
    records[0]["passed"] = False
    (folder / "checks.json").write_text(json.dumps(records))
    assert read_outcome("toy", tmp_path) is None


def test_source_digest_follows_the_python_files(tmp_path):
    digest = source_digest.__wrapped__  # the uncached function
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "notes.txt").write_text("not source")
    first = digest(tmp_path)
    (tmp_path / "notes.txt").write_text("changed, still not source")
    assert digest(tmp_path) == first and len(first) == 64
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "b.py").write_text("")
    second = digest(tmp_path)
    (tmp_path / "a.py").write_text("x = 2\n")
    assert len({first, second, digest(tmp_path)}) == 3
    assert source_digest() == source_digest()  # cached: one digest per process


# --------------------------------------------------------- sizes, groups, errata


@pytest.mark.parametrize("size", experiments.SIZES)
def test_experiment_config_sizes(size):
    config = ExperimentConfig(size=size)
    assert (config.quick, config.full) == (size == "quick", size == "full")
    assert ExperimentConfig().size == "default"


@pytest.mark.parametrize("size", ["huge", "Quick", "", None, True])
def test_an_unknown_size_is_refused(registry, tmp_path, size):
    with pytest.raises(ValueError, match=re.escape("must be one of ('quick', 'default', 'full')")):
        ExperimentConfig(size=size)
    registry.register(Toy())
    with pytest.raises(ValueError, match="size"):
        run_experiment("toy", tmp_path, size)
    assert not (tmp_path / "toy").exists()


@pytest.mark.parametrize("description", ["", "   ", None, 3])
def test_register_refuses_an_experiment_without_a_description(registry, description):
    without = type("Undescribed", (Toy,), {"description": description})()
    with pytest.raises(ValueError, match="'description' to a non-empty string"):
        registry.register(without)
    assert registry.ids() == []


def test_an_erratum_belongs_to_a_seed_check_and_round_trips(tmp_path):
    text = "Table 2 prints half the mass matrix: M11 = 0.5 kg m^2, the parameters give 1.0"
    erratum = seed("M11 [kg m^2]", "Table 2: 0.5", 1.0, "==", 1e-12, expected=0.5, erratum=text)
    assert erratum.erratum == text and not erratum.passed
    path = write_checks([erratum, seed("s", "c", 1.0, "<=", 2.0)], tmp_path / "checks.json")
    assert [r["erratum"] for r in json.loads(path.read_text())] == [text, ""]
    assert read_checks(path)[0] == erratum
    with pytest.raises(ValueError, match="only a seed check can show an erratum"):
        Check("c", "invariant", "claim", 1.0, "<=", 2.0, erratum=text)
    with pytest.raises(TypeError, match="erratum must be text"):
        seed("c", "claim", 1.0, "<=", 2.0, erratum=None)


def test_group_is_the_seed_sub_package():
    for experiment_id in experiments.ids():
        experiment = experiments.get(experiment_id)
        expected = type(experiment).__module__.split(".")[2]
        assert experiments.group(experiment) == expected
        assert expected in experiments.SEED_PACKAGES
    assert experiments.group(experiments.get("demo-nf-circle")) == "demo"
    assert experiments.group(Toy()) == experiments.OTHER_GROUP == "other"
    assert experiments.group(toy("x", module="reachkit.experiments")) == "other"


def test_ordered_ids_group_by_seed_then_id(registry):
    for experiment_id, module in [
        ("a-other", __name__),
        ("b-zeta", "reachkit.experiments.zeta.b"),
        ("c-nf", "reachkit.experiments.nori_frezza.c"),
        ("a-nf", "reachkit.experiments.nori_frezza.a"),
        ("z-demo", "reachkit.experiments.demo.z"),
    ]:
        registry.register(toy(experiment_id, module))
    expected = ["z-demo", "a-nf", "c-nf", "a-other", "b-zeta"]  # seed order, then by name
    assert experiments.ordered_ids() == expected
    assert select_ids() == select_ids([]) == expected


def test_the_real_registry_is_ordered_by_seed_package():
    ordered = experiments.ordered_ids()
    assert sorted(ordered) == experiments.ids()
    ranks = [
        experiments.SEED_PACKAGES.index(experiments.group(experiments.get(i))) for i in ordered
    ]
    assert ranks == sorted(ranks)


def test_select_ids_by_globs(registry):
    for experiment_id in ("nf-fig2", "nf-fig3", "nf-growth", "demo-x"):
        registry.register(toy(experiment_id))
    assert select_ids(["nf-fig*"]) == ["nf-fig2", "nf-fig3"]
    assert select_ids(["demo-x,nf-g*", "nf-fig3"]) == ["demo-x", "nf-fig3", "nf-growth"]
    assert select_ids(["nf-fig2", "nf-fig?"]) == ["nf-fig2", "nf-fig3"]  # once each
    with pytest.raises(ValueError, match=r"no experiment matches 'nf-fg2', 'NF-\*'; the experi"):
        select_ids(["nf-fg2,NF-*", "demo-x"])
    with pytest.raises(ValueError, match="the experiments are: demo-x, nf-fig2, nf-fig3, nf-gr"):
        select_ids(["x"])


# ------------------------------------------------------ reproduce and show (toys)


def invoke(*args: str, columns: int = 200):
    """`reachkit ARGS` through typer's CliRunner, on a console `columns` wide."""
    return CliRunner(env={"COLUMNS": str(columns)}).invoke(app, list(args))


def reproduce(out: Path, *args: str, columns: int = 200):
    """`reachkit reproduce --quick ARGS --out OUT`."""
    return invoke("reproduce", "--quick", *args, "--out", str(out), columns=columns)


def lines_of(output: str, experiment_id: str) -> list[str]:
    return [line for line in output.splitlines() if line.startswith(f"{experiment_id} ")]


def test_reproduce_contains_an_experiment_that_raises(registry, tmp_path):
    registry.register(toy("toy-a", raises="run"))
    registry.register(toy("toy-b"))
    result = reproduce(tmp_path)
    assert result.exit_code == 1, result.output
    assert "raised" in lines_of(result.output, "toy-a")[0]
    assert "passed" in lines_of(result.output, "toy-b")[0]
    assert "raised (traceback in OUT/ID/error.txt) in: toy-a" in result.output
    assert (tmp_path / "toy-b" / "x.png").exists() and (tmp_path / "toy-a" / "error.txt").exists()
    summary = json.loads((tmp_path / "summary.json").read_text())
    listed = {e["id"]: e for group in summary["groups"] for e in group["experiments"]}
    assert listed["toy-a"]["status"] == "raised" and "ZeroDivisionError" in listed["toy-a"]["error"]
    assert listed["toy-b"]["status"] == "passed"
    page = (tmp_path / "report.html").read_text()
    assert "ZeroDivisionError: integer division or modulo by zero" in page


def test_reproduce_reuses_finished_runs_and_says_so(registry, tmp_path):
    registry.register(toy("toy-a"))
    registry.register(toy("toy-b"))
    first = reproduce(tmp_path)
    assert first.exit_code == 0, first.output
    assert "reused" not in first.output and "all invariants passed" in first.output
    again = reproduce(tmp_path)
    assert again.exit_code == 0, again.output
    assert "2 finished run(s) to reuse" in again.output and "nothing to run" in again.output
    for experiment_id in ("toy-a", "toy-b"):
        assert "reused  passed (finished " in lines_of(again.output, experiment_id)[0]
    assert "reused 2 of 2 finished run(s)" in again.output
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert [e["reused"] for e in summary["groups"][0]["experiments"]] == [True, True]
    _edit_checks(tmp_path / "toy-a")
    registry._REGISTRY["toy-b"] = toy("toy-b", label="changed")
    changed = reproduce(tmp_path)
    assert "reused" not in changed.output  # both run again
    rerun = reproduce(tmp_path, "--rerun")
    assert rerun.exit_code == 0 and "reused" not in rerun.output
    other_size = invoke("reproduce", "--out", str(tmp_path))
    assert other_size.exit_code == 0 and "reused" not in other_size.output


def test_an_interrupted_reproduce_resumes(registry, tmp_path):
    registry.register(toy("toy-a"))
    registry.register(toy("toy-b", raises="interrupt"))
    interrupted = reproduce(tmp_path)
    assert interrupted.exit_code == 130, interrupted.output
    assert "interrupted" in interrupted.output and "the same command resumes" in interrupted.output
    summary = json.loads((tmp_path / "summary.json").read_text())  # what finished
    assert [e["id"] for g in summary["groups"] for e in g["experiments"]] == ["toy-a"]
    registry._REGISTRY["toy-b"] = toy("toy-b")
    resumed = reproduce(tmp_path)
    assert resumed.exit_code == 0, resumed.output
    assert "reused" in lines_of(resumed.output, "toy-a")[0]
    assert "reused" not in lines_of(resumed.output, "toy-b")[0]


def test_reproduce_only_runs_the_matching_experiments(registry, tmp_path):
    for experiment_id in ("toy-a", "toy-b", "other"):
        registry.register(toy(experiment_id))
    result = reproduce(tmp_path, "--only", "toy-b", "--only", "oth*")
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_dir()) == ["other", "toy-b"]
    assert "reproducing 2 experiment(s) at size quick" in result.output
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["run"]["only"] == "toy-b,oth*"
    assert summary["run"]["command"].startswith("reachkit reproduce --quick --only toy-b --only")
    nothing = reproduce(tmp_path / "none", "--only", "toy-c")
    assert nothing.exit_code == 1 and "Traceback" not in nothing.output
    message = nothing.output.replace("\n", " ")
    assert "no experiment matches 'toy-c'; the experiments are: other, toy-a, toy-b" in message
    assert not (tmp_path / "none").exists()


@pytest.mark.parametrize("command", [["reproduce"], ["run", "toy"]])
def test_quick_and_full_are_exclusive(registry, tmp_path, command):
    registry.register(Toy())
    result = invoke(*command, "--quick", "--full", "--out", str(tmp_path))
    assert result.exit_code == 1 and "--quick and --full are exclusive" in result.output
    assert not (tmp_path / "toy").exists()


@dataclass(frozen=True)
class Growing(Toy):
    id: ClassVar[str] = "toy-growing"

    def work(self, size):
        return {"quick": 1.0, "default": 10.0, "full": 100.0}[size]


def test_full_says_up_front_how_long_and_what_grows(registry, tmp_path, monkeypatch):
    registry.register(Growing())
    registry.register(toy("toy-same"))
    estimates = []
    monkeypatch.setattr(
        cli, "expected_run_seconds", lambda ids, size: estimates.append((ids, size)) or (600, [])
    )
    result = invoke("reproduce", "--full", "--out", str(tmp_path))
    assert result.exit_code == 0, result.output
    assert estimates == [(["toy-growing", "toy-same"], "full")]
    head = result.output.splitlines()[:3]
    assert head[1] == "at a larger size than the default: toy-growing"
    assert head[2] == "expected about 10 min"
    assert read_provenance(tmp_path / "toy-same")["options"]["size"] == "full"
    monkeypatch.setattr(cli, "expected_run_seconds", lambda ids, size: (42.0, ["toy-same"]))
    quick = reproduce(tmp_path / "quick")
    assert "expected about 42 s (no reference time for toy-same)" in quick.output
    assert "larger size" not in quick.output


def test_an_estimate_that_cannot_be_made_does_not_stop_the_run(monkeypatch):
    def broken(ids, size):
        raise FileNotFoundError("no reference_timings.json")

    monkeypatch.setattr(cli, "expected_run_seconds", broken)
    assert cli._expectation(["a"], "full") == "expected time unknown (no reference_timings.json)"
    monkeypatch.setattr(cli, "expected_run_seconds", lambda ids, size: (0.0, list(ids)))
    message = cli._expectation(["a", "b"], "quick")
    assert message == "expected time unknown (no reference time for a, b)"


def test_the_terminal_output_fits_80_columns(registry, tmp_path):
    long_id = "tlp-fig5-telescopic-arm"  # longer than any id today
    registry.register(toy("demo-x", module="reachkit.experiments.demo.x"))
    registry.register(toy(long_id, module="reachkit.experiments.todorov_li_pan.x"))
    registry.register(
        toy("nf-fig4-table5", "reachkit.experiments.nori_frezza.x", seed_passes=False)
    )
    registry.register(toy("nf-bad", "reachkit.experiments.nori_frezza.y", invariant_passes=False))
    registry.register(toy("nf-raises", "reachkit.experiments.nori_frezza.z", raises="checks"))
    registry.register(toy("nf-plot", "reachkit.experiments.nori_frezza.w", plot_raises=True))
    first = reproduce(tmp_path, columns=80)
    again = reproduce(tmp_path, columns=80)  # reused lines are the longest
    for result in (first, again):
        assert result.exit_code == 1
        lines = result.output.splitlines()
        assert max(map(len, lines)) <= 80, max(lines, key=len)
        ids = ["demo-x", "nf-bad", "nf-fig4-table5", "nf-plot", "nf-raises", long_id]
        for experiment_id in ids:
            compact = lines_of(result.output, experiment_id)
            assert len(compact) == 1 and re.search(r"passed|FAILED|raised", compact[0])
            rows = [line for line in lines if line.startswith(f"│ {experiment_id} ")]
            assert len(rows) == 1 and re.search(r"passed|FAILED|raised", rows[0]), rows
            assert rows[0].endswith("│")
        order = [line.split()[0] for line in lines if line.split()[:1] in ([i] for i in ids)]
        assert order == ["demo-x", "nf-bad", "nf-fig4-table5", "nf-plot", "nf-raises", long_id]
    assert "reused  passed (finished" in lines_of(again.output, "demo-x")[0]


def test_progress_on_a_terminal(registry, tmp_path):
    registry.register(toy("toy-a"))
    registry.register(toy("toy-b", invariant_passes=False))
    console = Console(file=io.StringIO(), width=80, force_terminal=True)
    written = []
    outcomes = cli._run_all(["toy-a", "toy-b"], {}, tmp_path, "quick", console, written.append)
    assert [o.id for o in outcomes] == ["toy-a", "toy-b"] and len(written) == 2
    text = console.file.getvalue()
    assert "toy-a  inv 1/1" in text and "FAILED invariants" in text


def test_show_prints_the_full_tables_of_a_finished_run(registry, tmp_path):
    registry.register(toy("toy-a", seed_passes=False))
    registry.register(toy("toy-b", raises="checks"))
    reproduce(tmp_path)
    shown = invoke("show", "toy-a", "--out", str(tmp_path))
    assert shown.exit_code == 0, shown.output
    for text in ("toy table", "x [m]", "Invariants", "Seed checks", "sum of x", "printed value"):
        assert text in shown.output
    assert "seed claims NOT reproduced (1)" in shown.output and "size quick" in shown.output
    raised = invoke("show", "toy-b", "--out", str(tmp_path))
    assert raised.exit_code == 1 and "the toy's checks cannot decide" in raised.output
    assert "raised (traceback above)" in raised.output.replace("\n", " ")
    registry.register(toy("toy-c"))
    missing = invoke("show", "toy-c", "--out", str(tmp_path))
    assert missing.exit_code == 1 and "no finished run of toy-c" in missing.output
    unknown = invoke("show", "nope", "--out", str(tmp_path))
    assert unknown.exit_code == 1 and "known experiments: toy-a" in unknown.output
    assert "Traceback" not in missing.output + unknown.output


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


def test_chunks_without_a_folder_are_computed_in_memory(tmp_path, monkeypatch):
    # The short sizes of a resumable experiment: the same chunks, nothing written.
    monkeypatch.chdir(tmp_path)
    calls = []

    def counted(chunk):
        calls.append(len(chunk))
        return squares(chunk)

    items = np.arange(7.0)
    in_memory = run_chunks(items, counted, None, 3, config={"power": 2})
    assert calls == [3, 3, 1] and list(tmp_path.iterdir()) == []
    on_disk = run_chunks(items, squares, tmp_path / "run", 3, config={"power": 2})
    for key in on_disk:
        np.testing.assert_array_equal(in_memory[key], on_disk[key])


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
