"""Basic random search (Mania, Guy & Recht 2018) against hand computation and closed forms."""

import numpy as np
import pytest

from course.policy_gradient import lqr
from course.policy_gradient import training as T
from course.policy_gradient.random_search import random_search_estimator, random_search_step


def test_step_by_hand():
    delta = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    rp, rm = np.array([3.0, 1.0, 0.0]), np.array([1.0, 2.0, 5.0])
    # all three kept (V1): Σ (r⁺ - r⁻) δ = 2·e1 - 1·e2 - 5·(1, 1) = (-3, -6); σ_R = std of the six returns
    d, g = random_search_step(delta, rp, rm, exploration=0.5)
    sigma = np.std([3.0, 1.0, 0.0, 1.0, 2.0, 5.0])
    np.testing.assert_allclose(d, np.array([-3.0, -6.0]) / (3 * sigma))
    np.testing.assert_allclose(g, np.array([-3.0, -6.0]) / (2 * 0.5 * 3))
    # top b = 2 by max(r⁺, r⁻): directions 3 (max 5) and 1 (max 3); σ_R over their four returns
    d, _ = random_search_step(delta, rp, rm, exploration=0.5, top=2)
    np.testing.assert_allclose(d, (-5.0 * delta[2] + 2.0 * delta[0]) / (2 * np.std([0.0, 3.0, 5.0, 1.0])))
    # nothing to learn from equal returns: no step (not a division by zero)
    d, _ = random_search_step(delta, np.ones(3), np.ones(3), exploration=0.5)
    np.testing.assert_array_equal(d, 0.0)


def test_gradient_is_unbiased_on_a_quadratic():
    """For a quadratic J, J(θ+νδ) - J(θ-νδ) = 2ν δᵀ∇J exactly and E[δδᵀ] = I, so the estimate's
    mean over 400 iterations of 8 directions is ∇J within 4 standard errors per component."""
    a = np.array([[3.0, 1.0, 0.0], [1.0, 2.0, 0.5], [0.0, 0.5, 1.0]])
    opt = np.array([1.0, -2.0, 0.5])
    j = lambda th: -0.5 * (th - opt) @ a @ (th - opt)
    theta = np.zeros(3)
    est = random_search_estimator(j, 3, np.random.default_rng(0), n_directions=8, exploration=0.3)
    g = np.array([est(theta).gradient for _ in range(400)])
    truth = -a @ (theta - opt)
    z = (g.mean(axis=0) - truth) / (g.std(axis=0, ddof=1) / np.sqrt(len(g)))
    assert np.all(np.abs(z) < 4), z


def test_random_search_solves_the_lqr_with_exact_returns(task):
    """With the closed-form J as the return, V1 random search from θ = 0 (gap 3.1) comes within
    1 % of J* in 60 iterations (step α = 0.1, ν = 0.1, 4 directions)."""
    jstar = lqr.optimal_return(task)
    j = lambda th: lqr.expected_return(task, th)
    est = random_search_estimator(j, 2, np.random.default_rng(0), n_directions=4, exploration=0.1)
    hist = T.train(est, np.zeros(2), T.constant_step(0.1), 60, evaluate=j)
    assert (jstar - hist.eval_return[-1]) / abs(jstar) < 0.01


def test_counts_the_roll_outs(task):
    est = random_search_estimator(lambda th: lqr.simulate(task, th, 3, np.random.default_rng(1)), 2,
                                  np.random.default_rng(0), n_directions=5, exploration=0.1)
    assert est(np.zeros(2)).n_env_steps == 2 * 5 * 3 * task.horizon


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(delta=np.zeros((3, 2)), r_plus=np.zeros(2), r_minus=np.zeros(3), exploration=0.1), "r_plus"),
        (dict(delta=np.zeros((3, 2)), r_plus=np.zeros(3), r_minus=np.zeros(3), exploration=0.0), "exploration"),
        (dict(delta=np.zeros((3, 2)), r_plus=np.zeros(3), r_minus=np.zeros(3), exploration=0.1, top=4), "top"),
        (dict(delta=np.zeros((3, 2)), r_plus=np.full(3, np.nan), r_minus=np.zeros(3), exploration=0.1), "finite"),
    ],
)
def test_bad_input_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        random_search_step(**kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_params=0), "n_params"),
        (dict(rng=None), "rng"),
        (dict(n_directions=0), "n_directions"),
        (dict(n_directions=2.5), "n_directions"),
        (dict(exploration=np.nan), "exploration"),
        (dict(top=9), "top"),
    ],
)
def test_estimator_refuses_bad_input(kwargs, match):
    args = dict(evaluate=lambda th: 0.0, n_params=2, rng=np.random.default_rng(0), n_directions=8, exploration=0.1)
    with pytest.raises(ValueError, match=match):
        random_search_estimator(**{**args, **kwargs})


@pytest.mark.parametrize("theta, match", [(np.array([np.nan, 0.0]), "theta"), (np.zeros(3), "theta")])
def test_estimate_refuses_bad_theta(theta, match):
    est = random_search_estimator(lambda th: 0.0, 2, np.random.default_rng(0))
    with pytest.raises(ValueError, match=match):
        est(theta)


def test_nan_return_is_named():
    est = random_search_estimator(lambda th: float("nan"), 2, np.random.default_rng(0))
    with pytest.raises(ValueError, match="r_plus"):
        est(np.zeros(2))
