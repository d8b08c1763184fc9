"""Depth scans (Lecture §2 and §2.4 figure): the Stanford bunny, and simulated range images.

A simulated scan casts one ray per pixel of a pinhole or orthographic camera and keeps the first hit,
so only the visible surface is seen. Meshes are ray-cast in a vectorised way: every triangle is
paired with the pixels of its screen bounding box, the pairs are tested with the Möller–Trumbore
ray/triangle intersection, and a z-buffer keeps the nearest hit per pixel. Analytic surfaces use
their exact ray intersection. Optional Gaussian noise is added along the ray.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from .._lazy import deferred
from ._validation import as_count, as_points, as_real, as_vector
from .estimation import estimate_curvatures, mesh_vertex_normals
from .surfaces import Surface, orient_right_handed, tangent_basis
from .targets import PointCloudTarget

Rotation = deferred("scipy.spatial.transform", "Rotation")  # from scipy.spatial.transform import Rotation, on first use

__all__ = [
    "read_ply",
    "load_bunny",
    "Camera",
    "look_at_camera",
    "DepthScan",
    "depth_scan",
    "scan_pair",
    "sample_mesh",
    "mesh_sample_target",
]


def read_ply(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read an ASCII PLY file: returns vertices (n, 3) float and triangle faces (m, 3) int.

    Vertex properties after x, y, z are ignored; faces with more than 3 vertices are fanned."""
    text = Path(path).read_text().splitlines()
    if not text or text[0].strip() != "ply":
        raise ValueError(f"{path} is not a PLY file (first line must be 'ply')")
    n_v = n_f = 0
    props: list[str] = []
    fmt = None
    current = None
    end = None
    for i, line in enumerate(text):
        w = line.split()
        if not w:
            continue
        if w[0] == "format":
            fmt = w[1]
        elif w[0] == "element":
            current = w[1]
            if current == "vertex":
                n_v = int(w[2])
            elif current == "face":
                n_f = int(w[2])
        elif w[0] == "property" and current == "vertex":
            props.append(w[-1])
        elif w[0] == "end_header":
            end = i + 1
            break
    if fmt != "ascii":
        raise ValueError(f"only ASCII PLY files are supported, {path} has format {fmt!r}")
    if end is None or props[:3] != ["x", "y", "z"]:
        raise ValueError(f"{path}: header must end with end_header and vertices start with x y z")
    V = np.array([ln.split()[:3] for ln in text[end:end + n_v]], dtype=float)
    tris: list[list[int]] = []
    for ln in text[end + n_v:end + n_v + n_f]:
        w = [int(a) for a in ln.split()]
        idx = w[1:1 + w[0]]
        tris.extend([idx[0], idx[j], idx[j + 1]] for j in range(1, len(idx) - 1))
    F = np.array(tris, dtype=np.int64).reshape(-1, 3)
    if len(V) != n_v:
        raise ValueError(f"{path}: expected {n_v} vertices, read {len(V)}")
    return V, F


def load_bunny() -> tuple[np.ndarray, np.ndarray]:
    """The Stanford bunny shipped with the package (data/bunny/bun_zipper_res2.ply, see its README):
    vertices (8171, 3) in metres and faces (16301, 3)."""
    ref = resources.files("course") / "data" / "bunny" / "bun_zipper_res2.ply"
    with resources.as_file(ref) as path:
        return read_ply(path)


@dataclass(frozen=True)
class Camera:
    """A camera at ``position`` with rotation ``rotation`` (rows: right, down, forward axes in world
    coordinates), image ``width`` x ``height`` pixels. ``kind="pinhole"`` with focal length ``focal``
    (pixels), or ``kind="orthographic"`` with ``pixel_size`` (world units per pixel)."""

    position: np.ndarray
    rotation: np.ndarray
    width: int = 200
    height: int = 200
    kind: str = "pinhole"
    focal: float = 200.0
    pixel_size: float = 1e-3

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Ray origins and unit directions (height*width, 3), row-major pixel order, through pixel centres."""
        j, i = np.meshgrid(np.arange(self.width) + 0.5, np.arange(self.height) + 0.5)
        X = (j.ravel() - self.width / 2)
        Y = (i.ravel() - self.height / 2)
        right, down, fwd = self.rotation
        if self.kind == "pinhole":
            d = fwd + (X / self.focal)[:, None] * right + (Y / self.focal)[:, None] * down
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            return np.broadcast_to(self.position, d.shape).copy(), d
        if self.kind == "orthographic":
            o = self.position + (X * self.pixel_size)[:, None] * right + (Y * self.pixel_size)[:, None] * down
            return o, np.broadcast_to(fwd, o.shape).copy()
        raise ValueError(f"camera kind must be 'pinhole' or 'orthographic', got {self.kind!r}")

    def project(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Continuous pixel coordinates (column, row) and depth along the forward axis of points x."""
        c = (x - self.position) @ self.rotation.T
        if self.kind == "pinhole":
            with np.errstate(divide="ignore", invalid="ignore"):
                return self.focal * c[:, 0] / c[:, 2] + self.width / 2, self.focal * c[:, 1] / c[:, 2] + self.height / 2, c[:, 2]
        return c[:, 0] / self.pixel_size + self.width / 2, c[:, 1] / self.pixel_size + self.height / 2, c[:, 2]


def look_at_camera(
    position: np.ndarray,
    target: np.ndarray,
    up: np.ndarray = (0.0, 1.0, 0.0),
    width: int = 200,
    height: int = 200,
    fov_deg: float = 30.0,
    kind: str = "pinhole",
    extent: float | None = None,
) -> Camera:
    """Camera at ``position`` looking at ``target``; pinhole with horizontal field of view
    ``fov_deg``, or orthographic covering ``extent`` world units horizontally."""
    position, target, up = (as_vector(a, 3, name) for a, name in ((position, "position"), (target, "target"), (up, "up")))
    width, height = as_count(width, "width", 1), as_count(height, "height", 1)
    fov_deg = as_real(fov_deg, "fov_deg", positive=True, below=180.0)
    fwd = target - position
    if np.linalg.norm(fwd) == 0:
        raise ValueError("camera position and target coincide")
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, up)
    if np.linalg.norm(right) < 1e-9:
        raise ValueError("the up vector is parallel to the viewing direction")
    right /= np.linalg.norm(right)
    down = np.cross(fwd, right)
    R = np.stack([right, down, fwd])
    focal = (width / 2) / np.tan(np.radians(fov_deg) / 2)
    if kind == "orthographic":
        ext = extent if extent is not None else 2 * np.linalg.norm(target - position) * np.tan(np.radians(fov_deg) / 2)
        return Camera(position, R, width, height, kind, focal, ext / width)
    return Camera(position, R, width, height, kind, focal)


@dataclass(frozen=True)
class DepthScan:
    """A simulated range image: ``points`` (n, 3) and unit ``normals`` (n, 3) (outward surface normals)
    of the visible pixels, their ``pixels`` (n, 2) as (row, column), ``depth`` the ray parameter,
    and the ``camera``."""

    points: np.ndarray
    normals: np.ndarray
    pixels: np.ndarray
    depth: np.ndarray
    camera: Camera


def _raycast_mesh(V: np.ndarray, F: np.ndarray, cam: Camera):
    u, v, z = cam.project(V)
    tri_ok = np.all(z[F] > 1e-9, axis=1)
    Ft = F[tri_ok]
    tu, tv = u[Ft], v[Ft]
    c0 = np.clip(np.ceil(tu.min(axis=1) - 0.5), 0, cam.width).astype(np.int64)
    c1 = np.clip(np.floor(tu.max(axis=1) - 0.5), -1, cam.width - 1).astype(np.int64)
    r0 = np.clip(np.ceil(tv.min(axis=1) - 0.5), 0, cam.height).astype(np.int64)
    r1 = np.clip(np.floor(tv.max(axis=1) - 0.5), -1, cam.height - 1).astype(np.int64)
    nc, nr = np.maximum(c1 - c0 + 1, 0), np.maximum(r1 - r0 + 1, 0)
    counts = nc * nr
    tri = np.repeat(np.arange(len(Ft)), counts)
    start = np.repeat(np.cumsum(counts) - counts, counts)
    local = np.arange(len(tri)) - start
    ncol = nc[tri]
    col = c0[tri] + local % ncol
    row = r0[tri] + local // ncol
    pix = row * cam.width + col
    origins, dirs = cam.rays()
    o, d = origins[pix], dirs[pix]
    A, B, C = V[Ft[tri, 0]], V[Ft[tri, 1]], V[Ft[tri, 2]]
    e1, e2 = B - A, C - A
    pvec = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, pvec)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = o - A
        bu = np.einsum("ij,ij->i", s, pvec) * inv
        q = np.cross(s, e1)
        bv = np.einsum("ij,ij->i", d, q) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
    hit = (np.abs(det) > 1e-18) & (bu >= 0) & (bv >= 0) & (bu + bv <= 1) & (t > 0)
    pix, t, bu, bv, tri = pix[hit], t[hit], bu[hit], bv[hit], tri[hit]
    order = np.lexsort((t, pix))
    pix, t, bu, bv, tri = pix[order], t[order], bu[order], bv[order], tri[order]
    first = np.concatenate([[True], pix[1:] != pix[:-1]]) if len(pix) else np.zeros(0, bool)
    return pix[first], t[first], bu[first], bv[first], Ft[tri[first]], origins, dirs


def depth_scan(
    shape: Surface | tuple[np.ndarray, np.ndarray],
    camera: Camera,
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
    vertex_normals: np.ndarray | None = None,
) -> DepthScan:
    """Simulated depth scan of a mesh ``(vertices, faces)`` or an analytic :class:`Surface` seen by
    ``camera``: the first hit along each pixel ray, plus N(0, noise²) along the ray (``rng`` required
    when noise > 0). Mesh normals interpolate the vertex normals (:func:`mesh_vertex_normals`)
    with the barycentric coordinates of the hit; surface normals are exact at the noise-free hit."""
    noise = as_real(noise, "noise", nonnegative=True)
    if noise > 0 and rng is None:
        raise ValueError("noise > 0 needs an explicit numpy Generator rng")
    if isinstance(shape, Surface):
        origins, dirs = camera.rays()
        tau = shape.intersect_ray(origins, dirs)
        pix = np.flatnonzero(np.isfinite(tau))
        t = tau[pix]
        nrm = shape.closest_point(origins[pix] + t[:, None] * dirs[pix]).normal
    else:
        V, F = shape
        V = as_points(V, "vertices", min_points=3)
        F = np.asarray(F)
        if F.ndim != 2 or F.shape[1] != 3:
            raise ValueError(f"faces must have shape (m, 3), got {F.shape}")
        vn = mesh_vertex_normals(V, F) if vertex_normals is None else vertex_normals
        pix, t, bu, bv, tris, origins, dirs = _raycast_mesh(V, F, camera)
        nrm = (1 - bu - bv)[:, None] * vn[tris[:, 0]] + bu[:, None] * vn[tris[:, 1]] + bv[:, None] * vn[tris[:, 2]]
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    if noise > 0:
        t = t + noise * rng.normal(size=len(t))
    pts = origins[pix] + t[:, None] * dirs[pix]
    pixels = np.stack([pix // camera.width, pix % camera.width], axis=1)
    return DepthScan(pts, nrm, pixels, t, camera)


def scan_pair(
    shape: Surface | tuple[np.ndarray, np.ndarray],
    angle_deg: float = 40.0,
    axis: np.ndarray = (0.0, 1.0, 0.0),
    center: np.ndarray | None = None,
    direction: np.ndarray = (0.0, 0.0, 1.0),
    distance: float | None = None,
    resolution: int = 200,
    fov_deg: float = 30.0,
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
) -> tuple[DepthScan, DepthScan]:
    """Two depth scans with partial overlap: cameras at ``center + distance · R(±angle/2) direction``
    (rotations about ``axis``), both looking at ``center`` (default the centre of the bounding box)."""
    if isinstance(shape, Surface):
        if center is None or distance is None:
            raise ValueError("for an analytic surface give center and distance explicitly")
    else:
        V = np.asarray(shape[0], dtype=float)
        lo, hi = V.min(axis=0), V.max(axis=0)
        center = 0.5 * (lo + hi) if center is None else center
        distance = 2.2 * np.linalg.norm(hi - lo) if distance is None else distance
    center = np.asarray(center, dtype=float)
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    direction = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    up = axis if abs(axis @ direction) < 0.99 else np.array([0.0, 0.0, 1.0])
    scans = []
    for sgn in (-1.0, 1.0):
        pos = center + distance * Rotation.from_rotvec(np.radians(sgn * angle_deg / 2) * axis).apply(direction)
        cam = look_at_camera(pos, center, up=up, width=resolution, height=resolution, fov_deg=fov_deg)
        scans.append(depth_scan(shape, cam, noise=noise, rng=rng))
    return scans[0], scans[1]


def sample_mesh(
    vertices: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator, normals: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """n area-uniform points on a triangle mesh with interpolated vertex normals (dense targets)."""
    V = as_points(vertices, "vertices", min_points=3)
    F = np.asarray(faces)
    vn = mesh_vertex_normals(V, F) if normals is None else normals
    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    tri = rng.choice(len(F), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    b0, b1, b2 = 1 - s, s * (1 - r2), s * r2
    f = F[tri]
    pts = b0[:, None] * V[f[:, 0]] + b1[:, None] * V[f[:, 1]] + b2[:, None] * V[f[:, 2]]
    nrm = b0[:, None] * vn[f[:, 0]] + b1[:, None] * vn[f[:, 1]] + b2[:, None] * vn[f[:, 2]]
    return pts, nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


def mesh_sample_target(
    vertices: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator, k: int = 20
):
    """A dense :class:`~course.registration.targets.PointCloudTarget` of n area-uniform mesh
    samples with interpolated vertex normals and curvatures: the shape tensors Σ_j κ_j e_j e_jᵀ of the
    vertices (local quadric fit, :func:`estimation.mesh_curvatures`) are interpolated barycentrically,
    projected onto the tangent plane of the interpolated normal and eigen-decomposed."""
    V = as_points(vertices, "vertices", min_points=3)
    F = np.asarray(faces)
    vn = mesh_vertex_normals(V, F)
    est = estimate_curvatures(V, vn, k=k)
    S = np.einsum("vj,vja,vjb->vab", est.curvatures, est.directions, est.directions)
    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    tri = rng.choice(len(F), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    b = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)
    f = F[tri]
    pts = np.einsum("nk,nkj->nj", b, V[f])
    nrm = np.einsum("nk,nkj->nj", b, vn[f])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    Sn = np.einsum("nk,nkab->nab", b, S[f])
    t1, t2 = tangent_basis(nrm)
    Tb = np.stack([t1, t2], axis=1)
    S2 = np.einsum("nai,nij,nbj->nab", Tb, Sn, Tb)
    kappa, q = np.linalg.eigh(0.5 * (S2 + np.swapaxes(S2, 1, 2)))
    dirs = q[:, 0, :, None] * t1[:, None, :] + q[:, 1, :, None] * t2[:, None, :]
    return PointCloudTarget(pts, nrm, kappa, orient_right_handed(dirs, nrm))
