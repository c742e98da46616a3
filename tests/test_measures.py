"""lp.primitives.measures: derived dimensions equal the parameters they coincide with, with the same σ
(the full covariance propagated), spacing with the two spheres' joint covariance, pass/fail limits and
the conditions a measure needs."""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from lp.primitives.measures import Measure, evaluate
from lp.scene import load_scene


@lru_cache(maxsize=None)
def _solved(name):
    sc = load_scene(f"fixtures/{name}.toml")
    return sc, sc.solve()


def _presented(sol, var):
    names, _, val, C, _ = sol.presented(var, True)
    return dict(zip(names, val)), dict(zip(names, np.sqrt(np.diag(C))))


def test_box_face_distances_are_its_dimensions():
    sc, sol = _solved("cube")
    v = sc.parts["block"].variables["cube"]
    S = {s.name: s for s in v.surfaces()}
    val, sd = _presented(sol, v)
    for (a, b), dim in ((("+x", "-x"), "length"), (("+y", "-y"), "width"), (("top", "bottom"), "height")):
        r = evaluate(Measure(dim, "distance", (S[a], S[b])), sol)
        assert r.value == pytest.approx(val[dim], rel=1e-12)
        assert r.sigma == pytest.approx(sd[dim], rel=1e-6)
        assert r.ci95[1] - r.value == pytest.approx(1.959963984540054 * r.sigma)
    # a rigid box: its faces stay perpendicular, with no σ
    r = evaluate(Measure("corner", "angle", (S["+x"], S["top"])), sol)
    assert r.value == pytest.approx(90.0, abs=1e-9) and r.sigma < 1e-6


def test_cylinder_diameter():
    sc, sol = _solved("cylinder")
    v = sc.parts[next(iter(sc.parts))].variables["c"]
    val, sd = _presented(sol, v)
    r = evaluate(Measure("bore", "diameter", (v.surface("side"),), nominal=2 * val["radius"], tol=0.01), sol)
    assert r.value == pytest.approx(2 * val["radius"], rel=1e-12)
    assert r.sigma == pytest.approx(2 * sd["radius"], rel=1e-6)
    assert r.passed is True and r.limits == pytest.approx((r.value - 0.01, r.value + 0.01))
    r = evaluate(Measure("bore", "radius", (v.surface("side"),), nominal=val["radius"] + 0.2, tol=(-0.1, 0.1)), sol)
    assert r.passed is False and r.deviation == pytest.approx(-0.2)


def test_sphere_spacing_uses_the_joint_covariance():
    sc, sol = _solved("sphere_sphere")
    part = sc.parts[next(iter(sc.parts))]
    s1, s2 = part.variables["s1"], part.variables["s2"]
    r = evaluate(Measure("centres", "spacing", (s1.surfaces()[0], s2.surfaces()[0])), sol)
    # by hand: the centres' presented Jacobians and the solution's joint covariance of both spheres
    blocks, centres = [], []
    for v in (s1, s2):
        names, _, val, _, J = sol.presented(v, True)
        centres.append(np.asarray(val[:3]))
        blocks.append(np.asarray(J)[:3])
    d = centres[1] - centres[0]
    u = d / np.linalg.norm(d)
    idx = np.concatenate([sol.analyzed.full_index(v) for v in (s1, s2)])
    C = sol.covariance(True)[np.ix_(idx, idx)]
    n1 = blocks[0].shape[1]
    G = np.concatenate([-u @ blocks[0], u @ blocks[1]])
    assert r.value == pytest.approx(np.linalg.norm(d), rel=1e-12)
    assert r.sigma == pytest.approx(float(np.sqrt(G @ C @ G)), rel=1e-5)
    # leaving out the correlation between the two spheres would give another σ
    C_indep = C.copy()
    C_indep[:n1, n1:] = 0
    C_indep[n1:, :n1] = 0
    assert abs(float(np.sqrt(G @ C_indep @ G)) - r.sigma) > 1e-3 * r.sigma


def test_conditions_and_kinds():
    sc, sol = _solved("cube")
    S = {s.name: s for s in sc.parts["block"].variables["cube"].surfaces()}
    with pytest.raises(ValueError, match="needs parallel surfaces; they are 90° apart"):
        evaluate(Measure("bad", "distance", (S["+x"], S["top"])), sol)
    with pytest.raises(ValueError, match="unknown kind 'flatness'"):
        Measure("x", "flatness", (S["top"],))
    with pytest.raises(ValueError, match="diameter is not defined for plane"):
        Measure("x", "diameter", (S["top"],))
    with pytest.raises(ValueError, match="takes 2 surface"):
        Measure("x", "distance", (S["top"],))


def _cube_with(tmp_path, measures: str):
    text = open("fixtures/cube.toml").read() + "\n" + measures
    path = tmp_path / "cube.toml"
    path.write_text(text)
    return path


def test_scene_measures(tmp_path):
    from lp.scene import load_scene as load

    path = _cube_with(tmp_path, """
[measures.length]
kind = "distance"
between = ["cube:+x", "cube:-x"]
nominal = 1000.0
tol = 0.5

[measures.square]
kind = "angle"
between = ["cube:+x", "cube:top"]
nominal = 90.0
tol = [-0.01, 0.01]
""")
    sc = load(path)
    assert [m.name for m in sc.measures] == ["length", "square"]
    sol = sc.solve()
    length, square = sc.measure_results(sol)
    _, ref = _solved("cube")
    val, sd = _presented(ref, _solved("cube")[0].parts["block"].variables["cube"])
    assert length.value == pytest.approx(val["length"], rel=1e-9) and length.passed is True
    assert length.limits == (999.5, 1000.5) and square.limits == pytest.approx((89.99, 90.01))


@pytest.mark.parametrize("block, message", [
    ('[measures.a]\nkind = "volume"\nbetween = ["cube:+x", "cube:-x"]\n', "measures.a.kind: unknown kind 'volume'"),
    ('[measures.a]\nkind = "distance"\nbetween = ["cube:+x"]\n', "measures.a.between: needs two surfaces, not 1"),
    ('[measures.a]\nkind = "distance"\nbetween = ["cube:+x", "box:-x"]\n', "unknown primitive 'box'"),
    ('[measures.a]\nkind = "distance"\nbetween = ["cube:+x", "cube:left"]\n', "'cube' has no surface 'left'"),
    ('[measures.a]\nkind = "diameter"\nof = "cube:top"\n', "diameter is not defined for plane"),
    ('[measures.a]\nkind = "distance"\nbetween = ["cube:+x", "cube:-x"]\ntol = 1\n', "needs a nominal value"),
    ('[measures.a]\nkind = "distance"\nbetween = ["cube:+x", "cube:-x"]\nof = "cube:top"\n', "measures.a.of: not used by a distance"),
    ('[measures.a]\nkind = "distance"\nbetween = ["cube:+x", "cube:-x"]\nnominal = 1\ntol = [1, -1]\n', "lower deviation 1 is above"),
    ('[measures.a]\nkind = "position"\nof = "cube:top"\n', "measures.a.datum: missing"),
])
def test_scene_measures_bad(tmp_path, block, message):
    from lp.errors import InputError
    from lp.scene import load_scene as load

    with pytest.raises(InputError, match=message.replace("(", r"\(")) as e:
        load(_cube_with(tmp_path, block))
    assert "cube.toml" in str(e.value) and "\n" not in str(e.value)
