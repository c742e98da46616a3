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
    # the bookkeeping: every trial converged, one σ0 per trial (all different: each has its own noise)
    assert doc["trials"] == 50 and doc["failed"] == [] and doc["converged_trials"] == list(range(50))
    assert doc["seed"] == 1000 and doc["timing"]["workers"] == 1 and doc["timing"]["trial_s_median"] > 0
    assert len(set(doc["sigma0"])) == 50 and all(0 < s < 2 for s in doc["sigma0"])
    assert doc["sigma0_mean"] == pytest.approx(np.mean(doc["sigma0"]), rel=1e-15)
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
    first 50 trials (seeds 1000-1049, before the trials were seeded by SeedSequence spawning) gave X0's
    ratio 1.33, 400 trials from seeds 1000 / 5000 / 9000 gave 1.07 / 0.93 / 1.01. It takes 300 trials
    (about 2 s), which narrows the band instead."""
    res = run_montecarlo(ROOT / "fixtures" / fixture, trials=trials, progress=False)
    assert res.converged == trials, res.failures
    # rows outside their 95 % band: false-failure probability 1e-5 (Binomial(rows, 0.05), rows taken
    # as independent; the sphere's 4 correlated ones are why it has 300 trials)
    outside = sum(not r.inside for r in res.rows)
    assert outside <= binom_max(len(res.rows), 0.05, 1e-5), res.to_text()
    # every ratio: false-failure probability 1e-5 (χ²(n − 1), Šidák over the rows)
    lo, hi = std_ratio_band(res.converged, 1e-5, len(res.rows))
    assert all(lo <= r.ratio <= hi for r in res.rows), res.to_text()


def test_failed_trials_are_kept_with_their_seeds_and_messages(monkeypatch, tmp_path):
    """A trial whose solve raises and one that does not converge are left out of the rows and listed
    under ``failed`` with their seeds; the σ0 of the others are those of their own solutions."""
    from lp.errors import ProblemError
    from lp.problem import AnalyzedProblem

    solve, calls, sigma0 = AnalyzedProblem.solve, [], []

    def flaky(self, *args, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise ProblemError("made to fail")
        sol = solve(self, *args, **kw)
        if len(calls) == 3:
            sol.converged, sol.message = False, "made not to converge"
        else:
            sigma0.append(sol.sigma0)
        return sol

    monkeypatch.setattr(AnalyzedProblem, "solve", flaky)
    res = run_montecarlo(ROOT / "fixtures" / "default.toml", trials=5, seed=7, progress=False)
    assert (res.trials, res.converged, len(res.estimates)) == (5, 3, 3)
    doc = json.loads(res.to_json(tmp_path / "mc.json"))
    assert doc["failed"] == [{"trial": 1, "message": "made to fail"}, {"trial": 2, "message": "made not to converge"}]
    assert doc["converged_trials"] == [0, 3, 4] and doc["sigma0"] == sigma0
    assert doc["sigma0_mean"] == pytest.approx(np.mean(sigma0), rel=1e-15)
    assert "trial failed: trial 1: made to fail" in res.to_text()


def test_montecarlo_cli_json_to_stdout():
    out = subprocess.run([sys.executable, "-m", "lp.cli", "montecarlo", str(ROOT / "fixtures" / "default.toml"),
                          "--trials", "3", "--json", "-", "-q"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert (doc["trials"], doc["converged"], doc["failed"], doc["converged_trials"]) == (3, 3, [], [0, 1, 2])
    assert len(doc["sigma0"]) == 3 and doc["rows"] and "environment" in doc


def test_a_held_parameter_is_marked_in_the_rows():
    """fixtures/plane_cylinder.toml fixes the cut's rot_z: its κ row says so (the adjustment report's
    'held'), the other rows do not."""
    res = run_montecarlo(ROOT / "fixtures" / "plane_cylinder.toml", trials=3, progress=False)
    held = {(r.group, r.name): r.held for r in res.rows if r.held}
    assert held == {("box 'cut'", "kappa"): ("rot_z",)}
    assert "(held by fixed rot_z)" in res.to_text()
    assert [r["held"] for r in json.loads(res.to_json())["rows"] if r["name"] == "kappa"] == [["rot_z"]]


def test_a_trial_depends_on_its_seed_alone_and_equals_a_freshly_analysed_problem():
    """MonteCarloStudy analyses once and replaces the pixels per trial: a trial gives bit for bit what a
    new problem with the same noise gives, whatever trials ran before it (so a runner may run trials in
    any order, or in other processes, by seed)."""
    from lp.problem import Problem
    from lp.sim.montecarlo import MonteCarloStudy, renoised

    study = MonteCarloStudy(ROOT / "fixtures" / "default.toml")
    first = study.trial(1003)
    study.trial(1001)
    again = study.trial(1003)
    other = MonteCarloStudy(ROOT / "fixtures" / "default.toml").trial(np.random.SeedSequence(1003))
    for a, b in zip(first, again):
        assert np.array_equal(a, b)
    for a, b in zip(first, other):  # default_rng(SeedSequence(k)) draws what default_rng(k) draws
        assert np.array_equal(a, b)
    # the same noise on a new problem (new observations, analysed afresh)
    rng = np.random.default_rng(1003)
    fresh = [renoised(o, None, study.sigma) for o in study.observations]
    for o, q0 in zip(fresh, study.clean):
        o.q[...] = q0 + rng.normal(0.0, study.sigma, size=q0.shape)
    prob = Problem(fresh, study.problem.priors, fixed=study.problem.fixed, equal=study.problem.equal)
    sol = prob.analyze().solve(study.initial, study.solver)
    e, p = study.estimates(sol)
    assert np.array_equal(e, first[0]) and np.array_equal(p, first[1]) and sol.sigma0 == first[2]


def test_the_scene_sigma_is_read_without_simulating():
    from lp.scene import load_scene
    from lp.sim.montecarlo import scene_sigma_px

    for name in ("default.toml", "table11.toml"):
        assert scene_sigma_px(ROOT / "fixtures" / name) == load_scene(ROOT / "fixtures" / name).simulate.sigma_px


def test_set_pixels_rejects_another_shape():
    from lp.sim.montecarlo import MonteCarloStudy

    study = MonteCarloStudy(ROOT / "fixtures" / "default.toml")
    study.trial(1000)
    obs = study.observations[0]
    with pytest.raises(ValueError, match="shape"):
        study.analyzed.set_pixels(obs, obs.q[:-1])
    with pytest.raises(ValueError, match="finite"):
        study.analyzed.set_pixels(obs, np.full_like(obs.q, np.nan))


def test_the_same_study_in_process_and_on_two_workers(tmp_path):
    """Trial k draws from SeedSequence(seed) child k (lp.jobs.job_rng), whoever runs it: the estimates are
    bit-identical in this process, on a local cluster of 2 workers, and in batches of 2 trials."""
    pytest.importorskip("distributed")
    from lp.jobs import job_rng

    one = run_montecarlo(ROOT / "fixtures" / "default.toml", trials=6, seed=31, progress=False, workers=1)
    two = run_montecarlo(ROOT / "fixtures" / "default.toml", trials=6, seed=31, progress=False, workers=2,
                         batch_size=2)
    assert one.estimates.tobytes() == two.estimates.tobytes() and list(one.sigma0) == list(two.sigma0)
    assert two.workers == 2 and two.timing()["workers"] == 2
    # trial 4's noise is job_rng(31, 4)'s: a study of one trial seeded so gives the same estimate
    from lp.sim.montecarlo import MonteCarloStudy

    study = MonteCarloStudy(ROOT / "fixtures" / "default.toml")
    e, _, s0 = study.trial(job_rng(31, 4).bit_generator.seed_seq)
    assert e.tobytes() == one.estimates[4].tobytes() and s0 == one.sigma0[4]
