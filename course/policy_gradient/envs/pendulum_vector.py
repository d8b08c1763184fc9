"""A batch of ``course/PendulumSwingUp-v0`` pendulums in one pymunk space (lecture §3 tasks).

``gym.make_vec("course/PendulumSwingUp-v0", n, vectorization_mode="vector_entry_point")`` builds
:class:`PendulumSwingUpVectorEnv`: the same rods, joints, torques, rewards and observations as
:class:`~course.policy_gradient.envs.pendulum.PendulumSwingUpEnv`, but ``n`` independent rods share
one ``pymunk.Space`` (they have no shapes, so they never interact), so one ``space.step`` advances
them all and the Python overhead is paid once per batch instead of once per pendulum. Reset seeds
sub-environment ``i`` with ``seed + i``, as ``SyncVectorEnv`` does, so a batch equals ``n`` single
environments step for step (tests/policy_gradient/test_pendulum_swing_up.py checks it).

## Action Space
``Box(-1, 1, (n, 1), float32)``: the torque ``τ = τ_max·a`` on each rod (``max_torque``, default 2 N·m).

## Observation Space
``Box((n, 3), float32)``: ``(cos φ, sin φ, φ̇)`` per rod, φ from upright, ``|φ̇| ≤ max_speed``.

## Rewards
``-(φ² + 0.1 φ̇² + 0.001 a²)`` per step, φ wrapped to [-π, π), as the single environment.

## Starting State
``φ ~ U(-π, π)``, ``φ̇ ~ U(-1, 1)``, drawn from sub-environment i's generator (seed + i).

## Episode End
Truncated after ``max_episode_steps`` (200), never terminated; next-step autoreset
(``AutoresetMode.NEXT_STEP``: the step after the end returns the new start state with reward 0).

## Arguments
``num_envs``, ``max_episode_steps``, and the single environment's ``max_torque``, ``dt``,
``substeps``, ``mass``, ``length``, ``max_speed`` (validated by it: finite, > 0; counts integral ≥ 1,
else ``ValueError``). No rendering (``render_mode``
must be None; render a single environment).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pymunk
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .._validation import count, real_array
from .pendulum import GRAVITY, PendulumSwingUpEnv, add_rod, observation, swing_up_reward

__all__ = ["PendulumSwingUpVectorEnv"]

# the property accessors themselves: the same calls as ``rod.torque = τ`` / ``rod.angle`` without
# pymunk's attribute-typing ``__setattr__`` wrapper, which costs half the time of a batch step
_set_torque = pymunk.Body.torque.fset
_angle = pymunk.Body.angle.fget
_angular_velocity = pymunk.Body.angular_velocity.fget


class PendulumSwingUpVectorEnv(VectorEnv):
    """``num_envs`` pymunk pendulum swing-ups stepped together (see the module docstring).

    Examples
    --------
    >>> import gymnasium as gym
    >>> import course.policy_gradient.envs as course_envs
    >>> gym.register_envs(course_envs)
    >>> env = gym.make_vec("course/PendulumSwingUp-v0", 4, vectorization_mode="vector_entry_point")
    >>> type(env.unwrapped).__name__
    'PendulumSwingUpVectorEnv'
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, terminated, truncated, info = env.step(np.zeros((4, 1), dtype=np.float32))
    >>> obs.shape, reward.shape, truncated
    ((4, 3), (4,), array([False, False, False, False]))
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, max_episode_steps: int = 200, render_mode: str | None = None,
                 **physics: Any) -> None:
        num_envs, max_episode_steps = count("num_envs", num_envs), count("max_episode_steps", max_episode_steps)
        if render_mode is not None:
            raise ValueError("the batched pendulum does not render; use gym.make('course/PendulumSwingUp-v0', "
                             "render_mode='rgb_array') for pictures")
        template = PendulumSwingUpEnv(**physics)  # validates the physical parameters
        self.num_envs, self.max_episode_steps, self.render_mode = int(num_envs), int(max_episode_steps), None
        self.max_torque, self.dt, self.substeps = template.max_torque, template.dt, template.substeps
        self.mass, self.length, self.max_speed = template.mass, template.length, template.max_speed
        self.single_action_space = template.action_space
        self.single_observation_space = template.observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._space = pymunk.Space()
        self._space.gravity = (0.0, -GRAVITY)
        self._rods: list[pymunk.Body | None] = [None] * self.num_envs
        self._rngs = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._prev_done = np.zeros(self.num_envs, dtype=bool)

    def _place(self, i: int) -> None:
        """(Re)draw pendulum i's start state from its own generator, as the single env's reset does."""
        if self._rods[i] is not None:
            self._space.remove(self._rods[i], *self._rods[i].constraints)
        phi = float(self._rngs[i].uniform(-np.pi, np.pi))
        w = float(self._rngs[i].uniform(-1.0, 1.0))
        self._rods[i] = add_rod(self._space, self.mass, self.length, phi, w)
        self._steps[i] = 0

    def _state(self) -> tuple[np.ndarray, np.ndarray]:
        angle = np.fromiter(map(_angle, self._rods), float, self.num_envs)
        return (angle + np.pi) % (2 * np.pi) - np.pi, np.fromiter(map(_angular_velocity, self._rods), float, self.num_envs)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if seed is not None:
            seeds = list(seed) if isinstance(seed, (list, tuple)) else [int(seed) + i for i in range(self.num_envs)]
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or {self.num_envs} ints, got {len(seeds)}")
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        for i in range(self.num_envs):
            self._place(i)
        self._prev_done[:] = False
        phi, w = self._state()
        return observation(phi, w, self.max_speed), {}

    def step(self, actions):
        if self._rods[0] is None:
            raise RuntimeError("call reset() before step()")
        a = real_array("actions", actions, finite=False)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"actions must be finite, got {a.ravel()}")
        if np.any(np.abs(a) > 1.0 + 1e-6):
            raise ValueError(f"actions must lie in [-1, 1], got min {a.min():.3g}, max {a.max():.3g}")
        a = np.clip(a[:, 0], -1.0, 1.0)
        phi, w = self._state()
        reward = swing_up_reward(phi, w, a)
        torques = (self.max_torque * a).tolist()
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            for rod, tau in zip(self._rods, torques):
                _set_torque(rod, tau)  # pymunk clears forces and torques after each step
            self._space.step(h)
        for rod in self._rods:
            if abs(_angular_velocity(rod)) > self.max_speed:
                rod.angular_velocity = float(np.sign(rod.angular_velocity) * self.max_speed)
        self._steps += 1
        truncated = self._steps >= self.max_episode_steps
        terminated = np.zeros(self.num_envs, dtype=bool)
        for i in np.flatnonzero(self._prev_done):  # next-step autoreset
            self._place(i)
        reward[self._prev_done] = 0.0
        truncated[self._prev_done] = False
        self._prev_done = truncated.copy()
        phi, w = self._state()
        if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(w))):
            raise ValueError(f"the pendulum simulation became non-finite; the parameters dt = {self.dt:g}, "
                             f"mass = {self.mass:g}, length = {self.length:g} are out of a physically sensible range")
        return observation(phi, w, self.max_speed), reward, terminated, truncated, {}

    def close_extras(self, **kwargs: Any) -> None:
        self._rods = [None] * self.num_envs
