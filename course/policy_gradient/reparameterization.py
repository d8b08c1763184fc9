"""A few words about re-parameterisation (lecture §3.2 box).

For ``f(g(x))`` with ``g = (g_1, …, g_m)``:

    ∇_x f(g(x))  = [∇g(x)]ᵀ ∇f(g(x)),
    ∇²_x f(g(x)) = [∇g]ᵀ ∇²f [∇g] + Σ_i ∂f/∂g_i ∇²g_i,

and at a critical point (``∇f = 0``) only ``[∇g]ᵀ ∇²f [∇g]`` remains. A re-parameterisation thus
changes the Hessian's condition number, and with it the convergence of gradient descent (which needs
``O(κ log 1/tol)`` iterations), but not of Newton's method or the natural gradient, whose steps
transform with the parameters.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..line_search import backtracking_armijo, restrict_to_line
from ._validation import count, number, option, real_array

__all__ = [
    "chain_rule_gradient",
    "chain_rule_hessian",
    "condition_number",
    "quadratic",
    "DescentResult",
    "gradient_descent",
    "newton",
    "natural_gradient_descent",
    "iterations_vs_condition",
    "gd_rate",
    "pullback_metric",
    "tiny_network",
]


def chain_rule_gradient(jac_g: np.ndarray, grad_f: np.ndarray) -> np.ndarray:
    """``∇_x f(g(x)) = [∇g(x)]ᵀ ∇f(g(x))``; ``jac_g`` is ``(m, n)``, ``grad_f`` is ``(m,)``."""
    return np.asarray(jac_g).T @ np.asarray(grad_f)


def chain_rule_hessian(jac_g: np.ndarray, hess_f: np.ndarray, grad_f: np.ndarray | None = None,
                       hess_g: np.ndarray | None = None) -> np.ndarray:
    """``∇²f(g(x)) = [∇g]ᵀ∇²f[∇g] + Σ_i ∂f/∂g_i ∇²g_i`` (lecture §3.2 box).

    ``jac_g`` ``(m, n)``, ``hess_f`` ``(m, m)``, ``grad_f`` ``(m,)``, ``hess_g`` ``(m, n, n)``; leave the
    last two out for the Gauss–Newton term alone (exact at a critical point, or for linear g).
    """
    j = np.asarray(jac_g, dtype=float)
    h = j.T @ np.asarray(hess_f, dtype=float) @ j
    if (grad_f is None) != (hess_g is None):
        raise ValueError("give both grad_f and hess_g for the second-order term, or neither")
    if grad_f is not None:
        hg = np.asarray(hess_g, dtype=float)
        if hg.shape != (j.shape[0], j.shape[1], j.shape[1]):
            raise ValueError(f"hess_g must have shape {(j.shape[0], j.shape[1], j.shape[1])}, got {hg.shape}")
        h = h + np.einsum("i,ijk->jk", np.asarray(grad_f, dtype=float), hg)
    return h


def condition_number(h: np.ndarray) -> float:
    """``κ = |λ|_max / |λ|_min`` of a symmetric matrix (∞ if singular)."""
    h = real_array("h", h)
    if h.ndim != 2 or h.shape[0] != h.shape[1]:
        raise ValueError(f"h must be a square matrix, got shape {h.shape}")
    ev = np.abs(np.linalg.eigvalsh(0.5 * (h + h.T)))
    return float(ev.max() / ev.min()) if ev.min() > 0 else float("inf")


def quadratic(hessian: np.ndarray) -> tuple[Callable, Callable, Callable]:
    """``f(x) = ½ xᵀHx`` with its gradient and Hessian (the local model at any minimum)."""
    h = np.asarray(hessian, dtype=float)
    return (lambda x: 0.5 * x @ h @ x), (lambda x: h @ x), (lambda x: h)


@dataclass
class DescentResult:
    """Iterates and objective values of a descent run (in the vocabulary of scipy's ``OptimizeResult``).

    xs, values: the iterates and ``f`` at them; nit: iterations done; success: ``f - f* ≤ tol`` was
    reached (``nit`` is then the number of iterations it took); message: why the run stopped.
    """

    xs: list = field(default_factory=list)
    values: list = field(default_factory=list)
    success: bool = False
    message: str = ""

    @property
    def nit(self) -> int:
        return len(self.values) - 1


def _run(step: Callable, f: Callable, x0: np.ndarray, f_star: float, tol: float, max_iter: int) -> DescentResult:
    x = real_array("x0", x0)
    f_star = number("f_star", f_star)
    tol = number("tol", tol, 0.0, low_open=True)
    max_iter = count("max_iter", max_iter, minimum=0)
    res = DescentResult([x.copy()], [float(f(x))])
    while res.nit < max_iter and not res.values[-1] - f_star <= tol:
        x = x + step(x)
        res.xs.append(x.copy())
        res.values.append(float(f(x)))
        if not np.isfinite(res.values[-1]):
            res.message = f"diverged: f = {res.values[-1]} at iteration {res.nit}"
            return res
    res.success = bool(res.values[-1] - f_star <= tol)
    res.message = f"f - f* ≤ {tol:g} after {res.nit} iterations" if res.success else f"max_iter = {max_iter} reached"
    return res


def gradient_descent(f, grad, x0, step: float | str, f_star: float = 0.0, tol: float = 1e-8,
                     max_iter: int = 100_000) -> DescentResult:
    """``x ← x - α∇f(x)`` until ``f - f* ≤ tol``: ``α = step`` fixed, or ``step="armijo"`` for a
    backtracking line search on ``φ(α) = f(x - α∇f(x))`` from ``α = 1``, halving until the Armijo
    condition ``φ(α) ≤ φ(0) - 10⁻⁴ α‖∇f‖²`` holds (:func:`course.line_search.backtracking_armijo`
    with its defaults). The same search in every parameterisation makes iteration counts comparable
    without tuning a step for each."""
    if isinstance(step, str):
        option("step", step, ("armijo",))
        return _run(lambda x: _armijo_step(f, grad, x), f, x0, f_star, tol, max_iter)
    step = number("step", step, 0.0, low_open=True)
    return _run(lambda x: -step * grad(x), f, x0, f_star, tol, max_iter)


def _armijo_step(f, grad, x: np.ndarray) -> np.ndarray:
    d = -np.asarray(grad(x), dtype=float)
    if not np.all(np.isfinite(d)):
        raise ValueError(f"the gradient at x = {x} is not finite: {-d}")
    if not d @ d > 0:
        return np.zeros_like(d)  # a stationary point: nothing to search along
    phi, _ = restrict_to_line(f, grad, x, d)
    found = backtracking_armijo(phi, float(f(x)), -float(d @ d))
    if not found.success:
        raise ValueError(f"the Armijo line search found no step at x = {x}: {found.message}")
    return found.step * d


def newton(f, grad, hess, x0, f_star: float = 0.0, tol: float = 1e-8, max_iter: int = 100) -> DescentResult:
    """``x ← x - (∇²f)⁻¹∇f``: invariant under affine re-parameterisation ``x = Sy + c``."""
    return _run(lambda x: -np.linalg.solve(hess(x), grad(x)), f, x0, f_star, tol, max_iter)


def natural_gradient_descent(f, grad, metric, x0, step: float, f_star: float = 0.0, tol: float = 1e-8,
                             max_iter: int = 100_000) -> DescentResult:
    """``x ← x - α G(x)⁻¹∇f(x)`` (``α = step``); with ``G`` the pull-back of a fixed metric
    (:func:`pullback_metric`) the iterates are the same in every parameterisation."""
    step = number("step", step, 0.0, low_open=True)
    return _run(lambda x: -step * np.linalg.solve(metric(x), grad(x)), f, x0, f_star, tol, max_iter)


def pullback_metric(jac_g: np.ndarray, metric: np.ndarray) -> np.ndarray:
    """A metric (e.g. a Fisher matrix) in new coordinates: ``F_x = [∇g]ᵀ F_y [∇g]`` — the same
    transformation as the Gauss–Newton term, which is why ``F⁻¹∇J`` is parameterisation-invariant."""
    j = np.asarray(jac_g, dtype=float)
    return j.T @ np.asarray(metric, dtype=float) @ j


def gd_rate(kappa: float) -> float:
    """Contraction of ``f - f*`` per step of gradient descent with the best fixed step
    ``α = 2/(λ_min + λ_max)`` on a quadratic: ``((κ-1)/(κ+1))²``."""
    return ((kappa - 1) / (kappa + 1)) ** 2


def iterations_vs_condition(kappas, tol: float = 1e-8, dim: int = 2) -> dict[str, np.ndarray]:
    """Gradient-descent and Newton iterations on ``½xᵀdiag(1..κ)x`` from ``x₀ = 1`` (step
    ``2/(1+κ)``), for each κ: the cost of a badly conditioned parameterisation."""
    gd, nt = [], []
    for k in kappas:
        h = np.diag(np.geomspace(1.0, k, dim))
        f, g, hs = quadratic(h)
        x0 = np.ones(dim)
        gd.append(gradient_descent(f, g, x0, 2.0 / (1.0 + k), tol=tol).nit)
        nt.append(newton(f, g, hs, x0, tol=tol).nit)
    return {"kappa": np.asarray(kappas, dtype=float), "gradient_descent": np.array(gd), "newton": np.array(nt)}


def tiny_network(w: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Least squares of a two-layer scalar linear network ``ŷ = w₂ w₁ x`` (the "neural-network
    re-parameterisation" of ``ŷ = a x`` by ``a = g(w) = w₁w₂``): loss ``½⟨(w₂w₁x - y)²⟩``, its gradient
    and Hessian. At the minimum, the Hessian is ``⟨x²⟩ ∇g∇gᵀ`` (rank one: a valley of equivalent
    solutions ``w₁w₂ = a*``); away from it the second-order term ``(∂f/∂a) ∇²g`` matters."""
    w1, w2 = np.asarray(w, dtype=float)
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    a = w1 * w2
    r = a * x - y
    fa = float(np.mean(r * x))          # ∂f/∂a
    faa = float(np.mean(x * x))         # ∂²f/∂a²
    jac = np.array([[w2, w1]])          # ∇g
    hess_g = np.array([[[0.0, 1.0], [1.0, 0.0]]])
    loss = 0.5 * float(np.mean(r * r))
    return loss, chain_rule_gradient(jac, np.array([fa])), chain_rule_hessian(jac, np.array([[faa]]), np.array([fa]), hess_g)
