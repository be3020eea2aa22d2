"""The markup of the report documents: a few kinds of block and their two renderings.

A document is a flat list of blocks (`Heading`, `Paragraph`, `Table`, `Image`,
`Code`) whose text is made of inline parts (plain text, a `Link` to an anchored
heading, `Styled` status text). `to_html` renders it as one self-contained HTML5
page (an inline stylesheet, figures embedded as ``data:`` URIs, no script, nothing
loaded from elsewhere); `to_markdown` as GitHub-flavoured Markdown whose paragraphs
are wrapped for an 80-column terminal. Both escape every text: what a reader sees is
the text as given.

An anchored heading's anchor is the slug GitHub gives it (`anchor`), so the same
links work in the HTML page and in the Markdown on a code-hosting site.
"""

from __future__ import annotations

import base64
import html
import re
import textwrap
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

#: The width the Markdown's paragraphs are wrapped to (tables and code are not).
WIDTH = 80
#: The styles of status text, which are the CSS classes of the HTML.
STYLES = ("pass", "fail", "not-reproduced")


@dataclass(frozen=True)
class Link:
    """`text` linking to the anchored heading whose text is `heading`."""

    text: str
    heading: str


@dataclass(frozen=True)
class Styled:
    """Status text (a word, not colour alone) shown in one of `STYLES`."""

    text: str
    style: str

    def __post_init__(self):
        if self.style not in STYLES:
            raise ValueError(f"a style must be one of {STYLES}, got {self.style!r}")


#: Inline text: plain text, a link or status text.
Inline = str | Link | Styled


@dataclass(frozen=True)
class Heading:
    """A heading of `level` 1-6; an anchored one is the target of links (`anchor`)."""

    level: int
    text: str
    anchored: bool = False

    def __post_init__(self):
        if self.level not in range(1, 7):
            raise ValueError(f"a heading's level must be 1 to 6, got {self.level!r}")


@dataclass(frozen=True)
class Paragraph:
    parts: tuple[Inline, ...]


@dataclass(frozen=True)
class Table:
    """A table with a header row; one inline part per cell, `caption` above it."""

    caption: str
    header: tuple[str, ...]
    rows: tuple[tuple[Inline, ...], ...]

    def __post_init__(self):
        for row in self.rows:
            if len(row) != len(self.header):
                raise ValueError(
                    f"a row of table {self.caption!r} has {len(row)} cells, its header "
                    f"{len(self.header)}: {row!r}"
                )


@dataclass(frozen=True)
class Image:
    """The PNG file `path`, linked from the Markdown as `link` (relative to its folder)."""

    path: Path
    link: str
    caption: str


@dataclass(frozen=True)
class Code:
    """Preformatted text (a traceback), shown as it is."""

    text: str


Block = Heading | Paragraph | Table | Image | Code


def anchor(text: str) -> str:
    """The anchor GitHub gives a heading `text`: lower case, punctuation other than
    "-" and "_" removed, spaces as "-"."""
    return re.sub(r"[^\w\- ]", "", text.lower()).replace(" ", "-")


def check_anchors(blocks: Sequence[Block]) -> None:
    """Raise ValueError when an anchored heading's anchor is empty or another heading's
    too (a link to it would be ambiguous, and GitHub would renumber it)."""
    counts = Counter(anchor(b.text) for b in blocks if isinstance(b, Heading))
    for block in blocks:
        if isinstance(block, Heading) and block.anchored:
            slug = anchor(block.text)
            if not slug or counts[slug] > 1:
                raise ValueError(
                    f"the heading {block.text!r} needs an anchor of its own, but its anchor "
                    f"{slug!r} is {'empty' if not slug else 'the anchor of another heading'}"
                )


# -- HTML ---------------------------------------------------------------------------

CSS = """\
body { font: 16px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif;
  color: #1b1b1b; background: #fff; max-width: 76rem; margin: 0 auto; padding: 1rem 1.5rem; }
h1, h2, h3, h4 { line-height: 1.2; margin: 1.6em 0 0.5em; }
h2 { border-bottom: 2px solid #d0d0d0; padding-bottom: 0.2em; }
h4 { font-size: 1.1rem; font-family: ui-monospace, Menlo, Consolas, monospace; }
table { border-collapse: collapse; margin: 0.5rem 0 1.2rem; font-size: 0.9rem; }
caption { text-align: left; font-weight: 600; padding: 0.2rem 0; }
th, td { border: 1px solid #c6c6c6; padding: 0.25rem 0.5rem; text-align: left;
  vertical-align: top; }
thead th { background: #efefef; }
.pass { color: #0b5d25; background: #e3f3e8; }
.fail { color: #9b1010; background: #fbe4e1; font-weight: 700; }
.not-reproduced { color: #6b4200; background: #fdf0d8; font-weight: 600; }
figure { margin: 0.6rem 0 1rem; }
figure img { max-width: 100%; height: auto; border: 1px solid #e0e0e0; }
figcaption { font-size: 0.85rem; color: #444; }
pre { white-space: pre-wrap; overflow-wrap: anywhere; background: #f5f5f5;
  border: 1px solid #ddd; padding: 0.5rem; font-size: 0.85rem; }
a { color: #0645ad; }
@media print {
  body { max-width: none; padding: 0; font-size: 11pt; }
  a { color: inherit; text-decoration: none; }
  h2, h3, h4 { break-after: avoid; }
  figure, tr, pre { break-inside: avoid; }
  .pass, .fail, .not-reproduced, thead th { print-color-adjust: exact;
    -webkit-print-color-adjust: exact; }
}
"""


def _escape(text: str) -> str:
    return html.escape(text, quote=True)


def _html_inline(part: Inline) -> str:
    match part:
        case Link(text, heading):
            return f'<a href="#{_escape(anchor(heading))}">{_escape(text)}</a>'
        case Styled(text, style):
            return f'<span class="{style}">{_escape(text)}</span>'
    return _escape(part)


def _html_cell(part: Inline) -> str:
    """A table cell; status text styles the whole cell."""
    if isinstance(part, Styled):
        return f'<td class="{part.style}">{_escape(part.text)}</td>'
    return f"<td>{_html_inline(part)}</td>"


def _html_table(table: Table) -> str:
    caption = f"<caption>{_escape(table.caption)}</caption>\n" if table.caption else ""
    header = "".join(f'<th scope="col">{_escape(h)}</th>' for h in table.header)
    rows = "\n".join(f"<tr>{''.join(_html_cell(c) for c in row)}</tr>" for row in table.rows)
    return (
        f"<table>\n{caption}<thead><tr>{header}</tr></thead>\n<tbody>\n{rows}\n</tbody>\n</table>"
    )


def _html_image(image: Image) -> str:
    data = base64.b64encode(Path(image.path).read_bytes()).decode("ascii")
    caption = _escape(image.caption)
    return (
        f'<figure><img src="data:image/png;base64,{data}" alt="{caption}">'
        f"<figcaption>{caption}</figcaption></figure>"
    )


def _html_block(block: Block) -> str:
    match block:
        case Heading(level, text, anchored):
            slug = f' id="{_escape(anchor(text))}"' if anchored else ""
            return f"<h{level}{slug}>{_escape(text)}</h{level}>"
        case Paragraph(parts):
            return f"<p>{''.join(_html_inline(p) for p in parts)}</p>"
        case Table():
            return _html_table(block)
        case Image():
            return _html_image(block)
        case Code(text):
            return f"<pre>{_escape(text)}</pre>"
    raise TypeError(f"not a block of a document: {block!r}")


def to_html(title: str, blocks: Sequence[Block]) -> str:
    """`blocks` as one self-contained HTML5 page titled `title`.

    Raises ValueError for an anchored heading whose anchor is not its own
    (`check_anchors`), OSError when an image's file cannot be read.
    """
    check_anchors(blocks)
    body = "\n".join(_html_block(b) for b in blocks)
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{_escape(title)}</title>\n<style>\n{CSS}</style>\n</head>\n"
        f"<body>\n<main>\n{body}\n</main>\n</body>\n</html>\n"
    )


# -- Markdown -----------------------------------------------------------------------

#: What would be read as markup inside a line: backslash, backtick, asterisk, tilde;
#: an underscore that is not between two letters or digits; "<" that would open a tag
#: or an autolink; "]" that would close a link; "&" that would start an entity.
_INLINE_MARKUP = re.compile(
    r"[\\`*~]|(?<![^\W_])_|_(?![^\W_])|<(?=[A-Za-z/!?])|\](?=[(\[:])|&(?=#?\w+;)"
)
#: In a link's text or an image's description every bracket is markup too.
_LINK_MARKUP = re.compile(_INLINE_MARKUP.pattern + r"|[\[\]]")
#: What would start a block at the beginning of a line: a quote, a heading, a list
#: item, a thematic break, a setext underline or a table's delimiter row (which turns
#: the line above into a table's header).
_BLOCK_START = re.compile(r"^(?:>|#{1,6}(?=\s|$)|[-+](?=\s|$)|[-|:][-|:\s]*$|=+\s*$)")
#: An ordered list item's marker at the beginning of a line ("1." or "1)").
_ORDERED_START = re.compile(r"^(\d{1,9})([.)])(?=\s|$)")


def _md_text(text: str, markup: re.Pattern = _INLINE_MARKUP) -> str:
    """`text` with its inline `markup` characters backslash-escaped."""
    return markup.sub(lambda m: "\\" + m.group(0), text)


def _md_line(line: str) -> str:
    """A line of a paragraph that cannot start a block."""
    line = _BLOCK_START.sub(lambda m: "\\" + m.group(0), line)
    return _ORDERED_START.sub(r"\1\\\2", line)


def _md_inline(part: Inline) -> str:
    match part:
        case Link(text, heading):
            return f"[{_md_text(text, _LINK_MARKUP)}](#{anchor(heading)})"
        case Styled(text, _):
            return f"**{_md_text(text)}**"
    return _md_text(part)


def _md_cell(part: Inline) -> str:
    """A table cell on one line, its "|" escaped."""
    return " ".join(_md_inline(part).split()).replace("|", "\\|")


def _md_table(table: Table) -> str:
    lines = [f"**{_md_text(table.caption)}**", ""] if table.caption else []
    lines.append(f"| {' | '.join(_md_cell(h) for h in table.header)} |")
    lines.append(f"|{'|'.join(' --- ' for _ in table.header)}|")
    lines += [f"| {' | '.join(_md_cell(c) for c in row)} |" for row in table.rows]
    return "\n".join(lines)


def _md_code(text: str) -> str:
    """A fenced code block, its fence longer than any run of backticks in `text`."""
    longest = max((len(run) for run in re.findall(r"`+", text)), default=0)
    fence = "`" * max(3, longest + 1)
    return f"{fence}\n{text.rstrip(chr(10))}\n{fence}"


def _md_block(block: Block) -> str:
    match block:
        case Heading(level, text, _):
            # every "#" escaped: a closing run of them would be dropped
            escaped = _md_text(" ".join(text.split())).replace("#", "\\#")
            return f"{'#' * level} {escaped}"
        case Paragraph(parts):
            text = "".join(_md_inline(p) for p in parts).strip()
            lines = textwrap.wrap(text, WIDTH, break_long_words=False, break_on_hyphens=False)
            return "\n".join(_md_line(line) for line in lines)
        case Table():
            return _md_table(block)
        case Image(_, link, caption):
            return f"![{_md_text(caption, _LINK_MARKUP)}]({quote(link)})"
        case Code(text):
            return _md_code(text)
    raise TypeError(f"not a block of a document: {block!r}")


def to_markdown(blocks: Sequence[Block]) -> str:
    """`blocks` as GitHub-flavoured Markdown; images as links relative to the file.

    Raises ValueError for an anchored heading whose anchor is not its own
    (`check_anchors`).
    """
    check_anchors(blocks)
    return "\n\n".join(_md_block(b) for b in blocks) + "\n"
