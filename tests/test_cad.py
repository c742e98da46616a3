"""The CAD bridge (lp.primitives.csg + lp.primitives.cad) on seed 002's Table 11 complex object.

Layout of the Table 11 object (dimensions and the two cylinders' translations from the table, all
rotations 0; the other placements chosen to give a valid, connected solid without tangencies):

- cube 600 × 400 × 200 at (150, 150, 0): x ∈ [−150, 450], y ∈ [−50, 350], z ∈ [0, 200];
- first cylinder r 200, h 200 at (0, 0, 0) (table): flush with the cube's top and bottom, bulging out
  over the cube's (−150, −50) corner (it crosses the −x and −y sides);
- frustum of cone (down r 200, up r 100, h 300) at (0, 0, 200): on top of the cube and of the first
  cylinder, whose top rim is the frustum's base circle;
- hole r 100, h 300 at (0, 0, −50), subtracted: a blind bore from the underside up into the frustum
  (z ∈ [−50, 250]; a bore through all 500 mm would need more than the table's 300);
- second cylinder r 100, h 200 at (200, 200, −200) (table): a boss under the cube.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from lp.camera import Camera, Intrinsics
from lp.sim.curves import stereo_cameras
from lp.sim.cases import table11_part
from lp.primitives.csg import Box, Cylinder, Difference, Frustum, Rotate, Scale, Sphere, Spheroid, Translate, Union
from lp.primitives.solids import BoxVar, CylinderVar, FrustumVar, SphereVar, SpheroidVar, rotation_from_angles

TOL = 1e-6  # mm


@pytest.fixture(scope="module", autouse=True)
def _cad_modules():
    """cadquery and OpenCascade (1-2 s to import) are imported when these tests run, not when pytest
    collects them (docs/testing.md, "Running the tests")."""
    global cq, cad, visibility, BRepAdaptor_Curve, BRepBuilderAPI_MakeVertex, BRepExtrema_DistShapeShape, gp_Pnt
    import cadquery as cq
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
    from OCP.BRepExtrema import BRepExtrema_DistShapeShape
    from OCP.gp import gp_Pnt
    from lp.primitives import cad, visibility


def tilted_part():
    """Intersection curves beyond lines and circles: a box with an upright post crossed by a
    horizontal bar (cylinder ∩ cylinder, two B-spline loops), a cylinder tilted by φ = 30° through the
    top face and into the post (ellipses, a partial cylinder ∩ cylinder), a frustum tilted by ω = 20°
    (plane ∩ cone ellipse), and two spheres on the post (plane ∩ sphere, sphere ∩ sphere circles)."""
    base = Box("base", 400, 300, 100)
    post = Cylinder("post", 80, 250).translate((-100, 0, 0))
    bar = Cylinder("bar", 40, 300).rotate((1, 0, 0), 90).translate((-100, 150, 170))
    tilted = Cylinder("tilted", 50, 200).rotate((30, 0, 0)).translate((100, 60, 40))
    cone = Frustum("cone", 60, 30, 150).rotate((0, 20, 0)).translate((120, -80, 50))
    ball = Sphere("ball", 70).translate((-100, 0, 290))
    ball2 = Sphere("ball2", 50).translate((-100, 0, 380))
    return base | post | bar | tilted | cone | ball | ball2


@pytest.fixture(scope="module")
def t11():
    part = table11_part()
    variables, values = part.variables()
    shape = cad.build_solid(part, values)
    report = cad.identify_edges(part, values, shape=shape)
    return part, variables, values, shape, report


@pytest.fixture(scope="module")
def cams():
    return stereo_cameras([150, 150, 150], 2500.0, 30.0, 1600.0, 1024, 1024)


# --------------------------------------------------------------------------------------------
# independent agreement measure (not the module's own Gauss-Newton)


def _curve_distance(feature, p):
    """Distance of points p to the feature's curve over its t-range: dense sampling + golden section."""
    lo, hi = feature.t_range
    ts = np.linspace(lo, hi, 4001)
    P = feature.curve.points_np(feature.curve_values, ts)
    k = np.argmin(np.linalg.norm(P[None] - p[:, None], axis=2), axis=1)
    a = ts[np.maximum(k - 1, 0)]
    b = ts[np.minimum(k + 1, len(ts) - 1)]
    g = (math.sqrt(5) - 1) / 2
    f = lambda t: np.linalg.norm(feature.curve.points_np(feature.curve_values, t) - p, axis=1)  # noqa: E731
    for _ in range(80):
        c, d = b - g * (b - a), a + g * (b - a)
        left = f(c) < f(d)
        b = np.where(left, d, b)
        a = np.where(left, a, c)
    return f(0.5 * (a + b))


def _edge_distance(edge, points):
    out = []
    for p in points:
        v = BRepBuilderAPI_MakeVertex(gp_Pnt(*p)).Vertex()
        ext = BRepExtrema_DistShapeShape(v, edge)
        out.append(ext.Value())
    return np.array(out)


def _agreement(topo, feature, n=41):
    edge = topo.edges[feature.edge_index - 1]
    a = BRepAdaptor_Curve(edge)
    u = np.linspace(a.FirstParameter(), a.LastParameter(), n)
    occ = np.array([a.Value(x).Coord() for x in u])
    forward = _curve_distance(feature, occ).max()
    back = _edge_distance(edge, feature.points(15)).max()
    return max(forward, back)


def _by_type(report, topo):
    out = {}
    for f in report.features:
        out.setdefault(f.edge_type, []).append(_agreement(topo, f))
    return {k: max(v) for k, v in out.items()}


# --------------------------------------------------------------------------------------------
# CSG tree


def test_csg_leaves_transforms_and_variables():
    leaf = Box("b", 10, 20, 30)
    node = Translate(Rotate(leaf, (10.0, 20.0, 30.0)), (1, 2, 3))
    (pl,) = node.leaves()
    np.testing.assert_allclose(pl.R, rotation_from_angles(10.0, 20.0, 30.0), atol=1e-15)
    np.testing.assert_allclose(pl.t, [1, 2, 3])
    # composition: the parent's transform acts on the child's: p = R_outer (R_inner p + t_inner) + t_outer
    nested = Rotate(Translate(Rotate(Cylinder("c", 1, 2), (0, 0, 1), 90), (5, 0, 0)), (0, 0, 1), 90)
    (c,) = nested.leaves()
    np.testing.assert_allclose(c.t, [0, 5, 0], atol=1e-12)
    np.testing.assert_allclose(c.R @ [1, 0, 0], [-1, 0, 0], atol=1e-12)
    # uniform scale multiplies dimensions and inner translations; non-uniform only on spheres
    (s,) = Scale(Translate(Sphere("s", 2), (1, 0, 0)), 3).leaves()
    assert s.shape == {"radius": 6.0} and np.allclose(s.t, [3, 0, 0])
    (e,) = Scale(Sphere("e", 2), (1, 1, 2)).leaves()
    assert e.kind == "spheroid" and e.shape == {"a": 2.0, "b": 2.0, "c": 4.0}
    with pytest.raises(ValueError, match="non-uniform"):
        Scale(Box("x", 1, 1, 1), (1, 2, 3))
    with pytest.raises(ValueError, match="unique"):
        (Box("x", 1, 1, 1) | Sphere("x", 1)).leaves()
    part = table11_part()
    assert [p.subtracted for p in part.leaves()] == [False, False, False, False, True]
    assert isinstance(part, Difference) and isinstance(part.a, Union)
    variables, values = part.variables()
    assert [type(v) for v in variables.values()] == [BoxVar, CylinderVar, FrustumVar, CylinderVar, CylinderVar]
    R, t, sh = variables["frustum"].split(values[variables["frustum"]])
    assert sh == {"down radius": 200.0, "up radius": 100.0, "height": 300.0} and np.allclose(t, [0, 0, 200])
    v2, vals2 = Spheroid("sp", 3, 3, 5).variables()
    assert isinstance(v2["sp"], SpheroidVar)
    v3, _ = Sphere("ball", 1).variables()
    assert isinstance(v3["ball"], SphereVar)


# --------------------------------------------------------------------------------------------
# Table 11: build, identification, agreement


def test_table11_solid_is_valid_and_connected(t11):
    part, variables, values, shape, report = t11
    assert shape.isValid()
    assert len(shape.Solids()) == 1
    assert len(shape.Faces()) == 13
    # the hole radius is an adjustable value: a 90 mm bore removes π (100² − 90²) 250 mm³ less
    v = values.copy()
    hole = variables["hole"]
    v[hole] = v[hole].copy()
    v[hole][hole.s_off] = 90.0
    dV = cad.build_solid(part, v).Volume() - shape.Volume()
    assert dV == pytest.approx(math.pi * (100**2 - 90**2) * 250.0, rel=1e-9)


def test_table11_every_edge_identified_and_agrees(t11):
    part, variables, values, shape, report = t11
    topo = cad.Topology(shape)
    assert report.n_edges == 25
    assert report.errors == []
    assert len(report.features) == 22
    assert len(report.seams) == 3 and report.degenerated == []  # frustum, hole and cylinder 2 seams
    assert len(report.features) + len(report.seams) == report.n_edges
    types = {}
    for f in report.features:
        types[f.edge_type] = types.get(f.edge_type, 0) + 1
    assert types == {"GeomAbs_Line": 13, "GeomAbs_Circle": 9}
    classes = {type(f.curve).__name__ for f in report.features}
    assert classes == {"PlanePlaneLine", "PlaneCylinderAxialCurve", "PlaneCylinderCurve", "PlaneConeCurve"}
    # the module's own figure and an independent one (golden section on the curve, BRepExtrema on the edge)
    assert max(f.agreement for f in report.features) <= TOL
    worst = _by_type(report, topo)
    print("Table 11 agreement (mm) by edge type:", {k: f"{v:.1e}" for k, v in worst.items()})
    assert all(v <= TOL for v in worst.values())
    # boolean-created edges: the vertical lines where cylinder 1 leaves the cube through its sides
    axial = [f for f in report.features if type(f.curve).__name__ == "PlaneCylinderAxialCurve"]
    assert sorted(f"{f.surfaces[0].owner.name}:{f.surfaces[0].name}" for f in axial) == ["cube:-x", "cube:-y"]
    for f in axial:
        assert f.t_range == pytest.approx((0.0, 200.0), abs=1e-9)
    # the cube top face ∩ the frustum: a plane ∩ cone arc; the cylinder-1/frustum junction: a rim
    top_arcs = [f for f in report.features if f.surfaces[0].owner.name == "cube" and f.surfaces[1].kind == "cone"]
    assert len(top_arcs) == 2
    # every feature's curve variables are the part's variables
    ids = {id(v) for v in variables.values()}
    assert all(id(v) in ids for f in report.features for v in f.curve.vars)


def test_adjusted_values_rebuild_and_reidentify(t11):
    """Adjusted solid values (as a solution would give) override the design: the cube turned by κ = 2°
    and 10 mm longer, the boss moved and thinner, a 90 mm bore; every edge is still identified."""
    part, variables, values, shape, report = t11
    v = values.copy()
    cube, boss, hole = variables["cube"], variables["cylinder2"], variables["hole"]
    v[cube] = BoxVar.value_from(rotation_from_angles(0.0, 0.0, 2.0), [150, 150, 0], 610, 400, 200)
    v[boss] = CylinderVar.value_from([205, 195, -200], [0, 0, 1], 95, 200)
    v[hole] = CylinderVar.value_from([0, 0, -50], [0, 0, 1], 90, 300)
    adjusted = cad.build_solid(part, v)
    rep = cad.identify_edges(part, v, shape=adjusted)
    assert rep.errors == [] and len(rep.features) + len(rep.seams) == rep.n_edges
    worst = _by_type(rep, cad.Topology(adjusted))
    assert all(x <= TOL for x in worst.values())
    assert adjusted.Volume() != pytest.approx(shape.Volume(), rel=1e-3)
    # the features' curves evaluate the adjusted values
    f = next(f for f in rep.features if f.surfaces[1].owner is hole and f.surfaces[0].kind == "plane"
             and f.surfaces[0].owner is hole)
    P = f.points(8)
    assert np.allclose(np.linalg.norm(P[:, :2], axis=1), 90.0)


def test_tilted_part_intersection_curves():
    part = tilted_part()
    shape = cad.build_solid(part)
    report = cad.identify_edges(part, shape=shape)
    topo = cad.Topology(shape)
    assert report.errors == []
    assert len(report.features) + len(report.seams) + len(report.degenerated) == report.n_edges == 35
    types = {f.edge_type for f in report.features}
    assert types == {"GeomAbs_Line", "GeomAbs_Circle", "GeomAbs_Ellipse", "GeomAbs_BSplineCurve"}
    classes = {type(f.curve).__name__ for f in report.features}
    assert {"CylinderCylinderCurve", "PlaneSphereCircle", "SphereSphereCircle", "PlaneConeCurve",
            "PlaneCylinderCurve", "PlanePlaneLine"} <= classes
    worst = _by_type(report, topo)
    print("tilted part agreement (mm) by edge type:", {k: f"{v:.1e}" for k, v in worst.items()})
    assert all(v <= TOL for v in worst.values())
    bars = [f for f in report.features if {s.owner.name for s in f.surfaces} == {"post", "bar"}]
    assert len(bars) == 2 and {f.curve.branch for f in bars} == {1, -1} and all(f.closed for f in bars)


def test_ellipsoid_on_a_box():
    """Plane ∩ ellipsoid (curves.PlaneEllipsoidCurve) against OpenCascade's B-spline edges; a spheroid's
    equator cut shows the message for an OCC approximation coarser than 1e-6 mm."""
    part = Box("b", 100, 100, 50) | Spheroid("e", 40, 30, 70).rotate((10, 20, 30)).translate((0, 0, 50))
    shape = cad.build_solid(part)
    rep = cad.identify_edges(part, shape=shape)
    cuts = [f for f in rep.features if type(f.curve).__name__ == "PlaneEllipsoidCurve"]
    assert len(cuts) == 2 and all(f.edge_type == "GeomAbs_BSplineCurve" for f in cuts)
    worst = max(_agreement(cad.Topology(shape), f) for f in cuts)
    print(f"plane ∩ ellipsoid agreement {worst:.1e} mm")
    assert worst <= TOL
    equator = Box("b", 100, 100, 50) | Spheroid("s", 40, 40, 70).translate((0, 0, 50))
    with pytest.raises(cad.UnsupportedEdge, match=r"GeomAbs_BSplineCurve between faces \d+ and \d+: its curve .* mm "
                                                   r"from OpenCascade's edge"):
        cad.identify_edges(equator)
    assert cad.identify_edges(equator, agreement_tol=1e-4).errors == []


# --------------------------------------------------------------------------------------------
# Hidden-line removal


def test_hlr_projector_matches_lp_camera(t11):
    part, variables, values, shape, report = t11
    cam0 = stereo_cameras([150, 150, 150], 2500.0, 30.0, 1600.0, 1024, 1024)[0]
    intr = Intrinsics(1600.0, 1590.0, 520.0, 500.0, k1=-0.12, k2=0.03, p1=1e-3, p2=-5e-4, width=1024, height=1024)
    cam = Camera(intr, cam0.pose)
    res = cad.hlr(shape, cam)
    f = res.focus
    q2 = [cad.pixels_from_normalized(cam, pl[:, 0] / f, -pl[:, 1] / f) for pl in res.visible_2d]
    # the visible sharp-edge pieces come in the same order in 2D and in 3D; straight pieces (two
    # points) project exactly onto OpenCascade's 2D output, curved ones onto its B-spline
    # approximation of the projected curve (which is why visibility is decided on the 3D pieces)
    lines, curves = [], []
    for pl3, pl2 in zip(res.visible, q2):
        d = visibility.dist_to_polylines(cam.project(pl3), [pl2]).max()
        (lines if len(pl3) == 2 else curves).append(d)
    print(f"HLR 2D vs lp projection: lines {max(lines):.1e} px, curves {max(curves):.2f} px")
    assert len(lines) >= 5 and max(lines) < 1e-6
    assert max(curves) < 1.0


def test_hlr_visibility_front_and_rear(t11, cams):
    part, variables, values, shape, report = t11
    by_name = {}
    for f in report.features:
        names = tuple(sorted(f"{s.owner.name}:{s.name}" for s in f.surfaces))
        by_name[names] = f
    rear = by_name[("cube:+y", "cube:bottom")]   # the back bottom edge of the cube
    front = by_name[("cube:-y", "cube:top")]     # the front top edge
    rays = cad.RayCaster(shape)
    for cam in cams:
        vis = visibility.visible_samples(part, report.features, cam, spacing_px=5.0)
        samples = {fs.feature.edge_index: fs for fs in vis.edges}
        assert len(samples[rear.edge_index].t) == 0 and len(samples[rear.edge_index].t_hidden) > 20
        fr = samples[front.edge_index]
        assert len(fr.t) > 20 and len(fr.t_hidden) == 0
        gaps = np.linalg.norm(np.diff(fr.q, axis=0), axis=1)
        assert np.all(np.abs(gaps - 5.0) < 0.5)
        # one hidden point explicitly: the middle of the rear edge is behind the solid and rejected,
        # and an independent ray cast (IntCurvesFace_ShapeIntersector) agrees
        mid = rear.curve.points_np(rear.curve_values, [0.0])[0]
        assert rays.occluded(cam.pose.C_world, mid[None], 1e-3)[0]
        one = visibility.visible_samples(shape, [cad.EdgeFeature(rear.curve, (-1.0, 1.0), rear.edge_type, rear.surfaces,
                                                          "middle", rear.edge_index, rear.faces, rear.on, 0.0,
                                                          False, rear.curve_values)], cam, spacing_px=0.5)
        assert len(one.edges[0].t) == 0 and len(one.edges[0].t_hidden) > 0
        # every kept sample is free and every rejected one occluded, except HLR's conservative misses
        n_total = n_free_rejected = n_hlr_only = 0
        for fs in vis.edges:
            f = fs.feature
            if len(fs.t):
                P = f.curve.points_np(f.curve_values, fs.t)
                assert not rays.occluded(cam.pose.C_world, P, 1e-2).any()
            n_total += len(fs.t) + len(fs.t_hidden)
            n_free_rejected += fs.n_ray_only
            n_hlr_only += fs.n_hlr_only
        # HLR (with the projector fix) and the exact ray test disagree only at visibility transitions
        assert n_total > 800 and n_free_rejected <= 0.005 * n_total and n_hlr_only <= 0.005 * n_total
        # the frustum shows both of its outlines, matched to its ConeOutline curves
        outl = [o for o in vis.outlines if o.surface.owner.name == "frustum"]
        assert len(outl) == 2 and {o.curve.side for o in outl} == {1, -1}
        for o in outl:
            P = o.curve.points_np([values[variables["frustum"]]], o.t, cam.pose.C_world)
            assert np.max(np.linalg.norm(cam.project(P) - o.q, axis=1)) < 1e-6
        assert variables["frustum"].surface("side") in vis.outline_surfaces()


def test_closed_edges_are_sampled_where_the_spin_of_their_leaf_does_not_move_them(t11, cams):
    """The samples of a closed edge start at its point nearest to the projection centre: spinning a
    leaf about its own axis (which no image observes) re-labels t on its circles by the spin angle but
    leaves the sampled points where they were. Laid from t = 0 they moved by up to half a spacing, and
    lp measure ended up to 5 σ apart from starts that differed only in that spin."""
    part, variables, values, shape, report = t11
    var = variables["frustum"]
    spin = np.radians(2.0)
    x = np.asarray(values[var], float).copy()
    R = x[:9].reshape(3, 3)
    Rz = np.array([[np.cos(spin), -np.sin(spin), 0], [np.sin(spin), np.cos(spin), 0], [0, 0, 1]])
    x[:9] = (R @ Rz).ravel()  # the same frustum, its frame turned 2° about its axis
    spun = values.copy()
    spun[var] = var.check_value(x)
    cam = cams[0]
    checked = 0
    for f in report.features:
        if not f.closed or var not in f.curve.vars:
            continue
        a = visibility.visible_samples(part, [f], cam, spacing_px=8.0, values=values).edges[0]
        b = visibility.visible_samples(part, [f], cam, spacing_px=8.0, values=spun).edges[0]
        if len(a.t) < 10:
            continue
        assert len(a.t) == len(b.t)
        # the image points are the same ones (to a thousandth of a pixel)
        dist = np.linalg.norm(a.q[:, None, :] - b.q[None, :, :], axis=2)
        j = dist.argmin(axis=1)
        assert dist.min(axis=1).max() < 1e-3, (f.label, dist.min(axis=1).max())
        # while the parametrisation did turn: each point's t is shifted by the spin
        dt = np.angle(np.exp(1j * (a.t - b.t[j])))
        assert np.all(np.abs(np.abs(dt) - spin) < 1e-6), f.label
        checked += 1
    assert checked >= 1


def test_samples_where_an_edge_t_range_leaves_its_curve_are_dropped_without_a_warning(t11, cams):
    """A feature's t-range is the B-rep edge's at the values it was identified with (widened by
    lp.image.association.extend_features), and the values move during a measurement: in the "complex
    cluttered" case of tests/test_measure.py a round tilts cylinder1 by 10° (R 189 mm), and the axial
    line where the cube's -x face cuts it ends at s ≈ 210 mm (|cos β| > 1 beyond), inside the range
    (-20.6, 226.6). Those samples have no point: visible() and visible_samples() drop them and keep the
    rest of the edge; they printed "invalid value encountered in sqrt", lost the whole edge in that view
    (the NaN made its arc length NaN) and, under -W error, _plausible swallowed the warning and dropped it."""
    import warnings
    from dataclasses import replace
    from lp.image.association import _plausible
    part, variables, values, shape, report = t11
    cube, cyl = variables["cube"], variables["cylinder1"]
    tilt = np.radians(10.0)
    moved = values.copy()
    moved[cyl] = CylinderVar.value_from(base_center=(0, 0, 0), axis=(np.sin(tilt), 0, np.cos(tilt)),
                                        radius=189.3, height=200.0)
    axial = [f for f in report.features if "axial" in f.curve.name and "cylinder1" in f.curve.name
             and "-x" in f.curve.name]
    assert axial
    cam = cams[0]
    for f in axial:
        g = replace(f, t_range=(-20.6, 226.6), curve_values=[moved[v] for v in f.curve.vars])
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert _plausible(g, cam, moved)
            fs = visibility.visible_samples(shape, [g], cam, spacing_px=5.0).edges[0]
        t = np.concatenate([fs.t, fs.t_hidden])
        assert len(t) > 10 and np.all(np.isfinite(fs.q)) and t.max() < 210.0, (f.curve.name, len(t), t.max())


# --------------------------------------------------------------------------------------------
# Export


def test_step_export_reimports_with_same_volume(t11, tmp_path):
    part, variables, values, shape, report = t11
    path = tmp_path / "table11.step"
    written = cad.export_step(part, values, path)
    back = cq.importers.importStep(str(path)).val()
    assert back.Volume() == pytest.approx(written.Volume(), rel=1e-6)
    assert written.Volume() == pytest.approx(shape.Volume(), rel=1e-12)
    stl = tmp_path / "table11.stl"
    cad.export_stl(part, values, stl)
    assert stl.stat().st_size > 10_000


# --------------------------------------------------------------------------------------------
# Unsupported edges and a user's own cadquery part


def test_unsupported_edge_message_names_the_edge_type():
    # a tilted frustum through an upright cylinder: cone ∩ cylinder has no curve class
    part = Cylinder("c", 30, 100) | Frustum("f", 20, 10, 80).rotate((0, 1, 0), 80).translate((-40, 0, 50))
    with pytest.raises(cad.UnsupportedEdge, match=r"edge \d+ is a GeomAbs_BSplineCurve between faces \d+ and \d+: "
                                                   r"not a supported curve"):
        cad.identify_edges(part)
    rep = cad.identify_edges(part, strict=False)
    assert rep.errors and all("GeomAbs_BSplineCurve" in e for e in rep.errors)
    assert len(rep.features) + len(rep.seams) + len(rep.errors) == rep.n_edges


def test_from_cadquery_plate_with_holes():
    wp = (cq.Workplane().box(100, 60, 20).faces(">Z").workplane().hole(16)
          .faces(">Z").workplane().center(30, 0).cboreHole(8, 14, 5))
    model = cad.from_cadquery(wp, {"length": 100, "width": 60, "bore": 8, "cbore depth": 5, "fillet": 3})
    assert len(model.face_names) == 10 and len(model.surfaces) == 10
    assert model.errors == [] and len(model.features) == 18 and len(model.seams) == 3
    assert max(f.agreement for f in model.features) <= TOL
    assert {f.edge_type for f in model.features} == {"GeomAbs_Line", "GeomAbs_Circle"}
    assert model.dimensions["length"] == ["distance between face1 and face6 (parallel planes)"]
    assert any("radius of" in h for h in model.dimensions["bore"])
    assert any("parallel planes" in h for h in model.dimensions["cbore depth"])
    assert model.unmatched == ["fillet"]
    with pytest.raises(cad.UnsupportedFace, match="GeomAbs_Torus"):
        cad.from_cadquery(cq.Workplane().cylinder(20, 10).edges(">Z").fillet(2))
    crossing = cq.Solid.makeCylinder(30, 100).fuse(cq.Solid.makeCone(20, 10, 80, cq.Vector(-40, 0, 50),
                                                                      cq.Vector(1, 0, 0.2)))
    with pytest.raises(cad.UnsupportedEdge, match=r"edge \d+ is a GeomAbs_BSplineCurve between faces \d+ and \d+"):
        cad.from_cadquery(crossing)
