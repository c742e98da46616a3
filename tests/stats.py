"""Thresholds of the suite's statistical assertions, sized by their false-failure probability.

Every function takes ``alpha``: the probability that the assertion fails for an honest estimator
(unbiased, with the σ it reports), i.e. that an honest draw lands outside the band. The suite's
budget is the sum of those αs over all assertions and parametrized instances (docs/testing.md,
"Statistical assertions"), below 1e-3. Where several quantities are tested at once (the z of every
parameter, the ratio of every parameter's scatter), the α is the family's, split by Šidák's
1 − (1 − α)^(1/n) (exact for independent tests, conservative for positively dependent ones, which
the z of one adjustment's correlated parameters are for a max-|z| test).

Distributions assumed for an honest estimator:

* z = (estimate − truth) / σ ~ N(0, 1)                                    -> z_threshold
* σ0² · dof ~ χ²(dof)  (σ0 = √(vᵀPv / dof) with the a priori weights)       -> sigma0_band
* (n − 1) s² / σ² ~ χ²(n − 1)  (s: sample std of n trials, ddof = 1)       -> std_ratio_band
* mean / (s / √n) ~ t(n − 1)                                              -> bias_threshold
* Σ_trials eᵀ C⁻¹ e ~ χ²(n · P)  (e: error of P parameters, C their covariance;
  about the sample mean instead of the truth: χ²((n − 1) · P))           -> mahalanobis / chi2_band
* a count of n independent events of probability p ~ Binomial(n, p)      -> binom_max / binom_min
"""
from __future__ import annotations

import numpy as np
from scipy import stats as _st


def sidak(alpha: float, n: int) -> float:
    """The per-test false-failure probability that gives a family of ``n`` independent tests the
    probability ``alpha`` of at least one failure: 1 − (1 − α)^(1/n)."""
    if n < 1:
        raise ValueError("n must be at least 1")
    return float(-np.expm1(np.log1p(-alpha) / n))


def z_threshold(n: int, alpha: float) -> float:
    """Two-sided threshold t for max |z| over ``n`` standard-normal z: P(max |z| ≥ t) = α for
    independent z (Šidák), Φ⁻¹(1 − α₁/2) with α₁ = sidak(α, n)."""
    return float(_st.norm.isf(sidak(alpha, n) / 2))


def assert_z_within(z: dict, alpha: float, context=None) -> float:
    """Assert that every z of the dict {name: z} is within z_threshold(len(z), alpha); return that
    threshold. False-failure probability for an honest estimator: ``alpha`` (≤ for correlated z)."""
    assert len(z) > 0, "no z to test"
    t = z_threshold(len(z), alpha)
    worst = max(z, key=lambda k: abs(z[k]))
    assert abs(z[worst]) < t, (context, f"{worst}: z = {z[worst]:+.2f}, threshold {t:.2f} "
                                        f"(n = {len(z)}, alpha = {alpha:g})")
    return t


def chi2_band(dof: float, alpha: float) -> tuple[float, float]:
    """Central band (lo, hi) of a χ²(dof) variable: P(X < lo) = P(X > hi) = α/2."""
    return float(_st.chi2.ppf(alpha / 2, dof)), float(_st.chi2.isf(alpha / 2, dof))


def sigma0_band(dof: float, alpha: float, allowance: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float]:
    """Band (lo, hi) for σ0 = √(χ² / dof) with χ² ~ χ²(dof): P(σ0 outside) = α for an honest
    adjustment. ``allowance`` = (down, up) widens it for a stated systematic, relative:
    (lo · (1 − down), hi · (1 + up)); the caller says which systematic and why."""
    lo, hi = chi2_band(dof, alpha)
    return float(np.sqrt(lo / dof) * (1 - allowance[0])), float(np.sqrt(hi / dof) * (1 + allowance[1]))


def assert_sigma0(sigma0: float, dof: float, alpha: float, allowance=(0.0, 0.0), context=None):
    """Assert σ0 inside sigma0_band(dof, alpha, allowance); return the band."""
    lo, hi = sigma0_band(dof, alpha, allowance)
    assert lo < sigma0 < hi, (context, f"sigma0 = {sigma0:.4f} outside ({lo:.4f}, {hi:.4f}), dof = {dof}, "
                                       f"alpha = {alpha:g}, allowance = {allowance}")
    return lo, hi


def std_ratio_band(n: int, alpha: float, k: int = 1) -> tuple[float, float]:
    """Band (lo, hi) for s / σ, s the sample standard deviation (ddof = 1) of ``n`` normal draws of
    standard deviation σ, for each of ``k`` quantities at once (Šidák): (n − 1) s²/σ² ~ χ²(n − 1)."""
    lo, hi = chi2_band(n - 1, sidak(alpha, k))
    return float(np.sqrt(lo / (n - 1))), float(np.sqrt(hi / (n - 1)))


def bias_threshold(n: int, alpha: float, k: int = 1) -> float:
    """Threshold t for |mean| / (s / √n) of ``n`` normal draws of mean 0, for each of ``k``
    quantities at once (Šidák): the two-sided t(n − 1) quantile."""
    return float(_st.t.isf(sidak(alpha, k) / 2, n - 1))


def mahalanobis(errors, cov, centred: bool = False) -> tuple[float, int]:
    """Pooled Mahalanobis statistic of ``errors`` (n trials × P parameters) with the predicted
    covariance ``cov`` (P × P): Σ_trials eᵀ C⁻¹ e and its degrees of freedom, n · P against the truth,
    (n − 1) · P about the sample mean (``centred``: tests σ alone, not the bias). For an honest
    estimator it is χ²(dof); a σ wrong by a factor k in every parameter scales it by 1/k²."""
    e = np.asarray(errors, float)
    if centred:
        e = e - e.mean(axis=0)
    n, p = e.shape
    L = np.linalg.cholesky(np.asarray(cov, float))
    w = np.linalg.solve(L, e.T)
    return float(np.sum(w * w)), (n - 1) * p if centred else n * p


def assert_mahalanobis(errors, cov, alpha: float, centred: bool = False, context=None):
    """Assert the pooled Mahalanobis statistic inside chi2_band(dof, alpha); return (statistic, band)."""
    m, dof = mahalanobis(errors, cov, centred)
    lo, hi = chi2_band(dof, alpha)
    assert lo < m < hi, (context, f"pooled Mahalanobis {m:.1f} outside ({lo:.1f}, {hi:.1f}), dof = {dof}, "
                                  f"ratio {np.sqrt(m / dof):.3f}, alpha = {alpha:g}")
    return m, (lo, hi)


def binom_max(n: int, p: float, alpha: float) -> int:
    """The largest count c with P(X > c) ≤ α for X ~ Binomial(n, p): assert count ≤ binom_max."""
    return int(_st.binom.isf(alpha, n, p))


def binom_min(n: int, p: float, alpha: float) -> int:
    """The smallest count c with P(X < c) ≤ α for X ~ Binomial(n, p): assert count ≥ binom_min."""
    c = int(_st.binom.ppf(alpha, n, p))
    return c if _st.binom.cdf(c - 1, n, p) <= alpha else c - 1
