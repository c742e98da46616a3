"""The ``[[priors]]``, ``fixed`` and ``equal`` sections of a scene file (docs/scene-format.md):
constraints on the variables read by the other sections, referred to by name.
"""
from __future__ import annotations

from lp.camera import INTRINSIC_NAMES
from lp.observations import DistancePrior, ValuePrior
from lp.scene.cameras import POSE_TANGENT
from lp.scene.reading import ALIASES, ParseContext, Section, expand_names, join_key, type_name
from lp.variables import IntrinsicsVar, PoseVar, Var

__all__ = ["PRIOR_TYPES", "PRIOR_KEYS", "parse_priors", "parse_fixed_equal", "components", "problem_fixed"]

#: ``type`` values of ``[[priors]]``.
PRIOR_TYPES = ("distance", "value")
#: the smallest σ of a prior (in its value's unit): a smaller one overflows its weight 1/σ².
MIN_PRIOR_SIGMA = 1e-9
#: keys of ``[[priors]]``, per type.
PRIOR_KEYS = {"value": ("type", "variable", "name", "value", "sigma"),
              "distance": ("type", "a", "b", "distance", "sigma")}


def _var_by_name(ctx: ParseContext, name: str, key: str, cameras, curves, points, quantity: str | None = None,
                 primitives: dict | None = None) -> Var:
    primitives = primitives or {}
    if name in curves:
        return curves[name].var
    if name in points:
        return points[name]
    if name in primitives:
        return primitives[name]
    if name in cameras:
        cam = cameras[name]
        if quantity is None:
            raise ctx.error(key, f"'{name}' is a camera; a distance needs a curve or a point")
        if quantity in PoseVar.present_names:
            return cam.pose
        if quantity in IntrinsicsVar.present_names:
            return cam.intrinsics
        raise ctx.error(key.rsplit(".", 1)[0] + ".name",
                        f"camera '{name}' has no quantity '{quantity}'; it has "
                        f"{', '.join(PoseVar.present_names + IntrinsicsVar.present_names)}")
    known = list(curves) + list(points) + list(primitives) + (list(cameras) if quantity is not None else [])
    raise ctx.error(key, f"unknown variable '{name}'; known: {', '.join(known) or 'none'}")


def parse_priors(ctx: ParseContext, data: dict, cameras, curves, points, primitives: dict | None = None) -> list:
    """The ``[[priors]]`` of ``data``: ValuePrior (``variable``, ``name``, ``value``, ``sigma``) and
    DistancePrior (``a``, ``b``, ``distance``, ``sigma``) on the named cameras, curves, points and
    primitives (the entries read before, by name)."""
    raw = data.get("priors", [])
    if not isinstance(raw, list):
        raise ctx.error("priors", f"must be an array of tables ([[priors]]), not {type_name(raw)}")
    out = []
    for i, tab in enumerate(raw):
        key = join_key("priors", i)
        tab = ctx.table(tab, key)
        ptype = ctx.choice(ctx.require(tab, key, "type", f"one of {', '.join(PRIOR_TYPES)}"), join_key(key, "type"),
                           PRIOR_TYPES, "prior type")
        ctx.keys(tab, key, PRIOR_KEYS[ptype], f"a {ptype} prior")
        sigma = ctx.number(ctx.require(tab, key, "sigma"), join_key(key, "sigma"), minimum=MIN_PRIOR_SIGMA)
        if ptype == "value":
            qname = ctx.string(ctx.require(tab, key, "name"), join_key(key, "name"))
            vname = ctx.string(ctx.require(tab, key, "variable"), join_key(key, "variable"))
            var = _var_by_name(ctx, vname, join_key(key, "variable"), cameras, curves, points, quantity=qname,
                               primitives=primitives)
            if vname in (primitives or {}) and qname not in var.present_names:
                qname = qname.replace("_", " ")  # "down_radius" -> "down radius"
            value = ctx.number(ctx.require(tab, key, "value"), join_key(key, "value"))
            try:
                out.append(ValuePrior(var, qname, value, sigma))
            except ValueError as exc:
                raise ctx.error(join_key(key, "name"), str(exc)) from None
        else:
            a = _var_by_name(ctx, ctx.string(ctx.require(tab, key, "a"), join_key(key, "a")), join_key(key, "a"),
                             cameras, curves, points, primitives=primitives)
            b = _var_by_name(ctx, ctx.string(ctx.require(tab, key, "b"), join_key(key, "b")), join_key(key, "b"),
                             cameras, curves, points, primitives=primitives)
            if a is b:
                raise ctx.error(join_key(key, "b"), "a distance needs two different variables")
            d = ctx.number(ctx.require(tab, key, "distance"), join_key(key, "distance"), positive=True)
            try:
                out.append(DistancePrior(a, b, d, sigma))
            except ValueError as exc:
                raise ctx.error(key, str(exc)) from None
    return out


def components(ctx: ParseContext, ref: str, key: str, cameras, curves, points, primitives: dict | None = None) -> list:
    """The variables and components a reference ``NAME`` or ``NAME.PARAM`` (at key path ``key``) means:
    a list of (var, set of tangent names); a camera alone is its pose and its intrinsics."""
    primitives = primitives or {}
    name, _, comp = ref.partition(".")
    if name in primitives:
        from lp.scene.parts import expand_components

        v = primitives[name]
        return [(v, expand_components(ctx, [comp or "all"], key, v) if comp else set(v.tangent_names))]
    if name in cameras:
        cam = cameras[name]
        if not comp:
            return [(cam.pose, set(POSE_TANGENT)), (cam.intrinsics, set(INTRINSIC_NAMES))]
        if comp in POSE_TANGENT or comp in ALIASES["pose"]:
            return [(cam.pose, expand_names(ctx, [comp], key, "pose", POSE_TANGENT))]
        if comp in INTRINSIC_NAMES or comp in ALIASES["intrinsics"]:
            comps = expand_names(ctx, [comp], key, "intrinsics", INTRINSIC_NAMES)
            if cam.single_f and comps & {"fx", "fy"}:
                comps |= {"fx", "fy"}
            return [(cam.intrinsics, comps)]
        raise ctx.error(key, f"camera '{name}' has no parameter '{comp}'; known: pose, intrinsics, "
                             f"{', '.join(POSE_TANGENT + INTRINSIC_NAMES)}")
    if name in curves:
        e = curves[name]
        return [(e.var, expand_names(ctx, [comp or "all"], key, e.type, e.var.tangent_names))]
    if name in points:
        v = points[name]
        return [(v, expand_names(ctx, [comp or "all"], key, "point", v.tangent_names))]
    known = list(cameras) + list(curves) + list(points) + list(primitives)
    raise ctx.error(key, f"unknown name '{name}'; known: {', '.join(known)}")


def parse_fixed_equal(ctx: ParseContext, data: dict, cameras, curves, points,
                      primitives: dict | None = None) -> Section:
    """The top-level ``fixed`` list (``NAME`` or ``NAME.PARAM``) and ``equal`` pairs
    (``["a.radius", "b.radius"]``, additive parameters only) of ``data``: a Section with no entries
    whose ``fixed`` (variable -> tangent names) adds to the sections' own and whose ``equal`` holds
    the pairs."""
    fixed_sets, equal = {}, []
    for i, ref in enumerate(ctx.strings(data.get("fixed", []), "fixed")):
        for var, comps in components(ctx, ref, join_key("fixed", i), cameras, curves, points, primitives):
            fixed_sets.setdefault(var, set()).update(comps)
    raw = data.get("equal", [])
    if not isinstance(raw, list):
        raise ctx.error("equal", f"must be an array of pairs [\"a.radius\", \"b.radius\"], not {type_name(raw)}")
    for i, pair in enumerate(raw):
        key = join_key("equal", i)
        pair = ctx.strings(pair, key)
        if len(pair) != 2:
            raise ctx.error(key, f"must be a pair of two names, not {len(pair)}")
        sides = []
        for j, ref in enumerate(pair):
            k = join_key(key, j)
            if "." not in ref:
                raise ctx.error(k, f"name a single parameter as NAME.PARAM (e.g. '{ref}.radius')")
            comps = components(ctx, ref, k, cameras, curves, points, primitives)
            var, names = comps[0]
            if len(comps) != 1 or len(names) != 1:
                raise ctx.error(k, f"'{ref}' names several parameters; name one")
            (comp,) = names
            if var.additive[var.tangent_names.index(comp)] is None:
                additive = [n for n, a in zip(var.tangent_names, var.additive) if a is not None]
                raise ctx.error(k, f"'{comp}' of {var.label} is not an additive parameter and cannot be tied; "
                                   f"tieable: {', '.join(additive) or 'none'}")
            sides.append((var, comp))
        equal.append(tuple(sides))
    return Section(fixed=fixed_sets, equal=equal)


def problem_fixed(fixed_sets: dict) -> list:
    """Fixed components (variable -> set of tangent names) in the form :class:`lp.problem.Problem`
    takes: the variable alone when all its components are fixed, else ``(var, names)`` in tangent
    order; variables with nothing fixed are left out."""
    out = []
    for var, comps in fixed_sets.items():
        if not comps:
            continue
        if set(comps) >= set(var.tangent_names):
            out.append(var)
        else:
            out.append((var, tuple(n for n in var.tangent_names if n in comps)))
    return out

