"""Exercise 05: other correct answers, and plausible mistakes each check must reject (its question only)."""

_LOOP = '''
def fd_ascent(evaluate, theta0, n_iterations, h, step0, rng, method="central", n_perturbations=None):
    theta = np.asarray(theta0, dtype=float)
    K = len(theta)
    I = 2 * K if n_perturbations is None else n_perturbations
    thetas, gradients = [theta], []
    {draw_once}
    for t in range(n_iterations):
        {draw}
        J_plus = np.array([evaluate(theta + d) for d in deltas])
        if {forward_test}:
            dJ, X = J_plus - {reference}, deltas
        else:
            dJ, X = J_plus - np.array([evaluate(theta - d) for d in deltas]), {two} * deltas
        g = {solve}
        theta = theta {sign} {step} * g
        thetas.append(theta)
        gradients.append(g)
    return {{"thetas": np.array(thetas{first}), "gradients": np.array(gradients)}}
'''
_RIGHT = dict(draw_once="", draw="deltas = h * rng.standard_normal((I, K))", forward_test='method == "forward"',
              reference="evaluate(theta)", two="2", solve="np.linalg.lstsq(X, dJ, rcond=None)[0]", sign="+",
              step="step0 / (1 + t / 10)", first="")


def _loop(**changes):
    return _LOOP.format(**{**_RIGHT, **changes})


CORRECT = {
    "normal equations, rng.normal, halved central differences, minus side first": {
        "ascent_answer": '''
def fd_ascent(evaluate, theta0, n_iterations, h, step0, rng, method="central", n_perturbations=None):
    theta = np.array(theta0, dtype=float)
    K = theta.size
    I = n_perturbations or 2 * K
    out_t, out_g = [theta.copy()], []
    for t in range(n_iterations):
        D = rng.normal(0.0, h, size=(I, K))
        if method == "central":
            minus = np.array([evaluate(theta - d) for d in D])
            plus = np.array([evaluate(theta + d) for d in D])
            dJ = (plus - minus) / 2
        else:
            ref = evaluate(theta)
            dJ = np.array([evaluate(theta + d) - ref for d in D])
        g = np.linalg.solve(D.T @ D, D.T @ dJ)
        theta = theta + (step0 / (1.0 + t / 10.0)) * g
        out_t.append(theta.copy())
        out_g.append(g)
    return {"thetas": np.stack(out_t), "gradients": np.stack(out_g)}
''',
        "derive_answer": '''
A_q, h_q = np.array([[4.0, 1.0], [1.0, 2.0]]), 0.1
forward_bias = -h_q / 2 * np.diag(A_q)
central_bias = h_q**2 / 6 * np.array([6.0, -12.0])
h_star = 2 * np.sqrt(0.05 / 5)
''',
        "predict_answer": '''
sigma, A_q = 0.01, np.array([[4.0, 1.0], [1.0, 2.0]])
M2 = np.sqrt(np.mean(np.diag(A_q) ** 2))
h_predicted = 2 ** 0.75 * np.sqrt(sigma / M2)
ratio_predicted = np.sqrt((2**2 + 2**-2) / 2)
''',
    },
    "pseudo-inverse of the antithetic stack, a generator of perturbations, a while loop": {
        "ascent_answer": '''
def fd_ascent(evaluate, theta0, n_iterations, h, step0, rng, method="central", n_perturbations=None):
    theta = np.asarray(theta0, float)
    K = theta.shape[0]
    I = 2 * K if n_perturbations is None else int(n_perturbations)
    history = {"thetas": [theta], "gradients": []}
    t = 0
    while t < n_iterations:
        deltas = np.stack([h * rng.standard_normal(K) for _ in range(I)])
        if method == "central":
            # regress on ±δθ with J(θ ± δθ) - J̄: the mean cancels, the slope is the central estimate
            values = np.array([evaluate(theta + d) for d in deltas] + [evaluate(theta - d) for d in deltas])
            rows = np.vstack([deltas, -deltas])
            g = np.linalg.pinv(rows) @ (values - values.mean())
        else:
            base = evaluate(theta)
            g = np.linalg.pinv(deltas) @ (np.array([evaluate(theta + d) for d in deltas]) - base)
        theta = theta + step0 * g / (1 + t / 10)
        history["thetas"].append(theta)
        history["gradients"].append(g)
        t += 1
    return {key: np.array(value) for key, value in history.items()}
''',
    },
    "the library's perturbations and regression, recursion instead of a loop": {
        "ascent_answer": '''
from course.policy_gradient import finite_differences as fdm


def fd_ascent(evaluate, theta0, n_iterations, h, step0, rng, method="central", n_perturbations=None):
    def run(theta, t, thetas, grads):
        if t == n_iterations:
            return {"thetas": np.vstack(thetas), "gradients": np.array(grads).reshape(t, len(theta))}
        D = fdm.perturbations(len(theta), rng, scale=h, n_perturbations=n_perturbations)
        g = fdm.finite_difference_gradient(evaluate, theta, D, method).gradient
        new = theta + step0 * g / (1 + t / 10)
        return run(new, t + 1, thetas + [new], grads + [g])
    theta0 = np.asarray(theta0, dtype=float)
    return run(theta0, 0, [theta0], [])
''',
    },
}

WRONG = {
    # Q1: the loop
    "forward differences labelled central": ("ascent_tests", {"ascent_answer": _loop(forward_test="True")}),
    "central differences labelled forward": ("ascent_tests", {"ascent_answer": _loop(forward_test="False")}),
    "reference not subtracted": ("ascent_tests", {"ascent_answer": _loop(reference="0.0").replace(
        "J_plus - np.array([evaluate(theta - d) for d in deltas])", "J_plus")}),
    "regression transposed (δθ regressed on ΔĴ)": ("ascent_tests", {"ascent_answer": _loop(
        solve="np.linalg.lstsq(dJ[:, None], X, rcond=None)[0][0]")}),
    "perturbations drawn once, not re-drawn": ("ascent_tests", {"ascent_answer": _loop(
        draw_once="deltas = h * rng.standard_normal((I, K))", draw="pass")}),
    "central difference without the factor 2": ("ascent_tests", {"ascent_answer": _loop(two="1")}),
    "descent instead of ascent": ("ascent_tests", {"ascent_answer": _loop(sign="-")}),
    "constant step instead of Robbins–Monro": ("ascent_tests", {"ascent_answer": _loop(step="step0")}),
    "perturbations of size h/√K per coordinate": ("ascent_tests", {"ascent_answer": _loop(
        draw="deltas = h / np.sqrt(K) * rng.standard_normal((I, K))")}),
    "iterates without the start": ("ascent_tests", {"ascent_answer": _loop(first="[1:]")}),
    # Q2: derivations
    "forward bias with the wrong sign": ("derive_tests", {"derive_answer":
        "forward_bias = np.array([0.2, 0.1])\ncentral_bias = np.array([0.01, -0.02])\nh_star = 0.2"}),
    "forward bias without the 1/2": ("derive_tests", {"derive_answer":
        "forward_bias = np.array([-0.4, -0.2])\ncentral_bias = np.array([0.01, -0.02])\nh_star = 0.2"}),
    "central bias of order h, not h²": ("derive_tests", {"derive_answer":
        "forward_bias = np.array([-0.2, -0.1])\ncentral_bias = np.array([0.1, -0.2])\nh_star = 0.2"}),
    "central bias without the 1/6": ("derive_tests", {"derive_answer":
        "forward_bias = np.array([-0.2, -0.1])\ncentral_bias = np.array([0.06, -0.12])\nh_star = 0.2"}),
    "h* without the factor 2": ("derive_tests", {"derive_answer":
        "forward_bias = np.array([-0.2, -0.1])\ncentral_bias = np.array([0.01, -0.02])\nh_star = np.sqrt(0.05 / 5)"}),
    # Q3: predictions
    "the worst-case step instead of the RMS optimum": ("predict_tests", {"predict_answer":
        "h_predicted = 2 * np.sqrt(0.01 / np.sqrt(10.0))\nratio_predicted = np.sqrt(2.125)"}),
    "one coordinate's noise only": ("predict_tests", {"predict_answer":
        "h_predicted = (8 * 0.01**2 / 20.0) ** 0.25\nratio_predicted = np.sqrt(2.125)"}),
    "ratio of mean squared errors, not RMS": ("predict_tests", {"predict_answer":
        "h_predicted = (16 * 0.01**2 / 20.0) ** 0.25\nratio_predicted = 2.125"}),
}
