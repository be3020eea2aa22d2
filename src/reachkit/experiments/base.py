"""Experiments: `run(config) -> result`, `checks(result) -> [Check]`, `plot(result, folder)`.

An experiment reproduces one figure or table of a seed (or demonstrates the
pipeline). Its result is a dict of NumPy arrays (scalars as 0-d arrays), written
as it is to ``arrays.npz``. Its checks are of two kinds:

- an *invariant* is what our implementation must satisfy (a reach ends on
  target, two formulas agree); invariants gate the exit code;
- a *seed* check puts the seed's printed number or statement beside what we
  measure, with a note on why they differ when they do; an unreproduced seed
  claim is reported, never hidden, and never gates the exit code.

Experiments are registered by id (`register`, `get`, `ids`), as models are by
name in `reachkit.plants`.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

#: The kinds of a check.
KINDS = ("invariant", "seed")

#: An experiment's result: named arrays (scalars as 0-d arrays), saved to arrays.npz.
Result = dict[str, np.ndarray]

#: A table for the terminal: column title -> one value per row.
Table = dict[str, np.ndarray]


@dataclass(frozen=True)
class Check:
    """One claim of an experiment beside what was measured.

    name: a short label. kind: "invariant" or "seed". claim: what is required or
    claimed, with units (e.g. "endpoint error < 1 mm", or the seed's printed
    value). measured: the measured value (a number or a short text). tolerance:
    the bound or allowed difference, in the units of `measured` (None when the
    claim is qualitative). passed: whether the claim holds. note: for seed
    checks, why ours differs when it does; any remark otherwise.
    """

    name: str
    kind: str
    claim: str
    measured: float | str
    tolerance: float | str | None
    passed: bool
    note: str = ""

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"check kind must be one of {KINDS}, got {self.kind!r}")


def _plain(value: float | str | None) -> float | str | None:
    """A NumPy or JAX scalar as a Python float; text and None unchanged."""
    return value if value is None or isinstance(value, str) else float(value)


def invariant(
    name: str,
    claim: str,
    measured: float | str,
    tolerance: float | str | None,
    passed: bool,
    note: str = "",
) -> Check:
    """A check that our implementation must pass (it gates the exit code)."""
    return Check(name, "invariant", claim, _plain(measured), _plain(tolerance), bool(passed), note)


def seed(
    name: str,
    claim: str,
    measured: float | str,
    tolerance: float | str | None,
    passed: bool,
    note: str = "",
) -> Check:
    """The seed's claim (`claim`, e.g. its printed value) beside our measurement.

    `passed` says whether we reproduce it within `tolerance`; `note` says why we
    do not when we do not.
    """
    return Check(name, "seed", claim, _plain(measured), _plain(tolerance), bool(passed), note)


@dataclass(frozen=True)
class ExperimentConfig:
    """How to run an experiment.

    quick: a CI-sized run (fewer trajectories or steps) instead of the default.
    out: the experiment's own output folder (``OUT/ID``); a long run keeps its
        resumable chunks below it (see `run_chunks`).
    """

    quick: bool = False
    out: Path = Path("results")


class Experiment(abc.ABC):
    """One figure or table of a seed: run it, check it, plot it.

    Subclasses set the class attributes `id` (e.g. "demo-nf-circle"), `title`
    and `seed` (which seed and figure, or "none" for a demonstration), and are
    usually frozen dataclasses whose fields are the experiment's parameters.
    """

    id: ClassVar[str]
    title: ClassVar[str]
    seed: ClassVar[str]

    @abc.abstractmethod
    def run(self, config: ExperimentConfig) -> Result:
        """Compute the result: named NumPy arrays (scalars as 0-d arrays)."""

    @abc.abstractmethod
    def checks(self, result: Result) -> list[Check]:
        """The invariants and seed checks of a result."""

    @abc.abstractmethod
    def plot(self, result: Result, folder: Path) -> list[Path]:
        """Write the figures (PNG) of a result into `folder`; return their paths."""

    def tables(self, result: Result) -> dict[str, Table]:
        """Named tables of a result to print beside the checks (none by default)."""
        return {}


_REGISTRY: dict[str, Experiment] = {}


def register(experiment: Experiment) -> Experiment:
    """Register an experiment under its id and return it.

    Raises ValueError if another experiment already has that id.
    """
    if not isinstance(experiment, Experiment):
        raise TypeError(f"register needs an Experiment, got {type(experiment).__name__}")
    known = _REGISTRY.get(experiment.id)
    if known is not None and known is not experiment:
        raise ValueError(f"an experiment with id {experiment.id!r} is already registered")
    _REGISTRY[experiment.id] = experiment
    return experiment


def ids() -> list[str]:
    """The ids of the registered experiments, sorted."""
    return sorted(_REGISTRY)


def get(experiment_id: str) -> Experiment:
    """The registered experiment with this id.

    Raises ValueError for an unknown id, listing the known ones.
    """
    if experiment_id not in _REGISTRY:
        raise ValueError(
            f"unknown experiment {experiment_id!r}; known experiments: {', '.join(ids())}"
        )
    return _REGISTRY[experiment_id]
