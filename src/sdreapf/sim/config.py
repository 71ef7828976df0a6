"""What a run is made of: the robots (:class:`Agent`), the world around them, the time stepping."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import cast

import numpy as np

from ..avoidance.responsibility import ResponsibilityRule
from ..avoidance.scene import DistanceKind
from ..control.base import Controller
from ..control.group import Policy
from ..errors import InputError
from ..models.base import Array, OutputMap, Plant, dimensions
from ..models.geometry import Geometry, Obstacle, SphereAtPoint
from ..models.kind import PlantKind, RobotKind
from .integrators import Integrator

MAX_STEPS = 10_000_000
"""Most control periods in one run: the recorder preallocates every sample (about 0.5 kB per
sample for two hexarotors, so 5 GB at the limit); a longer run needs a larger ``dt_s``."""


@dataclass(frozen=True)
class Agent:
    """One robot of the team: what is simulated, what controls it, its shapes, where it starts.

    ``controller`` is any :class:`~sdreapf.control.base.Controller` (the SDRE regulator, a
    baseline), or a :class:`~sdreapf.control.group.GroupMember` of a group ``policy`` (CBF-QP,
    ORCA) that steps several robots at once; ``policy`` None steps the robot by its controller
    alone. ``geometry`` defaults to a point at the plant's collision point; ``model`` is a label
    recorded with the results (e.g. ``"hexarotor"``). ``kind`` is what the package knows of the
    robot (:class:`~sdreapf.models.kind.RobotKind`: drawing, arrival tolerance, actuators, ...);
    None: the defaults of a bare plant (:class:`~sdreapf.models.kind.PlantKind`).
    """

    name: str
    plant: Plant
    controller: Controller
    x0: Array
    outputs: OutputMap | None = None
    geometry: Geometry = field(default_factory=SphereAtPoint)
    model: str = ""
    kind: RobotKind | None = None
    policy: Policy | None = None

    def __post_init__(self) -> None:
        n, _ = dimensions(self.plant)
        kind = self.kind if self.kind is not None else PlantKind(self.plant, self.geometry, self.outputs, self.model)
        object.__setattr__(self, "kind", kind)
        _ = kind.input_units  # a malformed unit declaration is refused before the run, not after it
        x0 = np.asarray(self.x0, dtype=np.float64)
        if x0.shape != (n,) or not np.all(np.isfinite(x0)):
            raise InputError(f"{self.name}.x0", np.asarray(self.x0).tolist(), f"must be {n} finite numbers")
        if np.asarray(self.controller.goal).shape != (n,):
            raise InputError(f"{self.name}.controller.goal", np.asarray(self.controller.goal).tolist(), f"must be {n} numbers")
        object.__setattr__(self, "x0", x0)

    @property
    def robot(self) -> RobotKind:
        """The robot's kind (the one given, or the defaults of its plant)."""
        return cast(RobotKind, self.kind)


@dataclass(frozen=True)
class World:
    """Everything around the robots: obstacles, who yields to whom, what the avoidance measures.

    ``rule=None`` means every robot yields to every other one (each robot's avoidance term, if it
    has one, measures its nearest neighbour). ``distance`` is ``"centre"`` (between reference
    points, the paper's d) or ``"surface"`` (between the nearest shapes).
    """

    obstacles: tuple[Obstacle, ...] = ()
    rule: ResponsibilityRule | None = None
    distance: DistanceKind = "centre"

    def __post_init__(self) -> None:
        names = [o.name for o in self.obstacles]
        if len(set(names)) != len(names):
            raise InputError("obstacles.name", names, "obstacle names must be unique")
        if self.distance not in ("centre", "surface"):
            raise InputError("distance", self.distance, "must be 'centre' or 'surface'")


@dataclass(frozen=True, slots=True)
class SimulationConfig:
    """Time stepping and collision detection. Units: seconds, metres.

    A collision is a surface distance below ``safety_margin_m`` (0: contact) between two robots,
    or between a robot and an obstacle.
    """

    t_final_s: float
    dt_s: float = 1e-3
    substeps: int = 1
    integrator: Integrator = Integrator.RK4
    safety_margin_m: float = 0.0
    stop_on_collision: bool = False
    ivp_rtol: float = 1e-10
    ivp_atol: float = 1e-12

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dt_s) and self.dt_s > 0):
            raise InputError("dt_s", self.dt_s, "must be a finite number > 0")
        if not (np.isfinite(self.t_final_s) and self.t_final_s > 0):
            raise InputError("t_final_s", self.t_final_s, "must be a finite number > 0")
        if self.t_final_s < self.dt_s:
            raise InputError("t_final_s", self.t_final_s, f"must be >= dt_s = {self.dt_s}")
        if self.t_final_s / self.dt_s > MAX_STEPS:
            raise InputError("t_final_s", self.t_final_s, f"is {self.t_final_s / self.dt_s:.3g} steps of dt_s = {self.dt_s}, more than {MAX_STEPS}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise InputError("substeps", self.substeps, "must be an integer >= 1")
        if not (math.isfinite(self.safety_margin_m) and self.safety_margin_m >= 0):
            raise InputError("safety_margin_m", self.safety_margin_m, "must be finite and >= 0")

    @property
    def n_steps(self) -> int:
        """Number of control periods."""
        return int(round(self.t_final_s / self.dt_s))


def check_agents(agents: Sequence[Agent]) -> int:
    """Validate a team (non-empty, unique names, one point dimension); return that dimension."""
    if len(agents) < 1:
        raise InputError("agents", len(agents), "need at least one agent")
    names = [a.name for a in agents]
    if len(set(names)) != len(names):
        raise InputError("agents.name", names, "agent names must be unique")
    dims = {len(a.plant.collision_point(a.x0)) for a in agents}
    if len(dims) != 1:
        raise InputError("collision_point", sorted(dims), "all agents' collision points must have one dimension")
    return dims.pop()
