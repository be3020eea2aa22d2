"""Run a registered experiment: write its figures, arrays and checks, print its tables."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from .. import experiments
from ..experiments.base import Check, ExperimentConfig
from .checks import print_checks, print_table, write_checks


@dataclass(frozen=True)
class ExperimentOutcome:
    """What a run of one experiment produced.

    folder: ``OUT/ID``, holding `figures` (PNG), `arrays` (``arrays.npz``) and
    ``checks.json``. seconds: wall-clock time of the run.
    """

    id: str
    title: str
    folder: Path
    checks: list[Check]
    figures: list[Path]
    arrays: Path
    seconds: float

    @property
    def failed_invariants(self) -> list[Check]:
        return [c for c in self.checks if c.kind == "invariant" and not c.passed]

    @property
    def unreproduced(self) -> list[Check]:
        """The seed checks whose claim we do not reproduce."""
        return [c for c in self.checks if c.kind == "seed" and not c.passed]

    @property
    def passed(self) -> bool:
        """True when every invariant passed (seed checks do not gate)."""
        return not self.failed_invariants


def run_experiment(
    experiment_id: str, out_dir: Path, quick: bool = False, console: Console | None = None
) -> ExperimentOutcome:
    """Run the registered experiment `experiment_id` and write its outputs to ``out_dir/ID/``.

    Writes the figures (PNG), ``arrays.npz`` (the result's arrays) and
    ``checks.json`` (a list of records with the keys `FIELDS`), and prints the
    experiment's tables and checks on `console` (a new one when None).

    Raises ValueError for an unknown id, listing the known ones.
    """
    experiment = experiments.get(experiment_id)
    console = Console() if console is None else console
    folder = Path(out_dir) / experiment.id
    folder.mkdir(parents=True, exist_ok=True)
    begin = time.perf_counter()
    result = experiment.run(ExperimentConfig(quick=quick, out=folder))
    arrays = folder / "arrays.npz"
    np.savez(arrays, **{k: np.asarray(v) for k, v in result.items()})
    figures = experiment.plot(result, folder)
    checks = experiment.checks(result)
    write_checks(checks, folder / "checks.json")
    seconds = time.perf_counter() - begin
    console.rule(f"[bold]{escape(experiment.id)}[/]: {escape(experiment.title)}")
    console.print(f"seed: {escape(experiment.seed)}")
    for title, columns in experiment.tables(result).items():
        print_table(columns, title, console)
    print_checks(checks, console)
    console.print(f"outputs in {escape(str(folder))} ({seconds:.1f} s)")
    return ExperimentOutcome(
        experiment.id, experiment.title, folder, checks, figures, arrays, seconds
    )


def summary_table(outcomes: list[ExperimentOutcome]) -> Table:
    """One row per experiment: invariants passed, seed claims reproduced, time, folder."""
    table = Table(title="Summary", title_justify="left")
    for column in ("experiment", "invariants", "seed claims reproduced", "time [s]", "outputs"):
        table.add_column(escape(column))
    for outcome in outcomes:
        invariants = [c for c in outcome.checks if c.kind == "invariant"]
        seeds = [c for c in outcome.checks if c.kind == "seed"]
        ok = len(invariants) - len(outcome.failed_invariants)
        reproduced = len(seeds) - len(outcome.unreproduced)
        table.add_row(
            escape(outcome.id),
            f"[{'green' if outcome.passed else 'bold red'}]{ok}/{len(invariants)}[/]",
            f"[{'bold red' if outcome.unreproduced else 'green'}]{reproduced}/{len(seeds)}[/]",
            f"{outcome.seconds:.1f}",
            escape(str(outcome.folder)),
        )
    return table
