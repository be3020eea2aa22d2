"""The report of a run: ``report.html``, ``report.md`` and ``summary.json`` in ``OUT/``.

`write_report(outcomes, out_dir, run)` gathers the outcomes of a run's experiments
(`ExperimentOutcome`, each with its folder ``OUT/ID``) into three documents with
one content:

1. the title, the run line (size, date, wall time, reachkit version and commit) and
   a summary table per seed group: invariants passed, seed claims reproduced and not
   reproduced, errata, figures, time and status of each experiment;
2. per experiment: its title, seed citation, description, figures and check tables
   (invariants and seed checks apart), its traceback summary if it raised and its
   plotting error if plotting raised;
3. "Where we differ from the seeds": every seed claim not reproduced that is not an
   erratum, with the note that explains it;
4. "Errata": every seed check with an erratum (`Check.erratum`), with its derivation
   (the note) and the measurement beside the seed's claim;
5. the provenance: the run's environment, each experiment's wall time, size and
   whether it was reused, and where an experiment's provenance (its
   ``provenance.json``) differs from the run's (e.g. a result reused from a run of
   another commit).

``report.html`` is one self-contained page (figures embedded, no script, nothing
loaded from the network), ``report.md`` the same in GitHub-flavoured Markdown
(figures linked as ``ID/figure.png``) and ``summary.json`` the same as data.
The groups come in the order of `reachkit.experiments.SEED_PACKAGES`, then any other
group by name; the experiments of a group in the order given.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from ..experiments import OTHER_GROUP, SEED_PACKAGES, SIZES
from ..experiments.base import Check
from . import _markup as m
from .checks import check_record, format_requirement, format_value
from .provenance import ENVIRONMENT_FIELDS, json_ready
from .runner import ExperimentOutcome, format_seconds, status_word

#: The files `write_report` writes into the output folder.
HTML_FILE = "report.html"
MARKDOWN_FILE = "report.md"
SUMMARY_FILE = "summary.json"

#: The report's title.
TITLE = "reachkit: the seeds reproduced"

#: The headings of the group of each seed sub-package; any other group is headed by its
#: package name.
GROUP_TITLES = {
    "demo": "Demonstrations (no seed)",
    "nori_frezza": "Nori & Frezza 2005: motion primitives",
    "hersch_billard": "Hersch & Billard 2008: multi-referential reaching",
    "todorov_li_pan": "Todorov, Li & Pan 2005: hierarchical control",
    OTHER_GROUP: "Other experiments",
}

#: The provenance fields that describe the run's environment, the same for every
#: experiment of one run (the keys of `reachkit.report.provenance.environment`).
ENVIRONMENT = ENVIRONMENT_FIELDS
#: The keys of the `run` record that `write_report` needs.
RUN_FIELDS = ("size", "only", "command", "started_utc", "wall_seconds", *ENVIRONMENT)

#: An experiment's status (`status`) and the style it is shown with.
STATUSES = {
    "passed": "pass",
    "reused": "pass",
    "FAILED invariants": "fail",
    "figures FAILED": "fail",
    "raised": "fail",
}

#: The headings of the report's sections (their anchors are the links to them).
SUMMARY = "Summary"
EXPERIMENTS = "Experiments"
DIFFERENCES = "Where we differ from the seeds"
ERRATA = "Errata"
PROVENANCE = "Provenance"

#: Readable names of the provenance fields (flattened: "git.commit"); any other field
#: is shown by its key.
_LABELS = {
    "reachkit": "reachkit version",
    "git.commit": "git commit",
    "git.dirty": "uncommitted changes",
    "source_sha256": "source SHA-256",
    "python": "Python",
    "jax": "JAX",
    "jax_backend": "JAX backend",
    "numpy": "NumPy",
    "platform.platform": "platform",
    "platform.machine": "machine",
    "platform.processors": "processors",
}
_SUMMARY_COLUMNS = (
    "experiment",
    "invariants passed",
    "seed claims reproduced",
    "not reproduced",
    "errata",
    "figures",
    "time",
    "status",
)
_CHECK_COLUMNS = ("status", "check", "claim", "measured", "required", "note")
#: What a field of an experiment's provenance holds when its record lacks it.
_MISSING = "missing"


@dataclass(frozen=True)
class ReportFiles:
    """The paths of the documents `write_report` wrote."""

    html: Path
    markdown: Path
    summary: Path


def group_title(group: str) -> str:
    """The heading of a seed group (`GROUP_TITLES`), or the group's package name."""
    return GROUP_TITLES.get(group, group)


def status(outcome: ExperimentOutcome) -> str:
    """One of `STATUSES`: the outcome's `status_word` ("raised", "FAILED invariants",
    "figures FAILED" or "passed"), "reused" for a passed outcome read back from a
    finished run."""
    word = status_word(outcome)
    return "reused" if word == "passed" and outcome.reused else word


# -- inputs -------------------------------------------------------------------------


@dataclass(frozen=True)
class _Run:
    """The checked inputs of the documents: the outcomes in report order, grouped, the
    run's record, the folder the outcomes' folders are in and their provenance."""

    groups: tuple[tuple[str, tuple[ExperimentOutcome, ...]], ...]
    record: dict
    root: Path | None
    provenance: dict[str, dict | None]

    @property
    def outcomes(self) -> list[ExperimentOutcome]:
        return [o for _, members in self.groups for o in members]


def _inputs(outcomes: Sequence[ExperimentOutcome], run: Mapping) -> _Run:
    """Check the outcomes and the run record; read the outcomes' provenance."""
    outcomes = _checked_outcomes(outcomes)
    order = {name: i for i, name in enumerate(SEED_PACKAGES)}
    names = sorted(
        {o.group for o in outcomes},
        key=lambda g: (order.get(g, len(order)), g == OTHER_GROUP, g),
    )
    groups = tuple((g, tuple(o for o in outcomes if o.group == g)) for g in names)
    roots = {o.folder.resolve().parent for o in outcomes}
    if len(roots) > 1:
        raise ValueError(
            "the outcomes' folders must be OUT/ID in one output folder OUT, got the folders "
            f"{sorted(str(o.folder) for o in outcomes)}"
        )
    record = _checked_run(run)
    provenance = {o.id: _read_provenance(o.provenance) for o in outcomes}
    return _Run(groups, record, next(iter(roots), None), provenance)


def _checked_outcomes(outcomes) -> list[ExperimentOutcome]:
    if isinstance(outcomes, str | bytes) or not isinstance(outcomes, Sequence):
        raise TypeError(f"outcomes must be a sequence of ExperimentOutcome, got {outcomes!r}")
    for outcome in outcomes:
        if not isinstance(outcome, ExperimentOutcome):
            raise TypeError(f"outcomes must be ExperimentOutcome objects, got {outcome!r}")
    ids = [o.id for o in outcomes]
    repeated = sorted({i for i in ids if ids.count(i) > 1})
    if repeated:
        raise ValueError(f"each experiment may have one outcome, got several for {repeated}")
    return list(outcomes)


def _checked_run(run) -> dict:
    """The run record as JSON-ready values. Raises TypeError or ValueError naming the
    field that is missing or wrong."""
    if not isinstance(run, Mapping):
        raise TypeError(f"run must be a mapping with the keys {RUN_FIELDS}, got {run!r}")
    missing = [key for key in RUN_FIELDS if key not in run]
    if missing:
        raise ValueError(f"the run record lacks {missing}; it needs the keys {RUN_FIELDS}")
    if run["size"] not in SIZES:
        raise ValueError(f"the run's size must be one of {SIZES}, got {run['size']!r}")
    if not (run["only"] is None or isinstance(run["only"], str)):
        raise TypeError(f"the run's 'only' must be a pattern (str) or None, got {run['only']!r}")
    kinds = {"command": str, "started_utc": str, "git": Mapping, "platform": Mapping}
    for key, kind in kinds.items():
        if not isinstance(run[key], kind):
            raise TypeError(f"the run's {key!r} must be a {kind.__name__}, got {run[key]!r}")
    _parsed_time(run["started_utc"])
    seconds = run["wall_seconds"]
    if isinstance(seconds, bool) or not isinstance(seconds, int | float):
        raise TypeError(f"the run's wall_seconds must be a number, got {seconds!r}")
    if not (math.isfinite(seconds) and seconds >= 0):
        raise ValueError(f"the run's wall_seconds must be finite and >= 0, got {seconds!r}")
    return json_ready(dict(run))


def _parsed_time(text: str) -> datetime:
    """An ISO 8601 time with its time zone. Raises ValueError otherwise."""
    try:
        when = datetime.fromisoformat(text)
    except ValueError:
        raise ValueError(f"started_utc must be an ISO 8601 time, got {text!r}") from None
    if when.tzinfo is None:
        raise ValueError(f"started_utc must carry its time zone (+00:00), got {text!r}")
    return when


def _read_provenance(path: Path) -> dict | None:
    """The record of a ``provenance.json``; None when it is missing or unreadable (an
    interrupted run's)."""
    try:
        record = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) else None


# -- what the documents say -----------------------------------------------------------


def _counts(outcome: ExperimentOutcome) -> dict:
    """The numbers of an experiment's summary row."""
    invariants, seeds = outcome.invariants, outcome.seed_checks
    return {
        "invariants": {
            "passed": len(invariants) - len(outcome.failed_invariants),
            "total": len(invariants),
        },
        "seed_claims": {
            "reproduced": len(seeds) - len(outcome.unreproduced),
            "not_reproduced": len(outcome.unreproduced),
        },
        "errata": len(outcome.errata),
    }


def _differences(run: _Run) -> list[tuple[ExperimentOutcome, Check]]:
    """The seed claims not reproduced that are not errata."""
    return [(o, c) for o in run.outcomes for c in o.unreproduced if not c.erratum]


def _errata(run: _Run) -> list[tuple[ExperimentOutcome, Check]]:
    """The seed checks with an erratum (reproduced or not)."""
    return [(o, c) for o in run.outcomes for c in o.errata]


def _flat(record: Mapping, prefix: str = "") -> dict:
    """A nested record as one level, its keys joined by "." ("git.commit")."""
    flat = {}
    for key, value in record.items():
        if isinstance(value, Mapping):
            flat.update(_flat(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def _environment(record: Mapping) -> dict:
    """The flattened environment fields of a run or provenance record."""
    return _flat({key: record.get(key, _MISSING) for key in ENVIRONMENT})


def _provenance_differences(run: _Run) -> list[dict]:
    """Where an experiment's provenance differs from the run's environment: one
    {"experiment", "field", "experiment_value", "run_value"} per field."""
    expected = _environment(run.record)
    rows = []
    for outcome in run.outcomes:
        record = run.provenance[outcome.id]
        if record is None:
            continue
        found = _environment(record)
        rows += [
            {
                "experiment": outcome.id,
                "field": key,
                "experiment_value": found.get(key, _MISSING),
                "run_value": value,
            }
            for key, value in expected.items()
            if found.get(key, _MISSING) != value
        ]
    return rows


def _figure_link(figure: Path, root: Path) -> str:
    """A figure's path relative to the output folder, "/"-separated (``ID/fig.png``)."""
    return Path(os.path.relpath(Path(figure).resolve(), root)).as_posix()


def _experiment_summary(outcome: ExperimentOutcome, run: _Run) -> dict:
    return {
        "id": outcome.id,
        "title": outcome.title,
        "seed": outcome.seed,
        "description": outcome.description,
        "status": status(outcome),
        **_counts(outcome),
        "figures": [_figure_link(f, run.root) for f in outcome.figures],
        "seconds": outcome.seconds,
        "reused": outcome.reused,
        "error": outcome.error,
        "plot_error": outcome.plot_error,
        "checks": [check_record(c) for c in outcome.checks],
        "provenance": run.provenance[outcome.id],
    }


def _totals(run: _Run) -> dict:
    outcomes = run.outcomes
    counts = [_counts(o) for o in outcomes]
    return {
        "experiments": len(outcomes),
        "passed": sum(o.passed for o in outcomes),
        "failed": sum(not o.passed for o in outcomes),
        "raised": sum(o.error is not None for o in outcomes),
        "reused": sum(o.reused for o in outcomes),
        "invariants": {
            key: sum(c["invariants"][key] for c in counts) for key in ("passed", "total")
        },
        "seed_claims": {
            key: sum(c["seed_claims"][key] for c in counts)
            for key in ("reproduced", "not_reproduced")
        },
        "differences": len(_differences(run)),
        "errata": sum(c["errata"] for c in counts),
        "figures": sum(len(o.figures) for o in outcomes),
        "seconds": sum(o.seconds for o in outcomes),
    }


def _summary(run: _Run) -> dict:
    return json_ready(
        {
            "run": run.record,
            "groups": [
                {
                    "group": name,
                    "title": group_title(name),
                    "experiments": [_experiment_summary(o, run) for o in members],
                }
                for name, members in run.groups
            ],
            "differences": [{"experiment": o.id, **check_record(c)} for o, c in _differences(run)],
            "errata": [{"experiment": o.id, **check_record(c)} for o, c in _errata(run)],
            "provenance_differences": _provenance_differences(run),
            "totals": _totals(run),
        }
    )


# -- the documents' blocks ------------------------------------------------------------


def _when(text) -> str:
    """An ISO 8601 time as "YYYY-MM-DD HH:MM:SS UTC"; anything else as it is."""
    try:
        return _parsed_time(text).astimezone(UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
    except (TypeError, ValueError):
        return str(text)


def _text(value) -> str:
    """A provenance value as text: booleans as yes / no."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    return "none" if value is None else str(value)


def _commit(git: Mapping) -> str:
    """ "commit 0123456789ab", with "with uncommitted changes" when the tree was dirty."""
    changes = " with uncommitted changes" if git.get("dirty") is True else ""
    return f"commit {str(git.get('commit', _MISSING))[:12]}{changes}"


def _status_label(outcome: ExperimentOutcome) -> m.Styled:
    word = status(outcome)
    label = f"{word} (reused)" if outcome.reused and word != "reused" else word
    return m.Styled(label, STATUSES[word])


def _check_status(check: Check) -> m.Styled:
    if check.kind == "invariant":
        return m.Styled("PASS", "pass") if check.passed else m.Styled("FAIL", "fail")
    word = "reproduced" if check.passed else "NOT reproduced"
    if check.erratum:
        word += "; seed erratum"
    return m.Styled(word, "pass" if check.passed else "not-reproduced")


def _run_line(run: _Run) -> m.Paragraph:
    record = run.record
    only = f", experiments matching {record['only']!r}" if record["only"] else ""
    return m.Paragraph(
        (
            f"Size {record['size']}{only}; started {_when(record['started_utc'])}; "
            f"wall time {format_seconds(record['wall_seconds'])}; reachkit {record['reachkit']}, "
            f"{_commit(record['git'])}.",
        )
    )


def _summary_row(outcome: ExperimentOutcome) -> tuple[m.Inline, ...]:
    counts = _counts(outcome)
    invariants, seeds = counts["invariants"], counts["seed_claims"]
    figures = m.Styled("FAILED", "fail") if outcome.plot_error else str(len(outcome.figures))
    return (
        m.Link(outcome.id, outcome.id),
        f"{invariants['passed']}/{invariants['total']}",
        str(seeds["reproduced"]),
        str(seeds["not_reproduced"]),
        str(counts["errata"]),
        figures,
        format_seconds(outcome.seconds),
        _status_label(outcome),
    )


def _totals_line(run: _Run) -> m.Paragraph:
    totals = _totals(run)
    invariants, seeds = totals["invariants"], totals["seed_claims"]
    return m.Paragraph(
        (
            f"{totals['experiments']} experiment{'' if totals['experiments'] == 1 else 's'}: "
            f"{totals['passed']} passed, "
            f"{totals['failed']} failed ({totals['raised']} raised), {totals['reused']} "
            f"reused from a finished run. Invariants: {invariants['passed']} of "
            f"{invariants['total']} passed. Seed claims: {seeds['reproduced']} reproduced, "
            f"{seeds['not_reproduced']} not; {totals['differences']} listed in ",
            m.Link(DIFFERENCES, DIFFERENCES),
            f", {totals['errata']} in ",
            m.Link(ERRATA, ERRATA),
            ".",
        )
    )


def _summary_blocks(run: _Run) -> list[m.Block]:
    blocks = [m.Heading(2, SUMMARY, anchored=True), _totals_line(run)]
    for name, members in run.groups:
        rows = tuple(_summary_row(o) for o in members)
        blocks += [m.Heading(3, group_title(name)), m.Table("", _SUMMARY_COLUMNS, rows)]
    return blocks


def _check_table(caption: str, checks: list[Check]) -> m.Table:
    rows = tuple(
        (
            _check_status(c),
            c.name,
            c.claim,
            format_value(c.measured),
            format_requirement(c),
            c.note,
        )
        for c in checks
    )
    return m.Table(caption, _CHECK_COLUMNS, rows)


def _figure_blocks(outcome: ExperimentOutcome, root: Path) -> list[m.Block]:
    blocks = []
    for figure in outcome.figures:
        link = _figure_link(figure, root)
        if Path(figure).is_file():
            blocks.append(m.Image(Path(figure), link, f"{outcome.id}: {Path(figure).name}"))
        else:
            blocks.append(m.Paragraph((m.Styled("figure missing", "fail"), f": {link}")))
    return blocks


def _experiment_blocks(outcome: ExperimentOutcome, run: _Run) -> list[m.Block]:
    blocks = [
        m.Heading(4, outcome.id, anchored=True),
        m.Paragraph((outcome.title,)),
        m.Paragraph((f"Seed: {outcome.seed}",)),
        m.Paragraph(
            ("Status: ", _status_label(outcome), f"; time {format_seconds(outcome.seconds)}.")
        ),
        m.Paragraph((outcome.description,)),
    ]
    if outcome.error is not None:
        blocks += [
            m.Paragraph(
                (
                    m.Styled("raised", "fail"),
                    ": the experiment's run or checks raised; it has no checks and no "
                    "figures. The traceback's summary:",
                )
            ),
            m.Code(outcome.error),
        ]
    if outcome.plot_error is not None:
        blocks.append(m.Paragraph((m.Styled("figures FAILED", "fail"), f": {outcome.plot_error}")))
    blocks += _figure_blocks(outcome, run.root)
    for caption, checks in (
        ("Invariants", outcome.invariants),
        ("Seed checks", outcome.seed_checks),
    ):
        if checks:
            blocks.append(_check_table(f"{caption} of {outcome.id}", checks))
    if not outcome.checks and outcome.error is None:
        blocks.append(m.Paragraph(("No checks.",)))
    return blocks


def _experiments_blocks(run: _Run) -> list[m.Block]:
    blocks = [m.Heading(2, EXPERIMENTS, anchored=True)]
    for name, members in run.groups:
        blocks.append(m.Heading(3, group_title(name)))
        for outcome in members:
            blocks += _experiment_blocks(outcome, run)
    return blocks


def _differences_blocks(run: _Run) -> list[m.Block]:
    blocks = [
        m.Heading(2, DIFFERENCES, anchored=True),
        m.Paragraph(
            (
                "Every seed claim we do not reproduce, apart from the errors of the seeds "
                "(next section), with the note that explains it.",
            )
        ),
    ]
    rows = tuple(
        (
            m.Link(o.id, o.id),
            c.name,
            c.claim,
            format_value(c.measured),
            format_requirement(c),
            c.note,
        )
        for o, c in _differences(run)
    )
    columns = ("experiment", "check", "claim", "measured", "required", "note")
    if rows:
        return [*blocks, m.Table("", columns, rows)]
    return [*blocks, m.Paragraph(("None: every seed claim is reproduced or is an erratum.",))]


def _erratum_blocks(outcome: ExperimentOutcome, check: Check) -> list[m.Block]:
    blocks = [
        m.Paragraph(
            (m.Link(outcome.id, outcome.id), f", check \u201c{check.name}\u201d: {check.erratum}")
        )
    ]
    if check.note:
        blocks.append(m.Paragraph((f"Derivation: {check.note}",)))
    measured = (
        f"Measured {format_value(check.measured)}, where the seed claims: {check.claim} "
        f"(required {format_requirement(check)}): ",
        _check_status(check),
        ".",
    )
    return [*blocks, m.Paragraph(measured)]


def _errata_blocks(run: _Run) -> list[m.Block]:
    blocks = [
        m.Heading(2, ERRATA, anchored=True),
        m.Paragraph(
            (
                "Errors found in the seeds (printed tables, equations, captions): what the "
                "seed prints and what is right, the derivation, and the experiment and "
                "check that show it.",
            )
        ),
    ]
    errata = _errata(run)
    for outcome, check in errata:
        blocks += _erratum_blocks(outcome, check)
    return blocks if errata else [*blocks, m.Paragraph(("None found.",))]


def _experiment_provenance(
    outcome: ExperimentOutcome, record: dict | None, differing: list[str]
) -> tuple[m.Inline, ...]:
    """A row of the experiments' provenance table; `differing`: the fields of its
    record that differ from the run's."""
    if record is None:
        return (m.Link(outcome.id, outcome.id), outcome.size, "", "", _text(outcome.reused), "")
    seconds = record.get("wall_seconds")
    return (
        m.Link(outcome.id, outcome.id),
        outcome.size,
        _when(record.get("started_utc", _MISSING)),
        format_seconds(seconds) if isinstance(seconds, int | float) else _text(seconds),
        _text(outcome.reused),
        f"differs: {', '.join(differing)}" if differing else "as this run",
    )


def _provenance_blocks(run: _Run) -> list[m.Block]:
    record = run.record
    rows = (
        ("size", record["size"]),
        ("experiments", record["only"] or "all"),
        ("command", record["command"]),
        ("started", _when(record["started_utc"])),
        ("wall time", format_seconds(record["wall_seconds"])),
        *((_LABELS.get(k, k), _text(v)) for k, v in _environment(record).items()),
    )
    differences = _provenance_differences(run)
    experiments = tuple(
        _experiment_provenance(
            o, run.provenance[o.id], [d["field"] for d in differences if d["experiment"] == o.id]
        )
        for o in run.outcomes
    )
    columns = ("experiment", "size", "started", "wall time", "reused", "provenance")
    blocks = [
        m.Heading(2, PROVENANCE, anchored=True),
        m.Table("This run", ("field", "value"), rows),
        m.Table(
            "Each experiment (its provenance.json; blank where it has none)", columns, experiments
        ),
    ]
    if differences:
        blocks.append(
            m.Paragraph(
                (
                    "Some experiments' provenance differs from this run's (e.g. a result "
                    "reused from a run of another commit):",
                )
            )
        )
        rows = tuple(
            (
                m.Link(d["experiment"], d["experiment"]),
                _LABELS.get(d["field"], d["field"]),
                _text(d["experiment_value"]),
                _text(d["run_value"]),
            )
            for d in differences
        )
        blocks.append(m.Table("", ("experiment", "field", "the experiment's", "this run's"), rows))
    return blocks


def _blocks(run: _Run) -> list[m.Block]:
    return [
        m.Heading(1, TITLE),
        _run_line(run),
        *_summary_blocks(run),
        *_experiments_blocks(run),
        *_differences_blocks(run),
        *_errata_blocks(run),
        *_provenance_blocks(run),
    ]


# -- public ---------------------------------------------------------------------------


def summary(outcomes: Sequence[ExperimentOutcome], run: Mapping) -> dict:
    """The report as JSON-ready data (what ``summary.json`` holds).

    {"run": the run record, "groups": [{"group", "title", "experiments": [{"id",
    "title", "seed", "description", "status", "invariants": {"passed", "total"},
    "seed_claims": {"reproduced", "not_reproduced"}, "errata", "figures" (paths
    relative to OUT), "seconds", "reused", "error", "plot_error", "checks" (records as
    in checks.json), "provenance" (its provenance.json, None without one)}]}],
    "differences": the seed checks not reproduced that are not errata, "errata": the
    seed checks with an erratum (both as check records with their "experiment"),
    "provenance_differences": [{"experiment", "field", "experiment_value",
    "run_value"}], "totals": the sums of the experiments' numbers}. The unreproduced
    seed claims are the differences and the unreproduced errata.

    outcomes: the run's outcomes, one per experiment, their folders OUT/ID in one OUT.
    run: the run's record with the keys `RUN_FIELDS`: "size" (one of `SIZES`),
    "only" (the --only pattern or None), "command" (the command line), "started_utc"
    (ISO 8601 with its time zone), "wall_seconds" [s] and the environment fields
    `ENVIRONMENT` of `reachkit.report.provenance.provenance`.

    Raises TypeError for outcomes that are not ExperimentOutcome objects or a run
    field of the wrong type, ValueError for two outcomes of one experiment, folders
    in different output folders, or a run field that is missing or out of range.
    """
    return _summary(_inputs(outcomes, run))


def render_html(outcomes: Sequence[ExperimentOutcome], run: Mapping) -> str:
    """The report as one self-contained HTML5 page (figures embedded as base64 PNG).

    Arguments and errors as `summary`; also ValueError for an experiment id whose
    anchor is another heading's (e.g. "errata"), OSError for an unreadable figure.
    """
    return m.to_html(TITLE, _blocks(_inputs(outcomes, run)))


def render_markdown(outcomes: Sequence[ExperimentOutcome], run: Mapping) -> str:
    """The report as GitHub-flavoured Markdown, figures linked relative to OUT
    (``ID/figure.png``). Arguments and errors as `render_html`."""
    return m.to_markdown(_blocks(_inputs(outcomes, run)))


def _write(path: Path, text: str) -> Path:
    """Write `text` to `path` through a temporary file, so that a reader never sees a
    half-written document."""
    temporary = path.with_name(f".{path.name}.tmp")
    temporary.write_text(text, encoding="utf-8")
    os.replace(temporary, path)
    return path


def write_report(outcomes: Sequence[ExperimentOutcome], out_dir: Path, run: Mapping) -> ReportFiles:
    """Write ``out_dir/report.html``, ``report.md`` and ``summary.json`` (see the module).

    Cheap (it reads the outcomes' provenance.json and figures, runs nothing) and
    idempotent: the same outcomes and run give the same files, so it may be called
    after every experiment. outcomes, run: as `summary`; every outcome's folder must
    be ``out_dir/ID`` (the Markdown links its figures relative to out_dir).

    Raises ValueError for an outcome whose folder is not in out_dir, and as `summary`
    and `render_html` otherwise.
    """
    out_dir = Path(out_dir)
    inputs = _inputs(outcomes, run)
    if inputs.root is not None and inputs.root != out_dir.resolve():
        raise ValueError(
            f"the outcomes' folders are in {inputs.root}, not in the report's folder {out_dir}"
        )
    out_dir.mkdir(parents=True, exist_ok=True)
    blocks = _blocks(inputs)
    data = json.dumps(_summary(inputs), indent=2, allow_nan=False) + "\n"
    return ReportFiles(
        html=_write(out_dir / HTML_FILE, m.to_html(TITLE, blocks)),
        markdown=_write(out_dir / MARKDOWN_FILE, m.to_markdown(blocks)),
        summary=_write(out_dir / SUMMARY_FILE, data),
    )
