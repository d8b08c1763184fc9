"""LogisticPolicy (2-action softmax with one logit difference) against finite differences, Monte-Carlo
and the redundant SoftmaxPolicy; its natural gradient against the softmax's minimum-norm one."""

import gymnasium as gym
import numpy as np
import pytest

from course.policy_gradient import likelihood_ratio as lr
from course.policy_gradient import natural_gradient as ng
from course.policy_gradient.policies import LogisticPolicy, SoftmaxPolicy
from course.policy_gradient.rollouts import rollout_vector_env

from course.policy_gradient.finite_differences import central_differences

SCALE = np.array([1.0, 2.0, 0.5])


def test_logistic_scores_fisher_kl():
    pol = LogisticPolicy(3, state_scale=SCALE)
    rng = np.random.default_rng(0)
    theta = rng.standard_normal(pol.n_params)
    obs = rng.standard_normal((6, 3))
    act = pol.sample(theta, obs, rng)
    fd = central_differences(lambda t: pol.log_prob(t, obs, act), theta)
    np.testing.assert_allclose(pol.grad_log_prob(theta, obs, act), fd, rtol=1e-6, atol=1e-8)
    # Fisher = E_a[s sᵀ] exactly: enumerate both actions
    p = pol.probs(theta, obs)
    s0 = pol.grad_log_prob(theta, obs, np.zeros(6, dtype=np.int64))
    s1 = pol.grad_log_prob(theta, obs, np.ones(6, dtype=np.int64))
    exact = np.einsum("n,ni,nj->ij", p[:, 0], s0, s0) + np.einsum("n,ni,nj->ij", p[:, 1], s1, s1)
    np.testing.assert_allclose(pol.fisher(theta, obs), exact / 6, rtol=1e-12)
    assert np.linalg.eigvalsh(pol.fisher(theta, obs)).min() > 0        # not singular (cf. softmax)
    d = 1e-3 * rng.standard_normal(pol.n_params)
    assert pol.kl(theta, theta + d, obs).mean() == pytest.approx(0.5 * d @ pol.fisher(theta, obs) @ d, rel=1e-2)
    assert np.all(pol.kl(theta, theta, obs) == pytest.approx(0.0, abs=1e-15))
    # extreme logits stay finite
    assert np.all(np.isfinite(pol.log_prob(1e4 * theta, obs, act)))


def test_logistic_equals_softmax_with_zero_first_row():
    lo, so = LogisticPolicy(3, state_scale=SCALE), SoftmaxPolicy(3, 2, state_scale=SCALE)
    rng = np.random.default_rng(1)
    theta = rng.standard_normal(4)
    big = np.concatenate([np.zeros(4), theta])
    obs = rng.standard_normal((7, 3))
    act = rng.integers(0, 2, 7)
    np.testing.assert_allclose(lo.probs(theta, obs), so.probs(big, obs), rtol=1e-12)
    np.testing.assert_allclose(lo.log_prob(theta, obs, act), so.log_prob(big, obs, act), rtol=1e-12)
    np.testing.assert_array_equal(lo.mode(theta, obs), so.mode(big, obs))
    a = lo.sample(theta, np.repeat(obs[:1], 40_000, axis=0), np.random.default_rng(2))
    p1 = lo.probs(theta, obs[:1])[0, 1]
    assert abs(a.mean() - p1) < 4 * np.sqrt(p1 * (1 - p1) / len(a))
    with pytest.raises(ValueError, match="integers in"):
        lo.log_prob(theta, obs[:2], np.array([0, 2]))


def test_logistic_natural_gradient_is_softmax_min_norm_natural_gradient():
    """Softmax Θ = (Θ₀, Θ₁) ↦ θ = Θ₁ - Θ₀ = AΘ; F_s = AᵀF_lA, g_s = Aᵀg_l, so A·pinv(F_s)g_s = F_l⁻¹g_l."""
    env = gym.make_vec("CartPole-v1", 20, vectorization_mode="vector_entry_point")
    scale = np.array([2.4, 2.0, 0.21, 2.0])
    lo, so = LogisticPolicy(4, state_scale=scale), SoftmaxPolicy(4, 2, state_scale=scale)
    theta = np.array([0.3, 0.5, 2.0, 1.0, 0.1])
    traj = rollout_vector_env(env, lo, theta, np.random.default_rng(3))
    big = np.concatenate([-0.5 * theta, 0.5 * theta])
    for kind in ("per_step", "policy"):
        d_l = ng.natural_gradient(lo, theta, traj, baseline="state", fisher_kind=kind, damping=0.0).direction
        d_s = ng.natural_gradient(so, big, traj, baseline="state", fisher_kind=kind, damping=1e-10, solver="pinv").direction
        np.testing.assert_allclose(d_s[5:] - d_s[:5], d_l, rtol=1e-6, atol=1e-8)
    g_l = lr.likelihood_ratio_gradient(lo, theta, traj, "gpomdp", "state").gradient
    g_s = lr.likelihood_ratio_gradient(so, big, traj, "gpomdp", "state").gradient
    np.testing.assert_allclose(g_s, np.concatenate([-g_l, g_l]), rtol=1e-10, atol=1e-12)
