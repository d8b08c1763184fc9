"""Linear-quadratic regulator with a linear Gaussian policy: the task whose gradient is known.

Lecture §3.1–§3.4. Dynamics and reward

    x_{k+1} = A x_k + B u_k + w_k,   w_k ~ N(0, Σ_w),   x_0 ~ N(0, Σ₀),
    r_k     = -(x_kᵀ Q x_k + u_kᵀ R u_k),

policy (Peters' sign, ``u = +θx``)

    u_k ~ π_θ(u | x_k) = N(θ x_k, W),   θ ∈ R^{m×n}, flattened row-major to K = m·n parameters,

and return ``J(θ) = E[Σ_{k=0}^{H-1} γ^k r_k]`` (``horizon=None``: the infinite discounted sum).
With the closed loop ``A_θ = A + Bθ``, ``Q_θ = Q + θᵀRθ`` and ``N = B W Bᵀ + Σ_w`` the second moments
``Σ_k = E[x_k x_kᵀ]`` obey ``Σ_{k+1} = A_θ Σ_k A_θᵀ + N`` and the value matrices
``P_k = Q_θ + γ A_θᵀ P_{k+1} A_θ`` (``P_H = 0``), so that, in closed form,

    J(θ)   = -Σ_k γ^k [tr(Q_θ Σ_k) + tr(R W)],
    ∇_θ J  = -2 Σ_k γ^k [(R + γ Bᵀ P_{k+1} B) θ + γ Bᵀ P_{k+1} A] Σ_k,
    F_traj = W⁻¹ ⊗ Σ_k Σ_k        (Fisher matrix of the trajectory distribution p_θ(τ)).

For ``horizon=None`` the sums become discrete Lyapunov equations (Fazel et al. 2018, discounted with
action noise), solved with :func:`scipy.linalg.solve_discrete_lyapunov`:
``P = Q_θ + γ A_θᵀ P A_θ``, ``Σ_γ = Σ₀ + γ A_θ Σ_γ A_θᵀ + γ/(1-γ) N`` and
``J = -[tr(P Σ₀) + (tr(RW) + γ tr(P N))/(1-γ)]``, ``∇_θ J = -2[(R + γBᵀPB)θ + γBᵀPA] Σ_γ``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy  # scipy.linalg, scipy.optimize are imported on first use (scipy's own lazy subpackages)

from ._validation import count, generator, matrix, number, option, real_array
from .policies import LinearGaussianPolicy, Policy
from .trajectories import Trajectories, discounted_returns

__all__ = [
    "LQR",
    "closed_loop",
    "state_moments",
    "value_matrices",
    "expected_return",
    "return_gradient",
    "fisher_matrix",
    "optimal_theta",
    "optimal_return",
    "simulate",
    "sample_returns",
    "return_moments",
    "default_lqr",
    "ill_conditioned_lqr",
    "rescale_states",
]


def _check_psd(name: str, m: np.ndarray, strict: bool) -> None:
    if not np.allclose(m, m.T, atol=1e-12 * max(1.0, np.abs(m).max())):
        raise ValueError(f"{name} must be symmetric")
    lo = np.linalg.eigvalsh(m).min()
    if not (lo > 0 if strict else lo >= -1e-12 * max(1.0, np.abs(m).max())):
        raise ValueError(f"{name} must be positive {'definite' if strict else 'semi-definite'}, min eigenvalue {lo:g}")


@dataclass(frozen=True)
class LQR:
    """An LQR task ``(A, B, Q, R, Σ₀, W, γ, H)`` (lecture §3.1); see the module docstring.

    ``W`` is the covariance of the policy's exploration noise (fixed, not learned); ``horizon`` is the
    number of steps H (``None``: infinite, then ``gamma < 1`` is required); ``process_noise`` is Σ_w.
    The task hands out its policy, :attr:`policy`, the linear Gaussian policy ``N(θx, W)`` whose
    return, gradient and Fisher matrix the functions of this module give in closed form.
    """

    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    Sigma0: np.ndarray
    W: np.ndarray
    gamma: float = 1.0
    horizon: int | None = 20
    process_noise: np.ndarray | None = None
    name: str = "lqr"
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        a = np.atleast_2d(real_array("A", self.A))
        if a.ndim != 2 or a.shape[0] != a.shape[1]:
            raise ValueError(f"A must be square, got shape {a.shape}")
        n = a.shape[0]
        b = real_array("B", self.B)
        b = b.reshape(n, -1) if b.ndim < 2 and b.size % n == 0 else b
        if b.ndim != 2 or b.shape[0] != n or b.shape[1] < 1:
            raise ValueError(f"B must have shape ({n}, m), got {b.shape}")
        m = b.shape[1]
        object.__setattr__(self, "A", a)
        object.__setattr__(self, "B", b)
        if self.process_noise is None:
            object.__setattr__(self, "process_noise", np.zeros((n, n)))
        for k, shape in (("Q", (n, n)), ("R", (m, m)), ("Sigma0", (n, n)), ("W", (m, m)), ("process_noise", (n, n))):
            object.__setattr__(self, k, matrix(k, getattr(self, k), shape))
        for k, strict in (("Q", False), ("R", True), ("Sigma0", False), ("W", True), ("process_noise", False)):
            _check_psd(k, getattr(self, k), strict)
        object.__setattr__(self, "gamma", number("gamma", self.gamma, 0.0, 1.0, low_open=True))
        if self.horizon is None:
            if not self.gamma < 1.0:
                raise ValueError("an infinite horizon (horizon=None) needs gamma < 1")
        else:
            object.__setattr__(self, "horizon", count("horizon (a positive integer, or None)", self.horizon))

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_actions(self) -> int:
        return self.B.shape[1]

    @property
    def n_params(self) -> int:
        return self.n_states * self.n_actions

    @property
    def noise_input(self) -> np.ndarray:
        """``N = B W Bᵀ + Σ_w``, the covariance injected into the state every step."""
        return self.B @ self.W @ self.B.T + self.process_noise

    @property
    def policy(self) -> LinearGaussianPolicy:
        """The task's policy ``u ~ N(θx, W)``, ``θ ∈ R^{m×n}`` flattened row-major (K = m·n parameters)."""
        if "policy" not in self._cache:
            self._cache["policy"] = LinearGaussianPolicy(self.n_states, self.n_actions, self.W)
        return self._cache["policy"]

    @property
    def simulated_horizon(self) -> int:
        """Steps per simulated roll-out: ``horizon``, or ``⌈10/(1-γ)⌉`` for ``horizon=None`` (γ^T < e⁻¹⁰)."""
        return self.horizon if self.horizon is not None else int(np.ceil(10 / (1 - self.gamma)))


def closed_loop(task: LQR, theta: np.ndarray) -> np.ndarray:
    """Closed-loop matrix ``A_θ = A + B θ`` (policy mean ``u = θx``)."""
    return task.A + task.B @ task.policy.gain(theta)


def _spectral_ok(task: LQR, acl: np.ndarray) -> bool:
    return np.sqrt(task.gamma) * np.abs(np.linalg.eigvals(acl)).max() < 1.0


def _no_overflow(what: str, values: np.ndarray, acl: np.ndarray) -> np.ndarray:
    """``values``, or ``ValueError`` if the closed loop blew them past double precision (J would be NaN)."""
    if not np.all(np.isfinite(values)):
        radius = float(np.abs(np.linalg.eigvals(acl)).max()) if np.all(np.isfinite(acl)) else float("inf")
        raise ValueError(f"the {what} overflow over the horizon: the closed loop A + Bθ has spectral radius {radius:.3g}, "
                         "so J(θ) is -inf in double precision")
    return values


def state_moments(task: LQR, theta: np.ndarray) -> np.ndarray:
    """Second moments ``Σ_k = E[x_k x_kᵀ]``, ``Σ_{k+1} = A_θ Σ_k A_θᵀ + N``, shape ``(H, n, n)``.

    For ``horizon=None`` returns the single discounted sum ``Σ_γ = Σ_k γ^k Σ_k`` with shape ``(1, n, n)``,
    from ``Σ_γ = Σ₀ + γ A_θ Σ_γ A_θᵀ + γ/(1-γ) N`` (scipy.linalg.solve_discrete_lyapunov).
    """
    acl = closed_loop(task, theta)
    noise = task.noise_input
    if task.horizon is None:
        if not _spectral_ok(task, acl):
            raise ValueError("the closed loop sqrt(γ)(A + Bθ) is unstable: the infinite-horizon return is -inf")
        g = task.gamma
        sig = scipy.linalg.solve_discrete_lyapunov(np.sqrt(g) * acl, task.Sigma0 + g / (1 - g) * noise)
        return sig[None]
    out = np.empty((task.horizon, task.n_states, task.n_states))
    out[0] = task.Sigma0
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(1, task.horizon):
            out[k] = acl @ out[k - 1] @ acl.T + noise
    return _no_overflow("state moments", out, acl)


def value_matrices(task: LQR, theta: np.ndarray) -> np.ndarray:
    """Cost-to-go matrices ``P_k = Q_θ + γ A_θᵀ P_{k+1} A_θ``, ``P_H = 0``; shape ``(H+1, n, n)``.

    For ``horizon=None`` the stationary ``P`` (Lyapunov equation), shape ``(1, n, n)``.
    """
    th = task.policy.gain(theta)
    acl = closed_loop(task, th)
    g = task.gamma
    if task.horizon is None:
        if not _spectral_ok(task, acl):
            raise ValueError("the closed loop sqrt(γ)(A + Bθ) is unstable: the infinite-horizon return is -inf")
        return scipy.linalg.solve_discrete_lyapunov(np.sqrt(g) * acl.T, task.Q + th.T @ task.R @ th)[None]
    out = np.zeros((task.horizon + 1, task.n_states, task.n_states))
    with np.errstate(over="ignore", invalid="ignore"):
        q_th = task.Q + th.T @ task.R @ th
        for k in range(task.horizon - 1, -1, -1):
            out[k] = q_th + g * acl.T @ out[k + 1] @ acl
    return _no_overflow("value matrices", out, acl)


def expected_return(task: LQR, theta: np.ndarray) -> float:
    """Closed-form ``J(θ) = -Σ_{k<H} γ^k [tr(Q_θ Σ_k) + tr(RW)]`` (lecture §3.1).

    Infinite horizon: ``J = -[tr(P Σ₀) + (tr(RW) + γ tr(P N))/(1-γ)]``.
    """
    th = task.policy.gain(theta)
    g = task.gamma
    trw = float(np.trace(task.R @ task.W))
    if task.horizon is None:
        p = value_matrices(task, th)[0]
        return -float(np.trace(p @ task.Sigma0) + (trw + g * np.trace(p @ task.noise_input)) / (1 - g))
    sig = state_moments(task, th)
    q_th = task.Q + th.T @ task.R @ th
    w = g ** np.arange(task.horizon)
    return -float(np.sum(w * (np.einsum("ij,kji->k", q_th, sig) + trw)))


def return_gradient(task: LQR, theta: np.ndarray) -> np.ndarray:
    """Closed-form ``∇_θ J = -2 Σ_k γ^k [(R + γBᵀP_{k+1}B)θ + γBᵀP_{k+1}A] Σ_k``, flat (length K).

    Lecture §3.1; the LQR policy-gradient theorem (Fazel et al. 2018, with ``∇_θ = -∇_K`` for
    ``u = +θx``). Infinite horizon: ``-2[(R + γBᵀPB)θ + γBᵀPA] Σ_γ``.
    """
    th = task.policy.gain(theta)
    g = task.gamma
    a, b, r = task.A, task.B, task.R
    p = value_matrices(task, th)
    sig = state_moments(task, th)
    if task.horizon is None:
        e = (r + g * b.T @ p[0] @ b) @ th + g * b.T @ p[0] @ a
        return (-2.0 * e @ sig[0]).ravel()
    pn = p[1:]  # P_{k+1}, k = 0..H-1
    e = r @ th + g * (np.einsum("ji,kjl,lm->kim", b, pn, b) @ th + np.einsum("ji,kjl,lm->kim", b, pn, a))
    w = g ** np.arange(task.horizon)
    return (-2.0 * np.einsum("k,kij,kjl->il", w, e, sig)).ravel()


def fisher_matrix(
    task: LQR, theta: np.ndarray, kind: Literal["trajectory", "average", "discounted"] = "trajectory"
) -> np.ndarray:
    """Closed-form Fisher matrix of the linear Gaussian policy (lecture §3.4).

    ``∇_θ log π(u|x) = vec(W⁻¹(u - θx) xᵀ)`` = ``W⁻¹ε ⊗ x``; cross-time terms vanish in expectation, so

    * ``"trajectory"``: ``F = E[∇log p_θ(τ) ∇log p_θ(τ)ᵀ] = W⁻¹ ⊗ Σ_{k<H} Σ_k`` (finite horizon only),
    * ``"average"``: the per-step average ``W⁻¹ ⊗ (1/H) Σ_{k<H} Σ_k`` (infinite horizon: the normalised
      discounted state distribution, ``W⁻¹ ⊗ (1-γ) Σ_γ``),
    * ``"discounted"``: ``W⁻¹ ⊗ Σ_k γ^k Σ_k``.

    All three give the same natural-gradient *direction* up to a scalar when γ = 1.
    """
    option("kind", kind, ("trajectory", "average", "discounted"))
    winv = np.linalg.inv(task.W)
    sig = state_moments(task, theta)
    if task.horizon is None:
        if kind == "trajectory":
            raise ValueError("the trajectory Fisher matrix of an infinite-horizon task is infinite; use 'average' or 'discounted'")
        s = sig[0] * ((1 - task.gamma) if kind == "average" else 1.0)
    elif kind == "trajectory":
        s = sig.sum(axis=0)
    elif kind == "average":
        s = sig.mean(axis=0)
    else:
        s = np.einsum("k,kij->ij", task.gamma ** np.arange(task.horizon), sig)
    return np.kron(winv, s)


def optimal_theta(task: LQR) -> np.ndarray:
    """The best *stationary* linear gain, flat.

    Infinite horizon: from the discounted Riccati equation (``scipy.linalg.solve_discrete_are`` with
    ``√γA, √γB``), ``θ* = -γ(R + γBᵀPB)⁻¹BᵀPA``. Finite horizon: a stationary gain is not the
    time-varying Riccati solution, so ``J`` is maximised with L-BFGS and the closed-form gradient,
    starting from the Riccati gain.
    """
    g = task.gamma
    try:
        p = scipy.linalg.solve_discrete_are(np.sqrt(g) * task.A, np.sqrt(g) * task.B, task.Q, task.R)
        th = -g * np.linalg.solve(task.R + g * task.B.T @ p @ task.B, task.B.T @ p @ task.A)
    except (np.linalg.LinAlgError, ValueError):
        if task.horizon is None:
            raise ValueError("(√γA, √γB) is not stabilisable: no stationary gain has a finite infinite-horizon return") from None
        th = np.zeros((task.n_actions, task.n_states))       # a finite horizon has an optimum all the same
    if task.horizon is None:
        return th.ravel()
    key = "optimal_theta"
    if key not in task._cache:
        res = scipy.optimize.minimize(
            lambda t: (-expected_return(task, t), -return_gradient(task, t)),
            th.ravel(),
            jac=True,
            method="L-BFGS-B",
            options={"gtol": 1e-12, "ftol": 1e-15, "maxiter": 2000},
        )
        task._cache[key] = res.x
    return task._cache[key].copy()


def optimal_return(task: LQR) -> float:
    """``J(θ*)`` for :func:`optimal_theta`."""
    return expected_return(task, optimal_theta(task))


def simulate(task: LQR, theta: np.ndarray, n_rollouts: int, rng: np.random.Generator,
             policy: Policy | None = None) -> Trajectories:
    """``n_rollouts`` roll-outs of the LQR, all advancing together (one matrix product per step):

        x_0 ~ N(0, Σ₀),   u_k ~ π_θ(·|x_k),   x_{k+1} = A x_k + B u_k + w_k,   r_k = -(x_kᵀQx_k + u_kᵀRu_k),

    with the task's own policy ``N(θx, W)`` (``policy=None``) or any policy with continuous actions
    over the task's states. ``horizon=None`` is simulated for :attr:`LQR.simulated_horizon` steps.
    """
    n_rollouts = count("n_rollouts", n_rollouts)
    generator(rng)
    policy = task.policy if policy is None else policy
    if policy.n_states != task.n_states or policy.n_actions != task.n_actions:
        raise ValueError(f"the policy acts on {policy.n_states} states with {policy.n_actions} actions; "
                         f"the task has {task.n_states} states and {task.n_actions} actions")
    n, horizon = task.n_states, task.simulated_horizon
    x = rng.multivariate_normal(np.zeros(n), task.Sigma0, size=n_rollouts, method="eigh")
    noisy = np.any(task.process_noise)
    states, actions, rewards = [], [], []
    for _ in range(horizon):
        u = policy.sample(theta, x, rng)
        states.append(x)
        actions.append(u)
        rewards.append(-(np.einsum("ni,ij,nj->n", x, task.Q, x) + np.einsum("ni,ij,nj->n", u, task.R, u)))
        x = x @ task.A.T + u @ task.B.T
        if noisy:
            x = x + rng.multivariate_normal(np.zeros(n), task.process_noise, size=n_rollouts, method="eigh")
    rw = np.stack(rewards, axis=1)
    m = np.ones_like(rw)
    return Trajectories(np.stack(states, axis=1), np.stack(actions, axis=1), rw, m, discounted_returns(rw, m, task.gamma),
                        gamma=task.gamma, n_simulated_steps=rw.size)


def _combine(coefficients: np.ndarray, parts: list, shape: tuple[int, ...]) -> np.ndarray:
    """``Σ_j c_j · parts[j]`` over the non-zero coefficients (zeros where all are zero)."""
    out = None
    for c, part in zip(coefficients, parts):
        if c:
            out = c * part if out is None else out + c * part
    return np.zeros(shape) if out is None else out


def _parameter_stack(task: LQR, theta) -> np.ndarray:
    """θ as a stack of gain matrices ``(B, m, n)``, from one vector ``(K,)`` or a stack ``(B, K)``."""
    th = real_array("theta", theta)
    k = task.n_params
    if th.shape != (k,) and not (th.ndim == 2 and th.shape[1] == k and th.shape[0] > 0):
        raise ValueError(f"theta must be one parameter vector ({k},) or a stack of them (B, {k}); got shape {th.shape}")
    return th.reshape(-1, task.n_actions, task.n_states)


def sample_returns(task: LQR, theta: np.ndarray, n_rollouts: int, rng: np.random.Generator) -> np.ndarray:
    """The returns ``Σ_k γ^k r_k`` of ``n_rollouts`` roll-outs with the task's policy, and nothing else:
    the roll-outs of :func:`simulate` (the same random numbers in the same order, so
    ``sample_returns(task, θ, n, rng)`` equals ``simulate(task, θ, n, rng).returns`` to round-off)
    without storing states, actions and rewards.

    ``theta``: one parameter vector ``(K,)``, or a stack ``(B, K)``; then the result is ``(B, n_rollouts)``
    and all ``B·n_rollouts`` roll-outs advance together — the finite-difference sweeps of lecture §3.2
    evaluate hundreds of perturbed policies per step this way. Large stacks keep the state per
    component (``n_states`` arrays of shape ``(B, n)``: for the course's small systems ``n_states²``
    vector operations per step are several times faster than matrix products over a length-2 axis);
    small ones use the matrix products, which have less overhead per step.
    """
    n_rollouts = count("n_rollouts", n_rollouts)
    generator(rng)
    gains = _parameter_stack(task, theta)                              # (B, m, n)
    b, m, n = gains.shape
    shape = (b, n_rollouts)
    chol_w = np.linalg.cholesky(task.W)
    noisy = np.any(task.process_noise)
    x = rng.multivariate_normal(np.zeros(n), task.Sigma0, size=shape, method="eigh")       # (B, N, n)
    returns, weight = np.zeros(shape), 1.0
    per_component = b * n_rollouts >= 4096
    if per_component:
        x = [x[..., i] for i in range(n)]
    for _ in range(task.simulated_horizon):
        z = rng.standard_normal(shape + (m,)) @ chol_w.T
        if per_component:
            u = [z[..., a] + sum(gains[:, a, j, None] * x[j] for j in range(n)) for a in range(m)]
            cost = sum(_combine(task.Q[i], x, shape) * x[i] for i in range(n)) + sum(_combine(task.R[a], u, shape) * u[a] for a in range(m))
            x = [_combine(task.A[i], x, shape) + _combine(task.B[i], u, shape) for i in range(n)]
        else:
            u = x @ gains.transpose(0, 2, 1) + z
            cost = ((x @ task.Q) * x).sum(axis=-1) + ((u @ task.R) * u).sum(axis=-1)
            x = x @ task.A.T + u @ task.B.T
        returns -= weight * cost
        if noisy:
            w = rng.multivariate_normal(np.zeros(n), task.process_noise, size=shape, method="eigh")
            x = [x[i] + w[..., i] for i in range(n)] if per_component else x + w
        weight *= task.gamma
    return returns[0] if np.ndim(theta) == 1 else returns


def return_moments(task: LQR, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form mean and variance of one roll-out's return ``Σ_{k<H} γ^k r_k`` (finite horizon;
    lecture §3.2: a mean of n roll-outs estimates J(θ) with noise variance ``Var / n``).

    A roll-out is linear in one standard Gaussian vector ξ (the whitened start state, the policy's
    exploration noise ``ε_k`` and the process noise of every step): ``x_0 = Σ₀^½ξ_0``,
    ``u_k = θx_k + W^½ε_k``, ``x_{k+1} = Ax_k + Bu_k + Σ_w^½w_k``; so ``x_k = X_k ξ``, ``u_k = U_k ξ`` and the
    return is the quadratic form ``-ξᵀMξ``, ``M = Σ_k γ^k (X_kᵀQX_k + U_kᵀRU_k)``. For ξ ~ N(0, I) its
    mean is ``-tr M`` (= :func:`expected_return`) and its variance ``2‖M‖_F²``.

    ``theta``: one parameter vector ``(K,)`` (two floats back) or a stack ``(B, K)`` (two arrays ``(B,)``).
    """
    if task.horizon is None:
        raise ValueError("return_moments needs a finite horizon (horizon=None has no finite roll-out)")
    gains = _parameter_stack(task, theta)
    b, m, n = gains.shape
    h = task.horizon

    def sqrt_psd(c):
        lam, v = np.linalg.eigh(c)
        return v * np.sqrt(np.clip(lam, 0.0, None))

    noisy = bool(np.any(task.process_noise))
    dim = n + h * m + (h - 1) * n * noisy
    x = np.zeros((b, n, dim))
    x[:, :, :n] = sqrt_psd(task.Sigma0)
    chol_w, sqrt_pn = np.linalg.cholesky(task.W), sqrt_psd(task.process_noise)
    mat = np.zeros((b, dim, dim))
    for k in range(h):
        u = gains @ x
        u[:, :, n + k * m:n + (k + 1) * m] += chol_w
        mat += task.gamma**k * (x.transpose(0, 2, 1) @ task.Q @ x + u.transpose(0, 2, 1) @ task.R @ u)
        x = task.A @ x + task.B @ u
        if noisy and k < h - 1:
            start = n + h * m + k * n
            x[:, :, start:start + n] += sqrt_pn
    mean = -np.trace(mat, axis1=1, axis2=2)
    variance = 2.0 * np.sum(mat * mat, axis=(1, 2))
    return (float(mean[0]), float(variance[0])) if np.ndim(theta) == 1 else (mean, variance)


def default_lqr(horizon: int | None = 20, gamma: float = 1.0, noise_std: float = 0.5) -> LQR:
    """A small well-conditioned LQR: 2 states, 1 action, so θ ∈ R² can be drawn as a contour plot.

    A lightly damped oscillator, sampled at 0.2 s; θ = 0 is stable, so learning can start there.
    ``noise_std`` is the policy's exploration noise, ``W = noise_std²``.
    """
    noise_std = number("noise_std", noise_std, 0.0, low_open=True)
    return LQR(
        A=np.array([[0.98, 0.2], [-0.2, 0.98]]),
        B=np.array([[0.0], [0.2]]),
        Q=np.eye(2),
        R=np.array([[0.1]]),
        Sigma0=np.eye(2),
        W=np.array([[noise_std**2]]),
        gamma=gamma,
        horizon=horizon,
        name="oscillator",
    )


def rescale_states(task: LQR, scales: np.ndarray, name: str | None = None) -> LQR:
    """The same task with the state measured in other units, ``x' = S x``, ``S = diag(scales)``.

    ``A' = S A S⁻¹``, ``B' = S B``, ``Q' = S⁻¹ Q S⁻¹``, ``Σ₀' = S Σ₀ S``, and ``θ' = θ S⁻¹`` has the same
    return: a pure re-parameterisation of the policy (lecture §3.2 box). It changes the condition
    number of ``∇²J`` by up to ``(max s / min s)²`` but not the natural gradient step.
    """
    s = real_array("scales", scales, (task.n_states,))
    if not np.all(s > 0):
        raise ValueError(f"scales must be {task.n_states} positive numbers, got {s}")
    smat, sinv = np.diag(s), np.diag(1 / s)
    return LQR(
        A=smat @ task.A @ sinv,
        B=smat @ task.B,
        Q=sinv @ task.Q @ sinv,
        R=task.R,
        Sigma0=smat @ task.Sigma0 @ smat,
        W=task.W,
        gamma=task.gamma,
        horizon=task.horizon,
        process_noise=smat @ task.process_noise @ smat,
        name=name or f"{task.name}-rescaled",
    )


def ill_conditioned_lqr(scale: float = 30.0, horizon: int | None = 20, gamma: float = 1.0, noise_std: float = 0.5) -> LQR:
    """:func:`default_lqr` with its second state coordinate measured in units ``scale`` times smaller.

    The Hessian of J in θ becomes ill-conditioned (≈ scale² worse); vanilla gradient ascent slows down,
    the natural gradient does not (lecture §3.4).
    """
    scale = number("scale", scale, 0.0, low_open=True)
    return rescale_states(default_lqr(horizon, gamma, noise_std), np.array([1.0, scale]), name=f"oscillator-x{scale:g}")
