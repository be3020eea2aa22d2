"""End to end: ``reachkit reproduce --quick --only A --only B --out DIR`` on two real
experiments, then report.html (parsed with html.parser) and summary.json against the
experiments' own files: every experiment, figure and check appears where it belongs."""

from __future__ import annotations

import base64
import json
from html.parser import HTMLParser
from pathlib import Path

import pytest
from typer.testing import CliRunner

from reachkit.cli import app
from reachkit.report import read_provenance

#: The two fastest experiments at quick size (measured with `reachkit run ID --quick`),
#: one per seed group so the report has two groups.
FAST = ("demo-nf-circle", "nf-fig4-table5")


class Page(HTMLParser):
    """The text, images and anchors of a report page, the text and images by the
    experiment whose heading (an ``h4`` holding its id) precedes them; a section
    heading (``h2``) ends an experiment."""

    def __init__(self, ids):
        super().__init__()
        self.ids = set(ids)
        self.current = None  # the experiment whose section we are in
        self.heading = None  # the text of the h4 being read, with its id attribute
        self.text = {}
        self.images = {}
        self.anchors = {}  # id attribute -> tag
        self.links = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if "id" in attrs:
            self.anchors[attrs["id"]] = tag
        if tag == "a" and "href" in attrs:
            self.links.append(attrs["href"])
        if tag == "h2":
            self.current = None
        if tag == "h4":
            self.heading = ["", attrs.get("id")]
        if tag == "img":
            self.images.setdefault(self.current, []).append(attrs["src"])

    def handle_endtag(self, tag):
        if tag == "h4" and self.heading is not None:
            text, anchor = self.heading
            if text.strip() in self.ids:
                self.current = text.strip()
                self.anchors[f"experiment:{self.current}"] = anchor
            self.heading = None

    def handle_data(self, data):
        if self.heading is not None:
            self.heading[0] += data
        self.text[self.current] = self.text.get(self.current, "") + data


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    args = ["reproduce", "--quick", "--only", FAST[0], "--only", FAST[1], "--out", str(out)]
    result = CliRunner(env={"COLUMNS": "80"}).invoke(app, args)
    return out, result


@pytest.fixture(scope="module")
def page(reproduced):
    out, _ = reproduced
    parsed = Page(FAST)
    parsed.feed((out / "report.html").read_text(encoding="utf-8"))
    parsed.close()
    return parsed


def stored(out: Path, experiment_id: str) -> tuple[list[dict], list[Path]]:
    """The check records and the figures of an experiment's own folder."""
    folder = out / experiment_id
    records = json.loads((folder / "checks.json").read_text())
    figures = [folder / name for name in read_provenance(folder)["figures"]]
    return records, figures


def test_the_terminal_shows_one_line_per_experiment_and_the_summary(reproduced):
    out, result = reproduced
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert max(map(len, lines)) <= 80
    for experiment_id in FAST:
        compact = [line for line in lines if line.startswith(f"{experiment_id} ")]
        assert len(compact) == 1 and compact[0].endswith("passed"), compact
        rows = [line for line in lines if line.startswith(f"│ {experiment_id} ")]
        assert len(rows) == 1 and "passed" in rows[0]
    assert f"report: {out / 'report.html'}" in result.output.replace("\n", "")
    assert "Invariants" not in result.output  # the full tables are the report's


def test_report_html_shows_every_experiment_figure_and_check(reproduced, page):
    out, _ = reproduced
    for experiment_id in FAST:
        anchor = page.anchors[f"experiment:{experiment_id}"]
        assert anchor and page.anchors[anchor] == "h4" and f"#{anchor}" in page.links
        records, figures = stored(out, experiment_id)
        assert records and figures
        text = page.text[experiment_id]
        for record in records:
            assert record["name"] in text and record["claim"] in text, record["name"]
        embedded = [base64.b64decode(src.split(",", 1)[1]) for src in page.images[experiment_id]]
        assert embedded == [figure.read_bytes() for figure in figures]
    sources = [src for images in page.images.values() for src in images]
    assert all(src.startswith("data:image/png;base64,") for src in sources)
    assert not [link for link in page.links if link.startswith(("http:", "https:", "//"))]


def test_summary_json_agrees_with_the_experiments_files(reproduced):
    out, _ = reproduced
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run"]["size"] == "quick" and summary["run"]["only"] == ",".join(FAST)
    assert [g["group"] for g in summary["groups"]] == ["demo", "nori_frezza"]
    listed = [e for group in summary["groups"] for e in group["experiments"]]
    assert [e["id"] for e in listed] == list(FAST)
    for entry in listed:
        records, figures = stored(out, entry["id"])
        assert entry["checks"] == records and entry["status"] == "passed"
        assert [out / path for path in entry["figures"]] == figures
        invariants = [r for r in records if r["kind"] == "invariant"]
        assert entry["invariants"] == {"passed": len(invariants), "total": len(invariants)}
        assert entry["error"] is None and entry["reused"] is False
