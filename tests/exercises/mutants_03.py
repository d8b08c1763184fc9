"""Exercise 03: other correct answers, and plausible mistakes each check must reject.

The build questions have correct alternatives that differ in structure from the solution. Q1: Horn's
quaternions. Q2 (``icp_tests``, the ICP loop): one moves the points in place and keeps the pose as (R, t),
with Horn's quaternions and a KD-tree built once; one recomputes the whole pose at every iteration as the
closed form of the *original* points onto the current closest points (the closed form is equivariant, so
that is the same iterate), with brute-force nearest points and the reflection fixed through the sign of
det S. The loop mutants are those of issue 8 and the brief: correspondences not recomputed, composition in
the wrong order, a non-rigid (least-squares affine) update, no reflection fix, centroids not subtracted, and
two stopping tests on the wrong quantity."""

# Horn (1987): R from the top eigenvector of the symmetric 4x4 matrix N built from S (indented to fit)
_HORN = """\
Sxx, Sxy, Sxz = S[0]; Syx, Syy, Syz = S[1]; Szx, Szy, Szz = S[2]
N = np.array([
    [Sxx + Syy + Szz, Syz - Szy, Szx - Sxz, Sxy - Syx],
    [Syz - Szy, Sxx - Syy - Szz, Sxy + Syx, Szx + Sxz],
    [Szx - Sxz, Sxy + Syx, -Sxx + Syy - Szz, Syz + Szy],
    [Sxy - Syx, Szx + Sxz, Syz + Szy, -Sxx - Syy + Szz]])
q0, qx, qy, qz = np.linalg.eigh(N)[1][:, -1]
R = np.array([
    [q0*q0 + qx*qx - qy*qy - qz*qz, 2*(qx*qy - q0*qz), 2*(qx*qz + q0*qy)],
    [2*(qy*qx + q0*qz), q0*q0 - qx*qx + qy*qy - qz*qz, 2*(qy*qz - q0*qx)],
    [2*(qz*qx - q0*qy), 2*(qz*qy + q0*qx), q0*q0 - qx*qx - qy*qy + qz*qz]])
"""


def _horn(indent: str) -> str:
    return "".join(indent + line for line in _HORN.splitlines(keepends=True))


_MOVED_POINTS_HORN = '''
def icp(source, target, max_iterations=100, tolerance=1e-9):
    x = np.array(source, dtype=float)
    if isinstance(target, np.ndarray):
        tree = cKDTree(target)
        closest = lambda z: target[tree.query(z)[1]]
    else:
        closest = lambda z: target.closest_point(z).point
    R_total, t_total = np.eye(3), np.zeros(3)
    poses = [np.eye(4)]
    for _ in range(max_iterations):
        y = closest(x)
        cx, cy = x.mean(axis=0), y.mean(axis=0)
        S = (x - cx).T @ (y - cy)
{horn}        t = cy - R @ cx
        moved = x @ R.T + t
        R_total, t_total = R @ R_total, R @ t_total + t
        poses.append(make_transform(R_total, t_total))
        small = np.sqrt(np.mean(np.sum((moved - x) ** 2, axis=1))) <= tolerance
        x = moved
        if small:
            break
    return {"poses": np.stack(poses)}
'''.replace("{horn}", _horn(" " * 8))

_WHOLE_POSE_BRUTE_FORCE = '''
def icp(source, target, max_iterations=100, tolerance=1e-9):
    p = np.asarray(source, dtype=float)
    pbar = p.mean(axis=0)

    def closest(z):
        if isinstance(target, np.ndarray):
            return target[np.argmin(((z[:, None, :] - target[None, :, :]) ** 2).sum(axis=2), axis=1)]
        return target.closest_point(z).point

    T = np.eye(4)
    poses = [T]
    for _ in range(max_iterations):
        current = transform_points(T, p)
        y = closest(current)
        ybar = y.mean(axis=0)
        U, _, Vt = np.linalg.svd((p - pbar).T @ (y - ybar))     # the whole pose from the original points
        S = np.eye(3)
        if np.linalg.det(U) * np.linalg.det(Vt) < 0:
            S[2, 2] = -1.0
        R = Vt.T @ S @ U.T
        T = make_transform(R, ybar - R @ pbar)
        poses.append(T)
        if np.sqrt(np.mean(np.sum((transform_points(T, p) - current) ** 2, axis=1))) <= tolerance:
            break
    return {"poses": np.array(poses)}
'''

# the solution's loop (the loop mutants below change one line of it)
SOLUTION_LOOP = '''
def icp(source, target, max_iterations=100, tolerance=1e-9):
    p = np.asarray(source, dtype=float)
    if isinstance(target, np.ndarray):
        tree = cKDTree(target)
        closest = lambda x: target[tree.query(x)[1]]
    else:
        closest = lambda x: target.closest_point(x).point
    T, poses = np.eye(4), [np.eye(4)]
    y = None
    for _ in range(max_iterations):
        x = transform_points(T, p)
        y = closest(x)
        xbar, ybar = x.mean(axis=0), y.mean(axis=0)
        U, _, Vt = np.linalg.svd((x - xbar).T @ (y - ybar))
        fix = 1.0 if np.linalg.det(Vt.T @ U.T) > 0 else -1.0
        R = Vt.T @ np.diag([1.0, 1.0, fix]) @ U.T
        step = make_transform(R, ybar - R @ xbar)
        T = step @ T
        poses.append(T)
        if np.sqrt(np.mean(np.sum((transform_points(step, x) - x) ** 2, axis=1))) <= tolerance:
            break
    return {"poses": np.array(poses)}
'''


def _loop(old: str, new: str) -> dict[str, str]:
    assert old in SOLUTION_LOOP, old
    return {"icp_answer": SOLUTION_LOOP.replace(old, new)}


CORRECT = {
    "Horn's quaternions, points moved in place, the tube's rate in another form, eigvals of M^-1 H": {
        "rigid_answer": '''
def best_rigid_motion(x, y):
    cx, cy = x.mean(axis=0), y.mean(axis=0)
    S = (x - cx).T @ (y - cy)
{horn}    return R, cy - R @ cx
'''.replace("{horn}", _horn(" " * 4)),
        "icp_answer": _MOVED_POINTS_HORN,
        "tube_answer": '''
def tube_rate(radius, length):
    return (length ** 2 + 12 * radius ** 2) / (2 * length ** 2 + 12 * radius ** 2)
''',
        "predict_answer": '''
def _rates(x, normals, drop_sliding):
    H, M = np.zeros((6, 6)), np.zeros((6, 6))
    for p, n in zip(x, normals):
        h = np.r_[n, np.cross(p, n)]
        A = np.hstack([np.eye(3), -np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])])
        H += np.outer(h, h)
        M += A.T @ A
    lam = np.sort(np.linalg.eigvals(np.linalg.solve(M, H)).real)
    return 1 - (lam[2] if drop_sliding else lam[0])

predicted_rate_ellipsoid = float(_rates(ellipsoid_problem.points, E_see.closest_point(ellipsoid_problem.points).normal, False))
predicted_rate_tube = float(_rates(tube_problem.points, tube.closest_point(tube_problem.points).normal, True))
''',
    },
    "the whole pose from the original points, brute-force nearest points": {
        "icp_answer": _WHOLE_POSE_BRUTE_FORCE,
    },
}

WRONG = {
    "centroid forgotten": ("rigid_tests", {"rigid_answer": '''
def best_rigid_motion(x, y):
    U, _, Vt = np.linalg.svd(x.T @ y)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, y.mean(axis=0) - R @ x.mean(axis=0)
'''}),
    "no reflection fix": ("rigid_tests", {"rigid_answer": '''
def best_rigid_motion(x, y):
    cx, cy = x.mean(axis=0), y.mean(axis=0)
    U, _, Vt = np.linalg.svd((x - cx).T @ (y - cy))
    R = Vt.T @ U.T
    return R, cy - R @ cx
'''}),
    "rotation transposed": ("rigid_tests", {"rigid_answer": '''
def best_rigid_motion(x, y):
    cx, cy = x.mean(axis=0), y.mean(axis=0)
    U, _, Vt = np.linalg.svd((x - cx).T @ (y - cy))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = U @ D @ Vt
    return R, cy - R @ cx
'''}),
    "translation between the centroids, unrotated": ("rigid_tests", {"rigid_answer": '''
def best_rigid_motion(x, y):
    cx, cy = x.mean(axis=0), y.mean(axis=0)
    U, _, Vt = np.linalg.svd((x - cx).T @ (y - cy))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, cy - cx
'''}),
    "ICP: correspondences of the initial pose reused": ("icp_tests", _loop(
        "        y = closest(x)\n", "        y = closest(x) if y is None else y\n")),
    "ICP: composition in the wrong order": ("icp_tests", _loop("T = step @ T", "T = T @ step")),
    "ICP: a least-squares affine update": ("icp_tests", _loop(
        "        step = make_transform(R, ybar - R @ xbar)\n",
        "        step = np.eye(4); step[:3, :] = np.linalg.lstsq(np.hstack([x, np.ones((len(x), 1))]), y, rcond=None)[0].T\n")),
    "ICP: no reflection fix": ("icp_tests", _loop(
        "fix = 1.0 if np.linalg.det(Vt.T @ U.T) > 0 else -1.0", "fix = 1.0")),
    "ICP: centroids not subtracted": ("icp_tests", _loop(
        "np.linalg.svd((x - xbar).T @ (y - ybar))", "np.linalg.svd(x.T @ y)")),
    "ICP: stops on the decrease of F": ("icp_tests", _loop(
        "if np.sqrt(np.mean(np.sum((transform_points(step, x) - x) ** 2, axis=1))) <= tolerance:",
        "if np.sum((x - y) ** 2) - np.sum((transform_points(step, x) - closest(transform_points(step, x))) ** 2) <= tolerance:")),
    "ICP: stops on the RMS distance to the closest points": ("icp_tests", _loop(
        "if np.sqrt(np.mean(np.sum((transform_points(step, x) - x) ** 2, axis=1))) <= tolerance:",
        "if np.sqrt(np.mean(np.sum((x - y) ** 2, axis=1))) <= tolerance:")),
    "tube: E[z^2] = L^2/4": ("tube_tests", {"tube_answer": '''
def tube_rate(radius, length):
    return 1.0 - (length ** 2 / 8) / (length ** 2 / 4 + radius ** 2 / 2)
'''}),
    "tube: the rotation's M without the r^2 term": ("tube_tests", {"tube_answer": '''
def tube_rate(radius, length):
    return 1.0 - 0.5
'''}),
    "tube: lambda instead of 1 - lambda": ("tube_tests", {"tube_answer": '''
def tube_rate(radius, length):
    return length ** 2 / (2 * length ** 2 + 12 * radius ** 2)
'''}),
    "predict: the tube's sliding motions counted (rate 1)": ("predict_tests", {"predict_answer": '''
from scipy.linalg import eigh
def _lam(x, normals):
    h = np.hstack([normals, np.cross(x, normals)])
    s = x.sum(0)
    S = np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]])
    M = np.block([[len(x) * np.eye(3), -S], [S, np.sum(x * x) * np.eye(3) - x.T @ x]])
    return eigh(h.T @ h, M, eigvals_only=True)
predicted_rate_ellipsoid = float(1 - _lam(ellipsoid_problem.points, E_see.closest_point(ellipsoid_problem.points).normal)[0])
predicted_rate_tube = float(1 - _lam(tube_problem.points, tube.closest_point(tube_problem.points).normal)[0])
'''}),
    "predict: the continuum rates, not the samples'": ("predict_tests", {"predict_answer": '''
from scipy.linalg import eigh
_x = ellipsoid_problem.points
_n = E_see.closest_point(_x).normal
_h = np.hstack([_n, np.cross(_x, _n)])
_s = _x.sum(0)
_S = np.array([[0, -_s[2], _s[1]], [_s[2], 0, -_s[0]], [-_s[1], _s[0], 0]])
_M = np.block([[len(_x) * np.eye(3), -_S], [_S, np.sum(_x * _x) * np.eye(3) - _x.T @ _x]])
predicted_rate_ellipsoid = float(1 - eigh(_h.T @ _h, _M, eigvals_only=True)[0])
predicted_rate_tube = 1.0 - 1.0 / (2.0 + 12 * 0.25)
'''}),
}
