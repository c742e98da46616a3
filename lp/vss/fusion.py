"""Fusion of a cluster of object parts into one object (seed 000 §5, issue 19 item 3): one joint
adjustment of the variable-dimension model over every image whose parts the cluster holds.

Each part of the cluster was seen in one image (a calibrated, fixed camera) as labelled line
segments (model edge numbers under the labelling Structural Matching chose). The clustering tells,
for each part, the association (a row of the model's permutation table,
:class:`lp.vss.compatibility.Association`) under which it fits the cluster's reference part; a
segment labelled k of that part is then an observation of model edge ``association.edges[k - 1]``.

:func:`fuse` adjusts the polyhedron :class:`lp.primitives.polyhedra.PolyhedronVar` of the model
(ground pose by default: X0, Y0, heading and every dimension) to all those segments at once: both
endpoints of every segment are points on the model edge's line (:class:`PolyEdgePoints`, one latent t
each, non-corresponding), one batch per image, cameras held. The start is the merged GR data: the
mean position of each model vertex over the parts that have it (after relabelling), fitted by
:func:`lp.vss.start.fit_polyhedron` (:func:`merged_start`). A component that the segments leave
undetermined (e.g. a flange width when no flange edge is seen; the adjustment raises
:class:`lp.errors.UndeterminedError` naming it) is held at its start value and listed in
:attr:`Fused.held`; the adjustment is then repeated.

The result carries the :class:`lp.solution.Solution` and its precision report
(:meth:`lp.solution.Solution.report`, σ's a priori from the segments' σ unless told otherwise).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lp.errors import InputError, ProblemError, UndeterminedError
from lp.primitives.polyhedra import PolyEdgePoints, PolyhedronVar
from lp.problem import Problem, SolveOptions
from lp.sim.curves import camera_variables
from lp.variables import Values
from lp.vss.polyhedron import polyhedral_model
from lp.vss.start import fit_polyhedron

__all__ = ["PartView", "Fused", "map_edge", "merged_vertices", "merged_start", "fuse"]


@dataclass(frozen=True, eq=False)
class PartView:
    """One object part as the fusion sees it: the ``camera`` (:class:`lp.camera.Camera`, fixed) of
    its image, its ``segments`` (anything with ``edge`` (1-based label), ``q1``, ``q2``), the
    ``association`` that maps its labels onto the cluster's model elements (an
    :class:`lp.vss.compatibility.Association`, or None for the identity), the segments' ``sigma_px``
    and optionally its GR ``part`` (:class:`lp.vss.parts.ObjectPart`) for the start."""

    camera: object
    segments: tuple
    association: object = None
    sigma_px: float = 1.0
    part: object = None


@dataclass(frozen=True, eq=False)
class Fused:
    """The fused object: ``poly`` (the variable), ``value`` (its adjusted ambient value),
    ``start`` (the start value), ``solution`` (:class:`lp.solution.Solution`), ``report``
    (:class:`lp.report.Report`), ``held`` (tangent names held at the start because the segments did
    not determine them), ``n_images`` and ``n_segments``."""

    poly: PolyhedronVar
    value: np.ndarray
    start: np.ndarray
    solution: object
    report: object
    held: tuple = ()
    n_images: int = 0
    n_segments: int = 0
    values: object = field(default=None, repr=False)

    @property
    def vertices(self) -> np.ndarray:
        """The adjusted world vertices (n, 3) mm."""
        return self.poly.vertices(self.value)


def map_edge(association, label: int) -> int:
    """The model edge (1-based) that a part's edge ``label`` is under ``association`` (None: the
    identity); -1 when the association has none."""
    if association is None:
        return int(label)
    return int(association.edges[int(label) - 1])


def _map_vertex(association, label):
    if association is None:
        return int(label)
    return int(association.vertices[int(label) - 1])


def merged_vertices(part_views) -> dict:
    """{model vertex (1-based): mean world position (3,)} over the GR parts of ``part_views``
    (each vertex relabelled by its part's association; parts without ``part`` skipped)."""
    acc = {}
    for pv in part_views:
        if pv.part is None:
            continue
        for v in pv.part.vertices:
            m = _map_vertex(pv.association, v.vertex)
            if m > 0:
                acc.setdefault(m, []).append(np.asarray(v.p, float))
    return {k: np.mean(v, axis=0) for k, v in sorted(acc.items())}


def merged_start(poly: PolyhedronVar, part_views, base=None) -> np.ndarray:
    """The start of the fusion: :func:`lp.vss.start.fit_polyhedron` of ``poly`` to
    :func:`merged_vertices` (dimensions no merged vertex depends on stay at ``base``'s, default the
    design). Raises :class:`lp.errors.ProblemError` when the merged vertices fix no pose (fewer than
    three, or collinear)."""
    return fit_polyhedron(poly, merged_vertices(part_views), base).value


def fuse(model, part_views, start=None, *, pose: str = "ground", name: str | None = None,
         truth=None, scale_by_sigma0: bool = False, options: SolveOptions | None = None,
         base=None) -> Fused:
    """One joint adjustment of ``model`` (an :class:`lp.vss.knowledge.ObjectModel`) over the
    segments of every :class:`PartView` of a cluster (module docstring).

    ``start``: the polyhedron's ambient value, or a dict {model vertex: (x, y, z)} to fit, or None
    for :func:`merged_start` of the parts; ``pose``: "ground" or "free"; ``truth``: an ambient value
    shown as the report's truth (errors, error/σ); ``scale_by_sigma0``: the report's σ's a
    posteriori (True) or a priori (False, default: the segments' σ are known in a simulation);
    ``base``: the ambient value whose tilt and Z0 the ground pose keeps (default upright on z = 0).
    Segments whose label has no model edge under their association are skipped. Returns a
    :class:`Fused`. Raises :class:`lp.errors.InputError` for no segments or a label outside the
    model, :class:`lp.errors.ProblemError` when no start can be found or the adjustment fails."""
    part_views = list(part_views)
    poly = PolyhedronVar(name or model.name, model=polyhedral_model(model), pose=pose)
    n_edges = len(poly.model.edges)
    # group segments per camera: one view (fixed) per camera
    cams, rows = [], []
    for pv in part_views:
        key = id(pv.camera)
        if key not in [id(c) for c in cams]:
            cams.append(pv.camera)
            rows.append([])
        i = [id(c) for c in cams].index(key)
        for s in pv.segments:
            e = map_edge(pv.association, s.edge)
            if not (1 <= int(s.edge) <= n_edges):
                raise InputError(getattr(s, "where", None), None,
                                 f"edge {s.edge} is not an edge of {model.name} (it has {n_edges} edges)")
            if e < 1:
                continue
            sig = getattr(s, "sigma", None)
            sig = pv.sigma_px if sig is None else float(sig)
            rows[i].append((e - 1, np.asarray(s.q1, float), np.asarray(s.q2, float), sig))
    keep = [k for k, r in enumerate(rows) if r]
    if not keep:
        raise InputError(None, "fusion", f"no segment of {model.name} to adjust")
    cams = [cams[k] for k in keep]
    rows = [rows[k] for k in keep]
    views, values = camera_variables(cams)
    if start is None:
        start = merged_start(poly, part_views, base)
    elif isinstance(start, dict):
        start = fit_polyhedron(poly, start, base).value
    start = poly.check_value(np.asarray(start, float))
    obs = []
    n_seg = 0
    for view, r in zip(views, rows):
        e = np.repeat([x[0] for x in r], 2)
        q = np.array([p for x in r for p in (x[1], x[2])], float)
        sig = np.repeat([x[3] for x in r], 2)
        sigma = float(sig[0]) if np.all(sig == sig[0]) else sig
        obs.append(PolyEdgePoints(view, poly, e, q, sigma, label=f"{poly.label} in {view.name}"))
        n_seg += len(r)
    fixed = [v for view in views for v in (view.intrinsics, view.pose)]
    held = []
    opts = options or SolveOptions(method="lm", max_iterations=100)
    for _ in range(poly.tangent_dim + 1):
        vals = values.copy()
        vals[poly] = start
        problem = Problem(obs, fixed=fixed + ([(poly, tuple(held))] if held else []))
        try:
            sol = problem.analyze().solve(vals, opts)
        except UndeterminedError as exc:
            new = [c for var, c in exc.components if var is poly and c not in held]
            if not new:
                raise
            held.extend(new)
            continue
        break
    else:  # pragma: no cover - every component held
        raise ProblemError(f"fusion of {poly.label}: nothing is determined by the segments")
    tv = None
    if truth is not None:
        tv = Values()
        for view, cam in zip(views, cams):
            tv[view.intrinsics] = vals[view.intrinsics]
            tv[view.pose] = vals[view.pose]
        tv[poly] = np.asarray(truth, float)
    report = sol.report(truth=tv, scale_by_sigma0=scale_by_sigma0)
    return Fused(poly, np.asarray(sol.values[poly], float), start, sol, report, tuple(held), len(cams), n_seg,
                 sol.values)
