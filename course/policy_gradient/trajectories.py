"""The batch of roll-outs every estimator consumes (lecture §3.1, notation).

A batch holds ``N`` roll-outs of at most ``T`` steps, padded and masked, so that every estimator is a
handful of vectorised numpy reductions over the axes ``(rollout, time)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._validation import number, real_array

__all__ = ["Trajectories", "GradientEstimate", "discounted_returns", "rewards_to_go"]


def discounted_returns(rewards: np.ndarray, masks: np.ndarray, gamma: float) -> np.ndarray:
    """Per-roll-out return ``r(τ) = Σ_{k=0}^{T-1} a_k r_k`` with ``a_k = γ^k`` (lecture §3.1; the
    transcript's ``Σ_{k=0}^{H}`` has H+1 terms, a roll-out of T = H steps has T rewards).

    ``rewards`` and ``masks`` have shape ``(N, T)``; masked steps contribute nothing.
    """
    rewards = np.asarray(rewards, dtype=float)
    weights = gamma ** np.arange(rewards.shape[1])
    return (rewards * masks * weights).sum(axis=1)


def rewards_to_go(rewards: np.ndarray, masks: np.ndarray, gamma: float) -> np.ndarray:
    """Discounted reward-to-go ``G_k = Σ_{t≥k} γ^t r_t`` (weights kept from time 0), shape ``(N, T)``.

    With the weights measured from time 0, ``Σ_k ∇log π_k G_k`` is the GPOMDP / reward-to-go
    estimator of the gradient of ``E[Σ_k γ^k r_k]`` (lecture §3.3).
    """
    weighted = np.asarray(rewards, dtype=float) * masks * gamma ** np.arange(rewards.shape[1])
    return np.cumsum(weighted[:, ::-1], axis=1)[:, ::-1]


@dataclass(frozen=True)
class Trajectories:
    """``N ≥ 1`` roll-outs padded to ``T ≥ 1`` steps.

    Attributes
    ----------
    states:  ``(N, T, n_states)`` state (observation) the action was chosen from.
    actions: ``(N, T, n_actions)`` for continuous actions, ``(N, T)`` integers for discrete ones; these
             are the *sampled* actions (before any clipping to the action space), the ones whose
             likelihood the policy gradient differentiates.
    rewards: ``(N, T)``; ``masks``: ``(N, T)`` 1.0 for real steps, 0.0 for padding.
    returns: ``(N,)`` discounted returns ``Σ_k γ^k r_k``.
    gamma:   the discount used for ``returns``.
    n_simulated_steps: environment steps actually simulated (≥ ``n_steps``; a vector env keeps
             stepping finished sub-environments until the slowest roll-out ends).

    A batch with no roll-out, or with a NaN or infinite state, reward or return, is refused with a
    ``ValueError``: every estimate is a mean over roll-outs, and a NaN would become a NaN gradient.
    """

    states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    masks: np.ndarray
    returns: np.ndarray
    gamma: float = 1.0
    n_simulated_steps: int = -1

    def __post_init__(self) -> None:
        rewards = real_array("rewards", self.rewards, finite=False)
        if rewards.ndim != 2 or rewards.shape[0] < 1 or rewards.shape[1] < 1:
            raise ValueError(f"a batch needs at least one roll-out of at least one step: rewards must have shape (N, T) "
                             f"with N, T ≥ 1, got {rewards.shape}")
        n, t = rewards.shape
        if self.masks.shape != (n, t) or self.states.shape[:2] != (n, t) or self.actions.shape[:2] != (n, t):
            raise ValueError(
                f"inconsistent trajectory shapes: states {self.states.shape}, actions "
                f"{self.actions.shape}, rewards {self.rewards.shape}, masks {self.masks.shape}; "
                "expected a common leading (N, T)"
            )
        if self.returns.shape != (n,):
            raise ValueError(f"returns must have shape ({n},), got {self.returns.shape}")
        for name in ("states", "actions", "rewards", "returns"):
            bad = ~np.isfinite(real_array(name, getattr(self, name), finite=False))
            if bad.any():
                where = np.argwhere(bad)[0]
                raise ValueError(f"{name} contain {int(bad.sum())} NaN or inf value(s), first at index {tuple(int(i) for i in where)}: "
                                 "the simulation produced them (the environment or its reward, or an exploding closed loop)")
        number("gamma", self.gamma, 0.0, 1.0, low_open=True)

    @property
    def n_rollouts(self) -> int:
        return int(self.rewards.shape[0])

    @property
    def horizon(self) -> int:
        return int(self.rewards.shape[1])

    @property
    def n_steps(self) -> int:
        """Number of real (unmasked) transitions in the batch."""
        return int(self.masks.sum())

    @property
    def undiscounted_returns(self) -> np.ndarray:
        return (self.rewards * self.masks).sum(axis=1)

    @property
    def lengths(self) -> np.ndarray:
        return self.masks.sum(axis=1).astype(int)


@dataclass(frozen=True)
class GradientEstimate:
    """A policy-gradient estimate and what it cost.

    gradient:  estimate of ``∇_θ J`` (length K).
    stderr:    its per-component standard error (``None`` if unknown), for z-tests.
    direction: the ascent direction the update uses (= ``gradient`` for vanilla estimators,
               ``F⁻¹ g`` for the natural gradient).
    n_env_steps: environment transitions consumed to produce the estimate.
    mean_return: mean undiscounted return of the roll-outs at θ itself (NaN if none were run there).
    fisher:    the Fisher matrix estimate behind ``direction`` (natural gradient only).
    surrogate: the batch's sampled KL and importance-sampled improvement
               (:class:`course.policy_gradient.natural_gradient.Surrogate`), for the KL line search
               (lecture §3.4); ``None`` for estimators that do not provide it.
    info:      what the estimator wants to report (its name, the baseline it used, ...).
    """

    gradient: np.ndarray
    stderr: np.ndarray | None = None
    direction: np.ndarray | None = None
    n_env_steps: int = 0
    mean_return: float = float("nan")
    fisher: np.ndarray | None = None
    surrogate: object = None
    info: dict = field(default_factory=dict)

    @property
    def ascent_direction(self) -> np.ndarray:
        return self.gradient if self.direction is None else self.direction
