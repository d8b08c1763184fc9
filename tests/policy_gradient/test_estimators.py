"""Gradient estimators against the closed-form LQR gradient, with their own standard errors."""

import dataclasses
import itertools

import numpy as np
import pytest
import scipy.optimize

from course.policy_gradient import finite_differences as fdm
from course.policy_gradient import likelihood_ratio as lr
from course.policy_gradient import lqr
from course.policy_gradient import natural_gradient as ng
from course.policy_gradient import training
from course.policy_gradient.finite_differences import central_differences
from course.policy_gradient.rollouts import make_sampler
from course.policy_gradient.trajectories import GradientEstimate


def zscore(est, truth):
    return np.abs(est.gradient - truth) / est.stderr


@pytest.mark.parametrize("method,baseline", [
    ("reinforce", "none"), ("reinforce", "constant"), ("gpomdp", "none"), ("gpomdp", "constant"), ("gpomdp", "state"),
])
def test_likelihood_ratio_is_unbiased(task, theta, lqr_policy, method, baseline):
    truth = lqr.return_gradient(task, theta)
    traj = lqr.simulate(task, theta, 20_000, np.random.default_rng(11))
    est = lr.likelihood_ratio_gradient(lqr_policy, theta, traj, method=method, baseline=baseline)
    assert np.all(zscore(est, truth) < 4), (est.gradient, truth, est.stderr)


@pytest.mark.parametrize("method", ["reinforce", "gpomdp"])
def test_optimal_baseline_from_independent_batch_is_unbiased_and_lowers_variance(task, theta, lqr_policy, method):
    truth = lqr.return_gradient(task, theta)
    pilot = lqr.simulate(task, theta, 4_000, np.random.default_rng(5))
    b = lr.likelihood_ratio_gradient(lqr_policy, theta, pilot, method=method, baseline="optimal").info["baseline"]
    traj = lqr.simulate(task, theta, 20_000, np.random.default_rng(6))
    with_b = lr.likelihood_ratio_gradient(lqr_policy, theta, traj, method=method, baseline=b)
    without = lr.likelihood_ratio_gradient(lqr_policy, theta, traj, method=method, baseline="none")
    assert np.all(zscore(with_b, truth) < 4)
    assert np.all(with_b.stderr < 0.8 * without.stderr), (with_b.stderr, without.stderr)


def test_variance_ordering_of_estimators(task, theta, lqr_policy):
    traj = lqr.simulate(task, theta, 5_000, np.random.default_rng(7))
    se = {(m, b): lr.likelihood_ratio_gradient(lqr_policy, theta, traj, method=m, baseline=b).stderr
          for m in ("reinforce", "gpomdp") for b in ("none", "constant", "optimal")}
    for m in ("reinforce", "gpomdp"):
        assert np.all(se[m, "constant"] < se[m, "none"])
        assert np.all(se[m, "optimal"] <= se[m, "constant"] * 1.02)
    assert np.all(se["gpomdp", "optimal"] < se["reinforce", "optimal"])


def test_reinforce_by_hand(task, theta, lqr_policy):
    traj = lqr.simulate(task, theta, 50, np.random.default_rng(0))
    s = lr.step_scores(lqr_policy, theta, traj).sum(axis=1)
    b = (s**2 * traj.returns[:, None]).sum(0) / (s**2).sum(0)
    expect = np.mean(s * (traj.returns[:, None] - b), axis=0)
    np.testing.assert_allclose(lr.likelihood_ratio_gradient(lqr_policy, theta, traj, "reinforce", "optimal").gradient, expect)
    # GPOMDP without baseline = Σ_k ∇log π_k · reward-to-go
    sc = lr.step_scores(lqr_policy, theta, traj)
    rtg = np.cumsum((traj.rewards * traj.gamma ** np.arange(traj.horizon))[:, ::-1], axis=1)[:, ::-1]
    np.testing.assert_allclose(lr.gpomdp(sc, traj).gradient, np.einsum("ntk,nt->k", sc, rtg) / 50)


def test_finite_differences_exact_orders(task, theta):
    truth = lqr.return_gradient(task, theta)
    j = lambda t: lqr.expected_return(task, t)
    errs = {}
    for method in ("forward", "central"):
        errs[method] = []
        for h in (1e-2, 5e-3):
            # one-sided coordinate steps (a symmetric ± design would cancel the O(h) term of forward differences)
            d = h * np.eye(2)
            errs[method].append(np.linalg.norm(fdm.finite_difference_gradient(j, theta, d, method).gradient - truth))
    assert 1.6 < errs["forward"][0] / errs["forward"][1] < 2.4    # O(h)
    assert 3.2 < errs["central"][0] / errs["central"][1] < 4.8    # O(h²)
    # antithetic (±δθ) perturbations would make "forward" the central estimator: refused, as is ±h·e_k
    for kind in ("antithetic", "coordinate"):
        d = fdm.perturbations(2, np.random.default_rng(1), scale=1e-3, n_perturbations=8, kind=kind)
        with pytest.raises(ValueError, match="one-sided perturbations"):
            fdm.finite_difference_gradient(j, theta, d, "forward")
        with pytest.raises(ValueError, match="central differences in disguise"):
            training.fd_estimator(j, 2, np.random.default_rng(1), method="forward", kind=kind)
        # the same perturbations serve central differences
        assert np.linalg.norm(fdm.finite_difference_gradient(j, theta, d, "central").gradient - truth) < 1e-4 * np.linalg.norm(truth)
    # the default perturbations are one-sided Gaussian ones: forward differences are forward, O(h)
    errs = [np.linalg.norm(fdm.finite_difference_gradient(j, theta, h * fdm.perturbations(2, np.random.default_rng(2)),
                                                          "forward").gradient - truth) for h in (0.1, 0.05)]
    assert 1.6 < errs[0] / errs[1] < 2.4


@pytest.mark.parametrize("method", ["forward", "central"])
def test_finite_differences_with_rollouts_within_standard_error(task, theta, method):
    rng = np.random.default_rng(21)
    d = fdm.perturbations(2, rng, scale=0.05, n_perturbations=4)
    exact = fdm.finite_difference_gradient(lambda t: lqr.expected_return(task, t), theta, d, method).gradient
    truth = lqr.return_gradient(task, theta)
    noisy = fdm.finite_difference_gradient(lambda t: lqr.simulate(task, t, 4000, rng), theta, d, method)
    assert np.all(np.abs(noisy.gradient - exact) / noisy.stderr < 4)
    if method == "central":
        # the deterministic (truncation) part is O(h²): negligible against the statistical error
        assert np.all(np.abs(exact - truth) < 0.2 * noisy.stderr)
    else:
        # forward differences keep their O(h) bias, ½(ΔΘᵀΔΘ)⁻¹ΔΘᵀ q with q_i = δθ_iᵀ ∇²J δθ_i, up to O(h²)
        hess = central_differences(lambda t: lqr.return_gradient(task, t), theta, 1e-5)
        j = lambda t: lqr.expected_return(task, t)
        residual = []
        for dd in (d, d / 2):
            bias = 0.5 * np.linalg.lstsq(dd, np.einsum("ik,kl,il->i", dd, hess, dd), rcond=None)[0]
            residual.append(np.linalg.norm(fdm.finite_difference_gradient(j, theta, dd, "forward").gradient - truth - bias))
            assert residual[-1] < 0.1 * np.linalg.norm(bias)
        assert 3.0 < residual[0] / residual[1] < 5.0          # what is left is O(h²)
        assert np.linalg.norm(exact - truth) > 0.1 * np.linalg.norm(noisy.stderr)   # visible against the noise
    assert noisy.n_env_steps == (5 if method == "forward" else 8) * 4000 * task.horizon


@pytest.mark.parametrize("method", ["forward", "central"])
def test_optimal_perturbation_size_minimises_the_worst_case_error_under_noise(method):
    """J(θ) = ½M₂θ² + θ (forward) or M₃θ³/6 (central), every evaluation off by ±σ: the library's
    difference quotient has worst-case error h·M₂/2 + 2σ/h (forward) or h²M₃/6 + σ/h (central), and
    ``optimal_perturbation_size`` is where that measured error is smallest."""
    sigma, m, theta = 1e-3, 4.0, np.array([0.3])
    j = (lambda t: 0.5 * m * t[0] ** 2 + t[0]) if method == "forward" else (lambda t: m * t[0] ** 3 / 6)
    truth = (m * theta[0] + 1.0) if method == "forward" else (m * theta[0] ** 2 / 2)

    def worst_error(h):
        errs = []
        for s_plus, s_ref in itertools.product((-1, 1), repeat=2):
            noisy = lambda t: j(t) + sigma * (s_plus if t[0] > theta[0] else s_ref)   # the reference or θ - h: s_ref
            g = fdm.finite_difference_gradient(noisy, theta, np.array([[h]]), method).gradient[0]
            errs.append(abs(g - truth))
        return max(errs)

    h_star = fdm.optimal_perturbation_size(sigma, m, method)
    found = scipy.optimize.minimize_scalar(worst_error, bounds=(1e-4, 1.0), method="bounded", options={"xatol": 1e-9})
    assert found.x == pytest.approx(h_star, rel=1e-3)
    bound = h_star * m / 2 + 2 * sigma / h_star if method == "forward" else h_star**2 * m / 6 + sigma / h_star
    assert worst_error(h_star) == pytest.approx(bound, rel=1e-6)
    if method == "forward":
        assert h_star == pytest.approx(2 * np.sqrt(sigma / m), rel=1e-12)
    for h in (h_star / 3, 3 * h_star):                                   # smaller: noise; larger: truncation
        assert worst_error(h) > 1.3 * worst_error(h_star)


def test_regression_rejects_degenerate_perturbations():
    with pytest.raises(ValueError, match="do not span"):
        fdm.regression_gradient(np.array([[1.0, 1.0], [2.0, 2.0], [-1.0, -1.0]]), np.zeros(3))
    with pytest.raises(ValueError, match="at least K"):
        fdm.perturbations(4, np.random.default_rng(0), n_perturbations=3)
    assert fdm.perturbations(3, np.random.default_rng(0)).shape == (6, 3)
    assert fdm.optimal_perturbation_size(1e-4, 1.0, "forward") == pytest.approx(2e-2)


def test_natural_direction_equals_fisher_inverse_gradient(ill_task):
    task = ill_task
    theta = np.array([-0.4, -1.2 / 30])
    pol = task.policy
    f = lqr.fisher_matrix(task, theta, "trajectory")
    g = lqr.return_gradient(task, theta)
    exact = np.linalg.solve(f, g)
    np.testing.assert_allclose(ng.solve_fisher(f, g, damping=0.0), exact, rtol=1e-10)
    np.testing.assert_allclose(ng.solve_fisher(f, g, damping=0.0, method="cg"), exact, rtol=1e-6)
    traj = lqr.simulate(task, theta, 20_000, np.random.default_rng(3))
    for kind in ("trajectory", "per_step", "policy"):
        fhat = ng.estimate_fisher(pol, theta, traj, kind=kind)
        assert np.linalg.norm(fhat - f) < 0.1 * np.linalg.norm(f), kind
    est = ng.natural_gradient(pol, theta, traj, damping=0.0)
    # the estimated Fisher inverts like the true one: F̂⁻¹ĝ ≈ F⁻¹ĝ ...
    np.testing.assert_allclose(est.direction, np.linalg.solve(f, est.gradient), rtol=0.05)
    # ... so F d̂ - ∇J = ĝ - ∇J up to that, and must lie within the gradient's standard error
    assert np.all(np.abs(f @ est.direction - g) / est.stderr < 4)
    # with a regularised solve the direction moves towards the (scaled) vanilla gradient
    damped = ng.natural_gradient(pol, theta, traj, damping=10.0).direction
    cos = lambda a, b: a @ b / np.linalg.norm(a) / np.linalg.norm(b)
    assert cos(damped, est.gradient) > cos(est.direction, est.gradient)


def test_natural_gradient_is_invariant_to_state_units(task, theta):
    s = np.array([1.0, 30.0])
    other = lqr.rescale_states(task, s)
    d1 = np.linalg.solve(lqr.fisher_matrix(task, theta), lqr.return_gradient(task, theta))
    d2 = np.linalg.solve(lqr.fisher_matrix(other, theta / s), lqr.return_gradient(other, theta / s))
    np.testing.assert_allclose(d2, d1 / s, rtol=1e-8)   # the step maps like θ' = θS⁻¹
    g1, g2 = lqr.return_gradient(task, theta), lqr.return_gradient(other, theta / s)
    assert not np.allclose(g2 / np.linalg.norm(g2), (g1 / s) / np.linalg.norm(g1 / s), atol=1e-2)  # vanilla is not


def test_kl_step_length_and_line_search(task, theta, lqr_policy):
    f = lqr.fisher_matrix(task, theta)
    g = lqr.return_gradient(task, theta)
    d = np.linalg.solve(f, g)
    a = ng.kl_step_length(g, d, 0.05)
    assert 0.5 * (a * d) @ f @ (a * d) == pytest.approx(0.05)
    traj = lqr.simulate(task, theta, 2000, np.random.default_rng(0))
    est = ng.natural_gradient(lqr_policy, theta, traj)
    # the sampled KL of the batch matches ½ δᵀFδ
    step = ng.kl_step_length(est.gradient, est.direction, 0.05) * est.direction
    assert est.surrogate.kl(theta + step) == pytest.approx(0.5 * step @ f @ step, rel=0.1)
    # a Fisher estimate 16x too small makes the KL step 4x too long (KL ≈ 16ε): the line search backtracks
    short = dataclasses.replace(est, direction=16 * est.direction)
    res = ng.kl_line_search(short, theta, 0.05)
    assert res.success and res.evaluations >= 3 and res.history[0][0] == pytest.approx(ng.kl_step_length(est.gradient, short.direction, 0.05))
    slope = est.gradient @ short.direction
    passes = lambda a: (est.surrogate.kl(theta + a * short.direction) <= 0.05,
                        est.surrogate.improvement(theta + a * short.direction) >= 1e-4 * a * slope)
    assert all(passes(res.step))                                            # the accepted step: KL ≤ ε, Armijo
    assert all(not all(passes(a)) for a, _ in res.history[:-1])            # every trial before it failed one
    with pytest.raises(ValueError, match="damping"):
        ng.solve_fisher(f, g, damping=-1.0)
    with pytest.raises(ValueError, match="not positive definite"):
        ng.solve_fisher(-f, g, damping=0.0)


def test_kl_line_search_keeps_every_accepted_step_within_the_kl_bound(task):
    """Small batches: the KL step's *predicted* KL is ε, its sampled KL often is not; the line search's is."""
    pol, eps = task.policy, 0.05
    runs = {}
    for name, rule in (("kl_step", training.kl_step(eps)), ("line search", training.kl_line_search_step(eps))):
        sample = make_sampler(task, pol, np.random.default_rng(4), 10)
        runs[name] = training.train(training.npg_estimator(sample, pol), np.zeros(2), rule, 40)
    searched = runs["line search"]
    accepted = [k for k, ls in zip(searched.kl, searched.line_search) if ls is not None and ls.success]
    assert len(accepted) >= 30 and max(accepted) <= eps
    assert all(s == 0 for s, ls in zip(searched.step, searched.line_search) if ls is None or not ls.success)
    assert sum(k > eps for k in runs["kl_step"].kl) >= 5          # the fixed-ε step exceeds the bound


def test_training_loop_npg_beats_vanilla_on_ill_conditioned_lqr(ill_task):
    task = ill_task
    pol = task.policy
    jstar = lqr.optimal_return(task)
    gap = lambda th: -(jstar - lqr.expected_return(task, th)) / abs(jstar)
    npg = training.train(training.npg_estimator(make_sampler(task, pol, np.random.default_rng(0), 100), pol),
                         np.zeros(2), training.kl_step(0.05), 200, evaluate=gap, target=-0.05)
    van = training.train(training.lr_estimator(make_sampler(task, pol, np.random.default_rng(0), 100), pol),
                         np.zeros(2), training.constant_step(1e-6), 200, evaluate=gap, target=-0.05)
    assert npg.success and npg.nit <= 60 and npg.message.startswith("target reached")
    assert not van.success and van.nit == 200 and not van.diverged
    assert npg.env_steps[0] == 100 * task.horizon
    assert len(npg.thetas) == npg.nit + 1


def test_fisher_floor_bounds_the_step_of_a_collapsed_fisher():
    f = np.zeros((3, 3))
    g = np.array([1.0, 0.0, -1.0])
    np.testing.assert_allclose(ng.solve_fisher(f, g, damping=0.0, floor=0.5), 2 * g)


def test_constant_step_has_a_noise_floor_robbins_monro_converges():
    """Noisy gradient of J = -½‖θ - θ*‖²: ĝ = -(θ - θ*) + σz. A constant step α leaves the stationary error
    E‖θ - θ*‖² = K ασ²/(2 - α) (Σα² = ∞); α_h = α₀/(1 + h/τ) (Σα = ∞, Σα² < ∞) drives it to zero."""
    target, sigma, alpha = np.array([1.0, -2.0]), 1.0, 0.5

    def run(rule, n=4000):
        rng = np.random.default_rng(0)
        est = lambda th: GradientEstimate(-(th - target) + sigma * rng.standard_normal(2))
        return training.train(est, np.zeros(2), rule, n)

    const = run(training.constant_step(alpha))
    rm = run(training.robbins_monro_step(alpha, tau=10.0))
    err = lambda h: np.sum((np.array(h.thetas[1:]) - target) ** 2, axis=1)
    floor = 2 * alpha * sigma**2 / (2 - alpha)
    assert np.mean(err(const)[1000:]) == pytest.approx(floor, rel=0.15)
    assert np.mean(err(rm)[-500:]) < 0.02 * floor
    np.testing.assert_allclose(rm.step, alpha / (1 + np.arange(4000) / 10.0), rtol=1e-14)
    np.testing.assert_allclose(const.step, alpha)
    slow = run(training.robbins_monro_step(alpha, tau=10.0, power=0.6))
    np.testing.assert_allclose(slow.step, alpha / (1 + np.arange(4000) / 10.0) ** 0.6, rtol=1e-14)


def test_kl_line_search_accepts_the_kl_step_when_the_kl_is_exactly_quadratic():
    """With the exact F and a KL that is exactly ½δᵀFδ, the KL step lies on the bound: the first trial must pass
    KL ≤ ε whatever the round-off (on many of these instances ½(αd)ᵀF(αd) computes to just above ε)."""
    rng = np.random.default_rng(0)
    eps, above = 0.2, 0
    for _ in range(200):
        m = rng.normal(size=(3, 3))
        f, g, theta = m @ m.T + 0.1 * np.eye(3), rng.normal(size=3), rng.normal(size=3)
        d = np.linalg.solve(f, g)
        kl = lambda t: 0.5 * (t - theta) @ f @ (t - theta)
        a0 = ng.kl_step_length(g, d, eps)
        above += kl(theta + a0 * d) > eps                    # round-off alone puts the plain KL step outside
        sur = ng.Surrogate(kl=kl, improvement=lambda t: g @ (t - theta))   # linear: Armijo always holds
        res = ng.kl_line_search(GradientEstimate(g, np.zeros(3), direction=d, fisher=f, surrogate=sur), theta, eps)
        assert res.success and res.evaluations == 1 and res.step == pytest.approx(a0, rel=1e-8)
        assert kl(theta + res.step * d) <= eps
    assert above >= 10
