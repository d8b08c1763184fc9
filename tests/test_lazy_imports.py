"""The library imports scipy when a function first needs it, not on ``import course.registration``
(course/_lazy.py): a grading kernel and the grader collecting checks then skip ≈1 s of imports."""

import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg
import scipy.spatial
from scipy.spatial.transform import Rotation

from course._lazy import deferred
from course.registration import icp, motion


def _scipy_modules_after(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-I", "-c", code + "\nimport sys; print(' '.join(sys.modules))"],
                         capture_output=True, text=True, check=True).stdout.split()
    return {m for m in out if m.startswith("scipy.") and m.split(".")[1] in ("linalg", "optimize", "spatial", "special", "stats", "sparse")}


def test_importing_the_library_imports_no_scipy_subpackage():
    assert _scipy_modules_after("import course.registration, course.policy_gradient.lqr, course.policy_gradient.natural_gradient, "
                                "course.policy_gradient.policies, course.policy_gradient.finite_differences, course.line_search") == set()


def test_the_first_call_imports_scipy_and_gives_scipys_answer():
    assert "scipy.spatial" in _scipy_modules_after("import numpy; from course.registration import motion; motion.twist_log(numpy.eye(4))")
    a = np.array([[2.0, 1.0], [1.0, 3.0]])
    assert np.array_equal(icp.eigh(a, eigvals_only=True), scipy.linalg.eigh(a, eigvals_only=True))
    assert np.array_equal(icp.Rotation.from_rotvec([0.0, 0.0, 0.5]).as_matrix(),
                          Rotation.from_rotvec([0.0, 0.0, 0.5]).as_matrix())
    assert isinstance(motion.Rotation.from_rotvec([0.1, 0.0, 0.0]), motion.Rotation)
    assert isinstance(deferred("scipy.spatial", "cKDTree")(np.eye(3)), scipy.spatial.cKDTree)
    assert "imported>" in repr(icp.eigh)


def test_a_missing_name_says_so_when_used():
    missing = deferred("scipy.linalg", "no_such_function")
    assert "first use" in repr(missing)
    with pytest.raises(AttributeError, match="no_such_function"):
        missing(1)
