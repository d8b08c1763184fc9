"""M matrix, gradient, closed-form rigid motion and ICP as gradient descent (Lecture §2.2, §2.3)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from course.registration.gradient import motion_matrix, objective_gradient, steepest_descent_direction
from course.registration.icp import (
    best_rigid_motion, best_rigid_motion_quaternion, best_rigid_motion_svd, icp_gradient_step,
)
from course.registration.motion import random_transform, transform_points, twist_exp, twist_log
from course.registration.problems import central_gradient, twist_objective
from course.registration.surfaces import Ellipsoid, HeightField


def test_M_is_the_metric_of_the_velocity_field():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(30, 3)) + [1.0, -2.0, 0.5]
    M = motion_matrix(x)
    for _ in range(5):
        C = rng.normal(size=6)
        v = C[:3] + np.cross(C[3:], x)
        assert C @ M @ C == pytest.approx(np.sum(v * v), rel=1e-12)
    assert np.allclose(M, M.T) and np.linalg.eigvalsh(M).min() > 0


@pytest.mark.parametrize("S", [Ellipsoid((1.0, 0.7, 0.45)), HeightField()], ids=["ellipsoid", "heightfield"])
def test_gradient_matches_finite_differences_of_true_objective(S):
    rng = np.random.default_rng(1)
    x = S.sample(50, rng) + 0.03 * rng.normal(size=(50, 3))
    g = objective_gradient(x, S.closest_point(x).point)
    fd = central_gradient(twist_objective(S, x), np.zeros(6), h=1e-6)
    assert np.allclose(g, fd, rtol=1e-6, atol=1e-9)
    D = steepest_descent_direction(motion_matrix(x), g)
    assert g @ D < 0


def test_closed_form_recovers_known_transform_svd_and_quaternion():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(40, 3))
    T = random_transform(rng, 70.0, 2.0)
    y = transform_points(T, x)
    for method in ("svd", "quaternion"):
        R, t = best_rigid_motion(x, y, method=method)
        assert np.allclose(R, T[:3, :3], atol=1e-10) and np.allclose(t, T[:3, 3], atol=1e-10)
    # with noise and weights both methods agree, and agree with scipy's Wahba solver
    yn = y + 0.05 * rng.normal(size=y.shape)
    w = rng.random(40)
    R1, t1 = best_rigid_motion_svd(x, yn, w)
    R2, t2 = best_rigid_motion_quaternion(x, yn, w)
    assert np.allclose(R1, R2, atol=1e-9) and np.allclose(t1, t2, atol=1e-9)
    mx, my = w @ x / w.sum(), w @ yn / w.sum()
    R3 = Rotation.align_vectors(yn - my, x - mx, weights=w)[0].as_matrix()
    assert np.allclose(R1, R3, atol=1e-9)


def test_reflection_case_gives_proper_rotation():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(20, 3)) * [3.0, 2.0, 0.1]  # nearly planar: a reflection fits best
    y = x * [1.0, 1.0, -1.0]
    for method in ("svd", "quaternion"):
        R, t = best_rigid_motion(x, y, method=method)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-10)
        assert np.linalg.det(R) == pytest.approx(1.0)
    R1, _ = best_rigid_motion_svd(x, y)
    R2, _ = best_rigid_motion_quaternion(x, y)
    assert np.allclose(R1, R2, atol=1e-8)
    # no proper rotation does better (a sweep of random rotations)
    best = np.sum((x @ R1.T + (y.mean(0) - R1 @ x.mean(0)) - y) ** 2)
    for Rr in Rotation.random(200, random_state=4).as_matrix():
        assert np.sum((x @ Rr.T + (y.mean(0) - Rr @ x.mean(0)) - y) ** 2) >= best - 1e-9


def test_icp_is_gradient_descent_in_the_M_metric_to_first_order():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(30, 3))
    for eps in (1e-2, 1e-3):
        y = transform_points(twist_exp(eps * rng.normal(size=6)), x) + eps * 0.1 * rng.normal(size=x.shape)
        R, t = best_rigid_motion(x, y)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, t
        u = icp_gradient_step(x, y)
        assert np.linalg.norm(twist_log(T) - u) < 5 * eps**2


def test_bad_inputs():
    with pytest.raises(ValueError, match="same shape"):
        best_rigid_motion(np.zeros((4, 3)), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="at least 3"):
        best_rigid_motion(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="'svd' or 'quaternion'"):
        best_rigid_motion(np.eye(3), np.eye(3), method="horn")
    with pytest.raises(ValueError, match="collinear"):
        steepest_descent_direction(motion_matrix(np.outer(np.arange(5.0), [1, 0, 0])), np.ones(6))
