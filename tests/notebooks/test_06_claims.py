"""Every number notebook 06 and its exercise solution quote, against independent truth: closed forms
(the chain rule at a point, the gradient-descent rate and iteration count, the tiny network's
eigenvalues), predictions made in the notebook (measured rates within 10 % of predicted), slopes,
orderings and bands. The last test of each notebook checks that no recorded claim goes untested."""

from __future__ import annotations

import math

import numpy as np
import pytest


LECTURE = "notebooks/06_reparameterization.ipynb"
SOLUTION = "solutions/06_reparameterization.ipynb"
SCALES = np.array([1.0, 2.0, 4.0, 8.0, 16.0])


def _speed_ratio(measured, predicted):
    """|(1 − ρ_measured)/(1 − ρ_predicted) − 1|: the convergence *speed* compared (ρ near 1 hides errors)."""
    return abs((1 - measured) / (1 - predicted) - 1)


def _gd_iterations(kappa, gap0, tol):
    """Closed form in two dimensions: with α* = 2/(λ₁+λ₂), f − f* shrinks by exactly ρ², ρ = (κ−1)/(κ+1)."""
    if kappa == 1:
        return 1
    rho = (kappa - 1) / (kappa + 1)
    return math.ceil(math.log(gap0 / tol) / (-2 * math.log(rho)))


# -- §1 the chain rule ----------------------------------------------------------------------------
def test_chain_rule_matches_finite_differences(lecture):
    assert lecture["chain_gradient_error"] < 1e-7
    assert lecture["chain_hessian_error"] < 1e-5
    assert lecture["full_hessian_error_on_path"] < 1e-5


def test_the_first_term_alone_misses_exactly_the_second_term(lecture):
    # closed form of Σ ∂f/∂gᵢ ∇²gᵢ at (r, φ) = (2, 1.2) for f = ½(u−u*)ᵀA(u−u*) in polar coordinates
    A, u_star = np.array([[4.0, 1.5], [1.5, 1.0]]), np.array([1.0, 0.5])
    r, p = 2.0, 1.2
    grad_f = A @ (np.array([r * np.cos(p), r * np.sin(p)]) - u_star)
    hess_g = np.array([[[0.0, -np.sin(p)], [-np.sin(p), -r * np.cos(p)]], [[0.0, np.cos(p)], [np.cos(p), -r * np.sin(p)]]])
    second = np.abs(np.einsum("i,ijk->jk", grad_f, hess_g)).max()
    assert lecture["second_term_size"] == pytest.approx(second, rel=1e-9)
    assert lecture["first_term_only_error"] == pytest.approx(second, abs=1e-5)
    assert lecture["first_term_only_error"] > 1e4 * lecture["chain_hessian_error"]


def test_the_second_term_vanishes_at_the_critical_point(lecture):
    assert lecture["first_term_error_slope"] == pytest.approx(1.0, abs=0.05)
    assert lecture["first_term_error_at_critical_point"] < 1e-5


# -- §2 the loop ----------------------------------------------------------------------------------
def test_the_loop_gives_the_library_iterates(lecture):
    assert lecture["loop_vs_library"] < 1e-12


# -- §3 conditioning and convergence -------------------------------------------------------------
def test_units_change_the_hessian_by_congruence(lecture):
    assert lecture["lqr_congruence_error"] < 1e-6
    kappa = np.array(lecture["lqr_kappa"])
    assert np.all(np.diff(kappa) > 0)
    assert np.all(kappa <= SCALES ** 2 * kappa[0] * (1 + 1e-9))      # κ(SHS) ≤ κ(S)² κ(H)
    assert kappa[-1] > 10 * kappa[0]


def test_measured_rate_is_the_predicted_rate(lecture):
    kappa = np.array(lecture["lqr_kappa"][:4])
    predicted, measured = np.array(lecture["rate_predicted"]), np.array(lecture["rate_measured"])
    np.testing.assert_allclose(predicted, (kappa - 1) / (kappa + 1), rtol=1e-12)
    assert all(_speed_ratio(m, p) < 0.1 for m, p in zip(measured, predicted))
    worst = max(_speed_ratio(m, p) for m, p in zip(measured, predicted))
    assert lecture["rate_worst_speed_ratio"] == pytest.approx(worst)


def test_quadratic_iterations_follow_the_closed_form(lecture):
    kappas = np.geomspace(1.0, 1e3, 7)
    closed = [_gd_iterations(k, 0.5 * (1 + k), 1e-6) for k in kappas]
    np.testing.assert_array_equal(lecture["quadratic_gd_predicted"], closed)
    assert all(abs(m - c) <= 1 for m, c in zip(lecture["quadratic_gd_iterations"], closed))
    assert all(n <= 1 for n in lecture["quadratic_newton_iterations"])
    armijo = lecture["quadratic_armijo_iterations"]
    assert armijo[-1] > 20 * armijo[2]                                  # grows with κ (not monotonically)


def test_lqr_iterations_grow_for_gradient_descent_and_are_flat_for_newton_and_ng(lecture):
    for name in ("lqr_gd_iterations", "lqr_armijo_iterations"):
        counts = np.array(lecture[name])
        assert np.all(np.diff(counts) >= 0) and counts[-1] > 10 * counts[0], name
    for name in ("lqr_newton_iterations", "lqr_ng_iterations"):
        assert len(set(lecture[name])) == 1, name
    assert lecture["lqr_newton_iterations"][0] < lecture["lqr_gd_iterations"][0]


# -- §4 invariance -----------------------------------------------------------------------------------
def test_the_fisher_matrix_is_pulled_back_by_any_g(lecture):
    assert lecture["fisher_pullback_error"] < 1e-6
    assert lecture["ng_direction_mapped"] < 1e-12


def test_affine_changes_keep_newton_and_ng_iterates(lecture):
    assert lecture["affine_iterate_gap"] < 1e-6
    assert lecture["ng_step_gap_affine"] < 1e-12
    assert lecture["newton_direction_gap_affine"] < 1e-6


def test_non_affine_changes_keep_them_only_to_first_order(lecture):
    assert lecture["ng_step_gap_slope"] == pytest.approx(2.0, abs=0.1)
    assert lecture["newton_direction_gap_start"] > 0.05
    assert lecture["newton_direction_gap_slope"] == pytest.approx(1.0, abs=0.1)
    gaps = np.array(lecture["ng_path_gap"])
    assert np.all(np.diff(gaps) < 0)
    assert lecture["ng_path_gap_slope"] == pytest.approx(1.0, abs=0.15)
    assert lecture["newton_order_theta"] == pytest.approx(2.0, abs=0.2)
    assert lecture["newton_order_y"] == pytest.approx(2.0, abs=0.2)


# -- §5 the tiny network -----------------------------------------------------------------------------
def _data():
    x = np.random.default_rng(0).standard_normal(50)
    return x, float(np.mean(x * x))


def test_the_saddle_and_the_valley_have_their_closed_form_eigenvalues(lecture):
    _, m2 = _data()
    assert lecture["saddle_mean_xy"] == pytest.approx(2 * m2)          # y = 2x
    np.testing.assert_allclose(lecture["saddle_eigenvalues"], [-2 * m2, 2 * m2], rtol=1e-12)
    assert lecture["valley_eigenvalue_ratio"] < 1e-12
    assert lecture["valley_eigenvalue"] == pytest.approx(m2 * (1.25 ** 2 + 1.6 ** 2), rel=1e-12)
    assert lecture["valley_eigenvalue_predicted"] == pytest.approx(lecture["valley_eigenvalue"], rel=1e-12)


def test_an_exact_symmetry_does_not_slow_gradient_descent_a_near_one_does(lecture):
    _, m2 = _data()
    alpha, mus = 0.2, (0.03, 0.01)
    predicted, measured = lecture["symmetry_rate_predicted"], lecture["symmetry_rate_measured"]
    assert all(_speed_ratio(m, p) < 0.1 for m, p in zip(measured, predicted))
    # with weight decay the slow eigenvalue is 2μ and the fast one 2⟨x²⟩a*, a* = 2 − μ/⟨x²⟩ (closed form)
    np.testing.assert_allclose(predicted[1:], [(1 - 2 * alpha * mu) ** 2 for mu in mus], rtol=1e-9)
    np.testing.assert_allclose(lecture["symmetry_kappa_decay"], [m2 * (2 - mu / m2) / mu for mu in mus], rtol=1e-6)
    assert predicted[0] < 0.5                                        # κ = ∞, yet a fast rate
    n0, n1, n2 = lecture["symmetry_iterations"]
    assert n0 < n1 < n2 and n1 > 20 * n0


def test_the_same_line_search_in_a_and_in_w(lecture):
    gd_a, gd_w, ng_w = lecture["tiny_gd_a"], lecture["tiny_gd_w"], lecture["tiny_ng_w"]
    assert lecture["tiny_gd_ratio"] == pytest.approx([min(gd_w) / gd_a, max(gd_w) / gd_a])
    assert min(gd_w) >= 2 * gd_a                                     # "several times", from every start
    assert all(n <= 10 and n < w for n, w in zip(ng_w, gd_w))          # "a handful"
    assert lecture["induced_step_ratio"] == pytest.approx(1.0, abs=1e-3)


def test_every_lecture_claim_is_tested(lecture):
    tested = {
        "chain_gradient_error", "chain_hessian_error", "first_term_only_error", "second_term_size",
        "first_term_error_slope", "full_hessian_error_on_path", "first_term_error_at_critical_point",
        "loop_vs_library", "lqr_congruence_error", "lqr_kappa", "rate_predicted", "rate_measured",
        "rate_worst_speed_ratio", "quadratic_gd_iterations", "quadratic_gd_predicted",
        "quadratic_newton_iterations", "quadratic_armijo_iterations", "lqr_gd_iterations",
        "lqr_armijo_iterations", "lqr_newton_iterations", "lqr_ng_iterations", "fisher_pullback_error",
        "ng_direction_mapped", "ng_step_gap_slope", "ng_step_gap_affine", "newton_direction_gap_start",
        "newton_direction_gap_slope", "newton_direction_gap_affine", "newton_order_theta", "newton_order_y",
        "ng_path_gap", "ng_path_gap_slope", "affine_iterate_gap", "saddle_eigenvalues", "saddle_mean_xy",
        "valley_eigenvalue_ratio", "valley_eigenvalue", "valley_eigenvalue_predicted",
        "symmetry_rate_predicted", "symmetry_rate_measured", "symmetry_iterations", "symmetry_kappa_decay",
        "tiny_gd_a", "tiny_gd_w", "tiny_gd_ratio", "tiny_ng_w", "induced_step_ratio",
    }
    assert set(lecture) == tested


# -- the exercise's "See it work" ----------------------------------------------------------------------
def test_the_solution_measures_what_it_predicts(solution):
    exact = [_gd_iterations(199.0, 1.0, 1e-10), _gd_iterations(1.99, 1.0, 1e-10)]
    assert all(abs(m - e) <= 1 for m, e in zip(solution["measured_iterations"], exact))
    assert all(abs(p - e) <= 1 for p, e in zip(solution["predicted_iterations"], exact))


def test_the_solutions_methods_on_the_lqr(solution):
    for name in ("lqr_GD_best_step", "lqr_GD_line_search"):
        counts = np.array(solution[name])
        assert np.all(np.diff(counts) >= 0) and counts[-1] > 5 * counts[0], name
    for name in ("lqr_Newton", "lqr_natural_gradient"):
        assert len(set(solution[name])) == 1, name


def test_every_solution_claim_is_tested(solution):
    assert set(solution) == {"measured_iterations", "predicted_iterations", "lqr_GD_best_step", "lqr_GD_line_search",
                             "lqr_Newton", "lqr_natural_gradient"}
