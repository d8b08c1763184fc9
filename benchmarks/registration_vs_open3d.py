"""Registration benchmark: ours (course.registration) against Open3D's registration_icp.

Four cloud pairs, each a known rigid motion of 10 degrees (plus a small translation) away:

* bunny: a 200x200 depth scan of the Stanford bunny (about 7k points) against 800k area-uniform
  samples of the bunny mesh with interpolated normals (and curvatures for SDM);
* heightfield: a 180x180 depth scan of a smooth height field (32,400 points) against 200k samples
  of the same surface with exact normals and curvatures;
* bunny scan-to-scan: two 200x200 depth scans of the bunny from cameras 40 degrees apart (partial
  overlap, about 7k points each), the target scan with normals and curvatures estimated from its
  points (PCA normals oriented to its camera, local quadrics);
* small scan-to-scan: the same with 150x150 scans (about 4k points each): a small problem, where the
  fixed cost of each iteration and of building the target weigh most.

Sampling differs between two scans, so no method reaches the true pose to 1e-3 degree there: for the
scan-to-scan pairs "iters<1e-3deg" counts the iterations to within 1e-3 degree of the method's own
limit (its pose after five times the iteration budget); "final err" is always against the truth.
"iters<1e-3deg" is the iteration from which the error stays below 1e-3 degree ("-" if it does not
within the budget).

Ours: Gauss–Newton, SDM as the lecture defines it (clamped α, full step), SDM with a strong-Wolfe line
search on the true objective (line_search="wolfe"), exact Newton, ICP, the gradient method with a
Wolfe search. Columns:

* ms/iter: wall time per iteration, marginal, (T(12) − T(2))/10 of whole calls, best of a few
  repeats (KD-tree construction and setup excluded for both libraries), and its ratio to Open3D's
  for the same kind of step (point-to-plane for Gauss–Newton, SDM, Newton; point-to-point for ICP and
  the gradient method);
* whole call: the wall time of building the target and running N iterations, N being the iterations
  Open3D's step of that kind needs to reach the threshold (or its budget; for the gradient method, with
  half the point-to-point budget, its own iterations and no ratio), and its ratio to Open3D's
  registration_icp of N iterations (which builds its KD-tree inside the call; ours builds the
  PointCloudTarget: KD-tree plus the validation of the points and the given normals), with the final
  error of that call;
* vs Open3D (deg): the rotation between our pose and Open3D's after the same number of iterations of
  the same kind of step: the same fixed point (~1e-14 deg) where both converge to it. The paths to it
  can differ by an iteration (Open3D applies point-to-plane steps as small-angle Euler rotations, we
  apply the exponential map).

Every ratio is taken against Open3D's calls timed in turns with that row's (round by round: ours,
then Open3D's of the same kind; best of each), so that both see the same load on a shared machine;
the Open3D rows print Open3D's times from rounds of its own, before ours.

Between iterations our PointCloudTarget keeps each point's nearest target candidates and a radius
that certifies them (PointCloudTarget.nearest); the row "no NN cache" turns that off. Open3D is
optional: without it the peer columns are empty.
Run:  python benchmarks/registration_vs_open3d.py [--quick] [--pairs NAME ...] [--repeats N]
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
MARGINAL = (2, 12)  # iterations of the two calls whose difference gives the time per iteration


def scan_to_scan_pair(V, F, resolution, rng):
    A, B = scan_pair((V, F), angle_deg=40.0, resolution=resolution)
    nB = estimate_normals(B.points, k=16, viewpoint=B.camera.position)
    cB = estimate_curvatures(B.points, nB, k=20)
    return misaligned(points=A.points, angle_deg=10.0, shift=0.005, seed=rng), \
        PointCloudTarget(B.points, nB, cB.curvatures, cB.directions)


PAIRS = ("bunny", "heightfield", "bunny scan-to-scan", "small scan-to-scan")


def make_pairs(quick: bool, rng: np.random.Generator, names=PAIRS):
    """(name, source, target, truth, max distance, what "iters<1e-3deg" counts against) for the named pairs
    (each pair draws from its own stream of ``rng``, so a subset gives the same pairs)."""
    streams = dict(zip(PAIRS, rng.spawn(len(PAIRS))))
    V, F = load_bunny()
    out = []
    for name in names:
        g = streams[name]
        if name == "bunny":
            scan, _ = scan_pair((V, F), angle_deg=40.0, resolution=200)
            target = mesh_sample_target(V, F, 200_000 if quick else 800_000, g)
            p, max_dist, ref = misaligned(points=scan.points, angle_deg=10.0, shift=0.005, seed=g), 0.02, "truth"
        elif name == "heightfield":
            S = HeightField()
            hscan = depth_scan(S, look_at_camera([0.0, 0.0, 5.0], [0.0, 0.0, 0.0], width=180, height=180, fov_deg=30.0))
            dense = S.sample(200_000, g)
            fp = S.closest_point(dense)
            target = PointCloudTarget(dense, fp.normal, fp.curvatures, fp.directions)
            p, max_dist, ref = misaligned(points=hscan.points, angle_deg=10.0, shift=0.05, seed=g), 0.5, "truth"
        else:
            p, target = scan_to_scan_pair(V, F, 150 if quick or name.startswith("small") else 200, g)
            max_dist, ref = 0.01, "limit"
        out.append((name, p.source, target, p.transformation, max_dist, ref))
    return out


def best_times(fns, repeats: int) -> list[float]:
    """The best wall time of each function over ``repeats`` rounds, each round calling them in turn (so
    that a shared machine's changing load weighs on all of them alike), in the reverse order every
    other round (the call timed first in a round was measured up to 20 % slower)."""
    best = [np.inf] * len(fns)
    for r in range(repeats):
        order = list(enumerate(fns))
        for i, fn in order[::-1] if r % 2 else order:
            t0 = time.perf_counter()
            fn()
            best[i] = min(best[i], time.perf_counter() - t0)
    return best


def fresh(target: PointCloudTarget, cache: bool = True) -> PointCloudTarget:
    """A new PointCloudTarget from the same data (its KD-tree built again), as a user would make it."""
    return PointCloudTarget(target.points, target.normals, *target.curvature_data(), cache_neighbours=cache)


# ---- ours -----------------------------------------------------------------------------------------

def ours_errors(src, target, T, max_dist, n_iter, reference, **kw):
    """Rotation error after each of n_iter iterations against the truth T, or against the method's own
    limit (its pose after 5 n_iter iterations); and the pose after n_iter iterations."""
    ref = T
    if reference == "limit":
        ref = register(src, target, max_iterations=5 * n_iter, tolerance=0.0, max_distance=max_dist, **kw).transformation
    r = register(src, target, max_iterations=n_iter, tolerance=0.0, max_distance=max_dist, true_transformation=ref, **kw)
    return np.asarray(r.history.rotation_error_deg), r.history.transformation


def ours_whole(src, target, max_dist, n, cache=True, **kw):
    """Build the target (KD-tree; normals and curvatures are given) and run n iterations: the pose."""
    return register(src, fresh(target, cache), max_iterations=n, tolerance=0.0, max_distance=max_dist, **kw).transformation


def ours_calls(src, target, max_dist, **kw):
    """Calls of MARGINAL[0] and MARGINAL[1] iterations on a built target (for the time per iteration)."""
    return [lambda n=n: register(src, target, max_iterations=n, tolerance=0.0, max_distance=max_dist, **kw)
            for n in MARGINAL]


def per_iteration(t1: float, t2: float) -> float:
    """The marginal time per iteration from the times of calls of MARGINAL[0] and MARGINAL[1] iterations."""
    return (t2 - t1) / (MARGINAL[1] - MARGINAL[0])


# ---- Open3D ---------------------------------------------------------------------------------------

def o3d_clouds(src, target):
    s = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(src))
    t = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(target.points))
    t.normals = o3d.utility.Vector3dVector(target.normals)
    return s, t


def o3d_estimation(kind):
    return REG.TransformationEstimationPointToPoint() if kind == "point-to-point" else REG.TransformationEstimationPointToPlane()


def o3d_call(s, t, kind, max_dist, n):
    crit = REG.ICPConvergenceCriteria(relative_fitness=-1.0, relative_rmse=-1.0, max_iteration=n)
    return np.asarray(REG.registration_icp(s, t, max_dist, np.eye(4), o3d_estimation(kind), crit).transformation)


def o3d_errors(s, t, T, kind, max_dist, n_iter, reference):
    """Error after each of n_iter Open3D iterations (one-iteration calls chained through ``init``)
    against the truth T or Open3D's own limit (its pose after 5 n_iter iterations); and the poses."""
    n_run = 5 * n_iter if reference == "limit" else n_iter
    poses = [np.eye(4)]
    crit = REG.ICPConvergenceCriteria(relative_fitness=-1.0, relative_rmse=-1.0, max_iteration=1)
    for _ in range(n_run):
        poses.append(np.asarray(REG.registration_icp(s, t, max_dist, poses[-1], o3d_estimation(kind), crit).transformation))
        if len(poses) > 3 and np.array_equal(poses[-1], poses[-2]):  # converged to a fixed point
            poses.extend([poses[-1]] * (n_run - len(poses) + 1))
            break
    ref = T if reference == "truth" else poses[-1]
    return np.asarray([rotation_error_deg(P, ref) for P in poses[: n_iter + 1]]), poses[: n_iter + 1]


def o3d_calls(s, t, kind, max_dist, n_whole):
    """Calls of MARGINAL[0], MARGINAL[1] and n_whole iterations."""
    return [lambda n=n: o3d_call(s, t, kind, max_dist, n) for n in (*MARGINAL, n_whole)]


# ---- the table --------------------------------------------------------------------------------------

OURS = (  # label, kind of step, options, iteration budget ("fast", "slow", "half"), NN cache
    ("ours Gauss-Newton (p2plane)", "point-to-plane", dict(method="gauss-newton"), "fast", True),
    ("ours G-N, no NN cache", "point-to-plane", dict(method="gauss-newton"), "fast", False),
    ("ours SDM (clamped, lecture)", "point-to-plane", dict(method="sdm"), "fast", True),
    ("ours SDM + Wolfe on F", "point-to-plane", dict(method="sdm", line_search="wolfe"), "fast", True),
    ("ours Newton (exact Hessian)", "point-to-plane", dict(method="newton"), "fast", True),
    ("ours ICP (p2point)", "point-to-point", dict(method="icp"), "slow", True),
    ("ours gradient + Wolfe", "point-to-point", dict(method="gradient"), "half", True),
)
SAME_STEP = {"gauss-newton": "point-to-plane", "icp": "point-to-point"}  # ours = Open3D's step, same pose


def fmt(v, spec, empty=""):
    return empty if v is None else format(v, spec)


def print_row(label, it, err, ms, ratio, n_whole, whole, wratio, werr, same):
    print(f"{label:28s} {fmt(it, 'd', '-'):>13s} {err:10.2e} {ms:8.2f} {fmt(ratio, '.2f') + ('x' if ratio else ''):>8s} "
          f"{n_whole:3d} {whole:9.1f} {fmt(wratio, '.2f') + ('x' if wratio else ''):>8s} {werr:10.2e} "
          f"{fmt(same, '.1e'):>10s}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smaller bunny target, fewer iterations and repeats")
    ap.add_argument("--pairs", nargs="+", choices=PAIRS, default=list(PAIRS), metavar="PAIR",
                    help=f"which pairs (default all: {', '.join(repr(p) for p in PAIRS)})")
    ap.add_argument("--repeats", type=int, default=None, help="rounds of every timing (default 3, --quick 2)")
    args = ap.parse_args()
    rng = np.random.default_rng(2024)
    repeats = args.repeats or (2 if args.quick else 3)
    budget = {"fast": 12, "slow": 40 if args.quick else 60}
    budget["half"] = budget["slow"] // 2
    print(f"# threshold {THRESHOLD_DEG:g} degree from a 10 degree start; times are the best of {repeats}; "
          f"ms/iter marginal over iterations {MARGINAL[0]}..{MARGINAL[1]}")
    print(f"# Open3D {o3d.__version__}" if o3d is not None else
          f"# Open3D peer missing ({type(O3D_ERROR).__name__}: {O3D_ERROR}); printing ours only")
    t0 = time.perf_counter()
    pairs = make_pairs(args.quick, rng, args.pairs)
    print(f"# building the pairs (scans, samples, normals, curvatures): {time.perf_counter() - t0:.1f} s")
    for name, src, target, T, max_dist, reference in pairs:
        what = "within 1e-3 deg of its own limit" if reference == "limit" else "within 1e-3 deg of the truth"
        print(f"\n## {name}: {len(src)} source points, {len(target)} target points, max distance {max_dist:g}; "
              f"iterations to {what}")
        print(f"{'method':28s} {'iters<1e-3deg':>13s} {'final err':>10s} {'ms/iter':>8s} {'/Open3D':>8s} "
              f"{'N':>3s} {'whole ms':>9s} {'/Open3D':>8s} {'err (deg)':>10s} {'vs Open3D':>10s}")
        peer: dict[str, dict] = {}
        if o3d is not None:
            s, t = o3d_clouds(src, target)
            for kind, n_it in (("point-to-plane", budget["fast"]), ("point-to-point", budget["slow"])):
                errs, poses = o3d_errors(s, t, T, kind, max_dist, n_it, reference)
                it = settled_below(errs, THRESHOLD_DEG)
                n_whole = n_it if it is None else max(it, 1)
                calls = o3d_calls(s, t, kind, max_dist, n_whole)
                t1, t2, whole = best_times(calls, repeats)
                final = o3d_call(s, t, kind, max_dist, n_whole)
                peer[kind] = dict(calls=calls, poses=poses, n=n_whole)
                print_row(f"Open3D {kind}", it, rotation_error_deg(poses[-1], T), 1e3 * per_iteration(t1, t2), None,
                          n_whole, 1e3 * whole, None, rotation_error_deg(final, T), None)
        for label, kind, kw, size, cache in OURS:
            n_it = budget[size]
            tgt = target if cache else fresh(target, cache=False)
            errs, poses = ours_errors(src, tgt, T, max_dist, n_it, reference, **kw)
            it = settled_below(errs, THRESHOLD_DEG)
            p = peer.get(kind)
            same_n = p is not None and size != "half"  # whole calls of Open3D's iteration count
            n_whole = p["n"] if same_n else (n_it if it is None else max(it, 1))
            ours = [*ours_calls(src, tgt, max_dist, **kw), lambda: ours_whole(src, target, max_dist, n_whole, cache, **kw)]
            times = best_times(ours + (p["calls"] if p else []), repeats)  # in turns with Open3D's calls
            ms = 1e3 * per_iteration(*times[:2])
            whole, final = times[2], ours_whole(src, target, max_dist, n_whole, cache, **kw)
            ratio = ms / (1e3 * per_iteration(*times[3:5])) if p else None
            same = None
            if p and SAME_STEP.get(kw["method"]) == kind and len(kw) == 1:
                same = rotation_error_deg(poses[-1], p["poses"][-1])
            print_row(label, it, rotation_error_deg(poses[-1], T), ms, ratio, n_whole,
                      1e3 * whole, whole / times[5] if same_n else None, rotation_error_deg(final, T), same)
    print(f"\n# {time.perf_counter() - t0:.0f} s in all")


if __name__ == "__main__":
    main()
