"""Comparison runs in the form of seed 002's Tables 1-3: every method on the same data, one row each.

Columns (per method, first view): the rotation angles φ, ω, κ of seed 002 (radians, the unit in which the
seed's printed numbers are consistent; degrees in the JSON too), the position ``t1, t2, t3`` = the
projection centre ``C_world`` (mm), the interior orientation ``u0, v0, f`` (px; ``f = (fx + fy)/2``),
the radial ``k1`` (OpenCV's, dimensionless) and the reprojection RMS (px, as OpenCV's ``calibrateCamera``
defines it: ``sqrt(mean over control points of |e|²)``). With simulated data the true values and every method's errors (method − truth) follow.
"""
from __future__ import annotations

import html
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lp.calibration.common import single_threaded, CalibrationError, CalibrationResult, point_rms
from lp.calibration.data import CalibrationData

__all__ = [
    "compare", "run_method", "METHODS", "Comparison",
]

METHODS = ("lines", "dlt", "tsai", "zhang", "yakimovsky")

#: row labels, as in the seed's tables.
LABELS = {"lines": "Our method (lines)", "dlt": "DLT", "tsai": "Tsai", "zhang": "Zhang", "yakimovsky": "Yakimov."}

#: (key, header, unit, format)
COLUMNS = (
    ("phi", "φ", "rad", "{:+.4f}"), ("omega", "ω", "rad", "{:+.4f}"), ("kappa", "κ", "rad", "{:+.4f}"),
    ("t1", "t1", "mm", "{:.3f}"), ("t2", "t2", "mm", "{:.3f}"), ("t3", "t3", "mm", "{:.3f}"),
    ("u0", "u0", "px", "{:.2f}"), ("v0", "v0", "px", "{:.2f}"), ("f", "f", "px", "{:.2f}"),
    ("k1", "k1", "", "{:+.5f}"), ("rms_px", "RMS", "px", "{:.3f}"),
)


@single_threaded
def run_method(method: str, data: CalibrationData, model=None, equal_f: bool = False, line_terms=None,
               use_lines: bool = True, scale_by_sigma0: bool = True, ml: bool = False,
               fix_principal_point: bool = False) -> CalibrationResult:
    """Run one method on ``data`` and, when ``model`` is not None, refine it by the core's adjustment with
    those terms free (Zhang's own refinement takes ``model`` as its terms instead of refining twice).

    ``line_terms``: the plumb-line terms of the line method (default the seed's k1, p1, p2). ``ml``
    (lines only): follow the linear method by its maximum-likelihood refinement
    (:func:`lp.calibration.vanishing.calibrate_lines_ml`, with the ``model`` terms when given, else the
    plumb-line's; ``fix_principal_point`` holds the principal point at the image centre); a ``model``
    with control points or known 3D lines then still refines on those.
    """
    from lp.calibration.dlt import calibrate_dlt
    from lp.calibration.lines import SEED_TERMS, calibrate_lines
    from lp.calibration.refine import parse_model, refine_result
    from lp.calibration.tsai import calibrate_tsai
    from lp.calibration.yakimovsky import calibrate_yakimovsky
    from lp.calibration.zhang import calibrate_zhang

    terms = None if model is None else parse_model(model)
    lterms = SEED_TERMS if line_terms is None else parse_model(line_terms)
    if fix_principal_point and not (method == "lines" and ml):
        raise CalibrationError("--fix-principal-point: only the line method's maximum-likelihood refinement "
                               "holds the principal point")
    if method == "lines" and ml:
        from lp.calibration.vanishing import calibrate_lines_ml

        res = calibrate_lines_ml(data, lterms if terms is None else terms, fix_principal_point,
                                 scale_by_sigma0=scale_by_sigma0)
        if terms is None or not (data.points or data.known_lines):
            return res
        return refine_result(res, data, terms, equal_f, use_lines, scale_by_sigma0)
    if method == "lines":
        res = calibrate_lines(data, terms=lterms)
    elif method == "dlt":
        res = calibrate_dlt(data)
    elif method == "tsai":
        res = calibrate_tsai(data)
    elif method == "yakimovsky":
        res = calibrate_yakimovsky(data)
    elif method == "zhang":
        from lp.calibration.refine import line_points_of

        lines = line_points_of(data, list(data.points)) if (terms is not None and use_lines) else None
        return calibrate_zhang(data, terms=("k1", "k2") if terms is None else terms, equal_f=equal_f,
                               line_points=lines)
    else:
        raise CalibrationError(f"unknown method '{method}'; expected one of {', '.join(METHODS)}")
    if terms is not None:
        if not data.points and not data.known_lines:
            raise CalibrationError("--model: the refinement needs control points (--points) or known 3D lines")
        res = refine_result(res, data, terms, equal_f, use_lines, scale_by_sigma0)
    return res


def control_rms(result: CalibrationResult, data: CalibrationData) -> float | None:
    """OpenCV's RMS (px, :func:`lp.calibration.common.point_rms`) of the result's cameras on every control
    point of its views (the result's own ``rms_px`` when there are none)."""
    res = []
    for cam in result.cameras():
        vp = data.points.get(cam.name)
        if vp is not None and len(vp.X):
            res.append(cam.project(vp.X) - vp.q)
    if not res:
        return result.rms_px
    return point_rms(np.vstack(res))


def table_row(camera, rms) -> dict:
    """The table values of one camera (see the module docstring)."""
    phi, omega, kappa = camera.pose.phi_omega_kappa()
    i = camera.intrinsics
    C = camera.pose.C_world
    return {"phi": phi, "omega": omega, "kappa": kappa, "t1": C[0], "t2": C[1], "t3": C[2],
            "u0": i.cx, "v0": i.cy, "f": 0.5 * (i.fx + i.fy), "k1": i.k1, "rms_px": rms}


@dataclass
class Comparison:
    """The comparison table: ``rows`` (one dict per method: ``method``, ``label``, the column values or
    ``error`` when the method could not run), ``truth`` (values of the true camera or None), ``errors``
    (method − truth per column) and ``notes``."""

    rows: list
    truth: dict | None = None
    errors: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    results: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready: columns (key, header, unit), rows, truth, errors and notes; angles also in degrees."""
        def clean(d):
            out = {}
            for k, v in d.items():
                out[k] = float(v) if isinstance(v, (float, np.floating)) else v
                if k in ("phi", "omega", "kappa") and isinstance(v, (float, np.floating)):
                    out[k + "_deg"] = float(np.degrees(v))
            return out
        return {"columns": [{"key": k, "header": h, "unit": u} for k, h, u, _ in COLUMNS],
                "rows": [clean(r) for r in self.rows], "truth": None if self.truth is None else clean(self.truth),
                "errors": [clean(e) for e in self.errors], "notes": list(self.notes)}

    def to_json(self, path=None) -> str:
        """The JSON text (written to ``path`` when given)."""
        text = json.dumps(self.to_dict(), indent=2)
        if path is not None:
            Path(path).write_text(text + "\n")
        return text

    def _cells(self, r) -> list:
        if r.get("error"):
            return [r["label"], f"n/a: {r['error']}"]
        return [r["label"]] + [("" if r.get(k) is None else fmt.format(r[k])) for k, _, _, fmt in COLUMNS]

    def _tables(self):
        heads = ["method"] + [f"{h} ({u})" if u else h for _, h, u, _ in COLUMNS]
        rows = [self._cells(r) for r in self.rows]
        if self.truth is not None:
            rows.append(self._cells(dict(self.truth, label="truth")))
        err = [self._cells(e) for e in self.errors]
        return heads, rows, err

    def to_text(self) -> str:
        """The table as text (values, then the errors when the truth is known)."""
        heads, rows, err = self._tables()

        def render(title, rows):
            full = [r for r in rows if len(r) == len(heads)]
            w = [max([len(heads[j])] + [len(r[j]) for r in full]) for j in range(len(heads))]
            out = [title, "  ".join(h.rjust(w[j]) if j else h.ljust(w[0]) for j, h in enumerate(heads)),
                   "  ".join("-" * x for x in w)]
            for r in rows:
                if len(r) != len(heads):
                    out.append(r[0].ljust(w[0]) + "  " + r[1])
                else:
                    out.append("  ".join(c.rjust(w[j]) if j else c.ljust(w[0]) for j, c in enumerate(r)))
            return out

        lines = render("[[Calibration comparison (seed 002 Tables 1-3)]]", rows)
        if err:
            lines += [""] + render("[[Errors (method − truth)]]", err)
        if self.notes:
            lines += ["", "notes:"] + [f"  - {n}" for n in self.notes]
        return "\n".join(lines) + "\n"

    def to_html(self, path=None) -> str:
        """A self-contained HTML page with the tables (written to ``path`` when given)."""
        heads, rows, err = self._tables()

        def table(title, rows):
            h = "".join(f"<th>{html.escape(x)}</th>" for x in heads)
            body = []
            for r in rows:
                if len(r) != len(heads):
                    body.append(f"<tr><td>{html.escape(r[0])}</td><td colspan='{len(heads) - 1}'>{html.escape(r[1])}</td></tr>")
                else:
                    body.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>")
            return f"<h2>{html.escape(title)}</h2><table><tr>{h}</tr>{''.join(body)}</table>"

        parts = [table("Calibration comparison (seed 002 Tables 1-3)", rows)]
        if err:
            parts.append(table("Errors (method − truth)", err))
        if self.notes:
            parts.append("<ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in self.notes) + "</ul>")
        page = ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>lp calibrate compare</title><style>"
                "body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}"
                "td,th{border:1px solid #999;padding:3px 8px;text-align:right}td:first-child{text-align:left}"
                "</style></head><body><h1>lp calibrate compare</h1>" + "".join(parts) + "</body></html>\n")
        if path is not None:
            Path(path).write_text(page)
        return page


@single_threaded
def compare(data: CalibrationData, methods=METHODS, model=None, line_terms=None, equal_f: bool = False) -> Comparison:
    """Run every method of ``methods`` on ``data`` (refined with ``model`` when given) and tabulate them.

    A method that cannot run on these data (e.g. Zhang without planar targets) gets a row with its error.
    """
    rows, results, notes = [], {}, []
    for m in methods:
        try:
            res = run_method(m, data, model, equal_f, line_terms)
        except CalibrationError as exc:
            rows.append({"method": m, "label": LABELS[m], "error": str(exc)})
            continue
        results[m] = res
        row = table_row(res.camera(0), control_rms(res, data))
        rows.append(dict(method=m, label=LABELS[m], **row))
    truth = errors = None
    errors = []
    if data.truth:
        first = next((v for v in data.views() if v in data.truth), None)
        if first is not None:
            tcam = data.truth[first]
            truth = dict(method="truth", **table_row(tcam, None))
            truth.pop("rms_px")
            for r in rows:
                if r.get("error"):
                    continue
                e = {"method": r["method"], "label": r["label"]}
                for k, *_ in COLUMNS:
                    if k in truth and truth[k] is not None and r.get(k) is not None:
                        e[k] = r[k] - truth[k]
                errors.append(e)
    if model is not None:
        notes.append(f"every method refined by the core's adjustment with {model or 'no distortion'} free")
    notes.append("angles: seed 002's φ, ω, κ in radians; t = projection centre (world); f = (fx + fy)/2; "
                 "k1 in OpenCV's normalised units")
    return Comparison(rows, truth, errors, notes, results)
