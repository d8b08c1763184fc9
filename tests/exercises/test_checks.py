"""Each exercise's checks accept every correct answer and reject plausible mistakes.

For exercise NN the module ``mutants_NN.py`` beside this file lists other correct answers
(``CORRECT``: all questions must pass) and plausible wrong ones (``WRONG``: the question each one
targets must fail, the others must pass). The checks run in-process (:mod:`course.grading.local`),
without the "See it work" cells after the last question (the solution's own run keeps them);
that the grader runs the same checks in a sandbox is tested in tests/grading.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import nbformat
import pytest

from course.grading.local import run_locally

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SOURCES = {p.stem[:2]: p for p in sorted((ROOT / "solutions").glob("*.ipynb"))}


def _mutants(number: str):
    spec = importlib.util.spec_from_file_location(f"mutants_{number}", HERE / f"mutants_{number}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


CASES = [
    (number, kind, label)
    for number in SOURCES if (HERE / f"mutants_{number}.py").exists()
    for kind in ("CORRECT", "WRONG")
    for label in getattr(_mutants(number), kind)
]


def test_every_exercise_has_mutants():
    assert SOURCES, "no exercises in solutions/"
    missing = [n for n in SOURCES if not (HERE / f"mutants_{n}.py").exists()]
    assert not missing, f"exercises without mutants_NN.py: {missing}"


@pytest.mark.parametrize("number, kind, label", CASES, ids=[f"{n}-{k.lower()}-{l}" for n, k, l in CASES])
def test_mutant(number, kind, label):
    source = nbformat.read(SOURCES[number], as_version=4)
    entry = getattr(_mutants(number), kind)[label]
    target, answers = (None, entry) if kind == "CORRECT" else entry
    outcomes = run_locally(source, answers, demonstrations=False)  # "See it work" grades nothing
    for grade_id, outcome in outcomes.items():
        if grade_id == target:
            assert not outcome.passed, f"{label!r} passes {grade_id}; the checks must reject it"
        else:
            assert outcome.passed, f"{label!r} fails {grade_id}: {outcome.failures}"


@pytest.mark.parametrize("number", sorted(SOURCES))
def test_the_solution_passes_in_process(number):
    outcomes = run_locally(nbformat.read(SOURCES[number], as_version=4))
    assert all(o.passed for o in outcomes.values()), {k: o.failures for k, o in outcomes.items()}


def test_the_demonstrations_after_the_last_question_can_be_left_out():
    cells = [nbformat.v4.new_code_cell("x = 1"),
             nbformat.v4.new_code_cell("def test_x(student):\n    assert student.value(\"x\") == 1\n",
                                       metadata={"nbgrader": {"grade": True, "grade_id": "x_tests", "points": 1,
                                                              "locked": True, "solution": False}}),
             nbformat.v4.new_code_cell("x = 2  # See it work: rebinding x would fail the check")]
    source = nbformat.v4.new_notebook(cells=cells)
    assert not run_locally(source)["x_tests"].passed                       # every cell runs before the checks
    assert run_locally(source, demonstrations=False)["x_tests"].passed     # the last cell is left out
