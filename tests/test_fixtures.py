"""Every scene file in fixtures/ runs through `lp adjust` (lp.cli.main) and recovers its truth.

For each fixtures/*.toml (not fixtures/calibration/, not Breuers scenes): exit code 0, no traceback
and no warning, the adjustment converged with σ0 near 1, and every free parameter that has a truth
lies within 4σ of its estimate. The fixtures are simulated (seed-deterministic), so this is a fixed
check, not a flaky one. See fixtures/README.md for what each scene is and what it holds fixed.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from lp import cli

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = sorted(p for p in (ROOT / "fixtures").glob("*.toml") if "breuers" not in p.name)
# the seed-002 parts (issue 4 §2) and the two older scenes
EXPECTED = {"default", "cube", "sphere", "cylinder", "spheroid", "plane_cylinder", "sphere_sphere",
            "cylinder_cylinder", "table11", "table12"}


def test_every_seed002_fixture_exists():
    assert EXPECTED <= {p.stem for p in FIXTURES}


@pytest.mark.parametrize("scene", FIXTURES, ids=lambda p: p.stem)
def test_fixture_adjusts_to_its_truth(scene, tmp_path, capsys):
    out = tmp_path / f"{scene.stem}.json"
    try:
        code = cli.main(["adjust", str(scene), "--json", str(out), "--quiet"])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code in (0, None), err
    assert "Traceback" not in err and "warning" not in err, err
    doc = json.loads(out.read_text(encoding="utf-8"))
    assert doc["converged"] is True, doc["message"]
    assert 0.8 < doc["sigma0"] < 1.2, doc["sigma0"]
    checked = 0
    for p in doc["parameters"]:
        if p.get("true_value") is None or not p.get("sigma"):
            continue  # fixed, or no truth
        checked += 1
        assert abs(p["value"] - p["true_value"]) <= 4 * p["sigma"], (scene.name, p)
    assert checked > 0


def test_a_parameter_that_loses_its_observations_is_named_not_nan(tmp_path, capsys):
    """Freeing the height of table12's slot (its top face is in the air) must give a clean
    'not determined' error naming it, never a NaN from the normal matrix (regression)."""
    from lp.cli import main

    text = (ROOT / "fixtures" / "table12.toml").read_text()
    assert 'fixed = ["Z0", "height", "width"]' in text
    bad = tmp_path / "t12.toml"
    bad.write_text(text.replace('fixed = ["Z0", "height", "width"]', 'fixed = ["Z0", "width"]', 1))
    code = main(["adjust", str(bad), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert "the height of box 'slot' is not determined" in err and "Traceback" not in err
