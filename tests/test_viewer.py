"""The offline viewer page, the index page and the video of any run (no browser here: tests/test_viewer_browser.py)."""

from __future__ import annotations

import json
import re
import shutil
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from sdreapf.config.scenario import load_scenario
from sdreapf.errors import InputError
from sdreapf.experiments.runner import run_scenario
from sdreapf.models.planar_arm import PlanarArmParams, link_points
from sdreapf.results.files import load_results
from sdreapf.viz.common import distance_view
from sdreapf.viz.viewer import decode, page_data, render_page, write_index, write_page
from sdreapf.viz.viewer.data import MAX_FRAMES, encode, frame_indices

from .helpers import run_cli

MB = 1_000_000


def make_run(folder: Path, scenario: str, *overrides: str) -> Path:
    """Run a shipped scenario into ``folder`` (its geometry.json records each robot's drawing)."""
    run_scenario(load_scenario(scenario, list(overrides)), folder)
    return folder


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """paper-uav in full (4001 samples), a 16-robot circle swap (1 s), paper-arms-2 (1 s)."""
    tmp = tmp_path_factory.mktemp("viewer")
    return {
        "uav": make_run(tmp / "uav", "paper-uav"),
        "swap16": make_run(tmp / "swap16", "circle-swap", "generator.agents=16", "simulation.t_final_s=1.0"),
        "arms": make_run(tmp / "arms", "paper-arms-2", "simulation.t_final_s=1.0"),
    }


@pytest.fixture(scope="module")
def pages(runs):
    return {name: write_page(folder) for name, folder in runs.items()}


class _Refs(HTMLParser):
    """Every tag, its URL-valued attributes, and whether each script is inline."""

    def __init__(self):
        super().__init__()
        self.tags: list[str] = []
        self.urls: list[str] = []
        self.scripts: list[dict[str, str | None]] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        a = dict(attrs)
        for key in ("src", "href", "srcset", "data", "poster", "action"):
            if a.get(key):
                self.urls.append(str(a[key]))
        if tag == "script":
            self.scripts.append(a)


def data_of(page: Path) -> dict:
    text = page.read_text(encoding="utf-8")
    found = re.search(r'<script type="application/json" id="sdreapf-data">(.*?)</script>', text, re.S)
    assert found is not None
    return json.loads(found.group(1).replace("<\\/", "</"))


def test_page_is_self_contained(pages):
    for name, page in pages.items():
        refs = _Refs()
        refs.feed(page.read_text(encoding="utf-8"))
        assert refs.urls == [], f"{name}: the page references {refs.urls}"
        assert "link" not in refs.tags and "iframe" not in refs.tags and "img" not in refs.tags
        assert len(refs.scripts) == 3 and all("src" not in s for s in refs.scripts)
        text = page.read_text(encoding="utf-8")
        assert "@import" not in text and "url(http" not in text
        assert not re.search(r"""\b(fetch|XMLHttpRequest|importScripts)\s*\(""", text.split('id="sdreapf-data"')[0] + text.split("<script>")[-1])


def test_page_sizes_within_budget(pages):
    sizes = {name: page.stat().st_size for name, page in pages.items()}
    print("page sizes (bytes):", sizes)
    assert sizes["uav"] <= 3 * MB
    assert sizes["swap16"] <= 6 * MB
    # the three.js bundle alone is ~0.53 MB: the data of these runs stays within the same order
    assert sizes["swap16"] <= 1.5 * MB


def test_data_decodes_to_the_positions_within_the_rounding(runs, pages):
    run = load_results(runs["uav"])
    doc = data_of(pages["uav"])
    frames = np.array(doc["sample_index"])
    assert doc["frames"] == frames.size <= MAX_FRAMES + 2 and doc["samples"] == run.t.size
    np.testing.assert_allclose(decode(doc["t"]), run.t[frames], rtol=1e-6)
    for entry in doc["agents"]:
        states = run.states(entry["name"])
        assert entry["kind"] == "rotorcraft" and entry["rotors"] == 6 and (entry["arm_length_m"], entry["rotor_radius_m"]) == (0.2, 0.125)
        xyz = np.column_stack([states[s][frames] for s in ("x", "y", "z")])
        att = np.column_stack([states[s][frames] for s in ("phi", "theta", "psi")])
        # position rounded to 1 mm (half a step off at most), plus float32's own rounding
        path = decode(entry["path"]).astype(float)
        assert path.shape == (frames.size, 3)
        assert np.max(np.abs(path - xyz)) <= 0.5e-3 + 1e-6
        assert entry["position"] is None  # the rotorcraft's reference point is its position
        assert np.max(np.abs(decode(entry["attitude"]) - att)) <= 0.5e-4 + 1e-6
        near = decode(entry["nearest"]).astype(float)
        centre = next(iter(run.centre_distances().values()))[frames]
        assert np.max(np.abs(near - centre)) <= 0.5e-4 + 1e-6


def test_arm_links_are_the_kinematics(runs, pages):
    run = load_results(runs["arms"])
    doc = data_of(pages["arms"])
    frames = np.array(doc["sample_index"])
    specs = {a["name"]: a for a in run.scenario["agents"]}
    for entry in doc["agents"]:
        assert entry["kind"] == "planar-chain" and entry["tool_radius_m"] == 0.025
        # paper-arms-2's links are no collision shapes (their recorded radius is 0): drawn thin, 1.5 % of the reach
        assert not entry["link_collision"] and entry["link_radius_m"] == pytest.approx(0.015)
        links = decode(entry["links"]).astype(float)
        base = specs[entry["name"]]["params"]["base_m"]
        params = PlanarArmParams(base_m=tuple(base))
        states = run.states(entry["name"])
        expect = np.array([link_points(params, np.array([states["theta1"][k], states["theta2"][k]])) for k in frames])
        assert links.shape == (frames.size, 3, 3)
        assert np.max(np.abs(links[:, :, :2] - expect)) <= 0.5e-3 + 1e-6
        assert np.all(links[:, :, 2] == 0)
        # the tip is the collision point drawn as the path
        assert np.max(np.abs(decode(entry["path"])[:, :2] - run.points(entry["name"])[frames])) <= 0.5e-3 + 1e-6
    assert doc["dim"] == 2


def test_bodies_are_the_recorded_drawings_whatever_the_model_is_called():
    from .test_figures import ROTORCRAFT, chain_run, hexarotor_run

    quad = page_data(hexarotor_run(2, drawing=ROTORCRAFT | {"rotors": 4, "arm_length_m": 0.3, "rotor_radius_m": 0.05}))
    for entry in quad["agents"]:
        assert (entry["kind"], entry["rotors"], entry["arm_length_m"], entry["rotor_radius_m"]) == ("rotorcraft", 4, 0.3, 0.05)
        assert entry["radius_m"] == 0.325  # the protective sphere is the recorded shape
    run = chain_run((0.4, 0.3, 0.2))
    doc = page_data(run)
    frames = np.array(doc["sample_index"])
    for entry in doc["agents"]:
        assert entry["model"] == "snake" and entry["kind"] == "planar-chain" and (entry["link_radius_m"], entry["tool_radius_m"]) == (0.02, 0.03)
        links = decode(entry["links"]).astype(float)
        assert links.shape == (frames.size, 4, 3)  # base, two joints and the tool of three links
        np.testing.assert_allclose(np.linalg.norm(np.diff(links[:, :, :2], axis=1), axis=2), np.tile([0.4, 0.3, 0.2], (frames.size, 1)), atol=2e-3)
        assert np.max(np.abs(links[:, -1, :2] - run.points(entry["name"])[frames])) <= 0.5e-3 + 1e-6  # the tool is the recorded point
    # the value budget counts what each drawing sends per frame: 3 (L + 1) link coordinates per chain, beside the path (3), the
    # nearest distance (1), the time (1), the minimum and its pair (2) and one pair curve: 2 x (12 + 4) + 4 = 36 for three links, 30 for two
    for lengths, per_frame in (((0.4, 0.3, 0.2), 36), ((0.5, 0.4), 30)):
        frames = page_data(chain_run(lengths, n=3001), max_values=300 * 36)["frames"]
        assert 300 * 36 // per_frame <= frames <= 300 * 36 // per_frame + 1, lengths  # + the closest approach


def test_a_folder_without_drawings_gets_a_page_of_spheres():
    from .test_figures import hexarotor_run

    doc = page_data(hexarotor_run(2, drawing=None))
    assert [(e["model"], e["kind"], e["radius_m"]) for e in doc["agents"]] == [("hexarotor", "point", 0.325)] * 2
    assert doc["distance"]["kind"] == "surface"
    assert "sdreapf-data" in render_page(doc)


def test_thinning_keeps_the_ends_and_the_closest_approach(runs):
    run = load_results(runs["uav"])
    doc = page_data(run, max_frames=50)
    k = np.array(doc["sample_index"])
    view = distance_view(run)
    assert view is not None
    closest = view.closest(run.t)
    assert closest is not None
    assert k[0] == 0 and k[-1] == run.t.size - 1 and closest[0] in k
    assert np.all(np.diff(k) > 0) and 50 <= k.size <= 51
    assert doc["distance"]["closest"]["frame"] == int(np.searchsorted(k, closest[0]))
    # the value budget thins further, never below 200 frames
    many = page_data(run, max_frames=4000, max_values=1000)
    assert len(many["sample_index"]) in (200, 201)


def test_frame_indices_edge_cases():
    assert frame_indices(0, 10).size == 0
    assert list(frame_indices(1, 10)) == [0]
    assert list(frame_indices(5, 10)) == [0, 1, 2, 3, 4]
    assert list(frame_indices(101, 3, keep=[7, 500])) == [0, 7, 50, 100]


def test_collision_cues_are_in_the_data(runs, pages):
    doc = data_of(pages["swap16"])
    dist = doc["distance"]
    assert dist["pair_count"] == 120 and len(dist["curves"]) == 1  # beyond 6 pairs: the closest pair only
    hit = dist["contact_m"] + dist["margin_m"]
    low = decode(dist["minimum"])
    summary = json.loads((runs["swap16"] / "summary.json").read_text())
    # the swap collides (docs/teams.md): the page's minimum goes below contact where the summary says
    assert summary["collision"] is True
    assert np.nanmin(low) < hit
    first = np.array(doc["sample_index"])[np.argmax(low < hit)]
    assert abs(load_results(runs["swap16"]).t[first] - summary["first_collision_s"]) <= 1.5e-3


def test_inlined_text_cannot_end_a_script_early(runs):
    doc = page_data(load_results(runs["uav"]))
    doc["title"] = "evil</script><script>alert(1)</script>"
    html = render_page(doc)
    assert html.count("</script>") == 3
    assert "evil&lt;/script&gt;" in html  # the <title>


def test_write_page_refuses_what_is_not_a_run(tmp_path):
    with pytest.raises(InputError, match="not a results folder"):
        write_page(tmp_path)
    with pytest.raises(InputError, match="holds no runs"):
        write_index(tmp_path)


def test_index_of_a_sweep(tmp_path, capsys):
    args = ["sweep", "paper-uav", "--grid", "avoidance.power=[5, 7]", "--set", "simulation.t_final_s=0.2", "--out", str(tmp_path / "sw")]
    code, _, err = run_cli(args, capsys)
    assert code == 0, err
    index = write_index(tmp_path / "sw")
    text = index.read_text(encoding="utf-8")
    assert index == tmp_path / "sw" / "index.html"
    for k in ("run-0000", "run-0001"):
        assert (tmp_path / "sw" / k / "view.html").is_file()
        assert f'href="{k}/view.html"' in text
    assert "avoidance.power" in text and "not-arrived" in text
    refs = _Refs()
    refs.feed(text)
    assert all(not re.match(r"[a-z]+://", u) for u in refs.urls)


def test_index_of_a_folder_of_runs_and_of_a_study(runs, tmp_path):
    shutil.copytree(runs["uav"], tmp_path / "group" / "a")
    shutil.copytree(runs["arms"], tmp_path / "group" / "deeper" / "b")
    (tmp_path / "group" / "notes").mkdir()
    for page in (tmp_path / "group").rglob("view.html"):
        page.unlink()
    text = write_index(tmp_path / "group", pages=False).read_text(encoding="utf-8")
    assert 'href="a/">a</a>' in text and 'href="deeper/b/">deeper/b</a>' in text and "paper-arms-2" in text
    assert not list((tmp_path / "group").rglob("view.html"))  # pages=False writes no page
    write_index(tmp_path / "group")
    assert (tmp_path / "group" / "a" / "view.html").is_file() and (tmp_path / "group" / "deeper" / "b" / "view.html").is_file()
    # a study: records under runs/*.json, one with its run folder
    study = tmp_path / "study"
    (study / "runs").mkdir(parents=True)
    shutil.copytree(runs["uav"], study / "runs" / "m0-s0")
    (study / "runs" / "m0-s0.json").write_text(json.dumps({"method": "sdre", "seed": 0, "status": "completed", "nested": {"x": 1}}))
    (study / "runs" / "m1-s0.json").write_text(json.dumps({"method": "orca", "seed": 0, "status": "unfinished"}))
    text = write_index(study).read_text(encoding="utf-8")
    assert 'href="runs/m0-s0/view.html"' in text and (study / "runs" / "m0-s0" / "view.html").is_file()
    assert ">m1-s0<" in text and "orca" in text and "nested" not in text


def test_cli_view(runs, tmp_path, capsys):
    out = tmp_path / "page.html"
    code, stdout, err = run_cli(["view", str(runs["uav"]), "--out", str(out), "--max-frames", "100"], capsys)
    assert code == 0, err
    assert stdout.strip() == str(out) and data_of(out)["frames"] <= 102
    code, _, err = run_cli(["view", str(tmp_path / "missing")], capsys)
    assert code == 2 and "not a folder" in err
    code, _, err = run_cli(["view", str(tmp_path)], capsys)
    assert code == 2 and "holds no runs" in err


def test_video_of_a_hexarotor_team(runs, tmp_path, capsys):
    from PIL import Image

    from sdreapf.viz.video import animate_run

    run = load_results(runs["uav"])
    gif = animate_run(run, tmp_path / "uav.gif", fps=4, duration_s=1.0)
    with Image.open(gif) as im:
        assert im.n_frames == 5
        im.seek(0)
        first = np.asarray(im.convert("RGB"), dtype=float)
        im.seek(4)
        last = np.asarray(im.convert("RGB"), dtype=float)
    assert first.std() > 0 and np.abs(first - last).mean() > 0  # the bodies move
    with pytest.raises(InputError, match="gif or .mp4"):
        animate_run(run, tmp_path / "uav.avi")
    with pytest.raises(InputError, match="fps"):
        animate_run(run, tmp_path / "uav.gif", fps=0)
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    code, stdout, err = run_cli(["animate", str(runs["uav"]), "--out", str(tmp_path / "uav.mp4"), "--fps", "4", "--duration", "0.75"], capsys)
    assert code == 0, err
    reader = imageio_ffmpeg.read_frames(str(tmp_path / "uav.mp4"))
    try:
        meta = next(reader)
    finally:
        reader.close()  # ends the ffmpeg process and its pipes
    assert meta["pix_fmt"].startswith("yuv420p") and meta["codec"] == "h264"
    assert imageio_ffmpeg.count_frames_and_secs(str(tmp_path / "uav.mp4"))[0] == 4


def test_animate_default_names(runs, tmp_path, capsys):
    target = tmp_path / "uav"
    shutil.copytree(runs["uav"], target)
    code, stdout, err = run_cli(["animate", str(target), "--fps", "2", "--duration", "0.5"], capsys)
    assert code == 0, err
    assert stdout.strip() == str(target / "run.gif") and (target / "run.gif").is_file()
    from sdreapf.viz.video import default_name

    assert default_name(load_results(runs["arms"])) == "arms.gif"


def test_run_writes_the_page_unless_told_not_to(tmp_path, capsys):
    args = ["run", "paper-uav", "--set", "simulation.t_final_s=0.05", "--no-plot"]
    code, stdout, err = run_cli([*args, "--out", str(tmp_path / "with")], capsys)
    assert code == 0, err
    page = tmp_path / "with" / "view.html"
    assert f"3-D page: {page}" in stdout and data_of(page)["samples"] == 51
    assert not list((tmp_path / "with").glob("fig_*"))
    code, stdout, err = run_cli([*args, "--no-view", "--out", str(tmp_path / "without")], capsys)
    assert code == 0, err
    assert not (tmp_path / "without" / "view.html").exists() and "3-D page" not in stdout


def test_values_beyond_float32_are_sent_as_infinities_without_a_warning():
    # a diverged run (the fuzz test found x0 = 1e39 m): the page treats +-inf as missing, like nan
    entry = encode(np.array([[1e39, -1e39, 1.2344], [np.nan, 0.0, 3e38]]), 0.001)
    got = decode(entry)
    assert got.shape == (2, 3) and np.isposinf(got[0, 0]) and np.isneginf(got[0, 1]) and np.isnan(got[1, 0])
    assert abs(got[0, 2] - 1.234) < 1e-6 and np.isfinite(got[1, 2])


# --- recorded link shapes (multibody robots) ----------------------------------------------------


@pytest.fixture(scope="module")
def links_folders(tmp_path_factory):
    """The carriers with arms of tests/test_shapes_results.py: 3-D (with a rotorcraft part) and planar."""
    from .test_shapes_results import links_run

    tmp = tmp_path_factory.mktemp("viewer-links")
    return {"spatial": links_run(tmp / "spatial"), "planar": links_run(tmp / "planar", planar=True)}


def test_a_links_robot_sends_its_recorded_shape_ends_and_its_rotorcraft(links_folders):
    from .test_shapes_results import LABELS, RADII

    run = load_results(links_folders["spatial"])
    doc = page_data(run)
    frames = np.asarray(doc["sample_index"])
    for entry in doc["agents"]:
        assert entry["kind"] == "links" and entry["labels"] == list(LABELS) and entry["shape_radius_m"] == list(RADII)
        assert entry["protective"] == [True, False, False, False]  # the body sphere at the vehicle's centre
        ends = decode(entry["ends"]).astype(np.float64)
        assert ends.shape == (frames.size, len(LABELS), 2, 3)
        out = run.outputs(entry["name"])
        for k, label in enumerate(LABELS):
            for e, end in enumerate("ab"):
                recorded = np.column_stack([out[f"shape.{label}.{end}{axis}"][frames] for axis in "xyz"])
                np.testing.assert_allclose(ends[:, k, e], recorded, atol=0.5e-3 + 1e-6)  # rounded to 1 mm, then float32
        vehicle = entry["rotorcraft"]
        assert vehicle["rotors"] == 6 and vehicle["arm_length_m"] == 0.1
        states = run.states(entry["name"])
        np.testing.assert_allclose(decode(vehicle["attitude"])[:, 2], states["psi"][frames], atol=0.5e-4 + 1e-6)
    shapes_doc = doc["distance"]["shapes"]
    assert "left.tool - right.tool" in shapes_doc["labels"]
    which = decode(shapes_doc["closest"])
    closest = doc["distance"]["closest"]
    assert shapes_doc["labels"][int(which[closest["frame"]])] == "left.tool - right.tool"
    # the closest points are on the closest shapes' surfaces: their distance is the surface distance plus both radii (0.03 m each)
    points = decode(shapes_doc["points"]).astype(np.float64)
    gap = float(np.linalg.norm(points[closest["frame"], 0] - points[closest["frame"], 1]))
    assert gap == pytest.approx(closest["value_m"] + 2 * 0.03, abs=2e-3)
    np.testing.assert_allclose(decode(shapes_doc["minimum"]), decode(doc["distance"]["minimum"]), atol=1e-6)


def test_a_planar_links_robot_is_drawn_in_the_plane_without_a_rotorcraft(links_folders):
    doc = page_data(load_results(links_folders["planar"]))
    for entry in doc["agents"]:
        assert entry["kind"] == "links" and entry["rotorcraft"] is None and not any(entry["protective"])
        assert np.all(decode(entry["ends"])[..., 2] == 0.0)
    assert doc["dim"] == 2


def test_a_links_robot_whose_shapes_were_not_recorded_is_drawn_as_its_rotorcraft(links_folders):
    run = load_results(links_folders["spatial"])
    import copy

    columns = {name: v for name, v in run.columns.items() if ".y.shape." not in name}
    summary = copy.deepcopy(run.summary)
    for agent in summary["agents"].values():
        agent["output_names"] = []
    bare = type(run)(summary, columns, run.scenario, run.geometry)
    doc = page_data(bare)
    assert [e["kind"] for e in doc["agents"]] == ["rotorcraft", "rotorcraft"]
    assert "shapes" not in doc["distance"]


def test_pages_without_recorded_shapes_carry_no_shape_pairs(runs):
    for name in ("uav", "arms"):
        doc = page_data(load_results(runs[name]))
        assert "shapes" not in doc["distance"] and all(e["kind"] != "links" for e in doc["agents"])


# --- big teams: a thinned page -------------------------------------------------------------------


def thin_below(monkeypatch: pytest.MonkeyPatch, *, thin: int = 9, detail: int = 4) -> None:
    """Thin pages of teams of more than ``thin`` robots, ``detail`` of them in full (the shipped thresholds need a team of 129)."""
    from sdreapf.viz.viewer import data

    monkeypatch.setattr(data, "THIN_AGENTS", thin)
    monkeypatch.setattr(data, "DETAIL_AGENTS", detail)


@pytest.fixture(scope="module")
def grid_run(tmp_path_factory):
    """A 16-robot formation-grid for 0.3 s at every sample (its pairs collide at about 0.22 s)."""
    return make_run(tmp_path_factory.mktemp("grid") / "grid", "formation-grid", "generator.agents=16", "simulation.t_final_s=0.3", "recording.every=1")


def test_a_team_up_to_the_threshold_gets_every_robot_in_full(runs, grid_run):
    from sdreapf.viz.viewer.data import THIN_AGENTS

    assert THIN_AGENTS >= 100  # the 100-robot circle swap of the bench and the docs keeps its page
    for folder in (runs["swap16"], grid_run):
        doc = page_data(load_results(folder))
        assert "crowd" not in doc and "thinning" not in doc
        assert len(doc["agents"]) == len(load_results(folder).agent_names())


def test_a_big_team_page_draws_the_robots_near_the_closest_approach_in_full_and_the_rest_as_dots(grid_run, monkeypatch):
    from sdreapf.viz.viewer.data import CROWD_SHARE

    thin_below(monkeypatch)
    run = load_results(grid_run)
    team = run.agent_names()
    doc = page_data(run, max_values=4000)
    thinning, crowd = doc["thinning"], doc["crowd"]
    detailed = thinning["detailed"]
    assert thinning["agents"] == 16 and len(detailed) == len(doc["agents"]) == 4 and thinning["crowd"] == len(crowd["names"]) == 12
    assert [e["name"] for e in doc["agents"]] == [team[i] for i in detailed] and detailed == sorted(detailed)
    assert sorted(detailed + crowd["index"]) == list(range(16)) and crowd["names"] == [team[i] for i in crowd["index"]]
    # in full: the robots nearest the closest approach (the pair's midpoint at its time), the pair among them
    pair, when = run.summary["min_distance_pair"], run.summary["t_min_distance_s"]
    k = int(np.argmin(np.abs(run.t - when)))
    anchor = (run.points(pair[0])[k] + run.points(pair[1])[k]) / 2
    gap = np.array([np.linalg.norm(run.points(a)[k] - anchor) for a in team])
    assert set(pair) <= {e["name"] for e in doc["agents"]}
    assert gap[detailed].max() <= gap[crowd["index"]].min()
    assert pair[0] in thinning["anchor"] and pair[1] in thinning["anchor"]
    # the crowd: its paths at a subset of the page's frames (both ends included), within the rounding, inside its budget
    frames, sub = np.array(doc["sample_index"]), np.array(crowd["frames"])
    assert sub[0] == 0 and sub[-1] == doc["frames"] - 1 and np.all(np.diff(sub) > 0)
    assert 2 < sub.size < doc["frames"]
    path = decode(crowd["path"])
    assert path.shape == (sub.size, 12, 3) and path.size <= CROWD_SHARE * 4000
    for m, a in enumerate(crowd["names"]):
        np.testing.assert_allclose(path[:, m], run.points(a)[frames[sub]], rtol=0, atol=6e-4)
    goals = decode(crowd["goals"])
    np.testing.assert_allclose(goals, [run.scenario["agents"][i]["goal_point"] for i in crowd["index"]], rtol=0, atol=6e-4)
    assert crowd["radius_m"] == pytest.approx(0.325) and len(crowd["colors"]) == 12
    # the page says what was thinned
    text = thinning["text"]
    assert text.startswith("16 robots, thinned for the page: 4 drawn in full") and "the other 12 as dots" in text
    assert f"paths at {sub.size} of the {doc['frames']} frames" in text
    # the bounds hold the crowd too
    lo, hi = np.array(doc["bounds"])
    finite = path.reshape(-1, 3)[np.all(np.isfinite(path.reshape(-1, 3)), axis=1)]
    assert np.all(finite >= lo - 1e-6) and np.all(finite <= hi + 1e-6)


def test_a_thinned_page_lists_the_pairs_it_points_at_by_their_place_in_the_team(grid_run, monkeypatch):
    thin_below(monkeypatch)
    run = load_results(grid_run)
    team = run.agent_names()
    doc = page_data(run)
    dist = doc["distance"]
    assert dist["pair_count"] == 120  # every recorded pair counts
    listed = [p["name"] for p in dist["pairs"]]
    used = set(decode(dist["closest_pair"]).astype(int).tolist())
    assert used == set(range(len(listed))) and len(listed) < 120  # only the pairs that are the closest at some frame
    for p in dist["pairs"]:
        assert p["name"] == f"{team[p['a']]}-{team[p['b']]}"
    assert dist["closest"]["pair"] in listed


def test_the_thinned_page_of_a_big_team_is_small(grid_run, monkeypatch, tmp_path):
    """The value budget holds for any team size: a thinned page is about as big as a full one of a few robots."""
    thin_below(monkeypatch, detail=2)
    page = write_page(grid_run, tmp_path / "view.html")
    doc = data_of(page)
    assert "thinning" in doc and len(doc["agents"]) == 2
    assert page.stat().st_size <= 1.5 * MB
