"""Episodic Natural Actor-Critic against the closed-form natural gradient F⁻¹∇J of the LQR.

Truth: ``lqr.return_gradient`` and ``lqr.fisher_matrix(kind="trajectory")`` (closed forms, checked
against finite differences in test_lqr.py). Errors are measured two ways: the Euclidean relative
error ‖ŵ - w*‖/‖w*‖ and the Fisher-metric relative error ‖ŵ - w*‖_F/‖w*‖_F (‖v‖_F² = vᵀFv), the
one that does not depend on how the policy is parameterised.
"""

import numpy as np
import pytest

from course.policy_gradient import lqr
from course.policy_gradient import training as T
from course.policy_gradient.enac import enac, enac_estimator, enac_regression
from course.policy_gradient.features import quadratic_features
from course.policy_gradient.likelihood_ratio import step_scores
from course.policy_gradient.rollouts import make_sampler


def _truth(task, theta):
    f = lqr.fisher_matrix(task, theta, "trajectory")
    return np.linalg.solve(f, lqr.return_gradient(task, theta)), f


def _errors(w_hat, w, f):
    d = np.atleast_2d(w_hat) - w
    euclid = np.linalg.norm(d, axis=1) / np.linalg.norm(w)
    fisher = np.sqrt(np.einsum("ni,ij,nj->n", d, f, d) / (w @ f @ w))
    return euclid, fisher


def _estimates(task, policy, theta, n, reps, value_features=quadratic_features, seed0=0):
    return np.array([enac(policy, theta, lqr.simulate(task, theta, n, np.random.default_rng(seed0 + r)),
                          value_features=value_features).direction for r in range(reps)])


def test_regression_is_least_squares_on_scores_and_ones():
    rng = np.random.default_rng(1)
    psi, v = rng.standard_normal((40, 3)), rng.standard_normal((40, 2))
    r = rng.standard_normal(40) + psi @ [1.0, 2.0, -1.0]
    for feats in (None, v):
        design = np.column_stack([psi, np.ones(40)] + ([] if feats is None else [feats]))
        coef = np.linalg.lstsq(design, r, rcond=None)[0]
        fit = enac_regression(psi, r, value_features=feats)
        np.testing.assert_allclose(fit.natural_gradient, coef[:3], atol=1e-12)
        # the vanilla gradient with the fitted baseline is F̂w (the residual is orthogonal to ψ)
        np.testing.assert_allclose(fit.gradient, psi.T @ psi / 40 @ fit.natural_gradient, atol=1e-12)
    # ridge: the minimiser of ‖r - [ψ,1][w;J]‖² + μ‖w‖² (normal equations with the intercept unpenalised)
    fit = enac_regression(psi, r, ridge=0.5)
    pc = psi - psi.mean(axis=0)
    mu = 0.5 * np.mean(np.diag(pc.T @ pc))
    a = np.column_stack([psi, np.ones(40)])
    w_ref = np.linalg.solve(a.T @ a + np.diag([mu, mu, mu, 0.0]), a.T @ r)[:3]
    np.testing.assert_allclose(fit.natural_gradient, w_ref, atol=1e-10)


def test_direction_within_5_percent_of_closed_form_at_1000_rollouts(task, lqr_policy, theta):
    """40 independent batches of N = 1000: the median error and 90 % of the errors are below 5 %,
    Euclidean and in the Fisher metric (the critic fits V(x₀) with quadratic features)."""
    w, f = _truth(task, theta)
    euclid, fisher = _errors(_estimates(task, lqr_policy, theta, 1000, 40), w, f)
    for err in (euclid, fisher):
        assert np.median(err) < 0.05 and np.percentile(err, 90) < 0.05, err


def test_consistent_error_falls_like_inverse_sqrt_n(task, lqr_policy, theta):
    """RMS Fisher-metric error over 30 batches at N = 250, 1000, 4000: log-log slope -1/2 ± 0.15; the
    mean of the estimates at N = 4000 is within 4 standard errors of F⁻¹∇J in each component (the
    O(1/N) ratio bias is invisible next to the spread)."""
    w, f = _truth(task, theta)
    ns, rms = [250, 1000, 4000], []
    for n in ns:
        est = _estimates(task, lqr_policy, theta, n, 30, seed0=10 * n)
        rms.append(np.sqrt(np.mean(_errors(est, w, f)[1] ** 2)))
    slope = np.polyfit(np.log(ns), np.log(rms), 1)[0]
    assert abs(slope + 0.5) < 0.15, (slope, rms)
    z = (est.mean(axis=0) - w) / (est.std(axis=0, ddof=1) / np.sqrt(len(est)))
    assert np.all(np.abs(z) < 4), z


def test_constant_critic_is_consistent_but_much_noisier(task, lqr_policy, theta):
    """Without value features (the textbook [ψ, 1] with one start state) the LQR's random x₀ stays in
    the residual: still unbiased within 4 standard errors, but ≥ 5× the error of the quadratic critic."""
    w, f = _truth(task, theta)
    plain = _estimates(task, lqr_policy, theta, 1000, 30, value_features=None)
    critic = _estimates(task, lqr_policy, theta, 1000, 30)
    z = (plain.mean(axis=0) - w) / (plain.std(axis=0, ddof=1) / np.sqrt(len(plain)))
    assert np.all(np.abs(z) < 4), z
    assert np.median(_errors(plain, w, f)[1]) > 5 * np.median(_errors(critic, w, f)[1])


def test_invariant_to_rescaling_the_state(task, lqr_policy, theta):
    """x' = Sx, θ' = θS⁻¹ is a re-parameterisation: on the same random numbers the estimate transforms
    like a parameter step, ŵ' = ŵS⁻¹, exactly as the closed-form F⁻¹∇J does, so the Fisher-metric
    error is unchanged while the Euclidean one is not."""
    scale = np.array([1.0, 30.0])
    ill = lqr.rescale_states(task, scale)
    pol_ill = type(lqr_policy)(2, 1, ill.W)
    th_ill = theta / scale
    w, f = _truth(task, theta)
    w_ill, f_ill = _truth(ill, th_ill)
    np.testing.assert_allclose(w_ill, w / scale, rtol=1e-8)
    est = _estimates(task, lqr_policy, theta, 500, 5)
    est_ill = _estimates(ill, pol_ill, th_ill, 500, 5)
    np.testing.assert_allclose(est_ill, est / scale, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(_errors(est_ill, w_ill, f_ill)[1], _errors(est, w, f)[1], rtol=1e-6)


def test_kl_step_has_the_predicted_kl(task, lqr_policy, theta):
    """With kl_step(ε) the step αw has ½(αw)ᵀF̂(αw) = ε for the batch's F̂ = ⟨ψψᵀ⟩, and the exact
    trajectory KL of the fixed-covariance Gaussian policy, ½ δθᵀFδθ, is close to ε (F̂ ≈ F)."""
    traj = lqr.simulate(task, theta, 2000, np.random.default_rng(3))
    est = enac(lqr_policy, theta, traj, value_features=quadratic_features)
    update = T.kl_step(0.05)(0, est, theta)
    step = update.delta
    psi = step_scores(lqr_policy, theta, traj).sum(axis=1)
    np.testing.assert_allclose(0.5 * step @ (psi.T @ psi / len(psi)) @ step, 0.05, rtol=1e-10)
    f = lqr.fisher_matrix(task, theta, "trajectory")
    assert abs(0.5 * step @ f @ step - 0.05) < 0.01
    # the batch's sampled KL (the surrogate's) agrees with the quadratic model for a Gaussian policy
    assert abs(update.kl - 0.05) < 0.01


def test_kl_line_search_keeps_every_accepted_step_within_epsilon(task, lqr_policy):
    """eNAC's estimate carries the batch surrogate, so the KL line search works unchanged: over 15
    iterations from θ = 0 every accepted step's sampled KL is ≤ ε."""
    est = enac_estimator(make_sampler(task, lqr_policy, np.random.default_rng(4), 100), lqr_policy,
                         value_features=quadratic_features)
    hist = T.train(est, np.zeros(2), T.kl_line_search_step(0.05), 15)
    accepted = [ls is not None and ls.success for ls in hist.line_search]
    assert any(accepted) and not hist.diverged
    assert all(kl <= 0.05 + 1e-12 for kl, ok in zip(hist.kl, accepted) if ok), hist.kl


def test_training_with_enac_reaches_the_optimum(task, lqr_policy):
    """eNAC as a training.train plug-in with KL steps: from θ = 0 (gap 3.1) within 1 % of J* (closed
    form) in 40 iterations of 100 roll-outs."""
    rng = np.random.default_rng(0)
    jstar = lqr.optimal_return(task)
    est = enac_estimator(make_sampler(task, lqr_policy, rng, 100), lqr_policy, value_features=quadratic_features)
    hist = T.train(est, np.zeros(2), T.kl_step(0.05), 40, evaluate=lambda th: lqr.expected_return(task, th))
    assert (jstar - hist.eval_return[-1]) / abs(jstar) < 0.01


@pytest.mark.parametrize(
    "args, match",
    [
        ((np.zeros((10, 2)), np.zeros(9)), "returns"),
        ((np.zeros((3, 2)), np.zeros(3)), "at least"),
        ((np.full((10, 2), np.nan), np.zeros(10)), "finite"),
        ((np.zeros((10, 2)), np.zeros(10), -1.0), "ridge"),
        ((np.zeros((10, 2)), np.zeros(10), 0.0, np.zeros((9, 1))), "value_features"),
    ],
)
def test_bad_input_is_refused(args, match):
    with pytest.raises(ValueError, match=match):
        enac_regression(*args)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda t, p, b: enac(p, np.array([np.nan, 0.0]), b), "theta"),
        (lambda t, p, b: enac(p, np.zeros(3), b), "theta"),
        (lambda t, p, b: enac(p, np.zeros(2), b.returns), "traj"),
        (lambda t, p, b: enac(p, np.zeros(2), b, ridge=np.nan), "ridge"),
        (lambda t, p, b: enac(p, np.zeros(2), b, value_features=lambda x0: np.full((len(x0), 2), np.inf)), "value_features"),
        (lambda t, p, b: enac(p, np.zeros(2), b, value_features=lambda x0: x0[:3]), "value_features"),
        (lambda t, p, b: enac_estimator(lambda th: b, p, ridge=-1.0), "ridge"),
        (lambda t, p, b: enac_estimator(b, p), "sample"),
    ],
)
def test_enac_refuses_bad_input(task, lqr_policy, call, match):
    batch = lqr.simulate(task, np.zeros(2), 20, np.random.default_rng(0))
    with pytest.raises(ValueError, match=match):
        call(task, lqr_policy, batch)
