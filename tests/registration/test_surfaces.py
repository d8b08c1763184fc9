"""Exact foot points, distances and curvatures of the analytic surfaces (Lecture §2.1)."""

import numpy as np
import pytest

from course.registration.surfaces import Cylinder, Ellipsoid, HeightField, Plane, Sphere

SURFACES = {
    "plane": Plane(point=(0.1, -0.2, 0.3), normal=(1.0, 2.0, 2.0), radius=1.5),
    "sphere": Sphere(0.8, center=(0.3, -0.1, 0.2)),
    "cylinder": Cylinder(0.6, axis=(1.0, 0.5, 0.2), point=(0.1, 0.0, 0.0), length=4.0),
    "ellipsoid": Ellipsoid((1.0, 0.7, 0.45)),
    "heightfield": HeightField(),
}


def _near_points(S, rng, n=40, spread=0.08):
    base = S.sample(4 * n, rng)
    if isinstance(S, (HeightField, Plane, Cylinder)):  # stay away from the sampled patch's edges
        c = base.mean(axis=0)
        base = base[np.argsort(np.linalg.norm(base - c, axis=1))[:n]]
    else:
        base = base[:n]
    return base + spread * rng.normal(size=base.shape)


@pytest.mark.parametrize("name", SURFACES)
def test_foot_point_on_surface_and_along_normal(name):
    S, rng = SURFACES[name], np.random.default_rng(1)
    p = _near_points(S, rng)
    fp = S.closest_point(p)
    # the foot point lies on the surface
    assert np.abs(S.closest_point(fp.point).distance).max() < 1e-10
    # p - s is parallel to the unit normal, with signed length d
    assert np.allclose(np.linalg.norm(fp.normal, axis=1), 1.0)
    assert np.allclose(p - fp.point, fp.distance[:, None] * fp.normal, atol=1e-10)
    # frame (e1, e2, n) orthonormal and right-handed
    e1, e2 = fp.directions[:, 0], fp.directions[:, 1]
    assert np.allclose(np.sum(e1 * e2, 1), 0, atol=1e-10)
    assert np.allclose(np.sum(e1 * fp.normal, 1), 0, atol=1e-10)
    assert np.allclose(np.cross(e1, e2), fp.normal, atol=1e-10)


@pytest.mark.parametrize("name", SURFACES)
def test_distance_against_brute_force_on_dense_samples(name):
    S, rng = SURFACES[name], np.random.default_rng(2)
    p = _near_points(S, rng, n=20)
    exact = np.abs(S.signed_distance(p))
    dense = S.sample(300_000, rng)
    brute = np.array([np.min(np.linalg.norm(dense - q, axis=1)) for q in p])
    # the exact distance is a lower bound of the sampled one, and the gap is at most the sampling gap
    assert np.all(exact <= brute + 1e-12)
    assert np.max(brute - exact) < 5e-3


def test_signs_and_closed_form_distances():
    rng = np.random.default_rng(3)
    S = SURFACES["sphere"]
    p = S.center + rng.normal(size=(50, 3))
    assert np.allclose(S.signed_distance(p), np.linalg.norm(p - S.center, axis=1) - S.radius)
    E = Ellipsoid((1.0, 0.7, 0.45))
    assert E.signed_distance(np.zeros((1, 3)))[0] == pytest.approx(-0.45)  # nearest along the short axis
    assert E.signed_distance(np.array([[2.0, 0, 0]]))[0] == pytest.approx(1.0)
    E2 = Ellipsoid((1.0, 1.0, 1.0))
    assert np.allclose(E2.signed_distance(p), np.linalg.norm(p, axis=1) - 1.0)


def test_curvature_conventions_sphere_cylinder():
    fp = Sphere(2.0).closest_point(np.array([[0, 0, 3.0]]))
    assert np.allclose(fp.curvatures, -0.5) and np.allclose(fp.radii, -2.0)
    fp = Cylinder(0.5).closest_point(np.array([[1.0, 0, 0.3]]))
    assert np.allclose(fp.curvatures, [[-2.0, 0.0]])
    assert np.allclose(np.abs(fp.directions[0, 1]), [0, 0, 1])  # the flat direction is axial


def test_ellipsoid_curvatures_against_gaussian_curvature_closed_form():
    a, b, c = 1.0, 0.7, 0.45
    E = Ellipsoid((a, b, c))
    x = E.sample(200, np.random.default_rng(4))
    fp = E.closest_point(x)
    K_true = 1.0 / ((a * b * c) ** 2 * np.sum((x / np.array([a, b, c]) ** 2) ** 2, axis=1) ** 2)
    assert np.allclose(fp.curvatures.prod(axis=1), K_true, rtol=1e-9)
    assert np.all(fp.curvatures < 0)  # convex with outward normal


def test_heightfield_curvatures_against_gauss_and_mean_formulas():
    S = HeightField()
    x = S.sample(200, np.random.default_rng(5))
    fp = S.closest_point(x)
    hx, hy = S.grad(x[:, 0], x[:, 1])
    hxx, hxy, hyy = S.hess(x[:, 0], x[:, 1])
    W2 = 1 + hx**2 + hy**2
    K = (hxx * hyy - hxy**2) / W2**2
    H = ((1 + hx**2) * hyy - 2 * hx * hy * hxy + (1 + hy**2) * hxx) / (2 * W2**1.5)
    assert np.allclose(fp.curvatures.prod(axis=1), K, atol=1e-12)
    assert np.allclose(fp.curvatures.mean(axis=1), H, atol=1e-12)


@pytest.mark.parametrize("name", ["sphere", "cylinder", "ellipsoid", "heightfield", "plane"])
def test_ray_intersection_first_hit(name):
    S, rng = SURFACES[name], np.random.default_rng(6)
    target = _near_points(S, rng, n=30, spread=0.0)
    origin = target.mean(axis=0) + np.array([0.3, 0.2, 5.0])
    d = target - origin
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    tau = S.intersect_ray(np.broadcast_to(origin, d.shape), d)
    hit = np.isfinite(tau)
    assert hit.mean() > 0.9
    q = origin + tau[hit, None] * d[hit]
    assert np.abs(S.signed_distance(q)).max() < 1e-9
    # the hit is the first one: no sign change of the distance before it along the ray
    s0 = np.sign(S.signed_distance(np.broadcast_to(origin, (1, 3))))[0]
    for frac in (0.25, 0.5, 0.9, 0.99):
        assert np.all(np.sign(S.signed_distance(origin + frac * tau[hit, None] * d[hit])) == s0)


def test_bad_inputs():
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        Sphere().closest_point(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        Sphere().closest_point(np.array([[0, np.nan, 1.0]]))
    with pytest.raises(ValueError, match="positive"):
        Sphere(-1.0)
    with pytest.raises(ValueError, match="semi-axis"):
        Ellipsoid((1.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="number of samples n must be an integer >= 1, got 0"):
        Sphere().sample(0, np.random.default_rng())


@pytest.mark.parametrize("q", [(0.7, 0.0, 0.0), (0.7, 0.0, 1e-80), (0.0, 0.3, 0.0), (0.5, -0.2, 0.0),
                               (0.0, 0.0, 0.0), (0.95, 0.1, 0.0), (1.3, 0.0, 0.0)])
def test_ellipsoid_foot_point_is_the_closest_point_on_symmetry_planes(q):
    """Inside, on a symmetry plane, past a centre of curvature, the closest point leaves the plane
    (Eberly's special case). Truth: the minimum distance over a dense sampling of the surface (the
    sampling's spacing ~3e-3 bounds its error by ~1e-5 in distance)."""
    E = Ellipsoid((1.0, 0.7, 0.45))
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 2001), np.linspace(0, np.pi, 1001))
    X = np.stack([np.cos(u) * np.sin(v), 0.7 * np.sin(u) * np.sin(v), 0.45 * np.cos(v)], -1).reshape(-1, 3)
    brute = np.min(np.linalg.norm(X - np.asarray(q), axis=1))
    fp = E.closest_point(np.array([q]))
    assert abs(np.sum(fp.point[0] ** 2 / E.axes ** 2) - 1) < 1e-12
    assert abs(abs(fp.distance[0]) - brute) < 2e-5
    assert abs(np.linalg.norm(fp.point[0] - q) - brute) < 2e-5


@pytest.mark.parametrize("axes, q, distance", [
    ((0.8, 0.8, 0.8), (0.0, 0.0, 0.0), 0.8),    # the centre of a sphere: every surface point is closest
    ((1.0, 1.0, 2.0), (0.0, 0.0, 0.0), 1.0),    # the centre of a prolate spheroid: its equator
    ((1.0, 1.0, 2.0), (0.0, 0.0, 0.5), None),   # on its axis, inside: a circle of closest points
    ((2.0, 2.0, 1.0), (0.0, 0.0, 0.0), 1.0),    # an oblate spheroid's centre: its two poles
])
def test_ellipsoid_foot_point_where_closest_points_tie(axes, q, distance):
    """Where many surface points are equally close the foot point is one of them: on the surface, at
    the least distance (closed form, or the minimum over a dense sampling of the surface)."""
    E = Ellipsoid(axes)
    fp = E.closest_point(np.array([q]))
    assert abs(np.sum(fp.point[0] ** 2 / E.axes ** 2) - 1) < 1e-12
    if distance is None:
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 801), np.linspace(0, np.pi, 2001))
        X = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), 2.0 * np.cos(v)], -1).reshape(-1, 3)
        distance = np.min(np.linalg.norm(X - np.asarray(q), axis=1))
    assert np.linalg.norm(fp.point[0] - q) == pytest.approx(distance, abs=2e-5)
    assert abs(fp.distance[0]) == pytest.approx(distance, abs=2e-5)
