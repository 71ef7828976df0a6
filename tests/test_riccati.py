"""Riccati layer: analytic references, residual and stability, typed errors."""

import numpy as np
import pytest
import scipy.linalg as sla

from sdreapf.errors import RiccatiError, RiccatiFailure
from sdreapf.riccati.core import RiccatiChecks, ScipyCareSolver, normalized_residual, solve_care


def random_stabilizable(rng, n, m):
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    L = rng.normal(size=(n, n))
    Q = L @ L.T + 1e-3 * np.eye(n)
    M = rng.normal(size=(m, m))
    R = M @ M.T + 0.1 * np.eye(m)
    return A, B, Q, R


@pytest.mark.parametrize("q, r", [(4.0, 1.0), (1.0, 0.01), (0.5, 3.0)])
def test_scalar_integrator_known_solution(q, r):
    # x' = u: K = sqrt(q r), gain = sqrt(q / r), closed-loop pole -sqrt(q / r).
    res = solve_care([[0.0]], [[1.0]], [[q]], [[r]])
    assert res.K[0, 0] == pytest.approx(np.sqrt(q * r), rel=1e-12)
    assert res.gain[0, 0] == pytest.approx(np.sqrt(q / r), rel=1e-12)
    assert res.spectral_abscissa == pytest.approx(-np.sqrt(q / r), rel=1e-12)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("n, m", [(2, 1), (4, 2), (12, 6)])
def test_random_pairs_residual_and_stability(seed, n, m):
    rng = np.random.default_rng(seed)
    A, B, Q, R = random_stabilizable(rng, n, m)
    res = solve_care(A, B, Q, R)
    assert res.residual <= 1e-10
    assert normalized_residual(A, B, Q, R, res.K) == pytest.approx(res.residual, abs=1e-14)
    assert np.max(np.linalg.eigvals(A - B @ res.gain).real) < 0
    assert np.allclose(res.K, res.K.T)
    assert np.linalg.eigvalsh(res.K).min() > -1e-9 * np.abs(res.K).max()
    np.testing.assert_allclose(res.gain, np.linalg.solve(R, B.T @ res.K), rtol=1e-10, atol=1e-12)


def test_agrees_with_scipy():
    rng = np.random.default_rng(42)
    A, B, Q, R = random_stabilizable(rng, 6, 3)
    np.testing.assert_allclose(solve_care(A, B, Q, R).K, sla.solve_continuous_are(A, B, Q, R), rtol=1e-9, atol=1e-11)


def test_unstabilizable_pair_raises_typed_error():
    # Mode x2' = x2 is unstable and not reached by u.
    A = np.array([[0.0, 0.0], [0.0, 1.0]])
    B = np.array([[1.0], [0.0]])
    with pytest.raises(RiccatiError) as info:
        solve_care(A, B, np.eye(2), np.eye(1))
    assert info.value.reason is RiccatiFailure.NOT_STABILIZABLE


def test_undetectable_axis_mode_is_rejected_not_returned():
    # Q = 0 with a marginally stable mode: SciPy returns X = 0 silently; the checks must reject it.
    A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(RiccatiError) as info:
        solve_care(A, B, np.zeros((2, 2)), np.eye(1))
    assert info.value.reason in (RiccatiFailure.CLOSED_LOOP_UNSTABLE, RiccatiFailure.HAMILTONIAN_AXIS_EIGENVALUES)


@pytest.mark.parametrize(
    "args, reason",
    [
        ((np.array([[np.nan]]), [[1.0]], [[1.0]], [[1.0]]), RiccatiFailure.NON_FINITE_INPUT),
        (([[0.0]], [[1.0]], [[1.0]], [[-1.0]]), RiccatiFailure.R_NOT_POSITIVE_DEFINITE),
        ((np.zeros((2, 2)), np.ones((3, 1)), np.eye(2), np.eye(1)), RiccatiFailure.BAD_SHAPE),
    ],
)
def test_bad_problems_raise_with_reason(args, reason):
    with pytest.raises(RiccatiError) as info:
        solve_care(*args)
    assert info.value.reason is reason


def test_integer_input_is_cast_to_float64():
    res = solve_care(np.zeros((1, 1), dtype=np.uint8), np.ones((1, 1), dtype=np.uint8), np.full((1, 1), 4, dtype=np.uint8), np.ones((1, 1), dtype=np.uint8))
    assert res.K.dtype == np.float64
    assert res.K[0, 0] == pytest.approx(2.0)


def test_tight_residual_tolerance_is_enforced():
    rng = np.random.default_rng(3)
    A, B, Q, R = random_stabilizable(rng, 4, 2)
    solver = ScipyCareSolver(RiccatiChecks(residual_tol=1e-300))
    with pytest.raises(RiccatiError) as info:
        solver.solve(A, B, Q, R)
    assert info.value.reason is RiccatiFailure.RESIDUAL_TOO_LARGE


def test_solve_care_doctest():
    import doctest

    import sdreapf.riccati.core

    assert doctest.testmod(sdreapf.riccati.core).failed == 0


def test_blas_limit_is_one_inside_and_restored_outside():
    from threadpoolctl import threadpool_info, threadpool_limits

    from sdreapf.blas import single_blas_thread

    def blas_threads():
        return [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]

    if not blas_threads():
        pytest.skip("no BLAS library visible to threadpoolctl")
    with threadpool_limits(limits=2, user_api="blas"):  # the caller's own setting
        before = blas_threads()
        with single_blas_thread():
            assert set(blas_threads()) == {1}
        assert blas_threads() == before


def test_simulate_runs_with_one_blas_thread_and_restores():
    from threadpoolctl import threadpool_info

    from sdreapf import build, load_scenario, simulate

    seen = []
    built = build(load_scenario("paper-uav", ["simulation.t_final_s=0.002"]))
    plant_f = built.agents[0].plant.f
    before = [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]

    class Spy:
        def __getattr__(self, name):
            return getattr(built.agents[0].plant, name)

        def f(self, x, u):
            seen.append({p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"})
            return plant_f(x, u)

        compiled_rk4 = None

    import dataclasses

    from sdreapf.sim.config import Agent

    spy_agent = Agent("uav1", Spy(), built.agents[0].controller, built.agents[0].x0)
    simulate([spy_agent, dataclasses.replace(built.agents[1], policy=None)], built.config)  # each on its own (built, they share a group policy)
    if before:
        assert seen and all(s == {1} for s in seen)
        assert [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"] == before


@pytest.mark.parametrize("enabled", [True, False])
def test_simulate_restores_the_callers_gc_setting(enabled):
    import gc

    from sdreapf import build, load_scenario, simulate

    built = build(load_scenario("paper-uav", ["simulation.t_final_s=0.002"]))
    (gc.enable if enabled else gc.disable)()
    try:
        simulate(built.agents, built.config)
        assert gc.isenabled() is enabled
    finally:
        gc.enable()


def test_a_solver_without_a_compiled_path_declares_the_handshake_defaults():
    """The controller asks every solver the same way: one without a compiled warm solve lends nothing and solves as usual."""
    solver = ScipyCareSolver()
    assert solver.supports_compiled_step is False
    assert solver.compiled_warm_state() is None
    solver.compiled_step_done()  # nothing to record
    A, B, Q, R = random_stabilizable(np.random.default_rng(3), 4, 2)
    after = solver.continue_after_compiled_failure(A, B, Q, R)
    np.testing.assert_array_equal(after.K, solver.solve(A, B, Q, R).K)
    assert after.method == "scipy"


def test_the_fast_solver_lends_its_compiled_warm_state_only_with_the_compiled_path():
    from sdreapf import accel
    from sdreapf.riccati import FastCareSolver

    A, B, Q, R = random_stabilizable(np.random.default_rng(4), 4, 2)
    pure = FastCareSolver(compiled=False)
    assert pure.supports_compiled_step is False
    pure.solve(A, B, Q, R)
    assert pure.compiled_warm_state() is None
    fast = FastCareSolver()
    assert fast.supports_compiled_step is accel.AVAILABLE
    assert fast.compiled_warm_state() is None  # nothing to warm-start from before a first solve
    fast.solve(A, B, Q, R)
    state = fast.compiled_warm_state()
    assert (state is not None) is accel.AVAILABLE
    if state is not None:
        assert len(state.arrays) == 9 and state.gain_out.shape == (2, 4)
