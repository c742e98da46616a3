"""Every scene file in fixtures/ runs through `lp adjust` (lp.cli.main) and recovers its truth.

For each fixtures/*.toml (not fixtures/calibration/, not Breuers scenes): exit code 0, no traceback
and no warning, the adjustment converged with σ0 near 1, and every free parameter that has a truth
lies within 4σ of its estimate. The fixtures are simulated (seed-deterministic), so this is a fixed
check, not a flaky one. See fixtures/README.md for what each scene is and what it holds fixed.

The seed-002 fixtures' cameras are the paper's (200 × 200 px, f = 16 mm / 50 µm = 320 px): for Tables
4-11 exactly the stereo pair of `lp reproduce zhou` (lp.experiments.zhou's scene builders), for Table 12
the same construction (zhou.stereo_pair at zhou.framing_distance).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lp import cli
from lp.camera import Intrinsics
from lp.scene import load_scene
from lp.variables import PoseVar

from stats import assert_sigma0, assert_z_within

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = sorted(p for p in (ROOT / "fixtures").glob("*.toml") if "breuers" not in p.name)
# the seed-002 parts (issue 4 §2) and the two older scenes
EXPECTED = {"default", "cube", "sphere", "cylinder", "spheroid", "plane_cylinder", "sphere_sphere",
            "cylinder_cylinder", "table11", "table12"}
#: fixtures whose `lp adjust` run is the session's (tests/conftest.py's ``adjusted``), shared with other files
SHARED_RUNS = {"table11"}


def test_every_seed002_fixture_exists():
    assert EXPECTED <= {p.stem for p in FIXTURES}


@pytest.mark.parametrize("scene", FIXTURES, ids=lambda p: p.stem)
def test_fixture_adjusts_to_its_truth(scene, tmp_path, capsys, adjusted):
    if scene.stem in SHARED_RUNS:  # the session's subprocess run (tests/conftest.py), also tests/test_parts.py's
        proc, paths = adjusted(scene.stem)
        code, err, out = proc.returncode, proc.stderr, paths["json"]
    else:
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
    assert_sigma0(doc["sigma0"], doc["dof"], 4e-6, context=scene.name)  # false-failure probability 4e-6 (χ²)
    z = {}
    for p in doc["parameters"]:
        if p.get("true_value") is None or not p.get("sigma"):
            continue  # fixed, or no truth
        z[(p["group"], p["name"])] = (p["value"] - p["true_value"]) / p["sigma"]
    assert len(z) > 0
    assert_z_within(z, 4e-6, scene.name)  # false-failure probability 4e-6 (Šidák over the parameters)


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


# ---------------------------------------------------------------------------------------------
# the cameras: the paper's 200 × 200 px, 50 µm pixels, f = 16 mm, as a stereo pair (issue 4 §2)
# ---------------------------------------------------------------------------------------------

#: fixture -> the Zhou table whose stereo pair `lp reproduce zhou` uses (docs/experiments-zhou.md)
ZHOU_TABLE = {"cube": 4, "sphere": 5, "cylinder": 6, "spheroid": 7, "plane_cylinder": 8, "sphere_sphere": 9,
              "cylinder_cylinder": 10, "table11": 11}
#: Table 12 is not in the reproduction: its pair is stereo_pair(block centre, 3280 mm, azimuth 65°,
#: elevation 40°), the distance that framing_distance gives (fixtures/table12.toml)
TABLE12_PAIR = dict(target=(455.0, 772.5, 190.0), distance=3280.0, azimuth_deg=65.0, elevation_deg=40.0)


def _fixture_cameras(stem):
    """name -> (Intrinsics, R_cam_world, C_world) of a fixture's cameras, as the scene file states them."""
    scene = load_scene(ROOT / "fixtures" / f"{stem}.toml", simulate_overrides={"sigma_px": 0})
    true = scene.truth()
    out = {}
    for name, cam in scene.cameras.items():
        intr = Intrinsics.from_vector(true[cam.view.intrinsics], width=cam.view.width, height=cam.view.height)
        R, C = PoseVar.split(true[cam.view.pose])
        out[name] = (intr, R, C)
    return out


def _assert_same_cameras(stem, expected):
    """The fixture's cameras are the ``expected`` lp.camera.Camera pair and the paper's 200 px cameras."""
    got = _fixture_cameras(stem)
    assert sorted(got) == ["left", "right"], stem
    for cam in expected:
        intr, R, C = got[cam.name]
        e = cam.intrinsics
        assert (intr.width, intr.height) == (200, 200), stem
        assert intr.fx == intr.fy == 320.0, stem  # 16 mm / 0.050 mm
        assert (intr.cx, intr.cy) == (99.5, 99.5), stem
        assert (e.width, e.height, e.fx, e.fy, e.cx, e.cy) == (200, 200, 320.0, 320.0, 99.5, 99.5)
        assert not np.any(intr.vector()[5:]), stem  # no distortion
        np.testing.assert_allclose(C, cam.pose.C_world, atol=1e-6, rtol=0, err_msg=f"{stem} {cam.name}")
        np.testing.assert_allclose(R, cam.pose.R_cam_world, atol=1e-6, rtol=0, err_msg=f"{stem} {cam.name}")


@pytest.mark.parametrize("stem", sorted(ZHOU_TABLE))
def test_fixture_cameras_are_the_reproductions_stereo_pair(stem):
    """Tables 4-11: each fixture's two cameras are `lp reproduce zhou`'s pair for its table (the same
    centres and orientations to 1e-6 mm / 1e-6 rad), 200 × 200 px with f = 320 px."""
    from lp.experiments import zhou

    _assert_same_cameras(stem, zhou.SCENES[ZHOU_TABLE[stem]]().cameras)


def test_table12_cameras_are_a_framed_stereo_pair():
    """Table 12: the reproduction's kind of pair (±20° about azimuth 65°, 40° up, rolled 15°), at the
    distance at which the part fills 90 % of the half-image in the fuller view."""
    from lp.experiments import zhou
    from lp.primitives import cad

    _assert_same_cameras("table12", zhou.stereo_pair(**TABLE12_PAIR))
    shape = cad.build_solid(load_scene(ROOT / "fixtures" / "table12.toml").parts["table12"].node)
    bb = shape.BoundingBox()
    np.testing.assert_allclose([bb.center.x, bb.center.y, bb.center.z], TABLE12_PAIR["target"], atol=1e-6)
    points = zhou.shape_points(shape)
    t = TABLE12_PAIR
    assert zhou.framing_distance(points, np.array(t["target"]), t["azimuth_deg"], t["elevation_deg"]) == t["distance"]
