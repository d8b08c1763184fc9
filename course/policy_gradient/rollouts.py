"""Batched roll-outs: many trajectories for the price of one (lecture §3.1–§3.3).

Every sampler returns the same :class:`~course.policy_gradient.trajectories.Trajectories` batch:

* :func:`rollout_vector_env` steps a Gymnasium vector environment (e.g.
  ``gym.make_vec("CartPole-v1", n, vectorization_mode="vector_entry_point")``, the numpy-batched
  CartPole) and keeps the *first* episode of each sub-environment. Gymnasium 1.x vector envs
  autoreset on the *next* step after an episode ends (that step returns the reset observation with
  reward 0); those steps are masked out, so the autoreset mode does not matter here.
* :func:`course.policy_gradient.lqr.simulate` advances ``N`` LQR trajectories with one matrix
  product per step.

:func:`make_sampler` turns either into the ``sample(θ) -> Trajectories`` the training loop calls.
"""

from __future__ import annotations

from typing import Callable

import gymnasium as gym
import numpy as np

from . import lqr as _lqr
from ._validation import count, generator, number
from .policies import Policy
from .trajectories import Trajectories, discounted_returns

__all__ = ["rollout_vector_env", "evaluate_policy", "make_sampler"]


def _to_env_action(space: gym.Space, actions: np.ndarray) -> np.ndarray:
    """Map policy samples to what the vector env accepts: integers for discrete spaces; Box actions
    clipped to the bounds (the *unclipped* sample is what the likelihood ratio uses)."""
    if isinstance(space, (gym.spaces.Discrete, gym.spaces.MultiDiscrete)):
        return np.asarray(actions).astype(np.int64)
    if isinstance(space, gym.spaces.Box):
        return np.clip(actions, space.low, space.high).astype(space.dtype)
    raise ValueError(f"unsupported action space {space}")


def rollout_vector_env(
    env: gym.vector.VectorEnv,
    policy: Policy,
    theta: np.ndarray,
    rng: np.random.Generator,
    *,
    gamma: float = 1.0,
    deterministic: bool = False,
    max_steps: int | None = None,
) -> Trajectories:
    """One episode per sub-environment of ``env`` (``N = env.num_envs``), stepped in lock-step.

    ``u_k ~ π_θ(·|x_k)`` (or the mode with ``deterministic=True``); a sub-environment that has
    terminated or been truncated is masked from then on; at most ``max_steps`` steps (``None``: until
    every episode has ended). The env is reset with a seed drawn from ``rng``, so a batch is a
    deterministic function of ``(theta, rng state)``.
    """
    generator(rng)
    gamma = number("gamma", gamma, 0.0, 1.0, low_open=True)
    max_steps = None if max_steps is None else count("max_steps", max_steps)
    n = env.num_envs
    obs, _ = env.reset(seed=int(rng.integers(2**31 - 1)))
    alive = np.ones(n, dtype=bool)
    states, actions, rewards, masks = [], [], [], []
    steps = 0
    while alive.any() and (max_steps is None or len(rewards) < max_steps):
        x = np.asarray(obs, dtype=float)
        u = policy.mode(theta, x) if deterministic else policy.sample(theta, x, rng)
        obs, r, term, trunc, _ = env.step(_to_env_action(env.single_action_space, u))
        steps += n
        states.append(x)
        actions.append(u)
        masks.append(alive.astype(float))
        rewards.append(np.where(alive, np.asarray(r, dtype=float), 0.0))
        alive = alive & ~(np.asarray(term) | np.asarray(trunc))
    rw = np.stack(rewards, axis=1)
    m = np.stack(masks, axis=1)
    return Trajectories(np.stack(states, axis=1), np.stack(actions, axis=1), rw, m, discounted_returns(rw, m, gamma),
                        gamma=gamma, n_simulated_steps=steps)


def evaluate_policy(
    env: gym.vector.VectorEnv,
    policy: Policy,
    theta: np.ndarray,
    rng: np.random.Generator,
    n_episodes: int = 100,
    deterministic: bool = True,
) -> np.ndarray:
    """Undiscounted returns of ``n_episodes ≥ 1`` evaluation episodes (in batches of ``env.num_envs``).

    Evaluation is what the SB3 zoo reports: by default the policy acts greedily (its mode).
    """
    n_episodes = count("n_episodes", n_episodes)
    out = []
    while sum(map(len, out)) < n_episodes:
        out.append(rollout_vector_env(env, policy, theta, rng, deterministic=deterministic).undiscounted_returns)
    return np.concatenate(out)[:n_episodes]


def make_sampler(
    source: "gym.vector.VectorEnv | _lqr.LQR",
    policy: Policy,
    rng: np.random.Generator,
    n_rollouts: int | None = None,
    gamma: float | None = None,
) -> Callable[[np.ndarray], Trajectories]:
    """``sample(θ) -> Trajectories`` for the training loop, drawing all randomness from ``rng``.

    An LQR: ``n_rollouts`` roll-outs per call (:func:`course.policy_gradient.lqr.simulate`), discounted
    by the task's own γ. A vector env: ``env.num_envs`` episodes per call (``n_rollouts``, if given,
    must equal it), discounted by ``gamma`` (default 1).
    """
    generator(rng)
    if isinstance(source, _lqr.LQR):
        if n_rollouts is None:
            raise ValueError("an LQR sampler needs n_rollouts (roll-outs per batch)")
        n_rollouts = count("n_rollouts", n_rollouts)
        if gamma is not None and gamma != source.gamma:
            raise ValueError(f"an LQR sampler discounts by the task's gamma = {source.gamma}; got gamma={gamma}")
        return lambda theta: _lqr.simulate(source, theta, n_rollouts, rng, policy)
    if not isinstance(source, gym.vector.VectorEnv):
        raise ValueError(f"source must be an LQR or a Gymnasium vector env (gymnasium.make_vec), got {type(source).__name__}")
    if n_rollouts is not None and n_rollouts != source.num_envs:
        raise ValueError(f"a vector-env sampler runs one episode per sub-environment: n_rollouts must be None or "
                         f"{source.num_envs}, got {n_rollouts!r}")
    gamma = number("gamma", 1.0 if gamma is None else gamma, 0.0, 1.0, low_open=True)
    return lambda theta: rollout_vector_env(source, policy, theta, rng, gamma=gamma)
