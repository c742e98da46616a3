"""The seed's ``model.opc`` knowledge-base format (seed 000 Table 1, Appendix E), with lp's two
extension blocks; reader and writer (docs/vss.md, "The model.opc form").

One file holds any number of models::

    MODEL 1 t-stiffener              # MODEL [type_nr] name
    nr_of_vertices = 8
    nr_of_edges = 7
    nr_of_faces = 2
    BEGIN relations                  # parallel(e1,e2) perpendicular(e1,e2[,e3]) collinear(e1,e2)
    parallel( 5 , 3 )                # distance(v1,v2,min,max), one per line
    distance( 1 , 2 , 3000 , 15000 )
    END
    BEGIN edge-perm 2                # N rows of n_edges numbers, the first the identity; -1 = none
    1 2 3 4 5 6 7
    7 6 4 3 5 2 1
    END
    BEGIN vertex-perm 2
    ...
    BEGIN edge-vertex-relation       # (a,b) per edge, in edge order, any number per line
    (1,4) (5,6) ...
    BEGIN face-edge-relation         # per face its edges, each list ended by -1, lists may wrap
    1 5 7 -1  2 3 4 6 -1
    BEGIN vertex-edge-relation       # per vertex the edges meeting at it, each list ended by -1
    BEGIN set-parameters             # set <eop_type> <eop_nr> : <par> <value> ; <par> <value> ...
    set 2 5 : 11 0 ; 12 0 ; 13 0 ;   # a line ending in ';' goes on on the next line; no ';' at the end
      14 0 ; 15 1 ; 16 0 ; 17 1 ; 18 0 ; 19 0
    BEGIN dimensions                 # lp: name  vertex_a  vertex_b  design_mm  [x|y|z]
    length 1 2 3000
    BEGIN vertices                   # lp: nr : x y z (or x, y, z), linear in the dimension names
    3 : length 0 height

``#`` starts a comment (lp); blank lines are ignored; a set value may use a decimal comma
(Appendix E's ``20,3``). Every problem raises :class:`lp.errors.InputError` as
``FILE: line N: problem``, the structural checks of :func:`lp.vss.structure.check_structure`
included.
"""
from __future__ import annotations

import re
from pathlib import Path

from lp.errors import InputError
from lp.vss.knowledge import Dimension, KnowledgeBase, ObjectModel, Relation, SetParameter, VertexExpr
from lp.vss.structure import AXES, check_structure, format_linear, parse_linear

__all__ = ["BLOCKS", "COUNTS", "MAX_OPC_BYTES", "read_opc", "parse_opc", "format_opc", "write_opc"]

#: the blocks a model may hold (the last two are lp's)
BLOCKS = ("relations", "edge-perm", "vertex-perm", "edge-vertex-relation", "face-edge-relation",
          "vertex-edge-relation", "set-parameters", "dimensions", "vertices")
#: the ``name = value`` lines of a model
COUNTS = ("nr_of_vertices", "nr_of_edges", "nr_of_faces")
#: a knowledge-base file larger than this is refused (bytes)
MAX_OPC_BYTES = 10_000_000
#: numbers a model may hold (elements, relations, rows): far beyond any object part
_MAX_COUNT = 100_000

_INT = re.compile(r"-?\d+\Z")
_NUMBER = re.compile(r"[-+]?(?:\d+(?:[.,]\d*)?|[.,]\d+)(?:[eE][-+]?\d+)?\Z")
_RELATION = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)\s*\((.*)\)\Z")
_PAIR = re.compile(r"\(\s*(-?\d+)\s*,\s*(-?\d+)\s*\)")


class _Model:
    """A model being read: its fields and the line of every item (for the checks)."""

    def __init__(self, name, type_nr, line):
        self.name, self.type_nr, self.line = name, type_nr, line
        self.counts = {}
        self.count_lines = {}
        self.blocks = set()
        self.relations, self.edges, self.faces, self.vedges = [], [], [], []
        self.edge_perms, self.vertex_perms, self.sets, self.dims, self.verts = [], [], [], [], []
        self.lines = {}

    def where(self, tag):
        if tag[0] == "model":
            return f"line {self.line}"
        if tag[0] == "count":
            return f"line {self.count_lines.get(tag[1], self.line)}"
        ln = self.lines.get(tag)
        if ln is None:  # an item past the end (too many/few): the block's last line
            ln = self.lines.get((tag[0], "end"), self.line)
        return f"line {ln}"


def _int(tok, path, ln, what, lo=None):
    if not _INT.match(tok):
        raise InputError(path, f"line {ln}", f"{what} must be an integer, not '{tok}'")
    v = int(tok)
    if abs(v) > _MAX_COUNT:
        raise InputError(path, f"line {ln}", f"{what} {v} is out of range (|value| <= {_MAX_COUNT})")
    if lo is not None and v < lo:
        raise InputError(path, f"line {ln}", f"{what} must be at least {lo}, not {v}")
    return v


def _float(tok, path, ln, what):
    if not _NUMBER.match(tok):
        raise InputError(path, f"line {ln}", f"{what} must be a number, not '{tok}'")
    v = float(tok.replace(",", "."))
    if abs(v) > 1e12:
        raise InputError(path, f"line {ln}", f"{what} {tok} is out of range (|value| <= 1e12)")
    return v


def _relation(text, path, ln):
    m = _RELATION.match(text)
    if not m:
        raise InputError(path, f"line {ln}", f"a relation 'name( a , b ... )' expected, not '{text}'")
    kind = m.group(1)
    args = [a.strip() for a in m.group(2).split(",")]
    if kind == "distance":
        if len(args) != 4:
            raise InputError(path, f"line {ln}", f"distance takes (vertex, vertex, min, max), not {len(args)} arguments")
        v = tuple(_int(a, path, ln, "a vertex number") for a in args[:2])
        lo, hi = (_float(a, path, ln, "a distance bound") for a in args[2:])
        return Relation(kind, v, lo, hi, line=ln)
    return Relation(kind, tuple(_int(a, path, ln, "an edge number") for a in args), line=ln)


def _set_line(text, path, ln):
    """(eop_type, eop, [(par, value)...]) of a complete set command (continuations joined)."""
    head, sep, rest = text.partition(":")
    toks = head.split()
    if not sep or len(toks) != 3 or toks[0] != "set":
        raise InputError(path, f"line {ln}", "a set command 'set <eop_type> <eop_nr> : <par> <value> ; ...' expected")
    t = _int(toks[1], path, ln, "the EOP type")
    e = _int(toks[2], path, ln, "the EOP number")
    vals = []
    items = rest.split(";")
    for item in items:
        f = item.split()
        if len(f) != 2:
            if not f and item is items[-1] and len(items) > 1:
                raise InputError(path, f"line {ln}", "the set command ends with ';' (Appendix E: no ';' at the end)")
            raise InputError(path, f"line {ln}", f"'<parameter_number> <value>' expected, not '{item.strip()}'")
        vals.append((_int(f[0], path, ln, "a parameter number"), _float(f[1], path, ln, "a parameter value")))
    return t, e, tuple(vals)


def _vertex(text, path, ln):
    head, sep, rest = text.partition(":")
    if not sep:
        raise InputError(path, f"line {ln}", f"'<vertex nr> : x y z' expected, not '{text}'")
    nr = _int(head.strip(), path, ln, "the vertex number", lo=1)
    parts = rest.split(",") if "," in rest else rest.split()
    if len(parts) != 3:
        raise InputError(path, f"line {ln}", f"vertex {nr}: three coordinates x y z expected, not {len(parts)}")
    out = []
    for axis, p in zip(AXES, parts):
        try:
            out.append(parse_linear(p))
        except ValueError as exc:
            raise InputError(path, f"line {ln}", f"vertex {nr}, {axis}: {exc}") from None
    return nr, VertexExpr(*out)


def _dimension(text, path, ln):
    f = text.split()
    if len(f) not in (4, 5):
        raise InputError(path, f"line {ln}", "'<name> <vertex a> <vertex b> <design mm> [x|y|z]' expected")
    axis = f[4] if len(f) == 5 else None
    return Dimension(f[0], _int(f[1], path, ln, "a vertex number"), _int(f[2], path, ln, "a vertex number"),
                     _float(f[3], path, ln, "the design value"), axis)


def _finish(mod: _Model, path) -> ObjectModel:
    ln_end = mod.lines
    verts = ()
    if mod.verts:
        byn = {}
        for nr, ve, ln in mod.verts:
            if nr in byn:
                raise InputError(path, f"line {ln}", f"vertex {nr} is given twice")
            byn[nr] = ve
            ln_end[("vertex", nr)] = ln
        nv = mod.counts.get("nr_of_vertices")
        missing = [v for v in range(1, (nv or 0) + 1) if v not in byn]
        extra = [v for v in byn if nv is not None and v > nv]
        if extra:
            raise InputError(path, f"line {ln_end[('vertex', extra[0])]}", f"vertex {extra[0]} is no vertex (1..{nv})")
        if missing:
            raise InputError(path, f"line {ln_end[('vertex', 'end')]}", f"the vertices block lacks vertex {missing[0]}")
        verts = tuple(byn[v] for v in sorted(byn))
    model = ObjectModel(
        name=mod.name, type_nr=mod.type_nr,
        n_vertices=mod.counts.get("nr_of_vertices"), n_edges=mod.counts.get("nr_of_edges"),
        n_faces=mod.counts.get("nr_of_faces"),
        edge_vertices=tuple(mod.edges), face_edges=tuple(mod.faces), vertex_edges=tuple(mod.vedges),
        relations=tuple(mod.relations), edge_perms=tuple(mod.edge_perms), vertex_perms=tuple(mod.vertex_perms),
        set_parameters=tuple(mod.sets), dimensions=tuple(mod.dims), vertices=verts,
        source=str(path) if path is not None else None, line=mod.line,
    )
    check_structure(model, path, mod.where)
    return model


def parse_opc(text: str, path=None) -> KnowledgeBase:
    """The :class:`lp.vss.knowledge.KnowledgeBase` of ``model.opc`` text (module docstring); ``path``
    names the file in error messages. Raises :class:`lp.errors.InputError` ``path: line N: problem``."""
    models = {}
    mod = None
    block = None        # (name, declared N, begin line)
    pending = None      # a set command continued on the next line: (text, first line)
    ints = []           # the running list of a -1 terminated block
    for ln, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        words = line.split()
        if block is None:
            if words[0] == "MODEL":
                if mod is not None:
                    models[mod.name] = _finish(mod, path)
                if len(words) == 2:
                    name, nr = words[1], None
                elif len(words) == 3:
                    nr, name = _int(words[1], path, ln, "the type number", lo=1), words[2]
                else:
                    raise InputError(path, f"line {ln}", "'MODEL [type_nr] name' expected")
                if name in models:
                    raise InputError(path, f"line {ln}", f"model '{name}' is defined twice (first at line {models[name].line})")
                mod = _Model(name, nr, ln)
                continue
            if mod is None:
                raise InputError(path, f"line {ln}", f"'MODEL <name>' expected before '{line}'")
            if "=" in line and words[0] != "BEGIN":
                key, _, val = line.partition("=")
                key = key.strip()
                if key not in COUNTS:
                    raise InputError(path, f"line {ln}", f"unknown setting '{key}'; known: {', '.join(COUNTS)}")
                if key in mod.counts:
                    raise InputError(path, f"line {ln}", f"{key} is given twice")
                mod.counts[key] = _int(val.strip(), path, ln, key)
                mod.count_lines[key] = ln
                continue
            if words[0] == "BEGIN":
                if len(words) < 2 or words[1] not in BLOCKS:
                    got = words[1] if len(words) > 1 else "nothing"
                    raise InputError(path, f"line {ln}", f"unknown block '{got}'; known blocks: {', '.join(BLOCKS)}")
                name = words[1]
                if name in mod.blocks:
                    raise InputError(path, f"line {ln}", f"block {name} is given twice in model {mod.name}")
                mod.blocks.add(name)
                n = None
                if name in ("edge-perm", "vertex-perm"):
                    if len(words) != 3:
                        raise InputError(path, f"line {ln}", f"'BEGIN {name} N' (N the number of permutations) expected")
                    n = _int(words[2], path, ln, "the number of permutations", lo=1)
                elif len(words) != 2:
                    raise InputError(path, f"line {ln}", f"'BEGIN {name}' takes no argument")
                block, ints = (name, n, ln), []
                continue
            if words[0] == "END":
                raise InputError(path, f"line {ln}", "END without BEGIN")
            raise InputError(path, f"line {ln}", f"unexpected '{line}' (a setting, BEGIN <block> or MODEL expected)")
        name, n, begin = block
        if words[0] == "END":
            if len(words) != 1:
                raise InputError(path, f"line {ln}", "END takes nothing after it")
            if pending is not None:
                raise InputError(path, f"line {pending[1]}", "the set command ends with ';' (Appendix E: no ';' at the end)")
            if name in ("face-edge-relation", "vertex-edge-relation") and ints:
                raise InputError(path, f"line {ln}", f"{name}: the last list is not ended by -1")
            if n is not None:
                rows = mod.edge_perms if name == "edge-perm" else mod.vertex_perms
                if len(rows) != n:
                    raise InputError(path, f"line {begin}", f"BEGIN {name} {n} announces {n} permutations; {len(rows)} follow")
            tag = {"relations": "relation", "edge-vertex-relation": "edge", "face-edge-relation": "face",
                   "vertex-edge-relation": "vertex_edges", "set-parameters": "set", "dimensions": "dimension",
                   "vertices": "vertex"}.get(name)
            if tag:
                mod.lines[(tag, "end")] = ln
            if n is not None:
                mod.lines[("perm", "end")] = ln
            block = None
            continue
        if words[0] in ("BEGIN", "MODEL"):
            raise InputError(path, f"line {begin}", f"block {name} has no END before line {ln}")
        if name == "relations":
            mod.relations.append(_relation(line, path, ln))
            mod.lines[("relation", len(mod.relations) - 1)] = ln
        elif name in ("edge-perm", "vertex-perm"):
            rows = mod.edge_perms if name == "edge-perm" else mod.vertex_perms
            rows.append(tuple(_int(w, path, ln, "a permutation entry") for w in words))
            mod.lines[("perm", name.split("-")[0], len(rows) - 1)] = ln
        elif name == "edge-vertex-relation":
            if _PAIR.sub("", line).strip():
                raise InputError(path, f"line {ln}", f"only (a,b) pairs expected, not '{_PAIR.sub(' ', line).strip()}'")
            for a, b in _PAIR.findall(line):
                mod.edges.append((_int(a, path, ln, "a vertex number"), _int(b, path, ln, "a vertex number")))
                mod.lines[("edge", len(mod.edges))] = ln
        elif name in ("face-edge-relation", "vertex-edge-relation"):
            lists, tag = (mod.faces, "face") if name == "face-edge-relation" else (mod.vedges, "vertex_edges")
            for w in words:
                x = _int(w, path, ln, "an edge number")
                if x == -1:
                    lists.append(tuple(ints))
                    mod.lines[(tag, len(lists))] = ln
                    ints = []
                elif x < 1:
                    raise InputError(path, f"line {ln}", f"{x} is no edge number (edges from 1; -1 ends a list)")
                else:
                    ints.append(x)
        elif name == "set-parameters":
            if pending is not None:
                full, first = pending[0] + " " + line, pending[1]
            elif words[0] != "set":
                raise InputError(path, f"line {ln}", f"'set ...' expected, not '{line}' (a set command goes on "
                                                       "on the next line only after a ';')")
            else:
                full, first = line, ln
            if full.endswith(";"):
                pending = (full, first)
                continue
            pending = None
            t, e, vals = _set_line(full, path, first)
            mod.sets.append(SetParameter(t, e, vals, line=first))
            mod.lines[("set", len(mod.sets) - 1)] = first
        elif name == "dimensions":
            mod.dims.append(_dimension(line, path, ln))
            mod.lines[("dimension", len(mod.dims) - 1)] = ln
        elif name == "vertices":
            nr, ve = _vertex(line, path, ln)
            mod.verts.append((nr, ve, ln))
    if block is not None:
        raise InputError(path, f"line {block[2]}", f"block {block[0]} has no END")
    if mod is None:
        raise InputError(path, None, "no MODEL in the file")
    models[mod.name] = _finish(mod, path)
    return KnowledgeBase(models=models, source=str(path) if path is not None else None)


def read_opc(path) -> KnowledgeBase:
    """:func:`parse_opc` of the file ``path`` (UTF-8 or Latin-1 text, at most :data:`MAX_OPC_BYTES`)."""
    path = Path(path)
    try:
        if not path.is_file():
            raise InputError(path, None, "no such file" if not path.exists() else "not a regular file")
        if path.stat().st_size > MAX_OPC_BYTES:
            raise InputError(path, None, f"larger than {MAX_OPC_BYTES} bytes")
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(path, None, f"cannot read the file ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return parse_opc(text, path)


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else repr(float(x))


def format_opc(kb: KnowledgeBase) -> str:
    """The ``model.opc`` text of ``kb`` (:func:`parse_opc` reads it back to equal models, up to
    ``source`` and the line numbers)."""
    out = []
    for m in kb.models.values():
        out.append(f"MODEL {m.type_nr} {m.name}" if m.type_nr is not None else f"MODEL {m.name}")
        out += [f"nr_of_vertices = {m.n_vertices}", f"nr_of_edges = {m.n_edges}", f"nr_of_faces = {m.n_faces}"]
        if m.relations:
            out.append("BEGIN relations")
            for r in m.relations:
                args = [str(a) for a in r.args] + ([_num(r.low), _num(r.high)] if r.kind == "distance" else [])
                out.append(f"{r.kind}( {' , '.join(args)} )")
            out.append("END")
        for name, rows in (("edge-perm", m.edge_perms), ("vertex-perm", m.vertex_perms)):
            if rows:
                out.append(f"BEGIN {name} {len(rows)}")
                out += [" ".join(map(str, row)) for row in rows]
                out.append("END")
        out.append("BEGIN edge-vertex-relation")
        out.append(" ".join(f"({a},{b})" for a, b in m.edge_vertices))
        out.append("END")
        for name, lists in (("face-edge-relation", m.face_edges), ("vertex-edge-relation", m.vertex_edges)):
            if lists:
                out.append(f"BEGIN {name}")
                out += [" ".join(map(str, es)) + " -1" for es in lists]
                out.append("END")
        if m.set_parameters:
            out.append("BEGIN set-parameters")
            for sp in m.set_parameters:
                out.append(f"set {sp.eop_type} {sp.eop} : " + " ; ".join(f"{p} {_num(v)}" for p, v in sp.values))
            out.append("END")
        if m.dimensions:
            out.append("BEGIN dimensions")
            for d in m.dimensions:
                out.append(f"{d.name} {d.a} {d.b} {_num(d.design)}" + (f" {d.axis}" if getattr(d, "axis", None) else ""))
            out.append("END")
        if m.vertices:
            out.append("BEGIN vertices")
            for v, ve in enumerate(m.vertices, 1):
                out.append(f"{v} : " + ", ".join(format_linear(t) for t in (ve.x, ve.y, ve.z)))
            out.append("END")
        out.append("")
    return "\n".join(out)


def write_opc(kb: KnowledgeBase, path) -> None:
    """Write :func:`format_opc` of ``kb`` to ``path``."""
    Path(path).write_text(format_opc(kb), encoding="utf-8")
