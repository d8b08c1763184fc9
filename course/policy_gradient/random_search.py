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
``obs_scale`` for CartPole), see the benchmark for whether V2 would add anything.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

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
    d = np.asarray(delta, dtype=float)
    rp, rm = np.asarray(r_plus, dtype=float), np.asarray(r_minus, dtype=float)
    if d.ndim != 2 or rp.shape != (d.shape[0],) or rm.shape != rp.shape:
        raise ValueError(f"delta must be (N, K) and the returns (N,), got {d.shape}, {rp.shape}, {rm.shape}")
    if not (exploration > 0):
        raise ValueError(f"the exploration scale ν must be positive, got {exploration}")
    n = d.shape[0]
    b = n if top is None else int(top)
    if not 1 <= b <= n:
        raise ValueError(f"top must lie in [1, {n}], got {top}")
    if not (np.all(np.isfinite(rp)) and np.all(np.isfinite(rm))):
        raise ValueError("the returns must be finite")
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
    """
    if not (int(n_directions) == n_directions and n_directions >= 1):
        raise ValueError(f"n_directions must be a positive integer, got {n_directions!r}")

    def estimate(theta: np.ndarray) -> GradientEstimate:
        theta = np.asarray(theta, dtype=float)
        delta = rng.standard_normal((n_directions, n_params))
        outs = [evaluate(theta + s * exploration * d) for s in (1.0, -1.0) for d in delta]
        r = np.array([o.returns.mean() if isinstance(o, Trajectories) else float(o) for o in outs])
        steps = sum(o.n_steps for o in outs if isinstance(o, Trajectories))
        rp, rm = r[:n_directions], r[n_directions:]
        direction, gradient = random_search_step(delta, rp, rm, exploration, top)
        return GradientEstimate(gradient, direction=direction, n_env_steps=steps, mean_return=float("nan"),
                                info={"estimator": "random-search", "returns": r})

    return estimate
