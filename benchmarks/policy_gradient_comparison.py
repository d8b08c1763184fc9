"""The fair comparison of lecture §3 with a verdict (issue 9, item 6). Run:

    python benchmarks/policy_gradient_comparison.py [--quick] [--tasks well ill cartpole swingup throw]
                                                    [--methods ...] [--seeds N] [--jobs 2]

Finite differences (central, I Gaussian directions), vanilla GPOMDP, the natural gradient (NPG,
sampled Fisher) and episodic Natural Actor-Critic (eNAC), with basic random search (Mania et al.
2018, V1) as the sanity baseline, on the same policy, baseline, batch, budget and evaluation per task
(course.policy_gradient.comparison says exactly what is shared). For every task and method the step
size (and FD's perturbation size, random search's exploration) is chosen from the grid below by
``comparison.tune`` on the tuning seeds 100 and 101; the table reports seeds 0-9 (disjoint). The grids
were centred by hand from earlier runs on the tuning seeds only (on the LQR with steps 1.5-2x apart
around the best, the same resolution for vanilla, NPG and eNAC; a factor ~3 elsewhere).

Prints, per task, the table (seeds that reached the target; budget to reach it, median [IQR]; final
score, median [IQR]; the hyper-parameters tuning chose), the tuning grid's scores, and at the end the
verdict numbers the notebooks quote and the chosen hyper-parameters as a ``TUNED = {...}`` line.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from course.policy_gradient import comparison as C
from course.policy_gradient import lqr
from course.policy_gradient.finite_differences import optimal_perturbation_size  # noqa: F401  (documentation)

TUNING_SEEDS = (100, 101)
SEEDS = tuple(range(10))


def _grid(steps, key="alpha", **fixed):
    return {key: list(steps), **{k: list(v) for k, v in fixed.items()}}


# task key -> (task factory, grids per method); step sizes log-spaced by ~3 or √10.
TASKS = {
    "well": (lambda q: C.lqr_task(lqr.default_lqr(), n_iterations=150 if q else 300, eval_every=1),
             {"finite differences": _grid([1e-3, 3e-3, 1e-2], scale=[0.1, 0.3]),
              "vanilla": _grid([0.01, 0.02, 0.03, 0.05, 0.07]),
              "NPG": _grid([0.005, 0.01, 0.02, 0.03, 0.05], key="epsilon"),
              "eNAC": _grid([0.005, 0.01, 0.02, 0.03, 0.05], key="epsilon"),
              "random search": _grid([0.03, 0.1, 0.3], exploration=[0.1, 0.3])}),
    "ill": (lambda q: C.lqr_task(lqr.ill_conditioned_lqr(), n_iterations=250 if q else 500, eval_every=5),
            {"finite differences": _grid([1e-5, 3e-5, 1e-4], scale=[0.005, 0.05]),
             "vanilla": _grid([1e-5, 2e-5, 3e-5, 5e-5, 7e-5]),
             "NPG": _grid([0.005, 0.01, 0.02, 0.03, 0.05], key="epsilon"),
             "eNAC": _grid([0.005, 0.01, 0.02, 0.03, 0.05], key="epsilon"),
             "random search": _grid([1e-2, 3e-2, 1e-1], exploration=[0.05, 0.2])}),
    "cartpole": (lambda q: C.cartpole_task(max_env_steps=15_000 if q else 30_000),
                 {"finite differences": _grid([3e-4, 1e-3, 3e-3], scale=[0.3, 1.0]),
                  "vanilla": _grid([3e-3, 1e-2, 3e-2, 1e-1]),
                  "NPG": _grid([3e-3, 1e-2, 3e-2, 1e-1], key="epsilon"),
                  "eNAC": _grid([3e-3, 1e-2, 3e-2, 1e-1], key="epsilon"),
                  "random search": _grid([0.03, 0.1, 0.3], exploration=[0.1, 0.3])}),
    "swingup": (lambda q: C.swing_up_task(n_iterations=20 if q else 40),
                {"finite differences": _grid([3e-3, 3e-2], scale=[0.3, 1.0]),
                 "vanilla": _grid([1e-2, 3e-2, 1e-1]),
                 "NPG": _grid([1.0, 3.0, 10.0], key="epsilon"),
                 "eNAC": _grid([1.0, 3.0, 10.0], key="epsilon"),
                 "random search": _grid([0.3, 1.0], exploration=[0.3, 1.0])}),
    "throw": (lambda q: C.throw_task(n_iterations=8 if q else 15, eval_every=2 if q else 3),
              {"finite differences": _grid([3e-3, 3e-2], scale=[0.05, 0.2]),
               "vanilla": _grid([0.01, 0.03, 0.1]),
               "NPG": _grid([0.1, 0.3, 1.0], key="epsilon"),
               "eNAC": _grid([0.1, 0.3, 1.0], key="epsilon"),
               "random search": _grid([0.1, 0.3], exploration=[0.05, 0.2])}),
}


def conditioning(task: lqr.LQR) -> dict:
    """Why the natural gradient helps on the LQR: condition numbers at θ₀ = 0 and θ* of the Hessian
    -∇²J (central differences of the closed-form gradient), of the Fisher matrix F, and of F⁻¹(-∇²J)
    (the curvature the natural gradient sees; 1 would be Newton's)."""
    out = {}
    for label, th in (("θ0", np.zeros(task.n_params)), ("θ*", lqr.optimal_theta(task))):
        h = np.column_stack([(lqr.return_gradient(task, th + 1e-6 * e) - lqr.return_gradient(task, th - 1e-6 * e)) / 2e-6
                             for e in np.eye(task.n_params)])
        neg_h = -0.5 * (h + h.T)
        f = lqr.fisher_matrix(task, th, "trajectory")
        ev = np.linalg.eigvalsh(neg_h)
        evn = np.real(np.linalg.eigvals(np.linalg.solve(f, neg_h)))
        out[label] = {"kappa_H": ev.max() / ev.min() if ev.min() > 0 else np.inf, "kappa_F": np.linalg.cond(f),
                      "kappa_FinvH": evn.max() / evn.min() if evn.min() > 0 else np.inf}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller budgets, 3 seeds (a smoke run, not the reported table)")
    ap.add_argument("--tasks", nargs="*", default=list(TASKS), choices=list(TASKS))
    ap.add_argument("--methods", nargs="*", default=list(C.METHODS), choices=list(C.METHODS))
    ap.add_argument("--seeds", type=int, default=None,
                    help=f"report seeds 0 … N-1 (default {len(SEEDS)}, 3 with --quick); tuning always uses {TUNING_SEEDS}")
    ap.add_argument("--jobs", type=int, default=2, help="forked worker processes (results do not depend on it)")
    args = ap.parse_args()
    n_seeds = args.seeds if args.seeds is not None else (3 if args.quick else len(SEEDS))
    if not n_seeds >= 1:
        ap.error(f"--seeds must be ≥ 1, got {n_seeds}")
    seeds = tuple(range(n_seeds))
    t_all = time.perf_counter()
    results, tasks = {}, {}
    for key in args.tasks:
        make, grids = TASKS[key]
        task = make(args.quick)
        t0 = time.perf_counter()
        res = C.compare(task, seeds, grids=grids, tuning_seeds=TUNING_SEEDS, methods=args.methods, n_jobs=args.jobs)
        tasks[key], results[key] = task, res
        print("\n" + C.summary_table(task, res), flush=True)
        print(f"  tuning (seeds {TUNING_SEEDS}; median budget to reach, median final):")
        for name, r in res.items():
            print(f"    {name:<19} " + "; ".join(f"{h}: {'∞' if not np.isfinite(s[0]) else f'{task.to_units(s[0]):.4g}'}, {-s[1]:.3g}"
                                                  for h, s in r.tuning))
        print(f"  wall time {time.perf_counter() - t0:.0f} s (median per reported run: "
              + ", ".join(f"{n} {np.median([run.wall_time for run in r.runs]):.1f}s" for n, r in res.items()) + ")", flush=True)
    verdict(tasks, results, seeds)
    print("\nTUNED = {" + ", ".join(f"{tasks[k].name!r}: {{" + ", ".join(f"{m!r}: {r.hyper}" for m, r in res.items()) + "}"
                                    for k, res in results.items()) + "}")
    print(f"\ntotal benchmark time {time.perf_counter() - t_all:.0f} s")


def verdict(tasks: dict, results: dict, seeds) -> None:
    print("\nVERDICT (numbers for notebooks 07-09; medians over seeds " + f"{list(seeds)}; tuning seeds {list(TUNING_SEEDS)})")
    for key in ("well", "ill"):
        if key not in results:
            continue
        res, task = results[key], tasks[key]
        cond = conditioning(lqr.default_lqr() if key == "well" else lqr.ill_conditioned_lqr())
        print(f"  {task.name}: κ(-∇²J) {cond['θ0']['kappa_H']:.3g} at θ0, {cond['θ*']['kappa_H']:.3g} at θ*; κ(F) "
              f"{cond['θ*']['kappa_F']:.3g}; κ(F⁻¹(-∇²J)) {cond['θ0']['kappa_FinvH']:.3g} at θ0, {cond['θ*']['kappa_FinvH']:.3g} at θ*")
        for fast in ("NPG", "eNAC"):
            for slow in ("vanilla", "finite differences", "random search"):
                if fast in res and slow in res:
                    ratio, bound = C.speedup(res, slow, fast)
                    print(f"    {fast} reaches a 1 % gap to J* (and holds it) in {'≥ ' if bound else ''}{ratio:.3g}× fewer roll-outs than {slow}")
        for m, r in res.items():
            gaps = -r.finals
            print(f"    {m:<19} final gap (J*-J)/|J*|: median {np.median(gaps):.2e}, IQR [{np.percentile(gaps, 25):.2e}, "
                  f"{np.percentile(gaps, 75):.2e}]; reached {int(np.isfinite(r.reached).sum())}/{len(r.runs)}")
    if "cartpole" in results:
        res, task = results["cartpole"], tasks["cartpole"]
        rs = res.get("random search")
        guesses = np.random.default_rng(7).standard_normal((100, task.policy.n_params))
        p_guess = np.mean([task.evaluate(th) >= task.target for th in guesses])
        print(f"  CartPole-v1 (env steps to a greedy 100-episode mean ≥ 475); pure guessing: {p_guess:.0%} of 100 "
              f"random θ ~ N(0, I) already score ≥ 475 on the evaluation episodes:")
        for m, r in res.items():
            q = C.quantiles(r.reached, [25, 50, 75])
            line = (f"    {m:<19} solved {int(np.isfinite(r.reached).sum())}/{len(r.runs)}, median {q[1]:.4g} [IQR {q[0]:.4g}, {q[2]:.4g}], "
                    f"fastest {np.min(r.reached):.4g}")
            if rs is not None and m != "random search":
                ratio, bound = C.speedup(res, "random search", m)
                line += f"; random search / {m}: {'≥ ' if bound else ''}{ratio:.3g}×"
            print(line)
    for key in ("swingup", "throw"):
        if key in results:
            task, res = tasks[key], results[key]
            print(f"  {task.name} ({task.score_name} ≥ {task.target:g} with greedy evaluation):")
            for m, r in res.items():
                print(f"    {m:<19} reached on {int(np.isfinite(r.reached).sum())}/{len(r.runs)} seeds; final {task.score_name} "
                      f"median {np.median(r.finals):.3g}, per seed {np.round(r.finals, 3).tolist()}")


if __name__ == "__main__":
    main()
