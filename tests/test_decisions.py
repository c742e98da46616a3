"""Decisions stable to round-off (issue 14, item 1; DEVELOPERS.md: "the same data on another CPU gives
the same answer within 0.01σ").

The case: tests/test_measure.py's "cylinder sharp" gave its radius at −2.54 σ with OpenBLAS's Haswell
kernels and at −2.48 σ with the auto-detected ones on the same machine (other parameters up to 0.24 σ
apart), −3.15 σ on another machine. The first divergence was the tessellation that the photometric
synthesis (lp.image.photometry.FittedShading) renders: OpenCascade's mesher splits each rectangle (in the
surface's parameters) of the cylinder's side along one diagonal or the other, a tie that round-off
decides (values 1e-12 apart: 596 of 964 triangles flipped), and the renderer interpolated |n·l|
across those triangles, the part's whole height long, so the fitted gain and offset moved by 0.5
gray and the synthesis correction of every outline point with them. Next in line, each found by
the same log of every decision per round with the cameras' cx moved by 1e-9 px: the interior of the
shading fit eroded by ⌈2 + 2σ_b⌉ px, which jumps from 3 to 4 px at a fitted blur of 0.5 px (this
case's); the blur's bounded minimisation, whose misfit jumped each time a background pixel crossed
the "free" threshold (the cluttered cylinder's σ_b 0.005 px apart); a sphere's pole, whose normal
was round-off pointing in or out; a cone's trapezoids, where the interpolated normal still depended
on the diagonal (the Table 11 frustum); and the rank check's pivoted QR, which chose between exactly
tied parameters of the hidden cylinder 1 of the Table 11 object by round-off. Now the renderer
evaluates |n·l| per sample from the interpolated normal and light direction (lp.sim.render.rasterize),
the fit's interior is a distance threshold, the background's weights are continuous, the blur is
converged to 1e-6 px (lp.image.photometry), and ties of the rank check go to the first listed parameter
(lp.image.holds.pivot_order).

The test: the same images measured with the cameras' principal points moved by 1e-9 px and with one
BLAS thread instead of the default give the same decisions in every round (samples, statuses, points
used, added, dropped, moved, rejected, holds, freezing, number of rounds) and estimates within 0.01 σ.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from lp.sim.cases import z_scores


def _decisions(res):
    rounds = [(r.range_px, r.n_samples, r.n_found, r.n_rejected, r.n_used, r.n_added, r.n_dropped, r.n_moved,
               r.frozen, tuple(r.held), tuple(sorted(r.counts.items())), tuple(sorted(r.dropped_why.items())))
              for r in res.rounds]
    statuses = [(a.name, tr.key, tuple(int(s) for s in tr.status)) for a in res.associations for tr in a.tracks]
    rejected = sorted((r.observation.label, r.row) for r in res.solution.rejected)
    held = sorted((v.name, c, why) for v, c, why in res.held)
    return {"rounds": rounds, "statuses": statuses, "rejected": rejected, "held": held,
            "stable": res.stable, "message": res.message.split(":")[0]}


def test_a_perturbation_far_below_the_noise_changes_no_decision_and_no_estimate():
    from threadpoolctl import threadpool_limits

    from lp.camera import Camera
    from lp.image.measure import MeasureOptions, measure, perturb_part_values
    from lp.image.photometry import FittedShading
    from test_measure import BACKGROUND, CASES, render, result, scene_of

    case = "cylinder sharp"
    base, truth = result(case)  # shared with tests/test_measure.py when both run in one process
    sc, blur, noise, clutter, seed = CASES[case]
    part, cams = scene_of(sc)
    _, truth_b = part.variables()
    imgs = [render(part, c, "shaded", values=truth_b, blur_px=blur, noise_gray=noise, clutter=clutter,
                   background=BACKGROUND, seed=[seed, i]).image for i, c in enumerate(cams)]
    np.testing.assert_array_equal(imgs[0], base.images[0])
    start = perturb_part_values(part, truth_b, np.random.default_rng(seed), angle_deg=3.0, fraction=0.03)
    moved = [Camera(replace(c.intrinsics, cx=c.intrinsics.cx + 1e-9), c.pose, name=c.name) for c in cams]
    opt = MeasureOptions(synthesize=FittedShading(part, {c.name: im for c, im in zip(cams, imgs)}),
                         held_at="design", max_rounds=8)
    with threadpool_limits(limits=1):
        other = measure(part, moved, imgs, start, opt)
    a, b = _decisions(base), _decisions(other)
    for key in a:
        assert a[key] == b[key], (key, a[key], b[key])
    za, zb = z_scores(base, truth), z_scores(other, truth_b)
    assert set(za) == set(zb) and len(za) == 7
    worst = max(za, key=lambda k: abs(za[k] - zb[k]))
    assert abs(za[worst] - zb[worst]) < 0.01, (worst, za, zb)
    assert abs(base.solution.sigma0 - other.solution.sigma0) < 1e-4 * base.solution.sigma0


def test_the_shading_does_not_depend_on_the_diagonals_the_mesher_chose():
    """lp.image.photometry.lambert_layers of the fixtures' cylinder (one camera of tests/test_measure.py)
    at two sets of values 1e-12 apart, on either side of the mesher's ties: the tessellations differ
    (the triangles of the side's rectangles run along the other diagonal) but the shading does not."""
    from lp.image.photometry import lambert_layers
    from lp.sim.render import as_shape, mesh_shape, mesh_tolerance
    from test_measure import scene_of

    part, cams = scene_of("cylinder")
    cam = cams[0]
    _, vals = part.variables()
    var = next(iter(vals))
    # the values of round 3 of "cylinder sharp" in its left camera, as the two OpenBLAS environments
    # had them (the ambient value: rotation matrix, centre, radius, height)
    x = np.array([0.999387953235309, -0.034981690597759095, -1.5844936670724452e-05, 0.034981688730570636,
                  0.9993879478237225, -0.00010582176575385924, 1.9537063010862193e-05, 0.0001052027152419248,
                  0.9999999942753459, -0.14809211155065086, 0.35544160306557254, -0.37015306326952646,
                  599.7965014307889, 800.3125732061392])
    y = np.array([0.9993879532353095, -0.0349816905977586, -1.584493667165975e-05, 0.03498168873057016,
                  0.9993879478237225, -0.0001058217657533812, 1.953706301178014e-05, 0.00010520271524141419,
                  0.9999999942753459, -0.1480921115502389, 0.35544160306493733, -0.37015306326912345,
                  599.7965014307888, 800.3125732061382])
    layers, tris = [], []
    for v in (x, y):
        w = vals.copy()
        w[var] = v
        shape = as_shape(part, w)
        mesh = mesh_shape(shape, mesh_tolerance(shape, cam, 0.05))
        tris.append({tuple(sorted(t)) for t in mesh.triangles})
        layers.append(lambert_layers(part, cam, w))
    (c1, s1), (c2, s2) = layers
    np.testing.assert_array_equal(c1, c2)
    assert np.abs(s1 - s2).max() < 1e-5, (np.abs(s1 - s2).max(), len(tris[0] ^ tris[1]))


def test_the_interior_of_the_shading_fit_changes_pixel_by_pixel_with_the_blur():
    """The gain and offset are fitted on the pixels more than 2 + 2σ_b px inside the part: a blur a
    hair either side of 0.5 px (where ⌈2 + 2σ_b⌉ jumped from 3 to 4 px) takes almost the same pixels
    and gives the same fit."""
    from lp.image.photometry import _gain_offset

    H = W = 120
    vv, uu = np.mgrid[0:H, 0:W]
    d = np.hypot(uu - 60.0, vv - 60.0)
    cover = np.clip(40.5 - d, 0.0, 1.0)
    S = np.where(cover > 0, np.sqrt(np.clip(1 - (d / 40.5) ** 2, 0, 1)), 0.0)
    rng = np.random.default_rng(3)
    observed = 50.0 * cover + 150.0 * S + (1 - cover) * 40.0 + rng.normal(0, 2.0, (H, W))
    full = cover > 0.999
    lo = _gain_offset(observed, cover, S, 0.5 - 1e-9, full)
    hi = _gain_offset(observed, cover, S, 0.5 + 1e-9, full)
    assert abs(lo[3] - hi[3]) <= 8, (lo, hi)  # pixels used: a few, not a ring of them
    assert abs(lo[0] - hi[0]) < 0.02 and abs(lo[1] - hi[1]) < 0.02, (lo, hi)


def test_tied_parameters_of_the_rank_check_are_taken_in_the_order_listed():
    """The hidden cylinder 1 of the Table 11 object: four parameters (X0, Y0, Z0, radius) that each take
    0.75 of a 3-dimensional null space. Whatever basis of it the eigensolver returns and whatever
    round-off is added, the pivoting takes them in the order listed."""
    from lp.image.holds import pivot_order

    rng = np.random.default_rng(5)
    ones = np.ones((4, 1)) / 2.0
    basis = np.linalg.svd(np.eye(4) - ones @ ones.T)[0][:, :3]  # orthonormal, orthogonal to (1, 1, 1, 1)
    orders = set()
    for _ in range(20):
        Q = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        null = basis @ Q + 1e-12 * rng.normal(size=(4, 3))
        orders.add(tuple(pivot_order(null.T)))
    assert orders == {(0, 1, 2, 3)}, orders
