"""The models' compiled kernels as they declare them: named parameters, the derived RK4 period and SDRE step, the layers."""

from __future__ import annotations

import ast
import dataclasses
import pathlib

import numpy as np
import pytest

from sdreapf import accel, rk4
from sdreapf.avoidance.potentials import AvoidanceLaw
from sdreapf.avoidance.weights import StateWeight
from sdreapf.control.compiled_step import sdre_step_of
from sdreapf.control.sdre import SDREController, compiled_step_of
from sdreapf.models import hexarotor_kernels, planar_arm_kernels
from sdreapf.models.base import ModelCapabilities
from sdreapf.models.compiled import ParameterLayout
from sdreapf.models.hexarotor import HexarotorHover, HexarotorParams, HexarotorRigidBody
from sdreapf.models.planar_arm import GravityTreatment, PlanarArm, PlanarArmParams
from sdreapf.riccati import FastCareSolver

needs_numba = pytest.mark.skipif(not accel.AVAILABLE, reason="numba not installed")
SOURCE = pathlib.Path(accel.__file__).parent


@needs_numba
def test_the_hexarotor_kernel_parameters_are_the_params_fields_they_are_named_after():
    params = HexarotorParams(mass_kg=1.7, drag_kg_per_s=(0.1, 0.2, 0.3), inertia_kg_m2=(1e-2, 2e-2, 3e-2), gravity_m_s2=9.7)
    bound = HexarotorHover(params).compiled_kernels
    assert bound is not None and bound.kernels is hexarotor_kernels.HOVER
    fields = dataclasses.asdict(params)
    names = bound.kernels.parameters.names
    assert len(names) == len(bound.params) == 8
    for value, name in zip(bound.params, names, strict=True):
        field, _, index = name.partition("[")
        assert value == (fields[field][int(index.rstrip("]"))] if index else fields[field]), name
    # every physical parameter the dynamics use is in the vector, each entry once
    assert {name.partition("[")[0] for name in names} == {"mass_kg", "gravity_m_s2", "drag_kg_per_s", "inertia_kg_m2"}


@needs_numba
@pytest.mark.parametrize("treatment", list(GravityTreatment))
def test_the_arm_kernel_parameters_are_the_named_quantities_of_its_params(treatment):
    params = PlanarArmParams(link_lengths_m=(0.6, 0.4), masses_kg=(4.0, 2.5), com_distances_m=(0.25, 0.15), inertias_kg_m2=(0.2, 0.05), gravity_m_s2=9.7)
    arm = PlanarArm(params, treatment, 0.07, np.array([0.4, -0.7, 0.0, 0.0]))
    bound = arm.compiled_kernels
    assert bound is not None and bound.kernels is planar_arm_kernels.ARM
    (a1, _), (m1, m2), (l1, l2), (I1, I2), g = params.link_lengths_m, params.masses_kg, params.com, params.inertias, params.gravity_m_s2
    expected = {
        "inertia_sum_kg_m2": I1 + I2 + m1 * l1**2 + m2 * (a1**2 + l2**2),
        "coupling_kg_m2": m2 * a1 * l2,
        "inertia_outer_kg_m2": I2 + m2 * l2**2,
        "gravity_inner_N_m": (m1 * l1 + m2 * a1) * g,
        "gravity_outer_N_m": m2 * l2 * g,
        "sdc_gravity": 1.0 if treatment is GravityTreatment.SDC else 0.0,
        "sdc_guard_rad": 0.07,
        "goal_theta1_rad": 0.4,
        "goal_theta2_rad": -0.7,
        "mean_value_gravity": 1.0 if treatment is GravityTreatment.MEAN_VALUE else 0.0,
    }
    named = dict(zip(bound.kernels.parameters.names, bound.params.tolist(), strict=True))
    assert named == pytest.approx(expected, rel=1e-15, abs=0)
    # the names say what the model's own mechanics use: M(q) and g(q) from them
    q = np.array([0.3, -1.1])
    c2 = np.cos(q[1])
    k0, k1, k2 = named["inertia_sum_kg_m2"], named["coupling_kg_m2"], named["inertia_outer_kg_m2"]
    np.testing.assert_allclose(arm.mass_matrix(q), [[k0 + 2 * k1 * c2, k2 + k1 * c2], [k2 + k1 * c2, k2]], rtol=1e-14)
    w1, w2 = named["gravity_inner_N_m"], named["gravity_outer_N_m"]
    np.testing.assert_allclose(arm.gravity_vector(q), [w1 * np.cos(q[0]) + w2 * np.cos(q[0] + q[1]), w2 * np.cos(q[0] + q[1])], rtol=1e-14)


def test_a_parameter_layout_takes_every_entry_by_name_and_nothing_else():
    layout = ParameterLayout(("mass_kg", "drag[0]", "drag[1]", "gain"))
    np.testing.assert_array_equal(layout.vector(mass_kg=2.0, drag=(0.1, 0.2), gain=3), [2.0, 0.1, 0.2, 3.0])
    assert layout.index("gain") == 3 and layout.start("drag", 2) == 1 and len(layout) == 4
    with pytest.raises(ValueError, match=r"missing: \['gain'\], unknown: \[\]"):
        layout.vector(mass_kg=2.0, drag=(0.1, 0.2))
    with pytest.raises(ValueError, match=r"missing: \[\], unknown: \['drag\[2\]'\]"):
        layout.vector(mass_kg=2.0, drag=(0.1, 0.2, 0.3), gain=1.0)
    with pytest.raises(ValueError, match="not consecutive"):
        ParameterLayout(("drag[0]", "mass_kg", "drag[1]")).start("drag", 2)
    with pytest.raises(ValueError, match="repeat"):
        ParameterLayout(("a", "a"))


@needs_numba
def test_the_hover_feedforward_kernel_matches_the_model():
    reference = HexarotorHover(HexarotorParams(mass_kg=1.4), compiled=False)
    bound = HexarotorHover(HexarotorParams(mass_kg=1.4)).compiled_kernels
    assert bound is not None
    rng = np.random.default_rng(4)
    for _ in range(20):
        x = rng.normal(size=12)
        u_ff = np.full(6, np.nan)
        hexarotor_kernels.hover_feedforward(x, bound.params, u_ff)
        np.testing.assert_allclose(u_ff, reference.feedforward(x), rtol=1e-13, atol=1e-13)


@needs_numba
@pytest.mark.parametrize(("kernels", "n", "m"), [(hexarotor_kernels.HOVER, 12, 6), (planar_arm_kernels.ARM, 4, 2)], ids=["hover", "arm"])
def test_the_compiled_rk4_period_is_the_reference_period_bit_for_bit(kernels, n, m):
    """With the same compiled f, the compiled period and the Python reference do the same operations in the same order."""
    model = HexarotorHover() if n == 12 else PlanarArm(gravity=GravityTreatment.SDC)
    bound = model.compiled_kernels
    assert bound is not None and bound.kernels is kernels
    rng = np.random.default_rng(7)
    for substeps in (1, 2, 5):
        x = rng.normal(scale=0.5, size=n)
        u = rng.normal(scale=3.0, size=m)
        want = rk4.rk4_period(bound.f, x, u, 1e-3, substeps)
        assert np.array_equal(kernels.rk4(x, u, 1e-3, substeps, bound.params), want)
        assert np.array_equal(model.compiled_rk4(x, u, 1e-3, substeps), want)  # type: ignore[misc]
    # the reference period is the reference step repeated
    f = bound.f
    assert np.array_equal(rk4.rk4_period(f, x, u, 2e-3, 2), rk4.rk4_step(f, rk4.rk4_step(f, x, u, 1e-3), u, 1e-3))


@needs_numba
def test_the_sdre_step_is_generated_once_per_kind_and_named_in_the_declaring_module():
    step = sdre_step_of(hexarotor_kernels.HOVER)
    assert sdre_step_of(hexarotor_kernels.HOVER) is step and sdre_step_of(planar_arm_kernels.ARM) is not step
    function = accel.python_function(step.kernel)
    assert (function.__module__, function.__name__) == (hexarotor_kernels.__name__, "hover_sdre_step")
    assert accel.dispatcher(accel.kernel(hexarotor_kernels.__name__, "hover_sdre_step")) is accel.dispatcher(step.kernel)
    # one step for every model of the kind, whatever its parameters
    light, heavy = compiled_step_of(HexarotorHover()), compiled_step_of(HexarotorHover(HexarotorParams(mass_kg=3.0)))
    assert light is not None and heavy is not None and light[0] is heavy[0] is step.entry
    assert light[1][0] == 1.2 and heavy[1][0] == 3.0


@needs_numba
def test_the_controller_takes_the_compiled_step_only_from_a_compiled_model_and_a_compiled_solver():
    def controller(model, solver):
        weight = StateWeight(np.eye(12), AvoidanceLaw(), np.ones(12))
        return SDREController(model, np.zeros(12), weight, np.ones(6), solver=solver)

    assert controller(HexarotorHover(), FastCareSolver())._kernel is not None
    assert controller(HexarotorHover(compiled=False), FastCareSolver())._kernel is None
    assert controller(HexarotorHover(), FastCareSolver(compiled=False))._kernel is None


def test_with_compiled_switches_only_the_kernels():
    arm = PlanarArm(PlanarArmParams(masses_kg=(3.0, 2.0)), GravityTreatment.SDC, 0.1, np.array([0.2, 0.1, 0.0, 0.0]))
    off = arm.with_compiled(False)
    assert not off.uses_compiled_kernels and off.compiled_kernels is None and off.compiled_rk4 is None
    assert (off.params, off.gravity, off.sdc_guard_rad) == (arm.params, arm.gravity, arm.sdc_guard_rad) and np.array_equal(off.goal, arm.goal)
    assert off.with_compiled(True).uses_compiled_kernels is accel.AVAILABLE
    hover = HexarotorHover(HexarotorParams(mass_kg=2.0))
    assert not hover.with_compiled(False).uses_compiled_kernels and hover.with_compiled(False).params == hover.params
    assert hover.with_compiled(False).with_compiled(True).uses_compiled_kernels is accel.AVAILABLE
    rigid = HexarotorRigidBody()
    assert rigid.with_compiled(True) is rigid and rigid.compiled_kernels is None and rigid.compiled_rk4 is None

    class Declares(ModelCapabilities):
        pass

    plain = Declares()
    assert plain.with_compiled(True) is plain and plain.compiled_kernels is None


def _imported_modules(path: pathlib.Path) -> set[str]:
    """Absolute names of the package modules a file imports (from-imports resolved against its package)."""
    package = ["sdreapf", *path.relative_to(SOURCE).parent.parts]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            target = ".".join([*base, *(node.module.split(".") if node.module else [])])
            found |= {f"{target}.{alias.name}" for alias in node.names} | {target}
        elif isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
    return found


def test_the_models_import_nothing_from_the_solvers_or_the_controllers():
    for path in sorted((SOURCE / "models").glob("*.py")):
        above = {name for name in _imported_modules(path) if name.startswith(("sdreapf.riccati", "sdreapf.control"))}
        assert above == set(), f"{path.name} imports {above}"
    # the bottom layer: accel (and the ahead-of-time build it never reads), the RK4 written once
    for low in ("accel.py", "rk4.py"):
        imported = {name for name in _imported_modules(SOURCE / low) if name.startswith("sdreapf")}
        assert all(name.startswith(("sdreapf.accel", "sdreapf.errors")) for name in imported), (low, imported)


@needs_numba
def test_the_compiled_hover_point_reader_is_the_analytic_point_dynamics():
    # the reader APF-force, CBF-QP and ORCA call at every step: the kernel against its numpy twin
    from sdreapf.models.hexarotor import HexarotorKind, hover_point_dynamics

    params = HexarotorParams()
    design = HexarotorHover(params)
    reader = HexarotorKind(params).point_reader(design)
    rng = np.random.default_rng(7)
    scale = np.array([5, 5, 5, 0.5, 0.5, 3, 3, 3, 3, 2, 2, 2], dtype=float)
    for _ in range(200):
        x = rng.normal(size=12) * scale
        got, want = reader(x), hover_point_dynamics(params, x)
        for a, b in ((got.p, want.p), (got.v, want.v), (got.a0, want.a0), (got.Bp, want.Bp)):
            # BLAS products on both sides; another build may round the last bit differently
            np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13 * (1.0 + np.abs(b).max()))
    x = rng.normal(size=12) * scale
    assert reader(x).p is not reader(x).p  # fresh arrays: a caller may keep them
    assert HexarotorKind(params).point_reader(HexarotorHover(params, compiled=False))(x).a0 == pytest.approx(hover_point_dynamics(params, x).a0)
