r"""The team loop: N robots, each with its own plant, stepped by policies at each sample dt.

At sample k (time t_k = k dt) the loop

1. **measures** the scene (:class:`~sdreapf.avoidance.scene.Scene`): every robot's reference point,
   shapes, robot-robot and robot-obstacle distances, closing speeds, and who yields to whom;
2. **controls**: each policy computes u_k of its robots from their states and the scene;
3. **records** the sample (states, inputs, channels, distances, responsibility; at the rate and in
   the form :class:`~.trajectory.Recording` says) and, when asked, logs its contacts (every pair
   closer than the contact distance, at every sample: :class:`~.trajectory.ContactLog`);
4. **terminates** if a predicate of :mod:`.termination` fires (divergence, a collision when asked
   to stop, a numerical failure);
5. **advances** each plant over [t_k, t_k + dt] with u_k held.

Whatever ends the run, the samples computed so far are returned with a status and a message.

Culling (``cull``): every policy declares how far it reads other robots
(:attr:`~sdreapf.control.group.Policy.range_m`: the SDRE regulator reads only the nearest robot it
yields to, so the rule's range; APF-force its interaction range; a policy that declares nothing,
every pair). When the responsibility rule has a finite range
(:attr:`~sdreapf.avoidance.responsibility.ResponsibilityRule.range_m`), the scene measures only the
pairs within the largest of these ranges (and every pair that can collide): :math:`O(N)` pairs per
sample instead of :math:`N^2`, the same trajectories (see :mod:`sdreapf.avoidance.measure`). The
APF law itself has no range: the switched law is :math:`(d/d_{ref})^p \ge 1` beyond
:math:`d_{ref}` and the unswitched one positive everywhere, but a robot's term only measures robots
it yields to. By default (``cull=None``) a run culls when it can and does not record every pair's
series (teams above :data:`~.trajectory.PAIR_SERIES_MAX_AGENTS`); ``cull=True`` culls whenever it
can (the pair series are then computed for the record alone), ``cull=False`` never.

Policies (:mod:`sdreapf.control.group`): each robot is stepped by its ``Agent.policy``, or, when
it has none, by its controller alone (:class:`~sdreapf.control.group.PerRobot`). A group policy
(CBF-QP, ORCA) steps all its robots in one call; every policy gets the run's
:class:`~sdreapf.control.group.RunContext` (dt, duration, names, kinds, goals) at its reset.
The loop knows nothing of Riccati equations: a controller that cannot produce an input raises
:class:`~sdreapf.errors.ControlFailure`.
"""

from __future__ import annotations

import contextlib
import copy
import gc
import math
import time
from collections.abc import Callable, Iterator, Sequence

import numpy as np

from .. import accel
from ..avoidance.measure import SceneBuilder
from ..avoidance.responsibility import ResponsibilityRule, StaticRule
from ..avoidance.scene import Scene, pair_centre
from ..blas import single_blas_thread
from ..control.base import ControlOutput
from ..control.group import PerRobot, Policy, RunContext, SegmentParts
from ..errors import ControlFailure, InputError, RiccatiError
from ..models.actuators import ActuatorModel, SensorNoise
from ..models.base import Array, OutputMap
from ..models.compiled import ModelKernels
from . import realism as real_flight
from . import termination as term
from .config import Agent, SimulationConfig, World, check_agents
from .integrators import TeamStepper
from .realism import Realism
from .segment import ADVANCE, CONTROL, END, MEASURE, RECORD_NEAREST, RECORD_NONE, RECORD_PAIRS, RETRY_AFTER, segment_kernel_of
from .trajectory import ClosestApproach, ContactRecorder, Recorder, Recording, RunStatus, SimulationResult, recorded_samples

__all__ = ["FusedSegments", "ProgressCallback", "TeamLoop", "check_world", "cull_range", "run_loop", "simulate", "team_policies"]

ProgressCallback = Callable[[float], None]

STACKED_ROWS_MIN_AGENTS = 8
"""From this many robots (of one shape, without outputs) a sample's inputs and feed-forwards are recorded in one write per series (states: when stacked)."""

_NO_OUTPUT = ControlOutput(np.zeros(0), np.zeros(0))
"""The placeholder of a robot whose policy has not stepped yet in a sample."""

NUMERICAL_ERRORS = (ArithmeticError, ValueError, np.linalg.LinAlgError)
"""What a numerical defect raises in NumPy/SciPy/Python code (overflow, domain errors, LAPACK)."""


@contextlib.contextmanager
def _cyclic_gc_paused() -> Iterator[None]:
    """Pause Python's cyclic garbage collector inside the loop, restoring the caller's setting.

    The loop allocates many small acyclic objects (freed by reference counting); collection passes
    over a large heap (a sweep, a benchmark, a notebook) otherwise cost several percent of it.
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def _goal_points(agents: Sequence[Agent]) -> np.ndarray:
    return np.array([np.asarray(a.plant.collision_point(np.asarray(a.controller.goal, dtype=np.float64)), dtype=np.float64) for a in agents])


def check_world(agents: Sequence[Agent], world: World) -> None:
    """Raise InputError for a robot that starts inside an obstacle (not a collision at t = 0)."""
    for a in agents:
        point = np.asarray(a.plant.collision_point(a.x0), dtype=np.float64)
        shapes = a.geometry.shapes(a.x0, point)
        for ob in world.obstacles:
            if point.shape[0] not in ob.dims:
                raise InputError(f"obstacles.{ob.name}", type(ob).__name__, f"is not defined for {point.shape[0]}-D robots")
            d = ob.distance_to(shapes)
            if d < 0:
                raise InputError(f"{a.name}.x0", a.x0[:3].tolist(), f"starts inside obstacle {ob.name} (surface distance {d:.3g} m)")


def team_policies(agents: Sequence[Agent]) -> list[tuple[Policy, tuple[int, ...]]]:
    """Every policy of a team with the scene rows of its robots, in the order of first appearance.

    A robot without ``Agent.policy`` is stepped by its controller alone (:class:`PerRobot`, which
    measures every pair: a controller that reads less is given a policy with its ``range_m``).

    Raises
    ------
    InputError
        A group policy whose robots are not exactly its members, in its order.
    """
    found: dict[int, tuple[Policy, list[int]]] = {}
    for i, a in enumerate(agents):
        policy = a.policy if a.policy is not None else PerRobot(a.controller)
        found.setdefault(id(policy), (policy, []))[1].append(i)
    out = []
    for policy, rows in found.values():
        mine = policy.controllers
        if len(rows) != len(mine) or any(agents[i].controller is not c for i, c in zip(rows, mine, strict=False)):
            names = [agents[i].name for i in rows]
            raise InputError("agents.policy", names, f"the {policy.kind} policy steps {len(mine)} robots; they must be its controllers' agents, in its order")
        out.append((policy, tuple(rows)))
    return out


def cull_range(agents: Sequence[Agent], rule: ResponsibilityRule) -> float:
    """Avoidance distance (m) beyond which no policy of the team needs a pair measured; inf: every pair.

    The largest of the rule's range and every policy's declared :attr:`~sdreapf.control.group.Policy.range_m`.
    """
    return _reach(rule, team_policies(agents))


def _reach(rule: ResponsibilityRule, policies: Sequence[tuple[Policy, tuple[int, ...]]]) -> float:
    """:func:`cull_range` of the team's policies."""
    if not rule.supports_pairs:
        return math.inf
    reach = max([rule.range_m, *(policy.range_m for policy, _ in policies)])
    return reach if math.isfinite(reach) else math.inf


def _row_minima(n: int, i: np.ndarray, j: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per robot, the smallest d over the pairs (i, j) it is part of, and the other robot (ties: the smallest; inf, -1 for none)."""
    best, other = np.full(n, np.inf), np.full(n, -1, dtype=np.intp)
    if d.size:
        src, dst, dd = np.concatenate((i, j)), np.concatenate((j, i)), np.concatenate((d, d))
        order = np.lexsort((dst, dd, src))
        s = src[order]
        first = np.ones(s.size, dtype=bool)
        first[1:] = s[1:] != s[:-1]
        chosen = order[first]
        best[src[chosen]], other[src[chosen]] = dd[chosen], dst[chosen]
    return best, other


def _mean_factor(decay: float) -> float:
    r"""The step mean of :math:`e^{-t/\tau}` over [0, h] from its end value :math:`d = e^{-h/\tau}`: :math:`(1 - d) / (-\ln d)` (0 for no lag)."""
    return (1.0 - decay) / -math.log(decay) if 0.0 < decay < 1.0 else 0.0


_STATUSES = {s.value: s for s in RunStatus}
"""A :class:`~sdreapf.errors.ControlFailure` status string -> the run's status."""


class TeamLoop:
    """One run's state and its per-sample steps ``measure, control, record, track, terminate, advance``; each returns a verdict or None.

    :func:`simulate` drives it; a benchmark or a profiler may drive the same steps itself.
    """

    def __init__(
        self,
        agents: Sequence[Agent],
        config: SimulationConfig,
        world: World,
        recording: Recording,
        cull: bool | None,
        realism: Realism | None = None,
        *,
        per_robot_rk4: bool = False,
        fused: bool = True,
    ) -> None:
        dim = check_agents(agents)
        check_world(agents, world)
        n = len(agents)
        self.agents, self.config = agents, config
        self.names = [a.name for a in agents]
        self.rule = world.rule if world.rule is not None else StaticRule(range(n), n)
        self.goal_points = _goal_points(agents)
        plants, geometries = [a.plant for a in agents], [a.geometry for a in agents]
        channel_counts = [len(a.controller.channel_names) for a in agents]
        self.every, self.pair_series, self.record_bytes, full_bytes = recording.resolve(agents, channel_counts, config.n_steps + 1, dim, len(world.obstacles))
        self.policies = team_policies(agents)
        self.contact_distance = recording.contact_distance(config.safety_margin_m)
        self.contacts = ContactRecorder(self.contact_distance) if self.contact_distance is not None else None
        # a culled scene measures every pair whose surface distance can be below its margin: the contact log's too
        margin = config.safety_margin_m if self.contact_distance is None else max(config.safety_margin_m, self.contact_distance)
        reach = math.inf if cull is False or (cull is None and self.pair_series) else _reach(self.rule, self.policies)
        self.world, self.reach = world, reach
        self.builder = SceneBuilder(
            self.names,
            plants,
            geometries,
            self.goal_points,
            world.obstacles,
            self.rule,
            world.distance,
            config.dt_s,
            cull_range_m=reach,
            margin_m=margin,
        )
        self.pairs = tuple((i, j) for i in range(n) for j in range(i + 1, n)) if self.pair_series else ()
        self.pair_i = np.array([i for i, _ in self.pairs], dtype=np.intp)
        self.pair_j = np.array([j for _, j in self.pairs], dtype=np.intp)
        self.flat_ij = self.pair_i * n + self.pair_j  # pair entries of an (n, n) matrix
        self.flat_ji = self.pair_j * n + self.pair_i
        rows = recorded_samples(config.n_steps + 1, self.every)
        self.rec = Recorder(agents, [a.controller.channel_names for a in agents], rows, dim, n * (n - 1) // 2, len(world.obstacles), pairs=self.pair_series)
        # the exact closest approach over every sample, when the record does not hold it
        self.track_closest = not (self.pair_series and self.every == 1)
        self.closest = [math.inf, math.nan, -1, -1, math.inf, math.nan, -1, -1]
        if self.every > 1 and recording.every is None:
            budget = recording.budget_bytes / 1e9
            self.notes = [f"recording every {self.every}th sample: the full-rate record would take {full_bytes / 1e9:.3g} GB, more than {budget:.3g} GB"]
        else:
            self.notes = []
        self.states = [a.x0.copy() for a in agents]
        c = config
        # the robots of each compiled kind advanced by one call, the others by their own stepper (per_robot_rk4: all by their own)
        self.stepper = TeamStepper(
            [a.plant for a in agents],
            self.states,
            c.dt_s,
            integrator=c.integrator,
            substeps=c.substeps,
            rtol=c.ivp_rtol,
            atol=c.ivp_atol,
            team=not per_robot_rk4,
        )
        self.steppers = self.stepper.steppers
        # per-agent row buffers, unpacked once: the steps below run at every sample
        self.sinks = list(zip(self.rec.x, self.rec.u, self.rec.uff, self.rec.channels, self.rec.outputs, strict=True))
        # the channel rows the policies fill in place: one (N, c) block when every robot has c channels (recorded in one write)
        self.channel_rows = np.empty((n, channel_counts[0])) if self.rec.blocks else None
        self.rows = list(self.channel_rows) if self.channel_rows is not None else [np.empty(len(a.controller.channel_names)) for a in agents]
        # from a few robots on, one write of the team's stacked states and inputs costs less than one write per robot
        self.stack_rows = self.rec.blocks and n >= STACKED_ROWS_MIN_AGENTS and not any(a.outputs is not None for a in agents)
        self.outputs: list[OutputMap | None] = [a.outputs for a in agents]
        self.has_obstacles = bool(world.obstacles)
        self.finite_when_points_are = self.builder.spheres_only and not self.has_obstacles
        """Spheres without obstacles: every distance is finite when the points are (measure then checks nothing more)."""
        self.events: list[str] = []
        self.first_collision: float | None = None
        self.controls: list[ControlOutput] = [_NO_OUTPUT] * n
        goals = tuple(np.asarray(a.controller.goal, dtype=np.float64) for a in agents)
        self._real_flight(agents, realism)
        context = RunContext(self.control_period_s, config.t_final_s, tuple(self.names), tuple(a.robot for a in agents), goals)
        for policy, members in self.policies:
            policy.reset(context, members)
        self.builder.reset()
        if self.sensed_builder is not None:
            self.sensed_builder.reset()
        # samples run in fused compiled segments where the team allows it (sdreapf.sim.segment); fused=False: every sample here
        self.fused = FusedSegments.of(self) if fused and not per_robot_rk4 else None

    def _real_flight(self, agents: Sequence[Agent], realism: Realism | None) -> None:
        r"""Set up what real flight adds (:mod:`.realism`): actuators, wind, sensing, the control period.

        For a robot simulated through actuators (``kind.actuator_model``) the input of each
        integration step is :math:`u = M \bar a` with :math:`\bar a` the mean of the lagged actuator
        values over the step (exact for the first-order lag with the command held), so the plant
        receives exactly the impulse the actuators give.
        """
        dt = self.config.dt_s
        self.realism = realism if realism is not None and realism.active else None
        # the robots simulated through actuators (scene row -> model)
        self.actuators: dict[int, ActuatorModel] = {i: m for i, a in enumerate(agents) if (m := a.robot.actuator_model) is not None}
        self.realistic = self.realism is not None or bool(self.actuators)
        self.sensors: real_flight.TeamSensors | None = None
        self.sensed_builder: SceneBuilder | None = None
        self.wind: real_flight.DrydenWind | None = None
        self.control_every, self.control_period_s = 1, dt
        if not self.realistic:
            return
        r = self.realism if self.realism is not None else Realism()
        self.control_every, delay_steps = r.check(dt)
        self.control_period_s = self.control_every * dt
        wind_rng, noise_rng = real_flight.run_generators(r.seed)
        if r.wind is not None:
            # drawn at the control period and held over it: exact Dryden samples there, the gusts' shortest correlation
            # time (L_w / V, 2 s by default) being hundreds of periods; so is the drag input it makes (_applied_inputs)
            self.wind = real_flight.DrydenWind(r.wind, len(agents), self.control_period_s, wind_rng)
        self.wind_extra: list[np.ndarray | None] = [None] * len(agents)
        self.step_index = 0
        noise = [self._sensor_groups(a, r) for a in agents]
        if delay_steps > 0 or any(noise):
            self.sensors = real_flight.TeamSensors(noise, [a.x0 for a in agents], dt, delay_steps, self.control_period_s, noise_rng)
            w = self.world
            self.sensed_builder = SceneBuilder(
                self.names,
                [a.plant for a in agents],
                [a.geometry for a in agents],
                self.goal_points,
                w.obstacles,
                copy.deepcopy(self.rule),  # the controllers decide who yields on what they measured; the rule keeps state (hysteresis)
                w.distance,
                self.control_period_s,
                cull_range_m=self.reach,
                margin_m=self.config.safety_margin_m,
            )
        # actuator state: realized values a (k,), commands a_cmd (k,), and the lag's factors over one step
        self.realized: dict[int, np.ndarray] = {}
        self.commanded: dict[int, np.ndarray] = {}
        self.lag_factors: dict[int, tuple[float, float, float, float]] = {}
        self.mixers = {i: model.actuation.mixer for i, model in self.actuators.items()}  # u = M a (None: the actuators are the inputs)
        for i, model in self.actuators.items():
            up, down = model.lag.decay(dt)
            self.lag_factors[i] = (up, down, _mean_factor(up), _mean_factor(down))

    @staticmethod
    def _sensor_groups(agent: Agent, r: Realism) -> list[tuple[tuple[int, ...], SensorNoise]]:
        """The measured groups of one robot: state indices and noise, its kind's sensors with the profile's overrides."""
        if not r.noise:
            return []
        kind = agent.robot
        sensors = {**kind.sensors, **{k: v for k, v in r.noise_overrides.items() if k in kind.layout}}
        return [(tuple(kind.layout[name].indices), noise) for name, noise in sensors.items() if not noise.silent]

    def measure(self, k: int, t_k: float) -> term.Verdict:
        """Measure the scene of sample k from the robots' true states (the one every metric is judged on)."""
        if self.sensors is not None:
            self.sensors.push(self.states)
        try:
            self.scene = self.builder.measure(k, t_k, self.states)
        except NUMERICAL_ERRORS as exc:  # a model's collision point or geometry failed
            return RunStatus.NUMERICAL_FAILURE, f"measuring the scene failed at t = {t_k:.6g} s: {type(exc).__name__}: {exc}"
        if self.scene.points_finite and self.finite_when_points_are:
            return None  # spheres at finite points: every distance is finite
        return term.points_not_finite(self.scene) or term.distances_not_finite(self.scene)

    def control(self, t_k: float, k: int = 0) -> term.Verdict:
        """Step every policy: the inputs of sample k (``controls``) and the channels (``rows``).

        With sensing (:class:`~.realism.TeamSensors`) the policies read what the robots measured
        (delayed, noisy) and the scene measured from it; the actuators' commands follow.
        """
        controls, states, scene, rows = self.controls, self.states, self.scene, self.rows
        if self.sensed_builder is not None:
            states = self.sensors.read()  # type: ignore[union-attr]
            try:
                scene = self.sensed_builder.measure(k, t_k, states)
            except NUMERICAL_ERRORS as exc:
                return RunStatus.NUMERICAL_FAILURE, f"measuring the sensed scene failed at t = {t_k:.6g} s: {type(exc).__name__}: {exc}"
        verdict = self._step_policies(t_k, scene, states, rows, controls)
        if verdict is None and self.actuators:
            self._command_actuators(k)
        return verdict

    def _command_actuators(self, k: int) -> None:
        """Allocate every actuated robot's commanded input to actuator commands (at k = 0 the actuators start at the allocation of the feed-forward: trim)."""
        for i, model in self.actuators.items():
            control = self.controls[i]
            self.commanded[i] = model.allocate(control.u)
            if i not in self.realized:
                self.realized[i] = model.allocate(control.u_ff)

    def _step_policies(self, t_k: float, scene: Scene, states: Sequence[np.ndarray], rows: list[np.ndarray], controls: list[ControlOutput]) -> term.Verdict:
        for policy, _ in self.policies:
            verdict = _verdict_of(policy, t_k, lambda policy=policy: policy.step(scene, states, rows, controls))  # type: ignore[misc]
            if verdict is not None:
                return verdict
        return None

    def finish_fused_control(self, t_k: float) -> term.Verdict:
        """The rest of sample k's control after a fused segment stopped in it (:data:`~.segment.CONTROL`), with the verdicts of :meth:`control`."""
        fused = self.fused
        assert fused is not None  # noqa: S101 - only after a fused segment
        return _verdict_of(self.policies[0][0], t_k, fused.finish_control)

    def record(self, t_k: float, states: Sequence[np.ndarray]) -> None:
        """Write the sample into the record."""
        rec, scene, rows, outputs = self.rec, self.scene, self.rows, self.outputs
        r = rec.filled
        rec.t[r] = t_k
        rec.all_points[r] = scene.points
        if self.channel_rows is not None:  # one shape: the channels in one write, the states in one when the team RK4 made them
            rec.channel_block[:, r] = self.channel_rows
            stacked = self.stepper.stacked(states)
            rec.x_block[:, r] = stacked if stacked is not None else states
            controls = self.controls
            if self.stack_rows:  # a larger team of one shape: one write per series for the whole team
                rec.u_block[:, r] = [c.u for c in controls]
                rec.uff_block[:, r] = [c.u_ff for c in controls]
            else:
                for i, (control, sink) in enumerate(zip(controls, self.sinks, strict=True)):
                    _, u_rows, uff_rows, _, output_rows = sink
                    u_rows[r] = control.u
                    uff_rows[r] = control.u_ff
                    if output_rows is not None:
                        output_rows[r] = outputs[i](states[i], control.u)  # type: ignore[misc]
        else:
            for i, (control, sink) in enumerate(zip(self.controls, self.sinks, strict=True)):
                x_rows, u_rows, uff_rows, channel_rows, output_rows = sink
                x_rows[r] = states[i]
                u_rows[r] = control.u
                uff_rows[r] = control.u_ff
                channel_rows[r] = rows[i]
                if output_rows is not None:
                    output_rows[r] = outputs[i](states[i], control.u)  # type: ignore[misc]
        if self.pairs:
            if scene.culled:  # the scene measured the near pairs only: the record needs them all
                centre = pair_centre(scene.points, self.pair_i, self.pair_j)
                rec.centre[r] = centre
                np.subtract(centre, scene.radius_sum[self.pair_i, self.pair_j], out=rec.surface[r])
            else:
                # "clip": the indices are valid, and take then writes into the row without a buffered copy ("raise" makes one)
                scene.surface.take(self.flat_ij, out=rec.surface[r], mode="clip")
                scene.centre.take(self.flat_ij, out=rec.centre[r], mode="clip")
            if not (r and self.rule.fixed):  # a fixed rule's codes are those of sample 0: result() copies them to every row
                rec.yields[r] = np.take(scene.yields, self.flat_ij) + 2 * np.take(scene.yields, self.flat_ji)
        elif len(self.agents) > 1:
            self._record_nearest(r, scene)
        if self.has_obstacles:
            rec.obstacles[r] = scene.obstacle_surface
        for i in self.actuators:
            rec.act_cmd[i][r] = self.commanded[i]  # type: ignore[index]  # a row buffer for every actuated robot
            rec.act[i][r] = self.realized[i]  # type: ignore[index]
        rec.filled = r + 1

    def _record_nearest(self, r: int, scene: Scene) -> None:
        rec = self.rec
        if scene.culled:
            surface, other = _row_minima(scene.n_agents, scene.pair_i, scene.pair_j, scene.pair_surface)
            centre, _ = _row_minima(scene.n_agents, scene.pair_i, scene.pair_j, scene.pair_centre)
        else:
            surface, centre = scene.surface.min(axis=1), scene.centre.min(axis=1)
            other = np.where(np.isfinite(surface), scene.surface.argmin(axis=1), -1)
        rec.nearest[r], rec.nearest_centre[r], rec.nearest_robot[r] = surface, centre, other
        rec.yielded_to[r] = scene.nearest_partner

    def log_contacts(self, t_k: float) -> None:
        """Add this sample's pairs closer than the contact distance to the contact log (pairs i < j in order)."""
        scene, log = self.scene, self.contacts
        if log is None or scene.n_agents < 2:
            return
        c = log.distance_m
        if not scene.closest_pair()[0] < c:  # the closest pair is known already: most samples stop here
            return
        if scene.culled:
            hit = np.flatnonzero(scene.pair_surface < c)
            hit = hit[np.lexsort((scene.pair_j[hit], scene.pair_i[hit]))]
            i, j = scene.pair_i[hit], scene.pair_j[hit]
            surface, centre = scene.pair_surface[hit], scene.pair_centre[hit]
        else:
            i, j = np.nonzero(np.triu(scene.surface < c, 1))  # row-major: by i, then j
            surface, centre = scene.surface[i, j], scene.centre[i, j]
        log.add(t_k, i, j, surface, centre)

    def track(self, t_k: float) -> None:
        """Keep the closest approach of this sample if it is the closest so far (surface, then centre)."""
        best = self.closest
        d, i, j = self.scene.closest_pair()
        if d < best[0]:
            best[0:4] = [d, t_k, i, j]
        d, i, j = self.scene.closest_centre_pair()
        if d < best[4]:
            best[4:8] = [d, t_k, i, j]

    def terminate(self, t_k: float) -> term.Verdict:
        """The first collision (an event; a verdict when the run stops on collisions)."""
        if self.first_collision is None:
            event = term.collision_event(self.scene, self.config.safety_margin_m)
            if event is not None:
                self.first_collision = t_k
                self.events.append(event)
                if self.config.stop_on_collision:
                    return RunStatus.COLLIDED, event
        return None

    def advance(self, t_k: float) -> term.Verdict:
        """Integrate every plant over one integration step with its input held (through its actuators and the wind, in real flight)."""
        states = self.states
        inputs = self._applied_inputs() if self.realistic else [c.u for c in self.controls]
        finite, why = self.stepper.advance(states, inputs, NUMERICAL_ERRORS)
        return None if finite else term.states_not_finite(states, self.names, t_k, why)

    def _applied_inputs(self) -> list[np.ndarray]:
        r"""What the plants receive over the step: :math:`M \bar a` of the actuated robots, the commanded u of the others, plus the wind's drag input.

        The wind and its drag input are taken at each control sample (the true state there) and held
        over the control period.

        The lag :math:`\tau \dot a = a_{cmd} - a` over a step h with :math:`a_{cmd}` held gives
        :math:`a(h) = a_{cmd} + (a_0 - a_{cmd}) e^{-h/\tau}` and the step mean
        :math:`\bar a = a_{cmd} + (a_0 - a_{cmd}) (1 - e^{-h/\tau}) \tau / h`.
        """
        inputs = [c.u for c in self.controls]
        if self.wind is not None and self.step_index % self.control_every == 0:
            wind = self.wind.value
            self.wind_extra = [agent.robot.wind_inputs(self.states[i], wind[i]) for i, agent in enumerate(self.agents)]
            self.wind.advance()  # the next control period's wind
        self.step_index += 1
        for i, mixer in self.mixers.items():
            realized, commanded = self.realized[i], self.commanded[i]
            up, down, mean_up, mean_down = self.lag_factors[i]
            gap = realized - commanded
            if up == down:  # one time constant: no direction to tell
                mean, end = commanded + gap * mean_up, commanded + gap * up
            else:
                rising = commanded > realized
                mean, end = commanded + gap * np.where(rising, mean_up, mean_down), commanded + gap * np.where(rising, up, down)
            inputs[i] = mean if mixer is None else mixer @ mean
            self.realized[i] = end
        if self.wind is not None:
            for i, extra in enumerate(self.wind_extra):
                if extra is not None:
                    inputs[i] = inputs[i] + extra
        return inputs

    def result(self, status: RunStatus, message: str, wall_s: float, world: World) -> SimulationResult:
        """The run's result from the record so far."""
        events = self.events
        if status is not RunStatus.COMPLETED and message not in events:
            events.append(message)
        rec = self.rec
        if self.pairs and self.rule.fixed and rec.filled > 1:
            rec.yields[1 : rec.filled] = rec.yields[0]
        traces = rec.traces(self.agents, self.goal_points)
        events += self.notes
        events += [f"{tr.name}: {e}" for tr in traces for e in tr.report.events]
        n = rec.filled
        b = self.closest
        closest = None
        if self.track_closest:
            surface_pair = (int(b[2]), int(b[3])) if b[2] >= 0 else None
            centre_pair = (int(b[6]), int(b[7])) if b[6] >= 0 else None
            closest = ClosestApproach(b[0], b[1], surface_pair, b[4], b[5], centre_pair)
        nearest = not self.pair_series
        scene = self.builder.scene
        return SimulationResult(
            status=status,
            message=message,
            t=rec.t[:n],
            agents=traces,
            pairs=self.pairs,
            distances=rec.surface[:n],
            centre_distances=rec.centre[:n],
            yields=rec.yields[:n],
            obstacle_names=tuple(o.name for o in world.obstacles),
            obstacle_distances=rec.obstacles[:n],
            obstacles=tuple(o.describe() for o in world.obstacles),
            first_collision_s=self.first_collision,
            wall_time_s=wall_s,
            config=self.config,
            events=tuple(events),
            rule=self.rule.name,
            distance_kind=world.distance,
            record_every=self.every,
            pair_series=self.pair_series,
            nearest_distances=rec.nearest[:n] if nearest else None,
            nearest_centre_distances=rec.nearest_centre[:n] if nearest else None,
            nearest_robot=rec.nearest_robot[:n] if nearest else None,
            yielded_to=rec.yielded_to[:n] if nearest else None,
            closest=closest,
            cull_range_m=scene.cull_range_m,
            cull_centre_m=scene.cull_centre_m,
            realism=self.realism.record() if self.realism is not None else None,
            contacts=self.contacts.log() if self.contacts is not None else None,
        )


class FusedSegments:
    """Runs a team loop's samples in fused segments where it can (:mod:`.segment`); made by :meth:`of`."""

    def __init__(self, loop: TeamLoop, policy_index: int, plant: ModelKernels, P: Array, record_mode: int) -> None:
        self.loop = loop
        self.policy = loop.policies[policy_index][0]
        self.plant, self.P = plant, P
        self.record_mode = record_mode
        rec, scene = loop.rec, loop.builder.scene
        n = len(loop.agents)
        self.pair_i = np.ascontiguousarray(loop.pair_i, dtype=np.int64)
        self.pair_j = np.ascontiguousarray(loop.pair_j, dtype=np.int64)
        self.record_arrays = (
            rec.t,
            rec.all_points,
            rec.channel_block,
            rec.x_block,
            rec.u_block,
            rec.uff_block,
            self.pair_i,
            self.pair_j,
            rec.surface if record_mode == RECORD_PAIRS else np.zeros((0, 0)),
            rec.centre if record_mode == RECORD_PAIRS else np.zeros((0, 0)),
            rec.yields if record_mode == RECORD_PAIRS else np.zeros((0, 0), dtype=np.int8),
            rec.nearest if record_mode == RECORD_NEAREST else np.zeros((0, n)),
            rec.nearest_centre if record_mode == RECORD_NEAREST else np.zeros((0, n)),
            rec.nearest_robot if record_mode == RECORD_NEAREST else np.zeros((0, n), dtype=np.int32),
            rec.yielded_to if record_mode == RECORD_NEAREST else np.zeros((0, n), dtype=np.int32),
        )
        self.dt = float(loop.config.dt_s)
        self.inv_dt = 1.0 / scene.dt_s
        self.substeps = int(loop.config.substeps)
        self.avoid_centre = scene.distance_kind == "centre"
        self.contact_m = loop.contact_distance if loop.contact_distance is not None and n > 1 else -math.inf
        self.closest = np.empty(6)
        self.goal_distance = np.empty(n)
        self.best = np.empty(8)
        self.result = np.zeros(3, dtype=np.int64)
        self.uu = np.empty((2, n, loop.rec.u_block.shape[2]))
        self._kernel: Callable[..., None] | None = None
        self._parts: SegmentParts | None = None
        self._retry_at = 0
        self.samples = 0
        """Samples run whole in segments so far."""
        self.stops = [0, 0, 0, 0]
        """Segments that returned, by ``stop`` (:data:`END`, :data:`MEASURE`, :data:`CONTROL`, :data:`ADVANCE`)."""

    @staticmethod
    def of(loop: TeamLoop) -> FusedSegments | None:
        """The fused segments of ``loop``, or None where the conditions of :mod:`.segment` do not hold (every sample then runs in Python)."""
        if not accel.AVAILABLE or loop.realistic or loop.control_every != 1 or loop.sensed_builder is not None:
            return None
        if len(loop.policies) != 1 or loop.has_obstacles or any(o is not None for o in loop.outputs):
            return None
        builder = loop.builder
        if not builder.spheres_only or builder.culled or loop.rule.fused_kind < 0 or loop.channel_rows is None:
            return None
        whole = loop.stepper.whole
        if whole is None or whole[0].point is None:
            return None
        n = len(loop.agents)
        mode = RECORD_PAIRS if loop.pairs else (RECORD_NEAREST if n > 1 else RECORD_NONE)
        return FusedSegments(loop, 0, whole[0], whole[1], mode)

    def run(self, k: int, k_end: int) -> tuple[int, int]:
        """Samples ``k <= j < k_end`` in one call if the policy is ready (else none); ``(done, stop)`` (:mod:`.segment`, :data:`~.segment.END` ...).

        After it the loop's states, record, closest approach, scene and controllers are those of
        the sample-by-sample loop after sample ``k + done - 1``; with ``stop`` :data:`~.segment.CONTROL` or
        :data:`~.segment.ADVANCE` also those of sample ``k + done`` up to the part ``stop`` names (see
        :meth:`finish_control`).
        """
        if k < self._retry_at:
            return 0, MEASURE
        parts = self.policy.segment_parts()
        if parts is None:
            return 0, MEASURE
        loop = self.loop
        if self._kernel is None:
            self._kernel = segment_kernel_of(parts.kernels, self.plant, parts.filter, parts.filter_name)
        scene = loop.builder.scene
        X = loop.stepper.stacked_states(loop.states)
        W = np.empty((2, *X.shape))
        closest_list = loop.closest
        best = self.best
        best[:] = closest_list
        guard_sum = np.zeros_like(parts.guards)
        u, u_ff = self.uu
        collision_m = loop.config.safety_margin_m if loop.first_collision is None else -math.inf
        rule = loop.rule
        rec = loop.rec
        self._kernel(
            k,
            k_end,
            loop.every,
            rec.filled,
            self.dt,
            self.inv_dt,
            self.substeps,
            X,
            W[0],
            W[1],
            self.P,
            *loop.builder.fused_buffers(),
            self.closest,
            rule.fused_kind,
            scene.goal_points,
            *rule.fused_state(),  # the close pairs: the rule's array of the last sample (a sample in Python makes a new one)
            scene.yields,
            self.goal_distance,
            self.avoid_centre,
            parts.uses_closing,
            self.contact_m,
            collision_m,
            loop.track_closest,
            self.record_mode,
            *parts.fixed,
            parts.rows,
            parts.laws,
            parts.against,
            parts.q,
            parts.guards,
            u,
            u_ff,
            parts.info,
            parts.codes,
            parts.residual_slot,
            parts.ratio_limit,
            parts.maxima,
            guard_sum,
            loop.channel_rows,
            *self.record_arrays,
            best,
            parts.filter_args,
            self.result,
        )
        done, stop, recorded = (int(v) for v in self.result)
        self.samples += done
        self.stops[stop] += 1
        if not done:  # a condition that lasts (robots in contact, a solver that keeps declining): a few samples in Python before the next try
            self._retry_at = k + RETRY_AFTER
        parts.settle(done + (stop == ADVANCE), guard_sum)  # an advance stop: its sample's control was done and counted in the call
        rec.filled += recorded
        if loop.track_closest:
            b = best.tolist()
            closest_list[:] = [b[0], b[1], int(b[2]), int(b[3]), b[4], b[5], int(b[6]), int(b[7])]
        measured = done + (stop in (CONTROL, ADVANCE))  # samples whose scene the call wrote
        last = k + measured - 1
        scene.after_fused(measured, last, last * loop.config.dt_s, self.closest.tolist())
        if done:
            loop.stepper.adopt(loop.states, W[(done - 1) % 2])
        scene.states = loop.states
        self._parts = parts
        if stop in (END, ADVANCE) and (done or stop == ADVANCE):
            kept = self.uu.copy()  # each output keeps rows of its own, as the group's step makes them
            loop.controls[:] = [ControlOutput(u_k, u_ff_k) for u_k, u_ff_k in zip(kept[0], kept[1], strict=True)]
        return done, stop

    def finish_control(self) -> None:
        """After a :data:`~.segment.CONTROL` stop: the group settles that sample from the call's outputs (the rest of its step, in Python)."""
        loop = self.loop
        u, u_ff = self.uu.copy()
        assert self._parts is not None  # noqa: S101 - after run()
        self._parts.finish(loop.builder.scene, loop.states, loop.rows, loop.controls, u, u_ff)


def _verdict_of(policy: Policy, t_k: float, step: Callable[[], None]) -> term.Verdict:
    """Run ``step`` (a policy's step at t_k) and turn what it raises into the run's verdict (None: it returned)."""
    try:
        step()
    except ControlFailure as err:
        return _STATUSES.get(err.status, RunStatus.CONTROL_FAILURE), str(err)
    except RiccatiError as err:  # a user's controller that let a solver error through
        return RunStatus.RICCATI_FAILURE, f"Riccati failure at t = {t_k:.6g} s: {err}"
    except NUMERICAL_ERRORS as exc:
        return RunStatus.NUMERICAL_FAILURE, f"numerical failure in {policy.blame()} at t = {t_k:.6g} s: {type(exc).__name__}: {exc}"
    return None


def simulate(
    agents: Sequence[Agent],
    config: SimulationConfig,
    *,
    world: World | None = None,
    progress: ProgressCallback | None = None,
    recording: Recording | None = None,
    cull: bool | None = None,
    realism: Realism | None = None,
    fused: bool = True,
) -> SimulationResult:
    """Run the team loop and return a :class:`SimulationResult` (never raises for a failed run).

    ``world`` holds obstacles, the responsibility rule and the distance the avoidance terms use;
    the default is no obstacles, every robot yielding to every other, centre distances.
    ``recording`` says what is recorded (:class:`Recording`: full rate where it fits in 1 GB, every
    pair's series up to 32 robots); ``cull`` whether far pairs may go unmeasured (see the module
    docstring; None: when the pair series are not recorded). BLAS is limited to one thread for
    the duration of the loop (scoped; see :func:`sdreapf.blas.single_blas_thread`). A
    ``KeyboardInterrupt`` ends the run with status ``interrupted`` and the samples so far. Raises
    :class:`InputError` for an invalid team (before anything runs). ``fused`` runs the samples in
    compiled segments where the team allows it (:mod:`.segment`: the same run, bit for bit);
    False runs every sample in Python, the reference twin.
    """
    world = world if world is not None else World()
    return run_loop(TeamLoop(agents, config, world, recording if recording is not None else Recording(), cull, realism, fused=fused), progress)


def run_loop(loop: TeamLoop, progress: ProgressCallback | None = None) -> SimulationResult:
    """Drive a :class:`TeamLoop` from its first sample to the end of the run: what :func:`simulate` does once it has made the loop."""
    config = loop.config
    n_steps, dt, every, track, control_every = config.n_steps, config.dt_s, loop.every, loop.track_closest, loop.control_every
    contacts = loop.contacts is not None
    measure, control, record, terminate, advance = loop.measure, loop.control, loop.record, loop.terminate, loop.advance
    report_every = max(1, n_steps // 100)
    status, message = RunStatus.COMPLETED, f"completed {n_steps} steps"
    started = time.perf_counter()
    # Overflow on the way to a divergence is detected by the predicates, not warned about.
    fused = loop.fused
    with single_blas_thread(), np.errstate(over="ignore", invalid="ignore", divide="ignore"), _cyclic_gc_paused():
        try:
            k = 0
            while k <= n_steps:
                stop = MEASURE  # what of sample k is left to do here: all of it, unless a fused segment did part
                if fused is not None and 0 < k < n_steps:
                    # a segment ends at the next sample that reports progress (or before the last sample): progress and Ctrl-C as sample by sample
                    done, stop = fused.run(k, min(n_steps, -(-k // report_every) * report_every + 1))
                    if done:
                        through = k + done - 1
                        if progress is not None and through % report_every == 0:
                            progress(through / n_steps)
                        k += done
                        if stop == END:
                            continue
                t_k = k * dt
                if stop == MEASURE:
                    verdict = measure(k, t_k) or (control(t_k, k) if k % control_every == 0 else None)
                elif stop == CONTROL:
                    verdict = loop.finish_fused_control(t_k)
                else:
                    verdict = None
                if verdict is None:
                    kept = every == 1 or k % every == 0 or k == n_steps
                    before = loop.states if kept else list(loop.states)  # the steppers return new arrays: these stay sample k's
                    if stop == ADVANCE:  # the segment recorded and tracked sample k; its new state was not finite
                        verdict = advance(t_k)
                    else:
                        if kept:
                            record(t_k, loop.states)
                        if track:
                            loop.track(t_k)
                        if contacts:
                            loop.log_contacts(t_k)
                        verdict = terminate(t_k) or (advance(t_k) if k < n_steps else None)
                    if verdict is not None and not kept:  # the last sample reached is always recorded
                        record(t_k, before)
                if verdict is not None:
                    status, message = verdict
                    break
                if progress is not None and k % report_every == 0:
                    progress(k / n_steps)
                k += 1
        except KeyboardInterrupt:
            last = loop.rec.t[loop.rec.filled - 1] if loop.rec.filled else 0.0
            status, message = RunStatus.INTERRUPTED, f"interrupted after t = {last:.6g} s"
    if progress is not None and status is RunStatus.COMPLETED:
        progress(1.0)
    return loop.result(status, message, time.perf_counter() - started, loop.world)
