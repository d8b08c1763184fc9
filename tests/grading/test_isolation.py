"""The sandbox's pieces: what the grader says holds, the sandbox user's clean-up, the view of the
file system a kernel gets (read-only but its scratch folder, hidden folders, its own /proc)."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import pytest

from course.grading import isolation

root_only = pytest.mark.skipif(os.geteuid() != 0, reason="the sandbox user needs root")


@pytest.mark.parametrize("plan, holds, lacks", [
    (isolation.Plan(root=True, namespaces=True, own_user=True), ["a user of its own", "read-only file system"], []),
    (isolation.Plan(root=False, namespaces=True, userns=True), ["(in a user namespace)"], ["a separate user"]),
    (isolation.Plan(root=False, problems=["no mount/PID namespaces (EPERM)"]), ["an allowlisted environment"],
     ["a separate user", "a private /tmp", "EPERM"]),
])
def test_the_grader_says_what_holds(plan, holds, lacks):
    lines = isolation.describe(plan)
    assert all(words in lines[0] for words in holds)
    if lacks:
        assert lines[1].startswith("sandbox: does NOT hold") and all(words in lines[1] for words in lacks)
        assert "recommended" in lines[2]
    else:
        assert len(lines) == 1


@root_only
def test_as_root_here_every_guarantee_holds():
    """CI runs as root with CAP_SYS_ADMIN: the sandbox this machine allows is the full one."""
    plan = isolation.probe()
    assert plan.root and plan.namespaces and plan.own_user and not plan.userns, plan


@root_only
def test_everything_the_sandbox_user_started_is_killed(tmp_path):
    uid = 61777
    sleeper = subprocess.Popen(["setpriv", f"--reuid={uid}", f"--regid={uid}", "--clear-groups", "setsid", "sleep", "300"])
    deadline = time.monotonic() + 10
    while not isolation.processes_of(uid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert isolation.processes_of(uid)
    isolation.kill_user(uid, uid)
    sleeper.wait(timeout=10)
    assert not isolation.processes_of(uid)


@root_only
def test_files_the_sandbox_user_left_in_shared_folders_are_removed(tmp_path):
    uid = 61778
    mine, theirs = tmp_path / "left.bin", tmp_path / "instructor.txt"
    mine.write_text("x")
    os.chown(mine, uid, uid)
    theirs.write_text("y")
    assert isolation.sweep_files(uid, [str(tmp_path)]) == [str(mine)]
    assert not mine.exists() and theirs.exists()


@root_only
def test_the_workers_folder_is_removed_with_its_in_memory_scratch(tmp_path, monkeypatch):
    """With namespaces the scratch folder is a tmpfs in the worker's own mount namespace; the worker
    unmounts it before it removes its folder, so that nothing is left in the grader's temp folder
    (an empty ``course-grade-*/scratch`` was left behind for every submission)."""
    import tempfile

    from course import authoring
    from course.grading import grader

    plan = isolation.probe()
    if not plan.namespaces:
        pytest.skip("no namespaces here: the scratch is a folder on disk")
    sources, temp = tmp_path / "solutions", tmp_path / "t"
    sources.mkdir()
    temp.mkdir()
    authoring.write(Path(__file__).parent / "fixtures" / "warmup.py", sources / "warmup.ipynb")
    monkeypatch.setenv("TMPDIR", str(temp))  # the worker's folder goes here (it inherits the grader's environment)
    monkeypatch.setattr(tempfile, "tempdir", None)
    report = grader.grade(sources / "warmup.ipynb", source_dir=sources, plan=plan)
    assert report.graded and report.score == report.max_score, report.text()
    deadline = time.monotonic() + 30  # the worker cleans up after it reported the grade
    while list(temp.iterdir()) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not list(temp.iterdir())
