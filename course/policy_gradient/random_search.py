"""Basic random search: the sanity baseline for policy gradients (Mania, Guy & Recht 2018).

"Simple random search provides a competitive approach to reinforcement learning" (ARS): perturb the
parameters of a deterministic linear policy in N random directions, both ways (antithetic), and move
along the directions whose returns differ most,

    θ ← θ + α/(b σ_R) Σ_{k ∈ top b} (r(θ + νδ_k) - r(θ - νδ_k)) δ_k,     δ_k ~ N(0, I),

where "top b" are the b directions with the largest ``max(r⁺_k, r⁻_k)`` and ``σ_R`` is the standard
deviation of those 2b returns (ARS V1-t; ``b = N`` is V1, i.e. basic random search). It is the
lecture's finite-difference idea (§3.2) with random directions and no regression:
``E[(r(θ+νδ) - r(θ-νδ)) δ] ≈ 2ν ∇J`` for small ν. ARS V2 also normalises the states by their running
mean and standard deviation; the course's linear policies already see states in fixed units (e.g.
``state_scale=CARTPOLE_STATE_SCALE`` for CartPole), see the benchmark for whether V2 would add anything.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ._validation import count, generator, number, real_array
from .trajectories import GradientEstimate, Trajectories

__all__ = ["random_search_step", "random_search_estimator"]


def random_search_step(delta: np.ndarray, r_plus: np.ndarray, r_minus: np.ndarray, exploration: float,
                       top: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The ARS update direction from N antithetic evaluations (Mania et al. 2018, Algorithm 1).

    ``delta``: ``(N, K)`` directions δ_k, ``r_plus``/``r_minus``: ``(N,)`` returns at ``θ ± νδ_k``.
    Returns ``(direction, gradient)``: ``direction = Σ_top (r⁺ - r⁻) δ / (b σ_R)``, the step for a
    step size α = 1, and ``gradient = Σ_top (r⁺ - r⁻) δ / (2ν b)``, for ``b = N`` an estimate of the
    gradient of the Gaussian-smoothed return ``E_δ[J(θ + νδ)]`` (lecture §3.2). With ``σ_R = 0``
    (all returns equal: nothing to learn from) the direction is zero.

    Examples
    --------
    Two directions; the second has the larger best return, so ``top=1`` keeps only it:

    >>> delta = np.array([[1.0, 0.0], [0.0, 1.0]])
    >>> direction, gradient = random_search_step(delta, np.array([2.0, 5.0]), np.array([1.0, 3.0]), 0.5, top=1)
    >>> direction, gradient
    (array([0., 2.]), array([0., 2.]))
    """
    d = real_array("delta", delta)
    if d.ndim != 2 or d.shape[0] == 0:
        raise ValueError(f"delta must be (N, K) with N ≥ 1 directions, got shape {d.shape}")
    n = d.shape[0]
    rp, rm = real_array("r_plus", r_plus, shape=(n,)), real_array("r_minus", r_minus, shape=(n,))
    exploration = number("exploration", exploration, 0.0, low_open=True)
    b = n if top is None else count("top", top)
    if not b <= n:
        raise ValueError(f"top must lie in [1, {n}] (the number of directions), got {top}")
    keep = np.argsort(-np.maximum(rp, rm), kind="stable")[:b]
    diff = (rp[keep] - rm[keep]) @ d[keep]
    sigma = float(np.concatenate([rp[keep], rm[keep]]).std())
    direction = diff / (b * sigma) if sigma > 0 else np.zeros(d.shape[1])
    return direction, diff / (2 * exploration * b)


def random_search_estimator(
    evaluate: Callable[[np.ndarray], "Trajectories | float"],
    n_params: int,
    rng: np.random.Generator,
    n_directions: int = 8,
    exploration: float = 0.1,
    top: int | None = None,
):
    """Basic random search as a plug-in for :func:`~course.policy_gradient.training.train`
    (use it with ``constant_step(α)``: the estimate's ``direction`` already carries ``1/(b σ_R)``).

    ``evaluate(θ)`` returns the roll-outs whose mean return is ``r(θ)`` (ARS uses the deterministic
    policy: pass greedy roll-outs) or an exact float; each iteration draws ``n_directions`` fresh
    Gaussian directions and evaluates ``θ ± νδ_k`` (``2 n_directions`` evaluations).

    Examples
    --------
    With the LQR's closed-form return as ``r(θ)``, 60 iterations from θ = 0 come near the optimal gain:

    >>> from course.policy_gradient import lqr, training
    >>> task = lqr.default_lqr()
    >>> j = lambda th: lqr.expected_return(task, th)
    >>> est = random_search_estimator(j, 2, np.random.default_rng(0), n_directions=4, exploration=0.1)
    >>> hist = training.train(est, np.zeros(2), training.constant_step(0.1), 60, evaluate=j)
    >>> hist.theta.round(1), lqr.optimal_theta(task).round(1)
    (array([-1. , -2.7]), array([-1. , -2.9]))
    """
    n_params = count("n_params", n_params)
    generator(rng)
    n_directions = count("n_directions", n_directions)
    exploration = number("exploration", exploration, 0.0, low_open=True)
    if top is not None and not count("top", top) <= n_directions:
        raise ValueError(f"top must lie in [1, n_directions = {n_directions}], got {top}")

    def estimate(theta: np.ndarray) -> GradientEstimate:
        theta = real_array("theta", theta, shape=(n_params,))
        delta = rng.standard_normal((n_directions, n_params))
        outs = [evaluate(theta + s * exploration * d) for s in (1.0, -1.0) for d in delta]
        r = np.array([o.returns.mean() if isinstance(o, Trajectories) else float(o) for o in outs])
        steps = sum(o.n_steps for o in outs if isinstance(o, Trajectories))
        rp, rm = r[:n_directions], r[n_directions:]
        direction, gradient = random_search_step(delta, rp, rm, exploration, top)
        return GradientEstimate(gradient, direction=direction, n_env_steps=steps, mean_return=float("nan"),
                                info={"estimator": "random-search", "returns": r})

    return estimate
