"""Run an exercise's checks in this process, with answers of your choice: for instructors trying a
wrong answer on their checks, and for the tests that prove each check rejects plausible mistakes.

Not a sandbox: this is for trusted code. Grading submissions is :mod:`course.grading.grader`.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass

from . import format as fmt
from .student import LocalStudent, failure_reason


@dataclass
class LocalOutcome:
    grade_id: str
    failures: dict[str, str]  # check name -> reason
    checks: int

    @property
    def passed(self) -> bool:
        return self.checks > 0 and not self.failures


def run_locally(source, answers: dict[str, str] | None = None, *, visible_only: bool = False,
                demonstrations: bool = True) -> dict[str, LocalOutcome]:
    """Execute ``source``'s cells in one namespace, answer cells replaced by ``answers[grade_id]``,
    then run each grade cell's checks against it. Lines starting with ``%`` (magics) are skipped.
    ``demonstrations=False`` leaves out the code cells after the last grade cell (an exercise's
    "See it work" part, which grades nothing): for trying many answers on the checks quickly."""
    answers = answers or {}
    namespace: dict = {"__name__": "__course_local__"}
    suites = []
    cells = [c for c in source["cells"] if c["cell_type"] == "code"]
    if not demonstrations:
        graded = [i for i, c in enumerate(cells) if fmt.is_autograded(c)]
        cells = cells[:graded[-1] + 1] if graded else cells
    for cell in cells:
        meta = fmt.nbgrader_metadata(cell) or {}
        code = answers.get(meta.get("grade_id"), cell["source"])
        code = "\n".join(line for line in code.split("\n") if not line.lstrip().startswith("%"))
        if fmt.is_autograded(cell):
            if visible_only:
                code = fmt.clear_hidden_tests(code)
            module: dict = {"__name__": f"checks_{meta['grade_id']}"}
            exec(compile(code, f"<grade cell {meta['grade_id']}>", "exec"), module)  # noqa: S102
            tests = [f for k, f in module.items() if k.startswith("test_") and inspect.isfunction(f)]
            suites.append((meta["grade_id"], tests))
        else:
            try:
                exec(compile(code, f"<cell {meta.get('grade_id', '')}>", "exec"), namespace)  # noqa: S102
            except Exception:  # noqa: BLE001 - a broken answer shows up in its checks
                pass
    student = LocalStudent(namespace)
    outcomes = {}
    for grade_id, tests in suites:
        failures = {}
        for test in tests:
            try:
                test(student)
            except Exception as exc:  # noqa: BLE001
                failures[test.__name__] = failure_reason(exc, student)
            student._last = None
        outcomes[grade_id] = LocalOutcome(grade_id, failures, len(tests))
    return outcomes
