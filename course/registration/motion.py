"""Rigid motions: velocity fields, the exponential map of a twist, first- and second-order motions.

Lecture §2.2 and §2.4. A twist (instantaneous rigid motion) is the 6-vector ``C = (c̄, c)``:
translation part ``c̄`` first, rotation part ``c`` second, with velocity field ``v(x) = c̄ + c × x``.
Transforms are 4x4 homogeneous matrices ``T = [[R, t], [0, 1]]`` acting as ``x ↦ R x + t``.
"""

from __future__ import annotations

import math

import numpy as np

from .._lazy import deferred
from ._validation import as_points, as_vector

# from scipy.linalg import polar; from scipy.spatial.transform import Rotation, on first use
polar, Rotation = deferred("scipy.linalg", "polar"), deferred("scipy.spatial.transform", "Rotation")

__all__ = [
    "hat",
    "velocity",
    "first_order_motion",
    "second_order_motion",
    "twist_exp",
    "twist_log",
    "rigid_update",
    "make_transform",
    "invert_transform",
    "transform_points",
    "rotation_angle",
    "rotation_error_deg",
    "translation_error",
    "random_rotation",
    "random_transform",
]


def hat(w: np.ndarray) -> np.ndarray:
    """Skew matrix ``[w]×`` with ``[w]× x = w × x``; works on (..., 3) arrays, returns (..., 3, 3)::

        [w]× = [[ 0,   −w_3,  w_2],
                [ w_3,  0,   −w_1],
                [−w_2,  w_1,  0  ]]
    """
    w = np.asarray(w, dtype=float)
    K = np.zeros(w.shape + (3,))
    K[..., 0, 1], K[..., 0, 2] = -w[..., 2], w[..., 1]
    K[..., 1, 0], K[..., 1, 2] = w[..., 2], -w[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -w[..., 1], w[..., 0]
    return K


def _split(C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    C = as_vector(C, 6, "twist C = (c_bar, c)")
    return C[:3], C[3:]


def velocity(C: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Velocity field of the instantaneous rigid motion C = (c̄, c): ``v(x) = c̄ + c × x`` (Lecture §2.2)."""
    cbar, c = _split(C)
    x = as_points(x, "x")
    return cbar + np.cross(c, x)


def first_order_motion(C: np.ndarray, x: np.ndarray) -> np.ndarray:
    """First-order (linear, non-rigid) motion ``x ↦ x + c̄ + c × x`` (Lecture §2.4)."""
    return as_points(x, "x") + velocity(C, x)


def second_order_motion(C: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Second-order motion ``x ↦ x + c̄ + c × x + ½ (c × c̄ + (c cᵀ − ‖c‖² I) x)`` (Lecture §2.4).

    It is the exponential of the twist truncated after the quadratic term:
    R ≈ I + [c]× + ½[c]×², t ≈ c̄ + ½ c × c̄, so it agrees with :func:`twist_exp` to O(‖C‖³).
    """
    cbar, c = _split(C)
    x = as_points(x, "x")
    quad = np.cross(c, cbar) + x @ c[:, None] * c - (c @ c) * x
    return x + cbar + np.cross(c, x) + 0.5 * quad


def twist_exp(C: np.ndarray) -> np.ndarray:
    """Exact exponential map of the twist C = (c̄, c): the time-1 flow of ``v(x) = c̄ + c × x``.

    ``R = exp([c]×) = I + (sin θ)/θ [c]× + (1 − cos θ)/θ² [c]×²`` (Rodrigues) and ``t = V c̄`` with the SE(3) matrix
    ``V = I + (1 − cos θ)/θ² [c]× + (θ − sin θ)/θ³ [c]×²``, θ = ‖c‖ (Lecture §2.2, helical motion).
    Returns the 4x4 transform.
    """
    cbar, c = _split(C)
    theta = float(np.linalg.norm(c))
    K = hat(c)
    K2 = K @ K
    if theta < 1e-4:  # Taylor series of the coefficients, accurate to ~1e-17 here
        s = 1.0 - theta**2 / 6.0
        a = 0.5 - theta**2 / 24.0
        b = 1.0 / 6.0 - theta**2 / 120.0
    else:
        s = np.sin(theta) / theta
        a = (1.0 - np.cos(theta)) / theta**2
        b = (theta - np.sin(theta)) / theta**3
    R = np.eye(3) + s * K + a * K2  # Rodrigues: exp([c]×)
    V = np.eye(3) + a * K + b * K2
    return make_transform(R, V @ cbar)


def twist_log(T: np.ndarray) -> np.ndarray:
    """Inverse of :func:`twist_exp`: the twist C = (c̄, c) with ``twist_exp(C) = T`` (rotation angle < π)."""
    T = np.asarray(T, dtype=float)
    c = Rotation.from_matrix(T[:3, :3]).as_rotvec()
    theta = float(np.linalg.norm(c))
    K = hat(c)
    if theta < 1e-4:
        b = 1.0 / 12.0 + theta**2 / 720.0
    else:
        b = (1.0 - theta * np.sin(theta) / (2.0 * (1.0 - np.cos(theta)))) / theta**2
    V_inv = np.eye(3) - 0.5 * K + b * (K @ K)
    return np.concatenate([V_inv @ T[:3, 3], c])


def rigid_update(C: np.ndarray, order: str = "exp") -> np.ndarray:
    """Rigid 4x4 motion applied for the twist C after a registration step (Lecture §2.4).

    ``order="exp"``: the exact exponential map (helical motion).
    ``order="first"``: the affine map x ↦ x + c̄ + c × x, with its linear part I + [c]× projected onto
    SO(3) (polar decomposition). ``order="second"``: the second-order motion
    (I + [c]× + ½[c]×², c̄ + ½ c × c̄), projected the same way. All three agree to first order in C;
    "second" and "exp" agree to second order.
    """
    cbar, c = _split(C)
    if order == "exp":
        return twist_exp(C)
    K = hat(c)
    if order == "first":
        A, t = np.eye(3) + K, cbar
    elif order == "second":
        A, t = np.eye(3) + K + 0.5 * (K @ K), cbar + 0.5 * np.cross(c, cbar)
    else:
        raise ValueError(f"motion order must be 'exp', 'first' or 'second', got {order!r}")
    R, _ = polar(A)
    return make_transform(R, t)


def make_transform(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """4x4 homogeneous matrix ``[[R, t], [0, 1]]``."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform: ``[[Rᵀ, −Rᵀ t], [0, 1]]``."""
    R, t = T[:3, :3], T[:3, 3]
    return make_transform(R.T, -R.T @ t)


def transform_points(T: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Apply ``x ↦ R x + t`` to an (n, 3) array."""
    return np.dot(x, T[:3, :3].T) + T[:3, 3]  # np.dot: BLAS with the transpose as a flag (x @ R.T copies)


def rotation_angle(T: np.ndarray) -> float:
    """Rotation angle θ ∈ [0, π] (radians) of a rotation matrix or of the rotation part of a 4x4 transform,
    θ = atan2(½‖skew part‖, (tr R − 1)/2) (accurate near 0, where arccos is not)."""
    R = np.asarray(T)[:3, :3]
    cos = min(max((R[0, 0] + R[1, 1] + R[2, 2] - 1.0) / 2.0, -1.0), 1.0)
    sin = 0.5 * math.sqrt((R[2, 1] - R[1, 2]) ** 2 + (R[0, 2] - R[2, 0]) ** 2 + (R[1, 0] - R[0, 1]) ** 2)
    return math.atan2(sin, cos)


def rotation_error_deg(T_a: np.ndarray, T_b: np.ndarray) -> float:
    """Angle in degrees of the relative rotation ``R_aᵀ R_b`` (0 when the rotations agree)."""
    return math.degrees(rotation_angle(np.asarray(T_a)[:3, :3].T @ np.asarray(T_b)[:3, :3]))


def translation_error(T_a: np.ndarray, T_b: np.ndarray) -> float:
    """Euclidean distance between the translation parts of two transforms."""
    return float(np.linalg.norm(np.asarray(T_a)[:3, 3] - np.asarray(T_b)[:3, 3]))


def random_rotation(rng: np.random.Generator, angle_deg: float) -> np.ndarray:
    """Rotation matrix by ``angle_deg`` degrees about a uniformly random axis."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return Rotation.from_rotvec(np.radians(angle_deg) * axis).as_matrix()


def random_transform(
    rng: np.random.Generator, angle_deg: float, translation: float, center: np.ndarray | None = None
) -> np.ndarray:
    """Rigid transform: rotation by ``angle_deg`` about a random axis through ``center`` (default the
    origin), followed by a translation of length ``translation`` in a random direction."""
    R = random_rotation(rng, angle_deg)
    d = rng.normal(size=3)
    d *= translation / np.linalg.norm(d)
    c = np.zeros(3) if center is None else np.asarray(center, dtype=float)
    return make_transform(R, c - R @ c + d)
