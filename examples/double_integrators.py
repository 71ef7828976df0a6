"""A user-defined robot in the SDRE + APF loop: two planar point masses (double integrators).

Run it:  python examples/double_integrators.py

The model is written here, outside the package, against the documented protocol
(``sdreapf.models.base.SDCModel``): state x = [px, py, vx, vy] (m, m/s), input u = [Fx, Fy] (N),

    x' = [v; u / m],   A = [[0, I], [0, -c/m I]],   B = [[0], [I / m]],   u_ff = 0,

with viscous drag c (kg/s). Two of them cross paths at the origin at the same time; with the APF term on agent "b"
they cross without touching, without it they collide. The same factory, ``make_bundle``, lets a TOML scenario use
the model: ``model = "double_integrators:make_bundle"`` with this folder on PYTHONPATH.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sdreapf import Agent, AvoidanceLaw, SDREController, SimulationConfig, StateGroup, StateWeight, simulate
from sdreapf.models.registry import ModelBundle
from sdreapf.results.metrics import separation


@dataclass(frozen=True)
class PointMass:
    """Planar point mass with viscous drag; plant and SDC design model in one."""

    mass_kg: float = 1.0
    drag_kg_per_s: float = 0.1
    state_names: tuple[str, ...] = ("px", "py", "vx", "vy")
    input_names: tuple[str, ...] = ("Fx", "Fy")
    input_units: tuple[str, ...] = ("N", "N")  # optional: efforts are then reported in N^2 s
    state_groups: tuple[StateGroup, ...] = (StateGroup("position", (0, 1), "m"), StateGroup("velocity", (2, 3), "m/s"))

    def A(self, x):
        A = np.zeros((4, 4))
        A[0:2, 2:4] = np.eye(2)
        A[2:4, 2:4] = -self.drag_kg_per_s / self.mass_kg * np.eye(2)
        return A

    def B(self, x):
        B = np.zeros((4, 2))
        B[2:4, :] = np.eye(2) / self.mass_kg
        return B

    def feedforward(self, x):
        return np.zeros(2)

    def f(self, x, u):
        return self.A(x) @ x + self.B(x) @ u

    def collision_point(self, x):
        return x[0:2]


def make_bundle(params, plant):
    """Scenario factory: ``params`` may set mass_kg and drag_kg_per_s."""
    model = PointMass(**params)
    return ModelBundle(plant=model, design=model, state_from_point=lambda p: np.r_[p, 0.0, 0.0])


def run(avoidance: bool) -> float:
    """Swap two point masses; return the minimum distance (m)."""
    model = PointMass()
    Q0 = np.diag([1.0, 1.0, 0.1, 0.1])
    R = np.diag([0.1, 0.1])
    a0, a_goal = np.array([-1.0, 0.0, 0, 0]), np.array([1.0, 0.0, 0, 0])
    b0, b_goal = np.array([0.0, -1.0, 0, 0]), np.array([0.0, 1.0, 0, 0])
    # The paper's switched law: b's position weight is q(d) itself (replacement form), large while
    # the agents are far apart, so b hurries through the crossing before a gets there.
    law = AvoidanceLaw(power=7, gain=1.0, d_ref_m=1.0) if avoidance else None
    weight_b = StateWeight(np.diag([0.0, 0.0, 0.1, 0.1]), law, np.array([1.0, 1.0, 0.0, 0.0])) if avoidance else StateWeight(Q0)
    agents = [
        Agent("a", model, SDREController(model, a_goal, StateWeight(Q0), R), a0),
        Agent("b", model, SDREController(model, b_goal, weight_b, R), b0),
    ]
    # point robots (the default geometry); a collision is closer than 0.2 m
    result = simulate(agents, SimulationConfig(t_final_s=8.0, dt_s=0.01, safety_margin_m=0.2))
    sep = separation(result)
    errors = [round(float(np.linalg.norm(tr.states[-1] - tr.goal)), 4) for tr in result.agents]
    print(
        f"avoidance={'on ' if avoidance else 'off'}  status={result.status.value}  "
        f"min distance {sep.min_distance_m:.3f} m at t = {sep.t_min_distance_s:.2f} s  final errors {errors}"
    )
    return sep.min_distance_m


if __name__ == "__main__":
    d_on = run(avoidance=True)
    d_off = run(avoidance=False)
    print("collision threshold 0.2 m:", "avoided" if d_on > 0.2 else "COLLIDED", "with APF;", "collided" if d_off < 0.2 else "no collision", "without")
