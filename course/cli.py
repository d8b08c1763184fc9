"""The ``course`` command: build the lecture notebooks, release exercises, grade submissions."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path


def _build(args) -> int:
    from . import notebooks

    paths = [Path(p) for p in args.notebooks] or notebooks.lecture_notebooks()
    try:
        if not paths:
            raise notebooks.NotebookError("no lecture notebooks found in notebooks/")
        if not args.out.strip():
            raise notebooks.NotebookError("--out is empty; expected a folder (the default is build/)")
        for path in paths:
            notebooks.read(path)
        notebooks.build(paths, Path(args.out), html=not args.no_html, jobs=args.jobs)
    except notebooks.NotebookError as exc:
        print(f"course build: {exc}", file=sys.stderr)
        return 1
    return 0


# -- release, grade, check, autograder ---------------------------------------------------------
class _Stop(Exception):
    """Bad input: one line on stderr, exit status 2."""


def _say(args, message: str) -> None:
    from .grading.text import printable

    print(f"course {args.command}: {printable(message)}", file=sys.stderr)


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive, finite number of seconds, got {text!r}")
    return value


def _gib(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of GiB, got {text!r}") from None
    if not (math.isfinite(value) and value >= 0.25):
        raise argparse.ArgumentTypeError(f"expected at least 0.25 GiB (the kernel needs it), got {text!r}")
    return value


def _jobs(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected at least 1, got {text!r}")
    return value


def _output(path: str | None, what: str, protect: list[Path]) -> Path | None:
    """An output file that can be written, checked before any grading: its folder exists, it is not
    a folder, and it is not a notebook (never written over a source or a submission)."""
    if path is None:
        return None
    out = Path(path)
    if out.is_dir():
        raise _Stop(f"--{what} {path}: a folder; give a file name")
    if not out.parent.is_dir():
        raise _Stop(f"--{what} {path}: the folder {out.parent} does not exist")
    if out.suffix == ".ipynb" or any(out.resolve() == p.resolve() for p in protect):
        raise _Stop(f"--{what} {path}: would write over a notebook; give another file name")
    if not os.access(out if out.exists() else out.parent, os.W_OK):
        raise _Stop(f"--{what} {path}: not writable")
    return out


def _submissions(paths: list[Path]) -> list[Path]:
    found: list[Path] = []
    for p in paths:
        if p.is_dir():
            found.extend(sorted(q for q in p.rglob("*.ipynb") if ".ipynb_checkpoints" not in q.parts))
        else:
            found.append(p)
    return found


def _the_submission(notebooks: list[Path], exercise: str | None, known: list[str]) -> Path | None:
    """The one notebook of a submission folder (Gradescope's /autograder/submission): the one named
    after the exercise, or the only notebook there; None when there are several."""
    named = [q for q in notebooks if q.stem == exercise or (exercise is None and q.stem in known)]
    return named[0] if len(named) == 1 else notebooks[0] if len(notebooks) == 1 else None


def _write_json(path: Path, data) -> None:
    path.write_text(json.dumps(data, indent=2, ensure_ascii=True) + "\n")


def _grade(args, *, visible_only: bool = False) -> int:
    from .grading import grader, isolation

    paths = [Path(p) for p in args.submissions]
    json_out = _output(getattr(args, "json", None), "json", paths)
    book_out = _output(getattr(args, "gradebook", None), "gradebook", paths)
    source = Path(args.source) if args.source else grader.default_dir("exercises" if visible_only else "solutions")
    try:
        sources = grader.read_sources(source)
    except grader.GradingError as exc:
        if json_out is not None:
            _write_json(json_out, grader.GradeReport(str(paths[0]), args.exercise or "", [], [], 0.0, error=str(exc)).gradescope())
        raise _Stop(str(exc)) from None
    options = dict(source_dir=source, sources=sources, exercise=args.exercise, visible_only=visible_only,
                   cell_timeout=args.cell_timeout, timeout=args.timeout, memory=int(args.memory * 2**30))
    found = _submissions(paths)
    single = len(paths) == 1 and not paths[0].is_dir()
    if len(paths) == 1 and paths[0].is_dir() and json_out is not None and book_out is None:
        one = _the_submission(found, args.exercise, list(sources))  # a submission folder, as on Gradescope
        single, found = (True, [one]) if one is not None else (False, found)
    if not found:
        if json_out is not None:
            _write_json(json_out, {"score": 0.0, "output": f"cannot grade: no notebook (*.ipynb) in {paths[0]}", "tests": []})
        raise _Stop(f"no submissions found in {', '.join(map(str, paths))}")
    paths = found
    if single:
        try:
            grader.read_notebook(paths[0])  # a missing file is bad input, said before anything else
        except grader.GradingError as exc:
            if json_out is not None:  # the submission is not gradable: that is its score
                _write_json(json_out, {"score": 0.0, "output": f"cannot grade: {exc}", "tests": []})
            raise _Stop(str(exc)) from None
    plan = isolation.probe()
    if not visible_only:
        for line in isolation.describe(plan):
            print(line, file=sys.stderr)
    if single:
        try:
            report = grader.grade(paths[0], plan=plan, **options)
        except grader.GradingError as exc:
            if json_out is not None:  # the submission is not gradable: that is its score
                _write_json(json_out, {"score": 0.0, "output": f"cannot grade: {exc}", "tests": []})
            raise _Stop(str(exc)) from None
        print(report.text())
        if json_out is not None:
            _write_json(json_out, report.gradescope())
        return 0 if report.graded else 3
    options.pop("sources")
    results = grader.grade_many(paths, jobs=args.jobs, plan=plan, **options)
    for result in results:
        print(result.text() if isinstance(result, grader.GradeReport) else f"cannot grade: {result}")
    graded = [r for r in results if isinstance(r, grader.GradeReport) and r.graded]
    if not visible_only:
        book_out = book_out or _output("gradebook.csv", "gradebook", paths)
        grader.write_gradebook(results, book_out, list(sources))
        print(f"gradebook: {book_out}  ({len(graded)} of {len(results)} graded)")
    if json_out is not None:
        _write_json(json_out, {r.submission: r.gradescope() for r in results if isinstance(r, grader.GradeReport)})
    if any(isinstance(r, grader.GradeReport) and not r.graded for r in results):
        return 3
    return 0 if len(graded) == len(results) else 2


def _verify(solutions: Path, names: list[str] | None = None) -> list[str]:
    """Every solution (or those ``names``) graded against its own source: the ones short of full marks."""
    from .grading import grader

    paths = [p for p in sorted(solutions.glob("*.ipynb")) if names is None or p.stem in names]
    problems = []
    for path, report in zip(paths, grader.grade_many(paths, source_dir=solutions)):
        if not isinstance(report, grader.GradeReport) or not report.graded:
            problems.append(f"{path.name}: could not be graded: {report if not isinstance(report, grader.GradeReport) else report.error}")
        elif report.score != report.max_score:
            lost = "; ".join(f"{q.grade_id}: {q.reasons[0]}" for q in report.questions if q.reasons)
            problems.append(f"{path.name}: the solution earns {report.score:g} / {report.max_score:g} ({lost})")
    return problems


def _release(args) -> int:
    from .grading import release

    solutions = Path(args.solutions) if args.solutions else None
    if solutions is None or args.exercises is None:
        raise _Stop("no course checkout here: pass --solutions and --exercises")
    try:
        changes = release.release(solutions, Path(args.exercises), check=True)
    except release.ReleaseError as exc:
        raise _Stop(str(exc)) from None
    if not args.no_verify:
        problems = _verify(solutions)
        if problems:
            for problem in problems:
                _say(args, problem)
            raise _Stop("not released: a solution must earn full marks (--no-verify releases anyway)")
        print(f"verified: every solution in {solutions} earns full marks")
    for change in changes:
        if change.action == "keep":
            print(f"left alone: {change.path} ({change.why})")
    pending = [c for c in changes if c.action != "keep"]
    if args.check:
        for change in pending:
            print(f"out of date: {change.path} (run `course release`)" if change.action == "write"
                  else f"would remove: {change.path} ({change.why}; run `course release`)")
        return 1 if pending else 0
    release.release(solutions, Path(args.exercises))
    for change in pending:
        print(f"wrote {change.path}" if change.action == "write" else f"removed {change.path} ({change.why})")
    print(f"{len(pending)} exercise notebook(s) changed")
    return 0


def _autograder(args) -> int:
    from .grading import gradescope

    solutions = Path(args.solutions) if args.solutions else None
    if solutions is None:
        raise _Stop("no course checkout here: pass --solutions")
    out = _output(args.out, "out", [])
    if out.suffix != ".zip":
        raise _Stop(f"--out {args.out}: Gradescope takes a .zip file")
    try:
        gradescope.check_exercise(solutions, args.exercise)
    except gradescope.AutograderError as exc:
        raise _Stop(str(exc)) from None
    if not args.no_verify:
        problems = _verify(solutions, [args.exercise])
        if problems:
            for problem in problems:
                _say(args, problem)
            raise _Stop("no autograder written: the solution must earn full marks (--no-verify writes it anyway)")
    try:
        contents = gradescope.build(args.exercise, solutions, out, cell_timeout=args.cell_timeout,
                                    timeout=args.timeout, memory=args.memory)
    except gradescope.AutograderError as exc:
        raise _Stop(str(exc)) from None
    print(f"wrote {out}: {', '.join(contents)}")
    return 0


def _limits(p: argparse.ArgumentParser) -> None:
    from .grading.grader import DEFAULT_CELL_TIMEOUT, DEFAULT_MEMORY, DEFAULT_TIMEOUT

    p.add_argument("--cell-timeout", type=_positive, default=DEFAULT_CELL_TIMEOUT, help="seconds per cell and per call (default %(default)s)")
    p.add_argument("--timeout", type=_positive, default=DEFAULT_TIMEOUT, help="seconds per notebook (default %(default)s)")
    p.add_argument("--memory", type=_gib, default=DEFAULT_MEMORY / 2**30, help="GiB of memory for the kernel (default %(default)s)")


def _grading_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("submissions", nargs="+", help="submission notebooks, or folders of them")
    p.add_argument("--exercise", help="the exercise (default: from the notebook's metadata or file name)")
    p.add_argument("--source", help="folder of exercise sources whose grade cells are run")
    _limits(p)
    p.add_argument("--jobs", type=_jobs, default=None, help="submissions graded at once (default: number of cores)")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not the usage
        self.exit(2, f"{self.prog}: {message} (see --help)\n")


def main(argv: list[str] | None = None) -> int:
    from .grading.grader import default_dir

    parser = _Parser(prog="course", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("build", help="execute the lecture notebooks and write them, rendered, to build/")
    p.add_argument("notebooks", nargs="*", help="notebooks to build (default: notebooks/*.ipynb)")
    p.add_argument("--out", default="build")
    p.add_argument("--no-html", action="store_true")
    p.add_argument("--jobs", type=_jobs, default=None, help="notebooks executed at once (default: number of cores)")
    p.set_defaults(run=_build)

    p = sub.add_parser("release", help="make exercises/ from the sources in solutions/")
    p.add_argument("--solutions", default=default_dir("solutions"))
    p.add_argument("--exercises", default=default_dir("exercises"))
    p.add_argument("--check", action="store_true", help="only report exercises that are out of date (exit 1)")
    p.add_argument("--no-verify", action="store_true", help="do not check first that every solution earns full marks")
    p.set_defaults(run=_release)

    p = sub.add_parser("grade", help="grade submissions with the instructor's checks")
    _grading_options(p)
    p.add_argument("--json", help="write Gradescope's results.json here")
    p.add_argument("--gradebook", help="CSV gradebook when grading several submissions (default gradebook.csv)")
    p.set_defaults(run=_grade)

    p = sub.add_parser("check", help="check your own exercise notebook with its visible tests")
    _grading_options(p)
    p.set_defaults(run=lambda a: _grade(a, visible_only=True))

    p = sub.add_parser("autograder", help="write a Gradescope autograder (zip) for one exercise")
    p.add_argument("exercise", help="the exercise, e.g. 03_icp")
    p.add_argument("--out", required=True, help="the zip file to write, e.g. autograder.zip")
    p.add_argument("--solutions", default=default_dir("solutions"))
    _limits(p)
    p.add_argument("--no-verify", action="store_true", help="do not check first that the solution earns full marks")
    p.set_defaults(run=_autograder)

    args = parser.parse_args(argv)
    if args.command == "build":
        return args.run(args)
    try:
        return args.run(args)
    except _Stop as exc:
        _say(args, str(exc))
        return 2
    except KeyboardInterrupt:
        _say(args, "interrupted")
        return 130
    except Exception as exc:  # noqa: BLE001 - one line, never a traceback (COURSE_DEBUG=1 shows it)
        if os.environ.get("COURSE_DEBUG"):
            raise
        _say(args, f"internal error: {type(exc).__name__}: {str(exc)[:300]} (COURSE_DEBUG=1 shows the traceback)")
        return 1


if __name__ == "__main__":
    sys.exit(main())
