"""Quadratically convergent registration (Lecture §2.4; Pottmann et al. 2006, §6).

With the first-order motion v(x) = c̄ + c × x = A_i C, the local quadratic model of the squared
distance at x_i (Proposition 1) gives

    F2(C) = Σ_i Σ_j α_ij [n_ijᵀ (c̄ + c × x_i)]² + Σ_i (n_iᵀ (c̄ + c × x_i) + d_i)²,

n_i the normal and n_ij the principal directions at the foot point, d_i the signed distance,
α_ij = d_i/(d_i − ρ_ij) clamped at 0. Minimising F2 is the 6x6 linear system

    (Σ_i h_i h_iᵀ + Σ_ij α_ij t_ij t_ijᵀ) C = −Σ_i d_i h_i,
    h_i = (n_i, x_i × n_i),  t_ij = (n_ij, x_i × n_ij).

α_ij = 0 is Gauss–Newton on the point-to-plane residuals (Chen–Medioni); the curvature terms give the
Newton-like squared-distance-minimisation (SDM) method.

What F2 is, exactly (checked against finite differences of the true objective
F(C) = Σ_i d²(exp(C) x_i, Φ) in ``tests/registration/test_sdm_model.py``): ∇F2(0) = ∇F(0) = 2 Σ d_i h_i, and
∇²F2 = 2 (Σ h_i h_iᵀ + Σ α_ij t_ij t_ijᵀ) is the Hessian of Σ_i F_d,i (Proposition 1 at the foot point of
the current x_i) pulled back by the first-order motion x_i ↦ x_i + v(x_i). The exact Hessian of F at
C = 0 has two more parts: the negative α_ij that the clamp drops, and the second-order-motion term
2 Σ_i d_i ∇²q_i, q_i(C) = ½ n_iᵀ(c × c̄ + (c cᵀ − ‖c‖² I) x_i) (:func:`second_order_residual_hessian`),
because ∇d²(x_i) = 2 d_i n_i meets the curvature of the path exp(C) x_i. :func:`newton_system` is that
exact matrix (Newton's method, ``method="newton"`` in :func:`~course.registration.api.register`).

The system is solved in the observable subspace: generalised eigenpairs H v = λ M v with
M = Σ A_iᵀ A_i (so λ compares how much a motion changes the objective with how much it moves the
points); motions with λ below ``rtol·λ_max`` are unobservable (planes, surfaces of revolution) and
are left out of the step (an M-weighted pseudo-inverse), with a description of what they are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._lazy import deferred
from .motion import hat
from .squared_distance import coefficients_from_curvature

eigh = deferred("scipy.linalg", "eigh")  # from scipy.linalg import eigh, on first use

__all__ = [
    "ObservableSolve",
    "UnobservableMotionWarning",
    "plane_rows",
    "point_to_plane_system",
    "sdm_system",
    "newton_system",
    "newton_step",
    "second_order_residual_hessian",
    "solve_observable",
    "describe_unobservable",
    "unobservable_message",
]


class UnobservableMotionWarning(UserWarning):
    """Some rigid motions do not change the objective (to first order): the target slides along itself."""


def plane_rows(x: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Rows h_i = (n_i, x_i × n_i) (m, 6): n_iᵀ v(x_i) = h_iᵀ C for the velocity v(x) = c̄ + c × x (Lecture §2.4)."""
    h = np.empty((len(x), 6))
    h[:, :3] = normals
    h[:, 3:] = np.cross(x, normals)
    return h


def point_to_plane_system(x: np.ndarray, normals: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Newton system (α_ij = 0, Lecture §2.4): H = Σ h_i h_iᵀ and b = Σ d_i h_i with
    h_i = (n_i, x_i × n_i); the step solves H C = −b."""
    h = plane_rows(x, normals)
    return h.T @ h, h.T @ d


def sdm_system(
    x: np.ndarray,
    normals: np.ndarray,
    d: np.ndarray,
    curvatures: np.ndarray,
    directions: np.ndarray,
    clamp: bool = True,
    second_order: bool = False,
    plane: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """SDM system (Lecture §2.4, F2): H = Σ h_i h_iᵀ + Σ_ij α_ij t_ij t_ijᵀ, b = Σ d_i h_i, with
    α_ij = d_i/(d_i − ρ_ij) = d_i κ_ij/(d_i κ_ij − 1) clamped at 0 and t_ij = (n_ij, x_i × n_ij).
    ``plane``: the Gauss–Newton part (Σ h_i h_iᵀ, b) of :func:`point_to_plane_system` for these points,
    if the caller has it already.

    With ``second_order`` the residual term of F̂2 uses the second-order motion
    v(x) = c̄ + c × x + ½ (c × c̄ + (c cᵀ − ‖c‖² I) x) (Lecture §2.4): q_i(C) = ½ n_iᵀ(c × c̄ +
    (c cᵀ − ‖c‖² I) x_i) adds Σ d_i ∇²q_i to H, with ∇²q_i = [[0, ½[n_i]×], [½[n_i]×ᵀ,
    ½(x_i n_iᵀ + n_i x_iᵀ) − (x_iᵀ n_i) I]]. H is then the exact Newton matrix of Σ d_i² in the
    exponential coordinates of the motion (up to the clamping).
    """
    H, b = point_to_plane_system(x, normals, d) if plane is None else plane
    if second_order:
        H = H + second_order_residual_hessian(x, normals, d)
    alpha = coefficients_from_curvature(d, curvatures, clamp=clamp)  # (m, 2)
    if not clamp:
        alpha = np.where(np.isfinite(alpha), alpha, 0.0)
    for j in range(2):
        a = alpha[:, j]
        if not a.any():
            continue
        # t_ij = (n_ij, x_i × n_ij) on all rows (cheaper than subsetting); where α_ij = 0 the direction
        # may be undefined (NaN/inf at umbilics or from estimation) and must not reach H
        t = plane_rows(x, np.where(a[:, None] != 0, directions[:, j], 0.0))
        H = H + (t * a[:, None]).T @ t
    return H, b


def second_order_residual_hessian(x: np.ndarray, normals: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Σ_i d_i ∇²q_i, the second-order-motion term of the SDM matrix (see :func:`sdm_system`)."""
    K = np.zeros((6, 6))
    sn = d @ normals
    K[:3, 3:] = 0.5 * hat(sn)
    K[3:, :3] = K[:3, 3:].T
    xn = (x * d[:, None]).T @ normals  # Σ d_i x_i n_iᵀ
    K[3:, 3:] = 0.5 * (xn + xn.T) - np.trace(xn) * np.eye(3)
    return K


def newton_system(
    x: np.ndarray, normals: np.ndarray, d: np.ndarray, curvatures: np.ndarray, directions: np.ndarray,
    plane: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact Newton system of F(C) = Σ_i d²(exp(C) x_i, Φ) at C = 0 (Lecture §2.4; Pottmann et al. 2006):
    ∇²F(0) = 2 H, ∇F(0) = 2 b with

        H = Σ h_i h_iᵀ + Σ_ij α_ij t_ij t_ijᵀ + Σ_i d_i ∇²q_i,   α_ij = d_i/(d_i − ρ_ij) NOT clamped,

    i.e. the SDM matrix without the clamp plus the second-order-motion term (see :func:`sdm_system`).
    It need not be positive definite away from the solution (points between the surface and a centre
    of curvature); :func:`newton_step` handles that. ``plane`` as in :func:`sdm_system`."""
    return sdm_system(x, normals, d, curvatures, directions, clamp=False, second_order=True, plane=plane)


def newton_step(
    H: np.ndarray, b: np.ndarray, M: np.ndarray, H_fallback: np.ndarray, rtol: float = 1e-6,
) -> tuple["ObservableSolve", bool]:
    """Newton step C = −H⁻¹ b in the observable subspace (:func:`solve_observable`) if H is positive
    definite there, i.e. every generalised eigenvalue of (H, M) with |λ| > rtol·max|λ| is positive;
    otherwise the step of the positive semi-definite ``H_fallback`` (the Gauss–Newton matrix): a
    modified Newton method (Lecture §2.4). Returns (solution, whether the exact Newton matrix was used)."""
    lam = eigh(0.5 * (H + H.T), M, eigvals_only=True)
    scale = float(np.max(np.abs(lam)))
    if scale > 0 and np.all(lam > -rtol * scale):
        return solve_observable(H, b, M, rtol), True
    return solve_observable(H_fallback, b, M, rtol), False


@dataclass(frozen=True)
class ObservableSolve:
    """Solution of H C = −b in the observable subspace: ``step`` C, generalised ``eigenvalues`` λ of
    (H, M) ascending, ``null_space`` (6, k) unobservable twists (M-orthonormal columns)."""

    step: np.ndarray
    eigenvalues: np.ndarray
    null_space: np.ndarray


def solve_observable(H: np.ndarray, b: np.ndarray, M: np.ndarray, rtol: float = 1e-6) -> ObservableSolve:
    """C = −Σ_{λ_k > rtol λ_max} v_k (v_kᵀ b)/λ_k with H v_k = λ_k M v_k, v_kᵀ M v_k = 1.

    Equals −H⁻¹ b when every λ_k is large enough; otherwise the unobservable twists are left at
    zero: the minimal-motion (M-norm) least-squares step (Lecture §2.4)."""
    Hs = 0.5 * (H + H.T)
    lam, V = eigh(Hs, M)
    lam_max = max(float(lam[-1]), 0.0)
    keep = lam > rtol * lam_max if lam_max > 0 else np.zeros(6, bool)
    coeff = np.zeros(6)
    coeff[keep] = -(V[:, keep].T @ b) / lam[keep]
    return ObservableSolve(V @ coeff, lam, V[:, ~keep])


def _fmt(v: np.ndarray) -> str:
    v = np.where(np.abs(v) < 5e-10, 0.0, v)
    return "[" + ", ".join(f"{a:.3g}" for a in v) + "]"


def describe_unobservable(null_space: np.ndarray, center: np.ndarray | None = None, scale: float = 1.0) -> list[str]:
    """Name the unobservable rigid motions spanned by the twists (c̄, c) in ``null_space`` (6, k):
    pure translations ("translation along ...", "translation in the plane with normal ...") and
    rotations ("rotation about an axis along a [through q]"), q the point of the axis nearest the
    origin. The twists act on coordinates x̃ = (x − center)/scale in which the point set has a
    size of about 1 (the working frame of :func:`~course.registration.register`); points and pitches
    are reported in world coordinates (center + scale · q)."""
    k = null_space.shape[1]
    if k == 0:
        return []
    center = np.zeros(3) if center is None else np.asarray(center, dtype=float)
    W = null_space / np.linalg.norm(null_space, axis=0, keepdims=True)
    rot = W[3:, :]
    _, s, Vt = np.linalg.svd(rot)
    s = np.concatenate([s, np.zeros(k - len(s))])
    n_rot = int(np.sum(s > 1e-6 * max(1.0, s[0] if len(s) else 1.0)))
    trans_twists = W @ Vt[n_rot:].T  # pure translations
    rot_twists = W @ Vt[:n_rot].T
    out: list[str] = []
    T = trans_twists[:3]
    n_trans = T.shape[1]
    if n_trans:
        Q, _ = np.linalg.qr(T)
    if n_trans == 1:
        out.append(f"translation along {_fmt(Q[:, 0] * np.sign(Q[np.argmax(np.abs(Q[:, 0])), 0]))}")
    elif n_trans == 2:
        nrm = np.cross(Q[:, 0], Q[:, 1])
        out.append(f"translation in the plane with normal {_fmt(nrm * np.sign(nrm[np.argmax(np.abs(nrm))]))}")
    elif n_trans == 3:
        out.append("translation in every direction")
    if n_rot:
        cbar, c = rot_twists[:3].copy(), rot_twists[3:]
        if n_trans:
            cbar -= Q @ (Q.T @ cbar)  # remove the translational part
        if n_rot >= 2:
            # common centre q with c̄_i = q × c_i = −[c_i]× q for all i
            A = np.concatenate([np.array([[0, c[2, i], -c[1, i]], [-c[2, i], 0, c[0, i]], [c[1, i], -c[0, i], 0]])
                                for i in range(n_rot)], axis=0)
            q, *_ = np.linalg.lstsq(A, cbar.T.reshape(-1), rcond=None)
            what = "any axis" if n_rot == 3 else f"any axis in the plane with normal {_fmt(np.cross(c[:, 0], c[:, 1]) / np.linalg.norm(np.cross(c[:, 0], c[:, 1])))}"
            out.append(f"rotation about {what} through {_fmt(center + scale * q)}")
        else:
            cv, cb = c[:, 0], cbar[:, 0]
            axis = cv / np.linalg.norm(cv)
            axis *= np.sign(axis[np.argmax(np.abs(axis))])
            q = center + scale * np.cross(cv, cb) / (cv @ cv)  # a point of the axis, in world coordinates
            q -= (q @ axis) * axis  # the one nearest the origin
            pitch = (cv @ cb) / (cv @ cv)
            text = f"rotation about an axis along {_fmt(axis)}"
            if n_trans < 2:
                text += f" through {_fmt(q)}"
            if abs(pitch) > 1e-6 and n_trans == 0:
                text = f"screw motion (pitch {scale * pitch:.3g}) about an axis along {_fmt(axis)} through {_fmt(q)}"
            out.append(text)
    return out


def unobservable_message(null_space: np.ndarray, rtol: float, center: np.ndarray | None = None,
                         scale: float = 1.0) -> str:
    """One sentence naming the unobservable motions (used in warnings); arguments as :func:`describe_unobservable`."""
    parts = describe_unobservable(null_space, center, scale)
    verb = "is" if len(parts) == 1 else "are"
    return (f"{' and '.join(parts)} {verb} unobservable for this target (generalised eigenvalues of "
            f"(H, M) below {rtol:g} x the largest); the step is taken in the observable subspace only")

