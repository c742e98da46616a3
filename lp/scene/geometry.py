"""The ``[curves.NAME]`` and ``[points.NAME]`` sections of a scene file (docs/scene-format.md):
lines and circles (initial and true values, fixed components, the parameter range simulated) and
3D points.
"""
from __future__ import annotations

import numpy as np

from lp.curves import CircleCurve, LineCurve
from lp.scene.model import CurveEntry
from lp.scene.reading import ParseContext, Section, expand_names, join_key
from lp.variables import CircleVar, LineVar, Point3Var, Values

__all__ = ["CURVE_TYPES", "CURVE_KEYS", "CURVE_VALUE_KEYS", "DEFAULT_LINE_HALF_RANGE", "parse_curves",
           "parse_points"]

#: ``type`` values of ``[curves.NAME]``.
CURVE_TYPES = ("circle", "line")
#: keys of a curve's ``initial`` / ``true`` table, per type.
CURVE_VALUE_KEYS = {"line": ("point", "direction"), "circle": ("center", "normal", "radius")}
#: keys of ``[curves.NAME]``, per type.
CURVE_KEYS = {"line": ("type", "initial", "true", "fixed", "length", "t_range"),
              "circle": ("type", "initial", "true", "fixed", "t_range_deg")}
#: half the simulated parameter range of a line without ``length`` or ``t_range`` (mm).
DEFAULT_LINE_HALF_RANGE = 50.0


def _curve_value(ctx: ParseContext, ctype: str, tab, key: str) -> np.ndarray:
    tab = ctx.table(tab, key)
    names = CURVE_VALUE_KEYS[ctype]
    ctx.keys(tab, key, names, f"a {ctype}")
    if ctype == "line":
        C = ctx.vector(ctx.require(tab, key, "point"), join_key(key, "point"))
        d = ctx.vector(ctx.require(tab, key, "direction"), join_key(key, "direction"), nonzero=True)
        return LineVar.value_from(C, d)
    c = ctx.vector(ctx.require(tab, key, "center"), join_key(key, "center"))
    n = ctx.vector(ctx.require(tab, key, "normal"), join_key(key, "normal"), nonzero=True)
    r = ctx.number(ctx.require(tab, key, "radius"), join_key(key, "radius"), positive=True)
    return CircleVar.value_from(c, n, r)


def parse_curves(ctx: ParseContext, data: dict, need_truth: bool) -> Section:
    """The ``[curves.NAME]`` tables of ``data``: a Section of :class:`lp.scene.model.CurveEntry` by name
    (file order) with the initial and true values of their LineVar / CircleVar and their fixed
    components. ``need_truth`` (a ``[simulate]`` block): a curve without ``true`` is an error."""
    out, initial, true, fixed_sets = {}, Values(), Values(), {}
    tab_all = ctx.table(data.get("curves", {}), "curves")
    for name, tab in tab_all.items():
        key = join_key("curves", name)
        tab = ctx.table(tab, key)
        ctype = ctx.choice(ctx.require(tab, key, "type", f"one of {', '.join(CURVE_TYPES)}"), join_key(key, "type"),
                           CURVE_TYPES, "curve type")
        ctx.keys(tab, key, CURVE_KEYS[ctype], f"a {ctype}")
        var = LineVar(name) if ctype == "line" else CircleVar(name)
        initial.set(var, _curve_value(ctx, ctype, ctx.require(tab, key, "initial"), join_key(key, "initial")))
        if "true" in tab:
            true.set(var, _curve_value(ctx, ctype, tab["true"], join_key(key, "true")))
        elif need_truth:
            raise ctx.error(join_key(key, "true"), "missing (the [simulate] block draws points from the true values)")
        fixed = ctx.strings(tab.get("fixed", []), join_key(key, "fixed"))
        fixed_sets[var] = expand_names(ctx, fixed, join_key(key, "fixed"), ctype, var.tangent_names)
        if ctype == "line":
            curve = LineCurve(var)
            if "t_range" in tab:
                t_range = tuple(ctx.vector(tab["t_range"], join_key(key, "t_range"), n=2))
                if "length" in tab:
                    ctx.number(tab["length"], join_key(key, "length"), positive=True)
            elif "length" in tab:
                half = 0.5 * ctx.number(tab["length"], join_key(key, "length"), positive=True)
                t_range = (-half, half)
            else:
                t_range = (-DEFAULT_LINE_HALF_RANGE, DEFAULT_LINE_HALF_RANGE)
        else:
            curve = CircleCurve(var)
            t_range = (0.0, 2 * np.pi)
            if "t_range_deg" in tab:
                t_range = tuple(np.radians(ctx.vector(tab["t_range_deg"], join_key(key, "t_range_deg"), n=2)))
        if not t_range[1] > t_range[0]:
            rk = "t_range" if ctype == "line" else "t_range_deg"
            raise ctx.error(join_key(key, rk), "must be [low, high] with low < high")
        out[name] = CurveEntry(name, ctype, var, curve, t_range)
    return Section(out, initial, true, fixed_sets)


def parse_points(ctx: ParseContext, data: dict) -> Section:
    """The ``[points.NAME]`` tables of ``data``: a Section of Point3Var by name (file order) with their
    initial and true values and fixed components."""
    out, initial, true, fixed_sets = {}, Values(), Values(), {}
    for name, tab in ctx.table(data.get("points", {}), "points").items():
        key = join_key("points", name)
        tab = ctx.table(tab, key)
        ctx.keys(tab, key, ("initial", "true", "fixed"), "a point")
        var = Point3Var(name)
        initial.set(var, ctx.vector(ctx.require(tab, key, "initial"), join_key(key, "initial")))
        if "true" in tab:
            true.set(var, ctx.vector(tab["true"], join_key(key, "true")))
        fixed = ctx.strings(tab.get("fixed", []), join_key(key, "fixed"))
        fixed_sets[var] = expand_names(ctx, fixed, join_key(key, "fixed"), "point", var.tangent_names)
        out[name] = var
    return Section(out, initial, true, fixed_sets)

