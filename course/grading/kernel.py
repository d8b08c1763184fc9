"""A submission executed in a sandboxed kernel, and the :class:`RemoteStudent` checks call into.

The kernel is a separate process started by :mod:`course.grading.sandbox` (own user, namespaces,
limits: :mod:`course.grading.isolation`), with an allowlisted environment. Every cell and every
call has a time limit; on a timeout the kernel is interrupted, and if it does not come back, or if
it died (``os._exit``, a crash), a fresh kernel is started and the cells that had run are
replayed, so one broken answer costs only its own questions. A kernel that does not start is
tried again; if it never starts, :class:`KernelStartError` ends the grading as "could not grade".
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import zmq
from jupyter_client import BlockingKernelClient
from jupyter_client.connect import channel_socket_types

from . import student as student_mod
from .launcher import MAX_FILE_BYTES, KernelProcess, kernel_environment  # noqa: F401 - re-exported
from .student import KernelDied, Student, StudentTimeout

RESULT_MIME = "application/vnd.course.result+json"
MAX_KEPT_OUTPUT = 20_000  # characters of a cell's output kept for its reason
MAX_MESSAGE_BYTES = 96 * 2**20  # larger messages from the kernel are dropped by zmq, unread
START_ATTEMPTS = 3


class KernelStartError(RuntimeError):
    """The kernel did not start, after every attempt: the grader cannot grade (not a score)."""


class _CappedClient(BlockingKernelClient):
    """A kernel client whose sockets refuse messages larger than MAX_MESSAGE_BYTES: a submission
    that publishes a huge message cannot make the grader's process allocate it."""

    def _create_connected_socket(self, channel, identity=None):
        sock = self.context.socket(channel_socket_types[channel])
        sock.linger = 1000
        sock.setsockopt(zmq.MAXMSGSIZE, MAX_MESSAGE_BYTES)
        if identity:
            sock.identity = identity
        sock.connect(self._make_url(channel))
        return sock


@dataclass
class Execution:
    """The outcome of running code in the kernel."""

    status: str  # "ok", "error", "timeout", "died" or "exited"
    ename: str = ""
    evalue: str = ""
    line: int | None = None  # the line of the cell an error points at (IPython's traceback)
    output: str = ""
    results: list = field(default_factory=list)  # our result payloads published during the run
    seconds: float = 0.0

    def reason(self) -> str:
        if self.status == "error":
            return f"{self.ename}: {self.evalue}"[:300]
        if self.status == "timeout":
            return "did not finish within its time limit"
        if self.status == "died":
            return "the kernel died (os._exit, a crash, or the memory limit)"
        if self.status == "exited":
            return "the cell ended the kernel (exit() or quit())"
        return ""


class KernelSession:
    """One sandboxed IPython kernel, restartable. ``setup`` is the launcher's set-up
    (:mod:`course.grading.sandbox`); ``folder`` a grader-only folder for the connection file and
    the launcher's log."""

    def __init__(self, setup: dict, folder: str, startup_timeout: float | None = None, on_start=None,
                 launched: KernelProcess | None = None) -> None:
        if startup_timeout is None:  # a slow machine may need longer: COURSE_KERNEL_STARTUP_TIMEOUT seconds
            startup_timeout = float(os.environ.get("COURSE_KERNEL_STARTUP_TIMEOUT") or 60.0)
        self.setup, self.folder, self.startup_timeout = setup, Path(folder), startup_timeout
        self.on_start = on_start  # called with the kernel's pid after each start
        self.process: KernelProcess | None = launched  # a kernel the worker launched before importing us
        self.kc = None
        self.starts = 1 if launched is not None else 0
        self.log = self.folder / f"kernel-{self.starts}.log"

    # -- life cycle ---------------------------------------------------------------------------
    def launch(self) -> None:
        """Start the kernel's process (it boots while the caller does other work)."""
        self.starts += 1
        self.log = self.folder / f"kernel-{self.starts}.log"
        self.process = KernelProcess(self.setup, self.folder / f"connection-{self.starts}.json", self.log)
        if self.on_start is not None:
            self.on_start(self.pid)

    def connect(self) -> None:
        """Wait until the launched kernel answers, with IOPub connected (as jupyter_client's
        ``wait_for_ready``, reading the channels directly), at most ``startup_timeout`` seconds
        from its launch."""
        self.kc = _CappedClient()
        self.kc.load_connection_info(self.process.connection)
        self.kc.start_channels()
        deadline = self.process.started + self.startup_timeout  # from its launch (the worker's launched early)
        while True:
            if time.monotonic() > deadline:
                raise RuntimeError(f"the kernel did not reply within {self.startup_timeout:g} s")
            self.kc.kernel_info()
            try:
                msg = self.kc.shell_channel.get_msg(timeout=max(0.001, min(1.0, deadline - time.monotonic())))
            except queue.Empty:
                pass
            else:
                if msg.get("msg_type") == "kernel_info_reply":
                    try:
                        self.kc.iopub_channel.get_msg(timeout=0.2)
                    except queue.Empty:
                        pass  # IOPub not yet connected: ask again
                    else:
                        return
            if not self.alive():
                raise RuntimeError("the kernel died before replying to kernel_info")

    def start(self, launched: bool = False) -> None:
        """A ready kernel, trying up to START_ATTEMPTS times; else :class:`KernelStartError`."""
        reasons = []
        for attempt in range(START_ATTEMPTS):
            try:
                if not (launched and attempt == 0 and self.process is not None):
                    self.launch()
                self.connect()
                return
            except Exception as exc:  # noqa: BLE001 - a timeout, a launcher that failed, zmq
                tail = self.log.read_text(errors="replace")[-600:].strip() if self.log.exists() else ""
                reasons.append(f"{type(exc).__name__}: {str(exc)[:200]}" + (f" [{tail}]" if tail else ""))
                if os.environ.get("COURSE_DEBUG"):
                    print(reasons[-1], file=sys.stderr)
                self.kill()
                time.sleep(0.5 * (attempt + 1))
        raise KernelStartError(f"the kernel did not start ({START_ATTEMPTS} attempts): {reasons[-1]}")

    @property
    def pid(self) -> int | None:
        return self.process.pid if self.process is not None else None

    def alive(self) -> bool:
        return self.process is not None and self.process.alive()

    def kill(self) -> None:
        """Kill the kernel and everything it started (its process group)."""
        if self.kc is not None:
            try:
                self.kc.stop_channels()
            except Exception:  # noqa: BLE001
                pass
        if self.process is not None:
            self.process.kill()
        self.process = self.kc = None

    # -- running code -------------------------------------------------------------------------
    def execute(self, code: str, timeout: float) -> Execution:
        """Run ``code``; wait at most ``timeout`` seconds (then interrupt, then kill)."""
        started = time.monotonic()
        if not self.alive():
            return Execution("died", seconds=0.0)
        msg_id = self.kc.execute(code, store_history=False, allow_stdin=False, stop_on_error=False)
        result = self._collect(msg_id, started + timeout)
        if result.status in ("ok", "error") and self._asked_to_exit(msg_id):
            result.status = "exited"  # exit() / quit(): the kernel ends itself just after the cell
            self.kill()
        if result.status == "timeout":
            if self.process is not None:
                self.process.interrupt()
            after = self._collect(msg_id, time.monotonic() + 5.0)
            if after.status in ("timeout", "died"):
                self.kill()
        result.seconds = time.monotonic() - started
        return result

    def _asked_to_exit(self, msg_id: str) -> bool:
        """Whether the cell's execute_reply carries IPython's ``ask_exit`` payload."""
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            try:
                reply = self.kc.shell_channel.get_msg(timeout=0.5)
            except queue.Empty:
                return not self.alive()
            if reply.get("parent_header", {}).get("msg_id") == msg_id:
                payload = reply.get("content", {}).get("payload") or []
                return any(isinstance(p, dict) and p.get("source") == "ask_exit" for p in payload)
        return False

    def _collect(self, msg_id: str, deadline: float) -> Execution:
        out = Execution("ok")
        kept = 0
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                out.status = "timeout"
                return out
            try:
                msg = self.kc.iopub_channel.get_msg(timeout=min(remaining, 0.25))
            except queue.Empty:
                if not self.alive():
                    out.status = "died"
                    return out
                continue
            if msg.get("parent_header", {}).get("msg_id") != msg_id:
                continue
            kind, content = msg["msg_type"], msg["content"]
            if kind == "status" and content.get("execution_state") == "idle":
                return out
            if kind == "stream" and kept < MAX_KEPT_OUTPUT:
                text = content.get("text", "")[: MAX_KEPT_OUTPUT - kept]
                out.output += text
                kept += len(text)
            elif kind == "error":
                out.status = "error"
                out.ename, out.evalue = str(content.get("ename", ""))[:100], str(content.get("evalue", ""))[:500]
                out.line = _cell_line(content.get("traceback"))
            elif kind in ("display_data", "execute_result"):
                payload = content.get("data", {}).get(RESULT_MIME)
                if payload is not None:
                    out.results = [payload]


def _cell_line(traceback) -> int | None:
    """The line of the executed cell that IPython's traceback points at ("Cell In[3], line 7")."""
    import re

    if not isinstance(traceback, list):
        return None
    text = re.sub(r"\x1b\[[0-9;]*m", "", "\n".join(str(t) for t in traceback[-8:]))
    found = re.findall(r"(?:Cell In\[\d+\]|<ipython-input-[^>]*>|\.py), line (\d+)", text)
    return int(found[-1]) if found else None


@dataclass
class CellRun:
    index: int  # the cell's index in the submission (-1: a cell put back from the source)
    grade_id: str | None
    status: str
    reason: str
    seconds: float
    line: int | None = None


Cell = tuple[int, "str | None", str]  # (index in the submission, grade_id, code)


class Submission:
    """The submission's code cells executed in a :class:`KernelSession`, replayable after a crash."""

    def __init__(self, session: KernelSession, cells: list[Cell], cell_timeout: float, deadline: float) -> None:
        self.session, self.cells = session, [tuple(c) for c in cells]
        self.cell_timeout, self.deadline = cell_timeout, deadline
        self.runs: list[CellRun] = []
        self._good: list[Cell] = []  # cells that ran without error, replayed after a crash
        self._broken: dict[str, str] = {}  # functions that hung or killed the kernel: not called again

    def _budget(self, limit: float) -> float:
        return max(0.0, min(limit, self.deadline - time.monotonic()))

    def run(self) -> list[CellRun]:
        """Execute every cell once, in order; a cell that hangs or kills the kernel is skipped.

        A kernel can also die just *after* a cell (``exit()``, a thread calling ``os._exit``): then
        the next cell finds it dead. So a cell whose kernel died is tried once more on a fresh kernel
        (whose replay drops the cell that really killed it) before it is blamed.
        """
        for cell in self.cells:
            index, grade_id, code = cell
            budget = self._budget(self.cell_timeout)
            if budget <= 0:
                self.runs.append(CellRun(index, grade_id, "skipped", "the whole-notebook time limit was reached", 0.0))
                continue
            result = self.session.execute(code, budget)
            if result.status == "died":
                self._recover()
                if self.session.alive() and self._budget(self.cell_timeout) > 0:
                    result = self.session.execute(code, self._budget(self.cell_timeout))
            if result.status == "ok":
                self._good.append(cell)
            elif result.status in ("timeout", "died", "exited"):
                self._recover()
            self.runs.append(CellRun(index, grade_id, result.status, result.reason(), result.seconds, result.line))
        return self.runs

    def _alive_after(self) -> bool:
        """Still alive a moment after a cell finished (exit() ends the kernel just after its cell)."""
        for _ in range(5):
            if not self.session.alive():
                return False
            time.sleep(0.04)
        return self.session.alive()

    def _recover(self) -> None:
        """A fresh kernel with the cells that had run without error, minus any that kill it.
        Raises :class:`KernelStartError` when no kernel starts."""
        while not self.session.alive():
            self.session.kill()
            self.session.start()
            for cell in list(self._good):
                budget = self._budget(self.cell_timeout)
                if budget <= 0:
                    return  # out of time: the calls that follow will say so
                result = self.session.execute(cell[2], budget)
                if result.status in ("timeout", "died", "exited") or not self._alive_after():
                    self._good.remove(cell)
                    self.runs.append(CellRun(cell[0], cell[1], "died", "the kernel died during or just after this cell when it was replayed", result.seconds))
                    break

    def call(self, name: str, kind: str, args: tuple, kwargs: dict, timeout: float) -> str:
        """Run one call of the student's code; the JSON reply of :func:`student.serve_call`."""
        budget = self._budget(timeout)
        label = student_mod._call_label(name, args, kwargs)
        if budget <= 0:
            raise StudentTimeout(f"{label} was not run: the whole-notebook time limit was reached")
        if name in self._broken:  # one hanging answer must not spend the other questions' time
            raise StudentTimeout(f"{label} was not run: an earlier call {self._broken[name]}")
        if not self.session.alive():
            self._recover()
        request = student_mod.request(name, kind, args, kwargs)
        code = (
            "__import__('IPython').display.publish_display_data({%r: __import__('course.grading.student', "
            "fromlist=['serve_call']).serve_call(globals(), %r, quiet=True)})" % (RESULT_MIME, request)
        )
        result = self.session.execute(code, budget)
        if result.status == "timeout":
            self._broken[name] = f"did not return within {budget:.0f} s"
            self._recover()
            raise StudentTimeout(f"{label} did not return within {budget:.0f} s")
        if result.status == "died":
            self._broken[name] = "killed the kernel"
            self._recover()
            raise KernelDied(f"the kernel died while running {label} (os._exit, a crash, or the memory limit)")
        if not result.results:
            raise student_mod.StudentError(f"{label} gave no reply ({result.reason() or 'the call was disrupted'})")
        return result.results[-1]


class RemoteStudent(Student):
    """The submission, as seen from the grader: calls go to its kernel, results come back as data."""

    def __init__(self, submission: Submission, call_timeout: float) -> None:
        self._submission, self._call_timeout = submission, call_timeout

    def _transport(self, name: str, kind: str, args: tuple, kwargs: dict):
        reply = self._submission.call(name, kind, args, kwargs, self._call_timeout)
        return student_mod.interpret(name, args, kwargs, reply)
