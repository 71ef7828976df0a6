"""Shared test fixtures: every bundled SDC model with a sampler of plausible states.

Add each new model here so that the generic invariant tests run on it.
"""

from __future__ import annotations

import textwrap
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sdreapf.models.base import SDCModel
from sdreapf.models.hexarotor import HexarotorHover
from sdreapf.models.planar_arm import GravityTreatment, PlanarArm


@dataclass(frozen=True)
class ModelCase:
    name: str
    model: SDCModel
    sample_state: Callable[[np.random.Generator], np.ndarray]


def _hexarotor_state(rng: np.random.Generator) -> np.ndarray:
    x = rng.normal(size=12)
    x[3:6] = rng.uniform(-0.6, 0.6, size=3)  # away from the Euler singularity at theta = +-90 deg
    return x


def _arm_state(rng: np.random.Generator) -> np.ndarray:
    return np.concatenate([rng.uniform(-np.pi, np.pi, size=2), rng.normal(scale=2.0, size=2)])


ALL_MODELS: list[ModelCase] = [
    ModelCase("hexarotor-hover", HexarotorHover(), _hexarotor_state),
    ModelCase("planar-arm-compensate", PlanarArm(), _arm_state),
    # goal None = the origin: the sdc treatment then satisfies the identity in the absolute state
    ModelCase("planar-arm-sdc", PlanarArm(gravity=GravityTreatment.SDC), _arm_state),
    ModelCase("planar-arm-mean-value", PlanarArm(gravity=GravityTreatment.MEAN_VALUE), _arm_state),
]


def lone_step(controller, x: np.ndarray) -> np.ndarray:
    """The input of a controller for a robot alone in the world (no neighbour, no obstacle)."""
    from sdreapf.avoidance.measure import SceneBuilder
    from sdreapf.avoidance.responsibility import StaticRule
    from sdreapf.models.geometry import SphereAtPoint

    class _Still:
        def collision_point(self, x):
            return np.zeros(1)

    builder = SceneBuilder(["lone"], [_Still()], [SphereAtPoint()], np.zeros((1, 1)), [], StaticRule([], 1), "surface", 1e-3)
    builder.reset()
    scene = builder.measure(0, 0.0, [x])
    return controller.step(0, x, scene, np.empty(len(controller.channel_names))).u


def run_cli(args, capsys):
    """Run the command line in-process; return (exit code, stdout, stderr)."""
    import pytest

    from sdreapf.cli.commands import main

    with pytest.raises(SystemExit) as info:
        main(args)
    out, err = capsys.readouterr()
    return info.value.code, out, err


def write_dedented(folder: Path, body: str, name: str) -> Path:
    """Write ``body`` (dedented) to ``folder / name``: the study and scenario files the tests make."""
    path = folder / name
    path.write_text(textwrap.dedent(body), encoding="utf-8")
    return path


RUN_AGENT_SERIES = ("states", "inputs", "feedforward", "points", "channels", "outputs")
"""Each robot's recorded series of a :class:`~sdreapf.sim.trajectory.SimulationResult` (its ``AgentTrace`` fields)."""

RUN_TEAM_SERIES = ("distances", "centre_distances", "yields", "obstacle_distances", "nearest_distances", "nearest_robot", "yielded_to")
"""The team's recorded series of a :class:`~sdreapf.sim.trajectory.SimulationResult`."""


def assert_same_run(a, b) -> None:
    """Two runs with the same status, message, events, reports and every recorded series bit for bit (NaN equal to NaN)."""
    assert a.status is b.status and a.message == b.message and a.n_samples == b.n_samples
    assert np.array_equal(a.t, b.t)
    assert a.events == b.events
    for x, y in zip(a.agents, b.agents, strict=True):
        for field in RUN_AGENT_SERIES:
            u, v = getattr(x, field), getattr(y, field)
            assert (u is None) == (v is None), field
            if u is not None:
                assert np.array_equal(u, v, equal_nan=True), (x.name, field)
        assert x.report == y.report, x.name
    assert a.pairs == b.pairs and a.first_collision_s == b.first_collision_s and a.closest == b.closest
    for series in RUN_TEAM_SERIES:
        u, v = getattr(a, series), getattr(b, series)
        assert (u is None) == (v is None), series
        if u is not None:
            assert np.array_equal(u, v, equal_nan=True), series


def without_team_readers(factory):
    """An apf-force method factory whose forces have no team point reader: a group then reads each robot's own reader."""
    from sdreapf.control.apf_force import APFForceController

    def made(robots, params, context):
        out = factory(robots, params, context)
        for controller, _ in out:
            if isinstance(controller, APFForceController):
                controller.team_point = None
        return out

    return made
