"""The bunny, simulated depth scans, and registration of bunny scans with a known transform."""

import numpy as np
import pytest

from course.registration import PointCloudTarget, Sphere, register
from course.registration.motion import invert_transform, rotation_error_deg, transform_points
from course.registration.problems import misaligned
from course.registration.scans import depth_scan, load_bunny, look_at_camera, read_ply, sample_mesh, scan_pair


@pytest.fixture(scope="module")
def bunny():
    return load_bunny()


def test_bunny_loads(bunny):
    V, F = bunny
    assert V.shape == (8171, 3) and F.shape == (16301, 3)
    assert F.min() == 0 and F.max() == 8170
    assert 0.1 < np.ptp(V, axis=0).max() < 0.2  # metres


def _brute_force_depth(V, F, cam):
    """Nearest hit per pixel by testing every ray against every triangle (chunked)."""
    o, d = cam.rays()
    A, B, C = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    e1, e2 = B - A, C - A
    best = np.full(len(d), np.inf)
    for s in range(0, len(d), 32):
        dd, oo = d[s:s + 32, None, :], o[s:s + 32, None, :]
        p = np.cross(dd, e2)
        det = np.sum(e1 * p, -1)
        with np.errstate(divide="ignore", invalid="ignore"):
            tv = oo - A
            u = np.sum(tv * p, -1) / det
            q = np.cross(tv, e1)
            v = np.sum(dd * q, -1) / det
            t = np.sum(e2 * q, -1) / det
        ok = (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (np.abs(det) > 1e-18)
        best[s:s + 32] = np.where(ok, t, np.inf).min(axis=1)
    return best


def test_mesh_depth_scan_matches_brute_force_ray_casting(bunny):
    V, F = bunny
    c = 0.5 * (V.min(0) + V.max(0))
    cam = look_at_camera(c + [0.1, 0.05, 0.4], c, width=24, height=20, fov_deg=25)
    scan = depth_scan((V, F), cam)
    truth = _brute_force_depth(V, F, cam)
    pix = scan.pixels[:, 0] * cam.width + scan.pixels[:, 1]
    assert set(pix) == set(np.flatnonzero(np.isfinite(truth)))
    assert np.allclose(scan.depth, truth[pix], rtol=1e-10)
    # visible side: normals face the camera
    assert np.mean(np.sum((cam.position - scan.points) * scan.normals, 1) > 0) > 0.97


def test_analytic_scan_sees_only_the_visible_hemisphere_and_noise_is_along_the_ray():
    S = Sphere(1.0)
    cam = look_at_camera([0.0, 0.0, 4.0], [0.0, 0.0, 0.0], width=60, height=60, fov_deg=40)
    scan = depth_scan(S, cam)
    assert np.abs(np.linalg.norm(scan.points, axis=1) - 1).max() < 1e-12
    assert np.all(np.sum((cam.position - scan.points) * scan.normals, 1) > 0)
    noisy = depth_scan(S, cam, noise=0.002, rng=np.random.default_rng(0))
    dz = noisy.depth - scan.depth
    assert abs(np.std(dz) - 0.002) < 0.0002
    along = noisy.points - scan.points
    o, d = cam.rays()
    pix = scan.pixels[:, 0] * 60 + scan.pixels[:, 1]
    assert np.allclose(np.cross(along, d[pix]), 0, atol=1e-12)
    ortho = depth_scan(S, look_at_camera([0, 0, 4.0], [0, 0, 0], width=50, height=50, kind="orthographic", extent=3.0))
    assert len(ortho.points) == pytest.approx(np.pi / 4 * (50 * 2 / 3) ** 2, rel=0.05)
    with pytest.raises(ValueError, match="Generator"):
        depth_scan(S, cam, noise=0.01)


def test_known_transform_recovered_on_bunny_scans(bunny):
    V, F = bunny
    rng = np.random.default_rng(1)
    a, b = scan_pair((V, F), angle_deg=40.0, resolution=120)
    overlap = len(a.points), len(b.points)
    assert min(overlap) > 1500
    pts, nrm = sample_mesh(V, F, 150_000, rng)
    target = PointCloudTarget(pts, nrm)
    p = misaligned(points=a.points, angle_deg=10.0, shift=0.005, seed=rng)
    src, T = p.source, p.transformation
    r = register(src, target, "gauss-newton", max_distance=0.02, max_iterations=20, true_transformation=T)
    assert rotation_error_deg(r.transformation, T) < 0.02
    # partial overlap: scan A against scan B, far points rejected by max_distance
    src_b = transform_points(invert_transform(T), b.points)
    tb = PointCloudTarget(a.points, a.normals)
    coarse = register(src_b, tb, "gauss-newton", max_distance=0.02, max_iterations=5)
    r2 = register(src_b, tb, "gauss-newton", init=coarse.transformation, max_distance=0.003, max_iterations=40)
    assert rotation_error_deg(r2.transformation, T) < 0.5
    assert 0.3 < r2.fitness < 1.0  # only part of B overlaps A


def test_read_ply_errors(tmp_path):
    p = tmp_path / "x.ply"
    p.write_text("not a ply\n")
    with pytest.raises(ValueError, match="not a PLY"):
        read_ply(p)
    p.write_text("ply\nformat binary_little_endian 1.0\nelement vertex 0\nend_header\n")
    with pytest.raises(ValueError, match="ASCII"):
        read_ply(p)
