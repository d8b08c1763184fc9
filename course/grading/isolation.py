"""Where a submission's kernel runs: its own user, its own view of the file system, its own PIDs.

Decided once per grading run by :func:`probe`, which tries in a throw-away child process what this
machine allows, and printed by :func:`describe` when grading starts:

* **as root** (Gradescope, CI, a container): every kernel runs as a user of its own, an unused uid
  from ``COURSE_SANDBOX_UIDS`` (default 61000-61063, one per submission graded at the same time,
  held with a lock file), or the user named by ``COURSE_SANDBOX_USER``. It cannot write to the
  Python environment or the course package (root's files), cannot read the root-only folders of the
  grader (checks, requests, scratch of other submissions) and cannot reach any grader process
  through ``/proc``. With mount and PID namespaces (root with ``CAP_SYS_ADMIN``) it further sees the
  whole file system read-only except its scratch folder (mounted as its ``/tmp``, ``/var/tmp`` and
  ``/dev/shm``), the solutions, the submissions and the grader's folders as empty folders, and only
  its own processes in ``/proc``. Whatever the uid left (processes, files in world-writable folders)
  is removed when the submission is done.
* **not root**: the same namespaces inside a user namespace where the kernel allows it (the kernel
  then runs as the grader's uid, but sees the same read-only, hidden, private view); without user
  namespaces, only what every mode has.
* ``COURSE_SANDBOX_NAMESPACES=0`` turns the namespaces off (to compare, or where they misbehave).
* **every mode**: an allowlisted environment, ``python -I -B``, no capabilities, ``no_new_privs``,
  resource limits, and grader-side processes that are not dumpable (no other process of the same
  uid can open their memory or file descriptors through ``/proc``).

The ctypes wrappers are Linux-only; elsewhere the probe reports that none of this holds.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import os
import pwd
import shutil
import signal
import stat
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

CLONE_NEWNS, CLONE_NEWUTS, CLONE_NEWIPC = 0x00020000, 0x04000000, 0x08000000
CLONE_NEWUSER, CLONE_NEWPID = 0x10000000, 0x20000000
MS_RDONLY, MS_NOSUID, MS_NODEV, MS_NOEXEC = 1, 2, 4, 8
MS_REMOUNT, MS_NOATIME, MS_NODIRATIME, MS_BIND, MS_MOVE, MS_REC = 32, 1024, 2048, 4096, 8192, 16384
MS_PRIVATE, MS_RELATIME, MS_STRICTATIME = 1 << 18, 1 << 21, 1 << 24
MNT_DETACH = 2
PR_SET_DUMPABLE, PR_SET_NO_NEW_PRIVS, PR_CAPBSET_DROP, PR_SET_CHILD_SUBREAPER = 4, 38, 24, 36
NAMESPACES = CLONE_NEWNS | CLONE_NEWPID | CLONE_NEWIPC | CLONE_NEWUTS
DEFAULT_UIDS = (61000, 61063)
#: world-writable folders a kernel without a mount namespace can leave files in.
SHARED_TEMP = ("/tmp", "/var/tmp", "/dev/shm", "/run/lock", "/dev/mqueue")


class IsolationError(OSError):
    """The sandbox could not be set up as planned."""


try:
    _libc = ctypes.CDLL(None, use_errno=True)
except OSError:  # pragma: no cover - not Linux
    _libc = None


def _call(name: str, *args) -> None:
    if _libc is None:
        raise IsolationError(errno.ENOSYS, f"{name}: not available on this system")
    if getattr(_libc, name)(*args) != 0:
        code = ctypes.get_errno()
        raise IsolationError(code, f"{name}{args!r}: {os.strerror(code)}")


def unshare(flags: int) -> None:
    _call("unshare", ctypes.c_int(flags))


def mount(source: str | None, target: str, fstype: str | None, flags: int, data: str | None = None) -> None:
    enc = lambda s: None if s is None else os.fsencode(s)  # noqa: E731
    _call("mount", enc(source), enc(target), enc(fstype), ctypes.c_ulong(flags), enc(data))


def umount(target: str, flags: int = MNT_DETACH) -> None:
    _call("umount2", os.fsencode(target), ctypes.c_int(flags))


def prctl(option: int, value: int) -> None:
    _call("prctl", ctypes.c_int(option), ctypes.c_ulong(value), ctypes.c_ulong(0), ctypes.c_ulong(0), ctypes.c_ulong(0))


def not_dumpable() -> None:
    """This process's /proc entries (memory, file descriptors, environment) become root's, so that
    no other process of the same uid can open them (a kernel cannot write into the grader's pipes
    or read the checks from its memory)."""
    try:
        prctl(PR_SET_DUMPABLE, 0)
    except IsolationError:  # pragma: no cover - not Linux
        pass


def subreaper() -> None:
    """Processes a submission leaves behind (even after ``setsid``) are re-parented to this one."""
    try:
        prctl(PR_SET_CHILD_SUBREAPER, 1)
    except IsolationError:  # pragma: no cover
        pass


class _CapHeader(ctypes.Structure):
    _fields_ = [("version", ctypes.c_uint32), ("pid", ctypes.c_int)]


class _CapData(ctypes.Structure):
    _fields_ = [("effective", ctypes.c_uint32), ("permitted", ctypes.c_uint32), ("inheritable", ctypes.c_uint32)]


def drop_bounding_set() -> None:
    """No capability can ever be gained again (needs CAP_SETPCAP: before leaving root)."""
    if _libc is None:  # pragma: no cover
        return
    for cap in range(64):
        _libc.prctl(PR_CAPBSET_DROP, cap, 0, 0, 0)  # fails harmlessly past the last capability


def drop_capabilities() -> None:
    """An empty bounding set, no capabilities, and ``no_new_privs`` (no setuid program can give
    any back)."""
    if _libc is None:  # pragma: no cover
        return
    drop_bounding_set()
    data = (_CapData * 2)()
    _libc.capset(ctypes.byref(_CapHeader(0x20080522, 0)), data)
    prctl(PR_SET_NO_NEW_PRIVS, 1)


# -- the plan ----------------------------------------------------------------------------------
@dataclass
class Plan:
    """How kernels are isolated in this grading run (JSON-able: it travels in the request)."""

    root: bool
    namespaces: bool = False  # mount, PID, IPC and UTS namespaces for each kernel
    userns: bool = False  # ... created inside a user namespace (not root)
    own_user: bool = False  # root: kernels run as a user of their own
    user: str | None = None  # COURSE_SANDBOX_USER, when set
    uids: tuple[int, int] = DEFAULT_UIDS
    problems: list[str] = field(default_factory=list)  # why something above is off

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict) -> "Plan":
        data = dict(data)
        data["uids"] = tuple(data.get("uids", DEFAULT_UIDS))
        return cls(**data)


def _uid_range() -> tuple[int, int]:
    text = os.environ.get("COURSE_SANDBOX_UIDS", "")
    try:
        low, high = (int(part) for part in text.split("-")) if text else DEFAULT_UIDS
    except ValueError:
        raise IsolationError(errno.EINVAL, f"COURSE_SANDBOX_UIDS={text!r}: expected FIRST-LAST, e.g. 61000-61063") from None
    if not (0 < low <= high < 2**31):
        raise IsolationError(errno.EINVAL, f"COURSE_SANDBOX_UIDS={text!r}: expected 0 < FIRST <= LAST")
    return low, high


def _try_in_child(fn) -> str | None:
    """Run ``fn()`` in a forked child; None if it succeeded, else the error it reported."""
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        os.close(read_end)
        try:
            fn()
            os.write(write_end, b"")
            os._exit(0)
        except BaseException as exc:  # noqa: BLE001
            os.write(write_end, str(exc).encode()[:500])
            os._exit(1)
    os.close(write_end)
    with os.fdopen(read_end, "rb") as pipe:
        message = pipe.read().decode(errors="replace")
    _, status = os.waitpid(pid, 0)
    return None if os.waitstatus_to_exitcode(status) == 0 else (message or "failed")


def _namespace_trial(userns: bool) -> None:  # pragma: no cover - runs in a child
    uid, gid = os.getuid(), os.getgid()
    unshare(NAMESPACES | (CLONE_NEWUSER if userns else 0))
    if userns:
        map_user(uid, gid)
    pid = os.fork()
    if pid == 0:
        mount(None, "/", None, MS_REC | MS_PRIVATE)
        mount("tmpfs", "/tmp", "tmpfs", MS_NOSUID | MS_NODEV, "size=64k")  # this namespace's /tmp only
        mount("/tmp", "/tmp", None, MS_REMOUNT | MS_BIND | MS_RDONLY | MS_NOSUID | MS_NODEV)
        mount("proc", "/proc", "proc", MS_NOSUID | MS_NODEV | MS_NOEXEC)
        os._exit(0)
    _, status = os.waitpid(pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise IsolationError(errno.EPERM, "mounts in the new namespaces failed")


def map_user(uid: int, gid: int) -> None:
    """In a fresh user namespace: keep our uid and gid (and no supplementary groups)."""
    Path("/proc/self/setgroups").write_text("deny")
    Path("/proc/self/uid_map").write_text(f"{uid} {uid} 1")
    Path("/proc/self/gid_map").write_text(f"{gid} {gid} 1")


def probe() -> Plan:
    """What isolation this machine allows, tried for real in throw-away child processes."""
    if _libc is None or not sys.platform.startswith("linux"):  # pragma: no cover
        return Plan(root=False, problems=["not Linux: no namespaces, no separate user"])
    root = os.geteuid() == 0
    plan = Plan(root=root, user=os.environ.get("COURSE_SANDBOX_USER") or None, uids=_uid_range())
    failed = _try_in_child(lambda: _namespace_trial(userns=False)) if root else "not root"
    if os.environ.get("COURSE_SANDBOX_NAMESPACES", "1") == "0":
        plan.problems.append("namespaces turned off by COURSE_SANDBOX_NAMESPACES=0")
    elif failed is None:
        plan.namespaces = True
    else:
        userns = _try_in_child(lambda: _namespace_trial(userns=True))
        if userns is None:
            plan.namespaces = plan.userns = True
        else:
            plan.problems.append(f"no mount/PID namespaces ({failed if root else userns})")
    if root:
        uid, gid = sandbox_user(plan, plan.uids[0])
        failed = _try_in_child(lambda: (os.setgroups([]), os.setresgid(gid, gid, gid), os.setresuid(uid, uid, uid)))
        blocked = None if plan.namespaces else first_blocked(needed_paths(), uid, gid)
        if failed is not None:
            plan.problems.append(f"cannot switch to another user ({failed})")
        elif blocked is not None:
            plan.problems.append(f"another user cannot reach the Python environment ({blocked} is not searchable), "
                                 "and without a mount namespace it cannot be revealed")
        else:
            plan.own_user = True
    return plan


def describe(plan: Plan) -> list[str]:
    """What holds for submissions graded under ``plan``, for the grader to print when it starts."""
    holds, lacks = ["an allowlisted environment", "no access to grader processes through /proc (non-dumpable)",
                    "checks and requests deleted before the submission runs"], []
    if plan.own_user:
        who = f"user {plan.user}" if plan.user else f"a user of its own (uid {plan.uids[0]}-{plan.uids[1]})"
        holds.insert(0, f"runs as {who}: no write access to the Python environment or the course, "
                        "no read access to the grader's root-only folders; its processes and files removed after each submission")
    else:
        lacks.append("a separate user (the kernel runs as the grader's uid" + (")" if not plan.root else ", capabilities dropped)"))
    if plan.namespaces:
        holds.append("read-only file system except its scratch folder; solutions, submissions and grader folders hidden; "
                     "private /tmp, /dev/shm, /proc and IPC" + (" (in a user namespace)" if plan.userns else ""))
    else:
        lacks.append("a read-only view of the file system with the solutions hidden, a private /tmp and /proc")
    lines = ["sandbox: " + "; ".join(holds)]
    if lacks:
        lines.append("sandbox: does NOT hold: " + "; ".join(lacks) + (f" [{'; '.join(plan.problems)}]" if plan.problems else ""))
        lines.append("sandbox: recommended: grade as root in a container (Gradescope, CI), see the README's 'Deployment'")
    return lines


# -- the sandbox user --------------------------------------------------------------------------
def sandbox_user(plan: Plan, uid: int) -> tuple[int, int]:
    """(uid, gid) of the kernel: COURSE_SANDBOX_USER, or the numeric ``uid`` (gid the same)."""
    if plan.user:
        try:
            entry = pwd.getpwnam(plan.user) if not plan.user.isdigit() else pwd.getpwuid(int(plan.user))
        except KeyError:
            raise IsolationError(errno.EINVAL, f"COURSE_SANDBOX_USER={plan.user!r}: no such user") from None
        if entry.pw_uid == 0:
            raise IsolationError(errno.EINVAL, "COURSE_SANDBOX_USER must not be root")
        return entry.pw_uid, entry.pw_gid
    return uid, uid


def _lock_dir() -> Path:
    for base in (Path("/run"), Path(tempfile.gettempdir())):
        folder = base / "course-sandbox"
        try:
            folder.mkdir(mode=0o700, exist_ok=True)
        except OSError:
            continue
        info = folder.lstat()
        if stat.S_ISDIR(info.st_mode) and info.st_uid == 0 and not info.st_mode & 0o077:
            return folder
    raise IsolationError(errno.EACCES, "no root-only folder for the sandbox's lock files (/run/course-sandbox)")


def acquire_uid(plan: Plan) -> tuple[int, int, int]:
    """A uid no other grader is using: (uid, gid, lock fd, held until this process ends).

    Uids that belong to an account of this machine are skipped; whatever a crashed grader left
    running under the uid is killed first.
    """
    folder = _lock_dir()
    first, last = plan.uids if not plan.user else (0, 0)
    for candidate in range(first, last + 1):
        uid, gid = sandbox_user(plan, candidate)
        if not plan.user:
            try:
                pwd.getpwuid(uid)
                continue  # a real account
            except KeyError:
                pass
        fd = os.open(folder / f"{uid}.lock", os.O_CREAT | os.O_RDWR | os.O_CLOEXEC, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if plan.user else fcntl.LOCK_NB))
        except BlockingIOError:
            os.close(fd)
            continue
        kill_user(uid, gid)
        return uid, gid, fd
    raise IsolationError(errno.EBUSY, f"every sandbox uid {first}-{last} is in use (COURSE_SANDBOX_UIDS sets the range)")


def processes_of(uid: int) -> list[int]:
    """Live (not zombie) processes whose real, effective or saved uid is ``uid``."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            status = Path(f"/proc/{entry}/status").read_text()
        except OSError:
            continue
        fields = dict(line.split(":", 1) for line in status.splitlines() if ":" in line)
        uids = fields.get("Uid", "").split()[:3]
        if str(uid) in uids and not fields.get("State", "").strip().startswith(("Z", "X")):
            found.append(int(entry))
    return found


def kill_user(uid: int, gid: int) -> None:
    """SIGKILL every process of ``uid``: as that uid, ``kill(-1)`` reaches exactly its processes
    (and repeated while any is left: a fork bomb may have made more meanwhile)."""
    for _ in range(50):
        if not processes_of(uid):
            return
        pid = os.fork()
        if pid == 0:  # pragma: no cover - the child
            try:
                os.setgroups([])
                os.setresgid(gid, gid, gid)
                os.setresuid(uid, uid, uid)
                os.kill(-1, signal.SIGKILL)
            finally:
                os._exit(0)
        os.waitpid(pid, 0)
        time.sleep(0.01)


def sweep_files(uid: int, folders=SHARED_TEMP) -> list[str]:
    """Remove what ``uid`` left in world-writable folders (kernels without a mount namespace)."""
    removed = []
    for folder in folders:
        try:
            entries = list(os.scandir(folder))
        except OSError:
            continue
        for entry in entries:
            try:
                if entry.stat(follow_symlinks=False).st_uid != uid:
                    continue
                if entry.is_dir(follow_symlinks=False):
                    shutil.rmtree(entry.path, ignore_errors=True)
                else:
                    os.unlink(entry.path)
                removed.append(entry.path)
            except OSError:
                continue
    return removed


# -- what a kernel must reach ------------------------------------------------------------------
def needed_paths() -> list[str]:
    """Folders the kernel reads: the interpreter, the standard library, site-packages, the course."""
    import course

    paths = {os.path.realpath(sys.executable), sys.prefix, sys.base_prefix, str(Path(course.__file__).resolve().parent)}
    paths.update(os.path.realpath(p) for p in sys.path if p and os.path.exists(p))
    return sorted(paths)


def _searchable(info: os.stat_result, uid: int, gid: int) -> bool:
    if info.st_uid == uid:
        return bool(info.st_mode & stat.S_IXUSR)
    if info.st_gid == gid:
        return bool(info.st_mode & stat.S_IXGRP)
    return bool(info.st_mode & stat.S_IXOTH)


def first_blocked(paths: list[str], uid: int, gid: int) -> str | None:
    """The first folder on the way to any of ``paths`` that ``uid`` may not enter."""
    for path in paths:
        folder = Path("/")
        for part in Path(path).parts[1:]:
            try:
                if not _searchable(folder.stat(), uid, gid):
                    return str(folder)
            except OSError:
                break
            folder = folder / part
    return None
