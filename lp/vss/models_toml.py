"""The knowledge base in TOML, the form that is easier to write than ``model.opc``; reader, writer, and
:func:`load_knowledge_base`, which reads either form by the file's suffix (docs/vss.md, "The TOML
form").

One ``[[model]]`` table per object type::

    [[model]]
    name = "t-stiffener"
    type_nr = 1                       # Appendix A's type number (optional)
    nr_of_vertices = 8                # optional: else len(vertices) or the largest edge end
    edges = [[1, 4], [5, 6], [5, 8], [6, 7], [1, 2], [7, 8], [2, 3]]   # edge-vertex relation
    faces = [[1, 5, 7], [2, 3, 4, 6]]                                 # face-edge relation
    vertex_edges = [[1, 5], [5, 7], ...]                               # vertex-edge relation
    edge_perms = [[1, 2, 3, 4, 5, 6, 7], [7, 6, 4, 3, 5, 2, 1]]        # -1 where none
    vertex_perms = [[1, 2, 3, 4, 5, 6, 7, 8], [2, 1, 4, 3, 7, 8, 5, 6]]
    relations.parallel = [[5, 3], [3, 4], [2, 6], [1, 7]]
    relations.perpendicular = [[5, 7, 6]]
    relations.distance = [[1, 2, 3000, 15000], ...]                    # v1, v2, min, max (mm)
    dimensions = [{name = "length", between = [1, 2], design = 3000}, ...]   # axis = "z" optional
    vertices = [[0, 0, 0], ["length", 0, 0], ...]                      # numbers or linear expressions
    [[model.set]]                                                     # set-parameters
    edge = 5
    plane = {point = [0, 0, 0], vectors = [[0, 1, 0], [1, 0, 0]]}     # Appendix D 11-19
    [[model.set]]
    edge = 1
    direction = [0, 0, 1]                                             # 4-6

Named set-parameters (Appendix D's numbers): an edge's ``point_1`` (1-3), ``direction`` (4-6),
``segment = [[u1, v1], [u2, v2]]`` (7-10), ``point_2`` (11-13), ``plane = {point, vectors}``
(point 2 and vectors 1, 2: 11-19); a face's ``plane`` (1-9) or ``point`` (1-3); a vertex's
``point`` (1-3); any element's ``parameters = [[number, value], ...]`` for the raw numbers. The
values of one set are kept in the order of their parameter numbers. Errors name the file and the
key path (``model[0].edges[3]``), as the scene reader does.
"""
from __future__ import annotations

from pathlib import Path

from lp.errors import InputError
from lp.scene.reading import ParseContext, join_key, read_document
from lp.vss.knowledge import (EOP_EDGE, EOP_FACE, EOP_VERTEX, RELATION_KINDS, Dimension, KnowledgeBase, ObjectModel,
                              Relation, SetParameter, VertexExpr)
from lp.vss.opc import read_opc, format_opc
from lp.vss.structure import AXES, check_structure, format_linear, parse_linear

__all__ = ["MODEL_KEYS", "SET_KEYS", "read_models_toml", "models_from_dict", "format_toml", "write_toml",
           "load_knowledge_base", "write_knowledge_base"]

#: the keys of a [[model]] table
MODEL_KEYS = ("name", "type_nr", "nr_of_vertices", "nr_of_edges", "nr_of_faces", "edges", "faces", "vertex_edges",
              "relations", "edge_perms", "vertex_perms", "set", "dimensions", "vertices")
#: the keys of a [[model.set]] table per element type (besides the element key itself)
SET_KEYS = {
    EOP_EDGE: ("point_1", "direction", "segment", "point_2", "plane", "parameters"),
    EOP_FACE: ("plane", "point", "parameters"),
    EOP_VERTEX: ("point", "parameters"),
}
_ELEMENT = {"vertex": EOP_VERTEX, "edge": EOP_EDGE, "face": EOP_FACE}
_MAX = 100_000


def _ints(ctx, v, key, n=None, allow_minus_one=False):
    if not isinstance(v, list):
        raise ctx.error(key, f"must be an array of integers, not {type(v).__name__ if v is not None else 'null'}")
    if n is not None and len(v) != n:
        raise ctx.error(key, f"must hold {n} integers, it has {len(v)}")
    out = []
    for i, x in enumerate(v):
        k = join_key(key, i)
        x = ctx.integer(x, k, minimum=-1 if allow_minus_one else 1, maximum=_MAX)
        if allow_minus_one and x == 0:
            raise ctx.error(k, "must be an element number (from 1) or -1 (none)")
        out.append(x)
    return tuple(out)


def _lists(ctx, tab, key, name, **kw):
    v = tab.get(name)
    if v is None:
        return ()
    k = join_key(key, name)
    if not isinstance(v, list):
        raise ctx.error(k, "must be an array of arrays of integers")
    return tuple(_ints(ctx, x, join_key(k, i), **kw) for i, x in enumerate(v))


def _vec(ctx, v, key):
    return tuple(float(x) for x in ctx.vector(v, key))


def _set(ctx, tab, key):
    ctx.table(tab, key)
    kinds = [k for k in _ELEMENT if k in tab]
    if len(kinds) != 1:
        raise ctx.error(key, "must name exactly one element: edge = N, face = N or vertex = N")
    t = _ELEMENT[kinds[0]]
    nr = ctx.integer(tab[kinds[0]], join_key(key, kinds[0]), minimum=1, maximum=_MAX)
    ctx.keys(tab, key, (kinds[0],) + SET_KEYS[t], f"a {kinds[0]} set")
    vals = {}

    def put(first, xs, k):
        for j, x in enumerate(xs):
            p = first + j
            if p in vals:
                raise ctx.error(k, f"sets parameter {p} again")
            vals[p] = x

    for name in SET_KEYS[t]:
        if name not in tab:
            continue
        k = join_key(key, name)
        v = tab[name]
        if name == "parameters":
            if not isinstance(v, list):
                raise ctx.error(k, "must be an array of [number, value] pairs")
            for i, pair in enumerate(v):
                kk = join_key(k, i)
                if not isinstance(pair, list) or len(pair) != 2:
                    raise ctx.error(kk, "must be a [parameter number, value] pair")
                p = ctx.integer(pair[0], join_key(kk, 0), minimum=1, maximum=_MAX)
                put(p, (ctx.number(pair[1], join_key(kk, 1)),), kk)
        elif name == "plane":
            ctx.table(v, k)
            ctx.keys(v, k, ("point", "vectors"), "a plane")
            vecs = ctx.require(v, k, "vectors", "two vectors in the plane")
            kv = join_key(k, "vectors")
            if not isinstance(vecs, list) or len(vecs) != 2:
                raise ctx.error(kv, "must be an array of two 3-vectors")
            first = 11 if t == EOP_EDGE else 1
            if "point" in v:
                put(first, _vec(ctx, v["point"], join_key(k, "point")), k)
            put(first + 3, _vec(ctx, vecs[0], join_key(kv, 0)), k)
            put(first + 6, _vec(ctx, vecs[1], join_key(kv, 1)), k)
        elif name == "segment":
            if not isinstance(v, list) or len(v) != 2:
                raise ctx.error(k, "must be [[u1, v1], [u2, v2]]")
            put(7, tuple(float(x) for x in ctx.vector(v[0], join_key(k, 0), n=2)) +
                tuple(float(x) for x in ctx.vector(v[1], join_key(k, 1), n=2)), k)
        else:
            first = {"point_1": 1, "direction": 4, "point_2": 11, "point": 1}[name]
            put(first, _vec(ctx, v, k), k)
    return SetParameter(t, nr, tuple(sorted(vals.items())), line=None)


def _coord(ctx, v, key):
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise ctx.error(key, "must be a number or a linear expression of the dimensions (a string)")
    if isinstance(v, str):
        try:
            return parse_linear(v)
        except ValueError as exc:
            raise ctx.error(key, str(exc)) from None
    x = ctx.number(v, key)
    return ((x, None),) if x != 0.0 else ()


def _model(ctx, tab, key) -> ObjectModel:
    ctx.table(tab, key)
    ctx.keys(tab, key, MODEL_KEYS, "a model")
    name = ctx.string(ctx.require(tab, key, "name"), join_key(key, "name"))
    type_nr = ctx.integer(tab["type_nr"], join_key(key, "type_nr"), minimum=1, maximum=_MAX) if "type_nr" in tab else None
    edges = _lists(ctx, tab, key, "edges", n=2)
    faces = _lists(ctx, tab, key, "faces")
    vedges = _lists(ctx, tab, key, "vertex_edges")
    eperms = _lists(ctx, tab, key, "edge_perms", allow_minus_one=True)
    vperms = _lists(ctx, tab, key, "vertex_perms", allow_minus_one=True)
    rel_keys = {}
    relations = []
    if "relations" in tab:
        rk = join_key(key, "relations")
        rt = ctx.table(tab["relations"], rk)
        ctx.keys(rt, rk, tuple(RELATION_KINDS), "relations")
        for kind, rows in rt.items():
            kk = join_key(rk, kind)
            if not isinstance(rows, list):
                raise ctx.error(kk, "must be an array of argument arrays, e.g. [[5, 3]]")
            for i, row in enumerate(rows):
                k = join_key(kk, i)
                if kind == "distance":
                    if not isinstance(row, list) or len(row) != 4:
                        raise ctx.error(k, "must be [vertex, vertex, min, max]")
                    args = _ints(ctx, row[:2], k)
                    lo, hi = (ctx.number(x, join_key(k, 2 + j)) for j, x in enumerate(row[2:]))
                    relations.append(Relation(kind, args, lo, hi))
                else:
                    relations.append(Relation(kind, _ints(ctx, row, k)))
                rel_keys[len(relations) - 1] = k
    sets, set_keys = [], {}
    if "set" in tab:
        sk = join_key(key, "set")
        if not isinstance(tab["set"], list):
            raise ctx.error(sk, "must be an array of tables ([[model.set]])")
        for i, st in enumerate(tab["set"]):
            sets.append(_set(ctx, st, join_key(sk, i)))
            set_keys[i] = join_key(sk, i)
    dims = []
    if "dimensions" in tab:
        dk = join_key(key, "dimensions")
        if not isinstance(tab["dimensions"], list):
            raise ctx.error(dk, "must be an array of tables {name, between, design}")
        for i, d in enumerate(tab["dimensions"]):
            k = join_key(dk, i)
            ctx.table(d, k)
            ctx.keys(d, k, ("name", "between", "design", "axis"), "a dimension")
            a, b = _ints(ctx, ctx.require(d, k, "between", "the two vertices"), join_key(k, "between"), n=2)
            axis = None
            if "axis" in d:
                axis = ctx.string(d["axis"], join_key(k, "axis"))
                if axis not in AXES:
                    raise ctx.error(join_key(k, "axis"), f"unknown axis '{axis}'; the axes are x, y, z")
            dims.append(Dimension(ctx.string(ctx.require(d, k, "name"), join_key(k, "name")), a, b,
                                  ctx.number(ctx.require(d, k, "design", "mm"), join_key(k, "design")), axis))
    verts = []
    if "vertices" in tab:
        vk = join_key(key, "vertices")
        if not isinstance(tab["vertices"], list):
            raise ctx.error(vk, "must be an array of [x, y, z]")
        for i, v in enumerate(tab["vertices"]):
            k = join_key(vk, i)
            if not isinstance(v, list) or len(v) != 3:
                raise ctx.error(k, "must be [x, y, z] (numbers or linear expressions)")
            verts.append(VertexExpr(*(_coord(ctx, c, join_key(k, j)) for j, c in enumerate(v))))

    def count(name, default):
        if name in tab:
            return ctx.integer(tab[name], join_key(key, name), minimum=0, maximum=_MAX)
        return default

    nv = count("nr_of_vertices", len(verts) or max((x for e in edges for x in e), default=None))
    model = ObjectModel(
        name=name, type_nr=type_nr, n_vertices=nv, n_edges=count("nr_of_edges", len(edges)),
        n_faces=count("nr_of_faces", len(faces)), edge_vertices=edges, face_edges=faces, vertex_edges=vedges,
        relations=tuple(relations), edge_perms=eperms, vertex_perms=vperms, set_parameters=tuple(sets),
        dimensions=tuple(dims), vertices=tuple(verts), source=str(ctx.path) if ctx.path is not None else None, line=None,
    )

    def where(tag):
        kind = tag[0]
        if kind == "model":
            return key
        if kind == "count":
            return join_key(key, tag[1]) if tag[1] in tab else key
        if kind == "relation":
            return rel_keys.get(tag[1], join_key(key, "relations"))
        if kind == "set":
            return set_keys.get(tag[1], join_key(key, "set"))
        if kind == "perms":
            return join_key(key, "vertex_perms")
        if kind == "perm":
            return join_key(join_key(key, f"{tag[1]}_perms"), tag[2])
        field = {"edge": "edges", "face": "faces", "vertex_edges": "vertex_edges", "dimension": "dimensions",
                 "vertex": "vertices"}[kind]
        n = {"edge": len(edges), "face": len(faces), "vertex_edges": len(vedges), "dimension": len(dims),
             "vertex": len(verts)}[kind]
        i = tag[1] if kind == "dimension" else tag[1] - 1
        return join_key(join_key(key, field), i) if 0 <= i < n else join_key(key, field)

    check_structure(model, ctx.path, where)
    return model


def models_from_dict(data: dict, path=None) -> KnowledgeBase:
    """The :class:`lp.vss.knowledge.KnowledgeBase` of a parsed TOML document (module docstring);
    ``path`` names the file in errors."""
    ctx = ParseContext(Path(path) if path is not None else None)
    ctx.keys(data, "", ("model",), "a knowledge base")
    rows = ctx.require(data, "", "model", "one [[model]] table per object type")
    if not isinstance(rows, list) or not rows:
        raise ctx.error("model", "must be an array of tables ([[model]]), at least one")
    models = {}
    for i, tab in enumerate(rows):
        m = _model(ctx, tab, join_key("model", i))
        if m.name in models:
            raise ctx.error(join_key(join_key("model", i), "name"), f"model '{m.name}' is defined twice")
        models[m.name] = m
    return KnowledgeBase(models=models, source=str(path) if path is not None else None)


def read_models_toml(path) -> KnowledgeBase:
    """:func:`models_from_dict` of the TOML file ``path`` (read with the scene reader's checks)."""
    path = Path(path)
    if path.suffix.lower() != ".toml":
        raise InputError(path, None, "a TOML knowledge base must end in .toml")
    return models_from_dict(read_document(path), path)


def load_knowledge_base(path) -> KnowledgeBase:
    """The knowledge base of ``path``: ``.opc`` (:func:`lp.vss.opc.read_opc`) or ``.toml``
    (:func:`read_models_toml`); another suffix raises :class:`lp.errors.InputError`."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".opc":
        return read_opc(path)
    if suffix == ".toml":
        return read_models_toml(path)
    raise InputError(path, None, f"unknown knowledge-base extension '{path.suffix}'; expected .opc or .toml")


def _arr(xs) -> str:
    return "[" + ", ".join(str(x) for x in xs) + "]"


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else repr(float(x))


def _coord_text(terms) -> str:
    if not terms:
        return "0"
    if len(terms) == 1 and terms[0][1] is None:
        return _num(terms[0][0])
    return '"' + format_linear(terms) + '"'


#: the named forms format_toml writes, per element type: (key, first parameter, count)
_NAMED = {
    EOP_EDGE: (("plane", 11, 9), ("point_1", 1, 3), ("direction", 4, 3), ("segment", 7, 4), ("point_2", 11, 3)),
    EOP_FACE: (("plane", 1, 9), ("point", 1, 3)),
    EOP_VERTEX: (("point", 1, 3),),
}


def _named_set(sp) -> list:
    """The lines of one set's values: the named forms where a whole group is set, raw pairs for the rest."""
    vals = dict(sp.values)
    out = []
    for key, first, n in _NAMED[sp.eop_type]:
        ps = list(range(first, first + n))
        if not all(p in vals for p in ps):
            continue
        xs = [_num(vals.pop(p)) for p in ps]
        if key == "plane":
            out.append(f"plane = {{point = [{', '.join(xs[:3])}], vectors = [[{', '.join(xs[3:6])}], [{', '.join(xs[6:])}]]}}")
        elif key == "segment":
            out.append(f"segment = [[{xs[0]}, {xs[1]}], [{xs[2]}, {xs[3]}]]")
        else:
            out.append(f"{key} = [{', '.join(xs)}]")
    if vals:
        out.append("parameters = [" + ", ".join(f"[{p}, {_num(v)}]" for p, v in sorted(vals.items())) + "]")
    return out


def format_toml(kb: KnowledgeBase) -> str:
    """The TOML text of ``kb`` (:func:`models_from_dict` reads it back to equal models, up to
    ``source`` and line numbers; set-parameters are written as raw ``parameters`` pairs)."""
    out = []
    for m in kb.models.values():
        out.append("[[model]]")
        out.append(f'name = "{m.name}"')
        if m.type_nr is not None:
            out.append(f"type_nr = {m.type_nr}")
        out += [f"nr_of_vertices = {m.n_vertices}", f"nr_of_edges = {m.n_edges}", f"nr_of_faces = {m.n_faces}"]
        out.append("edges = [" + ", ".join(_arr(e) for e in m.edge_vertices) + "]")
        for name, rows in (("faces", m.face_edges), ("vertex_edges", m.vertex_edges), ("edge_perms", m.edge_perms),
                           ("vertex_perms", m.vertex_perms)):
            if rows:
                out.append(f"{name} = [" + ", ".join(_arr(r) for r in rows) + "]")
        kinds = []
        for r in m.relations:
            if r.kind not in kinds:
                kinds.append(r.kind)
        for kind in kinds:
            rows = [list(r.args) + ([_num(r.low), _num(r.high)] if kind == "distance" else [])
                    for r in m.relations if r.kind == kind]
            out.append(f"relations.{kind} = [" + ", ".join(_arr(r) for r in rows) + "]")
        if m.dimensions:
            out.append("dimensions = [")
            for d in m.dimensions:
                axis = f', axis = "{d.axis}"' if getattr(d, "axis", None) else ""
                out.append(f'  {{name = "{d.name}", between = [{d.a}, {d.b}], design = {_num(d.design)}{axis}}},')
            out.append("]")
        if m.vertices:
            out.append("vertices = [")
            for ve in m.vertices:
                out.append("  [" + ", ".join(_coord_text(t) for t in (ve.x, ve.y, ve.z)) + "],")
            out.append("]")
        for sp in m.set_parameters:
            out.append("[[model.set]]")
            element = {EOP_VERTEX: "vertex", EOP_EDGE: "edge", EOP_FACE: "face"}[sp.eop_type]
            out.append(f"{element} = {sp.eop}")
            out += _named_set(sp)
        out.append("")
    return "\n".join(out)


def write_toml(kb: KnowledgeBase, path) -> None:
    """Write :func:`format_toml` of ``kb`` to ``path``."""
    Path(path).write_text(format_toml(kb), encoding="utf-8")


def write_knowledge_base(kb: KnowledgeBase, path) -> None:
    """Write ``kb`` to ``path`` in the form its suffix names (``.opc`` or ``.toml``)."""
    path = Path(path)
    if path.suffix.lower() == ".opc":
        path.write_text(format_opc(kb), encoding="utf-8")
    elif path.suffix.lower() == ".toml":
        write_toml(kb, path)
    else:
        raise InputError(path, None, f"unknown knowledge-base extension '{path.suffix}'; expected .opc or .toml")
