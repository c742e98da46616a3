"""What makes a converged solution untrustworthy, beyond the rank check: named warnings.

:func:`diagnose` looks at a :class:`lp.solution.Solution` for

- a **false minimum**: vᵀPv far above its χ² distribution (:data:`CHI2_HIGH`: upper-tail probability
  below :data:`CHI2_WARNING_ALPHA`, not the report's 5 % test, which 2.5 % of honest adjustments fail
  high), or curve points sit far off
  their curve while the fitted curve passes near them elsewhere (:data:`POINTS_OFF_CURVE`: a global
  re-association at the solution, :meth:`lp.problem.AnalyzedProblem.reassociate`, would move them and
  lower their cost by more than the square of Baarda's critical value). A χ² failure on the *low* side
  (σ's stated too large) is no false minimum and gives no warning;
- **weakly determined parameters** (:data:`WEAK_PARAMETER`): for each free presented parameter the
  cost is evaluated at ±2σ along its conditional direction (the other globals at their linear
  optimum, the latents back-substituted) and compared with the quadratic prediction, 4 (σ² units);
  a ratio outside :data:`LINEARITY_BAND` names the parameter: its σ is not to be trusted.

The measure, its threshold and the ratios measured on the fixtures are in docs/solver.md ("Trust").
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lp.distributions import chi2_isf, norm_isf
from lp.errors import ProblemError
from lp.kernels import present_function
from lp.observations import CurvePoints
from lp.report import BAARDA_ALPHA0

if TYPE_CHECKING:  # pragma: no cover
    from lp.solution import Solution

__all__ = [
    "Diagnostic", "LinearityRatio", "diagnose", "chi2_high", "points_off_curve", "linearity_ratios",
    "weak_parameters", "CHI2_HIGH", "POINTS_OFF_CURVE", "WEAK_PARAMETER", "LINEARITY_BAND",
    "LINEARITY_STEP", "CHI2_WARNING_ALPHA",
]

#: code of the warning: vᵀPv far above its χ²(dof) distribution
CHI2_HIGH = "chi2_high"
#: upper-tail probability of χ²(dof) below which vᵀPv gives a :data:`CHI2_HIGH` warning: the rate of
#: false alarms on honest adjustments (a false minimum's points on the wrong branch give p ~ 1e-100)
CHI2_WARNING_ALPHA = 1e-6
#: code of the warning: curve points far off their curve while the curve passes near them elsewhere
POINTS_OFF_CURVE = "points_off_curve"
#: code of the warning: the cost at ±2σ of a parameter is far from the quadratic prediction
WEAK_PARAMETER = "weak_parameter"
#: the step of the linearity check, in σ of the parameter (the quadratic prediction is its square)
LINEARITY_STEP = 2.0
#: the band of (cost(±2σ) − cost) / 4 outside which a parameter's σ is not to be trusted
#: (calibrated in docs/solver.md: 0.975-1.021 on every fixture, 0.72-2.05 for table11's freed bore tilts)
LINEARITY_BAND = (0.8, 1.25)


@dataclass(frozen=True)
class Diagnostic:
    """One warning about a solution: ``code`` (:data:`CHI2_HIGH`, :data:`POINTS_OFF_CURVE`,
    :data:`WEAK_PARAMETER`), ``message`` (one sentence, no "WARNING:" prefix) and ``parameter`` (the
    label of the parameter it names, e.g. ``"cylinder 'hole' ax"``; None when it names none)."""

    code: str
    message: str
    parameter: str | None = None


@dataclass(frozen=True)
class LinearityRatio:
    """The linearity check of one free presented parameter: ``label`` (``"group name"`` as the report
    says it), ``sigma`` (its a priori σ, in the presented unit), ``minus`` and ``plus``: the rise of the
    cost at −2σ and +2σ over the quadratic prediction 4 (1 where the linearisation holds; inf where the
    step leaves the valid values or the cost is not finite)."""

    label: str
    sigma: float
    minus: float
    plus: float

    @property
    def worst(self) -> float:
        """The side farther from 1 (on a log scale)."""
        def dist(r):
            return math.inf if not (r > 0 and math.isfinite(r)) else abs(math.log(r))
        return self.minus if dist(self.minus) >= dist(self.plus) else self.plus

    def within(self, band=LINEARITY_BAND) -> bool:
        """True when both sides lie in ``band`` (lo, hi)."""
        return all(band[0] <= r <= band[1] for r in (self.minus, self.plus))


def diagnose(solution: "Solution") -> list[Diagnostic]:
    """Every warning about ``solution``: :func:`chi2_high`, then
    :func:`points_off_curve`, then :func:`weak_parameters` (only for a converged solution: away from a
    minimum the cost has a slope and the check means nothing). Empty when nothing is wrong."""
    out = chi2_high(solution) + points_off_curve(solution)
    if solution.converged:
        out += weak_parameters(solution)
    return out


def chi2_high(solution: "Solution", alpha: float = CHI2_WARNING_ALPHA) -> list[Diagnostic]:
    """One :data:`CHI2_HIGH` warning when the upper-tail probability of vᵀPv under χ²(dof)
    (:meth:`lp.solution.Solution.chi2_p_value`) is below ``alpha``, else none (also for dof ≤ 0). A
    vᵀPv far *below* its distribution (σ's stated too large) is no false minimum: no warning."""
    dof = solution.dof
    if dof <= 0 or not math.isfinite(solution.cost) or solution.chi2_p_value() >= alpha:
        return []
    upper = chi2_isf(alpha, dof)
    return [Diagnostic(CHI2_HIGH, (
        f"vᵀPv {solution.cost:.4g} is far above its χ² distribution (bound {upper:.4g} for dof {dof} at "
        f"upper-tail probability {alpha:g}; σ0 {solution.sigma0:.3g}): a false minimum (points on the "
        f"wrong part of their curve, a wrong start), gross errors, or a priori σ's too small; the "
        f"σ's are not to be trusted"))]


def points_off_curve(solution: "Solution") -> list[Diagnostic]:
    """One :data:`POINTS_OFF_CURVE` warning when some curve points would take a t on another part of
    their curve at the solution (:meth:`lp.problem.AnalyzedProblem.reassociate`) and lower their
    whitened cost by more than k², k = Baarda's critical value (3.29 for α0 = 0.1 %): they sit far off
    their curve while it passes near them. The message gives their number, their largest residual and
    the largest distance of the curve elsewhere (px)."""
    an = solution.analyzed
    x, lat = solution.values, solution.latents
    lat_re, moved = an.reassociate(x, lat)
    if not moved:
        return []
    k2 = norm_isf(BAARDA_ALPHA0 / 2) ** 2
    cams = an.cameras(x)
    n, off_px, near_px, drop = 0, 0.0, 0.0, 0.0
    for part, _, _ in an.parts:
        if not isinstance(part, CurvePoints) or lat_re.get(part) is lat.get(part):
            continue
        rows = np.flatnonzero(lat_re[part][:, 0] != lat[part][:, 0])
        if not rows.size:
            continue
        vals = [x[v] for v in part.curve.vars]
        cam = cams[part.view]
        C = cam.pose.C_world
        q_old, c_old = an.row_costs(part, rows, cam, vals, lat[part][rows, 0], C)
        q_new, c_new = an.row_costs(part, rows, cam, vals, lat_re[part][rows, 0], C)
        far = c_old - c_new > k2
        if not far.any():
            continue
        n += int(far.sum())
        drop += float(np.sum((c_old - c_new)[far]))
        off_px = max(off_px, float(np.linalg.norm(q_old - part.q[rows], axis=1)[far].max()))
        near_px = max(near_px, float(np.linalg.norm(q_new - part.q[rows], axis=1)[far].max()))
    if not n:
        return []
    return [Diagnostic(POINTS_OFF_CURVE, (
        f"{n} curve points sit far off their curve (residuals up to {off_px:.3g} px) while the fitted "
        f"curve passes within {near_px:.3g} px of each elsewhere: a false minimum (their t on the wrong "
        f"part of the curve; re-associated, vᵀPv would drop by {drop:.4g}); solve again from these values "
        f"with re-association (SolveOptions.max_reassociations)"))]


def linearity_ratios(solution: "Solution") -> list[LinearityRatio]:
    """The linearity check of every free presented parameter (in the report's order).

    For a presented quantity p = g·Δ (g its gradient over the free tangent parameters, σ² = g Q gᵀ)
    the conditional direction Δ = ±2 Q gᵀ / σ moves p by ±2σ and the other globals to their linear
    optimum given p; the quadratic model predicts a rise of the cost by exactly 4. The state is
    :meth:`lp.problem.AnalyzedProblem.apply_step` of the linearisation at the solution (the latents
    back-substituted, not re-optimised), and each side costs one evaluation of the residuals
    (:meth:`lp.problem.AnalyzedProblem.linearize`); the runners are left linearised at the solution.
    """
    an = solution.analyzed
    x0, lat0 = solution.values, solution.latents
    _, _, c0 = an.linearize(x0, lat0)
    Q = solution.Q
    rows = []  # (label, sigma, [step +, step −])
    for var in an.vars:
        chart = var.chart(x0[var])
        names, _ = var.present_names_for(chart)
        _, J = present_function(var, chart)(x0[var])
        J = np.asarray(J)
        idx = an.full_index(var)
        for k, name in enumerate(names):
            g = np.zeros(an.n_full)
            g[idx] = J[k]
            gf = g @ an.P
            var_k = float(gf @ Q @ gf)
            if not np.any(gf != 0) or not var_k > 0:
                continue
            d = LINEARITY_STEP * (Q @ gf) / math.sqrt(var_k)
            # every state from the one linearisation at the solution, before any other evaluation
            rows.append((f"{var.label} {name}".strip(), math.sqrt(var_k),
                         [an.apply_step(x0, lat0, s * d) for s in (-1.0, 1.0)]))
    out = []
    for label, sigma, states in rows:
        r = []
        for x, lat in states:
            try:
                x = an.check_values(x)
                _, _, c = an.linearize(x, lat)
            except ProblemError:
                c = math.inf
            r.append((c - c0) / LINEARITY_STEP ** 2 if np.isfinite(c) else math.inf)
        out.append(LinearityRatio(label, sigma, r[0], r[1]))
    an.linearize(x0, lat0)
    return out


def weak_parameters(solution: "Solution", band=LINEARITY_BAND) -> list[Diagnostic]:
    """One :data:`WEAK_PARAMETER` warning per free presented parameter whose :func:`linearity_ratios`
    leave ``band``, naming it (``parameter``) with both ratios and the advice to hold it or add a view."""
    out = []
    for r in linearity_ratios(solution):
        if r.within(band):
            continue
        out.append(Diagnostic(WEAK_PARAMETER, (
            f"the σ of {r.label} is not to be trusted: the cost at −2σ / +2σ is {r.minus:.2f} / "
            f"{r.plus:.2f} of the quadratic prediction (band {band[0]:g}-{band[1]:g}); hold it or add a view"),
            parameter=r.label))
    return out
