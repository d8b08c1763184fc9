"""Every lecture and solution notebook runs top to bottom in a fresh kernel, with stock nbconvert and
with nbmake, without a stall; none is committed with outputs."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from course import notebooks

ROOT = Path(__file__).resolve().parents[1]

LECTURES = notebooks.lecture_notebooks(ROOT)
EXECUTED = LECTURES + sorted((ROOT / "solutions").glob("*.ipynb"))
# A runner that misses an execute reply (jupyter/nbclient#312) waits a whole cell timeout (60 s and more)
# before the next cell starts; a runner that works takes milliseconds. Half a minute tells them apart
# on any machine.
STALL = 30.0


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
    assert notebooks.longest_wait(result.notebook) < STALL, f"{path.name}: the runner stalled between two cells"
    if path.parent.name == "notebooks":
        assert notebooks.count_figures(result.notebook) > 0, f"{path.name} rendered no figures"


def test_outputs_are_detected():
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("1", execution_count=1)])
    assert notebooks.outputs_of(nb) == [0]


# What makes stock runners stall: an ipywidgets Output widget (``interact``, ``interactive``,
# ``interactive_output`` and ``widgets.Output`` all make one). course.widgets.explore draws without one.
STALLING = re.compile(r"\b(interact|interactive|interact_manual|interactive_output)\s*\(|@\s*(widgets\.)?interact|\bOutput\s*\(")


@pytest.mark.parametrize("path", _committed_notebooks(), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_output_widgets(path):
    nb = nbformat.read(path, as_version=4)
    found = [i for i, c in enumerate(nb.cells) if c.cell_type == "code" and STALLING.search(c.source)]
    assert not found, (f"{path.name}, cells {found}: interact/Output widgets stall nbconvert and nbmake "
                       "(jupyter/nbclient#312); build the figure with course.widgets.explore")


def test_the_stall_pattern_is_recognised():
    for stalls in ("interact(show, b=(0, 1))", "@widgets.interact(x=1)\ndef f(x): pass", "out = widgets.Output()",
                   "w = interactive(f, x=1)"):
        assert STALLING.search(stalls), stalls
    for fine in ("explore(show, b=(0, 1))", "interactive_figure = 1", "# interact with the figure"):
        assert not STALLING.search(fine), fine


def test_nbmake_runs_every_lecture_notebook_without_a_stall(tmp_path):
    """pytest's nbmake plugin on a copy of the lecture notebooks; ``--overwrite`` keeps the executed
    copies, whose timings show any stall. (The execution test above is the stock nbconvert run:
    course.notebooks.execute is nbconvert's ExecutePreprocessor.) The cell timeout is a generous 300 s,
    as in the execution test: a cell of a loaded CI machine may need more than a minute, while a stall
    shows whatever the timeout, as a wait of all of it. ``bash scripts/stock-runs`` runs both tools
    with 60 s, ten times each."""
    copies = []
    for path in LECTURES:
        shutil.copy(path, tmp_path / path.name)
        copies.append(tmp_path / path.name)
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--nbmake", "--nbmake-timeout=300",
                           "--overwrite", *map(str, copies)], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert f"{len(copies)} passed" in done.stdout
    for copy in copies:
        wait = notebooks.longest_wait(nbformat.read(copy, as_version=4))
        assert wait < STALL, f"{copy.name}: nbmake waited {wait:.0f} s between two cells"


def test_longest_wait_reads_the_gap_between_a_reply_and_the_next_cell():
    def cell(start, reply):
        return nbformat.v4.new_code_cell("1", metadata={"execution": {
            "iopub.execute_input": f"2026-01-01T00:00:{start:06.3f}Z", "shell.execute_reply": f"2026-01-01T00:00:{reply:06.3f}Z"}})

    nb = nbformat.v4.new_notebook(cells=[cell(0, 1), nbformat.v4.new_markdown_cell("x"), cell(1.25, 2), cell(47, 48)])
    assert notebooks.longest_wait(nb) == pytest.approx(45.0)  # the third cell started 45 s after the second's reply
    with pytest.raises(ValueError, match="no execution timings"):
        notebooks.longest_wait(nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("1"), nbformat.v4.new_code_cell("2")]))


def _course_build(*args, cwd):
    return subprocess.run([sys.executable, "-m", "course", "build", *args], cwd=cwd, capture_output=True, text=True)


@pytest.mark.parametrize("case", ["missing", "not json", "empty out", "out is a file", "out over the source", "no jobs",
                                  "failing cell"])
def test_course_build_answers_bad_input_with_one_line_and_keeps_sources(tmp_path, case):
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("x = 1"), nbformat.v4.new_code_cell("1 / 0")])
    source = tmp_path / "lecture.ipynb"
    nbformat.write(nb, source)
    original = source.read_bytes()
    args, expected = {
        "missing": (["nope.ipynb"], "no such notebook: nope.ipynb"),
        "not json": (["broken.ipynb"], "broken.ipynb is not a Jupyter notebook"),
        "empty out": (["lecture.ipynb", "--out", ""], "--out is empty"),
        "out is a file": (["lecture.ipynb", "--out", "lecture.ipynb", "--no-html"], "is a file, expected a folder"),
        "out over the source": (["lecture.ipynb", "--out", ".", "--no-html"], "over the source notebook"),
        "no jobs": (["lecture.ipynb", "--jobs", "0"], "argument --jobs: expected at least 1, got '0'"),
        "failing cell": (["lecture.ipynb", "--out", "out", "--no-html"], "1 of 1 notebooks failed: lecture.ipynb"),
    }[case]
    (tmp_path / "broken.ipynb").write_text("{not json")
    done = _course_build(*args, cwd=tmp_path)
    assert done.returncode == (2 if case == "no jobs" else 1)  # 2: a usage error, as argparse has it
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("course build: ") and expected in lines[0], done.stderr
    assert "Traceback" not in done.stdout + done.stderr and "\x1b[" not in done.stdout + done.stderr
    assert source.read_bytes() == original
    if case == "failing cell":  # the failing cell, said once, on one line
        assert "FAILED: cell 1 (1 / 0) raised ZeroDivisionError: division by zero" in done.stdout


def test_course_build_with_two_jobs_builds_and_reports_every_notebook_in_order(tmp_path):
    """``--jobs 2`` (two kernels at a time): every notebook is still written and reported, in the
    order given, and a failing one is named while the others are built."""
    names = ["c_slow", "a_fails", "b_fast"]
    sources = {"c_slow": "import time; time.sleep(2); x = 3", "a_fails": "1 / 0", "b_fast": "x = 1"}
    for name in names:
        nbformat.write(nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(sources[name])]), tmp_path / f"{name}.ipynb")
    done = _course_build(*[f"{n}.ipynb" for n in names], "--out", "out", "--no-html", "--jobs", "2", cwd=tmp_path)
    assert done.returncode == 1 and "1 of 3 notebooks failed: a_fails.ipynb" in done.stderr, done.stderr
    reported = [line.split()[0] for line in done.stdout.splitlines() if line.strip()]
    assert reported == [f"{n}.ipynb" for n in names], done.stdout
    assert sorted(p.name for p in (tmp_path / "out").glob("*.ipynb")) == ["b_fast.ipynb", "c_slow.ipynb"]
