"""Grading speed: a correct submission, a student's self-check, and a class on all cores.

    python benchmarks/grading.py [--class-size 100] [--exercise NAME] [--repeat 3] [--serial]

Prints, for each exercise's solution, the time to grade it (``grader.grade``, sandbox included;
target at most 5 s) next to the time nbclient takes to just execute the same notebook in a fresh
kernel (the peer, measured in the same run: grading runs the notebook and the checks, in a
sandbox); the time of ``course check`` on the released exercise as a student runs it (a fresh
process, target at most 3 s) and how long the command's own imports take (``python -X importtime``;
the review found 3.5 s of every check spent importing rfc3987_syntax through nbformat); then a
class of copies (half solutions, half untouched exercises) graded with one worker per core
(target: 100 submissions in at most 150 s on 2 cores), and with ``--serial`` with one worker too.
Each time is the best of ``--repeat`` runs (the machine is shared: the best run is the least
disturbed one).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from course import authoring
from course.grading import grader, isolation, release

ROOT = Path(__file__).resolve().parents[1]


def sources() -> tuple[Path, Path]:
    """solutions/ and exercises/, plus the grader's warm-up exercise, in a scratch folder."""
    tmp = Path(tempfile.mkdtemp(prefix="grading-bench-"))
    sol, ex = tmp / "solutions", tmp / "exercises"
    shutil.copytree(ROOT / "solutions", sol)
    authoring.write(ROOT / "tests" / "grading" / "fixtures" / "warmup.py", sol / "warmup.ipynb")
    release.release(sol, ex)
    return sol, ex


def best(repeat: int, run) -> float:
    times = []
    for _ in range(repeat):
        started = time.monotonic()
        run()
        times.append(time.monotonic() - started)
    return min(times)


def nbclient_seconds(path: Path) -> float:
    """The peer: nbclient executing the notebook top to bottom in a fresh kernel (no grading)."""
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(path, as_version=4)
    os.environ["MPLBACKEND"] = "agg"  # as in the grader's kernel: no inline PNGs
    started = time.monotonic()
    NotebookClient(nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}).execute()
    return time.monotonic() - started


def cli_import_seconds() -> tuple[float, bool]:
    """Seconds the ``course`` command spends importing itself, and whether nbformat is among it."""
    done = subprocess.run([sys.executable, "-X", "importtime", "-c", "import course.cli, course.grading.grader"],
                          capture_output=True, text=True)
    total = sum(int(m.group(1)) for m in re.finditer(r"import time:\s+\d+ \|\s+(\d+) \| \S", done.stderr))
    return total / 1e6, "nbformat" in done.stderr


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--class-size", type=int, default=100)
    parser.add_argument("--exercise", default=None, help="exercise for the class run (default: the first)")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--serial", action="store_true", help="also grade the class with a single worker")
    args = parser.parse_args()
    sol, ex = sources()
    plan = isolation.probe()
    print("\n".join(isolation.describe(plan)))
    seconds, nbformat_imported = cli_import_seconds()
    print(f"`course` command's own imports: {seconds:.2f} s (nbformat imported: {'yes' if nbformat_imported else 'no'})")
    print(f"{'exercise':<28} {'grade a solution':>17} {'nbclient run':>13} {'ratio':>6} {'course check':>13} {'score':>9}")
    for path in sorted(sol.glob("*.ipynb")):
        reports = []
        graded = best(args.repeat, lambda: reports.append(grader.grade(path, source_dir=sol, plan=plan)))
        peer = min(nbclient_seconds(path) for _ in range(args.repeat))
        check = best(args.repeat, lambda: subprocess.run(
            [sys.executable, "-m", "course", "check", ex / path.name, "--source", ex], capture_output=True, check=False))
        report = reports[-1]
        print(f"{path.stem:<28} {graded:15.2f} s {peer:11.2f} s {graded / peer:5.2f}x {check:11.2f} s "
              f"{report.score:4g} / {report.max_score:g}")
    name = args.exercise or sorted(sol.glob("*.ipynb"))[0].stem
    folder = Path(tempfile.mkdtemp(prefix="grading-class-"))
    paths = []
    for i in range(args.class_size):
        src = sol if i % 2 == 0 else ex
        (folder / f"student{i:03d}").mkdir()
        paths.append(folder / f"student{i:03d}" / f"{name}.ipynb")
        shutil.copy(src / f"{name}.ipynb", paths[-1])
    cores = os.cpu_count() or 1
    times = {}
    for jobs in sorted({cores} | ({1} if args.serial else set()), reverse=True):
        started = time.monotonic()
        results = grader.grade_many(paths, jobs=jobs, source_dir=sol, plan=plan)
        times[jobs] = time.monotonic() - started
        graded = sum(isinstance(r, grader.GradeReport) and r.graded for r in results)
        print(f"class of {args.class_size} ({name}), {jobs} worker(s) on {cores} cores: {times[jobs]:7.1f} s wall, "
              f"{times[jobs] / args.class_size:5.2f} s per submission, {graded} graded")
    if len(times) > 1:
        print(f"speed-up with {cores} workers: {times[1] / times[cores]:.2f}x")


if __name__ == "__main__":
    main()
