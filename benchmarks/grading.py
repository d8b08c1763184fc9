"""Grading speed: one correct submission, and a class graded on one core versus all cores.

    python benchmarks/grading.py [--class-size 100] [--exercise NAME]

Prints the time to grade each exercise's solution (target: at most 20 s on a 2-core machine) and,
for a class of copies (half solutions, half untouched exercises), the wall time with one worker
and with one worker per core, and the speed-up. The peer is the serial run in the same session.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

from course import authoring
from course.grading import release
from course.grading import grader

ROOT = Path(__file__).resolve().parents[1]


def sources() -> tuple[Path, Path]:
    """solutions/ and exercises/, plus the grader's warm-up exercise, in a scratch folder."""
    tmp = Path(tempfile.mkdtemp(prefix="grading-bench-"))
    sol, ex = tmp / "solutions", tmp / "exercises"
    shutil.copytree(ROOT / "solutions", sol)
    authoring.write(ROOT / "tests" / "grading" / "fixtures" / "warmup.py", sol / "warmup.ipynb")
    release.release(sol, ex)
    return sol, ex


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--class-size", type=int, default=100)
    parser.add_argument("--exercise", default=None, help="exercise for the class run (default: the first)")
    args = parser.parse_args()
    sol, ex = sources()
    print(f"{'exercise':<32} {'grade a solution':>17} {'score':>12}")
    for path in sorted(sol.glob("*.ipynb")):
        started = time.monotonic()
        report = grader.grade(path, source_dir=sol)
        print(f"{path.stem:<32} {time.monotonic() - started:15.1f} s {report.score:5g} / {report.max_score:g}")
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
    for jobs in sorted({1, cores}):
        started = time.monotonic()
        results = grader.grade_many(paths, jobs=jobs, source_dir=sol)
        times[jobs] = time.monotonic() - started
        graded = sum(isinstance(r, grader.GradeReport) for r in results)
        print(f"class of {args.class_size} ({name}), {jobs} worker(s): {times[jobs]:7.1f} s wall, "
              f"{times[jobs] / args.class_size:5.2f} s per submission, {graded} graded")
    if cores > 1:
        print(f"speed-up with {cores} workers: {times[1] / times[cores]:.2f}x")


if __name__ == "__main__":
    main()
