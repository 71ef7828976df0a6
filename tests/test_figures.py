"""Figures: what each one claims to show is there (bodies, equal aspect, legends off the data,
no empty figures, run statuses in sweeps), on small hand-made results read through LoadedRun."""

from __future__ import annotations

import math
import re
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.collections import PathCollection
from mpl_toolkits.mplot3d import Axes3D

from sdreapf.results.files import LoadedRun
from sdreapf.viz import drawings, figures, scene
from sdreapf.viz.common import coinciding, distance_view
from sdreapf.viz.figures import (
    MAX_PAIRS_SHOWN,
    distance_figure,
    labelled_times,
    paths_figure,
    positions_figure,
    q_figure,
    save_figures,
    sweep_category,
    sweep_figure,
)
from sdreapf.viz.style import MAX_LEGEND_AGENTS

from .layout import box_corners_px, drawn_texts, inside, texts_outside

HEXA_STATES = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
HEXA_INPUTS = ("Fx", "Fy", "Fz", "tau_x", "tau_y", "tau_z")
HEXA_GROUPS = [{"name": "position", "states": ["x", "y", "z"], "unit": "m"}, {"name": "attitude", "states": ["phi", "theta", "psi"], "unit": "rad"}]
#: The paper's hexarotor as the results writer records its drawing (geometry.json "drawing").
ROTORCRAFT = {"body": "rotorcraft", "rotors": 6, "arm_length_m": 0.2, "rotor_radius_m": 0.125, "position": ["x", "y", "z"], "attitude": ["phi", "theta", "psi"]}


def hexarotor_run(
    n_agents: int = 2,
    *,
    n: int = 201,
    q_active: tuple[int, ...] = (1,),
    channels: bool = True,
    same_q: bool = False,
    obstacles: list[dict] | None = None,
    shapes: bool = True,
    drawing: dict | None = ROTORCRAFT,
) -> LoadedRun:
    """Hexarotors on a circle swapping to the opposite point, with namespaced columns as written by results.

    ``drawing``: the "drawing" recorded per agent in geometry.json (None: a folder without drawings).
    """
    t = np.linspace(0.0, 2.0, n)
    s = 0.5 - 0.5 * np.cos(np.pi * t / t[-1])  # 0 -> 1
    names = [f"uav{i + 1}" for i in range(n_agents)]
    cols: dict[str, np.ndarray] = {"t": t}
    agents: dict[str, dict] = {}
    points = {}
    for i, a in enumerate(names):
        ang = 2 * np.pi * i / n_agents
        start = np.array([np.cos(ang), np.sin(ang), 0.0]) * 1.5
        goal = -start + np.array([0.0, 0.0, 1.0])
        p = start + s[:, None] * (goal - start) + np.column_stack([0 * t, 0.3 * np.sin(np.pi * s) * (i % 2 * 2 - 1), 0 * t])
        points[a] = p
        att = np.column_stack([0.1 * np.sin(3 * t + i), -0.1 * s, 0.5 * s])
        state = np.column_stack([p, att, np.zeros((n, 6))])
        for k, name in enumerate(HEXA_STATES):
            cols[f"{a}.x.{name}"] = state[:, k]
        for name in HEXA_INPUTS:
            cols[f"{a}.u.{name}"] = np.zeros(n)
            cols[f"{a}.uff.{name}"] = np.zeros(n)
        for k in range(3):
            cols[f"{a}.p.{k}"] = p[:, k]
        chan = []
        if channels:
            q = np.ones(n)
            if i in q_active:
                q = 1.0 + 100.0 * np.exp(-((t - 1.0) ** 2) / 0.05) + (0.0 if same_q else 3.0 * i)
            cols[f"{a}.apf.q"] = q
            cols[f"{a}.apf.agents"] = q
            cols[f"{a}.riccati.residual"] = np.full(n, 1e-12)
            chan = ["apf.q", "apf.agents", "riccati.residual"]
        agents[a] = {
            "name": a,
            "model": "hexarotor",
            "goal_point": goal.tolist(),
            "goal_state": dict(zip(HEXA_STATES, [*goal, 0, 0, 0, 0, 0, 0, 0, 0, 0], strict=True)),
            "state_groups": HEXA_GROUPS,
            "state_names": list(HEXA_STATES),
            "input_names": list(HEXA_INPUTS),
            "output_names": [],
            "channel_names": chan,
            "point_dim": 3,
        }
    pairs = []
    for i in range(n_agents):
        for j in range(i + 1, n_agents):
            a, b = names[i], names[j]
            dc = np.linalg.norm(points[a] - points[b], axis=1)
            cols[f"dc.{a}-{b}"] = dc
            cols[f"d.{a}-{b}"] = dc - 0.65
            pairs.append({"pair": [a, b]})
    summary = {"scenario": "hand-made", "status": "completed", "safety_margin_m": 0.0, "agents": agents, "pairs": pairs, "obstacles": []}
    scenario = {"name": "hand-made", "agents": [{"name": a, "model": "hexarotor"} for a in names]}
    geometry: dict = {}
    if shapes or drawing is not None or obstacles:
        sphere = [{"kind": "sphere", "radius_m": 0.325}] if shapes else []
        geometry["agents"] = {a: {"model": "hexarotor", "shapes": sphere} | ({"drawing": dict(drawing)} if drawing is not None else {}) for a in names}
    if obstacles:
        geometry["obstacles"] = obstacles
    return LoadedRun(summary, cols, scenario, geometry)


def chain_run(lengths: tuple[float, ...] = (0.4, 0.3, 0.2), *, n: int = 121, model: str = "snake") -> LoadedRun:
    """Two planar chains of ``len(lengths)`` links (joint states ``q1, q2, ...``) recorded with their "planar-chain" drawings.

    The tool point is computed here with the chain's own formula (absolute angle = sum of the joint angles), so that a drawing that
    used other link lengths or another joint convention would not put the tool on the recorded point.
    """
    t = np.linspace(0.0, 1.0, n)
    names, joints = ["left", "right"], [f"q{k + 1}" for k in range(len(lengths))]
    cols: dict[str, np.ndarray] = {"t": t}
    agents, geometry, points = {}, {}, {}
    for i, a in enumerate(names):
        base = np.array([-0.6 + 1.2 * i, 0.0])
        q = np.column_stack([(0.5 + 0.4 * i + 0.8 * t) * (-1) ** k for k in range(len(lengths))])
        absolute = np.cumsum(q, axis=1)
        tip = base + np.column_stack([np.cos(absolute) @ np.array(lengths), np.sin(absolute) @ np.array(lengths)])
        points[a] = tip
        for k, name in enumerate(joints):
            cols[f"{a}.x.{name}"] = q[:, k]
            cols[f"{a}.u.tau{k + 1}"] = np.sin(t + k)
            cols[f"{a}.uff.tau{k + 1}"] = np.zeros(n)
        cols[f"{a}.p.0"], cols[f"{a}.p.1"] = tip[:, 0], tip[:, 1]
        agents[a] = {"name": a, "model": model, "goal_point": tip[-1].tolist(), "goal_state": {j: float(q[-1, k]) for k, j in enumerate(joints)},
                     "state_names": joints, "input_names": [f"tau{k + 1}" for k in range(len(lengths))], "input_units": ["N m"] * len(lengths),
                     "output_names": [], "channel_names": [], "point_dim": 2}  # fmt: skip
        geometry[a] = {"model": model, "shapes": [{"kind": "sphere", "radius_m": 0.03}],
                       "drawing": {"body": "planar-chain", "base_m": base.tolist(), "link_lengths_m": list(lengths), "joints": joints,
                                   "link_radius_m": 0.02, "tool_radius_m": 0.03}}  # fmt: skip
    d = np.linalg.norm(points["left"] - points["right"], axis=1)
    cols["dc.left-right"], cols["d.left-right"] = d, d - 0.06
    summary = {"scenario": "chains", "status": "completed", "safety_margin_m": 0.0, "agents": agents, "pairs": [{"pair": names}], "obstacles": []}
    return LoadedRun(summary, cols, {"name": "chains", "agents": [{"name": a, "model": model} for a in names]}, {"agents": geometry, "obstacles": []})


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _axes3d(fig) -> Axes3D:
    return next(ax for ax in fig.axes if isinstance(ax, Axes3D))


def _bodies(ax) -> list[str]:
    return [c.get_gid() for c in ax.collections if (c.get_gid() or "").startswith("body:")]


# --- paths figure (paper Fig. 7) --------------------------------------------------------------


def test_paths_figure_has_equal_scale_on_all_three_axes():
    fig = paths_figure(hexarotor_run())
    ax = _axes3d(fig)
    spans = np.array([np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()), np.ptp(ax.get_zlim())])
    box = np.asarray(ax.get_box_aspect(), dtype=float)
    # equal scale: the box sides are proportional to the data spans
    np.testing.assert_allclose(box / box.max(), spans / spans.max(), rtol=1e-9)
    for ax2 in fig.axes:
        if ax2 is not ax and not isinstance(ax2, Axes3D):
            assert ax2.get_aspect() == 1.0


def test_paths_figure_legend_lies_outside_every_axes_box():
    fig = paths_figure(hexarotor_run())
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    legends = fig.legends
    assert len(legends) == 1 and not any(ax.get_legend() for ax in fig.axes)
    box = legends[0].get_window_extent(renderer)
    for ax in fig.axes:
        # a 3-D axes' square reaches past its panel (so that the box is never clipped): what it draws is its box, ticks and labels
        area = scene.content_bbox_3d(ax, renderer) if isinstance(ax, Axes3D) else ax.get_window_extent(renderer)
        assert not box.overlaps(area), ax


def test_paths_figure_draws_one_body_per_agent_and_labelled_time():
    run = hexarotor_run(2)
    marks = labelled_times(run)
    assert [role for _, role in marks] == ["start", "closest approach", "end"]
    ax = _axes3d(paths_figure(run))
    assert len(_bodies(ax)) == 2 * len(marks)
    labels = [txt for txt in ax.texts if txt.get_gid() == "body-label"]
    assert len(labels) == 2 * len(marks)
    assert {f"t = {run.t[k]:.2f} s" for k, _ in marks} == {txt.get_text() for txt in labels}


def _plane_run(n_agents: int = 2, n: int = 101) -> LoadedRun:
    """Discs of radius 0.2 crossing in the plane (2-D collision points, no attitude)."""
    t = np.linspace(0.0, 2.0, n)
    s = 0.5 - 0.5 * np.cos(np.pi * t / t[-1])
    names = [f"disc{i + 1}" for i in range(n_agents)]
    cols: dict[str, np.ndarray] = {"t": t}
    agents, points = {}, {}
    for i, a in enumerate(names):
        ang = 2 * np.pi * i / n_agents
        start = 2.0 * np.array([np.cos(ang), np.sin(ang)])
        p = start - 2 * s[:, None] * start + 0.3 * np.sin(np.pi * s)[:, None] * np.array([-start[1], start[0]]) / 2
        points[a] = p
        cols[f"{a}.x.px"], cols[f"{a}.x.py"] = p[:, 0], p[:, 1]
        cols[f"{a}.p.0"], cols[f"{a}.p.1"] = p[:, 0], p[:, 1]
        agents[a] = {"name": a, "model": "disc", "goal_point": (-start).tolist(), "state_names": ["px", "py"], "input_names": [], "output_names": [],
                     "channel_names": [], "point_dim": 2}  # fmt: skip
    pairs = []
    for i in range(n_agents):
        for j in range(i + 1, n_agents):
            d = np.linalg.norm(points[names[i]] - points[names[j]], axis=1)
            cols[f"dc.{names[i]}-{names[j]}"], cols[f"d.{names[i]}-{names[j]}"] = d, d - 0.4
            pairs.append({"pair": [names[i], names[j]]})
    summary = {"scenario": "plane", "status": "completed", "safety_margin_m": 0.0, "agents": agents, "pairs": pairs, "obstacles": []}
    geometry = {"agents": {a: {"model": "disc", "shapes": [{"kind": "sphere", "radius_m": 0.2}]} for a in names}}
    return LoadedRun(summary, cols, {"name": "plane", "agents": [{"name": a, "model": "disc"} for a in names]}, geometry)


def test_the_3d_z_label_reads_z_m_upright():
    ax = _axes3d(paths_figure(hexarotor_run()))
    ax.get_figure().canvas.draw()
    assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()) == ("x [m]", "y [m]", "z [m]")
    # mplot3d turns the z label along its axis unless told not to; upright means read bottom to top, like a 2-D y label
    assert not ax.zaxis.get_rotate_label(ax.get_zlabel()) and ax.zaxis.label.get_rotation() == 90


LAYOUT_RUNS = {
    "two": lambda: hexarotor_run(2),
    "three": lambda: hexarotor_run(3, q_active=(0, 1, 2)),
    "sixteen": lambda: hexarotor_run(16, n=41),
    "thirty (colour bar)": lambda: hexarotor_run(30, n=21, q_active=()),
    "failed": lambda: _failed(hexarotor_run(2)),
    "obstacles": lambda: hexarotor_run(
        2, obstacles=[{"kind": "sphere", "centre_m": [0.0, 0.0, 3.0], "radius_m": 0.4}, {"kind": "box", "min_m": [-3.0, -0.5, 0.0], "max_m": [-2.5, 0.5, 0.6]}]
    ),
}


def _failed(run: LoadedRun) -> LoadedRun:
    run.summary["status"] = "riccati_failure"
    return run


@pytest.mark.parametrize("name", list(LAYOUT_RUNS))
def test_paths_figure_draws_every_text_inside_the_canvas(name):
    fig = paths_figure(LAYOUT_RUNS[name]())
    drawn = drawn_texts(fig)
    assert texts_outside(fig, drawn) == []
    labels = [b for _, artist, b in drawn if artist.get_gid() == "body-label"]
    assert not any(a.overlaps(b) for i, a in enumerate(labels) for b in labels[i + 1 :])  # time labels never cover each other
    ax = _axes3d(fig)
    corners = box_corners_px(ax)
    assert inside(corners, ax.bbox) and inside(corners, fig.bbox)  # the box is not clipped by its axes or the canvas
    renderer = fig.canvas.get_renderer()
    content = scene.content_bbox_3d(ax, renderer)  # box, ticks and axis labels
    for other in fig.axes:
        if other is not ax:
            assert not content.overlaps(other.get_tightbbox(renderer)), other.get_title()  # keeps off the top and side views (and a colour bar)


def test_planar_paths_and_the_other_figures_draw_every_text_inside_the_canvas():
    run = hexarotor_run(3, q_active=(0, 1, 2))
    for make in (figures.positions_figure, figures.attitudes_figure, distance_figure, q_figure):
        fig = make(run)
        assert texts_outside(fig) == [], make.__name__
        plt.close(fig)
    fig = paths_figure(_plane_run(3))
    assert not any(isinstance(ax, Axes3D) for ax in fig.axes)
    assert texts_outside(fig) == []
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[:3] == ["disc1", "disc2", "disc3"] and any(lab.startswith("closest approach: surface distance") for lab in labels)


def test_the_3d_view_looks_across_every_path():
    # two paths crossing diagonally while climbing (paper-uav): seen along one path's horizontal direction it looks vertical
    t = np.linspace(0, 1, 50)[:, None]
    one = np.array([1.0, 0.0, 0.0]) + t * np.array([-2.0, -1.5, 1.25])
    two = np.array([-1.0, 0.0, 0.0]) + t * np.array([2.0, -1.5, 1.25])
    elev, azim = scene.view_angles([one, two])
    assert elev == scene.VIEW_ELEVATION and -180 < azim < 0  # x grows to the right, as in the top and side views
    assert scene.side_on([one, two], np.array([azim])).min() >= 0.6
    assert scene.side_on([one], np.array([35.0]))[0, 0] < 0.05  # the view the figure used to take: along the first path
    # one level path: matplotlib's usual azimuth when it looks across it, another one when it would look along it
    s = np.linspace(-1, 1, 20)
    across = np.column_stack([s, np.zeros(20), np.ones(20)])
    assert scene.view_angles([across]) == (scene.FLAT_VIEW_ELEVATION, scene.PREFERRED_AZIMUTH)
    along = np.column_stack([s * math.cos(math.radians(-60)), s * math.sin(math.radians(-60)), np.ones(20)])
    elev, azim = scene.view_angles([along])
    assert scene.side_on([along], np.array([azim]))[0, 0] >= scene.HONEST_FRACTION and abs(azim + 60) >= 45
    # the paths figure takes that view, orthographic (equal scale everywhere in the box)
    run = hexarotor_run(2)
    ax = _axes3d(paths_figure(run))
    assert (ax.elev, ax.azim) == scene.view_angles([run.points(a) for a in run.agent_names()], _centres(run))
    assert np.isinf(ax._focal_length)  # set_proj_type('ortho')


def _centres(run: LoadedRun) -> np.ndarray:
    return np.array([run.points(a)[k] for a in run.agent_names() for k, _ in labelled_times(run)])


def test_closest_approach_is_the_minimum_of_the_centre_distance():
    run = hexarotor_run(2)
    k = dict((role, k) for k, role in labelled_times(run))["closest approach"]
    assert k == int(np.argmin(run.centre_distances()["uav1-uav2"]))


@pytest.mark.parametrize("rotors", [6, 4])
def test_a_rotorcraft_drawing_has_its_recorded_arms_and_rotor_discs(rotors):
    body = drawings.Rotorcraft(rotors, 0.2, 0.125, ("x", "y", "z"), ("phi", "theta", "psi"))
    centre = np.array([1.0, -2.0, 0.5])
    att = (0.1, -0.2, 0.3)
    lines = body.lines(centre, att)
    assert len(lines) == 2 * rotors
    R = drawings.rotation(*att)
    for k, arm in enumerate(lines[:rotors]):
        np.testing.assert_allclose(arm[0], centre)
        local = R.T @ (arm[1] - centre)  # back in the body frame
        angle = 2 * math.pi * k / rotors
        np.testing.assert_allclose(local, 0.2 * np.array([math.cos(angle), math.sin(angle), 0.0]), atol=1e-12)
    for k, ring in enumerate(lines[rotors:]):
        tip = lines[k][1]
        np.testing.assert_allclose(np.linalg.norm(ring - tip, axis=1), 0.125, rtol=1e-12)
        # the disc lies in the body x-y plane: normal = R e3
        np.testing.assert_allclose((ring - tip) @ R[:, 2], 0.0, atol=1e-12)


def test_rotation_is_rz_ry_rx():
    # yaw 90 deg turns body x onto world y; pitch 90 deg turns body x onto world -z
    np.testing.assert_allclose(drawings.rotation(0, 0, math.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(drawings.rotation(0, math.pi / 2, 0) @ [1, 0, 0], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(drawings.rotation(math.pi / 2, 0, 0) @ [0, 1, 0], [0, 0, 1], atol=1e-12)


def _body_lines(run: LoadedRun, agent: str = "uav1", k: int = 0) -> list[np.ndarray]:
    """The polylines the paths figure draws for ``agent`` at its first labelled time."""
    ax = _axes3d(paths_figure(run))
    found = next(c for c in ax.collections if c.get_gid() == f"body:{agent}:{k}")
    return [np.asarray(seg) for seg in found._segments3d]


def test_bodies_come_from_the_recorded_drawing_never_the_model_name_or_the_scenario():
    run = hexarotor_run(2, shapes=False)
    assert drawings.drawing(run, "uav1") == drawings.Rotorcraft(6, 0.2, 0.125, ("x", "y", "z"), ("phi", "theta", "psi"))
    assert drawings.protective_radius(run, "uav1") == pytest.approx(0.325)
    assert len(_body_lines(run)) == 12
    # the scenario text is not read: other params there change nothing
    run.scenario["agents"][0]["params"] = {"arm_length_m": 0.3, "propeller_radius_m": 0.1}
    assert drawings.drawing(run, "uav1").arm_length_m == 0.2  # type: ignore[union-attr]
    # the drawing decides, whatever the model is called: four rotors of 0.3 m on a robot of another name
    for a in run.agent_names():
        run.geometry["agents"][a] = {"model": "quad-x", "shapes": [], "drawing": ROTORCRAFT | {"rotors": 4, "arm_length_m": 0.3}}
        run.summary["agents"][a]["model"] = "quad-x"
    lines = _body_lines(run)
    assert len(lines) == 8
    centre = run.points("uav1")[0]
    assert max(np.linalg.norm(arm[1] - centre) for arm in lines[:4]) == pytest.approx(0.3)
    assert distance_view(run).kind == "centre"  # type: ignore[union-attr]


def test_a_folder_without_drawings_still_plots_its_robots_as_their_shapes(tmp_path: Path):
    """Folders written before drawings were recorded: a single sphere shape is a ball, anything else the reference point."""
    run = hexarotor_run(2, drawing=None)
    assert "drawing" not in run.geometry["agents"]["uav1"] and run.geometry["agents"]["uav1"]["model"] == "hexarotor"
    assert drawings.drawing(run, "uav1") == drawings.Ball(0.325)
    lines = _body_lines(run)
    assert len(lines) == 3  # three great circles of the protective sphere, not arms and rotors
    np.testing.assert_allclose(np.linalg.norm(lines[0] - run.points("uav1")[0], axis=1), 0.325, rtol=1e-12)
    assert distance_view(run).kind == "surface"  # type: ignore[union-attr]
    run.geometry["agents"]["uav1"]["shapes"] = [{"kind": "capsule", "radius_m": 0.1}, {"kind": "sphere", "radius_m": 0.05}]
    assert drawings.drawing(run, "uav1") == drawings.Marker()
    ax = _axes3d(paths_figure(run))
    assert not [g for g in _bodies(ax) if g.startswith("body:uav1:")] and [g for g in _bodies(ax) if g.startswith("body:uav2:")]
    # an unknown or malformed drawing falls back the same way
    run.geometry["agents"]["uav2"]["drawing"] = {"body": "airship", "length_m": 3.0}
    assert drawings.drawing(run, "uav2") == drawings.Ball(0.325)
    run.geometry["agents"]["uav2"]["drawing"] = ROTORCRAFT | {"attitude": ["phi", "theta"]}
    assert drawings.drawing(run, "uav2") == drawings.Ball(0.325)
    assert tmp_path / "fig_paths.png" in save_figures(run, tmp_path, formats=("png",), parallel=False)


def test_a_run_of_planar_chains_gets_the_arm_figures_from_the_recorded_drawings(tmp_path: Path):
    from sdreapf.viz import arm

    run = chain_run()
    assert arm.is_arm_run(run)
    written = {p.name for p in save_figures(run, tmp_path, formats=("png",), parallel=False)}
    assert {"fig_workspace.png", "fig_joints.png"} <= written and "fig_paths.png" not in written
    fig = arm.workspace_figure(run, n_snapshots=3)
    ax = fig.axes[0]
    poses = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 4]  # base, two joints, tool: three links
    assert len(poses) >= 2 * 3
    for ln in poses:
        xy = np.column_stack([ln.get_xdata(), ln.get_ydata()])
        # the drawn tool is the recorded reference point (to rounding), the links have the recorded lengths
        assert min(np.abs(np.linalg.norm(run.points(a) - xy[-1], axis=1)).min() for a in run.agent_names()) < 1e-12
        np.testing.assert_allclose(np.linalg.norm(np.diff(xy, axis=0), axis=1), [0.4, 0.3, 0.2], rtol=1e-12)
    joints = arm.joints_figure(run)
    assert [a.get_ylabel() for a in joints.axes] == ["q1 [rad]", "q2 [rad]", "q3 [rad]", "tau1 [N m]", "tau2 [N m]", "tau3 [N m]"]
    # one chain drawn otherwise: not an arm run any more, the paths figure draws it
    run.geometry["agents"]["right"]["drawing"] = {"body": "sphere", "radius_m": 0.03}
    assert not arm.is_arm_run(run)
    assert "fig_paths.png" in {p.name for p in save_figures(run, tmp_path, formats=("png",), parallel=False)}


def test_obstacles_are_drawn_and_inside_the_paths_limits():
    obstacles = [
        {"name": "ball", "kind": "sphere", "centre_m": [0.0, 0.0, 3.0], "radius_m": 0.4},
        {"name": "post", "kind": "cylinder", "centre_m": [2.5, 0.0], "radius_m": 0.2, "z_min_m": 0.0, "z_max_m": 2.0},
        {"name": "crate", "kind": "box", "min_m": [-3.0, -0.5, 0.0], "max_m": [-2.5, 0.5, 0.6]},
        {"name": "floor", "kind": "ground", "z_m": -0.2},
    ]
    run = hexarotor_run(2, obstacles=obstacles)
    assert len(scene.obstacles(run)) == 4
    plain = len(_axes3d(paths_figure(hexarotor_run(2))).collections)
    fig = paths_figure(run)
    ax = _axes3d(fig)
    assert len(ax.collections) >= plain + 4
    assert ax.get_zlim()[1] >= 3.4 and ax.get_xlim()[0] <= -3.0 and ax.get_xlim()[1] >= 2.7
    top = next(a for a in fig.axes if a.get_title().startswith("top view"))
    assert len(top.patches) == 3  # ball, post, crate (the ground has no top-view outline)
    assert any("obstacles (4)" in t.get_text() for t in fig.legends[0].get_texts())


def test_obstacle_distance_figure_only_with_obstacles():
    assert figures.obstacle_distance_figure(hexarotor_run(2)) is None
    run = hexarotor_run(2)
    run.summary["obstacles"] = [{"agent": a, "obstacle": o} for a in ("uav1", "uav2") for o in ("ball", "post")]
    for a, off in (("uav1", 0.0), ("uav2", 0.5)):
        run.columns[f"do.{a}.ball"] = 2.0 - np.sin(np.pi * run.t / run.t[-1]) + off
        run.columns[f"do.{a}.post"] = np.full(run.t.size, 1.5 + off)
    fig = figures.obstacle_distance_figure(run)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[:2] == ["uav1", "uav2"]
    assert any(lab.startswith("min 1 m at t = 1.000 s (uav1 to ball)") for lab in labels), labels


def test_sixteen_robots_stay_readable():
    run = hexarotor_run(16, q_active=tuple(range(16)))
    fig = paths_figure(run)
    ax = _axes3d(fig)
    assert len(_bodies(ax)) == 16 * len(labelled_times(run))
    assert not [t for t in ax.texts if t.get_gid() == "body-label"]  # the times are in the heading instead
    lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == run.t.size]
    assert len(lines) == 16 and max(ln.get_linewidth() for ln in lines) <= 1.0
    assert len({ln.get_color() if isinstance(ln.get_color(), str) else tuple(ln.get_color()) for ln in lines}) == 16
    pos = positions_figure(run)
    assert len(pos.legends) == 1 and pos.legends[0]._ncols <= 8


def test_a_team_named_by_a_colour_bar_is_laid_out_without_a_warning():
    """Between the legend's limit and a big team, the colour bar shares the figure's grid (tight_layout warns otherwise: an error here)."""
    n = MAX_LEGEND_AGENTS + 8
    assert n <= figures.BIG_TEAM
    run = hexarotor_run(n, q_active=tuple(range(n)))
    for fig in (positions_figure(run), figures.q_figure(run)):
        bars = [ax for ax in fig.axes if ax.get_ylabel() == "agent (scenario order)"]
        assert len(bars) == 1 and bars[0].get_subplotspec() is not None
        labels = [t.get_text() for t in bars[0].get_yticklabels()]
        assert labels[0] == "uav1" and labels[-1] == f"uav{n}"
        plt.close(fig)


def test_a_long_note_of_coinciding_curves_is_summarized_to_fit_its_axes():
    from sdreapf.viz.common import COINCIDE_NOTE_CHARS, coincide_note

    assert coincide_note([["uav1", "uav2"]]) == "uav1 and uav2 coincide"
    pairs = [[f"uav{k}", f"uav{k + 16}"] for k in range(1, 17)]
    note = coincide_note(pairs)
    assert len(note) <= COINCIDE_NOTE_CHARS and note.startswith("32 curves coincide in 16 groups (uav1 and uav17")
    one = coincide_note([[f"uav{k}" for k in range(1, 33)]])
    assert len(one) <= COINCIDE_NOTE_CHARS and one.startswith("32 curves coincide (uav1, uav2")


# --- distance figure --------------------------------------------------------------------------


def test_single_agent_run_has_no_distance_figure(tmp_path: Path):
    run = hexarotor_run(1)
    assert distance_figure(run) is None
    written = {p.name for p in save_figures(run, tmp_path, formats=("png",))}
    assert "fig_distance.png" not in written and "fig_paths.png" in written


def test_hexarotor_distance_is_the_centre_distance_with_the_contact_line():
    view = distance_view(hexarotor_run(2))
    assert view is not None and view.kind == "centre" and view.contact_m == pytest.approx(0.65)
    fig = distance_figure(hexarotor_run(2))
    ax = fig.axes[0]
    assert ax.get_ylabel().startswith("centre distance")
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any("contact" in lab and "0.325" in lab for lab in labels)
    assert any(np.allclose(ln.get_ydata(), 0.65) for ln in ax.get_lines())


def test_mixed_or_shapeless_teams_show_the_surface_distance():
    run = hexarotor_run(2)
    run.summary["agents"]["uav2"]["model"] = "blimp"
    run.geometry["agents"]["uav2"] = {"model": "blimp", "shapes": [{"kind": "capsule", "radius_m": 0.1}]}
    view = distance_view(run)
    assert view is not None and view.kind == "surface" and view.contact_m == 0.0
    assert distance_figure(run).axes[0].get_ylabel().startswith("surface distance")


def test_many_pairs_distance_figure_has_a_bounded_legend():
    run = hexarotor_run(7)  # 21 pairs
    assert len(run.pair_distances()) == 21 > MAX_PAIRS_SHOWN
    fig = distance_figure(run)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert len(labels) <= 6
    view = distance_view(run)
    k, pair, value = view.closest(run.t)
    assert any(lab == f"closest pair {pair}" for lab in labels)
    assert any(lab.startswith("minimum over 21 pairs") for lab in labels)
    low = min(d.min() for d in run.centre_distances().values())
    assert value == pytest.approx(low)
    fig.canvas.draw()
    box = fig.legends[0].get_window_extent()
    assert box.x0 >= 0 and box.x1 <= fig.bbox.width and box.y0 >= 0


def test_coinciding_curves_are_named():
    a = np.linspace(0, 1, 50)
    assert coinciding({"uav1": a, "uav2": a + 1e-12, "uav3": a + 0.1}) == [["uav1", "uav2"]]
    assert coinciding({"uav1": a, "uav2": 2 * a}) == []
    big = np.concatenate([np.full(10, 1e8), np.ones(40)])
    assert coinciding({"uav1": big, "uav2": big + np.r_[np.zeros(10), np.full(40, 2.0)]}) == []  # equal peaks, different tails
    fig = q_figure(hexarotor_run(2, q_active=(0, 1), same_q=True))
    assert any(t.get_text() == "uav1 and uav2 coincide" for t in fig.axes[0].texts)
    fig = q_figure(hexarotor_run(2, q_active=(0, 1)))
    assert not any("coincide" in t.get_text() for t in fig.axes[0].texts)


def test_a_failed_run_says_so_in_its_titles():
    run = hexarotor_run(2)
    run.summary["status"] = "riccati_failure"
    note = f"RUN FAILED (riccati_failure) at t = {run.t[-1]:.4g} s"
    assert note in distance_figure(run).axes[0].get_title()
    assert note in paths_figure(run)._suptitle.get_text()
    assert note in q_figure(run).axes[0].get_title()
    run.summary["status"] = "completed"
    assert "RUN" not in distance_figure(run).axes[0].get_title()


# --- q figure ---------------------------------------------------------------------------------


def test_no_responsible_agent_means_no_q_figure(tmp_path: Path):
    for run in (hexarotor_run(2, q_active=()), hexarotor_run(2, channels=False)):
        assert q_figure(run) is None
        assert "fig_q.png" not in {p.name for p in save_figures(run, tmp_path, formats=("png",))}


def test_q_figure_shows_only_the_agents_whose_term_acts():
    fig = q_figure(hexarotor_run(3, q_active=(1,)))
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    curves = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 2]
    assert len(curves) == 1
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["uav2"]


# --- sweep figure -----------------------------------------------------------------------------


def _row(p, status, d, collision, arrived=True):
    return {"run": f"run-{p}", "avoidance.power": p, "status": status, "min_distance_m": d, "collision": collision, "arrived_all": arrived}


def _marked(fig, category):
    ax = fig.axes[0]
    coll = [c for c in ax.collections if isinstance(c, PathCollection) and c.get_gid() == f"sweep:{category}"]
    return [tuple(o) for c in coll for o in c.get_offsets()]


def test_sweep_figure_marks_each_status():
    rows = [
        _row(1, "collided", 0.1, True),
        _row(3, "completed", 0.5, False, arrived=False),
        _row(5, "riccati_failure", 0.6, False),
        _row(6, "numerical_failure", None, False),
        _row(7, "completed", 0.9, False),
        _row(8, "interrupted", 0.95, False),
        _row(9, "diverged", 0.3, False),
        _row(11, "control_failure", 0.2, False),
        {"run": "run-10", "avoidance.power": 10, "status": None, "min_distance_m": None, "collision": None},
    ]
    fig = sweep_figure(rows, "avoidance.power", 0.65)
    assert _marked(fig, "failed") == [(5.0, 0.6), (6.0, 0.0), (9.0, 0.3), (11.0, 0.2)]
    assert _marked(fig, "success") == [(7.0, 0.9)]
    assert _marked(fig, "not_arrived") == [(3.0, 0.5)]
    assert _marked(fig, "collision") == [(1.0, 0.1)]
    assert _marked(fig, "interrupted") == [(8.0, 0.95)]
    assert _marked(fig, "unfinished") == [(10.0, 0.0)]
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    for cat in ("failed", "interrupted", "unfinished", "not_arrived", "success", "collision"):
        assert any(lab.startswith(figures.SWEEP_MARKERS[cat][3]) for lab in labels), cat
    # the line joins the finished runs only
    line = fig.axes[0].get_lines()[0]
    assert list(line.get_xdata()) == [1.0, 3.0, 7.0]
    markers = {cat: m for cat, (m, *_rest) in figures.SWEEP_MARKERS.items()}
    assert len({(m, figures.SWEEP_MARKERS[c][1], figures.SWEEP_MARKERS[c][2]) for c, m in markers.items()}) == len(markers)


def test_sweep_figure_shows_penetration_and_the_centre_distance():
    rows = [_row(1, "completed", -0.48, True), _row(7, "completed", 0.317, False)]
    rows[0]["min_centre_distance_m"], rows[1]["min_centre_distance_m"] = 0.17, 0.967
    fig = sweep_figure(rows, "avoidance.power")
    ax = fig.axes[0]
    assert ax.get_ylim()[0] < -0.48 and ax.get_ylabel() == "minimum surface distance [m]"
    assert _marked(fig, "collision") == [(1.0, -0.48)]
    fig = sweep_figure(rows, "avoidance.power", distance="centre", contact_m=0.65)
    ax = fig.axes[0]
    assert ax.get_ylim()[0] == 0.0 and ax.get_ylabel().startswith("minimum centre distance")
    assert _marked(fig, "collision") == [(1.0, 0.17)] and _marked(fig, "success") == [(7.0, 0.967)]
    assert any(np.allclose(ln.get_ydata(), 0.65) for ln in ax.get_lines())
    with pytest.raises(ValueError, match="surface"):
        sweep_figure(rows, "avoidance.power", distance="middle")


def test_sweep_rows_read_from_csv_text_are_classified():
    assert sweep_category({"status": "completed", "collision": "False", "arrived_all": "False"}) == "not_arrived"
    assert sweep_category({"status": "completed", "collision": "True", "arrived_all": "True"}) == "collision"
    assert sweep_category({"status": "completed", "collision": "False", "arrived_all": "True"}) == "success"


def test_sweep_category_uses_the_outcome_and_arrival():
    assert sweep_category({"status": "completed", "collision": False, "arrived_all": False}) == "not_arrived"
    assert sweep_category({"status": "completed", "collision": False, "uav1.arrived": True, "uav2.arrived": False}) == "not_arrived"
    assert sweep_category({"status": "completed", "collision": False, "outcome": "not-arrived"}) == "not_arrived"
    assert sweep_category({"status": "completed", "collision": False, "outcome": "success"}) == "success"
    assert sweep_category({"status": "collided", "collision": True}) == "collision"
    assert sweep_category({"status": "unfinished"}) == "unfinished"
    assert sweep_category({"outcome": "unfinished"}) == "unfinished"


# --- files and backend ------------------------------------------------------------------------


def test_save_figures_writes_png_and_pdf(tmp_path: Path):
    written = save_figures(hexarotor_run(2), tmp_path)
    names = {p.name for p in written}
    for stem in ("positions", "attitudes", "paths", "distance", "q"):
        assert {f"fig_{stem}.png", f"fig_{stem}.pdf"} <= names
    assert all(p.stat().st_size > 5000 for p in written)


@pytest.mark.skipif(not figures._can_fork(), reason="figures are drawn in parallel on Linux with 2+ cores only")
def test_figures_drawn_in_parallel_are_the_sequential_ones(tmp_path: Path):
    run = hexarotor_run(2)
    one, two = tmp_path / "one", tmp_path / "two"
    one.mkdir()
    two.mkdir()
    sequential = save_figures(run, one, formats=("png",), parallel=False)
    parallel = save_figures(run, two, formats=("png",), parallel=True)
    assert [p.name for p in parallel] == [p.name for p in sequential]  # same files, same order
    for a, b in zip(sequential, parallel, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name  # Agg draws the same pixels in either process


@pytest.mark.skipif(not figures._can_fork(), reason="figures are drawn in parallel on Linux with 2+ cores only")
def test_a_failure_in_the_forked_process_reaches_the_caller(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    def broken(run: LoadedRun) -> None:
        raise ValueError("cannot draw this one")

    monkeypatch.setitem(figures.FIGURES, "attitudes", broken)  # the second figure: the forked process draws it
    with pytest.raises(ValueError, match="cannot draw this one"):
        save_figures(hexarotor_run(2), tmp_path, formats=("png",))
    assert figures._FORK_INPUT is None


def test_viz_never_picks_the_backend():
    root = Path(figures.__file__).parent
    for path in root.glob("*.py"):
        assert not re.search(r"matplotlib\s*\.\s*use\s*\(|\buse\s*\(\s*['\"]Agg", path.read_text()), path


# --- recorded link shapes (multibody robots) ----------------------------------------------------


@pytest.fixture(scope="module")
def links_runs(tmp_path_factory):
    """Two carriers with arms (tests/test_shapes_results.py), 3-D with a rotorcraft part and planar, read back from their folders."""
    from sdreapf.results.files import load_results

    from .test_shapes_results import links_run

    tmp = tmp_path_factory.mktemp("links")
    return {"spatial": load_results(links_run(tmp / "spatial")), "planar": load_results(links_run(tmp / "planar", planar=True))}


def test_the_closest_shapes_figure_names_each_closest_shape_pair_and_the_margin(links_runs):

    run = links_runs["spatial"]
    fig = figures.closest_shapes_figure(run)
    assert fig is not None
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    table = run.closest_shapes
    assert table is not None
    _, per_sample = table.team_labels()
    pairs = list(dict.fromkeys(per_sample))
    assert len(pairs) >= 2 and labels[: len(pairs)] == pairs  # every shape pair that is ever the closest, in order of appearance
    assert "collision: safety margin 0.02 m" in labels
    closest = table.closest()
    assert closest is not None and closest.label == "left.tool - right.tool"
    assert f"min {closest.distance_m:.4g} m at t = {closest.t_s:.3f} s (left.tool - right.tool)" in labels
    # the curve spans 50 times its closest approach: a second panel shows the samples near it, the minimum inside
    assert len(fig.axes) == 2
    t0, t1 = fig.axes[1].get_xlim()
    d0, d1 = fig.axes[1].get_ylim()
    assert t0 < closest.t_s < t1 and d0 < 0.0 < 0.02 < closest.distance_m < d1
    # every curve point drawn is the team's closest distance at its sample (each segment coloured by the pair closest at its start)
    for line in fig.axes[0].lines:
        if (line.get_gid() or "").startswith("closest-shapes:"):
            pair = line.get_gid().split(":", 1)[1]
            y = np.asarray(line.get_ydata(), dtype=float)
            starts = [k for k in range(len(y)) if per_sample[k] == pair]
            assert starts and np.all(np.isfinite(y[starts]))
    assert texts_outside(fig) == []
    fig.canvas.draw()
    box = fig.legends[0].get_window_extent(fig.canvas.get_renderer())
    assert not any(box.overlaps(ax.get_window_extent()) for ax in fig.axes)


def test_the_closest_shapes_figure_is_drawn_only_for_recorded_shapes(links_runs, tmp_path: Path):
    assert figures.closest_shapes_figure(hexarotor_run(2)) is None
    assert figures.closest_shapes_figure(_plane_run(3)) is None
    names = {p.name for p in save_figures(links_runs["planar"], tmp_path, formats=("png",))}
    assert {"fig_closest_shapes.png", "fig_paths.png", "fig_distance.png"} <= names


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points p (M, dim) to the segment [a, b]."""
    d = b - a
    s = np.clip(((p - a) @ d) / max(float(d @ d), 1e-300), 0.0, 1.0) if float(d @ d) > 0 else np.zeros(len(p))
    return np.linalg.norm(p - (a + s[:, None] * d), axis=1)


def test_the_paths_figure_draws_the_recorded_link_shapes(links_runs):
    """Planar run: at each drawn instant every outline lies at its shape's radius from the recorded segment (the drawing is the recorded shapes)."""
    from .test_shapes_results import LABELS, RADII

    run = links_runs["planar"]
    fig = paths_figure(run)
    ax = fig.axes[0]
    marks = labelled_times(run)
    assert [role for _, role in marks] == ["start", "closest approach", "end"]
    for agent in ("left", "right"):
        out = run.outputs(agent)
        for k, _ in marks:
            (body,) = [c for c in ax.collections if c.get_gid() == f"body:{agent}:{k}"]
            outlines = body.get_segments()
            assert len(outlines) == len(LABELS)
            for label, r, outline in zip(LABELS, RADII, outlines, strict=True):
                a = np.array([out[f"shape.{label}.ax"][k], out[f"shape.{label}.ay"][k]])
                b = np.array([out[f"shape.{label}.bx"][k], out[f"shape.{label}.by"][k]])
                np.testing.assert_allclose(_segment_distance(np.asarray(outline), a, b), r, atol=1e-9)
    # the closest approach joins the closest shapes and names them
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(lab.startswith("closest approach: surface distance") and lab.endswith("(left.tool - right.tool)") for lab in labels)
    assert texts_outside(fig) == []


def test_the_3d_paths_figure_draws_the_links_and_the_rotorcraft_part(links_runs):
    run = links_runs["spatial"]
    fig = paths_figure(run)
    ax = _axes3d(fig)
    marks = labelled_times(run)
    assert len(_bodies(ax)) == 2 * len(marks)
    top = next(a for a in fig.axes if a.get_title() == "top view (x-y)")
    (body,) = [c for c in top.collections if c.get_gid() == "body:left:0"]  # the 3-D panel's lines, seen from above
    # the protective body sphere (2 great circles around the rotors), two capsules (2 rings, 4 sides, 4 cap arcs), the tool sphere
    # (3 great circles), six rotor arms and six discs
    assert len(body.get_segments()) == 2 + 2 * 10 + 3 + 6 + 6
    drawn = drawn_texts(fig)
    assert texts_outside(fig, drawn) == []


# --- big teams ----------------------------------------------------------------------------------


def _culled(run: LoadedRun) -> LoadedRun:
    """The run as a culled team records it: no pair series (the distance figure has nothing to show)."""
    run.summary["pairs"] = []
    for key in [k for k in run.columns if k.startswith(("d.", "dc."))]:
        del run.columns[key]
    return run


def _legend_texts(fig) -> list[str]:
    return [t.get_text() for legend in fig.legends for t in legend.get_texts()]


def test_figures_of_a_big_team_draw_the_page_s_robots_in_colour_and_the_others_grey_in_one_collection():
    from sdreapf.viz.viewer import DETAIL_AGENTS
    from sdreapf.viz.viewer.data import team_split

    size = figures.BIG_TEAM + 2
    run = hexarotor_run(size, n=41, q_active=tuple(range(size)))
    agents = run.agent_names()
    detailed, crowd, _ = team_split(run, agents, run.t)
    assert len(detailed) == DETAIL_AGENTS and len(crowd) == size - DETAIL_AGENTS
    view = figures.team_view(run)
    assert view is not None and view.detailed == detailed and view.crowd == crowd and view.step == 1
    for make in (figures.positions_figure, figures.attitudes_figure, paths_figure, distance_figure, q_figure):
        fig = make(run)  # warnings are errors in the tests: no tight_layout warning either
        texts = _legend_texts(fig)
        assert not set(texts) & set(agents), make.__name__  # no legend entry per robot
        assert any(t.startswith(f"{DETAIL_AGENTS} of {size:,} robots in colour, nearest ") for t in texts) or make is distance_figure, texts
        assert not [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]  # no colour bar naming the robots
        # every panel (the 3-D one too) has the collection; a 3-D collection's segments are only known once drawn: count them in the 2-D panels
        assert all(len([c for c in ax.collections if c.get_gid() == "crowd"]) == 1 for ax in fig.axes if ax.get_label() != "<colorbar>")
        plotted = [ax for ax in fig.axes if not isinstance(ax, Axes3D)]
        for ax in plotted:
            grey = [c for c in ax.collections if c.get_gid() == "crowd"]
            assert len(grey) == 1, (make.__name__, ax.get_title())
            lines = [ln for ln in ax.get_lines() if len(np.asarray(ln.get_xdata())) > 2]  # curves, not markers or axis lines
            # the coloured robots (and, in the distance figure, the minimum and the closest pair) as lines, the others in the collection
            assert len(lines) <= DETAIL_AGENTS + 2, make.__name__
            want = len(crowd) if make is not distance_figure else len(run.pair_distances()) - 1
            assert len(grey[0].get_segments()) == want, make.__name__
        assert texts_outside(fig) == [], make.__name__
        plt.close(fig)
    # the paths figure draws the bodies of the coloured robots only: the page's choice
    fig = paths_figure(run)
    drawn = {str(c.get_gid()).split(":")[1] for c in _axes3d(fig).collections if str(c.get_gid()).startswith("body:")}
    assert drawn == {agents[i] for i in detailed}
    plt.close(fig)


def test_a_big_team_s_grey_curves_are_thinned_in_time_and_the_figure_says_so():
    size = figures.BIG_TEAM + 1
    run = _culled(hexarotor_run(size, n=2 * figures.CROWD_SAMPLES + 101, q_active=tuple(range(size))))
    view = figures.team_view(run)
    assert view is not None and view.step == 3
    assert view.samples[0] == 0 and view.samples[-1] == run.t.size - 1 and np.all(np.diff(view.samples) <= 3)
    assert distance_figure(run) is None  # no pair recorded
    for make in (figures.positions_figure, paths_figure, q_figure):
        fig = make(run)
        assert any(t.endswith("grey, through every 3rd sample") for t in _legend_texts(fig)), make.__name__
        ax = next(ax for ax in fig.axes if not isinstance(ax, Axes3D))
        (grey,) = [c for c in ax.collections if c.get_gid() == "crowd"]
        assert {len(s) for s in grey.get_segments()} == {view.samples.size}
        plt.close(fig)


def test_teams_up_to_the_threshold_get_every_robot_in_full():
    run = hexarotor_run(figures.BIG_TEAM, n=5, q_active=())
    assert figures.team_view(run) is None
    fig = paths_figure(run)
    ax = _axes3d(fig)
    assert {str(c.get_gid()).split(":")[1] for c in ax.collections if str(c.get_gid()).startswith("body:")} == set(run.agent_names())
    assert not [c for a in fig.axes for c in a.collections if c.get_gid() == "crowd"]
    plt.close(fig)


def test_an_agent_s_entry_is_read_in_place_from_either_form_of_geometry():
    run = hexarotor_run(2)
    assert drawings.agent_entry(run, "uav2") is run.geometry["agents"]["uav2"]  # no copy of the team per look-up
    assert drawings.agent_entry(run, "nobody") == {}
    run.geometry["agents"]["uav2"]["drawing"] = {"body": "sphere", "radius_m": 0.2}  # changed in place: seen at the next call
    assert drawings.drawing(run, "uav2") == drawings.Ball(0.2)
    entries = [{"name": "uav1", "shapes": [{"kind": "sphere", "radius_m": 0.1}]}, {"name": "uav1", "shapes": [{"kind": "sphere", "radius_m": 0.3}]}]
    listed = LoadedRun(run.summary, run.columns, run.scenario, {"agents": entries})
    # an older folder's list of entries: the last of a repeated name, as agent_entries keeps it
    assert drawings.agent_entry(listed, "uav1") == drawings.agent_entries(listed)["uav1"]
    assert drawings.protective_radius(listed, "uav1") == 0.3
