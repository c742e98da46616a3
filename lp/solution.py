"""The result of an adjustment: values, latents, covariance, and the statistics of the report."""
from __future__ import annotations

import numpy as np
from scipy import stats

from lp.kernels import present_function
from lp.observations import CurvePoints, TiePoints
from lp.variables import Values

__all__ = [
    "Solution",
]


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
        """(names, units, values, covariance) of a variable's presented quantities (e.g. X0..kappa of a
        camera), in the minimal chart the report uses."""
        chart = var.chart(self.values[var])
        names, units = var.present_names_for(chart)
        p, J = present_function(var, chart)(self.values[var])
        p, J = np.asarray(p).reshape(-1), np.asarray(J)
        idx = self.analyzed.full_index(var)
        C = self.covariance(scale_by_sigma0)[np.ix_(idx, idx)]
        return names, units, p, J @ C @ J.T, J

    # -- statistics ---------------------------------------------------------------------------
    def observation_statistics(self) -> dict:
        """Per image row: pixel residual (pred − obs), redundancy numbers, w-test values, weight.

        Redundancy numbers are the diagonal of I − H for the whitened (and weighted) rows, with the
        hat matrix H of the full problem (latents included) assembled block by block from the Schur
        quantities. A rejected row (weight 0) has redundancy 0; its w is the test of the observation
        against the adjustment without it (residual over the sqrt of 1 + its predicted variance), and
        a rejected curve point first gets its own t refitted.
        """
        an = self.analyzed
        Cfull = an.P @ self.Q @ an.P.T
        out = {k: [] for k in ("part", "view", "kind", "label", "q", "r_px", "redund", "w", "sigma", "weight")}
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
            self._collect(out, part, part.kind, part.sqrt_info, r, own, -own, g, w)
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
    def _collect(out, part, kind, L, r1, h_in, h_out, g, w):
        """Append a batch's rows. ``r1``: whitened residuals at weight 1; ``g``: the hat-diagonal part
        through the globals at weight 1; ``h_in``: the part through the row's own latent as adjusted;
        ``h_out``: what the own latent adds to the prediction variance of a rejected row."""
        n = len(r1)
        r_px = np.linalg.solve(L, r1[:, :, None])[:, :, 0]
        keep = (w > 0)[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            red = np.where(keep, np.clip(1.0 - h_in - w[:, None] * g, 0.0, 1.0), 0.0)
            w_in = np.where(red > 1e-12, np.sqrt(w)[:, None] * r1 / np.sqrt(np.where(red > 1e-12, red, 1.0)), 0.0)
            pred = 1.0 + h_out + g
            pred = np.where(np.isfinite(pred) & (pred > 1e-12), pred, np.nan)
            w_out = r1 / np.sqrt(pred)
        wtest = np.where(keep, w_in, np.nan_to_num(w_out, nan=0.0))
        Sigma = np.linalg.inv(np.einsum("nji,njk->nik", L, L))
        out["part"].append(np.array([id(part)] * n))
        out["view"].append(np.array([part.view] * n, dtype=object))
        out["kind"].append(np.array([kind] * n, dtype=object))
        out["label"].append(np.asarray(part.row_labels(), dtype=object))
        out["q"].append(part.q)
        out["r_px"].append(r_px)
        out["redund"].append(red)
        out["w"].append(wtest)
        out["sigma"].append(np.sqrt(0.5 * (Sigma[:, 0, 0] + Sigma[:, 1, 1])))
        out["weight"].append(w)

    def prior_statistics(self) -> list:
        """Residual, σ and w-test of each prior."""
        an = self.analyzed
        Cfull = an.P @ self.Q @ an.P.T
        rows = []
        for pr, fn, gidx in an.prior_fns:
            r, J = fn(*[self.values[v] for v in pr.vars])
            J = np.asarray(J).reshape(1, -1)
            h = float((J @ Cfull[np.ix_(gidx, gidx)] @ J.T).item())
            red = max(1.0 - h, 0.0)
            r = float(r)
            rows.append({"label": pr.label, "residual": r * pr.sigma, "sigma": pr.sigma,
                         "w_test": r / np.sqrt(red) if red > 1e-12 else 0.0})
        return rows

    # -- report -------------------------------------------------------------------------------
    def report(self, truth: Values | None = None, scale_by_sigma0: bool = True, alpha: float = 0.05):
        """The precision report (lp.report.Report) of this solution.

        ``truth``: known values (simulation) to show errors and error/σ. ``scale_by_sigma0``: σ's are
        a posteriori (× σ0) when True, a priori when False; the report says which. Its ``warnings``
        are :func:`lp.diagnostics.diagnose` of this solution.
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
                rows.append(ParameterRow(
                    name=name, group=var.label, value=float(p[k]),
                    sigma=None if is_fixed else float(np.sqrt(max(cov[k, k], 0.0))),
                    unit=units[k],
                    fixed=bool(is_fixed), true_value=None if tv is None else float(tv[k]),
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
        from lp.diagnostics import diagnose

        warnings = diagnose(self)
        return Report(
            converged=self.converged, iterations=self.iterations, message=self.message,
            sigma0=self.sigma0, dof=self.dof, cost=self.cost, sigma0_scaled=bool(scale_by_sigma0),
            parameters=rows, correlation=corr, images=images, iteration_log=log,
            obs_image=obs_image, obs_kind=np.asarray(st["kind"], dtype=object),
            obs_label=np.asarray(st["label"], dtype=object), q_obs=st["q"], residual_px=st["r_px"],
            redundancy=st["redund"], w_test=st["w"], sigma_px=st["sigma"],
            prior_rows=self.prior_statistics(), undetermined=und, alpha=alpha,
            rejected=[{"label": r.label, "w": r.w, "reason": r.reason} for r in getattr(self, "rejected", [])],
            warnings=warnings,
        )

    def chi2_p_value(self) -> float:
        """Upper-tail probability of vᵀPv under χ²(dof) (global test of the model)."""
        return float(stats.chi2.sf(self.cost, self.dof))
