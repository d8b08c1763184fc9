"""The exercise format: our release agrees with real nbgrader, the format's rules (checks, per-check
points and visibility, manually graded cells) are enforced with the cell that breaks them, a
release never loses or overwrites a notebook, and exercises/ is up to date."""

from __future__ import annotations

import copy
import shutil
from pathlib import Path

import nbformat
import pytest

from course import authoring
from course.grading import format as fmt
from course.grading import release

ROOT = Path(__file__).resolve().parents[1]

SOURCES = sorted((ROOT / "solutions").glob("*.ipynb"))


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    """The format's complete example (tests/grading/fixtures/example.py): every kind of question."""
    folder = tmp_path_factory.mktemp("example")
    authoring.write(ROOT / "tests" / "grading" / "fixtures" / "example.py", folder / "example.ipynb")
    return folder / "example.ipynb"


def _sources(warmup, example):
    return SOURCES + [warmup[0] / "warmup.ipynb", example]


def test_exercises_are_up_to_date():
    stale = release.release(ROOT / "solutions", ROOT / "exercises", check=True)
    assert not stale, f"run `course release`: out of date: {[(str(c.path), c.action) for c in stale]}"


def test_nbgrader_accepts_the_cell_metadata(warmup, example):
    from nbgrader.preprocessors import CheckCellMetadata

    for path in _sources(warmup, example):
        nb = nbformat.read(path, as_version=4)
        CheckCellMetadata().preprocess(copy.deepcopy(nb), {})  # raises on invalid metadata


def test_nbgrader_makes_the_same_student_cells(warmup, example):
    from nbgrader.preprocessors import ClearHiddenTests, ClearSolutions

    for path in _sources(warmup, example):
        nb = nbformat.read(path, as_version=4)
        theirs, _ = ClearSolutions().preprocess(copy.deepcopy(nb), {})
        theirs, _ = ClearHiddenTests().preprocess(theirs, {})
        ours = release.student_version(nb, path.stem)
        assert [c.source for c in ours.cells] == [c.source for c in theirs.cells], path.name
        assert [c.metadata.get("nbgrader") for c in ours.cells] == [c.metadata.get("nbgrader") for c in theirs.cells]


@pytest.mark.parametrize(
    "source, cell_type",
    [
        ("def f(x):\n    ### BEGIN SOLUTION\n    return x\n    ### END SOLUTION\n", "code"),
        ("a = 1\n# BEGIN SOLUTION\nb = 2\n# END SOLUTION\nc = 3", "code"),
        ("x = 1", "code"),
        ("Explain.\n=== BEGIN SOLUTION ===\nBecause.\n=== END SOLUTION ===", "markdown"),
        ("No markers at all.", "markdown"),
        ("if True:\n\t### BEGIN SOLUTION\n\tpass\n\t### END SOLUTION", "code"),
    ],
)
def test_clear_solution_matches_nbgrader(source, cell_type):
    from nbgrader.preprocessors import ClearSolutions

    cell = (nbformat.v4.new_code_cell if cell_type == "code" else nbformat.v4.new_markdown_cell)(source)
    cell.metadata["nbgrader"] = {"schema_version": 3, "grade": False, "solution": True, "locked": False, "grade_id": "a"}
    nb = nbformat.v4.new_notebook(cells=[cell], metadata={"kernelspec": {"language": "python", "name": "python3", "display_name": "P"}})
    theirs, _ = ClearSolutions().preprocess(nb, {})
    assert fmt.clear_solution(source, cell_type) == theirs.cells[0].source


def test_clear_hidden_tests_matches_nbgrader():
    from nbgrader.preprocessors import ClearHiddenTests

    source = "a = 1\n### BEGIN HIDDEN TESTS\nassert a\n    ### END HIDDEN TESTS\nb = 2\n# BEGIN HIDDEN TESTS\nc\n# END HIDDEN TESTS"
    cell = nbformat.v4.new_code_cell(source)
    cell.metadata["nbgrader"] = {"schema_version": 3, "grade": True, "solution": False, "locked": True, "grade_id": "t", "points": 1}
    theirs, _ = ClearHiddenTests().preprocess(nbformat.v4.new_notebook(cells=[cell]), {})
    assert fmt.clear_hidden_tests(source) == theirs.cells[0].source == "a = 1\nb = 2"


def _one_cell(source="x = 1", **meta):
    cell = nbformat.v4.new_code_cell(source)
    cell.metadata["nbgrader"] = {"schema_version": 3, "grade": False, "solution": False, "locked": False, **meta}
    return nbformat.v4.new_notebook(cells=[cell])


@pytest.mark.parametrize(
    "nb, words",
    [
        (_one_cell(schema_version=2), "schema_version"),
        (_one_cell(grade=True, grade_id="q"), "points"),
        (_one_cell(solution=True, grade_id="bad id"), "grade_id"),
        (_one_cell(solution=True), "grade_id"),
        (_one_cell(colour="red"), "unknown"),
        (_one_cell("### BEGIN SOLUTION\nx = 1", solution=True, grade_id="q"), "without"),
        (_one_cell("### BEGIN HIDDEN TESTS\nassert 1\n### END HIDDEN TESTS", solution=True, grade_id="q"), "not a grade cell"),
        (nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("### BEGIN SOLUTION\n### END SOLUTION")]), "no nbgrader metadata"),
    ],
)
def test_invalid_sources_are_refused_with_the_cell(nb, words):
    with pytest.raises(fmt.FormatError, match="cell 0") as info:
        fmt.validate_source(nb, "demo")
    assert words in str(info.value)


def test_release_writes_removes_and_checks(tmp_path, warmup):
    solutions, _ = warmup
    out = tmp_path / "exercises"
    assert [(c.path.name, c.action) for c in release.release(solutions, out)] == [("warmup.ipynb", "write")]
    assert release.release(solutions, out, check=True) == []
    orphan = nbformat.read(out / "warmup.ipynb", as_version=4)
    orphan.metadata["course"]["exercise"] = "orphan"
    nbformat.write(orphan, out / "orphan.ipynb")  # a release whose source is gone
    nbformat.write(nbformat.v4.new_notebook(), out / "notes.ipynb")  # someone's own notebook
    changes = {c.path.name: c.action for c in release.release(solutions, out, check=True)}
    assert changes == {"orphan.ipynb": "remove", "notes.ipynb": "keep"}
    release.release(solutions, out)
    assert not (out / "orphan.ipynb").exists() and (out / "notes.ipynb").exists()
    student = nbformat.read(out / "warmup.ipynb", as_version=4)
    text = nbformat.writes(student)
    assert "BEGIN SOLUTION" not in text and "HIDDEN" not in text and "test_centroid_random" not in text
    assert student.metadata["course"]["exercise"] == "warmup"


@pytest.mark.parametrize("make, words", [
    (lambda d: d / "missing", "no such folder"),
    (lambda d: (d / "empty").mkdir() or d / "empty", "holds no exercise sources"),
    (lambda d: shutil.copy(ROOT / "pyproject.toml", d / "file.ipynb"), "not a folder"),
])
def test_release_refuses_a_bad_solutions_folder_and_deletes_nothing(tmp_path, warmup, make, words):
    out = tmp_path / "exercises"
    release.release(warmup[0], out)
    with pytest.raises(release.ReleaseError, match=words):
        release.release(make(tmp_path), out)
    assert (out / "warmup.ipynb").exists()


def test_release_never_writes_over_a_source(tmp_path, warmup):
    solutions, _ = warmup
    with pytest.raises(release.ReleaseError, match="folder of their sources"):
        release.release(solutions, solutions)
    out = tmp_path / "exercises"
    out.mkdir()
    shutil.copy(solutions / "warmup.ipynb", out / "warmup.ipynb")  # a source where the release goes
    before = (out / "warmup.ipynb").read_bytes()
    with pytest.raises(release.ReleaseError, match="not a released exercise"):
        release.release(solutions, out)
    assert (out / "warmup.ipynb").read_bytes() == before


def _grade_cell(source, points=3, **meta):
    cell = nbformat.v4.new_code_cell(source)
    cell.metadata["nbgrader"] = {"schema_version": 3, "grade": True, "solution": False, "locked": True,
                                 "grade_id": "q", "points": points, **meta}
    return nbformat.v4.new_notebook(cells=[cell])


def test_checks_are_read_from_the_source_with_their_points_visibility_and_time_limit(example):
    auto, manual = fmt.questions(fmt.read_notebook(example))
    checks = {c.name: c for q in auto for c in q.checks}
    assert checks["test_unit_x"] == fmt.CheckSpec("test_unit_x", hidden=False)
    assert checks["test_random_vector"] == fmt.CheckSpec("test_random_vector", hidden=True, visibility="after_published")
    assert checks["test_identity"].points == 1 and checks["test_random_system"].points == 2
    assert checks["test_random_system"].visibility == "after_due_date"
    assert checks["test_converges_on_hidden_problems"].timeout == 120
    assert [q.partial for q in auto] == [False, True, True]
    assert manual == [fmt.ManualQuestion("solve_explained", 2.0, "markdown")]


@pytest.mark.parametrize("source, points, words", [
    ("assert 1 + 1 == 2", 1, "top-level code in a grade cell runs only in the notebook"),
    ("import numpy as np\nx = 1", 1, "defines no check"),
    ("def test_a(s):\n    pass", 1, "exactly one argument, `student`"),
    ("def test_a(student):\n    pass\ndef test_a(student):\n    pass", 1, "defined twice"),
    ("from course.grading import check\n@check(points=1)\ndef test_a(student): ...\ndef test_b(student): ...", 1, "some checks have"),
    ("from course.grading import check\n@check(points=1)\ndef test_a(student): ...\n@check(points=1)\ndef test_b(student): ...", 3,
     "add up to 2, but the cell has 3"),
    ("from course.grading import check\n@check(visibility='soon')\ndef test_a(student): ...", 1, "visibility must be one of"),
    ("from course.grading import check\nP = 1\n@check(points=P)\ndef test_a(student): ...", 1, "must be a literal"),
    ("from course.grading import check\n@check(timeout=float('nan'))\ndef test_a(student): ...", 1, "must be a literal"),
    ("from course.grading import check\n@check(timeout=-1)\ndef test_a(student): ...", 1, "positive finite"),
    ("from course.grading import check\n@check(weight=1)\ndef test_a(student): ...", 1, "no option 'weight'"),
])
def test_grade_cells_that_would_grade_wrongly_are_refused(source, points, words):
    with pytest.raises(fmt.FormatError, match="cell 0") as info:
        fmt.validate_source(_grade_cell(source, points), "demo")
    assert words in str(info.value)


def test_a_released_partial_credit_cell_may_hold_fewer_points_than_the_cell():
    nb = _grade_cell("from course.grading import check\n@check(points=1)\ndef test_a(student): ...", 3)
    fmt.validate_source(nb, "demo", released=True)
    with pytest.raises(fmt.FormatError):
        fmt.validate_source(nb, "demo")


def test_manually_graded_cells_are_released_as_nbgrader_does(example):
    student = release.student_version(nbformat.read(example, as_version=4), "example")
    cell = next(c for c in student.cells if fmt.is_manual(c))
    assert cell.cell_type == "markdown" and cell.source == fmt.TEXT_STUB
    assert cell.metadata["nbgrader"] == {"schema_version": 3, "grade": True, "solution": True, "locked": False,
                                         "grade_id": "solve_explained", "points": 2}


def test_authoring_takes_the_schema_version_from_the_format():
    nb = authoring.notebook_from_script("# %% [grade] id=t points=1\ndef test_a(student): ...\n")
    assert nb.cells[0].metadata["nbgrader"]["schema_version"] == fmt.SCHEMA_VERSION
