"""The comparison harness: equal budgets, the reach criteria, tuning on other seeds, robust quantiles."""

import numpy as np
import pytest

from course.policy_gradient import comparison as C
from course.policy_gradient import lqr

HYPERS = {"finite differences": {"alpha": 3e-3, "scale": 0.2}, "vanilla": {"alpha": 0.03}, "NPG": {"epsilon": 0.03},
          "eNAC": {"epsilon": 0.03}, "random search": {"alpha": 0.1, "exploration": 0.2}}


@pytest.fixture(scope="module")
def small():
    return C.lqr_task(lqr.default_lqr(), batch=40, n_iterations=12)


def test_every_method_gets_the_same_budget_and_evaluation(small):
    res = C.compare(small, seeds=[0, 1], hypers=HYPERS, n_points=7)
    budget = small.n_iterations * small.batch  # roll-outs
    jstar = lqr.optimal_return(lqr.default_lqr())
    for name, r in res.items():
        assert r.curves.shape == (2, 7) and r.grid[-1] <= budget
        for run in r.runs:
            used = run.env_steps[-1] / small.rollout_steps
            assert 0.8 * budget <= used <= budget, (name, used)  # FD/RS: 2I batches of ⌊batch/2I⌋ roll-outs
            # the score is the closed-form gap of the final iterate, the same function for every method
            assert run.final == pytest.approx(-(jstar - lqr.expected_return(lqr.default_lqr(), run.theta)) / abs(jstar))
        assert np.all(r.q25 <= r.median) and np.all(r.median <= r.q75)
        np.testing.assert_array_equal(r.curves[:, 0], small.evaluate(small.theta0))


def test_runs_are_deterministic_in_the_seed(small):
    a = C.run_method(small, "eNAC", HYPERS["eNAC"], 5)
    b = C.run_method(small, "eNAC", HYPERS["eNAC"], 5)
    c = C.run_method(small, "eNAC", HYPERS["eNAC"], 6)
    np.testing.assert_array_equal(a.scores, b.scores)
    assert not np.array_equal(a.scores, c.scores)


def test_parallel_runs_equal_serial_runs(small):
    jobs = [(small, "vanilla", {"alpha": 0.03}, s) for s in (0, 1, 2)]
    serial, parallel = C.run_all(jobs, 1), C.run_all(jobs, 2)
    for a, b in zip(serial, parallel):
        np.testing.assert_array_equal(a.scores, b.scores)


def test_a_diverging_step_is_scored_minus_infinity_and_tuning_avoids_it(small):
    run = C.run_method(small, "vanilla", {"alpha": 10.0}, 0)
    assert run.diverged and run.final == -np.inf and run.reached is None
    best, table = C.tune(small, "vanilla", {"alpha": [10.0, 0.03]}, seeds=[100])
    assert best == {"alpha": 0.03} and len(table) == 2
    with pytest.raises(ValueError, match="tuning seeds"):
        C.compare(small, seeds=[0, 1], grids={"vanilla": {"alpha": [0.03]}}, tuning_seeds=[1, 2], methods=["vanilla"])


def _fake_run(optimum):
    """run_method stand-in whose final score is a known unimodal function of log α and log scale."""
    def run(task, method, hyper, seed):
        loss = sum((np.log10(hyper[k]) - np.log10(optimum[k])) ** 2 for k in optimum)
        return C.Run(method, seed, dict(hyper), np.array([0.0, 1.0]), np.array([-9.0, -loss]), None, False, 0.0, np.zeros(1))
    return run


@pytest.mark.parametrize("grid, optimum, extend, best", [
    ({"alpha": [0.01, 0.03]}, {"alpha": 0.2}, 3, {"alpha": 0.27}),          # up twice, then 0.81 is worse: interior
    ({"alpha": [0.01, 0.03]}, {"alpha": 0.2}, 1, {"alpha": 0.09}),          # the limit: still at the edge
    ({"alpha": [0.1, 1.0]}, {"alpha": 0.002}, 3, {"alpha": 0.001}),         # downwards
    # two hyper-parameters: a coordinate search from the best, one edge at a time (0.5 is tried at α = 0.3 only)
    ({"alpha": [0.1, 0.3], "exploration": [1.0, 2.0]}, {"alpha": 1.0, "exploration": 0.5}, 2,
     {"alpha": 0.9, "exploration": 1.0}),
])
def test_tuning_extends_a_grid_whose_best_is_at_its_edge(monkeypatch, small, grid, optimum, extend, best):
    monkeypatch.setattr(C, "run_method", _fake_run(optimum))
    got, table = C.tune(small, "random search" if len(grid) == 2 else "vanilla", grid, seeds=[100, 101], extend=extend)
    assert got == pytest.approx(best)
    tried = C.searched_grid([h for h, _ in table])
    n_new = sum(len(v) for v in tried.values()) - sum(len(v) for v in grid.values())
    assert n_new <= 2 * extend * len(grid)
    assert (C.tuned_at_edge(tried, got) == []) == (extend >= 2)  # interior unless the extension limit was hit


def test_known_runs_are_not_run_again(monkeypatch, small):
    calls = []
    fake = _fake_run({"alpha": 0.03})
    monkeypatch.setattr(C, "run_method", lambda *job: calls.append(job[2:]) or fake(*job))
    stored = fake(small, "vanilla", {"alpha": 0.01}, 7)
    runs = C.run_all([(small, "vanilla", {"alpha": a}, 7) for a in (0.01, 0.03)], 1,
                     known=lambda job: stored if job[2] == {"alpha": 0.01} else None)
    assert runs[0] is stored and calls == [({"alpha": 0.03}, 7)]


def test_hold_and_first_criteria():
    steps = np.arange(0, 101.0) * 10
    scores = np.full(101, -1.0)
    scores[30:] = 1.0
    scores[50] = -1.0  # one bounce back
    # held for a quarter of the budget: the first start whose window [s, s + 250] avoids step 500
    assert C._reached(steps, scores, 0.0, 1000.0, 0.25) == 510.0
    assert C._reached(steps, scores, 0.0, 1000.0, 0.5) is None  # 510 + 500 > the end of the run
    assert C._reached(steps, np.full(101, 1.0), 0.0, 1000.0, 0.25) == 0.0


def test_quantiles_keep_infinities():
    np.testing.assert_array_equal(C.quantiles([1.0, 2.0, np.inf, np.inf], [25, 50, 75]), [1.75, np.inf, np.inf])
    np.testing.assert_array_equal(C.quantiles([-np.inf, -np.inf, 1.0, 2.0], [25, 50, 75]), [-np.inf, -np.inf, 1.25])
    assert C.quantiles([1.0, 2.0, 3.0, 4.0], 50) == 2.5


def test_speedup_reports_a_lower_bound_when_the_slow_method_never_reaches(small):
    res = C.compare(small, seeds=[0], hypers={"vanilla": {"alpha": 1e-6}, "NPG": {"epsilon": 0.03}},
                    methods=["vanilla", "NPG"])
    res["NPG"].runs[0].reached = 100.0 * small.rollout_steps  # as if NPG had reached at 100 roll-outs
    ratio, bound = C.speedup(res, "vanilla", "NPG")
    assert bound and ratio == pytest.approx(res["vanilla"].grid[-1] / 100.0)


@pytest.mark.parametrize("kwargs, match", [({"batch": 0}, "batch"), ({"batch": np.nan}, "batch"), ({"n_iterations": 0}, "n_iterations"),
                                           ({"n_iterations": 2.5}, "n_iterations"), ({"eval_every": 20}, "eval_every"),
                                           ({"target": np.nan}, "target"), ({"theta0": np.zeros(3)}, "theta0"),
                                           ({"theta0": np.array([np.nan, 0.0])}, "theta0")])
def test_bad_task_parameters_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        C.lqr_task(lqr.default_lqr(), **{"n_iterations": 10, **kwargs})


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda t: C.run_method(t, "Newton", {"alpha": 0.1}, 0), "method"),
        (lambda t: C.run_method(t, "vanilla", {}, 0), "missing"),
        (lambda t: C.run_method(t, "vanilla", {"alpha": 0.1, "epsilon": 0.1}, 0), "epsilon"),  # not vanilla's
        (lambda t: C.run_method(t, "NPG", {"alpha": 0.1}, 0), "epsilon"),
        (lambda t: C.run_method(t, "vanilla", {"alpha": np.nan}, 0), "step"),
        (lambda t: C.run_method(t, "vanilla", {"alpha": 0.1}, -1), "seed"),
        (lambda t: C.run_method(t, "vanilla", {"alpha": 0.1}, 1.5), "seed"),
        (lambda t: C.run_method(lqr.default_lqr(), "vanilla", {"alpha": 0.1}, 0), "ComparisonTask"),
        (lambda t: C.tune(t, "vanilla", {"alpha": []}, seeds=[100]), "grid"),
        (lambda t: C.tune(t, "vanilla", {"alpha": [0.1]}, seeds=[]), "seed"),
        (lambda t: C.compare(t, seeds=[], hypers=HYPERS), "seed"),
        (lambda t: C.compare(t, seeds=[0], hypers=HYPERS, methods=["vanilla", "SAC"]), "method"),
        (lambda t: C.compare(t, seeds=[0], hypers={}, methods=["vanilla"]), "vanilla"),
        (lambda t: C.compare(t, seeds=[0], hypers=HYPERS, n_points=1), "n_points"),
    ],
)
def test_bad_calls_are_refused(small, call, match):
    with pytest.raises(ValueError, match=match):
        call(small)


def test_fd_needs_a_batch_of_2k(small):
    import dataclasses

    tiny = dataclasses.replace(small, batch=3)
    with pytest.raises(ValueError, match="too small"):
        C.run_method(tiny, "finite differences", HYPERS["finite differences"], 0)


def test_results_file_round_trip_and_verdict(small, tmp_path):
    import json

    res = C.compare(small, seeds=[0, 1, 2], hypers=HYPERS, n_points=9)
    entry = C.results_to_json(small, res, {"seeds": [0, 1, 2]})
    path = tmp_path / "r.json"
    path.write_text(json.dumps({"small": entry}))
    entries, back = C.load_results(path)
    for m, r in res.items():
        b = back["small"][m]
        np.testing.assert_array_equal(b.curves, r.curves)      # ±∞ scores survive JSON (as strings)
        np.testing.assert_array_equal(b.grid, r.grid)
        np.testing.assert_array_equal(b.reached, r.reached)
        assert b.hyper == r.hyper and b.seeds == r.seeds
    v, w = C.verdict({"small": res}), C.verdict(back)
    assert json.dumps(v, default=str) == json.dumps(w, default=str)
    d = C.verdict({"small": res})["small"]
    for m, r in res.items():
        assert d["methods"][m]["reached"] == int(np.isfinite(r.reached).sum())
        assert d["methods"][m]["final_q"][1] == pytest.approx(np.median(r.finals))
    ranked = sorted(res, key=lambda m: (-d["methods"][m]["reached"], d["methods"][m]["reach_q"][1], -d["methods"][m]["final_q"][1]))
    assert d["best"] == ranked[0]
    assert d["speedup"]["vanilla/NPG"]["ratio"] == C.speedup(res, "vanilla", "NPG")[0] or np.isnan(d["speedup"]["vanilla/NPG"]["ratio"])
    table = C.verdict_table(entries, C.verdict(back))
    assert all(m in table for m in C.METHODS) and "seeds [0, 1, 2]" in table


def test_tuned_at_edge():
    assert C.tuned_at_edge({"alpha": [0.1, 0.3, 1.0], "scale": [0.2]}, {"alpha": 0.3, "scale": 0.2}) == []
    assert C.tuned_at_edge({"alpha": [0.1, 0.3, 1.0]}, {"alpha": 1.0}) == ["alpha"]


def test_lqr_conditioning_the_natural_gradient_sees_a_better_conditioned_curvature_at_the_optimum():
    c = C.lqr_conditioning(lqr.default_lqr())
    assert c["theta_star"]["kappa_FinvH"] < c["theta_star"]["kappa_H"] and c["theta0"]["kappa_H"] > 1


def test_direction_cosines_converge_to_the_closed_form_natural_gradient():
    # on the LQR every Fisher-times-gradient product of direction_cosines estimates F⁻¹∇J (closed form)
    task, theta = lqr.default_lqr(), np.array([-0.4, -1.2])
    ref = np.linalg.solve(lqr.fisher_matrix(task, theta, "trajectory"), lqr.return_gradient(task, theta))
    cos = C.direction_cosines(C.lqr_task(task), theta=theta, n_rollouts=3000, n_repeats=5, reference=ref)
    assert set(cos) == {"NPG", "eNAC", "per-step Fisher, eNAC's gradient", "eNAC's Fisher, GPOMDP's gradient"}
    for name, c in cos.items():
        assert c.shape == (5,) and np.median(c) > 0.97, (name, c)
    # and from a handful of roll-outs they are far from it: the cosines measure the estimate, not the reference
    few = C.direction_cosines(C.lqr_task(task), theta=theta, n_rollouts=12, n_repeats=20, reference=ref)
    assert np.median(few["eNAC's Fisher, GPOMDP's gradient"]) < np.median(cos["eNAC's Fisher, GPOMDP's gradient"])
    with pytest.raises(ValueError, match="n_rollouts"):
        C.direction_cosines(C.lqr_task(task), n_rollouts=1)
