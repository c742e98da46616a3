"""GR → GM on files: reading the views of ``lp vss reconstruct``, refining GR's start by the adjustment,
and the result as plain data (docs/vss.md, "Command line and Python API").

- :func:`read_view` reads one image's camera file (the scene-file camera format, docs/scene-format.md,
  with exactly one camera) and its segments CSV (:func:`lp.vss.segments.read_segments`), checking the
  edge numbers against the model;
- :func:`adjust_reconstruction` adjusts the model's polyhedron (dimensions and pose; cameras fixed)
  to the segments' endpoints as points on the edges' lines (one latent t each), from GR's fitted
  start (:class:`lp.vss.reconstruct.Reconstruction`), with Levenberg–Marquardt;
- :func:`pose_dict` and :func:`result_dict` give the pose and everything GR found (vertices,
  dimensions, pose, what GR could not derive, the contradiction, the trace) as a JSON-ready dict.
"""
from __future__ import annotations

import math

import numpy as np

from lp.errors import InputError
from lp.vss.reconstruct import View

__all__ = ["read_view", "adjust_reconstruction", "pose_dict", "result_dict", "contradiction_dict", "trace_entry",
           "trace_lines", "summary_text", "html_page"]


def read_view(camera_path, segments_path, n_edges: int, sigma_px: float = 1.0) -> View:
    """The :class:`lp.vss.reconstruct.View` of one image: the single camera of ``camera_path`` (at its
    stated values) and the segments of ``segments_path`` (σ ``sigma_px`` px where a row gives none).

    Raises :class:`lp.errors.InputError` naming the file: a missing or bad camera file, a camera file
    with no or several cameras, a bad segments file, an edge number above ``n_edges``, a ``sigma_px``
    that is not a positive finite number."""
    from lp.scene import load_cameras
    from lp.vss.segments import check_edges, read_segments

    if not (isinstance(sigma_px, (int, float)) and math.isfinite(sigma_px) and sigma_px > 0):
        raise InputError(None, "--sigma", f"{sigma_px!r} is not a positive σ (px)")
    cams = load_cameras(camera_path).cameras("initial")
    if len(cams) != 1:
        raise InputError(camera_path, "cameras",
                         f"{len(cams)} cameras ({', '.join(cams)}); give one camera per camera file")
    segments = read_segments(segments_path)
    check_edges(segments, n_edges)
    return View(next(iter(cams.values())), tuple(segments), float(sigma_px))


def adjust_reconstruction(reconstruction, views, options=None, scale_by_sigma0: bool = True):
    """Adjust the polyhedron of ``reconstruction`` (an :class:`lp.vss.reconstruct.Reconstruction`
    with a start) to the segment endpoints of ``views`` (the :class:`View` s GR used), cameras fixed.

    Each endpoint is a point on its model edge's line with σ the segment's own or the view's
    ``sigma_px``; the unknowns are the dimensions and the pose of ``reconstruction.poly``, starting
    from ``reconstruction.start.value``. ``options``: :class:`lp.problem.SolveOptions` (default
    Levenberg–Marquardt, at most 100 iterations). Returns ``(solution, report)``
    (:class:`lp.solution.Solution`, its :class:`lp.report.Report`, σ's a posteriori unless
    ``scale_by_sigma0`` is False). Raises
    ValueError when there is no start, the ProblemError of an ill-posed adjustment otherwise."""
    from lp.primitives.polyhedra import PolyEdgePoints
    from lp.problem import Problem, SolveOptions
    from lp.sim.curves import camera_variables

    if reconstruction.start is None:
        raise ValueError(f"no start for the adjustment: {reconstruction.problem}")
    poly = reconstruction.poly
    obs_views, values = camera_variables([v.camera for v in views])
    observations, fixed = [], []
    for k, (view, ov) in enumerate(zip(views, obs_views)):
        edges, q, sigma = [], [], []
        for s in view.segments:
            sig = view.sigma_px if getattr(s, "sigma", None) is None else float(s.sigma)
            for p in (s.q1, s.q2):
                edges.append(int(s.edge) - 1)
                q.append(np.asarray(p, float))
                sigma.append(sig)
        observations.append(PolyEdgePoints(ov, poly, np.array(edges), np.array(q), np.array(sigma),
                                           label=f"segment endpoints, image {k + 1}"))
        fixed += [ov.intrinsics, ov.pose]
    values = values.copy()
    values[poly] = np.asarray(reconstruction.start.value, float)
    problem = Problem(observations, fixed=fixed)
    solution = problem.analyze().solve(values, options or SolveOptions(method="lm", max_iterations=100))
    return solution, solution.report(scale_by_sigma0=scale_by_sigma0)


def _vec(x) -> list:
    return [float(v) for v in np.asarray(x, float).reshape(-1)]


def pose_dict(poly, value) -> dict:
    """The pose of a polyhedron value: ``R_world_obj`` (3 × 3 rows), ``t_world_obj`` (mm), the
    ``heading_deg`` (rotation of the object's x axis about the world z axis) and ``tilt_deg`` (angle
    of the object's z axis from the world z axis)."""
    R, t, _ = poly.split(value)
    return {"R_world_obj": [_vec(r) for r in R], "t_world_obj": _vec(t),
            "heading_deg": float(math.degrees(math.atan2(R[1, 0], R[0, 0]))),
            "tilt_deg": float(math.degrees(math.acos(max(-1.0, min(1.0, R[2, 2])))))}


def contradiction_dict(c) -> dict | None:
    """The contradiction that stopped GR as a dict (``message``, ``rule``, ``facts``, ``relation``,
    ``quantity``, ``value``, ``threshold``, ``detail``), None for None."""
    if c is None:
        return None
    rel = c.relation
    return {"message": str(c), "rule": c.rule, "facts": list(c.facts),
            "relation": None if rel is None else {"kind": rel.kind, "args": list(rel.args), "low": rel.low,
                                                  "high": rel.high},
            "quantity": c.quantity, "value": c.value, "threshold": c.threshold, "detail": c.detail}


def trace_entry(gr, step) -> dict:
    """One trace step of a GR result as a dict: the new fact's ``id``, ``kind``, 1-based ``element``,
    ``p`` and ``d`` (lists or None), the ``rule`` and its ``inputs`` (fact ids)."""
    f = gr.facts[step.output]
    return {"id": f.id, "rule": step.rule, "inputs": list(step.inputs), "kind": f.kind, "element": f.element,
            "p": None if f.p is None else _vec(f.p), "d": None if f.d is None else _vec(f.d)}


def trace_lines(gr) -> list:
    """The trace as text lines, one per fact: ``id  rule(inputs) -> kind element  p=(...) d=(...)``."""
    out = []
    for st in gr.trace:
        e = trace_entry(gr, st)
        src = st.rule if not st.inputs else f"{st.rule}({', '.join(str(i) for i in st.inputs)})"
        vals = "".join(f"  {k}=({', '.join(f'{x:.6g}' for x in e[k])})" for k in ("p", "d") if e[k] is not None)
        out.append(f"{e['id']:4d}  {src} -> {e['kind']} {e['element']}{vals}")
    return out


def result_dict(model, reconstruction, report=None, trace: bool = True) -> dict:
    """Everything :func:`lp.vss.reconstruct.reconstruct_views` found, JSON-ready: ``type``; ``ok``;
    ``problem`` (why there is no start, or None); GR's ``vertices`` {"1": [x, y, z]} (world mm);
    ``unknown`` (what GR could not derive: vertices, edges, directions, faces); ``contradiction``
    (:func:`contradiction_dict`); the fit's ``dimensions`` {name: mm}, ``pose`` (:func:`pose_dict`),
    ``fit_rms_mm``, ``undetermined`` (dimensions no GR vertex fixes) — None without a start;
    ``trace`` (one {id, rule, inputs, output, fact} per fact, when ``trace``); ``adjustment``: the
    report's dict (:meth:`lp.report.Report.to_dict`, docs/report-json.md) when ``report`` is given."""
    gr, start, poly = reconstruction.gr, reconstruction.start, reconstruction.poly
    u = gr.unknown
    out = {
        "type": model.name,
        "ok": reconstruction.ok,
        "problem": reconstruction.problem,
        "vertices": {str(v): _vec(p) for v, p in sorted(gr.vertices.items())},
        "unknown": {"vertices": list(u.vertices), "edges": list(u.edges), "directions": list(u.directions),
                    "faces": list(u.faces)},
        "contradiction": contradiction_dict(gr.contradiction),
        "dimensions": None, "pose": None, "fit_rms_mm": None, "undetermined": None,
    }
    if start is not None:
        _, _, dims = poly.split(start.value)
        out["dimensions"] = {n: float(d) for n, d in zip(poly.model.dim_names, dims)}
        out["pose"] = pose_dict(poly, start.value)
        out["fit_rms_mm"] = float(start.rms_mm)
        out["undetermined"] = list(start.undetermined)
    if trace:
        out["trace"] = [trace_entry(gr, s) for s in gr.trace]
    if report is not None:
        out["adjustment"] = report.to_dict()
    return out


def _r6(x) -> float:
    """``x`` rounded to 6 decimals without a negative zero (for the printed tables)."""
    return round(float(x), 6) + 0.0


def summary_text(model, reconstruction) -> str:
    """What GR found, as the text ``lp vss reconstruct`` prints: the contradiction first (when GR
    stopped on one), GR's vertices (world mm), the fitted dimensions and pose, what GR could not
    derive, and why there is no start (when there is none)."""
    gr, start, poly = reconstruction.gr, reconstruction.start, reconstruction.poly
    L = []
    if gr.contradiction is not None:
        L.append(f"NOT TRUSTWORTHY: {gr.contradiction}")
        L.append("")
    n_img = sum(1 for s in gr.trace if s.rule == "image")
    L.append(f"GR of a {model.name} (type {model.type_nr}): {len(gr.vertices)} of {model.n_vertices} vertices, "
             f"{len(gr.facts)} facts ({n_img} interpretation planes)")
    if gr.vertices:
        L.append("  vertex            X (mm)          Y (mm)          Z (mm)")
        for v, p in sorted(gr.vertices.items()):
            L.append(f"  v{v:<4d} {_r6(p[0]):15.6f} {_r6(p[1]):15.6f} {_r6(p[2]):15.6f}")
    u = gr.unknown
    missing = [f"{k} {', '.join(map(str, xs))}" for k, xs in
               (("vertices", u.vertices), ("edges", u.edges), ("edge directions", u.directions),
                ("faces", u.faces)) if xs]
    L.append("not derived: " + ("; ".join(missing) if missing else "nothing (every vertex, edge and face)"))
    if start is not None:
        d = poly.split(start.value)[2]
        L.append(f"fit of the {poly.pose}-pose polyhedron to GR's vertices (rms {start.rms_mm:.3g} mm):")
        for n, x in zip(poly.model.dim_names, d):
            note = " (not fixed by GR's vertices: design value)" if n in start.undetermined else ""
            L.append(f"  {n:<12s} {x:15.6f} mm{note}")
        pd = pose_dict(poly, start.value)
        t = pd["t_world_obj"]
        L.append(f"  position     ({_r6(t[0]):.6f}, {_r6(t[1]):.6f}, {_r6(t[2]):.6f}) mm, heading "
                 f"{_r6(pd['heading_deg']):.6f} deg, tilt {_r6(pd['tilt_deg']):.6f} deg")
    elif reconstruction.problem and gr.contradiction is None:
        L.append(f"no start for the adjustment: {reconstruction.problem}")
    return "\n".join(L) + "\n"


def html_page(model, reconstruction, report=None, trace_table: str | None = None) -> str:
    """A self-contained HTML page of a reconstruction: :func:`summary_text` (and ``trace_table``, the
    Table 2 text, when given) as preformatted text, followed by the adjustment's report page
    (:meth:`lp.report.Report.to_html`) when ``report`` is given."""
    import html

    e = html.escape
    block = f"<h1>GR of a {e(model.name)}</h1>\n<pre>{e(summary_text(model, reconstruction))}</pre>\n"
    if trace_table:
        block += f"<h2>Trace (Table 2)</h2>\n<pre>{e(trace_table)}</pre>\n"
    if report is None:
        return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>GR of a {e(model.name)}</title>"
                f"</head><body>\n{block}</body></html>\n")
    page = report.to_html()
    i = page.find("<body>")
    return page[:i + 6] + "\n" + block + "<h1>Adjustment from GR's start</h1>\n" + page[i + 6:]
