"""GR from images to the start of the adjustment: segments → interpretation planes → GR → the pose and
dimensions of the variable-dimension polyhedron (seed 000 §2.2-2.8; docs/vss.md).

:func:`reconstruct_views` is the pipeline for one object part seen in one or more calibrated images:

1. each image's segments (:class:`lp.vss.segments.Segment`, or anything with ``edge``, ``q1``, ``q2``)
   give one interpretation plane per edge (:func:`lp.vss.planes.planes_from_segments`);
2. GR (:func:`lp.vss.engine.reconstruct`) derives the vertices the rules reach from the model's
   a priori facts and those planes;
3. when GR found no contradiction and at least three non-collinear vertices, the polyhedron
   (:func:`lp.vss.polyhedron.polyhedral_model`) is fitted to them (:func:`lp.vss.start.fit_polyhedron`):
   that fit is the start of the adjustment (GR → GM).

The result says why there is no start when there is none (``problem``); nothing here raises for
data that GR cannot use, only for malformed input (InputError).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lp.errors import ProblemError
from lp.primitives.polyhedra import PolyhedronVar
from lp.vss.engine import GRResult, reconstruct
from lp.vss.planes import planes_from_segments
from lp.vss.polyhedron import polyhedral_model
from lp.vss.rules import GROptions
from lp.vss.start import StartFit, fit_polyhedron

__all__ = ["View", "Reconstruction", "reconstruct_views"]


@dataclass(frozen=True)
class View:
    """One calibrated image of the part: an :class:`lp.camera.Camera` and its segments (model edge
    numbers 1-based), with the endpoints' default σ (px) for segments without their own."""

    camera: object
    segments: tuple
    sigma_px: float = 1.0


@dataclass(frozen=True)
class Reconstruction:
    """What :func:`reconstruct_views` found: the interpretation ``planes`` (all views), the ``gr``
    result, the ``poly`` variable (the model as a polyhedron), the ``start`` fit (None when there is
    none) and ``problem``, one sentence saying why there is no start (None when there is one)."""

    planes: tuple
    gr: GRResult
    poly: PolyhedronVar
    start: StartFit | None
    problem: str | None

    @property
    def ok(self) -> bool:
        """True when GR gave a start for the adjustment."""
        return self.start is not None


def reconstruct_views(model, views, options: GROptions | None = None, pose: str = "ground",
                      base=None) -> Reconstruction:
    """GR of one object part of ``model`` (an :class:`lp.vss.knowledge.ObjectModel` with lp's
    dimension and vertex blocks) from ``views`` (a sequence of :class:`View`), and the fitted start
    (module docstring). ``pose`` is the polyhedron's pose parametrisation ("ground" or "free");
    ``base`` an ambient value whose tilt, height and undetermined dimensions the fit keeps (default:
    the design, upright on z = 0). Raises InputError for malformed input."""
    planes = []
    for view in views:
        planes.extend(planes_from_segments(view.camera, view.segments, view.sigma_px))
    gr = reconstruct(model, planes, options)
    poly = PolyhedronVar(model.name, model=polyhedral_model(model), pose=pose)
    if gr.contradiction is not None:
        return Reconstruction(tuple(planes), gr, poly, None, f"GR stopped on a contradiction: {gr.contradiction}")
    if len(gr.vertices) < 3:
        return Reconstruction(tuple(planes), gr, poly, None,
                              f"GR derived {len(gr.vertices)} vertices; a start needs at least 3")
    try:
        fit = fit_polyhedron(poly, {v: np.asarray(p, float) for v, p in gr.vertices.items()}, base)
    except ProblemError as exc:
        return Reconstruction(tuple(planes), gr, poly, None, str(exc))
    return Reconstruction(tuple(planes), gr, poly, fit, None)
