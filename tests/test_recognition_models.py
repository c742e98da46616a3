"""lp.recognition.models: CAD-based and sensor-based models (seed 001 §3), their JSON file and the
visibility of model points, on shapes with known edges."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from lp.errors import InputError
from lp.recognition.data import Boundaries3D, Features, Vertex
from lp.recognition.models import (load_any, load_model, model_from_part, model_from_shape, model_from_step,
                                   model_from_stereo, save_model, visible, Visibility)

FIXTURES = Path(__file__).resolve().parent.parent / "fixtures"
A, B, C = 80.0, 60.0, 40.0   # cadquery's box is centred on the origin


def _corners():
    return np.array([[x, y, z] for x in (-A / 2, A / 2) for y in (-B / 2, B / 2) for z in (-C / 2, C / 2)])


@pytest.fixture(scope="module")
def cq():
    """cadquery, imported in the tests and not at collection (tests/conftest.py)."""
    import cadquery
    return cadquery


@pytest.fixture(scope="module")
def box_model(cq):
    return model_from_shape(cq.Workplane().box(A, B, C), "box", spacing=2.0)


@pytest.fixture(scope="module")
def bore_model(cq):
    return model_from_shape(cq.Workplane().box(A, B, C).faces(">Z").workplane().hole(20.0), "bore", spacing=2.0)


def test_box_vertices(box_model):
    vs = box_model.features.vertices
    assert len(vs) == 24 and box_model.features.arcs == []
    corners = _corners()
    hits = []
    for v in vs:
        d = np.linalg.norm(corners - v.p, axis=1)
        assert d.min() < 1e-9
        hits.append(int(np.argmin(d)))
        assert abs(math.degrees(v.angle) - 90.0) < 1e-9
        for u in (v.u1, v.u2):   # pointing away from the corner, along an edge: into the box's extent
            assert abs(np.abs(u).max() - 1.0) < 1e-12
            q = v.p + 10.0 * u
            assert np.all(np.abs(q) <= [A / 2 + 1e-9, B / 2 + 1e-9, C / 2 + 1e-9])
    assert np.bincount(hits, minlength=8).tolist() == [3] * 8


def test_box_points_and_normals(box_model):
    m = box_model
    assert len(set(m.edge.tolist())) == 12
    assert len(m.points) == 4 * (A + B + C) / 2.0      # 40 + 30 + 20 points on each of 4 edges per axis
    for e in set(m.edge.tolist()):
        p = m.points[m.edge == e]
        steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
        assert np.allclose(steps, 2.0, atol=1e-9)
    n = m.normals
    assert np.all(np.isfinite(n))
    # outward: each normal is a coordinate axis pointing to the side of the box the point is on
    for p, (n1, n2) in zip(m.points, n):
        for nn in (n1, n2):
            k = int(np.argmax(np.abs(nn)))
            assert abs(abs(nn[k]) - 1.0) < 1e-12
            assert abs(p[k] - np.sign(nn[k]) * [A / 2, B / 2, C / 2][k]) < 1e-9
        assert abs(n1 @ n2) < 1e-12


def test_bore_gives_two_full_circles_and_no_seam(bore_model):
    m = bore_model
    arcs = m.features.arcs
    assert len(arcs) == 2 and all(a.full for a in arcs)
    assert all(abs(a.radius - 10.0) < 1e-9 for a in arcs)
    assert sorted(round(float(a.center[2]), 9) for a in arcs) == [-20.0, 20.0]
    assert all(np.allclose(a.center[:2], 0.0, atol=1e-9) for a in arcs)
    assert len(m.features.vertices) == 24           # the bore adds no vertex
    assert len(set(m.edge.tolist())) == 14          # 12 box edges + 2 circles: the seam is not an edge
    on_bore = np.abs(np.linalg.norm(m.points[:, :2], axis=1) - 10.0) < 1e-9
    assert on_bore.sum() == 2 * round(2 * math.pi * 10 / 2.0)
    # the cylinder's outward normal points to the axis; the plane's is ±z
    for p, (n1, n2) in zip(m.points[on_bore], m.normals[on_bore]):
        radial = np.array([p[0], p[1], 0.0]) / 10.0
        cyl, pla = (n1, n2) if abs(n1[2]) < 0.5 else (n2, n1)
        assert np.allclose(cyl, -radial, atol=1e-9)
        assert np.allclose(pla, [0, 0, np.sign(p[2])], atol=1e-12)


def test_tangent_continuous_edges_are_not_features(cq):
    shape = cq.Workplane().box(A, B, C).edges("|Z").fillet(5.0)
    m = model_from_shape(shape, "rounded")
    # the 8 edges where the fillets meet the sides are left out; the 8 quarter circles at top and
    # bottom are arcs (two ends each); no corner is left: lines and arcs meet tangentially
    assert len(m.features.vertices) == 0
    arcs = m.features.arcs
    assert len(arcs) == 16 and all(abs(a.radius - 5.0) < 1e-9 and not a.full for a in arcs)
    assert len(set(m.edge.tolist())) == 8 + 8
    for a in arcs:   # tangent into the arc, normal = unit(tangent x (center - p))
        assert abs(a.tangent @ (a.p - a.center)) < 1e-9
        assert np.allclose(a.normal, np.cross(a.tangent, a.center - a.p) / 5.0, atol=1e-9)


def test_visible_from_above_hides_the_bottom(box_model):
    m = box_model
    z = m.points[:, 2]
    mask = visible(m, np.eye(3), np.zeros(3), [[0.0, 0.0, 500.0]])
    top = np.abs(z - C / 2) < 1e-9
    assert mask[top].all()
    assert not mask[~top].any()        # bottom edges hidden; vertical edges seen edge-on: hidden
    # from above and in front (-y): the front vertical edges and the front bottom edge appear
    mask2 = visible(m, np.eye(3), np.zeros(3), [[-10.0, -600.0, 500.0], [10.0, -600.0, 500.0]])
    front_bottom = (np.abs(z + C / 2) < 1e-9) & (np.abs(m.points[:, 1] + B / 2) < 1e-9)
    back_bottom = (np.abs(z + C / 2) < 1e-9) & (np.abs(m.points[:, 1] - B / 2) < 1e-9)
    assert mask2[top].all() and mask2[front_bottom].all() and not mask2[back_bottom].any()
    # all viewpoints: a point seen by one camera only is not visible
    mask3 = visible(m, np.eye(3), np.zeros(3), [[0.0, 0.0, 500.0], [0.0, 0.0, -500.0]])
    assert not mask3.any()
    # a moved model: turned upside down (half turn about x), the former bottom faces up
    Rx = np.diag([1.0, -1.0, -1.0])
    mask4 = visible(m, Rx, [0.0, 0.0, 100.0], [[0.0, 0.0, 500.0]])
    assert mask4[np.abs(z + C / 2) < 1e-9].all() and not mask4[top].any()
    assert visible(m, np.eye(3), np.zeros(3), np.zeros((0, 3))).all()


def test_visibility_in_the_model_frame_agrees_with_visible(box_model, cq):
    """Visibility (the test made in the model frame, tables once) gives visible's answer at 200
    random poses and viewpoint pairs (generic: no face within round-off of edge-on), and the cases
    above (edge-on faces at the identity pose, no viewpoint); another model is refused."""
    from lp.rotations import exp_so3

    m = box_model
    vis = Visibility(m)
    rng = np.random.default_rng(4)
    for _ in range(200):
        R, t = exp_so3(rng.normal(size=3)), rng.normal(size=3) * 50
        V = rng.normal(size=(2, 3)) * 400
        assert np.array_equal(vis(m, R, t, V), visible(m, R, t, V))
    for V in ([[0.0, 0.0, 500.0]], [[-10.0, -600.0, 500.0], [10.0, -600.0, 500.0]], np.zeros((0, 3))):
        assert np.array_equal(vis(m, np.eye(3), np.zeros(3), V), visible(m, np.eye(3), np.zeros(3), V))
    other = model_from_shape(cq.Workplane().box(10, 10, 10), "other")
    with pytest.raises(ValueError):
        vis(other, np.eye(3), np.zeros(3), [[0.0, 0.0, 500.0]])


def test_save_load_round_trip(tmp_path, box_model, bore_model):
    for m in (box_model, bore_model):
        p = tmp_path / f"{m.name}.json"
        save_model(m, p)
        m2 = load_model(p)
        assert m2.name == m.name and m2.spacing == m.spacing and m2.source == m.source
        assert np.array_equal(m2.points, m.points) and np.array_equal(m2.edge, m.edge)
        assert np.array_equal(np.isnan(m2.normals), np.isnan(m.normals))
        assert np.array_equal(np.nan_to_num(m2.normals), np.nan_to_num(m.normals))
        assert len(m2.features.vertices) == len(m.features.vertices)
        for a, b in zip(m.features.vertices, m2.features.vertices):
            assert np.array_equal(a.p, b.p) and np.allclose(a.u1, b.u1, atol=1e-15) and a.sources == b.sources
        for a, b in zip(m.features.arcs, m2.features.arcs):
            assert np.array_equal(a.center, b.center) and a.radius == b.radius and a.full == b.full
        assert load_any(p).name == m.name


def test_stereo_model_round_trip_keeps_nan_rows(tmp_path):
    seg = np.column_stack([np.linspace(0, 50, 26), np.zeros(26), np.zeros(26)])
    b = Boundaries3D([seg], ["straight"], viewpoints=[[0.0, -400.0, 400.0], [100.0, -400.0, 400.0]])
    m = model_from_stereo(b, "obs", features=Features())
    save_model(m, tmp_path / "m.json")
    m2 = load_model(tmp_path / "m.json")
    assert np.isnan(m2.normals[:, 1]).all() and np.isfinite(m2.normals[:, 0]).all()


def _write(tmp_path, doc, name="bad.json"):
    p = tmp_path / name
    p.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return p


def test_bad_model_files(tmp_path, box_model):
    good = tmp_path / "good.json"
    save_model(box_model, good)
    doc = json.loads(good.read_text())
    cases = [
        ("{not json", "line 1"),
        (json.dumps([1, 2]), "not a model file"),
        ({**doc, "format": "something"}, "format"),
        ({**doc, "version": 7}, "version"),
        ({k: v for k, v in doc.items() if k != "points"}, "points: missing"),
        ({**doc, "points": [[1, 2]] * len(doc["points"])}, "points: must have shape"),
        ({**doc, "points": doc["points"][:-1]}, "differ"),
        ({**doc, "spacing": -1}, "spacing"),
        ({**doc, "edge": ["a"] * len(doc["edge"])}, "edge"),
        ({**doc, "vertices": [{"p": [0, 0, 0], "u1": [2, 0, 0], "u2": [0, 1, 0]}]}, "vertices[0].u1: must be a unit vector"),
        ({**doc, "arcs": [{"p": [0, 0, 0], "tangent": [1, 0, 0], "center": [0, 1, 0], "normal": [0, 0, 1]}]},
         "arcs[0].radius: missing"),
        ({**doc, "points": [], "normals": [], "edge": []}, "points: empty"),
    ]
    for k, (content, words) in enumerate(cases):
        p = _write(tmp_path, content, f"bad{k}.json")
        with pytest.raises(InputError) as e:
            load_model(p)
        assert str(p) in str(e.value) and words in str(e.value), (k, str(e.value))
    with pytest.raises(InputError, match="no such file"):
        load_model(tmp_path / "missing.json")
    with pytest.raises(InputError, match="unknown model file type"):
        load_any(_write(tmp_path, "x", "model.txt"))


def test_model_from_part_cube():
    path = FIXTURES / "cube.toml"
    m = model_from_part(path, spacing=50.0)
    assert m.reference == {"file": str(path), "part": "block"} and m.name == "block"
    # the design cube: 1000 mm, centre of its bottom face at the origin (not its `initial` values)
    corners = np.array([[x, y, z] for x in (-500.0, 500.0) for y in (-500.0, 500.0) for z in (0.0, 1000.0)])
    assert len(m.features.vertices) == 24
    for v in m.features.vertices:
        assert np.linalg.norm(corners - v.p, axis=1).min() < 1e-6
        assert abs(math.degrees(v.angle) - 90.0) < 1e-9
    assert len(m.points) == 12 * 20
    assert load_any(path, spacing=50.0).reference == m.reference
    with pytest.raises(InputError, match="parts.nope"):
        model_from_part(path, "nope")


def test_model_from_step(tmp_path, bore_model, cq):
    shape = cq.Workplane().box(A, B, C).faces(">Z").workplane().hole(20.0)
    p = tmp_path / "bore.step"
    cq.exporters.export(shape, str(p))
    m = model_from_step(p)
    assert m.name == "bore"
    assert len(m.features.vertices) == 24 and len(m.features.arcs) == 2
    assert len(m.points) == len(bore_model.points)
    assert np.allclose(np.sort(m.points, axis=0), np.sort(bore_model.points, axis=0), atol=1e-6)
    assert load_any(p, name="x").name == "x"
    with pytest.raises(InputError):
        model_from_step(_write(tmp_path, "ISO-10303-21; garbage", "bad.step"))


def test_model_from_stereo_points_normals_and_frame():
    seg0 = np.column_stack([np.linspace(0, 40, 81), np.zeros(81), np.zeros(81)])            # 40 mm
    seg1 = np.column_stack([np.full(61, 40.0), np.linspace(0, 30, 61), np.zeros(61)])       # 30 mm
    V = np.array([[-60.0, -500.0, 500.0], [60.0, -500.0, 500.0]])
    b = Boundaries3D([seg0, seg1], ["straight", "straight"], joints=[(0, 1, 1, 0)], viewpoints=V, source="obs")
    m = model_from_stereo(b, "L", spacing=2.0)
    assert len(m.points) == 20 + 15 and m.edge.tolist() == [0] * 20 + [1] * 15
    assert np.allclose(m.points[:20, 0], np.arange(1.0, 40.0, 2.0))
    want = (V.mean(axis=0) - m.points) / np.linalg.norm(V.mean(axis=0) - m.points, axis=1)[:, None]
    assert np.allclose(m.normals[:, 0], want) and np.isnan(m.normals[:, 1]).all()
    assert len(m.features.vertices) == 1
    assert np.linalg.norm(m.features.vertices[0].p - [40.0, 0.0, 0.0]) < 1e-9
    assert visible(m, np.eye(3), np.zeros(3), V).all()
    assert not visible(m, np.eye(3), np.zeros(3), [[0.0, 500.0, -500.0]]).any()   # from behind
    # with a model frame: T_world_model = (R, t); the model placed back at (R, t) is the observation
    c, s = math.cos(0.7), math.sin(0.7)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    t = np.array([10.0, 20.0, 30.0])
    mf = model_from_stereo(b, "L", spacing=2.0, frame=(R, t))
    assert np.allclose(mf.points @ R.T + t, m.points, atol=1e-12)
    assert np.allclose(mf.normals[:, 0] @ R.T, m.normals[:, 0], atol=1e-12)
    v, vf = m.features.vertices[0], mf.features.vertices[0]
    assert np.allclose(R @ vf.p + t, v.p) and np.allclose(R @ vf.u1, v.u1)
    assert visible(mf, R, t, V).all()
    # no viewpoints: both rows NaN, always observable
    m0 = model_from_stereo(Boundaries3D([seg0], ["straight"]), "n", features=Features([Vertex(np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))]))
    assert np.isnan(m0.normals).all() and visible(m0, np.eye(3), np.zeros(3), V).all()


def test_sheet_edges_have_one_normal(cq):
    face = cq.Face.makePlane(40.0, 30.0)        # a rectangle in z = 0, normal +z, edges of one face
    m = model_from_shape(face, "sheet", spacing=5.0)
    assert len(m.features.vertices) == 4
    assert all(abs(math.degrees(v.angle) - 90.0) < 1e-9 for v in m.features.vertices)
    assert np.isnan(m.normals[:, 1]).all()
    assert np.allclose(np.abs(m.normals[:, 0, 2]), 1.0)
    # observable from the side its normal faces only
    up = m.normals[0, 0, 2] > 0
    seen = visible(m, np.eye(3), np.zeros(3), [[0.0, 0.0, 100.0 if up else -100.0]])
    assert seen.all()
    assert not visible(m, np.eye(3), np.zeros(3), [[0.0, 0.0, -100.0 if up else 100.0]]).any()


def test_visible_from_the_stereo_rig_needs_both_cameras(cq):
    from lp.recognition.scenes import stereo_rig
    left, right = stereo_rig()
    V = np.array([left.pose.C_world, right.pose.C_world]).reshape(2, 3)
    box = model_from_shape(cq.Workplane().box(A, B, C), "box", spacing=2.0)
    m_at = (np.eye(3), np.array([0.0, 0.0, C / 2]))   # standing on the ground z = 0
    mask = visible(box, *m_at, V)
    p = box.points + m_at[1]
    top = np.abs(p[:, 2] - C) < 1e-9
    bottom = np.abs(p[:, 2]) < 1e-9
    front, back = np.abs(p[:, 1] + B / 2) < 1e-9, np.abs(p[:, 1] - B / 2) < 1e-9
    side = np.abs(np.abs(p[:, 0]) - A / 2) < 1e-9
    vertical = ~top & ~bottom
    assert mask[top].all() and mask[front & bottom].all() and mask[front & vertical].all()
    assert not mask[back & ~top].any()
    # the left and right faces are each seen by one camera only (the cameras are 60 mm off the
    # middle, the box 40 mm): their bottom edges are not visible to the pair, but to one camera each
    assert not mask[side & bottom & ~front].any()
    for cam, sign in ((V[0], -1.0), (V[1], 1.0)):
        one = visible(box, *m_at, cam[None])
        assert one[side & bottom & ~front & (np.sign(p[:, 0]) == sign)].all()


def test_data_and_model_vertices_agree_on_a_box(cq):
    # the same box as data (its 12 edges sampled, the face loops as joints) and as a CAD model: every
    # data vertex has a model vertex at the same place with the same pair of away-pointing tangents
    from test_recognition_features import box_boundaries
    from lp.recognition.features import extract_features
    _, _, segs, joints = box_boundaries((A, B, C))
    data = extract_features(Boundaries3D(segs, ["straight"] * 12, joints)).vertices
    model = model_from_shape(cq.Workplane().box(A, B, C, centered=False), "box").features.vertices
    assert len(data) == len(model) == 24
    used = set()
    for d in data:
        hit = [k for k, m in enumerate(model) if np.linalg.norm(m.p - d.p) < 1e-6 and (
            (np.allclose(m.u1, d.u1, atol=1e-9) and np.allclose(m.u2, d.u2, atol=1e-9))
            or (np.allclose(m.u1, d.u2, atol=1e-9) and np.allclose(m.u2, d.u1, atol=1e-9)))]
        assert len(hit) == 1
        used.add(hit[0])
    assert len(used) == 24
