"""The public loaders of one section of a scene file (lp.scene.load_cameras, lp.scene.load_part), the
sections' returned values, and the scene writer's camera tables read back (lp.scene.writing)."""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from lp.camera import Pose
from lp.errors import InputError
from lp.scene import load_cameras, load_part, load_scene
from lp.scene.cameras import parse_cameras
from lp.scene.reading import ParseContext
from lp.scene.writing import camera_table, toml_dumps

FIXTURES = Path(__file__).resolve().parent.parent / "fixtures"

CAMERAS = """\
[cameras.a]
f = 800.0
cx = 319.5
cy = 239.5
width = 640
height = 480
rvec = [0.1, -0.2, 0.05]
tvec = [10.0, 20.0, 1500.0]
free = ["pose", "f"]
true_pose = { rvec = [0.1, -0.2, 0.06], tvec = [10.0, 20.0, 1500.0] }

[cameras.b]
shared_intrinsics = "a"
center = [1000.0, 0.0, 0.0]
look_at = [0.0, 0.0, 0.0]
"""


def test_load_cameras_reads_the_stated_and_true_cameras(tmp_path):
    path = tmp_path / "cams.toml"
    path.write_text(CAMERAS)
    sec = load_cameras(path)
    assert list(sec.entries) == ["a", "b"]
    cams = sec.cameras()
    a = cams["a"]
    assert (a.name, a.intrinsics.fx, a.intrinsics.fy, a.intrinsics.cx, a.intrinsics.width) == ("a", 800.0, 800.0,
                                                                                                319.5, 640)
    np.testing.assert_allclose(a.pose.rvec, [0.1, -0.2, 0.05], atol=1e-12)
    np.testing.assert_allclose(a.pose.tvec, [10.0, 20.0, 1500.0], atol=1e-9)
    np.testing.assert_allclose(sec.cameras("true")["a"].pose.rvec, [0.1, -0.2, 0.06], atol=1e-12)
    # b shares a's intrinsics (one variable) and looks at the origin from (1000, 0, 0)
    assert sec.entries["b"].intrinsics is sec.entries["a"].intrinsics
    np.testing.assert_allclose(cams["b"].pose.C_world, [1000.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(cams["b"].project(np.zeros(3)), [319.5, 239.5], atol=1e-9)
    # what is adjusted: a's pose and f free (fx = fy tied), b's pose held
    ia, pa, pb = sec.entries["a"].intrinsics, sec.entries["a"].pose, sec.entries["b"].pose
    assert sec.fixed[pa] == set() and sec.fixed[pb] == set(pb.tangent_names)
    assert sec.fixed[ia] == set(ia.tangent_names) - {"fx", "fy"}
    assert sec.equal == [((ia, "fx"), (ia, "fy"))]


def test_load_cameras_matches_the_scene(tmp_path):
    scene = load_scene(FIXTURES / "cylinder.toml")
    cams = load_cameras(FIXTURES / "cylinder.toml").cameras()
    for name, view in scene.views.items():
        expected = view.camera(scene.initial)
        assert np.array_equal(cams[name].intrinsics.vector(), expected.intrinsics.vector())
        assert np.array_equal(cams[name].pose.R_cam_world, expected.pose.R_cam_world)
        assert np.array_equal(cams[name].pose.C_world, expected.pose.C_world)


def test_load_cameras_bad_key_is_one_line_naming_file_and_key(tmp_path):
    path = tmp_path / "cams.toml"
    path.write_text(CAMERAS.replace("f = 800.0", "focal = 800.0"))
    with pytest.raises(InputError) as ei:
        load_cameras(path)
    msg = str(ei.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: cameras.a.focal: unknown key for a camera")
    assert ei.value.key == "cameras.a.focal"


def test_load_cameras_without_cameras_names_the_key(tmp_path):
    path = tmp_path / "part.toml"
    path.write_text('[parts.p]\ncsg = "c"\n')
    with pytest.raises(InputError) as ei:
        load_cameras(path)
    assert (ei.value.path, ei.value.key) == (str(path), "cameras")


def test_parse_cameras_returns_and_does_not_share_state():
    ctx = ParseContext(None)
    doc = tomllib.loads(CAMERAS)
    one, two = parse_cameras(ctx, doc), parse_cameras(ctx, doc)
    assert one.initial is not two.initial and one.fixed is not two.fixed
    assert len(one.initial) == 3  # a's intrinsics, a's pose, b's pose
    assert [v.label for v in one.initial] == [v.label for v in two.initial]


def test_camera_table_reads_back_to_the_same_values(tmp_path):
    sec = load_cameras(tmp_path / "x.toml", tomllib.loads(CAMERAS))
    doc = {"cameras": {n: camera_table(e, sec.initial, sec.true) for n, e in sec.entries.items()}}
    path = tmp_path / "written.toml"
    path.write_text(toml_dumps(doc))
    back = load_cameras(path)
    assert list(back.entries) == ["a", "b"]
    for which in ("initial", "true"):
        for name, cam in sec.cameras(which).items():
            other = back.cameras(which)[name]
            np.testing.assert_allclose(other.intrinsics.vector(), cam.intrinsics.vector(), rtol=0, atol=1e-12)
            np.testing.assert_allclose(other.pose.R_cam_world, cam.pose.R_cam_world, rtol=0, atol=1e-12)
            np.testing.assert_allclose(other.pose.C_world, cam.pose.C_world, rtol=0, atol=1e-9)
    assert back.fixed[back.entries["a"].pose] == set() and back.equal  # free list written back


def test_load_part_reads_initial_values_and_no_truth():
    part = load_part(FIXTURES / "cylinder.toml")
    assert part.entry.name == "cyl" and list(part.entry.variables) == ["c"]
    var = part.entry.variables["c"]
    assert list(part.initial) == [var]
    assert not np.allclose(part.initial[var], part.entry.design[var])  # the file's initial overrides
    assert part.true is None  # no true value differs from the design


def test_load_part_with_truth(tmp_path):
    text = (FIXTURES / "cylinder.toml").read_text()
    path = tmp_path / "cyl.toml"
    path.write_text(text.replace('[parts.cyl.primitives.c]\ntype = "cylinder"\n',
                                 '[parts.cyl.primitives.c]\ntype = "cylinder"\ntrue = { radius = 601.0 }\n'))
    part = load_part(path, "cyl")
    var = part.entry.variables["c"]
    assert part.true is not None
    assert not np.allclose(part.true[var], part.entry.design[var])


def test_load_part_bad_key_is_one_line_naming_file_and_key(tmp_path):
    text = (FIXTURES / "cylinder.toml").read_text()
    path = tmp_path / "cyl.toml"
    path.write_text(text.replace("radius = 600.0", "radus = 600.0"))
    with pytest.raises(InputError) as ei:
        load_part(path)
    msg = str(ei.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: parts.cyl.primitives.c.radus: unknown key for a cylinder")


def test_load_part_unknown_name_and_no_parts(tmp_path):
    with pytest.raises(InputError) as ei:
        load_part(FIXTURES / "cylinder.toml", "nope")
    assert ei.value.key == "parts.nope" and "parts: cyl" in str(ei.value)
    path = tmp_path / "cams.toml"
    path.write_text(CAMERAS)
    with pytest.raises(InputError) as ei:
        load_part(path)
    assert (ei.value.path, ei.value.key) == (str(path), "parts")


def test_load_part_several_parts_needs_a_name(tmp_path):
    path = tmp_path / "two.toml"
    path.write_text('[parts.p]\ncsg = "a"\n[parts.p.primitives.a]\ntype = "sphere"\nradius = 10.0\n'
                    '[parts.q]\ncsg = "b"\n[parts.q.primitives.b]\ntype = "sphere"\nradius = 20.0\n'
                    'translate = [100.0, 0.0, 0.0]\n')
    with pytest.raises(InputError) as ei:
        load_part(path)
    assert ei.value.key == "parts" and "several parts (p, q)" in str(ei.value)
    assert load_part(path, "q").entry.name == "q"


def test_pose_from_file_values_unchanged(tmp_path):
    """The camera of load_cameras is the one rvec/tvec give (lp.camera.Pose.from_rt)."""
    path = tmp_path / "cams.toml"
    path.write_text(CAMERAS)
    ref = Pose.from_rt(np.array([0.1, -0.2, 0.05]), np.array([10.0, 20.0, 1500.0]))
    got = load_cameras(path).cameras()["a"].pose
    np.testing.assert_allclose(got.R_cam_world, ref.R_cam_world, rtol=0, atol=1e-15)
    np.testing.assert_allclose(got.C_world, ref.C_world, rtol=0, atol=1e-12)
