"""Exercise 06: other correct answers, and plausible mistakes each check must reject.

Build questions (gd, newton, ng): at least two structurally different correct loops each. Derive
and predict questions: the same values reached another way. Mistakes: each fails its own question
only (test_checks.py runs every other question with the solution's answers).
"""

CORRECT = {
    "for-loops with break; line search by a shrink factor 0.7, c = 0.3; lstsq; inverse times gradient": {
        "gd_answer": '''
def gradient_descent(f, grad, x0, f_star, step=None, tol=1e-10, max_iter=10_000):
    x = np.asarray(x0, dtype=float).copy()
    values = [f(x)]
    for _ in range(max_iter):
        if values[-1] - f_star <= tol:
            break
        g = grad(x)
        if step is None:
            a, fx, gg = 1.0, values[-1], float(np.dot(g, g))
            for _ in range(200):
                if f(x - a * g) <= fx - 0.3 * a * gg:
                    break
                a *= 0.7
        else:
            a = step
        x = x - a * g
        values.append(f(x))
    return dict(x=x, nit=len(values) - 1, values=[float(v) for v in values])
''',
        "newton_answer": '''
def newton(f, grad, hess, x0, f_star, tol=1e-10, max_iter=100):
    x = np.asarray(x0, dtype=float).copy()
    values = [f(x)]
    for _ in range(max_iter):
        if values[-1] - f_star <= tol:
            break
        x = x - np.linalg.lstsq(hess(x), grad(x), rcond=None)[0]
        values.append(f(x))
    return dict(x=x, nit=len(values) - 1, values=[float(v) for v in values])
''',
        "ng_answer": '''
def natural_gradient(f, grad, metric, x0, f_star, step=1.0, tol=1e-10, max_iter=10_000):
    x = np.asarray(x0, dtype=float).copy()
    values = [f(x)]
    for _ in range(max_iter):
        if values[-1] - f_star <= tol:
            break
        x = x - step * (np.linalg.inv(metric(x)) @ grad(x))
        values.append(f(x))
    return dict(x=x, nit=len(values) - 1, values=[float(v) for v in values])
''',
        "chain_answer": '''
x1, x2 = 1.0, 2.0
u = np.array([x1 * x2, x1 + x2 ** 2, x1 ** 2])
J = np.array([[x2, x1], [1.0, 2 * x2], [2 * x1, 0.0]])
first_term = np.zeros((2, 2))
for j in range(2):
    for k in range(2):
        # ∂²f/∂u_i∂u_l: 2 at (1,1), 1 at (2,3) and (3,2)
        first_term[j, k] = 2 * J[0, j] * J[0, k] + J[1, j] * J[2, k] + J[2, j] * J[1, k]
second_term = 2 * u[0] * np.array([[0, 1], [1, 0]]) + u[2] * np.array([[0, 0], [0, 2]]) + u[1] * np.array([[2, 0], [0, 0]])
''',
        "metric_answer": '''
import math
r, phi = 2.0, math.pi / 6
c, s = math.cos(phi), math.sin(phi)
# |dx|² = dr² (c² + 4 s²) + 2 dr dφ r c s (4 - 1) + dφ² r² (s² + 4 c²)
metric_polar = [[c * c + 4 * s * s, 3 * r * c * s], [3 * r * c * s, r * r * (s * s + 4 * c * c)]]
grad_y = [c * 1.0 + s * 1.0, -r * s * 1.0 + r * c * 1.0]
direction_polar = list(-np.linalg.inv(np.array(metric_polar)) @ np.array(grad_y))
''',
        "predict_answer": '''
kappa = 199.0
predicted_iterations = round(kappa / 4 * np.log(1e10))          # the large-κ form (κ/4) ln(1/tol)
lam = np.linalg.eigvalsh(np.array([[0.1, 1.0], [0.1, -1.0]]).T @ np.array([[100.0, 99.0], [99.0, 100.0]]) @ np.array([[0.1, 1.0], [0.1, -1.0]]))
rho = (lam[1] / lam[0] - 1) / (lam[1] / lam[0] + 1)
predicted_iterations_reparameterised = int(np.ceil(np.log(1e10) / (2 * np.log(1 / rho))))
''',
    },
    "a step function in a loop; Armijo by the first of a list of halved steps; scipy solve; Cholesky": {
        "gd_answer": '''
def gradient_descent(f, grad, x0, f_star, step=None, tol=1e-10, max_iter=10_000):
    def go(x, values):
        if values[-1] - f_star <= tol or len(values) > max_iter:
            return x, values
        g = grad(x)
        if step is None:
            trials = 0.5 ** np.arange(60)
            ok = [a for a in trials if f(x - a * g) <= values[-1] - 1e-4 * a * (g @ g)]
            a = ok[0] if ok else trials[-1]
        else:
            a = step
        x = x - a * g
        values.append(float(f(x)))
        return x, values
    x, values = np.array(x0, dtype=float), [float(f(x0))]
    while True:
        n = len(values)
        x, values = go(x, values)
        if len(values) == n:
            return {"x": x, "nit": n - 1, "values": values}
''',
        "newton_answer": '''
import scipy.linalg

def newton(f, grad, hess, x0, f_star, tol=1e-10, max_iter=100):
    xs = [np.array(x0, dtype=float)]
    values = [float(f(xs[0]))]
    while len(xs) <= max_iter and values[-1] > f_star + tol:
        step = scipy.linalg.solve(hess(xs[-1]), -grad(xs[-1]))
        xs.append(xs[-1] + step)
        values.append(float(f(xs[-1])))
    return {"x": xs[-1], "nit": len(xs) - 1, "values": values}
''',
        "ng_answer": '''
import scipy.linalg

def natural_gradient(f, grad, metric, x0, f_star, step=1.0, tol=1e-10, max_iter=10_000):
    xs = [np.array(x0, dtype=float)]
    values = [float(f(xs[0]))]
    while len(xs) <= max_iter and values[-1] > f_star + tol:
        factor = scipy.linalg.cho_factor(metric(xs[-1]))
        xs.append(xs[-1] - step * scipy.linalg.cho_solve(factor, grad(xs[-1])))
        values.append(float(f(xs[-1])))
    return {"x": xs[-1], "nit": len(xs) - 1, "values": values}
''',
    },
}

_GD = '''
def gradient_descent(f, grad, x0, f_star, step=None, tol=1e-10, max_iter=10_000):
    x = np.array(x0, dtype=float)
    values = [float(f(x))]
    while len(values) - 1 < max_iter and values[-1] - f_star > tol:
        g = grad(x)
        alpha = step
        if step is None:
            alpha = 1.0
            while f(x - alpha * g) > values[-1] - 1e-4 * alpha * (g @ g) and alpha > 1e-20:
                alpha /= 2
        x = x {update}
        values.append(float(f(x)))
    return {{"x": x, "nit": len(values) - {offset}, "values": values}}
'''

_LOOP = '''
def {name}(f, grad, {third}, x0, f_star, {extra}tol=1e-10, max_iter=100):
    x = np.array(x0, dtype=float)
    values = [float(f(x))]
    while len(values) - 1 < max_iter and values[-1] - f_star > tol:
        x = {update}
        values.append(float(f(x)))
    return {{"x": x, "nit": len(values) - 1, "values": values}}
'''


def _newton(update):
    return {"newton_answer": _LOOP.format(name="newton", third="hess", extra="", update=update)}


def _ng(update):
    return {"ng_answer": _LOOP.format(name="natural_gradient", third="metric", extra="step=1.0, ", update=update)
            .replace("max_iter=100)", "max_iter=10_000)")}


WRONG = {
    "gradient descent uphill": ("gd_tests", {"gd_answer": _GD.format(update="+ alpha * g", offset=1)}),
    "nit counts the evaluations of f": ("gd_tests", {"gd_answer": _GD.format(update="- alpha * g", offset=0)}),
    "step=None taken as the step 1 (no line search)": ("gd_tests", {"gd_answer": '''
def gradient_descent(f, grad, x0, f_star, step=None, tol=1e-10, max_iter=10_000):
    x = np.array(x0, dtype=float)
    values = [float(f(x))]
    alpha = 1.0 if step is None else step
    while len(values) - 1 < max_iter and values[-1] - f_star > tol:
        x = x - alpha * grad(x)
        values.append(float(f(x)))
    return {"x": x, "nit": len(values) - 1, "values": values}
'''}),
    "the line search always, the given step ignored": ("gd_tests", {"gd_answer": _GD.format(update="- alpha * g", offset=1)
                                                                   .replace("if step is None:", "if True:")}),
    "line search that starts at α = 1e-3 and never tries a longer step": (
        "gd_tests", {"gd_answer": _GD.format(update="- alpha * g", offset=1).replace("alpha = 1.0", "alpha = 1e-3")}),
    "Newton: a gradient step": ("newton_tests", _newton("x - grad(x)")),
    "Newton: the Hessian not inverted": ("newton_tests", _newton("x - hess(x) @ grad(x)")),
    "Newton: ascent": ("newton_tests", _newton("x + np.linalg.solve(hess(x), grad(x))")),
    "Newton: damped by one half": ("newton_tests", _newton("x - 0.5 * np.linalg.solve(hess(x), grad(x))")),
    "Newton: the Hessian frozen at the start (chord method, linear convergence)": ("newton_tests", {"newton_answer": '''
def newton(f, grad, hess, x0, f_star, tol=1e-10, max_iter=100):
    x = np.array(x0, dtype=float)
    H0 = hess(x)
    values = [float(f(x))]
    while len(values) - 1 < max_iter and values[-1] - f_star > tol:
        x = x - np.linalg.solve(H0, grad(x))
        values.append(float(f(x)))
    return {"x": x, "nit": len(values) - 1, "values": values}
'''}),
    "natural gradient: metric inverted (G ∇f)": ("ng_tests", _ng("x - step * metric(x) @ grad(x)")),
    "natural gradient: metric ignored (a gradient step)": ("ng_tests", _ng("x - step * grad(x)")),
    "natural gradient: step ignored": ("ng_tests", _ng("x - np.linalg.solve(metric(x), grad(x))")),
    "chain rule: Jacobian transposed": ("chain_tests", {"chain_answer": '''
J = np.array([[2.0, 1.0], [1.0, 4.0], [2.0, 0.0]])
hess_f = np.array([[2.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
first_term = J @ hess_f @ J.T
second_term = 4 * np.array([[0.0, 1.0], [1.0, 0.0]]) + np.array([[0.0, 0.0], [0.0, 2.0]]) + 5 * np.array([[2.0, 0.0], [0.0, 0.0]])
'''}),
    "chain rule: second-order term missing": ("chain_tests", {"chain_answer": '''
J = np.array([[2.0, 1.0], [1.0, 4.0], [2.0, 0.0]])
first_term = J.T @ np.array([[2.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]) @ J
second_term = np.zeros((2, 2))
'''}),
    "chain rule: ∇²f left out of the first term": ("chain_tests", {"chain_answer": '''
J = np.array([[2.0, 1.0], [1.0, 4.0], [2.0, 0.0]])
first_term = J.T @ J
second_term = 4 * np.array([[0.0, 1.0], [1.0, 0.0]]) + np.array([[0.0, 0.0], [0.0, 2.0]]) + 5 * np.array([[2.0, 0.0], [0.0, 0.0]])
'''}),
    "chain rule: ∂f/∂gᵢ paired with the wrong ∇²gᵢ": ("chain_tests", {"chain_answer": '''
J = np.array([[2.0, 1.0], [1.0, 4.0], [2.0, 0.0]])
first_term = J.T @ np.array([[2.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]) @ J
second_term = 5 * np.array([[0.0, 1.0], [1.0, 0.0]]) + np.array([[0.0, 0.0], [0.0, 2.0]]) + 4 * np.array([[2.0, 0.0], [0.0, 0.0]])
'''}),
    "pulled-back metric: inverted (J⁻¹ G J⁻ᵀ)": ("metric_tests", {"metric_answer": '''
J = np.array([[np.cos(np.pi / 6), -2 * np.sin(np.pi / 6)], [np.sin(np.pi / 6), 2 * np.cos(np.pi / 6)]])
Ji = np.linalg.inv(J)
metric_polar = Ji @ np.diag([1.0, 4.0]) @ Ji.T
direction_polar = -np.linalg.solve(metric_polar, J.T @ np.ones(2))
'''}),
    "pulled-back metric: Jacobian transposed (J G Jᵀ)": ("metric_tests", {"metric_answer": '''
J = np.array([[np.cos(np.pi / 6), -2 * np.sin(np.pi / 6)], [np.sin(np.pi / 6), 2 * np.cos(np.pi / 6)]])
metric_polar = J @ np.diag([1.0, 4.0]) @ J.T
direction_polar = -np.linalg.solve(metric_polar, J.T @ np.ones(2))
'''}),
    "natural-gradient direction with the metric of the plane, not the pull-back": ("metric_tests", {"metric_answer": '''
J = np.array([[np.cos(np.pi / 6), -2 * np.sin(np.pi / 6)], [np.sin(np.pi / 6), 2 * np.cos(np.pi / 6)]])
metric_polar = J.T @ np.diag([1.0, 4.0]) @ J
direction_polar = -np.linalg.solve(np.diag([1.0, 4.0]), J.T @ np.ones(2))
'''}),
    "prediction: the rate of f not squared (ρ per step)": ("predict_tests", {"predict_answer": '''
def _n(kappa):
    return int(np.ceil(np.log(1e10) / -np.log((kappa - 1) / (kappa + 1))))
predicted_iterations = _n(199.0)
predicted_iterations_reparameterised = _n(1.99)
'''}),
    "prediction: κ ln(1/tol) (the factor 1/4 forgotten)": ("predict_tests", {"predict_answer": '''
predicted_iterations = int(199.0 * np.log(1e10))
predicted_iterations_reparameterised = int(1.99 * np.log(1e10))
'''}),
    "prediction: the re-parameterisation's κ not recomputed (SᵀHS ignored)": ("predict_tests", {"predict_answer": '''
n = int(np.ceil(np.log(1e10) / (-2 * np.log(198.0 / 200.0))))
predicted_iterations = n
predicted_iterations_reparameterised = n
'''}),
}
