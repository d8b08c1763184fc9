"""A kernel graded in a class does not learn who else is in the class.

What the kernel must not see (the sources, the submissions' folders) travels to its sandbox's
set-up in its environment, which the kernel can read back (/proc/self/environ is the environment
it was started with). When each submission's folder was listed there, every kernel held the names
of the whole class (``class/alice``, ``class/bob``, ...). The grader hides the folder that holds
them all instead (:func:`course.grading.grader._hide`).
"""

from __future__ import annotations

import os
import textwrap

import nbformat
import pytest

from course import authoring
from course.grading import grader, isolation

pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="grading with a user per kernel needs root (as in CI)")

SOURCE = textwrap.dedent('''
    # %% [solution] id=look_answer
    def look():
        ### BEGIN SOLUTION
        return ""
        ### END SOLUTION

    # %% [grade] id=look_tests points=1
    from course.grading import assert_true

    def test_no_other_student_is_named(student):
        seen = "".join(student.look())
        assert_true("bob-" not in seen and "carol-" not in seen, "the kernel can name other students")
''')

LOOK = '''
def look():
    import os
    seen = open("/proc/self/environ", "rb").read().decode(errors="replace")
    for name in os.listdir("/proc"):
        try:
            seen += open(f"/proc/{name}/environ", "rb").read().decode(errors="replace")
        except OSError:
            pass
    return [seen[k:k + 200] for k in range(0, len(seen), 200)]  # (a long text would be clipped on its way back)
'''


def test_a_kernel_cannot_name_the_other_students_of_its_class(tmp_path, monkeypatch):
    low = 62700 + 8 * (os.getpid() % 100)  # this run's own sandbox uids
    monkeypatch.setenv("COURSE_SANDBOX_UIDS", f"{low}-{low + 7}")
    sources = tmp_path / "solutions"
    sources.mkdir()
    (tmp_path / "roster.py").write_text(SOURCE)
    authoring.write(tmp_path / "roster.py", sources / "roster.ipynb")
    nb = nbformat.read(sources / "roster.ipynb", as_version=4)
    for cell in nb.cells:
        if (cell.get("metadata", {}).get("nbgrader") or {}).get("grade_id") == "look_answer":
            cell.source = LOOK
    paths = []
    for name in ("alice-", "bob-", "carol-"):
        folder = tmp_path / "class" / f"{name}{os.urandom(3).hex()}"
        folder.mkdir(parents=True)
        paths.append(folder / "roster.ipynb")
        nbformat.write(nb, paths[-1])
    alice = grader.grade_many(paths, jobs=1, source_dir=sources, plan=isolation.probe())[0]
    assert alice.graded, alice.error
    assert alice.score == 1, alice.text()
