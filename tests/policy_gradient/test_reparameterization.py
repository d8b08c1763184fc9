"""Chain-rule Hessian, conditioning, and the invariance of Newton and natural-gradient steps."""

import numpy as np
import pytest

from course.policy_gradient import reparameterization as rp

from course.policy_gradient.finite_differences import central_differences


def test_chain_rule_hessian_matches_finite_differences():
    # f(y) = y0² y1 + sin(y1), g(x) = (x0 x1, x0 + x1²)
    f = lambda y: y[0] ** 2 * y[1] + np.sin(y[1])
    g = lambda x: np.array([x[0] * x[1], x[0] + x[1] ** 2])
    x = np.array([0.7, -0.4])
    y = g(x)
    jac = np.array([[x[1], x[0]], [1.0, 2 * x[1]]])
    grad_f = np.array([2 * y[0] * y[1], y[0] ** 2 + np.cos(y[1])])
    hess_f = np.array([[2 * y[1], 2 * y[0]], [2 * y[0], -np.sin(y[1])]])
    hess_g = np.array([[[0.0, 1.0], [1.0, 0.0]], [[0.0, 0.0], [0.0, 2.0]]])
    fx = lambda x: f(g(x))
    grad_fd = central_differences(fx, x)
    hess_fd = central_differences(lambda z: central_differences(fx, z, 1e-5), x, 1e-5)
    np.testing.assert_allclose(rp.chain_rule_gradient(jac, grad_f), grad_fd, rtol=1e-7)
    full = rp.chain_rule_hessian(jac, hess_f, grad_f, hess_g)
    np.testing.assert_allclose(full, hess_fd, rtol=1e-4, atol=1e-6)
    # without the second-order term the Hessian is wrong away from a critical point
    assert np.abs(rp.chain_rule_hessian(jac, hess_f) - hess_fd).max() > 0.1


def test_tiny_network_hessian_at_minimum_is_gauss_newton():
    rng = np.random.default_rng(0)
    x = rng.standard_normal(50)
    y = 2.0 * x
    w = np.array([1.0, 2.0])           # w1 w2 = 2: a minimiser
    loss, grad, hess = rp.tiny_network(w, x, y)
    assert loss == pytest.approx(0.0) and np.allclose(grad, 0)
    gn = np.mean(x * x) * np.outer([2.0, 1.0], [2.0, 1.0])
    np.testing.assert_allclose(hess, gn)
    assert rp.condition_number(hess) == np.inf      # a valley of equivalent solutions
    _, _, h2 = rp.tiny_network(np.array([0.5, 0.5]), x, y)
    hfd = central_differences(lambda v: rp.tiny_network(v, x, y)[1], np.array([0.5, 0.5]))
    np.testing.assert_allclose(h2, hfd, rtol=1e-6)


def test_iterations_grow_with_condition_number_newton_does_not():
    out = rp.iterations_vs_condition([1.0, 10.0, 100.0, 1000.0])
    gd = out["gradient_descent"]
    assert np.all(np.diff(gd) > 0) and gd[-1] > 5 * gd[-2]
    assert np.all(out["newton"] <= 1)
    # measured contraction matches ((κ-1)/(κ+1))²
    f, g, _ = rp.quadratic(np.diag([1.0, 50.0]))
    res = rp.gradient_descent(f, g, np.ones(2), 2 / 51, tol=1e-12)
    v = np.array(res.values)
    assert v[-1] / v[-2] == pytest.approx(rp.gd_rate(50.0), rel=1e-6)


def test_newton_and_natural_gradient_are_invariant_gd_is_not():
    h = np.array([[3.0, 1.0], [1.0, 2.0]])
    s = np.array([[10.0, 0.0], [2.0, 0.1]])    # x = S z
    f, g, hs = rp.quadratic(h)
    fz, gz, hz = rp.quadratic(s.T @ h @ s)
    x0 = np.array([1.0, -1.0])
    z0 = np.linalg.solve(s, x0)
    metric = np.eye(2)
    nx = rp.natural_gradient_descent(f, g, lambda x: metric, x0, 0.1, tol=1e-6)
    nz = rp.natural_gradient_descent(fz, gz, lambda z: rp.pullback_metric(s, metric), z0, 0.1, tol=1e-6)
    assert nx.nit == nz.nit
    np.testing.assert_allclose(s @ nz.xs[3], nx.xs[3])
    assert rp.newton(f, g, hs, x0).nit == rp.newton(fz, gz, hz, z0).nit == 1
    a = 1.0 / np.linalg.eigvalsh(h).max()
    az = 1.0 / np.linalg.eigvalsh(s.T @ h @ s).max()
    assert rp.gradient_descent(fz, gz, z0, az, tol=1e-6).nit > 10 * rp.gradient_descent(f, g, x0, a, tol=1e-6).nit


def test_armijo_gradient_descent_takes_the_first_halved_step_with_sufficient_decrease():
    f, g, _ = rp.quadratic(np.array([[30.0, 4.0], [4.0, 1.0]]))
    res = rp.gradient_descent(f, g, np.array([1.0, -2.0]), "armijo", tol=1e-10)
    assert res.success
    for x, x_next in zip(res.xs[:-1], res.xs[1:]):
        d = -g(x)
        steps = 0.5 ** np.arange(50)
        ok = [a for a in steps if f(x + a * d) <= f(x) - 1e-4 * a * d @ d]
        np.testing.assert_allclose(x_next, x + ok[0] * d, rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="step must be one of 'armijo'"):
        rp.gradient_descent(f, g, np.ones(2), "wolfe")
    with pytest.raises(ValueError, match="not finite"):
        rp.gradient_descent(f, lambda x: np.array([np.nan, 0.0]), np.ones(2), "armijo")
