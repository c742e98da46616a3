"""Tests of the scene files (lp.scene.sections) and the command line (lp.cli).

The default fixture runs end to end in a subprocess (``python -m lp.cli``); the bad-input cases call
:func:`lp.cli.main` in-process and check the exit code and the one-line message on stderr.
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
import yaml

from lp import cli
from lp.camera import Camera, Intrinsics, Pose
from lp.errors import InputError
from lp.scene.opencv import write_camera_yaml
from lp.problem import Problem
from lp.scene import load_scene
from lp.variables import Values

from helpers import assert_one_line_error
from stats import assert_sigma0, assert_z_within

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "fixtures" / "default.toml"

CAMERA_LEFT = """
[cameras.left]
f = 1600.0
width = 1024
height = 1024
center = [-460.0, -240.0, 300.0]
look_at = [0.0, 0.0, 15.0]
"""

CAMERA_RIGHT = """
[cameras.right]
shared_intrinsics = "left"
center = [-240.0, -460.0, 300.0]
look_at = [0.0, 0.0, 15.0]
"""

RIM = """
[curves.rim]
type = "circle"
true = { center = [0.0, 0.0, 0.0], normal = [0.0, 0.0, 1.0], radius = 30.0 }
initial = { center = [1.0, -1.0, 1.0], normal = [0.02, 0.0, 1.0], radius = 31.0 }
"""

SIMULATE = """
[simulate]
seed = 5
sigma_px = 0.3
points_per_curve = 40
"""

GOOD = CAMERA_LEFT + CAMERA_RIGHT + RIM + SIMULATE


def run_main(argv, capsys):
    """(exit code, stdout, stderr) of lp.cli.main(argv)."""
    try:
        code = cli.main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def write(tmp_path, text, name="scene.toml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p




# ---------------------------------------------------------------------------------------------
# the default fixture, end to end
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("default")
    js, ht = out / "sub" / "d.json", out / "d.html"
    proc = subprocess.run([sys.executable, "-m", "lp.cli", "adjust", str(DEFAULT), "--json", str(js),
                           "--html", str(ht)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    return proc, js, ht


def test_default_fixture_runs(default_run):
    proc, js, ht = default_run
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert re.search(r"converged\s*=\s*True", proc.stdout)
    for name in ("edge_front", "edge_back", "edge_left", "edge_right", "bore", "boss"):
        assert f"'{name}'" in proc.stdout
    assert ht.is_file() and ht.read_text(encoding="utf-8").lstrip().lower().startswith("<!doctype html")
    doc = json.loads(js.read_text(encoding="utf-8"))
    for k in ("converged", "iterations", "sigma0", "dof", "parameters", "images"):
        assert k in doc
    assert doc["converged"] is True
    assert doc["sigma0_scaled"] is True
    assert_sigma0(doc["sigma0"], doc["dof"], 4e-6)  # false-failure probability 4e-6 (χ²(dof) band)
    for p in doc["parameters"]:
        assert {"name", "group", "value", "sigma"} <= set(p)
    assert [im["name"] for im in doc["images"]] == ["left", "right"]
    for im in doc["images"]:
        assert {"name", "n", "rms_px"} <= set(im)
        assert im["n"] > 0 and 0.1 < im["rms_px"] < 0.5


def test_default_fixture_truth_within_4_sigma(default_run):
    proc, js, _ = default_run
    doc = json.loads(js.read_text(encoding="utf-8"))
    curve_groups = {f"line '{n}'" for n in ("edge_front", "edge_back", "edge_left", "edge_right")}
    curve_groups |= {"circle 'bore'", "circle 'boss'"}
    seen, z = set(), {}
    for p in doc["parameters"]:
        if p["group"] in curve_groups:
            seen.add(p["group"])
            assert p["true_value"] is not None and p["sigma"] is not None, p
        if p["true_value"] is not None and p["sigma"]:
            z[(p["group"], p["name"])] = (p["value"] - p["true_value"]) / p["sigma"]
    assert seen == curve_groups
    assert_z_within(z, 4e-6)  # false-failure probability 4e-6 (Šidák over the parameters with a truth)


def test_apriori_and_quiet(tmp_path, capsys):
    scene = write(tmp_path, GOOD)
    js = tmp_path / "r.json"
    code, out, err = run_main(["adjust", str(scene), "--apriori", "--quiet", "--json", str(js)], capsys)
    assert code == 0, err
    assert out == ""
    doc = json.loads(js.read_text(encoding="utf-8"))
    assert doc["sigma0_scaled"] is False


def test_help(capsys):
    code, out, _ = run_main(["--help"], capsys)
    assert code == 0 and "adjust" in out and "exit codes" in out
    code, out, _ = run_main(["adjust", "--help"], capsys)
    assert code == 0
    for opt in ("--json", "--html", "--apriori", "--quiet", "SCENE"):
        assert opt in out


def test_no_command(capsys):
    code, _, err = run_main([], capsys)
    assert code == 2 and "adjust" in err


# ---------------------------------------------------------------------------------------------
# the Scene API
# ---------------------------------------------------------------------------------------------


def test_scene_api_and_determinism():
    s1, s2 = load_scene(DEFAULT), load_scene(DEFAULT)
    assert isinstance(s1.problem(), Problem)
    assert isinstance(s1.initial_values(), Values) and isinstance(s1.truth(), Values)
    assert list(s1.cameras) == ["left", "right"]
    assert s1.cameras["right"].intrinsics is s1.cameras["left"].intrinsics
    assert len(s1.observations) == 12  # 6 curves x 2 views
    for a, b in zip(s1.observations, s2.observations):
        np.testing.assert_array_equal(a.q, b.q)
    assert all(o.n == 100 for o in s1.observations)
    assert s1.report_options.scale_by_sigma0 is True
    assert s1.solver.method == "gn"


def test_yaml_scene_and_camera_file(tmp_path, capsys):
    intr = Intrinsics(1600.0, 1600.0, 511.5, 511.5, width=1024, height=1024)
    write_camera_yaml(tmp_path / "cam.yaml", Camera(intr, Pose.look_at([-460, -240, 300], [0, 0, 15]), "c"))
    data = tomllib.loads(GOOD)
    data["cameras"]["left"] = {"file": "cam.yaml"}  # intrinsics and pose from the OpenCV file
    p = tmp_path / "scene.yaml"
    p.write_text(yaml.safe_dump(data), encoding="utf-8")
    scene = load_scene(p)
    np.testing.assert_allclose(scene.initial[scene.cameras["left"].pose][9:], [-460, -240, 300], atol=1e-9)
    code, out, err = run_main(["adjust", str(p), "--quiet"], capsys)
    assert code == 0, err


def test_free_f_ties_fx_fy(tmp_path):
    text = GOOD.replace('look_at = [0.0, 0.0, 15.0]\n', 'look_at = [0.0, 0.0, 15.0]\nfree = ["f"]\n', 1)
    scene = load_scene(write(tmp_path, text))
    iv = scene.cameras["left"].intrinsics
    assert ((iv, "fx"), (iv, "fy")) in scene.equal
    assert scene.cameras["left"].free_intrinsics == ("fx", "fy")


def test_inline_rows_and_priors(tmp_path, capsys):
    text = CAMERA_LEFT + CAMERA_RIGHT + RIM + SIMULATE + """
[points.P]
initial = [0.0, 0.0, 0.0]

[[observations]]
type = "imaged_point"
camera = "left"
point = "P"
u = 511.0
v = 520.0
sigma = 0.5

[[observations]]
type = "imaged_point"
camera = "right"
point = "P"
u = 512.0
v = 521.0
sigma = 0.5

[[priors]]
type = "value"
variable = "rim"
name = "radius"
value = 30.0
sigma = 0.01

[[priors]]
type = "distance"
a = "rim"
b = "P"
distance = 0.5
sigma = 1.0
"""
    code, out, err = run_main(["adjust", str(write(tmp_path, text))], capsys)
    # the point's inline pixels and the priors do not fit the simulated rim (σ0 1.5, dof 77: upper-tail
    # probability 2e-10): lp adjust says so (issue 16: exit 3, a warning on stderr and atop the report)
    assert code == 3, err
    assert err.startswith("lp: warning: vᵀPv 181.6 is far above its χ² distribution"), err
    assert out.startswith("WARNING: vᵀPv 181.6 is far above its χ² distribution")
    assert "[[Priors]]" in out


# ---------------------------------------------------------------------------------------------
# bad input: exit 2, one line naming the file and the key
# ---------------------------------------------------------------------------------------------

BAD_CASES = {
    "missing_key": (GOOD.replace("initial = { center = [1.0, -1.0, 1.0], normal = [0.02, 0.0, 1.0], radius = 31.0 }\n", ""),
                    ["curves.rim.initial", "missing"]),
    "missing_nested_key": (GOOD.replace("normal = [0.02, 0.0, 1.0], radius = 31.0", "normal = [0.02, 0.0, 1.0]"),
                           ["curves.rim.initial.radius", "missing"]),
    "wrong_type": (GOOD.replace("radius = 31.0", 'radius = "thirty"'),
                   ["curves.rim.initial.radius", "must be a number", "a string"]),
    "wrong_type_vector": (GOOD.replace("center = [1.0, -1.0, 1.0]", "center = [1.0, -1.0]"),
                          ["curves.rim.initial.center", "3 numbers"]),
    "nan": (GOOD.replace("radius = 31.0", "radius = nan"), ["curves.rim.initial.radius", "NaN"]),
    "nan_in_vector": (GOOD.replace("center = [1.0, -1.0, 1.0]", "center = [1.0, nan, 1.0]"),
                      ["curves.rim.initial.center[1]", "NaN"]),
    "inf": (GOOD.replace("f = 1600.0", "f = inf"), ["cameras.left.f", "infinite"]),
    "negative_radius": (GOOD.replace("radius = 31.0", "radius = -31.0"), ["curves.rim.initial.radius", "positive"]),
    "unknown_curve_type": (GOOD.replace('type = "circle"', 'type = "ellipse"'),
                           ["curves.rim.type", "unknown curve type 'ellipse'", "circle, line"]),
    "unknown_key": (GOOD.replace("points_per_curve = 40", "point_per_curve = 40"),
                    ["simulate.point_per_curve", "unknown key", "points_per_curve"]),
    "unknown_shared_camera": (GOOD.replace('shared_intrinsics = "left"', 'shared_intrinsics = "middle"'),
                              ["cameras.right.shared_intrinsics", "unknown camera 'middle'"]),
    "no_pose": (GOOD.replace('center = [-240.0, -460.0, 300.0]\nlook_at = [0.0, 0.0, 15.0]\n', ""),
                ["cameras.right", "missing pose"]),
    "unknown_free": (GOOD.replace('look_at = [0.0, 0.0, 15.0]\n', 'look_at = [0.0, 0.0, 15.0]\nfree = ["zoom"]\n', 1),
                     ["cameras.left.free[0]", "unknown camera parameter 'zoom'"]),
    "fixed_unknown_component": (GOOD.replace("radius = 30.0 }\n", 'radius = 30.0 }\nfixed = ["diameter"]\n'),
                                ["curves.rim.fixed[0]", "unknown parameter 'diameter'"]),
    "simulate_needs_truth": (GOOD.replace("true = { center = [0.0, 0.0, 0.0], normal = [0.0, 0.0, 1.0], radius = 30.0 }\n", ""),
                             ["curves.rim.true", "missing"]),
    "no_observations": (CAMERA_LEFT + RIM, ["observations", "no observations"]),
    "malformed_toml": (GOOD.replace("seed = 5", "seed = = 5"), ["TOML syntax error", "line "]),
    "bad_method": (GOOD + '\n[solver]\nmethod = "newton"\n', ["solver.method", "gn, lm"]),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_scene(case, tmp_path, capsys):
    text, fragments = BAD_CASES[case]
    path = write(tmp_path, text)
    code, out, err = run_main(["adjust", str(path)], capsys)
    assert_one_line_error(code, err, str(path), *fragments)
    assert out == ""


def test_malformed_toml_names_line_and_column(tmp_path, capsys):
    path = write(tmp_path, GOOD.replace("seed = 5", "seed = = 5"))
    n = GOOD.splitlines().index("seed = 5") + 1
    code, _, err = run_main(["adjust", str(path)], capsys)
    assert_one_line_error(code, err, str(path), f"line {n}, column")


def test_malformed_yaml(tmp_path, capsys):
    path = write(tmp_path, "cameras:\n  left: [1, 2\n", name="scene.yaml")
    code, _, err = run_main(["adjust", str(path)], capsys)
    assert_one_line_error(code, err, str(path), "YAML syntax error", "line ")


OBS_BLOCK = """
[[observations]]
type = "curve_points"
camera = "CAMERA"
curve = "CURVE"
file = "rim_left.csv"
sigma = 0.3
"""


def obs_scene(camera="left", curve="rim", blocks=1):
    """A scene whose observations come from rim_left.csv (``blocks`` copies, for left then right)."""
    text = CAMERA_LEFT + CAMERA_RIGHT + RIM
    cams = [camera, "right"]
    for i in range(blocks):
        text += OBS_BLOCK.replace("CAMERA", cams[i]).replace("CURVE", curve)
    return text


def _rim_csv(tmp_path, body=None):
    """A CSV of the rim as the left camera sees it (exact projections)."""
    scene = load_scene(write(tmp_path, GOOD, name="gen.toml"))
    obs = [o for o in scene.observations if o.view.name == "left"][0]
    rows = "\n".join(f"{u:.4f},{v:.4f}" for u, v in obs.q[:30])
    (tmp_path / "rim_left.csv").write_text(body if body is not None else "u,v\n" + rows + "\n", encoding="utf-8")


def test_observation_file_ok(tmp_path, capsys):
    _rim_csv(tmp_path)
    path = write(tmp_path, obs_scene(blocks=2))
    scene = load_scene(path)
    assert [o.n for o in scene.observations] == [30, 30]


def test_unknown_camera_reference(tmp_path, capsys):
    _rim_csv(tmp_path)
    path = write(tmp_path, obs_scene(camera="middle"))
    code, _, err = run_main(["adjust", str(path)], capsys)
    assert_one_line_error(code, err, str(path), "observations[0].camera", "unknown camera 'middle'", "left, right")


def test_unknown_curve_reference(tmp_path, capsys):
    _rim_csv(tmp_path)
    path = write(tmp_path, obs_scene(curve="hole"))
    code, _, err = run_main(["adjust", str(path)], capsys)
    assert_one_line_error(code, err, str(path), "observations[0].curve", "unknown curve 'hole'")


def test_unknown_observation_type(tmp_path, capsys):
    _rim_csv(tmp_path)
    path = write(tmp_path, obs_scene().replace("curve_points", "edge_points"))
    code, _, err = run_main(["adjust", str(path)], capsys)
    assert_one_line_error(code, err, str(path), "observations[0].type", "unknown observation type 'edge_points'",
                          "control_points, curve_points, imaged_point, tie_points")


def test_missing_observation_csv(tmp_path, capsys):
    path = write(tmp_path, obs_scene())
    code, _, err = run_main(["adjust", str(path)], capsys)
    assert_one_line_error(code, err, str(path), "observations[0].file", "file not found", "rim_left.csv")


@pytest.mark.parametrize("body,fragments", [
    ("u,v\n1,2\n3,abc\n", ["line 3, column 'v'", "'abc' is not a number"]),
    ("u,v\n1,2\n3\n", ["line 3", "1 fields, expected 2"]),
    ("u,w\n1,2\n", ["line 1", "unknown column 'w'"]),
    ("u,v\n1,2\nnan,4\n", ["line 3, column 'u'", "not a finite number"]),
    ("u,v\n", ["no data rows"]),
    ("", ["empty file"]),
])
def test_bad_observation_csv(tmp_path, capsys, body, fragments):
    _rim_csv(tmp_path, body)
    path = write(tmp_path, obs_scene())
    code, _, err = run_main(["adjust", str(path)], capsys)
    assert_one_line_error(code, err, "rim_left.csv", *fragments)


def test_empty_inline_rows(tmp_path, capsys):
    text = CAMERA_LEFT + RIM + '\n[[observations]]\ntype = "curve_points"\ncamera = "left"\ncurve = "rim"\nrows = []\n'
    path = write(tmp_path, text)
    code, _, err = run_main(["adjust", str(path)], capsys)
    assert_one_line_error(code, err, str(path), "observations[0].rows", "empty")


def test_missing_scene_file(tmp_path, capsys):
    path = tmp_path / "nope.toml"
    code, _, err = run_main(["adjust", str(path)], capsys)
    assert_one_line_error(code, err, str(path), "file not found")


def test_unknown_extension(tmp_path, capsys):
    path = write(tmp_path, GOOD, name="scene.txt")
    code, _, err = run_main(["adjust", str(path)], capsys)
    assert_one_line_error(code, err, str(path), "extension")


# ---------------------------------------------------------------------------------------------
# ill-posed problems: ProblemError / UndeterminedError from the core, exit 2 with the scene named
# ---------------------------------------------------------------------------------------------

AWAY = """
[cameras.left]
f = 1600.0
width = 1024
height = 1024
center = [0.0, 0.0, 600.0]
look_at = [0.0, 0.0, 1200.0]     # looking away from the part at the origin
up = [0.0, -1.0, 0.0]
""" + RIM + """
[[observations]]
type = "curve_points"
camera = "left"
curve = "rim"
sigma = 0.3
rows = [[500, 500], [520, 510], [530, 540], [600, 600], [400, 420], [410, 300], [300, 320], [650, 700]]
"""


def test_camera_behind_points(tmp_path, capsys):
    path = write(tmp_path, AWAY)
    code, _, err = run_main(["adjust", str(path)], capsys)
    assert_one_line_error(code, err, str(path), "camera 'left'", "behind", "curve 'rim'")


def test_camera_behind_points_subprocess(tmp_path):
    path = write(tmp_path, AWAY)
    proc = subprocess.run([sys.executable, "-m", "lp.cli", "adjust", str(path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    assert_one_line_error(proc.returncode, proc.stderr, str(path), "behind")


def test_too_few_observations(tmp_path, capsys):
    text = """
[cameras.left]
f = 1600.0
width = 1024
height = 1024
center = [0.0, 0.0, 600.0]
look_at = [0.0, 0.0, 0.0]
up = [0.0, -1.0, 0.0]
free = ["pose", "intrinsics"]
""" + RIM + """
[[observations]]
type = "curve_points"
camera = "left"
curve = "rim"
rows = [[590.0, 511.5], [511.5, 590.0]]
"""
    path = write(tmp_path, text)
    code, _, err = run_main(["adjust", str(path)], capsys)
    assert_one_line_error(code, err, str(path), "too few observations")


def test_undetermined_line_in_one_view(tmp_path, capsys):
    text = CAMERA_LEFT + """
[curves.edge]
type = "line"
length = 100.0
true = { point = [0.0, -40.0, 0.0], direction = [1.0, 0.0, 0.0] }
initial = { point = [1.0, -38.5, 1.5], direction = [1.0, 0.03, -0.02] }
""" + SIMULATE
    path = write(tmp_path, text)
    code, _, err = run_main(["adjust", str(path)], capsys)
    line = assert_one_line_error(code, err, str(path), "undetermined", "line 'edge'", "not determined")
    assert "Traceback" not in line


def test_input_error_fields(tmp_path):
    path = write(tmp_path, GOOD.replace("radius = 31.0", "radius = inf"))
    with pytest.raises(InputError) as ei:
        load_scene(path)
    assert ei.value.path == str(path)
    assert ei.value.key == "curves.rim.initial.radius"


def test_control_and_tie_points(tmp_path, capsys):
    """Resection of a free right camera from control points, plus tie points between both views."""
    scene = load_scene(write(tmp_path, GOOD, name="gen.toml"))
    rng = np.random.default_rng(7)
    cams = {}
    for name, c in scene.cameras.items():
        intr = Intrinsics.from_vector(scene.true[c.intrinsics], width=1024, height=1024)
        R, C = scene.true[c.pose][:9].reshape(3, 3), scene.true[c.pose][9:]
        cams[name] = Camera(intr, Pose(R, C), name)
    P = rng.uniform([-60, -50, 0], [60, 50, 40], size=(12, 3))
    for name in ("left", "right"):
        q = cams[name].project(P) + rng.normal(0, 0.3, (12, 2))
        rows = "\n".join(",".join(f"{x:.5f}" for x in (*p, *qq)) for p, qq in zip(P, q))
        (tmp_path / f"cp_{name}.csv").write_text("X,Y,Z,u,v\n" + rows + "\n", encoding="utf-8")
    T = rng.uniform([-60, -50, 0], [60, 50, 40], size=(8, 3))
    lines = ["point,camera,u,v"]
    for name in ("left", "right"):
        for j, qq in enumerate(cams[name].project(T) + rng.normal(0, 0.3, (8, 2))):
            lines.append(f"T{j},{name},{qq[0]:.5f},{qq[1]:.5f}")
    (tmp_path / "ties.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    text = CAMERA_LEFT + CAMERA_RIGHT.replace('shared_intrinsics = "left"',
                                               'shared_intrinsics = "left"\nfree = ["pose"]') + RIM + SIMULATE + """
[[observations]]
type = "control_points"
camera = "left"
file = "cp_left.csv"
sigma = 0.3

[[observations]]
type = "control_points"
camera = "right"
file = "cp_right.csv"
sigma = 0.3

[[observations]]
type = "tie_points"
file = "ties.csv"
sigma = 0.3
"""
    path = write(tmp_path, text)
    js = tmp_path / "r.json"
    code, out, err = run_main(["adjust", str(path), "--json", str(js)], capsys)
    assert code == 0, err
    doc = json.loads(js.read_text(encoding="utf-8"))
    x0 = [p for p in doc["parameters"] if p["group"] == "camera 'right'" and p["name"] == "X0"][0]
    assert not x0["fixed"] and abs(x0["value"] - x0["true_value"]) < 4 * x0["sigma"]
    # a tie point seen once is named with its CSV line
    (tmp_path / "ties.csv").write_text("\n".join(lines[:-1]) + "\n", encoding="utf-8")
    code, _, err = run_main(["adjust", str(path)], capsys)
    assert_one_line_error(code, err, "ties.csv", "tie point 'T7'", "line ")
