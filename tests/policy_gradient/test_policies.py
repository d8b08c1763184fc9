"""Policies: scores against finite differences of log π, Fisher against Monte-Carlo, KL against Fisher."""

import numpy as np
import pytest

from course.policy_gradient.policies import LinearGaussianPolicy, SoftmaxPolicy

from course.policy_gradient.finite_differences import central_differences

POLICIES = [
    LinearGaussianPolicy(3, 2, np.array([[0.5, 0.1], [0.1, 0.3]]), bias=True),
    LinearGaussianPolicy.with_std(2, 1, 0.7),
    SoftmaxPolicy(3, 4, state_scale=np.array([1.0, 2.0, 0.5])),
    SoftmaxPolicy(4, 2, bias=False),
]


@pytest.mark.parametrize("policy", POLICIES)
def test_grad_log_prob_matches_finite_differences(policy):
    rng = np.random.default_rng(0)
    theta = 0.5 * rng.standard_normal(policy.n_params)
    obs = rng.standard_normal((5, policy.n_states))
    act = policy.sample(theta, obs, rng)
    fd = central_differences(lambda t: policy.log_prob(t, obs, act), theta)
    np.testing.assert_allclose(policy.grad_log_prob(theta, obs, act), fd, rtol=1e-6, atol=1e-8)
    # leading axes are kept
    assert policy.grad_log_prob(theta, obs[None], act[None]).shape == (1, 5, policy.n_params)


@pytest.mark.parametrize("policy", POLICIES)
def test_fisher_matches_monte_carlo_and_kl(policy):
    rng = np.random.default_rng(1)
    theta = 0.5 * rng.standard_normal(policy.n_params)
    obs = np.repeat(rng.standard_normal((4, policy.n_states)), 5000, axis=0)
    s = policy.grad_log_prob(theta, obs, policy.sample(theta, obs, rng))
    outer = s[:, :, None] * s[:, None, :]
    se = outer.std(axis=0, ddof=1) / np.sqrt(len(s))
    f = policy.fisher(theta, obs)
    assert np.max(np.abs(outer.mean(axis=0) - f) / np.maximum(se, 1e-12)) < 5
    d = 1e-3 * rng.standard_normal(policy.n_params)
    assert policy.kl(theta, theta + d, obs).mean() == pytest.approx(0.5 * d @ f @ d, rel=2e-2)
    assert np.mean(s, axis=0) == pytest.approx(np.zeros(policy.n_params), abs=5 * np.max(se) ** 0.5 + 0.05)


def test_softmax_sampling_frequencies():
    p = SoftmaxPolicy(1, 3, bias=True)
    theta = np.array([0.0, 0.0, 1.0, -1.0, 2.0, 0.5])
    obs = np.zeros((60_000, 1))
    a = p.sample(theta, obs, np.random.default_rng(0))
    freq = np.bincount(a, minlength=3) / len(a)
    prob = p.probs(theta, obs[:1])[0]
    assert np.all(np.abs(freq - prob) < 4 * np.sqrt(prob * (1 - prob) / len(a)))
    assert p.mode(theta, obs[:1])[0] == np.argmax(prob)


def test_gaussian_sampling_moments():
    p = LinearGaussianPolicy(2, 2, np.array([[1.0, 0.5], [0.5, 2.0]]))
    theta = np.array([1.0, 0.0, -1.0, 2.0])
    obs = np.tile([[0.5, -1.0]], (50_000, 1))
    u = p.sample(theta, obs, np.random.default_rng(0))
    np.testing.assert_allclose(u.mean(axis=0), p.mode(theta, obs[:1])[0], atol=0.03)
    np.testing.assert_allclose(np.cov(u.T), p.cov, atol=0.05)


def test_policy_input_validation():
    p = SoftmaxPolicy(2, 3)
    with pytest.raises(ValueError, match="theta must have shape"):
        p.probs(np.zeros(5), np.zeros((1, 2)))
    with pytest.raises(ValueError, match="last axis of length 2"):
        p.probs(np.zeros(9), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="integers in"):
        p.log_prob(np.zeros(9), np.zeros((2, 2)), np.array([0, 3]))
    with pytest.raises(ValueError, match="positive definite"):
        LinearGaussianPolicy(2, 1, [[-1.0]])
    with pytest.raises(ValueError, match="actions must have shape"):
        LinearGaussianPolicy(2, 1, [[1.0]]).log_prob(np.zeros(2), np.zeros((3, 2)), np.zeros((3, 2)))
