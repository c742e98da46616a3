"""What the two readers of the knowledge base share: lp's linear vertex expressions and the checks of
a model's structure that need no geometry (seed 000, Table 1, Appendices A, D, E; docs/vss.md).

- :func:`parse_linear` reads ``0.5*length + 10``, ``-flange_2`` or ``0`` into
  :class:`lp.vss.knowledge.VertexExpr` terms; :func:`format_linear` writes them back (round trip
  exact);
- :func:`check_structure` checks a model read from a file: counts, numbers in range, permutations
  that are permutations (first row the identity, edge and vertex permutations consistent), the
  vertex-edge relation against the edge-vertex relation, faces whose edges chain, set-parameter
  numbers in Appendix D's tables, distance bounds, dimensions and the vertex expressions. Every
  problem raises :class:`lp.errors.InputError` at the location a reader gives for the item.

Geometry (relations and set-parameters at the design vertices, symmetries) is checked by
:func:`lp.vss.polyhedron.check_model`.
"""
from __future__ import annotations

import math
import re

from lp.errors import InputError
from lp.vss.knowledge import (EDGE_PARAMETERS, EOP_EDGE, EOP_FACE, EOP_TYPES, EOP_VERTEX, FACE_PARAMETERS,
                              RELATION_KINDS, VERTEX_PARAMETERS, ObjectModel)

__all__ = ["MAX_ELEMENTS", "AXES", "NAME_RE", "PARAMETERS", "parse_linear", "format_linear", "evaluate_linear",
           "face_cycle", "check_structure"]

#: at most this many vertices, edges or faces per model (an object part has tens; the checks compare
#: all vertex pairs)
MAX_ELEMENTS = 1000
#: the axes a dimension may be measured along (lp extension of Appendix A's "dof: va - vb")
AXES = ("x", "y", "z")
#: a dimension name
NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
#: EOP type -> its parameter table (Appendix D, 1-based)
PARAMETERS = {EOP_VERTEX: VERTEX_PARAMETERS, EOP_EDGE: EDGE_PARAMETERS, EOP_FACE: FACE_PARAMETERS}

_TOKEN = re.compile(r"\s*(?:(?P<num>(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)|(?P<name>[A-Za-z_][A-Za-z0-9_]*)|(?P<op>[-+*]))")
#: design values and expressions agree to this fraction of the design (mm)
_REL_TOL = 1e-9


def parse_linear(text: str) -> tuple:
    """The terms ``((coefficient, name | None), ...)`` of a linear expression of dimension names.

    Grammar: an optional sign, then terms joined by ``+`` or ``-``; a term is a number, a name, or a
    product ``number * name`` / ``name * number`` (more numbers may multiply in). Terms of the same
    name (and the constants) are added, in the order they first appear; zero terms are dropped
    (``0`` gives ``()``). Raises ValueError (one sentence) on anything else: a product of two names,
    a missing operand, an unknown character. Never evaluates code.
    """
    s = text.strip()
    if not s:
        raise ValueError("empty expression")
    pos, toks = 0, []
    while pos < len(s):
        m = _TOKEN.match(s, pos)
        if not m or m.end() == pos:
            raise ValueError(f"unexpected character {s[pos]!r} at column {pos + 1} of '{s}'")
        toks.append((m.lastgroup, m.group(m.lastgroup)))
        pos = m.end()
        while pos < len(s) and s[pos].isspace():
            pos += 1
    i, sums, order = 0, {}, []

    def term():
        nonlocal i
        coef, name, expect = 1.0, None, True
        while True:
            if i >= len(toks) or toks[i][0] == "op":
                raise ValueError(f"an operand is missing in '{s}'")
            kind, val = toks[i]
            i += 1
            if kind == "num":
                coef *= float(val)
            else:
                if name is not None:
                    raise ValueError(f"'{name}*{val}' multiplies two dimensions (the expression must be linear)")
                name = val
            if i < len(toks) and toks[i] == ("op", "*"):
                i += 1
                continue
            return coef, name

    sign = 1.0
    if toks and toks[0][0] == "op" and toks[0][1] in "+-":
        sign = -1.0 if toks[0][1] == "-" else 1.0
        i = 1
    while True:
        c, n = term()
        if n not in sums:
            order.append(n)
            sums[n] = 0.0
        sums[n] += sign * c
        if i >= len(toks):
            break
        kind, val = toks[i]
        if kind != "op" or val == "*":
            raise ValueError(f"'+' or '-' expected before '{val}' in '{s}'")
        sign = -1.0 if val == "-" else 1.0
        i += 1
    out = []
    for n in order:
        c = sums[n]
        if not math.isfinite(c):
            raise ValueError(f"a coefficient is not finite in '{s}'")
        if c != 0.0:
            out.append((c, n))
    return tuple(out)


def _num(c: float) -> str:
    return str(int(c)) if c.is_integer() and abs(c) < 1e15 else repr(c)


def format_linear(terms) -> str:
    """The text of ``terms`` (:func:`parse_linear` reads it back to the same terms)."""
    parts = []
    for c, n in terms:
        sign = "-" if c < 0 else "+"
        a = abs(c)
        body = _num(a) if n is None else (n if a == 1.0 else f"{_num(a)}*{n}")
        parts.append((sign, body))
    if not parts:
        return "0"
    first = ("-" if parts[0][0] == "-" else "") + parts[0][1]
    return first + "".join(f" {sg} {b}" for sg, b in parts[1:])


def evaluate_linear(terms, dims: dict) -> float:
    """The value of ``terms`` for the dimension values ``dims`` (name -> mm)."""
    return float(sum(c * (1.0 if n is None else dims[n]) for c, n in terms))


def face_cycle(model: ObjectModel, f: int) -> tuple:
    """The vertices (1-based) of face ``f`` (1-based) as a cycle, from its edges.

    The edges must chain into one cycle, or one open path (a face whose last side is no model edge,
    as the t-stiffener's web, whose top is hidden in the flange: Table 1's face 1 = edges 1 5 7); the
    path then closes from its last vertex to its first. The cycle starts at its smallest vertex and
    goes on to the smaller of that vertex's two neighbours, so it does not depend on the order in
    which the edges are listed. Raises ValueError (one sentence) when the edges do not chain.
    """
    edges = [tuple(model.edge_vertices[e - 1]) for e in model.face_edges[f - 1]]
    adj: dict = {}
    for a, b in edges:
        adj.setdefault(a, []).append(b)
        adj.setdefault(b, []).append(a)
    if any(len(v) > 2 for v in adj.values()):
        v = next(k for k, n in adj.items() if len(n) > 2)
        raise ValueError(f"vertex {v} meets {len(adj[v])} of its edges (a face's edges must form one polygon)")
    ends = sorted(v for v, n in adj.items() if len(n) == 1)
    if len(ends) not in (0, 2):
        raise ValueError("its edges do not form one chain")
    start = ends[0] if ends else min(adj)
    path, prev = [start], None
    while True:
        nxt = [w for w in adj[path[-1]] if w != prev]
        if not nxt or nxt[0] == start:
            break
        prev = path[-1]
        path.append(nxt[0])
    if len(path) != len(adj):
        raise ValueError("its edges form more than one chain")
    if len(path) < 3:
        raise ValueError(f"its edges join only {len(path)} vertices")
    k = path.index(min(path))
    cyc = path[k:] + path[:k]
    if cyc[-1] < cyc[1]:
        cyc = [cyc[0]] + cyc[1:][::-1]
    return tuple(cyc)


def _perm_rows(rows, n, what, loc, path):
    for r, row in enumerate(rows):
        where = loc(("perm", what, r))
        if len(row) != n:
            raise InputError(path, where, f"{what} permutation {r + 1} has {len(row)} entries; {n} are needed")
        seen = set()
        for x in row:
            if x != -1 and not 1 <= x <= n:
                raise InputError(path, where, f"{what} permutation {r + 1}: {x} is no {what} (1..{n}, or -1 where none)")
            if x != -1 and x in seen:
                raise InputError(path, where, f"{what} permutation {r + 1} is not a permutation: {x} appears twice")
            seen.add(x)
        if r == 0 and tuple(row) != tuple(range(1, n + 1)):
            raise InputError(path, where, f"the first {what} permutation must be the identity 1..{n}")


def check_structure(model: ObjectModel, path, loc) -> None:
    """Raise :class:`lp.errors.InputError` at ``loc(tag)`` (the reader's key or ``line N`` of an item;
    tags below) for the first structural problem of ``model`` (module docstring).

    Tags: ``("model",)``, ``("count", name)``, ``("edge", e)``, ``("face", f)``, ``("vertex_edges", v)``,
    ``("relation", i)``, ``("perm", "edge"|"vertex", row)``, ``("perms",)``, ``("set", i)``,
    ``("dimension", i)``, ``("vertex", v)`` (0-based indices, 1-based element numbers).
    """
    m = model
    nv, ne, nf = m.n_vertices, m.n_edges, m.n_faces
    for name, n, lo in (("nr_of_vertices", nv, 2), ("nr_of_edges", ne, 1), ("nr_of_faces", nf, 0)):
        if n is None:
            raise InputError(path, loc(("model",)), f"model {m.name}: {name} is missing")
        if n < lo:
            raise InputError(path, loc(("count", name)), f"model {m.name}: {name} must be at least {lo}, not {n}")
        if n > MAX_ELEMENTS:
            raise InputError(path, loc(("count", name)), f"model {m.name}: {name} = {n} is more than {MAX_ELEMENTS}")
    if len(m.edge_vertices) != ne:
        raise InputError(path, loc(("edge", len(m.edge_vertices))),
                         f"model {m.name}: the edge-vertex relation has {len(m.edge_vertices)} edges; nr_of_edges = {ne}")
    seen = {}
    for e, (a, b) in enumerate(m.edge_vertices, 1):
        for x in (a, b):
            if not 1 <= x <= nv:
                raise InputError(path, loc(("edge", e)), f"model {m.name}: edge {e} ({a},{b}): {x} is no vertex (1..{nv})")
        if a == b:
            raise InputError(path, loc(("edge", e)), f"model {m.name}: edge {e} joins vertex {a} to itself")
        key = frozenset((a, b))
        if key in seen:
            raise InputError(path, loc(("edge", e)), f"model {m.name}: edge {e} ({a},{b}) repeats edge {seen[key]}")
        seen[key] = e
    if m.face_edges:
        if len(m.face_edges) != nf:
            raise InputError(path, loc(("face", len(m.face_edges))),
                             f"model {m.name}: the face-edge relation has {len(m.face_edges)} faces; nr_of_faces = {nf}")
        for f, es in enumerate(m.face_edges, 1):
            for e in es:
                if not 1 <= e <= ne:
                    raise InputError(path, loc(("face", f)), f"model {m.name}: face {f}: {e} is no edge (1..{ne})")
            if len(set(es)) != len(es):
                raise InputError(path, loc(("face", f)), f"model {m.name}: face {f} lists an edge twice")
            try:
                face_cycle(m, f)
            except ValueError as exc:
                raise InputError(path, loc(("face", f)), f"model {m.name}: face {f} (edges {' '.join(map(str, es))}): {exc}") from None
    if m.vertex_edges:
        if len(m.vertex_edges) != nv:
            raise InputError(path, loc(("vertex_edges", len(m.vertex_edges))),
                             f"model {m.name}: the vertex-edge relation has {len(m.vertex_edges)} vertices; nr_of_vertices = {nv}")
        for v, es in enumerate(m.vertex_edges, 1):
            for e in es:
                if not 1 <= e <= ne:
                    raise InputError(path, loc(("vertex_edges", v)), f"model {m.name}: vertex {v}: {e} is no edge (1..{ne})")
        for e, (a, b) in enumerate(m.edge_vertices, 1):
            for x in (a, b):
                if e not in m.vertex_edges[x - 1]:
                    raise InputError(path, loc(("vertex_edges", x)),
                                     f"model {m.name}: vertex {x} must list edge {e}, which ends at it (edge-vertex relation ({a},{b}))")
    for i, r in enumerate(m.relations):
        where = loc(("relation", i))
        if r.kind not in RELATION_KINDS:
            raise InputError(path, where, f"model {m.name}: unknown relation '{r.kind}'; known: {', '.join(RELATION_KINDS)}")
        if len(r.args) not in RELATION_KINDS[r.kind]:
            want = " or ".join(map(str, RELATION_KINDS[r.kind]))
            raise InputError(path, where, f"model {m.name}: {r.kind} takes {want} element numbers, not {len(r.args)}")
        what, n = ("vertex", nv) if r.kind == "distance" else ("edge", ne)
        for x in r.args:
            if not 1 <= x <= n:
                raise InputError(path, where, f"model {m.name}: {r.kind}: {x} is no {what} (1..{n})")
        if len(set(r.args)) != len(r.args):
            raise InputError(path, where, f"model {m.name}: {r.kind} names the same {what} twice")
        if r.kind == "distance":
            if r.low is None or r.high is None or not (math.isfinite(r.low) and math.isfinite(r.high)):
                raise InputError(path, where, f"model {m.name}: distance needs finite min and max (mm)")
            if r.low < 0 or r.low > r.high:
                raise InputError(path, where, f"model {m.name}: distance bounds must satisfy 0 <= min <= max, not min {r.low:g} max {r.high:g}")
    _perm_rows(m.edge_perms, ne, "edge", loc, path)
    _perm_rows(m.vertex_perms, nv, "vertex", loc, path)
    if m.edge_perms and m.vertex_perms:
        if len(m.edge_perms) != len(m.vertex_perms):
            raise InputError(path, loc(("perms",)), f"model {m.name}: {len(m.edge_perms)} edge permutations but "
                                                     f"{len(m.vertex_perms)} vertex permutations (row r of one goes with row r of the other)")
        for r, (pe, pv) in enumerate(zip(m.edge_perms, m.vertex_perms)):
            for e, (a, b) in enumerate(m.edge_vertices, 1):
                img = pe[e - 1]
                if img == -1 or pv[a - 1] == -1 or pv[b - 1] == -1:
                    continue
                if frozenset((pv[a - 1], pv[b - 1])) != frozenset(m.edge_vertices[img - 1]):
                    raise InputError(path, loc(("perm", "edge", r)),
                                     f"model {m.name}: edge permutation {r + 1} sends edge {e} ({a},{b}) to edge {img} "
                                     f"({m.edge_vertices[img - 1][0]},{m.edge_vertices[img - 1][1]}), but vertex permutation {r + 1} sends its ends to "
                                     f"({pv[a - 1]},{pv[b - 1]})")
    counts = {EOP_VERTEX: nv, EOP_EDGE: ne, EOP_FACE: nf}
    for i, sp in enumerate(m.set_parameters):
        where = loc(("set", i))
        if sp.eop_type not in EOP_TYPES:
            raise InputError(path, where, f"model {m.name}: EOP type {sp.eop_type} is none of 1 (vertex), 2 (edge), 3 (face)")
        what = EOP_TYPES[sp.eop_type]
        if not 1 <= sp.eop <= counts[sp.eop_type]:
            raise InputError(path, where, f"model {m.name}: set {sp.eop_type} {sp.eop}: {sp.eop} is no {what} (1..{counts[sp.eop_type]})")
        table = PARAMETERS[sp.eop_type]
        got = set()
        for p, val in sp.values:
            if p not in table:
                raise InputError(path, where, f"model {m.name}: set {sp.eop_type} {sp.eop}: parameter {p} is not {'an' if what[0] in 'aeiou' else 'a'} {what} "
                                              f"parameter (Appendix D: 1..{max(table)})")
            if p in got:
                raise InputError(path, where, f"model {m.name}: set {sp.eop_type} {sp.eop}: parameter {p} is set twice")
            if not math.isfinite(val):
                raise InputError(path, where, f"model {m.name}: set {sp.eop_type} {sp.eop}: parameter {p} is not finite")
            got.add(p)
        if not sp.values:
            raise InputError(path, where, f"model {m.name}: set {sp.eop_type} {sp.eop} sets no parameter")
    names = {}
    for i, d in enumerate(m.dimensions):
        where = loc(("dimension", i))
        axis = getattr(d, "axis", None)
        if not NAME_RE.match(d.name):
            raise InputError(path, where, f"model {m.name}: dimension name '{d.name}' is not a name (letters, digits, _)")
        if d.name in names:
            raise InputError(path, where, f"model {m.name}: dimension '{d.name}' is defined twice")
        names[d.name] = d
        for x in (d.a, d.b):
            if not 1 <= x <= nv:
                raise InputError(path, where, f"model {m.name}: dimension {d.name}: {x} is no vertex (1..{nv})")
        if d.a == d.b:
            raise InputError(path, where, f"model {m.name}: dimension {d.name} joins vertex {d.a} to itself")
        if not (math.isfinite(d.design) and d.design > 0):
            raise InputError(path, where, f"model {m.name}: dimension {d.name}: the design value must be positive, not {d.design:g}")
        if axis not in (None,) + AXES:
            raise InputError(path, where, f"model {m.name}: dimension {d.name}: axis '{axis}' is none of x, y, z")
    if not m.vertices:
        return
    if len(m.vertices) != nv:
        raise InputError(path, loc(("vertex", len(m.vertices))),
                         f"model {m.name}: the vertices block has {len(m.vertices)} vertices; nr_of_vertices = {nv}")
    used = set()
    for v, ve in enumerate(m.vertices, 1):
        for terms in (ve.x, ve.y, ve.z):
            for _, n in terms:
                if n is not None and n not in names:
                    known = ", ".join(names) or "none"
                    raise InputError(path, loc(("vertex", v)), f"model {m.name}: vertex {v}: unknown dimension '{n}' (dimensions: {known})")
                used.add(n)
    for i, d in enumerate(m.dimensions):
        if d.name not in used:
            raise InputError(path, loc(("dimension", i)), f"model {m.name}: dimension {d.name} appears in no vertex expression")
    design = {d.name: d.design for d in m.dimensions}
    P = [[evaluate_linear(t, design) for t in (ve.x, ve.y, ve.z)] for ve in m.vertices]
    for i, d in enumerate(m.dimensions):
        axis = getattr(d, "axis", None)
        pa, pb = P[d.a - 1], P[d.b - 1]
        if axis is None:
            got = math.dist(pa, pb)
            how = f"|v{d.a} - v{d.b}|"
        else:
            k = AXES.index(axis)
            got = abs(pb[k] - pa[k])
            how = f"|{axis}(v{d.b}) - {axis}(v{d.a})|"
        if abs(got - d.design) > _REL_TOL * max(1.0, d.design):
            raise InputError(path, loc(("dimension", i)),
                             f"model {m.name}: dimension {d.name} = {d.design:g} mm, but the vertex expressions give "
                             f"{how} = {got:.6g} mm at the design")
