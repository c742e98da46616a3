"""Object models and scenes for the GR tests, built directly from lp.vss.knowledge's dataclasses.

- :data:`T_STIFFENER_MODEL`: seed 000 Table 1 as printed (8 vertices, 7 edges, 2 faces; its
  relations, structure and set-parameters: edge 5 in the ground plane z = 0, edges 1 and 7
  vertical).
- :data:`CUBE_MODEL`: the cube of Appendix A (type 6), numbered as primitives/polyhedra.py CUBE, with
  lp's relations (three groups of four parallel edges, one mutually perpendicular triple) and one
  set-parameter: its bottom face (face 6, z = 0) in the ground plane (Appendix A's figure is lost in
  the OCR; a box standing on the ground is what the seed's experiments use).
- true geometry (Table 3 placements, which are the object frames of primitives/polyhedra.py) and
  Table 4's camera centres; :func:`planes_from_truth` builds interpretation planes through a
  camera centre and an edge's two true end points, so these tests do not depend on lp.vss.planes.
- :data:`PAPER_STEPS`: the ten steps of §2.6 for the partly visible t-stiffener, as facts.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lp.experiments.breuers import CUBE, T_STIFFENER
from lp.vss.knowledge import ObjectModel, Relation, SetParameter

R = Relation

T_STIFFENER_MODEL = ObjectModel(
    name="t-stiffener", type_nr=1, n_vertices=8, n_edges=7, n_faces=2,
    edge_vertices=((1, 4), (5, 6), (5, 8), (6, 7), (1, 2), (7, 8), (2, 3)),
    face_edges=((1, 5, 7), (2, 3, 4, 6)),
    vertex_edges=((1, 5), (5, 7), (7, 6), (1, 2), (2, 3), (2, 4), (4, 6), (3, 6)),
    relations=(R("parallel", (5, 3)), R("parallel", (3, 4)), R("parallel", (2, 6)), R("parallel", (1, 7)),
               R("perpendicular", (5, 7, 6)), R("distance", (1, 2), 3000.0, 15000.0),
               R("distance", (1, 4), 300.0, 2000.0), R("distance", (5, 6), 200.0, 800.0)),
    set_parameters=(
        SetParameter(2, 5, ((11, 0.0), (12, 0.0), (13, 0.0), (14, 0.0), (15, 1.0), (16, 0.0),
                            (17, 1.0), (18, 0.0), (19, 0.0))),
        SetParameter(2, 1, ((4, 0.0), (5, 0.0), (6, 1.0))),
        SetParameter(2, 7, ((4, 0.0), (5, 0.0), (6, 1.0))),
    ),
)


def _cube_model():
    edges = tuple((a + 1, b + 1) for a, b in CUBE.edges)
    faces = []
    for cyc in CUBE.faces:
        vs = [v + 1 for v in cyc]
        fe = []
        for i in range(len(vs)):
            pair = {vs[i], vs[(i + 1) % len(vs)]}
            fe.append(next(k for k, ev in enumerate(edges, 1) if set(ev) == pair))
        faces.append(tuple(fe))
    vertex_edges = tuple(tuple(e for e, ev in enumerate(edges, 1) if v in ev) for v in range(1, 9))
    # directions at the design: edges 1, 3, 5, 7 along z; 2, 4, 6, 8 along y; 9-12 along x
    rel = [R("parallel", (1, 3)), R("parallel", (3, 5)), R("parallel", (5, 7)),
           R("parallel", (2, 4)), R("parallel", (4, 6)), R("parallel", (6, 8)),
           R("parallel", (9, 10)), R("parallel", (10, 11)), R("parallel", (11, 12)),
           R("perpendicular", (12, 4, 3)),
           R("distance", (5, 8), 100.0, 2000.0), R("distance", (7, 8), 100.0, 2000.0),
           R("distance", (8, 1), 100.0, 2000.0)]
    bottom = faces.index(tuple(f for f in faces if all(e in (4, 8, 9, 12) for e in f))[0]) + 1
    sp = (SetParameter(3, bottom, ((1, 0.0), (2, 0.0), (3, 0.0), (4, 1.0), (5, 0.0), (6, 0.0),
                                   (7, 0.0), (8, 1.0), (9, 0.0))),)
    return ObjectModel(name="cube", type_nr=6, n_vertices=8, n_edges=12, n_faces=6, edge_vertices=edges,
                       face_edges=tuple(faces), vertex_edges=vertex_edges, relations=tuple(rel),
                       set_parameters=sp)


CUBE_MODEL = _cube_model()

#: true vertices (world = object frame: Table 3's placements), rows = vertices 1..n
T_STIFFENER_TRUE = np.array(T_STIFFENER.vertex_fn(T_STIFFENER.design), dtype=float)
CUBE_TRUE = np.array(CUBE.vertex_fn(CUBE.design), dtype=float)

#: Table 4 camera positions (mm)
C_T_STIFFENER = np.array([-2000.0, -2000.0, 4000.0])
C_CUBE = np.array([-2720.0, -1134.0, 2474.0])

#: the edges with interpretation planes: the t-stiffener of §2.6 with its far end (edges 6, 7)
#: hidden; the cube of Table 3 seen from Table 4's camera (edges 7, 8, 9 at the hidden vertex 8
#: behind it)
T_STIFFENER_VISIBLE = (1, 2, 3, 4, 5)
CUBE_VISIBLE = (1, 2, 3, 4, 5, 6, 10, 11, 12)


@dataclass(frozen=True)
class Plane:
    """An interpretation plane (the duck type lp.vss.engine reads)."""

    edge: int
    normal: np.ndarray
    point: np.ndarray


def planes_from_truth(model, true_vertices, centre, edges):
    """Interpretation planes of ``edges`` through ``centre`` and each edge's two true end points."""
    out = []
    for e in edges:
        a, b = (true_vertices[v - 1] for v in model.edge_vertices[e - 1])
        n = np.cross(a - centre, b - centre)
        out.append(Plane(e, n / np.linalg.norm(n), centre.copy()))
    return out


#: §2.6's ten steps as facts of the engine: (step, rule, derived (kind, element), premises as
#: (kind, element, source)); source "model", "image" or the step that derived the premise.
#: Steps 1 and 2 are the input facts; step 2 also derives edge 5's line (R3).
PAPER_STEPS = (
    (1, "model", [("direction", 1), ("direction", 7), ("plane", 5)], ()),
    (2, "image", [("plane", 1), ("plane", 2), ("plane", 3), ("plane", 4), ("plane", 5)], ()),
    (2, "R3", [("line", 5)], (("plane", 5, "model"), ("plane", 5, "image"))),
    (3, "R2", [("vertex", 1)], (("line", 5, 2), ("plane", 1, "image"))),
    (4, "insert", [("point", 1)], (("vertex", 1, 3),)),
    (4, "R7", [("line", 1)], (("point", 1, 4), ("direction", 1, "model"))),
    (5, "R2", [("vertex", 4)], (("line", 1, 4), ("plane", 2, "image"))),
    (6, "insert", [("point", 2)], (("vertex", 4, 5),)),
    (7, "R4", [("direction", 6)], (("line", 5, 2), ("direction", 7, "model"))),
    (8, "R6", [("direction", 3)], (("line", 5, 2),)),
    (8, "R6", [("direction", 4)], (("direction", 3, 8),)),
    (8, "R6", [("direction", 2)], (("direction", 6, 7),)),
    (8, "R7", [("line", 2)], (("point", 2, 6), ("direction", 2, 8))),
    (9, "R2", [("vertex", 5)], (("line", 2, 8), ("plane", 3, "image"))),
    (10, "R2", [("vertex", 6)], (("line", 2, 8), ("plane", 4, "image"))),
)


def paper_table2_rows(n_edges=7):
    """The Table 2 rows rebuilt from the ten steps (:data:`PAPER_STEPS`), in the form of
    lp.vss.engine.trace_rows: after each step, the direction (d), point (p) and plane (s)
    information per edge. A line counts as direction and point."""
    state = {e: set() for e in range(1, n_edges + 1)}
    rows = []
    by_step = {}
    for step, rule, derived, _ in PAPER_STEPS:
        by_step.setdefault(step, []).append((rule, derived))
    for step in sorted(by_step):
        notes = []
        for rule, derived in by_step[step]:
            for kind, el in derived:
                if kind in ("direction", "line"):
                    state[el].add("d")
                if kind in ("point", "line"):
                    state[el].add("p")
                if kind == "plane":
                    state[el].add("s")
                notes.append(f"{kind} {'v' if kind == 'vertex' else 'e'}{el} ({rule})")
        rows.append((str(step), {e: set(s) for e, s in state.items()}, ", ".join(notes)))
    return rows
