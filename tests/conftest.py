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
