"""Power of the suite's statistical checks (tests/stats.py, docs/testing.md "Statistical assertions").

Each kind of check, at the α the suite spends on it (1e-5), must still fail on a planted error: a bias
of 5 σ in every parameter, a σ wrong by 30 % (too small and too large). The planted errors are put
into real data of the suite (the circle Monte Carlo of tests/test_solver.py, the adjustment of
lp.sim.curves.lines_and_circles) or into synthetic honest draws. These tests test the checks, not an
estimator: the seeds are fixed, and each states the probability (for another draw) that the planted
error would go undetected, computed from the check's distribution: that is its own false-failure
probability: 1.4e-5 or below each (counted in the ledger).
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as st

from lp.curves import CircleCurve
from lp.problem import Problem
from lp.sim.curves import camera_variables, curve_observations, lines_and_circles, stereo_cameras
from lp.variables import CircleVar

import stats as S

ALPHA = 1e-5


def fails(check, *args, **kw) -> bool:
    try:
        check(*args, **kw)
    except AssertionError:
        return True
    return False


@pytest.fixture(scope="module")
def circle_mc():
    """The 100-trial circle Monte Carlo of tests/test_solver.py: errors against the truth (100 × 6) and
    the predicted a priori covariance."""
    rng = np.random.default_rng(2024)
    cams = stereo_cameras([0, 0, 0], 500, 30, 1600, 1024, 1024)
    views, truth = camera_variables(cams)
    circ = CircleVar("rim")
    truth[circ] = CircleVar.value_from([0, 0, 0], [0.05, 0.02, 1.0], 50)
    fixed = [v.intrinsics for v in views] + [v.pose for v in views]
    c, n, r, _ = CircleVar.split(truth[circ])
    ref = np.concatenate([c, n[:2] * np.sign(n[2]), [r]])
    est, cov = [], None
    for _ in range(100):
        obs = curve_observations(cams, views, [CircleCurve(circ)], truth, 150, 0.3, rng)
        sol = Problem(obs, fixed=fixed).analyze().solve(truth)
        _, _, p, C, _ = sol.presented(circ, scale_by_sigma0=False)
        est.append(p)
        cov = C if cov is None else cov
    return np.array(est) - ref, cov


@pytest.fixture(scope="module")
def adjustment():
    """One adjustment of lines and circles (σ 0.3 px) solved with its honest weights, and the σ0 it
    would have with weights 30 % off; with its z against the truth."""
    rng = np.random.default_rng(12)
    cams, views, curves, truth, obs = lines_and_circles(rng, sigma=0.3, n=50)
    fixed = [v.intrinsics for v in views] + [v.pose for v in views]
    sol = Problem(obs, fixed=fixed).analyze().solve(truth)
    rep = sol.report(truth=truth).to_dict()
    free = [p for p in rep["parameters"] if p["sigma"] is not None]
    z = {(p["group"], p["name"]): p["error_over_sigma"] for p in free}
    sigma = {(p["group"], p["name"]): p["sigma"] for p in free}
    return sol, z, sigma


# ---------------------------------------------------------------------------------------------
# z against the truth, Šidák threshold


def test_z_check_passes_honest_and_fails_a_5_sigma_bias_in_every_parameter(adjustment):
    """Real data: the z of a lines-and-circles adjustment pass; a bias of 5 σ planted in every
    parameter (z + 5) fails. At the suite's α = 4e-6 of a z check the threshold t is 4.75 (n = 2)
    to 5.3 (n = 30). Probability of missing the planted bias for another draw: every planted z below
    t, Φ(t − 5)^n: 1.8e-5 for n = 20, < 1e-5 for the n here; for the small families it is not small
    (n = 4, the sphere: 0.04; n = 7, the cylinder: 0.008; n = 2, the CLI test: 0.16). A 5 σ bias in a single
    parameter is caught with probability 1 − Φ(t − 5) ≈ 0.4-0.6 only: the z checks are sized for the
    suite, not for single-parameter biases, which the Monte-Carlo bias checks (t over n trials) see."""
    sol, z, _ = adjustment
    t = S.assert_z_within(z, 4e-6)
    n = len(z)
    miss = st.norm.cdf(t - 5.0) ** n
    assert n >= 20 and miss < 1e-5, (n, miss)
    assert fails(S.assert_z_within, {k: v + 5.0 for k, v in z.items()}, 4e-6)
    assert fails(S.assert_z_within, {k: v - 5.0 for k, v in z.items()}, 4e-6)
    for n_small, miss_small in ((2, 0.16), (4, 0.044), (7, 0.0078)):
        assert st.norm.cdf(S.z_threshold(n_small, 4e-6) - 5.0) ** n_small == pytest.approx(miss_small, rel=0.25)


def test_z_threshold_is_sidak_and_its_alpha_holds_by_simulation():
    t = S.z_threshold(30, 0.01)
    assert 2 * st.norm.sf(t) == pytest.approx(1 - 0.99 ** (1 / 30), rel=1e-9)
    rng = np.random.default_rng(0)
    share = np.mean(np.abs(rng.normal(size=(200_000, 30))).max(axis=1) >= t)
    assert abs(share - 0.01) < 6 * np.sqrt(0.01 * 0.99 / 200_000)  # 6 SD: probability 2e-9


# ---------------------------------------------------------------------------------------------
# σ0, χ²(dof) band


def test_sigma0_check_fails_weights_30_percent_off(adjustment):
    """Real data: the adjustment's σ0 passes; with every observation's σ stated 30 % too small
    (σ0 × 1.3) or too large (σ0 / 1.3) it fails (σ0 scales as 1 / the stated σ). Probability of
    missing it for another draw: P(χ²(dof) · 1.3² < hi² · dof) and P(χ²(dof) / 1.3² > lo² · dof),
    at the suite's α = 4e-6 of a σ0 check 1.3e-5 for this dof (572; < 1e-5 from about 600). With a stated allowance (the rendered cases' ±10 %) the band must still
    exclude 1.3 and 1/1.3 for dof ≥ 1000, which the assertion below shows."""
    sol, _, _ = adjustment
    dof = sol.dof
    ALPHA = 4e-6  # the suite's α of a σ0 check
    S.assert_sigma0(sol.sigma0, dof, ALPHA)
    lo, hi = S.sigma0_band(dof, ALPHA)
    miss = max(st.chi2.cdf(hi**2 * dof / 1.3**2, dof), st.chi2.sf(lo**2 * dof * 1.3**2, dof))
    assert dof >= 500 and miss < 2e-5, (dof, miss)
    assert fails(S.assert_sigma0, sol.sigma0 * 1.3, dof, ALPHA)
    assert fails(S.assert_sigma0, sol.sigma0 / 1.3, dof, ALPHA)
    lo, hi = S.sigma0_band(1000, ALPHA, (0.10, 0.10))
    assert 1 / 1.3 < lo and hi < 1.3


# ---------------------------------------------------------------------------------------------
# Monte Carlo: std ratio per parameter, pooled Mahalanobis, bias


def test_std_ratio_band_alone_cannot_see_30_percent_in_50_trials_the_pooled_test_can(circle_mc):
    """Real data, the circle's 100 trials: per parameter, the band of s/σ at α = 1e-5 (Šidák over 6)
    is about 0.66-1.37 for 100 trials (0.56-1.51 for 50), so a σ 30 % wrong is NOT detected by it
    (said so in docs/testing.md); the pooled Mahalanobis statistic Σ eᵀC⁻¹e ~ χ²(600) detects it in
    both directions. Probability of missing it for another draw: P(χ²(600) · 1.69 < hi) and
    P(χ²(600) / 1.69 > lo), about 2e-6 each (with 50 trials, χ²(300): 0.014 and 0.039, which is
    why tests/test_solver.py runs 100)."""
    err, cov = circle_mc
    lo, hi = S.std_ratio_band(100, ALPHA, 6)
    assert lo < 1 / 1.3 and 1.3 < hi  # the per-parameter band is too wide for 30 %
    S.assert_mahalanobis(err, cov, ALPHA)
    m_lo, m_hi = S.chi2_band(600, ALPHA)
    miss = max(st.chi2.sf(m_lo * 1.3**2, 600), st.chi2.cdf(m_hi / 1.3**2, 600))
    assert miss < 1e-5, miss
    # the predicted σ 30 % too small (errors 1.3 × as large as predicted) and 30 % too large
    assert fails(S.assert_mahalanobis, err, cov / 1.3**2, ALPHA)
    assert fails(S.assert_mahalanobis, err, cov * 1.3**2, ALPHA)
    assert fails(S.assert_mahalanobis, err, cov / 1.3**2, ALPHA, centred=True)
    assert fails(S.assert_mahalanobis, err, cov * 1.3**2, ALPHA, centred=True)


def test_std_ratio_band_sees_30_percent_with_enough_trials():
    """Synthetic honest draws: the per-parameter band (Šidák over 4) detects a σ 30 % wrong with a
    miss probability < 1e-5 only from about 800 trials (at 300, the sphere's in
    tests/test_montecarlo.py: 0.03 for σ too small, 0.08 for too large; at 500: 3e-4). Shown at 800."""
    n, k = 800, 4
    lo, hi = S.std_ratio_band(n, ALPHA, k)
    miss = max(st.chi2.cdf(hi**2 * (n - 1) / 1.3**2, n - 1), st.chi2.sf(lo**2 * (n - 1) * 1.3**2, n - 1))
    assert miss < 1e-5, (lo, hi, miss)
    x = np.random.default_rng(3).normal(size=(n, k))
    r = x.std(axis=0, ddof=1)
    assert np.all((lo < r) & (r < hi))
    assert np.all((r * 1.3 > hi) & (r / 1.3 < lo))


def test_bias_check_fails_a_5_sigma_bias(circle_mc):
    """Real data, the circle's 50 trials: |mean| / (s/√n) passes; a bias of 5 σ (of one trial's σ)
    planted in every parameter is a t of 5 √50 ≈ 35 against a threshold of 5.4: missed with
    probability < 1e-12 even in a single parameter (the bias check is the one that sees a bias
    in one parameter)."""
    err, cov = circle_mc
    n = len(err)
    t_thr = S.bias_threshold(n, ALPHA, 6)

    def check(e):
        t = e.mean(axis=0) / (e.std(axis=0, ddof=1) / np.sqrt(n))
        assert np.all(np.abs(t) < t_thr), t

    check(err)
    sd = np.sqrt(np.diag(cov))
    assert fails(check, err + 5 * sd)
    for j in range(6):  # in any single parameter too
        planted = err.copy()
        planted[:, j] += 5 * sd[j]
        assert fails(check, planted)
    assert st.nct.cdf(t_thr, n - 1, 5 * np.sqrt(n)) < 1e-12


# ---------------------------------------------------------------------------------------------
# binomial counts


def test_binomial_count_of_rows_outside_their_band_fails_a_sigma_30_percent_wrong():
    """Synthetic honest draws: 30 Monte-Carlo rows of 50 trials (the default fixture's run of
    tests/test_montecarlo.py): the count of rows whose s/σ is outside the 95 % band is
    Binomial(30, 0.05) for an honest σ and must be ≤ binom_max(30, 0.05, 1e-5). With every σ 30 %
    too small, a row is outside with probability p1 = P(1.3 · s/σ > hi or < lo) ≈ 0.77 and the count
    ~ Binomial(30, p1) is above the limit with probability > 1 − 2e-5 (too small: p1 = 0.80; too
    large: p1 = 0.69, miss 1.4e-5)."""
    from lp.sim.montecarlo import ratio_band

    k, n = 30, 50
    lo, hi = ratio_band(n)
    c = S.binom_max(k, 0.05, ALPHA)
    assert st.binom.sf(c, k, 0.05) <= ALPHA
    for factor in (1.3, 1 / 1.3):
        p1 = st.chi2.sf(hi**2 * (n - 1) / factor**2, n - 1) + st.chi2.cdf(lo**2 * (n - 1) / factor**2, n - 1)
        assert st.binom.cdf(c, k, p1) < 2e-5, (factor, p1)
    r = np.random.default_rng(5).normal(size=(n, k)).std(axis=0, ddof=1)
    assert np.sum((r < lo) | (r > hi)) <= c
    assert np.sum((1.3 * r < lo) | (1.3 * r > hi)) > c
    assert np.sum((r / 1.3 < lo) | (r / 1.3 > hi)) > c


def test_binom_limits_are_the_tail_quantiles():
    for n, p, a in ((12, 0.05, 2e-5), (1000, 0.001, 1e-5), (30, 0.05, 1e-5)):
        c = S.binom_max(n, p, a)
        assert st.binom.sf(c, n, p) <= a < st.binom.sf(c - 1, n, p)
    for n, p, a in ((100, 0.99, 1e-5), (500, 0.95, 1e-5)):
        c = S.binom_min(n, p, a)
        assert st.binom.cdf(c - 1, n, p) <= a < st.binom.cdf(c, n, p)
