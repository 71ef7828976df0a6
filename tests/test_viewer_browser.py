"""The viewer page in a real headless Chromium (Debian's chromium-headless-shell, driven by Playwright).

No pytest-playwright plugin (its warnings are errors here): a small fixture around
``sync_playwright()``, the OS browser through ``executable_path`` (``playwright install`` needs a
download), a fresh profile under ``tmp_path``. Skipped, with the reason, only when no browser
binary or no Playwright is present. WebGL runs in software (SwiftShader).

No test races the clock: a drawing is awaited as the page's render count going up
(:func:`wait_drawn`), and playback runs on Playwright's fake clock (``page.clock``), which the
test advances by exactly the page time it needs, so a slow machine only makes a test slower.

The helpers (:func:`launch`, :func:`open_page`, :func:`seek`, :func:`canvas_image`) also take the
screenshots of docs/viewer.md.
"""

from __future__ import annotations

import io
import json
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


def open_page(context: Any, html: Path, timeout_ms: float = 30_000, *, fake_clock: bool = False) -> Opened:
    """Open ``html`` from disk, wait for the viewer's first drawing, record its load event time.

    ``fake_clock``: install Playwright's fake clock first (it then runs with the wall clock until
    the test pauses it, :func:`pause_clock`). The clock belongs to the whole context: give such a
    page a context of its own. Its ``performance`` is the fake one, so the load time stays nan.
    """
    page = context.new_page()
    if fake_clock:
        page.clock.install()
    opened = Opened(page)
    page.on("console", lambda m: opened.errors.append(f"console {m.type}: {m.text}") if m.type == "error" else None)
    page.on("pageerror", lambda e: opened.errors.append(f"page error: {e}"))
    page.on("request", lambda r: opened.requests.append(r.url))
    page.goto(html.resolve().as_uri(), wait_until="load", timeout=timeout_ms)
    page.wait_for_function("document.body.dataset.ready === '1'", timeout=timeout_ms)
    if not fake_clock:
        opened.load_ms = float(page.evaluate("performance.getEntriesByType('navigation')[0].loadEventEnd"))
    return opened


def renders(page: Any) -> int:
    """How many times the page has drawn the 3-D scene."""
    return int(page.evaluate("sdreapfViewer.renders"))


def wait_drawn(page: Any, before: int, *, paused_clock: bool = False, timeout_ms: float = 30_000) -> None:
    """Wait until the page has drawn again since its render count was ``before``.

    The page draws on its next animation frame; on a paused fake clock that frame comes only when
    the test advances the clock, so ``paused_clock`` advances it by one frame's time first.
    """
    if paused_clock:
        page.clock.run_for(50)
    page.wait_for_function("n => sdreapfViewer.renders > n", arg=before, timeout=timeout_ms)


def pause_clock(page: Any) -> None:
    """Pause the fake clock of a page opened with ``fake_clock=True``: its time moves only by ``page.clock.run_for``."""
    page.clock.pause_at(int(page.evaluate("Date.now()")) + 1000)


def seek(page: Any, fraction: float, *, paused_clock: bool = False) -> int:
    """Move the time slider as a user does (value + input event), wait for the drawing; return the frame shown."""
    before = renders(page)
    page.eval_on_selector(
        "#slider", "(s, f) => { s.value = String(Math.round(f * Number(s.max))); s.dispatchEvent(new Event('input', { bubbles: true })); }", fraction
    )
    wait_drawn(page, before, paused_clock=paused_clock)
    return int(page.evaluate("sdreapfViewer.frame"))


def click_and_wait_drawn(page: Any, selector: str, *, paused_clock: bool = False) -> None:
    """Click ``selector`` and wait for the drawing it asks for."""
    before = renders(page)
    page.click(selector)
    wait_drawn(page, before, paused_clock=paused_clock)


def canvas_image(page: Any) -> np.ndarray:
    """RGB pixels of a screenshot of the 3-D canvas region."""
    from PIL import Image

    box = page.eval_on_selector("#view canvas", "c => { const r = c.getBoundingClientRect(); return {x: r.x, y: r.y, width: r.width, height: r.height}; }")
    png = page.screenshot(clip=box)
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)


@pytest.fixture(scope="module")
def playwright(tmp_path_factory):
    if browser_binary() is None:
        pytest.skip(f"no headless Chromium ({BROWSER}: apt-get install --no-install-recommends {BROWSER})")
    sync_api = pytest.importorskip("playwright.sync_api", reason="Playwright for Python is not installed (pip install playwright)")
    with sync_api.sync_playwright() as pw:
        yield pw


@pytest.fixture(scope="module")
def browser(playwright, tmp_path_factory):
    context = launch(playwright, tmp_path_factory.mktemp("profile"))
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
    # the same run as a folder written before drawings were recorded: its robots are drawn as their protective spheres
    older = tmp / "uav-without-drawings"
    shutil.copytree(uav, older)
    geometry = json.loads((older / "geometry.json").read_text(encoding="utf-8"))
    for entry in geometry["agents"].values():
        entry.pop("drawing", None)
    (older / "geometry.json").write_text(json.dumps(geometry), encoding="utf-8")
    return {"uav": write_page(uav), "arms": write_page(arms), "older": write_page(older)}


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
    # each robot drawn as its recorded drawing: six arms with rotors
    assert uav.page.evaluate("sdreapfViewer.bodies") == [{"name": n, "kind": "rotorcraft", "rotors": 6, "links": 0} for n in ("uav1", "uav2")]


def test_a_folder_without_drawings_draws_its_spheres(browser, viewer_pages):
    opened = open_page(browser, viewer_pages["older"])
    try:
        assert opened.errors == []
        assert [b["kind"] for b in opened.page.evaluate("sdreapfViewer.bodies")] == ["point", "point"]
        assert canvas_image(opened.page).std() > 0
    finally:
        opened.page.close()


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


def shown_time_s(page: Any) -> float:
    """The time of the frame shown (the ``t = ... s`` label under the slider)."""
    return float(page.inner_text("#time").split("=")[1].split("s")[0])


def test_play_advances_pauses_and_stops_at_the_end(playwright, viewer_pages, tmp_path):
    # On the fake clock: page time moves only by run_for, however slow the machine (at 2x speed
    # the 2-s run plays in 1 s of page time, which a loaded machine used to spend between clicks).
    # The clock is the context's: a context of its own, so the other pages keep the real one.
    context = launch(playwright, tmp_path / "profile")
    try:
        opened = open_page(context, viewer_pages["uav"], fake_clock=True)
        page = opened.page
        pause_clock(page)
        assert seek(page, 0.0, paused_clock=True) == 0
        n_frames = int(page.evaluate("sdreapfViewer.nFrames"))
        page.select_option("#speed", "2")
        page.click("#play")
        assert "pause" in page.inner_text("#play")
        page.clock.run_for(250)  # 250 ms of page time at 2x: 0.5 s of the run, less at most one animation frame
        frame = int(page.evaluate("sdreapfViewer.frame"))
        assert 0 < frame < n_frames - 1
        assert 0.4 <= shown_time_s(page) <= 0.5
        page.click("#play")  # pause
        assert "play" in page.inner_text("#play")
        page.clock.run_for(5_000)
        assert page.evaluate("sdreapfViewer.frame") == frame  # paused
        page.click("#play")  # resume: 1.5 s of the run left, 0.75 s of page time
        page.clock.run_for(2_000)
        assert page.evaluate("sdreapfViewer.frame") == n_frames - 1  # reached the last frame and stopped there
        assert "play" in page.inner_text("#play")
        page.click("#play")  # at the end, play starts over
        assert page.evaluate("sdreapfViewer.frame") == 0
        assert opened.errors == []
    finally:
        context.close()


def test_camera_presets_and_spheres_redraw(uav):
    page = uav.page
    seek(page, 0.0)
    free = canvas_image(page)
    click_and_wait_drawn(page, "[data-camera=top]")
    top = canvas_image(page)
    assert np.abs(top - free).mean() > 0.01
    click_and_wait_drawn(page, "#show-spheres")
    assert np.abs(canvas_image(page) - top).mean() > 0.01  # the protective spheres appear
    assert uav.errors == []


def test_arm_page_draws_links(browser, viewer_pages):
    opened = open_page(browser, viewer_pages["arms"])
    try:
        assert opened.errors == []
        assert all(u.startswith(("file:", "data:")) for u in opened.requests)
        assert opened.page.evaluate("sdreapfViewer.bodies") == [{"name": n, "kind": "planar-chain", "rotors": 0, "links": 2} for n in ("left", "right")]
        first = canvas_image(opened.page)
        assert first.std() > 0
        seek(opened.page, 1.0)
        assert np.abs(canvas_image(opened.page) - first).mean() > 0.01
        assert opened.page.is_visible("[data-camera=top].on")  # a planar run opens seen from above
    finally:
        opened.page.close()


# --- recorded link shapes (multibody robots) ----------------------------------------------------


@pytest.fixture(scope="module")
def links_pages(tmp_path_factory):
    """Pages of the carriers with arms of tests/test_shapes_results.py: 3-D with a rotorcraft part, and planar."""
    from .test_shapes_results import links_run

    tmp = tmp_path_factory.mktemp("browser-links")
    return {"spatial": write_page(links_run(tmp / "spatial")), "planar": write_page(links_run(tmp / "planar", planar=True))}


def test_a_links_page_draws_every_shape_and_the_rotorcraft(browser, links_pages):
    opened = open_page(browser, links_pages["spatial"])
    try:
        page = opened.page
        assert opened.errors == []
        assert all(u.startswith(("file:", "data:")) for u in opened.requests)
        # four recorded shapes each, and the six rotors of the vehicle part
        assert page.evaluate("sdreapfViewer.bodies") == [{"name": n, "kind": "links", "rotors": 6, "links": 4} for n in ("left", "right")]
        seek(page, 0.0)
        first = canvas_image(page)
        assert first.std() > 0
        assert page.inner_text("#hud-closest").startswith("closest shapes left.body - right.tool:")
        frame = seek(page, 0.35)
        assert frame > 0 and np.abs(canvas_image(page) - first).mean() > 0.01  # the shapes follow the frames
        assert "closest shapes left.tool - right.tool" in page.inner_text("#hud-closest")
        assert "Closest shapes there: left.tool - right.tool" in page.inner_text("#dist-note")
        before = canvas_image(page)
        click_and_wait_drawn(page, "#show-spheres")
        assert np.abs(canvas_image(page) - before).mean() > 0.01  # the protective body spheres appear
        assert opened.errors == []
    finally:
        opened.page.close()


def test_a_planar_links_page_opens_from_above(browser, links_pages):
    opened = open_page(browser, links_pages["planar"])
    try:
        assert opened.errors == []
        assert opened.page.evaluate("sdreapfViewer.bodies") == [{"name": n, "kind": "links", "rotors": 0, "links": 4} for n in ("left", "right")]
        assert opened.page.is_visible("[data-camera=top].on")
        first = canvas_image(opened.page)
        seek(opened.page, 1.0)
        assert np.abs(canvas_image(opened.page) - first).mean() > 0.01
    finally:
        opened.page.close()


# --- a big team's thinned page -----------------------------------------------------------------


@pytest.fixture(scope="module")
def thinned_page(tmp_path_factory):
    """A 16-robot formation-grid page thinned as a big team's is (4 robots in full, 12 dots)."""
    from sdreapf.viz.viewer import data

    from .test_viewer import make_run

    folder = make_run(
        tmp_path_factory.mktemp("browser-grid") / "grid", "formation-grid", "generator.agents=16", "simulation.t_final_s=0.3", "recording.every=1"
    )
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(data, "THIN_AGENTS", 9)
        patch.setattr(data, "DETAIL_AGENTS", 4)
        return write_page(folder, max_values=4000)


def test_a_thinned_page_draws_the_crowd_and_says_what_was_thinned(browser, thinned_page):
    from .test_viewer import data_of

    doc = data_of(thinned_page)
    crowd = doc["crowd"]
    opened = open_page(browser, thinned_page)
    try:
        page = opened.page
        assert opened.errors == []
        assert all(u.startswith(("file:", "data:")) for u in opened.requests)
        assert page.evaluate("sdreapfViewer.crowd") == 12
        assert page.evaluate("sdreapfViewer.bodies") == [{"name": a["name"], "kind": "rotorcraft", "rotors": 6, "links": 0} for a in doc["agents"]]
        assert page.inner_text("#thinning") == doc["thinning"]["text"]
        assert "4 drawn in full, 12 as dots" in page.inner_text("#legend")
        # a dot is at its recorded place at the crowd's frames and straight between them (in time) elsewhere
        from sdreapf.viz.viewer import decode

        path, t = decode(crowd["path"]), decode(doc["t"])
        j = len(crowd["frames"]) // 2
        a, b = crowd["frames"][j], crowd["frames"][j + 1]
        assert b - a >= 2  # a page frame between two crowd frames
        for i in (0, 11):
            np.testing.assert_allclose(page.evaluate(f"sdreapfViewer.crowdAt({i}, {a})"), path[j, i], rtol=0, atol=1e-6)
            w = (t[a + 1] - t[a]) / (t[b] - t[a])
            np.testing.assert_allclose(page.evaluate(f"sdreapfViewer.crowdAt({i}, {a + 1})"), path[j, i] + w * (path[j + 1, i] - path[j, i]), rtol=0, atol=1e-5)
        # the dots and their paths move with the slider; hiding the paths hides the crowd's too
        seek(page, 0.0)
        first = canvas_image(page)
        assert first.std() > 0
        seek(page, 1.0)
        last = canvas_image(page)
        assert np.abs(last - first).mean() > 0.01
        click_and_wait_drawn(page, "#show-paths")
        assert np.abs(canvas_image(page) - last).mean() > 0.01
        assert opened.errors == []
    finally:
        opened.page.close()
