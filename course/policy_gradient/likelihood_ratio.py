"""Likelihood-ratio policy gradients: REINFORCE and GPOMDP, with baselines (lecture §3.3).

``∇_θ J = E[∇_θ log p_θ(τ) r(τ)]`` and, since ``p_θ(τ) = p(x₀) Π_k p(x_{k+1}|x_k,u_k) π_θ(u_k|x_k)``,
the dynamics drop out: ``∇_θ log p_θ(τ) = Σ_k ∇_θ log π_θ(u_k|x_k)``. Only the policy's score is needed
(no model, no perturbations), but the policy must be stochastic.

* REINFORCE (episodic): ``g = ⟨(Σ_k ∇log π_k)(r(τ) - b)⟩``,
  variance-optimal baseline per component ``b_h = ⟨(Σ_k ∇log π_k)_h² r(τ)⟩ / ⟨(Σ_k ∇log π_k)_h²⟩``.
* GPOMDP / reward-to-go: an action cannot influence earlier rewards, so
  ``g = ⟨Σ_t (Σ_{k≤t} ∇log π_k)(a_t r_t - b_t)⟩ = ⟨Σ_k ∇log π_k Σ_{t≥k}(a_t r_t - b_t)⟩``,
  optimal time-dependent baseline ``b_{t,h} = ⟨(Σ_{k≤t} ∇log π_k)_h² a_t r_t⟩ / ⟨(Σ_{k≤t} ∇log π_k)_h²⟩``.

``⟨·⟩`` is the mean over roll-outs. Every estimator returns its per-roll-out terms' standard error.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from ._validation import option, real_array
from .policies import Policy
from .trajectories import GradientEstimate, Trajectories, rewards_to_go

__all__ = [
    "step_scores",
    "reinforce",
    "gpomdp",
    "optimal_baseline",
    "optimal_gpomdp_baseline",
    "state_baseline",
    "likelihood_ratio_gradient",
]

Baseline = Literal["none", "constant", "optimal", "state"] | np.ndarray


def step_scores(policy: Policy, theta: np.ndarray, traj: Trajectories) -> np.ndarray:
    """``∇_θ log π_θ(u_k|x_k)`` for every step, zero on padding; shape ``(N, T, K)``."""
    s = policy.grad_log_prob(theta, traj.states, traj.actions)
    return s * traj.masks[..., None]


def _estimate(terms: np.ndarray, traj: Trajectories, **info) -> GradientEstimate:
    """The mean of the per-roll-out terms ``(N, K)`` and its standard error (∞ for a single roll-out)."""
    n = terms.shape[0]
    se = terms.std(axis=0, ddof=1) / np.sqrt(n) if n > 1 else np.full(terms.shape[1:], np.inf)
    return GradientEstimate(terms.mean(axis=0), se, n_env_steps=traj.n_steps,
                            mean_return=float(traj.undiscounted_returns.mean()), info=info)


def optimal_baseline(scores_sum: np.ndarray, returns: np.ndarray) -> np.ndarray:
    """Variance-optimal constant baseline per component, ``b_h = ⟨s_h² R⟩ / ⟨s_h²⟩`` (lecture §3.3),
    where ``s = Σ_k ∇log π_k`` (shape ``(N, K)``) and ``R = r(τ)`` (shape ``(N,)``)."""
    s2 = scores_sum**2
    den = s2.mean(axis=0)
    return np.divide((s2 * returns[:, None]).mean(axis=0), den, out=np.zeros_like(den), where=den > 0)


def _baseline_value(baseline: Baseline, shape: tuple[int, ...], constant, optimal) -> np.ndarray:
    if isinstance(baseline, str):
        option("baseline", baseline, ("none", "constant", "optimal"))
        if baseline == "none":
            return np.zeros(shape)
        return np.broadcast_to(constant(), shape) if baseline == "constant" else optimal()
    b = real_array("baseline", baseline)
    try:
        return np.broadcast_to(b, shape)
    except ValueError:
        raise ValueError(f"an explicit baseline must broadcast to {shape}, got shape {b.shape}") from None


def reinforce(scores: np.ndarray, traj: Trajectories, baseline: Baseline = "none") -> GradientEstimate:
    """Episodic REINFORCE ``g = ⟨(Σ_k ∇log π_k)(r(τ) - b)⟩`` (lecture §3.3, Williams 1992).

    ``baseline``: ``"none"``, ``"constant"`` (``b = ⟨r(τ)⟩``), ``"optimal"`` (per component, see
    :func:`optimal_baseline`) or an explicit value (scalar or length K; estimated on an independent
    batch it keeps the estimate exactly unbiased). ``scores`` from :func:`step_scores`.
    """
    s = scores.sum(axis=1)
    ret = traj.returns
    b = _baseline_value(baseline, (s.shape[1],), lambda: ret.mean(), lambda: optimal_baseline(s, ret))
    return _estimate(s * (ret[:, None] - b[None, :]), traj, baseline=np.array(b), estimator="reinforce")


def optimal_gpomdp_baseline(cum_scores: np.ndarray, weighted_rewards: np.ndarray) -> np.ndarray:
    """Time-dependent optimal GPOMDP baseline ``b_{t,h} = ⟨C_{t,h}² ρ_t⟩ / ⟨C_{t,h}²⟩`` with
    ``C_t = Σ_{k≤t} ∇log π_k`` (``(N, T, K)``) and ``ρ_t = a_t r_t`` (``(N, T)``); shape ``(T, K)``."""
    c2 = cum_scores**2
    den = c2.mean(axis=0)
    return np.divide((c2 * weighted_rewards[..., None]).mean(axis=0), den, out=np.zeros_like(den), where=den > 0)


def state_baseline(traj: Trajectories, ridge: float = 1e-3) -> np.ndarray:
    """A state-dependent baseline ``b(x_k, k) ≈ E[Σ_{t≥k} γ^t r_t | x_k]`` for the GPOMDP form, fitted by
    ridge regression on the batch's rewards-to-go with features ``γ^k [x, x², k/T, 1]``; shape ``(N, T)``.

    Any function of the state (and time) has ``E[∇log π_k b(x_k)] = 0``, so the estimator stays
    unbiased (up to fitting it on the same batch); it explains far more of the return's variance than
    a constant when the state matters (CartPole).
    """
    n, t = traj.rewards.shape
    x = traj.states.reshape(n, t, -1)
    disc = traj.gamma ** np.arange(t)
    feats = np.concatenate([x, x**2, np.broadcast_to((np.arange(t) / t)[None, :, None], (n, t, 1)), np.ones((n, t, 1))], axis=-1)
    feats = feats * disc[None, :, None]
    keep = traj.masks.reshape(-1) > 0
    phi = feats.reshape(n * t, -1)[keep]
    target = rewards_to_go(traj.rewards, traj.masks, traj.gamma).reshape(-1)[keep]
    scale = np.sqrt((phi**2).mean(axis=0)) + 1e-12
    a = (phi / scale).T @ (phi / scale) + ridge * len(phi) * np.eye(phi.shape[1])
    w = np.linalg.solve(a, (phi / scale).T @ target) / scale
    return (feats @ w) * traj.masks


def gpomdp(scores: np.ndarray, traj: Trajectories, baseline: Baseline = "none") -> GradientEstimate:
    """GPOMDP / reward-to-go ``g = ⟨Σ_t (Σ_{k≤t} ∇log π_k)(γ^t r_t - b_t)⟩`` (lecture §3.3).

    ``baseline``: ``"none"``, ``"constant"`` (``b_t = ⟨γ^t r_t⟩``, the mean reward at each time),
    ``"optimal"`` (:func:`optimal_gpomdp_baseline`), ``"state"`` (:func:`state_baseline`, in the
    equivalent form ``⟨Σ_k ∇log π_k (G_k - b(x_k, k))⟩``) or an explicit array broadcasting to ``(T, K)``.
    After an episode ends the reward is 0 and the score sum stays frozen (an absorbing state), so a
    baseline there still has zero mean and the estimate stays unbiased.
    """
    n, t, k = scores.shape
    if isinstance(baseline, str) and baseline == "state":
        adv = rewards_to_go(traj.rewards, traj.masks, traj.gamma) - state_baseline(traj)
        return _estimate(np.einsum("ntk,nt->nk", scores, adv), traj, baseline="state", estimator="gpomdp")
    rho = traj.rewards * traj.masks * traj.gamma ** np.arange(t)
    c = np.cumsum(scores, axis=1)
    b = _baseline_value(baseline, (t, k), lambda: rho.mean(axis=0)[:, None], lambda: optimal_gpomdp_baseline(c, rho))
    return _estimate(np.einsum("ntk,ntk->nk", c, rho[..., None] - b[None]), traj, baseline=np.array(b), estimator="gpomdp")


def likelihood_ratio_gradient(
    policy: Policy,
    theta: np.ndarray,
    traj: Trajectories,
    method: Literal["reinforce", "gpomdp"] = "gpomdp",
    baseline: Baseline = "optimal",
    scores: np.ndarray | None = None,
) -> GradientEstimate:
    """``∇_θ J`` from one batch of roll-outs at θ: :func:`reinforce` or :func:`gpomdp` (lecture §3.3).

    ``scores``: the batch's :func:`step_scores`, if already computed (the natural gradient reuses them).
    """
    option("method", method, ("reinforce", "gpomdp"))
    scores = step_scores(policy, theta, traj) if scores is None else scores
    return (reinforce if method == "reinforce" else gpomdp)(scores, traj, baseline)
