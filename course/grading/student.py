"""The ``student`` a check talks to: the functions a submission defines, called through the wire.

A check is a plain function ``def test_something(student): ...`` in a grade cell. It calls the
student's code as ``student.name(*args)`` and gets back plain numbers and arrays (see
:mod:`course.grading.wire`). Two students implement the same interface:

* :class:`LocalStudent` runs in the notebook itself (the grade cell's immediate feedback);
* :class:`course.grading.kernel.RemoteStudent` runs in the grader, on a sandboxed kernel, where the
  submission cannot reach the checks.

Both send every call through :func:`serve_call`, so they behave alike down to the conversions.
"""

from __future__ import annotations

import contextlib
import inspect
import io
import linecache
import os
import sys
import traceback
from typing import Any, Callable

from . import wire


class StudentError(AssertionError):
    """The student's code did not give a value: it raised, timed out, or is missing.

    An ``AssertionError``, so that a check fails (rather than errors) and the message is the reason
    a student reads.
    """


class StudentTimeout(StudentError):
    """A call to the student's code ran past its time limit."""


class KernelDied(StudentError):
    """The student's kernel died during a call (os._exit, a crash, the memory cap)."""


class CheckError(Exception):
    """A mistake in a check itself (the instructor's), e.g. a Python function passed to the student's
    code: only plain data crosses to the student's kernel."""


#: a reply larger than this (JSON text) is refused in the kernel: return what the check needs.
MAX_REPLY_CHARS = 64 * 2**20


def _call_label(name: str, args: tuple, kwargs: dict) -> str:
    shown = [_short_repr(a) for a in args] + [f"{k}={_short_repr(v)}" for k, v in kwargs.items()]
    text = ", ".join(shown)
    return f"{name}({text if len(text) <= 80 else text[:77] + '...'})"


def _short_repr(value: Any) -> str:
    shape = getattr(value, "shape", None)
    if shape is not None and len(shape) > 0:
        return f"<array {'x'.join(map(str, shape))}>"
    if isinstance(value, wire.Expr):
        return value.source
    text = repr(value)
    return text if len(text) <= 30 else text[:27] + "..."


class _Sink(io.TextIOBase):
    """Where a call's prints go when the grader calls: nowhere (megabytes of prints in a student's
    loop would otherwise cross to the grader, and slow every call)."""

    def writable(self) -> bool:
        return True

    def write(self, text: str) -> int:
        return len(text)


def serve_call(namespace: dict, request: str, quiet: bool = False) -> str:
    """Kernel side of a call: decode the arguments, call ``namespace[name]``, encode the outcome
    (``quiet``: what the call prints is dropped).

    Returns a JSON text ``{"status": ..., ...}`` with status ``ok`` (and the encoded ``value``),
    ``missing``, ``not_callable``, ``raised`` (exception type, message, the line it came from) or
    ``bad_value`` (the function returned something that is not plain data).
    """
    import json

    message = json.loads(request)
    name, kind = message["name"], message["kind"]
    try:
        args = wire.decode(message["args"], allow_expr=True, writable=True)
        kwargs = wire.decode(message["kwargs"], allow_expr=True, writable=True)
        args = tuple(eval(a.source, namespace) if isinstance(a, wire.Expr) else a for a in args)  # noqa: S307
        kwargs = {k: eval(v.source, namespace) if isinstance(v, wire.Expr) else v for k, v in kwargs.items()}  # noqa: S307
    except Exception as exc:  # noqa: BLE001 - an Expr may fail in the student's namespace
        return json.dumps({"status": "raised", "type": wire.clip(type(exc).__name__, 100), "message": _safe_str(exc), "where": "preparing the arguments"})
    if name not in namespace:
        return json.dumps({"status": "missing"})
    target = namespace[name]
    try:
        if kind == "call":
            if not callable(target):
                return json.dumps({"status": "not_callable", "type": wire.clip(type(target).__name__, 100)})
            if quiet:
                with contextlib.redirect_stdout(_Sink()), contextlib.redirect_stderr(_Sink()):
                    value = target(*args, **kwargs)
            else:
                value = target(*args, **kwargs)
        else:
            value = target
    except BaseException as exc:  # noqa: BLE001 - SystemExit and KeyboardInterrupt are reasons too
        return json.dumps({"status": "raised", "type": wire.clip(type(exc).__name__, 100), "message": _safe_str(exc), "where": _where(exc)})
    try:
        size = wire.encoded_size(value, MAX_REPLY_CHARS)
        reply = json.dumps({"status": "ok", "value": wire.encode(value)}) if size <= MAX_REPLY_CHARS else ""
        if size > MAX_REPLY_CHARS or len(reply) > MAX_REPLY_CHARS:
            return json.dumps({"status": "bad_value", "message": f"a value of more than {MAX_REPLY_CHARS // 2**20} MB "
                               f"(at most {MAX_REPLY_CHARS // 2**20} MB may be returned)"})
        return reply
    except wire.WireError as exc:
        return json.dumps({"status": "bad_value", "message": wire.clip(str(exc), 300)})
    except BaseException as exc:  # noqa: BLE001 - a hostile __array__ or __float__
        return json.dumps({"status": "bad_value", "message": f"a value that failed to convert ({type(exc).__name__})"})


def _safe_str(exc: BaseException) -> str:
    try:
        text = str(exc)
    except BaseException:  # noqa: BLE001
        text = "<unprintable>"
    return text if len(text) <= 300 else text[:297] + "..."


def _libraries() -> tuple[str, tuple[str, ...], tuple[str, ...]]:
    """(the course package, site-packages folders, standard-library folders), real paths."""
    import sysconfig

    import course

    def real(path: str) -> str:
        return os.path.realpath(path) + os.sep

    paths = sysconfig.get_paths()
    packages = tuple({real(paths[k]) for k in ("purelib", "platlib")})
    stdlib = tuple({real(p) for p in (paths["stdlib"], paths["platstdlib"], sys.prefix, sys.base_prefix)})
    return real(os.path.dirname(course.__file__)), packages, stdlib


def _library_of(filename: str, libraries) -> str | None:
    """The library a frame's file belongs to ("numpy", "python", "course"), or None: the student's."""
    if filename.startswith("<"):
        return "python" if filename.startswith("<frozen") else None
    course_dir, packages, stdlib = libraries
    path = os.path.realpath(filename)
    if path.startswith(course_dir):
        return "course"
    for folder in packages:
        if path.startswith(folder):
            return path[len(folder):].split(os.sep)[0].removesuffix(".py")
    return "python" if path.startswith(stdlib) else None


def _where(exc: BaseException) -> str:
    """Where in the student's code the exception came from: 'in f, line 12: x = y @ z', and the
    library it was raised in when it came from one (an error inside numpy points at the student's
    call, not at numpy's line)."""
    frames = traceback.extract_tb(exc.__traceback__)
    libraries = _libraries()
    owners = [_library_of(frame.filename, libraries) for frame in frames]
    mine = [i for i, owner in enumerate(owners) if owner is None]
    if not mine:
        return ""
    frame = frames[mine[-1]]
    line = (frame.line or linecache.getline(frame.filename, frame.lineno)).strip()
    inside = next((owner for owner in owners[mine[-1] + 1:] if owner not in (None, "course")), None)
    where = f"in {frame.name}, line {frame.lineno}: {line}"
    return wire.clip(where + (f" (raised inside {inside})" if inside else ""), 240)


def interpret(name: str, args: tuple, kwargs: dict, reply: str) -> Any:
    """Checker side of a call: decode the reply of :func:`serve_call`, or raise the reason."""
    import json

    label = _call_label(name, args, kwargs)
    try:
        message = json.loads(reply)
        status = message["status"]
        # The reply is the submission's to shape: every text in it is clipped before it is shown
        # (not the value: a returned text is the answer, and the check compares it whole).
        message = {k: wire.clip(v, 400) if isinstance(v, str) and k != "value" else v for k, v in message.items()}
    except (ValueError, TypeError, KeyError, AttributeError) as exc:
        raise StudentError(f"{label} gave a malformed reply ({wire.clip(exc, 100)})") from None
    if status == "ok":
        try:
            return wire.decode(message["value"])
        except (wire.WireError, KeyError, ValueError) as exc:
            raise StudentError(f"{label} returned a malformed value ({exc})") from None
    if status == "missing":
        raise StudentError(f"the notebook defines no `{name}` (was its cell run, and did it run without error?)")
    if status == "not_callable":
        raise StudentError(f"`{name}` is {message.get('type', 'not a function')}, not a function")
    if status == "raised":
        text = f": {message['message']}" if message.get("message") else ""
        if message.get("type") == "NotImplementedError":
            raise StudentError(f"{label} raised NotImplementedError{text} (the exercise is not done yet)")
        where = f" {message['where']}" if message.get("where") else ""
        raise StudentError(f"{label} raised {message.get('type')}{text}{where}")
    if status == "bad_value":
        raise StudentError(f"{label} returned {message.get('message')}")
    raise StudentError(f"{label} gave an unknown reply status {status!r}")


def request(name: str, kind: str, args: tuple, kwargs: dict) -> str:
    """A call as JSON; :class:`CheckError` when the check passes something that is not plain data."""
    import json

    try:
        return json.dumps({"name": name, "kind": kind, "args": wire.encode(tuple(args)), "kwargs": wire.encode(dict(kwargs))})
    except wire.WireError as exc:
        raise CheckError(f"the check cannot send its arguments to `{name}` ({exc}): only plain data reaches the "
                         "student's kernel (numbers, strings, arrays, lists, tuples, dicts); pass a function of the "
                         "notebook as Expr('its name or source')") from None


class Student:
    """What a check sees: ``student.f(*args)`` calls the submission's ``f``; ``student.value("x")``
    reads its variable ``x``. Both return plain data or raise :class:`StudentError`."""

    def _transport(self, name: str, kind: str, args: tuple, kwargs: dict) -> Any:  # pragma: no cover
        raise NotImplementedError

    _last = None  # (call label, value) of the last call that returned: for the reason of a failed check

    def __getattr__(self, name: str) -> Callable[..., Any]:
        if name.startswith("_"):
            raise AttributeError(name)

        def call(*args: Any, **kwargs: Any) -> Any:
            return self._returned(name, args, kwargs, self._transport(name, "call", args, kwargs))

        call.__name__ = name
        return call

    def value(self, name: str) -> Any:
        """The student's global variable ``name``, converted to plain data."""
        return self._returned(name, (), {}, self._transport(name, "value", (), {}))

    def _returned(self, name: str, args: tuple, kwargs: dict, value: Any) -> Any:
        self._last = (_call_label(name, args, kwargs), value)
        return value


class LocalStudent(Student):
    """The student's own notebook namespace, for a grade cell's immediate feedback."""

    def __init__(self, namespace: dict) -> None:
        self._namespace = namespace

    def _transport(self, name: str, kind: str, args: tuple, kwargs: dict) -> Any:
        reply = serve_call(self._namespace, request(name, kind, args, kwargs))
        return interpret(name, args, kwargs, reply)


def failure_reason(exc: BaseException, student: Student | None = None) -> str:
    """A short human reason for a failed check: the assertion's message, or the failing line; for
    an error of the check's own code, what the student's last call returned (a check that indexes a
    result of the wrong shape fails with IndexError: the reason names the shape)."""
    return wire.clip(_reason(exc, getattr(student, "_last", None)), 1500)


def _reason(exc: BaseException, last) -> str:
    if isinstance(exc, StudentError):
        return str(exc)
    text = _safe_str(exc).strip()
    if isinstance(exc, AssertionError):
        if text:
            lines = text.splitlines()
            return "\n".join(lines[:6]) + ("\n..." if len(lines) > 6 else "")
        frames = traceback.extract_tb(exc.__traceback__)
        line = (frames[-1].line or "").strip() if frames else ""
        return f"check failed: {line}" if line else "check failed"
    if isinstance(exc, CheckError):
        return f"an error in the check (not in your code): {text}"
    if last is not None:
        label, value = last
        return f"{label} returned {wire.describe(value)}, which the check could not use ({type(exc).__name__}: {text})"
    return f"the check failed with {type(exc).__name__}: {text}"


HIDDEN_NOTE = "Hidden checks also run when your work is graded: passing these does not guarantee full marks."


def run_tests() -> None:
    """Run the checks defined in the calling grade cell against this notebook, and report.

    Collects the ``test_*`` functions that the calling cell defined (IPython compiles each cell
    under its own file name), calls each with a :class:`LocalStudent` and prints one line per
    check. A failing check does not raise (Run All goes on to the next questions, as Otter's
    ``grader.check`` does). Outside a notebook (when the grader imports the grade cell as a pytest
    module) it does nothing: there pytest runs the same functions.
    """
    caller = inspect.currentframe().f_back  # type: ignore[union-attr]
    namespace = caller.f_globals
    if namespace.get("__name__") != "__main__":
        return
    cell_file = caller.f_code.co_filename
    tests = [
        obj for key, obj in list(namespace.items())
        if key.startswith("test_") and inspect.isfunction(obj) and obj.__code__.co_filename == cell_file
    ]
    if not tests:
        raise AssertionError("this grade cell defines no test_* functions")
    student = LocalStudent(namespace)
    failures = []
    for test in tests:
        try:
            test(student)
        except Exception as exc:  # noqa: BLE001 - any failure of a check is a reason to report
            failures.append(test.__name__)
            print(f"FAILED  {test.__name__}: {failure_reason(exc, student)}")
        else:
            print(f"passed  {test.__name__}")
        student._last = None
    if failures:
        print(f"{len(failures)} of {len(tests)} checks failed: {', '.join(failures)}. {HIDDEN_NOTE}")
    else:
        print(f"All {len(tests)} checks passed. {HIDDEN_NOTE}")
