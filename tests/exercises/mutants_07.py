"""Exercise 07: other correct answers, and plausible mistakes each check must reject.

The build question (Q3, train_tests) is graded by behaviour on hidden LQR tasks, so its correct
alternatives differ in structure and in their random numbers, and its mistakes are the ones that
make the estimate biased, mis-scaled or pointed the wrong way.
"""

# -- correct alternatives --------------------------------------------------------------------------
_SCORE_LOOP = '''
def trajectory_score(theta, states, actions):
    total = np.zeros(len(theta))
    for x, a in zip(states, actions):
        z = float(np.dot(theta, x))
        # d/dθ log σ(z) = (1 − σ(z)) x,  d/dθ log(1 − σ(z)) = −σ(z) x
        total += (1 - 1 / (1 + np.exp(-z))) * x if a == 1 else -(1 / (1 + np.exp(-z))) * x
    return total
'''

_BASELINES_LSTSQ = '''
def optimal_baselines(scores, returns):
    # each b_h is a weighted least-squares fit of a constant to R with weights s_h²
    s, R = np.asarray(scores, float), np.asarray(returns, float)
    per = np.array([np.linalg.lstsq(np.abs(s[:, [h]]), np.abs(s[:, h]) * R, rcond=None)[0][0] for h in range(s.shape[1])])
    w = np.sqrt(np.einsum("nk,nk->n", s, s))
    one = np.linalg.lstsq(w[:, None], w * R, rcond=None)[0][0]
    return {"per_component": per, "scalar": one}
'''

# reward-to-go form, a loop over time, the batch's mean reward-to-go as a per-step baseline
_TRAIN_REWARD_TO_GO = '''
def train_gpomdp(env, theta0, steps, n_rollouts, seed):
    rng = np.random.default_rng(seed)
    W_inv = np.linalg.inv(np.atleast_2d(env["W"]))
    theta = np.array(theta0, dtype=float)
    thetas = [theta.copy()]
    for alpha in steps:
        batch = simulate(env, theta, n_rollouts, rng)
        X, U, r = batch["states"], batch["actions"], batch["rewards"]
        N, H, n = X.shape
        m = U.shape[2]
        Theta = theta.reshape(m, n)
        G, running = np.zeros((N, H)), np.zeros(N)
        for t in reversed(range(H)):                  # G_t = Σ_{l≥t} γ^l r_l
            running = running + env["gamma"] ** t * r[:, t]
            G[:, t] = running
        b = G.mean(axis=0)
        g = np.zeros((m, n))
        for t in range(H):
            score_t = ((U[:, t] - X[:, t] @ Theta.T) @ W_inv)[:, :, None] * X[:, t, None, :]   # (N, m, n)
            g += np.einsum("nmi,n->mi", score_t, G[:, t] - b[t])
        theta = theta + alpha * g.ravel() / N
        thetas.append(theta.copy())
    return {"thetas": np.array(thetas)}
'''

# cumulative-score form, the per-step mean reward as baseline, the log-likelihood of the Gaussian
# policy differentiated through the Cholesky factor of W (no explicit inverse)
_TRAIN_CUMULATIVE = '''
def train_gpomdp(env, theta0, steps, n_rollouts, seed):
    rng = np.random.default_rng(seed)
    L = np.linalg.cholesky(np.asarray(env["W"], dtype=float))
    theta = np.array(theta0, dtype=float)
    out = [theta]
    for h in range(len(steps)):
        data = simulate(env, theta, n_rollouts, rng)
        X, U, r = data["states"], data["actions"], data["rewards"]
        N, H, n = X.shape
        m = U.shape[-1]
        resid = U - np.einsum("ntj,ij->nti", X, theta.reshape(m, n))
        white = np.linalg.solve(L.T, np.linalg.solve(L, resid.reshape(-1, m).T)).T.reshape(N, H, m)   # W⁻¹(u − Θx)
        score = (white[..., :, None] * X[..., None, :]).reshape(N, H, m * n)
        cum = np.cumsum(score, axis=1)
        disc = r * np.power(env["gamma"], np.arange(H))[None, :]
        adv = disc - disc.mean(axis=0, keepdims=True)
        theta = theta + steps[h] * np.mean(np.sum(cum * adv[..., None], axis=1), axis=0)
        out.append(theta)
    return {"thetas": np.stack(out)}
'''

_GAP_RECURSION = '''
def expected_gap(n, step, curvature, noise_var, e0):
    v = e0 ** 2                                   # E[e_h²] by its recursion
    for _ in range(int(n)):
        v = (1 - step * curvature) ** 2 * v + step ** 2 * noise_var
    return 0.5 * curvature * v
'''

_RATIO_MONTE_CARLO_FREE = '''
# the moments written out: Var[s r] = E[s² r²] − (E[s r])², E[z^2k] = 1, 3, 15
sigma, d, r0 = 0.5, -1.0, 5.0
A, B, C = r0 - d * d, -2 * d * sigma, -sigma ** 2
def var_term(b):
    a = A - b
    return (a * a + 3 * B * B + 15 * C * C + 6 * a * C) / sigma ** 2 - (B / sigma) ** 2
b_star = A + 3 * C                                # E[s² r]/E[s²] = E[z² r]
predicted_variance_ratio = var_term(0.0) / var_term(b_star)
'''

_STEP_GRID = '''
a = np.linspace(1e-6, 1.9 / 12, 400_001)
q = (1 - 12 * a) ** 80
g = 6 * (q * 0.45 ** 2 + (1 - q) * a * 3 / (12 * (2 - 12 * a)))
predictions = {"best_step": float(a[g.argmin()]), "gap_at_best_step": float(g.min())}
'''

CORRECT = {
    "loops, weighted least squares, reward-to-go with a mean baseline, recursions, a grid": {
        "score_answer": _SCORE_LOOP,
        "baseline_answer": _BASELINES_LSTSQ,
        "train_answer": _TRAIN_REWARD_TO_GO,
        "gap_answer": _GAP_RECURSION,
        "ratio_answer": _RATIO_MONTE_CARLO_FREE,
        "step_answer": _STEP_GRID,
    },
    "cumulative scores with a per-step mean reward and a Cholesky solve": {
        "train_answer": _TRAIN_CUMULATIVE,
    },
}

# -- plausible mistakes -----------------------------------------------------------------------------
_TRAIN = '''
def train_gpomdp(env, theta0, steps, n_rollouts, seed):
    rng = np.random.default_rng(seed)
    W_inv, gamma = np.linalg.inv(np.asarray(env["W"], dtype=float)), env["gamma"]
    theta = np.array(theta0, dtype=float)
    thetas = [theta]
    for alpha in steps:
        batch = simulate(env, theta, n_rollouts, rng)
        X, U, r = batch["states"], batch["actions"], batch["rewards"]
        N, H, n = X.shape
        m = U.shape[2]
        eps = U - X @ theta.reshape(m, n).T
        scores = np.einsum("ntj,jl,nti->ntli", eps, W_inv, X).reshape(N, H, m * n)
        C, rho = np.cumsum(scores, axis=1), r * gamma ** np.arange(H)
        b = (C**2 * rho[..., None]).mean(0) / (C**2).mean(0)
        g = np.einsum("ntk,ntk->k", C, rho[..., None] - b) / N
        theta = theta + alpha * g
        thetas.append(theta)
    return {"thetas": np.array(thetas)}
'''


def _train(old, new):
    assert old in _TRAIN, old
    return ("train_tests", {"train_answer": _TRAIN.replace(old, new)})


def _to_go(old, new):
    assert old in _TRAIN_REWARD_TO_GO, old
    return ("train_tests", {"train_answer": _TRAIN_REWARD_TO_GO.replace(old, new)})


WRONG = {
    # Q1: the score
    "score: sign flipped, (σ − a) x": ("score_tests", {"score_answer": '''
def trajectory_score(theta, states, actions):
    p1 = 1 / (1 + np.exp(-states @ theta))
    return (p1 - actions) @ states
'''}),
    "score: only the a = 1 terms": ("score_tests", {"score_answer": '''
def trajectory_score(theta, states, actions):
    p1 = 1 / (1 + np.exp(-states @ theta))
    return (actions * (1 - p1)) @ states
'''}),
    "score: the last step only": ("score_tests", {"score_answer": '''
def trajectory_score(theta, states, actions):
    p1 = 1 / (1 + np.exp(-states[-1] @ theta))
    return (actions[-1] - p1) * states[-1]
'''}),
    "score: θᵀx in place of σ(θᵀx)": ("score_tests", {"score_answer": '''
def trajectory_score(theta, states, actions):
    return (actions - states @ theta) @ states
'''}),
    # Q2: the baselines
    "baselines: the mean return": ("baseline_tests", {"baseline_answer": '''
def optimal_baselines(scores, returns):
    return {"per_component": np.full(scores.shape[1], returns.mean()), "scalar": float(returns.mean())}
'''}),
    "baselines: weights not squared": ("baseline_tests", {"baseline_answer": '''
def optimal_baselines(scores, returns):
    s = np.abs(scores)
    return {"per_component": (s * returns[:, None]).sum(0) / s.sum(0), "scalar": float(s.sum(1) @ returns / s.sum())}
'''}),
    "baselines: the scalar as the mean of the per-component ones": ("baseline_tests", {"baseline_answer": '''
def optimal_baselines(scores, returns):
    per = (scores**2 * returns[:, None]).sum(0) / (scores**2).sum(0)
    return {"per_component": per, "scalar": float(per.mean())}
'''}),
    "baselines: one number for every component": ("baseline_tests", {"baseline_answer": '''
def optimal_baselines(scores, returns):
    one = float((scores**2).sum(1) @ returns / (scores**2).sum())
    return {"per_component": np.full(scores.shape[1], one), "scalar": one}
'''}),
    # Q3: the training loop
    "train: sign error (descent)": _train("theta = theta + alpha * g", "theta = theta - alpha * g"),
    "train: missing discount": _train("rho = np.cumsum(scores, axis=1), r * gamma ** np.arange(H)",
                                      "rho = np.cumsum(scores, axis=1), r"),
    "train: reward-to-go off by one (strictly later rewards)": _to_go(
        "            running = running + env[\"gamma\"] ** t * r[:, t]\n            G[:, t] = running",
        "            G[:, t] = running\n            running = running + env[\"gamma\"] ** t * r[:, t]"),
    "train: a baseline that depends on the action (the step's own reward)": _to_go(
        "g += np.einsum(\"nmi,n->mi\", score_t, G[:, t] - b[t])",
        "g += np.einsum(\"nmi,n->mi\", score_t, G[:, t] - env[\"gamma\"] ** t * r[:, t])"),
    "train: mean over steps instead of roll-outs": _train("g = np.einsum(\"ntk,ntk->k\", C, rho[..., None] - b) / N",
                                                          "g = np.einsum(\"ntk,ntk->k\", C, rho[..., None] - b) / (N * H)"),
    "train: sum over roll-outs instead of the mean": _train("g = np.einsum(\"ntk,ntk->k\", C, rho[..., None] - b) / N",
                                                            "g = np.einsum(\"ntk,ntk->k\", C, rho[..., None] - b)"),
    # Q4: the expected gap
    "gap: the ½ forgotten": ("gap_tests", {"gap_answer": '''
def expected_gap(n, step, curvature, noise_var, e0):
    q = (1 - step * curvature) ** (2 * n)
    return curvature * (q * e0**2 + (1 - q) * step * noise_var / (curvature * (2 - step * curvature)))
'''}),
    "gap: (1 − αc)^n, the mean's factor, for the second moment": ("gap_tests", {"gap_answer": '''
def expected_gap(n, step, curvature, noise_var, e0):
    q = (1 - step * curvature) ** n
    return 0.5 * curvature * (q * e0**2 + (1 - q) * step * noise_var / (curvature * (2 - step * curvature)))
'''}),
    "gap: the whole floor added from the first step": ("gap_tests", {"gap_answer": '''
def expected_gap(n, step, curvature, noise_var, e0):
    q = (1 - step * curvature) ** (2 * n)
    return 0.5 * curvature * (q * e0**2 + step * noise_var / (curvature * (2 - step * curvature)))
'''}),
    "gap: the small-step floor αs²/(2c)": ("gap_tests", {"gap_answer": '''
def expected_gap(n, step, curvature, noise_var, e0):
    q = (1 - step * curvature) ** (2 * n)
    return 0.5 * curvature * (q * e0**2 + (1 - q) * step * noise_var / (2 * curvature))
'''}),
    # Q5: the predicted variance reduction
    "ratio: the mean return as the baseline": ("ratio_tests", {"ratio_answer": '''
sigma, d, r0 = 0.5, -1.0, 5.0
A, B, C = r0 - d * d, -2 * d * sigma, -sigma ** 2
var = lambda a: (a * a + 3 * B * B + 15 * C * C + 6 * a * C) / sigma ** 2 - 4 * d * d
predicted_variance_ratio = var(A) / var(A - (A + C))
'''}),
    "ratio: second moments, (∇J)² not subtracted": ("ratio_tests", {"ratio_answer": '''
sigma, d, r0 = 0.5, -1.0, 5.0
A, B, C = r0 - d * d, -2 * d * sigma, -sigma ** 2
m2 = lambda a: (a * a + 3 * B * B + 15 * C * C + 6 * a * C) / sigma ** 2
predicted_variance_ratio = m2(A) / m2(-3 * C)
'''}),
    "ratio: upside down": ("ratio_tests", {"ratio_answer": "predicted_variance_ratio = 9.5 / 51.75\n"}),
    # Q6: the best constant step
    "step: the noise-free best step 1/c": ("step_tests", {"step_answer": '''
predictions = {"best_step": 1 / 12, "gap_at_best_step": 6 * (1 / 12) * 3 / (12 * (2 - 1))}
'''}),
    "step: minimised with (1 − αc)^n in the transient": ("step_tests", {"step_answer": '''
a = np.linspace(1e-6, 1.9 / 12, 400_001)
q = (1 - 12 * a) ** 40
g = 6 * (q * 0.45 ** 2 + (1 - q) * a * 3 / (12 * (2 - 12 * a)))
predictions = {"best_step": float(a[g.argmin()]), "gap_at_best_step": float(g.min())}
'''}),
}
