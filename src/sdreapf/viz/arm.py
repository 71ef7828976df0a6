"""Figures and animation of arm runs (the paper's Figs. 2 and 4), drawn from a results folder.

An *arm run* is one whose every robot is drawn as a planar chain (:class:`sdreapf.viz.drawings.PlanarChain`,
the ``"planar-chain"`` drawing recorded in ``geometry.json``): the base, link lengths and joint
states come from that record, the motion from the run's accessors (the joint states named by the
drawing, ``run.inputs(agent)``, ``run.points(agent)``), obstacles from ``run.geometry``. Nothing
here runs a simulation or rebuilds a model. :func:`arm_figures` is called by
:func:`sdreapf.viz.figures.save_figures` for an arm run; :func:`animate` backs ``sdreapf animate``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import animation
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..errors import InputError
from ..results.files import LoadedRun
from . import scene
from .common import agent_info, distance_view, goal_point, with_status
from .drawings import PlanarChain, agent_shapes, chains
from .style import STYLE, agent_colors, legend_below, plt


def is_arm_run(run: LoadedRun) -> bool:
    """Whether every agent of the run is drawn as a planar chain (its recorded drawing)."""
    return chains(run) is not None


def _arms(run: LoadedRun) -> list[tuple[str, PlanarChain]]:
    """(name, recorded chain) of every agent, in scenario order; InputError for a run that is not an arm run."""
    found = chains(run)
    if found is None:
        why = "the arm figures and animation are for runs whose agents are all planar arms (drawn as planar chains)"
        raise InputError("folder", run.summary.get("scenario"), why)
    return list(found.items())


def _joints(run: LoadedRun, name: str, chain: PlanarChain) -> np.ndarray:
    """(N, L) joint angles of the states the drawing names (rad)."""
    q = chain.joint_angles(run.states(name))
    if q is None:
        raise InputError("folder", run.summary.get("scenario"), f"{name}: the joint states {', '.join(chain.joints)} of its drawing are not recorded")
    return q


def _tip_radius(run: LoadedRun, name: str) -> float | None:
    """Radius of the end-effector's collision shape (the last shape), None when unknown."""
    shapes = agent_shapes(run, name)
    r = shapes[-1].get("radius_m") if shapes else None
    return float(r) if r is not None and float(r) > 0 else None


def _workspace_axes(ax: Axes, run: LoadedRun, arms: list[tuple[str, PlanarChain]]) -> None:
    colors = agent_colors(len(arms))
    for ai, (name, chain) in enumerate(arms):
        c = colors[ai]
        tip = run.points(name)[:, :2]
        goal = goal_point(run, name)
        ax.plot(*tip.T, color=c, lw=1.2, label=f"{name} end-effector path")
        ax.plot(*tip[0], "o", color=c, ms=5)
        ax.plot(*chain.base_m, "s", color="k", ms=6)
        if goal is not None:
            ax.plot(*goal[:2], "x", color=c, ms=7, mew=2)
            radius = _tip_radius(run, name)
            if radius is not None:
                ax.add_patch(plt.Circle(tuple(goal[:2]), radius, color=c, fill=False, ls=":", lw=0.8))
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def workspace_figure(run: LoadedRun, n_snapshots: int = 6) -> Figure:
    """Both arms at ``n_snapshots`` instants (faint to dark), end-effector paths, starts and goals.

    Dotted circles around the goals show the end-effector's collision radius (from
    geometry.json, when recorded); obstacles are shaded.
    """
    arms = _arms(run)
    t = run.t
    instants = np.unique(np.linspace(0, len(t) - 1, n_snapshots).round().astype(int))
    poses = {name: [chain.points(q) for q in _joints(run, name, chain)[instants]] for name, chain in arms}
    extent = np.vstack([pts for pose in poses.values() for pts in pose])
    width, height = np.ptp(extent, axis=0) + 0.1
    with plt.rc_context(STYLE):
        # equal aspect: size the figure to the drawing instead of leaving empty bands
        fig, ax = plt.subplots(figsize=(6.0, float(np.clip(5.2 * height / width + 1.4, 2.8, 7.0))))
        colors = agent_colors(len(arms))
        for ai, (name, _) in enumerate(arms):
            c = colors[ai]
            for j, pts in enumerate(poses[name]):
                alpha = 0.25 + 0.75 * j / max(len(instants) - 1, 1)
                ax.plot(pts[:, 0], pts[:, 1], "-o", color=c, alpha=alpha, lw=2.2, ms=3)
        _workspace_axes(ax, run, arms)
        obs = scene.obstacles(run)
        if obs:
            scene.draw_obstacles_2d(ax, obs, (0, 1), vertical=True)
        stamps = ", ".join(f"{t[k]:.2g}" for k in instants)
        title = f"{run.summary.get('scenario', '')}: arms at t = {stamps} s"
        view = distance_view(run)
        best = view.closest(t) if view is not None else None
        if best is not None and best[0] not in instants:
            # the closest approach is what an avoidance run is about; evenly spaced snapshots can miss it
            for ai, (name, chain) in enumerate(arms):
                pts = chain.points(_joints(run, name, chain)[best[0]])
                label = f"arms at the closest approach (t = {t[best[0]]:.3f} s)" if ai == 0 else None
                ax.plot(pts[:, 0], pts[:, 1], "--o", color=colors[ai], lw=1.6, ms=3, label=label)
        title += "\n(o start, x goal)" + (f"; min {view.kind} distance {best[2]:.3g} m at {t[best[0]]:.3f} s" if view is not None and best is not None else "")
        ax.set_title(with_status(title, run), fontsize=9)
        handles, labels = ax.get_legend_handles_labels()
        frac = legend_below(fig, handles, labels, ncols=max(len(arms), 1))
        fig.tight_layout(rect=(0, frac, 1, 1))
    return fig


def joints_figure(run: LoadedRun) -> Figure:
    """Joint angles (the drawing's joint states; goals dotted) and the inputs (joint torques) vs time, one colour per arm.

    One row per joint, then one row per input, each labelled with its recorded name and unit.
    """
    t = run.t
    arms = _arms(run)
    colors = agent_colors(len(arms))
    n_joints = max(len(chain.joints) for _, chain in arms)
    n_inputs = max(len(run.inputs(name)) for name, _ in arms)
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(n_joints + n_inputs, 1, figsize=(6.0, 1.85 * (n_joints + n_inputs)), sharex=True, squeeze=False)
        axes = axes[:, 0]
        for ai, (name, chain) in enumerate(arms):
            c = colors[ai]
            info = agent_info(run, name)
            goal = info.get("goal_state", {})
            units = list(info.get("input_units") or [])
            joints = _joints(run, name, chain)
            for row, joint in enumerate(chain.joints):
                axes[row].plot(t, joints[:, row], color=c, label=name)
                if goal.get(joint) is not None:
                    axes[row].axhline(goal[joint], color=c, ls=":", lw=0.8)
                axes[row].set_ylabel(f"{joint} [rad]")
            for row, (input_name, u) in enumerate(run.inputs(name).items()):
                unit = units[row] if row < len(units) else None
                axes[n_joints + row].plot(t, u, color=c, label=name)
                axes[n_joints + row].set_ylabel(f"{input_name} [{unit}]" if unit else input_name)
        axes[0].set_title(with_status("Joint angles (goals dotted) and torques (feed-forward included)", run))
        axes[-1].set_xlabel("time [s]")
        handles, labels = axes[0].get_legend_handles_labels()
        frac = legend_below(fig, handles, labels, ncols=max(len(arms), 1))
        fig.tight_layout(rect=(0, frac, 1, 1))
    return fig


def arm_figures(run: LoadedRun) -> dict[str, Figure]:
    """The arm-specific figures of a run, keyed by file stem (``fig_<key>``)."""
    return {"workspace": workspace_figure(run), "joints": joints_figure(run)}


def animate(run: LoadedRun, path: Path, *, fps: int = 25, duration_s: float | None = None) -> Path:
    """Write an animation of the arms to ``path`` (``.gif`` via Pillow, ``.mp4`` via imageio-ffmpeg).

    One frame every ``1/fps`` s of simulated time (real time), or enough frames to last
    ``duration_s`` seconds when given.

    Raises
    ------
    InputError
        Not an arm run, an unknown suffix, bad ``fps``, or ``.mp4`` without the ``video`` extra.
    """
    _check(run)
    if not (isinstance(fps, int) and 1 <= fps <= 120):
        raise InputError("fps", fps, "must be an integer in [1, 120]")
    suffix = path.suffix.lower()
    if suffix == ".gif":
        writer: animation.AbstractMovieWriter = animation.PillowWriter(fps=fps)
    elif suffix == ".mp4":
        try:
            import imageio_ffmpeg
        except ImportError:
            raise InputError("out", str(path), "MP4 needs the optional extra: pip install 'sdreapf[video]'") from None
        plt.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
        writer = animation.FFMpegWriter(fps=fps)
    else:
        raise InputError("out", str(path), "must end in .gif or .mp4")
    t = run.t
    n_frames = int(round((duration_s * fps) if duration_s is not None else (t[-1] - t[0]) * fps)) + 1
    frames = np.unique(np.linspace(0, len(t) - 1, max(n_frames, 2)).round().astype(int))
    with plt.rc_context(STYLE):
        fig, draw = _scene(run, int(frames[0]))
        path.parent.mkdir(parents=True, exist_ok=True)
        anim = animation.FuncAnimation(fig, draw, frames=frames, blit=False)
        anim.save(str(path), writer=writer, dpi=100)
        plt.close(fig)
    return path


def _check(run: LoadedRun) -> None:
    _arms(run)


def _scene(run: LoadedRun, first: int) -> tuple[Figure, Any]:
    """The animation's figure drawn at sample ``first`` and its redraw function (sample -> changed artists).

    The workspace with the paths, starts, goals and obstacles; a legend naming the arms under it;
    the heading and the clock (time, closest distance) above the axes, off the drawing.
    """
    arms = _arms(run)
    t = run.t
    joints = {name: _joints(run, name, chain) for name, chain in arms}
    extent = np.vstack([chain.points(q) for name, chain in arms for q in joints[name][:: max(1, len(t) // 50)]] + [run.points(n)[:, :2] for n, _ in arms])
    width, height = np.ptp(extent, axis=0) + 0.1
    inches = round(float(np.clip(4.6 * height / width + 1.9, 3.4, 7.0)) * 50) / 50  # an even number of pixels at 100 dpi, as video encoders want
    fig, ax = plt.subplots(figsize=(5.6, inches), dpi=100)
    _workspace_axes(ax, run, arms)
    obs = scene.obstacles(run)
    if obs:
        scene.draw_obstacles_2d(ax, obs, (0, 1), vertical=True)
    colors = agent_colors(len(arms))
    lines = [ax.plot([], [], "-o", color=colors[i], lw=2.5, ms=4)[0] for i in range(len(arms))]
    handles = [Line2D([], [], color=c, lw=2.5, marker="o", ms=4) for c in colors]
    handles += [Line2D([], [], color="k", marker="o", ls="none", ms=5), Line2D([], [], color="k", marker="x", ls="none", ms=6, mew=2)]
    frac = legend_below(fig, handles, [name for name, _ in arms] + ["start", "goal"], ncols=len(arms) + 2)
    heading = with_status(str(run.summary.get("scenario", "")), run)
    fig.text(0.02, 0.985, heading, va="top", fontsize=10)
    line_h = 1.3 / 72 / fig.get_figheight()  # one line of text, per point of font size
    top = 0.985 - (heading.count("\n") + 1) * 10 * line_h - 0.01
    label = fig.text(0.02, top, "\n", va="top", fontsize=9, family="monospace")
    fig.tight_layout(rect=(0, frac + 0.03, 1, top - 2 * 9 * line_h - 0.01))
    view = distance_view(run)
    low = view.minimum()[0] if view is not None else None
    kind = f"{view.kind} distance" if view is not None else ""

    def draw(k: int) -> list[Artist]:
        for line, (name, chain) in zip(lines, arms, strict=True):
            pts = chain.points(joints[name][k])
            line.set_data(pts[:, 0], pts[:, 1])
        label.set_text(f"t = {t[k]:.2f} s" + (f"\nclosest: {kind} {low[k]:.3f} m" if low is not None and np.isfinite(low[k]) else ""))
        return [*lines, label]

    draw(first)
    return fig, draw


def frame_figure(run: LoadedRun, k: int = -1) -> Figure:
    """One frame of :func:`animate` as a Figure, at sample ``k`` (default: the last); the caller closes it.

    Raises
    ------
    InputError
        Not an arm run.
    """
    _check(run)
    with plt.rc_context(STYLE):
        fig, _ = _scene(run, int(np.arange(run.t.size)[k]))
    return fig
