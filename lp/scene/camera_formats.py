"""Cameras in the formats of the tools users already have: COLMAP text models, mrcal
``.cameramodel`` files and ROS ``camera_info`` YAML, read into and written from lp's
:class:`lp.camera.Camera` / :class:`lp.camera.Intrinsics`.

lp's camera is projection ∘ Brown–Conrady distortion (k1, k2, k3, p1, p2) ∘ affine (fx, fy, cx, cy,
skew), with the origin at the centre of the top-left pixel (docs/conventions.md). Each reader maps
the format's models that this camera can represent exactly and refuses the others with one line
naming the file, the key and the model; each writer picks the smallest model of the format that holds
the camera and refuses a camera the format cannot hold (skew in COLMAP, mrcal and ROS).

Pixel conventions: COLMAP puts the origin at the top-left *corner* of the top-left pixel (its centre
is (0.5, 0.5)), so cx, cy differ by 0.5 px from lp's; mrcal and ROS (OpenCV's convention) put it at
the pixel's centre, as lp does. Poses: COLMAP's ``images.txt`` holds R_cam_world as a unit
quaternion (QW, QX, QY, QZ) and t_cam_world (TX, TY, TZ), mrcal's ``extrinsics`` is rt_cam_ref
(Rodrigues vector, translation); both as OpenCV's ``(rvec, tvec)``: p_cam = R p_world + t.
``camera_info`` has no pose (its ``projection_matrix`` is for rectified stereo): it reads as
intrinsics.
"""
from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np

from lp.camera import Camera, Intrinsics, Pose
from lp.errors import InputError

__all__ = [
    "read_colmap", "write_colmap", "read_mrcal", "write_mrcal", "read_ros_camera_info",
    "write_ros_camera_info", "read_camera_file", "camera_file_format", "COLMAP_MODELS", "MRCAL_MODELS",
    "ROS_MODELS", "COLMAP_PIXEL_OFFSET", "QUATERNION_NORM_TOL",
]

#: lp's cx, cy = COLMAP's cx, cy − this (COLMAP's origin is the top-left pixel's corner)
COLMAP_PIXEL_OFFSET = 0.5

#: a quaternion of images.txt whose norm is further than this from 1 is refused (nearer: normalised,
#: as COLMAP does; hand-copied files carry 6 digits)
QUATERNION_NORM_TOL = 1e-3

#: COLMAP camera models lp reads -> their parameter names (COLMAP's order)
COLMAP_MODELS = {
    "SIMPLE_PINHOLE": ("f", "cx", "cy"),
    "PINHOLE": ("fx", "fy", "cx", "cy"),
    "SIMPLE_RADIAL": ("f", "cx", "cy", "k1"),
    "RADIAL": ("f", "cx", "cy", "k1", "k2"),
    "OPENCV": ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"),
    "FULL_OPENCV": ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"),
}

#: mrcal lens models lp reads -> the names of their distortion terms after (fx, fy, cx, cy)
MRCAL_MODELS = {
    "LENSMODEL_PINHOLE": (),
    "LENSMODEL_OPENCV4": ("k1", "k2", "p1", "p2"),
    "LENSMODEL_OPENCV5": ("k1", "k2", "p1", "p2", "k3"),
    "LENSMODEL_OPENCV8": ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"),
    "LENSMODEL_OPENCV12": ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4"),
    "LENSMODEL_OPENCV14": ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tx", "ty"),
}

#: terms of the models above that lp's camera does not have (they must be zero to be read)
_EXTRA_TERMS = ("k4", "k5", "k6", "s1", "s2", "s3", "s4", "tx", "ty")


def _intrinsics_from_terms(path, key, model, terms: dict, width, height) -> Intrinsics:
    extra = {k: v for k, v in terms.items() if k in _EXTRA_TERMS and v != 0.0}
    if extra:
        raise InputError(path, key, f"model {model} with non-zero {', '.join(sorted(extra))}: lp's camera has "
                                    f"no rational, thin-prism or tilt terms (docs/conventions.md)")
    f = terms.get("f")
    fx, fy = (f, f) if f is not None else (terms["fx"], terms["fy"])
    vals = [fx, fy, terms["cx"], terms["cy"]] + [terms.get(k, 0.0) for k in ("k1", "k2", "k3", "p1", "p2")]
    if not all(math.isfinite(v) for v in vals) or not (fx > 0 and fy > 0):
        raise InputError(path, key, "focal lengths must be positive and every parameter finite")
    return Intrinsics(fx, fy, terms["cx"], terms["cy"], 0.0, terms.get("k1", 0.0), terms.get("k2", 0.0),
                      terms.get("k3", 0.0), terms.get("p1", 0.0), terms.get("p2", 0.0), width, height)


def _no_skew(intr: Intrinsics, what: str) -> None:
    if intr.skew != 0.0:
        raise InputError(None, "skew", f"{what} has no skew term; this camera's skew is {intr.skew:g} px")


def _size(path, key, w, h):
    try:
        w, h = int(w), int(h)
    except (TypeError, ValueError):
        raise InputError(path, key, f"the image size must be two whole numbers, not {w!r} {h!r}") from None
    if w <= 0 or h <= 0:
        raise InputError(path, key, f"the image size must be positive, not {w} x {h}")
    return w, h


# ---------------------------------------------------------------------------------------------- COLMAP


def _colmap_lines(path: Path):
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(path, None, f"cannot read ({exc.strerror or exc})") from None
    for no, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if s and not s.startswith("#"):
            yield no, s


def _floats(path, no, cells, what):
    try:
        vals = [float(c) for c in cells]
    except ValueError:
        raise InputError(path, f"line {no}", f"{what}: not a number in {' '.join(cells)!r}") from None
    if not all(math.isfinite(v) for v in vals):
        raise InputError(path, f"line {no}", f"{what}: NaN or infinite value")
    return vals


def _read_colmap_cameras(path: Path) -> dict:
    cams = {}
    for no, s in _colmap_lines(path):
        cells = s.split()
        if len(cells) < 4:
            raise InputError(path, f"line {no}", "a camera line is CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]")
        cid, model = cells[0], cells[1]
        if model not in COLMAP_MODELS:
            raise InputError(path, f"line {no}", f"camera model {model} is not one lp reads "
                                                 f"({', '.join(COLMAP_MODELS)})")
        names = COLMAP_MODELS[model]
        if len(cells) != 4 + len(names):
            raise InputError(path, f"line {no}", f"model {model} has {len(names)} parameters "
                                                 f"({' '.join(names)}), the line {len(cells) - 4}")
        w, h = _size(path, f"line {no}", cells[2], cells[3])
        terms = dict(zip(names, _floats(path, no, cells[4:], f"camera {cid}")))
        terms["cx"] -= COLMAP_PIXEL_OFFSET
        terms["cy"] -= COLMAP_PIXEL_OFFSET
        if cid in cams:
            raise InputError(path, f"line {no}", f"camera id {cid} appears twice")
        cams[cid] = _intrinsics_from_terms(path, f"line {no}", model, terms, w, h)
    return cams


def read_colmap(folder) -> list:
    """The posed cameras of a COLMAP text model: ``folder`` holds ``cameras.txt`` and
    ``images.txt`` (the 2D points of ``images.txt`` are skipped). One :class:`lp.camera.Camera` per
    image, in the file's order, named after the image's file name without its suffix. Raises
    :class:`lp.errors.InputError` (file, line, problem) for a missing file, a model lp's camera does
    not hold, a wrong number of parameters, an unknown camera id, a quaternion whose norm is not 1 within :data:`QUATERNION_NORM_TOL` or two
    images of the same name."""
    folder = Path(folder)
    cams = _read_colmap_cameras(folder / "cameras.txt")
    path = folder / "images.txt"
    try:
        raw = path.read_text().splitlines()
    except OSError as exc:
        raise InputError(path, None, f"cannot read ({exc.strerror or exc})") from None
    from scipy.spatial.transform import Rotation

    out, names, points_next = [], set(), False
    for no, line in enumerate(raw, 1):
        s = line.strip()
        if s.startswith("#"):
            continue
        if points_next:  # the second line of an image: its 2D points (maybe empty), not needed here
            points_next = False
            continue
        if not s:
            continue
        cells = s.split()
        if len(cells) != 10:
            raise InputError(path, f"line {no}", "an image line is IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME "
                                                 "(a name with spaces is not read)")
        qw, qx, qy, qz, tx, ty, tz = _floats(path, no, cells[1:8], f"image {cells[0]}")
        cid, name = cells[8], cells[9]
        if cid not in cams:
            raise InputError(path, f"line {no}", f"camera id {cid} is not in cameras.txt")
        norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        if abs(norm - 1.0) > QUATERNION_NORM_TOL:
            raise InputError(path, f"line {no}", f"the quaternion's norm is {norm:.9g}, not 1")
        R = Rotation.from_quat([qx, qy, qz, qw]).as_matrix()  # normalised (as COLMAP does on reading)
        stem = Path(name).stem
        if stem in names:
            raise InputError(path, f"line {no}", f"two images named {stem!r}")
        names.add(stem)
        out.append(Camera(cams[cid], Pose(R, -R.T @ np.array([tx, ty, tz])), stem))
        points_next = True
    if not out:
        raise InputError(path, None, "no image")
    return out


def write_colmap(folder, cameras) -> list:
    """Write ``cameras`` (posed :class:`lp.camera.Camera`s) as a COLMAP text model into ``folder``
    (created): ``cameras.txt`` (one camera per distinct intrinsics: PINHOLE without distortion,
    OPENCV with k1, k2, p1, p2, FULL_OPENCV when k3 is not zero), ``images.txt`` (image NAME = the
    camera's name + ".png", no 2D points) and an empty ``points3D.txt``, so that COLMAP and pycolmap
    read it as a reconstruction. Returns the paths written. Raises :class:`lp.errors.InputError`
    for a camera with skew or without an image size."""
    from scipy.spatial.transform import Rotation

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    ids, cam_lines, img_lines = {}, [], []
    for cam in cameras:
        k = cam.intrinsics
        _no_skew(k, "COLMAP")
        if k.width is None or k.height is None:
            raise InputError(None, cam.name, "COLMAP needs the image size (width, height)")
        key = tuple(k.vector()) + (k.width, k.height)
        if key not in ids:
            ids[key] = len(ids) + 1
            cx, cy = k.cx + COLMAP_PIXEL_OFFSET, k.cy + COLMAP_PIXEL_OFFSET
            if k.k3 != 0.0:
                model, params = "FULL_OPENCV", [k.fx, k.fy, cx, cy, k.k1, k.k2, k.p1, k.p2, k.k3, 0.0, 0.0, 0.0]
            elif any(v != 0.0 for v in (k.k1, k.k2, k.p1, k.p2)):
                model, params = "OPENCV", [k.fx, k.fy, cx, cy, k.k1, k.k2, k.p1, k.p2]
            else:
                model, params = "PINHOLE", [k.fx, k.fy, cx, cy]
            cam_lines.append(f"{ids[key]} {model} {k.width} {k.height} " + " ".join(repr(float(p)) for p in params))
        x, y, z, w = Rotation.from_matrix(cam.pose.R_cam_world).as_quat()
        if w < 0:
            x, y, z, w = -x, -y, -z, -w
        t = cam.pose.tvec
        nums = " ".join(repr(float(v)) for v in (w, x, y, z, t[0], t[1], t[2]))
        img_lines.append(f"{len(img_lines) // 2 + 1} {nums} {ids[key]} {cam.name}.png")
        img_lines.append("")
    paths = [folder / "cameras.txt", folder / "images.txt", folder / "points3D.txt"]
    paths[0].write_text("# Camera list with one line of data per camera:\n"
                        "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
                        f"# Number of cameras: {len(cam_lines)}\n" + "".join(s + "\n" for s in cam_lines))
    paths[1].write_text("# Image list with two lines of data per image:\n"
                        "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
                        "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
                        f"# Number of images: {len(img_lines) // 2}, mean observations per image: 0\n"
                        + "".join(s + "\n" for s in img_lines))
    paths[2].write_text("# 3D point list with one line of data per point:\n"
                        "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
                        "# Number of points: 0, mean track length: 0\n")
    return paths


# ---------------------------------------------------------------------------------------------- mrcal


def read_mrcal(path):
    """An mrcal ``.cameramodel`` file (a Python dict literal; read with ``ast.literal_eval``, no code
    runs): a :class:`lp.camera.Camera` named after the file's stem, posed by its ``extrinsics``
    (rt_cam_ref, the reference frame taken as lp's world), or :class:`lp.camera.Intrinsics` when
    it has none. Models: LENSMODEL_PINHOLE and LENSMODEL_OPENCV4/5, and OPENCV8/12/14 whose extra
    terms are zero. Raises :class:`lp.errors.InputError` for an unreadable file, a missing key, another
    lens model or non-zero extra terms."""
    path = Path(path)
    try:
        d = ast.literal_eval(path.read_text())
    except OSError as exc:
        raise InputError(path, None, f"cannot read ({exc.strerror or exc})") from None
    except (ValueError, SyntaxError, MemoryError, RecursionError) as exc:
        raise InputError(path, None, f"not an mrcal cameramodel (a Python dict literal): {type(exc).__name__}") from None
    if not isinstance(d, dict):
        raise InputError(path, None, "not an mrcal cameramodel: the file is not a dict")
    for key in ("lensmodel", "intrinsics", "imagersize"):
        if key not in d:
            raise InputError(path, key, "missing")
    model = d["lensmodel"]
    if model not in MRCAL_MODELS:
        raise InputError(path, "lensmodel", f"{model!r} is not one lp reads ({', '.join(MRCAL_MODELS)})")
    names = ("fx", "fy", "cx", "cy") + MRCAL_MODELS[model]
    vals = d["intrinsics"]
    if not isinstance(vals, (list, tuple)) or len(vals) != len(names):
        raise InputError(path, "intrinsics", f"{model} has {len(names)} intrinsics ({' '.join(names)})")
    try:
        vals = [float(v) for v in vals]
    except (TypeError, ValueError):
        raise InputError(path, "intrinsics", "not numbers") from None
    size = d["imagersize"]
    if not isinstance(size, (list, tuple)) or len(size) != 2:
        raise InputError(path, "imagersize", "must be [width, height]")
    w, h = _size(path, "imagersize", *size)
    intr = _intrinsics_from_terms(path, "intrinsics", model, dict(zip(names, vals)), w, h)
    rt = d.get("extrinsics")
    if rt is None:
        return intr
    try:
        rt = np.array([float(v) for v in rt])
    except (TypeError, ValueError):
        raise InputError(path, "extrinsics", "not numbers") from None
    if rt.shape != (6,) or not np.all(np.isfinite(rt)):
        raise InputError(path, "extrinsics", "must be rt_cam_ref: 6 finite numbers")
    return Camera(intr, Pose.from_rt(rt[:3], rt[3:]), path.stem)


def write_mrcal(path, camera) -> Path:
    """Write a :class:`lp.camera.Camera` (posed: ``extrinsics`` = its rt_cam_world) or
    :class:`lp.camera.Intrinsics` as an mrcal ``.cameramodel``: LENSMODEL_PINHOLE without distortion,
    else LENSMODEL_OPENCV5. Returns the path. Raises :class:`lp.errors.InputError` for skew or a
    missing image size."""
    intr = camera.intrinsics if isinstance(camera, Camera) else camera
    _no_skew(intr, "mrcal")
    if intr.width is None or intr.height is None:
        raise InputError(None, getattr(camera, "name", "camera"), "mrcal needs the image size (imagersize)")
    dist = [intr.k1, intr.k2, intr.p1, intr.p2, intr.k3]
    model = "LENSMODEL_OPENCV5" if any(v != 0.0 for v in dist) else "LENSMODEL_PINHOLE"
    vals = [intr.fx, intr.fy, intr.cx, intr.cy] + (dist if model != "LENSMODEL_PINHOLE" else [])
    lines = ["# generated by lp (lp.scene.camera_formats.write_mrcal)", "{",
             f"    'lensmodel':  '{model}',",
             "    # intrinsics are fx,fy,cx,cy,distortion0,distortion1,....",
             "    'intrinsics': [ " + ", ".join(repr(float(v)) for v in vals) + " ],",
             f"    'imagersize': [ {intr.width}, {intr.height} ],"]
    if isinstance(camera, Camera):
        lines.append("    # extrinsics are rt_fromref")
        lines.append("    'extrinsics': [ " + ", ".join(repr(float(v)) for v in camera.pose.rt()) + " ],")
    lines.append("}")
    path = Path(path)
    path.write_text("\n".join(lines) + "\n")
    return path


# ---------------------------------------------------------------------------------------------- ROS

#: ROS ``distortion_model`` names lp reads -> their coefficients in order
ROS_MODELS = {
    "plumb_bob": ("k1", "k2", "p1", "p2", "k3"),
    "rational_polynomial": ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"),
}


def _ros_matrix(path, d, key, rows, cols):
    m = d.get(key)
    if not isinstance(m, dict) or "data" not in m:
        raise InputError(path, key, "missing (a mapping with rows, cols and data)")
    data = m["data"]
    if not isinstance(data, list) or len(data) != rows * cols:
        raise InputError(path, f"{key}.data", f"must have {rows * cols} numbers")
    try:
        return np.array([float(v) for v in data]).reshape(rows, cols)
    except (TypeError, ValueError):
        raise InputError(path, f"{key}.data", "not numbers") from None


def read_ros_camera_info(path) -> Intrinsics:
    """A ROS ``camera_info`` YAML file (the calibration file of ``camera_calibration`` /
    ``camera_info_manager``): its ``camera_matrix``, ``distortion_model`` (plumb_bob, or
    rational_polynomial with k4-k6 zero) and ``distortion_coefficients``, and the image size, as
    :class:`lp.camera.Intrinsics`. Raises :class:`lp.errors.InputError` for a missing key, a wrong
    matrix, another distortion model or non-zero rational terms."""
    import yaml

    path = Path(path)
    try:
        d = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise InputError(path, None, f"cannot read ({exc.strerror or exc})") from None
    except yaml.YAMLError as exc:
        raise InputError(path, None, f"not YAML: {' '.join(str(exc).split())[:120]}") from None
    if not isinstance(d, dict):
        raise InputError(path, None, "not a camera_info mapping")
    for key in ("image_width", "image_height", "camera_matrix"):
        if key not in d:
            raise InputError(path, key, "missing")
    w, h = _size(path, "image_width", d["image_width"], d["image_height"])
    K = _ros_matrix(path, d, "camera_matrix", 3, 3)
    if K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
        raise InputError(path, "camera_matrix", "must be [fx, s, cx, 0, fy, cy, 0, 0, 1]")
    if K[0, 1] != 0:
        raise InputError(path, "camera_matrix", "a skew K[0][1] is not read (ROS's pinhole model has none)")
    model = d.get("distortion_model", "plumb_bob")
    if model not in ROS_MODELS:
        raise InputError(path, "distortion_model", f"{model!r} is not one lp reads ({', '.join(ROS_MODELS)})")
    names = ROS_MODELS[model]
    dist = d.get("distortion_coefficients", {"data": [0.0] * len(names)})
    data = dist.get("data") if isinstance(dist, dict) else None
    if not isinstance(data, list) or len(data) not in (len(names), 5 if model == "plumb_bob" else len(names)):
        raise InputError(path, "distortion_coefficients.data", f"{model} has {len(names)} coefficients")
    try:
        terms = dict(zip(names, [float(v) for v in data]))
    except (TypeError, ValueError):
        raise InputError(path, "distortion_coefficients.data", "not numbers") from None
    terms.update(fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2])
    return _intrinsics_from_terms(path, "distortion_coefficients", model, terms, w, h)


def write_ros_camera_info(path, camera, name: str | None = None) -> Path:
    """Write the intrinsics of ``camera`` (:class:`lp.camera.Camera` or
    :class:`lp.camera.Intrinsics`) as a ROS ``camera_info`` YAML (plumb_bob; rectification the
    identity, projection ``[K | 0]``), ``camera_name`` ``name`` or the camera's name. Returns the path.
    Raises :class:`lp.errors.InputError` for skew or a missing image size."""
    import yaml

    intr = camera.intrinsics if isinstance(camera, Camera) else camera
    _no_skew(intr, "ROS camera_info")
    if intr.width is None or intr.height is None:
        raise InputError(None, getattr(camera, "name", "camera"), "camera_info needs the image size")
    K = intr.K()
    P = np.hstack([K, np.zeros((3, 1))])
    doc = {
        "image_width": intr.width, "image_height": intr.height,
        "camera_name": name or getattr(camera, "name", "camera"),
        "camera_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in K.reshape(-1)]},
        "distortion_model": "plumb_bob",
        "distortion_coefficients": {"rows": 1, "cols": 5, "data": [float(v) for v in intr.dist_opencv()]},
        "rectification_matrix": {"rows": 3, "cols": 3, "data": [float(v) for v in np.eye(3).reshape(-1)]},
        "projection_matrix": {"rows": 3, "cols": 4, "data": [float(v) for v in P.reshape(-1)]},
    }
    path = Path(path)
    path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    return path


# ---------------------------------------------------------------------------------------------- any


def camera_file_format(path) -> str:
    """The format of a camera file by its name and first bytes: ``"colmap"`` (a folder with
    cameras.txt and images.txt, or one of those two files), ``"mrcal"`` (``.cameramodel``),
    ``"ros"`` (YAML with ``image_width`` and ``camera_matrix`` but no OpenCV ``%YAML:1.0`` header)
    or ``"opencv"`` (OpenCV FileStorage YAML/XML/JSON, lp's own calibration output)."""
    path = Path(path)
    if path.is_dir() or path.name in ("cameras.txt", "images.txt"):
        return "colmap"
    if path.suffix.lower() == ".cameramodel":
        return "mrcal"
    if path.suffix.lower() in (".yaml", ".yml"):
        try:
            head = path.read_text(errors="replace")[:4096]
        except OSError:
            return "opencv"
        if not head.lstrip().startswith("%YAML") and "!!opencv-matrix" not in head \
                and "image_width" in head and "camera_matrix" in head:
            return "ros"
    return "opencv"


def read_camera_file(path, name: str | None = None):
    """One camera from a file of any format of :func:`camera_file_format`: a posed
    :class:`lp.camera.Camera` or :class:`lp.camera.Intrinsics` (OpenCV YAML without a pose, ROS
    camera_info, mrcal without extrinsics). From a COLMAP model, the image whose file name without
    suffix is ``name``. Raises :class:`lp.errors.InputError` as the format's reader does, and for a
    COLMAP model without that image (naming those it has)."""
    fmt = camera_file_format(path)
    if fmt == "colmap":
        folder = Path(path) if Path(path).is_dir() else Path(path).parent
        cams = read_colmap(folder)
        for cam in cams:
            if cam.name == name:
                return cam
        raise InputError(folder, None, f"the COLMAP model has no image named {name!r} (without suffix); "
                                       f"images: {', '.join(c.name for c in cams[:20])}")
    if fmt == "mrcal":
        return read_mrcal(path)
    if fmt == "ros":
        return read_ros_camera_info(path)
    from lp.scene.opencv import read_camera_yaml

    return read_camera_yaml(path)
