"""The fast CARE path: agreement with SciPy, certification, blocks, failures, compiled vs pure."""

import numpy as np
import pytest
import scipy.linalg as sla

from sdreapf import accel
from sdreapf.blas import single_blas_thread
from sdreapf.config.scenario import build, load_scenario
from sdreapf.errors import InputError, RiccatiError, RiccatiFailure
from sdreapf.models.hexarotor import HexarotorHover
from sdreapf.riccati import FastCareSolver, make_solver
from sdreapf.riccati import blocks as blk
from sdreapf.riccati.core import RiccatiChecks, ScipyCareSolver, accept, normalized_residual
from sdreapf.riccati.kernels import closed_loop_abscissa, hamiltonian_schur, lyapunov_bound, newton_kleinman, residual
from sdreapf.sim.simulate import simulate

VARIANTS = {
    "auto": {},
    "pure": {"compiled": False},
    "no-blocks": {"use_blocks": False},
    "cold": {"warm": False},
}
Q_HEX = np.diag([1.0, 1, 1, 1, 1, 1, 0.5, 0.5, 0.5, 0, 0, 0])
R_HEX = np.diag([0.01, 0.01, 0.01, 1, 1, 1])


def hexarotor_path(steps: int, seed: int = 3) -> list[np.ndarray]:
    """States along a smooth curve at 1 kHz (angles away from the Euler singularity)."""
    rng = np.random.default_rng(seed)
    x0, x1 = rng.normal(scale=0.4, size=12), rng.normal(scale=0.4, size=12)
    return [x0 + (x1 - x0) * np.sin(0.5 * np.pi * k / steps) for k in range(steps)]


def assert_matches_scipy(result, A, B, Q, R, rel=1e-7):
    # Both are accepted with a forward-error estimate <= accuracy_tol = 1e-8, and an accepted K's
    # error is at most about twice its estimate (tests/test_accuracy.py): 1e-7 leaves a factor 5.
    reference = ScipyCareSolver().solve(A, B, Q, R)
    assert np.abs(result.K - reference.K).max() <= rel * np.abs(reference.K).max()
    assert np.abs(result.gain - reference.gain).max() <= rel * max(np.abs(reference.gain).max(), 1.0)
    # the independent reference checks accept it too
    accept(A, B, Q, R, result.K, RiccatiChecks(), "recheck")


@pytest.mark.parametrize("variant", VARIANTS)
def test_trajectory_solutions_match_scipy_and_pass_the_reference_checks(variant):
    model = HexarotorHover(compiled=False)
    solver = FastCareSolver(blocks=model.sdc_blocks, **VARIANTS[variant])
    with single_blas_thread():
        for k, x in enumerate(hexarotor_path(60)):
            A, B = model.sdc(x)
            Q = Q_HEX * (1.0 + 0.3 * np.sin(k / 10))  # a state weight that moves, as the APF term does
            result = solver.solve(A, B, Q, R_HEX)
            assert result.residual <= 1e-9
            assert result.spectral_abscissa < -RiccatiChecks().stability_margin
            if k % 10 == 0:
                assert_matches_scipy(result, A, B, Q, R_HEX)
    if variant != "cold":
        assert result.method == "newton-kleinman"


@pytest.mark.parametrize("compiled", [False, True] if accel.AVAILABLE else [False])
def test_cold_solver_never_uses_a_warm_start(compiled):
    model = HexarotorHover(compiled=False)
    solver = FastCareSolver(warm=False, use_blocks=False, compiled=compiled)
    methods = {solver.solve(*model.sdc(x), Q_HEX, R_HEX).method for x in hexarotor_path(5)}
    assert methods == {"hamiltonian-sign" if compiled else "schur"}


def test_declared_and_detected_hexarotor_blocks_agree():
    model = HexarotorHover(compiled=False)
    x = hexarotor_path(2)[1]
    A, B = model.sdc(x)
    detected = blk.components((A != 0) | (Q_HEX != 0), B != 0, R_HEX != 0)
    assert sorted(detected.blocks) == sorted(blk.from_declaration(model.sdc_blocks, 12, 6).blocks)
    assert detected.holds(A, B, Q_HEX, R_HEX)


def warmed_up(steps: int, **options):
    """A hexarotor solver warm after ``steps`` solves along the path, and the next (A, B)."""
    model = HexarotorHover(compiled=False)
    solver = FastCareSolver(blocks=model.sdc_blocks, **options)
    path = hexarotor_path(steps + 1)
    for x in path[:steps]:
        solver.solve(*model.sdc(x), Q_HEX, R_HEX)
    return solver, *model.sdc(path[steps])


def test_a_broken_partition_is_detected_and_merged():
    solver, A, B = warmed_up(4)
    Q = Q_HEX.copy()
    Q[0, 3] = Q[3, 0] = 0.2  # couples translation and rotation through the weight
    result = solver.solve(A, B, Q, R_HEX)
    assert solver.repartitions == 1
    assert len(solver._partition.blocks) == 1
    assert_matches_scipy(result, A, B, Q, R_HEX)


def test_first_problem_zeros_do_not_fix_the_partition():
    # At rest with zero angles the hexarotor splits into 2x2 blocks; later states couple them.
    model = HexarotorHover(compiled=False)
    solver = FastCareSolver()
    solver.solve(*model.sdc(np.zeros(12)), Q_HEX, R_HEX)
    assert len(solver._partition.blocks) == 6
    A, B = model.sdc(hexarotor_path(3)[2])
    assert_matches_scipy(solver.solve(A, B, Q_HEX, R_HEX), A, B, Q_HEX, R_HEX)
    assert sorted(solver._partition.blocks) == sorted(model.sdc_blocks)


def test_declared_blocks_must_cover_every_index():
    with pytest.raises(InputError) as info:
        FastCareSolver(blocks=(((0, 1), (0,)),)).solve(np.eye(3) * -1.0, np.ones((3, 1)), np.eye(3), np.eye(1))
    assert info.value.field == "sdc_blocks"


def test_unstabilizable_problem_is_rejected_and_the_solver_stays_usable():
    solver = FastCareSolver()
    A_ok, B, Q, R = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), np.eye(2), np.eye(1)
    solver.solve(A_ok, B, Q, R)
    A_bad = np.array([[1.0, 0.0], [0.0, 0.0]])  # the unstable mode x1 gets no input
    with pytest.raises(RiccatiError) as info:
        solver.solve(A_bad, B, Q, R)
    assert info.value.reason is RiccatiFailure.NOT_STABILIZABLE
    assert_matches_scipy(solver.solve(A_ok, B, Q, R), A_ok, B, Q, R)


@pytest.mark.parametrize("variant", ["auto", "pure"])
def test_non_finite_input_is_rejected_even_with_a_warm_start(variant):
    solver, A, B = warmed_up(3, **VARIANTS[variant])
    A[2, 7] = np.nan
    with pytest.raises(RiccatiError) as info:
        solver.solve(A, B, Q_HEX, R_HEX)
    assert info.value.reason is RiccatiFailure.NON_FINITE_INPUT


def test_a_new_R_is_used_not_the_cached_one():
    solver, A, B = warmed_up(3)
    R = R_HEX * 3.0
    assert_matches_scipy(solver.solve(A, B, Q_HEX, R), A, B, Q_HEX, R)


def test_scalar_integrator_closed_form():
    # x' = u, Q = 4, R = 1: K = 2; from any stabilizing K0 Newton-Kleinman reaches it.
    A, S, Q = np.zeros((1, 1)), np.eye(1), 4.0 * np.eye(1)
    assert hamiltonian_schur(A, S, Q)[0, 0] == pytest.approx(2.0, rel=1e-14)
    out = newton_kleinman(A, S, Q, np.array([[7.0]]), None, tol=1e-14, accuracy_tol=1e-12, max_iter=20, norm_A=0.0, norm_S=1.0, norm_Q=4.0)
    assert out is not None and out.converged and out.K[0, 0] == pytest.approx(2.0, rel=1e-13)
    # a start that is already the solution still takes one correction, whose size is the estimate
    out = newton_kleinman(A, S, Q, np.array([[2.0]]), None, tol=1e-14, accuracy_tol=1e-12, max_iter=20, norm_A=0.0, norm_S=1.0, norm_Q=4.0)
    assert out.converged and out.iterations == 1 and out.estimate == 0.0


def test_lyapunov_bound_is_an_upper_bound_on_the_abscissa():
    model = HexarotorHover(compiled=False)
    for x in hexarotor_path(6)[1:]:
        A, B = model.sdc(x)
        S = B @ np.linalg.solve(R_HEX, B.T)
        norms = [float(np.linalg.norm(M)) for M in (A, S, Q_HEX)]
        K = ScipyCareSolver().solve(A, B, Q_HEX, R_HEX).K
        bound = lyapunov_bound(K, Q_HEX, residual(A, S, Q_HEX, K, *norms))
        assert closed_loop_abscissa(A - S @ K) <= bound < -1e-6
        # a K that is not positive definite proves nothing
        assert lyapunov_bound(-K, Q_HEX, residual(A, S, Q_HEX, -K, *norms)) == np.inf


@pytest.mark.skipif(not accel.AVAILABLE, reason="numba not installed")
def test_compiled_and_pure_paths_agree_along_a_trajectory():
    model = HexarotorHover(compiled=False)
    compiled, pure = FastCareSolver(blocks=model.sdc_blocks), FastCareSolver(blocks=model.sdc_blocks, compiled=False)
    for x in hexarotor_path(40):
        A, B = model.sdc(x)
        a, b = compiled.solve(A, B, Q_HEX, R_HEX), pure.solve(A, B, Q_HEX, R_HEX)
        # both are accepted with a forward-error estimate <= 1e-8 (see assert_matches_scipy)
        assert np.abs(a.K - b.K).max() <= 1e-7 * np.abs(b.K).max()
        assert a.forward_error <= 1e-8 and b.forward_error <= 1e-8
        assert normalized_residual(A, B, Q_HEX, R_HEX, a.K) <= 1e-9
    assert compiled._compiled.seeded  # the compiled path really ran


@pytest.mark.skipif(not accel.AVAILABLE, reason="numba not installed")
def test_compiled_hexarotor_kernels_match_the_numpy_model():
    from sdreapf.sim.integrators import rk4_step

    fast, reference = HexarotorHover(), HexarotorHover(compiled=False)
    assert fast.uses_compiled_kernels and not reference.uses_compiled_kernels
    rng = np.random.default_rng(11)
    for _ in range(20):
        x = rng.normal(size=12)
        x[3:6] = rng.uniform(-0.8, 0.8, size=3)
        u = rng.normal(scale=5.0, size=6)
        for got, want in zip(fast.sdc(x), reference.sdc(x), strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(fast.f(x, u), reference.f(x, u), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(fast.compiled_rk4(x, u, 1e-3, 2), rk4_step(reference.f, rk4_step(reference.f, x, u, 5e-4), u, 5e-4), rtol=1e-12, atol=1e-12)


def test_make_solver_names():
    assert isinstance(make_solver("auto"), FastCareSolver)
    assert isinstance(make_solver("scipy"), ScipyCareSolver)
    with pytest.raises(InputError):
        make_solver("magic")


def test_paper_uav_fast_path_tracks_the_scipy_path():
    runs = {}
    for method in ("scipy", "auto"):
        built = build(load_scenario("paper-uav", [f"solver.method={method}", "simulation.t_final_s=0.3"]))
        runs[method] = simulate(built.agents, built.config)
    assert runs["auto"].status.value == "completed"
    assert set(runs["auto"].riccati.methods) <= {"newton-kleinman", "hamiltonian-sign", "schur", "scipy"}
    assert runs["auto"].riccati.methods.get("newton-kleinman", 0) > 0.9 * runs["auto"].riccati.solves
    diff = max(float(np.abs(a.states - b.states).max()) for a, b in zip(runs["scipy"].agents, runs["auto"].agents, strict=True))
    assert diff <= 1e-6


@pytest.mark.parametrize("variant", ["auto", "pure"])
def test_a_block_without_inputs(variant):
    # x1' = u, x2' = a x2: the x2 block has no input; solvable only if it is stable.
    B, Q, R = np.array([[1.0], [0.0]]), np.eye(2), np.eye(1)
    result = FastCareSolver(**VARIANTS[variant]).solve(np.diag([0.0, -1.0]), B, Q, R)
    np.testing.assert_allclose(result.K, [[1.0, 0.0], [0.0, 0.5]], atol=1e-12)
    with pytest.raises(RiccatiError) as info:
        FastCareSolver(**VARIANTS[variant]).solve(np.diag([0.0, 1.0]), B, Q, R)
    assert info.value.reason is RiccatiFailure.NOT_STABILIZABLE


def test_transposed_views_give_the_same_solution():
    # Fortran-ordered inputs take the checked path (no new compiled specialization) and agree.
    solver, A, B = warmed_up(3)
    reference = ScipyCareSolver().solve(A, B, Q_HEX, R_HEX)
    result = solver.solve(np.asfortranarray(A), np.asfortranarray(B), np.asfortranarray(Q_HEX), np.asfortranarray(R_HEX))
    assert np.abs(result.K - reference.K).max() <= 1e-6 * np.abs(reference.K).max()


def _blocks_at_rest():
    """The hexarotor hover problem at rest splits into 2 x 2 blocks; the attitude ones balance with c != 1."""
    model = HexarotorHover(compiled=False)
    A, B = model.sdc(np.zeros(12))
    Q = Q_HEX * 128.0
    S = B @ np.linalg.solve(R_HEX, B.T)
    return [(A[np.ix_(s, s)], S[np.ix_(s, s)], Q[np.ix_(s, s)]) for s in ([3, 9], [4, 10], [0, 6])]


@pytest.mark.parametrize("start", ["schur", "sign"])
def test_balanced_cold_starts_solve_the_original_problem(start):
    # Schur (pure path) and sign-function (compiled path) starts on the symplectically balanced
    # problem, mapped back: the hexarotor's blocks at rest (balancing scale c = 1/2 and 1) and
    # CAREX #13 (A mixes 0.4 and 1e6; unbalanced, the Schur start was off by 4e-4).
    from sdreapf.riccati import compiled
    from sdreapf.riccati.kernels import symplectic_balance

    problems = _blocks_at_rest()
    A13, B13 = np.array([[0, 0.4, 0, 0], [0, 0, 0.345, 0], [0, -0.524e6, -0.465e6, 0.262e6], [0, 0, 0, -1e6]]), np.array([[0.0], [0], [0], [1e6]])
    problems.append((A13, B13 @ B13.T, np.diag([1.0, 0, 1, 0])))
    scales = set()
    for A, S, Q in problems:
        d, c = symplectic_balance(A, S, Q)
        assert np.all(np.log2(d) == np.round(np.log2(d))) and np.log2(c) == round(np.log2(c))  # powers of two: exact
        scales.add(c)
        K = hamiltonian_schur(A, S, Q) if start == "schur" else compiled._hamiltonian_sign(A, S, Q)
        w, U = np.linalg.eigh(S)
        B = U * np.sqrt(np.clip(w, 0.0, None))  # S = B B^T, R = I
        reference = sla.solve_continuous_are(A, B, Q, np.eye(len(A)))
        # the start itself, before any Newton step; CAREX #13 is ill conditioned (cond ~ 1e7)
        np.testing.assert_allclose(K, reference, rtol=0, atol=1e-9 * np.abs(reference).max())
    assert len(scales) > 1  # the scalar scale c is exercised, not only d


def _smooth_segment() -> list[np.ndarray]:
    """60 consecutive 1 ms states near the end of a path, where the extrapolated warm start's residual is below 1e-12."""
    return hexarotor_path(20000)[19940:]


def test_a_warm_solve_always_corrects_at_least_once():
    # Where the warm start's residual is already tiny it is still refined, never returned as is.
    model = HexarotorHover(compiled=False)
    for options in ({}, {"compiled": False}):
        solver = FastCareSolver(blocks=model.sdc_blocks, **options)
        with single_blas_thread():
            for x in _smooth_segment():
                result = solver.solve(*model.sdc(x), Q_HEX, R_HEX)
                assert result.iterations >= 1 and result.forward_error <= RiccatiChecks().accuracy_tol


@pytest.mark.skipif(not accel.AVAILABLE, reason="numba not installed")
def test_residual_only_acceptance_is_the_old_behaviour_for_the_benchmark():
    # FastCareSolver(accuracy_check=False, tol=1e-12), what sdreapf bench compares against, returns
    # the compiled path's warm starts (third-order extrapolation) after zero iterations here.
    model = HexarotorHover(compiled=False)
    solver = FastCareSolver(blocks=model.sdc_blocks, accuracy_check=False, tol=1e-12)
    with single_blas_thread():
        iterations = [solver.solve(*model.sdc(x), Q_HEX, R_HEX).iterations for x in _smooth_segment()]
    assert iterations.count(0) >= 10  # measured 24 of 60
