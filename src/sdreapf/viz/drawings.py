r"""How each robot of a results folder is drawn: the ``"drawing"`` recorded in ``geometry.json``, read in one place.

The results writer records, per agent, how its kind says it is drawn
(:class:`sdreapf.models.kind.Drawing`) beside its model name and collision shapes::

    geometry.json = {"agents": {"uav1": {"model": ..., "shapes": [...], "drawing": D}, ...}, "obstacles": [...]}

The figures, the video and the 3-D viewer draw what ``D`` says, by its ``body``, and never look at
the model name or rebuild a model from the scenario text:

* ``"sphere"`` -> :class:`Ball`: a ball of ``radius_m`` at the reference point;
* ``"rotorcraft"`` -> :class:`Rotorcraft`: ``rotors`` arms of ``arm_length_m`` in the body x-y
  plane, arm k at the angle :math:`2 \pi k / \text{rotors}` from the body +x axis, a rotor disc of
  ``rotor_radius_m`` at each tip, placed at the recorded ``position`` states and turned by the
  ``attitude`` states (roll-pitch-yaw, :math:`R = R_z(\psi) R_y(\theta) R_x(\phi)`, body to world);
* ``"planar-chain"`` -> :class:`PlanarChain`: links of ``link_lengths_m`` from ``base_m`` in the x-y
  plane, joint k at the absolute angle :math:`\sum_{i \le k} q_i` of the ``joints`` states, links of
  ``link_radius_m``, the tool a ball of ``tool_radius_m``;
* ``"links"`` -> :class:`Links`: the robot's recorded collision shapes (a multibody robot's links),
  shape k the capsule of radius ``radius_m[k]`` around the segment :math:`[a_k, b_k]` whose ends are
  the recorded outputs ``shape.<label>.a<axis>``, ``shape.<label>.b<axis>`` (axes x, y and, for
  ``dim`` 3, z) of ``shapes[k]``; with ``"rotorcraft"`` (a table of the rotorcraft fields above) a
  rotorcraft part too (an aerial manipulator's vehicle).

A folder without a drawing (written before drawings were recorded, or an agent whose kind declares
none), or with one this version does not know, falls back to its shapes: a single sphere shape is a
:class:`Ball` of its radius, anything else the reference point alone (:class:`Marker`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..results.files import LoadedRun

SPHERE = "sphere"
ROTORCRAFT = "rotorcraft"
PLANAR_CHAIN = "planar-chain"
LINKS = "links"


@dataclass(frozen=True, slots=True)
class Ball:
    """A ball of ``radius_m`` (m) at the reference point."""

    radius_m: float


@dataclass(frozen=True, slots=True)
class Marker:
    """No drawing known: the reference point alone."""


@dataclass(frozen=True, slots=True)
class Rotorcraft:
    r"""``rotors`` arms of ``arm_length_m`` (m) with rotor discs of ``rotor_radius_m`` (m), posed by the named states.

    ``position``: the states (x, y, z) of the body centre (m); ``attitude``: the roll, pitch and yaw
    states (phi, theta, psi) of :math:`R = R_z(\psi) R_y(\theta) R_x(\phi)` (rad).
    """

    rotors: int
    arm_length_m: float
    rotor_radius_m: float
    position: tuple[str, str, str]
    attitude: tuple[str, str, str]

    @property
    def radius_m(self) -> float:
        """Radius of the sphere around the body centre that holds every rotor disc: arm length + rotor radius (m)."""
        return self.arm_length_m + self.rotor_radius_m

    def poses(self, states: Mapping[str, np.ndarray], samples: np.ndarray | slice = slice(None)) -> np.ndarray | None:
        """(F, 6) recorded position (m) and attitude (rad) at ``samples`` (default: all), None when a named state was not recorded."""
        names = (*self.position, *self.attitude)
        if not all(s in states for s in names):
            return None
        return np.column_stack([np.asarray(states[s], dtype=float)[samples] for s in names])

    def pose(self, states: Mapping[str, np.ndarray], k: int) -> np.ndarray | None:
        """(6,) recorded position (m) and attitude (rad) at sample ``k``, None when a named state was not recorded."""
        names = (*self.position, *self.attitude)
        if not all(s in states for s in names):
            return None
        return np.array([states[s][k] for s in names], dtype=float)

    def lines(self, position: np.ndarray, attitude: Sequence[float], *, n_circle: int = 28) -> list[np.ndarray]:
        r"""Polylines (world frame, each (M, 3), m) of the body: ``rotors`` arms, then ``rotors`` rotor discs.

        Arm k runs from the centre c to :math:`c + R\, a\, (\cos\alpha_k, \sin\alpha_k, 0)`,
        :math:`\alpha_k = 2 \pi k / \text{rotors}`; disc k is the circle of ``rotor_radius_m`` around that
        tip in the body x-y plane (``n_circle`` segments).
        """
        R = rotation(*attitude)
        c = np.asarray(position, dtype=float)
        a, r = self.arm_length_m, self.rotor_radius_m
        angles = np.arange(self.rotors) * (2 * math.pi) / self.rotors
        tips = np.column_stack([a * np.cos(angles), a * np.sin(angles), np.zeros(self.rotors)])
        s = np.linspace(0.0, 2 * math.pi, n_circle + 1)
        ring = np.column_stack([r * np.cos(s), r * np.sin(s), np.zeros_like(s)])
        lines = [np.vstack([c, c + R @ tip]) for tip in tips]
        lines += [c + (tip + ring) @ R.T for tip in tips]
        return lines


@dataclass(frozen=True, slots=True)
class PlanarChain:
    """Links of ``link_lengths_m`` (m) from ``base_m`` (m) in the x-y plane, turned by the ``joints`` states (rad).

    ``link_radius_m``: the links' drawn radius (m); ``tool_radius_m``: the tool's (the chain's end) ball (m).
    """

    base_m: tuple[float, float]
    link_lengths_m: tuple[float, ...]
    joints: tuple[str, ...]
    link_radius_m: float
    tool_radius_m: float

    @property
    def reach_m(self) -> float:
        """Sum of the link lengths (m)."""
        return float(sum(self.link_lengths_m))

    def joint_angles(self, states: Mapping[str, np.ndarray], samples: np.ndarray | slice = slice(None)) -> np.ndarray | None:
        """(F, L) recorded joint angles (rad) at ``samples`` (default: all), None when a named state was not recorded."""
        if not all(s in states for s in self.joints):
            return None
        return np.column_stack([np.asarray(states[s], dtype=float)[samples] for s in self.joints])

    def points(self, q: np.ndarray) -> np.ndarray:
        r"""Base, the joints and the tool, (L + 1, 2) m, at joint angles q (L,) rad.

        :math:`p_0 = b`, :math:`p_{k+1} = p_k + a_k (\cos\vartheta_k, \sin\vartheta_k)` with the absolute
        angle :math:`\vartheta_k = \sum_{i \le k} q_i`: the arithmetic of the arm model's
        forward kinematics, operation for operation, so that the drawn tool is the recorded point.
        """
        p = np.asarray(self.base_m, dtype=np.float64)
        out = [p]
        angle = q[0]
        for k, length in enumerate(self.link_lengths_m):
            if k:
                angle = angle + q[k]
            p = p + length * np.array([math.cos(angle), math.sin(angle)])
            out.append(p)
        return np.vstack(out)


@dataclass(frozen=True, slots=True)
class Links:
    r"""Recorded collision shapes: capsule k of ``radius_m[k]`` (m) around :math:`[a_k, b_k]`, the outputs of shape ``labels[k]``; ``dim`` 2 or 3.

    ``rotorcraft``: the vehicle part of an aerial manipulator (drawn as :class:`Rotorcraft`), None without one.
    """

    labels: tuple[str, ...]
    radius_m: tuple[float, ...]
    dim: int
    rotorcraft: Rotorcraft | None = None

    def columns(self, end: str) -> list[list[str]]:
        """Per shape the output names of end ``"a"`` or ``"b"``: ``shape.<label>.<end>x`` ... (dim names each)."""
        return [[f"shape.{label}.{end}{axis}" for axis in "xyz"[: self.dim]] for label in self.labels]

    def ends(self, outputs: Mapping[str, np.ndarray], samples: np.ndarray | slice = slice(None)) -> tuple[np.ndarray, np.ndarray] | None:
        """(F, k, dim) recorded segment ends a and b (m) at ``samples`` (default: all), None when a shape's outputs were not recorded."""
        found = []
        for end in "ab":
            names = self.columns(end)
            if not all(n in outputs for shape in names for n in shape):
                return None
            found.append(np.stack([np.column_stack([np.asarray(outputs[n], dtype=float)[samples] for n in shape]) for shape in names], axis=1))
        return found[0], found[1]

    def protective(self, a: np.ndarray, b: np.ndarray, centre: np.ndarray | None) -> list[bool]:
        """Per shape at one instant ((k, dim) ends): whether it is the rotorcraft's protective sphere (a sphere centred at ``centre`` within 1 mm)."""
        if centre is None:
            return [False] * len(self.labels)
        c = np.asarray(centre, dtype=float)[: a.shape[1]]
        return [bool(np.allclose(a[k], b[k], atol=1e-9) and np.linalg.norm(a[k] - c) < 1e-3) for k in range(len(self.labels))]


Drawing = Ball | Marker | Rotorcraft | PlanarChain | Links
"""What one robot is drawn as (see the module docstring)."""


def rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body-to-world rotation ``R = Rz(psi) Ry(theta) Rx(phi)`` (3, 3)."""
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    rz = np.array([[cp, -sp, 0.0], [sp, cp, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[ct, 0.0, st], [0.0, 1.0, 0.0], [-st, 0.0, ct]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cf, -sf], [0.0, sf, cf]])
    return rz @ ry @ rx


def agent_entries(run: LoadedRun) -> dict[str, dict[str, Any]]:
    """``geometry.json``'s per-agent entries keyed by name (a mapping, or a list of entries with ``name``)."""
    agents = (run.geometry or {}).get("agents", {})
    if isinstance(agents, Mapping):
        return {str(k): dict(v) for k, v in agents.items() if isinstance(v, Mapping)}
    return {str(a.get("name")): dict(a) for a in agents if isinstance(a, Mapping)}


def agent_entry(run: LoadedRun, agent: str) -> Mapping[str, Any]:
    """``geometry.json``'s entry of one agent (empty when absent), read in place: do not change it.

    A lookup by name in the mapping ``geometry.json`` writes (older folders: a scan of the list of
    entries): unlike :func:`agent_entries` it copies nothing, so that the per-agent readers below
    cost O(1) each and a figure of N robots O(N), not O(N^2). Read at each call, so that a
    geometry changed in place is seen.
    """
    agents = (run.geometry or {}).get("agents", {})
    if isinstance(agents, Mapping):
        entry = agents.get(agent)
        return entry if isinstance(entry, Mapping) else {}
    for entry in reversed(agents):  # the last of a repeated name, as agent_entries keeps it
        if isinstance(entry, Mapping) and str(entry.get("name")) == agent:
            return entry
    return {}


def agent_shapes(run: LoadedRun, agent: str) -> list[dict[str, Any]]:
    """The agent's recorded collision shapes (empty when none are recorded)."""
    return [dict(s) for s in agent_entry(run, agent).get("shapes", []) if isinstance(s, Mapping)]


def sphere_radius(shapes: Sequence[Mapping[str, Any]]) -> float | None:
    """The radius of a single sphere shape (m), None for any other set of shapes."""
    if len(shapes) == 1 and shapes[0].get("kind") == "sphere" and isinstance(shapes[0].get("radius_m"), int | float):
        return float(shapes[0]["radius_m"])
    return None


def _names(value: Any, count: int | None = None) -> tuple[str, ...]:
    if isinstance(value, str) or not isinstance(value, Sequence) or (count is not None and len(value) != count):
        raise ValueError(f"expected {count or 'some'} state names, got {value!r}")
    return tuple(str(v) for v in value)


def _numbers(value: Any) -> tuple[float, ...]:
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise ValueError(f"expected numbers, got {value!r}")
    return tuple(float(v) for v in value)


def parse(record: Mapping[str, Any]) -> Drawing | None:
    """The drawing of a ``"drawing"`` record; None when its body is unknown or a field is missing or malformed."""
    body = record.get("body")
    try:
        if body == SPHERE:
            return Ball(float(record["radius_m"]))
        if body == ROTORCRAFT:
            rotors = int(record["rotors"])
            if rotors < 1:
                return None
            position, attitude = _names(record["position"], 3), _names(record["attitude"], 3)
            return Rotorcraft(rotors, float(record["arm_length_m"]), float(record["rotor_radius_m"]), position, attitude)  # type: ignore[arg-type]
        if body == PLANAR_CHAIN:
            base, lengths, joints = _numbers(record["base_m"]), _numbers(record["link_lengths_m"]), _names(record["joints"])
            if len(base) != 2 or not lengths or len(joints) != len(lengths):
                return None
            return PlanarChain((base[0], base[1]), lengths, joints, float(record["link_radius_m"]), float(record["tool_radius_m"]))
        if body == LINKS:
            labels, radii, dim = _names(record["shapes"]), _numbers(record["radius_m"]), int(record["dim"])
            if not labels or len(radii) != len(labels) or dim not in (2, 3):
                return None
            vehicle = record.get("rotorcraft")
            # a malformed rotorcraft part leaves the links drawn without it
            part = parse({**vehicle, "body": ROTORCRAFT}) if isinstance(vehicle, Mapping) else None
            return Links(labels, radii, dim, part if isinstance(part, Rotorcraft) else None)
    except (KeyError, TypeError, ValueError):
        return None
    return None


def drawing(run: LoadedRun, agent: str) -> Drawing:
    """How ``agent`` is drawn: its recorded drawing, else a ball of its single sphere shape, else its reference point."""
    record = agent_entry(run, agent).get("drawing")
    found = parse(record) if isinstance(record, Mapping) else None
    if found is not None:
        return found
    radius = sphere_radius(agent_shapes(run, agent))
    return Ball(radius) if radius is not None else Marker()


def team_drawings(run: LoadedRun) -> dict[str, Drawing]:
    """:func:`drawing` of every agent, in scenario order."""
    return {a: drawing(run, a) for a in run.agent_names()}


def chains(run: LoadedRun) -> dict[str, PlanarChain] | None:
    """Every agent's planar chain when every agent of the run is drawn as one (an *arm run*), else None."""
    found = team_drawings(run)
    out = {a: d for a, d in found.items() if isinstance(d, PlanarChain)}
    return out if found and len(out) == len(found) else None


def protective_radius(run: LoadedRun, agent: str) -> float | None:
    """Radius (m) of the agent's single protective sphere, None when it has another shape.

    Without recorded shapes: the drawing's ball, or the sphere holding a rotorcraft's rotor discs
    (arm length + rotor radius); None for anything else.
    """
    shapes = agent_shapes(run, agent)
    if shapes:
        return sphere_radius(shapes)
    d = drawing(run, agent)
    if isinstance(d, Ball):
        return d.radius_m
    if isinstance(d, Rotorcraft):
        return d.radius_m
    return None
