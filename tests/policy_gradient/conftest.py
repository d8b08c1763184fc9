import numpy as np
import pytest

from course.policy_gradient import lqr


@pytest.fixture
def task():
    return lqr.default_lqr()


@pytest.fixture
def ill_task():
    return lqr.ill_conditioned_lqr()


@pytest.fixture
def theta():
    return np.array([-0.4, -1.2])


@pytest.fixture
def lqr_policy(task):
    return task.policy
