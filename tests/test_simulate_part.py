"""lp.sim.part and ``lp simulate``: observations of CAD parts (docs/simulation.md).

The samples are checked against closed forms, independently of the code that made them: a box's
edges project to the lines through its projected corners and an edge of a convex solid is visible
iff one of its two faces faces the camera; a sphere's outline is the image of the cone of rays
tangent to it; a post standing in front of a box hides the box points whose ray meets it.
"""
from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest

from lp.camera import Camera, Intrinsics, Pose
from lp.cli import main
from lp.scene.writing import toml_dumps
from lp.sim.part import corner_vertices, run_simulate, sample_visible, segments_with_endpoint_noise
from lp.primitives import polyhedra
from lp.primitives.csg import Box, Cylinder, Sphere
from lp.vss.polyhedron import load_polyhedra

from stats import std_ratio_band

KNOWLEDGE_BASE = Path(__file__).resolve().parent.parent / "fixtures" / "vss" / "model.opc"

W, H = 320, 240


def cam(center, target=(10.0, 5.0, 15.0), f=420.0, name="cam"):
    return Camera(Intrinsics(f, f, (W - 1) / 2, (H - 1) / 2, width=W, height=H), Pose.look_at(center, target), name)


CAMS = [cam((260.0, -380.0, 240.0), name="left"), cam((-200.0, -400.0, 260.0), name="right")]


def box_part():
    return Box("b", 90.0, 60.0, 40.0).rotate((0, 0, 1), 20.0).translate((10.0, 5.0, 0.0))


def box_geometry():
    """Corners (8, 3) and the 12 edges as (i, j, face names) of the box, faces as (normal, point)."""
    (pl,) = box_part().leaves()
    L, Wd, Hh = pl.shape["length"], pl.shape["width"], pl.shape["height"]
    signs = [(sx, sy, sz) for sx in (-1, 1) for sy in (-1, 1) for sz in (0, 1)]
    corners = pl.to_world(np.array([[sx * L / 2, sy * Wd / 2, sz * Hh] for sx, sy, sz in signs]))
    faces = {"+x": ([1, 0, 0], [L / 2, 0, Hh / 2]), "-x": ([-1, 0, 0], [-L / 2, 0, Hh / 2]),
             "+y": ([0, 1, 0], [0, Wd / 2, Hh / 2]), "-y": ([0, -1, 0], [0, -Wd / 2, Hh / 2]),
             "top": ([0, 0, 1], [0, 0, Hh]), "bottom": ([0, 0, -1], [0, 0, 0])}
    faces = {k: (pl.R @ np.array(n, float), pl.to_world(np.array(p, float))) for k, (n, p) in faces.items()}

    def fname(axis, s):
        return ("+" if s > 0 else "-") + "xy"[axis] if axis < 2 else ("top" if s > 0 else "bottom")

    edges = []
    for i in range(8):
        for j in range(i + 1, 8):
            d = [a != b for a, b in zip(signs[i], signs[j])]
            if sum(d) == 1:
                same = [k for k in range(3) if not d[k]]
                edges.append((i, j, tuple(fname(k, signs[i][k] if k < 2 else (1 if signs[i][2] else -1)) for k in same)))
    return corners, edges, faces


def front(camera, face):
    n, p0 = face
    return n @ (camera.pose.C_world - p0) > 0


def line_distance(q, a, b):
    d = (b - a) / np.linalg.norm(b - a)
    r = q - a
    return np.abs(r[:, 0] * d[1] - r[:, 1] * d[0])


@pytest.fixture(scope="module")
def box_clean():
    return sample_visible(box_part(), None, CAMS, spacing_px=4.0, sigma=0.0, rng=1)


def _edge_of(p, corners, edges):
    """Index of the box edge a world point lies on (distance < 1e-9 mm)."""
    best = None
    for k, (i, j, _) in enumerate(edges):
        a, b = corners[i], corners[j]
        s = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
        d = np.linalg.norm(a + s * (b - a) - p)
        if best is None or d < best[0]:
            best = (d, k)
    assert best[0] < 1e-9
    return best[1]


def test_box_samples_on_projected_edges_and_only_visible_ones(box_clean):
    corners, edges, faces = box_geometry()
    worst = 0.0
    for camera in CAMS:
        sets = box_clean.by_camera(camera.name)
        assert sets and all(s.kind == "edge" for s in sets)
        seen = set()
        Q = camera.project(corners)
        for s in sets:
            assert np.array_equal(s.q, s.q_true) and not s.outlier.any()
            ks = {_edge_of(p, corners, edges) for p in s.p}
            assert len(ks) == 1
            (k,) = ks
            i, j, fn = edges[k]
            assert any(front(camera, faces[f]) for f in fn), "a sample on a hidden edge"
            worst = max(worst, float(line_distance(s.q, Q[i], Q[j]).max()))
            seen.add(k)
        visible = {k for k, (_, _, fn) in enumerate(edges) if any(front(camera, faces[f]) for f in fn)}
        assert seen == visible and len(visible) == 9  # 3 faces seen: 9 edges, 3 hidden
    assert worst < 1e-9


def test_spacing_is_respected(box_clean):
    for s in box_clean.sets:
        o = np.argsort(s.t)
        d = np.linalg.norm(np.diff(s.q[o], axis=0), axis=1)
        if len(d) >= 10:
            assert abs(np.median(d) / 4.0 - 1) < 0.05
            assert d.min() > 0.95 * 4.0 and d.max() < 1.05 * 4.0


def test_noise_outliers_and_determinism():
    kw = dict(spacing_px=1.0, sigma=0.5, outlier_fraction=0.1, outlier_px=30.0)
    a = sample_visible(box_part(), None, CAMS, rng=np.random.default_rng(3), **kw)
    b = sample_visible(box_part(), None, CAMS, rng=3, **kw)
    c = sample_visible(box_part(), None, CAMS, rng=4, **kw)
    for sa, sb in zip(a.sets, b.sets):
        assert np.array_equal(sa.q, sb.q) and np.array_equal(sa.outlier, sb.outlier)
    assert any(not np.array_equal(sa.q, sc.q) for sa, sc in zip(a.sets, c.sets))
    for camera in CAMS:
        sets = a.by_camera(camera.name)
        n = sum(s.n for s in sets)
        k = sum(int(s.outlier.sum()) for s in sets)
        assert k == round(0.1 * n) and n > 300
        r = np.concatenate([s.q - s.q_true for s in sets])
        out = np.concatenate([s.outlier for s in sets])
        lo, hi = std_ratio_band(r[~out].size, 1e-5)  # false-failure probability 1e-5 (χ² band)
        assert lo < r[~out].std(ddof=1) / 0.5 < hi, (r[~out].size, r[~out].std(ddof=1))
        big = np.linalg.norm(r[out], axis=1)
        assert np.all(big > 0.5 * 30.0 - 4 * 0.5 * 2) and np.all(big < 30.0 + 4 * 0.5 * 2)
        allq = np.concatenate([s.q for s in sets])
        assert allq[:, 0].min() >= -0.5 and allq[:, 0].max() <= W - 0.5


def test_lone_sphere_outline_on_the_image_cone():
    """A sphere has no edges; its outline samples must still come (and lie on the image conic)."""
    R, c = 50.0, np.array([0.0, 0.0, 20.0])
    camera = cam((250.0, -320.0, 200.0), target=(0.0, 0.0, 20.0))
    so = sample_visible(Sphere("ball", R).translate(tuple(c)), None, [camera], spacing_px=3.0, sigma=0.0, rng=0)
    (s,) = so.sets
    assert s.kind == "outline" and s.label == "ball:outline" and s.n > 50
    _, d = camera.ray(s.q)
    w = (c - camera.pose.C_world) / np.linalg.norm(c - camera.pose.C_world)
    ang = np.arctan2(np.linalg.norm(np.cross(d, w), axis=1), d @ w)
    alpha = np.arcsin(R / np.linalg.norm(c - camera.pose.C_world))
    assert np.max(np.abs(ang - alpha)) * camera.intrinsics.fx < 1e-9
    o = np.argsort(s.t)
    steps = np.linalg.norm(np.diff(s.q[o], axis=0), axis=1)
    assert abs(np.median(steps) / 3.0 - 1) < 0.05


def test_occluded_samples_are_left_out():
    """A post in front of the box: no box sample's ray may pass through the post (analytic test)."""
    post_c, post_r, post_h = np.array([40.0, -80.0, 0.0]), 12.0, 90.0
    part = box_part() | Cylinder("post", post_r, post_h).translate(tuple(post_c))
    camera = cam((260.0, -380.0, 240.0), target=(20.0, -20.0, 20.0))
    so = sample_visible(part, None, [camera], spacing_px=2.0, sigma=0.0, rng=0)
    C = camera.pose.C_world
    for s in so.sets:
        if "post" in s.label:
            continue
        d = s.p - C
        L = np.linalg.norm(d, axis=1)
        u = d / L[:, None]
        # ray C + λu vs the infinite cylinder about z through post_c: |(C − c)⊥ + λ u⊥| = r
        w = (C - post_c)[:2]
        a = (u[:, :2] ** 2).sum(1)
        b = 2 * u[:, :2] @ w
        cc = w @ w - post_r ** 2
        disc = b * b - 4 * a * cc
        lam = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
        z = C[2] + lam * u[:, 2]
        hit = (disc > 0) & (lam < L - 1e-6) & (z > 0) & (z < post_h)
        assert not hit.any(), s.label
    # and the post does hide something: the box's samples of that view with and without the post
    alone = sample_visible(box_part(), None, [camera], spacing_px=2.0, sigma=0.0, rng=0)
    n_alone = sum(s.n for s in alone.sets)
    n_with = sum(s.n for s in so.sets if "post" not in s.label)
    assert n_with < n_alone - 10


def test_vertices():
    from lp.primitives import cad

    corners, edges, faces = box_geometry()
    so = sample_visible(box_part(), None, CAMS, spacing_px=4.0, sigma=0.0, rng=0, vertices=True)
    found = corner_vertices(cad.build_solid(box_part()))
    assert len(found) == 8
    for camera in CAMS:
        (vs,) = [s for s in so.by_camera(camera.name) if s.kind == "vertex"]
        # a corner of a convex box is visible iff one of its three faces faces the camera
        expect = 0
        for P in corners:
            near = [f for f, (n, p0) in faces.items() if abs(n @ (P - p0)) < 1e-9]
            expect += any(front(camera, faces[f]) for f in near)
        assert vs.n == expect == 7
        assert np.max(np.abs(vs.q_true - camera.project(vs.p))) < 1e-12
        assert len(set(vs.names)) == vs.n
    # as lp observations: one CurvePoints per edge set, the vertices seen twice as TiePoints
    from lp.observations import CurvePoints, TiePoints
    from lp.sim.curves import camera_variables

    views, _ = camera_variables(CAMS)
    obs = so.observations({v.name: v for v in views})
    assert sum(isinstance(o, CurvePoints) for o in obs) == 18
    (tie,) = [o for o in obs if isinstance(o, TiePoints)]
    assert tie.n_points == 6 and tie.n == 12  # the two views share 6 of their 7 corners


def test_segments_polyhedron_and_csg():
    poly = polyhedra.PolyhedronVar("cube", model=load_polyhedra(KNOWLEDGE_BASE, ("cube",))["cube"])
    value = poly.value_from(np.eye(3), (-250.0, -250.0, 0.0), (500.0, 500.0, 500.0))
    cams = [Camera(Intrinsics(500, 500, 255.5, 255.5, width=512, height=512),
                   Pose.look_at(C, (0.0, 0.0, 250.0)), n) for C, n in (((1800.0, -2400.0, 1500.0), "a"),
                                                                       ((-2000.0, -2100.0, 1300.0), "b"))]
    clean = segments_with_endpoint_noise(poly, value, cams, 0.0, rng=0)
    V = poly.vertices(value)
    for s in clean:
        c = next(c for c in cams if c.name == s.camera)
        i, j = poly.model.edges[s.edge]
        a, b = c.project(V[i]), c.project(V[j])
        assert line_distance(s.q, a, b).max() < 1e-9
    assert len({(s.camera, s.edge) for s in clean}) == len(clean) >= 12
    noisy = segments_with_endpoint_noise(poly, value, cams, 0.7, rng=5)
    r = np.concatenate([s.q - s.q_true for s in noisy]).ravel()
    lo, hi = std_ratio_band(r.size, 1e-5)  # false-failure probability 1e-5 (χ² band)
    assert lo < r.std(ddof=1) / 0.7 < hi, (r.size, r.std(ddof=1))
    # a CSG box: its visible straight edges, endpoints on the projected lines
    corners, edges, faces = box_geometry()
    segs = segments_with_endpoint_noise(box_part(), None, CAMS, 0.0, rng=0)
    assert len(segs) == 18
    for s in segs:
        c = next(c for c in CAMS if c.name == s.camera)
        Q = c.project(corners)
        assert min(line_distance(s.q, Q[i], Q[j]).max() for i, j, _ in edges) < 1e-9


# --------------------------------------------------------------------------------------------
# lp simulate


PART_TOML = """
title = "box with a boss"

[parts.bracket]
csg = "base | boss"

[parts.bracket.primitives.base]
type = "box"
length = 90.0
width = 60.0
height = 40.0
rotate_deg = [0.0, 0.0, 20.0]
translate = [10.0, 5.0, 0.0]

[parts.bracket.primitives.boss]
type = "cylinder"
radius = 15.0
height = 30.0
translate = [15.0, 5.0, 40.0]
initial = { radius = 15.5, translate = [15.5, 4.5, 40.2] }
fixed = ["height"]    # its base lies in the box's top plane: only Z0 + height is seen
"""

CAMERAS_TOML = """
[cameras.left]
f = 420.0
width = 320
height = 240
center = [260.0, -380.0, 240.0]
look_at = [10.0, 5.0, 25.0]

[cameras.right]
shared_intrinsics = "left"
center = [-200.0, -400.0, 260.0]
look_at = [10.0, 5.0, 25.0]
"""


@pytest.fixture()
def files(tmp_path):
    part = tmp_path / "part.toml"
    cams = tmp_path / "cams.toml"
    part.write_text(PART_TOML)
    cams.write_text(CAMERAS_TOML)
    return part, cams


def test_cli_writes_files_and_adjust_runs(files, tmp_path, capsys):
    part, cams = files
    out = tmp_path / "sim"
    rc = main(["simulate", str(part), str(cams), "--out", str(out), "--vertices", "--seed", "3",
               "--sigma", "0.3", "--quiet"])
    assert rc == 0
    assert (out / "scene.toml").is_file()
    for name in ("left", "right"):
        img = cv2.imread(str(out / "images" / f"{name}.png"), cv2.IMREAD_UNCHANGED)
        assert img.dtype == np.uint8 and img.shape == (H, W) and img.max() > 100
    with open(out / "observations" / "index.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["camera"] for r in rows} == {"left", "right"}
    assert any(r["kind"] == "outline" for r in rows) and any(r["edge"] == "base:top/boss:side" for r in rows)
    for r in rows:
        with open(out / "observations" / r["file"]) as fh:
            data = list(csv.reader(fh))
        assert data[0] == ["u", "v"] and len(data) - 1 == int(r["n"]) > 0
    assert (out / "observations" / "vertex_ties.csv").is_file()
    capsys.readouterr()
    rc = main(["adjust", str(out / "scene.toml"), "--quiet"])
    assert rc == 0, capsys.readouterr().err
    # the same from Python, same seed: the same observation bytes
    res = run_simulate(part, cams, tmp_path / "again", sigma=0.3, vertices=True, images="none", seed=3,
                       progress=False)
    for f in res.observation_files:
        assert f.read_bytes() == (out / "observations" / f.name).read_bytes()


def test_cli_edges_images_deterministic(files, tmp_path):
    part, cams = files
    args = ["--images", "edges", "--blur", "0.7", "--noise", "2", "--clutter", "5", "--seed", "9", "--quiet"]
    assert main(["simulate", str(part), str(cams), "--out", str(tmp_path / "a")] + args) == 0
    assert main(["simulate", str(part), str(cams), "--out", str(tmp_path / "b")] + args) == 0
    for name in ("left", "right"):
        a = (tmp_path / "a" / "images" / f"{name}.png").read_bytes()
        assert a == (tmp_path / "b" / "images" / f"{name}.png").read_bytes()
    assert (tmp_path / "a" / "images" / "left.png").read_bytes() != (tmp_path / "a" / "images" / "right.png").read_bytes()


@pytest.mark.parametrize("edit, where, expect", [
    (("cams", "f = 420.0", "f = -420.0"), "cams.toml", "cameras.left.f: must be positive"),
    (("part", 'type = "cylinder"', 'type = "cylindre"'), "part.toml", "parts.bracket.primitives.boss.type"),
    (("part", 'csg = "base | boss"', 'csg = "base | bos"'), "part.toml", "parts.bracket.csg"),
    (("part", "[parts.", "[partz."), "part.toml", "parts: missing"),
    (("cams", "[cameras.", "[camera."), "cams.toml", "cameras: missing"),
    (("cams", "width = 320", "width = 320\nwidht = 3"), "cams.toml", "cameras.left.widht: unknown key"),
])
def test_cli_bad_input_one_line_exit_2(files, tmp_path, capsys, edit, where, expect):
    part, cams = files
    target = part if edit[0] == "part" else cams
    target.write_text(target.read_text().replace(edit[1], edit[2]))
    rc = main(["simulate", str(part), str(cams), "--out", str(tmp_path / "o"), "--images", "none", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and err.startswith("lp: error: ")
    assert where in err and expect in err, err


@pytest.mark.parametrize("opt, value", [("--spacing", "0"), ("--sigma", "-1"), ("--outliers", "1.5"),
                                        ("--blur", "-2"), ("--clutter", "-1")])
def test_cli_bad_options(files, tmp_path, capsys, opt, value):
    part, cams = files
    rc = main(["simulate", str(part), str(cams), "--out", str(tmp_path / "o"), opt, value, "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and opt in err


def test_cli_missing_file(files, tmp_path, capsys):
    part, _ = files
    rc = main(["simulate", str(part), str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "nope.yaml" in err and "not found" in err


def test_toml_writer_round_trip():
    import tomllib

    doc = {"title": 'a "quoted" title', "cameras": {"left": {"f": 1.0, "width": 3, "free": ["pose"],
                                                             "true_pose": {"rvec": [0.0, 0.1, 0.2]}}},
           "observations": [{"type": "curve_points", "edge": "cube:top/cube:+x"}, {"type": "tie_points"}],
           "solver": {"xtol": 1e-8}}
    assert tomllib.loads(toml_dumps(doc)) == doc
