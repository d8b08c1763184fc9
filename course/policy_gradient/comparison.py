"""A fair comparison of the lecture's policy-gradient methods (lecture §3.2–§3.4, issue 9 item 6).

Finite differences (§3.2), the vanilla likelihood-ratio gradient (GPOMDP, §3.3), the natural
gradient with a sampled Fisher matrix (NPG, §3.4) and episodic Natural Actor-Critic (eNAC, §3.4),
with basic random search (Mania et al. 2018) as the sanity baseline, are run on the same
:class:`ComparisonTask`:

* the same policy and start θ₀; roll-outs of the stochastic policy for the likelihood-ratio methods,
  returns of the greedy policy (``greedy_returns``: the Gymnasium tasks) or of the stochastic one
  (the LQR, whose closed-form J is the stochastic policy's) for FD and random search;
* the same baseline for every likelihood-ratio method: GPOMDP and NPG use the task's ``baseline``
  (per step), eNAC regresses on ``[ψ, 1, value_features(x₀)]`` — for ``baseline="state"`` the same
  feature family (``[x, x²]``) at the start state;
* the same number of roll-outs per iteration (``batch``; FD splits it over its 2I perturbed
  batches, random search over its 2N directions) and the same budget of roll-outs;
* the same evaluation: ``task.evaluate(θ)`` after every ``eval_every`` iterations (the closed-form J
  of the LQR, or a fixed set of greedy episodes), never counted as training.

Each method's step size (vanilla and FD: α of ``constant_step``; NPG and eNAC: the KL bound ε of
``kl_step``; random search: α) and, for the two perturbation methods, the perturbation size (FD's
h, random search's ν) are chosen by :func:`tune` on *tuning* seeds and then fixed for the reported
seeds; NPG keeps the library's damping (1e-3 of the mean diagonal) and eNAC has no ridge unless a
grid says otherwise. On the LQR a run has *reached* the 1 % gap when its gap stays below 1 % at every
evaluation for a quarter of the budget (a curve that touches 1 % and bounces back has not); on the
Gymnasium tasks when its greedy evaluation first meets the task's success criterion.
:func:`compare` returns learning curves on a common grid of roll-outs (arrays for median and
interquartile bands) and :func:`verdict_table` prints median, IQR and seeds.
"""

from __future__ import annotations

import itertools
import json
import pathlib
import time
from dataclasses import dataclass, field
from typing import Callable, Literal, Sequence

import numpy as np

from . import training as T
from ._validation import count, number, option, real_array
from .enac import enac_estimator
from .finite_differences import central_differences
from .likelihood_ratio import Baseline
from .policies import Policy
from .random_search import random_search_estimator
from .trajectories import Trajectories

__all__ = [
    "METHODS",
    "HYPER_PARAMETERS",
    "ComparisonTask",
    "Run",
    "MethodResult",
    "fd_perturbations",
    "run_method",
    "tune",
    "compare",
    "quantiles",
    "speedup",
    "results_to_json",
    "results_from_json",
    "lqr_conditioning",
    "tuned_at_edge",
    "direction_cosines",
    "searched_grid",
    "run_all",
    "verdict",
    "RESULTS_FILE",
    "load_results",
    "verdict_table",
]

METHODS = ("finite differences", "vanilla", "NPG", "eNAC", "random search")
Sampler = Callable[[np.random.Generator, int, bool], Callable[[np.ndarray], Trajectories]]


@dataclass(frozen=True)
class ComparisonTask:
    """One task of the comparison, with everything every method shares.

    ``make_sampler(rng, n, greedy)`` returns ``sample(θ)``: ``n`` roll-outs at θ drawn with ``rng``
    (greedy: the policy's mode). ``evaluate(θ)`` is the common score (higher is better; e.g.
    ``-(J* - J)/|J*|`` for the LQR); ``target`` the score a run must reach and keep. ``greedy_returns``:
    FD and random search estimate returns from greedy roll-outs (the Gymnasium tasks) or from the
    stochastic policy (the LQR, whose J is that of the stochastic policy). ``rollout_steps``: steps per
    roll-out when it is fixed (LQR horizon, 1 for a throw), so budgets print in roll-outs; ``None``:
    episodes end early (CartPole) and budgets are environment steps, capped by ``max_env_steps``
    (training stops after the iteration that exceeds it, or after ``n_iterations``).

    ``criterion="hold"`` (an optimisation target, the LQR's 1 % gap): a run reaches the target at the
    first evaluation from which its score stays ≥ target at every evaluation for the next ``hold``
    fraction of the budget (a run that touches the target and bounces back has not; the final score
    shows the noise floor a fixed step leaves). ``criterion="first"`` (a task to solve, CartPole's 475): training stops at
    the first evaluation ≥ target — that iterate solves the task — as in the SB3 zoo's protocol.
    """

    name: str
    policy: Policy
    theta0: np.ndarray
    make_sampler: Sampler
    evaluate: Callable[[np.ndarray], float]
    target: float
    batch: int
    n_iterations: int
    eval_every: int = 1
    baseline: Baseline = "state"
    value_features: Callable[[np.ndarray], np.ndarray] | None = None
    greedy_returns: bool = True
    rollout_steps: int | None = None
    max_env_steps: int | None = None
    criterion: Literal["hold", "first"] = "hold"
    hold: float = 0.25
    score_name: str = "score"
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        count("batch", self.batch)
        if not count("eval_every", self.eval_every) <= count("n_iterations", self.n_iterations):
            raise ValueError(f"eval_every must be an integer in [1, n_iterations = {self.n_iterations}], got {self.eval_every!r}")
        object.__setattr__(self, "theta0", real_array("theta0", self.theta0, shape=(self.policy.n_params,)))
        number("target", self.target)
        number("hold", self.hold, 0.0, 1.0, high_open=True)
        option("criterion", self.criterion, ("hold", "first"))
        if self.max_env_steps is not None:
            count("max_env_steps", self.max_env_steps)

    @property
    def unit(self) -> str:
        return "env steps" if self.rollout_steps is None else "roll-outs"

    def to_units(self, env_steps) -> np.ndarray:
        """Environment steps in the task's budget unit (roll-outs when their length is fixed)."""
        s = np.asarray(env_steps, dtype=float)
        return s if self.rollout_steps is None else s / self.rollout_steps


@dataclass
class Run:
    """One training run: the scores at the evaluations and what they cost.

    env_steps/scores: ``(E+1,)`` training environment steps and ``task.evaluate`` at θ₀ and after
    every evaluated iteration; ``reached``: env steps from which the score stays ≥ target until the
    end (None if it does not); ``diverged``: the iterate became non-finite (later scores are -inf).
    """

    method: str
    seed: int
    hyper: dict
    env_steps: np.ndarray
    scores: np.ndarray
    reached: float | None
    diverged: bool
    wall_time: float
    theta: np.ndarray

    @property
    def final(self) -> float:
        return float(self.scores[-1])

    @property
    def success(self) -> bool:
        """The run reached the task's target (``reached`` is not None) without diverging."""
        return self.reached is not None and not self.diverged


def fd_perturbations(task: ComparisonTask) -> int:
    """Number I of finite-difference perturbations (and of random-search directions): the lecture's
    I = 2K if the batch allows 2I ≥ 4K batches of at least one roll-out, else as many as it allows (≥ K)."""
    k = task.policy.n_params
    i = min(2 * k, task.batch // 2)
    if i < k:
        raise ValueError(f"a batch of {task.batch} roll-outs is too small for central differences in K = {k} "
                         f"parameters (needs at least 2K = {2 * k})")
    return i


# method -> (required hyper-parameters, optional ones)
HYPER_PARAMETERS = {"finite differences": (("alpha", "scale"), ()), "vanilla": (("alpha",), ()),
                    "NPG": (("epsilon",), ("damping",)), "eNAC": (("epsilon",), ("ridge",)),
                    "random search": (("alpha", "exploration"), ("top",))}


def _check_hyper(method: str, hyper) -> dict:
    """``hyper`` as a dict with exactly the method's hyper-parameters, else ``ValueError`` naming them."""
    option("method", method, METHODS)
    required, optional = HYPER_PARAMETERS[method]
    if not isinstance(hyper, dict):
        raise ValueError(f"hyper must be a dict of {method}'s hyper-parameters {required}, got {type(hyper).__name__}")
    missing = [k for k in required if k not in hyper]
    unknown = [k for k in hyper if k not in required + optional]
    if missing or unknown:
        raise ValueError(f"{method} takes the hyper-parameters {required} (optional: {optional or 'none'}); "
                         f"missing {missing}, not {method}'s: {unknown}")
    return dict(hyper)


def _estimator_and_rule(task: ComparisonTask, method: str, hyper: dict, rng: np.random.Generator):
    pol, k = task.policy, task.policy.n_params
    if method in ("finite differences", "random search"):
        i = fd_perturbations(task)
        ret = task.make_sampler(rng, max(1, task.batch // (2 * i)), task.greedy_returns)
        if method == "finite differences":  # central differences on I Gaussian directions: 2I batches
            est = T.fd_estimator(ret, k, rng, scale=hyper["scale"], n_perturbations=i, method="central", kind="gaussian")
        else:  # I antithetic directions, all kept (V1, b = N) unless hyper["top"]
            est = random_search_estimator(ret, k, rng, n_directions=i, exploration=hyper["exploration"], top=hyper.get("top"))
        return est, T.constant_step(hyper["alpha"])
    sample = task.make_sampler(rng, task.batch, False)
    if method == "vanilla":
        return T.lr_estimator(sample, pol, "gpomdp", task.baseline), T.constant_step(hyper["alpha"])
    if method == "NPG":
        est = T.npg_estimator(sample, pol, "gpomdp", task.baseline, fisher_kind="per_step", normalize="trajectory",
                              damping=hyper.get("damping", 1e-3))
        return est, T.kl_step(hyper["epsilon"])
    if method == "eNAC":
        est = enac_estimator(sample, pol, ridge=hyper.get("ridge", 0.0), value_features=task.value_features)
        return est, T.kl_step(hyper["epsilon"])
    raise AssertionError(method)  # unreachable: _check_hyper validated it


def _budget(task: ComparisonTask) -> float:
    """The training budget in env steps: ``max_env_steps``, else ``n_iterations × batch`` roll-outs."""
    return float(task.max_env_steps or task.n_iterations * task.batch * (task.rollout_steps or 1))


def run_method(task: ComparisonTask, method: str, hyper: dict, seed: int) -> Run:
    """Train ``method`` with hyper-parameters ``hyper`` on ``task`` from θ₀ with ``seed`` (all of its
    randomness); every method gets the same budget (``n_iterations × batch`` roll-outs, or
    ``max_env_steps``). A run whose iterate becomes unusable is scored -∞ from then on.

    Examples
    --------
    30 eNAC iterations of 40 roll-outs with KL steps ε = 0.03 on the LQR (score: minus the gap to J*):

    >>> from course.policy_gradient import lqr
    >>> task = lqr_task(lqr.default_lqr(), batch=40, n_iterations=30)
    >>> run = run_method(task, "eNAC", {"epsilon": 0.03}, seed=0)
    >>> round(float(run.scores[0]), 2), round(run.final, 2), run.reached is None
    (-3.09, -0.23, True)
    """
    if not isinstance(task, ComparisonTask):
        raise ValueError(f"task must be a ComparisonTask (e.g. comparison.lqr_task(lqr.default_lqr())), got {type(task).__name__}")
    hyper = _check_hyper(method, hyper)
    rng = np.random.default_rng(count("seed", seed, 0))
    est, rule = _estimator_and_rule(task, method, hyper, rng)
    budget = _budget(task)
    t0 = time.perf_counter()
    hist = None
    with np.errstate(all="ignore"):
        try:
            hist = T.train(est, task.theta0, rule, task.n_iterations, evaluate=task.evaluate,
                           target=task.target if task.criterion == "first" else None,
                           eval_every=task.eval_every, max_env_steps=task.max_env_steps)
            diverged = hist.diverged
        except (ValueError, np.linalg.LinAlgError, FloatingPointError, OverflowError):
            diverged = True  # e.g. a singular system built from non-finite roll-outs
    wall = time.perf_counter() - t0
    steps, scores = [0.0], [float(task.evaluate(task.theta0))]
    if hist is not None:
        ev = np.asarray(hist.eval_return, dtype=float)
        at = np.flatnonzero(~np.isnan(ev))
        steps += np.asarray(hist.env_steps, dtype=float)[at].tolist()
        scores += ev[at].tolist()
    if diverged:
        steps.append(max(float(budget), steps[-1]))
        scores.append(-np.inf)
    scores = np.where(np.isfinite(scores), scores, -np.inf)
    if task.criterion == "first":
        hit = np.flatnonzero((scores >= task.target) & (np.array(steps) <= budget))
        reached = float(steps[hit[0]]) if hit.size else None
    else:
        reached = _reached(np.array(steps), scores, task.target, budget, task.hold)
    theta = task.theta0 if hist is None else hist.theta
    return Run(method, seed, dict(hyper), np.array(steps), scores, reached, bool(diverged), wall, np.asarray(theta))


def _reached(steps: np.ndarray, scores: np.ndarray, target: float, budget: float, hold: float) -> float | None:
    """Env steps of the first evaluation from which the score stays ≥ target for the next ``hold``
    fraction of the budget (every evaluation in that window; the window must end within the run)."""
    ok = scores >= target
    window = hold * budget
    for i in np.flatnonzero(ok):
        inside = (steps >= steps[i]) & (steps <= steps[i] + window)
        if steps[i] + window <= steps[-1] + 1e-9 and ok[inside].all():
            return float(steps[i])
    return None


def _score(runs: Sequence[Run]) -> tuple[float, float]:
    """Tuning objective, smaller is better: median env steps to reach the target (∞ if not reached),
    then minus the median final score."""
    reach = quantiles([np.inf if r.reached is None else r.reached for r in runs], 50)
    return float(reach), -float(quantiles([r.final for r in runs], 50))


_JOBS: list = []  # (task, method, hyper, seed) for the forked workers of _run_all


def _run_job(i: int) -> Run:
    return run_method(*_JOBS[i])


def run_all(jobs: list, n_jobs: int = 1, known: Callable[[tuple], "Run | None"] | None = None) -> list[Run]:
    """``run_method`` on every job ``(task, method, hyper, seed)``, in ``n_jobs`` forked processes (tasks
    hold closures and environments, which fork copies and pickling could not); the results do not
    depend on n_jobs. ``known(job)`` may return a stored :class:`Run` for a job, which is then not run."""
    global _JOBS
    out = [known(job) if known is not None else None for job in jobs]
    todo = [i for i, r in enumerate(out) if r is None]
    if n_jobs <= 1 or len(todo) <= 1:
        for i in todo:
            out[i] = run_method(*jobs[i])
        return out
    import multiprocessing

    _JOBS = [jobs[i] for i in todo]
    try:
        with multiprocessing.get_context("fork").Pool(min(n_jobs, len(todo))) as pool:
            for i, r in zip(todo, pool.map(_run_job, range(len(todo)), chunksize=1)):
                out[i] = r
    finally:
        _JOBS = []
    return out


def tune(task: ComparisonTask, method: str, grid: dict[str, Sequence], seeds: Sequence[int],
         n_jobs: int = 1, extend: int = 0, known: Callable[[tuple], "Run | None"] | None = None) -> tuple[dict, list]:
    """Grid search on *tuning* seeds: every combination of ``grid`` (e.g. ``{"alpha": [...], "scale": [...]}``)
    is run on every seed; the best by :func:`_score` (median budget to reach the target, then median
    final score) wins. Returns ``(best_hyper, [(hyper, (reach, -final)), ...])`` over every combination tried.

    ``extend > 0`` widens the grid where the best lies on its edge: while the best value of a
    hyper-parameter is the smallest (largest) of ≥ 2 positive values tried, the next value beyond it
    (the ratio of the two values at that edge, rounded to two digits) is tried with the best's other hyper-parameters — a
    coordinate search from the best, at most ``extend`` new values per side and hyper-parameter. A value
    still at an edge after that is reported by :func:`tuned_at_edge` on :func:`searched_grid`.
    ``known(job)`` may return an already computed :class:`Run` for ``(task, method, hyper, seed)``."""
    if not isinstance(grid, dict) or not grid or not all(len(v) >= 1 for v in grid.values()):
        raise ValueError(f"grid must be a dict of non-empty value lists, e.g. {{'alpha': [0.01, 0.03]}}, got {grid!r:.80}")
    if len(seeds) == 0:
        raise ValueError("tune needs at least one tuning seed")
    count("extend", extend, 0)
    keys = list(grid)
    scores: dict[tuple, tuple[float, float]] = {}

    def evaluate(hypers: list[dict]) -> None:
        hypers = [h for h in hypers if tuple(h[k] for k in keys) not in scores]
        runs = run_all([(task, method, h, s) for h in hypers for s in seeds], n_jobs, known)
        for i, h in enumerate(hypers):
            scores[tuple(h[k] for k in keys)] = _score(runs[i * len(seeds):(i + 1) * len(seeds)])

    evaluate([_check_hyper(method, dict(zip(keys, values))) for values in itertools.product(*(grid[k] for k in keys))])
    added = {(k, side): 0 for k in keys for side in (0, 1)}
    while True:
        best = dict(zip(keys, min(scores, key=scores.get)))
        new = []
        for k in keys:
            vals = sorted({v[keys.index(k)] for v in scores})
            if len(vals) < 2 or not vals[0] > 0:
                continue
            for side, edge, inner in ((0, vals[0], vals[1]), (1, vals[-1], vals[-2])):
                if best[k] == edge and added[k, side] < extend:
                    added[k, side] += 1
                    new.append(_check_hyper(method, {**best, k: float(f"{edge * (edge / inner):.2g}")}))
        if not new:
            break
        evaluate(new)
    table = [(dict(zip(keys, v)), sc) for v, sc in scores.items()]
    return best, table


def searched_grid(hypers: Sequence[dict]) -> dict[str, list]:
    """The values tried per hyper-parameter (sorted), from the hyper-parameters of a tuning table."""
    return {k: sorted({h[k] for h in hypers}) for k in (hypers[0] if hypers else {})}


@dataclass
class MethodResult:
    """All runs of one method on one task, and their learning curves on a common grid.

    grid: ``(P,)`` training budget in the task's unit; curves: ``(n_seeds, P)`` score of the latest
    evaluation at or before each grid point (a step function); ``median``/``q25``/``q75``: the bands.
    """

    method: str
    hyper: dict
    runs: list
    grid: np.ndarray
    curves: np.ndarray
    steps_per_unit: float = 1.0
    tuning: list = field(default_factory=list)

    @property
    def median(self) -> np.ndarray:
        return quantiles(self.curves, 50, axis=0)

    @property
    def q25(self) -> np.ndarray:
        return quantiles(self.curves, 25, axis=0)

    @property
    def q75(self) -> np.ndarray:
        return quantiles(self.curves, 75, axis=0)

    @property
    def reached(self) -> np.ndarray:
        """Budget (task unit) at which each seed reached the target for good; ∞ if it did not."""
        return np.array([np.inf if r.reached is None else r.reached / self.steps_per_unit for r in self.runs], dtype=float)

    @property
    def finals(self) -> np.ndarray:
        return np.array([r.final for r in self.runs])

    @property
    def seeds(self) -> list[int]:
        return [r.seed for r in self.runs]


_BIG = 1e300


def quantiles(x, q, axis=None) -> np.ndarray:
    """``numpy.percentile`` (linear interpolation) that keeps ±∞ (a run that never reached the target,
    a diverged run's score): interpolating towards an infinite neighbour gives that infinity."""
    v = np.percentile(np.clip(np.asarray(x, dtype=float), -_BIG, _BIG), q, axis=axis)
    return np.where(v >= 1e-10 * _BIG, np.inf, np.where(v <= -1e-10 * _BIG, -np.inf, v))


def _curve(run: Run, grid_steps: np.ndarray) -> np.ndarray:
    idx = np.searchsorted(run.env_steps, grid_steps, side="right") - 1
    return run.scores[np.clip(idx, 0, None)]


def compare(
    task: ComparisonTask,
    seeds: Sequence[int],
    hypers: dict[str, dict] | None = None,
    grids: dict[str, dict] | None = None,
    tuning_seeds: Sequence[int] = (),
    methods: Sequence[str] = METHODS,
    n_points: int = 50,
    n_jobs: int = 1,
    extend: int = 0,
    known: Callable[[tuple], "Run | None"] | None = None,
) -> dict[str, MethodResult]:
    """Run every method on ``seeds`` with fixed ``hypers[method]``, or with the best of
    ``grids[method]`` found by :func:`tune` on ``tuning_seeds`` (which must not overlap ``seeds``).
    ``n_jobs > 1`` runs the seeds (and the tuning grid) in that many forked processes; ``extend``
    widens a grid whose best is at its edge (:func:`tune`); ``known(job)`` may hand back a stored run
    of ``(task, method, hyper, seed)`` instead of running it (:func:`run_all`).

    Returns ``{method: MethodResult}``; all curves share the grid ``0 … budget`` (task units).
    """
    if len(seeds) == 0:
        raise ValueError("compare needs at least one seed to report")
    for m in methods:
        option("method", m, METHODS)
    count("n_points", n_points, 2)
    overlap = set(seeds) & set(tuning_seeds)
    if overlap:
        raise ValueError(f"tuning seeds must differ from the reported seeds; both contain {sorted(overlap)}")
    out = {}
    for method in methods:
        tuning: list = []
        if hypers is not None and method in hypers:
            hyper = hypers[method]
        elif grids is not None and method in grids:
            if not tuning_seeds:
                raise ValueError("tuning a grid needs tuning_seeds")
            hyper, tuning = tune(task, method, grids[method], tuning_seeds, n_jobs, extend, known)
        else:
            raise ValueError(f"no hyper-parameters or grid for {method!r}")
        runs = run_all([(task, method, hyper, s) for s in seeds], n_jobs, known)
        budget = max(r.env_steps[-1] for r in runs)
        grid_steps = np.linspace(0.0, budget, n_points)
        curves = np.array([_curve(r, grid_steps) for r in runs])
        out[method] = MethodResult(method, dict(hyper), runs, task.to_units(grid_steps), curves,
                                   float(task.rollout_steps or 1), tuning)
    return out


def _iqr(x: np.ndarray) -> tuple[float, float, float]:
    q = quantiles(x, [25, 50, 75])
    return float(q[0]), float(q[1]), float(q[2])


def speedup(results: dict[str, MethodResult], slow: str, fast: str) -> tuple[float, bool]:
    """``median budget to reach (slow) / median budget to reach (fast)``; the flag says the ratio is a
    lower bound (the slow method's median did not reach the target within the budget: its budget is used)."""
    s, f = float(quantiles(results[slow].reached, 50)), float(quantiles(results[fast].reached, 50))
    if not np.isfinite(f):
        return float("nan"), False
    if not np.isfinite(s):
        return float(results[slow].grid[-1] / f), True
    return float(s / f), False


def _fmt(v: float, fmt: str) -> str:
    return ("∞" if v > 0 else "-∞") if np.isinf(v) else fmt.format(v)


# ----------------------------------------------------------------------------- the tasks
def _start_state_features(x0: np.ndarray) -> np.ndarray:
    """eNAC's critic features ``[x₀, x₀²]``: the family of the GPOMDP state baseline
    (:func:`~course.policy_gradient.likelihood_ratio.state_baseline`) at the start state."""
    from .features import quadratic_features

    return quadratic_features(x0, cross_terms=False)


def _env_sampler(env_id: str, policy: Policy, gamma: float, mode: str) -> Sampler:
    """``make_sampler`` for a Gymnasium task: one vector env of ``n`` sub-environments per call."""
    import gymnasium as gym

    from .rollouts import rollout_vector_env

    def make(rng: np.random.Generator, n: int, greedy: bool):
        env = gym.make_vec(env_id, n, vectorization_mode=mode)
        return lambda theta: rollout_vector_env(env, policy, theta, rng, gamma=gamma, deterministic=greedy)

    return make


def lqr_task(task, batch: int = 100, n_iterations: int = 300, eval_every: int = 1, target: float = 0.01,
             theta0: np.ndarray | None = None) -> ComparisonTask:
    """The LQR (lecture §3.1) with its own linear Gaussian policy; the score is minus the relative gap
    ``-(J* - J(θ))/|J*|`` of the closed-form return, the target a gap of ``target`` (1 %)."""
    from . import lqr

    pol = task.policy
    jstar = lqr.optimal_return(task)
    if task.horizon is None:
        raise ValueError("the comparison needs a finite-horizon LQR (roll-outs of fixed length)")

    def evaluate(theta):
        return -(jstar - lqr.expected_return(task, theta)) / abs(jstar)

    return ComparisonTask(
        name=f"LQR {task.name}", policy=pol, theta0=np.zeros(pol.n_params) if theta0 is None else theta0,
        make_sampler=lambda rng, n, greedy: (lambda theta: lqr.simulate(task, theta, n, rng)),
        evaluate=evaluate, target=-float(target), batch=batch, n_iterations=n_iterations, eval_every=eval_every,
        baseline="state", value_features=_start_state_features, greedy_returns=False,
        rollout_steps=task.horizon, score_name="-(J*-J)/|J*|",
        info={"J*": jstar, "theta*": lqr.optimal_theta(task)})


def cartpole_task(batch: int = 20, max_env_steps: int = 50_000, n_eval: int = 100, eval_seed: int = 12345,
                  eval_every: int = 1) -> ComparisonTask:
    """Gymnasium's CartPole-v1 with the logistic linear policy ``π(1|x) = σ(θᵀ[x/scale, 1])`` (K = 5);
    the score is the mean return of ``n_eval`` greedy episodes from fixed start states, target 475."""
    import gymnasium as gym

    from .envs import CARTPOLE_STATE_SCALE
    from .policies import LogisticPolicy
    from .rollouts import evaluate_policy

    pol = LogisticPolicy(4, state_scale=CARTPOLE_STATE_SCALE)
    eval_env = gym.make_vec("CartPole-v1", n_eval, vectorization_mode="vector_entry_point")

    def evaluate(theta):
        return float(evaluate_policy(eval_env, pol, theta, np.random.default_rng(eval_seed), n_eval).mean())

    return ComparisonTask(
        name="CartPole-v1", policy=pol, theta0=np.zeros(pol.n_params),
        make_sampler=_env_sampler("CartPole-v1", pol, 1.0, "vector_entry_point"), evaluate=evaluate, target=475.0,
        batch=batch, n_iterations=max_env_steps, eval_every=eval_every, baseline="state",
        value_features=_start_state_features, greedy_returns=True, rollout_steps=None,
        max_env_steps=max_env_steps, criterion="first", score_name="greedy return")


def throw_task(batch: int = 24, n_iterations: int = 30, n_eval: int = 20, eval_seed: int = 12345, eval_every: int = 1,
               target: float = -0.3, std: float = 0.3) -> ComparisonTask:
    """``course/Throw-v0`` (pymunk, one motor-primitive throw per roll-out) with the linear Gaussian
    policy of the normalised target distance, ``u ~ N(Θ[d, 1], σ²I)`` (6 primitive weights, K = 12);
    the score is the mean greedy reward ``-miss - effort`` on ``n_eval`` fixed targets (1.5–4 m); the
    target -0.3 means the ball lands within about 25 cm of the target on average."""
    import gymnasium as gym

    from . import envs as course_envs

    gym.register_envs(course_envs)

    from .policies import LinearGaussianPolicy
    from .rollouts import rollout_vector_env

    pol = LinearGaussianPolicy.with_std(1, 6, std, bias=True)
    eval_env = gym.make_vec("course/Throw-v0", n_eval, vectorization_mode="sync")

    def evaluate(theta):
        return float(rollout_vector_env(eval_env, pol, theta, np.random.default_rng(eval_seed), deterministic=True).returns.mean())

    return ComparisonTask(
        name="Throw-v0", policy=pol, theta0=np.zeros(pol.n_params),
        make_sampler=_env_sampler("course/Throw-v0", pol, 1.0, "sync"), evaluate=evaluate, target=float(target),
        batch=batch, n_iterations=n_iterations, eval_every=eval_every, baseline="state",
        value_features=_start_state_features, greedy_returns=True, rollout_steps=1, criterion="first",
        score_name="greedy reward")


def swing_up_task(batch: int = 12, n_iterations: int = 40, n_eval: int = 20, eval_seed: int = 12345, eval_every: int = 2,
                  target: float = 0.9, std: float = 0.3, gamma: float = 0.99) -> ComparisonTask:
    """``course/PendulumSwingUp-v0`` with the Gaussian policy on :class:`~course.policy_gradient.features.SwingUpFeatures`
    (energy pumping + gated balancing, K = 3). The score is the task measure
    :func:`~course.policy_gradient.features.upright_fraction`: the fraction of ``n_eval`` greedy
    episodes from fixed random start states that stay within 15° of upright for the last 50 steps
    (2.5 s); the target is 0.9. Training returns are discounted with ``gamma``."""
    import gymnasium as gym

    from . import envs as course_envs

    gym.register_envs(course_envs)

    from .features import FeaturePolicy, SwingUpFeatures, upright_fraction
    from .policies import LinearGaussianPolicy
    from .rollouts import rollout_vector_env

    pol = FeaturePolicy(SwingUpFeatures(), LinearGaussianPolicy.with_std(3, 1, std))
    eval_env = gym.make_vec("course/PendulumSwingUp-v0", n_eval, vectorization_mode="vector_entry_point")

    def evaluate(theta):
        tr = rollout_vector_env(eval_env, pol, theta, np.random.default_rng(eval_seed), deterministic=True)
        return upright_fraction(tr.states, tr.masks)

    return ComparisonTask(
        name="PendulumSwingUp-v0", policy=pol, theta0=np.zeros(pol.n_params),
        make_sampler=_env_sampler("course/PendulumSwingUp-v0", pol, gamma, "vector_entry_point"), evaluate=evaluate,
        target=float(target), batch=batch, n_iterations=n_iterations, eval_every=eval_every, baseline="state",
        value_features=_start_state_features, greedy_returns=True, rollout_steps=200, criterion="first",
        score_name="upright fraction")


# ----------------------------------------------------------------------------- results file and verdict
def _num(v) -> float | str:
    """A float for JSON (±∞ and NaN as the strings "inf", "-inf", "nan", which ``float`` reads back)."""
    v = float(v)
    return v if np.isfinite(v) else repr(v)


def results_to_json(task: ComparisonTask, results: dict[str, "MethodResult"], protocol: dict | None = None) -> dict:
    """One task's results as plain JSON: the task's protocol (target, criterion, budget, batch, unit) and,
    per method, the hyper-parameters, the tuning table and every reported run (seed, the evaluations'
    env steps and scores, reached, diverged, final θ). :func:`results_from_json` reads it back."""
    return {
        "name": task.name, "target": task.target, "criterion": task.criterion, "hold": task.hold, "unit": task.unit,
        "rollout_steps": task.rollout_steps, "budget": task.to_units(_budget(task)).item(), "batch": task.batch,
        "score_name": task.score_name, "n_points": int(next(iter(results.values())).grid.size),
        "methods": {m: {"hyper": r.hyper, "protocol": dict(protocol or {}),
                        "tuning": [{"hyper": h, "reach": _num(s[0]), "final": _num(-s[1])} for h, s in r.tuning],
                        "runs": [{"seed": run.seed, "env_steps": [_num(v) for v in run.env_steps],
                                  "scores": [_num(v) for v in run.scores], "reached": run.reached,
                                  "diverged": run.diverged, "wall_time": run.wall_time,
                                  "theta": [_num(v) for v in run.theta]} for run in r.runs]}
                    for m, r in results.items()},
    }


def results_from_json(entry: dict) -> dict[str, "MethodResult"]:
    """``{method: MethodResult}`` from one task's :func:`results_to_json` entry (curves rebuilt on the
    same grid as :func:`compare`)."""
    per = float(entry["rollout_steps"] or 1)
    out = {}
    for m, d in entry["methods"].items():
        runs = [Run(m, r["seed"], dict(d["hyper"]), np.array([float(v) for v in r["env_steps"]]),
                    np.array([float(v) for v in r["scores"]]), r["reached"], r["diverged"], r["wall_time"],
                    np.array([float(v) for v in r["theta"]])) for r in d["runs"]]
        budget = max(r.env_steps[-1] for r in runs)
        grid_steps = np.linspace(0.0, budget, entry["n_points"])
        tuning = [(t["hyper"], (float(t["reach"]), -float(t["final"]))) for t in d["tuning"]]
        out[m] = MethodResult(m, dict(d["hyper"]), runs, grid_steps / per,
                              np.array([_curve(r, grid_steps) for r in runs]), per, tuning)
    return out


def lqr_conditioning(task) -> dict:
    """Why the natural gradient can help on an LQR: condition numbers at θ₀ = 0 and at θ* of the
    Hessian -∇²J (central differences of the closed-form gradient), of the trajectory Fisher matrix F
    and of F⁻¹(-∇²J) (the curvature the natural gradient sees; 1 would be Newton's)."""
    from . import lqr

    out = {}
    for label, th in (("theta0", np.zeros(task.n_params)), ("theta_star", lqr.optimal_theta(task))):
        h = central_differences(lambda t: lqr.return_gradient(task, t), th, 1e-6)
        neg_h = -0.5 * (h + h.T)
        f = lqr.fisher_matrix(task, th, "trajectory")
        ev = np.linalg.eigvalsh(neg_h)
        evn = np.real(np.linalg.eigvals(np.linalg.solve(f, neg_h)))
        out[label] = {"kappa_H": float(ev.max() / ev.min()) if ev.min() > 0 else np.inf,
                      "kappa_F": float(np.linalg.cond(f)),
                      "kappa_FinvH": float(evn.max() / evn.min()) if evn.min() > 0 else np.inf}
    return out


def direction_cosines(task: ComparisonTask, theta: np.ndarray | None = None, n_rollouts: int | None = None,
                      n_repeats: int = 30, n_reference: int = 1000, seed: int = 0,
                      reference: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Why eNAC and NPG differ at the comparison's batch size: the cosine between the reference natural
    gradient (NPG's direction from ``n_reference`` roll-outs, or ``reference``) and four directions from
    ``n_repeats`` batches of ``n_rollouts`` (default the task's batch) roll-outs at θ (default θ₀),
    each the product of a Fisher estimate and a gradient estimate from the same batch (lecture §3.4):

    * ``"NPG"``: ``F̂_step⁻¹ ĝ_GPOMDP`` — both factors from the N·T per-step scores ``s_ik = ∇log π(u_ik|x_ik)``
      (the comparison's NPG: state baseline, damping 1e-3);
    * ``"eNAC"``: the regression slope of the returns ``R_i`` on the score sums ``ψ_i = Σ_k s_ik`` (with the
      task's critic), i.e. ``Ĉov(ψ)⁻¹ Ĉov(ψ, R)`` — both factors from N trajectory-level sums;
    * ``"per-step Fisher, eNAC's gradient"``: ``F̂_step⁻¹ Ĉov(ψ, R)``;
    * ``"eNAC's Fisher, GPOMDP's gradient"``: ``Ĉov(ψ)⁻¹ ĝ_GPOMDP`` — one factor swapped each.

    Returns ``{name: (n_repeats,) cosines}``."""
    from .enac import enac
    from .likelihood_ratio import step_scores
    from .natural_gradient import natural_gradient, solve_fisher

    pol = task.policy
    theta = np.array(task.theta0 if theta is None else theta, dtype=float)
    n = task.batch if n_rollouts is None else count("n_rollouts", n_rollouts, 2)
    count("n_repeats", n_repeats)
    rng = np.random.default_rng(seed)

    def npg(traj):
        return natural_gradient(pol, theta, traj, "gpomdp", task.baseline, fisher_kind="per_step", normalize="trajectory",
                                damping=1e-3)

    if reference is None:
        reference = npg(task.make_sampler(rng, count("n_reference", n_reference, 2), False)(theta)).direction
    ref = real_array("reference", reference, shape=(pol.n_params,))

    def cos(d):
        return float(d @ ref / (np.linalg.norm(d) * np.linalg.norm(ref)))

    sample = task.make_sampler(rng, n, False)
    out: dict[str, list] = {"NPG": [], "eNAC": [], "per-step Fisher, eNAC's gradient": [], "eNAC's Fisher, GPOMDP's gradient": []}
    for _ in range(n_repeats):
        traj = sample(theta)
        est = npg(traj)
        psi = step_scores(pol, theta, traj).sum(axis=1)
        pc, rc = psi - psi.mean(axis=0), traj.returns - traj.returns.mean()
        cov_psi, cov_psi_r = pc.T @ pc / n, pc.T @ rc / n
        out["NPG"].append(cos(est.direction))
        out["eNAC"].append(cos(enac(pol, theta, traj, value_features=task.value_features).direction))
        out["per-step Fisher, eNAC's gradient"].append(cos(solve_fisher(est.fisher, cov_psi_r, damping=1e-3)))
        out["eNAC's Fisher, GPOMDP's gradient"].append(cos(np.linalg.lstsq(cov_psi, est.gradient, rcond=None)[0]))
    return {k: np.array(v) for k, v in out.items()}


def tuned_at_edge(grid: dict[str, Sequence], best: dict) -> list[str]:
    """The hyper-parameters whose tuned value is the smallest or largest of a grid with ≥ 2 values (the
    grid should then be widened)."""
    return [k for k, v in grid.items() if len(v) >= 2 and best.get(k) in (min(v), max(v))]


def verdict(results: dict[str, dict[str, "MethodResult"]]) -> dict:
    """The numbers the comparison's verdict quotes, per task key (``{key: {method: MethodResult}}``):
    per method the seeds that reached the target, the median and IQR of the budget to reach it and of
    the final score; per pair (NPG or eNAC against vanilla, FD, random search) the speed-up
    :func:`speedup`; the best method of every task (fewest seeds missing, then the smallest median
    budget, then the largest median final score). The benchmark prints it and notebook 08 quotes it: one function for both."""
    out = {}
    for key, res in results.items():
        per = {}
        for m, r in res.items():
            reach, fin = quantiles(r.reached, [25, 50, 75]), quantiles(r.finals, [25, 50, 75])
            per[m] = {"reached": int(np.isfinite(r.reached).sum()), "seeds": len(r.runs),
                      "reach_q": [float(v) for v in reach], "final_q": [float(v) for v in fin],
                      "fastest": float(np.min(r.reached))}
        ups = {}
        for fast in ("NPG", "eNAC"):
            for slow in ("vanilla", "finite differences", "random search"):
                if fast in res and slow in res:
                    ratio, bound = speedup(res, slow, fast)
                    ups[f"{slow}/{fast}"] = {"ratio": ratio, "lower_bound": bound}
        best = min(per, key=lambda m: (-per[m]["reached"], per[m]["reach_q"][1], -per[m]["final_q"][1]))
        out[key] = {"methods": per, "speedup": ups, "best": best}
    return out


RESULTS_FILE = pathlib.Path(__file__).resolve().parents[1] / "data" / "policy_gradient_comparison.json"


def load_results(path=RESULTS_FILE) -> tuple[dict, dict[str, dict[str, "MethodResult"]]]:
    """The benchmark's results file (``benchmarks/policy_gradient_comparison.py --out``): ``(entries,
    results)`` with ``entries[key]`` the task's JSON entry (protocol, facts) and ``results[key]`` its
    ``{method: MethodResult}``, for :func:`verdict` and the plots of notebook 08."""
    entries = json.loads(pathlib.Path(path).read_text())
    return entries, {k: results_from_json(e) for k, e in entries.items()}


def verdict_table(entries: dict, v: dict, hyper: bool = False) -> str:
    """The comparison table of every task in :func:`verdict` ``v`` (``entries``: the tasks' JSON entries,
    :func:`results_to_json`, for names, targets and units): per method the seeds that reached the target
    and the budget to reach it, median [IQR] (∞: the quartile's seed did not reach it), and the final
    score, median [IQR]; with ``hyper`` also the tuned hyper-parameters."""
    rows = []
    for key, ver in v.items():
        e = entries[key]
        crit = "first evaluation" if e["criterion"] == "first" else f"held for {e['hold']:.0%} of the budget"
        seeds = next(iter(e["methods"].values()))["protocol"].get("seeds", "?")
        rows.append(f"{e['name']}: {e['score_name']} ≥ {e['target']:g} ({crit}); budget {e['budget']:.0f} {e['unit']}, "
                    f"{e['batch']} roll-outs per iteration; seeds {seeds}; best: {ver['best']}")
        rows.append((f"  {'method':<19} {'reached':>7}  {'to reach, median [IQR] (' + e['unit'] + ')':<34} {'final, median [IQR]':<26}"
                     + (" hyper-parameters" if hyper else "")).rstrip())
        for m, d in ver["methods"].items():
            r, f = d["reach_q"], d["final_q"]
            reach = f"{_fmt(r[1], '{:.4g}')} [{_fmt(r[0], '{:.4g}')}, {_fmt(r[2], '{:.4g}')}]"
            final = f"{_fmt(f[1], '{:.3g}')} [{_fmt(f[0], '{:.3g}')}, {_fmt(f[2], '{:.3g}')}]"
            rows.append((f"  {m:<19} {d['reached']:>3}/{d['seeds']:<3}  {reach:<34} {final:<26}"
                         + (f" {e['methods'][m]['hyper']}" if hyper else "")).rstrip())
    return "\n".join(rows)
