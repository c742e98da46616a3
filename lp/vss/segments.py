"""The segments file of ``lp vss reconstruct``: the image line segments of one camera, each labelled
with the model edge it shows (as Structural Matching delivers them), in CSV.

Format (docs/vss.md)::

    # comment lines and blank lines are skipped
    edge,u1,v1,u2,v2[,sigma]
    5,101.2,340.7,388.0,301.5

- a header row is required; columns in any order; ``sigma`` (px, the endpoints' isotropic σ per
  coordinate, > 0) is optional, per row;
- ``edge``: the model's 1-based edge number, an integer ≥ 1 (whether the model has that edge is
  checked by whoever holds the model, :func:`check_edges`);
- ``u1, v1, u2, v2``: the endpoints in pixels (docs/conventions.md: u right, v down, origin at the
  centre of the top-left pixel), the image as recorded (with its distortion);
- **several rows per edge are allowed**: an edge broken by an occluder shows as several segments;
  :func:`lp.vss.planes.planes_from_segments` makes one plane of them (one camera).

Errors are :class:`lp.errors.InputError` in one line, ``FILE: line N, column 'c': problem`` (the
messages of :func:`lp.scene.reading.read_csv_table`, which reads the table).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lp.errors import InputError
from lp.scene.reading import read_csv_table
from lp.vss.planes import MIN_SEGMENT_PX

__all__ = ["Segment", "COLUMNS", "read_segments", "write_segments", "check_edges"]

#: the required columns, in the order :func:`write_segments` writes them (then ``sigma`` if any row has one)
COLUMNS = ("edge", "u1", "v1", "u2", "v2")


@dataclass(frozen=True, eq=False)
class Segment:
    """One image segment of a model edge: ``edge`` (1-based), endpoints ``q1``, ``q2`` (px, (2,)),
    ``sigma`` (px, or None for the caller's default) and ``where`` (``FILE: line N`` it was read
    from, or None)."""

    edge: int
    q1: np.ndarray
    q2: np.ndarray
    sigma: float | None = None
    where: str | None = None

    @property
    def length_px(self) -> float:
        """The segment's length (px)."""
        return float(np.linalg.norm(np.asarray(self.q2, float) - np.asarray(self.q1, float)))


def read_segments(path) -> list:
    """The segments of a CSV file (module docstring), in file order.

    Raises InputError naming the file and line for: a missing, unreadable, empty or non-regular file;
    a missing header or column, an unknown column; a non-numeric or non-finite value; an edge that is
    not an integer ≥ 1; a sigma that is not > 0; a segment of zero length (endpoints within
    :data:`lp.vss.planes.MIN_SEGMENT_PX`); no data rows."""
    path = Path(path)
    data, lines = read_csv_table(path, COLUMNS, optional=("sigma",))
    out = []
    for i, lineno in enumerate(lines):
        e = data["edge"][i]
        if e != int(e) or e < 1:
            raise InputError(path, f"line {lineno}, column 'edge'", f"{e:g} is not an edge number (an integer >= 1)")
        q1 = np.array([data["u1"][i], data["v1"][i]])
        q2 = np.array([data["u2"][i], data["v2"][i]])
        if float(np.linalg.norm(q2 - q1)) < MIN_SEGMENT_PX:
            raise InputError(path, f"line {lineno}", "the segment has zero length (its endpoints coincide)")
        sigma = None
        if "sigma" in data:
            sigma = data["sigma"][i]
            if not sigma > 0:
                raise InputError(path, f"line {lineno}, column 'sigma'", f"{sigma:g} is not a positive σ (px)")
        out.append(Segment(int(e), q1, q2, sigma, f"{path}: line {lineno}"))
    return out


def check_edges(segments, n_edges: int) -> None:
    """Raise InputError, naming the segment's ``where`` (file and line), if a segment's edge number
    exceeds the model's ``n_edges``."""
    for s in segments:
        if s.edge > n_edges:
            raise InputError(getattr(s, "where", None), None,
                             f"edge {s.edge} is not an edge of the model (it has {n_edges} edges)")


def write_segments(path, segments) -> None:
    """Write segments (anything with ``.edge``, ``.q1``, ``.q2`` and optionally ``.sigma``) as the CSV
    :func:`read_segments` reads back (numbers with 17 significant digits: exact round trip). A
    ``sigma`` column is written when any segment has a σ; then every segment needs one."""
    segments = list(segments)
    sig = [getattr(s, "sigma", None) for s in segments]
    with_sigma = any(x is not None for x in sig)
    if with_sigma and any(x is None for x in sig):
        raise ValueError("either every segment has a sigma or none has")
    rows = [",".join(COLUMNS + (("sigma",) if with_sigma else ()))]
    for s, x in zip(segments, sig):
        vals = [f"{float(v):.17g}" for v in (*np.asarray(s.q1, float), *np.asarray(s.q2, float))]
        rows.append(",".join([str(int(s.edge)), *vals] + ([f"{float(x):.17g}"] if with_sigma else [])))
    Path(path).write_text("\n".join(rows) + "\n", encoding="utf-8")
