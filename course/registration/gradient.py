"""Gradient-based registration (Lecture §2.2; Pottmann et al. 2006, §4).

For the objective F = Σ ‖x_i − y_i‖² (y_i foot points, f_i = x_i − y_i) and a twist C = (c̄, c):

* directional derivative ``∇_C F = 2 Σ (f_iᵀ c̄ + (x_i × f_i)ᵀ c)``, so ``∇F = 2 Σ (f_i, x_i × f_i)``;
* normalisation ``Σ ‖c̄ + c × x_i‖² = Cᵀ M C`` with the 6x6 matrix
  ``M = Σ [[I, −[x_i]×], [[x_i]×, ‖x_i‖² I − x_i x_iᵀ]]``;
* steepest descent in that metric: ``D = −M⁻¹ ∇F``; the step along D is found by a line search
  and applied as the exact rigid motion exp(s D).
"""

from __future__ import annotations

import numpy as np

from .._lazy import deferred
from .motion import hat

# from scipy.linalg import cho_factor, cho_solve, on first use
cho_factor, cho_solve = deferred("scipy.linalg", "cho_factor"), deferred("scipy.linalg", "cho_solve")

__all__ = ["motion_matrix", "objective_gradient", "steepest_descent_direction"]


def motion_matrix(x: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """The 6x6 matrix M with Σ w_i ‖c̄ + c × x_i‖² = Cᵀ M C (Lecture §2.2, normalisation).

    Closed form: M = [[Σw I, −[Σ w x]×], [[Σ w x]×, Σ w (‖x‖² I − x xᵀ)]] — no loop over points.
    """
    x = np.asarray(x, dtype=float)
    if weights is None:
        sw, sx, S = float(len(x)), x.sum(axis=0), x.T @ x
    else:
        w = np.asarray(weights, dtype=float)
        sw, sx, S = w.sum(), w @ x, (x * w[:, None]).T @ x
    M = np.empty((6, 6))
    M[:3, :3] = sw * np.eye(3)
    M[:3, 3:] = -hat(sx)
    M[3:, :3] = hat(sx)
    M[3:, 3:] = np.trace(S) * np.eye(3) - S
    return M


def objective_gradient(x: np.ndarray, foot: np.ndarray) -> np.ndarray:
    """∇F = 2 Σ (f_i, x_i × f_i), f_i = x_i − y_i: the gradient of F = Σ ‖x_i − y_i‖² with respect
    to the twist C = (c̄, c) at C = 0, the foot points held fixed (Lecture §2.2)."""
    f = x - foot
    return 2.0 * np.concatenate([f.sum(axis=0), np.cross(x, f).sum(axis=0)])


def steepest_descent_direction(M: np.ndarray, grad: np.ndarray) -> np.ndarray:
    """D = −M⁻¹ ∇F, steepest descent in the metric Cᵀ M C (Lecture §2.2). M is symmetric positive
    definite unless the points are collinear; then a ``ValueError`` says so."""
    try:
        factor = cho_factor(M)
    except np.linalg.LinAlgError as err:
        raise ValueError("the 6x6 matrix M is singular: the source points are collinear (or fewer "
                         "than 3 distinct points), so a rigid motion is not determined") from err
    return -cho_solve(factor, grad)
