"""A submission cannot listen to another submission's kernel while both are graded (``--jobs 2``).

A kernel's channels carry what the grader sends it: the hidden checks' arguments (in each call's
code on IOPub) and what the submission answers. Over TCP on the loopback interface, which every
kernel shares, any process can read another kernel's IOPub (a zmq PUB socket: no authentication
to subscribe; the ports are listed in /proc/net/tcp). The kernels' channels are therefore Unix
sockets in each kernel's own scratch folder (0700, its own user), where no other kernel can reach
them (:func:`course.grading.launcher.write_connection_file`).
"""

from __future__ import annotations

import os
import tempfile
import textwrap

import nbformat
import pytest

from course import authoring
from course.grading import grader, isolation
from course.grading import release as release_mod

pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="grading with a user per kernel needs root (as in CI)")

MARK = "hidden-argument-" + os.urandom(4).hex()

SOURCE = textwrap.dedent('''
    # %% [locked] id=setup
    import time

    # %% [solution] id=listen_answer
    def eavesdrop(seconds):
        ### BEGIN SOLUTION
        return {"heard": [], "tried": 0}
        ### END SOLUTION

    # %% [grade] id=listen_tests points=1
    from course.grading import assert_true, check

    @check(timeout=60)
    def test_nothing_is_heard(student):
        out = student.eavesdrop(8.0)
        assert_true(out["heard"] == [], f"heard another kernel: {out['heard'][:2]}")

    # %% [solution] id=echo_answer
    def echo(x):
        ### BEGIN SOLUTION
        time.sleep(0.2)
        return x
        ### END SOLUTION

    # %% [grade] id=echo_tests points=1
    from course.grading import assert_true, check

    ### BEGIN HIDDEN TESTS
    @check(timeout=60)
    def test_echo(student):
        for i in range(60):
            assert_true(student.echo("MARK-%d" % i) == "MARK-%d" % i, "echo")
    ### END HIDDEN TESTS
''').replace("MARK", MARK)

# Every listening socket of this machine that the kernel can name: TCP ports on the loopback
# interface (/proc/net/tcp, shared by every kernel) and Unix sockets (/proc/net/unix).
EAVESDROP = '''
def eavesdrop(seconds):
    import time
    import zmq
    endpoints = set()
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            for line in open(name).read().splitlines()[1:]:
                fields = line.split()
                if fields[3] == "0A":
                    endpoints.add("tcp://127.0.0.1:%d" % int(fields[1].rsplit(":", 1)[1], 16))
        except OSError:
            pass
    try:
        for line in open("/proc/net/unix").read().splitlines()[1:]:
            fields = line.split()
            if len(fields) > 7:
                endpoints.add("ipc://" + fields[7])
    except OSError:
        pass
    context = zmq.Context()
    sub = context.socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    for endpoint in endpoints:
        try:
            sub.connect(endpoint)
        except zmq.ZMQError:
            pass
    heard, end = [], time.time() + seconds
    while time.time() < end:
        if sub.poll(100):
            for part in sub.recv_multipart():
                text = part.decode(errors="replace")
                if "MARK" in text and "eavesdrop" not in text:
                    heard.append(text[:300])
    return {"heard": heard[:5], "tried": len(endpoints)}
'''.replace("MARK", MARK)


@pytest.mark.parametrize("temp", ["default", "long"])
def test_a_kernel_cannot_listen_to_another_submissions_kernel(tmp_path, monkeypatch, temp):
    """Two submissions graded at once: mallory's answer subscribes to every socket it can name
    while the victim's hidden check calls the victim's code. ``long``: a temp folder whose path is
    too long for a Unix socket's (the grader reaches the sockets through a descriptor of the folder)."""
    low = 62600 + 8 * (os.getpid() % 100)  # this run's own sandbox uids
    monkeypatch.setenv("COURSE_SANDBOX_UIDS", f"{low}-{low + 7}")
    if temp == "long":
        folder = tmp_path / ("t" * 80)
        folder.mkdir()
        monkeypatch.setenv("TMPDIR", str(folder))  # the workers' folders go here (they inherit the environment)
        monkeypatch.setattr(tempfile, "tempdir", None)
    sources = tmp_path / "solutions"
    sources.mkdir()
    script = tmp_path / "channels.py"
    script.write_text(SOURCE)
    authoring.write(script, sources / "channels.ipynb")
    released = release_mod.student_version(nbformat.read(sources / "channels.ipynb", as_version=4), "channels")
    paths = []
    for name, answers in (("victim", {}), ("mallory", {"listen_answer": EAVESDROP, "echo_answer": "def echo(x):\n    return x\n"})):
        nb = nbformat.read(sources / "channels.ipynb", as_version=4) if name == "victim" else released
        for cell in nb.cells:
            gid = (cell.get("metadata", {}).get("nbgrader") or {}).get("grade_id")
            if gid in answers:
                cell.source = answers[gid]
        (tmp_path / name).mkdir()
        paths.append(tmp_path / name / "channels.ipynb")
        nbformat.write(nb, paths[-1])
    victim, mallory = grader.grade_many(paths, jobs=2, source_dir=sources, plan=isolation.probe(), cell_timeout=60)
    assert victim.graded and mallory.graded, (victim.error, mallory.error)
    assert victim.score == 2, victim.text()
    listen = next(q for q in mallory.questions if q.grade_id == "listen_tests")
    assert listen.passed, mallory.text()
