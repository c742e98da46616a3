"""OpenCV FileStorage camera YAML, read and written with ``cv2.FileStorage``.

Keys (docs/conventions.md): ``image_width``, ``image_height`` (int, optional), ``camera_matrix`` (3x3),
``distortion_coefficients`` (``k1, k2, p1, p2, k3``; 4, 5 or more elements, the ones beyond the fifth
zero) and, for a posed camera, ``rvec`` and ``tvec`` (3x1, OpenCV's ``rt_cam_world``).
Matrices are OpenCV's ``!!opencv-matrix`` nodes; a plain YAML sequence of numbers is accepted as well.

Every problem with a file raises :class:`lp.errors.InputError` naming the file, the key and the problem.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from lp.camera import Camera, Intrinsics, Pose, check_camera_matrix, dist5_from_opencv
from lp.errors import InputError
from lp.scene.csvlines import regular_file
from lp.scene.reading import MAX_F_PX, MAX_IMAGE_SIZE_PX, MAX_MAGNITUDE, MIN_F_PX

KEY_WIDTH = "image_width"
KEY_HEIGHT = "image_height"
KEY_K = "camera_matrix"
KEY_DIST = "distortion_coefficients"
KEY_RVEC = "rvec"
KEY_TVEC = "tvec"
#: the largest camera file read (bytes).
MAX_CAMERA_BYTES = 16 << 20


# ----------------------------------------------------------------------------------------------
# Reading
# ----------------------------------------------------------------------------------------------


#: the largest ``rows`` / ``cols`` of a matrix of a camera file (the largest is a 1 x 14 distortion row).
MAX_MATRIX_DIM = 16
_DIM_LINE = re.compile(r"^(\s*)(rows|cols)\s*:\s*(.*?)\s*$")


def _check_matrix_sizes(path: Path) -> None:
    """InputError naming the matrix key, before OpenCV reads the file, for a ``rows`` or ``cols`` that
    is not an integer from 1 to :data:`MAX_MATRIX_DIM`: OpenCV allocates rows x cols first (``rows:
    1e308`` asked for 80 GiB)."""
    try:
        lines = path.read_bytes().decode("utf-8", errors="replace").splitlines()
    except OSError:
        return  # reported by FileStorage below
    key = None
    for ln in lines:
        top = re.match(r"^([A-Za-z_][\w-]*)\s*:", ln)
        if top:
            key = top.group(1)
        m = _DIM_LINE.match(ln)
        if m and m.group(1):
            v = m.group(3)
            if not (v.isdigit() and 1 <= int(v) <= MAX_MATRIX_DIM):
                raise InputError(path, f"{key}.{m.group(2)}" if key else m.group(2),
                                 f"must be an integer from 1 to {MAX_MATRIX_DIM}, not {v[:40]!r}")


def _open_for_reading(path: Path) -> cv2.FileStorage:
    """Open ``path`` as a FileStorage, raising InputError if it is missing or does not parse."""
    import cv2

    regular_file(path, None, "camera file", MAX_CAMERA_BYTES)
    _check_matrix_sizes(path)
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as e:
        cause = e.__cause__ if e.__cause__ is not None else e
        raise InputError(path, None, f"not a readable OpenCV FileStorage file ({_short(cause)})") from e
    if not fs.isOpened():
        raise InputError(path, None, "not a readable OpenCV FileStorage file")
    return fs


def _short(err: BaseException) -> str:
    """Last non-empty line of an OpenCV error message."""
    lines = [ln.strip() for ln in str(err).splitlines() if ln.strip()]
    return lines[-1] if lines else type(err).__name__


def _node_array(path: Path, node, key: str) -> np.ndarray:
    """Numbers of a matrix or sequence node as a float array (matrix shape kept, a sequence is 1-D)."""
    import cv2

    if node.isMap():
        try:
            a = node.mat()
        except cv2.error as e:
            raise InputError(path, key, f"not an OpenCV matrix ({_short(e)})") from e
        if a is None:
            raise InputError(path, key, "not an OpenCV matrix")
        return np.asarray(a, dtype=float)
    if node.isSeq():
        items = [node.at(i) for i in range(node.size())]
        if not all(it.isInt() or it.isReal() for it in items):
            raise InputError(path, key, "sequence must contain numbers only")
        return np.array([it.real() for it in items], dtype=float)
    raise InputError(path, key, "must be a matrix or a sequence of numbers")


def _read_array(path: Path, fs, key: str, n: int, shapes, required: bool = True):
    """Finite float array of ``n`` elements at ``key`` whose shape is one of ``shapes`` (or None if absent)."""
    node = fs.getNode(key)
    if node.empty():
        if required:
            raise InputError(path, key, "missing")
        return None
    a = _node_array(path, node, key)
    if a.shape not in shapes and a.shape != (n,):
        raise InputError(path, key, f"wrong shape {a.shape}, expected one of {sorted(set(shapes))}")
    if not np.all(np.isfinite(a)):
        raise InputError(path, key, "contains NaN or infinite values")
    if np.any(np.abs(a) > MAX_MAGNITUDE):
        raise InputError(path, key, f"is out of range; |value| <= {MAX_MAGNITUDE:g} is accepted")
    return a


def _read_size(path: Path, fs, key: str) -> int | None:
    """Positive integer at ``key``, or None if absent."""
    node = fs.getNode(key)
    if node.empty():
        return None
    value = node.real() if (node.isInt() or node.isReal()) else None
    if value is None or not np.isfinite(value) or value != int(value) or value <= 0:
        raise InputError(path, key, "must be a positive integer")
    if value > MAX_IMAGE_SIZE_PX:
        raise InputError(path, key, f"is out of range ({value:g}); at most {MAX_IMAGE_SIZE_PX} px is accepted")
    return int(value)


def _read_distortion(path: Path, fs) -> np.ndarray:
    """The distortion vector, any of OpenCV's lengths (4, 5, 8, 12, 14), as a 1-D array."""
    node = fs.getNode(KEY_DIST)
    if node.empty():
        raise InputError(path, KEY_DIST, "missing")
    d = _node_array(path, node, KEY_DIST)
    if d.ndim == 2 and 1 in d.shape:
        d = d.reshape(-1)
    if d.ndim != 1 or d.size < 4:
        raise InputError(path, KEY_DIST, f"wrong shape {d.shape}, expected 1xN or Nx1 with N >= 4")
    if not np.all(np.isfinite(d)):
        raise InputError(path, KEY_DIST, "contains NaN or infinite values")
    if np.any(np.abs(d) > MAX_MAGNITUDE):
        raise InputError(path, KEY_DIST, f"is out of range; |value| <= {MAX_MAGNITUDE:g} is accepted")
    return d


def _read_intrinsics(path: Path, fs) -> Intrinsics:
    """Intrinsics (with image size) from an open FileStorage."""
    width, height = _read_size(path, fs, KEY_WIDTH), _read_size(path, fs, KEY_HEIGHT)
    K = _read_array(path, fs, KEY_K, 9, [(3, 3)]).reshape(3, 3)
    try:
        check_camera_matrix(K)
    except ValueError as e:
        raise InputError(path, KEY_K, str(e)) from e
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise InputError(path, KEY_K, "focal lengths fx, fy must be positive")
    if not (MIN_F_PX <= K[0, 0] <= MAX_F_PX and MIN_F_PX <= K[1, 1] <= MAX_F_PX):
        raise InputError(path, KEY_K, f"focal lengths fx, fy are out of range; {MIN_F_PX:g} to {MAX_F_PX:g} px is accepted")
    dist = _read_distortion(path, fs)
    try:
        dist5_from_opencv(dist)
    except ValueError as e:
        raise InputError(path, KEY_DIST, str(e)) from e
    return Intrinsics.from_opencv(K, dist, width, height)


def _read_pose(path: Path, fs) -> Pose | None:
    """Pose from ``rvec``/``tvec`` if both are present, None if neither; InputError if only one is."""
    shapes = [(3, 1), (1, 3)]
    rvec = _read_array(path, fs, KEY_RVEC, 3, shapes, required=False)
    tvec = _read_array(path, fs, KEY_TVEC, 3, shapes, required=False)
    if rvec is None and tvec is None:
        return None
    if rvec is None or tvec is None:
        missing = KEY_RVEC if rvec is None else KEY_TVEC
        raise InputError(path, missing, f"missing (both {KEY_RVEC} and {KEY_TVEC} are needed for a posed camera)")
    return Pose.from_rt(rvec.reshape(3), tvec.reshape(3))


def read_camera_yaml(path) -> Camera | Intrinsics:
    """Read an OpenCV camera YAML: a :class:`Camera` if it has ``rvec``/``tvec``, else :class:`Intrinsics`.

    The camera is named after the file's stem. Raises :class:`InputError` for a missing or unparsable
    file, a missing key, a wrong shape, NaN/inf values or distortion terms this model does not have.
    """
    path = Path(path)
    fs = _open_for_reading(path)
    try:
        intr = _read_intrinsics(path, fs)
        pose = _read_pose(path, fs)
    finally:
        fs.release()
    return intr if pose is None else Camera(intr, pose, name=path.stem)


# ----------------------------------------------------------------------------------------------
# Writing
# ----------------------------------------------------------------------------------------------


#: the key of a rotation written without its translation (a camera whose ``tvec`` is not determined).
KEY_RVEC_ONLY = "rvec_rotation_only"


def write_camera_yaml(path, camera_or_intrinsics: Camera | Intrinsics, tvec_determined: bool = True,
                      comment: str | None = None) -> None:
    """Write a :class:`Camera` (with ``rvec``, ``tvec``) or :class:`Intrinsics` as OpenCV camera YAML.

    ``image_width``/``image_height`` are written when known. Always YAML, whatever the extension.
    ``tvec_determined`` False (a Camera whose translation the data did not determine): the rotation is
    written as :data:`KEY_RVEC_ONLY` with a comment, without ``rvec``/``tvec``, so the file reads back as
    :class:`Intrinsics` (not as a posed camera with a made-up translation). ``comment``: an optional
    ``#`` line written first.
    """
    if isinstance(camera_or_intrinsics, Camera):
        intr, pose = camera_or_intrinsics.intrinsics, camera_or_intrinsics.pose
    elif isinstance(camera_or_intrinsics, Intrinsics):
        intr, pose = camera_or_intrinsics, None
    else:
        raise TypeError(f"expected Camera or Intrinsics, got {type(camera_or_intrinsics).__name__}")
    import cv2

    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_FORMAT_YAML)
    if not fs.isOpened():
        raise OSError(f"cannot open {path} for writing")
    try:
        if intr.width is not None:
            fs.write(KEY_WIDTH, int(intr.width))
        if intr.height is not None:
            fs.write(KEY_HEIGHT, int(intr.height))
        fs.write(KEY_K, intr.K())
        fs.write(KEY_DIST, intr.dist_opencv().reshape(1, 5))
        if comment:
            fs.writeComment(comment)
        if pose is not None and tvec_determined:
            fs.write(KEY_RVEC, pose.rvec.reshape(3, 1))
            fs.write(KEY_TVEC, pose.tvec.reshape(3, 1))
        elif pose is not None:
            fs.writeComment("tvec: not determined by these data (lines alone): the rotation only, as rvec_rotation_only")
            fs.write(KEY_RVEC_ONLY, pose.rvec.reshape(3, 1))
    finally:
        fs.release()
