"""Every bad input to registration and the line searches, with its expected outcome (library review,
"Bad input" causes 4-8 and 12): a ``ValueError`` (``TypeError`` for an option the method does not
have) that names what was wrong, a documented warning, or the right answer. Each case is one row of
CASES: (id, call, expected), expected being ``Raises(type, match)``, ``Warns(type, match)`` or
``Answers(check)``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Callable

import numpy as np
import pytest

from course.line_search import backtracking_armijo, restrict_to_line, strong_wolfe
from course.registration import (Cylinder, Ellipsoid, HeightField, Plane, PointCloudTarget, SDM, Sphere,
                                 UnobservableMotionWarning, register)
from course.registration.estimation import estimate_curvatures, estimate_normals
from course.registration.icp import best_rigid_motion
from course.registration.motion import rotation_error_deg, transform_points, twist_exp
from course.registration.problems import misaligned
from course.registration.scans import depth_scan, look_at_camera


@dataclass(frozen=True)
class Raises:
    kind: type
    match: str


@dataclass(frozen=True)
class Warns:
    kind: type
    match: str


@dataclass(frozen=True)
class Answers:
    check: Callable[[object], bool]
    what: str


E = Ellipsoid((1.0, 0.7, 0.45))
GOOD = misaligned(E, n=200, angle_deg=8.0, shift=0.03, seed=0)
SRC = GOOD.source
RNG = np.random.default_rng(1)
CLOUD = E.sample(3000, RNG)
FP = E.closest_point(CLOUD)
TARGET = PointCloudTarget(CLOUD, FP.normal, FP.curvatures, FP.directions)


def reg(*args, **kw):
    return lambda: register(*args, **kw)


def with_rows(a, rows, value):
    a = np.array(a, dtype=float, copy=True)
    a[rows] = value
    return a


# ---- far from the origin, tiny and huge: the same answer as the unit problem ----------------------

def _scaled_problem(offset, scale, method="gauss-newton"):
    S = Ellipsoid(np.array((1.0, 0.7, 0.45)) * scale, center=(offset, -offset / 2, offset / 3))
    p = misaligned(S, n=300, angle_deg=10.0, shift=0.05 * scale, seed=0)
    r = register(p.source, S, method, true_transformation=p.transformation)
    moved = transform_points(r.transformation, p.source) - transform_points(p.transformation, p.source)
    return r, float(np.abs(moved).max() / scale)  # pose error at the object, in units of its size


UNIT, UNIT_ERR = _scaled_problem(0.0, 1.0)


def like_unit(offset, scale, method="gauss-newton"):
    """Converges (success) in about as many iterations as at the origin, and is as accurate as the
    coordinates allow: their relative precision is eps·offset/size (2e-7 at offset 1e9, size 1)."""
    def check(_):
        r, err = _scaled_problem(offset, scale, method)
        floor = np.finfo(float).eps * (1 + offset / scale)
        return r.success and abs(r.nit - UNIT.nit) <= 2 and err <= max(100 * UNIT_ERR, 10 * floor) \
            and not r.unobservable
    return check


def nearly_collinear(spread):
    t = np.linspace(-1, 1, 50)
    pts = np.outer(t, [1.0, 2.0, 2.0]) / 3
    pts[:, 1] += spread * np.cos(7 * t)
    pts[:, 2] += spread * np.sin(5 * t)
    return pts


# ---- line search helpers -----------------------------------------------------------------------------

def phi_nan_beyond(a):
    return (a - 0.5) ** 2 if a < 0.8 else float("nan")


def dphi(a):
    return 2 * (a - 0.5)


def wolfe_at(step, tol=1e-9):
    return lambda r: r.success and abs(r.step - step) < tol


def is_wolfe(phi0=0.25, der0=-1.0, c1=1e-4, c2=0.9):
    """A finite step that satisfies both strong Wolfe conditions (checked on the true φ, φ')."""
    return lambda r: r.success and phi_nan_beyond(r.step) <= phi0 + c1 * r.step * der0 and abs(dphi(r.step)) <= -c2 * der0


CASES = [
    # --- source -------------------------------------------------------------------------------------
    ("source-shape", reg(SRC[:, :2], E), Raises(ValueError, r"source must be an array of shape \(n, 3\), got shape \(200, 2\)")),
    ("source-too-few", reg(SRC[:2], E), Raises(ValueError, "source needs at least 3 points, got 2")),
    ("source-nan", reg(with_rows(SRC, 3, np.nan), E), Raises(ValueError, "source contains 3 non-finite values")),
    ("source-inf", reg(with_rows(SRC, 4, np.inf), TARGET), Raises(ValueError, "source contains 3 non-finite")),
    ("source-complex", reg(SRC + 0j, E), Raises(ValueError, "source must be real, got complex")),
    ("source-strings", reg([["a", "b", "c"]] * 5, E), Raises(ValueError, "source must be a numeric array")),
    ("source-ragged", reg([[0, 0, 0], [1, 2], [3, 4, 5]], E), Raises(ValueError, "source must be a numeric array")),
    ("source-all-equal", reg(np.ones((20, 3)), E), Raises(ValueError, "all 20 points coincide")),
    ("source-collinear", reg(np.outer(np.arange(5.0), [1.0, 2.0, 3.0]), E), Raises(ValueError, "source points are collinear")),
    ("source-nearly-collinear", reg(nearly_collinear(1e-5), E), Raises(ValueError, "source points are nearly collinear")),
    ("source-thin-but-fine", reg(nearly_collinear(1e-2) + [0.3, 0.0, 0.0], E, "gauss-newton", max_iterations=5),
     Answers(lambda r: r.nit == 5, "a thin rod (spread 1e-2) registers")),
    ("source-offset-1e7", lambda: None, Answers(like_unit(1e7, 1.0), "like the unit problem")),
    ("source-offset-1e9", lambda: None, Answers(like_unit(1e9, 1.0), "like the unit problem")),
    ("source-offset-1e9-sdm", lambda: None, Answers(like_unit(1e9, 1.0, "sdm"), "like the unit problem")),
    ("source-offset-1e10", lambda: None, Answers(like_unit(1e10, 1.0), "like the unit problem")),
    ("source-radius-1e-9", lambda: None, Answers(like_unit(0.0, 1e-9), "like the unit problem")),
    ("source-radius-1e-12", lambda: None, Answers(like_unit(0.0, 1e-12), "like the unit problem")),
    ("source-radius-1e6-offset-1e9", lambda: None, Answers(like_unit(1e9, 1e6), "like the unit problem")),
    # --- loop options ---------------------------------------------------------------------------------
    ("max_iterations-nan", reg(SRC, E, max_iterations=float("nan")), Raises(ValueError, "max_iterations must be an integer >= 0, got nan")),
    ("max_iterations-fraction", reg(SRC, E, max_iterations=2.5), Raises(ValueError, "max_iterations must be an integer >= 0, got 2.5")),
    ("max_iterations-negative", reg(SRC, E, max_iterations=-1), Raises(ValueError, "max_iterations must be an integer >= 0")),
    ("max_iterations-bool", reg(SRC, E, max_iterations=True), Raises(ValueError, "max_iterations must be an integer")),
    ("max_iterations-string", reg(SRC, E, max_iterations="3"), Raises(ValueError, "max_iterations must be an integer >= 0, got '3'")),
    ("max_iterations-0", reg(SRC, E, max_iterations=0), Answers(lambda r: r.nit == 0 and np.array_equal(r.transformation, np.eye(4)), "the initial pose")),
    ("tolerance-string", reg(SRC, E, tolerance="1e-3"), Raises(ValueError, "tolerance must be a real number, got '1e-3'")),
    ("tolerance-nan", reg(SRC, E, tolerance=float("nan")), Raises(ValueError, "tolerance must be a non-negative finite number, got nan")),
    ("tolerance-negative", reg(SRC, E, tolerance=-1e-3), Raises(ValueError, "tolerance must be a non-negative")),
    ("tolerance-complex", reg(SRC, E, tolerance=1e-3j), Raises(ValueError, "tolerance must be a real number")),
    ("max_distance-nan", reg(SRC, E, max_distance=float("nan")), Raises(ValueError, "max_distance must be a positive number")),
    ("max_distance-zero", reg(SRC, E, max_distance=0.0), Raises(ValueError, "max_distance must be a positive number")),
    ("max_distance-string", reg(SRC, E, max_distance="1"), Raises(ValueError, "max_distance must be a real number")),
    ("init-shape", reg(SRC, E, init=np.eye(3)), Raises(ValueError, "init must be a 4x4 homogeneous matrix")),
    ("init-nan", reg(SRC, E, init=with_rows(np.eye(4), 0, np.nan)), Raises(ValueError, "init contains NaN")),
    ("init-reflection", reg(SRC, E, init=np.diag([1.0, 1.0, -1.0, 1.0])), Raises(ValueError, "proper rotation")),
    ("init-complex", reg(SRC, E, init=np.eye(4) + 0j), Raises(ValueError, "init must be real")),
    ("init-last-row", reg(SRC, E, init=with_rows(np.eye(4), 3, [0, 0, 1, 1])), Raises(ValueError, "last row must be")),
    ("true-transformation-nan", reg(SRC, E, true_transformation=np.full((4, 4), np.nan)), Raises(ValueError, "true_transformation contains NaN")),
    ("no-correspondences", reg(SRC + [10.0, 0, 0], E, max_distance=0.5),
     Raises(ValueError, r"no correspondences within max_distance = 0.5: the nearest source-target distance is 8\.")),
    ("two-correspondences", reg(np.vstack([SRC[:2], SRC[2:] + [10.0, 0, 0]]), E, max_distance=0.5),
     Raises(ValueError, "only 2 correspondences within max_distance = 0.5; at least 3")),
    ("correspondences-lost", reg(SRC, E, "gradient", line_search="none", step=40.0, max_distance=0.3),
     Warns(RuntimeWarning, "stopped: only [0-2] correspondences left within max_distance")),
    # --- methods and their options ------------------------------------------------------------------------
    ("method-unknown", reg(SRC, E, "newton-raphson"), Raises(ValueError, "method must be a Step object or one of")),
    ("method-number", reg(SRC, E, 3), Raises(ValueError, "method must be a Step object or one of")),
    ("option-of-other-methods", reg(SRC, E, "icp", clamp=False, second_order=True, step_control="wolfe", motion="first"),
     Raises(TypeError, "method 'icp' has no option.*clamp, motion, second_order, step_control.*Options of ICP: "
                       "line_search, rank_tolerance, closed_form")),
    ("option-with-step-object", reg(SRC, E, SDM(), clamp=False), Raises(TypeError, "go to the step object itself")),
    ("rank_tolerance-nan", reg(SRC, E, rank_tolerance=float("nan")), Raises(ValueError, "rank_tolerance must be a positive finite number below 1, got nan")),
    ("rank_tolerance-zero", reg(SRC, E, rank_tolerance=0.0), Raises(ValueError, "rank_tolerance must be a positive")),
    ("rank_tolerance-one", reg(SRC, E, rank_tolerance=1.0), Raises(ValueError, "rank_tolerance must be .* below 1")),
    ("line_search-unknown", reg(SRC, E, "gradient", line_search="fixed"), Raises(ValueError, "line_search must be one of 'none', 'armijo', 'wolfe'; got 'fixed'")),
    ("motion-unknown", reg(SRC, E, "gauss-newton", motion="third"), Raises(ValueError, "motion must be one of 'exp', 'first', 'second'")),
    ("motion-with-search", reg(SRC, E, "sdm", motion="first", line_search="wolfe"), Raises(ValueError, "needs motion='exp'")),
    ("closed_form-unknown", reg(SRC, E, "icp", closed_form="horn"), Raises(ValueError, "closed_form must be one of 'svd', 'quaternion'")),
    ("step-nan", reg(SRC, E, "gradient", line_search="none", step=float("nan")), Raises(ValueError, "step must be a positive finite number, got nan")),
    ("step-with-search", reg(SRC, E, "gradient", step=0.5), Raises(ValueError, "step is the fixed step of line_search='none'")),
    ("clamp-string", reg(SRC, E, "sdm", clamp="no"), Raises(ValueError, "clamp must be True or False")),
    ("unobservable-plane", reg(misaligned(Plane(), n=100, seed=2).source, Plane(), "gauss-newton", max_iterations=3),
     Warns(UnobservableMotionWarning, "translation in the plane with normal \\[0, 0, 1\\] and rotation about an axis along \\[0, 0, 1\\]")),
    # --- targets --------------------------------------------------------------------------------------
    ("target-50-copies-of-a-point", reg(SRC, np.tile([0.2, 0.1, 0.3], (50, 1)), "icp"), Raises(ValueError, "target points: all 50 points coincide")),
    ("target-collinear", reg(SRC, np.outer(np.linspace(0, 1, 30), [1.0, 0.0, 0.0]), "icp"), Raises(ValueError, "target points are collinear")),
    ("target-nearly-collinear", reg(SRC, nearly_collinear(1e-5), "icp"), Raises(ValueError, "target points are nearly collinear")),
    ("target-nan", reg(SRC, np.full((10, 3), np.nan)), Raises(ValueError, "target points contains 30 non-finite")),
    ("target-complex", reg(SRC, CLOUD + 0j), Raises(ValueError, "target points must be real")),
    ("target-mesh-tuple", reg(SRC, (CLOUD, np.zeros((1, 3), int))), Raises(ValueError, "mesh_sample_target")),
    ("target-normals-zero", lambda: PointCloudTarget(CLOUD, with_rows(FP.normal, [5, 9], 0.0)),
     Raises(ValueError, r"target normals: 2 vectors have \(nearly\) zero length \(first at row 5\)")),
    ("target-normals-nan", lambda: PointCloudTarget(CLOUD, with_rows(FP.normal, 7, np.nan)), Raises(ValueError, "target normals contains 3 non-finite")),
    ("target-normals-shape", lambda: PointCloudTarget(CLOUD, FP.normal[:10]), Raises(ValueError, r"target normals must have shape \(3000, 3\)")),
    ("target-curvatures-nan", lambda: PointCloudTarget(CLOUD, FP.normal, with_rows(FP.curvatures, 11, np.nan), FP.directions),
     Raises(ValueError, r"target curvatures contain NaN or inf in 1 rows \(first row 11\)")),
    ("target-directions-nan", lambda: PointCloudTarget(CLOUD, FP.normal, FP.curvatures, with_rows(FP.directions, 4, np.nan)),
     Raises(ValueError, r"target directions contain NaN or inf in 1 rows \(first row 4\)")),
    ("target-directions-zero", lambda: PointCloudTarget(CLOUD, FP.normal, FP.curvatures, with_rows(FP.directions, 4, 0.0)),
     Raises(ValueError, "target directions: 2 vectors have")),
    ("target-curvatures-alone", lambda: PointCloudTarget(CLOUD, FP.normal, FP.curvatures), Raises(ValueError, "give both curvatures")),
    ("target-curvatures-complex", lambda: PointCloudTarget(CLOUD, FP.normal, FP.curvatures + 0j, FP.directions),
     Raises(ValueError, "target curvatures must be real")),
    ("target-k-nan", lambda: PointCloudTarget(CLOUD, k=float("nan")), Raises(ValueError, "k must be an integer >= 3, got nan")),
    ("estimate-normals-k-fraction", lambda: estimate_normals(CLOUD, k=2.5), Raises(ValueError, "k must be an integer >= 3, got 2.5")),
    ("estimate-curvatures-zero-normals", lambda: estimate_curvatures(CLOUD, with_rows(FP.normal, 0, 0.0)),
     Raises(ValueError, "normals: 1 rows have zero length")),
    ("closed-form-weights-nan", lambda: best_rigid_motion(CLOUD[:5], CLOUD[:5], with_rows(np.ones(5), 0, np.nan)),
     Raises(ValueError, "weights must be 5 non-negative finite numbers")),
    ("closed-form-weights-complex", lambda: best_rigid_motion(CLOUD[:5], CLOUD[:5], np.ones(5) + 0j), Raises(ValueError, "weights must be real")),
    ("twist-complex", lambda: twist_exp(np.zeros(6) + 0j), Raises(ValueError, "must be real")),
    # --- surfaces -----------------------------------------------------------------------------------
    ("sphere-radius-nan", lambda: Sphere(float("nan")), Raises(ValueError, "radius must be a positive finite number, got nan")),
    ("sphere-radius-inf", lambda: Sphere(float("inf")), Raises(ValueError, "radius must be a positive finite number, got inf")),
    ("sphere-radius-negative", lambda: Sphere(-1.0), Raises(ValueError, "radius must be a positive finite number")),
    ("sphere-center-nan", lambda: Sphere(1.0, center=(0.0, np.nan, 0.0)), Raises(ValueError, "center contains NaN or inf")),
    ("sphere-center-shape", lambda: Sphere(1.0, center=(0.0, 0.0)), Raises(ValueError, r"center must have shape \(3,\)")),
    ("cylinder-radius-nan", lambda: Cylinder(float("nan")), Raises(ValueError, "radius must be a positive finite number")),
    ("cylinder-axis-zero", lambda: Cylinder(1.0, axis=(0.0, 0.0, 0.0)), Raises(ValueError, "axis must be a non-zero 3-vector")),
    ("cylinder-axis-nan", lambda: Cylinder(1.0, axis=(np.nan, 0.0, 1.0)), Raises(ValueError, "axis contains NaN or inf")),
    ("cylinder-length-inf", lambda: Cylinder(1.0, length=float("inf")), Raises(ValueError, "length must be a positive finite number")),
    ("cylinder-point-inf", lambda: Cylinder(1.0, point=(np.inf, 0.0, 0.0)), Raises(ValueError, "point contains NaN or inf")),
    ("plane-normal-zero", lambda: Plane(normal=(0.0, 0.0, 0.0)), Raises(ValueError, "normal must be a non-zero 3-vector")),
    ("plane-normal-nan", lambda: Plane(normal=(0.0, np.nan, 1.0)), Raises(ValueError, "normal contains NaN or inf")),
    ("plane-point-nan", lambda: Plane(point=(np.nan, 0.0, 0.0)), Raises(ValueError, "point contains NaN or inf")),
    ("plane-radius-nan", lambda: Plane(radius=float("nan")), Raises(ValueError, "radius must be a positive finite number")),
    ("ellipsoid-axes-nan", lambda: Ellipsoid((1.0, np.nan, 1.0)), Raises(ValueError, "axes contains NaN or inf")),
    ("ellipsoid-axes-inf", lambda: Ellipsoid((1.0, np.inf, 1.0)), Raises(ValueError, "axes contains NaN or inf")),
    ("ellipsoid-axes-zero", lambda: Ellipsoid((1.0, 0.0, 1.0)), Raises(ValueError, "axes must be three positive semi-axis lengths")),
    ("ellipsoid-axes-shape", lambda: Ellipsoid((1.0, 1.0)), Raises(ValueError, r"axes must have shape \(3,\)")),
    ("ellipsoid-center-inf", lambda: Ellipsoid(center=(0.0, 0.0, np.inf)), Raises(ValueError, "center contains NaN or inf")),
    ("heightfield-domain-nan", lambda: HeightField(domain=(np.nan, 1.0, -1.0, 1.0)), Raises(ValueError, "domain .* contains NaN")),
    ("heightfield-domain-empty", lambda: HeightField(domain=(1.0, -1.0, -1.0, 1.0)), Raises(ValueError, "needs x0 < x1 and y0 < y1")),
    ("heightfield-not-callable", lambda: HeightField(height=1.0, gradient=2.0, hessian=3.0), Raises(ValueError, "needs height, gradient and hessian callables")),
    ("heightfield-far-point", lambda: HeightField().closest_point(np.array([[1e6, 0.0, 0.0], [0.0, 0.0, 1e6]])),
     Answers(lambda fp: np.all(np.isfinite(fp.point)) and np.allclose(np.abs(fp.distance), [894427.19, 3435.6], rtol=1e-6),
             "finite foot points at the right distance")),
    ("heightfield-very-far-point", lambda: HeightField().closest_point(np.array([[1e200, 0.0, 0.0]])),
     Raises(ValueError, r"HeightField.closest_point: no foot point found for 1 of 1 points \(first: \[1e\+200, 0.0, 0.0\]\)")),
    ("surface-query-complex", lambda: Sphere().closest_point(np.zeros((2, 3)) + 0j), Raises(ValueError, "x must be real")),
    ("sample-count-nan", lambda: Sphere().sample(float("nan"), RNG), Raises(ValueError, "number of samples n must be an integer >= 1, got nan")),
    ("scan-noise-nan", lambda: depth_scan(Sphere(), look_at_camera([0, 0, 4.0], [0, 0, 0], width=8, height=8), noise=float("nan")),
     Raises(ValueError, "noise must be a non-negative finite number, got nan")),
    ("camera-fov-nan", lambda: look_at_camera([0, 0, 4.0], [0, 0, 0], fov_deg=float("nan")), Raises(ValueError, "fov_deg must be a positive finite number below 180")),
    ("camera-width-zero", lambda: look_at_camera([0, 0, 4.0], [0, 0, 0], width=0), Raises(ValueError, "width must be an integer >= 1")),
    ("misaligned-noise-nan", lambda: misaligned(E, noise=float("nan")), Raises(ValueError, "noise must be a non-negative finite number")),
    # --- line searches ------------------------------------------------------------------------------------
    ("wolfe-nan-beyond-0.8", lambda: strong_wolfe(phi_nan_beyond, dphi, step0=1.0), Answers(wolfe_at(0.5), "the Wolfe point 0.5")),
    ("wolfe-nan-beyond-0.8-long-start", lambda: strong_wolfe(phi_nan_beyond, dphi, step0=50.0), Answers(is_wolfe(), "a strong Wolfe point before 0.8")),
    ("wolfe-nan-beyond-0.8-long-start-c2", lambda: strong_wolfe(phi_nan_beyond, dphi, step0=50.0, c2=0.1),
     Answers(is_wolfe(c2=0.1), "a strong Wolfe point (c2 = 0.1) before 0.8")),
    ("wolfe-inf-beyond-0.8", lambda: strong_wolfe(lambda a: (a - 0.5) ** 2 if a < 0.8 else np.inf, dphi, step0=1.0),
     Answers(wolfe_at(0.5), "the Wolfe point 0.5")),
    ("wolfe-derivative-nan-beyond", lambda: strong_wolfe(lambda a: (a - 0.5) ** 2, lambda a: dphi(a) if a < 0.8 else np.nan, step0=1.0),
     Answers(wolfe_at(0.5), "the Wolfe point 0.5")),
    ("wolfe-nan-everywhere", lambda: strong_wolfe(lambda a: np.nan, dphi, phi0=0.25, derphi0=-1.0),
     Answers(lambda r: not r.success and r.step == 0.0 and "zoom" in r.message, "no step, success False")),
    ("wolfe-max_evaluations-0", lambda: strong_wolfe(phi_nan_beyond, dphi, max_evaluations=0), Raises(ValueError, "max_evaluations must be a positive integer, got 0")),
    ("wolfe-max_evaluations-nan", lambda: strong_wolfe(phi_nan_beyond, dphi, max_evaluations=float("nan")), Raises(ValueError, "max_evaluations must be a positive integer")),
    ("wolfe-step_max-0", lambda: strong_wolfe(phi_nan_beyond, dphi, step_max=0.0), Raises(ValueError, "step_max must be positive")),
    ("wolfe-step_max-nan", lambda: strong_wolfe(phi_nan_beyond, dphi, step_max=float("nan")), Raises(ValueError, "step_max must be positive")),
    ("wolfe-step0-inf", lambda: strong_wolfe(phi_nan_beyond, dphi, step0=np.inf), Raises(ValueError, "step0 must be positive and finite, got inf")),
    ("wolfe-step0-nan", lambda: strong_wolfe(phi_nan_beyond, dphi, step0=np.nan), Raises(ValueError, "step0 must be positive and finite")),
    ("wolfe-c2-nan", lambda: strong_wolfe(phi_nan_beyond, dphi, c2=np.nan), Raises(ValueError, "c2 must lie in")),
    ("wolfe-c1-above-c2", lambda: strong_wolfe(phi_nan_beyond, dphi, c1=0.5, c2=0.4), Raises(ValueError, "c2 must lie in")),
    ("wolfe-phi0-nan", lambda: strong_wolfe(phi_nan_beyond, dphi, phi0=np.nan, derphi0=-1.0), Raises(ValueError, "must be finite")),
    ("wolfe-not-descent", lambda: strong_wolfe(phi_nan_beyond, dphi, phi0=0.25, derphi0=0.0), Raises(ValueError, "not a descent direction")),
    ("wolfe-phi0-complex", lambda: strong_wolfe(phi_nan_beyond, dphi, phi0=0.25 + 1j, derphi0=-1.0), Raises(ValueError, "phi0 must be real")),
    ("wolfe-phi-complex", lambda: strong_wolfe(lambda a: complex(a), dphi, phi0=0.25, derphi0=-1.0),
     Raises(ValueError, r"phi\(1\) returned the complex value")),
    ("armijo-max_evaluations-0", lambda: backtracking_armijo(phi_nan_beyond, 0.25, -1.0, max_evaluations=0), Raises(ValueError, "max_evaluations must be a positive integer")),
    ("armijo-step0-inf", lambda: backtracking_armijo(phi_nan_beyond, 0.25, -1.0, step0=np.inf), Raises(ValueError, "step0 must be positive and finite")),
    ("armijo-shrink-nan", lambda: backtracking_armijo(phi_nan_beyond, 0.25, -1.0, shrink=np.nan), Raises(ValueError, "shrink must lie in")),
    ("armijo-c1-nan", lambda: backtracking_armijo(phi_nan_beyond, 0.25, -1.0, c1=np.nan), Raises(ValueError, "c1 must lie in")),
    ("armijo-derphi0-string", lambda: backtracking_armijo(phi_nan_beyond, 0.25, "-1"), Raises(ValueError, "derphi0 must be a real number")),
    ("armijo-accept-not-callable", lambda: backtracking_armijo(phi_nan_beyond, 0.25, -1.0, accept=True), Raises(ValueError, "accept must be a callable")),
    ("armijo-nan-beyond-0.8", lambda: backtracking_armijo(phi_nan_beyond, 0.25, -1.0, step0=4.0), Answers(lambda r: r.success and r.step == 0.5, "the first finite Armijo step 0.5")),
    ("armijo-nan-everywhere", lambda: backtracking_armijo(lambda a: np.nan, 0.25, -1.0, max_evaluations=5),
     Answers(lambda r: not r.success and r.nfev == 5 and "no acceptable step" in r.message, "success False after 5 trials")),
    ("armijo-phi-complex", lambda: backtracking_armijo(lambda a: 1j, 0.25, -1.0), Raises(ValueError, r"phi\(1\) returned the complex value")),
    ("restrict-complex", lambda: restrict_to_line(np.sum, np.ones_like, np.zeros(2) + 1j, np.ones(2)), Raises(ValueError, "x must be real")),
]


@pytest.mark.parametrize("case, call, expected", CASES, ids=[c[0] for c in CASES])
def test_bad_input(case, call, expected):
    if isinstance(expected, Raises):
        with pytest.raises(expected.kind, match=expected.match):
            call()
    elif isinstance(expected, Warns):
        with pytest.warns(expected.kind, match=expected.match):
            call()
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # an answer comes without warnings
            assert expected.check(call()), expected.what


def test_ids_are_unique():
    ids = [c[0] for c in CASES]
    assert len(ids) == len(set(ids))
