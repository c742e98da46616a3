"""Refinement of any calibration by the core's bundle adjustment (lp.problem), with its precision report.

The observations are the control points of every view (:class:`lp.observations.ControlPoints`) and, where
known 3D lines are given, the segment endpoints on them (:class:`lp.observations.CurvePoints` on a fixed
:class:`lp.curves.LineCurve`: the point-to-line condition of seed 002 eqs. 19-23, each with its own
curve parameter). One :class:`lp.variables.IntrinsicsVar` is shared by all views (one camera), one
:class:`lp.variables.PoseVar` per view. Free: ``fx, fy, cx, cy``, the distortion terms of ``model`` and
every pose; the other distortion terms and the skew (unless ``model`` names ``skew``) are set to zero
and fixed (the model is what it names, whatever the starting method estimated); ``equal_f`` ties
``fx = fy``.

The :class:`RefineResult` gives the σ of the intrinsics, σ0, per-view RMS, the largest residuals
(Baarda's w) and the strong correlations, with the known ones flagged (:data:`KNOWN_CORRELATIONS`).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np

from lp.camera import INTRINSIC_NAMES, Intrinsics, Pose
from lp.curves import LineCurve
from lp.observations import ControlPoints, CurvePoints, View
from lp.problem import Problem, SolveOptions
from lp.variables import IntrinsicsVar, LineVar, PoseVar, Values

from lp.calibration.common import single_threaded, CalibrationError, point_rms

__all__ = [
    "refine", "refine_result", "RefineResult", "parse_model", "known_correlation", "line_points_of",
]

#: terms ``--model`` may free besides fx, fy, cx, cy.
MODEL_TERMS = ("k1", "k2", "k3", "p1", "p2", "skew")

#: correlations that are expected from the geometry of the model, flagged in the report.
KNOWN_CORRELATIONS = {
    frozenset(("k1", "k2")): "radial terms: r² and r⁴ are nearly collinear over a limited field",
    frozenset(("k2", "k3")): "radial terms: r⁴ and r⁶ are nearly collinear over a limited field (the classic one)",
    frozenset(("k1", "k3")): "radial terms: r² and r⁶ are nearly collinear over a limited field",
    frozenset(("fx", "fy")): "fx and fy scale the image together (square pixels: one f)",
    frozenset(("cx", "p2")): "decentering p2 shifts the image along u like cx",
    frozenset(("cy", "p1")): "decentering p1 shifts the image along v like cy",
    frozenset(("cx", "skew")): "skew and cx trade off over a small field",
}

#: pose quantities (lp.variables.PoseVar presentation) and what a strong correlation with them means.
_POSE_NOTES = {
    ("f", "position"): "focal length against the camera's distance (narrow field / shallow target)",
    ("c", "rotation"): "principal point against the camera's rotation (narrow field)",
    ("c", "position"): "principal point against the camera's position (narrow field)",
}


def parse_model(text) -> tuple:
    """``"k1,k2,p1,p2"`` (or a sequence) -> validated tuple of terms; ``""``/``"none"`` -> ()."""
    if text is None:
        return ()
    items = [t.strip().lower() for t in (text.split(",") if isinstance(text, str) else text)]
    items = [t for t in items if t and t != "none"]
    for t in items:
        if t not in MODEL_TERMS:
            raise CalibrationError(f"--model: unknown term '{t}'; expected a comma-separated list of "
                                   f"{', '.join(MODEL_TERMS)}")
    if len(set(items)) != len(items):
        raise CalibrationError("--model: a term appears twice")
    return tuple(items)


def known_correlation(a: str, b: str) -> str | None:
    """The explanation of a known strong correlation between two report labels, or None.

    Labels are ``"intrinsics 'NAME' fx"`` / ``"camera 'VIEW' Z0"`` (lp.report)."""
    na, nb = a.split()[-1], b.split()[-1]
    ia, ib = a.startswith("intrinsics"), b.startswith("intrinsics")
    if ia and ib:
        return KNOWN_CORRELATIONS.get(frozenset((na, nb)))
    if ia != ib:
        intr, pose = (na, nb) if ia else (nb, na)
        kind = "position" if pose in ("X0", "Y0", "Z0") else "rotation" if pose in ("phi", "omega", "kappa") else None
        key = ("f" if intr in ("fx", "fy") else "c" if intr in ("cx", "cy") else None, kind)
        return _POSE_NOTES.get(key)
    return None


@dataclass
class RefineResult:
    """The refined calibration and its precision (see the module docstring)."""

    solution: object
    #: the core's report (:class:`lp.report.Report`), None, or a function of no arguments returning it,
    #: called on the first use of :attr:`report` (its warnings, lp.diagnostics, cost a linearization per
    #: free parameter: a calibration that never shows them does not pay for them)
    report_source: object
    intrinsics: Intrinsics
    poses: list
    view_names: list
    model: tuple
    sigma: dict
    sigma0: float
    view_rms: dict
    correlations: list = field(default_factory=list)
    largest: list = field(default_factory=list)
    converged: bool = True
    #: (M, 2) pixel residuals (predicted − observed) of every observation, the report's ``residual_px``;
    #: None when the report was not built
    residual_px: np.ndarray | None = None

    @property
    def report(self):
        """The core's report of the refinement (None when it was not built); built on first use."""
        if callable(self.report_source):
            self.report_source = self.report_source()
        return self.report_source

    def to_text(self, n_residuals: int = 10) -> str:
        """The core's report text followed by the flagged correlations of the intrinsics."""
        lines = [self.report.to_text(n_residuals=n_residuals).rstrip(), "[[Calibration correlations (|r| > 0.9)]]"]
        if not self.correlations:
            lines.append("    none")
        for c in self.correlations:
            tag = f"  known: {c['known']}" if c["known"] else ""
            lines.append(f"    C({c['a']}, {c['b']}) = {c['r']:+.4f}{tag}")
        return "\n".join(lines) + "\n"

    def to_dict(self) -> dict:
        """σ0, dof, convergence, model, per-view RMS, flagged correlations and largest residuals."""
        return {"sigma0": self.sigma0, "dof": int(self.solution.dof), "converged": bool(self.converged),
                "model": list(self.model), "view_rms_px": dict(self.view_rms),
                "correlations": list(self.correlations), "largest_residuals": list(self.largest)}


@single_threaded
def refine(intrinsics: Intrinsics, poses, view_names, points: dict, model=("k1", "k2"), line_points=None,
           sigma_px: float = 1.0, equal_f: bool = False, truth=None, scale_by_sigma0: bool = True,
           options: SolveOptions | None = None, threshold: float = 0.9, with_report: bool = True) -> RefineResult:
    """Bundle-adjust a calibration with the core: returns a :class:`RefineResult`.

    ``intrinsics``, ``poses`` (one per view of ``view_names``): the starting values (any method's
    result). ``points``: view name -> :class:`lp.calibration.data.ViewPoints` (control points).
    ``line_points``: view name -> list of ``(q (M, 2), (A, B))``, pixels on the known 3D line through
    world points A and B. ``model``: the distortion terms (and ``skew``) to free. ``sigma_px``: the a
    priori σ of every pixel. ``truth``: optional (Intrinsics, [Pose]) for the report's errors.
    ``scale_by_sigma0``: a posteriori σ's (True) or a priori (False). ``with_report``: build the core's
    report (the statistics of every observation; False for speed in Monte-Carlo runs: then ``report`` is
    None and ``view_rms``, ``correlations``, ``largest`` are empty).
    """
    model = parse_model(model)
    free_terms = set(model) | {"fx", "fy", "cx", "cy"}
    iv = IntrinsicsVar("camera")
    vals = Values()
    # the model is fx, fy, cx, cy and its terms: the other terms are zero (not held at a method's value)
    start = IntrinsicsVar.value_from(intrinsics)
    start[[i for i, n in enumerate(INTRINSIC_NAMES) if n not in free_terms]] = 0.0
    vals[iv] = start
    obs, views = [], []
    for name, pose in zip(view_names, poses):
        pv = PoseVar(name)
        vals[pv] = PoseVar.value_from_pose(pose)
        view = View(name, iv, pv, intrinsics.width, intrinsics.height)
        views.append(view)
        vp = points.get(name) if points else None
        if vp is not None and len(vp.X):
            obs.append(ControlPoints(view, vp.X, vp.q, sigma_px, label=f"control point {name}"))
        for k, (q, (A, B)) in enumerate((line_points or {}).get(name, [])):
            lv = LineVar(f"{name} line {k}")
            vals[lv] = LineVar.value_from(0.5 * (np.asarray(A) + np.asarray(B)), np.asarray(B) - np.asarray(A))
            obs.append(CurvePoints(view, LineCurve(lv), np.asarray(q, float), sigma_px, label=f"line point {name}"))
    if not obs:
        raise CalibrationError("refinement: no observations (control points or points on known 3D lines)")
    fixed = [(iv, tuple(n for n in INTRINSIC_NAMES if n not in free_terms))]
    fixed += [o.curve.vars[0] for o in obs if isinstance(o, CurvePoints)]
    equal = [((iv, "fx"), (iv, "fy"))] if equal_f else []
    opt = options or SolveOptions(method="lm", xtol=1e-10, max_iterations=200)
    problem = Problem(obs, fixed=fixed, equal=equal)
    analyzed = problem.analyze()
    sol = analyzed.solve(vals, opt)
    tvals = None
    if truth is not None:
        tvals = Values()
        tvals[iv] = IntrinsicsVar.value_from(truth[0])
        for v, p in zip(views, truth[1]):
            tvals[v.pose] = PoseVar.value_from_pose(p)
    # the tables now, the warnings (lp.diagnostics.diagnose) when the report is first used
    rep = sol.report(truth=tvals, scale_by_sigma0=scale_by_sigma0, diagnose=False) if with_report else None
    intr = Intrinsics.from_vector(sol.values[iv], width=intrinsics.width, height=intrinsics.height)
    new_poses = [Pose(*PoseVar.split(sol.values[v.pose])) for v in views]
    s = sol.sigma(iv, scale_by_sigma0)
    sigma = {n: (float(s[i]) if n in free_terms else None) for i, n in enumerate(INTRINSIC_NAMES)}
    if equal_f:
        sigma["fy"] = sigma["fx"]
    corr, view_rms, largest = [], {}, []
    if rep is not None:
        for a, b, r in rep.strong_correlations(threshold):
            if not (a.startswith("intrinsics") or b.startswith("intrinsics")):
                continue
            corr.append({"a": a, "b": b, "r": float(r), "known": known_correlation(a, b)})
        vn = np.array([rep.images[i].name for i in rep.obs_image], dtype=object)
        # OpenCV's RMS per view (the core's image table gives the RMS over both coordinates, √2 less)
        view_rms = {im.name: point_rms(np.asarray(rep.residual_px)[vn == im.name]) for im in rep.images}
        largest = rep.largest_residuals(10)
    return RefineResult(sol, None if rep is None else partial(_with_warnings, rep, sol), intr, new_poses, list(view_names), model, sigma, float(sol.sigma0), view_rms,
                        corr, largest, bool(sol.converged), None if rep is None else rep.residual_px)


def _with_warnings(report, solution):
    """``report`` with the warnings of :func:`lp.diagnostics.diagnose` of ``solution`` (what
    ``solution.report()`` gives)."""
    from lp.diagnostics import diagnose

    return replace(report, warnings=diagnose(solution))


def line_points_of(data, view_names) -> dict:
    """``line_points`` for :func:`refine` from the segments of ``data`` whose ``line`` id is a known 3D line."""
    out = {}
    for v in view_names:
        acc = {}
        for _, s in data.segments_of(v):
            if s.line is not None and s.line in data.known_lines:
                acc.setdefault(s.line, []).extend([s.p1, s.p2])
        if acc:
            out[v] = [(np.array(q), data.known_lines[k]) for k, q in acc.items()]
    return out


@single_threaded
def refine_result(result, data, model=("k1", "k2"), equal_f: bool = False, use_lines: bool = True,
                  scale_by_sigma0: bool = True, truth=None, options=None):
    """Refine a :class:`lp.calibration.common.CalibrationResult` on all of ``data`` (control points of its
    views and, when ``use_lines``, segment endpoints on known 3D lines); returns a new result with
    ``refinement`` set and ``rms_px`` the refined RMS over all observations (OpenCV's definition,
    :func:`lp.calibration.common.point_rms`)."""
    from lp.calibration.common import CalibrationResult

    lp_ = line_points_of(data, result.view_names) if use_lines else None
    rr = refine(result.intrinsics, result.poses, result.view_names, data.points, model, lp_, data.sigma_px,
                equal_f, truth, scale_by_sigma0, options)
    r = rr.residual_px if rr.residual_px is not None else rr.solution.observation_statistics()["r_px"]
    return CalibrationResult(result.method, rr.intrinsics, rr.poses, result.view_names, point_rms(r), None,
                             dict(result.details), list(result.notes), rr)
