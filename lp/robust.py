"""Robust estimation on top of the core: M-estimators by iteratively reweighted least squares and
Baarda's data snooping, with the final covariance from the inliers only.

Each image row (one 2D point) gets one weight and one statistic, |w| (Baarda's standardized
residual): a curve point's single w along its curve's image normal (after its t is eliminated its
residual has one degree of freedom, across the curve: its u and v components are not two tests), the
larger |w| of the u and v components of a control or tie point. A component whose redundancy is
at most :data:`lp.report.REDUNDANCY_FLOOR` has no w and counts as |w| = 0: it is never rejected.

The result is an ordinary :class:`lp.solution.Solution` of the inliers (rejected rows have weight 0,
their latents drop out of the redundancy), so σ0 and the χ² test are honest; ``solution.rejected``
lists what was rejected and why.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lp.distributions import norm_ppf
from lp.problem import SolveOptions

__all__ = [
    "solve_robust", "Huber", "Tukey", "Rejection", "baarda_critical", "row_statistics", "snoop",
]


@dataclass(frozen=True)
class Huber:
    """Huber's M-estimator: weight min(1, k/|z|). k = 1.345 gives 95 % efficiency at the normal."""

    k: float = 1.345

    def weight(self, z):
        """IRLS weights of standardised residuals ``z`` (array): 1 for |z| ≤ k, k/|z| beyond."""
        a = np.abs(z)
        return np.where(a <= self.k, 1.0, self.k / np.maximum(a, 1e-300))


@dataclass(frozen=True)
class Tukey:
    """Tukey's biweight: weight (1 − (z/c)²)² inside |z| < c, 0 outside. c = 4.685 (95 % efficiency)."""

    c: float = 4.685

    def weight(self, z):
        """IRLS weights of standardised residuals ``z`` (array): (1 − (z/c)²)² for |z| < c, 0 beyond."""
        u = np.abs(z) / self.c
        return np.where(u < 1.0, (1.0 - u * u) ** 2, 0.0)


@dataclass
class Rejection:
    """One rejected image row."""

    #: the observation batch (an :class:`lp.observations.ImageObservations` or a TiePoints) it belongs to
    observation: object
    #: its row in that batch
    row: int
    #: its label, as in reports
    label: str
    #: its standardized residual (Baarda's w) when it was rejected
    w: float
    #: why, one phrase: e.g. "Tukey weight 0", "|w| = 4.10 > 3.29"
    reason: str


def baarda_critical(alpha0: float = 0.001) -> float:
    """Two-sided critical value of the w-test at level alpha0 (3.29 for 0.1 %)."""
    return norm_ppf(1 - alpha0 / 2)


def row_statistics(sol):
    """(observation, row, w, label) arrays of every image row, in the order of the statistics: ``w``
    is the row's |w| (|w_n| of a curve point, max(|w_u|, |w_v|) otherwise; an untested component,
    NaN in :meth:`lp.solution.Solution.observation_statistics`, counts as 0)."""
    st = sol.observation_statistics()
    an = sol.analyzed
    owners, rows = [], []
    for part, run, _ in an.parts:
        owners += [part] * part.n
        rows.append(np.arange(part.n))
    for tie in an.ties:
        for part, run, _ in an.tie_parts[tie]:
            owners += [tie] * part.n
            rows.append(part.rows)
    rows = np.concatenate(rows) if rows else np.zeros(0, int)
    w = np.max(np.nan_to_num(np.abs(st["w"]), nan=0.0), axis=1)
    return np.array(owners, dtype=object), rows, w, st["label"]


def _set_all(an, weights: dict):
    for obs, w in weights.items():
        an.set_weights(obs, w)


def solve_robust(analyzed, values, estimator=None, snooping: bool = True, alpha0: float = 0.001,
                 options: SolveOptions | None = None, max_reweightings: int = 20, max_rejections=None):
    """Robust adjustment.

    1. ``estimator`` (Huber or Tukey; None skips this stage): IRLS — solve, compute every row's w,
       scale it by a robust spread (1.4826 × median |w|, at least 1), reweight, repeat until the
       weights settle. Rows that end with weight 0 (Tukey) or with |w|/spread above the critical
       value count as rejected.
    2. Reset the kept rows to weight 1 and solve (the inlier solution).
    3. ``snooping``: Baarda's data snooping — while the largest |w| of the kept rows exceeds the
       critical value at ``alpha0``, reject that row and re-solve (rejected rows that now pass their
       prediction test are *not* readmitted automatically).

    Returns the final Solution with ``solution.rejected`` (list of :class:`Rejection`).
    """
    opt = options or SolveOptions()
    an = analyzed
    obs_list = [o for o in an.problem.observations]
    weights = {o: np.ones(o.n) for o in obs_list}
    _set_all(an, weights)
    sol = an.solve(values, opt)
    rejected = []
    crit = baarda_critical(alpha0)
    if estimator is not None:
        for _ in range(max_reweightings):
            owners, rows, w, labels = row_statistics(sol)
            spread = max(1.4826 * float(np.median(w)), 1.0)
            new = {o: np.ones(o.n) for o in obs_list}
            rw = estimator.weight(w / spread)
            for o in obs_list:
                sel = owners == o
                new[o][rows[sel]] = rw[sel]
            change = max(float(np.abs(new[o] - weights[o]).max()) for o in obs_list)
            weights = new
            _set_all(an, weights)
            sol = an.solve(sol.values, opt, latents=sol.latents)
            if change < 1e-3:
                break
        owners, rows, w, labels = row_statistics(sol)
        spread = max(1.4826 * float(np.median(w)), 1.0)
        name = type(estimator).__name__
        for o in obs_list:
            sel = np.flatnonzero(owners == o)
            for k in sel:
                i = int(rows[k])
                if weights[o][i] == 0 or w[k] / spread > crit:
                    rejected.append(Rejection(o, i, str(labels[k]), float(w[k]),
                                              f"{name}: |w| / {spread:.2f} = {w[k] / spread:.2f} > {crit:.2f}"
                                              if weights[o][i] > 0 else f"{name} weight 0"))
                    weights[o][i] = 0.0
        weights = {o: (weights[o] > 0).astype(float) for o in obs_list}
        _set_all(an, weights)
        sol = an.solve(sol.values, opt, latents=sol.latents)
    if snooping:
        limit = max_rejections if max_rejections is not None else sum(o.n for o in obs_list) // 2
        sol, more = snoop(an, sol, weights, crit, limit - len(rejected), opt)
        rejected += more
    sol.rejected = rejected
    return sol


def snoop(an, sol, weights: dict, crit: float, limit: int, options=None):
    """Baarda's data snooping: while the largest |w| of the rows still weighted (``weights``:
    {observation batch: row weights}, changed in place) exceeds ``crit``, give that row weight 0 and
    re-solve ``an`` from ``sol``; at most ``limit`` rows. Returns ``(solution, [Rejection])``."""
    new = []
    while len(new) < limit:
        owners, rows, w, labels = row_statistics(sol)
        kept = np.array([weights[o][r] > 0 for o, r in zip(owners, rows)], bool)
        if not kept.any():
            break
        wk = np.where(kept, w, -np.inf)
        j = int(np.argmax(wk))
        if wk[j] <= crit:
            break
        o, i = owners[j], int(rows[j])
        weights[o][i] = 0.0
        an.set_weights(o, weights[o])
        new.append(Rejection(o, i, str(labels[j]), float(w[j]), f"|w| = {w[j]:.2f} > {crit:.2f}"))
        sol = an.solve(sol.values, options, latents=sol.latents)
    return sol, new
