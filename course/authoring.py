"""Write notebooks as plain text: a percent-format script becomes a notebook.

Cells start with a ``# %%`` line; the rest of the line says what the cell is::

    # %% [markdown]
    # # Title            (markdown cells are written as comments, one "# " per line)
    # %%
    import numpy as np  (a plain code cell)
    # %% [solution] id=q1_coefficients
    # %% [grade] id=q1_tests points=2
    # %% [locked] id=setup
    # %% [markdown manual] id=q3_explain points=2   (a written answer, graded by hand)

``solution``, ``grade`` and ``locked`` cells get nbgrader metadata
(:func:`course.grading.format.nbgrader_cell`); ``manual`` is short for ``grade solution``.
Notebooks are written without outputs. ``python -m course.authoring SCRIPT.py OUT.ipynb``.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import nbformat

from .grading.format import nbgrader_cell

_HEADER = re.compile(r"^# %%(?P<rest>.*)$")


def notebook_from_script(text: str):
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"display_name": "Python 3", "language": "python", "name": "python3"}
    nb.metadata["language_info"] = {"name": "python"}
    blocks: list[tuple[str, list[str]]] = []
    for line in text.splitlines():
        match = _HEADER.match(line)
        if match:
            blocks.append((match.group("rest").strip(), []))
        elif blocks:
            blocks[-1][1].append(line)
    for header, lines in blocks:
        tags = re.match(r"^\[(?P<tags>[^\]]*)\]\s*(?P<opts>.*)$", header)
        kind = set(tags.group("tags").split()) if tags else set()
        if "manual" in kind:
            kind |= {"grade", "solution"}
        options = dict(re.findall(r"(\w+)=(\S+)", tags.group("opts"))) if tags else {}
        while lines and not lines[-1].strip():
            lines.pop()
        while lines and not lines[0].strip():
            lines.pop(0)
        if "markdown" in kind:
            source = "\n".join(re.sub(r"^# ?", "", l) for l in lines)
            cell = nbformat.v4.new_markdown_cell(source)
        else:
            cell = nbformat.v4.new_code_cell("\n".join(lines))
        if kind & {"solution", "grade", "locked"}:
            if "id" not in options:
                raise ValueError(f"cell '# %% {header}' needs id=...")
            cell.metadata["nbgrader"] = nbgrader_cell(kind, options["id"], float(options.get("points", 1)))
        nb.cells.append(cell)
    for index, cell in enumerate(nb.cells):  # stable ids keep diffs small
        cell["id"] = f"cell-{index:03d}"
    return nb


def write(script: str | Path, out: str | Path) -> None:
    nb = notebook_from_script(Path(script).read_text())
    nbformat.validate(nb)
    Path(out).write_text(nbformat.writes(nb) + "\n")


if __name__ == "__main__":
    write(sys.argv[1], sys.argv[2])
