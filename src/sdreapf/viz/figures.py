"""Figures of a results folder (the paper's Figs. 5-9 equivalents), drawn from the files alone.

Every function takes a :class:`sdreapf.results.files.LoadedRun` and returns a matplotlib
Figure, or None when the run has nothing to show (no distance figure for a single agent, no q
figure without an active avoidance term): there are no empty placeholder figures. Data are read
through the run's accessors only (``run.states(agent)``, ``run.channels(agent)``,
``run.points(agent)``, ``run.pair_distances()``, ``run.centre_distances()``, ``run.geometry``).
:func:`save_figures` writes PNG (for viewing) and PDF (vector, for papers) of each.

Bodies are drawn as each robot's recorded drawing says (:mod:`sdreapf.viz.drawings`). Distances:
a team drawn as rotorcraft with equal protective spheres is shown with the centre distance (the
paper's d, Figs. 8 and 9) and the contact line at the sum of the sphere radii (0.65 m for the
paper's vehicles); any other team with the surface distance, contact at 0. A team with recorded
link shapes (multibody robots) also gets the closest shape pair over time
(:func:`closest_shapes_figure`, from :mod:`sdreapf.results.shapes`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from ..results.files import LoadedRun
from ..results.summary import FAILED_STATUSES as SUMMARY_FAILED
from . import scene
from .arm import arm_figures, is_arm_run
from .common import MAX_PAIRS_SHOWN, agent_info, coincide_note, coinciding, distance_view, finite_any, goal_point, split_pair, status_line, with_status
from .drawings import Links, PlanarChain, Rotorcraft, drawing, protective_radius
from .style import STYLE, agent_colors, agent_key, legend_below, line_width
from .viewer.data import THIN_AGENTS
from .viewer.data import team_split as page_team_split

# --- big teams --------------------------------------------------------------------------------

#: Teams of more robots than this get thinned figures (:class:`TeamView`): the 3-D page's threshold.
BIG_TEAM = THIN_AGENTS
#: A big team's grey curves and paths keep at most about this many samples each (every k-th sample, and the last).
CROWD_SAMPLES = 400
#: The grey of a big team's other robots, and its line width.
CROWD_COLOR, CROWD_WIDTH = "0.62", 0.4


@dataclass(frozen=True)
class TeamView:
    """What the figures of a team of more than :data:`BIG_TEAM` robots draw: a few robots in colour, the others grey and thinned.

    ``detailed``: places in the team of the :data:`sdreapf.viz.viewer.data.DETAIL_AGENTS` robots drawn in colour (the
    3-D page's choice: those nearest ``near``, the closest approach or the team's centroid);
    ``crowd``: the places of the others, drawn grey without legend entries, their curves and paths
    through the samples ``samples`` only (every ``step``-th sample and the last, at most about
    :data:`CROWD_SAMPLES`).
    """

    size: int
    detailed: list[int]
    crowd: list[int]
    near: str
    samples: np.ndarray
    step: int

    def colors(self) -> list[Any]:
        """One colour per detailed robot (:func:`sdreapf.viz.style.agent_colors` over the detailed ones, so that neighbours differ)."""
        return agent_colors(len(self.detailed))

    def key(self, extra: Sequence[tuple[Any, str]] = (), *, what: str = "robots") -> list[tuple[Any, str]]:
        """Legend entries saying what is drawn (no entry per robot), then ``extra``: e.g. ``48 of 1,089 robots in colour ...``."""
        middle = self.colors()[len(self.detailed) // 2] if self.detailed else CROWD_COLOR
        thinned = f", through every {_ordinal(self.step)} sample" if self.step > 1 else ""
        return [
            (Line2D([], [], color=middle, lw=1.2), f"{len(self.detailed)} of {self.size:,} {what} in colour, nearest {self.near}"),
            (Line2D([], [], color=CROWD_COLOR, lw=1.2), f"the other {len(self.crowd):,} grey{thinned}"),
            *extra,
        ]


def _ordinal(k: int) -> str:
    """``2nd``, ``3rd``, ``11th``, ``21st`` ..."""
    suffix = "th" if 10 <= k % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(k % 10, "th")
    return f"{k}{suffix}"


def team_view(run: LoadedRun) -> TeamView | None:
    """The :class:`TeamView` of a team of more than :data:`BIG_TEAM` robots; None for smaller teams (every robot in full)."""
    agents = run.agent_names()
    t = run.t
    if len(agents) <= BIG_TEAM or t.size == 0:
        return None
    detailed, crowd, near = page_team_split(run, agents, t)
    step = max(1, -(-t.size // CROWD_SAMPLES))
    samples = np.unique(np.append(np.arange(0, t.size, step), t.size - 1))
    return TeamView(len(agents), detailed, crowd, near, samples, step)


def _key_below(fig: Figure, entries: Sequence[tuple[Any, str]], ncols: int) -> float:
    """:func:`sdreapf.viz.style.legend_below` of (handle, label) entries."""
    return legend_below(fig, [h for h, _ in entries], [lab for _, lab in entries], ncols=ncols)


def _grey(ax: Axes, curves: Sequence[np.ndarray], *, zorder: float = 1.0) -> None:
    """The crowd's curves ((M, 2) each) as ONE collection, grey, under the coloured ones."""
    if curves:
        ax.add_collection(LineCollection(list(curves), colors=CROWD_COLOR, linewidths=CROWD_WIDTH, zorder=zorder, gid="crowd"))
        ax.autoscale_view()


def distance_figure(run: LoadedRun) -> Figure | None:
    """Inter-agent distance with the contact line (paper Fig. 8); None for a single agent.

    Up to :data:`MAX_PAIRS_SHOWN` pairs each curve is drawn and named; beyond, the minimum over
    all pairs (black), the pair of the closest approach (coloured) and the others faint grey.
    """
    view = distance_view(run)
    if view is None:
        return None
    t = run.t
    low, _ = view.minimum()
    best = view.closest(t)
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(6.4, 3.4))
        handles: list[tuple[Any, str]] = []
        many = len(view.series) > MAX_PAIRS_SHOWN
        if not many:
            colors = agent_colors(len(view.series))
            for c, (pair, d) in zip(colors, view.series.items(), strict=True):
                (h,) = ax.plot(t, d, color=c, lw=1.5)
                handles.append((h, pair))
            groups = coinciding(view.series)
        else:
            team = team_view(run)
            if team is not None:
                # a big team's pairs: one thinned collection, not a line per pair
                others = [np.column_stack([t[team.samples], d[team.samples]]) for pair, d in view.series.items() if best is None or pair != best[1]]
                if others:
                    ax.add_collection(LineCollection(others, colors="0.6", linewidths=0.5, alpha=0.5, gid="crowd"))
                    ax.autoscale_view()
            else:
                for pair, d in view.series.items():
                    if best is None or pair != best[1]:
                        ax.plot(t, d, color="0.6", lw=0.5, alpha=0.5)
            thinned = f", through every {_ordinal(team.step)} sample" if team is not None and team.step > 1 else ""
            handles.append((Line2D([], [], color="0.6", lw=0.8), f"other pairs ({len(view.series) - 1:,}){thinned}"))
            (h,) = ax.plot(t, low, color="k", lw=1.6)
            handles.append((h, f"minimum over {len(view.series)} pairs"))
            if best is not None:
                (h,) = ax.plot(t, view.series[best[1]], color="tab:orange", lw=1.1, ls="--")
                handles.append((h, f"closest pair {best[1]}"))
            groups = []
        h = ax.axhline(view.contact_m, color="tab:red", ls="--", lw=1)
        handles.append((h, view.contact_label))
        if view.margin_m > 0:
            h = ax.axhline(view.contact_m + view.margin_m, color="tab:red", ls=":", lw=1)
            handles.append((h, f"collision: safety margin {view.margin_m:g} m" + (" beyond contact" if view.kind == "centre" else "")))
        if best is not None:
            k, pair, value = best
            (h,) = ax.plot([t[k]], [value], "kv", ms=5)
            handles.append((h, f"min {value:.4g} m at t = {t[k]:.3f} s ({pair})"))
        ax.set_xlabel("time [s]")
        ax.set_ylabel(view.label)
        finite = np.concatenate([d[np.isfinite(d)] for d in view.series.values()])
        top = float(finite.max()) if finite.size else 1.0
        if view.kind == "centre":
            ax.set_ylim(bottom=0.0)
        else:
            ax.set_ylim(bottom=min(-0.03 * top, float(finite.min()) * 1.05) if finite.size else 0.0)
        if view.kind == "centre":
            ax.set_title(with_status("Distance between the robot centres (the paper's d)", run))
        else:
            ax.set_title(with_status("Distance between the robots' collision shapes (surface to surface)", run))
        if groups:
            ax.text(0.99, 0.97, coincide_note(groups), transform=ax.transAxes, ha="right", va="top", fontsize=8, color="0.25")
        frac = legend_below(fig, [h for h, _ in handles], [lab for _, lab in handles], ncols=2)
        fig.tight_layout(rect=(0, frac, 1, 1))
    return fig


#: More shape pairs than this are closest at some sample: the most frequent ones get colours, the others grey.
MAX_SHAPE_PAIRS_SHOWN = 8
#: The closest shapes figure adds a panel near the closest approach when the curve spans more than this many times that panel's height.
ZOOM_RATIO = 8.0


def _near_window(t: np.ndarray, low: np.ndarray, margin: float) -> tuple[float, float, float, float] | None:
    """(t0, t1, d0, d1) of the lower panel: the samples closer than three times the closest approach (or the margin); None when the curve stays near."""
    finite = low[np.isfinite(low)]
    d_min = float(finite.min())
    near = max(3.0 * max(d_min, 0.0), 3.0 * margin, 0.01) + max(0.0, -d_min)
    if float(finite.max()) - min(d_min, 0.0) <= ZOOM_RATIO * near:
        return None
    close = np.flatnonzero(np.isfinite(low) & (low <= near))
    t0, t1 = float(t[close[0]]), float(t[close[-1]])
    pad = max(0.1 * (t1 - t0), 2.0 * float(np.median(np.diff(t))) if t.size > 1 else 0.0)
    return t0 - pad, t1 + pad, min(d_min, 0.0) - 0.08 * near, near  # past the ends of the run too: a marker at the last sample stays whole


def closest_shapes_figure(run: LoadedRun) -> Figure | None:
    """The team's closest shape pair against time: its surface distance, coloured by which shape pair it is; None without recorded shapes.

    One colour per shape pair (``left.forearm - right.tool``) that is the team's closest at some
    sample (up to :data:`MAX_SHAPE_PAIRS_SHOWN`; the rest grey), the contact and collision-margin
    lines, and the run's closest pair marked. When the curve spans much more than its closest
    approach (:data:`ZOOM_RATIO`), a second panel shows the samples near it.
    """
    table = run.closest_shapes
    if table is None:
        return None
    low, labels = table.team_labels()
    if not finite_any(low):
        return None
    t = run.t
    view = distance_view(run)
    margin = view.margin_m if view is not None else float((run.summary or {}).get("safety_margin_m") or 0.0)
    counts: dict[str, int] = {}
    for label in labels:
        if label:
            counts[label] = counts.get(label, 0) + 1
    order = list(counts)  # first appearance
    room = MAX_SHAPE_PAIRS_SHOWN if len(order) <= MAX_SHAPE_PAIRS_SHOWN else MAX_SHAPE_PAIRS_SHOWN - 1
    frequent = set(sorted(order, key=lambda lab: -counts[lab])[:room])
    shown = [lab for lab in order if lab in frequent]
    colors = dict(zip(shown, agent_colors(len(shown)), strict=True))
    names = np.array(labels, dtype=object)
    closest = table.closest()
    window = _near_window(t, low, margin)
    with plt.rc_context(STYLE):
        if window is None:
            fig, ax = plt.subplots(figsize=(6.4, 3.4))
            panels = [ax]
        else:
            fig, panels_array = plt.subplots(2, 1, figsize=(6.4, 5.6), height_ratios=(1.0, 1.0))
            panels = list(panels_array)
        handles: list[tuple[Any, str]] = []
        groups = [(lab, colors[lab]) for lab in shown] + ([("", "0.6")] if len(order) > len(shown) else [])
        for n_panel, ax in enumerate(panels):
            for label, color in groups:
                mine = np.isin(names, [label]) if label else ~np.isin(names, shown) & (names != "")
                # a segment belongs to the pair closest at its start: join each run of samples to the next sample
                joined = mine | np.concatenate(([False], mine[:-1]))
                (h,) = ax.plot(t, np.where(joined, low, np.nan), color=color, lw=1.6 if label else 1.0, gid=f"closest-shapes:{label or 'other'}")
                if not n_panel:
                    handles.append((h, label or f"other shape pairs ({len(order) - len(shown)})"))
            h = ax.axhline(0.0, color="tab:red", ls="--", lw=1)
            if not n_panel:
                handles.append((h, "contact: surfaces touch" if margin > 0 else "contact: surfaces touch (collision, safety margin 0 m)"))
            if margin > 0:
                h = ax.axhline(margin, color="tab:red", ls=":", lw=1)
                if not n_panel:
                    handles.append((h, f"collision: safety margin {margin:g} m"))
            if closest is not None:
                k = int(np.nanargmin(low))
                (h,) = ax.plot([t[k]], [low[k]], "kv", ms=5)
                if not n_panel:
                    handles.append((h, f"min {closest.distance_m:.4g} m at t = {closest.t_s:.3f} s ({closest.label})"))
            ax.set_ylabel("surface distance [m]")
        finite = low[np.isfinite(low)]
        top = float(finite.max())
        panels[0].set_ylim(bottom=min(-0.03 * top, float(finite.min()) * 1.05, -0.03 * max(margin, 1e-3)))
        if window is not None:
            t0, t1, d0, d1 = window
            panels[1].set_xlim(t0, t1)
            panels[1].set_ylim(d0, d1)
            panels[1].set_title(f"near the closest approach (below {d1:.3g} m)", fontsize=9)
            panels[0].axvspan(t0, t1, color="0.85", alpha=0.5, lw=0, zorder=0)
        panels[-1].set_xlabel("time [s]")
        title = "Closest shapes of the team: surface distance of the nearest shape pair"
        if closest is not None and not closest.exact:
            title += f"\n(approximate: {', '.join(closest.spheres)} counted as the sphere at the reference point)"
        panels[0].set_title(with_status(title, run))
        frac = legend_below(fig, [h for h, _ in handles], [lab for _, lab in handles], ncols=2)
        fig.tight_layout(rect=(0, frac, 1, 1))
    return fig


def obstacle_distance_figure(run: LoadedRun) -> Figure | None:
    """Each robot's surface distance to its nearest obstacle (contact at 0); None without obstacles.

    The label names the obstacle of each robot's closest approach.
    """
    reader = run.obstacle_distances
    agents = run.agent_names()
    t = run.t
    curves: dict[str, tuple[np.ndarray, str, int]] = {}
    for agent in agents:
        per = {o: np.asarray(d, float) for o, d in reader(agent).items() if finite_any(np.asarray(d, float))}
        if not per:
            continue
        names = list(per)
        stacked = np.vstack([np.where(np.isfinite(per[o]), per[o], np.inf) for o in names])
        low = stacked.min(axis=0)
        k = int(np.argmin(low))
        curves[agent] = (np.where(np.isfinite(low), low, np.nan), names[int(np.argmin(stacked[:, k]))], k)
    if not curves:
        return None
    team = team_view(run)
    colors, lw = agent_colors(len(agents)), line_width(len(agents))
    place = {a: i for i, a in enumerate(agents)}
    if team is not None:
        colors, lw = [CROWD_COLOR] * len(agents), line_width(len(team.detailed))
        for i, c in zip(team.detailed, team.colors(), strict=True):
            colors[i] = c
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(6.4, 3.4))
        if team is not None:
            detailed = set(team.detailed)
            _grey(ax, [np.column_stack([t[team.samples], low[team.samples]]) for a, (low, _, _) in curves.items() if place[a] not in detailed])
        for agent, (low, _, _) in curves.items():
            if team is None or place[agent] in detailed:
                ax.plot(t, low, color=colors[place[agent]], lw=lw)
        h = ax.axhline(0.0, color="tab:red", ls="--", lw=1)
        best_agent = min(curves, key=lambda a: float(np.nanmin(curves[a][0])))
        low, obstacle, k = curves[best_agent]
        (m,) = ax.plot([t[k]], [low[k]], "kv", ms=5)
        extra = [(h, "contact: surfaces touch"), (m, f"min {low[k]:.4g} m at t = {t[k]:.3f} s ({best_agent} to {obstacle})")]
        ax.set_xlabel("time [s]")
        ax.set_ylabel("surface distance [m]")
        top = max(float(np.nanmax(c[0])) for c in curves.values())
        ax.set_ylim(bottom=min(-0.03 * top, float(np.nanmin(low)) * 1.05))
        ax.set_title(with_status("Distance of each robot to its nearest obstacle (surface to surface)", run))
        if team is None:
            shown = [a for a in agents if a in curves]
            frac = agent_key(fig, [ax], shown, [colors[agents.index(a)] for a in shown], lw, extra)
        else:
            handles = team.key(extra)
            frac = _key_below(fig, handles, 1)
        fig.tight_layout(rect=(0, frac, 1, 1))
    return fig


# --- state groups (positions, attitudes) ------------------------------------------------------

_FALLBACK_GROUPS = {"position": (("x", "y", "z"), "m"), "attitude": (("phi", "theta", "psi"), "rad")}


def _group(run: LoadedRun, agent: str, group: str) -> tuple[list[str], str] | None:
    for g in agent_info(run, agent).get("state_groups", []):
        if g.get("name") == group:
            return list(g["states"]), str(g.get("unit", ""))
    states = run.states(agent)
    names, unit = _FALLBACK_GROUPS.get(group, ((), ""))
    if names and all(n in states for n in names) and not agent_info(run, agent).get("state_groups"):
        return list(names), unit
    return None


def _group_figure(run: LoadedRun, group: str, title: str) -> Figure | None:
    agents = run.agent_names()
    specs = [_group(run, a, group) for a in agents]
    if all(s is None for s in specs) or run.t.size == 0:
        return None
    t = run.t
    width = max(len(s[0]) for s in specs if s is not None)
    team = team_view(run)
    if team is not None:
        return _big_group_figure(run, specs, width, title, team)
    colors, lw = agent_colors(len(agents)), line_width(len(agents))
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(width, 1, figsize=(6.4, 1.75 * width + 0.9), sharex=True, squeeze=False)
        rows: list[dict[str, np.ndarray]] = [{} for _ in range(width)]
        for ai, (agent, spec) in enumerate(zip(agents, specs, strict=True)):
            if spec is None:
                continue
            states = run.states(agent)
            goal = agent_info(run, agent).get("goal_state", {})
            for row, state in enumerate(spec[0]):
                ax = axes[row, 0]
                ax.plot(t, states[state], color=colors[ai], lw=lw)
                rows[row][agent] = states[state]
                if state in goal and goal[state] is not None:
                    ax.axhline(goal[state], color=colors[ai], ls=":", lw=0.8)
                ax.set_ylabel(f"{state} [{spec[1]}]")
        for row, series in enumerate(rows):
            groups = coinciding(series)
            if groups:
                axes[row, 0].text(0.99, 0.95, coincide_note(groups), transform=axes[row, 0].transAxes, ha="right", va="top", fontsize=8, color="0.25")
        axes[0, 0].set_title(with_status(f"{title} (goals dotted)", run))
        axes[-1, 0].set_xlabel("time [s]")
        shown = [a for a, s in zip(agents, specs, strict=True) if s is not None]
        frac = agent_key(fig, list(axes[:, 0]), shown, [colors[agents.index(a)] for a in shown], lw)
        fig.tight_layout(rect=(0, frac, 1, 1))
    return fig


def _big_group_figure(run: LoadedRun, specs: Sequence[tuple[list[str], str] | None], width: int, title: str, team: TeamView) -> Figure:
    """:func:`_group_figure` of a big team (:class:`TeamView`): the detailed robots in colour with their goals, the others grey, one legend entry each."""
    agents = run.agent_names()
    t = run.t
    colors, lw = team.colors(), line_width(len(team.detailed))
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(width, 1, figsize=(6.4, 1.75 * width + 0.9), sharex=True, squeeze=False)
        for row in range(width):
            ax = axes[row, 0]
            grey = []
            for ai in team.crowd:
                spec = specs[ai]
                if spec is not None and row < len(spec[0]):
                    grey.append(np.column_stack([t[team.samples], run.states(agents[ai])[spec[0][row]][team.samples]]))
            _grey(ax, grey)
            for c, ai in zip(colors, team.detailed, strict=True):
                spec = specs[ai]
                if spec is None or row >= len(spec[0]):
                    continue
                state = spec[0][row]
                ax.plot(t, run.states(agents[ai])[state], color=c, lw=lw)
                goal = agent_info(run, agents[ai]).get("goal_state", {})
                if state in goal and goal[state] is not None:
                    ax.axhline(goal[state], color=c, ls=":", lw=0.8)
            named = next((spec for spec in specs if spec is not None and row < len(spec[0])), None)
            if named is not None:
                ax.set_ylabel(f"{named[0][row]} [{named[1]}]")
        axes[0, 0].set_title(with_status(f"{title} of {team.size:,} robots (goals of the coloured ones dotted)", run))
        axes[-1, 0].set_xlabel("time [s]")
        handles = team.key()
        frac = _key_below(fig, handles, 1)
        fig.tight_layout(rect=(0, frac, 1, 1))
    return fig


def positions_figure(run: LoadedRun) -> Figure | None:
    """Position states vs time (paper Fig. 5); goals dotted."""
    return _group_figure(run, "position", "Positions")


def attitudes_figure(run: LoadedRun) -> Figure | None:
    """Attitude states vs time (paper Fig. 6); goals dotted."""
    return _group_figure(run, "attitude", "Attitudes")


# --- paths (paper Fig. 7) ---------------------------------------------------------------------

#: Teams up to this size get a time label at each drawn body; larger ones list the times in the heading.
MAX_LABELLED_AGENTS = 3


def labelled_times(run: LoadedRun) -> list[tuple[int, str]]:
    """Sample indices (and their roles) where the paths figure draws the bodies: 0, closest, end."""
    n = run.t.size
    if n == 0:
        return []
    marks = [(0, "start")]
    view = distance_view(run)
    best = view.closest(run.t) if view is not None else None
    if best is not None and 0 < best[0] < n - 1:
        marks.append((best[0], "closest approach"))
    if n > 1:
        marks.append((n - 1, "end"))
    return marks


def _body(run: LoadedRun, agent: str, k: int, dim: int) -> list[np.ndarray] | None:
    """Polylines of one agent's body at sample k, as its recorded drawing says.

    A rotorcraft (3-D runs): its arms and rotor discs turned by the recorded attitude; a planar
    chain: its links and tool ball; recorded links: each shape's outline
    (:func:`sdreapf.viz.scene.capsule_outline`) and the rotorcraft part, when it has one; anything
    else: its protective sphere (None without one).
    """
    body = drawing(run, agent)
    if isinstance(body, Links) and (found := body.ends(run.outputs(agent), np.array([k]))) is not None:
        a, b = (np.pad(v[0][:, :dim], ((0, 0), (0, max(0, dim - v.shape[2])))) for v in found)
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            return None
        vehicle = body.rotorcraft
        pose = vehicle.pose(run.states(agent), k) if vehicle is not None and dim == 3 else None
        if pose is not None and not np.all(np.isfinite(pose)):
            pose = None
        protective = body.protective(a, b, pose[:3] if pose is not None else None)
        lines = []
        for shape, r in enumerate(body.radius_m):
            outline = scene.capsule_outline(a[shape], b[shape], r)
            # the vehicle's protective sphere around its drawn rotors: two great circles (x-y, x-z), not three
            lines += outline[:2] if protective[shape] else outline
        if vehicle is not None and pose is not None:
            lines += vehicle.lines(pose[:3], list(pose[3:]))
        return lines
    if isinstance(body, Rotorcraft) and dim == 3 and (pose := body.pose(run.states(agent), k)) is not None:
        return body.lines(pose[:3], list(pose[3:])) if np.all(np.isfinite(pose)) else None
    if isinstance(body, PlanarChain) and (q := body.joint_angles(run.states(agent), np.array([k]))) is not None:
        if not np.all(np.isfinite(q)):
            return None
        links = body.points(q[0])
        tool = scene.sphere_outline(np.pad(links[-1], (0, 1)), body.tool_radius_m)[0]
        return [np.pad(links, ((0, 0), (0, dim - 2))), tool[:, :dim]]
    radius = protective_radius(run, agent)
    p = run.points(agent)[k]
    if radius is None or not np.all(np.isfinite(p)):
        return None
    circles = scene.sphere_outline(np.pad(p, (0, 3 - p.size)), radius)
    return [c[:, :dim] for c in circles[:1]] if dim == 2 else circles


def _closest_join(run: LoadedRun, agents: list[str], best: tuple[int, str, float] | None, dim: int) -> tuple[np.ndarray | None, str]:
    """The segment (2, dim) drawn at the closest approach and the name of what it joins.

    Between the closest points of the team's closest shapes when shapes are recorded
    (``left.tool - right.tool``), else between the pair's reference points (``left-right``).
    """
    if best is None:
        return None, ""
    k, pair, _ = best
    table = run.closest_shapes
    if table is not None:
        ends = table.closest_points(np.array([k]))[0]
        _, labels = table.team_labels()
        if np.all(np.isfinite(ends)) and labels[k]:
            return np.pad(ends[:, :dim], ((0, 0), (0, max(0, dim - ends.shape[1])))), labels[k]
    a, b = split_pair(pair, agents)
    return np.vstack([np.asarray(run.points(a)[k], float), np.asarray(run.points(b)[k], float)]), pair


def _limits(arrays: Sequence[np.ndarray], dim: int, obs_bounds: np.ndarray | None, *, min_fraction: float = 0.3) -> np.ndarray:
    """Equal-scale limits (2, dim): the data, padded, every axis at least ``min_fraction`` of the widest."""
    data = np.vstack([a[np.all(np.isfinite(a), axis=1)] for a in arrays if a.size])
    lo, hi = data.min(axis=0), data.max(axis=0)
    if obs_bounds is not None:
        lo = np.where(np.isfinite(obs_bounds[0]), np.minimum(lo, obs_bounds[0]), lo)
        hi = np.where(np.isfinite(obs_bounds[1]), np.maximum(hi, obs_bounds[1]), hi)
    span = hi - lo
    widest = max(float(span.max()), 1e-3)
    want = np.maximum(span, min_fraction * widest) + 0.08 * widest
    mid = (lo + hi) / 2
    return np.vstack([mid - want / 2, mid + want / 2])


@dataclass(frozen=True)
class _Crowd:
    """A big team's robots drawn grey in the paths figure: thinned paths (each (M, dim), m), starts (K, dim) and goals (G, dim)."""

    paths: list[np.ndarray]
    starts: np.ndarray
    goals: np.ndarray


def _crowd(run: LoadedRun, names: Sequence[str], samples: np.ndarray, dim: int) -> _Crowd:
    """The :class:`_Crowd` of ``names``: their collision points at ``samples`` (the non-finite ones left out), first finite point, goals."""
    paths, starts = [], []
    for a in names:
        p = np.asarray(run.points(a), float)[samples]
        p = p[np.all(np.isfinite(p), axis=1)]
        if len(p):
            paths.append(p)
            starts.append(p[0])
    goals = [g[:dim] for a in names if (g := goal_point(run, a)) is not None and g.size >= dim]
    return _Crowd(paths, np.array(starts).reshape(-1, dim), np.array(goals).reshape(-1, dim))


def paths_figure(run: LoadedRun) -> Figure | None:
    """Configuration and paths (paper Fig. 7): bodies at the labelled times, start (o), goal (x).

    3-D runs: an orthographic 3-D view with equal scale on all axes, from the direction chosen by
    :func:`sdreapf.viz.scene.view_angles` (across the paths, so that no path's horizontal motion
    is hidden along the line of sight), plus top (x-y) and side (x-z) views; rotorcraft are drawn
    as their arms with rotor discs, turned by the recorded attitude, other robots as their
    protective spheres (:func:`_body`).
    The dashed segment joins the closest pair at the closest approach. Obstacles are shaded.
    """
    team_agents = run.agent_names()
    t = run.t
    if not team_agents or t.size == 0:
        return None
    team = team_view(run)
    # a big team: the detailed robots as below, the others (the crowd) grey, their paths thinned, no bodies
    agents = team_agents if team is None else [team_agents[i] for i in team.detailed]
    pts = {a: np.asarray(run.points(a), float) for a in agents}
    dim = pts[agents[0]].shape[1]
    if dim not in (2, 3):
        return None
    crowd = _crowd(run, [team_agents[i] for i in team.crowd], team.samples, dim) if team is not None else None
    marks = labelled_times(run)
    bodies = {(a, k): _body(run, a, k, dim) for a in agents for k, _ in marks}
    view = distance_view(run)
    best = view.closest(t) if view is not None else None
    join, joined = _closest_join(run, team_agents, best, dim)
    obs = scene.obstacles(run)
    extent = list(pts.values()) + [np.vstack(b) for b in bodies.values() if b] + [g[None, :dim] for a in agents if (g := goal_point(run, a)) is not None]
    if crowd is not None:
        extent += [*crowd.paths, crowd.goals]
    lim = _limits(extent, dim, scene.obstacle_bounds(obs, dim) if obs else None)
    colors, lw = (agent_colors(len(agents)), line_width(len(agents))) if team is None else (team.colors(), line_width(len(agents)))
    drawn = [(k, role) for k, role in marks if any(bodies[(a, k)] for a in agents)]
    stamps = ", ".join(f"{t[k]:.3g} s" + (f" ({role})" if role == "closest approach" else "") for k, role in drawn)
    axis_names = ("x [m]", "y [m]", "z [m]")
    with plt.rc_context(STYLE):
        extra: list[tuple[Any, str]] = [
            (Line2D([], [], color="k", marker="o", ls="none", ms=5), "start"),
            (Line2D([], [], color="k", marker="x", ls="none", ms=6, mew=1.5), "goal"),
        ]
        if best is not None and view is not None:
            note = f"closest approach: {view.kind} distance {best[2]:.4g} m at t = {t[best[0]]:.3f} s ({joined})"
            extra.append((Line2D([], [], color="k", ls="--", lw=1), note))
        if obs:
            extra.append((Line2D([], [], color=scene.OBSTACLE_COLOR, lw=6, alpha=0.4), f"obstacles ({len(obs)})"))
        name = (run.summary or {}).get("scenario", "")
        heading = (f"{name}: configuration and paths" + (f", bodies at t = {stamps}" if drawn else "")).lstrip(": ")
        if team is not None:
            extra = team.key(extra)
        if dim == 3:
            fig = plt.figure(figsize=(11.0, 6.2))
            frac = agent_key(fig, [], agents, colors, lw, extra) if team is None else _key_below(fig, extra, 2)
            gs = fig.add_gridspec(2, 1, left=0.685, right=0.985, top=0.9, bottom=frac + 0.07, hspace=0.38)
            ax3 = fig.add_subplot(projection="3d")
            planes = [(fig.add_subplot(gs[0, 0]), (0, 1), "top view (x-y)"), (fig.add_subplot(gs[1, 0]), (0, 2), "side view (x-z)")]
            region = (0.005, frac + 0.015, 0.625, 0.935 if not status_line(run) else 0.9)
            _draw_3d(ax3, run, agents, pts, marks, bodies, join, obs, lim, colors, lw, region, crowd)
            fig.suptitle(with_status(heading, run), x=0.02, ha="left", fontsize=10)
        else:
            span = np.ptp(lim, axis=0)
            fig = plt.figure(figsize=(6.4, float(np.clip(5.4 * span[1] / span[0] + 1.6, 3.2, 7.5))))
            ax2 = fig.add_subplot(1, 1, 1)
            frac = agent_key(fig, [ax2], agents, colors, lw, extra) if team is None else _key_below(fig, extra, 1)
            # the narrow figure: the times on their own line
            planes = [(ax2, (0, 1), with_status(heading.replace(", bodies at t = ", "\nbodies at t = "), run))]
        for ax, plane, title in planes:
            _draw_plane(ax, run, agents, pts, marks, bodies, join, obs, lim, colors, lw, plane, vertical=(plane[1] == 2) or dim == 2, crowd=crowd)
            ax.set_xlabel(axis_names[plane[0]])
            ax.set_ylabel(axis_names[plane[1]])
            ax.set_title(title)
        if dim == 2:
            fig.tight_layout(rect=(0, frac, 1, 1))
    return fig


def _draw_3d(ax: Any, run: LoadedRun, agents: list[str], pts: dict[str, np.ndarray], marks: list[tuple[int, str]], bodies: dict[tuple[str, int], Any],
             join: np.ndarray | None, obs: list[dict[str, Any]], lim: np.ndarray, colors: list[Any], lw: float,
             region: tuple[float, float, float, float], crowd: _Crowd | None = None) -> None:  # fmt: skip
    """The 3-D panel, fitted into ``region`` (left, bottom, right, top; figure fractions); ``crowd``: a big team's other robots, grey."""
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    t = run.t
    labels: list[tuple[np.ndarray, float, float, str, Any]] = []
    if crowd is not None:
        ax.add_collection3d(Line3DCollection(crowd.paths, colors=CROWD_COLOR, linewidths=CROWD_WIDTH, gid="crowd"))
        if len(crowd.starts):
            ax.scatter(*crowd.starts.T, color=CROWD_COLOR, marker="o", s=4, depthshade=False, gid="crowd:start")
        if len(crowd.goals):
            ax.scatter(*crowd.goals.T, color=CROWD_COLOR, marker="x", s=6, linewidths=0.6, depthshade=False, gid="crowd:goal")
    for ai, agent in enumerate(agents):
        c = colors[ai]
        p = pts[agent]
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color=c, lw=lw)
        ax.scatter(*p[0], color=c, marker="o", s=22 if crowd is None else 8, depthshade=False)
        goal = goal_point(run, agent)
        if goal is not None:
            ax.scatter(*goal[:3], color=c, marker="x", s=34 if crowd is None else 12, depthshade=False)
        for k, _ in marks:
            lines = bodies[(agent, k)]
            if lines:
                ax.add_collection3d(Line3DCollection(lines, colors=[c], linewidths=0.9, gid=f"body:{agent}:{k}"))
                if len(agents) <= MAX_LABELLED_AGENTS:
                    stacked = np.vstack(lines)[:, 2]
                    labels.append((p[k], stacked.min(), stacked.max(), f"t = {t[k]:.2f} s", c))
    if join is not None:
        ax.plot(join[:, 0], join[:, 1], join[:, 2], "k--", lw=1)
    ax.set_xlim(*lim[:, 0])
    ax.set_ylim(*lim[:, 1])
    ax.set_zlim(*lim[:, 2])
    ax.set_box_aspect(tuple(np.ptp(lim, axis=0)))
    ax.set_proj_type("ortho")  # equal scale everywhere in the box, parallel paths stay parallel
    centres = np.array([pts[a][k] for a in agents for k, _ in marks if bodies[(a, k)]])
    elev, azim = scene.view_angles([pts[a] for a in agents] + (crowd.paths if crowd is not None else []), centres if len(centres) else None)
    ax.view_init(elev=elev, azim=azim)
    if obs:
        scene.draw_obstacles_3d(ax, obs, lim)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(5, steps=[1, 2, 2.5, 5, 10]))
    scene.label_axes_3d(ax)
    ax.tick_params(labelsize=7, pad=0)
    target = scene.fit_axes_3d(ax, region)
    _place_labels(ax, labels, 0.06 * float(np.ptp(lim, axis=0).max()), target)


#: Time labels on the 3-D view: font size (pt) and the box behind them, so paths do not run through the text.
LABEL_SIZE = 7
LABEL_BOX = {"boxstyle": "square,pad=0.15", "facecolor": "white", "edgecolor": "none", "alpha": 0.8}


def _place_labels(ax: Any, labels: list[tuple[np.ndarray, float, float, str, Any]], gap: float, target: Any) -> None:
    """Time labels above each body, or below it (or further out) where they would overlap another or leave ``target``.

    ``target``: the pixel bbox the 3-D panel must stay in (see :func:`sdreapf.viz.scene.fit_axes_3d`);
    a label that fits nowhere is left out (the heading lists the times).
    """
    from matplotlib.font_manager import FontProperties
    from matplotlib.transforms import Bbox
    from mpl_toolkits.mplot3d import proj3d

    renderer = ax.get_figure().canvas.get_renderer()
    proj = ax.get_proj()
    pad = renderer.points_to_pixels(0.15 * LABEL_SIZE) + 1.0
    placed: list[Any] = []

    def box(p: np.ndarray, z: float, va: str, w: float, h: float) -> Any:
        x2, y2, _ = proj3d.proj_transform(p[0], p[1], z, proj)
        x, y = ax.transData.transform((x2, y2))
        y0 = y if va == "bottom" else y - h
        return Bbox([[x - w / 2 - pad, y0 - pad], [x + w / 2 + pad, y0 + h + pad]])

    for p, z_low, z_high, text, color in labels:
        w, h, _ = renderer.get_text_width_height_descent(text, FontProperties(size=LABEL_SIZE), ismath=False)
        options = [(z_high + gap, "bottom"), (z_low - gap, "top"), (z_high + 2.8 * gap, "bottom"), (z_low - 2.8 * gap, "top")]
        for z, va in options:
            b = box(p, z, va, w, h)
            inside = b.x0 >= target.x0 and b.y0 >= target.y0 and b.x1 <= target.x1 and b.y1 <= target.y1
            if inside and not any(b.overlaps(q) for q in placed):
                placed.append(b)
                ax.text(p[0], p[1], z, text, color=color, fontsize=LABEL_SIZE, ha="center", va=va, gid="body-label", bbox=LABEL_BOX, zorder=1000)
                break


def _draw_plane(ax: Axes, run: LoadedRun, agents: list[str], pts: dict[str, np.ndarray], marks: list[tuple[int, str]], bodies: dict[tuple[str, int], Any],
                join: np.ndarray | None, obs: list[dict[str, Any]], lim: np.ndarray, colors: list[Any], lw: float,
                plane: tuple[int, int], *, vertical: bool, crowd: _Crowd | None = None) -> None:  # fmt: skip
    i, j = plane
    if crowd is not None:
        ax.add_collection(LineCollection([p[:, [i, j]] for p in crowd.paths], colors=CROWD_COLOR, linewidths=CROWD_WIDTH, zorder=1, gid="crowd"))
        if len(crowd.starts):
            ax.plot(crowd.starts[:, i], crowd.starts[:, j], "o", color=CROWD_COLOR, ms=1.5, zorder=1, gid="crowd:start")
        if len(crowd.goals):
            ax.plot(crowd.goals[:, i], crowd.goals[:, j], "x", color=CROWD_COLOR, ms=2.0, mew=0.6, zorder=1, gid="crowd:goal")
    for ai, agent in enumerate(agents):
        c = colors[ai]
        p = pts[agent]
        ax.plot(p[:, i], p[:, j], color=c, lw=lw)
        ax.plot(p[0, i], p[0, j], "o", color=c, ms=4.5 if crowd is None else 2.5)
        goal = goal_point(run, agent)
        if goal is not None:
            ax.plot(goal[i], goal[j], "x", color=c, ms=6 if crowd is None else 3.5, mew=1.5 if crowd is None else 0.8)
        for k, _ in marks:
            lines = bodies[(agent, k)]
            if lines:
                ax.add_collection(LineCollection([ln[:, [i, j]] for ln in lines], colors=[c], linewidths=0.7, gid=f"body:{agent}:{k}"))
    if join is not None:
        ax.plot(join[:, i], join[:, j], "k--", lw=1)
    ax.set_xlim(*lim[:, i])
    ax.set_ylim(*lim[:, j])
    ax.set_aspect("equal", adjustable="box")
    ax.xaxis.set_major_locator(MaxNLocator(6, steps=[1, 2, 2.5, 5, 10]))
    ax.yaxis.set_major_locator(MaxNLocator(6, steps=[1, 2, 2.5, 5, 10]))
    if obs:
        scene.draw_obstacles_2d(ax, obs, plane, vertical=vertical)


# --- APF scalar (paper Fig. 9) ----------------------------------------------------------------


def _active(x: np.ndarray | None) -> bool:
    if x is None or not finite_any(x):
        return False
    f = x[np.isfinite(x)]
    return bool(np.any(np.abs(f - 1.0) > 1e-12))


def q_figure(run: LoadedRun) -> Figure | None:
    """The APF scalar q(t) of every agent whose avoidance term acts (paper Fig. 9), log scale.

    Solid: ``apf.q`` (the agents term); dashed: other terms (e.g. ``apf.obstacles``). None when
    every APF channel is identically 1 or absent (no responsible agent).
    """
    agents = run.agent_names()
    t = run.t
    curves: list[tuple[int, str, str, np.ndarray]] = []
    for ai, agent in enumerate(agents):
        ch = run.channels(agent)
        if _active(ch.get("apf.q")):
            curves.append((ai, agent, "apf.q", ch["apf.q"]))
        for name, x in ch.items():
            if name.startswith("apf.") and name not in ("apf.q", "apf.agents") and _active(x):
                curves.append((ai, agent, name, x))
    if not curves:
        return None
    team = team_view(run)
    if team is not None:
        return _big_q_figure(run, curves, team)
    colors = agent_colors(len(agents))
    shown = sorted({ai for ai, *_ in curves})
    lw = line_width(len(shown))
    positive = all(np.all(x[np.isfinite(x)] > 0) for *_, x in curves)
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(6.4, 3.3))
        plot = ax.semilogy if positive else ax.plot
        terms = sorted({name for *_, name, _ in curves})
        for ai, _agent, name, x in curves:
            plot(t, x, color=colors[ai], lw=lw, ls="-" if name == "apf.q" else "--")
        ax.axhline(1.0, color="gray", ls=":", lw=0.8)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("q [-]")
        others = [n for n in terms if n != "apf.q"]
        ax.set_title(with_status("Collision-avoidance scalar q(d(t))" + (f" (solid: agents term, dashed: {', '.join(others)})" if others else ""), run))
        groups = coinciding({f"{agents[ai]}" if name == "apf.q" else f"{agents[ai]} {name}": x for ai, _a, name, x in curves})
        if groups:
            ax.text(0.99, 0.97, coincide_note(groups), transform=ax.transAxes, ha="right", va="top", fontsize=8, color="0.25")
        frac = agent_key(fig, [ax], [agents[i] for i in shown], [colors[i] for i in shown], lw)
        fig.tight_layout(rect=(0, frac, 1, 1))
    return fig


def _big_q_figure(run: LoadedRun, curves: list[tuple[int, str, str, np.ndarray]], team: TeamView) -> Figure:
    """:func:`q_figure` of a big team (:class:`TeamView`): the detailed robots' curves in colour, the others grey and thinned, no coincidence note."""
    t = run.t
    colors = dict(zip(team.detailed, team.colors(), strict=True))
    lw = line_width(len(team.detailed))
    positive = all(np.all(x[np.isfinite(x)] > 0) for *_, x in curves)
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(6.4, 3.3))
        if positive:
            ax.set_yscale("log")
        terms = sorted({name for *_, name, _ in curves})
        for ls in ("-", "--"):
            mine = [(ai, x) for ai, _a, name, x in curves if (name == "apf.q") == (ls == "-")]
            grey = [np.column_stack([t[team.samples], x[team.samples]]) for ai, x in mine if ai not in colors]
            if grey:
                ax.add_collection(LineCollection(grey, colors=CROWD_COLOR, linewidths=CROWD_WIDTH, linestyles=ls, zorder=1, gid="crowd"))
            for ai, x in mine:
                if ai in colors:
                    ax.plot(t, x, color=colors[ai], lw=lw, ls=ls)
        ax.autoscale_view()
        ax.axhline(1.0, color="gray", ls=":", lw=0.8)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("q [-]")
        others = [n for n in terms if n != "apf.q"]
        active = len({ai for ai, *_ in curves})
        title = f"Collision-avoidance scalar q(d(t)) of {active:,} robots" + (f" (solid: agents term, dashed: {', '.join(others)})" if others else "")
        ax.set_title(with_status(title, run))
        handles = team.key()
        frac = _key_below(fig, handles, 1)
        fig.tight_layout(rect=(0, frac, 1, 1))
    return fig


# --- sweeps -----------------------------------------------------------------------------------

#: Statuses drawn as failed runs (diverged, numerical, Riccati or control failure), as summary.json counts them.
FAILED_STATUSES = tuple(sorted(SUMMARY_FAILED))

#: category -> (marker, face colour, edge colour, legend label)
SWEEP_MARKERS: dict[str, tuple[str, str, str, str]] = {
    "success": ("o", "tab:blue", "tab:blue", "no collision, all arrived"),
    "not_arrived": ("o", "white", "tab:blue", "no collision, not all arrived"),
    "collision": ("o", "tab:red", "tab:red", "collision"),
    "failed": ("X", "black", "black", "failed (diverged / numerical / Riccati / control)"),
    "interrupted": ("s", "white", "tab:purple", "interrupted"),
    "unfinished": ("D", "white", "0.5", "unfinished (no result)"),
}


def _bool(v: Any) -> bool | None:
    """A flag from a row (a bool, or its text in a CSV cell); None when missing."""
    if isinstance(v, bool | np.bool_):
        return bool(v)
    if isinstance(v, str) and v.strip().lower() in ("true", "false"):
        return v.strip().lower() == "true"
    return None


def _arrived(row: Mapping[str, Any]) -> bool | None:
    """Whether every agent arrived: an explicit flag, else every ``<agent>.arrived``, else settling."""
    for key in ("arrived_all", "all_arrived", "arrived"):
        flag = _bool(row.get(key))
        if flag is not None:
            return flag
    flags = [_bool(v) for k, v in row.items() if k.endswith(".arrived")]
    if flags and all(f is not None for f in flags):
        return all(flags)
    settle = [k for k in row if k.endswith(".settling_time_s")]
    if settle:
        return all(row[k] not in (None, "") for k in settle)
    return None


_OUTCOMES = {"not-arrived": "not_arrived", **{k: k for k in ("success", "collision", "failed", "interrupted", "unfinished")}}


def sweep_category(row: Mapping[str, Any]) -> str:
    """Classify one sweep row: success, not_arrived, collision, failed, interrupted or unfinished.

    The status decides failed and interrupted runs; then the row's ``outcome`` (summary.json)
    when present; else collision and arrival (``arrived_all``, ``<agent>.arrived``).
    """
    status = row.get("status")
    if status in FAILED_STATUSES:
        return "failed"
    if status == "interrupted":
        return "interrupted"
    outcome = row.get("outcome")
    if outcome in _OUTCOMES:
        return _OUTCOMES[str(outcome)]
    if status not in ("completed", "collided"):
        return "unfinished"
    if _bool(row.get("collision")) or status == "collided":
        return "collision"
    return "not_arrived" if _arrived(row) is False else "success"


def _float(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def sweep_figure(
    rows: Sequence[Mapping[str, Any]], key: str, threshold_m: float | None = None, *, distance: str = "surface", contact_m: float | None = None
) -> Figure:
    """Minimum distance against one swept key (e.g. the APF power p), each run marked by its status.

    ``distance``: ``"surface"`` (the rows' ``min_distance_m``; contact at 0, ``threshold_m`` the
    safety margin) or ``"centre"`` (``min_centre_distance_m``, the paper's d; ``contact_m`` where
    the protective spheres touch, e.g. 0.65 m for the paper's vehicles). Failed
    (:data:`FAILED_STATUSES`: diverged, numerical, Riccati or control failure), interrupted and unfinished runs get their own
    markers (:data:`SWEEP_MARKERS`), drawn at their partial minimum distance when they have one,
    else at the bottom of the axes; the grey line joins finished runs only. A run without a
    collision whose agents did not all arrive is hollow, not a success.
    """
    if distance not in ("surface", "centre"):
        raise ValueError(f"distance = {distance!r}: must be 'surface' or 'centre'")
    column = "min_distance_m" if distance == "surface" else "min_centre_distance_m"
    x = np.array([_float(r.get(key)) for r in rows])
    d = np.array([_float(r.get(column)) for r in rows])
    cats = np.array([sweep_category(r) for r in rows])
    finished = np.isin(cats, ["success", "not_arrived", "collision"]) & np.isfinite(d)
    known = d[np.isfinite(d)]
    low = float(known.min()) if known.size else 0.0
    span = float(np.ptp(np.append(known, 0.0))) or 1.0
    bottom = 0.0 if low >= 0 else low - 0.06 * span
    with plt.rc_context(STYLE):
        fig, ax = plt.subplots(figsize=(5.6, 3.7))
        order = np.argsort(x[finished], kind="stable")
        ax.plot(x[finished][order], d[finished][order], "-", color="gray", lw=1, zorder=1)
        for cat, (marker, face, edge, label) in SWEEP_MARKERS.items():
            sel = cats == cat
            if not np.any(sel):
                continue
            y = np.where(np.isfinite(d[sel]), d[sel], bottom)
            style: dict[str, Any] = {"marker": marker, "facecolors": face, "edgecolors": edge, "s": 46, "linewidths": 1.4, "zorder": 3, "clip_on": False}
            ax.scatter(x[sel], y, **style, label=f"{label} ({int(sel.sum())})", gid=f"sweep:{cat}")
        if distance == "surface":
            ax.axhline(0.0, color="tab:red", ls="--", lw=1, label="contact: surfaces touch")
            if threshold_m:
                ax.axhline(threshold_m, color="tab:red", ls=":", lw=1, label=f"collision: safety margin {threshold_m:g} m")
        else:
            if contact_m is not None:
                ax.axhline(contact_m, color="tab:red", ls="--", lw=1, label=f"contact: protective spheres touch, d = {contact_m:g} m")
            if threshold_m:
                ax.axhline((contact_m or 0.0) + threshold_m, color="tab:red", ls=":", lw=1, label=f"collision: safety margin {threshold_m:g} m")
        ax.set_xlabel(key)
        ax.set_ylabel("minimum surface distance [m]" if distance == "surface" else "minimum centre distance d [m]")
        ax.set_ylim(bottom=bottom)
        handles, labels = ax.get_legend_handles_labels()
        frac = legend_below(fig, handles, labels, ncols=2)
        fig.tight_layout(rect=(0, frac, 1, 1))
    return fig


FIGURES = {
    "positions": positions_figure,
    "attitudes": attitudes_figure,
    "paths": paths_figure,
    "distance": distance_figure,
    "obstacles": obstacle_distance_figure,
    "closest_shapes": closest_shapes_figure,
    "q": q_figure,
}


def save_figures(run: LoadedRun, out_dir: Path, *, formats: tuple[str, ...] = ("png", "pdf"), parallel: bool = True) -> list[Path]:
    """Draw every applicable figure and save it as ``fig_<name>.<fmt>``; return the paths.

    Figures with nothing to show are not written. Runs whose agents are all drawn as planar chains get
    :func:`sdreapf.viz.arm.arm_figures` instead of the paths figure. ``parallel``: on Linux with
    two or more cores, a forked process draws every second figure while this one draws the
    others (the same files; drawing is most of what ``sdreapf run`` waits for after the loop).
    """
    arms = is_arm_run(run)
    # an arm run's paths are the workspace figure's end-effector paths, drawn with the arms
    names = [name for name in FIGURES if not (arms and name == "paths")] + (["arm"] if arms else [])
    jobs = [(i, name) for i, name in enumerate(names)]
    if not (parallel and len(jobs) > 1 and _can_fork()):
        return [path for _, paths in _draw(run, out_dir, formats, jobs) for path in paths]
    global _FORK_INPUT
    _FORK_INPUT = (run, out_dir, formats)  # a forked child reads it from its copy of the memory: nothing is pickled
    try:
        import multiprocessing
        import warnings
        from concurrent.futures import ProcessPoolExecutor

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # Python >= 3.12 warns of forking with (BLAS) threads
            with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork")) as pool:
                theirs = pool.submit(_draw_forked, jobs[1::2])
                mine = _draw(run, out_dir, formats, jobs[0::2])
                drawn = mine + theirs.result()
    finally:
        _FORK_INPUT = None
    return [path for _, paths in sorted(drawn) for path in paths]


_FORK_INPUT: tuple[LoadedRun, Path, tuple[str, ...]] | None = None


def _can_fork() -> bool:
    import multiprocessing
    import os
    import sys

    # a daemonic process (a multiprocessing.Pool worker) may not start children
    return sys.platform == "linux" and len(os.sched_getaffinity(0)) > 1 and not multiprocessing.current_process().daemon


def _draw_forked(jobs: list[tuple[int, str]]) -> list[tuple[int, list[Path]]]:
    assert _FORK_INPUT is not None  # noqa: S101 - set by save_figures before the fork
    return _draw(*_FORK_INPUT, jobs)


def _draw(run: LoadedRun, out_dir: Path, formats: tuple[str, ...], jobs: list[tuple[int, str]]) -> list[tuple[int, list[Path]]]:
    """Draw and save the named figures ("arm": every arm figure); (position, paths written) of each."""
    drawn = []
    for position, name in jobs:
        figures = arm_figures(run) if name == "arm" else {name: FIGURES[name](run)}
        written = []
        for key, fig in figures.items():
            if fig is None:
                continue
            for fmt in formats:
                path = out_dir / f"fig_{key}.{fmt}"
                fig.savefig(path)
                written.append(path)
            plt.close(fig)
        drawn.append((position, written))
    return drawn
