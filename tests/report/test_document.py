"""The report documents (report.html, report.md, summary.json) of hand-made outcomes.

report.html is parsed with the standard library's HTML parser; report.md is rendered
by markdown-it (CommonMark with GitHub's tables, rich's Markdown engine) and the
result parsed the same way, so both documents are held to the same content checks.
"""

from __future__ import annotations

import base64
import json
import struct
import zlib
from collections import defaultdict
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from markdown_it import MarkdownIt

from reachkit.experiments import invariant, seed
from reachkit.report import ExperimentOutcome, document, render_html, summary, write_report
from reachkit.report import _markup as m
from reachkit.report.checks import check_record, format_requirement, format_value
from reachkit.report.provenance import environment

#: Text that HTML and Markdown would both read as markup if it were not escaped.
NASTY = "error < 1 mm & <b>bold</b> | *not emphasis* _x_ `code` [a](http://x) &amp;"

ENVIRONMENT = {
    "reachkit": "9.9.9",
    "git": {"commit": "a" * 40, "dirty": False},
    "source_sha256": "5" * 64,
    "python": "3.11.7",
    "jax": "0.4.35",
    "jax_backend": "cpu",
    "numpy": "2.0.0",
    "platform": {"platform": "Linux-6.1-x86_64", "machine": "x86_64", "processors": 2},
}
RUN = {
    "size": "quick",
    "only": "nf-*",
    "command": "reachkit reproduce --quick --only 'nf-*' --out OUT",
    "started_utc": "2025-03-04T05:06:07+00:00",
    "wall_seconds": 75.0,
    **ENVIRONMENT,
}
#: The sections of the report, by their headings.
SUMMARY, EXPERIMENTS = document.SUMMARY, document.EXPERIMENTS
DIFFERENCES, ERRATA, PROVENANCE = document.DIFFERENCES, document.ERRATA, document.PROVENANCE


def png(rgb: tuple[int, int, int]) -> bytes:
    """A valid 1x1 PNG of one colour."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = struct.pack(">I", zlib.crc32(kind + data))
        return struct.pack(">I", len(data)) + kind + data + crc

    header = struct.pack(">IIBBBBB", 1, 1, 8, 2, 0, 0, 0)
    pixels = zlib.compress(b"\x00" + bytes(rgb))
    return (
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", pixels) + chunk(b"IEND", b"")
    )


def outcome(root: Path, experiment_id: str, group: str, **fields) -> ExperimentOutcome:
    folder = root / experiment_id
    defaults = {
        "title": f"Title of {experiment_id}",
        "seed": f"seed-paper, section 1, Fig. {len(experiment_id)}",
        "description": f"What {experiment_id} shows, in a sentence or two. " * 3,
        "checks": [],
        "figures": [],
        "seconds": 12.5,
    }
    return ExperimentOutcome(
        id=experiment_id,
        group=group,
        size="quick",
        folder=folder,
        arrays=folder / "arrays.npz",
        provenance=folder / "provenance.json",
        **{**defaults, **fields},
    )


def write_figures(folder: Path, names: list[str], shade: int) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, name in enumerate(names):
        path = folder / name
        path.write_bytes(png((shade, 10 * i, 200)))
        paths.append(path)
    return paths


def write_provenance(folder: Path, **changes) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    record = {
        "experiment": folder.name,
        **ENVIRONMENT,
        **changes,
        "options": {"size": "quick", "parameters": {"n": 3}},
        "started_utc": "2025-03-04T05:06:10+00:00",
        "wall_seconds": 12.5,
    }
    (folder / "provenance.json").write_text(json.dumps(record))


@pytest.fixture(scope="module")
def out(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("report") / "OUT"


@pytest.fixture(scope="module")
def outcomes(out) -> list[ExperimentOutcome]:
    """One outcome of every status, in five groups, given out of the report's order."""
    mixed = [
        invariant("reach error [mm]", "largest error <= 1 mm", 0.5, "<=", 1.0),
        invariant("energy balance", "energy is conserved to 1e-9", 1e-3, "<=", 1e-9, note="n1"),
        seed("straight paths", "the seed: paths are straight", 0.2, "<=", 1.0),
        seed("peak speed", NASTY, 3.0, "==", 0.1, expected=2.0, note="ours peaks later: why"),
        seed(
            "Table 2 mass matrix",
            "Table 2: M11 = 0.5 kg m^2",
            1.0,
            "==",
            1e-3,
            expected=0.5,
            note="M11 = I1 + I2 + m2 l1^2 from Table 1 gives 1.0",
            erratum="Table 2 prints half of M: M11 is 1.0, not 0.5",
        ),
        seed(
            "Table 3 beta",
            "beta printed as 2",
            2.0,
            "in range",
            (1.9, 2.1),
            note="the derivation agrees",
            erratum="Table 3's beta is right; its caption names the wrong axis",
        ),
    ]
    passing = [invariant("finite", "every state is finite", 4, "==", 0, expected=4)]
    write_provenance(out / "demo-ok")
    write_provenance(out / "nf-mixed")
    write_provenance(out / "zz-reused", git={"commit": "b" * 40, "dirty": True})
    return [
        outcome(out, "zz-reused", "zz_custom", checks=passing, reused=True),
        outcome(
            out, "nf-raised", "nori_frezza", error="Traceback (...)\nZeroDivisionError: <a> & b"
        ),
        outcome(out, "other-one", "other", checks=passing),
        outcome(
            out,
            "nf-mixed",
            "nori_frezza",
            checks=mixed,
            figures=write_figures(out / "nf-mixed", ["fig a.png", "fig_b.png"], 1),
        ),
        outcome(
            out,
            "demo-ok",
            "demo",
            checks=passing,
            figures=write_figures(out / "demo-ok", ["reaches.png"], 2),
            description=NASTY,
        ),
        outcome(out, "nf-plot", "nori_frezza", checks=passing, plot_error="ValueError: bad <axes>"),
    ]


@pytest.fixture(scope="module")
def files(outcomes, out) -> document.ReportFiles:
    return write_report(outcomes, out, RUN)


class Page(HTMLParser):
    """What a page shows, by section (the text of the last <h2>): its text, table rows
    (cells as (class, text)), images, preformatted text, links, ids; and whether its
    tags are balanced."""

    VOID = {"meta", "img", "br", "hr", "link", "input", "source"}

    def __init__(self, text: str):
        super().__init__(convert_charrefs=True)
        self.declaration, self.section = None, "(top)"
        self.open: list[tuple[str, dict, list[str]]] = []
        self.unbalanced, self.ids, self.urls, self.tags = [], [], [], []
        self.headings: list[tuple[str, str]] = []
        self.text = defaultdict(str)
        self.rows, self.images, self.pre = defaultdict(list), defaultdict(list), defaultdict(list)
        self.elements: list[tuple[str, dict, str]] = []
        self.row: list[tuple[str, str]] = []
        self.feed(text)
        self.close()

    def handle_decl(self, decl):
        self.declaration = decl

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.append(tag)
        self.ids += [attrs["id"]] if "id" in attrs else []
        self.urls += [attrs[k] for k in ("href", "src") if k in attrs]
        if tag == "img":
            self.images[self.section].append(attrs)
        if tag == "tr":
            self.row = []
        if tag not in self.VOID:
            self.open.append((tag, attrs, []))

    def handle_endtag(self, tag):
        if not self.open or self.open[-1][0] != tag:
            self.unbalanced.append(tag)
            return
        tag, attrs, parts = self.open.pop()
        text = "".join(parts)
        self.elements.append((tag, attrs, text))
        if self.open:
            self.open[-1][2].append(text)
        if tag in ("h1", "h2", "h3", "h4"):
            self.headings.append((tag, text))
        if tag == "h2":
            self.section = text
        elif tag in ("td", "th"):
            self.row.append((attrs.get("class", ""), text))
        elif tag == "tr":
            self.rows[self.section].append(self.row)
        elif tag == "pre":
            self.pre[self.section].append(text)

    def handle_data(self, data):
        self.text[self.section] += data
        if self.open:
            self.open[-1][2].append(data)

    def table_rows(self, section: str) -> dict[str, list[tuple[str, str]]]:
        """The rows of the tables of `section` by their first cell's text."""
        return {row[0][1]: row for row in self.rows[section] if row}


def markdown_page(text: str) -> Page:
    return Page(MarkdownIt("commonmark").enable("table").render(text))


@pytest.fixture(scope="module")
def pages(files) -> dict[str, Page]:
    return {
        "html": Page(files.html.read_text(encoding="utf-8")),
        "markdown": markdown_page(files.markdown.read_text(encoding="utf-8")),
    }


def figure_bytes(page_kind: str, image: dict, out: Path) -> bytes:
    """The PNG an <img> shows: decoded from its data URI (HTML), read from its relative
    link (Markdown)."""
    if page_kind == "html":
        prefix = "data:image/png;base64,"
        assert image["src"].startswith(prefix)
        return base64.b64decode(image["src"][len(prefix) :], validate=True)
    return (out / unquote(image["src"])).read_bytes()


def flat(text: str) -> str:
    """`text` with its whitespace runs as single spaces (as a browser shows it)."""
    return " ".join(text.split())


def test_the_html_is_a_self_contained_html5_page(files, pages, outcomes):
    page, text = pages["html"], files.html.read_text(encoding="utf-8")
    assert page.declaration == "DOCTYPE html" and text.startswith("<!DOCTYPE html>")
    assert '<html lang="en">' in text and '<meta charset="utf-8">' in text
    assert [x for t, _, x in page.elements if t == "title"] == [document.TITLE]
    assert not page.unbalanced and not page.open
    assert len(page.ids) == len(set(page.ids))
    assert "script" not in page.tags and "link" not in page.tags and "style" in page.tags
    for url in page.urls:
        assert not url.lower().startswith(("http:", "https:", "//", "file:")), url
        assert url.startswith(("#", "data:image/png;base64,")), url
    targets = {url[1:] for url in page.urls if url.startswith("#")}
    assert targets <= set(page.ids)
    assert {o.id for o in outcomes} | {m.anchor(DIFFERENCES), m.anchor(ERRATA)} <= targets


@pytest.mark.parametrize("kind", ["html", "markdown"])
def test_every_experiment_figure_and_check_shows_in_its_section(kind, pages, outcomes, out):
    page = pages[kind]
    summary_rows = page.table_rows(SUMMARY)
    shown = flat(page.text[EXPERIMENTS])
    check_rows = {r[1][1]: [x for _, x in r] for r in page.rows[EXPERIMENTS] if len(r) == 6}
    for o in outcomes:
        assert o.id in summary_rows and (m.anchor(o.id)) in {m.anchor(x) for _, x in page.headings}
        for text in (o.title, o.seed, o.description):
            assert flat(text) in shown, text
        for check in o.checks:
            assert check_rows[check.name][1:] == [
                check.name,
                check.claim,
                format_value(check.measured),
                format_requirement(check),
                check.note,
            ]
    shown = [figure_bytes(kind, image, out) for image in page.images[EXPERIMENTS]]
    assert shown == [p.read_bytes() for o in _in_report_order(outcomes) for p in o.figures]


def _in_report_order(outcomes):
    groups = ["demo", "nori_frezza", "zz_custom", "other"]
    return sorted(outcomes, key=lambda o: groups.index(o.group))


@pytest.mark.parametrize("kind", ["html", "markdown"])
def test_every_status_shows_in_the_summary_and_its_section(kind, pages, outcomes):
    page = pages[kind]
    rows = page.table_rows(SUMMARY)
    expected = {
        "demo-ok": ("passed", "pass"),
        "nf-mixed": ("FAILED invariants", "fail"),
        "nf-raised": ("raised", "fail"),
        "nf-plot": ("figures FAILED", "fail"),
        "zz-reused": ("reused", "pass"),
        "other-one": ("passed", "pass"),
    }
    for experiment_id, (word, style) in expected.items():
        assert rows[experiment_id][-1] == (
            style if kind == "html" else "",
            word,
        )  # no classes in Markdown
    assert rows["nf-plot"][5][1] == "FAILED"
    raised = next(o for o in outcomes if o.id == "nf-raised")
    assert [p.rstrip("\n") for p in page.pre[EXPERIMENTS]] == [raised.error]
    assert "ValueError: bad <axes>" in page.text[EXPERIMENTS]


def test_html_status_cells_carry_a_class_and_a_word(pages):
    styled = [(a["class"], x) for t, a, x in pages["html"].elements if t == "td" and "class" in a]
    assert styled and all(cls in m.STYLES and text.strip() for cls, text in styled)
    words = {text for _, text in styled}
    assert {"PASS", "FAIL", "reproduced", "NOT reproduced", "NOT reproduced; seed erratum"} <= words


@pytest.mark.parametrize("kind", ["html", "markdown"])
def test_markup_in_texts_is_shown_as_text(kind, pages):
    page = pages[kind]
    assert "b" not in page.tags and page.text[SUMMARY]
    assert NASTY in page.text[EXPERIMENTS] and NASTY in page.text[DIFFERENCES]
    assert "http://x" not in page.urls


@pytest.mark.parametrize("kind", ["html", "markdown"])
def test_differences_list_the_unreproduced_claims_that_are_not_errata(kind, pages):
    rows = pages[kind].rows[DIFFERENCES]
    listed = [[text for _, text in row] for row in rows[1:]]
    assert listed == [["nf-mixed", "peak speed", NASTY, "3", "= 2 +- 0.1", "ours peaks later: why"]]
    assert "Table 2" not in pages[kind].text[DIFFERENCES]


@pytest.mark.parametrize("kind", ["html", "markdown"])
def test_errata_show_what_is_right_the_derivation_and_the_check(kind, pages, outcomes):
    page, mixed = pages[kind], next(o for o in outcomes if o.id == "nf-mixed")
    text = flat(page.text[ERRATA])
    for check in mixed.errata:
        for part in (check.erratum, check.note, check.name, check.claim):
            assert flat(part) in text, part
        assert f"Measured {format_value(check.measured)}" in text
    assert text.index("Table 2 prints half") < text.index("Table 3's beta is right")
    links = [a["href"] for t, a, x in page.elements if t == "a" and x == "nf-mixed"]
    assert links and all(href == "#nf-mixed" for href in links)


@pytest.mark.parametrize("kind", ["html", "markdown"])
def test_provenance_shows_the_environment_and_each_experiments_run(kind, pages):
    page = pages[kind]
    fields = {row[0][1]: row[1][1] for row in page.rows[PROVENANCE] if len(row) == 2}
    assert fields["git commit"] == "a" * 40 and fields["uncommitted changes"] == "no"
    assert fields["Python"] == "3.11.7" and fields["JAX"] == "0.4.35"
    assert fields["NumPy"] == "2.0.0" and fields["JAX backend"] == "cpu"
    assert fields["machine"] == "x86_64" and fields["size"] == "quick"
    assert fields["command"] == RUN["command"] and fields["experiments"] == "nf-*"
    rows = {row[0][1]: row for row in page.rows[PROVENANCE] if len(row) == 6}
    assert [text for _, text in rows["demo-ok"]][1:] == [
        "quick",
        "2025-03-04 05:06:10 UTC",
        "12.5 s",
        "no",
        "as this run",
    ]
    assert rows["zz-reused"][4][1] == "yes" and "git.commit" in rows["zz-reused"][5][1]
    assert [text for _, text in rows["nf-raised"]][2:] == ["", "", "no", ""]
    differing = [[x for _, x in r] for r in page.rows[PROVENANCE] if len(r) == 4]
    assert ["zz-reused", "git commit", "b" * 40, "a" * 40] in differing
    assert ["zz-reused", "uncommitted changes", "yes", "no"] in differing
    top = flat(page.text["(top)"])
    assert "Size quick" in top and "commit aaaaaaaaaaaa" in top


def test_markdown_links_its_figures_and_fits_a_terminal(files, out, pages):
    text = files.markdown.read_text(encoding="utf-8")
    images = [a["src"] for images in pages["markdown"].images.values() for a in images]
    assert "nf-mixed/fig%20a.png" in images and "demo-ok/reaches.png" in images
    assert all((out / unquote(src)).is_file() for src in images)
    fenced = False
    for line in text.splitlines():
        fenced ^= line.startswith("```")
        assert fenced or line.startswith(("|", "```")) or len(line) <= m.WIDTH, line
    headings = {m.anchor(x) for _, x in pages["markdown"].headings}
    links = {url[1:] for url in pages["markdown"].urls if url.startswith("#")}
    assert links <= headings and "nf-mixed" in links


def test_anchors_are_githubs():
    assert m.anchor("Where we differ from the seeds") == "where-we-differ-from-the-seeds"
    assert (
        m.anchor("Nori & Frezza 2005: motion primitives") == "nori--frezza-2005-motion-primitives"
    )
    assert m.anchor("nf-fig4_table5.v2") == "nf-fig4_table5v2"


def test_summary_json_round_trips_and_counts_the_outcomes(files, outcomes, out):
    data = json.loads(files.summary.read_text())
    assert data == summary(outcomes, RUN)
    assert [g["group"] for g in data["groups"]] == ["demo", "nori_frezza", "zz_custom", "other"]
    assert data["groups"][1]["title"] == "Nori & Frezza 2005: motion primitives"
    assert data["groups"][2]["title"] == "zz_custom"
    entries = {e["id"]: e for g in data["groups"] for e in g["experiments"]}
    mixed = entries["nf-mixed"]
    assert mixed["status"] == "FAILED invariants" and mixed["invariants"] == {
        "passed": 1,
        "total": 2,
    }
    assert mixed["seed_claims"] == {"reproduced": 2, "not_reproduced": 2} and mixed["errata"] == 2
    assert mixed["figures"] == ["nf-mixed/fig a.png", "nf-mixed/fig_b.png"]
    assert mixed["provenance"]["options"] == {"size": "quick", "parameters": {"n": 3}}
    assert entries["nf-raised"]["provenance"] is None
    assert entries["nf-raised"]["error"].endswith("ZeroDivisionError: <a> & b")
    by_id = {o.id: o for o in outcomes}
    for experiment_id, entry in entries.items():
        assert entry["checks"] == [check_record(c) for c in by_id[experiment_id].checks]
    assert [(d["experiment"], d["name"]) for d in data["differences"]] == [
        ("nf-mixed", "peak speed")
    ]
    assert [d["name"] for d in data["errata"]] == ["Table 2 mass matrix", "Table 3 beta"]
    assert {d["field"] for d in data["provenance_differences"]} == {"git.commit", "git.dirty"}
    totals = data["totals"]
    assert totals["experiments"] == 6 and totals["passed"] == 3 and totals["raised"] == 1
    assert totals["invariants"] == {"passed": 5, "total": 6} and totals["errata"] == 2


def test_writing_again_gives_the_same_files(files, outcomes, out):
    before = [p.read_bytes() for p in (files.html, files.markdown, files.summary)]
    again = write_report(outcomes, out, RUN)
    assert again == files
    assert [p.read_bytes() for p in (again.html, again.markdown, again.summary)] == before
    assert not list(out.glob(".*.tmp"))


def test_reversed_outcomes_keep_the_group_order(outcomes):
    forward, backward = summary(outcomes, RUN), summary(outcomes[::-1], RUN)
    assert [g["group"] for g in forward["groups"]] == [g["group"] for g in backward["groups"]]


def test_an_empty_run_has_a_report(tmp_path):
    files = write_report([], tmp_path, RUN)
    page = Page(files.html.read_text(encoding="utf-8"))
    assert "0 experiments" in page.text[SUMMARY] and not page.unbalanced
    assert json.loads(files.summary.read_text())["totals"]["experiments"] == 0


def test_a_missing_figure_and_an_unreadable_provenance_are_reported(tmp_path):
    lost = outcome(tmp_path, "nf-lost", "nori_frezza", figures=[tmp_path / "nf-lost" / "gone.png"])
    (tmp_path / "nf-lost").mkdir()
    (tmp_path / "nf-lost" / "provenance.json").write_text("{ cut short")
    files = write_report([lost], tmp_path, RUN)
    html_page = Page(files.html.read_text(encoding="utf-8"))
    markdown = markdown_page(files.markdown.read_text(encoding="utf-8"))
    spans = [(a.get("class"), x) for t, a, x in html_page.elements if t == "span"]
    assert ("fail", "figure missing") in spans and not html_page.images
    assert "figure missing: nf-lost/gone.png" in flat(markdown.text[EXPERIMENTS])
    entry = json.loads(files.summary.read_text())["groups"][0]["experiments"][0]
    assert entry["figures"] == ["nf-lost/gone.png"] and entry["provenance"] is None


def test_the_environment_fields_are_the_provenances():
    assert document.ENVIRONMENT == tuple(environment())


@pytest.mark.parametrize(
    ("change", "error", "message"),
    [
        ({"size": "huge"}, ValueError, "size must be one of"),
        ({"wall_seconds": -1.0}, ValueError, "wall_seconds"),
        ({"wall_seconds": "1"}, TypeError, "wall_seconds"),
        ({"started_utc": "2025-03-04T05:06:07"}, ValueError, "time zone"),
        ({"started_utc": "yesterday"}, ValueError, "ISO 8601"),
        ({"only": 3}, TypeError, "'only'"),
        ({"git": "abc"}, TypeError, "'git'"),
    ],
)
def test_a_wrong_run_record_is_refused(outcomes, change, error, message):
    with pytest.raises(error, match=message):
        summary(outcomes, {**RUN, **change})


def test_a_run_record_without_a_field_is_refused(outcomes):
    with pytest.raises(ValueError, match="lacks \\['numpy'\\]"):
        summary(outcomes, {k: v for k, v in RUN.items() if k != "numpy"})


def test_wrong_outcomes_are_refused(outcomes, out, tmp_path):
    with pytest.raises(TypeError, match="ExperimentOutcome"):
        summary([*outcomes, "nf-fig2"], RUN)
    with pytest.raises(ValueError, match="one outcome"):
        summary([outcomes[0], outcomes[0]], RUN)
    elsewhere = outcome(tmp_path, "elsewhere", "demo")
    with pytest.raises(ValueError, match="one output folder"):
        summary([outcomes[0], elsewhere], RUN)
    with pytest.raises(ValueError, match="not in the report's folder"):
        write_report([elsewhere], out, RUN)
    with pytest.raises(ValueError, match="anchor"):
        render_html([outcome(out, "errata", "demo")], RUN)


# -- properties -------------------------------------------------------------------------

#: A check: its kind, whether it passes and (for a seed check) whether it has an erratum.
checks_strategy = st.lists(
    st.tuples(st.sampled_from(["invariant", "seed"]), st.booleans(), st.booleans()), max_size=6
)
outcome_strategy = st.tuples(
    st.sampled_from(["demo", "nori_frezza", "other", "zz"]),
    checks_strategy,
    st.booleans(),  # raised
    st.booleans(),  # plotting raised
    st.booleans(),  # reused
)


def _random_outcome(root: Path, index: int, spec) -> ExperimentOutcome:
    group, specs, raised, plot_failed, reused = spec
    checks = []
    for i, (kind, passes, erratum) in enumerate(specs):
        measured = 0.0 if passes else 2.0
        if kind == "invariant":
            checks.append(invariant(f"c{i}", "claim", measured, "<=", 1.0))
        else:
            text = "the seed prints x; y is right" if erratum else ""
            checks.append(seed(f"c{i}", "claim", measured, "<=", 1.0, erratum=text))
    return outcome(
        root,
        f"e{index}",
        group,
        checks=[] if raised else checks,
        error="Traceback" if raised else None,
        plot_error="ValueError: x" if plot_failed else None,
        reused=reused,
    )


@settings(max_examples=60, deadline=None)
@given(st.lists(outcome_strategy, max_size=5))
def test_summary_counts_are_the_sums_and_nothing_is_lost(out, specs):
    outcomes = [_random_outcome(out, i, spec) for i, spec in enumerate(specs)]
    data = summary(outcomes, RUN)
    assert json.loads(json.dumps(data, allow_nan=False)) == data
    entries = {e["id"]: e for g in data["groups"] for e in g["experiments"]}
    assert sorted(entries) == sorted(o.id for o in outcomes)
    totals = data["totals"]
    assert totals["experiments"] == len(outcomes)
    assert totals["passed"] + totals["failed"] == len(outcomes)
    assert totals["passed"] == sum(o.passed for o in outcomes)
    assert totals["invariants"]["total"] == sum(len(o.invariants) for o in outcomes)
    failed = sum(len(o.failed_invariants) for o in outcomes)
    assert totals["invariants"]["passed"] == totals["invariants"]["total"] - failed
    seeds = sum(len(o.seed_checks) for o in outcomes)
    unreproduced = {(o.id, c.name) for o in outcomes for c in o.unreproduced}
    assert totals["seed_claims"] == {
        "reproduced": seeds - len(unreproduced),
        "not_reproduced": len(unreproduced),
    }
    differences = [(d["experiment"], d["name"]) for d in data["differences"]]
    errata = [(d["experiment"], d["name"]) for d in data["errata"] if not d["passed"]]
    assert len(differences) + len(errata) == len(unreproduced)
    assert set(differences) | set(errata) == unreproduced
    assert totals["errata"] == len(data["errata"]) == sum(len(o.errata) for o in outcomes)
    assert all(d["erratum"] for d in data["errata"]) and not any(
        d["erratum"] for d in data["differences"]
    )
    for o in outcomes:
        assert entries[o.id]["checks"] == [check_record(c) for c in o.checks]
        assert entries[o.id]["status"] == document.status(o)


#: Text full of what HTML and Markdown read as markup: single characters and whole
#: constructs (tags, entities, links, list items, quotes, headings, code fences).
MARKUP_PIECES = [*"ab 1.<>&|*_`~[]()#-+=!\\:;\n", "<b>", "</a>", "<!-- c -->", "&amp;"]
MARKUP_PIECES += ["&#35;", "**x**", "_y_", "`x`", "[a](b)", "<http://x>", " - ", " 1. ", " > "]
MARKUP_PIECES += [" # ", "\n---\n", "```", "~~s~~", "\\\n", "  \n", " === ", " | --- | "]
markup_text = (
    st.lists(st.sampled_from(MARKUP_PIECES), min_size=1, max_size=80).map("".join).filter(str.strip)
)
#: The tags the blocks of `test_any_text_survives_both_markups` may make.
PLAIN_TAGS = {"html", "head", "meta", "title", "style", "body", "main", "h2", "h3", "p", "a"}
PLAIN_TAGS |= {"table", "thead", "tbody", "tr", "th", "td", "pre", "code"}


#: 79 characters: what follows starts the paragraph's second line in the Markdown.
FULL_LINE = "a " * 39 + "a"


@settings(max_examples=80, deadline=None)
@given(markup_text)
@example(f"{'a ' * 37}| a --- | ---")  # a delimiter row: the first line a table's header
@example(f"{FULL_LINE} - item")
@example(f"{FULL_LINE} 1) item")
@example(f"{FULL_LINE} > quote")
@example(f"{FULL_LINE} ## heading")
@example(f"{FULL_LINE} ===")
@example(f"{FULL_LINE} - - -")
def test_any_text_survives_both_markups(text):
    blocks = [
        m.Heading(2, text),
        m.Paragraph((text,)),
        m.Paragraph((m.Link(text, "Q"),)),
        m.Table("", ("column",), ((text,),)),
        m.Code(text),
        m.Heading(3, "Q", anchored=True),
    ]
    for page in (Page(m.to_html("t", blocks)), markdown_page(m.to_markdown(blocks))):
        shown = {t: [flat(x) for tag, _, x in page.elements if tag == t] for t in ("h2", "p", "a")}
        assert shown == {"h2": [flat(text)], "p": [flat(text)] * 2, "a": [flat(text)]}
        assert [flat(x) for tag, _, x in page.elements if tag == "td"] == [flat(text)]
        code = [x for section in page.pre.values() for x in section]
        assert [x.rstrip("\n") for x in code] == [text.rstrip("\n")]
        assert set(page.tags) <= PLAIN_TAGS, set(page.tags) - PLAIN_TAGS
