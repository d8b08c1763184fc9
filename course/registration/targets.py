"""Registration targets behind one interface (Lecture §2.2–2.4): closest-point correspondences — foot
points y_i, normals n_i, signed distances d_i = n_iᵀ(x_i − y_i) and curvature data — of the moved
source points x_i, from an analytic surface (:class:`SurfaceTarget`, exact normal foot points) or a
point cloud (:class:`PointCloudTarget`, the nearest target point, through a KD-tree built once).

Both answer in a :class:`Frame`: :func:`~course.registration.register` centres the problem on the
source and scales it to the source's size, so that the 6x6 systems it solves do not depend on where
the scans lie or on their units (a unit object 1e9 away from the origin, or 1e-9 across, registers
like one of size 1 at the origin); a target maps the frame's points to its own coordinates and its
answers back.
"""

from __future__ import annotations

import ctypes
from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import pykdtree
from pykdtree.kdtree import KDTree

from .._lazy import deferred
from ._validation import as_array, as_count, as_points, point_spread
from .estimation import estimate_curvatures, estimate_normals
from .surfaces import Surface

cKDTree = deferred("scipy.spatial", "cKDTree")  # from scipy.spatial import cKDTree, on first use

__all__ = ["Frame", "Correspondences", "NearestState", "Target", "SurfaceTarget", "PointCloudTarget", "as_target",
           "find_correspondences", "NEEDS"]

NEEDS = ("points", "normals", "curvatures")
NEAREST_CANDIDATES = 4  # K of PointCloudTarget.nearest
KDTREE_LEAFSIZE = 16    # pykdtree's default
BOUND_SLACK = 1 + 8 * np.finfo(float).eps  # _query: the bound asked of the tree, relative
PARALLEL_QUERY = 2048   # queries of at least this many points run on every core (pykdtree's OpenMP default)


def _pykdtree_openmp() -> ctypes.CDLL | None:
    """The OpenMP runtime that pykdtree's wheel bundles (already loaded with it; ``pykdtree.libs`` of a
    manylinux wheel, ``.dylibs`` of a macOS one), or None where none is found (then queries use
    OpenMP's default thread count)."""
    root = Path(pykdtree.__file__).parent
    for lib in sorted(root.parent.glob("pykdtree.libs/lib*omp*")) + sorted(root.glob(".dylibs/lib*omp*")):
        try:
            omp = ctypes.CDLL(str(lib))
        except OSError:
            continue
        if hasattr(omp, "omp_get_max_threads") and hasattr(omp, "omp_set_num_threads"):
            return omp
    return None


_OPENMP = _pykdtree_openmp()


@dataclass(frozen=True)
class Frame:
    """Working coordinates x̃ = (x − center) / scale: registration runs centred on the source and in
    units of its size (:func:`Frame.of`). Normals and directions do not change; distances scale by
    1/scale and curvatures by scale."""

    center: np.ndarray
    scale: float

    @classmethod
    def of(cls, points: np.ndarray, name: str = "source points") -> "Frame":
        """The frame centred on the points' centroid with unit RMS radius; a ``ValueError`` when the
        points coincide or are collinear (:func:`~course.registration._validation.point_spread`)."""
        return cls(*point_spread(points, name))

    @property
    def is_identity(self) -> bool:
        return self.scale == 1.0 and not self.center.any()

    def to_local(self, x: np.ndarray) -> np.ndarray:
        return x if self.is_identity else (x - self.center) / self.scale

    def to_world(self, x: np.ndarray) -> np.ndarray:
        return x if self.is_identity else self.center + self.scale * x

    def pose_to_world(self, T: np.ndarray) -> np.ndarray:
        """The world transform of a frame transform T: x ↦ center + scale · T((x − center)/scale)."""
        W = T.copy()
        W[:3, 3] = self.center + self.scale * T[:3, 3] - T[:3, :3] @ self.center
        return W

    def pose_to_local(self, T: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`pose_to_world`."""
        L = T.copy()
        L[:3, 3] = (T[:3, 3] + T[:3, :3] @ self.center - self.center) / self.scale
        return L


IDENTITY = Frame(np.zeros(3), 1.0)


@dataclass(frozen=True)
class Correspondences:
    """Matched pairs for the source points with a correspondence within the maximum distance, in the
    frame the target was asked in.

    ``index`` (m,) indices into the source; ``x`` (m, 3) source points; ``foot`` y (m, 3);
    ``normal`` n (m, 3) or None; ``distance`` d = nᵀ(x − y) (m,) or None; ``curvatures`` κ (m, 2)
    and ``directions`` (m, 2, 3) or None; ``n_source`` the number of source points; ``state`` what the
    target can reuse at the next query of the same source points (:meth:`PointCloudTarget.nearest`);
    ``target_index`` (m,) the matched target points of a point cloud (Open3D's ``correspondence_set``
    is ``np.stack([index, target_index], 1)``), None for a surface.
    """

    index: np.ndarray
    x: np.ndarray
    foot: np.ndarray
    normal: np.ndarray | None
    distance: np.ndarray | None
    curvatures: np.ndarray | None
    directions: np.ndarray | None
    n_source: int
    state: "NearestState | None" = None
    target_index: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.index)

    @cached_property
    def residual(self) -> np.ndarray:
        """f_i = x_i − y_i (m, 3)."""
        return self.x - self.foot

    @property
    def fitness(self) -> float:
        """Fraction of source points that have a correspondence (as Open3D's ``fitness``)."""
        return len(self.index) / self.n_source if self.n_source else 0.0

    @property
    def inlier_rmse(self) -> float:
        """√(mean ‖x_i − y_i‖²) over the correspondences (point-to-point, as Open3D's ``inlier_rmse``)."""
        if len(self.index) == 0:
            return 0.0
        f = self.residual
        return float(np.sqrt(np.einsum("ij,ij->", f, f) / len(f)))


class Target(ABC):
    """What registration asks of a target. Every method takes points ``x`` (n, 3) in ``frame``
    coordinates and answers in them."""

    @abstractmethod
    def correspondences(self, x: np.ndarray, max_distance: float = np.inf, need: str = "normals",
                        state: "NearestState | None" = None, frame: Frame = IDENTITY) -> Correspondences:
        """Closest points y_i of the x_i, keeping the pairs with ‖x_i − y_i‖ ≤ ``max_distance``.

        ``need``: "points" (foot points only), "normals" (also n_i and d_i = n_iᵀ(x_i − y_i)) or
        "curvatures" (also κ_ij and the principal directions n_ij). ``state``: the ``state`` of the
        previous answer for the same source points (a hint that saves work; never changes the answer)."""

    @abstractmethod
    def nearest_distance(self, x: np.ndarray, frame: Frame = IDENTITY) -> np.ndarray:
        """Distance of each x_i to the target (frame units)."""

    @abstractmethod
    def normals_at(self, corr: Correspondences, frame: Frame = IDENTITY) -> np.ndarray | None:
        """Unit normals (m, 3) of the target at the foot points of ``corr`` (found in ``frame``), or None
        when the target has none at hand (a point cloud whose normals were neither given nor estimated)."""


def _check_need(need: str) -> None:
    if need not in NEEDS:
        raise ValueError(f"need must be 'points', 'normals' or 'curvatures', got {need!r}")


class SurfaceTarget(Target):
    """An analytic :class:`~course.registration.surfaces.Surface` as a target: exact normal foot points,
    normals, signed distances and principal curvatures."""

    def __init__(self, surface: Surface):
        if not isinstance(surface, Surface):
            raise ValueError(f"surface must be a Surface, got {type(surface).__name__}")
        self.surface = surface

    def correspondences(self, x, max_distance=np.inf, need="normals", state=None, frame=IDENTITY):
        _check_need(need)
        fp = self.surface.closest_point(frame.to_world(x))
        n = len(x)
        distance = fp.distance / frame.scale
        keep = np.flatnonzero(np.abs(distance) <= max_distance) if np.isfinite(max_distance) else np.arange(n)
        sl = (lambda a: a[keep]) if len(keep) < n else (lambda a: a)
        return Correspondences(keep, sl(x), sl(frame.to_local(fp.point)), sl(fp.normal), sl(distance),
                               sl(fp.curvatures * frame.scale), sl(fp.directions), n)

    def nearest_distance(self, x, frame=IDENTITY):
        return np.abs(self.surface.signed_distance(frame.to_world(x))) / frame.scale

    def normals_at(self, corr, frame=IDENTITY):
        return corr.normal if corr.normal is not None else self.surface.closest_point(frame.to_world(corr.x)).normal


@dataclass
class NearestState:
    """What :meth:`PointCloudTarget.nearest` keeps between calls for the same source points: the
    position ``origin`` (n, 3) at which each point was last queried, the indices ``candidates`` (n, K)
    of its K nearest target points then (m where fewer lay within the query bound), and a radius
    ``clear`` (n,): every other target point lies at least that far from the origin (−inf: no
    certificate, the row was queried for its nearest point only); ``nearest`` (n,) the nearest target
    point of position ``reference`` (n, 3), and ``margin2`` (n,) the squared distance a point may move
    from its reference with that nearest point unchanged (the reference is the origin after a query,
    and moves to where the certificate last passed: the point's distances to its K candidates are
    known exactly there); ``sample`` the positions of every 16th point at the last call and ``step2``
    their median squared move then (NaN before a second call), from which the next move is predicted;
    ``certified`` whether any row holds K candidates; ``none_bound``: a row whose ``nearest`` is m with a
    margin has no target point within that distance of any position inside its margin (a call with a
    larger ``max_distance`` checks those rows again).

    Every row is a fact about the target at the row's origin and reference, whichever call wrote it, so
    the arrays are updated in place (a state handed to a line-search trial stays valid for the loop)."""

    origin: np.ndarray
    candidates: np.ndarray
    clear: np.ndarray
    reference: np.ndarray
    nearest: np.ndarray
    margin2: np.ndarray
    sample: np.ndarray
    step2: float = np.nan
    certified: bool = False  # some row holds K candidates (before that every row is queried again)
    none_bound: float = np.inf  # rows with nearest m and a margin: no target point within this distance


SAMPLE_EVERY = 16  # NearestState.sample: the rows whose moves predict the next one


def _median(a: np.ndarray) -> float:
    """``np.median`` of a 1-d array (the same value) by partitioning: ~7x faster on the few hundred
    sampled moves of :class:`NearestState`."""
    h = len(a) // 2
    if not len(a):
        return np.nan
    if len(a) % 2:
        return float(np.partition(a, h)[h])
    part = np.partition(a, (h - 1, h))
    return float((part[h - 1] + part[h]) / 2)


def _row_dot(a: np.ndarray, b: np.ndarray | None = None, overwrite: bool = False) -> np.ndarray:
    """Σ_j a_ij b_ij of (n, 3) rows (b = a if not given), in the order ``np.einsum("ij,ij->i", a, b)`` adds
    the products on x86-64 (numpy 2: (p_0 + p_2) + p_1, bit-identical to it there; to round-off elsewhere)
    with three array operations: einsum loops over the 3 products of each row (measured 55 vs 16-22 us
    for 3861 rows). ``overwrite``: the products may be written into ``a`` (a temporary of the caller)."""
    if overwrite:
        t = np.multiply(a, a if b is None else b, out=a)
    else:
        t = a * (a if b is None else b)
    out = t[:, 0] + t[:, 2]
    out += t[:, 1]
    return out


UNIT_BLOCK = 8192  # _unit_already: rows per block (buffers that stay in cache instead of arrays of the target's size)


def _unit_already(rows: np.ndarray) -> bool:
    """Whether every row of ``rows`` (r, 3) has unit length to round-off, |‖a‖ − 1| ≤ 4 eps (False for NaN), a
    block of rows at a time: the same lengths as one pass over all rows, without temporaries of the target's
    size (200k normals and 400k directions: 2.3 and 6.0 ms as one pass, their page faults included)."""
    tol = 4 * np.finfo(float).eps
    for i in range(0, len(rows), UNIT_BLOCK):
        length = np.sqrt(_row_dot(rows[i:i + UNIT_BLOCK]))
        if not np.abs(length - 1.0).max(initial=0.0) <= tol:
            return False
    return True


def _unit_rows(a: np.ndarray, name: str) -> np.ndarray:
    """The vectors along the last axis of ``a`` scaled to unit length (``a`` itself when they have it to
    round-off), or a ``ValueError`` naming the (nearly) zero ones."""
    if _unit_already(a.reshape(-1, 3)):  # as given normals usually are
        return a
    length = np.sqrt(_row_dot(a.reshape(-1, 3)).reshape(a.shape[:-1]))
    bad = ~(length > 1e-12 * max(1.0, float(length.max(initial=0.0))))
    if bad.any():
        rows = np.flatnonzero(bad.reshape(len(a), -1).any(axis=1))
        raise ValueError(f"{name}: {int(bad.sum())} vectors have (nearly) zero length (first at row {int(rows[0])}); "
                         "unit vectors are needed")
    return a / length[..., None]


class PointCloudTarget(Target):
    """A target point cloud (m, 3) with optional normals (m, 3) and curvature data κ (m, 2),
    directions (m, 2, 3), validated here once; the KD-tree is built here once. Missing normals and
    curvatures are estimated on first use (:mod:`course.registration.estimation`, ``k`` neighbours).
    ``cache_neighbours=False`` turns off the nearest-neighbour candidates of :meth:`nearest` (every query
    goes to the KD-tree). Float64 points and unit normals are kept without a copy (as scipy's ``cKDTree``
    keeps its data): do not modify them after constructing the target."""

    def __init__(
        self,
        points: np.ndarray,
        normals: np.ndarray | None = None,
        curvatures: np.ndarray | None = None,
        directions: np.ndarray | None = None,
        k: int = 16,
        cache_neighbours: bool = True,
    ):
        self.points = as_points(points, "target points", min_points=3)
        point_spread(self.points, "target points")
        m = len(self.points)
        if normals is not None:
            normals = as_points(normals, "target normals")
            if len(normals) != m:
                raise ValueError(f"target normals must have shape ({m}, 3), got {normals.shape}")
            normals = _unit_rows(normals, "target normals")
        if (curvatures is None) != (directions is None):
            raise ValueError("give both curvatures (m, 2) and directions (m, 2, 3), or neither")
        if curvatures is not None:
            curvatures = as_array(curvatures, "target curvatures")
            directions = as_array(directions, "target directions")
            if curvatures.shape != (m, 2) or directions.shape != (m, 2, 3):
                raise ValueError(f"curvatures must have shape ({m}, 2) and directions ({m}, 2, 3), got "
                                 f"{curvatures.shape} and {directions.shape}")
            for a, what in ((curvatures, "target curvatures"), (directions, "target directions")):
                if not (np.isfinite(a.sum()) or np.isfinite(a).all()):  # a finite sum: all finite (no temporary)
                    rows = np.flatnonzero(~np.isfinite(a.reshape(m, -1)).all(axis=1))
                    raise ValueError(f"{what} contain NaN or inf in {rows.size} rows (first row {int(rows[0])})")
            directions = _unit_rows(directions, "target directions")
        self._normals, self._curvatures, self._directions = normals, curvatures, directions
        self.k = as_count(k, "k", minimum=3)
        self.cache_neighbours = bool(cache_neighbours)
        self._kdtree = KDTree(self.points, leafsize=KDTREE_LEAFSIZE)  # nearest-neighbour queries (_query)
        self._padded = np.vstack([self.points, np.full((1, 3), np.inf)])  # index m: "no point"
        sample = self.points[:: max(1, m // 64)]
        self._spacing = _median(self._query(sample, 2, np.inf)[0][:, 1])  # typical point spacing (np.median's value)

    def __len__(self) -> int:
        return len(self.points)

    @cached_property
    def _tree(self) -> cKDTree:
        """scipy's KD-tree of the points, built on first use: the k-neighbourhoods of normal and curvature
        estimation (:mod:`~course.registration.estimation`; the tree the nearest-neighbour queries used
        before pykdtree, so that neighbours tied in distance are chosen as before)."""
        return cKDTree(self.points, leafsize=32, balanced_tree=False, compact_nodes=False)

    @property
    def normals(self) -> np.ndarray:
        """Unit normals (m, 3): as given, or estimated by local PCA on first use."""
        if self._normals is None:
            self._normals = estimate_normals(self.points, k=self.k, tree=self._tree)
        return self._normals

    def curvature_data(self) -> tuple[np.ndarray, np.ndarray]:
        """(κ (m, 2), directions (m, 2, 3)): as given, or estimated by local quadrics on first use."""
        if self._curvatures is None:
            est = estimate_curvatures(self.points, self.normals, k=max(self.k, 20), tree=self._tree)
            self._curvatures, self._directions = est.curvatures, est.directions
        return self._curvatures, self._directions

    def nearest(self, x: np.ndarray, state: NearestState | None = None,
                max_distance: float = np.inf) -> tuple[np.ndarray, np.ndarray, NearestState | None]:
        """Exact nearest target point of each x_i (world coordinates) within ``max_distance``:
        (distances, indices, state for the next call); distance inf and index m where there is none.

        A KD-tree query at a reference position x⁰_i returns the K nearest target points of x⁰_i
        (within twice ``max_distance``) and the radius D_i beyond which all the others lie. When x_i has
        moved by δ_i = ‖x_i − x⁰_i‖, every other target point is at least D_i − δ_i away from it, so if the
        nearest of the K candidates is closer than that, it is the nearest target point (and if no
        candidate lies within ``max_distance`` while D_i − δ_i exceeds it, no target point does); while
        δ_i < (d2_i − d1_i)/2, d1_i and d2_i the two nearest distances at x⁰_i, the nearest has not changed.
        Where the certificate holds, the distances to the K candidates are known exactly at x_i, so x_i
        becomes the reference of that cheaper test (with d2_i the next candidate or D_i − δ_i): a point
        drifting a little at every iteration (ICP) passes it instead of computing its K distances again.
        Only the points without such a certificate are queried again. Registration moves points less
        and less, so late iterations query few points."""
        idx, state = self._nearest_index(x, state, max_distance)
        diff = x - self._padded[idx]
        dist = np.sqrt(_row_dot(diff, overwrite=True))
        found = dist <= max_distance
        return np.where(found, dist, np.inf), np.where(found, idx, len(self.points)), state

    def _nearest_index(self, x: np.ndarray, state: NearestState | None,
                       max_distance: float) -> tuple[np.ndarray, NearestState | None]:
        """The index of the exact nearest target point of each x_i, or m where certainly no target point
        lies within ``max_distance`` (an index < m may still lie farther: callers compare the distance).

        Points that must be queried again are queried for K candidates (a certificate for later calls)
        only when the move predicted for the next call, this call's median move times its ratio to the
        previous call's, is below the target's spacing; before that (the first iterations from a far
        start, when certificates would not hold at the next call) for their nearest point only, within
        ``max_distance``, as Open3D does. Gauss–Newton's moves shrink fast: predicting them saves the
        query that waited for a move below the spacing."""
        m = len(self.points)
        if not self.cache_neighbours:
            return self._query(x, 1, max_distance)[1][:, 0], None
        if state is None or len(state.reference) != len(x):
            n, K = len(x), self._k_candidates
            state = NearestState(x.copy(), np.full((n, K), m), np.full(n, -np.inf), x.copy(), np.full(n, m),
                                 np.full(n, -1.0), x[::SAMPLE_EVERY].copy())
            idx = self._requery(x, None, state, max_distance, 1)
            return idx, state
        sample = x[::SAMPLE_EVERY]
        step = sample - state.sample
        step2 = _median(_row_dot(step, overwrite=True))
        predicted2 = step2 * min(1.0, step2 / state.step2) if state.step2 > 0 else step2
        state.sample[...], state.step2 = sample, step2
        k = self._k_candidates if predicted2 < self._spacing**2 else 1
        if not state.certified:  # no row has a certificate: all are queried again
            return self._requery(x, None, state, max_distance, k), state
        moved = x - state.reference
        delta2 = _row_dot(moved, overwrite=True)
        idx = state.nearest.copy()
        keep = delta2 < state.margin2  # these kept their nearest point (or still have none within the bound)
        if max_distance > state.none_bound:
            keep &= state.nearest < m
        check = np.flatnonzero(~keep)
        if not check.size:
            return idx, state
        usable = np.isfinite(np.take(state.clear, check))  # rows queried with K candidates
        cert, rest = check[usable], check[~usable]
        if cert.size:  # np.take rather than fancy indexing: ~3x faster on these row selections
            xc = np.take(x, cert, axis=0)
            best, nearest2, second2 = self._nearest_candidate(xc, np.take(state.candidates, cert, axis=0))
            nearest = np.sqrt(nearest2)
            away = np.take(state.origin, cert, axis=0)
            away -= xc
            certain = np.take(state.clear, cert) - np.sqrt(_row_dot(away, overwrite=True))
            is_candidate = nearest <= certain
            none_within = ~is_candidate & (nearest > max_distance) & (certain > max_distance)
            idx[cert] = np.where(is_candidate, best, m)
            rest = np.concatenate([rest, cert[~(is_candidate | none_within)]])
            # where the certificate passed, the nearest point and the margin to the next nearest (a candidate,
            # or any other point, at least `certain` away) are known: the row's reference moves there
            passed = np.flatnonzero(is_candidate & np.isfinite(nearest))
            if passed.size:
                rows, near = np.take(cert, passed), np.take(nearest, passed)
                next_nearest = np.minimum(np.sqrt(np.take(second2, passed)), np.take(certain, passed))
                state.reference[rows] = np.take(xc, passed, axis=0)
                state.nearest[rows] = np.take(best, passed)
                state.margin2[rows] = (0.5 * (next_nearest - near)) ** 2
            # no target point within max_distance: every one lies at least `certain` away (< nearest here), so
            # none does from the positions closer than certain - max_distance (for bounds up to max_distance)
            empty = np.flatnonzero(none_within)
            if empty.size:
                rows = np.take(cert, empty)
                gap = np.take(certain, empty) - max_distance
                state.reference[rows] = np.take(xc, empty, axis=0)
                state.nearest[rows] = m
                state.margin2[rows] = gap * gap
                state.none_bound = min(state.none_bound, max_distance)
        if rest.size:  # k = 1 for moves above the target's spacing: no certificate would hold at the next call
            idx[rest] = self._requery(x, rest, state, max_distance, k)
        return idx, state

    def _nearest_candidate(self, x: np.ndarray, cand: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For each x_i the nearest of its candidates ``cand`` (r, K) (the first of equals, as argmin), its
        squared distance and the squared distance of the next nearest candidate (inf if none), a candidate
        column at a time: (r, 3) gathers and running minima (measured ~2x faster than one (r, K, 3) gather
        and an argmin along the short axis)."""
        best = cand[:, 0].copy()
        diff = np.take(self._padded, best, axis=0)
        diff -= x
        d2 = _row_dot(diff, overwrite=True)
        second = np.full(len(best), np.inf)
        for c in range(1, cand.shape[1]):
            j = cand[:, c]
            np.take(self._padded, j, axis=0, out=diff)
            diff -= x
            dc = _row_dot(diff, overwrite=True)
            np.minimum(second, np.maximum(d2, dc), out=second)
            closer = dc < d2
            np.copyto(d2, dc, where=closer)
            np.copyto(best, j, where=closer)
        return best, d2, second

    def _requery(self, x: np.ndarray, rows: np.ndarray | None, state: NearestState, max_distance: float,
                 k: int) -> np.ndarray:
        """KD-tree query of x[rows] (``rows`` None: all): with k > 1 for k candidates within twice
        ``max_distance`` (a certificate for later calls), with k = 1 for the nearest point within
        ``max_distance`` (no certificate: the rows are queried again next time). Updates the state's rows
        in place and returns their nearest indices."""
        if rows is None:
            rows, xr = slice(None), x
        else:
            xr = np.take(x, rows, axis=0)
        if k > 1:
            bound = 2 * max_distance
            d, j = self._query(xr, k, bound)
            clear = np.where(np.isfinite(d[:, -1]), d[:, -1], bound)
            second = np.where(np.isfinite(d[:, 1]), d[:, 1], clear)
            found = np.isfinite(d[:, 0])
            margin2 = np.where(found, (0.5 * (second - d[:, 0])) ** 2, -1.0)
        else:
            d, j = self._query(xr, 1, max_distance)
            clear, margin2 = -np.inf, -1.0
        state.origin[rows] = state.reference[rows] = xr
        state.nearest[rows] = j[:, 0]
        state.candidates[rows, :k] = j
        if k < state.candidates.shape[1]:
            state.candidates[rows, k:] = len(self.points)
        state.clear[rows], state.margin2[rows] = clear, margin2
        state.certified |= k > 1
        return j[:, 0]

    @property
    def _k_candidates(self) -> int:
        return min(NEAREST_CANDIDATES, len(self.points))

    def _query(self, x: np.ndarray, k: int, bound: float) -> tuple[np.ndarray, np.ndarray]:
        """KD-tree query (pykdtree): distances and indices (n, k) of the k nearest target points within
        ``bound`` (inf and m beyond it). The tree compares squared distances with the squared bound, so it
        is asked for a bound a few ulps larger and the callers' own comparisons decide at the bound.

        Queries of fewer than :data:`PARALLEL_QUERY` points run in the calling thread: on 2 cores, when the
        other core is busy, waking OpenMP's second thread costs far more than it saves (load 6, min of 15:
        50 points 0.08 ms on one thread, 4.9 ms on two; 500 points 0.37 vs 1.5 ms), and when it is free it
        saves little (50 points 0.058 vs 0.053 ms; 500 points 0.35 vs 0.29 ms); larger queries gain more
        on a free core than they lose on a busy one (3861 points against 4014: 3.3 ms on one thread, 2.0
        free or 4.1 busy on two). The thread count is set for this call only and put back (an OpenMP
        setting of the calling thread)."""
        bound = bound * BOUND_SLACK
        if _OPENMP is None or len(x) >= PARALLEL_QUERY:
            d, j = self._kdtree.query(x, k=k, distance_upper_bound=bound)
        else:
            threads = _OPENMP.omp_get_max_threads()
            _OPENMP.omp_set_num_threads(1)
            try:
                d, j = self._kdtree.query(x, k=k, distance_upper_bound=bound)
            finally:
                _OPENMP.omp_set_num_threads(threads)
        j = j.astype(np.intp)  # uint32 from the tree
        return (d[:, None], j[:, None]) if k == 1 else (d, j)

    def correspondences(self, x, max_distance=np.inf, need="normals", state=None, frame=IDENTITY):
        _check_need(need)
        n = len(x)
        xw = frame.to_world(x)
        j, new_state = self._nearest_index(xw, state, max_distance * frame.scale)
        # x_i − y_i in the frame (inf where there is no y_i); np.take: ~3x faster than fancy indexing here
        f = np.subtract(xw, np.take(self._padded, j, axis=0), out=None if xw is x else xw)
        if frame.scale != 1.0:
            f /= frame.scale
        if np.isfinite(max_distance) and not (inside := _row_dot(f) <= max_distance**2).all():
            keep = np.flatnonzero(inside)
            j, xs, f = np.take(j, keep), np.take(x, keep, axis=0), np.take(f, keep, axis=0)
        else:
            keep, xs = np.arange(n), x
        normal = distance = kappa = dirs = None
        if need != "points":
            normal = np.take(self.normals, j, axis=0)
            distance = _row_dot(f, normal)
        if need == "curvatures":
            K, D = self.curvature_data()
            kappa, dirs = np.take(K, j, axis=0) * frame.scale, np.take(D, j, axis=0)
        corr = Correspondences(keep, xs, xs - f, normal, distance, kappa, dirs, n, new_state, j)
        corr.__dict__["residual"] = f  # the cached property's value (x − y), computed already
        return corr

    def nearest_distance(self, x, frame=IDENTITY):
        return self._query(frame.to_world(x), 1, np.inf)[0][:, 0] / frame.scale

    def normals_at(self, corr, frame=IDENTITY):
        if corr.normal is not None:
            return corr.normal
        return None if self._normals is None else np.take(self._normals, corr.target_index, axis=0)


def as_target(target: object) -> Target:
    """Accept a :class:`Target`, a :class:`~course.registration.surfaces.Surface` or an (m, 3) array of points."""
    if isinstance(target, Target):
        return target
    if isinstance(target, Surface):
        return SurfaceTarget(target)
    if isinstance(target, tuple):
        raise ValueError("target must be a Surface, a PointCloudTarget or an (m, 3) array; for a mesh "
                         "(vertices, faces) use scans.mesh_sample_target(vertices, faces, n, rng)")
    return PointCloudTarget(target)


def find_correspondences(target: object, x: np.ndarray, max_distance: float = np.inf, need: str = "normals",
                         state: NearestState | None = None) -> Correspondences:
    """Closest points of the points x (n, 3) on ``target`` (anything :func:`as_target` accepts) within
    ``max_distance``: :meth:`Target.correspondences` in world coordinates."""
    return as_target(target).correspondences(as_points(x, "x"), max_distance, need, state)
