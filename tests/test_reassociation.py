"""Global re-association of the curve points' t inside the solve (issue 16, item 1).

The scene: two cylinders with skew axes crossing at 65° (R 40 and R 24, axes 6 mm apart, the small
one piercing the big one), two cameras with f 2800 px about 1.1 m away. The closed-form start gives
the points near where an intersection loop's visible and hidden halves cross in the image a t on
the wrong half; Gauss-Newton refines t only locally, so without re-association the noise-free
solve stops at a false minimum (cost 24.6 px², not 0).
"""
from __future__ import annotations

import numpy as np
import pytest

from lp.curves import CircleCurve
from lp.kernels import present_function
from lp.observations import CurvePoints
from lp.problem import Problem, SolveOptions
from lp.scene import load_scene
from lp.sim.cases import SKEW_CYLINDERS_SCENE as SKEW_SCENE
from lp.sim.curves import camera_variables, stereo_cameras
from lp.variables import CircleVar

from stats import chi2_band, sidak



@pytest.fixture(scope="module")
def skew_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("skew") / "skew.toml"
    path.write_text(SKEW_SCENE)
    return path


def _relative_errors(sol, truth, size=100.0):
    """Largest relative error of every free presented parameter: lengths relative to
    max(|value|, size), the others to max(|value|, 1)."""
    worst = 0.0
    for v in sol.analyzed.vars:
        if v not in truth or not any(sol.analyzed.free_col[sol.analyzed.full_index(v)] >= 0):
            continue
        names, units, est, C, _ = sol.presented(v)
        ref = np.asarray(present_function(v, v.chart(sol.values[v]))(truth[v])[0]).reshape(-1)
        sd = np.sqrt(np.clip(np.diag(C), 0, None))
        floor = np.array([size if u == "mm" else 1.0 for u in units])
        rel = (np.abs(est - ref) / np.maximum(np.abs(ref), floor))[sd > 0]
        worst = max(worst, float(rel.max(initial=0.0)))
    return worst


def test_noise_free_solve_without_reassociation_ends_in_a_false_minimum(skew_path):
    """The trap is real: with t refined only locally (max_reassociations = 0) the solve stops with a
    cost far from zero on noise-free points."""
    sc = load_scene(skew_path, {"sigma_px": 0.0})
    sol = sc.problem().analyze().solve(sc.initial_values(), SolveOptions(max_reassociations=0, xtol=1e-10))
    assert sol.cost > 1.0, sol.cost
    assert _relative_errors(sol, sc.truth()) > 1e-5


def test_noise_free_solve_with_reassociation_reaches_the_truth(skew_path):
    """With the default (re-association before convergence is declared) the same start reaches the
    truth to round-off, and the log says how many points moved."""
    sc = load_scene(skew_path, {"sigma_px": 0.0})
    sol = sc.problem().analyze().solve(sc.initial_values(), SolveOptions(xtol=1e-10))
    assert sol.converged, sol.message
    assert sol.cost < 1e-12, sol.cost
    assert _relative_errors(sol, sc.truth()) < 1e-9
    assert sum(line.reassociated for line in sol.log) > 0


def test_monte_carlo_every_trial_sigma0_within_its_chi2_range(skew_path):
    """50 noisy trials (σ 0.3 px) from the same start: every trial's vᵀPv within the χ²(dof) band.
    False-failure probability 1e-5 for an honest adjustment (Šidák over the 50 trials); a trial left
    in the false minimum has vᵀPv several hundred above the band."""
    from lp.sim.montecarlo import renoised

    base = load_scene(skew_path, {"sigma_px": 0.0})
    problem0 = base.problem()
    alpha = sidak(1e-5, 50)
    bad = []
    for k in range(50):
        rng = np.random.default_rng(4000 + k)
        obs = [renoised(o, rng, 0.3) for o in problem0.observations]
        an = Problem(obs, problem0.priors, fixed=problem0.fixed, equal=problem0.equal).analyze()
        sol = an.solve(base.initial_values())
        lo, hi = chi2_band(an.dof, alpha)
        if not (sol.converged and lo < sol.cost < hi):
            bad.append((4000 + k, sol.converged, round(sol.cost, 1), round(lo, 1), round(hi, 1)))
    assert not bad, bad


def _circle_problem(n=200, seed=3):
    cams = stereo_cameras(target=[0, 0, 0], distance=500, convergence_deg=30, f_px=1600, width=1024, height=1024)
    views, values = camera_variables(cams)
    rim = CircleVar("rim")
    values[rim] = CircleVar.value_from(center=[0, 0, 0], normal=[0.2, 0.1, 1], radius=60)
    rng = np.random.default_rng(seed)
    obs, t_true = [], []
    for cam, view in zip(cams, views):
        t = np.sort(rng.uniform(-np.pi, np.pi, n))
        P = CircleCurve(rim).points([values[rim]], t)
        obs.append(CurvePoints(view, CircleCurve(rim), cam.project(P) + rng.normal(0, 0.3, (n, 2)), 0.3))
        t_true.append(t)
    an = Problem(obs, fixed=[v.intrinsics for v in views] + [v.pose for v in views]).analyze()
    return an, values, obs, t_true


def test_points_on_the_far_side_of_a_circle_move_back_and_points_at_home_stay():
    an, values, obs, t_true = _circle_problem()
    lat = {o: t[:, None].copy() for o, t in zip(obs, t_true)}
    # at their own t: nothing moves, also with the globals moved by round-off
    assert an.reassociate(values, lat)[1] == 0
    nudged = values.copy()
    rim = obs[0].curve.vars[0]
    nudged[rim] = values[rim] * (1 + 1e-13)
    assert an.reassociate(nudged, lat)[1] == 0
    # 20 points of each view put on the opposite side of the circle: exactly those move, back home
    wrong = {o: t[:, None].copy() for o, t in zip(obs, t_true)}
    picked = np.arange(0, 200, 10)
    for o in obs:
        wrong[o][picked, 0] += np.pi
    new, moved = an.reassociate(values, wrong)
    assert moved == 2 * len(picked)
    for o, t in zip(obs, t_true):
        d = np.angle(np.exp(1j * (new[o][:, 0] - t)))
        assert np.abs(d).max() < 0.01  # within a sample's parabola of the true t (σ 0.3 px on R ≈ 190 px)
