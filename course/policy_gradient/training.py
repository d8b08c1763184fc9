"""One training loop for every estimator (lecture §3.1: ``θ_{h+1} = θ_h + α_h ∇J``).

The loop is ``θ ← θ + step_rule(h, estimate(θ), θ).delta``, where ``estimate`` is a plug-in
returning a :class:`~course.policy_gradient.trajectories.GradientEstimate` (finite differences,
REINFORCE or GPOMDP with a baseline, natural gradient) and ``step_rule`` turns it into an
:class:`Update` along the estimate's ascent direction d:

* :func:`constant_step` ``α_h = α``: with noisy gradients ``Σα_h² = ∞``, so the iterates do not
  converge but wander in a noise ball around the optimum whose size grows with α;
* :func:`robbins_monro_step` ``α_h = α₀ / (1 + h/τ)^κ``, ½ < κ ≤ 1: ``Σα_h = ∞`` (the steps can
  reach any optimum) and ``Σα_h² < ∞`` (the noise they add is summable), the conditions under which
  stochastic gradient ascent converges (Robbins & Monro 1951; lecture §3.1);
* :func:`normalized_step` (fixed length in parameter space), :func:`kl_step` (fixed predicted KL,
  lecture §3.4) and :func:`kl_line_search_step` (KL step, then backtracking until the sampled KL is
  ≤ ε and the importance-sampled improvement passes the Armijo test).

Everything is recorded per iteration in a :class:`TrainingHistory` for the notebooks to plot.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Literal

import numpy as np

from ..line_search import LineSearchResult
from ._validation import count, generator, number, option, real_array
from .finite_differences import KINDS, METHODS, finite_difference_gradient, perturbations
from .likelihood_ratio import Baseline, likelihood_ratio_gradient
from .natural_gradient import FISHER_KINDS, NORMALIZATIONS, SOLVERS, kl_line_search, kl_step_length, natural_gradient
from .policies import Policy
from .trajectories import GradientEstimate, Trajectories

__all__ = [
    "Update",
    "TrainingHistory",
    "train",
    "fd_estimator",
    "lr_estimator",
    "npg_estimator",
    "constant_step",
    "robbins_monro_step",
    "normalized_step",
    "kl_step",
    "kl_line_search_step",
]

Estimator = Callable[[np.ndarray], GradientEstimate]


@dataclass(frozen=True)
class Update:
    """What a step rule decided at one iteration: ``θ_{h+1} = θ_h + delta``, ``delta = step · d``.

    delta: the update δθ (length K).
    step: its length α along the estimate's ascent direction d (the line searches' ``step``).
    kl: the batch's sampled KL of the update, ``KL(π_θ ‖ π_{θ+δθ})`` (NaN if the estimate has no
        :attr:`~course.policy_gradient.trajectories.GradientEstimate.surrogate`).
    line_search: the KL line search's :class:`course.line_search.LineSearchResult`
        (:func:`kl_line_search_step` only; ``None`` otherwise, or when there was nothing to search).
    """

    delta: np.ndarray
    step: float
    kl: float = float("nan")
    line_search: LineSearchResult | None = None


StepRule = Callable[[int, GradientEstimate, np.ndarray], Update]


def _along(est: GradientEstimate, theta: np.ndarray, step: float, line_search: LineSearchResult | None = None) -> Update:
    """The update ``step · d`` along the estimate's ascent direction, with its sampled KL."""
    delta = step * est.ascent_direction
    kl = est.surrogate.kl(theta + delta) if est.surrogate is not None and np.all(np.isfinite(delta)) else float("nan")
    return Update(delta, float(step), kl, line_search)


@dataclass
class TrainingHistory:
    """Per-iteration record of :func:`train` (index h = 0 .. nit-1).

    thetas: ``nit + 1`` parameter vectors, ``thetas[h]`` is where estimate h was taken.
    batch_return: mean undiscounted return of the roll-outs at θ_h (NaN for FD estimators).
    eval_return: ``evaluate(θ_{h+1})`` after the update (NaN when not evaluated that iteration).
    env_steps: cumulative training transitions up to and including iteration h.
    grad_norm: ‖ĝ_h‖; update_norm: ‖δθ_h‖; step: α_h (δθ_h = α_h d_h); kl: the sampled KL of δθ_h;
    line_search: the KL line search's result per iteration (None for other step rules).
    wall_time: cumulative seconds of estimation and update (evaluation excluded).
    target: the ``target`` given to :func:`train`.
    success: the target was reached (with a target), or the run ended without diverging (without).
    diverged: the loop stopped because an update was not finite.
    message: why the loop stopped.
    """

    thetas: list = field(default_factory=list)
    batch_return: list = field(default_factory=list)
    eval_return: list = field(default_factory=list)
    env_steps: list = field(default_factory=list)
    grad_norm: list = field(default_factory=list)
    update_norm: list = field(default_factory=list)
    step: list = field(default_factory=list)
    kl: list = field(default_factory=list)
    line_search: list = field(default_factory=list)
    wall_time: list = field(default_factory=list)
    target: float | None = None
    success: bool = False
    diverged: bool = False
    message: str = ""

    @property
    def nit(self) -> int:
        """Iterations done (updates applied)."""
        return len(self.env_steps)

    @property
    def theta(self) -> np.ndarray:
        """The last iterate."""
        return np.asarray(self.thetas[-1])

    def steps_to_solve(self) -> int | None:
        """Training environment steps until the target was reached (None if it was not)."""
        return int(self.env_steps[-1]) if self.success and self.target is not None else None


def train(
    estimate: Estimator,
    theta0: np.ndarray,
    step_rule: StepRule,
    n_iterations: int,
    evaluate: Callable[[np.ndarray], float] | None = None,
    target: float | None = None,
    eval_every: int = 1,
    max_env_steps: int | None = None,
) -> TrainingHistory:
    """Policy-gradient ascent ``θ_{h+1} = θ_h + step_rule(h, ĝ(θ_h), θ_h).delta`` (lecture §3.1).

    Parameters
    ----------
    estimate
        ``θ -> GradientEstimate``, e.g. :func:`fd_estimator`, :func:`lr_estimator`, :func:`npg_estimator`.
    theta0
        Finite initial parameters, shape ``(K,)``.
    step_rule
        ``(h, estimate, θ) -> Update``, e.g. :func:`constant_step`, :func:`robbins_monro_step`,
        :func:`kl_step`, :func:`kl_line_search_step`.
    n_iterations
        At most this many iterations (≥ 1).
    evaluate, eval_every
        ``evaluate(θ)`` (e.g. the closed-form J, or 100 greedy episodes) is called after the update
        every ``eval_every ≥ 1`` iterations and after the last; its cost is neither counted in
        ``env_steps`` nor in ``wall_time``. It must not return NaN.
    target
        Stop once ``evaluate(θ) ≥ target`` (needs ``evaluate``).
    max_env_steps
        Stop once the training transitions reach this budget.

    Returns
    -------
    TrainingHistory
        Per-iteration record; ``success``, ``diverged`` and ``message`` say how the loop ended. A
        non-finite update stops the loop with ``diverged=True`` (θ is not moved to it).

    Examples
    --------
    The natural gradient with a KL line search on the LQR, 100 roll-outs per iteration, from θ = 0 to
    within 2 % of the optimal return J*, every step's sampled KL within ε = 0.2:

    >>> import numpy as np
    >>> from course.policy_gradient import lqr
    >>> from course.policy_gradient.rollouts import make_sampler
    >>> task = lqr.default_lqr()
    >>> sample = make_sampler(task, task.policy, np.random.default_rng(0), n_rollouts=100)
    >>> gap = lambda th: (lqr.expected_return(task, th) - lqr.optimal_return(task)) / abs(lqr.optimal_return(task))
    >>> hist = train(npg_estimator(sample, task.policy), np.zeros(2), kl_line_search_step(0.2), 100,
    ...              evaluate=gap, target=-0.02)
    >>> hist.success, hist.nit, hist.message
    (True, 35, 'target reached: evaluate(θ) = -0.0163 ≥ -0.02')
    >>> bool(max(hist.kl) <= 0.2), hist.env_steps[-1]
    (True, 70000)
    """
    theta = real_array("theta0", theta0)
    if theta.ndim != 1:
        raise ValueError(f"theta0 must be a 1-D parameter vector, got shape {theta.shape}")
    n_iterations = count("n_iterations", n_iterations)
    eval_every = count("eval_every", eval_every)
    max_env_steps = None if max_env_steps is None else count("max_env_steps", max_env_steps)
    if target is not None:
        target = number("target", target)
        if evaluate is None:
            raise ValueError("a target needs evaluate (the function whose value is compared with it)")
    hist = TrainingHistory(thetas=[theta.copy()], target=target)
    steps, clock = 0, 0.0
    for h in range(n_iterations):
        t0 = time.perf_counter()
        est = estimate(theta)
        if not isinstance(est, GradientEstimate):
            raise TypeError(f"estimate(θ) must return a GradientEstimate, got {type(est).__name__}")
        upd = step_rule(h, est, theta)
        if not isinstance(upd, Update):
            raise TypeError(f"step_rule must return an Update (see constant_step), got {type(upd).__name__}")
        if not np.all(np.isfinite(upd.delta)):
            hist.diverged = True
            hist.message = (f"diverged at iteration {h}: the update is not finite (‖ĝ‖ = {np.linalg.norm(est.gradient):.3g}, "
                            f"step {upd.step:.3g}); θ stays at its last finite value")
            break
        theta = theta + upd.delta
        clock += time.perf_counter() - t0
        steps += est.n_env_steps
        hist.thetas.append(theta.copy())
        hist.batch_return.append(est.mean_return)
        hist.env_steps.append(steps)
        hist.grad_norm.append(float(np.linalg.norm(est.gradient)))
        hist.update_norm.append(float(np.linalg.norm(upd.delta)))
        hist.step.append(upd.step)
        hist.kl.append(upd.kl)
        hist.line_search.append(upd.line_search)
        hist.wall_time.append(clock)
        value = float("nan")
        if evaluate is not None and ((h + 1) % eval_every == 0 or h == n_iterations - 1):
            value = float(evaluate(theta))
            if np.isnan(value):
                raise ValueError(f"evaluate(θ) returned NaN at iteration {h} (θ = {theta})")
        hist.eval_return.append(value)
        if target is not None and value >= target:
            hist.success, hist.message = True, f"target reached: evaluate(θ) = {value:.3g} ≥ {target:g}"
            return hist
        if max_env_steps is not None and steps >= max_env_steps:
            hist.message = f"max_env_steps reached: {steps} ≥ {max_env_steps}"
            break
    else:
        hist.message = f"n_iterations done: {n_iterations}"
    hist.success = not hist.diverged and target is None
    return hist


# ----------------------------------------------------------------------------- estimator plug-ins
def fd_estimator(
    evaluate: Callable[[np.ndarray], "Trajectories | float"],
    n_params: int,
    rng: np.random.Generator,
    scale: float | np.ndarray = 0.1,
    n_perturbations: int | None = None,
    method: Literal["forward", "central"] = "central",
    kind: Literal["gaussian", "rademacher", "antithetic", "coordinate"] = "gaussian",
) -> Estimator:
    """Finite-difference regression (lecture §3.2) with fresh perturbations every iteration:
    :func:`~course.policy_gradient.finite_differences.perturbations` and
    :func:`~course.policy_gradient.finite_differences.finite_difference_gradient`. Forward differences
    need one-sided perturbations (``kind="gaussian"`` or ``"rademacher"``)."""
    n_params = count("n_params", n_params)
    generator(rng)
    option("method", method, METHODS)
    option("kind", kind, KINDS)
    if method == "forward" and kind in ("antithetic", "coordinate"):
        raise ValueError(f"forward differences with kind={kind!r} (± pairs, ΔΘᵀ1 = 0) would be central differences in "
                         "disguise: J_ref cancels from the regression. Use kind='gaussian', or method='central'")

    def estimate(theta: np.ndarray) -> GradientEstimate:
        d = perturbations(n_params, rng, scale=scale, n_perturbations=n_perturbations, kind=kind)
        return finite_difference_gradient(evaluate, theta, d, method=method)
    return estimate


def lr_estimator(
    sample: Callable[[np.ndarray], Trajectories],
    policy: Policy,
    method: Literal["reinforce", "gpomdp"] = "gpomdp",
    baseline: Baseline = "optimal",
) -> Estimator:
    """Vanilla likelihood-ratio gradient (lecture §3.3) from one batch ``sample(θ)`` per iteration."""
    option("method", method, ("reinforce", "gpomdp"))
    return lambda theta: likelihood_ratio_gradient(policy, theta, sample(theta), method=method, baseline=baseline)


def npg_estimator(
    sample: Callable[[np.ndarray], Trajectories],
    policy: Policy,
    method: Literal["reinforce", "gpomdp"] = "gpomdp",
    baseline: Baseline = "optimal",
    fisher_kind: Literal["trajectory", "per_step", "policy"] = "per_step",
    normalize: Literal["trajectory", "step"] = "trajectory",
    damping: float = 1e-3,
    solver: Literal["cholesky", "cg", "pinv"] = "cholesky",
    floor: float = 0.0,
) -> Estimator:
    """Natural gradient ``F̂⁻¹ĝ`` (lecture §3.4) from one batch per iteration:
    :func:`~course.policy_gradient.natural_gradient.natural_gradient`."""
    option("method", method, ("reinforce", "gpomdp"))
    option("fisher_kind", fisher_kind, FISHER_KINDS)
    option("normalize", normalize, NORMALIZATIONS)
    option("solver", solver, SOLVERS)
    number("damping", damping, 0.0)
    number("floor", floor, 0.0)
    return lambda theta: natural_gradient(policy, theta, sample(theta), method=method, baseline=baseline,
                                          fisher_kind=fisher_kind, normalize=normalize, damping=damping, solver=solver,
                                          floor=floor)


# ----------------------------------------------------------------------------- step rules
def constant_step(step: float) -> StepRule:
    """``δθ_h = α d_h`` with a constant ``α = step > 0`` (d the estimate's ascent direction).

    ``Σα² = ∞``: under gradient noise the iterates settle into a noise floor around the optimum, of a
    size that grows with α, rather than converging (compare :func:`robbins_monro_step`).
    """
    step = number("step", step, 0.0, low_open=True)
    return lambda h, est, theta: _along(est, theta, step)


def robbins_monro_step(step0: float, tau: float = 10.0, power: float = 1.0) -> StepRule:
    """``δθ_h = α_h d_h`` with the Robbins–Monro schedule ``α_h = α₀ / (1 + h/τ)^κ`` (lecture §3.1).

    ``α₀ = step0 > 0``, ``τ = tau > 0`` iterations at about the initial step, ``κ = power ∈ (½, 1]``:
    then ``Σ_h α_h = ∞`` (κ ≤ 1) and ``Σ_h α_h² < ∞`` (κ > ½), the conditions under which stochastic
    gradient ascent converges to a stationary point (typically a local maximum) of J.
    """
    step0 = number("step0", step0, 0.0, low_open=True)
    tau = number("tau", tau, 0.0, low_open=True)
    power = number("power (κ, for Σα = ∞ and Σα² < ∞)", power, 0.5, 1.0, low_open=True)
    return lambda h, est, theta: _along(est, theta, step0 / (1.0 + h / tau) ** power)


def normalized_step(length: float) -> StepRule:
    """``δθ = length · d / ‖d‖`` (fixed step length in parameter space); ``d = 0`` gives no step, and a
    non-finite d a non-finite update (the loop then reports divergence, rather than stalling)."""
    length = number("length", length, 0.0, low_open=True)

    def rule(h, est, theta):
        n = float(np.linalg.norm(est.ascent_direction))
        return _along(est, theta, 0.0 if n == 0 else length / n)
    return rule


def kl_step(epsilon: float) -> StepRule:
    """``δθ = sqrt(2ε / gᵀF⁻¹g) F⁻¹g`` (lecture §3.4): the *predicted* KL ``½δθᵀFδθ`` of the step is ε."""
    number("epsilon (the KL bound)", epsilon, 0.0, low_open=True)
    return lambda h, est, theta: _along(est, theta, kl_step_length(est.gradient, est.ascent_direction, epsilon))


def kl_line_search_step(epsilon: float, shrink: float = 0.8, c1: float = 1e-4, max_evaluations: int = 10) -> StepRule:
    """:func:`kl_step`, then backtracking until the *sampled* KL of the step is ≤ ε and the
    importance-sampled improvement passes the Armijo test
    (:func:`~course.policy_gradient.natural_gradient.kl_line_search`); no step if none passes within
    ``max_evaluations``. Needs an estimate with a surrogate (:func:`npg_estimator`)."""
    number("epsilon (the KL bound)", epsilon, 0.0, low_open=True)
    number("shrink", shrink, 0.0, 1.0, low_open=True, high_open=True)
    number("c1", c1, 0.0, 1.0, low_open=True, high_open=True)
    count("max_evaluations", max_evaluations)

    def rule(h, est, theta):
        res = kl_line_search(est, theta, epsilon, shrink=shrink, c1=c1, max_evaluations=max_evaluations)
        return _along(est, theta, res.step if res is not None and res.success else 0.0, res)
    return rule
