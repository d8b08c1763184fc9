"""Every bad input to the policy-gradient library, with its expected outcome (library review, causes 1,
3, 9, 10 and 12): a ``ValueError`` whose message names what was wrong, or — where there is a right
answer — that answer. Each case is a row of a table; the environment cases run in a subprocess,
because before the fix some of them killed the interpreter inside Chipmunk (SIGABRT)."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

from course.policy_gradient import finite_differences as fdm
from course.policy_gradient import likelihood_ratio as lr
from course.policy_gradient import lqr
from course.policy_gradient import natural_gradient as ng
from course.policy_gradient import reparameterization as rp
from course.policy_gradient import training as T
from course.policy_gradient.envs import CARTPOLE_STATE_SCALE
from course.policy_gradient.policies import LinearGaussianPolicy, LogisticPolicy, SoftmaxPolicy
from course.policy_gradient.rollouts import evaluate_policy, make_sampler, rollout_vector_env
from course.policy_gradient.trajectories import GradientEstimate, Trajectories

NAN, INF = float("nan"), float("inf")
TASK = lqr.default_lqr()
TH = np.array([-0.4, -1.2])
RNG = np.random.default_rng
GAUSS = LinearGaussianPolicy(2, 1, [[0.25]])
SOFT = SoftmaxPolicy(4, 2, state_scale=CARTPOLE_STATE_SCALE)
LOGI = LogisticPolicy(4, state_scale=CARTPOLE_STATE_SCALE)
X4 = np.zeros((3, 4))


def _batch(n=4, t=3, rewards=None, states=None):
    r = np.ones((n, t)) if rewards is None else rewards
    s = np.zeros((n, t, 2)) if states is None else states
    return Trajectories(s, np.zeros((n, t, 1)), r, np.ones((n, t)), r.sum(axis=1))


def _pinv_f():
    return np.array([[1.0, 1.0], [1.0, 1.0]])     # singular: the softmax-like redundancy


# ---------------------------------------------------------------------------------------------- table
# (id, call, message the ValueError must match)
CASES = [
    # cause 3: NaN θ must not act silently
    ("softmax NaN θ: probs", lambda: SOFT.probs(np.full(10, NAN), X4), "theta must be finite"),
    ("softmax NaN θ: mode", lambda: SOFT.mode(np.full(10, NAN), X4), "theta must be finite"),
    ("softmax NaN θ: sample", lambda: SOFT.sample(np.full(10, NAN), X4, RNG(0)), "theta must be finite"),
    ("softmax inf θ: log_prob", lambda: SOFT.log_prob(np.full(10, INF), X4, np.zeros(3, int)), "theta must be finite"),
    ("logistic NaN θ: mode", lambda: LOGI.mode(np.full(5, NAN), X4), "theta must be finite"),
    ("logistic NaN θ: sample", lambda: LOGI.sample(np.full(5, NAN), X4, RNG(0)), "theta must be finite"),
    ("gaussian NaN θ: sample", lambda: GAUSS.sample(np.array([NAN, 0.0]), np.zeros((3, 2)), RNG(0)), "theta must be finite"),
    ("gaussian NaN θ: mode", lambda: GAUSS.mode(np.array([NAN, 0.0]), np.zeros((3, 2))), "theta must be finite"),
    ("complex θ", lambda: GAUSS.mode(np.array([1j, 0.0]), np.zeros((3, 2))), "theta must be real"),
    ("string θ", lambda: GAUSS.mode("0 0", np.zeros((3, 2))), "theta must be a numeric array"),
    ("policy.sample rng=None", lambda: GAUSS.sample(np.zeros(2), np.zeros((3, 2)), None), "rng must be a numpy.random.Generator"),
    ("softmax sample rng=seed", lambda: SOFT.sample(np.zeros(10), X4, 3), "rng must be a numpy.random.Generator"),
    ("NaN states", lambda: SOFT.probs(np.zeros(10), np.full((3, 4), NAN)), "states must be finite"),
    ("complex states", lambda: SOFT.probs(np.zeros(10), np.zeros((3, 4)) + 0j), "states must be real"),
    ("with_std(inf)", lambda: LinearGaussianPolicy.with_std(2, 1, INF), "std must be finite"),
    ("with_std(nan)", lambda: LinearGaussianPolicy.with_std(2, 1, NAN), "std must be finite"),
    ("with_std(0)", lambda: LinearGaussianPolicy.with_std(2, 1, 0.0), "std must be positive"),
    ("with_std(-1)", lambda: LinearGaussianPolicy.with_std(2, 1, -1.0), "std must be positive"),
    ("with_std wrong length", lambda: LinearGaussianPolicy.with_std(2, 2, [1.0, 1.0, 1.0]), "std must be a number or have shape"),
    ("cov NaN", lambda: LinearGaussianPolicy(2, 1, [[NAN]]), "cov must be finite"),
    ("cov complex", lambda: LinearGaussianPolicy(2, 1, [[1 + 1j]]), "cov must be real"),
    ("cov not positive definite", lambda: LinearGaussianPolicy(2, 1, [[-1.0]]), "positive definite"),
    ("n_states = 2.5", lambda: SoftmaxPolicy(2.5, 2), "n_states must be an integer"),
    ("n_actions = 0", lambda: LinearGaussianPolicy(2, 0, np.eye(1)), "n_actions must be an integer ≥ 1"),
    ("state_scale NaN", lambda: SoftmaxPolicy(4, 2, state_scale=[1.0, NAN, 1.0, 1.0]), "state_scale must be finite"),
    ("state_scale 0", lambda: LogisticPolicy(4, state_scale=[1.0, 0.0, 1.0, 1.0]), "state_scale must be 4 positive"),
    ("state_scale wrong shape", lambda: LogisticPolicy(4, state_scale=[1.0, 1.0]), r"state_scale must have shape \(4,\)"),
    ("actions out of range", lambda: SOFT.log_prob(np.zeros(10), X4, np.array([0, 1, 2])), "integers in"),
    ("LQR NaN θ as a (1, 2) matrix: J", lambda: lqr.expected_return(TASK, np.array([[NAN, 0.0]])), "theta must be finite"),
    ("LQR NaN θ as a (1, 2) matrix: ∇J", lambda: lqr.return_gradient(TASK, np.array([[0.0, NAN]])), "theta must be finite"),
    ("LQR inf θ: simulate", lambda: lqr.simulate(TASK, np.array([INF, 0.0]), 5, RNG(0)), "theta must be finite"),
    ("LQR complex θ", lambda: lqr.expected_return(TASK, np.array([0.1j, 0.0])), "theta must be real"),
    ("LQR θ whose closed loop overflows: J", lambda: lqr.expected_return(TASK, np.array([1e200, 0.0])), "overflow over the horizon"),
    ("LQR θ whose closed loop overflows: ∇J", lambda: lqr.return_gradient(TASK, np.array([1e20, 1e20])), "overflow over the horizon"),
    ("LQR not stabilisable: θ*", lambda: lqr.optimal_theta(lqr.LQR(2 * np.eye(2), [[1.0], [0.0]], np.eye(2), [[1.0]], np.eye(2), [[1.0]], gamma=0.9, horizon=None)), "not stabilisable"),
    ("LQR wrong θ shape", lambda: lqr.expected_return(TASK, np.zeros(3)), "theta must have shape"),
    # cause 12 (LQR): every parameter named
    ("LQR A complex", lambda: lqr.LQR(np.eye(2) * 1j, np.ones((2, 1)), np.eye(2), [[1.0]], np.eye(2), [[1.0]]), "A must be real"),
    ("LQR Q NaN", lambda: lqr.LQR(np.eye(2), np.ones((2, 1)), np.full((2, 2), NAN), [[1.0]], np.eye(2), [[1.0]]), "Q must be finite"),
    ("LQR W wrong shape", lambda: lqr.LQR(np.eye(2), np.ones((2, 1)), np.eye(2), [[1.0]], np.eye(2), np.eye(2)), "W must be a matrix of shape"),
    ("LQR gamma NaN", lambda: lqr.LQR(np.eye(2), np.ones((2, 1)), np.eye(2), [[1.0]], np.eye(2), [[1.0]], gamma=NAN), "gamma must be finite"),
    ("LQR gamma 0", lambda: lqr.LQR(np.eye(2), np.ones((2, 1)), np.eye(2), [[1.0]], np.eye(2), [[1.0]], gamma=0.0), r"gamma must lie in \(0, 1\]"),
    ("LQR horizon 2.5", lambda: lqr.default_lqr(horizon=2.5), "horizon"),
    ("LQR horizon 0", lambda: lqr.default_lqr(horizon=0), "horizon"),
    ("default_lqr noise_std NaN", lambda: lqr.default_lqr(noise_std=NAN), "noise_std must be finite"),
    ("default_lqr noise_std 0", lambda: lqr.default_lqr(noise_std=0.0), "noise_std must lie in"),
    ("ill_conditioned_lqr scale NaN", lambda: lqr.ill_conditioned_lqr(scale=NAN), "scale must be finite"),
    ("rescale_states NaN", lambda: lqr.rescale_states(TASK, [1.0, NAN]), "scales must be finite"),
    ("rescale_states negative", lambda: lqr.rescale_states(TASK, [1.0, -2.0]), "scales must be 2 positive"),
    ("fisher_matrix kind", lambda: lqr.fisher_matrix(TASK, TH, kind="bogus"), "kind must be one of"),
    ("simulate rng=None", lambda: lqr.simulate(TASK, TH, 5, None), "rng must be a numpy.random.Generator"),
    ("simulate rng=seed", lambda: lqr.simulate(TASK, TH, 5, 0), "rng must be a numpy.random.Generator"),
    ("simulate n_rollouts=0", lambda: lqr.simulate(TASK, TH, 0, RNG(0)), "n_rollouts must be an integer ≥ 1"),
    ("simulate n_rollouts=2.5", lambda: lqr.simulate(TASK, TH, 2.5, RNG(0)), "n_rollouts must be an integer"),
    ("simulate n_rollouts=True", lambda: lqr.simulate(TASK, TH, True, RNG(0)), "n_rollouts must be an integer"),
    ("simulate with a policy of other size", lambda: lqr.simulate(TASK, TH, 5, RNG(0), policy=LinearGaussianPolicy(3, 1, [[1.0]])), "the policy acts on 3 states"),
    # cause 10: zero-sized batches, zero counts, NaN returns
    ("batch of 0 roll-outs", lambda: _batch(n=0), "at least one roll-out"),
    ("batch of 0 steps", lambda: _batch(t=0), "at least one roll-out of at least one step"),
    ("NaN reward", lambda: _batch(rewards=np.array([[1.0, NAN, 1.0]] * 4)), "rewards contain 4 NaN or inf"),
    ("inf state", lambda: _batch(states=np.full((4, 3, 2), INF)), "states contain 24 NaN or inf"),
    ("batch gamma NaN", lambda: Trajectories(np.zeros((1, 1, 2)), np.zeros((1, 1, 1)), np.ones((1, 1)), np.ones((1, 1)), np.ones(1), gamma=NAN), "gamma must be finite"),
    ("FD evaluate returns NaN", lambda: fdm.finite_difference_gradient(lambda t: NAN, TH, 0.1 * np.eye(2)), r"evaluate\(theta\) must be finite"),
    ("FD evaluate returns a string", lambda: fdm.finite_difference_gradient(lambda t: "1.0", TH, 0.1 * np.eye(2)), r"evaluate\(theta\) must be a real number"),
    ("FD NaN θ", lambda: fdm.finite_difference_gradient(lambda t: 0.0, [NAN, 0.0], 0.1 * np.eye(2)), "theta must be finite"),
    ("FD method", lambda: fdm.finite_difference_gradient(lambda t: 0.0, TH, 0.1 * np.eye(2), "backward"), "method must be one of"),
    ("FD forward + antithetic", lambda: fdm.finite_difference_gradient(lambda t: 0.0, TH, fdm.perturbations(2, RNG(0), kind="antithetic"), "forward"), "one-sided perturbations"),
    ("fd_estimator forward + coordinate", lambda: T.fd_estimator(lambda t: 0.0, 2, RNG(0), method="forward", kind="coordinate"), "central differences in disguise"),
    ("perturbations rng=None", lambda: fdm.perturbations(2, None), "rng must be"),
    ("perturbations n_perturbations=2.5", lambda: fdm.perturbations(2, RNG(0), n_perturbations=2.5), "n_perturbations must be an integer"),
    ("perturbations scale NaN", lambda: fdm.perturbations(2, RNG(0), scale=NAN), "scale must be finite"),
    ("perturbations scale 0", lambda: fdm.perturbations(2, RNG(0), scale=0.0), "scale must be a positive number"),
    ("perturbations kind", lambda: fdm.perturbations(2, RNG(0), kind="sobol"), "kind must be one of"),
    ("perturbations n_params=0", lambda: fdm.perturbations(0, RNG(0)), "n_params must be an integer ≥ 1"),
    ("optimal h: noise_std NaN", lambda: fdm.optimal_perturbation_size(NAN, 1.0), "noise_std must be finite"),
    ("optimal h: noise_std < 0", lambda: fdm.optimal_perturbation_size(-1.0, 1.0), "noise_std must lie in"),
    ("optimal h: bound 0", lambda: fdm.optimal_perturbation_size(1.0, 0.0), "derivative_bound must lie in"),
    ("optimal h: method", lambda: fdm.optimal_perturbation_size(1.0, 1.0, "backward"), "method must be one of"),
    ("central_differences h=0", lambda: fdm.central_differences(np.sin, np.zeros(2), 0.0), "h must lie in"),
    ("baseline name", lambda: lr.likelihood_ratio_gradient(GAUSS, TH, _batch(), baseline="mean"), "baseline must be one of"),
    ("baseline NaN array", lambda: lr.likelihood_ratio_gradient(GAUSS, TH, _batch(), baseline=np.array([NAN, 0.0])), "baseline must be finite"),
    ("LR method", lambda: lr.likelihood_ratio_gradient(GAUSS, TH, _batch(), method="ppo"), "method must be one of"),
    ("REINFORCE with the state baseline", lambda: lr.likelihood_ratio_gradient(GAUSS, TH, _batch(), "reinforce", "state"), "baseline must be one of"),
    # cause 9: singular Fisher, damping 0
    ("singular Fisher, damping 0, cholesky", lambda: ng.solve_fisher(_pinv_f(), [1.0, 0.0], damping=0.0), "Fisher matrix is singular"),
    ("singular Fisher, damping 0, cg", lambda: ng.solve_fisher(_pinv_f(), [1.0, 0.0], damping=0.0, method="cg"), "Fisher matrix is singular"),
    ("F = 0, damping 0", lambda: ng.solve_fisher(np.zeros((2, 2)), [1.0, 0.0], damping=0.0), "Fisher matrix is singular"),
    ("F = 0, relative damping only", lambda: ng.solve_fisher(np.zeros((2, 2)), [1.0, 0.0], damping=1e-3), "Use damping > 0 .*floor > 0"),
    ("softmax CartPole Fisher, damping 0", lambda: ng.natural_gradient(
        SOFT, np.zeros(10), rollout_vector_env(gym.make_vec("CartPole-v1", 4, vectorization_mode="vector_entry_point"), SOFT,
                                               np.zeros(10), RNG(0)), fisher_kind="policy", damping=0.0), "singular"),
    ("indefinite Fisher", lambda: ng.solve_fisher(-np.eye(2), [1.0, 0.0], damping=0.0), "not positive definite"),
    ("Fisher NaN", lambda: ng.solve_fisher(np.full((2, 2), NAN), [1.0, 0.0]), "fisher must be finite"),
    ("gradient NaN", lambda: ng.solve_fisher(np.eye(2), [NAN, 0.0]), "gradient must be finite"),
    ("Fisher wrong shape", lambda: ng.solve_fisher(np.eye(3), [1.0, 0.0]), r"fisher must have shape \(2, 2\)"),
    ("damping NaN", lambda: ng.solve_fisher(np.eye(2), [1.0, 0.0], damping=NAN), "damping must be finite"),
    ("damping < 0", lambda: ng.solve_fisher(np.eye(2), [1.0, 0.0], damping=-1.0), "damping must lie in"),
    ("floor NaN", lambda: ng.solve_fisher(np.eye(2), [1.0, 0.0], floor=NAN), "floor must be finite"),
    ("solver name", lambda: ng.solve_fisher(np.eye(2), [1.0, 0.0], method="lu"), "method must be one of"),
    ("estimate_fisher kind", lambda: ng.estimate_fisher(GAUSS, TH, _batch(), kind="empirical"), "kind must be one of"),
    ("estimate_fisher normalize", lambda: ng.estimate_fisher(GAUSS, TH, _batch(), normalize="episode"), "normalize must be one of"),
    ("KL step: epsilon NaN", lambda: ng.kl_step_length([1.0, 0.0], [1.0, 0.0], NAN), "epsilon"),
    ("KL step: epsilon 0", lambda: ng.kl_step_length([1.0, 0.0], [1.0, 0.0], 0.0), "epsilon"),
    ("KL step: NaN direction", lambda: ng.kl_step_length([1.0, 0.0], [NAN, 0.0], 0.1), "not finite"),
    ("KL step: descent direction", lambda: ng.kl_step_length([1.0, 0.0], [-1.0, 0.0], 0.1), "not an ascent direction"),
    ("KL line search without surrogate", lambda: ng.kl_line_search(GradientEstimate(np.ones(2)), TH, 0.1), "needs an estimate with a surrogate"),
    # training loop: counts and parameters named
    ("train n_iterations=0", lambda: T.train(lambda t: GradientEstimate(np.zeros(2)), TH, T.constant_step(0.1), 0), "n_iterations must be an integer ≥ 1"),
    ("train n_iterations='10'", lambda: T.train(lambda t: GradientEstimate(np.zeros(2)), TH, T.constant_step(0.1), "10"), "n_iterations must be an integer"),
    ("train eval_every=0", lambda: T.train(lambda t: GradientEstimate(np.zeros(2)), TH, T.constant_step(0.1), 3, evaluate=lambda t: 0.0, eval_every=0), "eval_every must be an integer ≥ 1"),
    ("train max_env_steps=0", lambda: T.train(lambda t: GradientEstimate(np.zeros(2)), TH, T.constant_step(0.1), 3, max_env_steps=0), "max_env_steps must be an integer ≥ 1"),
    ("train target NaN", lambda: T.train(lambda t: GradientEstimate(np.zeros(2)), TH, T.constant_step(0.1), 3, evaluate=lambda t: 0.0, target=NAN), "target must be finite"),
    ("train target without evaluate", lambda: T.train(lambda t: GradientEstimate(np.zeros(2)), TH, T.constant_step(0.1), 3, target=1.0), "a target needs evaluate"),
    ("train theta0 NaN", lambda: T.train(lambda t: GradientEstimate(np.zeros(2)), [NAN, 0.0], T.constant_step(0.1), 3), "theta0 must be finite"),
    ("train evaluate returns NaN", lambda: T.train(lambda t: GradientEstimate(np.zeros(2)), TH, T.constant_step(0.1), 3, evaluate=lambda t: NAN), r"evaluate\(θ\) returned NaN"),
    ("constant_step NaN", lambda: T.constant_step(NAN), "step must be finite"),
    ("constant_step 0", lambda: T.constant_step(0.0), "step must lie in"),
    ("robbins_monro power 2", lambda: T.robbins_monro_step(0.1, power=2.0), "power"),
    ("robbins_monro power 0.5", lambda: T.robbins_monro_step(0.1, power=0.5), "power"),
    ("robbins_monro tau 0", lambda: T.robbins_monro_step(0.1, tau=0.0), "tau must lie in"),
    ("normalized_step -1", lambda: T.normalized_step(-1.0), "length must lie in"),
    ("kl_step NaN", lambda: T.kl_step(NAN), "epsilon"),
    ("kl_line_search_step shrink 1", lambda: T.kl_line_search_step(0.1, shrink=1.0), "shrink must lie in"),
    ("kl_line_search_step max_evaluations 0", lambda: T.kl_line_search_step(0.1, max_evaluations=0), "max_evaluations must be an integer ≥ 1"),
    ("npg_estimator damping NaN", lambda: T.npg_estimator(lambda t: None, GAUSS, damping=NAN), "damping must be finite"),
    ("npg_estimator solver", lambda: T.npg_estimator(lambda t: None, GAUSS, solver="qr"), "solver must be one of"),
    ("lr_estimator method", lambda: T.lr_estimator(lambda t: None, GAUSS, method="a2c"), "method must be one of"),
    ("fd_estimator rng=None", lambda: T.fd_estimator(lambda t: 0.0, 2, None), "rng must be"),
    # roll-outs and samplers
    ("rollout rng=None", lambda: rollout_vector_env(gym.make_vec("CartPole-v1", 2), SOFT, np.zeros(10), None), "rng must be"),
    ("rollout max_steps=0", lambda: rollout_vector_env(gym.make_vec("CartPole-v1", 2), SOFT, np.zeros(10), RNG(0), max_steps=0), "max_steps must be an integer ≥ 1"),
    ("rollout gamma NaN", lambda: rollout_vector_env(gym.make_vec("CartPole-v1", 2), SOFT, np.zeros(10), RNG(0), gamma=NAN), "gamma must be finite"),
    ("evaluate_policy n_episodes=0", lambda: evaluate_policy(gym.make_vec("CartPole-v1", 2), SOFT, np.zeros(10), RNG(0), n_episodes=0), "n_episodes must be an integer ≥ 1"),
    ("make_sampler LQR without n_rollouts", lambda: make_sampler(TASK, GAUSS, RNG(0)), "needs n_rollouts"),
    ("make_sampler LQR n_rollouts=0", lambda: make_sampler(TASK, GAUSS, RNG(0), 0), "n_rollouts must be an integer ≥ 1"),
    ("make_sampler LQR other gamma", lambda: make_sampler(TASK, GAUSS, RNG(0), 10, gamma=0.9), "discounts by the task's gamma"),
    ("make_sampler env n_rollouts mismatch", lambda: make_sampler(gym.make_vec("CartPole-v1", 2), SOFT, RNG(0), 5), "n_rollouts must be None or 2"),
    ("make_sampler not a source", lambda: make_sampler("CartPole-v1", SOFT, RNG(0)), "source must be an LQR or a Gymnasium vector env"),
    ("make_sampler env gamma NaN", lambda: make_sampler(gym.make_vec("CartPole-v1", 2), SOFT, RNG(0), gamma=NAN), "gamma must be finite"),
    ("make_sampler rng=None", lambda: make_sampler(TASK, GAUSS, None, 10), "rng must be"),
    # re-parameterisation box
    ("gradient_descent step NaN", lambda: rp.gradient_descent(lambda x: 0.0, lambda x: x, np.ones(2), NAN), "step must be finite"),
    ("gradient_descent tol 0", lambda: rp.gradient_descent(lambda x: 0.0, lambda x: x, np.ones(2), 0.1, tol=0.0), "tol must lie in"),
    ("gradient_descent max_iter 2.5", lambda: rp.gradient_descent(lambda x: 0.0, lambda x: x, np.ones(2), 0.1, max_iter=2.5), "max_iter must be an integer"),
    ("gradient_descent x0 NaN", lambda: rp.gradient_descent(lambda x: 0.0, lambda x: x, [NAN, 1.0], 0.1), "x0 must be finite"),
    ("condition_number NaN", lambda: rp.condition_number(np.full((2, 2), NAN)), "h must be finite"),
    ("condition_number not square", lambda: rp.condition_number(np.ones((2, 3))), "h must be a square matrix"),
]


@pytest.mark.parametrize("call,match", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_gets_a_clear_error(call, match):
    with pytest.raises(ValueError, match=match):
        call()


# ---------------------------------------------------------------------------------------------- right answers
def test_softmax_log_prob_is_exact_far_in_the_tail():
    pol = SoftmaxPolicy(1, 2, bias=False)
    theta = np.array([0.0, 3000.0])                 # logits (0, 3000 x)
    lp = pol.log_prob(theta, np.ones((1, 1)), np.array([0]))
    assert lp[0] == pytest.approx(-3000.0, rel=1e-12)  # log σ(-3000) = -3000 - log(1 + e^-3000)
    assert np.isfinite(pol.kl(theta, np.zeros(2), np.ones((1, 1)))).all()
    assert LogisticPolicy(1, bias=False).log_prob(np.array([3000.0]), np.ones((1, 1)), np.array([0]))[0] == pytest.approx(-3000.0)


def test_singular_fisher_minimum_norm_answer_with_pinv():
    """The documented alternative to the error: method='pinv' gives F⁺g, no null-space component."""
    f, g = _pinv_f(), np.array([1.0, 0.0])
    d = ng.solve_fisher(f, g, damping=0.0, method="pinv")
    np.testing.assert_allclose(d, np.linalg.pinv(f) @ g, atol=1e-15)
    null = np.array([1.0, -1.0]) / np.sqrt(2)
    assert abs(d @ null) < 1e-12 and np.linalg.norm(d) < 1.0
    np.testing.assert_array_equal(ng.solve_fisher(np.zeros((2, 2)), g, damping=0.0, method="pinv"), np.zeros(2))
    assert ng.kl_step_length(g, np.zeros(2), 0.1) == 0.0          # F = 0: no step, not NaN
    # a damped singular Fisher is not singular: the Tikhonov answer
    np.testing.assert_allclose(ng.solve_fisher(f, g, damping=0.1), np.linalg.solve(f + 0.1 * np.eye(2), g))


def test_nan_gradient_reports_divergence_not_a_silent_zero_step():
    calls = []

    def estimate(theta):
        calls.append(theta.copy())
        return GradientEstimate(np.array([1.0, 0.0]) if len(calls) < 3 else np.array([NAN, 0.0]))

    for rule in (T.normalized_step(0.5), T.constant_step(0.5), T.robbins_monro_step(0.5)):
        calls.clear()
        hist = T.train(estimate, np.zeros(2), rule, 10)
        assert hist.diverged and not hist.success and hist.nit == 2 and "not finite" in hist.message
        assert np.all(np.isfinite(hist.theta)) and hist.theta[0] > 0          # θ kept at its last finite value


def test_nan_returns_are_an_error_not_a_nan_gradient_with_zero_stderr():
    r = np.ones((5, 3))
    r[2, 1] = NAN
    with pytest.raises(ValueError, match="rewards contain 1 NaN"):
        _batch(n=5, rewards=r)
    # an estimator returning a NaN return is named, for finite differences too
    with pytest.raises(ValueError, match=r"evaluate\(theta\) must be finite"):
        T.train(T.fd_estimator(lambda t: NAN, 2, RNG(0)), np.zeros(2), T.constant_step(0.1), 2)


def test_a_single_rollout_gives_an_infinite_stderr_not_zero():
    est = lr.likelihood_ratio_gradient(TASK.policy, TH, lqr.simulate(TASK, TH, 1, RNG(0)), baseline="none")
    assert np.all(np.isinf(est.stderr)) and np.all(np.isfinite(est.gradient))


# ---------------------------------------------------------------------------------------------- environments
ENV_CASES = [
    # cause 1: these constructed, then reset() killed the process (Chipmunk assertion, SIGABRT)
    ("ThrowEnv(max_torque=-5)", "max_torque must lie in"),
    ("ThrowEnv(max_torque=float('nan'))", "max_torque must be finite"),
    ("ThrowEnv(max_torque=0.0)", "max_torque must lie in"),
    ("ThrowEnv(max_torque=float('inf'))", "max_torque must be finite"),
    ("PendulumSwingUpEnv(mass=float('inf'))", "mass must be finite"),
    ("PendulumSwingUpEnv(mass=float('nan'))", "mass must be finite"),
    ("PendulumSwingUpEnv(length=float('nan'))", "length must be finite"),
    ("PendulumSwingUpEnv(length=-1.0)", "length must lie in"),
    ("PendulumSwingUpEnv(max_torque=float('nan'))", "max_torque must be finite"),
    # NaN or out-of-range parameters that ran silently (NaN rewards and observations) or failed inside numpy
    ("PendulumSwingUpEnv(dt=float('nan'))", "dt must be finite"),
    ("PendulumSwingUpEnv(max_speed=float('nan'))", "max_speed must be finite"),
    ("PendulumSwingUpEnv(substeps=2.5)", "substeps must be an integer"),
    ("PendulumSwingUpEnv(substeps=0)", "substeps must be an integer ≥ 1"),
    ("ThrowEnv(n_basis=2.5)", "n_basis must be an integer"),
    ("ThrowEnv(n_basis=0)", "n_basis must be an integer ≥ 1"),
    ("ThrowEnv(effort_cost=float('nan'))", "effort_cost must be finite"),
    ("ThrowEnv(effort_cost=-1.0)", "effort_cost must lie in"),
    ("ThrowEnv(dt=float('nan'))", "dt must be finite"),
    ("ThrowEnv(dt=1.0)", r"dt must lie in \(0, 0.4\]"),
    ("ThrowEnv(movement_time=float('nan'))", "movement_time must be finite"),
    ("ThrowEnv(max_flight_time=float('nan'))", "max_flight_time must be finite"),
    ("ThrowEnv(max_joint_speed=-1.0)", "max_joint_speed must lie in"),
    ("ThrowEnv(target_range=(1.0, float('nan')))", "target_range must be finite"),
    ("ThrowEnv(target_range=(3.0, 1.0))", "0 < low < high"),
    ("ThrowEnv(target_range=(1.0, 2.0, 3.0))", r"target_range must have shape \(2,\)"),
    ("gymnasium.make('course/Throw-v0', max_torque=-5)", "max_torque must lie in"),
    ("gymnasium.make('course/PendulumSwingUp-v0', mass=float('nan'))", "mass must be finite"),
    # finite but absurd: the physics turns non-finite; step() says so instead of returning NaN observations
    ("PendulumSwingUpEnv(mass=1e-300)", "simulation became non-finite"),
    ("PendulumSwingUpEnv(dt=1e300)", "simulation became non-finite"),
    # bad reset options and actions
    ("ThrowEnv().reset(options={'target': float('nan')})", r"options\['target'\] must lie in"),
    ("(lambda e: (e.reset(seed=0), e.step(np.array([float('nan')]))))(PendulumSwingUpEnv())", "action must be finite"),
    ("(lambda e: (e.reset(seed=0), e.step(np.array([0.5 + 1j]))))(PendulumSwingUpEnv())", "action must be real"),
    ("(lambda e: (e.reset(seed=0), e.step(np.full(6, 0.1j))))(ThrowEnv())", "action must be real"),
]

_ENV_RUNNER = textwrap.dedent("""
    import json, sys
    import gymnasium, numpy as np
    import course.policy_gradient.envs as course_envs
    from course.policy_gradient.envs import PendulumSwingUpEnv, ThrowEnv
    gymnasium.register_envs(course_envs)
    out = []
    for code in json.loads(sys.argv[1]):
        print("trying", code, file=sys.stderr, flush=True)
        try:
            env = eval(code)
            if isinstance(env, gymnasium.Env):
                env.reset(seed=0)
                for _ in range(3):
                    env.step(env.action_space.sample())
            out.append([code, "no error", ""])
        except Exception as e:  # the outcome is the record
            out.append([code, type(e).__name__, str(e)])
    print(json.dumps(out))
""")


def test_environment_parameters_never_abort_the_interpreter():
    codes = [c for c, _ in ENV_CASES]
    run = subprocess.run([sys.executable, "-c", _ENV_RUNNER, json.dumps(codes)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, f"the interpreter died (code {run.returncode}) at: {run.stderr.strip().splitlines()[-1]}"
    outcomes = {code: (kind, msg) for code, kind, msg in json.loads(run.stdout.strip().splitlines()[-1])}
    import re
    wrong = {code: outcomes[code] for code, match in ENV_CASES
             if outcomes[code][0] != "ValueError" or not re.search(match, outcomes[code][1])}
    assert not wrong, wrong
