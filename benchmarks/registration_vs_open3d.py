"""Registration benchmark: ours (course.registration) against Open3D's registration_icp.

Three cloud pairs, each a known rigid motion of 10 degrees (plus a small translation) away:

* bunny: a 200x200 depth scan of the Stanford bunny (about 7k points) against 800k area-uniform
  samples of the bunny mesh with interpolated normals (and curvatures for SDM);
* heightfield: a 180x180 depth scan of a smooth height field (32,400 points) against 200k samples
  of the same surface with exact normals and curvatures;
* bunny scan-to-scan: two 200x200 depth scans of the bunny from cameras 40 degrees apart (partial
  overlap), the target scan with normals and curvatures estimated from its points (PCA normals
  oriented to its camera, local quadrics). Sampling differs between the scans, so no method reaches
  the true pose to 1e-3 degree: here "iters<1e-3deg" counts the iterations to within 1e-3 degree of
  the method's own limit (its pose after five times the iteration budget), and "final err" is
  against the truth.

"iters<1e-3deg" is the iteration after which the error stays below 1e-3 degree within the budget
("-" if it does not).

Ours: Gauss–Newton, SDM as the lecture defines it (clamped α, full step), SDM with a strong-Wolfe line
search on the true objective (line_search="wolfe"), exact Newton (method="newton"), ICP, gradient.
For each method: iterations until the rotation error is below 1e-3 degree, the final error, the
wall time per iteration (marginal: (T(N2) − T(N1))/(N2 − N1), best of a few repeats, so that
KD-tree construction and setup are excluded for both libraries) and the ratio of our time per
iteration to Open3D's for the same kind of step, and the wall time of one whole call that runs just
the iterations needed to reach the threshold (Open3D builds its KD-tree inside that call, so ours
includes building the PointCloudTarget too: its KD-tree, and also the validation and normalisation of
the given normals, which Open3D's call does not do; between iterations our PointCloudTarget caches
nearest-neighbour margins, see PointCloudTarget.nearest; the row "no NN cache" turns that off). The
last column is the rotation between our final pose and Open3D's after the same number of iterations
of the same method: the same fixed point (~1e-14) where both converge to it. The paths to it differ
(Open3D applies point-to-plane steps as small-angle Euler rotations, we apply the exponential map),
so the iteration counts can differ by one. Open3D is optional: without it the peer columns say so.
Run:  python benchmarks/registration_vs_open3d.py [--quick]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from course.registration import HeightField, PointCloudTarget, register
from course.registration.convergence import settled_below
from course.registration.estimation import estimate_curvatures, estimate_normals
from course.registration.motion import rotation_error_deg
from course.registration.problems import misaligned
from course.registration.scans import depth_scan, load_bunny, look_at_camera, mesh_sample_target, scan_pair

try:
    import open3d as o3d

    REG = o3d.pipelines.registration
except Exception as err:  # ImportError, or a missing system library such as libusb-1.0
    o3d, REG, O3D_ERROR = None, None, err

THRESHOLD_DEG = 1e-3


def make_pairs(quick: bool, rng: np.random.Generator):
    V, F = load_bunny()
    scan, _ = scan_pair((V, F), angle_deg=40.0, resolution=200)
    bunny_target = mesh_sample_target(V, F, 200_000 if quick else 800_000, rng)
    p1 = misaligned(points=scan.points, angle_deg=10.0, shift=0.005, seed=rng)
    S = HeightField()
    cam = look_at_camera([0.0, 0.0, 5.0], [0.0, 0.0, 0.0], width=180, height=180, fov_deg=30.0)
    hscan = depth_scan(S, cam)
    dense = S.sample(200_000, rng)
    fp = S.closest_point(dense)
    h_target = PointCloudTarget(dense, fp.normal, fp.curvatures, fp.directions)
    p2 = misaligned(points=hscan.points, angle_deg=10.0, shift=0.05, seed=rng)
    A, B = scan_pair((V, F), angle_deg=40.0, resolution=150 if quick else 200)
    nB = estimate_normals(B.points, k=16, viewpoint=B.camera.position)
    cB = estimate_curvatures(B.points, nB, k=20)
    s2s_target = PointCloudTarget(B.points, nB, cB.curvatures, cB.directions)
    p3 = misaligned(points=A.points, angle_deg=10.0, shift=0.005, seed=rng)
    return [  # name, source, target, truth, max distance, what "iters<1e-3deg" counts against
        ("bunny", p1.source, bunny_target, p1.transformation, 0.02, "truth"),
        ("heightfield", p2.source, h_target, p2.transformation, 0.5, "truth"),
        ("bunny scan-to-scan", p3.source, s2s_target, p3.transformation, 0.01, "limit"),
    ]


def ours_errors(src, target, T, method, max_dist, n_iter, reference="truth", **kw):
    """Rotation error after each of n_iter iterations against the truth T, or against the method's own
    limit (its pose after 5 n_iter iterations); and the pose after n_iter iterations."""
    ref = T
    if reference == "limit":
        ref = register(src, target, method, max_iterations=5 * n_iter, tolerance=0.0, max_distance=max_dist,
                       **kw).transformation
    r = register(src, target, method, max_iterations=n_iter, tolerance=0.0, max_distance=max_dist,
                 true_transformation=ref, **kw)
    return np.asarray(r.history.rotation_error_deg), r.transformation


def ours_time(src, target, method, max_dist, n1, n2, repeats, **kw):
    best = {n1: np.inf, n2: np.inf}
    for _ in range(repeats):
        for n in (n1, n2):
            t0 = time.perf_counter()
            register(src, target, method, max_iterations=n, tolerance=0.0, max_distance=max_dist, **kw)
            best[n] = min(best[n], time.perf_counter() - t0)
    return (best[n2] - best[n1]) / (n2 - n1)


def ours_time_to(src, target, method, max_dist, n, repeats, **kw):
    """Wall time of building the target (its KD-tree; normals and curvatures are given) plus a whole
    register() call of n iterations: what Open3D's registration_icp does inside one call."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fresh = PointCloudTarget(target.points, target.normals, *target.curvature_data(),
                                 cache_neighbours=target.cache_neighbours)
        register(src, fresh, method, max_iterations=n, tolerance=0.0, max_distance=max_dist, **kw)
        best = min(best, time.perf_counter() - t0)
    return best


def o3d_time_to(s, t, kind, max_dist, n, repeats):
    """Wall time of one registration_icp call of n iterations (it builds its KD-tree inside)."""
    best = np.inf
    crit = REG.ICPConvergenceCriteria(relative_fitness=-1.0, relative_rmse=-1.0, max_iteration=n)
    for _ in range(repeats):
        t0 = time.perf_counter()
        REG.registration_icp(s, t, max_dist, np.eye(4), o3d_estimation(kind), crit)
        best = min(best, time.perf_counter() - t0)
    return best


def o3d_clouds(src, target):
    s = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(src))
    t = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(target.points))
    t.normals = o3d.utility.Vector3dVector(target.normals)
    return s, t


def o3d_estimation(kind):
    return REG.TransformationEstimationPointToPoint() if kind == "point-to-point" else REG.TransformationEstimationPointToPlane()


def o3d_errors(s, t, T, kind, max_dist, n_iter, reference="truth"):
    """Error after each of n_iter Open3D iterations (one-iteration calls chained through ``init``)
    against the truth T, or against Open3D's own limit (its pose after 5 n_iter iterations); and the
    pose after n_iter iterations."""
    n_run = 5 * n_iter if reference == "limit" else n_iter
    poses = [np.eye(4)]
    crit = REG.ICPConvergenceCriteria(relative_fitness=-1.0, relative_rmse=-1.0, max_iteration=1)
    for _ in range(n_run):
        poses.append(np.asarray(REG.registration_icp(s, t, max_dist, poses[-1], o3d_estimation(kind), crit).transformation))
        if len(poses) > 3 and np.array_equal(poses[-1], poses[-2]):  # converged to a fixed point
            poses.extend([poses[-1]] * (n_run - len(poses) + 1))
            break
    ref = T if reference == "truth" else poses[-1]
    return np.asarray([rotation_error_deg(P, ref) for P in poses[: n_iter + 1]]), poses[n_iter]


def o3d_time(s, t, kind, max_dist, n1, n2, repeats):
    best = {n1: np.inf, n2: np.inf}
    for _ in range(repeats):
        for n in (n1, n2):
            crit = REG.ICPConvergenceCriteria(relative_fitness=-1.0, relative_rmse=-1.0, max_iteration=n)
            t0 = time.perf_counter()
            REG.registration_icp(s, t, max_dist, np.eye(4), o3d_estimation(kind), crit)
            best[n] = min(best[n], time.perf_counter() - t0)
    return (best[n2] - best[n1]) / (n2 - n1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smaller bunny target, fewer iterations and repeats")
    args = ap.parse_args()
    rng = np.random.default_rng(2024)
    repeats = 2 if args.quick else 3
    n_slow = 40 if args.quick else 60  # iteration budget of the linearly convergent methods
    print(f"# threshold {THRESHOLD_DEG:g} degree from a 10 degree start; time per iteration is marginal, best of {repeats}")
    if o3d is None:
        print(f"# Open3D peer missing ({type(O3D_ERROR).__name__}: {O3D_ERROR}); printing ours only")
    else:
        print(f"# Open3D {o3d.__version__}")
    t0 = time.perf_counter()
    pairs = make_pairs(args.quick, rng)
    print(f"# building the targets (samples, normals, curvatures, our KD-trees): {time.perf_counter() - t0:.1f} s")
    for name, src, target, T, max_dist, reference in pairs:
        what = "to within 1e-3 deg of its own limit" if reference == "limit" else "to within 1e-3 deg of the truth"
        print(f"\n## {name}: {len(src)} source points, {len(target)} target points, max distance {max_dist:g}; "
              f"iterations {what}")
        print(f"{'method':28s} {'iters<1e-3deg':>13s} {'final err (deg)':>16s} {'ms/iter':>9s} {'ours/Open3D':>12s} "
              f"{'ms to 1e-3deg':>14s} {'vs Open3D (deg)':>16s}")
        peer_ms: dict[str, float] = {}
        peer_T: dict[str, np.ndarray] = {}
        rows = []
        if o3d is not None:
            s, t = o3d_clouds(src, target)
            for kind in ("point-to-plane", "point-to-point"):
                n_it = 12 if kind == "point-to-plane" else n_slow
                errs, peer_T[kind] = o3d_errors(s, t, T, kind, max_dist, n_it, reference)
                ms = 1e3 * o3d_time(s, t, kind, max_dist, 2, 12, repeats)
                peer_ms[kind] = ms
                it = settled_below(errs, THRESHOLD_DEG)
                total = None if it is None else 1e3 * o3d_time_to(s, t, kind, max_dist, it, repeats)
                final = rotation_error_deg(peer_T[kind], T)
                rows.append((f"Open3D {kind}", it, final, ms, None, total, None))
        plain = PointCloudTarget(target.points, target.normals, *target.curvature_data(), cache_neighbours=False)
        runs = (("gauss-newton", "point-to-plane", 12, target), ("nocache", "point-to-plane", 12, plain),
                ("sdm", "point-to-plane", 12, target), ("sdm-wolfe", "point-to-plane", 12, target),
                ("newton", "point-to-plane", 12, target),
                ("icp", "point-to-point", n_slow, target), ("gradient", "point-to-point", n_slow // 2, target))
        for method, kind, n_it, tgt in runs:
            label = {"gauss-newton": "ours Gauss-Newton (p2plane)", "nocache": "ours G-N, no NN cache",
                     "sdm": "ours SDM (clamped, lecture)", "sdm-wolfe": "ours SDM + Wolfe on F",
                     "newton": "ours Newton (exact Hessian)",
                     "icp": "ours ICP (p2point)", "gradient": "ours gradient + Wolfe"}[method]
            kw = {"line_search": "wolfe"} if method == "sdm-wolfe" else {}
            method = {"nocache": "gauss-newton", "sdm-wolfe": "sdm"}.get(method, method)
            errs, T_ours = ours_errors(src, tgt, T, method, max_dist, n_it, reference, **kw)
            same = rotation_error_deg(T_ours, peer_T[kind]) if kind in peer_T and method in ("gauss-newton", "icp") and not kw else None
            ms = 1e3 * ours_time(src, tgt, method, max_dist, 2, 12 if method != "gradient" else 7, repeats, **kw)
            ratio = ms / peer_ms[kind] if kind in peer_ms else None
            it = settled_below(errs, THRESHOLD_DEG)
            total = None if it is None else 1e3 * ours_time_to(src, tgt, method, max_dist, it, repeats, **kw)
            rows.append((label, it, rotation_error_deg(T_ours, T), ms, ratio, total, same))
        for label, it, err, ms, ratio, total, same in rows:
            its = "-" if it is None else str(it)
            rs = "" if ratio is None else f"{ratio:.2f}x"
            ts = "-" if total is None else f"{total:.1f}"
            ss = "" if same is None else f"{same:.1e}"
            print(f"{label:28s} {its:>13s} {err:16.2e} {ms:9.2f} {rs:>12s} {ts:>14s} {ss:>16s}")
        if o3d is None:
            print("(Open3D peer missing: no ratios)")


if __name__ == "__main__":
    main()
