"""The README's "What you get" block (`reachkit.report.readme`) regenerated from a
summary.json that `reachkit.report.summary` writes for hand-made outcomes: the block
between the markers replaced with the run's numbers (read back through markdown-it),
the rest of the README byte for byte as it was, a second run a no-op, and wrong
inputs refused before anything is written."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st
from markdown_it import MarkdownIt
from typer.testing import CliRunner

from reachkit.experiments import invariant, seed
from reachkit.report import ExperimentOutcome, summary
from reachkit.report import readme as rm
from reachkit.report.provenance import environment

#: A run record as `reachkit reproduce` makes it (this machine's environment), with a
#: version and commit of our own.
RUN = {
    **environment(),
    "size": "default",
    "only": None,
    "command": "reachkit reproduce --out /tmp/run",
    "started_utc": "2025-03-04T05:06:07+00:00",
    "wall_seconds": 330.0,
    "reachkit": "9.9.9",
    "git": {"commit": "c0ffee" + "0" * 34, "dirty": True},
}
HEAD = "# A project\n\nIntro text with <!-- another comment --> and `code`.\n\n## What you get\n\n"
TAIL = "\n\nHand-written text after the block.\n\n## Later section\n\nmore | text\n"
#: What each hand-made experiment's row must show: seed group title, invariants passed,
#: seed claims reproduced, not reproduced, errata, status.
EXPECTED = {
    "demo-a": ("Demonstrations (no seed)", "1/2", "0", "0", "0", "FAILED invariants"),
    "nf-b": ("Nori & Frezza 2005: motion primitives", "1/1", "1", "2", "1", "passed"),
}


def outcome(out: Path, experiment_id: str, group: str, checks, figures) -> ExperimentOutcome:
    folder = out / experiment_id
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in figures:
        (folder / name).write_bytes(f"PNG of {experiment_id}/{name}".encode())
        paths.append(folder / name)
    return ExperimentOutcome(
        id=experiment_id,
        title=f"Title of {experiment_id}",
        seed="seed-paper, Fig. 1",
        description="What it shows.",
        group=group,
        size=RUN["size"],
        folder=folder,
        checks=checks,
        figures=paths,
        arrays=folder / "arrays.npz",
        provenance=folder / "provenance.json",
        seconds=12.5,
    )


def write_results(out: Path, run: dict = RUN) -> Path:
    """A run of two experiments in two groups, and its summary.json."""
    demo = [
        invariant("reach", "error <= 1 mm", 0.5, "<=", 1.0),
        invariant("energy", "conserved", 1e-3, "<=", 1e-9),
    ]
    nf = [
        invariant("finite", "all finite", 0, "==", 0, expected=0),
        seed("straight", "paths are straight", 0.2, "<=", 1.0),
        seed("peak", "peak speed 2 m/s", 3.0, "==", 0.1, expected=2.0, note="later peak"),
        seed(
            "Table 2",
            "M11 = 0.5",
            1.0,
            "==",
            1e-3,
            expected=0.5,
            erratum="Table 2 prints half of M",
        ),
    ]
    outcomes = [
        outcome(out, "demo-a", "demo", demo, ["circle.png"]),
        outcome(out, "nf-b", "nori_frezza", nf, ["first.png", "second.png"]),
    ]
    (out / "summary.json").write_text(json.dumps(summary(outcomes, run)))
    return out


@pytest.fixture()
def results(tmp_path) -> Path:
    return write_results(tmp_path / "results")


@pytest.fixture()
def readme(tmp_path) -> Path:
    path = tmp_path / "project" / "README.md"
    path.parent.mkdir()
    path.write_text(f"{HEAD}{rm.START}\nold, hand-edited numbers\n{rm.END}{TAIL}")
    return path


def table_rows(markdown: str) -> list[list[str]]:
    """The body rows of the Markdown's tables, as markdown-it (CommonMark + GitHub
    tables) reads them: the text of each cell."""
    tokens = MarkdownIt("commonmark").enable("table").parse(markdown)
    rows, row, in_body = [], None, False
    for token in tokens:
        if token.type in ("tbody_open", "tbody_close"):
            in_body = token.type == "tbody_open"
        elif in_body and token.type == "tr_open":
            row = []
        elif in_body and token.type == "inline" and row is not None:
            row.append(token.content)
        elif in_body and token.type == "tr_close":
            rows.append(row)
            row = None
    return rows


def test_block_replaced_and_the_rest_untouched(results, readme):
    changes = rm.regenerate(results, readme, figure="nf-b")
    assert changes == rm.Changes(readme=True, figure=True)
    text = readme.read_text()
    assert text.startswith(f"{HEAD}{rm.START}\n") and text.endswith(f"\n{rm.END}{TAIL}")
    block = text[len(HEAD) + len(rm.START) : -len(TAIL) - len(rm.END)]
    assert "old, hand-edited" not in block
    assert rm.COMMAND in block
    *rows, totals = table_rows(block)
    assert {r[1]: tuple(r[:1] + r[2:]) for r in rows} == EXPECTED
    assert totals == ["all", "2 experiments", "2/3", "1", "2", "1", "1 passed, 1 failed"]
    assert "```\nreachkit reproduce --out /tmp/run\n```" in block
    flat = " ".join(block.split())  # the paragraphs are wrapped at 80 columns
    assert "default-size run (all 2 rows): reachkit 9.9.9, commit c0ffee000000 with" in flat
    # the figure: the experiment's first one, copied beside the README and linked to
    copy = readme.parent / rm.FIGURE
    assert copy.read_bytes() == (results / "nf-b" / "first.png").read_bytes()
    assert "![nf-b/first.png: Title of nf-b](docs/figures/what-you-get.png)" in block


def test_running_twice_changes_nothing(results, readme):
    rm.regenerate(results, readme, figure="nf-b")
    copy = readme.parent / rm.FIGURE
    before = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in (readme, copy)}
    assert rm.regenerate(results, readme, figure="nf-b") == rm.Changes(False, False)
    assert {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in (readme, copy)} == before


def test_named_figure_and_fewer_rows(results, readme):
    rm.regenerate(results, readme, figure="nf-b/second.png", rows=1)
    copy = readme.parent / rm.FIGURE
    assert copy.read_bytes() == (results / "nf-b" / "second.png").read_bytes()
    block = readme.read_text()
    assert [r[1] for r in table_rows(block)] == ["demo-a", "2 experiments"]
    assert "(the first 1 of 2 rows)" in block


@pytest.mark.parametrize(
    "text, message",
    [
        ("# no markers at all\n", "0 and 0"),
        (f"{rm.START}\nno end\n", "1 and 0"),
        (f"{rm.START}\n{rm.END}\n{rm.START}\n{rm.END}\n", "2 and 2"),
        (f"{rm.END}\nreversed\n{rm.START}\n", "comes before"),
    ],
)
def test_wrong_markers_are_refused_and_nothing_is_written(results, readme, text, message):
    readme.write_text(text)
    with pytest.raises(ValueError, match=message):
        rm.regenerate(results, readme, figure="nf-b")
    assert readme.read_text() == text
    assert not (readme.parent / rm.FIGURE).exists()


def test_wrong_inputs_are_refused(tmp_path, results, readme):
    with pytest.raises(ValueError, match="no summary.json .* run `reachkit reproduce"):
        rm.regenerate(tmp_path / "empty", readme)
    with pytest.raises(ValueError, match=re.escape("'nf-zz' is not in this run; it has")):
        rm.regenerate(results, readme, figure="nf-zz")
    with pytest.raises(ValueError, match="nf-b has no figure third.png; its figures"):
        rm.regenerate(results, readme, figure="nf-b/third.png")
    with pytest.raises(ValueError, match="rows must be a whole number >= 1, got 0"):
        rm.regenerate(results, readme, figure="nf-b", rows=0)
    (results / "nf-b" / "first.png").unlink()
    with pytest.raises(ValueError, match="first.png is missing"):
        rm.regenerate(results, readme, figure="nf-b")
    quick = write_results(tmp_path / "quick", {**RUN, "size": "quick"})
    with pytest.raises(ValueError, match="records a quick run"):
        rm.regenerate(quick, readme, figure="nf-b")
    (quick / "summary.json").write_text(json.dumps({"run": {}, "groups": [], "totals": {}}))
    with pytest.raises(ValueError, match="run lacks 'size'"):
        rm.regenerate(quick, readme)
    assert "old, hand-edited numbers" in readme.read_text()


def test_command_line(results, readme):
    args = [str(results), "--readme", str(readme), "--figure", "nf-b"]
    first = CliRunner().invoke(rm.app, args)
    assert first.exit_code == 0, first.output
    assert "block:" in first.output and "rewritten" in first.output
    again = CliRunner().invoke(rm.app, args)
    assert again.exit_code == 0 and again.output.count("unchanged") == 2, again.output
    readme.write_text("no markers\n")
    failed = CliRunner().invoke(rm.app, args)
    assert failed.exit_code == 1 and "marker" in failed.output, failed.output


_NO_MARKER = st.text().filter(lambda s: "<!--" not in s)


@given(head=_NO_MARKER, old=_NO_MARKER, tail=_NO_MARKER, body=_NO_MARKER)
def test_replace_block_keeps_the_outside_and_is_idempotent(head, old, tail, body):
    text = f"{head}{rm.START}{old}{rm.END}{tail}"
    once = rm.replace_block(text, body)
    assert once == f"{head}{rm.START}\n{body.strip()}\n{rm.END}{tail}"
    assert rm.replace_block(once, body) == once


def test_the_readme_holds_a_generated_block():
    """The repository's README: one pair of markers around a block the command wrote,
    whose figure is in the tree."""
    root = Path(__file__).resolve().parents[2]
    text = (root / "README.md").read_text(encoding="utf-8")
    rm.replace_block(text, "")  # raises unless the markers are right
    generated = text.split(rm.START)[1].split(rm.END)[0]
    assert generated.lstrip().startswith(f"<!-- Written by `{rm.COMMAND}")
    assert (root / rm.FIGURE).read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
