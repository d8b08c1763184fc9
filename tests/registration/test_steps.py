"""The step objects and the loop of register() (Lecture §2.2–2.4): options belong to their method,
one line-search vocabulary, the history holds every iterate, and a loop written out in numpy gives
the same iterates as register() to round-off."""

import numpy as np
import pytest

from course.registration import ICP, SDM, Ellipsoid, GaussNewton, Gradient, Newton, PointCloudTarget, register
from course.registration.convergence import linear_rate
from course.registration.gradient import motion_matrix, objective_gradient, steepest_descent_direction
from course.registration.icp import best_rigid_motion, predicted_gradient_rate, predicted_icp_rate
from course.registration.motion import make_transform, transform_points, twist_exp
from course.registration.newton import point_to_plane_system, solve_observable
from course.registration.problems import misaligned
from course.registration.steps import METHODS, STEPS, make_step

E = Ellipsoid((1.0, 0.7, 0.45))


@pytest.fixture(scope="module")
def problem():
    return misaligned(E, n=300, angle_deg=5.0, shift=0.03, seed=11)


def test_options_of_another_method_are_refused_by_name(problem):
    with pytest.raises(TypeError) as err:
        register(problem.source, E, "icp", clamp=False, second_order=True, step_control="wolfe", motion="first")
    msg = str(err.value)
    for text in ("clamp, motion, second_order, step_control", "clamp is an option of SDM",
                 "motion is an option of GaussNewton, SDM, Newton", "step_control is now line_search",
                 "Options of ICP: line_search, rank_tolerance, closed_form"):
        assert text in msg, msg
    with pytest.raises(TypeError, match="no option.*bogus"):
        register(problem.source, E, "sdm", bogus=1)
    with pytest.raises(TypeError, match=r"go to the step object itself, e.g. SDM\(clamp=...\)"):
        register(problem.source, E, SDM(), clamp=False)


def test_every_method_and_alias_makes_its_step():
    assert set(STEPS) == {"icp", "gradient", "gauss-newton", "sdm", "newton"}
    for alias, name in METHODS.items():
        assert make_step(alias).name == name and make_step(alias.upper()).name == name
    assert make_step("point-to-plane") == GaussNewton() and make_step("exact-newton") == Newton()
    assert Gradient(line_search="none").step == 0.5  # linearised ICP by default
    assert SDM(clamp=False).options() == ("line_search", "rank_tolerance", "motion", "clamp", "second_order")
    with pytest.raises(ValueError, match="step is the fixed step of line_search='none'"):
        Gradient(step=0.3)  # with the default Wolfe search
    with pytest.raises(ValueError, match="step must be a positive finite number"):
        Gradient(line_search="none", step=float("nan"))
    with pytest.raises(ValueError, match="clamp must be True or False"):
        SDM(clamp="no")
    with pytest.raises(ValueError, match="closed_form must be one of 'svd', 'quaternion'"):
        ICP(closed_form="horn")


def test_a_step_object_is_a_method(problem):
    a = register(problem.source, E, SDM(clamp=False), max_iterations=6, tolerance=0.0)
    b = register(problem.source, E, "sdm", clamp=False, max_iterations=6, tolerance=0.0)
    assert a.step == b.step == SDM(clamp=False) and a.method == "sdm"
    assert np.array_equal(a.transformation, b.transformation)


def test_fixed_step_gradient_loop_in_numpy_gives_the_same_iterates(problem):
    """Lecture §2.2 written out: x = T p, foot points, D = −M⁻¹∇F, T ← exp(sD) T."""
    s, p = 0.35, problem.source
    r = register(p, E, "gradient", line_search="none", step=s, max_iterations=8, tolerance=0.0)
    T = np.eye(4)
    for k in range(9):
        assert np.allclose(r.history.transformation[k], T, rtol=0, atol=1e-13), k
        x = transform_points(T, p)
        D = steepest_descent_direction(motion_matrix(x), objective_gradient(x, E.closest_point(x).point))
        T = twist_exp(s * D) @ T
    assert r.history.step_length[1:] == [s] * 8


def test_icp_and_gauss_newton_loops_in_numpy_give_the_same_iterates(problem):
    p = problem.source
    ricp = register(p, E, "icp", max_iterations=5, tolerance=0.0)
    rgn = register(p, E, "gauss-newton", max_iterations=5, tolerance=0.0)
    Ti, Tg = np.eye(4), np.eye(4)
    for k in range(6):
        assert np.allclose(ricp.history.transformation[k], Ti, rtol=0, atol=1e-13), k
        assert np.allclose(rgn.history.transformation[k], Tg, rtol=0, atol=1e-12), k
        x = transform_points(Ti, p)
        Ti = make_transform(*best_rigid_motion(x, E.closest_point(x).point)) @ Ti
        x = transform_points(Tg, p)
        fp = E.closest_point(x)
        H, b = point_to_plane_system(x, fp.normal, fp.distance)
        Tg = twist_exp(solve_observable(H, b, motion_matrix(x)).step) @ Tg


def test_fixed_step_gradient_converges_at_the_predicted_linear_rate():
    """e_{k+1} ≈ (I − 2s M⁻¹H) e_k: the rate is max |1 − 2sλ| (s = ½ is ICP's 1 − λ_min)."""
    p = misaligned(E, n=400, angle_deg=3.0, shift=0.02, seed=0)
    normals = E.closest_point(p.points).normal
    assert predicted_gradient_rate(p.points, normals, 0.5) == pytest.approx(predicted_icp_rate(p.points, normals))
    for s in (0.25, 0.5):
        predicted = predicted_gradient_rate(p.points, normals, s)
        r = register(p.source, E, "gradient", line_search="none", step=s, max_iterations=100, tolerance=0.0,
                     true_transformation=p.transformation)
        observed = linear_rate(r.history.pose_error(), 80, 100)
        assert abs((1 - observed) - (1 - predicted)) < 0.1 * (1 - predicted), (s, observed, predicted)


@pytest.mark.parametrize("method", ["icp", "gradient", "gauss-newton", "sdm", "newton"])
@pytest.mark.parametrize("line_search", ["none", "armijo", "wolfe"])
def test_every_method_takes_every_line_search(method, line_search):
    p = misaligned(E, n=150, angle_deg=8.0, shift=0.05, seed=2)
    n_iter = 30 if method in ("icp", "gradient") else 8
    r = register(p.source, E, method, line_search=line_search, max_iterations=n_iter, tolerance=0.0,
                 true_transformation=p.transformation)
    assert r.history.rotation_error_deg[-1] < 0.5 * r.history.rotation_error_deg[0]
    assert r.nfev == sum(r.history.nfev)
    if line_search != "none":
        assert np.all(np.diff(r.history.objective) <= 1e-12 * r.history.objective[0])  # monotone
        assert r.nfev > r.nit + 1  # trial steps cost correspondence searches
    else:
        assert r.nfev == r.nit + 1


def test_point_cloud_targets_without_normals_estimate_them_on_demand():
    S = Ellipsoid((1.0, 0.7, 0.45))
    rng = np.random.default_rng(4)
    dense = S.sample(40000, rng)
    p = misaligned(S, n=1500, angle_deg=6.0, shift=0.02, seed=5)
    r = register(p.source, PointCloudTarget(dense), "gauss-newton", max_iterations=15,
                 true_transformation=p.transformation)
    assert r.history.rotation_error_deg[-1] < 0.1 and r.fitness == 1.0


def test_a_new_method_is_a_subclass(problem):
    """Levenberg-style damping of Gauss–Newton in a dozen lines: (H + μ M) C = −b."""
    from dataclasses import dataclass
    from typing import ClassVar

    from course.registration import Step
    from course.registration.gradient import motion_matrix as metric

    @dataclass(frozen=True, kw_only=True)
    class Damped(Step):
        name: ClassVar[str] = "damped"
        needs: ClassVar[str] = "normals"
        residual: ClassVar[str] = "plane"
        damping: float = 0.1

        def twist(self, corr):
            H, b = point_to_plane_system(corr.x, corr.normal, corr.distance)
            return -np.linalg.solve(H + self.damping * metric(corr.x), b)

    assert Damped.options() == ("line_search", "rank_tolerance", "damping")
    r = register(problem.source, E, Damped(damping=0.01), max_iterations=30, true_transformation=problem.transformation)
    assert r.success and r.method == "damped" and r.history.rotation_error_deg[-1] < 1e-8
