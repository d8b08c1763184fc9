"""The swing-up policy class (features.py) and the batched pymunk pendulum (envs/pendulum_vector.py), and that PendulumSwingUp is learned."""

import gymnasium as gym
import numpy as np
import pytest

import course.policy_gradient.envs as course_envs
from course.policy_gradient import comparison as C
from course.policy_gradient.envs.pendulum_vector import PendulumSwingUpVectorEnv
from course.policy_gradient.features import FeaturePolicy, SwingUpFeatures, quadratic_features, upright_fraction
from course.policy_gradient.policies import LinearGaussianPolicy
from course.policy_gradient.rollouts import rollout_vector_env

ENV = "course/PendulumSwingUp-v0"
gym.register_envs(course_envs)


def test_vector_env_equals_single_envs_step_for_step():
    """Same seeds, same actions: the batched env gives the observations, rewards and flags of n
    independent single environments (SyncVectorEnv), through truncation and next-step autoreset."""
    n = 4
    fast = gym.make_vec(ENV, n, vectorization_mode="vector_entry_point")
    ref = gym.make_vec(ENV, n, vectorization_mode="sync")
    assert isinstance(fast.unwrapped, PendulumSwingUpVectorEnv)
    assert fast.observation_space == ref.observation_space and fast.action_space == ref.action_space
    o1, _ = fast.reset(seed=7)
    o2, _ = ref.reset(seed=7)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(0)
    for k in range(203):
        a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        s1, s2 = fast.step(a), ref.step(a)
        np.testing.assert_allclose(s1[0], s2[0], atol=1e-5)
        np.testing.assert_allclose(s1[1], s2[1], rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(s1[2], s2[2])
        np.testing.assert_array_equal(s1[3], s2[3])
        assert s1[3].all() == (k == 199)


def test_vector_env_gives_the_single_envs_trajectories():
    """A whole batch of roll-outs of the stochastic swing-up policy with the same generator: the
    batched env and SyncVectorEnv over single envs give the same states, actions, rewards and returns."""
    task = C.swing_up_task()
    theta = np.array([3.0, -10.0, -10.0])
    out = [rollout_vector_env(gym.make_vec(ENV, 6, vectorization_mode=mode), task.policy, theta,
                              np.random.default_rng(5), gamma=0.99) for mode in ("vector_entry_point", "sync")]
    for field in ("states", "actions", "masks"):
        np.testing.assert_allclose(getattr(out[0], field), getattr(out[1], field), atol=1e-5)
    np.testing.assert_allclose(out[0].rewards, out[1].rewards, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(out[0].returns, out[1].returns, rtol=1e-6)


def test_vector_env_refuses_bad_input():
    env = PendulumSwingUpVectorEnv(3)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((3, 1)))
    env.reset(seed=0)
    for bad, match in [(np.zeros((2, 1)), "shape"), (np.full((3, 1), np.nan), "finite"), (np.full((3, 1), 2.0), r"\[-1, 1\]"),
                       (np.zeros((3, 1), complex), "real"), ([["a"], ["b"], ["c"]], "numeric")]:
        with pytest.raises(ValueError, match=match):
            env.step(bad)
    for kwargs, match in [({"num_envs": 0}, "num_envs"), ({"num_envs": 2.5}, "num_envs"), ({"num_envs": 2, "mass": -1.0}, "mass"),
                          ({"num_envs": 2, "length": np.nan}, "length"), ({"num_envs": 2, "max_episode_steps": 0}, "max_episode_steps"),
                          ({"num_envs": 2, "render_mode": "rgb_array"}, "render")]:
        with pytest.raises(ValueError, match=match):
            PendulumSwingUpVectorEnv(**kwargs)


def test_energy_feature_is_the_rods_energy():
    """E - E_top from the observation matches ½ I_pivot φ̇² + m g h_c - m g l/2 computed from the pymunk
    body (centre of mass height, I about the pivot by the parallel-axis theorem); pymunk's pivot joint
    lets the rod's end drift from the origin by ~1e-4 of its length, hence the tolerance."""
    env = gym.make(ENV).unwrapped
    env.reset(seed=3)
    for _ in range(20):
        obs, *_ = env.step(np.array([0.7], dtype=np.float32))
    rod = env._rod
    m, l, g = env.mass, env.length, 9.81
    i_pivot = rod.moment + m * (l / 2) ** 2
    energy = 0.5 * i_pivot * rod.angular_velocity**2 + m * g * rod.position.y - m * g * l / 2
    assert SwingUpFeatures().energy(obs) == pytest.approx(energy, rel=1e-3)


def test_energy_pumping_feature_pumps():
    """The policy u = φ₁ (pumping only) raises the energy of a rod hanging near the bottom: dE/dt = τφ̇
    ∝ (E_top - E) φ̇² ≥ 0 until E reaches E_top."""
    feats = SwingUpFeatures()
    pol = FeaturePolicy(feats, LinearGaussianPolicy.with_std(3, 1, 0.1))
    env = gym.make_vec(ENV, 8, vectorization_mode="vector_entry_point")
    traj = rollout_vector_env(env, pol, np.array([3.0, 0.0, 0.0]), np.random.default_rng(0), deterministic=True)
    e = feats.energy(traj.states)
    assert np.median(e[:, -20:].mean(axis=1)) > np.median(e[:, :5].mean(axis=1)) + 3.0
    assert np.all(e[:, -20:].mean(axis=1) > -1.0)


def test_feature_policy_delegates_to_the_inner_policy():
    feats = SwingUpFeatures()
    inner = LinearGaussianPolicy.with_std(3, 1, 0.3)
    pol = FeaturePolicy(feats, inner)
    x = np.random.default_rng(0).standard_normal((5, 7, 3))
    theta, u = np.array([1.0, -2.0, 0.5]), np.random.default_rng(1).standard_normal((5, 7, 1))
    phi = feats(x)
    assert phi.shape == (5, 7, 3) and pol.n_params == 3 and pol.n_states == 3 and pol.n_actions == 1
    np.testing.assert_array_equal(pol.grad_log_prob(theta, x, u), inner.grad_log_prob(theta, phi, u))
    np.testing.assert_array_equal(pol.mode(theta, x), inner.mode(theta, phi))
    np.testing.assert_array_equal(pol.fisher(theta, x), inner.fisher(theta, phi))
    with pytest.raises(ValueError, match="inputs"):
        FeaturePolicy(feats, LinearGaussianPolicy.with_std(4, 1, 0.3))
    for kwargs, match in [({"max_torque": 0.0}, "max_torque"), ({"mass": np.nan}, "mass"), ({"length": "1"}, "length")]:
        with pytest.raises(ValueError, match=match):
            SwingUpFeatures(**kwargs)
    with pytest.raises(ValueError, match="states"):
        feats(np.full((2, 3), np.inf))
    with pytest.raises(ValueError, match="last axis"):
        feats(np.zeros((2, 4)))


def test_quadratic_features_and_upright_fraction():
    x = np.array([[1.0, 2.0]])
    np.testing.assert_array_equal(quadratic_features(x), [[1.0, 2.0, 1.0, 2.0, 4.0]])
    np.testing.assert_array_equal(quadratic_features(x, cross_terms=False), [[1.0, 2.0, 1.0, 4.0]])
    up = np.tile([1.0, 0.0, 0.0], (1, 60, 1))
    down = np.tile([-1.0, 0.0, 0.0], (1, 60, 1))
    states = np.concatenate([up, down, up])
    states[2, 5] = [0.0, 1.0, 0.0]  # 90° before the last 50 steps: still counted
    assert upright_fraction(states, np.ones((3, 60))) == pytest.approx(2 / 3)
    with pytest.raises(ValueError, match="last"):
        upright_fraction(states, np.ones((3, 60)), last=61)


def test_swing_up_is_learned_from_zero():
    """Basic random search (α = 1, ν = 1, 6 directions) on the swing-up features, from θ = 0 (the rod
    just hangs: no episode upright, mean return about -1300), within 10 iterations of 12 roll-outs
    reaches the task's success criterion on 20 held-out greedy episodes — 90 % of them within 15° of
    upright for their last 50 steps — and a mean return better than -π²·T/4, the cost of 50 of the
    200 steps hanging at the bottom (π² each). A few seconds of CPU."""
    task = C.swing_up_task(n_iterations=10, eval_every=2)
    run = C.run_method(task, "random search", {"alpha": 1.0, "exploration": 1.0}, seed=0)
    assert run.scores[0] == 0.0 and not run.diverged
    assert run.success and run.final >= task.target == 0.9
    env = gym.make_vec(ENV, 20, vectorization_mode="vector_entry_point")
    start = rollout_vector_env(env, task.policy, task.theta0, np.random.default_rng(1), deterministic=True)
    end = rollout_vector_env(env, task.policy, run.theta, np.random.default_rng(1), deterministic=True)
    assert start.undiscounted_returns.mean() < -np.pi**2 * 200 / 2
    assert end.undiscounted_returns.mean() > -np.pi**2 * 200 / 4, end.undiscounted_returns
