"""Releasing exercises: ``solutions/NAME.ipynb`` (the instructor's source) -> ``exercises/NAME.ipynb``.

The student version is made the way nbgrader's ``ClearSolutions`` and ``ClearHiddenTests`` make it
(the tests compare with real nbgrader): solutions become nbgrader's stub, hidden checks are removed,
outputs cleared. A release never writes over a notebook that is not one of its own releases (a
source, or a file someone put there) and removes only its own releases whose source is gone.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

from . import format as fmt


class ReleaseError(ValueError):
    """A release that cannot be made: a bad folder, a source that is not valid, a file in the way."""


@dataclass(frozen=True)
class Change:
    path: Path
    action: str  # "write" (new or changed), "remove" (its source is gone) or "keep" (not ours: left alone)
    why: str = ""


def student_version(nb, name: str):
    """The released exercise: solutions replaced by stubs, hidden tests removed, no outputs."""
    try:
        fmt.validate_source(nb, name)
    except fmt.FormatError as exc:
        raise ReleaseError(str(exc)) from None
    out = copy.deepcopy(nb)
    for cell in out.cells:
        if fmt.is_solution(cell):
            cell.source = fmt.clear_solution(cell.source, cell.cell_type)
        if fmt.is_autograded(cell):
            cell.source = fmt.clear_hidden_tests(cell.source)
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
    out.metadata.pop("celltoolbar", None)
    out.metadata["course"] = {"exercise": name}
    return out


def sources(folder: str | Path) -> list[Path]:
    """The exercise sources in ``folder``; :class:`ReleaseError` if it is not a folder of notebooks."""
    folder = Path(folder)
    if not folder.exists():
        raise ReleaseError(f"{folder}: no such folder (the exercise sources, nbgrader format)")
    if not folder.is_dir():
        raise ReleaseError(f"{folder}: not a folder; pass the folder that holds the exercise sources")
    found = sorted(folder.glob("*.ipynb"))
    if not found:
        raise ReleaseError(f"{folder}: holds no exercise sources (*.ipynb)")
    return found


def is_release(path: Path, name: str | None = None) -> bool:
    """Whether ``path`` is a notebook this release wrote (metadata ``course.exercise``), not a source."""
    try:
        nb = fmt.read_notebook(path)
    except (OSError, ValueError):
        return False
    course_meta = nb.get("metadata", {}).get("course")
    claimed = course_meta.get("exercise") if isinstance(course_meta, dict) else None
    solutions = any(fmt.is_solution(c) and fmt.BEGIN_SOLUTION in c["source"] for c in nb["cells"])
    return claimed == (name or path.stem) and not solutions


def release(solutions: str | Path, exercises: str | Path, *, check: bool = False) -> list[Change]:
    """Write ``exercises/NAME.ipynb`` for every ``solutions/NAME.ipynb`` (with ``check``: only say
    what would change). Returns the changes, including the files left alone."""
    import nbformat  # the instructor's path: nbformat writes the notebooks as Jupyter does

    solution_files = sources(solutions)
    exercises = Path(exercises)
    if exercises.exists() and not exercises.is_dir():
        raise ReleaseError(f"{exercises}: not a folder")
    if exercises.resolve() == Path(solutions).resolve():
        raise ReleaseError(f"{exercises}: the exercises cannot go into the folder of their sources")
    texts = {}
    for source in solution_files:
        try:
            nb = nbformat.read(source, as_version=4)
        except Exception as exc:  # noqa: BLE001 - JSON and schema errors of a broken source
            raise ReleaseError(f"{source}: not a Jupyter notebook ({type(exc).__name__}: {str(exc)[:200]})") from None
        texts[source.name] = nbformat.writes(student_version(nb, source.stem)) + "\n"
    changes = []
    for name, text in texts.items():
        target = exercises / name
        if target.exists() and target.read_text(errors="replace") == text:
            continue
        if target.exists() and not is_release(target):
            raise ReleaseError(f"{target}: not a released exercise (a source, or a file put there by hand); "
                               "refusing to write over it: move it away first")
        changes.append(Change(target, "write"))
    for target in sorted(exercises.glob("*.ipynb")) if exercises.is_dir() else []:
        if target.name in texts:
            continue
        if is_release(target):
            changes.append(Change(target, "remove", "its source is gone"))
        else:
            changes.append(Change(target, "keep", "not a released exercise, and no source of that name"))
    if not check:
        exercises.mkdir(parents=True, exist_ok=True)
        for change in changes:
            if change.action == "write":
                change.path.write_text(texts[change.path.name])
            elif change.action == "remove":
                change.path.unlink()
    return changes
