"""register(): convergence orders and rates on zero-residual analytic problems, unobservable
motions, and bad input (Lecture §2.2–2.4)."""

import warnings

import numpy as np
import pytest

from course.registration import (
    Cylinder, Ellipsoid, HeightField, Plane, PointCloudTarget, Sphere, UnobservableMotionWarning, register,
)
from course.registration.convergence import convergence_order, convergence_orders, linear_rate
from course.registration.icp import predicted_icp_rate
from course.registration.motion import rotation_error_deg, transform_points
from course.registration.problems import misaligned


def _problem(S, n=300, angle=10.0, shift=0.05, seed=0):
    p = misaligned(S, n=n, angle_deg=angle, shift=shift, seed=seed)
    return p.source, p.transformation, p.points


@pytest.mark.parametrize("S", [Ellipsoid((1.0, 0.7, 0.45)), HeightField()], ids=["ellipsoid", "heightfield"])
@pytest.mark.parametrize("method", ["gauss-newton", "sdm"])
def test_newton_type_methods_converge_quadratically(S, method):
    src, T, _ = _problem(S)
    r = register(src, S, method, max_iterations=10, tolerance=0.0, true_transformation=T)
    e = r.history.pose_error()
    assert e[-1] < 1e-12
    q = convergence_orders(e, floor=1e-13)
    assert len(q) >= 2 and q[-1] >= 1.8, (e, q)
    assert np.allclose(r.transformation, T, atol=1e-10)


@pytest.mark.parametrize("motion", ["exp", "second", "first"])
def test_motion_update_variants_keep_quadratic_convergence(motion):
    S = Ellipsoid((1.0, 0.7, 0.45))
    src, T, _ = _problem(S, seed=1)
    r = register(src, S, "gauss-newton", max_iterations=10, tolerance=0.0, motion=motion, true_transformation=T)
    e = r.history.pose_error()
    assert e[-1] < 1e-12 and convergence_orders(e, floor=1e-13)[-1] >= 1.8


def test_icp_converges_linearly_at_the_predicted_rate():
    S = Ellipsoid((1.0, 0.7, 0.45))
    src, T, x = _problem(S, n=400, angle=3.0, shift=0.02, seed=0)
    predicted = predicted_icp_rate(x, S.closest_point(x).normal)
    r = register(src, S, "icp", max_iterations=100, tolerance=0.0, true_transformation=T)
    e = r.history.pose_error()
    assert np.all(np.diff(e) < 0)
    observed = linear_rate(e, 80, 100)
    # compare the contraction 1 - rate (the demanding comparison), within 10 %
    assert abs((1 - observed) - (1 - predicted)) < 0.1 * (1 - predicted), (observed, predicted)
    assert abs(convergence_orders(e)[-1] - 1.0) < 0.05  # order 1 (linear)
    # the quaternion closed form gives the same iterates
    r2 = register(src, S, "icp", max_iterations=5, tolerance=0.0, closed_form="quaternion")
    r1 = register(src, S, "icp", max_iterations=5, tolerance=0.0)
    assert np.allclose(r1.transformation, r2.transformation, atol=1e-10)


def test_gradient_with_line_search_beats_fixed_step():
    S = Ellipsoid((1.0, 0.7, 0.45))
    src, T, _ = _problem(S, n=300, angle=3.0, shift=0.02, seed=2)
    res = {ls: register(src, S, "gradient", line_search=ls, max_iterations=25, tolerance=0.0, true_transformation=T)
           for ls in ("wolfe", "armijo", "none")}
    for r in res.values():
        assert np.all(np.diff(r.history.objective) <= 1e-15)  # monotone decrease
    e = {k: r.history.pose_error()[-1] for k, r in res.items()}
    assert e["wolfe"] < 0.2 * e["none"]
    # fixed step 1/2 of the M-metric gradient is linearised ICP: same rate as ICP
    assert res["none"].step.step == 0.5 and set(res["none"].history.step_length[1:]) == {0.5}
    ricp = register(src, S, "icp", max_iterations=25, tolerance=0.0, true_transformation=T)
    assert res["none"].history.pose_error()[-1] == pytest.approx(ricp.history.pose_error()[-1], rel=0.1)


def test_point_cloud_target_known_transform():
    S = Ellipsoid((1.0, 0.7, 0.45))
    rng = np.random.default_rng(3)
    dense = S.sample(60000, rng)
    fp = S.closest_point(dense)
    target = PointCloudTarget(dense, fp.normal, fp.curvatures, fp.directions)
    src, T, _ = _problem(S, n=2000, seed=4)
    for method in ("gauss-newton", "sdm"):
        r = register(src, target, method, max_iterations=15, true_transformation=T)
        assert rotation_error_deg(r.transformation, T) < 0.05
        assert r.fitness == 1.0 and r.inlier_rmse < 0.01


# ---- unobservable motions -------------------------------------------------------------------------

@pytest.mark.parametrize(
    "S, words",
    [
        (Plane(normal=(0.0, 0.0, 1.0)), ["translation in the plane with normal [0, 0, 1]", "rotation about an axis along [0, 0, 1]"]),
        (Sphere(1.0, center=(0.5, 0.0, 0.0)), ["rotation about any axis through [0.5, 0, 0]"]),
        (Cylinder(0.5, axis=(0.0, 1.0, 0.0)), ["translation along [0, 1, 0]", "rotation about an axis along [0, 1, 0] through [0, 0, 0]"]),
        (Ellipsoid((1.0, 1.0, 0.5)), ["rotation about an axis along [0, 0, 1] through [0, 0, 0]"]),
    ],
    ids=["plane", "sphere", "cylinder", "ellipsoid-of-revolution"],
)
@pytest.mark.parametrize("method", ["gauss-newton", "sdm"])
def test_unobservable_motions_warn_and_still_converge(S, words, method):
    src, T, _ = _problem(S, n=300, angle=5.0, shift=0.05, seed=5)
    with pytest.warns(UnobservableMotionWarning) as rec:
        r = register(src, S, method, max_iterations=10)
    msg = str(rec[0].message)
    for w in words:
        assert w in msg, msg
    assert "unobservable" in msg
    assert r.unobservable
    # a sound step: the distances to the surface vanish although the pose is not unique
    assert np.abs(S.signed_distance(transform_points(r.transformation, src))).max() < 1e-9
    R = r.rotation
    assert np.allclose(R.T @ R, np.eye(3)) and np.linalg.det(R) > 0


def test_observable_target_does_not_warn():
    S = Ellipsoid((1.0, 0.7, 0.45))
    src, _, _ = _problem(S, seed=6)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnobservableMotionWarning)
        register(src, S, "gauss-newton", max_iterations=3)


# ---- bad input -----------------------------------------------------------------------------------

def test_bad_inputs_raise_clear_errors():
    S = Sphere()
    good = S.sample(20, np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"source must be an array of shape \(n, 3\), got shape \(20, 2\)"):
        register(good[:, :2], S)
    with pytest.raises(ValueError, match="at least 3 points, got 2"):
        register(good[:2], S)
    bad = good.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        register(bad, S)
    bad[3, 1] = np.inf
    with pytest.raises(ValueError, match="non-finite"):
        register(bad, PointCloudTarget(good))
    with pytest.raises(ValueError, match="target points"):
        register(good, np.full((10, 3), np.nan))
    with pytest.raises(ValueError, match="method must be a Step object or one of"):
        register(good, S, method="newton-raphson")
    with pytest.raises(ValueError, match="4x4"):
        register(good, S, init=np.eye(3))
    with pytest.raises(ValueError, match="proper rotation"):
        register(good, S, init=np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(ValueError, match="collinear"):
        register(np.outer(np.arange(5.0), [1.0, 2.0, 3.0]), S)
    with pytest.raises(ValueError, match="max_distance must be a positive number"):
        register(good, S, max_distance=0.0)
    with pytest.raises(ValueError, match="line_search must be one of 'none', 'armijo', 'wolfe'; got 'exact'"):
        register(good, S, method="gradient", line_search="exact")


def test_no_correspondences_within_max_distance():
    S = Sphere()
    far = S.sample(20, np.random.default_rng(0)) + [10.0, 0.0, 0.0]
    with pytest.raises(ValueError, match=r"no correspondences within max_distance = 0.5.*nearest source-target distance"):
        register(far, S, max_distance=0.5)
    with pytest.raises(ValueError, match="no correspondences"):
        register(far, PointCloudTarget(S.sample(100, np.random.default_rng(1))), method="icp", max_distance=0.5)


def test_result_fields_and_stopping():
    S = Ellipsoid((1.0, 0.7, 0.45))
    src, T, _ = _problem(S, seed=7)
    r = register(src, S, "sdm", true_transformation=T)
    assert r.success and "converged" in r.message
    assert r.nit == len(r.history.objective) - 1 < 15
    assert r.nfev == sum(r.history.nfev) == r.nit + 1  # one correspondence search per iterate, no line search
    assert r.transformation.shape == (4, 4) and np.allclose(r.translation, r.transformation[:3, 3])
    assert np.array_equal(r.history.transformation[-1], r.transformation) and len(r.history.transformation) == r.nit + 1
    assert np.array_equal(r.history.transformation[0], np.eye(4))
    assert r.history.rotation_error_deg[0] == pytest.approx(10.0)
    r0 = register(src, S, "icp", max_iterations=3)
    assert not r0.success and r0.message == "maximum number of iterations reached" and r0.nit == 3
    assert convergence_order([1e-1, 1e-2, 1e-4, 1e-8]) == pytest.approx(2.0)
