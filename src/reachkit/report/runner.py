"""Run a registered experiment: write its arrays, checks, provenance and figures, print
its tables."""

from __future__ import annotations

import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from .. import experiments
from ..experiments.base import Check, ExperimentConfig
from .checks import print_checks, print_table, write_checks
from .provenance import provenance, write_provenance


@dataclass(frozen=True)
class ExperimentOutcome:
    """What a run of one experiment produced.

    folder: ``OUT/ID``, holding `figures` (PNG), `arrays` (``arrays.npz``),
    ``checks.json`` and `provenance` (``provenance.json``). seconds: wall-clock
    time of the run, figures included. plot_error: the exception that plotting
    raised, as "Type: message" (None when the figures were written).
    """

    id: str
    title: str
    folder: Path
    checks: list[Check]
    figures: list[Path]
    arrays: Path
    provenance: Path
    seconds: float
    plot_error: str | None = None

    @property
    def failed_invariants(self) -> list[Check]:
        return [c for c in self.checks if c.kind == "invariant" and not c.passed]

    @property
    def unreproduced(self) -> list[Check]:
        """The seed checks whose claim we do not reproduce."""
        return [c for c in self.checks if c.kind == "seed" and not c.passed]

    @property
    def passed(self) -> bool:
        """True when every invariant passed and the figures were written (seed checks
        do not gate)."""
        return not self.failed_invariants and self.plot_error is None


def run_experiment(
    experiment_id: str, out_dir: Path, quick: bool = False, console: Console | None = None
) -> ExperimentOutcome:
    """Run the registered experiment `experiment_id` and write its outputs to ``out_dir/ID/``.

    In this order: ``arrays.npz`` (the result's arrays), ``checks.json`` (a list of
    records with the keys `FIELDS`), ``provenance.json`` (`provenance`; its wall
    time covers the run and the checks), then the figures (PNG). An exception
    while plotting is caught: it is printed, recorded in the outcome's
    `plot_error` and fails the outcome, and the files before it stay on disk.
    Prints the experiment's tables and checks on `console` (a new one when None).

    Raises ValueError for an unknown id, listing the known ones.
    """
    experiment = experiments.get(experiment_id)
    console = Console() if console is None else console
    folder = Path(out_dir) / experiment.id
    folder.mkdir(parents=True, exist_ok=True)
    started = datetime.now(UTC)
    begin = time.perf_counter()
    result = experiment.run(ExperimentConfig(quick=quick, out=folder))
    arrays = folder / "arrays.npz"
    np.savez(arrays, **{k: np.asarray(v) for k, v in result.items()})
    checks = experiment.checks(result)
    write_checks(checks, folder / "checks.json")
    record = provenance(
        experiment, quick=quick, started=started, seconds=time.perf_counter() - begin
    )
    provenance_path = write_provenance(record, folder)
    figures, plot_error = _plot(experiment, result, folder)
    seconds = time.perf_counter() - begin
    console.rule(f"[bold]{escape(experiment.id)}[/]: {escape(experiment.title)}")
    console.print(f"seed: {escape(experiment.seed)}")
    for title, columns in experiment.tables(result).items():
        print_table(columns, title, console)
    print_checks(checks, console)
    if plot_error is not None:
        console.print(f"[bold red]plotting FAILED[/]: {escape(plot_error)}")
    console.print(f"outputs in {escape(str(folder))} ({seconds:.1f} s)")
    return ExperimentOutcome(
        experiment.id,
        experiment.title,
        folder,
        checks,
        figures,
        arrays,
        provenance_path,
        seconds,
        plot_error,
    )


def _plot(experiment, result, folder: Path) -> tuple[list[Path], str | None]:
    """The experiment's figures, or no figures and the exception that plotting raised."""
    try:
        return experiment.plot(result, folder), None
    except Exception as error:  # a figure's failure must not lose the checks
        return [], f"{type(error).__name__}: {error}"


def summary_table(outcomes: list[ExperimentOutcome]) -> Table:
    """One row per experiment: invariants passed, seed claims reproduced, figures written
    (or FAILED), time, folder."""
    table = Table(title="Summary", title_justify="left")
    columns = ("experiment", "invariants", "seed claims reproduced", "figures", "time [s]")
    for column in (*columns, "outputs"):
        table.add_column(escape(column))
    for outcome in outcomes:
        invariants = [c for c in outcome.checks if c.kind == "invariant"]
        seeds = [c for c in outcome.checks if c.kind == "seed"]
        ok = len(invariants) - len(outcome.failed_invariants)
        reproduced = len(seeds) - len(outcome.unreproduced)
        table.add_row(
            escape(outcome.id),
            f"[{'bold red' if outcome.failed_invariants else 'green'}]{ok}/{len(invariants)}[/]",
            f"[{'bold red' if outcome.unreproduced else 'green'}]{reproduced}/{len(seeds)}[/]",
            "[bold red]FAILED[/]" if outcome.plot_error else f"[green]{len(outcome.figures)}[/]",
            f"{outcome.seconds:.1f}",
            escape(str(outcome.folder)),
        )
    return table
