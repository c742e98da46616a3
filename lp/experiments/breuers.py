"""Seed 000 §2.8 (Breuers, Eindhoven VSS): geometrical matching of a cube, a t-stiffener and a strut
from one line-segment image each, against the paper's GM and GR results (Tables 5-7).

Setup (docs/experiments-breuers.md says why each choice was made):

- objects: :data:`CUBE`, :data:`T_STIFFENER`, :data:`STRUT`, the polyhedra of the knowledge-base fixture
  :data:`KNOWLEDGE_BASE` (:func:`lp.vss.polyhedron.polyhedral_model`), with the design dimensions of
  Table 3, at the identity pose (their frames are Table 3's coordinates); read when this module is
  imported, from the repository's fixtures/ (a source checkout, as :mod:`lp.sim.cases`);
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
  trials of the angle between the estimated and the true direction of edge 4 (degrees);
- the Cramér-Rao prediction of every row (:func:`crb_prediction`): the adjustment's covariance at the
  truth propagated to the vertices, the expected mean vertex error of an efficient unbiased estimator
  and the 95 % range of a 25-trial mean; :func:`efficiency_check` tests the adjustment against it by
  Monte-Carlo, :meth:`Row.f_for_gm_px` gives the focal length at which it would equal GM's mean.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lp.primitives.polyhedra import PolyEdgePoints, PolyhedronVar, noisy_segments, visible_segments

from lp.camera import Camera, Intrinsics, Pose
from lp.errors import LpError
from lp.outputs import roundoff
from lp.observations import View
from lp.problem import Problem, SolveOptions
from lp.rotations import Rx, Ry, Rz
from lp.sim.curves import camera_variables
from lp.variables import Values
from lp.vss.models_toml import load_knowledge_base
from lp.vss.polyhedron import load_polyhedra
from lp.vss.reconstruct import View as GRView
from lp.vss.reconstruct import reconstruct_views
from lp.vss.rules import GROptions
from lp.vss.segments import Segment

#: the knowledge base the three objects come from (seed 000 Appendix A, Table 1; docs/vss.md)
KNOWLEDGE_BASE = Path(__file__).resolve().parent.parent.parent / "fixtures" / "vss" / "model.opc"

#: what the experiment's page says of each object
DESCRIPTIONS = {
    "cube": (
        "Box on the ground (Appendix A type 6: dof v8−v1 = length along x, v5−v8 = width along y, "
        "v7−v8 = height). Vertices v1 (0,W,0), v2 (0,W,H), v3 (0,0,H), v4 (0,0,0), v5 (L,0,0), "
        "v6 (L,0,H), v7 (L,W,H), v8 (L,W,0): Table 3's v1 = (0,500,0), v3 = (0,0,500), v5 = (500,0,0)."
    ),
    "t-stiffener": (
        "Web and flange plates (Table 1: 8 vertices, 7 edges, 2 faces; Appendix A type 1: dof v1−v2 "
        "length, v1−v4 height, v4−v5 and v4−v6 the two flange halves). Web v1 (0,0,0), v2 (L,0,0), "
        "v3 (L,0,H), v4 (0,0,H); flange v5 (0,b1,H), v6 (0,−b2,H), v7 (L,−b2,H), v8 (L,b1,H). Edge 5 "
        "(v1–v2) lies in the ground plane, edges 1 and 7 are vertical (Table 1 set-parameters)."
    ),
    "strut": (
        "A flat rectangular bar leaning on its bottom edge (Appendix A type 4: dof v4−v3 = width, "
        "v4−v1 = the long side, here its horizontal run and its height, perpendicular to the bottom "
        "edge by construction). v1 (0,0,0), v2 (w,0,0), v3 (w,run,h), v4 (0,run,h) = Table 3."
    ),
}

#: name -> :class:`lp.primitives.polyhedra.PolyhedralModel` of the three objects
MODELS = load_polyhedra(KNOWLEDGE_BASE, ("cube", "t-stiffener", "strut"), DESCRIPTIONS)
#: the cube, t-stiffener and strut of the knowledge base as polyhedra
CUBE, T_STIFFENER, STRUT = MODELS["cube"], MODELS["t-stiffener"], MODELS["strut"]
#: name -> :class:`lp.vss.knowledge.ObjectModel` of the knowledge base (what GR reads)
KB_MODELS = load_knowledge_base(KNOWLEDGE_BASE)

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
class GRTrial:
    """GR on one trial's image (:func:`gr_trial`): ``ok`` (a start came out), ``problem`` (why
    not), the ``vertex_errors`` (mm) of the vertices GR derived (``vertices``, 1-based), the angle
    error of edge 4's direction as GR derived it (t-stiffener; None elsewhere or when underived),
    the fitted ``start`` (ambient value) and the adjustment from it (``gm_converged``,
    ``gm_iterations``; ``gm_vertex_errors`` against the truth)."""

    ok: bool
    problem: str | None = None
    vertices: tuple = ()
    vertex_errors: np.ndarray | None = None
    angle_error_deg: float | None = None
    start: np.ndarray | None = None
    gm_converged: bool | None = None
    gm_iterations: int = 0
    gm_vertex_errors: np.ndarray | None = None


@dataclass
class TrialResult:
    """One trial: convergence, iterations, and (when converged) the vertex and edge-4 angle errors;
    ``gr`` the :class:`GRTrial` on the same noisy segments (None when GR was not run)."""

    converged: bool
    message: str
    iterations: int = 0
    vertex_errors: np.ndarray | None = None
    angle_error_deg: float | None = None
    value: np.ndarray | None = None
    gr: GRTrial | None = None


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


def gr_segments(edge_index, q) -> tuple:
    """The :class:`lp.vss.segments.Segment` list (1-based model edges) of :func:`noisy_segments`'
    ``(edge_index, q)``: consecutive rows of q are a segment's two endpoints."""
    return tuple(Segment(int(edge_index[2 * j]) + 1, q[2 * j], q[2 * j + 1]) for j in range(len(edge_index) // 2))


def gr_reconstruct(scene: Scene, edge_index, q, sigma: float, options=None):
    """GR (:func:`lp.vss.reconstruct.reconstruct_views`) of the scene's object from noisy segments
    whose endpoints have σ ``sigma`` px: the :class:`lp.vss.reconstruct.Reconstruction`."""
    view = GRView(scene.camera, gr_segments(edge_index, q), float(sigma))
    return reconstruct_views(KB_MODELS[scene.obj], [view], options, pose=scene.poly.pose)


def gr_trial(scene: Scene, edge_index, q, sigma: float, gm: bool = True, options: SolveOptions | None = None,
             gr_options=None) -> GRTrial:
    """GR on one noisy image and, with ``gm``, the adjustment from GR's start (GR → GM), with
    ``options`` as :func:`fit`'s; a :class:`GRTrial`."""
    rec = gr_reconstruct(scene, edge_index, q, sigma, gr_options)
    V = scene.poly.vertices(scene.truth)
    verts = tuple(sorted(rec.gr.vertices))
    errs = np.array([np.linalg.norm(rec.gr.vertices[k] - V[k - 1]) for k in verts]) if verts else np.zeros(0)
    ang = None
    if scene.obj == "t-stiffener":
        d = rec.gr.edges[ANGLE_EDGE + 1].direction
        if d is not None:
            a, b = scene.poly.model.edges[ANGLE_EDGE]
            w = V[b] - V[a]
            ang = float(np.degrees(np.arccos(min(1.0, abs(float(d @ w)) / (np.linalg.norm(d) * np.linalg.norm(w))))))
    if not rec.ok:
        return GRTrial(False, rec.problem, verts, errs, ang)
    out = GRTrial(True, None, verts, errs, ang, rec.start.value)
    if gm:
        try:
            sol = fit(scene, edge_index, q, sigma if sigma > 0 else 1.0, start=rec.start.value, options=options)
            out.gm_converged, out.gm_iterations = bool(sol.converged), int(sol.iterations)
            if sol.converged:
                out.gm_vertex_errors = vertex_errors(scene.poly, sol.values[scene.poly], scene.truth)
        except LpError:
            out.gm_converged = False
    return out


def run_trial(scene: Scene, variance: float, rng: np.random.Generator, options: SolveOptions | None = None,
              noise: str = "variance", gr: bool = False) -> TrialResult:
    """One noisy image (the table's noise number ``variance``, read as ``noise``) and its adjustment
    from the hand-made start (:func:`initial_value`); with ``gr`` also GR on the same noisy
    segments and the adjustment from GR's start (:func:`gr_trial`, in ``TrialResult.gr``)."""
    sigma = sigma_px(variance, noise)
    e, q = noisy_segments(scene.segments, sigma, rng)
    g = gr_trial(scene, e, q, sigma, options=options) if gr else None
    try:
        sol = fit(scene, e, q, sigma if sigma > 0 else 1.0, options=options)
    except LpError as exc:
        return TrialResult(False, str(exc), gr=g)
    v = sol.values[scene.poly]
    if not sol.converged:
        return TrialResult(False, sol.message, sol.iterations, value=v, gr=g)
    ang = edge_angle_error_deg(scene.poly, v, scene.truth, ANGLE_EDGE) if scene.obj == "t-stiffener" else None
    return TrialResult(True, sol.message, sol.iterations, vertex_errors(scene.poly, v, scene.truth), ang, v, gr=g)


def trial_rng(seed: int, obj: str, variance: float, trial: int) -> np.random.Generator:
    """The noise generator of one trial: fixed by (seed, object, variance, trial) alone, so any subset
    of the experiment reproduces the same numbers."""
    oi = list(OBJECTS).index(obj)
    vi = int(round(variance * 10000))
    return np.random.default_rng([seed, oi, vi, trial])


# ---------------------------------------------------------------------------------------------
# the Cramér-Rao prediction: what an efficient unbiased estimator achieves on this setup
# ---------------------------------------------------------------------------------------------

#: Gaussian draws behind every Cramér-Rao prediction: at least CRB_GROUPS groups of ``trials`` draws
#: (the spread of a ``trials``-trial mean) and at least CRB_DRAWS draws in all (the expected value);
#: fixed seed, so the page is reproducible
CRB_GROUPS = 4000
CRB_DRAWS = 100000
CRB_SEED = 20240
#: the image half-width (px) a vertex may use: the image spans [−0.5, 511.5] and the visibility test
#: keeps a 1 px margin, so |u − cx| ≤ 255 and |v − cy| ≤ 255
_HALF_FRAME_PX = (WIDTH - 0.5 - 1.0) - (WIDTH - 1) / 2


def vertex_jacobian(poly: PolyhedronVar, value, h: float = 1e-4) -> np.ndarray:
    """∂(world vertices)/∂(tangent) of a polyhedron at ``value``: (n_vertices, 3, tangent_dim), by
    central differences through the retraction (the vertices are at most quadratic in the tangent
    components, so the step ``h`` is not critical)."""
    n = poly.tangent_dim
    J = np.zeros(poly.vertices(value).shape + (n,))
    for i in range(n):
        d = np.zeros(n)
        d[i] = h
        J[:, :, i] = (poly.vertices(poly.retract(value, d)) - poly.vertices(poly.retract(value, -d))) / (2 * h)
    return J


def truth_covariance(scene: Scene, sigma: float) -> np.ndarray:
    """Covariance (tangent_dim × tangent_dim) of the polyhedron's dimensions and ground pose at the
    truth: the a priori covariance of the adjustment of the noise-free segment endpoints with image σ
    ``sigma`` (px). For Gaussian endpoint noise this is the Cramér-Rao bound of the experiment (the
    latent position of each endpoint along its edge is a nuisance parameter, eliminated exactly)."""
    e, q = noisy_segments(scene.segments, 0.0, None)
    sol = fit(scene, e, q, sigma, start=scene.truth, options=SolveOptions(method="lm", xtol=1e-10, max_iterations=20))
    idx = sol.analyzed.full_index(scene.poly)
    return sol.covariance(scale_by_sigma0=False)[np.ix_(idx, idx)]


@dataclass(frozen=True)
class CrbPrediction:
    """The predicted vertex errors of an efficient unbiased estimator (errors N(0, CRB)) in one row.

    ``mean``: E[mean over the vertices of ‖δv‖] (mm), the statistic the tables report; ``lo``, ``hi``:
    the central 95 % range of that mean over ``trials`` trials; ``rms``: sqrt(E[mean ‖δv‖²]) (mm);
    ``draws``: the number of Gaussian draws behind them."""

    mean: float
    lo: float
    hi: float
    rms: float
    trials: int
    draws: int


def _sqrt_cov(C: np.ndarray) -> np.ndarray:
    """A square root L of a covariance, C = L Lᵀ (eigen-decomposition; tolerates rank deficiency)."""
    w, U = np.linalg.eigh(0.5 * (C + C.T))
    return U * np.sqrt(np.clip(w, 0.0, None))


def crb_prediction(C: np.ndarray, J: np.ndarray, trials: int = TRIALS, groups: int = CRB_GROUPS,
                   seed: int = CRB_SEED) -> CrbPrediction:
    """:class:`CrbPrediction` of the parameter covariance ``C`` propagated to the vertices by ``J``
    (:func:`vertex_jacobian`): ``groups × trials`` Gaussian draws of the parameter error (``groups``
    raised so that there are at least :data:`CRB_DRAWS`), each giving the mean over the vertices of ‖J_k δ‖."""
    groups = max(groups, -(-CRB_DRAWS // trials))
    L = _sqrt_cov(C)
    rng = np.random.default_rng(seed)
    per_trial, sq = [], []
    for start in range(0, groups * trials, 20000):
        m = min(20000, groups * trials - start)
        dv = np.einsum("kij,sj->ski", J, rng.standard_normal((m, C.shape[0])) @ L.T)
        err = np.linalg.norm(dv, axis=2)
        per_trial.append(err.mean(axis=1))
        sq.append((err**2).mean(axis=1))
    per_trial = np.concatenate(per_trial)
    lo, hi = np.quantile(per_trial.reshape(groups, trials).mean(axis=1), [0.025, 0.975])
    return CrbPrediction(float(per_trial.mean()), float(lo), float(hi), float(np.sqrt(np.concatenate(sq).mean())), trials,
                         groups * trials)


def predicted_rms(C: np.ndarray, J: np.ndarray) -> float:
    """RMS vertex error sqrt(E[mean over vertices ‖δv‖²]) of errors N(0, C), exactly:
    sqrt(trace(A C) / n_vertices) with A = Σ_k J_kᵀ J_k."""
    A = np.einsum("kin,kim->nm", J, J)
    return float(np.sqrt(np.trace(A @ C) / J.shape[0]))


def rms_ratio_band(C: np.ndarray, J: np.ndarray, n_trials: int, level: float = 0.95, draws: int = 20000,
                   seed: int = CRB_SEED) -> tuple:
    """Central ``level`` range of (empirical RMS vertex error of ``n_trials`` trials) / :func:`predicted_rms`
    when the errors are N(0, C). The sum of squared vertex errors of a trial is δᵀAδ = Σ λ_i z_i² with
    λ the eigenvalues of Lᵀ A L (C = L Lᵀ), so the ``n_trials``-trial mean is Σ λ_i χ²(n_trials) / n_trials;
    that distribution is sampled exactly."""
    L = _sqrt_cov(C)
    A = np.einsum("kin,kim->nm", J, J)
    lam = np.clip(np.linalg.eigvalsh(L.T @ A @ L), 0.0, None)
    rng = np.random.default_rng(seed)
    s = rng.chisquare(n_trials, size=(draws, lam.size)) @ lam / n_trials
    a = (1.0 - level) / 2
    return tuple(float(x) for x in np.sqrt(np.quantile(s, [a, 1.0 - a]) / lam.sum()))


def framing_limit_f_px(obj: str) -> float:
    """The largest focal length (px) that keeps every vertex of an object inside the image (with the
    visibility test's 1 px margin) from Table 4's camera, principal point at the centre."""
    sc = make_scene(obj)
    p = sc.camera.pose.to_cam(sc.poly.vertices(sc.truth))
    return float(_HALF_FRAME_PX / np.abs(p[:, :2] / p[:, 2:3]).max())


def crb_focal_scaling(obj: str, sigma: float = 1.0, f_values=(350.0, 500.0, 700.0, 775.0)) -> list:
    """(f, CRB mean) of an object at image σ ``sigma`` for several focal lengths at the fixed Table 4
    pose, to check that the predicted errors scale like 1/f (the product f · CRB mean is then constant)."""
    out = []
    for f in f_values:
        sc = make_scene(obj, f)
        out.append((float(f), crb_prediction(truth_covariance(sc, sigma), vertex_jacobian(sc.poly, sc.truth)).mean))
    return out


@dataclass
class Row:
    """One line of Tables 5-7: one object at one variance, with its Cramér-Rao prediction ``crb``."""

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
    crb: CrbPrediction | None = None
    f_px: float = F_PX
    gr_trials: int = 0
    gr_success: int = 0
    ours_gr_mean: float | None = None
    ours_gr_max: float | None = None
    ours_gr_max_angle: float | None = None
    gr_vertices: int = 0
    gr_gm_converged: int = 0
    gr_gm_same: int = 0
    gr_failures: list = field(default_factory=list)

    @property
    def converged_fraction(self) -> float:
        """Converged trials / trials."""
        return self.converged / self.trials if self.trials else float("nan")

    def paper(self) -> dict:
        """The paper's values of this row (``paper_gm_mean`` … ``paper_gr_max_angle``; None where it has none)."""
        p = PAPER[self.object].get(self.variance)
        keys = ("paper_gm_mean", "paper_gm_max", "paper_gr_mean", "paper_gr_max", "paper_gm_max_angle", "paper_gr_max_angle")
        vals = list(p) if p is not None else []
        vals += [None] * (len(keys) - len(vals))
        return dict(zip(keys, vals))

    def f_for_gm_px(self) -> float | None:
        """The focal length (px) at which the CRB mean of this row would equal the paper's GM mean
        (the predicted errors scale like 1/f at a fixed pose and pixel noise); None without a GM value."""
        gm = self.paper()["paper_gm_mean"]
        return None if gm is None or self.crb is None else self.f_px * self.crb.mean / gm

    def to_dict(self) -> dict:
        """The JSON row (keys listed on docs/experiments-breuers.md)."""
        d = {"table": self.table, "object": self.object, "variance": self.variance}
        p = self.paper()
        d.update({k: p[k] for k in ("paper_gm_mean", "paper_gm_max", "paper_gr_mean", "paper_gr_max")})
        d.update({"ours_mean": self.ours_mean, "ours_max": self.ours_max, "converged_fraction": self.converged_fraction})
        d.update({"paper_gm_max_angle": p["paper_gm_max_angle"], "paper_gr_max_angle": p["paper_gr_max_angle"],
                  "ours_max_angle": self.ours_max_angle, "ours_mean_angle": self.ours_mean_angle,
                  "sigma_px": sigma_px(self.variance, self.noise), "noise_reading": self.noise, "trials": self.trials,
                  "focal_length_px": self.f_px})
        c = self.crb
        d.update({"crb_mean": c and c.mean, "crb_mean_lo": c and c.lo, "crb_mean_hi": c and c.hi,
                  "crb_rms": c and c.rms, "f_px_crb_equals_gm": self.f_for_gm_px()})
        d.update({"ours_gr_mean": self.ours_gr_mean, "ours_gr_max": self.ours_gr_max,
                  "ours_gr_max_angle": self.ours_gr_max_angle, "gr_trials": self.gr_trials, "gr_success": self.gr_success,
                  "gr_vertices": self.gr_vertices, "gr_gm_converged": self.gr_gm_converged,
                  "gr_gm_same_minimum": self.gr_gm_same})
        return d

    def meets_targets(self) -> bool:
        """100 % convergence and mean vertex error at or below the paper's GM (when it has one)."""
        gm = self.paper()["paper_gm_mean"]
        return self.converged == self.trials and (gm is None or (self.ours_mean is not None and self.ours_mean <= gm))


def summarize(obj: str, variance: float, results: list, noise: str = "variance", crb: CrbPrediction | None = None,
              f_px: float = F_PX) -> Row:
    """The :class:`Row` of one object and noise level from its trials (and its Cramér-Rao prediction)."""
    ok = [r for r in results if r.converged]
    its = [r.iterations for r in ok]
    errs = np.concatenate([r.vertex_errors for r in ok]) if ok else np.zeros(0)
    angles = [r.angle_error_deg for r in ok if r.angle_error_deg is not None]
    grs = [r.gr for r in results if r.gr is not None]
    gok = [g for g in grs if g.ok]
    gerr = np.concatenate([g.vertex_errors for g in gok]) if gok else np.zeros(0)
    gang = [g.angle_error_deg for g in gok if g.angle_error_deg is not None]
    same = 0
    for r in results:       # the adjustment from GR's start ends where the hand-made start's does (1e-3 mm)
        g = r.gr
        if g is not None and g.gm_converged and r.converged and np.abs(g.gm_vertex_errors - r.vertex_errors).max() <= GR_GM_SAME_MM:
            same += 1
    gr_fields = dict(
        gr_trials=len(grs), gr_success=len(gok), ours_gr_mean=float(gerr.mean()) if gerr.size else None,
        ours_gr_max=float(gerr.max()) if gerr.size else None, ours_gr_max_angle=float(max(gang)) if gang else None,
        gr_vertices=max((len(g.vertices) for g in gok), default=0),
        gr_gm_converged=sum(1 for g in gok if g.gm_converged), gr_gm_same=same,
        gr_failures=[g.problem for g in grs if not g.ok])
    return Row(
        table=OBJECTS[obj].table, object=obj, variance=float(variance), trials=len(results), converged=len(ok),
        ours_mean=float(errs.mean()) if errs.size else None, ours_max=float(errs.max()) if errs.size else None,
        ours_max_angle=float(max(angles)) if angles else None,
        ours_mean_angle=float(np.mean(angles)) if angles else None,
        failures=[r.message for r in results if not r.converged], noise=noise,
        iterations=(min(its), max(its)) if its else (0, 0), crb=crb, f_px=f_px, **gr_fields,
    )


#: the adjustments from GR's start and from the hand-made start reach "the same minimum" when their
#: vertex errors differ by at most this (mm; both stop at steps below 1e-3 σ)
GR_GM_SAME_MM = 0.1


def run_experiment(trials: int = TRIALS, seed: int = 2024, variances=VARIANCES, objects=None,
                   progress: bool = True, f_px: float = F_PX, noise: str = "variance", gr: bool = True, *,
                   workers: int | None = 1, scheduler: str | None = None, job_timeout: float | None = None) -> list:
    """Every object at every noise level, ``trials`` trials each; returns the :class:`Row` list in
    table order, each with its Cramér-Rao prediction (:func:`crb_prediction`). ``noise`` says how the
    tables' numbers are read (:func:`sigma_px`). With ``progress`` a bar counts the trials on stderr,
    if stderr is a terminal (:func:`lp.progress.progress`). With ``gr`` (default) every trial also runs
    GR on the same noisy segments and the adjustment from GR's start (:func:`gr_trial`): the rows'
    ``ours_gr_*`` and ``gr_*`` fields; the GM figures do not depend on it (same draws).

    Every trial is one job of :func:`lp.jobs.run_jobs` (``workers``, ``scheduler``, ``job_timeout``
    as there; default in this process): its noise comes from :func:`trial_rng` (seed, object,
    variance, trial) alone, so the tables do not depend on the number of workers. A job that failed
    or timed out counts as a trial that did not converge, with its error as the message."""
    from lp.jobs import run_jobs

    objects = list(objects or sorted(OBJECTS, key=lambda o: OBJECTS[o].table))
    scenes = {o: make_scene(o, f_px) for o in objects}
    jobs = [(o, v, k, seed, f_px, noise, gr) for o in objects for v in variances for k in range(trials)]
    out = run_jobs(trial_job, jobs, workers=workers, scheduler=scheduler, job_timeout=job_timeout,
                   progress=progress, desc=f"reproduce breuers ({noise})")
    results: dict = {}
    for (o, v, *_), r in zip(jobs, out):
        failed = f"{r.status}: {r.error}"
        results.setdefault((o, v), []).append(
            r.value if r.ok else TrialResult(False, failed, gr=GRTrial(False, failed) if gr else None))
    jac = {o: vertex_jacobian(scenes[o].poly, scenes[o].truth) for o in objects}
    crb = {(o, v): crb_prediction(truth_covariance(scenes[o], sigma_px(v, noise)), jac[o], trials=trials)
           for o in objects for v in variances}
    return [summarize(o, v, results[(o, v)], noise, crb[(o, v)], f_px) for o in objects for v in variances]


def trial_job(index: int, job: tuple) -> TrialResult:
    """The job of one trial for :func:`lp.jobs.run_jobs`: ``job = (object, variance, trial, seed,
    f_px, noise, gr)`` -> :func:`run_trial` with :func:`trial_rng`; the object's scene is built once
    per process (:func:`lp.jobs.once`)."""
    from lp.jobs import once

    o, v, k, seed, f_px, noise, gr = job
    scene = once(("breuers-scene", o, float(f_px)), lambda: make_scene(o, f_px))
    return run_trial(scene, v, trial_rng(seed, o, v, k), noise=noise, gr=gr)


# ---------------------------------------------------------------------------------------------
# output
# ---------------------------------------------------------------------------------------------


def _f(x, nd=2):
    return "–" if x is None else f"{x:.{nd}f}"


def _paper_f(x):
    return "*" if x is None else f"{x:.4f}"


def _crb_cells(r) -> list:
    """The Cramér-Rao cells of a table row: CRB mean, the 95 % range of a trials-trial mean, and
    the focal length at which the CRB mean equals GM's."""
    c = r.crb
    if c is None:
        return ["–", "–", "–"]
    f = r.f_for_gm_px()
    return [_f(c.mean), f"{c.lo:.2f}–{c.hi:.2f}", "–" if f is None else f"{f:.0f}"]


def markdown_tables(rows: list) -> str:
    """Tables 5-7 with the paper's GM and GR columns beside ours and the Cramér-Rao prediction."""
    out = []
    titles = {5: "Table 5 — errors in the vertex data of a cube",
              6: "Table 6 — errors in the vertex data of a strut",
              7: "Table 7 — errors in the geometrical data of a t-stiffener"}
    for table in (5, 6, 7):
        sel = [r for r in rows if r.table == table]
        if not sel:
            continue
        crb_head = (f"CRB mean [mm] | CRB: 95 % of a {sel[0].trials}-trial mean [mm] | f for CRB = GM [px]")
        out.append(f"### {titles[table]}\n")
        with_gr = any(r.gr_trials for r in sel)
        if table == 7:
            gr_head = ("**ours GR mean [mm]** | **ours GR max [mm]** | **ours GR max angle e4 [°]** | GR ok | "
                       if with_gr else "")
            out.append("| variance | σ [px] | GM mean [mm] | GM max [mm] | GM max angle e4 [°] | GR mean [mm] | GR max [mm] | "
                       "GR max angle e4 [°] | **ours mean [mm]** | **ours max [mm]** | **ours max angle e4 [°]** | converged | "
                       + gr_head + crb_head + " |")
            out.append("|" + " ---: |" * (15 + 4 * with_gr))
        else:
            gr_head = "**ours GR mean [mm]** | **ours GR max [mm]** | GR ok | " if with_gr else ""
            out.append("| variance | σ [px] | GM mean [mm] | GM max [mm] | GR mean [mm] | GR max [mm] | "
                       "**ours mean [mm]** | **ours max [mm]** | converged | " + gr_head + crb_head + " |")
            out.append("|" + " ---: |" * (12 + 3 * with_gr))
        for r in sel:
            p = r.paper()
            conv = f"{r.converged}/{r.trials}"
            crb = " | ".join(_crb_cells(r))
            gr = ""
            if with_gr:
                gr = f"**{_f(r.ours_gr_mean)}** | **{_f(r.ours_gr_max)}** | "
                if table == 7:
                    gr += f"**{_f(r.ours_gr_max_angle, 3)}** | "
                gr += f"{r.gr_success}/{r.gr_trials} | "
            if table == 7:
                out.append(f"| {r.variance:g} | {sigma_px(r.variance, r.noise):.3f} | {_paper_f(p['paper_gm_mean'])} | {_paper_f(p['paper_gm_max'])} | "
                           f"{_paper_f(p['paper_gm_max_angle'])} | {_paper_f(p['paper_gr_mean'])} | {_paper_f(p['paper_gr_max'])} | "
                           f"{_paper_f(p['paper_gr_max_angle'])} | **{_f(r.ours_mean)}** | **{_f(r.ours_max)}** | "
                           f"**{_f(r.ours_max_angle, 3)}** | {conv} | {gr}{crb} |")
            else:
                out.append(f"| {r.variance:g} | {sigma_px(r.variance, r.noise):.3f} | {_paper_f(p['paper_gm_mean'])} | {_paper_f(p['paper_gm_max'])} | "
                           f"{_paper_f(p['paper_gr_mean'])} | {_paper_f(p['paper_gr_max'])} | **{_f(r.ours_mean)}** | "
                           f"**{_f(r.ours_max)}** | {conv} | {gr}{crb} |")
        out.append("")
    return "\n".join(out)


def text_summary(rows: list) -> str:
    """A compact plain-text table for stdout."""
    lines = [f"{'table':>5} {'object':<12} {'var':>5} {'GM mean':>8} {'ours mean':>9} {'GM max':>8} {'ours max':>9} "
             f"{'conv':>6} {'target':>6} {'CRB mean':>8} {'CRB 95 % of the mean':>20}"]
    for r in rows:
        p = r.paper()
        gm = "*" if p["paper_gm_mean"] is None else f"{p['paper_gm_mean']:.3f}"
        gmx = "*" if p["paper_gm_max"] is None else f"{p['paper_gm_max']:.3f}"
        lines.append(f"{r.table:>5} {r.object:<12} {r.variance:>5g} {gm:>8} {_f(r.ours_mean, 3):>9} {gmx:>8} "
                     f"{_f(r.ours_max, 3):>9} {r.converged:>3}/{r.trials:<2} {'ok' if r.meets_targets() else 'MISS':>6} "
                     f"{_f(r.crb and r.crb.mean, 3):>8} {(f'{r.crb.lo:.2f}-{r.crb.hi:.2f}' if r.crb else '-'):>20}")
    return "\n".join(lines) + "\n"


def write_json(rows: list, path, seed: int | None = None) -> None:
    """Write one JSON object to ``path``: ``experiment`` ("breuers"), ``seed``, ``rows`` (one
    :meth:`Row.to_dict` per row) and ``environment`` (:func:`lp.environment.environment`)."""
    from lp.environment import environment

    doc = {"experiment": "breuers", "seed": seed, "rows": [r.to_dict() for r in rows], "environment": environment()}
    Path(path).write_text(json.dumps(doc, indent=2) + "\n")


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
    from lp.rotations import R_world_ccs_from_pan_tilt_swing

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


def _evidence_table(ev: list | None = None) -> str:
    """The camera-reading evidence (:func:`camera_reading_evidence`) as a Markdown table."""
    ev = camera_reading_evidence() if ev is None else ev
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


# ---------------------------------------------------------------------------------------------
# efficiency, the GM target and the focal length (docs/experiments-breuers.md, "Targets")
# ---------------------------------------------------------------------------------------------

#: the noise level and trial count of the Monte-Carlo efficiency check on the page
MC_OBJECT, MC_VARIANCE, MC_TRIALS = "cube", 1.0, 200
#: focal lengths (px) at which the 1/f scaling of the predicted errors is checked
SCALING_F = (350.0, 500.0, 700.0)
#: relative tolerance of that check in tests/test_breuers.py; a smaller deviation is round-off and is
#: printed as "< 1e-6" (its digits differ from machine to machine)
SCALING_RTOL = 1e-6


def efficiency_check(obj: str = MC_OBJECT, variance: float = MC_VARIANCE, n_trials: int = MC_TRIALS, seed: int = 2025,
                     noise: str = "variance", f_px: float = F_PX) -> dict:
    """Monte-Carlo check of the adjustment against its Cramér-Rao bound: ``n_trials`` noisy images of
    one object at one noise level; the empirical RMS vertex error over trials and vertices against
    :func:`predicted_rms`, with the 95 % band of their ratio for that many trials
    (:func:`rms_ratio_band`). Keys: object, variance, sigma_px, trials, converged, empirical_rms,
    predicted_rms, ratio, band."""
    sc = make_scene(obj, f_px)
    s = sigma_px(variance, noise)
    C, J = truth_covariance(sc, s), vertex_jacobian(sc.poly, sc.truth)
    res = [run_trial(sc, variance, trial_rng(seed, obj, variance, k), noise=noise) for k in range(n_trials)]
    E = np.array([r.vertex_errors for r in res if r.converged])
    emp, pred = float(np.sqrt((E**2).mean())), predicted_rms(C, J)
    return {"object": obj, "variance": variance, "sigma_px": s, "trials": n_trials, "converged": len(E),
            "empirical_rms": emp, "predicted_rms": pred, "ratio": emp / pred, "band": rms_ratio_band(C, J, len(E))}


def outside_crb_range(rows: list) -> list:
    """The rows whose 25-trial (``trials``-trial) mean vertex error is outside the 95 % range of an
    efficient estimator's (:class:`CrbPrediction` ``lo``–``hi``)."""
    return [r for r in rows if r.crb is not None and r.ours_mean is not None and not r.crb.lo <= r.ours_mean <= r.crb.hi]


def _rname(r) -> str:
    return f"{r.object} {r.variance:g}"


def _names(rs) -> str:
    return ", ".join(_rname(r) for r in rs) if rs else "none"


def gm_analysis(rows: list) -> dict:
    """The GM target against the Cramér-Rao bound for one reading: rows with a GM value, those where
    ours is at or below it, those where the CRB mean is above it (no unbiased estimator meets it on
    average), those where GM is below even the 95 % range of an efficient 25-trial mean, and the
    focal lengths f at which the CRB mean would equal GM's mean."""
    g = [r for r in rows if r.paper()["paper_gm_mean"] is not None and r.ours_mean is not None and r.crb is not None]
    gm = {id(r): r.paper()["paper_gm_mean"] for r in g}
    f = [(r, r.f_for_gm_px()) for r in g]
    worst = max(f, key=lambda x: x[1]) if f else (None, None)
    return {
        "rows": g,
        "met": [r for r in g if r.ours_mean <= gm[id(r)]],
        "missed": [r for r in g if r.ours_mean > gm[id(r)]],
        "crb_above": [r for r in g if r.crb.mean > gm[id(r)]],
        "below_range": [r for r in g if gm[id(r)] < r.crb.lo],
        "missed_by_scatter": [r for r in g if r.ours_mean > gm[id(r)] and r.crb.mean <= gm[id(r)]],
        "f": f, "f_lo": min(x for _, x in f) if f else None, "f_hi": worst[1], "f_hi_row": worst[0],
    }


def _targets_section(rows, alt_rows, readings, mc, f_limit) -> str:
    """The "Targets" section: convergence, the GM target, the Cramér-Rao bound, efficiency."""
    from scipy.stats import binom

    sets = [(readings[0], rows)] + ([(readings[1], alt_rows)] if alt_rows else [])
    conv_all = all(r.converged == r.trials for _, rs in sets for r in rs)
    out = ["## Targets", ""]
    out.append(f"- **100 % convergence: {'met' if conv_all else 'NOT met'}** — "
               + ("every trial of every row converged, in both readings" if conv_all else
                  "not every trial converged (see the converged columns)")
               + " (the paper's GM failed on the strut at variances 2 and 1).")
    ga = [(name, rs, gm_analysis(rs)) for name, rs in sets]
    all_met = all(not a["missed"] for _, _, a in ga)
    out.append(f"- **Mean vertex error at or below the paper's GM at every noise level: "
               f"{'met' if all_met else 'not met'}.** "
               + " ".join(f"With {name}: at or below GM in {len(a['met'])} of the {len(a['rows'])} rows with a GM "
                          f"value ({_names(a['met'])})." for name, _, a in ga)
               + " The strut at variances 2 and 1 has no GM value (GM did not converge there).")
    trials = rows[0].trials if rows else TRIALS
    out.append(f"- **The bound.** *CRB mean* is the mean vertex error (the tables' statistic) of an efficient "
               f"unbiased estimator on our setup: the adjustment's covariance of the dimensions and the ground pose "
               f"at the truth (noise-free endpoints, the row's σ; the Cramér-Rao bound for Gaussian endpoint noise) "
               f"propagated to the vertices and averaged over {rows[0].crb.draws} normal draws; the range is the "
               f"central 95 % of a {trials}-trial mean, like the tables' means. The bound is on the covariance of "
               f"any unbiased estimator; for normally distributed errors (an efficient estimator's, and ours, below) "
               f"it bounds the expected mean vertex error too.")
    for name, _, a in ga:
        gm_of = {id(r): r.paper()["paper_gm_mean"] for r in a["rows"]}
        above = ", ".join(f"{_rname(r)} ({r.crb.mean / gm_of[id(r)]:.2f} × GM)" for r in a["crb_above"])
        lucky = [r for r in a["crb_above"] if r.ours_mean <= gm_of[id(r)]]
        txt = f"- **The GM target against the bound, {name}.** "
        if a["crb_above"]:
            txt += (f"The CRB mean of our setup is above GM's mean in {len(a['crb_above'])} of the {len(a['rows'])} "
                    f"rows ({above}): there no unbiased estimator with these data meets GM's number on average"
                    + (f" (we are at or below it in {_names(lucky)} by the luck of the {trials} draws)" if lucky else ""))
            txt += (f"; in {_names(a['below_range'])} GM's mean is below even the 95 % range of an efficient "
                    f"{trials}-trial mean, so a lucky draw of noise does not explain it either. " if a["below_range"] else ". ")
        else:
            txt += "The CRB mean of our setup is at or below GM's mean in every row with a GM value. "
        if a["missed_by_scatter"]:
            txt += (f"Of our misses, {_names(a['missed_by_scatter'])} "
                    f"{'has' if len(a['missed_by_scatter']) == 1 else 'have'} a CRB mean at or below GM's: there GM's "
                    f"number is attainable and our miss is the scatter of a {trials}-trial mean.")
        out.append(txt.rstrip())
    eff = []
    for name, rs in sets:
        o = outside_crb_range(rs)
        p = float(binom.sf(len(o) - 1, len(rs), 0.05)) if o else 1.0
        eff.append(f"with {name}, in {len(rs) - len(o)} of {len(rs)} rows"
                   + (" (outside: " + ", ".join(f"{_rname(r)}: {r.ours_mean:.2f} against {r.crb.lo:.2f}–{r.crb.hi:.2f}"
                                                  for r in o)
                      + f"; {len(o)} or more of {len(rs)} rows outside their 95 % ranges has probability {p:.2f} "
                        f"for an efficient estimator)" if o else ""))
    out.append("- **Our adjustment is efficient.** Our mean lies inside the CRB's 95 % range " + "; ".join(eff)
               + ". Variance 1 is the same row in both readings. Monte-Carlo: "
               f"{mc['trials']} further trials of the {mc['object']} at variance {mc['variance']:g} "
               f"(σ = {mc['sigma_px']:.3g} px, {mc['converged']} converged) give an RMS vertex error of "
               f"{mc['empirical_rms']:.2f} mm against the predicted {mc['predicted_rms']:.2f} mm, ratio "
               f"{mc['ratio']:.3f}; its 95 % band for {mc['converged']} trials (the sum of squared vertex errors of a "
               f"trial is a weighted sum of χ²(1) variables) is {mc['band'][0]:.3f}–{mc['band'][1]:.3f}"
               + (" — inside." if mc["band"][0] <= mc["ratio"] <= mc["band"][1] else " — OUTSIDE."))
    return "\n".join(out)


def _differences_section(rows, alt_rows, readings, noise, scaling, f_limit) -> str:
    """The "Differences with the paper" section: convergence, ratios, the focal length, the noise reading."""
    sets = [(readings[0], rows)] + ([(readings[1], alt_rows)] if alt_rows else [])
    c = _comparison(rows)
    conv_all = all(r.converged == r.trials for _, rs in sets for r in rs)
    out = ["## Differences with the paper", ""]
    out.append(("Our adjustment converges in every trial, the strut at variances 2 and 1 included, where the paper's "
                "GM had \"no data available due to convergence problems\"" if conv_all else
                "Not every trial of ours converged (see the converged columns); the paper's GM had \"no data "
                "available due to convergence problems\" on the strut at variances 2 and 1")
               + f"; the start is the same rough guess throughout and Levenberg-Marquardt needs {c['it_lo']}-{c['it_hi']} "
               f"iterations. " + " ".join(_comparison_sentence(rs, name) for name, rs in sets))
    out.append("")
    dev = max(abs(f * m / (s[-1][0] * s[-1][1]) - 1.0) for s in scaling.values() for f, m in s)
    ga = [(name, gm_analysis(rs)) for name, rs in sets]
    fs = "; ".join(f"with {name}, {a['f_lo']:.0f}–{a['f_hi']:.0f} px (the largest for {_rname(a['f_hi_row'])})"
                   for name, a in ga if a["f"])
    need_min = min(a["f_hi"] for _, a in ga if a["f"])
    spreads = ", ".join(f"{a['f_hi'] / a['f_lo']:.2f} ({name})" for name, a in ga if a["f"])
    rel = [(r.crb.lo / r.crb.mean, r.crb.hi / r.crb.mean) for _, rs in sets for r in rs if r.crb]
    lo_rel, hi_rel = min(a for a, _ in rel), max(b for _, b in rel)
    single = need_min <= f_limit
    limits = {o: framing_limit_f_px(o) for o in sorted(OBJECTS, key=lambda o: OBJECTS[o].table)}

    def per_object(a):
        return {o: max(f for r, f in a["f"] if r.object == o) for o in limits if any(r.object == o for r, _ in a["f"])}
    out.append(
        f"**Focal length.** The seed gives none; our f = {F_PX:g} px was chosen for the framing of Figs. 17-20, "
        f"not for the errors. At a fixed pose and pixel noise the predicted errors scale like 1/f: f × CRB mean is "
        f"the same at f = {', '.join(f'{f:g}' for f in SCALING_F)} px to {roundoff(dev, SCALING_RTOL)} (relative) for all three objects "
        f"(σ = 1 px); beyond f = {f_limit:.0f} px the t-stiffener leaves the image and its edges are clipped. "
        f"So the focal length at which the CRB mean would equal GM's mean is {F_PX:g} px × CRB mean / GM mean "
        f"(the tables' last column): {fs}. An f making GM's means attainable on average in every row (CRB mean at "
        f"or below GM's) must be at least the largest of these, "
        + " and ".join(f"{a['f_hi']:.0f} px ({name})" for name, a in ga if a["f"])
        + f", against the framing limit of {f_limit:.0f} px: "
        + ("a single f within the limit does it in one reading." if single else
           "**no single f within the framing limit makes the paper's GM numbers attainable in all rows, in either "
           "reading of the noise.**")
        + " With a focal length of its own for each object (each up to its own framing limit: "
        + ", ".join(f"{o} {lim:.0f} px" for o, lim in limits.items()) + "), the smallest f that makes GM's means "
        "attainable in all of an object's rows is " + "; ".join(
            f"with {name}: " + ", ".join(
                f"{o} {fo:.0f} px" + ("" if fo <= limits[o] else " (beyond its limit)") for o, fo in per_object(a).items())
            for name, a in ga if a["f"])
        + "."
        + f" Nor does f alone reconcile the rows: if our setup differed from the paper's only in f and GM were "
        f"efficient, the needed f would agree from row to row up to the scatter of the {rows[0].trials}-trial means "
        f"(the 95 % ranges reach {lo_rel:.2f}–{hi_rel:.2f} times the CRB mean, so a factor of about "
        f"{hi_rel / lo_rel:.2f} between rows); the largest needed f is {spreads} times the smallest.")
    out.append("")
    cube = [PAPER["cube"][v][0] for v in sorted(VARIANCES)]
    steps = [b / a for a, b in zip(cube, cube[1:])]
    out.append(
        f"**Noise reading.** The paper's errors grow roughly in proportion to the table's number (the cube's GM mean: "
        f"{', '.join(f'{x:.2f}' for x in cube)} mm for {', '.join(f'{v:g}' for v in sorted(VARIANCES))}, factors "
        f"{', '.join(f'{s:.2f}' for s in steps)} per step), which is how the error of a least-squares estimate "
        f"grows with the noise *standard deviation*; with σ = sqrt(variance) it would grow by √2 = {np.sqrt(2):.2f} per "
        f"step, as ours and the CRB do in the main tables. The column unit is \"[pixel]\", not px². So the paper's "
        f"\"variance\" is most likely σ in px; at variance 1 the two readings agree.")
    out.append("")
    out.append(
        "**Endpoints.** We do not use the segment endpoints as vertex correspondences (the paper does not say what its "
        "GM compares): the position of an endpoint along its edge carries no information for us, only its distance "
        "from the edge's line; the CRB above is for that model. The paper's max columns are over its own 25 trials; "
        f"maxima of {rows[0].trials} × 8 samples fluctuate much more than means.")
    return "\n".join(out)


def gr_ratios(rows: list) -> list:
    """Per row with GR results: ``(row, ours GR mean / ours GM mean, paper GR mean / paper GM mean or
    None)``."""
    out = []
    for r in rows:
        if r.ours_gr_mean is None or not r.ours_mean:
            continue
        p = r.paper()
        paper = p["paper_gr_mean"] / p["paper_gm_mean"] if p["paper_gm_mean"] else None
        out.append((r, r.ours_gr_mean / r.ours_mean, paper))
    return out


def _gr_section(rows: list, gr_basin: str | None = None) -> str:
    """The "GR against GM" section of the page: GR's success, GR → GM, and the error ratios."""
    sel = [r for r in rows if r.gr_trials]
    if not sel:
        return ""
    ok, n = sum(r.gr_success for r in sel), sum(r.gr_trials for r in sel)
    conv = sum(r.gr_gm_converged for r in sel)
    same = sum(r.gr_gm_same for r in sel)
    rat = gr_ratios(sel)
    ours = [x for _, x, _ in rat]
    paper = [y for _, _, y in rat if y is not None]
    by_obj = {}
    for r, x, _ in rat:
        by_obj.setdefault(r.object, []).append(x)
    out = ["## GR against GM (our GR: lp.vss)", ""]
    out.append(
        f"The *ours GR* columns are lp's Geometrical Reconstruction (`lp.vss.reconstruct.reconstruct_views`: "
        f"interpretation planes of the same noisy segments as our GM's, with their covariance from the row's σ; the "
        f"production rules of seed 000 §2.4-2.5; contradictions tested at {GROptions().k_sigma:g} σ of the precision propagated "
        f"along the rule chain, docs/vss.md). Its vertex errors are those of the vertices the rules derive "
        f"(every vertex of each object, the cube's hidden v8 included), the t-stiffener's angle that of the direction "
        f"GR derives for edge 4. **GR gave a result in {ok} of {n} trials** "
        + ("(every one)." if ok == n else "; the failures: " + "; ".join(sorted({p for r in sel for p in r.gr_failures})) + ".")
        + f" **GR → GM:** the adjustment started from GR's result (the polyhedron fitted to GR's vertices, "
        f"`lp.vss.start`) instead of the hand-made start converged in {conv} of {ok} trials, and in {same} of them "
        f"it ended where the adjustment from the hand-made start did (vertex errors within {GR_GM_SAME_MM:g} mm).")
    out.append("")
    lines = ", ".join(f"{o} {min(v):.2f}–{max(v):.2f}" for o, v in by_obj.items())
    out.append(
        f"**How much larger GR's errors are.** Our GR mean vertex error is {min(ours):.2f}–{max(ours):.2f} times our "
        f"GM's ({lines}; median {float(np.median(ours)):.2f}); the paper's is {min(paper):.2f}–{max(paper):.2f} times "
        f"its GM's (median {float(np.median(paper)):.2f}) where it has both, its \"about two times larger\". Why: GR "
        f"derives each vertex from a chain of rules (a line from two planes, a vertex from that line and a third "
        f"plane, the next line through that vertex ...), so each result carries the errors of every plane and every "
        f"earlier result on its chain, and the first derivation of a fact is kept even when a later one would be "
        f"better; the adjustment uses every endpoint of every segment at once with its weight, and its errors are "
        f"those of an efficient estimator (the CRB columns).")
    st = [r for r in sel if r.object == "t-stiffener" and r.ours_gr_max_angle is not None]
    if st:
        def rng(xs):
            return f"{min(xs):.2f}–{max(xs):.2f}°"

        out += ["", f"**The t-stiffener's edge 4.** Our GR's max angle error is {rng([r.ours_gr_max_angle for r in st])}, "
                f"the paper's GR's {rng([r.paper()['paper_gr_max_angle'] for r in st])}; our GM's is "
                f"{rng([r.ours_max_angle for r in st])}, the paper's GM's {rng([r.paper()['paper_gm_max_angle'] for r in st])}. "
                "So our GR's directions are about as good as the paper's GR's, but here the adjustment gets the "
                "direction better than GR, as the paper expected it would if its GM were iterated to convergence "
                "(its explanation of its Table 7)."]
    if gr_basin:
        out += ["", "**The convergence basin with and without GR** (`lp.experiments.breuers_basin`, the image "
                "variance 1 px², the basin's own draws; full runs: `benchmarks/breuers_basin.py`). Without GR the "
                "adjustment starts from the truth moved by a given error (dimensions and position by a fraction of "
                "the size, the heading by an angle); GR's start does not depend on such a level, so its row gives "
                "the distribution of its start errors (the RMS distance of the start's vertices from the true ones, "
                "as a fraction of the largest dimension) and its success rate on the same images. Success: "
                "converged, and every vertex within 3 σ_v of the adjustment from the truth.", "", gr_basin]
    return "\n".join(out)



def _image_vertical_deg(scene: Scene) -> float:
    """Angle (degrees) between the image of a world vertical through the object's centroid and the
    image's vertical (v) axis."""
    c = scene.poly.vertices(scene.truth).mean(axis=0)
    d = np.diff(scene.camera.project(np.array([c, c + [0.0, 0.0, 100.0]])), axis=0)[0]
    return float(np.degrees(np.arctan2(abs(d[0]), abs(d[1]))))


def _angle_figures(ev: list, scenes: list) -> dict:
    """The figures the "Camera angles" prose quotes, from the evidence rows (their order is that of
    :func:`camera_reading_evidence`: text, best of its family, printed matrix, φ-ω-κ, used, smallest)."""
    cone = [dict(zip(r["objects"], r["cone_deg"])) for r in ev]
    fam, used, best = cone[1], cone[4], cone[5]
    worst = max(fam["cube"], fam["t-stiffener"])
    fam_f = _HALF_FRAME_PX / np.tan(np.radians(worst))
    vert = {sc.obj: _image_vertical_deg(sc) for sc in scenes}
    return {"fam_cube": fam["cube"], "fam_tst": fam["t-stiffener"], "fam_f": fam_f, "fam_ratio": fam_f / F_PX,
            "half_field": float(np.degrees(np.arctan(WIDTH / 2 / F_PX))),
            "extra_cone": ", ".join(f"{used[o] - best[o]:.1f}° more than the smallest possible for the {o}"
                                    for o in ev[0]["objects"]),
            "vert_strut": vert["strut"], "vert_tst": vert["t-stiffener"]}


def markdown_page(rows: list, trials: int, seed: int, alt_rows: list | None = None, noise: str = "variance",
                  gr_basin: str | None = None) -> str:
    """The whole docs/experiments-breuers.md page: setup, conventions, the tables and the discussion.

    ``rows`` are the main tables (noise read as ``noise``); ``alt_rows``, if given, the same
    experiment with the other reading of the tables' noise number. The page also runs the
    Monte-Carlo efficiency check (:func:`efficiency_check`, seed ``seed + 1``) and the 1/f scaling
    check (:func:`crb_focal_scaling`). ``gr_basin``, if given, is the markdown of the basin with and
    without GR (:func:`lp.experiments.breuers_basin.gr_comparison_table`, composed by the command line),
    put in the "GR against GM" section."""
    scenes = [make_scene(o) for o in sorted(OBJECTS, key=lambda o: OBJECTS[o].table)]
    reading = {"variance": "σ = sqrt(the table's number), i.e. the number is a variance in px² (the issue's reading)",
               "std": "σ = the table's number in px"}
    short = {"variance": "σ = sqrt(number)", "std": "σ = number"}
    alt_noise = "std" if noise == "variance" else "variance"
    alt = ""
    if alt_rows:
        alt = (f"\n## The same with the other reading: {reading[alt_noise]}\n\n"
               + markdown_tables(alt_rows).replace("### Table", "### (other reading) Table"))
    names = (short[noise], short[alt_noise])
    f_limit = min(framing_limit_f_px(o) for o in OBJECTS)
    mc = efficiency_check(seed=seed + 1, noise="variance")
    scaling = {o: crb_focal_scaling(o, 1.0, SCALING_F) for o in OBJECTS}
    ev = camera_reading_evidence()
    return PAGE.format(
        trials=trials, seed=seed, f_px=F_PX, main_reading=reading[noise], f_mm=F_PX * 6.0 / WIDTH,
        f_limit=f_limit, f_limit_obj=min(OBJECTS, key=framing_limit_f_px),
        tables=markdown_tables(rows), alt=alt, gr_section=_gr_section(rows, gr_basin),
        targets=_targets_section(rows, alt_rows, names, mc, f_limit),
        differences=_differences_section(rows, alt_rows, names, noise, scaling, f_limit),
        segments=_segments_table(scenes), evidence=_evidence_table(ev), width=WIDTH, **_angle_figures(ev, scenes),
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

    lp reproduce breuers --markdown docs/experiments-breuers.md [--json PATH] [--trials {trials}] [--seed {seed}]

(the numbers below: `--trials {trials} --seed {seed}`; the run takes well under a minute). Each row also
gives the Cramér-Rao prediction (*CRB*) of our setup: what an efficient unbiased estimator achieves on
the same data (see *Targets*). `--json PATH` writes an object with `experiment`, `seed`, `environment`
(the machine and the versions, docs/report-json.md) and `rows`, one object per row of the main tables: `table`,
`object`, `variance`, `sigma_px`, `noise_reading`, `trials`, `focal_length_px`, the paper's
`paper_gm_mean`, `paper_gm_max`, `paper_gr_mean`, `paper_gr_max`, `paper_gm_max_angle`,
`paper_gr_max_angle` (null where the paper has none), ours `ours_mean`, `ours_max`, `ours_max_angle`,
`ours_mean_angle`, `converged_fraction`, and the bound: `crb_mean` (mm), `crb_mean_lo`, `crb_mean_hi`
(the 95 % range of a `trials`-trial mean), `crb_rms` and `f_px_crb_equals_gm` (the focal length at which
`crb_mean` would equal `paper_gm_mean`; null without a GM value), and our GR's (*GR against GM* below):
`ours_gr_mean`, `ours_gr_max` (mm), `ours_gr_max_angle` (degrees, t-stiffener; null elsewhere), over the
trials where GR gave a result, `gr_trials`, `gr_success`, `gr_vertices` (vertices GR derived),
`gr_gm_converged` (adjustments from GR's start that converged) and `gr_gm_same_minimum`. Code:
`fixtures/vss/model.opc` (the models, read by `lp.vss`, docs/vss.md), `primitives/polyhedra.py`
(polyhedra, edge curves, hidden lines), `lp/experiments/breuers.py`
(setup, trials, this page); tests: `tests/test_breuers.py`.

## Setup

**Objects** (Table 3, the model of Table 1 and the degrees of freedom of Appendix A). Each object
is a `lp.primitives.polyhedra.PolyhedronVar` of the knowledge base's model
(`lp.vss.polyhedron.polyhedral_model`): vertices are functions of named dimensions in the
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
frame. f = {f_px:g} px ({f_mm:.1f} mm on a 6 mm / 512 px sensor) gives that framing and is about the
largest focal length that keeps the whole t-stiffener in the image (the limit is {f_limit:.0f} px, set by
the {f_limit_obj}). The same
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

{gr_section}

{targets}

{differences}

## Camera angles

Table 4 gives pan, swing and tilt. §2.2 of the seed says the camera frame starts parallel to the
world frame and turns about its z axis, its new x axis and its new y axis; its printed matrix is
garbled by the OCR but is a z-x-z product (pan and swing enter only as rotations about the vertical
and the optical axis). `lp.rotations.R_cam_world_from_pan_tilt_swing` implements the text
(`R_world_ccs = R_z(pan) R_x(tilt) R_y(swing)`, looking along +y of the CCS). With Table 4's numbers
the text's reading puts every object behind the camera, and no member of its family (any signs of
the three angles, any camera axis as the viewing direction) does better than cones of {fam_cube:.1f}° and
{fam_tst:.1f}° about its axis for the cube and the t-stiffener, i.e. they would fit in the image only with
f ≤ {fam_f:.0f} px ({fam_ratio:.2f} of ours), unlike Figs. 17-20. The table gives, for
each reading, the angle between the optical axis and the direction to the object's centroid and the
half-angle of the cone about the optical axis that contains every vertex (a {width} px image with f =
{f_px:g} px shows ±{half_field:.1f}° at the middle of its edges):

{evidence}

Only readings in which pan and swing tilt the nadir-looking camera about the two horizontal axes
and tilt turns it about its optical axis put all three objects in view; the two orders of the first
two turns fit almost equally well. We use

    R_world_cam = F · R_x(swing) · R_y(pan) · R_z(tilt),   F = diag(1, −1, −1)  (OpenCV camera frame)

— a camera looking straight down with image x along world X and image rows along −Y, turned about
its x axis by swing, its new y axis by pan and its optical axis by tilt — because it needs the
smallest cones ({extra_cone}) and because it puts the cube in
the upper half of the image, the t-stiffener's long edges rising to the right and the strut near
the centre, as the OCR of Figs. 17-20 shows them; with it the strut and the t-stiffener appear
with a world vertical through their centroids within {vert_strut:.0f}° and {vert_tst:.0f}° of the image vertical. This reading lives in
`lp.experiments.breuers.R_cam_world_table4`; `lp.rotations` and docs/conventions.md are unchanged,
because the evidence fixes the looking direction but not the text's order of rotations, so the
general pan/tilt/swing convention stays as written until a cleaner source settles it. The vertex
errors depend on the viewing geometry, so a different reading would change our numbers (not the
paper's).
"""
