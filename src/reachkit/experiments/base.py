"""Experiments: `run(config) -> result`, `checks(result) -> [Check]`, `plot(result, folder)`.

An experiment reproduces one figure or table of a seed (or demonstrates the
pipeline). Its result is a dict of NumPy arrays (scalars as 0-d arrays), written
as it is to ``arrays.npz``. Its checks are of two kinds:

- an *invariant* is what our implementation must satisfy (a reach ends on
  target, two formulas agree); invariants gate the exit code;
- a *seed* check puts the seed's printed number or statement beside what we
  measure, with a note on why they differ when they do; an unreproduced seed
  claim is reported, never hidden, and never gates the exit code.

A check measures one number and decides it by a comparison with its tolerance
(`COMPARISONS`); its `passed` is computed, never given. Experiments are
registered by id (`register`, `get`, `ids`), as models are by name in
`reachkit.plants`.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

#: The kinds of a check.
KINDS = ("invariant", "seed")

#: How a check decides: measured <= tolerance (a bound), measured >= tolerance,
#: |measured - expected| <= tolerance, and low <= measured <= high for a
#: tolerance (low, high).
COMPARISONS = ("<=", ">=", "==", "in range")

#: An experiment's result: named arrays (scalars as 0-d arrays), saved to arrays.npz.
Result = dict[str, np.ndarray]

#: A table for the terminal: column title -> one value per row.
Table = dict[str, np.ndarray]


def _number(value, what: str) -> float:
    """A real scalar (Python, NumPy or JAX; booleans and integers count) as a float.

    Raises TypeError for text, None, arrays of more than one element and complex numbers.
    """
    array = np.asarray(value) if not isinstance(value, str | bytes) else None
    if array is None or array.ndim != 0 or array.dtype.kind not in "biuf":
        raise TypeError(
            f"a check's {what} must be a real number, got {type(value).__name__} {value!r}"
        )
    return float(array)


def _defined(value: float, what: str) -> float:
    """`value`, which must not be NaN (infinite bounds are allowed)."""
    if math.isnan(value):
        raise ValueError(f"a check's {what} must not be NaN")
    return value


@dataclass(frozen=True)
class Check:
    """One claim of an experiment: a measured number decided by a comparison.

    name: a short label. kind: "invariant" or "seed". claim: what is required or
    claimed, with units (e.g. "largest |y(T) - target| < 1 mm", or the seed's
    printed statement). measured: the measured number, in the units of the name
    or claim (a count for a qualitative claim, e.g. the rollouts that stayed
    finite). comparison: one of `COMPARISONS`. tolerance: the bound ("<=",
    ">="), the allowed |measured - expected| ("=="), or the pair (low, high)
    ("in range"). expected: the value that "==" compares with; None for the
    other comparisons. note: for seed checks, why ours differs when it does; any
    remark otherwise (a readable account of what was measured). erratum: for a
    seed check that shows an error of the seed (a printed table, an equation, a
    caption), what the seed prints and what is right, in one sentence (the note
    then gives the derivation); empty otherwise. The report lists these checks as
    the seed's errata.

    `passed` is computed from measured, comparison, tolerance and expected; a
    NaN measurement never passes. Raises TypeError for a measured value, bound
    or expected value that is not a real number, ValueError for an unknown kind
    or comparison, a NaN bound, a negative "==" tolerance, a range with
    low > high, an expected value given without "==" (or missing with it), or an
    erratum on an invariant.
    """

    name: str
    kind: str
    claim: str
    measured: float
    comparison: str
    tolerance: float | tuple[float, float]
    expected: float | None = None
    note: str = ""
    erratum: str = ""
    passed: bool = field(init=False)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"check kind must be one of {KINDS}, got {self.kind!r}")
        if self.comparison not in COMPARISONS:
            raise ValueError(
                f"check comparison must be one of {COMPARISONS}, got {self.comparison!r}"
            )
        for name in ("name", "claim", "note", "erratum"):
            if not isinstance(getattr(self, name), str):
                raise TypeError(f"a check's {name} must be text, got {getattr(self, name)!r}")
        if self.erratum and self.kind != "seed":
            raise ValueError(
                f"only a seed check can show an erratum of the seed; {self.name!r} is an "
                f"{self.kind}"
            )
        set_field = object.__setattr__
        set_field(self, "measured", _number(self.measured, "measured value"))
        set_field(self, "tolerance", self._checked_tolerance())
        set_field(self, "expected", self._checked_expected())
        set_field(self, "passed", self._decide())

    def _checked_tolerance(self) -> float | tuple[float, float]:
        if self.comparison == "in range":
            bounds = self.tolerance
            if isinstance(bounds, str) or np.shape(bounds) != (2,):
                raise ValueError(
                    f"an 'in range' check needs a tolerance (low, high), got {bounds!r}"
                )
            low, high = (_defined(_number(b, "range bound"), "range bound") for b in bounds)
            if low > high:
                raise ValueError(f"an 'in range' check needs low <= high, got ({low}, {high})")
            return (low, high)
        tolerance = _defined(_number(self.tolerance, "tolerance"), "tolerance")
        if self.comparison == "==" and not tolerance >= 0:
            raise ValueError(f"an '==' check needs a tolerance >= 0, got {tolerance}")
        return tolerance

    def _checked_expected(self) -> float | None:
        if self.comparison != "==":
            if self.expected is not None:
                raise ValueError(
                    f"only an '==' check has an expected value; a {self.comparison!r} check "
                    f"got expected = {self.expected!r}"
                )
            return None
        if self.expected is None:
            raise ValueError("an '==' check needs the expected value it compares with")
        return _defined(_number(self.expected, "expected value"), "expected value")

    def _decide(self) -> bool:
        measured = self.measured
        if self.comparison == "<=":
            return measured <= self.tolerance
        if self.comparison == ">=":
            return measured >= self.tolerance
        if self.comparison == "==":
            return abs(measured - self.expected) <= self.tolerance
        low, high = self.tolerance
        return low <= measured <= high


def invariant(
    name: str,
    claim: str,
    measured: float,
    comparison: str,
    tolerance: float | tuple[float, float],
    *,
    expected: float | None = None,
    note: str = "",
) -> Check:
    """A check that our implementation must pass (it gates the exit code).

    E.g. ``invariant("endpoint error [mm]", "largest error < 1 mm", error, "<=", 1.0)``
    or ``invariant("finite states", claim, n_finite, "==", 0, expected=n_rollouts)``.
    """
    return Check(name, "invariant", claim, measured, comparison, tolerance, expected, note)


def seed(
    name: str,
    claim: str,
    measured: float,
    comparison: str,
    tolerance: float | tuple[float, float],
    *,
    expected: float | None = None,
    note: str = "",
    erratum: str = "",
) -> Check:
    """The seed's claim (`claim`, e.g. its printed value) beside our measurement.

    The comparison decides whether we reproduce it; `note` says why we do not
    when we do not. `erratum`: when the claim is an error of the seed, what the seed
    prints and what is right (see `Check`). Other arguments as `invariant`.
    """
    return Check(name, "seed", claim, measured, comparison, tolerance, expected, note, erratum)


def count_check(kind: str, name: str, claim: str, flags, *, note: str = "") -> Check:
    """A check that every one of `flags` (booleans, any shape) holds: it measures the
    count of True flags and compares it with their number ("==" within 0).

    For qualitative claims ("every rollout is finite", "each profile has one peak").
    """
    flags = np.asarray(flags, dtype=bool)
    return Check(name, kind, claim, int(flags.sum()), "==", 0, flags.size, note)


#: The sizes of a run: "quick" (a CI-sized smoke run), "default" (minutes on a
#: laptop) and "full" (the seeds' own sizes where they state one, else a larger
#: sample where a statistic gains resolution from it, else the default's).
SIZES = ("quick", "default", "full")


def by_size(size: str, *, quick, default, full):
    """The one of `quick`, `default` and `full` that a run of `size` uses (e.g. an
    experiment's sample counts). Raises ValueError for a size not in `SIZES`."""
    if size not in SIZES:
        raise ValueError(f"size must be one of {SIZES}, got {size!r}")
    return {"quick": quick, "default": default, "full": full}[size]


@dataclass(frozen=True)
class ExperimentConfig:
    """How to run an experiment.

    size: one of `SIZES`. An experiment whose seed states no size of its own and
        whose statistics gain nothing from a larger sample runs "full" as "default".
    out: the experiment's own output folder (``OUT/ID``); a long run keeps its
        resumable chunks below it (`chunks`, see `run_chunks`).

    Raises ValueError for an unknown size.
    """

    size: str = "default"
    out: Path = Path("results")

    def __post_init__(self):
        if self.size not in SIZES:
            raise ValueError(f"an experiment's size must be one of {SIZES}, got {self.size!r}")

    @property
    def quick(self) -> bool:
        """True for the CI-sized run."""
        return self.size == "quick"

    @property
    def full(self) -> bool:
        """True for the seeds' sizes."""
        return self.size == "full"

    @property
    def chunks(self) -> Path | None:
        """The folder of a resumable run's chunks (``out/chunks``) for the full size, None
        for the others (they compute in memory): the `folder` of `run_chunks`."""
        return self.out / "chunks" if self.full else None


class Experiment(abc.ABC):
    """One figure or table of a seed: run it, check it, plot it.

    Subclasses set the class attributes `id` (e.g. "demo-nf-circle"), `title`,
    `seed` (which seed and figure, or "none" for a demonstration) and
    `description` (what the experiment shows, in two or three sentences that cite
    the seed's section, equation and figure numbers: the report prints it above the
    figures), and are usually frozen dataclasses whose fields are the experiment's
    parameters.
    """

    id: ClassVar[str]
    title: ClassVar[str]
    seed: ClassVar[str]
    description: ClassVar[str]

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

    def work(self, size: str) -> float:
        """The experiment's amount of work at `size` (one of `SIZES`) in any unit that
        is proportional to its run time, e.g. trajectories times steps; a reference
        time of one size, scaled by the ratio of works, estimates another's (the
        up-front estimate of a full run). Every size does the same work by default.
        """
        return 1.0


_REGISTRY: dict[str, Experiment] = {}


def register(experiment: Experiment) -> Experiment:
    """Register an experiment under its id and return it.

    Raises TypeError for what is not an Experiment, ValueError for an id, title, seed
    or description that is not a non-empty string, or an id another experiment has.
    """
    if not isinstance(experiment, Experiment):
        raise TypeError(f"register needs an Experiment, got {type(experiment).__name__}")
    for attribute in ("id", "title", "seed", "description"):
        value = getattr(experiment, attribute, None)
        if not (isinstance(value, str) and value.strip()):
            raise ValueError(
                f"{type(experiment).__name__} must set the class attribute {attribute!r} "
                f"to a non-empty string, got {value!r}"
            )
    known = _REGISTRY.get(experiment.id)
    if known is not None and known is not experiment:
        raise ValueError(f"an experiment with id {experiment.id!r} is already registered")
    _REGISTRY[experiment.id] = experiment
    return experiment


#: The group of an experiment defined outside reachkit's seed sub-packages.
OTHER_GROUP = "other"


def group(experiment: Experiment) -> str:
    """The seed sub-package that defines `experiment` ("demo", "nori_frezza", ...), or
    `OTHER_GROUP` for an experiment defined elsewhere (e.g. a user's or a test's)."""
    parts = type(experiment).__module__.split(".")
    if len(parts) >= 4 and parts[:2] == ["reachkit", "experiments"]:
        return parts[2]
    return OTHER_GROUP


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
