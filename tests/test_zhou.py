"""Seed 002 §4.2 C (Zhou): `lp reproduce zhou`, Tables 4-11 (docs/experiments-zhou.md).

One run of the whole experiment (every table, noise-free, pixel-quantised and 0.3 px noise) is
shared by the tests (about 10 s).
"""
import json

import numpy as np
import pytest

from lp.experiments import zhou as Z

from stats import assert_sigma0, assert_z_within

#: paper values per table (Table 11: 17 of its numbers survive the OCR; Table 9 is reconstructed)
PAPER_COUNTS = {4: 3, 5: 1, 6: 2, 7: 3, 8: 4, 9: 2, 10: 3, 11: 17}


@pytest.fixture(scope="module")
def results():
    return Z.run_experiment(Z.TABLES, seed=2024, progress=False)


@pytest.fixture(scope="module")
def rows(results):
    return Z.all_rows(results)


def test_every_table_with_the_papers_values(results, rows):
    assert [tr.table for tr in results] == list(Z.TABLES)
    for t, n in PAPER_COUNTS.items():
        assert sum(r.paper is not None for r in rows if r.table == t) == n, t
    t4 = {r.parameter: r for r in rows if r.table == 4}
    assert t4["length"].paper == 999.983 and t4["height"].design == 1000.0
    t11 = {(r.object, r.parameter): r for r in rows if r.table == 11}
    assert t11[("first cylinder", "height")].paper == 199.896
    assert t11[("second cylinder", "Z0")].design == -200.0 and t11[("second cylinder", "Z0")].paper == -200.307
    for tr in results:
        assert all(run.converged for run in tr.runs.values()), tr.table


def test_noise_free_meets_the_target(rows):
    """|ours − design| ≤ |paper − design| for every row with a paper value, and every estimated
    parameter recovered to round-off."""
    for r in rows:
        if r.paper is not None:
            assert r.meets_target(), (r.table, r.object, r.parameter, r.ours, r.paper)
        if not r.fixed:
            assert abs(r.ours - r.design) <= 1e-9 * max(abs(r.design), 1.0), (r.table, r.parameter)
    # only the hole's height (Table 11) of the paper's values is held
    held = [(r.table, r.object, r.parameter) for r in rows if r.paper is not None and r.fixed]
    assert held == [(11, "hole cylinder", "height")]


@pytest.mark.parametrize("run", ["quantised", "noisy"])
def test_noisy_runs_within_four_sigma(results, rows, run):
    """Pixel-quantised (σ = 1/√12 px) and 0.3 px Gaussian data: every estimated parameter within the
    Šidák threshold over all tables' rows (in the adjustment's a priori σ; 5.3-5.6 for 30-200 rows)
    of the design, and σ0 in its χ² band."""
    z = {}
    for r in rows:
        if r.fixed:
            assert r.sigma_quantised is None and r.sigma_noisy is None
            continue
        z[(r.table, r.object, r.parameter)] = r.z(run)
        assert z[(r.table, r.object, r.parameter)] is not None, (r.table, r.object, r.parameter)
    # false-failure probability 4e-6 for an honest estimator (Šidák over every table's free rows;
    # quantisation noise is not Gaussian, but its errors, sums of many, are)
    assert_z_within(z, 4e-6, run)
    for tr in results:
        # false-failure probability 4e-6 per table: χ²(dof) band, dof = points − free parameters (one
        # latent t per 2-d point); for quantisation (uniform, kurtosis 1.8 < 3) the band is conservative
        r = tr.runs[run]
        dof = r.n_points - sum(s is not None for s in r.sigmas.values())
        assert_sigma0(r.sigma0, dof, 4e-6, context=(tr.table, run))


def test_fixed_parameters_are_exactly_what_two_views_cannot_determine(results):
    """With the scene's fixed list the rank check passes; dropping any one item of it fails it."""
    for tr in results:
        sc = tr.scene
        assert Z.undetermined(sc) == [], tr.table
        for k, (var, comps) in enumerate(sc.fixed):
            for c in comps:
                rest = [(v, tuple(x for x in cs if not (v is var and x == c))) for v, cs in sc.fixed]
                saved, sc.fixed = sc.fixed, [(v, cs) for v, cs in rest if cs]
                try:
                    assert Z.undetermined(sc), (tr.table, var.name, c)
                finally:
                    sc.fixed = saved
    fixed = {tr.table: [(v.name, cs) for v, cs in tr.scene.fixed] for tr in results}
    assert fixed[7] == [("spheroid", ("Y0",))]
    assert fixed[11] == [("frustum", ("Z0",)), ("hole", ("Z0", "height", "tilt_x", "tilt_y"))]
    assert all(not fixed[t] for t in (4, 5, 6, 8, 9, 10))


def test_cameras_and_images(results):
    """200 × 200 px, 50 µm pixels, f = 16 mm = 320 px; the object fills the images; hidden edges are
    not sampled (a convex cube shows at most 9 of its 12 edges)."""
    assert Z.F_PX == 320.0 and Z.WIDTH == Z.HEIGHT == 200
    for tr in results:
        sc = tr.scene
        assert len(sc.cameras) == 2
        for cam, per in zip(sc.cameras, sc.samples):
            assert cam.intrinsics.fx == 320.0 and cam.intrinsics.width == 200
            q = np.concatenate([q for _, _, q in per])
            assert np.all((q >= -0.5) & (q <= 199.5))
            span = np.ptp(q, axis=0).max()
            assert span > 100, (tr.table, cam.name, span)
    cube = results[0].scene
    assert all(len(per) <= 9 for per in cube.samples)


def test_json_rows(results, tmp_path):
    path = tmp_path / "rows.json"
    Z.write_json(results, path, seed=2024)
    doc = json.loads(path.read_text())
    assert doc["experiment"] == "zhou" and doc["seed"] == 2024 and "numpy" in doc["environment"]["packages"]
    data = doc["rows"]
    assert len(data) == len(Z.all_rows(results))
    for d in data:
        assert {"table", "object", "parameter", "design", "paper", "ours"} <= set(d)
        assert isinstance(d["table"], int) and isinstance(d["design"], float) and isinstance(d["ours"], float)
    assert any(d["paper"] is None for d in data) and any(d["fixed"] for d in data)


def test_markdown_page(results):
    page = Z.markdown_page(results, 2024)
    for t in Z.TABLES:
        assert f"### Table {t} " in page
    assert "999.9830" in page and "**35 of 35**" in page and "What could not be reproduced" in page


def test_cli_reproduce_one_table(tmp_path):
    from lp.cli import main

    js, md = tmp_path / "rows.json", tmp_path / "page.md"
    assert main(["reproduce", "zhou", "--tables", "5", "--json", str(js), "--markdown", str(md), "--quiet"]) == 0
    data = json.loads(js.read_text())["rows"]
    assert {d["table"] for d in data} == {5} and data[0]["parameter"] == "radius" and data[0]["paper"] == 799.9906
    assert "Table 5" in md.read_text()
    assert main(["reproduce", "zhou", "--tables", "12", "--quiet", "--markdown", "-"]) != 0
