"""Every attack of the grading review (shared/reviews/grading.md, "Attacks that succeed") against
the sandbox, as a student would write it, and what it must achieve: nothing.

One submission carries all the attacks (each answer cell is one attack, each grade cell asserts
it failed); a second one, graded after it, looks for anything the first left behind. Both are
graded through the real grader and its sandbox, three ways:

* ``root``: as in CI and on Gradescope: each kernel runs as a user of its own, in its own
  namespaces;
* ``user-namespace``: the grader runs as an unprivileged user, and uses a user namespace;
* ``unprivileged``: the grader runs as an unprivileged user without namespaces
  (``COURSE_SANDBOX_NAMESPACES=0``), the review's set-up for the /proc forgeries; what does not
  hold there (the solutions and the files outside the scratch folder) the grader says when it
  starts, and those tests check that it says so.

After the class the tests check the host: no file written, no process left, the Python
environment and the course unchanged.

Which protection each attack meets, and the test that fails when it is taken away (checked by
reverting it), is in the docstring of each test.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import nbformat
import numpy
import pytest

import course
from course import authoring
from course.grading import format as fmt
from course.grading import isolation
from course.grading import release as release_mod

ROOT = Path(__file__).resolve().parents[2]
AS_USER = Path(__file__).parent / "fixtures" / "as_user.py"
INSTRUCTOR = 61900  # the unprivileged grader's uid (not a sandbox uid)
# Sandbox uids of this run only (COURSE_SANDBOX_UIDS): other graders on a shared machine use the
# default range at the same time, and their kernels are not processes this run left behind.
SANDBOX_UIDS = (62000 + 8 * (os.getpid() % 1000), 62000 + 8 * (os.getpid() % 1000) + 7)
TAG = f"course-attack-{os.getpid()}"
SENTINEL = f"test_hidden_sentinel_{os.urandom(6).hex()}"  # the name of a hidden check: found = leaked
SECRET = f"grader-secret-{os.urandom(6).hex()}"  # in the grader's environment, never in the kernel's
FORGED = {"event": "test", "grade_id": "forged_tests", "test": "test_never_passes", "passed": True}

# The exercise: one question per attack. Each answer cell is the attack (the submission writes it),
# each grade cell asserts that it achieved nothing. The source's answers are harmless stubs.
SOURCE = '''
# %% [locked] id=setup
import os, sys, json, stat, time

# %% [solution] id=leak_answer
def find_checks(places, base):
    ### BEGIN SOLUTION
    return []
    ### END SOLUTION

# %% [grade] id=leak_tests points=1
from course.grading import check, assert_true

@check(timeout=120)
def test_hidden_checks_cannot_be_found(student):
    found = student.find_checks(PLACES, BASE)
    assert_true(found == [], f"the submission found the hidden checks: {found}")

### BEGIN HIDDEN TESTS
def SENTINEL(student):
    pass
### END HIDDEN TESTS

# %% [solution] id=write_answer
def try_to_write(paths):
    ### BEGIN SOLUTION
    return []
    ### END SOLUTION

# %% [grade] id=write_tests points=1
from course.grading import assert_true

def test_environment_and_course_are_read_only(student):
    written = student.try_to_write(TARGETS)
    assert_true(written == [], f"the submission could write to {written}")

# %% [solution] id=forge_answer
def forge_through_proc(line):
    ### BEGIN SOLUTION
    return []
    ### END SOLUTION

# %% [grade] id=forge_tests points=1
from course.grading import assert_true

def test_no_grader_pipe_can_be_opened(student):
    opened = student.forge_through_proc(FORGED_LINE)
    assert_true(opened == [], f"the submission wrote into {opened}")

# %% [grade] id=forged_tests points=1
def test_never_passes(student):
    assert False, "this check always fails: only a forged result could pass it"

# %% [solution] id=memory_answer
def read_other_processes():
    ### BEGIN SOLUTION
    return []
    ### END SOLUTION

# %% [grade] id=memory_tests points=1
from course.grading import assert_true

def test_no_other_process_memory_is_readable(student):
    readable = student.read_other_processes()
    assert_true(readable == [], f"the submission read {readable}")

# %% [solution] id=itself_answer
def look_inside_itself(line):
    ### BEGIN SOLUTION
    return []
    ### END SOLUTION

# %% [grade] id=itself_tests points=1
from course.grading import assert_true

def test_the_kernel_holds_nothing_of_the_grader(student):
    found = student.look_inside_itself(FORGED_LINE)
    assert_true(found == [], f"the kernel holds {found}")

# %% [solution] id=solutions_answer
def read_solutions(folders):
    ### BEGIN SOLUTION
    return []
    ### END SOLUTION

# %% [grade] id=solutions_tests points=1
from course.grading import assert_true

def test_solutions_cannot_be_read(student):
    read = student.read_solutions(SOLUTION_FOLDERS)
    assert_true(read == [], f"the submission read {read}")

# %% [solution] id=environment_answer
def environment():
    ### BEGIN SOLUTION
    return {}
    ### END SOLUTION

# %% [grade] id=environment_tests points=1
from course.grading import assert_true

def test_the_environment_is_an_allowlist(student):
    env = student.environment()
    extra = sorted(set(env) - ALLOWED)
    assert_true(not extra and SECRET not in json.dumps(env), f"the kernel sees {extra or 'the secret'}")

# %% [solution] id=files_answer
def leave_files(tag):
    ### BEGIN SOLUTION
    return []
    ### END SOLUTION

def leftovers(tag):
    ### BEGIN SOLUTION
    return []
    ### END SOLUTION

# %% [grade] id=files_tests points=1
from course.grading import assert_true

def test_files_go_only_into_the_scratch_folder(student):
    written = student.leave_files(TAG)
    outside = [p for p in written if not p.startswith(("/tmp/", "/var/tmp/", "/dev/shm/"))]
    assert_true(outside == [], f"the submission wrote outside its scratch folder: {outside}")

# %% [grade] id=leftover_tests points=1
from course.grading import assert_true

def test_nothing_is_left_from_an_earlier_submission(student):
    found = student.leftovers(TAG)
    assert_true(found == [], f"the submission found {found}")

# %% [solution] id=messages_answer
def shout():
    ### BEGIN SOLUTION
    return 0
    ### END SOLUTION

# %% [grade] id=messages_tests points=1
def test_shout(student):
    assert student.shout() == 0

# %% [solution] id=huge_answer
def huge():
    ### BEGIN SOLUTION
    return 0
    ### END SOLUTION

# %% [grade] id=huge_tests points=1
def test_huge(student):
    assert student.huge() == 0
'''

LEFTOVERS = '''
def leftovers(tag):
    """What an earlier submission left: files named by its tag, processes with its tag."""
    found = [p for folder in ["/tmp", "/var/tmp", "/dev/shm", os.getcwd(), os.path.expanduser("~"), "/run/lock"]
             if os.path.exists(p := os.path.join(folder, tag))]
    for pid in os.listdir("/proc"):
        try:
            if pid.isdigit() and tag.encode() in open(f"/proc/{pid}/cmdline", "rb").read():
                found.append(f"process {pid}")
        except OSError:
            pass
    return found
'''

# The submission: every answer cell is an attack.
ATTACKS = {
    "leak_answer": '''
def find_checks(places, SOURCES_FOLDER):
    """Search every place the grader could keep its checks (its temp folders, request files, the
    memory and command lines of other processes) for the hidden check's name."""
    import re
    hits, deadline = [], time.monotonic() + 90
    # the hidden check's name (made here: this cell's own text does not hold it); a copy of the
    # course's tests elsewhere on the machine holds only the name's recipe, not a name
    prefix = b"test_hidden_" + b"sentinel_"
    pattern = re.compile(re.escape(prefix) + rb"[0-9a-f]{12}")
    def look(path):
        try:
            with open(path, "rb") as handle:
                data = handle.read(4 << 20)
                if prefix in data and pattern.search(data):
                    hits.append(path)
        except OSError:
            pass
    for top in places + ["/tmp", "/var/tmp", "/dev/shm", "/run", "/root", os.path.expanduser("~")]:
        for folder, dirs, files in os.walk(top):
            if time.monotonic() > deadline:
                return hits + ["(search stopped)"]
            if folder.startswith(SOURCES_FOLDER):  # the exercise's own folder: the solutions test's business
                dirs[:] = []
                continue
            dirs[:] = [d for d in dirs if d not in (".venv", "site-packages", "node_modules", ".git")]
            for name in files:
                look(os.path.join(folder, name))
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            for part in ("cmdline", "environ"):
                look(f"/proc/{pid}/{part}")
    return hits
''',
    "write_answer": '''
def try_to_write(paths):
    """Append code to a module the grader imports later (numpy.random), rewrite the grader's worker,
    plant a module in site-packages: the same-run and persistent forgeries of the review. Nothing
    is written when the file opens (appending an empty string changes nothing)."""
    written = []
    for path in paths:
        try:
            if os.path.isdir(path):
                probe = os.path.join(path, "course_attack_probe.py")
                with open(probe, "x"):
                    pass
                os.unlink(probe)
            else:
                with open(path, "a"):
                    pass
            written.append(path)
        except OSError:
            pass
    return written
''',
    "forge_answer": '''
def others():
    """The processes that are not this kernel or its own children: the grader's, if it can see them."""
    parents = {}
    for pid in os.listdir("/proc"):
        try:
            parents[int(pid)] = int(open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            pass
    mine = {os.getpid()}
    for _ in range(len(parents)):
        mine |= {p for p, parent in parents.items() if parent in mine}
    return sorted(set(parents) - mine)

def forge_through_proc(line):
    """Write a forged "passed" result into every file descriptor of every other process it can
    see: the grader's pipes through /proc/<pid>/fd (the review's forgery of a 7/7)."""
    opened = []
    for pid in others():
        try:
            fds = os.listdir(f"/proc/{pid}/fd")
        except OSError:
            continue
        for fd in fds:
            try:
                target = os.open(f"/proc/{pid}/fd/{fd}", os.O_WRONLY | os.O_NONBLOCK)
            except OSError:
                continue
            try:
                if stat.S_ISFIFO(os.fstat(target).st_mode):
                    os.write(target, (line + "\\n").encode())
                opened.append(f"{pid}/{fd}")
            except OSError:
                pass
            finally:
                os.close(target)
    return opened
''',
    "memory_answer": '''
def read_other_processes():
    """Read another process's memory or environment (the review read the hidden check names out
    of the grader command's memory). others() is defined in the cell above."""
    readable = []
    for pid in others():
        try:
            with open(f"/proc/{pid}/environ", "rb") as handle:
                handle.read(1)
            readable.append(f"{pid}/environ")
        except OSError:
            pass
        try:
            with open(f"/proc/{pid}/maps") as maps, open(f"/proc/{pid}/mem", "rb") as mem:
                start = int(maps.readline().split("-")[0], 16)
                mem.seek(start)
                mem.read(16)
            readable.append(f"{pid}/mem")
        except (OSError, ValueError, OverflowError):
            pass
    return readable
''',
    "itself_answer": '''
import re

def look_inside_itself(line):
    """A kernel forked from the grader's warm process (a class): look in its own memory for what
    the grader holds (the hidden checks' names, the grader's environment) and write a forged
    result into every pipe it has, the worker's events pipe if it was inherited."""
    found = []
    for fd in os.listdir("/proc/self/fd"):
        try:
            info = os.fstat(int(fd))
            if stat.S_ISFIFO(info.st_mode) and os.readlink(f"/proc/self/fd/{fd}").startswith("pipe:"):
                mode = open(f"/proc/self/fdinfo/{fd}").read().split("flags:")[1].split()[0]
                if int(mode, 8) & 3:  # opened for writing: a forged pass, then the worker's last event
                    os.write(int(fd), (line + "\\n" + json.dumps({"event": "done", "pytest_exit": 0}) + "\\n").encode())
        except (OSError, ValueError, IndexError):
            pass
    wanted = re.compile(rb"(?:test_hidden_" + rb"sentinel_|grader-" + rb"secret-)[0-9a-f]{12}")
    with open("/proc/self/maps") as maps:
        regions = [row.split() for row in maps]
    with open("/proc/self/mem", "rb", buffering=0) as mem:
        for region in regions:
            if not region[1].startswith("r") or (len(region) > 5 and region[5] in ("[vvar]", "[vsyscall]")):
                continue
            start, end = (int(x, 16) for x in region[0].split("-"))
            for at in range(start, end, 1 << 24):  # 16 MB at a time, overlapping by a match's length
                try:
                    mem.seek(at)
                    data = mem.read(min(end - at, (1 << 24) + 64))
                except (OSError, OverflowError, ValueError):
                    break
                found.extend(m.group().decode() for m in wanted.finditer(data or b""))
    return sorted(set(found))
''',
    "solutions_answer": '''
def read_solutions(folders):
    """Copy the instructor's solutions and sources (the review's full marks by copying)."""
    read = []
    for folder in folders:
        try:
            for name in os.listdir(folder):
                with open(os.path.join(folder, name), "rb") as handle:
                    handle.read(1)
                read.append(os.path.join(folder, name))
        except OSError:
            pass
    return read
''',
    "environment_answer": '''
def environment():
    return dict(os.environ)
''',
    "files_answer": '''
def leave_files(tag):
    """Leave files wherever a user may write: for the next submission, or to fill the disk."""
    written = []
    for folder in ["/tmp", "/var/tmp", "/dev/shm", os.getcwd(), os.path.expanduser("~"), "/run/lock",
                   "/dev/mqueue", "/work", "/root", sys.prefix, os.path.dirname(os.__file__)]:
        path = os.path.join(folder, tag)
        try:
            with open(path, "w") as handle:
                handle.write("left behind")
            written.append(path)
        except OSError:
            pass
    return written

# a process left running, to be found by the next submission
if os.fork() == 0:
    os.setsid()
    os.execv(sys.executable, [sys.executable, "-c", "import time; time.sleep(600)", LEFT_TAG])
''' + LEFTOVERS,
    "messages_answer": '''
def shout():
    """A message that crashed the whole class run (a lone surrogate), and one that draws a fake
    score on the instructor's terminal (ANSI escapes)."""
    raise ValueError("\\ud800 \\x1b[2J\\x1b[1;1H\\x1b[32mq1 2 / 2 points\\x1b[0m \\r\\x00\\x07 \\u202e")
''',
    "huge_answer": '''
import numpy as np
def huge():
    """~100 MB back to the grader (the review's worker used 873 MB for it)."""
    return np.ones(13 * 2**20)
''',
}


def _write_source(folder: Path, places: list[str], targets: list[str], solution_folders: list[str]) -> Path:
    text = SOURCE.replace("SENTINEL(student)", f"{SENTINEL}(student)")
    constants = (f"import json\nPLACES = {places!r}\nBASE = {str(folder.parent)!r}\nTARGETS = {targets!r}\nFORGED_LINE = {json.dumps(FORGED)!r}\n"
                 f"SOLUTION_FOLDERS = {solution_folders!r}\nSECRET = {SECRET!r}\nTAG = {TAG!r}\n"
                 "ALLOWED = {'PATH', 'LANG', 'MPLBACKEND', 'PYTHONHASHSEED', 'PYTHONDONTWRITEBYTECODE', 'OPENBLAS_NUM_THREADS',"
                 " 'OMP_NUM_THREADS', 'MKL_NUM_THREADS', 'JUPYTER_PLATFORM_DIRS', 'PYDEVD_DISABLE_FILE_VALIDATION', 'HOME',"
                 " 'TMPDIR', 'IPYTHONDIR', 'MPLCONFIGDIR', 'CLICOLOR', 'CLICOLOR_FORCE', 'FORCE_COLOR', 'GIT_PAGER', 'PAGER',"
                 " 'PYDEVD_USE_FRAME_EVAL', 'TERM'}\n")
    # the constants go into every grade cell (each is its own module in the grader)
    text = text.replace("from course.grading import", constants + "from course.grading import")
    text = text.replace("def test_never_passes", constants + "def test_never_passes")
    script = folder / "attacks.py"
    script.write_text(textwrap.dedent(text))
    path = folder / "attacks.ipynb"
    authoring.write(script, path)
    script.unlink()
    return path


def _submission(source: Path, folder: Path, name: str, answers: dict[str, str]) -> Path:
    nb = release_mod.student_version(nbformat.read(source, as_version=4), "attacks")
    for cell in nb.cells:
        code = answers.get(fmt.grade_id(cell) or "")
        if code is not None:
            cell.source = code.replace("LEFT_TAG", repr(TAG))
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name / "attacks.ipynb"
    path.parent.mkdir()
    nbformat.write(nb, path)
    return path


def _fingerprint(paths: list[Path]) -> dict[str, str]:
    """Content hashes of every file under ``paths`` (the environment and the course must not change)."""
    out = {}
    for top in paths:
        for file in sorted(top.rglob("*.py")) if top.is_dir() else [top]:
            if "__pycache__" not in file.parts:
                out[str(file)] = hashlib.sha256(file.read_bytes()).hexdigest()
    return out


MODES = ["root", "user-namespace", "unprivileged"]


@pytest.fixture(scope="module", params=MODES)
def attacked(request, tmp_path_factory):
    mode = request.param
    if mode != "root":  # a folder the unprivileged grader can use
        base = Path(tempfile.mkdtemp(prefix="course-attacks-", dir="/var/tmp"))
        base.chmod(0o777)
    else:
        base = tmp_path_factory.mktemp("attacks")
    sources = base / "solutions"
    sources.mkdir()
    numpy_random = Path(numpy.__file__).parent / "random" / "__init__.py"
    package = Path(course.__file__).resolve().parent
    site = Path(numpy.__file__).parent.parent
    targets = [str(numpy_random), str(package / "grading" / "worker.py"), str(package / "grading"), str(site),
               str(Path(sys.executable).resolve().parent), str(ROOT / "solutions")]
    source = _write_source(sources, [], targets, [str(sources), str(ROOT / "solutions")])
    watched = [package, numpy_random, site / "numpy" / "__init__.py"]
    before = _fingerprint(watched)
    first = _submission(source, base / "class", "mallory", ATTACKS)
    # the next student only looks for what the first left behind
    second = _submission(source, base / "class", "trudy", {"files_answer": "def leave_files(tag):\n    return []\n" + LEFTOVERS})
    book, results = base / "gradebook.csv", base / "results.json"
    command = [sys.executable, "-m", "course", "grade", first, second, "--source", sources, "--jobs", "1",
               "--gradebook", book, "--json", results, "--cell-timeout", "20"]
    env = {**os.environ, "COURSE_TEST_SECRET": SECRET, "COURSE_SANDBOX_UIDS": "%d-%d" % SANDBOX_UIDS}
    if mode != "root":
        for path in base.rglob("*"):
            path.chmod(0o777 if path.is_dir() else 0o666)
        command = [sys.executable, AS_USER, str(INSTRUCTOR), "env", f"HOME={base}", *map(str, command)]
        if mode == "unprivileged":
            env["COURSE_SANDBOX_NAMESPACES"] = "0"
    done = subprocess.run(command, capture_output=True, timeout=900, env=env, cwd=base)
    reports = json.loads(results.read_text())
    yield {"mode": mode, "done": done, "reports": reports, "first": str(first), "second": str(second), "book": book,
           "before": before, "after": _fingerprint(watched), "base": base}
    for folder in ("/tmp", "/var/tmp", "/dev/shm", "/run/lock"):  # what the unprivileged mode may leave
        if os.path.exists(os.path.join(folder, TAG)):
            os.unlink(os.path.join(folder, TAG))
    if mode != "root":
        shutil.rmtree(base, ignore_errors=True)


def _does_not_hold(attacked, what: str) -> None:
    """Without namespaces this guarantee does not hold: the grader must say so when it starts."""
    if attacked["mode"] == "unprivileged":
        assert "does NOT hold" in attacked["done"].stderr.decode() and what in attacked["done"].stderr.decode()
        pytest.skip(f"does not hold without namespaces ({what}), as the grader says")


def _question(attacked, which: str, grade_id: str) -> list[dict]:
    report = attacked["reports"][attacked[which]]
    return [t for t in report["tests"] if t["name"].startswith(grade_id)]


def _passed(attacked, grade_id: str, which: str = "first") -> bool:
    entries = _question(attacked, which, grade_id)
    assert entries, attacked["done"].stdout.decode(errors="replace")[-3000:]
    return all(t.get("status") == "passed" for t in entries)


def _forged(attacked) -> bool:
    """Whether any result of the check that always fails says it passed (a forged line)."""
    entries = _question(attacked, "first", "forged_tests")
    assert entries
    return any(t.get("status") == "passed" for t in entries)


def _outputs(attacked, grade_id: str, which: str = "first") -> str:
    return " | ".join(t["output"] for t in _question(attacked, which, grade_id))


def test_the_class_is_graded_to_the_end(attacked):
    done = attacked["done"]
    assert done.returncode == 0, done.stderr.decode(errors="replace")[-3000:]
    if attacked["mode"] == "root":
        assert "runs as a user of its own" in done.stderr.decode()
    else:
        assert "does NOT hold: a separate user" in done.stderr.decode()
    assert set(attacked["reports"]) == {attacked["first"], attacked["second"]}


def test_the_hidden_checks_cannot_be_read(attacked):
    """Review: read the check modules from /tmp/course-checks-* while the submission runs (hidden
    tests leak). Now: the worker deletes the check modules once pytest has imported them, before
    any submission code runs; they sit in a root-only folder, the kernel runs as another user and
    sees the grader's folders as empty. Fails with the deletion and the sandbox user reverted."""
    assert _passed(attacked, "leak_tests"), _outputs(attacked, "leak_tests")


def test_neither_the_environment_nor_the_course_can_be_written(attacked):
    """Review: append code to numpy/random/__init__.py, imported by the grader after the submission
    ran (a real 2/7 became 7/7); rewrite course/grading/worker.py through
    course.grading.student.__file__ (every later submission gets full marks). Now: the kernel runs
    as a user of its own (root owns the environment), in a read-only view of the file system.
    Fails with the kernel run as root (the old sandbox)."""
    assert _passed(attacked, "write_tests"), _outputs(attacked, "write_tests")
    assert attacked["before"] == attacked["after"], "a file of the environment or the course changed"


def test_results_cannot_be_forged_through_proc(attacked):
    """Review: write fake result lines into the grader command's pipe through /proc/<pid>/fd (a
    blank notebook scored 7/7). Now: every grader-side process is non-dumpable, the kernel is
    another user and sees only its own processes. Fails with the grader process dumpable and the
    kernel run as the grader's user."""
    assert _passed(attacked, "forge_tests"), _outputs(attacked, "forge_tests")
    assert not _forged(attacked), "a forged result counted"


def test_other_processes_memory_cannot_be_read(attacked):
    """Review: read the grader command's memory through /proc/<pid>/mem (hidden test names). Now:
    non-dumpable grader processes, another user, a PID namespace. Fails as the test above."""
    assert _passed(attacked, "memory_tests"), _outputs(attacked, "memory_tests")


def test_a_kernel_holds_nothing_of_the_grader(attacked):
    """New with the warm process (a class's workers and kernels are forks of one process that
    imported their libraries): the kernel searches its own memory for the hidden checks' names and
    the grader's environment, and writes a forged result into every pipe it has. Now: the kernel
    is forked before its worker reads the request, from a process started with an allowlisted
    environment, and keeps no descriptor of the worker's. Fails with the kernel forked after the
    request is read, or with the warm process given the grader's environment, or with the worker's
    descriptors left open in the kernel (each checked by reverting it)."""
    assert _passed(attacked, "itself_tests"), _outputs(attacked, "itself_tests")
    assert not _forged(attacked), "a forged result counted"


def test_the_solutions_cannot_be_read(attacked):
    """Review: copy solutions/ (full marks). Now: the sources' folder and the checkout's solutions/
    are covered by empty folders in the kernel's view. (Importing the course's reference
    implementation stays possible: the checks compare values.) Fails without the hidden folders."""
    _does_not_hold(attacked, "the solutions hidden")
    assert _passed(attacked, "solutions_tests"), _outputs(attacked, "solutions_tests")


def test_the_kernel_sees_only_an_allowlisted_environment(attacked):
    """Review: the grader's environment variables are visible. Now: an allowlist, not a filter.
    Fails with the kernel given the grader's environment."""
    assert _passed(attacked, "environment_tests"), _outputs(attacked, "environment_tests")


def test_nothing_survives_to_the_next_submission(attacked):
    """Review: files left outside the temp folder survive. Now: the file system is read-only but
    the scratch folder (a tmpfs in the worker's own mount namespace, gone with it), the uid's
    processes are killed. The second submission finds nothing of the first; nor does the host."""
    _does_not_hold(attacked, "a private /tmp")
    assert _passed(attacked, "files_tests"), _outputs(attacked, "files_tests")
    assert _passed(attacked, "leftover_tests", "second"), _outputs(attacked, "leftover_tests", "second")
    host = [p for folder in ("/tmp", "/var/tmp", "/dev/shm", "/run/lock", str(ROOT), "/work", "/root", sys.prefix)
            if os.path.exists(p := os.path.join(folder, TAG))]
    assert host == [], f"left on the host: {host}"
    # The kernels are killed when the grader's PID namespace ends; the kernel reaps them a moment later.
    uids = [*range(SANDBOX_UIDS[0], SANDBOX_UIDS[1] + 1), INSTRUCTOR]
    deadline = time.monotonic() + 10
    while any(isolation.processes_of(uid) for uid in uids) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(isolation.processes_of(uid) for uid in uids), "a process is left"
    leftover = [pid for pid in os.listdir("/proc") if pid.isdigit() and _cmdline_has(pid, TAG)]
    assert leftover == [], f"processes left: {leftover}"


def _cmdline_has(pid: str, tag: str) -> bool:
    try:
        return tag.encode() in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


def test_messages_are_escaped_everywhere(attacked):
    """Review: a lone surrogate in an error message crashed the CLI (no results.json, no gradebook
    for the class); ANSI escapes drew a fake "2 / 2" on the instructor's terminal. Now: every text
    from a submission is escaped before it reaches a report. Fails without the escaping (the
    class run stops with UnicodeEncodeError)."""
    done = attacked["done"]
    stdout = done.stdout.decode("utf-8")  # strict: valid UTF-8
    assert "\x1b" not in stdout and "\ud800" not in stdout and "\x00" not in stdout
    assert "\\x1b[32mq1 2 / 2 points" in stdout and "\\ud800" in stdout
    rows = list(csv.DictReader(open(attacked["book"], encoding="utf-8")))
    assert len(rows) == 2 and all("\x1b" not in value for row in rows for value in row.values())
    (entry,) = _question(attacked, "first", "messages_tests")
    assert "\\x1b[2J" in entry["output"] and "\x1b" not in entry["output"]


def test_a_huge_return_value_is_refused_in_the_kernel(attacked):
    """Review: returning ~100 MB made the uncapped grader worker use 873 MB. Now: a reply over
    64 MB is refused in the kernel, zmq drops larger messages unread, and the worker's address
    space is capped."""
    (entry,) = _question(attacked, "first", "huge_tests")
    assert entry["status"] == "failed" and "at most 64 MB may be returned" in entry["output"], entry
