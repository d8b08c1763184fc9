"""The SDM quadratic model (Lecture §2.4) against the TRUE objective F(C) = Σ_i d²(exp(C) x_i, Φ).

Independent truth: exact distances of analytic surfaces (`surfaces.py`) and central finite differences
of F in the twist C = (c̄, c) of the exponential map. What is checked:

* ∇F2(0) = 2 Σ d_i h_i equals ∇F(0).
* ∇²F2 = 2 (Σ h_i h_iᵀ + Σ α_ij t_ij t_ijᵀ) is exactly the Hessian of Σ_i F_d,i (Proposition 1 at the
  foot point of the CURRENT x_i, α_ij = d_i/(d_i − ρ_ij), clamped or not) pulled back by the first-order
  motion x_i ↦ x_i + c̄ + c × x_i.
* the exact Hessian ∇²F(0) is that model with the unclamped α_ij PLUS the second-order-motion term
  2 Σ_i d_i ∇²q_i, q_i(C) = ½ n_iᵀ(c × c̄ + (c cᵀ − ‖c‖² I) x_i) (`newton.newton_system`); the lecture's
  clamped SDM misses exactly the dropped negative α_ij and that term.
* signs/conventions: the world-coordinate Hessian of d² at a point p is 2 (n nᵀ + Σ_j α_j e_j e_jᵀ) with
  e_j the principal directions paired with κ_j at the foot point of p, inside and outside.
"""

import numpy as np
import pytest

from course.registration import Ellipsoid, HeightField, Sphere, register
from course.registration.gradient import motion_matrix
from course.registration.newton import (newton_system, point_to_plane_system, sdm_system, second_order_residual_hessian,
                                       solve_observable)
from course.registration.problems import central_gradient, central_hessian, misaligned, twist_objective
from course.registration.squared_distance import coefficients_from_curvature, squared_distance_quadric

SURFACES = {
    "sphere": Sphere(1.0, center=(0.1, -0.2, 0.3)),
    "ellipsoid": Ellipsoid((1.0, 0.7, 0.45)),
    "heightfield": HeightField(),
}


def _points(S, n=120, angle=10.0, seed=3):
    """Points a 10-degree motion away from their place on S: both signs of d_i occur."""
    return misaligned(S, n=n, angle_deg=angle, shift=0.05, seed=seed).source


def _fd_gradient(f, h=1e-5):
    return central_gradient(f, np.zeros(6), h)


def _fd_hessian(f, h=1e-3):
    """Central differences (f(h(ea+eb)) − f(h(ea−eb)) − f(h(−ea+eb)) + f(−h(ea+eb)))/(4h²), error O(h²)."""
    return central_hessian(f, np.zeros(6), h)


@pytest.fixture(scope="module", params=list(SURFACES))
def case(request):
    S = SURFACES[request.param]
    x = _points(S)
    fp = S.closest_point(x)
    H_fd = _fd_hessian(twist_objective(S, x))
    return request.param, S, x, fp, H_fd


def test_model_gradient_is_the_true_gradient(case):
    _, S, x, fp, _ = case
    _, b = sdm_system(x, fp.normal, fp.distance, fp.curvatures, fp.directions)
    g = _fd_gradient(twist_objective(S, x))
    assert np.abs(2 * b - g).max() < 1e-6 * np.abs(g).max()


@pytest.mark.parametrize("clamp", [True, False])
def test_model_hessian_is_F_d_pulled_back_by_the_first_order_motion(case, clamp):
    """G(C) = Σ_i F_d,i(x_i + c̄ + c × x_i) is quadratic in C, so its central differences are exact."""
    _, _, x, fp, _ = case
    Q = squared_distance_quadric(fp.normal, fp.directions, fp.curvatures, fp.distance, clamp=clamp)
    Q = np.where(np.isfinite(Q), Q, 0.0)

    def G(C):
        y = x + C[:3] + np.cross(C[3:], x)
        r = y - fp.point
        return float(np.einsum("na,nab,nb->", r, Q, r))

    H, b = sdm_system(x, fp.normal, fp.distance, fp.curvatures, fp.directions, clamp=clamp)
    scale = np.abs(H).max()
    assert np.abs(2 * H - _fd_hessian(G, h=1e-2)).max() < 1e-9 * scale
    assert np.abs(2 * b - _fd_gradient(G)).max() < 1e-8 * scale


def test_exact_newton_matrix_matches_the_finite_difference_hessian(case):
    name, _, x, fp, H_fd = case
    H_newton, _ = newton_system(x, fp.normal, fp.distance, fp.curvatures, fp.directions)
    scale = np.abs(H_fd).max()
    assert np.abs(2 * H_newton - H_fd).max() < 1e-5 * scale, name  # measured 1e-7 .. 1e-6 (FD error O(h²))
    # the lecture's clamped SDM matrix is NOT the Hessian at a 10-degree start (measured 2-6 %) ...
    H_sdm, _ = sdm_system(x, fp.normal, fp.distance, fp.curvatures, fp.directions, clamp=True)
    assert np.abs(2 * H_sdm - H_fd).max() > 1e-2 * scale
    # ... and what it misses is exactly the second-order-motion term and the clamped negative α_ij
    alpha = coefficients_from_curvature(fp.distance, fp.curvatures, clamp=False)
    neg = np.where(np.isfinite(alpha) & (alpha < 0), alpha, 0.0)
    missing = second_order_residual_hessian(x, fp.normal, fp.distance)
    for j in range(2):
        t = np.hstack([fp.directions[:, j], np.cross(x, fp.directions[:, j])])
        missing = missing + (t * neg[:, j, None]).T @ t
    assert np.abs(2 * (H_sdm + missing) - H_fd).max() < 1e-5 * scale


def test_clamped_sdm_step_is_a_shortened_gauss_newton_step(case):
    """H_sdm = H_gn + P with P = Σ α_ij t_ij t_ijᵀ ⪰ 0 (α_ij ≥ 0 after the clamp) and the same b, so
    C_sdm = −(H_gn + P)⁻¹ b has ‖C_sdm‖_{H_gn} ≤ ‖C_gn‖_{H_gn} (H^{1/2}(H + P)⁻¹H^{1/2} has eigenvalues in
    (0, 1]): at every iterate the SDM step is no longer than Gauss–Newton's in that norm. (A statement
    about one step, not about iteration counts; notebook 04 and benchmarks/registration_basin.py measure
    those.) The steps are solved as register() does, in the observable subspace: on the sphere the
    rotations about the centre are unobservable for Gauss–Newton."""
    name, _, x, fp, _ = case
    H_gn, b = point_to_plane_system(x, fp.normal, fp.distance)
    H_sdm, b_sdm = sdm_system(x, fp.normal, fp.distance, fp.curvatures, fp.directions, clamp=True)
    assert np.array_equal(b, b_sdm)
    lam = np.linalg.eigvalsh(H_sdm - H_gn)
    assert lam[0] > -1e-12 * lam[-1] and lam[-1] > 0, (name, lam)  # PSD, and not zero: the d_i ≠ 0 here
    M = motion_matrix(x)
    c_gn = solve_observable(H_gn, b, M).step
    c_sdm = solve_observable(H_sdm, b, M).step
    n_gn, n_sdm = np.sqrt(c_gn @ H_gn @ c_gn), np.sqrt(c_sdm @ H_gn @ c_sdm)
    assert n_sdm <= n_gn * (1 + 1e-12), (name, n_sdm, n_gn)


def test_sphere_rotation_about_the_centre_is_flat_in_the_exact_hessian():
    """Rotating about the centre of a sphere does not change F: the exact Hessian is 0 in those twists;
    the SDM matrix is not (its curvature terms with α = d/(d + r) > 0 outside are cancelled only by the
    second-order-motion term)."""
    S = SURFACES["sphere"]
    x = _points(S)
    fp = S.closest_point(x)
    cen = S.center
    for w in np.eye(3):
        C = np.concatenate([np.cross(cen, w), w])  # rotation about an axis through the centre: c̄ = cen × c
        Hn, _ = newton_system(x, fp.normal, fp.distance, fp.curvatures, fp.directions)
        Hs, _ = sdm_system(x, fp.normal, fp.distance, fp.curvatures, fp.directions)
        assert abs(C @ Hn @ C) < 1e-10
        assert C @ Hs @ C > 1e-2


@pytest.mark.parametrize("name", list(SURFACES))
def test_alpha_signs_directions_and_foot_point(name):
    """Hessian of d² in world coordinates at p (FD of the exact distance) = 2 (n nᵀ + Σ α_j e_j e_jᵀ),
    α_j = d/(d − ρ_j) unclamped, at the foot point of p itself; points on both sides of the surface."""
    S = SURFACES[name]
    rng = np.random.default_rng(7)
    y = S.sample(6, rng)
    n0 = S.closest_point(y).normal
    h = 1e-4
    for k, off in enumerate([0.12, -0.12, 0.05, -0.05, 0.2, -0.08]):
        p = y[k] + off * n0[k]
        fp = S.closest_point(p[None])
        assert np.sign(fp.distance[0]) == np.sign(off)
        Q = squared_distance_quadric(fp.normal, fp.directions, fp.curvatures, fp.distance, clamp=False)[0]
        H = central_hessian(lambda q: S.squared_distance(q[None])[0], p, h)
        assert np.abs(H - 2 * Q).max() < 1e-5, (name, off, H, 2 * Q)
    if name == "sphere":  # closed form: α = d/(d + r), in (0, 1) outside, negative inside
        a = coefficients_from_curvature(np.array([0.2, -0.2]), np.full((2, 2), -1.0), clamp=False)
        assert np.allclose(a[:, 0], [0.2 / 1.2, -0.2 / 0.8])


def _noisy_problem(S, sigma, seed=0, n=300):
    p = misaligned(S, n=n, angle_deg=10.0, shift=0.05, seed=seed, noise=sigma)
    return p.source, p.transformation


def test_newton_is_quadratic_on_a_nonzero_residual_problem_and_sdm_linear():
    """Points 0.02 off the ellipsoid (non-zero residual at the optimum): exact Newton converges
    quadratically; the Gauss–Newton and clamped SDM matrices differ from the Hessian at the optimum, so
    both are linear (Pottmann et al. 2006: Gauss–Newton is quadratic only for zero residuals)."""
    S = SURFACES["ellipsoid"]
    src, T0 = _noisy_problem(S, 0.02)
    ref = register(src, S, "newton", init=T0, max_iterations=30, tolerance=0.0).transformation
    rn = register(src, S, "newton", max_iterations=8, tolerance=0.0, true_transformation=ref)
    e = rn.history.pose_error()
    assert e[-1] < 1e-12
    big = np.flatnonzero(e > 1e-12)
    assert len(big) >= 4 and np.all(e[big[1:]] <= 5 * e[big[1:] - 1] ** 2), e  # e_{k+1} ≤ C e_k² (measured C ≤ 2.4)
    for method in ("gauss-newton", "sdm"):  # measured rates: Gauss–Newton 0.056, SDM 0.164
        es = register(src, S, method, max_iterations=8, tolerance=0.0, true_transformation=ref).history.pose_error()
        ratios = es[4:8] / es[3:7]
        assert np.all((ratios > 0.01) & (ratios < 0.5)), (method, ratios)  # a steady ratio: linear
        assert np.ptp(ratios) < 0.2 * ratios.mean(), (method, ratios)
        assert es[-1] > 1e3 * e[-1]


@pytest.mark.parametrize("line_search", ["armijo", "wolfe"])
def test_line_search_on_the_true_objective_keeps_the_answer(line_search):
    S = SURFACES["heightfield"]
    src, T = _noisy_problem(S, 0.0, seed=2, n=200)
    for method in ("gauss-newton", "sdm", "newton"):
        r = register(src, S, method, max_iterations=8, tolerance=0.0, true_transformation=T,
                     line_search=line_search)
        assert r.history.rotation_error_deg[-1] < 1e-9
        assert np.all(np.diff(r.history.objective)[:4] <= 1e-15)  # monotone decrease of Σ d²
    with pytest.raises(ValueError, match="line_search must be one of"):
        register(src, S, "sdm", line_search="exact")
    with pytest.raises(ValueError, match="needs motion='exp'"):
        register(src, S, "sdm", line_search=line_search, motion="first")


def test_undefined_directions_where_alpha_is_zero_do_not_reach_the_matrix():
    """At an umbilic or a flat point the principal directions are undefined (NaN/inf from estimation);
    there α_ij = 0 (κ = 0, or clamped) and the SDM matrix must not depend on them."""
    S = SURFACES["ellipsoid"]
    x = _points(S, n=40)
    fp = S.closest_point(x)
    kappa, dirs = fp.curvatures.copy(), fp.directions.copy()
    kappa[:5] = 0.0                 # flat: α = 0 whatever the direction
    dirs[:3] = np.nan
    dirs[3:5] = np.inf
    for clamp in (True, False):
        H, _ = sdm_system(x, fp.normal, fp.distance, kappa, dirs, clamp=clamp)
        H_ref, _ = sdm_system(x[5:], fp.normal[5:], fp.distance[5:], kappa[5:], dirs[5:], clamp=clamp)
        H_ref = H_ref + point_to_plane_system(x[:5], fp.normal[:5], fp.distance[:5])[0]
        assert np.all(np.isfinite(H)) and np.allclose(H, H_ref, rtol=1e-12, atol=1e-12 * np.abs(H).max())
