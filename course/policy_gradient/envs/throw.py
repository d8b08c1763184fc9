"""``course/Throw-v0``: a two-link arm throws a ball at a target (lecture §3, motor primitives).

In the spirit of Peters & Schaal's motor-primitive experiments: the *action* of this one-step
(episodic) task is the parameter vector of a movement primitive. The arm (two links on pymunk
``PivotJoint``s, driven by ``SimpleMotor``s with limited torque) follows desired joint velocities

    q̇_j(t) = v_max Σ_i a_{j,i} ψ_i(t),    ψ_i(t) = exp(-(t - c_i)² / (2 w²)) (normalised RBFs),

for ``t ∈ [0, T]``; the ball, held at the hand by a pivot joint, is released at ``t = T`` and flies until
it hits the ground (a pymunk collision callback records the landing point). Reward

    r = -|x_land - x_target| - c_effort · ‖a‖² / dim(a).

Observation: the target distance, normalised to [0, 1] over ``target_range``; it is drawn at reset.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pymunk
from gymnasium import spaces

from .._validation import count, number, real_array
from ._validation import validate_box_action
from .canvas import Canvas

__all__ = ["ThrowEnv"]

_BALL, _GROUND = 1, 2


class ThrowEnv(gym.Env):
    """Episodic throwing with a 2-link pymunk arm; one step = one throw (see module docstring).

    ## Action Space
    ``Box(-1, 1, (2·n_basis,), float32)``: the movement-primitive weights ``a_{j,i}``, row-major —
    the first ``n_basis`` entries drive the shoulder, the next ``n_basis`` the elbow.

    | Num | Action | Min | Max |
    |-----|--------|-----|-----|
    | 0 … n_basis-1 | shoulder weight ``a_{0,i}`` of basis ψ_i (× ``max_joint_speed`` rad/s) | -1 | 1 |
    | n_basis … 2·n_basis-1 | elbow weight ``a_{1,i}`` | -1 | 1 |

    ## Observation Space
    ``Box(0, 1, (1,), float32)``.

    | Num | Observation | Min | Max |
    |-----|-------------|-----|-----|
    | 0 | target distance, ``(x_target - low) / (high - low)`` over ``target_range`` | 0 | 1 |

    ## Rewards
    ``r = -|x_land - x_target| - effort_cost · ‖a‖² / dim(a)`` for the one throw.

    ## Starting State
    The arm at rest with the hand low and behind the shoulder (``q = (-π/2 - 0.6, 0.9)``), the ball in
    the hand; ``x_target ~ U(target_range)``, or ``reset(options={"target": x})``.

    ## Episode End
    Terminates after the one step (the throw); registered with ``max_episode_steps=1``.

    ## Arguments
    ``n_basis`` (integer ≥ 1), ``target_range`` (``0 < low < high``), ``effort_cost`` (≥ 0),
    ``movement_time``, ``max_joint_speed``, ``max_torque``, ``dt`` (≤ ``movement_time``) and
    ``max_flight_time`` (> 0): all finite, else ``ValueError`` — a negative or NaN motor torque
    would abort the interpreter inside Chipmunk.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        render_mode: str | None = None,
        n_basis: int = 3,
        target_range: tuple[float, float] = (1.5, 4.0),
        effort_cost: float = 0.1,
        movement_time: float = 0.4,
        max_joint_speed: float = 8.0,
        max_torque: float = 60.0,
        dt: float = 1.0 / 240.0,
        max_flight_time: float = 3.0,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        bounds = real_array("target_range", target_range, (2,))
        lo, hi = float(bounds[0]), float(bounds[1])
        if not 0 < lo < hi:
            raise ValueError(f"target_range must be (low, high) with 0 < low < high, got {target_range!r}")
        self.render_mode = render_mode
        self.n_basis = count("n_basis", n_basis)
        self.target_range = (lo, hi)
        self.effort_cost = number("effort_cost", effort_cost, 0.0)
        self.movement_time = number("movement_time", movement_time, 0.0, low_open=True)
        self.max_joint_speed = number("max_joint_speed", max_joint_speed, 0.0, low_open=True)
        self.max_torque = number("max_torque", max_torque, 0.0, low_open=True)
        self.dt = number("dt", dt, 0.0, self.movement_time, low_open=True)
        self.max_flight_time = number("max_flight_time", max_flight_time, 0.0, low_open=True)
        self.shoulder = np.array([0.0, 1.0])
        self.lengths = (0.5, 0.4)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2 * self.n_basis,), dtype=np.float32)
        self.observation_space = spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32)
        self._centres = np.linspace(0.0, self.movement_time, self.n_basis + 2)[1:-1] if self.n_basis > 1 else np.array([0.5 * self.movement_time])
        self._width = self.movement_time / (self.n_basis + 1)
        self.target = 0.5 * (lo + hi)
        self._path: list[tuple[float, float]] = []
        self._arm_pose: tuple[np.ndarray, np.ndarray] | None = None
        self._landing: float | None = None

    # ------------------------------------------------------------------ physics
    def _build(self) -> dict[str, Any]:
        space = pymunk.Space()
        space.gravity = (0.0, -9.81)
        ground = pymunk.Segment(space.static_body, (-5.0, 0.0), (20.0, 0.0), 0.01)
        ground.collision_type = _GROUND
        ground.friction = 1.0
        l1, l2 = self.lengths
        q1, q2 = -np.pi / 2 - 0.6, 0.9  # hand low and behind the shoulder
        up = self.shoulder
        d1 = np.array([np.cos(q1), np.sin(q1)])
        elbow = up + l1 * d1
        d2 = np.array([np.cos(q1 + q2), np.sin(q1 + q2)])
        hand = elbow + l2 * d2

        def link(length, mass, a, direction):
            body = pymunk.Body(mass, mass * length**2 / 12.0)
            body.position = tuple(a + 0.5 * length * direction)
            body.angle = float(np.arctan2(direction[1], direction[0]))
            return body

        upper = link(l1, 2.0, up, d1)
        fore = link(l2, 1.0, elbow, d2)
        ball = pymunk.Body(0.15, pymunk.moment_for_circle(0.15, 0, 0.04))
        ball.position = tuple(hand)
        ball_shape = pymunk.Circle(ball, 0.04)
        ball_shape.collision_type = _BALL
        ball_shape.friction = 1.0
        shoulder_joint = pymunk.PivotJoint(space.static_body, upper, tuple(up))
        elbow_joint = pymunk.PivotJoint(upper, fore, tuple(elbow))
        grip = pymunk.PivotJoint(fore, ball, tuple(hand))
        m1 = pymunk.SimpleMotor(space.static_body, upper, 0.0)
        m2 = pymunk.SimpleMotor(upper, fore, 0.0)
        for m in (m1, m2):
            m.max_force = self.max_torque
        space.add(ground, upper, fore, ball, ball_shape, shoulder_joint, elbow_joint, grip, m1, m2)
        state = {"space": space, "upper": upper, "fore": fore, "ball": ball, "grip": grip, "motors": (m1, m2), "landing": None}

        def begin(arbiter, space_, data):
            if state["landing"] is None:
                state["landing"] = float(arbiter.contact_point_set.points[0].point_a.x) if arbiter.contact_point_set.points else float(ball.position.x)

        space.on_collision(_BALL, _GROUND, begin=begin)
        return state

    def _basis(self, t: float) -> np.ndarray:
        psi = np.exp(-0.5 * ((t - self._centres) / self._width) ** 2)
        return psi / psi.sum()

    def _arm_points(self, st) -> tuple[np.ndarray, np.ndarray]:
        l1, l2 = self.lengths
        u, f = st["upper"], st["fore"]
        elbow = np.array(u.local_to_world((0.5 * l1, 0.0)))
        hand = np.array(f.local_to_world((0.5 * l2, 0.0)))
        return elbow, hand

    def simulate(self, action: np.ndarray) -> dict[str, Any]:
        """Run one throw for a validated action; returns landing point, path and effort."""
        a = validate_box_action(action, self.action_space).reshape(2, self.n_basis)
        st = self._build()
        space, m1, m2 = st["space"], *st["motors"]
        path = []
        n_move = int(round(self.movement_time / self.dt))
        for i in range(n_move):
            rates = self.max_joint_speed * a @ self._basis(i * self.dt)
            # pymunk's SimpleMotor drives w_b - w_a = -rate
            m1.rate, m2.rate = -float(rates[0]), -float(rates[1])
            space.step(self.dt)
            if i % 4 == 0:
                path.append(tuple(st["ball"].position))
        arm = self._arm_points(st)
        space.remove(st["grip"])
        ball = st["ball"]
        release_v = tuple(ball.velocity)
        m1.rate = m2.rate = 0.0
        t = 0.0
        while st["landing"] is None and t < self.max_flight_time:
            space.step(self.dt)
            t += self.dt
            if int(round(t / self.dt)) % 4 == 0:
                path.append(tuple(ball.position))
        landing = st["landing"] if st["landing"] is not None else float(ball.position.x)
        if not np.isfinite(landing):
            raise ValueError(f"the throw simulation became non-finite (landing point {landing}); dt = {self.dt:g}, "
                             f"max_torque = {self.max_torque:g}, max_joint_speed = {self.max_joint_speed:g} are out of range")
        path.append(tuple(ball.position))
        return {"landing_x": float(landing), "flight_time": t, "path": path, "arm": arm, "release_velocity": release_v,
                "effort": float(np.mean(a**2))}

    # ------------------------------------------------------------------ gym API
    def _obs(self) -> np.ndarray:
        lo, hi = self.target_range
        return np.array([(self.target - lo) / (hi - lo)], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        lo, hi = self.target_range
        if options and "target" in options:
            t = float(options["target"])
            if not lo <= t <= hi:
                raise ValueError(f"options['target'] must lie in {self.target_range}, got {t}")
            self.target = t
        else:
            self.target = float(self.np_random.uniform(lo, hi))
        st = self._build()
        self._arm_pose = self._arm_points(st)
        self._path = [tuple(st["ball"].position)]
        self._landing = None
        return self._obs(), {"target": self.target}

    def step(self, action):
        out = self.simulate(action)
        self._path, self._arm_pose, self._landing = out["path"], out["arm"], out["landing_x"]
        miss = abs(out["landing_x"] - self.target)
        reward = -miss - self.effort_cost * out["effort"]
        info = {"target": self.target, "landing_x": out["landing_x"], "miss": miss, "flight_time": out["flight_time"]}
        return self._obs(), float(reward), True, False, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        c = Canvas(320, 160, (-1.0, 5.5, -0.25, 3.0))
        c.line((-1.0, 0.0), (5.5, 0.0), 0.04, (90, 90, 90))
        c.line((self.target, 0.0), (self.target, 0.25), 0.05, (200, 30, 30))
        if len(self._path) > 1:
            c.polyline(self._path, 0.02, (120, 160, 230))
        if self._arm_pose is not None:
            elbow, hand = self._arm_pose
            c.line(self.shoulder, elbow, 0.07, (40, 40, 40))
            c.line(elbow, hand, 0.06, (70, 70, 70))
            c.circle(self.shoulder, 0.05, (0, 0, 0))
        c.circle(self._path[-1], 0.06, (30, 90, 200))
        return c.image

    def close(self) -> None:
        pass
