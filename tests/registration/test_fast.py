"""The loop's internal fast paths (course.registration._fast) equal the formula functions."""

import numpy as np
import pytest

from course.registration import _fast
from course.registration.gradient import motion_matrix
from course.registration.icp import best_rigid_motion_svd
from course.registration.motion import make_transform, random_transform, transform_points
from course.registration.newton import point_to_plane_system


@pytest.fixture
def points():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, 3)) * [1.0, 0.5, 0.2] + [0.1, -0.2, 0.05]
    n = rng.normal(size=(500, 3))
    return rng, x, n / np.linalg.norm(n, axis=1, keepdims=True), rng.normal(size=500)


def test_plane_system(points):
    _, x, n, d = points
    H, b = _fast.plane_system(x, n, d)
    H_ref, b_ref = point_to_plane_system(x, n, d)
    assert np.allclose(H, H_ref, rtol=1e-13, atol=1e-12) and np.allclose(b, b_ref, rtol=1e-13, atol=1e-12)


def test_motion_matrix(points):
    _, x, _, _ = points
    assert np.allclose(_fast.motion_matrix(x), motion_matrix(x), rtol=1e-13, atol=1e-12)


def test_rigid_motion(points):
    rng, x, _, _ = points
    y = transform_points(random_transform(rng, 20.0, 0.3), x) + 0.01 * rng.normal(size=x.shape)
    assert np.allclose(_fast.rigid_motion(x, y), make_transform(*best_rigid_motion_svd(x, y)), atol=1e-12)
    xm = rng.normal(size=(20, 3)) * [3, 2, 0.1]  # the reflection case: still a rotation
    T = _fast.rigid_motion(xm, xm * [1, 1, -1])
    assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)
    assert np.allclose(T, make_transform(*best_rigid_motion_svd(xm, xm * [1, 1, -1])), atol=1e-10)
