"""Every number notebook 02 and its exercise solution quote, against independent truth: closed forms
(the spectrum of M⁻¹H built here from the points and normals, s* = 1/(λmin + λmax), ρ(s*) = (κ−1)/(κ+1),
ICP's 1 − λmin, the stability limit 1/λmax), finite differences, round-off levels, predictions made in
the notebook (measured rates against predicted ones, compared as convergence speeds), slopes and
orderings. The last test of each notebook checks that no recorded claim goes untested."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import eigh

from course.registration import Ellipsoid
from course.registration.problems import misaligned

LECTURE = "notebooks/02_gradient_registration.ipynb"
SOLUTION = "solutions/02_gradient_registration.ipynb"
ROUND_OFF = 1e-12


def _spectrum(axes=(1.0, 0.7, 0.45), n=300, seed=0):
    """λ(M⁻¹H) at the solution, written out here (not with the library's plane_matrix/motion_matrix):
    H = Σ h hᵀ with h = (n, x × n), M = Σ AᵀA with A = (I, −[x]×)."""
    E = Ellipsoid(axes)
    x = misaligned(E, n=n, angle_deg=10.0, shift=0.05, seed=seed).points
    nrm = E.closest_point(x).normal
    h = np.hstack([nrm, np.cross(x, nrm)])
    H = h.T @ h
    M = np.zeros((6, 6))
    for xi in x:
        K = np.array([[0.0, -xi[2], xi[1]], [xi[2], 0.0, -xi[0]], [-xi[1], xi[0], 0.0]])
        A = np.hstack([np.eye(3), -K])
        M += A.T @ A
    return eigh(H, M, eigvals_only=True)


def _speed_gap(measured, predicted):
    """|log ρ_measured / log ρ_predicted − 1|: convergence *speeds* compared (ρ near 1 hides errors)."""
    return abs(math.log(measured) / math.log(predicted) - 1)


# -- §1–2 velocity field, gradient, stationarity ------------------------------------------------------
def test_velocity_field_and_gradient(lecture):
    assert 1e-8 < lecture["velocity_error"] < 1e-5          # O(t) with t = 1e-6
    assert lecture["gradient_fd_error"] < 1e-7              # central differences, h = 1e-5


def test_residuals_balance_at_the_noisy_optimum(lecture):
    assert 0.008 < lecture["residual_rms_at_optimum"] < 0.012   # of the size of the noise σ = 0.01
    assert lecture["force_balance"] < 1e-10
    assert lecture["torque_balance"] < 1e-10


# -- §3 the metric M and the Lagrangian ----------------------------------------------------------------
def test_metric_blocks(lecture):
    assert lecture["metric_quadratic_form_error"] < ROUND_OFF
    assert lecture["metric_library_error"] < ROUND_OFF
    assert lecture["cross_terms_centred"] < ROUND_OFF


def test_nothing_beats_the_lagrangian_maximiser(lecture):
    assert lecture["bruteforce_exceeding"] == 0
    assert 0.95 < lecture["bruteforce_best_ratio"] <= 1.0
    # 200 000 uniform samples on S⁵: the best comes within a few degrees
    assert 0.0 < lecture["bruteforce_best_angle_deg"] < 15.0
    # the value at angle φ is cos φ of the maximum
    assert lecture["bruteforce_best_ratio"] == pytest.approx(math.cos(math.radians(lecture["bruteforce_best_angle_deg"])),
                                                             abs=1e-9)
    assert lecture["slsqp_error"] < 1e-6
    assert 0.0 < lecture["euclidean_decrease_ratio"] < 1.0  # Cauchy–Schwarz: strictly less off the M direction


def test_only_the_metric_direction_is_independent_of_the_origin(lecture):
    assert lecture["metric_field_change_under_shift"] < 1e-10
    assert lecture["euclidean_field_change_under_shift"] > 0.1


# -- §4 exponential map vs linear update --------------------------------------------------------------
def test_the_linear_update_stretches_by_the_closed_form(lecture):
    theta = lecture["linear_update_stretch_30deg"]["theta"]
    # the largest stretch is √(1 + θ²) − 1 (pairs perpendicular to the axis); the sample gets close to it
    bound = math.sqrt(1 + theta**2) - 1
    assert 0.8 * bound < lecture["linear_update_stretch_30deg"]["change"] <= bound * (1 + 1e-9)
    assert lecture["exp_update_stretch_max"] < 1e-12
    assert lecture["linear_update_stretch_slope"] == pytest.approx(2.0, abs=0.05)


# -- §5 line searches and the loop ---------------------------------------------------------------------
def test_our_wolfe_search_is_scipys(lecture):
    assert lecture["wolfe_vs_scipy"]["ours"] == pytest.approx(lecture["wolfe_vs_scipy"]["scipy"], rel=1e-6)
    assert lecture["armijo_vs_scipy_default"]["armijo"] == 1.0
    assert lecture["armijo_vs_scipy_default"]["scipy_c2_0.9"] == 1.0
    assert lecture["wolfe_conditions"]["decrease"] >= 1e-4
    assert lecture["wolfe_conditions"]["slope"] <= 0.1


def test_the_loop_gives_the_library_iterates(lecture):
    assert max(lecture["loop_vs_library"].values()) < 1e-12
    stop = lecture["stopping_test_iterations"]
    assert stop["success"] and stop["loop"] == stop["library"]
    # e_k ≈ ρ(s*)^k e_0 from about 0.17 to a step of 1e-6: roughly log(1e-6 / 0.17) / log ρ(s*) iterations
    lam = _spectrum()
    rho = (lam[-1] - lam[0]) / (lam[-1] + lam[0])
    assert 0.5 * math.log(1e-6 / 0.17) / math.log(rho) < stop["library"] < 1.5 * math.log(1e-6 / 0.17) / math.log(rho)


def test_the_linear_update_leaves_a_floor(lecture):
    floor = lecture["linear_update_floor"]
    assert floor["linear"] > 100 * floor["exp"]
    assert lecture["linear_update_shape_change"] > 1e-3


# -- §6 the linear-rate theory ---------------------------------------------------------------------------
def test_spectrum_and_best_step_follow_the_closed_form(lecture):
    lam = _spectrum()
    assert np.allclose(lecture["spectrum"], lam, rtol=1e-8, atol=1e-12)
    assert all(0.0 <= v <= 1.0 for v in lecture["spectrum"])
    assert lecture["best_step"] == pytest.approx(1 / (lam[0] + lam[-1]), rel=1e-9)
    kappa = lam[-1] / lam[0]
    assert lecture["best_rate"] == pytest.approx((kappa - 1) / (kappa + 1), rel=1e-9)
    assert lecture["icp_rate_predicted"] == pytest.approx(1 - lam[0], rel=1e-9)
    assert lecture["stability_limit"] == pytest.approx(1 / lam[-1], rel=1e-9)
    assert lecture["best_step"] != pytest.approx(1.0, abs=0.2)   # the default problem's best step is not 1


def test_measured_rates_are_the_predicted_ones(lecture):
    sweep = lecture["rate_sweep"]
    lam = np.array(lecture["spectrum"])
    for s, m, p in zip(sweep["steps"], sweep["measured"], sweep["predicted"]):
        assert p == pytest.approx(np.max(np.abs(1 - 2 * s * lam)), rel=1e-9)
        assert _speed_gap(m, p) < 0.10, (s, m, p)
    # the V: falls to s*, then rises
    best = int(np.argmin(sweep["measured"]))
    assert sweep["steps"][best] == pytest.approx(lecture["best_step"])
    beyond = lecture["beyond_stability"]
    assert beyond["step"] > lecture["stability_limit"]
    assert beyond["measured"] > 1.0
    assert abs((beyond["measured"] - 1) / (beyond["predicted"] - 1) - 1) < 0.10


def test_icp_is_the_half_step_to_first_order(lecture):
    gap = np.array(lecture["icp_half_step_gap"])      # at 10°, 5°, 2.5°
    slope = np.polyfit(np.log([10.0, 5.0, 2.5]), np.log(gap), 1)[0]
    assert 0.8 < slope < 1.5
    assert gap[-1] < 0.01


# -- §7 line searches over a run ---------------------------------------------------------------------------
def test_the_first_line_search(lecture):
    lam = np.array(lecture["spectrum"])
    s_exact = lecture["exact_step"]
    assert abs(s_exact - 1.0) > 0.3
    # the model's range for the exact minimiser: [1/(2λmax), 1/(2λmin)]
    assert 1 / (2 * lam[-1]) <= s_exact <= 1 / (2 * lam[0])
    ratio = lecture["phi_one_ratio"]
    assert ratio["bound"] == pytest.approx(np.max((1 - 2 * lam) ** 2))
    assert 0.0 < ratio["ratio"] <= ratio["bound"]


def test_armijo_is_the_fixed_step_one_and_wolfe_beats_the_best_fixed_step(lecture):
    rates = lecture["method_rates"]
    sweep = dict(zip(lecture["rate_sweep"]["steps"], lecture["rate_sweep"]["predicted"]))
    assert lecture["armijo_is_fixed_one"]["unit_steps"] == 1.0
    assert lecture["armijo_is_fixed_one"]["pose_gap"] < ROUND_OFF
    assert rates["armijo"] == pytest.approx(rates["fixed 1"], rel=1e-9)
    assert _speed_gap(rates["fixed 1"], sweep[1.0]) < 0.10
    assert _speed_gap(rates["fixed 1/2"], sweep[0.5]) < 0.10
    # ordering per iteration: ICP's step slowest, then 1, then s*, Wolfe at least as fast as s* predicts
    assert rates["fixed 1/2"] > rates["fixed 1"] > rates["best fixed"]
    w = lecture["wolfe_rate_vs_best_fixed"]
    assert w["wolfe"] == rates["wolfe"] and w["best_fixed_predicted"] == lecture["best_rate"]
    assert w["wolfe"] <= w["best_fixed_predicted"]
    late = lecture["wolfe_late_steps"]
    assert late["alternating"] > 0.9
    assert late["long"] > lecture["stability_limit"] and late["short"] < lecture["best_step"]
    nfev = lecture["evaluations_per_iteration"]
    assert nfev["best fixed"] == nfev["fixed 1/2"] == nfev["fixed 1"] == 1.0
    assert nfev["wolfe"] > nfev["armijo"] > 1.0


def test_every_lecture_claim_is_tested(lecture):
    tested = {
        "velocity_error", "gradient_fd_error", "residual_rms_at_optimum", "force_balance", "torque_balance",
        "metric_quadratic_form_error", "metric_library_error", "cross_terms_centred", "bruteforce_exceeding",
        "bruteforce_best_ratio", "bruteforce_best_angle_deg", "slsqp_error", "euclidean_decrease_ratio",
        "metric_field_change_under_shift", "euclidean_field_change_under_shift", "linear_update_stretch_30deg",
        "exp_update_stretch_max", "linear_update_stretch_slope", "wolfe_vs_scipy", "armijo_vs_scipy_default",
        "wolfe_conditions", "loop_vs_library", "stopping_test_iterations", "linear_update_floor",
        "linear_update_shape_change", "spectrum", "best_step", "best_rate", "icp_rate_predicted",
        "stability_limit", "beyond_stability", "rate_sweep", "icp_half_step_gap", "exact_step", "phi_one_ratio",
        "method_rates", "armijo_is_fixed_one", "wolfe_late_steps", "evaluations_per_iteration",
        "wolfe_rate_vs_best_fixed",
    }
    assert set(lecture) == tested


# -- the exercise's "See it work" ------------------------------------------------------------------------
def test_the_solution_measures_what_it_predicts(solution):
    lam = _spectrum((1.0, 0.6, 0.4), n=100, seed=5)
    predicted = solution["predicted_rates"]
    assert predicted["step_one"] == pytest.approx(np.max(np.abs(1 - 2 * lam)), rel=1e-9)
    assert predicted["best"] == pytest.approx((lam[-1] - lam[0]) / (lam[-1] + lam[0]), rel=1e-9)
    measured = solution["measured_rates"]
    assert measured["best_step"] == pytest.approx(1 / (lam[0] + lam[-1]), rel=1e-9)
    assert _speed_gap(measured["loop"], predicted["step_one"]) < 0.10
    assert _speed_gap(measured["best_fixed"], predicted["best"]) < 0.10
    assert measured["best_fixed"] < measured["loop"]
    # backtracking from s = 1 took s = 1 at every iteration: the poses are those of the fixed step 1
    assert solution["loop_vs_step_one"] < 1e-12


def test_on_the_plane_the_solution_halves_the_step(solution):
    plane = solution["plane_run"]
    assert plane["first_step"] == pytest.approx(0.5, abs=1e-9)
    assert plane["rms_start"] > 0.01 and plane["rms_end"] < 1e-12
    assert plane["iterations"] <= 10


def test_every_solution_claim_is_tested(solution):
    assert set(solution) == {"loop_vs_step_one", "measured_rates", "predicted_rates", "plane_run"}
