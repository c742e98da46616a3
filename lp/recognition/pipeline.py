"""The recognition of seed 001 from end to end: stereo → features → matching, with timings, a
summary, a JSON form and overlays (the library side of ``lp recognize``; docs/recognition.md).

:func:`recognize_stereo` runs the three stages on a calibrated stereo pair (or on 3D edge points
given directly) for a list of models and returns a :class:`Recognition`.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

__all__ = ["RecognitionOptions", "Recognition", "recognize_stereo", "instance_polylines", "draw_recognition"]


@dataclass
class RecognitionOptions:
    """Options of the three stages: ``stereo`` (:class:`lp.recognition.stereo.StereoOptions`),
    ``features`` (:class:`lp.recognition.features.FeatureOptions`), ``matching``
    (:class:`lp.recognition.matching.MatchOptions`); None: each stage's defaults."""

    stereo: object = None
    features: object = None
    matching: object = None


@dataclass
class Recognition:
    """The result of :func:`recognize_stereo`: the ``instances`` found (best first,
    :class:`lp.recognition.matching.Instance`), the ``models`` searched, the 3D ``boundaries`` and
    ``features`` of the scene, and ``times`` (s) of the stages ``stereo``, ``features``, ``matching``
    and ``total`` (``stereo`` 0 when 3D points were given)."""

    instances: list
    models: list
    boundaries: object
    features: object
    times: dict = field(default_factory=dict)

    def model(self, name: str):
        """The model called ``name``; KeyError when none is."""
        for m in self.models:
            if m.name == name:
                return m
        raise KeyError(name)

    def warnings(self) -> list:
        """Why the result is not to be trusted, one sentence each: no instance found; an instance whose
        pose the data do not decide (:attr:`lp.recognition.matching.Instance.rival`: another pose of the
        same model explains the same data points about as well)."""
        out = []
        if not self.instances:
            out.append(f"no instance of {', '.join(m.name for m in self.models)} found")
        for k, inst in enumerate(self.instances, 1):
            r = getattr(inst, "rival", None)
            if r is not None:
                out.append(f"instance {k} ({inst.model}) is ambiguous: a pose {r['angle_deg']:.1f} deg and "
                           f"{r['shift_mm']:.1f} mm away has support {r['support']:.3f} against {inst.support:.3f} "
                           "on the same data points")
        return out

    def to_dict(self) -> dict:
        """A JSON-ready dict: models (name, source, points, vertices, arcs), the scene (segments, data
        points, vertices, arcs), :meth:`warnings`, instances (model, R_world_model, t_world_model,
        rvec_deg, support, matched, visible, rms_mm, seed, iterations, candidates, rival) and times (s)."""
        from lp.rotations import log_so3

        out = {"models": [{"name": m.name, "source": m.source, "points": int(len(m.points)),
                           "vertices": len(m.features.vertices), "arcs": len(m.features.arcs)} for m in self.models],
               "scene": {"source": self.boundaries.source, "segments": len(self.boundaries.segments),
                         "points": int(len(self.boundaries.points)), "vertices": len(self.features.vertices),
                         "arcs": len(self.features.arcs)},
               "warnings": self.warnings(), "instances": [],
               "times_s": {k: float(v) for k, v in self.times.items()}}
        for inst in self.instances:
            R = np.asarray(inst.R_world_model, float)
            out["instances"].append({
                "model": inst.model, "R_world_model": R.tolist(),
                "t_world_model": np.asarray(inst.t_world_model, float).tolist(),
                "rvec_deg": np.degrees(log_so3(R)).tolist(), "support": float(inst.support),
                "matched": int(inst.matched), "visible": int(inst.visible), "rms_mm": float(inst.rms),
                "seed": [str(inst.seed[0]), int(inst.seed[1]), int(inst.seed[2])] if inst.seed else None,
                "iterations": int(inst.iterations), "candidates": int(inst.candidates),
                "rival": None if inst.rival is None else {
                    "support": float(inst.rival["support"]), "angle_deg": float(inst.rival["angle_deg"]),
                    "shift_mm": float(inst.rival["shift_mm"]),
                    "R_world_model": np.asarray(inst.rival["R_world_model"], float).tolist(),
                    "t_world_model": np.asarray(inst.rival["t_world_model"], float).tolist()}})
        return out

    def summary_text(self) -> str:
        """A few lines: the :meth:`warnings` first (``WARNING: ...``), what was searched and seen, each instance (model, support, matched/visible,
        rms, pose as rotation vector in degrees and translation in mm), and the times."""
        from lp.rotations import log_so3

        lines = [f"WARNING: {w}" for w in self.warnings()]
        b, f = self.boundaries, self.features
        lines.append(f"scene: {len(b.segments)} boundary segments, {len(b.points)} data points, "
                     f"{len(f.vertices)} data vertices, {len(f.arcs)} data arcs ({b.source or 'data'})")
        for m in self.models:
            lines.append(f"model {m.name}: {len(m.points)} points, {len(m.features.vertices)} vertices, "
                         f"{len(m.features.arcs)} arcs ({m.source})")
        for k, inst in enumerate(self.instances, 1):
            r = np.degrees(log_so3(np.asarray(inst.R_world_model, float)))
            t = np.asarray(inst.t_world_model, float)
            lines.append(f"instance {k}: {inst.model}  support {inst.support:.3f} ({inst.matched}/{inst.visible} "
                         f"model points matched), rms {inst.rms:.3f} mm")
            lines.append(f"  rvec_deg [{r[0]:.3f}, {r[1]:.3f}, {r[2]:.3f}]  t_mm [{t[0]:.3f}, {t[1]:.3f}, {t[2]:.3f}]")
        tm = self.times
        lines.append("time: " + ", ".join(f"{k} {tm[k]:.3f} s" for k in ("stereo", "features", "matching", "total")
                                          if k in tm))
        return "\n".join(lines) + "\n"


def recognize_stereo(models, left_image=None, right_image=None, left_camera=None, right_camera=None,
                     options: RecognitionOptions | None = None, boundaries=None, pool=None) -> Recognition:
    """Recognise ``models`` (list of :class:`lp.recognition.data.Model`) in a stereo pair.

    Either the two images with their calibrated cameras (3D boundaries by
    :func:`lp.recognition.stereo.stereo_boundaries`), or ``boundaries`` (a
    :class:`lp.recognition.data.Boundaries3D`, e.g. from :func:`lp.recognition.stereo.read_points_csv`;
    the images are then not used). Features by :func:`lp.recognition.features.extract_features`,
    instances by :func:`lp.recognition.matching.recognize`. ValueError for no models;
    the stages' own errors (:class:`lp.errors.InputError`) for bad images or cameras. ``pool``: None,
    or an executor (``concurrent.futures``, e.g. ``ProcessPoolExecutor(2)``) that the three stages
    share out work to (right image, segments, models); the result is the same.
    """
    from lp.recognition.features import extract_features
    from lp.recognition.matching import recognize

    if not models:
        raise ValueError("no model to recognise")
    opt = options or RecognitionOptions()
    t0 = time.perf_counter()
    times = {"stereo": 0.0}
    if boundaries is None:
        from lp.recognition.stereo import stereo_boundaries

        boundaries = stereo_boundaries(left_image, right_image, left_camera, right_camera, opt.stereo, pool)
        times["stereo"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    feats = extract_features(boundaries, opt.features, pool)
    t2 = time.perf_counter()
    found = recognize(list(models), boundaries, feats, opt.matching, pool)
    t3 = time.perf_counter()
    times.update(features=t2 - t1, matching=t3 - t2, total=t3 - t0)
    return Recognition(found, list(models), boundaries, feats, times)


def instance_polylines(model, instance, camera, viewpoints=None) -> list:
    """Image polylines (K, 2) of ``instance`` of ``model`` in ``camera``: its model points moved by
    ``T_world_model``, those observable (:func:`lp.recognition.models.visible` from ``viewpoints``,
    default the camera's projection centre) and in front of the camera, joined edge by edge between
    adjoining points (the seed's Fig. 7)."""
    from lp.recognition.models import visible

    R = np.asarray(instance.R_world_model, float)
    t = np.asarray(instance.t_world_model, float)
    vp = np.asarray(camera.pose.C_world, float).reshape(1, 3) if viewpoints is None else viewpoints
    vis = np.asarray(visible(model, R, t, vp), bool)
    p = model.points @ R.T + t
    z = camera.pose.to_cam(p)[:, 2]
    keep = vis & (z > 0)
    out = []
    gap = 2.5 * model.spacing
    for e in np.unique(model.edge):
        idx = np.flatnonzero((model.edge == e))
        run = []
        for i in idx:
            if keep[i] and (not run or np.linalg.norm(model.points[i] - model.points[run[-1]]) <= gap):
                run.append(i)
                continue
            if len(run) >= 2:
                out.append(camera.project(p[run]))
            run = [i] if keep[i] else []
        if len(run) >= 2:
            out.append(camera.project(p[run]))
    return out


def draw_recognition(image, recognition: Recognition, camera):
    """A BGR uint8 overlay of every instance of ``recognition`` on ``image`` seen by ``camera``:
    the instances' visible model edges in green (:func:`lp.image.overlays.draw_overlay`)."""
    from lp.image.overlays import draw_overlay

    lines = []
    for inst in recognition.instances:
        lines += instance_polylines(recognition.model(inst.model), inst, camera)
    return draw_overlay(image, {"edges": lines, "outlines": [], "lost": []})
