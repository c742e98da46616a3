"""Seed 002 §4.2 C (Zhou, GEMS-based object reconstruction by line photogrammetry): the simulated
stereo experiments of Tables 4-11, against the paper's "calculable values".

Every object is seen by a stereo pair of 200 × 200 px cameras (50 µm pixels, f = 16 mm = 320 px);
the image observations are points on its visible edges, intersection curves and outlines, each
with its own latent curve parameter (no point correspondence between the images, seed 002
eqs. 19-26); the unknowns are the object's shape and pose parameters, the cameras are known.
Three runs per table:

- **noise-free**: the exact projections of the sampled curve points;
- **quantised**: the same points rounded to the nearest pixel centre (the seed back-projected its
  objects into 200 × 200 px rasters, so its coordinates carry a quantisation error of
  1/sqrt(12) ≈ 0.29 px per coordinate), adjusted with σ = 1/sqrt(12) px;
- **noisy**: the exact points plus N(0, 0.3²) px, adjusted with σ = 0.3 px.

The reported σ are the adjustment's a priori ones (σ0 is given separately). docs/experiments-zhou.md
is written by :func:`markdown_page` and says why each choice was made.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lp.camera import Camera, Intrinsics, Pose
from lp.errors import LpError
from lp.outputs import roundoff
from lp.observations import CurvePoints
from lp.problem import Problem, SolveOptions
from lp.rotations import Rz
from lp.sim.curves import camera_variables
from lp.variables import Values

#: image size (px) and pixel size (mm), seed 002 §4.2 C
WIDTH = HEIGHT = 200
PIXEL_MM = 0.050
#: focal length: 16 mm, i.e. 320 px with 50 µm pixels (the seed's Table 1 calibrates f ≈ 320 px for
#: its simulated 200 × 200 px camera)
FOCAL_MM = 16.0
F_PX = FOCAL_MM / PIXEL_MM
#: stereo geometry (the seed gives none): the two cameras look at the object's centre from
#: azimuths ±CONVERGENCE_DEG/2 about the table's azimuth, from the table's elevation, each rolled
#: by ROLL_DEG about its optical axis (so that no edge runs along a pixel row or column)
CONVERGENCE_DEG = 40.0
ROLL_DEG = 15.0
#: the distance is chosen so that the object spans FILL of the half-image in the fuller image
FILL = 0.9
#: mean spacing (px, along the projected curve) of the sampled image points
SPACING_PX = 2.0
#: a feature with fewer visible points in a view is left out of that view (a point or two where a
#: hidden edge meets a visible one, within the 0.5 px visibility tolerance)
MIN_POINTS = 3
#: σ of a uniformly quantised coordinate (px) and of the Gaussian run (px)
SIGMA_QUANTISED = 1.0 / np.sqrt(12.0)
SIGMA_NOISE = 0.3
#: the three runs
RUNS = ("exact", "quantised", "noisy")
TABLES = (4, 5, 6, 7, 8, 9, 10, 11)


# ---------------------------------------------------------------------------------------------
# cameras
# ---------------------------------------------------------------------------------------------


def stereo_pair(target, distance: float, azimuth_deg: float, elevation_deg: float,
                convergence_deg: float = CONVERGENCE_DEG, roll_deg: float = ROLL_DEG, f_px: float = F_PX) -> list:
    """Two 200 × 200 px cameras at ``distance`` from ``target``, at azimuths ``azimuth ∓ convergence/2``
    (degrees from world +x towards +y; "left" is the one on the left seen from behind the pair) and
    ``elevation`` above the horizontal, looking at the target (image up = world up), then rolled by
    ``roll_deg`` about their optical axes. Principal point at the image centre, no distortion."""
    target = np.asarray(target, float)
    e = np.radians(elevation_deg)
    cams = []
    for name, side in (("left", -0.5), ("right", 0.5)):
        a = np.radians(azimuth_deg + side * convergence_deg)
        C = target + distance * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        look = Pose.look_at(C, target)
        pose = Pose(Rz(np.radians(roll_deg)) @ look.R_cam_world, C)
        intr = Intrinsics(fx=f_px, fy=f_px, cx=(WIDTH - 1) / 2, cy=(HEIGHT - 1) / 2, width=WIDTH, height=HEIGHT)
        cams.append(Camera(intr, pose, name=name))
    return cams


def image_extent(cams, points) -> float:
    """Largest |u − cx|, |v − cy| (px) of the points over the cameras (inf if one is behind a camera)."""
    worst = 0.0
    for cam in cams:
        if np.any(cam.pose.to_cam(points)[:, 2] <= 0):
            return np.inf
        q = cam.project(points)
        c = np.array([cam.intrinsics.cx, cam.intrinsics.cy])
        worst = max(worst, float(np.abs(q - c).max()))
    return worst


def framing_distance(points, target, azimuth_deg, elevation_deg, fill: float = FILL) -> float:
    """The camera distance (mm, rounded to 10) at which the object's points span ``fill`` of the
    half-image (WIDTH/2 px) in the fuller of the two images."""
    points = np.asarray(points, float)
    size = float(np.linalg.norm(points - target, axis=1).max())
    d = 4.0 * size
    goal = fill * 0.5 * WIDTH
    for _ in range(30):
        e = image_extent(stereo_pair(target, d, azimuth_deg, elevation_deg), points)
        d_new = d * e / goal if np.isfinite(e) else 2 * d
        if abs(d_new - d) < 1e-3:
            break
        d = d_new
    return float(np.ceil(d / 10.0) * 10.0)


def shape_points(shape, tolerance: float = 1.0) -> np.ndarray:
    """Vertices of a triangulation of a cadquery shape (for framing)."""
    verts, _ = shape.tessellate(tolerance, 0.1)
    return np.array([v.toTuple() for v in verts], float)


# ---------------------------------------------------------------------------------------------
# scenes
# ---------------------------------------------------------------------------------------------


@dataclass
class Feature:
    """A curve sampled in the images: ``t_range`` (None: the curve's own, view-dependent for outlines)."""

    curve: object
    t_range: tuple | None = None
    label: str = ""

    def range_for(self, values, C):
        if self.t_range is not None:
            return self.t_range
        vals = [values[v] for v in self.curve.vars]
        return self.curve.t_range(vals, C) if self.curve.view_dependent else self.curve.t_range(vals)


@dataclass
class ParamRow:
    """One parameter of a table: which variable and presented quantity, its labels, the paper's value."""

    var: object
    name: str  # presented name (Solution.presented)
    object: str  # the table's object / primitive column
    parameter: str  # the table's parameter label
    paper: float | None = None
    note: str = ""


@dataclass
class Scene:
    """One table's simulation: object, cameras, features, what is fixed and the rows to report."""

    table: int
    object: str
    title: str
    truth: Values
    size: float
    cameras: list
    distance: float
    target: np.ndarray
    azimuth: float
    elevation: float
    features: list = field(default_factory=list)
    shape: object = None
    fixed: list = field(default_factory=list)  # (var, tangent component names) held in the Problem
    fixed_why: dict = field(default_factory=dict)  # (var, presented name) -> reason
    unobserved_why: dict = field(default_factory=dict)  # var -> reason (not in the problem at all)
    rows: list = field(default_factory=list)
    samples: list = field(default_factory=list)  # per camera: [(curve, t, q_exact)]
    description: str = ""
    part: object = None  # Table 11: the CSG tree
    report: object = None  # Table 11: lp.primitives.cad.identify_edges' EdgeReport


def _occluder(shape):
    from lp.primitives.cad import RayCaster

    return RayCaster(shape) if shape is not None else None


def sample_feature(camera: Camera, feature: Feature, values: Values, spacing: float, rng, occluder,
                   tol_px: float = 0.5, dense: int = 4001):
    """Visible image points of a feature: positions stratified-random along the projected curve
    (about ``spacing`` px apart, :func:`lp.primitives.visibility.sample_curve` with placement
    ``"stratified"`` on ``dense`` points), kept when in front of the camera, inside the image and not
    hidden (an exact ray cast against the part, faces within ``tol_px`` of the point excepted; no
    hidden-line removal). Returns (t, q) of the kept points (exact projections)."""
    from lp.primitives.visibility import sample_curve

    curve = feature.curve
    vals = [values[v] for v in curve.vars]
    C = camera.pose.C_world
    r = sample_curve(lambda t: curve.points(vals, t, C), feature.range_for(values, C), camera, spacing,
                     "stratified", dense=dense, rays=occluder, tol_px=tol_px, rng=rng)
    vis = r.visible
    return r.t[vis], r.q[vis]


def simulate(scene: Scene, seed: int, spacing: float = SPACING_PX) -> None:
    """Fill ``scene.samples``: the visible points of every feature in every camera (deterministic)."""
    occ = _occluder(scene.shape)
    scene.samples = []
    for k, cam in enumerate(scene.cameras):
        rng = np.random.default_rng([seed, scene.table, k, 1])
        per = []
        for f in scene.features:
            t, q = sample_feature(cam, f, scene.truth, spacing, rng, occ)
            if len(t) >= MIN_POINTS:
                per.append((f.curve, t, q))
        scene.samples.append(per)


def _finish(table, obj, title, truth, size, shape, features, azimuth, elevation, points=None) -> Scene:
    """A scene framed for its stereo pair: target = the centre of the part's bounding box."""
    if points is None:
        points = shape_points(shape)
    bb = shape.BoundingBox()
    target = np.array([bb.center.x, bb.center.y, bb.center.z])
    d = framing_distance(points, target, azimuth, elevation)
    cams = stereo_pair(target, d, azimuth, elevation)
    return Scene(table, obj, title, truth, size, cams, d, target, azimuth, elevation, features, shape)


def presented_names(var, value) -> tuple:
    """The presented names of a variable at a value (its chart)."""
    return var.present_names_for(var.chart(value))[0]


def _rows(sc: Scene, var, obj: str, paper: dict, labels: dict | None = None, notes: dict | None = None) -> list:
    """Rows for every presented quantity of ``var``: the paper's first (in ``paper``'s order), then
    the others (pose) with no paper value."""
    labels, notes = labels or {}, notes or {}
    names = presented_names(var, sc.truth[var])
    order = [n for n in paper if n in names] + [n for n in names if n not in paper]
    return [ParamRow(var, n, obj, labels.get(n, n), paper.get(n), notes.get(n, "")) for n in order]


# -- Table 4: cube ----------------------------------------------------------------------------


def scene_cube() -> Scene:
    import lp.primitives as P
    from lp.primitives import cad, csg

    box = P.BoxVar("cube")
    truth = Values({box: P.BoxVar.value_from(np.eye(3), [0, 0, 0], 1000, 1000, 1000)})
    shape = cad.build_solid(csg.Box("cube", 1000, 1000, 1000))
    feats = [Feature(c, None, c.name) for c in box.edges()]
    sc = _finish(4, "cube", "Table 4 — cube (straight edges)", truth, 1000, shape, feats, 240.0, 25.0)
    sc.rows = _rows(sc, box, "cube", {"length": 999.983, "width": 1000.066, "height": 1000.101})
    sc.description = ("cube 1000 × 1000 × 1000 mm (`BoxVar`, 9 unknowns: pose and length, width, height); "
                      "features: the visible edges, each the line where two face planes meet")
    return sc


# -- Table 5: sphere --------------------------------------------------------------------------


def scene_sphere() -> Scene:
    import lp.primitives as P
    from lp.primitives import cad, csg

    sph = P.SphereVar("sphere")
    truth = Values({sph: P.SphereVar.value_from([0, 0, 0], 800)})
    shape = cad.build_solid(csg.Sphere("sphere", 800))
    feats = [Feature(c, None, c.name) for c in sph.outlines()]
    sc = _finish(5, "sphere", "Table 5 — sphere (outline)", truth, 800, shape, feats, 240.0, 25.0)
    sc.rows = _rows(sc, sph, "sphere", {"radius": 799.9906})
    sc.description = ("sphere R 800 mm (`SphereVar`, 4 unknowns: centre and radius); features: its outline "
                      "(apparent contour)")
    return sc


# -- Table 6: cylinder ------------------------------------------------------------------------


def scene_cylinder() -> Scene:
    import lp.primitives as P
    from lp.primitives import cad, csg

    cyl = P.CylinderVar("cylinder")
    truth = Values({cyl: P.CylinderVar.value_from([0, 0, 0], [0, 0, 1], 600, 800)})
    shape = cad.build_solid(csg.Cylinder("cylinder", 600, 800))
    feats = [Feature(c, None, c.name) for c in cyl.edges() + cyl.outlines()]
    sc = _finish(6, "cylinder", "Table 6 — cylinder (rims and outlines)", truth, 800, shape, feats, 240.0, 25.0)
    sc.rows = _rows(sc, cyl, "cylinder", {"radius": 599.9391, "height": 800.3074})
    sc.description = ("cylinder R 600, H 800 mm (`CylinderVar`, 7 unknowns: base centre, axis, radius, height); "
                      "features: the visible parts of its two rims and its two outlines")
    return sc


# -- Table 7: "spheroid" (tri-axial ellipsoid) -------------------------------------------------


def scene_ellipsoid() -> Scene:
    import lp.primitives as P
    from lp.primitives import cad, csg

    ell = P.EllipsoidVar("spheroid")
    truth = Values({ell: P.EllipsoidVar.value_from(np.eye(3), [0, 0, 0], 1200, 400, 1000)})
    shape = cad.build_solid(csg.Spheroid("spheroid", 1200, 400, 1000))
    feats = [Feature(c, None, c.name) for c in ell.outlines()]
    sc = _finish(7, "spheroid", "Table 7 — spheroid A 1200, B 400, C 1000 (outline)", truth, 1200, shape, feats,
                 240.0, 25.0)
    sc.rows = _rows(sc, ell, "spheroid", {"A": 1200.001, "B": 400.002, "C": 999.9353},
                    labels={"A": "semi-major axis A", "B": "semi-medium axis B", "C": "semi-minor axis C"})
    sc.fixed = [(ell, ("Y0",))]
    sc.fixed_why = {(ell, "Y0"): (
        "two outlines of a tri-axial ellipsoid give 2 × 5 − 2 = 8 conditions for its 9 parameters (the two "
        "image conics must share their epipolar tangents); the one free direction the rank check finds "
        "changes B (weight 1), Y0 (0.26), C (0.18), X0 (0.15), Z0 (0.15) and A (0.12) together: the semi-axis "
        "along the mean line of sight trades off with the depth of the centre. Y0, its largest pose "
        "component, is held at its design value")}
    sc.description = ("ellipsoid with semi-axes A 1200 (x), B 400 (y), C 1000 mm (z) (the seed's \"spheroid\"; "
                      "`EllipsoidVar`, 9 unknowns, Y0 held); features: its outline")
    return sc


# -- Table 8: plane ∩ cylinder ----------------------------------------------------------------


def _plane_cut_cylinder(R, A, B, D, z0=0.0):
    """cadquery solid: the cylinder x² + y² ≤ R², z ≥ z0, below the plane z = A x + B y + D."""
    import cadquery as cq
    from OCP.BRepBuilderAPI import BRepBuilderAPI_Transform

    from lp.primitives import cad
    from lp.variables import frame_from_axis

    zmax = D + R * np.hypot(A, B) + R
    cyl = cq.Solid.makeCylinder(R, zmax - z0, cq.Vector(0, 0, z0), cq.Vector(0, 0, 1))
    n = np.array([-A, -B, 1.0])
    n /= np.linalg.norm(n)
    L = 10.0 * R
    box = cq.Solid.makeBox(L, L, L, cq.Vector(-L / 2, -L / 2, 0.0))
    Rm = frame_from_axis(n)
    moved = cq.Shape.cast(BRepBuilderAPI_Transform(box.wrapped, cad.make_trsf(Rm, [0.0, 0.0, D]), True).Shape())
    return cyl.cut(moved).clean()


def scene_plane_cylinder() -> Scene:
    import lp.primitives as P

    pc = P.PlaneCylinderVar("plane-cylinder")
    truth = Values({pc: P.PlaneCylinderVar.value_from([0, 0, 0], [0, 0, 1], 800, -0.5, -0.5, 1000)})
    shape = _plane_cut_cylinder(800, -0.5, -0.5, 1000)
    feats = [Feature(pc.curve(), None, "plane ∩ cylinder (eq. 31)")]
    # the cut face's normal points towards azimuth 45°, 55° up: look at it from there
    sc = _finish(8, "plane ∩ cylinder", "Table 8 — intersection of a plane and a cylinder (eq. 31)", truth, 1000,
                 shape, feats, 60.0, 40.0)
    sc.rows = _rows(sc, pc, "plane ∩ cylinder", {"R": 800.01, "A'": -0.501, "B'": -0.5096, "D'": 1000.1},
                    labels={"R": "radius R"})
    sc.description = ("a cylinder R 800 cut by the plane z = A'x + B'y + D', A' = B' = −0.5, D' = 1000 mm "
                      "(`PlaneCylinderVar`, 8 unknowns: the cylinder's axis (2 shifts, 2 tilts), R, A', B', D'); "
                      "features: the intersection curve only (the cut face's rim), as in the seed's eq. 31")
    return sc


# -- Table 9: sphere ∩ sphere -----------------------------------------------------------------

#: Table 9 as reconstructed from its garbled OCR ("C. V. 400.0 400.0991 100.0732"): the first sphere's
#: radius (design 400.0, calculated 400.0991) and a second value 100.0732 whose design value is lost,
#: read here as the second sphere's radius 100.0 (docs/experiments-zhou.md)
T9_R1, T9_R2, T9_DIST = 400.0, 100.0, 400.0


def scene_sphere_sphere() -> Scene:
    import lp.primitives as P
    from lp.primitives import cad, csg

    s1, s2 = P.SphereVar("sphere 1"), P.SphereVar("sphere 2")
    truth = Values({s1: P.SphereVar.value_from([0, 0, 0], T9_R1), s2: P.SphereVar.value_from([0, 0, T9_DIST], T9_R2)})
    shape = cad.build_solid(csg.Sphere("sphere 1", T9_R1) | csg.Sphere("sphere 2", T9_R2).translate((0, 0, T9_DIST)))
    curves = [P.SphereSphereCircle(s1.surface("sphere"), s2.surface("sphere"), name="sphere 1 ∩ sphere 2")]
    curves += s1.outlines() + s2.outlines()
    feats = [Feature(c, None, c.name) for c in curves]
    sc = _finish(9, "sphere ∩ sphere", "Table 9 — intersection of two spheres (reconstructed)", truth, 500, shape,
                 feats, 240.0, 25.0)
    note = "design value reconstructed: the OCR lost it (only the calculated value 100.0732 survives)"
    sc.rows = (_rows(sc, s1, "sphere 1", {"radius": 400.0991})
               + _rows(sc, s2, "sphere 2", {"radius": 100.0732}, notes={"radius": note}))
    sc.description = (f"sphere 1 R {T9_R1:g} at the origin united with sphere 2 R {T9_R2:g} centred {T9_DIST:g} mm "
                      "above it (`SphereVar` × 2, 8 unknowns); features: the intersection circle and both outlines, "
                      "where visible")
    return sc


# -- Table 10: cylinder ∩ cylinder ------------------------------------------------------------

#: lengths of the two cylinders of Table 10 (not in the seed): the big one (axis z) from −T10_HB/2 to
#: T10_HB/2, the small one (axis y) from −T10_LS/2 to T10_LS/2, passing right through the big one
T10_HB, T10_LS = 1000.0, 1400.0


def scene_cylinder_cylinder() -> Scene:
    import lp.primitives as P
    from lp.primitives import cad, csg

    cc = P.CylinderCylinderVar("tee")
    truth = Values({cc: P.CylinderCylinderVar.value_from(np.eye(3), [0, 0, 0], 600, 450, 0.0)})
    big = csg.Cylinder("big", 600, T10_HB).translate((0, 0, -T10_HB / 2))
    small = csg.Cylinder("small", 450, T10_LS).rotate((1, 0, 0), -90).translate((0, -T10_LS / 2, 0))
    shape = cad.build_solid(big | small)
    from lp.primitives.outlines import CylinderOutline

    bs, ss = cc.surfaces()
    feats = [Feature(c, None, c.name) for c in cc.curves()]
    feats += [Feature(CylinderOutline(bs, k, name=f"big cylinder outline{'+' if k > 0 else '-'}"),
                      (-T10_HB / 2, T10_HB / 2)) for k in (1, -1)]
    feats += [Feature(CylinderOutline(ss, k, name=f"small cylinder outline{'+' if k > 0 else '-'}"),
                      (-T10_LS / 2, T10_LS / 2)) for k in (1, -1)]
    sc = _finish(10, "cylinder ∩ cylinder", "Table 10 — intersection of two cylinders", truth, 1000, shape, feats,
                 240.0, 25.0)
    sc.rows = _rows(sc, cc, "cylinder ∩ cylinder",
                    {"big radius": 600.0076, "small radius": 450.0398, "height offset": -0.06732},
                    labels={"big radius": "big cylinder radius", "small radius": "small cylinder radius",
                            "height offset": "height (offset of the axes)"})
    sc.description = (f"big cylinder R 600 (axis z, {T10_HB:g} long) crossed by a small one R 450 (axis y, "
                      f"{T10_LS:g} long), axes meeting (height offset 0) (`CylinderCylinderVar`, 9 unknowns: pose, "
                      "both radii, offset); features: the visible parts of the intersection loops (Fig. 21's "
                      "X = R cos u, Y = R sin u, Z = t and X = R' cos u, Y = t', Z = R' sin u) and of the two "
                      "cylinders' outlines")
    return sc


# ---------------------------------------------------------------------------------------------
# adjustment
# ---------------------------------------------------------------------------------------------


def _perturb(var, value, rng, size, keep=()):
    """The common rough start: a random tangent step of 1 % of the object size for lengths, about 1°
    for angles, 0.01 for ratios; none for the components in ``keep`` (held fixed)."""
    d = np.zeros(var.tangent_dim)
    for i, unit in enumerate(var.tangent_units):
        if var.tangent_names[i] in keep:
            continue
        s = 0.01 * size if unit == "mm" else (0.02 if unit == "rad" else 0.01)
        d[i] = s * rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.0)
    return var.retract(value, d)


def start_values(scene: Scene, seed: int) -> Values:
    rng = np.random.default_rng([seed, scene.table, 0])
    held = {}
    for var, comps in scene.fixed:
        held.setdefault(var, set()).update(comps)
    out = Values()
    for var in scene.truth:
        out[var] = _perturb(var, scene.truth[var], rng, scene.size, held.get(var, ()))
    return out


def observations(scene: Scene, views, run: str, seed: int) -> list:
    """CurvePoints of every visible feature in every view for a run ("exact", "quantised", "noisy")."""
    obs = []
    rng = np.random.default_rng([seed, scene.table, 2])
    for view, per in zip(views, scene.samples):
        for curve, t, q in per:
            if run == "exact":
                data, sigma = q, 1.0
            elif run == "quantised":
                data, sigma = np.round(q), SIGMA_QUANTISED
            elif run == "noisy":
                data, sigma = q + rng.normal(0.0, SIGMA_NOISE, q.shape), SIGMA_NOISE
            else:
                raise ValueError(f"unknown run {run!r}")
            obs.append(CurvePoints(view, curve, data, sigma, label=f"{curve.name} in {view.name}"))
    return obs


def build_problem(scene: Scene, run: str, seed: int):
    """(Problem, start values) of a run: the cameras and ``scene.fixed`` held."""
    views, cam_vals = camera_variables(scene.cameras)
    obs = observations(scene, views, run, seed)
    fixed = [v.intrinsics for v in views] + [v.pose for v in views]
    used = {v for o in obs for v in o.curve.vars}
    fixed += [(var, comps) for var, comps in scene.fixed if var in used]
    start = cam_vals.copy()
    start.update(start_values(scene, seed))
    return Problem(obs, fixed=fixed), start


def nearest_latents(scene: Scene, analyzed, values: Values, n_grid: int = 4001) -> dict:
    """Starting curve parameters: for every image point the t of the nearest point of its curve as
    projected with the starting values (a dense grid over the feature's t-range). The curves' closed
    forms (``init_t``: ray ∩ surface) can pick the wrong one of two intersections of the ray with a
    cylinder, which sent the tee of Table 10 into a local minimum; the nearest projected point is
    what an operator assigning edge pixels to the model's projected edges would do."""
    cams = analyzed.cameras(values)
    ranges = {}
    for f in scene.features:
        ranges.setdefault(id(f.curve), f)
    lat = {}
    for part, _, _ in analyzed.parts:
        if not isinstance(part, CurvePoints):
            continue
        cam = cams[part.view]
        curve = part.curve
        vals = [values[v] for v in curve.vars]
        C = cam.pose.C_world
        t0, t1 = ranges[id(curve)].range_for(values, C)
        t = np.linspace(t0, t1, n_grid)
        with np.errstate(invalid="ignore"):
            P = curve.points(vals, t, C)
        ok = np.isfinite(P).all(axis=1)
        ok[ok] = cam.pose.to_cam(P[ok])[:, 2] > 0
        t, q = t[ok], cam.project(P[ok])
        d2 = ((part.q[:, None, :] - q[None, :, :]) ** 2).sum(axis=2)
        lat[part] = t[np.argmin(d2, axis=1)].reshape(-1, 1)
    return lat


@dataclass
class RunResult:
    run: str
    converged: bool
    message: str
    iterations: int
    sigma0: float
    n_points: int
    values: dict  # (var, presented name) -> value
    sigmas: dict  # (var, presented name) -> σ (None: fixed)


def adjust(scene: Scene, run: str, seed: int) -> RunResult:
    """Adjust one run and present every row's quantity (value and a priori σ; σ None when fixed)."""
    problem, start = build_problem(scene, run, seed)
    an = problem.analyze()
    opts = SolveOptions(method="lm", xtol=1e-10, max_iterations=100) if run == "exact" else \
        SolveOptions(method="lm", max_iterations=100)
    sol = an.solve(start, opts, latents=nearest_latents(scene, an, start))
    values, sigmas = {}, {}
    for var in scene.truth:
        if var not in an.offset:
            continue
        names, units, p, cov, J = sol.presented(var)
        free = an.free_col[an.full_index(var)] >= 0
        for k, n in enumerate(names):
            values[(var, n)] = float(p[k])
            is_fixed = not np.any((np.abs(J[k]) > 1e-15) & free)
            sigmas[(var, n)] = None if is_fixed else float(np.sqrt(max(cov[k, k], 0.0)))
    n_pts = sum(o.n for o in problem.observations)
    return RunResult(run, sol.converged, sol.message, sol.iterations, sol.sigma0, n_pts, values, sigmas)


def design_value(var, value, name) -> float:
    from lp.kernels import present_function

    names = presented_names(var, value)
    p = np.asarray(present_function(var, var.chart(value))(np.asarray(value, float))[0]).reshape(-1)
    return float(p[list(names).index(name)])


# -- Table 11: the complex object ---------------------------------------------------------------


def table11_part():
    """The Table 11 object in the layout of docs/primitives.md ("Table 11 layout"): dimensions and the
    two cylinders' translations from the table, all rotations 0."""
    from lp.primitives.csg import Box, Cylinder, Frustum

    cube = Box("cube", 600, 400, 200).translate((150, 150, 0))
    cylinder1 = Cylinder("cylinder1", 200, 200).translate((0, 0, 0))
    frustum = Frustum("frustum", 200, 100, 300).translate((0, 0, 200))
    hole = Cylinder("hole", 100, 300).translate((0, 0, -50))
    cylinder2 = Cylinder("cylinder2", 100, 200).translate((200, 200, -200))
    return (cube | cylinder1 | frustum | cylinder2) - hole


#: Table 11 elevation of the stereo pair (degrees): the pair looks up at the part from 30° below
#: the horizontal (as through a glass table), because the boss and the bore are on its underside;
#: from above the boss hides under the cube's overhang and the bore is invisible, and from a low
#: viewpoint above (15°) the frustum's top face is nearly edge-on (docs/experiments-zhou.md)
T11_ELEVATION = -30.0


def scene_complex() -> Scene:
    from lp.primitives import cad

    part = table11_part()
    shape = cad.build_solid(part)
    report = cad.identify_edges(part, shape=shape)
    variables, truth = {}, Values()
    for f in report.features:
        for v, x in zip(f.curve.vars, f.curve_values):
            if v.name not in variables:
                variables[v.name] = v
                truth[v] = np.asarray(x, float)
    report.features = [_as_own_rim(f, truth) for f in report.features]
    feats = [Feature(f.curve, tuple(f.t_range), f.label) for f in report.features]
    sc = _finish(11, "complex object", "Table 11 — a complex object (CSG of 5 primitives)", truth, 600, shape, feats,
                 240.0, T11_ELEVATION)
    sc.part, sc.report = part, report
    cube, fr, hole, c1, c2 = (variables[n] for n in ("cube", "frustum", "hole", "cylinder1", "cylinder2"))
    sc.rows = (_rows(sc, cube, "cube", {"length": 600.019, "width": 399.815, "height": 199.992})
               + _rows(sc, fr, "frustum of cone", {"up radius": 100.101, "down radius": 200.203, "height": 299.901})
               + _rows(sc, hole, "hole cylinder", {"radius": 99.989, "height": 299.331})
               + _rows(sc, c1, "first cylinder", {"radius": 199.694, "height": 199.896, "X0": 0.01, "Y0": 0.14,
                                                   "Z0": 0.26},
                       notes={"height": "the OCR reads \"I 99.896\": a lost leading 1 (column rule)"})
               + _rows(sc, c2, "second cylinder", {"radius": 99.889, "height": 200.218, "X0": 200.031, "Z0": -200.307},
                       notes={"Y0": "the paper's value is lost in the OCR"}))
    sc.fixed = [(fr, ("Z0",)), (hole, ("Z0", "height", "tilt_x", "tilt_y"))]
    sc.fixed_why = {
        (fr, "Z0"): ("the frustum stands on the first cylinder: the rim where they meet is described once, as the "
                     "cylinder's top rim (so that the cylinder's height is observed), and no other edge lies on the "
                     "frustum's base plane (inside the cube's footprint it is the cube's top face), so the frustum "
                     "could slide along its own cone (Z0 against height and down radius); Z0 is held (the paper "
                     "gives no calculated value for it either)"),
        (hole, "Z0"): ("the hole's base plane (z = −50) lies below the part: it is no face of the solid, so no edge "
                       "depends on it"),
        (hole, "height"): ("the bore ends inside the frustum (z = 250): that end is seen from no camera (one would "
                           "have to look up the bore within 38° of its axis), so nothing depends on the height"),
        (hole, "ax"): ("only the rim where the bore opens (on the part's bottom face) is seen: a circle in a known "
                       "plane gives the hole's radius and where its axis meets the plane, but a tilt of the axis "
                       "changes that circle only to second order, and to first order it trades off with X0, Y0 "
                       "over the 50 mm between the base and the bottom face; the axis is held"),
        (hole, "ay"): "as ax",  # grouped with ax on the page
    }
    sc.unobserved_why = {}
    sc.description = ("`(cube | cylinder1 | frustum | cylinder2) − hole` (docs/primitives.md, \"Table 11 layout\"): "
                      "cube 600 × 400 × 200 at (150, 150, 0), first cylinder r 200 h 200 at the origin, frustum "
                      "(down r 200, up r 100, h 300) on top at (0, 0, 200), a blind hole r 100 h 300 from below at "
                      "(0, 0, −50), second cylinder r 100 h 200 under the cube at (200, 200, −200); one solid "
                      "variable per primitive (`BoxVar`, `FrustumVar`, `CylinderVar` × 3); features: every B-rep edge "
                      "identified as its parametric curve (`lp.primitives.cad.identify_edges`) and the outlines, sampled "
                      "where OpenCascade's hidden-line removal and a ray cast both find them visible "
                      "(`lp.primitives.visibility.visible_samples`)")
    return sc


def _as_own_rim(f, truth: Values):
    """Describe an edge that lies on a cylinder's side *and* on that cylinder's own top or bottom
    plane as the cylinder's rim (``PlaneCylinderCurve`` of its own plane and side).

    Two edges of the Table 11 object lie on coincident planes of two primitives: the frustum's base
    rim outside the cube is also the first cylinder's top rim (the frustum stands on it), and the
    second cylinder's top rim is also the cube's bottom plane ∩ that cylinder. The identification
    names one pair; describing both as the cylinders' own rims puts the cylinders' heights into the
    adjustment. The frustum's base plane and the cube's bottom plane lose nothing they need (the
    frustum's Z0 is then held, see the fixed parameters; the cube's bottom has its own edges).
    The curve parameter is the angle about the cylinder's axis from its frame's u in both
    descriptions when the frames agree, so the t-range carries over (checked on the points)."""
    from dataclasses import replace

    from lp.primitives.curves import PlaneCylinderCurve
    from lp.primitives.solids import CylinderVar

    for side in f.on:
        if side.kind != "cylinder" or not isinstance(side.owner, CylinderVar):
            continue
        own = [s for s in f.on if s.owner is side.owner and s.name in ("top", "bottom")]
        if not own or (isinstance(f.curve, PlaneCylinderCurve) and f.curve.surfaces == (own[0], side)):
            continue
        curve = PlaneCylinderCurve(own[0], side, name=f"{own[0].name} of cylinder '{side.owner.name}' ∩ side of "
                                                      f"cylinder '{side.owner.name}'")
        value = np.asarray(truth[side.owner], float)
        t = np.linspace(f.t_range[0], f.t_range[1], 9)
        if np.abs(f.curve.points_np(f.curve_values, t) - curve.points_np([value], t)).max() > 1e-9:
            raise LpError(f"edge {f.edge_index}: the rim of {side.owner.label} does not reproduce it")
        return replace(f, curve=curve, surfaces=(own[0], side), curve_values=[value],
                       label=f"edge {f.edge_index} ({f.edge_type}): {curve.name}")
    return f


def _pick(t, q, spacing, fine, rng):
    """From samples ``fine`` px apart along a curve (in order), one random sample in every run of
    round(spacing/fine) consecutive ones (runs broken where consecutive samples are far apart)."""
    if not len(t):
        return t, q
    k = max(1, int(round(spacing / fine)))
    gaps = np.linalg.norm(np.diff(q, axis=0), axis=1) > 3 * fine
    runs = np.split(np.arange(len(t)), np.flatnonzero(gaps) + 1)
    idx = []
    for r in runs:
        for c in range(0, len(r) - k + 1, k):
            idx.append(r[c + int(rng.integers(k))])
    idx = np.array(idx, int)
    return t[idx], q[idx]


def simulate_complex(scene: Scene, seed: int, spacing: float = SPACING_PX, fine: float = 0.5) -> None:
    """The Table 11 samples: ``lp.primitives.visibility.visible_samples`` every ``fine`` px (HLR + ray cast), then
    one random sample per ``spacing`` px (see :func:`_pick`)."""
    from lp.primitives import visibility

    scene.samples = []
    for k, cam in enumerate(scene.cameras):
        rng = np.random.default_rng([seed, scene.table, k, 1])
        vis = visibility.visible_samples(scene.shape, scene.report.features, cam, spacing_px=fine)
        per = []
        for fs in vis.edges:
            t, q = _pick(fs.t, fs.q, spacing, fine, rng)
            if len(t) >= MIN_POINTS:
                per.append((fs.feature.curve, t, q))
        by_curve = {}
        for o in vis.outlines:
            if o.curve is None:
                continue
            t, q = _pick(np.asarray(o.t, float), o.q, spacing, fine, rng)
            if len(t):
                by_curve.setdefault(id(o.curve), [o.curve, [], []])
                by_curve[id(o.curve)][1].append(t)
                by_curve[id(o.curve)][2].append(q)
        for curve, ts, qs in by_curve.values():
            if sum(len(t) for t in ts) < MIN_POINTS:
                continue
            per.append((curve, np.concatenate(ts), np.concatenate(qs)))
            if not any(f.curve is curve for f in scene.features):
                scene.features.append(Feature(curve, None, curve.name))
        scene.samples.append(per)


def simulate_scene(scene: Scene, seed: int) -> None:
    """The image points of a scene (Table 11 through the CAD bridge, the others by ray casting)."""
    if scene.table == 11:
        simulate_complex(scene, seed)
    else:
        simulate(scene, seed)


#: the scene of each table
SCENES = {4: scene_cube, 5: scene_sphere, 6: scene_cylinder, 7: scene_ellipsoid, 8: scene_plane_cylinder,
          9: scene_sphere_sphere, 10: scene_cylinder_cylinder, 11: scene_complex}


# ---------------------------------------------------------------------------------------------
# the experiment
# ---------------------------------------------------------------------------------------------


@dataclass
class Row:
    """One line of a table: a parameter with the design value, the paper's and ours from the three runs."""

    table: int
    object: str
    parameter: str
    unit: str
    design: float
    paper: float | None
    ours: float
    quantised: float
    sigma_quantised: float | None
    noisy: float
    sigma_noisy: float | None
    fixed: bool = False
    fixed_reason: str = ""
    note: str = ""

    @property
    def compared(self) -> bool:
        """The paper has a value and ours is estimated (not held)."""
        return self.paper is not None and not self.fixed

    def meets_target(self) -> bool | None:
        """|ours − design| ≤ |paper − design| (None where the paper has no value)."""
        if self.paper is None:
            return None
        return abs(self.ours - self.design) <= abs(self.paper - self.design)

    def z(self, run: str) -> float | None:
        v, s = (self.quantised, self.sigma_quantised) if run == "quantised" else (self.noisy, self.sigma_noisy)
        return None if not s else (v - self.design) / s

    def to_dict(self) -> dict:
        return {"table": self.table, "object": self.object, "parameter": self.parameter, "design": self.design,
                "paper": self.paper, "ours": self.ours, "unit": self.unit, "fixed": self.fixed,
                "fixed_reason": self.fixed_reason or None, "meets_target": self.meets_target(),
                "ours_quantised": self.quantised, "sigma_quantised": self.sigma_quantised,
                "ours_noisy": self.noisy, "sigma_noisy": self.sigma_noisy, "note": self.note or None}


@dataclass
class TableResult:
    table: int
    scene: Scene
    runs: dict  # run -> RunResult
    rows: list


def _reason(scene: Scene, var, name) -> str:
    if var in scene.unobserved_why:
        return scene.unobserved_why[var]
    why = scene.fixed_why.get((var, name), "")
    return why if why != "as ax" else scene.fixed_why.get((var, "ax"), "")


def make_rows(scene: Scene, runs: dict) -> list:
    rows = []
    for pr in scene.rows:
        value = scene.truth[pr.var]
        names, units = pr.var.present_names_for(pr.var.chart(value))
        unit = units[list(names).index(pr.name)]
        design = design_value(pr.var, value, pr.name)
        key = (pr.var, pr.name)
        got = {r: runs[r].values.get(key, design) for r in RUNS}
        sig = {r: runs[r].sigmas.get(key) for r in RUNS}
        fixed = sig["exact"] is None
        rows.append(Row(scene.table, pr.object, pr.parameter, unit, design, pr.paper, got["exact"], got["quantised"],
                        sig["quantised"], got["noisy"], sig["noisy"], fixed, _reason(scene, pr.var, pr.name) if fixed
                        else "", pr.note))
    return rows


def run_table(table: int, seed: int = 2024) -> TableResult:
    """Simulate one table's stereo pair and adjust its three runs."""
    scene = SCENES[table]()
    simulate_scene(scene, seed)
    runs = {}
    for run in RUNS:
        res = adjust(scene, run, seed)
        if not res.converged:
            raise LpError(f"Table {table}, {run} run: the adjustment did not converge ({res.message})")
        runs[run] = res
    return TableResult(table, scene, runs, make_rows(scene, runs))


def run_experiment(tables=TABLES, seed: int = 2024, progress: bool = True, *, workers: int | None = 1,
                   scheduler: str | None = None, job_timeout: float | None = None) -> list:
    """Every table (in order); returns the :class:`TableResult` list. Each table is one job of
    :func:`lp.jobs.run_jobs` (``workers``, ``scheduler``, ``job_timeout`` as there; default in this
    process); a table's numbers depend only on it and ``seed``, not on the worker. With ``progress``
    a bar counts the tables on stderr, if stderr is a terminal (:func:`lp.progress.progress`).
    Raises :class:`lp.errors.LpError` naming the table when a table's job failed or timed out."""
    from lp.jobs import run_jobs

    tables = list(tables)
    results = run_jobs(table_job, [(t, seed) for t in tables], workers=workers, scheduler=scheduler,
                       job_timeout=job_timeout, progress=progress, desc="reproduce zhou")
    for t, r in zip(tables, results):
        if not r.ok:
            raise LpError(f"reproduce zhou: Table {t}: {r.status}: {r.error}")
    return [r.value for r in results]


def table_job(index: int, job: tuple):
    """The job of one table for :func:`lp.jobs.run_jobs`: ``job = (table, seed)`` -> :func:`run_table`."""
    return run_table(*job)


def all_rows(results) -> list:
    return [r for tr in results for r in tr.rows]


#: noise-free errors below this are round-off: tests/test_zhou.py holds every estimated parameter to
#: 1e-9 × max(|design|, 1), so an absolute 1e-9 is within that bound for every row
ROUNDOFF = 1e-9


def write_json(results, path, seed: int | None = None) -> None:
    """Write one JSON object to ``path``: ``experiment`` ("zhou"), ``seed``, ``rows`` (one
    :meth:`Row.to_dict` per parameter of every table) and ``environment``
    (:func:`lp.environment.environment`)."""
    from lp.environment import environment

    doc = {"experiment": "zhou", "seed": seed, "rows": [r.to_dict() for r in all_rows(results)],
           "environment": environment()}
    Path(path).write_text(json.dumps(doc, indent=2) + "\n")


# ---------------------------------------------------------------------------------------------
# output
# ---------------------------------------------------------------------------------------------


def _digits(unit: str) -> int:
    return 5 if unit == "" else 4


def _f(x, unit: str, extra: int = 0) -> str:
    if x is None:
        return "—"
    v = float(x)
    if v == 0.0:
        v = 0.0  # no "-0.0000"
    s = f"{v:.{_digits(unit) + extra}f}"
    return "0" + s[2:] if s.startswith("-0") and float(s) == 0 else s


def _pm(v, s, unit) -> str:
    return "fixed" if s is None else f"{_f(v, unit)} ± {s:.{_digits(unit) - 1}f}"


def text_summary(results) -> str:
    lines = [f"{'table':>5}  {'object':<18} {'parameter':<28} {'design':>11} {'paper':>11} {'ours':>14} "
             f"{'|ours-d|':>8} {'quantised ± σ':>20} {'noisy ± σ':>20} target"]
    for r in all_rows(results):
        t = r.meets_target()
        tgt = "-" if t is None else ("fixed" if r.fixed else ("ok" if t else "MISS"))
        lines.append(f"{r.table:>5}  {r.object[:18]:<18} {r.parameter[:28]:<28} {_f(r.design, r.unit):>11} "
                     f"{_f(r.paper, r.unit):>11} {_f(r.ours, r.unit, 2):>14} {roundoff(abs(r.ours - r.design), ROUNDOFF):>8} "
                     f"{_pm(r.quantised, r.sigma_quantised, r.unit):>20} "
                     f"{_pm(r.noisy, r.sigma_noisy, r.unit):>20} {tgt}")
    return "\n".join(lines) + "\n"


def _setup_table(results) -> str:
    out = ["| table | object | azimuth [°] | elevation [°] | distance [mm] | target (x, y, z) [mm] | "
           "points left / right | features seen (left / right) |",
           "| ---: | --- | ---: | ---: | ---: | --- | --- | --- |"]
    for tr in results:
        sc = tr.scene
        n = [sum(len(t) for _, t, _ in per) for per in sc.samples]
        f = [len(per) for per in sc.samples]
        tgt = ", ".join(f"{x:.0f}" for x in np.round(sc.target) + 0.0)
        out.append(f"| {sc.table} | {sc.object} | {sc.azimuth:g} | {sc.elevation:g} | {sc.distance:.0f} | ({tgt}) | "
                   f"{n[0]} / {n[1]} | {f[0]} / {f[1]} |")
    return "\n".join(out)


def _runs_line(tr) -> str:
    parts = []
    for run, label in (("exact", "noise-free"), ("quantised", "quantised"), ("noisy", "0.3 px noise")):
        r = tr.runs[run]
        s0 = "" if run == "exact" else f", σ0 = {r.sigma0:.3f}"
        parts.append(f"{label}: {r.iterations} iterations{s0}")
    return "; ".join(parts)


_SUP = "¹²³⁴⁵⁶⁷⁸⁹"


def markdown_table(tr) -> str:
    notes = [r for r in tr.rows if r.note]
    out = ["| object | parameter | unit | design | paper | \\|paper − design\\| | ours, noise-free | "
           "\\|ours − design\\| | quantised ± σ | 0.3 px noise ± σ |",
           "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in tr.rows:
        pd = "—" if r.paper is None else f"{abs(r.paper - r.design):.{_digits(r.unit)}f}"
        err = "held" if r.fixed else roundoff(abs(r.ours - r.design), ROUNDOFF)
        unit = r.unit or "–"
        param = r.parameter + (f" {_SUP[notes.index(r)]}" if r.note else "")
        out.append(f"| {r.object} | {param} | {unit} | {_f(r.design, r.unit)} | {_f(r.paper, r.unit)} | {pd} | "
                   f"{'fixed' if r.fixed else _f(r.ours, r.unit, 2)} | {err} | "
                   f"{_pm(r.quantised, r.sigma_quantised, r.unit)} | {_pm(r.noisy, r.sigma_noisy, r.unit)} |")
    notes = [r for r in tr.rows if r.note]
    fixed = [r for r in tr.rows if r.fixed]
    extra = [f"{_SUP[k]} {r.object}, {r.parameter}: {r.note}." for k, r in enumerate(notes)]
    if fixed:
        extra += ([""] if extra else []) + ["Held at the design value (not determined by the two views):", ""]
        groups = {}
        for r in fixed:
            groups.setdefault((r.object, r.fixed_reason), []).append(r.parameter)
        extra += [f"- {obj}, {', '.join(ps)}: {why}." for (obj, why), ps in groups.items()]
    return "\n".join(out) + ("\n\n" + "\n".join(extra) if extra else "")


def _stats(results) -> dict:
    rows = all_rows(results)
    with_paper = [r for r in rows if r.paper is not None]
    free = [r for r in rows if not r.fixed]
    zq = [abs(r.z("quantised")) for r in free]
    zn = [abs(r.z("noisy")) for r in free]
    return {
        "n_paper": len(with_paper),
        "n_met": sum(bool(r.meets_target()) for r in with_paper),
        "n_compared": sum(r.compared for r in with_paper),
        "fixed_paper": [r for r in with_paper if r.fixed],
        "max_err": max((abs(r.ours - r.design) / max(abs(r.design), 1.0) for r in free), default=0.0),
        "max_zq": max(zq, default=0.0), "max_zn": max(zn, default=0.0),
        "n_free": len(free),
        "n_q_beat": sum(abs(r.quantised - r.design) <= abs(r.paper - r.design) for r in with_paper if not r.fixed),
        "n_q_1sigma": sum(abs(r.paper - r.design) <= r.sigma_quantised for r in with_paper if not r.fixed),
        "beyond2": ", ".join(f"Table {r.table} {r.object} {r.parameter} "
                             f"({abs(r.paper - r.design) / r.sigma_quantised:.1f} σ)"
                             for r in with_paper if not r.fixed and abs(r.paper - r.design) > 2 * r.sigma_quantised)
                   or "none",
    }


def _row(tr, obj: str | None, parameter: str) -> Row:
    for r in tr.rows:
        if r.parameter == parameter and (obj is None or r.object == obj):
            return r
    raise KeyError(parameter)


def _err(r: Row, run: str) -> str:
    v = {"exact": r.ours, "quantised": r.quantised, "noisy": r.noisy}[run]
    return f"{v - r.design:+.{_digits(r.unit) - 1}f}"


def _sig(r: Row, run: str) -> str:
    s = r.sigma_quantised if run == "quantised" else r.sigma_noisy
    return f"{s:.{_digits(r.unit) - 1}f}"


def _pz(r: Row) -> str:
    """|paper − design| in units of our quantised σ."""
    return f"{abs(r.paper - r.design) / r.sigma_quantised:.1f} σ"


def differences(tr) -> str:
    """The hand-written paragraph on the differences for one table (numbers from this run)."""
    t = tr.table

    def R(p, o=None):
        return _row(tr, o, p)

    if t == 4:
        L, W, H = R("length"), R("width"), R("height")
        worst = max(abs(x.paper - x.design) / x.sigma_quantised for x in (L, W, H))
        return (
            "Noise-free, the edges fix the cube to round-off (10⁻¹³ mm), far inside the paper's 0.02-0.10 mm. "
            f"With pixel-quantised points the errors are {_err(L, 'quantised')}, {_err(W, 'quantised')} and "
            f"{_err(H, 'quantised')} mm for σ of {_sig(L, 'quantised')}, {_sig(W, 'quantised')} and "
            f"{_sig(H, 'quantised')} mm: the paper's 999.983 / 1000.066 / 1000.101 are well inside what "
            f"quantisation allows in our geometry (each error at most {worst:.2f} of our σ), so they are "
            "consistent with a quantised image, and beating them noise-free says only that our data are "
            "exact. The width has the largest σ because the cameras look along the y axis more than along x "
            "(azimuth 240°): it is partly a depth.")
    if t == 5:
        r = R("radius")
        return (
            f"The outline circle of a 800 mm sphere gives the radius to ±{_sig(r, 'quantised')} mm with "
            f"quantised points (ours {_err(r, 'quantised')} mm, the paper's −0.0094 mm). The paper's error is "
            f"1/{r.sigma_quantised / abs(r.paper - r.design):.0f} of our σ: either its image points were much "
            "denser or sub-pixel (it does not say how the points were taken from its back-projected raster), "
            "or it was lucky; noise-free, both methods are exact up to their data. The two outlines are the "
            "only data and the radius is mostly a scale against the centre's depth, so the radius and the "
            "centre are correlated (ρ = 0.65-0.75).")
    if t == 6:
        r, h = R("radius"), R("height")
        return (
            f"The rims and outlines give the radius to ±{_sig(r, 'quantised')} mm and the height to "
            f"±{_sig(h, 'quantised')} mm (quantised). The paper's errors (−0.061 and +0.307 mm) are {_pz(r)} and "
            f"{_pz(h)} of ours; our quantised height is {_err(h, 'quantised')} mm off "
            f"({h.z('quantised'):+.1f} σ), the bottom rim being seen only on its near half. The height is the "
            "worse determined of the two in the paper too.")
    if t == 7:
        a, b, c = R("semi-major axis A"), R("semi-medium axis B"), R("semi-minor axis C")
        return (
            "Two outlines cannot give a tri-axial ellipsoid (8 conditions for 9 parameters): the paper's "
            "formulation assumes the model frame known, we hold only the one combination the rank check "
            "names (Y0, the centre's coordinate along the mean line of sight). That leaves B — the semi-axis "
            f"along the line of sight — poorly determined: ±{_sig(b, 'quantised')} mm against "
            f"±{_sig(a, 'quantised')} (A) and ±{_sig(c, 'quantised')} (C) with quantised points. The paper's A "
            "and B (1200.001, 400.002) are within 0.002 mm of the design: a few thousandths of our quantised "
            "σ, and still far below the ±0.39 (A) and ±1.2 mm (B) we got in a trial with the whole pose held "
            "(the seed's assumption that the model frame is the object's): a result of exact, not "
            "pixel-quantised, image coordinates.")
    if t == 8:
        r, d, a, b = R("radius R"), R("D'"), R("A'"), R("B'")
        return (
            "The intersection ellipse alone determines all 8 parameters of `PlaneCylinderVar`, including the "
            "cylinder's axis, which the seed's eq. 31 takes as known (4 unknowns: R, A', B', D'). Quantised, "
            f"R is {_err(r, 'quantised')} ± {_sig(r, 'quantised')} mm and D' {_err(d, 'quantised')} ± "
            f"{_sig(d, 'quantised')} mm; A' and B' are good to ±{_sig(a, 'quantised')} and "
            f"±{_sig(b, 'quantised')}. The paper's errors (0.01 mm, 0.001, 0.0096, 0.1 mm) are within about one "
            f"of our σ (R {_pz(r)}, A' {_pz(a)}, D' {_pz(d)}) except B' (0.0096, {_pz(b)}): a B' that far off with R "
            "and A' that close is more than quantisation, so it may be an OCR slip (−0.5096 for −0.5006?). "
            "The axis being free costs us precision (its two shifts are ±1.5-2 mm) but shows that two views "
            "of the cut suffice.")
    if t == 9:
        r1, r2 = R("radius", "sphere 1"), R("radius", "sphere 2")
        return (
            "The OCR of Table 9 keeps only \"C. V. 400.0 400.0991 100.0732\": a design value 400.0 with its "
            "calculated value 400.0991, and a calculated value 100.0732 whose design value and column name "
            "are lost. We read it as two spheres of radii 400 and 100 (the small one centred on the big one's "
            "surface, 400 mm above its centre — a placement the table does not give); 100.0732 could also be "
            "a centre distance. Quantised, the radii come out "
            f"{_err(r1, 'quantised')} ± {_sig(r1, 'quantised')} and {_err(r2, 'quantised')} ± "
            f"{_sig(r2, 'quantised')} mm; the paper's errors (0.099 and 0.073 mm) are {_pz(r1)} and {_pz(r2)} "
            "of ours, so this reconstruction is at least consistent with the table.")
    if t == 10:
        b, s, h = R("big cylinder radius"), R("small cylinder radius"), R("height (offset of the axes)")
        return (
            "From the stereo pair (azimuths 220° and 260°) only the intersection loop facing the cameras is "
            "seen; the other is behind the big cylinder. That loop alone leaves the pair poorly determined "
            "(in a trial, the big radius to ±25 mm with quantised points), so the cylinders' outlines are "
            "observed too — they are in any image of the object. From a pair looking along x instead both "
            "loops would show, but the near and far halves of a loop then project on top of each other and "
            "the points cannot be assigned to the right half (the adjustment then ends in a false minimum). "
            f"Quantised: big radius {_err(b, 'quantised')} ± {_sig(b, 'quantised')}, small radius "
            f"{_err(s, 'quantised')} ± {_sig(s, 'quantised')}, offset {_err(h, 'quantised')} ± "
            f"{_sig(h, 'quantised')} mm; the paper's errors (0.008, 0.040, −0.067 mm) are small fractions of "
            "these, again a result of exact coordinates.")
    if t == 11:
        free = [r for r in tr.rows if not r.fixed]
        zmax = max(max(abs(r.z("quantised")), abs(r.z("noisy"))) for r in free)
        smm = [r.sigma_quantised for r in free if r.unit == "mm"]
        c1r, c1x, c1y, c1z = (R(p, "first cylinder") for p in ("radius", "X0", "Y0", "Z0"))
        c2z = R("Z0", "second cylinder")
        return (
            "With the layout of docs/primitives.md the boss and the blind bore are on the part's underside, "
            "so the pair looks up at the part from 30° below (from above the bore is invisible and the boss "
            "is hidden under the cube's overhang; from 15° above the frustum's top face is nearly edge-on, "
            "the two halves of its rim project onto each other and the adjustment did not converge). Two "
            "edges lie on coincident planes of two primitives; they are described as the cylinders' own "
            "rims, so the first cylinder's height (199.896 in the paper) and the second cylinder's are "
            "measured, and the frustum's Z0 is held instead (the paper has no calculated value for it). The "
            "hole's height cannot be measured in this layout (its end is inside the frustum); that is the one "
            "paper value we do not reproduce. Every estimated parameter is within "
            f"{zmax:.1f} σ of the design in both noisy runs, with σ of {min(smm):.1f}-{max(smm):.1f} mm. The "
            "paper's errors vary from 0.01 mm (the first cylinder's X0) to 0.67 mm (the hole's height); the "
            f"first cylinder's radius (−0.31 mm) is {_pz(c1r)} of ours (quantised), its translations (0.01, "
            f"0.14, 0.26 mm) {_pz(c1x)}, {_pz(c1y)} and {_pz(c1z)}, the second cylinder's Z0 (−0.307) "
            f"{_pz(c2z)}. Our rotations are axis components (ax, ay); the paper's φ, ω, κ of the cylinders and "
            "of the frustum have no calculated values, and κ (the spin about a symmetry axis) is no parameter "
            "here at all.")
    return ""


def markdown_page(results, seed: int) -> str:
    st = _stats(results)
    tables = []
    for tr in results:
        sc = tr.scene
        tables.append(f"### {sc.title}\n\n**Object.** {sc.description}.\n\n**Runs.** {_runs_line(tr)}.\n\n"
                      f"{markdown_table(tr)}\n\n**Differences.** {differences(tr)}\n\n")
    fixed_paper = "; ".join(f"Table {r.table} {r.object} {r.parameter} (paper {r.paper:g})"
                            for r in st["fixed_paper"]) or "none"
    sel = ", ".join(str(tr.table) for tr in results)
    return f"""# Seed 002 §4.2 C — GEMS-based object reconstruction by line photogrammetry (Tables 4-11)

Reproduction of the simulated experiments of Zhou's CAD-based line photogrammetry (seed
`002_cf9c3765c4f0fa3f.txt`, §4.2 C, Tables 4-11): industrial objects built from primitives (GEMS:
CSG + B-rep), seen by a stereo pair of 200 × 200 px images; the unknowns are the primitives' shape
and pose parameters, the observations are image points on edges, intersection curves and outlines,
each with its own curve parameter (no point-to-point correspondence between the images; eqs. 19-26).

This page is written by

    lp reproduce zhou --markdown docs/experiments-zhou.md [--json PATH] [--seed {seed}] [--tables 4,5,...]

(the numbers below: `--seed {seed}`, tables {sel}; the run takes about 10 s). Code:
`lp/experiments/zhou.py` (scenes, simulation, adjustment, this page); the primitives, curves and
outlines are `primitives/` (docs/primitives.md), Table 11's part goes through the CAD bridge
(`primitives/csg.py`, `primitives/cad.py`); tests: `tests/test_zhou.py`.

## Setup

**Cameras** (the seed: "200 × 200 pixels, with a pixel size of 50 µm", stereo pairs; nothing else).
f = {FOCAL_MM:g} mm = {F_PX:g} px: the seed's own calibration of its simulated 200 × 200 px camera (Table 1)
gives f ≈ 320 px. Principal point at the image centre (99.5, 99.5), no distortion, the cameras known
(held) in the adjustment, as in the seed. Where the seed is silent we chose: the two cameras look at
the centre of the object's bounding box from azimuths ±{CONVERGENCE_DEG / 2:g}° about the table's
azimuth (a convergence of {CONVERGENCE_DEG:g}°; the seed stresses that its method allows "a large angle"
between the two camera positions), from the table's elevation, each rolled by {ROLL_DEG:g}° about its optical
axis so that no straight edge runs along a pixel row or column (quantised coordinates of such an edge
share one rounding error); the distance makes the object span {FILL:.0%} of the half-image in the fuller
image. The azimuth is 240° (the cameras on the −x, −y side, so that no cube edge is parallel to the
baseline) except for Table 8 (60°, 40° up: the cut face's normal points to azimuth 45°, 55° up, and
from 240° it would face away) and Table 11 (30° below the horizontal, see there).

{_setup_table(results)}

**Images.** Every feature (a parametric curve of the primitives' variables) is sampled along its
projection with one point at a uniformly random position in each {SPACING_PX:g} px of arc length
(random positions decorrelate the rounding errors of neighbouring points). A point is kept when it is
in front of the camera, inside the image and visible: for Tables 4-10 an exact ray cast against the
object's B-rep (OpenCascade, `lp.primitives.cad.RayCaster`; faces within 0.5 px of the point excepted),
which removes hidden edges, the parts of outlines inside the other primitive of a union and the parts
behind it; for Table 11 `lp.primitives.visibility.visible_samples` (OpenCascade's hidden-line removal confirmed
by the ray cast) every 0.5 px, of which one random sample per {SPACING_PX:g} px is kept.

**Runs.** *Noise-free*: the exact projections. *Quantised*: the same points rounded to the nearest
pixel centre — the seed back-projected its objects into 200 × 200 px rasters, so its coordinates carry
a rounding error uniform in ±0.5 px, σ = 1/√12 = {SIGMA_QUANTISED:.3f} px per coordinate; adjusted with that σ.
*0.3 px noise*: the exact points plus independent N(0, 0.3²) px, adjusted with σ = {SIGMA_NOISE:g} px. The
σ in the tables are the adjustment's a priori standard deviations (σ0, given in each table's **Runs**
line, is close to 1 in every run, so scaling by it would change little).

**Adjustment.** `lp.problem.Problem` with one `CurvePoints` batch per feature and view (each point's
curve parameter t eliminated by Schur complement), the cameras held, Levenberg-Marquardt from the same
rough start in every run: every parameter moved by a random 0.5-1 % of the object's size (lengths),
0.6-1.1° (angles) or 0.005-0.01 (ratios). The starting t of each point is that of the nearest point of
its curve projected with the starting values (the curves' closed forms — ray ∩ surface — can choose
the wrong one of two intersections with a cylinder). What two views cannot determine is held at its
design value, found by the solver's rank check and explained under each table. The noise-free run
iterates to round-off (step tolerance 10⁻¹⁰ σ), the others to 10⁻³ σ.

**Presentation.** Box and ellipsoid poses as X0, Y0, Z0 (the primitive frame's origin: a box's
bottom-face centre, an ellipsoid's centre) and seed 002's φ, ω, κ in degrees; a cylinder's or frustum's
axis as the two components ax, ay of its unit vector (its spin is no parameter); a cylinder's X0, Y0, Z0
is the centre of its base. `PlaneCylinderVar` (Table 8): the axis as the line's crossing of z = 0 and
its slopes, then R, A', B', D' of eq. 31 in the canonical cylinder frame. The design values of the
pose rows are our placement; the paper gives none except in Table 11. A noise-free error below
10⁻⁹ is round-off, whose digits differ from machine to machine; it is shown as `< 1e-9` (the tests
hold every one below 10⁻⁹ × max(|design|, 1)).

## Results

{''.join(tables)}
## Targets

- Noise-free, |ours − design| ≤ |paper − design| for **{st['n_met']} of {st['n_paper']}** parameters that have a
  paper value; {st['n_compared']} of them estimated, the rest held at the design value: {fixed_paper}. The
  largest noise-free error of any estimated parameter is {roundoff(st['max_err'], ROUNDOFF)} (relative to max(|design|, 1)).
- The two noisy runs are statistically sound: over the {st['n_free']} estimated parameters the largest
  |error|/σ is {st['max_zq']:.2f} with quantised points and {st['max_zn']:.2f} with 0.3 px noise (σ from the
  adjustment, not scaled by σ0).
- With quantised points, {st['n_q_beat']} of the {st['n_compared']} compared parameters are also at least as close
  to the design as the paper's. The paper's error is within one of our quantised σ for
  {st['n_q_1sigma']} of them and beyond two σ for {st['beyond2']}: its figures are mostly about what, or much
  better than what, an image quantised to whole pixels allows (Tables 5, 7 and 10 by factors of 15 to over 1000) —
  results of exact or sub-pixel coordinates rather than of pixel-quantised ones.

## What could not be reproduced

- **Table 9**'s OCR is garbled: only the first sphere's radius (400.0 → 400.0991) is certain; the second
  value (100.0732) is read as the second sphere's radius with design 100.0, and the spheres' placement is
  ours.
- **Table 11**: the hole's height (paper 299.331) — in the documented layout the bore is blind, from below,
  and ends inside the frustum, so no camera sees its end. The hole's Z0 and tilt are held too (its base
  plane is no face of the part; its opening circle fixes the tilt only to second order), and the
  frustum's Z0 (the paper has no value for it). The second cylinder's Y0 has no paper
  value (lost in the OCR); the first cylinder's height is read as 199.896 (the OCR's "I 99.896"). The
  paper's rotation rows ("0.00") are too garbled to assign and are not compared.
- **Table 7**: one parameter (Y0) is held, as no stereo pair of outlines determines a tri-axial ellipsoid.
- **Table 8**: the paper's B' (−0.5096) is 6.7 of our quantised σ off the design while its R and A' are
  within one σ: a probable OCR slip, which we cannot check.
- **Table 10**: the seed's features, the intersection loops, do not determine the pair well from our
  stereo geometry (one loop is hidden), so the cylinders' outlines are observed as well.
- The seed's own image-point extraction (which pixels of its rasters it measured, how densely) is not
  described; our points are a simulation of it, so our σ say what its images allowed, not what it did.
"""


def undetermined(scene: Scene, seed: int = 2024) -> list:
    """The solver's rank check of a scene's noise-free problem at the design values, with
    ``scene.fixed`` held: the sentences naming what is not determined (empty: all is)."""
    if not scene.samples:
        simulate_scene(scene, seed)
    problem, start = build_problem(scene, "exact", seed)
    an = problem.analyze()
    vals = start.copy()
    vals.update(scene.truth)
    x = an.check_values(vals)
    S, s, _ = an.linearize(x, nearest_latents(scene, an, x))
    S_f, _ = an._reduce(S, s)
    return an.undetermined(S_f, SolveOptions().rank_tol)
