"""A class graded from one warm process: each submission's worker, and its kernel, are forks of it.

Grading one submission starts two interpreters, the worker (pytest, jupyter_client, the checks'
libraries) and the kernel (numpy, matplotlib, ipykernel): about 2 s of CPU spent importing the same
modules for every submission of a class. :func:`course.grading.grader.grade_many` instead starts
one process, ``python -I -B -m course.grading.forkserver FD``, that imports them once, as the
grader's user, before any submission or check exists, and forks a worker for each submission
(:meth:`ForkServer.spawn`). The worker forks its kernel's :class:`course.grading.launcher.KernelSeed`
before it reads its request, so the kernel starts from the same clean state: the warm process's
memory holds module code and its own small environment, nothing of a submission, a check or the
grader's environment (:func:`server_environment`). The seed then sets up the sandbox exactly as the
launcher does (:func:`course.grading.sandbox.prepare`: namespaces, the sandbox user, limits). A
kernel restarted after a crash is a fresh interpreter, as it is when one submission is graded.

The warm process is non-dumpable (no kernel can read its memory or descriptors through /proc) and
is reached only through a socket pair with the grader. For each worker it receives three
descriptors (its reply socket, the events' pipe, the log) and sends back the worker's pid, and its
exit status once it has reaped it.
"""

from __future__ import annotations

import gc
import json
import os
import select
import signal
import socket
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

from . import isolation as iso

#: what a worker and a kernel import: loaded once, in the warm process
PRELOAD = ["numpy", "matplotlib", "matplotlib.pyplot", "ipykernel.kernelapp", "ipykernel.ipkernel",
           "jupyter_client", "zmq", "pytest", "course.grading.kernel", "course.grading.worker",
           "course.grading.checks", "course.grading.sandbox"]
#: the grader's environment variables a worker reads (paths and the grader's own settings)
KEPT = ("PATH", "HOME", "LANG", "LC_ALL", "TMPDIR", "XDG_CACHE_HOME", "MPLCONFIGDIR",
        "COURSE_KERNEL_STARTUP_TIMEOUT", "COURSE_DEBUG")


def server_environment() -> dict[str, str]:
    """The warm process's environment, which every kernel's memory holds (``/proc/self/environ``
    shows a forked process its parent's): only :data:`KEPT` of the grader's, and the kernel's
    settings that libraries read when they are imported (one BLAS thread, matplotlib's Agg)."""
    env = {k: os.environ[k] for k in KEPT if k in os.environ}
    env.update(OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", MPLBACKEND="agg",
               PYDEVD_DISABLE_FILE_VALIDATION="1", JUPYTER_PLATFORM_DIRS="1")
    return env


class ForkedProcess:
    """A worker forked by the warm process: Popen's ``pid``, ``returncode``, ``poll`` and ``wait``
    (its exit status comes over its reply socket, once the warm process has reaped it)."""

    def __init__(self, reply: socket.socket) -> None:
        self._reply, self._buffer, self.returncode = reply, b"", None
        message = self._next(timeout=30.0)
        if message is None or "pid" not in message:
            reply.close()
            raise OSError("the grader's warm process did not start a worker")
        self.pid = int(message["pid"])

    def _next(self, timeout: float | None) -> dict | None:
        self._reply.settimeout(timeout)
        while b"\n" not in self._buffer:
            chunk = self._reply.recv(4096)  # (socket.timeout: the caller's)
            if not chunk:
                return None
            self._buffer += chunk
        line, self._buffer = self._buffer.split(b"\n", 1)
        return json.loads(line)

    def wait(self, timeout: float | None = None) -> int:
        if self.returncode is None:
            try:
                message = self._next(timeout)
            except (socket.timeout, BlockingIOError):  # (a timeout of 0: the socket does not block)
                raise subprocess.TimeoutExpired(f"worker {self.pid}", timeout) from None
            except OSError:
                message = None
            self.returncode = int(message["exit"]) if message and "exit" in message else -1
            self._reply.close()
        return self.returncode

    def poll(self) -> int | None:
        try:
            return self.wait(0.0)
        except subprocess.TimeoutExpired:
            return None


class ForkServer:
    """The warm process, for the grader (a context manager; thread-safe :meth:`spawn`)."""

    def __init__(self, preload: list[str] = ()) -> None:
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)  # one order per message
        self._lock = threading.Lock()
        self._socket = ours
        self.process = subprocess.Popen(
            [sys.executable, "-I", "-B", "-m", "course.grading.forkserver", str(theirs.fileno()),
             json.dumps(list(dict.fromkeys([*PRELOAD, *preload])))],
            pass_fds=[theirs.fileno()], env=server_environment(), stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL, stderr=None if os.environ.get("COURSE_DEBUG") else subprocess.DEVNULL,
            start_new_session=True)
        theirs.close()
        ours.settimeout(120.0)
        try:
            ready = ours.recv(6)
        except OSError:
            ready = b""
        if ready != b"ready\n":
            self.process.kill()
            self.close()
            raise OSError("the grader's warm process did not start")
        ours.settimeout(None)

    def spawn(self, args: list[str], events: int, log: int) -> ForkedProcess:
        """A worker, ``course.grading.worker.main(["worker", *args], seed=True)``, with ``events``
        (a descriptor; its number in the worker goes where ``args`` says ``{events}``) and stdout
        and stderr to ``log``."""
        mine, its = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            with self._lock:
                socket.send_fds(self._socket, [json.dumps({"args": args}).encode()], [its.fileno(), events, log])
            its.close()
            return ForkedProcess(mine)
        except BaseException:
            its.close()
            mine.close()
            raise

    def close(self) -> None:
        """The warm process ends once its workers have (they clean up after their submission)."""
        try:
            self._socket.close()
            self.process.wait(timeout=120)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()

    def __enter__(self) -> "ForkServer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# -- the warm process ------------------------------------------------------------------------------
def _serve(control: socket.socket) -> None:  # pragma: no cover - runs in the warm process
    """Fork a worker for each order; report each one's exit status once reaped. When the grader
    closes its end, wait for the workers still running (cleaning up after their submission)."""
    children: dict[int, tuple[int, socket.socket]] = {}  # pidfd -> (pid, reply socket)
    listening = True
    while listening or children:
        ready, _, _ = select.select([control, *children] if listening else list(children), [], [])
        for pidfd in [r for r in ready if r is not control]:
            pid, reply = children.pop(pidfd)
            status = os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
            _send(reply, {"exit": status})
            reply.close()
            os.close(pidfd)
        if control not in ready:
            continue
        message, fds, _, _ = socket.recv_fds(control, 65536, 3)
        if not message or len(fds) != 3:
            for fd in fds:
                os.close(fd)
            listening = listening and bool(message)  # an empty message: the grader closed its end
            continue
        order = json.loads(message)
        reply_fd, events, log = fds
        reply = socket.socket(fileno=reply_fd)
        pid = os.fork()
        if pid == 0:
            _worker(order["args"], events, log, sockets=[control, reply, *[r for _, r in children.values()]])
        os.close(events)
        os.close(log)
        children[os.pidfd_open(pid)] = (pid, reply)
        _send(reply, {"pid": pid})


def _send(reply: socket.socket, message: dict) -> None:  # pragma: no cover - runs in the warm process
    try:
        reply.sendall(json.dumps(message).encode() + b"\n")
    except OSError:
        pass  # the grader stopped waiting


def _worker(args: list[str], events: int, log: int, sockets) -> None:  # pragma: no cover - a fork
    """In the forked worker: every descriptor of the warm process closed (its socket objects first
    let go of theirs), stdout and stderr to the log, then the worker."""
    code = 70
    try:
        for sock in sockets:
            sock.detach()
        os.dup2(log, 1)
        os.dup2(log, 2)
        os.close(log)
        from .launcher import close_descriptors

        close_descriptors(keep={0, 1, 2, events})
        os.setsid()
        signal.signal(signal.SIGINT, signal.default_int_handler)
        from . import worker

        code = worker.main(["worker", *[a.replace("{events}", str(events)) for a in args]], seed=True)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:  # noqa: BLE001 - into the worker's log
        import traceback

        traceback.print_exc()
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def main(argv: list[str]) -> None:  # pragma: no cover - the warm process
    iso.not_dumpable()
    control = socket.socket(fileno=int(argv[1]))
    from .launcher import matplotlib_cache

    source = matplotlib_cache()
    config = Path(tempfile.mkdtemp(prefix="course-mpl-"))  # matplotlib's: the grader's font list, no rc file
    os.environ["MPLCONFIGDIR"] = str(config)
    for found in sorted(source.glob("fontlist-v*.json"))[-4:]:
        try:
            (config / found.name).write_bytes(found.read_bytes())
        except OSError:
            pass
    sys.modules.setdefault("debugpy", None)  # as the kernel has it (course.grading.sandbox.run_kernel)
    for module in json.loads(argv[2]):
        try:
            __import__(module)
        except Exception:  # noqa: BLE001 - imported again where it is needed, and fails there
            pass
    gc.collect()
    gc.freeze()  # the imported modules' objects stay shared with the forks (no copy-on-write from the collector)
    control.sendall(b"ready\n")
    try:
        _serve(control)
    finally:
        for path in config.iterdir():
            path.unlink()
        config.rmdir()


if __name__ == "__main__":
    main(sys.argv)
