"""The ``[solver]`` and ``[report]`` sections of a scene file (docs/scene-format.md): options of the
adjustment and of its report.
"""
from __future__ import annotations

from lp.problem import SolveOptions
from lp.scene.model import ReportOptions
from lp.scene.reading import ParseContext

__all__ = ["SOLVER_KEYS", "REPORT_KEYS", "parse_solver", "parse_report"]

#: keys of ``[solver]``.
SOLVER_KEYS = ("method", "max_iterations", "xtol", "ftol", "rank_tol")
#: keys of ``[report]``.
REPORT_KEYS = ("scale_by_sigma0", "alpha", "n_residuals")
#: the most solver iterations and listed residuals a scene may ask for.
MAX_ITERATIONS = 100_000
MAX_N_RESIDUALS = 1_000_000


def parse_solver(ctx: ParseContext, tab) -> SolveOptions:
    """``[solver]`` (``method`` gn or lm, ``max_iterations``, ``xtol``, ``ftol``, ``rank_tol``) as
    :class:`lp.problem.SolveOptions`; missing keys keep its defaults."""
    tab = ctx.table(tab, "solver")
    ctx.keys(tab, "solver", SOLVER_KEYS, "[solver]")
    kw = {}
    if "method" in tab:
        kw["method"] = ctx.choice(tab["method"], "solver.method", ("gn", "lm"), "method")
    if "max_iterations" in tab:
        kw["max_iterations"] = ctx.integer(tab["max_iterations"], "solver.max_iterations", minimum=1,
                                           maximum=MAX_ITERATIONS)
    for k in ("xtol", "ftol", "rank_tol"):
        if k in tab:
            kw[k] = ctx.number(tab[k], f"solver.{k}", positive=True)
    return SolveOptions(**kw)


def parse_report(ctx: ParseContext, tab) -> ReportOptions:
    """``[report]`` (``scale_by_sigma0``, ``alpha`` in (0, 1), ``n_residuals``) as ReportOptions."""
    tab = ctx.table(tab, "report")
    ctx.keys(tab, "report", REPORT_KEYS, "[report]")
    opt = ReportOptions()
    if "scale_by_sigma0" in tab:
        opt.scale_by_sigma0 = ctx.boolean(tab["scale_by_sigma0"], "report.scale_by_sigma0")
    if "alpha" in tab:
        a = ctx.number(tab["alpha"], "report.alpha", positive=True)
        if not a < 1:
            raise ctx.error("report.alpha", f"must be between 0 and 1, not {a:g}")
        opt.alpha = a
    if "n_residuals" in tab:
        opt.n_residuals = ctx.integer(tab["n_residuals"], "report.n_residuals", minimum=0, maximum=MAX_N_RESIDUALS)
    return opt
