"""The ``[[observations]]`` and ``[simulate]`` sections of a scene file (docs/scene-format.md):
observation sets read from CSV files or inline rows, or drawn from the true values.
"""
from __future__ import annotations

import difflib

import numpy as np

from lp.errors import InputError
from lp.observations import ControlPoints, CurvePoints, ImagedPoints, TiePoints
from lp.scene.model import SimulateOptions
from lp.scene.reading import MAX_IMAGE_SIZE_PX, ParseContext, join_key, read_csv_table, type_name
from lp.sim.curves import sample_curve
from lp.variables import Values

__all__ = ["OBSERVATION_TYPES", "OBS_KEYS", "CSV_COLUMNS", "SIMULATE_KEYS", "DEFAULT_SIGMA_PX",
           "parse_observations", "parse_simulate"]

#: ``type`` values of ``[[observations]]``.
OBSERVATION_TYPES = ("control_points", "curve_points", "imaged_point", "tie_points")
#: columns of an observation CSV file (or inline row), per type.
CSV_COLUMNS = {"curve_points": ("u", "v"), "control_points": ("X", "Y", "Z", "u", "v"),
               "tie_points": ("point", "camera", "u", "v")}
#: keys of ``[[observations]]``, per type.
OBS_KEYS = {
    "curve_points": ("type", "camera", "curve", "part", "edge", "file", "rows", "sigma", "label"),
    "control_points": ("type", "camera", "file", "rows", "sigma", "label"),
    "tie_points": ("type", "file", "rows", "sigma", "label"),
    "imaged_point": ("type", "camera", "point", "u", "v", "sigma", "label"),
}
#: keys of ``[simulate]``.
SIMULATE_KEYS = ("seed", "sigma_px", "points_per_curve", "cameras", "curves", "parts", "spacing_px", "margin_px")
#: physical ranges (px) of the image-measurement σ (of observations and of ``[simulate]``), of
#: ``simulate.spacing_px`` (the smallest; the largest is MAX_IMAGE_SIZE_PX) and the most
#: ``simulate.points_per_curve``; a value outside one raises InputError.
MIN_SIGMA_PX, MAX_SIGMA_PX = 1e-6, 1e3
MIN_SPACING_PX = 0.01
MAX_POINTS_PER_CURVE = 1_000_000
#: σ (px) of an observation set without ``sigma``.
DEFAULT_SIGMA_PX = 1.0


def _ref(ctx: ParseContext, tab: dict, key: str, name: str, pool: dict, what: str):
    ref = ctx.string(ctx.require(tab, key, name), join_key(key, name))
    if ref not in pool:
        known = ", ".join(pool) if pool else "none defined"
        raise ctx.error(join_key(key, name), f"unknown {what} '{ref}'; {what}s: {known}")
    return ref, pool[ref]


def _rows(ctx: ParseContext, tab: dict, key: str, columns: tuple, text_columns: tuple = ()):
    """Columns of an observation set from ``file`` (CSV) or inline ``rows``; plus a where-function."""
    if "file" in tab and "rows" in tab:
        raise ctx.error(join_key(key, "rows"), "give either file or rows, not both")
    if "file" in tab:
        fkey = join_key(key, "file")
        fname = ctx.string(tab["file"], fkey)
        fpath = ctx.resolve(fname, fkey)
        if not fpath.exists():
            raise ctx.error(fkey, f"file not found: {fpath}")
        data, lines = read_csv_table(fpath, columns, text_columns)
        return data, (lambda i, c=None: (fpath, f"line {lines[i]}" + (f", column '{c}'" if c else "")))
    if "rows" not in tab:
        raise ctx.error(join_key(key, "file"), f"missing (give a CSV file with header {','.join(columns)}, or rows)")
    rkey = join_key(key, "rows")
    rows = tab["rows"]
    if not isinstance(rows, list):
        raise ctx.error(rkey, f"must be an array of rows [{', '.join(columns)}], not {type_name(rows)}")
    if not rows:
        raise ctx.error(rkey, "is empty: an observation set needs at least one row")
    data = {c: [] for c in columns}
    for i, row in enumerate(rows):
        k = join_key(rkey, i)
        if not isinstance(row, list) or len(row) != len(columns):
            raise ctx.error(k, f"must be an array [{', '.join(columns)}]")
        for j, (c, x) in enumerate(zip(columns, row)):
            data[c].append(ctx.string(x, join_key(k, j)) if c in text_columns else ctx.number(x, join_key(k, j)))
    return data, (lambda i, c=None: (ctx.path, join_key(rkey, i) + (f"[{columns.index(c)}]" if c else "")))


def _sigma(ctx: ParseContext, tab: dict, key: str, data: dict | None = None, where=None):
    s = ctx.number(tab["sigma"], join_key(key, "sigma"), minimum=MIN_SIGMA_PX,
                   maximum=MAX_SIGMA_PX) if "sigma" in tab else DEFAULT_SIGMA_PX
    if data is not None and "sigma" in data:
        col = np.asarray(data["sigma"], float)
        for i, x in enumerate(col):
            if not x > 0:
                path, k = where(i, "sigma")
                raise InputError(path, k, f"sigma must be positive, not {x:g}")
            if not MIN_SIGMA_PX <= x <= MAX_SIGMA_PX:
                path, k = where(i, "sigma")
                raise InputError(path, k, f"sigma {x:g} is out of range; {MIN_SIGMA_PX:g} to {MAX_SIGMA_PX:g} px is accepted")
        return col
    return s


def _part_edge(ctx: ParseContext, tab: dict, key: str, parts: dict):
    """(label, curve) of a ``curve_points`` set on a part's edge (``part`` and ``edge`` keys)."""
    from lp.scene.parts import part_curve

    if "curve" in tab:
        raise ctx.error(join_key(key, "curve"), "give either curve or part and edge, not both")
    pname, entry = _ref(ctx, tab, key, "part", parts, "part")
    ekey = join_key(key, "edge")
    label = ctx.string(ctx.require(tab, key, "edge", f"the label of an edge or outline of part '{pname}'"), ekey)
    try:
        return label, part_curve(entry, label)
    except KeyError:
        close = difflib.get_close_matches(label, list(entry.edges), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise ctx.error(ekey, f"part '{pname}' has no edge or outline '{label}'{hint}; "
                              f"known: {', '.join(entry.edges)}") from None


def parse_observations(ctx: ParseContext, data: dict, cameras: dict, curves: dict, points: dict,
                       parts: dict | None = None) -> list:
    """The ``[[observations]]`` of ``data`` as lp.observations objects (CurvePoints, ControlPoints,
    TiePoints, ImagedPoints) on the entries read before: ``cameras`` (CameraEntry), ``curves``
    (CurveEntry), ``points`` (Point3Var) and ``parts`` (lp.scene.parts.PartEntry), by name. Rows come
    from a CSV ``file`` or inline ``rows``; σ from the ``sigma`` key or column (default 1 px)."""
    raw = data.get("observations", [])
    if not isinstance(raw, list):
        raise ctx.error("observations", f"must be an array of tables ([[observations]]), not {type_name(raw)}")
    views = {n: c.view for n, c in cameras.items()}
    out = []
    for i, tab in enumerate(raw):
        key = join_key("observations", i)
        tab = ctx.table(tab, key)
        otype = ctx.choice(ctx.require(tab, key, "type", f"one of {', '.join(OBSERVATION_TYPES)}"),
                           join_key(key, "type"), OBSERVATION_TYPES, "observation type")
        ctx.keys(tab, key, OBS_KEYS[otype], f"{otype} observations")
        label = ctx.string(tab["label"], join_key(key, "label")) if "label" in tab else ""
        try:
            if otype == "curve_points":
                cname, view = _ref(ctx, tab, key, "camera", views, "camera")
                if "part" in tab or "edge" in tab:
                    if "part" not in tab:
                        raise ctx.error(join_key(key, "part"), "missing (an edge belongs to a part)")
                    elabel, curve = _part_edge(ctx, tab, key, parts or {})
                    label = label or f"{tab['part']} {elabel} in {cname}"
                else:
                    kname, entry = _ref(ctx, tab, key, "curve", curves, "curve")
                    curve = entry.curve
                cols, where = _rows(ctx, tab, key, CSV_COLUMNS[otype])
                q = np.column_stack([cols["u"], cols["v"]])
                out.append(CurvePoints(view, curve, q, _sigma(ctx, tab, key, cols, where), label=label))
            elif otype == "control_points":
                cname, view = _ref(ctx, tab, key, "camera", views, "camera")
                cols, where = _rows(ctx, tab, key, CSV_COLUMNS[otype])
                P = np.column_stack([cols["X"], cols["Y"], cols["Z"]])
                q = np.column_stack([cols["u"], cols["v"]])
                out.append(ControlPoints(view, P, q, _sigma(ctx, tab, key, cols, where),
                                         label=label or f"control points in {cname}"))
            elif otype == "tie_points":
                cols, where = _rows(ctx, tab, key, CSV_COLUMNS[otype], text_columns=("point", "camera"))
                row_views, index, names = [], [], {}
                for r, (pname, cname) in enumerate(zip(cols["point"], cols["camera"])):
                    if cname not in views:
                        path, k = where(r, "camera")
                        raise InputError(path, k, f"unknown camera '{cname}'; cameras: {', '.join(views)}")
                    row_views.append(views[cname])
                    index.append(names.setdefault(pname, len(names)))
                q = np.column_stack([cols["u"], cols["v"]])
                seen = {}
                for r, (p, v) in enumerate(zip(index, row_views)):
                    if (p, v) in seen:
                        path, k = where(r, "camera")
                        raise InputError(path, k, f"tie point '{cols['point'][r]}' appears twice in camera "
                                                  f"'{v.name}' (first at row {seen[(p, v)] + 1})")
                    seen[(p, v)] = r
                counts = np.bincount(index, minlength=len(names))
                for pname, j in names.items():
                    if counts[j] < 2:
                        path, k = where(index.index(j), "point")
                        raise InputError(path, k, f"tie point '{pname}' is seen in {counts[j]} image; at least 2 are needed")
                out.append(TiePoints(row_views, index, q, _sigma(ctx, tab, key, cols, where),
                                     label=label or "tie points"))
            else:  # imaged_point
                cname, view = _ref(ctx, tab, key, "camera", views, "camera")
                pname, var = _ref(ctx, tab, key, "point", points, "point")
                u = ctx.number(ctx.require(tab, key, "u"), join_key(key, "u"))
                v = ctx.number(ctx.require(tab, key, "v"), join_key(key, "v"))
                out.append(ImagedPoints(view, var, [[u, v]], _sigma(ctx, tab, key),
                                        label=label or f"point '{pname}' in {cname}"))
        except ValueError as exc:  # a constructor's own check
            raise ctx.error(key, str(exc)) from None
    return out


def parse_simulate(ctx: ParseContext, tab, cameras: dict, curves: dict, true: Values, parts: dict | None = None):
    """The ``[simulate]`` table ``tab``: ``(SimulateOptions, observations)``, the CurvePoints drawn from
    the ``true`` values of the selected curves (:func:`lp.sim.curves.sample_curve`) and parts
    (:func:`lp.scene.parts.simulate_parts`) in the selected cameras, from ``default_rng(seed)``.
    A curve or part no simulated point of which falls in any image raises InputError."""
    key = "simulate"
    parts = parts or {}
    tab = ctx.table(tab, key)
    ctx.keys(tab, key, SIMULATE_KEYS, "[simulate]")
    opt = SimulateOptions()
    if "seed" in tab:
        opt.seed = ctx.integer(tab["seed"], "simulate.seed", minimum=0)
    if "sigma_px" in tab:  # 0: noise-free points, weighted with σ = 1 px
        opt.sigma_px = ctx.number(tab["sigma_px"], "simulate.sigma_px", nonnegative=True,
                                  maximum=MAX_SIGMA_PX)
        if 0.0 < opt.sigma_px < MIN_SIGMA_PX:
            raise ctx.error("simulate.sigma_px", f"must be 0 (noise-free) or at least {MIN_SIGMA_PX:g} px, "
                                                 f"not {opt.sigma_px:g}")
    if "spacing_px" in tab:
        opt.spacing_px = ctx.number(tab["spacing_px"], "simulate.spacing_px", minimum=MIN_SPACING_PX,
                                    maximum=MAX_IMAGE_SIZE_PX)
    if "points_per_curve" in tab:
        opt.points_per_curve = ctx.integer(tab["points_per_curve"], "simulate.points_per_curve", minimum=1,
                                          maximum=MAX_POINTS_PER_CURVE)
    if "margin_px" in tab:
        opt.margin_px = ctx.number(tab["margin_px"], "simulate.margin_px", nonnegative=True,
                                   maximum=MAX_IMAGE_SIZE_PX)
    for name, pool in (("cameras", cameras), ("curves", curves), ("parts", parts)):
        if name in tab:
            sel = ctx.strings(tab[name], f"simulate.{name}")
            for j, s in enumerate(sel):
                if s not in pool:
                    what = name[:-1]
                    raise ctx.error(f"simulate.{name}[{j}]", f"unknown {what} '{s}'; {what}s: {', '.join(pool) or 'none'}")
            setattr(opt, name, tuple(sel))
        else:
            setattr(opt, name, tuple(pool))
    if not opt.curves and not opt.parts:
        raise ctx.error("simulate", "there are no curves or parts to simulate (add [curves.NAME] with true "
                                    "values or [parts.NAME])")
    rng = np.random.default_rng(opt.seed)
    obs = []
    for kname in opt.curves:
        entry = curves[kname]
        values = [true[v] for v in entry.curve.vars]
        n_total = 0
        for cname in opt.cameras:
            view = cameras[cname].view
            cam = view.camera(true, name=cname)
            q, _ = sample_curve(cam, entry.curve, values, opt.points_per_curve, opt.sigma_px, rng,
                                t_range=entry.t_range, margin_px=opt.margin_px)
            if len(q):
                obs.append(CurvePoints(view, entry.curve, q, opt.sigma_px if opt.sigma_px > 0 else 1.0))
                n_total += len(q)
        if n_total == 0:
            raise ctx.error(join_key("curves", kname), "no simulated point of this curve falls in any image "
                                                    "(in front of the cameras and inside width x height)")
    if opt.parts:
        from lp.scene.parts import simulate_parts

        obs += simulate_parts(ctx, parts, opt.parts, cameras, opt.cameras, true, opt.spacing_px, opt.sigma_px,
                              opt.margin_px, rng)
    return opt, obs

