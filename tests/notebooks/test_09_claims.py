"""Every number notebook 09 (and the "See it work" part of exercise 09) quotes, against independent truth:
SciPy's SLSQP on the constrained problem and the closed-form optimum, SciPy's Kabsch solver
(`Rotation.align_vectors`) for ICP's step, the fixed-step rate theory computed here from the
eigenvalues of M⁻¹H, the LQR's closed-form J* and θ*, the minimiser of Boyd & Vandenberghe's example
found by hand, and orderings. The last tests check that no recorded claim goes untested."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import eigh
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from course.policy_gradient import lqr
from course.registration import Ellipsoid
from course.registration.problems import misaligned

LECTURE = "notebooks/09_one_idea_two_applications.ipynb"
SOLUTION = "solutions/09_one_idea_two_applications.ipynb"
EPS = 0.2  # the KL bound of Sections 4-5, as the notebook states it


def _problem():
    E = Ellipsoid((1.0, 0.5, 0.25))
    return E, misaligned(E, n=200, angle_deg=10.0, shift=0.05, seed=0)


def _spectrum(E, x):
    """λ_k(M⁻¹H) from scratch: M = Σ AᵢᵀAᵢ with v(xᵢ) = Aᵢ C, H = Σ hᵢhᵢᵀ, hᵢ = (nᵢ, xᵢ × nᵢ)."""
    n = E.closest_point(x).normal
    M = np.zeros((6, 6))
    for p in x:
        K = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
        A = np.hstack([np.eye(3), -K])
        M += A.T @ A
    h = np.hstack([n, np.cross(x, n)])
    return eigh(h.T @ h, M, eigvals_only=True)


# -- §1-2 the derivation, checked ------------------------------------------------------------------------
def test_the_closed_form_is_the_constrained_maximum(lecture):
    assert lecture["slsqp_direction_error"] < 1e-6
    assert lecture["closed_form_value_error"] < 1e-12


def test_the_closed_form_against_slsqp_independently():
    rng = np.random.default_rng(1)
    B = rng.normal(size=(3, 3))
    G, g, eps = B @ B.T + np.eye(3), rng.normal(size=3), 0.7
    sol = minimize(lambda d: -g @ d, np.ones(3), method="SLSQP", tol=1e-14,
                   constraints={"type": "eq", "fun": lambda d: d @ G @ d - eps})
    w = np.linalg.solve(G, g)
    assert sol.x == pytest.approx(np.sqrt(eps / (g @ w)) * w, rel=1e-5, abs=1e-7)


def test_the_euclidean_point_gains_less_on_the_figures_ellipse(lecture):
    G, g, eps = np.array([[5.0, 2.0], [2.0, 1.0]]), np.array([1.0, 0.3]), 0.3
    u = g * np.sqrt(eps / (g @ G @ g))
    assert lecture["gain_ratio_euclidean"] == pytest.approx((g @ u) / np.sqrt(eps * g @ np.linalg.solve(G, g)), rel=1e-9)
    assert lecture["gain_ratio_euclidean"] < 0.95


# -- §3 G = M -----------------------------------------------------------------------------------------------
def test_icp_is_the_half_step_to_first_order(lecture):
    # independent: ICP's rotation from SciPy's Kabsch solver, ½D = -½M⁻¹∇F built here
    E, p = _problem()
    x = p.source
    y = E.closest_point(x).point
    R = Rotation.align_vectors(y - y.mean(0), x - x.mean(0))[0]
    t = y.mean(0) - R.apply(x.mean(0))
    # compare the displacements of the points: ICP's rigid motion against the velocity field of ½D
    f = x - y
    grad = 2 * np.concatenate([f.sum(0), np.cross(x, f).sum(0)])
    sx = x.sum(0)
    S = np.array([[0, -sx[2], sx[1]], [sx[2], 0, -sx[0]], [-sx[1], sx[0], 0]])
    M = np.block([[len(x) * np.eye(3), -S], [S, np.sum(x * x) * np.eye(3) - x.T @ x]])
    half = -0.5 * np.linalg.solve(M, grad)
    moved_icp = R.apply(x) + t - x
    moved_half = half[:3] + np.cross(half[3:], x)
    rel = np.linalg.norm(moved_icp - moved_half) / np.linalg.norm(moved_half)
    assert rel < 0.05
    diffs = lecture["icp_half_step_rel_diff"]
    assert diffs[0] < 0.05 and all(a > b for a, b in zip(diffs, diffs[1:]))
    assert lecture["icp_half_step_order"] == pytest.approx(2.0, abs=0.2)


def test_the_line_search_needs_fewer_iterations_than_the_fixed_half(lecture):
    it = lecture["reg_iterations"]
    assert abs(it["icp"] - it["half"]) <= 0.05 * it["half"]          # ICP behaves as the fixed step ½
    assert it["armijo"] < 0.6 * it["half"] and it["wolfe"] < it["armijo"]
    ev = lecture["reg_evaluations"]
    assert ev["armijo"] >= it["armijo"] and ev["wolfe"] >= it["wolfe"] and ev["half"] == it["half"]
    assert ev["wolfe"] < ev["half"]                                  # cheaper in correspondence searches, too
    assert lecture["reg_armijo_steps"] == [1.0]
    assert lecture["reg_wolfe_median_step"] > 1.0


def test_the_measured_rates_are_the_predicted_ones(lecture):
    E, p = _problem()
    lam = _spectrum(E, p.points)
    for key, s in (("half", 0.5), ("one", 1.0)):
        predicted = float(np.max(np.abs(1 - 2 * s * lam)))
        assert lecture["reg_rate_predicted"][key] == pytest.approx(predicted, rel=1e-9)
        assert 1 - lecture["reg_rate_measured"][key] == pytest.approx(1 - predicted, rel=0.1)
    # Armijo at s = 1 passes along every eigenvector iff λ ≤ 1 - c1: that is why backtracking never shortened
    assert lam.max() < 1 - 1e-4


def test_the_registration_loop_gives_the_librarys_poses(lecture):
    assert lecture["reg_loop_vs_library"] < 1e-10


# -- §4 G = F -----------------------------------------------------------------------------------------------
def test_the_fixed_kl_step_bounces_and_the_line_search_converges(lecture):
    task = lqr.default_lqr()
    J_star, theta_star = lqr.optimal_return(task), lqr.optimal_theta(task)
    assert lecture["pg_fixed_kl"]["min"] == pytest.approx(EPS, rel=1e-8)
    assert lecture["pg_fixed_kl"]["max"] == pytest.approx(EPS, rel=1e-8)
    assert lecture["pg_fixed_floor"] > 1e-5
    assert lecture["pg_fixed_min_gap"] > 1e-6 * 1e-3                   # a pass-by, never the floor of the line search
    theta = np.array(lecture["pg_ls_final_theta"])
    assert np.linalg.norm(theta - theta_star.ravel()) < 1e-4
    assert (J_star - lqr.expected_return(task, theta)) / abs(J_star) < 1e-8
    assert 1 <= lecture["pg_ls_iterations"] <= 40


def test_the_natural_gradient_loop_gives_the_librarys_iterates(lecture):
    assert lecture["pg_loop_vs_library"] < 1e-10


# -- §5 invariance --------------------------------------------------------------------------------------------
def test_fisher_and_newton_are_invariant_and_the_euclidean_metric_is_not(lecture):
    gap = lecture["invariance_gap"]
    assert gap["fisher"] < 1e-10 and gap["newton"] < 1e-10
    assert gap["euclid_lqr"] > 0.1 and gap["gradient"] > 0.1
    it = lecture["invariance_iterations"]
    assert it["newton"][0] == it["newton"][1] and it["newton"][0] < 10
    assert it["gradient"][0] != it["gradient"][1] and min(it["gradient"]) > it["newton"][0]
    cond = lecture["lqr_fisher_condition"]
    F0 = lqr.fisher_matrix(lqr.default_lqr(), np.zeros(2))
    assert cond["original"] == pytest.approx(np.linalg.cond(F0), rel=1e-9)
    # θ = θ'S with S = diag(1, 30): F' = S F S, so κ grows by about 30² for a nearly isotropic F
    assert cond["rescaled"] == pytest.approx(np.linalg.cond(np.diag([1.0, 30.0]) @ F0 @ np.diag([1.0, 30.0])), rel=1e-6)


def test_only_the_euclidean_run_depends_on_the_units(lecture):
    gaps = lecture["invariance_final_gap"]
    task = lqr.default_lqr()
    assert gaps["fisher_original"] == pytest.approx(gaps["fisher_rescaled"], rel=1e-6, abs=1e-14)
    assert gaps["fisher_original"] < 1e-8
    assert gaps["identity_original"] < 1e-6                                   # F ≈ cI there: G = I is nearly G = F
    assert np.linalg.cond(lqr.fisher_matrix(task, np.zeros(2))) < 1.05
    assert gaps["identity_rescaled"] > 1e3 * max(gaps["identity_original"], 1e-12)


def test_the_boyd_example_minimiser():
    c0 = np.array([[1.0, 3.0], [1.0, -3.0], [-1.0, 0.0]])
    x = np.array([-0.5 * np.log(2), 0.0])
    assert np.linalg.norm(c0.T @ np.exp(c0 @ x - 0.1)) < 1e-14


def test_every_lecture_claim_is_tested(lecture):
    tested = {
        "slsqp_direction_error", "closed_form_value_error", "gain_ratio_euclidean", "icp_half_step_rel_diff",
        "icp_half_step_order", "reg_iterations", "reg_evaluations", "reg_armijo_steps", "reg_wolfe_median_step",
        "reg_rate_measured", "reg_rate_predicted", "reg_loop_vs_library", "pg_fixed_floor", "pg_fixed_kl",
        "pg_fixed_min_gap", "pg_ls_iterations", "pg_ls_final_theta", "pg_loop_vs_library", "invariance_gap",
        "invariance_iterations", "invariance_final_gap", "lqr_fisher_condition",
    }
    assert set(lecture) == tested


# -- exercise 09, "See it work" on the solution -----------------------------------------------------------------
def test_the_solutions_iterates_are_invariant_with_the_fisher_metric_only(solution):
    gap = solution["see_invariance_gap"]
    assert gap["fisher"] < 1e-10
    assert gap["identity"] > 0.1


def test_the_solution_reaches_the_registration_models_maximiser(solution):
    assert solution["see_registration_distance"] < 1e-4


def test_every_solution_claim_is_tested(solution):
    assert set(solution) == {"see_invariance_gap", "see_registration_distance"}
