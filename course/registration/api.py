"""One entry point for every registration method of Lecture §2: :func:`register`, the loop
correspond → record → step → update around the step objects of :mod:`course.registration.steps`.

The result mirrors Open3D's and scipy's result objects: a 4x4 ``transformation`` mapping the source
onto the target, ``fitness`` / ``inlier_rmse`` as Open3D defines them, ``success``, ``message``,
``nit``, ``nfev`` as scipy's ``OptimizeResult``, and the per-iteration ``history`` notebooks plot.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from . import _fast
from ._validation import as_count, as_points, as_real, as_transform
from .gradient import motion_matrix
from .icp import plane_matrix
from .motion import rotation_angle, rotation_error_deg, transform_points, translation_error
from .newton import UnobservableMotionWarning, describe_unobservable, solve_observable, unobservable_message
from .steps import METHODS, Iterate, Step, StepResult, make_step
from .surfaces import Surface
from .targets import Correspondences, Frame, Target, as_target

__all__ = ["RegistrationHistory", "RegistrationResult", "register", "METHODS"]


@dataclass
class RegistrationHistory:
    """Per-iteration records; entry 0 is the initial pose, entry k the pose after k iterations.

    ``transformation`` the pose (4x4) of every iterate; ``objective`` the method's objective at the
    correspondences (point-to-point Σ‖x_i − y_i‖² for ICP and gradient, Σ d_i² for Gauss–Newton, SDM
    and Newton); ``inlier_rmse``; ``fitness``; ``step_length`` the step s that led to the iterate (1 for
    a full step; NaN at entry 0); ``step_norm`` its size, rotation angle (rad) + translation / size of
    the source; ``rotation_error_deg`` and ``translation_error`` against ``true_transformation`` (NaN
    when not given); ``wall_time`` seconds since the start (correspondence searches included);
    ``nfev`` correspondence searches (objective evaluations) spent on the iterate, line search included.
    """

    transformation: list[np.ndarray] = field(default_factory=list)
    objective: list[float] = field(default_factory=list)
    inlier_rmse: list[float] = field(default_factory=list)
    fitness: list[float] = field(default_factory=list)
    step_length: list[float] = field(default_factory=list)
    step_norm: list[float] = field(default_factory=list)
    rotation_error_deg: list[float] = field(default_factory=list)
    translation_error: list[float] = field(default_factory=list)
    wall_time: list[float] = field(default_factory=list)
    nfev: list[int] = field(default_factory=list)

    def pose_error(self, scale: float = 1.0) -> np.ndarray:
        """√(θ² + (‖Δt‖/scale)²) against the truth, θ in radians (for convergence orders)."""
        return np.hypot(np.radians(self.rotation_error_deg), np.asarray(self.translation_error) / scale)


@dataclass
class RegistrationResult:
    """Outcome of :func:`register` (in the spirit of Open3D's RegistrationResult and scipy's OptimizeResult).

    ``transformation`` (4x4) maps the source onto the target; ``fitness`` and ``inlier_rmse`` at that pose
    (as Open3D's); ``success`` (the step norm fell below ``tolerance``), ``message``, ``nit`` iterations,
    ``nfev`` correspondence searches; ``objective`` the method's objective at the last pose; ``method``
    the method's name and ``step`` the step object with its options; ``unobservable`` the motions the
    target cannot fix (empty if none); ``history`` the per-iteration records."""

    transformation: np.ndarray
    fitness: float
    inlier_rmse: float
    success: bool
    message: str
    nit: int
    nfev: int
    objective: float
    method: str
    step: Step
    history: RegistrationHistory
    unobservable: list[str] = field(default_factory=list)

    @property
    def rotation(self) -> np.ndarray:
        return self.transformation[:3, :3]

    @property
    def translation(self) -> np.ndarray:
        return self.transformation[:3, 3]


def register(
    source: np.ndarray,
    target: Surface | Target | np.ndarray,
    method: str | Step = "sdm",
    *,
    init: np.ndarray | None = None,
    max_iterations: int = 50,
    tolerance: float = 1e-10,
    max_distance: float = np.inf,
    true_transformation: np.ndarray | None = None,
    **options,
) -> RegistrationResult:
    """Rigid registration: find T = (R, t) minimising Σ d²(R p_i + t, Φ) (Lecture §2, problem (1)).

    Each iteration finds the correspondences of the moved points x_i = T p_i, records them, asks the
    method's step object for a step ΔT and updates T ← ΔT T (:mod:`course.registration.steps`).
    The problem is solved centred on the source and scaled to its size (:class:`~.targets.Frame`),
    so its accuracy does not depend on where the points lie or on their units.

    Parameters
    ----------
    source : (n, 3) array
        The points p_i (n ≥ 3, not collinear).
    target : Surface, Target or (m, 3) array
        An analytic :class:`~.surfaces.Surface` (exact foot points, normals, curvatures), a
        :class:`~.targets.PointCloudTarget` (normals and curvatures given or estimated on demand), or
        an array of target points.
    method : str or Step
        "icp" (point-to-point), "gradient", "gauss-newton" (point-to-plane), "sdm", "newton" (and the
        aliases of :data:`METHODS`), or a step object such as ``SDM(clamp=False)``.
    init : (4, 4) array, optional
        Initial pose (default identity).
    max_iterations : int
        At most this many steps.
    tolerance : float
        Stop (``success=True``) when a step's norm, rotation angle (rad) + translation / size of the
        source, is at most this, or at most the round-off level of the coordinates, eps·max‖p_i‖ /
        size (what points far from the origin can resolve: 2e-7 for a unit object 1e9 away).
        ``tolerance=0`` runs all ``max_iterations`` steps (unless a step is exactly zero).
    max_distance : float
        Pairs farther apart than this are not correspondences (``np.inf``: no limit).
    true_transformation : (4, 4) array, optional
        The truth, if known: fills ``history.rotation_error_deg`` and ``translation_error``.
    **options
        The method's own options (:mod:`~course.registration.steps`): ``line_search`` ("none",
        "armijo", "wolfe") and ``rank_tolerance`` for every method; ``closed_form`` (ICP); ``step``
        (gradient, fixed step of ``line_search="none"``); ``motion`` (Gauss–Newton, SDM, Newton);
        ``clamp``, ``second_order`` (SDM). An option the method does not have is a ``TypeError``.

    Returns
    -------
    RegistrationResult

    Warns
    -----
    UnobservableMotionWarning
        When the target can slide along itself (planes, surfaces of revolution): the message names
        the motions; steps are taken in the observable subspace.

    Examples
    --------
    >>> import numpy as np
    >>> from course.registration import Ellipsoid, register
    >>> from course.registration.problems import misaligned
    >>> E = Ellipsoid((1.0, 0.7, 0.45))
    >>> p = misaligned(E, n=300, angle_deg=10.0, shift=0.05, seed=0)
    >>> r = register(p.source, E, "gauss-newton", true_transformation=p.transformation)
    >>> r.success, r.nit, bool(np.allclose(r.transformation, p.transformation, atol=1e-9))
    (True, 5, True)
    >>> [f"{e:.1e}" for e in r.history.rotation_error_deg[:4]]    # degrees: quadratic convergence
    ['1.0e+01', '1.7e+00', '2.4e-02', '3.7e-06']
    >>> register(p.source, E, "icp", max_iterations=3).message
    'maximum number of iterations reached'
    >>> register(p.source, E, "icp", clamp=False)
    Traceback (most recent call last):
    ...
    TypeError: method 'icp' has no option(s) clamp; clamp is an option of SDM. Options of ICP: line_search, rank_tolerance, closed_form; of every method: init, max_iterations, tolerance, max_distance, true_transformation
    """
    step = make_step(method, **options)
    p = as_points(source, "source", min_points=3)
    target = as_target(target)
    T0 = np.eye(4) if init is None else as_transform(init, "init")
    T_true = None if true_transformation is None else as_transform(true_transformation, "true_transformation")
    max_iterations = as_count(max_iterations, "max_iterations")
    tolerance = as_real(tolerance, "tolerance", nonnegative=True)
    max_distance = as_real(max_distance, "max_distance", positive=True, allow_inf=True)

    x0 = transform_points(T0, p)
    frame = Frame.of(x0)                 # raises for coincident or collinear sources
    local, dmax = frame.to_local(x0), max_distance / frame.scale
    roundoff = np.finfo(float).eps * float(np.abs(x0).max()) / frame.scale  # finest step the coordinates resolve
    T, state, last, step_norm = np.eye(4), None, StepResult(np.eye(4), np.nan, 0), np.nan
    success, message, unobservable = False, "maximum number of iterations reached", []
    hist, t0 = RegistrationHistory(), time.perf_counter()

    def correspond(x: np.ndarray, need: str) -> Correspondences:  # other positions of the same points
        return target.correspondences(x, np.inf, need, state if len(x) == len(p) else None, frame)

    for k in range(max_iterations + 1):
        x = transform_points(T, local)
        corr = target.correspondences(x, dmax, step.needs, state, frame)
        state = corr.state
        if k == 0:
            _check_correspondences(corr, target, x, frame, max_distance)
            unobservable = _warn_unobservable(corr, target, frame, step.rank_tolerance)
        pose = frame.pose_to_world(T) @ T0
        hist.transformation.append(pose)
        hist.objective.append(step.objective(corr) * frame.scale**2)
        hist.inlier_rmse.append(corr.inlier_rmse * frame.scale)
        hist.fitness.append(corr.fitness)
        hist.step_length.append(last.step_length)
        hist.step_norm.append(step_norm)
        hist.rotation_error_deg.append(np.nan if T_true is None else rotation_error_deg(pose, T_true))
        hist.translation_error.append(np.nan if T_true is None else translation_error(pose, T_true))
        hist.wall_time.append(time.perf_counter() - t0)
        hist.nfev.append(1 + last.nfev)
        if success or k == max_iterations:
            break
        if len(corr) < 3:
            message = f"stopped: only {len(corr)} correspondences left within max_distance"
            warnings.warn(message, RuntimeWarning, stacklevel=2)
            break
        last = step(Iterate(corr, correspond, dmax))
        if not last.success:
            message = f"stopped: {last.message}"
            break
        T = last.transformation @ T
        step_norm = rotation_angle(last.transformation) + float(np.linalg.norm(last.transformation[:3, 3]))
        if step_norm <= tolerance:
            success, message = True, f"converged: step norm {step_norm:.3g} <= tolerance {tolerance:g}"
        elif tolerance > 0 and step_norm <= roundoff:
            success, message = True, (f"converged to round-off: step norm {step_norm:.3g} <= {roundoff:.2g}, the "
                                      f"precision of the coordinates (eps x max|p| / size of the source; tolerance "
                                      f"{tolerance:g} is finer than they resolve)")
    return RegistrationResult(
        transformation=hist.transformation[-1], fitness=hist.fitness[-1], inlier_rmse=hist.inlier_rmse[-1],
        success=success, message=message, nit=len(hist.objective) - 1, nfev=int(sum(hist.nfev)),
        objective=hist.objective[-1], method=step.name, step=step, history=hist, unobservable=unobservable)


def _check_correspondences(corr: Correspondences, target: Target, x: np.ndarray, frame: Frame,
                           max_distance: float) -> None:
    """At the initial pose: at least 3 correspondences, or a ``ValueError`` saying how far the target is."""
    if len(corr) == 0:
        nearest = float(np.min(target.nearest_distance(x, frame))) * frame.scale
        raise ValueError(f"no correspondences within max_distance = {max_distance:g}: the nearest source-target "
                         f"distance is {nearest:.4g}; increase max_distance or give a better init")
    if len(corr) < 3:
        raise ValueError(f"only {len(corr)} correspondences within max_distance = {max_distance:g}; "
                         "at least 3 are needed to determine a rigid motion")


def _warn_unobservable(corr: Correspondences, target: Target, frame: Frame, rank_tolerance: float) -> list[str]:
    """At the initial pose: the motions that do not change Σ d_i² to second order, the null space of
    (H, M) with H = Σ h_i h_iᵀ, h_i = (n_i, x_i × n_i) (Lecture §2.4); named in an
    :class:`UnobservableMotionWarning`. Skipped for point clouds without normals at hand."""
    normals = target.normals_at(corr, frame)
    if normals is None:
        return []
    H, _, M = _fast.plane_and_motion(corr.x, normals, np.zeros(len(corr.x)))
    try:
        lam = _fast.observable_eigenvalues(H, M)
    except np.linalg.LinAlgError:  # M not positive definite: let solve_observable answer
        lam = np.full(6, np.nan)
    if lam[0] > 4 * rank_tolerance * lam[-1]:  # clearly observable: no need for the formula functions below
        return []
    null = solve_observable(plane_matrix(corr.x, normals), np.zeros(6), motion_matrix(corr.x), rank_tolerance).null_space
    if not null.shape[1]:
        return []
    warnings.warn(unobservable_message(null, rank_tolerance, frame.center, frame.scale), UnobservableMotionWarning,
                  stacklevel=3)
    return describe_unobservable(null, frame.center, frame.scale)
