"""A simulated survey (seed 000 §3-5, issue 19 item 4): a workpiece of several objects of the
knowledge base seen from a few viewpoints, reconstructed image by image, clustered and fused.

The scene (:class:`SurveyScene`, read from TOML by :func:`load_survey`; docs/vss.md gives the
format) holds parts of known types, dimensions and ground poses, cameras (position, look-at point,
focal length, image size, segment σ), the clustering weight and method, GR and OPC thresholds and
a seed. :func:`run_survey` runs the pipeline on one noise draw:

1. **images** (:func:`image_segments`): every edge of every part, hidden-line removed by
   :func:`lp.primitives.polyhedra.visible_segments` with the faces of all the other parts as
   occluders (a part's own faces that contain the edge are skipped), clipped to the image frame
   (1 px margin) and to z_cam > 0; an edge split by an occluder keeps its longest visible run;
   runs shorter than ``min_length_px`` are dropped. Both endpoints get N(0, σ²) noise on u and v. The
   segments carry their true model edge numbers: Structural Matching's labels are given;
2. **GR per labelled part per image** (:func:`lp.vss.reconstruct.reconstruct_views` with the scene's
   GR options) → :class:`lp.vss.parts.ObjectPart` (world mm) by :meth:`ObjectPart.from_gr`; a part
   whose GR stops on a contradiction or yields no element is lost (counted);
3. **clustering** (:func:`lp.vss.scenery.cluster_parts`, the one implementation: OPC of every pair
   in both orders, the merged model M of a cluster, incompleteness from the EOP status flags of GR
   on M's data) by the greedy, comprehensive or exact method, with the distance scale L the size of
   the scene (:func:`scene_scale`);
4. **fusion** (:func:`lp.vss.fusion.fuse`) of every cluster: segments of all its parts, labels mapped
   by the association under which each part joined the cluster's merged model.

:func:`survey_metrics` compares with the truth: the adjusted Rand index of the clustering
(:func:`adjusted_rand_index`), objects completed, mean vertex errors of GR per part and of the fused
objects. Bad scene files raise :class:`lp.errors.InputError` in one line.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.special import comb

from lp.camera import Camera, Intrinsics, Pose
from lp.errors import InputError, LpError
from lp.primitives.polyhedra import PolyhedronVar, visible_segments
from lp.rotations import Rz
from lp.vss.compatibility import OPCOptions, associations
from lp.vss.fusion import PartView, fuse
from lp.vss.models_toml import load_knowledge_base
from lp.vss.parts import ObjectPart
from lp.vss.polyhedron import check_model, polyhedral_model
from lp.vss.reconstruct import View, reconstruct_views
from lp.vss.rules import GROptions
from lp.vss.scenery import METHODS as SCENERY_METHODS
from lp.vss.scenery import cluster_parts
from lp.vss.segments import Segment

__all__ = ["SurveyPart", "SurveyCamera", "SurveyScene", "ImagePart", "Cluster", "SurveyResult",
           "METHODS", "load_survey", "look_at_camera", "part_polyhedron", "truth_value", "image_segments", "adjusted_rand_index",
           "scene_scale", "scene_images", "image_parts", "cluster_and_fuse", "run_survey", "survey_metrics", "survey_summary", "format_summary", "SURVEY_GR", "SURVEY_OPC"]

#: the clustering methods the survey offers (those of :func:`lp.vss.scenery.cluster_parts` but the
#: exhaustive enumeration, which is limited to 10 parts)
METHODS = tuple(m for m in SCENERY_METHODS if m != "exhaustive")

#: GR's thresholds for 0.5-1 px segments at the survey's distances (GR's defaults, 10 mm and 1°,
#: stop on contradictions at 0.5 px: issue 18's measurement); a scene file may override them
SURVEY_GR = GROptions(meet_distance=150.0, vertex_tol=150.0, angle_tol_deg=6.0, d_margin=10.0)
#: OPC thresholds for parts from single images at those distances (neighbours of one type are
#: ≥ 1 m apart in the scene); a scene file may override them
SURVEY_OPC = OPCOptions(lateral_tol=150.0, vertex_tol=200.0, angle_tol_deg=6.0, d_margin=30.0)


@dataclass(frozen=True)
class SurveyPart:
    """One true object: ``name``, model ``type``, ``dims`` (dimension name → mm; missing ones at the
    design), ground ``position`` (X0, Y0 mm) and ``heading_deg`` (about z)."""

    name: str
    type: str
    dims: dict
    position: tuple
    heading_deg: float = 0.0


@dataclass(frozen=True)
class SurveyCamera:
    """One viewpoint: ``name``, projection centre ``position`` (mm), ``look_at`` point, ``f_px``,
    image ``size`` (width, height px) and the segments' ``sigma_px``."""

    name: str
    position: tuple
    look_at: tuple
    f_px: float
    size: tuple
    sigma_px: float


@dataclass(frozen=True, eq=False)
class SurveyScene:
    """A survey scene (module docstring): the knowledge base ``kb`` (and its ``kb_path``), the
    ``parts`` and ``cameras``, clustering ``w`` and ``method``, ``draws`` (noise draws of the
    benchmark), ``seed``, ``gr`` and ``opc`` options, ``min_length_px`` and the ``source`` file."""

    kb: object
    parts: tuple
    cameras: tuple
    w: float = 0.5
    method: str = "exact"
    draws: int = 20
    seed: int = 0
    gr: GROptions = SURVEY_GR
    opc: OPCOptions = SURVEY_OPC
    min_length_px: float = 10.0
    kb_path: str | None = None
    source: str | None = None
    _images: tuple | None = field(default=None, repr=False)


# --- reading -------------------------------------------------------------------------------------

def _num(path, key, v, *, positive=False, nonneg=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise InputError(path, key, f"must be a finite number, got {v!r}")
    if positive and not v > 0:
        raise InputError(path, key, f"must be > 0, got {v!r}")
    if nonneg and not v >= 0:
        raise InputError(path, key, f"must be >= 0, got {v!r}")
    return float(v)


def _vec(path, key, v, n):
    if not isinstance(v, list) or len(v) != n:
        raise InputError(path, key, f"must be a list of {n} numbers")
    return tuple(_num(path, f"{key}[{i}]", x) for i, x in enumerate(v))


def _table(path, key, v, allowed, required=()):
    if not isinstance(v, dict):
        raise InputError(path, key, "must be a table")
    extra = sorted(set(v) - set(allowed))
    if extra:
        raise InputError(path, key, f"unknown key {extra[0]!r} (allowed: {', '.join(sorted(allowed))})")
    for r in required:
        if r not in v:
            raise InputError(path, key, f"missing key {r!r}")
    return v


_TOP = {"knowledge_base", "seed", "draws", "w", "method", "min_length_px", "camera", "part", "gr", "opc"}
_GR_KEYS = ("meet_distance", "vertex_tol", "angle_tol_deg", "min_angle_deg", "d_margin", "distance_margin")
_OPC_KEYS = ("lateral_tol", "vertex_tol", "angle_tol_deg", "d_margin")


def load_survey(path) -> SurveyScene:
    """The :class:`SurveyScene` of a TOML file (docs/vss.md, "The survey scene"). The knowledge base path is
    relative to the file. Raises :class:`lp.errors.InputError` (``FILE: key: problem``) for an
    unreadable file, bad TOML, unknown or missing keys, bad numbers, an unknown model or dimension,
    duplicate names, a camera looking along the vertical or at its own position."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(path, None, f"cannot be read ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise InputError(path, None, "is not UTF-8 text") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(path, None, f"not TOML ({str(exc).splitlines()[0]})") from None
    _table(path, "(top level)", data, _TOP, ("knowledge_base", "camera", "part"))
    kbp = data["knowledge_base"]
    if not isinstance(kbp, str) or not kbp:
        raise InputError(path, "knowledge_base", "must be a file name (string)")
    kb_path = (path.parent / kbp).resolve()
    if not kb_path.is_file():
        raise InputError(path, "knowledge_base", f"no such file: {kbp}")
    kb = load_knowledge_base(kb_path)
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(path, "seed", f"must be an integer >= 0, got {seed!r}")
    draws = data.get("draws", 20)
    if isinstance(draws, bool) or not isinstance(draws, int) or draws < 1:
        raise InputError(path, "draws", f"must be an integer >= 1, got {draws!r}")
    w = _num(path, "w", data.get("w", 0.5))
    if not 0.0 <= w <= 1.0:
        raise InputError(path, "w", f"must be in [0, 1], got {w!r}")
    method = data.get("method", "exact")
    if method not in METHODS:
        raise InputError(path, "method", f"must be one of {', '.join(METHODS)}, got {method!r}")
    min_len = _num(path, "min_length_px", data.get("min_length_px", 10.0), positive=True)
    gr = SURVEY_GR
    if "gr" in data:
        g = _table(path, "gr", data["gr"], _GR_KEYS)
        gr = replace(gr, **{k: _num(path, f"gr.{k}", v, nonneg=True) for k, v in g.items()})
    opc_kw = {k: getattr(SURVEY_OPC, k) for k in _OPC_KEYS}
    if "opc" in data:
        o = _table(path, "opc", data["opc"], _OPC_KEYS)
        opc_kw.update({k: _num(path, f"opc.{k}", v, nonneg=True) for k, v in o.items()})
    opc = OPCOptions(**opc_kw, gr=replace(gr, meet_distance=opc_kw["lateral_tol"], vertex_tol=opc_kw["vertex_tol"],
                                          angle_tol_deg=opc_kw["angle_tol_deg"], d_margin=opc_kw["d_margin"]))
    cams, names = [], set()
    if not isinstance(data["camera"], list) or not data["camera"]:
        raise InputError(path, "camera", "must be a non-empty array of tables ([[camera]])")
    for i, c in enumerate(data["camera"]):
        k = f"camera[{i}]"
        _table(path, k, c, {"name", "position", "look_at", "f_px", "size", "sigma_px"},
               ("name", "position", "look_at", "f_px", "size", "sigma_px"))
        name = c["name"]
        if not isinstance(name, str) or not name or name in names:
            raise InputError(path, f"{k}.name", f"must be a unique non-empty string, got {name!r}")
        names.add(name)
        pos, at = _vec(path, f"{k}.position", c["position"], 3), _vec(path, f"{k}.look_at", c["look_at"], 3)
        d = np.subtract(at, pos)
        if np.linalg.norm(d) == 0 or np.linalg.norm(d[:2]) <= 1e-9 * np.linalg.norm(d):
            raise InputError(path, f"{k}.look_at", "must differ from the position and not be straight above or below it")
        size = c["size"]
        if (not isinstance(size, list) or len(size) != 2
                or not all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in size)):
            raise InputError(path, f"{k}.size", "must be [width, height], two positive integers (px)")
        cams.append(SurveyCamera(name, pos, at, _num(path, f"{k}.f_px", c["f_px"], positive=True), tuple(size),
                                 _num(path, f"{k}.sigma_px", c["sigma_px"], nonneg=True)))
    parts, pnames = [], set()
    if not isinstance(data["part"], list) or not data["part"]:
        raise InputError(path, "part", "must be a non-empty array of tables ([[part]])")
    for i, p in enumerate(data["part"]):
        k = f"part[{i}]"
        _table(path, k, p, {"name", "type", "position", "heading_deg", "dimensions"}, ("name", "type", "position"))
        name = p["name"]
        if not isinstance(name, str) or not name or name in pnames:
            raise InputError(path, f"{k}.name", f"must be a unique non-empty string, got {name!r}")
        pnames.add(name)
        typ = p["type"]
        if not isinstance(typ, str) or typ not in kb.models:
            raise InputError(path, f"{k}.type", f"no model {typ!r} in {kbp} (it has {', '.join(kb.names())})")
        model = kb[typ]
        known = [d.name for d in model.dimensions]
        dims = _table(path, f"{k}.dimensions", p.get("dimensions", {}), known)
        dims = {n: _num(path, f"{k}.dimensions.{n}", v, positive=True) for n, v in dims.items()}
        parts.append(SurveyPart(name, typ, dims, _vec(path, f"{k}.position", p["position"], 2),
                                _num(path, f"{k}.heading_deg", p.get("heading_deg", 0.0))))
    for typ in {p.type for p in parts}:
        try:
            check_model(kb[typ])
        except InputError as exc:
            raise InputError(path, "knowledge_base", f"model {typ}: {exc.problem}") from None
    return SurveyScene(kb, tuple(parts), tuple(cams), w, method, draws, seed, gr, opc, min_len, str(kb_path), str(path))


# --- geometry -------------------------------------------------------------------------------------

def look_at_camera(cam: SurveyCamera) -> Camera:
    """The :class:`lp.camera.Camera` of a viewpoint: looking from ``position`` at ``look_at``, image
    rows horizontal (x_cam ⟂ world z), principal point at the image centre, no distortion."""
    C = np.asarray(cam.position, float)
    z = np.asarray(cam.look_at, float) - C
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    w, h = cam.size
    intr = Intrinsics(fx=cam.f_px, fy=cam.f_px, cx=(w - 1) / 2, cy=(h - 1) / 2, width=w, height=h)
    return Camera(intr, Pose(np.vstack([x, y, z]), C), name=cam.name)


def part_polyhedron(scene: SurveyScene, part: SurveyPart) -> PolyhedronVar:
    """The ground-pose :class:`lp.primitives.polyhedra.PolyhedronVar` of a true part's model."""
    return PolyhedronVar(part.name, model=polyhedral_model(scene.kb[part.type]), pose="ground")


def truth_value(scene: SurveyScene, part: SurveyPart) -> np.ndarray:
    """The ambient value of a true part's ground-pose polyhedron."""
    poly = part_polyhedron(scene, part)
    d = np.array(poly.model.design, float)
    for i, n in enumerate(poly.model.dim_names):
        d[i] = part.dims.get(n, d[i])
    return poly.value_from(Rz(math.radians(part.heading_deg)), (part.position[0], part.position[1], 0.0), d)


def image_segments(scene: SurveyScene, camera: Camera, n_samples: int = 300, margin_px: float = 1.0) -> dict:
    """Noise-free visible segments in one camera: {part index: [(0-based edge, q_start, q_end)]}
    (module docstring, step 1); parts with none are left out."""
    polys = [part_polyhedron(scene, p) for p in scene.parts]
    Vs = [poly.vertices(truth_value(scene, p)) for poly, p in zip(polys, scene.parts)]
    out = {}
    for j, (poly, part) in enumerate(zip(polys, scene.parts)):
        others = [V[list(f)] for i, (other, V) in enumerate(zip(polys, Vs)) if i != j for f in other.model.faces]
        segs = [(k, q0, q1) for k, _, _, q0, q1 in
                visible_segments(poly, truth_value(scene, part), camera, n_samples=n_samples, margin_px=margin_px,
                                 min_length_px=scene.min_length_px, occluders=others)]
        if segs:
            out[j] = segs
    return out


def adjusted_rand_index(labels_true, labels_pred) -> float:
    """The adjusted Rand index (Hubert & Arabie 1985) of two labellings of the same items: with the
    contingency table n_ij, row sums a_i, column sums b_j and n items,

        ARI = (Σ C(n_ij, 2) − E) / (½ [Σ C(a_i, 2) + Σ C(b_j, 2)] − E),  E = Σ C(a_i, 2) Σ C(b_j, 2) / C(n, 2).

    1 for identical partitions, ~0 for chance agreement; 1.0 when both partitions are trivial in
    the same way (the formula's 0/0: all singletons or one cluster, n < 2 included)."""
    a, b = list(labels_true), list(labels_pred)
    if len(a) != len(b):
        raise ValueError("the two labellings have different lengths")
    n = len(a)
    ia = {x: i for i, x in enumerate(dict.fromkeys(a))}
    ib = {x: i for i, x in enumerate(dict.fromkeys(b))}
    T = np.zeros((len(ia), len(ib)))
    for x, y in zip(a, b):
        T[ia[x], ib[y]] += 1
    sij = float(comb(T, 2).sum())
    sa, sb = float(comb(T.sum(1), 2).sum()), float(comb(T.sum(0), 2).sum())
    tot = float(comb(n, 2))
    e = sa * sb / tot if tot > 0 else 0.0
    den = 0.5 * (sa + sb) - e
    if den == 0:
        return 1.0 if sij == e or (sa == sb == sij) else 0.0
    return (sij - e) / den


# --- pipeline -------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class ImagePart:
    """One labelled part in one image: ``truth`` (index of the true part), ``camera`` index, its
    noisy ``segments`` (:class:`lp.vss.segments.Segment`, true labels), the GR ``part``
    (:class:`lp.vss.parts.ObjectPart`, None when lost) and ``problem`` (why it was lost)."""

    truth: int
    camera: int
    segments: tuple
    part: ObjectPart | None
    problem: str | None = None


@dataclass(frozen=True, eq=False)
class Cluster:
    """One cluster: ``members`` (indices into :attr:`SurveyResult.parts`), the ``type``, each member's
    ``associations`` (the :class:`lp.vss.compatibility.Association` under which it joined the
    cluster's merged model, whose frame is the first member's; None for the first, and for every
    member of a cluster whose parts do not merge), the ``fused`` result (:class:`lp.vss.fusion.Fused`,
    None when fusion failed or was not asked for) and ``problem``."""

    type: str
    members: tuple
    associations: tuple
    fused: object = None
    problem: str | None = None


@dataclass(frozen=True, eq=False)
class SurveyResult:
    """One run of :func:`run_survey`: ``image_parts`` (every labelled part of every image), ``parts``
    (indices into image_parts of those that GR turned into object parts), ``clusters``, the ``method``
    and the ``cameras`` (:class:`lp.camera.Camera`)."""

    scene: SurveyScene
    cameras: tuple
    image_parts: tuple
    parts: tuple
    clusters: tuple
    method: str


def scene_scale(parts) -> float:
    """The survey's distance scale L (mm): the largest distance between the centres of any two of
    ``parts`` (:class:`lp.vss.parts.ObjectPart`, all types); 1.0 when there are fewer than two or
    all centres coincide.

    The survey passes this number to :func:`lp.vss.scenery.cluster_parts` rather than its
    ``"max"``: "max" is the largest distance between two *compatible* parts, in a survey the size
    of one object, which makes merging two halves of one object cost as much in distance as it
    gains in completeness; with L the size of the scene the distance term only separates parts
    that are far apart in the scene. (A number also lets greedy decide only the pairs it needs.)"""
    X = np.array([p.centre for p in parts], float).reshape(-1, 3)
    if len(X) < 2:
        return 1.0
    D = float(np.sqrt(((X[:, None, :] - X[None, :, :]) ** 2).sum(axis=2)).max())
    return D if D > 0 else 1.0


def scene_images(scene: SurveyScene) -> tuple:
    """The scene's cameras (:class:`lp.camera.Camera`) and their noise-free segments
    (:func:`image_segments` per camera), computed once per scene object (memoised on it: the
    hidden-line removal is the slow step)."""
    cached = scene._images
    if cached is None:
        cams = tuple(look_at_camera(c) for c in scene.cameras)
        cached = (cams, tuple(image_segments(scene, cam) for cam in cams))
        object.__setattr__(scene, "_images", cached)
    return cached


def image_parts(scene: SurveyScene, rng: np.random.Generator | None) -> tuple:
    """Steps 1-2 of one noise draw (``rng`` None: noise-free): every labelled part of every image
    with its noisy segments and GR's :class:`lp.vss.parts.ObjectPart` (:class:`ImagePart`)."""
    cams, images = scene_images(scene)
    out = []
    for ci, (sc, cam, segs_by_part) in enumerate(zip(scene.cameras, cams, images)):
        for j, segs in sorted(segs_by_part.items()):
            noisy = []
            for k, q0, q1 in segs:
                if rng is not None and sc.sigma_px > 0:
                    q0 = q0 + rng.normal(0.0, sc.sigma_px, 2)
                    q1 = q1 + rng.normal(0.0, sc.sigma_px, 2)
                noisy.append(Segment(k + 1, q0, q1))
            typ = scene.parts[j].type
            sigma = sc.sigma_px if sc.sigma_px > 0 else 1.0
            part, problem = None, None
            try:
                rec = reconstruct_views(scene.kb[typ], [View(cam, tuple(noisy), sigma)], scene.gr)
                if rec.gr.contradiction is not None:
                    problem = f"GR stopped on a contradiction: {rec.gr.contradiction}"
                else:
                    part = ObjectPart.from_gr(rec.gr, typ, name=f"{scene.parts[j].name}@{sc.name}", image=sc.name,
                                              camera=sc.name)
                    if not part.edges and not part.vertices:
                        part, problem = None, "GR determined no edge and no vertex"
            except LpError as exc:
                problem = str(exc)
            out.append(ImagePart(j, ci, tuple(noisy), part, problem))
    return tuple(out)


def cluster_and_fuse(scene: SurveyScene, parts_of_images, method: str, fuse_clusters: bool = True) -> SurveyResult:
    """Steps 3-4 on the :class:`ImagePart` list of :func:`image_parts`: clustering by ``method``
    (:func:`lp.vss.scenery.cluster_parts` with the scene's w and OPC options and the distance scale
    :func:`scene_scale`) and the fusion of every cluster, each part's labels mapped by the association
    under which it joined its cluster's merged model. Returns a :class:`SurveyResult`. Raises
    :class:`lp.errors.InputError` for an unknown method."""
    if method not in METHODS:
        raise InputError(None, "method", f"must be one of {', '.join(METHODS)}, got {method!r}")
    cams, _ = scene_images(scene)
    ips = tuple(parts_of_images)
    used = tuple(i for i, ip in enumerate(ips) if ip.part is not None)
    clusters = []
    if used:
        parts = [ips[i].part for i in used]
        res = cluster_parts(parts, scene.kb, scene.w, method, scene.opc, distance_scale=scene_scale(parts))
        groups = res.clusters
    else:
        groups, res = (), None
    for members in groups:
        typ = ips[used[members[0]]].part.model
        rows = associations(scene.kb[typ])
        idx = [res.associations.get(m) for m in members]
        # the first part is M's frame (the identity); the others by the row they joined M under
        assocs = (None,) + tuple(None if a is None else rows[a - 1] for a in idx[1:])
        fused, problem = None, None
        if len(members) > 1 and any(a is None for a in idx):
            problem = "the cluster's parts do not merge into one model"
        elif fuse_clusters:
            pvs = []
            for m, a in zip(members, assocs):
                ip = ips[used[m]]
                pvs.append(PartView(cams[ip.camera], ip.segments, a, scene.cameras[ip.camera].sigma_px or 1.0, ip.part))
            try:
                fused = fuse(scene.kb[typ], pvs, name=f"object {len(clusters) + 1}")
                if not fused.solution.converged:
                    problem = f"the adjustment did not converge: {fused.solution.message}"
            except LpError as exc:
                problem = str(exc)
        clusters.append(Cluster(typ, tuple(members), assocs, fused, problem))
    return SurveyResult(scene, cams, ips, used, tuple(clusters), method)


def run_survey(scene: SurveyScene, rng: np.random.Generator | None, method: str | None = None,
               fuse_clusters: bool = True) -> SurveyResult:
    """One noise draw of the whole pipeline (module docstring): :func:`image_parts` then
    :func:`cluster_and_fuse`; ``rng`` None: noise-free; ``method`` overrides the scene's. Returns a
    :class:`SurveyResult`. Raises :class:`lp.errors.InputError` for an unknown method."""
    method = method or scene.method
    if method not in METHODS:
        raise InputError(None, "method", f"must be one of {', '.join(METHODS)}, got {method!r}")
    return cluster_and_fuse(scene, image_parts(scene, rng), method, fuse_clusters)


def _vertex_error(scene, j, vertices: dict):
    V = part_polyhedron(scene, scene.parts[j]).vertices(truth_value(scene, scene.parts[j]))
    return [float(np.linalg.norm(np.asarray(p) - V[v - 1])) for v, p in vertices.items()]


def survey_metrics(result: SurveyResult) -> dict:
    """Metrics of one run against the truth (plain numbers):

    - ``ari``: :func:`adjusted_rand_index` of the clusters against the true objects, over the parts
      that entered the clustering; ``n_parts``, ``n_lost`` (labelled image parts GR lost), ``n_clusters``;
    - ``completed``: true objects that are exactly one cluster (all their parts, no other) whose fusion
      converged with every component determined; ``recovered``: true objects that are exactly one
      cluster; ``n_objects``: true objects seen in at least one GR part;
    - ``gr_vertex_mean`` / ``gr_vertex_max``: errors (mm) of every vertex GR found, per part;
      ``fused_vertex_mean`` / ``fused_vertex_max``: of every vertex of each fused object whose cluster
      is pure (one true object) and whose adjustment converged with every component determined
      (an object with a held dimension is incomplete: its held value is the design's), against that
      object; ``fused_gr_vertex_mean``: the same restricted to
      the vertices GR found in the cluster's parts (the like-for-like comparison).
    """
    scene = result.scene
    parts = result.parts
    truth = [result.image_parts[i].truth for i in parts]
    pred = [0] * len(parts)
    for ci, c in enumerate(result.clusters):
        for m in c.members:
            pred[m] = ci
    ari = adjusted_rand_index(truth, pred) if parts else float("nan")
    gr_err = []
    for i in parts:
        ip = result.image_parts[i]
        gr_err += _vertex_error(scene, ip.truth, {v.vertex: v.p for v in ip.part.vertices})
    fused_err, fused_gr_err = [], []
    completed = recovered = 0
    seen = set(truth)
    for c in result.clusters:
        objs = {truth[m] for m in c.members}
        if len(objs) != 1:
            continue
        j = objs.pop()
        whole = sum(1 for t in truth if t == j) == len(c.members)
        recovered += whole
        if c.fused is None or c.problem is not None or c.fused.held:
            continue
        V = c.fused.vertices
        e = _vertex_error(scene, j, {v + 1: V[v] for v in range(len(V))})
        fused_err += e
        grv = {v.vertex for m in c.members for v in result.image_parts[parts[m]].part.vertices}
        fused_gr_err += [e[v - 1] for v in sorted(grv)]
        if whole and c.problem is None and not c.fused.held:
            completed += 1

    def stat(x, f):
        return float(f(x)) if x else float("nan")
    return {
        "ari": float(ari), "n_parts": len(parts), "n_lost": len(result.image_parts) - len(parts),
        "n_clusters": len(result.clusters), "n_objects": len(seen), "recovered": recovered, "completed": completed,
        "gr_vertex_mean": stat(gr_err, np.mean), "gr_vertex_max": stat(gr_err, np.max),
        "fused_vertex_mean": stat(fused_err, np.mean), "fused_vertex_max": stat(fused_err, np.max),
        "fused_gr_vertex_mean": stat(fused_gr_err, np.mean),
    }


def survey_summary(result: SurveyResult, metrics: dict | None = None) -> dict:
    """A plain (JSON-able) summary of one run: ``method``, ``metrics`` (:func:`survey_metrics`),
    ``lost`` (image parts GR lost, with why) and ``objects``: per cluster its type, members
    (``part@camera`` names), true object (when the cluster is pure), fusion status (``converged``,
    ``problem``, ``held``), σ0, redundancy and, per adjusted parameter of the object, value, σ (a
    priori), unit and true value."""
    scene = result.scene
    objects = []
    for ci, c in enumerate(result.clusters, 1):
        members = [result.image_parts[result.parts[m]] for m in c.members]
        names = [f"{scene.parts[ip.truth].name}@{scene.cameras[ip.camera].name}" for ip in members]
        objs = {ip.truth for ip in members}
        true_name = scene.parts[objs.pop()].name if len(objs) == 1 else None
        o = {"object": ci, "type": c.type, "members": names, "truth": true_name, "problem": c.problem}
        if c.fused is not None:
            f = c.fused
            rep = f.report
            o.update(converged=bool(f.solution.converged), held=list(f.held), images=f.n_images,
                     segments=f.n_segments, sigma0=float(rep.sigma0), dof=int(rep.dof))
            tv = None
            if true_name is not None:
                tp = next(p for p in scene.parts if p.name == true_name)
                tv = truth_value(scene, tp)
            params = []
            for i, n in enumerate(f.poly.tangent_names):
                if n.startswith("rot_"):
                    continue
                val = float(f.value[f.poly.additive[i]]) if f.poly.additive[i] is not None else None
                row = {"name": n, "value": val, "unit": "mm",
                       "sigma": None if n in f.held else float(f.solution.sigma(f.poly)[i]),
                       "truth": None if tv is None else float(tv[f.poly.additive[i]])}
                params.append(row)
            R = f.value[:9].reshape(3, 3)
            kappa = math.degrees(math.atan2(R[1, 0], R[0, 0]))
            k_i = f.poly.tangent_names.index("rot_z")
            k_row = {"name": "heading", "value": kappa, "unit": "deg",
                     "sigma": math.degrees(float(f.solution.sigma(f.poly)[k_i])), "truth": None}
            if tv is not None:
                Rt = tv[:9].reshape(3, 3)
                k_row["truth"] = math.degrees(math.atan2(Rt[1, 0], Rt[0, 0]))
            params.insert(2, k_row)
            o["parameters"] = params
        objects.append(o)
    lost = [{"part": f"{scene.parts[ip.truth].name}@{scene.cameras[ip.camera].name}", "problem": ip.problem}
            for ip in result.image_parts if ip.part is None]
    return {"method": result.method, "metrics": metrics if metrics is not None else survey_metrics(result),
            "lost": lost, "objects": objects}


def format_summary(summary: dict) -> str:
    """The text of :func:`survey_summary`: one block per object (members, σ0, each parameter's
    value ± σ and its error against the truth), the lost parts and the metrics."""
    lines = [f"survey: method {summary['method']}"]
    for o in summary["objects"]:
        head = f"object {o['object']}: {o['type']}"
        head += f" = {o['truth']}" if o["truth"] else " (mixes true objects)"
        head += f", {len(o['members'])} parts: {', '.join(o['members'])}"
        lines.append(head)
        if "parameters" not in o:
            lines.append(f"    not fused: {o['problem']}")
            continue
        st = "converged" if o["converged"] else "NOT converged"
        lines.append(f"    fused over {o['images']} images, {o['segments']} segments: {st}, σ0 {o['sigma0']:.3g}, "
                     f"dof {o['dof']}" + (f"; held at the start (not seen): {', '.join(o['held'])}" if o["held"] else ""))
        for p in o["parameters"]:
            sig = "held" if p["sigma"] is None else f"± {p['sigma']:.3g}"
            err = "" if p["truth"] is None else f"   error {p['value'] - p['truth']:+.3g}"
            lines.append(f"    {p['name']:<12} {p['value']:12.2f} {sig:>10} {p['unit']}{err}")
    if summary["lost"]:
        lines.append(f"lost image parts ({len(summary['lost'])}):")
        lines += [f"    {x['part']}: {x['problem']}" for x in summary["lost"]]
    m = summary["metrics"]
    lines.append("metrics: " + ", ".join(
        f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in m.items()))
    return "\n".join(lines) + "\n"
