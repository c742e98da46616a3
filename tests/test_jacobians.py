"""Every observation type's symbolic Jacobian against central differences of its residual.

The differences go through the *numeric* retraction (exact exponential map), so these tests also
check that each variable's symbolic retraction is right to first order.
"""
import numpy as np
import pytest

from lp.camera import Camera, Intrinsics, Pose
from lp.curves import CircleCurve, LineCurve
from lp.observations import (ControlPoints, CurvePoints, DistancePrior, ImagedPoints, TiePoints,
                             ValuePrior, View)
from lp.problem import Problem
from lp.variables import CircleVar, IntrinsicsVar, LineVar, Point3Var, PoseVar, Values


def _camera(rng, name):
    intr = Intrinsics(fx=1500 + 50 * rng.normal(), fy=1480 + 50 * rng.normal(), cx=640 + 5 * rng.normal(),
                      cy=480 + 5 * rng.normal(), skew=0.7, k1=-0.08, k2=0.02, k3=-0.004, p1=3e-4, p2=-2e-4,
                      width=1280, height=960)
    C = np.array([rng.uniform(-300, 300), -700 + rng.uniform(-50, 50), 400 + rng.uniform(-50, 50)])
    return Camera(intr, Pose.look_at(C, rng.normal(scale=10, size=3)), name=name)


@pytest.fixture
def setup():
    rng = np.random.default_rng(42)
    cams = [_camera(rng, "a"), _camera(rng, "b")]
    vals = Values()
    views = []
    for c in cams:
        iv, pv = IntrinsicsVar(c.name), PoseVar(c.name)
        vals[iv] = IntrinsicsVar.value_from(c.intrinsics)
        vals[pv] = PoseVar.value_from_pose(c.pose)
        views.append(View(c.name, iv, pv, 1280, 960))
    return rng, cams, views, vals


def _whitened_residuals(an, values, latents):
    """Whitened residual rows of every batch, through the blocks kernels (numeric)."""
    out = []
    for part, run, _ in an.parts:
        run.set_state([values[v] for v in part.global_vars()], latents.get(part))
        out.append(run.blocks()[0])
    for tie in an.ties:
        for part, run, _ in an.tie_parts[tie]:
            run.set_state([values[v] for v in part.global_vars()], None)
            run.lat[: part.n] = latents[tie][tie.point_index[part.rows]]
            out.append(run.blocks()[0])
    return out


def _check_global_jacobians(an, values, latents, h=1e-4, rtol=1e-6):
    parts = [(p, r, g) for p, r, g in an.parts]
    for tie in an.ties:
        parts += an.tie_parts[tie]
    jac = []
    for part, run, gidx in parts:
        if part in latents:
            run.set_state([values[v] for v in part.global_vars()], latents[part])
        else:
            run.set_state([values[v] for v in part.global_vars()], None)
            if hasattr(part, "owner"):
                run.lat[: part.n] = latents[part.owner][part.owner.point_index[part.rows]]
        jac.append(run.blocks())
    checked = 0
    for var in an.vars:
        for i in range(var.tangent_dim):
            d = np.zeros(var.tangent_dim)
            d[i] = h
            vp, vm = values.copy(), values.copy()
            vp[var] = var.retract(values[var], d)
            vm[var] = var.retract(values[var], -d)
            rp = _whitened_residuals(an, vp, latents)
            rm = _whitened_residuals(an, vm, latents)
            col = an.offset[var] + i
            for (part, _, gidx), (r, Jg, Jl), a, b in zip(parts, jac, rp, rm):
                num = (a - b) / (2 * h)
                where = np.flatnonzero(gidx == col)
                ana = Jg[:, :, where[0]] if where.size else np.zeros_like(num)
                scale = max(np.abs(ana).max(), 1e-8)
                assert np.abs(num - ana).max() <= rtol * scale + 1e-7, (part.label, var.label, var.tangent_names[i])
                checked += 1
    return checked


def _check_latent_jacobians(an, values, latents, h=1e-4, rtol=1e-6):
    for part, run, _ in an.parts:
        if part.latent_dim == 0:
            continue
        run.set_state([values[v] for v in part.global_vars()], latents[part])
        _, _, Jl = run.blocks()
        for j in range(part.latent_dim):
            lp_, lm_ = dict(latents), dict(latents)
            lp_[part] = latents[part].copy()
            lm_[part] = latents[part].copy()
            lp_[part][:, j] += h
            lm_[part][:, j] -= h
            k = [p for p, _, _ in an.parts].index(part)
            num = (_whitened_residuals(an, values, lp_)[k] - _whitened_residuals(an, values, lm_)[k]) / (2 * h)
            assert np.allclose(num, Jl[:, :, j], rtol=rtol, atol=1e-9 + rtol * np.abs(Jl).max())


def test_control_points_jacobian(setup):
    rng, cams, views, vals = setup
    P = rng.normal(scale=50, size=(20, 3))
    obs = [ControlPoints(v, P, c.project(P) + rng.normal(scale=0.5, size=(20, 2)), 0.5) for v, c in zip(views, cams)]
    an = Problem(obs).analyze()
    # every tangent component of both cameras checked against both batches (zero where unrelated)
    assert _check_global_jacobians(an, vals, {}) == 2 * 16 * 2


def test_curve_points_line_and_circle_jacobian(setup):
    rng, cams, views, vals = setup
    line, circ = LineVar("l"), CircleVar("c")
    vals[line] = LineVar.value_from([10, -5, 20], [1, 0.3, 0.2])
    vals[circ] = CircleVar.value_from([5, 5, 30], [0.2, 0.1, 1.0], 40)
    obs = []
    for v, c in zip(views, cams):
        for curve, tr in ((LineCurve(line), (-60, 60)), (CircleCurve(circ), (0, 6.28))):
            t = rng.uniform(*tr, size=15)
            q = c.project(curve.points([vals[x] for x in curve.vars], t)) + rng.normal(scale=0.3, size=(15, 2))
            obs.append(CurvePoints(v, curve, q, np.diag([0.3, 0.5]) ** 2, t0=t + 0.01))
    an = Problem(obs).analyze()
    latents = {p: p.t0 for p, _, _ in an.parts}
    assert _check_global_jacobians(an, vals, latents) > 0
    _check_latent_jacobians(an, vals, latents)


def test_tie_points_jacobian(setup):
    rng, cams, views, vals = setup
    X = rng.normal(scale=40, size=(8, 3))
    rows_v, rows_p, q = [], [], []
    for v, c in zip(views, cams):
        rows_v += [v] * 8
        rows_p += list(range(8))
        q.append(c.project(X) + rng.normal(scale=0.4, size=(8, 2)))
    tie = TiePoints(rows_v, rows_p, np.vstack(q), 0.4)
    an = Problem([tie]).analyze()
    lat = {tie: X + 0.1}
    assert _check_global_jacobians(an, vals, lat) > 0
    # latent X: differences of the tie rows
    for j in range(3):
        for part, run, _ in an.tie_parts[tie]:
            run.set_state([vals[v] for v in part.global_vars()], None)
            run.lat[: part.n] = lat[tie][tie.point_index[part.rows]]
            _, _, Jl = run.blocks()
            res = []
            for s in (+1, -1):
                Xs = lat[tie].copy()
                Xs[:, j] += s * 1e-4
                run.lat[: part.n] = Xs[tie.point_index[part.rows]]
                res.append(run.blocks()[0])
            num = (res[0] - res[1]) / 2e-4
            assert np.abs(num - Jl[:, :, j]).max() <= 1e-6 * np.abs(Jl).max() + 1e-7


def test_imaged_point_and_priors_jacobian(setup):
    rng, cams, views, vals = setup
    pa, pb, circ = Point3Var("a"), Point3Var("b"), CircleVar("c")
    vals[pa] = np.array([1.0, 2.0, 3.0])
    vals[pb] = np.array([40.0, -2.0, 10.0])
    vals[circ] = CircleVar.value_from([5, 5, 30], [0.2, 0.1, 1.0], 40)
    obs = [ImagedPoints(v, p, c.project(vals[p][None]) + 0.2, 0.3) for v, c in zip(views, cams) for p in (pa, pb)]
    priors = [DistancePrior(pa, pb, 40.0, 0.01), DistancePrior(pa, circ, 30.0, 0.1),
              ValuePrior(circ, "radius", 41.0, 0.5), ValuePrior(views[0].pose, "omega", 10.0, 0.1)]
    an = Problem(obs, priors=priors).analyze()
    assert _check_global_jacobians(an, vals, {}) > 0
    for pr, fn, gidx in an.prior_fns:
        r0, J = fn(*[vals[v] for v in pr.vars])
        J = np.asarray(J).reshape(-1)
        k = 0
        for var in pr.vars:
            for i in range(var.tangent_dim):
                d = np.zeros(var.tangent_dim)
                d[i] = 1e-6
                args_p = [var.retract(vals[v], d) if v is var else vals[v] for v in pr.vars]
                args_m = [var.retract(vals[v], -d) if v is var else vals[v] for v in pr.vars]
                num = (float(fn(*args_p)[0]) - float(fn(*args_m)[0])) / 2e-6
                assert abs(num - J[k]) <= 1e-6 * max(abs(J).max(), 1.0), (pr.label, var.label, i)
                k += 1
