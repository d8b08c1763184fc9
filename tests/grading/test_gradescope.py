"""The Gradescope autograder, end to end, as Gradescope runs it (its autograder specification):
``course autograder`` writes the zip; it is unpacked into a fresh folder standing in for
/autograder (``COURSE_AUTOGRADER_ROOT``); ``setup.sh`` runs as root and installs the course and its
dependencies into a new virtual environment (pip's cache makes the downloads cheap: the versions
are the ones installed here); ``run_autograder`` runs as root on sample submissions; every
results.json is checked against Gradescope's specification (gradescope_results.schema.json).

The install takes a minute or two: it is done once, for the module.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from course.grading import format as fmt

ROOT = Path(__file__).resolve().parents[2]
EXERCISE = "01_squared_distance"

pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="Gradescope runs setup.sh and run_autograder as root")


@pytest.fixture(scope="module")
def autograder(tmp_path_factory):
    """/autograder after Gradescope built the image: the zip unpacked into source/, setup.sh run,
    run_autograder copied to the top."""
    base = tmp_path_factory.mktemp("gradescope")
    zip_path = base / "autograder.zip"
    built = subprocess.run([sys.executable, "-m", "course", "autograder", EXERCISE, "--out", zip_path,
                            "--timeout", "120"], capture_output=True, text=True, timeout=900)
    assert built.returncode == 0, built.stderr
    root = base / "autograder"
    (root / "source").mkdir(parents=True)
    with zipfile.ZipFile(zip_path) as zf:
        names = zf.namelist()
        zf.extractall(root / "source")
        for info in zf.infolist():  # zipfile does not restore the modes
            os.chmod(root / "source" / info.filename, (info.external_attr >> 16) & 0o777 or 0o644)
    assert {"setup.sh", "run_autograder"} <= set(names)  # at the root of the zip, as Gradescope requires
    env = dict(os.environ, COURSE_AUTOGRADER_ROOT=str(root), PIP_NO_COMPILE="1", PIP_DISABLE_PIP_VERSION_CHECK="1")
    env.pop("VIRTUAL_ENV", None)
    env["PATH"] = os.pathsep.join(p for p in env["PATH"].split(os.pathsep) if not p.startswith(str(ROOT)))
    setup = subprocess.run(["bash", str(root / "source" / "setup.sh")], cwd=root, env=env,
                           capture_output=True, text=True, timeout=1500)
    assert setup.returncode == 0, setup.stdout[-2000:] + setup.stderr[-4000:]
    shutil.copy(root / "source" / "run_autograder", root / "run_autograder")
    return root, env


def _run(autograder, notebook: Path | None, name: str = f"{EXERCISE}.ipynb"):
    """One submission: Gradescope's fresh submission/ and results/, then run_autograder."""
    root, env = autograder
    for folder in ("submission", "results"):
        shutil.rmtree(root / folder, ignore_errors=True)
        (root / folder).mkdir()
    if notebook is not None:
        shutil.copy(notebook, root / "submission" / name)
    done = subprocess.run([str(root / "run_autograder")], cwd=root, env=env, capture_output=True, text=True, timeout=600)
    results = json.loads((root / "results" / "results.json").read_text())
    return done, results


def test_the_autograder_installs_its_own_environment(autograder):
    root, _ = autograder
    python = root / "venv" / "bin" / "python"
    found = subprocess.run([python, "-I", "-c", "import course, numpy; print(course.__file__, numpy.__version__)"],
                           capture_output=True, text=True, cwd=root)
    assert found.returncode == 0 and str(root / "venv") in found.stdout, found.stderr
    assert not (os.stat(root / "source").st_mode & 0o077), "the instructor's checks must be root-only"
    pins = (root / "source" / "requirements.txt").read_text().split()
    assert any(p.startswith("numpy==") for p in pins) and any(p.startswith("ipykernel==") for p in pins)


def test_a_correct_submission_earns_full_marks(autograder, valid_results):
    done, results = _run(autograder, ROOT / "solutions" / f"{EXERCISE}.ipynb")
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert valid_results(results), results
    scored = [t for t in results["tests"] if "score" in t]
    assert results["score"] == sum(t["max_score"] for t in scored) > 0
    assert "runs as a user of its own" in done.stderr  # graded as root: each kernel as its own user


def test_an_untouched_exercise_earns_nothing_and_hides_its_hidden_checks(autograder, valid_results):
    done, results = _run(autograder, ROOT / "exercises" / f"{EXERCISE}.ipynb", name="my work.ipynb")
    assert done.returncode == 0, done.stderr[-2000:]
    assert valid_results(results) and results["score"] == 0
    source = fmt.read_notebook(ROOT / "solutions" / f"{EXERCISE}.ipynb")
    hidden = {c.name for q in fmt.questions(source)[0] for c in q.checks if c.hidden}
    shown = " ".join(t["name"] + t["output"] for t in results["tests"] if t["visibility"] == "visible")
    assert hidden and not any(name in shown for name in hidden)


def test_a_submission_without_a_notebook_gets_a_result_that_says_so(autograder, valid_results):
    done, results = _run(autograder, None)
    assert done.returncode == 2
    assert valid_results(results) and results["score"] == 0 and "no notebook" in results["output"]
