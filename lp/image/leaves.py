"""Leaves and edges whose image evidence cannot be attributed: lost leaves and shared edges.

- A leaf is **lost** in a view (:func:`lost_leaves`) when the view shows its model but none of its
  edges and outlines was found; the found points of other features near its edges and outlines are
  rejected (:func:`mark_near_lost`, status :data:`lp.image.association.NEAR_LOST`), since their search
  window shows a leaf drawn where the photograph has none.
- An edge is **shared** (:func:`shared_edges`) when it lies on the surfaces of a leaf its curve does
  not involve as well: which leaf it shows cannot be told, and its points are not used
  (:func:`mark_shared`, status :data:`lp.image.association.SHARED`).

:func:`lp.image.measure.measure` applies both; what they changed on the Table 11 object:
docs/measure-notes.md.
"""
from __future__ import annotations

import numpy as np

from lp.image.association import NEAR_LOST, NO_EDGE, SHARED

__all__ = ["lost_leaves", "mark_near_lost", "shared_edges", "mark_shared"]


def lost_leaves(assoc, min_points: int, min_no_edge: int = 3) -> set:
    """The leaves (variables) that ``assoc`` (one view) shows but did not find: none of the tracks
    that involve the leaf has ``min_points`` found points, and together they have at least
    ``min_no_edge`` samples searched with no edge there (crowded or ambiguous samples are no evidence
    either way). The model of such a leaf is not where the photograph has it."""
    leaves = {}
    for tr in assoc.tracks:
        for v in tr.curve.vars:
            f, n = leaves.get(v, (0, 0))
            leaves[v] = (max(f, int(tr.found.sum())), n + int(np.sum(tr.status == NO_EDGE)))
    return {v for v, (f, n) in leaves.items() if f < min_points and n >= min_no_edge}


def _leaf_curves_px(var, value, camera, n: int = 1000) -> np.ndarray:
    """Image points (K, 2) along all the edges and outlines of the leaf alone (no hidden-line
    removal: the CSG part's visible edges of a misplaced leaf include ones that are no feature, such
    as the uncovered part of a rim under another leaf)."""
    C = camera.pose.C_world
    out = []
    for curve in list(var.edges()) + list(var.outlines()):
        try:
            lo, hi = curve.t_range([value], center=C)
        except ValueError:  # a curve without bounds
            continue
        if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
            continue
        P = curve.points_np([value], np.linspace(lo, hi, n), center=C)
        front = camera.pose.to_cam(P)[:, 2] > 0
        if front.any():
            out.append(camera.project(P[front]))
    return np.concatenate(out) if out else np.zeros((0, 2))


def mark_near_lost(assoc, lost: set, values, distance: float) -> int:
    """Reject (status "near a lost leaf") the found samples of the tracks not involving a ``lost``
    leaf that lie within ``distance`` px of any edge or outline of a lost leaf (:func:`_leaf_curves_px`):
    their search window and, with a synthesis, the synthetic image around them show a leaf drawn where
    the photograph has none. Returns the number rejected."""
    if not lost:
        return 0
    pts = np.concatenate([_leaf_curves_px(v, values[v], assoc.camera) for v in lost])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if not len(pts):
        return 0
    from scipy.spatial import cKDTree

    tree = cKDTree(pts)
    n = 0
    for tr in assoc.tracks:
        if lost & set(tr.curve.vars) or not tr.found.any():
            continue
        idx = np.flatnonzero(tr.found)
        d, _ = tree.query(tr.q_model[idx], distance_upper_bound=distance)
        bad = idx[d < distance]
        tr.status[bad] = NEAR_LOST
        tr.q[bad] = np.nan
        n += len(bad)
    return n


def shared_edges(features) -> dict:
    """{feature label: names of the other leaves} of the edges that also lie on the surfaces of
    leaves their curve does not involve (:attr:`lp.primitives.cad.EdgeFeature.on`: coincident surfaces
    included). The frustum of Table 11 stands on cylinder 1 with the same radius: its base circle is
    cylinder 1's top rim as well, and the crease there is as much a measure of the cylinder as of the
    frustum's base. Such an edge cannot be attributed to one leaf."""
    out = {}
    for f in features:
        mine = {v.name for v in f.curve.vars}
        others = sorted({getattr(s.owner, "name", None) for s in getattr(f, "on", ())} - mine - {None})
        if others:
            out[f.label] = others
    return out


def mark_shared(assoc, shared: dict) -> int:
    """Reject (status "shared by two leaves") the found samples of the tracks of ``shared`` edges."""
    n = 0
    for tr in assoc.tracks:
        if tr.key in shared and tr.found.any():
            idx = np.flatnonzero(tr.found)
            tr.status[idx] = SHARED
            tr.q[idx] = np.nan
            n += len(idx)
    return n

