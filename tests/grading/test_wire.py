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
