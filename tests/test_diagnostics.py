"""Warnings of lp.diagnostics (issue 16, items 2 and 3): a false minimum and a weakly determined
parameter are named in the report, the JSON and on stderr, and `lp adjust` exits with 3; no warning on
any fixture.

- false minimum: lp.sim.cases.SKEW_CYLINDERS_SCENE (the skew cylinders of tests/test_reassociation.py) solved with t refined only locally
  (max_reassociations = 0): points on the wrong half of an intersection loop; and a prior that
  contradicts the data (vᵀPv far above χ²);
- weak parameter: fixtures/table11.toml with the bore's two tilts freed (a 100-trial Monte Carlo gives
  std/σ 1.49 for the bore's X0 and ax): the warning names the bore's parameters;
- every fixture as it is: no warning, every linearity ratio well inside the band.
"""
from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from lp import cli
from lp.diagnostics import (
    CHI2_HIGH, LINEARITY_BAND, POINTS_OFF_CURVE, WEAK_PARAMETER, diagnose, linearity_ratios,
)
from lp.errors import EXIT_NOT_TRUSTWORTHY
from lp.problem import SolveOptions
from lp.scene.sections import load_scene, scene_from_dict

from lp.sim.cases import SKEW_CYLINDERS_SCENE as SKEW_SCENE

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = sorted(p for p in (ROOT / "fixtures").glob("*.toml") if "breuers" not in p.name)
TABLE11 = ROOT / "fixtures" / "table11.toml"
CYLINDER = ROOT / "fixtures" / "cylinder.toml"

#: the cylinder fixture with a prior 5 mm (500 of its σ) off the radius the images give
CONTRADICTING_PRIOR = """
[[priors]]
type = "value"
variable = "c"
name = "radius"
value = 605.0
sigma = 0.01
"""


@pytest.fixture(scope="module")
def skew_false_minimum(tmp_path_factory):
    path = tmp_path_factory.mktemp("skew_diag") / "skew.toml"
    path.write_text(SKEW_SCENE)
    sc = load_scene(path)
    sol = sc.problem().analyze().solve(sc.initial_values(), SolveOptions(max_reassociations=0))
    return sc, sol


@pytest.fixture(scope="module")
def bore_tilts():
    data = tomllib.loads(TABLE11.read_text(encoding="utf-8"))
    data["parts"]["table11"]["primitives"]["hole"]["fixed"] = ["Z0", "height"]
    sc = scene_from_dict(data, TABLE11)
    return sc, sc.solve()


def run_main(argv, capsys):
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def test_points_on_the_wrong_part_of_their_curve_are_a_false_minimum(skew_false_minimum):
    """The solve says converged; the diagnosis finds the points a re-association would move (the
    curve passes within 1 px of them elsewhere) and says so first in the text, HTML and JSON."""
    sc, sol = skew_false_minimum
    assert sol.converged
    warnings = diagnose(sol)
    codes = [w.code for w in warnings]
    assert POINTS_OFF_CURVE in codes, warnings
    assert WEAK_PARAMETER not in codes, warnings
    w = warnings[codes.index(POINTS_OFF_CURVE)]
    assert w.parameter is None and "curve points sit far off their curve" in w.message
    rep = sc.report(sol)
    assert [x.code for x in rep.warnings] == codes
    text = rep.to_text()
    assert text.startswith("WARNING: ") and text.index("curve points sit far off") < text.index("[[Adjustment]]")
    html = rep.to_html()
    assert html.index('<div class="warnings">') < html.index("<h2>Summary</h2>")
    doc = rep.to_dict()
    assert [d["code"] for d in doc["warnings"]] == codes
    assert set(doc["warnings"][0]) == {"code", "message", "parameter"}


def test_with_reassociation_the_same_scene_has_no_warning(tmp_path):
    """The default solve (re-association) of the same scene reaches the truth: no warning. Noise-free,
    vᵀPv is far *below* its χ² distribution, which is no false minimum either."""
    path = tmp_path / "skew.toml"
    path.write_text(SKEW_SCENE)
    for overrides in ({}, {"sigma_px": 0.0}):
        sc = load_scene(path, overrides)
        sol = sc.solve()
        assert sol.converged, sol.message
        assert diagnose(sol) == [], overrides
    assert sol.chi2_p_value() == 1.0  # the noise-free run: the χ² test fails low, no warning


def test_a_cost_far_above_chi2_is_named_on_stderr_with_exit_code_3(tmp_path, capsys):
    """A prior 500 σ off the data: vᵀPv far above χ²(dof). `lp adjust` prints the report with the
    warning first, writes one line 'lp: warning: ...' per warning to stderr, puts it in the JSON and
    exits with EXIT_NOT_TRUSTWORTHY (3)."""
    scene = tmp_path / "cylinder_prior.toml"
    scene.write_text(CYLINDER.read_text(encoding="utf-8") + CONTRADICTING_PRIOR, encoding="utf-8")
    out_json = tmp_path / "r.json"
    code, out, err = run_main(["adjust", scene, "--json", out_json], capsys)
    assert code == EXIT_NOT_TRUSTWORTHY == 3, err
    lines = [x for x in err.splitlines() if x.startswith("lp: warning: ")]
    assert len(lines) == 1 and "is far above its χ² distribution" in lines[0], err
    assert out.startswith("WARNING: vᵀPv")
    doc = json.loads(out_json.read_text(encoding="utf-8"))
    assert doc["converged"] is True
    assert [w["code"] for w in doc["warnings"]] == [CHI2_HIGH]
    assert doc["warnings"][0]["parameter"] is None


def test_exit_code_3_is_documented_in_the_help(capsys):
    code, out, _ = run_main(["adjust", "--help"], capsys)
    assert code == 0
    assert "  3  converged but not to be trusted" in out


def test_table11_with_the_bore_tilts_freed_names_the_bore(bore_tilts):
    """The rank check passes the freed tilts, the solve converges, and the linearity check names the
    bore's tilt and X0 (the parameters whose Monte-Carlo std/σ is 1.49) and no other primitive.
    Seed 11's ratios for ax are 1.27 / 1.33 against the band 0.8-1.25 (seeds 11-18 in docs/solver.md:
    every seed names the bore)."""
    sc, sol = bore_tilts
    assert sol.converged
    weak = [w for w in diagnose(sol) if w.code == WEAK_PARAMETER]
    named = {w.parameter for w in weak}
    assert named and all(p.startswith("cylinder 'hole' ") for p in named), named
    assert named & {"cylinder 'hole' ax", "cylinder 'hole' ay", "cylinder 'hole' X0"}, named
    for w in weak:
        assert f"the σ of {w.parameter} is not to be trusted" in w.message
        assert "hold it or add a view" in w.message
    doc = sc.report(sol).to_dict()
    assert {d["parameter"] for d in doc["warnings"] if d["code"] == WEAK_PARAMETER} == named


@pytest.mark.parametrize("scene", FIXTURES, ids=lambda p: p.stem)
def test_no_warning_on_any_fixture(scene):
    """No fixture as it is gives a warning, and every linearity ratio lies within 0.95-1.05 (measured:
    0.975-1.021), four times inside the band 0.8-1.25. The χ² part has false-failure probability 1e-6
    per fixture (CHI2_WARNING_ALPHA), the ratios' margin makes theirs negligible (docs/testing.md)."""
    sc = load_scene(scene)
    sol = sc.solve()
    assert diagnose(sol) == []
    rows = linearity_ratios(sol)
    assert len(rows) == sum(1 for p in sc.report(sol).parameters if not p.fixed)
    for r in rows:
        assert 0.95 < r.minus < 1.05 and 0.95 < r.plus < 1.05, r
    assert LINEARITY_BAND == (0.8, 1.25)
