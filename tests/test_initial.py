"""Initial values from detected ellipses and line segments (lp.image.initial, docs/initial-values.md).

Ground truth: exact conics and planes of synthetic circles, spheres and lines (noise-free: the
recovery must be exact to rounding), then lp.sim.render images (shaded, blur 1 px, noise 3 gray,
background 40 gray) of a cylinder, a sphere and a box in two 512 × 512 px cameras 3 m away, 40°
apart, from a start 15° and 15 % off (lp.image.measure.perturb_part_values), and lp.image.measure from a start
so far off that it fails without the detected start.
"""
from __future__ import annotations

import numpy as np
import pytest

import lp.image.initial as ini
from lp.image.features import LineSegments
from lp.image.measure import MeasureOptions, measure, perturb_part_values
from lp.image.photometry import FittedShading
from lp.sim.render import render
from lp.variables import frame_from_axis
from lp.primitives.csg import Box, Cylinder, Sphere

from lp.sim.cases import ring_cameras, z_scores
from stats import assert_sigma0, assert_z_within


CAMS = ring_cameras([0, 0, 200], 3000, [-60, -20], 30, 900, 512, 512)


def random_circle(rng):
    center = rng.uniform(-300, 300, 3) + [0, 0, 200]
    normal = rng.normal(size=3)
    normal /= np.linalg.norm(normal)
    return center, normal, rng.uniform(50, 400)


def circle_points(center, normal, radius, m=200):
    F = frame_from_axis(normal)
    a = np.linspace(0, 2 * np.pi, m, endpoint=False)
    return center + radius * (np.outer(np.cos(a), F[:, 0]) + np.outer(np.sin(a), F[:, 1]))


def rel(a, b):
    return np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(np.linalg.norm(b), 1.0)


# ------------------------------------------------------------------------------------------------
# Exact conics
# ------------------------------------------------------------------------------------------------


def test_ellipse_conic_round_trip_and_distance():
    C = ini.ellipse_conic([120.0, 80.0], (50.0, 20.0), 30.0)
    c0, axes, ang = ini.conic_ellipse(C)
    assert np.allclose(c0, [120, 80]) and np.allclose(axes, (50, 20)) and ang == pytest.approx(30.0)
    pts = np.array([[120 + 50 * np.cos(np.radians(30)), 80 + 50 * np.sin(np.radians(30))]])
    assert ini.conic_distance(C, pts)[0] < 1e-9
    assert ini.conic_distance(C, [[120.0, 80.0]])[0] > 5.0
    # a fit through exact points gives the same conic (up to sign)
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    q = np.c_[120 + 50 * np.cos(t) * c - 20 * np.sin(t) * s, 80 + 50 * np.cos(t) * s + 20 * np.sin(t) * c]
    Cf = ini.fit_conic(q)
    assert min(np.linalg.norm(Cf - C), np.linalg.norm(Cf + C)) < 1e-9


@pytest.mark.parametrize("seed", range(5))
def test_one_view_gives_the_circle_as_one_of_two_poses(seed):
    """The cone of a circle (exact: fitted to its projected points, and the closed form) gives two
    circles of the known radius; one is the true circle to 1e-6 relative, both project onto the
    same ellipse."""
    rng = np.random.default_rng(seed)
    c, n, r = random_circle(rng)
    cam = CAMS[seed % 2]
    q = cam.project(circle_points(c, n, r))
    Q_fit = ini.camera_conic(cam, q)
    R = cam.pose.R_cam_world
    Q_exact = ini.circle_cone(cam.pose.to_cam(c), R @ n, r)
    assert min(np.linalg.norm(Q_fit - Q_exact), np.linalg.norm(Q_fit + Q_exact)) < 1e-8
    poses = ini.circle_poses_from_cone(Q_fit, r)
    errs = []
    for p in poses:
        cw, nw = cam.pose.to_world(p.center), R.T @ p.normal
        errs.append(max(rel(cw, c), 1 - abs(nw @ n)))
        # each candidate is a circle whose image is the same conic
        Qp = ini.circle_cone(p.center, p.normal, r)
        assert min(np.linalg.norm(Qp - Q_exact), np.linalg.norm(Qp + Q_exact)) < 1e-7
    assert min(errs) < 1e-6, errs
    assert max(errs) > 1e-3  # the second pose is a different circle: the ambiguity is real


@pytest.mark.parametrize("seed", range(5))
def test_two_views_resolve_the_ambiguity_and_the_radius(seed):
    rng = np.random.default_rng(10 + seed)
    c, n, r = random_circle(rng)
    cones = [ini.camera_conic(cam, cam.project(circle_points(c, n, r))) for cam in CAMS]
    circ = ini.circle_from_views(CAMS, cones)  # radius unknown
    assert rel(circ.center, c) < 1e-6
    assert 1 - abs(circ.normal @ n) < 1e-9
    assert circ.radius == pytest.approx(r, rel=1e-6)
    assert circ.gap < 1e-6 * r and circ.normal_spread_deg < 1e-4
    # a wrong pairing (another circle in the second view) is visible in the gap or the normals
    c2, n2, r2 = random_circle(rng)
    wrong = [cones[0], ini.camera_conic(CAMS[1], CAMS[1].project(circle_points(c2, n2, r2)))]
    bad = ini.circle_from_views(CAMS, wrong)
    assert bad.gap > 1e-3 * r or bad.normal_spread_deg > 0.1


def test_sphere_from_exact_outline_cones():
    rng = np.random.default_rng(3)
    for _ in range(5):
        c, R = rng.uniform(-300, 300, 3) + [0, 0, 200], rng.uniform(50, 400)
        cones = [ini.sphere_cone(cam.pose.to_cam(c), R) for cam in CAMS]
        p, r, gap = ini.sphere_from_views(CAMS, cones)
        assert rel(p, c) < 1e-6 and r == pytest.approx(R, rel=1e-6) and gap < 1e-6 * R
        p1, r1, _ = ini.sphere_from_views(CAMS[:1], cones[:1], radius=R)
        assert rel(p1, c) < 1e-6 and r1 == R
        # the cone of the projected outline: points where the viewing ray is tangent to the sphere
        cam = CAMS[0]
        C = cam.pose.C_world
        d = c - C
        D = np.linalg.norm(d)
        rho = R * np.sqrt(D * D - R * R) / D  # radius of the tangent circle, at distance R²/D from c
        q = cam.project(circle_points(c - d / D * R * R / D, d / D, rho))
        axis, alpha = ini.sphere_from_cone(ini.camera_conic(cam, q))
        assert np.sin(alpha) == pytest.approx(R / D, rel=1e-6)
        assert 1 - axis @ cam.pose.R_cam_world @ (d / D) < 1e-12


def test_two_segment_planes_meet_in_the_line():
    p0, d = np.array([100.0, -50.0, 120.0]), np.array([0.3, 0.9, -0.2])
    d /= np.linalg.norm(d)
    planes = [ini.segment_plane(cam, *cam.project(np.array([p0 - 150 * d, p0 + 200 * d]))) for cam in CAMS]
    p, u = ini.line_from_planes([n for n, _ in planes], [o for _, o in planes])
    assert 1 - abs(u @ d) < 1e-12
    assert np.linalg.norm(np.cross(p - p0, d)) < 1e-8


def test_box_from_exact_segments_and_ambiguous_matches_are_dropped():
    """Segments drawn exactly on the projected edges of a box (shortened at both ends): the box's
    rotation (from the segments' axes alone), position and dimensions come back exactly from a start
    15° and 15 % off; a segment
    half-way between two parallel edges is rejected as ambiguous."""
    box = Box("b", 500, 300, 250).rotate((10, -5, 30)).translate((20, -30, 40))
    variables, values = box.variables()
    var = variables["b"]
    truth = values[var]
    start = perturb_part_values(box, values, np.random.default_rng(2), 15.0, 0.15)[var]
    R, t, s = var.split(truth)
    dims = [s["length"], s["width"], s["height"]]
    R0, t0, s0 = var.split(start)
    dims0 = np.array([s0["length"], s0["width"], s0["height"]])
    segs = []
    for cam in CAMS:
        _, E = ini.box_edges_2d(cam, R, t, dims)
        segs.append(LineSegments(0.9 * E[:, 0] + 0.1 * E[:, 1], 0.1 * E[:, 0] + 0.9 * E[:, 1],
                                 np.full(len(E), np.nan), "exact"))
    R1, used = ini.box_rotation_from_segments(CAMS, segs, R0, t0, dims0)
    assert used >= 0.75 * sum(len(sg) for sg in segs) and ini.rotation_error_deg(R1, R) < 1e-9
    fit = ini.box_from_image_segments(CAMS, segs, R0, t0, dims0)
    assert ini.rotation_error_deg(fit.R, R) < 1e-6
    assert rel(fit.t, t) < 1e-6 and rel(fit.dims, dims) < 1e-6 and all(fit.determined)
    # ambiguity: a segment midway between two parallel projected edges
    E = np.array([[[0.0, 0.0], [100.0, 0.0]], [[0.0, 20.0], [100.0, 20.0]]])
    mid = LineSegments(np.array([[10.0, 10.0]]), np.array([[90.0, 10.0]]), np.array([np.nan]), "exact")
    assert ini.match_segments(mid, E, 20.0, 30.0) == []
    near = LineSegments(np.array([[10.0, 2.0]]), np.array([[90.0, 2.0]]), np.array([np.nan]), "exact")
    assert [m.edge for m in ini.match_segments(near, E, 20.0, 30.0)] == [0]


# ------------------------------------------------------------------------------------------------
# Rendered images
# ------------------------------------------------------------------------------------------------


PARTS = {
    "cylinder": lambda: Cylinder("c", 300, 400),
    "sphere": lambda: Sphere("s", 250).translate((0, 0, 200)),
    "box": lambda: Box("b", 500, 300, 250).rotate((0, 0, 20)),
}
_SCENES = {}


def scene(name):
    if name not in _SCENES:
        part = PARTS[name]()
        _, truth = part.variables()
        imgs = [render(part, c, "shaded", values=truth, blur_px=1.0, noise_gray=3.0, background=40.0,
                       seed=[1, i]).image for i, c in enumerate(CAMS)]
        _SCENES[name] = part, truth, imgs
    return _SCENES[name]


def test_rim_ellipses_are_found_in_the_merged_edge_chain():
    """The cylinder's rims, outlines and far-rim arc form one edge chain; RANSAC still finds the top rim
    (nearly all of it, within 1 px everywhere) and the visible half of the bottom rim (median 0.4 px, at
    most 2 px where it is seen, the worst near the outlines' ends; its hidden half extrapolated within
    5 px)."""
    _, _, imgs = scene("cylinder")
    for cam, im in zip(CAMS, imgs):
        arcs = ini.ellipse_arcs(im)
        top = cam.project(circle_points(np.array([0, 0, 400.0]), np.array([0, 0, 1.0]), 300.0, 360))
        bottom = cam.project(circle_points(np.zeros(3), np.array([0, 0, 1.0]), 300.0, 360))
        found = []
        for true_q, whole in ((top, 1.0), (bottom, 5.0)):
            d = [np.max(ini.conic_distance(a.C, true_q)) for a in arcs]
            k = int(np.argmin(d))
            assert d[k] < whole, d  # the whole true rim (the bottom's hidden half extrapolated)
            a = arcs[k]
            seen = np.min(np.linalg.norm(true_q[:, None] - a.q[None], axis=2), axis=1) < 3.0
            dseen = ini.conic_distance(a.C, true_q[seen])
            assert seen.sum() > 100 and np.median(dseen) < 0.4 and np.max(dseen) < 2.0, (np.median(dseen), dseen.max())
            assert a.rms < 0.3
            found.append(a)
        assert found[0].coverage > 0.9 and found[1].coverage > 0.4


@pytest.mark.parametrize("seed", [3, 5, 10])
def test_detection_recovers_the_cylinder(seed):
    """Seeds whose random turn tilts the axis by 13-15° (others turn it mostly about itself)."""
    part, truth, imgs = scene("cylinder")
    var = next(iter(truth))
    start = perturb_part_values(part, truth, np.random.default_rng(seed), angle_deg=15.0, fraction=0.15)
    res = ini.initial_values(part, CAMS, imgs, start)
    assert res.improved == ["c"], res.notes
    R, t, s = var.split(res.values[var])
    R0, _, s0 = var.split(start[var])
    assert ini._angle_deg(R0[:, 2], [0, 0, 1]) > 12.5 and abs(s0["radius"] / 300 - 1) > 0.14  # the start was off
    assert ini._angle_deg(R[:, 2], [0, 0, 1], signless=False) < 1.0
    assert s["radius"] == pytest.approx(300.0, rel=0.02)
    assert np.linalg.norm(t) < 0.02 * 300.0
    if "both rims" in res.notes["c"]:
        assert s["height"] == pytest.approx(400.0, rel=0.02)


@pytest.mark.parametrize("seed", [3, 10])
def test_detection_recovers_the_sphere(seed):
    """Seed 10 starts 15 % too small, nearer to a weak shading arc inside the outline than to the outline."""
    part, truth, imgs = scene("sphere")
    var = next(iter(truth))
    start = perturb_part_values(part, truth, np.random.default_rng(seed), angle_deg=15.0, fraction=0.15)
    res = ini.initial_values(part, CAMS, imgs, start)
    assert res.improved == ["s"], res.notes
    _, c, s = var.split(res.values[var])
    _, c0, s0 = var.split(start[var])
    assert np.linalg.norm(c0 - [0, 0, 200]) > 50 and abs(s0["radius"] / 250 - 1) > 0.1
    assert np.linalg.norm(c - [0, 0, 200]) < 0.02 * 250
    assert s["radius"] == pytest.approx(250.0, rel=0.02)


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_detection_recovers_the_box(seed):
    part, truth, imgs = scene("box")
    var = next(iter(truth))
    start = perturb_part_values(part, truth, np.random.default_rng(seed), angle_deg=15.0, fraction=0.15)
    res = ini.initial_values(part, CAMS, imgs, start)
    assert res.improved == ["b"], res.notes
    R, t, s = var.split(res.values[var])
    Rt, tt, _ = var.split(truth[var])
    assert ini.rotation_error_deg(var.split(start[var])[0], Rt) > 14.0
    assert ini.rotation_error_deg(R, Rt) < 1.0
    assert np.allclose([s["length"], s["width"], s["height"]], [500, 300, 250], rtol=0.02)
    assert np.linalg.norm(t - tt) < 0.02 * 500


def test_leaves_without_a_detector_are_left_alone():
    from lp.primitives.csg import Frustum

    part = Cylinder("c", 300, 400) | Frustum("f", 100, 50, 100).translate((0, 0, 400))
    _, truth = part.variables()
    imgs = [render(part, c, "shaded", values=truth, blur_px=1.0, noise_gray=3.0, background=40.0, seed=[2, i]).image
            for i, c in enumerate(CAMS)]
    start = perturb_part_values(part, truth, np.random.default_rng(3), angle_deg=10.0, fraction=0.1)
    res = ini.initial_values(part, CAMS, imgs, start)
    fk = [k for k in start if k.name == "f"][0]
    assert np.array_equal(res.values[fk], start[fk]) and "f" not in res.improved
    assert "no detector" in res.notes["f"]
    assert set(res.notes) == {"c", "f"}


# ------------------------------------------------------------------------------------------------
# End to end: lp.image.measure from a start too far off, with and without the detected start
# ------------------------------------------------------------------------------------------------


def _z_max(res, truth):
    """The largest |estimate − truth| / σ of the measured part's free parameters."""
    return max(abs(z) for z in z_scores(res, truth).values())


@pytest.mark.parametrize("name,angle,fraction", [("cylinder", 30.0, 0.30), ("box", 25.0, 0.25)])
def test_measure_needs_the_detected_start_when_the_start_is_far_off(name, angle, fraction):
    """From 15° / 15 % off lp.image.measure converges on these parts by itself (measured while writing this
    test: seeds 3 and 4, within 2.1 σ); from 30° / 30 % (cylinder) or 25° / 25 % (box) with seed 3 it
    fails in the first round (no edge within 16 px, or a negative box length). The detected start
    puts it within 3 σ of the truth."""
    from lp.errors import LpError

    part, truth, imgs = scene(name)
    start = perturb_part_values(part, truth, np.random.default_rng(3), angle_deg=angle, fraction=fraction)
    opt = MeasureOptions(synthesize=FittedShading(part, {c.name: im for c, im in zip(CAMS, imgs)}),
                         held_at="design", max_rounds=8)
    try:
        plain = measure(part, CAMS, imgs, start, opt)
        failed = (not plain.converged) or _z_max(plain, truth) > 10.0
    except LpError:
        failed = True
    assert failed
    det = ini.initial_values(part, CAMS, imgs, start)
    assert det.improved == [next(iter(truth)).name]
    res = measure(part, CAMS, imgs, det.values, opt)
    assert res.converged and res.solution.converged
    # false-failure probability 4e-6 for an honest estimator (Šidák over the free parameters)
    assert_z_within(z_scores(res, truth), 4e-6, name)
    # false-failure probability 4e-6: χ²(dof) band, widened ±10 % for the σ propagated from the
    # measured image noise (as tests/test_measure.py)
    assert_sigma0(res.solution.sigma0, res.solution.dof, 4e-6, (0.10, 0.10), name)


CLI_SCENE = """\
title = "cylinder, start about 35 degrees and 30 % off"
units = "mm"

[cameras.left]
f = 900.0
width = 512
height = 512
center = [1299.04, -2250.0, 1700.0]
look_at = [0.0, 0.0, 200.0]

[cameras.right]
shared_intrinsics = "left"
center = [2441.13, -888.49, 1700.0]
look_at = [0.0, 0.0, 200.0]

[parts.cyl]
csg = "c"

[parts.cyl.primitives.c]
type = "cylinder"
radius = 300.0
height = 400.0
initial = { radius = 400.0, height = 280.0, translate = [150.0, -120.0, 80.0], rotate_deg = [30.0, -25.0, 0.0] }
"""


def test_cli_init_detect(tmp_path, capsys):
    """``lp measure --init detect``: a part file whose start is 30° and 25° (φ, ω) and a third off in
    size: without the option the command fails (measured: exit 2, no edge within 16 px of the start),
    with it every parameter ends within 3 σ of the design (the truth of the images)."""
    import json

    from lp.cli import main
    from lp.scene import load_cameras, load_part

    scene_path = tmp_path / "cyl.toml"
    scene_path.write_text(CLI_SCENE)
    entry = load_part(scene_path).entry
    cams = list(load_cameras(scene_path).cameras().values())
    for i, c in enumerate(cams):
        render(entry.node, c, "shaded", values=entry.design, blur_px=1.0, noise_gray=3.0, background=40.0,
               seed=[7, i]).write(tmp_path / f"{c.name}.png")
    args = ["measure", "--part", str(scene_path), "--cameras", str(scene_path), str(tmp_path / "left.png"),
            str(tmp_path / "right.png"), "--synthesize", "shaded", "--blur", "1", "--out", str(tmp_path / "out")]
    assert main(args + ["--quiet"]) != 0
    capsys.readouterr()
    code = main(args + ["--init", "detect", "--json", str(tmp_path / "out" / "report.json")])
    out = capsys.readouterr().out
    assert code == 0
    assert "initial values of c: cylinder:" in out
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    truth = {"X0": 0.0, "Y0": 0.0, "Z0": 0.0, "ax": 0.0, "ay": 0.0, "radius": 300.0, "height": 400.0}
    got = {p["name"]: p for p in rep["parameters"] if p["sigma"]}
    assert set(got) == set(truth)
    # false-failure probability 4e-6 for an honest estimator (Šidák over the 7 parameters)
    assert_z_within({k: (got[k]["value"] - v) / got[k]["sigma"] for k, v in truth.items()}, 4e-6, got)
    with pytest.raises(SystemExit) as exc:  # argparse's choices
        main(args + ["--quiet", "--init", "guess"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "--init" in err and "guess" in err
