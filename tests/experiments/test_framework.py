"""Experiment framework: checks, registry, run_experiment outputs, exit codes, chunked runs."""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from matplotlib.figure import Figure
from rich.console import Console
from typer.testing import CliRunner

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
from reachkit.report import FIELDS, read_checks, run_experiment, write_checks


@dataclass(frozen=True)
class Toy(Experiment):
    """A tiny experiment whose invariant and seed check pass or fail on demand."""

    id: ClassVar[str] = "toy"
    title: ClassVar[str] = "a toy experiment"
    seed: ClassVar[str] = "none (test)"

    invariant_passes: bool = True
    seed_passes: bool = True

    def run(self, config: ExperimentConfig) -> dict[str, np.ndarray]:
        return {"x": np.arange(3.0), "scale": np.asarray(2.0), "out": np.asarray(str(config.out))}

    def checks(self, result):
        return [
            invariant("sum of x", "sum(x) = 3", result["x"].sum(), 1e-12, self.invariant_passes),
            seed(
                "printed value",
                "the seed prints 6.0",
                3.0,
                0.1,
                self.seed_passes,
                note="the seed's table prints twice the value",
            ),
        ]

    def plot(self, result, folder: Path) -> list[Path]:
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


def test_check_helpers_make_plain_values():
    check = invariant("error", "error < 1 mm", np.float64(0.5), np.float32(1.0), np.bool_(True))
    assert check == Check("error", "invariant", "error < 1 mm", 0.5, 1.0, True, "")
    assert type(check.measured) is float and type(check.passed) is bool
    assert seed("s", "printed 2", "qualitative", None, False, note="n").kind == "seed"


def test_check_rejects_unknown_kind():
    with pytest.raises(ValueError, match="invariant"):
        Check("x", "claim", "c", 1.0, None, True)


def test_checks_json_round_trip_with_non_finite_values(tmp_path):
    checks = [
        invariant("nan", "finite", float("nan"), None, False),
        seed("inf", "bounded", float("inf"), 1.0, False, note="diverges"),
        invariant("text", "qualitative", "3/3 finite", "all", True),
    ]
    path = write_checks(checks, tmp_path / "checks.json")
    records = json.loads(path.read_text())  # strict JSON: no NaN literal
    assert [list(r) for r in records] == [list(FIELDS)] * 3
    assert records[0]["measured"] == "nan" and records[1]["measured"] == "inf"
    assert read_checks(path)[2] == checks[2]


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


def test_the_demo_is_registered():
    assert "demo-nf-circle" in experiments.ids()


# ---------------------------------------------------------- run_experiment


def test_run_experiment_writes_figures_arrays_and_checks(registry, tmp_path):
    registry.register(Toy())
    console = recording_console()
    outcome = run_experiment("toy", tmp_path, quick=True, console=console)
    folder = tmp_path / "toy"
    assert outcome.folder == folder and outcome.passed
    assert outcome.figures == [folder / "x.png"] and (folder / "x.png").stat().st_size > 0
    with np.load(folder / "arrays.npz") as arrays:
        np.testing.assert_array_equal(arrays["x"], [0.0, 1.0, 2.0])
        assert str(arrays["out"]) == str(folder)  # the config's out is the experiment's folder
    records = json.loads((folder / "checks.json").read_text())
    assert [set(r) for r in records] == [set(FIELDS)] * 2
    assert records[0] == {
        "name": "sum of x",
        "kind": "invariant",
        "claim": "sum(x) = 3",
        "measured": 3.0,
        "tolerance": 1e-12,
        "passed": True,
        "note": "",
    }
    text = console.file.getvalue()
    assert "toy table" in text and "x [m]" in text  # brackets are not eaten as markup
    assert "NOT reproduced" not in text and "FAILED" not in text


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
