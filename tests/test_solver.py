"""The adjustment core on synthetic data with known ground truth."""
import numpy as np
import pytest

from lp.camera import Camera, Intrinsics, Pose
from lp.curves import CircleCurve, LineCurve
from lp.errors import ProblemError, UndeterminedError
from lp.observations import ControlPoints, CurvePoints, DistancePrior, TiePoints, ValuePrior, View
from lp.problem import Problem, SolveOptions
from lp.sim.curves import (camera_variables, curve_observations, lines_and_circles, perturb_pose_value,
                         perturb_values, stereo_cameras)
from lp.variables import CircleVar, IntrinsicsVar, LineVar, PoseVar, Values

from stats import assert_mahalanobis, assert_sigma0, assert_z_within, bias_threshold, std_ratio_band


def geometry(var, value):
    """Gauge-free quantities of a variable: what must be recovered."""
    value = np.asarray(value)
    if isinstance(var, LineVar):
        C, d = LineVar.split(value)
        d = d * np.sign(d[np.argmax(np.abs(d))])
        return np.concatenate([C - (C @ d) * d, d])
    if isinstance(var, CircleVar):
        c, n, r, _ = CircleVar.split(value)
        return np.concatenate([c, n * np.sign(n[np.argmax(np.abs(n))]), [r]])
    return value


def rel_err(var, a, b):
    ga, gb = geometry(var, a), geometry(var, b)
    return np.abs(ga - gb).max() / max(np.abs(gb).max(), 1.0)


def camera_fixed(views):
    return [v.intrinsics for v in views] + [v.pose for v in views]


def test_noise_free_curves_recovered_to_1e9():
    rng = np.random.default_rng(3)
    cams, views, curves, truth, obs = lines_and_circles(rng, sigma=0.0, n=60)
    an = Problem(obs, fixed=camera_fixed(views)).analyze()
    cvars = [v for c in curves for v in c.vars]
    sol = an.solve(perturb_values(truth, cvars, rng, 3.0))
    assert sol.converged
    for v in cvars:
        assert rel_err(v, sol.values[v], truth[v]) < 1e-9, v.label
    assert sol.cost < 1e-12


def _bundle_scene(rng, sigma):
    """Two cameras, control points, tie points and a circle; camera b and one intrinsics block partly free."""
    cams = stereo_cameras([0, 0, 0], 500, 40, 1400, 1280, 960)
    cams[0].intrinsics.k1 = -0.05
    views, truth = camera_variables(cams)
    circ = CircleVar("rim")
    truth[circ] = CircleVar.value_from([10, -5, 15], [0.1, -0.05, 1], 35)
    P = rng.uniform(-80, 80, size=(8, 3)) * [1, 1, 0.3]
    X = rng.uniform(-60, 60, size=(30, 3)) * [1, 1, 0.3]
    noise = (lambda n: rng.normal(scale=sigma, size=(n, 2))) if sigma > 0 else (lambda n: np.zeros((n, 2)))
    w = sigma if sigma > 0 else 1.0
    obs = [ControlPoints(v, P, c.project(P) + noise(len(P)), w, label=f"control {v.name}") for v, c in zip(views, cams)]
    rows_v, rows_p, q = [], [], []
    for v, c in zip(views, cams):
        rows_v += [v] * len(X)
        rows_p += list(range(len(X)))
        q.append(c.project(X) + noise(len(X)))
    obs.append(TiePoints(rows_v, rows_p, np.vstack(q), w))
    obs += curve_observations(cams, views, [CircleCurve(circ)], truth, 80, sigma, rng)
    fixed = [views[0].pose, views[1].intrinsics, (views[0].intrinsics, ("skew", "k2", "k3", "p1", "p2"))]
    equal = [((views[0].intrinsics, "fx"), (views[0].intrinsics, "fy"))]
    return cams, views, circ, truth, obs, fixed, equal, X


def test_noise_free_bundle_with_tie_and_control_points():
    rng = np.random.default_rng(7)
    cams, views, circ, truth, obs, fixed, equal, X = _bundle_scene(rng, 0.0)
    init = truth.copy()
    init[views[1].pose] = perturb_pose_value(truth[views[1].pose], rng, 2.0, 5.0)
    init[views[0].intrinsics] = truth[views[0].intrinsics] + np.array([8, 8, 3, -3, 0, 0.01, 0, 0, 0, 0])
    init[circ] = perturb_values(truth, [circ], rng, 2.0)[circ]
    sol = Problem(obs, fixed=fixed, equal=equal).analyze().solve(init)
    assert sol.converged
    for v in (views[1].pose, views[0].intrinsics, circ):
        assert rel_err(v, sol.values[v], truth[v]) < 1e-9, v.label
    tie = [o for o in obs if isinstance(o, TiePoints)][0]
    assert np.abs(sol.latents[tie] - X).max() < 1e-9 * 100
    fx, fy = sol.values[views[0].intrinsics][:2]
    assert fx == fy


def _dense_jacobian(an, sol):
    """The full whitened Jacobian [globals (free columns) | latents] assembled from the kernels."""
    rows, lat_cols = [], []
    n_lat = an.n_latent
    blocks = []
    col = 0
    for part, run, gidx in an.parts:
        run.set_state([sol.values[v] for v in part.global_vars()], sol.latents.get(part))
        r, Jg, Jl = run.blocks()
        blocks.append((gidx, Jg, Jl, None, col))
        col += part.n * part.latent_dim
    for tie in an.ties:
        for part, run, gidx in an.tie_parts[tie]:
            run.set_state([sol.values[v] for v in part.global_vars()], None)
            run.lat[: part.n] = sol.latents[tie][tie.point_index[part.rows]]
            r, Jg, Jl = run.blocks()
            blocks.append((gidx, Jg, Jl, tie.point_index[part.rows], col))
        col += 3 * tie.n_points
    J = []
    for gidx, Jg, Jl, pid, c0 in blocks:
        n = Jg.shape[0]
        Jfull = np.zeros((n, 2, an.n_full + n_lat))
        Jfull[:, :, gidx] = Jg
        m = Jl.shape[2]
        for i in range(n):
            if m == 1:
                Jfull[i, :, an.n_full + c0 + i] = Jl[i, :, 0]
            elif m == 3:
                k = an.n_full + c0 + 3 * pid[i]
                Jfull[i, :, k:k + 3] = Jl[i]
        J.append(Jfull.reshape(2 * n, -1))
    for pr, fn, gidx in an.prior_fns:
        _, Jp = fn(*[sol.values[v] for v in pr.vars])
        row = np.zeros((1, an.n_full + n_lat))
        row[0, gidx] = np.asarray(Jp).reshape(-1)
        J.append(row)
    J = np.vstack(J)
    # free columns: fold equal components together, drop fixed ones
    Pext = np.zeros((an.n_full + n_lat, an.n_free + n_lat))
    Pext[: an.n_full, : an.n_free] = an.P
    Pext[an.n_full:, an.n_free:] = np.eye(n_lat)
    return J @ Pext


def test_schur_covariance_and_redundancy_match_dense_solution():
    rng = np.random.default_rng(11)
    cams, views, circ, truth, obs, fixed, equal, X = _bundle_scene(rng, 0.5)
    priors = [ValuePrior(circ, "radius", 35.0, 0.05)]
    an = Problem(obs, priors=priors, fixed=fixed, equal=equal).analyze()
    sol = an.solve(truth)
    J = _dense_jacobian(an, sol)
    Qd = np.linalg.inv(J.T @ J)
    Q = sol.Q
    assert np.abs(Qd[: an.n_free, : an.n_free] - Q).max() <= 1e-7 * np.abs(Q).max()
    H = J @ Qd @ J.T
    stats = sol.observation_statistics()
    red_dense = 1 - np.diag(H)
    red = np.concatenate([stats["row_redund"].reshape(-1)])
    n_img = red.size
    # stats come in the order: row batches, then tie parts per view (rows of those views in order)
    assert abs(red.sum() + (1 - np.diag(H)[n_img:]).sum() - an.dof) < 1e-6
    assert np.abs(np.sort(red) - np.sort(red_dense[:n_img])).max() < 1e-8
    assert abs(red_dense.sum() - an.dof) < 1e-6


def test_monte_carlo_sigma_of_circle_matches_scatter():
    """100 trials: the predicted σ (a priori) of radius and pose matches the empirical scatter: each
    parameter's ratio in its χ²(99) band, and (sharper: a σ 30 % wrong in every parameter fails it,
    which takes 100 × 6 degrees of freedom at α = 1e-5) the pooled Mahalanobis statistic of the
    100 × 6 errors against the truth in its χ²(600) band."""
    rng = np.random.default_rng(2024)
    cams = stereo_cameras([0, 0, 0], 500, 30, 1600, 1024, 1024)
    views, truth = camera_variables(cams)
    circ = CircleVar("rim")
    truth[circ] = CircleVar.value_from([0, 0, 0], [0.05, 0.02, 1.0], 50)
    est, pred, cov = [], None, None
    for trial in range(100):
        obs = curve_observations(cams, views, [CircleCurve(circ)], truth, 150, 0.3, rng)
        sol = Problem(obs, fixed=camera_fixed(views)).analyze().solve(truth)
        names, units, p, C, _ = sol.presented(circ, scale_by_sigma0=False)
        est.append(p)
        if pred is None:
            pred, cov = np.sqrt(np.diag(C)), C
    est = np.array(est)
    ratio = est.std(axis=0, ddof=1) / pred
    assert names == ("X", "Y", "Z", "nx", "ny", "radius")
    lo, hi = std_ratio_band(len(est), 1e-5, k=6)  # false-failure probability 1e-5 (χ²(99), Šidák over 6)
    assert np.all((ratio > lo) & (ratio < hi)), dict(zip(names, ratio.round(3)))
    err = est - geometry_truth(circ, truth)
    # the pooled Mahalanobis statistic: false-failure probability 1e-5 (χ²(600) band)
    assert_mahalanobis(err, cov, 1e-5)
    # no bias: false-failure probability 1e-5 (t(99), Šidák over the 6 parameters)
    t = err.mean(axis=0) / (err.std(axis=0, ddof=1) / np.sqrt(len(err)))
    assert np.all(np.abs(t) < bias_threshold(len(err), 1e-5, k=6)), dict(zip(names, t.round(2)))


def geometry_truth(circ, truth):
    c, n, r, _ = CircleVar.split(truth[circ])
    return np.concatenate([c, n[:2] * np.sign(n[2]), [r]])


def test_monte_carlo_sigma_of_camera_pose_matches_scatter():
    """Space resection from 12 control points: predicted σ of X0, Y0, Z0, φ, ω, κ vs 100 trials."""
    rng = np.random.default_rng(99)
    cams = stereo_cameras([0, 0, 0], 600, 30, 1600, 1024, 1024)[:1]
    views, truth = camera_variables(cams)
    P = rng.uniform(-100, 100, size=(12, 3)) * [1, 1, 0.4]
    est, pred, cov = [], None, None
    for _ in range(100):
        q = cams[0].project(P) + rng.normal(scale=0.5, size=(12, 2))
        obs = [ControlPoints(views[0], P, q, 0.5)]
        sol = Problem(obs, fixed=[views[0].intrinsics]).analyze().solve(truth)
        names, units, p, C, _ = sol.presented(views[0].pose, scale_by_sigma0=False)
        est.append(p)
        if pred is None:
            pred, cov = np.sqrt(np.diag(C)), C
    ratio = np.array(est).std(axis=0, ddof=1) / pred
    lo, hi = std_ratio_band(len(est), 1e-5, k=6)  # false-failure probability 1e-5 (χ²(99), Šidák over 6)
    assert np.all((ratio > lo) & (ratio < hi)), dict(zip(names, ratio.round(3)))
    # pooled Mahalanobis about the sample mean (σ only): false-failure probability 1e-5 (χ²(99 · 6))
    assert_mahalanobis(np.array(est), cov, 1e-5, centred=True)


def test_levenberg_marquardt_reaches_the_gauss_newton_solution():
    rng = np.random.default_rng(5)
    cams, views, curves, truth, obs = lines_and_circles(rng, sigma=0.3, n=60)
    cvars = [v for c in curves for v in c.vars]
    an = Problem(obs, fixed=camera_fixed(views)).analyze()
    start = perturb_values(truth, cvars, rng, 4.0)
    gn = an.solve(start)
    lm = an.solve(start, SolveOptions(method="lm"))
    assert gn.converged and lm.converged
    assert abs(gn.cost - lm.cost) < 1e-8 * gn.cost
    for v in cvars:
        assert rel_err(v, gn.values[v], lm.values[v]) < 1e-7
    assert any(l.damping > 0 for l in lm.log)


def test_line_seen_in_one_view_is_reported_undetermined():
    rng = np.random.default_rng(1)
    cams = stereo_cameras([0, 0, 0], 500, 30, 1600, 1024, 1024)
    views, truth = camera_variables(cams)
    line = LineVar("edge")
    truth[line] = LineVar.value_from([0, 0, 0], [1, 0.2, 0.1])
    curve = LineCurve(line)
    obs = curve_observations(cams[:1], views[:1], [curve], truth, 50, 0.3, rng, {curve: (-40, 40)})
    with pytest.raises(UndeterminedError) as e:
        Problem(obs, fixed=camera_fixed(views[:1])).analyze().solve(truth)
    assert all("line 'edge'" in s for s in e.value.sentences)
    assert len(e.value.sentences) == 2  # a single view fixes only the plane through the line


def test_free_cameras_without_datum_give_seven_undetermined_directions():
    rng = np.random.default_rng(8)
    cams, views, curves, truth, obs = lines_and_circles(rng, sigma=0.3, n=40)
    an = Problem(obs, fixed=[v.intrinsics for v in views]).analyze()
    with pytest.raises(UndeterminedError) as e:
        an.solve(truth)
    assert len(e.value.sentences) == 7  # translation, rotation and scale of the whole scene


def test_fixed_and_free_are_properties_of_the_problem_not_the_model():
    rng = np.random.default_rng(4)
    cams, views, curves, truth, obs = lines_and_circles(rng, sigma=0.3, n=50)
    hole = curves[4].vars[0]
    start = truth.copy()
    start[hole] = CircleVar.value_from([0, 0, 0], [0, 0, 1], 31.0)
    before = start[hole].copy()
    a = Problem(obs, fixed=camera_fixed(views) + [(hole, "radius")]).analyze().solve(start)
    b = Problem(obs, fixed=camera_fixed(views)).analyze().solve(start)
    assert np.array_equal(start[hole], before)  # the input values are untouched
    assert a.values[hole][12] == 31.0
    assert abs(b.values[hole][12] - 30.0) < 0.05
    assert a.dof == b.dof + 1


def test_distance_prior_is_honoured():
    rng = np.random.default_rng(6)
    cams, views, curves, truth, obs = lines_and_circles(rng, sigma=0.3, n=40)
    hole, boss = curves[4].vars[0], curves[5].vars[0]
    true_d = np.linalg.norm(CircleVar.split(truth[hole])[0] - CircleVar.split(truth[boss])[0])
    pr = DistancePrior(hole, boss, true_d + 0.5, 1e-4)
    sol = Problem(obs, priors=[pr], fixed=camera_fixed(views)).analyze().solve(truth)
    d = np.linalg.norm(CircleVar.split(sol.values[hole])[0] - CircleVar.split(sol.values[boss])[0])
    assert abs(d - (true_d + 0.5)) < 1e-3
    rows = sol.prior_statistics()
    assert rows[0]["w_test"] != 0


def test_too_few_observations_is_an_error():
    rng = np.random.default_rng(0)
    cams = stereo_cameras([0, 0, 0], 500, 30, 1600, 1024, 1024)
    views, truth = camera_variables(cams)
    circ = CircleVar("rim")
    truth[circ] = CircleVar.value_from([0, 0, 0], [0, 0, 1], 40)
    obs = curve_observations(cams[:1], views[:1], [CircleCurve(circ)], truth, 2, 0.3, rng)
    with pytest.raises(ProblemError, match="too few observations"):
        Problem(obs, fixed=camera_fixed(views[:1])).analyze().solve(truth)


def test_points_behind_the_camera_are_an_error():
    rng = np.random.default_rng(0)
    cams = stereo_cameras([0, 0, 0], 500, 30, 1600, 1024, 1024)
    views, truth = camera_variables(cams)
    P = rng.uniform(-50, 50, size=(10, 3))
    q = cams[0].project(P)
    away = Pose.look_at(cams[0].pose.C_world, 2 * cams[0].pose.C_world)
    truth[views[0].pose] = PoseVar.value_from_pose(away)
    with pytest.raises(ProblemError, match="behind it"):
        Problem([ControlPoints(views[0], P, q, 0.5)], fixed=[views[0].intrinsics]).analyze().solve(truth)


def test_report_of_a_real_solution():
    rng = np.random.default_rng(12)
    cams, views, curves, truth, obs = lines_and_circles(rng, sigma=0.3, n=50)
    sol = Problem(obs, fixed=camera_fixed(views)).analyze().solve(truth)
    rep = sol.report(truth=truth)
    d = rep.to_dict()
    for k in ("converged", "iterations", "sigma0", "dof", "parameters", "images"):
        assert k in d
    names = {(p["group"], p["name"]) for p in d["parameters"]}
    assert ("circle 'hole'", "radius") in names
    assert sum(im["n"] for im in d["images"]) == sum(o.n for o in obs)
    assert_sigma0(d["sigma0"], d["dof"], 4e-6)  # false-failure probability 4e-6 (χ²(dof) band)
    free = [p for p in d["parameters"] if p["sigma"] is not None]
    # false-failure probability 4e-6 for an honest estimator (Šidák over the free parameters)
    assert_z_within({(p["group"], p["name"]): p["error_over_sigma"] for p in free}, 4e-6)


class _CappedCircle(CircleVar):
    """A circle whose radius may not exceed ``CAP`` (as a solid's dimensions may not go below 0)."""

    CAP = 99.0

    def check_value(self, value):
        v = super().check_value(value)
        if CircleVar.split(v)[2] > self.CAP:
            raise ValueError(f"{self.label}: radius above {self.CAP}")
        return v


def test_a_step_to_invalid_values_is_rejected_and_damped_by_lm_and_by_gn():
    """A step that leaves a variable's valid values (a frustum's height below zero, in a barely
    determined round of lp.image.measure) must not be taken: Levenberg-Marquardt treats it as a rise of
    the cost and damps; Gauss-Newton (issue 16 (5)) rejects it too and falls back to damping, then
    undamped steps again. Here the circle's radius is 100 mm, the start 90 and the valid values at
    most 99: both end at the same constrained point."""
    from lp.curves import CircleCurve

    rng = np.random.default_rng(3)
    cams = stereo_cameras([0, 0, 0], 1000, 30, 1000, 1024, 1024)
    views, truth = camera_variables(cams)
    var = _CappedCircle("capped")
    truth[var] = CircleVar.value_from([0, 0, 0], [0.1, 0.2, 1.0], 100.0)
    obs = curve_observations(cams, views, [CircleCurve(var)], truth, 40, 0.0, rng)
    an = Problem(obs, fixed=camera_fixed(views)).analyze()
    start = truth.copy()
    start[var] = CircleVar.value_from([0, 0, 0], [0.1, 0.2, 1.0], 90.0)
    radii = []
    for method in ("lm", "gn"):
        sol = an.solve(start, SolveOptions(method=method))
        radii.append(CircleVar.split(sol.values[var])[2])
        assert 98.0 < radii[-1] <= 99.0
        assert any(not entry.accepted and not np.isfinite(entry.cost) for entry in sol.log)
        if method == "gn":  # undamped until the failed step, damped after it
            first = next(i for i, e in enumerate(sol.log) if not e.accepted)
            assert all(e.damping == 0 for e in sol.log[:first + 1])
            assert sol.log[first + 1].damping == SolveOptions().lm_lambda0


#: ../shared/repro/fuzz/gn_nonfinite_line_start.toml: a line whose start direction is ~70° off its true
#: one; before issue 16 (5) the default Gauss-Newton's first step raised the cost 1000-fold and the next
#: one failed with "the normal equations became non-finite", while method "lm" converged
LINE_START_SCENE = """
title = "plate edges"
[cameras.left]
f = 1600.0
width = 1024
height = 1024
center = [-300.0, -400.0, 350.0]
look_at = [0.0, 0.0, 0.0]
[cameras.right]
f = 1600.0
width = 1024
height = 1024
center = [300.0, -400.0, 350.0]
look_at = [0.0, 0.0, 0.0]
[curves.edge]
type = "line"
length = 100.0
initial = { point = [1.0, -39.0, 0.5], direction = [1.0, 0.1, 0.0] }
true = { point = [0.0, -40.0, 0.0], direction = [0.2, 1.0, 0.0] }
[simulate]
seed = 1
"""


def test_default_solve_survives_a_bad_start_that_lm_survives(tmp_path):
    """The default (Gauss-Newton) rejects the step that raises the cost, damps, and ends where
    Levenberg-Marquardt ends: the same cost and estimates (to 1e-9), at the truth within the noise
    (deterministic: the scene's seed)."""
    from lp.scene.sections import load_scene

    sols = {}
    for method in ("gn", "lm"):
        path = tmp_path / f"{method}.toml"
        path.write_text(LINE_START_SCENE + f'[solver]\nmethod = "{method}"\n')
        scene = load_scene(path)
        sols[method] = (scene, scene.solve())
    scene, gn = sols["gn"]
    _, lm = sols["lm"]
    assert gn.converged and lm.converged
    assert not gn.log[1].accepted and gn.log[1].damping == 0 and gn.log[1].cost > 100 * gn.log[0].cost
    assert gn.cost == pytest.approx(lm.cost, rel=1e-9)
    truth = scene.truth()
    for var in gn.analyzed.vars:
        assert np.allclose(gn.values[var], lm.values[[v for v in lm.analyzed.vars if v.label == var.label][0]],
                           rtol=1e-9, atol=1e-9)
        if isinstance(var, LineVar):  # the start is ~1 off (70°); with the scene's noise, 1.4e-3
            assert rel_err(var, gn.values[var], truth[var]) < 1e-2
