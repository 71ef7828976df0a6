r"""Generated teams: a ``[generator]`` table and an ``[agent_template]`` become ``[[agents]]``.

:func:`expand_generator` runs on the raw document, after ``--set`` overrides and before schema
validation, so ``--set generator.agents=16`` and ``--set generator.seed=3`` reach it. It returns a
new document in which

* ``[[agents]]`` holds one entry per robot, named ``uav1`` .. ``uavN``: the keys of
  ``[agent_template]`` (``q`` and ``r`` required; ``model`` default the hexarotor
  (:data:`sdreapf.models.registry.DEFAULT_MODEL`), ``plant``,
  ``params``, ``avoidance_entries``, ``obstacle_entries``) plus the start and goal, at rest;
* ``[[obstacles]]`` gains the generator's obstacles (``obstacle-field`` only; entries already in
  the document are kept, before them);
* ``[generator]`` and ``[agent_template]`` are removed and ``generated = {kind, ...}`` records every
  parameter as resolved (defaults filled in), so a resolved ``scenario.toml`` states the team it ran;
* every other section passes through as it is, ``[realism]`` included: a generated scenario takes
  its profile like any other (``--set realism.profile=ideal``; the shipped team files say
  ``realistic``), and the wind and noise are seeded by ``generated.seed`` unless
  ``realism.seed`` is given (:mod:`sdreapf.config.build`), so that each seed of a study flies its
  own gusts.

Starts and goals are positions in metres, z up, written as ``initial_point`` / ``goal_point``:
the robot's kind maps each to a full state at rest (:meth:`sdreapf.models.kind.RobotKind.state_at_point`;
the hexarotor: that position, zero attitude, zero velocities).

Kinds and their keys (units in the name; defaults in brackets):

``three-close``
    The paper's open case: three robots on a circle of ``radius_m`` [2.0] at 0, 120 and 240 deg,
    goals at the antipodes, all at ``altitude_m`` [1.0]: the three straight paths meet at the
    centre at their midpoints, i.e. at the same time for identical robots. ``perturbation_m``
    [0.0] and ``seed`` [0] as for ``circle-swap``.
``circle-swap``
    ``agents`` [8] robots evenly on a circle (robot k at angle 2 pi (k - 1) / N from +x) at
    ``altitude_m`` [1.0], goals at the antipodes. ``radius_m`` [max(2.0, 1 / sin(pi / N)): the
    smallest radius >= 2 m whose neighbour chord 2 R sin(pi / N) is >= 2 m]. ``perturbation_m``
    [0.0]: std (m) of an independent Gaussian offset of every start and goal coordinate (x, y, z),
    drawn from ``numpy.random.default_rng(SeedSequence(seed))`` (starts first, then goals);
    ``seed`` [0].
``random-encounters``
    ``agents`` [8] starts and goals drawn uniformly in the box ``box_origin_m + [0, box_m]``
    (``box_m`` [[6, 6, 2]], sides >= 0; ``box_origin_m`` [[-Lx / 2, -Ly / 2, 0.5]], i.e. centred on
    the z axis, floor at 0.5 m), every two starts and every two goals at least ``min_separation_m``
    apart (centre to centre), by sequential rejection sampling with at most ``max_tries`` [1000]
    candidates per robot; ``seed`` [0]. A box that cannot hold N such points at all (a packing
    bound, see :func:`packing_bound`) is rejected before sampling.
``obstacle-field``
    ``agents`` [4] robots in parallel lanes ``lane_spacing_m`` [1.5] apart (centred on y = 0) fly
    along +x from the start line x = -``length_m`` / 2 to the goal line x = +``length_m`` / 2
    (``length_m`` [8.0]) at ``altitude_m`` [1.0], through vertical cylinders ``pillar-1`` ..
    ``pillar-K`` (``radius_m`` = ``pillar_radius_m`` [0.15], ``z_min_m`` 0, ``z_max_m`` =
    ``pillar_height_m`` [3.0]) on a staggered grid of pitch ``pillar_spacing_m`` [2.0] (odd
    columns shifted by half a pitch) whose centres get a uniform offset in
    [-``pillar_jitter_m``, +``pillar_jitter_m``] [0.25] per axis (seeded by ``seed`` [0]). The
    columns fill the space between the lines leaving ``clearance_m`` [1.0] between every start or
    goal and every pillar surface (horizontal distance); the rows reach one pitch beyond the outer
    lanes.
``formation-grid``
    ``agents`` [1089] robots on a square grid of side ``S = ceil(sqrt(N))`` in the plane
    z = ``altitude_m`` [1.0]: robot k (0-based) in row ``r = k // S`` and column ``c = k mod S``
    (the last row holds the remaining ``N - S (R - 1)`` robots, columns 0, 1, ...; ``R = ceil(N / S)``
    rows) starts at ``x = (c - (S - 1) / 2) d``, ``y = (r - (R - 1) / 2) d`` (d = ``spacing_m``
    [2.0], the neighbour distance, m; the full grid is centred on the z axis). The formation
    change: neighbouring rows exchange places, rows (0, 1), (2, 3) ... swap (with an odd number of
    rows the last three rotate instead: R - 3 -> R - 2 -> R - 1 -> R - 3), and every robot also
    moves sideways by ``offset_m`` [d / 4] (+x when it moves to a row of larger y, -x otherwise),
    so the goal of robot (r, c) is ``(x_c + sign(pi(r) - r) a, y_pi(r), altitude_m)`` with pi the
    row permutation and a = ``offset_m``: each goal row receives one start row, so goals keep
    the spacing d along x and at least d across rows. Two swapping robots fly exactly opposite
    headings (+-a, +-d) whose straight paths pass at ``a d / sqrt(a^2 + d^2)`` between centres
    (0.243 d for a = d / 4: 0.485 m at d = 2 m, inside the 0.65 m contact distance of two of the
    team scenarios' hexarotors, 2 x 0.325 m: without avoidance they collide), and each passes the
    next robot of its partner's row at 0.727 d between centres (a = d / 4; 1.45 m at d = 2 m: 0.80 m
    between the spheres, within the 1.5 m range of the shipped rule). Every robot therefore meets its neighbours while flying
    ``sqrt(d^2 + a^2)`` (1.03 d = 2.06 m by default; ``sqrt(4 d^2 + a^2)`` = 2.02 d for the robots
    of a rotating row that cross two rows). In a partly filled grid the robots of the columns the
    last row lacks, in the rows that exchange with it, fly to places no robot leaves and meet
    nobody on the way. ``perturbation_m`` [0.0] and ``seed`` [0] as for ``circle-swap``.
    Needs at least two rows (N >= 3).

Every kind also takes ``min_separation_m`` [1.0]: every two starts and every two goals must be at
least that far apart (centre to centre), else the layout is rejected naming the fields that set
it. Every kind but ``three-close`` takes ``agents`` (at least 2, ``formation-grid`` 3, at most :data:`MAX_AGENTS`).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from ..errors import ConfigError, ConfigIssue
from ..models.registry import DEFAULT_MODEL

TEMPLATE_KEYS = ("model", "plant", "params", "q", "r", "avoidance_entries", "obstacle_entries")
"""Keys ``[agent_template]`` may hold; each robot gets a copy of every one given."""

FILLED_KEYS = ("name", "initial_state", "goal", "initial_point", "goal_point")
"""Agent keys the generator writes itself (not allowed in the template)."""

MAX_AGENTS = 10_000
"""Largest team a generator writes."""
_MAX_SEED = 2**63 - 1
_BATCH = 64  # rejection-sampling candidates drawn per call of the generator


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed))


# --- reading a [generator] table ------------------------------------------------------------


class _Reader:
    """Reads keys of the ``[generator]`` table with defaults; collects issues instead of raising."""

    def __init__(self, table: Mapping[str, Any], issues: list[ConfigIssue]) -> None:
        self.table = table
        self.issues = issues
        self.used: set[str] = {"kind"}

    def _get(self, key: str) -> tuple[bool, Any]:
        self.used.add(key)
        return (key in self.table, self.table.get(key))

    def _bad(self, key: str, value: Any, reason: str) -> None:
        self.issues.append(ConfigIssue(f"generator.{key}", f"{reason} (got {value!r})"))

    def number(self, key: str, default: float | None, *, minimum: float | None = None, positive: bool = False, unit: str = "m") -> float | None:
        given, value = self._get(key)
        if not given:
            return default
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            self._bad(key, value, f"must be a finite number ({unit})")
            return default
        if positive and value <= 0:
            self._bad(key, value, f"must be > 0 ({unit})")
            return default
        if minimum is not None and value < minimum:
            self._bad(key, value, f"must be >= {minimum:g} ({unit})")
            return default
        return float(value)

    def integer(self, key: str, default: int, *, minimum: int, maximum: int = _MAX_SEED, reason: str | None = None) -> int:
        given, value = self._get(key)
        if not given:
            return default
        if isinstance(value, bool) or not isinstance(value, int):
            self._bad(key, value, "must be a whole number")
            return default
        if value < minimum:
            self.issues.append(ConfigIssue(f"generator.{key}", f"{reason or f'must be >= {minimum}'} (got {value})"))
            return default
        if value > maximum:
            self.issues.append(ConfigIssue(f"generator.{key}", f"must be <= {maximum} (got {value})"))
            return default
        return value

    def agents(self, default: int) -> int:
        return self.integer("agents", default, minimum=2, maximum=MAX_AGENTS, reason="need at least 2 robots")

    def seed(self) -> int:
        return self.integer("seed", 0, minimum=0)

    def vector(self, key: str, default: list[float] | None, length: int, *, minimum: float | None = None) -> list[float] | None:
        given, value = self._get(key)
        if not given:
            return default
        ok = isinstance(value, list) and len(value) == length
        ok = ok and all(not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v) for v in value)
        if not ok:
            self._bad(key, value, f"must be a list of {length} finite numbers (m)")
            return default
        if minimum is not None and any(v < minimum for v in value):
            self._bad(key, value, f"every entry must be >= {minimum:g} (m)")
            return default
        return [float(v) for v in value]

    def unknown(self, kind: str) -> None:
        known = sorted(self.used - {"kind"})
        for key in self.table:
            if key not in self.used:
                self.issues.append(ConfigIssue(f"generator.{key}", f"unknown key for kind {kind!r}; known: kind, {', '.join(known)}"))


# --- layouts --------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Layout:
    """What a generator places: starts and goals (N, 3) in m, and obstacle tables."""

    starts: np.ndarray
    goals: np.ndarray
    obstacles: tuple[dict[str, Any], ...] = ()
    spacing_fields: str = ""
    """The generator keys that set the spacing of starts and goals (named in a separation error)."""


def _circle(n: int, radius: float, altitude: float) -> tuple[np.ndarray, np.ndarray]:
    angles = 2 * math.pi * np.arange(n) / n
    starts = np.column_stack([radius * np.cos(angles), radius * np.sin(angles), np.full(n, altitude)])
    starts = _clean(starts)
    goals = starts.copy()
    goals[:, :2] = -starts[:, :2]  # exact antipodes of the rounded starts
    return starts, _clean(goals)


def _clean(points: np.ndarray) -> np.ndarray:
    """Round to 1e-12 m (so that cos(2 pi / 3) R prints as -1.0 R) and drop negative zeros."""
    return np.round(points, 12) + 0.0


def _perturbed(starts: np.ndarray, goals: np.ndarray, std: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    noise = _rng(seed).normal(0.0, 1.0, size=(2, *starts.shape)) * std
    return _clean(starts + noise[0]), _clean(goals + noise[1])


def default_circle_radius(n: int) -> float:
    """Default ``circle-swap`` radius (m): max(2.0, 1 / sin(pi / n)), neighbour chord >= 2 m."""
    return max(2.0, 1.0 / math.sin(math.pi / n))


def _read_three_close(r: _Reader) -> dict[str, Any]:
    return {
        "agents": 3,
        "radius_m": r.number("radius_m", 2.0, positive=True),
        "altitude_m": r.number("altitude_m", 1.0),
        "perturbation_m": r.number("perturbation_m", 0.0, minimum=0.0),
        "seed": r.seed(),
        "min_separation_m": r.number("min_separation_m", 1.0, positive=True),
    }


def _read_circle_swap(r: _Reader) -> dict[str, Any]:
    n = r.agents(8)
    return {
        "agents": n,
        "radius_m": r.number("radius_m", default_circle_radius(n), positive=True),
        "altitude_m": r.number("altitude_m", 1.0),
        "perturbation_m": r.number("perturbation_m", 0.0, minimum=0.0),
        "seed": r.seed(),
        "min_separation_m": r.number("min_separation_m", 1.0, positive=True),
    }


def _place_circle(p: Mapping[str, Any]) -> _Layout:
    starts, goals = _circle(p["agents"], p["radius_m"], p["altitude_m"])
    starts, goals = _perturbed(starts, goals, p["perturbation_m"], p["seed"])
    fields = "generator.radius_m, generator.perturbation_m" + (", generator.agents" if p["agents"] != 3 else "")
    return _Layout(starts, goals, (), fields)


def packing_bound(box_m: list[float], separation_m: float) -> int:
    """Most points a box can hold at pairwise distance >= ``separation_m`` (an upper bound).

    Balls of diameter s around the points are disjoint and lie in the box grown by s / 2 on every
    side; tiling space with that box repeats the packing periodically, so its density is at most
    the densest packing's: pi / sqrt(18) in 3-D (Hales), pi / (2 sqrt(3)) in 2-D (Thue). Hence
    N <= sqrt(2) prod(L_i + s) / s^3 (3 sides > 0), N <= 2 / sqrt(3) prod(L_i + s) / s^2
    (2 sides > 0), N <= floor(L / s) + 1 (1 side > 0), N <= 1 (a point).
    """
    s = separation_m
    sides = [L for L in box_m if L > 0]
    if not sides:
        return 1
    if len(sides) == 1:
        return math.floor(sides[0] / s + 1e-9) + 1
    grown = math.prod(L + s for L in sides)
    factor = math.sqrt(2.0) if len(sides) == 3 else 2.0 / math.sqrt(3.0)
    return math.floor(factor * grown / s ** len(sides) + 1e-9)


def _read_random(r: _Reader) -> dict[str, Any]:
    n = r.agents(8)
    box = r.vector("box_m", [6.0, 6.0, 2.0], 3, minimum=0.0) or [6.0, 6.0, 2.0]
    origin = r.vector("box_origin_m", [-box[0] / 2 + 0.0, -box[1] / 2 + 0.0, 0.5], 3)
    return {
        "agents": n,
        "box_m": box,
        "box_origin_m": origin,
        "min_separation_m": r.number("min_separation_m", 1.0, positive=True),
        "max_tries": r.integer("max_tries", 1000, minimum=1, maximum=10_000_000),
        "seed": r.seed(),
    }


def _sample(rng: np.random.Generator, n: int, origin: np.ndarray, box: np.ndarray, sep: float, max_tries: int) -> tuple[np.ndarray | None, int]:
    """Sequential rejection sampling; return (points, n) or (None, index of the robot that failed)."""
    points = np.empty((n, 3))
    for k in range(n):
        tries = 0
        while True:
            if tries >= max_tries:
                return None, k
            batch = min(_BATCH, max_tries - tries)
            cand = origin + box * rng.random((batch, 3))
            if k == 0:
                ok = np.ones(batch, dtype=bool)
            else:
                d2 = ((cand[:, None, :] - points[None, :k, :]) ** 2).sum(axis=2)
                ok = d2.min(axis=1) >= sep * sep
            if ok.any():
                points[k] = cand[int(np.argmax(ok))]
                break
            tries += batch
    return points, n


def _place_random(p: Mapping[str, Any]) -> _Layout:
    n, sep = p["agents"], p["min_separation_m"]
    bound = packing_bound(p["box_m"], sep)
    if n > bound:
        raise ConfigError(
            [
                ConfigIssue(
                    "generator.box_m",
                    f"{p['box_m']} m cannot hold {n} robots {sep:g} m apart (at most {bound} by a packing bound); "
                    "enlarge box_m or lower generator.agents or generator.min_separation_m",
                )
            ]
        )
    rng = _rng(p["seed"])
    origin, box = np.asarray(p["box_origin_m"]), np.asarray(p["box_m"])
    out = []
    for what in ("starts", "goals"):
        points, k = _sample(rng, n, origin, box, sep, p["max_tries"])
        if points is None:
            raise ConfigError(
                [
                    ConfigIssue(
                        "generator.min_separation_m",
                        f"{sep:g} m: could not place {what} of robot {k + 1} of {n} in box_m = {p['box_m']} m after max_tries = {p['max_tries']} "
                        f"candidates (seed = {p['seed']}); enlarge box_m, lower generator.agents or min_separation_m, or raise max_tries",
                    )
                ]
            )
        out.append(_clean(points))
    return _Layout(out[0], out[1], (), "generator.box_m, generator.min_separation_m")


def _read_field(r: _Reader) -> dict[str, Any]:
    return {
        "agents": r.agents(4),
        "lane_spacing_m": r.number("lane_spacing_m", 1.5, positive=True),
        "length_m": r.number("length_m", 8.0, positive=True),
        "altitude_m": r.number("altitude_m", 1.0),
        "pillar_radius_m": r.number("pillar_radius_m", 0.15, positive=True),
        "pillar_height_m": r.number("pillar_height_m", 3.0, positive=True),
        "pillar_spacing_m": r.number("pillar_spacing_m", 2.0, positive=True),
        "pillar_jitter_m": r.number("pillar_jitter_m", 0.25, minimum=0.0),
        "clearance_m": r.number("clearance_m", 1.0, minimum=0.0),
        "seed": r.seed(),
        "min_separation_m": r.number("min_separation_m", 1.0, positive=True),
    }


def _centred(count: int, pitch: float) -> np.ndarray:
    return (np.arange(count) - (count - 1) / 2) * pitch


def _place_field(p: Mapping[str, Any]) -> _Layout:
    n, half = p["agents"], p["length_m"] / 2
    radius, pitch, jitter = p["pillar_radius_m"], p["pillar_spacing_m"], p["pillar_jitter_m"]
    lanes = _centred(n, p["lane_spacing_m"])
    starts = _clean(np.column_stack([np.full(n, -half), lanes, np.full(n, p["altitude_m"])]))
    goals = starts.copy()
    goals[:, 0] = half
    margin = p["clearance_m"] + radius + jitter
    span = p["length_m"] - 2 * margin
    if span < 0:
        raise ConfigError(
            [
                ConfigIssue(
                    "generator.length_m",
                    f"{p['length_m']:g} m leaves no room for pillars: needs >= 2 (clearance_m + pillar_radius_m + pillar_jitter_m) = {2 * margin:g} m",
                )
            ]
        )
    columns = math.floor(span / pitch + 1e-9) + 1
    width = (n - 1) * p["lane_spacing_m"] + 2 * pitch
    rows = math.floor(width / pitch + 1e-9) + 1
    centres = [(x, y) for j, x in enumerate(_centred(columns, pitch)) for y in _centred(rows - (j % 2), pitch)]
    offsets = _rng(p["seed"]).uniform(-jitter, jitter, size=(len(centres), 2)) if jitter > 0 else np.zeros((len(centres), 2))
    xy = _clean(np.asarray(centres) + offsets)
    obstacles = tuple(
        {
            "name": f"pillar-{k + 1}",
            "kind": "cylinder",
            "centre_m": [float(c[0]), float(c[1])],
            "radius_m": radius,
            "z_min_m": 0.0,
            "z_max_m": p["pillar_height_m"],
        }
        for k, c in enumerate(xy)
    )
    ends = np.vstack([starts, goals])[:, :2]
    gap = np.linalg.norm(ends[:, None, :] - xy[None, :, :], axis=2) - radius
    if gap.min() < p["clearance_m"] - 1e-9:  # by construction never; kept as the stated guarantee
        raise ConfigError([ConfigIssue("generator.clearance_m", f"a start or goal is {gap.min():.3g} m from a pillar, below {p['clearance_m']:g} m")])
    return _Layout(starts, _clean(goals), obstacles, "generator.lane_spacing_m")


def _read_grid(r: _Reader) -> dict[str, Any]:
    n = r.integer("agents", 1089, minimum=3, maximum=MAX_AGENTS, reason="need at least 3 robots (two rows of the grid)")
    spacing = r.number("spacing_m", 2.0, positive=True) or 2.0  # a bad value is reported; its default keeps the others readable
    return {
        "agents": n,
        "spacing_m": spacing,
        "offset_m": r.number("offset_m", spacing / 4, minimum=0.0),
        "altitude_m": r.number("altitude_m", 1.0),
        "perturbation_m": r.number("perturbation_m", 0.0, minimum=0.0),
        "seed": r.seed(),
        "min_separation_m": r.number("min_separation_m", 1.0, positive=True),
    }


def grid_rows(n: int) -> tuple[int, int]:
    """``(S, R)`` of a ``formation-grid`` of ``n`` robots: side ``ceil(sqrt(n))`` and row count ``ceil(n / S)``."""
    side = math.isqrt(n - 1) + 1 if n > 1 else 1  # ceil(sqrt(n)) without floating point
    return side, -(-n // side)


def grid_row_targets(rows: int) -> list[int]:
    """The row permutation pi of ``formation-grid`` (rows >= 2): pairs (0, 1), (2, 3) ... swap; an odd last three rotate."""
    target = [k ^ 1 for k in range(rows)]  # 0 <-> 1, 2 <-> 3, ...
    if rows % 2:
        a, b, c = rows - 3, rows - 2, rows - 1
        target[a], target[b], target[c] = b, c, a
    return target


def _place_grid(p: Mapping[str, Any]) -> _Layout:
    n, d, a = p["agents"], p["spacing_m"], p["offset_m"]
    side, rows = grid_rows(n)
    k = np.arange(n)
    row, col = k // side, k % side
    x = (col - (side - 1) / 2) * d
    y_of = (np.arange(rows) - (rows - 1) / 2) * d
    target = np.asarray(grid_row_targets(rows))[row]
    starts = np.column_stack([x, y_of[row], np.full(n, p["altitude_m"])])
    goals = np.column_stack([x + np.sign(target - row) * a, y_of[target], np.full(n, p["altitude_m"])])
    starts, goals = _perturbed(_clean(starts), _clean(goals), p["perturbation_m"], p["seed"])
    return _Layout(starts, goals, (), "generator.spacing_m, generator.perturbation_m")


@dataclass(frozen=True)
class _Kind:
    read: Callable[[_Reader], dict[str, Any]]
    place: Callable[[Mapping[str, Any]], _Layout]


GENERATORS: Mapping[str, _Kind] = {
    "three-close": _Kind(_read_three_close, _place_circle),
    "circle-swap": _Kind(_read_circle_swap, _place_circle),
    "random-encounters": _Kind(_read_random, _place_random),
    "obstacle-field": _Kind(_read_field, _place_field),
    "formation-grid": _Kind(_read_grid, _place_grid),
}


def known_generators() -> tuple[str, ...]:
    """Names of the generator kinds."""
    return tuple(GENERATORS)


# --- the document ---------------------------------------------------------------------------


def _check_template(template: Any, issues: list[ConfigIssue]) -> dict[str, Any]:
    if template is None:
        issues.append(ConfigIssue("agent_template", "required with a [generator] table (at least q and r)"))
        return {}
    if not isinstance(template, Mapping):
        issues.append(ConfigIssue("agent_template", f"must be a table (got {template!r})"))
        return {}
    for key in template:
        if key in FILLED_KEYS:
            issues.append(ConfigIssue(f"agent_template.{key}", "is set by the generator for every robot"))
        elif key not in TEMPLATE_KEYS:
            issues.append(ConfigIssue(f"agent_template.{key}", f"unknown key; known: {', '.join(TEMPLATE_KEYS)}"))
    for key in ("q", "r"):
        if key not in template:
            issues.append(ConfigIssue(f"agent_template.{key}", "required field missing"))
    model = template.get("model", DEFAULT_MODEL)
    if not isinstance(model, str):
        issues.append(ConfigIssue("agent_template.model", f"must be a model name (got {model!r})"))
    return {k: v for k, v in template.items() if k in TEMPLATE_KEYS}


def _check_separation(layout: _Layout, sep: float, names: list[str]) -> None:
    for what, points in (("starts", layout.starts), ("goals", layout.goals)):
        nearest, index = cKDTree(points).query(points, k=2)
        i = int(np.argmin(nearest[:, 1]))
        j = int(index[i, 1])
        if nearest[i, 1] < sep:
            a, b = sorted((i, j))
            raise ConfigError(
                [
                    ConfigIssue(
                        "generator.min_separation_m",
                        f"{what} of {names[a]} and {names[b]} are {nearest[i, 1]:.4g} m apart, below min_separation_m = {sep:g} m "
                        f"(set by {layout.spacing_fields})",
                    )
                ]
            )


def _agent(name: str, template: Mapping[str, Any], start: np.ndarray, goal: np.ndarray) -> dict[str, Any]:
    agent: dict[str, Any] = {"name": name, "model": template.get("model", DEFAULT_MODEL)}
    for key in TEMPLATE_KEYS:
        if key in template and key != "model":
            agent[key] = copy.deepcopy(template[key])
    agent["initial_point"], agent["goal_point"] = [float(v) for v in start], [float(v) for v in goal]
    return agent


def expand_generator(document: Mapping[str, Any], source: str = "scenario") -> dict[str, Any]:
    """Return a copy of ``document`` with its ``[generator]`` expanded into ``[[agents]]``.

    Pure and deterministic (same document, same result). A document without ``[generator]``
    comes back as a deep copy. See the module docstring for the kinds and their keys.

    Raises
    ------
    ConfigError
        Every problem with the ``generator`` / ``agent_template`` tables at once (unknown kind or
        key, bad value, fewer than 2 robots, a document that also lists ``[[agents]]``); then a
        layout that cannot be made (box too small, sampling gave up, starts or goals closer than
        ``min_separation_m``), naming the field and value.
    """
    doc: dict[str, Any] = copy.deepcopy(dict(document))
    generator = doc.pop("generator", None)
    template = doc.pop("agent_template", None)
    if generator is None:
        if template is not None:
            raise ConfigError([ConfigIssue("agent_template", "only used with a [generator] table")], source)
        return doc
    issues: list[ConfigIssue] = []
    if not isinstance(generator, Mapping):
        raise ConfigError([ConfigIssue("generator", f"must be a table (got {generator!r})")], source)
    kind_name = generator.get("kind")
    kind = GENERATORS.get(kind_name) if isinstance(kind_name, str) else None
    params: dict[str, Any] = {}
    if kind is None:
        what = "required field missing" if "kind" not in generator else f"unknown generator {kind_name!r}"
        issues.append(ConfigIssue("generator.kind", f"{what}; known: {', '.join(GENERATORS)}"))
    else:
        reader = _Reader(generator, issues)
        params = kind.read(reader)
        reader.unknown(str(kind_name))
    agent_template = _check_template(template, issues)
    if "agents" in doc:
        issues.append(ConfigIssue("agents", "a generated scenario lists no [[agents]]: the generator writes them"))
    if "generated" in doc:
        issues.append(ConfigIssue("generated", "is written by the generator; remove it or the [generator] table"))
    obstacles = doc.get("obstacles", [])
    if not isinstance(obstacles, list):
        issues.append(ConfigIssue("obstacles", "must be a list of tables ([[obstacles]])"))
    if issues or kind is None:
        raise ConfigError(issues, source)
    try:
        layout = kind.place(params)
        names = [f"uav{k + 1}" for k in range(len(layout.starts))]
        _check_separation(layout, params["min_separation_m"], names)
    except ConfigError as err:
        raise ConfigError(err.issues, source) from None
    taken = {o.get("name") for o in obstacles if isinstance(o, Mapping)}
    clash = sorted(o["name"] for o in layout.obstacles if o["name"] in taken)
    if clash:
        raise ConfigError([ConfigIssue("obstacles", f"names {clash} are also generated by generator.kind = {kind_name!r}")], source)
    doc["agents"] = [_agent(name, agent_template, s, g) for name, s, g in zip(names, layout.starts, layout.goals, strict=True)]
    if layout.obstacles:
        doc["obstacles"] = [*obstacles, *layout.obstacles]
    doc["generated"] = {"kind": kind_name, **params}
    return doc
