"""Executing notebooks headless: the course's main job (``course build``) and its tests."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import nbformat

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
    """Run a notebook top to bottom in a fresh kernel, in its own folder, with stock nbconvert
    (``ExecutePreprocessor``, what ``jupyter nbconvert --execute`` runs).

    The run happens in a child process that leaves with ``os._exit`` once the executed notebook is
    written, so nothing of the kernel's teardown can hold up the caller. The notebooks build their
    interactive figures with :mod:`course.widgets` (no ``Output`` widget), so stock runners do not
    stall on them (jupyter/nbclient#312); :func:`longest_wait` shows a stall if one comes back.
    """
    path = Path(path)
    read(path)  # a missing file or one that is not a notebook: say so before starting a kernel
    # The kernel's own inline backend renders the figures; an inherited MPLBACKEND (say "agg" from
    # a headless shell) would silently drop every one of them.
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    with tempfile.TemporaryDirectory(prefix="course-run-") as tmp:
        out = Path(tmp) / "executed.ipynb"
        done = subprocess.run([sys.executable, "-m", "course.notebooks", str(path), str(out), str(timeout), kernel_name],
                              env=env, capture_output=True, text=True)
        failure = Path(tmp) / "failure"
        if failure.exists():
            raise NotebookError(f"{path.name}: {failure.read_text()}")
        if done.returncode != 0 or not out.exists():
            raise RuntimeError(f"{path.name} failed to execute:\n{done.stderr[-4000:]}")
        seconds = float((Path(tmp) / "seconds").read_text())
        return Executed(path, nbformat.read(out, as_version=4), seconds)


def read(path: Path):
    """The notebook at ``path``, or a :class:`NotebookError` saying why it cannot be read."""
    if not path.is_file():
        raise NotebookError(f"no such notebook: {path}" if not path.exists() else f"{path} is not a file")
    try:
        return nbformat.read(path, as_version=4)
    except Exception as exc:  # noqa: BLE001 - JSON, schema or encoding errors: one line for each
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise NotebookError(f"{path} is not a Jupyter notebook ({reason[:200]})") from None


_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")


def _one_line(text: str, limit: int = 300) -> str:
    line = " ".join(_ANSI.sub("", str(text)).split())
    return line if len(line) <= limit else line[: limit - 1] + "…"


def longest_wait(nb) -> float:
    """The longest time, in seconds of the kernel's clock, between a code cell's execute reply and the
    start of the next code cell: the time the runner took to notice the reply. Milliseconds normally;
    a runner that misses the reply (jupyter/nbclient#312: after ``interact`` cells) waits a whole cell
    timeout. Needs the timings nbclient records in each cell's ``metadata.execution``."""
    from datetime import datetime

    def when(cell, key):
        stamp = cell.get("metadata", {}).get("execution", {}).get(key)
        return datetime.fromisoformat(stamp.replace("Z", "+00:00")) if stamp else None

    code = [c for c in nb.cells if c.cell_type == "code" and c.source.strip()]
    waits = [(when(b, "iopub.execute_input") - when(a, "shell.execute_reply")).total_seconds()
             for a, b in zip(code, code[1:]) if when(a, "shell.execute_reply") and when(b, "iopub.execute_input")]
    if len(code) > 1 and not waits:
        raise ValueError("no execution timings in this notebook (run it with nbclient's record_timing=True)")
    return max(waits, default=0.0)


def _execute_here(path: Path, out: Path, timeout: float, kernel_name: str) -> None:
    from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError
    from nbconvert.preprocessors import ExecutePreprocessor

    nb = nbformat.read(path, as_version=4)
    started = time.monotonic()
    current = {}

    def cell_started(cell, cell_index, **_):
        current.update(index=cell_index, first=(cell.source.strip().splitlines() or [""])[0])

    # No IPython history: concurrent kernels would share (and lock) one sqlite file for nothing.
    # shutdown_kernel="immediate": every output is in by then; a graceful shutdown sometimes waited 3 s
    # for the kernel before terminating it.
    runner = ExecutePreprocessor(timeout=timeout, kernel_name=kernel_name, extra_arguments=["--HistoryManager.enabled=False"],
                                 shutdown_kernel="immediate", on_cell_start=cell_started)
    try:
        runner.preprocess(nb, {"metadata": {"path": str(path.parent)}})
    except (CellExecutionError, CellTimeoutError, DeadKernelError) as exc:
        where = f"cell {current.get('index', '?')} ({_one_line(current.get('first', ''), 60)})"
        if isinstance(exc, CellExecutionError):
            why = f"raised {exc.ename}: {_one_line(exc.evalue)}"
        elif isinstance(exc, CellTimeoutError):
            why = f"did not finish within {timeout:g} s"
        else:
            why = "killed the kernel"
        (out.parent / "failure").write_text(f"{where} {why}")
        raise
    (out.parent / "seconds").write_text(repr(time.monotonic() - started))
    nbformat.write(nb, out)


class NotebookError(RuntimeError):
    """A notebook could not be run or built; the message says which and why, on one line."""


def build(paths: list[Path], out: Path, *, html: bool = True, exercises: list[Path] | None = None,
          jobs: int | None = None) -> list[Executed]:
    """Execute each notebook and write it to ``out`` (``.ipynb``); with ``html`` also its page
    (``.html``), the exercises (``out/exercises/``, rendered as students get them, not executed) and
    ``out/index.html``, the table of contents (course.site). Never writes over a source notebook.
    ``jobs`` notebooks run at once, each in its own kernel (default: the number of cores; a kernel
    computes on one core). A notebook that fails is reported on one line and the others are still
    built; then :class:`NotebookError` says which failed."""
    exercises = exercise_notebooks() if exercises is None else exercises
    targets = {out / p.name: p for p in paths} | ({out / "exercises" / e.name: e for e in exercises} if html else {})
    sources = {p.resolve() for p in [*paths, *exercises]}
    for target, source in targets.items():
        if target.resolve() in sources:
            raise NotebookError(f"--out {str(out)!r} would write {target} over the source notebook {source}; "
                                "choose another folder (the default is build/)")
    if out.exists() and not out.is_dir():
        raise NotebookError(f"--out {str(out)!r} is a file, expected a folder")
    out.mkdir(parents=True, exist_ok=True)
    from . import site

    offline = html and site.assets_or_cdn(out)
    done, failed = [], []

    def run(path: Path) -> Executed | NotebookError:
        try:
            return execute(path)
        except NotebookError as exc:
            return exc

    with ThreadPoolExecutor(max_workers=jobs or os.cpu_count() or 1) as pool:
        for path, result in zip(paths, pool.map(run, paths)):  # reported in the given order
            if isinstance(result, NotebookError):
                print(f"{path.name:<40} FAILED: {str(result).removeprefix(path.name + ': ')}", flush=True)
                failed.append(path)
                continue
            nbformat.write(result.notebook, out / path.name)
            if html:
                site.render(result.notebook, out / path.with_suffix(".html").name, site=out, offline=offline)
            figures = count_figures(result.notebook)
            print(f"{path.name:<40} {result.seconds:6.1f} s  {figures:3d} figures  -> {out / path.name}", flush=True)
            done.append(result)
    if html:
        for ex in exercises:
            nb = nbformat.read(ex, as_version=4)
            site.render(nb, out / "exercises" / ex.with_suffix(".html").name, site=out, offline=offline)
            nbformat.write(nb, out / "exercises" / ex.name)
        index = site.write_index(out, paths, exercises, offline=offline)
        print(f"{'table of contents':<40} {'':8}  {len(exercises):3d} exercises -> {index}", flush=True)
    if failed:
        raise NotebookError(f"{len(failed)} of {len(paths)} notebooks failed: {', '.join(p.name for p in failed)}")
    return done


def count_figures(nb) -> int:
    """The PNG figures among a notebook's outputs."""
    return sum(1 for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if "image/png" in o.get("data", {}))


def lecture_notebooks(root: Path = ROOT) -> list[Path]:
    return sorted(p for d in LECTURE_DIRS for p in (root / d).glob("*.ipynb"))


def exercise_notebooks(root: Path = ROOT) -> list[Path]:
    return sorted((root / "exercises").glob("*.ipynb"))


if __name__ == "__main__":
    try:
        _execute_here(Path(sys.argv[1]), Path(sys.argv[2]), float(sys.argv[3]), sys.argv[4])
    except BaseException:  # noqa: BLE001 - report, then leave without nbclient's teardown
        import traceback

        if not (Path(sys.argv[2]).parent / "failure").exists():  # a cell's own error is reported in one line
            traceback.print_exc()
        sys.stderr.flush()
        os._exit(1)
    sys.stdout.flush()
    os._exit(0)
