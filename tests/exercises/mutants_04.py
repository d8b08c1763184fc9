"""Exercise 04: other correct answers, and plausible mistakes each check must reject.

The build question (Q3, ``registration_tests``) has two correct alternatives that differ in structure
from the solution: one moves the points and accumulates the pose, builds every matrix point by point
(Q2's matrix per point) and takes the exponential with ``scipy.linalg.expm`` of the 4x4 twist matrix,
solving by least squares; one works in coordinates centred at the current centroid (the steps of both
models do not depend on the origin) with the rotation from ``scipy.spatial.transform.Rotation`` and the
translation of the helical motion written out. The loop mutants are those of issue 8 (a non-rigid
update, composition in the wrong order, correspondences not recomputed, a stopping test on the wrong
quantity) plus the old "See it work" bug (the second-order motion applied to the points), the wrong
sign of the second-order-motion term and Newton with clamped curvature coefficients (SDM)."""


_POINTS_BASED = '''
def quadratic_registration(source, surface, model="gauss-newton", max_iterations=20, tolerance=1e-12):
    from scipy.linalg import expm
    x = np.array(source, dtype=float)
    T, poses = np.eye(4), [np.eye(4)]
    for _ in range(max_iterations):
        f = surface.closest_point(x)
        H, b = np.zeros((6, 6)), np.zeros(6)
        for i, (xi, ni, di) in enumerate(zip(x, f.normal, f.distance)):
            hi = np.r_[ni, np.cross(xi, ni)]
            H += np.outer(hi, hi)
            b += di * hi
            if model == "newton":
                for j in range(2):
                    rho = 1.0 / f.curvatures[i, j]
                    ti = np.r_[f.directions[i, j], np.cross(xi, f.directions[i, j])]
                    H += di / (di - rho) * np.outer(ti, ti)
                N = np.array([[0.0, -ni[2], ni[1]], [ni[2], 0.0, -ni[0]], [-ni[1], ni[0], 0.0]])
                K = np.block([[np.zeros((3, 3)), N / 2], [-N / 2, (np.outer(xi, ni) + np.outer(ni, xi)) / 2 - (xi @ ni) * np.eye(3)]])
                H += di * K
        C = np.linalg.lstsq(H, -b, rcond=None)[0]
        twist = np.zeros((4, 4))
        twist[:3, :3] = [[0.0, -C[5], C[4]], [C[5], 0.0, -C[3]], [-C[4], C[3], 0.0]]
        twist[:3, 3] = C[:3]
        dT = expm(twist)
        moved = x @ dT[:3, :3].T + dT[:3, 3]
        T = dT @ T
        poses.append(T)
        step = np.sqrt(np.mean(np.sum((moved - x) ** 2, axis=1)))
        x = moved
        if step <= tolerance:
            break
    return {"poses": np.stack(poses)}
'''

_CENTRED = '''
def quadratic_registration(source, surface, model="gauss-newton", max_iterations=20, tolerance=1e-12):
    from scipy.spatial.transform import Rotation
    p = np.asarray(source, dtype=float)
    T, poses = np.eye(4), [np.eye(4)]
    for _ in range(max_iterations):
        x = p @ T[:3, :3].T + T[:3, 3]
        o = x.mean(axis=0)
        q = x - o                                        # the twist about the centroid
        f = surface.closest_point(x)
        n, d = f.normal, f.distance
        J = np.concatenate([n, np.cross(q, n)], axis=1)
        H, b = J.T @ J, J.T @ d
        if model == "newton":
            alpha = d[:, None] / (d[:, None] - 1.0 / f.curvatures)
            for j in range(2):
                t = np.concatenate([f.directions[:, j], np.cross(q, f.directions[:, j])], axis=1)
                H += np.einsum("i,ij,ik->jk", alpha[:, j], t, t)
            K = np.zeros((6, 6))
            for qi, ni, di in zip(q, n, d):
                K[:3, 3:] += di * 0.5 * np.cross(np.eye(3), ni)      # [n]x: rows e_k x n
                K[3:, 3:] += di * (0.5 * (np.outer(qi, ni) + np.outer(ni, qi)) - (qi @ ni) * np.eye(3))
            K[3:, :3] = K[:3, 3:].T
            H += K
        C = np.linalg.solve(H, -b)
        c_bar, c = C[:3], C[3:]
        theta = np.linalg.norm(c)
        W = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
        if theta > 1e-6:
            V = np.eye(3) + (1 - np.cos(theta)) / theta**2 * W + (theta - np.sin(theta)) / theta**3 * W @ W
        else:
            V = np.eye(3) + W / 2 + W @ W / 6
        R = Rotation.from_rotvec(c).as_matrix()
        dT = np.eye(4)
        dT[:3, :3] = R
        dT[:3, 3] = o + V @ c_bar - R @ o                # about o: x -> o + R (x - o) + V c_bar
        T = dT @ T
        poses.append(T)
        if np.sqrt(np.mean(np.sum((x @ R.T + dT[:3, 3] - x) ** 2, axis=1))) <= tolerance:
            break
    return {"poses": np.array(poses)}
'''

# the solution's loop (the mutants below change one line of it)
SOLUTION_LOOP = '''
def quadratic_registration(source, surface, model="gauss-newton", max_iterations=20, tolerance=1e-12):
    p = np.asarray(source, dtype=float)
    T, poses = np.eye(4), [np.eye(4)]
    for _ in range(max_iterations):
        x = transform_points(T, p)                          # the points at the current pose
        foot = surface.closest_point(x)                     # correspondences, found again
        n, d = foot.normal, foot.distance
        h = np.hstack([n, np.cross(x, n)])                  # h_i = (n_i, x_i × n_i)
        H, b = h.T @ h, h.T @ d
        if model == "newton":
            for j in range(2):
                dk = d * foot.curvatures[:, j]
                t = np.hstack([foot.directions[:, j], np.cross(x, foot.directions[:, j])])
                H += ((dk / (dk - 1.0))[:, None] * t).T @ t      # α_ij t_ij t_ijᵀ, α not clamped
            sn = d @ n                                      # Σ d_i K_i, K_i of Q2
            N = np.array([[0.0, -sn[2], sn[1]], [sn[2], 0.0, -sn[0]], [-sn[1], sn[0], 0.0]])
            xn = (d[:, None] * x).T @ n                     # Σ d_i x_i n_iᵀ
            H[:3, 3:] += 0.5 * N
            H[3:, :3] += 0.5 * N.T
            H[3:, 3:] += 0.5 * (xn + xn.T) - np.trace(xn) * np.eye(3)
        C = np.linalg.solve(H, -b)
        dT = twist_exp(C)                                   # the exact rigid motion
        T = dT @ T
        poses.append(T)
        if np.sqrt(np.mean(np.sum((transform_points(dT, x) - x) ** 2, axis=1))) <= tolerance:
            break
    return {"poses": np.array(poses)}
'''

CORRECT = {
    "loops, least squares, the points moved and the pose accumulated, expm of the twist matrix": {
        "gn_system_answer": '''
def gauss_newton_system(x, normals, d):
    H, b = np.zeros((6, 6)), np.zeros(6)
    for xi, ni, di in zip(x, normals, d):
        A = np.hstack([np.eye(3), -np.array([[0, -xi[2], xi[1]], [xi[2], 0, -xi[0]], [-xi[1], xi[0], 0]])])
        hi = A.T @ ni                                    # n^T A C = h^T C
        H += np.outer(hi, hi)
        b += di * hi
    return {"H": H, "b": b}
''',
        "motion_hessian_answer": '''
def motion_hessian(x, n):
    # q is a quadratic form: its Hessian by central second differences is exact up to round-off
    x, n = np.asarray(x, float), np.asarray(n, float)
    q = lambda C: 0.5 * n @ (np.cross(C[3:], C[:3]) + C[3:] * (C[3:] @ x) - (C[3:] @ C[3:]) * x)
    E = np.eye(6)
    return np.array([[(q(E[a] + E[b]) - q(E[a] - E[b]) - q(E[b] - E[a]) + q(-E[a] - E[b])) / 4 for b in range(6)] for a in range(6)])
''',
        "registration_answer": _POINTS_BASED,
        "predict_answer": '''
from scipy.linalg import eigh
_x = transform_points(optimum, offset_problem.source)
_f = E_predict.closest_point(_x)
_B, _H = np.zeros((6, 6)), np.zeros((6, 6))
for _i in range(len(_x)):
    _hi = np.r_[_f.normal[_i], np.cross(_x[_i], _f.normal[_i])]
    _B += np.outer(_hi, _hi)
    _H += np.outer(_hi, _hi) + _f.distance[_i] * motion_hessian(_x[_i], _f.normal[_i])
    for _j in range(2):
        _t = np.r_[_f.directions[_i, _j], np.cross(_x[_i], _f.directions[_i, _j])]
        _H += _f.distance[_i] / (_f.distance[_i] - 1 / _f.curvatures[_i, _j]) * np.outer(_t, _t)
_mu = eigh(_H, _B, eigvals_only=True)                 # the eigenvalues of B^-1 H*
predicted_rate_gn = float(np.max(np.abs(1 - _mu)))
predicted_iterations_gn = round(-6 / np.log10(predicted_rate_gn))
''',
    },
    "centred frame, Rotation.from_rotvec and the helical translation written out": {
        "gn_system_answer": '''
def gauss_newton_system(x, normals, d):
    J = np.einsum("ij->ij", np.c_[normals, np.cross(x, normals)])
    return {"H": np.einsum("ia,ib->ab", J, J), "b": np.einsum("i,ia->a", d, J)}
''',
        "registration_answer": _CENTRED,
    },
}

_NON_RIGID = "dT = np.eye(4); dT[:3, :3] += np.array([[0, -C[5], C[4]], [C[5], 0, -C[3]], [-C[4], C[3], 0]]); dT[:3, 3] = C[:3]"
_SECOND_ORDER_ON_POINTS = ("W = np.array([[0, -C[5], C[4]], [C[5], 0, -C[3]], [-C[4], C[3], 0]]); dT = np.eye(4); "
                           "dT[:3, :3] += W + 0.5 * W @ W; dT[:3, 3] = C[:3] + 0.5 * np.cross(C[3:], C[:3])")

WRONG = {
    "n x x instead of x x n": ("gn_system_tests", {"gn_system_answer": '''
def gauss_newton_system(x, normals, d):
    h = np.hstack([normals, np.cross(normals, x)])
    return {"H": h.T @ h, "b": h.T @ d}
'''}),
    "b with the wrong sign": ("gn_system_tests", {"gn_system_answer": '''
def gauss_newton_system(x, normals, d):
    h = np.hstack([normals, np.cross(x, normals)])
    return {"H": h.T @ h, "b": -h.T @ d}
'''}),
    "the gradient instead of half of it": ("gn_system_tests", {"gn_system_answer": '''
def gauss_newton_system(x, normals, d):
    h = np.hstack([normals, np.cross(x, normals)])
    return {"H": h.T @ h, "b": 2 * h.T @ d}
'''}),
    "the [n]x block with the wrong sign": ("motion_hessian_tests", {"motion_hessian_answer": '''
def motion_hessian(x, n):
    N = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
    return np.block([[np.zeros((3, 3)), -0.5 * N], [-0.5 * N.T, 0.5 * (np.outer(x, n) + np.outer(n, x)) - (x @ n) * np.eye(3)]])
'''}),
    "x n^T not symmetrised": ("motion_hessian_tests", {"motion_hessian_answer": '''
def motion_hessian(x, n):
    N = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
    return np.block([[np.zeros((3, 3)), 0.5 * N], [0.5 * N.T, np.outer(x, n) - (x @ n) * np.eye(3)]])
'''}),
    "the -|c|^2 x term forgotten": ("motion_hessian_tests", {"motion_hessian_answer": '''
def motion_hessian(x, n):
    N = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
    return np.block([[np.zeros((3, 3)), 0.5 * N], [0.5 * N.T, 0.5 * (np.outer(x, n) + np.outer(n, x))]])
'''}),
    "non-rigid update: I + [c]x applied to the points": ("registration_tests", {"registration_answer": SOLUTION_LOOP.replace(
        "dT = twist_exp(C)", _NON_RIGID)}),
    "the second-order motion applied to the points (not rigid)": ("registration_tests", {"registration_answer": SOLUTION_LOOP.replace(
        "dT = twist_exp(C)", _SECOND_ORDER_ON_POINTS)}),
    "composition in the wrong order": ("registration_tests", {"registration_answer": SOLUTION_LOOP.replace(
        "T = dT @ T", "T = T @ dT")}),
    "foot points and normals of the initial pose reused": ("registration_tests", {"registration_answer": SOLUTION_LOOP.replace(
        "    for _ in range(max_iterations):\n", "    first = surface.closest_point(p)\n    for _ in range(max_iterations):\n").replace(
        "n, d = foot.normal, foot.distance",
        "foot = first; n = foot.normal; d = np.einsum('ij,ij->i', n, x - foot.point)")}),
    "the second-order-motion term with the wrong sign": ("registration_tests", {"registration_answer": SOLUTION_LOOP.replace(
        "H[:3, 3:] += 0.5", "H[:3, 3:] -= 0.5").replace("H[3:, :3] += 0.5", "H[3:, :3] -= 0.5").replace(
        "H[3:, 3:] += 0.5", "H[3:, 3:] -= 0.5")}),
    "Newton with the curvature coefficients clamped at 0 (SDM)": ("registration_tests", {"registration_answer": SOLUTION_LOOP.replace(
        "H += ((dk / (dk - 1.0))[:, None] * t).T @ t", "H += (np.maximum(dk / (dk - 1.0), 0.0)[:, None] * t).T @ t")}),
    "stops on the objective, not on the step": ("registration_tests", {"registration_answer": SOLUTION_LOOP.replace(
        "if np.sqrt(np.mean(np.sum((transform_points(dT, x) - x) ** 2, axis=1))) <= tolerance:", "if d @ d <= tolerance:")}),
    "the rate of I - H*^-1 B": ("predict_tests", {"predict_answer": '''
from course.registration.newton import newton_system, point_to_plane_system
_x = transform_points(optimum, offset_problem.source)
_f = E_predict.closest_point(_x)
_B = point_to_plane_system(_x, _f.normal, _f.distance)[0]
_H = newton_system(_x, _f.normal, _f.distance, _f.curvatures, _f.directions)[0]
predicted_rate_gn = float(np.abs(np.linalg.eigvals(np.eye(6) - np.linalg.solve(_H, _B))).max())
predicted_iterations_gn = int(np.ceil(np.log(1e-6) / np.log(predicted_rate_gn)))
'''}),
    "the curvature term left out of H*": ("predict_tests", {"predict_answer": '''
_x = transform_points(optimum, offset_problem.source)
_f = E_predict.closest_point(_x)
_h = np.hstack([_f.normal, np.cross(_x, _f.normal)])
_B = _h.T @ _h
_H = _B + sum(di * motion_hessian(xi, ni) for xi, ni, di in zip(_x, _f.normal, _f.distance))
predicted_rate_gn = float(np.abs(np.linalg.eigvals(np.eye(6) - np.linalg.solve(_B, _H))).max())
predicted_iterations_gn = int(np.ceil(np.log(1e-6) / np.log(predicted_rate_gn)))
'''}),
}
