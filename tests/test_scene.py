"""Geometry and the per-sample scene: distances against brute force, signs, closing speeds."""

import math

import numpy as np
import pytest
from scipy.optimize import minimize

from sdreapf.avoidance.measure import SceneBuilder
from sdreapf.avoidance.responsibility import StaticRule
from sdreapf.errors import InputError
from sdreapf.models.geometry import (
    BoxObstacle,
    Capsules,
    CylinderObstacle,
    GroundObstacle,
    Shapes,
    SphereAtPoint,
    SphereObstacle,
    segment_distances,
    surface_distance,
)


def _brute_segments(a1, b1, a2, b2):
    """Minimum over the unit square of ||p(s) - q(t)||, from a grid start refined by L-BFGS-B."""
    grid = np.linspace(0, 1, 41)
    S, T = np.meshgrid(grid, grid, indexing="ij")
    P = a1 + (b1 - a1) * S[..., None]
    Qp = a2 + (b2 - a2) * T[..., None]
    D = np.linalg.norm(P - Qp, axis=-1)
    k = np.unravel_index(np.argmin(D), D.shape)
    res = minimize(lambda st: np.linalg.norm(a1 + (b1 - a1) * st[0] - a2 - (b2 - a2) * st[1]), [grid[k[0]], grid[k[1]]], bounds=[(0, 1), (0, 1)], tol=1e-14)
    return min(res.fun, D.min())


@pytest.mark.parametrize("dim", [2, 3])
def test_segment_distance_matches_a_numerical_minimum(dim):
    rng = np.random.default_rng(dim)
    worst = 0.0
    for trial in range(60):
        a1, b1, a2, b2 = rng.normal(size=(4, dim))
        if trial % 5 == 0:
            b1 = a1.copy()  # a point
        if trial % 7 == 0:
            b2 = a2 + 0.5 * (b1 - a1)  # parallel
        if trial % 11 == 0:
            b2 = a2.copy()
        worst = max(worst, abs(float(segment_distances(a1, b1, a2, b2)) - _brute_segments(a1, b1, a2, b2)))
    assert worst < 1e-6


def test_crossing_segments_have_zero_distance_and_capsules_overlap():
    a = Shapes(np.array([[-1.0, 0.0]]), np.array([[1.0, 0.0]]), np.array([0.1]))
    b = Shapes(np.array([[0.0, -1.0]]), np.array([[0.0, 1.0]]), np.array([0.05]))
    assert segment_distances(a.a[0], a.b[0], b.a[0], b.b[0]) == pytest.approx(0.0, abs=1e-15)
    assert surface_distance(a, b) == pytest.approx(-0.15)


def test_sphere_geometry_surface_is_centre_minus_radii():
    g = SphereAtPoint(0.325)
    s1, s2 = g.shapes(np.zeros(12), np.zeros(3)), g.shapes(np.zeros(12), np.array([1.0, 0.0, 0.0]))
    assert surface_distance(s1, s2) == pytest.approx(1.0 - 0.65)
    with pytest.raises(InputError, match="radius_m"):
        SphereAtPoint(-0.1)


def test_arm_capsules_follow_the_links():
    chain = lambda x: np.array([[0.0, 0.0], [0.5, 0.0], [0.5, 0.5]])  # noqa: E731
    shapes = Capsules(chain, 0.02, 0.025, ("base-elbow", "elbow-tip")).shapes(np.zeros(4), np.array([0.5, 0.5]))
    assert shapes.count == 3
    np.testing.assert_allclose(shapes.radius_m, [0.02, 0.02, 0.025])
    np.testing.assert_allclose(shapes.a[2], shapes.b[2])  # the tip is a sphere


@pytest.mark.parametrize(
    ("obstacle", "point", "expected"),
    [
        (SphereObstacle("s", centre_m=(0.0, 0.0, 0.0), radius_m=1.0), [2.0, 0.0, 0.0], 1.0),
        (SphereObstacle("s", centre_m=(0.0, 0.0, 0.0), radius_m=1.0), [0.5, 0.0, 0.0], -0.5),
        (CylinderObstacle("c", centre_m=(0.0, 0.0), radius_m=0.5, z_min_m=0.0, z_max_m=2.0), [1.5, 0.0, 1.0], 1.0),
        (CylinderObstacle("c", centre_m=(0.0, 0.0), radius_m=0.5, z_min_m=0.0, z_max_m=2.0), [0.0, 0.0, 3.0], 1.0),
        (CylinderObstacle("c", centre_m=(0.0, 0.0), radius_m=0.5, z_min_m=0.0, z_max_m=2.0), [1.5, 0.0, 3.0], math.sqrt(2.0)),
        (CylinderObstacle("c", centre_m=(0.0, 0.0), radius_m=0.5, z_min_m=0.0, z_max_m=2.0), [0.1, 0.0, 1.0], -0.4),
        (BoxObstacle("b", min_m=(0.0, 0.0, 0.0), max_m=(1.0, 1.0, 1.0)), [2.0, 2.0, 0.5], math.sqrt(2.0)),
        (BoxObstacle("b", min_m=(0.0, 0.0, 0.0), max_m=(1.0, 1.0, 1.0)), [0.5, 0.5, 0.9], -0.1),
        (GroundObstacle("g", z_m=0.0), [3.0, 4.0, 0.7], 0.7),
    ],
)
def test_obstacle_signed_distances(obstacle, point, expected):
    assert float(obstacle.signed_distance(np.array(point))) == pytest.approx(expected)
    sphere = Shapes(np.array([point]), np.array([point]), np.array([0.1]))
    assert obstacle.distance_to(sphere) == pytest.approx(expected - 0.1)


def test_capsule_against_the_ground_is_exact_and_against_a_box_sampled():
    link = Shapes(np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.2]]), np.array([0.05]))
    assert GroundObstacle("g").distance_to(link) == pytest.approx(0.15)
    box = BoxObstacle("b", min_m=(0.4, -1.0, -1.0), max_m=(0.6, 1.0, 0.5))
    assert box.distance_to(link) < 0  # the link passes through the box


def test_bad_obstacles_are_input_errors():
    with pytest.raises(InputError, match="radius_m"):
        SphereObstacle("s", centre_m=(0.0, 0.0, 0.0), radius_m=-1.0)
    with pytest.raises(InputError, match="max_m"):
        BoxObstacle("b", min_m=(0.0, 0.0, 0.0), max_m=(1.0, -1.0, 1.0))
    with pytest.raises(InputError, match="z_max_m"):
        CylinderObstacle("c", z_min_m=2.0, z_max_m=1.0)


class _Point:
    def collision_point(self, x):
        return x[:3]


def _builder(n=3, obstacles=(), kind="surface", radius=0.1):
    names = [f"r{i}" for i in range(n)]
    return SceneBuilder(names, [_Point()] * n, [SphereAtPoint(radius)] * n, np.zeros((n, 3)), list(obstacles), StaticRule(range(n), n), kind, 0.01)


def test_scene_distances_closing_speeds_and_nearest():
    b = _builder()
    b.reset()
    states = [np.array([0.0, 0, 0]), np.array([2.0, 0, 0]), np.array([0.0, 3.0, 0])]
    sc = b.measure(0, 0.0, states)
    assert sc.centre[0, 1] == pytest.approx(2.0) and sc.surface[0, 1] == pytest.approx(1.8)
    assert np.all(sc.closing == 0) and np.isinf(sc.surface[0, 0])
    assert sc.nearest[0] == pytest.approx(1.8) and sc.nearest[2] == pytest.approx(3.0 - 0.2)
    states[1] = np.array([1.9, 0.0, 0.0])
    sc = b.measure(1, 0.01, states)
    assert sc.closing[0, 1] == pytest.approx(10.0)  # 0.1 m closer in 0.01 s
    assert sc.nearest_closing[0] == pytest.approx(10.0)
    np.testing.assert_allclose(sc.velocities[1], [-10.0, 0, 0])


def test_scene_with_obstacles_and_centre_distance():
    b = _builder(2, [SphereObstacle("ball", centre_m=(0.0, 0.0, 5.0), radius_m=1.0)], kind="centre")
    b.reset()
    sc = b.measure(0, 0.0, [np.zeros(3), np.array([1.0, 0, 0])])
    assert sc.avoidance is sc.centre and sc.nearest[0] == pytest.approx(1.0)
    assert sc.nearest_obstacle[0] == pytest.approx(5.0 - 1.0 - 0.1)


def test_a_two_d_robot_cannot_meet_a_cylinder():
    class _Planar:
        def collision_point(self, x):
            return x[:2]

    with pytest.raises(InputError, match="2-D"):
        SceneBuilder(["a"], [_Planar()], [SphereAtPoint()], np.zeros((1, 2)), [CylinderObstacle("c")], StaticRule([], 1), "surface", 0.01)


# ---- the compiled dense pass against the NumPy one ---------------------------------------------
from sdreapf import accel  # noqa: E402
from sdreapf.avoidance import measure as measure_module  # noqa: E402
from sdreapf.avoidance import scene as scene_module  # noqa: E402


@pytest.mark.skipif(not accel.AVAILABLE, reason="needs the compiled kernels (pip install sdreapf[fast])")
@pytest.mark.parametrize("dim", [2, 3])
def test_compiled_pair_matrices_give_the_numpy_bits(dim):
    """Centre, surface, the nearest robot yielded to and the closest pairs: the same bits on both paths."""
    rng = np.random.default_rng(40 + dim)
    for trial in range(200):
        n = int(rng.integers(1, 14))
        points = rng.normal(scale=10.0 ** rng.uniform(-3, 3), size=(n, dim))
        if trial % 7 == 0 and n > 2:
            points[2] = points[0]  # a tie and a zero distance
        radii = rng.uniform(0.0, 0.5, n)
        radius_sum = radii[:, None] + radii[None, :]
        mask = np.where(rng.random((n, n)) < 0.5, 0.0, np.inf)
        centre, surface = np.empty((n, n)), np.empty((n, n))
        scene_module.pairwise_centre(points, centre)
        np.subtract(centre, radius_sum, out=surface)
        centre_c, surface_c, closest = np.empty((n, n)), np.empty((n, n)), np.empty(6)
        measure_module._pair_matrices(points, radius_sum, centre_c, surface_c, closest)
        assert np.array_equal(centre_c, centre) and np.array_equal(surface_c, surface)
        for matrix, got in ((surface, closest[:3]), (centre, closest[3:])):
            if n < 2:
                assert got[0] == math.inf and got[1] == got[2] == -1
                continue
            flat = int(np.argmin(matrix))
            i, j = divmod(flat, n)
            assert (got[0], int(got[1]), int(got[2])) == (matrix.flat[flat], min(i, j), max(i, j))
        masked, nearest = np.empty((n, n)), np.empty(n)
        measure_module._masked_row_minima(surface, mask, masked, nearest)
        assert np.array_equal(masked, surface + mask) and np.array_equal(nearest, (surface + mask).min(axis=1))


@pytest.mark.skipif(not accel.AVAILABLE, reason="needs the compiled kernels (pip install sdreapf[fast])")
def test_compiled_row_minima_propagate_nan_as_numpy():
    avoidance = np.array([[np.inf, 1.0, np.nan, 0.5], [2.0, np.inf, 3.0, np.nan], [np.nan, 1.0, np.inf, 0.1], [1.0, 2.0, 3.0, np.inf]])
    mask = np.zeros((4, 4))
    masked, nearest = np.empty((4, 4)), np.empty(4)
    measure_module._masked_row_minima(avoidance, mask, masked, nearest)
    expected = (avoidance + mask).min(axis=1)
    assert np.array_equal(nearest, expected, equal_nan=True) and np.isnan(nearest[:3]).all()
