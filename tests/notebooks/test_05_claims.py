"""Every number notebook 05 (and its exercise's "See it work") states, against independent truth:
closed forms recomputed here by another route, Monte Carlo run here, the notebook's own predictions
(measured against predicted), and the rates of the derivation."""

from __future__ import annotations

import numpy as np
import pytest

from course.policy_gradient import finite_differences as fdm
from course.policy_gradient import lqr

LECTURE = "notebooks/05_finite_differences.ipynb"
SOLUTION = "solutions/05_finite_differences.ipynb"
THETA0 = np.array([-0.4, -1.2])


@pytest.fixture(scope="module")
def c(lecture):
    return lecture


@pytest.fixture(scope="module")
def task():
    return lqr.default_lqr()


def _hessian(task, theta):
    return fdm.central_differences(lambda t: lqr.return_gradient(task, t), theta, 1e-5)


# --- 1. the set-up -------------------------------------------------------------------------------
def test_closed_form_returns_and_the_optimum(c, task):
    assert c["J0"] == pytest.approx(lqr.expected_return(task, THETA0), rel=1e-12)
    theta_star = lqr.optimal_theta(task)
    assert np.linalg.norm(lqr.return_gradient(task, theta_star)) < 1e-6          # θ* is stationary ...
    assert c["J_star"] == pytest.approx(lqr.expected_return(task, theta_star), rel=1e-12)
    assert np.all(np.linalg.eigvalsh(_hessian(task, theta_star)) < 0)              # ... and a maximum
    assert c["J_star"] > c["J0"]


def test_monte_carlo_mean_of_the_H_rewards_is_the_closed_form(c):
    assert abs(c["mc_z"]) < 4


def test_the_transcripts_extra_reward_by_the_state_moments(c, task):
    """E[r_H] = -(tr(Q_θ Σ_H) + tr(RW)) with Σ_H = A_θ Σ_{H-1} A_θᵀ + BWBᵀ (another route than J_{H+1} - J_H)."""
    th = task.policy.gain(THETA0)
    acl = lqr.closed_loop(task, th)
    sig_last = lqr.state_moments(task, th)[-1]
    sig_h = acl @ sig_last @ acl.T + task.noise_input
    r_h = -(np.trace((task.Q + th.T @ task.R @ th) @ sig_h) + np.trace(task.R @ task.W))
    assert c["extra_reward"] == pytest.approx(r_h, rel=1e-9)
    assert abs(c["extra_reward"]) < 0.05 * abs(c["J0"])


def test_return_noise_against_monte_carlo(c, task):
    r = lqr.simulate(task, THETA0, 40_000, np.random.default_rng(99)).returns
    assert c["s0_over_J"] == pytest.approx(r.std() / abs(c["J0"]), rel=0.05)
    assert c["sigma_batch"] == pytest.approx(r.std() / np.sqrt(200), rel=0.05)


# --- 2. the regression -----------------------------------------------------------------------------
def test_the_loops_in_the_open_are_the_library(c):
    assert c["loop_vs_library"] < 1e-10
    assert c["ascent_loop_vs_train"] < 1e-10


def test_forward_on_antithetic_pairs_is_central(c):
    assert c["antithetic_forward_is_central"] < 1e-9


# --- 3. how many perturbations ---------------------------------------------------------------------
def test_gaussian_directions_need_more_perturbations_orthogonal_ones_do_not(c):
    predicted = np.sqrt(4 / (4 - 3)) / np.sqrt(16 / (16 - 3))                    # √(I/(I-K-1)) at I = 4 over I = 16
    assert 1.3 < c["gauss_I4_over_I16"] < 1.5 * predicted                         # heavy-tailed at I = 4: a band
    assert c["orth_spread"] < 1.25                                                # predicted: flat
    assert c["gauss_I16_over_orth"] == pytest.approx(np.sqrt(16 / 13), rel=0.2)


# --- 4. truncation ---------------------------------------------------------------------------------
def test_truncation_orders_and_constants(c):
    assert c["bias_slope_forward"] == pytest.approx(1.0, abs=0.05)
    assert c["bias_slope_central"] == pytest.approx(2.0, abs=0.05)
    assert c["bias_ratio_forward"] == pytest.approx(1.0, abs=0.01)                # (h/2)·diag ∇²J at h = 1e-3
    assert c["bias_ratio_central"] == pytest.approx(1.0, abs=0.01)                # (h²/6)·∂³J at h = 1e-3


# --- 5. the best step --------------------------------------------------------------------------------
def test_predicted_best_step_from_independent_derivatives(c, task):
    """2^{3/4}√(σ/M₂) and (3σ/M₃)^{1/3}, with σ from Monte Carlo and M₂, M₃ from a Hessian computed
    here by central differences of J itself (not of the gradient)."""
    r = lqr.simulate(task, THETA0, 40_000, np.random.default_rng(98)).returns
    sigma = r.std() / np.sqrt(200)
    h = 1e-3
    d2 = [(lqr.expected_return(task, THETA0 + h * e) - 2 * c["J0"] + lqr.expected_return(task, THETA0 - h * e)) / h**2
          for e in np.eye(2)]
    h3 = 1e-2
    d3 = [(lqr.expected_return(task, THETA0 + 2 * h3 * e) - 2 * lqr.expected_return(task, THETA0 + h3 * e)
           + 2 * lqr.expected_return(task, THETA0 - h3 * e) - lqr.expected_return(task, THETA0 - 2 * h3 * e)) / (2 * h3**3)
          for e in np.eye(2)]
    m2, m3 = np.sqrt(np.mean(np.square(d2))), np.sqrt(np.mean(np.square(d3)))
    assert c["h_pred_forward"] == pytest.approx(2**0.75 * np.sqrt(sigma / m2), rel=0.03)
    assert c["h_pred_central"] == pytest.approx((3 * sigma / m3) ** (1 / 3), rel=0.03)


@pytest.mark.parametrize("method", ["forward", "central"])
def test_measured_best_step_is_where_predicted(c, method):
    # the exact expectation keeps every Taylor order: within 35 % of the leading-order prediction
    assert abs(np.log(c[f"h_exact_{method}"] / c[f"h_pred_{method}"])) < np.log(1.35)
    # the measured minimum (40 estimates per h, a parabola through the three lowest points) at the exact one
    assert abs(np.log(c[f"h_meas_{method}"] / c[f"h_exact_{method}"])) < np.log(1.25)


# --- 6. rates ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("method, rate", [("forward", -1 / 4), ("central", -1 / 3)])
def test_finite_difference_rates(c, method, rate):
    assert c[f"slope_asymptotic_{method}"] == pytest.approx(rate, abs=0.01)      # the derivation's exponent
    assert c[f"slope_measured_{method}"] == pytest.approx(c[f"slope_exact_{method}"], abs=0.05)   # measured = exact
    assert c[f"slope_measured_{method}"] == pytest.approx(rate, abs=0.05)                 # issue 9: within 0.05
    assert rate - 0.07 < c[f"slope_exact_{method}"] < rate                        # steeper before the asymptotics (C/N)
    assert 1e3 < c[f"onset_{method}"] < 1e8
    # a fixed step: flatter than the tuned one, towards its bias floor
    assert c[f"slope_fixed_{method}"] > c[f"slope_measured_{method}"] + 0.1
    assert c[f"fixed_floor_{method}"] > 0


@pytest.mark.parametrize("method", ["reinforce", "gpomdp"])
def test_likelihood_ratio_rate(c, method):
    assert c[f"slope_measured_{method}"] == pytest.approx(-0.5, abs=0.05)


def test_crossover_of_likelihood_ratio_and_central_differences(c):
    assert 0.5 < c["lr_over_central_at_3600"] < 2.0
    assert 3e2 < c["lr_central_crossover"] < 1e6


# --- 7. the parameterisation ---------------------------------------------------------------------------
@pytest.mark.parametrize("name, review", [("theta0", 635), ("theta_star", 216)])
def test_conditioning_by_the_chain_rule(c, task, name, review):
    """κ(S ∇²J S) / κ(∇²J) from the default task's Hessian (chain rule), against the notebook, which
    measured the Hessian of the re-scaled task itself; the review measured 635 and 216."""
    theta = THETA0 if name == "theta0" else lqr.optimal_theta(task)
    h = _hessian(task, theta)
    s = np.diag([1.0, 30.0])
    ratio = np.linalg.cond(s @ h @ s) / np.linalg.cond(h)
    assert c[f"cond_ratio_{name}"] == pytest.approx(ratio, rel=0.01)
    assert c[f"cond_ratio_{name}"] == pytest.approx(review, rel=0.01)
    assert c[f"cond_ratio_{name}"] < 900                                          # κ(S)² bounds it
    assert c[f"cond_approx_{name}"] == pytest.approx(c[f"cond_ratio_{name}"], rel=0.03)


def test_a_bad_parameterisation_costs_finite_differences(c):
    assert c["best_rescaled"] > 3 * c["best_original"]
    assert 0.85 < c["per_parameter_curve_ratio"] < 1.18                         # per-parameter steps: the same estimator


# --- 8. the ascent loop ---------------------------------------------------------------------------------
def test_robbins_monro_steps_beat_a_constant_step(c):
    assert c["late_gap_rm"] < c["late_gap_constant_005"] / 1.5                  # the noise floor of α = 0.05
    assert c["late_gap_rm"] < c["late_gap_constant_001"]                        # and the slow start of α = 0.01
    assert 0 < c["late_gap_rm"] < 0.1


def test_every_lecture_claim_is_tested(c):
    per_method = {f"{name}_{m}" for m in ("forward", "central") for name in (
        "bias_slope", "bias_ratio", "h_pred", "h_exact", "h_meas", "slope_measured", "slope_exact",
        "slope_asymptotic", "slope_fixed", "fixed_floor", "onset")}
    tested = per_method | {
        "J0", "J_star", "mc_z", "extra_reward", "s0_over_J", "sigma_batch", "loop_vs_library",
        "antithetic_forward_is_central", "gauss_I4_over_I16", "orth_spread", "gauss_I16_over_orth",
        "slope_measured_reinforce", "slope_measured_gpomdp", "lr_central_crossover", "lr_over_central_at_3600",
        "cond_ratio_theta0", "cond_ratio_theta_star", "cond_approx_theta0", "cond_approx_theta_star",
        "best_original", "best_rescaled", "best_rescaled_per_parameter", "per_parameter_curve_ratio",
        "ascent_loop_vs_train", "late_gap_constant_005", "late_gap_constant_001", "late_gap_rm"}
    assert set(c) == tested


def test_per_parameter_steps_restore_the_best_error(c):
    # the same estimator as in the original parameters, on fresh roll-outs (30 estimates per h): a band
    assert 0.7 < c["best_rescaled_per_parameter"] / c["best_original"] < 1.4


# --- the exercise's "See it work" (solution notebook) ---------------------------------------------------
def test_solution_best_step_is_the_derived_one(solution):
    """Forward differences, design hI on J = -½θᵀAθ + bᵀθ, A = [[4, 1], [1, 2]], noise σ = 0.01 on each
    of the K + 1 = 3 evaluations: MSE(h) = (h²/4)(A₁₁² + A₂₂²) + 2Kσ²/h² (exact for a quadratic), so
    h* = (8Kσ²/(A₁₁² + A₂₂²))^{1/4} and MSE(2h*)/MSE(h*) = (4 + 1/4)/2."""
    h_star = (8 * 2 * 0.01**2 / (4.0**2 + 2.0**2)) ** 0.25
    assert solution["see_h_measured"] == pytest.approx(h_star, rel=0.1)
    assert solution["see_ratio_measured"] == pytest.approx(np.sqrt(4.25 / 2), rel=0.1)


@pytest.mark.parametrize("method", ["central", "forward"])
def test_solution_ascent_reaches_the_optimum(solution, task, method):
    start = (lqr.optimal_return(task) - lqr.expected_return(task, THETA0)) / abs(lqr.optimal_return(task))
    assert 0 < solution[f"see_final_gap_{method}"] < min(0.1, start / 3)


def test_every_solution_claim_is_tested(solution):
    assert set(solution) == {"see_h_measured", "see_ratio_measured", "see_final_gap_central", "see_final_gap_forward"}
