"""The course in JupyterLab, as a student uses it: every lecture notebook runs with Run All, its
widgets render and redraw; an exercise filled in through the browser passes its self-check.

Run alone: ``.venv/bin/python -m pytest tests/browser`` (needs Debian's chromium: ``apt-get install chromium``).
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[2]
LECTURES = sorted((ROOT / "notebooks").glob("*.ipynb"))  # discovered: a new notebook is covered as it lands
EXERCISE = "01_squared_distance.ipynb"
EXPLORE = re.compile(r"^explore\(", re.M)  # a cell that shows a course.widgets.explore figure


def _errors(nb) -> list[str]:
    return [f"cell {i}: {o.ename}: {o.evalue}" for i, c in enumerate(nb.cells) if c.cell_type == "code"
            for o in c.get("outputs", []) if o.output_type == "error"]


def _not_run(nb) -> list[int]:
    return [i for i, c in enumerate(nb.cells) if c.cell_type == "code" and c.source.strip() and not c.execution_count]


@pytest.mark.parametrize("path", LECTURES, ids=lambda p: p.stem)
def test_lecture_runs_and_its_controls_redraw(jlab, path):
    source = nbformat.read(path, as_version=4)
    explorers = sum(bool(EXPLORE.search(c.source)) for c in source.cells if c.cell_type == "code")
    assert explorers, f"{path.name} has no explore(...) cell: nothing for a student to move"

    jlab.open(f"notebooks/{path.name}")
    jlab.run_all(timeout=600)
    saved = jlab.saved()
    assert not _errors(saved), _errors(saved)
    assert not _not_run(saved), f"cells never ran: {_not_run(saved)}"

    jlab.wait_widgets_rendered()
    page = jlab.page
    boxes = page.locator(".course-explorer")
    assert boxes.count() == explorers, f"{boxes.count()} interactive figures rendered, {explorers} expected"
    for k in range(explorers):
        img = boxes.nth(k).locator("img.course-figure, .course-figure img, img").first
        assert img.evaluate("i => i.complete && i.naturalWidth > 0"), f"figure {k} shows no image"

    # One keyboard step on the first slider: one clean update (a drag would queue several).
    box = boxes.first
    img = box.locator("img").first
    before = jlab.image_digest(img)
    readout = box.locator(".widget-readout").first
    old_value = readout.inner_text()
    handle = box.locator(".noUi-handle").first
    handle.focus()
    page.keyboard.press("ArrowRight")
    deadline = time.monotonic() + 120
    while True:  # the new image arrives once the kernel has drawn it (seconds: NB06 ~10 s)
        jlab.wait_idle(timeout=120, quiet=1.0)
        if jlab.image_digest(img) != before:
            break
        assert time.monotonic() < deadline, "the figure did not change after the slider moved"
        time.sleep(0.5)
    assert readout.inner_text() != old_value, "the slider did not move"
    assert box.locator(".course-status").inner_text().strip() == "", box.locator(".course-status").inner_text()
    assert not page.console.errors, page.console.errors


def _solutions_by_id(path: Path) -> dict[str, str]:
    nb = nbformat.read(path, as_version=4)
    out = {}
    for c in nb.cells:
        meta = c.metadata.get("nbgrader", {})
        if meta.get("solution") and c.cell_type == "code":
            lines = [ln for ln in c.source.splitlines() if ln.strip() not in ("### BEGIN SOLUTION", "### END SOLUTION")]
            out[meta["grade_id"]] = "\n".join(lines)
    return out


def test_an_exercise_filled_in_through_the_browser_passes_its_self_check(jlab):
    """Exercise 01, answered with the instructor's solution cells (read from solutions/, so the test
    follows the exercise when it is rewritten): every visible check cell reports all its checks passed."""
    exercise = nbformat.read(ROOT / "exercises" / EXERCISE, as_version=4)
    answers = _solutions_by_id(ROOT / "solutions" / EXERCISE)
    # code cells only: a written answer (a manually graded markdown cell) is neither typed nor checked here
    answer_cells = [(i, c.metadata["nbgrader"]["grade_id"]) for i, c in enumerate(exercise.cells)
                    if c.cell_type == "code" and c.metadata.get("nbgrader", {}).get("solution")]
    checks = {i: len(re.findall(r"^def test_", c.source, re.M)) for i, c in enumerate(exercise.cells)
              if c.cell_type == "code" and c.metadata.get("nbgrader", {}).get("grade")}
    assert answer_cells and checks and all(gid in answers for _, gid in answer_cells)

    jlab.open(f"exercises/{EXERCISE}")
    for index, grade_id in answer_cells:
        jlab.type_into_cell(index, answers[grade_id])
    jlab.run_all(timeout=300)
    saved = jlab.saved()
    typed = {i: saved.cells[i].source for i, _ in answer_cells}
    assert all(typed[i].strip() == answers[g].strip() for i, g in answer_cells), "the editor changed the typed answers"
    assert not _errors(saved), _errors(saved)
    cells = jlab.page.locator(jlab.CELL)
    for index, n in checks.items():
        shown = cells.nth(index).locator(".jp-OutputArea").inner_text()
        assert f"All {n} checks passed." in shown, f"cell {index}: {shown[-500:]}"
    assert not jlab.page.console.errors, jlab.page.console.errors
