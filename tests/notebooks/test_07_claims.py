"""Every number notebook 07 and its exercise solution quote, against independent truth: finite
differences and closed forms (the score, the LQR's ∇J and J*), z-scores of an unbiased estimate,
variances predicted in the notebook from an independent pilot batch, the noise floor predicted by
the linearised iteration, slopes against their theoretical values, orderings and bands. The last
test of each notebook checks that no recorded claim goes untested."""

from __future__ import annotations

import numpy as np
import pytest

from course.policy_gradient import lqr
from course.policy_gradient.finite_differences import central_differences

LECTURE = "notebooks/07_reinforce.ipynb"
SOLUTION = "solutions/07_reinforce.ipynb"

# Bonferroni bounds for the largest |z| of n standard normals at 1 %: P(max |z| > c) ≤ n · 2Φ(−c).
Z_6, Z_16, Z_42 = 3.0, 3.5, 3.5    # n = 6: 1.6 %; n = 16: 0.7 %; n = 42: 2 %


LECTURE_TESTED: set[str] = set()


def covers(*names):
    LECTURE_TESTED.update(names)


# -- §1–2 the identity and the dynamics ----------------------------------------------------------
covers("score_formula_error", "dynamics_drop_out_error", "z_max_systems")


def test_the_score_and_the_full_log_density(lecture):
    assert lecture["score_formula_error"] < 1e-7        # central differences with h = 1e-6
    assert lecture["dynamics_drop_out_error"] < 1e-6    # h = 1e-5 on a log-density of size ~100


def test_the_model_free_estimator_is_unbiased_on_three_systems(lecture):
    assert lecture["z_max_systems"] < Z_6


# -- §3 E[∇log p] = 0 ----------------------------------------------------------------------------
covers("z_max_score_mean")


def test_the_mean_score_is_zero(lecture):
    assert lecture["z_max_score_mean"] < Z_42


# -- §4–5 baselines and GPOMDP ---------------------------------------------------------------------
covers("z_max_fixed_baselines", "z_max_inbatch_baselines", "variance_prediction", "variance_reduction",
       "component_vs_scalar_baseline", "inbatch_vs_fixed_variance", "gpomdp_baseline_component_spread")


def test_no_estimator_is_measurably_biased(lecture):
    assert lecture["z_max_fixed_baselines"] < Z_16
    assert lecture["z_max_inbatch_baselines"] < Z_16


def test_the_variances_are_where_the_pilot_batch_predicts(lecture):
    v = lecture["variance_prediction"]
    assert v["largest difference in standard errors"] < 3.0
    assert v["largest relative difference"] < 0.3


def test_baselines_and_the_per_step_form_reduce_the_variance(lecture):
    r = lecture["variance_reduction"]                       # variance of plain REINFORCE / variance of each
    assert r["REINFORCE"] == 1.0
    assert all(v > 1.0 for k, v in r.items() if k != "REINFORCE")
    # each of the two ideas alone, and both together (what the prose says: together they cut it most)
    assert r["GPOMDP, optimal b_t,h"] == max(r.values())
    assert r["GPOMDP, optimal b_t,h"] > max(r["REINFORCE, optimal b_h"], r["GPOMDP"])
    assert r["REINFORCE, optimal b_h"] > r["REINFORCE, b = mean return"]   # the mean return is not the optimum


def test_the_per_component_baseline_is_never_worse_and_here_buys_little(lecture):
    reinforce, gpomdp = lecture["component_vs_scalar_baseline"]
    assert 0.99 < reinforce < 1.1 and 0.99 < gpomdp < 1.1


def test_in_batch_baselines_lower_the_variance(lecture):
    assert lecture["inbatch_vs_fixed_variance"] < 1.0


def test_the_gpomdp_baseline_depends_on_the_component(lecture):
    assert lecture["gpomdp_baseline_component_spread"] > 0.05


# -- §6 the loop in the open ---------------------------------------------------------------------
covers("loop_matches_library")


def test_the_loop_gives_the_library_iterates(lecture):
    assert lecture["loop_matches_library"] < 1e-10


# -- §7 step sizes -------------------------------------------------------------------------------
covers("baseline_shrinkage", "oscillator_curvatures", "floor_predicted", "floor_measured", "floor_slopes",
       "schedule_final_gaps", "constant_median_floor", "summable_end_point", "late_slopes")


def test_the_in_batch_baseline_shrinks_the_estimate(lecture):
    # 2000 estimates at θ* ± 0.1 give the slope to about ±0.03 of ∇J's: well below 1 is a real bias
    assert 0.5 < lecture["baseline_shrinkage"] < 0.9


def test_the_oscillator_curvatures(lecture):
    task = lqr.default_lqr()
    hessian = central_differences(lambda t: lqr.return_gradient(task, t), lqr.optimal_theta(task), 1e-4)
    np.testing.assert_allclose(lecture["oscillator_curvatures"], np.linalg.eigvalsh(-hessian), rtol=1e-4)


def test_the_noise_floor_is_where_the_linearised_iteration_predicts(lecture):
    predicted = np.array(lecture["floor_predicted"])
    measured = np.array(lecture["floor_measured"]["mean"])
    se = np.array(lecture["floor_measured"]["standard error"])
    assert np.all(np.abs(measured - predicted) < 3 * se)
    assert np.all(np.abs(measured / predicted - 1) < 0.2)


def test_the_floor_is_proportional_to_the_step(lecture):
    measured, predicted = lecture["floor_slopes"]
    assert 1.0 < predicted < 1.2                 # 1 to first order, the (2 − αm) term adds a little
    assert measured == pytest.approx(predicted, abs=0.1)


def test_the_three_schedules(lecture):
    final = lecture["schedule_final_gaps"]
    constant, rm, summable = final["constant α0"], final["Robbins–Monro α0/(1 + h/10)"], final["summable α0/(1 + h/10)²"]
    assert rm < constant < summable
    assert summable > 10 * constant                  # stops short, far above the constant step's floor
    floor = lecture["constant_median_floor"]
    assert floor["measured"] == pytest.approx(floor["predicted"], rel=0.25)
    end = lecture["summable_end_point"]
    assert 0.6 < end["measured"] / end["predicted"] < 1.4
    slopes = lecture["late_slopes"]
    assert slopes["Robbins–Monro"] < -0.5                              # keeps falling
    assert abs(slopes["constant"]) < 0.25 and abs(slopes["summable"]) < 0.25   # flat: floor, stopped


# -- §8 trade-offs ---------------------------------------------------------------------------------
covers("parameter_vectors_asked", "fd_over_lr_error", "error_slopes", "sigma_slopes", "sigma_range_effect")


def test_no_perturbations(lecture):
    asked = lecture["parameter_vectors_asked"]
    assert asked["likelihood ratio"] == 1
    assert asked["finite differences"] == 2 * (2 * 2)        # central differences, I = 2K perturbations, K = 2


def test_accuracy_against_finite_differences_as_the_prose_says(lecture):
    r = lecture["fd_over_lr_error"]                          # [geometric mean, min, max] of FD error / LR error
    assert r["REINFORCE"][2] < 1.0                           # FD more accurate than plain REINFORCE at every budget
    assert 0.8 < r["REINFORCE + optimal b_h"][0] < 1.5       # about as accurate
    assert r["GPOMDP + optimal b_t,h"][1] > 1.0              # GPOMDP + baseline more accurate at every budget


def test_likelihood_ratio_errors_fall_like_one_over_root_n(lecture):
    slopes = lecture["error_slopes"]
    for k in ("REINFORCE", "REINFORCE + optimal b_h", "GPOMDP + optimal b_t,h"):
        assert slopes[k] == pytest.approx(-0.5, abs=0.1), k


def test_the_error_grows_like_one_over_sigma(lecture):
    for k, slope in lecture["sigma_slopes"].items():
        assert slope == pytest.approx(-1.0, abs=0.15), k
    effect = lecture["sigma_range_effect"]
    assert effect["error"] > 30 and effect["gradient norm"] < 3


# -- §9 CartPole -----------------------------------------------------------------------------------
covers("cartpole_variance_ratio")


def test_cartpole_variance_over_seeds_as_the_prose_says(lecture):
    for where, r in lecture["cartpole_variance_ratio"].items():
        assert r["REINFORCE"] == [1.0, 1.0, 1.0]
        for k in ("REINFORCE + optimal b_h", "GPOMDP + optimal b_t,h", "GPOMDP + state b(x, t)"):
            assert r[k][2] < 1.0, (where, k)                     # every seed: a lower variance
            assert r[k][1] <= r[k][0] <= r[k][2]
        for k in ("GPOMDP + optimal b_t,h", "GPOMDP + state b(x, t)"):
            assert r[k][0] < r["REINFORCE + optimal b_h"][0], (where, k)   # the per-step form lowers it most
        assert 0.7 < r["GPOMDP + state b(x, t)"][0] / r["GPOMDP + optimal b_t,h"][0] < 1.3   # about as well


def test_every_lecture_claim_is_tested(lecture):
    assert set(lecture) == LECTURE_TESTED


# -- the exercise's "See it work" (solution notebook) ----------------------------------------------
SOLUTION_CLAIMS = {"environment_matches_library", "baseline_ratio_measured", "your_loop_schedules", "best_step_simulated"}


def _variance_ratio(theta=0.0, c=1.0, sigma=0.5, r0=5.0):
    """Var[s r] / Var[s (r − b*)] for u ~ N(θ, σ²), r = r0 − (u − c)², by numerical quadrature (not the moments)."""
    z = np.linspace(-12, 12, 200_001)
    w = np.exp(-z**2 / 2) / np.sqrt(2 * np.pi) * (z[1] - z[0])
    s, r = z / sigma, r0 - (theta + sigma * z - c) ** 2
    b = np.sum(w * s**2 * r) / np.sum(w * s**2)
    var = lambda y: np.sum(w * y**2) - np.sum(w * y) ** 2
    return var(s * r) / var(s * (r - b))


def test_the_exercise_environment_is_the_library_simulator(solution):
    assert solution["environment_matches_library"] < 1e-12


def test_the_baseline_ratio_is_predicted_and_measured(solution):
    r = solution["baseline_ratio_measured"]
    assert r["predicted"] == pytest.approx(_variance_ratio(), rel=1e-6)
    assert r["measured"] == pytest.approx(r["predicted"], rel=0.1)     # 4000 batches: a few per cent


def test_the_students_loop_behaves_as_the_lectures(solution, lecture):
    late = solution["your_loop_schedules"]
    # the same task, α = 0.01 and 20 roll-outs: the lecture's predicted floor (its second step size)
    floor = lecture["floor_predicted"][1]
    assert 0.4 < late["constant"] / floor < 2.5                        # 4 runs × 40 correlated iterations
    assert late["summable"] > 5 * max(late["constant"], late["Robbins–Monro"])   # stopped short
    assert 0.6 < late["summable"] / lecture["summable_end_point"]["predicted"] < 1.6


def test_the_best_constant_step_is_where_the_student_predicts(solution):
    b = solution["best_step_simulated"]
    a = np.linspace(1e-5, 1.9 / 12, 200_001)                           # the closed form of Q4, c = 12, s² = 3, e0 = 0.45
    q = (1 - 12 * a) ** 80
    assert b["predicted"] == pytest.approx(np.min(6 * (q * 0.45**2 + (1 - q) * a * 3 / (12 * (2 - 12 * a)))), rel=1e-4)
    # 100 000 simulated runs: the mean of e² to about 0.5 %
    assert b["measured at your step"] == pytest.approx(b["predicted"], rel=0.03)
    assert b["measured at your step"] <= 1.03 * b["best simulated on the grid"]   # no grid step does better


def test_every_solution_claim_is_tested(solution):
    assert set(solution) == SOLUTION_CLAIMS
