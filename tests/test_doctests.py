"""The examples in the docstrings of the package run and print what they say (numpydoc
``Examples`` sections of the entry points: register, train, grade, the line searches, ...)."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import numpy as np
import pytest

import course


def _modules_with_examples() -> list[str]:
    names = []
    for info in pkgutil.walk_packages(course.__path__, "course."):
        if info.name.endswith("__main__"):
            continue
        module = importlib.import_module(info.name)
        if any(t.examples for t in doctest.DocTestFinder(exclude_empty=True).find(module)):
            names.append(info.name)
    return names


@pytest.mark.parametrize("name", _modules_with_examples())
def test_docstring_examples(name):
    module = importlib.import_module(name)
    with np.printoptions(precision=6, suppress=True, legacy=False):
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} docstring examples of {name} failed (see the output above)"
