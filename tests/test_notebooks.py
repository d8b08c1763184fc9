"""Every lecture and solution notebook runs top to bottom in a fresh kernel; none is committed
with outputs."""

from __future__ import annotations

import subprocess
from pathlib import Path

import nbformat
import pytest

from course import notebooks

ROOT = Path(__file__).resolve().parents[1]

EXECUTED = sorted((ROOT / "notebooks").glob("*.ipynb")) + sorted((ROOT / "solutions").glob("*.ipynb"))


def _committed_notebooks():
    try:
        listed = subprocess.run(["git", "ls-files", "*.ipynb"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
        paths = [ROOT / p for p in listed]
    except (OSError, subprocess.CalledProcessError):
        paths = []
    return sorted(set(paths) | set(ROOT.glob("[nse]*/*.ipynb")))


@pytest.mark.parametrize("path", _committed_notebooks(), ids=lambda p: str(p.relative_to(ROOT)))
def test_committed_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    assert notebooks.outputs_of(nb) == [], f"{path.name}: strip outputs and execution counts before committing"


@pytest.mark.parametrize("path", EXECUTED, ids=lambda p: str(p.relative_to(ROOT)))
def test_executes_in_a_fresh_kernel(path, executed):
    # The per-cell timeout only guards against a hang; how long each notebook takes is what
    # `course build` prints (a timed assertion would fail on a loaded machine, not on slow code).
    result = executed(path)
    errors = [o for c in result.notebook.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
    if path.parent.name == "notebooks":
        assert notebooks.count_figures(result.notebook) > 0, f"{path.name} rendered no figures"


def test_outputs_are_detected():
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("1", execution_count=1)])
    assert notebooks.outputs_of(nb) == [0]


def test_sliced_waits_find_a_message_that_one_long_poll_misses():
    """The shell-channel fix (course.notebooks._Client): a poll that, like zmq's asyncio poll after a
    send on the same socket, does not wake for a message arriving while it waits, is re-polled in
    short slices, so the message is picked up by the next slice rather than at the deadline."""
    import asyncio
    import time
    from queue import Empty

    arrives = time.monotonic() + 0.3
    waits: list[float] = []

    async def deaf_get_msg(timeout=None):
        waits.append(timeout)
        if time.monotonic() >= arrives:
            return {"msg_type": "execute_reply"}
        await asyncio.sleep(timeout)  # misses the arrival
        raise Empty

    sliced = notebooks.sliced_waits(deaf_get_msg, step=0.05)
    assert asyncio.run(sliced(timeout=30.0)) == {"msg_type": "execute_reply"}
    assert all(w <= 0.05 for w in waits) and sum(waits) < 30.0 / 2  # one poll would have waited 30 s

    waits.clear()
    arrives = float("inf")
    with pytest.raises(Empty):
        asyncio.run(sliced(timeout=0.2))
    assert all(w <= 0.05 for w in waits) and sum(waits) <= 0.2 + 1e-9  # the deadline is kept
