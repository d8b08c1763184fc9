"""Exercise 09: other correct answers, and plausible mistakes each check must reject.

The build question (Q1, ``ascent_tests``) has two correct alternatives that differ in structure from the
solution: one calls the library's ``backtracking_armijo`` on −f (with a Cholesky solve); one whitens the
metric with its eigendecomposition (d = G^{-1/2} √ε u/‖u‖, u = G^{-1/2} g) and backtracks with a while loop
over the exponent. The mutants are those the brief names (G instead of G⁻¹, the missing square root, the
line search accepting on the wrong test) plus the Euclidean direction, no line search, the metric frozen at
x₀ and an Armijo test without α."""

SOLUTION = '''
def metric_ascent(f, grad, metric, x0, epsilon, n_iterations, shrink=0.5, c1=1e-4, max_trials=60):
    x = np.asarray(x0, dtype=float)
    xs, steps = [x], []
    G0 = np.asarray(metric(x), dtype=float)
    for _ in range(n_iterations):
        g, G = np.asarray(grad(x), dtype=float), np.asarray(metric(x), dtype=float)
        if not np.any(g):
            break
        w = np.linalg.solve(G, g)
        d = np.sqrt(epsilon / (g @ w)) * w
        f0, slope, alpha = f(x), g @ d, 1.0
        for _ in range(max_trials):
            if f(x + alpha * d) >= f0 + c1 * alpha * slope:
                break
            alpha *= shrink
        else:
            break
        x = x + alpha * d
        xs.append(x)
        steps.append(alpha)
    return {"xs": np.array(xs), "steps": steps}
'''


def _loop(old, new):
    assert old in SOLUTION, old
    return {"ascent_answer": SOLUTION.replace(old, new)}


CORRECT = {
    "the library's backtracking_armijo on -f, Cholesky solve": {
        "ascent_answer": '''
from scipy.linalg import cho_factor, cho_solve

def metric_ascent(f, grad, metric, x0, epsilon, n_iterations, shrink=0.5, c1=1e-4, max_trials=60):
    xs, steps = [np.array(x0, dtype=float)], []
    while len(steps) < n_iterations:
        x = xs[-1]
        g = np.asarray(grad(x), dtype=float)
        if np.linalg.norm(g) == 0:
            break
        w = cho_solve(cho_factor(metric(x)), g)
        d = w * np.sqrt(epsilon / np.dot(g, w))
        res = backtracking_armijo(lambda a: -f(x + a * d), -f(x), -float(g @ d), step0=1.0, shrink=shrink, c1=c1,
                                  max_evaluations=max_trials)
        if not res.success:
            break
        steps.append(res.step)
        xs.append(x + res.step * d)
    return {"xs": np.stack(xs), "steps": steps}
''',
        "gain_answer": '''
def predicted_gain(g, G, epsilon):
    L = np.linalg.cholesky(G)
    z = np.linalg.solve(L, g)
    return float(np.sqrt(epsilon) * np.linalg.norm(z))
''',
        "reparam_answer": '''
def change_of_parameters(A, g_x, G_x):
    A = np.asarray(A, dtype=float)
    return {"g": np.einsum("ij,i->j", A, g_x), "G": np.einsum("ki,kl,lj->ij", A, G_x, A),
            "d": np.linalg.solve(A, np.linalg.solve(G_x, g_x))}
''',
    },
    "whitened by the eigendecomposition, a while loop over the exponent": {
        "ascent_answer": '''
def metric_ascent(f, grad, metric, x0, epsilon, n_iterations, shrink=0.5, c1=1e-4, max_trials=60):
    x = np.asarray(x0, dtype=float)
    out = {"xs": [x], "steps": []}
    for it in range(n_iterations):
        g = grad(x)
        lam, V = np.linalg.eigh(metric(x))
        u = (V.T @ g) / np.sqrt(lam)                 # G^(-1/2) g in the eigenbasis
        if u @ u == 0:
            break
        d = V @ (u / np.sqrt(lam)) * np.sqrt(epsilon) / np.linalg.norm(u)
        j, fx = 0, f(x)
        while j < max_trials and not f(x + shrink ** j * d) >= fx + c1 * shrink ** j * (g @ d):
            j += 1
        if j == max_trials:
            break
        x = x + shrink ** j * d
        out["xs"].append(x)
        out["steps"].append(shrink ** j)
    out["xs"] = np.array(out["xs"])
    return out
''',
    },
}

WRONG = {
    "G instead of G^-1": ("ascent_tests", _loop("w = np.linalg.solve(G, g)", "w = G @ g")),
    "the square root missing": ("ascent_tests", _loop("d = np.sqrt(epsilon / (g @ w)) * w", "d = epsilon / (g @ w) * w")),
    "the Euclidean direction g": ("ascent_tests", _loop("w = np.linalg.solve(G, g)\n        d = np.sqrt(epsilon / (g @ w)) * w",
                                                       "w = np.linalg.solve(G, g)\n        d = np.sqrt(epsilon / (g @ G @ g)) * g")),
    "the line search accepts on the minimisation test": ("ascent_tests", _loop(
        "if f(x + alpha * d) >= f0 + c1 * alpha * slope:", "if f(x + alpha * d) <= f0 + c1 * alpha * slope:")),
    "simple increase instead of sufficient increase": ("ascent_tests", _loop(
        "if f(x + alpha * d) >= f0 + c1 * alpha * slope:", "if f(x + alpha * d) >= f0:")),
    "Armijo without the alpha": ("ascent_tests", _loop(
        "if f(x + alpha * d) >= f0 + c1 * alpha * slope:", "if f(x + alpha * d) >= f0 + c1 * slope:")),
    "no line search: always the full step": ("ascent_tests", _loop("alpha *= shrink", "alpha = 1.0; break")),
    "the metric frozen at x0": ("ascent_tests", _loop("G = np.asarray(grad(x), dtype=float), np.asarray(metric(x), dtype=float)",
                                                      "G = np.asarray(grad(x), dtype=float), G0")),
    "gain without the square root": ("gain_tests", {"gain_answer": '''
def predicted_gain(g, G, epsilon):
    g = np.asarray(g, dtype=float)
    return float(epsilon * g @ np.linalg.solve(G, g))
'''}),
    "gain with G instead of G^-1": ("gain_tests", {"gain_answer": '''
def predicted_gain(g, G, epsilon):
    g = np.asarray(g, dtype=float)
    return float(np.sqrt(epsilon * g @ G @ g))
'''}),
    "metric A G A^T": ("reparam_tests", {"reparam_answer": '''
def change_of_parameters(A, g_x, G_x):
    A = np.asarray(A, dtype=float)
    g_y, G_y = A.T @ g_x, A @ G_x @ A.T
    return {"g": g_y, "G": G_y, "d": np.linalg.solve(G_y, g_y)}
'''}),
    "gradient A^-1 g (the contravariant rule)": ("reparam_tests", {"reparam_answer": '''
def change_of_parameters(A, g_x, G_x):
    A = np.asarray(A, dtype=float)
    g_y, G_y = np.linalg.solve(A, g_x), A.T @ G_x @ A
    return {"g": g_y, "G": G_y, "d": np.linalg.solve(G_y, g_y)}
'''}),
    "the Euclidean metric is invariant too": ("predict_tests", {"predict_answer": '''
same_iterates = {"identity": True, "fisher": True, "hessian": True, "motion": True}
'''}),
    "the motion metric is not": ("predict_tests", {"predict_answer": '''
same_iterates = {"identity": False, "fisher": True, "hessian": True, "motion": False}
'''}),
}
