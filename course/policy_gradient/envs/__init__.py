"""The tasks of lecture §3 beyond the LQR: pymunk environments registered with Gymnasium, and the
fixed state scale of Gymnasium's CartPole.

Importing this module registers (idempotently)

* ``course/Throw-v0`` — a 2-link arm throws a ball at a target; the action parameterises a movement
  primitive (episodic, one step), :class:`~course.policy_gradient.envs.throw.ThrowEnv`;
* ``course/PendulumSwingUp-v0`` — torque-limited pendulum swing-up on a pymunk pivot joint,
  :class:`~course.policy_gradient.envs.pendulum.PendulumSwingUpEnv` (200 steps); its batched version
  :class:`~course.policy_gradient.envs.pendulum_vector.PendulumSwingUpVectorEnv` is the
  ``vector_entry_point`` (``gym.make_vec(..., vectorization_mode="vector_entry_point")``).

Use it as Gymnasium 1.x asks of third-party environments::

    import gymnasium as gym
    import course.policy_gradient.envs as course_envs

    gym.register_envs(course_envs)
    env = gym.make("course/Throw-v0")
"""

from __future__ import annotations

import gymnasium
import numpy as np

from .pendulum import PendulumSwingUpEnv
from .pendulum_vector import PendulumSwingUpVectorEnv
from .throw import ThrowEnv

__all__ = ["ThrowEnv", "PendulumSwingUpEnv", "PendulumSwingUpVectorEnv", "ENV_IDS", "CARTPOLE_STATE_SCALE"]

ENV_IDS = ("course/Throw-v0", "course/PendulumSwingUp-v0")

CARTPOLE_STATE_SCALE = np.array([2.4, 2.0, 0.21, 2.0])
"""Fixed scale of CartPole-v1's state ``(x, ẋ, ϑ, ϑ̇)`` for linear policies (``state_scale=``): the
termination bounds of the cart position (2.4) and pole angle (12° = 0.21 rad), and velocities of
about 2. Dividing by it is a fixed re-parameterisation of the policy (lecture §3.2 box)."""
CARTPOLE_STATE_SCALE.setflags(write=False)


def _register() -> None:
    specs = {
        "course/Throw-v0": ("course.policy_gradient.envs.throw:ThrowEnv", 1, None),
        "course/PendulumSwingUp-v0": ("course.policy_gradient.envs.pendulum:PendulumSwingUpEnv", 200,
                                      "course.policy_gradient.envs.pendulum_vector:PendulumSwingUpVectorEnv"),
    }
    for env_id, (entry_point, steps, vector_entry_point) in specs.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point, max_episode_steps=steps,
                               vector_entry_point=vector_entry_point)


_register()
