"""A Gradescope autograder for one exercise: ``course autograder EXERCISE --out autograder.zip``.

Gradescope (its autograder specification) unpacks the zip into ``/autograder/source``, runs
``setup.sh`` once as root when it builds the image, then for every submission runs
``/autograder/run_autograder`` as root in ``/autograder``, with the student's files in
``/autograder/submission``, and reads ``/autograder/results/results.json``. The zip holds:

* ``setup.sh``: a virtual environment in ``/autograder/venv`` with the course's dependencies from
  PyPI, pinned to the versions the instructor's checks were verified with (``requirements.txt``;
  where those do not install, e.g. another Python, the course's own version ranges), and the
  course itself (``wheels/``, a wheel of the course as installed here); then makes the source
  folder root-only;
* ``run_autograder``: ``course grade /autograder/submission --json results.json`` with the limits
  given here. The grader runs as root, so each kernel runs as a user of its own
  (:mod:`course.grading.isolation`); if ``course grade`` fails to write results.json at all, the
  script writes one that says the submission could not be graded (no score);
* ``solutions/EXERCISE.ipynb``: the instructor's source (the checks, hidden ones included);
* ``autograder.json``: what was built, with which limits, on which Python.

``COURSE_AUTOGRADER_ROOT`` replaces ``/autograder`` in both scripts (the tests unpack the zip into a
temporary folder standing in for it).
"""

from __future__ import annotations

import json
import platform
import tempfile
import zipfile
from importlib import metadata
from pathlib import Path

from .. import __version__
from . import format as fmt

SETUP = r"""#!/usr/bin/env bash
# Gradescope runs this once, as root, when it builds the autograder's image (course autograder).
set -euo pipefail
AG="${COURSE_AUTOGRADER_ROOT:-/autograder}"
SRC="$AG/source"
PY="${COURSE_AUTOGRADER_PYTHON:-python3}"
if ! "$PY" -c "import ensurepip, venv" 2>/dev/null; then
  apt-get update -q && apt-get install -y -q python3 python3-venv python3-pip
fi
"$PY" -m venv "$AG/venv"
if ! "$AG/venv/bin/pip" install -q -r "$SRC/requirements.txt"; then
  echo "setup.sh: the pinned versions do not install with $("$PY" --version); installing the course's version ranges" >&2
fi
"$AG/venv/bin/pip" install -q "$SRC"/wheels/*.whl
"$AG/venv/bin/course" --help > /dev/null
# matplotlib's font list, built once here: the grader copies it into each kernel's scratch folder
"$AG/venv/bin/python" -c "import matplotlib.font_manager" > /dev/null 2>&1 || true
chmod o+x "$AG"                 # the kernels' own user reaches the venv ...
chmod -R go-rwx "$SRC"          # ... but not the instructor's checks
"""

RUN = r"""#!/usr/bin/env bash
# Gradescope runs this for every submission, as root, in /autograder (course autograder).
AG="${COURSE_AUTOGRADER_ROOT:-/autograder}"
mkdir -p "$AG/results"
chmod 700 "$AG/results" "$AG/source"
"$AG/venv/bin/course" grade "$AG/submission" --exercise {exercise} --source "$AG/source/solutions" \
    --json "$AG/results/results.json" {limits}
status=$?
if [ ! -s "$AG/results/results.json" ]; then
  printf '{"output": "Could not grade this submission: the grader failed (exit %s). This is not a score.", "extra_data": {"could_not_grade": true}}\n' \
    "$status" > "$AG/results/results.json"
fi
exit $status
"""


class AutograderError(ValueError):
    """The autograder cannot be built: no such exercise, or an invalid source."""


def check_exercise(solutions: Path, exercise: str) -> Path:
    """The exercise's source, which must exist and be valid."""
    path = Path(solutions) / f"{exercise}.ipynb"
    if not path.is_file():
        known = sorted(p.stem for p in Path(solutions).glob("*.ipynb")) if Path(solutions).is_dir() else []
        raise AutograderError(f"{path}: no such exercise source; the exercises in {solutions} are: {', '.join(known) or 'none'}")
    try:
        fmt.validate_source(fmt.read_notebook(path), exercise)
    except ValueError as exc:
        raise AutograderError(f"{path}: {exc}") from None
    return path


def requirements() -> list[str]:
    """``name==version`` for every distribution the installed course needs, transitively (no extras)."""
    from packaging.requirements import Requirement

    pins: dict[str, str] = {}
    todo = [r for r in metadata.requires("course") or []]
    while todo:
        req = Requirement(todo.pop())
        if req.marker is not None and not req.marker.evaluate({"extra": ""}):
            continue
        key = req.name.lower().replace("_", "-")
        if key in pins:
            continue
        try:
            dist = metadata.distribution(req.name)
        except metadata.PackageNotFoundError:
            continue
        pins[key] = dist.version
        todo.extend(dist.requires or [])
    return [f"{name}=={version}" for name, version in sorted(pins.items())]


def build_wheel(folder: Path) -> Path:
    """A wheel of the course as it is installed here: its package folder and its own metadata
    (name, version, dependencies, the ``course`` command), pure Python (PEP 427). Written
    directly: pip would build it from the checkout in a fresh build environment, fetching
    setuptools from the registry on every call (80 s here)."""
    import base64
    import hashlib

    import course

    dist = metadata.distribution("course")
    name, version = dist.metadata["Name"], dist.version
    info = f"{name}-{version}.dist-info"
    package = Path(course.__file__).resolve().parent
    entries = {}
    for path in sorted(package.rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc":
            entries[f"course/{path.relative_to(package).as_posix()}"] = path.read_bytes()
    entries[f"{info}/METADATA"] = dist.metadata.as_string().encode()
    entries[f"{info}/WHEEL"] = (b"Wheel-Version: 1.0\nGenerator: course autograder\nRoot-Is-Purelib: true\n"
                                b"Tag: py3-none-any\n")
    entries[f"{info}/entry_points.txt"] = (dist.read_text("entry_points.txt") or "").encode()
    record = []
    for arcname, data in entries.items():
        digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
        record.append(f"{arcname},sha256={digest},{len(data)}")
    record.append(f"{info}/RECORD,,")
    entries[f"{info}/RECORD"] = ("\n".join(record) + "\n").encode()
    wheel = Path(folder) / f"{name}-{version}-py3-none-any.whl"
    with zipfile.ZipFile(wheel, "w", zipfile.ZIP_DEFLATED) as zf:
        for arcname, data in entries.items():
            zf.writestr(arcname, data)
    return wheel


def build(exercise: str, solutions: Path, out: Path, *, cell_timeout: float, timeout: float, memory: float) -> list[str]:
    """Write the autograder zip; returns the names it holds."""
    source = check_exercise(solutions, exercise)
    limits = f"--cell-timeout {cell_timeout:g} --timeout {timeout:g} --memory {memory:g}"
    config = {"exercise": exercise, "cell_timeout": cell_timeout, "timeout": timeout, "memory_gib": memory,
              "course": __version__, "python": platform.python_version()}
    with tempfile.TemporaryDirectory(prefix="course-autograder-") as tmp:
        wheel = build_wheel(Path(tmp))
        files = {
            "setup.sh": SETUP,
            "run_autograder": RUN.replace("{exercise}", exercise).replace("{limits}", limits),
            "requirements.txt": "\n".join(requirements()) + "\n",
            "autograder.json": json.dumps(config, indent=2) + "\n",
        }
        partial = out.with_name(out.name + ".partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
            for name, text in files.items():
                info = zipfile.ZipInfo(name)
                info.external_attr = (0o755 if name in ("setup.sh", "run_autograder") else 0o644) << 16
                info.compress_type = zipfile.ZIP_DEFLATED
                zf.writestr(info, text)
            zf.write(wheel, f"wheels/{wheel.name}")
            zf.write(source, f"solutions/{source.name}")
        partial.replace(out)
        return [*files, f"wheels/{wheel.name}", f"solutions/{source.name}"]
