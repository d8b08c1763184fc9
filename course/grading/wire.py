"""The wire format between the grader and a student's kernel.

A check never looks at an object the student made. Whatever a student's function returns is
converted, inside the student's kernel, to plain data: ``None``, ``bool``, ``int``, ``float``,
``complex``, ``str``, lists, tuples, dicts with string keys and numeric numpy arrays (bool, int64,
float64, complex128), nested as deep as 20 levels (a namedtuple arrives as a tuple, a dataclass as
a dict of its fields). The grader decodes that data strictly, in its own process, so an object that
claims to equal everything, a numpy subclass, or a patched ``numpy.allclose`` in the student's
kernel has nothing to work with: the comparison runs on numbers the grader parsed itself.

The same format carries the arguments the other way, plus :class:`Expr`, a Python expression that
the kernel evaluates in the notebook's namespace (for callables such as a line search's objective).
"""

from __future__ import annotations

import base64
import json
import math
import numbers
from dataclasses import dataclass, fields, is_dataclass
from typing import Any

import numpy as np

from .text import clip

#: numpy dtypes that may cross the wire, by kind: everything else is converted to one of these.
_ARRAY_DTYPES = {"b": np.bool_, "i": np.int64, "u": np.int64, "f": np.float64, "c": np.complex128}
MAX_ARRAY_BYTES = 256 * 2**20
MAX_DEPTH = 20


class WireError(ValueError):
    """A value that cannot be sent: not plain data (numbers, arrays, strings, containers)."""


@dataclass(frozen=True)
class Expr:
    """A Python expression evaluated in the student's notebook namespace, e.g. ``Expr("np.sin")``."""

    source: str


def describe(value: Any) -> str:
    """What a decoded value is, in a few words: 'an array of shape (2, 3)', 'a list of 4 items'."""
    if value is None:
        return "None"
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape} ({value.dtype})"
    if isinstance(value, (list, tuple)):
        return f"a {type(value).__name__} of {len(value)} item{'s' if len(value) != 1 else ''}"
    if isinstance(value, dict):
        keys = ", ".join(repr(k) for k in list(value)[:5]) + (", ..." if len(value) > 5 else "")
        return f"a dict with keys {keys}" if value else "an empty dict"
    return f"{'an' if type(value).__name__[0] in 'aeiou' else 'a'} {type(value).__name__} ({clip(repr(value), 40)})"


def _describe(obj: Any) -> str:
    kind = type(obj)
    name = kind.__qualname__ if kind.__module__ in ("builtins", "__main__") else f"{kind.__module__}.{kind.__qualname__}"
    return f"an object of type {clip(name, 100)}"


def encoded_size(obj: Any, limit: int, *, _depth: int = 0) -> int:
    """About how many characters :func:`encode` + JSON make of ``obj`` (arrays: base64 of their
    bytes), counting only up to ``limit``: a reply too large to send is refused before it is built."""
    if _depth > MAX_DEPTH:
        return 0
    if isinstance(obj, np.ndarray):
        return obj.nbytes * 4 // 3 + 64
    if isinstance(obj, str):
        return len(obj) + 2
    items = obj.values() if isinstance(obj, dict) else obj if isinstance(obj, (list, tuple)) else None
    if items is None:
        return 32
    total = 16
    for item in items:
        total += encoded_size(item, limit, _depth=_depth + 1)
        if total > limit:
            break
    return total


def encode(obj: Any, *, _depth: int = 0) -> Any:
    """Plain data -> JSON-compatible structure. Raises :class:`WireError` for anything else."""
    if _depth > MAX_DEPTH:
        raise WireError(f"a value nested more than {MAX_DEPTH} levels deep")
    kind = type(obj)
    if obj is None or kind is bool or kind is str:
        return obj
    if kind is int:
        return {"int": str(obj)}
    if kind is float:
        return {"float": repr(obj)}
    if kind is complex:
        return {"complex": [repr(obj.real), repr(obj.imag)]}
    if isinstance(obj, np.generic) and obj.dtype.kind in _ARRAY_DTYPES:
        return encode(obj.item(), _depth=_depth)
    if kind is Expr:
        return {"expr": obj.source}
    if isinstance(obj, (list, tuple)):  # subclasses (a namedtuple) travel as the plain type
        items = [encode(item, _depth=_depth + 1) for item in obj]
        return {"tuple": items} if isinstance(obj, tuple) else {"list": items}
    if isinstance(obj, dict):
        if not all(type(key) is str for key in obj):
            raise WireError("a dict with non-string keys")
        return {"dict": {key: encode(value, _depth=_depth + 1) for key, value in obj.items()}}
    if is_dataclass(obj) and not isinstance(obj, type):  # a result object: its fields, as a dict
        return {"dict": {f.name: encode(getattr(obj, f.name), _depth=_depth + 1) for f in fields(obj)}}
    if isinstance(obj, numbers.Number) and not isinstance(obj, np.ndarray):
        # Fractions, Decimals, sympy numbers... but only if they really convert to a float.
        try:
            return encode(float(obj), _depth=_depth)
        except Exception as exc:  # noqa: BLE001 - the student's object may raise anything
            raise WireError(f"{_describe(obj)} that does not convert to a number") from exc
    try:
        array = np.asarray(obj)
    except Exception as exc:  # noqa: BLE001
        raise WireError(f"{_describe(obj)}, expected a number or an array of numbers") from exc
    if type(array) is not np.ndarray or array.dtype.kind not in _ARRAY_DTYPES:
        raise WireError(f"{_describe(obj)}, expected a number or an array of numbers")
    array = np.ascontiguousarray(array, dtype=_ARRAY_DTYPES[array.dtype.kind])
    if array.nbytes > MAX_ARRAY_BYTES:
        raise WireError(f"an array of {array.nbytes} bytes (at most {MAX_ARRAY_BYTES} may be returned)")
    return {
        "array": base64.b64encode(array.tobytes()).decode("ascii"),
        "dtype": array.dtype.str,
        "shape": list(array.shape),
    }


_DTYPES_BY_STR = {np.dtype(t).str: np.dtype(t) for t in _ARRAY_DTYPES.values()}


def decode(data: Any, *, allow_expr: bool = False, writable: bool = True, _depth: int = 0) -> Any:
    """JSON structure -> plain data, validating every level. Raises :class:`WireError`.

    Arrays come back as fresh, writable ``numpy.ndarray`` of a whitelisted dtype (a check may
    change a returned array in place; ``writable=False`` makes them read-only); numbers as
    Python ``int``/``float``/``complex``. Expressions are returned as :class:`Expr` only when
    ``allow_expr`` (the kernel side evaluates them); results from a student never contain them.
    """
    if _depth > MAX_DEPTH:
        raise WireError("malformed value: nested too deeply")
    if data is None or type(data) is bool or type(data) is str:
        return data
    if type(data) is not dict or len(data) not in (1, 3):
        raise WireError(f"malformed value: {str(data)[:80]}")
    if len(data) == 3:
        if set(data) != {"array", "dtype", "shape"}:
            raise WireError("malformed array")
        dtype = _DTYPES_BY_STR.get(data["dtype"])
        shape = data["shape"]
        if dtype is None or type(shape) is not list or not all(type(n) is int and n >= 0 for n in shape):
            raise WireError("malformed array header")
        raw = base64.b64decode(data["array"], validate=True)
        if len(raw) != dtype.itemsize * math.prod(shape):
            raise WireError("malformed array: size does not match its shape")
        array = np.frombuffer(raw, dtype=dtype).reshape(shape).copy()
        array.flags.writeable = writable
        return array
    ((tag, value),) = data.items()
    if tag == "int" and type(value) is str:
        return int(value)
    if tag == "float" and type(value) is str:
        return float(value)
    if tag == "complex" and type(value) is list and len(value) == 2:
        return complex(float(value[0]), float(value[1]))
    if tag in ("list", "tuple") and type(value) is list:
        items = [decode(item, allow_expr=allow_expr, writable=writable, _depth=_depth + 1) for item in value]
        return items if tag == "list" else tuple(items)
    if tag == "dict" and type(value) is dict:
        return {str(k): decode(v, allow_expr=allow_expr, writable=writable, _depth=_depth + 1) for k, v in value.items()}
    if tag == "expr" and type(value) is str and allow_expr:
        return Expr(value)
    raise WireError(f"malformed value with tag {tag!r}")


def dumps(obj: Any) -> str:
    return json.dumps(encode(obj), separators=(",", ":"))


def loads(text: str, *, allow_expr: bool = False) -> Any:
    try:
        return decode(json.loads(text), allow_expr=allow_expr)
    except WireError:
        raise
    except (TypeError, ValueError, RecursionError) as exc:  # bad JSON, bad base64, huge ints
        raise WireError(f"malformed message: {exc}") from exc
