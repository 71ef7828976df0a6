"""Termination predicates: each looks at one sample and returns ``(status, message)`` or None.

The loop chains them; the first that fires ends the run. Messages are whole sentences with the
robot(s) and the time, as they appear in ``summary.json``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..avoidance.scene import Scene
from ..models.base import Array
from .trajectory import RunStatus

Verdict = tuple[RunStatus, str] | None


def points_not_finite(scene: Scene) -> Verdict:
    """A robot's reference point is NaN or inf: its state has diverged."""
    if scene.points_finite:
        return None
    bad = [scene.names[i] for i in range(scene.n_agents) if not np.all(np.isfinite(scene.points[i]))]
    return RunStatus.DIVERGED, f"collision point of {', '.join(bad)} not finite at t = {scene.t:.6g} s"


def distances_not_finite(scene: Scene) -> Verdict:
    """A distance came out NaN (e.g. a user geometry): nothing downstream can be trusted."""
    # a sum is NaN exactly when an entry is (the inf diagonal cannot cancel: distances are never -inf);
    # spheres at finite points have finite distances, so only other shapes need the check
    if scene.n_agents > 1 and not scene.spheres_only and math.isnan(scene.surface.sum()):
        return RunStatus.NUMERICAL_FAILURE, f"a robot-robot distance is not a number at t = {scene.t:.6g} s"
    if scene.obstacle_names and math.isnan(scene.obstacle_surface.sum()):
        return RunStatus.NUMERICAL_FAILURE, f"a robot-obstacle distance is not a number at t = {scene.t:.6g} s"
    return None


def collision_event(scene: Scene, margin_m: float) -> str | None:
    """The first sentence of a collision at this sample (closest pair, or robot and obstacle), else None.

    A culled scene measures every pair whose surface distance can be below the margin
    (:mod:`sdreapf.avoidance.scene`), so its closest measured pair is the closest pair whenever
    that one collides.
    """
    if scene.n_agents > 1:
        d, i, j = scene.closest_pair()
        if d < margin_m:
            return f"collision of {scene.names[i]} and {scene.names[j]} at t = {scene.t:.6g} s (surface distance {d:.4g} m)"
    if scene.obstacle_names and scene.obstacle_surface.min() < margin_m:
        flat = int(np.argmin(scene.obstacle_surface))
        d = float(scene.obstacle_surface.flat[flat])
        if d < margin_m:
            i, o = divmod(flat, len(scene.obstacle_names))
            return f"collision of {scene.names[i]} with obstacle {scene.obstacle_names[o]} at t = {scene.t:.6g} s (surface distance {d:.4g} m)"
    return None


def states_not_finite(states: Sequence[Array], names: Sequence[str], t: float, why: str) -> Verdict:
    """A state is NaN or inf (or beyond 1e308) after a control period."""
    # the sum is NaN or inf exactly when an entry is (or the state is beyond 1e308: diverged too);
    # Python's sum over the list is about 4x cheaper than NumPy's on a state this small
    for x in states:
        if not math.isfinite(sum(x.tolist())):
            break
    else:
        return None
    bad = [names[i] for i, x in enumerate(states) if not math.isfinite(sum(x.tolist()))]
    return RunStatus.DIVERGED, f"state of {', '.join(bad)} {why} after t = {t:.6g} s"
