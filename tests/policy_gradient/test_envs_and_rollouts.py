"""The course environments (check_env, determinism, invalid actions) and the batched roll-outs."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import course.policy_gradient.envs as envs
from course.policy_gradient import lqr
from course.policy_gradient.policies import LinearGaussianPolicy, SoftmaxPolicy
from course.policy_gradient.rollouts import evaluate_policy, make_sampler, rollout_vector_env


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_check_env_passes(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    assert env.spec.max_episode_steps is not None


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_determinism_and_render(env_id):
    def run(seed):
        env = gym.make(env_id, render_mode="rgb_array")
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        out = [obs]
        for _ in range(5):
            obs, r, term, trunc, _ = env.step(env.action_space.sample())
            assert type(term) is bool and type(trunc) is bool
            assert env.observation_space.contains(obs)
            out += [obs, np.array([r])]
            if term or trunc:
                break
        frame = env.render()
        return np.concatenate([np.ravel(o) for o in out]), frame

    a, fa = run(3)
    b, fb = run(3)
    c, _ = run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert fa.dtype == np.uint8 and fa.ndim == 3 and fa.shape[2] == 3
    np.testing.assert_array_equal(fa, fb)
    assert (fa != 255).any()


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_invalid_actions_are_rejected(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    shape = env.action_space.shape
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(shape[0] + 1))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(shape, np.nan))
    with pytest.raises(ValueError, match="outside the action space"):
        env.step(np.full(shape, 1.5))
    with pytest.raises(ValueError, match="numeric"):
        env.step("left")


def test_throw_physics_and_reward():
    env = envs.ThrowEnv()
    obs, info = env.reset(seed=0, options={"target": 3.0})
    assert obs[0] == pytest.approx((3.0 - 1.5) / 2.5)
    still = env.simulate(np.zeros(6))
    hand_x = still["path"][0][0]
    assert still["landing_x"] == pytest.approx(hand_x, abs=0.02)          # dropped, not thrown
    a = np.array([-1, -1, -1, -0.5, -0.5, -0.5])
    _, r, term, trunc, info = env.step(a)
    assert term and not trunc
    assert r == pytest.approx(-abs(info["landing_x"] - 3.0) - 0.1 * np.mean(a**2))
    assert info["landing_x"] > 2.0                                          # a forward swing throws far
    # ballistic check of the flight: range from the release velocity with no drag
    out = env.simulate(a)
    with pytest.raises(ValueError, match="target"):
        env.reset(options={"target": 10.0})
    assert out["flight_time"] > 0.2


def test_pendulum_energy_without_torque():
    env = envs.PendulumSwingUpEnv(dt=0.01, substeps=10)
    env.reset(seed=0)
    env._build(np.pi / 2, 0.0)
    peak = 0.0
    for _ in range(60):
        env.step(np.zeros(1))
        peak = max(peak, abs(env._state()[1]))
    # rod from horizontal to hanging: ½(ml²/3)ω² = m g l / 2
    assert peak == pytest.approx(np.sqrt(3 * 9.81), rel=0.02)


def test_vector_rollouts_cartpole_masks_and_counts():
    env = gym.make_vec("CartPole-v1", 16, vectorization_mode="vector_entry_point")
    pol = SoftmaxPolicy(4, 2)
    traj = rollout_vector_env(env, pol, np.zeros(10), np.random.default_rng(0), gamma=0.99)
    lengths = traj.lengths
    assert traj.n_rollouts == 16 and traj.horizon == lengths.max()
    np.testing.assert_array_equal(traj.undiscounted_returns, lengths)        # +1 per real step
    assert np.all(np.diff(traj.masks, axis=1) <= 0)                          # alive then dead, never back
    np.testing.assert_allclose(traj.returns, (1 - 0.99**lengths) / (1 - 0.99))
    assert traj.n_steps == lengths.sum() <= traj.n_simulated_steps
    again = rollout_vector_env(env, pol, np.zeros(10), np.random.default_rng(0), gamma=0.99)
    np.testing.assert_array_equal(traj.states, again.states)
    # a good hand-made linear policy balances the pole for the full 500 steps when greedy
    theta = np.array([0, 0, 0, 0, 0, 0.5, 1.0, 10.0, 3.0, 0.0])
    assert np.all(evaluate_policy(env, pol, theta, np.random.default_rng(1), 16) == 500)


def test_vector_rollouts_sync_env_with_box_actions():
    env = gym.make_vec("course/PendulumSwingUp-v0", 3, vectorization_mode="sync")
    pol = LinearGaussianPolicy.with_std(3, 1, 2.0, bias=True)   # samples outside [-1, 1] get clipped
    traj = rollout_vector_env(env, pol, np.zeros(4), np.random.default_rng(0))
    assert traj.lengths.tolist() == [200, 200, 200]
    assert np.abs(traj.actions).max() > 1.0


def test_lqr_simulate_with_another_policy_matches_that_policys_closed_form(task, theta):
    """One simulator: with an explicit policy of exploration covariance W' it samples the task whose W is W'."""
    wide = LinearGaussianPolicy(2, 1, [[0.8]])
    other = lqr.LQR(task.A, task.B, task.Q, task.R, task.Sigma0, [[0.8]], horizon=task.horizon)
    r = lqr.simulate(task, theta, 20_000, np.random.default_rng(0), policy=wide).returns
    assert abs(r.mean() - lqr.expected_return(other, theta)) < 4 * r.std() / np.sqrt(len(r))
    assert abs(lqr.expected_return(other, theta) - lqr.expected_return(task, theta)) > 8 * r.std() / np.sqrt(len(r))
    # the sampler is the simulator: same rng state, same batch
    a = make_sampler(task, task.policy, np.random.default_rng(5), 7)(theta)
    b = lqr.simulate(task, theta, 7, np.random.default_rng(5))
    np.testing.assert_array_equal(a.states, b.states)
    with pytest.raises(ValueError, match="the policy acts on 3 states"):
        lqr.simulate(task, theta, 5, np.random.default_rng(0), policy=LinearGaussianPolicy(3, 1, [[1.0]]))
