"""Monte-Carlo study of the default fixture: predicted σ against the scatter of re-simulated trials."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lp.sim.montecarlo import ratio_band, run_montecarlo

from stats import binom_max, bias_threshold, std_ratio_band

ROOT = Path(__file__).resolve().parents[1]


def test_ratio_band_matches_chi_distribution_by_simulation():
    lo, hi = ratio_band(50)
    rng = np.random.default_rng(0)
    r = rng.normal(size=(20000, 50)).std(axis=1, ddof=1)
    # fixed seed; for another draw the share's SD is 0.0015: 0.01 is 6.5 SD (probability 1e-10)
    assert abs(np.mean((r >= lo) & (r <= hi)) - 0.95) < 0.01


def test_predicted_sigma_matches_scatter_on_the_default_fixture(tmp_path):
    res = run_montecarlo(ROOT / "fixtures" / "default.toml", trials=50, progress=False)
    assert res.converged == 50
    n, k = res.converged, len(res.rows)
    # rows outside their 95 % band: false-failure probability 1e-5 (Binomial(k, 0.05), rows taken as
    # independent); a σ 30 % wrong puts about 3/4 of the rows outside
    assert sum(not r.inside for r in res.rows) <= binom_max(k, 0.05, 1e-5), res.to_text()
    # every ratio: false-failure probability 1e-5 (χ²(n − 1), Šidák over the k rows)
    lo, hi = std_ratio_band(n, 1e-5, k)
    assert all(lo <= r.ratio <= hi for r in res.rows), res.to_text()
    # no bias beyond what the scatter allows: false-failure probability 1e-5 (t(n − 1), Šidák over k)
    t = bias_threshold(n, 1e-5, k)
    assert all(abs(r.bias) < t * r.empirical_std / np.sqrt(n) for r in res.rows), res.to_text()
    doc = json.loads(res.to_json(tmp_path / "mc.json"))
    rows = doc["rows"]
    assert doc["converged"] == res.converged and "numpy" in doc["environment"]["packages"]
    assert {"name", "group", "predicted_sigma", "empirical_std", "rmse", "bias", "ratio", "band"} <= set(rows[0])
    res.to_html(tmp_path / "mc.html")
    assert "data:image/png;base64," in (tmp_path / "mc.html").read_text()


def test_montecarlo_cli_rejects_too_few_trials():
    out = subprocess.run([sys.executable, "-m", "lp.cli", "montecarlo", str(ROOT / "fixtures" / "default.toml"),
                          "--trials", "2"], capture_output=True, text=True)
    assert out.returncode == 2
    assert "--trials" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.parametrize("fixture, trials", [("cylinder.toml", 50), ("sphere.toml", 300), ("table11.toml", 30)])
def test_predicted_sigma_matches_scatter_for_parts(fixture, trials):
    """The cylinder (rims + outlines), the sphere (outline only) and the Table 11 complex object.

    The sphere has 4 strongly correlated parameters, so a short run moves all its ratios together: its
    first 50 trials (seeds 1000-1049) give X0's ratio 1.33, 400 trials from seeds 1000 / 5000 / 9000
    give 1.07 / 0.93 / 1.01. It takes 300 trials (about 2 s), which narrows the band instead."""
    res = run_montecarlo(ROOT / "fixtures" / fixture, trials=trials, progress=False)
    assert res.converged == trials, res.failures
    # rows outside their 95 % band: false-failure probability 1e-5 (Binomial(rows, 0.05), rows taken
    # as independent; the sphere's 4 correlated ones are why it has 300 trials)
    outside = sum(not r.inside for r in res.rows)
    assert outside <= binom_max(len(res.rows), 0.05, 1e-5), res.to_text()
    # every ratio: false-failure probability 1e-5 (χ²(n − 1), Šidák over the rows)
    lo, hi = std_ratio_band(res.converged, 1e-5, len(res.rows))
    assert all(lo <= r.ratio <= hi for r in res.rows), res.to_text()
