"""Run registered experiments, read finished runs back, and show them on the terminal.

`run_experiment` runs one experiment into ``OUT/ID/`` and contains its failures;
`load_outcome` reads back a finished run of the same size, parameters and source
(what `reachkit reproduce` reuses); `read_outcome` reads back any finished run
(what `reachkit show` prints). `select_ids` picks experiments by glob in the
report's order; `compact_line` and `summary_table` are the terminal's view of
outcomes, readable at 80 columns (the full check tables go to the report).
"""

from __future__ import annotations

import fnmatch
import itertools
import json
import os
import time
import traceback
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from .. import __version__, experiments
from ..experiments.base import Check, Experiment, ExperimentConfig, Result
from .checks import check_record, print_checks, print_table, read_checks, write_checks
from .provenance import (
    PROVENANCE_FILE,
    git_state,
    json_ready,
    parameters,
    provenance,
    read_provenance,
    source_digest,
    write_provenance,
)

#: The files of an experiment's folder ``OUT/ID/`` besides its figures and provenance.
ARRAYS_FILE = "arrays.npz"
CHECKS_FILE = "checks.json"
ERROR_FILE = "error.txt"
#: The innermost frames a traceback summary keeps.
TRACEBACK_FRAMES = 4


@dataclass(frozen=True)
class ExperimentOutcome:
    """What a run of one experiment produced (or what a finished run left on disk).

    id, title, seed, description: the experiment's (`Experiment` class attributes).
    group: the seed sub-package that holds it ("demo", "nori_frezza", ...; see
    `reachkit.experiments.SEED_PACKAGES`). size: the run's size ("quick", "default"
    or "full"). folder: ``OUT/ID``, holding `figures` (PNG), `arrays`
    (``arrays.npz``), ``checks.json`` and `provenance` (``provenance.json``).
    seconds: wall-clock time of the run, figures included. plot_error: the exception
    that plotting raised, as "Type: message" (None when the figures were written).
    error: when the experiment's run or checks raised, the traceback's summary
    (the last frames and the exception; None otherwise): the outcome then has no
    checks and no figures. reused: True when the outcome was read back from a
    finished run of the same experiment and options instead of being run again.
    """

    id: str
    title: str
    seed: str
    description: str
    group: str
    size: str
    folder: Path
    checks: list[Check]
    figures: list[Path]
    arrays: Path
    provenance: Path
    seconds: float
    plot_error: str | None = None
    error: str | None = None
    reused: bool = False

    @property
    def invariants(self) -> list[Check]:
        return [c for c in self.checks if c.kind == "invariant"]

    @property
    def seed_checks(self) -> list[Check]:
        return [c for c in self.checks if c.kind == "seed"]

    @property
    def failed_invariants(self) -> list[Check]:
        return [c for c in self.invariants if not c.passed]

    @property
    def unreproduced(self) -> list[Check]:
        """The seed checks whose claim we do not reproduce (errata included)."""
        return [c for c in self.seed_checks if not c.passed]

    @property
    def errata(self) -> list[Check]:
        """The seed checks that show an error of the seed (`Check.erratum`)."""
        return [c for c in self.seed_checks if c.erratum]

    @property
    def passed(self) -> bool:
        """True when the experiment ran, every invariant passed and the figures were
        written (seed checks do not gate)."""
        return self.error is None and not self.failed_invariants and self.plot_error is None


def traceback_summary(error: BaseException, frames: int = TRACEBACK_FRAMES) -> str:
    """The last `frames` frames of `error`'s traceback and its exception line(s), as
    Python prints them."""
    summary = traceback.TracebackException.from_exception(error)
    kept = traceback.StackSummary.from_list(summary.stack[-frames:])
    header = f"Traceback (most recent call last; the last {len(kept)} frames):\n"
    return "".join([header, *kept.format(), *summary.format_exception_only()])


def _as_result(result) -> Result:
    """An experiment's result as plain NumPy arrays (what arrays.npz holds)."""
    if not isinstance(result, Mapping):
        raise TypeError(
            f"an experiment's run must return a dict of arrays, got {type(result).__name__}"
        )
    return {str(k): np.asarray(v) for k, v in result.items()}


def run_experiment(
    experiment_id: str,
    out_dir: Path,
    size: str = "default",
    console: Console | None = None,
    reuse: bool = False,
) -> ExperimentOutcome:
    """Run the registered experiment `experiment_id` at `size` and write ``out_dir/ID/``.

    In this order: ``arrays.npz`` (the result's arrays), ``checks.json`` (a list of
    records with the keys `FIELDS`), the figures (PNG), and ``provenance.json`` last
    (`provenance`: the figures' names, the plot error, "complete"), so a folder whose
    provenance is complete holds a finished run; the files of an earlier run are
    removed first. Failures are contained: an exception in the experiment's run or
    checks (not KeyboardInterrupt or SystemExit) is summarised (`traceback_summary`)
    into the outcome's `error` and ``error.txt``, and the outcome fails; an exception
    while plotting is recorded in `plot_error` and fails the outcome, the checks
    stay. With `reuse`, a finished run of the same size, parameters and source
    (`load_outcome`) is returned instead of running again. `console`: where to print
    the experiment's tables and checks; None prints nothing.

    Raises ValueError for an unknown id (listing the known ones) or size.
    """
    experiment = experiments.get(experiment_id)
    folder = Path(out_dir) / experiment.id
    config = ExperimentConfig(size=size, out=folder)
    finished = load_outcome(experiment.id, out_dir, size) if reuse else None
    if finished is not None:
        if console is not None:
            print_outcome(experiment, finished, read_arrays(folder), console)
        return finished
    folder.mkdir(parents=True, exist_ok=True)
    for stale in (ARRAYS_FILE, CHECKS_FILE, ERROR_FILE, PROVENANCE_FILE):
        (folder / stale).unlink(missing_ok=True)
    started = datetime.now(UTC)
    begin = time.perf_counter()
    result, checks, figures, plot_error, error = None, [], [], None, None
    try:
        result = _as_result(experiment.run(config))
        np.savez(folder / ARRAYS_FILE, **result)
        checks = experiment.checks(result)
        write_checks(checks, folder / CHECKS_FILE)
    except Exception as raised:  # contained: the other experiments still run
        result, checks, error = None, [], traceback_summary(raised)
        (folder / ERROR_FILE).write_text(error)
    else:
        figures, plot_error = _plot(experiment, result, folder)
    seconds = time.perf_counter() - begin
    names = [os.path.relpath(path, folder) for path in figures]
    record = provenance(
        experiment,
        size=size,
        started=started,
        seconds=seconds,
        figures=names,
        plot_error=plot_error,
        error=error,
    )
    write_provenance(record, folder)
    outcome = _outcome(experiment, folder, record, checks, reused=False)
    if console is not None:
        print_outcome(experiment, outcome, result, console)
    return outcome


def _plot(experiment: Experiment, result: Result, folder: Path) -> tuple[list[Path], str | None]:
    """The experiment's figures, or no figures and the exception that plotting raised."""
    try:
        return [Path(p) for p in experiment.plot(result, folder)], None
    except Exception as error:  # a figure's failure must not lose the checks
        return [], f"{type(error).__name__}: {error}"


def _outcome(
    experiment: Experiment, folder: Path, record: Mapping, checks: list[Check], reused: bool
) -> ExperimentOutcome:
    """The outcome of the run that `record` (its provenance) describes."""
    return ExperimentOutcome(
        id=experiment.id,
        title=experiment.title,
        seed=experiment.seed,
        description=experiment.description,
        group=experiments.group(experiment),
        size=record["options"]["size"],
        folder=folder,
        checks=checks,
        figures=[folder / name for name in record["figures"]],
        arrays=folder / ARRAYS_FILE,
        provenance=folder / PROVENANCE_FILE,
        seconds=record["wall_seconds"],
        plot_error=record["plot_error"],
        error=record["error"],
        reused=reused,
    )


def read_arrays(folder: Path) -> Result:
    """The arrays of ``folder/arrays.npz`` (an experiment's result as it was written)."""
    with np.load(Path(folder) / ARRAYS_FILE) as stored:
        return dict(stored)


def _finished_record(folder: Path) -> dict | None:
    """The provenance of the finished run in `folder` (complete, with its arrays, checks
    and recorded figures on disk), or None."""
    try:
        record = read_provenance(folder)
    except (OSError, ValueError):
        return None
    if not (isinstance(record, dict) and record.get("complete") is True):
        return None
    figures = record.get("figures")
    if not (isinstance(figures, list) and all(isinstance(name, str) for name in figures)):
        return None
    files = [ARRAYS_FILE, CHECKS_FILE, *figures]
    return record if all((folder / name).is_file() for name in files) else None


def read_outcome(experiment_id: str, out_dir: Path) -> ExperimentOutcome | None:
    """The finished run of `experiment_id` in ``out_dir/ID/`` whatever its size, version
    or source (what `reachkit show` prints), with the checks of its ``checks.json``; None
    when there is none (no complete provenance, a file missing, or checks.json
    unreadable or edited: `read_checks`).

    Raises ValueError for an unknown id, listing the known ones.
    """
    experiment = experiments.get(experiment_id)
    folder = Path(out_dir) / experiment.id
    record = _finished_record(folder)
    if record is None:
        return None
    try:
        checks = read_checks(folder / CHECKS_FILE)
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return _outcome(experiment, folder, record, checks, reused=True)


def _plain(value):
    """`value` as JSON reads it back (tuples as lists, non-finite floats as text)."""
    return json.loads(json.dumps(json_ready(value)))


def _same_run(record: Mapping, experiment: Experiment, size: str) -> bool:
    """True when `record` is a run of `experiment` at `size` with the experiment's
    current parameters, by this reachkit version, git commit and source."""
    return (
        record.get("experiment") == experiment.id
        and record.get("options") == {"size": size, "parameters": _plain(parameters(experiment))}
        and record.get("reachkit") == __version__
        and (record.get("git") or {}).get("commit") == git_state()["commit"]
        and record.get("source_sha256") == source_digest()
    )


def load_outcome(experiment_id: str, out_dir: Path, size: str) -> ExperimentOutcome | None:
    """A finished run of `experiment_id` in ``out_dir/ID/`` that running again would
    reproduce, or None.

    Finished: provenance.json complete (written last) with no plot error, arrays.npz,
    checks.json and every recorded figure present. The same run: the same size and
    parameters, by the same reachkit version, git commit and source (`source_digest`:
    a work tree with uncommitted changes matches only while its source is
    byte-identical). Checked: the experiment's checks recomputed from arrays.npz
    equal checks.json record for record. A run that raised, or whose figures
    failed, is never reused. The outcome has `reused` True.

    Raises ValueError for an unknown id (listing the known ones).
    """
    experiment = experiments.get(experiment_id)
    folder = Path(out_dir) / experiment.id
    record = _finished_record(folder)
    if record is None or record.get("plot_error") is not None:
        return None
    if not _same_run(record, experiment, size):
        return None
    try:
        stored = json.loads((folder / CHECKS_FILE).read_text())
        checks = experiment.checks(read_arrays(folder))
    except Exception:  # unreadable files or stale arrays: not a finished run to reuse
        return None
    if _plain([check_record(c) for c in checks]) != stored:
        return None
    return _outcome(experiment, folder, record, checks, reused=True)


def finished_at(outcome: ExperimentOutcome) -> datetime | None:
    """When the run of `outcome` finished (its provenance's "finished_utc"), in local
    time; None when the provenance cannot be read."""
    try:
        finished = datetime.fromisoformat(read_provenance(outcome.folder)["finished_utc"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return finished.astimezone()


def _short_time(moment: datetime | None) -> str:
    """A local time for one line: "17:26" today, "Dec 15 17:26" another day."""
    if moment is None:
        return "unknown"
    today = moment.date() == datetime.now().astimezone().date()
    return moment.strftime("%H:%M" if today else "%b %d %H:%M")


def _run_line(outcome: ExperimentOutcome) -> str:
    """Size, finish time, reachkit version and commit of the run of `outcome`."""
    finished = finished_at(outcome)
    when = "unknown" if finished is None else finished.strftime("%Y-%m-%d %H:%M %Z")
    try:
        record = read_provenance(outcome.folder)
        git = record["git"]
        commit = f"{git['commit'][:12]}{', uncommitted changes' if git['dirty'] is True else ''}"
        made_by = f"reachkit {record['reachkit']} (commit {commit})"
    except (OSError, ValueError, KeyError, TypeError):
        made_by = "provenance unreadable"
    return f"size {outcome.size}, finished {when}, {made_by}"


def print_outcome(
    experiment: Experiment, outcome: ExperimentOutcome, result: Result | None, console: Console
) -> None:
    """Print an outcome in full: the run line, the experiment's tables of `result` (its
    arrays), the check tables, a plot error, or the traceback summary of a run that
    raised."""
    console.rule(f"[bold]{escape(experiment.id)}[/]: {escape(experiment.title)}")
    console.print(f"seed: {escape(experiment.seed)}")
    console.print(escape(_run_line(outcome)))
    if outcome.error is not None:
        console.print(f"[bold red]the experiment raised[/] ({escape(str(outcome.folder))}):")
        console.print(escape(outcome.error), highlight=False)
        return
    for title, columns in experiment.tables(result).items():
        print_table(columns, title, console)
    print_checks(outcome.checks, console)
    if outcome.plot_error is not None:
        console.print(f"[bold red]plotting FAILED[/]: {escape(outcome.plot_error)}")
    console.print(f"outputs in {escape(str(outcome.folder))} ({outcome.seconds:.1f} s)")


def select_ids(patterns: Sequence[str] | None = None) -> list[str]:
    """The registered experiments whose id matches one of `patterns` (globs, `fnmatch`,
    case-sensitive; each may hold several separated by commas), in the report's order
    (`reachkit.experiments.ordered_ids`); all of them when `patterns` is empty or None.

    Raises ValueError, listing the ids, when a pattern matches no experiment.
    """
    ordered = experiments.ordered_ids()
    split = [p.strip() for text in patterns or () for p in text.split(",") if p.strip()]
    if not split:
        return ordered
    unmatched = [p for p in split if not fnmatch.filter(ordered, p)]
    if unmatched:
        raise ValueError(
            f"no experiment matches {', '.join(map(repr, unmatched))}; "
            f"the experiments are: {', '.join(ordered)}"
        )
    return [i for i in ordered if any(fnmatch.fnmatchcase(i, p) for p in split)]


def status_word(outcome: ExperimentOutcome) -> str:
    """One word (or two) for an outcome: "raised", "FAILED invariants", "figures FAILED"
    or "passed", in that precedence."""
    if outcome.error is not None:
        return "raised"
    if outcome.failed_invariants:
        return "FAILED invariants"
    if outcome.plot_error is not None:
        return "figures FAILED"
    return "passed"


def format_seconds(seconds: float) -> str:
    """A duration for the terminal: "12.3 s" below a minute, "4.2 min" above."""
    return f"{seconds:.1f} s" if seconds < 60 else f"{seconds / 60:.1f} min"


def _counts(outcome: ExperimentOutcome) -> tuple[str, str]:
    """Invariants passed/total and seed claims reproduced/total ("-" when it raised)."""
    if outcome.error is not None:
        return "-", "-"
    invariants, seeds = outcome.invariants, outcome.seed_checks
    return (
        f"{len(invariants) - len(outcome.failed_invariants)}/{len(invariants)}",
        f"{len(seeds) - len(outcome.unreproduced)}/{len(seeds)}",
    )


def _status_markup(outcome: ExperimentOutcome) -> str:
    word = status_word(outcome)
    return f"[{'green' if outcome.passed else 'bold red'}]{word}[/]"


def compact_line(outcome: ExperimentOutcome, id_width: int = 0) -> str:
    """One line (rich markup) for a finished experiment: id (padded to `id_width`),
    invariants passed/total, seed claims reproduced/total, time (or "reused") and
    status, with the finish time of a reused run."""
    invariants, seeds = _counts(outcome)
    took = "reused" if outcome.reused else format_seconds(outcome.seconds)
    line = (
        f"{escape(outcome.id.ljust(id_width))}  {f'inv {invariants}':<9}  "
        f"{f'seed {seeds}':<9}  {took:>8}  {_status_markup(outcome)}"
    )
    return line + (f" (finished {_short_time(finished_at(outcome))})" if outcome.reused else "")


def summary_table(outcomes: Sequence[ExperimentOutcome]) -> Table:
    """The summary, readable at 80 columns: one row per experiment, grouped by seed
    sub-package (a heading row per group): id, invariants passed/total, seed claims
    reproduced/total, time and status (", reused" for a reused run); one row per
    experiment whatever the width (long ids are cut with an ellipsis)."""
    table = Table(
        title="Summary",
        title_justify="left",
        caption="inv.: invariants passed; seed: seed claims reproduced",
        caption_justify="left",
    )
    table.add_column("experiment", no_wrap=True, overflow="ellipsis")
    for column in ("inv.", "seed", "time"):
        table.add_column(column, justify="right", no_wrap=True)
    table.add_column("status", no_wrap=True, overflow="ellipsis")
    for group, members in itertools.groupby(outcomes, key=lambda o: o.group):
        table.add_row(f"[bold]{escape(group)}[/]")
        members = list(members)
        for outcome in members:
            invariants, seeds = _counts(outcome)
            status = _status_markup(outcome) + (" (reused)" if outcome.reused else "")
            table.add_row(
                escape(outcome.id),
                invariants,
                seeds,
                format_seconds(outcome.seconds),
                status,
                end_section=outcome is members[-1],
            )
    return table
