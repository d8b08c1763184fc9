"""Where SDM pays off: convergence from far starts (Lecture §2.4; Pottmann et al. 2006, §7).

The clamped SDM matrix is the Gauss–Newton matrix plus a positive semi-definite term with the same
right-hand side (H_sdm = H_gn + P, P ⪰ 0), so at every iterate the SDM step is no longer than the
Gauss–Newton step in the Gauss–Newton norm (tests/registration/test_sdm_model.py). From moderate starts
on zero-residual problems that shortening costs iterations. The curvature terms describe the squared
distance far from the surface better than the tangent planes do (F_d → F_∞ as d grows), which can
matter when the start is far. This script measures both: for each initial rotation angle, ``--seeds``
random axes (and a translation of 0.1), the number of starts from which each method reaches a rotation
error below 1e-3 degree within ``--budget`` iterations, and the median number of iterations of those
(each method's median is over its own successful starts), with the 95 % Wilson interval of the
share of starts that converge (``scipy.stats.binomtest(k, n).proportion_ci(method="wilson")``: with
20 starts a share is known to about ±0.2, so compare methods on the paired counts); then, on the same
starts, how many only SDM and how many only Gauss–Newton (full step) brings home. ICP (point-to-point)
is the baseline; it converges linearly (rate near 0.96 on the ellipsoid: about 280 iterations from 20
degrees), so it gets its own budget (``--icp-budget``, default 300 iterations; its runs take most of
the running time).

Targets are analytic surfaces with exact foot points, normals and curvatures (400 sample points of
the surface as the source), so a failure is the method's, not the sampling's. "+ Wolfe" adds the
strong-Wolfe line search on the true objective (``line_search="wolfe"``). Run:

    python benchmarks/registration_basin.py [--seeds 20] [--angles 20 45 70 90 120]
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from scipy.stats import binomtest

from course.registration import Ellipsoid, HeightField, register
from course.registration.convergence import settled_below
from course.registration.newton import UnobservableMotionWarning
from course.registration.problems import misaligned

METHODS = {
    "ICP": dict(method="icp"),
    "Gauss-Newton": dict(method="gauss-newton"),
    "G-N + Wolfe": dict(method="gauss-newton", line_search="wolfe"),
    "SDM": dict(method="sdm"),
    "SDM + Wolfe": dict(method="sdm", line_search="wolfe"),
    "Newton": dict(method="newton"),
}
THRESHOLD_DEG = 1e-3


def iterations_to_threshold(src, surface, T, budget, **kw) -> int | None:
    """The iteration from which the rotation error stays below 1e-3 degree, or None within the budget."""
    r = register(src, surface, max_iterations=budget, tolerance=1e-12, true_transformation=T, **kw)
    return settled_below(r.history.rotation_error_deg, THRESHOLD_DEG)


def cell(successes: list[int], n: int) -> str:
    """'k/n [lo, hi] (median iterations)': the 95 % Wilson interval of the share k/n."""
    ci = binomtest(len(successes), n).proportion_ci(confidence_level=0.95, method="wilson")
    med = f"({np.median(successes):g})" if successes else "(-)"
    return f"{len(successes):>2d}/{n} [{ci.low:.2f}, {ci.high:.2f}] {med:>5s}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--angles", type=float, nargs="+", default=[20.0, 45.0, 70.0, 90.0, 120.0])
    ap.add_argument("--budget", type=int, default=50)
    ap.add_argument("--icp-budget", type=int, default=300)
    args = ap.parse_args()
    surfaces = (("ellipsoid (1, 0.7, 0.45)", Ellipsoid((1.0, 0.7, 0.45))), ("height field", HeightField()))
    print(f"# converged: rotation error < {THRESHOLD_DEG:g} deg within {args.budget} iterations "
          f"(ICP: {args.icp_budget}); "
          f"{args.seeds} random axes per angle; cell = converged/{args.seeds} [95% Wilson interval of the share] "
          "(median iterations)")
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnobservableMotionWarning)  # not expected on these surfaces
        for label, S in surfaces:
            y = S.sample(400, np.random.default_rng(0))
            print(f"\n## {label}")
            print(f"{'start':>7s} " + " ".join(f"{m:>23s}" for m in METHODS))
            paired = []
            for angle in args.angles:
                counts = {m: [] for m in METHODS}
                for seed in range(args.seeds):
                    p = misaligned(points=y, angle_deg=angle, shift=0.1, seed=100 + seed)
                    for m, kw in METHODS.items():
                        budget = args.icp_budget if kw["method"] == "icp" else args.budget
                        counts[m].append(iterations_to_threshold(p.source, S, p.transformation, budget, **kw))
                cells = [cell([k for k in counts[m] if k is not None], args.seeds) for m in METHODS]
                print(f"{angle:6.0f}° " + " ".join(f"{c:>23s}" for c in cells))
                pairs = list(zip(counts["SDM"], counts["Gauss-Newton"]))
                paired.append((angle, sum(a is not None and b is None for a, b in pairs),
                               sum(a is None and b is not None for a, b in pairs)))
            print("paired, same starts: " + "; ".join(f"{a:.0f}° SDM only {s}, Gauss-Newton only {g}" for a, s, g in paired))
    print(f"\n# {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
