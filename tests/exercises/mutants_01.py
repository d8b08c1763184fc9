"""Exercise 01: other correct answers, and plausible mistakes each check must reject.

The build question (Q1, ``approximant_tests``) has two correct alternatives that differ in structure from
the solution (coefficients d κ/(d κ − 1) in principal-frame coordinates): one builds the world-coordinate
quadratic form Q = Σ α_j e_j e_jᵀ + n nᵀ from the radii ρ_j = 1/κ_j (infinite where flat) and evaluates
(x − s)ᵀ Q (x − s); one writes the Taylor expansion about p itself, d² + 2(p − s)ᵀ(x − p) + (x − p)ᵀ (I − Ds)(x − p)
with Ds = Σ ρ_j/(ρ_j − d) e_j e_jᵀ and the clamp applied to the Hessian's eigenvalues, point by point. The
mutants are the review's and the brief's: the curvature term's sign, ρ/(ρ − d) (the eigenvalue of Ds) in
place of d/(d − ρ), a missing clamp, principal directions swapped, F_∞ used for F_d, x₃ measured from p
instead of from s, plus an |α| clamp, a clamp at 1, an unsigned distance, a clamp that ignores
``clamp=False``, and F_0/F_∞ swapped."""

_QUADRATIC_FORM = '''
def approximant(x, p, foot, normal, directions, curvatures, model="d", clamp=True):
    s, n = np.asarray(foot, float), np.asarray(normal, float)
    d = np.dot(n, np.asarray(p, float) - s)
    with np.errstate(divide="ignore"):
        rho = 1.0 / np.asarray(curvatures, float)            # inf where flat
    alpha = []
    for r in rho:
        if model == "0":
            alpha.append(0.0)
        elif model == "inf":
            alpha.append(1.0)
        elif np.isinf(r) or d == 0:
            alpha.append(0.0)
        else:
            a = d / (d - r)
            alpha.append(max(a, 0.0) if clamp else a)
    Q = np.outer(n, n)
    for a, e in zip(alpha, np.asarray(directions, float)):
        Q += a * np.outer(e, e)
    r = np.atleast_2d(np.asarray(x, float)) - s
    return np.einsum("mi,ij,mj->m", r, Q, r)
'''

_TAYLOR_ABOUT_P = '''
def approximant(x, p, foot, normal, directions, curvatures, model="d", clamp=True):
    p, s, n = (np.asarray(v, dtype=float) for v in (p, foot, normal))
    d = float(n @ (p - s))
    H = np.outer(n, n)                                       # half the Hessian: I - Ds
    for e, k in zip(np.asarray(directions, float), np.asarray(curvatures, float)):
        if model == "0":
            h = 0.0
        elif model == "inf":
            h = 1.0
        else:
            ds = 1.0 / (1.0 - d * k)                         # rho/(rho - d), the eigenvalue of Ds
            h = 1.0 - ds
            if clamp and h < 0:
                h = 0.0
        H += h * np.outer(e, e)
    out = []
    for xi in np.atleast_2d(np.asarray(x, float)):
        dx = xi - p
        out.append(d * d + 2 * (p - s) @ dx + dx @ H @ dx)
    return np.array(out)
'''

# the solution's function (the mutants below change one line of it)
SOLUTION = '''
def approximant(x, p, foot, normal, directions, curvatures, model="d", clamp=True):
    x, p = np.atleast_2d(np.asarray(x, dtype=float)), np.asarray(p, dtype=float)
    s, n = np.asarray(foot, dtype=float), np.asarray(normal, dtype=float)
    e, kappa = np.asarray(directions, dtype=float), np.asarray(curvatures, dtype=float)
    d = float(n @ (p - s))
    if model == "d":
        a = d * kappa / (d * kappa - 1.0)
        if clamp:
            a = np.maximum(a, 0.0)
    elif model == "0":
        a = np.zeros(2)
    elif model == "inf":
        a = np.ones(2)
    else:
        raise ValueError(model)
    local = (x - s) @ np.vstack([e, n]).T
    return a[0] * local[:, 0] ** 2 + a[1] * local[:, 1] ** 2 + local[:, 2] ** 2
'''


def _changed(old: str, new: str) -> dict[str, str]:
    assert old in SOLUTION, old
    return {"approximant_answer": SOLUTION.replace(old, new)}


CORRECT = {
    "world quadratic form from the radii; 1/sqrt(K); the orders measured and rounded": {
        "approximant_answer": _QUADRATIC_FORM,
        "torus_answer": '''
def torus_coefficients(R, r, delta):
    kappa = np.array([-1.0 / r, 1.0 / (R - r)])              # meridian, parallel
    a = delta * kappa / (delta * kappa - 1.0)
    return {"meridian": float(a[0]), "parallel": float(a[1])}
''',
        "crossover_answer": '''
def crossover_distance(r1, r2):
    K = 1.0 / (r1 * r2)                                      # Gaussian curvature
    return 1.0 / np.sqrt(K)
''',
        "predict_answer": '''
def _measure(surface, p, u):
    hs = 0.02 / 2.0 ** np.arange(6)
    y = p + hs[:, None] * u
    err = np.abs(surface.squared_distance(y) - approximant(y, p, *foot_point_data(surface, p)))
    return int(round(np.polyfit(np.log(hs), np.log(err), 1)[0]))

predicted_orders = {name: _measure(*case) for name, case in ORDER_CASES.items()}
''',
    },
    "Taylor expansion about p, point by point; the crossover by root finding": {
        "approximant_answer": _TAYLOR_ABOUT_P,
        "crossover_answer": '''
from scipy.optimize import brentq

def crossover_distance(r1, r2):
    return brentq(lambda d: d / (d + r1) + d / (d + r2) - 1.0, 1e-9, 1e9, xtol=1e-14, rtol=1e-14)
''',
    },
}

WRONG = {
    # Q1, the build question
    "curvature term with the wrong sign, d/(d + rho)": ("approximant_tests", _changed(
        "a = d * kappa / (d * kappa - 1.0)", "a = d * kappa / (d * kappa + 1.0)")),
    "rho/(rho - d) (the eigenvalue of Ds) for d/(d - rho)": ("approximant_tests", _changed(
        "a = d * kappa / (d * kappa - 1.0)", "a = 1.0 / (1.0 - d * kappa)")),
    "no clamp": ("approximant_tests", _changed("if clamp:\n            a = np.maximum(a, 0.0)", "pass")),
    "clamped with abs": ("approximant_tests", _changed("a = np.maximum(a, 0.0)", "a = np.abs(a)")),
    "clamped to [0, 1]": ("approximant_tests", _changed("a = np.maximum(a, 0.0)", "a = np.clip(a, 0.0, 1.0)")),
    "always clamped (clamp=False ignored)": ("approximant_tests", _changed(
        "if clamp:\n            a = np.maximum(a, 0.0)", "a = np.maximum(a, 0.0)")),
    "unsigned distance |p - s|": ("approximant_tests", _changed(
        "d = float(n @ (p - s))", "d = float(np.linalg.norm(p - s))")),
    "principal directions swapped": ("approximant_tests", _changed(
        "np.vstack([e, n])", "np.vstack([e[::-1], n])")),
    "F_inf used for F_d": ("approximant_tests", _changed(
        "if model == \"d\":\n        a = d * kappa / (d * kappa - 1.0)", "if model == \"d\":\n        a = np.ones(2)")),
    "F_0 and F_inf swapped": ("approximant_tests", _changed(
        "elif model == \"0\":\n        a = np.zeros(2)\n    elif model == \"inf\":\n        a = np.ones(2)",
        "elif model == \"0\":\n        a = np.ones(2)\n    elif model == \"inf\":\n        a = np.zeros(2)")),
    "x3 measured from p instead of from s": ("approximant_tests", _changed(
        "local = (x - s) @", "local = (x - p) @")),
    # Q2, the torus
    "torus: the parallel's centre behind the normal (a convex point)": ("torus_tests", {"torus_answer": '''
def torus_coefficients(R, r, delta):
    return {"meridian": delta / (delta + r), "parallel": delta / (delta + R - r)}
'''}),
    "torus: R for the radius of the parallel": ("torus_tests", {"torus_answer": '''
def torus_coefficients(R, r, delta):
    return {"meridian": delta / (delta + r), "parallel": delta / (delta - R)}
'''}),
    "torus: clamped (Q2 asks for the Hessian)": ("torus_tests", {"torus_answer": '''
def torus_coefficients(R, r, delta):
    return {"meridian": delta / (delta + r), "parallel": max(delta / (delta - (R - r)), 0.0)}
'''}),
    "torus: meridian and parallel swapped": ("torus_tests", {"torus_answer": '''
def torus_coefficients(R, r, delta):
    return {"parallel": delta / (delta + r), "meridian": delta / (delta - (R - r))}
'''}),
    # Q3, the crossover
    "crossover at the mean radius": ("crossover_tests", {"crossover_answer": '''
def crossover_distance(r1, r2):
    return (r1 + r2) / 2
'''}),
    "crossover at the harmonic mean (the mean curvature's radius)": ("crossover_tests", {"crossover_answer": '''
def crossover_distance(r1, r2):
    return 2 * r1 * r2 / (r1 + r2)
'''}),
    "crossover at the smaller radius": ("crossover_tests", {"crossover_answer": '''
def crossover_distance(r1, r2):
    return min(r1, r2)
'''}),
    # Q4, the predictions
    "order 4 only on the sphere (constant curvature)": ("predict_tests", {"predict_answer": '''
predicted_orders = {"sphere_tangent": 4, "sphere_oblique": 3, "cylinder_tangent": 3,
                    "ellipsoid_vertex": 3, "ellipsoid_general": 3}
'''}),
    "order 4 along every tangent": ("predict_tests", {"predict_answer": '''
predicted_orders = {"sphere_tangent": 4, "sphere_oblique": 3, "cylinder_tangent": 4,
                    "ellipsoid_vertex": 4, "ellipsoid_general": 4}
'''}),
    "order 3 everywhere (the old Ex01 text)": ("predict_tests", {"predict_answer": '''
predicted_orders = {"sphere_tangent": 3, "sphere_oblique": 3, "cylinder_tangent": 3,
                    "ellipsoid_vertex": 3, "ellipsoid_general": 3}
'''}),
}
