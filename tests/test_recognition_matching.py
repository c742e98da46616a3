"""lp.recognition.matching: candidate transforms, fine adjustment, ranking (seed 001 §4).

Models and scenes are built here with numpy alone (prisms from a 2D profile, a circle on a top
face), so the tests do not depend on the stereo, features or models modules: the data points are the
model's visible edge points moved by a known pose (plus noise), one segment per visible edge; the data
features are the model's features moved by the same pose. Every random draw uses a fixed seed, so
the tests are deterministic.
"""
from __future__ import annotations

import numpy as np
import pytest

from lp.recognition.data import Arc, Boundaries3D, Features, Model, Vertex
from lp.recognition.matching import (Instance, MatchOptions, candidate_transforms, recognize, refine,
                                     rigid_fit)

SPACING = 2.0
#: two projection centres above and in front of the scene (a stereo pair looking down)
VIEWPOINTS = np.array([[-60.0, -420.0, 420.0], [60.0, -420.0, 420.0]])


def rot(axis, angle_deg):
    """Rotation of ``angle_deg`` about ``axis`` (Rodrigues)."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    th = np.radians(angle_deg)
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def angle_deg(R1, R2):
    return float(np.degrees(np.arccos(np.clip((np.trace(R1.T @ R2) - 1) / 2, -1, 1))))


def _edge_points(a, b):
    L = np.linalg.norm(b - a)
    n = max(1, int(round(L / SPACING)))
    s = (np.arange(n) + 0.5) / n
    return a + s[:, None] * (b - a)


def prism(name, profile, height, circles=()):
    """A prism model: the CCW polygon ``profile`` (n, 2) extruded from z = 0 to ``height``, plus
    through holes ``circles`` ((cx, cy, r), ...): edge points, face normals, 6 n vertices (3 per
    corner), one full arc per hole rim."""
    xy = np.asarray(profile, float)
    n = len(xy)
    bot = np.c_[xy, np.zeros(n)]
    top = np.c_[xy, np.full(n, float(height))]
    side = []
    for i in range(n):
        d = xy[(i + 1) % n] - xy[i]
        side.append(np.array([d[1], -d[0], 0.0]) / np.linalg.norm(d))
    down, up = np.array([0, 0, -1.0]), np.array([0, 0, 1.0])
    edges = []          # (a, b, n1, n2)
    for i in range(n):
        j = (i + 1) % n
        edges.append((bot[i], bot[j], down, side[i]))                 # bottom edge i
    for i in range(n):
        j = (i + 1) % n
        edges.append((top[i], top[j], up, side[i]))                   # top edge i
    for i in range(n):
        edges.append((bot[i], top[i], side[i - 1], side[i]))          # vertical edge i
    pts, nrm, eid = [], [], []
    for e, (a, b, n1, n2) in enumerate(edges):
        p = _edge_points(a, b)
        pts.append(p)
        nrm.append(np.broadcast_to(np.stack([n1, n2]), (len(p), 2, 3)))
        eid.append(np.full(len(p), e))
    verts = []

    def u(a, b):
        return (b - a) / np.linalg.norm(b - a)
    for i in range(n):
        ip, im = (i + 1) % n, (i - 1) % n
        eb, ebm, et, etm, ev = i, im, n + i, n + im, 2 * n + i
        for c, nxt, prv, other, e_n, e_p in ((bot[i], bot[ip], bot[im], top[i], eb, ebm),
                                             (top[i], top[ip], top[im], bot[i], et, etm)):
            un, upv, uo = u(c, nxt), u(c, prv), u(c, other)
            verts.append(Vertex(c, un, upv, (e_n, e_p)))
            verts.append(Vertex(c, un, uo, (e_n, ev)))
            verts.append(Vertex(c, upv, uo, (e_p, ev)))
    arcs = []
    e = len(edges)
    for cx, cy, r in circles:
        m = max(8, int(round(2 * np.pi * r / SPACING)))
        th = 2 * np.pi * (np.arange(m) + 0.5) / m
        for z, nz in ((float(height), up), (0.0, down)):
            p = np.c_[cx + r * np.cos(th), cy + r * np.sin(th), np.full(m, z)]
            wall = np.c_[-np.cos(th), -np.sin(th), np.zeros(m)]        # the hole wall faces its axis
            pts.append(p)
            nrm.append(np.stack([np.broadcast_to(nz, (m, 3)), wall], axis=1))
            eid.append(np.full(m, e))
            c = np.array([cx, cy, z])
            p0 = c + np.array([r, 0, 0])
            tan = np.array([0, 1.0, 0])
            arcs.append(Arc(p0, tan, c, np.cross(tan, c - p0) / r, float(r), True, e))
            e += 1
    return Model(name, Features(verts, arcs), np.concatenate(pts), np.concatenate(nrm),
                 np.concatenate(eid), SPACING)


def tetrahedron(name="tetra", a=50.0):
    """A regular tetrahedron of edge ``a``: 6 edges, 12 vertices, all of 60°."""
    c = np.array([[0, 0, 0], [a, 0, 0], [a / 2, a * np.sqrt(3) / 2, 0],
                  [a / 2, a * np.sqrt(3) / 6, a * np.sqrt(2 / 3)]])
    mid = c.mean(axis=0)
    faces = [(0, 1, 2), (0, 1, 3), (1, 2, 3), (0, 2, 3)]
    fn = []
    for f in faces:
        n = np.cross(c[f[1]] - c[f[0]], c[f[2]] - c[f[0]])
        n /= np.linalg.norm(n)
        fn.append(n if n @ (c[f[0]] - mid) > 0 else -n)
    edges = [(i, j) for i in range(4) for j in range(i + 1, 4)]
    pts, nrm, eid, verts = [], [], [], []
    for e, (i, j) in enumerate(edges):
        p = _edge_points(c[i], c[j])
        two = [fn[k] for k, f in enumerate(faces) if i in f and j in f]
        pts.append(p)
        nrm.append(np.broadcast_to(np.stack(two), (len(p), 2, 3)))
        eid.append(np.full(len(p), e))
    for v in range(4):
        mine = [(e, (j if i == v else i)) for e, (i, j) in enumerate(edges) if v in (i, j)]
        for x in range(3):
            for y in range(x + 1, 3):
                (ea, a_), (eb, b_) = mine[x], mine[y]
                ua = (c[a_] - c[v]) / np.linalg.norm(c[a_] - c[v])
                ub = (c[b_] - c[v]) / np.linalg.norm(c[b_] - c[v])
                verts.append(Vertex(c[v], ua, ub, (ea, eb)))
    return Model(name, Features(verts, []), np.concatenate(pts), np.concatenate(nrm),
                 np.concatenate(eid), SPACING)


def box(name="box", a=60.0, b=40.0, h=30.0):
    return prism(name, [(0, 0), (a, 0), (a, b), (0, b)], h)


def l_block(name="L"):
    return prism(name, [(0, 0), (70, 0), (70, 25), (30, 25), (30, 50), (0, 50)], 20.0)


def plate_with_hole(name="plate"):
    return prism(name, [(0, 0), (60, 0), (60, 45), (0, 45)], 12.0, circles=[(40.0, 25.0, 9.0)])


def visible_points(model, R, t):
    pw = model.points @ R.T + t
    nw = model.normals @ R.T
    ok = np.ones(len(pw), bool)
    for C in VIEWPOINTS:
        v = C - pw
        ok &= np.any(np.einsum("pmi,pi->pm", nw, v) > 0, axis=1)
    return pw, ok


def small_rotation(rng, sigma_deg):
    return rot(rng.normal(size=3), abs(rng.normal()) * sigma_deg)


def render(placements, rng, noise=0.0, feature_noise=0.0, clutter=0, clutter_vertices=0):
    """(Boundaries3D, Features, truth): one segment per visible model edge, data features from the
    visible model features, ``clutter`` random segments (lines and arcs) with their own vertices."""
    segs, kinds, verts, arcs, truth = [], [], [], [], []
    for model, R, t in placements:
        pw, ok = visible_points(model, R, t)
        edge_vis = {}
        for e in np.unique(model.edge):
            sel = (model.edge == e) & ok
            edge_vis[e] = bool(np.all(ok[model.edge == e]))
            if sel.sum() >= 2:
                segs.append(pw[sel] + noise * rng.normal(size=(sel.sum(), 3)))
                kinds.append("straight")
        for v in model.features.vertices:
            if edge_vis[v.sources[0]] and edge_vis[v.sources[1]]:
                Q = small_rotation(rng, feature_noise) if feature_noise else np.eye(3)
                Q2 = small_rotation(rng, feature_noise) if feature_noise else np.eye(3)
                verts.append(Vertex(R @ v.p + t + feature_noise * 0.2 * rng.normal(size=3),
                                    Q @ R @ v.u1, Q2 @ R @ v.u2))
        for a in model.features.arcs:
            if edge_vis[a.source]:
                arcs.append(Arc(R @ a.p + t, R @ a.tangent, R @ a.center + t, R @ a.normal, a.radius,
                                a.full))
        truth.append((model.name, R, t))
    for k in range(clutter):
        c = rng.uniform([-150, -150, 0], [150, 150, 40])
        if k % 3 == 2:
            r = rng.uniform(5, 30)
            th = np.linspace(0, rng.uniform(1, 5), 30)
            Q = rot(rng.normal(size=3), rng.uniform(0, 180))
            p = c + (np.c_[r * np.cos(th), r * np.sin(th), np.zeros_like(th)]) @ Q.T
            segs.append(p)
            kinds.append("convex")
            arcs.append(Arc(p[0], (p[1] - p[0]) / np.linalg.norm(p[1] - p[0]), c, Q[:, 2], r, False))
        else:
            d = rng.normal(size=3)
            d /= np.linalg.norm(d)
            L = rng.uniform(15, 60)
            segs.append(c + np.arange(0, L, SPACING)[:, None] * d)
            kinds.append("straight")
    lines = [s for s, k in zip(segs[-clutter:], kinds[-clutter:]) if k == "straight"] if clutter else []
    for k in range(min(clutter_vertices, len(lines) - 1)):
        a, b = lines[k], lines[k + 1]
        verts.append(Vertex(a[0], (a[1] - a[0]) / np.linalg.norm(a[1] - a[0]),
                            (b[1] - b[0]) / np.linalg.norm(b[1] - b[0])))
    data = Boundaries3D(segs, kinds, viewpoints=VIEWPOINTS)
    return data, Features(verts, arcs), truth


def matches_truth(inst, truth, ang_tol, dist_tol):
    for name, R, t in truth:
        if name == inst.model and angle_deg(R, inst.R_world_model) <= ang_tol \
                and np.linalg.norm(t - inst.t_world_model) <= dist_tol:
            return True
    return False


# --------------------------------------------------------------------------- eq. 4


def test_rigid_fit_exact_and_reflection_guard():
    rng = np.random.default_rng(1)
    p = rng.normal(size=(20, 3)) * 30
    R = rot([1, 2, 3], 40)
    t = np.array([5.0, -7.0, 11.0])
    Rf, tf = rigid_fit(p, p @ R.T + t)
    assert np.abs(Rf - R).max() < 1e-12 and np.abs(tf - t).max() < 1e-10
    # mirrored data: the best orthogonal map is a reflection; the guard returns a proper rotation
    Rm, _ = rigid_fit(p, p * np.array([1, 1, -1]))
    assert abs(np.linalg.det(Rm) - 1) < 1e-12
    # points on one line fix no rotation about it
    assert rigid_fit(np.outer(np.arange(5.0), [1, 0, 0]), np.outer(np.arange(5.0), [0, 1, 0])) is None
    assert rigid_fit(p[:2], p[:2]) is None


# --------------------------------------------------------------------------- §4.1 candidates


def test_candidate_recovered_exactly_from_vertices():
    model = box()
    R = rot([0.3, -0.5, 1.0], 37.0)
    t = np.array([12.0, -40.0, 5.0])
    data = Features([Vertex(R @ v.p + t, R @ v.u2, R @ v.u1) for v in model.features.vertices])
    cands = candidate_transforms(model.features, data)
    # every model vertex pairs with all 24 data vertices (all angles are 90°), twice
    assert len(cands) == 24 * 24 * 2
    for i in range(24):
        errs = [max(np.abs(Rc - R).max(), np.abs(tc - t).max()) for Rc, tc, s in cands
                if s == ("vertex", i, i)]
        assert len(errs) == 2 and min(errs) < 1e-9   # the data branches were swapped: one of two fits


def test_angle_test_eq1():
    x, y = np.eye(3)[0], np.eye(3)[1]
    model = Features([Vertex(np.zeros(3), x, y)])                      # 90°
    for data_deg, expected in ((60.0, 0), (95.0, 2), (99.5, 2), (100.5, 0), (79.5, 0)):
        u2 = np.array([np.cos(np.radians(data_deg)), np.sin(np.radians(data_deg)), 0.0])
        cands = candidate_transforms(model, Features([Vertex(np.ones(3), x, u2)]),
                                     MatchOptions(angle_tol_deg=10.0))
        assert len(cands) == expected, data_deg
    # a straight vertex (180°) gives no frame
    assert candidate_transforms(Features([Vertex(np.zeros(3), x, -x)]),
                                Features([Vertex(np.zeros(3), x, -x)])) == []


def test_candidate_from_full_circle_spins():
    model = plate_with_hole()
    R = rot([1.0, 1.0, 0.2], 25.0)
    t = np.array([-20.0, 10.0, 3.0])
    a = model.features.arcs[0]
    spin = rot(a.normal, 50.0)                  # the data circle's end point is elsewhere on it
    p = a.center + spin @ (a.p - a.center)
    data = Features(arcs=[Arc(R @ p + t, R @ spin @ a.tangent, R @ a.center + t, R @ a.normal, 9.2,
                              True)])
    opt = MatchOptions(spin_steps=36)
    cands = [c for c in candidate_transforms(model.features, data, opt) if c[2] == ("arc", 0, 0)]
    assert len(cands) == 2 * 36
    errs = [max(np.abs(Rc - R).max(), np.abs(tc - t).max()) for Rc, tc, _ in cands]
    assert min(errs) < 1e-9                     # 50° is a multiple of 360/36
    # the radius test
    far = Features(arcs=[Arc(data.arcs[0].p, data.arcs[0].tangent, data.arcs[0].center,
                             data.arcs[0].normal, 11.0, True)])
    assert [c for c in candidate_transforms(model.features, far, opt) if c[2][0] == "arc"] == []


# --------------------------------------------------------------------------- §4.2 fine adjustment


@pytest.mark.parametrize("make", [box, l_block, plate_with_hole])
def test_refine_converges_noise_free(make):
    model = make()
    rng = np.random.default_rng(7)
    R = rot([0.2, 0.1, 1.0], 70.0)
    t = np.array([10.0, 20.0, 0.0])
    data, _, _ = render([(model, R, t)], rng)
    for trial in range(3):
        R0 = rot(rng.normal(size=3), 5.0) @ R
        d = rng.normal(size=3)
        t0 = t + 5.0 * d / np.linalg.norm(d)
        seed = model.features.vertices[3].p
        inst = refine(model, data, R0, t0, seed, MatchOptions())
        assert isinstance(inst, Instance)
        assert np.abs(inst.R_world_model - R).max() < 1e-8, (trial, inst)
        assert np.abs(inst.t_world_model - t).max() < 1e-6, (trial, inst)
        assert inst.support == 1.0 and inst.matched == inst.visible and inst.rms < 1e-9
        assert inst.iterations >= 2


def test_refine_with_noise_within_bound():
    """σ = 0.2 mm on every data point (at the model's sample positions): pose within 0.2° and 0.2 mm
    (this draw: 0.08°, 0.08 mm, point pairs only 0.04°, 0.04 mm; the largest of 20 draws: 0.12°,
    0.13 mm, point pairs only 0.10°, 0.09 mm)."""
    model = l_block()
    rng = np.random.default_rng(11)
    R = rot([0.0, 0.3, 1.0], -120.0)
    t = np.array([-30.0, 15.0, 2.0])
    data, _, _ = render([(model, R, t)], rng, noise=0.2)
    R0 = rot([1.0, -1.0, 0.5], 5.0) @ R
    t0 = t + np.array([3.0, -3.0, 2.6])
    inst = refine(model, data, R0, t0, model.features.vertices[0].p, MatchOptions())
    assert inst is not None
    assert angle_deg(inst.R_world_model, R) < 0.2
    assert np.linalg.norm(inst.t_world_model - t) < 0.2
    assert 0.2 < inst.rms < 0.5 and inst.support > 0.95


def test_polish_frees_a_pose_stuck_at_the_sampling():
    """Point pairs alone stop where every model point's nearest data sample is one sample along its
    edge (here 1.6-2.1° off on the plate); with the polish on the data polyline (and the reverse
    stage) the true pose is reached."""
    model = plate_with_hole()
    R = rot([0.0, 0.3, 1.0], -120.0)
    t = np.array([-30.0, 15.0, 2.0])
    _, ok = visible_points(model, R, t)
    seeds = [i for i, v in enumerate(model.features.vertices)
             if ok[model.edge == v.sources[0]].all() and ok[model.edge == v.sources[1]].all()][::3]
    stuck = 0
    for s in range(3):
        rng = np.random.default_rng(s)
        data, _, _ = render([(model, R, t)], rng)
        for vi in seeds:
            sp = model.features.vertices[vi].p
            Q, d = rot(rng.normal(size=3), 5.0), rng.normal(size=3)
            R0 = Q @ R
            t0 = (R @ sp + t) - R0 @ sp + 5.0 * d / np.linalg.norm(d)
            plain = refine(model, data, R0, t0, sp, MatchOptions(polish=False, reverse=False))
            stuck += angle_deg(plain.R_world_model, R) > 1.0
            inst = refine(model, data, R0, t0, sp, MatchOptions())
            assert np.abs(inst.R_world_model - R).max() < 1e-8 and np.abs(inst.t_world_model - t).max() < 1e-6
    assert stuck >= 3


def resampled(data, step, noise, rng):
    """``data`` with every segment resampled along its polyline at ``step`` (random phase), plus noise."""
    segs = []
    for s in data.segments:
        L = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(s, axis=0), axis=1))]
        u = np.arange(rng.uniform(0.0, step), L[-1], step)
        if len(u) >= 2:
            r = np.stack([np.interp(u, L, s[:, i]) for i in range(3)], axis=1)
            segs.append(r + noise * rng.normal(size=r.shape))
    return Boundaries3D(segs, ["curve"] * len(segs), viewpoints=data.viewpoints)


def test_reverse_stage_on_data_off_the_model_samples():
    """Data resampled at 1 mm (not at the model's sample positions), σ = 0.5 mm: with the reverse
    stage (data points against the model's edge lines) the pose is within 0.3° / 0.3 mm. This draw:
    0.12° / 0.11 mm (point pairs only: 0.28° / 0.24 mm); draws 21-25: at most 0.24° / 0.16 mm
    (point pairs only: 0.45° / 0.34 mm)."""
    model = l_block()
    rng = np.random.default_rng(21)
    R = rot([0.2, -0.1, 1.0], 140.0)
    t = np.array([15.0, -25.0, 1.0])
    data = resampled(render([(model, R, t)], rng)[0], 1.0, 0.5, rng)
    sp = model.features.vertices[3].p
    R0 = rot([1.0, 2.0, -0.5], 4.0) @ R
    t0 = (R @ sp + t) - R0 @ sp + np.array([2.0, -2.0, 1.0])
    inst = refine(model, data, R0, t0, sp, MatchOptions())
    assert angle_deg(inst.R_world_model, R) < 0.3
    assert np.linalg.norm(inst.t_world_model - t) < 0.3
    assert inst.support > 0.95


def test_refine_rejects_wrong_candidate():
    model = l_block()
    rng = np.random.default_rng(3)
    R = np.eye(3)
    t = np.zeros(3)
    data, _, _ = render([(model, R, t)], rng)
    # half a turn about z and 40 mm off: the model lands mostly on empty space
    inst = refine(model, data, rot([0, 0, 1], 180.0), np.array([150.0, 40.0, 0.0]),
                  model.features.vertices[0].p, MatchOptions())
    assert inst is None


# --------------------------------------------------------------------------- ranking


def _scene(rng, occlude=False, noise=0.1):
    L, P = l_block(), plate_with_hole()
    placements = [(L, rot([0, 0, 1], 20.0), np.array([-120.0, -60.0, 0.0])),
                  (L, rot([0, 0, 1], 200.0) @ rot([1, 0, 0], 8.0), np.array([110.0, 90.0, 3.0])),
                  (P, rot([0, 0, 1], -75.0), np.array([-10.0, 120.0, 0.0]))]
    data, feats, truth = render(placements, rng, noise=noise, feature_noise=0.5, clutter=24,
                                clutter_vertices=12)
    if occlude:
        # remove the 30 % of the first L-block's data points with the largest x, and its vertices there
        n_first = sum(1 for e in np.unique(L.edge)
                      if visible_points(L, *placements[0][1:])[1][L.edge == e].sum() >= 2)
        first = np.concatenate(data.segments[:n_first])
        cut = np.quantile(first[:, 0], 0.7)
        segs = [s[s[:, 0] <= cut] if i < n_first else s for i, s in enumerate(data.segments)]
        keep = [i for i, s in enumerate(segs) if len(s) >= 2]
        data = Boundaries3D([segs[i] for i in keep], [data.kinds[i] for i in keep],
                            viewpoints=VIEWPOINTS)
        lo, hi = first.min(axis=0) - 1, first.max(axis=0) + 1
        feats = Features([v for v in feats.vertices
                          if not (np.all(v.p >= lo) and np.all(v.p <= hi) and v.p[0] > cut)], feats.arcs)
    return [L, P], data, feats, truth


def test_recognize_two_instances_and_another_model_in_clutter():
    models, data, feats, truth = _scene(np.random.default_rng(5))
    absent = box("big plate", 120.0, 90.0, 8.0)
    found = recognize(models + [absent], data, feats)
    assert sorted(i.model for i in found) == ["L", "L", "plate"]
    for inst in found:
        assert matches_truth(inst, truth, 0.2, 0.2), inst
        assert inst.support > 0.9 and inst.candidates > 0 and inst.seed[0] in ("vertex", "arc")
    assert [i.support for i in found] == sorted((i.support for i in found), reverse=True)


def test_absent_model_gives_no_instance():
    """A tetrahedron (all vertices 60°) in the scene of L-blocks and a plate: only the clutter
    vertices near 60° give candidates, and none is supported."""
    _, data, feats, _ = _scene(np.random.default_rng(5))
    tetra = tetrahedron()
    found = recognize([tetra], data, feats)
    assert found == []
    # the tetrahedron is found when it is there
    R, t = rot([1, 0, 0.3], 15.0), np.array([0.0, -150.0, 0.0])
    data2, feats2, _ = render([(tetra, R, t)], np.random.default_rng(2), noise=0.1, clutter=10)
    both = Boundaries3D(data.segments + data2.segments, data.kinds + data2.kinds, viewpoints=VIEWPOINTS)
    found = recognize([tetra], both, Features(feats.vertices + feats2.vertices, feats.arcs))
    assert len(found) == 1
    # the tetrahedron has 12 rotational symmetries: compare the moved shapes, not the poses
    moved = tetra.points @ found[0].R_world_model.T + found[0].t_world_model
    true = tetra.points @ R.T + t
    assert np.max(np.min(np.linalg.norm(moved[:, None] - true[None], axis=2), axis=1)) < 0.3


def test_partial_occlusion_still_recognised():
    models, data, feats, truth = _scene(np.random.default_rng(5), occlude=True)
    found = recognize(models, data, feats)
    assert sorted(i.model for i in found) == ["L", "L", "plate"]
    for inst in found:
        assert matches_truth(inst, truth, 0.3, 0.3), inst
    assert min(i.support for i in found) < 0.8               # the occluded one lost ~30 %


def test_deterministic_under_shuffled_input():
    models, data, feats, _ = _scene(np.random.default_rng(9))
    a = recognize(models, data, feats)
    rng = np.random.default_rng(0)
    ps = rng.permutation(len(data.segments))
    data2 = Boundaries3D([data.segments[i] for i in ps], [data.kinds[i] for i in ps],
                         viewpoints=data.viewpoints)
    pv = rng.permutation(len(feats.vertices))
    pa = rng.permutation(len(feats.arcs))
    feats2 = Features([feats.vertices[i] for i in pv], [feats.arcs[i] for i in pa])
    b = recognize(models, data2, feats2)
    assert len(a) == len(b) == 3
    for x, y in zip(a, b):
        assert x.model == y.model and x.matched == y.matched and x.visible == y.visible
        assert np.abs(x.R_world_model - y.R_world_model).max() < 1e-9
        assert np.abs(x.t_world_model - y.t_world_model).max() < 1e-9
        kind, i, j = x.seed
        assert y.seed == (kind, i, int(np.flatnonzero(pv == j)[0] if kind == "vertex"
                                       else np.flatnonzero(pa == j)[0]))


def test_symmetric_model_claims_its_points_once():
    """A 60 × 40 × 30 box has 4 proper symmetries: several adjusted candidates explain the same data
    points equally well (support 1), and the data-point claims keep one of them."""
    model = box()
    R, t = rot([0.1, -0.2, 1.0], 33.0), np.array([20.0, -10.0, 0.0])
    data, feats, _ = render([(model, R, t)], np.random.default_rng(4), noise=0.1, feature_noise=0.5,
                            clutter=12, clutter_vertices=6)
    found = recognize([model], data, feats)
    assert len(found) == 1 and found[0].support > 0.95
    moved = model.points @ found[0].R_world_model.T + found[0].t_world_model
    true = model.points @ R.T + t
    assert np.max(np.min(np.linalg.norm(moved[:, None] - true[None], axis=2), axis=1)) < 0.3


def test_max_instances_and_empty_inputs():
    models, data, feats, _ = _scene(np.random.default_rng(5))
    assert len(recognize(models, data, feats, MatchOptions(max_instances=1))) == 1
    assert recognize(models, Boundaries3D([], []), feats) == []
    assert recognize([], data, feats) == []
    with pytest.raises(ValueError, match="neighbourhood"):
        recognize(models, data, feats, MatchOptions(neighbourhood=0.0))


def _hidden_behind_box(points, lo, hi, viewpoints=VIEWPOINTS):
    """Which points (k, 3) have a segment to some viewpoint passing through the axis-aligned box
    [lo, hi] (slab test)."""
    out = np.zeros(len(points), bool)
    for C in viewpoints:
        V = points - C
        with np.errstate(divide="ignore", invalid="ignore"):
            a, b = (lo - C) / V, (hi - C) / V
        s_in = np.nanmax(np.minimum(a, b), axis=1)
        s_out = np.nanmin(np.maximum(a, b), axis=1)
        out |= (s_in < s_out) & (s_out > 0) & (s_in < 1)
    return out


def _occluded_box_scene():
    """A 60 × 40 × 30 box behind a wall (a 100 × 10 × 70 box between it and the viewpoints, its near
    half hidden): the box's data points and vertices the wall hides are removed."""
    target, wall = box("target"), box("wall", 100.0, 10.0, 70.0)
    R_t, t_t = rot([0, 0, 1], 10.0), np.array([-20.0, -10.0, 0.0])
    R_w, t_w = np.eye(3), np.array([-25.0, -55.0, 0.0])
    data, feats, truth = render([(target, R_t, t_t), (wall, R_w, t_w)], np.random.default_rng(3), noise=0.05)
    lo, hi = t_w, t_w + np.array([100.0, 10.0, 70.0])
    segs = [s[~_hidden_behind_box(s, lo, hi)] for s in data.segments]
    keep = [i for i, s in enumerate(segs) if len(s) >= 2]
    data = Boundaries3D([segs[i] for i in keep], [data.kinds[i] for i in keep], viewpoints=VIEWPOINTS)
    verts = [v for v in feats.vertices if not _hidden_behind_box(v.p[None], lo, hi)[0]]
    return [target, wall], data, Features(verts, feats.arcs), truth


def test_points_hidden_behind_an_accepted_instance_do_not_count_against_support():
    """Constructed: the wall hides about half of the target box's visible points (measured: 76 of 160
    matched, 84 hidden). Without the occlusion rule the box is not found (support 0.475 < 0.5); with
    it, the wall is accepted first, the box's unmatched points behind the wall's hull are hidden, and
    the box is found where it is (a box has 4 proper symmetries: the moved shapes are compared) with
    support = matched / (visible − hidden) ≥ 0.9 (every visible point not hidden has its data point)."""
    models, data, feats, truth = _occluded_box_scene()
    without = recognize(models, data, feats, MatchOptions(occlusion=False))
    assert [i.model for i in without] == ["wall"]
    found = recognize(models, data, feats, MatchOptions(occlusion=True))
    assert [i.model for i in found] == ["wall", "target"]
    tgt = found[1]
    R, t = truth[0][1:]
    moved = models[0].points @ tgt.R_world_model.T + tgt.t_world_model
    true = models[0].points @ R.T + t
    assert np.max(np.min(np.linalg.norm(moved[:, None] - true[None], axis=2), axis=1)) < 0.3
    assert 0.4 * tgt.visible < tgt.hidden < 0.7 * tgt.visible
    assert tgt.support == pytest.approx(tgt.matched / (tgt.visible - tgt.hidden))
    assert tgt.support > 0.9 and tgt.matched / tgt.visible < 0.5
    assert found[0].hidden == 0


def test_a_pool_gives_the_same_instances():
    """recognize with an executor (here threads) returns what it returns without one."""
    from concurrent.futures import ThreadPoolExecutor

    models, data, feats, _ = _scene(np.random.default_rng(5))
    a = recognize(models, data, feats)
    with ThreadPoolExecutor(2) as pool:
        b = recognize(models, data, feats, pool=pool)
    assert [(i.model, i.matched, i.visible) for i in a] == [(i.model, i.matched, i.visible) for i in b]
    for i, j in zip(a, b):
        assert np.array_equal(i.R_world_model, j.R_world_model) and np.array_equal(i.t_world_model, j.t_world_model)
