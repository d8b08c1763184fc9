"""Every number notebook 04 quotes, against independent truth: the truncation orders of the motions
(2 and 3), finite differences of the true objective (the exact Hessian), the library's iterates (the
loop written out), rates predicted in the notebook from the matrices at the optimum (measured within
10 %), quadratic orders (fitted order >= 1.8), the Wilson interval recomputed from its closed form
(standard library only), ICP's rate recomputed from M and H built here, and identities between the
paired counts. The last test checks that no recorded claim goes untested.

The solution of exercise 04 (solutions/04_quadratic_registration.ipynb): its "See it work" updates the
pose through exp (a rigid motion) and reaches round-off (< 1e-12, review item 1), its loop gives the
library's iterates, Gauss–Newton's measured rate at non-zero residual is the one predicted from
I − B⁻¹H* (H* recomputed here by finite differences of the true objective), and Newton is quadratic."""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np
import pytest
from scipy.linalg import eigh


LECTURE = "notebooks/04_quadratic_registration.ipynb"
SOLUTION = "solutions/04_quadratic_registration.ipynb"


def wilson(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval, closed form: (p + z²/2n ± z √(p(1−p)/n + z²/4n²)) / (1 + z²/n)."""
    z = NormalDist().inv_cdf(0.5 + confidence / 2)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def test_wilson_formula_on_known_values():
    # Wilson (1927) / Agresti & Coull (1998), Table: 0 of 20 -> [0, 0.161], 10 of 20 -> [0.299, 0.701]
    assert wilson(0, 20)[0] == pytest.approx(0.0, abs=1e-12)
    assert wilson(0, 20)[1] == pytest.approx(0.1611, abs=1e-4)
    assert wilson(10, 20) == pytest.approx((0.2993, 0.7007), abs=1e-4)


# -- §2 the derivation, checked ----------------------------------------------------------------------
def test_motion_truncation_orders(lecture):
    # exp(C)x = x + v + a/2 + O(|C|³): the first-order motion misses O(|C|²), the second-order O(|C|³)
    assert lecture["motion_slope_first"] == pytest.approx(2.0, abs=0.1)
    assert lecture["motion_slope_second"] == pytest.approx(3.0, abs=0.1)


def test_the_model_against_finite_differences(lecture):
    assert lecture["model_gradient_error"] < 1e-6                 # central differences, h = 1e-5
    assert lecture["hessian_error_newton"] < 1e-5                 # central differences, h = 1e-3: O(h²)
    for dropped in ("hessian_error_gn", "hessian_error_sdm"):      # the missing terms are O(residual), not round-off
        assert lecture[dropped] > 1e-3 and lecture[dropped] > 100 * lecture["hessian_error_newton"], dropped
    # outside a convex surface d > 0 and κ < 0, so α = dκ/(dκ − 1) lies in (0, 1): the clamp never acts
    assert lecture["share_alpha_clamped"] == 0.0


# -- §3 the loop -------------------------------------------------------------------------------------
def test_the_loop_gives_the_library_iterates(lecture):
    assert lecture["loop_vs_library"] < 1e-12


def test_icp_and_the_f_inf_step_agree_to_second_order(lecture):
    gap, size = lecture["icp_vs_f_inf"]
    assert 0 < gap < 10 * size**2 and gap < 0.2 * size


# -- §4 zero residual -------------------------------------------------------------------------------
def test_icp_rate_as_predicted(lecture):
    measured, predicted = lecture["zero_icp_rate_measured"], lecture["zero_icp_rate_predicted"]
    assert 0.9 < predicted < 1
    assert abs((1 - measured) / (1 - predicted) - 1) < 0.1          # the speed 1 − rate within 10 %


def test_zero_residual_newton_type_methods_are_quadratic(lecture):
    assert set(lecture["zero_orders"]) == {"Gauss-Newton", "SDM", "Newton"}
    assert all(q >= 1.8 for q in lecture["zero_orders"].values()), lecture["zero_orders"]


# -- §5 non-zero residual -------------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["gn", "sdm"])
def test_linear_rates_as_predicted_and_growing_with_the_residual(lecture, method):
    predicted, measured = np.array(lecture[f"{method}_rate_predicted"]), np.array(lecture[f"{method}_rate_measured"])
    assert len(predicted) == len(measured) == len(lecture["offsets"]) >= 3
    assert np.all(np.diff(lecture["offsets"]) > 0)
    assert np.all((0 < predicted) & (predicted < 1))
    assert np.all(np.abs(measured / predicted - 1) < 0.1), (measured, predicted)
    assert np.all(np.diff(predicted) > 0) and np.all(np.diff(measured) > 0)


def test_orders_at_non_zero_residual(lecture):
    assert np.allclose(lecture["gn_order_nonzero"], 1.0, atol=0.1)   # linear
    assert min(lecture["newton_order_nonzero"]) >= 1.8               # quadratic
    assert len(lecture["newton_order_nonzero"]) == len(lecture["offsets"])


# -- §6 update rule vs model -----------------------------------------------------------------------
def test_the_update_rule_does_not_change_the_rate(lecture):
    rates = lecture["update_rates"]
    assert set(rates) == {"exp", "second", "first"}
    gn_at_01 = lecture["gn_rate_predicted"][lecture["offsets"].index(0.1)]
    for motion, r in rates.items():
        assert r == pytest.approx(rates["exp"], rel=0.05), motion
        assert r == pytest.approx(gn_at_01, rel=0.1), motion


def test_second_order_motion_in_the_model_makes_it_newton(lecture):
    assert lecture["model_order"] >= 1.8


# -- §7 far starts -------------------------------------------------------------------------------------
def test_basin_counts_and_wilson_intervals(lecture):
    n, angles = lecture["basin_starts"], lecture["basin_angles"]
    assert n >= 20 and len(angles) >= 2
    counts, intervals = lecture["basin_converged"], lecture["basin_wilson"]
    assert set(counts) == set(intervals) and any("ICP" in m for m in counts)
    for m, ks in counts.items():
        assert len(ks) == len(angles) == len(intervals[m])
        for k, (lo, hi) in zip(ks, intervals[m]):
            assert 0 <= k <= n
            assert (lo, hi) == pytest.approx(wilson(k, n), abs=1e-9), m
            assert lo <= k / n <= hi


def test_basin_paired_counts_and_ordering_are_consistent(lecture):
    counts, paired = lecture["basin_converged"], lecture["basin_paired"]
    gn, sdm, combo = (np.array(counts[m]) for m in ("Gauss-Newton", "SDM", "ICP ×6, then Gauss-Newton"))
    # |A| − |B| = |A \ B| − |B \ A| on the same starts
    assert np.array_equal(np.array(paired["SDM only"]) - paired["Gauss-Newton only"], sdm - gn)
    assert np.array_equal(np.array(paired["combination only"]) - paired["Gauss-Newton, not the combination"], combo - gn)
    newton_type = {m: c for m, c in counts.items() if m != "ICP"}         # "fewest" is among the methods ending in GN/SDM steps
    for a, (best, worst) in enumerate(zip(lecture["basin_most"], lecture["basin_fewest"])):
        assert counts[best][a] == max(c[a] for c in counts.values())
        assert counts[worst][a] == min(c[a] for c in newton_type.values())
    # what the prose reads off them: the combination converges from the most starts, Gauss–Newton alone from the
    # fewest, and SDM brings home more starts that Gauss–Newton loses than the other way round
    assert set(lecture["basin_most"]) == {"ICP ×6, then Gauss-Newton"}
    assert set(lecture["basin_fewest"]) == {"Gauss-Newton"}
    assert all(s > g for s, g in zip(paired["SDM only"], paired["Gauss-Newton only"]))


def test_icp_alone_in_the_basin_study(lecture):
    """ICP alone (issue 8, item 3): within the combination's budget it converges from no start, as its predicted
    cost says, although it lowers the error from most starts (and the median start stays far off)."""
    icp, n, angles = lecture["basin_icp_alone"], lecture["basin_starts"], lecture["basin_angles"]
    assert lecture["basin_converged"]["ICP"] == [0] * len(angles)
    assert lecture["basin_icp_iterations"] > 10 * icp["budget"]          # predicted: far beyond its budget
    assert len(icp["decreased"]) == len(icp["median_deg"]) == len(angles)
    assert all(n / 2 < k <= n for k in icp["decreased"]), icp          # "lowers the error from most starts"
    assert all(1.0 < m < a for m, a in zip(icp["median_deg"], angles)), icp   # "slowly: the median start is still far off"


def test_icp_rate_on_the_patch_recomputed(lecture):
    """1 − λ_min(M⁻¹H), with M = Σ A_iᵀA_i (A_i = [I, −[x_i]×]) and H = Σ h_i h_iᵀ built here."""
    from course.registration import HeightField

    H = HeightField()
    x = H.sample(100, np.random.default_rng(0))
    n = H.closest_point(x).normal
    h = np.hstack([n, np.cross(x, n)])
    A = np.zeros((len(x), 3, 6))
    A[:, :, :3] = np.eye(3)
    A[:, :, 3:] = -np.array([[[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]] for p in x])
    M = np.einsum("nki,nkj->ij", A, A)
    rate = 1 - eigh(h.T @ h, M, eigvals_only=True)[0]
    assert lecture["basin_icp_rate"] == pytest.approx(rate, rel=1e-9)
    assert lecture["basin_icp_iterations"] == pytest.approx(math.log(1e-3 / lecture["basin_angles"][0]) / math.log(rate), rel=1e-9)
    assert lecture["basin_icp_iterations"] > 100                   # "thousands": far beyond any budget of the study


# -- §9 degenerate shapes ----------------------------------------------------------------------------
def test_cylinder_registered_in_the_observable_subspace(lecture):
    assert lecture["cylinder_residual"] < 1e-9


def test_every_lecture_claim_is_tested(lecture):
    tested = {
        "motion_slope_first", "motion_slope_second", "model_gradient_error", "hessian_error_gn", "hessian_error_sdm",
        "hessian_error_newton", "share_alpha_clamped", "loop_vs_library", "icp_vs_f_inf", "zero_icp_rate_predicted",
        "zero_icp_rate_measured", "zero_orders", "offsets", "gn_rate_predicted", "gn_rate_measured", "sdm_rate_predicted",
        "sdm_rate_measured", "gn_order_nonzero", "newton_order_nonzero", "update_rates", "model_order", "basin_starts",
        "basin_angles", "basin_converged", "basin_wilson", "basin_icp_alone", "basin_paired", "basin_most", "basin_fewest",
        "basin_icp_rate", "basin_icp_iterations", "cylinder_residual",
    }
    assert set(lecture) == tested


# -- the solution of exercise 04 ---------------------------------------------------------------------
def test_the_solution_reaches_round_off_through_exp(solution):
    run = solution["zero_residual_run"]
    assert run["final_error"] < 1e-12                              # review item 1: to round-off, not ~1e-4
    assert run["order"] >= 1.8 and run["iterations"] <= 8          # quadratic
    assert solution["loop_vs_library"] < 1e-12                     # the same iterates as register("gauss-newton")


def _offset_rate_by_finite_differences():
    """max |λ(I − B⁻¹H*)| at the optimum of the exercise's offset problem, H* = ½∇²F(0) by central
    differences of the true objective F(C) = Σ d²(exp(C) x_i), B = Σ h hᵀ written out."""
    from course.registration import Ellipsoid, register
    from course.registration.motion import transform_points
    from course.registration.problems import central_hessian, misaligned, twist_objective

    E = Ellipsoid((1.0, 0.7, 0.45))
    y = E.sample(120, np.random.default_rng(0))
    prob = misaligned(points=y + 0.05 * E.closest_point(y).normal, angle_deg=5.0, shift=0.05, seed=1)
    T = register(prob.source, E, "newton", init=prob.transformation, max_iterations=10, tolerance=0.0).transformation
    x = transform_points(T, prob.source)
    n = E.closest_point(x).normal
    h = np.hstack([n, np.cross(x, n)])
    H_star = central_hessian(twist_objective(E, x), np.zeros(6), h=1e-3) / 2
    return float(np.abs(np.linalg.eigvals(np.eye(6) - np.linalg.solve(h.T @ h, H_star))).max())


def test_the_solution_measures_the_rate_it_predicts(solution):
    g = solution["gn_rate"]
    assert g["theory"] == pytest.approx(_offset_rate_by_finite_differences(), rel=1e-3)
    assert 0 < g["theory"] < 1
    assert abs(g["measured"] / g["theory"] - 1) < 0.1              # measured within 10 % of predicted
    assert g["iterations_theory"] == pytest.approx(math.log(1e-6) / math.log(g["theory"]), rel=1e-12)
    assert abs(g["iterations"] / g["iterations_theory"] - 1) < 0.1
    predicted = solution["predicted"]                                # the solution's answer to Q4 is the theory
    assert predicted["rate"] == pytest.approx(g["theory"], rel=1e-9)
    assert predicted["iterations"] == math.ceil(g["iterations_theory"])


def test_the_solution_newton_is_quadratic_at_non_zero_residual(solution):
    newton = solution["newton_order"]
    assert newton["order"] >= 1.8 and newton["final_error"] < 1e-12 and newton["iterations"] <= 8


def test_every_solution_claim_is_tested(solution):
    assert set(solution) == {"zero_residual_run", "loop_vs_library", "gn_rate", "newton_order", "predicted"}
