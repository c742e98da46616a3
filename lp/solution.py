"""The result of an adjustment: values, latents, covariance, and the statistics of the report."""
from __future__ import annotations

import numpy as np

from lp.distributions import chi2_sf
from lp.kernels import present_function
from lp.observations import CurvePoints, TiePoints
from lp.report import REDUNDANCY_FLOOR
from lp.variables import Values

__all__ = [
    "Solution", "held_components", "HELD_DEPENDENCE",
]


#: a presented quantity depends on a fixed tangent component (is "held" by it) when its derivative with
#: respect to that component exceeds this fraction of its largest derivative: a coupling below it moves
#: the quantity by less than 1e-6 of what its main component does
HELD_DEPENDENCE = 1e-6


def held_components(var, J_row: np.ndarray, free: np.ndarray) -> tuple:
    """Names of the fixed tangent components of ``var`` that one presented quantity depends on.

    ``J_row``: the quantity's derivatives with respect to the variable's tangent components (their
    units); ``free``: per component, True when it is adjusted. A component counts when its derivative
    exceeds :data:`HELD_DEPENDENCE` of the row's largest one. Such a quantity (a box's κ when the user
    fixes its ``rot_z``: φ, ω, κ are functions of rot_x, rot_y, rot_z) is neither free nor fixed: its σ
    from the covariance covers only the free components, and its error against a truth includes the
    held components' error, so no err/σ is computed for it.
    """
    a = np.abs(np.asarray(J_row, float))
    big = a > HELD_DEPENDENCE * a.max(initial=0.0)
    return tuple(var.tangent_names[j] for j in np.flatnonzero(big & ~np.asarray(free, bool)))


class Solution:
    """Adjusted values with their covariance.

    ``Q`` is the cofactor matrix (inverse reduced normal matrix) of the free parameters, so that the
    a priori covariance is ``Q`` and the a posteriori one ``sigma0² Q``. Nothing is scaled silently:
    :meth:`covariance` and :meth:`report` take ``scale_by_sigma0`` explicitly.
    """

    def __init__(self, analyzed, values, latents, cost, Q, converged, iterations, message, log, n_evaluations=0):
        #: the :class:`lp.problem.AnalyzedProblem` that was solved
        self.analyzed = analyzed
        #: the adjusted values (a new Values; the start is unchanged)
        self.values: Values = values
        #: the adjusted latents (e.g. each curve point's t), per observation batch
        self.latents = latents
        #: vᵀPv at the solution
        self.cost = float(cost)
        #: cofactor matrix of the free parameters (inverse reduced normal matrix, tangent units)
        self.Q = Q
        #: True when the solver met its stopping criterion
        self.converged = bool(converged)
        #: number of iterations taken
        self.iterations = int(iterations)
        #: the solver's one-line account of how it stopped
        self.message = message
        #: the iteration log, a list of :class:`lp.problem.IterationLog`
        self.log = log
        #: how many times the residuals and Jacobians were evaluated
        self.n_evaluations = n_evaluations
        #: redundancy (degrees of freedom) of the adjustment
        self.dof = analyzed.effective_dof()
        #: per image observation batch, the weight of each row (1, or the robust weight; 0 = rejected)
        self.weights = {obs: analyzed.weights(obs) for obs in analyzed.problem.observations}

    @property
    def sigma0(self) -> float:
        """A posteriori σ0 = sqrt(vᵀPv / dof) (1 when the a priori σ's are right)."""
        return float(np.sqrt(self.cost / self.dof)) if self.dof > 0 else float("nan")

    def covariance(self, scale_by_sigma0: bool) -> np.ndarray:
        """Covariance of the full tangent vector (fixed components have zero rows)."""
        P = self.analyzed.P
        C = P @ self.Q @ P.T
        return C * self.sigma0**2 if scale_by_sigma0 else C

    def sigma(self, var, scale_by_sigma0: bool = False) -> np.ndarray:
        """σ of a variable's tangent components (0 for fixed ones)."""
        idx = self.analyzed.full_index(var)
        return np.sqrt(np.diag(self.covariance(scale_by_sigma0))[idx])

    def presented(self, var, scale_by_sigma0: bool = False):
        """(names, units, values, covariance, J) of a variable's presented quantities (e.g. X0..kappa of a
        camera), in the minimal chart the report uses; J is their Jacobian with respect to the variable's
        tangent. A quantity that depends on fixed and free components at once is "held"
        (:func:`held_components`): its σ covers only the free ones."""
        chart = var.chart(self.values[var])
        names, units = var.present_names_for(chart)
        p, J = present_function(var, chart)(self.values[var])
        p, J = np.asarray(p).reshape(-1), np.asarray(J)
        idx = self.analyzed.full_index(var)
        C = self.covariance(scale_by_sigma0)[np.ix_(idx, idx)]
        return names, units, p, J @ C @ J.T, J

    # -- statistics ---------------------------------------------------------------------------
    def observation_statistics(self) -> dict:
        """Per image row (one 2D point): its residual, its tests (redundancy numbers and Baarda's w).

        Returns a dict of parallel arrays, one entry per image row, in the order of the batches
        (curve and control point batches, then the tie points' rays view by view):

        * ``"part"``, ``"view"``, ``"kind"``, ``"label"``, ``"q"`` (n, 2) observed px, ``"weight"``
          (1, the robust weight, 0 = rejected);
        * ``"r_px"`` (n, 2): pixel residual predicted − observed;
        * ``"row_redund"`` (n, 2): the redundancy of each whitened equation row (the diagonal of
          I − H, H the hat matrix of the full problem with the latents, assembled block by block
          from the Schur quantities). A curve point's two rows share its t: one of them may have
          almost none when the tangent lies near u or v, so they are not its tests;
        * ``"normal"`` (n, 2): for a curve point the unit image normal in px, the direction of the
          residual once its t is eliminated (perpendicular to the image tangent dq/dt, on the side
          of the tangent turned by +90°, (−τ_v, τ_u) for an isotropic σ); NaN for control and tie
          points;
        * ``"redund"`` (n, 2), ``"w"`` (n, 2), ``"sigma"`` (n,): the tested components. A curve point
          has one, along ``normal``: (r_n, NaN), (w_n, NaN), σ_n; a control or tie point two:
          (r_u, r_v), (w_u, w_v) and an isotropic-equivalent σ. Here e is the whitened residual of
          the component, r its redundancy (a curve point's r_n = 1 − the share of H its normal
          equation takes through the globals; with the share 1 its t takes, that is the two rows'
          share, so r_n is the sum of its two rows' redundancies) and
          w = e / √r (Baarda), so that Σ r over all components and priors = dof. A kept component
          with r ≤ :data:`lp.report.REDUNDANCY_FLOOR` gets no w (NaN): the others barely check it.

        A rejected row (weight 0) has redundancy 0; its w is the test of the observation against
        the adjustment without it (residual over the square root of 1 + its predicted variance),
        and a rejected curve point first gets its own t refitted.
        """
        an = self.analyzed
        Cfull = an.P @ self.Q @ an.P.T
        out = {k: [] for k in ("part", "view", "kind", "label", "q", "r_px", "row_redund", "normal", "redund", "w",
                               "sigma", "weight")}
        for part, run, gidx in an.parts:
            w = run.weights.copy()
            lat = self.latents.get(part)
            r, Jg, Jl = self._unweighted_blocks(part, run, lat)
            if part.latent_dim == 1 and np.any(w == 0):
                lat = lat.copy()
                for _ in range(5):  # refit t of the rejected rows alone (Gauss-Newton, globals fixed)
                    rej = w == 0
                    dt = -np.einsum("ni,ni->n", Jl[:, :, 0], r) / np.einsum("ni,ni->n", Jl[:, :, 0], Jl[:, :, 0])
                    lat[rej, 0] += dt[rej]
                    r, Jg, Jl = self._unweighted_blocks(part, run, lat)
            Cl = Cfull[np.ix_(gidx, gidx)]
            if part.latent_dim == 1:
                Nll = np.einsum("nia,nia->n", Jl, Jl)
                Ngl = np.einsum("nia,ni->na", Jg, Jl[:, :, 0])
                Jt = Jg - Jl[:, :, :1] * (Ngl / Nll[:, None])[:, None, :]
                own = Jl[:, :, 0] ** 2 / Nll[:, None]
            else:
                Jt, own = Jg, np.zeros((part.n, 2))
            g = np.einsum("nia,ab,nib->ni", Jt, Cl, Jt)
            # t is refitted to a rejected point too, so its own term leaves the prediction variance
            self._collect(out, part, part.kind, part.sqrt_info, r, own, -own, g, w,
                          Jl[:, :, 0] if part.latent_dim == 1 else None)
        for tie in an.ties:
            X = self.latents[tie]
            parts = an.tie_parts[tie]
            blocks = []
            P = tie.n_points
            Nll = np.zeros((P, 3, 3))
            Bfull = np.zeros((P, an.n_full, 3))
            for part, run, gidx in parts:
                r, Jg, Jl = self._unweighted_blocks(part, run, X[tie.point_index[part.rows]])
                w = run.weights.copy()
                pid = tie.point_index[part.rows]
                np.add.at(Nll, pid, w[:, None, None] * np.einsum("nia,nib->nab", Jl, Jl))
                Bp = np.zeros((P, len(gidx), 3))
                np.add.at(Bp, pid, w[:, None, None] * np.einsum("nia,nib->nab", Jg, Jl))
                Bfull[:, gidx, :] += Bp
                blocks.append((part, gidx, r, Jg, Jl, pid, w))
            active = an._tie_active[tie]
            Nll[~active] += np.eye(3)
            Ninv = np.linalg.inv(Nll)
            for part, gidx, r, Jg, Jl, pid, w in blocks:
                n = part.n
                Jt = np.zeros((n, 2, an.n_full))
                Jt[:, :, gidx] = Jg
                # Jt = Jg − Jl Ninv Bᵀ   (the global part of the ray after eliminating its point)
                Jt -= np.einsum("nij,njk,nak->nia", Jl, Ninv[pid], Bfull[pid])
                own = np.einsum("nij,njk,nik->ni", Jl, Ninv[pid], Jl)
                g = np.einsum("nia,ab,nib->ni", Jt, Cfull, Jt)
                own[~active[pid]] = np.nan  # a rejected point: nothing to test its rays against
                # X is estimated without a rejected ray: its uncertainty adds to the prediction variance
                self._collect(out, part, "tie point", part.sqrt_info, r, w[:, None] * own, own, g, w)
        return {k: (np.concatenate(v) if v and isinstance(v[0], np.ndarray) else v) for k, v in out.items()}

    def _unweighted_blocks(self, part, run, latent):
        """Whitened residuals and Jacobians of a batch at the solution with every row at weight 1."""
        w = run.weights.copy()
        run.set_weights(np.ones(part.n))
        run.set_state([self.values[v] for v in part.global_vars()], latent if part.latent_dim == 1 else None)
        if part.latent_dim == 3:
            run.lat[: part.n] = latent
        try:
            return run.blocks()
        finally:
            run.set_weights(w)

    @staticmethod
    def _collect(out, part, kind, L, r1, h_in, h_out, g, w, tangent=None):
        """Append a batch's rows. ``r1``: whitened residuals at weight 1; ``g``: the hat-diagonal part
        through the globals at weight 1; ``h_in``: the part through the row's own latent as adjusted;
        ``h_out``: what the own latent adds to the prediction variance of a rejected row;
        ``tangent`` (n, 2): the whitened dr/dt of a curve point batch (its rows are then tested
        along the normal), None for points tested in u and v."""
        n = len(r1)
        r_px = np.linalg.solve(L, r1[:, :, None])[:, :, 0]
        keep = (w > 0)[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            row_red = np.where(keep, np.clip(1.0 - h_in - w[:, None] * g, 0.0, 1.0), 0.0)
        Sigma = np.linalg.inv(np.einsum("nji,njk->nik", L, L))
        normal = np.full((n, 2), np.nan)
        if tangent is None:
            e, red = r1, row_red
            g_test, h_test = g, h_out
            sigma = np.sqrt(0.5 * (Sigma[:, 0, 0] + Sigma[:, 1, 1]))
        else:
            # the whitened normal m ⟂ J_t; the equation mᵀ L (q_pred − q_obs) has unit variance and
            # reads in px along a = Lᵀm (⟂ the image tangent L⁻¹ J_t) with σ_n = 1 / |a|
            m = np.c_[-tangent[:, 1], tangent[:, 0]]
            m /= np.linalg.norm(m, axis=1)[:, None]
            a = np.einsum("nji,nj->ni", L, m)
            sigma = 1.0 / np.linalg.norm(a, axis=1)
            normal = a * sigma[:, None]
            e = np.einsum("ni,ni->n", m, r1)[:, None]
            # the globals' share of the normal row: Jt = (I − t̂t̂ᵀ) Jg, so mᵀJt = mᵀJg and the share
            # is the sum of the two rows' (their latent share along m is 0)
            g_test = g.sum(axis=1, keepdims=True)
            h_test = np.zeros((n, 1))
            with np.errstate(invalid="ignore"):
                red = np.where(keep, np.clip(1.0 - w[:, None] * g_test, 0.0, 1.0), 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            testable = red > REDUNDANCY_FLOOR
            w_in = np.where(testable, np.sqrt(w)[:, None] * e / np.sqrt(np.where(testable, red, 1.0)), np.nan)
            pred = 1.0 + h_test + g_test
            pred = np.where(np.isfinite(pred) & (pred > 1e-12), pred, np.nan)
            w_out = e / np.sqrt(pred)
        wtest = np.where(keep, w_in, w_out)
        if tangent is not None:
            red = np.c_[red, np.full(n, np.nan)]
            wtest = np.c_[wtest, np.full(n, np.nan)]
        out["part"].append(np.array([id(part)] * n))
        out["view"].append(np.array([part.view] * n, dtype=object))
        out["kind"].append(np.array([kind] * n, dtype=object))
        out["label"].append(np.asarray(part.row_labels(), dtype=object))
        out["q"].append(part.q)
        out["r_px"].append(r_px)
        out["row_redund"].append(row_red)
        out["normal"].append(normal)
        out["redund"].append(red)
        out["w"].append(wtest)
        out["sigma"].append(sigma)
        out["weight"].append(w)

    def prior_statistics(self) -> list:
        """One ``{"label", "residual", "sigma", "redundancy", "w_test"}`` per prior: its residual in the
        prior quantity's unit, its σ, its redundancy number and Baarda's w (NaN when the redundancy
        is at most :data:`lp.report.REDUNDANCY_FLOOR`)."""
        an = self.analyzed
        Cfull = an.P @ self.Q @ an.P.T
        rows = []
        for pr, fn, gidx in an.prior_fns:
            r, J = fn(*[self.values[v] for v in pr.vars])
            J = np.asarray(J).reshape(1, -1)
            h = float((J @ Cfull[np.ix_(gidx, gidx)] @ J.T).item())
            red = max(1.0 - h, 0.0)
            r = float(r)
            rows.append({"label": pr.label, "residual": r * pr.sigma, "sigma": pr.sigma, "redundancy": red,
                         "w_test": r / np.sqrt(red) if red > REDUNDANCY_FLOOR else float("nan")})
        return rows

    # -- report -------------------------------------------------------------------------------
    def report(self, truth: Values | None = None, scale_by_sigma0: bool = True, alpha: float = 0.05,
               diagnose: bool = True):
        """The precision report (lp.report.Report) of this solution.

        ``truth``: known values (simulation) to show errors and error/σ. ``scale_by_sigma0``: σ's are
        a posteriori (× σ0) when True, a priori when False; the report says which. Its ``warnings``
        are :func:`lp.diagnostics.diagnose` of this solution; ``diagnose=False`` leaves them empty
        (the diagnosis re-linearizes the problem for every free parameter: a caller that needs the
        report's tables now and its warnings only perhaps adds ``diagnose(solution)`` later).
        """
        from lp.report import ImageRow, IterationRow, ParameterRow, Report

        an = self.analyzed
        C = self.covariance(scale_by_sigma0)
        rows, J_all, idx_all = [], [], []
        for var in an.vars:
            chart = var.chart(self.values[var])
            names, units = var.present_names_for(chart)
            p, J = present_function(var, chart)(self.values[var])
            p, J = np.asarray(p).reshape(-1), np.asarray(J)
            idx = an.full_index(var)
            free = an.free_col[idx] >= 0
            tv = None
            if truth is not None and var in truth:
                tv = np.asarray(present_function(var, chart)(np.asarray(truth[var], float))[0]).reshape(-1)
            cov = J @ C[np.ix_(idx, idx)] @ J.T
            for k, name in enumerate(names):
                depends = np.abs(J[k]) > 1e-15
                is_fixed = not np.any(depends & free)
                held = () if is_fixed else held_components(var, J[k], free)
                rows.append(ParameterRow(
                    name=name, group=var.label, value=float(p[k]),
                    sigma=None if is_fixed else float(np.sqrt(max(cov[k, k], 0.0))),
                    unit=units[k],
                    fixed=bool(is_fixed), true_value=None if tv is None else float(tv[k]), held=held,
                ))
                if not is_fixed:
                    Jrow = np.zeros(an.n_full)
                    Jrow[idx] = J[k]
                    J_all.append(Jrow)
        if J_all:
            J_all = np.array(J_all)
            Cp = J_all @ C @ J_all.T
            sd = np.sqrt(np.clip(np.diag(Cp), 1e-300, None))
            corr = np.clip(Cp / np.outer(sd, sd), -1.0, 1.0)
        else:
            corr = np.zeros((0, 0))

        st = self.observation_statistics()
        views = []
        for v in st["view"]:
            if v not in views:
                views.append(v)
        view_index = {v: i for i, v in enumerate(views)}
        obs_image = np.array([view_index[v] for v in st["view"]], dtype=int)
        images = []
        for i, v in enumerate(views):
            sel = obs_image == i
            rms = float(np.sqrt(np.mean(st["r_px"][sel] ** 2))) if sel.any() else 0.0
            images.append(ImageRow(name=v.name, n=int(sel.sum()), rms_px=rms, width=v.width, height=v.height))
        log = [IterationRow(l.iteration, l.cost, l.step_norm, l.damping, l.accepted, l.reassociated) for l in self.log]
        und = []
        if diagnose:
            from lp.diagnostics import diagnose as diagnosis

            warnings = diagnosis(self)
        else:
            warnings = []
        return Report(
            converged=self.converged, iterations=self.iterations, message=self.message,
            sigma0=self.sigma0, dof=self.dof, cost=self.cost, sigma0_scaled=bool(scale_by_sigma0),
            parameters=rows, correlation=corr, images=images, iteration_log=log,
            obs_image=obs_image, obs_kind=np.asarray(st["kind"], dtype=object),
            obs_label=np.asarray(st["label"], dtype=object), q_obs=st["q"], residual_px=st["r_px"],
            redundancy=st["redund"], w_test=st["w"], sigma_px=st["sigma"], normal=st["normal"],
            prior_rows=self.prior_statistics(), undetermined=und, alpha=alpha,
            rejected=[{"label": r.label, "w": r.w, "reason": r.reason} for r in getattr(self, "rejected", [])],
            warnings=warnings,
        )

    def chi2_p_value(self) -> float:
        """Upper-tail probability of vᵀPv under χ²(dof) (global test of the model)."""
        return float(chi2_sf(self.cost, self.dof))
