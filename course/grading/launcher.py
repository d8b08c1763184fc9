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
    return [sys.executable, "-I", "-B", "-m", "course.grading.sandbox", "-f", connection_file,
            "--HistoryManager.enabled=False", "--IPKernelApp.trio_loop=False",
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
    """The kernel's launcher process (its pid is the kernel's process group)."""

    def __init__(self, setup: dict, connection_file: Path, log: Path) -> None:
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
