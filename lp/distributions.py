"""Quantiles and tail probabilities of the test statistics' distributions: χ², Student's t, normal.

The same numbers as ``scipy.stats`` (``chi2``, ``t``, ``norm``: the same ``scipy.special`` functions
that their ``ppf``/``sf``/``isf`` call), without importing ``scipy.stats`` (about half a second):
the adjustment's report, its diagnostics and the robust tests need a handful of scalars, not the
statistics package. Every function takes and returns plain floats; an argument outside its domain
(degrees of freedom ≤ 0, a probability outside [0, 1], NaN) gives NaN, as ``scipy.stats`` does.
"""
from __future__ import annotations

import math

__all__ = ["chi2_ppf", "chi2_isf", "chi2_sf", "t_ppf", "norm_ppf", "norm_isf", "norm_pdf"]


def _special():
    import scipy.special

    return scipy.special


def _probability(p: float) -> bool:
    return 0.0 <= p <= 1.0


def chi2_ppf(p: float, dof: float) -> float:
    """The ``p`` quantile of χ² with ``dof`` degrees of freedom (``scipy.stats.chi2.ppf``)."""
    if not (dof > 0 and _probability(p)):
        return math.nan
    if p == 1.0:
        return math.inf
    return float(2.0 * _special().gammaincinv(dof / 2.0, p))


def chi2_isf(p: float, dof: float) -> float:
    """The upper ``p`` quantile of χ² with ``dof`` degrees of freedom (``scipy.stats.chi2.isf``)."""
    if not (dof > 0 and _probability(p)):
        return math.nan
    if p == 0.0:
        return math.inf
    if p == 1.0:
        return 0.0
    return float(_special().chdtri(dof, p))


def chi2_sf(x: float, dof: float) -> float:
    """P(χ²_dof > ``x``) (``scipy.stats.chi2.sf``): 1 for ``x`` ≤ 0, 0 for ``x`` = ∞."""
    if not dof > 0 or math.isnan(x):
        return math.nan
    if x <= 0.0:
        return 1.0
    if x == math.inf:
        return 0.0
    return float(_special().chdtrc(dof, x))


def t_ppf(p: float, dof: float) -> float:
    """The ``p`` quantile of Student's t with ``dof`` degrees of freedom (``scipy.stats.t.ppf``)."""
    if not (dof > 0 and _probability(p)):
        return math.nan
    if p in (0.0, 1.0):
        return -math.inf if p == 0.0 else math.inf
    return float(_special().stdtrit(dof, p))


def norm_ppf(p: float) -> float:
    """The ``p`` quantile of the standard normal distribution (``scipy.stats.norm.ppf``)."""
    if not _probability(p):
        return math.nan
    return float(_special().ndtri(p))


def norm_isf(p: float) -> float:
    """The upper ``p`` quantile of the standard normal distribution (``scipy.stats.norm.isf``)."""
    if not _probability(p):
        return math.nan
    return float(-_special().ndtri(p))


def norm_pdf(x):
    """The standard normal density at ``x`` (a float or a numpy array; ``scipy.stats.norm.pdf``)."""
    import numpy as np

    return np.exp(-np.asarray(x, float) ** 2 / 2.0) / np.sqrt(2 * np.pi)
