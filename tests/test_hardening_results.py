"""Issue 17, items 2 and 3: file names made from user text stay in the folder asked for and are
unique; results that were wrong or silent (points outside the image kept, an image without edges
passed over) are now dropped, an error or a warning with its own exit code; the reproducers of
../shared/repro/fuzz/ (bad_a35, bad_e28, bad_s15, sim_image_collision, measure_overlay_traversal),
rebuilt here small."""
from __future__ import annotations

import csv
import json
import os
import tomllib

import cv2
import numpy as np
import pytest

from lp.cli import main
from lp.errors import EXIT_NOT_TRUSTWORTHY, EXIT_OK
from lp.outputs import MAX_STEM, FileStems, safe_stem
from lp.scene import load_cameras, load_part
from lp.sim.cases import BACKGROUND, SMALL_CYLINDER_SCENE
from lp.sim.render import render

from helpers import assert_one_line_error


def files_under(root):
    return {os.path.relpath(os.path.join(d, f), root) for d, _, fs in os.walk(root) for f in fs}


# ---- file names from user text


@pytest.mark.parametrize("labels,stem", [
    (("left", "cyl", "top:rim"), "left_cyl_top.rim"),
    (("x/../../escaped_left",), "x__..__..__escaped_left"),
    (("..",), "set"),
    ((".hidden",), "hidden"),
    (("-rf",), "rf"),
    (("a\x01b\rc",), "a-b-c"),
    (("base:top/boss:side",), "base.top__boss.side"),
    (("C:\\Windows\\x",), "C.-Windows-x"),
    (("Kamera ü",), "Kamera-"),
    (("", "", ""), "set"),
])
def test_safe_stem_is_one_path_component(labels, stem):
    s = safe_stem(*labels)
    assert s == stem
    assert os.sep not in s and "\\" not in s and s not in (".", "..") and not s.startswith((".", "-"))


def test_a_long_name_is_cut_and_stays_distinct():
    a, b = safe_stem("c" * 300 + "1"), safe_stem("c" * 300 + "2")
    assert len(a) == len(b) == MAX_STEM and a != b and a.startswith("c" * 50)


def test_file_stems_are_unique_without_case_and_avoid_taken_names():
    st = FileStems(taken=("index",))
    assert [st.stem(n) for n in ("a:b", "a.b", "A.B", "a.b-2", "index")] == ["a.b", "a.b-2", "A.B-3", "a.b-2-2",
                                                                             "index-2"]


def test_toml_writer_escapes_control_characters():
    from lp.scene.writing import toml_dumps

    for name in ("a\x01b\rc", "q\"b\\s\n\t", "\x00\x1f\x7f", "é"):
        doc = {"cameras": {name: {"label": name, "f": 1.0}}}
        assert tomllib.loads(toml_dumps(doc)) == doc


SIM_SCENE = """
[cameras."a:b"]
f = 375.0
width = 160
height = 120
center = [300.0, -200.0, 250.0]
look_at = [0.0, 0.0, 30.0]

[cameras."a.b"]
f = 375.0
width = 160
height = 120
center = [300.0, 200.0, 250.0]
look_at = [0.0, 0.0, 30.0]

[cameras."x/../../esc\\u0001\\r"]
f = 375.0
width = 160
height = 120
center = [-300.0, 0.0, 250.0]
look_at = [0.0, 0.0, 30.0]

[parts.ball]
csg = "s"

[parts.ball.primitives.s]
type = "sphere"
radius = 30.0
translate = [0.0, 0.0, 30.0]
initial = { radius = 31.0, translate = [1.0, 1.0, 29.0] }
"""


def test_simulate_writes_one_file_per_camera_inside_out_and_a_scene_adjust_reads(tmp_path, capsys):
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    scene = work / "s.toml"
    scene.write_text(SIM_SCENE)
    out = work / "o"
    assert main(["simulate", str(scene), str(scene), "--out", str(out), "--quiet", "--images", "edges"]) == 0
    # nothing outside --out but the scene itself
    assert files_under(tmp_path) == {"a/b/s.toml"} | {f"a/b/o/{p}" for p in files_under(out)}
    assert sorted(os.listdir(out / "images")) == ["a.b-2.png", "a.b.png", "x__..__..__esc-.png"]
    images = [cv2.imread(str(out / "images" / f), cv2.IMREAD_UNCHANGED) for f in ("a.b.png", "a.b-2.png")]
    assert not np.array_equal(*images)  # two views, two images (one overwrote the other before)
    with open(out / "observations" / "index.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len({r["file"] for r in rows}) == len(rows) == 3
    assert {r["camera"] for r in rows} == {"a:b", "a.b", "x/../../esc\x01\r"}
    # the control characters are escaped in scene.toml, which lp adjust reads back
    assert set(tomllib.loads((out / "scene.toml").read_text())["cameras"]) == {"a:b", "a.b", "x/../../esc\x01\r"}
    capsys.readouterr()
    assert main(["adjust", str(out / "scene.toml"), "--quiet"]) == 0, capsys.readouterr().err


# ---- [simulate] of parts keeps only points inside the image (bad_a35)

OUTSIDE = """
[cameras.left]
f = 1500.0
width = 640
height = 480
center = [300.0, -200.0, 250.0]
look_at = [0.0, 0.0, 30.0]

[cameras.right]
f = 1500.0
width = 640
height = 480
center = [300.0, 200.0, 250.0]
look_at = [0.0, 0.0, 30.0]

[parts.ball]
csg = "s"

[parts.ball.primitives.s]
type = "sphere"
radius = 30.0
translate = [TX, 0.0, 30.0]
initial = { radius = 31.0, translate = [TX, 1.0, 29.0] }

[simulate]
seed = 2
"""


def test_a_part_outside_every_image_is_a_one_line_error(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text(OUTSIDE.replace("TX", "-400.0"))  # projects to u ~ 2300 px in 640 px wide images
    code = main(["adjust", str(scene), "--quiet"])
    assert_one_line_error(code, capsys.readouterr().err, "parts.ball",
                          "no visible edge or outline of this part falls in any image")


def test_simulated_part_points_lie_in_the_image(tmp_path):
    from lp.scene import load_scene

    scene = tmp_path / "s.toml"
    scene.write_text(OUTSIDE.replace("TX", "0.0").replace("f = 1500.0", "f = 4000.0", 1))  # left sees half the ball
    sc = load_scene(scene)
    for obs in sc.observations:
        q = np.asarray(obs.q)
        assert len(q) and (q[:, 0] >= -0.5).all() and (q[:, 0] <= 639.5).all() \
            and (q[:, 1] >= -0.5).all() and (q[:, 1] <= 479.5).all(), obs.label


# ---- lp measure: safe overlay names, and an image without edges (measure_overlay_traversal, bad_e28)


@pytest.fixture(scope="module")
def renamed_scene(tmp_path_factory):
    d = tmp_path_factory.mktemp("measure_names") / "a" / "b"
    d.mkdir(parents=True)
    scene = d / "cyl.toml"
    text = SMALL_CYLINDER_SCENE.replace("[cameras.left]", '[cameras."x/../../escaped_left"]').replace(
        'shared_intrinsics = "left"', 'shared_intrinsics = "x/../../escaped_left"')
    assert text != SMALL_CYLINDER_SCENE
    scene.write_text(text)
    entry = load_part(scene).entry
    cams = list(load_cameras(scene).cameras().values())
    for i, c in enumerate(cams):
        render(entry.node, c, "shaded", values=entry.design, blur_px=1.0, noise_gray=3.0, background=BACKGROUND,
               seed=[5, i]).write(d / f"img{i}.png")
    return d, scene


def test_measure_overlays_stay_in_out(renamed_scene, capsys):
    d, scene = renamed_scene
    out = d / "o"
    (out / "overlay_x").mkdir(parents=True)
    before = files_under(d.parent.parent)
    code = main(["measure", "--part", str(scene), "--cameras", str(scene), str(d / "img0.png"), str(d / "img1.png"),
                 "--out", str(out), "--quiet"])
    # 3: the report of this small rendered scene may warn (χ² far too high: σ0 about 1.5); the files are written
    assert code in (EXIT_OK, EXIT_NOT_TRUSTWORTHY), capsys.readouterr().err
    new = files_under(d.parent.parent) - before
    assert new == {f"a/b/o/{n}" for n in ("overlay_x__..__..__escaped_left.png", "overlay_right.png", "cyl.step",
                                          "measure.json", "report.txt")}


def test_measure_warns_and_exits_3_when_an_image_holds_no_edge(renamed_scene, capsys):
    d, scene = renamed_scene
    noise = np.random.default_rng(1).integers(0, 65535, cv2.imread(str(d / "img0.png")).shape[:2], dtype=np.uint16)
    cv2.imwrite(str(d / "noise.png"), noise)
    out = d / "noisy"
    code = main(["measure", "--part", str(scene), "--cameras", str(scene), str(d / "noise.png"), str(d / "img1.png"),
                 "--out", str(out), "--json", str(out / "report.json"), "--quiet"])
    err = capsys.readouterr().err
    assert code == EXIT_NOT_TRUSTWORTHY == 3, err
    warn = "image 'x/../../escaped_left' holds no edge of the part"
    # first the image's warning, then any of the report's (lp.diagnostics)
    assert [ln for ln in err.splitlines() if ln.startswith("lp: warning:")][0] == \
        f"lp: warning: {warn}: none of its points is used, the result rests on the other images"
    assert "Traceback" not in err
    summary = json.loads((out / "measure.json").read_text())
    assert len(summary["warnings"]) == 1 and warn in summary["warnings"][0]
    assert warn in json.loads((out / "report.json").read_text())["message"]
    assert warn in " ".join((out / "report.txt").read_text().split())  # the text wraps it


# ---- no numpy RuntimeWarning before the one-line error (messy_*.toml)

FIXTURES = os.path.join(os.path.dirname(__file__), "..", "fixtures")


def edited_fixture(tmp_path, name, old, new):
    with open(os.path.join(FIXTURES, name), encoding="utf-8") as fh:
        text = fh.read()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize("name,old,new,fragment", [
    # two spheres that do not meet at the initial values: was an "invalid value in sqrt" warning and
    # then a misleading "behind the camera" error (messy_sqrt_warning_sphere_sphere)
    ("sphere_sphere.toml", "initial = { radius = 410.0, translate = [6.0, -5.0, 4.0] }",
     "initial = { radius = 410.0, translate = [6.0, -5.0, 3805.8] }", "do not meet in a circle"),
])
def test_no_runtime_warning_before_the_error(tmp_path, capsys, name, old, new, fragment):
    import warnings

    path = edited_fixture(tmp_path, name, old, new)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        code = main(["adjust", str(path), "--quiet"])
    err = capsys.readouterr().err
    assert code in (1, 2) and "Traceback" not in err and "Warning" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("lp: error: ") and fragment in lines[0], err


def test_a_line_whose_true_direction_once_diverged_gauss_newton_adjusts_without_warnings(tmp_path, capsys):
    """messy_matmul_warning_line_true_direction: the default Gauss-Newton's step made the normal
    equations non-finite ("invalid value in matmul", then an error); since it falls back to damping
    (issue 16, item 5) the adjustment runs through, without a RuntimeWarning or a traceback."""
    import warnings

    path = edited_fixture(tmp_path, "default.toml", "true = { point = [50.0, 0.0, 0.0], direction = [0.0, 1.0, 0.0] }",
                          "true = { point = [50.0, 0.0, 0.0], direction = [0.0, 1.0, -3] }")
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        code = main(["adjust", str(path), "--quiet"])
    err = capsys.readouterr().err
    assert code in (EXIT_OK, 1, EXIT_NOT_TRUSTWORTHY) and "Traceback" not in err and "Warning" not in err, err


def test_look_at_a_point_near_the_float_limit_has_a_finite_direction():
    from lp.camera import Pose

    p = Pose.look_at((-465.7, -2641.9, 1251.0), (0.1, 1e308, 0.0), (0.0, 0.0, 1.0))
    R = p.R_cam_world
    assert np.all(np.isfinite(R)) and np.allclose(R @ R.T, np.eye(3))
    assert np.allclose(R[2], (0.0, 1.0, 0.0))  # the viewing direction: +y


# ---- bounded sampling of curves that cross a camera's plane (hang_cube_above_cameras)


def line_camera():
    from lp.camera import Camera, Intrinsics, Pose

    return Camera(Intrinsics(320.0, 320.0, 99.5, 99.5, width=200, height=200),
                  Pose.look_at((0.0, -1000.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)), "c")


def test_samples_far_outside_the_image_are_not_evaluated_and_the_inside_ones_are_unchanged():
    from lp.primitives import visibility as vis

    cam = line_camera()
    # a line from the image centre to a point 1e-4 mm in front of the camera's plane, 0.5 m aside:
    # its projection is about 1.6e9 px long... with 10 cm of it 1 mm in front, ~1.6e5 px
    A, B = np.array([0.0, 0.0, 0.0]), np.array([500.0, -999.0, 0.0])
    calls = []

    def points(t):
        calls.append(len(t))
        return A + np.asarray(t)[:, None] * (B - A)

    r = vis.sample_curve(points, (0.0, 1.0), cam, 1.0, "exact")
    n_all = len(vis.placed_t(np.linspace(0, 1, vis.DENSE_SAMPLES), cam.project(points(np.linspace(0, 1, vis.DENSE_SAMPLES))),
                             1.0, "exact"))
    assert n_all > 100_000 and max(calls) < n_all / 10  # the far samples were not evaluated
    inside = r.q[r.inside]
    assert len(inside) > 50 and vis.in_image(inside, cam).all()
    # the same inside samples as without the cut: the positions along the projection are unchanged
    ts_all = vis.placed_t(np.linspace(0, 1, vis.DENSE_SAMPLES), cam.project(points(np.linspace(0, 1, vis.DENSE_SAMPLES))),
                          1.0, "exact")
    q_all = cam.project(points(ts_all))
    np.testing.assert_array_equal(np.sort(r.t[r.inside]), np.sort(ts_all[vis.in_image(q_all, cam)]))


def test_a_projection_of_more_than_the_sample_bound_is_a_value_error():
    from lp.primitives import visibility as vis

    q = np.array([[0.0, 0.0], [vis.MAX_CURVE_SAMPLES * 2.0 + 10.0, 0.0]])
    with pytest.raises(ValueError, match="does the part cross the camera's image plane"):
        vis.placed_t(np.array([0.0, 1.0]), q, 2.0, "exact")


# ---- lp measure on a plain sphere (measure_sphere): the outline samples survive the ray test


def test_a_lone_sphere_outline_keeps_all_its_samples():
    """Samples on chords of HLR's polyline lie inside a sphere's outline circle; the ray to them
    grazed the sphere and met it before the point, so 16 of 83 samples were left and lp measure
    found too few edges. On the outline curve itself every sample is seen."""
    from lp.camera import Camera, Intrinsics, Pose
    from lp.image.association import visible
    from lp.primitives.csg import Sphere

    part = Sphere("s", 30.0).translate((0.0, 0.0, 30.0))
    cam = Camera(Intrinsics(1500.0, 1500.0, 319.5, 239.5, width=640, height=480),
                 Pose.look_at((300.0, -200.0, 250.0), (0.0, 0.0, 30.0)), "left")
    _, design = part.variables()
    vis = visible(part, [], cam, 8.0, design)
    assert len(vis.outlines) == 1
    o = vis.outlines[0]
    L = np.sum(np.linalg.norm(np.diff(o.q, axis=0), axis=1))
    # the circle's circumference in pixels (about 2π · 1500 · 30 / 422 = 670 px) over the 8 px spacing
    assert len(o.q) >= 80 and 600 < L < 700, (len(o.q), L)
    # and they lie on the outline curve
    (value,) = design.values()
    P = o.curve.points_np([value], o.t, cam.pose.C_world)
    np.testing.assert_allclose(cam.project(P), o.q, atol=1e-6)
