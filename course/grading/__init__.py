"""Grading exercises with pytest, nbgrader-style, without trusting the submission.

A grade cell (nbgrader metadata ``grade: true``, ``points``) holds pytest checks::

    from course.grading import run_tests, assert_close, check

    def test_a_sphere_s_crossover_is_its_radius(student):
        assert_close(student.crossover_distance(0.5, 0.5), 0.5)

    @check(timeout=60)
    def test_on_a_hidden_problem(student): ...

    run_tests()

Run in the notebook, ``run_tests()`` checks the notebook's own functions and prints the outcome.
The grader (:mod:`course.grading.grader`, ``course grade``) runs the instructor's copy of the same
functions under pytest in its own process, against the submission executed in a sandboxed kernel.
The format is :mod:`course.grading.format`; releasing exercises :mod:`course.grading.release`.
"""

from importlib import import_module

_EXPORTS = {
    "check": "checks", "as_numeric": "checks", "assert_close": "checks", "assert_raises": "checks",
    "assert_rotation": "checks", "assert_shape": "checks", "assert_true": "checks",
    "CheckError": "student", "KernelDied": "student", "LocalStudent": "student", "Student": "student",
    "StudentError": "student", "StudentTimeout": "student", "run_tests": "student",
    "Expr": "wire", "WireError": "wire",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    """The grade cells' API, imported on first use (the grader's command line needs none of numpy)."""
    if name in _EXPORTS:
        value = getattr(import_module(f"{__name__}.{_EXPORTS[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
