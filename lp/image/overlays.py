"""Overlays of a measured part on its images: the model's visible edges and outlines as image polylines
(:func:`model_polylines`) and drawn with the measured points (:func:`draw_overlay`;
:meth:`lp.image.measure.MeasureResult.overlay` combines the two).
"""
from __future__ import annotations

import numpy as np

from lp.image.association import visible

__all__ = ["model_polylines", "draw_overlay"]


def _chains(q, key, step):
    o = np.argsort(key, kind="stable")
    q = q[o]
    if len(q) < 2:
        return []
    cut = np.flatnonzero(np.linalg.norm(np.diff(q, axis=0), axis=1) > step) + 1
    return [c for c in np.split(q, cut) if len(c) >= 2]


def model_polylines(part, features, camera, values, spacing_px: float = 2.0, lost=()) -> dict:
    """``{"edges": [...], "outlines": [...], "lost": [...]}`` image polylines (K, 2) of the visible
    model; the edges and outlines of the ``lost`` leaves (variables; :func:`lp.image.leaves.lost_leaves`) go to
    "lost"."""
    vis = visible(part, features, camera, spacing_px, values, check_rays=True)
    lost = set(lost)
    out = {"edges": [], "outlines": [], "lost": []}
    for fs in vis.edges:
        if len(fs.t) >= 2:
            key = "lost" if lost & set(fs.feature.curve.vars) else "edges"
            out[key] += _chains(np.asarray(fs.q), np.asarray(fs.t), 2.5 * spacing_px)
    for o in vis.outlines:
        if len(o.q) >= 2:
            key = "lost" if o.curve is not None and lost & set(o.curve.vars) else "outlines"
            out[key] += _chains(np.asarray(o.q), np.arange(len(o.q)), 2.5 * spacing_px)
    return out


def draw_overlay(image, polylines: dict, inliers=None, rejected=None, scale: int = 1):
    """A BGR uint8 overlay: the image (gray), model edges in green, outlines in cyan, the edges and
    outlines of lost leaves (``polylines["lost"]``) in orange, inlier points as small blue dots and
    rejected points as red crosses (all with subpixel precision)."""
    import cv2

    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    if scale != 1:
        img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    sh = 4
    F = 1 << sh

    def fx(q):
        return np.round(((np.asarray(q, float) + 0.5) * scale - 0.5) * F).astype(np.int32)

    for key, color in (("edges", (60, 220, 60)), ("outlines", (230, 200, 40)), ("lost", (0, 140, 255))):
        pts = [fx(pl).reshape(-1, 1, 2) for pl in polylines.get(key, [])]
        if pts:
            cv2.polylines(img, pts, False, color, 1, cv2.LINE_AA, sh)
    if inliers is not None:
        for p in fx(inliers):
            cv2.circle(img, (int(p[0]), int(p[1])), int(1.5 * F * max(1, scale) / 2), (255, 120, 0), -1, cv2.LINE_AA, sh)
    if rejected is not None:
        r = int(3 * F * max(1, scale) / 2)
        for p in fx(rejected):
            x, y = int(p[0]), int(p[1])
            cv2.line(img, (x - r, y - r), (x + r, y + r), (0, 0, 255), 1, cv2.LINE_AA, sh)
            cv2.line(img, (x - r, y + r), (x + r, y - r), (0, 0, 255), 1, cv2.LINE_AA, sh)
    return img
