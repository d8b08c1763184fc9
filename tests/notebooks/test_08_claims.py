"""Every number notebook 08 quotes, against independent truth: the LQR's closed forms (optimal gain,
gradient, Fisher matrix), the Bernoulli KL's Taylor expansion, fitted orders (cubic KL error, the
N^{-1/2} Monte Carlo rate, of eNAC too), predictions made in the notebook and orderings. The last test checks that
no recorded claim goes untested."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import scipy.special

from course.policy_gradient import comparison as C
from course.policy_gradient import lqr
from course.policy_gradient.finite_differences import central_differences
from course.policy_gradient.policies import LogisticPolicy

ROOT = Path(__file__).resolve().parents[2]

LECTURE = "notebooks/08_natural_gradient.ipynb"
SOLUTION = "solutions/08_natural_gradient.ipynb"
EPS = 0.2            # the KL bound of Sections 4-5, as the notebook states it


# -- §1 the KL's quadratic model --------------------------------------------------------------------
def test_the_bernoulli_kl_has_the_cubic_term_the_prediction_uses():
    # independent of the notebook: KL(σ(z) ‖ σ(z+Δ)) − ½A''Δ² → ⅙A'''Δ³ with A = log(1+eᶻ)
    pol = LogisticPolicy(1, bias=False)
    z, delta = 0.9, 1e-3
    kl = float(pol.kl(np.array([z]), np.array([z + delta]), np.array([[1.0]]))[0])
    s = scipy.special.expit(z)
    cubic = (kl - 0.5 * s * (1 - s) * delta**2) / delta**3
    assert cubic == pytest.approx(s * (1 - s) * (1 - 2 * s) / 6, rel=1e-2)


def test_the_kl_is_quadratic_only_to_second_order(lecture):
    assert lecture["kl_ratio_small"] == pytest.approx(1.0, abs=1e-3)
    assert lecture["kl_ratio_large"] - 1 > 0.05                       # it IS an approximation
    assert lecture["kl_error_order"] == pytest.approx(3.0, abs=0.1)   # fitted order of the error
    assert lecture["kl_cubic_measured"] == pytest.approx(lecture["kl_cubic_predicted"], rel=0.02)
    assert abs(lecture["kl_cubic_predicted"]) > 1e-3                  # the cubic term does not vanish here


def test_the_gaussian_kl_is_exactly_quadratic(lecture):
    assert lecture["gauss_kl_rel_error"] < 1e-9


# -- §2 the estimates in the Fisher metric ------------------------------------------------------------
def test_the_fisher_angle_is_invariant_and_the_euclidean_one_is_not(lecture):
    assert lecture["f_angle_param_gap"] < 1e-8
    assert lecture["euclid_param_gap"] > 10
    # closed form: at θ = 0 the original LQR has F ≈ cI (κ < 1.05), so there the Euclidean angle is nearly the Fisher angle
    F = lqr.fisher_matrix(lqr.default_lqr(), np.zeros(2))
    assert np.linalg.cond(F) < 1.05
    assert lecture["euclid_angle_original"] == pytest.approx(lecture["f_angle_median"], abs=0.5)
    # the re-scaled units' Euclidean angle understates the small-N error
    assert lecture["euclid_angle_rescaled"][0] < 0.5 * lecture["f_angle_median"][0]
    assert np.linalg.cond(lqr.fisher_matrix(lqr.ill_conditioned_lqr(), np.zeros(2))) > 100


def test_the_error_in_the_fisher_metric_falls_at_the_monte_carlo_rate(lecture):
    rms, ns = np.array(lecture["f_error_rms"]), np.array(lecture["ng_roll_outs"])
    assert ns.tolist() == [10, 30, 100, 300, 1000, 3000]
    big = ns >= 100
    slope = np.polyfit(np.log(ns[big]), np.log(rms[big]), 1)[0]
    assert lecture["f_error_slope"] == pytest.approx(slope, abs=1e-9)
    assert lecture["f_error_slope"] == pytest.approx(-0.5, abs=0.15)
    assert rms[-1] < rms[0] / 5
    angles = lecture["f_angle_median"]
    assert max(angles[-2:]) < angles[0] / 5


def test_the_kl_normalised_improvement_is_the_fisher_cosine(lecture):
    imp = lecture["kl_improvement_median"]
    assert all(v > 0.95 for v, n in zip(imp, lecture["ng_roll_outs"]) if n >= 100)
    assert imp[-1] > imp[0]
    assert lecture["improvement_vs_cos"] < 0.02                 # first-order theory, ε = 1e-3


@pytest.mark.parametrize("units", ["rescaled", "original"])
def test_the_vanilla_gradients_worth_matches_the_closed_form(lecture, units):
    task = lqr.ill_conditioned_lqr() if units == "rescaled" else lqr.default_lqr()
    g, F = lqr.return_gradient(task, np.zeros(2)), lqr.fisher_matrix(task, np.zeros(2))
    cos_f = g @ g / np.sqrt((g @ F @ g) * (g @ np.linalg.solve(F, g)))
    assert lecture[f"vanilla_improvement_{units}"] == pytest.approx(cos_f, abs=0.01)


def test_the_vanilla_gradients_worth_depends_on_the_units(lecture):
    assert abs(lecture["vanilla_improvement_rescaled"] - lecture["vanilla_improvement_original"]) > 0.01


# -- §3 damping and the singular softmax Fisher ------------------------------------------------------
def test_damping_interpolates_between_natural_and_vanilla(lecture):
    assert lecture["damping_small_angle"] < 0.1
    assert lecture["damping_large_angle"] < 0.1


def test_the_softmax_fisher_is_singular_and_the_logistic_one_is_not(lecture):
    assert lecture["softmax_eig_ratio"] < 1e-12
    assert lecture["logistic_eig_ratio"] > 1e-6


# -- §4 the bounce and the KL line search --------------------------------------------------------------
def test_the_kl_line_search_converges_to_the_closed_form_optimum(lecture):
    task = lqr.default_lqr()
    assert np.allclose(lecture["exact_ls_theta"], lqr.optimal_theta(task), atol=1e-3)
    J_star = lqr.optimal_return(task)
    gap = (J_star - lqr.expected_return(task, np.array(lecture["exact_ls_theta"]))) / abs(J_star)
    assert lecture["exact_ls_final_gap"] == pytest.approx(gap, rel=1e-6, abs=1e-14)
    assert lecture["exact_ls_final_gap"] < 1e-8


def test_the_fixed_kl_step_bounces(lecture):
    assert lecture["exact_fixed_kl_min"] == pytest.approx(EPS, rel=1e-9)    # every step has KL ε
    assert lecture["exact_fixed_floor"] > 1e-5
    assert lecture["exact_fixed_floor"] > 1e3 * lecture["exact_ls_final_gap"]


def test_with_samples_the_line_search_keeps_the_kl_but_not_below_the_noise_floor(lecture):
    assert lecture["sampled_ls_max_kl"] <= EPS                  # every accepted step's sampled KL ≤ ε
    assert lecture["sampled_fixed_max_kl"] > EPS
    for rule in ("fixed", "ls"):
        assert lecture[f"sampled_{rule}_floor"] > 10 * lecture["exact_fixed_floor"]   # the noise floor dominates
    assert lecture["sampled_ls_floor"] > 0.5 * lecture["sampled_fixed_floor"]
    # four times the roll-outs: the floor is set by the step's KL, not by N
    assert 0.5 < lecture["sampled_ls_floor_400"] / lecture["sampled_ls_floor"] < 2
    # near θ* the estimated direction is mostly noise: far worse than the same N gives at θ = 0 (Section 2)
    assert lecture["floor_direction_angle"] > 30
    assert lecture["floor_direction_angle"] > 3 * lecture["f_angle_median"][lecture["ng_roll_outs"].index(100)]


# -- §5 the loop -------------------------------------------------------------------------------------------
def test_the_loop_gives_the_librarys_iterates(lecture):
    assert lecture["loop_vs_library"] < 1e-10


# -- §6 episodic Natural Actor-Critic -----------------------------------------------------------------------
THETA_E = np.array([-0.4, -1.2])


def _closed_form_natural_gradient():
    task = lqr.default_lqr()
    return np.linalg.solve(lqr.fisher_matrix(task, THETA_E, "trajectory"), lqr.return_gradient(task, THETA_E))


def test_the_regression_written_out_is_the_librarys_and_solves_the_normal_equations(lecture):
    assert lecture["enac_hand_vs_library"] < 1e-10
    assert lecture["enac_normal_equations"] < 1e-10         # F̂ w = ĝ_b, Step 5 of the derivation


def test_enac_gives_the_closed_form_natural_gradient_at_1000_roll_outs(lecture):
    w = _closed_form_natural_gradient()
    d = np.array(lecture["enac_direction_1000"])
    rel = np.linalg.norm(d - w) / np.linalg.norm(w)
    assert lecture["enac_rel_error_1000"] == pytest.approx(rel, rel=1e-9)
    assert rel < 0.05                                       # issue 9: within 5 % at N = 1000
    ns = lecture["enac_roll_outs"]
    assert ns == [30, 100, 300, 1000]
    i = ns.index(1000)
    assert lecture["enac_critic_rms"][i] < 0.05             # RMS over 20 seeds
    assert lecture["enac_critic_worst_1000"] < 0.05         # and every seed


def test_enac_error_falls_at_the_monte_carlo_rate(lecture):
    rms, ns = np.array(lecture["enac_critic_rms"]), np.array(lecture["enac_roll_outs"])
    dof = ns - (2 + 1 + 5)        # residual degrees of freedom: w (K = 2), J, v (5 quadratic features of x₀)
    assert lecture["enac_critic_slope"] == pytest.approx(np.polyfit(np.log(dof), np.log(rms), 1)[0], abs=1e-9)
    assert lecture["enac_critic_slope"] == pytest.approx(-0.5, abs=0.15)


def test_the_critic_not_the_regression_makes_enac_accurate(lecture):
    i = lecture["enac_roll_outs"].index(1000)
    critic = lecture["enac_critic_rms"][i]
    assert lecture["enac_constant_rms_1000"] > 10 * critic
    assert lecture["npg_rms_1000"] > 10 * critic
    assert lecture["enac_constant_rms_1000"] > lecture["npg_rms_1000"]   # "worse than F̂⁻¹ĝ" without the critic


# -- §7 the comparison (the benchmark's results file) ---------------------------------------------------------
ORDER = ("well", "ill", "cartpole", "swingup", "throw")   # the benchmark's tasks; the file holds those it has run


@pytest.fixture(scope="module")
def stored():
    return json.loads(C.RESULTS_FILE.read_text())


def _benchmark():
    spec = importlib.util.spec_from_file_location("pg_comparison_benchmark", ROOT / "benchmarks" / "policy_gradient_comparison.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _reached_by_hand(entry, run):
    """The reach criterion from the raw scores, written again: "first" — the first evaluation ≥ target
    within the budget; "hold" — the first evaluation from which every evaluation in the next hold × budget
    stays ≥ target, the window ending within the run."""
    steps, scores = np.array(run["env_steps"], dtype=float), np.array(run["scores"], dtype=float)
    budget = entry["budget"] * (entry["rollout_steps"] or 1)
    ok = scores >= entry["target"]
    if entry["criterion"] == "first":
        hits = [s for s, good in zip(steps, ok) if good and s <= budget]
        return hits[0] if hits else None
    window = entry["hold"] * budget
    for i in range(len(steps)):
        if ok[i] and steps[i] + window <= steps[-1] + 1e-9 and all(ok[j] for j in range(len(steps)) if steps[i] <= steps[j] <= steps[i] + window):
            return steps[i]
    return None


def test_the_comparison_protocol_is_fair(lecture, stored):
    assert set(stored) == set(ORDER)
    edges, widened = [], 0
    for key, entry in stored.items():
        seeds = None
        for m, d in entry["methods"].items():
            p = d["protocol"]
            assert not p["quick"] and len(p["seeds"]) >= 10 and not set(p["seeds"]) & set(p["tuning_seeds"]), (key, m)
            assert p["tuning_seeds"] == [100, 101] and p["extend"] == 2
            assert [r["seed"] for r in d["runs"]] == p["seeds"]
            seeds = seeds or p["seeds"]
            assert p["seeds"] == seeds                                   # every method on the same seeds
            tried = [t["hyper"] for t in d["tuning"]]
            assert d["hyper"] in tried                                   # the tuned value is one that was tried
            best = min(d["tuning"], key=lambda t: (float(t["reach"]), -float(t["final"])))
            assert best["hyper"] == d["hyper"]                           # ... and the best of them
            # the values tried: the starting grid, and beyond each edge at most `extend` more (comparison.tune)
            for h, start in p["grids"][m].items():
                values = sorted({t[h] for t in tried})
                assert set(start) <= set(values)
                assert sum(v < min(start) for v in values) <= 2 and sum(v > max(start) for v in values) <= 2
            widened += any(len({t[h] for t in tried}) > len(start) for h, start in p["grids"][m].items())
            at_edge = [h for h in p["grids"][m] if len({t[h] for t in tried}) > 1
                       and d["hyper"][h] in (min(t[h] for t in tried), max(t[h] for t in tried))]
            if at_edge:
                edges.append([key, m])
        assert set(entry["methods"]) == set(C.METHODS)
    assert lecture["cmp_tuned_at_edge"] == edges == []                  # "no tuned value is still at an edge"
    # vanilla's step, on which the LQR verdicts rest, is inside the values tried
    assert ["well", "vanilla"] not in edges and ["ill", "vanilla"] not in edges
    assert lecture["cmp_widened"] == widened


@pytest.mark.parametrize("key, method, seed", [("ill", "NPG", 3), ("well", "vanilla", 0), ("swingup", "vanilla", 1),
                                              ("throw", "eNAC", 2)])
def test_stored_runs_reproduce_exactly(stored, key, method, seed):
    """Determinism is the provenance: the stored curve is what comparison.run_method gives today."""
    make, _ = _benchmark().TASKS[key]
    d = stored[key]["methods"][method]
    run = C.run_method(make(False), method, d["hyper"], seed)
    ref = next(r for r in d["runs"] if r["seed"] == seed)
    np.testing.assert_array_equal(run.env_steps, np.array(ref["env_steps"], dtype=float))
    np.testing.assert_array_equal(run.scores, np.array(ref["scores"], dtype=float))


def test_the_verdict_counts_and_medians(lecture, stored):
    assert set(lecture["cmp_reached"]) == set(stored)
    for key in lecture["cmp_reached"]:
        entry = stored[key]
        for m, d in entry["methods"].items():
            reached = [_reached_by_hand(entry, r) for r in d["runs"]]
            assert reached == [r["reached"] for r in d["runs"]]
            n = sum(r is not None for r in reached)
            assert lecture["cmp_reached"][key][m] == n
            units = np.array([np.inf if r is None else r / (entry["rollout_steps"] or 1) for r in reached])
            med = float(np.median(units))                                 # ∞ when a middle seed did not reach it
            assert lecture["cmp_reach_median"][key][m] == (med if np.isinf(med) else pytest.approx(med, rel=1e-12))
    assert lecture["cmp_seeds"] == list(range(10)) and lecture["cmp_tuning_seeds"] == [100, 101]


def test_the_lqr_condition_numbers(lecture):
    # independent: the Hessian by central differences of the closed-form gradient (the library's helper),
    # the generalised eigenvalues of (-∇²J, F) by scipy
    for key, task in (("well", lqr.default_lqr()), ("ill", lqr.ill_conditioned_lqr())):
        if key not in lecture["cmp_kappa"]:
            continue
        th = np.zeros(2)
        H = central_differences(lambda t: lqr.return_gradient(task, t), th, 1e-6)
        H = -0.5 * (H + H.T)
        ev = np.linalg.eigvalsh(H)
        gev = scipy.linalg.eigh(H, lqr.fisher_matrix(task, th, "trajectory"), eigvals_only=True)
        assert lecture["cmp_kappa"][key]["H"] == pytest.approx(ev[-1] / ev[0], rel=1e-4)
        assert lecture["cmp_kappa"][key]["FinvH"] == pytest.approx(gev[-1] / gev[0], rel=1e-4)


def test_the_swing_up_is_learned_by_at_least_eight_seeds_of_one_method(lecture, stored):
    best, n = lecture["cmp_swingup_best"]
    assert n >= 8 and n == max(lecture["cmp_reached"]["swingup"].values())
    assert lecture["cmp_reached"]["swingup"][best] == n
    assert stored["swingup"]["target"] == lecture["cmp_swingup_target"] == 0.9
    r = lecture["cmp_reached"]["swingup"]
    assert min(r["finite differences"], r["random search"], r["vanilla"]) >= 8   # "by FD, random search and vanilla alike"
    assert r["NPG"] < n and r["eNAC"] == 0                                       # "NPG on fewer seeds and eNAC on none"
    # NPG's tuning: the quoted table is the stored one, and its best two KL bounds nearly tie on the tuning seeds
    tuning = stored["swingup"]["methods"]["NPG"]["tuning"]
    assert lecture["cmp_swingup_npg_tuning"] == [[t["hyper"]["epsilon"], float(t["final"])] for t in tuning]
    assert all(np.isinf(float(t["reach"])) for t in tuning)                     # no bound reached it on both tuning seeds
    finals = sorted((f for _, f in lecture["cmp_swingup_npg_tuning"]), reverse=True)
    assert finals[0] - finals[1] <= 0.05                                          # "a near tie"


def test_throw_is_learned_and_the_natural_gradient_does_not_win_it(lecture, stored):
    r = lecture["cmp_reached"]["throw"]
    best, n = lecture["cmp_throw_best"]
    assert n == r[best] == max(r.values()) and best == "vanilla" and n >= 8     # vanilla GPOMDP, nearly every seed
    assert r["NPG"] < n and r["eNAC"] < n                                         # the natural gradient on fewer
    assert r["eNAC"] >= r["NPG"]                                                  # one step per roll-out: eNAC no worse
    assert r["finite differences"] == 0
    assert stored["throw"]["rollout_steps"] == 1 and stored["throw"]["batch"] == 24   # "the same 24 scores"
    assert stored["swingup"]["rollout_steps"] == 200 and stored["swingup"]["batch"] == 12   # "200 steps, 12 roll-outs"
    assert stored["well"]["rollout_steps"] == 20                                  # "the LQR's 20-step episodes"


def test_enacs_direction_on_cartpole_is_noise_and_the_gradient_factor_is_why(lecture):
    # the notebook's medians are the function's (seed 0); the ordering the verdict states holds on another seed too
    assert C.cartpole_task().batch == 20                                          # "one batch of 20 roll-outs"
    for seed, quoted in ((0, lecture["cmp_cartpole_cosines"]), (5, None)):
        cos = {k: float(np.median(v)) for k, v in C.direction_cosines(C.cartpole_task(), n_reference=4000, n_repeats=40, seed=seed).items()}
        if quoted is not None:
            assert quoted == pytest.approx(cos, rel=1e-12)
        assert cos["NPG"] > 0.25                                                  # NPG's direction points the right way
        assert abs(cos["eNAC"]) < 0.15                                            # eNAC's is uncorrelated with it
        assert cos["eNAC's Fisher, GPOMDP's gradient"] > cos["eNAC"] + 0.1        # swapping in GPOMDP's gradient helps:
        assert cos["eNAC's Fisher, GPOMDP's gradient"] > 0.4 * cos["NPG"]         # "recovers much of NPG's cosine"
        assert cos["per-step Fisher, eNAC's gradient"] < 0.5 * cos["NPG"]         # the per-step Fisher "recovers little"


def test_the_lqr_speedups_from_the_raw_runs(lecture, stored):
    for key in lecture["cmp_speedup"]:
        entry = stored[key]
        med = {m: float(np.median([np.inf if r["reached"] is None else r["reached"] / entry["rollout_steps"] for r in d["runs"]]))
               for m, d in entry["methods"].items()}
        # quoted where the natural gradient's median seed reached the gap
        assert set(lecture["cmp_speedup"][key]) == {f"vanilla/{m}" for m in ("NPG", "eNAC") if np.isfinite(med[m])}
        for pair, ratio in lecture["cmp_speedup"][key].items():
            slow, fast = pair.split("/")
            # a slow median that never reached is replaced by the budget (a lower bound)
            expect = (entry["budget"] if np.isinf(med[slow]) else med[slow]) / med[fast]
            assert ratio == pytest.approx(expect, rel=1e-9)


def test_the_lqr_final_gaps_from_the_raw_runs(lecture, stored):
    for key, row in lecture["cmp_final_gap"].items():
        for m, gap in row.items():
            finals = [-float(r["scores"][-1]) for r in stored[key]["methods"][m]["runs"]]
            assert gap == pytest.approx(float(np.median(finals)), rel=1e-12) if np.isfinite(gap) else np.isinf(np.median(finals))


def test_the_natural_gradients_curvature_does_not_see_the_rescaling(lecture):
    k = lecture["cmp_kappa"]
    assert k["ill"]["FinvH"] == pytest.approx(k["well"]["FinvH"], rel=1e-3)   # invariance: F and ∇²J pick up the same S
    assert k["ill"]["H"] > 100 * k["ill"]["FinvH"] and k["ill"]["H"] > 100 * k["well"]["H"]


def test_on_the_ill_conditioned_lqr_only_the_natural_gradient_reaches_the_gap(lecture, stored):
    r = lecture["cmp_reached"]["ill"]
    assert r["NPG"] >= 6 and r["eNAC"] >= 6                                    # "only NPG and eNAC reach it" (most seeds)
    assert r["vanilla"] == r["finite differences"] == r["random search"] == 0
    gap = lecture["cmp_final_gap"]["ill"]["vanilla"]
    assert 0.01 < gap < 1                                                      # stalled above 1 %, not diverged
    assert all(np.isfinite(float(x["scores"][-1])) for x in stored["ill"]["methods"]["vanilla"]["runs"])
    # the stability limit: the tuned α is the largest of the grid that does not diverge; twice it diverges
    table = {a: float(f) for a, f in lecture["cmp_ill_vanilla_tuning"]}
    alpha = stored["ill"]["methods"]["vanilla"]["hyper"]["alpha"]
    assert np.isfinite(table[alpha]) and table[2 * alpha] == -np.inf
    assert lecture["cmp_speedup"]["ill"]["vanilla/NPG"] == pytest.approx(stored["ill"]["budget"] / lecture["cmp_reach_median"]["ill"]["NPG"])


def test_on_the_well_conditioned_lqr_vanilla_is_at_least_as_good(lecture):
    k, r, med, gap = lecture["cmp_kappa"]["well"], lecture["cmp_reached"]["well"], lecture["cmp_reach_median"]["well"], lecture["cmp_final_gap"]
    assert k["H"] == pytest.approx(k["FinvH"], rel=0.05)                      # "nearly equal": nothing to correct
    assert r["vanilla"] == 10 and r["NPG"] < 10 and r["eNAC"] < 10            # every seed; the natural ones on fewer
    assert med["vanilla"] < med["NPG"] and med["vanilla"] < med["eNAC"]       # and later
    for key in ("well", "ill"):               # FD on no seed, random search on at most a few; median final gaps above 1 %
        assert lecture["cmp_reached"][key]["finite differences"] == 0 and lecture["cmp_reached"][key]["random search"] <= 2
        assert gap[key]["finite differences"] > 0.01 and gap[key]["random search"] > 0.01
        assert lecture["cmp_reached"][key]["eNAC"] >= lecture["cmp_reached"][key]["NPG"]   # eNAC as often as NPG on the LQR
    assert lecture["cmp_reached"]["ill"]["random search"] == 0


def test_the_cartpole_guess_rate_reproduces(lecture):
    # the same 100 random gains, evaluated again on CartPole's 100 fixed greedy episodes
    task = C.cartpole_task()
    guesses = np.random.default_rng(7).standard_normal((100, task.policy.n_params))
    rate = np.mean([task.evaluate(th) >= 475 for th in guesses])
    assert lecture["cmp_cartpole_guess_rate"] == rate == 0.0                   # "no random gain solves it outright"


def test_on_cartpole_random_search_is_as_good_as_anything(lecture):
    r, med = lecture["cmp_reached"]["cartpole"], lecture["cmp_reach_median"]["cartpole"]
    assert r["random search"] >= 8 and med["random search"] == min(med.values())   # nearly every seed, smallest median
    assert r["finite differences"] >= 8                                            # nearly every seed too
    assert 4 <= r["NPG"] <= 6 and r["vanilla"] <= 2 and r["eNAC"] <= 2             # about half; hardly any
    assert r["NPG"] > r["vanilla"]                                                  # "more seeds than vanilla"


def test_every_lecture_claim_is_tested(lecture):
    tested = {
        "kl_ratio_small", "kl_ratio_large", "kl_error_order", "kl_cubic_measured", "kl_cubic_predicted",
        "gauss_kl_rel_error", "ng_roll_outs", "euclid_angle_rescaled", "euclid_angle_original", "euclid_param_gap",
        "f_angle_median", "f_angle_param_gap", "f_error_rms", "f_error_slope", "kl_improvement_median",
        "improvement_vs_cos", "vanilla_improvement_rescaled", "vanilla_improvement_original", "damping_small_angle",
        "damping_large_angle", "softmax_eig_ratio", "logistic_eig_ratio", "exact_fixed_floor", "exact_fixed_kl_min",
        "exact_ls_final_gap", "exact_ls_theta", "sampled_fixed_floor", "sampled_ls_floor", "sampled_fixed_max_kl",
        "sampled_ls_max_kl", "sampled_ls_floor_400", "floor_direction_angle",
        "loop_vs_library", "enac_hand_vs_library", "enac_normal_equations", "enac_direction_1000",
        "enac_rel_error_1000", "enac_roll_outs", "enac_critic_rms", "enac_critic_worst_1000", "enac_critic_slope",
        "enac_constant_rms_1000", "npg_rms_1000",
        "cmp_seeds", "cmp_tuning_seeds", "cmp_reached", "cmp_reach_median", "cmp_speedup", "cmp_kappa", "cmp_final_gap", "cmp_ill_vanilla_tuning", "cmp_tuned_at_edge",
        "cmp_widened", "cmp_cartpole_guess_rate", "cmp_cartpole_cosines", "cmp_swingup_target", "cmp_swingup_best",
        "cmp_swingup_npg_tuning", "cmp_throw_best",
    }
    assert set(lecture) == tested


# -- the exercise's "See it work" (solutions/08) ------------------------------------------------------------
def test_the_students_npg_step_keeps_the_kl_and_learns(solution):
    run = solution["your_npg_run"]
    task = lqr.default_lqr()
    j_star = lqr.optimal_return(task)
    start_gap = (j_star - lqr.expected_return(task, np.zeros(2))) / abs(j_star)
    assert run["max_kl"] <= EPS                       # every accepted step's sampled KL ≤ ε = 0.2
    assert run["final_gap"] < start_gap / 10          # 25 iterations of 100 roll-outs from θ = 0
    assert run["backtracked"] >= 1                    # the model's step overshot the sampled KL at least once


def test_the_fixed_kl_step_bounces_where_the_student_predicts(solution):
    b = solution["bounce_measured"]
    delta = 0.5 * np.sqrt(2 * 0.03)                   # σ√(2ε): the step of Q3, whatever θ
    low = 1.0 - np.floor(1.0 / delta) * delta         # the 2-cycle kδ ↔ (k + 1)δ around c = 1
    assert b["step_length"] == pytest.approx(delta, rel=1e-12)
    assert np.allclose(b["late_step_lengths"], delta, rtol=1e-9)       # the steps never shrink
    assert b["plateau_gap"] == pytest.approx((low**2 + (delta - low) ** 2) / 2, rel=1e-9)
    assert b["predicted_step_length"] == pytest.approx(b["step_length"], rel=1e-9)
    assert b["predicted_plateau_gap"] == pytest.approx(b["plateau_gap"], rel=1e-6)


def test_every_solution_claim_is_tested(solution):
    assert set(solution) == {"your_npg_run", "bounce_measured"}
