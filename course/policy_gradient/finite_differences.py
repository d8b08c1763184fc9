"""Finite-difference policy gradients by regression (lecture §3.2).

Vary the parameters I times by ``δθ_i``, estimate ``δĴ_i ≈ J(θ + δθ_i) - J_ref`` from roll-outs, with
``J_ref = J(θ)`` (forward differences) or ``J_ref = J(θ - δθ_i)`` (central differences, then
``δĴ_i ≈ 2 δθ_iᵀ ∇J``), and solve the regression

    g = argmin_x Σ_i (δĴ_i - δθ_iᵀ x)² = (ΔΘᵀ ΔΘ)⁻¹ ΔΘᵀ ΔĴ          (numpy.linalg.lstsq),

with ``I ≈ 2K`` perturbations for K parameters. Only returns are needed (the policy may be
deterministic), but the step size is a trade-off: truncation error ``O(h)`` (forward) or ``O(h²)``
(central) against noise ``O(σ/h)``; see :func:`optimal_perturbation_size`.
"""

from __future__ import annotations

from typing import Callable, Literal

import numpy as np
import scipy  # scipy.stats is imported on first use (scipy's own lazy subpackages)

from ._validation import count, generator, number, option, real_array
from .trajectories import GradientEstimate, Trajectories

__all__ = [
    "perturbations",
    "regression_gradient",
    "finite_difference_gradient",
    "optimal_perturbation_size",
    "central_differences",
]

KINDS = ("gaussian", "rademacher", "antithetic", "coordinate", "orthogonal")
METHODS = ("forward", "central")


def perturbations(
    n_params: int,
    rng: np.random.Generator,
    scale: float | np.ndarray = 0.1,
    n_perturbations: int | None = None,
    kind: Literal["gaussian", "rademacher", "antithetic", "coordinate", "orthogonal"] = "gaussian",
) -> np.ndarray:
    """Perturbation matrix ``ΔΘ`` of shape ``(I, K)``, default ``I = 2K`` (lecture §3.2).

    * ``"gaussian"``: ``δθ_i ~ N(0, scale² I)`` (one-sided: right for forward and central differences);
    * ``"rademacher"``: ``±scale`` entries;
    * ``"antithetic"``: Gaussian pairs ``±δθ``. Then ``ΔΘᵀ1 = 0``: ``J_ref`` would cancel from a
      forward regression, which would then be the central estimator on I/2 directions, so
      :func:`finite_difference_gradient` refuses the combination with ``method="forward"``;
    * ``"coordinate"``: ``±scale·e_k`` for every k (I = 2K, the textbook scheme; also ``ΔΘᵀ1 = 0``);
    * ``"orthogonal"``: I/K blocks of K random orthonormal directions (Haar, scipy.stats.ortho_group)
      of length ``scale·√K``: the Gaussian kind's second moment exactly, ``ΔΘᵀΔΘ = I·scale²·Id``,
      so the regression is never ill-conditioned (Gaussian rows: ``E(ΔΘᵀΔΘ)⁻¹ = Id/(scale²(I-K-1))``,
      noisier by ``I/(I-K-1)`` at a fixed budget; lecture §3.2, "I ≈ 2K"). I must be a multiple of K.

    ``scale`` may be a vector (one size per parameter), finite and positive.
    """
    n_params = count("n_params", n_params)
    generator(rng)
    i = 2 * n_params if n_perturbations is None else count("n_perturbations", n_perturbations)
    if i < n_params:
        raise ValueError(f"need at least K = {n_params} perturbations for the regression, got {i}")
    s = real_array("scale", scale)
    if s.shape not in ((), (n_params,)) or not np.all(s > 0):
        raise ValueError(f"scale must be a positive number or {n_params} positive numbers, got {s}")
    option("kind", kind, KINDS)
    if kind == "gaussian":
        d = rng.standard_normal((i, n_params))
    elif kind == "rademacher":
        d = rng.choice([-1.0, 1.0], size=(i, n_params))
    elif kind == "antithetic":
        if i % 2:
            raise ValueError(f"antithetic perturbations come in ± pairs: n_perturbations must be even, got {i}")
        half = rng.standard_normal((i // 2, n_params))
        d = np.concatenate([half, -half])
    elif kind == "orthogonal":
        if i % n_params:
            raise ValueError(f"orthogonal perturbations come in blocks of K = {n_params} directions: n_perturbations "
                             f"must be a multiple of {n_params}, got {i}")
        blocks = [scipy.stats.ortho_group.rvs(n_params, random_state=rng) if n_params > 1 else rng.choice([-1.0, 1.0], (1, 1))
                  for _ in range(i // n_params)]
        d = np.sqrt(n_params) * np.concatenate(blocks)
    else:
        if i % (2 * n_params):
            raise ValueError(f"coordinate perturbations need a multiple of 2K = {2 * n_params}, got {i}")
        eye = np.eye(n_params)
        d = np.tile(np.concatenate([eye, -eye]), (i // (2 * n_params), 1))
    return d * s


def regression_gradient(delta_theta: np.ndarray, delta_j: np.ndarray, cov_delta_j: np.ndarray | None = None):
    """``g = (ΔΘᵀΔΘ)⁻¹ ΔΘᵀ ΔĴ`` by least squares, and its covariance ``P Cov(ΔĴ) Pᵀ``,
    ``P = (ΔΘᵀΔΘ)⁻¹ΔΘᵀ`` (lecture §3.2). Returns ``(g, cov_g)`` (``cov_g`` None without ``cov_delta_j``)."""
    dt = real_array("delta_theta", delta_theta)
    dj = real_array("delta_j", delta_j)
    if dt.ndim != 2 or dj.shape != (dt.shape[0],):
        raise ValueError(f"delta_theta must be (I, K) and delta_j (I,), got {dt.shape} and {dj.shape}")
    if np.linalg.matrix_rank(dt) < dt.shape[1]:
        raise ValueError("the perturbations do not span parameter space (rank(ΔΘ) < K): the regression is singular")
    g = np.linalg.lstsq(dt, dj, rcond=None)[0]
    if cov_delta_j is None:
        return g, None
    p = np.linalg.pinv(dt)
    return g, p @ cov_delta_j @ p.T


def _evaluate(evaluate, theta) -> tuple[float, float, int, float]:
    """Mean return Ĵ, variance of that mean, env steps, mean undiscounted return (NaN for a float)."""
    out = evaluate(theta)
    if isinstance(out, Trajectories):
        r = out.returns
        var = r.var(ddof=1) / len(r) if len(r) > 1 else 0.0
        return float(r.mean()), float(var), out.n_steps, float(out.undiscounted_returns.mean())
    try:
        return number("evaluate(theta)", out), 0.0, 0, float("nan")
    except ValueError as e:
        raise ValueError(f"{e} at theta = {theta}: evaluate must return a finite return or a Trajectories batch") from None


def finite_difference_gradient(
    evaluate: Callable[[np.ndarray], "Trajectories | float"],
    theta: np.ndarray,
    delta_theta: np.ndarray,
    method: Literal["forward", "central"] = "central",
) -> GradientEstimate:
    """Finite-difference regression gradient (lecture §3.2).

    ``evaluate(θ)`` returns a batch of roll-outs at θ (their mean discounted return is ``Ĵ(θ)``) or an
    exact float ``J(θ)``.

    * Forward: ``δĴ_i = Ĵ(θ+δθ_i) - Ĵ(θ)`` regressed on ``δθ_i`` (I + 1 batches, truncation error
      O(h)). Perturbations with ``ΔΘᵀ1 = 0`` (antithetic ``±δθ`` pairs, coordinate ``±h e_k``) are
      refused: the reference ``J_ref = Ĵ(θ)`` would cancel from the regression, and with ± pairs the
      result is the central estimator — not a forward difference.
    * Central: ``δĴ_i = Ĵ(θ+δθ_i) - Ĵ(θ-δθ_i)`` regressed on ``2δθ_i`` (2I batches, error O(h²)).

    The standard error assumes independent batches (it is wrong under common random numbers).
    """
    theta = real_array("theta", theta)
    dt = real_array("delta_theta", delta_theta)
    if theta.ndim != 1 or dt.ndim != 2 or dt.shape[1] != theta.shape[0]:
        raise ValueError(f"theta must be a vector (K,) and delta_theta (I, K); got {theta.shape} and {dt.shape}")
    option("method", method, METHODS)
    if method == "forward" and np.linalg.norm(dt.sum(axis=0)) <= 1e-9 * np.linalg.norm(dt):
        raise ValueError("forward differences need one-sided perturbations: these sum to zero (ΔΘᵀ1 = 0, e.g. antithetic "
                         "±δθ pairs or coordinate ±h·e_k), so J_ref = J(θ) cancels from the regression and the estimate "
                         "is not a forward difference (with ± pairs it is the central one). Use kind='gaussian', "
                         "or method='central'")
    plus = [_evaluate(evaluate, theta + d) for d in dt]
    jp = np.array([p[0] for p in plus])
    vp = np.array([p[1] for p in plus])
    steps = sum(p[2] for p in plus)
    mean_return = float("nan")
    if method == "forward":
        jr, vr, sr, mean_return = _evaluate(evaluate, theta)
        steps += sr
        dj, x = jp - jr, dt
        cov = np.diag(vp) + vr
    else:
        minus = [_evaluate(evaluate, theta - d) for d in dt]
        jm = np.array([m[0] for m in minus])
        steps += sum(m[2] for m in minus)
        dj, x = jp - jm, 2 * dt
        cov = np.diag(vp + np.array([m[1] for m in minus]))
    g, cov_g = regression_gradient(x, dj, cov)
    return GradientEstimate(g, np.sqrt(np.clip(np.diag(cov_g), 0, None)), n_env_steps=steps, mean_return=mean_return,
                            info={"estimator": f"fd-{method}", "delta_j": dj})


def optimal_perturbation_size(noise_std: float, derivative_bound: float, method: Literal["forward", "central"] = "central") -> float:
    """Step size balancing truncation and noise error (lecture §3.2, "perturbation is tricky").

    With every evaluation ``Ĵ = J + e`` off by at most ``|e| ≤ σ`` (``noise_std``), the worst-case error
    of one difference quotient is

    * forward ``(Ĵ(θ+h) - Ĵ(θ))/h``: ``h M₂/2 + 2σ/h``, minimised at ``h* = 2 sqrt(σ/M₂)``, where
      ``M₂ = derivative_bound`` bounds ``|J''|``;
    * central ``(Ĵ(θ+h) - Ĵ(θ-h))/(2h)``: ``h² M₃/6 + σ/h``, minimised at ``h* = (3σ/M₃)^(1/3)``,
      where ``M₃ = derivative_bound`` bounds the third derivative.

    (For independent noise of standard deviation σ the root-mean-square error is minimised at
    ``2^(3/4) sqrt(σ/M₂)`` for forward differences — the same rate, a constant 16 % smaller — and at
    the same ``(3σ/M₃)^(1/3)`` for central ones.)
    """
    noise_std = number("noise_std", noise_std, 0.0)
    derivative_bound = number("derivative_bound", derivative_bound, 0.0, low_open=True)
    if option("method", method, METHODS) == "forward":
        return float(2.0 * np.sqrt(noise_std / derivative_bound))
    return float(np.cbrt(3.0 * noise_std / derivative_bound))


def central_differences(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """``(f(x + h e_i) - f(x - h e_i)) / 2h`` for every coordinate i: the O(h²) central difference of
    §3.2 with exact evaluations, for checking closed forms (gradients, Jacobians, and Hessians as the
    Jacobian of a gradient). Shape ``f(x).shape + x.shape``: the derivative axes come last."""
    x = real_array("x", x)
    h = number("h", h, 0.0, low_open=True)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e.flat[i] = h
        cols.append((np.asarray(f(x + e), dtype=float) - np.asarray(f(x - e), dtype=float)) / (2 * h))
    return np.stack(cols, axis=-1).reshape(np.shape(cols[0]) + x.shape)
