"""The ``course`` command: build the lecture notebooks, release exercises, grade submissions."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import notebooks, release
from .grading import grader


def _build(args) -> int:
    paths = [Path(p) for p in args.notebooks] or notebooks.lecture_notebooks()
    try:
        if not paths:
            raise notebooks.NotebookError("no lecture notebooks found in notebooks/")
        if not args.out.strip():
            raise notebooks.NotebookError("--out is empty; expected a folder (the default is build/)")
        for path in paths:
            notebooks.read(path)
        notebooks.build(paths, Path(args.out), html=not args.no_html)
    except notebooks.NotebookError as exc:
        print(f"course build: {exc}", file=sys.stderr)
        return 1
    return 0


def _release(args) -> int:
    changed = release.release(Path(args.solutions), Path(args.exercises), check=args.check)
    if args.check:
        for path in changed:
            print(f"out of date: {path} (run `course release`)")
        return 1 if changed else 0
    for path in changed:
        print(f"wrote {path}")
    print(f"{len(changed)} exercise notebook(s) changed")
    return 0


def _submissions(paths: list[str]) -> list[Path]:
    found: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found.extend(sorted(q for q in p.rglob("*.ipynb") if ".ipynb_checkpoints" not in q.parts))
        else:
            found.append(p)
    return found


def _grade(args, *, visible_only: bool = False) -> int:
    source = Path(args.source) if args.source else grader.default_dir("exercises" if visible_only else "solutions")
    options = dict(source_dir=source, exercise=args.exercise, visible_only=visible_only,
                   cell_timeout=args.cell_timeout, timeout=args.timeout, memory=int(args.memory * 2**30))
    paths = _submissions(args.submissions)
    if not paths:
        print("no submissions found", file=sys.stderr)
        return 2
    if len(paths) == 1 and not Path(args.submissions[0]).is_dir():
        try:
            report = grader.grade(paths[0], **options)
        except grader.GradingError as exc:
            print(f"cannot grade: {exc}", file=sys.stderr)
            return 2
        except Exception:  # noqa: BLE001 - a grader bug or a file no check foresaw: say so, exit non-zero
            import traceback

            traceback.print_exc()
            print(f"cannot grade: {paths[0]}: an internal error of the grader (above)", file=sys.stderr)
            return 2
        print(report.text())
        if getattr(args, "json", None):
            Path(args.json).write_text(json.dumps(report.gradescope(), indent=2))
        return 0
    results = grader.grade_many(paths, jobs=args.jobs, **options)
    for result in results:
        print(result.text() if isinstance(result, grader.GradeReport) else f"cannot grade: {result}")
    gradebook = Path(getattr(args, "gradebook", None) or "gradebook.csv")
    grader.write_gradebook(results, gradebook)
    if getattr(args, "json", None):
        Path(args.json).write_text(json.dumps(
            {r.submission: r.gradescope() for r in results if isinstance(r, grader.GradeReport)}, indent=2))
    print(f"gradebook: {gradebook}  ({sum(isinstance(r, grader.GradeReport) for r in results)} of {len(results)} graded)")
    return 0 if all(isinstance(r, grader.GradeReport) for r in results) else 2


def _grading_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("submissions", nargs="+", help="submission notebooks, or folders of them")
    p.add_argument("--exercise", help="the exercise (default: from the notebook's metadata or file name)")
    p.add_argument("--source", help="folder of exercise sources whose grade cells are run")
    p.add_argument("--cell-timeout", type=float, default=grader.DEFAULT_CELL_TIMEOUT, help="seconds per cell and per call (default %(default)s)")
    p.add_argument("--timeout", type=float, default=grader.DEFAULT_TIMEOUT, help="seconds per notebook (default %(default)s)")
    p.add_argument("--memory", type=float, default=grader.DEFAULT_MEMORY / 2**30, help="GiB of memory for the kernel (default %(default)s)")
    p.add_argument("--jobs", type=int, default=None, help="submissions graded at once (default: number of cores)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="course", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("build", help="execute the lecture notebooks and write them, rendered, to build/")
    p.add_argument("notebooks", nargs="*", help="notebooks to build (default: notebooks/*.ipynb)")
    p.add_argument("--out", default="build")
    p.add_argument("--no-html", action="store_true")
    p.set_defaults(run=_build)

    p = sub.add_parser("release", help="make exercises/ from the sources in solutions/")
    p.add_argument("--solutions", default=str(grader.default_dir("solutions")))
    p.add_argument("--exercises", default=str(grader.default_dir("exercises")))
    p.add_argument("--check", action="store_true", help="only report exercises that are out of date (exit 1)")
    p.set_defaults(run=_release)

    p = sub.add_parser("grade", help="grade submissions with the instructor's checks")
    _grading_options(p)
    p.add_argument("--json", help="write Gradescope's results.json here")
    p.add_argument("--gradebook", help="CSV gradebook when grading several submissions (default gradebook.csv)")
    p.set_defaults(run=_grade)

    p = sub.add_parser("check", help="check your own exercise notebook with its visible tests")
    _grading_options(p)
    p.set_defaults(run=lambda a: _grade(a, visible_only=True))

    args = parser.parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
