"""The warm process a class is graded from (course.grading.forkserver): the same grades as fresh
interpreters, workers forked for every submission, their exit statuses, nothing left behind, and
a fresh interpreter when the warm process is gone. What a forked kernel may not hold (the checks,
the grader's environment, the worker's descriptors) is tested as an attack, in test_attacks.py
(``test_a_kernel_holds_nothing_of_the_grader``)."""

from __future__ import annotations

import glob
import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

from course.grading import forkserver, grader, isolation


def _report(report: grader.GradeReport) -> list:
    return [(q.grade_id, q.points, [(c.name, c.passed, c.reason) for c in q.checks]) for q in report.questions]


@pytest.fixture(scope="module")
def pair(warmup, tmp_path_factory):
    """A solution and an untouched exercise, each in a student's folder."""
    base = tmp_path_factory.mktemp("forked-class")
    paths = []
    for student, folder in (("ada", warmup[0]), ("bob", warmup[1])):
        (base / student).mkdir()
        paths.append(Path(shutil.copy(folder / "warmup.ipynb", base / student / "warmup.ipynb")))
    return paths


def test_a_class_is_graded_by_forks_with_the_grades_of_fresh_interpreters(warmup, pair, monkeypatch):
    spawned = []
    spawn = forkserver.ForkServer.spawn

    def counting(self, *args, **kwargs):
        process = spawn(self, *args, **kwargs)
        spawned.append(process.pid)
        return process

    monkeypatch.setattr(forkserver.ForkServer, "spawn", counting)
    forked = grader.grade_many(pair, jobs=2, source_dir=warmup[0])
    assert len(spawned) == 2 and len(set(spawned)) == 2  # a worker forked for each submission
    fresh = [grader.grade(path, source_dir=warmup[0]) for path in pair]  # one submission: fresh interpreters
    assert [r.score for r in forked] == [r.score for r in fresh] == [forked[0].max_score, 0.0]
    assert [_report(r) for r in forked] == [_report(r) for r in fresh]
    assert [r.notes for r in forked] == [r.notes for r in fresh]


def _request(folder: Path, warmup, path: Path) -> Path:
    """The request the grader writes for ``path`` (as :func:`grader.grade` does)."""
    captured = {}

    def keep(request, limit, notes, server=None):
        captured.update(request)
        return [], "not run"

    original = grader._run_worker
    grader._run_worker = keep
    try:
        grader.grade(path, source_dir=warmup[0])
    finally:
        grader._run_worker = original
    request = folder / "request.json"
    request.write_text(json.dumps(captured))
    return request


def test_a_forked_worker_reports_its_exit_status_and_leaves_nothing(warmup, pair, tmp_path):
    before = set(glob.glob(os.path.join(tempfile.gettempdir(), "course-grade-*")))
    plan = json.dumps(isolation.probe().to_json())
    with forkserver.ForkServer() as server:
        read_end, write_end = os.pipe()
        with open(tmp_path / "worker.log", "w+b") as log:
            # a request that is not there: the worker fails, after it forked its kernel's seed
            process = server.spawn([str(tmp_path / "missing.json"), "{events}", plan], write_end, log.fileno())
            os.close(write_end)
            assert process.wait(timeout=60) == 70
            log.seek(0)
            assert b"FileNotFoundError" in log.read()
        os.close(read_end)
        read_end, write_end = os.pipe()
        with open(tmp_path / "worker2.log", "w+b") as log:  # a real request: graded, exit 0
            process = server.spawn([str(_request(tmp_path, warmup, pair[0])), "{events}", plan], write_end, log.fileno())
            os.close(write_end)
            with os.fdopen(read_end) as events:
                lines = [json.loads(line) for line in events]
            assert process.wait(timeout=60) == 0, log.read()
        assert [e["event"] for e in lines][-1] == "done" and not (tmp_path / "request.json").exists()
        assert sum(e["event"] == "test" and e["passed"] for e in lines) == 4
    assert server.process.returncode == 0  # the warm process ended once its workers had
    assert set(glob.glob(os.path.join(tempfile.gettempdir(), "course-grade-*"))) <= before  # scratch removed


def test_without_the_warm_process_a_fresh_interpreter_grades(warmup, pair):
    server = forkserver.ForkServer()
    server.process.kill()
    server.process.wait()
    report = grader.grade(pair[0], source_dir=warmup[0], server=server)
    assert report.graded and report.score == report.max_score
    server.close()


def test_the_warm_process_environment_is_an_allowlist(monkeypatch):
    monkeypatch.setenv("COURSE_TEST_SECRET", "not for kernels")
    monkeypatch.setenv("PATH", "/usr/bin:/bin")
    env = forkserver.server_environment()
    assert "COURSE_TEST_SECRET" not in env and env["PATH"] == "/usr/bin:/bin"
    assert set(env) <= set(forkserver.KEPT) | {"OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                                               "MPLBACKEND", "PYDEVD_DISABLE_FILE_VALIDATION", "JUPYTER_PLATFORM_DIRS"}


def test_a_forked_worker_polls_like_popen(tmp_path):
    """``poll`` and ``wait(0)`` of a running worker say it runs (not that it ended)."""
    plan = json.dumps(isolation.probe().to_json())
    with forkserver.ForkServer() as server:
        read_end, write_end = os.pipe()
        fifo = tmp_path / "request.json"
        os.mkfifo(fifo)  # the worker blocks reading its request until the test writes it
        with open(tmp_path / "worker.log", "w+b") as log:
            process = server.spawn([str(fifo), "{events}", plan], write_end, log.fileno())
            os.close(write_end)
            assert process.poll() is None
            with pytest.raises(subprocess.TimeoutExpired):
                process.wait(0.0)
            with open(fifo, "w") as handle:
                handle.write("not json")
            assert process.wait(timeout=60) == 70 and process.poll() == 70
        os.close(read_end)
