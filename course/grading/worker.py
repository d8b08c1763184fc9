"""One submission graded in its own process: pytest runs the instructor's checks.

``python -I -B -m course.grading.worker REQUEST.json FD PLAN`` is started by
:func:`course.grading.grader.grade` (or forked, in a class: :mod:`course.grading.forkserver`). It
makes itself non-dumpable and a child subreaper, takes a sandbox uid when it runs as root, reads
and deletes the request, and starts the submission's kernel (which boots meanwhile). It writes the
grade cells as pytest modules and imports them (pytest's collection), then deletes them, all
*before* the submission runs. The session fixture ``student``
executes the submission in the kernel; each check's outcome is written as a JSON line on file
descriptor FD, which the kernel does not inherit. A kernel that never starts is reported as a
``failure`` event: the grader then says "could not grade", never gives a score. The parent process
enforces the whole-notebook time limit and keeps every line written before it had to stop this one.
"""

from __future__ import annotations

import json
import linecache
import os
import resource
import shutil
import signal
import stat
import sys
import tempfile
import time
from pathlib import Path

from . import isolation as iso
from .launcher import MAX_FILE_BYTES, KernelProcess, KernelSeed, matplotlib_cache

# Imported only once the kernel is launched (jupyter_client, zmq, numpy; see main): course.grading.kernel

#: the worker's own address-space cap: what a submission returns cannot make it grow past this.
WORKER_MEMORY = 3 * 2**30
SCRATCH_BYTES = 1 << 30
SANDBOX_PROCESSES = 256
PRELOAD = ["numpy", "matplotlib.pyplot"]  # what the exercises import: preloaded when a cell names the library
# (and the modules the exercise's locked cells import: the request's "preload", from the grader)


class Sandbox:
    """The per-submission resources: a sandbox uid (root), a grader-only folder, the scratch folder."""

    def __init__(self, plan: iso.Plan) -> None:
        self.plan = plan
        self.uid = self.gid = None
        if self.plan.own_user:
            self.uid, self.gid, self._lock = iso.acquire_uid(self.plan)
        self.base = Path(tempfile.mkdtemp(prefix="course-grade-"))  # 0700, the grader's
        self.scratch = self.base / "scratch"
        self.scratch.mkdir()
        self.in_memory = self.plan.root and self.plan.namespaces and self._scratch_in_memory()
        for sub in ("tmp", "shm"):
            (self.scratch / sub).mkdir(exist_ok=True)
        for path in (self.scratch, self.scratch / "tmp", self.scratch / "shm", *self._font_cache()):
            if self.uid is not None:
                os.chown(path, self.uid, self.gid)
            path.chmod(0o700 if path.is_dir() else 0o600)
        (self.base / "stage").mkdir()
        self.setup: dict = {}

    def configure(self, request: dict) -> dict:
        """The kernel's set-up for this request (:mod:`course.grading.sandbox`)."""
        self.setup = {
            "plan": self.plan.to_json(), "uid": self.uid, "gid": self.gid, "scratch": str(self.scratch),
            "stage": str(self.base / "stage"), "needed": iso.needed_paths(),
            "hide": sorted(set(request.get("hide", [])) | {str(self.base)}),
            "memory": int(request["memory"]), "file_size": MAX_FILE_BYTES, "nproc": SANDBOX_PROCESSES,
            "preload": [m for m in PRELOAD if any(m.split(".")[0] in str(code) for _, _, code in request.get("cells", []))]
            + [m for m in request.get("preload", []) if isinstance(m, str) and m not in PRELOAD][:20],
        }
        return self.setup

    def _font_cache(self) -> list[Path]:
        """matplotlib's font list, copied from the grader's own matplotlib cache into the kernel's
        (MPLCONFIGDIR, in the scratch folder): without it every kernel scans the system's fonts
        again (0.3-0.5 s). Only when no kernel can have written that cache (a user of its own, or a
        read-only view of the file system), and only regular files of the grader's that no one
        else may write; a fresh copy for each submission. The paths made, for their owner."""
        if not (self.plan.own_user or self.plan.namespaces):
            return []
        folder = matplotlib_cache()
        try:
            info = folder.lstat()
            if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.geteuid() or info.st_mode & 0o022:
                return []
            found = sorted(folder.glob("fontlist-v*.json"))
        except OSError:
            return []
        made: list[Path] = []
        for path in found[-4:]:
            try:
                fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC)
            except OSError:
                continue
            with os.fdopen(fd, "rb") as handle:
                info = os.fstat(handle.fileno())
                if not stat.S_ISREG(info.st_mode) or info.st_uid != os.geteuid() or info.st_mode & 0o022 or info.st_size > 4 * 2**20:
                    continue
                data = handle.read()
            if not made:
                made.append(self.scratch / "tmp" / ".matplotlib")
                made[0].mkdir()
            (made[0] / path.name).write_bytes(data)
            made.append(made[0] / path.name)
        return made

    def _scratch_in_memory(self) -> bool:
        """A size-capped tmpfs as scratch, in this process's own mount namespace: it vanishes with
        this process, whatever the submission wrote."""
        try:
            iso.unshare(iso.CLONE_NEWNS)
            iso.mount(None, "/", None, iso.MS_REC | iso.MS_PRIVATE)
            iso.mount("tmpfs", str(self.scratch), "tmpfs", iso.MS_NOSUID | iso.MS_NODEV, f"size={SCRATCH_BYTES},mode=700")
        except iso.IsolationError:
            return False  # a folder on disk, removed afterwards
        return True

    def close(self) -> None:
        """Nothing of the submission survives: its processes, its files."""
        _kill_descendants()
        if self.uid is not None:
            iso.kill_user(self.uid, self.gid)
            if not self.plan.namespaces:
                iso.sweep_files(self.uid)
        if self.in_memory:  # (the folder under it, on disk, is removed with the rest)
            try:
                iso.umount(str(self.scratch))
            except iso.IsolationError:
                pass
        shutil.rmtree(self.base, ignore_errors=True)


class GradingPlugin:
    """The pytest plugin: the ``student`` fixture (the submission, run in ``session``), collection
    of the checks, and one event per check. Made by :func:`plugin` once pytest is imported."""

    def __init__(self, request: dict, modules: dict[str, str], emit, session, folder: Path) -> None:
        self.request, self.modules, self.emit, self.session, self.folder = request, modules, emit, session, folder
        self.remote = None  # the RemoteStudent, once the submission ran
        self.failed = False

    def student(self):
        from .kernel import RemoteStudent, Submission

        r = self.request
        deadline = time.monotonic() + r["timeout"]
        self.session.start(launched=self.session.process is not None)
        submission = Submission(self.session, r["cells"], r["cell_timeout"], deadline)
        for run in submission.run():
            if run.status != "ok":
                self.emit(event="cell", index=run.index, grade_id=run.grade_id, status=run.status,
                          reason=run.reason, seconds=run.seconds, line=run.line)
        self.remote = RemoteStudent(submission, r["cell_timeout"])
        try:
            yield self.remote
        finally:
            self.session.kill()

    def pytest_collection_modifyitems(self, items) -> None:
        tests: dict[str, list[str]] = {}
        for item in items:
            tests.setdefault(self.modules[Path(item.module.__file__).stem], []).append(item.name)
        self.emit(event="collected", tests=tests)

    def pytest_collection_finish(self, session) -> None:
        """The checks are imported: keep their lines for the reasons, and delete their files before
        any submission code runs.

        The lines are kept as linecache keeps code that has no file (mtime None): ``traceback``
        calls ``linecache.checkcache``, which drops the entry of a file that no longer exists, and
        a failed plain ``assert`` would then be reported as "check failed" without its line."""
        for path in self.folder.glob("*.py"):
            lines = path.read_text().splitlines(keepends=True)
            linecache.cache[str(path)] = (sum(map(len, lines)), None, lines, str(path))
        shutil.rmtree(self.folder, ignore_errors=True)

    def pytest_collectreport(self, report) -> None:
        if report.failed:
            module = Path(str(report.fspath)).stem
            self.emit(event="collect-error", grade_id=self.modules.get(module, module), reason=str(report.longrepr)[-800:])

    def pytest_runtest_call(self, item) -> None:
        """Runs after the fixture is set up: this check's per-call time limit."""
        if self.remote is not None:
            self.remote._call_timeout = self._timeout(item)

    def _timeout(self, item) -> float:
        grade_id = self.modules[Path(item.module.__file__).stem]
        return float(self.request["timeouts"].get(grade_id, {}).get(item.name) or self.request["cell_timeout"])

    def makereport(self, item, call):
        from .kernel import KernelStartError
        from .student import failure_reason

        outcome = yield
        report = outcome.get_result()
        if call.excinfo is not None and call.excinfo.errisinstance(KernelStartError):
            if not self.failed:
                self.failed = True
                self.emit(event="failure", reason=str(call.excinfo.value))
            item.session.shouldstop = "could not grade"
            return
        if report.when == "call" or (report.when == "setup" and report.failed):
            grade_id = self.modules[Path(item.module.__file__).stem]
            reason = failure_reason(call.excinfo.value, self.remote) if call.excinfo is not None else ""
            self.emit(event="test", grade_id=grade_id, test=item.name, passed=report.passed, reason=reason)
            if self.remote is not None:
                self.remote._last = None


def plugin(*args):
    """A :class:`GradingPlugin` with pytest's decorations (pytest is imported only now: the kernel
    was launched first, and boots meanwhile)."""
    import pytest

    class Plugin(GradingPlugin):
        student = pytest.fixture(scope="session", name="student")(GradingPlugin.student)
        pytest_runtest_makereport = pytest.hookimpl(hookwrapper=True)(GradingPlugin.makereport)

    return Plugin(*args)


def _kill_descendants() -> None:
    """SIGKILL every process below this one (read from /proc), then reap them."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc") if os.path.isdir("/proc") else []:
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as handle:
                    ppid = int(handle.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            children.setdefault(ppid, []).append(int(entry))
    todo, found = [os.getpid()], []
    while todo:
        for child in children.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    for pid in found:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    while True:
        try:
            if os.waitpid(-1, os.WNOHANG)[0] == 0:
                break
        except ChildProcessError:
            break


def main(argv: list[str], seed: bool = False) -> int:
    """``argv``: the request file, the events' descriptor, the sandbox plan (JSON). With ``seed``
    (a fork of the warm process, :mod:`course.grading.forkserver`), the kernel is a fork of this
    process made before the request is read (:class:`KernelSeed`); otherwise a fresh interpreter."""
    iso.not_dumpable()
    iso.subreaper()
    # soft limit only: the kernel launched from here sets its own (higher) cap
    resource.setrlimit(resource.RLIMIT_AS, (WORKER_MEMORY, resource.getrlimit(resource.RLIMIT_AS)[1]))
    request_file, events = Path(argv[1]), int(argv[2])
    sandbox = Sandbox(iso.Plan.from_json(json.loads(argv[3])))
    launched = kernel_seed = None
    try:
        kernel_seed = KernelSeed() if seed else None  # before the request (the checks) is read
        request = json.loads(request_file.read_text())
        request_file.unlink()  # the hidden checks are in it: gone before the submission runs
        channel = os.fdopen(events, "w", buffering=1)

        def emit(**event) -> None:
            channel.write(json.dumps(event) + "\n")
            channel.flush()

        setup = sandbox.configure(request)
        try:  # first: the kernel boots while this process imports its libraries and collects the checks
            launched = KernelProcess(setup, sandbox.base / "connection-1.json", sandbox.base / "kernel-1.log", kernel_seed)
            emit(event="kernel", pid=launched.pid)
        except Exception:  # noqa: BLE001 - tried again, and reported, when the fixture starts it
            if launched is not None:
                launched.kill()
            launched = None
        return _grade(request, emit, sandbox, launched)
    finally:
        if kernel_seed is not None:
            kernel_seed.close()
        if launched is not None:
            launched.kill()
        sandbox.close()


def _grade(request: dict, emit, sandbox: Sandbox, launched: KernelProcess | None) -> int:
    """pytest runs the checks; the ``student`` fixture runs the submission in its kernel."""
    from .kernel import KernelSession, KernelStartError

    session = KernelSession(sandbox.setup, str(sandbox.base), on_start=lambda pid: emit(event="kernel", pid=pid),
                            launched=launched)
    try:
        folder = sandbox.base / "checks"
        folder.mkdir()
        (folder / "pytest.ini").write_text("[pytest]\n")
        modules = {}
        for number, (grade_id, source) in enumerate(request["tests"]):
            module = f"test_{number:02d}_{grade_id.replace('-', '_')}"
            (folder / f"{module}.py").write_text(source + "\n")
            modules[module] = grade_id
        args = [str(folder), "-q", "-c", str(folder / "pytest.ini"), "--rootdir", str(folder), "-p", "no:cacheprovider",
                "-W", "ignore", "--import-mode=importlib", "--continue-on-collection-errors", "--assert=plain"]
        os.environ["PYTEST_DISABLE_PLUGIN_AUTOLOAD"] = "1"  # only pytest's own plugins: nothing installed can join
        import pytest

        checks = plugin(request, modules, emit, session, folder)
        code = pytest.main(args, plugins=[checks])
        if not checks.failed:  # the grade is complete: the grader need not wait for the clean-up
            emit(event="done", pytest_exit=int(code))
        return 3 if checks.failed else 0
    except KernelStartError as exc:
        emit(event="failure", reason=str(exc))
        return 3
    finally:
        session.kill()

if __name__ == "__main__":
    sys.exit(main(sys.argv))
