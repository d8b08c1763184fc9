"""Backtracking Armijo and strong Wolfe line searches, against scipy.optimize.line_search."""

import numpy as np
import pytest
from scipy.optimize import line_search, rosen, rosen_der

from course.line_search import backtracking_armijo, restrict_to_line, strong_wolfe

STARTS = [np.array([-1.2, 1.0]), np.array([0.5, -0.3]), np.array([2.0, 2.0, 1.0]), np.array([-0.5, 0.8, 1.2, 0.1])]


@pytest.mark.parametrize("x", STARTS)
def test_strong_wolfe_matches_scipy_and_satisfies_conditions(x):
    p = -rosen_der(x)
    phi, dphi = restrict_to_line(rosen, rosen_der, x, p)
    c1, c2 = 1e-4, 0.9
    r = strong_wolfe(phi, dphi, c1=c1, c2=c2)
    assert r.success
    assert r.value <= phi(0) + c1 * r.step * dphi(0)
    assert abs(dphi(r.step)) <= c2 * abs(dphi(0)) + 1e-12
    ref = line_search(rosen, rosen_der, x, p, c1=c1, c2=c2)
    assert ref[0] is not None
    assert r.step == pytest.approx(ref[0], rel=1e-6)
    assert r.history and r.nfev == len(r.history) and r.evaluations == r.nfev  # the old name stays an alias


def test_wolfe_small_c2_on_a_quadratic_finds_the_minimiser():
    A = np.diag([1.0, 10.0])
    f = lambda x: 0.5 * x @ A @ x
    g = lambda x: A @ x
    x = np.array([1.0, 1.0])
    p = -g(x)
    exact = (g(x) @ g(x)) / (p @ A @ p)
    phi, dphi = restrict_to_line(f, g, x, p)
    r = strong_wolfe(phi, dphi, c2=0.01)
    assert r.step == pytest.approx(exact, rel=0.02)


def test_armijo_backtracks_to_sufficient_decrease():
    x = np.array([-1.2, 1.0])
    p = -rosen_der(x)
    phi, dphi = restrict_to_line(rosen, rosen_der, x, p)
    r = backtracking_armijo(phi, phi(0), dphi(0), step0=1.0, shrink=0.5, c1=1e-4)
    assert r.success
    assert r.value <= phi(0) + 1e-4 * r.step * dphi(0)
    # the previous (twice longer) step violated it: the step is the first acceptable one
    assert phi(2 * r.step) > phi(0) + 1e-4 * 2 * r.step * dphi(0)
    assert [a for a, _ in r.history] == [0.5**k for k in range(len(r.history))]


def test_bad_inputs():
    phi = lambda a: (a - 1.0) ** 2
    with pytest.raises(ValueError, match="descent"):
        backtracking_armijo(phi, 1.0, 2.0)
    with pytest.raises(ValueError, match="descent"):
        strong_wolfe(phi, lambda a: 2 * (a - 1), 1.0, 0.0)
    with pytest.raises(ValueError, match="c2"):
        strong_wolfe(phi, lambda a: 2 * (a - 1), c1=0.5, c2=0.4)
