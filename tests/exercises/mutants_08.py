"""Exercise 08: other correct answers, and plausible mistakes each check must reject.

The build question (Q2, npg_tests) is graded by behaviour on hidden LQR tasks, so its correct
alternatives differ in structure (GPOMDP with the per-step Fisher; REINFORCE with the trajectory
Fisher and loops; the eNAC regression, which gives F̂⁻¹ĝ without forming F̂ for the solve) and its
mistakes are the ones of the issue: the ½ of the KL, F not inverted, the KL not re-checked after
backtracking, no square root, a mis-normalised Fisher.
"""

# -- correct alternatives --------------------------------------------------------------------------
_FISHER_BLOCKS = '''
def gaussian_fisher(theta, state_mean, state_var):
    # mean block: E[φφᵀ]/σ² with φ = (x, 1); log-σ block: Var[(u − μ)²/σ²] = E[z⁴] − 1 = 2
    sigma2 = np.exp(theta[2]) ** 2
    phi_moments = np.array([[state_var + state_mean ** 2, state_mean], [state_mean, 1.0]])
    F = np.zeros((3, 3))
    F[:2, :2] = phi_moments / sigma2
    F[2, 2] = 3.0 - 1.0
    return F
'''

# REINFORCE on whole returns with a per-component constant baseline, the trajectory Fisher from the
# summed scores, python loops over the steps, a Cholesky solve, a while-loop line search
_NPG_REINFORCE_TRAJECTORY = '''
def npg_step(env, theta, batch, epsilon, shrink=0.8, max_trials=30):
    from scipy.linalg import cho_factor, cho_solve
    X, U, r = np.asarray(batch["states"], float), np.asarray(batch["actions"], float), np.asarray(batch["rewards"], float)
    N, H, n = X.shape
    m = U.shape[2]
    W = np.asarray(env["W"], float)
    W_inv = np.linalg.inv(W)
    theta = np.asarray(theta, float)
    Theta = theta.reshape(m, n)
    psi = np.zeros((N, m, n))
    for k in range(H):
        resid = U[:, k] - X[:, k] @ Theta.T                       # (N, m)
        psi += (resid @ W_inv)[:, :, None] * X[:, k, None, :]
    psi = psi.reshape(N, m * n)
    R = r.sum(axis=1)
    b = (psi ** 2 * R[:, None]).sum(0) / (psi ** 2).sum(0)
    g = (psi * (R[:, None] - b)).mean(axis=0)
    F = psi.T @ psi / N                                           # trajectory Fisher
    d = cho_solve(cho_factor(F), g)
    alpha, trials = np.sqrt(2 * epsilon / (g @ d)), 0
    while trials < max_trials:
        trials += 1
        kl = 0.0
        for k in range(H):
            dmu = X[:, k] @ (alpha * d).reshape(m, n).T
            kl += 0.5 * np.sum(dmu * np.linalg.solve(W, dmu.T).T) / N
        if kl <= epsilon:
            return {"gradient": g, "direction": d, "step": alpha, "theta": theta + alpha * d, "kl": kl, "trials": trials}
        alpha *= shrink
    return {"gradient": g, "direction": d, "step": 0.0, "theta": theta, "kl": 0.0, "trials": trials}
'''

# eNAC (Peters & Schaal 2008): regress the returns on [ψ, 1, quadratic features of x₀]; the slope is
# F̂⁻¹ĝ_b exactly (F̂ = ⟨ψψᵀ⟩, ĝ_b the gradient with the fitted baseline); the sampled KL as the exact
# quadratic form of the state Fisher Σ_k x_k x_kᵀ ⊗ W⁻¹ (a Gaussian's KL is quadratic in the mean)
_NPG_ENAC = '''
def npg_step(env, theta, batch, epsilon, shrink=0.8, max_trials=30):
    X, U, r = (np.asarray(batch[k], dtype=float) for k in ("states", "actions", "rewards"))
    N, H, n = X.shape
    m = U.shape[2]
    W_inv = np.linalg.inv(np.asarray(env["W"], dtype=float))
    theta = np.asarray(theta, dtype=float)
    eps_u = U - np.einsum("nti,ji->ntj", X, theta.reshape(m, n))
    psi = np.einsum("ntj,jl,nti->nli", eps_u, W_inv, X).reshape(N, m * n)
    x0 = X[:, 0]
    iu = np.triu_indices(n)
    design = np.concatenate([psi, np.ones((N, 1)), x0, x0[:, iu[0]] * x0[:, iu[1]]], axis=1)
    R = r.sum(axis=1)
    coef = np.linalg.lstsq(design, R, rcond=None)[0]
    d = coef[: m * n]
    baseline = design[:, m * n:] @ coef[m * n:]
    g = psi.T @ (R - baseline) / N
    F_states = np.kron(W_inv, np.einsum("nti,ntj->ij", X, X) / N)   # row-major vec(Θ): W⁻¹ ⊗ Σ x xᵀ
    step = np.sqrt(2 * epsilon / (g @ d))
    for trial in range(1, max_trials + 1):
        kl = 0.5 * (step * d) @ F_states @ (step * d)
        if kl <= epsilon:
            return {"gradient": g, "direction": d, "step": step, "theta": theta + step * d, "kl": kl, "trials": trial}
        step = step * shrink
    return {"gradient": g, "direction": d, "step": 0.0, "theta": theta, "kl": 0.0, "trials": max_trials}
'''

_BOUNCE_LOOP = '''
theta, thetas = 0.0, [0.0]
for _ in range(40):                                # the iteration is cheap arithmetic: step σ√(2ε) towards c
    theta += 0.5 * np.sqrt(2 * 0.03) * np.sign(1.0 - theta)
    thetas.append(theta)
thetas = np.array(thetas)
predictions = {"step_length": 0.5 * np.sqrt(0.06), "plateau_gap": float(np.mean((thetas[20:40] - 1.0) ** 2))}
'''

CORRECT = {
    "Fisher blocks, REINFORCE with the trajectory Fisher and loops, the bounce iterated": {
        "fisher_answer": _FISHER_BLOCKS,
        "npg_answer": _NPG_REINFORCE_TRAJECTORY,
        "bounce_answer": _BOUNCE_LOOP,
    },
    "eNAC regression with a start-state critic and the state Fisher's quadratic KL": {
        "npg_answer": _NPG_ENAC,
    },
}

# -- plausible mistakes -----------------------------------------------------------------------------
_NPG = '''
def npg_step(env, theta, batch, epsilon, shrink=0.8, max_trials=30):
    X, U, r = (np.asarray(batch[k], dtype=float) for k in ("states", "actions", "rewards"))
    N, H, n = X.shape
    m = U.shape[2]
    W_inv = np.linalg.inv(np.asarray(env["W"], dtype=float))
    theta = np.asarray(theta, dtype=float)
    Theta = theta.reshape(m, n)
    s = np.einsum("ntj,jl,nti->ntli", U - X @ Theta.T, W_inv, X).reshape(N, H, m * n)
    C = np.cumsum(s, axis=1)
    b = (C**2 * r[..., None]).mean(0) / (C**2).mean(0)
    g = np.einsum("ntk,ntk->k", C, r[..., None] - b) / N
    F = np.einsum("ntk,ntl->kl", s, s) / N
    d = np.linalg.solve(F, g)

    def sampled_kl(new):
        dmu = X @ (new.reshape(m, n) - Theta).T
        return 0.5 * np.einsum("nti,ij,ntj->", dmu, W_inv, dmu) / N

    step = np.sqrt(2 * epsilon / (g @ d))
    for trial in range(1, max_trials + 1):
        kl = sampled_kl(theta + step * d)
        if kl <= epsilon:
            return {"gradient": g, "direction": d, "step": step, "theta": theta + step * d, "kl": kl, "trials": trial}
        step *= shrink
    return {"gradient": g, "direction": d, "step": 0.0, "theta": theta, "kl": 0.0, "trials": max_trials}
'''


def _npg(old, new):
    assert old in _NPG, old
    return {"npg_answer": _NPG.replace(old, new)}


_FISHER = _FISHER_BLOCKS


def _fisher(old, new):
    assert old in _FISHER, old
    return {"fisher_answer": _FISHER.replace(old, new)}


WRONG = {
    "the ½ missing in the sampled KL": ("npg_tests", _npg(
        'return 0.5 * np.einsum("nti,ij,ntj->", dmu, W_inv, dmu) / N', 'return np.einsum("nti,ij,ntj->", dmu, W_inv, dmu) / N')),
    "the ½ missing in the step length (√(ε/gᵀd))": ("npg_tests", _npg(
        "step = np.sqrt(2 * epsilon / (g @ d))", "step = np.sqrt(epsilon / (g @ d))")),
    "the step length without the square root": ("npg_tests", _npg(
        "step = np.sqrt(2 * epsilon / (g @ d))", "step = 2 * epsilon / (g @ d)")),
    "F not inverted: the vanilla step": ("npg_tests", _npg("d = np.linalg.solve(F, g)", "d = g")),
    "the KL not re-checked after backtracking": ("npg_tests", _npg(
        "        if kl <= epsilon:\n",
        "        if kl > epsilon:                                  # shrink once, accept without looking again\n"
        "            step *= shrink\n"
        "            kl = sampled_kl(theta + step * d)\n"
        "        if True:\n")),
    "the KL's quadratic model instead of the sampled KL": ("npg_tests", _npg(
        "kl = sampled_kl(theta + step * d)", "kl = 0.5 * (step * d) @ F @ (step * d)")),
    "the Fisher summed over the roll-outs (no 1/N)": ("npg_tests", _npg(
        'F = np.einsum("ntk,ntl->kl", s, s) / N', 'F = np.einsum("ntk,ntl->kl", s, s)')),
    "the Fisher normalised by N·H": ("npg_tests", _npg(
        'F = np.einsum("ntk,ntl->kl", s, s) / N', 'F = np.einsum("ntk,ntl->kl", s, s) / (N * H)')),
    "the Fisher from one roll-out's outer product": ("npg_tests", _npg(
        'F = np.einsum("ntk,ntl->kl", s, s) / N', 'F = np.outer(s[0].sum(0), s[0].sum(0)) + 1e-8 * np.eye(m * n)')),
    "the Euclidean step length √(2ε/dᵀd)": ("npg_tests", _npg(
        "step = np.sqrt(2 * epsilon / (g @ d))", "step = np.sqrt(2 * epsilon / (d @ d))")),
    "E[x] squared instead of E[x²] (no state variance)": ("fisher_tests", _fisher(
        "state_var + state_mean ** 2", "state_mean ** 2")),
    "Var[x] instead of E[x²]": ("fisher_tests", _fisher("state_var + state_mean ** 2", "state_var")),
    "the log-σ entry E[z⁴] instead of E[(z² − 1)²]": ("fisher_tests", _fisher("F[2, 2] = 3.0 - 1.0", "F[2, 2] = 3.0")),
    "σ instead of σ² in the mean block": ("fisher_tests", _fisher("sigma2 = np.exp(theta[2]) ** 2", "sigma2 = np.exp(theta[2])")),
    "the bounce with the transcript's KL (no ½)": ("bounce_tests", {"bounce_answer": _BOUNCE_LOOP.replace("np.sqrt(2 * 0.03)", "np.sqrt(0.03)").replace("np.sqrt(0.06)", "np.sqrt(0.03)")}),
    "the plateau at the far side only": ("bounce_tests", {"bounce_answer": '''
delta = 0.5 * np.sqrt(0.06)
k = int(1.0 // delta)
predictions = {"step_length": delta, "plateau_gap": ((k + 1) * delta - 1.0) ** 2}
'''}),
    "converged: no plateau": ("bounce_tests", {"bounce_answer": '''
predictions = {"step_length": 0.5 * np.sqrt(0.06), "plateau_gap": 0.0}
'''}),
}
