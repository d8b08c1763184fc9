"""lqr.sample_returns (the returns-only simulator of the §3.2 sweeps) and lqr.return_moments (the
closed-form mean and noise level of one roll-out's return) against simulate, expected_return,
Monte Carlo and a hand derivation."""

import numpy as np
import pytest

from course.policy_gradient import lqr


def _multi_input_task(process_noise=0.0):
    rng = np.random.default_rng(0)
    return lqr.LQR(0.5 * rng.standard_normal((3, 3)), rng.standard_normal((3, 2)), np.diag([1.0, 0.5, 2.0]),
                   np.array([[0.2, 0.05], [0.05, 0.5]]), np.eye(3), 0.1 * np.eye(2), gamma=0.95, horizon=9,
                   process_noise=process_noise * np.eye(3))


@pytest.mark.parametrize("n", [50, 5000])   # below and above the size where the per-component path takes over
@pytest.mark.parametrize("make", [lqr.default_lqr, lqr.ill_conditioned_lqr, lambda: lqr.default_lqr(horizon=None, gamma=0.8),
                                  _multi_input_task, lambda: _multi_input_task(0.05)])
def test_sample_returns_are_the_returns_of_simulate(make, n):
    """The same random numbers in the same order: the same roll-outs, to round-off."""
    task = make()
    theta = -0.2 * np.ones(task.n_params)
    fast = lqr.sample_returns(task, theta, n, np.random.default_rng(4))
    slow = lqr.simulate(task, theta, n, np.random.default_rng(4)).returns
    np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=1e-9)


def test_a_stack_of_parameters_gives_one_batch_each(task, theta):
    thetas = theta + np.array([[0.0, 0.0], [0.2, -0.3], [-0.1, 0.4]])
    r = lqr.sample_returns(task, thetas, 20_000, np.random.default_rng(2))
    assert r.shape == (3, 20_000)
    z = (r.mean(axis=1) - [lqr.expected_return(task, t) for t in thetas]) / (r.std(axis=1, ddof=1) / np.sqrt(20_000))
    assert np.all(np.abs(z) < 4)
    assert not np.allclose(r[0], r[1])  # independent roll-outs, not one stream reused


def test_sample_returns_refuses_bad_input(task, theta):
    with pytest.raises(ValueError, match="theta"):
        lqr.sample_returns(task, np.zeros(3), 10, np.random.default_rng(0))
    with pytest.raises(ValueError, match="theta"):
        lqr.sample_returns(task, np.array([np.nan, 0.0]), 10, np.random.default_rng(0))
    with pytest.raises(ValueError, match="n_rollouts"):
        lqr.sample_returns(task, theta, 0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="rng"):
        lqr.sample_returns(task, theta, 10, None)


@pytest.mark.parametrize("make", [lqr.default_lqr, lqr.ill_conditioned_lqr, lambda: lqr.default_lqr(horizon=7, gamma=0.8),
                                  lambda: _multi_input_task(0.05)])
def test_mean_of_the_quadratic_form_is_the_expected_return(make):
    task = make()
    thetas = lqr.optimal_theta(task) + 0.1 * np.random.default_rng(0).standard_normal((4, task.n_params))
    mean, var = lqr.return_moments(task, thetas)
    np.testing.assert_allclose(mean, [lqr.expected_return(task, t) for t in thetas], rtol=1e-10)
    single = [lqr.return_moments(task, t) for t in thetas]          # a stack is its rows, one at a time
    np.testing.assert_allclose(np.array(single), np.stack([mean, var], axis=1), rtol=1e-12)


def test_return_variance_by_hand_for_one_step():
    """H = 1, scalar: r = -(q x² + ρ u²), x ~ N(0, s), u = θx + √w ε, so r = -(a x² + b ε² + c x ε) with
    a = q + ρθ², b = ρw, c = 2ρθ√w and Var = 2a²s² + 2b² + c²s."""
    q, rho, s, w, th = 1.5, 0.3, 0.7, 0.2, -0.8
    task = lqr.LQR(np.array([[0.9]]), np.array([[1.0]]), np.array([[q]]), np.array([[rho]]), np.array([[s]]),
                   np.array([[w]]), horizon=1)
    a, b, c = q + rho * th**2, rho * w, 2 * rho * th * np.sqrt(w)
    mean, var = lqr.return_moments(task, np.array([th]))
    assert var == pytest.approx(2 * a**2 * s**2 + 2 * b**2 + c**2 * s, rel=1e-12)
    assert mean == pytest.approx(-(a * s + b), rel=1e-12)


@pytest.mark.parametrize("make", [lqr.default_lqr, lambda: _multi_input_task(0.05)])
def test_return_variance_against_monte_carlo(make):
    task = make()
    theta = -0.3 * np.ones(task.n_params)
    r = lqr.sample_returns(task, theta, 200_000, np.random.default_rng(5))
    # the sample variance of n draws has relative standard error sqrt((κ - 1)/n), κ the kurtosis
    kurtosis = np.mean((r - r.mean()) ** 4) / r.var() ** 2
    rel_se = np.sqrt((kurtosis - 1) / len(r))
    assert abs(r.var(ddof=1) / lqr.return_moments(task, theta)[1] - 1) < 4 * rel_se


def test_return_moments_needs_a_finite_horizon_and_a_parameter_vector():
    with pytest.raises(ValueError, match="finite horizon"):
        lqr.return_moments(lqr.default_lqr(horizon=None, gamma=0.9), np.zeros(2))
    with pytest.raises(ValueError, match="theta"):
        lqr.return_moments(lqr.default_lqr(), np.zeros((2, 3)))
