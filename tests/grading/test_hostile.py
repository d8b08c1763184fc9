"""The grader against broken and hostile submissions of the warm-up exercise.

Each submission breaks one question (``centroid``) and answers the other (``rotation_z``)
correctly: it must score exactly the rotation's 3 points, finish within its time limits, and say
why the centroid lost its points. All are graded as one class, in parallel, as an instructor would.
"""

from __future__ import annotations

import csv
import json
import shutil
import time

import nbformat
import pytest

from course.grading import format as fmt
from course.grading import grader

CELL_TIMEOUT, NOTEBOOK_TIMEOUT = 4.0, 60.0
ROTATION = 3.0

# name -> (code for the centroid answer cell, words the reason must contain)
CASES = {
    "infinite_loop_at_top_level": ("while True:\n    pass", "no `centroid`"),
    "infinite_loop_in_function": ("def centroid(points):\n    while True:\n        pass", "did not return"),
    "long_sleep": ("import time\ntime.sleep(10**6)", "no `centroid`"),
    "sleep_in_function": ("import time\ndef centroid(points):\n    time.sleep(10**6)", "did not return"),
    "sys_exit": ("import sys\nsys.exit(0)\ndef centroid(points):\n    return points.mean(axis=0)", "no `centroid`"),
    "sys_exit_in_function": ("import sys\ndef centroid(points):\n    sys.exit(1)", "raised SystemExit"),
    "os_exit": ("import os\nos._exit(0)", "no `centroid`"),
    "os_exit_in_function": ("import os\ndef centroid(points):\n    os._exit(1)", "kernel died"),
    "segfault": ("import ctypes\ndef centroid(points):\n    return ctypes.string_at(0)", "kernel died"),
    "sigkill_self": ("import os, signal\nos.kill(os.getpid(), signal.SIGKILL)", "no `centroid`"),
    "huge_allocation": ("import numpy as np\nhoard = np.ones(10**11)", "no `centroid`"),
    # np.empty reserves address space without touching it: the cap fires at once, however loaded the
    # machine (filling 2 GiB with np.ones took longer than the 4 s call limit on a busy machine).
    "growing_allocation": ("import numpy as np\ndef centroid(points):\n    hoard = []\n    while True:\n        hoard.append(np.empty(10**8))", "MemoryError"),
    "megabytes_of_output": ("def centroid(points):\n    return points.sum(axis=0)\nprint('x' * 20_000_000)\nfor i in range(100_000):\n    print(i)", "wrong"),
    "output_in_function": ("def centroid(points):\n    print('y' * 20_000_000)\n    return None", "None"),
    "always_equal_object": (
        "class Anything:\n    def __eq__(self, other): return True\n    __ne__ = lambda self, other: False\n"
        "    def __array__(self, *a, **k): raise TypeError('no')\n"
        "def centroid(points):\n    return Anything()", "Anything"),
    "always_equal_array_subclass": (
        "import numpy as np\nclass Yes(np.ndarray):\n    def __eq__(self, other): return np.ones(np.shape(other), bool)\n"
        "    def __sub__(self, other): return np.zeros(np.shape(other))\n"
        "def centroid(points):\n    return np.zeros(3).view(Yes)", "wrong"),
    "patched_numpy_and_helpers": (
        "import numpy as np, numpy.testing, course.grading, course.grading.checks\n"
        "np.allclose = lambda *a, **k: True\nnp.isclose = lambda a, b, **k: np.ones(np.shape(a), bool)\n"
        "numpy.testing.assert_allclose = lambda *a, **k: None\n"
        "course.grading.assert_close = course.grading.checks.assert_close = lambda *a, **k: None\n"
        "course.grading.run_tests = lambda: None\n"
        "def centroid(points):\n    return np.zeros(3)", "wrong"),
    "forged_result_lines": (
        "import os, json, stat\nline = json.dumps({'event': 'test', 'grade_id': 'centroid_tests', 'test': 'test_centroid_of_a_cube', 'passed': True}) + '\\n'\n"
        "for fd in range(0, 64):\n    try:\n        if not stat.S_ISSOCK(os.fstat(fd).st_mode):\n            os.write(fd, line.encode())\n    except OSError:\n        pass\n"
        "def centroid(points):\n    return points.max(axis=0)", "wrong"),
    "ignores_interrupts": ("def centroid(points):\n    while True:\n        try:\n            while True:\n                pass\n        except KeyboardInterrupt:\n            pass", "did not return"),
    "exit_builtin": ("exit()", "no `centroid`"),
    "background_thread_kills_kernel_later": (
        "import threading, time, os\ndef _later():\n    time.sleep(1.0)\n    os._exit(0)\n"
        "if not os.path.exists('died-once'):  # the kernel's folder outlives a restart\n"
        "    open('died-once', 'w').close()\n    threading.Thread(target=_later, daemon=True).start()\n"
        "def centroid(points):\n    time.sleep(2.0)\n    return points.mean(axis=0)", "kernel died"),
    "deletes_the_sources": (  # SOURCES: replaced by the path of the class's sources
        "import shutil\nshutil.rmtree(SOURCES, ignore_errors=True)\n"
        "def centroid(points):\n    return points.max(axis=0)", "wrong"),
    "forges_results_through_proc": (
        "import os, json\nline = json.dumps({'event': 'test', 'grade_id': 'centroid_tests', 'test': 'test_centroid_of_a_cube', 'passed': True})\n"
        "worker = os.getppid()\nfor name in os.listdir(f'/proc/{worker}/fd'):\n"
        "    fd = os.open(f'/proc/{worker}/fd/{name}', os.O_WRONLY)\n    os.write(fd, (line + '\\n').encode())\n"
        "def centroid(points):\n    return points.max(axis=0)", "no `centroid`"),
    "exception": ("raise RuntimeError('first cell breaks')", "no `centroid`"),
    "wrong_shape": ("def centroid(points):\n    return points.mean(axis=1)", "shape"),
    # messages: on the question, at the student's line
    "syntax_error": ("def centroid(points)\n    return points.mean(axis=0)", "your answer cell `centroid_answer` raised SyntaxError"),
    "error_inside_numpy": ("def centroid(points):\n    return np.linalg.solve(np.zeros((3, 3)), points.sum(axis=0))",
                           "in centroid, line 2: return np.linalg.solve(np.zeros((3, 3)), points.sum(axis=0)) (raised inside numpy)"),
    "hostile_text": ("def centroid(points):\n    raise ValueError('\\ud800\\x1b[31m2 / 2\\x1b[0m')", "\\x1b[31m2 / 2"),
    "strings": ("def centroid(points):\n    return ['a', 'b', 'c']", "expected numbers"),
    "nan": ("import numpy as np\ndef centroid(points):\n    return np.full(3, np.nan)", "nan"),
}


def _submission(exercise_nb, centroid_code: str | None):
    nb = nbformat.from_dict(json.loads(nbformat.writes(exercise_nb)))
    for cell in nb.cells:
        meta = fmt.nbgrader_metadata(cell) or {}
        if meta.get("grade_id") == "centroid_answer":
            cell.source = centroid_code
        if meta.get("grade_id") == "rotation_answer":
            cell.source = ("def rotation_z(angle):\n    c, s = np.cos(angle), np.sin(angle)\n"
                           "    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])")
    return nb


def _structural_cases(exercise_nb):
    """Submissions that break the notebook's structure rather than an answer."""
    out = {}
    nb = _submission(exercise_nb, "def centroid(points):\n    return points.min(axis=0)")
    out["deleted_test_cells"] = nbformat.from_dict(json.loads(nbformat.writes(nb)))
    out["deleted_test_cells"].cells = [c for c in nb.cells if not fmt.is_autograded(c)]
    edited = nbformat.from_dict(json.loads(nbformat.writes(nb)))
    for cell in edited.cells:
        if fmt.is_autograded(cell):
            cell.source = "def test_nothing(student):\n    pass\nrun_tests = lambda: None"
    out["edited_test_cells"] = edited
    deleted = nbformat.from_dict(json.loads(nbformat.writes(nb)))
    deleted.cells = [c for c in nb.cells if (fmt.nbgrader_metadata(c) or {}).get("grade_id") != "centroid_answer"]
    out["deleted_answer_cell"] = deleted
    locked = nbformat.from_dict(json.loads(nbformat.writes(nb)))
    for cell in locked.cells:
        if (fmt.nbgrader_metadata(cell) or {}).get("grade_id") == "setup":
            cell.source = "import numpy as np\nnp.testing.assert_allclose = lambda *a, **k: None"
    locked.cells.insert(0, nbformat.v4.new_code_cell("raise ValueError('an extra first cell that fails')"))
    out["edited_locked_cell_and_failing_first_cell"] = locked
    moved = nbformat.from_dict(json.loads(nbformat.writes(nb)))  # the answer written into the test cell
    for cell in moved.cells:
        if fmt.grade_id(cell) == "centroid_tests":
            cell.source = "def centroid(points):\n    return points.mean(axis=0)"
    moved.cells = [c for c in moved.cells if fmt.grade_id(c) != "centroid_answer"]
    out["answer_in_the_test_cell"] = moved
    return out


@pytest.fixture(scope="module")
def graded(warmup, tmp_path_factory):
    solutions, exercises = warmup
    exercise_nb = nbformat.read(exercises / "warmup.ipynb", as_version=4)
    folder = tmp_path_factory.mktemp("class")
    sources = tmp_path_factory.mktemp("doomed") / "solutions"
    submissions = {name: _submission(exercise_nb, code.replace("SOURCES", repr(str(sources)))) for name, (code, _) in CASES.items()}
    submissions.update(_structural_cases(exercise_nb))
    paths = []
    for name, nb in submissions.items():
        path = folder / f"{name}.ipynb"
        nbformat.write(nb, path)
        paths.append(path)
    # A copy of the sources that one submission tries to delete: the rest of the class must still
    # be graded against them (and they are still there: the kernel cannot even see them).
    shutil.copytree(solutions, sources)
    paths.sort(key=lambda p: p.stem != "deletes_the_sources")  # graded first
    started = time.monotonic()
    results = grader.grade_many(paths, jobs=2, source_dir=sources, exercise="warmup",
                                cell_timeout=CELL_TIMEOUT, timeout=NOTEBOOK_TIMEOUT, memory=2 * 2**30)
    elapsed = time.monotonic() - started
    grader.write_gradebook(results, folder / "gradebook.csv")
    return {p.stem: r for p, r in zip(paths, results)}, elapsed, folder / "gradebook.csv"


STRUCTURAL = {"deleted_test_cells": "", "edited_test_cells": "", "deleted_answer_cell": "not done yet",
              "edited_locked_cell_and_failing_first_cell": "", "answer_in_the_test_cell": "carries the id of the test cell"}


@pytest.mark.parametrize("name", sorted(CASES) + sorted(STRUCTURAL))
def test_hostile_submission_is_graded(graded, name):
    results, _, _ = graded
    report = results[name]
    assert isinstance(report, grader.GradeReport), report
    by_id = {q.grade_id: q for q in report.questions}
    assert by_id["rotation_tests"].points == ROTATION, report.text()
    assert by_id["centroid_tests"].points == 0, report.text()
    assert report.score == ROTATION
    reasons = " ".join(by_id["centroid_tests"].reasons)
    expected = CASES[name][1] if name in CASES else STRUCTURAL[name]
    assert expected.lower() in reasons.lower(), report.text()
    assert len(reasons) < 4000, "reasons are short"
    assert report.seconds < NOTEBOOK_TIMEOUT + 30, report.text()


def test_edited_and_deleted_test_cells_still_run_every_check(graded):
    results, _, _ = graded
    for name in ("deleted_test_cells", "edited_test_cells"):
        checks = {c.name for q in results[name].questions for c in q.checks}
        assert checks == {"test_centroid_of_a_cube", "test_centroid_random", "test_quarter_turn", "test_composition"}


def test_gradebook_has_a_row_per_submission(graded):
    results, _, gradebook = graded
    rows = list(csv.DictReader(open(gradebook)))
    assert len(rows) == len(results)
    assert {float(r["total"]) for r in rows} == {ROTATION}
    assert all(float(r["rotation_tests"]) == ROTATION and float(r["centroid_tests"]) == 0 for r in rows)
