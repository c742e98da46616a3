"""Object parts (seed 000 §4.1): what one image's reconstruction says about one object, in world mm.

An :class:`ObjectPart` is a collection of edges and vertices of one object type, each labelled with
the number of the model element it is (under one of the model's associations: the one Structural
Matching chose). An edge is given by two points ``p1``, ``p2`` on it that mark its *minimal extent*
(the edge reaches at least from p1 to p2; its real extent is known only when both end vertices are
known); a vertex by its position. Numbers are 1-based as in the model files.

- :meth:`ObjectPart.from_gr` builds a part from a :class:`lp.vss.engine.GRResult`: every vertex GR
  determined, and every edge whose line GR completed and that has two points at least
  ``min_extent`` apart (vertices inserted into it, a priori points): its extent is the span of its
  points along the line.
- :func:`read_parts` / :func:`write_parts` read and write a parts JSON file::

      {"parts": [{"name": "OP1", "model": "rectangle", "image": null, "camera": null,
                  "edges": [{"edge": 1, "name": "e5", "p1": [0, 0, 0], "p2": [3000, 0, 0]}],
                  "vertices": [{"vertex": 1, "name": "v5", "p": [0, 0, 0]}]}]}

  ``name``, ``image``, ``camera`` and the elements' ``name`` are optional. Bad input raises
  :class:`lp.errors.InputError` ``FILE: key: problem`` (e.g. ``parts[0].edges[1].p2``).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from lp.errors import InputError

__all__ = ["PartEdge", "PartVertex", "ObjectPart", "parts_from_dict", "parts_to_dict", "read_parts",
           "write_parts", "MIN_EXTENT"]

#: the shortest minimal extent of an edge (mm): two points closer do not define an edge's direction
MIN_EXTENT = 1e-6


@dataclass(frozen=True, eq=False)
class PartEdge:
    """An edge of an object part: the model ``edge`` number it is labelled with, the two points
    ``p1``, ``p2`` (ndarray (3,), world mm) of its minimal extent, an optional ``name``."""

    edge: int
    p1: np.ndarray
    p2: np.ndarray
    name: str | None = None

    @property
    def direction(self) -> np.ndarray:
        """The unit vector from p1 to p2."""
        u = self.p2 - self.p1
        return u / np.linalg.norm(u)


@dataclass(frozen=True, eq=False)
class PartVertex:
    """A vertex of an object part: the model ``vertex`` number, its position ``p`` (ndarray (3,),
    world mm), an optional ``name``."""

    vertex: int
    p: np.ndarray
    name: str | None = None


@dataclass(frozen=True, eq=False)
class ObjectPart:
    """One object part (module docstring): the ``model`` type name, its ``edges`` (:class:`PartEdge`)
    and ``vertices`` (:class:`PartVertex`), each model element at most once, and optional ``name``,
    ``image`` and ``camera`` (where it was seen)."""

    model: str
    edges: tuple = ()
    vertices: tuple = ()
    name: str | None = None
    image: str | None = None
    camera: str | None = None
    _by_edge: dict = field(init=False, repr=False, compare=False)
    _by_vertex: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        be, bv = {}, {}
        for e in self.edges:
            if e.edge in be:
                raise ValueError(f"object part {self.name!r}: edge {e.edge} given twice")
            be[e.edge] = e
        for v in self.vertices:
            if v.vertex in bv:
                raise ValueError(f"object part {self.name!r}: vertex {v.vertex} given twice")
            bv[v.vertex] = v
        object.__setattr__(self, "_by_edge", be)
        object.__setattr__(self, "_by_vertex", bv)

    def edge(self, e: int) -> PartEdge | None:
        """The part's edge labelled with model edge ``e``, or None."""
        return self._by_edge.get(e)

    def vertex(self, v: int) -> PartVertex | None:
        """The part's vertex labelled with model vertex ``v``, or None."""
        return self._by_vertex.get(v)

    @property
    def centre(self) -> np.ndarray:
        """The mean of the part's vertices (of its edges' extent points when it has no vertex) — the
        part's position for clustering (§5.2)."""
        if self.vertices:
            return np.mean([v.p for v in self.vertices], axis=0)
        return np.mean([p for e in self.edges for p in (e.p1, e.p2)], axis=0)

    @classmethod
    def from_gr(cls, result, model_name: str, *, name=None, image=None, camera=None,
                min_extent: float = 1.0) -> "ObjectPart":
        """The part GR determined (module docstring) from ``result`` (a
        :class:`lp.vss.engine.GRResult` of the model named ``model_name``): every vertex, and every
        complete edge with two of its points at least ``min_extent`` mm apart along its line, with
        the span of those points as its minimal extent. Raises :class:`lp.errors.InputError` when
        GR stopped on a contradiction."""
        if result.contradiction is not None:
            raise InputError(None, "GR result", f"stopped on a contradiction: {result.contradiction}")
        base = result.base
        edges = []
        for e in sorted(result.edges):
            line = base.line[e]
            if line is None:
                continue
            d = np.array(line.d)
            pts = [np.array(f.p) for f in base.points[e]]      # observed points only, not line.p (R3's is arbitrary)
            if len(pts) < 2:
                continue
            t = np.array([float((p - line.p) @ d) for p in pts])
            lo, hi = int(np.argmin(t)), int(np.argmax(t))
            if t[hi] - t[lo] < min_extent:
                continue
            p0 = np.array(line.p)
            edges.append(PartEdge(e, p0 + t[lo] * d, p0 + t[hi] * d))
        vertices = tuple(PartVertex(v, np.array(p, float)) for v, p in sorted(result.vertices.items()))
        return cls(model_name, tuple(edges), vertices, name=name, image=image, camera=camera)


# --- JSON -----------------------------------------------------------------------------------------

_PART_KEYS = {"name", "model", "image", "camera", "edges", "vertices"}


def _point(path, key, v):
    if not isinstance(v, list) or len(v) != 3 or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        raise InputError(path, key, "must be a list of three numbers")
    if not all(math.isfinite(float(x)) for x in v):
        raise InputError(path, key, "must be three finite numbers")
    return np.array(v, float)


def _opt_str(path, key, v):
    if v is not None and not isinstance(v, str):
        raise InputError(path, key, "must be a string or null")
    return v


def _number(path, key, v, what):
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise InputError(path, key, f"must be a {what} number (an integer >= 1)")
    return v


def _keys(path, key, obj, allowed, required):
    if not isinstance(obj, dict):
        raise InputError(path, key, "must be an object")
    extra = sorted(set(obj) - allowed)
    if extra:
        raise InputError(path, key, f"unknown key {extra[0]!r} (allowed: {', '.join(sorted(allowed))})")
    for r in required:
        if r not in obj:
            raise InputError(path, key, f"missing key {r!r}")


def parts_from_dict(data, path=None) -> list:
    """The :class:`ObjectPart` list of a parsed parts document (module docstring); ``path`` names
    the file in errors. Raises :class:`lp.errors.InputError`."""
    _keys(path, "(top level)", data, {"parts"}, ("parts",))
    if not isinstance(data["parts"], list):
        raise InputError(path, "parts", "must be a list")
    out = []
    for i, pd in enumerate(data["parts"]):
        k = f"parts[{i}]"
        _keys(path, k, pd, _PART_KEYS, ("model",))
        model = pd["model"]
        if not isinstance(model, str) or not model.strip():
            raise InputError(path, f"{k}.model", "must be a non-empty string")
        edges, vertices, seen_e, seen_v = [], [], set(), set()
        for j, ed in enumerate(_list(path, f"{k}.edges", pd.get("edges", []))):
            kj = f"{k}.edges[{j}]"
            _keys(path, kj, ed, {"edge", "name", "p1", "p2"}, ("edge", "p1", "p2"))
            e = _number(path, f"{kj}.edge", ed["edge"], "edge")
            if e in seen_e:
                raise InputError(path, f"{kj}.edge", f"edge {e} is given twice in this part")
            seen_e.add(e)
            p1, p2 = _point(path, f"{kj}.p1", ed["p1"]), _point(path, f"{kj}.p2", ed["p2"])
            if np.linalg.norm(p2 - p1) <= MIN_EXTENT:
                raise InputError(path, kj, "p1 and p2 coincide (an edge needs two distinct points)")
            edges.append(PartEdge(e, p1, p2, _opt_str(path, f"{kj}.name", ed.get("name"))))
        for j, vd in enumerate(_list(path, f"{k}.vertices", pd.get("vertices", []))):
            kj = f"{k}.vertices[{j}]"
            _keys(path, kj, vd, {"vertex", "name", "p"}, ("vertex", "p"))
            v = _number(path, f"{kj}.vertex", vd["vertex"], "vertex")
            if v in seen_v:
                raise InputError(path, f"{kj}.vertex", f"vertex {v} is given twice in this part")
            seen_v.add(v)
            vertices.append(PartVertex(v, _point(path, f"{kj}.p", vd["p"]), _opt_str(path, f"{kj}.name", vd.get("name"))))
        if not edges and not vertices:
            raise InputError(path, k, "has no edges and no vertices")
        out.append(ObjectPart(model, tuple(edges), tuple(vertices), name=_opt_str(path, f"{k}.name", pd.get("name")),
                              image=_opt_str(path, f"{k}.image", pd.get("image")),
                              camera=_opt_str(path, f"{k}.camera", pd.get("camera"))))
    return out


def _list(path, key, v):
    if not isinstance(v, list):
        raise InputError(path, key, "must be a list")
    return v


def parts_to_dict(parts) -> dict:
    """The parts document (module docstring) of a sequence of :class:`ObjectPart`."""
    def vec(a):
        return [float(x) for x in a]
    return {"parts": [
        {"name": p.name, "model": p.model, "image": p.image, "camera": p.camera,
         "edges": [{"edge": e.edge, "name": e.name, "p1": vec(e.p1), "p2": vec(e.p2)} for e in p.edges],
         "vertices": [{"vertex": v.vertex, "name": v.name, "p": vec(v.p)} for v in p.vertices]}
        for p in parts]}


def read_parts(path) -> list:
    """The object parts of a parts JSON file (module docstring). Raises
    :class:`lp.errors.InputError` naming the file, the key and the problem."""
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise InputError(path, None, f"cannot be read ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise InputError(path, None, "is not UTF-8 text") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(path, f"line {exc.lineno}", f"not JSON ({exc.msg})") from None
    return parts_from_dict(data, path)


def write_parts(path, parts) -> None:
    """Write ``parts`` (:class:`ObjectPart`) as a parts JSON file."""
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(parts_to_dict(parts), fh, indent=1)
        fh.write("\n")
