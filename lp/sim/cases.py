"""The rendered measurement cases of the test suite, for the tests and the benchmarks alike.

A *scene* here is ``(part, cameras)``: a CSG part (:mod:`lp.primitives.csg`, its true values those
of ``part.variables()``) and a list of :class:`lp.camera.Camera`. The cases
(tests/test_measure.py, benchmarks/):

- :func:`scene_of` ``"cylinder"`` and ``"sphere"``: the fixtures' part in the fixture's cameras
  (fixtures/cameras/NAME.toml where that file exists), rendered at 512² px (:func:`fixture_scene`);
  ``"complex"``: the Table 11 object in two 640 × 480 px cameras (:func:`complex_scene`);
- :data:`CASES`: name -> (scene name, blur σ px, noise σ gray, clutter shapes, seed);
- :func:`run_case`: render a scene with :mod:`lp.sim.render` (shaded, background :data:`BACKGROUND`
  gray), start 3° and 3 % off the truth and measure it with :func:`lp.image.measure.measure`;
- :data:`SMALL_CYLINDER_SCENE`: a small scene file (text) for the command-line tests of
  ``lp measure`` and ``lp simulate``.

And two measurements of the library's output against the truth: :func:`z_scores` of a measurement
result, :func:`normal_offsets` of found edge points. The fixture scenes are read from the
repository's fixtures/ directory (:data:`FIXTURES`), so they need a source checkout; the heavy
modules (CAD, rendering, measurement) are imported on first use.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["FIXTURES", "BACKGROUND", "CASES", "SMALL_CYLINDER_SCENE", "ring_cameras", "scaled_camera",
           "fixture_scene", "table11_part", "complex_scene", "scene_of", "SKEW_CYLINDERS_SCENE",
           "run_case", "z_scores", "normal_offsets"]

#: the repository's fixtures/ directory (scene files of the fixture scenes)
FIXTURES = Path(__file__).resolve().parent.parent.parent / "fixtures"

#: gray level of the rendered images' background
BACKGROUND = 40.0

#: name -> (scene name of :func:`scene_of`, blur σ px, noise σ gray levels, clutter shapes, seed)
CASES = {
    "cylinder sharp": ("cylinder", 0.5, 2.0, 4, 11),
    "cylinder": ("cylinder", 1.0, 3.0, 0, 12),
    "cylinder blurred, cluttered": ("cylinder", 2.0, 5.0, 8, 13),
    "sphere": ("sphere", 1.0, 3.0, 0, 14),
    "sphere blurred, cluttered": ("sphere", 2.0, 5.0, 8, 15),
    "complex": ("complex", 1.0, 3.0, 0, 16),
    "complex cluttered": ("complex", 1.5, 4.0, 6, 18),
}

#: A small cylinder scene file (two 400 × 320 px cameras named left and right, a start 3 % / 1.5° off)
#: for the command-line tests of lp measure and lp simulate.
SMALL_CYLINDER_SCENE = """\
title = "small cylinder"
units = "mm"

[cameras.left]
f = 700.0
width = 400
height = 320
center = [-700.0, -2600.0, 1500.0]
look_at = [0.0, 0.0, 150.0]

[cameras.right]
shared_intrinsics = "left"
center = [700.0, -2600.0, 1500.0]
look_at = [0.0, 0.0, 150.0]

[parts.cyl]
csg = "c"

[parts.cyl.primitives.c]
type = "cylinder"
radius = 300.0
height = 400.0
initial = { radius = 309.0, height = 390.0, translate = [8.0, -6.0, 5.0], rotate_deg = [1.5, -1.0, 0.0] }
"""


#: two cylinders with skew axes crossing at 65° (R 40 and R 24, axes 6 mm apart, the small one piercing
#: the big one) in two cameras with f 2800 px about 1.1 m away, started 3 % / about 1° / 1.5 mm off:
#: without the global re-association of t (issue 16) its noise-free solve stops in a false minimum
#: (tests/test_reassociation.py, benchmarks/reassociation_starts.py)
SKEW_CYLINDERS_SCENE = """\
title = "skew cylinders crossing at 65 deg, axes 6 mm apart"
units = "mm"

[cameras.a]
f = 2800.0
width = 900
height = 900
center = [-900.0, -500.0, 600.0]
look_at = [0.0, 0.0, 0.0]
up = [0.0, 0.0, 1.0]

[cameras.b]
shared_intrinsics = "a"
center = [200.0, -1050.0, 300.0]
look_at = [0.0, 0.0, 0.0]
up = [0.0, 0.0, 1.0]

[parts.skew]
csg = "big | small"

[parts.skew.primitives.big]
type = "cylinder"
radius = 40.0
height = 160.0
translate = [0.0, 0.0, -80.0]
# 3 % / about 1 deg / 1.5 mm off
initial = { radius = 41.2, height = 155.2, translate = [1.5, 1.2, -78.8], rotate_deg = [1.0, 0.7, 0.0] }

[parts.skew.primitives.small]
type = "cylinder"
radius = 24.0
height = 160.0
translate = [6.0, -72.50462296, -33.80946094]   # (6, 0, 0) - 80 mm along the axis (0, sin 65°, cos 65°)
rotate_deg = [0.0, -65.0, 0.0]
initial = { radius = 23.3, height = 164.8, translate = [7.5, -71.3, -35.0], rotate_deg = [-1.0, -66.0, 0.0] }

[simulate]
seed = 5
sigma_px = 0.3
spacing_px = 3.0
"""


def ring_cameras(target, distance, azimuths_deg, elevation_deg, f, W, H) -> list:
    """Cameras named cam0, cam1, ... on a ring about ``target`` (mm): ``distance`` (mm) away, at the
    given azimuths and elevation (degrees), looking at it; f px, W × H px, principal point at the
    centre, no distortion. Returns a list of :class:`lp.camera.Camera`."""
    from lp.camera import Camera, Intrinsics, Pose

    out = []
    for k, az in enumerate(azimuths_deg):
        a, e = np.radians(az), np.radians(elevation_deg)
        C = np.asarray(target, float) + distance * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        intr = Intrinsics(fx=f, fy=f, cx=(W - 1) / 2, cy=(H - 1) / 2, width=W, height=H)
        out.append(Camera(intr, Pose.look_at(C, target), name=f"cam{k}"))
    return out


def scaled_camera(cam, k: float):
    """``cam`` with ``k`` times as many pixels across: width and height int(k × W), int(k × H), focal
    lengths × k, principal point at the new image's centre; the same pose and name."""
    from lp.camera import Camera, Intrinsics

    I = cam.intrinsics
    W, H = int(I.width * k), int(I.height * k)
    return Camera(Intrinsics(fx=I.fx * k, fy=I.fy * k, cx=(W - 1) / 2, cy=(H - 1) / 2, width=W, height=H),
                  cam.pose, name=cam.name)


def fixture_scene(name: str, fixtures: Path = FIXTURES):
    """``(part, cameras)`` of fixtures/NAME.toml: its only part's design tree, and the cameras of
    fixtures/cameras/NAME.toml if that file exists (it says why), else of the fixture itself, scaled to
    512 px across (:func:`scaled_camera`: the same poses, finer pixels)."""
    fixtures = Path(fixtures)
    from lp.scene import load_cameras, load_part

    part = load_part(fixtures / f"{name}.toml").entry.node
    cam_file = fixtures / "cameras" / f"{name}.toml"
    cam_file = cam_file if cam_file.exists() else fixtures / f"{name}.toml"
    return part, [scaled_camera(c, 512 / c.intrinsics.width) for c in load_cameras(cam_file).cameras().values()]


def table11_part():
    """The complex object of seed 002 Table 11 (the layout of docs/primitives.md, bore from below):
    (cube | cylinder1 | frustum | cylinder2) - hole, as a CSG tree at its design values (mm)."""
    from lp.primitives.csg import Box, Cylinder, Frustum

    cube = Box("cube", 600, 400, 200).translate((150, 150, 0))
    cylinder1 = Cylinder("cylinder1", 200, 200).translate((0, 0, 0))
    frustum = Frustum("frustum", 200, 100, 300).translate((0, 0, 200))
    hole = Cylinder("hole", 100, 300).translate((0, 0, -50))
    cylinder2 = Cylinder("cylinder2", 100, 200).translate((200, 200, -200))
    return (cube | cylinder1 | frustum | cylinder2) - hole


def complex_scene():
    """``(part, cameras)``: :func:`table11_part` in two 640 × 480 px cameras (f 1100 px) 2900 mm from
    (150, 100, 50), at azimuths 20° and 65° and 30° elevation (:func:`ring_cameras`)."""
    return table11_part(), ring_cameras([150, 100, 50], 2900, [20, 65], 30, 1100, 640, 480)


_SCENES: dict = {}


def scene_of(name: str):
    """The scene ``(part, cameras)`` named ``name``: ``"complex"`` (:func:`complex_scene`) or a
    fixture (:func:`fixture_scene`: ``"cylinder"``, ``"sphere"``); built once, the same objects
    returned on every call."""
    if name not in _SCENES:
        _SCENES[name] = complex_scene() if name == "complex" else fixture_scene(name)
    return _SCENES[name]


def run_case(scene, blur, noise, clutter, seed, synthesize=True, **options):
    """Render and measure a scene; returns ``(result, truth)``: the
    :class:`lp.image.measure.MeasureResult` and the part's true Values.

    Each camera ``i`` of ``scene = (part, cameras)`` renders the part shaded at its true values with
    blur ``blur`` px, noise ``noise`` gray levels, ``clutter`` background shapes, background
    :data:`BACKGROUND` and seed ``[seed, i]``; the start is the truth turned by 3° about a random axis,
    moved by 3 % of the part's size and scaled by 1 ± 3 % (:func:`lp.image.measure.perturb_part_values`,
    rng seeded with ``seed``). ``synthesize``: True fits the photometry to the images
    (:class:`lp.image.photometry.FittedShading`), a callable is used as is, False/None corrects
    nothing. ``options`` override :class:`lp.image.measure.MeasureOptions` fields (defaults here:
    held_at "design", max_rounds 8).
    """
    from lp.image.measure import MeasureOptions, measure, perturb_part_values
    from lp.image.photometry import FittedShading
    from lp.sim.render import render

    part, cams = scene
    _, truth = part.variables()
    imgs = [render(part, c, "shaded", values=truth, blur_px=blur, noise_gray=noise, clutter=clutter,
                   background=BACKGROUND, seed=[seed, i]).image for i, c in enumerate(cams)]
    start = perturb_part_values(part, truth, np.random.default_rng(seed), angle_deg=3.0, fraction=0.03)
    # the photometry fitted to the photographs (lp.image.photometry): neither albedo, light nor blur is told
    synth = (synthesize if callable(synthesize) else
             FittedShading(part, {c.name: im for c, im in zip(cams, imgs)}) if synthesize else None)
    opt = MeasureOptions(**{"synthesize": synth, "held_at": "design", "max_rounds": 8, **options})
    return measure(part, cams, imgs, start, opt), truth


def z_scores(res, truth) -> dict:
    """{``var.param``: (estimate − truth)/σ} of every free presented parameter of a measurement result
    (``res.solution``; a posteriori σ, i.e. scaled by σ0) that has a truth in ``truth``; parameters
    with σ 0 are left out."""
    from lp.kernels import present_function

    sol = res.solution
    out = {}
    for v in sol.analyzed.vars:
        if v not in truth:
            continue
        names, _, p, C, _ = sol.presented(v, scale_by_sigma0=True)
        ref = np.asarray(present_function(v, v.chart(sol.values[v]))(truth[v])[0]).reshape(-1)
        sd = np.sqrt(np.clip(np.diag(C), 0, None))
        for n, a, b, s in zip(names, p, ref, sd):
            if s > 0:
                out[f"{v.name}.{n}"] = (a - b) / s
    return out


def normal_offsets(track, camera, values, q, n_dense: int = 20000) -> np.ndarray:
    """Signed distance (px, along the normals of ``track``'s found samples) of the points ``q`` (one
    per found sample) from the track's curve projected by ``camera`` at the curve ``values``, by the
    nearest of ``n_dense`` samples of the track's t-range widened by 5 % each side."""
    t = track.t
    span = max(float(np.ptp(t)), 1e-9)
    dense = np.linspace(t.min() - 0.05 * span, t.max() + 0.05 * span, n_dense)
    curve = track.curve
    points = getattr(curve, "points_np", curve.points)  # the numpy path where the curve has one
    pts = camera.project(points(values, dense, camera.pose.C_world if curve.view_dependent else None))
    out = np.empty(len(q))
    for k, (qi, ni) in enumerate(zip(q, track.normal[track.found])):
        j = int(np.argmin(np.linalg.norm(pts - qi, axis=1)))
        out[k] = float(np.dot(qi - pts[j], ni))
    return out
