from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def warmup(tmp_path_factory):
    """The grader's own small exercise: (solutions dir, exercises dir), made from its script."""
    from course import authoring
    from course.grading import release

    base = tmp_path_factory.mktemp("warmup")
    solutions, exercises = base / "solutions", base / "exercises"
    solutions.mkdir()
    authoring.write(ROOT / "tests" / "grading" / "fixtures" / "warmup.py", solutions / "warmup.ipynb")
    release.release(solutions, exercises)
    return solutions, exercises


@pytest.fixture(scope="session")
def executed():
    """``executed(path)``: the notebook at ``path`` (relative to the repository or absolute) run top
    to bottom in a fresh kernel, once per test session (course.notebooks.execute), so that the
    execution test and the tests of its recorded claims (course.claims) share one run."""
    import os

    from course import notebooks

    cache: dict[Path, object] = {}

    def run(path):
        path = (ROOT / path).resolve()
        if path not in cache:
            old = os.environ.pop("MPLBACKEND", None)
            os.environ["MPLBACKEND"] = "agg"  # as in a headless shell: the figures must still be rendered
            try:
                cache[path] = notebooks.execute(path, timeout=300)
            finally:
                os.environ.pop("MPLBACKEND")
                if old is not None:
                    os.environ["MPLBACKEND"] = old
        return cache[path]

    return run


def _group(item) -> str | None:
    """Which tests must run in one pytest-xdist worker (scripts/test runs the suite with
    ``--dist loadgroup`` on every core): per number NN, the execution of notebook NN and the tests of
    its claims (they share one execution, through the ``executed`` fixture); and the grader's suite,
    one test at a time as it was written and measured (its attacks scan the machine's shared folders
    and processes for what a sandbox leaked, against deadlines). The browser tests need no group:
    each worker that gets one starts its own JupyterLab and chromium."""
    parts = Path(str(item.path)).relative_to(ROOT).parts
    if parts[:2] == ("tests", "grading"):
        return "grading"
    if parts[:2] == ("tests", "notebooks") and parts[2][:5] == "test_" and parts[2][5:7].isdigit():
        return f"notebook-{parts[2][5:7]}"
    if parts[-1] == "test_notebooks.py" and item.originalname == "test_executes_in_a_fresh_kernel":
        return f"notebook-{item.callspec.params['path'].stem[:2]}"
    return None


def pytest_collection_modifyitems(config, items):
    for item in items:
        if (group := _group(item)) is not None:
            item.add_marker(pytest.mark.xdist_group(group))
