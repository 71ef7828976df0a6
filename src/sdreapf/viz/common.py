"""Shared reading of a run for the figures: goals, coinciding curves, which distance to show.

Distances: a team drawn as rotorcraft (:mod:`sdreapf.viz.drawings`) with equal protective spheres
is shown with the centre distance (the paper's d) and the contact line at the sum of the sphere
radii (0.65 m for the paper's vehicles); any other team with the surface distance, contact at 0.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..results.files import LoadedRun
from .drawings import Rotorcraft, drawing, protective_radius

#: More pairs than this: the distance figure shows the minimum over pairs and the closest pair.
MAX_PAIRS_SHOWN = 4
#: Relative tolerance (of the curves' range) under which two curves are reported as coinciding.
COINCIDE_RTOL = 1e-6


def agent_info(run: LoadedRun, agent: str) -> dict[str, Any]:
    """The agent's entry of summary.json (goal, state groups ...), empty when absent."""
    return dict((run.summary or {}).get("agents", {}).get(agent, {}))


def goal_point(run: LoadedRun, agent: str) -> np.ndarray | None:
    """The agent's goal collision point, None when unknown."""
    goal = agent_info(run, agent).get("goal_point")
    return None if goal is None else np.asarray(goal, dtype=float)


def finite_any(a: np.ndarray) -> bool:
    """Whether the array holds at least one finite value."""
    return bool(a.size) and bool(np.any(np.isfinite(a)))


def coinciding(series: Mapping[str, np.ndarray], rtol: float = COINCIDE_RTOL) -> list[list[str]]:
    """Groups (of two or more names) of curves that are equal within ``rtol``.

    Two curves coincide when at every sample ``|a - b| <= rtol max(|a|, |b|) + 1e-9 max(ptp a, ptp b)``
    (relative to the values, so that curves spanning decades on a log scale are compared fairly)
    and they are non-finite at the same samples.
    """
    names = [n for n, v in series.items() if finite_any(v)]

    def same(a: np.ndarray, b: np.ndarray) -> bool:
        if a.shape != b.shape or not np.array_equal(np.isfinite(a), np.isfinite(b)):
            return False
        ok = np.isfinite(a)
        fa, fb = a[ok], b[ok]
        tol = rtol * np.maximum(np.abs(fa), np.abs(fb)) + 1e-9 * max(float(np.ptp(fa)), float(np.ptp(fb))) + 1e-300
        return bool(np.all(np.abs(fa - fb) <= tol))

    groups: list[list[str]] = []
    for n in names:
        for g in groups:
            if same(series[g[0]], series[n]):
                g.append(n)
                break
        else:
            groups.append([n])
    return [g for g in groups if len(g) > 1]


COINCIDE_NOTE_CHARS = 72
"""The longest note of coinciding curves that fits inside a figure's axes at 8 pt; a longer one is summarized."""


def coincide_note(groups: list[list[str]]) -> str:
    """E.g. ``uav1 and uav2 coincide``; beyond :data:`COINCIDE_NOTE_CHARS`, ``12 curves coincide in 5 groups (uav1 and uav2, ...)``."""
    named = [" and ".join(g) if len(g) == 2 else ", ".join(g[:-1]) + " and " + g[-1] for g in groups]
    note = "; ".join(f"{g} coincide" for g in named)
    if len(note) <= COINCIDE_NOTE_CHARS:
        return note
    curves = sum(len(g) for g in groups)
    head = f"{curves} curves coincide" + (f" in {len(groups)} groups" if len(groups) > 1 else "")
    first = named[0] if len(head) + len(named[0]) + 9 <= COINCIDE_NOTE_CHARS else f"{groups[0][0]}, {groups[0][1]}"
    return f"{head} ({first}, ...)" if len(groups) > 1 or first != named[0] else f"{head} ({first})"


# --- distances --------------------------------------------------------------------------------


@dataclass(frozen=True)
class DistanceView:
    """The distance a figure shows: which one, the curves, and the contact line."""

    kind: str  # "centre" or "surface"
    series: dict[str, np.ndarray]
    contact_m: float
    """Where the collision shapes touch, in the shown distance (2 r for centre, 0 for surface)."""
    contact_label: str
    margin_m: float
    """The run's safety margin (surface distance below it is a collision)."""

    @property
    def label(self) -> str:
        """Axis label."""
        return "centre distance d [m]" if self.kind == "centre" else "surface distance [m]"

    def minimum(self) -> tuple[np.ndarray, list[str]]:
        """Minimum over pairs per sample, and the pair attaining it (name) per sample."""
        names = list(self.series)
        stacked = np.vstack([self.series[n] for n in names])
        filled = np.where(np.isfinite(stacked), stacked, np.inf)
        idx = np.argmin(filled, axis=0)
        low = filled[idx, np.arange(filled.shape[1])]
        return np.where(np.isfinite(low), low, np.nan), [names[i] for i in idx]

    def closest(self, t: np.ndarray) -> tuple[int, str, float] | None:
        """Sample index, pair name and value of the closest approach."""
        low, who = self.minimum()
        if not np.any(np.isfinite(low)):
            return None
        k = int(np.nanargmin(low))
        return k, who[k], float(low[k])


def _safety_margin(run: LoadedRun) -> float:
    value = (run.summary or {}).get("safety_margin_m")
    if value is None:
        value = (run.scenario or {}).get("simulation", {}).get("safety_margin_m", 0.0)
    return float(value or 0.0)


def distance_view(run: LoadedRun) -> DistanceView | None:
    """Centre distance for teams drawn as rotorcraft with equal protective spheres, surface distance otherwise."""
    agents = run.agent_names()
    if len(agents) < 2:
        return None
    surface = {k: np.asarray(v, float) for k, v in run.pair_distances().items()}
    centre = {k: np.asarray(v, float) for k, v in run.centre_distances().items()}
    if not surface and not centre:  # no pair recorded (e.g. a culled big team): nothing to show, no robot's drawing to read
        return None
    margin = _safety_margin(run)
    radii = [protective_radius(run, a) for a in agents]
    rotorcraft = all(isinstance(drawing(run, a), Rotorcraft) for a in agents)
    if rotorcraft and centre and all(r is not None for r in radii) and max(radii) - min(radii) < 1e-12:  # type: ignore[type-var, operator]
        r = float(radii[0])  # type: ignore[arg-type]
        view = DistanceView("centre", centre, 2 * r, f"contact: protective spheres touch, d = 2 x {r:.3g} m", margin)
    elif surface:
        view = DistanceView("surface", surface, 0.0, "contact: surfaces touch", margin)
    else:
        return None
    return view if any(finite_any(v) for v in view.series.values()) else None


def split_pair(pair: str, agents: Sequence[str]) -> tuple[str, str]:
    """Split a pair name ``a-b`` into agent names (names may hold dashes)."""
    for a in agents:
        if pair.startswith(a + "-") and pair[len(a) + 1 :] in agents:
            return a, pair[len(a) + 1 :]
    a, _, b = pair.partition("-")
    return a, b


def status_line(run: LoadedRun) -> str:
    """``""`` for a run that completed (or stopped at a collision); else what ended it, for titles.

    E.g. ``"RUN FAILED (riccati_failure) at t = 0.204 s: recorded samples only"``.
    """
    summary = run.summary or {}
    status = summary.get("status")
    if status in (None, "completed", "collided"):
        return ""
    t = run.t
    when = f" at t = {t[-1]:.4g} s" if t.size else ""
    word = "INTERRUPTED" if status == "interrupted" else "FAILED"
    return f"RUN {word} ({status}){when}: recorded samples only"


def with_status(text: str, run: LoadedRun) -> str:
    """``text``, with :func:`status_line` as a second line when the run did not complete."""
    note = status_line(run)
    return f"{text}\n{note}" if note else text
