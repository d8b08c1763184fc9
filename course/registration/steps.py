"""One step object per registration method (Lecture §2.2–2.4), in the spirit of scipy's
``_minimize_<method>(**options)`` and Open3D's ``TransformationEstimation`` objects.

Each step class holds its own options (checked when the step is made), says what it ``needs`` from
the target ("points", "normals" or "curvatures") and which ``residual`` its objective sums ("point":
Σ‖x_i − y_i‖², "plane": Σ d_i², d_i = n_iᵀ(x_i − y_i)), and, called with the correspondences of the
current pose, returns one step ΔT. :func:`~course.registration.register` is the loop around them.

=================  ==========================================================  ==========
class              step (lecture section)                                      needs
=================  ==========================================================  ==========
:class:`ICP`       closed-form rigid motion onto the closest points (§2.3)      points
:class:`Gradient`  D = −M⁻¹∇F applied as exp(sD) (§2.2); s = ½ is linearised ICP  points
:class:`GaussNewton` point-to-plane system, α_ij = 0 (§2.4)                     normals
:class:`SDM`       F2 with α_ij = d_i/(d_i − ρ_ij) clamped at 0 (§2.4)           curvatures
:class:`Newton`    exact Hessian of Σ d²(exp(C) x_i), Gauss–Newton where it is   curvatures
                   not positive definite (§2.4)
=================  ==========================================================  ==========

One ``line_search`` option with one vocabulary for every method:

* ``"none"`` — the method's own step: the closed form (ICP), the full step s = 1 (Gauss–Newton, SDM,
  Newton), or the fixed step s = ``step`` along D (gradient; ``step=0.5`` is linearised ICP);
* ``"armijo"`` — backtracking from s = 1 until φ(s) ≤ φ(0) + c1 s φ'(0);
* ``"wolfe"`` — strong Wolfe (c2 = 0.1; may also lengthen the step);

both on the true objective along the step's twist C: φ(s) = Σ_i min(r_i(s)², max_distance²), r_i(s) the
residual of exp(sC) x_i against a fresh closest point (:func:`line_objective`).

A new method is a subclass: a frozen keyword-only dataclass with ``name``, ``needs``, ``residual`` and a
``twist(corr)`` (its options are its fields); ``register(source, target, MyStep(...))`` runs it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable, ClassVar

import numpy as np

from ..line_search import backtracking_armijo, strong_wolfe
from . import _fast
from ._validation import as_choice, as_real
from .gradient import objective_gradient, steepest_descent_direction
from .icp import best_rigid_motion
from .motion import make_transform, rigid_update, transform_points, twist_exp, twist_log
from .newton import newton_step, newton_system, sdm_system
from .targets import Correspondences

__all__ = ["Iterate", "StepResult", "Step", "ICP", "Gradient", "GaussNewton", "SDM", "Newton", "STEPS", "METHODS",
           "LINE_SEARCHES", "make_step", "line_objective"]

LINE_SEARCHES = ("none", "armijo", "wolfe")
MOTIONS = ("exp", "first", "second")
WOLFE_C2 = 0.1  # a fairly exact search: registration objectives are cheap to evaluate compared with a bad step


@dataclass(frozen=True)
class Iterate:
    """What the loop hands a step: the correspondences ``corr`` of the current pose x_i (working frame),
    ``correspond(x, need)`` the correspondences of other positions of the same points (no distance
    limit: for line searches), and ``max_distance`` (working frame)."""

    corr: Correspondences
    correspond: Callable[[np.ndarray, str], Correspondences]
    max_distance: float = np.inf


@dataclass(frozen=True)
class StepResult:
    """One step: the rigid motion ``transformation`` ΔT (4x4, applied as T ← ΔT T), the step length
    ``step_length`` s along the twist, ``nfev`` objective evaluations of its line search, and
    ``success``/``message`` (False when a line search found no decrease)."""

    transformation: np.ndarray
    step_length: float
    nfev: int = 0
    success: bool = True
    message: str = ""


@dataclass(frozen=True, kw_only=True)
class Step:
    """Base of the step classes. Options common to every method: ``line_search`` (see the module
    docstring) and ``rank_tolerance``, the relative threshold on the generalised eigenvalues of (H, M)
    below which motions count as unobservable (:func:`~course.registration.newton.solve_observable`)."""

    name: ClassVar[str]
    aliases: ClassVar[tuple[str, ...]] = ()
    needs: ClassVar[str]
    residual: ClassVar[str]

    line_search: str = "none"
    rank_tolerance: float = 1e-6

    def __post_init__(self) -> None:
        as_choice(self.line_search, "line_search", LINE_SEARCHES)
        as_real(self.rank_tolerance, "rank_tolerance", positive=True, below=1.0)

    @classmethod
    def options(cls) -> tuple[str, ...]:
        """The names of this method's options."""
        return tuple(f.name for f in dataclasses.fields(cls))

    def objective(self, corr: Correspondences) -> float:
        """Σ r_i² at the correspondences (r_i = ‖x_i − y_i‖ or d_i, see ``residual``)."""
        if self.residual == "point":
            return float(np.einsum("ij,ij->", corr.residual, corr.residual))
        return float(np.einsum("i,i->", corr.distance, corr.distance))

    def twist(self, corr: Correspondences) -> np.ndarray:
        """The step's twist C = (c̄, c) (6,) at these correspondences."""
        raise NotImplementedError

    def fixed_step(self) -> float:
        """s of ``line_search="none"``."""
        return 1.0

    def apply(self, C: np.ndarray) -> np.ndarray:
        """The rigid motion (4x4) that the twist C stands for: exp(C), the helical motion."""
        return twist_exp(C)

    def __call__(self, it: Iterate) -> StepResult:
        C = self.twist(it.corr)
        if self.line_search == "none":
            s = self.fixed_step()
            return StepResult(self.apply(s * C), s)
        return self.search(it, C)

    def search(self, it: Iterate, C: np.ndarray) -> StepResult:
        """A line search on φ(s) along C (``line_search`` "armijo" or "wolfe")."""
        phi, dphi, phi0, der0 = line_objective(it, C, self.residual)
        if not der0 < 0:  # no descent direction: a stationary point (to round-off)
            return StepResult(np.eye(4), 0.0, 0, True, "stationary point: phi'(0) >= 0")
        if self.line_search == "armijo":
            r = backtracking_armijo(phi, phi0, der0, step0=1.0)
        else:
            r = strong_wolfe(phi, dphi, phi0, der0, step0=1.0, c2=WOLFE_C2)
        if r.success or r.value < phi0:  # a decrease without the curvature condition is still a sound step
            return StepResult(self.apply(r.step * C), float(r.step), r.nfev)
        return StepResult(np.eye(4), 0.0, r.nfev, False, f"the {self.line_search} line search found no decrease "
                                                         f"({r.message})")


@dataclass(frozen=True, kw_only=True)
class ICP(Step):
    """Point-to-point ICP (Lecture §2.3): the closed-form rigid motion (``closed_form`` "svd" or
    "quaternion") that maps the points onto their closest points. With a line search: along the twist
    log(ΔT) of that motion."""

    name: ClassVar[str] = "icp"
    aliases: ClassVar[tuple[str, ...]] = ("point-to-point", "point_to_point")
    needs: ClassVar[str] = "points"
    residual: ClassVar[str] = "point"

    closed_form: str = "svd"

    def __post_init__(self) -> None:
        super().__post_init__()
        as_choice(self.closed_form, "closed_form", ("svd", "quaternion"))

    def closed_form_motion(self, corr: Correspondences) -> np.ndarray:
        """:func:`~course.registration.icp.best_rigid_motion` of the pairs (x_i, y_i), as a 4x4 transform."""
        if self.closed_form == "svd":
            return _fast.rigid_motion(corr.x, corr.foot)
        return make_transform(*best_rigid_motion(corr.x, corr.foot, method=self.closed_form))

    def twist(self, corr):
        return twist_log(self.closed_form_motion(corr))

    def __call__(self, it):
        if self.line_search == "none":
            return StepResult(self.closed_form_motion(it.corr), 1.0)
        return self.search(it, self.twist(it.corr))


@dataclass(frozen=True, kw_only=True)
class Gradient(Step):
    """Steepest descent in the M metric (Lecture §2.2): D = −M⁻¹∇F, ∇F = 2 Σ (f_i, x_i × f_i), applied as
    the exact rigid motion exp(sD). ``line_search="none"`` takes the fixed step s = ``step`` (default ½:
    linearised ICP, the rate 1 − λ_min(M⁻¹H) of §2.3; in general e_{k+1} ≈ (I − 2s M⁻¹H) e_k)."""

    name: ClassVar[str] = "gradient"
    aliases: ClassVar[tuple[str, ...]] = ("gradient-descent",)
    needs: ClassVar[str] = "points"
    residual: ClassVar[str] = "point"

    line_search: str = "wolfe"
    step: float | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.line_search == "none":
            object.__setattr__(self, "step", 0.5 if self.step is None else as_real(self.step, "step", positive=True))
        elif self.step is not None:
            raise ValueError(f"step is the fixed step of line_search='none'; with line_search={self.line_search!r} "
                             "the search chooses it (leave step out)")

    def twist(self, corr):
        return steepest_descent_direction(_fast.motion_matrix(corr.x), objective_gradient(corr.x, corr.foot))

    def fixed_step(self):
        return self.step


@dataclass(frozen=True, kw_only=True)
class GaussNewton(Step):
    """Gauss–Newton on the point-to-plane residuals (Chen–Medioni; Lecture §2.4, α_ij = 0):
    H C = −b with H = Σ h_i h_iᵀ, b = Σ d_i h_i, h_i = (n_i, x_i × n_i), solved in the observable
    subspace. ``motion`` ("exp", "first", "second"): how the twist becomes a rigid motion
    (:func:`~course.registration.motion.rigid_update`; line searches follow exp(sC), so they need "exp").
    The first- and second-order motions approximate exp(C) to O(‖C‖²) and O(‖C‖³) about the origin of
    the coordinates they act in; :func:`~course.registration.register` applies them in its working frame,
    about the source's centroid and in units of its size, so that they do not depend on where the
    world origin is."""

    name: ClassVar[str] = "gauss-newton"
    aliases: ClassVar[tuple[str, ...]] = ("gauss_newton", "gn", "point-to-plane", "point_to_plane")
    needs: ClassVar[str] = "normals"
    residual: ClassVar[str] = "plane"

    motion: str = "exp"

    def __post_init__(self) -> None:
        super().__post_init__()
        as_choice(self.motion, "motion", MOTIONS)
        if self.line_search != "none" and self.motion != "exp":
            raise ValueError(f"line_search={self.line_search!r} searches along exp(sC), so it needs motion='exp' "
                             f"(got motion={self.motion!r})")

    def system(self, corr: Correspondences) -> tuple[np.ndarray, np.ndarray]:
        """(H, b) of the step H C = −b at these correspondences
        (:func:`~course.registration.newton.point_to_plane_system`)."""
        return _fast.plane_system(corr.x, corr.normal, corr.distance)

    def system_and_metric(self, corr: Correspondences) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(H, b) of :meth:`system` and the motion matrix M of the points (one pass over them)."""
        return _fast.plane_and_motion(corr.x, corr.normal, corr.distance)

    def twist(self, corr):
        # solve_observable(H, b, M, rank_tolerance).step (Lecture §2.4), through the loop's fast path
        return _fast.observable_step(*self.system_and_metric(corr), self.rank_tolerance)

    def apply(self, C):
        return rigid_update(C, self.motion)


@dataclass(frozen=True, kw_only=True)
class SDM(GaussNewton):
    """Squared-distance minimisation (Lecture §2.4): F2 with the curvature terms α_ij = d_i/(d_i − ρ_ij),
    clamped at 0 when ``clamp`` (the lecture's rule); ``second_order`` models the residual term with the
    second-order motion (:func:`~course.registration.newton.sdm_system`)."""

    name: ClassVar[str] = "sdm"
    aliases: ClassVar[tuple[str, ...]] = ()
    needs: ClassVar[str] = "curvatures"

    clamp: bool = True
    second_order: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        for opt in ("clamp", "second_order"):
            if not isinstance(getattr(self, opt), (bool, np.bool_)):
                raise ValueError(f"{opt} must be True or False, got {getattr(self, opt)!r}")

    def system(self, corr):
        return self._sdm(corr, _fast.plane_system(corr.x, corr.normal, corr.distance))

    def system_and_metric(self, corr):
        H, b, M = _fast.plane_and_motion(corr.x, corr.normal, corr.distance)
        return (*self._sdm(corr, (H, b)), M)

    def _sdm(self, corr: Correspondences, plane: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        return sdm_system(corr.x, corr.normal, corr.distance, corr.curvatures, corr.directions, self.clamp,
                          self.second_order, plane=plane)


@dataclass(frozen=True, kw_only=True)
class Newton(GaussNewton):
    """Newton's method on F(C) = Σ d²(exp(C) x_i) (Lecture §2.4): the exact Hessian
    (:func:`~course.registration.newton.newton_system`) where it is positive definite in the
    observable subspace, the Gauss–Newton matrix elsewhere (:func:`~course.registration.newton.newton_step`)."""

    name: ClassVar[str] = "newton"
    aliases: ClassVar[tuple[str, ...]] = ("exact-newton", "exact_newton")
    needs: ClassVar[str] = "curvatures"

    def twist(self, corr):
        Hp, bp, M = _fast.plane_and_motion(corr.x, corr.normal, corr.distance)
        H, b = newton_system(corr.x, corr.normal, corr.distance, corr.curvatures, corr.directions, plane=(Hp, bp))
        return newton_step(H, b, M, Hp, self.rank_tolerance)[0].step


def _slopes(x: np.ndarray, C: np.ndarray, corr: Correspondences, residual: str) -> tuple[np.ndarray, np.ndarray]:
    """Per point: r_i² and d(r_i²)/ds along x(s) = exp(sC) x, whose velocity is v(x) = c̄ + c × x
    (the foot point held fixed: its motion changes r_i² only to second order)."""
    v = C[:3] + np.cross(C[3:], x)
    if residual == "point":
        f = corr.residual
        return np.einsum("ij,ij->i", f, f), 2 * np.einsum("ij,ij->i", f, v)
    d = corr.distance
    return d * d, 2 * d * np.einsum("ij,ij->i", corr.normal, v)


def line_objective(it: Iterate, C: np.ndarray, residual: str):
    """φ(s) = Σ_i min(r_i(s)², max_distance²) along the twist C, with r_i(s) the residual ("point":
    ‖x_i(s) − y_i(s)‖, "plane": n_iᵀ(x_i(s) − y_i(s))) of x_i(s) = exp(sC) x_i against its closest point
    y_i(s), found afresh at every s; a point whose closest point lies beyond max_distance counts
    max_distance² (Lecture §2.2, a line search on the true objective). φ'(s) = Σ_inside d(r_i²)/ds.

    Returns (φ, φ', φ(0), φ'(0)); φ(0) and φ'(0) come from the iterate's correspondences, and each
    φ(s) costs one correspondence search (cached, shared with φ'(s))."""
    x = it.corr.x
    cap = it.max_distance**2
    need = "points" if residual == "point" else "normals"
    cache: dict[float, tuple[float, float]] = {}

    def evaluate(s: float) -> tuple[float, float]:
        if s not in cache:
            xs = transform_points(twist_exp(s * C), x)
            c = it.correspond(xs, need)
            sq, slope = _slopes(xs, C, c, residual)
            f = xs - c.foot
            inside = np.einsum("ij,ij->i", f, f) <= cap
            cache[s] = float(np.sum(np.where(inside, sq, cap))), float(np.sum(slope[inside]))
        return cache[s]

    sq0, slope0 = _slopes(x, C, it.corr, residual)
    return (lambda s: evaluate(s)[0]), (lambda s: evaluate(s)[1]), float(sq0.sum()), float(slope0.sum())


STEPS: dict[str, type[Step]] = {cls.name: cls for cls in (ICP, Gradient, GaussNewton, SDM, Newton)}
METHODS: dict[str, str] = {alias: cls.name for cls in STEPS.values() for alias in (cls.name, *cls.aliases)}
LOOP_OPTIONS = ("init", "max_iterations", "tolerance", "max_distance", "true_transformation")
_RENAMED = {"step_control": "line_search ('none', 'armijo', 'wolfe')"}


def make_step(method: str | Step, **options) -> Step:
    """The step object for ``method`` (a name or alias of :data:`METHODS`, or a :class:`Step`, returned
    as it is) with ``options``; an option the method does not have is a ``TypeError`` that lists the
    method's options."""
    if isinstance(method, Step):
        if options:
            raise TypeError(f"options {', '.join(sorted(options))} go to the step object itself, e.g. "
                            f"{type(method).__name__}({', '.join(f'{k}=...' for k in sorted(options))})")
        return method
    if not isinstance(method, str) or method.lower() not in METHODS:
        raise ValueError(f"method must be a Step object or one of {sorted(METHODS)}, got {method!r}")
    cls = STEPS[METHODS[method.lower()]]
    unknown = sorted(set(options) - set(cls.options()))
    if unknown:
        hints = "".join(_hint(k) for k in unknown)
        raise TypeError(f"method {cls.name!r} has no option(s) {', '.join(unknown)}{hints}. Options of {cls.__name__}: "
                        f"{', '.join(cls.options())}; of every method: {', '.join(LOOP_OPTIONS)}")
    return cls(**options)


def _hint(option: str) -> str:
    owners = [c.__name__ for c in STEPS.values() if option in c.options()]
    if owners:
        return f"; {option} is an option of {', '.join(owners)}"
    return f"; {option} is now {_RENAMED[option]}" if option in _RENAMED else ""
