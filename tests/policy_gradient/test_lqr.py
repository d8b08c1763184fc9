"""Closed-form LQR quantities against finite differences and Monte-Carlo roll-outs."""

import numpy as np
import pytest

from course.policy_gradient import lqr
from course.policy_gradient.likelihood_ratio import step_scores

from course.policy_gradient.finite_differences import central_differences


@pytest.mark.parametrize("make", [
    lambda: lqr.default_lqr(),
    lambda: lqr.ill_conditioned_lqr(),
    lambda: lqr.default_lqr(horizon=None, gamma=0.9),
    lambda: lqr.default_lqr(horizon=7, gamma=0.8),
])
def test_gradient_matches_central_differences_of_closed_form(make):
    task = make()
    rng = np.random.default_rng(3)
    for _ in range(3):
        th = lqr.optimal_theta(task) + 0.3 * rng.standard_normal(task.n_params) * np.abs(lqr.optimal_theta(task))
        g = lqr.return_gradient(task, th)
        fd = central_differences(lambda t: lqr.expected_return(task, t), th, h=1e-6 * max(1, np.abs(th).max()))
        np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6 * np.abs(g).max())


def test_gradient_multi_input_task():
    rng = np.random.default_rng(0)
    a = 0.5 * rng.standard_normal((3, 3))
    b = rng.standard_normal((3, 2))
    task = lqr.LQR(a, b, np.eye(3), np.diag([0.2, 0.5]), np.eye(3), 0.1 * np.eye(2), gamma=0.95, horizon=9,
                   process_noise=0.01 * np.eye(3))
    th = 0.1 * rng.standard_normal(6)
    fd = central_differences(lambda t: lqr.expected_return(task, t), th)
    np.testing.assert_allclose(lqr.return_gradient(task, th), fd, rtol=1e-6, atol=1e-8)


def test_infinite_horizon_is_limit_of_finite_horizon():
    inf = lqr.default_lqr(horizon=None, gamma=0.9)
    fin = lqr.default_lqr(horizon=400, gamma=0.9)
    th = np.array([-0.3, -0.8])
    assert lqr.expected_return(inf, th) == pytest.approx(lqr.expected_return(fin, th), rel=1e-10)
    np.testing.assert_allclose(lqr.return_gradient(inf, th), lqr.return_gradient(fin, th), rtol=1e-9)
    np.testing.assert_allclose(lqr.fisher_matrix(inf, th, "discounted"), lqr.fisher_matrix(fin, th, "discounted"), rtol=1e-9)


def test_monte_carlo_return_and_moments(task, theta):
    traj = lqr.simulate(task, theta, 40_000, np.random.default_rng(1))
    r = traj.returns
    z = (r.mean() - lqr.expected_return(task, theta)) / (r.std(ddof=1) / np.sqrt(len(r)))
    assert abs(z) < 4
    sig = lqr.state_moments(task, theta)
    xx = np.einsum("nki,nkj->nkij", traj.states, traj.states)
    se = xx.std(axis=0, ddof=1) / np.sqrt(len(r))
    zmax = np.max(np.abs(xx.mean(axis=0) - sig)[se > 0] / se[se > 0])
    assert zmax < 5


def test_fisher_closed_form_vs_monte_carlo_scores(task, theta, lqr_policy):
    traj = lqr.simulate(task, theta, 20_000, np.random.default_rng(2))
    s = step_scores(lqr_policy, theta, traj).sum(axis=1)
    outer = s[:, :, None] * s[:, None, :]
    se = outer.std(axis=0, ddof=1) / np.sqrt(len(s))
    f = lqr.fisher_matrix(task, theta, "trajectory")
    assert np.max(np.abs(outer.mean(axis=0) - f) / se) < 4.5
    assert lqr.fisher_matrix(task, theta, "average") == pytest.approx(f / task.horizon)


def test_fisher_is_hessian_of_trajectory_kl(task, theta):
    # KL(p_θ || p_θ') = Σ_k E_θ[½ (θ-θ')x_k W⁻¹ ...] for a fixed-covariance Gaussian: exactly ½ δᵀFδ.
    f = lqr.fisher_matrix(task, theta, "trajectory")
    sig = lqr.state_moments(task, theta).sum(axis=0)
    d = np.array([0.03, -0.05]).reshape(1, 2)
    kl = 0.5 * np.trace(d.T @ np.linalg.inv(task.W) @ d @ sig)
    assert kl == pytest.approx(0.5 * d.ravel() @ f @ d.ravel())


def test_optimal_theta_is_stationary_and_best(task):
    th = lqr.optimal_theta(task)
    assert np.linalg.norm(lqr.return_gradient(task, th)) < 1e-6
    j = lqr.optimal_return(task)
    rng = np.random.default_rng(0)
    for _ in range(20):
        assert lqr.expected_return(task, th + 0.05 * rng.standard_normal(2)) < j
    inf = lqr.default_lqr(horizon=None, gamma=0.9)
    assert np.linalg.norm(lqr.return_gradient(inf, lqr.optimal_theta(inf))) < 1e-8


def test_rescaling_states_is_a_reparameterisation(task, theta):
    s = np.array([1.0, 30.0])
    other = lqr.rescale_states(task, s)
    th2 = theta / s  # θ' = θ S⁻¹
    assert lqr.expected_return(other, th2) == pytest.approx(lqr.expected_return(task, theta))
    # the Hessian's conditioning worsens by roughly s²
    h1 = central_differences(lambda t: lqr.return_gradient(task, t), lqr.optimal_theta(task), 1e-5)
    h2 = central_differences(lambda t: lqr.return_gradient(other, t), lqr.optimal_theta(other), 1e-7)
    assert np.linalg.cond(h2) > 100 * np.linalg.cond(h1)


def test_invalid_lqr_inputs():
    with pytest.raises(ValueError, match="R must be positive definite"):
        lqr.LQR(np.eye(2), np.ones((2, 1)), np.eye(2), [[0.0]], np.eye(2), [[1.0]])
    with pytest.raises(ValueError, match="B must have shape"):
        lqr.LQR(np.eye(2), np.ones((3, 1)), np.eye(2), [[1.0]], np.eye(2), [[1.0]])
    with pytest.raises(ValueError, match="gamma < 1"):
        lqr.LQR(np.eye(2), np.ones((2, 1)), np.eye(2), [[1.0]], np.eye(2), [[1.0]], gamma=1.0, horizon=None)
    task = lqr.default_lqr()
    with pytest.raises(ValueError, match="theta must have shape"):
        lqr.expected_return(task, np.zeros(3))
    with pytest.raises(ValueError, match="unstable"):
        lqr.expected_return(lqr.default_lqr(horizon=None, gamma=0.99), np.array([0.0, 5.0]))
    with pytest.raises(ValueError, match="Generator"):
        lqr.simulate(task, np.zeros(2), 10, rng=0)
