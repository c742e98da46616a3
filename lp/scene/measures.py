"""``[measures.NAME]`` of a scene file: derived dimensions (:mod:`lp.primitives.measures`) declared
between the surfaces of the scene's parts.

A surface is named ``LEAF:SURFACE``: a primitive (leaf) of a ``[parts.NAME]`` and one of its
surfaces, e.g. ``"plate:top"``, ``"plate:+x"``, ``"bore:side"``, ``"ball:sphere"``; a leaf with one
surface (a sphere) may be named alone. Keys (docs/scene-format.md, "Measures"):

* ``kind``: distance, diameter, radius, spacing, position or angle;
* ``between = [A, B]`` (distance, spacing, angle), ``of = A`` (diameter, radius; position: the
  feature), ``datum = B`` (position: the datum plane);
* ``nominal`` (mm or deg) and ``tol`` (± a number, or ``[lower, upper]`` deviations) for pass/fail.
"""
from __future__ import annotations

from lp.primitives.measures import KINDS, Measure
from lp.scene.reading import join_key

__all__ = ["parse_measures", "MEASURE_KEYS"]

#: keys of one ``[measures.NAME]`` table
MEASURE_KEYS = ("kind", "between", "of", "datum", "nominal", "tol")


def _surface(ctx, ref: str, key: str, primitives: dict):
    leaf, sep, name = ref.partition(":")
    if leaf not in primitives:
        raise ctx.error(key, f"unknown primitive '{leaf}'; primitives: {', '.join(primitives) or 'none'}")
    var = primitives[leaf]
    surfaces = {s.name: s for s in var.surfaces()}
    if not sep:
        if len(surfaces) != 1:
            raise ctx.error(key, f"'{leaf}' has several surfaces ({', '.join(surfaces)}): name one as '{leaf}:SURFACE'")
        return next(iter(surfaces.values()))
    if name not in surfaces:
        raise ctx.error(key, f"'{leaf}' has no surface '{name}'; its surfaces: {', '.join(surfaces)}")
    return surfaces[name]


def parse_measures(ctx, data: dict, primitives: dict) -> list:
    """The :class:`lp.primitives.measures.Measure` list of ``data["measures"]`` (in file order), the
    surfaces resolved among ``primitives`` (leaf name -> solid variable). Raises
    :class:`lp.errors.InputError` (file, key, problem) for an unknown kind, key, primitive or
    surface, a wrong number of surfaces, a kind the surfaces do not support or a bad tolerance."""
    tab = ctx.table(data.get("measures", {}), "measures")
    out = []
    for name, m in tab.items():
        key = join_key("measures", name)
        m = ctx.table(m, key)
        ctx.keys(m, key, MEASURE_KEYS, "a measure")
        if "kind" not in m:
            raise ctx.error(join_key(key, "kind"), f"missing; kinds: {', '.join(KINDS)}")
        kind = ctx.string(m["kind"], join_key(key, "kind"))
        if kind not in KINDS:
            raise ctx.error(join_key(key, "kind"), f"unknown kind '{kind}'; kinds: {', '.join(KINDS)}")
        refs = []
        if kind in ("distance", "spacing", "angle"):
            if "between" not in m:
                raise ctx.error(join_key(key, "between"), f"missing: a {kind} is taken between two surfaces")
            names = ctx.strings(m["between"], join_key(key, "between"))
            if len(names) != 2:
                raise ctx.error(join_key(key, "between"), f"needs two surfaces, not {len(names)}")
            refs = [(n, join_key(key, "between")) for n in names]
            extra = [k for k in ("of", "datum") if k in m]
        elif kind in ("diameter", "radius"):
            if "of" not in m:
                raise ctx.error(join_key(key, "of"), f"missing: the surface whose {kind} is measured")
            refs = [(ctx.string(m["of"], join_key(key, "of")), join_key(key, "of"))]
            extra = [k for k in ("between", "datum") if k in m]
        else:  # position
            for k in ("of", "datum"):
                if k not in m:
                    raise ctx.error(join_key(key, k), "missing: a position is of a feature (of) from a datum plane (datum)")
            refs = [(ctx.string(m[k], join_key(key, k)), join_key(key, k)) for k in ("of", "datum")]
            extra = [k for k in ("between",) if k in m]
        if extra:
            raise ctx.error(join_key(key, extra[0]), f"not used by a {kind}")
        surfaces = tuple(_surface(ctx, r, k, primitives) for r, k in refs)
        nominal = ctx.number(m["nominal"], join_key(key, "nominal")) if "nominal" in m else None
        tol = None
        if "tol" in m:
            tkey = join_key(key, "tol")
            if nominal is None:
                raise ctx.error(tkey, "a tolerance needs a nominal value (nominal = ...)")
            if isinstance(m["tol"], list):
                if len(m["tol"]) != 2:
                    raise ctx.error(tkey, "must be a number (±) or [lower, upper] deviations")
                lo, hi = (ctx.number(v, tkey) for v in m["tol"])
                if lo > hi:
                    raise ctx.error(tkey, f"lower deviation {lo:g} is above the upper {hi:g}")
                tol = (lo, hi)
            else:
                tol = ctx.number(m["tol"], tkey, nonnegative=True)
        try:
            out.append(Measure(name, kind, surfaces, nominal, tol))
        except ValueError as exc:
            raise ctx.error(key, str(exc).split(": ", 1)[-1]) from None
    return out
