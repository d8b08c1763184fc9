"""Exercise 02: other correct answers, and plausible mistakes each check must reject.

The build question (Q4, ``registration_tests``) has two correct alternatives that differ in structure
from the solution: one moves the points and accumulates the pose, with M and the gradient summed point
by point and a backtracking search by safeguarded quadratic interpolation; one works in coordinates
centred at the current centroid (the M-steepest motion does not depend on the origin) with a search
that doubles the step while it keeps decreasing. The loop mutants are those of issue 8 (correspondences
not recomputed, composition in the wrong order, a non-rigid update, a stopping test on the wrong
quantity) plus no line search and the Euclidean direction."""

_POINTS_BASED = '''
def gradient_registration(source, surface, max_iterations=400, tolerance=1e-7):
    x = np.array(source, dtype=float)
    T, poses = np.eye(4), [np.eye(4)]
    for _ in range(max_iterations):
        y = surface.closest_point(x).point
        g, M = np.zeros(6), np.zeros((6, 6))
        for xi, yi in zip(x, y):
            K = np.array([[0.0, -xi[2], xi[1]], [xi[2], 0.0, -xi[0]], [-xi[1], xi[0], 0.0]])
            A = np.hstack([np.eye(3), -K])
            M += A.T @ A
            g += 2 * A.T @ (xi - yi)
        D = np.linalg.solve(M, -g)
        phi = lambda s: float(np.sum(surface.squared_distance(transform_points(twist_exp(s * D), x))))
        phi0, dphi0 = float(np.sum((x - y) ** 2)), float(g @ D)
        if dphi0 >= 0:
            break
        s = 1.0
        for _ in range(80):
            value = phi(s)
            if value <= phi0 + 0.1 * s * dphi0:
                break
            trial = -dphi0 * s * s / (2 * (value - phi0 - dphi0 * s))
            s = min(max(trial, 0.1 * s), 0.5 * s)
        else:
            break
        dT = twist_exp(s * D)
        moved = transform_points(dT, x)
        T = dT @ T
        poses.append(T)
        step = np.sqrt(np.mean(np.sum((moved - x) ** 2, axis=1)))
        x = moved
        if step <= tolerance:
            break
    return {"poses": np.stack(poses)}
'''

_CENTRED_EXPANDING = '''
def gradient_registration(source, surface, max_iterations=400, tolerance=1e-7):
    p = np.asarray(source, dtype=float)
    T, poses = np.eye(4), [np.eye(4)]
    for _ in range(max_iterations):
        x = transform_points(T, p)
        c = x.mean(axis=0)
        q = x - c                                     # centred: M is block diagonal
        f = x - surface.closest_point(x).point
        g = 2 * np.concatenate([f.sum(0), np.cross(q, f).sum(0)])
        M = np.zeros((6, 6))
        M[:3, :3] = len(q) * np.eye(3)
        M[3:, 3:] = np.sum(q * q) * np.eye(3) - q.T @ q
        D = -np.linalg.solve(M, g)                    # the same motion, as a twist about c
        shift, back = np.eye(4), np.eye(4)
        shift[:3, 3], back[:3, 3] = -c, c
        motion = lambda s: back @ twist_exp(s * D) @ shift
        phi = lambda s: float(np.sum(surface.squared_distance(transform_points(motion(s), x))))
        phi0, dphi0 = float(np.sum(f * f)), float(g @ D)
        if not dphi0 < 0:
            break
        ok = lambda s, v: v <= phi0 + 0.1 * s * dphi0
        s, value = 1.0, phi(1.0)
        if ok(s, value):                              # lengthen while it still pays
            while s < 64:
                longer = phi(2 * s)
                if not (ok(2 * s, longer) and longer < value):
                    break
                s, value = 2 * s, longer
        else:
            while not ok(s, value) and s > 1e-12:
                s /= 2
                value = phi(s)
            if not ok(s, value):
                break
        dT = motion(s)
        T = dT @ T
        poses.append(T)
        if np.sqrt(np.mean(np.sum((transform_points(dT, x) - x) ** 2, axis=1))) <= tolerance:
            break
    return {"poses": np.array(poses)}
'''

# the solution's loop (the mutants below change one line of it)
SOLUTION_LOOP = '''
def gradient_registration(source, surface, max_iterations=400, tolerance=1e-7):
    p = np.asarray(source, dtype=float)
    T, poses = np.eye(4), [np.eye(4)]
    for _ in range(max_iterations):
        x = transform_points(T, p)                                   # the points at the current pose
        f = x - surface.closest_point(x).point                       # correspondences, found again
        g = 2 * np.concatenate([f.sum(0), np.cross(x, f).sum(0)])    # ∇F
        sx = x.sum(0)
        S = np.array([[0, -sx[2], sx[1]], [sx[2], 0, -sx[0]], [-sx[1], sx[0], 0]])
        M = np.block([[len(x) * np.eye(3), -S], [S, np.sum(x * x) * np.eye(3) - x.T @ x]])
        D = -np.linalg.solve(M, g)                                   # steepest descent in the M metric
        phi0, dphi0 = float(np.sum(f * f)), float(g @ D)
        if not dphi0 < 0:
            break                                                    # stationary
        s = 1.0                                                      # backtracking Armijo from s = 1
        while np.sum(surface.squared_distance(transform_points(twist_exp(s * D), x))) > phi0 + 0.1 * s * dphi0:
            s *= 0.5
            if s < 1e-12:
                return {"poses": np.array(poses)}                    # no decrease to round-off
        dT = twist_exp(s * D)
        T = dT @ T
        poses.append(T)
        if np.sqrt(np.mean(np.sum((transform_points(dT, x) - x) ** 2, 1))) <= tolerance:
            break
    return {"poses": np.array(poses)}
'''

CORRECT = {
    "loops, quadratic interpolation, points moved and the pose accumulated": {
        "metric_answer": '''
def metric_matrix(x):
    n = len(x)
    s = x.sum(axis=0)
    S = np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]])
    B = np.eye(3) * np.sum(x * x) - x.T @ x
    return np.block([[n * np.eye(3), -S], [S, B]])
''',
        "gradient_answer": '''
def registration_gradient(x, y):
    g = np.zeros(6)
    for xi, yi in zip(x, y):
        f = xi - yi
        g[:3] += 2 * f
        g[3:] += 2 * np.cross(xi, f)
    return g
''',
        "registration_answer": _POINTS_BASED,
        "best_step_answer": '''
def best_fixed_step(lam):
    kappa = max(lam) / min(lam)
    return {"step": 1.0 / (min(lam) * (1 + kappa)), "rate": (kappa - 1) / (kappa + 1)}
''',
        "predict_answer": '''
_x = predict_problem.points
_n = E_predict.closest_point(_x).normal
_H, _M = np.zeros((6, 6)), np.zeros((6, 6))
for x, n in zip(_x, _n):
    h = np.r_[n, np.cross(x, n)]
    A = np.hstack([np.eye(3), -np.array([[0, -x[2], x[1]], [x[2], 0, -x[0]], [-x[1], x[0], 0]])])
    _H += np.outer(h, h)
    _M += A.T @ A
_lam = np.sort(np.linalg.eigvals(np.linalg.solve(_M, _H)).real)
_grid = np.linspace(1e-3, 2.5, 250001)                  # the best fixed step by brute force
_rates = np.max(np.abs(1 - 2 * np.outer(_grid, _lam)), axis=1)
predicted_rate_step_one = float(np.max(np.abs(1 - 2 * _lam)))
predicted_rate_best = float(_rates.min())
''',
    },
    "centred frame, a search that also lengthens the step": {
        "registration_answer": _CENTRED_EXPANDING,
    },
}

WRONG = {
    "x cross c": ("velocity_tests", {"velocity_answer": '''
def velocity(c_bar, c, x):
    return c_bar + np.cross(x, c)
'''}),
    "off-diagonal blocks with the wrong sign": ("metric_tests", {"metric_answer": '''
def metric_matrix(x):
    s = x.sum(axis=0)
    S = np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]])
    B = np.eye(3) * np.sum(x * x) - x.T @ x
    return np.block([[len(x) * np.eye(3), S], [-S, B]])
'''}),
    "only the upper off-diagonal block": ("metric_tests", {"metric_answer": '''
def metric_matrix(x):
    s = x.sum(axis=0)
    S = np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]])
    B = np.eye(3) * np.sum(x * x) - x.T @ x
    return np.block([[len(x) * np.eye(3), -2 * S], [np.zeros((3, 3)), B]])
'''}),
    "rotational block x x^T instead of |x|^2 I - x x^T": ("metric_tests", {"metric_answer": '''
def metric_matrix(x):
    s = x.sum(axis=0)
    S = np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]])
    return np.block([[len(x) * np.eye(3), -S], [S, x.T @ x]])
'''}),
    "factor 2 forgotten": ("gradient_tests", {"gradient_answer": '''
def registration_gradient(x, y):
    f = x - y
    return np.concatenate([f.sum(axis=0), np.cross(x, f).sum(axis=0)])
'''}),
    "f cross x": ("gradient_tests", {"gradient_answer": '''
def registration_gradient(x, y):
    f = x - y
    return 2 * np.concatenate([f.sum(axis=0), np.cross(f, x).sum(axis=0)])
'''}),
    "y - x": ("gradient_tests", {"gradient_answer": '''
def registration_gradient(x, y):
    f = y - x
    return 2 * np.concatenate([f.sum(axis=0), np.cross(x, f).sum(axis=0)])
'''}),
    "correspondences of the initial pose reused": ("registration_tests", {"registration_answer": '''
def gradient_registration(source, surface, max_iterations=400, tolerance=1e-7):
    p = np.asarray(source, dtype=float)
    T, poses = np.eye(4), [np.eye(4)]
    y = surface.closest_point(p).point
    for _ in range(max_iterations):
        x = transform_points(T, p)
        f = x - y
        g = 2 * np.concatenate([f.sum(0), np.cross(x, f).sum(0)])
        sx = x.sum(0)
        S = np.array([[0, -sx[2], sx[1]], [sx[2], 0, -sx[0]], [-sx[1], sx[0], 0]])
        M = np.block([[len(x) * np.eye(3), -S], [S, np.sum(x * x) * np.eye(3) - x.T @ x]])
        D = -np.linalg.solve(M, g)
        phi0, dphi0 = float(np.sum(f * f)), float(g @ D)
        if not dphi0 < 0:
            break
        s = 1.0
        while np.sum((transform_points(twist_exp(s * D), x) - y) ** 2) > phi0 + 0.1 * s * dphi0 and s > 1e-12:
            s *= 0.5
        dT = twist_exp(s * D)
        T = dT @ T
        poses.append(T)
        if np.sqrt(np.mean(np.sum((transform_points(dT, x) - x) ** 2, 1))) <= tolerance:
            break
    return {"poses": np.array(poses)}
'''}),
    "composition in the wrong order": ("registration_tests", {"registration_answer": SOLUTION_LOOP.replace(
        "T = dT @ T", "T = T @ dT")}),
    "non-rigid update x + s v(x)": ("registration_tests", {"registration_answer": SOLUTION_LOOP.replace(
        "dT = twist_exp(s * D)", "dT = np.eye(4); dT[:3, :3] += s * np.array([[0, -D[5], D[4]], [D[5], 0, -D[3]], [-D[4], D[3], 0]]); dT[:3, 3] = s * D[:3]")}),
    "stops on the decrease of F": ("registration_tests", {"registration_answer": SOLUTION_LOOP.replace(
        "if np.sqrt(np.mean(np.sum((transform_points(dT, x) - x) ** 2, 1))) <= tolerance:",
        "if phi0 - np.sum(surface.squared_distance(transform_points(dT, x))) <= tolerance:")}),
    "no line search: the fixed step s = 1": ("registration_tests", {"registration_answer": SOLUTION_LOOP.replace(
        "while np.sum(", "while False and np.sum(")}),
    "Euclidean steepest descent -grad F": ("registration_tests", {"registration_answer": SOLUTION_LOOP.replace(
        "D = -np.linalg.solve(M, g)", "D = -g")}),
    "step 2 / (lambda_min + lambda_max)": ("best_step_tests", {"best_step_answer": '''
def best_fixed_step(lam):
    lo, hi = min(lam), max(lam)
    return {"step": 2.0 / (lo + hi), "rate": (hi - lo) / (hi + lo)}
'''}),
    "rate 1 - lambda_min / lambda_max": ("best_step_tests", {"best_step_answer": '''
def best_fixed_step(lam):
    lo, hi = min(lam), max(lam)
    return {"step": 1.0 / (lo + hi), "rate": 1 - lo / hi}
'''}),
    "ICP's rate 1 - lambda_min for the step 1": ("predict_tests", {"predict_answer": '''
from scipy.linalg import eigh
_x = predict_problem.points
_n = E_predict.closest_point(_x).normal
_h = np.hstack([_n, np.cross(_x, _n)])
_sx = _x.sum(0)
_S = np.array([[0, -_sx[2], _sx[1]], [_sx[2], 0, -_sx[0]], [-_sx[1], _sx[0], 0]])
_M = np.block([[len(_x) * np.eye(3), -_S], [_S, np.sum(_x * _x) * np.eye(3) - _x.T @ _x]])
_lam = eigh(_h.T @ _h, _M, eigvals_only=True)
predicted_rate_step_one = float(1 - _lam[0])
predicted_rate_best = float((_lam[-1] - _lam[0]) / (_lam[-1] + _lam[0]))
'''}),
}
