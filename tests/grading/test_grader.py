"""The grader grades: full marks for every solution, zero for every untouched exercise, a
Gradescope results.json, exit statuses, the student's self-check, and the merge of cells."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import nbformat
import pytest

from course.grading import format as fmt
from course.grading import grader

ROOT = Path(__file__).resolve().parents[2]
REAL = sorted((ROOT / "solutions").glob("*.ipynb"))


def _exercises(warmup):
    """(solution path, exercise path, source dir) for the course's exercises and the warm-up."""
    out = [(p, ROOT / "exercises" / p.name, ROOT / "solutions") for p in REAL]
    return out + [(warmup[0] / "warmup.ipynb", warmup[1] / "warmup.ipynb", warmup[0])]


@pytest.fixture(scope="module")
def graded_pairs(warmup):
    """Every solution and every untouched exercise, graded as one class on all cores."""
    pairs = _exercises(warmup)
    by_source: dict = {}
    for solution, exercise, source in pairs:
        by_source.setdefault(source, []).extend([solution, exercise])
    reports = {}
    for source, paths in by_source.items():
        for path, report in zip(paths, grader.grade_many(paths, source_dir=source)):
            reports[path] = report
    return [(s.stem, reports[s], reports[e]) for s, e, _ in pairs]


def test_solutions_score_full_marks_and_exercises_zero(graded_pairs):
    for name, full, empty in graded_pairs:
        assert isinstance(full, grader.GradeReport) and isinstance(empty, grader.GradeReport), name
        assert full.score == full.max_score > 0, full.text()
        assert all(q.checks for q in full.questions), full.text()
        assert empty.max_score == full.max_score
        for question in empty.questions:
            assert question.points == 0 and question.checks and all(not c.passed for c in question.checks), empty.text()


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "course", *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_cli_writes_gradescope_results(warmup, tmp_path, valid_results):
    solutions, exercises = warmup
    out = tmp_path / "results.json"
    done = _cli("grade", exercises / "warmup.ipynb", "--source", solutions, "--json", out)
    assert done.returncode == 0, done.stderr
    results = json.loads(out.read_text())
    assert valid_results(results), results
    assert results["score"] == 0
    scored = [(t["name"], t["score"], t["max_score"], t["visibility"]) for t in results["tests"] if "score" in t]
    assert scored == [("centroid_tests (all checks must pass)", 0, 2, "after_published"),
                      ("rotation_tests (all checks must pass)", 0, 3, "after_published")]
    visible = [t["name"] for t in results["tests"] if t["visibility"] == "visible"]
    assert visible == ["centroid_tests: test_centroid_of_a_cube", "rotation_tests: test_quarter_turn"]
    assert all("NotImplementedError" in t["output"] for t in results["tests"])
    assert "test_centroid_random" not in " ".join(t["output"] + t["name"] for t in results["tests"] if t["visibility"] == "visible")


def test_self_check_runs_only_the_visible_checks(warmup, tmp_path):
    solutions, exercises = warmup
    report = grader.grade(solutions / "warmup.ipynb", source_dir=exercises, visible_only=True)
    names = {c.name for q in report.questions for c in q.checks}
    assert names == {"test_centroid_of_a_cube", "test_quarter_turn"}
    assert report.score == report.max_score
    done = _cli("check", solutions / "warmup.ipynb", "--source", exercises)
    assert done.returncode == 0 and "5 / 5 points" in done.stdout, done.stdout + done.stderr


@pytest.mark.parametrize(
    "make, words",
    [
        (lambda d: d / "missing.ipynb", "no such file"),
        (lambda d: (d / "notes.ipynb").write_text("this is not json") and d / "notes.ipynb", "not a Jupyter notebook"),
        (lambda d: nbformat.write(nbformat.v4.new_notebook(), d / "mystery.ipynb") or d / "mystery.ipynb", "unknown exercise"),
    ],
)
def test_cli_exits_non_zero_only_when_it_cannot_grade(warmup, tmp_path, make, words):
    path = make(tmp_path)
    done = _cli("grade", path, "--source", warmup[0])
    assert done.returncode == 2 and words in done.stderr, done.stderr


def test_a_folder_is_graded_into_one_gradebook(warmup, tmp_path):
    solutions, exercises = warmup
    folder = tmp_path / "class"
    folder.mkdir()
    for name, src in (("alice", solutions), ("bob", exercises)):
        (folder / name).mkdir()
        (folder / name / "warmup.ipynb").write_bytes((src / "warmup.ipynb").read_bytes())
    book = tmp_path / "grades.csv"
    done = _cli("grade", folder, "--source", solutions, "--gradebook", book, "--jobs", "2")
    assert done.returncode == 0, done.stdout + done.stderr
    rows = {row["student"]: row for row in csv.DictReader(open(book))}
    assert sorted(rows) == ["alice", "bob"]  # the student is the folder's name
    assert (rows["alice"]["total"], rows["bob"]["total"]) == ("5.0", "0.0")
    assert all(row["status"] == "graded" and row["max"] == "5.0" for row in rows.values())
    assert all(datetime.fromisoformat(row["graded_at"]) and float(row["seconds"]) > 0 for row in rows.values())
    assert "NotImplementedError" in rows["bob"]["problems"]


def _cell(source, gid=None, **flags):
    cell = nbformat.v4.new_code_cell(source)
    if gid:
        cell.metadata["nbgrader"] = {"schema_version": 3, "grade": False, "solution": False, "locked": False, "grade_id": gid, **flags}
    return cell


def test_program_takes_locked_cells_from_the_source_and_restores_deleted_cells():
    source = nbformat.v4.new_notebook(cells=[
        _cell("import numpy as np", "setup", locked=True),
        _cell("def f():\n    ### BEGIN SOLUTION\n    return 1\n    ### END SOLUTION", "f_answer", solution=True),
        _cell("def test_f(student): ...", "f_tests", grade=True, locked=True, points=1),
        _cell("def g():\n    ### BEGIN SOLUTION\n    return 2\n    ### END SOLUTION", "g_answer", solution=True),
    ])
    submission = nbformat.v4.new_notebook(cells=[
        _cell("print('mine')"),
        _cell("np = None", "setup", locked=True),
        _cell("def test_f(student): pass", "f_tests", grade=True, locked=True, points=1),
        _cell("def g():\n    return 3", "g_answer", solution=True),
    ])
    cells, remarks = grader.program(submission, source)
    code = [c for _, _, c in cells]
    assert code == [
        "print('mine')",
        "import numpy as np",
        "def f():\n    # YOUR CODE HERE\n    raise NotImplementedError()",
        "def g():\n    return 3",
    ]
    assert [g for _, g, _ in cells] == [None, "setup", "f_answer", "g_answer"]
    assert list(remarks) == ["f_tests"]  # a test cell holding other code: not run, but said
    assert remarks["f_tests"][0].startswith("error: cell 2") and "move it into `f_answer`" in remarks["f_tests"][0]


def test_the_student_is_the_folder_or_the_file_name():
    assert grader.student_of(Path("class/ada/03_icp.ipynb"), ["03_icp"]) == "ada"  # Gradescope/nbgrader layout
    assert grader.student_of(Path("class/bo_03.ipynb"), ["03_icp"]) == "bo_03"  # one file per student


def _with_grade_cell(solutions: Path, folder: Path, code: str) -> Path:
    """A copy of the warm-up's source whose centroid grade cell holds ``code``; its folder."""
    source = nbformat.read(solutions / "warmup.ipynb", as_version=4)
    for cell in source.cells:
        if fmt.grade_id(cell) == "centroid_tests":
            cell.source = code
    folder.mkdir()
    nbformat.write(source, folder / "warmup.ipynb")
    return folder


def test_a_grade_cell_that_fails_to_load_costs_only_its_question(warmup, tmp_path):
    """An instructor's grade cell that fails when imported (a missing module): that question
    reports it, the others are graded."""
    solutions, _ = warmup
    src = _with_grade_cell(solutions, tmp_path / "src", "import no_such_module_here\n\ndef test_centroid(student):\n    pass")
    report = grader.grade(solutions / "warmup.ipynb", source_dir=src)
    by_id = {q.grade_id: q for q in report.questions}
    assert by_id["rotation_tests"].points == 3
    assert by_id["centroid_tests"].points == 0 and "could not be loaded" in by_id["centroid_tests"].problem


def test_a_grade_cell_that_does_not_parse_is_refused_before_grading(warmup, tmp_path):
    solutions, _ = warmup
    src = _with_grade_cell(solutions, tmp_path / "src", "def test_typo(student:\n    pass")
    with pytest.raises(grader.GradingError, match=r"centroid_tests.*does not parse \(line 1"):
        grader.grade(solutions / "warmup.ipynb", source_dir=src)


def test_a_plain_assert_fails_with_its_line_and_no_pytest_text(warmup, tmp_path):
    """Review: pytest's assertion text leaked into reasons. A plain ``assert`` in a check fails with
    its own line (or its message), never pytest's rewritten comparison ("+  where ...")."""
    solutions, _ = warmup
    src = _with_grade_cell(solutions, tmp_path / "src", (
        "def test_plain(student):\n    assert student.centroid([[0.0, 0.0, 0.0], [2.0, 2.0, 2.0]]).tolist() == [1.0, 1.0, 2.0]\n\n"
        "def test_plain_with_a_message(student):\n    c = student.centroid([[1.0, 2.0, 3.0]])\n"
        "    assert c.sum() == 7.0, 'the centroid of one point is that point'\n"))
    report = grader.grade(solutions / "warmup.ipynb", source_dir=src)
    reasons = {c.name: c.reason for q in report.questions for c in q.checks if not c.passed}
    assert reasons == {
        "test_plain": "check failed: assert student.centroid([[0.0, 0.0, 0.0], [2.0, 2.0, 2.0]]).tolist() == [1.0, 1.0, 2.0]",
        "test_plain_with_a_message": "the centroid of one point is that point",
    }, report.text()
    assert report.score == 3, report.text()


def test_processes_a_submission_leaves_behind_are_killed(warmup, tmp_path):
    """A daemon started with a double fork and setsid escapes the kernel's process group."""
    solutions, exercises = warmup
    marker = f"course-daemon-{os.getpid()}-{time.monotonic_ns()}"
    nb = nbformat.read(solutions / "warmup.ipynb", as_version=4)
    for cell in nb.cells:
        if (fmt.nbgrader_metadata(cell) or {}).get("grade_id") == "centroid_answer":
            cell.source += (
                "\nimport os, sys\nif os.fork() == 0:\n    os.setsid()\n    if os.fork() == 0:\n"
                f"        os.execv(sys.executable, [sys.executable, '-c', 'import time; time.sleep(300)', {marker!r}])\n"
                "    os._exit(0)\n"
            )
    path = tmp_path / "warmup.ipynb"
    nbformat.write(nb, path)
    report = grader.grade(path, source_dir=solutions)
    assert report.score == report.max_score, report.text()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and _with_argument(marker):
        time.sleep(0.2)
    assert not _with_argument(marker), "the daemon outlived grading"


def _with_argument(marker: str) -> list[int]:
    """Live processes with ``marker`` in their command line."""
    found = []
    for entry in os.listdir("/proc"):
        try:
            if entry.isdigit() and marker.encode() in Path(f"/proc/{entry}/cmdline").read_bytes():
                if Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
                    found.append(int(entry))
        except OSError:
            continue
    return found


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    """The format's complete example, released: (solutions dir, exercises dir)."""
    from course import authoring
    from course.grading import release

    base = tmp_path_factory.mktemp("example")
    (base / "solutions").mkdir()
    authoring.write(ROOT / "tests" / "grading" / "fixtures" / "example.py", base / "solutions" / "example.ipynb")
    release.release(base / "solutions", base / "exercises")
    return base / "solutions", base / "exercises"


def test_manual_answers_are_pending_and_checks_carry_their_points(example, tmp_path, valid_results):
    """The example: all-or-nothing, partial credit, a build question on hidden problems with its
    own time limit, and a written answer graded by hand."""
    solutions, exercises = example
    folder = tmp_path / "class"
    for name, src in (("ada", solutions), ("bo", exercises)):
        (folder / name).mkdir(parents=True)
        shutil.copy(src / "example.ipynb", folder / name / "example.ipynb")
    book, out = tmp_path / "grades.csv", tmp_path / "all.json"
    done = _cli("grade", folder, "--source", solutions, "--gradebook", book, "--json", out)
    assert done.returncode == 0, done.stderr
    rows = {row["student"]: row for row in csv.DictReader(open(book))}
    assert rows["ada"]["total"] == "8.0" and rows["bo"]["total"] == "0.0"
    assert rows["ada"]["solve_explained"] == "pending (2, answered)" and rows["ada"]["pending_points"] == "2.0"
    assert rows["bo"]["solve_explained"] == "pending (2, not answered)"
    assert "pending: 2 points to be graded by hand" in done.stdout
    results = json.loads(out.read_text())
    ada = next(r for key, r in results.items() if "/ada/" in key)
    assert valid_results(ada) and ada["score"] == 8 and ada["extra_data"]["pending_manual_points"] == 2
    entries = {t["name"]: t for t in ada["tests"]}
    assert entries["solve_tests: test_random_system"]["visibility"] == "after_due_date"
    assert (entries["fit_tests: test_converges_on_hidden_problems"]["max_score"],
            entries["fit_tests: test_converges_on_hidden_problems"]["visibility"]) == (2, "after_published")
    manual = entries["solve_explained (to be graded by hand, 2 points)"]
    assert "score" not in manual and manual["extra_data"] == {"pending": True, "points": 2.0}
    assert "LU solve" in manual["output"]  # the answer, for whoever grades it
    partial = grader.grade(folder / "bo" / "example.ipynb", source_dir=solutions)
    assert {q.grade_id: q.partial for q in partial.questions} == {"normalize_tests": False, "solve_tests": True, "fit_tests": True}
    checked = _cli("check", folder / "ada" / "example.ipynb", "--source", exercises)
    assert "4 / 8 points from the visible checks" in checked.stdout and "solve_explained" in checked.stdout


def test_run_all_on_an_untouched_exercise_reaches_every_question(warmup, tmp_path):
    """Review: the first failing self-check raised, so Run All stopped there. Now every grade cell
    reports and the notebook runs to the end (nbclient stops at the first cell that raises)."""
    from nbclient import NotebookClient

    nb = nbformat.read(warmup[1] / "warmup.ipynb", as_version=4)
    NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}).execute()
    reports = ["".join(o.get("text", "") for o in c.outputs) for c in nb.cells if fmt.is_autograded(c)]
    assert len(reports) == 2 and all("checks failed" in r and "Hidden checks also run" in r for r in reports), reports


def test_grading_leaves_out_only_the_released_demonstrations():
    """The exercise's own "See it work" cells (after its last grade cell: locked ones, and plain ones
    the submission kept unchanged after its last grade cell) grade nothing and are not run; a cell the
    student changed or added there runs, as does everything before the last question."""
    demo = "plot(f())  # See it work"
    source = nbformat.v4.new_notebook(cells=[
        _cell("import numpy as np", "setup", locked=True),
        nbformat.v4.new_code_cell(demo),  # a plain cell before the last question: runs
        _cell("def f():\n    ### BEGIN SOLUTION\n    return 1\n    ### END SOLUTION", "f_answer", solution=True),
        _cell("def test_f(student): ...", "f_tests", grade=True, locked=True, points=1),
        _cell("show(f())", "see_it_work", locked=True),
        nbformat.v4.new_code_cell(demo),
    ])
    submission = nbformat.v4.new_notebook(cells=[
        _cell("import numpy as np", "setup", locked=True),
        nbformat.v4.new_code_cell(demo),
        _cell("def f():\n    return 1", "f_answer", solution=True),
        _cell("def test_f(student): ...", "f_tests", grade=True, locked=True, points=1),
        _cell("show(f())", "see_it_work", locked=True),
        nbformat.v4.new_code_cell(demo + "\n"),  # unchanged (but for white space)
        nbformat.v4.new_code_cell(demo + "  # mine now"),  # changed: the student's
        nbformat.v4.new_code_cell("def f():\n    return 2"),  # added after the last question: counts
    ])
    cells, _ = grader.program(submission, source)
    kept = grader._without_released_demonstrations(submission, cells, source, {"f_tests"})
    assert [i for i, _, _ in kept] == [0, 1, 2, 6, 7]
    assert [i for i, _, _ in cells] == [0, 1, 2, 4, 5, 6, 7]  # (what program() alone runs)
