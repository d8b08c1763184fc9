"""Normals and principal curvatures estimated from samples, where no closed form exists (the bunny).

Lecture §2.1/§2.4 need n_i, κ_ij and n_ij at the foot points. Point clouds: local PCA on the k
nearest neighbours (cKDTree) gives the normal; a least-squares quadric
w = a u² + b uv + c v² + d u + e v + f in the local frame (u, v along the tangent plane, w along the
normal) gives the curvatures through the fundamental forms of that height field at (0, 0).
Meshes: area-weighted vertex normals from the faces, curvatures by the same local quadric fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._lazy import deferred
from ._validation import as_count, as_points, as_vector
from .surfaces import height_field_geometry, tangent_basis

cKDTree = deferred("scipy.spatial", "cKDTree")  # from scipy.spatial import cKDTree, on first use

__all__ = [
    "CurvatureEstimate",
    "estimate_normals",
    "estimate_curvatures",
    "mesh_vertex_normals",
    "mesh_curvatures",
]


@dataclass(frozen=True)
class CurvatureEstimate:
    """``normals`` (n, 3) of the fitted quadric (oriented like the input normals), ``curvatures`` κ
    (n, 2) ascending, ``directions`` (n, 2, 3), signed with respect to ``normals`` (conventions of
    :mod:`course.registration.surfaces`)."""

    normals: np.ndarray
    curvatures: np.ndarray
    directions: np.ndarray


def _check_k(k: int, n: int, minimum: int) -> int:
    k = as_count(k, "k", minimum)
    if n < k:
        raise ValueError(f"need at least k = {k} points for the neighbourhoods, got {n}")
    return int(k)


def estimate_normals(
    points: np.ndarray,
    k: int = 16,
    viewpoint: np.ndarray | None = None,
    tree: cKDTree | None = None,
) -> np.ndarray:
    """Unit normals by local PCA: the eigenvector of the smallest eigenvalue of the covariance of the
    k nearest neighbours. Oriented towards ``viewpoint`` if given (depth scans: the camera centre),
    else away from the centroid of the cloud."""
    x = as_points(points, "points", min_points=3)
    k = _check_k(k, len(x), 3)
    tree = cKDTree(x) if tree is None else tree
    _, idx = tree.query(x, k=k, workers=-1)
    nb = x[idx]
    nb = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    _, vec = np.linalg.eigh(cov)
    n = vec[:, :, 0]
    ref = (as_vector(viewpoint, 3, "viewpoint") - x) if viewpoint is not None else (x - x.mean(axis=0))
    n *= np.where(np.sum(n * ref, axis=1) < 0, -1.0, 1.0)[:, None]
    return n


def estimate_curvatures(
    points: np.ndarray,
    normals: np.ndarray | None = None,
    k: int = 20,
    tree: cKDTree | None = None,
) -> CurvatureEstimate:
    """Principal curvatures and directions by a local least-squares quadric on k nearest neighbours.

    In the frame (t1, t2, n) at p_i, neighbour offsets (u, v, w) are fitted by
    w = a u² + b uv + c v² + d u + e v + f; the height field's derivatives at 0 (h_u = d, h_v = e,
    h_uu = 2a, h_uv = b, h_vv = 2c) give n, κ, directions (:func:`surfaces.height_field_geometry`).
    Coordinates are scaled by the neighbourhood radius for conditioning. Signs follow ``normals``
    (estimated by PCA when not given).
    """
    x = as_points(points, "points", min_points=6)
    k = _check_k(k, len(x), 6)
    tree = cKDTree(x) if tree is None else tree
    if normals is None:
        normals = estimate_normals(x, k=min(k, 16), tree=tree)
    nrm = as_points(normals, "normals")
    if nrm.shape != x.shape:
        raise ValueError(f"normals must have shape {x.shape}, got {nrm.shape}")
    length = np.linalg.norm(nrm, axis=1, keepdims=True)
    if not np.all(length > 0):
        raise ValueError(f"normals: {int(np.sum(~(length > 0)))} rows have zero length; unit normals are needed")
    nrm = nrm / length
    _, idx = tree.query(x, k=k, workers=-1)
    off = x[idx] - x[:, None, :]  # (n, k, 3)
    t1, t2 = tangent_basis(nrm)
    u = np.einsum("nkj,nj->nk", off, t1)
    v = np.einsum("nkj,nj->nk", off, t2)
    w = np.einsum("nkj,nj->nk", off, nrm)
    r = np.sqrt(np.max(u**2 + v**2, axis=1))[:, None]
    r = np.where(r > 0, r, 1.0)
    U, V, Wd = u / r, v / r, w / r
    A = np.stack([U * U, U * V, V * V, U, V, np.ones_like(U)], axis=2)  # (n, k, 6)
    AtA = np.einsum("nki,nkj->nij", A, A) + 1e-12 * np.eye(6)
    Atb = np.einsum("nki,nk->ni", A, Wd)
    coef = np.linalg.solve(AtA, Atb[..., None])[..., 0]
    a, b, c, d, e = (coef[:, i] for i in range(5))
    # derivatives in unscaled coordinates: h_u = d, h_uu = 2a / r, ...
    rr = r[:, 0]
    n_loc, kappa, dirs_loc = height_field_geometry(d, e, 2 * a / rr, b / rr, 2 * c / rr)
    frame = np.stack([t1, t2, nrm], axis=1)  # rows: world coordinates of local axes
    n_world = np.einsum("ni,nij->nj", n_loc, frame)
    dirs = np.einsum("nai,nij->naj", dirs_loc, frame)
    return CurvatureEstimate(n_world, kappa, dirs)


def mesh_vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals: Σ over incident faces of (v1 − v0) × (v2 − v0), normalised.

    Orientation follows the face winding (counter-clockwise seen from outside → outward)."""
    V = as_points(vertices, "vertices", min_points=3)
    F = np.asarray(faces)
    if F.ndim != 2 or F.shape[1] != 3 or not np.issubdtype(F.dtype, np.integer):
        raise ValueError(f"faces must be an integer array of shape (m, 3), got {F.dtype} {F.shape}")
    if F.size and (F.min() < 0 or F.max() >= len(V)):
        raise ValueError(f"faces index vertices 0..{len(V) - 1}, got indices {F.min()}..{F.max()}")
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n = np.zeros_like(V)
    for j in range(3):
        np.add.at(n, F[:, j], fn)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.where(length > 0, n / np.where(length > 0, length, 1.0), [0.0, 0.0, 1.0])


def mesh_curvatures(vertices: np.ndarray, faces: np.ndarray, k: int = 20) -> CurvatureEstimate:
    """Curvatures at mesh vertices: local quadric fit (:func:`estimate_curvatures`) in the frame of
    the vertex normals (:func:`mesh_vertex_normals`)."""
    return estimate_curvatures(vertices, mesh_vertex_normals(vertices, faces), k=k)
