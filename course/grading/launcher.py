"""Starting a sandboxed kernel's process, with the standard library only.

The worker (:mod:`course.grading.worker`) starts the submission's kernel first, before it imports
anything heavy (jupyter_client, zmq, numpy, pytest): the kernel's start (its own interpreter, the
sandbox's set-up, numpy, matplotlib, ipykernel) is the longest step of grading a submission, so it
begins as early as it can, and the worker's own imports and the collection of the checks happen
while it boots. :class:`KernelProcess` is what jupyter_client's ``KernelManager`` did for us: a
connection file (Unix sockets in the kernel's scratch folder) and a fresh key, the launcher ``python -I -B -m
course.grading.sandbox`` in a session of its own (its process group is the kernel's), polling,
interrupting and killing it. :class:`course.grading.kernel.KernelSession` connects a client to it.
"""

from __future__ import annotations

import json
import os
import secrets
import signal
import subprocess
import sys
import time
from pathlib import Path

MAX_FILE_BYTES = 1 << 30  # the largest file a submission may write
CHANNELS = ("shell", "iopub", "stdin", "control", "hb")
MAX_SOCKET_PREFIX = 100  # a Unix socket's path holds at most 107 bytes; the channels add "-1" ... "-5"


def matplotlib_cache() -> Path:
    """The folder of this process's matplotlib font list (MPLCONFIGDIR, else the XDG cache's)."""
    config = os.environ.get("MPLCONFIGDIR")
    return Path(config) if config else Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "matplotlib"


def kernel_environment(setup: dict) -> dict:
    """The kernel's whole environment: nothing of the grader's (an allowlist, not a filter)."""
    return {
        "PATH": f"{Path(sys.executable).parent}:/usr/local/bin:/usr/bin:/bin",
        "LANG": "C.UTF-8",
        "MPLBACKEND": "agg",
        "PYTHONHASHSEED": "0",
        "PYTHONDONTWRITEBYTECODE": "1",
        "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
        "JUPYTER_PLATFORM_DIRS": "1",
        "PYDEVD_DISABLE_FILE_VALIDATION": "1",
        "COURSE_SANDBOX": json.dumps(setup),
    }


def kernel_argv(connection_file: str) -> list[str]:
    return [sys.executable, "-I", "-B", "-m", "course.grading.sandbox", *kernel_options(connection_file)]


def kernel_options(connection_file: str) -> list[str]:
    """The launcher's arguments: ipykernel's, with its connection file."""
    return ["-f", connection_file, "--HistoryManager.enabled=False", "--IPKernelApp.trio_loop=False",
            # plain tracebacks: the grader reads only the line of a cell's error, and IPython's
            # default (stack_data, pygments) costs 0.3 s for the first error and 50 ms each after
            # (a released exercise's stubs raise in every answer cell)
            "--InteractiveShell.xmode=Plain", "--InteractiveShell.colors=nocolor"]


def write_connection_file(path: Path, ipc: Path) -> dict:
    """A connection file (0600, the grader's, a new file) with a fresh HMAC key, whose five channels
    are Unix sockets ``IPC-1`` ... ``IPC-5`` (``ipc``: a path prefix in the kernel's own scratch
    folder). No other submission's kernel can reach them: the folder is 0700 and its own user's, in
    its own mount namespace. Over TCP on the loopback interface, which every kernel shares, any
    process could subscribe to a kernel's IOPub (zmq's PUB socket has no authentication; the key
    signs messages, it does not hide them) and read what the grader sends it: the hidden checks'
    arguments."""
    info = {f"{name}_port": number for number, name in enumerate(CHANNELS, 1)}
    info.update(ip=str(ipc), transport="ipc", key=secrets.token_hex(32), signature_scheme="hmac-sha256",
                kernel_name="course-sandbox")
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
    with os.fdopen(fd, "w") as handle:
        json.dump(info, handle)
    return info


class KernelProcess:
    """The kernel's launcher process (its pid is the kernel's process group): a fresh interpreter,
    or the worker's :class:`KernelSeed` when it has one."""

    def __init__(self, setup: dict, connection_file: Path, log: Path, seed: "KernelSeed | None" = None) -> None:
        self.connection_file = Path(connection_file)
        # The channels' sockets: a fresh name in the kernel's home (the scratch folder's tmp, its cwd;
        # the kernel binds the same name relative to it, whatever its mount namespace calls the folder).
        home, name = Path(setup["scratch"]) / "tmp", f"kernel-{secrets.token_hex(4)}"
        self._home = None
        if len(os.fsencode(str(home / name))) > MAX_SOCKET_PREFIX:  # a long temp folder: through a descriptor
            self._home = os.open(home, os.O_PATH | os.O_DIRECTORY | os.O_CLOEXEC)
            home = Path(f"/proc/self/fd/{self._home}")
        self.connection = write_connection_file(self.connection_file, home / name)
        self.started = time.monotonic()  # (how long it may take to start counts from here)
        if seed is not None:
            self.process = seed.start(setup, kernel_options(str(self.connection_file)), log)
            return
        with open(log, "wb") as handle:
            self.process = subprocess.Popen(
                kernel_argv(str(self.connection_file)), cwd=os.path.join(setup["scratch"], "tmp"),
                env=kernel_environment(setup), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=handle,
                close_fds=True, start_new_session=True)

    @property
    def pid(self) -> int:
        return self.process.pid

    def alive(self) -> bool:
        return self.process.returncode is None and self.process.poll() is None

    def interrupt(self) -> None:
        """SIGINT to the kernel's process group (the sandbox's launcher and reaper ignore it)."""
        if self.alive():
            try:
                os.killpg(self.pid, signal.SIGINT)
            except (ProcessLookupError, PermissionError):
                pass

    def kill(self) -> None:
        """SIGKILL to the process group, reaped; the connection file removed."""
        try:
            os.killpg(self.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            self.process.kill()
        except OSError:
            pass
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass
        try:
            self.connection_file.unlink()
        except OSError:
            pass
        if self._home is not None:
            os.close(self._home)
            self._home = None


class KernelSeed:
    """A fork of the worker, made before the worker reads its request, that becomes the submission's
    kernel once :meth:`start` tells it its set-up.

    In a class, every worker is itself a fork of one warm process that imported numpy, matplotlib,
    ipykernel, pytest and the exercises' modules once (:mod:`course.grading.forkserver`): its seed
    runs the sandbox's set-up (:func:`course.grading.sandbox.prepare`) and ipykernel without
    starting an interpreter or importing them again. What the seed holds is what that process and
    the worker held before the request was read: the plan and the submission's own folders, no
    check, no other submission, none of the grader's environment (the warm process was started
    with an allowlisted one, :func:`course.grading.forkserver.server_environment`). It keeps no
    descriptor of the worker's but its pipe, and takes the kernel's environment before anything runs.
    Popen's interface (``pid``, ``returncode``, ``poll``, ``wait``, ``kill``) for :class:`KernelProcess`."""

    def __init__(self) -> None:
        sys.stdout.flush()
        sys.stderr.flush()
        read_end, write_end = os.pipe()
        pid = os.fork()
        if pid == 0:  # pragma: no cover - the seed (its kernel's behaviour is tested)
            try:
                os.close(write_end)
                close_descriptors(keep={0, 1, 2, read_end})
                os.setsid()
                _grow(read_end)
            except BaseException:  # noqa: BLE001 - into the worker's log
                import traceback

                traceback.print_exc()
            finally:
                os._exit(70)
        os.close(read_end)
        self.pid, self.returncode, self._pipe = pid, None, write_end

    def start(self, setup: dict, options: list[str], log: Path) -> "KernelSeed":
        """Hand the seed its set-up: it becomes the kernel (:func:`course.grading.sandbox.prepare`)."""
        message = json.dumps({"setup": setup, "options": options, "log": str(log)}).encode()
        try:
            with os.fdopen(self._pipe, "wb") as pipe:
                pipe.write(message)
        finally:
            self._pipe = None
        return self

    def close(self) -> None:
        """An unused seed ends (it reads the end of its pipe)."""
        if self._pipe is not None:
            os.close(self._pipe)
            self._pipe = None

    def poll(self) -> int | None:
        if self.returncode is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:
                self.returncode = -1
            else:
                if pid == self.pid:
                    self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() > deadline:
                raise subprocess.TimeoutExpired(f"kernel {self.pid}", timeout)
            time.sleep(0.005)
        return self.returncode

    def kill(self) -> None:
        if self.poll() is None:
            os.kill(self.pid, signal.SIGKILL)


def close_descriptors(keep: set[int]) -> None:
    """Close every file descriptor of this process but ``keep`` (after a fork)."""
    for entry in os.listdir("/proc/self/fd"):
        if int(entry) not in keep:
            try:
                os.close(int(entry))
            except OSError:
                pass  # (the listing's own descriptor, closed already)


def _grow(pipe: int) -> None:  # pragma: no cover - runs in the seed
    """The seed: wait for the set-up, then become the kernel (as the launcher does, from step 1)."""
    with os.fdopen(pipe, "rb") as handle:
        message = handle.read()
    if not message:
        os._exit(0)  # the worker ended without a submission to run
    order = json.loads(message)
    setup = order["setup"]
    log = os.open(order["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
    devnull = os.open(os.devnull, os.O_RDWR)
    os.dup2(devnull, 0)
    os.dup2(devnull, 1)
    os.dup2(log, 2)
    os.close(log)
    os.close(devnull)
    environment = kernel_environment(setup)
    del environment["COURSE_SANDBOX"]
    os.environ.clear()
    os.environ.update(environment)
    for number in (signal.SIGINT, signal.SIGTERM, signal.SIGCHLD):  # (SIGPIPE stays ignored, as Python has it)
        signal.signal(number, signal.default_int_handler if number == signal.SIGINT else signal.SIG_DFL)
    os.chdir(os.path.join(setup["scratch"], "tmp"))
    from . import sandbox

    sandbox.start(setup, order["options"])
    os._exit(0)
