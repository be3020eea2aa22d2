"""reachkit.report.timings: the run-time estimate (reference default time x work ratio),
its regeneration from a finished run's provenance, and the work and sample counts of
every registered experiment that the estimate relies on."""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import ClassVar

import numpy as np
import pytest

from reachkit import experiments
from reachkit.experiments import SIZES, Experiment, ExperimentConfig
from reachkit.experiments import base as experiments_base
from reachkit.report.provenance import provenance, write_provenance
from reachkit.report.timings import (
    Timings,
    expected_run_seconds,
    expected_seconds,
    main,
    read_timings,
    timings_from_results,
    write_timings,
)

#: The issue's budget for the default run of every registered experiment [s].
DEFAULT_RUN_BUDGET = 600.0
#: Experiments whose default run is known to break the budget: the default-run seconds
#: measured (`reachkit run ID` at commit c16b0f6, on the 2-core machine; not yet in the
#: shipped reference, which is one run of one commit) and why. The others must fit the
#: budget on their own; `test_the_default_run_of_every_experiment_fits_the_budget`
#: fails (strict xfail) as soon as all of them fit together.
OVER_BUDGET = {
    "tlp-fig6": (
        258.0,
        "issue 12, in progress: three iLQG problems compiled and 16 hierarchical solves of "
        "20 iterations",
    ),
}


@dataclass(frozen=True)
class Toy(Experiment):
    """An experiment that does nothing, with a given work per size."""

    id: ClassVar[str] = "toy-growing"
    title: ClassVar[str] = "a toy whose work grows with the size"
    seed: ClassVar[str] = "none (test)"
    description: ClassVar[str] = "A toy with a known work per size."

    works: tuple[float, float, float] = (1.0, 4.0, 40.0)  # quick, default, full

    def run(self, config):
        return {}

    def checks(self, result):
        return []

    def plot(self, result, folder):
        return []

    def work(self, size):
        return self.works[SIZES.index(size)]


class Flat(Toy):
    id: ClassVar[str] = "toy-flat"

    def work(self, size):
        return Experiment.work(self, size)  # the base class's: 1 for every size


class Unmeasured(Flat):
    id: ClassVar[str] = "toy-unmeasured"


class Idle(Toy):
    id: ClassVar[str] = "toy-idle"


ENVIRONMENT = {
    "reachkit": "0.0.test",
    "git": {"commit": "0" * 40, "dirty": False},
    "platform": {"platform": "Linux-test", "machine": "x86_64", "processors": 2},
}


@pytest.fixture
def toys(monkeypatch):
    """A registry holding only the toys (the global one is restored after)."""
    monkeypatch.setattr(experiments_base, "_REGISTRY", {})
    for toy in (Toy(), Flat(), Unmeasured(), Idle(works=(0.0, 1.0, 1.0))):
        experiments.register(toy)


@pytest.fixture
def reference(tmp_path):
    """Synthetic timings written to a file and read back."""
    timings = Timings({"toy-growing": 10.0, "toy-flat": 3.0, "toy-idle": 5}, ENVIRONMENT, "t0")
    return read_timings(write_timings(timings, tmp_path / "timings.json"))


# ------------------------------------------------------------------ the estimate


def test_the_estimate_scales_the_default_time_by_the_work_ratio(toys, reference):
    expected = {"quick": 10.0 * 1 / 4, "default": 10.0, "full": 10.0 * 40 / 4}
    for size, seconds in expected.items():
        assert expected_seconds("toy-growing", size, timings=reference) == pytest.approx(
            seconds, rel=1e-15
        )
        assert expected_seconds("toy-flat", size, timings=reference) == 3.0
    assert expected_seconds("toy-unmeasured", "full", timings=reference) is None


def test_the_run_estimate_sums_the_measured_and_lists_the_others(toys, reference):
    ids = ["toy-growing", "toy-unmeasured", "toy-flat"]
    total, missing = expected_run_seconds(ids, "full", timings=reference)
    assert total == pytest.approx(100.0 + 3.0, rel=1e-15)
    assert missing == ["toy-unmeasured"]
    assert expected_run_seconds([], "full", timings=reference) == (0.0, [])


def test_the_estimate_refuses_unknown_sizes_ids_and_non_positive_work(toys, reference):
    with pytest.raises(ValueError, match="size must be one of"):
        expected_seconds("toy-growing", "huge", timings=reference)
    with pytest.raises(ValueError, match="unknown experiment 'nope'"):
        expected_run_seconds(["toy-flat", "nope"], "full", timings=reference)
    with pytest.raises(ValueError, match=r"toy-idle.work\('quick'\) must be a positive"):
        expected_seconds("toy-idle", "quick", timings=reference)


@pytest.mark.parametrize(
    ("seconds", "error"),
    [(0.0, ValueError), (-1.0, ValueError), (float("nan"), ValueError), ("3", TypeError)],
)
def test_timings_refuse_what_is_not_a_positive_number_of_seconds(seconds, error):
    with pytest.raises(error, match="timing of 'x'"):
        Timings({"x": seconds}, ENVIRONMENT, "t0")


def test_a_file_without_the_timings_keys_is_refused(tmp_path):
    path = tmp_path / "other.json"
    path.write_text(json.dumps({"seconds": {}}))
    with pytest.raises(ValueError, match=r"not a timings file: no \['environment'"):
        read_timings(path)


# ------------------------------------------------------------------ regeneration


def _write_run(out, experiment, size, seconds, **changes):
    """A provenance.json as the runner writes it, with `changes` to its record."""
    started = datetime(2026, 1, 2, 3, 4, 5, tzinfo=UTC)
    record = provenance(experiment, size=size, started=started, seconds=seconds)
    record.update(changes)
    folder = out / experiment.id
    folder.mkdir(parents=True)
    write_provenance(record, folder)
    return record


def test_regeneration_reads_the_default_runs_of_a_results_folder(toys, tmp_path, capsys):
    out = tmp_path / "results"
    record = _write_run(out, Toy(), "default", 12.5)
    _write_run(out, Flat(), "quick", 1.0)
    _write_run(out, Unmeasured(), "default", 2.0, error="RuntimeError: boom", complete=False)
    # A record from before sizes existed: options.quick instead of options.size.
    _write_run(out, Idle(), "default", 7.0, options={"quick": False, "parameters": {}})
    target = tmp_path / "reference.json"
    assert main([str(out), "--output", str(target)]) == 0
    written = read_timings(target)
    assert written.seconds == {"toy-growing": 12.5, "toy-idle": 7.0}
    assert written.measured_utc == record["started_utc"]
    assert written.environment["git"] == record["git"]
    assert written.environment["platform"] == record["platform"]
    assert json.loads(target.read_text())["size"] == "default"
    printed = capsys.readouterr().out
    assert "toy-flat" in printed and "skipped: size 'quick'" in printed
    assert "toy-unmeasured" in printed and "did not complete" in printed


def test_regeneration_refuses_runs_of_different_commits(toys, tmp_path):
    out = tmp_path / "results"
    _write_run(out, Toy(), "default", 1.0)
    _write_run(out, Flat(), "default", 1.0, git={"commit": "1" * 40, "dirty": True})
    with pytest.raises(ValueError, match=r"differ in \['git'\]"):
        timings_from_results(out)


def test_regeneration_refuses_a_folder_without_a_default_run(toys, tmp_path, capsys):
    out = tmp_path / "results"
    _write_run(out, Toy(), "quick", 1.0)
    with pytest.raises(SystemExit) as exited:
        main([str(out), "--output", str(tmp_path / "never.json")])
    assert exited.value.code == 1
    assert "no complete default-size run" in capsys.readouterr().err
    assert not (tmp_path / "never.json").exists()


# ------------------------------------------------------------------ the shipped reference


def test_the_shipped_reference_covers_every_experiment_within_the_budget():
    reference = read_timings()
    assert reference.environment["platform"]["processors"] >= 1
    within = [i for i in experiments.ids() if i not in OVER_BUDGET]
    total, missing = expected_run_seconds(within, "default", timings=reference)
    assert not missing, (
        f"no reference timing for {missing}: regenerate it from a default run "
        "(`python -m reachkit.report.timings RESULTS_DIR`, see reachkit.report.timings)"
    )
    assert total < DEFAULT_RUN_BUDGET


@pytest.mark.xfail(
    strict=True, reason="OVER_BUDGET: " + "; ".join(why for _, why in OVER_BUDGET.values())
)
def test_the_default_run_of_every_experiment_fits_the_budget():
    reference = read_timings()
    known = [i for i in experiments.ids() if i not in OVER_BUDGET]
    total, _ = expected_run_seconds(known, "default", timings=reference)
    over = sum(seconds for seconds, _ in OVER_BUDGET.values())
    assert total + over < DEFAULT_RUN_BUDGET


# ------------------------------------------------------------------ every experiment


@pytest.mark.parametrize("experiment_id", experiments.ids())
def test_work_is_positive_and_grows_with_the_size(experiment_id):
    experiment = experiments.get(experiment_id)
    works = [experiment.work(size) for size in SIZES]
    assert all(np.isfinite(w) and w > 0 for w in works), works
    assert works == sorted(works), f"work by size {dict(zip(SIZES, works, strict=True))}"


@pytest.mark.parametrize(
    "experiment_id", [i for i in experiments.ids() if hasattr(experiments.get(i), "counts")]
)
def test_sample_counts_are_positive_and_full_is_at_least_the_default(experiment_id):
    experiment = experiments.get(experiment_id)
    counts = {size: experiment.counts(size) for size in SIZES}
    for name in counts["default"]:
        by_size = [counts[size][name] for size in SIZES]
        assert all(isinstance(n, int) and n >= 1 for n in by_size), (name, by_size)
        assert by_size == sorted(by_size), f"{name} by size {by_size}"
    with pytest.raises(ValueError, match="size must be one of"):
        experiment.counts("huge")


def test_only_the_full_size_keeps_resumable_chunks(tmp_path):
    assert ExperimentConfig(size="full", out=tmp_path).chunks == tmp_path / "chunks"
    assert ExperimentConfig(size="default", out=tmp_path).chunks is None
    assert ExperimentConfig(size="quick", out=tmp_path).chunks is None
