"""Line searches (Lecture 6, after Nocedal & Wright §3.1, §3.5): backtracking Armijo and strong Wolfe.

Both work on the restriction φ(α) = f(x + α p) of an objective to a descent direction p
(φ'(0) < 0); :func:`restrict_to_line` builds φ and φ' from f and ∇f. Shared by the registration
(Lecture §2.2) and policy-gradient (§3) tracks; maximisation problems pass −J.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

__all__ = ["LineSearchResult", "restrict_to_line", "backtracking_armijo", "strong_wolfe"]


@dataclass
class LineSearchResult:
    """Outcome of a line search.

    ``step`` α (the last step tried if ``success`` is False), ``value`` φ(α), ``derivative`` φ'(α)
    (None if not evaluated), ``evaluations`` calls of φ, ``derivative_evaluations`` calls of φ',
    ``history`` the (α, φ(α)) pairs tried, in order, and ``message``.
    """

    step: float
    value: float
    derivative: float | None
    evaluations: int
    derivative_evaluations: int
    success: bool
    message: str
    history: list[tuple[float, float]] = field(default_factory=list)


def restrict_to_line(
    f: Callable[[np.ndarray], float], grad: Callable[[np.ndarray], np.ndarray], x: np.ndarray, p: np.ndarray
) -> tuple[Callable[[float], float], Callable[[float], float]]:
    """φ(α) = f(x + α p) and φ'(α) = ∇f(x + α p)ᵀ p."""
    x, p = np.asarray(x, dtype=float), np.asarray(p, dtype=float)
    return (lambda a: float(f(x + a * p))), (lambda a: float(np.dot(grad(x + a * p), p)))


def _check_start(phi0: float, derphi0: float, c1: float, c2: float | None = None) -> None:
    if not np.isfinite(phi0) or not np.isfinite(derphi0):
        raise ValueError(f"φ(0) and φ'(0) must be finite, got {phi0}, {derphi0}")
    if derphi0 >= 0:
        raise ValueError(f"p is not a descent direction: φ'(0) = {derphi0} must be negative")
    if not 0 < c1 < 1:
        raise ValueError(f"c1 must lie in (0, 1), got {c1}")
    if c2 is not None and not c1 < c2 < 1:
        raise ValueError(f"c2 must lie in (c1, 1) = ({c1}, 1), got {c2}")


def backtracking_armijo(
    phi: Callable[[float], float],
    phi0: float,
    derphi0: float,
    step0: float = 1.0,
    shrink: float = 0.5,
    c1: float = 1e-4,
    max_evaluations: int = 50,
    accept: Callable[[float, float], bool] | None = None,
) -> LineSearchResult:
    """Backtracking: α = step0, shrink·α, ... until the Armijo (sufficient decrease) condition

        φ(α) ≤ φ(0) + c1 α φ'(0)

    holds (Nocedal & Wright Algorithm 3.1) and, if given, ``accept(α, φ(α))`` is true — an extra
    acceptance test in the spirit of ``scipy.optimize.line_search``'s ``extra_condition`` (the natural
    gradient's "sampled KL ≤ ε", lecture §3.4). A trial whose φ(α) is not finite is rejected and
    shortened, as a step outside the objective's domain."""
    _check_start(phi0, derphi0, c1)
    if not 0 < shrink < 1:
        raise ValueError(f"shrink must lie in (0, 1), got {shrink}")
    if not (np.isfinite(step0) and step0 > 0):
        raise ValueError(f"step0 must be positive and finite, got {step0}")
    if int(max_evaluations) != max_evaluations or max_evaluations < 1:
        raise ValueError(f"max_evaluations must be a positive integer, got {max_evaluations!r}")
    alpha, history = float(step0), []
    for i in range(1, int(max_evaluations) + 1):
        value = float(phi(alpha))
        history.append((alpha, value))
        if value <= phi0 + c1 * alpha * derphi0 and (accept is None or accept(alpha, value)):
            return LineSearchResult(alpha, value, None, i, 0, True, "Armijo condition satisfied", history)
        alpha *= shrink
    return LineSearchResult(history[-1][0], history[-1][1], None, int(max_evaluations), 0, False,
                            f"no acceptable step after {int(max_evaluations)} evaluations", history)


def _cubic_min(a: float, fa: float, fpa: float, b: float, fb: float, c: float, fc: float) -> float | None:
    """Minimiser of the cubic through (a, fa, fpa), (b, fb), (c, fc) (as in Nocedal & Wright §3.5)."""
    with np.errstate(all="ignore"):
        C = fpa
        db, dc = b - a, c - a
        denom = (db * dc) ** 2 * (db - dc)
        if denom == 0:
            return None
        d1 = np.array([[dc**2, -(db**2)], [-(dc**3), db**3]])
        A, B = d1 @ np.array([fb - fa - C * db, fc - fa - C * dc]) / denom
        radical = B * B - 3 * A * C
        if A == 0 or radical < 0:
            return None
        x = a + (-B + np.sqrt(radical)) / (3 * A)
    return float(x) if np.isfinite(x) else None


def _quad_min(a: float, fa: float, fpa: float, b: float, fb: float) -> float | None:
    D, C = fa, fpa
    db = b - a
    if db == 0:
        return None
    B = (fb - D - C * db) / db**2
    if B <= 0:
        return None
    x = a - C / (2 * B)
    return float(x) if np.isfinite(x) else None


def strong_wolfe(
    phi: Callable[[float], float],
    derphi: Callable[[float], float],
    phi0: float | None = None,
    derphi0: float | None = None,
    step0: float = 1.0,
    c1: float = 1e-4,
    c2: float = 0.9,
    step_max: float = 100.0,
    max_evaluations: int = 40,
) -> LineSearchResult:
    """Step α satisfying the strong Wolfe conditions (Nocedal & Wright Algorithms 3.5 and 3.6):

        φ(α) ≤ φ(0) + c1 α φ'(0)   and   |φ'(α)| ≤ c2 |φ'(0)|.

    Bracketing phase with doubling steps (capped at ``step_max``), then ``zoom`` with cubic (or
    quadratic, or bisection) interpolation, as ``scipy.optimize.line_search`` does.
    """
    n_phi = n_der = 0
    history: list[tuple[float, float]] = []

    def f(a: float) -> float:
        nonlocal n_phi
        n_phi += 1
        v = float(phi(a))
        history.append((a, v))
        return v

    def g(a: float) -> float:
        nonlocal n_der
        n_der += 1
        return float(derphi(a))

    if phi0 is None:
        phi0 = f(0.0)
    if derphi0 is None:
        derphi0 = g(0.0)
    _check_start(phi0, derphi0, c1, c2)

    def result(a, v, d, ok, msg):
        return LineSearchResult(a, v, d, n_phi, n_der, ok, msg, history)

    def zoom(lo, flo, dlo, hi, fhi):
        a_rec, f_rec = 0.0, phi0
        for i in range(max_evaluations):
            if n_phi >= max_evaluations:
                break
            d = hi - lo
            a_min, b_max = min(lo, hi), max(lo, hi)
            trial = _cubic_min(lo, flo, dlo, hi, fhi, a_rec, f_rec) if i > 0 else None
            if trial is None or not (a_min + 0.2 * abs(d) <= trial <= b_max - 0.2 * abs(d)):
                trial = _quad_min(lo, flo, dlo, hi, fhi)
                if trial is None or not (a_min + 0.1 * abs(d) <= trial <= b_max - 0.1 * abs(d)):
                    trial = lo + 0.5 * d
            ft = f(trial)
            if ft > phi0 + c1 * trial * derphi0 or ft >= flo:
                a_rec, f_rec = hi, fhi
                hi, fhi = trial, ft
            else:
                dt = g(trial)
                if abs(dt) <= -c2 * derphi0:
                    return result(trial, ft, dt, True, "strong Wolfe conditions satisfied")
                if dt * (hi - lo) >= 0:
                    a_rec, f_rec = hi, fhi
                    hi, fhi = lo, flo
                else:
                    a_rec, f_rec = lo, flo
                lo, flo, dlo = trial, ft, dt
        return result(lo, flo, dlo, False, f"zoom did not satisfy the Wolfe conditions in {max_evaluations} evaluations")

    a_prev, f_prev, d_prev = 0.0, phi0, derphi0
    a = min(float(step0), step_max)
    if not a > 0:
        raise ValueError(f"step0 must be positive, got {step0}")
    for i in range(max_evaluations):
        fa = f(a)
        if fa > phi0 + c1 * a * derphi0 or (i > 0 and fa >= f_prev):
            return zoom(a_prev, f_prev, d_prev, a, fa)
        da = g(a)
        if abs(da) <= -c2 * derphi0:
            return result(a, fa, da, True, "strong Wolfe conditions satisfied")
        if da >= 0:
            return zoom(a, fa, da, a_prev, f_prev)
        if a >= step_max:
            return result(a, fa, da, False, f"reached step_max = {step_max} without satisfying the curvature condition")
        a_prev, f_prev, d_prev = a, fa, da
        a = min(2.0 * a, step_max)
        if n_phi >= max_evaluations:
            break
    return result(a_prev, f_prev, d_prev, False, f"no strong Wolfe step in {max_evaluations} evaluations")
