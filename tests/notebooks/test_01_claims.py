"""Every number notebook 01 and its exercise solution quote, against independent truth: central differences
(gradient, foot-point Jacobian, Hessian), the orders Proposition 1 predicts (3 in general, 4 along a tangent
where the surface is symmetric under the half-turn about the normal line), the closed-form near/far crossovers
(d = r on a sphere, d = sqrt(r1 r2) at a convex point), the package's approximants and a brute-force closest
point. The last test of each notebook checks that no recorded claim goes untested."""

from __future__ import annotations

import numpy as np
import pytest


LECTURE = "notebooks/01_squared_distance.ipynb"
SOLUTION = "solutions/01_squared_distance.ipynb"


def test_gradient_is_twice_the_offset_from_the_foot_point(lecture):
    assert lecture["gradient_error"] < 1e-7


def test_foot_point_jacobian_has_the_derived_eigenvalues(lecture):
    assert lecture["ds_eigen_error"] < 1e-6
    assert lecture["ds_normal_and_cross"] < 1e-6


def test_hessian_is_twice_the_coefficients_of_F_d_without_cross_terms(lecture):
    # central second differences with step 1e-4 on values of size 1e-2: truncation and round-off ~1e-7
    assert lecture["hessian_coefficient_error"] < 1e-5
    assert lecture["hessian_cross_terms"] < 1e-5


@pytest.mark.parametrize("name", ["slopes_height_field_random", "slopes_height_field_principal"])
def test_F_d_is_third_order_and_the_limits_second_order(lecture, name):
    taylor, plane, foot = lecture[name]
    assert 2.8 < taylor < 3.4
    assert abs(plane - 2) < 0.1 and abs(foot - 2) < 0.1


def test_on_a_sphere_along_a_tangent_F_d_is_fourth_order(lecture):
    taylor, plane, foot = lecture["slopes_sphere"]
    assert abs(taylor - 4) < 0.2
    assert abs(plane - 2) < 0.1 and abs(foot - 2) < 0.1


def test_near_far_crossover_is_at_the_radius(lecture):
    # closed form: F_0's coefficient error d/(d + r) equals F_inf's r/(d + r) at d = r = 0.5; the
    # finite displacement (0.05) and the interpolation between 60 grid points leave a few per cent
    assert abs(lecture["near_far_crossover"] - 0.5) < 0.5 * 0.03
    assert lecture["taylor_best_everywhere"] is True


def test_past_the_centre_of_curvature_the_tip_is_not_the_closest_point(lecture):
    # brute force: the distance from (0.7, 0, 0) to a dense sampling of the ellipse y = 0 (the nearest
    # point of the ellipsoid to a point of its symmetry plane lies in that plane)
    t = np.linspace(0, 2 * np.pi, 2_000_001)
    brute = np.min(np.hypot(np.cos(t) - 0.7, 0.45 * np.sin(t)))
    assert abs(lecture["past_centre_distance_ratio"] - brute / 0.3) < 1e-4
    assert lecture["past_centre_distance_ratio"] < 1


def test_every_lecture_claim_is_tested(lecture):
    assert set(lecture) == {
        "gradient_error", "ds_eigen_error", "ds_normal_and_cross", "hessian_coefficient_error",
        "hessian_cross_terms", "slopes_height_field_random", "slopes_height_field_principal",
        "slopes_sphere", "near_far_crossover", "taylor_best_everywhere", "past_centre_distance_ratio",
    }


# -- the exercise's solution: "See it work" -----------------------------------------------------------------
SYMMETRIC = {"sphere_tangent", "cylinder_tangent", "ellipsoid_vertex"}  # half-turn about the normal line: even in h


def test_solution_orders_are_four_where_the_half_turn_symmetry_holds_and_three_elsewhere(solution):
    orders = solution["measured_orders"]
    assert set(orders) == SYMMETRIC | {"sphere_oblique", "ellipsoid_general"}
    for name, slope in orders.items():
        assert abs(slope - (4 if name in SYMMETRIC else 3)) < 0.1, (name, slope)
    low, high = solution["limit_orders"]
    assert 1.95 < low <= high < 2.05                       # F_0 and F_inf: wrong quadratic terms, order 2


def test_solution_predictions_are_the_measured_orders(solution):
    assert solution["predicted_orders"] == {k: round(v) for k, v in solution["measured_orders"].items()}


def test_solution_approximants_are_the_packages(solution):
    # values of size 1e-2 to 1e-1 computed two ways: round-off
    assert solution["library_gap"] < 1e-12


def test_solution_crossover_is_at_the_geometric_mean_of_the_radii(solution):
    # closed form: F_0's mean error (a1 + a2)/2 equals F_inf's (2 - a1 - a2)/2 where d^2 = r1 r2; the
    # vertex of the ellipsoid (1, 0.7, 0.45) has r1 = 1/0.45, r2 = 0.49/0.45; displacements of 1e-3 leave O(1e-3)
    check = solution["crossover_check"]
    assert check["distance"] == pytest.approx(np.sqrt((1 / 0.45) * (0.49 / 0.45)), rel=1e-12)
    assert abs(check["ratio"] - 1) < 1e-3


def test_every_solution_claim_is_tested(solution):
    assert set(solution) == {"measured_orders", "limit_orders", "library_gap", "predicted_orders", "crossover_check"}
