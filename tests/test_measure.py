"""From images to measurements (lp.image.measure): the evidence of issue 5.

Raster images of the fixtures' cylinder (fixtures/cylinder.toml) and sphere (fixtures/sphere.toml) in
their cameras (rendered at 512² px; fixtures/cameras/sphere.toml for the sphere) and of the Table 11
complex object (the layout of docs/primitives.md, bore from below) in two 640 × 480 px cameras, are
rendered with lp.sim.render (shaded, Lambert light at the camera, 4 × 4 supersampling, background 40 gray)
at several blur (σ 0.5-2 px), noise (σ 2-5 gray) and clutter (0-8 background shapes) levels. The
measurement starts 3° and 3 % off the truth (the whole part turned by 3° about a random axis, moved by
3 % of its size and scaled by 1 ± 3 %). The scenes, the cases and the renderer settings are
lp.sim.cases (shared with benchmarks/).

How "σ0 consistent with the rendered noise" is judged: every point's a priori σ is propagated from
the image noise that lp.image.features.estimate_noise *measures in the image* (checked here to be within
5 % of the noise the renderer added); σ0 is then the ratio of the actual residuals to that
prediction, and tests/test_association.py shows that the propagation matches the Monte Carlo scatter
within a few per cent. Measured σ0 (the renderer of d7a9e1e): 0.91-1.10 without clutter, 0.93-1.19
with clutter (background edges within the filter's reach bias a few points without making them gross
errors); over the seed sweeps of docs/tutorial-measure.md (older renderer) 0.79-1.22.

Shaded renderings pull outline points inwards (a Lambert surface lit from the camera brightens like
√d from its outline): lp.image.measure's analysis-by-synthesis correction (MeasureOptions.synthesize) removes it. Here it is
lp.image.photometry.FittedShading: the gain, offset and blur of a Lambert model fitted to each photograph,
none of them told (docs/photometry.md). The test without the correction documents the bias.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from lp.errors import UndeterminedError
from lp.scene import load_cameras, load_part
from lp.observations import CurvePoints
from lp.image.photometry import FittedShading, fit_shading, lambert_layers
from lp.problem import Problem, SolveOptions
from lp.sim.render import render
from lp.robust import Tukey, solve_robust
from lp.primitives.csg import Box, Cylinder

from lp.sim.cases import BACKGROUND, CASES, SMALL_CYLINDER_SCENE, normal_offsets, run_case, scene_of, z_scores
from stats import assert_sigma0, assert_z_within, binom_max, z_threshold

_RESULTS = {}


def result(case):
    if case not in _RESULTS:
        sc, blur, noise, clutter, seed = CASES[case]
        _RESULTS[case] = run_case(scene_of(sc), blur, noise, clutter, seed)
    return _RESULTS[case]


@pytest.mark.parametrize("case", list(CASES))
def test_parameters_within_3_sigma_and_sigma0_consistent_with_the_noise(case):
    res, truth = result(case)
    sc, blur, noise, clutter, seed = CASES[case]
    sol = res.solution
    z = z_scores(res, truth)
    assert len(z) >= (4 if sc == "sphere" else 7)
    # false-failure probability 4e-6 for an honest estimator (Šidák over the len(z) parameters)
    assert_z_within(z, 4e-6, (case, res.message))
    # the noise measured in the images is the rendered noise (quantisation included)
    for a in res.associations:
        assert a.noise_gray == pytest.approx(np.hypot(noise, 1 / np.sqrt(12)), rel=0.05)
    # σ0: the residuals against the σ propagated from that noise
    # false-failure probability 4e-6 (χ²(dof) band) plus a stated allowance: −10 % / +10 % for the σ
    # propagated from the measured image noise (the noise estimate is checked above to 5 %, the
    # propagation to the Monte Carlo scatter within 12 % in tests/test_association.py), +25 % more
    # with clutter (background edges within the filter's reach bias a few points without making
    # them gross errors; measured 0.98-1.17)
    assert_sigma0(sol.sigma0, sol.dof, 4e-6, (0.10, 0.10 if clutter == 0 else 0.35), case)
    assert sol.converged
    assert res.rounds[-1].range_px == 4.0 and len(res.rounds) <= 8
    # the loop ended stable: the last two rounds searched the same samples at the finest range, used
    # the same points (at most 1 % changed) and the last one moved the part by less than 0.5 σ
    assert res.stable, (case, res.message)
    last, before = res.rounds[-1], res.rounds[-2]
    assert before.range_px == 4.0 and last.n_used > (20 if clutter else 50)
    # the background test rejects points mostly where there is background structure to be unsure of:
    # 0.7-3.4 % of the samples on the plain background, 7.8-62 % next to clutter (62 %: the sphere's
    # outline at blur 2 px among 8 background shapes, which leaves 28 of its 146 samples in use)
    n_background = sum(a.counts()["background"] for a in res.associations)
    n_samples = sum(len(t.t) for a in res.associations for t in a.tracks)
    assert (n_background > 0.05 * n_samples) if clutter else (n_background <= 0.04 * n_samples), \
        (case, n_background, n_samples)
    assert last.n_changed <= 0.01 * last.n_used and last.change_sigma < 0.5, (case, res.message)
    assert f"stable after {len(res.rounds)} rounds" in res.report().message


@pytest.mark.parametrize("case", ["complex", "complex cluttered"])
def test_held_parameters_of_the_complex_object_are_its_rank_deficiency(case):
    """On the Table 11 object every held parameter is held by the rank check, none by hand, and each
    is needed: with the final observations, releasing any one of them leaves the reduced normal
    matrix singular again (held_components names a parameter to hold), while with all of them held it
    is regular. Among them: the boss's height (its top is inside the box) and most of cylinder 1,
    of which only a sliver of outline is visible. The bore (from below) shows no edge in these views
    and is not in the adjustment: it is held whole where it started, and the report says why."""
    from lp.image.holds import held_components

    res, truth = result(case)
    obs = res.observations
    present = {v for o in obs for v in o.global_vars()}
    held = [(v, c) for v, c, why in res.held if v in present]
    assert all(why.startswith("not determined") for v, c, why in res.held if v in present)
    assert ("cylinder2", "height") in {(v.name, c) for v, c in held}
    hole = res.variables["hole"]
    assert hole not in present
    assert {c for v, c, why in res.held if v is hole and why.startswith("no edge or outline")} == set(hole.tangent_names)
    np.testing.assert_allclose(res.values[hole], res.initial[hole], atol=0)
    assert any("hole" in s and "no edge or outline of it was found" in s for s in res.report().undetermined)
    cams = list(dict.fromkeys([o.view.intrinsics for o in obs] + [o.view.pose for o in obs]))
    values = res.solution.values
    assert held_components(Problem(obs, fixed=cams + held).analyze(), values) == []
    for h in held:
        released = held_components(Problem(obs, fixed=cams + [x for x in held if x != h]).analyze(), values)
        assert len(released) == 1, (h, released)


def test_a_shift_seen_once_is_held_in_the_parameter_that_would_carry_it_farthest():
    """One outline of a cylinder tilted by 3° (the sliver of Table 11's cylinder 1) fixes two of its
    seven parameters. A shift across that line is carried by X0, or by Z0 through the tilt with a
    lever of 1 / sin 3° = 19: Z0 must be among the five held. With the previous round's holds
    preferred in the order they were listed (height, X0, radius, Y0, tilt_x, Z0: the round in which
    the cylinder was held whole but for its tilt), the last-listed Z0 used to be the one released,
    and in seed 31 the cylinder then ran 648 mm down its axis in one round."""
    import lp.primitives as P
    from lp.image.holds import held_components
    from lp.sim.curves import camera_variables, sample_curve, stereo_cameras

    cyl = P.CylinderVar("cylinder")
    tilt = np.radians(3.0)
    value = P.CylinderVar.value_from([0, 0, 0], [np.sin(tilt), 0, np.cos(tilt)], 200, 200)
    cam = stereo_cameras([0, 0, 100], 1500, 30, 1000, 1024, 1024)[0]
    views, vals = camera_variables([cam])
    vals[cyl] = value
    curve = cyl.outlines()[0]
    q, _ = sample_curve(cam, curve, [value], 40, 0.0, np.random.default_rng(0), curve.t_range([value], cam.pose.C_world))
    an = Problem([CurvePoints(views[0], curve, q, 0.3)], fixed=[views[0].intrinsics, views[0].pose]).analyze()
    listed = [(cyl, c) for c in ("height", "X0", "radius", "Y0", "tilt_x", "Z0")]
    for prefer in ((), listed):
        held = {c for v, c in held_components(an, vals, prefer=prefer)}
        assert len(held) == 5 and {"Z0", "height"} <= held, (prefer, held)
    # the preferred ones are still taken first: the one released is among them
    assert {c for v, c in held_components(an, vals, prefer=listed)} < {c for _, c in listed}


def test_a_parameter_touched_only_by_round_off_is_held(monkeypatch):
    """The outlines of an upright cylinder do not change when it slides along its axis: its Z0 has a
    sensitivity of round-off only (about 1e-8 of its X0's). Jacobi scaling blows such a column up to
    a direction of noise that the rank test then calls determined, and the solver took steps of
    hundreds of mm in it (Table 11, seed 49: cylinder 1, its tilt reset to the design's, ran 427 mm
    down its axis in one round and was lost, its model left next to the boss). Held by the rank
    check since lp.image.holds.WEAK_SENSITIVITY; with that threshold at 0 it is not."""
    import lp.primitives as P
    import lp.image.holds as M
    from lp.sim.curves import camera_variables, sample_curve, stereo_cameras

    cyl = P.CylinderVar("cylinder")
    value = P.CylinderVar.value_from([0, 0, 0], [0, 0, 1], 200, 200)
    cams = stereo_cameras([0, 0, 100], 1500, 30, 1000, 1024, 1024)
    views, vals = camera_variables(cams)
    vals[cyl] = value
    obs = []
    for cam, view in zip(cams, views):
        for curve in cyl.outlines():
            tr = curve.t_range([value], cam.pose.C_world)
            q, _ = sample_curve(cam, curve, [value], 30, 0.0, np.random.default_rng(1), tr)
            obs.append(CurvePoints(view, curve, q, 0.3))
    an = Problem(obs, fixed=[x for v in views for x in (v.intrinsics, v.pose)]).analyze()
    assert {c for _, c in M.held_components(an, vals)} == {"Z0", "height"}
    monkeypatch.setattr(M, "WEAK_SENSITIVITY", 0.0)
    assert "Z0" not in {c for _, c in M.held_components(an, vals)}


def test_without_freezing_the_cluttered_cylinder_does_not_settle():
    """The contrast to the stability asserted above: with decisions taken afresh in every round
    (freeze_sigma=0: never frozen), points at the thresholds of the cluttered cylinder keep flipping
    (measured: 6-13 of 350 per round, 1-2.7 σ) and the loop ended not stable (seed 13), saying so."""
    sc, blur, noise, clutter, seed = CASES["cylinder blurred, cluttered"]
    res, truth = run_case(scene_of(sc), blur, noise, clutter, seed, freeze_sigma=0.0, patience=10)
    fine = [r for r in res.rounds[3:] if r.range_px == 4.0]
    assert not any(r.frozen for r in res.rounds)
    # a direction with margin, not one seed's luck in every round: the points changed per fine round
    # are, on average, well above the 1 % at which the loop calls a round settled (measured 6-13 of
    # 350 per round, 2.7 % on average; as a Poisson count over the fine rounds, 1 % is about 4 of its
    # SDs below that mean: false-failure probability about 3e-5)
    assert len(fine) >= 3, res.message
    assert sum(r.n_changed for r in fine) > 0.01 * sum(r.n_used for r in fine), [(r.n_changed, r.n_used) for r in fine]
    # what the loop says follows what it did (deterministic given the rounds)
    assert res.stable == res.message.startswith("stable")
    assert ("not stable" in res.report().message) == (not res.stable)


def _inject(obs, sol, rng, fraction=0.10):
    """Move ``fraction`` of the points (drawn among all) 5-20 px across their curve (as tests/test_robust.py)."""
    cams = sol.analyzed.cameras(sol.values)
    out, masks = [], []
    n_all = sum(o.n for o in obs)
    chosen = np.zeros(n_all, bool)
    chosen[rng.choice(n_all, int(round(fraction * n_all)), replace=False)] = True  # exactly 10 %
    start = np.cumsum([0] + [o.n for o in obs])
    for k, o in enumerate(obs):
        q = o.q.copy()
        m = chosen[start[k]:start[k + 1]]
        t = sol.latents[o][:, 0]
        vals = [sol.values[v] for v in o.curve.vars]
        cam = cams[o.view]
        C = cam.pose.C_world
        h = 1e-4 * max(1.0, float(np.ptp(t)))
        tang = cam.project(o.curve.points(vals, t + h, C)) - cam.project(o.curve.points(vals, t - h, C))
        nrm = np.c_[-tang[:, 1], tang[:, 0]] / np.linalg.norm(tang, axis=1)[:, None]
        size = rng.uniform(5, 20, o.n) * rng.choice([-1, 1], o.n)
        q[m] += size[m, None] * nrm[m]
        out.append(CurvePoints(o.view, o.curve, q, 1.0 / o.sqrt_info[:, 0, 0], label=o.label, t0=o.t0))
        masks.append(m)
    return out, masks


@pytest.mark.parametrize("case", ["cylinder", "complex"])
def test_gross_outliers_are_found_and_do_not_move_the_solution(case):
    """10 % of the measured points moved 5-20 px across their curve: the robust solution (Tukey IRLS +
    Baarda data snooping, α0 = 0.1 %) stays within 2σ of the clean one (where the outliers leave a
    barely seen feature undetermined, both hold what lp.image.measure would); snooping flags ≥ 95 % of
    the outliers; false alarms (flagged points that are neither injected nor rejected in the clean
    solution) stay under 1 % of the inliers."""
    res, truth = result(case)
    obs = res.observations
    held = [(v, c) for v, c, _ in res.held]
    cams = [o.view.intrinsics for o in obs] + [o.view.pose for o in obs]
    present = {v for o in obs for v in o.global_vars()}
    fixed = list(dict.fromkeys(cams)) + [(v, c) for v, c in held if v in present]
    values = res.solution.values
    lm = SolveOptions(method="lm")  # as lp.image.measure solves: plain Gauss-Newton can run away on 10 % gross errors
    clean = solve_robust(Problem(obs, fixed=fixed).analyze(), values, Tukey(), snooping=True, options=lm)
    rng = np.random.default_rng(99)
    dirty, masks = _inject(obs, clean, rng)
    for _ in range(3):
        try:
            sol = solve_robust(Problem(dirty, fixed=fixed).analyze(), values, Tukey(), snooping=True, options=lm)
            break
        except UndeterminedError as exc:
            # the outliers took a barely seen feature's last points: hold what that leaves undetermined,
            # as lp.image.measure does, in both solutions
            assert exc.components, exc
            fixed += [c for c in exc.components if c not in fixed]
            clean = solve_robust(Problem(obs, fixed=fixed).analyze(), values, Tukey(), snooping=True, options=lm)
    else:
        pytest.fail("the robust solution stayed undetermined after holding what it named, three times")
    index = {id(o): k for k, o in enumerate(dirty)}
    flagged = {(index[id(r.observation)], r.row) for r in sol.rejected}
    cindex = {id(o): k for k, o in enumerate(obs)}
    clean_rej = {(cindex[id(r.observation)], r.row) for r in clean.rejected}
    injected = {(k, int(i)) for k, m in enumerate(masks) for i in np.flatnonzero(m)}
    n_all = sum(o.n for o in obs)
    detected = len(flagged & injected) / len(injected)
    false = len(flagged - injected - clean_rej) / (n_all - len(injected))
    assert len(injected) == round(0.1 * n_all)
    # misses: not a draw's luck (each outlier is ≥ 5 px, ≥ 16 σ of a point, against Baarda's 3.29;
    # measured 0 of 42 / 31); false-failure probability < 1e-9
    assert detected >= 0.95, detected
    # false alarms ~ Binomial(inliers, p): p = 0.002, Baarda's α0 = 0.1 % doubled as an allowance for
    # the swamping of 10 % gross errors: false-failure probability 1e-5 (measured 0 of 381 / 283)
    n_false = len(flagged - injected - clean_rej)
    assert n_false <= binom_max(n_all - len(injected), 0.002, 1e-5), false
    for v in clean.analyzed.vars:
        if v not in truth:
            continue
        n1, _, p1, C1, _ = clean.presented(v, scale_by_sigma0=True)
        n2, _, p2, _, _ = sol.presented(v, scale_by_sigma0=True)
        sd = np.sqrt(np.diag(C1))
        ok = sd > 0
        # the robust and the clean solution share 90 % of the points: their difference has an SD of
        # σ √(1/0.9 − 1) = 0.33 σ, so 2 σ is 6 of its SDs: false-failure probability < 1e-7 over the
        # ~30 parameters (measured at most 1.11 σ)
        assert np.all(np.abs(p2 - p1)[ok] < 2 * sd[ok]), (v.label, (p2 - p1)[ok] / sd[ok])


def test_with_a_synthesis_the_weights_do_not_depend_on_the_noise_that_moved_the_points():
    """Six noisy renderings of the sphere's second view, searched at the truth and corrected as
    lp.image.measure does: with the σ of the photograph's noisy response, points found further inwards
    weigh more (correlation of offset and 1/σ² about −0.2, weighted mean 0.016 px inside the
    unweighted one); the σ of the synthetic response that correct_by_synthesis gives them is
    uncorrelated with the offsets (benchmarks/point_weights.py prints both views)."""
    from lp.image.association import AssociationOptions, ImageEvidence, associate, visible
    from lp.image.synthesis import correct_by_synthesis

    part, cams = scene_of("sphere")
    _, truth = part.variables()
    cam = cams[1]
    opt = AssociationOptions(range_px=4.0)
    vis = visible(part, [], cam, opt.spacing, truth, True)
    e, s_photo, s_syn = [], [], []
    for k in range(6):
        img = render(part, cam, "shaded", values=truth, blur_px=1.0, noise_gray=3.0, background=BACKGROUND,
                     seed=[2000 + k, 1]).image
        ev = ImageEvidence(img, opt.sigma, opt.edge_model)
        a = associate(ev, cam, part, truth, [], opt, name=cam.name, visibility=vis)
        photo = [tr.sigma_px.copy() for tr in a.tracks]
        correct_by_synthesis(a, FittedShading(part, {cam.name: img})(cam, truth), ev, opt,
                              background_tolerance=0.5, noisy_copies=4)
        for tr, sp in zip(a.tracks, photo):
            f = tr.found
            e.append(normal_offsets(tr, cam, [truth[v] for v in tr.curve.vars], tr.q[f]))
            s_photo.append(sp[f])
            s_syn.append(tr.sigma_px[f])
    e = np.concatenate(e)
    assert len(e) > 400
    n = len(e)
    # Fisher: atanh(corr) · √(n − 3) ~ N(0, 1) for uncorrelated offsets and weights; the lean (weighted
    # minus plain mean) is Σ (w_i / Σw − 1/n) e_i, of SD sd(e) · √Σ(w_i / Σw − 1/n)² for independent e
    t = z_threshold(1, 1e-5)
    for sig, noisy in ((np.concatenate(s_photo), True), (np.concatenate(s_syn), False)):
        w = 1.0 / sig**2
        corr = np.corrcoef(e, w)[0, 1]
        lean = np.sum(w * e) / np.sum(w) - e.mean()
        z_corr = np.arctanh(corr) * np.sqrt(n - 3)
        z_lean = lean / (e.std(ddof=1) * np.sqrt(np.sum((w / w.sum() - 1 / n) ** 2)))
        if noisy:
            # a direction, with margin: measured corr −0.21 (z −4.4) and lean −0.017 px; false-failure
            # probability about 5e-6 for the correlation's sign (the size, about −0.2, is in
            # benchmarks/point_weights.py: 6 renderings cannot pin it at this α)
            assert corr < 0 and lean < 0, (corr, lean, z_corr, z_lean)
        else:
            # false-failure probability 1e-5 each (|z| < 4.42; measured corr +0.018, lean +0.0005 px).
            # With 449 points this sees a correlation of 0.21 or more only: the photograph's −0.21 is
            # at its edge, so the direction above is what separates the two
            assert abs(z_corr) < t and abs(z_lean) < t, (corr, lean, z_corr, z_lean)


def test_blur_fit_is_not_pulled_by_background_clutter():
    """The blurred, cluttered cylinder case (blur 2 px, noise 5, 8 clutter shapes), fitted at the true
    values: with least squares in the band the clutter next to the outline pulls σ_b low (1.84 px on
    average over these 8 images); Tukey's biweight, the default, keeps it at the blur rendered."""
    part, cams = scene_of("cylinder")
    _, truth = part.variables()
    _, blur, noise, clutter, _ = CASES["cylinder blurred, cluttered"]
    robust, squares = [], []
    for seed in (30, 31, 33, 34):
        for i, c in enumerate(cams):
            img = render(part, c, "shaded", values=truth, blur_px=blur, noise_gray=noise, clutter=clutter,
                         background=BACKGROUND, seed=[seed, i]).image
            cover, S = lambert_layers(part, c, truth)
            robust.append(fit_shading(img, cover, S).blur_px)
            squares.append(fit_shading(img, cover, S, tukey_c=None).blur_px)
    robust, squares = np.array(robust), np.array(squares)
    # measured: robust 1.980 ± 0.012 (SD of one image), so 0.05 off the mean is 7 SDs of the mean of 8
    # and a SD of 0.05 is 4 times the measured: false-failure probability < 1e-10
    assert abs(robust.mean() - blur) < 0.05 and robust.std() < 0.05, robust
    # a direction with margin, not a fixed figure: least squares is pulled below the robust fit
    # (measured mean 1.845 against 1.980, paired difference 0.135 with an SD of 0.093 per image, 0.033
    # for the mean of 8: 4.1 SDs; false-failure probability about 2e-5)
    assert squares.mean() < robust.mean(), (squares, robust)


def test_without_the_synthesis_correction_shaded_outlines_shrink_the_sphere():
    """Documents the photometric bias: the same sphere images without the correction give a radius
    several σ too small (the outline points sit 0.2-0.3 px inside the true outline; −64 σ here)."""
    sc, blur, noise, clutter, seed = CASES["sphere"]
    res, truth = run_case(scene_of("sphere"), blur, noise, clutter, seed, synthesize=False)
    z = z_scores(res, truth)
    # a systematic bias, not a draw: measured z −63.9 (−1.1 with the correction, same images); the
    # margin to −20 is 44 σ of an honest z's unit spread (false-failure probability < 1e-300)
    assert z["s.radius"] < -20.0, z


def test_overlays_step_and_summary(tmp_path):
    res, truth = result("complex")
    paths = res.write(tmp_path, stem="table11")
    img = cv2.imread(str(paths["overlay cam0"]))
    assert img.shape == (480, 640, 3)
    # green model edges are drawn
    g = (img[:, :, 1] > 180) & (img[:, :, 0] < 120) & (img[:, :, 2] < 120)
    assert g.sum() > 500
    import cadquery as cq

    shape = cq.importers.importStep(str(paths["step"]))
    assert shape.val().Volume() > 0
    rep = res.report(truth=truth)
    text = rep.to_text()
    assert "is held (not determined" in text or not res.held
    summary = res.summary()
    assert summary["rounds"] and summary["images"][0]["features"]
    assert summary["stable"] and summary["n_rounds"] == len(res.rounds)
    assert summary["last_changed"] == summary["rounds"][-1]["added"] + summary["rounds"][-1]["dropped"] + \
        summary["rounds"][-1]["moved"]


SMALL_SCENE = SMALL_CYLINDER_SCENE


@pytest.fixture(scope="module")
def small_scene(tmp_path_factory):
    d = tmp_path_factory.mktemp("measure_cli")
    scene = d / "cyl.toml"
    scene.write_text(SMALL_SCENE)
    entry = load_part(scene).entry
    cams = list(load_cameras(scene).cameras().values())
    for i, c in enumerate(cams):
        r = render(entry.node, c, "shaded", values=entry.design, blur_px=1.0, noise_gray=3.0, background=BACKGROUND,
                   seed=[5, i])
        r.write(d / f"{c.name}.png")
    return d, scene


@pytest.mark.parametrize("synth", [["--synthesize", "shaded", "--blur", "1"], ["--synthesize", "fitted"]])
def test_cli_measure_writes_report_overlays_and_step(small_scene, capsys, synth):
    from lp.cli import main

    d, scene = small_scene
    out = d / ("out_" + synth[1])
    code = main(["measure", "--part", str(scene), "--cameras", str(scene), str(d / "left.png"), str(d / "right.png"),
                 "--out", str(out), "--json", str(out / "report.json"), *synth, "--quiet"])
    assert code == 0
    for name in ("overlay_left.png", "overlay_right.png", "cyl.step", "measure.json", "report.txt", "report.json"):
        assert (out / name).is_file(), name
    import json

    rep = json.loads((out / "report.json").read_text())
    # one render seed: over render seeds 5-16 (benchmarks/measure_cli_sweep.py) the radius's z is
    # −0.29 ± 1.39 and the height's +0.52 ± 1.25, and this seed (5) is the worst, −2.69 and +2.74
    z = {}
    for name, truth in (("radius", 300.0), ("height", 400.0)):
        p = [p for p in rep["parameters"] if p["name"] == name][0]
        z[name] = (p["value"] - truth) / p["sigma"]
    assert_z_within(z, 4e-6, rep["parameters"])  # false-failure probability 4e-6 (Šidák over 2: 4.75)


@pytest.mark.parametrize("mutate,fragment", [
    (lambda d, a: a.__setitem__(-1, str(d / "missing.png")), "missing.png: file not found"),
    (lambda d, a: a.__setitem__(a.index("--cameras") + 1, str(d / "nothing.toml")), "nothing.toml: file not found"),
    (lambda d, a: a.extend(["--ranges", "8,-1"]), "--ranges"),
    (lambda d, a: a.extend(["--hold", "c.spin"]), "--hold"),
])
def test_cli_measure_bad_input_is_one_line_with_exit_2(small_scene, capsys, mutate, fragment):
    from lp.cli import main

    d, scene = small_scene
    args = ["measure", "--part", str(scene), "--cameras", str(scene), "--out", str(d / "bad"), "--quiet",
            str(d / "left.png"), str(d / "right.png")]
    mutate(d, args)
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("lp: error:") and "\n" not in err and fragment in err, err


def test_cli_measure_rejects_an_image_of_the_wrong_size(small_scene, capsys):
    from lp.cli import main

    d, scene = small_scene
    cv2.imwrite(str(d / "small.png"), np.zeros((100, 120), np.uint8))
    args = ["measure", "--part", str(scene), "--cameras", str(scene), "--quiet", "--out", str(d / "bad"),
            str(d / "left.png"), str(d / "small.png")]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "small.png" in err and "120 x 100" in err and "image_width 400" in err


def test_points_next_to_a_leaf_the_image_shows_nowhere_near_its_model_are_rejected():
    """Seed 24 of the Table 11 object: none of the 7 samples of cylinder 1's outline in cam0 (the
    cylinder right under the frustum, of its bottom radius, mostly hidden by the box) finds an edge
    within the search range of its 3 %-off start, so it is in no observation and stays there. Its
    model then sits next to the frustum's bottom rim where the photograph has none, and without the
    "near a lost leaf" test the frustum's Z0 ends −4.0 σ off. With it, the points within the search
    range + 3 px of cylinder 1's edges and outlines in cam0 are rejected, and every parameter ends
    within 3 σ in this seed (asserted: within the Šidák threshold). The overlay of cam0 draws the lost cylinder in orange."""
    from lp.image.association import NEAR_LOST
    from lp.image.leaves import lost_leaves

    # the frustum's base is also cylinder 1's top rim: with the points of those shared edges unused
    # (test_an_edge_of_two_leaves_is_not_used) the frustum's Z0 is held, so the contrast is made
    # with them in use
    res, truth = run_case(scene_of("complex"), 1.0, 3.0, 0, 24, shared_edges=False)
    assert res.stable, res.message
    cyl1 = res.variables["cylinder1"]
    cam0 = res.associations[0]
    assert lost_leaves(cam0, cam0.options.min_points) == {cyl1}
    near = [tr for tr in cam0.tracks if np.any(tr.status == NEAR_LOST)]
    assert near and all(cyl1 not in tr.curve.vars for tr in near)
    assert not any(np.any(tr.status == NEAR_LOST) for tr in res.associations[1].tracks)
    assert any("cylinder 'cylinder1' is held whole (no edge or outline" in s for s in res.held_sentences())

    def orange(img):  # the overlay draws a lost leaf's edges and outlines in orange (BGR 0, 140, 255)
        b, g, r = (img[:, :, k].astype(int) for k in range(3))
        return int(np.sum((r > 200) & (g > 90) & (g < 190) & (b < 80)))

    assert orange(res.overlay(0)) > 30 and orange(res.overlay(1)) == 0
    assert [im["lost_leaves"] for im in res.summary()["images"]] == [["cylinder1"], []]
    # false-failure probability 4e-6 for an honest estimator (Šidák over the free parameters)
    assert_z_within(z_scores(res, truth), 4e-6, "seed 24")
    # the contrast without the "near a lost leaf" test (frustum Z0 at −3.9 σ in this seed, held with
    # it) is one seed's draw, inside the Šidák threshold (5.23 for its 23 parameters): it is in the
    # benchmarks, .venv/bin/lp sweep complex 24 25 --show frustum.Z0
    #   --set near_lost_px=None --set shared_edges=False


def test_an_edge_of_two_leaves_is_not_used():
    """The Table 11 frustum stands on cylinder 1, of its bottom radius: its base circle is cylinder
    1's top rim too, over the box (edges 5 and 6, box top ∩ cone) and beside it (edge 17, the
    frustum's own bottom rim). Which leaf such a crease shows cannot be told, and using it as the
    frustum's bottom rim pinned the frustum's Z0 and height by a few points of a crease whose B-rep
    changes with every small offset of either leaf. Seed 54: in use, the frustum's Z0 ends −3.7 σ off;
    not used (the default), the frustum's Z0 is held by the rank check and every parameter ends
    within 3 σ (seeds 16-55 with the rank-check fixes: 34 of 40 within 3 σ against 31 with them in
    use; 35 with the round-off hold too)."""
    from lp.image.association import SHARED
    from lp.image.leaves import shared_edges

    res, truth = run_case(scene_of("complex"), 1.0, 3.0, 0, 54)
    assert res.stable, res.message
    shared = shared_edges(res.features)
    assert sorted(k.split(" (")[0] for k in shared) == ["edge 17", "edge 5", "edge 6"]
    assert all(v == ["cylinder1"] for v in shared.values())
    marked = 0
    for a in res.associations:
        for tr in a.tracks:
            if tr.key in shared:  # searched (their samples may still be crowded), never used
                assert not tr.found.any()
                marked += int(np.sum(tr.status == SHARED))
            else:
                assert not np.any(tr.status == SHARED)
    assert marked >= 10
    assert ("frustum", "Z0") in {(v.name, c) for v, c, why in res.held if why.startswith("not determined")}
    assert sum("is not used: it lies on 'cylinder1' too" in s for s in res.report().undetermined) == 3
    assert res.summary()["shared_edges"] == shared
    # false-failure probability 4e-6 for an honest estimator (Šidák over the free parameters)
    assert_z_within(z_scores(res, truth), 4e-6, "seed 54")
    # the contrast with the shared edges in use (frustum Z0 at −3.7 σ in this seed) is one seed's
    # draw, not a systematic bias to assert: it is in the benchmarks,
    #   .venv/bin/lp sweep complex 54 55 --set shared_edges=False --show frustum.Z0


def test_complex_object_with_seed_17():
    """Seed 17 once ended with the frustum's Y0 about 9.6 σ off (under a 10-round setting); kept as a case."""
    res, truth = run_case(scene_of("complex"), 1.0, 3.0, 0, 17)
    assert res.stable, res.message
    # false-failure probability 4e-6 for an honest estimator (Šidák over the free parameters); the
    # regression it guards against (9.6 σ) is far outside that threshold (about 5.3 σ for 30)
    assert_z_within(z_scores(res, truth), 4e-6, "seed 17")


def test_a_step_that_breaks_the_b_rep_is_shortened():
    """A round's solution that leaves the part without a B-rep (here the bore grew to swallow the
    block: the difference is empty) is not taken whole: the loop keeps the largest of 1/2, 1/4, ... of
    the step that still builds (radius 20 → 200 mm, corners at 70.7 mm: 1/4, radius 65 mm)."""
    from lp.primitives import cad
    from lp.image.measure import _buildable_step
    from lp.variables import Values

    def part(r):
        return Box("block", 100, 100, 100) - Cylinder("bore", r, 300).translate((0, 0, -100))

    variables, old = part(20.0).variables()
    _, big = part(200.0).variables()
    new = Values({variables[v.name]: x for v, x in big.items()})
    with pytest.raises(ValueError):
        cad.build_solid(part(20.0), new)
    vals, step = _buildable_step(part(20.0), old, new)
    assert step == 0.25
    bore = variables["bore"]
    assert np.allclose(vals[bore], old[bore] + 0.25 * (new[bore] - old[bore]))
    cad.build_solid(part(20.0), vals)
    assert _buildable_step(part(20.0), old, old) == (old, 1.0)
