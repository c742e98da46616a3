"""Tests of the maximum-likelihood line calibration (issue 21: lp.calibration.vanishing): noise-free recovery
of f, the principal point, the distortion and R from segments alone, the translation by eq. 13 after the
refinement, the principal point held at the image centre, an outlying segment found by Baarda's w, the
weak-geometry warning, several views of one camera adjusted together, the command line, and a Monte
Carlo of the predicted σ of f, u0, v0 against their scatter.
"""
from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from lp import cli
from lp.calibration.common import CalibrationError
from lp.calibration.data import CalibrationData, Segment, write_lines_csv
from lp.calibration.simulate import cube_data, manhattan_data, table1_camera
from lp.calibration.vanishing import W_CRITICAL, WEAK_ANGLE_DEG, calibrate_lines_ml, weak_directions
from lp.camera import Camera, Intrinsics, Pose
from lp.problem import SolveOptions
from lp.variables import IntrinsicsVar

from stats import assert_mahalanobis, assert_z_within, std_ratio_band


def room_camera(k1=0.0, C=(2600.0, -1600.0, 1900.0), target=(400.0, 500.0, 300.0), name="room", cx=330.0, cy=235.0):
    """A 640 x 480 camera, f = 800 px, looking into the Manhattan scene [0, 1000]³ from a generic direction."""
    pose = Pose.look_at(np.array(C), np.array(target), (0.0, 0.0, 1.0))
    return Camera(Intrinsics(800.0, 800.0, cx, cy, k1=k1, width=640, height=480), pose, name=name)


def noisy(d0: CalibrationData, sigma: float, rng) -> CalibrationData:
    """A copy of ``d0`` with Gaussian noise ``sigma`` px on every segment endpoint."""
    d = copy.copy(d0)
    d.segments = [Segment(s.view, s.p1 + rng.normal(0, sigma, 2), s.p2 + rng.normal(0, sigma, 2), s.direction, s.line,
                          s.where) for s in d0.segments]
    d.sigma_px = sigma
    return d


def test_noise_free_recovery_of_f_principal_point_distortion_and_rotation():
    cam = room_camera(k1=-0.08)
    d = manhattan_data(cam, 8, 0.0, np.random.default_rng(7))
    res = calibrate_lines_ml(d, terms=("k1",))
    i = res.intrinsics
    assert abs(i.fx - 800) < 1e-7 and abs(i.fy - 800) < 1e-7
    assert abs(i.cx - 330) < 1e-7 and abs(i.cy - 235) < 1e-7 and abs(i.k1 + 0.08) < 1e-10
    assert np.abs(res.poses[0].R_cam_world - cam.pose.R_cam_world).max() < 1e-10
    # the linear start could not estimate k1 (one segment per line: no plumb-line) and is off
    assert abs(res.details["linear"]["fx"] - 800) > 1.0 and res.details["linear"]["k1"] == 0.0
    assert res.tvec_undetermined == ("room",) and res.rms_of == "lines" and res.rms_px < 1e-8
    ml = res.details["ml"]
    assert ml["dof"] == len(d.segments) * 2 - len(d.segments) - 3 - 3 - 1  # endpoints − lines − R − (f, u0, v0) − k1
    assert ml["warnings"] == [] and ml["flagged_segments"] == []


def test_translation_by_eq13_after_the_refinement():
    cam = table1_camera(k1=-0.05)
    d = cube_data(cam)
    res = calibrate_lines_ml(d, terms=("k1",))
    assert res.tvec_undetermined == () and res.rms_of == "points" and res.rms_px < 1e-8
    assert np.abs(res.poses[0].C_world - cam.pose.C_world).max() < 1e-7
    assert np.abs(res.poses[0].R_cam_world - cam.pose.R_cam_world).max() < 1e-11


def test_principal_point_held_at_the_image_centre():
    cam = room_camera(cx=319.5, cy=239.5)
    d0 = manhattan_data(cam, 8, 0.0, np.random.default_rng(7))
    d = noisy(d0, 0.3, np.random.default_rng(1))
    free = calibrate_lines_ml(d, terms=())
    held = calibrate_lines_ml(d, terms=(), fix_principal_point=True)
    assert (held.intrinsics.cx, held.intrinsics.cy) == (319.5, 239.5)
    assert held.sigma["cx"] is None and held.sigma["cy"] is None and held.details["ml"]["principal_point_fixed"]
    assert any("held at the image centre" in n for n in held.notes)
    assert free.sigma["cx"] > 0 and free.intrinsics.cx != 319.5
    # z of f against the truth (a posteriori σ), false-failure probability 4e-6 (normal)
    assert_z_within({"fx": (held.intrinsics.fx - 800) / held.sigma["fx"]}, 4e-6)
    with pytest.raises(CalibrationError, match="image size"):
        d2 = copy.copy(d)
        d2.size = None
        calibrate_lines_ml(d2, terms=(), fix_principal_point=True)


def test_an_outlying_segment_has_the_largest_w_and_is_flagged():
    cam = room_camera()
    d0 = manhattan_data(cam, 8, 0.0, np.random.default_rng(7))
    d = noisy(d0, 0.2, np.random.default_rng(4))
    k = 5
    s = d.segments[k]
    t = (s.p2 - s.p1) / np.linalg.norm(s.p2 - s.p1)
    d.segments[k] = Segment(s.view, s.p1, s.p2 + 4.0 * np.array([-t[1], t[0]]), s.direction, s.line, s.where)
    res = calibrate_lines_ml(d, terms=())
    w = res.details["ml"]["segment_w"]
    # a 4 px (20 σ) shift across the line: its w is far above the critical 3.29 and every other one's;
    # false-failure probability < 1e-9 (the others' w are N(0, 1) apart from the outlier's pull)
    assert max(w, key=lambda i: w[i] or 0) == k and w[k] > 3 * W_CRITICAL
    assert k in res.details["ml"]["flagged_segments"]


def test_weak_geometry_is_named_with_the_sigma_of_f():
    # the camera looks almost horizontally: the vertical (Z) lines are 0.9° from parallel to the image plane
    cam = room_camera(C=(2600.0, -1600.0, 450.0), target=(400.0, 500.0, 400.0))
    ang = weak_directions(cam.pose.R_cam_world)
    assert ang["Z"] < 1.0 and min(ang["X"], ang["Y"]) > 40
    d = noisy(manhattan_data(cam, 8, 0.0, np.random.default_rng(7)), 0.3, np.random.default_rng(2))
    res = calibrate_lines_ml(d, terms=(), scale_by_sigma0=False)
    (w,) = res.details["ml"]["warnings"]
    sf = res.details["ml"]["sigma_f_percent"]
    assert "direction Z is 0.8°" in w and f"σ(f) = {sf:.2f} %" in w and "σ(u0, v0)" in w
    assert w in res.notes
    good = calibrate_lines_ml(noisy(manhattan_data(room_camera(), 8, 0.0, np.random.default_rng(7)), 0.3,
                                    np.random.default_rng(2)), terms=(), scale_by_sigma0=False)
    assert good.details["ml"]["warnings"] == [] and min(weak_directions(good.poses[0].R_cam_world).values()) > WEAK_ANGLE_DEG
    # the (a priori) σ says it too: the principal point along the finite vanishing points' line goes first
    assert res.sigma["cx"] > 5 * good.sigma["cx"] and res.sigma["fx"] > good.sigma["fx"]


def test_several_views_of_one_camera_adjusted_together():
    cams = [room_camera(name="a"), room_camera(C=(-1500.0, -2200.0, 2100.0), target=(500.0, 400.0, 300.0), name="b")]
    segs = []
    for c, seed in zip(cams, (7, 8)):
        segs += manhattan_data(c, 8, 0.0, np.random.default_rng(seed)).segments
    d = CalibrationData(points={}, segments=segs, size=(640, 480))
    res = calibrate_lines_ml(d, terms=())
    assert res.view_names == ["a", "b"] and res.tvec_undetermined == ("a", "b")
    i = res.intrinsics
    assert abs(i.fx - 800) < 1e-7 and abs(i.cx - 330) < 1e-7 and abs(i.cy - 235) < 1e-7
    for p, c in zip(res.poses, cams):
        assert np.abs(p.R_cam_world - c.pose.R_cam_world).max() < 1e-10
    # two views in one adjustment: σ of f below that of each view alone (same σ a priori)
    one = calibrate_lines_ml(CalibrationData(points={}, segments=[s for s in segs if s.view == "a"], size=(640, 480)),
                             terms=(), scale_by_sigma0=False)
    both = calibrate_lines_ml(d, terms=(), scale_by_sigma0=False)
    assert both.sigma["fx"] < 0.9 * one.sigma["fx"]


def test_cli_lines_refines_by_default_and_reports(capsys, tmp_path):
    cam = room_camera(k1=-0.05)
    d = noisy(manhattan_data(cam, 8, 0.0, np.random.default_rng(7)), 0.3, np.random.default_rng(3))
    lines = tmp_path / "seg.csv"
    write_lines_csv(lines, d.segments)
    j = tmp_path / "r.json"
    code = cli.main(["calibrate", "lines", "--lines", str(lines), "--size", "640x480", "--sigma-px", "0.3",
                     "--line-terms", "k1", "--json", str(j)])
    out, err = capsys.readouterr()
    assert code == 0, err
    doc = json.loads(j.read_text())
    assert doc["sigma"]["fx"] > 0 and doc["sigma"]["cx"] > 0 and doc["sigma"]["k1"] > 0
    assert doc["views"][0]["tvec"] is None
    ml = doc["details"]["ml"]
    assert set(ml) >= {"sigma0", "sigma_f_percent", "segment_w", "flagged_segments", "warnings"}
    assert len(ml["segment_w"]) == len(d.segments)
    assert "Maximum-likelihood line refinement" in out and "σ(f) =" in out and "Baarda w" in out
    # z of f, u0, v0, k1 against the truth (a posteriori σ), false-failure probability 4e-6 (Šidák over 4)
    c, sg = doc["camera"], doc["sigma"]
    truth = {"fx": 800.0, "cx": 330.0, "cy": 235.0, "k1": -0.05}
    assert_z_within({k: (c[k] - v) / sg[k] for k, v in truth.items()}, 4e-6)
    code = cli.main(["calibrate", "lines", "--lines", str(lines), "--size", "640x480", "--linear", "--json", str(j)])
    capsys.readouterr()
    assert code == 0 and "ml" not in json.loads(j.read_text())["details"]
    code = cli.main(["calibrate", "lines", "--lines", str(lines), "--size", "640x480", "--fix-principal-point",
                     "--json", str(j)])
    capsys.readouterr()
    doc = json.loads(j.read_text())
    assert code == 0 and doc["camera"]["cx"] == 319.5 and doc["sigma"]["cx"] is None
    code = cli.main(["calibrate", "dlt", "--lines", str(lines), "--fix-principal-point"])
    assert code == 2 and "only for the lines method" in capsys.readouterr().err


def test_monte_carlo_predicted_sigma_of_f_and_principal_point_matches_the_scatter():
    """200 trials of one Manhattan scene (24 segments, 0.5 px noise on every endpoint): the a priori σ of f,
    u0, v0 predicted by the maximum-likelihood refinement against the standard deviation of the
    estimates. Each ratio in its χ²(199) band at α = 1e-5 (Šidák over 3: [0.78, 1.24]; the issue's
    [0.9, 1.1] would be a 2-σ band of a 200-trial ratio, false-failure probability ~5 % per ratio), and
    the pooled Mahalanobis statistic about the mean (χ²(597)) in its band at α = 1e-5."""
    cam = room_camera()
    d0 = manhattan_data(cam, 8, 0.0, np.random.default_rng(7))
    opt = SolveOptions(method="gn", xtol=1e-6, max_iterations=50)
    est, pred, covs = [], [], []
    for s in range(200):
        d = noisy(d0, 0.5, np.random.default_rng(2100 + s))
        rr = calibrate_lines_ml(d, terms=(), scale_by_sigma0=False, options=opt, with_report=False).refinement
        assert rr.converged
        est.append([rr.intrinsics.fx, rr.intrinsics.cx, rr.intrinsics.cy])
        pred.append([rr.sigma["fx"], rr.sigma["cx"], rr.sigma["cy"]])
        iv = next(v for v in rr.solution.analyzed.vars if isinstance(v, IntrinsicsVar))
        idx = np.asarray(rr.solution.analyzed.full_index(iv))[[0, 2, 3]]
        covs.append(rr.solution.covariance(False)[np.ix_(idx, idx)])
    est = np.array(est)
    ratio = np.std(est, axis=0, ddof=1) / np.mean(pred, axis=0)
    lo, hi = std_ratio_band(len(est), 1e-5, k=3)  # false-failure probability 1e-5 (χ²(199), Šidák over 3)
    assert np.all((ratio > lo) & (ratio < hi)), ratio
    # false-failure probability 1e-5 (χ²(597) band of the pooled Mahalanobis statistic about the mean)
    assert_mahalanobis(est, np.mean(covs, axis=0), 1e-5, centred=True)


def test_cli_segments_from_a_rendered_photograph_with_overlay(capsys, tmp_path):
    """A rendered room corner (chessboard-tiled floor and walls, k1 = −0.05, grey-level noise 2): LSD's
    segments, clustered into three directions without labels, then the refinement with k1 free."""
    import cv2

    from lp.calibration.simulate import render_room_corner, room_corner_camera

    cam = room_corner_camera(k1=-0.05)
    photo = tmp_path / "corner.png"
    cv2.imwrite(str(photo), render_room_corner(cam, tile=500.0, supersample=2, noise=2.0, rng=np.random.default_rng(5)))
    j, ov, y = tmp_path / "c.json", tmp_path / "ov.png", tmp_path / "c.yaml"
    code = cli.main(["calibrate", "lines", "--image", str(photo), "--line-terms", "k1", "--sigma-px", "0.3",
                     "--json", str(j), "--overlay", str(ov), "--yaml", str(y)])
    out, err = capsys.readouterr()
    assert code == 0, err
    doc = json.loads(j.read_text())
    c, i = doc["camera"], cam.intrinsics
    assert doc["image_size"] == [640, 480]
    assert abs(c["fx"] - i.fx) < 0.005 * i.fx  # measured 0.10 %
    assert np.hypot(c["cx"] - i.cx, c["cy"] - i.cy) < 3.0  # measured 0.3 px
    assert abs(c["k1"] - i.k1) < 0.01  # measured 0.0017
    used = doc["details"]["views"]["corner"]["segments_used"]
    assert all(len(v) >= 10 for v in used.values())
    # the clustered axes are named arbitrarily: each of the true axes is one of the found ones (up to sign)
    from lp.scene.opencv import read_camera_yaml
    R = Pose.from_rt(doc["views"][0]["rvec"], [0, 0, 0]).R_cam_world
    P = np.abs(R.T @ cam.pose.R_cam_world)
    assert np.allclose(np.sort(P, axis=1)[:, -1], 1.0, atol=1e-3) and np.allclose(P.sum(axis=0), 1.0, atol=1e-2)
    pic = cv2.imread(str(ov))
    assert pic.shape == (480, 640, 3)
    colours = {tuple(int(x) for x in px) for px in pic.reshape(-1, 3)[::7]}
    assert (40, 40, 230) in colours and (40, 190, 40) in colours and (230, 120, 30) in colours
    assert isinstance(read_camera_yaml(y), Intrinsics)  # lines alone: no translation
    assert "LSD segment" in out or "corner.png" in out
    code = cli.main(["calibrate", "dlt", "--image", str(photo)])
    assert code == 2 and "only for the lines method" in capsys.readouterr().err
    code = cli.main(["calibrate", "lines", "--image", str(tmp_path / "missing.png")])
    assert code == 2 and "missing.png" in capsys.readouterr().err


def test_cli_two_photographs_of_one_camera(capsys, tmp_path):
    import cv2

    from lp.calibration.simulate import render_room_corner, room_corner_camera

    cams = [room_corner_camera(name="a"), room_corner_camera(C=(1900.0, 2300.0, 1300.0), target=(250.0, 300.0, 350.0),
                                                             name="b")]
    photos = []
    for c in cams:
        photos.append(tmp_path / f"{c.name}.png")
        cv2.imwrite(str(photos[-1]), render_room_corner(c, tile=500.0, supersample=2, noise=2.0))
    j, ov = tmp_path / "c.json", tmp_path / "ov"
    code = cli.main(["calibrate", "lines", "--image", str(photos[0]), "--image", str(photos[1]), "--line-terms", "none",
                     "--sigma-px", "0.3", "--json", str(j), "--overlay", str(ov)])
    out, err = capsys.readouterr()
    assert code == 0, err
    doc = json.loads(j.read_text())
    assert [v["name"] for v in doc["views"]] == ["a", "b"] and all(v["tvec"] is None for v in doc["views"])
    i = cams[0].intrinsics
    assert abs(doc["camera"]["fx"] - i.fx) < 0.005 * i.fx and np.hypot(doc["camera"]["cx"] - i.cx,
                                                                    doc["camera"]["cy"] - i.cy) < 3.0
    assert sorted(p.name for p in ov.iterdir()) == ["a.png", "b.png"]
    assert "view b" in out or "b:" in out


def _scene(name, k1=-0.03, seed=5):
    """A rendered Manhattan photograph (issue 21's "box of boxes" or "building facade"), its true camera."""
    from lp.calibration import simulate as sim

    if name == "boxes":
        cam = sim.box_of_boxes_camera(k1=k1)
        return cam, sim.render_box_of_boxes(cam, supersample=3, noise=2.0, rng=np.random.default_rng(seed))
    cam = sim.facade_camera(k1=k1)
    return cam, sim.render_facade(cam, supersample=3, noise=2.0, rng=np.random.default_rng(seed))


@pytest.mark.parametrize("scene", ["boxes", "facade"])
def test_rendered_box_of_boxes_and_facade_through_the_segment_detector(scene):
    """The two other scenes of issue 21's evidence, rendered by lp.sim.render's rasteriser (a distant light, k1 =
    −0.03, grey-level noise 2), through what ``lp calibrate lines --image`` runs: LSD's segments, unlabelled,
    clustered into three directions, the linear start and the refinement with k1 free. Deterministic (fixed
    seeds). Measured: f −0.098 % / +0.067 %, principal point 1.03 / 1.73 px off, k1 −0.0358 / −0.0355 (boxes /
    facade; table in docs/calibration.md)."""
    from lp.calibration.lines import detect_segments

    cam, img = _scene(scene)
    segs = detect_segments(img, view=scene, source=f"{scene}.png")
    d = CalibrationData(points={}, segments=segs, size=(640, 480), sigma_px=0.3)
    res = calibrate_lines_ml(d, terms=("k1",), with_report=False)
    i, t = res.intrinsics, cam.intrinsics
    assert res.refinement.converged and res.tvec_undetermined == (scene,)
    assert abs(i.fx - t.fx) < 0.005 * t.fx
    assert np.hypot(i.cx - t.cx, i.cy - t.cy) < 3.0
    assert abs(i.k1 - t.k1) < 0.01  # measured 0.0058 (boxes), 0.0055 (facade)
    used = res.details["views"][scene]["segments_used"]
    assert all(len(v) >= 20 for v in used.values()), {a: len(v) for a, v in used.items()}
    assert res.details["ml"]["warnings"] == []  # every direction at least 20° from the image plane
    # the clustered axes are a signed permutation of the true ones
    P = np.abs(res.poses[0].R_cam_world.T @ cam.pose.R_cam_world)
    assert np.allclose(np.sort(P, axis=1)[:, -1], 1.0, atol=1e-3) and np.allclose(P.sum(axis=0), 1.0, atol=1e-2)


def test_cli_box_of_boxes_photograph_with_overlay(capsys, tmp_path):
    """``lp calibrate lines --image boxes.png --overlay``: the same numbers as the library path, and the
    overlay shows the three directions' colours."""
    import cv2

    cam, img = _scene("boxes")
    photo = tmp_path / "boxes.png"
    cv2.imwrite(str(photo), img)
    j, ov = tmp_path / "b.json", tmp_path / "ov.png"
    code = cli.main(["calibrate", "lines", "--image", str(photo), "--line-terms", "k1", "--sigma-px", "0.3",
                     "--json", str(j), "--overlay", str(ov)])
    out, err = capsys.readouterr()
    assert code == 0, err
    doc = json.loads(j.read_text())
    c, i = doc["camera"], cam.intrinsics
    assert abs(c["fx"] - i.fx) < 0.005 * i.fx  # measured 0.098 %
    assert np.hypot(c["cx"] - i.cx, c["cy"] - i.cy) < 3.0  # measured 1.03 px
    assert doc["views"][0]["tvec"] is None
    pic = cv2.imread(str(ov))
    assert pic.shape == (480, 640, 3)
    colours = {tuple(int(x) for x in px) for px in pic.reshape(-1, 3)[::5]}
    assert (40, 40, 230) in colours and (40, 190, 40) in colours and (230, 120, 30) in colours
    assert "Maximum-likelihood line refinement" in out


def test_segments_and_overlay_of_grey_alpha_and_16_bit_photographs():
    """A grey + alpha PNG (2 channels) and a 16-bit grey photograph give the same segments as the 8-bit
    grey one to 0.05 px (cvtColor refused 2 channels; 16 bits are stretched to 8), and the overlay is 8-bit BGR."""
    from lp.calibration.lines import detect_segments, overlay_segments

    g = np.zeros((120, 160), np.uint8)
    g[30:90, 40:120] = 200
    def ends(img):
        return np.array([[*s.p1, *s.p2] for s in detect_segments(img)])

    ref = ends(g)
    assert len(ref) >= 4
    ga = np.dstack([g, np.full_like(g, 255)])
    g16 = g.astype(np.uint16) * 257
    for img in (ga, g16):
        e = ends(img)   # 16 bits are stretched to 0-255 (another contrast): LSD's ends move a little
        assert e.shape == ref.shape and np.abs(e - ref).max() < 0.05
        ov = overlay_segments(img, detect_segments(img), {})
        assert ov.shape == (120, 160, 3) and ov.dtype == np.uint8


def _half_pixel_draws(name, segs, used, draws, seed):
    """``draws`` copies of the clustered segments ``segs`` (their directions as labels, from ``used``) with
    0.5 px Gaussian noise on both coordinates of every endpoint, σ = 0.5 px stated."""
    lab = [Segment(segs[i].view, segs[i].p1, segs[i].p2, a, None, segs[i].where) for a, idx in used.items() for i in idx]
    for k in range(draws):
        rng = np.random.default_rng(seed + k)
        yield CalibrationData(points={}, size=(640, 480), sigma_px=0.5, segments=[
            Segment(s.view, s.p1 + rng.normal(0, 0.5, 2), s.p2 + rng.normal(0, 0.5, 2), s.direction, None, s.where)
            for s in lab])


def _radius_sf(C, r, n=20000):
    """P(|e| > r) for e ~ N(0, C) in 2D (the radius of a correlated 2D normal), by quadrature over the angle:
    (1 / (2π √det C)) ∫ exp(−r² q(θ) / 2) / q(θ) dθ with q(θ) = cos²θ / w1 + sin²θ / w2 (w the eigenvalues of C)."""
    w = np.linalg.eigvalsh(C)
    th = (np.arange(n) + 0.5) * (2 * np.pi / n)
    q = np.cos(th) ** 2 / w[0] + np.sin(th) ** 2 / w[1]
    return float(np.mean(np.exp(-0.5 * r * r * q) / q) / np.sqrt(w[0] * w[1]))


def test_line_rich_room_corner_through_the_image_path_and_with_half_pixel_endpoint_noise():
    """Issue 21's evidence on the line-rich room corner (lp.calibration.simulate.render_line_rich: floor and two
    walls covered by a weave of 15 mm stripes in 1 m blocks, 640 × 480, f = 520 px, k1 = −0.03, principal
    point (+7, −5) px off the centre): what ``lp calibrate lines --image`` runs (LSD, unlabelled clustering,
    linear start, the refinement with k1 free; σ = 0.5 px a priori), then 0.5 px of Gaussian noise on both
    coordinates of every kept endpoint (the clustered directions as labels), refined again.

    Measured (benchmarks/one_photo_calibration.py --scenes room): about 1100 segments, a priori σ(f) 0.097 %,
    σ(u0, v0) (0.67, 0.61) px at 0.5 px: the bounds (f 0.5 %, principal point 3 px) are 5.2 σ and about
    4.6 σ, and the test asserts that they are (≥ 4.8 σ for f; P(|e| > 3 px) < 2.5e-5 for the principal point
    with its predicted covariance, 2.0e-5 measured). False-failure probability: 2e-7 (f, normal) + < 2.5e-5
    (the principal point's radius) for the one draw (docs/testing.md's ledger; more draws would not fit the
    suite's budget: the benchmark runs them, ``--draws``). The clean run is
    deterministic (fixed render seed). The command line itself runs on a rendered photograph in
    test_cli_segments_from_a_rendered_photograph_with_overlay and test_cli_box_of_boxes_photograph_with_overlay
    (its precision report on a thousand segments costs minutes and gigabytes: docs/calibration.md)."""
    from lp.calibration.lines import detect_segments
    from lp.calibration.simulate import line_rich_camera, render_line_rich

    cam = line_rich_camera("room")
    img = render_line_rich("room", cam, rng=np.random.default_rng(5))
    segs = detect_segments(img, view="room", source="room.png")
    opt = SolveOptions(method="gn", xtol=1e-6, max_iterations=50)
    clean = calibrate_lines_ml(CalibrationData(points={}, segments=segs, size=(640, 480), sigma_px=0.5), terms=("k1",),
                               scale_by_sigma0=False, options=opt, with_report=False)
    i, t = clean.intrinsics, cam.intrinsics
    assert abs(i.fx - t.fx) < 0.005 * t.fx  # clean: measured −0.055 %
    assert np.hypot(i.cx - t.cx, i.cy - t.cy) < 3.0  # clean: measured 0.69 px
    used = clean.details["views"]["room"]["segments_used"]
    assert all(len(v) >= 250 for v in used.values()), {a: len(v) for a, v in used.items()}  # 416 / 359 / 325
    for d in _half_pixel_draws("room", segs, used, 1, 2100):
        res = calibrate_lines_ml(d, terms=("k1",), scale_by_sigma0=False, options=opt, with_report=False)
        i, rr = res.intrinsics, res.refinement
        assert rr.converged
        sf = rr.sigma["fx"] / i.fx
        iv = next(v for v in rr.solution.analyzed.vars if isinstance(v, IntrinsicsVar))
        idx = np.asarray(rr.solution.analyzed.full_index(iv))[[2, 3]]
        C = rr.solution.covariance(False)[np.ix_(idx, idx)]
        # the bounds are wide against the predicted σ: the test could fail for a wrong estimator only
        assert 0.005 / sf > 4.8 and _radius_sf(C, 3.0) < 2.5e-5, (sf, C)
        # false-failure probability 2e-7 (f, normal) + < 2.5e-5 (principal point radius)
        assert abs(i.fx - t.fx) < 0.005 * t.fx
        assert np.hypot(i.cx - t.cx, i.cy - t.cy) < 3.0


def test_weave_stripes_turn_by_90_degrees_from_block_to_block():
    """lp.calibration.simulate.weave_grey on the floor (normal Z): inside a block the grey changes across the
    stripes only, the stripes of the next block run the other way, and the faces' grey pairs differ."""
    from lp.calibration.simulate import WEAVE_LEVELS, weave_grey

    def g(x, y, phase=0):
        return float(weave_grey(np.array([[x, y, 0.0]]), 2, 1, 10.0, 100.0, phase)[0])

    lo, hi = WEAVE_LEVELS[(2, 1)]
    # block (0, 0): stripes across x (edges along Y)
    assert g(5, 5) == g(5, 95) == lo and g(15, 5) == g(15, 95) == hi
    # block (1, 0): stripes across y (edges along X)
    assert g(105, 5) == g(195, 5) == lo and g(105, 15) == g(195, 15) == hi
    assert g(5, 5, phase=1) == g(95, 5, phase=1)  # the phase swaps the blocks' orientation
    assert len(set(WEAVE_LEVELS.values())) == 6
