"""The data document of a viewer page, built from a results folder (:class:`LoadedRun`) alone.

Thinning: a run of ``N`` samples is shown at ``F <= N`` frames, the samples
``round(linspace(0, N - 1, F))`` plus the sample of the closest approach (of the distance the
page shows) and the first sample in collision, so that thinning never hides the minimum or the
first contact. ``F = min(N, max_frames)``, lowered further (down to :data:`MIN_FRAMES`) so
that the page carries at most ``max_values`` numbers; the defaults (800 frames, 400 000 numbers,
about 2.1 MB in base64) keep a 16-robot swap at 800 frames and a 100-robot one at ~440.

Big teams (more than :data:`THIN_AGENTS` robots; smaller teams' documents carry no ``crowd`` or
``thinning``): :data:`DETAIL_AGENTS` robots are drawn in full as below (``agents``: bodies,
paths at every frame, nearest distances, channels), the ones whose collision points are nearest
the closest approach at its time (the midpoint of the pair ``summary.min_distance_pair`` at
``t_min_distance_s``; without one, the team's centroid at the first sample), listed in scenario
order. The others are a ``crowd`` of dots: ``names``, ``index`` (their places in the team,
scenario order), ``colors``, ``radius_m`` (the largest protective radius among them, for the dot
size), ``goals`` (M, 3), ``frames`` (Fc,) indices into the page's frames (first and last
included, evenly spaced) and ``path`` (Fc, M, 3) their collision points there, drawn straight
between (the page interpolates in time). ``Fc = min(F, max(2, crowd budget // (3 M)))`` with the
crowd budget ``CROWD_SHARE * max_values`` numbers; the robots in full share the rest, with the
frame count chosen as above. ``thinning`` states it (``agents``, ``detailed``, ``crowd``,
``frames``, ``crowd_frames``, ``anchor``, ``text``: the sentence the page shows). The distance
``pairs`` then name robots by their place in the team (``a``, ``b``) and list only the pairs that
are the closest at some frame.

Encoding: each array is little-endian float32, base64-encoded, with its shape
(``{"shape": [...], "b64": "..."}``); positions are rounded to 1 mm, angles to 1e-4 rad and
distances to 0.1 mm before the conversion (non-finite values stay NaN). Channels (``apf.q``,
``cbf.h_min`` ...) keep float32 precision, since they may span decades.

Bodies (``kind`` of each agent), from the drawing recorded in ``geometry.json``
(:mod:`sdreapf.viz.drawings`; never from the model name):

* ``rotorcraft``: ``position`` (F, 3) = the drawing's position states (None: the same as
  ``path``) and ``attitude`` (F, 3) = its roll, pitch and yaw states, drawn as ``rotors`` arms of
  ``arm_length_m`` (arm k at ``2 pi k / rotors`` from the body +x axis) with a rotor ring of
  ``rotor_radius_m`` at each tip, turned by ``R = Rz(psi) Ry(theta) Rx(phi)`` (as
  :meth:`sdreapf.viz.drawings.Rotorcraft.lines`), inside the protective sphere of ``radius_m``;
* ``planar-chain``: ``links`` (F, L + 1, 3) = base, joints and tool in the x-y plane (z = 0, as
  :meth:`sdreapf.viz.drawings.PlanarChain.points`), links as cylinders of ``link_radius_m``, the
  tool a sphere of ``tool_radius_m`` (the drawing's radii; where it records 0, 1.5 % and 2 % of the
  reach, so that the body stays visible); ``link_collision``: the links are collision shapes;
* ``links`` (the recorded shapes of a multibody robot, :class:`sdreapf.viz.drawings.Links`):
  ``labels`` and ``shape_radius_m`` (k,) of its shapes, ``ends`` (F, k, 2, 3) = per frame each
  shape's segment ends a, b (z = 0 for planar runs), drawn as a cylinder with a ball at each end (a
  ball alone where a = b); ``protective`` (k,) marks the rotorcraft's protective sphere (a sphere
  at the vehicle's centre), drawn translucent and shown like the other protective spheres;
  ``rotorcraft``: None, or the vehicle part as for a ``rotorcraft`` body (``rotors``,
  ``arm_length_m``, ``rotor_radius_m``, ``position`` (F, 3), ``attitude`` (F, 3)). A links robot
  whose shape outputs were not recorded is drawn as its rotorcraft part, else as a ``point``;
* ``point`` (anything else, e.g. a ball drawing or a folder without drawings): a sphere of
  ``radius_m`` at ``path``.

Every agent has ``path`` (F, 3), its collision point (2-D runs get z = 0). Distances: the same
choice as the figures (:func:`sdreapf.viz.common.distance_view`: centre distance for teams drawn
as rotorcraft with equal spheres, surface distance otherwise), per agent the distance to its nearest
neighbour (``nearest``) and to the nearest obstacle (``nearest_obstacle``, surface distance),
per frame the minimum over pairs and the pair attaining it, and the series of every pair up to
:data:`MAX_PAIR_CURVES` pairs (beyond: the closest pair's series only).

When some robot's shapes are recorded, ``distance.shapes`` holds the team's closest shape pair
per frame (:mod:`sdreapf.results.shapes`): ``labels`` (names ``left.forearm - right.tool``),
``closest`` (F,) index into them (NaN where none), ``points`` (F, 2, 3) the closest points of
those shapes' segments (a sphere's centre; the page joins them instead of the reference
points), ``minimum`` (F,) their surface distance.

Colour cues: a robot is in *collision* at a frame when its nearest distance is below
``contact_m + margin_m`` (or its obstacle distance below ``margin_m``), a *near miss* when below
that plus ``near_m``; ``near_m`` defaults to a quarter of the smallest contact distance of two
robots' shapes (:func:`near_miss_m`).
"""

from __future__ import annotations

import base64
import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.colors import to_hex

from ..._version import __version__
from ...results.files import LoadedRun
from .. import scene
from ..common import agent_info, distance_view, goal_point, split_pair
from ..drawings import Drawing, Links, PlanarChain, Rotorcraft, agent_entries, agent_shapes, drawing, protective_radius
from ..style import agent_colors

FORMAT = "sdreapf-view/2"
"""Version tag of the data document (the page's script checks it)."""

MAX_FRAMES = 800
"""Default upper bound on the frames of a page."""

MAX_VALUES = 400_000
"""Default upper bound on the numbers a page carries (float32: 4 bytes each, 4/3 more in base64)."""

MIN_FRAMES = 200
"""The value budget never thins a run below this many frames (or its sample count)."""

THIN_AGENTS = 128
"""Teams of more robots than this get a thinned page (see the module docstring); up to it, every robot in full."""

DETAIL_AGENTS = 48
"""Robots drawn in full in a thinned page (the rest are dots)."""

CROWD_SHARE = 0.375
"""Share of ``max_values`` the crowd's paths of a thinned page may carry."""

MAX_PAIR_CURVES = 6
"""Teams with at most this many pairs get every pair's distance curve."""

POSITION_STEP_M = 1e-3
ANGLE_STEP_RAD = 1e-4
DISTANCE_STEP_M = 1e-4


def encode(values: np.ndarray, step: float | None = None) -> dict[str, Any]:
    """``{"shape", "b64"}`` of ``values`` as little-endian float32, rounded to ``step`` first when given.

    Values beyond float32's range (a diverged run: 1e39 m) become +-inf, which the page treats as
    missing, like nan.
    """
    a = np.asarray(values, dtype=np.float64)
    if step is not None:
        with np.errstate(invalid="ignore", over="ignore"):
            a = np.round(a / step) * step
    with np.errstate(over="ignore"):
        data = np.ascontiguousarray(a, dtype="<f4")
    return {"shape": list(a.shape), "b64": base64.b64encode(data.tobytes()).decode("ascii")}


def decode(entry: Mapping[str, Any]) -> np.ndarray:
    """The array of an :func:`encode` entry (float32, its shape)."""
    raw = np.frombuffer(base64.b64decode(entry["b64"]), dtype="<f4")
    return raw.reshape(tuple(entry["shape"]))


def frame_indices(n_samples: int, n_frames: int, keep: Sequence[int] = ()) -> np.ndarray:
    """Sorted unique sample indices: ``n_frames`` evenly spaced (first and last included) plus ``keep``."""
    if n_samples <= 0:
        return np.zeros(0, dtype=int)
    even = np.round(np.linspace(0, n_samples - 1, max(min(n_frames, n_samples), 1))).astype(int)
    extra = np.array([k for k in keep if 0 <= k < n_samples], dtype=int)
    return np.unique(np.concatenate([even, extra]))


def _pad3(points: np.ndarray) -> np.ndarray:
    """(N, dim) points as (N, 3), z = 0 for planar runs."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2:
        return np.zeros((0, 3))
    return np.pad(points[:, :3], ((0, 0), (0, max(0, 3 - points.shape[1]))))


def _radii(run: LoadedRun, agent: str) -> list[float]:
    return [float(s["radius_m"]) for s in agent_shapes(run, agent) if isinstance(s.get("radius_m"), int | float)]


def near_miss_m(run: LoadedRun) -> float:
    """A quarter of the smallest contact distance of two robots (sum of their smallest shape radii).

    Robots without recorded shapes count with their protective radius; 0.05 m when nothing is known.
    """
    smallest = []
    for a in run.agent_names():
        radii = _radii(run, a)
        r = min(radii) if radii else protective_radius(run, a)
        if r is not None and r > 0:
            smallest.append(r)
    smallest.sort()
    if len(smallest) >= 2:
        return 0.25 * (smallest[0] + smallest[1])
    return 0.25 * 2 * smallest[0] if smallest else 0.05


def _body_values_per_frame(body: Drawing) -> int:
    """Numbers per frame a body sends beyond its path: a rotorcraft's attitude (3), a chain's points (3 (L + 1))."""
    if isinstance(body, Rotorcraft):
        return 3
    if isinstance(body, PlanarChain):
        return 3 * (len(body.link_lengths_m) + 1)
    if isinstance(body, Links):
        return 6 * len(body.labels) + (6 if body.rotorcraft is not None else 0)
    return 0


def _agent_entry(run: LoadedRun, agent: str, color: str, frames: np.ndarray) -> dict[str, Any]:
    """Body description (from the recorded drawing) and per-frame arrays of one agent."""
    states = run.states(agent)
    body = drawing(run, agent)
    path = _pad3(run.points(agent))[frames] if run.points(agent).size else np.full((frames.size, 3), np.nan)
    goal = goal_point(run, agent)
    entry: dict[str, Any] = {
        "name": agent,
        "model": scene.agent_model(run, agent) or "unknown",
        "color": color,
        "goal": None if goal is None else [float(v) for v in np.pad(goal[:3], (0, max(0, 3 - goal.size)))],
        "path": encode(path, POSITION_STEP_M),
    }
    radii = _radii(run, agent)
    if isinstance(body, Links):
        found = body.ends(run.outputs(agent), frames)
        vehicle = body.rotorcraft
        if found is not None:
            return entry | _links_entry(body, found, vehicle.poses(states, frames) if vehicle is not None else None)
        body = vehicle if vehicle is not None else body  # its shapes were not recorded: the vehicle part, or the point
    pose = body.poses(states, frames) if isinstance(body, Rotorcraft) else None
    joints = body.joint_angles(states, frames) if isinstance(body, PlanarChain) else None
    if isinstance(body, Rotorcraft) and pose is not None:
        # a reference point at the body centre (as for the built-in rotorcraft) is not sent twice
        same = bool(np.allclose(pose[:, :3], path, atol=POSITION_STEP_M / 2, equal_nan=True))
        entry |= {
            "kind": "rotorcraft",
            "rotors": body.rotors,
            "arm_length_m": body.arm_length_m,
            "rotor_radius_m": body.rotor_radius_m,
            "radius_m": protective_radius(run, agent) or body.radius_m,
            "position": None if same else encode(pose[:, :3], POSITION_STEP_M),
            "attitude": encode(pose[:, 3:], ANGLE_STEP_RAD),
        }
    elif isinstance(body, PlanarChain) and joints is not None:
        n_points = len(body.link_lengths_m) + 1
        links = np.array([_pad3(body.points(q)) if np.all(np.isfinite(q)) else np.full((n_points, 3), np.nan) for q in joints]).reshape(-1, n_points, 3)
        entry |= {
            "kind": "planar-chain",
            # a radius of 0 records links that are no collision shapes: they are drawn thin, not invisible
            "link_radius_m": body.link_radius_m if body.link_radius_m > 0 else 0.015 * body.reach_m,
            "link_collision": any(s.get("kind") == "capsule" for s in agent_shapes(run, agent)),
            "tool_radius_m": body.tool_radius_m if body.tool_radius_m > 0 else 0.02 * body.reach_m,
            "links": encode(links, POSITION_STEP_M),
        }
    else:
        r = protective_radius(run, agent)
        entry |= {"kind": "point", "radius_m": r if r else (max(radii) if radii else 0.05)}
    return entry


def _links_entry(body: Links, ends: tuple[np.ndarray, np.ndarray], pose: np.ndarray | None) -> dict[str, Any]:
    """The ``links`` fields of an agent (see the module docstring) from its (F, k, dim) shape ends and its rotorcraft's (F, 6) pose (None: none)."""
    a, b = (np.pad(v[..., :3], ((0, 0), (0, 0), (0, max(0, 3 - v.shape[2])))) for v in ends)
    vehicle = body.rotorcraft if pose is not None else None
    centre = None
    if vehicle is not None and pose is not None:
        finite = np.flatnonzero(np.all(np.isfinite(pose[:, :3]), axis=1))
        centre = pose[finite[0], :3] if finite.size else None
    first = np.flatnonzero(np.all(np.isfinite(a), axis=(1, 2)) & np.all(np.isfinite(b), axis=(1, 2)))
    protective = body.protective(a[first[0]], b[first[0]], centre) if first.size else [False] * len(body.labels)
    entry: dict[str, Any] = {
        "kind": "links",
        "labels": list(body.labels),
        "shape_radius_m": [float(r) for r in body.radius_m],
        "ends": encode(np.stack([a, b], axis=2), POSITION_STEP_M),
        "protective": protective,
        "radius_m": 0.0,  # no extra sphere at the reference point: the shapes are the collision geometry
        "rotorcraft": None,
    }
    if vehicle is not None and pose is not None:
        entry["rotorcraft"] = {
            "rotors": vehicle.rotors,
            "arm_length_m": vehicle.arm_length_m,
            "rotor_radius_m": vehicle.rotor_radius_m,
            "position": encode(pose[:, :3], POSITION_STEP_M),
            "attitude": encode(pose[:, 3:], ANGLE_STEP_RAD),
        }
    return entry


def _body_points(e: Mapping[str, Any]) -> tuple[np.ndarray, float]:
    """(M, 3) points an agent's body occupies over the frames (its path, a chain's joints, a links robot's shape ends) and its reach beyond them (m)."""
    if e["kind"] == "planar-chain":
        return decode(e["links"]).reshape(-1, 3).astype(np.float64), float(e.get("tool_radius_m") or 0.0)
    if e["kind"] == "links":
        reach = max(e["shape_radius_m"], default=0.0)
        if e.get("rotorcraft"):
            reach = max(reach, float(e["rotorcraft"]["arm_length_m"]) + float(e["rotorcraft"]["rotor_radius_m"]))
        return np.vstack([decode(e["path"]).reshape(-1, 3), decode(e["ends"]).reshape(-1, 3)]).astype(np.float64), float(reach)
    return decode(e["path"]).reshape(-1, 3).astype(np.float64), float(e.get("radius_m") or e.get("tool_radius_m") or 0.0)


def _shape_frames(run: LoadedRun, frames: np.ndarray) -> dict[str, Any] | None:
    """``distance.shapes`` (see the module docstring), None when no robot's shapes are recorded."""
    table = run.closest_shapes
    if table is None:
        return None
    low, labels = table.team_labels()
    names = list(dict.fromkeys(labels[k] for k in frames if labels[k]))
    index = {name: i for i, name in enumerate(names)}
    points = table.closest_points(frames)
    points = np.pad(points[..., :3], ((0, 0), (0, 0), (0, max(0, 3 - points.shape[2]))))
    return {
        "labels": names,
        "closest": encode(np.array([index[labels[k]] if labels[k] else np.nan for k in frames], dtype=np.float64)),
        "points": encode(points, POSITION_STEP_M),
        "minimum": encode(low[frames], DISTANCE_STEP_M),
    }


def _nearest(view_series: Mapping[str, np.ndarray], agents: Sequence[str], frames: np.ndarray) -> dict[str, np.ndarray]:
    """Per agent the smallest distance of the pairs it belongs to, at the frames (inf without a pair)."""
    out = {a: np.full(frames.size, np.inf) for a in agents}
    for pair, d in view_series.items():
        a, b = split_pair(pair, agents)
        values = np.where(np.isfinite(d[frames]), d[frames], np.inf)
        for name in (a, b):
            if name in out:
                out[name] = np.minimum(out[name], values)
    return {a: np.where(np.isfinite(v), v, np.nan) for a, v in out.items()}


def _first_collision(run: LoadedRun) -> int | None:
    when = (run.summary or {}).get("first_collision_s")
    if when is None or run.t.size == 0:
        return None
    return int(np.argmin(np.abs(run.t - float(when))))


def _bounds(entries: Sequence[Mapping[str, Any]], obstacles: Sequence[Mapping[str, Any]], crowd: Mapping[str, Any] | None = None) -> list[list[float]]:
    """Box (2, 3) around the paths, goals, bodies (the crowd's dots too) and bounded obstacle extents."""
    chunks = []
    for e in entries:
        p, pad = _body_points(e)
        chunks += [p - pad, p + pad]
        if e["goal"] is not None:
            chunks.append(np.asarray(e["goal"], dtype=np.float64)[None, :])
    if crowd is not None:
        p, pad = decode(crowd["path"]).reshape(-1, 3).astype(np.float64), float(crowd["radius_m"])
        chunks += [p - pad, p + pad, decode(crowd["goals"]).reshape(-1, 3).astype(np.float64)]
    lo, hi = _box(chunks, obstacles)
    return [[float(v) for v in lo], [float(v) for v in hi]]


def _box(chunks: Sequence[np.ndarray], obstacles: Sequence[Mapping[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
    """Corners (3,), (3,) of the finite points of ``chunks`` (each (k, 3)) and the bounded obstacles (the origin if none)."""
    data = np.vstack(chunks) if chunks else np.zeros((1, 3))
    data = data[np.all(np.isfinite(data), axis=1)]
    if data.size == 0:
        data = np.zeros((1, 3))
    lo, hi = data.min(axis=0), data.max(axis=0)
    extent = scene.obstacle_bounds(obstacles, 3) if obstacles else None
    if extent is not None:
        lo = np.where(np.isfinite(extent[0]), np.minimum(lo, extent[0]), lo)
        hi = np.where(np.isfinite(extent[1]), np.maximum(hi, extent[1]), hi)
    return lo, hi


def _focus(entries: Sequence[Mapping[str, Any]], obstacles: Sequence[Mapping[str, Any]], crowd: Mapping[str, Any] | None = None) -> list[list[float]]:
    """Box (2, 3) the cameras frame: starts, goals and bounded obstacles, padded by the bodies' sizes (the crowd's too).

    Not the whole paths: a run that diverges (robots thrown 100 m away) would otherwise shrink
    the task to a dot; the user zooms out to see the excursion.
    """
    chunks = []
    for e in entries:
        p = decode(e["path"]).reshape(-1, 3).astype(np.float64)
        p = p[np.all(np.isfinite(p), axis=1)][:1]
        if e["kind"] == "planar-chain":
            links = decode(e["links"]).astype(np.float64)
            first = links.reshape(-1, 3)
            p = np.vstack([p, first[np.all(np.isfinite(first), axis=1)][: links.shape[1]]])
        if e["kind"] == "links":
            ends = decode(e["ends"]).astype(np.float64)
            first = ends.reshape(-1, 3)
            p = np.vstack([p, first[np.all(np.isfinite(first), axis=1)][: 2 * ends.shape[1]]])
        _, pad = _body_points(e)
        chunks += [p - pad, p + pad]
        if e["goal"] is not None:
            g = np.asarray(e["goal"], dtype=np.float64)[None, :]
            chunks += [g - pad, g + pad]
    if crowd is not None:
        path, pad = decode(crowd["path"]).astype(np.float64), float(crowd["radius_m"])
        for p in (path[0], decode(crowd["goals"]).astype(np.float64)):  # the starts (first crowd frame) and the goals
            chunks += [p - pad, p + pad]
    lo, hi = _box(chunks, obstacles)
    pad = 0.1 * float(np.max(hi - lo)) + 0.05
    return [[float(v) for v in lo - pad], [float(v) for v in hi + pad]]


def _points3(run: LoadedRun, agent: str) -> np.ndarray:
    """(N, 3) collision point of ``agent`` (z = 0 for planar runs; NaN for a robot without one)."""
    points = run.points(agent)
    return _pad3(points) if points.size else np.full((run.t.size, 3), np.nan)


def team_split(run: LoadedRun, agents: Sequence[str], t: np.ndarray) -> tuple[list[int], list[int], str]:
    """Places in the team of the robots drawn in full and of the crowd, and what the full ones are nearest (see the module docstring)."""
    if len(agents) <= THIN_AGENTS or t.size == 0:
        return list(range(len(agents))), [], ""
    summary = run.summary or {}
    pair, when = summary.get("min_distance_pair"), summary.get("t_min_distance_s")
    anchor, label, k = None, "", 0
    if isinstance(pair, list) and len(pair) == 2 and all(a in agents for a in pair) and isinstance(when, int | float) and math.isfinite(when):
        k = int(np.argmin(np.abs(t - float(when))))
        ends = np.array([_points3(run, a)[k] for a in pair])
        if np.all(np.isfinite(ends)):
            anchor, label = ends.mean(axis=0), f"the closest approach ({pair[0]}-{pair[1]} at t = {t[k]:.4g} s)"
    positions = np.array([_points3(run, a)[k] for a in agents])
    if anchor is None:
        finite = positions[np.all(np.isfinite(positions), axis=1)]
        anchor = finite.mean(axis=0) if finite.size else np.zeros(3)
        label = f"the team's centroid at t = {t[k]:.4g} s"
    gap = np.linalg.norm(positions - anchor, axis=1)
    order = np.argsort(np.where(np.isfinite(gap), gap, np.inf), kind="stable")
    detailed = sorted(int(i) for i in order[:DETAIL_AGENTS])
    chosen = set(detailed)
    return detailed, [i for i in range(len(agents)) if i not in chosen], label


def _crowd_entry(run: LoadedRun, names: Sequence[str], team_index: Sequence[int], colors: Sequence[str], frames: np.ndarray, budget: int) -> dict[str, Any]:
    """The ``crowd`` of a thinned page (see the module docstring): dots whose paths carry at most ``budget`` numbers."""
    m = len(names)
    count = min(int(frames.size), max(2, budget // (3 * m)))
    sub = np.unique(np.round(np.linspace(0, frames.size - 1, count)).astype(int)) if frames.size else np.zeros(0, dtype=int)
    path = np.stack([_points3(run, a)[frames[sub]] for a in names], axis=1) if sub.size else np.zeros((0, m, 3))
    goals = []
    for a in names:
        g = goal_point(run, a)
        goals.append(np.full(3, np.nan) if g is None else np.pad(np.asarray(g[:3], dtype=np.float64), (0, max(0, 3 - g.size))))
    # each robot's radius from a view of the run holding its geometry entry alone: agent_entries copies every robot's entry per call
    entries, geometry = agent_entries(run), dict(run.geometry or {})
    alone = (dataclasses.replace(run, geometry={**geometry, "agents": {a: entries.get(a, {})}}) for a in names)
    radii = [r for r in (protective_radius(view, a) for view, a in zip(alone, names, strict=True)) if r]
    return {
        "names": list(names),
        "index": [int(i) for i in team_index],
        "colors": [colors[i] for i in team_index],
        "radius_m": max(radii) if radii else 0.05,
        "goals": encode(np.array(goals), POSITION_STEP_M),
        "frames": [int(i) for i in sub],
        "path": encode(path, POSITION_STEP_M),
    }


def _summary_facts(run: LoadedRun) -> dict[str, Any]:
    s = run.summary or {}
    keys = ("scenario", "status", "outcome", "message", "collision", "contacts", "arrived_all", "min_distance_m", "t_min_distance_s",
            "min_centre_distance_m", "first_collision_s", "t_end_s", "n_agents", "responsibility_rule", "dt_s")  # fmt: skip
    facts = {k: s.get(k) for k in keys if k in s}
    facts["controllers"] = sorted({str(a.get("controller", {}).get("kind", "")) for a in s.get("agents", {}).values()} - {""})
    return facts


def page_data(run: LoadedRun, *, max_frames: int = MAX_FRAMES, max_values: int = MAX_VALUES, near_m: float | None = None) -> dict[str, Any]:
    """The JSON-ready document the page's script draws (see the module docstring)."""
    team = run.agent_names()
    t = np.asarray(run.t, dtype=np.float64)
    n = int(t.size)
    detailed, crowd_index, anchor = team_split(run, team, t)
    agents = [team[i] for i in detailed]
    crowd_budget = int(CROWD_SHARE * max_values) if crowd_index else 0
    # without pair series there is no distance view (distance_view would say so after measuring every robot's radius)
    view = distance_view(run) if n and (run.pair_distances() or run.centre_distances()) else None
    channel_names = list(dict.fromkeys(c for a in agents for c in agent_info(run, a).get("channel_names", [])))
    obstacles = scene.obstacles(run)
    # numbers per frame: body (attitude or link points) beyond the path, path, nearest, channels ...
    bodies = [drawing(run, a) for a in agents]
    per_frame = sum(_body_values_per_frame(b) for b in bodies) + (8 if any(isinstance(b, Links) for b in bodies) else 0)  # + distance.shapes
    per_frame += (
        len(agents) * (4 + len(channel_names) + (1 if obstacles else 0)) + 3 + (len(view.series) if view and len(view.series) <= MAX_PAIR_CURVES else 1)
    )
    budget_frames = max(MIN_FRAMES, (max_values - crowd_budget) // max(per_frame, 1))
    keep: list[int] = []
    closest = view.closest(t) if view is not None else None
    if closest is not None:
        keep.append(closest[0])
    first = _first_collision(run)
    if first is not None:
        keep.append(first)
    frames = frame_indices(n, min(max_frames, budget_frames), keep)
    colors = [to_hex(c) for c in agent_colors(len(team))]
    entries = [_agent_entry(run, team[i], colors[i], frames) for i in detailed]
    crowd = _crowd_entry(run, [team[i] for i in crowd_index], crowd_index, colors, frames, crowd_budget) if crowd_index else None
    for e in entries:
        a = e["name"]
        channels = run.channels(a)
        e["channels"] = {c: encode(np.asarray(channels[c], float)[frames]) for c in channel_names if c in channels}
        od = [np.asarray(v, float)[frames] for v in run.obstacle_distances(a).values()] if obstacles else []
        if od:
            stacked = np.vstack([np.where(np.isfinite(v), v, np.inf) for v in od]).min(axis=0)
            e["nearest_obstacle"] = encode(np.where(np.isfinite(stacked), stacked, np.nan), DISTANCE_STEP_M)
    distance: dict[str, Any] | None = None
    if view is not None:
        nearest = _nearest(view.series, team, frames)
        for e in entries:
            e["nearest"] = encode(nearest[e["name"]], DISTANCE_STEP_M)
        low, who = view.minimum()
        pair_names = list(view.series)
        if crowd is not None:  # a thinned page lists the pairs it points at: the closest at some frame
            pair_names = list(dict.fromkeys([*(who[k] for k in frames), *([closest[1]] if closest is not None else [])]))
        index = {p: i for i, p in enumerate(pair_names)}
        pair_agents = [split_pair(p, team) for p in pair_names]
        distance = {
            "kind": view.kind,
            "label": view.label,
            "contact_m": view.contact_m,
            "contact_label": view.contact_label,
            "margin_m": view.margin_m,
            "near_m": near_miss_m(run) if near_m is None else float(near_m),
            "pair_count": len(view.series),
            "minimum": encode(low[frames], DISTANCE_STEP_M),
            "closest_pair": encode(np.array([index[who[k]] for k in frames], dtype=np.float64)),
            "pairs": [{"name": p, "a": team.index(a), "b": team.index(b)} for p, (a, b) in zip(pair_names, pair_agents, strict=True)],
            "curves": {},
        }
        shown = list(view.series) if len(view.series) <= MAX_PAIR_CURVES else ([closest[1]] if closest is not None else [])
        distance["curves"] = {p: encode(view.series[p][frames], DISTANCE_STEP_M) for p in shown}
        if closest is not None:
            k, pair, value = closest
            distance["closest"] = {"pair": pair, "t_s": float(t[k]), "value_m": value, "frame": int(np.searchsorted(frames, k))}
        shape_frames = _shape_frames(run, frames)
        if shape_frames is not None:
            distance["shapes"] = shape_frames
    document = {
        "format": FORMAT,
        "sdreapf_version": __version__,
        "title": str((run.summary or {}).get("scenario", "run")),
        "summary": _summary_facts(run),
        "dim": int(run.points(team[0]).shape[1]) if team and n else 3,
        "samples": n,
        "frames": int(frames.size),
        "sample_index": [int(k) for k in frames],
        "t": encode(t[frames]),
        "agents": entries,
        "channels": channel_names,
        "obstacles": obstacles,
        "distance": distance,
        "bounds": _bounds(entries, obstacles, crowd),
        "focus": _focus(entries, obstacles, crowd),
        "rounding": {"position_m": POSITION_STEP_M, "angle_rad": ANGLE_STEP_RAD, "distance_m": DISTANCE_STEP_M},
    }
    if crowd is not None:
        document["crowd"] = crowd
        document["thinning"] = _thinning(len(team), detailed, crowd, int(frames.size), anchor, distance is not None, bool(channel_names))
    return dict(_json_safe(document))


def _thinning(n_team: int, detailed: Sequence[int], crowd: Mapping[str, Any], n_frames: int, anchor: str, distances: bool, channels: bool) -> dict[str, Any]:
    """The ``thinning`` entry of a thinned page: counts and the sentence the page shows."""
    k, m, fc = len(detailed), len(crowd["names"]), len(crowd["frames"])
    full = ", ".join([f"bodies and paths at all {n_frames} frames", *(["distances"] if distances else []), *(["channels"] if channels else [])])
    text = (
        f"{n_team} robots, thinned for the page: {k} drawn in full ({full}), the {k} nearest {anchor}; "
        f"the other {m} as dots, their paths at {fc} of the {n_frames} frames (straight between)."
    )
    return {"agents": n_team, "detailed": list(detailed), "crowd": m, "frames": n_frames, "crowd_frames": fc, "anchor": anchor, "text": text}


def _json_safe(value: Any) -> Any:
    """``value`` with non-finite numbers as None (JSON has no inf or NaN)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value
