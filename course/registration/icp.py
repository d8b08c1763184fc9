"""ICP revisited (Lecture §2.3; Pottmann et al. 2006, §5).

Point-to-point ICP alternates closest points y_i with the closed-form rigid motion minimising
Σ w_i ‖R x_i + t − y_i‖² (SVD with the reflection fix, or Horn's unit quaternions). Read in the
framework of §2.2 the linearised ICP step is u = −½ M⁻¹ ∇F: gradient descent in the M metric with a
fixed step; near a zero-residual optimum the error contracts linearly with rate 1 − λ_min(M⁻¹ H),
H = Σ h_i h_iᵀ, h_i = (n_i, x_i × n_i).
"""

from __future__ import annotations

import numpy as np

from .._lazy import deferred
from ._validation import as_array, as_points
from .gradient import motion_matrix, objective_gradient, steepest_descent_direction
from .newton import plane_rows

# from scipy.linalg import eigh; from scipy.spatial.transform import Rotation, on first use
eigh, Rotation = deferred("scipy.linalg", "eigh"), deferred("scipy.spatial.transform", "Rotation")

__all__ = [
    "best_rigid_motion",
    "best_rigid_motion_svd",
    "best_rigid_motion_quaternion",
    "icp_gradient_step",
    "plane_matrix",
    "predicted_icp_rate",
    "predicted_gradient_rate",
]


def _prepare(x, y, weights):
    x = as_points(x, "x", min_points=3)
    y = as_points(y, "y", min_points=3)
    if x.shape != y.shape:
        raise ValueError(f"x and y must have the same shape (n, 3), got {x.shape} and {y.shape}")
    w = np.ones(len(x)) if weights is None else as_array(weights, "weights")
    if w.shape != (len(x),) or not np.all(w >= 0) or not np.all(np.isfinite(w)) or not w.sum() > 0:
        raise ValueError(f"weights must be {len(x)} non-negative finite numbers with a positive sum")
    w = w / w.sum()
    mx, my = w @ x, w @ y
    return x - mx, y - my, w, mx, my


def best_rigid_motion_svd(x: np.ndarray, y: np.ndarray, weights: np.ndarray | None = None):
    """Closed-form (R, t) minimising Σ w_i ‖R x_i + t − y_i‖² (Lecture §2.3; Arun/Kabsch/Umeyama).

    With centred points and H = Σ w_i x̃_i ỹ_iᵀ = U S Vᵀ: R = V diag(1, 1, det(V Uᵀ)) Uᵀ (the
    reflection fix keeps det R = +1), t = ȳ − R x̄.
    """
    xc, yc, w, mx, my = _prepare(x, y, weights)
    H = np.dot((xc * w[:, None]).T, yc)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0])
    R = Vt.T @ D @ U.T
    return R, my - R @ mx


def best_rigid_motion_quaternion(x: np.ndarray, y: np.ndarray, weights: np.ndarray | None = None):
    """Horn's closed form (1987): the unit quaternion q maximising qᵀ N q, N the symmetric 4x4 matrix
    built from S = Σ w_i x̃_i ỹ_iᵀ, is its top eigenvector; t = ȳ − R x̄ (Lecture §2.3)."""
    xc, yc, w, mx, my = _prepare(x, y, weights)
    S = np.dot((xc * w[:, None]).T, yc)
    Sxx, Sxy, Sxz = S[0]
    Syx, Syy, Syz = S[1]
    Szx, Szy, Szz = S[2]
    N = np.array([
        [Sxx + Syy + Szz, Syz - Szy, Szx - Sxz, Sxy - Syx],
        [Syz - Szy, Sxx - Syy - Szz, Sxy + Syx, Szx + Sxz],
        [Szx - Sxz, Sxy + Syx, -Sxx + Syy - Szz, Syz + Szy],
        [Sxy - Syx, Szx + Sxz, Syz + Szy, -Sxx - Syy + Szz],
    ])
    _, vec = np.linalg.eigh(N)
    q0, qx, qy, qz = vec[:, -1]  # Horn's order: scalar first
    R = Rotation.from_quat([qx, qy, qz, q0]).as_matrix()  # scipy: scalar last
    return R, my - R @ mx


def best_rigid_motion(x: np.ndarray, y: np.ndarray, weights: np.ndarray | None = None, method: str = "svd"):
    """Closed-form best rigid motion (R, t) for point pairs x_i → y_i; ``method`` "svd" or "quaternion"."""
    if method == "svd":
        return best_rigid_motion_svd(x, y, weights)
    if method == "quaternion":
        return best_rigid_motion_quaternion(x, y, weights)
    raise ValueError(f"method must be 'svd' or 'quaternion', got {method!r}")


def icp_gradient_step(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The linearised ICP step u = −½ M⁻¹ ∇F, which minimises Σ ‖x_i + v(x_i) − y_i‖² over
    velocity fields v(x) = c̄ + c × x: ICP is gradient descent in the M metric with step ½ (§2.3)."""
    return 0.5 * steepest_descent_direction(motion_matrix(x), objective_gradient(x, y))


def plane_matrix(x: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """H = Σ h_i h_iᵀ with h_i = (n_i, x_i × n_i): the Gauss–Newton (point-to-plane) matrix, also
    Σ (n_iᵀ v(x_i))² = Cᵀ H C (Lecture §2.4)."""
    h = plane_rows(x, normals)
    return h.T @ h


def predicted_gradient_rate(x: np.ndarray, normals: np.ndarray, step: float = 0.5) -> float:
    """Predicted linear rate of the gradient method with the fixed step s at a zero-residual optimum
    (Lecture §2.2–2.3): near it the pose error evolves as e_{k+1} ≈ (I − 2s M⁻¹H) e_k, so the rate is
    max_k |1 − 2s λ_k| over the generalised eigenvalues H v = λ M v (0 ≤ λ ≤ 1), H = Σ h_i h_iᵀ,
    h_i = (n_i, x_i × n_i), at the points x_i with normals n_i."""
    lam = eigh(plane_matrix(x, normals), motion_matrix(x), eigvals_only=True)
    return float(np.max(np.abs(1.0 - 2.0 * step * lam)))


def predicted_icp_rate(x: np.ndarray, normals: np.ndarray) -> float:
    """Predicted linear rate of point-to-point ICP at a zero-residual optimum: 1 − λ_min(M⁻¹ H)
    (Pottmann et al. 2006, §5; REFERENCES.md), the gradient method's rate at s = ½
    (:func:`predicted_gradient_rate`). Near 1 when the shape can slide along itself (planes, surfaces
    of revolution)."""
    return predicted_gradient_rate(x, normals, 0.5)
