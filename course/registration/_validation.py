"""Input checks shared by the registration modules: a clear ``ValueError`` that names the parameter,
says what was wrong and what was expected. Every test is written so that NaN fails it
(``not (x > 0)`` rather than ``x <= 0``), and complex input is refused rather than cut to its real part.
"""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np

__all__ = ["as_array", "as_points", "as_vector", "as_transform", "as_count", "as_real", "as_choice", "point_spread",
           "SPREAD_TOLERANCE"]

# Relative spread across the best-fit line (σ₂² + σ₃² with σ₁² + σ₂² + σ₃² = 1, the principal extents of the
# centred points) below which a point set counts as collinear: the rotation about that line then moves the
# points by less than 1e-4 of their size, M's condition number exceeds 1e8 and the generalised eigenvalues of
# (H, M) that the unobservability test compares with rank_tolerance (1e-6) lose their meaning.
SPREAD_TOLERANCE = 1e-8


def as_array(x: object, name: str) -> np.ndarray:
    """``x`` as a float array, or ``ValueError`` if it is complex, not numeric or ragged."""
    try:
        a = np.asarray(x)
    except ValueError as err:  # ragged nested sequences
        raise ValueError(f"{name} must be a numeric array, got {type(x).__name__} ({err})") from None
    if a.dtype.kind == "c":
        raise ValueError(f"{name} must be real, got complex values (dtype {a.dtype}); pass the real part "
                         "explicitly if that is what you mean")
    if a.dtype.kind not in "biuf":
        try:
            a = a.astype(float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a numeric array, got dtype {a.dtype}") from None
    return a.astype(float, copy=False)


def as_points(x: object, name: str = "points", min_points: int = 1) -> np.ndarray:
    """Return ``x`` as a float array of shape (n, 3), or raise ``ValueError`` saying what was expected."""
    a = as_array(x, name)
    if a.ndim == 1 and a.shape[0] == 3:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must be an array of shape (n, 3), got shape {a.shape}")
    if a.shape[0] < min_points:
        raise ValueError(f"{name} needs at least {min_points} points, got {a.shape[0]}")
    if not (np.isfinite(a.sum()) or np.isfinite(a).all()):  # a finite sum: all finite (no temporary)
        bad = ~np.isfinite(a)
        rows = np.flatnonzero(bad.any(axis=1))
        raise ValueError(
            f"{name} contains {int(bad.sum())} non-finite values (NaN or inf) in {rows.size} rows "
            f"(first row {int(rows[0])}); remove or repair them before calling"
        )
    return a


def as_vector(x: object, size: int, name: str = "vector") -> np.ndarray:
    """Return ``x`` as a finite float vector of shape (size,), or raise ``ValueError``."""
    a = as_array(x, name)
    if a.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf: {a}")
    return a


def as_transform(T: object, name: str = "transformation") -> np.ndarray:
    """Return ``T`` as a 4x4 rigid transform (rotation part orthonormal, det +1), or raise ``ValueError``."""
    a = as_array(T, name)
    if a.shape != (4, 4):
        raise ValueError(f"{name} must be a 4x4 homogeneous matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    R = a[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or not np.linalg.det(R) > 0:
        raise ValueError(f"{name}[:3, :3] must be a proper rotation (R^T R = I, det R = +1)")
    if not np.array_equal(a[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"{name} last row must be [0, 0, 0, 1], got {a[3]}")
    return a


def as_count(x: object, name: str, minimum: int = 0) -> int:
    """``x`` as an integer ≥ ``minimum`` (3 and 3.0 are accepted, 2.5, NaN, inf, True and '3' are not)."""
    ok = isinstance(x, Integral) and not isinstance(x, bool)
    if not ok and isinstance(x, Real) and not isinstance(x, bool) and math.isfinite(x) and float(x).is_integer():
        ok = True
    if not ok or int(x) < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {x!r}")
    return int(x)


def as_real(x: object, name: str, *, positive: bool = False, nonnegative: bool = False, below: float | None = None,
            allow_inf: bool = False) -> float:
    """``x`` as a real number (not bool, str or complex), finite unless ``allow_inf`` (+inf only), and
    ``> 0`` / ``>= 0`` / ``< below`` as asked; otherwise a ``ValueError`` naming ``name``."""
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (Real, np.floating, np.integer)):
        raise ValueError(f"{name} must be a real number, got {x!r} ({type(x).__name__})")
    v = float(x)
    ok = (v > 0 if positive else True) and (v >= 0 if nonnegative else True) and (v < below if below is not None else True)
    if not (ok and v == v and (math.isfinite(v) or (allow_inf and v == math.inf))):
        kind = "positive " if positive else "non-negative " if nonnegative else ""
        kind += "number (np.inf allowed)" if allow_inf else "finite number"
        raise ValueError(f"{name} must be a {kind}{f' below {below:g}' if below is not None else ''}, got {x!r}")
    return v


def as_choice(x: object, name: str, choices: tuple[str, ...]) -> str:
    """``x`` if it is one of the strings ``choices``, else a ``ValueError`` listing them."""
    if not isinstance(x, str) or x not in choices:
        raise ValueError(f"{name} must be one of {', '.join(repr(c) for c in choices)}; got {x!r}")
    return x


def point_spread(points: np.ndarray, name: str) -> tuple[np.ndarray, float]:
    """Centroid and RMS radius √(mean ‖p_i − p̄‖²) of a validated (n, 3) point set, or a ``ValueError``
    when the points coincide or are (nearly) collinear, so that a rigid motion is not determined.

    Both tests are relative (they do not change when the set is moved or scaled): the points coincide
    when their radius is at the round-off level of their coordinates, and they are collinear when the
    squared spread across the best-fit line is below :data:`SPREAD_TOLERANCE` of the squared radius."""
    n = len(points)
    center = np.dot(np.ones(n), points) / n  # the mean (a matrix product: one pass over the points)
    xc = points - center
    scatter = np.dot(xc.T, xc)               # Σ (p_i − p̄)(p_i − p̄)ᵀ
    scale = float(np.sqrt(np.trace(scatter) / n))
    magnitude = max(float(points.max()), -float(points.min()))  # max |p_ij|
    if not scale > 16 * np.finfo(float).eps * magnitude or scale == 0:
        raise ValueError(f"{name}: all {len(points)} points coincide (to round-off); a rigid motion is not determined")
    lam = np.linalg.eigvalsh(scatter / (n * scale**2))  # ascending, sum 1
    across = float(lam[0] + lam[1])
    if not across >= SPREAD_TOLERANCE:
        raise ValueError(
            f"{name} are {'collinear' if across < 1e-14 else 'nearly collinear'}: their spread across the best-fit "
            f"line is {np.sqrt(max(across, 0.0)):.2g} of their size (at least {np.sqrt(SPREAD_TOLERANCE):g} is "
            "needed), so the rotation about that line is not determined")
    return center, scale
