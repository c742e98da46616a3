"""Benchmark: a cylinder fitted to non-corresponding points on its two rim circles in two views.

lp (compiled casadi kernels, Schur elimination of every point's curve parameter t) against
scipy.optimize.least_squares(method="trf") with an analytic sparse Jacobian coded in numpy, on the
same residuals (7 cylinder parameters + one latent t per image point) from the same start.

It also shows lp's extension mechanism: a new global variable type (:class:`CylinderVar`) and a new
curve on it (:class:`CylinderRim`), defined here, outside the package.

    .venv/bin/python benchmarks/cylinder_rims.py --n 1000,10000,100000,1000000 --repeats 3

Both solvers are timed single-threaded (BLAS pinned to one thread with threadpoolctl, lp's kernel
threads LP_THREADS=1), and again with the default threads (labelled as such). Per N it prints lp's
time per iteration; over the sweep, the fit per-iteration time = fixed + per point × N.

The last line printed is JSON (see benchmarks/README.md).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.optimize
import scipy.sparse
from threadpoolctl import threadpool_limits

from lp.curves import Curve, circle_init_t
from lp.observations import CurvePoints, View
from lp.problem import Problem, SolveOptions
import lp.solution  # noqa: F401  (solve() imports it, and scipy.stats, on first use: keep that out of the timing)
from lp.rotations import exp_so3
from lp.sim.curves import stereo_cameras
from lp.variables import (
    IntrinsicsVar, PoseVar, Values, Var, flat3, frame_from_axis, mat3, orthonormalize, skew_sym,
)

# ------------------------------------------------------------------------------------------------
# the extension: a cylinder variable and its rim curves
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class CylinderVar(Var):
    """A finite right circular cylinder: base centre, unit axis, radius R and height H (7 dof).

    Ambient (14): R_world_cyl row-major (the axis is its third column, the first two span the base
    plane), base centre, R, H. Tangent (7): base centre shift (world), tilts of the axis about the
    frame's u and v axes (R_world_cyl <- R_world_cyl Exp((tilt_u, tilt_v, 0))), R, H. The spin about
    the axis is not a parameter: it only shifts every rim point's own angle t.
    """

    kind = "cylinder"
    ambient_dim = 14
    tangent_names = ("X", "Y", "Z", "tilt_u", "tilt_v", "R", "H")
    tangent_units = ("mm", "mm", "mm", "rad", "rad", "mm", "mm")
    additive = (9, 10, 11, None, None, 12, 13)
    present_names = ("X", "Y", "Z", "ax", "ay", "az", "R", "H")
    present_units = ("mm", "mm", "mm", "", "", "", "mm", "mm")

    def describe(self, i):
        if i < 3:
            return f"the base centre {self.tangent_names[i]} of {self.label}"
        if i < 5:
            return f"the axis of {self.label} (tilt about its {'uv'[i - 3]} axis)"
        return f"the {'radius' if i == 5 else 'height'} of {self.label}"

    @staticmethod
    def value_from(base, axis, radius, height) -> np.ndarray:
        return np.concatenate([frame_from_axis(axis).reshape(9), np.asarray(base, float).reshape(3),
                               [float(radius), float(height)]])

    @staticmethod
    def split(value):
        """(base centre, unit axis, R, H, R_world_cyl) of an ambient value."""
        value = np.asarray(value, float)
        Rw = value[:9].reshape(3, 3)
        return value[9:12], Rw[:, 2], value[12], value[13], Rw

    def check_value(self, value):
        v = super().check_value(value)
        v[:9] = orthonormalize(v[:9].reshape(3, 3)).reshape(9)
        if v[12] <= 0 or v[13] <= 0:
            raise ValueError(f"{self.label}: radius and height must be positive")
        return v

    def retract(self, value, delta):
        Rw = value[:9].reshape(3, 3)
        Rn = Rw @ exp_so3(np.array([delta[3], delta[4], 0.0]))
        return np.concatenate([Rn.reshape(9), value[9:12] + delta[:3], [value[12] + delta[5], value[13] + delta[6]]])

    def retract_sym(self, value, delta):
        Rw = mat3(value)
        Rn = Rw @ (ca.SX.eye(3) + skew_sym(ca.vertcat(delta[3], delta[4], 0)))
        return ca.vertcat(flat3(Rn), value[9:12] + delta[0:3], value[12] + delta[5], value[13] + delta[6])

    def present_sym(self, value, chart=None):
        Rw = mat3(value)
        return ca.vertcat(value[9], value[10], value[11], Rw[0, 2], Rw[1, 2], Rw[2, 2], value[12], value[13])

    def point_sym(self, value):
        """The base centre (for distance priors)."""
        return value[9:12]


class CylinderRim(Curve):
    """Rim circle ``end`` (0 base, 1 top) of a :class:`CylinderVar`:
    P(t) = base + end·H·axis + R (cos t · u + sin t · v)."""

    def __init__(self, cyl: CylinderVar, end: int, name: str | None = None):
        if end not in (0, 1):
            raise ValueError("end must be 0 (base) or 1 (top)")
        self.vars = (cyl,)
        self.end = end
        self.name = name or f"{cyl.name} rim {end}"

    def cache_key(self):
        # the two rims have different symbolic forms: the end must be part of the kernel cache key
        return (self.end,)

    def point_sym(self, values, t, center=None):
        v = values[0]
        u = ca.vertcat(v[0], v[3], v[6])
        w = ca.vertcat(v[1], v[4], v[7])
        n = ca.vertcat(v[2], v[5], v[8])
        h = v[13] if self.end else 0  # the base rim does not depend on H (lp densifies kernel outputs)
        return v[9:12] + h * n + v[12] * (ca.cos(t) * u + ca.sin(t) * w)

    def init_t(self, values, origin, directions):
        base, n, _, H, Rw = CylinderVar.split(values[0])
        return circle_init_t(base + self.end * H * n, Rw, origin, directions)

    def t_range(self, values, center=None):
        """The whole circle (the solver's global re-association searches it)."""
        return (-np.pi, np.pi)


# ------------------------------------------------------------------------------------------------
# scene
# ------------------------------------------------------------------------------------------------

F_PX, W_PX, H_PX = 1600.0, 1024, 1024
SIGMA = 0.3
R_TRUE, H_TRUE = 50.0, 80.0
DISTANCE = 450.0


def make_scene(n_total: int, rng: np.random.Generator):
    base = np.array([0.0, 0.0, 0.0])
    axis = np.array([0.05, -0.03, 1.0])
    axis /= np.linalg.norm(axis)
    cams = stereo_cameras(base + 0.5 * H_TRUE * axis, DISTANCE, 30.0, F_PX, W_PX, H_PX)
    Rw = frame_from_axis(axis)
    truth_cyl = np.concatenate([Rw.reshape(9), base, [R_TRUE, H_TRUE]])
    counts = np.full(4, n_total // 4)
    counts[: n_total - counts.sum()] += 1
    blocks = []  # (camera, end, q, t_true)
    k = 0
    for cam in cams:
        for end in (0, 1):
            m = counts[k]
            k += 1
            ts, qs = [], []
            got = 0
            while got < m:
                t = rng.uniform(0, 2 * np.pi, size=2 * (m - got) + 8)
                radial = np.outer(np.cos(t), Rw[:, 0]) + np.outer(np.sin(t), Rw[:, 1])
                p = base + end * H_TRUE * axis + R_TRUE * radial
                keep = cam.pose.to_cam(p)[:, 2] > 0
                if end == 0:  # the far half of the base rim is hidden by the cylinder itself
                    keep &= np.einsum("ij,ij->i", radial, cam.pose.C_world - p) > 0
                q = cam.project(p)
                keep &= (q[:, 0] >= -0.5) & (q[:, 0] <= W_PX - 0.5) & (q[:, 1] >= -0.5) & (q[:, 1] <= H_PX - 0.5)
                ts.append(t[keep])
                qs.append(q[keep])
                got += int(keep.sum())
            t = np.concatenate(ts)[:m]
            q = np.concatenate(qs)[:m] + rng.normal(0.0, SIGMA, size=(m, 2))
            blocks.append((cam, end, q, t))
    return cams, truth_cyl, blocks


def perturbed_start(truth_cyl: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    Rw = truth_cyl[:9].reshape(3, 3)
    ax = rng.normal(size=3)
    ax /= np.linalg.norm(ax)
    Rn = exp_so3(np.radians(2.0) * ax) @ Rw  # the axis turns by up to 2 degrees
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    base = truth_cyl[9:12] + 5.0 * d
    return np.concatenate([Rn.reshape(9), base, [truth_cyl[12] * 1.02, truth_cyl[13] * 0.99]])


# ------------------------------------------------------------------------------------------------
# lp
# ------------------------------------------------------------------------------------------------


def build_lp(cams, blocks):
    cyl = CylinderVar("cylinder")
    rims = {0: CylinderRim(cyl, 0), 1: CylinderRim(cyl, 1)}
    views, known = {}, Values()
    for c in cams:
        iv, pv = IntrinsicsVar(c.name), PoseVar(c.name)
        known[iv] = IntrinsicsVar.value_from(c.intrinsics)
        known[pv] = PoseVar.value_from_pose(c.pose)
        views[c.name] = View(c.name, iv, pv, W_PX, H_PX)
    obs = [CurvePoints(views[cam.name], rims[end], q, SIGMA) for cam, end, q, _ in blocks]
    fixed = [v.intrinsics for v in views.values()] + [v.pose for v in views.values()]
    return cyl, Problem(obs, fixed=fixed), known


# ------------------------------------------------------------------------------------------------
# scipy: the same residuals, x = (7 tangent increments of the cylinder about its start, t_1..t_N)
# ------------------------------------------------------------------------------------------------


def _right_jacobian_so3(w):
    th = np.linalg.norm(w)
    K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if th < 1e-8:
        return np.eye(3) - 0.5 * K + K @ K / 6.0
    return np.eye(3) - (1 - np.cos(th)) / th**2 * K + (th - np.sin(th)) / th**3 * (K @ K)


class ScipyCylinder:
    """Residuals r = (q_pred − q_obs)/σ (2N) and their analytic CSR Jacobian (2N × (7+N))."""

    def __init__(self, cyl0: np.ndarray, blocks):
        self.cyl0 = cyl0.copy()
        self.R0 = cyl0[:9].reshape(3, 3)
        self.blocks = []
        start = 0
        for cam, end, q, _ in blocks:
            m = len(q)
            fx, fy, cx, cy = cam.intrinsics.fx, cam.intrinsics.fy, cam.intrinsics.cx, cam.intrinsics.cy
            self.blocks.append((slice(start, start + m), float(end), q, cam.pose.R_cam_world, cam.pose.C_world,
                                fx, fy, cx, cy))
            start += m
        self.n = start
        n = self.n
        idx = np.empty((2 * n, 8), np.int64)
        idx[:, :7] = np.arange(7)
        idx[:, 7] = 7 + np.repeat(np.arange(n), 2)
        self.indices = idx.reshape(-1)
        self.indptr = np.arange(0, 16 * n + 1, 8, dtype=np.int64)

    def cylinder(self, x):
        Rw = self.R0 @ exp_so3(np.array([x[3], x[4], 0.0]))
        return np.concatenate([Rw.reshape(9), self.cyl0[9:12] + x[:3], [self.cyl0[12] + x[5], self.cyl0[13] + x[6]]])

    def init_t(self, cyl):
        """Same closed form as lp: the rim plane hit by each pixel's ray (no distortion here)."""
        base, n_ax, _, H, Rw = CylinderVar.split(cyl)
        t = np.empty(self.n)
        for sl, end, q, Rc, C, fx, fy, cx, cy in self.blocks:
            d = np.column_stack([(q[:, 0] - cx) / fx, (q[:, 1] - cy) / fy, np.ones(len(q))])
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            t[sl] = circle_init_t(base + end * H * n_ax, Rw, C, d @ Rc)
        return t

    def _geometry(self, x):
        w = np.array([x[3], x[4], 0.0])
        Rw = self.R0 @ exp_so3(w)
        return w, Rw, self.cyl0[9:12] + x[:3], self.cyl0[12] + x[5], self.cyl0[13] + x[6], x[7:]

    def fun(self, x):
        _, Rw, base, rad, H, t = self._geometry(x)
        u, v, ax = Rw[:, 0], Rw[:, 1], Rw[:, 2]
        ct, st = np.cos(t), np.sin(t)
        r = np.empty((self.n, 2))
        for sl, end, q, Rc, C, fx, fy, cx, cy in self.blocks:
            p = base + end * H * ax + rad * (np.outer(ct[sl], u) + np.outer(st[sl], v))
            pc = (p - C) @ Rc.T
            iz = 1.0 / pc[:, 2]
            r[sl, 0] = (fx * pc[:, 0] * iz + cx - q[:, 0]) / SIGMA
            r[sl, 1] = (fy * pc[:, 1] * iz + cy - q[:, 1]) / SIGMA
        return r.reshape(-1)

    def jac(self, x, *args):
        w, Rw, base, rad, H, t = self._geometry(x)
        u, v, ax = Rw[:, 0], Rw[:, 1], Rw[:, 2]
        Jr = _right_jacobian_so3(w)[:, :2]  # d(rotation in the cylinder frame)/d(tilt_u, tilt_v)
        ct, st = np.cos(t), np.sin(t)
        J = np.empty((self.n, 2, 8))
        for sl, end, q, Rc, C, fx, fy, cx, cy in self.blocks:
            c, s = ct[sl], st[sl]
            m = len(c)
            radial = np.outer(c, u) + np.outer(s, v)
            p = base + end * H * ax + rad * radial
            pc = (p - C) @ Rc.T
            iz = 1.0 / pc[:, 2]
            xn, yn = pc[:, 0] * iz, pc[:, 1] * iz
            # dq/dp_world / sigma (m, 2, 3)
            A = np.empty((m, 2, 3))
            A[:, 0, :] = (fx / SIGMA) * iz[:, None] * (Rc[0] - xn[:, None] * Rc[2])
            A[:, 1, :] = (fy / SIGMA) * iz[:, None] * (Rc[1] - yn[:, None] * Rc[2])
            # dp/d(X, Y, Z, tilt_u, tilt_v, R, H, t) (m, 3, 8)
            D = np.empty((m, 3, 8))
            D[:, :, 0:3] = np.eye(3)
            mc = np.column_stack([rad * c, rad * s, np.full(m, end * H)])  # the point in the cylinder frame
            for k in range(2):  # d p / d tilt_k = R_world_cyl (xi_k x m)
                D[:, :, 3 + k] = np.cross(Jr[:, k], mc) @ Rw.T
            D[:, :, 5] = radial
            D[:, :, 6] = end * ax
            D[:, :, 7] = rad * (np.outer(-s, u) + np.outer(c, v))
            J[sl] = A @ D
        n = self.n
        return scipy.sparse.csr_matrix((J.reshape(-1), self.indices, self.indptr), shape=(2 * n, 7 + n))

    def solve(self):
        x0 = np.zeros(7 + self.n)
        x0[7:] = self.init_t(self.cyl0)
        # scipy's default tolerances (1e-8) already give R and H equal to lp's to ~1e-9 relative
        res = scipy.optimize.least_squares(self.fun, x0, jac=self.jac, method="trf", x_scale="jac")
        return res, self.cylinder(res.x)


# ------------------------------------------------------------------------------------------------
# comparison
# ------------------------------------------------------------------------------------------------


def errors(cyl, truth):
    b, a, R, H, _ = CylinderVar.split(cyl)
    bt, at, Rt, Ht, _ = CylinderVar.split(truth)
    ang = np.degrees(np.arccos(min(1.0, abs(float(a @ at)))))
    return {"dR": R - Rt, "dH": H - Ht, "dc": float(np.linalg.norm(b - bt)), "dax_deg": ang}


def _timed(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return times, out


def run_one(n, repeats, seed, lp_options, scipy_max_n, default_threads):
    """One N: lp and scipy single-threaded (BLAS pinned to 1 thread by threadpoolctl, LP_THREADS=1),
    then, with ``default_threads``, both with the default threads (lp's kernel threads and the BLAS's)."""
    rng = np.random.default_rng(seed)
    cams, truth, blocks = make_scene(n, rng)
    start = perturbed_start(truth, rng)
    cyl, prob, known = build_lp(cams, blocks)
    t0 = time.perf_counter()
    an = prob.analyze()
    t_analyze = time.perf_counter() - t0
    init = known.copy()
    init[cyl] = start
    local = dataclasses.replace(lp_options, max_reassociations=0)
    sp = ScipyCylinder(start, blocks) if n <= scipy_max_n else None
    out = {"n": n, "analyze_s": t_analyze}
    os.environ["LP_THREADS"] = "1"
    with threadpool_limits(1):
        an.solve(init, lp_options)  # the first solve waits for the compiler: not timed
        lp_times, sol = _timed(lambda: an.solve(init, lp_options), repeats)
        local_times, _ = _timed(lambda: an.solve(init, local), repeats)
        if sp is not None:
            sp_times, (res, sp_cyl) = _timed(sp.solve, repeats)
    del os.environ["LP_THREADS"]
    if default_threads:
        lp_def, _ = _timed(lambda: an.solve(init, lp_options), repeats)
        if sp is not None:
            sp_def, _ = _timed(sp.solve, repeats)
        out.update(lp_default_s=float(np.median(lp_def)),
                   scipy_default_s=float(np.median(sp_def)) if sp is not None else float("nan"))
    lp_cyl = sol.values[cyl]
    e_lp = errors(lp_cyl, truth)
    out.update({
        "lp_s": float(np.median(lp_times)), "lp_local_s": float(np.median(local_times)), "lp_times": lp_times,
        "lp_it": sol.iterations, "lp_eval": sol.n_evaluations, "lp_converged": sol.converged, "lp_msg": sol.message,
        "e_lp": e_lp, "cost_lp": sol.cost, "sigma_R": float(sol.sigma(cyl)[5]),
    })
    out["lp_ms_per_it"] = 1e3 * out["lp_s"] / max(sol.iterations, 1)
    out["lp_fastest_ms_per_it"] = 1e3 * min(lp_times) / max(sol.iterations, 1)
    if sp is not None:
        out.update({
            "scipy_s": float(np.median(sp_times)), "scipy_times": sp_times, "sp_it": int(res.njev),
            "sp_nfev": int(res.nfev), "sp_status": int(res.status), "e_sp": errors(sp_cyl, truth),
            "cost_sp": 2.0 * res.cost,  # scipy's cost is half the sum of squares
            "R_rel_diff": abs(lp_cyl[12] - sp_cyl[12]) / lp_cyl[12],
            "H_rel_diff": abs(lp_cyl[13] - sp_cyl[13]) / lp_cyl[13],
        })
    return out


def environment_lines(threads_note):
    import casadi
    import scipy
    from threadpoolctl import threadpool_info

    import lp.kernels

    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:  # pragma: no cover
        pass
    blas = ", ".join(sorted({f"{i['internal_api']} {i.get('version')} ({i['num_threads']} threads by default)"
                             for i in threadpool_info() if i["user_api"] == "blas"}))
    return [f"python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
            f"casadi {casadi.__version__}; {os.cpu_count()} CPUs: {cpu}",
            f"BLAS: {blas}; lp kernels: {' '.join(lp.kernels.cflags())}, {' '.join(lp.kernels.cflags(hot=True))} for batches "
            f"of >= {lp.kernels.HOT_ROWS} rows; cache {lp.kernels.cache_dir()}",
            threads_note,
            "the machine may be shared with other work: medians of the repeats, ratios from the same run"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", default="1000,10000,100000,1000000", help="comma-separated numbers of image points")
    ap.add_argument("--repeats", type=int, default=3, help="timed solves per N (median reported)")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--lp-xtol", type=float, default=None,
                    help="lp's SolveOptions.xtol (step in σ units of the parameters); default: lp's default")
    ap.add_argument("--scipy-max-n", type=float, default=1e6, help="run scipy only up to this N")
    ap.add_argument("--no-default-threads", action="store_true",
                    help="skip the second timing with the default BLAS and kernel threads")
    args = ap.parse_args(argv)
    lp_options = SolveOptions() if args.lp_xtol is None else SolveOptions(xtol=args.lp_xtol)
    ns = [int(float(s)) for s in args.n.split(",")]
    for line in environment_lines("single-threaded: BLAS pinned to 1 thread (threadpoolctl) for lp and scipy, "
                                  "lp's kernels LP_THREADS=1; 'default threads': neither pinned"):
        print(line)
    rows = [run_one(n, args.repeats, args.seed + n, lp_options, args.scipy_max_n, not args.no_default_threads)
            for n in ns]
    hdr = (f"{'N':>8} {'lp s':>8} {'ms/it':>7} {'fastest':>7} {'scipy s':>8} {'ratio':>6} {'it lp':>5} {'it sp':>5} "
           f"{'dR lp':>9} {'dR sp':>9} {'dH lp':>9} {'dH sp':>9} {'|ΔR|/R':>8} {'re-assoc':>8} "
           f"{'lp s dflt':>9} {'sp s dflt':>9} {'ratio dflt':>10}")
    print("\nsingle-threaded (both BLAS pinned to 1 thread, LP_THREADS=1); the last three columns: default threads")
    print(hdr)
    print("-" * len(hdr))
    nan = float("nan")
    for r in rows:
        a, b = r["e_lp"], r.get("e_sp", {"dR": nan, "dH": nan})
        sp_s = r.get("scipy_s", nan)
        print(f"{r['n']:>8d} {r['lp_s']:8.4f} {r['lp_ms_per_it']:7.2f} {r['lp_fastest_ms_per_it']:7.2f} {sp_s:8.4f} {sp_s / r['lp_s']:6.1f} "
              f"{r['lp_it']:>5d} {r.get('sp_it', 0):>5d} {a['dR']:9.5f} {b['dR']:9.5f} {a['dH']:9.5f} {b['dH']:9.5f} "
              f"{r.get('R_rel_diff', nan):8.1e} {r['lp_s'] / r['lp_local_s']:8.2f} "
              f"{r.get('lp_default_s', nan):9.4f} {r.get('scipy_default_s', nan):9.4f} "
              f"{r.get('scipy_default_s', nan) / r.get('lp_default_s', nan):10.1f}")
    print("ms/it = lp's median solve time / its iterations (fastest: the fastest solve's); ratio = scipy s / lp s "
          "(medians, single-threaded);")
    print("it sp = scipy Jacobian evaluations (its iterations), |ΔR|/R = relative lp - scipy difference of R;")
    print("re-assoc = lp's time / lp's time without the global re-association of t (max_reassociations = 0);")
    print("dflt = default threads (lp's kernel threads = CPUs, BLAS unpinned): labelled, not the claim")
    for r in rows:
        print(f"N={r['n']}: analyze {r['analyze_s']:.2f} s, lp times {['%.4f' % t for t in r['lp_times']]}, "
              f"{r['lp_eval']} evaluations, cost lp {r['cost_lp']:.6g}, sigma_R {r['sigma_R']:.2e} mm, lp: {r['lp_msg']}"
              + (f"; scipy times {['%.3f' % t for t in r['scipy_times']]}, cost {r['cost_sp']:.6g}, nfev {r['sp_nfev']} "
                 f"status {r['sp_status']}" if "scipy_s" in r else "; scipy not run"))
        if not r["lp_converged"]:
            print(f"WARNING: lp did not converge at N={r['n']}: {r['lp_msg']}")
        if r.get("R_rel_diff", 0) > 1e-6 or r.get("H_rel_diff", 0) > 1e-6:
            print(f"WARNING: lp and scipy disagree at N={r['n']}: R rel {r['R_rel_diff']:.2e}, H rel {r['H_rel_diff']:.2e}")
    # per-iteration time = fixed + per point * N, fitted with relative weights (every N counts alike), on
    # the fastest solves (the least disturbed by other work on the machine)
    fit = None
    if len(rows) >= 2:
        N = np.array([r["n"] for r in rows], float)
        t = np.array([min(r["lp_times"]) / max(r["lp_it"], 1) for r in rows])
        A = np.column_stack([np.ones_like(N), N]) / t[:, None]
        (fixed, per_point), *_ = np.linalg.lstsq(A, np.ones_like(N), rcond=None)
        worst = float(np.max(np.abs((fixed + per_point * N) / t - 1)))
        fit = (fixed, per_point, worst)
        print(f"per-iteration time (fastest solves) = {fixed * 1e3:.3f} ms + {per_point * 1e9:.1f} ns x N "
              f"(worst relative misfit over the sweep {worst:.1%})")
    last = max(rows, key=lambda r: r["n"])
    ref = min(rows, key=lambda r: abs(r["n"] - 100000))
    print(json.dumps({"n": last["n"], "lp_s": round(last["lp_s"], 5), "scipy_s": round(last.get("scipy_s", nan), 5),
                      "ratio": round(last.get("scipy_s", nan) / last["lp_s"], 2), "lp_iterations": last["lp_it"],
                      "ms_per_iteration_1e5": round(ref["lp_ms_per_it"], 3) if ref["n"] == 100000 else None,
                      "ratio_1e5": round(ref.get("scipy_s", nan) / ref["lp_s"], 2) if ref["n"] == 100000 else None,
                      "ratio_default_threads_1e5": round(ref.get("scipy_default_s", nan) / ref.get("lp_default_s", nan), 2)
                      if ref["n"] == 100000 else None,
                      "reassociation_ratio": round(last["lp_s"] / last["lp_local_s"], 3),
                      "fixed_ms_per_iteration": round(fit[0] * 1e3, 4) if fit else None,
                      "ns_per_point_per_iteration": round(fit[1] * 1e9, 2) if fit else None}))


if __name__ == "__main__":
    main()
