"""What grade cells use: the ``@check`` decorator, and assertions that run in the grader's
process, on plain data only.

Each assertion first checks the *kind* of what the student returned (a number, an array of the
expected shape, finite), then compares, and fails with a sentence a student can act on.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def check(fn=None, *, points: float | None = None, visibility: str | None = None, timeout: float | None = None):
    """Mark a check (``def test_NAME(student)``) with its own ``points`` (partial credit: every
    check of the cell then has points, adding up to the cell's), its Gradescope ``visibility``
    ("visible", "after_due_date", "after_published", "hidden"; default "visible", and
    "after_published" for hidden checks) and ``timeout``, the time limit in seconds of each call
    it makes to the student's code (default: the grader's ``--cell-timeout``).

    The grader reads these from the cell's source without running it
    (:func:`course.grading.format.parse_checks`), so they must be literals. Used as ``@check`` or
    ``@check(points=2)``; it returns the function unchanged.
    """

    def mark(function):
        function.course_check = {"points": points, "visibility": visibility, "timeout": timeout}
        return function

    return mark(fn) if fn is not None else mark


def as_numeric(actual: Any, what: str = "the result") -> np.ndarray:
    """``actual`` as a float (or complex) array, or an ``AssertionError`` saying what it was."""
    if isinstance(actual, (bool, np.bool_)):
        raise AssertionError(f"{what} is a bool ({actual}), expected a number or an array of numbers")
    if actual is None or isinstance(actual, (str, dict)):
        raise AssertionError(f"{what} is {type(actual).__name__ if actual is not None else 'None'}, expected a number or an array of numbers")
    try:
        array = np.asarray(actual)
    except ValueError as exc:  # ragged lists
        raise AssertionError(f"{what} is a ragged sequence, expected an array of numbers ({exc})") from None
    if array.dtype.kind not in "iufc":
        raise AssertionError(f"{what} has elements of kind {array.dtype}, expected numbers")
    return array if array.dtype.kind == "c" else array.astype(float)


def _index(index) -> str:
    index = tuple(int(i) for i in index)
    return str(index[0]) if len(index) == 1 else str(index)


def assert_close(actual: Any, expected: Any, *, rtol: float = 1e-6, atol: float = 1e-9, what: str = "the result") -> None:
    """``actual`` has the shape of ``expected`` and equals it within ``atol + rtol |expected|``."""
    expected_array = np.asarray(expected, dtype=complex if np.iscomplexobj(expected) else float)
    array = as_numeric(actual, what)
    if array.shape != expected_array.shape:
        raise AssertionError(f"{what} has shape {array.shape}, expected shape {expected_array.shape}")
    bad = ~np.isfinite(array)
    if bad.any() and np.isfinite(expected_array).all():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        raise AssertionError(f"{what} contains {array[index]} at index {_index(index)}, expected finite numbers")
    error = np.abs(array - expected_array)
    tolerance = atol + rtol * np.abs(expected_array)
    if not np.all(error <= tolerance):
        excess = np.where(np.isfinite(error), error - tolerance, np.inf)
        index = np.unravel_index(int(np.argmax(excess)), error.shape) if error.ndim else ()
        got, want = array[index], expected_array[index]
        where = f" at index {_index(index)}" if error.ndim else ""
        raise AssertionError(
            f"{what} is wrong{where}: got {got:.6g}, expected {want:.6g} "
            f"(|error| {error[index]:.3g} > tolerance {tolerance[index]:.3g})"
        )


def assert_shape(actual: Any, shape: tuple[int, ...], what: str = "the result") -> np.ndarray:
    """``actual`` is a numeric array of exactly ``shape``; returns it as a float array."""
    array = as_numeric(actual, what)
    if array.shape != tuple(shape):
        raise AssertionError(f"{what} has shape {array.shape}, expected shape {tuple(shape)}")
    return array


def assert_rotation(actual: Any, what: str = "the rotation", tol: float = 1e-6) -> np.ndarray:
    """``actual`` is a proper 3x3 rotation: orthogonal with determinant +1 (not a reflection).

    ``tol`` bounds max |RᵀR - I|: 1e-6 accepts a rotation computed in float32 (eps 1.2e-7), and any
    matrix that is not a rotation misses it by far more."""
    R = assert_shape(actual, (3, 3), what)
    if not np.isfinite(R).all():
        raise AssertionError(f"{what} contains NaN or inf")
    if np.abs(R.T @ R - np.eye(3)).max() > tol:
        raise AssertionError(f"{what} is not orthogonal: max |RᵀR - I| = {np.abs(R.T @ R - np.eye(3)).max():.3g}")
    if np.linalg.det(R) < 0:
        raise AssertionError(f"{what} is a reflection (det = {np.linalg.det(R):.3f}), expected a proper rotation (det = +1)")
    return R


def assert_true(condition: Any, message: str) -> None:
    """Fail with ``message`` unless ``condition`` is a real ``True`` (not merely truthy)."""
    if condition is not True and not (isinstance(condition, np.bool_) and bool(condition)):
        raise AssertionError(message)


def assert_raises(kind: str, call, *args: Any, **kwargs: Any) -> str:
    """``call(*args)`` (a student's function) raises an exception named ``kind`` (e.g. "ValueError").

    Returns the student's message. Fails if the call returns, or raises something else.
    """
    from .student import StudentError

    try:
        call(*args, **kwargs)
    except StudentError as exc:
        if f"raised {kind}" in str(exc):
            return str(exc)
        raise AssertionError(f"expected {kind}, but {exc}") from None
    raise AssertionError(f"{getattr(call, '__name__', 'the function')} returned instead of raising {kind}")
