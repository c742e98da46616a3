"""CSG parts in scene files: ``[parts.NAME]`` (docs/scene-format.md, "Parts").

A part is a CSG expression over named primitives (``csg = "(cube | cyl1 | frustum | cyl2) - hole"``)
and one ``[parts.NAME.primitives.LEAF]`` table per primitive: its type (box, cylinder, frustum,
sphere, spheroid), its design dimensions and pose (``translate``, ``rotate_deg`` = seed 002's φ, ω, κ
as in Table 11), optional ``true`` / ``initial`` overrides of any of those keys (the design is the
default for both) and the parameters it holds ``fixed``.

Loading a part

1. parses the expression (:func:`parse_csg`: names, ``|`` ``&`` ``-``, parentheses; Python's
   precedence, ``-`` before ``&`` before ``|``, each left-associative), builds the
   :mod:`lp.primitives.csg` tree and one solid variable per primitive (:meth:`lp.primitives.csg.Node.variables`);
2. builds the B-rep of the **design** part and identifies its edges (:func:`lp.primitives.cad.identify_edges`):
   every edge becomes a parametric curve of the primitives' variables, so an adjustment moves it;
3. gives every edge feature a label (:func:`lp.primitives.visibility.edge_label`, e.g. ``cube:top/frustum:side``) and every
   curved primitive its outline curves (``frustum:outline+``), which ``curve_points`` observations
   name with ``part`` and ``edge``.

``[simulate]`` samples the visible edges and outlines of the **true** part in every camera with
OpenCascade's hidden-line removal (:func:`lp.primitives.visibility.visible_samples`) and adds Gaussian noise:
one :class:`lp.observations.CurvePoints` per (feature or outline, view). cadquery is imported only
when a scene has parts.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lp.errors import InputError
from lp.primitives.visibility import edge_label
from lp.scene.reading import MAX_NESTING, ParseContext, Section, join_key, read_document
from lp.variables import Values

__all__ = [
    "PRIMITIVE_TYPES", "PartEntry", "parse_csg", "parse_parts", "simulate_parts",
    "part_curve", "export_parts", "primitive_components", "expand_components", "part_values",
    "load_parts", "load_part", "LoadedPart",
]

#: ``type`` of ``[parts.NAME.primitives.LEAF]`` and its shape keys (in constructor order).
PRIMITIVE_TYPES = {
    "box": ("length", "width", "height"),
    "cylinder": ("radius", "height"),
    "frustum": ("down_radius", "up_radius", "height"),
    "sphere": ("radius",),
    "spheroid": ("a", "b", "c"),
}
POSE_KEYS = ("translate", "rotate_deg")
PART_KEYS = ("csg", "primitives", "agreement_tol", "skip_unsupported")
#: scene shape keys -> tangent / shape names of the solid variables (lp.primitives.solids)
_TANGENT_OF_KEY = {"down_radius": "down radius", "up_radius": "up radius", "a": "A", "b": "B", "c": "C"}
#: the smallest dimension (mm) of a primitive (the largest is lp.scene.reading.MAX_MAGNITUDE): OpenCascade's
#: tolerance is 1e-7 mm.
MIN_SIZE_MM = 1e-4
_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


@dataclass
class PartEntry:
    """One ``[parts.NAME]``: the CSG tree, its solid variables and identified edges.

    ``node``: the design tree (:mod:`lp.primitives.csg`); ``variables``: leaf name -> solid Var;
    ``design``: the design values; ``features``: the :class:`lp.primitives.cad.EdgeFeature` list of the
    design part; ``edges``: label -> curve (edge features first, then the primitives' outlines);
    ``labels``: label of each feature (same order as ``features``).
    """

    name: str
    expression: str
    node: object
    variables: dict
    design: Values
    features: list
    labels: list
    edges: dict
    n_seams: int = 0
    skipped: list = field(default_factory=list)


# ---------------------------------------------------------------------------------------------
# the CSG expression
# ---------------------------------------------------------------------------------------------

_TOKEN = re.compile(r"\s*(?:(?P<name>[A-Za-z_][A-Za-z0-9_]*)|(?P<op>[|&()\-])|(?P<bad>\S))")


def _tokens(text: str) -> list:
    """(kind, text, 1-based position) tokens, ending with ("end", "", len + 1)."""
    out = []
    pos = 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None or m.end() == pos:  # only whitespace left
            break
        kind = m.lastgroup
        col = m.start(kind) + 1
        if kind == "bad":
            raise _CsgSyntax(col, f"unexpected character '{m.group(kind)}' (use names, |, &, - and parentheses)")
        out.append((kind, m.group(kind), col))
        pos = m.end()
    out.append(("end", "", len(text) + 1))
    return out


class _CsgSyntax(Exception):
    def __init__(self, pos, msg, syntax=True):
        super().__init__(msg)
        self.pos, self.msg, self.syntax = pos, msg, syntax

    def text(self) -> str:
        return f"{'syntax error at ' if self.syntax else ''}position {self.pos}: {self.msg}"


def _shown_expr(expr: str) -> str:
    """A CSG expression quoted for an error message, cut to 80 characters."""
    return repr(expr if len(expr) <= 80 else expr[:77] + "...")


def parse_csg(text: str, leaves: dict):
    """The :mod:`lp.primitives.csg` tree of an expression over named leaves.

    Grammar (Python's operator precedence, so the tree is the one the same expression gives on
    ``lp.primitives.csg`` nodes in Python): ``union := inter ('|' inter)*``, ``inter := diff ('&' diff)*``,
    ``diff := atom ('-' atom)*``, ``atom := NAME | '(' union ')'``. ``leaves`` maps names to nodes.
    Raises ValueError("position P: ...") for a syntax error, an unknown name or a name used twice, and
    ValueError for more than :data:`lp.scene.reading.MAX_NESTING` names or parentheses nested deeper.
    """
    from lp.primitives import csg

    try:
        toks = _tokens(text)
    except _CsgSyntax as exc:
        raise ValueError(exc.text()) from None
    i = 0
    depth = 0
    used = {}
    n_names = sum(1 for t in toks if t[0] == "name")
    if n_names > MAX_NESTING:
        raise ValueError(f"the expression names {n_names} primitives; at most {MAX_NESTING} are accepted")

    def peek():
        return toks[i]

    def take():
        nonlocal i
        t = toks[i]
        i += 1
        return t

    def found(t):
        return "the end of the expression" if t[0] == "end" else f"'{t[1]}'"

    def atom():
        t = take()
        if t[0] == "name":
            if t[1] not in leaves:
                known = ", ".join(leaves) or "none"
                raise _CsgSyntax(t[2], f"unknown primitive '{t[1]}' (primitives of this part: {known})", False)
            if t[1] in used:
                raise _CsgSyntax(t[2], f"primitive '{t[1]}' is used twice (first at position {used[t[1]]}); "
                                       f"each primitive appears once in the tree", False)
            used[t[1]] = t[2]
            return leaves[t[1]]
        if t[1] == "(":
            nonlocal depth
            depth += 1
            if depth > MAX_NESTING:
                raise _CsgSyntax(t[2], f"parentheses nest too deeply (at most {MAX_NESTING} deep)")
            node = union()
            depth -= 1
            close = take()
            if close[1] != ")":
                raise _CsgSyntax(close[2], f"expected ')' to close the '(' at position {t[2]}, found {found(close)}")
            return node
        raise _CsgSyntax(t[2], f"expected a primitive name or '(', found {found(t)}")

    def binary(sub, op, cls):
        def rule():
            node = sub()
            while peek()[1] == op and peek()[0] == "op":
                take()
                node = cls(node, sub())
            return node
        return rule

    diff = binary(atom, "-", csg.Difference)
    inter = binary(diff, "&", csg.Intersection)
    union = binary(inter, "|", csg.Union)
    try:
        if toks[0][0] == "end":
            raise _CsgSyntax(1, "the expression is empty")
        node = union()
        t = peek()
        if t[0] != "end":
            what = "an unbalanced ')'" if t[1] == ")" else f"'{t[1]}'"
            raise _CsgSyntax(t[2], f"expected an operator (|, &, -) or the end, found {what}")
    except _CsgSyntax as exc:
        raise ValueError(exc.text()) from None
    return node, list(used)


# ---------------------------------------------------------------------------------------------
# labels
# ---------------------------------------------------------------------------------------------


def _label_aliases(label: str) -> list:
    """The label and its surfaces in the other order (both are accepted in scene files)."""
    m = re.fullmatch(r"(.+?)/(.+?)(\([+-]\))?", label)
    if not m:
        return [label]
    return [label, f"{m.group(2)}/{m.group(1)}{m.group(3) or ''}"]


def part_curve(entry: PartEntry, label: str):
    """The curve of an edge label (either surface order) or an outline name; KeyError if unknown."""
    for cand in _label_aliases(label):
        if cand in entry.edges:
            return entry.edges[cand]
    raise KeyError(label)


# ---------------------------------------------------------------------------------------------
# parsing
# ---------------------------------------------------------------------------------------------


def _leaf_tree(ptype: str, name: str, dims: dict, pose: dict):
    """Translate(Rotate(leaf, (φ, ω, κ)), t) — a Table 11 row (lp.primitives.csg)."""
    from lp.primitives import csg

    cls = {"box": csg.Box, "cylinder": csg.Cylinder, "frustum": csg.Frustum, "sphere": csg.Sphere,
           "spheroid": csg.Spheroid}[ptype]
    leaf = cls(name, *[dims[k] for k in PRIMITIVE_TYPES[ptype]])
    return leaf, csg.Translate(csg.Rotate(leaf, tuple(pose["rotate_deg"])), tuple(pose["translate"]))


def _leaf_value(ptype, name, dims, pose, var):
    """Ambient value of ``var`` for the given dimensions and pose."""
    from lp.primitives import csg

    _, tree = _leaf_tree(ptype, name, dims, pose)
    (pl,) = tree.leaves()
    cls = csg.solid_var_class(pl)
    if cls is not type(var):
        raise ValueError(f"these dimensions make a {cls.kind}, but the design is a {var.kind} "
                         f"(a spheroid with a = b in the design must keep a = b)")
    return var.check_value(csg.leaf_value(cls, pl))


def _dims_and_pose(ctx, tab: dict, key: str, ptype: str, base: dict | None):
    """Shape keys and pose from a primitive table (``base`` None) or an override table over ``base``."""
    dims, pose = {}, {}
    for k in PRIMITIVE_TYPES[ptype]:
        if k in tab:
            dims[k] = ctx.number(tab[k], join_key(key, k), minimum=MIN_SIZE_MM)
        elif base is not None:
            dims[k] = base["dims"][k]
        else:
            raise ctx.error(join_key(key, k), f"missing (a {ptype} needs {', '.join(PRIMITIVE_TYPES[ptype])})")
    for k in POSE_KEYS:
        if k in tab:
            pose[k] = ctx.vector(tab[k], join_key(key, k))
        else:
            pose[k] = base["pose"][k] if base is not None else np.zeros(3)
    return {"dims": dims, "pose": pose}


def primitive_components(var) -> dict:
    """Aliases of a solid variable's tangent names for ``fixed`` lists: pose, position, rotation,
    shape, all, and the scene's shape keys (down_radius, a, ...) for the variable's shape names."""
    names = var.tangent_names
    pos = tuple(n for n in names if n in ("X0", "Y0", "Z0"))
    rot = tuple(n for n in names if n.startswith(("rot_", "tilt_")))
    shape = tuple(var.shape_names)
    out = {"pose": pos + rot, "position": pos, "rotation": rot, "shape": shape, "all": names}
    for t in names:  # "down_radius" for "down radius"
        if " " in t:
            out[t.replace(" ", "_")] = (t,)
    for k, t in _TANGENT_OF_KEY.items():
        if t in names:
            out[k] = (t,)
    return out


def expand_components(ctx, names, key, var) -> set:
    """Tangent names of a primitive's ``fixed`` list (tangent names, scene shape keys or groups)."""
    aliases = primitive_components(var)
    out = set()
    for i, n in enumerate(names):
        if n in var.tangent_names:
            out.add(n)
        elif n in aliases:
            out.update(aliases[n])
        else:
            known = [t.replace(" ", "_") for t in var.tangent_names] + ["pose", "position", "rotation", "shape", "all"]
            raise ctx.error(join_key(key, i), f"unknown parameter '{n}' of {var.label}; known: {', '.join(known)}")
    return out


def parse_parts(ctx, data: dict, taken: dict | None = None) -> Section:
    """The ``[parts.NAME]`` tables of ``data``: a Section of :class:`PartEntry` by part name (file
    order) with the initial and true values of every primitive's solid variable (the design where
    ``initial`` / ``true`` does not override it) and their fixed components.

    ``taken``: names already used in the scene (name -> the section, e.g. ``"cameras"``); a part or
    primitive of the same name is an error, as are two parts or primitives of one name. Not changed.
    """
    initial, true, fixed_sets = Values(), Values(), {}
    taken = dict(taken or {})
    raw = data.get("parts", {})
    parts_tab = ctx.table(raw, "parts")
    if not parts_tab:
        return Section()
    try:
        from lp.primitives import cad
    except ImportError as exc:  # pragma: no cover - cadquery is a dependency
        raise ctx.error("parts", f"CSG parts need cadquery ({exc})") from None
    out = {}
    for pname, ptab in parts_tab.items():
        key = f"parts.{pname}"
        ptab = ctx.table(ptab, key)
        ctx.keys(ptab, key, PART_KEYS, "a part")
        if not _NAME_RE.match(pname):
            raise ctx.error(key, "a part name must be a plain name (letters, digits, _)")
        if pname in taken:
            raise ctx.error(key, f"the name '{pname}' is already used in [{taken[pname]}]; names must be unique")
        taken[pname] = "parts"
        expr = ctx.string(ctx.require(ptab, key, "csg", 'a CSG expression such as "(a | b) - c"'), join_key(key, "csg"))
        prims_key = join_key(key, "primitives")
        prims = ctx.table(ctx.require(ptab, key, "primitives", "one [parts.NAME.primitives.LEAF] table per primitive"),
                          prims_key)
        if not prims:
            raise ctx.error(prims_key, "no primitive defined (add [parts.NAME.primitives.LEAF] tables)")
        agreement = cad.AGREEMENT_TOL
        if "agreement_tol" in ptab:
            agreement = ctx.number(ptab["agreement_tol"], join_key(key, "agreement_tol"), positive=True)
        skip = ctx.boolean(ptab["skip_unsupported"], join_key(key, "skip_unsupported")) if "skip_unsupported" in ptab else False
        specs, trees = {}, {}
        for lname, ltab in prims.items():
            lkey = join_key(prims_key, lname)
            ltab = ctx.table(ltab, lkey)
            if not _NAME_RE.match(lname):
                raise ctx.error(lkey, "a primitive name must be a plain name (letters, digits, _) to be used in csg")
            if lname in taken:
                raise ctx.error(lkey, f"the name '{lname}' is already used in [{taken[lname]}]; names must be unique")
            taken[lname] = key + ".primitives"
            ptype = ctx.choice(ctx.require(ltab, lkey, "type", ", ".join(PRIMITIVE_TYPES)), join_key(lkey, "type"),
                               tuple(PRIMITIVE_TYPES), "primitive type")
            allowed = ("type",) + PRIMITIVE_TYPES[ptype] + POSE_KEYS + ("true", "initial", "fixed")
            ctx.keys(ltab, lkey, allowed, f"a {ptype}")
            design = _dims_and_pose(ctx, ltab, lkey, ptype, None)
            try:
                _, tree = _leaf_tree(ptype, lname, design["dims"], design["pose"])
            except ValueError as exc:
                raise ctx.error(lkey, str(exc)) from None
            over = {}
            for which in ("true", "initial"):
                if which in ltab:
                    okey = join_key(lkey, which)
                    otab = ctx.table(ltab[which], okey)
                    ctx.keys(otab, okey, PRIMITIVE_TYPES[ptype] + POSE_KEYS, f"{which} values of a {ptype}")
                    over[which] = (_dims_and_pose(ctx, otab, okey, ptype, design), okey)
            specs[lname] = (ptype, lkey, design, over, ltab)
            trees[lname] = tree
        ckey = join_key(key, "csg")
        try:
            node, used = parse_csg(expr, trees)
        except ValueError as exc:
            raise ctx.error(ckey, f"{exc}: {_shown_expr(expr)}") from None
        unused = [n for n in trees if n not in used]
        if unused:
            raise ctx.error(join_key(prims_key, unused[0]),
                            f"primitive '{unused[0]}' is not used in csg {_shown_expr(expr)}")
        variables, design_values = node.variables()
        for lname, (ptype, lkey, design, over, ltab) in specs.items():
            var = variables[lname]
            initial[var] = design_values[var].copy()
            true[var] = design_values[var].copy()
            for which, target in (("true", true), ("initial", initial)):
                if which in over:
                    vals, okey = over[which]
                    try:
                        target[var] = _leaf_value(ptype, lname, vals["dims"], vals["pose"], var)
                    except ValueError as exc:
                        raise ctx.error(okey, str(exc)) from None
            fixed = ctx.strings(ltab.get("fixed", []), join_key(lkey, "fixed"))
            fixed_sets[var] = expand_components(ctx, fixed, join_key(lkey, "fixed"), var)
        try:
            shape = cad.build_solid(node, design_values)
        except ValueError as exc:
            raise ctx.error(ckey, f"the design part cannot be built: {exc}") from None
        rep = cad.identify_edges(node, design_values, strict=False, shape=shape, agreement_tol=agreement)
        if rep.errors and not skip:
            raise ctx.error(key, "unsupported edges of the design part: " + "; ".join(rep.errors)
                            + " (skip_unsupported = true leaves them out)")
        labels = [edge_label(f.curve) for f in rep.features]
        edges = {}
        for lab, f in zip(labels, rep.features):
            edges.setdefault(lab, f.curve)
        for var in variables.values():
            for c in var.outlines():
                edges.setdefault(c.name, c)
        out[pname] = PartEntry(pname, expr, node, variables, design_values, list(rep.features), labels, edges,
                               len(rep.seams), list(rep.errors))
    return Section(out, initial, true, fixed_sets)


@dataclass
class LoadedPart:
    """One part read by :func:`load_part`: its :class:`PartEntry`, the ``initial`` values of its
    primitives and their ``true`` values, None when the file gives no truth that differs from the design."""

    entry: PartEntry
    initial: Values
    true: Values | None


def load_parts(path, document: dict | None = None, taken: dict | None = None) -> Section:
    """The ``[parts.NAME]`` tables of the scene file ``path`` (:func:`parse_parts`; ``document``: its
    already parsed document, read again if None; ``taken`` as there), ignoring the other sections.
    Raises :class:`lp.errors.InputError` naming the file and key: no ``parts`` table, no part in it,
    or a bad one."""
    path = Path(path)
    ctx = ParseContext(path)
    doc = ctx.table(read_document(path) if document is None else document, "")
    if "parts" not in doc:
        raise ctx.error("parts", "missing (give a [parts.NAME] table with csg and primitives)")
    section = parse_parts(ctx, {"parts": doc["parts"]}, taken)
    if not section.entries:
        raise ctx.error("parts", "no part defined (add a [parts.NAME] table)")
    return section


def load_part(path, name: str | None = None) -> LoadedPart:
    """The part ``name`` (None: the file's only part) of the scene file ``path`` as a
    :class:`LoadedPart`. InputError naming the file and key for a bad file (:func:`load_parts`), an
    unknown ``name``, or several parts and no ``name``."""
    path = Path(path)
    section = load_parts(path)
    parts = section.entries
    if name is None:
        if len(parts) > 1:
            raise InputError(path, "parts", f"has several parts ({', '.join(parts)}): choose one by its name "
                                            "(lp measure --name)")
        name = next(iter(parts))
    if name not in parts:
        raise InputError(path, f"parts.{name}", f"no such part (parts: {', '.join(parts)})")
    entry = parts[name]
    vars_ = list(entry.variables.values())
    init = Values({v: section.initial[v] for v in vars_ if v in section.initial})
    tru = Values({v: section.true[v] for v in vars_ if v in section.true})
    has_truth = any(not np.allclose(tru[v], entry.design[v]) for v in tru) if tru else False
    return LoadedPart(entry, init, tru if has_truth else None)


# ---------------------------------------------------------------------------------------------
# simulation
# ---------------------------------------------------------------------------------------------


def simulate_parts(ctx, parts: dict, names, cameras: dict, camera_names, true: Values, spacing_px: float,
                   sigma_px: float, margin_px: float, rng) -> list:
    """CurvePoints of the visible edges and outlines of every selected part in every selected camera.

    The true part is built and hidden lines removed per camera (:func:`lp.primitives.visibility.visible_samples`,
    samples about ``spacing_px`` apart); noise N(0, sigma_px²) is added to u and v (sigma 0: none, the
    points weighted with σ = 1 px). Points outside the image or within ``margin_px`` of its border
    are dropped (:func:`lp.primitives.visibility.in_image`; a camera without width and height keeps
    all). A part none of whose points is left in any camera raises ``ctx.error`` naming
    ``parts.NAME``: "no visible edge or outline of this part falls in any image".
    """
    from lp.primitives import visibility

    from lp.observations import CurvePoints

    obs = []
    weight = sigma_px if sigma_px > 0 else 1.0
    for pname in names:
        entry = parts[pname]
        tvals = Values({v: true[v] for v in entry.variables.values()})
        n_total = 0
        for cname in camera_names:
            view = cameras[cname].view
            cam = view.camera(true, name=cname)
            try:
                vis = visibility.visible_samples(entry.node, entry.features, cam, spacing_px=spacing_px, values=tvals)
            except ValueError as exc:
                raise ctx.error(f"parts.{pname}", f"the true part cannot be built: {exc}") from None
            # (label, curve, visible pixels): every edge feature, then every outline piece HLR found
            sets = [(lab, fs.feature.curve, fs.q) for lab, fs in zip(entry.labels, vis.edges)]
            sets += [(o.curve.name if o.curve is not None else "", o.curve, o.q) for o in vis.outlines]
            for lab, curve, q in sets:
                if curve is None or not len(q):
                    continue
                q = np.asarray(q, float)
                q = q[visibility.in_image(q, cam, margin_px)]
                if not len(q):
                    continue
                if sigma_px > 0:
                    q = q + rng.normal(0.0, sigma_px, size=q.shape)
                obs.append(CurvePoints(view, curve, q, weight, label=f"{pname} {lab} in {cname}"))
                n_total += len(q)
        if n_total == 0:
            raise ctx.error(f"parts.{pname}", "no visible edge or outline of this part falls in any image")
    return obs


# ---------------------------------------------------------------------------------------------
# export
# ---------------------------------------------------------------------------------------------


def part_values(entry: PartEntry, *sources) -> Values:
    """Values of a part's primitives, each from the first source (a Values) that has it, else the design."""
    out = Values()
    for var in entry.variables.values():
        for src in sources:
            if src is not None and var in src:
                out[var] = np.asarray(src[var], float)
                break
        else:
            out[var] = entry.design[var]
    return out


def export_parts(parts: dict, values_sources, path, fmt: str) -> list:
    """Write every part with the given values as STEP (``fmt`` "step") or STL ("stl").

    One part: to ``path``; several: ``path`` with ``-NAME`` before the suffix. Returns the paths.
    """
    from lp.primitives import cad

    path = Path(path)
    written = []
    for name, entry in parts.items():
        target = path if len(parts) == 1 else path.with_name(f"{path.stem}-{name}{path.suffix}")
        target.parent.mkdir(parents=True, exist_ok=True)
        vals = part_values(entry, *values_sources)
        try:
            if fmt == "step":
                cad.export_step(entry.node, vals, target, name=name)
            else:
                cad.export_stl(entry.node, vals, target)
        except ValueError as exc:
            raise InputError(target, None, f"cannot build the adjusted part '{name}': {exc}") from None
        if not target.is_file():
            raise InputError(target, None, f"cadquery did not write the {fmt.upper()} file")
        written.append(target)
    return written
