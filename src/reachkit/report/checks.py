"""Check tables: ``checks.json`` on disk and rich tables on the terminal.

Invariants and seed checks are shown in separate tables; a failed invariant and
a seed claim that is not reproduced are repeated in highlighted panels below
them, so neither can scroll by unnoticed.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
from rich.console import Console, Group
from rich.markup import escape
from rich.panel import Panel
from rich.table import Table

from ..experiments.base import Check

#: The keys of each record of checks.json, in order.
FIELDS = (
    "name",
    "kind",
    "claim",
    "measured",
    "comparison",
    "tolerance",
    "expected",
    "passed",
    "note",
    "erratum",
)
#: The keys that construct a Check (`passed` is computed from them).
_INPUTS = tuple(field for field in FIELDS if field != "passed")
#: The keys that hold numbers (non-finite ones written as text).
_NUMBERS = ("measured", "tolerance", "expected")


def _json_value(value):
    """A value JSON can hold: non-finite floats become the strings "nan", "inf", "-inf"
    (also inside a range's pair)."""
    if isinstance(value, tuple):
        return [_json_value(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def _from_json(value):
    """The inverse of `_json_value`: "nan", "inf", "-inf" as floats, a pair as a tuple."""
    if isinstance(value, list):
        return tuple(_from_json(v) for v in value)
    if value in ("nan", "inf", "-inf"):
        return float(value)
    return value


def check_record(check: Check) -> dict:
    """A check as a JSON-ready dict with the keys `FIELDS`."""
    return {field: _json_value(getattr(check, field)) for field in FIELDS}


def write_checks(checks: Iterable[Check], path: Path) -> Path:
    """Write the checks to `path` as a JSON list of records (keys `FIELDS`)."""
    path = Path(path)
    path.write_text(json.dumps([check_record(c) for c in checks], indent=2) + "\n")
    return path


def read_checks(path: Path) -> list[Check]:
    """The checks stored by `write_checks`.

    Raises ValueError when a record's `passed` disagrees with what its comparison
    decides (an edited or stale file).
    """
    checks = []
    for record in json.loads(Path(path).read_text()):
        check = Check(**{f: _from_json(record[f]) if f in _NUMBERS else record[f] for f in _INPUTS})
        if check.passed != record["passed"]:
            raise ValueError(
                f"{path}: check {check.name!r} records passed = {record['passed']}, but "
                f"{format_value(check.measured)} {format_requirement(check)} gives {check.passed}"
            )
        checks.append(check)
    return checks


def format_value(value: float | str) -> str:
    """A number for a table, with 4 significant digits; text unchanged."""
    if isinstance(value, str):
        return value
    return f"{value:.4g}"


def format_requirement(check: Check) -> str:
    """What the measured value must satisfy: "<= 1", ">= 0.05", "= 0.5 +- 0.05",
    "in [0, 1]" (numbers with 4 significant digits)."""
    if check.comparison == "in range":
        low, high = check.tolerance
        return f"in [{format_value(low)}, {format_value(high)}]"
    if check.comparison == "==":
        return f"= {format_value(check.expected)} +- {format_value(check.tolerance)}"
    return f"{check.comparison} {format_value(check.tolerance)}"


def _checks_table(checks: list[Check], title: str, status: tuple[str, str]) -> Table:
    """A table of checks with a coloured status column (`status`: passed, failed labels)."""
    with_notes = any(c.note for c in checks)
    table = Table(title=title, title_justify="left")
    columns = ("", "check", "claim", "measured", "required") + ("note",) * with_notes
    for column in columns:
        table.add_column(column, overflow="fold")
    for check in checks:
        mark = f"[green]{status[0]}[/]" if check.passed else f"[bold red]{status[1]}[/]"
        cells = [check.name, check.claim, format_value(check.measured)]
        cells += [format_requirement(check)] + [check.note] * with_notes
        table.add_row(mark, *(escape(cell) for cell in cells))
    return table


def _failure_panel(checks: list[Check], title: str) -> Panel:
    """A red panel listing failed checks with what was claimed and measured."""
    lines = [
        f"[bold]{escape(c.name)}[/]: claimed {escape(c.claim)}; "
        f"measured {escape(format_value(c.measured))}"
        + f" (required {escape(format_requirement(c))})"
        + (f"\n  [italic]{escape(c.note)}[/]" if c.note else "")
        for c in checks
    ]
    return Panel("\n".join(lines), title=f"[bold]{title}[/]", border_style="bold red")


def print_checks(checks: list[Check], console: Console) -> None:
    """Print the invariants and the seed checks, then panels for failures.

    The "invariants FAILED" panel lists every failed invariant, the "seed claims
    NOT reproduced" panel every seed check that did not pass, with its note.
    """
    invariants = [c for c in checks if c.kind == "invariant"]
    seeds = [c for c in checks if c.kind == "seed"]
    parts = []
    if invariants:
        parts.append(_checks_table(invariants, "Invariants", ("PASS", "FAIL")))
    if seeds:
        parts.append(_checks_table(seeds, "Seed checks", ("reproduced", "NOT reproduced")))
    failed = [c for c in invariants if not c.passed]
    if failed:
        parts.append(_failure_panel(failed, f"invariants FAILED ({len(failed)})"))
    unreproduced = [c for c in seeds if not c.passed]
    if unreproduced:
        parts.append(
            _failure_panel(unreproduced, f"seed claims NOT reproduced ({len(unreproduced)})")
        )
    console.print(Group(*parts) if parts else "[yellow]no checks[/]")


def print_table(columns: Mapping[str, np.ndarray], title: str, console: Console) -> None:
    """Print a table given as column title -> values (numbers with 4 significant digits)."""
    table = Table(title=escape(title), title_justify="left")
    for name in columns:
        table.add_column(escape(name), justify="right")
    values = [np.atleast_1d(np.asarray(v)) for v in columns.values()]
    for row in zip(*values, strict=True):
        table.add_row(*(escape(format_value(v if isinstance(v, str) else float(v))) for v in row))
    console.print(table)
