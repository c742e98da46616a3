"""The object model of the VSS knowledge base (seed 000 §2.1, §2.5, Table 1, Appendices A, D, E).

An :class:`ObjectModel` describes an object type with no code:

- **structure**: numbers of vertices, edges and faces; the edge-vertex relation (the two end
  vertices of each edge), the face-edge relation (the edges bounding each face) and the
  vertex-edge relation (the edges that meet at each vertex, including edges that pass through it);
- **relations** (:class:`Relation`): ``parallel(e1, e2)``, ``perpendicular(e1, e2)``,
  ``perpendicular(e1, e2, e3)`` (e3 perpendicular to both e1 and e2), ``collinear(e1, e2)`` and
  ``distance(v1, v2, min, max)`` in mm;
- **set-parameters** (:class:`SetParameter`): a priori values of the elementary-object-part (EOP)
  parameters of Appendix D, such as "edge 5 lies in the ground plane";
- **permutations**: the model's symmetries as edge and vertex permutations (``-1`` where an element
  has no image);
- lp's two additions, which make the model a variable-dimension polyhedron for the adjustment:
  **dimensions** (:class:`Dimension`, Appendix A's "dof" list: a name, the two vertices whose
  distance it is, a design value) and **vertex coordinates** in the object frame as linear
  expressions of the dimension names (:class:`VertexExpr`).

Numbering follows the model files: vertices, edges, faces and parameter numbers start at 1
(Appendix D: "in the model definition file it starts at one"). EOP types: 1 vertex, 2 edge (line),
3 face (surface).
"""
from __future__ import annotations

from dataclasses import dataclass, field

__all__ = [
    "EOP_VERTEX", "EOP_EDGE", "EOP_FACE", "EOP_TYPES", "EDGE_PARAMETERS", "FACE_PARAMETERS",
    "VERTEX_PARAMETERS", "RELATION_KINDS", "Relation", "SetParameter", "Dimension", "VertexExpr",
    "ObjectModel", "KnowledgeBase",
]

EOP_VERTEX, EOP_EDGE, EOP_FACE = 1, 2, 3
#: EOP type number -> name (Appendix D)
EOP_TYPES = {EOP_VERTEX: "vertex", EOP_EDGE: "edge", EOP_FACE: "face"}

#: Appendix D, Table 14: edge parameter number (1-based, as in model files) -> meaning
EDGE_PARAMETERS = {
    1: "point 1 on edge, x", 2: "point 1 on edge, y", 3: "point 1 on edge, z",
    4: "edge direction, x", 5: "edge direction, y", 6: "edge direction, z",
    7: "end point 1 of 2D segment, x", 8: "end point 1 of 2D segment, y",
    9: "end point 2 of 2D segment, x", 10: "end point 2 of 2D segment, y",
    11: "point 2 on edge or plane, x", 12: "point 2 on edge or plane, y", 13: "point 2 on edge or plane, z",
    14: "vector 1 in plane, x", 15: "vector 1 in plane, y", 16: "vector 1 in plane, z",
    17: "vector 2 in plane, x", 18: "vector 2 in plane, y", 19: "vector 2 in plane, z",
}
#: Appendix D, Table 15: face parameters (1-based)
FACE_PARAMETERS = {
    1: "point in plane, x", 2: "point in plane, y", 3: "point in plane, z",
    4: "vector 1 in plane, x", 5: "vector 1 in plane, y", 6: "vector 1 in plane, z",
    7: "vector 2 in plane, x", 8: "vector 2 in plane, y", 9: "vector 2 in plane, z",
}
#: Appendix D, Table 16: vertex parameters (1-based)
VERTEX_PARAMETERS = {1: "x", 2: "y", 3: "z"}

#: relation name -> admissible argument counts (element type of the arguments in the docstring)
RELATION_KINDS = {"parallel": (2,), "perpendicular": (2, 3), "collinear": (2,), "distance": (2,)}


@dataclass(frozen=True)
class Relation:
    """A geometrical relation of §2.5.

    ``kind`` is one of :data:`RELATION_KINDS`; ``args`` are 1-based edge numbers (parallel,
    perpendicular, collinear) or vertex numbers (distance). ``perpendicular(a, b, c)`` means edge c
    is perpendicular to both a and b (Table 1's ``perpendicular(5, 7, 6)``). ``low`` and ``high``
    (mm) bound a distance; they are None for the other kinds. ``line`` is the source line (None when
    built in code).
    """

    kind: str
    args: tuple
    low: float | None = None
    high: float | None = None
    line: int | None = None


@dataclass(frozen=True)
class SetParameter:
    """A ``set <eop_type> <eop_nr> : <par> <value> ; ...`` line (Appendix E).

    ``eop_type`` is 1, 2 or 3 (:data:`EOP_TYPES`), ``eop`` the 1-based element number and
    ``values`` the ``(parameter number, value)`` pairs, parameter numbers 1-based as in
    :data:`EDGE_PARAMETERS`, :data:`FACE_PARAMETERS` and :data:`VERTEX_PARAMETERS`.
    """

    eop_type: int
    eop: int
    values: tuple
    line: int | None = None


@dataclass(frozen=True)
class Dimension:
    """lp's dimension of a model (Appendix A's "dof k: va - vb"): ``name``, the 1-based vertices
    ``a`` and ``b`` whose distance it is, and the ``design`` value in mm.

    ``axis`` (lp extension, default None: the Euclidean distance) is ``"x"``, ``"y"`` or ``"z"`` for
    a dimension that is the difference of one coordinate of the two vertices in the object frame
    (the strut's dof v4 - v1 splits into its horizontal run and its height)."""

    name: str
    a: int
    b: int
    design: float
    axis: str | None = None


@dataclass(frozen=True)
class VertexExpr:
    """A vertex in the object frame: each of x, y, z is a linear expression of the dimension names,
    kept as ``((coefficient, name | None), ...)`` terms (None for the constant term)."""

    x: tuple
    y: tuple
    z: tuple


@dataclass(frozen=True)
class ObjectModel:
    """One object type of the knowledge base (module docstring). All numbers 1-based."""

    name: str
    type_nr: int | None
    n_vertices: int
    n_edges: int
    n_faces: int
    edge_vertices: tuple            # per edge: (va, vb)
    face_edges: tuple = ()          # per face: tuple of edges
    vertex_edges: tuple = ()        # per vertex: tuple of edges meeting at it
    relations: tuple = ()           # Relation, ...
    edge_perms: tuple = ()          # each a tuple of n_edges entries, -1 where none
    vertex_perms: tuple = ()        # each a tuple of n_vertices entries, -1 where none
    set_parameters: tuple = ()      # SetParameter, ...
    dimensions: tuple = ()          # Dimension, ... (lp)
    vertices: tuple = ()            # VertexExpr per vertex (lp)
    source: str | None = None       # file the model was read from
    line: int | None = None         # line of its MODEL header

    def relations_of(self, kind: str) -> tuple:
        """The relations of one kind, in file order."""
        return tuple(r for r in self.relations if r.kind == kind)


@dataclass(frozen=True)
class KnowledgeBase:
    """The models of one file, by name (file order kept)."""

    models: dict = field(default_factory=dict)
    source: str | None = None

    def __getitem__(self, name: str) -> ObjectModel:
        return self.models[name]

    def names(self) -> tuple:
        return tuple(self.models)
