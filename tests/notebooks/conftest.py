"""The claims a claims-test module checks: ``lecture`` and ``solution`` are the claims recorded by the executed
notebooks the module names in ``LECTURE`` and ``SOLUTION`` (each notebook executes once per test session,
through tests/conftest.py's ``executed``)."""

from __future__ import annotations

import pytest

from course.claims import claims_of


@pytest.fixture(scope="module")
def lecture(request, executed):
    return claims_of(executed(request.module.LECTURE).notebook)


@pytest.fixture(scope="module")
def solution(request, executed):
    return claims_of(executed(request.module.SOLUTION).notebook)
