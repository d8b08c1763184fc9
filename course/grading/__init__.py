"""Grading exercises with pytest, nbgrader-style, without trusting the submission.

A grade cell (nbgrader metadata ``grade: true``, ``points``) holds pytest checks::

    from course.grading import run_tests, assert_close, check

    def test_plane_limit(student):
        assert_close(student.fd_coefficients(0.0, 1.0, 2.0), [0.0, 0.0, 1.0])

    @check(timeout=60)
    def test_on_a_hidden_problem(student): ...

    run_tests()

Run in the notebook, ``run_tests()`` checks the notebook's own functions and prints the outcome.
The grader (:mod:`course.grading.grader`, ``course grade``) runs the instructor's copy of the same
functions under pytest in its own process, against the submission executed in a sandboxed kernel.
The format is :mod:`course.grading.format`; releasing exercises :mod:`course.grading.release`.
"""

from .checks import as_numeric, assert_close, assert_raises, assert_rotation, assert_shape, assert_true, check
from .student import CheckError, KernelDied, LocalStudent, Student, StudentError, StudentTimeout, run_tests
from .wire import Expr, WireError

__all__ = [
    "CheckError",
    "Expr",
    "KernelDied",
    "LocalStudent",
    "Student",
    "StudentError",
    "StudentTimeout",
    "WireError",
    "as_numeric",
    "assert_close",
    "assert_raises",
    "assert_rotation",
    "assert_shape",
    "assert_true",
    "check",
    "run_tests",
]
