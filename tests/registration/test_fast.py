"""The loop's internal fast paths (course.registration._fast) equal the formula functions."""

import numpy as np
import pytest

from course.registration import _fast
from course.registration.gradient import motion_matrix
from course.registration.icp import best_rigid_motion_svd
from course.registration.motion import make_transform, random_transform, transform_points
from course.registration.newton import point_to_plane_system, solve_observable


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


def test_plane_and_motion(points):
    _, x, n, d = points
    H, b, M = _fast.plane_and_motion(x, n, d)
    H_ref, b_ref = point_to_plane_system(x, n, d)
    assert np.allclose(H, H_ref, rtol=1e-13, atol=1e-12) and np.allclose(b, b_ref, rtol=1e-13, atol=1e-12)
    assert np.allclose(M, motion_matrix(x), rtol=1e-13, atol=1e-12)


def test_observable_step(points):
    """Equal to solve_observable's step: a well-posed system (C = −H⁻¹b), a plane (three motions left at
    zero) and H = 0 (no step)."""
    rng, x, n, d = points
    H, b, M = _fast.plane_and_motion(x, n, d)
    assert np.allclose(_fast.observable_step(H, b, M, 1e-6), solve_observable(H, b, M, 1e-6).step, rtol=1e-10, atol=1e-13)
    assert np.allclose(_fast.observable_step(H, b, M, 1e-6), -np.linalg.solve(H, b), rtol=1e-9)
    flat = np.tile([0.0, 0.0, 1.0], (len(x), 1))  # a plane z = const: x, y translation and z rotation unobservable
    H, b, M = _fast.plane_and_motion(x, flat, d)
    ref = solve_observable(H, b, M, 1e-6)
    assert ref.null_space.shape[1] == 3
    assert np.allclose(_fast.observable_step(H, b, M, 1e-6), ref.step, rtol=1e-9, atol=1e-12)
    assert np.array_equal(_fast.observable_step(np.zeros((6, 6)), b, M, 1e-6), np.zeros(6))


def test_observable_eigenvalues(points):
    from scipy.linalg import eigh
    _, x, n, d = points
    for normals in (n, np.tile([0.0, 0.0, 1.0], (len(x), 1))):
        H, _, M = _fast.plane_and_motion(x, normals, d)
        assert np.allclose(_fast.observable_eigenvalues(H, M), eigh(H, M, eigvals_only=True), rtol=1e-9,
                           atol=1e-12 * np.abs(H).max())


def test_row_dot_is_einsums_sum():
    """targets._row_dot adds a row's products in the order np.einsum("ij,ij->i") does on x86-64 (numpy 2):
    bit-identical there, to round-off everywhere; for every row count (einsum's SIMD loops by length)."""
    import platform

    from course.registration.targets import _row_dot

    rng = np.random.default_rng(3)
    exact = platform.machine() in ("x86_64", "AMD64") and int(np.__version__.split(".")[0]) >= 2
    for n in (*range(1, 20), 257, 3861):
        a = rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-6, 6, size=(n, 1))
        b = rng.normal(size=(n, 3))
        for u, v in ((a, b), (a, None), (a[::2], b[::2])):
            ref = np.einsum("ij,ij->i", u, u if v is None else v)
            got = _row_dot(u.copy(), None if v is None else v, overwrite=True)
            scale = (np.abs(u) * np.abs(u if v is None else v)).sum(axis=1)  # round-off of a 3-term sum
            assert np.all(np.abs(got - ref) <= 4 * np.finfo(float).eps * scale)
            if exact:
                assert np.array_equal(got, ref)



def test_the_6x6_solves_without_numpys_private_gufuncs(points, monkeypatch):
    """_fast falls back to np.linalg's public functions where numpy lacks the private gufuncs: the
    same step and eigenvalues."""
    _, x, n, d = points
    H, b, M = _fast.plane_and_motion(x, n, d)
    step, eigenvalues = _fast.observable_step(H, b, M, 1e-6), _fast.observable_eigenvalues(H, M)
    monkeypatch.setattr(_fast, "_umath_linalg", None)
    assert np.allclose(_fast.observable_step(H, b, M, 1e-6), step, rtol=1e-12, atol=1e-15)
    assert np.allclose(_fast.observable_eigenvalues(H, M), eigenvalues, rtol=1e-12, atol=1e-15 * np.abs(H).max())
