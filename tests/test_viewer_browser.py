"""The viewer page in a real headless Chromium (Debian's chromium-headless-shell, driven by Playwright).

No pytest-playwright plugin (its warnings are errors here): a small fixture around
``sync_playwright()``, the OS browser through ``executable_path`` (``playwright install`` needs a
download), a fresh profile under ``tmp_path``. Skipped, with the reason, only when no browser
binary or no Playwright is present. WebGL runs in software (SwiftShader).

The helpers (:func:`launch`, :func:`open_page`, :func:`seek`, :func:`canvas_image`) also take the
screenshots of docs/viewer.md.
"""

from __future__ import annotations

import io
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from sdreapf.viz.viewer import write_page

BROWSER = "chromium-headless-shell"
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"]
VIEWPORT = {"width": 1400, "height": 800}


def browser_binary() -> str | None:
    return shutil.which(BROWSER) or shutil.which("chromium") or shutil.which("chromium-browser")


def launch(pw: Any, profile: Path, viewport: dict[str, int] = VIEWPORT) -> Any:
    """A persistent Chromium context on a fresh profile (``user_data_dir``)."""
    return pw.chromium.launch_persistent_context(str(profile), executable_path=browser_binary(), args=FLAGS, headless=True, viewport=viewport)


class Opened:
    """A page and what it did: console errors, page errors, requested URLs, load time."""

    def __init__(self, page: Any):
        self.page = page
        self.errors: list[str] = []
        self.requests: list[str] = []
        self.load_ms = float("nan")


def open_page(context: Any, html: Path, timeout_ms: float = 30_000) -> Opened:
    """Open ``html`` from disk, wait for the viewer's first drawing, record its load event time."""
    page = context.new_page()
    opened = Opened(page)
    page.on("console", lambda m: opened.errors.append(f"console {m.type}: {m.text}") if m.type == "error" else None)
    page.on("pageerror", lambda e: opened.errors.append(f"page error: {e}"))
    page.on("request", lambda r: opened.requests.append(r.url))
    page.goto(html.resolve().as_uri(), wait_until="load", timeout=timeout_ms)
    page.wait_for_function("document.body.dataset.ready === '1'", timeout=timeout_ms)
    opened.load_ms = float(page.evaluate("performance.getEntriesByType('navigation')[0].loadEventEnd"))
    return opened


def seek(page: Any, fraction: float) -> int:
    """Move the time slider as a user does (value + input event); return the frame shown."""
    page.eval_on_selector(
        "#slider", "(s, f) => { s.value = String(Math.round(f * Number(s.max))); s.dispatchEvent(new Event('input', { bubbles: true })); }", fraction
    )
    page.wait_for_timeout(150)  # one animation frame draws it
    return int(page.evaluate("sdreapfViewer.frame"))


def canvas_image(page: Any) -> np.ndarray:
    """RGB pixels of a screenshot of the 3-D canvas region."""
    from PIL import Image

    box = page.eval_on_selector("#view canvas", "c => { const r = c.getBoundingClientRect(); return {x: r.x, y: r.y, width: r.width, height: r.height}; }")
    png = page.screenshot(clip=box)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    if browser_binary() is None:
        pytest.skip(f"no headless Chromium ({BROWSER}: apt-get install --no-install-recommends {BROWSER})")
    sync_api = pytest.importorskip("playwright.sync_api", reason="Playwright for Python is not installed (pip install playwright)")
    with sync_api.sync_playwright() as pw:
        context = launch(pw, tmp_path_factory.mktemp("profile"))
        try:
            yield context
        finally:
            context.close()


@pytest.fixture(scope="module")
def viewer_pages(tmp_path_factory):
    from .test_viewer import make_run

    tmp = tmp_path_factory.mktemp("browser-runs")
    uav = make_run(tmp / "uav", "paper-uav", "simulation.t_final_s=2.0")
    arms = make_run(tmp / "arms", "paper-arms-2", "simulation.t_final_s=1.0")
    return {"uav": write_page(uav), "arms": write_page(arms)}


@pytest.fixture(scope="module")
def uav(browser, viewer_pages):
    opened = open_page(browser, viewer_pages["uav"])
    yield opened
    opened.page.close()


def test_loads_without_errors_or_network(uav):
    print(f"paper-uav (2 s) page: load event at {uav.load_ms:.0f} ms")
    assert uav.errors == []
    assert uav.requests and all(u.startswith(("file:", "data:")) for u in uav.requests), uav.requests
    assert uav.page.evaluate("sdreapfViewer.nFrames") > 100
    assert uav.page.evaluate("sdreapfViewer.renders") >= 1


def test_canvas_is_not_blank(uav):
    pixels = canvas_image(uav.page)
    assert pixels.shape[0] > 300 and pixels.shape[1] > 500
    assert pixels.std() > 0
    # more than the background and a grid: the coloured bodies are drawn (blue and orange robots)
    colours = {tuple(p) for p in (pixels[::4, ::4] // 16).reshape(-1, 3)}
    assert len(colours) > 20


def test_slider_changes_the_drawing_and_the_cursors(uav):
    page = uav.page
    assert seek(page, 0.0) == 0
    before = canvas_image(page)
    dist_x = float(page.get_attribute("#dist-cursor", "x1"))
    chan_x = float(page.get_attribute("#chan-cursor", "x1"))
    time_text = page.inner_text("#time")
    frame = seek(page, 0.6)
    assert frame > 0
    after = canvas_image(page)
    assert np.abs(after - before).mean() > 0.01  # the robots moved on screen
    assert float(page.get_attribute("#dist-cursor", "x1")) > dist_x + 10
    assert float(page.get_attribute("#chan-cursor", "x1")) > chan_x + 10
    assert page.inner_text("#time") != time_text


def test_play_advances_and_camera_presets_redraw(uav):
    page = uav.page
    seek(page, 0.0)
    page.select_option("#speed", "2")
    page.click("#play")
    page.wait_for_function("sdreapfViewer.frame > 5", timeout=10_000)
    page.click("#play")  # pause
    frame = page.evaluate("sdreapfViewer.frame")
    page.wait_for_timeout(200)
    assert page.evaluate("sdreapfViewer.frame") == frame  # paused
    free = canvas_image(page)
    page.click("[data-camera=top]")
    page.wait_for_timeout(150)
    top = canvas_image(page)
    assert np.abs(top - free).mean() > 0.01
    page.click("#show-spheres")
    page.wait_for_timeout(150)
    assert np.abs(canvas_image(page) - top).mean() > 0.01  # the protective spheres appear
    assert uav.errors == []


def test_arm_page_draws_links(browser, viewer_pages):
    opened = open_page(browser, viewer_pages["arms"])
    try:
        assert opened.errors == []
        assert all(u.startswith(("file:", "data:")) for u in opened.requests)
        first = canvas_image(opened.page)
        assert first.std() > 0
        seek(opened.page, 1.0)
        assert np.abs(canvas_image(opened.page) - first).mean() > 0.01
        assert opened.page.is_visible("[data-camera=top].on")  # a planar run opens seen from above
    finally:
        opened.page.close()
