"""A presented quantity that depends on a fixed tangent component is never reported as free with an
err/σ (issue 16 (5)): a box's κ when its rot_z is fixed (../shared/repro/fuzz/
report_kappa_err_over_sigma_-442.toml, where κ had σ 1e-5 and err/σ −442)."""
import json
from pathlib import Path

import numpy as np
import pytest

from lp.kernels import present_function
from lp.scene.sections import load_scene
from lp.solution import held_components

ROOT = Path(__file__).resolve().parents[1]

#: the fuzz case: the cut box's rot_z fixed, its start 1° off in φ and 0.5° in ω, so κ ends
#: −0.0047° off (a spin about z cannot be undone with rot_z held) with a σ of 1e-5°
SCENE = """
title = "cylinder cut by a tilted plane"
fixed = [FIXED]
[cameras.left]
f = 1400.0
width = 1024
height = 768
center = [350.0, -250.0, 300.0]
look_at = [0.0, 0.0, 50.0]
[cameras.right]
f = 1400.0
width = 1024
height = 768
center = [250.0, 350.0, 300.0]
look_at = [0.0, 0.0, 50.0]
[parts.post]
csg = "c - cut"
[parts.post.primitives.c]
type = "cylinder"
radius = 40.0
height = 120.0
initial = { radius = 41.0, translate = [1.0, -1.0, 0.5] }
[parts.post.primitives.cut]
type = "box"
length = 300.0
width = 300.0
height = 200.0
translate = [0.0, 0.0, 80.0]
rotate_deg = [20.0, 0.0, 0.0]
initial = { translate = [0.0, 0.0, 81.0], rotate_deg = [19.0, 0.5, 0.0] }
[simulate]
seed = 5
"""

CUT_SHAPE = '"cut.length", "cut.width", "cut.height"'


def solved_report(tmp_path, fixed):
    path = tmp_path / "scene.toml"
    path.write_text(SCENE.replace("FIXED", fixed))
    scene = load_scene(path)
    sol = scene.solve()
    return scene, sol, scene.report(sol)


def rows_of(report, group):
    return {p.name: p for p in report.parameters if p.group == group}


def test_kappa_of_a_box_with_fixed_rot_z_is_held_not_free(tmp_path):
    scene, sol, rep = solved_report(tmp_path, f'"c.height", "cut.X0", "cut.Y0", "cut.rot_z", {CUT_SHAPE}')
    rows = rows_of(rep, "box 'cut'")
    kappa = rows["kappa"]
    assert kappa.held == ("rot_z",) and not kappa.fixed and kappa.error_over_sigma is None
    # its σ is the covariance's (of the free components), not made up
    var = next(v for v in sol.analyzed.vars if v.label == "box 'cut'")
    names, _, _, cov, _ = sol.presented(var, scale_by_sigma0=True)
    assert kappa.sigma == pytest.approx(np.sqrt(cov[names.index("kappa"), names.index("kappa")]), rel=1e-12)
    assert kappa.sigma < 1e-4 and abs(kappa.error) > 1e-3  # what made err/σ −442
    # φ and ω depend on rot_x and rot_y only: free, with their err/σ
    for name in ("phi", "omega", "Z0"):
        assert rows[name].held == () and not rows[name].fixed and abs(rows[name].error_over_sigma) < 5
    text = rep.to_text()
    assert "(held)" in text and "kappa depends on the fixed rot_z" in text and "-441" not in text
    doc = json.loads(rep.to_json())
    jk = next(p for p in doc["parameters"] if p["label"] == "box 'cut' kappa")
    assert jk["held"] == ["rot_z"] and jk["error_over_sigma"] is None and jk["fixed"] is False
    assert all(p["held"] == [] for p in doc["parameters"] if p["label"] != "box 'cut' kappa")
    assert "kappa depends on the fixed rot_z" in rep.to_html()


def test_a_free_pose_and_a_fixed_pose_are_reported_as_before(tmp_path):
    """fixtures/cube.toml (nothing of the box fixed): every presented quantity of the box is free with
    its err/σ = error / σ, as before the change; the cameras' fixed poses and a wholly fixed box stay
    fixed, without σ or err/σ."""
    scene = load_scene(ROOT / "fixtures" / "cube.toml")
    rep = scene.report(scene.solve())
    rows = rows_of(rep, "box 'cube'")
    assert len(rows) == 9
    for p in rows.values():
        assert p.held == () and not p.fixed and p.error_over_sigma == pytest.approx(p.error / p.sigma)
    for group in ("camera 'left'", "camera 'right'"):
        assert all(p.fixed and p.sigma is None and p.held == () for p in rows_of(rep, group).values())
    assert "(held)" not in rep.to_text()

    scene, sol, rep = solved_report(
        tmp_path, f'"c.height", "cut.X0", "cut.Y0", "cut.Z0", "cut.rot_x", "cut.rot_y", "cut.rot_z", {CUT_SHAPE}')
    assert all(p.fixed and p.sigma is None and p.held == () and p.error_over_sigma is None
               for p in rows_of(rep, "box 'cut'").values())
    assert "box 'cut' (fixed)" in rep.to_text()


def test_held_components_names_only_fixed_components_with_a_real_coupling():
    class V:
        tangent_names = ("a", "b", "c")

    free = np.array([True, True, False])
    assert held_components(V, np.array([1.0, 0.0, 57.3]), free) == ("c",)
    assert held_components(V, np.array([1.0, 0.0, 1e-7]), free) == ()  # below HELD_DEPENDENCE
    assert held_components(V, np.array([1.0, 2.0, 0.0]), free) == ()
