"""The facts of Geometrical Reconstruction (seed 000 §2.3-2.7, Appendix D) and the store that holds them.

A :class:`Fact` is one piece of geometric knowledge about one element of an object model:

=============  ===========  =========================================================================
kind           element      data
=============  ===========  =========================================================================
``direction``  edge         ``d``: unit direction of the edge's line (sign-free: d and −d are the same)
``point``      edge         ``p``: a point on the edge's line (a vertex inserted into it, an a priori point)
``plane``      edge         ``d``: unit normal, ``p``: a point of a plane that contains the edge (an
                            interpretation plane from an image, an a priori plane, a face plane)
``line``       edge         ``d`` and ``p``: the edge's complete line ``p + λ d``
``vertex``     vertex       ``p``: the vertex
``face``       face         ``d``: unit normal, ``p``: a point of the face's plane
=============  ===========  =========================================================================

An edge may have several points and several planes, but one direction and one line; a vertex and a
face have one fact each. Vectors are tuples of three Python floats (world frame, mm): GR works on
3-vectors, where tuple arithmetic is several times faster than numpy's per-call overhead.

Every fact has an ``id`` (0-based, in the order the facts were added) and a :class:`Source`: the
model (a set-parameter), an image (an interpretation plane) or a rule applied to earlier facts.

:class:`FactBase` is Algorithm 1's ``all_data``: every fact, indexed by element. :func:`eop_tables`
turns it into Appendix D's EOP parameter values and status flags (0 invalid, 1 valid, 2 special).
Numbering of edges, vertices and faces is 1-based as in the model files.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = [
    "DIRECTION", "POINT", "PLANE", "LINE", "VERTEX", "FACE", "FACT_KINDS", "EDGE_KINDS",
    "INVALID", "VALID", "SPECIAL", "EOP_PARAMETERS_OF_KIND", "Source", "Fact", "FactBase", "EOPTables", "eop_tables",
]

DIRECTION, POINT, PLANE, LINE, VERTEX, FACE = "direction", "point", "plane", "line", "vertex", "face"
#: every fact kind, in the order of the table in the module docstring
FACT_KINDS = (DIRECTION, POINT, PLANE, LINE, VERTEX, FACE)
#: the kinds whose element is an edge
EDGE_KINDS = (DIRECTION, POINT, PLANE, LINE)

#: Appendix D's parameter status flags
INVALID, VALID, SPECIAL = 0, 1, 2

#: fact kind -> (EOP type, the 1-based Appendix D parameters it makes valid): a point gives an edge
#: its point 1 (its second point gives point 2, 11-13), a plane gives 11-19 (11-13 with flag 2).
EOP_PARAMETERS_OF_KIND = {
    DIRECTION: (2, (4, 5, 6)), POINT: (2, (1, 2, 3)), PLANE: (2, tuple(range(11, 20))),
    LINE: (2, (1, 2, 3, 4, 5, 6)), VERTEX: (1, (1, 2, 3)), FACE: (3, tuple(range(1, 10))),
}


class Source(NamedTuple):
    """Where a fact comes from.

    ``kind`` is ``"model"`` (``ref``: the 1-based index of the set-parameter in the model, ``line``
    its line in the model file when known), ``"image"`` (``ref``: the 0-based index of the
    interpretation plane in the input sequence), ``"part"`` (``ref``: the 0-based index of the
    world fact given to :func:`lp.vss.engine.reconstruct`) or ``"rule"`` (``rule``: the rule's name, see
    :mod:`lp.vss.rules`; ``inputs``: the ids of the facts it was applied to).
    """

    kind: str
    ref: int | None = None
    rule: str | None = None
    inputs: tuple = ()
    line: int | None = None

    def describe(self) -> str:
        """One short phrase: ``model set-parameter 2``, ``image plane 0``, ``rule R2 on facts 5, 7``."""
        if self.kind == "model":
            at = f" (line {self.line})" if self.line is not None else ""
            return f"model set-parameter {self.ref}{at}"
        if self.kind == "image":
            return f"image plane {self.ref}"
        if self.kind == "part":
            return f"world fact {self.ref}"
        return f"rule {self.rule} on facts {', '.join(str(i) for i in self.inputs)}"


class Fact(NamedTuple):
    """One fact (module docstring): ``id``, ``kind``, 1-based ``element``, ``p`` (a point or None),
    ``d`` (a unit direction or normal, or None) and ``source`` (:class:`Source`)."""

    id: int
    kind: str
    element: int
    p: tuple | None
    d: tuple | None
    source: Source

    def describe(self) -> str:
        """``fact 7 (line of edge 2, from rule R7 on facts 3, 6)``."""
        what = "edge" if self.kind in EDGE_KINDS else self.kind
        return f"fact {self.id} ({self.kind} of {what} {self.element}, from {self.source.describe()})"


class FactBase:
    """All facts known so far (Algorithm 1's ``all_data``), indexed per element.

    ``facts`` lists every fact by id. Per edge e (1-based): ``direction[e]`` the fact that gives its
    direction (a ``direction`` or a ``line`` fact, the first one known), ``line[e]`` its complete
    line, ``points[e]`` and ``planes[e]`` lists of facts; ``vertex[v]`` and ``face[f]`` one fact
    or None. Index 0 of each list is unused. :meth:`add` is the only way to add a fact.
    """

    __slots__ = ("facts", "direction", "line", "points", "planes", "vertex", "face")

    def __init__(self, n_edges: int, n_vertices: int, n_faces: int):
        self.facts: list[Fact] = []
        self.direction: list[Fact | None] = [None] * (n_edges + 1)
        self.line: list[Fact | None] = [None] * (n_edges + 1)
        self.points: list[list[Fact]] = [[] for _ in range(n_edges + 1)]
        self.planes: list[list[Fact]] = [[] for _ in range(n_edges + 1)]
        self.vertex: list[Fact | None] = [None] * (n_vertices + 1)
        self.face: list[Fact | None] = [None] * (n_faces + 1)

    def add(self, kind: str, element: int, p, d, source: Source) -> Fact:
        """Append a new fact (no checks: the engine merges and checks first) and index it."""
        fact = Fact(len(self.facts), kind, element, p, d, source)
        self.facts.append(fact)
        if kind == DIRECTION:
            if self.direction[element] is None:
                self.direction[element] = fact
        elif kind == LINE:
            self.line[element] = fact
            if self.direction[element] is None:
                self.direction[element] = fact
        elif kind == POINT:
            self.points[element].append(fact)
        elif kind == PLANE:
            self.planes[element].append(fact)
        elif kind == VERTEX:
            self.vertex[element] = fact
        elif kind == FACE:
            self.face[element] = fact
        else:
            raise ValueError(f"unknown fact kind {kind!r}")
        return fact


@dataclass(frozen=True)
class EOPTables:
    """Appendix D's EOP parameters of every element after GR, with their status flags.

    ``edge_values`` (n_edges, 19), ``face_values`` (n_faces, 9) and ``vertex_values`` (n_vertices, 3)
    are floats (0 where the flag is 0); ``edge_flags`` etc. the matching int8 flags. Row k is element
    k + 1, column j is parameter j + 1 (the model files' 1-based numbering: edge 1-3 point 1 on the
    edge, 4-6 direction, 7-10 the 2D segment's end points, 11-13 point 2 on the edge or a point of a
    plane, 14-16 and 17-19 two vectors spanning that plane; face 1-3 a point, 4-6 and 7-9 two
    vectors; vertex 1-3 x, y, z).

    Flags: 1 valid; 2 ("special") on parameters 11-13 of an edge when they hold a point of a plane
    containing the edge rather than a second point on the edge (the seed gives the flag no meaning;
    this is lp's reading, docs/vss.md). Parameters 7-10 are 1 when an image gave the edge an
    interpretation plane (their values, pixels, are not kept by GR and stay 0).
    """

    edge_values: np.ndarray
    edge_flags: np.ndarray
    face_values: np.ndarray
    face_flags: np.ndarray
    vertex_values: np.ndarray
    vertex_flags: np.ndarray


def _in_plane_vectors(n):
    """Two unit vectors spanning the plane with unit normal n."""
    ax = min(range(3), key=lambda i: abs(n[i]))
    e = [0.0, 0.0, 0.0]
    e[ax] = 1.0
    u = (n[1] * e[2] - n[2] * e[1], n[2] * e[0] - n[0] * e[2], n[0] * e[1] - n[1] * e[0])
    s = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    u = (u[0] / s, u[1] / s, u[2] / s)
    return u, (n[1] * u[2] - n[2] * u[1], n[2] * u[0] - n[0] * u[2], n[0] * u[1] - n[1] * u[0])


def eop_tables(base: FactBase) -> EOPTables:
    """Appendix D's parameter values and status flags (:class:`EOPTables`) of every element of
    ``base``. Point 1 of an edge is its first point (or its line's point), point 2 its second point;
    when it has one point only and a plane, parameters 11-19 describe the first of its planes
    (flag 2 on 11-13)."""
    n_e, n_v, n_f = len(base.line) - 1, len(base.vertex) - 1, len(base.face) - 1
    ev, ef = np.zeros((n_e, 19)), np.zeros((n_e, 19), dtype=np.int8)
    for e in range(1, n_e + 1):
        r = e - 1
        pts = [f.p for f in base.points[e]]
        if not pts and base.line[e] is not None:
            pts = [base.line[e].p]
        if pts:
            ev[r, 0:3], ef[r, 0:3] = pts[0], VALID
        if base.direction[e] is not None:
            ev[r, 3:6], ef[r, 3:6] = base.direction[e].d, VALID
        if any(f.source.kind == "image" for f in base.planes[e]):
            ef[r, 6:10] = VALID
        if len(pts) > 1:
            ev[r, 10:13], ef[r, 10:13] = pts[1], VALID
        elif base.planes[e]:
            pl = base.planes[e][0]
            u, w = _in_plane_vectors(pl.d)
            ev[r, 10:13], ef[r, 10:13] = pl.p, SPECIAL
            ev[r, 13:16], ev[r, 16:19], ef[r, 13:19] = u, w, VALID
    fv, ff = np.zeros((n_f, 9)), np.zeros((n_f, 9), dtype=np.int8)
    for k in range(1, n_f + 1):
        fa = base.face[k]
        if fa is not None:
            u, w = _in_plane_vectors(fa.d)
            fv[k - 1] = (*fa.p, *u, *w)
            ff[k - 1] = VALID
    vv, vf = np.zeros((n_v, 3)), np.zeros((n_v, 3), dtype=np.int8)
    for k in range(1, n_v + 1):
        if base.vertex[k] is not None:
            vv[k - 1], vf[k - 1] = base.vertex[k].p, VALID
    return EOPTables(ev, ef, fv, ff, vv, vf)
