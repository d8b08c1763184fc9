"""Every number notebook 03 (ICP revisited) and its exercise solution quote, against independent truth: scipy's
``Rotation.align_vectors`` for the closed-form motion, the determinant for the reflection fix, the
order 2 of the linearisation error, the library's iterates for the loop, and the rate
1 − λ_min(M⁻¹H) computed here from M and H built from their definitions (not with the library's
helpers) for the measured rates (within 10 % in speed, 1 − ρ), and for the solution's tube the closed
form 1 − L²/(2L² + 12r²). The last test of each notebook checks that no recorded claim goes untested."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from course.registration import Cylinder, Ellipsoid
from course.registration.problems import misaligned

LECTURE = "notebooks/03_icp.ipynb"
SOLUTION = "solutions/03_icp.ipynb"
SLOW = 0.985          # "ICP is slow": a rate above this (more than 150 iterations per decade)


def _speed_ratio(measured, predicted):
    """|(1 − ρ_measured)/(1 − ρ_predicted) − 1|: the convergence *speed* compared (ρ near 1 hides errors)."""
    return abs((1 - measured) / (1 - predicted) - 1)


def _skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _eigenvalues_of_MinvH(c, problem):
    """λ(M⁻¹H) for the samples of the ellipsoid (1, 0.7, c) at the solution: M = Σ A_iᵀA_i with
    A_i = (I, −[x_i]×) (so that v(x_i) = A_i C), H = Σ h_i h_iᵀ with h_i = (n_i, x_i × n_i), and the
    normals of Σ x_j²/a_j² = 1 from its gradient."""
    axes = np.array([1.0, 0.7, c])
    x = misaligned(Ellipsoid(tuple(axes)), **problem).points
    assert np.allclose(np.sum((x / axes) ** 2, axis=1), 1.0)          # the samples lie on the ellipsoid
    n = x / axes**2
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return _pencil(x, n)


def _pencil(x, n):
    """The sorted eigenvalues of M⁻¹H at the points x with unit normals n."""
    M = np.zeros((6, 6))
    for xi in x:
        A = np.hstack([np.eye(3), -_skew(xi)])
        M += A.T @ A
    h = np.hstack([n, np.cross(x, n)])
    H = h.T @ h
    return np.sort(np.linalg.eigvals(np.linalg.solve(M, H)).real)


def _predicted_rate(c, problem):
    return 1.0 - _eigenvalues_of_MinvH(c, problem)[0]


def _centred(a):
    a = np.asarray(a, dtype=float)
    return a - a.mean(axis=0)


# -- §2 the closed form -------------------------------------------------------------------------------
def test_both_closed_forms_are_scipys_best_rotation(lecture):
    pairs = lecture["pairs_closed_form"]
    x, y = np.array(pairs["x"]), np.array(pairs["y"])
    R_ref = Rotation.align_vectors(_centred(y), _centred(x))[0].as_matrix()
    for form in ("svd", "quaternion"):
        R, t = np.array(pairs[f"R_{form}"]), np.array(pairs[f"t_{form}"])
        assert np.abs(R - R_ref).max() < 1e-10
        assert np.abs(t - (y.mean(0) - R_ref @ x.mean(0))).max() < 1e-10   # centroid onto centroid
    assert lecture["svd_vs_scipy_deg"] < 1e-8
    assert lecture["quaternion_vs_svd_deg"] < 1e-8


def test_the_reflection_fix_gives_the_best_rotation(lecture):
    case = lecture["reflection_case"]
    x, y, R = np.array(case["x"]), np.array(case["y"]), np.array(case["R_fixed"])
    assert lecture["det_naive"] == pytest.approx(-1.0, abs=1e-12)    # V Uᵀ alone is a reflection here
    assert lecture["det_fixed"] == pytest.approx(1.0, abs=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    assert np.abs(R.T @ R - np.eye(3)).max() < 1e-12
    R_ref = Rotation.align_vectors(_centred(y), _centred(x))[0].as_matrix()
    assert np.abs(R - R_ref).max() < 1e-8
    assert np.abs(np.array(case["t_fixed"]) - (y.mean(0) - R_ref @ x.mean(0))).max() < 1e-8


# -- §3 linearised ICP is the gradient step s = 1/2 ----------------------------------------------------
def test_the_icp_twist_is_half_the_gradient_direction_to_first_order(lecture):
    assert lecture["linearised_gap_slope"] == pytest.approx(2.0, abs=0.2)   # the gap is O(ε²)


# -- §5 the loop -------------------------------------------------------------------------------------
def test_the_loop_gives_the_library_iterates(lecture):
    assert lecture["loop_vs_library"] < 1e-12
    assert lecture["loop_iterations"] == lecture["library_iterations"]
    assert lecture["loop_iterations"] < 60                            # it stopped on the tolerance


def test_icp_stalls_on_the_scan_where_point_to_plane_does_not(lecture):
    assert lecture["loop_last_step"] < 1e-12                          # a fixed point: the closest points repeated
    assert lecture["icp_scan_error_deg"] > 1.0                        # of the initial 15 degrees
    assert lecture["plane_scan_error_deg"] < lecture["icp_scan_error_deg"] / 20


# -- §6 the rate -------------------------------------------------------------------------------------
@pytest.mark.parametrize("prefix", ["rate", "sweep"])
def test_measured_rates_are_the_predicted_ones(lecture, prefix):
    problem = lecture["rate_problem"]
    shapes, predicted, measured = (lecture[f"{prefix}_{k}"] for k in ("shapes", "predicted", "measured"))
    assert len(shapes) == len(predicted) == len(measured) >= 2
    for c, pred, meas in zip(shapes, predicted, measured):
        truth = _predicted_rate(c, problem)
        assert pred == pytest.approx(truth, abs=1e-9)
        assert _speed_ratio(meas, truth) < 0.10, (c, meas, truth)


def test_one_shape_is_slow_and_one_is_not(lecture):
    rates = [_predicted_rate(c, lecture["rate_problem"]) for c in lecture["rate_shapes"]]
    assert max(rates) > SLOW > min(rates)


def test_the_fixed_step_half_gradient_method_has_icps_rate(lecture):
    c = lecture["rate_shapes"][0]
    truth = _predicted_rate(c, lecture["rate_problem"])
    assert _speed_ratio(lecture["gradient_half_rate"], truth) < 0.10
    assert _speed_ratio(lecture["gradient_half_rate"], lecture["rate_measured"][0]) < 0.02


# -- §7 the surface of revolution ---------------------------------------------------------------------
def test_the_surface_of_revolution_has_an_unobservable_rotation(lecture):
    lam = _eigenvalues_of_MinvH(0.7, lecture["rate_problem"])
    assert abs(lam[0]) < 1e-10 < 1e-3 < lam[1]                        # exactly one sliding motion
    assert lecture["revolution_rate"] == pytest.approx(1.0, abs=1e-9)
    (motion,) = lecture["revolution_unobservable"]
    assert "rotation" in motion and "[1, 0, 0]" in motion             # about the x-axis, the axis of revolution


# -- §8 ICP vs point-to-plane -------------------------------------------------------------------------
def test_point_to_plane_is_quadratic_and_icp_linear(lecture):
    assert lecture["gn_order"] == pytest.approx(2.0, abs=0.3)
    assert lecture["gn_iterations"] <= 6
    rho = _predicted_rate(lecture["rate_shapes"][0], lecture["rate_problem"])
    e = lecture["icp_error_at_gn_iterations"]
    assert e > 1e6 * 1e-10                                           # ICP is far from 1e-10 when GN is there
    expected = int(np.ceil(lecture["gn_iterations"] + np.log(1e-10 / e) / np.log(rho)))
    assert abs(lecture["icp_iterations_to_tol_predicted"] - expected) <= 1
    assert lecture["icp_iterations_to_tol_predicted"] > 50 * lecture["gn_iterations"]


def test_far_from_the_surface_icp_gets_closer_and_point_to_plane_does_not(lecture):
    assert lecture["far_icp_ratio"] < 1 < lecture["far_plane_ratio"]
    assert lecture["far_icp_improved"] > lecture["far_plane_improved"]
    assert lecture["far_icp_improved"] >= 6                          # of 8 starts


def test_every_lecture_claim_is_tested(lecture):
    tested = {
        "pairs_closed_form", "svd_vs_scipy_deg", "quaternion_vs_svd_deg", "reflection_case", "det_naive", "det_fixed",
        "linearised_gap_slope", "loop_iterations", "library_iterations", "loop_vs_library", "rate_problem",
        "rate_shapes", "rate_predicted", "rate_measured", "gradient_half_rate", "sweep_shapes", "sweep_predicted",
        "sweep_measured", "revolution_unobservable", "revolution_rate", "gn_iterations", "gn_order",
        "icp_error_at_gn_iterations", "icp_iterations_to_tol_predicted", "loop_last_step", "icp_scan_error_deg",
        "plane_scan_error_deg", "far_icp_ratio", "far_plane_ratio", "far_icp_improved", "far_plane_improved",
    }
    assert set(lecture) == tested


# -- the exercise's solution: "See it work" ----------------------------------------------------------
# the problems of its cell predict_setup
SOLUTION_ELLIPSOID = dict(n=150, angle_deg=3.0, shift=0.02, seed=0)       # the ellipsoid (1, 0.7, 0.45)
SOLUTION_TUBE = dict(radius=0.5, length=1.0, problem=dict(n=200, angle_deg=5.0, shift=0.05, seed=1))


def _tube_rate():
    """1 − the smallest non-zero λ(M⁻¹H) of the tube's samples, normals (x₁, x₂, 0)/r from the geometry."""
    r, L = SOLUTION_TUBE["radius"], SOLUTION_TUBE["length"]
    x = misaligned(Cylinder(r, length=L), **SOLUTION_TUBE["problem"]).points
    assert np.allclose(np.hypot(x[:, 0], x[:, 1]), r) and np.all(np.abs(x[:, 2]) <= L / 2)   # on the tube
    n = x * [1.0, 1.0, 0.0] / r
    lam = _pencil(x, n)
    assert np.all(np.abs(lam[:2]) < 1e-10)                  # the two sliding motions
    return 1.0 - lam[2]


def test_the_solution_converges_on_the_ellipsoid_at_the_predicted_rate(solution):
    run = solution["ellipsoid_run"]
    rho = _predicted_rate(0.45, SOLUTION_ELLIPSOID)
    assert run["predicted"] == pytest.approx(rho, abs=1e-9)
    assert _speed_ratio(run["measured"], rho) < 0.10                    # review item 2: the predicted rate, measured
    assert run["error_over_step"] == pytest.approx(rho / (1 - rho), rel=0.10)   # e_(k+1) / step = ρ / (1 − ρ)
    assert run["vs_register"] < 1e-10                                   # the same iterates as the library's ICP


def test_on_the_tube_the_distance_converges_and_the_pose_levels_off(solution):
    run = solution["tube_run"]
    rho = _tube_rate()
    r, L = SOLUTION_TUBE["radius"], SOLUTION_TUBE["length"]
    assert run["predicted"] == pytest.approx(rho, abs=1e-9)
    assert _speed_ratio(run["measured"], rho) < 0.10
    assert run["closed_form"] == pytest.approx(1 - L**2 / (2 * L**2 + 12 * r**2), abs=1e-12)
    assert _speed_ratio(run["closed_form"], rho) < 0.05                 # 200 samples are close to the continuum
    start, end = run["distance"]
    assert end < 1e-4 * start
    first, middle, last = run["pose_error"]
    assert abs(last - middle) <= 1e-3 * last and last > 0.1 * first     # levelled off, far from zero


def test_the_solution_predicts_the_rates(solution):
    predicted = solution["your_predictions"]
    assert predicted["ellipsoid"] == pytest.approx(_predicted_rate(0.45, SOLUTION_ELLIPSOID), abs=1e-9)
    assert predicted["tube"] == pytest.approx(_tube_rate(), abs=1e-9)


def test_every_solution_claim_is_tested(solution):
    assert set(solution) == {"ellipsoid_run", "tube_run", "your_predictions"}
