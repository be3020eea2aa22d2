"""Regenerate the README's "What you get" block from a finished `reachkit reproduce` run.

``python -m reachkit.report.readme RESULTS [--readme README.md] [--figure ID[/NAME]]
[--rows N]`` reads ``RESULTS/summary.json`` (`reachkit.report.document.summary`),
copies one figure of the report to ``docs/figures/what-you-get.png`` beside the
README, and rewrites what lies between the README's two marker lines `START` and
`END`: the figure, the command and size that produced the numbers, the first rows of
the report's summary table (per experiment: invariants passed, seed claims reproduced
and not reproduced, errata, status) and a last row of the run's totals. Everything
outside the markers is left byte for byte as it was, and a second run on the same
results changes nothing (the README and the figure are written only when they
differ).

The numbers come from the run's files only, never typed by hand: a quick
(smoke-sized) run is refused, since its numbers are not the ones a reader's
`reachkit reproduce` gives.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

from . import _markup as m
from .document import SUMMARY_FILE
from .runner import format_seconds

#: The marker lines of the generated block in the README.
START = "<!-- what-you-get:start -->"
END = "<!-- what-you-get:end -->"
#: The figure's copy, relative to the README's folder.
FIGURE = Path("docs/figures/what-you-get.png")
#: The experiment whose first figure the README shows unless told otherwise.
DEFAULT_FIGURE = "nf-fig2"
#: How many rows of the summary table the README shows unless told otherwise.
ROWS = 8
#: The command that writes the block (named in the block itself).
COMMAND = "python -m reachkit.report.readme"

_COLUMNS = (
    "seed",
    "experiment",
    "invariants passed",
    "seed claims reproduced",
    "not reproduced",
    "errata",
    "status",
)
#: The keys the block reads from summary.json, as paths ("run.git.commit").
_RUN_KEYS = (
    "size",
    "command",
    "started_utc",
    "wall_seconds",
    "reachkit",
    "git.commit",
    "platform.platform",
    "platform.processors",
)
_EXPERIMENT_KEYS = (
    "id",
    "title",
    "status",
    "figures",
    "errata",
    "invariants.passed",
    "invariants.total",
    "seed_claims.reproduced",
    "seed_claims.not_reproduced",
)
_TOTALS_KEYS = (
    "experiments",
    "passed",
    "failed",
    "invariants.passed",
    "invariants.total",
    "seed_claims.reproduced",
    "seed_claims.not_reproduced",
    "errata",
)


@dataclass(frozen=True)
class Changes:
    """What `regenerate` wrote: the README's block and the figure's copy, each True
    when it changed."""

    readme: bool
    figure: bool


def _field(record: Mapping, path: str, where: str):
    """The value at `path` ("git.commit") of `record`. Raises ValueError naming the key
    that `where` (e.g. "summary.json's run") lacks."""
    value = record
    for key in path.split("."):
        if not isinstance(value, Mapping) or key not in value:
            raise ValueError(f"{where} lacks {path!r}: is it a summary.json of reachkit reproduce?")
        value = value[key]
    return value


def _checked(record, keys: tuple[str, ...], where: str) -> None:
    """Raise ValueError unless `record` is a mapping with every one of `keys`."""
    if not isinstance(record, Mapping):
        raise ValueError(f"{where} must be a JSON object, got {record!r}")
    for key in keys:
        _field(record, key, where)


def read_summary(results: Path) -> dict:
    """The record of ``results/summary.json``, checked for the keys the block reads.

    Raises ValueError when the file is missing or unreadable, lacks a key, or records
    a quick run.
    """
    path = Path(results) / SUMMARY_FILE
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(
            f"no {SUMMARY_FILE} in {results}: run `reachkit reproduce --out {results}` first"
        ) from None
    except (OSError, ValueError) as error:
        raise ValueError(f"cannot read {path}: {error}") from None
    _checked(record, ("run", "groups", "totals"), str(path))
    _checked(record["run"], _RUN_KEYS, f"{path}'s run")
    _checked(record["totals"], _TOTALS_KEYS, f"{path}'s totals")
    if not isinstance(record["groups"], list):
        raise ValueError(f"{path}'s groups must be a list, got {record['groups']!r}")
    for group in record["groups"]:
        _checked(group, ("title", "experiments"), f"a group of {path}")
        for experiment in group["experiments"]:
            _checked(experiment, _EXPERIMENT_KEYS, f"an experiment of {path}")
    if record["run"]["size"] == "quick":
        raise ValueError(
            f"{path} records a quick run (a smoke test): the README's numbers come from a "
            f"default-size run, `reachkit reproduce --out {results}`"
        )
    return record


def _experiments(summary: Mapping) -> list[tuple[str, Mapping]]:
    """(group title, experiment record) in the report's order."""
    return [(g["title"], e) for g in summary["groups"] for e in g["experiments"]]


def figure_source(summary: Mapping, results: Path, figure: str) -> tuple[Path, str]:
    """The PNG that `figure` names (``ID``: the experiment's first figure, or
    ``ID/NAME``: its figure NAME) and its caption ("ID/NAME: the experiment's title").

    Raises ValueError for an experiment that is not in the run or has no such
    figure, or a figure file that is missing.
    """
    experiment_id, _, name = figure.partition("/")
    found = {e["id"]: e for _, e in _experiments(summary)}
    if experiment_id not in found:
        raise ValueError(
            f"the figure's experiment {experiment_id!r} is not in this run; it has {sorted(found)}"
        )
    figures = found[experiment_id]["figures"]
    chosen = [f for f in figures if not name or Path(f).name == name]
    if not chosen:
        wanted = f"figure {name}" if name else "figures"
        raise ValueError(f"{experiment_id} has no {wanted}; its figures: {figures}")
    source = Path(results) / chosen[0]
    if not source.is_file():
        raise ValueError(f"the figure {source} is missing: was the results folder moved?")
    return source, f"{experiment_id}/{source.name}: {found[experiment_id]['title']}"


def _run_line(run: Mapping, shown: int, total: int) -> m.Paragraph:
    """Which run gave the numbers: its size, version, commit, date and wall time."""
    dirty = " with uncommitted changes" if run["git"].get("dirty") is True else ""
    machine = run["platform"]
    day = datetime.fromisoformat(run["started_utc"]).date().isoformat()
    rows = f"all {total} rows" if shown == total else f"the first {shown} of {total} rows"
    return m.Paragraph(
        (
            f"The summary table of a {run['size']}-size run ({rows}): reachkit "
            f"{run['reachkit']}, commit {str(run['git']['commit'])[:12]}{dirty}, on {day}, "
            f"wall time {format_seconds(run['wall_seconds'])} on {machine['platform']} "
            f"({machine['processors']} processors). The command:",
        )
    )


def _row(group: str, experiment: Mapping) -> tuple[str, ...]:
    invariants, seeds = experiment["invariants"], experiment["seed_claims"]
    return (
        group,
        experiment["id"],
        f"{invariants['passed']}/{invariants['total']}",
        str(seeds["reproduced"]),
        str(seeds["not_reproduced"]),
        str(experiment["errata"]),
        experiment["status"],
    )


def _totals_row(totals: Mapping) -> tuple[str, ...]:
    """The table's last row: the sums over every experiment of the run."""
    invariants, seeds = totals["invariants"], totals["seed_claims"]
    return (
        "all",
        f"{totals['experiments']} experiments",
        f"{invariants['passed']}/{invariants['total']}",
        str(seeds["reproduced"]),
        str(seeds["not_reproduced"]),
        str(totals["errata"]),
        f"{totals['passed']} passed, {totals['failed']} failed",
    )


#: What follows the table.
_AFTER_TABLE = (
    "The report lists every seed claim not reproduced with the note that explains it, "
    "and every erratum of the seeds with its derivation."
)


def block(summary: Mapping, caption: str, figure_link: str, rows: int = ROWS) -> str:
    """The Markdown between the markers (without them).

    summary: a record of `read_summary`. caption: the figure's (`figure_source`).
    figure_link: the figure's path relative to the README. rows: how many experiments
    (the first, in the report's order) the table shows, >= 1.
    """
    if isinstance(rows, bool) or not isinstance(rows, int) or rows < 1:
        raise ValueError(f"rows must be a whole number >= 1, got {rows!r}")
    experiments = _experiments(summary)
    shown = experiments[:rows]
    blocks = [
        m.Image(Path(figure_link), figure_link, caption),
        m.Paragraph((f"The report's figure {caption}.",)),
        _run_line(summary["run"], len(shown), len(experiments)),
        m.Code(summary["run"]["command"]),
        m.Table("", _COLUMNS, (*(_row(g, e) for g, e in shown), _totals_row(summary["totals"]))),
        m.Paragraph((_AFTER_TABLE,)),
    ]
    note = f"<!-- Written by `{COMMAND} RESULTS` from RESULTS/summary.json: do not edit. -->"
    return f"{note}\n\n{m.to_markdown(blocks)}"


def replace_block(text: str, body: str) -> str:
    """`text` with what lies between its marker lines `START` and `END` replaced by
    `body`; the markers and everything outside them are kept as they are.

    Raises ValueError unless `text` holds each marker exactly once, START first.
    """
    counts = {marker: text.count(marker) for marker in (START, END)}
    if counts != {START: 1, END: 1}:
        raise ValueError(
            f"the README must hold each marker line exactly once, {START} then {END}, around "
            f"the generated block; it holds {counts[START]} and {counts[END]} of them"
        )
    head, rest = text.split(START)
    if END in head:
        raise ValueError(f"the README's {END} comes before its {START}")
    tail = rest.split(END)[1]
    return f"{head}{START}\n{body.strip()}\n{END}{tail}"


def _write_if_changed(path: Path, data: bytes) -> bool:
    """Write `data` to `path` (through a temporary file) unless it already holds it."""
    if path.is_file() and path.read_bytes() == data:
        return False
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.tmp")
    temporary.write_bytes(data)
    os.replace(temporary, path)
    return True


def regenerate(
    results: Path,
    readme: Path = Path("README.md"),
    figure: str = DEFAULT_FIGURE,
    rows: int = ROWS,
) -> Changes:
    """Rewrite the README's block and its figure from the run in `results` (module doc).

    results: the folder of a `reachkit reproduce` run (its ``summary.json`` and the
    experiments' folders). readme: the README holding the markers; the figure goes to
    `FIGURE` beside it. figure: ``ID`` or ``ID/NAME`` (`figure_source`). rows: as
    `block`. Nothing is written when anything is wrong.

    Raises ValueError for a missing or quick summary, a figure that is not there,
    markers missing, repeated or out of order, or rows < 1; OSError when the README
    cannot be read.
    """
    readme = Path(readme)
    summary = read_summary(results)
    source, caption = figure_source(summary, results, figure)
    text = readme.read_text(encoding="utf-8")
    updated = replace_block(text, block(summary, caption, FIGURE.as_posix(), rows))
    return Changes(
        figure=_write_if_changed(readme.parent / FIGURE, source.read_bytes()),
        readme=_write_if_changed(readme, updated.encode("utf-8")),
    )


app = typer.Typer(add_completion=False, help=__doc__.split("\n\n")[0])


@app.command()
def main(
    results: Annotated[
        Path, typer.Argument(metavar="RESULTS", help="The folder of a `reachkit reproduce` run.")
    ],
    readme: Annotated[Path, typer.Option(help="The README holding the markers.")] = Path(
        "README.md"
    ),
    figure: Annotated[
        str, typer.Option(help="ID (its first figure) or ID/NAME: the figure to show.")
    ] = DEFAULT_FIGURE,
    rows: Annotated[int, typer.Option(help="Rows of the summary table to show.")] = ROWS,
) -> None:
    """Rewrite the README's "What you get" block and figure from RESULTS/summary.json."""
    try:
        changes = regenerate(results, readme, figure, rows)
    except (OSError, ValueError) as error:
        Console(stderr=True).print(f"[bold red]error:[/] {escape(str(error))}")
        raise typer.Exit(1) from None
    console = Console()
    for label, path, changed in (
        ("block", readme, changes.readme),
        ("figure", readme.parent / FIGURE, changes.figure),
    ):
        console.print(f"{label}: {escape(str(path))} {'rewritten' if changed else 'unchanged'}")


if __name__ == "__main__":
    app()
