"""The visibility sampler (lp.primitives.visibility): placement rules, the distance to HLR polylines in
bounded memory, occlusion of a hidden edge, and the results of the callers' rules on a box
(docs/primitives.md, "Visible samples")."""
from __future__ import annotations

import time
import tracemalloc

import numpy as np
import pytest

from lp.primitives import visibility as V


def _line(L=103.0, n=400):
    """Dense parameters and pixels of a straight projected curve of length L px along u."""
    t = np.linspace(0.0, 1.0, n)
    return t, np.stack([10.0 + L * t, np.full(n, 50.0)], axis=1)


def test_exact_placement_is_spacing_apart_and_centred():
    t, q = _line(103.0)
    u = np.interp(V.placed_t(t, q, 5.0, "exact"), t, q[:, 0]) - 10.0
    assert len(u) == 21 and np.allclose(np.diff(u), 5.0, atol=1e-9)
    assert u[0] == pytest.approx(103.0 - u[-1]) and u[0] == pytest.approx(1.5)
    # a closed loop: round(L / spacing) equal steps, half a step from the start
    uc = np.interp(V.placed_t(t, q, 5.0, "exact", closed=True), t, q[:, 0]) - 10.0
    assert len(uc) == 21 and np.allclose(np.diff(uc), 103.0 / 21) and uc[0] == pytest.approx(103.0 / 42)


def test_fit_placement_equal_steps_at_least_spacing():
    t, q = _line(103.0)
    u = np.interp(V.placed_t(t, q, 5.0, "fit"), t, q[:, 0]) - 10.0
    assert len(u) == 20 and np.allclose(np.diff(u), 103.0 / 20) and u[0] == pytest.approx(103.0 / 40)
    assert len(V.placed_t(t, q, 200.0, "fit")) == 1  # at least one sample
    assert len(V.placed_t(t, q * 0.0, 5.0, "fit")) == 0  # no length, no sample


def test_stratified_placement_one_per_stratum_and_checks():
    t, q = _line(103.0)
    u = np.interp(V.placed_t(t, q, 5.0, "stratified", rng=np.random.default_rng(3)), t, q[:, 0]) - 10.0
    step = 103.0 / 20
    assert len(u) == 20 and np.array_equal(np.floor(u / step), np.arange(20))
    with pytest.raises(ValueError, match="rng"):
        V.placed_t(t, q, 5.0, "stratified")
    with pytest.raises(ValueError, match="placement"):
        V.placed_t(t, q, 5.0, "uniform")


def test_dist_to_polylines_aligned_and_blocks():
    pl = [np.array([[0.0, 0, 0], [10, 0, 0]]), np.array([[5.0, 1, 0], [5, 11, 0]])]
    p = np.array([[5.0, 0.5, 0.0], [5.0, 0.5, 0.0]])
    assert np.allclose(V.dist_to_polylines(p, pl), 0.5)
    # along x only the x segment counts, along y only the y segment (0.5 below its end)
    tang = np.array([[1.0, 0, 0], [0, 1.0, 0]])
    assert np.allclose(V.dist_to_polylines(p, pl, tang), [0.5, 0.5])
    assert np.all(np.isinf(V.dist_to_polylines(p, pl, np.array([[0, 0, 1.0]] * 2))))
    rng = np.random.default_rng(0)
    pts, poly = rng.normal(size=(300, 3)), [rng.normal(size=(200, 3)), rng.normal(size=(57, 3))]
    for tg in (None, rng.normal(size=(300, 3))):
        ref = V.dist_to_polylines(pts, poly, tg)
        assert np.array_equal(ref, V.dist_to_polylines(pts, poly, tg, chunk_pairs=777))
        assert np.array_equal(ref, V.dist_to_polylines(pts, poly, tg, chunk_pairs=1))


def test_dist_to_polylines_bounded_memory():
    """Issue 17: 4000 samples against a 5000-point polyline were 2e7 (point, segment) pairs, about
    0.5 GB per temporary array; in blocks the peak stays below 64 MiB."""
    rng = np.random.default_rng(1)
    p = rng.normal(size=(4000, 3))
    pl = np.cumsum(rng.normal(size=(5000, 3)) * 0.01, axis=0)
    t0 = time.perf_counter()
    tracemalloc.start()
    try:
        d = V.dist_to_polylines(p, [pl])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20 and time.perf_counter() - t0 < 10.0
    i = np.array([0, 1234, 3999])
    assert np.array_equal(d[i], V.dist_to_polylines(p[i], [pl]))


@pytest.fixture(scope="module")
def box():
    from lp.primitives import cad
    from lp.primitives.csg import Box
    from lp.sim.curves import stereo_cameras

    part = Box("box", 200, 120, 80)
    shape = cad.build_solid(part)
    feats = cad.identify_edges(part, shape=shape).features
    cam = stereo_cameras([100, 60, 40], 900.0, 30.0, 1200.0, 640, 480)[0]
    return part, shape, feats, cam


def _hidden_edge(feats, cam):
    """The box edge farthest from the camera (behind the box: every sample hidden)."""
    d = [np.linalg.norm(f.points(5).mean(axis=0) - cam.pose.C_world) for f in feats]
    return feats[int(np.argmax(d))]


def test_hidden_edge_is_occluded_by_both_rules(box):
    from lp.primitives import cad

    part, shape, feats, cam = box
    rear = _hidden_edge(feats, cam)
    fs = V.visible_samples(shape, [rear], cam, spacing_px=5.0).edges[0]
    assert len(fs.t) == 0 and len(fs.t_hidden) > 20
    cs = V.part_visibility(shape, cam, 5.0, [rear], owners=cad.part_owners(part)).edges[0]
    assert len(cs.t) == 0 and len(cs.t_hidden) > 20
    # the ray test alone hides it too (no HLR), and rays=None with no HLR keeps every inside sample
    pts = lambda t: V.curve_points(rear.curve, rear.curve_values, t)  # noqa: E731
    r = V.sample_curve(pts, rear.t_range, cam, 5.0, rays=cad.RayCaster(shape))
    assert len(r.t) > 20 and r.inside.all() and not r.visible.any()
    assert V.sample_curve(pts, rear.t_range, cam, 5.0).visible.all()


def test_callers_rules_reproduce_the_old_samplers(box):
    """Figures of the samplers before they were one (lp.primitives.cad.visible_samples and
    lp.visibility.part_visibility at commit c8855ce) on the box: counts and the sum of the pixels."""
    from lp.primitives import cad

    part, shape, feats, cam = box
    fit = V.visible_samples(shape, feats, cam, spacing_px=5.0)
    assert sum(len(e.t) for e in fit.edges) == 293 and sum(len(e.t_hidden) for e in fit.edges) == 91
    assert sum(e.q.sum() for e in fit.edges) == pytest.approx(143828.563344991, abs=1e-6)
    exact = V.part_visibility(shape, cam, 5.0, feats, owners=cad.part_owners(part))
    assert sum(len(e.t) for e in exact.edges) == 302 and sum(len(e.t_hidden) for e in exact.edges) == 94
    assert sum(e.q.sum() for e in exact.edges) == pytest.approx(148123.716719912, abs=1e-6)
    # the placement is the only difference between the two rules' edge samples here
    other = V.part_visibility(shape, cam, 5.0, feats, owners=cad.part_owners(part), placement="fit")
    for a, b in zip(fit.edges, other.edges):
        assert np.array_equal(a.t, b.t)
