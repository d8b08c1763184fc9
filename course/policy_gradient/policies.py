"""Stochastic policies with likelihood-ratio machinery (lecture §3.1, §3.3, §3.4).

Policies are immutable descriptions of a *parameterisation*; the parameters θ are passed explicitly
(a flat vector of length ``n_params``, or the gain matrix Θ itself), so estimators and training loops
stay pure functions of θ. Every method is vectorised over a batch of states of shape
``(N, n_states)`` (or ``(N, T, n_states)``: leading axes are kept), and refuses a non-finite θ or
state with a ``ValueError`` (a NaN θ would otherwise act silently: "always action 0").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import scipy  # scipy.special is imported on first use (scipy's own lazy subpackages)

from ._validation import count, gain_matrix, generator, matrix, real_array

__all__ = ["Policy", "LinearGaussianPolicy", "SoftmaxPolicy", "LogisticPolicy"]


class Policy(Protocol):
    """What the estimators need from a policy π_θ(u|x)."""

    n_states: int
    n_actions: int
    n_params: int

    def sample(self, theta: np.ndarray, states: np.ndarray, rng: np.random.Generator) -> np.ndarray: ...
    def mode(self, theta: np.ndarray, states: np.ndarray) -> np.ndarray: ...
    def log_prob(self, theta: np.ndarray, states: np.ndarray, actions: np.ndarray) -> np.ndarray: ...
    def grad_log_prob(self, theta: np.ndarray, states: np.ndarray, actions: np.ndarray) -> np.ndarray: ...
    def fisher(self, theta: np.ndarray, states: np.ndarray) -> np.ndarray: ...
    def kl(self, theta_old: np.ndarray, theta_new: np.ndarray, states: np.ndarray) -> np.ndarray: ...


def _check_states(states: np.ndarray, n_states: int) -> np.ndarray:
    x = real_array("states", states, finite=False)
    if x.ndim == 0 or x.shape[-1] != n_states:
        raise ValueError(f"states must have last axis of length {n_states}, got shape {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError("states must be finite, got NaN or inf (check the environment's observations)")
    return x


def _features(x: np.ndarray, bias: bool) -> np.ndarray:
    return np.concatenate([x, np.ones(x.shape[:-1] + (1,))], axis=-1) if bias else x


def _check_sizes(policy) -> None:
    object.__setattr__(policy, "n_states", count("n_states", policy.n_states))
    object.__setattr__(policy, "n_actions", count("n_actions", policy.n_actions))


@dataclass(frozen=True)
class LinearGaussianPolicy:
    """``π_θ(u|x) = N(u; Θ φ(x), W)`` with ``φ(x) = x`` (or ``[x, 1]`` with ``bias=True``).

    ``Θ ∈ R^{m×d}`` is flattened row-major into θ (``n_params = m·d``). Lecture §3.3: ``∇_Θ log π =
    W⁻¹(u - Θφ) φᵀ``, i.e. ``∇_θ log π = W⁻¹ε ⊗ φ``; the Fisher matrix is ``W⁻¹ ⊗ E[φφᵀ]``.
    ``cov`` is W, finite, symmetric positive definite.
    """

    n_states: int
    n_actions: int
    cov: np.ndarray
    bias: bool = False
    _chol: np.ndarray = field(init=False, repr=False, compare=False)   # L, LLᵀ = W
    _cov_inv: np.ndarray = field(init=False, repr=False, compare=False)  # W⁻¹

    def __post_init__(self) -> None:
        _check_sizes(self)
        cov = matrix("cov", self.cov, (self.n_actions, self.n_actions))
        if not np.allclose(cov, cov.T):
            raise ValueError("cov must be symmetric")
        try:
            chol = np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            raise ValueError(f"cov must be positive definite, min eigenvalue {np.linalg.eigvalsh(cov).min():g}") from None
        object.__setattr__(self, "cov", cov)
        object.__setattr__(self, "_chol", chol)
        object.__setattr__(self, "_cov_inv", np.linalg.inv(cov))

    @classmethod
    def with_std(cls, n_states: int, n_actions: int, std: float | np.ndarray, bias: bool = False) -> "LinearGaussianPolicy":
        """The policy with ``W = diag(std²)``; ``std`` finite and positive (one value or one per action)."""
        s = real_array("std", std)
        if s.shape not in ((), (1,), (count("n_actions", n_actions),)):
            raise ValueError(f"std must be a number or have shape ({n_actions},), got {s.shape}")
        if not np.all(s > 0):
            raise ValueError(f"std must be positive, got {s}")
        return cls(n_states, n_actions, np.diag(np.broadcast_to(s, (n_actions,)) ** 2), bias)

    @property
    def n_features(self) -> int:
        return self.n_states + int(self.bias)

    @property
    def n_params(self) -> int:
        return self.n_actions * self.n_features

    def gain(self, theta: np.ndarray) -> np.ndarray:
        """Θ, shape ``(n_actions, n_features)``."""
        return gain_matrix(theta, self.n_actions, self.n_features)

    def mode(self, theta: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Mean action ``Θ φ(x)``, shape ``states.shape[:-1] + (m,)``."""
        return _features(_check_states(states, self.n_states), self.bias) @ self.gain(theta).T

    def sample(self, theta: np.ndarray, states: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``u = Θφ(x) + L z``, ``LLᵀ = W``, ``z ~ N(0, I)``."""
        mean = self.mode(theta, states)
        return mean + generator(rng).standard_normal(mean.shape) @ self._chol.T

    def _residual(self, theta, states, actions):
        mean = self.mode(theta, states)
        u = real_array("actions", actions, mean.shape)
        return u - mean

    def log_prob(self, theta: np.ndarray, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``log N(u; Θφ, W) = -½ εᵀW⁻¹ε - ½ log det(2πW)``."""
        eps = self._residual(theta, states, actions)
        _, logdet = np.linalg.slogdet(2 * np.pi * self.cov)
        return -0.5 * np.einsum("...i,ij,...j->...", eps, self._cov_inv, eps) - 0.5 * logdet

    def grad_log_prob(self, theta: np.ndarray, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``∇_θ log π(u|x) = vec(W⁻¹(u - Θφ) φᵀ)``, shape ``states.shape[:-1] + (n_params,)`` (lecture §3.3)."""
        eps = self._residual(theta, states, actions)
        phi = _features(_check_states(states, self.n_states), self.bias)
        we = eps @ self._cov_inv  # W symmetric
        return (we[..., :, None] * phi[..., None, :]).reshape(eps.shape[:-1] + (self.n_params,))

    def fisher(self, theta: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Per-step Fisher averaged over the given states: ``W⁻¹ ⊗ mean(φφᵀ)`` (exact in the action)."""
        phi = _features(_check_states(states, self.n_states), self.bias).reshape(-1, self.n_features)
        return np.kron(self._cov_inv, phi.T @ phi / len(phi))

    def kl(self, theta_old: np.ndarray, theta_new: np.ndarray, states: np.ndarray) -> np.ndarray:
        """``KL(π_old(·|x) ‖ π_new(·|x)) = ½ ΔμᵀW⁻¹Δμ`` per state (same covariance)."""
        d = self.mode(theta_new, states) - self.mode(theta_old, states)
        return 0.5 * np.einsum("...i,ij,...j->...", d, self._cov_inv, d)


class _ScaledLinearFeatures:
    """``φ(x) = [x / state_scale, 1]``: the features the discrete policies are linear in.

    ``state_scale`` is a fixed re-parameterisation of the states (lecture §3.2 box), e.g.
    :data:`course.policy_gradient.envs.CARTPOLE_STATE_SCALE`.
    """

    n_states: int
    bias: bool
    state_scale: np.ndarray | None

    def _check_fields(self) -> None:
        _check_sizes(self)
        if self.state_scale is not None:
            scale = real_array("state_scale", self.state_scale, (self.n_states,))
            if not np.all(scale > 0):
                raise ValueError(f"state_scale must be {self.n_states} positive numbers, got {scale}")
            object.__setattr__(self, "state_scale", scale)

    @property
    def n_features(self) -> int:
        return self.n_states + int(self.bias)

    def _phi(self, states: np.ndarray) -> np.ndarray:
        x = _check_states(states, self.n_states)
        if self.state_scale is not None:
            x = x / self.state_scale
        return _features(x, self.bias)

    def _check_actions(self, actions, shape):
        a = np.asarray(actions)
        if a.shape != shape or not np.issubdtype(a.dtype, np.integer) or np.any((a < 0) | (a >= self.n_actions)):
            raise ValueError(f"actions must be integers in [0, {self.n_actions}) with shape {shape}, got {a.dtype} {a.shape}")
        return a


@dataclass(frozen=True)
class SoftmaxPolicy(_ScaledLinearFeatures):
    """``π_θ(a|x) = softmax(Θ φ(x))_a`` for ``n_actions`` discrete actions, ``φ(x) = [x/scale, 1]``.

    ``Θ ∈ R^{n_actions×d}`` flattened row-major. Lecture §3.3: ``∇_Θ log π(a|x) = (e_a - π(·|x)) φ(x)ᵀ``;
    the Fisher matrix is ``E[(diag π - ππᵀ) ⊗ φφᵀ]``. The parameterisation is redundant (adding the
    same vector to every row of Θ changes nothing), so this Fisher matrix is singular: its natural
    gradient needs a regularised (or minimum-norm) solve (lecture §3.4, "brittle inverse").
    Log-probabilities come from the log-sum-exp form ``z_a - log Σ_b exp z_b``, exact far in the tail.
    """

    n_states: int
    n_actions: int
    bias: bool = True
    state_scale: np.ndarray | None = None

    def __post_init__(self) -> None:
        self._check_fields()
        if self.n_actions < 2:
            raise ValueError(f"a softmax policy needs at least 2 actions, got n_actions={self.n_actions}")

    @property
    def n_params(self) -> int:
        return self.n_actions * self.n_features

    def gain(self, theta: np.ndarray) -> np.ndarray:
        """Θ, shape ``(n_actions, n_features)``."""
        return gain_matrix(theta, self.n_actions, self.n_features)

    def logits(self, theta: np.ndarray, states: np.ndarray) -> np.ndarray:
        """``z = Θφ(x)``, shape ``states.shape[:-1] + (n_actions,)``."""
        return self._phi(states) @ self.gain(theta).T

    def probs(self, theta: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Action probabilities ``softmax(z)``, shape ``states.shape[:-1] + (n_actions,)``."""
        return scipy.special.softmax(self.logits(theta, states), axis=-1)

    def mode(self, theta: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Greedy action ``argmax_a (Θφ)_a`` (integers)."""
        return np.argmax(self.logits(theta, states), axis=-1)

    def sample(self, theta: np.ndarray, states: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Inverse-CDF sampling from the categorical distribution, one uniform per state."""
        p = self.probs(theta, states)
        u = generator(rng).random(p.shape[:-1] + (1,))
        return np.minimum((np.cumsum(p, axis=-1) < u).sum(axis=-1), self.n_actions - 1)

    def log_prob(self, theta: np.ndarray, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``log π(a|x) = z_a - log Σ_b exp z_b`` (log-sum-exp: no underflow to -inf)."""
        logp = scipy.special.log_softmax(self.logits(theta, states), axis=-1)
        a = self._check_actions(actions, logp.shape[:-1])
        return np.take_along_axis(logp, a[..., None], axis=-1)[..., 0]

    def grad_log_prob(self, theta: np.ndarray, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``vec((e_a - π(·|x)) φ(x)ᵀ)``, shape ``states.shape[:-1] + (n_params,)`` (lecture §3.3)."""
        p = self.probs(theta, states)
        a = self._check_actions(actions, p.shape[:-1])
        phi = self._phi(states)
        d = np.eye(self.n_actions)[a] - p
        return (d[..., :, None] * phi[..., None, :]).reshape(p.shape[:-1] + (self.n_params,))

    def fisher(self, theta: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Per-step Fisher averaged over states, exact in the action: ``mean((diag π - ππᵀ) ⊗ φφᵀ)``."""
        p = self.probs(theta, states).reshape(-1, self.n_actions)
        phi = self._phi(states).reshape(-1, self.n_features)
        cov = np.einsum("na,ab->nab", p, np.eye(self.n_actions)) - p[:, :, None] * p[:, None, :]
        f = np.einsum("nab,ni,nj->aibj", cov, phi, phi) / len(p)
        return f.reshape(self.n_params, self.n_params)

    def kl(self, theta_old: np.ndarray, theta_new: np.ndarray, states: np.ndarray) -> np.ndarray:
        """``Σ_a π_old(a|x) (log π_old(a|x) - log π_new(a|x))`` per state (log-sum-exp forms)."""
        lpo = scipy.special.log_softmax(self.logits(theta_old, states), axis=-1)
        lpn = scipy.special.log_softmax(self.logits(theta_new, states), axis=-1)
        return np.sum(np.exp(lpo) * (lpo - lpn), axis=-1)


@dataclass(frozen=True)
class LogisticPolicy(_ScaledLinearFeatures):
    """Two actions with one logit difference: ``π_θ(a=1|x) = σ(θᵀφ(x))``, ``φ(x) = [x/scale, 1]``.

    This is the 2-action softmax with the redundancy removed (``θ = Θ₁ - Θ₀``, ``n_params = n_states+1``
    instead of ``2(n_states+1)``), so its Fisher matrix is non-singular (lecture §3.4) and the natural
    gradient needs no regularising pseudo-inverse. Lecture §3.3: ``∇_θ log π(a|x) = (a - σ(θᵀφ)) φ``;
    per-state Fisher ``σ(1-σ) φφᵀ``; Bernoulli KL. Actions are the integers 0 and 1 (``Discrete(2)``).
    """

    n_states: int
    bias: bool = True
    state_scale: np.ndarray | None = None
    n_actions: int = 2

    def __post_init__(self) -> None:
        self._check_fields()
        if self.n_actions != 2:
            raise ValueError(f"a logistic policy has exactly 2 actions, got n_actions={self.n_actions}")

    @property
    def n_params(self) -> int:
        return self.n_features

    def logit(self, theta: np.ndarray, states: np.ndarray) -> np.ndarray:
        """``z = θᵀφ(x) = log π(1|x) - log π(0|x)``, shape ``states.shape[:-1]``."""
        return self._phi(states) @ gain_matrix(theta, 1, self.n_features)[0]

    def probs(self, theta: np.ndarray, states: np.ndarray) -> np.ndarray:
        """``[1 - σ(z), σ(z)]``, shape ``states.shape[:-1] + (2,)`` (same layout as :class:`SoftmaxPolicy`)."""
        p1 = scipy.special.expit(self.logit(theta, states))
        return np.stack([1.0 - p1, p1], axis=-1)

    def mode(self, theta: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Greedy action ``1[θᵀφ(x) > 0]`` (integers)."""
        return (self.logit(theta, states) > 0).astype(np.int64)

    def sample(self, theta: np.ndarray, states: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``a = 1[u < σ(z)]`` with one uniform ``u`` per state."""
        p1 = scipy.special.expit(self.logit(theta, states))
        return (generator(rng).random(p1.shape) < p1).astype(np.int64)

    def log_prob(self, theta: np.ndarray, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``log π(a|x) = -log(1 + exp(-(2a-1) z))`` (stable softplus form)."""
        z = self.logit(theta, states)
        a = self._check_actions(actions, z.shape)
        return -np.logaddexp(0.0, -(2 * a - 1) * z)

    def grad_log_prob(self, theta: np.ndarray, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``∇_θ log π(a|x) = (a - σ(θᵀφ)) φ(x)``, shape ``states.shape[:-1] + (n_params,)`` (lecture §3.3)."""
        p1 = scipy.special.expit(self.logit(theta, states))
        a = self._check_actions(actions, p1.shape)
        return (a - p1)[..., None] * self._phi(states)

    def fisher(self, theta: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Per-step Fisher averaged over states, exact in the action: ``mean(σ(1-σ) φφᵀ)``."""
        p1 = scipy.special.expit(self.logit(theta, states)).reshape(-1)
        phi = self._phi(states).reshape(-1, self.n_features)
        return (phi * (p1 * (1 - p1))[:, None]).T @ phi / len(p1)

    def kl(self, theta_old: np.ndarray, theta_new: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Bernoulli ``KL = Σ_a π_old(a|x) log(π_old(a|x)/π_new(a|x))`` per state, from log-sigmoids."""
        zo, zn = self.logit(theta_old, states), self.logit(theta_new, states)
        lo1, lo0 = -np.logaddexp(0.0, -zo), -np.logaddexp(0.0, zo)
        ln1, ln0 = -np.logaddexp(0.0, -zn), -np.logaddexp(0.0, zn)
        return np.exp(lo1) * (lo1 - ln1) + np.exp(lo0) * (lo0 - ln0)
