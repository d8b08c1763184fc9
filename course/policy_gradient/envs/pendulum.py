"""``course/PendulumSwingUp-v0``: swing a pymunk pendulum up with a limited torque (lecture §3).

A rod of mass m and length l hangs on a pymunk ``PivotJoint``; the action is a torque
``τ = τ_max·a``, ``a ∈ [-1, 1]``, applied to the rod for ``substeps`` pymunk steps per action. The
torque limit is below the gravity torque ``m g l/2``, so the rod must be pumped up. With the angle
φ from upright (wrapped to [-π, π)), the reward is

    r = -(φ² + 0.1 φ̇² + 0.001 a²),

observation ``(cos φ, sin φ, φ̇)``; episodes are truncated after ``max_episode_steps`` (200).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pymunk
from gymnasium import spaces

from .._validation import count, number
from ._validation import validate_box_action
from .canvas import Canvas

__all__ = ["PendulumSwingUpEnv", "add_rod", "observation", "swing_up_reward", "GRAVITY"]

GRAVITY = 9.81


def add_rod(space: pymunk.Space, mass: float, length: float, phi: float, phidot: float) -> pymunk.Body:
    """Add a rod pinned at its end to the origin (``PivotJoint``) at angle φ from upright, rate φ̇."""
    m, l = mass, length
    rod = pymunk.Body(m, m * l * l / 12.0)
    rod.angle = phi
    rod.position = (-0.5 * l * np.sin(phi), 0.5 * l * np.cos(phi))  # pivot at the origin, φ = 0 upright
    rod.angular_velocity = phidot
    rod.velocity = (-0.5 * l * np.cos(phi) * phidot, -0.5 * l * np.sin(phi) * phidot)
    space.add(rod, pymunk.PivotJoint(space.static_body, rod, (0.0, 0.0)))
    return rod


def observation(phi: np.ndarray, phidot: np.ndarray, max_speed: float) -> np.ndarray:
    """``(cos φ, sin φ, clip(φ̇))`` as float32, shape ``phi.shape + (3,)``."""
    return np.stack([np.cos(phi), np.sin(phi), np.clip(phidot, -max_speed, max_speed)], axis=-1).astype(np.float32)


def swing_up_reward(phi, phidot, action):
    """``r = -(φ² + 0.1 φ̇² + 0.001 a²)`` with φ wrapped to [-π, π)."""
    return -(phi**2 + 0.1 * phidot**2 + 0.001 * action**2)


class PendulumSwingUpEnv(gym.Env):
    """Torque-limited pendulum swing-up simulated by pymunk (see module docstring).

    ## Action Space
    ``Box(-1, 1, (1,), float32)``.

    | Num | Action | Min | Max |
    |-----|--------|-----|-----|
    | 0 | torque on the rod as a fraction of ``max_torque`` (N·m) | -1 | 1 |

    ## Observation Space
    ``Box([-1, -1, -max_speed], [1, 1, max_speed], (3,), float32)``, φ the angle from upright.

    | Num | Observation | Min | Max |
    |-----|-------------|-----|-----|
    | 0 | cos φ | -1 | 1 |
    | 1 | sin φ | -1 | 1 |
    | 2 | angular velocity φ̇ (rad/s) | -max_speed | max_speed |

    ## Rewards
    ``r = -(φ² + 0.1 φ̇² + 0.001 a²)`` per step, φ wrapped to [-π, π): 0 is upright and at rest.

    ## Starting State
    ``φ ~ U(-π, π)``, ``φ̇ ~ U(-1, 1)``.

    ## Episode End
    Never terminates; truncated after ``max_episode_steps`` (200, registered).

    ## Arguments
    ``max_torque``, ``dt``, ``mass``, ``length``, ``max_speed`` (finite, > 0) and ``substeps``
    (integer ≥ 1), else ``ValueError`` — a NaN or infinite mass or length would abort the
    interpreter inside Chipmunk.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, render_mode: str | None = None, max_torque: float = 2.0, dt: float = 0.05, substeps: int = 5,
                 mass: float = 1.0, length: float = 1.0, max_speed: float = 12.0) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self.max_torque = number("max_torque", max_torque, 0.0, low_open=True)
        self.dt = number("dt", dt, 0.0, low_open=True)
        self.substeps = count("substeps", substeps)
        self.mass = number("mass", mass, 0.0, low_open=True)
        self.length = number("length", length, 0.0, low_open=True)
        self.max_speed = number("max_speed", max_speed, 0.0, low_open=True)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        high = np.array([1.0, 1.0, self.max_speed], dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self._space: pymunk.Space | None = None
        self._rod: pymunk.Body | None = None
        self._last_action = 0.0

    def _build(self, phi: float, phidot: float) -> None:
        space = pymunk.Space()
        space.gravity = (0.0, -GRAVITY)
        self._space, self._rod = space, add_rod(space, self.mass, self.length, phi, phidot)

    def _state(self) -> tuple[float, float]:
        phi = (self._rod.angle + np.pi) % (2 * np.pi) - np.pi
        return float(phi), float(self._rod.angular_velocity)

    def _obs(self) -> np.ndarray:
        phi, w = self._state()
        return observation(np.array(phi), np.array(w), self.max_speed)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        phi = float(self.np_random.uniform(-np.pi, np.pi))
        w = float(self.np_random.uniform(-1.0, 1.0))
        self._build(phi, w)
        self._last_action = 0.0
        return self._obs(), {}

    def step(self, action):
        if self._space is None:
            raise RuntimeError("call reset() before step()")
        a = float(validate_box_action(action, self.action_space)[0])
        phi, w = self._state()
        reward = swing_up_reward(phi, w, a)
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            self._rod.torque = self.max_torque * a  # pymunk clears forces and torques after each step
            self._space.step(h)
        if abs(self._rod.angular_velocity) > self.max_speed:
            self._rod.angular_velocity = float(np.sign(self._rod.angular_velocity) * self.max_speed)
        self._last_action = a
        obs = self._obs()
        if not np.all(np.isfinite(obs)):
            raise ValueError(f"the pendulum simulation became non-finite (observation {obs}); the parameters dt = {self.dt:g}, "
                             f"mass = {self.mass:g}, length = {self.length:g} are out of a physically sensible range")
        return obs, float(reward), False, False, {}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        c = Canvas(200, 200, (-1.3, 1.3, -1.3, 1.3))
        if self._rod is not None:
            tip = np.array(self._rod.local_to_world((0.0, 0.5 * self.length)))
            c.line((0.0, 0.0), tip, 0.1, (200, 80, 40))
            c.line((0.0, -1.15), (0.5 * self._last_action, -1.15), 0.06, (60, 120, 200))
        c.circle((0.0, 0.0), 0.05, (0, 0, 0))
        return c.image

    def close(self) -> None:
        self._space = self._rod = None
