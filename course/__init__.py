"""Lecture 6, "Line Search Applications": reference code for the course notebooks.

Part A (lecture section 2), rigid registration of depth scans: :mod:`course.registration`.
Part B (lecture section 3), policy gradients: :mod:`course.policy_gradient`.
The machinery that executes notebooks and grades exercises: :mod:`course.notebooks`,
:mod:`course.grading` (exercise format, release, grader).
"""

from pathlib import Path

__version__ = "0.1.0"


def checkout() -> Path | None:
    """The source checkout this package runs from (the folder above ``course/`` that holds
    ``pyproject.toml``), or None when the package is installed from a wheel."""
    root = Path(__file__).resolve().parents[1]
    return root if (root / "pyproject.toml").is_file() and (root / "course" / "__init__.py").is_file() else None
