"""The instructor's and the student's commands answer bad input with one line (never a traceback),
check every output path before grading, never lose or overwrite a notebook, and never turn a crash
into a grade."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest

from course.grading import format as fmt
from course.grading import grader, isolation, kernel, release

ROOT = Path(__file__).resolve().parents[2]


def _cli(*args, env=None, timeout=600):
    import os

    return subprocess.run([sys.executable, "-m", "course", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=None if env is None else {**os.environ, **env})


def _one_line(done) -> str:
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    return lines[0]


@pytest.mark.parametrize("option, value, words", [
    ("--memory", "0", "at least 0.25 GiB"), ("--memory", "-1", "at least 0.25 GiB"), ("--memory", "nan", "at least 0.25 GiB"),
    ("--timeout", "nan", "positive, finite"), ("--timeout", "-5", "positive, finite"), ("--timeout", "inf", "positive, finite"),
    ("--cell-timeout", "0", "positive, finite"), ("--cell-timeout", "nan", "positive, finite"),
    ("--jobs", "-1", "at least 1"), ("--jobs", "0", "at least 1"), ("--jobs", "two", "whole number"),
])
def test_numeric_limits_are_validated(warmup, option, value, words):
    done = _cli("grade", warmup[1] / "warmup.ipynb", "--source", warmup[0], option, value)
    assert done.returncode == 2 and words in _one_line(done)


@pytest.mark.parametrize("make, words", [
    (lambda d: d / "missing" / "results.json", "does not exist"),
    (lambda d: d, "a folder"),
    (lambda d: d / "notes.ipynb", "would write over a notebook"),
])
@pytest.mark.parametrize("option", ["--json", "--gradebook"])
def test_output_paths_are_checked_before_grading(warmup, tmp_path, make, words, option):
    started = time.monotonic()
    done = _cli("grade", warmup[1] / "warmup.ipynb", warmup[0] / "warmup.ipynb", "--source", warmup[0], option, make(tmp_path))
    assert done.returncode == 2 and words in _one_line(done)
    assert "points" not in done.stdout and time.monotonic() - started < 30  # nothing was graded


def test_bad_input_is_one_line(warmup, tmp_path):
    for args, words in [
        (("grade", tmp_path / "missing.ipynb", "--source", warmup[0]), "no such file"),
        (("grade", warmup[1] / "warmup.ipynb", "--source", tmp_path / "nowhere"), "no such folder of exercise sources"),
        (("release", "--solutions", tmp_path / "nowhere", "--exercises", tmp_path / "out"), "no such folder"),
        (("autograder", "99_nothing", "--out", tmp_path / "a.zip", "--solutions", warmup[0]), "no such exercise source"),
        (("autograder", "warmup", "--out", tmp_path / "a.tar", "--solutions", warmup[0]), "takes a .zip"),
        (("grade",), "the following arguments are required"),
    ]:
        done = _cli(*args)
        assert done.returncode == 2 and words in _one_line(done), (args, done.stderr)


def test_release_deletes_nothing_with_a_mistyped_solutions_folder(warmup, tmp_path):
    out = tmp_path / "exercises"
    release.release(warmup[0], out)
    done = _cli("release", "--solutions", tmp_path / "solutoins", "--exercises", out)
    assert done.returncode == 2 and "no such folder" in _one_line(done)
    assert (out / "warmup.ipynb").exists() and "wrote" not in done.stdout


def test_release_refuses_a_solution_that_no_longer_earns_full_marks(warmup, tmp_path):
    solutions = tmp_path / "solutions"
    shutil.copytree(warmup[0], solutions)
    nb = nbformat.read(solutions / "warmup.ipynb", as_version=4)
    for cell in nb.cells:
        if fmt.grade_id(cell) == "centroid_answer":
            cell.source = cell.source.replace("mean(axis=0)", "mean(axis=1)")  # the solution broke
    nbformat.write(nb, solutions / "warmup.ipynb")
    done = _cli("release", "--solutions", solutions, "--exercises", tmp_path / "exercises")
    assert done.returncode == 2 and "earns 3 / 5" in done.stderr and "not released" in done.stderr
    assert not (tmp_path / "exercises").exists()
    done = _cli("release", "--solutions", solutions, "--exercises", tmp_path / "exercises", "--no-verify")
    assert done.returncode == 0 and "wrote" in done.stdout


def test_release_says_removed(warmup, tmp_path):
    out = tmp_path / "exercises"
    release.release(warmup[0], out)
    orphan = nbformat.read(out / "warmup.ipynb", as_version=4)
    orphan.metadata["course"]["exercise"] = "old"
    nbformat.write(orphan, out / "old.ipynb")
    done = _cli("release", "--solutions", warmup[0], "--exercises", out, "--no-verify")
    assert done.returncode == 0 and f"removed {out / 'old.ipynb'}" in done.stdout


def test_a_submission_folder_with_json_is_one_result(warmup, tmp_path, valid_results):
    """Gradescope's call: the folder /autograder/submission holds one notebook, whatever its name."""
    folder = tmp_path / "submission"
    folder.mkdir()
    shutil.copy(warmup[0] / "warmup.ipynb", folder / "my answers.ipynb")
    (folder / "notes.txt").write_text("the student's other files")
    out = tmp_path / "results.json"
    done = _cli("grade", folder, "--exercise", "warmup", "--source", warmup[0], "--json", out)
    assert done.returncode == 0, done.stderr
    results = json.loads(out.read_text())
    assert valid_results(results) and results["score"] == 5


def test_a_kernel_that_never_starts_is_could_not_grade(warmup, tmp_path, valid_results):
    """Review: once, under load, a kernel failed to start and the submission got 0/5 with exit 0."""
    out, book = tmp_path / "results.json", tmp_path / "grades.csv"
    slow = {"COURSE_KERNEL_STARTUP_TIMEOUT": "0.001"}
    done = _cli("grade", warmup[0] / "warmup.ipynb", "--source", warmup[0], "--json", out, env=slow)
    assert done.returncode == 3 and "could not grade" in done.stdout and "3 attempts" in done.stdout
    results = json.loads(out.read_text())
    assert "score" not in results and results["extra_data"]["could_not_grade"] is True
    assert not valid_results(results)  # not a result: Gradescope cannot record it as a grade
    done = _cli("grade", warmup[0] / "warmup.ipynb", warmup[1] / "warmup.ipynb", "--source", warmup[0],
                "--gradebook", book, env=slow)
    assert done.returncode == 3
    rows = list(csv.DictReader(open(book)))
    assert [r["status"] for r in rows] == ["could not grade"] * 2 and all(r["total"] == "" for r in rows)


def test_kernel_starts_are_retried(tmp_path):
    setup = {"scratch": str(tmp_path / "nowhere"), "plan": isolation.Plan(root=False).to_json()}
    session = kernel.KernelSession(setup, str(tmp_path), startup_timeout=5)
    with pytest.raises(kernel.KernelStartError, match="3 attempts"):
        session.start()
    assert session.starts == kernel.START_ATTEMPTS == 3


def test_the_self_check_says_hidden_checks_also_run(warmup):
    solutions, exercises = warmup
    done = _cli("check", solutions / "warmup.ipynb", "--source", exercises)
    assert done.returncode == 0 and "5 / 5 points from the visible checks" in done.stdout
    assert "Hidden checks also run when your work is graded" in done.stdout
    assert "sandbox" not in done.stderr  # a student's self-check does not lecture on deployment


def test_no_bytecode_is_written_by_the_grader_or_the_kernel(tmp_path):
    """Review: the worker and the kernel ran `python -I`, which ignores PYTHONDONTWRITEBYTECODE,
    so grading wrote __pycache__ into the installed package. Both now run with -B."""
    from course import authoring

    (tmp_path / "src").mkdir()
    (tmp_path / "flags.py").write_text(
        "# %% [solution] id=flag_answer\nimport sys\nflag = sys.flags.dont_write_bytecode\n"
        "# %% [grade] id=flag_tests points=1\nimport sys\n\n"
        "def test_kernel_writes_no_bytecode(student):\n    assert student.value('flag') == 1\n\n"
        "def test_worker_writes_no_bytecode(student):\n    assert sys.flags.dont_write_bytecode == 1\n")
    authoring.write(tmp_path / "flags.py", tmp_path / "src" / "flags.ipynb")
    report = grader.grade(tmp_path / "src" / "flags.ipynb", source_dir=tmp_path / "src")
    assert report.score == 1, report.text()
