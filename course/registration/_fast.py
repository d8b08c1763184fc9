"""Internal fast paths of the registration loop: the same quantities as the formula functions students
read (named in each docstring, tested equal to them in tests/registration/test_fast.py), computed with
fewer passes over the points. Numpy is slow on (n, 3) arrays along their short axis (a reduction over
the points, a broadcast add of a 3-vector); a matrix product with the points as its long dimension is a
single BLAS call. Every function takes arrays the loop has validated already.
"""

from __future__ import annotations

import numpy as np

try:  # the gufuncs behind np.linalg.cholesky, inv and eigh (private to numpy: else the public functions)
    from numpy.linalg import _umath_linalg

    if not all(hasattr(_umath_linalg, f) for f in ("cholesky_lo", "inv", "eigh_lo", "eigvalsh_lo")):
        _umath_linalg = None
except ImportError:  # pragma: no cover - a numpy that moved them
    _umath_linalg = None

__all__ = ["moments", "motion_matrix", "plane_system", "plane_and_motion", "observable_step", "rigid_motion",
           "observable_eigenvalues"]


def _with_ones(x: np.ndarray) -> np.ndarray:
    out = np.empty((len(x), 4))
    out[:, :3] = x
    out[:, 3] = 1.0
    return out


def moments(x: np.ndarray, y: np.ndarray | None = None) -> np.ndarray:
    """G = [x 1]ᵀ [y 1] (4x4): Σ x_i y_iᵀ, Σ x_i, Σ y_i and n in one product (y = x if not given)."""
    xh = _with_ones(x)
    return np.dot(xh.T, xh if y is None else _with_ones(y))


def _motion_from_moments(S: np.ndarray, sx: np.ndarray, n: float) -> np.ndarray:
    """M (6x6) from Σ x_i x_iᵀ, Σ x_i and n (:func:`course.registration.gradient.motion_matrix`)."""
    K = np.array([[0.0, -sx[2], sx[1]], [sx[2], 0.0, -sx[0]], [-sx[1], sx[0], 0.0]])  # [Σ x]×
    M = np.zeros((6, 6))
    M[0, 0] = M[1, 1] = M[2, 2] = n
    M[:3, 3:] = -K
    M[3:, :3] = K
    M[3:, 3:] = -S
    tr = S[0, 0] + S[1, 1] + S[2, 2]
    M[3, 3] += tr
    M[4, 4] += tr
    M[5, 5] += tr
    return M


def motion_matrix(x: np.ndarray) -> np.ndarray:
    """:func:`course.registration.gradient.motion_matrix` (unweighted), from :func:`moments`."""
    G = moments(x)
    return _motion_from_moments(G[:3, :3], G[:3, 3], G[3, 3])


def _plane_rows(x: np.ndarray, normals: np.ndarray, d: np.ndarray, extra: int = 0) -> np.ndarray:
    """The rows (n_i, x_i × n_i, d_i) (n, 7), with ``extra`` more columns left to fill."""
    A = np.empty((len(x), 7 + extra))
    A[:, :3] = normals
    x0, x1, x2 = x[:, 0], x[:, 1], x[:, 2]
    n0, n1, n2 = normals[:, 0], normals[:, 1], normals[:, 2]
    np.subtract(x1 * n2, x2 * n1, out=A[:, 3])
    np.subtract(x2 * n0, x0 * n2, out=A[:, 4])
    np.subtract(x0 * n1, x1 * n0, out=A[:, 5])
    A[:, 6] = d
    return A


def plane_system(x: np.ndarray, normals: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`course.registration.newton.point_to_plane_system`: H = Σ h_i h_iᵀ, b = Σ d_i h_i with
    h_i = (n_i, x_i × n_i), both from one product of the rows (h_i, d_i)."""
    A = _plane_rows(x, normals, d)
    G = np.dot(A.T, A)
    return G[:6, :6], G[:6, 6].copy()


def plane_and_motion(x: np.ndarray, normals: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`plane_system` and :func:`motion_matrix` together, (H, b, M), from one product of the rows
    (h_i, d_i, x_i, 1): the Gauss–Newton step needs both at the same points. The rows are laid out as
    the columns of an (11, n) array, so that every one is written contiguously (measured 1.8x faster
    than writing the columns of an (n, 11) array for 3861 points)."""
    A = np.empty((11, len(x)))
    A[0:3] = normals.T
    A[7:10] = x.T
    x0, x1, x2 = A[7], A[8], A[9]
    n0, n1, n2 = A[0], A[1], A[2]
    tmp = np.empty(len(x))
    for row, (a, b, c, e) in zip((3, 4, 5), ((x1, n2, x2, n1), (x2, n0, x0, n2), (x0, n1, x1, n0))):
        np.multiply(a, b, out=A[row])  # (x × n)_k = a b − c e
        np.multiply(c, e, out=tmp)
        A[row] -= tmp
    A[6] = d
    A[10] = 1.0
    G = np.dot(A, A.T)
    return G[:6, :6], G[:6, 6].copy(), _motion_from_moments(G[7:10, 7:10], G[7:10, 10], G[10, 10])


def _inverse_cholesky(M: np.ndarray) -> np.ndarray:
    """``np.linalg.inv(np.linalg.cholesky(M))`` (the same LAPACK calls, numpy's gufuncs without the
    wrappers' checks: ~40 us less per 6x6 step); ``LinAlgError`` as cholesky's when M is not positive definite."""
    if _umath_linalg is None:
        return np.linalg.inv(np.linalg.cholesky(M))
    with np.errstate(invalid="ignore", divide="ignore", over="ignore", under="ignore"):
        Li = _umath_linalg.inv(_umath_linalg.cholesky_lo(M, signature="d->d"), signature="d->d")
    if not np.isfinite(Li).all():
        raise np.linalg.LinAlgError("Matrix is not positive definite")
    return Li


def _eigh(A: np.ndarray, vectors: bool = True):
    """``np.linalg.eigh(A)`` (or ``eigvalsh``) through numpy's gufunc, ``LinAlgError`` if it does not converge."""
    if _umath_linalg is None:
        return np.linalg.eigh(A) if vectors else np.linalg.eigvalsh(A)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore", under="ignore"):
        out = _umath_linalg.eigh_lo(A, signature="d->dd") if vectors else _umath_linalg.eigvalsh_lo(A, signature="d->d")
    if not np.isfinite(out[0] if vectors else out).all():
        raise np.linalg.LinAlgError("Eigenvalues did not converge")
    return out


def observable_step(H: np.ndarray, b: np.ndarray, M: np.ndarray, rtol: float) -> np.ndarray:
    """``solve_observable(H, b, M, rtol).step`` (:func:`course.registration.newton.solve_observable`):
    the generalised eigenproblem H v = λ M v reduced to a standard one with the Cholesky factor
    M = L Lᵀ, A = L⁻¹ H L⁻ᵀ = W Λ Wᵀ, v_k = L⁻ᵀ w_k (what LAPACK's sygv does), with numpy's
    small-matrix routines instead of scipy's checked wrapper."""
    Li = _inverse_cholesky(M)
    A = Li @ (0.5 * (H + H.T)) @ Li.T
    lam, W = _eigh(0.5 * (A + A.T))
    lam_max = lam[-1]
    if not lam_max > 0:
        return np.zeros(6)
    V = Li.T @ W
    coeff = V.T @ b
    keep = lam > rtol * lam_max
    coeff[keep] /= -lam[keep]
    coeff[~keep] = 0.0
    return V @ coeff


def observable_eigenvalues(H: np.ndarray, M: np.ndarray) -> np.ndarray:
    """The generalised eigenvalues λ of H v = λ M v, ascending (those of ``solve_observable``), by the
    Cholesky whitening of :func:`observable_step`."""
    Li = _inverse_cholesky(M)
    A = Li @ (0.5 * (H + H.T)) @ Li.T
    return _eigh(0.5 * (A + A.T), vectors=False)


def rigid_motion(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """:func:`course.registration.icp.best_rigid_motion_svd` (unweighted) as a 4x4 transform: the
    cross-covariance Σ (x_i − x̄)(y_i − ȳ)ᵀ = Σ x_i y_iᵀ − n x̄ ȳᵀ from three matrix products (xᵀy and the
    sums 1ᵀx, 1ᵀy; the loop's points are centred on the source, so the subtraction loses nothing), then
    the same SVD with the reflection fix."""
    n = len(x)
    ones = np.ones(n)
    mx, my = np.dot(ones, x) / n, np.dot(ones, y) / n
    H = np.dot(x.T, y) - n * np.outer(mx, my)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0])
    T = np.eye(4)
    T[:3, :3] = Vt.T @ D @ U.T
    T[:3, 3] = my - T[:3, :3] @ mx
    return T

