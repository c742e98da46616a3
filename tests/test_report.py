"""Tests of lp.report: statistics, text, JSON and HTML renderers on a synthetic adjustment."""
from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from scipy import stats

from lp.report import ImageRow, IterationRow, ParameterRow, Report

SIGMA_PX = 0.5
PLANTED = ("circle 'rim' radius", "camera 'left' Z0", -0.95)


def make_report(sigma0_scaled=True, dof_override=None, nan_sigma=False, seed=20240601):
    """A report as a solver would build it: residuals ~ N(0, σ²) with a fixed seed, two outliers."""
    rng = np.random.default_rng(seed)
    images = [ImageRow("left", 0, 0.0, width=1280, height=960), ImageRow("right", 0, 0.0)]
    m = 120
    obs_image = np.array([0] * 70 + [1] * 50)
    kinds = np.array(["curve point"] * 60 + ["control point"] * 10 + ["curve point"] * 40
                     + ["tie point"] * 10)
    labels = np.array([f"line 'edge1' #{i}" for i in range(m)])
    q = np.column_stack([rng.uniform(0, 1279, m), rng.uniform(0, 959, m)])
    sigma = np.full(m, SIGMA_PX)
    res = rng.normal(0.0, SIGMA_PX, size=(m, 2))
    res[17] = [4.0, -1.0]       # largest outlier (|w| ≈ 8/sqrt(r))
    res[42] = [0.3, -3.0]       # second
    red = rng.uniform(0.6, 0.95, size=(m, 2))
    red[17] = [0.8, 0.8]
    red[42] = [0.8, 0.8]
    whitened = res / sigma[:, None]
    w = whitened / np.sqrt(red)
    w[99, 1] = np.nan           # a component with zero redundancy: not testable
    cost = float(np.sum(whitened ** 2))

    for i, im in enumerate(images):
        sel = obs_image == i
        im.n = int(sel.sum())
        im.rms_px = float(np.sqrt(np.mean(np.sum(res[sel] ** 2, axis=1))))

    params = [
        ParameterRow("cx", "circle 'rim'", 10.00012, 0.0021, "mm", true_value=10.0),
        ParameterRow("cy", "circle 'rim'", -4.9987, 0.0019, "mm", true_value=-5.0),
        ParameterRow("radius", "circle 'rim'", 25.00031, 0.0011, "mm", true_value=25.0),
        ParameterRow("f", "camera 'left'", 1400.0, None, "px", fixed=True),
        ParameterRow("X0", "camera 'left'", 103.2, 0.35, "mm"),
        ParameterRow("Y0", "camera 'left'", -51.7, float("nan") if nan_sigma else 0.41, "mm"),
        ParameterRow("Z0", "camera 'left'", 812.004, 0.62, "mm"),
        ParameterRow("rot_x", "camera 'left'", 0.5123, 0.0042, "deg"),
    ]
    n_free = sum(not p.fixed for p in params)
    dof = 2 * m - n_free if dof_override is None else dof_override
    corr = np.eye(n_free)
    # free order: cx, cy, radius, X0, Y0, Z0, rot_x -> radius = 2, Z0 = 5
    corr[2, 5] = corr[5, 2] = PLANTED[2]
    corr[0, 1] = corr[1, 0] = 0.3
    corr[3, 6] = corr[6, 3] = 0.85      # strong-ish but below 0.9: must not be flagged
    corr[1, 4] = corr[4, 1] = -0.2
    assert np.all(np.linalg.eigvalsh(corr) > 0)

    return Report(
        converged=True,
        iterations=6,
        message="relative cost change below 1e-10",
        sigma0=math.sqrt(cost / dof) if dof > 0 else float("nan"),
        dof=dof,
        cost=cost,
        sigma0_scaled=sigma0_scaled,
        parameters=params,
        correlation=corr,
        images=images,
        iteration_log=[IterationRow(i, 1000.0 / (i + 1) ** 2, 1.0 / (i + 1), 1e-3, i != 2)
                       for i in range(6)],
        obs_image=obs_image,
        obs_kind=kinds,
        obs_label=labels,
        q_obs=q,
        residual_px=res,
        redundancy=red,
        w_test=w,
        sigma_px=sigma,
        prior_rows=[{"label": "distance A-B", "residual": 0.012, "sigma": 0.01, "w_test": 1.3}],
        undetermined=[],
    )


def test_chi2_matches_scipy():
    r = make_report()
    t = r.chi2_test()
    assert t["statistic"] == r.cost and t["dof"] == r.dof
    assert t["p_value"] == pytest.approx(stats.chi2.sf(r.cost, r.dof), rel=1e-12)
    assert t["lower"] == pytest.approx(stats.chi2.ppf(0.025, r.dof), rel=1e-12)
    assert t["upper"] == pytest.approx(stats.chi2.ppf(0.975, r.dof), rel=1e-12)
    assert t["passed"] == (t["lower"] <= r.cost <= t["upper"])
    # a cost far above the upper critical value fails
    r.cost = 10.0 * r.dof
    assert r.chi2_test()["passed"] is False
    assert r.chi2_test()["p_value"] < 1e-12


def test_chi2_without_redundancy_is_not_passed():
    r = make_report(dof_override=0)
    t = r.chi2_test()
    assert t["passed"] is False and math.isnan(t["p_value"])


def test_interval_student_t_when_scaled_normal_otherwise():
    r = make_report(sigma0_scaled=True, dof_override=5)
    lo, hi = r.interval95("circle 'rim' radius")
    k = stats.t.ppf(0.975, 5)
    assert k > 2.5  # clearly different from 1.96
    assert lo == pytest.approx(25.00031 - k * 0.0011, abs=1e-12)
    assert hi == pytest.approx(25.00031 + k * 0.0011, abs=1e-12)

    u = make_report(sigma0_scaled=False, dof_override=5)
    lo, hi = u.interval95("circle 'rim' radius")
    assert hi - lo == pytest.approx(2 * 1.959964 * 0.0011, rel=1e-6)
    assert u.interval95("camera 'left' f") is None  # fixed
    assert len(u.intervals95()) == len(u.parameters)


def test_error_over_sigma():
    r = make_report()
    eos = r.error_over_sigma()
    assert eos[0] == pytest.approx((10.00012 - 10.0) / 0.0021)
    assert eos[3] is None and eos[4] is None  # fixed; no truth


def test_strong_correlations_flags_exactly_the_planted_pair():
    r = make_report()
    strong = r.strong_correlations()
    assert strong == [PLANTED]
    # lower threshold also picks up the 0.85 pair, sorted by |r|
    two = r.strong_correlations(0.8)
    assert [abs(t[2]) for t in two] == [0.95, 0.85]
    assert two[1][:2] == ("camera 'left' X0", "camera 'left' rot_x")


def test_largest_residuals_order():
    r = make_report()
    top = r.largest_residuals(10)
    assert len(top) == 10
    assert [t["index"] for t in top[:2]] == [17, 42]
    wmax = [t["w_max"] for t in top]
    assert wmax == sorted(wmax, reverse=True)
    # agrees with a brute-force ranking over all observations
    brute = np.nanmax(np.abs(r.w_test), axis=1)
    assert wmax[0] == pytest.approx(brute.max())
    assert top[2]["w_max"] == pytest.approx(np.sort(brute)[-3])
    assert top[0]["image"] == "left" and top[0]["kind"] == "curve point"
    assert top[0]["label"] == "line 'edge1' #17"
    assert top[0]["w_test"][0] == pytest.approx(4.0 / SIGMA_PX / math.sqrt(0.8))


def _no_nan_loads(text):
    def bad(c):
        raise ValueError(f"non-standard JSON constant {c}")
    return json.loads(text, parse_constant=bad)


def test_json_round_trip_required_keys_and_no_nan(tmp_path):
    r = make_report(nan_sigma=True)
    path = tmp_path / "report.json"
    text = r.to_json(path)
    d = _no_nan_loads(path.read_text(encoding="utf-8"))
    assert d == _no_nan_loads(text)
    for key in ["converged", "iterations", "message", "sigma0", "sigma0_scaled", "dof", "cost",
                "chi2_test", "parameters", "correlation", "strong_correlations", "images",
                "iteration_log", "largest_residuals", "priors", "undetermined", "schema_version"]:
        assert key in d, key
    assert d["schema_version"] == 2
    assert "NaN" not in text and "Infinity" not in text
    p = {q["group"] + " " + q["name"]: q for q in d["parameters"]}
    assert p["camera 'left' Y0"]["sigma"] is None      # NaN sigma -> null
    assert p["camera 'left' Y0"]["ci95"] is None       # its interval too
    assert p["camera 'left' f"]["fixed"] is True and p["camera 'left' f"]["ci95"] is None
    for k in ["name", "group", "value", "sigma", "unit", "fixed", "ci95", "true_value",
              "error_over_sigma"]:
        assert k in p["circle 'rim' radius"]
    assert p["circle 'rim' radius"]["ci95"][0] < 25.00031 < p["circle 'rim' radius"]["ci95"][1]
    assert d["correlation"]["names"] == r.free_labels
    assert np.allclose(d["correlation"]["matrix"], r.correlation)
    assert d["strong_correlations"] == [{"a": PLANTED[0], "b": PLANTED[1], "r": PLANTED[2]}]
    assert d["chi2_test"]["p_value"] == pytest.approx(stats.chi2.sf(r.cost, r.dof))
    assert [im["name"] for im in d["images"]] == ["left", "right"]
    assert set(d["images"][0]) >= {"name", "n", "rms_px"}
    assert d["largest_residuals"][0]["index"] == 17
    assert set(d["largest_residuals"][0]) >= {"label", "image", "kind", "q_obs", "residual_px",
                                              "redundancy", "w_test"}
    assert d["priors"][0]["label"] == "distance A-B"
    full = _no_nan_loads(r.to_json(include_observations=True))
    assert len(full["observations"]["q_obs"]) == r.n_observations
    assert full["observations"]["w_test"][99][1] is None


def test_html_self_contained(tmp_path):
    r = make_report()
    path = tmp_path / "report.html"
    r.to_html(path)
    doc = path.read_text(encoding="utf-8")
    assert doc.startswith("<!DOCTYPE html>")
    pngs = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', doc)
    assert len(pngs) >= 3   # 2 images + histogram + heat map + convergence
    assert len(pngs) == 5
    import base64
    assert all(base64.b64decode(p)[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)
    for p in r.parameters:
        assert p.name in doc
    assert "circle &#x27;rim&#x27;" in doc
    assert "×" in doc  # magnification stated
    assert "<link" not in doc and "<script" not in doc and "http" not in doc


def test_residual_scale_targets_two_percent_of_diagonal():
    r = make_report()
    s = r.residual_scale(0)
    res = r.residual_px[r.obs_image == 0]
    med = np.median(np.hypot(res[:, 0], res[:, 1]))
    diag = math.hypot(1280, 960)
    assert s * med / diag == pytest.approx(0.02, rel=0.05)
    # unknown size: the data extent is used
    u0, u1, v0, v1 = r.image_extent(1)
    q = r.q_obs[r.obs_image == 1]
    assert u0 < q[:, 0].min() and u1 > q[:, 0].max() and v0 < q[:, 1].min() and v1 > q[:, 1].max()
    assert r.image_extent(0) == (-0.5, 1279.5, -0.5, 959.5)


def test_text_report():
    r = make_report(nan_sigma=True)
    text = r.to_text()
    assert str(r) == text
    for g in r.groups:
        assert g in text
    assert re.search(r"σ0 \(a posteriori\)\s+= \d", text)
    assert "σ's are scaled by σ0" in text
    assert "(fixed)" in text
    assert "Strongly correlated (|r|>0.9)" in text
    assert f"C({PLANTED[0]}, {PLANTED[1]}) = -0.9500" in text
    assert "C(camera 'left' X0" not in text
    assert "line 'edge1' #17" in text
    assert "truth" in text and "err/σ" in text
    assert max(len(line) for line in text.splitlines()) <= 100
    u = make_report(sigma0_scaled=False)
    assert "NOT scaled by σ0" in u.to_text()


def test_undetermined_and_no_truth():
    r = make_report()
    for p in r.parameters:
        p.true_value = None
    r.undetermined = ["the X0 of camera 'left' is not determined by these observations"]
    text = r.to_text()
    assert "[[Undetermined]]" in text and "X0 of camera 'left'" in text
    assert "truth" not in text
    assert r.to_dict()["undetermined"] == r.undetermined


def test_shape_validation():
    with pytest.raises(ValueError, match="correlation"):
        kw = make_report().__dict__.copy()
        kw["correlation"] = np.eye(3)
        Report(**kw)
