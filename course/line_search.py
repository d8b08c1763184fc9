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
    """Outcome of a line search (scipy's vocabulary: ``success``, ``message``, ``nfev``, ``njev``).

    ``step`` α (the best step tried if ``success`` is False), ``value`` φ(α), ``derivative`` φ'(α)
    (None if not evaluated), ``nfev`` calls of φ, ``njev`` calls of φ', ``success``, ``message``, and
    ``history`` the (α, φ(α)) pairs tried, in order.
    """

    step: float
    value: float
    derivative: float | None
    nfev: int
    njev: int
    success: bool
    message: str
    history: list[tuple[float, float]] = field(default_factory=list)

    @property
    def evaluations(self) -> int:
        """Former name of ``nfev`` (kept while callers move to ``nfev``)."""
        return self.nfev


def _real(x: object, name: str) -> float:
    """``x`` as a float; complex, bool and non-numeric values are refused with a message naming ``name``."""
    if isinstance(x, (complex, np.complexfloating)) or (isinstance(x, np.ndarray) and x.dtype.kind == "c"):
        raise ValueError(f"{name} must be real, got the complex value {x!r}")
    if isinstance(x, (bool, np.bool_, str, bytes)):
        raise ValueError(f"{name} must be a real number, got {x!r}")
    try:
        return float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {x!r} ({type(x).__name__})") from None


def _count(x: object, name: str) -> int:
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, np.integer, float, np.floating)) \
            or not np.isfinite(x) or int(x) != x or x < 1:
        raise ValueError(f"{name} must be a positive integer, got {x!r}")
    return int(x)


def _real_vector(x: object, name: str) -> np.ndarray:
    a = np.asarray(x)
    if a.dtype.kind == "c":
        raise ValueError(f"{name} must be real, got complex values")
    return a.astype(float)


def restrict_to_line(
    f: Callable[[np.ndarray], float], grad: Callable[[np.ndarray], np.ndarray], x: np.ndarray, p: np.ndarray
) -> tuple[Callable[[float], float], Callable[[float], float]]:
    """φ(α) = f(x + α p) and φ'(α) = ∇f(x + α p)ᵀ p."""
    x, p = _real_vector(x, "x"), _real_vector(p, "p")
    return (lambda a: float(f(x + a * p))), (lambda a: float(np.dot(grad(x + a * p), p)))


def _check_start(phi0: float, derphi0: float, c1: float, c2: float | None = None) -> tuple[float, float, float]:
    phi0, derphi0, c1 = _real(phi0, "phi0"), _real(derphi0, "derphi0"), _real(c1, "c1")
    if not np.isfinite(phi0) or not np.isfinite(derphi0):
        raise ValueError(f"φ(0) and φ'(0) must be finite, got {phi0}, {derphi0}")
    if not derphi0 < 0:
        raise ValueError(f"p is not a descent direction: φ'(0) = {derphi0} must be negative")
    if not 0 < c1 < 1:
        raise ValueError(f"c1 must lie in (0, 1), got {c1}")
    if c2 is not None and not c1 < _real(c2, "c2") < 1:
        raise ValueError(f"c2 must lie in (c1, 1) = ({c1}, 1), got {c2}")
    return phi0, derphi0, c1


def _check_step0(step0: object) -> float:
    step0 = _real(step0, "step0")
    if not 0 < step0 < np.inf:
        raise ValueError(f"step0 must be positive and finite, got {step0}")
    return step0


def _evaluate(fun: Callable[[float], float], alpha: float, what: str) -> float:
    value = fun(alpha)
    if isinstance(value, (complex, np.complexfloating)):
        raise ValueError(f"{what}({alpha:g}) returned the complex value {value!r}; it must be real")
    return float(value)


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
    """Backtracking line search (Nocedal & Wright Algorithm 3.1; Lecture §2.2).

    Tries α = step0, shrink·α, shrink²·α, ... until the Armijo (sufficient decrease) condition

        φ(α) ≤ φ(0) + c1 α φ'(0)

    holds and, if given, ``accept(α, φ(α))`` is true — an extra acceptance test in the spirit of
    ``scipy.optimize.line_search``'s ``extra_condition`` (the natural gradient's "sampled KL ≤ ε",
    lecture §3.4). A trial whose φ(α) is not finite (NaN or inf) is rejected and shortened, as a step
    outside the objective's domain.

    Parameters
    ----------
    phi : callable
        φ(α), the objective along the direction.
    phi0, derphi0 : float
        φ(0) (finite) and φ'(0) (negative: a descent direction).
    step0 : float
        First trial step, positive and finite.
    shrink : float
        Factor in (0, 1) applied after each rejected trial.
    c1 : float
        Armijo constant in (0, 1).
    max_evaluations : int
        At most this many calls of φ (a positive integer).
    accept : callable, optional
        ``accept(α, φ(α)) -> bool``, asked only for trials that satisfy the Armijo condition.

    Returns
    -------
    LineSearchResult
        ``success`` False (with the last trial as ``step``) when no trial was accepted.

    Examples
    --------
    >>> from course.line_search import backtracking_armijo
    >>> phi = lambda a: (a - 0.3) ** 2          # φ(0) = 0.09, φ'(0) = -0.6
    >>> r = backtracking_armijo(phi, 0.09, -0.6, step0=1.0)
    >>> r.success, r.step, r.nfev, [a for a, _ in r.history]
    (True, 0.5, 2, [1.0, 0.5])
    >>> backtracking_armijo(phi, 0.09, -0.6, accept=lambda a, v: a < 0.2).step   # an extra condition
    0.125
    """
    phi0, derphi0, c1 = _check_start(phi0, derphi0, c1)
    shrink = _real(shrink, "shrink")
    if not 0 < shrink < 1:
        raise ValueError(f"shrink must lie in (0, 1), got {shrink}")
    alpha = _check_step0(step0)
    max_evaluations = _count(max_evaluations, "max_evaluations")
    if accept is not None and not callable(accept):
        raise ValueError(f"accept must be a callable accept(alpha, value) -> bool or None, got {accept!r}")
    history: list[tuple[float, float]] = []
    for i in range(1, max_evaluations + 1):
        value = _evaluate(phi, alpha, "phi")
        history.append((alpha, value))
        if value <= phi0 + c1 * alpha * derphi0 and (accept is None or accept(alpha, value)):
            return LineSearchResult(alpha, value, None, i, 0, True, "Armijo condition satisfied", history)
        alpha *= shrink
    return LineSearchResult(history[-1][0], history[-1][1], None, max_evaluations, 0, False,
                            f"no acceptable step after {max_evaluations} evaluations", history)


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
    """Step α satisfying the strong Wolfe conditions (Nocedal & Wright Algorithms 3.5 and 3.6; Lecture §2.2):

        φ(α) ≤ φ(0) + c1 α φ'(0)   and   |φ'(α)| ≤ c2 |φ'(0)|.

    Bracketing phase with doubling steps (capped at ``step_max``), then ``zoom`` with cubic (or
    quadratic, or bisection) interpolation, as ``scipy.optimize.line_search`` does. A trial where φ or
    φ' is not finite (NaN, inf: outside the objective's domain) counts as too long: it closes the
    bracket, and zoom looks for the Wolfe point before it.

    Parameters
    ----------
    phi, derphi : callable
        φ(α) and φ'(α).
    phi0, derphi0 : float, optional
        φ(0) (finite) and φ'(0) (negative); evaluated when not given.
    step0 : float
        First trial step, positive and finite (capped at ``step_max``).
    c1, c2 : float
        0 < c1 < c2 < 1.
    step_max : float
        Largest step tried (positive; ``np.inf`` for no cap).
    max_evaluations : int
        At most this many calls of φ (a positive integer).

    Returns
    -------
    LineSearchResult
        ``success`` False when no strong Wolfe step was found; ``step`` is then the best step seen.

    Examples
    --------
    >>> from course.line_search import strong_wolfe
    >>> phi = lambda a: (a - 3.0) ** 2          # minimiser at 3: bracketing doubles 1, 2, 4
    >>> dphi = lambda a: 2 * (a - 3.0)
    >>> r = strong_wolfe(phi, dphi, c2=0.1)     # φ(0) and φ'(0) evaluated here: counted in nfev, njev
    >>> r.success, round(r.step, 12), r.nfev, r.njev
    (True, 3.0, 5, 4)
    >>> r = strong_wolfe(lambda a: (a - 0.5) ** 2 if a < 0.8 else float("nan"), lambda a: 2 * (a - 0.5), step0=1.0)
    >>> r.success, r.step                       # NaN beyond 0.8: the bracket closes there
    (True, 0.5)
    """
    n_phi = n_der = 0
    history: list[tuple[float, float]] = []

    def f(a: float) -> float:
        nonlocal n_phi
        n_phi += 1
        v = _evaluate(phi, a, "phi")
        history.append((a, v))
        return v

    def g(a: float) -> float:
        nonlocal n_der
        n_der += 1
        return _evaluate(derphi, a, "derphi")

    c1, c2 = _real(c1, "c1"), _real(c2, "c2")
    step_max = _real(step_max, "step_max")
    if not step_max > 0:
        raise ValueError(f"step_max must be positive (np.inf for no cap), got {step_max}")
    step0 = _check_step0(step0)
    max_evaluations = _count(max_evaluations, "max_evaluations")
    if phi0 is None:
        phi0 = f(0.0)
    if derphi0 is None:
        derphi0 = g(0.0)
    phi0, derphi0, c1 = _check_start(phi0, derphi0, c1, c2)

    def result(a, v, d, ok, msg):
        return LineSearchResult(a, v, d, n_phi, n_der, ok, msg, history)

    def too_long(a: float, fa: float, f_prev: float, first: bool) -> bool:
        return not np.isfinite(fa) or fa > phi0 + c1 * a * derphi0 or (not first and fa >= f_prev)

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
            dt = None if too_long(trial, ft, flo, False) else g(trial)
            if dt is None or not np.isfinite(dt):
                a_rec, f_rec = hi, fhi
                hi, fhi = trial, ft
            else:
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
    a = min(step0, step_max)
    for i in range(max_evaluations):
        fa = f(a)
        if too_long(a, fa, f_prev, i == 0):
            return zoom(a_prev, f_prev, d_prev, a, fa)
        da = g(a)
        if not np.isfinite(da):
            return zoom(a_prev, f_prev, d_prev, a, fa)
        if abs(da) <= -c2 * derphi0:
            return result(a, fa, da, True, "strong Wolfe conditions satisfied")
        if da >= 0:
            return zoom(a, fa, da, a_prev, f_prev)
        if a >= step_max:
            return result(a, fa, da, False, f"reached step_max = {step_max:g} without satisfying the curvature condition")
        a_prev, f_prev, d_prev = a, fa, da
        a = min(2.0 * a, step_max)
        if n_phi >= max_evaluations:
            break
    return result(a_prev, f_prev, d_prev, False, f"no strong Wolfe step in {max_evaluations} evaluations")
