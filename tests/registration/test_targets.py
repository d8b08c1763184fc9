"""Targets: cached nearest-neighbour margins stay exact; max-distance rejection; surfaces and clouds
answer alike, in any frame."""

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from course.registration import PointCloudTarget, Sphere, SurfaceTarget, find_correspondences
from course.registration.targets import Frame


def test_cached_nearest_neighbours_are_exact():
    rng = np.random.default_rng(0)
    target = PointCloudTarget(rng.random((20000, 3)))
    ref = cKDTree(target.points)
    x = rng.random((5000, 3))
    _, _, state = target.nearest(x)
    for step in (1e-5, 1e-4, 1e-3, 1e-2, 1e-1):
        x = x + step * rng.normal(size=x.shape)
        d, j, state = target.nearest(x, state)
        d_ref, j_ref = ref.query(x)
        assert np.array_equal(j, j_ref)
        assert np.allclose(d, d_ref, atol=1e-15)


def test_kd_tree_queries_are_exact_at_the_bound_and_on_every_thread_count():
    """The KD-tree (pykdtree) gives the brute-force neighbours, k = 1 and the K candidates of the cache,
    in one thread (small queries) and on every core (large ones); a pair exactly at the distance bound
    is found (correspondences keep ‖x − y‖ <= max_distance)."""
    from course.registration.targets import NEAREST_CANDIDATES as K, PARALLEL_QUERY
    rng = np.random.default_rng(6)
    pts = rng.random((400, 3))
    target = PointCloudTarget(pts)
    for n in (50, PARALLEL_QUERY + 10):
        x = rng.random((n, 3)) * 1.2 - 0.1
        for k, bound in ((1, np.inf), (1, 0.06), (K, 0.12)):
            d, j = target._query(x, k, bound)
            dist = cdist(x, pts)  # brute force
            ref = np.argsort(dist, axis=1)[:, :k]
            d_ref = np.take_along_axis(dist, ref, axis=1)
            found = d_ref <= bound
            assert np.array_equal(np.isfinite(d), found)
            assert np.array_equal(j[found], ref[found]) and np.all(j[~found] == len(pts))
            assert np.allclose(d[found], d_ref[found], rtol=1e-15, atol=0)
    grid = np.stack(np.meshgrid(*3 * [np.arange(4.0)], indexing="ij"), axis=-1).reshape(-1, 3)
    at_bound = grid[:5] + [0.25, 0.0, 0.0]  # exactly 0.25 from its nearest grid point
    d, j, _ = PointCloudTarget(grid).nearest(at_bound, max_distance=0.25)
    assert np.array_equal(d, np.full(5, 0.25)) and np.array_equal(j, np.arange(5))


def test_max_distance_and_normals():
    rng = np.random.default_rng(1)
    S = Sphere(1.0)
    pts = S.sample(5000, rng)
    target = PointCloudTarget(pts, pts)
    x = np.vstack([S.sample(50, rng) * 1.01, [[3.0, 0.0, 0.0]]])
    c = find_correspondences(target, x, max_distance=0.5)
    assert len(c.index) == 50 and 50 not in c.index
    assert c.fitness == pytest.approx(50 / 51)
    assert np.allclose(c.distance, np.sum((c.x - c.foot) * c.normal, axis=1))
    cs = find_correspondences(S, x, max_distance=0.5, need="curvatures")
    assert np.allclose(cs.distance, 0.01, atol=1e-12) and np.allclose(cs.curvatures, -1.0)
    with pytest.raises(ValueError, match="need must be"):
        find_correspondences(S, x, need="everything")
    with pytest.raises(ValueError, match=r"target normals must have shape \(5000, 3\)"):
        PointCloudTarget(pts, pts[:10])


def test_cached_nearest_neighbours_with_a_distance_bound_are_exact():
    rng = np.random.default_rng(2)
    target = PointCloudTarget(rng.random((20000, 3)))
    ref = cKDTree(target.points)
    x = rng.random((5000, 3)) * 1.2 - 0.1  # some points outside the cloud, beyond the bound
    _, _, state = target.nearest(x, max_distance=0.02)
    for step, bound in ((1e-4, 0.02), (1e-3, np.inf), (1e-3, 0.01), (1e-2, 0.02)):
        x = x + step * rng.normal(size=x.shape)
        d, j, state = target.nearest(x, state, max_distance=bound)
        d_ref, j_ref = ref.query(x, distance_upper_bound=bound)
        found = np.isfinite(d_ref)
        assert np.array_equal(np.isfinite(d), found)
        assert np.array_equal(j[found], j_ref[found]) and np.allclose(d[found], d_ref[found], atol=1e-15)


def test_surface_and_cloud_targets_answer_in_a_frame():
    """The same correspondences, in world coordinates or in a centred and scaled frame."""
    rng = np.random.default_rng(3)
    S = Sphere(0.7, center=(5.0, -2.0, 1.0))
    pts = S.sample(4000, rng)
    fp = S.closest_point(pts)
    frame = Frame(np.array([4.0, -1.0, 0.5]), 0.25)
    x = S.sample(200, rng) * 1.0 + 0.01 * rng.normal(size=(200, 3))
    for target in (SurfaceTarget(S), PointCloudTarget(pts, fp.normal, fp.curvatures, fp.directions)):
        world = target.correspondences(x, 0.5, "curvatures")
        local = target.correspondences(frame.to_local(x), 0.5 / frame.scale, "curvatures", frame=frame)
        assert np.array_equal(world.index, local.index)
        assert np.allclose(frame.to_world(local.foot), world.foot, atol=1e-12)
        assert np.allclose(local.distance * frame.scale, world.distance, atol=1e-12)
        assert np.allclose(local.curvatures / frame.scale, world.curvatures)
        assert np.allclose(local.normal, world.normal)
        assert np.allclose(target.nearest_distance(frame.to_local(x), frame) * frame.scale,
                           target.nearest_distance(x), atol=1e-12)
        points_only = target.correspondences(frame.to_local(x), 0.5 / frame.scale, "points", frame=frame)
        assert np.allclose(target.normals_at(points_only, frame), world.normal)
    cloud = PointCloudTarget(pts)
    assert cloud.normals_at(cloud.correspondences(x, need="points")) is None  # no normals at hand: none estimated
    c = cloud.correspondences(x, 0.5, need="points")
    assert np.array_equal(c.foot, cloud.points[c.target_index])  # Open3D's correspondence_set: (index, target_index)


@pytest.mark.parametrize("m", [3, 5, 2000])
def test_cached_candidates_are_exact_for_moves_of_every_size(m):
    """Moves below the nearest-gap margin, between it and the candidate radius, and beyond it: the
    answer is always the KD-tree's (targets smaller than the number of candidates included)."""
    rng = np.random.default_rng(4)
    pts = rng.random((m, 3))
    target = PointCloudTarget(pts)
    ref = cKDTree(pts)
    x = rng.random((3000, 3))
    _, _, state = target.nearest(x)
    spacing = np.median(ref.query(pts, k=2)[0][:, 1])
    for scale in (1e-3, 0.1, 0.3, 0.6, 1.0, 3.0):
        x = x + scale * spacing * rng.normal(size=x.shape)
        for bound in (np.inf, 2 * spacing):
            d, j, state = target.nearest(x, state, max_distance=bound)
            d_ref, j_ref = ref.query(x, distance_upper_bound=bound)
            found = np.isfinite(d_ref)
            assert np.array_equal(np.isfinite(d), found)
            assert np.array_equal(j[found], j_ref[found]) and np.allclose(d[found], d_ref[found], atol=1e-15)


@pytest.mark.parametrize("method", ["gauss-newton", "icp", "sdm"])
def test_registration_with_and_without_the_neighbour_cache_is_identical(method):
    """The cache (predicted moves, in-place candidate updates) never changes a correspondence: the
    whole run, pose by pose, equals the run that queries the KD-tree afresh at every iteration, and the
    final correspondences equal a brute-force search."""
    rng = np.random.default_rng(5)
    S = Sphere(1.0)
    pts = S.sample(3000, rng) * [1.0, 0.8, 0.6]
    src = S.sample(800, rng) * [1.0, 0.8, 0.6] + 0.003 * rng.normal(size=(800, 3))
    from course.registration.motion import random_transform, transform_points
    src = transform_points(random_transform(rng, 8.0, 0.05), src)
    from course.registration import register
    from course.registration.estimation import estimate_normals, estimate_curvatures
    normals = estimate_normals(pts, k=12)
    est = estimate_curvatures(pts, normals, k=20)
    runs = [register(src, PointCloudTarget(pts, normals, est.curvatures, est.directions, cache_neighbours=cache),
                     method, max_iterations=25, tolerance=0.0, max_distance=0.1) for cache in (True, False)]
    assert len(runs[0].history.transformation) == len(runs[1].history.transformation) == 26
    for a, b in zip(runs[0].history.transformation, runs[1].history.transformation):
        assert np.array_equal(a, b)
    x = transform_points(runs[0].transformation, src)
    brute = np.argmin(((x[:, None, :] - pts[None, :, :]) ** 2).sum(-1), axis=1)
    c = find_correspondences(PointCloudTarget(pts), x, max_distance=0.1, need="points")
    assert np.array_equal(c.target_index, brute[c.index])


def test_cached_nearest_neighbours_stay_exact_while_points_drift():
    """Points drifting a fraction of the spacing per call (as under ICP): rows whose certificate passed
    take their current position as the reference of the nearest-unchanged test; every answer is still the
    KD-tree's, and the re-referenced rows are exercised."""
    rng = np.random.default_rng(7)
    pts = rng.random((3000, 3))
    target = PointCloudTarget(pts)
    ref = cKDTree(pts)
    spacing = np.median(ref.query(pts, k=2)[0][:, 1])
    x = rng.random((2000, 3))
    drift = 0.15 * spacing * rng.normal(size=3)
    state, moved_reference = None, 0
    for _ in range(30):
        x = x + drift + 0.05 * spacing * rng.normal(size=x.shape)
        d, j, state = target.nearest(x, state, max_distance=3 * spacing)
        d_ref, j_ref = ref.query(x, distance_upper_bound=3 * spacing)
        found = np.isfinite(d_ref)
        assert np.array_equal(np.isfinite(d), found)
        assert np.array_equal(j[found], j_ref[found]) and np.allclose(d[found], d_ref[found], atol=1e-15)
        moved_reference = max(moved_reference, int((state.reference != state.origin).any(axis=1).sum()))
    assert moved_reference > 100


def test_cached_no_neighbour_within_the_bound_stays_exact():
    """Points with no target point within max_distance keep that answer while they drift inside its margin;
    a call with a larger bound (a line-search trial asks with none) finds their nearest points again."""
    rng = np.random.default_rng(8)
    pts = rng.random((2000, 3))
    target = PointCloudTarget(pts)
    ref = cKDTree(pts)
    spacing = np.median(ref.query(pts, k=2)[0][:, 1])
    x = np.vstack([rng.random((1000, 3)), rng.random((1000, 3)) + [0.0, 0.0, 1.0 + 4 * spacing]])  # half far off
    bound = 6 * spacing
    state, empty_rows = None, 0
    for i in range(25):
        x = x + 0.1 * spacing * rng.normal(size=x.shape)
        for b in ((bound, np.inf) if i % 5 == 4 else (bound,)):
            d, j, state = target.nearest(x, state, max_distance=b)
            d_ref, j_ref = ref.query(x, distance_upper_bound=b)
            found = np.isfinite(d_ref)
            assert np.array_equal(np.isfinite(d), found)
            assert np.array_equal(j[found], j_ref[found]) and np.allclose(d[found], d_ref[found], atol=1e-15)
        empty_rows = max(empty_rows, int(((state.nearest == len(pts)) & (state.margin2 > 0)).sum()))
    assert empty_rows > 100
