"""The exercise format: nbgrader's cell metadata, and the checks a grade cell holds.

``solutions/NAME.ipynb`` is an nbgrader source (cell metadata ``metadata.nbgrader``, schema_version 3).
Four kinds of cells carry that metadata:

* **solution** cells (``solution: true``) hold an answer between ``### BEGIN SOLUTION`` and
  ``### END SOLUTION``; the release replaces it with nbgrader's stub;
* **autograded** grade cells (``grade: true, solution: false``, ``points``, code) hold checks:
  top-level functions ``def test_NAME(student): ...``, those between ``### BEGIN HIDDEN TESTS`` and
  ``### END HIDDEN TESTS`` removed from the release. A decorator ``@check(points=..., visibility=...,
  timeout=...)`` (literal arguments only: the grader reads them from the source, without running
  it) gives a check its own points (partial credit; then every check of the cell has points, and
  they add up to the cell's), its Gradescope visibility (default ``"visible"``, and
  ``"after_published"`` for hidden checks) and its per-call time limit in seconds;
* **manually graded** cells (``grade: true, solution: true``, ``points``, usually markdown): a
  written answer, reported as pending with its points and left out of the automatic score;
* **locked** cells (``locked: true``), which the grader always takes from the source.

Everything here reads plain JSON (``read_notebook``) rather than importing nbformat, whose import
pulls in jsonschema's format checkers (about 3 s here): ``course check`` must start fast.
"""

from __future__ import annotations

import ast
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

SCHEMA_VERSION = 3
CODE_STUB = "# YOUR CODE HERE\nraise NotImplementedError()"
TEXT_STUB = "YOUR ANSWER HERE"
BEGIN_SOLUTION, END_SOLUTION = "BEGIN SOLUTION", "END SOLUTION"
BEGIN_HIDDEN, END_HIDDEN = "BEGIN HIDDEN TESTS", "END HIDDEN TESTS"
#: Gradescope's visibility values (its autograder specification), most visible first.
VISIBILITIES = ("visible", "after_due_date", "after_published", "hidden")
HIDDEN_DEFAULT_VISIBILITY = "after_published"
_GRADE_ID = re.compile(r"^[a-zA-Z0-9_\-]+$")
_KEYS = {"schema_version", "grade", "solution", "locked", "task", "grade_id", "points", "checksum", "cell_type"}
_CHECK_OPTIONS = {"points", "visibility", "timeout"}


class FormatError(ValueError):
    """An exercise source that is not valid in this format, with the cell that is wrong."""


# -- notebooks as plain JSON -------------------------------------------------------------------
def read_notebook(path: str | Path) -> dict:
    """A notebook file as a dict (nbformat 4), sources joined into strings. Raises ``ValueError``
    (with what is wrong) for anything that is not a version-4 notebook with a list of cells."""
    try:
        nb = json.loads(Path(path).read_bytes())
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ValueError(f"not JSON ({type(exc).__name__})") from None
    if not isinstance(nb, dict) or nb.get("nbformat") != 4 or not isinstance(nb.get("cells"), list):
        raise ValueError("not a version-4 notebook (no 'nbformat': 4 and list of 'cells')")
    if not isinstance(nb.get("metadata", {}), dict):
        raise ValueError("the notebook's metadata is not an object")
    for index, cell in enumerate(nb["cells"]):
        if not isinstance(cell, dict) or cell.get("cell_type") not in ("code", "markdown", "raw"):
            raise ValueError(f"cell {index} is not a code, markdown or raw cell")
        source = cell.get("source", "")
        if isinstance(source, list) and all(isinstance(line, str) for line in source):
            cell["source"] = "".join(source)
        elif not isinstance(source, str):
            raise ValueError(f"cell {index} has a source that is not text")
        if not isinstance(cell.get("metadata", {}), dict):
            cell["metadata"] = {}
    return nb


# -- cell metadata -----------------------------------------------------------------------------
def nbgrader_metadata(cell) -> dict | None:
    """A cell's nbgrader metadata; None when absent or malformed (not a dict, a non-string grade_id)."""
    metadata = cell.get("metadata")
    meta = metadata.get("nbgrader") if isinstance(metadata, dict) else None
    if not isinstance(meta, dict) or not meta:
        return None
    meta = dict(meta)
    if "grade_id" in meta and not isinstance(meta["grade_id"], str):
        del meta["grade_id"]
    return meta


def grade_id(cell) -> str | None:
    return (nbgrader_metadata(cell) or {}).get("grade_id")


def is_grade(cell) -> bool:
    return bool((nbgrader_metadata(cell) or {}).get("grade"))


def is_solution(cell) -> bool:
    return bool((nbgrader_metadata(cell) or {}).get("solution"))


def is_autograded(cell) -> bool:
    """A grade cell of checks (nbgrader's "autograder tests" cell)."""
    return is_grade(cell) and not is_solution(cell)


def is_manual(cell) -> bool:
    """A manually graded answer (nbgrader's "manually graded answer" cell: grade and solution)."""
    return is_grade(cell) and is_solution(cell)


def is_locked(cell) -> bool:
    meta = nbgrader_metadata(cell) or {}
    return bool(meta.get("locked")) and not meta.get("solution")


def nbgrader_cell(kind: set[str], grade_id: str, points: float | None = None) -> dict:
    """The ``metadata.nbgrader`` of a new cell: ``kind`` holds "solution", "grade" and/or "locked"
    (a grade cell without "solution" is locked, as nbgrader makes it)."""
    meta = {
        "schema_version": SCHEMA_VERSION,
        "grade": "grade" in kind,
        "solution": "solution" in kind,
        "locked": "locked" in kind or ("grade" in kind and "solution" not in kind),
        "grade_id": grade_id,
    }
    if "grade" in kind:
        meta["points"] = int(points) if float(points).is_integer() else float(points)
    return meta


# -- the checks of a grade cell ----------------------------------------------------------------
@dataclass(frozen=True)
class CheckSpec:
    """One check of a grade cell, as its source declares it."""

    name: str
    hidden: bool
    points: float | None = None  # its own points (partial credit), or None (all-or-nothing cell)
    visibility: str = "visible"
    timeout: float | None = None  # per-call time limit for this check's calls, seconds


@dataclass(frozen=True)
class AutoQuestion:
    """An autograded question: one grade cell and its checks."""

    grade_id: str
    points: float
    source: str
    checks: tuple[CheckSpec, ...]

    @property
    def partial(self) -> bool:
        """Whether each check carries its own points (else the cell's points need every check)."""
        return any(c.points is not None for c in self.checks)


@dataclass(frozen=True)
class ManualQuestion:
    """A manually graded answer: pending until graded by hand."""

    grade_id: str
    points: float
    cell_type: str


def _hidden_lines(source: str) -> set[int]:
    """1-based line numbers inside hidden-test regions (markers included)."""
    inside, lines = False, set()
    for number, line in enumerate(source.split("\n"), start=1):
        if BEGIN_HIDDEN in line:
            inside = True
        if inside:
            lines.add(number)
        if END_HIDDEN in line:
            inside = False
    return lines


def _check_options(decorators: list[ast.expr], where: str) -> dict | None:
    """The literal options of a ``@check`` / ``@check(...)`` decorator; None when there is none."""
    for deco in decorators:
        target = deco.func if isinstance(deco, ast.Call) else deco
        name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", None)
        if name != "check":
            continue
        if not isinstance(deco, ast.Call):
            return {}
        if deco.args:
            raise FormatError(f"{where}: @check takes keyword arguments only (points=, visibility=, timeout=)")
        options = {}
        for keyword in deco.keywords:
            if keyword.arg not in _CHECK_OPTIONS:
                raise FormatError(f"{where}: @check has no option {keyword.arg!r}; it takes {', '.join(sorted(_CHECK_OPTIONS))}")
            try:
                options[keyword.arg] = ast.literal_eval(keyword.value)
            except ValueError:
                raise FormatError(f"{where}: @check({keyword.arg}=...) must be a literal (a number or a string), "
                                  "because the grader reads it without running the cell") from None
        return options
    return None


def _positive(value, what: str, where: str, *, zero: bool = False) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or not (value > 0 or (zero and value == 0)):
        raise FormatError(f"{where}: {what} must be a {'non-negative' if zero else 'positive'} finite number, got {value!r}")
    return float(value)


def parse_checks(source: str, where: str = "grade cell") -> tuple[CheckSpec, ...]:
    """The checks of a grade cell, read from its source (nothing is run).

    Top-level code other than imports, definitions, assignments and the ``run_tests()`` call is
    refused: it would run in the notebook only, never when grading (a plain nbgrader-style
    ``assert`` would give every submission, the solution included, nothing to be graded on).
    """
    try:
        tree = ast.parse(source)
    except SyntaxError as exc:
        raise FormatError(f"{where}: the grade cell does not parse (line {exc.lineno}: {exc.msg})") from None
    hidden = _hidden_lines(source)
    checks: dict[str, CheckSpec] = {}
    allowed = (ast.Import, ast.ImportFrom, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef,
               ast.Assign, ast.AnnAssign, ast.AugAssign, ast.Pass)
    for node in tree.body:
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            continue  # a docstring
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Call) and getattr(node.value.func, "id", None) == "run_tests":
            continue
        if not isinstance(node, allowed):
            raise FormatError(f"{where}, line {node.lineno}: top-level code in a grade cell runs only in the notebook, "
                              "never when grading; put it in a check, `def test_NAME(student): ...`")
        if not (isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name.startswith("test")):
            continue
        here = f"{where}, check {node.name}"
        if isinstance(node, ast.AsyncFunctionDef):
            raise FormatError(f"{here}: a check is a plain function, not async")
        params = [a.arg for a in node.args.posonlyargs + node.args.args + node.args.kwonlyargs]
        if params != ["student"] or node.args.vararg or node.args.kwarg:
            raise FormatError(f"{here}: a check takes exactly one argument, `student`, got ({', '.join(params)})")
        if node.name in checks:
            raise FormatError(f"{here}: defined twice in the cell (the second would replace the first)")
        options = _check_options(node.decorator_list, here) or {}
        is_hidden = node.lineno in hidden
        visibility = options.get("visibility", HIDDEN_DEFAULT_VISIBILITY if is_hidden else "visible")
        if visibility not in VISIBILITIES:
            raise FormatError(f"{here}: visibility must be one of {', '.join(VISIBILITIES)}, got {visibility!r}")
        points = _positive(options["points"], "points", here, zero=True) if "points" in options else None
        timeout = _positive(options["timeout"], "timeout", here) if "timeout" in options else None
        checks[node.name] = CheckSpec(node.name, is_hidden, points, visibility, timeout)
    if not checks:
        raise FormatError(f"{where}: the grade cell defines no check; write `def test_NAME(student): ...`")
    return tuple(checks.values())


def questions(nb) -> tuple[list[AutoQuestion], list[ManualQuestion]]:
    """The autograded and the manually graded questions of a source, in notebook order."""
    auto, manual = [], []
    for index, cell in enumerate(nb["cells"]):
        meta = nbgrader_metadata(cell)
        if not meta or not meta.get("grade"):
            continue
        if meta.get("solution"):
            manual.append(ManualQuestion(meta["grade_id"], float(meta["points"]), cell["cell_type"]))
        else:
            source = cell["source"]
            checks = parse_checks(source, f"cell {index} ({meta['grade_id']})")
            auto.append(AutoQuestion(meta["grade_id"], float(meta["points"]), source, checks))
    return auto, manual


# -- validation --------------------------------------------------------------------------------
def validate_source(nb, name: str = "notebook", *, released: bool = False) -> None:
    """nbgrader's cell-metadata rules, and ours: grade cells hold checks whose points add up to the
    cell's (in a ``released`` exercise, whose hidden checks are gone, to at most the cell's)."""
    seen: set[str] = set()
    for index, cell in enumerate(nb["cells"]):
        meta = nbgrader_metadata(cell)
        where = f"{name}, cell {index}"
        source = cell.get("source", "")
        if meta is None:
            if _has_marker(source, BEGIN_SOLUTION) or _has_marker(source, BEGIN_HIDDEN):
                raise FormatError(f"{where}: has solution or hidden-test markers but no nbgrader metadata")
            continue
        unknown = set(meta) - _KEYS
        if unknown:
            raise FormatError(f"{where}: unknown nbgrader metadata keys {sorted(unknown)}")
        if meta.get("schema_version") != SCHEMA_VERSION:
            raise FormatError(f"{where}: nbgrader schema_version must be {SCHEMA_VERSION}, got {meta.get('schema_version')!r}")
        for key in ("grade", "solution", "locked"):
            if type(meta.get(key)) is not bool:
                raise FormatError(f"{where}: nbgrader '{key}' must be true or false")
        if meta.get("task"):
            raise FormatError(f"{where}: nbgrader task cells are not supported; use a manually graded answer cell (grade and solution)")
        if meta["grade"] or meta["solution"] or meta["locked"]:
            gid = meta.get("grade_id")
            if not isinstance(gid, str) or not _GRADE_ID.match(gid):
                raise FormatError(f"{where}: grade_id {gid!r} must match {_GRADE_ID.pattern}")
            if gid in seen:
                raise FormatError(f"{where}: grade_id {gid!r} is used twice")
            seen.add(gid)
            where = f"{where} ({gid})"
        if meta["grade"]:
            points = meta.get("points")
            if isinstance(points, bool) or not isinstance(points, (int, float)) or not (points >= 0) or not math.isfinite(points):
                raise FormatError(f"{where}: a grade cell needs non-negative 'points', got {points!r}")
            if not meta["solution"]:
                if cell["cell_type"] != "code":
                    raise FormatError(f"{where}: a grade cell without 'solution' holds checks, so it must be a code cell")
                checks = parse_checks(source, where)
                shares = [c.points for c in checks]
                if any(p is not None for p in shares):
                    if any(p is None for p in shares):
                        missing = [c.name for c in checks if c.points is None]
                        raise FormatError(f"{where}: some checks have @check(points=...) and some do not ({', '.join(missing)}); "
                                          "give every check its points, or none (then the cell's points need every check)")
                    short = released and sum(shares) <= points
                    if not short and not math.isclose(sum(shares), points, rel_tol=1e-9, abs_tol=1e-9):
                        raise FormatError(f"{where}: the checks' points add up to {sum(shares):g}, but the cell has {points:g} points")
        if _has_marker(source, BEGIN_SOLUTION) and not meta["solution"]:
            raise FormatError(f"{where}: solution markers in a cell that is not a solution cell")
        if _has_marker(source, BEGIN_HIDDEN) and not (meta["grade"] and not meta["solution"]):
            raise FormatError(f"{where}: hidden-test markers in a cell that is not a grade cell of checks")
        # Both transforms raise on unbalanced markers: surface that here, with the cell.
        try:
            clear_solution(source, cell["cell_type"])
            clear_hidden_tests(source)
        except ValueError as exc:
            raise FormatError(f"{where}: {exc}") from None


def _has_marker(source: str, marker: str) -> bool:
    return any(marker in line for line in source.split("\n"))


# -- the two transforms of a release -----------------------------------------------------------
def _cut(source: str, begin: str, end: str, stub: list[str] | None) -> tuple[str, bool]:
    """Remove each begin..end region (whole marker lines included); put ``stub`` in its place,
    indented like the begin line. nbgrader's rule: a marker counts anywhere in a line."""
    out, inside, found = [], False, False
    for line in source.split("\n"):
        if begin in line:
            if inside:
                raise ValueError(f"nested '{begin}'")
            inside = found = True
            indent = re.match(r"\s*", line).group(0)
            out.extend(indent + s for s in (stub or []))
        elif end in line:
            if not inside:
                raise ValueError(f"'{end}' without '{begin}'")
            inside = False
        elif not inside:
            out.append(line)
    if inside:
        raise ValueError(f"'{begin}' without '{end}'")
    return "\n".join(out), found


def clear_solution(source: str, cell_type: str) -> str:
    """nbgrader's ClearSolutions on one solution cell: regions -> stub; no region -> all stub."""
    stub = (CODE_STUB if cell_type == "code" else TEXT_STUB).split("\n")
    cleared, found = _cut(source, BEGIN_SOLUTION, END_SOLUTION, stub)
    return cleared if found else "\n".join(stub)


def clear_hidden_tests(source: str) -> str:
    """nbgrader's ClearHiddenTests on one cell: drop each hidden-tests region."""
    return _cut(source, BEGIN_HIDDEN, END_HIDDEN, None)[0]
