"""Episodic Natural Actor-Critic: the natural gradient by regression (lecture §3.4; Peters & Schaal 2008).

Compatible function approximation: with the roll-out's summed score ``ψ(τ) = Σ_k ∇_θ log π_θ(u_k|x_k)``
the return is regressed on ``[ψ(τ), 1]``,

    r(τ_i) ≈ ψ(τ_i)ᵀ w + J,        i = 1 … N           (least squares, optionally ridge on w),

and the slope ``w`` *is* the natural gradient: the least-squares normal equations give
``w = Ĉov(ψ)⁻¹ Ĉov(ψ, r)``, and since ``E[ψ] = 0``, ``E[ψψᵀ] = F`` (the trajectory Fisher matrix) and
``E[ψ r] = ∇J`` (the likelihood-ratio identity of §3.3), ``w → F⁻¹∇J`` as N grows — without forming or
inverting F. The intercept ``J`` is the critic: an estimate of the expected return, i.e. the baseline.
The estimate is consistent, not unbiased: like any ratio of sample moments it has an O(1/N) bias,
small against its O(N^{-1/2}) spread (tests/policy_gradient/test_enac.py measures both on the LQR).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .likelihood_ratio import step_scores
from ._validation import number, real_array
from .natural_gradient import batch_surrogate
from .policies import Policy
from .trajectories import GradientEstimate, Trajectories

__all__ = ["ENACRegression", "enac_regression", "enac", "enac_estimator"]


@dataclass(frozen=True)
class ENACRegression:
    """Result of :func:`enac_regression`.

    natural_gradient: the slope ``w ≈ F⁻¹∇J`` (length K).
    value: the critic's mean value ``Ĵ = ⟨b_i⟩``, an estimate of the expected return.
    baselines: ``(N,)`` the fitted ``b_i = J + v·φ(x₀,i)`` (= Ĵ for every roll-out without value features).
    gradient: ``⟨ψ (r - b)⟩``, the REINFORCE gradient with that baseline; without ridge it equals
        ``F̂ w`` with the uncentred empirical Fisher ``F̂ = ⟨ψψᵀ⟩`` (the residual is orthogonal to ψ), so
        ``gradientᵀ w = wᵀF̂w ≥ 0``.
    direction_cov: heteroscedasticity-robust (sandwich, HC0) covariance of ``w``, ``(K, K)``.
    residual_std: standard deviation of the regression residuals ``r - ψᵀw - b``.
    """

    natural_gradient: np.ndarray
    value: float
    baselines: np.ndarray
    gradient: np.ndarray
    direction_cov: np.ndarray
    residual_std: float


def enac_regression(score_sums: np.ndarray, returns: np.ndarray, ridge: float = 0.0,
                    value_features: np.ndarray | None = None) -> ENACRegression:
    """Least-squares fit ``r_i ≈ ψ_iᵀ w + J (+ φ(x₀,i)ᵀ v)`` (Peters & Schaal 2008, episodic NAC).

    ``score_sums``: ``(N, K)``, one ``ψ_i = Σ_k ∇log π(u_k|x_k)`` per roll-out; ``returns``: ``(N,)``;
    ``value_features``: optional ``(N, p)`` features of each roll-out's start state for the critic
    (see :func:`enac`). The intercept is removed by centring (the same fit as the column of ones);
    ``ridge = λ`` adds ``λ · mean(diag Ĉov ψ) · ‖w‖²`` to the least-squares objective (intercept and
    ``v`` are not penalised). Without ridge, a rank-deficient design (e.g. the redundant softmax
    parameterisation) gives the minimum-norm solution (numpy.linalg.lstsq).

    Examples
    --------
    Returns that are exactly linear in the scores give back the slope and the intercept:

    >>> rng = np.random.default_rng(0)
    >>> psi = rng.standard_normal((50, 2))
    >>> fit = enac_regression(psi, psi @ np.array([1.0, -2.0]) + 3.0)
    >>> fit.natural_gradient.round(6), round(fit.value, 6)
    (array([ 1., -2.]), 3.0)
    """
    psi = real_array("score_sums", score_sums)
    if psi.ndim != 2:
        raise ValueError(f"score_sums must be (N, K), one summed score per roll-out, got shape {psi.shape}")
    n, k = psi.shape
    r = real_array("returns", returns, shape=(n,))
    v = np.zeros((n, 0)) if value_features is None else real_array("value_features", value_features)
    if v.ndim != 2 or v.shape[0] != n:
        raise ValueError(f"value_features must be (N, p) with N = {n} roll-outs, got shape {v.shape}")
    ridge = number("ridge", ridge, 0.0)
    p = k + v.shape[1]
    if n < p + 2:
        raise ValueError(f"the regression on [ψ, 1, value features] needs at least {p + 2} roll-outs "
                         f"({k} scores + {v.shape[1]} value features + intercept + 1), got {n}")
    x = np.concatenate([psi, v], axis=1)
    xc, rc = x - x.mean(axis=0), r - r.mean()
    gram = xc.T @ xc
    penalty = np.zeros((p, p))
    penalty[np.arange(k), np.arange(k)] = ridge * float(np.mean(np.diag(gram)[:k]))
    if ridge > 0:
        coef = np.linalg.solve(gram + penalty, xc.T @ rc)
    else:
        coef = np.linalg.lstsq(xc, rc, rcond=None)[0]
    w = coef[:k]
    resid = rc - xc @ coef
    baselines = r - resid - psi @ w
    bread = np.linalg.pinv(gram + penalty, hermitian=True)
    cov = bread @ ((xc * resid[:, None] ** 2).T @ xc) @ bread
    gradient = psi.T @ (r - baselines) / n
    return ENACRegression(w, float(baselines.mean()), baselines, gradient, cov[:k, :k], float(resid.std(ddof=p + 1)))


def enac(policy: Policy, theta: np.ndarray, traj: Trajectories, ridge: float = 0.0,
         value_features: Callable[[np.ndarray], np.ndarray] | None = None) -> GradientEstimate:
    """Episodic Natural Actor-Critic estimate from one batch at θ (lecture §3.4).

    ``direction`` is the natural gradient ``w`` of :func:`enac_regression` (on the batch's discounted
    returns), ``gradient`` the vanilla gradient with the fitted baseline, so
    :func:`~course.policy_gradient.training.kl_step` gives the step whose predicted KL per roll-out
    is ε (``½ (αw)ᵀF̂(αw) = ε``); its ``surrogate``
    (:func:`~course.policy_gradient.natural_gradient.batch_surrogate`) allows
    :func:`~course.policy_gradient.training.kl_line_search_step`. F is not formed (``fisher`` is None).

    The critic: Peters & Schaal sum the Bellman equation ``Q(x,u) = r + V(x')`` along a roll-out; the
    values telescope, leaving ``r(τ) ≈ ψ(τ)ᵀw + V(x₀)``. With one start state ``V(x₀) = J`` is the
    constant column. With random start states (the LQR's ``x₀ ~ N(0, Σ₀)``) ``value_features(x₀)``
    (e.g. :func:`~course.policy_gradient.features.quadratic_features`, since the LQR's value is
    quadratic) lets the critic fit ``V(x₀)``; ψ is uncorrelated with any function of x₀
    (``E[ψ | x₀] = 0``), so the slope still converges to ``F⁻¹∇J``, with far less variance.

    Discounted returns (γ < 1): Peters & Schaal's telescoping sum weights the scores by γᵏ; here ψ is
    the undiscounted sum, so the normal equations give ``E[ψψᵀ] = F`` (the *trajectory* Fisher, whose
    quadratic form is the trajectory KL that :func:`~course.policy_gradient.training.kl_step` bounds)
    and ``E[ψ(r − V(x₀))] = ∇J_γ`` (scores never correlate with earlier rewards): the slope is
    ``F⁻¹∇J_γ``, the direction NPG estimates, for any γ.

    Examples
    --------
    On the LQR, 1000 roll-outs give the closed-form natural gradient ``F⁻¹∇J`` to within 1 %:

    >>> from course.policy_gradient import lqr
    >>> from course.policy_gradient.features import quadratic_features
    >>> task, theta = lqr.default_lqr(), np.array([-0.4, -1.2])
    >>> batch = lqr.simulate(task, theta, 1000, np.random.default_rng(0))
    >>> est = enac(task.policy, theta, batch, value_features=quadratic_features)
    >>> w = np.linalg.solve(lqr.fisher_matrix(task, theta, "trajectory"), lqr.return_gradient(task, theta))
    >>> bool(np.linalg.norm(est.direction - w) < 0.01 * np.linalg.norm(w))
    True
    """
    if not isinstance(traj, Trajectories):
        raise ValueError(f"traj must be a Trajectories batch sampled at theta, got {type(traj).__name__}")
    psi = step_scores(policy, theta, traj).sum(axis=1)
    feats = None if value_features is None else value_features(traj.states[:, 0])
    fit = enac_regression(psi, traj.returns, ridge, feats)
    stderr = (psi * (traj.returns - fit.baselines)[:, None]).std(axis=0, ddof=1) / np.sqrt(traj.n_rollouts)
    return GradientEstimate(fit.gradient, stderr, direction=fit.natural_gradient, n_env_steps=traj.n_steps,
                            mean_return=float(traj.undiscounted_returns.mean()),
                            surrogate=batch_surrogate(policy, theta, traj, "trajectory"),
                            info={"estimator": "enac", "baseline": fit.value, "direction_cov": fit.direction_cov,
                                  "residual_std": fit.residual_std})


def enac_estimator(sample: Callable[[np.ndarray], Trajectories], policy: Policy, ridge: float = 0.0,
                   value_features: Callable[[np.ndarray], np.ndarray] | None = None):
    """eNAC plug-in for :func:`~course.policy_gradient.training.train`: one batch ``sample(θ)`` per iteration
    (e.g. from :func:`~course.policy_gradient.rollouts.make_sampler`).

    Examples
    --------
    KL steps along eNAC's direction from θ = 0 bring the LQR within 1 % of the optimal return J*:

    >>> from course.policy_gradient import lqr, training
    >>> from course.policy_gradient.features import quadratic_features
    >>> from course.policy_gradient.rollouts import make_sampler
    >>> task = lqr.default_lqr()
    >>> sample = make_sampler(task, task.policy, np.random.default_rng(0), 100)
    >>> hist = training.train(enac_estimator(sample, task.policy, value_features=quadratic_features),
    ...                       np.zeros(2), training.kl_step(0.05), 40, evaluate=lambda th: lqr.expected_return(task, th))
    >>> bool((lqr.optimal_return(task) - hist.eval_return[-1]) / abs(lqr.optimal_return(task)) < 0.01)
    True
    """
    if not callable(sample):
        raise ValueError(f"sample must be a function θ -> Trajectories (e.g. rollouts.make_sampler), got {type(sample).__name__}")
    number("ridge", ridge, 0.0)
    return lambda theta: enac(policy, theta, sample(theta), ridge=ridge, value_features=value_features)
