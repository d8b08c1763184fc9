"""The fair comparison of lecture §3 with a verdict (issue 9, item 6). Run:

    python benchmarks/policy_gradient_comparison.py [--quick] [--tasks well ill cartpole swingup throw]
                                                    [--methods ...] [--seeds N] [--jobs 2]

Finite differences (central, I Gaussian directions), vanilla GPOMDP, the natural gradient (NPG,
sampled Fisher) and episodic Natural Actor-Critic (eNAC), with basic random search (Mania et al.
2018, V1) as the sanity baseline, on the same policy, baseline, batch, budget and evaluation per task
(course.policy_gradient.comparison says exactly what is shared). For every task and method the step
size (and FD's perturbation size, random search's exploration) is chosen from the grid below by
``comparison.tune`` on the tuning seeds 100 and 101; the table reports seeds 0-9 (disjoint). The grids
below are starting points (three values, the same resolution for vanilla, NPG and eNAC; 2 × 2 with the
perturbation size for FD and random search) centred by hand from earlier runs on tuning seeds only;
``--extend N`` (default 2) widens a grid whose best value lies on its edge by up to N values per side
(a coordinate search from the best, ``comparison.tune``), and a value still at an edge is printed as a
WARNING.

``--reuse`` takes the reported runs already in the ``--out`` file whose task protocol, method,
hyper-parameters and seed match instead of running them again (runs are deterministic in them), and
re-runs one reused run per method to check that it is reproduced exactly (it stops if not).

``--out FILE`` writes every run (curves, budget to reach, tuned hyper-parameters, grids, seeds, the
command) to FILE; notebook 08 §7 reads course/data/policy_gradient_comparison.json and quotes
``comparison.verdict`` of it, the function whose output this script prints as VERDICT.

Prints, per task, the table (seeds that reached the target; budget to reach it, median [IQR]; final
score, median [IQR]; the hyper-parameters tuning chose), the tuning grid's scores, and at the end the
verdict numbers the notebooks quote and the chosen hyper-parameters as a ``TUNED = {...}`` line.
"""

from __future__ import annotations

import argparse
import fcntl
import json
import pathlib
import subprocess
import sys
import time

import numpy as np

from course.policy_gradient import comparison as C
from course.policy_gradient import lqr

TUNING_SEEDS = (100, 101)
SEEDS = tuple(range(10))


def _grid(steps, key="alpha", **fixed):
    return {key: list(steps), **{k: list(v) for k, v in fixed.items()}}


# task key -> (task factory, starting grids per method): three step sizes (2 × 2 with the perturbation
# size for FD and random search), centred from earlier runs on the tuning seeds and widened by --extend.
TASKS = {
    "well": (lambda q: C.lqr_task(lqr.default_lqr(), n_iterations=60 if q else 150, eval_every=1),
             {"finite differences": _grid([3e-3, 1e-2], scale=[0.1, 0.3]),
              "vanilla": _grid([0.02, 0.03, 0.05]),
              "NPG": _grid([0.01, 0.02, 0.04], key="epsilon"),
              "eNAC": _grid([0.01, 0.02, 0.04], key="epsilon"),
              "random search": _grid([0.1, 0.3], exploration=[0.1, 0.3])}),
    "ill": (lambda q: C.lqr_task(lqr.ill_conditioned_lqr(), n_iterations=100 if q else 250, eval_every=5),
            {"finite differences": _grid([1e-5, 3e-5], scale=[0.005, 0.05]),
             "vanilla": _grid([5e-5, 1e-4, 2e-4]),
             "NPG": _grid([0.01, 0.02, 0.04], key="epsilon"),
             "eNAC": _grid([0.01, 0.02, 0.04], key="epsilon"),
             "random search": _grid([1e-2, 3e-2], exploration=[0.05, 0.2])}),
    "cartpole": (lambda q: C.cartpole_task(max_env_steps=8_000 if q else 15_000),
                 {"finite differences": _grid([3e-3, 1e-2], scale=[0.3, 1.0]),
                  "vanilla": _grid([1.0, 3.0, 10.0]),
                  "NPG": _grid([0.03, 0.1, 0.3], key="epsilon"),
                  "eNAC": _grid([0.03, 0.1, 0.3], key="epsilon"),
                  "random search": _grid([0.1, 0.3], exploration=[0.3, 1.0])}),
    "swingup": (lambda q: C.swing_up_task(n_iterations=10 if q else 20),
                {"finite differences": _grid([3e-3, 3e-2], scale=[0.3, 1.0]),
                 "vanilla": _grid([1e-2, 3e-2, 1e-1]),
                 "NPG": _grid([1.0, 3.0, 10.0], key="epsilon"),
                 "eNAC": _grid([1.0, 3.0, 10.0], key="epsilon"),
                 "random search": _grid([0.3, 1.0], exploration=[0.3, 1.0])}),
    "throw": (lambda q: C.throw_task(n_iterations=10 if q else 30, eval_every=2),
              {"finite differences": _grid([3e-3, 3e-2], scale=[0.05, 0.2]),
               "vanilla": _grid([0.01, 0.03, 0.1]),
               "NPG": _grid([0.1, 0.3, 1.0], key="epsilon"),
               "eNAC": _grid([0.1, 0.3, 1.0], key="epsilon"),
               "random search": _grid([0.1, 0.3], exploration=[0.05, 0.2])}),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller budgets, 3 seeds (a smoke run, not the reported table)")
    ap.add_argument("--tasks", nargs="*", default=list(TASKS), choices=list(TASKS))
    ap.add_argument("--methods", nargs="*", default=list(C.METHODS), choices=list(C.METHODS))
    ap.add_argument("--seeds", type=int, default=None,
                    help=f"report seeds 0 … N-1 (default {len(SEEDS)}, 3 with --quick); tuning always uses {TUNING_SEEDS}")
    ap.add_argument("--jobs", type=int, default=2, help="forked worker processes (results do not depend on it)")
    ap.add_argument("--extend", type=int, default=2, help="widen a grid whose best is at its edge by up to N values per side")
    ap.add_argument("--reuse", action="store_true", help="take matching reported runs from the --out file (one per method is re-run and checked)")
    ap.add_argument("--out", type=pathlib.Path, default=None,
                    help="write every run to this JSON file (tasks already in it are kept unless re-run), "
                         "e.g. course/data/policy_gradient_comparison.json, which notebook 08 reads")
    args = ap.parse_args()
    n_seeds = args.seeds if args.seeds is not None else (3 if args.quick else len(SEEDS))
    if not n_seeds >= 1:
        ap.error(f"--seeds must be ≥ 1, got {n_seeds}")
    if not args.extend >= 0:
        ap.error(f"--extend must be ≥ 0, got {args.extend}")
    if args.reuse and args.out is None:
        ap.error("--reuse takes the runs of the --out file: give --out")
    seeds = tuple(range(n_seeds))
    t_all = time.perf_counter()
    results, tasks, facts = {}, {}, {}
    for key in args.tasks:
        make, grids = TASKS[key]
        task = make(args.quick)
        t0 = time.perf_counter()
        known = Stored(args.out, key, task) if args.reuse else None
        res = C.compare(task, seeds, grids=grids, tuning_seeds=TUNING_SEEDS, methods=args.methods, n_jobs=args.jobs,
                        extend=args.extend, known=known)
        if known is not None:
            known.check()
        tasks[key], results[key] = task, res
        facts[key] = extras(key, task)
        print("\n" + C.verdict_table({key: C.results_to_json(task, res, {"seeds": list(seeds)})}, C.verdict({key: res}), hyper=True), flush=True)
        for name, r in res.items():
            tried = C.searched_grid([h for h, _ in r.tuning])
            edge = C.tuned_at_edge(tried, r.hyper)
            if edge:
                print(f"  WARNING {name}: tuned {edge} at the edge of the values tried {tried}", flush=True)
        print(f"  tuning (seeds {TUNING_SEEDS}; median budget to reach, median final):")
        for name, r in res.items():
            print(f"    {name:<19} " + "; ".join(f"{h}: {'∞' if not np.isfinite(s[0]) else f'{task.to_units(s[0]):.4g}'}, {-s[1]:.3g}"
                                                  for h, s in r.tuning))
        print(f"  wall time {time.perf_counter() - t0:.0f} s (median per reported run: "
              + ", ".join(f"{n} {np.median([run.wall_time for run in r.runs]):.1f}s" for n, r in res.items()) + ")", flush=True)
        if args.out is not None:
            protocol = {"command": "python " + " ".join(sys.argv), "quick": args.quick, "seeds": list(seeds),
                        "tuning_seeds": list(TUNING_SEEDS), "grids": {m: grids[m] for m in res}, "extend": args.extend,
                        "reused": {m: [r.seed for r in rs] for m, rs in (known.served if known else {}).items()},
                        "commit": subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip(),
                        "wall_time": time.perf_counter() - t0}
            _write(args.out, key, {**C.results_to_json(task, res, protocol), "facts": facts[key]})
    verdict(tasks, results, seeds, facts)
    print("\nTUNED = {" + ", ".join(f"{tasks[k].name!r}: {{" + ", ".join(f"{m!r}: {r.hyper}" for m, r in res.items()) + "}"
                                    for k, res in results.items()) + "}")
    print(f"\ntotal benchmark time {time.perf_counter() - t_all:.0f} s")


def _write(path: pathlib.Path, key: str, entry: dict) -> None:
    """Add (or replace) one task's methods in the results file, under a lock (several benchmark processes may
    write different tasks into the same file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        data = json.loads(path.read_text()) if path.exists() else {}
        if key in data:  # a re-run of some methods replaces those methods only
            entry = {**entry, "methods": {**data[key]["methods"], **entry["methods"]}}
        data[key] = entry
        path.write_text(json.dumps(dict(sorted(data.items())), indent=None, separators=(",", ":")) + "\n")


class Stored:
    """``known`` for ``comparison.compare``: the reported runs of task ``key`` already in the results file,
    if it holds the task with the same protocol (name, target, budget, batch); :meth:`check` re-runs the
    first reused run of every method and stops if it is not reproduced exactly."""

    def __init__(self, path: pathlib.Path, key: str, task: C.ComparisonTask):
        self.task, self.runs, self.served = task, {}, {}
        entry = json.loads(path.read_text()).get(key) if path.exists() else None
        if entry is not None and (entry["name"], entry["target"], entry["batch"], entry["budget"]) == (
                task.name, task.target, task.batch, task.to_units(C._budget(task)).item()):
            for m, r in C.results_from_json(entry).items():
                for run in r.runs:
                    self.runs[m, _key(r.hyper), run.seed] = run

    def __call__(self, job):
        _, method, hyper, seed = job
        run = self.runs.get((method, _key(hyper), seed))
        if run is not None:
            self.served.setdefault(method, []).append(run)
        return run

    def check(self) -> None:
        for method, runs in self.served.items():
            first = runs[0]
            again = C.run_method(self.task, method, first.hyper, first.seed)
            if not (np.array_equal(again.scores, first.scores) and np.array_equal(again.env_steps, first.env_steps)):
                sys.exit(f"the stored {method} run (seed {first.seed}, {first.hyper}) is not reproduced by this code: run without --reuse")
            print(f"  reused {len(runs)} stored {method} runs; seed {first.seed} re-run: identical", flush=True)


def _key(hyper: dict) -> tuple:
    return tuple(sorted((k, float(v)) for k, v in hyper.items()))


LQRS = {"well": lqr.default_lqr, "ill": lqr.ill_conditioned_lqr}


def extras(key: str, task: C.ComparisonTask) -> dict:
    """Task facts the verdict quotes beside the runs: the LQRs' condition numbers
    (``comparison.lqr_conditioning``); on CartPole the fraction of 100 random gains θ ~ N(0, I) that
    already score ≥ 475 (how easy the task is for a linear policy)."""
    if key in LQRS:
        return {"conditioning": C.lqr_conditioning(LQRS[key]())}
    if key == "cartpole":
        guesses = np.random.default_rng(7).standard_normal((100, task.policy.n_params))
        return {"guess_rate": float(np.mean([task.evaluate(th) >= task.target for th in guesses])), "n_guesses": 100}
    return {}


def verdict(tasks: dict, results: dict, seeds, facts: dict) -> None:
    """Prints ``comparison.verdict(results)`` — the function notebook 08 calls on the results file."""
    v = C.verdict(results)
    entries = {k: C.results_to_json(tasks[k], results[k], {"seeds": list(seeds)}) for k in results}
    print("\nTABLE (comparison.verdict_table, as notebook 08 prints it)\n" + C.verdict_table(entries, v))
    print("\nVERDICT (comparison.verdict; the numbers notebook 08 quotes; seeds " + f"{list(seeds)}, tuning seeds {list(TUNING_SEEDS)})")
    for key, entry in v.items():
        task = tasks[key]
        print(f"  {task.name} ({task.score_name} ≥ {task.target:g}; budget in {task.unit}); best: {entry['best']}")
        if "conditioning" in facts.get(key, {}):
            c = facts[key]["conditioning"]
            print(f"    κ(-∇²J) {c['theta0']['kappa_H']:.3g} at θ0, {c['theta_star']['kappa_H']:.3g} at θ*; κ(F) at θ* "
                  f"{c['theta_star']['kappa_F']:.3g}; κ(F⁻¹(-∇²J)) {c['theta0']['kappa_FinvH']:.3g} at θ0, {c['theta_star']['kappa_FinvH']:.3g} at θ*")
        if "guess_rate" in facts.get(key, {}):
            print(f"    pure guessing: {facts[key]['guess_rate']:.0%} of {facts[key]['n_guesses']} random θ ~ N(0, I) already score ≥ {task.target:g}")
        for m, d in entry["methods"].items():
            r, f = d["reach_q"], d["final_q"]
            print(f"    {m:<19} reached {d['reached']}/{d['seeds']}; to reach {r[1]:.4g} [{r[0]:.4g}, {r[2]:.4g}] {task.unit}; "
                  f"final {f[1]:.3g} [{f[0]:.3g}, {f[2]:.3g}]")
        for pair, d in entry["speedup"].items():
            slow, fast = pair.split("/")
            if not np.isfinite(d["ratio"]):  # the natural gradient's median seed did not reach the target
                continue
            print(f"    {fast} needs {'≥ ' if d['lower_bound'] else ''}{d['ratio']:.3g}× fewer {task.unit} than {slow} (median budgets to reach)")


if __name__ == "__main__":
    main()
