"""lp.scene.camera_formats: COLMAP, mrcal and ROS cameras round-trip through lp and through the
formats' own readers (pycolmap; mrcal by Debian's python3-mrcal when installed), with the pixel
conventions (COLMAP's origin half a pixel off lp's) checked by projecting points."""
from __future__ import annotations

import json
import shutil
import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pytest

from lp.camera import Camera, Intrinsics, Pose
from lp.errors import InputError
from lp.scene.camera_formats import (read_colmap, read_mrcal, read_ros_camera_info, write_colmap, write_mrcal,
                                     write_ros_camera_info)

X = np.array([[10.0, 20, 30], [-40, 5, 60], [0, 0, 0], [55, -35, -20]])


def _cams():
    return [Camera(Intrinsics(800, 810, 319.3, 241.2, 0, -0.1, 0.02, 0.001, 0.0005, -0.0003, 640, 480),
                   Pose.look_at([100, -500, 300], [0, 0, 0]), "left"),
            Camera(Intrinsics(700, 700, 320, 240, 0, -0.05, 0.01, 0, 0.0002, 0.0001, 640, 480),
                   Pose.look_at([-200, -500, 250], [0, 0, 0]), "right"),
            Camera(Intrinsics(650, 650, 300, 200, width=600, height=400), Pose.look_at([0, -600, 50], [0, 0, 0]), "top")]


def test_colmap_round_trip_and_pycolmap(tmp_path):
    pycolmap = pytest.importorskip("pycolmap")
    cams = _cams()
    write_colmap(tmp_path / "m", cams)
    back = read_colmap(tmp_path / "m")
    assert [c.name for c in back] == ["left", "right", "top"]
    for a, b in zip(cams, back):
        np.testing.assert_allclose(b.intrinsics.vector(), a.intrinsics.vector(), atol=1e-12)
        np.testing.assert_allclose(b.project(X), a.project(X), atol=1e-9)
    rec = pycolmap.Reconstruction(str(tmp_path / "m"))
    models = {img.name: rec.cameras[img.camera_id].model_name for img in rec.images.values()}
    assert models == {"left.png": "FULL_OPENCV", "right.png": "OPENCV", "top.png": "PINHOLE"}
    for img in rec.images.values():
        cam = next(c for c in cams if c.name + ".png" == img.name)
        q = np.array([img.project_point(x) for x in X])
        np.testing.assert_allclose(q - 0.5, cam.project(X), atol=1e-9)  # COLMAP's pixel centres at +0.5
    # and what pycolmap writes (COLMAP 3.12+ text, with rigs.txt and frames.txt) reads back the same
    (tmp_path / "w").mkdir()
    rec.write_text(str(tmp_path / "w"))
    again = read_colmap(tmp_path / "w")
    for img in rec.images.values():
        cam = next(c for c in again if c.name + ".png" == img.name)
        np.testing.assert_allclose(np.array([img.project_point(x) for x in X]) - 0.5, cam.project(X), atol=1e-9)


def test_colmap_documented_example(tmp_path):
    # the cameras.txt / images.txt of COLMAP's "Output format" page (one SIMPLE_RADIAL camera and two
    # PINHOLE ones; the images' 2D points lines), numbers as printed there
    (tmp_path / "cameras.txt").write_text(textwrap.dedent("""\
        # Camera list with one line of data per camera:
        #   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]
        # Number of cameras: 3
        1 SIMPLE_PINHOLE 3072 2304 2559.81 1536 1152
        2 PINHOLE 3072 2304 2560.56 2560.56 1536 1152
        3 SIMPLE_RADIAL 3072 2304 2559.69 1536 1152 -0.0218531
        """))
    (tmp_path / "images.txt").write_text(textwrap.dedent("""\
        # Image list with two lines of data per image:
        #   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME
        #   POINTS2D[] as (X, Y, POINT3D_ID)
        # Number of images: 2, mean observations per image: 2
        1 0.851773 0.0165051 0.503764 -0.142941 -0.737434 1.02973 3.74354 1 P1180141.JPG
        2362.39 248.498 58396 1784.7 268.254 59027 1784.7 268.254 -1
        2 0.851764 0.0159085 0.503766 -0.142956 -0.736914 1.02937 3.74357 3 P1180142.JPG
        1190.83 663.957 23056 1258.77 640.354 59070
        """))
    a, b = read_colmap(tmp_path)  # its quaternions have 6 digits: normalised
    assert (a.name, b.name) == ("P1180141", "P1180142")
    assert a.intrinsics.fx == a.intrinsics.fy == 2559.81 and a.intrinsics.cx == 1535.5 and a.intrinsics.width == 3072
    assert b.intrinsics.k1 == -0.0218531
    np.testing.assert_allclose(a.pose.tvec, [-0.737434, 1.02973, 3.74354], atol=1e-12)
    text = (tmp_path / "images.txt").read_text()
    (tmp_path / "images.txt").write_text(text.replace("1 0.851773 0.0165051", "1 0.951773 0.0165051"))
    with pytest.raises(InputError, match="images.txt: line 5: the quaternion's norm is 1.0"):
        read_colmap(tmp_path)


def test_colmap_bad_inputs(tmp_path):
    write_colmap(tmp_path, _cams()[:1])
    cams_txt = (tmp_path / "cameras.txt").read_text()
    for bad, msg in (("1 OPENCV_FISHEYE 640 480 800 800 320 240 0 0 0 0", "not one lp reads"),
                     ("1 PINHOLE 640 480 800 800 320", "has 4 parameters"),
                     ("1 PINHOLE 640 -480 800 800 320 240", "must be positive"),
                     ("1 PINHOLE 640 480 800 nan 320 240", "NaN"),
                     ("1 FULL_OPENCV 640 480 800 800 320 240 0 0 0 0 0 0.1 0 0", "non-zero k4")):
        (tmp_path / "cameras.txt").write_text(bad + "\n")
        with pytest.raises(InputError, match=msg) as e:
            read_colmap(tmp_path)
        assert "cameras.txt: line 1" in str(e.value)
    (tmp_path / "cameras.txt").write_text(cams_txt.replace("\n1 ", "\n7 "))
    with pytest.raises(InputError, match="camera id 1 is not in cameras.txt"):
        read_colmap(tmp_path)
    skewed = Camera(Intrinsics(800, 800, 320, 240, 1.5, width=640, height=480), Pose.look_at([0, -500, 0], [0, 0, 0]))
    with pytest.raises(InputError, match="no skew"):
        write_colmap(tmp_path / "s", [skewed])


def _refused(reader, path, text, match):
    """``reader`` refuses the file ``path`` written with ``text``, with an InputError matching ``match``."""
    path.write_text(text)
    with pytest.raises(InputError, match=match):
        reader(path)


def _system_mrcal():
    py = shutil.which("python3", path="/usr/bin")
    if py is None:
        return None
    ok = subprocess.run([py, "-c", "import mrcal"], capture_output=True).returncode == 0
    return py if ok else None


MRCAL_PROJECT = textwrap.dedent("""\
    import json, sys, numpy as np, mrcal
    m = mrcal.cameramodel(sys.argv[1])
    X = np.array(json.loads(sys.argv[2]))
    Xc = mrcal.transform_point_rt(m.extrinsics_rt_fromref(), X)
    print(json.dumps({"q": mrcal.project(Xc, *m.intrinsics()).tolist(), "model": m.intrinsics()[0],
                      "size": [int(v) for v in m.imagersize()]}))
    """)

MRCAL_WRITE = textwrap.dedent("""\
    import sys, numpy as np, mrcal
    m = mrcal.cameramodel(intrinsics=("LENSMODEL_OPENCV8", np.array([900., 905., 330.2, 250.7, -0.2, 0.05, 0.001, -0.002, 0.01, 0, 0, 0])),
                          imagersize=(640, 480), extrinsics_rt_fromref=np.array([0.1, -0.2, 0.05, 10., -20., 600.]))
    m.write(sys.argv[1])
    """)


def test_mrcal_against_mrcal(tmp_path):
    py = _system_mrcal()
    if py is None:
        pytest.skip("mrcal not installed for /usr/bin/python3 (Debian: apt-get install python3-mrcal)")
    for cam in _cams():
        path = write_mrcal(tmp_path / f"{cam.name}.cameramodel", cam)
        out = subprocess.run([py, "-c", MRCAL_PROJECT, str(path), json.dumps(X.tolist())], capture_output=True,
                             text=True, check=True)
        got = json.loads(out.stdout)
        np.testing.assert_allclose(np.array(got["q"]), cam.project(X), atol=1e-9)
        assert got["size"] == [cam.intrinsics.width, cam.intrinsics.height]
        back = read_mrcal(path)
        np.testing.assert_allclose(back.project(X), cam.project(X), atol=1e-9)
    path = tmp_path / "from_mrcal.cameramodel"
    subprocess.run([py, "-c", MRCAL_WRITE, str(path)], check=True, capture_output=True)
    cam = read_mrcal(path)
    out = subprocess.run([py, "-c", MRCAL_PROJECT, str(path), json.dumps(X.tolist())], capture_output=True, text=True,
                         check=True)
    np.testing.assert_allclose(np.array(json.loads(out.stdout)["q"]), cam.project(X), atol=1e-9)


def test_mrcal_file_as_documented(tmp_path):
    # the layout of mrcal's documentation ("cameramodel file format"), an OPENCV8 model with k4-k6 zero
    (tmp_path / "cam.cameramodel").write_text(textwrap.dedent("""\
        # generated with mrcal-calibrate-cameras
        {
            'lensmodel':  'LENSMODEL_OPENCV8',
            # intrinsics are fx,fy,cx,cy,distortion0,distortion1,....
            'intrinsics': [ 1761.181055, 1761.250444, 1965.706996, 1087.518797, -0.01266096516, 0.03590794372,
                            -0.0002547045941, 0.0005275929652, 0.01968883397, 0.0, 0.0, 0.0, ],
            # extrinsics are rt_fromref
            'extrinsics': [ 0, 0, 0, 0, 0, 0, ],
            'imagersize': [ 4000, 2200, ],
        }
        """))
    cam = read_mrcal(tmp_path / "cam.cameramodel")
    assert cam.name == "cam" and cam.intrinsics.fx == 1761.181055 and cam.intrinsics.k3 == 0.01968883397
    assert cam.intrinsics.p2 == 0.0005275929652 and cam.intrinsics.width == 4000
    text = (tmp_path / "cam.cameramodel").read_text()
    _refused(read_mrcal, tmp_path / "bad.cameramodel", text.replace("0.0, 0.0, 0.0, ]", "0.1, 0.0, 0.0, ]"), "non-zero k4")
    _refused(read_mrcal, tmp_path / "bad.cameramodel", text.replace("LENSMODEL_OPENCV8", "LENSMODEL_CAHVOR"), "lensmodel: 'LENSMODEL_CAHVOR' is not one lp reads")
    _refused(read_mrcal, tmp_path / "bad.cameramodel", "__import__('os').system('true')", "not an mrcal cameramodel")


def test_ros_camera_info(tmp_path):
    cv2 = pytest.importorskip("cv2")
    # the ost.yaml that ROS's camera_calibration writes (its tutorial's example)
    (tmp_path / "ost.yaml").write_text(textwrap.dedent("""\
        image_width: 640
        image_height: 480
        camera_name: narrow_stereo
        camera_matrix:
          rows: 3
          cols: 3
          data: [423.06, 0, 340.76, 0, 421.22, 245.07, 0, 0, 1]
        distortion_model: plumb_bob
        distortion_coefficients:
          rows: 1
          cols: 5
          data: [-0.3277, 0.1130, 0.0008, -0.0003, 0]
        rectification_matrix:
          rows: 3
          cols: 3
          data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
        projection_matrix:
          rows: 3
          cols: 4
          data: [311.96, 0, 336.73, 0, 0, 367.76, 245.88, 0, 0, 0, 1, 0]
        """))
    intr = read_ros_camera_info(tmp_path / "ost.yaml")
    assert (intr.fx, intr.fy, intr.cx, intr.cy, intr.k1, intr.p1, intr.width) == (423.06, 421.22, 340.76, 245.07,
                                                                                 -0.3277, 0.0008, 640)
    cam = Camera(intr, Pose.look_at([0, -500, 100], [0, 0, 0]), "narrow_stereo")
    K, D, r, t = cam.to_opencv()
    q_cv, _ = cv2.projectPoints(X, r, t, K, D)
    np.testing.assert_allclose(cam.project(X), q_cv.reshape(-1, 2), atol=1e-9)
    path = write_ros_camera_info(tmp_path / "out.yaml", cam)
    again = read_ros_camera_info(path)
    np.testing.assert_array_equal(again.vector(), intr.vector())
    text = (tmp_path / "ost.yaml").read_text()
    _refused(read_ros_camera_info, tmp_path / "bad.yaml", text.replace("plumb_bob", "equidistant"), "distortion_model: 'equidistant' is not one lp reads")
    _refused(read_ros_camera_info, tmp_path / "bad.yaml", text.replace("data: [423.06, 0, 340.76, 0, 421.22, 245.07, 0, 0, 1]", "data: [1, 2]"), "camera_matrix.data: must have 9 numbers")
    _refused(read_ros_camera_info, tmp_path / "bad.yaml", text.replace("image_width: 640\n", ""), "image_width: missing")
    rational = text.replace("plumb_bob", "rational_polynomial").replace(
        "cols: 5\n  data: [-0.3277, 0.1130, 0.0008, -0.0003, 0]", "cols: 8\n  data: [-0.3277, 0.1130, 0.0008, -0.0003, 0, 0, 0, 0]")
    (tmp_path / "r.yaml").write_text(rational)
    assert read_ros_camera_info(tmp_path / "r.yaml").k1 == -0.3277
    (tmp_path / "r.yaml").write_text(rational.replace("0, 0, 0, 0]", "0, 0.2, 0, 0]"))
    with pytest.raises(InputError, match="non-zero k4"):
        read_ros_camera_info(tmp_path / "r.yaml")


def test_scene_file_names_the_formats(tmp_path):
    from lp.scene import load_cameras

    left, right, top = _cams()
    write_colmap(tmp_path / "sparse", [left, right])
    write_mrcal(tmp_path / "top.cameramodel", top)
    write_ros_camera_info(tmp_path / "ros.yaml", right)
    (tmp_path / "cams.toml").write_text(textwrap.dedent("""\
        [cameras.left]
        file = "sparse"
        [cameras.right]
        file = "sparse/images.txt"
        [cameras.top]
        file = "top.cameramodel"
        [cameras.info]
        file = "ros.yaml"
        rvec = [0.1, -0.2, 0.05]
        tvec = [10.0, 20.0, 1500.0]
        """))
    got = load_cameras(tmp_path / "cams.toml").cameras()
    for cam in (left, right, top):
        np.testing.assert_allclose(got[cam.name].project(X), cam.project(X), atol=1e-9)
    np.testing.assert_array_equal(got["info"].intrinsics.vector(), right.intrinsics.vector())
    (tmp_path / "cams.toml").write_text('[cameras.nobody]\nfile = "sparse"\n')
    with pytest.raises(InputError, match="has no image named 'nobody'"):
        load_cameras(tmp_path / "cams.toml")
