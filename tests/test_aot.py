"""The ahead-of-time compiled kernels (sdreapf.aot_build): the same bits as the just-in-time ones, nothing left to compile.

The extension is built by ``pip install`` (setup.py) or ``python -m sdreapf.aot_build``. Tests that
need it are skipped when it is not installed for the current sources; the build spec is always checked.
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from sdreapf import accel, aot_build

needs_aot = pytest.mark.skipif(accel.aot_module() is None, reason="ahead-of-time kernels not built for these sources (python -m sdreapf.aot_build)")


@pytest.mark.skipif(not accel.AVAILABLE, reason="needs numba")
def test_every_export_names_a_jit_kernel_once():
    from numba.core.registry import CPUDispatcher

    names = [aot_build.export_name(m, f) for m, f in aot_build.EXPORTS]
    assert len(set(names)) == len(names)
    for module, function in aot_build.EXPORTS:
        kernel = aot_build.jit_kernel(module, function)  # a module's kernel, or a compiled copy (orca_lp)
        assert isinstance(accel.dispatcher(kernel), CPUDispatcher)
        assert kernel.py_func.__module__ == f"sdreapf.{module}" and kernel.py_func.__name__ == function
    assert set(aot_build._signatures()) == set(aot_build.EXPORTS)
    assert aot_build.module_name() == "_aot_" + accel.kernel_sources_stamp().hex()[:16]
    # every declared model kind's generated RK4 period and SDRE step are exported as functions of its module
    for module, name in aot_build.MODEL_KERNELS:
        kernels = getattr(importlib.import_module(f"sdreapf.{module}"), name)
        assert kernels.module == f"sdreapf.{module}"
        derived = ("rk4", "sdre_step", "sdre_group_step")
        assert {(module, f"{kernels.prefix}_{d}") for d in derived} <= set(aot_build.EXPORTS)


def _controller_state(name: str):
    """A controller of ``name`` two samples in, with its kernel's arguments (copies of the warm state)."""
    from sdreapf.config.scenario import build, load_scenario
    from sdreapf.sim import simulate as sim

    built = build(load_scenario(name, ["simulation.t_final_s=0.01"]))
    loop = sim.TeamLoop(built.agents, built.config, built.world, sim.Recording(), None)
    for k in range(3):
        assert loop.measure(k, k * built.config.dt_s) is None and loop.control(k * built.config.dt_s) is None
        loop.advance(k * built.config.dt_s)
    controller = built.agents[0].controller
    return controller, loop.states[0], built.agents[0].plant


def _step_args(c, x):
    w = c._warm_state()
    warm = [a.copy() for a in (w.ix, w.Rinv, w.Kst, w.Cst, w.states, w.settings, w.out, w.K_out, w.gain_out)]
    return [x, c._kernel_params, c._goal_c, c._Q0_c, c._diagonal, c._coefs, c._dt_or_0, *warm, np.empty(c._m), np.empty(c._m), np.empty(5)]


@needs_aot
@pytest.mark.parametrize(("scenario", "module", "name"), [("paper-uav", "hexarotor_kernels", "HOVER"), ("paper-arms-2", "planar_arm_kernels", "ARM")])
def test_ahead_of_time_step_and_rk4_give_the_jit_bits(scenario, module, name):
    from sdreapf.control.compiled_step import sdre_step_of

    kernels = getattr(importlib.import_module(f"sdreapf.models.{module}"), name)
    step = sdre_step_of(kernels)
    controller, x, plant = _controller_state(scenario)
    assert step.entry is not step.kernel and controller._kernel is step.entry
    jit_args, aot_args = _step_args(controller, x), _step_args(controller, x)
    assert step.kernel(*jit_args) == step.entry(*aot_args) == 0
    for a, b in zip(jit_args, aot_args, strict=True):
        assert np.array_equal(a, b)  # every output buffer and the warm state alike
    p = controller._kernel_params
    assert kernels.rk4_entry is not kernels.rk4 and kernels.sdc_entry is not kernels.sdc
    u = jit_args[-3]
    assert np.array_equal(kernels.rk4(x, u, 1e-3, 2, p), kernels.rk4_entry(x, u, 1e-3, 2, p))
    for a, b in zip(kernels.sdc(x, p), kernels.sdc_entry(x, p), strict=True):
        assert np.array_equal(a, b)


@needs_aot
def test_ahead_of_time_warm_solve_gives_the_jit_bits():
    from sdreapf.riccati import compiled

    controller, x, plant = _controller_state("paper-uav")
    solver = controller.solver
    A, B = plant.sdc(x)
    Q, R = controller.weight.assemble(controller._coefs), controller.R
    outs = []
    for kernel in (compiled.warm_solve, compiled.warm_solve_entry):
        w = solver.compiled_warm_state()
        warm = [a.copy() for a in (w.ix, w.Rinv, w.Kst, w.Cst, w.states, w.settings, w.out, w.K_out, w.gain_out)]
        outs.append((kernel(A, B, Q, R, solver._R, *warm), warm))
    (code_a, warm_a), (code_b, warm_b) = outs
    assert code_a == code_b and code_a[0] == compiled.OK
    assert all(np.array_equal(a, b) for a, b in zip(warm_a, warm_b, strict=True))


def _orca_team(n: int, seed: int):
    """A crowded team (some robots' LPs infeasible: the 4-D fallback) with two static spheres, as ``team_velocities`` passes it."""
    from sdreapf.control import orca_lp

    rng = np.random.default_rng(seed)
    positions = rng.uniform(-1.5, 1.5, (n, 3))
    velocities, preferred = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    radii, max_speed = np.full(n, 0.325), rng.uniform(0.5, 2.0, n)
    responsibility = np.full((n, n), 0.5)
    neighbors = orca_lp.neighbor_table(positions, 2.0, 6, compiled=False)
    obstacle_centres = np.ascontiguousarray(np.broadcast_to([[0.0, 0.0, 0.0], [1.0, -0.5, 0.2]], (n, 2, 3)))
    obstacle_radii = np.array([0.4, 0.3])
    return [positions, velocities, preferred, radii, max_speed, responsibility, neighbors, obstacle_centres, obstacle_radii, 1.0, 2.0, 2.0, 0.01, 1]


@needs_aot
@pytest.mark.parametrize("seed", [0, 1])
def test_ahead_of_time_orca_kernels_give_the_jit_bits(seed):
    aot = accel.aot_module()
    team, knn = (accel.dispatcher(aot_build.jit_kernel("control.orca_lp", name)) for name in ("_team", "_knn"))
    args = _orca_team(40, seed)
    outs = []
    for kernel in (team, getattr(aot, aot_build.export_name("control.orca_lp", "_team"))):
        out, status = np.empty((40, 3)), np.zeros(40, dtype=np.int8)
        kernel(*args, out, status)
        outs.append((out, status))
    (out_jit, status_jit), (out_aot, status_aot) = outs
    assert np.array_equal(out_jit, out_aot) and np.array_equal(status_jit, status_aot)
    assert set(status_jit.tolist()) == {0, 1}  # both the LP and its fallback ran
    from sdreapf.control import orca_lp

    reference = orca_lp.neighbor_table(args[0], 1.0, 4, compiled=False)
    counts = (reference >= 0).sum(axis=1)
    assert counts.max() == 4 and counts.min() < 4  # full rows and padded ones
    for kernel in (knn, getattr(aot, aot_build.export_name("control.orca_lp", "_knn"))):
        table = np.zeros((40, 4), dtype=np.int64)
        kernel(args[0], 1.0, table)
        assert np.array_equal(table, reference)


@needs_aot
def test_model_entry_points_accept_what_a_user_passes():
    """Lists, float32 and strided arrays reach an ahead-of-time export only as C-contiguous float64."""
    from sdreapf.models.hexarotor import HexarotorHover

    fast, reference = HexarotorHover(), HexarotorHover(compiled=False)
    x = np.linspace(-0.3, 0.4, 12)
    for given in (x.tolist(), x.astype(np.float32), np.repeat(x, 2)[::2]):
        for a, b in zip(fast.sdc(given), reference.sdc(np.asarray(given, dtype=np.float64)), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    step = fast.compiled_rk4
    u = [1.0, 0.0, 20.0, 0.0, 0.0, 0.0]
    assert np.array_equal(step(x.tolist(), u, 1e-3, 1), step(x, np.array(u), 1e-3, 1))


_NOTHING_TO_COMPILE = """
import json, sys
from sdreapf import accel
from sdreapf.config.scenario import load_scenario
from sdreapf.experiments.runner import warm_up_kernels
assert accel.aot_module() is not None
for name, overrides in (("paper-uav", []), ("paper-arms-2", []), ("circle-swap", []), ("circle-swap", ['controller.kind="orca"'])):
    warm_up_kernels(load_scenario(name, overrides))
numba_imported = "numba" in sys.modules  # no just-in-time kernel was needed, so numba was never imported
from numba.core.registry import CPUDispatcher
compiled = [f"{n}.{k}" for n, m in list(sys.modules.items()) if n.startswith("sdreapf") for k, v in vars(m).items()
            if isinstance(v, CPUDispatcher) and v.signatures and v.__module__ == n]
print(json.dumps([numba_imported, compiled]))
"""


@needs_aot
def test_with_the_extension_a_first_run_compiles_nothing(tmp_path):
    """An empty numba cache (a fresh machine): the paper's scenarios and a team load no just-in-time kernel."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty-cache")}
    done = subprocess.run([sys.executable, "-c", _NOTHING_TO_COMPILE], capture_output=True, text=True, timeout=600, check=False, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout.strip().splitlines()[-1]) == [False, []]


def test_the_extension_is_not_used_when_switched_off():
    code = "from sdreapf import accel; print(accel.aot_module() is None)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True, env={**os.environ, "SDREAPF_AOT": "0"})
    assert done.stdout.strip() == "True"


def _group_args(scenario: str):
    """The arguments of a scenario's SDRE group step three samples in (copies of every array)."""
    from sdreapf.config.scenario import build, load_scenario
    from sdreapf.sim import simulate as sim

    built = build(load_scenario(scenario, ["simulation.t_final_s=0.01"]))
    loop = sim.TeamLoop(built.agents, built.config, built.world, sim.Recording(), None)
    for k in range(3):
        assert loop.measure(k, k * built.config.dt_s) is None and loop.control(k * built.config.dt_s) is None
        loop.advance(k * built.config.dt_s)
    group = built.agents[0].policy
    N = len(group.controllers)
    x = np.stack(loop.states)
    fixed = [group._params, group._goals, group._Q0]
    outputs = [np.zeros((N, group._m)), np.zeros((N, group._m)), np.zeros((N, 5)), np.zeros(N, dtype=np.int64)]
    args = [np.arange(N, dtype=np.int64), x, *(a.copy() for a in fixed), group._weights, group._coefs.copy(), group._dt]
    return [*args, *(a.copy() for a in group._stacked), *outputs]


@needs_aot
@pytest.mark.parametrize(("scenario", "module", "name"), [("paper-uav", "hexarotor_kernels", "HOVER"), ("paper-arms-2", "planar_arm_kernels", "ARM")])
def test_ahead_of_time_group_step_gives_the_jit_bits(scenario, module, name):
    from sdreapf.control.compiled_step import sdre_group_step_of

    kernels = getattr(importlib.import_module(f"sdreapf.models.{module}"), name)
    step = sdre_group_step_of(kernels)
    assert step.entry is not step.kernel
    jit_args, aot_args = _group_args(scenario), _group_args(scenario)
    step.kernel(*jit_args)
    step.entry(*aot_args)
    assert np.all(jit_args[-1] == 0)  # every robot's warm solve was accepted
    for a, b in zip(jit_args, aot_args, strict=True):
        assert np.array_equal(a, b)  # outputs, codes and the stacked warm state alike


@needs_aot
def test_ahead_of_time_fused_segment_gives_the_jit_run():
    """paper-uav with the exported fused segment and with its just-in-time kernel: the same run, bit for bit."""
    from sdreapf.config.scenario import build, load_scenario
    from sdreapf.models.hexarotor_kernels import HOVER
    from sdreapf.sim import segment

    from .helpers import assert_same_run

    exported = segment.segment_kernel_of(HOVER, HOVER)
    jitted = accel.dispatcher(accel.kernel("sdreapf.sim.segment", "hover_hover_team_segment"))
    assert exported is not jitted

    def run():
        return build(load_scenario("paper-uav", ["simulation.t_final_s=0.5"])).simulate()

    ours = run()
    segment._generated[(HOVER, HOVER)] = jitted
    try:
        theirs = run()
    finally:
        segment._generated[(HOVER, HOVER)] = exported
    assert_same_run(ours, theirs)
