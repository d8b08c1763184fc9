"""Feature maps: the policy class decides what a linear policy can learn (lecture §3.1, §3.3).

A policy linear in the raw observation cannot swing a torque-limited pendulum up: the torque must
pump energy in when the rod is low (its sign follows φ̇) and hold it when it is up (its sign
follows φ) — no single linear function of ``(cos φ, sin φ, φ̇)`` does both. The same Gaussian
policy on a few physically motivated features can. :class:`FeaturePolicy` composes any feature map
with any policy of :mod:`.policies` (``π_θ(u|x) = π_θ(u|φ(x))``, so ``∇_θ log π`` and the Fisher
matrix are those of the inner policy at the features), and the roll-outs keep the raw observations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ._validation import count, number, real_array
from .envs.pendulum import GRAVITY
from .policies import Policy

__all__ = ["FeatureMap", "SwingUpFeatures", "FeaturePolicy", "quadratic_features", "upright_fraction"]


class FeatureMap(Protocol):
    """``φ: (..., n_states) -> (..., n_features)``."""

    n_states: int
    n_features: int

    def __call__(self, states: np.ndarray) -> np.ndarray: ...


def _states(states: np.ndarray, n: int) -> np.ndarray:
    x = real_array("states", states)
    if x.ndim == 0 or x.shape[-1] != n:
        raise ValueError(f"states must have a last axis of length {n}, got shape {x.shape}")
    return x


@dataclass(frozen=True)
class SwingUpFeatures:
    """Energy-pumping and gated balancing features of ``course/PendulumSwingUp-v0`` observations.

    With ``(cos φ, sin φ, φ̇)`` (φ from upright), the rod's energy about the pivot
    ``E = ½ (m l²/3) φ̇² + m g (l/2) cos φ`` and ``E_top = m g l/2`` (at rest upright), the features are

        φ₁ = (E_top - E) φ̇ / (m g l ω₀)        energy pumping: a torque ∝ φ₁ gives dE/dt = τφ̇ ∝ (E_top - E) φ̇²,
        φ₂ = g(φ) sin φ,   φ₃ = g(φ) φ̇ / ω₀     balancing (PD on the upright), switched on near the top by
        g(φ) = exp(-φ² / (2 φ_h²)),

    ``ω₀ = sqrt(3g / (2l))`` (the rod's small-swing frequency) makes them O(1). The gate width is the
    angle the torque limit can still hold against gravity, ``φ_h = arcsin(τ_max / (m g l/2))``
    (0.42 rad for the default pendulum), not a tuned value. A policy linear in these three
    features (``θ = (k_E, k_p, k_d)``, ``k_E > 0``, ``k_p, k_d < 0``) swings up and balances.

    Examples
    --------
    At the bottom and moving, only the pumping feature is on; near the top, only the balancing ones:

    >>> feats = SwingUpFeatures()
    >>> round(feats.gate_width, 2)
    0.42
    >>> feats(np.array([[-1.0, 0.0, 2.0], [np.cos(0.1), np.sin(0.1), 0.0]])).round(3)
    array([[0.486, 0.   , 0.   ],
           [0.   , 0.097, 0.   ]])
    """

    mass: float = 1.0
    length: float = 1.0
    max_torque: float = 2.0
    gravity: float = GRAVITY
    n_states = 3  # (cos φ, sin φ, φ̇) ...
    n_features = 3  # ... to (φ₁, φ₂, φ₃)

    def __post_init__(self) -> None:
        for name in ("mass", "length", "max_torque", "gravity"):
            object.__setattr__(self, name, number(name, getattr(self, name), 0.0, low_open=True))

    @property
    def omega0(self) -> float:
        return float(np.sqrt(1.5 * self.gravity / self.length))

    @property
    def gate_width(self) -> float:
        return float(np.arcsin(min(1.0, self.max_torque / (0.5 * self.mass * self.gravity * self.length))))

    def energy(self, states: np.ndarray) -> np.ndarray:
        """``E - E_top = ½ (m l²/3) φ̇² + m g (l/2)(cos φ - 1)`` (zero at rest upright)."""
        x = _states(states, 3)
        m, l, g = self.mass, self.length, self.gravity
        return 0.5 * m * l * l / 3.0 * x[..., 2] ** 2 + 0.5 * m * g * l * (x[..., 0] - 1.0)

    def __call__(self, states: np.ndarray) -> np.ndarray:
        x = _states(states, 3)
        phi = np.arctan2(x[..., 1], x[..., 0])
        w = x[..., 2] / self.omega0
        gate = np.exp(-0.5 * (phi / self.gate_width) ** 2)
        pump = -self.energy(x) / (self.mass * self.gravity * self.length) * w
        return np.stack([pump, gate * x[..., 1], gate * w], axis=-1)


@dataclass(frozen=True)
class FeaturePolicy:
    """``π_θ(u|x) = inner.π_θ(u|φ(x))``: any policy of :mod:`.policies` on a feature map.

    Every method of the :class:`~course.policy_gradient.policies.Policy` protocol is the inner
    policy's at ``φ(x)``; roll-outs store the raw ``x``, so baselines and task measures see the state.

    Examples
    --------
    >>> from course.policy_gradient.policies import LinearGaussianPolicy
    >>> pol = FeaturePolicy(SwingUpFeatures(), LinearGaussianPolicy.with_std(3, 1, 0.3))
    >>> pol.n_states, pol.n_actions, pol.n_params
    (3, 1, 3)
    >>> pol.mode(np.array([3.0, -10.0, -10.0]), np.array([[-1.0, 0.0, 2.0]])).round(3)
    array([[1.458]])
    """

    features: FeatureMap
    inner: Policy

    def __post_init__(self) -> None:
        n_in = self.inner.n_states
        if n_in != self.features.n_features:
            raise ValueError(f"the inner policy takes {n_in} inputs but the feature map gives {self.features.n_features}")

    @property
    def n_states(self) -> int:
        return self.features.n_states

    @property
    def n_actions(self) -> int:
        return self.inner.n_actions

    @property
    def n_params(self) -> int:
        return self.inner.n_params

    def sample(self, theta, states, rng):
        return self.inner.sample(theta, self.features(states), rng)

    def mode(self, theta, states):
        return self.inner.mode(theta, self.features(states))

    def log_prob(self, theta, states, actions):
        return self.inner.log_prob(theta, self.features(states), actions)

    def grad_log_prob(self, theta, states, actions):
        return self.inner.grad_log_prob(theta, self.features(states), actions)

    def fisher(self, theta, states):
        return self.inner.fisher(theta, self.features(states))

    def kl(self, theta_old, theta_new, states):
        return self.inner.kl(theta_old, theta_new, self.features(states))


def quadratic_features(x: np.ndarray, cross_terms: bool = True) -> np.ndarray:
    """``[x, x_i x_j (i ≤ j)]`` (or ``[x, x²]`` without cross terms), shape ``(..., n + n(n+1)/2)``.

    The value of an LQR state is quadratic, ``V(x) = xᵀPx + c``; these are the features of a critic
    (or baseline) that can represent it.
    """
    x = real_array("x", x)
    if x.ndim < 1:
        raise ValueError(f"x must have a last (feature) axis, got shape {x.shape}")
    if not cross_terms:
        return np.concatenate([x, x**2], axis=-1)
    i, j = np.triu_indices(x.shape[-1])
    return np.concatenate([x, x[..., i] * x[..., j]], axis=-1)


def upright_fraction(states: np.ndarray, masks: np.ndarray, last: int = 50, tolerance: float = np.radians(15.0)) -> float:
    """Swing-up task measure: the fraction of roll-outs whose pendulum stays within ``tolerance`` of
    upright for all of their ``last`` steps (``states`` ``(N, T, 3)`` observations ``(cos φ, sin φ, φ̇)``)."""
    s = real_array("states", states)
    m = real_array("masks", masks) > 0
    if s.ndim != 3 or s.shape[-1] != 3 or m.shape != s.shape[:2]:
        raise ValueError(f"states must be (N, T, 3) and masks (N, T), got {s.shape} and {m.shape}")
    if not count("last", last) <= s.shape[1]:
        raise ValueError(f"last must lie in [1, {s.shape[1]}] (the horizon), got {last}")
    tolerance = number("tolerance", tolerance, 0.0, np.pi, low_open=True)
    phi = np.abs(np.arctan2(s[:, -last:, 1], s[:, -last:, 0]))
    return float(np.mean(np.all((phi < tolerance) & m[:, -last:], axis=1)))
