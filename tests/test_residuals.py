"""One residual per curve point (issue 16, item 4): after its t is eliminated a curve point is tested
once, along its curve's image normal, with its own redundancy number and Baarda's w; control and
tie points keep their two components u and v."""
from __future__ import annotations

import numpy as np
import pytest

from lp.curves import CircleCurve, LineCurve
from lp.observations import ControlPoints, CurvePoints, TiePoints, ValuePrior
from lp.problem import Problem
from lp.report import REDUNDANCY_FLOOR
from lp.robust import row_statistics
from lp.sim.curves import camera_variables, curve_observations, lines_and_circles, stereo_cameras
from lp.variables import CircleVar, LineVar

from stats import bias_threshold


def _bundle(rng, sigma=0.4):
    """Two cameras (one pose and some intrinsics free), control points, tie points, a circle seen with
    anisotropic σ in one view, a line, and a prior on the circle's radius."""
    cams = stereo_cameras([0, 0, 0], 500, 40, 1400, 1280, 960)
    views, truth = camera_variables(cams)
    circ, line = CircleVar("rim"), LineVar("edge")
    truth[circ] = CircleVar.value_from([10, -5, 15], [0.1, -0.05, 1], 35)
    truth[line] = LineVar.value_from([0, 40, 0], [1, 0.3, 0.1])
    P = rng.uniform(-80, 80, size=(8, 3)) * [1, 1, 0.3]
    X = rng.uniform(-60, 60, size=(30, 3)) * [1, 1, 0.3]
    obs = [ControlPoints(v, P, c.project(P) + rng.normal(scale=sigma, size=(len(P), 2)), sigma,
                         label=f"control {v.name}") for v, c in zip(views, cams)]
    rows_v, rows_p, q = [], [], []
    for v, c in zip(views, cams):
        rows_v += [v] * len(X)
        rows_p += list(range(len(X)))
        q.append(c.project(X) + rng.normal(scale=sigma, size=(len(X), 2)))
    obs.append(TiePoints(rows_v, rows_p, np.vstack(q), sigma))
    obs += curve_observations(cams, views, [CircleCurve(circ)], truth, 60, sigma, rng)
    lc = LineCurve(line)
    obs += curve_observations(cams, views, [lc], truth, 40, sigma, rng, {lc: (-60.0, 60.0)})
    # the circle in the right view with an anisotropic covariance (σ 0.6 / 0.3 px, turned 30°)
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    R = np.array([[c, -s], [s, c]])
    cov = R @ np.diag([0.6 ** 2, 0.3 ** 2]) @ R.T
    right = [o for o in obs if isinstance(o, CurvePoints) and o.view is views[1] and isinstance(o.curve, CircleCurve)][0]
    obs[obs.index(right)] = CurvePoints(right.view, right.curve, right.q, cov, label="rim right (anisotropic)")
    fixed = [views[0].pose, views[1].intrinsics, (views[0].intrinsics, ("skew", "k2", "k3", "p1", "p2"))]
    priors = [ValuePrior(circ, "radius", 35.0, 0.05)]
    return cams, views, truth, obs, fixed, priors, circ, line


def _tangent_px(sol, o):
    """The image tangent dq/dt of each point of a curve batch at its adjusted t (central difference,
    the camera of the adjusted values)."""
    cam = o.view.camera(sol.values)
    vals = [sol.values[v] for v in o.curve.vars]
    t = sol.latents[o][:, 0]
    h = 1e-5
    return (cam.project(o.curve.points(vals, t + h)) - cam.project(o.curve.points(vals, t - h))) / (2 * h)


@pytest.fixture(scope="module")
def bundle():
    rng = np.random.default_rng(16)
    cams, views, truth, obs, fixed, priors, circ, line = _bundle(rng)
    an = Problem(obs, priors=priors, fixed=fixed).analyze()
    return cams, obs, an, an.solve(truth)


def test_redundancy_numbers_sum_to_the_redundancy(bundle):
    """Σ r over the tested components (one per curve point, two per control / tie point) and the
    priors is the redundancy of the adjustment; a curve point's r_n is its two rows' total (of the
    two rows' hat-matrix share, 1 + (1 − r_n), its t takes 1)."""
    cams, obs, an, sol = bundle
    st = sol.observation_statistics()
    curve = np.isfinite(st["normal"]).all(axis=1)
    assert curve.sum() > 150 and (~curve).sum() > 50
    assert np.all(np.isnan(st["redund"][curve, 1])) and np.all(np.isfinite(st["redund"][~curve]))
    assert np.all(np.isnan(st["w"][curve, 1]))
    total = np.nansum(st["redund"]) + sum(p["redundancy"] for p in sol.prior_statistics())
    assert total == pytest.approx(sol.dof, abs=1e-8)
    assert np.allclose(st["redund"][curve, 0], st["row_redund"][curve].sum(axis=1), atol=1e-10)
    assert np.all(st["redund"][~curve] == st["row_redund"][~curve])
    # the curve points' u and v rows taken one by one: some have almost no redundancy (the tangent
    # nearly along u or v), which is where the per-component w of before blew up
    assert st["row_redund"][curve].min() < 0.01 < st["redund"][curve, 0].min()


def test_the_sum_holds_with_rejected_and_downweighted_rows():
    rng = np.random.default_rng(61)
    cams, views, truth, obs, fixed, priors, circ, line = _bundle(rng)
    an = Problem(obs, priors=priors, fixed=fixed).analyze()
    curve = [o for o in obs if isinstance(o, CurvePoints)][0]
    ctrl = [o for o in obs if isinstance(o, ControlPoints)][0]
    wc = np.ones(curve.n)
    wc[[3, 7]] = 0.0
    wc[11] = 0.4
    an.set_weights(curve, wc)
    wp = np.ones(ctrl.n)
    wp[2] = 0.0
    an.set_weights(ctrl, wp)
    sol = an.solve(truth)
    st = sol.observation_statistics()
    total = np.nansum(st["redund"]) + sum(p["redundancy"] for p in sol.prior_statistics())
    assert total == pytest.approx(sol.dof, abs=1e-8)
    rejected = st["weight"] == 0
    assert rejected.sum() == 3 and np.all(np.nan_to_num(st["redund"][rejected]) == 0)
    assert np.all(np.isfinite(st["w"][rejected, 0]))  # their prediction test


def test_the_normal_is_across_the_curve_and_carries_the_residual(bundle):
    """The normal is a unit vector perpendicular to the image tangent (also with an anisotropic σ);
    with an isotropic σ the pixel residual lies along it at the solution (anisotropic: the residual is
    Σ⁻¹-orthogonal to the tangent); w_n = (v_n / σ_n) / √r_n with v_n = normal · residual."""
    cams, obs, an, sol = bundle
    st = sol.observation_statistics()
    start = 0
    for part, run, _ in an.parts:
        n = part.n
        sl = slice(start, start + n)
        start += n
        if not isinstance(part, CurvePoints):
            assert np.all(np.isnan(st["normal"][sl]))
            continue
        nrm, r = st["normal"][sl], st["r_px"][sl]
        tau = _tangent_px(sol, part)
        assert np.allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-12)
        assert np.abs(np.einsum("ni,ni->n", nrm, tau)).max() < 1e-6 * np.linalg.norm(tau, axis=1).min()
        vn = np.einsum("ni,ni->n", nrm, r)
        # converged t: what is left along the tangent (in the metric of the weights) is far below
        # the residual across it
        L = part.sqrt_info
        Lr, Lt = np.einsum("nij,nj->ni", L, r), np.einsum("nij,nj->ni", L, tau)
        along = np.einsum("ni,ni->n", Lt / np.linalg.norm(Lt, axis=1)[:, None], Lr)
        assert np.abs(along).max() < 1e-6 * np.abs(np.linalg.norm(Lr, axis=1)).max()
        w = vn / st["sigma"][sl] / np.sqrt(st["redund"][sl, 0])
        assert np.allclose(w, st["w"][sl, 0], rtol=1e-9, atol=1e-12)
        if part.label == "rim right (anisotropic)":
            # σ along the normal from the covariance: σ_n² = 1 / (nᵀ Σ⁻¹ n) along the direction whose
            # information row is ⟂ the tangent; it lies between the two principal σ's
            assert np.all((st["sigma"][sl] > 0.3 - 1e-12) & (st["sigma"][sl] < 0.6 + 1e-12))
            assert np.ptp(st["sigma"][sl]) > 0.05


def test_report_one_value_per_curve_point(bundle):
    cams, obs, an, sol = bundle
    rep = sol.report()
    one = rep.one_component
    kinds = set(rep.obs_kind[one])
    assert kinds == {"curve point"} and "curve point" not in set(rep.obs_kind[~one])
    assert rep.n_tests == int(one.sum()) + 2 * int((~one).sum())
    assert np.isfinite(rep.w_test).sum() == rep.n_tests == rep.tested_w().size  # the histogram's values
    d = rep.to_dict(n_residuals=2000, include_observations=True)
    assert d["schema_version"] == 2
    for item in d["largest_residuals"]:
        if item["kind"] == "curve point":
            assert item["components"] == ["n"] and len(item["w_test"]) == 1 and len(item["redundancy"]) == 1
            assert item["residual_n_px"] == pytest.approx(np.dot(item["normal"], item["residual_px"]))
        else:
            assert item["components"] == ["u", "v"] and item["normal"] is None and len(item["w_test"]) == 2
    assert {i["kind"] for i in d["largest_residuals"]} == {"curve point", "control point", "tie point"}
    assert d["observations"]["normal"][0] == [None, None]
    text = rep.to_text(n_residuals=30)
    assert "along its curve's image normal" in text
    html = rep.to_html()
    assert "along its curve&#x27;s image normal" in html


def test_a_component_below_the_floor_has_no_w_and_the_report_says_so():
    """A 3D line seen with two points in one view and five in the other: the two fit their image line
    exactly (redundancy 0), so they get no w; the report shows "—" and says why."""
    rng = np.random.default_rng(4)
    cams = stereo_cameras([0, 0, 0], 500, 40, 1400, 1280, 960)
    views, truth = camera_variables(cams)
    line = LineVar("edge")
    truth[line] = LineVar.value_from([0, 10, 0], [1, 0.3, 0.1])
    cv = LineCurve(line)
    obs = []
    for cam, view, n in zip(cams, views, (2, 5)):
        X = cv.points([truth[line]], np.linspace(-40, 40, n))
        obs.append(CurvePoints(view, cv, cam.project(X) + rng.normal(scale=0.3, size=(n, 2)), 0.3))
    fixed = [v.intrinsics for v in views] + [v.pose for v in views]
    sol = Problem(obs, fixed=fixed).analyze().solve(truth)
    st = sol.observation_statistics()
    assert sol.dof == 3
    assert np.all(st["redund"][:2, 0] < 1e-9) and np.all(np.isnan(st["w"][:2, 0]))
    assert np.all(st["redund"][2:, 0] > REDUNDANCY_FLOOR) and np.all(np.isfinite(st["w"][2:, 0]))
    assert np.nansum(st["redund"]) == pytest.approx(3.0, abs=1e-9)
    rep = sol.report()
    assert rep.untested().sum() == 2
    assert "2 residual components with redundancy ≤ 0.01 have no w (—)" in " ".join(rep.to_text().split())
    items = rep.largest_residuals(10)
    assert len(items) == 5  # the untested points are not ranked
    # data snooping never picks an untested row
    owners, rows, w, labels = row_statistics(sol)
    assert np.all(w[:2] == 0.0) and np.all(w[2:] > 0.0)


def test_w_of_curve_points_is_standard_normal_monte_carlo():
    """100 trials of the lines-and-circles part (cameras fixed, 600 curve points per trial, mean
    redundancy 0.95): w_n of every curve point has mean 0 and mean square 1 under the a priori model.
    The points of one trial are (weakly) correlated through the globals, so the checks are across
    trials: each trial's mean w and mean w² are independent draws (nearly normal: means of 600),
    tested by Student's t over the 100 trials (tests/stats.py bias_threshold), α = 1e-5 each. A w
    without the √r (the residual over σ alone, 5 % low in mean square) fails the second check
    (measured t −6.3 at 40 trials against 5.1)."""
    rng = np.random.default_rng(1616)
    means, squares, without_r = [], [], []
    for trial in range(100):
        cams, views, curves, truth, obs = lines_and_circles(rng, sigma=0.3, n=50, distance=600.0)
        fixed = [v.intrinsics for v in views] + [v.pose for v in views]
        sol = Problem(obs, fixed=fixed).analyze().solve(truth)
        st = sol.observation_statistics()
        w = st["w"][:, 0]
        assert np.all(np.isfinite(w)) and np.all(np.isnan(st["w"][:, 1]))
        means.append(w.mean())
        squares.append(np.mean(w ** 2))
        without_r.append(np.mean((w * np.sqrt(st["redund"][:, 0])) ** 2))
    n = len(means)
    t_mean = np.mean(means) / (np.std(means, ddof=1) / np.sqrt(n))
    t_sq = (np.mean(squares) - 1.0) / (np.std(squares, ddof=1) / np.sqrt(n))
    thr = bias_threshold(n, 1e-5)
    assert abs(t_mean) < thr, (t_mean, thr)   # α = 1e-5
    assert abs(t_sq) < thr, (t_sq, np.mean(squares), thr)   # α = 1e-5
    # power (deterministic for this seed): the w without its redundancy is visibly too small
    t_bad = (np.mean(without_r) - 1.0) / (np.std(without_r, ddof=1) / np.sqrt(n))
    assert t_bad < -thr, t_bad
