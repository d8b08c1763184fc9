"""Reference numbers for Part B (policy gradients, lecture §3). Run:

    python benchmarks/policy_gradient_reference.py [--quick]

Prints (1) on the LQR: each estimator's gradient error against the closed form as the number of
roll-outs grows, and iterations to come within 1% of the optimal return (well- and ill-conditioned);
(2) on CartPole-v1: training environment steps until the greedy policy's 100-episode mean return is
≥ 475 (evaluation episodes not counted), median and spread over 10 seeds, and wall time;
(3) on the pymunk tasks: learning curves. Hyper-parameters are fixed for all seeds (they were
chosen on seeds 100-119, disjoint from the reported seeds 0-9; the pymunk settings were picked on seed 0).
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import course.policy_gradient.envs as course_envs
from course.policy_gradient import finite_differences as fdm
from course.policy_gradient import likelihood_ratio as lr
from course.policy_gradient import lqr
from course.policy_gradient import natural_gradient as ng
from course.policy_gradient import training as T
from course.policy_gradient.policies import LinearGaussianPolicy, LogisticPolicy, SoftmaxPolicy
from course.policy_gradient.rollouts import evaluate_policy, make_sampler, rollout_vector_env

gym.register_envs(course_envs)  # course/Throw-v0, course/PendulumSwingUp-v0
CARTPOLE_SCALE = course_envs.CARTPOLE_STATE_SCALE

# CartPole natural gradient, fixed for every seed (chosen on seeds 100-119, reported on 0-9):
# 2-action policy with one logit difference (LogisticPolicy, K = 5, non-singular Fisher), GPOMDP gradient with the
# state baseline, exact per-step average Fisher ("policy", normalize="step"), per-step KL bound ε, Tikhonov
# damping λ = NPG_DAMPING · mean(diag F) (the lecture's regularised inverse; without it the natural gradient
# amplifies the barely-excited cart-position direction and falls into a ~200-step local optimum), 10 ep/iter.
NPG_EPSILON, NPG_DAMPING, NPG_EPISODES = 0.005, 0.3, 10


def lqr_gradient_errors(task: lqr.LQR, theta: np.ndarray, budgets=(10, 100, 1000, 10000), reps: int = 20) -> None:
    pol = task.policy
    truth = lqr.return_gradient(task, theta)
    nat_truth = np.linalg.solve(lqr.fisher_matrix(task, theta), truth)
    print(f"\n(1a) {task.name}: relative gradient error ‖ĝ - ∇J‖/‖∇J‖ (mean of {reps} repetitions) vs roll-outs per estimate")
    names = ["FD central (I=2K)", "REINFORCE", "REINFORCE+opt.b", "GPOMDP+opt.b", "NPG dir vs F⁻¹∇J"]
    print(f"{'roll-outs':>10} " + " ".join(f"{n:>18}" for n in names))
    for n in budgets:
        errs = {k: [] for k in names}
        for r in range(reps):
            rng = np.random.default_rng(1000 * r + n)
            per = max(n // (2 * 2 * task.n_params), 1)  # FD: 2K perturbations, 2 batches each
            d = fdm.perturbations(task.n_params, rng, scale=0.1)
            g = fdm.finite_difference_gradient(lambda t: lqr.simulate(task, t, per, rng), theta, d, "central").gradient
            errs[names[0]].append(np.linalg.norm(g - truth) / np.linalg.norm(truth))
            traj = lqr.simulate(task, theta, n, rng)
            for name, m, b in [(names[1], "reinforce", "none"), (names[2], "reinforce", "optimal"), (names[3], "gpomdp", "optimal")]:
                g = lr.likelihood_ratio_gradient(pol, theta, traj, m, b).gradient
                errs[name].append(np.linalg.norm(g - truth) / np.linalg.norm(truth))
            dn = ng.natural_gradient(pol, theta, traj, damping=1e-6).direction
            errs[names[4]].append(np.linalg.norm(dn - nat_truth) / np.linalg.norm(nat_truth))
        print(f"{n:>10} " + " ".join(f"{np.mean(errs[k]):>18.3f}" for k in names))


def lqr_iterations(task: lqr.LQR, n_rollouts: int = 100, max_iter: int = 5000, seed: int = 0) -> dict:
    """Iterations (and roll-outs) until (J* - J(θ))/|J*| ≤ 1%, closed-form J of the iterate."""
    pol = task.policy
    jstar = lqr.optimal_return(task)
    gap = lambda th: -(jstar - lqr.expected_return(task, th)) / abs(jstar)

    def run(estimator_factory, rule, iters=max_iter):
        rng = np.random.default_rng(seed)
        est = estimator_factory(rng)
        try:
            h = T.train(est, np.zeros(task.n_params), rule, iters, evaluate=gap, target=-0.01)
        except ValueError:  # an unstable iterate (J = -inf for infinite horizon) counts as failure
            return None, None
        return (h.nit, h) if h.success else (None, h)

    sampler = lambda rng: make_sampler(task, pol, rng, n_rollouts)
    out = {}
    # vanilla REINFORCE (+ optimal baseline): constant step, the best of a grid on seed 100 —
    # fewest iterations to 1% if any step size gets there, else the smallest gap left at the end
    # (a diverging step size is last)
    grid = [3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6]
    scores = {}
    for alpha in grid:
        it, h = lqr_iterations_single(task, pol, gap, alpha, n_rollouts, max_iter, seed=100)
        final = np.nan if h is None or h.diverged else -float(np.nanmin(h.eval_return[-10:]))
        scores[alpha] = (it if it is not None else max_iter + 1, final if np.isfinite(final) else np.inf)
    alpha = min(grid, key=lambda a: scores[a])
    print(f"  vanilla step-size grid on seed 100 (iterations to 1%, final gap): "
          + ", ".join(f"{a:g}: ({'-' if v[0] > max_iter else v[0]}, {v[1]:.3g})" for a, v in scores.items()))
    out["REINFORCE+opt.b (α=%g)" % alpha] = run(lambda rng: T.lr_estimator(sampler(rng), pol, "reinforce", "optimal"), T.constant_step(alpha))[0]
    out["GPOMDP+opt.b (α=%g)" % alpha] = run(lambda rng: T.lr_estimator(sampler(rng), pol, "gpomdp", "optimal"), T.constant_step(alpha))[0]
    out["NPG (ε=0.05)"] = run(lambda rng: T.npg_estimator(sampler(rng), pol, "gpomdp", "optimal"), T.kl_step(0.05))[0]
    out["NPG (ε=0.2)"] = run(lambda rng: T.npg_estimator(sampler(rng), pol, "gpomdp", "optimal"), T.kl_step(0.2))[0]
    out["NPG + KL line search (ε=0.2)"] = run(lambda rng: T.npg_estimator(sampler(rng), pol, "gpomdp", "optimal"), T.kl_line_search_step(0.2))[0]
    per = max(n_rollouts // (4 * task.n_params), 1)
    out["FD central, normalised step 0.02"] = run(
        lambda rng: T.fd_estimator(lambda t: lqr.simulate(task, t, per, rng), task.n_params, rng, scale=0.05),
        T.normalized_step(0.02), 2000)[0]
    return out


def lqr_iterations_single(task, pol, gap, alpha, n_rollouts, max_iter, seed):
    rng = np.random.default_rng(seed)
    est = T.lr_estimator(make_sampler(task, pol, rng, n_rollouts), pol, "reinforce", "optimal")
    try:
        with np.errstate(all="ignore"):
            h = T.train(est, np.zeros(task.n_params), T.constant_step(alpha), max_iter, evaluate=gap, target=-0.01)
    except ValueError:
        return None, None
    return (h.nit, h) if h.success else (None, h)


# ----------------------------------------------------------------------------- CartPole
def cartpole_run(seed: int, method: str, max_env_steps: int = 50_000):
    rng = np.random.default_rng(seed)
    erng = np.random.default_rng(seed + 1000)
    pol = SoftmaxPolicy(4, 2, state_scale=CARTPOLE_SCALE)
    eval_env = gym.make_vec("CartPole-v1", 100, vectorization_mode="vector_entry_point")
    evaluate = lambda th: evaluate_policy(eval_env, pol, th, erng, 100).mean()
    if method in ("npg", "npg-undamped"):
        pol = LogisticPolicy(4, state_scale=CARTPOLE_SCALE)
        env = gym.make_vec("CartPole-v1", NPG_EPISODES, vectorization_mode="vector_entry_point")
        sample = lambda th: rollout_vector_env(env, pol, th, rng, gamma=1.0)
        est = T.npg_estimator(sample, pol, "gpomdp", "state", fisher_kind="policy", normalize="step",
                              damping=NPG_DAMPING if method == "npg" else 1e-3)
        rule = T.kl_step(NPG_EPSILON)
    elif method == "gpomdp-logistic":
        pol = LogisticPolicy(4, state_scale=CARTPOLE_SCALE)
        env = gym.make_vec("CartPole-v1", NPG_EPISODES, vectorization_mode="vector_entry_point")
        sample = lambda th: rollout_vector_env(env, pol, th, rng, gamma=1.0)
        est = T.lr_estimator(sample, pol, "gpomdp", "state")
        rule = T.normalized_step(np.sqrt(2.0))  # = the softmax's step 1.0 on Θ₁ - Θ₀
    elif method == "npg-softmax-traj":  # the previous reference configuration
        env = gym.make_vec("CartPole-v1", 10, vectorization_mode="vector_entry_point")
        sample = lambda th: rollout_vector_env(env, pol, th, rng, gamma=1.0)
        est = T.npg_estimator(sample, pol, "gpomdp", "optimal", fisher_kind="policy", normalize="trajectory",
                              damping=1e-3, floor=1e-4)
        rule = T.kl_step(2.0)
    elif method == "gpomdp":
        env = gym.make_vec("CartPole-v1", 10, vectorization_mode="vector_entry_point")
        sample = lambda th: rollout_vector_env(env, pol, th, rng, gamma=1.0)
        est = T.lr_estimator(sample, pol, "gpomdp", "optimal")
        rule = T.normalized_step(1.0)
    elif method == "fd":
        env = gym.make_vec("CartPole-v1", 5, vectorization_mode="vector_entry_point")
        est = T.fd_estimator(lambda th: rollout_vector_env(env, pol, th, rng, deterministic=True), pol.n_params, rng,
                             scale=0.5, method="central")
        rule = T.normalized_step(1.0)
    else:
        raise ValueError(method)
    t0 = time.perf_counter()
    evaluate = lambda th: evaluate_policy(eval_env, pol, th, erng, 100).mean()  # pol may have been replaced above
    h = T.train(est, np.zeros(pol.n_params), rule, 10_000, evaluate=evaluate, target=475.0, max_env_steps=max_env_steps)
    wall = time.perf_counter() - t0
    return h.steps_to_solve(), wall, h


def cartpole_table(seeds=range(10), only: tuple[str, ...] | None = None) -> dict:
    print("\n(2) CartPole-v1, linear policies (logistic K=5 or softmax K=10): training env steps until the greedy policy's")
    print("    100-episode mean return ≥ 475 (evaluation not counted; cap 50,000 steps); 10 seeds")
    res = {}
    methods = [("npg", f"NPG logistic K=5, per-step ε={NPG_EPSILON}, λ={NPG_DAMPING}"),
               ("npg-undamped", f"  same, λ=1e-3 (nearly unregularised)"),
               ("gpomdp-logistic", "GPOMDP+state b., logistic, norm. step √2"),
               ("npg-softmax-traj", "NPG softmax K=10, ε=2 (trajectory KL)"),
               ("gpomdp", "GPOMDP+opt.b, normalised step 1.0"),
               ("fd", "FD central, I=2K=20, 5 greedy ep each")]
    for method, label in [m for m in methods if only is None or m[0] in only]:
        steps, walls, train_walls = [], [], []
        for s in seeds:
            st, wall, h = cartpole_run(s, method)
            steps.append(np.inf if st is None else st)
            walls.append(wall)
            train_walls.append(h.wall_time[-1] if h.success else np.nan)
        steps = np.array(steps)
        solved = np.isfinite(steps)
        with np.errstate(invalid="ignore"):
            q = np.percentile(steps, [25, 50, 75])
        print(f"  {label:<42} solved {solved.sum():>2}/{len(steps)}  median {q[1]:>9.0f}  IQR [{q[0]:.0f}, {q[2]:.0f}]  "
              f"min {steps.min():.0f} max {steps.max():.0f}  wall/run incl. eval: median {np.median(walls):.2f}s "
              f"(training only {np.nanmedian(train_walls) if solved.any() else float('nan'):.2f}s)", flush=True)
        print(f"  {'':<42} per seed: {[int(x) if np.isfinite(x) else None for x in steps]}")
        print(f"  {'':<42} wall per seed incl. eval [s]: {np.round(walls, 2).tolist()}; training only: "
              f"{np.round(train_walls, 2).tolist()}", flush=True)
        res[method] = (steps, walls)
    return res


# ----------------------------------------------------------------------------- pymunk tasks
def throw_curves(n_iter: int = 30, seed: int = 0) -> None:
    print("\n(3a) course/Throw-v0: greedy reward (-miss - effort) on 20 fixed-seed targets, per iteration (seed 0)")
    env = gym.make_vec("course/Throw-v0", 20, vectorization_mode="sync")
    env_fd = gym.make_vec("course/Throw-v0", 2, vectorization_mode="sync")  # FD: 2K = 24 perturbations x 2 batches x 2 throws
    pol = LinearGaussianPolicy.with_std(1, 6, 0.3, bias=True)
    for label, make in [
        # the empirical Fisher of 20 one-step roll-outs (12 parameters) is too noisy to invert: the exact
        # per-state Fisher W⁻¹ ⊗ ⟨φφᵀ⟩ ("policy") makes the natural gradient learn
        ("NPG ε=0.5, empirical Fisher", lambda rng: (T.npg_estimator(lambda th: rollout_vector_env(env, pol, th, rng), pol, "reinforce", "optimal"), T.kl_step(0.5))),
        ("NPG ε=0.1, exact Fisher", lambda rng: (T.npg_estimator(lambda th: rollout_vector_env(env, pol, th, rng), pol, "reinforce", "optimal", fisher_kind="policy"), T.kl_step(0.1))),
        ("REINFORCE+opt.b α=0.02", lambda rng: (T.lr_estimator(lambda th: rollout_vector_env(env, pol, th, rng), pol, "reinforce", "optimal"), T.constant_step(0.02))),
        ("FD central normalised 0.1", lambda rng: (T.fd_estimator(lambda th: rollout_vector_env(env_fd, pol, th, rng, deterministic=True), pol.n_params, rng, scale=0.1), T.normalized_step(0.1))),
    ]:
        rng = np.random.default_rng(seed)
        est, rule = make(rng)
        erng = np.random.default_rng(99)
        ev = lambda th: rollout_vector_env(env, pol, th, erng, deterministic=True).returns.mean()
        t0 = time.perf_counter()
        h = T.train(est, np.zeros(pol.n_params), rule, n_iter, evaluate=ev, eval_every=1)
        curve = np.array(h.eval_return)
        print(f"  {label:<28} greedy return every 5 it: {np.round(curve[::5], 2).tolist()} final {curve[-1]:.3f}; "
              f"steps {h.env_steps[-1]}, {time.perf_counter() - t0:.1f}s")


def pendulum_curves(n_iter: int = 25, seed: int = 0) -> None:
    print("\n(3b) course/PendulumSwingUp-v0: mean undiscounted return of the training batch (10 episodes x 200 steps)")
    env = gym.make_vec("course/PendulumSwingUp-v0", 10, vectorization_mode="sync")
    pol = LinearGaussianPolicy.with_std(3, 1, 0.5, bias=True)
    for label, make in [
        ("NPG ε=0.5, empirical Fisher", lambda rng: (T.npg_estimator(lambda th: rollout_vector_env(env, pol, th, rng, gamma=0.98), pol, "gpomdp", "optimal"), T.kl_step(0.5))),
        ("NPG ε=0.5, exact F, state b.", lambda rng: (T.npg_estimator(lambda th: rollout_vector_env(env, pol, th, rng, gamma=0.98), pol, "gpomdp", "state", fisher_kind="policy"), T.kl_step(0.5))),
        ("GPOMDP+opt.b normalised 0.2", lambda rng: (T.lr_estimator(lambda th: rollout_vector_env(env, pol, th, rng, gamma=0.98), pol, "gpomdp", "optimal"), T.normalized_step(0.2))),
    ]:
        rng = np.random.default_rng(seed)
        est, rule = make(rng)
        t0 = time.perf_counter()
        h = T.train(est, np.zeros(pol.n_params), rule, n_iter)
        curve = np.array(h.batch_return)
        print(f"  {label:<28} every 5 it: {np.round(curve[::5], 1).tolist()} last {curve[-1]:.1f}; steps {h.env_steps[-1]}, "
              f"{time.perf_counter() - t0:.1f}s")


def lqr_target(quick: bool) -> None:
    """(1b) iterations to 1% of the optimal return on the well- and ill-conditioned LQR, and the target."""
    print("\n(1b) iterations (100 roll-outs each) to reach (J* - J(θ))/|J*| ≤ 1% from θ = 0 (None: not within the cap)")
    well, ill = lqr.default_lqr(), lqr.ill_conditioned_lqr()
    its = {}
    for task in (well, ill):
        its[task.name] = lqr_iterations(task, max_iter=2000 if quick else 5000)
        print(f"  {task.name}: J* = {lqr.optimal_return(task):.4f}, J(0) = {lqr.expected_return(task, np.zeros(2)):.4f}")
        for k, v in its[task.name].items():
            print(f"    {k:<36} {v}")
    o = its[ill.name]
    npg = o["NPG (ε=0.2)"]
    van = next(v for k, v in o.items() if k.startswith("REINFORCE"))
    cap = 2000 if quick else 5000
    ratio = (van if van is not None else cap) / npg if npg else float("nan")
    print(f"  TARGET ill-conditioned: NPG {npg} iterations vs vanilla REINFORCE {van if van is not None else '>' + str(cap)}"
          f" -> ratio {'≥' if van is None else ''}{ratio:.1f}x (target ≥ 10x): {'MET' if ratio >= 10 else 'NOT MET'}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="fewer repetitions (smoke run)")
    ap.add_argument("--cartpole", nargs="*", metavar="METHOD", default=None,
                    help="only the CartPole table (optionally only these methods: npg npg-undamped gpomdp-logistic "
                         "npg-softmax-traj gpomdp fd), seeds 0-9")
    ap.add_argument("--lqr", action="store_true", help="only the LQR iterations-to-1%% table (1b)")
    args = ap.parse_args()
    if args.lqr:
        lqr_target(args.quick)
        return
    if args.cartpole is not None:
        res = cartpole_table(range(10), tuple(args.cartpole) or None)
        if "npg" in res:
            steps, walls = res["npg"]
            print(f"  TARGET CartPole NPG linear: median steps {np.median(steps):.0f} (≤ 20,000: "
                  f"{'MET' if np.median(steps) <= 20000 else 'NOT MET'}), median wall {np.median(walls):.2f}s (≤ 10 s: "
                  f"{'MET' if np.median(walls) <= 10 else 'NOT MET'})")
        return
    t_all = time.perf_counter()
    well, ill = lqr.default_lqr(), lqr.ill_conditioned_lqr()
    lqr_gradient_errors(well, np.array([-0.4, -1.2]), reps=5 if args.quick else 20)
    lqr_gradient_errors(ill, np.array([-0.4, -1.2 / 30]), budgets=(100, 1000, 10000), reps=5 if args.quick else 20)
    lqr_target(args.quick)
    res = cartpole_table(range(3) if args.quick else range(10))
    steps, walls = res["npg"]
    med = np.median(steps)
    print(f"  TARGET CartPole NPG linear: median steps {med:.0f} (≤ 20,000: {'MET' if med <= 20000 else 'NOT MET'}), "
          f"median wall {np.median(walls):.2f}s (≤ 10 s: {'MET' if np.median(walls) <= 10 else 'NOT MET'})")
    throw_curves(15 if args.quick else 30)
    pendulum_curves(10 if args.quick else 25)
    print(f"\ntotal benchmark time {time.perf_counter() - t_all:.0f}s")


if __name__ == "__main__":
    main()
