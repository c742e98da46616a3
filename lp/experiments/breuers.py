"""Seed 000 §2.8 (Breuers, Eindhoven VSS): geometrical matching of a cube, a t-stiffener and a strut
from one line-segment image each, against the paper's GM and GR results (Tables 5-7).

Setup (docs/experiments-breuers.md says why each choice was made):

- objects: :data:`primitives.polyhedra.CUBE`, ``T_STIFFENER``, ``STRUT`` with the design dimensions of
  Table 3, at the identity pose (their frames are Table 3's coordinates);
- cameras: Table 4's projection centres and angles, 512 × 512 px, f = :data:`F_PX` px, principal
  point at the centre, no distortion; the angles are read with :func:`R_cam_world_table4`;
- images: the visible part of each edge (ray-cast hidden-line removal, clipped to the image) as a
  line segment; both endpoints get independent N(0, σ²) noise in u and v, σ² = the table's
  "variance" (px²);
- adjustment: the segment endpoints as points on the edges' lines (non-corresponding, one latent t
  each) with σ = sqrt(variance); unknowns the model's dimensions and its pose on the ground plane
  (X0, Y0, heading: the seed's a priori geometrical data); camera known; Levenberg-Marquardt from the
  same rough start in every trial (:func:`initial_value`);
- errors: per trial the distance of every model vertex to its true position (mm); the table row
  gives the mean and the max over vertices and converged trials, and for the t-stiffener the max over
  trials of the angle between the estimated and the true direction of edge 4 (degrees).
"""
from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from primitives.polyhedra import CUBE, STRUT, T_STIFFENER, PolyEdgePoints, PolyhedronVar, noisy_segments, visible_segments

from ..camera import Camera, Intrinsics, Pose
from ..errors import LpError
from ..observations import View
from ..problem import Problem, SolveOptions
from ..rotations import Rx, Ry, Rz
from ..simulate import camera_variables
from ..variables import Values

#: image size (px), seed 000 §2.8
WIDTH = HEIGHT = 512
#: focal length (px): the seed gives none; this frames the objects like Figs. 17-20 and keeps the
#: whole t-stiffener inside the image (docs/experiments-breuers.md)
F_PX = 700.0
#: the noise variances of Tables 5-7 (px²)
VARIANCES = (2.0, 1.0, 0.5, 0.25)
#: seed 000 used 25 trials per variance
TRIALS = 25


@dataclass(frozen=True)
class ObjectSetup:
    """One object of the experiment: its model, its table, and Table 4's camera."""

    name: str
    model: object
    table: int
    camera_xyz: tuple  # mm
    pan_swing_tilt: tuple  # degrees, Table 4's column order


OBJECTS = {
    "cube": ObjectSetup("cube", CUBE, 5, (-2720.0, -1134.0, 2474.0), (50.0, 26.0, 9.0)),
    "strut": ObjectSetup("strut", STRUT, 6, (-1000.0, -1000.0, 2000.0), (30.0, 30.0, 50.0)),
    "t-stiffener": ObjectSetup("t-stiffener", T_STIFFENER, 7, (-2000.0, -2000.0, 4000.0), (40.0, 20.0, 60.0)),
}

#: the paper's values: {object: {variance: (GM mean, GM max, GR mean, GR max[, GM max angle, GR max angle])}};
#: None where the paper has none (GM on the strut at variance 2 and 1: "no data available due to
#: convergence problems")
PAPER = {
    "cube": {
        2.0: (17.2303, 36.6651, 36.7830, 98.7958),
        1.0: (8.6789, 18.0007, 21.5879, 49.9376),
        0.5: (3.3607, 6.8580, 10.2888, 30.3723),
        0.25: (1.9667, 4.5323, 5.3323, 15.0515),
    },
    "strut": {
        2.0: (None, None, 16.2662, 126.5696),
        1.0: (None, None, 14.1488, 50.4718),
        0.5: (8.7491, 28.9509, 8.2728, 26.8491),
        0.25: (2.3279, 7.6939, 3.9953, 14.5931),
    },
    "t-stiffener": {
        2.0: (23.6477, 119.7319, 28.1718, 114.2893, 2.9872, 0.8791),
        1.0: (14.9488, 42.9951, 16.0977, 70.7753, 1.4665, 0.6055),
        0.5: (5.6336, 27.3837, 10.1409, 68.3731, 1.0308, 0.2407),
        0.25: (4.4960, 23.3044, 6.7950, 27.2871, 0.6766, 0.1227),
    },
}

#: the t-stiffener's edge whose direction error Table 7 gives (edge 4 = v6–v7, 0-based 3)
ANGLE_EDGE = 3

_F = np.diag([1.0, -1.0, -1.0])


def R_cam_world_table4(pan_deg: float, swing_deg: float, tilt_deg: float) -> np.ndarray:
    """``R_cam_world`` of Table 4's angles as this experiment reads them.

    The camera starts looking straight down (nadir) with image x along world +X and image rows
    (v, down) along world −Y, i.e. ``R_world_cam = F = diag(1, −1, −1)``; it then turns about its
    own x axis by *swing*, about its new y axis by *pan* and about its new z (optical) axis by
    *tilt* (intrinsic rotations, right-handed, OpenCV camera frame):

        R_world_cam = F · R_x(swing) · R_y(pan) · R_z(tilt),      R_cam_world = R_world_camᵀ

    In the photogrammetric frame (y up, looking along −z) this is ``R_world_photo =
    R_x(swing) R_y(−pan) R_z(−tilt)``. It is *not* the z, x', y'' order the seed's text gives
    (lp.rotations.R_cam_world_from_pan_tilt_swing): no reading of that text puts the objects of
    Table 3 in view; this one does (docs/experiments-breuers.md, "Camera angles").
    """
    p, s, t = np.radians([pan_deg, swing_deg, tilt_deg])
    return (_F @ Rx(s) @ Ry(p) @ Rz(t)).T


def camera(obj: str, f_px: float = F_PX) -> Camera:
    """Table 4's camera of an object: 512 × 512 px, focal length ``f_px``, centred principal point."""
    o = OBJECTS[obj]
    intr = Intrinsics(fx=f_px, fy=f_px, cx=(WIDTH - 1) / 2, cy=(HEIGHT - 1) / 2, width=WIDTH, height=HEIGHT)
    return Camera(intr, Pose(R_cam_world_table4(*o.pan_swing_tilt), o.camera_xyz), name=f"{obj} camera")


def truth_value(poly: PolyhedronVar) -> np.ndarray:
    """The object of Table 3: design dimensions, identity pose."""
    return poly.value_from()


def initial_value(poly: PolyhedronVar) -> np.ndarray:
    """The rough start, the same in every trial: each dimension 10 % off (alternately up and
    down), the position moved by 10 % of the largest dimension in X and −5 % in Y, the heading 5° off."""
    d = np.asarray(poly.model.design, float)
    signs = np.where(np.arange(d.size) % 2 == 0, 1.0, -1.0)
    size = float(d.max())
    R = Rz(np.radians(5.0))
    return poly.value_from(R, (0.10 * size, -0.05 * size, 0.0), d * (1.0 + 0.10 * signs))


def vertex_errors(poly: PolyhedronVar, value, truth) -> np.ndarray:
    """Distance (mm) of every vertex from its true position."""
    return np.linalg.norm(poly.vertices(value) - poly.vertices(truth), axis=1)


def edge_angle_error_deg(poly: PolyhedronVar, value, truth, edge: int) -> float:
    """Angle (degrees) between the estimated and the true direction of an edge."""
    a, b = poly.model.edges[edge]
    u, w = (V[b] - V[a] for V in (poly.vertices(value), poly.vertices(truth)))
    c = np.clip(u @ w / (np.linalg.norm(u) * np.linalg.norm(w)), -1.0, 1.0)
    return float(np.degrees(np.arccos(c)))


@dataclass
class Scene:
    """One object's simulation: camera, variables, truth and the exact visible segments."""

    obj: str
    camera: Camera
    view: View
    camera_values: Values
    poly: PolyhedronVar
    truth: np.ndarray
    segments: list


def make_scene(obj: str, f_px: float = F_PX, pose: str = "ground") -> Scene:
    """Camera, polyhedron variable, truth and the noise-free visible segments of an object."""
    o = OBJECTS[obj]
    cam = camera(obj, f_px)
    (view,), cam_vals = camera_variables([cam])
    poly = PolyhedronVar(obj, model=o.model, pose=pose)
    truth = truth_value(poly)
    segs = visible_segments(poly, truth, cam)
    if not segs:
        raise LpError(f"{obj}: no edge is visible from Table 4's camera")
    return Scene(obj, cam, view, cam_vals, poly, truth, segs)


@dataclass
class TrialResult:
    converged: bool
    message: str
    iterations: int = 0
    vertex_errors: np.ndarray | None = None
    angle_error_deg: float | None = None
    value: np.ndarray | None = None


def fit(scene: Scene, edge_index, q, sigma: float, start=None, options: SolveOptions | None = None):
    """Adjust the polyhedron's dimensions and ground pose to segment endpoints; returns the Solution."""
    obs = PolyEdgePoints(scene.view, scene.poly, edge_index, q, sigma, label=f"{scene.obj} segment endpoints")
    values = scene.camera_values.copy()
    values[scene.poly] = initial_value(scene.poly) if start is None else np.asarray(start, float)
    problem = Problem([obs], fixed=[scene.view.intrinsics, scene.view.pose])
    return problem.analyze().solve(values, options or SolveOptions(method="lm", max_iterations=100))


#: how the tables' noise number is read: "variance" (σ² in px², the issue's reading) or "std" (σ in px)
NOISE_READINGS = ("variance", "std")


def sigma_px(value: float, noise: str = "variance") -> float:
    """The noise σ (px) of a table's noise number under a reading (:data:`NOISE_READINGS`)."""
    if noise not in NOISE_READINGS:
        raise ValueError(f"noise reading must be one of {NOISE_READINGS}, not {noise!r}")
    return float(np.sqrt(value)) if noise == "variance" else float(value)


def run_trial(scene: Scene, variance: float, rng: np.random.Generator, options: SolveOptions | None = None,
              noise: str = "variance") -> TrialResult:
    """One noisy image (the table's noise number ``variance``, read as ``noise``) and its adjustment."""
    sigma = sigma_px(variance, noise)
    e, q = noisy_segments(scene.segments, sigma, rng)
    try:
        sol = fit(scene, e, q, sigma if sigma > 0 else 1.0, options=options)
    except LpError as exc:
        return TrialResult(False, str(exc))
    v = sol.values[scene.poly]
    if not sol.converged:
        return TrialResult(False, sol.message, sol.iterations, value=v)
    ang = edge_angle_error_deg(scene.poly, v, scene.truth, ANGLE_EDGE) if scene.obj == "t-stiffener" else None
    return TrialResult(True, sol.message, sol.iterations, vertex_errors(scene.poly, v, scene.truth), ang, v)


def trial_rng(seed: int, obj: str, variance: float, trial: int) -> np.random.Generator:
    """The noise generator of one trial: fixed by (seed, object, variance, trial) alone, so any subset
    of the experiment reproduces the same numbers."""
    oi = list(OBJECTS).index(obj)
    vi = int(round(variance * 10000))
    return np.random.default_rng([seed, oi, vi, trial])


@dataclass
class Row:
    """One line of Tables 5-7: one object at one variance."""

    table: int
    object: str
    variance: float
    trials: int
    converged: int
    ours_mean: float | None
    ours_max: float | None
    ours_max_angle: float | None = None
    ours_mean_angle: float | None = None
    failures: list = field(default_factory=list)
    noise: str = "variance"
    iterations: tuple = (0, 0)

    @property
    def converged_fraction(self) -> float:
        return self.converged / self.trials if self.trials else float("nan")

    def paper(self) -> dict:
        p = PAPER[self.object].get(self.variance)
        keys = ("paper_gm_mean", "paper_gm_max", "paper_gr_mean", "paper_gr_max", "paper_gm_max_angle", "paper_gr_max_angle")
        vals = list(p) if p is not None else []
        vals += [None] * (len(keys) - len(vals))
        return dict(zip(keys, vals))

    def to_dict(self) -> dict:
        d = {"table": self.table, "object": self.object, "variance": self.variance}
        p = self.paper()
        d.update({k: p[k] for k in ("paper_gm_mean", "paper_gm_max", "paper_gr_mean", "paper_gr_max")})
        d.update({"ours_mean": self.ours_mean, "ours_max": self.ours_max, "converged_fraction": self.converged_fraction})
        d.update({"paper_gm_max_angle": p["paper_gm_max_angle"], "paper_gr_max_angle": p["paper_gr_max_angle"],
                  "ours_max_angle": self.ours_max_angle, "ours_mean_angle": self.ours_mean_angle,
                  "sigma_px": sigma_px(self.variance, self.noise), "noise_reading": self.noise, "trials": self.trials,
                  "focal_length_px": F_PX})
        return d

    def meets_targets(self) -> bool:
        """100 % convergence and mean vertex error at or below the paper's GM (when it has one)."""
        gm = self.paper()["paper_gm_mean"]
        return self.converged == self.trials and (gm is None or (self.ours_mean is not None and self.ours_mean <= gm))


def summarize(obj: str, variance: float, results: list, noise: str = "variance") -> Row:
    ok = [r for r in results if r.converged]
    its = [r.iterations for r in ok]
    errs = np.concatenate([r.vertex_errors for r in ok]) if ok else np.zeros(0)
    angles = [r.angle_error_deg for r in ok if r.angle_error_deg is not None]
    return Row(
        table=OBJECTS[obj].table, object=obj, variance=float(variance), trials=len(results), converged=len(ok),
        ours_mean=float(errs.mean()) if errs.size else None, ours_max=float(errs.max()) if errs.size else None,
        ours_max_angle=float(max(angles)) if angles else None,
        ours_mean_angle=float(np.mean(angles)) if angles else None,
        failures=[r.message for r in results if not r.converged], noise=noise,
        iterations=(min(its), max(its)) if its else (0, 0),
    )


def run_experiment(trials: int = TRIALS, seed: int = 2024, variances=VARIANCES, objects=None,
                   progress: bool = True, f_px: float = F_PX, noise: str = "variance") -> list:
    """Every object at every noise level, ``trials`` trials each; returns the :class:`Row` list in
    table order. ``noise`` says how the tables' numbers are read (:func:`sigma_px`)."""
    objects = list(objects or sorted(OBJECTS, key=lambda o: OBJECTS[o].table))
    scenes = {o: make_scene(o, f_px) for o in objects}
    jobs = [(o, v, k) for o in objects for v in variances for k in range(trials)]
    it = jobs
    if progress:
        from tqdm import tqdm

        it = tqdm(jobs, desc=f"reproduce breuers ({noise})", unit="trial")
    results: dict = {}
    for o, v, k in it:
        results.setdefault((o, v), []).append(run_trial(scenes[o], v, trial_rng(seed, o, v, k), noise=noise))
    return [summarize(o, v, results[(o, v)], noise) for o in objects for v in variances]


# ---------------------------------------------------------------------------------------------
# output
# ---------------------------------------------------------------------------------------------


def _f(x, nd=2):
    return "–" if x is None else f"{x:.{nd}f}"


def _paper_f(x):
    return "*" if x is None else f"{x:.4f}"


def markdown_tables(rows: list) -> str:
    """Tables 5-7 with the paper's GM and GR columns beside ours."""
    out = []
    titles = {5: "Table 5 — errors in the vertex data of a cube",
              6: "Table 6 — errors in the vertex data of a strut",
              7: "Table 7 — errors in the geometrical data of a t-stiffener"}
    for table in (5, 6, 7):
        sel = [r for r in rows if r.table == table]
        if not sel:
            continue
        out.append(f"### {titles[table]}\n")
        if table == 7:
            out.append("| variance | σ [px] | GM mean [mm] | GM max [mm] | GM max angle e4 [°] | GR mean [mm] | GR max [mm] | "
                       "GR max angle e4 [°] | **ours mean [mm]** | **ours max [mm]** | **ours max angle e4 [°]** | converged |")
            out.append("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
        else:
            out.append("| variance | σ [px] | GM mean [mm] | GM max [mm] | GR mean [mm] | GR max [mm] | "
                       "**ours mean [mm]** | **ours max [mm]** | converged |")
            out.append("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
        for r in sel:
            p = r.paper()
            conv = f"{r.converged}/{r.trials}"
            if table == 7:
                out.append(f"| {r.variance:g} | {sigma_px(r.variance, r.noise):.3f} | {_paper_f(p['paper_gm_mean'])} | {_paper_f(p['paper_gm_max'])} | "
                           f"{_paper_f(p['paper_gm_max_angle'])} | {_paper_f(p['paper_gr_mean'])} | {_paper_f(p['paper_gr_max'])} | "
                           f"{_paper_f(p['paper_gr_max_angle'])} | **{_f(r.ours_mean)}** | **{_f(r.ours_max)}** | "
                           f"**{_f(r.ours_max_angle, 3)}** | {conv} |")
            else:
                out.append(f"| {r.variance:g} | {sigma_px(r.variance, r.noise):.3f} | {_paper_f(p['paper_gm_mean'])} | {_paper_f(p['paper_gm_max'])} | "
                           f"{_paper_f(p['paper_gr_mean'])} | {_paper_f(p['paper_gr_max'])} | **{_f(r.ours_mean)}** | "
                           f"**{_f(r.ours_max)}** | {conv} |")
        out.append("")
    return "\n".join(out)


def text_summary(rows: list) -> str:
    """A compact plain-text table for stdout."""
    lines = [f"{'table':>5} {'object':<12} {'var':>5} {'GM mean':>8} {'ours mean':>9} {'GM max':>8} {'ours max':>9} "
             f"{'conv':>6} {'target':>6}"]
    for r in rows:
        p = r.paper()
        gm = "*" if p["paper_gm_mean"] is None else f"{p['paper_gm_mean']:.3f}"
        gmx = "*" if p["paper_gm_max"] is None else f"{p['paper_gm_max']:.3f}"
        lines.append(f"{r.table:>5} {r.object:<12} {r.variance:>5g} {gm:>8} {_f(r.ours_mean, 3):>9} {gmx:>8} "
                     f"{_f(r.ours_max, 3):>9} {r.converged:>3}/{r.trials:<2} {'ok' if r.meets_targets() else 'MISS':>6}")
    return "\n".join(lines) + "\n"


def write_json(rows: list, path) -> None:
    Path(path).write_text(json.dumps([r.to_dict() for r in rows], indent=2) + "\n")


# ---------------------------------------------------------------------------------------------
# the camera-angle evidence (docs/experiments-breuers.md, "Camera angles")
# ---------------------------------------------------------------------------------------------


def _look_stats(look_world, C, V):
    """(angle between the viewing direction and the direction to the centroid, half-angle of the
    smallest cone about the viewing direction holding every vertex), degrees."""
    look = np.asarray(look_world, float) / np.linalg.norm(look_world)
    D = V - C
    D = D / np.linalg.norm(D, axis=1)[:, None]
    c = V.mean(0) - C
    c = c / np.linalg.norm(c)
    return float(np.degrees(np.arccos(np.clip(c @ look, -1, 1)))), float(np.degrees(np.arccos(np.clip(D @ look, -1, 1)).max()))


def camera_reading_evidence() -> list:
    """For each candidate reading of Table 4's angles: per object the angle from the optical axis to
    the object's centroid and the half-angle needed to see every vertex (degrees).

    Readings: the seed's text as lp.rotations implements it (R_world_ccs = R_z(pan) R_x(tilt)
    R_y(swing), looking along +y_ccs); the best member of that z, x', y'' family over the signs of the
    three angles and the choice of the looking axis (±x, ±y, ±z of the CCS); the seed's printed
    matrix (a z-x-z matrix whose third row, the looking axis, is (sin pan sin tilt, −cos pan sin
    tilt, −cos tilt)); φ-ω-κ (F R_y(pan) R_x(swing) R_z(tilt)); and the reading used here.
    """
    from ..rotations import R_world_ccs_from_pan_tilt_swing

    objs = sorted(OBJECTS.values(), key=lambda o: o.table)
    geo = []
    for o in objs:
        poly = PolyhedronVar(o.name, model=o.model)
        geo.append((o, np.asarray(o.camera_xyz, float), poly.vertices(truth_value(poly)), np.radians(o.pan_swing_tilt)))

    def row(name, look_fn):
        stats = [_look_stats(look_fn(o, p, s, t), C, V) for o, C, V, (p, s, t) in geo]
        return {"reading": name, "objects": [o.name for o, *_ in geo], "centroid_deg": [a for a, _ in stats],
                "cone_deg": [b for _, b in stats]}

    rows = [row("seed text as in lp.rotations: R_z(pan) R_x(tilt) R_y(swing), looks along +y_ccs",
                lambda o, p, s, t: R_world_ccs_from_pan_tilt_swing(p, t, s)[:, 1])]
    best = None
    for sp, st, ss in np.ndindex(2, 2, 2):
        sg = np.array([1, -1])[[sp, st, ss]]
        for axis in range(3):
            for sa in (1, -1):
                fn = (lambda o, p, s, t, sg=sg, axis=axis, sa=sa:
                      sa * (Rz(sg[0] * p) @ Rx(sg[1] * t) @ Ry(sg[2] * s))[:, axis])
                r = row("", fn)
                if best is None or max(r["cone_deg"]) < max(best[0]["cone_deg"]):
                    signs = "".join("+" if x > 0 else "-" for x in sg)
                    best = (r, f"best of the z, x', y'' family: R_z({signs[0]}pan) R_x({signs[1]}tilt) R_y({signs[2]}swing), "
                               f"looks along {'+' if sa > 0 else '-'}{'xyz'[axis]}_ccs")
    best[0]["reading"] = best[1]
    rows.append(best[0])
    rows.append(row("seed's printed matrix (z-x-z), looks along its third row",
                    lambda o, p, s, t: np.array([np.sin(p) * np.sin(t), -np.cos(p) * np.sin(t), -np.cos(t)])))
    rows.append(row("φ-ω-κ: F R_y(pan) R_x(swing) R_z(tilt)", lambda o, p, s, t: (_F @ Ry(p) @ Rx(s) @ Rz(t))[:, 2]))
    rows.append(row("used here: F R_x(swing) R_y(pan) R_z(tilt)",
                    lambda o, p, s, t: R_cam_world_table4(*np.degrees([p, s, t]))[2]))
    # the smallest cone that holds each object from its camera (the best any reading can do)
    mins = []
    for o, C, V, _ in geo:
        D = V - C
        D = D / np.linalg.norm(D, axis=1)[:, None]
        from scipy.optimize import minimize

        def worst(x, D=D):
            u = np.array([np.cos(x[1]) * np.cos(x[0]), np.cos(x[1]) * np.sin(x[0]), np.sin(x[1])])
            return float(np.degrees(np.arccos(np.clip(D @ u, -1, 1))).max())

        m = D.mean(0)
        x0 = (np.arctan2(m[1], m[0]), np.arcsin(m[2] / np.linalg.norm(m)))
        mins.append(minimize(worst, x0, method="Nelder-Mead", options={"xatol": 1e-6, "fatol": 1e-6}).fun)
    rows.append({"reading": "smallest possible (optical axis aimed at the object)", "objects": [o.name for o, *_ in geo],
                 "centroid_deg": [None] * len(geo), "cone_deg": mins})
    return rows


def _evidence_table() -> str:
    ev = camera_reading_evidence()
    names = ev[0]["objects"]
    head = "| reading | " + " | ".join(f"{n}: centroid off axis [°] | {n}: cone for all vertices [°]" for n in names) + " |"
    out = [head, "| --- |" + " ---: | ---: |" * len(names)]
    for r in ev:
        cells = []
        for a, b in zip(r["centroid_deg"], r["cone_deg"]):
            cells += ["–" if a is None else f"{a:.1f}", f"{b:.1f}"]
        out.append(f"| {r['reading']} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def _segments_table(scenes) -> str:
    out = ["| object | visible edges (seed numbering) | partly hidden | vertices in the image (u, v px) |", "| --- | --- | --- | --- |"]
    for sc in scenes:
        vis = [f"{k + 1}" for k, *_ in sc.segments]
        part = [f"{k + 1} ({100 * (t1 - t0):.0f} %)" for k, t0, t1, *_ in sc.segments if t1 - t0 < 0.999]
        q = sc.camera.project(sc.poly.vertices(sc.truth))
        out.append(f"| {sc.obj} | {', '.join(vis)} of {len(sc.poly.model.edges)} | {', '.join(part) or 'none'} | "
                   f"u {q[:, 0].min():.0f}–{q[:, 0].max():.0f}, v {q[:, 1].min():.0f}–{q[:, 1].max():.0f} |")
    return "\n".join(out)


def _comparison(rows: list) -> dict:
    """Figures quoted in the discussion: ratios of our means to the paper's GM and GR means, the
    edge-4 angles, the iteration counts."""
    gm = [(r, r.ours_mean / r.paper()["paper_gm_mean"]) for r in rows
          if r.paper()["paper_gm_mean"] is not None and r.ours_mean is not None]
    gr = [(r, r.ours_mean / r.paper()["paper_gr_mean"]) for r in rows if r.ours_mean is not None]
    st = [r for r in rows if r.object == "t-stiffener" and r.ours_max_angle is not None]
    its = [r.iterations for r in rows if r.converged]
    return {
        "gm_lo": min(x for _, x in gm), "gm_hi": max(x for _, x in gm),
        "gm_below": sum(x <= 1 for _, x in gm), "gm_n": len(gm),
        "gr_hi": max(x for _, x in gr), "gr_below": sum(x <= 1 for _, x in gr), "gr_n": len(gr),
        "ang_gm": sum(r.ours_max_angle <= r.paper()["paper_gm_max_angle"] for r in st),
        "ang_gr": sum(r.ours_max_angle <= r.paper()["paper_gr_max_angle"] for r in st), "ang_n": len(st),
        "it_lo": min(a for a, _ in its) if its else 0, "it_hi": max(b for _, b in its) if its else 0,
    }


def _comparison_sentence(rows: list, reading: str) -> str:
    c = _comparison(rows)
    return (f"With {reading}, our mean vertex error is {c['gm_lo']:.2f}-{c['gm_hi']:.2f} times the paper's GM mean "
            f"(at or below it in {c['gm_below']} of {c['gm_n']} rows) and at most {c['gr_hi']:.2f} times its GR mean "
            f"(at or below it in {c['gr_below']} of {c['gr_n']} rows); our largest edge-4 direction error is at or below "
            f"GM's in {c['ang_gm']} and GR's in {c['ang_gr']} of {c['ang_n']} rows.")


def markdown_page(rows: list, trials: int, seed: int, alt_rows: list | None = None, noise: str = "variance") -> str:
    """The whole docs/experiments-breuers.md page: setup, conventions, the tables and the discussion.

    ``rows`` are the main tables (noise read as ``noise``); ``alt_rows``, if given, the same
    experiment with the other reading of the tables' noise number."""
    scenes = [make_scene(o) for o in sorted(OBJECTS, key=lambda o: OBJECTS[o].table)]
    reading = {"variance": "σ = sqrt(the table's number), i.e. the number is a variance in px² (the issue's reading)",
               "std": "σ = the table's number in px"}
    alt_noise = "std" if noise == "variance" else "variance"
    met = [r for r in rows if r.meets_targets()]
    conv_all = all(r.converged == r.trials for r in rows + list(alt_rows or []))
    alt, alt_sentence = "", ""
    if alt_rows:
        alt = (f"\n## The same with the other reading: {reading[alt_noise]}\n\n"
               + markdown_tables(alt_rows).replace("### Table", "### (other reading) Table"))
        alt_sentence = " " + _comparison_sentence(alt_rows, reading[alt_noise].split(",")[0])
    c = _comparison(rows)
    return PAGE.format(
        trials=trials, seed=seed, f_px=F_PX, main_reading=reading[noise],
        tables=markdown_tables(rows), alt=alt,
        n_met=len(met), n_rows=len(rows),
        conv=("every trial of every row converged, in both readings" if conv_all
              else "NOT every trial converged (see the converged columns)"),
        it_lo=c["it_lo"], it_hi=c["it_hi"],
        main_sentence=_comparison_sentence(rows, reading[noise].split(",")[0]), alt_sentence=alt_sentence,
        segments=_segments_table(scenes), evidence=_evidence_table(),
        models="\n".join(f"- **{m.name}** — dimensions {', '.join(f'{n} = {v:g} mm' for n, v in zip(m.dim_names, m.design))}. "
                         f"{m.description}" for m in (CUBE, T_STIFFENER, STRUT)),
    )


PAGE = """# Seed 000 §2.8 — geometrical matching of a cube, a t-stiffener and a strut

Reproduction of the numerical experiment of Breuers (Eindhoven VSS, 1994; seed
`000_4a4d336eec088eb0.txt` §2.8, Tables 3-7): single line-segment images of three polyhedral
objects, endpoint noise of four levels, {trials} trials each; the paper compares its Geometrical
Matching (GM, iterative model fitting) with its Geometrical Reconstruction (GR, rule-based).
We fit the variable-dimension polyhedral model with `lp`'s least-squares adjustment, the segment
endpoints being points on the edges' lines (non-corresponding observations).

This page is written by

    lp reproduce breuers [--json PATH] [--trials {trials}] [--seed {seed}]

(the numbers below: `--trials {trials} --seed {seed}`; the run takes a few seconds). Code:
`primitives/polyhedra.py` (models, edge curves, hidden lines), `lp/experiments/breuers.py`
(setup, trials, this page); tests: `tests/test_breuers.py`.

## Setup

**Objects** (Table 3, the model of Table 1 and the degrees of freedom of Appendix A). Each object
is a `primitives.polyhedra.PolyhedronVar`: vertices are functions of named dimensions in the
object frame, edges are vertex pairs, faces are planar polygons used only for hidden-line removal.
The truth is the design at the identity pose, i.e. the object frame is Table 3's coordinate frame.

{models}

The t-stiffener is "visible length in positive x-direction is 3000 mm" in Table 3; we take a
stiffener of length 3000 whose far end is in the image (the distance relation of Table 1 allows
3000-15000 mm).

**Pose: on the ground plane.** From one image the size and the distance of an object of unknown
dimensions cannot be separated. The seed's knowledge base supplies the missing a priori geometrical
data (Table 1 `set-parameters`: edge 5 in the ground plane z = 0, edges 1 and 7 vertical), so the
pose is `ground`: X0, Y0 and the heading (a rotation about the vertical object z axis); the
object's height and tilt are those of an object standing on the floor. Unknowns: cube 3 + 3,
t-stiffener 4 + 3, strut 3 + 3.

**Cameras** (Table 4): projection centres as given; 512 × 512 px; principal point at the image
centre; no distortion; **f = {f_px:g} px**. The seed gives no focal length. Figs. 17-20 are drawn on
axes from −3 to 3 (mm on a 6 mm sensor, presumably); their OCR shows the cube about a third of the
frame wide, just above the centre, the strut near the centre and the t-stiffener across most of the
frame. f = {f_px:g} px (8.2 mm on a 6 mm / 512 px sensor) gives that framing and is about the
largest focal length that keeps the whole t-stiffener in the image (the limit is 775 px). The same
camera model serves all three objects. The angles are read as described in *Camera angles* below.

**Images.** The visible part of every edge is a line segment: an edge point is visible when it is in
front of the camera, inside the image (1 px margin) and the ray to it does not cross a face strictly
inside (ray casting against every face not containing the edge; this is back-face culling for the
convex cube and handles the plates of the t-stiffener and the strut). An edge split by an occluder
keeps its longest visible run.

{segments}

**Noise.** Both endpoints of every segment get independent normal noise in u and v. Main tables:
{main_reading}. The trial noise comes from `numpy.random.default_rng([seed, object, variance,
trial])`, so any subset of the experiment gives the same numbers.

**Adjustment.** One `PolyEdgePoints` batch per image: each noisy endpoint is a point on its edge's
line with its own latent curve parameter t (eliminated by Schur complement), σ = the noise σ of the
row; the camera is held fixed; Levenberg-Marquardt (`lp.problem.SolveOptions(method="lm")`, step
tolerance 1e-3 σ). The endpoints are the observations because the simulated noise is on the
endpoints: points interpolated along a noisy segment are exact functions of its two endpoints and
would count the same information several times. The start is the same rough guess in every trial:
every dimension 10 % off (alternately up and down), the position shifted by 10 % of the largest
dimension in X and −5 % in Y, the heading 5° off.

**Errors.** Per converged trial, the distance of every model vertex from its true position
(8 vertices for the cube and the t-stiffener, 4 for the strut, hidden ones included). *mean* and
*max* are over all vertices of all converged trials. For the t-stiffener the *max angle* is the
largest angle, over the trials, between the estimated and the true direction of edge 4 (v6–v7, the
flange edge on the camera's side). "converged" counts trials whose adjustment met its stopping test.

## Results ({main_reading})

{tables}{alt}

## Targets

- 100 % convergence: {conv} (the paper's GM failed on the strut at variances 2 and 1).
- Mean vertex error at or below the paper's GM: met in {n_met} of {n_rows} rows of the main tables
  (rows where the paper has no GM value count as met when every trial converged).

## Differences with the paper

Our adjustment converges in every trial, the strut at variances 2 and 1 included, where the
paper's GM had "no data available due to convergence problems"; the start is the same rough guess
throughout and Levenberg-Marquardt needs {it_lo}-{it_hi} iterations. {main_sentence}{alt_sentence}

The paper's errors grow in proportion to the table's number (the cube's GM mean: 1.97, 3.36, 8.68,
17.23 mm for 0.25, 0.5, 1, 2, i.e. doubling per step), which is how the error of a least-squares
estimate grows with the noise *standard deviation*; with σ = sqrt(variance) it would grow by √2 per
step, as ours does in the main tables. The column unit is "[pixel]", not px². So the paper's
"variance" is most likely σ in px, and then our noise at 0.5 and 0.25 in the main tables is √2 and
2 times the paper's (and at 2 it is 1/√2 of it): the main tables are harder than the paper's at low
noise and easier at high noise; at 1 the two readings agree. Read as σ, the ratios of our means
to GM's (above) scatter around 1. We do not use the segment endpoints as vertex correspondences (the paper
does not say what its GM compares): the position of an endpoint along its edge carries no
information for us, only its distance from the edge's line. The vertex errors scale with 1/f, and
the seed gives no focal length, so our {f_px:g} px (chosen for the framing of Figs. 17-20, not for
the errors) is a source of difference of unknown size. The paper's max columns are over 25 trials
of its own noise; maxima of 25 × 8 samples fluctuate much more than means.

## Camera angles

Table 4 gives pan, swing and tilt. §2.2 of the seed says the camera frame starts parallel to the
world frame and turns about its z axis, its new x axis and its new y axis; its printed matrix is
garbled by the OCR but is a z-x-z product (pan and swing enter only as rotations about the vertical
and the optical axis). `lp.rotations.R_cam_world_from_pan_tilt_swing` implements the text
(`R_world_ccs = R_z(pan) R_x(tilt) R_y(swing)`, looking along +y of the CCS). With Table 4's numbers
the text's reading puts every object behind the camera, and no member of its family (any signs of
the three angles, any camera axis as the viewing direction) sees the cube and the t-stiffener
within 34° of its axis, i.e. with less than a third of our focal length and the objects in the
corners of the image, unlike Figs. 17-20. The table gives, for
each reading, the angle between the optical axis and the direction to the object's centroid and the
half-angle of the cone about the optical axis that contains every vertex (a 512 px image with f =
700 px shows ±20° at its edges):

{evidence}

Only readings in which pan and swing tilt the nadir-looking camera about the two horizontal axes
and tilt turns it about its optical axis put all three objects in view; the two orders of the first
two turns fit almost equally well. We use

    R_world_cam = F · R_x(swing) · R_y(pan) · R_z(tilt),   F = diag(1, −1, −1)  (OpenCV camera frame)

— a camera looking straight down with image x along world X and image rows along −Y, turned about
its x axis by swing, its new y axis by pan and its optical axis by tilt — because it needs the
smallest cones (3.4° more than the smallest possible for the cube, 1.5° for the strut, 2.7° for the
t-stiffener) and because it puts the cube in
the upper half of the image, the t-stiffener's long edges rising to the right and the strut near
the centre, as the OCR of Figs. 17-20 shows them; with it the strut and the t-stiffener appear
with their verticals within 13° and 5° of the image vertical. This reading lives in
`lp.experiments.breuers.R_cam_world_table4`; `lp.rotations` and docs/conventions.md are unchanged,
because the evidence fixes the looking direction but not the text's order of rotations, so the
general pan/tilt/swing convention stays as written until a cleaner source settles it. The vertex
errors depend on the viewing geometry, so a different reading would change our numbers (not the
paper's).
"""


def cmd_reproduce(args) -> int:
    """``lp reproduce breuers``: the main tables with ``--noise`` (default: variance), the other
    reading too when the Markdown page is written; JSON rows of the main tables."""
    from ..cli import EXIT_OK, _write
    from ..errors import InputError

    if args.trials < 1:
        raise InputError(None, "--trials", f"needs at least 1 trial, not {args.trials}")
    noise = getattr(args, "noise", "variance")
    rows = run_experiment(trials=args.trials, seed=args.seed, progress=not args.quiet, noise=noise)
    if not args.quiet:
        sys.stdout.write(f"noise: {noise} reading (sigma = {'sqrt(number)' if noise == 'variance' else 'number'} px)\n")
        sys.stdout.write(text_summary(rows))
    if args.markdown and args.markdown != "-":
        other = "std" if noise == "variance" else "variance"
        alt = run_experiment(trials=args.trials, seed=args.seed, progress=not args.quiet, noise=other)
        page = markdown_page(rows, args.trials, args.seed, alt, noise)
        _write(args.markdown, lambda p: p.write_text(page), "Markdown page")
    if args.json:
        _write(args.json, lambda p: write_json(rows, p), "JSON rows")
    return EXIT_OK
