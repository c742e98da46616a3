"""``lp vss reconstruct`` (lp/cli/vss.py, lp.vss.refine) on the committed examples
(fixtures/vss/examples/, written by tools/make_vss_examples.py from seed 000's Table 3/4 setups):
noise-free segments, so GR's vertices are the true ones to round-off and the adjustment from GR's
start converges at once; the bad inputs each give one line and exit 2; the Python API example of
docs/vss.md runs."""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lp import cli
from lp.experiments.breuers import make_scene

from helpers import assert_one_line_error

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "fixtures" / "vss" / "model.opc"
TOML = ROOT / "fixtures" / "vss" / "models.toml"
EX = ROOT / "fixtures" / "vss" / "examples"


def run(capsys, *argv):
    """(exit code, stdout, stderr) of ``lp`` with ``argv``."""
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as exc:  # argparse
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def args(obj, *extra, model=MODEL, segments=None):
    return ["vss", "reconstruct", "--model", model, "--type", obj, "--camera", EX / f"{obj}_camera.yaml",
            "--segments", segments or EX / f"{obj}_segments.csv", *extra]


def truth_vertices(obj):
    sc = make_scene(obj)
    return sc.poly.vertices(sc.truth)


@pytest.mark.parametrize("obj,model", [("t-stiffener", MODEL), ("cube", TOML)])
def test_gr_vertices_are_the_truth(obj, model, capsys, tmp_path):
    code, out, err = run(capsys, *args(obj, "--json", tmp_path / "r.json", model=model))
    assert code == 0, err
    assert out.startswith(f"GR of a {obj}")
    assert "not derived: nothing" in out
    doc = json.loads((tmp_path / "r.json").read_text())
    V = truth_vertices(obj)
    assert sorted(int(k) for k in doc["vertices"]) == list(range(1, len(V) + 1))
    for k, p in doc["vertices"].items():
        assert np.abs(np.array(p) - V[int(k) - 1]).max() < 1e-6
    design = dict(zip(make_scene(obj).poly.model.dim_names, make_scene(obj).poly.model.design))
    assert doc["dimensions"].keys() == design.keys()
    for n, d in design.items():
        assert abs(doc["dimensions"][n] - d) < 1e-6
    assert np.abs(np.array(doc["pose"]["t_world_obj"])).max() < 1e-6 and abs(doc["pose"]["heading_deg"]) < 1e-9
    for key in ("type", "ok", "problem", "vertices", "unknown", "contradiction", "dimensions", "pose", "trace",
                "undetermined", "views"):
        assert key in doc, key
    assert doc["ok"] is True and doc["contradiction"] is None and doc["unknown"]["vertices"] == []
    assert "adjustment" not in doc
    # the trace: every fact once, the image planes among the inputs, derived facts name their inputs
    assert [t["id"] for t in doc["trace"]] == list(range(len(doc["trace"])))
    assert sum(t["rule"] == "image" for t in doc["trace"]) == len(make_scene(obj).segments)
    assert all(t["inputs"] for t in doc["trace"] if t["rule"] not in ("model", "image"))


def test_adjust_converges_and_reports_the_dimensions(capsys, tmp_path):
    code, out, err = run(capsys, *args("t-stiffener", "--adjust", "--apriori", "--json", tmp_path / "a.json",
                                       "--html", tmp_path / "a.html"))
    assert code == 0, err
    assert "adjustment from GR's start:" in out and "converged          = True" in out
    for dim in ("length", "height", "flange_1", "flange_2"):
        assert re.search(rf"^\s+{dim}\s+\d", out, re.M), dim
    doc = json.loads((tmp_path / "a.json").read_text())
    adj = doc["adjustment"]
    assert adj["converged"] is True
    rows = {p["name"]: p for p in adj["parameters"] if p["name"] in ("length", "height", "flange_1", "flange_2")}
    assert set(rows) == {"length", "height", "flange_1", "flange_2"}
    assert abs(rows["length"]["value"] - 3000.0) < 1e-6 and rows["length"]["sigma"] > 0
    page = (tmp_path / "a.html").read_text()
    assert page.startswith("<!DOCTYPE html>") and "GR of a t-stiffener" in page and "Adjustment from GR" in page


def test_trace_prints_table2(capsys):
    code, out, err = run(capsys, *args("t-stiffener", "--trace"))
    assert code == 0, err
    assert "trace (fact  rule(input facts) -> new fact):" in out
    assert re.search(r"^\s+\d+\s+R\d+\(\d+", out, re.M)  # a derived fact with its rule and inputs
    assert "| step | e1 d p s |" in out and "| model |" in out and "| image |" in out


def test_out_dir_and_json_to_stdout(capsys, tmp_path):
    code, out, err = run(capsys, *args("cube", "--out", tmp_path / "o", "--adjust"))
    assert code in (0, 3), err
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["report.txt", "vss.html", "vss.json"]
    code, out, err = run(capsys, *args("cube", "--json", "-"))
    assert code == 0, err
    assert json.loads(out)["type"] == "cube" and "GR of a cube" in err


def test_two_views(capsys, tmp_path):
    """A second image of the t-stiffener from another camera (written like the examples): GR from
    both images still gives the true vertices, and the adjustment uses both."""
    from lp.camera import Camera, Pose
    from lp.primitives.polyhedra import visible_segments
    from lp.vss.segments import Segment, write_segments

    sys.path.insert(0, str(ROOT / "tools"))
    from make_vss_examples import camera_yaml

    sc = make_scene("t-stiffener")
    cam2 = Camera(sc.camera.intrinsics, Pose.look_at((4500.0, -3500.0, 3500.0), (1500.0, 0.0, 500.0)), name="second")
    segs = visible_segments(sc.poly, sc.truth, cam2)
    assert len(segs) >= 5
    (tmp_path / "c2.yaml").write_text(camera_yaml(cam2, "second"))
    write_segments(tmp_path / "s2.csv", [Segment(k + 1, qa, qb) for k, _, _, qa, qb in segs])
    code, out, err = run(capsys, *args("t-stiffener", "--camera", tmp_path / "c2.yaml", "--segments", tmp_path / "s2.csv",
                                       "--json", tmp_path / "r.json", "--adjust", "--apriori"))
    assert code == 0, err
    doc = json.loads((tmp_path / "r.json").read_text())
    V = truth_vertices("t-stiffener")
    assert max(np.abs(np.array(p) - V[int(k) - 1]).max() for k, p in doc["vertices"].items()) < 1e-6
    assert len(doc["views"]) == 2 and len(doc["adjustment"]["images"]) == 2


def test_contradiction_exits_3_with_the_sentence_first(capsys, tmp_path):
    """One endpoint of the cube's first segment moved by 25 px: GR stops on a contradiction."""
    lines = (EX / "cube_segments.csv").read_text().splitlines()
    cells = lines[1].split(",")
    cells[3] = repr(float(cells[3]) + 25.0)
    lines[1] = ",".join(cells)
    (tmp_path / "bad.csv").write_text("\n".join(lines) + "\n")
    code, out, err = run(capsys, *args("cube", "--json", tmp_path / "r.json", "--adjust", segments=tmp_path / "bad.csv"))
    assert code == 3, err
    assert out.startswith("NOT TRUSTWORTHY: GR contradiction in ")
    assert "lp: warning: GR contradiction in " in err
    doc = json.loads((tmp_path / "r.json").read_text())
    c = doc["contradiction"]
    assert c["rule"] and c["facts"] and c["value"] > c["threshold"] and doc["ok"] is False
    assert "adjustment" not in doc and "adjustment from GR" not in out


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


BAD = [
    ("unknown type", lambda t: args("t-stiffener")[:5] + ["t-stifener"] + args("t-stiffener")[6:],
     ["model.opc", "did you mean 't-stiffener'"]),
    ("missing model", lambda t: args("cube", model=t / "none.opc"), ["none.opc", "file not found"]),
    ("bad model file", lambda t: args("cube", model=_write(t, "m.opc", "BEGIN nonsense\n")), ["m.opc"]),
    ("missing camera", lambda t: ["vss", "reconstruct", "--model", MODEL, "--type", "cube", "--camera", t / "c.yaml",
                                  "--segments", EX / "cube_segments.csv"], ["c.yaml", "file not found"]),
    ("bad camera file", lambda t: ["vss", "reconstruct", "--model", MODEL, "--type", "cube", "--camera",
                                   _write(t, "c.yaml", "cameras:\n  a:\n    f: 700\n"), "--segments",
                                   EX / "cube_segments.csv"], ["c.yaml"]),
    ("edge beyond the model", lambda t: args("cube", segments=_write(t, "s.csv", "edge,u1,v1,u2,v2\n13,1,2,30,40\n")),
     ["s.csv", "line 2", "edge 13", "12 edges"]),
    ("bad segments value", lambda t: args("cube", segments=_write(t, "s.csv", "edge,u1,v1,u2,v2\n1,1,x,30,40\n")),
     ["s.csv", "line 2"]),
    ("unpaired views", lambda t: args("cube", "--camera", EX / "cube_camera.yaml"), ["--camera/--segments"]),
    ("bad sigma", lambda t: args("cube", "--sigma", "0"), ["--sigma"]),
    ("two cameras in one file", lambda t: ["vss", "reconstruct", "--model", MODEL, "--type", "cube", "--camera",
                                           _write(t, "c2.yaml", (EX / "cube_camera.yaml").read_text()
                                                  + (EX / "cube_camera.yaml").read_text().split("cameras:\n")[1]
                                                  .replace("  cube:", "  other:")),
                                           "--segments", EX / "cube_segments.csv"], ["c2.yaml", "2 cameras"]),
]


@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_bad_input(case, tmp_path, capsys):
    _, argv, fragments = case
    code, out, err = run(capsys, *argv(tmp_path))
    assert_one_line_error(code, err, *fragments)
    assert out == ""


def test_help(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0 and re.search(r"^\s+vss\s+seed 000", out, re.M)
    code, out, _ = run(capsys, "vss", "--help")
    assert code == 0 and "reconstruct" in out and "docs/vss.md" in out
    code, out, _ = run(capsys, "vss", "reconstruct", "--help")
    assert code == 0
    for opt in ("--model", "--type", "--camera", "--segments", "--sigma", "--pose", "--trace", "--adjust", "--json",
                "--html", "--out", "exit codes", "edge,u1,v1,u2,v2", "fixtures/vss/examples/t-stiffener_camera.yaml"):
        assert opt in out, opt
    code, out, err = run(capsys, "vss")
    assert code == 2 and "reconstruct" in err


def test_examples_are_what_the_tool_writes(tmp_path, monkeypatch):
    """The committed examples are tools/make_vss_examples.py's output (the tool is rerun into tmp_path)."""
    sys.path.insert(0, str(ROOT / "tools"))
    import make_vss_examples

    monkeypatch.setattr(make_vss_examples, "OUT", tmp_path)
    make_vss_examples.main()
    for p in sorted(EX.iterdir()):
        assert (tmp_path / p.name).read_text() == p.read_text(), p.name


def test_docs_python_api_example_runs():
    """The Python API example of docs/vss.md runs from the repository root and prints GR's vertex 3
    and the adjustment's report."""
    text = (ROOT / "docs" / "vss.md").read_text()
    section = text[text.index("## Python API"):]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert len([l for l in code.splitlines() if l.strip() and not l.startswith(("import", "from", "#"))]) <= 8
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "converged          = True" in out.stdout and "flange_1" in out.stdout
    first = out.stdout.splitlines()[0]
    assert np.allclose([float(x) for x in re.findall(r"-?\d+\.\d*(?:e[-+]?\d+)?", first)[:3]], [3000.0, 0.0, 1000.0],
                       atol=1e-6), first


def test_free_pose_in_one_image_fits_but_cannot_be_adjusted(capsys):
    """--pose free: GR and the fit work (GR's vertices fix the scale), but one image alone does not
    fix the polyhedron's scale and position along the viewing direction: the adjustment is
    undetermined, one error line and exit 2, after GR's result."""
    code, out, err = run(capsys, *args("cube", "--pose", "free"))
    assert code == 0, err
    assert "fit of the free-pose polyhedron" in out
    code, out, err = run(capsys, *args("cube", "--pose", "free", "--adjust"))
    assert_one_line_error(code, err, "undetermined parameters", "cube 'cube'")
    assert out.startswith("GR of a cube") and "adjustment from GR" not in out
