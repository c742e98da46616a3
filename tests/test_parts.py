"""CSG parts in scene files (lp.scene.parts, [parts.NAME]) and the Table 11 fixture end to end.

- fixtures/table11.toml through the CLI (subprocess): exit 0, every primitive's group in the JSON,
  every free parameter within 4σ of the truth, the STEP (and STL) of the adjusted part written and
  re-importable;
- the same scene noise-free (``[simulate] sigma_px = 0``) recovers every free parameter to 1e-6;
- the fixed heights and the bore's base Z0 are exactly what the rank check names when freed;
- edge observations from a scene file (``part`` + ``edge`` labels, outlines included);
- bad part scenes give exit code 2 and one line naming the file and the key.
"""
from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
import yaml

from lp import cli
from lp.camera import Camera, Intrinsics, Pose
from lp.errors import UndeterminedError
from lp.scene.parts import parse_csg
from lp.scene import load_scene, scene_from_dict
from lp.variables import PoseVar

from helpers import assert_one_line_error
from stats import assert_sigma0, assert_z_within

ROOT = Path(__file__).resolve().parents[1]
TABLE11 = ROOT / "fixtures" / "table11.toml"
PRIMITIVE_GROUPS = {"box 'cube'", "frustum 'frustum'", "cylinder 'hole'", "cylinder 'cylinder1'",
                    "cylinder 'cylinder2'"}


def run_main(argv, capsys):
    try:
        code = cli.main(argv)
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err




# ---------------------------------------------------------------------------------------------
# Table 11 end to end
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def table11_run(adjusted):
    # `python -m lp.cli adjust fixtures/table11.toml --json --html --step --stl`, run once per session
    # (tests/conftest.py; tests/test_fixtures.py checks the same run's truth)
    return adjusted("table11")


def test_table11_fixture_runs_and_reports_every_primitive(table11_run):
    proc, paths = table11_run
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "warning" not in proc.stderr, proc.stderr
    doc = json.loads(paths["json"].read_text(encoding="utf-8"))
    assert doc["converged"] is True
    assert_sigma0(doc["sigma0"], doc["dof"], 4e-6)  # false-failure probability 4e-6 (χ²(dof) band)
    groups = {p["group"] for p in doc["parameters"]}
    assert PRIMITIVE_GROUPS <= groups
    for g in PRIMITIVE_GROUPS:
        assert f"  {g}" in proc.stdout
    names = {(p["group"], p["name"]) for p in doc["parameters"]}
    assert {("frustum 'frustum'", n) for n in ("up radius", "down radius", "height", "X0", "Y0", "Z0")} <= names
    assert {("box 'cube'", n) for n in ("length", "width", "height", "phi", "omega", "kappa")} <= names
    fixed = {(p["group"], p["name"]) for p in doc["parameters"] if p["fixed"] and p["group"] in PRIMITIVE_GROUPS}
    assert fixed == {("cylinder 'cylinder1'", "height"), ("cylinder 'cylinder2'", "height"),
                     ("cylinder 'hole'", "Z0"), ("cylinder 'hole'", "height"), ("cylinder 'hole'", "ax"),
                     ("cylinder 'hole'", "ay")}
    assert [im["name"] for im in doc["images"]] == ["left", "right"]
    assert all(im["n"] > 400 for im in doc["images"])


def test_table11_truth_within_4_sigma(table11_run):
    proc, paths = table11_run
    doc = json.loads(paths["json"].read_text(encoding="utf-8"))
    z = {}
    for p in doc["parameters"]:
        if p["group"] in PRIMITIVE_GROUPS and not p["fixed"]:
            assert p["true_value"] is not None and p["sigma"] > 0, p
            z[(p["group"], p["name"])] = (p["value"] - p["true_value"]) / p["sigma"]
    # box 9, frustum 8, the two cylinders with their height fixed 6 each, the bore 3 (X0, Y0, radius)
    assert len(z) == 9 + 8 + 2 * 6 + 3
    assert_z_within(z, 4e-6)  # false-failure probability 4e-6 (Šidák over the 32 parameters)


def test_table11_step_and_stl_written_and_reimportable(table11_run):
    import cadquery as cq

    from lp.primitives import cad

    proc, paths = table11_run
    assert proc.returncode == 0, proc.stderr
    back = cq.importers.importStep(str(paths["step"])).val()
    assert back.isValid() and len(back.Solids()) == 1
    scene = load_scene(TABLE11)
    design = cad.build_solid(scene.parts["table11"].node)
    # the estimates are within a millimetre or so of the design: the volumes agree to 0.5 %
    assert back.Volume() == pytest.approx(design.Volume(), rel=5e-3)
    assert back.Volume() != pytest.approx(design.Volume(), rel=1e-9)  # the adjusted, not the design, part
    bb, bd = back.BoundingBox(), design.BoundingBox()
    for a, b in ((bb.xmin, bd.xmin), (bb.xmax, bd.xmax), (bb.zmin, bd.zmin), (bb.zmax, bd.zmax)):
        assert abs(a - b) < 3.0
    assert paths["stl"].stat().st_size > 10_000


def test_table11_noise_free_recovers_every_free_parameter():
    scene = load_scene(TABLE11, simulate_overrides={"sigma_px": 0})
    sol = scene.solve()
    assert sol.converged, sol.message
    report = scene.report(sol)
    n = 0
    for p in report.parameters:
        if p.group in PRIMITIVE_GROUPS and not p.fixed:
            floor = 1000.0 if p.unit == "mm" else 1.0  # lengths relative to the object size
            assert abs(p.value - p.true_value) <= 1e-6 * max(abs(p.true_value), floor), (p.group, p.name)
            n += 1
    assert n == 32


@pytest.mark.parametrize("leaf, freed", [("cylinder1", ["height"]), ("cylinder2", ["height"]),
                                         ("hole", ["Z0", "height"])])
def test_table11_fixed_parameters_are_the_undetermined_ones(leaf, freed):
    data = tomllib.loads(TABLE11.read_text(encoding="utf-8"))
    prim = data["parts"]["table11"]["primitives"][leaf]
    assert set(freed) <= set(prim["fixed"])
    prim["fixed"] = [n for n in prim["fixed"] if n not in freed]
    scene = scene_from_dict(data, TABLE11)
    with pytest.raises(UndeterminedError) as exc:
        scene.solve()
    words = {"height": "the height", "Z0": "the position Z0"}
    assert exc.value.sentences == [f"{words[n]} of cylinder '{leaf}' is not determined by these observations "
                                   f"(no observation depends on it)" for n in freed]


def test_table11_bore_tilts_freed_pass_the_rank_check_but_miss_the_truth():
    """Why the bore's tilts are held although the rank check passes them: only its opening rim is seen,
    which a tilt changes to second order, so freed they scatter far outside their σ. Here the
    deterministic part: the rank check passes them and the solution converges. How far outside is
    over seeds, not in one (the fixture's seed 11: 5.8 σ; seeds 11-18: RMS z of the tilts 2.4 / 2.8,
    worst > 4 σ in two of eight): benchmarks/bore_tilts_sweep.py 11 19."""
    data = tomllib.loads(TABLE11.read_text(encoding="utf-8"))
    data["parts"]["table11"]["primitives"]["hole"]["fixed"] = ["Z0", "height"]
    scene = scene_from_dict(data, TABLE11)
    sol = scene.solve()
    assert sol.converged, sol.message
    free = {p.name for p in scene.report(sol).parameters if p.group == "cylinder 'hole'" and not p.fixed}
    assert {"ax", "ay"} <= free, free


def test_table11_yaml_is_the_same_scene(tmp_path):
    data = tomllib.loads(TABLE11.read_text(encoding="utf-8"))
    p = tmp_path / "t11.yaml"
    p.write_text(yaml.safe_dump(data), encoding="utf-8")
    a, b = load_scene(TABLE11), load_scene(p)
    assert [o.label for o in a.observations] == [o.label for o in b.observations]
    assert all(np.array_equal(x.q, y.q) for x, y in zip(a.observations, b.observations))
    assert a.parts["table11"].labels == b.parts["table11"].labels


# ---------------------------------------------------------------------------------------------
# the CSG expression
# ---------------------------------------------------------------------------------------------


def test_csg_expression_precedence_and_errors():
    from lp.primitives.csg import Box, Difference, Intersection, Union

    leaves = {n: Box(n, 1, 1, 1) for n in ("a", "b", "c", "d")}
    node, used = parse_csg("a | b - c & d", leaves)  # Python's precedence: a | ((b - c) & d)
    assert isinstance(node, Union) and isinstance(node.b, Intersection) and isinstance(node.b.a, Difference)
    assert used == ["a", "b", "c", "d"]
    node, _ = parse_csg("(a | b) - c", {k: leaves[k] for k in "abc"})
    assert isinstance(node, Difference) and isinstance(node.a, Union)
    node, _ = parse_csg("a - b - c", {k: leaves[k] for k in "abc"})  # left-associative
    assert isinstance(node.a, Difference) and node.b is leaves["c"]
    for text, pos, words in (("(a | b", 7, "expected ')'"), ("a |", 4, "expected a primitive name"),
                             ("a b", 3, "expected an operator"), ("a + b", 3, "unexpected character '+'"),
                             ("a | e", 5, "unknown primitive 'e'"), ("a | a", 5, "used twice"),
                             ("a)", 2, "unbalanced ')'"), ("  ", 1, "empty")):
        with pytest.raises(ValueError) as exc:
            parse_csg(text, leaves)
        assert f"position {pos}:" in str(exc.value) and words in str(exc.value), (text, str(exc.value))


# ---------------------------------------------------------------------------------------------
# edge observations from a file
# ---------------------------------------------------------------------------------------------

CAMERAS = """
[cameras.left]
f = 1600.0
width = 1024
height = 1024
center = [-460.0, -240.0, 300.0]
look_at = [0.0, 0.0, 30.0]

[cameras.right]
shared_intrinsics = "left"
center = [-240.0, -460.0, 300.0]
look_at = [0.0, 0.0, 30.0]
"""

BLOCK = """
[parts.block]
csg = "blk | post"

[parts.block.primitives.blk]
type = "box"
length = 100.0
width = 80.0
height = 40.0
rotate_deg = [0.0, 0.0, 30.0]
{blk_initial}

[parts.block.primitives.post]
type = "cylinder"
radius = 20.0
height = 30.0
translate = [10.0, 5.0, 40.0]
{post_initial}
"""


def _rows_for(scene, part, label, cname, n=25):
    """Noise-free image points of an edge or outline of a part at its true values."""
    from lp.scene.parts import part_curve

    entry = scene.parts[part]
    view = scene.cameras[cname].view
    true = scene.truth()
    intr = Intrinsics.from_vector(true[view.intrinsics], width=view.width, height=view.height)
    R, C = PoseVar.split(true[view.pose])
    cam = Camera(intr, Pose(R, C))
    curve = part_curve(entry, label)
    vals = [true[v] for v in curve.vars]
    if curve.view_dependent:
        lo, hi = curve.t_range(vals, C)
        P = curve.points_np(vals, np.linspace(lo, hi, n), C)
    else:
        f = next(f for f, lab in zip(entry.features, entry.labels) if lab == label)
        P = curve.points_np(vals, np.linspace(*f.t_range, n))
    return cam.project(P).tolist()


def test_edge_observations_from_file(tmp_path, capsys):
    base = CAMERAS + BLOCK.format(blk_initial="", post_initial="") + "\n[simulate]\nsigma_px = 0\n"
    design = scene_from_dict(tomllib.loads(base), tmp_path / "x.toml")
    entry = design.parts["block"]
    assert "blk:top/post:side" in entry.labels and "post:top/post:side" in entry.labels
    # every edge of the box, the post's top rim and both outlines, seen in both cameras
    wanted = [lab for lab in dict.fromkeys(entry.labels) if lab != "blk:top/post:side"] + ["post:outline+", "post:outline-"]
    obs = []
    for lab in wanted:
        for cname in ("left", "right"):
            name = lab
            if lab == "blk:top/blk:-x":
                name = "blk:-x/blk:top"  # either order of the surfaces is accepted
            rows = _rows_for(design, "block", lab, cname)
            obs.append(f'[[observations]]\ntype = "curve_points"\ncamera = "{cname}"\npart = "block"\n'
                       f'edge = "{name}"\nsigma = 0.3\nrows = {json.dumps(rows)}\n')
    text = CAMERAS + BLOCK.format(
        blk_initial='initial = { length = 102.0, width = 79.0, height = 41.0, translate = [1.0, -1.0, 0.5], '
                    'rotate_deg = [0.5, -0.5, 31.0] }',
        post_initial='initial = { radius = 20.5, height = 29.0, translate = [11.0, 4.0, 40.0], rotate_deg = [1.0, 0.0, 0.0] }'
                     '\nfixed = ["Z0"]') + "\n" + "\n".join(obs)
    # the post's base lies in the box's top plane (coincident faces): its Z0 is fixed above
    path = tmp_path / "block.toml"
    path.write_text(text, encoding="utf-8")
    scene = load_scene(path)
    assert scene.simulate is None and scene.truth() is None
    sol = scene.solve()
    assert sol.converged and sol.cost < 1e-12, sol.message
    blk, post = scene.primitives["blk"], scene.primitives["post"]
    R, t, sh = blk.split(sol.values[blk])
    assert sh == pytest.approx({"length": 100.0, "width": 80.0, "height": 40.0}, abs=1e-7)
    assert t == pytest.approx([0, 0, 0], abs=1e-7)
    _, t, sh = post.split(sol.values[post])
    assert sh == pytest.approx({"radius": 20.0, "height": 30.0}, abs=1e-7) and t == pytest.approx([10, 5, 40], abs=1e-7)
    # --step writes the adjusted part
    step = tmp_path / "out" / "block.step"
    code, out, err = run_main(["adjust", str(path), "--quiet", "--step", str(step)], capsys)
    assert code == 0, err
    assert step.is_file() and step.stat().st_size > 1000


def test_unknown_edge_label_lists_the_known_ones(tmp_path, capsys):
    text = CAMERAS + BLOCK.format(blk_initial="", post_initial="") + (
        '[[observations]]\ntype = "curve_points"\ncamera = "left"\npart = "block"\nedge = "blk:top/post:sid"\n'
        'rows = [[1.0, 2.0]]\n')
    p = tmp_path / "s.toml"
    p.write_text(text, encoding="utf-8")
    code, _, err = run_main(["adjust", str(p)], capsys)
    assert_one_line_error(code, err, str(p), "observations[0].edge", "did you mean 'blk:top/post:side'",
                          "post:outline+")


def test_step_needs_a_part(tmp_path, capsys):
    code, _, err = run_main(["adjust", str(ROOT / "fixtures" / "default.toml"), "--step", str(tmp_path / "x.step")],
                            capsys)
    assert_one_line_error(code, err, "default.toml", "--step", "no [parts")


# ---------------------------------------------------------------------------------------------
# bad part scenes
# ---------------------------------------------------------------------------------------------

BAD_PARTS = {  # (section, old text, new text) -> key, words of the message
    "unknown primitive type": (("blk", 'type = "box"', 'type = "cube"'), "parts.block.primitives.blk.type",
                               "unknown primitive type 'cube'"),
    "csg syntax error": (("block", '"blk | post"', '"(blk | post"'), "parts.block.csg",
                         "syntax error at position 12: expected ')'"),
    "unknown leaf in csg": (("block", '"blk | post"', '"blk | pots"'), "parts.block.csg",
                            "unknown primitive 'pots'"),
    "NaN shape": (("blk", "length = 100.0", "length = nan"), "parts.block.primitives.blk.length", "is NaN"),
    "negative shape": (("post", "radius = 20.0", "radius = -20.0"), "parts.block.primitives.post.radius",
                       "must be positive"),
    "unknown key": (("post", "radius = 20.0", "raduis = 20.0"), "parts.block.primitives.post.raduis",
                    "did you mean 'radius'"),
    "unknown fixed name": (("post", "height = 30.0", 'height = 30.0\nfixed = ["lenght"]'),
                           "parts.block.primitives.post.fixed[0]", "unknown parameter 'lenght'"),
    "unused primitive": (("block", '"blk | post"', '"blk"'), "parts.block.primitives.post", "not used in csg"),
    "bad initial key": (("post", "height = 30.0", "height = 30.0\ninitial = { radius = 21.0, length = 3.0 }"),
                        "parts.block.primitives.post.initial.length", "unknown key"),
    "equal radii frustum": (("post", 'type = "cylinder"\nradius = 20.0', 'type = "frustum"\ndown_radius = 20.0\nup_radius = 20.0'),
                            "parts.block.primitives.post", "equal radii"),
}


@pytest.mark.parametrize("case", list(BAD_PARTS))
def test_bad_part_scene(case, tmp_path, capsys):
    (section, old, new), key, words = BAD_PARTS[case]
    text = CAMERAS + BLOCK.format(blk_initial="", post_initial="") + "\n[simulate]\n"
    header = f"[parts.block.primitives.{section}]" if section != "block" else "[parts.block]"
    head, sep, tail = text.partition(header)
    assert old in tail
    text = head + sep + tail.replace(old, new, 1)
    p = tmp_path / "bad.toml"
    p.write_text(text, encoding="utf-8")
    code, _, err = run_main(["adjust", str(p)], capsys)
    assert_one_line_error(code, err, str(p), f": {key}: ", words)


def test_top_level_fixed_equal_and_priors_name_primitives(tmp_path):
    text = CAMERAS + BLOCK.format(blk_initial='initial = { height = 41.0 }',
                                  post_initial='initial = { radius = 21.0, height = 31.0 }') + '''
[simulate]
sigma_px = 0.3
seed = 3

[[priors]]
type = "value"
variable = "post"
name = "height"
value = 30.0
sigma = 0.01

[[priors]]
type = "value"
variable = "blk"
name = "width"
value = 80.0
sigma = 0.01
'''
    text = text.replace("translate = [10.0, 5.0, 40.0]", "translate = [0.0, 5.0, 40.0]")
    text = 'fixed = ["post.Z0", "blk.rotation"]\nequal = [["blk.X0", "post.X0"]]\n' + text
    p = tmp_path / "s.toml"
    p.write_text(text, encoding="utf-8")
    scene = load_scene(p)
    assert scene.warnings == []
    blk, post = scene.primitives["blk"], scene.primitives["post"]
    assert scene.variables["parts.block.primitives.post"] is post
    fixed = {(f[0] if isinstance(f, tuple) else f): (f[1] if isinstance(f, tuple) else "all") for f in scene.fixed}
    assert fixed[post] == ("Z0",) and fixed[blk] == ("rot_x", "rot_y", "rot_z")
    assert scene.equal == [((blk, "X0"), (post, "X0"))]
    sol = scene.solve()
    assert sol.converged
    _, tb, sh = blk.split(sol.values[blk])
    _, tp, shp = post.split(sol.values[post])
    assert tb[0] == tp[0] and abs(tb[0]) < 0.5  # estimated as one parameter
    assert sh["width"] == pytest.approx(80.0, abs=0.03) and shp["height"] == pytest.approx(30.0, abs=0.03)
    assert sol.sigma(blk)[blk.tangent_names.index("width")] < 0.011  # the prior's σ dominates
