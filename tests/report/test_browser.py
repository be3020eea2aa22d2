"""report.html in a real browser: ``reachkit reproduce --quick --only demo-nf-circle``
writes a report, headless Chromium (Debian's ``chromium`` package, driven by
Playwright for Python) opens it offline, and the page must render every figure, log
no console error, load nothing but itself and its embedded figures, and paint a
screenshot that is not blank.

Slow set (``python -m pytest -m slow tests/report/test_browser.py``). It needs the
system Chromium (``apt-get install chromium``) and Playwright
(``pip install -e '.[browser]'``); Playwright launches the system browser
(`executable_path`), so ``playwright install`` (a browser download) is never needed.
When either is missing the tests fail saying how to install it: a skip would let the
only check that the report renders pass unseen.
"""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from reachkit.cli import app
from reachkit.report import document

pytestmark = pytest.mark.slow

#: A fast experiment at quick size (seconds) that has figures.
EXPERIMENT = "demo-nf-circle"
#: The browser window [CSS px]; the screenshot is at one device pixel per CSS pixel.
VIEWPORT = {"width": 1280, "height": 900}
#: What the page reports about each <img> once loaded.
IMAGES_JS = """() => Array.from(document.images, (img) => ({
  complete: img.complete, width: img.naturalWidth, height: img.naturalHeight,
  alt: img.alt }))"""


def chromium() -> str:
    """The system Chromium's path; fails the test, saying how to install it, without."""
    path = shutil.which("chromium")
    if path is None:
        pytest.fail(
            "the browser test needs Chromium from Debian's packages: apt-get install chromium"
        )
    return path


def sync_playwright():
    """Playwright's synchronous entry point; fails the test, saying how to install it,
    without."""
    try:
        from playwright.sync_api import sync_playwright
    except ModuleNotFoundError:
        pytest.fail("the browser test needs Playwright for Python: pip install -e '.[browser]'")
    return sync_playwright


@pytest.fixture(scope="module")
def tools():
    """The system Chromium's path and Playwright's entry point, looked for before the
    report is made."""
    return chromium(), sync_playwright()


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    """The output folder of a quick reproduce run of `EXPERIMENT`."""
    out = tmp_path_factory.mktemp("browser")
    args = ["reproduce", "--quick", "--only", EXPERIMENT, "--out", str(out)]
    result = CliRunner(env={"COLUMNS": "80"}).invoke(app, args)
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def page(tools, report):
    """What the browser saw of report.html: console messages, page errors, requests
    and failed requests, the images, the title, the full-page screenshot (PNG, saved
    as report.png beside the report) and a screenshot of each figure element."""
    executable, start = tools
    seen = {"console": [], "errors": [], "requests": [], "failed": []}
    with start() as playwright:
        browser = playwright.chromium.launch(executable_path=executable, headless=True)
        try:
            context = browser.new_context(offline=True, viewport=VIEWPORT, device_scale_factor=1)
            tab = context.new_page()
            tab.on("console", lambda m: seen["console"].append((m.type, m.text)))
            tab.on("pageerror", lambda e: seen["errors"].append(str(e)))
            tab.on("request", lambda r: seen["requests"].append(r.url))
            tab.on("requestfailed", lambda r: seen["failed"].append((r.url, r.failure)))
            url = (report / document.HTML_FILE).resolve().as_uri()
            tab.goto(url, wait_until="load")
            seen["url"] = url
            seen["title"] = tab.title()
            seen["images"] = tab.evaluate(IMAGES_JS)
            seen["figures"] = [img.screenshot() for img in tab.locator("figure img").all()]
            seen["screenshot"] = report / "report.png"
            tab.screenshot(path=seen["screenshot"], full_page=True)
            seen["height"] = tab.evaluate("() => document.documentElement.scrollHeight")
        finally:
            browser.close()
    return seen


def pixels(png: bytes | Path) -> np.ndarray:
    """An image's RGB pixels, (height, width, 3)."""
    source = io.BytesIO(png) if isinstance(png, bytes) else png
    with Image.open(source) as image:
        return np.asarray(image.convert("RGB"))


def colours(image: np.ndarray) -> int:
    """The number of distinct colours of an (height, width, 3) image."""
    return len(np.unique(image.reshape(-1, 3), axis=0))


def test_no_console_errors_and_nothing_loaded_from_elsewhere(page):
    assert [m for m in page["console"] if m[0] in ("error", "warning")] == []
    assert page["errors"] == []
    assert page["failed"] == []
    # self-contained: the page itself and data: URIs only (the context is offline)
    assert [u for u in page["requests"] if u != page["url"] and not u.startswith("data:")] == []
    assert page["title"] == document.TITLE


def test_every_figure_renders(page, report):
    summary = json.loads((report / document.SUMMARY_FILE).read_text())
    recorded = [
        f
        for group in summary["groups"]
        for experiment in group["experiments"]
        for f in experiment["figures"]
    ]
    assert summary["totals"]["figures"] == len(recorded) >= 1
    assert len(page["images"]) == len(recorded)
    for image, name in zip(page["images"], recorded, strict=True):
        assert image["complete"] and image["width"] > 0, image
        # the decoded size is the PNG's own: the browser decoded the embedded file
        assert (image["height"], image["width"]) == pixels(report / name).shape[:2], name
    for shot in page["figures"]:
        assert colours(pixels(shot)) > 1, "a figure's element painted a single colour"


def test_screenshot_is_not_blank(page):
    shot = pixels(page["screenshot"])
    assert shot.shape[1] == VIEWPORT["width"]
    assert shot.shape[0] == page["height"] >= VIEWPORT["height"]  # the full page
    assert colours(shot) > 1, "the screenshot is a single colour"
    # text, tables and figures cover part of the page: not all of it is the background
    background = shot[0, 0]
    assert 0.01 < np.mean(np.any(shot != background, axis=-1)) < 0.99
