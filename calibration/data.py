"""Calibration input: control points, image line segments, known 3D lines, and calibration patterns
detected in images with OpenCV.

CSV files (a header row first; blank lines and lines starting with ``#`` are skipped):

| file | header | meaning |
| --- | --- | --- |
| ``--points`` | ``view,X,Y,Z,u,v`` | a control point: world coordinates (units as given) and its pixel (taken unchanged) |
| ``--lines`` | ``view,direction,u1,v1,u2,v2`` (+ optional ``line``) | an image segment; ``direction`` is X, Y, Z (the world axis the 3D line is parallel to) or empty (unknown: the segments are clustered); ``(u1, v1) -> (u2, v2)`` runs towards +axis when the order is known; segments with the same ``line`` id in a view lie on one straight 3D line (their endpoints are collinear points for the plumb-line distortion) |
| ``--lines3d`` | ``line,X1,Y1,Z1,X2,Y2,Z2`` | two world points of a known 3D line, by ``line`` id (refinement adds the segment endpoints on it as curve points) |

Every problem with a file raises :class:`lp.errors.InputError` naming the file, the line and the column
(``cube.csv: line 7, column 'u': 'x1' is not a number``).
"""
from __future__ import annotations

import csv
import glob as globmod
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lp.scene.csvlines import csv_lines
from lp.errors import InputError

__all__ = [
    "CalibrationData", "Segment", "ViewPoints", "AXES", "read_points_csv", "read_lines_csv", "read_lines3d_csv",
    "write_points_csv", "write_lines_csv", "write_lines3d_csv", "parse_size", "Pattern", "parse_pattern",
    "detect_pattern", "points_from_images",
]

POINT_COLUMNS = ("view", "X", "Y", "Z", "u", "v")
LINE_COLUMNS = ("view", "direction", "u1", "v1", "u2", "v2")
LINE_OPTIONAL = ("line",)
LINE3D_COLUMNS = ("line", "X1", "Y1", "Z1", "X2", "Y2", "Z2")
AXES = ("X", "Y", "Z")


@dataclass
class Segment:
    """One image line segment: endpoints ``p1``, ``p2`` (px), the world ``direction`` ('X', 'Y', 'Z' or
    None), the id of the 3D ``line`` it lies on (or None), its ``view`` and where it came from."""

    view: str
    p1: np.ndarray
    p2: np.ndarray
    direction: str | None = None
    line: str | None = None
    where: str = ""

    def __post_init__(self):
        self.p1 = np.asarray(self.p1, float).reshape(2)
        self.p2 = np.asarray(self.p2, float).reshape(2)

    @property
    def length(self) -> float:
        """Length of the segment (px)."""
        return float(np.linalg.norm(self.p2 - self.p1))


@dataclass
class ViewPoints:
    """Control points of one view: world ``X`` (N, 3), pixels ``q`` (N, 2), and source line numbers."""

    name: str
    X: np.ndarray
    q: np.ndarray
    rows: list = field(default_factory=list)


@dataclass
class CalibrationData:
    """Everything a calibration may use: control points per view (ordered), segments, known 3D lines
    (id -> (A, B) two world points), the image size ``(width, height)`` or None, the pixel pitch (mm, for
    Tsai's sensor units) or None, and optionally the true cameras (simulations: view name -> Camera)."""

    points: dict = field(default_factory=dict)
    segments: list = field(default_factory=list)
    known_lines: dict = field(default_factory=dict)
    size: tuple | None = None
    pixel_size: float | None = None
    truth: dict | None = None
    sigma_px: float = 1.0
    source: dict = field(default_factory=dict)

    def views(self) -> list:
        """View names: those with points first (file order), then those that only have segments."""
        names = list(self.points)
        for s in self.segments:
            if s.view not in names:
                names.append(s.view)
        return names

    def segments_of(self, view: str) -> list:
        """(index, Segment) of the segments of a view, index into :attr:`segments`."""
        return [(i, s) for i, s in enumerate(self.segments) if s.view == view]


# ----------------------------------------------------------------------------------------------
# CSV
# ----------------------------------------------------------------------------------------------


def _read_rows(path, columns, optional=()):
    """Header-checked rows of a CSV: list of (line number, {column: text})."""
    path = Path(path)
    lines = csv_lines(path, columns)
    rows = list(csv.reader([ln for _, ln in lines], skipinitialspace=True))
    hline, header = lines[0][0], [h.strip() for h in rows[0]]
    for j, c in enumerate(header):
        if c not in columns and c not in optional:
            raise InputError(path, f"line {hline}, column {j + 1}",
                             f"unknown column '{c}' in the header; expected {','.join(columns)}"
                             + (f" (optional: {','.join(optional)})" if optional else ""))
    if len(set(header)) != len(header):
        raise InputError(path, f"line {hline}", "a column appears twice in the header")
    for c in columns:
        if c not in header:
            raise InputError(path, f"line {hline}", f"missing column '{c}' in the header "
                             f"(found {','.join(header) or 'nothing'}; expected {','.join(columns)})")
    out = []
    for (lineno, _), fields in zip(lines[1:], rows[1:]):
        if len(fields) < len(header):
            raise InputError(path, f"line {lineno}, column '{header[len(fields)]}'",
                             f"missing ({len(fields)} fields, expected {len(header)}: {','.join(header)})")
        if len(fields) > len(header):
            raise InputError(path, f"line {lineno}, column {len(header) + 1}",
                             f"extra field ({len(fields)} fields, expected {len(header)}: {','.join(header)})")
        out.append((lineno, {c: s.strip() for c, s in zip(header, fields)}))
    if not out:
        raise InputError(path, None, "no data rows (only the header)")
    return path, out


def _number(path, lineno, col, s) -> float:
    try:
        x = float(s)
    except ValueError:
        raise InputError(path, f"line {lineno}, column '{col}'",
                         "empty" if not s else f"'{s}' is not a number") from None
    if not math.isfinite(x):
        raise InputError(path, f"line {lineno}, column '{col}'", f"'{s}' is not a finite number")
    return x


def _text(path, lineno, col, s) -> str:
    if not s:
        raise InputError(path, f"line {lineno}, column '{col}'", "empty")
    return s


def read_points_csv(path) -> dict:
    """Control points of a ``view,X,Y,Z,u,v`` CSV: an ordered dict view name -> :class:`ViewPoints`."""
    path, rows = _read_rows(path, POINT_COLUMNS)
    acc: dict = {}
    for lineno, r in rows:
        view = _text(path, lineno, "view", r["view"])
        vals = [_number(path, lineno, c, r[c]) for c in POINT_COLUMNS[1:]]
        acc.setdefault(view, []).append((lineno, vals))
    out = {}
    for view, items in acc.items():
        a = np.array([v for _, v in items], float)
        out[view] = ViewPoints(view, a[:, :3], a[:, 3:5], [n for n, _ in items])
    return out


def read_lines_csv(path) -> list:
    """Segments of a ``view,direction,u1,v1,u2,v2[,line]`` CSV (direction X, Y, Z, case-insensitive, or empty)."""
    path, rows = _read_rows(path, LINE_COLUMNS, LINE_OPTIONAL)
    out = []
    for lineno, r in rows:
        view = _text(path, lineno, "view", r["view"])
        d = r["direction"].upper()
        if d not in ("",) + AXES:
            raise InputError(path, f"line {lineno}, column 'direction'",
                             f"'{r['direction']}' is not X, Y, Z or empty")
        u1, v1, u2, v2 = (_number(path, lineno, c, r[c]) for c in ("u1", "v1", "u2", "v2"))
        if u1 == u2 and v1 == v2:
            raise InputError(path, f"line {lineno}, column 'u2'", "the segment has zero length")
        line = r.get("line") or None
        out.append(Segment(view, (u1, v1), (u2, v2), d or None, line, f"{path.name} line {lineno}"))
    return out


def read_lines3d_csv(path) -> dict:
    """Known 3D lines of a ``line,X1,Y1,Z1,X2,Y2,Z2`` CSV: id -> (A (3,), B (3,))."""
    path, rows = _read_rows(path, LINE3D_COLUMNS)
    out = {}
    for lineno, r in rows:
        name = _text(path, lineno, "line", r["line"])
        v = np.array([_number(path, lineno, c, r[c]) for c in LINE3D_COLUMNS[1:]])
        if np.linalg.norm(v[3:] - v[:3]) == 0:
            raise InputError(path, f"line {lineno}, column 'X2'", "the two points coincide")
        if name in out:
            raise InputError(path, f"line {lineno}, column 'line'", f"line '{name}' is defined twice")
        out[name] = (v[:3], v[3:])
    return out


def write_points_csv(path, points: dict) -> None:
    """Write control points (view name -> :class:`ViewPoints`) as a ``view,X,Y,Z,u,v`` CSV."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(POINT_COLUMNS)
        for name, vp in points.items():
            for X, q in zip(vp.X, vp.q):
                w.writerow([name] + [f"{x:.6f}" for x in X] + [f"{x:.6f}" for x in q])


def write_lines_csv(path, segments: list) -> None:
    """Write segments as a ``view,direction,u1,v1,u2,v2,line`` CSV."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(LINE_COLUMNS + LINE_OPTIONAL)
        for s in segments:
            w.writerow([s.view, s.direction or ""] + [f"{x:.6f}" for x in (*s.p1, *s.p2)] + [s.line or ""])


def write_lines3d_csv(path, lines: dict) -> None:
    """Write known 3D lines (id -> (A, B)) as a ``line,X1,Y1,Z1,X2,Y2,Z2`` CSV."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(LINE3D_COLUMNS)
        for name, (A, B) in lines.items():
            w.writerow([name] + [f"{x:.6f}" for x in (*A, *B)])


def parse_size(text: str) -> tuple:
    """``"WIDTHxHEIGHT"`` -> (width, height) positive ints; InputError otherwise."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(text))
    if not m or int(m.group(1)) <= 0 or int(m.group(2)) <= 0:
        raise InputError(None, "--size", f"'{text}' is not WIDTHxHEIGHT in pixels (e.g. 640x480)")
    return int(m.group(1)), int(m.group(2))


# ----------------------------------------------------------------------------------------------
# calibration patterns in images
# ----------------------------------------------------------------------------------------------


@dataclass
class Pattern:
    """A planar calibration target: ``kind`` 'chessboard' (inner corners), 'circles' (symmetric grid) or
    'acircles' (asymmetric grid), ``cols`` x ``rows`` features, spacing ``size`` (world units)."""

    kind: str
    cols: int
    rows: int
    size: float

    def object_points(self) -> np.ndarray:
        """The target's points (N, 3) at Z = 0 in OpenCV's detection order."""
        if self.kind == "acircles":
            pts = [((2 * j + i % 2) * self.size, i * self.size, 0.0) for i in range(self.rows) for j in range(self.cols)]
            return np.array(pts, float)
        g = np.mgrid[0:self.cols, 0:self.rows].T.reshape(-1, 2) * self.size
        return np.hstack([g, np.zeros((len(g), 1))])


def parse_pattern(text: str) -> Pattern:
    """``chessboard:COLSxROWS:SIZE``, ``circles:COLSxROWS:SIZE`` or ``acircles:COLSxROWS:SIZE``."""
    m = re.fullmatch(r"\s*(chessboard|circles|acircles):(\d+)[xX](\d+):([0-9.eE+-]+)\s*", str(text))
    try:
        size = float(m.group(4)) if m else float("nan")
    except ValueError:
        size = float("nan")
    if not m or int(m.group(2)) < 2 or int(m.group(3)) < 2 or not (math.isfinite(size) and size > 0):
        raise InputError(None, "--pattern", f"'{text}' is not chessboard:COLSxROWS:SIZE, circles:COLSxROWS:SIZE "
                         "or acircles:COLSxROWS:SIZE (COLS, ROWS >= 2 inner corners / circles, SIZE > 0)")
    return Pattern(m.group(1), int(m.group(2)), int(m.group(3)), size)


def detect_pattern(image, pattern: Pattern):
    """Pixels (N, 2) of the pattern's features in a grey or colour image (numpy array), or None if not found.

    Chessboards: ``cv2.findChessboardCorners`` refined by ``cv2.cornerSubPix`` (11 x 11 window);
    circle grids: ``cv2.findCirclesGrid`` (symmetric or asymmetric).
    """
    import cv2

    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    dims = (pattern.cols, pattern.rows)
    if pattern.kind == "chessboard":
        ok, corners = cv2.findChessboardCorners(gray, dims, cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if not ok:
            return None
        crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
        corners = cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1), crit)
    else:
        flag = cv2.CALIB_CB_SYMMETRIC_GRID if pattern.kind == "circles" else cv2.CALIB_CB_ASYMMETRIC_GRID
        ok, corners = cv2.findCirclesGrid(gray, dims, flags=flag)
        if not ok:
            return None
    return np.asarray(corners, float).reshape(-1, 2)


def points_from_images(glob: str, pattern: Pattern) -> tuple[dict, tuple, list]:
    """Detect ``pattern`` in every image matching ``glob`` (sorted). Returns (view name -> ViewPoints,
    image size (width, height), names of the images where the pattern was not found).

    Raises InputError when no file matches, an image cannot be read, images differ in size, or the
    pattern is found in none of them.
    """
    import cv2

    files = sorted(globmod.glob(glob))
    if not files:
        raise InputError(glob, "--images", "no file matches this pattern")
    obj = pattern.object_points()
    views, missed, size = {}, [], None
    for f in files:
        img = cv2.imread(f, cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise InputError(f, None, "not a readable image")
        s = (img.shape[1], img.shape[0])
        if size is None:
            size = s
        elif s != size:
            raise InputError(f, None, f"image size {s[0]}x{s[1]} differs from the first image's {size[0]}x{size[1]}")
        q = detect_pattern(img, pattern)
        name = Path(f).name
        if q is None:
            missed.append(name)
            continue
        views[name] = ViewPoints(name, obj.copy(), q, [])
    if not views:
        raise InputError(glob, "--images", f"the {pattern.kind} {pattern.cols}x{pattern.rows} was found in none "
                         f"of the {len(files)} images")
    return views, size, missed
