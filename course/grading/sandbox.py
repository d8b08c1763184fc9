"""Kernel launcher for grading: an IPython kernel in its sandbox (see :mod:`course.grading.isolation`).

``python -I -B -m course.grading.sandbox -f CONNECTION_FILE ...`` is what the grader's worker starts
through jupyter_client, with the set-up in the environment variable ``COURSE_SANDBOX`` (JSON).
As the grader's user (root on Gradescope and in CI), before any submission code exists:

1. reads the connection file (the kernel's copy goes into its scratch folder; its channels are
   Unix sockets there, named relative to the kernel's cwd, see :func:`launcher.write_connection_file`);
2. with namespaces: enters new mount, PID, IPC and UTS namespaces (inside a user namespace when not
   root) and forks: the child is PID 1 of the new PID namespace, a small reaper that forks the
   kernel (PID 2) and exits with it, so that everything the submission starts dies with the
   kernel. PID 1 mounts the sandbox's view: root-only folders on the way to the interpreter are
   replaced by a folder that shows only what the kernel needs; the scratch folder becomes ``/tmp``,
   ``/var/tmp`` and ``/dev/shm``; the solutions, submissions and grader folders are covered by
   empty read-only folders; a fresh ``/proc`` shows only the sandbox's processes; every other
   mount becomes read-only;
3. switches to the sandbox user (root only), drops every capability, sets ``no_new_privs``, caps
   the address space, file sizes and (with its own uid) the number of processes, no core dumps;
4. imports the libraries every exercise uses (``preload``: numpy, matplotlib), as the sandbox
   user, while the worker collects the checks;
5. starts ipykernel. Its stdout/stderr are /dev/null: the set-up's own errors go to the log the
   worker reads when a kernel fails to start.
"""

from __future__ import annotations

import json
import os
import resource
import secrets
import signal
import sys
from pathlib import Path

from . import isolation as iso


def _unescape(text: str) -> str:
    """A path as /proc/self/mountinfo writes it (octal escapes for space, tab, newline, backslash)."""
    import re

    return re.sub(r"\\([0-7]{3})", lambda m: chr(int(m.group(1), 8)), text)


def _mounts() -> list[tuple[str, set[str]]]:
    out = []
    for line in Path("/proc/self/mountinfo").read_text().splitlines():
        fields = line.split(" - ")[0].split()
        out.append((_unescape(fields[4]), set(fields[5].split(","))))
    return out


def _within(path: str, top: str) -> bool:
    return path == top or path.startswith(top.rstrip("/") + "/")


def _reveal(targets: list[str], uid: int, gid: int, stage: str) -> None:
    """Let ``uid`` reach ``targets`` through folders it may not enter (``/root`` holding pyenv's
    Python): each such folder is replaced, in this mount namespace, by a tmpfs that holds only the
    entries on the way to a target, bind-mounted from the original."""
    for _ in range(16):
        blocked = iso.first_blocked(targets, uid, gid)
        if blocked is None:
            return
        children = sorted({Path(t).relative_to(blocked).parts[0] for t in targets
                           if _within(t, blocked) and t != blocked})
        staged = []
        for child in children:
            here = os.path.join(stage, f"{len(os.listdir(stage))}")
            source = os.path.join(blocked, child)
            is_dir = os.path.isdir(source)
            os.mkdir(here) if is_dir else open(here, "w").close()
            iso.mount(source, here, None, iso.MS_BIND | iso.MS_REC)
            staged.append((here, child, is_dir))
        iso.mount("tmpfs", blocked, "tmpfs", iso.MS_NOSUID | iso.MS_NODEV, "size=64k,mode=755")
        for here, child, is_dir in staged:
            target = os.path.join(blocked, child)
            os.mkdir(target) if is_dir else open(target, "w").close()
            iso.mount(here, target, None, iso.MS_MOVE)
    raise iso.IsolationError(0, f"could not reveal {targets}")


def _read_only_everywhere(writable: set[str]) -> None:
    """Every mount of this namespace read-only, but ``writable`` ones, /proc and /dev (devices)."""
    keep = {"nosuid": iso.MS_NOSUID, "nodev": iso.MS_NODEV, "noexec": iso.MS_NOEXEC,
            "noatime": iso.MS_NOATIME, "nodiratime": iso.MS_NODIRATIME, "relatime": iso.MS_RELATIME}
    for point, options in _mounts():
        if "ro" in options or point in writable or _within(point, "/proc") or _within(point, "/dev"):
            continue
        flags = iso.MS_REMOUNT | iso.MS_BIND | iso.MS_RDONLY
        for name, bit in keep.items():
            if name in options:
                flags |= bit
        if not options & {"noatime", "relatime"}:
            flags |= iso.MS_STRICTATIME
        try:
            iso.mount(None, point, None, flags)
        except iso.IsolationError as exc:
            if point == "/":
                raise
            if not os.path.exists(point):
                continue  # shadowed by a mount made above (a hidden folder, the scratch)
            print(f"sandbox: could not make {point} read-only: {exc}", file=sys.stderr)


def _build_view(setup: dict) -> None:
    """The sandbox's file system (runs as PID 1 of the new PID namespace)."""
    iso.mount(None, "/", None, iso.MS_REC | iso.MS_PRIVATE)
    if setup.get("uid") is not None:
        _reveal(setup["needed"], setup["uid"], setup["gid"], setup["stage"])
    scratch = setup["scratch"]
    # /tmp last: the scratch folder itself may be under /tmp.
    binds = {"/dev/shm": os.path.join(scratch, "shm"), "/var/tmp": os.path.join(scratch, "tmp"),
             "/tmp": os.path.join(scratch, "tmp")}
    # What the kernel needs under those folders (a virtual environment in /tmp) is carried over:
    # bound inside the scratch folder first, it comes along with it, then moves into place.
    needed = [p for p in _outermost(setup["needed"]) if os.path.isdir(p) and not _within(scratch, p)
              and any(_within(p, top) and p != top for top in binds)]
    carried = []
    for number, path in enumerate(needed):
        here = f".carry-{secrets.token_hex(4)}-{number}"
        os.mkdir(os.path.join(binds["/tmp"], here))
        iso.mount(path, os.path.join(binds["/tmp"], here), None, iso.MS_BIND | iso.MS_REC)
        carried.append((here, path))
    for target, source in binds.items():
        if os.path.isdir(target):
            recursive = iso.MS_REC if target == "/tmp" else 0  # /tmp brings the carried folders along
            iso.mount(source, target, None, iso.MS_BIND | recursive | iso.MS_NOSUID | iso.MS_NODEV)
    skeleton = set()
    for here, path in carried:
        top = next(t for t in binds if _within(path, t))
        first = os.path.join(top, Path(path).relative_to(top).parts[0])
        if first != path and not os.path.exists(first):
            skeleton.add(first)
        os.makedirs(path, exist_ok=True)
        iso.mount(os.path.join("/tmp", here), path, None, iso.MS_MOVE)  # (an empty folder stays behind)
    # The folders made on the way to a carried path (/tmp/ci for /tmp/ci/.venv) belong to the grader's
    # uid, which is the kernel's in user-namespace mode: each becomes a mount of its own, so that
    # _read_only_everywhere makes it read-only like everything outside the scratch.
    for first in sorted(skeleton):
        iso.mount(first, first, None, iso.MS_BIND | iso.MS_REC)
    for path in setup["hide"]:
        if os.path.isdir(path) and not os.path.islink(path):
            iso.mount("tmpfs", path, "tmpfs", iso.MS_NOSUID | iso.MS_NODEV | iso.MS_NOEXEC, "size=4k,mode=000")
        elif os.path.isfile(path):
            iso.mount("/dev/null", path, None, iso.MS_BIND)
    iso.mount("proc", "/proc", "proc", iso.MS_NOSUID | iso.MS_NODEV | iso.MS_NOEXEC)
    _read_only_everywhere(set(binds))


def _outermost(paths: list[str]) -> list[str]:
    """``paths`` without those inside another of them."""
    ordered = sorted(set(paths), key=len)
    return [p for i, p in enumerate(ordered) if not any(_within(p, q) for q in ordered[:i])]


def _wait_for(pid: int) -> int:
    """Reap children until ``pid`` ends; its exit status."""
    while True:
        try:
            child, status = os.wait()
        except ChildProcessError:
            return 1
        if child == pid:
            return os.waitstatus_to_exitcode(status) & 0xFF


def _enter_namespaces(setup: dict) -> None:
    """Returns in the kernel process (PID 2 of a new PID namespace); the others wait and exit."""
    uid, gid = os.getuid(), os.getgid()
    iso.unshare(iso.NAMESPACES | (iso.CLONE_NEWUSER if setup["plan"]["userns"] else 0))
    if setup["plan"]["userns"]:
        iso.map_user(uid, gid)
        iso.not_dumpable()
    # jupyter_client interrupts the kernel by signalling its whole process group: only the kernel
    # itself should see SIGINT.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    reaper = os.fork()
    if reaper:
        os._exit(_wait_for(reaper))
    signal.signal(signal.SIGTERM, lambda *_: os._exit(143))
    _build_view(setup)
    kernel = os.fork()
    if kernel:
        os._exit(_wait_for(kernel))
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _become_the_sandbox_user(setup: dict) -> None:
    uid, gid = setup.get("uid"), setup.get("gid")
    if uid is not None:
        iso.drop_bounding_set()
        os.setgroups([])
        os.setresgid(gid, gid, gid)
        os.setresuid(uid, uid, uid)
    iso.drop_capabilities()
    iso.prctl(iso.PR_SET_DUMPABLE, 1)  # the kernel's own /proc entries stay its own


def apply_limits(setup: dict) -> None:
    memory, file_size = int(setup.get("memory") or 0), int(setup.get("file_size") or 0)
    if memory > 0:
        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    if file_size > 0:
        resource.setrlimit(resource.RLIMIT_FSIZE, (file_size, file_size))
    if setup.get("uid") is not None and setup.get("nproc"):
        resource.setrlimit(resource.RLIMIT_NPROC, (setup["nproc"], setup["nproc"]))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def main() -> None:
    """The launcher's entry point: the set-up from ``COURSE_SANDBOX``, the kernel's options from argv."""
    try:
        setup = json.loads(os.environ.pop("COURSE_SANDBOX"))
    except Exception as exc:  # noqa: BLE001
        _failed(exc)
    start(setup, sys.argv[1:])


def start(setup: dict, argv: list[str]) -> None:
    """:func:`prepare`, then the kernel; a set-up that fails is one line in the log, and no kernel."""
    try:
        options = prepare(setup, argv)
    except Exception as exc:  # noqa: BLE001 - one line for the worker's log, then no kernel
        _failed(exc)
    run_kernel(options)


def _failed(exc: Exception) -> None:
    print(f"sandbox set-up failed: {type(exc).__name__}: {exc}", file=sys.stderr)
    sys.stderr.flush()
    os._exit(70)


def run_kernel(argv: list[str]) -> None:
    """ipykernel, with the kernel's options ``argv`` (from :func:`prepare`)."""
    # No debugger in a grading kernel: ipykernel imports debugpy (0.3-0.5 s) when the kernel starts
    # only to offer a frontend's debugger, which no one attaches here.
    sys.modules.setdefault("debugpy", None)
    from ipykernel.kernelapp import launch_new_instance

    sys.argv = [sys.argv[0], *argv]
    launch_new_instance()


def prepare(setup: dict, argv: list[str]) -> list[str]:
    """Steps 1-4 above, in this process (the launcher, or a fork of the worker made before it read
    its request: :class:`course.grading.launcher.KernelSeed`); the kernel's options, for
    :func:`run_kernel`."""
    for name in [k for k in os.environ if k.startswith(("JPY_", "IPY_"))]:
        del os.environ[name]  # JPY_PARENT_PID: ipykernel would exit, its parent being PID 1 here
    if not setup["plan"]["userns"]:
        iso.not_dumpable()  # (in a user namespace: once its uid map is written, which needs dumpable)
    else:
        iso.prctl(iso.PR_SET_DUMPABLE, 1)  # (a fork of the non-dumpable worker: writing its uid map needs it)
    argv = list(argv)
    connection = Path(argv[argv.index("-f") + 1]).read_text()
    if setup["plan"]["namespaces"]:
        _enter_namespaces(setup)
        home = "/tmp"
    else:
        home = os.path.join(setup["scratch"], "tmp")
    info = json.loads(connection)
    if info.get("transport") == "ipc":  # the grader's path to the sockets; the kernel binds them in its cwd
        info["ip"] = os.path.basename(info["ip"])
    own = Path(home) / ".kernel.json"
    own.write_text(json.dumps(info))
    if setup.get("uid") is not None:
        os.chown(own, setup["uid"], setup["gid"])
    own.chmod(0o600)
    argv[argv.index("-f") + 1] = str(own)
    # A fresh IPython folder for each kernel (the scratch folder outlives a restart: startup files
    # written there must not run in the next kernel).
    os.environ.update(HOME=home, TMPDIR=home, IPYTHONDIR=f"{home}/.ipython-{secrets.token_hex(8)}",
                      MPLCONFIGDIR=f"{home}/.matplotlib")
    if "tempfile" in sys.modules:  # (a forked kernel: the folder the worker's tempfile had chosen)
        sys.modules["tempfile"].tempdir = None
    os.chdir(home)
    _become_the_sandbox_user(setup)
    apply_limits(setup)
    for module in setup.get("preload", []):  # libraries every exercise imports: loaded while the grader collects
        try:
            __import__(module)
        except Exception:  # noqa: BLE001 - the submission will say so if it needs it
            pass
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    os.close(devnull)
    return argv


if __name__ == "__main__":
    main()
