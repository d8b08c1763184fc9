"""``course grade``: grade submissions against the instructor's grade cells, always to the end.

The checks that count are the grade cells of the *source* notebook (``solutions/NAME.ipynb`` for
the instructor, the released ``exercises/NAME.ipynb`` for a student's self-check), matched by
``grade_id``; the submission's own copies of test cells are never run. Locked cells also come from
the source. Each submission is graded in a worker process (:mod:`course.grading.worker`) under a
whole-notebook time limit, its kernel in a sandbox (:mod:`course.grading.isolation`).

A grade is never a crash: every text that comes from a submission is escaped
(:func:`course.grading.wire.printable`) before it reaches a report, a terminal or a file. A crash is
never a grade: when the kernel cannot be started (after retries) or the worker fails, the report
says "could not grade" (:attr:`GradeReport.error`) and holds no score.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from .. import checkout
from . import format as fmt
from . import isolation
from .sandbox import _within
from .text import printable

DEFAULT_CELL_TIMEOUT = 30.0
DEFAULT_TIMEOUT = 300.0
DEFAULT_MEMORY = 4 * 2**30
MANUAL = "to be graded by hand"


class GradingError(Exception):
    """The grader could not grade: no such file, not a notebook, no such exercise, a bad source."""


# -- reports -----------------------------------------------------------------------------------
@dataclass
class Check:
    name: str
    passed: bool
    reason: str = ""
    hidden: bool = False
    points: float | None = None  # its own points (partial credit), None when the question is all-or-nothing
    visibility: str = "visible"


@dataclass
class Question:
    """An autograded question (one grade cell)."""

    grade_id: str
    max_points: float
    checks: list[Check] = field(default_factory=list)
    problem: str = ""  # why the question could not be checked at all
    remarks: list[str] = field(default_factory=list)  # what the submission did to its cells

    @property
    def partial(self) -> bool:
        return any(c.points is not None for c in self.checks)

    @property
    def passed(self) -> bool:
        return not self.problem and bool(self.checks) and all(c.passed for c in self.checks)

    @property
    def points(self) -> float:
        if self.problem:
            return 0.0
        if self.partial:
            return float(sum(c.points or 0.0 for c in self.checks if c.passed))
        return self.max_points if self.passed else 0.0

    @property
    def reasons(self) -> list[str]:
        """Why points were lost, the cause first: a question that could not be checked, then what
        the submission did to its cells (a SyntaxError in the answer cell, an answer written into
        the test cell), then the failed checks (which that cause made fail)."""
        found = [f"{c.name}: {c.reason}" for c in self.checks if not c.passed]
        extra = self.remarks if not self.passed else []
        return ([self.problem] if self.problem else []) + extra + found


@dataclass
class ManualAnswer:
    """A manually graded answer: pending, with its points, outside the automatic score."""

    grade_id: str
    max_points: float
    answer: str  # the submission's text (escaped), "" when missing
    status: str  # "answered", "not answered" (still the stub) or "missing" (the cell was deleted)


@dataclass
class GradeReport:
    submission: str
    exercise: str
    questions: list[Question]
    notes: list[str]
    seconds: float
    student: str = ""
    manual: list[ManualAnswer] = field(default_factory=list)
    graded_at: str = ""
    error: str | None = None  # "could not grade": the reason (then no score)
    visible_only: bool = False

    @property
    def graded(self) -> bool:
        return self.error is None

    @property
    def score(self) -> float:
        return sum(q.points for q in self.questions)

    @property
    def max_score(self) -> float:
        return sum(q.max_points for q in self.questions)

    @property
    def pending_points(self) -> float:
        return sum(m.max_points for m in self.manual)

    def gradescope(self) -> dict:
        """Gradescope's autograder ``results.json``.

        Graded: the automatic score; every check an entry with its visibility (hidden checks'
        details "after_published" unless the grade cell says otherwise); a partial-credit
        question's checks carry their own points, an all-or-nothing question one entry with its
        points, as visible as its least visible check, and its visible checks informational
        entries (status only); manually graded answers informational entries, pending, with their
        points. Could not grade: no score and no tests, only the reason (Gradescope's spec allows
        no result without either, so the submission is not recorded as graded)."""
        if not self.graded:
            return {"output": f"Could not grade this submission: {self.error}. This is not a score; "
                              "it needs to be graded again.",
                    "output_format": "text", "extra_data": {"could_not_grade": True, "reason": self.error}}
        tests = []
        for q in self.questions:
            if q.partial:
                for c in q.checks:
                    points = c.points or 0.0
                    tests.append({"name": f"{q.grade_id}: {c.name}", "score": points if c.passed and not q.problem else 0.0,
                                  "max_score": points, "status": "passed" if c.passed and not q.problem else "failed",
                                  "output": "\n".join([*q.remarks, c.reason]) if c.reason else ("passed" if not q.problem else q.problem),
                                  "visibility": c.visibility})
                continue
            visibility = max((c.visibility for c in q.checks), key=fmt.VISIBILITIES.index, default="visible")
            tests.append({"name": f"{q.grade_id} (all checks must pass)", "score": q.points, "max_score": q.max_points,
                          "status": "passed" if q.passed else "failed",
                          "output": "all checks passed" if q.passed else "\n".join(q.reasons), "visibility": visibility})
            if visibility != "visible":
                for c in q.checks:
                    if c.visibility == "visible":
                        tests.append({"name": f"{q.grade_id}: {c.name}", "status": "passed" if c.passed else "failed",
                                      "output": c.reason or "passed", "visibility": "visible"})
        for m in self.manual:
            tests.append({"name": f"{m.grade_id} ({MANUAL}, {m.max_points:g} points)",
                          "output": f"{MANUAL}: {m.max_points:g} points ({m.status})" + (f"\n\n{m.answer[:4000]}" if m.answer else ""),
                          "visibility": "visible", "extra_data": {"pending": True, "points": m.max_points}})
        summary = f"exercise {self.exercise}: {self.score:g} / {self.max_score:g} points"
        if self.manual:
            summary += f", and {self.pending_points:g} points {MANUAL}"
        return {
            "score": self.score,
            "execution_time": round(self.seconds, 2),
            "output": "\n".join([summary] + self.notes),
            "output_format": "text",
            "stdout_visibility": "hidden",
            "tests": tests,
            "extra_data": {"exercise": self.exercise, "max_score": self.max_score,
                           "pending_manual_points": self.pending_points, "graded_at": self.graded_at},
        }

    def text(self) -> str:
        who = f"{self.student}: " if self.student and self.student != Path(self.submission).stem else ""
        head = f"{who}{printable(self.submission)} ({self.exercise})"
        if not self.graded:
            return f"{head}: could not grade: {self.error}  [{self.seconds:.1f} s]"
        pending = f", {self.pending_points:g} more {MANUAL}" if self.manual else ""
        scope = " from the visible checks" if self.visible_only else ""
        lines = [f"{head}: {self.score:g} / {self.max_score:g} points{scope}{pending}  [{self.seconds:.1f} s]"]
        for q in self.questions:
            lines.append(f"  {q.grade_id:<28} {q.points:>5g} / {q.max_points:g}")
            lines.extend(f"      - {reason}".replace("\n", "\n        ") for reason in q.reasons)
        for m in self.manual:
            lines.append(f"  {m.grade_id:<28} pending: {m.max_points:g} points {MANUAL} ({m.status})")
        lines.extend(f"  note: {note}" for note in self.notes)
        if self.visible_only:
            lines.append("  Hidden checks also run when your work is graded: these points are not your grade.")
        return "\n".join(lines)


# -- what is run -------------------------------------------------------------------------------
def default_dir(name: str) -> Path | None:
    """``solutions/`` or ``exercises/`` of the course checkout ($COURSE_SOLUTIONS, $COURSE_EXERCISES
    override it); None when the course is installed without a checkout and nothing is set."""
    if os.environ.get(f"COURSE_{name.upper()}"):
        return Path(os.environ[f"COURSE_{name.upper()}"])
    root = checkout()
    return root / name if root is not None else None


def read_notebook(path: Path) -> dict:
    path = Path(path)
    if path.is_dir():
        raise GradingError(f"{printable(path)}: a folder, not a notebook")
    if not path.is_file():
        raise GradingError(f"{printable(path)}: no such file")
    try:
        return fmt.read_notebook(path)
    except (OSError, ValueError) as exc:
        raise GradingError(f"{printable(path)}: not a Jupyter notebook ({printable(exc, 200)})") from None


def read_sources(source_dir: Path | None) -> dict:
    """Every exercise source in ``source_dir``, by name, read and validated once (for a whole class).
    Released exercises (``course check`` grades with their visible checks) are sources too."""
    if source_dir is None:
        raise GradingError("no exercise sources: pass --source FOLDER (or run from the course's checkout)")
    source_dir = Path(source_dir)
    if not source_dir.is_dir():
        raise GradingError(f"{printable(source_dir)}: no such folder of exercise sources")
    out = {}
    for p in sorted(source_dir.glob("*.ipynb")):
        nb = read_notebook(p)
        course_meta = nb["metadata"].get("course")
        released = isinstance(course_meta, dict) and course_meta.get("exercise") == p.stem
        try:
            fmt.validate_source(nb, p.stem, released=released)
        except fmt.FormatError as exc:
            raise GradingError(f"the exercise source is not valid: {exc}") from None
        out[p.stem] = nb
    if not out:
        raise GradingError(f"{printable(source_dir)}: holds no exercise sources (*.ipynb)")
    return out


def exercise_of(nb, path: Path, known: list[str], exercise: str | None = None, source_dir=None) -> str:
    """The exercise a submission answers: ``--exercise``, its metadata, or its file name."""
    known = sorted(known)
    if exercise:
        candidates = [exercise]
    else:
        course_meta = nb["metadata"].get("course") if isinstance(nb.get("metadata", {}).get("course"), dict) else {}
        claimed = course_meta.get("exercise") if isinstance(course_meta.get("exercise"), str) else None
        named = Path(path).stem
        if claimed in known and named in known and claimed != named:
            raise GradingError(f"{printable(path)}: the notebook says it is exercise {printable(claimed)!r} but is named "
                               f"{printable(named)!r}; pass --exercise to say which one to grade")
        candidates = [claimed, named]
    for name in candidates:
        if name in known:
            return name
    wanted = exercise or Path(path).stem
    raise GradingError(f"{printable(path)}: unknown exercise {printable(wanted)!r}; the exercises in "
                       f"{printable(source_dir)} are: {', '.join(known) or 'none'}")


def student_of(path: Path, known: list[str]) -> str:
    """Who handed the submission in: its folder's name when the file is named after an exercise
    (``alice/03_icp.ipynb``), else the file's name (``alice.ipynb``)."""
    path = Path(path)
    return printable(path.parent.name if path.stem in known and path.parent.name else path.stem, 100)


def program(submission, source) -> tuple[list[tuple[int, str | None, str]], dict[str, list[str]]]:
    """The code cells to execute, as (index in the submission, grade_id, code), and remarks on
    what the submission did to its cells, by grade_id. The submission's cells in its order, except:

    * grade cells are dropped (their checks come from the source and run in the grader); a cell
      that carries a grade cell's id but other code is dropped too, with a remark (it is not
      "not done yet": the student wrote in a test cell);
    * locked cells are the source's, whatever the submission made of them;
    * a solution or locked cell that the submission deleted is put back (a solution as its stub)
      after the source cell that precedes it.
    """
    source_cells = {fmt.grade_id(cell): cell for cell in source["cells"] if fmt.grade_id(cell)}
    order = list(source_cells)
    out: list[tuple[int, str | None, str]] = []
    placed: dict[str, int] = {}
    remarks: dict[str, list[str]] = {}
    for index, cell in enumerate(submission["cells"]):
        if cell.get("cell_type") != "code":
            continue
        gid = fmt.grade_id(cell)
        src = source_cells.get(gid)
        code = str(cell.get("source", ""))
        if src is not None and gid not in placed:
            if fmt.is_autograded(src):
                if code.strip() not in (src["source"].strip(), fmt.clear_hidden_tests(src["source"]).strip()):
                    answer = ", ".join(f"`{a}`" for a, q in _owners(source).items() if q == gid) or "the answer cell"
                    remarks.setdefault(gid, []).append(
                        f"error: cell {index} carries the id of the test cell `{gid}` but holds other code, which was not "
                        f"run (checks always come from the instructor's copy); if it holds your answer, move it into {answer}")
                continue
            placed[gid] = len(out)
            out.append((index, gid, src["source"] if fmt.is_locked(src) else code))
        else:
            out.append((index, None, code))
    # Put back what was deleted, after the nearest earlier source cell that is present.
    for position, gid in enumerate(order):
        src = source_cells[gid]
        if gid in placed or src["cell_type"] != "code" or fmt.is_autograded(src):
            continue
        if not (fmt.is_locked(src) or fmt.is_solution(src)):
            continue
        code = src["source"] if fmt.is_locked(src) else fmt.clear_solution(src["source"], "code")
        before = [placed[g] for g in order[:position] if g in placed]
        at = max(before) + 1 if before else 0
        out.insert(at, (-1, gid, code))
        placed = {g: (i + 1 if i >= at else i) for g, i in placed.items()}
        placed[gid] = at
    return out, remarks


def _locked_imports(cells, source) -> list[str]:
    """The modules that the locked cells among ``cells`` import at their top level (``import
    numpy``, ``from course.registration import Sphere``): those cells run as the instructor wrote
    them, whatever the submission did, so the kernel may import these modules while it waits for
    the grader to collect the checks (nothing a submission wrote is imported early)."""
    locked = {fmt.grade_id(c) for c in source["cells"]
              if c.get("cell_type") == "code" and fmt.is_locked(c) and not fmt.is_autograded(c)}
    return _imports(code for _, gid, code in cells if gid is not None and gid in locked)[:20]


def _imports(codes) -> list[str]:
    """The modules that ``codes`` import at their top level, in order, once each."""
    import ast

    found: list[str] = []
    for code in codes:
        try:
            tree = ast.parse("".join(code) if isinstance(code, list) else str(code))
        except (SyntaxError, ValueError):
            continue
        for node in tree.body:
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module else [])
            found.extend(n for n in names if n not in found)
    return found


def _without_demonstrations(submission, cells, graded: set[str]):
    """For the self-check (``course check``): ``cells`` without those that follow the submission's
    last grade cell (an exercise's "See it work" part, which grades nothing; in the notebook, too,
    each question's checks run before it). Cells put back from the source stay. Returns the cells
    and how many were left out."""
    last = max((i for i, c in enumerate(submission["cells"]) if fmt.grade_id(c) in graded), default=None)
    if last is None:
        return cells, 0
    kept = [c for c in cells if c[0] <= last]
    return kept, len(cells) - len(kept)


def _without_released_demonstrations(submission, cells, source, graded: set[str]):
    """For grading: ``cells`` without the exercise's own "See it work" cells as released (the code
    cells that follow the source's last grade cell), where they follow the submission's last grade
    cell unchanged, or are locked. They grade nothing: the checks call only the answers, and in the
    notebook each question's checks ran before them. Every cell the student wrote or changed runs."""
    last = max((i for i, c in enumerate(source["cells"]) if fmt.is_autograded(c)), default=None)
    mine = max((i for i, c in enumerate(submission["cells"]) if fmt.grade_id(c) in graded), default=None)
    if last is None or mine is None:
        return cells
    after = [c for c in source["cells"][last + 1:] if c.get("cell_type") == "code"]
    locked = {fmt.grade_id(c) for c in after if fmt.is_locked(c) and fmt.grade_id(c)}
    released = {str(c.get("source", "")).strip() for c in after if not fmt.grade_id(c)}
    return [c for c in cells if not (c[1] in locked or (c[0] > mine and c[1] is None and str(c[2]).strip() in released))]


def _answers(submission, manual: list[fmt.ManualQuestion]) -> list[ManualAnswer]:
    cells = {fmt.grade_id(c): c for c in reversed(submission["cells"]) if fmt.grade_id(c)}
    out = []
    for m in manual:
        cell = cells.get(m.grade_id)
        text = str(cell.get("source", "")).strip() if cell is not None else ""
        stub = (fmt.TEXT_STUB if m.cell_type == "markdown" else fmt.CODE_STUB).strip()
        status = "missing" if cell is None else ("not answered" if not text or text == stub else "answered")
        out.append(ManualAnswer(m.grade_id, m.points, printable(text, 20_000) if status == "answered" else "", status))
    return out


def _owners(source) -> dict[str, str]:
    """For each answer (solution) cell, the autograded question whose grade cell follows it."""
    owners, pending = {}, []
    for cell in source["cells"]:
        gid = fmt.grade_id(cell)
        if gid and fmt.is_solution(cell) and not fmt.is_manual(cell):
            pending.append(gid)
        elif gid and fmt.is_autograded(cell):
            owners.update((answer, gid) for answer in pending)
            pending = []
    return owners


def _hide(paths: list[Path], source_dir: Path) -> list[str]:
    """What the kernel must not see: the sources, the submissions' folders, the checkout's solutions
    and tests, except folders that hold what the kernel needs (the venv, the course).

    The list reaches every kernel's sandbox set-up, which the kernel can read back (its own
    environment): a class's folders (``class/alice``, ``class/bob``) are hidden as the one folder
    that holds them all, so that no kernel learns who else is in the class. (Not when that folder
    holds what the kernel needs or the grader's temp folder, where its scratch folder is made.)"""
    needed = isolation.needed_paths()
    root = checkout()
    parents = {Path(p).resolve().parent for p in paths}
    if len(parents) > 1:
        common = Path(os.path.commonpath([str(p) for p in parents]))
        temp = Path(tempfile.gettempdir()).resolve()
        if common != Path("/") and not any(_within(n, str(common)) for n in needed) and not _within(str(temp), str(common)):
            parents = {common}
    candidates = {Path(source_dir).resolve(), *parents}
    if root is not None:
        candidates |= {root / "solutions", root / "tests"}
    out = set()
    for path in candidates:
        if any(_within(n, str(path)) for n in needed):
            out.update(str(Path(p).resolve()) for p in paths if Path(p).resolve().parent == path)
        else:
            out.add(str(path))
    return sorted(out)


# -- grading -----------------------------------------------------------------------------------
def check_limits(cell_timeout: float, timeout: float, memory: float, jobs: int | None = None) -> None:
    """Refuse limits that would silently disable a cap or grade a correct answer 0 (NaN-proof)."""
    for name, value in (("cell timeout", cell_timeout), ("timeout", timeout)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise GradingError(f"the {name} must be a positive number of seconds, got {value!r}")
    if not (isinstance(memory, (int, float)) and math.isfinite(memory) and memory >= 256 * 2**20):
        raise GradingError(f"the memory limit must be at least 256 MiB (0.25 GiB), got {memory!r} bytes")
    if jobs is not None and not (isinstance(jobs, int) and jobs >= 1):
        raise GradingError(f"the number of jobs must be a whole number >= 1, got {jobs!r}")


def grade(
    path: str | Path,
    *,
    source_dir: str | Path | None = None,
    exercise: str | None = None,
    visible_only: bool = False,
    cell_timeout: float = DEFAULT_CELL_TIMEOUT,
    timeout: float = DEFAULT_TIMEOUT,
    memory: int = DEFAULT_MEMORY,
    sources: dict | None = None,
    plan: isolation.Plan | None = None,
    hide: list[str] | None = None,
    student: str | None = None,
    server=None,
) -> GradeReport:
    """Grade one submission. Raises :class:`GradingError` only for bad input (no such file, not a
    notebook, unknown exercise); an infrastructure failure is a report with ``error`` set.

    ``sources`` (from :func:`read_sources`) are the exercise sources read beforehand: a class is
    graded against the sources as they were when grading began, whatever a submission does to the
    files on disk. ``plan`` is the sandbox (:func:`course.grading.isolation.probe`, run if None);
    ``server`` the class's warm process (:mod:`course.grading.forkserver`), if any.
    """
    started = time.monotonic()
    graded_at = datetime.now(timezone.utc).isoformat(timespec="seconds")
    check_limits(cell_timeout, timeout, memory)
    isolation.not_dumpable()  # a kernel of the same uid cannot open this process's pipes or memory
    path = Path(path)
    source_dir = Path(source_dir) if source_dir is not None else default_dir("solutions")
    sources = sources if sources is not None else read_sources(source_dir)
    submission = read_notebook(path)
    name = exercise_of(submission, path, list(sources), exercise, source_dir)
    source = sources[name]
    auto, manual = fmt.questions(source)
    tests = [(q.grade_id, fmt.clear_hidden_tests(q.source) if visible_only else q.source) for q in auto]
    cells, remarks = program(submission, source)
    notes: list[str] = []
    if visible_only:
        cells, skipped = _without_demonstrations(submission, cells, {q.grade_id for q in auto})
        if skipped:
            notes.append(f"this self-check skipped the code cells after the last question ({skipped}): they earn no "
                         "points (\"See it work\"); grading runs those you wrote or changed")
    else:
        cells = _without_released_demonstrations(submission, cells, source, {q.grade_id for q in auto})
    plan = plan if plan is not None else isolation.probe()
    request = {
        "cells": cells, "tests": tests, "cell_timeout": cell_timeout, "timeout": timeout, "memory": int(memory),
        "timeouts": {q.grade_id: {c.name: c.timeout for c in q.checks if c.timeout} for q in auto},
        "plan": plan.to_json(), "hide": hide if hide is not None else _hide([path], source_dir),
        "preload": _locked_imports(cells, source),
    }
    specs = {q.grade_id: {c.name: c for c in q.checks} for q in auto}
    questions = {q.grade_id: Question(q.grade_id, q.points, remarks=remarks.get(q.grade_id, [])) for q in auto}
    owners = _owners(source)
    events, failure = _run_worker(request, timeout + 30.0, notes, server)
    collected: dict[str, list[str]] = {}
    for event in events:
        kind = event.get("event")
        if kind == "collected":
            collected = event["tests"]
        elif kind == "test" and event.get("grade_id") in questions:
            spec = specs[event["grade_id"]].get(event["test"])
            questions[event["grade_id"]].checks.append(Check(
                printable(event["test"], 100), bool(event["passed"]), printable(event.get("reason", ""), 1500),
                hidden=bool(spec and spec.hidden), points=spec.points if spec else None,
                visibility=spec.visibility if spec else "visible"))
        elif kind == "collect-error" and event.get("grade_id") in questions:
            questions[event["grade_id"]].problem = ("the checks could not be loaded (an error in the grade cell): "
                                                    f"{printable(event['reason'][-300:])}")
        elif kind == "cell":
            notes.append(_cell_note(event, cells, owners, questions))
        elif kind == "note":
            notes.append(printable(event["text"], 500))
    finished = any(e.get("event") == "done" for e in events)
    for gid, question in questions.items():
        reported = {c.name for c in question.checks}
        for test in collected.get(gid, []):
            if test not in reported:
                spec = specs[gid].get(test)
                why = "not run: the grader was stopped" if not finished else "not run"
                question.checks.append(Check(test, False, why, hidden=bool(spec and spec.hidden),
                                             points=spec.points if spec else None,
                                             visibility=spec.visibility if spec else "visible"))
        if not collected.get(gid) and not question.problem:
            question.problem = "no checks were run for this question"
    return GradeReport(printable(path), name, list(questions.values()), notes, time.monotonic() - started,
                       student=student or student_of(path, list(sources)), manual=_answers(submission, manual),
                       graded_at=graded_at, error=failure, visible_only=visible_only)


def _cell_note(event: dict, cells, owners: dict[str, str], questions: dict[str, Question]) -> str:
    """A cell that failed: a note, and a remark on the question whose answer cell it was (a
    SyntaxError in an answer is reported on its question, with its line)."""
    index, gid = event.get("index", -1), event.get("grade_id")
    code = next((c for i, g, c in cells if i == index and g == gid), "")
    reason = printable(event.get("reason", ""), 300)
    line = event.get("line")
    if isinstance(line, int) and 0 < line <= len(code.split("\n")):
        reason = re.sub(r" \([^()]*\.py, line \d+\)$", "", reason)
        reason += f" (line {line}: {printable(code.split(chr(10))[line - 1].strip(), 120)})"
    what = f"{'raised ' if event.get('status') == 'error' else ''}{reason}"
    where = (f"cell {index}" if index >= 0 else "a restored cell") + (f" ({printable(gid)})" if gid else "")
    if owners.get(gid) in questions:
        questions[owners[gid]].remarks.append(f"your answer cell `{printable(gid)}` {what}")
    return f"{where} {what} [{event.get('status')}]"


def _run_worker(request: dict, limit: float, notes: list[str], server=None) -> tuple[list[dict], str | None]:
    """Run the worker process (a fork of ``server``, a :class:`course.grading.forkserver.ForkServer`,
    when there is one): the events it wrote before it ended or was stopped, and the reason it could
    not grade (None when it graded)."""
    with tempfile.TemporaryDirectory(prefix="course-request-") as tmp:
        request_file = Path(tmp) / "request.json"
        request_file.write_text(json.dumps(request))
        log = open(Path(tmp) / "worker.log", "w+b")
        read_end, write_end = os.pipe()
        plan = json.dumps(request["plan"])
        proc = None
        if server is not None:  # a class: a fork of the warm process
            try:
                proc = server.spawn([str(request_file), "{events}", plan], write_end, log.fileno())
            except OSError:
                proc = None  # (it ended): a fresh interpreter, as for one submission
        if proc is None:
            proc = subprocess.Popen(
                [sys.executable, "-I", "-B", "-m", "course.grading.worker", str(request_file), str(write_end), plan],
                pass_fds=[write_end], stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        os.close(write_end)
        events: list[dict] = []
        finished = threading.Event()  # the worker wrote its last event ("done" or "failure")
        reader = threading.Thread(target=_read_events, args=(read_end, events, finished), daemon=True)
        reader.start()
        stopped = not finished.wait(timeout=limit)
        if stopped:
            notes.append(f"grading stopped: the whole-notebook time limit of {request['timeout']:g} s was exceeded")
        kernels = [e["pid"] for e in events if e.get("event") == "kernel" and e.get("pid")]
        if any(e.get("event") == "done" for e in events):
            # The grade is complete; the worker cleans up after itself, and is reaped meanwhile.
            threading.Thread(target=_reap, args=(proc, kernels, 60.0), daemon=True).start()
        else:
            _reap(proc, kernels, 0.0 if stopped else 30.0)
            reader.join(timeout=5)
        log.seek(0)
        tail = log.read()[-1500:].decode(errors="replace")
        log.close()
        failure = next((e.get("reason", "") for e in events if e.get("event") == "failure"), None)
        if failure is not None:
            return [], printable(failure, 1000)
        done = next((i for i, e in enumerate(events) if e.get("event") == "done"), None)
        if done is None and not stopped:
            # The worker did not finish by itself: nothing it (or anything else) wrote can be trusted.
            return [], printable(f"the grader's worker failed (exit {proc.returncode}): {tail.strip()[-800:]}", 1000)
        return (events if done is None else events[: done + 1]), None  # nothing counts after the worker's end


def _reap(proc, kernels: list[int], grace: float) -> None:
    """Wait up to ``grace`` seconds for the worker to end, then kill it and its kernels' groups."""
    try:
        proc.wait(timeout=grace)
    except subprocess.TimeoutExpired:
        pass
    for pid in [proc.pid, *kernels]:
        try:
            os.killpg(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
    proc.wait()


def _read_events(fd: int, events: list[dict], finished: threading.Event) -> None:
    with os.fdopen(fd, "r", errors="replace") as stream:
        for line in stream:
            try:
                event = json.loads(line)
            except ValueError:
                continue
            if isinstance(event, dict):
                events.append(event)
                if event.get("event") in ("done", "failure"):
                    finished.set()
    finished.set()  # the worker closed its end: it ended


def grade_many(paths: list[Path], *, jobs: int | None = None, plan: isolation.Plan | None = None,
               **options) -> list[GradeReport | GradingError]:
    """Grade a class in parallel (``jobs`` workers, default: the number of cores)."""
    check_limits(options.get("cell_timeout", DEFAULT_CELL_TIMEOUT), options.get("timeout", DEFAULT_TIMEOUT),
                 options.get("memory", DEFAULT_MEMORY), jobs)
    source_dir = Path(options.pop("source_dir", None) or default_dir("solutions") or ".")
    sources = read_sources(source_dir)
    plan = plan if plan is not None else isolation.probe()
    hide = _hide(paths, source_dir)
    server = None
    if len(paths) > 1:  # the workers and kernels of a class: forks of one warm process
        from .forkserver import ForkServer

        try:
            server = ForkServer(_instructor_imports(sources))
        except OSError:
            server = None

    def one(path: Path) -> GradeReport | GradingError:
        try:
            return grade(path, sources=sources, source_dir=source_dir, plan=plan, hide=hide, server=server, **options)
        except GradingError as exc:
            return exc
        except Exception as exc:  # noqa: BLE001 - one odd file must not stop the class
            return GradingError(f"{printable(path)}: could not be graded ({type(exc).__name__}: {printable(exc, 200)})")

    try:
        with ThreadPoolExecutor(max_workers=jobs or os.cpu_count() or 1) as pool:
            return list(pool.map(one, paths))
    finally:
        if server is not None:
            server.close()


def _instructor_imports(sources: dict) -> list[str]:
    """The modules the exercises' own code cells import at their top level (the instructor's
    cells: the locked ones, the checks, the solutions), for the warm process to import once."""
    codes = (c.get("source", "") for source in sources.values() for c in source["cells"] if c.get("cell_type") == "code")
    return _imports(codes)[:40]


def _cell(text) -> str:
    """A CSV field that a spreadsheet shows as text (no formula from a file name)."""
    text = str(text)
    return "'" + text if text[:1] in ("=", "+", "-", "@") and not re.fullmatch(r"-?\d+(\.\d+)?", text) else text


def write_gradebook(results: list[GradeReport | GradingError], path: Path, known: list[str] | None = None) -> None:
    """One CSV row per submission: who, points per question (manual ones "pending"), total, when,
    how long, and what went wrong; a row that could not be graded says so and has no total."""
    auto, manual = [], []
    for r in results:
        if isinstance(r, GradeReport):
            auto.extend(q.grade_id for q in r.questions if q.grade_id not in auto)
            manual.extend(m.grade_id for m in r.manual if m.grade_id not in manual)
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(["student", "submission", "exercise", "status", *auto, *manual, "total", "max", "pending_points",
                         "graded_at", "seconds", "problems", "notes"])
        for r in results:
            if isinstance(r, GradingError):
                where = str(r).split(":")[0]
                writer.writerow([_cell(student_of(Path(where), known or [])), _cell(where), "", "cannot grade",
                                 *[""] * (len(auto) + len(manual)), "", "", "", "", "", _cell(printable(r)), ""])
                continue
            if not r.graded:
                writer.writerow([_cell(r.student), _cell(r.submission), r.exercise, "could not grade",
                                 *[""] * (len(auto) + len(manual)), "", "", "", r.graded_at, round(r.seconds, 1),
                                 _cell(r.error), ""])
                continue
            points = {q.grade_id: q.points for q in r.questions}
            pending = {m.grade_id: f"pending ({m.max_points:g}, {m.status})" for m in r.manual}
            problems = "; ".join(f"{q.grade_id}: {q.reasons[0]}" for q in r.questions if q.reasons)
            writer.writerow([_cell(r.student), _cell(r.submission), r.exercise, "graded",
                             *[points.get(i, "") for i in auto], *[pending.get(i, "") for i in manual],
                             r.score, r.max_score, r.pending_points, r.graded_at, round(r.seconds, 1),
                             _cell(problems[:2000]), _cell(" | ".join(r.notes)[:2000])])
