"""The numbers a notebook's prose quotes, computed in the notebook and read back by the tests.

A lecture notebook never types a measured number into its markdown. It computes the value in a code
cell and states it with :func:`claim`, which shows the sentence under the cell and records the
value, by name, in the cell's output (MIME type :data:`MIME`). The test suite executes the notebook
and asserts each recorded claim against independent truth (a closed form, a prediction made in the
same notebook, a band) with :func:`claims_of`:

>>> from course.claims import claim
>>> rate = claim("icp_rate", 0.96871, "ICP's measured rate is {value:.3f}.")  # doctest: +SKIP
ICP's measured rate is 0.969.

The rendered page shows the sentence (Markdown); ``claims_of(executed)["icp_rate"]`` is 0.96871.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

__all__ = ["MIME", "claim", "claims_of"]

MIME = "application/vnd.course.claims+json"


def _plain(value: Any) -> Any:
    """A JSON value for a number, bool, string or (nested) sequence of them; NaN/inf kept as strings."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else repr(v)
    if isinstance(value, str):
        return value
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    raise TypeError(f"a claim's value must be a number, bool, string or a sequence of them, got {type(value).__name__}")


def _restore(value: Any) -> Any:
    if isinstance(value, str) and value in ("nan", "inf", "-inf"):
        return float(value)
    if isinstance(value, list):
        return [_restore(v) for v in value]
    if isinstance(value, dict):
        return {k: _restore(v) for k, v in value.items()}
    return value


def claim(name: str, value: Any, text: str | None = None) -> Any:
    """Record ``value`` under ``name`` in this cell's output and show ``text.format(value=value)``
    (Markdown; ``text=None`` shows ``name = value``). Returns ``value`` unchanged, so a claim can be
    made where the value is computed: ``rate = claim("icp_rate", measured_rate(...), "...")``."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"a claim's name must be an identifier, got {name!r}")
    plain = _plain(value)
    shown = f"`{name}` = {value}" if text is None else text.format(value=value)
    from IPython.display import display

    display({MIME: {name: plain}, "text/markdown": shown, "text/plain": shown}, raw=True)
    return value


def claims_of(notebook) -> dict[str, Any]:
    """Every claim recorded in an executed notebook (an nbformat node), by name. A name recorded
    twice is an error: each claim is made once, where it is computed."""
    found: dict[str, Any] = {}
    for cell in notebook.cells:
        if cell.cell_type != "code":
            continue
        for out in cell.get("outputs", []):
            data = out.get("data", {}) if out.get("output_type") in ("display_data", "execute_result") else {}
            if MIME not in data:
                continue
            payload = data[MIME]
            if isinstance(payload, str):
                payload = json.loads(payload)
            for k, v in payload.items():
                if k in found:
                    raise ValueError(f"claim {k!r} is recorded twice in the notebook")
                found[k] = _restore(v)
    return found
