"""Input checks shared by the policy-gradient modules: a clear ``ValueError`` that names the parameter.

Every check is NaN-proof (written ``not (x > 0)``, which NaN fails, never ``x <= 0``, which NaN
passes) and refuses what numpy would otherwise cast silently: complex numbers (numpy drops the
imaginary part), booleans and non-integral floats where a count is expected, strings.
"""

from __future__ import annotations

from numbers import Integral, Real

import numpy as np

__all__ = ["real_array", "matrix", "number", "count", "generator", "option", "gain_matrix"]


def real_array(name: str, value, shape: tuple[int, ...] | None = None, finite: bool = True) -> np.ndarray:
    """``value`` as a float array (of ``shape`` if given), or ``ValueError`` saying what is wrong."""
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a numeric array, got {type(value).__name__} {value!r:.80}") from None
    if a.dtype.kind == "c":
        raise ValueError(f"{name} must be real, got a complex array (numpy would silently drop the imaginary part)")
    if a.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be a numeric array, got dtype {a.dtype} ({value!r:.80})")
    a = a.astype(float, copy=False)
    if shape is not None and a.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {a.shape}")
    if finite and not np.isfinite(a).all():
        bad = int(np.size(a) - np.count_nonzero(np.isfinite(a)))
        raise ValueError(f"{name} must be finite, got {bad} NaN or inf value(s) of {a.size}")
    return a


def matrix(name: str, value, shape: tuple[int, int]) -> np.ndarray:
    """``value`` as a finite real matrix of ``shape`` (a number is a 1×1 matrix), or ``ValueError``."""
    a = np.atleast_2d(real_array(name, value))
    if a.shape != tuple(shape):
        raise ValueError(f"{name} must be a matrix of shape {tuple(shape)}, got shape {a.shape}")
    return a


def number(name: str, value, low: float | None = None, high: float | None = None, *,
           low_open: bool = False, high_open: bool = False) -> float:
    """``value`` as a finite real float inside ``[low, high]`` (``(low`` / ``high)`` if open), or ``ValueError``."""
    if isinstance(value, np.ndarray) and value.shape == () and value.dtype.kind in "iuf":
        value = value.item()
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, Real):
        raise ValueError(f"{name} must be a real number, got {type(value).__name__} {value!r:.80}")
    x = float(value)
    if not np.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x}")
    too_low = low is not None and not (x > low if low_open else x >= low)
    too_high = high is not None and not (x < high if high_open else x <= high)
    if too_low or too_high:
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        interval = f"{'(' if low_open or low is None else '['}{lo}, {hi}{')' if high_open or high is None else ']'}"
        raise ValueError(f"{name} must lie in {interval}, got {x:g}")
    return x


def count(name: str, value, minimum: int = 1) -> int:
    """``value`` as an integer ≥ ``minimum`` (an integral float such as ``10.0`` is accepted; ``2.5``,
    NaN, booleans and strings are not), or ``ValueError``."""
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be an integer ≥ {minimum}, got the boolean {value}")
    if isinstance(value, Integral):
        n = int(value)
    elif isinstance(value, Real) and np.isfinite(value) and float(value).is_integer():
        n = int(value)
    else:
        raise ValueError(f"{name} must be an integer ≥ {minimum}, got {type(value).__name__} {value!r:.80}")
    if not n >= minimum:
        raise ValueError(f"{name} must be an integer ≥ {minimum}, got {n}")
    return n


def generator(rng, name: str = "rng") -> np.random.Generator:
    """``rng`` itself if it is a ``numpy.random.Generator``, else ``ValueError`` (no hidden global state)."""
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"{name} must be a numpy.random.Generator (e.g. numpy.random.default_rng(0)), "
                         f"got {type(rng).__name__}")
    return rng


def option(name: str, value, options: tuple[str, ...]) -> str:
    """``value`` if it is one of ``options``, else ``ValueError`` listing them."""
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, options))}; got {value!r:.80}")
    return value


def gain_matrix(theta, rows: int, cols: int, name: str = "theta") -> np.ndarray:
    """The parameters θ as the ``rows × cols`` gain matrix Θ: θ given flat (length ``rows·cols``,
    row-major) or as the matrix itself; real and finite, else ``ValueError``."""
    th = real_array(name, theta, finite=False)
    if th.shape not in ((rows * cols,), (rows, cols)):
        raise ValueError(f"{name} must have shape ({rows * cols},) (or ({rows}, {cols}) as a matrix), got {th.shape}")
    if not np.isfinite(th).all():
        raise ValueError(f"{name} must be finite, got {th.ravel()}")
    return th.reshape(rows, cols)
