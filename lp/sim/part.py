"""Simulated observations of CAD parts (docs/simulation.md): what ``lp simulate`` does, from Python.

- :func:`sample_visible` samples the **visible** edges and outlines of a CSG part
  (:mod:`lp.primitives.csg`, B-rep through :mod:`lp.primitives.cad`) in every camera, about ``spacing_px``
  apart in the image, with OpenCascade's exact hidden-line removal
  (:func:`lp.primitives.visibility.part_visibility`), then adds Gaussian noise σ (px), optional gross
  outliers and, optionally, the visible corner vertices of the B-rep. The result holds, per (feature,
  camera), the noisy and the exact pixels, the curve parameter of each sample, the outlier flags and
  the curve (an :class:`lp.curves.Curve` of the part's solid variables), so it converts directly into
  :class:`lp.observations.CurvePoints` / :class:`lp.observations.TiePoints`.
- :func:`segments_with_endpoint_noise` gives the visible line segments of a polyhedral model
  (:class:`lp.primitives.polyhedra.PolyhedronVar`, seed 000) or of the straight edges of a CSG part,
  with independent noise on both endpoints.
- :func:`run_simulate` is ``lp simulate PART CAMERAS --out DIR``: it reads the parts and cameras from
  scene files, writes ``DIR/observations/*.csv``, ``DIR/images/CAMERA.png`` (:mod:`lp.sim.render`) and
  ``DIR/scene.toml``, which ``lp adjust`` runs.

Everything random comes from one ``numpy.random.Generator`` (or a seed), used in a fixed order:
cameras in the order given, features in B-rep order then outlines, noise then outliers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lp.camera import Camera
from lp.errors import InputError
from lp.outputs import FileStems
from lp.primitives.visibility import VISIBILITY_TOL_PX, edge_label, in_image, part_visibility
from lp.scene.writing import format_number, write_csv, write_simulated_scene

__all__ = [
    "SampledSet", "SampledObservations", "Segment", "sample_visible", "segments_with_endpoint_noise",
    "corner_vertices", "run_simulate", "SimulateResult",
    "IMAGE_MODES", "DEFAULT_OUTLIER_PX",
]

#: ``--images`` choices.
IMAGE_MODES = ("shaded", "edges", "none")

#: default size of a gross outlier (px): displacement length uniform in [0.5, 1] × this.
DEFAULT_OUTLIER_PX = 20.0



# ================================================================================================
# Results
# ================================================================================================


@dataclass
class SampledSet:
    """The samples of one feature (edge or outline of a part) or the corner vertices, in one camera.

    ``kind``: ``"edge"``, ``"outline"`` or ``"vertex"``; ``label``: the feature's label (edge label
    ``owner:surface/owner:surface`` as in scene files, an outline's curve name such as
    ``frustum:outline+``, or ``"vertices"``); ``q``: observed pixels (N, 2) with noise and outliers;
    ``q_true``: exact pixels; ``p``: the world points sampled (N, 3); ``t``: curve parameters (NaN for
    vertices); ``outlier``: (N,) True where a gross error was added; ``curve``: the
    :class:`lp.curves.Curve` (None for vertices); ``names``: vertex names (vertices only).
    """

    part: str
    label: str
    camera: str
    kind: str
    q: np.ndarray
    q_true: np.ndarray
    p: np.ndarray
    t: np.ndarray
    outlier: np.ndarray
    curve: object = None
    sigma: float = 0.0
    names: list = field(default_factory=list)
    sources: list = field(default_factory=list, repr=False)

    @property
    def n(self) -> int:
        return len(self.q)


@dataclass
class SampledObservations:
    """What :func:`sample_visible` produced: ``sets`` (one :class:`SampledSet` per feature and camera
    with at least one visible sample, vertices last per camera) and the settings used."""

    sets: list
    spacing_px: float
    sigma: float
    outlier_fraction: float
    outlier_px: float
    vertices: dict = field(default_factory=dict)  # vertex name -> world point (3,)

    def __iter__(self):
        return iter(self.sets)

    def __len__(self):
        return len(self.sets)

    @property
    def n_points(self) -> int:
        return int(sum(s.n for s in self.sets))

    @property
    def n_outliers(self) -> int:
        return int(sum(int(s.outlier.sum()) for s in self.sets))

    def by_camera(self, name: str) -> list:
        return [s for s in self.sets if s.camera == name]

    def get(self, label: str, camera: str, part: str | None = None) -> SampledSet:
        for s in self.sets:
            if s.label == label and s.camera == camera and (part is None or s.part == part):
                return s
        raise KeyError(f"no samples of '{label}' in camera '{camera}'")

    def observations(self, views: dict) -> list:
        """``lp.observations`` of the sets: one CurvePoints per edge/outline set (σ as a priori σ,
        1 px when σ = 0) and one TiePoints of the vertices seen in at least two cameras. ``views``:
        camera name -> :class:`lp.observations.View`."""
        from lp.observations import CurvePoints, TiePoints

        out = []
        weight = self.sigma if self.sigma > 0 else 1.0
        for s in self.sets:
            if s.kind != "vertex" and s.n:
                out.append(CurvePoints(views[s.camera], s.curve, s.q, weight,
                                       label=f"{s.part} {s.label} in {s.camera}".strip()))
        rows = [(nm, s.camera, q) for s in self.sets if s.kind == "vertex" for nm, q in zip(s.names, s.q)]
        counts = {}
        for nm, _, _ in rows:
            counts[nm] = counts.get(nm, 0) + 1
        rows = [r for r in rows if counts[r[0]] >= 2]
        if rows:
            index = {}
            pidx = [index.setdefault(nm, len(index)) for nm, _, _ in rows]
            out.append(TiePoints([views[c] for _, c, _ in rows], pidx, np.array([q for _, _, q in rows]), weight,
                                 label="vertices"))
        return out


# ================================================================================================
# Features, labels, visibility
# ================================================================================================


def corner_vertices(shape) -> list:
    """The corners of a B-rep: ``(index, point (3,))`` of every vertex (1-based, TopExp.MapShapes
    order) where edges with different tangent directions meet. Seams, degenerated edges and vertices
    that only split a smooth curve (a circle closing on itself) are not corners."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.gp import gp_Pnt, gp_Vec
    from OCP.TopAbs import TopAbs_EDGE, TopAbs_VERTEX
    from OCP.TopExp import TopExp
    from OCP.TopoDS import TopoDS
    from OCP.TopTools import TopTools_IndexedDataMapOfShapeListOfShape

    from lp.primitives import cad

    topo = cad.Topology(shape)
    vmap = TopTools_IndexedDataMapOfShapeListOfShape()
    TopExp.MapShapesAndAncestors_s(topo.shape, TopAbs_VERTEX, TopAbs_EDGE, vmap)
    out = []
    P, V = gp_Pnt(), gp_Vec()
    for i in range(1, vmap.Extent() + 1):
        vert = TopoDS.Vertex_s(vmap.FindKey(i))
        tangents, seen = [], set()
        for e in vmap.FindFromIndex(i):
            edge = TopoDS.Edge_s(e)
            j = topo.emap.FindIndex(edge)
            if j in seen or j == 0 or topo.is_degenerated(j) or topo.is_seam(j):
                continue
            seen.add(j)
            ad = BRepAdaptor_Curve(edge)
            ad.D1(BRep_Tool.Parameter_s(vert, edge), P, V)
            d = np.array(V.Coord())
            n = np.linalg.norm(d)
            if n > 0:
                tangents.append(d / n)
        corner = any(np.linalg.norm(np.cross(a, b)) > 1e-6 for k, a in enumerate(tangents) for b in tangents[k + 1:])
        if corner:
            out.append((i, np.array(BRep_Tool.Pnt_s(vert).Coord())))
    return out


def _visible_vertices(corners, camera: Camera, rays, margin_px: float = 0.0):
    """Indices into ``corners`` of the vertices in front of the camera, inside its image and not
    hidden (exact ray test, faces within VISIBILITY_TOL_PX of the vertex ignored)."""
    if not corners:
        return []
    Pw = np.array([p for _, p in corners])
    z = camera.pose.to_cam(Pw)[:, 2]
    ok = z > 0
    if ok.any():
        q = camera.project(Pw[ok])
        ok[np.flatnonzero(ok)] &= in_image(q, camera, margin_px)
    if ok.any():
        f = min(camera.intrinsics.fx, camera.intrinsics.fy)
        idx = np.flatnonzero(ok)
        occ = rays.occluded(camera.pose.C_world, Pw[idx], VISIBILITY_TOL_PX * z[idx] / f)
        ok[idx[occ]] = False
    return list(np.flatnonzero(ok))


# ================================================================================================
# Sampling
# ================================================================================================


def _rng(rng):
    if isinstance(rng, np.random.Generator):
        return rng
    return np.random.default_rng(rng)


def _check_settings(spacing_px, sigma, outlier_fraction, outlier_px):
    if not (np.isfinite(spacing_px) and spacing_px > 0):
        raise ValueError(f"spacing_px must be a positive number of pixels, not {spacing_px}")
    if not (np.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma must be a non-negative number of pixels, not {sigma}")
    if not (np.isfinite(outlier_fraction) and 0 <= outlier_fraction <= 1):
        raise ValueError(f"outlier_fraction must be between 0 and 1, not {outlier_fraction}")
    if not (np.isfinite(outlier_px) and outlier_px > 0):
        raise ValueError(f"outlier_px must be a positive number of pixels, not {outlier_px}")


def _add_errors(sets, camera: Camera, sigma, outlier_fraction, outlier_px, rng):
    """Gaussian noise on every sample of the camera's sets, then gross errors on round(fraction × N) of
    them chosen without replacement (length uniform in [0.5, 1] × outlier_px, uniform direction; the
    point is kept inside the image)."""
    n = [s.n for s in sets]
    N = int(sum(n))
    if N == 0:
        return
    q = np.concatenate([s.q_true for s in sets])
    if sigma > 0:
        q = q + rng.normal(0.0, sigma, size=q.shape)
    flag = np.zeros(N, bool)
    k = int(round(outlier_fraction * N))
    if k:
        idx = rng.choice(N, size=k, replace=False)
        ang = rng.uniform(0.0, 2 * np.pi, size=k)
        length = outlier_px * rng.uniform(0.5, 1.0, size=k)
        q[idx] += length[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        W, H = camera.intrinsics.width, camera.intrinsics.height
        if W and H:
            q[idx, 0] = np.clip(q[idx, 0], -0.5, W - 0.5)
            q[idx, 1] = np.clip(q[idx, 1], -0.5, H - 0.5)
        flag[idx] = True
    start = 0
    for s, m in zip(sets, n):
        s.q = q[start:start + m]
        s.outlier = flag[start:start + m]
        s.sigma = float(sigma)
        start += m


def sample_visible(part, values, cameras, spacing_px: float = 5.0, sigma: float = 0.0, rng=None,
                   outlier_fraction: float = 0.0, outlier_px: float = DEFAULT_OUTLIER_PX, vertices: bool = False,
                   *, features=None, labels=None, part_name: str = "", shape=None, occluders=None,
                   margin_px: float = 0.0, progress: bool = False) -> SampledObservations:
    """Observations of the visible edges and outlines of a CSG part in every camera.

    ``part``: a :mod:`lp.primitives.csg` tree; ``values``: the primitives' values (None: the design;
    a :class:`lp.variables.Values` of solid variables matched by leaf name, or {leaf name: ambient
    value}) — the part is built with them (:func:`lp.primitives.cad.build_solid`); ``cameras``: list of
    :class:`lp.camera.Camera` (with image sizes, so that samples stay inside the images).

    Per camera (:func:`lp.primitives.visibility.part_visibility`): exact hidden-line removal and ray test; every edge feature
    (``features``, default :func:`lp.primitives.cad.identify_edges` of the part with ``values``) and
    every outline curve of the curved primitives is sampled ``spacing_px`` apart along its
    projection, and the visible samples are kept. Their pixels are the exact projections of the
    curve points, so noise-free samples lie on the projected curves to rounding. Samples closer than
    ``margin_px`` to the image border are dropped. Then N(0, σ²) noise on u and v, and gross errors on
    ``round(outlier_fraction × N)`` of the N samples of the camera (:func:`_add_errors`).
    ``vertices``: also the visible corners of the B-rep (:func:`corner_vertices`), one ``"vertex"``
    set per camera, with the same noise and outliers.

    ``labels``: one label per feature (default :func:`lp.primitives.visibility.edge_label`); features sharing a label (one
    curve split into several B-rep edges) are merged. ``rng``: a Generator or a seed. ``shape``: the
    part's built solid (default: built here); ``occluders``: the shape that hides things (default the
    part itself; e.g. a compound of several parts, so that they hide each other); ``part_name``:
    recorded in the sets and prefixed to vertex names. Returns :class:`SampledObservations`.
    """
    from lp.primitives import cad

    _check_settings(spacing_px, sigma, outlier_fraction, outlier_px)
    if not (np.isfinite(margin_px) and margin_px >= 0):
        raise ValueError(f"margin_px must be a non-negative number of pixels, not {margin_px}")
    rng = _rng(rng)
    cameras = list(cameras)
    if shape is None:
        shape = cad.build_solid(part, values)
    if features is None:
        features = cad.identify_edges(part, values, strict=False, shape=shape).features
    features = list(features)
    if labels is None:
        labels = [edge_label(f.curve) for f in features]
    owners = cad.part_owners(part, values)
    seen_by = shape if occluders is None else occluders
    corners = corner_vertices(shape) if vertices else []
    rays = cad.RayCaster(seen_by) if corners else None
    prefix = f"{part_name}_" if part_name else ""
    out = []
    from lp.progress import progress as progress_bar

    it = progress_bar(cameras, desc="simulate", unit="camera", enabled=progress)
    for cam in it:
        vis = part_visibility(seen_by, cam, spacing_px, features, labels, owners, margin_px)
        sets = {}
        for cs in vis.curves:
            if not len(cs.t):
                continue
            if cs.label in sets:  # one curve split into several B-rep edges
                s = sets[cs.label]
                s.p, s.q_true = np.concatenate([s.p, cs.p]), np.concatenate([s.q_true, cs.q])
                s.t = np.concatenate([s.t, cs.t])
                s.q, s.outlier = s.q_true.copy(), np.zeros(len(s.t), bool)
                s.sources.append(cs)
            else:
                sets[cs.label] = SampledSet(part_name, cs.label, cam.name, cs.kind, cs.q.copy(), cs.q, cs.p, cs.t,
                                            np.zeros(len(cs.t), bool), cs.curve, sources=[cs])
        cam_sets = list(sets.values())
        if corners:
            idx = _visible_vertices(corners, cam, rays, margin_px)
            if idx:
                P = np.array([corners[k][1] for k in idx])
                cam_sets.append(SampledSet(part_name, "vertices", cam.name, "vertex", cam.project(P), cam.project(P), P,
                                           np.full(len(idx), np.nan), np.zeros(len(idx), bool), None,
                                           names=[f"{prefix}vertex{corners[k][0]}" for k in idx]))
        _add_errors(cam_sets, cam, sigma, outlier_fraction, outlier_px, rng)
        out += cam_sets
    return SampledObservations(out, float(spacing_px), float(sigma), float(outlier_fraction), float(outlier_px),
                               {f"{prefix}vertex{i}": p for i, p in corners})


# ================================================================================================
# Line segments
# ================================================================================================


@dataclass
class Segment:
    """A visible line segment in one camera: ``edge`` (polyhedron edge index, or the edge label of a
    CSG part), noisy endpoints ``q`` (2, 2) (rows: start, end), exact ``q_true`` and the edge
    parameters ``t`` (2,) of the ends (polyhedra: fraction along the edge; CSG lines: arc length)."""

    camera: str
    edge: object
    q: np.ndarray
    q_true: np.ndarray
    t: np.ndarray


def segments_with_endpoint_noise(model, value, cameras, sigma: float, rng=None, *, margin_px: float = 1.0,
                                 min_length_px: float = 5.0, spacing_px: float = 1.0, features=None,
                                 labels=None, occluders=None) -> list:
    """Visible line segments with N(0, σ²) noise on u and v of both endpoints.

    ``model``: a :class:`lp.primitives.polyhedra.PolyhedronVar` (``value``: its ambient value) — the
    segments of :func:`lp.primitives.polyhedra.visible_segments` (ray casting against the model's faces,
    longest visible run per edge, ends refined by bisection); or a CSG part (``value``: its values as
    for :func:`sample_visible`) — every straight edge (``GeomAbs_Line``) sampled ``spacing_px`` apart
    with exact hidden-line removal, each visible run of at least ``min_length_px`` one segment from its
    first to its last sample (``occluders``: the shape that hides, default the part). Endpoints closer
    than ``margin_px`` to the border are not produced.
    Returns a list of :class:`Segment` in camera order.
    """
    from lp.primitives import polyhedra

    if not (np.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma must be a non-negative number of pixels, not {sigma}")
    rng = _rng(rng)
    out = []
    if isinstance(model, polyhedra.PolyhedronVar):
        for cam in cameras:
            for k, t0, t1, q0, q1 in polyhedra.visible_segments(model, value, cam, margin_px=margin_px,
                                                                min_length_px=min_length_px):
                qt = np.array([q0, q1], float)
                out.append(Segment(cam.name, int(k), qt + (rng.normal(0.0, sigma, (2, 2)) if sigma > 0 else 0.0),
                                   qt, np.array([t0, t1])))
        return out
    from lp.primitives import cad

    shape = cad.build_solid(model, value)
    if features is None:
        features = cad.identify_edges(model, value, strict=False, shape=shape).features
    if labels is None:
        labels = [edge_label(f.curve) for f in features]
    lines = [(lab, f) for lab, f in zip(labels, features) if f.edge_type == "GeomAbs_Line"]
    if not lines:
        return out
    owners = cad.part_owners(model, value)
    seen_by = shape if occluders is None else occluders
    for cam in cameras:
        vis = part_visibility(seen_by, cam, spacing_px, [f for _, f in lines], [lab for lab, _ in lines], owners,
                              margin_px)
        for cs in vis.edges:
            if len(cs.t) < 2:
                continue
            t_all = np.concatenate([cs.t, cs.t_hidden])
            seen = np.concatenate([np.ones(len(cs.t), bool), np.zeros(len(cs.t_hidden), bool)])
            qa = np.concatenate([cs.q, np.zeros((len(cs.t_hidden), 2))])
            o = np.argsort(t_all, kind="stable")
            t_all, seen, qa = t_all[o], seen[o], qa[o]
            runs, cur = [], []
            for i in range(len(t_all)):  # runs of consecutive visible samples
                if seen[i]:
                    cur.append(i)
                else:
                    if len(cur) >= 2:
                        runs.append(cur)
                    cur = []
            if len(cur) >= 2:
                runs.append(cur)
            for r in runs:
                qt = qa[[r[0], r[-1]]]
                if np.linalg.norm(qt[1] - qt[0]) < min_length_px:
                    continue
                noise = rng.normal(0.0, sigma, (2, 2)) if sigma > 0 else 0.0
                out.append(Segment(cam.name, cs.label, qt + noise, qt, t_all[[r[0], r[-1]]]))
    return out


# ================================================================================================
# lp simulate PART CAMERAS
# ================================================================================================


@dataclass
class SimulateResult:
    """What :func:`run_simulate` wrote: the scene file (or None), observation CSV files, images,
    the :class:`SampledObservations` per part and the segments."""

    scene: Path | None
    observation_files: list
    images: list
    samples: dict
    segments: list = field(default_factory=list)
    warnings: list = field(default_factory=list)


def run_simulate(part_file, cameras_file, out_dir, spacing_px: float = 5.0, sigma: float = 0.3,
                 outlier_fraction: float = 0.0, outlier_px: float = DEFAULT_OUTLIER_PX, vertices: bool = False,
                 images: str = "shaded", blur_px: float = 0.0, noise_gray: float = 0.0, clutter: int = 0,
                 seed: int = 0, segments: bool = False, progress: bool = True, supersample: int = 4) -> SimulateResult:
    """``lp simulate PART CAMERAS --out DIR``: simulate every ``[parts.NAME]`` of ``part_file`` in every
    ``[cameras.NAME]`` of ``cameras_file`` (the same file is fine) from their **true** values.

    Writes ``DIR/observations/CAMERA_PART_LABEL.csv`` (``u,v``), ``DIR/observations/index.csv`` (one
    row per file: file, part, edge, camera, kind, n, n_outliers), ``DIR/observations/truth.csv`` (one
    row per point: file, row, t, u_true, v_true, outlier), with ``vertices``
    ``DIR/observations/vertices.csv`` (tie points ``point,camera,u,v``) and ``vertices_truth.csv``
    (``point,X,Y,Z``), with ``segments`` ``DIR/observations/segments.csv``; ``DIR/images/CAMERA.png``
    (``images`` "shaded" or "edges", :func:`lp.sim.render.render`; "none": no images) and
    ``DIR/scene.toml``, a scene with the cameras, the parts and one ``curve_points`` observation per
    CSV file (and ``tie_points`` for vertices seen twice or more), which ``lp adjust`` runs.
    File names from camera, part and edge names are :class:`lp.outputs.FileStems` stems (safe, unique
    per folder: cameras ``a:b`` and ``a.b`` give ``images/a.b.png`` and ``images/a.b-2.png``).

    Random streams: the points use ``default_rng(seed)`` (cameras in file order), camera i's image
    ``seed = (seed, i)`` in :func:`lp.sim.render.render`, the segments ``default_rng([seed, 7])``.
    Bad input raises :class:`lp.errors.InputError`.
    """
    import cadquery as cq
    from lp.primitives import cad

    import lp.sim.render as rd
    from lp.scene.cameras import load_cameras
    from lp.scene.parts import load_parts
    from lp.scene.reading import read_document
    from lp.variables import Values

    part_path, cameras_path, out = Path(part_file), Path(cameras_file), Path(out_dir)
    if images not in IMAGE_MODES:
        raise InputError(None, "--images", f"unknown mode '{images}'; modes: {', '.join(IMAGE_MODES)}")
    part_doc = read_document(part_path)
    cam_section = load_cameras(cameras_path, part_doc if cameras_path.resolve() == part_path.resolve() else None)
    part_section = load_parts(part_path, part_doc, taken={n: "cameras" for n in cam_section.entries})
    parts, cam_entries = part_section.entries, cam_section.entries
    initial = Values({**cam_section.initial, **part_section.initial})
    true = Values({**cam_section.true, **part_section.true})
    cams = list(cam_section.cameras("true").values())
    if images != "none":
        for c in cams:
            if not (c.intrinsics.width and c.intrinsics.height):
                raise InputError(cameras_path, f"cameras.{c.name}.width",
                                 "missing: images need width and height (or use --images none)")
    obs_dir, img_dir = out / "observations", out / "images"
    try:
        obs_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(out, None, f"cannot create the output directory ({exc.strerror or exc})") from None
    rng = np.random.default_rng(seed)
    samples, shapes, files, warnings = {}, {}, [], []
    for pname, entry in parts.items():
        tvals = Values({v: true[v] for v in entry.variables.values()})
        try:
            shapes[pname] = (cad.build_solid(entry.node, tvals), tvals)
        except ValueError as exc:
            raise InputError(part_path, f"parts.{pname}", f"the true part cannot be built: {exc}") from None
    # several parts hide each other: visibility and images use their compound
    scene_shape = next(iter(shapes.values()))[0] if len(shapes) == 1 else \
        cq.Compound.makeCompound([sh for sh, _ in shapes.values()])
    for pname, entry in parts.items():
        shape, tvals = shapes[pname]
        samples[pname] = sample_visible(entry.node, tvals, cams, spacing_px, sigma, rng, outlier_fraction, outlier_px,
                                        vertices, features=entry.features, labels=entry.labels, part_name=pname,
                                        shape=shape, occluders=scene_shape, progress=progress)
        if samples[pname].n_points == 0:
            warnings.append(f"part '{pname}': no visible edge or outline falls in any image")
    # ---- observation files
    index_rows, truth_rows, vertex_rows, scene_obs = [], [], [], []
    csv_stems = FileStems(taken=("index", "truth", "vertices", "vertices_truth", "vertex_ties", "segments"))
    for pname, so in samples.items():
        for s in so.sets:
            if s.kind == "vertex":
                for nm, q, qt, o in zip(s.names, s.q, s.q_true, s.outlier):
                    vertex_rows.append((nm, s.camera, q, qt, o))
                continue
            fname = f"{csv_stems.stem(s.camera, pname, s.label)}.csv"
            write_csv(obs_dir / fname, ("u", "v"), [(format_number(u), format_number(v)) for u, v in s.q])
            files.append(obs_dir / fname)
            index_rows.append((fname, pname, s.label, s.camera, s.kind, s.n, int(s.outlier.sum())))
            for r, (t, qt, o) in enumerate(zip(s.t, s.q_true, s.outlier)):
                truth_rows.append((fname, r + 1, format_number(t), format_number(qt[0]), format_number(qt[1]), int(o)))
            if s.curve is not None and s.label in parts[pname].edges:
                scene_obs.append({"type": "curve_points", "camera": s.camera, "part": pname, "edge": s.label,
                                  "file": f"observations/{fname}", "sigma": sigma if sigma > 0 else 1.0})
            else:
                warnings.append(f"{fname}: '{s.label}' is not an edge or outline name of part '{pname}'; "
                                f"written but not used in scene.toml")
    write_csv(obs_dir / "index.csv", ("file", "part", "edge", "camera", "kind", "n", "n_outliers"), index_rows)
    write_csv(obs_dir / "truth.csv", ("file", "row", "t", "u_true", "v_true", "outlier"), truth_rows)
    if vertices:
        write_csv(obs_dir / "vertices.csv", ("point", "camera", "u", "v"),
                   [(nm, c, format_number(q[0]), format_number(q[1])) for nm, c, q, _, _ in vertex_rows])
        write_csv(obs_dir / "vertices_truth.csv", ("point", "X", "Y", "Z", "camera", "u_true", "v_true", "outlier"),
                   [(nm, *[format_number(x) for x in _vertex_point(samples, nm)], c, format_number(qt[0]),
                     format_number(qt[1]), int(o))
                    for nm, c, _, qt, o in vertex_rows])
        files += [obs_dir / "vertices.csv"]
        counts = {}
        for nm, *_ in vertex_rows:
            counts[nm] = counts.get(nm, 0) + 1
        tie = [(nm, c, q) for nm, c, q, _, _ in vertex_rows if counts[nm] >= 2]
        if tie:
            write_csv(obs_dir / "vertex_ties.csv", ("point", "camera", "u", "v"),
                       [(nm, c, format_number(q[0]), format_number(q[1])) for nm, c, q in tie])
            scene_obs.append({"type": "tie_points", "file": "observations/vertex_ties.csv",
                              "sigma": sigma if sigma > 0 else 1.0, "label": "vertices"})
    segs = []
    if segments:
        srng = np.random.default_rng([seed, 7])
        rows = []
        for pname, entry in parts.items():
            shape, tvals = shapes[pname]
            ss = segments_with_endpoint_noise(entry.node, tvals, cams, sigma, srng, features=entry.features,
                                              labels=entry.labels, occluders=scene_shape)
            segs += ss
            rows += [(pname, s.edge, s.camera, *[format_number(x) for x in s.q.ravel()],
                      *[format_number(x) for x in s.q_true.ravel()])
                     for s in ss]
        write_csv(obs_dir / "segments.csv", ("part", "edge", "camera", "u0", "v0", "u1", "v1",
                                              "u0_true", "v0_true", "u1_true", "v1_true"), rows)
        files.append(obs_dir / "segments.csv")
    # ---- images
    written = []
    if images != "none":
        from lp.progress import progress as progress_bar

        it = progress_bar(list(enumerate(cams)), desc="render", unit="camera", enabled=progress)
        mesh, image_stems = None, FileStems()
        for i, cam in it:
            vis = None
            if images == "shaded" and mesh is None:
                mesh = rd.mesh_shape(scene_shape, rd.mesh_tolerance(scene_shape, cams))
            if images == "edges":
                vis = [part_visibility(scene_shape, cam, 1.0, entry.features, entry.labels,
                                       cad.part_owners(entry.node, shapes[pname][1])) for pname, entry in parts.items()]
            r = rd.render(scene_shape, cam, images, mesh=mesh, visibility=vis, blur_px=blur_px, noise_gray=noise_gray,
                          clutter=clutter, seed=(seed, i), supersample=supersample)
            written.append(rd.write_png(img_dir / f"{image_stems.stem(cam.name)}.png", r.image))
    # ---- scene
    scene_path = None
    if scene_obs:
        scene_path = out / "scene.toml"
        settings = dict(spacing_px=spacing_px, sigma=sigma, outlier_fraction=outlier_fraction, seed=seed)
        write_simulated_scene(scene_path, part_doc, parts, cam_entries, initial, true, scene_obs, part_path,
                              cameras_path, settings)
    else:
        warnings.append("no observation falls in any image: scene.toml not written")
    return SimulateResult(scene_path, files, written, samples, segs, warnings)


def _vertex_point(samples, name):
    for so in samples.values():
        if name in so.vertices:
            return so.vertices[name]
    return (math.nan,) * 3
