"""Natural policy gradients (lecture §3.4).

``d_KL(p_θ, p_{θ+δθ}) ≈ ½ δθᵀ F_θ δθ`` with the Fisher matrix
``F_θ = ∫ p_θ(τ) ∇log p_θ(τ) ∇log p_θ(τ)ᵀ dτ``. Maximising ``δθᵀ∇J`` subject to ``½ δθᵀFδθ = ε``
gives ``δθ = sqrt(2ε / gᵀF⁻¹g) F⁻¹g``: the steepest-ascent direction in the metric of the
trajectory distribution, invariant to how the policy is parameterised.

The inverse is "numerically brittle": F is estimated from samples and may be singular (e.g. the
redundant softmax parameterisation), so :func:`solve_fisher` solves the Tikhonov-regularised system
``(F + λ·mean(diag F)·I) d = g``, or gives the minimum-norm solution, and refuses a singular system
rather than returning a huge null-space component. The step length ``α = sqrt(2ε/gᵀF⁻¹g)`` rests on
the quadratic model of the KL; :func:`kl_line_search` checks it on the batch: backtracking
(:func:`course.line_search.backtracking_armijo`, the line search of §2.2) with the Armijo condition on
the importance-sampled improvement and the acceptance hook "sampled KL ≤ ε".
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable, Literal

import numpy as np
import scipy  # scipy.linalg, scipy.sparse.linalg are imported on first use (scipy's own lazy subpackages)

from ..line_search import LineSearchResult, backtracking_armijo
from ._validation import count, number, option, real_array
from .likelihood_ratio import Baseline, likelihood_ratio_gradient, step_scores
from .policies import Policy
from .trajectories import GradientEstimate, Trajectories, rewards_to_go

__all__ = [
    "estimate_fisher",
    "solve_fisher",
    "kl_step_length",
    "Surrogate",
    "batch_surrogate",
    "kl_line_search",
    "natural_gradient",
]

FISHER_KINDS = ("trajectory", "per_step", "policy")
NORMALIZATIONS = ("trajectory", "step")
SOLVERS = ("cholesky", "cg", "pinv")
ROUND_OFF = 1e-9  # kl_line_search's first trial: the KL step, this much (relatively) inside the bound


def estimate_fisher(
    policy: Policy,
    theta: np.ndarray,
    traj: Trajectories,
    kind: Literal["trajectory", "per_step", "policy"] = "per_step",
    normalize: Literal["trajectory", "step"] = "trajectory",
    scores: np.ndarray | None = None,
) -> np.ndarray:
    """Sample estimate of the trajectory Fisher matrix (lecture §3.4).

    * ``"trajectory"``: ``⟨(Σ_k ∇log π_k)(Σ_k ∇log π_k)ᵀ⟩``, the definition;
    * ``"per_step"``: ``⟨Σ_k ∇log π_k ∇log π_kᵀ⟩``, the same expectation (cross terms have mean 0),
      lower variance;
    * ``"policy"``: ``⟨Σ_k F_π(x_k)⟩`` with the policy's exact per-state Fisher (expectation over the
      action taken analytically).

    ``normalize="trajectory"`` averages over roll-outs (the Fisher of p_θ(τ)); ``"step"`` divides by the
    number of real steps instead (the per-step average Fisher; same direction, different ε scale).
    ``scores``: the batch's :func:`~course.policy_gradient.likelihood_ratio.step_scores`, if computed.
    """
    option("kind", kind, FISHER_KINDS)
    option("normalize", normalize, NORMALIZATIONS)
    if kind == "policy":
        keep = traj.masks.reshape(-1) > 0
        states = traj.states.reshape((-1,) + traj.states.shape[2:])[keep]
        f = policy.fisher(theta, states) * len(states)
    else:
        s = step_scores(policy, theta, traj) if scores is None else scores
        flat = s.sum(axis=1) if kind == "trajectory" else s.reshape(-1, s.shape[-1])
        f = flat.T @ flat
    return f / (traj.n_rollouts if normalize == "trajectory" else traj.n_steps)


def solve_fisher(
    fisher: np.ndarray,
    gradient: np.ndarray,
    damping: float = 1e-3,
    method: Literal["cholesky", "cg", "pinv"] = "cholesky",
    floor: float = 0.0,
) -> np.ndarray:
    """Natural direction ``d = (F + λ̄ I)⁻¹ g`` with ``λ̄ = damping · mean(diag F) + floor`` (Tikhonov).

    The absolute ``floor`` keeps the step bounded when F itself collapses (a nearly deterministic
    policy has F → 0, and ``F⁻¹g`` with the KL step length would then explode).

    * ``"cholesky"``: ``scipy.linalg.solve`` with ``assume_a="pos"``;
    * ``"cg"``: conjugate gradients on the damped system (the method of large policies, where only
      products Fv are affordable; here the matrix is at hand and its eigenvalues are checked first);
    * ``"pinv"``: the minimum-norm solution ``F⁺g``, eigenvalues below ``damping · max eig``
      discarded (no Tikhonov shift): the natural gradient of a redundant parameterisation (softmax),
      ``d = 0`` for ``F = 0``.

    With ``"cholesky"`` or ``"cg"`` a damped matrix that is numerically singular (smallest eigenvalue
    below ``K·eps`` times the largest, as in ``numpy.linalg.matrix_rank``) — e.g. ``damping=0`` on the
    softmax Fisher, or ``F = 0`` — raises ``ValueError``: ``F⁻¹g`` does not exist there, and a solver
    would return round-off amplified by 1e12 or NaN. Use ``damping > 0``, ``floor > 0`` or ``"pinv"``.
    """
    g = real_array("gradient", gradient)
    if g.ndim != 1:
        raise ValueError(f"gradient must be a vector, got shape {g.shape}")
    k = g.shape[0]
    f = real_array("fisher", fisher, (k, k))
    damping = number("damping", damping, 0.0)
    floor = number("floor", floor, 0.0)
    option("method", method, SOLVERS)
    f = 0.5 * (f + f.T)
    if method == "pinv":
        return np.linalg.pinv(f, rcond=max(damping, 1e-15), hermitian=True) @ g
    shift = damping * float(np.mean(np.diag(f))) + floor
    fd = f + shift * np.eye(k)
    ev = np.linalg.eigvalsh(fd)
    top = float(np.abs(ev).max())
    if ev.min() < -1e-6 * top:
        raise ValueError(f"the damped Fisher matrix is not positive definite (eigenvalue {ev.min():.3g}); increase damping")
    if not ev.min() > k * np.finfo(float).eps * top:
        raise ValueError(f"the {'damped ' if shift > 0 else ''}Fisher matrix is singular (eigenvalues {ev.min():.3g} … "
                         f"{top:.3g}): F⁻¹g does not exist. Use damping > 0 (Tikhonov), floor > 0, or "
                         "method='pinv' (the minimum-norm natural gradient)")
    if method == "cholesky":
        return scipy.linalg.solve(fd, g, assume_a="pos")
    d, info = scipy.sparse.linalg.cg(fd, g, rtol=1e-10, maxiter=10 * k)
    if info != 0 or not np.all(np.isfinite(d)):
        raise ValueError(f"conjugate gradients did not converge on the Fisher system (info={info}); use method='cholesky'")
    return d


def kl_step_length(gradient: np.ndarray, direction: np.ndarray, epsilon: float) -> float:
    """``α = sqrt(2ε / gᵀd)`` so that ``½ (αd)ᵀF(αd) = ε`` for ``d = F⁻¹g`` (lecture §3.4); 0 if ``g = 0``.

    ``gᵀd = gᵀF⁻¹g`` must be finite and ≥ 0 (F positive definite); otherwise ``ValueError``.
    """
    epsilon = number("epsilon (the KL bound)", epsilon, 0.0, low_open=True)
    q = float(np.dot(real_array("gradient", gradient, finite=False), real_array("direction", direction, finite=False)))
    if not np.isfinite(q):
        raise ValueError(f"gᵀF⁻¹g = {q} is not finite: the gradient or the natural direction contains NaN or inf")
    if q < 0:
        raise ValueError(f"gᵀF⁻¹g = {q:.3g} < 0: the direction is not an ascent direction (is F positive definite?)")
    return float(np.sqrt(2.0 * epsilon / q)) if q > 0 else 0.0


@dataclass(frozen=True)
class Surrogate:
    """What one batch at θ predicts about a step to θ' (lecture §3.4), for :func:`kl_line_search`.

    kl: ``θ' ↦`` sampled KL ``Σ_k KL(π_θ(·|x_k) ‖ π_θ'(·|x_k))``, averaged per roll-out
        (``normalize="trajectory"``) or per step (``"step"``), the quantity ``½δθᵀFδθ`` approximates
        with the Fisher matrix of the same normalisation.
    improvement: ``θ' ↦`` importance-sampled improvement of the return,
        ``⟨Σ_k (π_θ'(u_k|x_k)/π_θ(u_k|x_k) - 1)(G_k - b_k)⟩`` with the reward-to-go ``G_k`` and its
        batch mean ``b_k`` at step k; 0 at θ' = θ, slope the GPOMDP gradient there.
    """

    kl: Callable[[np.ndarray], float]
    improvement: Callable[[np.ndarray], float]


def batch_surrogate(policy: Policy, theta: np.ndarray, traj: Trajectories,
                    normalize: Literal["trajectory", "step"] = "trajectory") -> Surrogate:
    """The :class:`Surrogate` of the batch ``traj`` sampled at θ."""
    keep = traj.masks > 0
    denom = traj.n_rollouts if option("normalize", normalize, NORMALIZATIONS) == "trajectory" else traj.n_steps
    logp_old = policy.log_prob(theta, traj.states, traj.actions)
    g = rewards_to_go(traj.rewards, traj.masks, traj.gamma)
    adv = (g - np.sum(g * keep, axis=0) / np.maximum(keep.sum(axis=0), 1)) * keep

    def kl(theta_new: np.ndarray) -> float:
        return float(np.sum(policy.kl(theta, theta_new, traj.states) * keep) / denom)

    def improvement(theta_new: np.ndarray) -> float:
        ratio = np.exp(np.clip(policy.log_prob(theta_new, traj.states, traj.actions) - logp_old, -50, 50))
        return float(np.sum((ratio - 1.0) * adv) / traj.n_rollouts)

    return Surrogate(kl, improvement)


def kl_line_search(
    estimate: GradientEstimate,
    theta: np.ndarray,
    epsilon: float,
    shrink: float = 0.8,
    c1: float = 1e-4,
    max_evaluations: int = 10,
) -> LineSearchResult | None:
    """Backtracking along ``d = F⁻¹g`` from the KL step ``α₀ = sqrt(2ε/gᵀd)`` (lecture §3.4, with the
    line search of §2.2): ``α = α₀, shrink·α₀, …`` until

        Armijo on the importance-sampled improvement:  improvement(θ + αd) ≥ c1 · α · gᵀd,
        acceptance hook (the trust region):             sampled KL(θ, θ + αd) ≤ ε,

    by :func:`course.line_search.backtracking_armijo` on ``φ(α) = -improvement(θ + αd)``. Every
    accepted step keeps the batch's sampled KL within ε, whatever the quadratic model predicted.
    ``shrink=0.8`` as in Spinning Up's TRPO. The first trial is the KL step shortened by a relative
    ``1e-9`` (``ROUND_OFF``): where the KL is exactly ½δᵀFδ (a Gaussian policy's mean parameters, the
    exact F), the KL step lies *on* the bound, and round-off alone would otherwise decide whether it
    passes ``KL ≤ ε``. Returns the line search result (``step`` = α; if
    ``success`` is False, no step is acceptable and the caller should not move), or ``None`` when
    ``g = 0`` (no ascent direction, no search). ``estimate`` needs a ``surrogate`` (e.g. from
    :func:`natural_gradient`).
    """
    if not isinstance(estimate.surrogate, Surrogate):
        raise ValueError("the KL line search needs an estimate with a surrogate (the natural_gradient estimator gives one)")
    theta = real_array("theta", theta)
    d = estimate.ascent_direction
    a0 = kl_step_length(estimate.gradient, d, epsilon)
    if a0 == 0.0:
        return None
    sur = estimate.surrogate
    return backtracking_armijo(lambda a: -sur.improvement(theta + a * d), 0.0, -float(np.dot(estimate.gradient, d)),
                               step0=a0 * (1.0 - ROUND_OFF), shrink=shrink, c1=c1, max_evaluations=count("max_evaluations", max_evaluations),
                               accept=lambda a, value: sur.kl(theta + a * d) <= epsilon)


def natural_gradient(
    policy: Policy,
    theta: np.ndarray,
    traj: Trajectories,
    method: Literal["reinforce", "gpomdp"] = "gpomdp",
    baseline: Baseline = "optimal",
    fisher_kind: Literal["trajectory", "per_step", "policy"] = "per_step",
    normalize: Literal["trajectory", "step"] = "trajectory",
    damping: float = 1e-3,
    solver: Literal["cholesky", "cg", "pinv"] = "cholesky",
    floor: float = 0.0,
) -> GradientEstimate:
    """Natural gradient ``F̂⁻¹ĝ`` from one batch of roll-outs at θ (lecture §3.4).

    Parameters
    ----------
    policy, theta, traj
        The policy, its parameters, and a batch sampled with them.
    method, baseline
        The vanilla gradient ĝ: :func:`~course.policy_gradient.likelihood_ratio.likelihood_ratio_gradient`.
    fisher_kind, normalize
        The Fisher estimate F̂: :func:`estimate_fisher` (the step scores are computed once for both).
    damping, solver, floor
        The regularised solve: :func:`solve_fisher`.

    Returns
    -------
    GradientEstimate
        ``gradient`` ĝ (with its standard error), ``direction`` F̂⁻¹ĝ, ``fisher`` F̂, and the batch's
        ``surrogate`` (sampled KL and importance-sampled improvement) for :func:`kl_line_search`.

    Examples
    --------
    On the LQR re-scaled to be ill-conditioned (κ(F) ≈ 900 at θ = 0), 1000 roll-outs give nearly the
    closed-form natural direction F⁻¹∇J, compared in the Fisher metric the step is measured in:

    >>> import numpy as np
    >>> from course.policy_gradient import lqr
    >>> task, theta = lqr.ill_conditioned_lqr(), np.zeros(2)
    >>> est = natural_gradient(task.policy, theta, lqr.simulate(task, theta, 1000, np.random.default_rng(0)))
    >>> F = lqr.fisher_matrix(task, theta)
    >>> exact = np.linalg.solve(F, lqr.return_gradient(task, theta))
    >>> d = est.direction
    >>> round(float(d @ F @ exact / np.sqrt((d @ F @ d) * (exact @ F @ exact))), 3)
    0.995
    >>> damped = est.fisher + 1e-3 * np.mean(np.diag(est.fisher)) * np.eye(2)      # damping=1e-3
    >>> bool(np.allclose(d, np.linalg.solve(damped, est.gradient)))
    True
    """
    scores = step_scores(policy, theta, traj)
    est = likelihood_ratio_gradient(policy, theta, traj, method=method, baseline=baseline, scores=scores)
    f = estimate_fisher(policy, theta, traj, kind=fisher_kind, normalize=normalize, scores=scores)
    d = solve_fisher(f, est.gradient, damping=damping, method=solver, floor=floor)
    return dataclasses.replace(est, direction=d, fisher=f, surrogate=batch_surrogate(policy, theta, traj, normalize),
                               info={**est.info, "estimator": f"npg-{method}"})
