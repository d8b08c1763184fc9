"""Registration problems with a known answer, and the derivative checks used to verify the methods.

* :func:`misaligned` — sample a surface (or take given points), optionally move the samples off it
  along their normals (a non-zero residual at the optimum), and move the result by a known rigid
  motion: ``register(problem.source, surface)`` should return ``problem.transformation``.
* :func:`twist_objective` — the true objective F(C) = Σ_i d²(exp(C) x_i, Φ) of Lecture §2 as a
  function of the twist C, for analytic surfaces.
* :func:`central_gradient`, :func:`central_hessian` — central finite differences, the independent
  truth against which ∇F and the Gauss–Newton, SDM and Newton matrices are checked.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ._validation import as_count, as_points, as_real
from .motion import invert_transform, random_transform, transform_points, twist_exp
from .surfaces import Surface

__all__ = ["Misaligned", "misaligned", "twist_objective", "central_gradient", "central_hessian"]


@dataclass(frozen=True)
class Misaligned:
    """``source`` (n, 3) = T⁻¹ applied to ``points``, the samples in their place on the target;
    ``transformation`` T (4x4) the answer registration should find."""

    source: np.ndarray
    transformation: np.ndarray
    points: np.ndarray


def misaligned(
    surface: Surface | None = None,
    n: int = 300,
    angle_deg: float = 10.0,
    shift: float = 0.05,
    seed: int | np.random.Generator = 0,
    noise: float = 0.0,
    points: np.ndarray | None = None,
) -> Misaligned:
    """A misaligned copy of n samples of ``surface`` (or of the given ``points``, e.g. a depth scan).

    The samples are moved by N(0, ``noise``²) along their normals (noise > 0 needs a surface; the
    residual at the optimum is then non-zero), then the known motion T is a rotation by
    ``angle_deg`` about a random axis through their centroid followed by a translation of length
    ``shift`` (:func:`~course.registration.motion.random_transform`); the source is T⁻¹ of the samples.
    ``seed``: an integer or a ``numpy.random.Generator`` (used for the samples, the noise and T, in
    that order).

    Examples
    --------
    >>> from course.registration import Sphere
    >>> p = misaligned(Sphere(1.0), n=50, angle_deg=5.0, seed=1)
    >>> p.source.shape, p.transformation.shape
    ((50, 3), (4, 4))
    """
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    noise = as_real(noise, "noise", nonnegative=True)
    if points is None:
        if not isinstance(surface, Surface):
            raise ValueError("give a Surface to sample, or the points")
        y = surface.sample(as_count(n, "n", minimum=1), rng)
    else:
        y = as_points(points, "points").copy()
    if noise > 0:
        if not isinstance(surface, Surface):
            raise ValueError("noise moves the samples along the surface normals: give the surface")
        y = y + noise * rng.normal(size=len(y))[:, None] * surface.closest_point(y).normal
    T = random_transform(rng, as_real(angle_deg, "angle_deg"), as_real(shift, "shift", nonnegative=True),
                         center=y.mean(axis=0))
    return Misaligned(transform_points(invert_transform(T), y), T, y)


def twist_objective(surface: Surface, x: np.ndarray) -> Callable[[np.ndarray], float]:
    """C ↦ F(C) = Σ_i d²(exp(C) x_i, Φ), the true registration objective (Lecture §2, problem (1)) as a
    function of the twist C = (c̄, c) applied to the points x (n, 3)."""
    x = as_points(x, "x")

    def F(C: np.ndarray) -> float:
        d = surface.signed_distance(transform_points(twist_exp(C), x))
        return float(d @ d)

    return F


def central_gradient(f: Callable[[np.ndarray], float], x0: np.ndarray, h: float = 1e-5) -> np.ndarray:
    """∂f/∂x_a ≈ (f(x0 + h e_a) − f(x0 − h e_a)) / (2h), error O(h²)."""
    x0 = np.asarray(x0, dtype=float)
    E = np.eye(len(x0))
    return np.array([(f(x0 + h * e) - f(x0 - h * e)) / (2 * h) for e in E])


def central_hessian(f: Callable[[np.ndarray], float], x0: np.ndarray, h: float = 1e-3) -> np.ndarray:
    """∂²f/∂x_a∂x_b ≈ (f(x0 + h(e_a + e_b)) − f(x0 + h(e_a − e_b)) − f(x0 − h(e_a − e_b)) + f(x0 − h(e_a + e_b))) / (4h²),
    error O(h²); exact for quadratics."""
    x0 = np.asarray(x0, dtype=float)
    E = np.eye(len(x0))
    H = np.empty((len(x0), len(x0)))
    for a in range(len(x0)):
        for b in range(a, len(x0)):
            p, m = E[a] + E[b], E[a] - E[b]
            H[a, b] = H[b, a] = (f(x0 + h * p) - f(x0 + h * m) - f(x0 - h * m) + f(x0 - h * p)) / (4 * h * h)
    return H
