"""The wire carries plain data only, and the student's objects never reach a check."""

from __future__ import annotations

import fractions

import numpy as np
import pytest

from course.grading import LocalStudent, StudentError, assert_close, assert_rotation, wire


@pytest.mark.parametrize("value", [
    None, True, 3, -2**70, 1.5, float("inf"), 2 + 3j, "text", [1, 2.0], (1, (2, 3)), {"a": [1.0]},
    np.arange(6).reshape(2, 3), np.array([True, False]), np.linspace(0, 1, 5).astype(np.float32),
    np.array([1 + 2j]), np.float64(2.5), np.int32(7),
])
def test_round_trip(value):
    back = wire.loads(wire.dumps(value))
    if isinstance(value, np.ndarray):
        assert type(back) is np.ndarray and back.shape == value.shape
        assert np.array_equal(back, value) and back.flags.writeable  # a check may edit a result in place
    elif isinstance(value, np.generic):
        assert back == value.item() and type(back) is type(value.item())
    else:
        assert back == value and type(back) is type(value)


def test_nan_round_trip():
    assert np.isnan(wire.loads(wire.dumps(float("nan"))))


class AlwaysEqual:
    def __eq__(self, other):
        return True


@pytest.mark.parametrize("value, words", [
    (AlwaysEqual(), "AlwaysEqual"),
    (np.array([AlwaysEqual()], dtype=object), "ndarray"),
    ({1: 2}, "non-string keys"),
    (lambda x: x, "function"),
    (np.zeros(3).view(type("Sub", (np.ndarray,), {"__eq__": lambda s, o: True})), None),
])
def test_non_plain_values_are_refused_or_flattened(value, words):
    if words is None:  # an ndarray subclass becomes a plain ndarray
        assert type(wire.loads(wire.dumps(value))) is np.ndarray
        return
    with pytest.raises(wire.WireError, match=words):
        wire.encode(value)


def test_fractions_become_floats():
    assert wire.loads(wire.dumps(fractions.Fraction(1, 4))) == 0.25


@pytest.mark.parametrize("text", ['{"array": "AAAA", "dtype": "|O", "shape": [1]}', '{"array": "AAAA", "dtype": "<f8", "shape": [5]}',
                                  '{"expr": "__import__(\'os\')"}', '{"int": "1' + "0" * 5000 + '"}', "[1, 2]", "not json"])
def test_malformed_messages_are_refused(text):
    with pytest.raises(wire.WireError):
        wire.loads(text)


def test_local_student_converts_and_explains():
    namespace = {
        "good": lambda x: x * 2,
        "liar": lambda: AlwaysEqual(),
        "broken": lambda: 1 / 0,
        "todo": lambda: (_ for _ in ()).throw(NotImplementedError()),
        "number": 4,
        "np": np,
    }
    student = LocalStudent(namespace)
    assert_close(student.good(np.ones(2)), [2.0, 2.0])
    assert student.value("number") == 4
    assert student.good(wire.Expr("np.pi")) == pytest.approx(2 * np.pi)
    for name, words in (("liar", "AlwaysEqual"), ("broken", "ZeroDivisionError"), ("todo", "not done yet"), ("absent", "defines no `absent`")):
        with pytest.raises(StudentError, match=words):
            getattr(student, name)()
    with pytest.raises(StudentError, match="not a function"):
        student.number()


def test_a_long_text_returned_by_the_student_reaches_the_check_whole():
    """The texts of a reply are clipped to 400 characters before they are shown; a returned text is
    not one of them (clipped, a correct answer longer than that failed its check)."""
    text = "".join(f"line {i}\n" for i in range(300))
    assert LocalStudent({"f": lambda: text}).f() == text


@pytest.mark.parametrize("actual, words", [
    (None, "None"), ("abc", "str"), ([1.0, 2.0], "shape"), ([1.0, np.nan, 3.0], "nan"), ([1.0, 2.0, 4.0], "index 2"), (True, "bool"),
])
def test_assert_close_says_what_is_wrong(actual, words):
    with pytest.raises(AssertionError, match=words):
        assert_close(actual, [1.0, 2.0, 3.0])


def test_assert_rotation_refuses_reflections():
    with pytest.raises(AssertionError, match="reflection"):
        assert_rotation(np.diag([1.0, 1.0, -1.0]))
    assert_rotation(np.eye(3))


def test_tuple_subclasses_travel_as_tuples_and_arguments_are_writable():
    import collections

    Motion = collections.namedtuple("Motion", "R t")

    def in_place(x):
        x -= x.mean(axis=0)  # a correct answer may change its argument
        return Motion(x.T @ x, x.sum(axis=0))

    R, t = LocalStudent({"in_place": in_place}).in_place(np.arange(6.0).reshape(3, 2))
    assert R.shape == (2, 2) and np.allclose(t, 0.0)


def test_reasons_are_short_whatever_the_names():
    Big = type("E" * 100_000, (Exception,), {})

    def boom():
        raise Big("x" * 100_000)

    with pytest.raises(StudentError) as info:
        LocalStudent({"boom": boom}).boom()
    assert len(str(info.value)) < 1500


def test_a_check_that_cannot_use_a_result_names_what_it_was():
    """Review: a hidden check reported "IndexError in the check" instead of a wrong shape."""
    from course.grading.student import failure_reason

    student = LocalStudent({"corners": lambda: np.zeros(2)})

    def check(student):
        return student.corners()[3]

    with pytest.raises(IndexError) as info:
        check(student)
    reason = failure_reason(info.value, student)
    assert reason.startswith("corners() returned an array of shape (2,) (float64), which the check could not use (IndexError:")


def test_a_python_function_passed_by_a_check_is_the_checks_error():
    """Review: a check passing a Python function instead of Expr(...) gave the solution 0 silently."""
    from course.grading import CheckError
    from course.grading.student import failure_reason

    with pytest.raises(CheckError) as info:
        LocalStudent({"apply": lambda f: f(1.0)}).apply(lambda x: x)
    assert failure_reason(info.value).startswith("an error in the check (not in your code)") and "Expr(" in str(info.value)


def test_a_rotation_computed_in_float32_is_a_rotation():
    """Review: a correct float32 answer failed the 1e-8 orthogonality tolerance."""
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec([0.3, -1.2, 2.0]).as_matrix().astype(np.float32)
    assert_rotation(wire.loads(wire.dumps(R)))
    with pytest.raises(AssertionError, match="not orthogonal"):
        assert_rotation(np.diag([1.0, 1.0, 1.001]))


def test_errors_point_at_the_students_line_not_the_librarys():
    def centroid(points):
        return np.linalg.solve(np.zeros((3, 3)), points.sum(axis=0))

    with pytest.raises(StudentError) as info:
        LocalStudent({"centroid": centroid}).centroid(np.ones((4, 3)))
    assert "in centroid, line" in str(info.value) and "np.linalg.solve" in str(info.value)
    assert str(info.value).endswith("(raised inside numpy)")


def test_printable_escapes_what_could_crash_or_fool_a_reader():
    from course.grading.text import printable

    text = printable("a\ud800b\x1b[2Jc\r\x00\u202e\n\tok")
    assert text == "a\\ud800b\\x1b[2Jc\\x0d\\x00\\u202e\n\tok"
    text.encode("utf-8")  # no lone surrogate left


def test_dataclasses_travel_as_dicts_of_their_fields():
    from dataclasses import dataclass

    @dataclass
    class Result:
        x: np.ndarray
        nit: int

    assert_close(wire.loads(wire.dumps(Result(np.ones(2), 3)))["x"], [1.0, 1.0])
