"""Robust estimation: IRLS (Huber, Tukey) and Baarda data snooping on gross outliers."""
import numpy as np
import pytest

from lp.observations import CurvePoints
from lp.problem import Problem
from lp.robust import Huber, Tukey, baarda_critical, solve_robust
from lp.sim.curves import lines_and_circles

from stats import assert_sigma0


def _contaminate(obs, ref, cams, rng, fraction=0.10):
    """Move a fraction of each batch's points by 5-20 px ACROSS their curve's image (a displacement
    along the curve is no error: the point is still on the curve); returns the batches and masks."""
    out, masks = [], []
    cam_of = {c.name: c for c in cams}
    for o in obs:
        q = o.q.copy()
        m = rng.random(o.n) < fraction
        t = ref.latents[o][:, 0]
        vals = [ref.values[v] for v in o.curve.vars]
        cam = cam_of[o.view.name]
        tangent = cam.project(o.curve.points(vals, t + 1e-4)) - cam.project(o.curve.points(vals, t - 1e-4))
        normal = np.c_[-tangent[:, 1], tangent[:, 0]] / np.linalg.norm(tangent, axis=1)[:, None]
        size = rng.uniform(5, 20, o.n) * rng.choice([-1, 1], o.n)
        q[m] += size[m, None] * normal[m]
        out.append(CurvePoints(o.view, o.curve, q, 0.3, label=o.label))
        masks.append(m)
    return out, masks


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(21)
    cams, views, curves, truth, clean = lines_and_circles(rng, sigma=0.3, n=150)
    fixed = [v.intrinsics for v in views] + [v.pose for v in views]
    ref = Problem(clean, fixed=fixed).analyze().solve(truth)
    dirty, masks = _contaminate(clean, ref, cams, rng)
    return truth, clean, dirty, masks, fixed, curves


def test_snooping_finds_the_outliers_and_keeps_the_inliers(scene):
    truth, clean, dirty, masks, fixed, curves = scene
    ref = Problem(clean, fixed=fixed).analyze().solve(truth)
    an = Problem(dirty, fixed=fixed).analyze()
    sol = solve_robust(an, truth, estimator=Tukey(), snooping=True)
    flagged = {(id(r.observation), r.row) for r in sol.rejected}
    truth_out = {(id(o), i) for o, m in zip(dirty, masks) for i in np.flatnonzero(m)}
    n_in = sum(o.n for o in dirty) - len(truth_out)
    detected = len(flagged & truth_out) / len(truth_out)
    false_alarm = len(flagged - truth_out) / n_in
    # misses: each outlier is ≥ 5 px = 16.7 σ against Baarda's 3.29: false-failure probability < 1e-9
    assert detected >= 0.95, detected
    # false alarms ~ Binomial(1620 inliers, 0.002) (Baarda's α0 = 0.1 %, doubled for swamping): 17 or
    # more (1 %) has probability 6e-8
    assert false_alarm < 0.01, false_alarm
    # the robust solution is within 2σ of the clean one, for every free parameter: the two share 90 %
    # of the points, their difference has an SD of 0.33 σ, 2 σ is 6 SDs (false-failure probability < 1e-7)
    for v in [c.vars[0] for c in curves]:
        n1, u1, p1, C1, _ = ref.presented(v)
        n2, u2, p2, C2, _ = sol.presented(v)
        assert np.all(np.abs(p2 - p1) < 2 * np.sqrt(np.diag(C1))), v.label
    # honest σ0 from the inliers: close to 1, and the redundancy excludes the rejected points
    # false-failure probability 4e-6 (χ²(dof) band; the false alarms removed shrink σ0 negligibly)
    assert_sigma0(sol.sigma0, sol.dof, 4e-6)
    assert sol.dof == ref.dof - len(flagged)


def test_huber_reduces_the_damage_of_outliers(scene):
    truth, clean, dirty, masks, fixed, curves = scene
    ref = Problem(clean, fixed=fixed).analyze().solve(truth)
    plain = Problem(dirty, fixed=fixed).analyze().solve(truth)
    an = Problem(dirty, fixed=fixed).analyze()
    hub = solve_robust(an, truth, estimator=Huber(), snooping=False)
    hole = curves[4].vars[0]
    r_ref, r_plain, r_hub = (s.presented(hole)[2][-1] for s in (ref, plain, hub))
    assert abs(r_hub - r_ref) < abs(r_plain - r_ref)


def test_rejected_rows_are_reported_with_their_prediction_test(scene):
    truth, clean, dirty, masks, fixed, curves = scene
    an = Problem(dirty, fixed=fixed).analyze()
    sol = solve_robust(an, truth, estimator=Tukey(), snooping=True)
    st = sol.observation_statistics()
    rej = st["weight"] == 0
    assert rej.sum() == len(sol.rejected)
    # every row is a curve point: one tested component, along the normal
    assert np.all(st["redund"][rej, 0] == 0) and np.all(np.isnan(st["redund"][:, 1]))
    # the gross errors stand out in the test against the inlier solution
    assert np.median(np.abs(st["w"][rej, 0])) > 10 * baarda_critical() / 3.29


def test_report_lists_the_rejected_observations(scene):
    truth, clean, dirty, masks, fixed, curves = scene
    sol = solve_robust(Problem(dirty, fixed=fixed).analyze(), truth, estimator=Tukey())
    rep = sol.report(truth=truth)
    assert "[[Rejected observations" in rep.to_text()
    d = rep.to_dict()
    assert len(d["rejected"]) == len(sol.rejected) and d["rejected"][0]["reason"]
    assert d["dof"] == sol.dof
