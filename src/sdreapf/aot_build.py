"""Compile the hot kernels ahead of time (``numba.pycc``) into the extension ``sdreapf._aot_<stamp>``.

Without it, numba compiles the kernels on their first use on a machine (about 30 s on a 2-core
machine, see ``docs/performance.md``); with it, a first run starts at once. ``pip install`` builds
it (``setup.py``; set ``SDREAPF_AOT=0`` to skip); ``python -m sdreapf.aot_build`` rebuilds it in
place, e.g. after editing a kernel in an editable install. The module's name carries the stamp
of the kernel sources (:func:`sdreapf.accel.kernel_sources_stamp`): an extension built from
other sources is never loaded, and the kernels are then compiled on first use as before.

Each export is the same Python function numba compiles just in time, with the one signature the
package calls it with (C-contiguous float64 arrays; ``tests/test_aot.py`` compares both on real
inputs, bit for bit). An ahead-of-time function does not check its argument types: callers pass
only arrays the package made (see :func:`sdreapf.accel.ahead_of_time`).
"""

from __future__ import annotations

import importlib
import os
import sys
from typing import Any

from . import accel
from .accel import export_name, module_name

__all__ = ["EXPORTS", "MODEL_KERNELS", "compiler", "export_name", "extension", "jit_kernel", "main", "module_name"]

MODEL_KERNELS: tuple[tuple[str, str], ...] = (("models.hexarotor_kernels", "HOVER"), ("models.planar_arm_kernels", "ARM"))
"""(module under sdreapf, name) of each model kind's declared :class:`~sdreapf.models.compiled.ModelKernels`:
its RK4 period ``<prefix>_rk4`` is made with the declaration, its SDRE control step ``<prefix>_sdre_step``
by :func:`sdreapf.control.compiled_step.sdre_step_of` and the step of a group of its robots ``<prefix>_sdre_group_step``
by :func:`sdreapf.control.compiled_step.sdre_group_step_of` (all functions of that module by name)."""

# (module under sdreapf, function): what the fast path calls from Python at every step
EXPORTS: tuple[tuple[str, str], ...] = (
    ("models.hexarotor_kernels", "hover_sdre_step"),
    ("models.hexarotor_kernels", "hover_sdre_group_step"),
    ("models.hexarotor_kernels", "hover_rk4"),
    ("models.hexarotor_kernels", "hover_team_rk4"),
    ("models.hexarotor_kernels", "hover_sdc"),
    ("models.hexarotor_kernels", "hover_point"),
    ("models.hexarotor_kernels", "hover_point_team"),
    ("models.hexarotor_kernels", "hover_orca_hover_track"),
    ("models.hexarotor_kernels", "hover_lqr_step"),
    ("models.planar_arm_kernels", "arm_lqr_step"),
    ("models.planar_arm_kernels", "arm_sdre_step"),
    ("models.planar_arm_kernels", "arm_sdre_group_step"),
    ("models.planar_arm_kernels", "arm_rk4"),
    ("models.planar_arm_kernels", "arm_team_rk4"),
    ("models.planar_arm_kernels", "arm_sdc"),
    ("riccati.compiled", "warm_solve"),
    ("avoidance.measure", "_pair_matrices"),
    ("avoidance.measure", "_masked_row_minima"),
    ("avoidance.potentials", "team_q"),
    ("control.orca_lp", "_team"),
    ("control.orca_lp", "_knn"),
    ("models.allocation_kernels", "allocate"),
    ("sim.segment", "hover_hover_team_segment"),
)


def _signatures() -> dict[tuple[str, str], Any]:
    from numba import types

    f8, i8 = types.float64, types.int64
    a1, a2 = types.Array(f8, 1, "C"), types.Array(f8, 2, "C")
    a2_readonly = types.Array(f8, 2, "C", readonly=True)
    i1, c2 = types.Array(i8, 1, "C"), types.Array(types.complex128, 2, "C")
    a3, i2, b1 = types.Array(f8, 3, "C"), types.Array(i8, 2, "C"), types.Array(types.int8, 1, "C")
    # x, p, goal, Q0, weights, coefs, dt, ix, Rinv, Kst, Cst, states, settings, out, K_out, gain_out, u, u_ff, info
    step = i8(a1, a1, a1, a2, a2_readonly, a1, f8, i1, a1, a2, c2, a2, a1, a2, a2, a2, a1, a1, a1)
    # the same stacked over robots (a leading axis), after the robots to step and before their codes
    a3_readonly, c3 = types.Array(f8, 3, "C", readonly=True), types.Array(types.complex128, 3, "C")
    group_step = types.none(i1, a2, a2, a2, a3, a3_readonly, a2, f8, i1, a2, a3, c3, a3, a2, a3, a3, a3, a2, a2, a2, i1)
    rk4 = a1(a1, a1, f8, i8, a1)
    team_rk4 = i8(a2, a2, f8, i8, a2, a2)  # X, U, dt, substeps, P, out (sdreapf.sim.integrators.team_rk4_of)
    sdc = types.UniTuple(a2, 2)(a1, a1)
    # A, B, Q, R, R_validated, ix, Rinv, Kst, Cst, states, settings, out, K_out, gain_out
    warm = types.Tuple((i8, f8, f8, i8, f8))(a2, a2, a2, a2, a2, i1, a1, a2, c2, a2, a1, a2, a2, a2)
    return {
        ("models.hexarotor_kernels", "hover_sdre_step"): step,
        ("models.hexarotor_kernels", "hover_sdre_group_step"): group_step,
        ("models.hexarotor_kernels", "hover_rk4"): rk4,
        ("models.hexarotor_kernels", "hover_team_rk4"): team_rk4,
        ("models.hexarotor_kernels", "hover_sdc"): sdc,
        ("models.hexarotor_kernels", "hover_point"): types.Tuple((a1, a1, a1, a2))(a1, a1),
        # which robots, X, params, P, V, A0, Bp (sdreapf.models.kind.StackedPointReader)
        ("models.hexarotor_kernels", "hover_point_team"): types.none(i1, a2, a2, a2, a2, a2, a3),
        # x, v_star, p, eta_goal, gain, drag, u, u_ff (sdreapf.control.orca_kernels)
        ("models.hexarotor_kernels", "hover_orca_hover_track"): types.none(a1, a1, a1, a1, a2, a1, a1, a1),
        # x, p, goal, gain, u, u_ff (sdreapf.control.lqr_kernels)
        ("models.hexarotor_kernels", "hover_lqr_step"): types.none(a1, a1, a1, a2, a1, a1),
        ("models.planar_arm_kernels", "arm_lqr_step"): types.none(a1, a1, a1, a2, a1, a1),
        ("models.planar_arm_kernels", "arm_sdre_step"): step,
        ("models.planar_arm_kernels", "arm_sdre_group_step"): group_step,
        ("models.planar_arm_kernels", "arm_rk4"): rk4,
        ("models.planar_arm_kernels", "arm_team_rk4"): team_rk4,
        ("models.planar_arm_kernels", "arm_sdc"): sdc,
        ("riccati.compiled", "warm_solve"): warm,
        ("avoidance.measure", "_pair_matrices"): types.none(a2, a2, a2, a2, a1),
        ("avoidance.measure", "_masked_row_minima"): types.none(a2, a2, a2, a1),
        # rows, nearest, closing, obstacle, obstacle closing, laws, against, coefs, q, guards (sdreapf.avoidance.weights.TeamCoefficients)
        ("avoidance.potentials", "team_q"): i8(i1, a1, a1, a1, a1, a3, i2, a2, a2, i2),
        # positions, velocities, preferred, radii, max_speed, responsibility, neighbors, obstacle_centres, obstacle_radii,
        # obstacle_responsibility, neighbor_dist, time_horizon, time_step, head_on, out, status
        ("control.orca_lp", "_team"): types.none(a2, a2, a2, a1, a1, a2, i2, a3, a1, f8, f8, f8, f8, i8, a2, b1),
        ("control.orca_lp", "_knn"): types.none(a2, f8, i2),  # positions, neighbor_dist, out
        ("models.allocation_kernels", "allocate"): a1(a1, a2),  # u (6,), table (15, 6) -> rotor thrusts (6,)
        ("sim.segment", "hover_hover_team_segment"): _segment_signature(types),
    }


def _segment_signature(types: Any) -> Any:
    """The signature of a fused team segment (:func:`sdreapf.sim.segment._segment`, in its argument order)."""
    f8, i8, b = types.float64, types.int64, types.boolean
    a1, a2, a3 = (types.Array(f8, d, "C") for d in (1, 2, 3))
    i1, i2, j2 = types.Array(i8, 1, "C"), types.Array(i8, 2, "C"), types.Array(types.int32, 2, "C")
    a3_readonly, c3 = types.Array(f8, 3, "C", readonly=True), types.Array(types.complex128, 3, "C")
    loop = (i8, i8, i8, i8, f8, f8, i8)  # k0, k_end, every, r0, dt, 1/dt, substeps
    plant = (a2, a2, a2, a2)  # X, W0, W1, P
    scene = (a2,) * 9 + (a1,) * 5  # points, centre, surface (twice), radius sums, mask, masked; nearest, closing, obstacle, obstacle closing, closest
    b2 = types.Array(b, 2, "C")
    rule = (i8, a2, b2, b2, f8, f8, b2, a1)  # kind, goal points, close, lower, range, hysteresis, yields, goal distances
    flags = (b, b, f8, f8, b, i8)  # centre distance, closing speeds, contact and collision distances, track, record mode
    # the group's step arguments after the states (p, goal, Q0, weights, coefs, dt, ix, Rinv, Kst, Cst, states, settings, out, K_out, gain_out)
    group = (a2, a2, a3, a3_readonly, a2, f8, i1, a2, a3, c3, a3, a2, a3, a3, a3)
    # rows, laws, against, q, guards, u, u_ff, info, codes, residual slots, ratio limits, maxima, guard sums, channels
    team = (i1, a3, i2, a2, i2, a2, a2, a2, i1, i1, a1, a2, i2, a2)
    record = (a1, a3, a3, a3, a3, a3, i1, i1, a2, a2, types.Array(types.int8, 2, "C"), a2, a2, j2, j2)
    return types.none(*loop, *plant, *scene, *rule, *flags, *group, *team, *record, a1, types.Tuple(()), i1)  # best, no filter's arguments, result


def compiler() -> Any:
    """A ``numba.pycc.CC`` with every export of :data:`EXPORTS` (the Python functions behind the JIT kernels)."""
    from numba.pycc import CC

    cc = CC(module_name(), source_module=sys.modules[__name__])
    cc.verbose = False
    signatures = _signatures()
    for module, function in EXPORTS:
        cc.export(export_name(module, function), signatures[(module, function)])(jit_kernel(module, function).py_func)
    return cc


def jit_kernel(module: str, function: str) -> Any:
    """The just-in-time kernel an export is compiled from: ``sdreapf.<module>``'s kernel made from ``function``.

    Found among the kernels :mod:`sdreapf.accel` made (:func:`sdreapf.accel.kernel`), so a
    compiled copy that is no module attribute (``control.orca_lp``'s ``_team`` and ``_knn``,
    whose helpers are bound to compiled copies; the models' generated RK4 periods and SDRE
    steps, see :data:`MODEL_KERNELS`) is exported as the package runs it.
    """
    importlib.import_module(f"{__package__}.{module}")
    _generate_model_steps()
    return accel.kernel(f"{__package__}.{module}", function)


def _generate_model_steps() -> None:
    """Make the SDRE control step, group step and team RK4 of every kind in :data:`MODEL_KERNELS` (once: they are kept)."""
    steps = importlib.import_module(f"{__package__}.control.compiled_step")
    integrators = importlib.import_module(f"{__package__}.sim.integrators")
    lqr = importlib.import_module(f"{__package__}.control.lqr_kernels")
    for module, name in MODEL_KERNELS:
        kernels = vars(importlib.import_module(f"{__package__}.{module}"))[name]
        steps.sdre_step_of(kernels)
        steps.sdre_group_step_of(kernels)
        integrators.team_rk4_of(kernels)
        lqr.lqr_step_of(kernels)
    # the fused team segment of hexarotor teams flying the hover plant (sdreapf.sim.segment)
    hover = vars(importlib.import_module(f"{__package__}.models.hexarotor_kernels"))["HOVER"]
    importlib.import_module(f"{__package__}.sim.segment").segment_kernel_of(hover, hover)
    # ORCA's hover tracker: the hexarotor's only
    importlib.import_module(f"{__package__}.control.orca_kernels").hover_tracker_of(
        vars(importlib.import_module(f"{__package__}.models.hexarotor_kernels"))["HOVER"]
    )


def extension() -> Any:
    """The setuptools extension of :func:`compiler` (optional: a failed build leaves the JIT kernels)."""
    return compiler().distutils_extension(optional=True)


def main() -> None:
    """Rebuild the extension next to this file and remove extensions of other sources."""
    import glob
    import time

    started = time.perf_counter()
    cc = compiler()
    here = os.path.dirname(os.path.abspath(__file__))
    cc.output_dir = here
    cc.compile()
    for old in glob.glob(os.path.join(here, "_aot_*")):
        if not os.path.basename(old).startswith(cc.name + "."):
            os.remove(old)
    print(f"built {os.path.join(here, cc.output_file)} in {time.perf_counter() - started:.1f} s")


if __name__ == "__main__":
    main()
