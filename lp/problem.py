"""The adjustment problem: observations + priors, with fixed and equal parameters as *problem*
properties; ``analyze()`` before ``solve()`` (jaxls style).

Gauss-Newton (falling back to damping when a step fails; optionally Levenberg-Marquardt throughout)
with Schur elimination of every latent block:
a curve point's t (1x1 block, eliminated inside the compiled kernel) and a tie point's X (3x3 block,
eliminated in numpy over its rays). The reduced system holds only the free global parameters, so
time and memory per iteration grow linearly with the number of observations; the full Jacobian is
never formed. See docs/solver.md for the equations.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from lp.errors import DivergedError, ProblemError, UndeterminedError
from lp.kernels import BatchRunner, kernels_for, prior_function, run_buffers
from lp.observations import CurvePoints, ImageObservations, TiePoints
from lp.threads import blas_threads
from lp.variables import Values, Var

__all__ = [
    "Problem", "SolveOptions", "AnalyzedProblem", "IterationLog",
]


#: a diagonal element of the reduced normal matrix below this fraction of the largest one carries no
#: information (the relative round-off of a sum of squares with ~1e8 dynamic range of parameter units)
ZERO_INFORMATION = 1e-16


@dataclass
class SolveOptions:
    """Solver settings (one comment per field). Raises ValueError for an unknown ``method``."""

    #: "gn" (Gauss-Newton: undamped steps; a step that fails, to invalid or non-finite values or
    #: raising the cost, is rejected and the solve falls back to Levenberg-Marquardt damping from
    #: ``lm_lambda0`` until the damping decays below ``GN_UNDAMPED_BELOW``) or "lm"
    #: (Levenberg-Marquardt: every step damped, rejected when it fails)
    method: str = "gn"
    #: at most this many iterations; the solution then says it did not converge
    max_iterations: int = 50
    #: stop when the largest step, measured as its effect on the whitened residuals (σ units), is below this
    xtol: float = 1e-3
    #: stop when the relative decrease of the cost is below this
    ftol: float = 1e-14
    #: Levenberg-Marquardt's initial damping λ (relative to the normal matrix's diagonal); for "gn"
    #: the damping taken after its first failed step
    lm_lambda0: float = 1e-4
    #: relative eigenvalue of the scaled normal matrix under which a direction counts as undetermined
    rank_tol: float = 1e-12
    #: print one line per iteration (to stdout)
    verbose: bool = False
    #: passes of global re-association of the curve points' t allowed before convergence is declared
    #: (:meth:`AnalyzedProblem.reassociate`; 0: t is only refined locally, as before issue 16)
    max_reassociations: int = 10

    def __post_init__(self):
        if self.method not in ("gn", "lm"):
            raise ValueError(f"method must be 'gn' or 'lm', not {self.method!r}")


#: Gauss-Newton's fallback damping (SolveOptions.method "gn"), divided by 10 after each accepted step,
#: returns to 0 (undamped steps) when it would fall below this: the scaled normal matrix has a unit
#: diagonal, so a λ this small no longer shortens a step measurably
GN_UNDAMPED_BELOW = 1e-8

#: whitened cost (σ² units) by which a curve point's cost must drop, beyond 1e-9 of its cost, for its
#: t to move to another part of its curve (:meth:`AnalyzedProblem.reassociate`): above round-off
REASSOCIATION_MARGIN = 1e-10
#: largest image distance (px) between the samples of a curve searched by a re-association
REASSOCIATION_SPACING_PX = 0.5
#: samples nearest to a curve point (in pixels) among which another part of its curve is looked for
REASSOCIATION_NEIGHBOURS = 8
#: a curve point is searched when it is farther than this (px) from its foot, or its foot is this close
#: to another part of the curve in the image; "another part" is more than twice this away along the
#: curve in the image
REASSOCIATION_CROWD_PX = 3.0
#: during the iterations (not only at convergence) the curve points are re-associated after accepted
#: steps while the cost exceeds this many times the redundancy (a fit that many points may spoil)
REASSOCIATION_COST_RATIO = 1.5
#: ... and the step lowered the cost by less than this fraction (the iterations stall: the points on
#: the wrong part of their curve hold the fit)
REASSOCIATION_STALL = 0.5
#: most samples of one curve in one view per re-association
REASSOCIATION_MAX_SAMPLES = 200_000
#: most neighbours within REASSOCIATION_CROWD_PX looked up per sample for the crowding test: a sample
#: with this many is taken as crowded without listing them (where a curve runs into a vanishing point,
#: all pairs of its samples were ~10^9 pairs and a std::bad_alloc)
REASSOCIATION_CROWD_NEIGHBOURS = 64


@dataclass
class IterationLog:
    """One line of the iteration log."""

    #: 0 for the start, then 1, 2, ...
    iteration: int
    #: vᵀPv after the step (at the start: before any)
    cost: float
    #: the step's size as its largest effect on the whitened residuals (σ units)
    step_norm: float
    #: the damping λ of the step (0 for Gauss-Newton)
    damping: float
    #: False for a step rejected (the cost rose or became non-finite, or the step left the valid
    #: values); Gauss-Newton then continues damped
    accepted: bool = True
    #: curve points whose t was re-chosen on another part of their curve before this line's cost
    reassociated: int = 0


def _component_index(var: Var, comp) -> int:
    if isinstance(comp, (int, np.integer)):
        if not 0 <= comp < var.tangent_dim:
            raise ValueError(f"{var.label} has no component {comp}")
        return int(comp)
    if comp not in var.tangent_names:
        raise ValueError(f"{var.label} has no parameter {comp!r}; it has {', '.join(var.tangent_names)}")
    return var.tangent_names.index(comp)


class Problem:
    """An adjustment problem.

    Parameters
    ----------
    observations:
        image observation batches (ControlPoints, CurvePoints, TiePoints, ImagedPoints).
    priors:
        ValuePrior / DistancePrior residuals.
    fixed:
        what is held at its value: a Var (all of it) or ``(var, name_or_names)`` for components,
        e.g. ``(intr, ("k1", "k2", "k3", "p1", "p2", "skew"))``. Intrinsics are free unless fixed.
    equal:
        pairs ``((var_a, name_a), (var_b, name_b))`` of additive components estimated as one parameter
        (e.g. fx = fy, or the radius of two circles).
    """

    def __init__(self, observations, priors=(), fixed=(), equal=()):
        self.observations = list(observations)
        self.priors = list(priors)
        self.fixed = list(fixed)
        self.equal = list(equal)
        if not self.observations and not self.priors:
            raise ProblemError("the problem has no observations")

    def variables(self) -> list:
        """Every global variable, in order of first appearance."""
        seen = {}
        for obs in self.observations:
            parts = obs.parts() if isinstance(obs, TiePoints) else [obs]
            for p in parts:
                for v in p.global_vars():
                    seen.setdefault(v, None)
        for pr in self.priors:
            for v in pr.vars:
                seen.setdefault(v, None)
        return list(seen)

    def analyze(self) -> "AnalyzedProblem":
        """Index the parameters, build (and compile) the kernels, check the structure."""
        return AnalyzedProblem(self)


class AnalyzedProblem:
    """A problem ready to solve: parameter index, kernels and the free/fixed/equal map."""

    def __init__(self, problem: Problem):
        self.problem = problem
        self.vars = problem.variables()
        self.offset = {}
        n = 0
        for v in self.vars:
            self.offset[v] = n
            n += v.tangent_dim
        self.n_full = n
        self._build_free_map()
        self._build_parts()
        self.n_latent = sum(p.n * p.latent_dim for p, _, _ in self.parts if isinstance(p, CurvePoints))
        self.n_latent += sum(3 * t.n_points for t in self.ties)
        self.n_rows = 2 * sum(o.n for o in problem.observations) + len(problem.priors)
        self.dof = self.n_rows - self.n_free - self.n_latent
        self._tie_active = {t: np.ones(t.n_points, bool) for t in self.ties}
        self._grid_sizes = {}  # samples per curve observation in the last re-association (reassociate)

    # -- row weights (robust estimation, rejected observations) ------------------------------
    def runners_of(self, obs) -> list:
        """(runner, rows of obs) of every kernel batch that evaluates rows of an observation set."""
        if isinstance(obs, TiePoints):
            return [(run, part.rows) for part, run, _ in self.tie_parts[obs]]
        return [(run, np.arange(obs.n)) for part, run, _ in self.parts if part is obs]

    def weights(self, obs) -> np.ndarray:
        """Current weight of each row of an observation set (1 = as given, 0 = rejected)."""
        w = np.ones(obs.n)
        for run, rows in self.runners_of(obs):
            w[rows] = run.weights
        return w

    def set_weights(self, obs, w) -> None:
        """Multiply the information of each row of ``obs`` by ``w`` (0 rejects the row).

        For tie points, a point left with fewer than two rays of positive weight is rejected whole.
        The redundancy (:meth:`effective_dof`) follows.
        """
        w = np.asarray(w, float).reshape(obs.n).copy()
        if isinstance(obs, TiePoints):
            active_rays = np.bincount(obs.point_index, weights=(w > 0).astype(float), minlength=obs.n_points)
            active = active_rays >= 2
            w[~active[obs.point_index]] = 0.0
            self._tie_active[obs] = active
        for run, rows in self.runners_of(obs):
            run.set_weights(w[rows])

    def set_pixels(self, obs, q) -> None:
        """Replace the observed pixels of an observation set of the problem (same rows, same σ and
        weights) in place, as a Monte-Carlo trial does: ``obs.q`` and the kernels' copies change, and
        what earlier solves learnt from the old pixels (the re-association's sampling) is forgotten,
        so a solve afterwards equals one of a freshly analysed problem with these pixels.
        Raises ValueError for another shape or non-finite pixels."""
        q = np.asarray(q, float)
        if q.shape != obs.q.shape or not np.all(np.isfinite(q)):
            raise ValueError(f"{obs.label}: pixels must be finite with shape {obs.q.shape}")
        obs.q[...] = q
        if isinstance(obs, TiePoints):
            for part, run, _ in self.tie_parts[obs]:
                part.q[...] = q[part.rows]
                run.data[:, :2] = part.q
        else:
            for part, run, _ in self.parts:
                if part is obs:
                    run.data[:, :2] = q
        self._grid_sizes = {}

    def effective_dof(self) -> int:
        """Redundancy counting only rows of positive weight (and the latents they determine)."""
        rows = len(self.problem.priors)
        lat = 0
        for part, run, _ in self.parts:
            active = int(np.sum(run.weights > 0))
            rows += 2 * active
            lat += part.latent_dim * active
        for tie in self.ties:
            rows += 2 * int(sum(np.sum(run.weights > 0) for _, run, _ in self.tie_parts[tie]))
            lat += 3 * int(self._tie_active[tie].sum())
        return rows - self.n_free - lat

    def check_redundancy(self):
        """Raise ProblemError when there are fewer residuals than unknowns."""
        if self.dof < 0:
            raise ProblemError(
                f"too few observations: {self.n_rows} residuals for {self.n_free} free parameters "
                f"and {self.n_latent} latent unknowns (redundancy {self.dof})"
            )

    # -- indexing ---------------------------------------------------------------------------
    def full_index(self, var: Var) -> np.ndarray:
        """Indices of a variable's tangent components in the full parameter vector."""
        return self.offset[var] + np.arange(var.tangent_dim)

    def _build_free_map(self):
        fixed = np.zeros(self.n_full, bool)
        for item in self.problem.fixed:
            var, comps = (item, None) if isinstance(item, Var) else item
            if var not in self.offset:
                raise ProblemError(f"fixed {var.label} does not appear in any observation or prior")
            if comps is None:
                fixed[self.full_index(var)] = True
            else:
                comps = [comps] if isinstance(comps, (str, int)) else comps
                for c in comps:
                    fixed[self.offset[var] + _component_index(var, c)] = True
        parent = np.arange(self.n_full)

        def find(i):
            while parent[i] != i:
                i = parent[i]
            return i

        for (va, ca_), (vb, cb) in self.problem.equal:
            for v, c in ((va, ca_), (vb, cb)):
                if v not in self.offset:
                    raise ProblemError(f"equal: {v.label} does not appear in any observation or prior")
                if v.additive[_component_index(v, c)] is None:
                    raise ProblemError(f"equal: {c} of {v.label} is not an additive parameter")
            ia = self.offset[va] + _component_index(va, ca_)
            ib = self.offset[vb] + _component_index(vb, cb)
            if fixed[ia] != fixed[ib]:
                raise ProblemError(f"equal: {ca_} of {va.label} and {cb} of {vb.label} are not both free or both fixed")
            parent[find(ib)] = find(ia)
        self.equal_pairs = [
            (self.offset[va] + _component_index(va, ca_), self.offset[vb] + _component_index(vb, cb), va, vb)
            for (va, ca_), (vb, cb) in self.problem.equal
        ]
        col = -np.ones(self.n_full, int)
        roots = {}
        for i in range(self.n_full):
            if fixed[i]:
                continue
            r = find(i)
            if r not in roots:
                roots[r] = len(roots)
            col[i] = roots[r]
        self.free_col = col
        self.n_free = len(roots)
        P = np.zeros((self.n_full, self.n_free))
        idx = np.flatnonzero(col >= 0)
        P[idx, col[idx]] = 1.0
        self.P = P
        # the name of each free column: its first full component
        self.free_components = []
        for j in range(self.n_free):
            i = int(np.flatnonzero(col == j)[0])
            self.free_components.append(self._component_of(i))

    def _component_of(self, i: int):
        for v in self.vars:
            o = self.offset[v]
            if o <= i < o + v.tangent_dim:
                return v, i - o
        raise IndexError(i)  # pragma: no cover

    def _kernel(self, part):
        """Kernels of a batch with its entirely fixed variables as constants, and the full indices
        of its Jacobian columns."""
        gv = part.global_vars()
        active = [bool(np.any(self.free_col[self.full_index(v)] >= 0)) for v in gv]
        kern = kernels_for(part, active)
        idx = [self.full_index(v) for v, a in zip(gv, active) if a]
        return kern, (np.concatenate(idx) if idx else np.zeros(0, int))

    def _build_parts(self):
        self.parts = []  # (part, runner, gidx) for fused / row-latent batches
        self.ties = []
        self.tie_parts = {}  # TiePoints -> list of (part, runner, gidx)
        for obs in self.problem.observations:
            if isinstance(obs, TiePoints):
                self.ties.append(obs)
                lst = []
                for part in obs.parts():
                    kern, gidx = self._kernel(part)
                    lst.append((part, BatchRunner(part, kern), gidx))
                self.tie_parts[obs] = lst
            elif isinstance(obs, ImageObservations):
                if obs.n == 0:
                    raise ProblemError(f"{obs.label}: no points")
                kern, gidx = self._kernel(obs)
                self.parts.append((obs, BatchRunner(obs, kern), gidx))
                if isinstance(obs, CurvePoints):
                    obs.curve.points_kernel()  # compiled here rather than in the first solve
            else:
                raise ProblemError(f"unknown observation type {type(obs).__name__}")
        self.prior_fns = [(pr, prior_function(pr), np.concatenate([self.full_index(v) for v in pr.vars]))
                          for pr in self.problem.priors]

    # -- state ------------------------------------------------------------------------------
    def cameras(self, values: Values) -> dict:
        """lp.camera.Camera objects for every view of the problem at the given values."""
        views = {}
        for obs in self.problem.observations:
            for v in (obs.views if isinstance(obs, TiePoints) else [obs.view]):
                views.setdefault(v, None)
        return {view: view.camera(values) for view in views}

    def check_values(self, values: Values) -> Values:
        """A validated copy of the values of every variable of the problem."""
        vals = Values()
        for v in self.vars:
            if v not in values:
                raise ProblemError(f"no initial value for {v.label}")
            try:
                vals[v] = v.check_value(values[v])
            except ValueError as exc:
                raise ProblemError(str(exc)) from None
        for ia, ib, va, vb in self.equal_pairs:  # equal components start equal
            ja, jb = va.additive[ia - self.offset[va]], vb.additive[ib - self.offset[vb]]
            vals[vb][jb] = vals[va][ja]
        return vals

    def initial_latents(self, values: Values) -> dict:
        """Closed-form starting latents: t by ray-curve intersection, tie points by triangulation.

        Raises ProblemError when a point lies behind its camera or a curve has no closed form at
        ``values`` (its ``init_t`` raised ValueError, e.g. two spheres that do not meet).
        """
        cams = self.cameras(values)
        lat = {}
        for part, _, _ in self.parts:
            if isinstance(part, CurvePoints):
                try:
                    t = part.init_latent(values, cams)
                except ValueError as exc:  # no closed form at these values (e.g. the curve does not exist)
                    raise ProblemError(f"{part.label}: no starting curve parameter at the initial values: {exc}") from None
                if not np.all(np.isfinite(t)):
                    raise ProblemError(f"{part.label}: no starting curve parameter for some points")
                lat[part] = t
                p = part.curve.points([values[v] for v in part.curve.vars], t[:, 0], cams[part.view].pose.C_world)
            elif hasattr(part, "p_world"):
                p = part.p_world
            else:
                p = values[part.point][None, :]
            self._check_in_front(cams[part.view], p, part.label)
        for tie in self.ties:
            try:
                X = tie.triangulate(cams)
            except ValueError as exc:
                raise ProblemError(str(exc)) from None
            lat[tie] = X
            for view in dict.fromkeys(tie.views):
                rows = [i for i, v in enumerate(tie.views) if v is view]
                self._check_in_front(cams[view], X[tie.point_index[rows]], tie.label)
        return lat

    def reassociate(self, values: Values, latents: dict) -> tuple[dict, int]:
        """Re-choose curve points' t globally on their curves at the given globals.

        Gauss-Newton moves each t only locally, so a point whose start put it on the wrong part of
        its curve (the hidden half of an intersection loop where it crosses the visible half in the
        image, the far side of a closed curve) stays there even when the fitted curve passes next to
        it. Here the whole curve (``curve.t_range``: both ends, or the whole period) is sampled in
        each view, the samples at most :data:`REASSOCIATION_SPACING_PX` apart in the image. A curve
        point is looked at only when it could belong elsewhere: it lies farther than
        :data:`REASSOCIATION_CROWD_PX` from its foot (the sample at its current t), or its foot lies
        that close to another part of the curve (a crossing of the visible and hidden halves). For
        such a point the nearest of its :data:`REASSOCIATION_NEIGHBOURS` nearest samples (a k-d tree in
        pixels) that lies more than 2 × :data:`REASSOCIATION_CROWD_PX` from its foot along the curve
        is refined by a parabola through its neighbours' whitened costs, and the point takes that t
        when its whitened cost |L r|² drops by more than :data:`REASSOCIATION_MARGIN` plus 1e-9 of the
        current cost (far above round-off; a tie that close changes the cost by nothing).

        Curves without a ``t_range`` (straight lines: their closed form is already the global
        choice) are left alone.

        Returns ``(latents, n)``: a copy of ``latents`` with the new t and the number of points moved.
        """
        from scipy.spatial import cKDTree

        cams = self.cameras(values)
        out = dict(latents)
        moved = 0
        for part, run, _ in self.parts:
            t_range = getattr(part.curve, "t_range", None) if isinstance(part, CurvePoints) else None
            if t_range is None:
                continue
            active = run.weights[: part.n] > 0
            # (all rows active, the usual case: views instead of copies of the large arrays)
            rows = np.arange(part.n) if active.all() else np.flatnonzero(active)
            if not rows.size:
                continue
            q_rows = part.q if rows.size == part.n else part.q[rows]
            vals = [values[v] for v in part.curve.vars]
            cam = cams[part.view]
            C = cam.pose.C_world
            try:
                lo, hi = (float(x) for x in t_range(vals, C))
            except ValueError:
                continue
            grid, q_grid, grid_index = self._curve_grid(part.curve, cam, vals, C, lo, hi,
                                                        self._grid_sizes.get(part, 512))
            if len(grid) < 3:
                continue
            self._grid_sizes[part] = grid_index.n  # the next pass starts from this sampling
            t_now = latents[part][:, 0] if rows.size == part.n else latents[part][rows, 0]
            n_g = len(grid)
            closed = bool(np.linalg.norm(q_grid[0] - q_grid[-1]) < 1e-6) and hi - lo > 0
            wrap = closed and not (t_now.min() >= lo and t_now.max() < hi)
            j_now = grid_index(lo + np.mod(t_now - lo, hi - lo) if wrap else t_now)
            # only points that could belong elsewhere are searched: those farther than
            # REASSOCIATION_CROWD_PX from their foot, and those whose foot lies where another part of
            # the curve comes that close in the image (a crossing of the visible and hidden halves)
            arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q_grid, axis=0), axis=1))])

            def along(i, k):  # image arc length between samples i and k (the shorter way if closed)
                d = np.abs(arc[i] - arc[k])
                return np.minimum(d, arc[-1] - d) if closed else d

            # (on every third sample, at most 1.5 px apart: two parts within 3 px still meet there)
            # (at most REASSOCIATION_CROWD_NEIGHBOURS each: a sample with that many is crowded as such)
            coarse = np.arange(0, n_g, 3)
            kq = min(REASSOCIATION_CROWD_NEIGHBOURS + 1, len(coarse))
            dq, nq = cKDTree(q_grid[coarse]).query(q_grid[coarse], k=kq,
                                                   distance_upper_bound=np.nextafter(REASSOCIATION_CROWD_PX, np.inf))
            dq, nq = dq.reshape(len(coarse), -1), nq.reshape(len(coarse), -1)
            near = np.isfinite(dq)
            i_near, k_near = np.nonzero(near)
            pairs = np.stack([coarse[i_near], coarse[nq[i_near, k_near]]], axis=1)
            far = pairs[along(pairs[:, 0], pairs[:, 1]) > 2 * REASSOCIATION_CROWD_PX].ravel()
            if kq > REASSOCIATION_CROWD_NEIGHBOURS:
                far = np.concatenate([far, coarse[near.all(axis=1)]])
            crowded = np.zeros(n_g, bool)
            for o in (-2, -1, 0, 1, 2):
                crowded[np.clip(far + o, 0, n_g - 1)] = True
            # (the sample at the current t stands for the current foot: within half a sample spacing)
            d_now = q_rows - q_grid[j_now]
            off_curve = ~(np.einsum("ni,ni->n", d_now, d_now) <= REASSOCIATION_CROWD_PX ** 2)
            look = np.flatnonzero(off_curve | crowded[j_now])
            if not look.size:
                continue
            _, jk = cKDTree(q_grid).query(q_rows[look], k=min(REASSOCIATION_NEIGHBOURS, n_g))
            jk = jk.reshape(look.size, -1)
            # another part of the curve: more than 2 REASSOCIATION_CROWD_PX away along it in the image
            elsewhere = along(jk, j_now[look, None]) > 2 * REASSOCIATION_CROWD_PX
            hit = elsewhere.any(axis=1)
            cand = look[hit]
            if not cand.size:
                continue
            jk, elsewhere = jk[hit], elsewhere[hit]
            # the nearest sample elsewhere, refined by a parabola through its neighbours' costs
            j = np.clip(jk[np.arange(cand.size), np.argmax(elsewhere, axis=1)], 1, n_g - 2)
            rc = rows[cand]
            m = cand.size
            t5 = np.concatenate([t_now[cand], grid[j - 1], grid[j], grid[j + 1]])
            _, c5 = self.row_costs(part, np.tile(rc, 4), cam, vals, t5, C)
            c_now, cm, c0, cp = c5[:m], c5[m:2 * m], c5[2 * m:3 * m], c5[3 * m:]
            curv = cm - 2 * c0 + cp
            with np.errstate(invalid="ignore", divide="ignore"):
                off = np.where(curv > 0, 0.5 * (cm - cp) / curv, 0.0)
            off = np.clip(np.nan_to_num(off), -1.0, 1.0)
            t_new = grid[j] + off * np.where(off < 0, grid[j] - grid[j - 1], grid[j + 1] - grid[j])
            _, c_new = self.row_costs(part, rc, cam, vals, t_new, C)
            fallback = ~(c_new <= c0)  # the parabola overshot (or NaN): keep the sample itself
            t_new = np.where(fallback, grid[j], t_new)
            c_new = np.where(fallback, c0, c_new)
            take = c_new < c_now - REASSOCIATION_MARGIN - 1e-9 * c_now
            if take.any():
                t = latents[part].copy()
                t[rc[take], 0] = t_new[take]
                out[part] = t
                moved += int(take.sum())
        return out, moved

    @staticmethod
    def row_costs(part, rows, cam, vals, t, C):
        """Predicted pixels and whitened costs |L (q_predicted − q)|² of the given rows at curve
        parameters t (cost inf where a point cannot be projected)."""
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            q = cam.project(part.curve.points(vals, t, C))
            w = np.einsum("nij,nj->ni", part.sqrt_info[rows], q - part.q[rows])
            c = np.einsum("ni,ni->n", w, w)
        return q, np.where(np.isfinite(c), c, np.inf)

    @staticmethod
    def _curve_grid(curve, cam, vals, C, lo: float, hi: float, n: int = 512):
        """Samples of a curve over [lo, hi], at most :data:`REASSOCIATION_SPACING_PX` apart in the
        image, starting from ``n`` uniform samples: ``(t, q, index)`` with the parameters and pixels of
        the samples in front of the camera and ``index(t)``, the sample at or just below each parameter
        t (in [lo, hi]). ``index.n`` is the number of uniform samples used."""
        for _ in range(3):
            t = np.linspace(lo, hi, n)
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                P = curve.points(vals, t, C)
                z = cam.pose.to_cam(P)[:, 2]
                q = cam.project(P)
            ok = np.isfinite(q).all(axis=1) & (z > 0)
            if ok.sum() < 2:
                return np.zeros(0), np.zeros((0, 2)), None
            step = np.linalg.norm(np.diff(q[ok], axis=0), axis=1).max()
            if step <= REASSOCIATION_SPACING_PX or n >= REASSOCIATION_MAX_SAMPLES:
                break
            n = int(min(REASSOCIATION_MAX_SAMPLES, np.ceil(n * step / REASSOCIATION_SPACING_PX)))
        slot = np.maximum(np.cumsum(ok) - 1, 0)  # uniform sample -> kept sample at or below it
        dt = (hi - lo) / (n - 1) if hi > lo else 1.0

        def index(tt):
            k = np.clip(np.nan_to_num(np.floor((np.asarray(tt, float) - lo) / dt)), 0, n - 1)
            return slot[k.astype(int)]

        index.n = n
        return t[ok], q[ok], index

    @staticmethod
    def _check_in_front(cam, p_world, label):
        z = cam.pose.to_cam(np.atleast_2d(p_world))[:, 2]
        behind = int(np.sum(z <= 0))
        if behind:
            raise ProblemError(f"camera '{cam.name}' has {behind} of the {len(z)} points of {label} behind it (z_cam <= 0)")

    # -- linearisation ------------------------------------------------------------------------
    def linearize(self, values: Values, latents: dict):
        """Reduced normal matrix S (full index), gradient s and cost vᵀPv at the given state.

        Per-row back-substitution data stay in the runners until the next call.
        """
        S = np.zeros((self.n_full, self.n_full))
        s = np.zeros(self.n_full)
        cost = 0.0
        for part, run, gidx in self.parts:
            run.set_state([values[v] for v in part.global_vars()], latents.get(part))
        run_buffers([b for _, run, _ in self.parts for b in run.fused_buffers()])  # every batch, all threads
        # (a non-finite sum, inf - inf at values far off, is left to the finiteness checks of the callers,
        # without numpy's warning before their message)
        with np.errstate(invalid="ignore", over="ignore"):
            if self.parts:
                # every batch's sums scattered into S and s at once, added in batch order (as one by one)
                gather_S, target_S, gather_s, target_s = self._assembly()
                vals_S = np.concatenate([run.S.sum(0) for _, run, _ in self.parts])
                vals_s = np.concatenate([run.s.sum(0) for _, run, _ in self.parts])
                n2 = self.n_full * self.n_full
                S += np.bincount(target_S, weights=vals_S[gather_S], minlength=n2).reshape(S.shape)
                s += np.bincount(target_s, weights=vals_s[gather_s], minlength=self.n_full)
                for _, run, _ in self.parts:
                    cost += float(run.cost.sum())
        self._tie_state = {}
        for tie in self.ties:
            cost += self._tie_schur(tie, values, latents[tie], S, s)
        for pr, fn, gidx in self.prior_fns:
            r, J = fn(*[values[v] for v in pr.vars])
            r = float(r)
            J = np.asarray(J).reshape(1, -1)
            S[np.ix_(gidx, gidx)] += J.T @ J
            s[gidx] += J[0] * r
            cost += r * r
        return S, s, cost

    def _assembly(self):
        """Index arrays that scatter the batches' summed kernel outputs (upper triangles of S, s, in
        batch order) into the full S and s: ``(gather_S, target_S, gather_s, target_s)``."""
        if getattr(self, "_assembly_idx", None) is None:
            gS, tS, gs, ts = [], [], [], []
            oS = os_ = 0
            n = self.n_full
            for _, run, gidx in self.parts:
                iu, ju = run._iu
                G = gidx.size
                for k, (i, j) in enumerate(zip(iu, ju)):
                    if j < G:
                        gS.append(oS + k)
                        tS.append(gidx[i] * n + gidx[j])
                        if i != j:
                            gS.append(oS + k)
                            tS.append(gidx[j] * n + gidx[i])
                gs += [os_ + k for k in range(G)]
                ts += [int(g) for g in gidx]
                oS += run.S.shape[1]
                os_ += run.s.shape[1]
            # stable sort by target keeps each element's additions in batch order
            oSrt, osrt = np.argsort(tS, kind="stable"), np.argsort(ts, kind="stable")
            self._assembly_idx = (np.array(gS, int)[oSrt], np.array(tS, int)[oSrt],
                                  np.array(gs, int)[osrt], np.array(ts, int)[osrt])
        return self._assembly_idx

    def _tie_schur(self, tie: TiePoints, values, X, S, s):
        P = tie.n_points
        Nll = np.zeros((P, 3, 3))
        bl = np.zeros((P, 3))
        B = []  # per part: (P, G, 3) sums of Jgᵀ Jl over the rays of each point in that view
        cost = 0.0
        for part, run, gidx in self.tie_parts[tie]:
            run.set_state([values[v] for v in part.global_vars()], None)
            run.lat[: part.n] = X[tie.point_index[part.rows]]
            r, Jg, Jl = run.blocks()
            pid = tie.point_index[part.rows]
            S[np.ix_(gidx, gidx)] += np.einsum("nia,nib->ab", Jg, Jg)
            s[gidx] += np.einsum("nia,ni->a", Jg, r)
            cost += float(np.sum(r * r))
            np.add.at(Nll, pid, np.einsum("nia,nib->nab", Jl, Jl))
            np.add.at(bl, pid, np.einsum("nia,ni->na", Jl, r))
            Bp = np.zeros((P, Jg.shape[2], 3))
            np.add.at(Bp, pid, np.einsum("nia,nib->nab", Jg, Jl))
            B.append((Bp, gidx))
        Nll[~self._tie_active[tie]] += np.eye(3)  # rejected points: inert (no rays, no step)
        Ninv = np.linalg.inv(Nll)
        for Bv, gv in B:
            s[gv] -= np.einsum("pai,pi->a", Bv, np.einsum("pij,pj->pi", Ninv, bl))
            for Bw, gw in B:
                S[np.ix_(gv, gw)] -= np.einsum("pai,pib->ab", Bv, np.einsum("pij,pbj->pib", Ninv, Bw))
        self._tie_state[tie] = (Ninv, bl, B)
        return cost

    # -- solving ------------------------------------------------------------------------------
    def _reduce(self, S, s):
        """(Pᵀ S P, Pᵀ s); all NaN, without arithmetic on them, when S or s is not finite (the
        callers' finiteness checks then name the failure)."""
        if not (np.all(np.isfinite(S)) and np.all(np.isfinite(s))):
            n = self.P.shape[1]
            return np.full((n, n), np.nan), np.full(n, np.nan)
        return self.P.T @ S @ self.P, self.P.T @ s

    def undetermined(self, S_f: np.ndarray, rank_tol: float) -> list:
        """Sentences naming the undetermined free-parameter directions of a reduced normal matrix."""
        return [text for text, _ in self.undetermined_components(S_f, rank_tol)]

    def undetermined_error(self, S_f: np.ndarray, rank_tol: float, fallback=()):
        """An :class:`UndeterminedError` for the undetermined directions (None when there are none and
        no ``fallback`` sentences are given)."""
        und = self.undetermined_components(S_f, rank_tol)
        if not und and not fallback:
            return None
        return UndeterminedError([t for t, _ in und] or list(fallback), [c for _, c in und])

    def undetermined_components(self, S_f: np.ndarray, rank_tol: float) -> list:
        """``(sentence, (var, component name))`` per undetermined direction of a reduced normal matrix:
        the component is the parameter that leads the direction (the only one for a parameter no
        observation touches).

        Raises :class:`lp.errors.ProblemError` when ``S_f`` is not finite (the model is undefined at the
        values it was formed at, in :meth:`solve` the initial values: exit code 2, the input's initial
        values or cameras are to blame) and :class:`lp.errors.DivergedError` when its eigen-decomposition
        fails (exit code 1)."""
        if not np.all(np.isfinite(S_f)):
            raise ProblemError("the normal equations are not finite at these values (a residual or Jacobian is "
                               "NaN or inf: a camera may see a part from inside, a point may lie at its camera's "
                               "centre, or the initial values are far from the solution)")
        d = np.sqrt(np.clip(np.diag(S_f), 0, None))
        sentences = []
        # no information at all, or none beyond round-off of the largest diagonal (ZERO_INFORMATION)
        zero = d * d <= 1e-300 + ZERO_INFORMATION * (d.max() ** 2 if d.size else 0)
        for j in np.flatnonzero(zero):
            v, i = self.free_components[j]
            sentences.append((f"{v.describe(i)} is not determined by these observations (no observation depends on it)",
                              (v, v.tangent_names[i])))
        keep = np.flatnonzero(~zero)
        if keep.size:
            A = S_f[np.ix_(keep, keep)] / np.outer(d[keep], d[keep])
            try:
                w, V = np.linalg.eigh(A)
            except np.linalg.LinAlgError as exc:
                raise DivergedError(f"the normal matrix cannot be decomposed ({exc})") from None
            null = V[:, w < rank_tol * max(w.max(), 1e-300)]
            if null.shape[1]:
                # a basis with one dominant parameter per vector (pivoted QR)
                _, _, piv = scipy.linalg.qr(null.T, pivoting=True)
                piv = piv[: null.shape[1]]
                basis = null @ np.linalg.inv(null[piv, :])
                for k in range(basis.shape[1]):
                    vec = basis[:, k] / d[keep]  # back to unscaled parameter units
                    vec /= np.abs(vec).max()
                    big = np.flatnonzero(np.abs(vec) > 0.05)
                    big = big[np.argsort(-np.abs(vec[big]))]
                    names = [self.free_components[keep[j]] for j in big]
                    lead = (names[0][0], names[0][0].tangent_names[names[0][1]])
                    if len(big) == 1:
                        v, i = names[0]
                        sentences.append((f"{v.describe(i)} is not determined by these observations", lead))
                    else:
                        terms = " ".join(
                            f"{'+' if vec[j] > 0 else '-'}{abs(vec[j]):.2g}·[{v.describe(i)}]"
                            for j, (v, i) in zip(big[:6], names[:6])
                        )
                        more = f" and {len(big) - 6} more" if len(big) > 6 else ""
                        sentences.append((
                            f"{names[0][0].describe(names[0][1])} is not determined by these observations: "
                            f"it trades off with the others along the direction {terms}{more}", lead))
        return sentences

    def solve(self, values: Values, options: SolveOptions | None = None, latents: dict | None = None) -> "Solution":
        """Adjust: returns a :class:`Solution` (values, latents, covariance, log).

        The small dense algebra runs on one BLAS thread (:func:`lp.threads.blas_threads`, restored on
        return): with more, the reduced systems of tens of unknowns were slower and erratic
        (docs/solver.md); the kernels' own threads (:func:`lp.kernels.run_buffers`) are not affected."""
        with blas_threads(1):
            return self._solve(values, options, latents)

    def _solve(self, values: Values, options: SolveOptions | None, latents: dict | None) -> "Solution":
        opt = options or SolveOptions()
        self.check_redundancy()
        x = self.check_values(values)
        lat = latents if latents is not None else self.initial_latents(x)
        lat = {k: np.array(v, float) for k, v in lat.items()}
        S, s, cost = self.linearize(x, lat)
        S_f, s_f = self._reduce(S, s)
        err = self.undetermined_error(S_f, opt.rank_tol)
        if err is not None:
            raise err
        log = [IterationLog(0, cost, 0.0, 0.0)]
        lam = opt.lm_lambda0 if opt.method == "lm" else 0.0
        converged, message = False, "maximum number of iterations reached"
        it = 0
        n_eval = 1
        passes = 0  # global re-associations of the curve points' t (each one continues the iterations)
        searching = True  # re-associate after accepted steps while the last pass moved points
        while it < opt.max_iterations:
            it += 1
            self._check_normal_matrix(S_f, s_f, opt)
            d = np.sqrt(np.diag(S_f))
            A = S_f / np.outer(d, d)
            if self.n_free:
                try:
                    cf = scipy.linalg.cho_factor(A + lam * np.eye(self.n_free))
                    y = -scipy.linalg.cho_solve(cf, s_f / d)
                except (np.linalg.LinAlgError, ValueError):
                    raise self.undetermined_error(S_f, max(opt.rank_tol, 1e-10),
                                                  ["the normal matrix became singular during the iterations"]) from None
            else:
                y = np.zeros(0)
            step = y / d
            x_new, lat_new, lat_effect = self._apply(x, lat, step)
            # the step's largest effect on the whitened residuals, globals and latents alike
            step_norm = max(float(np.abs(y).max()) if y.size else 0.0, lat_effect)
            invalid = self._invalid(x_new)
            if invalid is None:
                S_new, s_new, cost_new = self.linearize(x_new, lat_new)
                S_f_new, s_f_new = self._reduce(S_new, s_new)
                n_eval += 1
                if not (np.isfinite(cost_new) and np.all(np.isfinite(S_f_new)) and np.all(np.isfinite(s_f_new))):
                    cost_new = np.inf  # a point at its camera's centre, an overflow: a failed step
            else:  # a step to values that are no solid (a negative height): a failed step
                cost_new = np.inf
            # a failed step (to invalid values, non-finite, or raising the cost; a rise within round-off
            # of the cost sum counts as no rise) is rejected and damped, by "gn" (which then falls back
            # to damping until the damping has decayed) as by "lm"
            accepted = cost_new <= cost * (1 + 1e-12) + 1e-300
            log.append(IterationLog(it, cost_new, step_norm, lam, accepted))
            if opt.verbose:
                print(f"iter {it:3d}  cost {cost_new:.6e}  step {step_norm:.3e}  lambda {lam:.1e}  {'ok' if accepted else 'rejected'}")
            if accepted:
                decrease = cost - cost_new
                x, lat, S, s, cost = x_new, lat_new, S_new, s_new, cost_new
                S_f, s_f = S_f_new, s_f_new
                if opt.method == "lm":
                    lam = max(lam / 10.0, 1e-12)
                elif lam:  # Gauss-Newton's fallback: undamped again once the damping has decayed
                    lam = lam / 10.0 if lam / 10.0 >= GN_UNDAMPED_BELOW else 0.0
                if not np.isfinite(cost):
                    message = "the cost is not finite"
                    break
                if step_norm < opt.xtol:
                    converged, message = True, f"step below xtol ({step_norm:.2e} < {opt.xtol:g})"
                elif abs(decrease) <= opt.ftol * max(cost, 1e-300) and step_norm < 1e-4:
                    converged, message = True, f"relative cost change below ftol ({opt.ftol:g})"
            elif step_norm < opt.xtol:  # the rejected step is below round-off: x is the minimum
                S, s, cost = self.linearize(x, lat)
                S_f, s_f = self._reduce(S, s)
                converged, message = True, f"step below xtol ({step_norm:.2e} < {opt.xtol:g})"
            if converged or (accepted and searching and passes < opt.max_reassociations
                             and cost > REASSOCIATION_COST_RATIO * max(self.dof, 1)
                             and decrease < REASSOCIATION_STALL * (cost + decrease)):
                # the curve points' t re-chosen on their whole curves after an accepted step while the fit
                # is poor and no longer improving fast, as long as the last pass moved points, and at
                # convergence, which counts only when that changes nothing
                lat_re, n_re = self.reassociate(x, lat) if passes < opt.max_reassociations else (lat, 0)
                searching = n_re > 0
                if not n_re:
                    if converged:
                        break
                    continue
                passes += 1
                lat = lat_re
                S, s, cost = self.linearize(x, lat)
                S_f, s_f = self._reduce(S, s)
                n_eval += 1
                log.append(IterationLog(it, cost, 0.0, lam, True, reassociated=n_re))
                if opt.verbose:
                    print(f"iter {it:3d}  cost {cost:.6e}  t of {n_re} curve points re-chosen on their curves")
                converged, message = False, "maximum number of iterations reached"
                continue
            if not accepted:
                lam = min(max(lam * 10.0, opt.lm_lambda0), 1e12)
                S, s, cost = self.linearize(x, lat)  # restore back-substitution data at x
                S_f, s_f = self._reduce(S, s)
                if lam >= 1e12:
                    message = "damping reached its limit without a decrease of the cost"
                    break
        err = self.undetermined_error(S_f, opt.rank_tol)
        if err is not None:
            raise err
        d = np.sqrt(np.diag(S_f))
        Q = np.linalg.inv(S_f / np.outer(d, d)) / np.outer(d, d)
        Q = 0.5 * (Q + Q.T)
        from lp.solution import Solution

        return Solution(self, x, lat, cost, Q, converged, it, message, log, n_evaluations=n_eval)

    def _check_normal_matrix(self, S_f, s_f, opt):
        """Raise a clear error, never NaN, when the reduced system cannot be solved as it stands: a
        non-finite one during the iterations is :class:`lp.errors.DivergedError` (exit code 1)."""
        if not (np.all(np.isfinite(S_f)) and np.all(np.isfinite(s_f))):
            raise DivergedError("the normal equations became non-finite during the iterations (a residual or "
                                "Jacobian is NaN or inf: a point may have reached its camera's centre)")
        dS = np.diag(S_f)
        if np.any(dS <= 1e-300 + ZERO_INFORMATION * float(dS.max(initial=0.0))):
            raise self.undetermined_error(S_f, max(opt.rank_tol, 1e-10),
                                          ["a parameter lost every observation during the iterations"])

    def _invalid(self, x: Values):
        """None when every variable's value is valid (:meth:`check_values`), else its complaint."""
        try:
            self.check_values(x)
        except ProblemError as exc:
            return str(exc)
        return None

    def apply_step(self, values: Values, latents: dict, step_free: np.ndarray) -> tuple[Values, dict]:
        """The state after a step of the free parameters (tangent units, length ``n_free``):
        ``(values, latents)``, the globals retracted and every latent moved by its linear response to
        the step (back-substitution). Uses the linearisation of the last :meth:`linearize` call, which
        must have been at ``values, latents``; nothing is evaluated."""
        x, lat, _ = self._apply(values, latents, step_free)
        return x, lat

    def _apply(self, x: Values, lat: dict, step_free: np.ndarray):
        """Retract globals by a free step and back-substitute every latent."""
        full = self.P @ step_free
        x_new = Values()
        for v in self.vars:
            x_new[v] = v.retract(x[v], full[self.full_index(v)])
        lat_new = {}
        effect = 0.0
        for part, run, gidx in self.parts:
            if isinstance(part, CurvePoints):
                n = part.n
                dl = -(run.b[:n, 0] + run.a[:n, : gidx.size] @ full[gidx])
                lat_new[part] = lat[part] + dl[:, None]
                effect = max(effect, float(np.abs(dl * run.c[:n, 0]).max()))
        for tie in self.ties:
            Ninv, bl, B = self._tie_state[tie]
            rhs = bl.copy()
            for Bv, gv in B:
                rhs += np.einsum("pai,a->pi", Bv, full[gv])
            dX = -np.einsum("pij,pj->pi", Ninv, rhs)
            lat_new[tie] = lat[tie] + dX
            # sqrt(dXᵀ N dX) per point: the step's effect on that point's whitened residuals
            N = np.linalg.inv(Ninv)
            effect = max(effect, float(np.sqrt(np.einsum("pi,pij,pj->p", dX, N, dX).max())))
        return x_new, lat_new, effect
