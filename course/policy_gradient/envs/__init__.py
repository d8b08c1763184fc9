"""pymunk tasks registered as Gymnasium environments (lecture §3 tasks).

Importing this module registers

* ``course/Throw-v0`` — a 2-link arm throws a ball at a target; the action parameterises a movement
  primitive (episodic, one step), :class:`~course.policy_gradient.envs.throw.ThrowEnv`;
* ``course/PendulumSwingUp-v0`` — torque-limited pendulum swing-up on a pymunk pivot joint,
  :class:`~course.policy_gradient.envs.pendulum.PendulumSwingUpEnv` (200 steps); its batched version
  :class:`~course.policy_gradient.envs.pendulum_vector.PendulumSwingUpVectorEnv` is the
  ``vector_entry_point`` (``gym.make_vec(..., vectorization_mode="vector_entry_point")``).
"""

from __future__ import annotations

import gymnasium

from .pendulum import PendulumSwingUpEnv
from .pendulum_vector import PendulumSwingUpVectorEnv
from .throw import ThrowEnv

__all__ = ["ThrowEnv", "PendulumSwingUpEnv", "PendulumSwingUpVectorEnv", "ENV_IDS", "register_envs"]

ENV_IDS = ("course/Throw-v0", "course/PendulumSwingUp-v0")


def register_envs() -> None:
    """Register the course environments (idempotent)."""
    specs = {
        "course/Throw-v0": ("course.policy_gradient.envs.throw:ThrowEnv", 1, None),
        "course/PendulumSwingUp-v0": ("course.policy_gradient.envs.pendulum:PendulumSwingUpEnv", 200,
                                      "course.policy_gradient.envs.pendulum_vector:PendulumSwingUpVectorEnv"),
    }
    for env_id, (entry_point, steps, vector_entry_point) in specs.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point, max_episode_steps=steps,
                               vector_entry_point=vector_entry_point)


register_envs()
