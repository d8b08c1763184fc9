"""Run every lecture notebook N times with the stock tools, as instructors' CI does, and print what
happened: ``jupyter nbconvert --to notebook --execute --ExecutePreprocessor.timeout=60`` (one call
per notebook) and pytest's nbmake plugin (``--nbmake-timeout=60``, one pytest per round).

Each run is a fresh copy of the notebook in a temporary folder (never the committed file). Per run:
the wall time, whether it finished, and the longest wait between a cell's reply and the next cell's
start (course.notebooks.longest_wait): a stall (jupyter/nbclient#312) is a wait of the whole cell
timeout; a cell that is merely slow on a loaded machine shows as a timeout with a short wait.

    bash scripts/stock-runs            # 10 rounds
    bash scripts/stock-runs --rounds 2 notebooks/03_icp.ipynb
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import nbformat

from course import notebooks

STALL = 30.0


def _reason(text: str) -> str:
    """One line for a failed run: the timeout or exception nbclient reported, and the cell it was in."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    why = next((ln for ln in reversed(lines) if "timed out" in ln or "Timeout waiting" in ln or "Error:" in ln), lines[-1] if lines else "?")
    start = next((i for i, ln in enumerate(lines) if ln.startswith("Here is a preview")), None)
    cell = next((ln for ln in lines[start + 1:] if ln.strip("-")), "") if start is not None else ""
    return (why + (f" [cell: {cell[:80]}]" if cell else ""))[:220]


def _wait(path: Path) -> float | None:
    try:
        return notebooks.longest_wait(nbformat.read(path, as_version=4))
    except Exception:  # noqa: BLE001 - an unfinished notebook has no timings: reported as such
        return None


def nbconvert_run(path: Path, timeout: float, tmp: Path) -> dict:
    copy = tmp / path.name
    shutil.copy(path, copy)
    started = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "nbconvert", "--to", "notebook", "--execute", f"--ExecutePreprocessor.timeout={timeout:g}",
                           "--output", "executed", str(copy)], capture_output=True, text=True, cwd=tmp)
    seconds = time.monotonic() - started
    why = "" if done.returncode == 0 else _reason(done.stderr)
    return dict(tool="nbconvert", notebook=path.name, seconds=seconds, ok=done.returncode == 0,
                wait=_wait(tmp / "executed.ipynb") if done.returncode == 0 else None, why=why)


def nbmake_round(paths: list[Path], timeout: float, tmp: Path) -> list[dict]:
    copies = []
    for p in paths:
        shutil.copy(p, tmp / p.name)
        copies.append(tmp / p.name)
    xml = tmp / "junit.xml"
    subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--nbmake", f"--nbmake-timeout={timeout:g}",
                    "--overwrite", f"--junitxml={xml}", *map(str, copies)], capture_output=True, text=True, cwd=tmp)
    rows = []
    for case in ET.parse(xml).getroot().iter("testcase"):
        name = case.get("name", "").split("::")[0]
        failure = case.find("failure")
        if failure is None:
            failure = case.find("error")
        rows.append(dict(tool="nbmake", notebook=name, seconds=float(case.get("time", "nan")), ok=failure is None,
                         wait=_wait(tmp / name) if failure is None else None,
                         why="" if failure is None else _reason((failure.get("message") or "") + "\n" + (failure.text or ""))))
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("notebooks", nargs="*", help="default: notebooks/*.ipynb")
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--timeout", type=float, default=60.0)
    parser.add_argument("--tools", default="nbconvert,nbmake")
    args = parser.parse_args(argv)
    paths = [Path(p).resolve() for p in args.notebooks] or notebooks.lecture_notebooks()
    env_note = f"load average at start {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    print(f"{len(paths)} notebooks x {args.rounds} rounds, cell timeout {args.timeout:g} s; {env_note}", flush=True)
    rows = []

    def report(row):
        wait = "-" if row["wait"] is None else f"{row['wait']:.3f}"
        print(f"round {row['round']:2d}  {row['tool']:<9} {row['notebook']:<36} {row['seconds']:6.1f} s  "
              f"{'ok' if row['ok'] else 'FAILED'}  longest wait {wait} s  load {os.getloadavg()[0]:4.1f}  {row['why']}", flush=True)
        rows.append(row)

    for r in range(1, args.rounds + 1):
        for tool in args.tools.split(","):
            with tempfile.TemporaryDirectory(prefix="stock-runs-") as tmp:
                if tool == "nbconvert":
                    for p in paths:
                        with tempfile.TemporaryDirectory(dir=tmp) as one:
                            report(dict(nbconvert_run(p, args.timeout, Path(one)), round=r))
                else:
                    for row in nbmake_round(paths, args.timeout, Path(tmp)):
                        report(dict(row, round=r))
    print(f"\nsummary (load average now {os.getloadavg()[0]:.1f}):")
    stalls = 0
    for tool in args.tools.split(","):
        for p in paths:
            mine = [x for x in rows if x["tool"] == tool and x["notebook"] == p.name]
            ok = [x for x in mine if x["ok"]]
            stalled = [x for x in mine if x["wait"] is not None and x["wait"] >= STALL]
            stalls += len(stalled)
            times = [x["seconds"] for x in mine]
            print(f"  {tool:<9} {p.name:<36} {len(ok)}/{len(mine)} finished, {len(stalled)} stalled; "
                  f"time median {statistics.median(times):5.1f} s, max {max(times):5.1f} s; "
                  f"longest wait {max((x['wait'] for x in ok), default=float('nan')):.3f} s")
    failed = sum(not x["ok"] for x in rows)
    print(f"{len(rows)} runs: {len(rows) - failed} finished, {failed} failed, {stalls} stalled")
    return 0 if failed == 0 and stalls == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
