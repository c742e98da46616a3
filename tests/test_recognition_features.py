"""lp.recognition.features: line and circle fits, bisection into pieces, data vertices and arcs
(seed 001 §2.3), on constructed boundaries with known answers."""
import math

import numpy as np
import pytest

from lp.recognition.data import Boundaries3D
from lp.recognition.features import (FeatureOptions, extract_features, fit_circle, fit_line, line_vertex,
                                     split_segment, tangent_at_end)


def _rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def _circle_points(center, normal, radius, a0, a1, n):
    n_ = normal / np.linalg.norm(normal)
    e1 = np.cross(n_, [1.0, 0.0, 0.0] if abs(n_[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n_, e1)
    a = np.linspace(a0, a1, n)
    return center + radius * (np.outer(np.cos(a), e1) + np.outer(np.sin(a), e2))


# ---------------------------------------------------------------------------------------------
# fits
# ---------------------------------------------------------------------------------------------


def test_fit_line_exact():
    d = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    p0 = np.array([12.0, -7.0, 3.0])
    pts = p0 + np.outer(np.linspace(-40, 60, 37), d)
    c, u, rms = fit_line(pts)
    assert np.allclose(u, d, atol=1e-12)       # signed first -> last
    assert np.linalg.norm(np.cross(c - p0, d)) < 1e-9
    assert rms < 1e-9
    c2, u2, _ = fit_line(pts[::-1])
    assert np.allclose(u2, -d, atol=1e-12)


def test_fit_line_noisy_rms_is_the_perpendicular_scatter():
    # statistical (docs/testing.md ledger): the rms of 2000 points with sigma 0.1 in the two
    # perpendicular directions is 0.1 * sqrt(2), relative sd of the estimate 1/sqrt(4 * 2000) = 1.1 %:
    # 8 % is 7 sd, alpha < 1e-11; the direction's sd is 0.0003 deg, 0.01 deg is 30 sd
    rng = np.random.default_rng(1)
    R = _rotation(2)
    t = np.linspace(0, 200, 2000)
    local = np.column_stack([t, rng.normal(0, 0.1, t.size), rng.normal(0, 0.1, t.size)])
    pts = local @ R.T
    c, u, rms = fit_line(pts)
    assert abs(rms / (0.1 * math.sqrt(2)) - 1) < 0.08
    ang = math.degrees(math.acos(min(1.0, abs(u @ R[:, 0]))))
    assert ang < 0.01  # sd of the direction ~ 0.1 / (200 * sqrt(2000 / 12)) rad = 0.0003 deg


def test_fit_line_degenerate():
    with pytest.raises(ValueError):
        fit_line(np.ones((5, 3)))
    with pytest.raises(ValueError):
        fit_line(np.zeros((1, 3)))
    with pytest.raises(ValueError):
        fit_line([[0, 0, 0], [1, np.nan, 0]])


@pytest.mark.parametrize("sweep_deg", [30.0, 120.0, 359.0])
def test_fit_circle_exact(sweep_deg):
    center = np.array([5.0, -20.0, 13.0])
    normal = np.array([0.2, 0.9, -0.4])
    normal /= np.linalg.norm(normal)
    pts = _circle_points(center, normal, 37.5, 0.3, 0.3 + math.radians(sweep_deg), 25)
    c, n, r, rms = fit_circle(pts)
    assert np.linalg.norm(c - center) < 1e-9
    assert abs(r - 37.5) < 1e-9
    assert np.linalg.norm(n - normal) < 1e-9   # the points turn positively about +normal
    assert rms < 1e-9
    _, n2, _, _ = fit_circle(pts[::-1])
    assert np.linalg.norm(n2 + normal) < 1e-9


def test_fit_circle_noisy_within_scatter():
    # statistical (docs/testing.md ledger). 400 points on a half circle r = 50 with isotropic 3D
    # noise sigma = 0.05; measured over 300 seeds: centre error 0.0093 ± 0.0042 mm, radius
    # 0.0005 ± 0.0056 mm, normal 0.0088 ± 0.0055 deg, rms / (sigma sqrt 2) − 1 = −0.005 ± 0.025.
    # The bounds are ≥ 7 sd away: alpha < 1e-11 each (normal tails)
    rng = np.random.default_rng(3)
    center, normal = np.array([0.0, 0.0, 100.0]), np.array([0.0, 0.0, 1.0])
    pts = _circle_points(center, normal, 50.0, 0.0, math.pi, 400) + rng.normal(0, 0.05, (400, 3))
    c, n, r, rms = fit_circle(pts)
    assert np.linalg.norm(c - center) < 0.04
    assert abs(r - 50.0) < 0.04
    assert math.degrees(math.acos(min(1.0, n @ normal))) < 0.1
    assert abs(rms / (0.05 * math.sqrt(2)) - 1) < 0.2


def test_fit_circle_degenerate():
    with pytest.raises(ValueError):
        fit_circle(np.outer(np.linspace(0, 1, 10), [1.0, 2.0, 3.0]))   # collinear
    with pytest.raises(ValueError):
        fit_circle(np.zeros((2, 3)))
    with pytest.raises(ValueError):
        fit_circle(np.ones((6, 3)))


# ---------------------------------------------------------------------------------------------
# bisection
# ---------------------------------------------------------------------------------------------


def _line_arc_line(spacing=1.0, r=20.0):
    """Line along +x to (50, 0, 0), quarter arc of radius r turning left to (50 + r, r, 0), line along +y."""
    t1 = np.arange(0, 50, spacing)
    L1 = np.column_stack([t1, 0 * t1, 0 * t1])
    ang = np.arange(0, math.pi / 2, spacing / r)
    A = np.column_stack([50 + r * np.sin(ang), r - r * np.cos(ang), 0 * ang])
    t2 = np.arange(0, 50, spacing)
    L2 = np.column_stack([50 + r + 0 * t2, r + t2, 0 * t2])
    return np.vstack([L1, A, L2]), (len(L1), len(L1) + len(A))


def test_split_line_arc_line():
    pts, (b1, b2) = _line_arc_line()
    pcs = split_segment(pts, FeatureOptions(max_rms=0.05))
    assert [p.kind for p in pcs] == ["line", "arc", "line"]
    assert pcs[0].start == 0 and pcs[-1].stop == len(pts)
    assert abs(pcs[1].start - b1) <= 2 and abs(pcs[1].stop - b2) <= 2
    assert abs(pcs[1].radius - 20.0) < 1e-6
    assert np.linalg.norm(pcs[1].center - [50.0, 20.0, 0.0]) < 1e-6
    assert np.allclose(pcs[1].normal, [0, 0, 1])    # turning left about +z


def test_split_line_arc_line_noisy():
    # statistical (docs/testing.md ledger); measured over 150 seeds: the pieces right 150 times,
    # the arc's ends within −3..+3 points of the truth, radius error −0.012 ± 0.072 mm (max 0.21).
    # Bounds: ±6 points (twice the extreme of 150), 0.5 mm (7 sd): alpha < 1e-6 (estimate)
    rng = np.random.default_rng(5)
    pts, (b1, b2) = _line_arc_line()
    pts = pts + rng.normal(0, 0.03, pts.shape)
    pcs = split_segment(pts, FeatureOptions(max_rms=0.15))
    assert [p.kind for p in pcs] == ["line", "arc", "line"]
    assert abs(pcs[1].start - b1) <= 6 and abs(pcs[1].stop - b2) <= 6
    assert abs(pcs[1].radius - 20.0) < 0.5


def test_split_l_corner():
    a = np.column_stack([np.arange(0, 50.0), np.zeros(50), np.zeros(50)])
    b = np.column_stack([np.full(40, 50.0), np.arange(0, 40.0) + 1.0, np.zeros(40)])
    pts = np.vstack([a, b])
    pcs = split_segment(pts)
    assert [p.kind for p in pcs] == ["line", "line"]
    assert abs(pcs[0].stop - 50) <= 1
    assert all(p.rms < 1e-9 for p in pcs)


def test_split_one_line_and_short_segments():
    pts = np.column_stack([np.arange(30.0), np.zeros(30), np.zeros(30)])
    pcs = split_segment(pts)
    assert len(pcs) == 1 and pcs[0].kind == "line" and (pcs[0].start, pcs[0].stop) == (0, 30)
    assert split_segment(pts[:1]) == []
    assert len(split_segment(pts[:4])) == 1


def test_tangent_at_end_points_into_the_piece():
    pts, _ = _line_arc_line()
    pcs = split_segment(pts, FeatureOptions(max_rms=0.05))
    q, u = tangent_at_end(pts, pcs[0], 0)
    assert np.allclose(q, [0, 0, 0], atol=1e-9) and np.allclose(u, [1, 0, 0])
    q, u = tangent_at_end(pts, pcs[1], 0)         # start of the arc: along +x
    assert np.allclose(u, [1, 0, 0], atol=0.1)
    q, u = tangent_at_end(pts, pcs[2], 1)         # end of the last line: back along -y
    assert np.allclose(u, [0, -1, 0])


# ---------------------------------------------------------------------------------------------
# vertices
# ---------------------------------------------------------------------------------------------


def box_boundaries(dims=(80.0, 60.0, 40.0), spacing=1.0, R=None, t=None):
    """The 12 edges of a box [0, a] × [0, b] × [0, c] as segments sampled at the middles of equal
    intervals (no point on a corner), and the joints of the 6 face loops (24 joints, each pair of
    edges at a corner once)."""
    a, b, c = dims
    corners = np.array([[x, y, z] for z in (0, c) for y in (0, b) for x in (0, a)])  # index x + 2y + 4z
    edges = []
    for i in range(8):
        for j in range(i + 1, 8):
            if bin(i ^ j).count("1") == 1:
                edges.append((i, j))
    R = np.eye(3) if R is None else R
    t = np.zeros(3) if t is None else t
    segs = []
    for i, j in edges:
        L = np.linalg.norm(corners[j] - corners[i])
        n = int(round(L / spacing))
        s = (np.arange(n) + 0.5) / n
        segs.append((corners[i] + np.outer(s, corners[j] - corners[i])) @ R.T + t)
    joints = set()
    for k, (i, j) in enumerate(edges):
        for m, (i2, j2) in enumerate(edges):
            if m <= k:
                continue
            shared = {i, j} & {i2, j2}
            if len(shared) == 1:
                v = shared.pop()
                joints.add((k, 0 if v == i else 1, m, 0 if v == i2 else 1))
    return corners @ R.T + t, edges, segs, sorted(joints)


def test_box_vertices_at_the_true_corners():
    R, t = _rotation(7), np.array([100.0, -50.0, 30.0])
    corners, edges, segs, joints = box_boundaries(R=R, t=t)
    assert len(joints) == 24
    f = extract_features(Boundaries3D(segs, ["straight"] * 12, joints))
    assert len(f.vertices) == 24 and not f.arcs
    for v in f.vertices:
        d = np.linalg.norm(corners - v.p, axis=1)
        assert d.min() < 1e-6
        assert abs(math.degrees(v.angle) - 90.0) < 1e-6
        k = int(np.argmin(d))
        for u, s in zip((v.u1, v.u2), v.sources):   # pointing away along the edge the segment lies on
            i, j = edges[s]
            other = j if i == k else i
            assert np.allclose(u, (corners[other] - corners[k]) / np.linalg.norm(corners[other] - corners[k]), atol=1e-9)
    counts = np.bincount([int(np.argmin(np.linalg.norm(corners - v.p, axis=1))) for v in f.vertices], minlength=8)
    assert counts.tolist() == [3] * 8


def test_vertex_inside_one_segment():
    a = np.column_stack([np.arange(0.5, 50.0), np.zeros(50), np.zeros(50)])
    b = np.column_stack([np.full(40, 50.0), np.arange(0.5, 40.0), np.zeros(40)])
    # corner at (50, 0, 0) rounded by the sampling (no point on it); the second line at 60 degrees
    c60 = np.array([math.cos(math.radians(120)), math.sin(math.radians(120)), 0.0])
    b60 = np.array([50.0, 0.0, 0.0]) + np.outer(np.arange(0.5, 40.0), c60)
    for second, angle in ((b, 90.0), (b60, 60.0)):
        f = extract_features(Boundaries3D([np.vstack([a, second])], ["curve"]))
        assert len(f.vertices) == 1
        v = f.vertices[0]
        assert np.linalg.norm(v.p - [50, 0, 0]) < 1e-6
        assert abs(math.degrees(v.angle) - angle) < 1e-6
        assert np.allclose(v.u1, [-1, 0, 0]) and v.sources == (0, 0)


def test_vertex_rejections():
    o = FeatureOptions()
    # a straight continuation: anti-parallel tangents
    assert line_vertex([0, 0, 0], [-1, 0, 0], [1, 0, 0], [1, 0, 0], o) is None
    # skew lines passing 5 mm apart (> max_vertex_gap 2 mm)
    assert line_vertex([0, 0, 0], [1, 0, 0], [0, 0, 5], [0, 1, 0], o) is None
    # 1.5 mm apart: a vertex in the middle of the gap
    v = line_vertex([0, 0, 0], [1, 0, 0], [0, 0, 1.5], [0, 1, 0], o)
    assert v is not None and np.allclose(v[0], [0, 0, 0.75]) and abs(v[3] - 1.5) < 1e-12
    # the lines meet 30 mm beyond the ends (> max_extrapolation 20 mm)
    assert line_vertex([30, 0, 0], [1, 0, 0], [0, 30, 0], [0, 1, 0], o) is None
    # two collinear segments joined end to end give no vertex
    a = np.column_stack([np.arange(0, 30.0), np.zeros(30), np.zeros(30)])
    f = extract_features(Boundaries3D([a, a + [31.0, 0, 0]], ["straight"] * 2, [(0, 1, 1, 0)]))
    assert f.vertices == []


# ---------------------------------------------------------------------------------------------
# arcs
# ---------------------------------------------------------------------------------------------


def test_single_arc_segment_gives_two_end_arcs():
    center, normal = np.array([10.0, 20.0, 5.0]), np.array([0.0, 0.6, 0.8])
    pts = _circle_points(center, normal, 25.0, 0.0, math.radians(200), 80)
    f = extract_features(Boundaries3D([pts], ["convex"]))
    assert len(f.arcs) == 2 and not f.vertices
    for a, end in zip(f.arcs, (pts[0], pts[-1])):
        assert not a.full and a.source == 0
        assert abs(a.radius - 25.0) < 1e-9 and np.linalg.norm(a.center - center) < 1e-9
        assert np.linalg.norm(a.p - end) < 1e-9
        assert abs(a.tangent @ (a.p - a.center)) < 1e-9            # tangent to the circle
        assert abs(np.linalg.norm(np.cross(a.normal, normal))) < 1e-9  # plane normal, up to sign
        assert np.allclose(a.normal, np.cross(a.tangent, a.center - a.p) / 25.0, atol=1e-9)
    # the tangent points into the arc: the start's along the traversal, the end's against it
    assert (pts[1] - pts[0]) @ f.arcs[0].tangent > 0
    assert (pts[-2] - pts[-1]) @ f.arcs[1].tangent > 0


def test_full_circle_segment():
    pts = _circle_points(np.zeros(3), np.array([0, 0, 1.0]), 15.0, 0.0, 2 * math.pi * (1 - 1 / 90), 90)
    f = extract_features(Boundaries3D([pts], ["convex"]))
    assert len(f.arcs) == 1 and f.arcs[0].full and abs(f.arcs[0].radius - 15.0) < 1e-9


def test_arc_at_the_end_of_a_multi_piece_segment():
    pts, (b1, b2) = _line_arc_line()
    seg = pts[:b2]   # a line then the quarter arc at the end
    f = extract_features(Boundaries3D([seg], ["curve"]), FeatureOptions(max_rms=0.05))
    assert len(f.arcs) == 1 and not f.vertices      # the line-arc junction is tangent-continuous
    a = f.arcs[0]
    assert abs(a.radius - 20.0) < 1e-6 and np.linalg.norm(a.center - [50, 20, 0]) < 1e-6
    assert np.linalg.norm(a.p - seg[-1]) < 1e-6
    assert np.allclose(a.tangent, [0, -1, 0], atol=0.06)   # at the end of the quarter arc (+y), back along it


def test_round_off_does_not_change_the_features():
    R, t = _rotation(11), np.array([3.0, 4.0, 5.0])
    corners, edges, segs, joints = box_boundaries(R=R, t=t)
    rng = np.random.default_rng(0)
    f0 = extract_features(Boundaries3D(segs, ["straight"] * 12, joints))
    f1 = extract_features(Boundaries3D([s + rng.normal(0, 1e-10, s.shape) for s in segs], ["straight"] * 12, joints))
    assert len(f0.vertices) == len(f1.vertices) == 24
    assert max(np.linalg.norm(a.p - b.p) for a, b in zip(f0.vertices, f1.vertices)) < 1e-8


def test_feature_options_are_checked():
    for bad in ({"max_rms": 0.0}, {"min_points": 2}, {"circle_gain": 1.5}, {"min_vertex_angle_deg": 0.0},
                {"max_vertex_gap": float("nan")}):
        with pytest.raises(ValueError):
            FeatureOptions(**bad)


def test_sigma_of_the_boundaries_raises_the_fit_tolerance():
    # 2 mm steps on a straight run (rms 0.9 mm about one line): split at max_rms 0.5 mm; one line
    # when the boundaries' sigma is 0.5 mm (tolerance 3 sigma = 1.5 mm), so no vertex and no arc
    x = np.arange(0.0, 100.0)
    seg = np.column_stack([x, np.where((x // 25) % 2 == 0, 0.0, 2.0), 0 * x])
    assert len(split_segment(seg)) > 1
    assert len(split_segment(seg, FeatureOptions(max_rms=1.5))) == 1
    f_loose = extract_features(Boundaries3D([seg], ["straight"], sigma=0.5))
    assert f_loose.vertices == [] and f_loose.arcs == []


def test_smooth_free_form_curve_gives_arcs_and_no_vertex():
    # a 3D wavy three-quarter ellipse (a, b = 100, 40 mm; 5 mm out of plane), 1000 points: pieces of
    # arcs that meet with small tangent jumps (below min_inner_turn_deg), arcs at both ends (item 4)
    a = np.linspace(0, 1.5 * math.pi, 1000)
    P = np.column_stack([100 * np.cos(a), 40 * np.sin(a), 5 * np.sin(3 * a)])
    pcs = split_segment(P)
    assert len(pcs) > 2 and all(p.kind == "arc" and p.rms <= 0.5 for p in pcs)
    assert pcs[0].start == 0 and pcs[-1].stop == 1000
    assert all(x.stop == y.start for x, y in zip(pcs[:-1], pcs[1:]))
    f = extract_features(Boundaries3D([P], ["curve"]))
    assert f.vertices == [] and len(f.arcs) == 2
    assert np.linalg.norm(f.arcs[0].p - P[0]) < 0.5 and np.linalg.norm(f.arcs[1].p - P[-1]) < 0.5


def test_a_pool_gives_the_same_features():
    """extract_features with an executor (threads here) gives the features it gives without one: the
    noisy box edges plus a line-arc-line segment (pieces split in the pool, in another order)."""
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(2)
    R, t = _rotation(3), np.array([10.0, 20.0, 30.0])
    _, _, segs, joints = box_boundaries(R=R, t=t)
    arc = _circle_points([0.0, 0.0, 200.0], [0.0, 0.0, 1.0], 15.0, 0.0, 2.0, 60)
    segs = [s + rng.normal(0, 0.1, s.shape) for s in segs] + [_line_arc_line()[0] + [0.0, 0.0, 200.0], arc]
    b = Boundaries3D(segs, ["straight"] * 12 + ["curve", "convex"], joints)
    f0 = extract_features(b)
    with ThreadPoolExecutor(2) as pool:
        f1 = extract_features(b, pool=pool)
    assert len(f0.vertices) == len(f1.vertices) >= 24 and len(f0.arcs) == len(f1.arcs) >= 2
    for a, c in zip(f0.vertices, f1.vertices):
        assert np.array_equal(a.p, c.p) and np.array_equal(a.u1, c.u1) and a.sources == c.sources
    for a, c in zip(f0.arcs, f1.arcs):
        assert np.array_equal(a.p, c.p) and a.radius == c.radius and a.source == c.source
