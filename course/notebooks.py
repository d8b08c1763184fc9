"""Executing notebooks headless: the course's main job (``course build``) and its tests."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from queue import Empty

import nbformat
from nbclient import NotebookClient

from . import checkout

ROOT = checkout() or Path.cwd()
LECTURE_DIRS = ("notebooks",)


@dataclass
class Executed:
    path: Path
    notebook: nbformat.NotebookNode
    seconds: float


def outputs_of(nb) -> list[int]:
    """Indices of code cells that carry outputs or an execution count (committed notebooks must not)."""
    return [i for i, c in enumerate(nb.cells) if c.cell_type == "code" and (c.get("outputs") or c.get("execution_count"))]


def execute(path: str | Path, *, timeout: float = 300.0, kernel_name: str = "python3") -> Executed:
    """Run a notebook top to bottom in a fresh kernel, in its own folder (nbclient).

    The run happens in a child process that leaves with ``os._exit`` once the executed notebook is
    written, so nothing of nbclient's teardown can hold up the caller. The stalls of a whole cell
    timeout that first led to this (seen under pytest and in ``course build``) came from the shell
    channel's missed replies after ``interact`` cells, fixed in :class:`_Client`.
    """
    path = Path(path)
    # The kernel's own inline backend renders the figures; an inherited MPLBACKEND (say "agg" from
    # a headless shell) would silently drop every one of them.
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    with tempfile.TemporaryDirectory(prefix="course-run-") as tmp:
        out = Path(tmp) / "executed.ipynb"
        done = subprocess.run([sys.executable, "-m", "course.notebooks", str(path), str(out), str(timeout), kernel_name],
                              env=env, capture_output=True, text=True)
        if done.returncode != 0 or not out.exists():
            raise RuntimeError(f"{path.name} failed to execute:\n{done.stderr[-4000:]}")
        seconds = float((Path(tmp) / "seconds").read_text())
        return Executed(path, nbformat.read(out, as_version=4), seconds)


def sliced_waits(get_msg, step: float = 0.2):
    """Wrap an async ``get_msg(timeout)`` so that it waits in polls of at most ``step`` seconds up to
    the same deadline (``timeout=None``: for ever), instead of in one poll."""

    async def get_msg_sliced(timeout: float | None = None):
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            wait = step if deadline is None else max(0.0, min(step, deadline - time.monotonic()))
            try:
                return await get_msg(timeout=wait)
            except Empty:
                if deadline is not None and time.monotonic() >= deadline:
                    raise

    return get_msg_sliced


class _Client(NotebookClient):
    """nbclient's NotebookClient, waiting for shell replies in short polls.

    For an ipywidgets Output widget (``interact`` uses one) nbclient answers the kernel's comm
    messages on the shell socket while it awaits the cell's execute reply on that same socket, and
    zmq's asyncio poll can then miss the reply until the whole cell timeout has passed, with no error
    (jupyter/nbclient#312). Measured here: 5 of 12 runs of notebook 01 stalled for exactly the
    timeout after its ``interact`` cell (300 s in ``course build``). Polling again every 0.2 s finds
    the reply at once: 0 of 28 stalled.
    """

    async def async_start_new_kernel_client(self):
        kc = await super().async_start_new_kernel_client()
        kc.shell_channel.get_msg = sliced_waits(kc.shell_channel.get_msg)
        return kc


def _execute_here(path: Path, out: Path, timeout: float, kernel_name: str) -> None:
    nb = nbformat.read(path, as_version=4)
    started = time.monotonic()
    # No IPython history: concurrent kernels would share (and lock) one sqlite file for nothing.
    # shutdown_kernel="immediate": every output is in by then; a graceful shutdown sometimes waited 3 s
    # for the kernel before terminating it.
    client = _Client(nb, timeout=timeout, kernel_name=kernel_name, resources={"metadata": {"path": str(path.parent)}},
                     extra_arguments=["--HistoryManager.enabled=False"], shutdown_kernel="immediate")
    client.execute()
    (out.parent / "seconds").write_text(repr(time.monotonic() - started))
    nbformat.write(nb, out)


def build(paths: list[Path], out: Path, *, html: bool = True) -> list[Executed]:
    """Execute each notebook and write it, rendered, to ``out`` (``.ipynb`` and ``.html``)."""
    out.mkdir(parents=True, exist_ok=True)
    done = []
    for path in paths:
        result = execute(path)
        nbformat.write(result.notebook, out / path.name)
        if html:
            from nbconvert import HTMLExporter

            body, _ = HTMLExporter().from_notebook_node(result.notebook)
            (out / path.with_suffix(".html").name).write_text(body)
        figures = count_figures(result.notebook)
        print(f"{path.name:<40} {result.seconds:6.1f} s  {figures:3d} figures  -> {out / path.name}", flush=True)
        done.append(result)
    return done


def count_figures(nb) -> int:
    """The PNG figures among a notebook's outputs."""
    return sum(1 for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if "image/png" in o.get("data", {}))


def lecture_notebooks(root: Path = ROOT) -> list[Path]:
    return sorted(p for d in LECTURE_DIRS for p in (root / d).glob("*.ipynb"))


if __name__ == "__main__":
    try:
        _execute_here(Path(sys.argv[1]), Path(sys.argv[2]), float(sys.argv[3]), sys.argv[4])
    except BaseException:  # noqa: BLE001 - report, then leave without nbclient's teardown
        import traceback

        traceback.print_exc()
        sys.stderr.flush()
        os._exit(1)
    sys.stdout.flush()
    os._exit(0)
