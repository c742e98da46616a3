"""Seed 000 §2.8 (Breuers): polyhedral models, their edge curves, the line-segment simulation and
`lp reproduce breuers` (docs/experiments-breuers.md)."""
import json

import numpy as np
import pytest

from lp.camera import Camera, Pose
from lp.experiments import breuers as B
from lp.observations import CurvePoints
from lp.problem import Problem, SolveOptions
from lp.rotations import exp_so3, log_so3
from lp.sim.curves import camera_variables
from lp.experiments.breuers import CUBE, MODELS, STRUT, T_STIFFENER
from lp.primitives.polyhedra import PolyEdgeCurve, PolyEdgePoints, PolyhedronVar, noisy_segments, visible_segments

from stats import binom_max, chi2_band

OBJECTS = ("cube", "strut", "t-stiffener")


# ---------------------------------------------------------------- models and geometry


def test_models_match_table3():
    """The design vertices are Table 3's."""
    V = CUBE.vertices(CUBE.design)
    np.testing.assert_array_equal(V[[0, 4, 2]], [[0, 500, 0], [500, 0, 0], [0, 0, 500]])  # v1, v5, v3
    V = T_STIFFENER.vertices(T_STIFFENER.design)
    np.testing.assert_array_equal(V[[3, 4, 5]], [[0, 0, 1000], [0, 250, 1000], [0, -250, 1000]])  # v4, v5, v6
    assert T_STIFFENER.edges[4] == (0, 1) and np.ptp(V[[0, 1], 2]) == 0  # edge 5 on the ground
    V = STRUT.vertices(STRUT.design)
    np.testing.assert_array_equal(V, [[0, 0, 0], [50, 0, 0], [50, 100, 500], [0, 100, 500]])


def test_table4_cameras_see_every_vertex():
    """With the reading of Table 4's angles used here every vertex is in front of the camera and
    inside the 512 x 512 image."""
    for obj in OBJECTS:
        sc = B.make_scene(obj)
        R = sc.camera.pose.R_cam_world
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        V = sc.poly.vertices(sc.truth)
        assert np.all(sc.camera.pose.to_cam(V)[:, 2] > 0)
        q = sc.camera.project(V)
        assert np.all((q > 5) & (q < 506)), obj


def test_hidden_lines():
    """The cube shows 9 edges (the three at the hidden vertex v8 are missing); the t-stiffener's far
    vertical web edge (7) is partly under the flange; the strut shows its four edges."""
    vis = {obj: {k: t1 - t0 for k, t0, t1, *_ in B.make_scene(obj).segments} for obj in OBJECTS}
    assert sorted(vis["cube"]) == [0, 1, 2, 3, 4, 5, 9, 10, 11]
    assert all(v == pytest.approx(1.0) for v in vis["cube"].values())
    assert sorted(vis["t-stiffener"]) == list(range(7)) and 0.3 < vis["t-stiffener"][6] < 0.9
    assert sorted(vis["strut"]) == [0, 1, 2, 3]


# ---------------------------------------------------------------- noise-free recovery


@pytest.mark.parametrize("obj", OBJECTS)
def test_noise_free_recovery(obj):
    """Exact segment endpoints: dimensions and pose come back to 1e-6 relative from the rough start."""
    sc = B.make_scene(obj)
    e, q = noisy_segments(sc.segments, 0.0, None)
    sol = B.fit(sc, e, q, 1.0, options=SolveOptions(method="lm", xtol=1e-10, max_iterations=100))
    assert sol.converged
    R, t, d = sc.poly.split(sol.values[sc.poly])
    R0, t0, d0 = sc.poly.split(sc.truth)
    np.testing.assert_allclose(d, d0, rtol=1e-6)
    size = max(sc.poly.model.design)
    assert np.abs(t - t0).max() <= 1e-6 * size
    assert np.linalg.norm(log_so3(R0.T @ R)) <= 1e-6
    assert B.vertex_errors(sc.poly, sol.values[sc.poly], sc.truth).max() <= 1e-6 * size


def test_free_pose_noise_free_recovery():
    """With the full six-parameter pose the cube is recovered too when its height above the ground is
    known by a second view (one view alone has the size-distance ambiguity)."""
    sc = B.make_scene("cube")
    poly = PolyhedronVar("cube free", model=CUBE, pose="free")
    truth = poly.value_from()
    cams = [sc.camera, Camera(sc.camera.intrinsics, Pose.look_at([2500.0, -2200.0, 2000.0], [250, 250, 250]), "second")]
    views, vals = camera_variables(cams)
    obs = []
    for cam, view in zip(cams, views):
        e, q = noisy_segments(visible_segments(poly, truth, cam), 0.0, None)
        obs.append(PolyEdgePoints(view, poly, e, q, 1.0))
    start = poly.value_from(exp_so3([0.03, -0.02, 0.08]), (40.0, -30.0, 20.0), [540.0, 460.0, 530.0])
    vals[poly] = start
    fixed = [v for view in views for v in view.vars]
    sol = Problem(obs, fixed=fixed).analyze().solve(vals, SolveOptions(method="lm", xtol=1e-10))
    assert sol.converged
    np.testing.assert_allclose(poly.vertices(sol.values[poly]), poly.vertices(truth), atol=1e-6 * 500)


def test_per_edge_curves_give_the_same_estimate():
    """One CurvePoints per PolyEdgeCurve (the generic Curve API) and the batched PolyEdgePoints are
    the same observation: same estimate on the same noisy endpoints."""
    sc = B.make_scene("strut")
    e, q = noisy_segments(sc.segments, 0.7, np.random.default_rng(5))
    opt = SolveOptions(method="lm", xtol=1e-10)
    batched = B.fit(sc, e, q, 0.7, options=opt)
    curves = sc.poly.edges()
    obs = [CurvePoints(sc.view, curves[k], q[e == k], 0.7) for k in np.unique(e)]
    vals = sc.camera_values.copy()
    vals[sc.poly] = B.initial_value(sc.poly)
    per_edge = Problem(obs, fixed=[sc.view.intrinsics, sc.view.pose]).analyze().solve(vals, opt)
    np.testing.assert_allclose(per_edge.values[sc.poly], batched.values[sc.poly], atol=1e-7)
    assert per_edge.cost == pytest.approx(batched.cost, rel=1e-8)


# ---------------------------------------------------------------- Jacobians


def _poly_jacobian_check(obs, poly, values, latents, h=1e-5, rtol=1e-6):
    """Symbolic Jacobians of one batch w.r.t. the polyhedron's tangent and the latent t against
    central differences through the numeric retraction."""
    an = Problem([obs], fixed=[obs.view.intrinsics, obs.view.pose]).analyze()
    (part, run, gidx), = an.parts

    def blocks(v, lat):
        run.set_state([v[x] for x in part.global_vars()], lat)
        return [a.copy() for a in run.blocks()]

    r, Jg, Jl = blocks(values, latents)
    assert Jg.shape[2] == poly.tangent_dim
    for i in range(poly.tangent_dim):
        d = np.zeros(poly.tangent_dim)
        d[i] = h
        vp, vm = values.copy(), values.copy()
        vp[poly] = poly.retract(values[poly], d)
        vm[poly] = poly.retract(values[poly], -d)
        num = (blocks(vp, latents)[0] - blocks(vm, latents)[0]) / (2 * h)
        scale = max(np.abs(Jg[:, :, i]).max(), 1e-8)
        assert np.abs(num - Jg[:, :, i]).max() <= rtol * scale + 1e-9, poly.tangent_names[i]
    num = (blocks(values, latents + h)[0] - blocks(values, latents - h)[0]) / (2 * h)
    np.testing.assert_allclose(num, Jl[:, :, 0], rtol=rtol, atol=rtol * np.abs(Jl).max())


@pytest.mark.parametrize("pose", ["ground", "free"])
def test_edge_jacobians_against_central_differences(pose):
    rng = np.random.default_rng(11)
    sc = B.make_scene("t-stiffener")
    poly = PolyhedronVar("stiffener", model=T_STIFFENER, pose=pose)
    value = poly.value_from(exp_so3([0.02, -0.03, 0.4]) if pose == "free" else exp_so3([0, 0, 0.4]),
                            (120.0, -80.0, 30.0 if pose == "free" else 0.0), [2900.0, 1050.0, 240.0, 270.0])
    vals = sc.camera_values.copy()
    vals[poly] = value
    # the batched observation: every edge, points at random t
    e = np.repeat(np.arange(7), 3)
    t = rng.uniform(-0.1, 1.1, size=e.size)
    V = poly.vertices(value)
    E = np.asarray(T_STIFFENER.edges)[e]
    q = sc.camera.project(V[E[:, 0]] + t[:, None] * (V[E[:, 1]] - V[E[:, 0]])) + rng.normal(scale=0.5, size=(e.size, 2))
    _poly_jacobian_check(PolyEdgePoints(sc.view, poly, e, q, 0.5), poly, vals, t[:, None] + 0.01)
    # one edge as a plain CurvePoints of its PolyEdgeCurve
    curve = PolyEdgeCurve(poly, 3)
    tt = rng.uniform(0, 1, size=6)
    qq = sc.camera.project(curve.points([value], tt)) + rng.normal(scale=0.5, size=(6, 2))
    _poly_jacobian_check(CurvePoints(sc.view, curve, qq, np.diag([0.4, 0.6]) ** 2), poly, vals, tt[:, None])


def test_edge_init_t_is_closest_approach():
    sc = B.make_scene("cube")
    curve = sc.poly.edges()[1]
    t = np.array([-0.2, 0.0, 0.3, 1.0, 1.4])
    q = sc.camera.project(curve.points([sc.truth], t))
    o, d = sc.camera.ray(q)
    np.testing.assert_allclose(curve.init_t([sc.truth], o, d), t, atol=1e-9)


# ---------------------------------------------------------------- the experiment


def test_reduced_experiment():
    """Variance 1 only (σ = 1 px, where both readings of the paper's "variance" agree), the paper's 25
    trials (5 trials are too few for a mean: the 8 vertex errors of a trial are strongly correlated):
    every trial converges; the mean vertex error is below the paper's GR mean and within 1.3 times
    its GM mean (cube 1.10, t-stiffener 0.90 times GM; the strut has no GM value at variance 1).
    Strictly at or below GM is not met for the cube (docs/experiments-breuers.md)."""
    rows = B.run_experiment(trials=25, seed=2024, variances=(1.0,), progress=False, gr=False)
    assert [r.object for r in rows] == ["cube", "strut", "t-stiffener"]
    for r in rows:
        p = r.paper()
        assert r.converged_fraction == 1.0, (r.object, r.failures)
        assert r.ours_mean <= p["paper_gr_mean"], r.object
        if p["paper_gm_mean"] is not None:
            assert r.ours_mean <= 1.3 * p["paper_gm_mean"], r.object
    stiff = rows[2]
    assert stiff.ours_max_angle <= stiff.paper()["paper_gm_max_angle"]


def test_trials_are_reproducible_and_independent_of_order():
    sc = B.make_scene("strut")
    a = B.run_trial(sc, 0.5, B.trial_rng(7, "strut", 0.5, 3))
    b = B.run_trial(sc, 0.5, B.trial_rng(7, "strut", 0.5, 3))
    np.testing.assert_array_equal(a.value, b.value)


def test_cli_reproduce_writes_json_rows_and_page(tmp_path):
    from lp.cli import main

    js, md = tmp_path / "rows.json", tmp_path / "page.md"
    assert main(["reproduce", "breuers", "--trials", "1", "--seed", "3", "--json", str(js), "--markdown", str(md),
                 "--quiet"]) == 0
    doc = json.loads(js.read_text())
    assert doc["experiment"] == "breuers" and doc["seed"] == 3 and "numpy" in doc["environment"]["packages"]
    rows = doc["rows"]
    assert len(rows) == 12
    keys = {"table", "object", "variance", "paper_gm_mean", "paper_gm_max", "paper_gr_mean", "paper_gr_max",
            "ours_mean", "ours_max", "converged_fraction", "paper_gm_max_angle", "paper_gr_max_angle", "ours_max_angle",
            "crb_mean", "crb_mean_lo", "crb_mean_hi", "crb_rms", "f_px_crb_equals_gm",
            "ours_gr_mean", "ours_gr_max", "ours_gr_max_angle", "gr_trials", "gr_success", "gr_gm_converged"}
    for r in rows:
        assert keys <= set(r), keys - set(r)
        assert r["gr_trials"] == 1 and r["gr_success"] == 1 and r["gr_gm_converged"] == 1
        assert np.isfinite(r["ours_gr_mean"]) and r["ours_gr_max"] >= r["ours_gr_mean"] > 0
        assert (r["ours_gr_max_angle"] is not None) == (r["object"] == "t-stiffener")
        if r["ours_gr_max_angle"] is not None:
            assert np.isfinite(r["ours_gr_max_angle"])
        assert 0 < r["crb_mean_lo"] < r["crb_mean"] < r["crb_mean_hi"]
        assert (r["f_px_crb_equals_gm"] is None) == (r["paper_gm_mean"] is None)
    strut = {r["variance"]: r for r in rows if r["object"] == "strut"}
    assert strut[2.0]["paper_gm_mean"] is None and strut[0.25]["paper_gm_mean"] == 2.3279
    stiff = [r for r in rows if r["table"] == 7]
    assert all(r["paper_gm_max_angle"] is not None and r["ours_max_angle"] is not None for r in stiff)
    assert {r["table"] for r in rows} == {5, 6, 7}
    text = md.read_text()
    assert "Table 5" in text and "Table 6" in text and "Table 7" in text and "17.2303" in text
    assert "CRB mean [mm]" in text and "## Targets" in text and "framing limit" in text
    assert "ours GR mean [mm]" in text and "## GR against GM" in text and "GR gave a result in" in text


def test_gr_start_then_gm_converges_on_the_three_objects():
    """GR → GM: one noisy trial per object at variance 1 (the reproduction's draw): GR gives a start
    and the adjustment from it converges to the minimum the hand-made start reaches."""
    for obj in OBJECTS:
        sc = B.make_scene(obj)
        r = B.run_trial(sc, 1.0, B.trial_rng(2024, obj, 1.0, 0), gr=True)
        assert r.converged and r.gr.ok and r.gr.gm_converged, (obj, r.gr.problem)
        assert np.abs(r.gr.gm_vertex_errors - r.vertex_errors).max() < B.GR_GM_SAME_MM
        assert r.gr.vertices == tuple(range(1, len(sc.poly.vertices(sc.truth)) + 1))  # every vertex, hidden ones too


def test_gr_leaves_the_gm_figures_unchanged():
    """Same seeds, same draws: the GM part of a trial is the same with and without GR."""
    sc = B.make_scene("t-stiffener")
    a = B.run_trial(sc, 0.5, B.trial_rng(7, "t-stiffener", 0.5, 1))
    b = B.run_trial(sc, 0.5, B.trial_rng(7, "t-stiffener", 0.5, 1), gr=True)
    np.testing.assert_array_equal(a.value, b.value)
    assert a.gr is None and b.gr.ok and b.gr.angle_error_deg is not None


def test_models_registry():
    assert set(MODELS) == set(OBJECTS)


# ---------------------------------------------------------------- the Cramér-Rao analysis


def test_crb_sampler_agrees_with_exact_rms_and_band():
    """The sampled CRB prediction against closed forms: its RMS against trace(A C) (to the sampling
    error of 100,000 draws), and the χ²-mixture band of the RMS ratio against brute-force groups of
    N Gaussian trials."""
    sc = B.make_scene("t-stiffener")
    C, J = B.truth_covariance(sc, 1.0), B.vertex_jacobian(sc.poly, sc.truth)
    pred = B.crb_prediction(C, J, trials=25)
    assert pred.rms == pytest.approx(B.predicted_rms(C, J), rel=0.01)
    assert pred.lo < pred.mean < pred.hi
    n = 50
    lo, hi = B.rms_ratio_band(C, J, n)
    L = np.linalg.cholesky(C)
    rng = np.random.default_rng(3)
    dv = np.einsum("kij,sj->ski", J, rng.standard_normal((2000 * n, C.shape[0])) @ L.T)
    ratio = np.sqrt((dv**2).sum(2).mean(1).reshape(2000, n).mean(1)) / B.predicted_rms(C, J)
    q = np.quantile(ratio, [0.025, 0.975])
    assert q[0] == pytest.approx(lo, abs=0.01) and q[1] == pytest.approx(hi, abs=0.01)


def test_vertex_jacobian_against_finite_displacements():
    """J δ predicts the vertex displacement of a small tangent step to second order."""
    sc = B.make_scene("strut")
    J = B.vertex_jacobian(sc.poly, sc.truth)
    d = np.array([0.3, -0.2, 1e-3, 0.5, -0.4, 0.2])
    dv = sc.poly.vertices(sc.poly.retract(sc.truth, d)) - sc.poly.vertices(sc.truth)
    np.testing.assert_allclose(dv, J @ d, atol=1e-3)


@pytest.mark.parametrize("obj", OBJECTS)
def test_crb_scales_like_one_over_f(obj):
    """At a fixed pose and pixel noise the predicted vertex error times f is the same for every f that
    keeps the object in the image (the pixel Jacobian is proportional to f)."""
    fm = B.crb_focal_scaling(obj, 1.0, (350.0, 500.0, 700.0))
    prod = [f * m for f, m in fm]
    np.testing.assert_allclose(prod, prod[-1], rtol=1e-6)
    assert B.framing_limit_f_px("t-stiffener") == pytest.approx(774, abs=1)


def test_f_for_gm_gives_the_gm_mean():
    """The focal length a row quotes for "CRB = GM" does give the paper's GM mean when the CRB is
    recomputed there (cube, variance 1: the f lies within the framing limit)."""
    sc = B.make_scene("cube")
    sigma = 1.0
    row = B.summarize("cube", 1.0, [B.run_trial(sc, 1.0, B.trial_rng(1, "cube", 1.0, 0))], "variance",
                      B.crb_prediction(B.truth_covariance(sc, sigma), B.vertex_jacobian(sc.poly, sc.truth)))
    f = row.f_for_gm_px()
    assert 300 < f < B.framing_limit_f_px("cube")
    sc_f = B.make_scene("cube", f)
    m = B.crb_prediction(B.truth_covariance(sc_f, sigma), B.vertex_jacobian(sc_f.poly, sc_f.truth)).mean
    assert m == pytest.approx(B.PAPER["cube"][1.0][0], rel=1e-6)


def test_our_means_lie_in_the_crb_ranges():
    """The tables' run (25 trials, seed 2024, σ = sqrt(variance)): our 25-trial mean vertex error is
    inside the 95 % range of an efficient estimator's 25-trial mean in nearly every row. For an
    efficient estimator the count outside is Binomial(12, 0.05): at most binom_max(12, 0.05, 2e-5)
    = 5 may be (6 or more: probability 1.1e-5; a mis-weighted adjustment, every other endpoint
    weighted 10 times, puts 7 rows outside)."""
    rows = B.run_experiment(trials=25, seed=2024, progress=False, gr=False)
    assert len(rows) == 12 and all(r.crb is not None for r in rows)
    out = B.outside_crb_range(rows)
    # false-failure probability 1.1e-5 (Binomial(12, 0.05) > 5)
    assert len(out) <= binom_max(12, 0.05, 2e-5), [(r.object, r.variance, r.ours_mean, r.crb.lo, r.crb.hi) for r in out]
    # the bound grows like σ = sqrt(variance): the CRB means of one object are proportional to σ
    for obj in OBJECTS:
        m = {r.variance: r.crb.mean for r in rows if r.object == obj}
        assert m[0.25] / m[1.0] == pytest.approx(0.5, rel=1e-6) and m[2.0] / m[1.0] == pytest.approx(np.sqrt(2), rel=1e-6)


def test_monte_carlo_rms_matches_the_crb():
    """200 trials of the cube at variance 1 (seed 7, not the tables' seed): the empirical RMS vertex
    error over trials and vertices divided by the Cramér-Rao prediction lies in the 95 % band derived
    for 200 trials (about 0.93-1.07; the mis-weighted adjustment above gives 1.23)."""
    mc = B.efficiency_check("cube", 1.0, 200, seed=7)
    assert mc["converged"] == 200
    lo, hi = mc["band"]
    assert 0.9 < lo < 1.0 < hi < 1.1
    # the test's band is not that 95 % one but the 1 − 1e-5 one: false-failure probability 1e-5. The
    # mean square vertex error of n trials is Σ λ_i χ²(n) / n (lp.experiments.breuers.rms_ratio_band),
    # taken here as the scaled χ² of the same mean and variance (Satterthwaite): c χ²(ν) / n with
    # c = Σλ² / Σλ, ν = n (Σλ)² / Σλ²
    sc = B.make_scene("cube")
    C, J = B.truth_covariance(sc, B.sigma_px(1.0)), B.vertex_jacobian(sc.poly, sc.truth)
    L = np.linalg.cholesky(C + 1e-18 * np.trace(C) * np.eye(len(C)))
    lam = np.clip(np.linalg.eigvalsh(L.T @ np.einsum("kin,kim->nm", J, J) @ L), 0.0, None)
    n = mc["converged"]
    nu = n * lam.sum() ** 2 / np.sum(lam**2)
    lo, hi = (np.sqrt(np.array(chi2_band(nu, 1e-5)) / nu))
    assert 0.8 < lo < 0.95 and 1.05 < hi < 1.2  # the mis-weighted adjustment's 1.23 is outside
    assert lo <= mc["ratio"] <= hi, (mc, lo, hi)
