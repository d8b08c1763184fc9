"""Analytic surfaces with exact distance, foot point, normal and principal curvatures.

Lecture §2.1. Conventions used throughout the package:

* ``normal`` n is the unit normal at the foot point s (outward for closed surfaces, +z-ish for height
  fields); the signed distance of p is ``d = nᵀ (p − s)``.
* signed principal curvatures κ_j come from the second fundamental form ``II(u, u) = ⟨r_uu, n⟩``:
  the centre of curvature is ``s + ρ_j n`` with principal radius ``ρ_j = 1/κ_j`` (ρ = ∞ where flat).
  A sphere of radius r with outward normal has κ = −1/r, ρ = −r; so points outside (d > 0) have
  Taylor coefficients d/(d − ρ) = d/(d + r) in (0, 1) (Proposition 1).
* κ_1 ≤ κ_2, with unit principal directions e_1, e_2 (``directions[:, j]``), (e_1, e_2, n) right-handed.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .._lazy import deferred
from ._validation import as_count, as_points, as_real, as_vector

minimize = deferred("scipy.optimize", "minimize")  # from scipy.optimize import minimize, on first use

__all__ = [
    "FootPoint",
    "Surface",
    "Plane",
    "Sphere",
    "Cylinder",
    "Ellipsoid",
    "HeightField",
    "tangent_basis",
    "orient_right_handed",
    "height_field_geometry",
]


@dataclass(frozen=True)
class FootPoint:
    """Normal foot points s of query points p on a surface, with the local differential geometry.

    Attributes: ``point`` s (n, 3); ``normal`` n (n, 3); ``distance`` signed d = nᵀ(p − s) (n,);
    ``curvatures`` κ (n, 2), κ_1 ≤ κ_2; ``directions`` (n, 2, 3), principal directions e_1, e_2.
    """

    point: np.ndarray
    normal: np.ndarray
    distance: np.ndarray
    curvatures: np.ndarray
    directions: np.ndarray

    @property
    def radii(self) -> np.ndarray:
        """Signed principal radii ρ_j = 1/κ_j (inf where κ_j = 0)."""
        with np.errstate(divide="ignore"):
            return 1.0 / self.curvatures


def tangent_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal tangent vectors (t1, t2) with (t1, t2, n) right-handed, for unit normals (n, 3)."""
    n = np.asarray(normal, dtype=float)
    a = np.zeros_like(n)
    use_y = np.abs(n[:, 0]) > 0.9
    a[~use_y, 0] = 1.0
    a[use_y, 1] = 1.0
    t1 = a - np.sum(a * n, axis=1, keepdims=True) * n
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(n, t1)


def _principal_from_shape(S2: np.ndarray, t1: np.ndarray, t2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigen-decompose symmetric 2x2 second fundamental forms (n, 2, 2) written in orthonormal tangent
    bases (t1, t2); return κ (n, 2) ascending and directions (n, 2, 3) in world coordinates."""
    kappa, q = np.linalg.eigh(S2)
    dirs = q[:, 0, :, None] * t1[:, None, :] + q[:, 1, :, None] * t2[:, None, :]  # (n, 2, 3)
    return kappa, dirs


def orient_right_handed(dirs: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Principal directions (n, 2, 3) with the second one flipped where (e_1, e_2, n) is left-handed."""
    flip = np.sum(np.cross(dirs[:, 0], dirs[:, 1]) * n, axis=1) < 0
    dirs = dirs.copy()
    dirs[flip, 1] *= -1.0
    return dirs


def height_field_geometry(hx, hy, hxx, hxy, hyy) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normal, principal curvatures and directions of z = h(x, y) from its derivatives (arrays (n,)).

    n = (−h_x, −h_y, 1)/W, W = √(1 + h_x² + h_y²); first fundamental form
    I = [[1 + h_x², h_x h_y], [h_x h_y, 1 + h_y²]], second II = [[h_xx, h_xy], [h_xy, h_yy]]/W;
    κ_j and directions w_j solve II w = κ I w (Cholesky-reduced to a symmetric eigenproblem), the 3D
    directions are w_1 r_x + w_2 r_y with r_x = (1, 0, h_x), r_y = (0, 1, h_y) (Lecture §2.1).
    """
    hx, hy, hxx, hxy, hyy = (np.asarray(a, dtype=float) for a in (hx, hy, hxx, hxy, hyy))
    W = np.sqrt(1 + hx**2 + hy**2)
    n = np.stack([-hx, -hy, np.ones_like(hx)], axis=1) / W[:, None]
    I = np.stack([np.stack([1 + hx**2, hx * hy], -1), np.stack([hx * hy, 1 + hy**2], -1)], -2)
    II = np.stack([np.stack([hxx, hxy], -1), np.stack([hxy, hyy], -1)], -2) / W[:, None, None]
    Linv = np.linalg.inv(np.linalg.cholesky(I))
    kappa, q = np.linalg.eigh(Linv @ II @ np.swapaxes(Linv, -1, -2))
    w = np.swapaxes(Linv, -1, -2) @ q  # columns: principal directions in (x, y) parameters
    ru = np.stack([np.ones_like(hx), np.zeros_like(hx), hx], axis=1)
    rv = np.stack([np.zeros_like(hx), np.ones_like(hx), hy], axis=1)
    dirs = w[:, 0, :, None] * ru[:, None, :] + w[:, 1, :, None] * rv[:, None, :]
    dirs /= np.linalg.norm(dirs, axis=2, keepdims=True)
    return n, kappa, orient_right_handed(dirs, n)


def _implicit_geometry(grad: np.ndarray, hess: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normal and principal curvatures of the implicit surface G = 0 at points with ∇G (n, 3) and
    ∇²G (n, 3, 3): n = ∇G/‖∇G‖, II(u, u) = −uᵀ ∇²G u / ‖∇G‖ for tangent u."""
    g = np.linalg.norm(grad, axis=1)
    n = grad / g[:, None]
    t1, t2 = tangent_basis(n)
    T = np.stack([t1, t2], axis=1)  # (n, 2, 3)
    S2 = -np.einsum("nai,nij,nbj->nab", T, hess, T) / g[:, None, None]
    kappa, dirs = _principal_from_shape(S2, t1, t2)
    return n, kappa, orient_right_handed(dirs, n)


class Surface(ABC):
    """A surface Φ with exact normal foot points, signed distance and principal curvatures."""

    @abstractmethod
    def closest_point(self, x: np.ndarray) -> FootPoint:
        """Normal foot points of the points x (n, 3), with normals, signed distances and curvatures."""

    @abstractmethod
    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n points on the surface, (approximately) uniform with respect to area."""

    @abstractmethod
    def intersect_ray(self, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Ray parameter τ > 0 of the first hit of x = o + τ u (unit u), NaN where the ray misses."""

    def signed_distance(self, x: np.ndarray) -> np.ndarray:
        """Signed distance d = nᵀ(x − s) to the surface (Lecture §2.1)."""
        return self.closest_point(x).distance

    def squared_distance(self, x: np.ndarray) -> np.ndarray:
        """Exact squared distance d²(x, Φ)."""
        return self.signed_distance(x) ** 2


def _unit(v: object, name: str) -> np.ndarray:
    """A finite, non-zero 3-vector, normalised; NaN-proof."""
    a = as_vector(v, 3, name)
    length = float(np.linalg.norm(a))
    if not length > 0:
        raise ValueError(f"{name} must be a non-zero 3-vector, got {v!r}")
    return a / length


def _check_n(n: int) -> int:
    return as_count(n, "number of samples n", minimum=1)


def _quadratic_first_root(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Smallest positive root of a τ² + 2 b τ + c = 0 (NaN if none)."""
    disc = b * b - a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.sqrt(disc)
        r1 = (-b - s) / a
        r2 = (-b + s) / a
    tau = np.where(r1 > 1e-12, r1, np.where(r2 > 1e-12, r2, np.nan))
    return np.where(disc >= 0, tau, np.nan)


class Plane(Surface):
    """The plane through ``point`` with unit ``normal`` (κ_1 = κ_2 = 0). Sampled in a disc of ``radius``."""

    def __init__(self, point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), radius: float = 1.0):
        self.point = as_vector(point, 3, "point")
        self.normal = _unit(normal, "normal")
        self.radius = as_real(radius, "radius", positive=True)

    def closest_point(self, x: np.ndarray) -> FootPoint:
        x = as_points(x, "x")
        d = (x - self.point) @ self.normal
        n = np.broadcast_to(self.normal, x.shape).copy()
        t1, t2 = tangent_basis(n)
        return FootPoint(x - d[:, None] * n, n, d, np.zeros((len(x), 2)), np.stack([t1, t2], axis=1))

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        n = _check_n(n)
        r = self.radius * np.sqrt(rng.random(n))
        phi = 2 * np.pi * rng.random(n)
        t1, t2 = tangent_basis(self.normal[None])
        return self.point + (r * np.cos(phi))[:, None] * t1 + (r * np.sin(phi))[:, None] * t2

    def intersect_ray(self, origins, directions):
        o, u = as_points(origins, "origins"), as_points(directions, "directions")
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = ((self.point - o) @ self.normal) / (u @ self.normal)
        return np.where(tau > 0, tau, np.nan)


class Sphere(Surface):
    """Sphere |x − c| = r, outward normal, κ_1 = κ_2 = −1/r (centres of curvature at s − r n)."""

    def __init__(self, radius: float = 1.0, center=(0.0, 0.0, 0.0)):
        self.radius = as_real(radius, "radius", positive=True)
        self.center = as_vector(center, 3, "center")

    def closest_point(self, x: np.ndarray) -> FootPoint:
        x = as_points(x, "x")
        v = x - self.center
        r = np.linalg.norm(v, axis=1)
        n = np.where(r[:, None] > 0, v / np.where(r > 0, r, 1.0)[:, None], [0.0, 0.0, 1.0])
        t1, t2 = tangent_basis(n)
        kappa = np.full((len(x), 2), -1.0 / self.radius)
        return FootPoint(self.center + self.radius * n, n, r - self.radius, kappa, np.stack([t1, t2], axis=1))

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        v = rng.normal(size=(_check_n(n), 3))
        return self.center + self.radius * v / np.linalg.norm(v, axis=1, keepdims=True)

    def intersect_ray(self, origins, directions):
        o, u = as_points(origins, "origins"), as_points(directions, "directions")
        w = o - self.center
        return _quadratic_first_root(np.sum(u * u, 1), np.sum(u * w, 1), np.sum(w * w, 1) - self.radius**2)


class Cylinder(Surface):
    """Circular cylinder of ``radius`` about the line through ``point`` with direction ``axis``.

    Outward normal; κ = (−1/r, 0) with directions (circumferential, axial). Sampled on |height| ≤ length/2.
    """

    def __init__(self, radius: float = 1.0, axis=(0.0, 0.0, 1.0), point=(0.0, 0.0, 0.0), length: float = 2.0):
        self.radius = as_real(radius, "radius", positive=True)
        self.length = as_real(length, "length", positive=True)
        self.axis = _unit(axis, "axis")
        self.point = as_vector(point, 3, "point")

    def closest_point(self, x: np.ndarray) -> FootPoint:
        x = as_points(x, "x")
        w = x - self.point
        h = w @ self.axis
        radial = w - h[:, None] * self.axis
        r = np.linalg.norm(radial, axis=1)
        t1, _ = tangent_basis(self.axis[None])
        n = np.where(r[:, None] > 0, radial / np.where(r > 0, r, 1.0)[:, None], t1)
        foot = self.point + h[:, None] * self.axis + self.radius * n
        e_circ = np.cross(self.axis, n)
        axial = np.broadcast_to(self.axis, n.shape)
        kappa = np.tile([-1.0 / self.radius, 0.0], (len(x), 1))
        return FootPoint(foot, n, r - self.radius, kappa, np.stack([e_circ, axial], axis=1))

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        n = _check_n(n)
        phi = 2 * np.pi * rng.random(n)
        h = self.length * (rng.random(n) - 0.5)
        t1, t2 = tangent_basis(self.axis[None])
        return (self.point + h[:, None] * self.axis
                + self.radius * (np.cos(phi)[:, None] * t1 + np.sin(phi)[:, None] * t2))

    def intersect_ray(self, origins, directions):
        o, u = as_points(origins, "origins"), as_points(directions, "directions")
        w = o - self.point
        wp = w - (w @ self.axis)[:, None] * self.axis
        up = u - (u @ self.axis)[:, None] * self.axis
        return _quadratic_first_root(np.sum(up * up, 1), np.sum(up * wp, 1), np.sum(wp * wp, 1) - self.radius**2)



def _eberly_root(ey: np.ndarray, shift: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The root u in [lo, hi] of G(u) = Σ_i (ey_i / (u + shift_i))² − 1 (decreasing in u), per row.

    Newton's method on φ(u) = 1 − (G(u) + 1)^(-1/2), which is exactly linear when one term dominates
    (so it is fast both for ordinary points and when the root is as small as ~1e-300, for points inside
    past a centre of curvature on a symmetry plane), kept inside the bracket [lo, hi] that every
    evaluation shrinks; a step that would leave it is replaced by the geometric midpoint. Rows that have
    not converged after 60 steps are finished by geometric bisection, which cannot fail.
    """
    eps = np.finfo(float).eps
    lo, hi = lo.copy(), hi.copy()
    u = lo.copy()
    todo = np.arange(len(u))
    for _ in range(60):
        if todo.size == 0:
            return u
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # far rows go to the midpoint
            w2 = (ey[todo] / (u[todo, None] + shift)) ** 2
            g1 = w2.sum(axis=1)
            dg = -2.0 * (w2 / (u[todo, None] + shift)).sum(axis=1)
            new = u[todo] - (1.0 - g1 ** -0.5) / (0.5 * g1 ** -1.5 * dg)
        left = g1 > 1.0
        lo[todo] = np.where(left, u[todo], lo[todo])
        hi[todo] = np.where(left, hi[todo], u[todo])
        outside = ~((new >= lo[todo]) & (new <= hi[todo]))
        new = np.where(outside, np.sqrt(lo[todo]) * np.sqrt(hi[todo]), new)
        done = np.abs(new - u[todo]) <= 4 * eps * new
        u[todo] = new
        todo = todo[~done]
    for _ in range(200):  # geometric bisection for what Newton left
        if todo.size == 0:
            break
        mid = np.sqrt(lo[todo]) * np.sqrt(hi[todo])
        pos = np.sum((ey[todo] / (mid[:, None] + shift)) ** 2, axis=1) > 1.0
        lo[todo] = np.where(pos, mid, lo[todo])
        hi[todo] = np.where(pos, hi[todo], mid)
        u[todo] = 0.5 * (lo[todo] + hi[todo])
        todo = todo[~((hi[todo] - lo[todo]) <= 4 * eps * hi[todo])]
    return u

class Ellipsoid(Surface):
    """Axis-aligned ellipsoid Σ (x_i − c_i)²/a_i² = 1 with semi-axes ``axes``, outward normal.

    The foot point uses Eberly's method ("Distance from a point to an ellipse, an ellipsoid, or a
    hyperellipsoid"): reflect p into the first octant, then the foot point is
    ``x_i = a_i² y_i / (t + a_i²)`` where t is the unique root with t > −a_min² of
    ``G(t) = Σ (a_i y_i / (t + a_i²))² − 1``, found by a safeguarded Newton iteration
    (:func:`_eberly_root`). A coordinate that is exactly zero is replaced by 1e-150 (whose square is
    still a normal float), which also covers Eberly's special case (a point inside, on a symmetry
    plane, past the centre of curvature: its foot point leaves the plane) and the centre of a sphere
    (every surface point is closest: one of them).
    """

    def __init__(self, axes=(1.0, 0.7, 0.45), center=(0.0, 0.0, 0.0)):
        self.axes = as_vector(axes, 3, "axes")
        if not np.all(self.axes > 0):
            raise ValueError(f"axes must be three positive semi-axis lengths, got {axes!r}")
        self.center = as_vector(center, 3, "center")

    def _foot_local(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        e = self.axes
        sign = np.where(p < 0, -1.0, 1.0)
        tiny = 1e-150
        y = np.maximum(np.abs(p), tiny)
        k = int(np.argmin(e))
        e2 = e**2
        shift = e2 - e2[k]  # u = t + a_min², so t + a_i² = u + shift_i (exact for i = k)
        ey = e * y
        lo = ey[:, k]  # G(u = a_min y_min) ≥ 0
        hi = np.maximum(np.linalg.norm(ey, axis=1), lo)  # G(hi) ≤ 0
        u = _eberly_root(ey, shift, lo, hi)
        x = e2 * y / (u[:, None] + shift)
        x = np.where((p == 0) & (x < 1e-100), 0.0, x)  # undo the tiny stand-in for exact zeros
        return sign * x, u - e2[k]

    def closest_point(self, x: np.ndarray) -> FootPoint:
        x = as_points(x, "x")
        p = x - self.center
        foot, _ = self._foot_local(p)
        e2 = self.axes**2
        grad = 2 * foot / e2
        hess = np.broadcast_to(np.diag(2 / e2), (len(x), 3, 3))
        n, kappa, dirs = _implicit_geometry(grad, hess)
        d = np.sum((p - foot) * n, axis=1)
        return FootPoint(foot + self.center, n, d, kappa, dirs)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Exactly area-uniform: map sphere points u to a∘u and accept with probability
        ‖u/a‖ · a_min (the area stretch of the map, divided by its maximum)."""
        n = _check_n(n)
        out: list[np.ndarray] = []
        count = 0
        while count < n:
            v = rng.normal(size=(2 * n, 3))
            v /= np.linalg.norm(v, axis=1, keepdims=True)
            accept = rng.random(2 * n) < np.linalg.norm(v / self.axes, axis=1) * self.axes.min()
            out.append(v[accept] * self.axes)
            count += int(accept.sum())
        return np.concatenate(out)[:n] + self.center

    def intersect_ray(self, origins, directions):
        o, u = as_points(origins, "origins"), as_points(directions, "directions")
        w = (o - self.center) / self.axes
        v = u / self.axes
        return _quadratic_first_root(np.sum(v * v, 1), np.sum(v * w, 1), np.sum(w * w, 1) - 1.0)


class HeightField(Surface):
    """Smooth height field z = h(x, y), normal n = (−h_x, −h_y, 1)/W, W = √(1 + h_x² + h_y²).

    ``height(x, y)``, ``gradient(x, y) -> (h_x, h_y)`` and ``hessian(x, y) -> (h_xx, h_xy, h_yy)`` are
    vectorised callables. Curvatures from the fundamental forms: I = [[1 + h_x², h_x h_y], [h_x h_y,
    1 + h_y²]], II = [[h_xx, h_xy], [h_xy, h_yy]]/W, κ the eigenvalues of I⁻¹ II. The foot point of p
    minimises ½‖(u, v, h(u, v)) − p‖² by Newton's method from (p_x, p_y) (a local minimiser: exact for
    points within the reach of the surface), with a ``scipy.optimize.minimize`` fallback.
    ``domain = (x0, x1, y0, y1)`` is the sampled patch. Without callables, the default surface is
    ``h = 0.25 sin(1.5 x + 0.3) cos(1.1 y) + 0.08 (x² − 0.5 x y)``.
    """

    def __init__(
        self,
        height: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
        gradient: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None,
        hessian: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None,
        domain: tuple[float, float, float, float] = (-1.5, 1.5, -1.5, 1.5),
    ):
        if height is None:
            height, gradient, hessian = _default_height()
        elif not (callable(height) and callable(gradient) and callable(hessian)):
            raise ValueError("a custom height field needs height, gradient and hessian callables")
        self.h, self.grad, self.hess = height, gradient, hessian
        x0, x1, y0, y1 = as_vector(domain, 4, "domain (x0, x1, y0, y1)")
        if not (x0 < x1 and y0 < y1):
            raise ValueError(f"domain (x0, x1, y0, y1) needs x0 < x1 and y0 < y1, got {tuple(domain)!r}")
        self.domain = (float(x0), float(x1), float(y0), float(y1))

    def _geometry(self, u: np.ndarray, v: np.ndarray):
        hx, hy = self.grad(u, v)
        hxx, hxy, hyy = self.hess(u, v)
        return height_field_geometry(hx, hy, hxx, hxy, hyy)

    def _newton_foot(self, p: np.ndarray) -> np.ndarray:
        u, v = p[:, 0].copy(), p[:, 1].copy()

        def energy(u, v):
            return 0.5 * ((u - p[:, 0]) ** 2 + (v - p[:, 1]) ** 2 + (self.h(u, v) - p[:, 2]) ** 2)

        done = np.zeros(len(p), bool)   # converged
        stuck = np.zeros(len(p), bool)  # no descent along the Newton (or gradient) step: left to scipy below
        for _ in range(60):
            hz = self.h(u, v) - p[:, 2]
            hx, hy = self.grad(u, v)
            hxx, hxy, hyy = self.hess(u, v)
            g1 = u - p[:, 0] + hz * hx
            g2 = v - p[:, 1] + hz * hy
            a = 1 + hx**2 + hz * hxx
            b = hx * hy + hz * hxy
            c = 1 + hy**2 + hz * hyy
            det = a * c - b * b
            pd = (a > 0) & (det > 1e-12 * (a * c + 1e-300))
            du = np.where(pd, -(c * g1 - b * g2) / np.where(pd, det, 1.0), -g1)
            dv = np.where(pd, -(a * g2 - b * g1) / np.where(pd, det, 1.0), -g2)
            # backtracking keeps each step a descent step
            e0 = energy(u, v)
            s = np.ones(len(p))
            for _ in range(30):
                worse = ~(energy(u + s * du, v + s * dv) <= e0 + 1e-16 * (1 + e0))  # NaN counts as worse
                if not worse.any():
                    break
                s = np.where(worse, 0.5 * s, s)
            worse = ~(energy(u + s * du, v + s * dv) <= e0 + 1e-16 * (1 + e0))
            stuck |= worse & ~done
            s = np.where(worse | done | stuck, 0.0, s)  # never a step that increases the energy
            u, v = u + s * du, v + s * dv
            done |= ~stuck & (np.hypot(s * du, s * dv) <= 1e-15 * (1 + np.hypot(u, v)))
            if (done | stuck).all():
                break
        for i in np.flatnonzero(~done):  # rare: polish with scipy
            pi = p[i]

            def f(z, pi=pi):
                return 0.5 * float(np.sum((np.array([z[0], z[1], self.h(z[:1], z[1:])[0]]) - pi) ** 2))

            res = minimize(f, [u[i], v[i]], method="Nelder-Mead", options={"xatol": 1e-14, "fatol": 1e-30})
            u[i], v[i] = res.x
        return np.stack([u, v], axis=1)

    def closest_point(self, x: np.ndarray) -> FootPoint:
        """Foot points by Newton's method on ½‖(u, v, h(u, v)) − p‖² (see the class docstring); a
        ``ValueError`` for points where it finds no stationary point (far from the surface, where h
        and its derivatives overflow or the iteration stalls) rather than a non-finite answer."""
        x = as_points(x, "x")
        with np.errstate(all="ignore"):
            uv = self._newton_foot(x)
            u, v = uv[:, 0], uv[:, 1]
            foot = np.stack([u, v, self.h(u, v)], axis=1)
            n, kappa, dirs = self._geometry(u, v)
            r = x - foot
            # stationary: p − s along the normal, to 1e-7 of the lengths involved
            tangential = np.linalg.norm(r - np.sum(r * n, axis=1)[:, None] * n, axis=1)
            ok = np.isfinite(foot).all(axis=1) & np.isfinite(kappa).all(axis=1) & (
                tangential <= 1e-7 * (1.0 + np.linalg.norm(x, axis=1) + np.linalg.norm(r, axis=1)))
        if not ok.all():
            bad = np.flatnonzero(~ok)
            raise ValueError(f"HeightField.closest_point: no foot point found for {bad.size} of {len(x)} points "
                             f"(first: {x[bad[0]].tolist()}); Newton's method on the squared distance does not "
                             "converge that far from the surface's sampled domain "
                             f"{self.domain}")
        return FootPoint(foot, n, np.sum(r * n, axis=1), kappa, dirs)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Area-uniform on the domain: uniform (x, y), accepted with probability W/W_max."""
        n = _check_n(n)
        x0, x1, y0, y1 = self.domain
        gx, gy = np.meshgrid(np.linspace(x0, x1, 101), np.linspace(y0, y1, 101))
        hx, hy = self.grad(gx.ravel(), gy.ravel())
        wmax = 1.05 * np.sqrt(1 + hx**2 + hy**2).max()
        out, count = [], 0
        while count < n:
            u = x0 + (x1 - x0) * rng.random(2 * n)
            v = y0 + (y1 - y0) * rng.random(2 * n)
            hx, hy = self.grad(u, v)
            acc = rng.random(2 * n) < np.sqrt(1 + hx**2 + hy**2) / wmax
            out.append(np.stack([u[acc], v[acc], self.h(u[acc], v[acc])], axis=1))
            count += int(acc.sum())
        return np.concatenate(out)[:n]

    def intersect_ray(self, origins, directions, tau_max: float = 20.0, n_steps: int = 400):
        """First sign change of z(τ) − h(x(τ), y(τ)) on a grid of τ, refined by bisection."""
        o, u = as_points(origins, "origins"), as_points(directions, "directions")
        taus = np.linspace(0.0, tau_max, n_steps + 1)

        def f(tau):
            q = o + tau[:, None] * u
            return q[:, 2] - self.h(q[:, 0], q[:, 1])

        prev = f(np.zeros(len(o)))
        lo = np.full(len(o), np.nan)
        for k in range(1, n_steps + 1):
            cur = f(np.full(len(o), taus[k]))
            hit = np.isnan(lo) & (np.sign(cur) != np.sign(prev))
            lo[hit] = taus[k - 1]
            prev = cur
        ok = ~np.isnan(lo)
        a, b = lo[ok], lo[ok] + taus[1]
        oo, uu = o[ok], u[ok]
        fa = oo[:, 2] + a * uu[:, 2] - self.h(oo[:, 0] + a * uu[:, 0], oo[:, 1] + a * uu[:, 1])
        for _ in range(60):
            m = 0.5 * (a + b)
            fm = oo[:, 2] + m * uu[:, 2] - self.h(oo[:, 0] + m * uu[:, 0], oo[:, 1] + m * uu[:, 1])
            same = np.sign(fm) == np.sign(fa)
            a, fa = np.where(same, m, a), np.where(same, fm, fa)
            b = np.where(same, b, m)
        out = np.full(len(o), np.nan)
        out[ok] = 0.5 * (a + b)
        return out


def _default_height():
    A, wx, phi, wy, B = 0.25, 1.5, 0.3, 1.1, 0.08

    def h(x, y):
        return A * np.sin(wx * x + phi) * np.cos(wy * y) + B * (x**2 - 0.5 * x * y)

    def grad(x, y):
        return (A * wx * np.cos(wx * x + phi) * np.cos(wy * y) + B * (2 * x - 0.5 * y),
                -A * wy * np.sin(wx * x + phi) * np.sin(wy * y) - 0.5 * B * x)

    def hess(x, y):
        s, c = np.sin(wx * x + phi), np.cos(wx * x + phi)
        return (-A * wx**2 * s * np.cos(wy * y) + 2 * B,
                -A * wx * wy * c * np.sin(wy * y) - 0.5 * B,
                -A * wy**2 * s * np.cos(wy * y))

    return h, grad, hess
