"""lp.vss.scenery (OPC decisions → clustering) and the ``lp vss cluster`` command module."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from lp.cli import error_message, vss_cluster
from lp.errors import InputError, LpError
from lp.vss import clustering as cl
from lp.vss.compatibility import associations, compatible, relabel
from lp.vss.knowledge import KnowledgeBase
from lp.vss.models_toml import load_knowledge_base, read_models_toml
from lp.vss.parts import ObjectPart, PartVertex, read_parts
from lp.vss.scenery import PartsProblem, cluster_parts, eop_incompleteness, fig35_parts

ROOT = Path(__file__).resolve().parents[1]
RECT_TOML = ROOT / "fixtures" / "vss" / "rectangle.toml"
FIG35_JSON = ROOT / "fixtures" / "vss" / "fig35_parts.json"
KB = load_knowledge_base(RECT_TOML)


@pytest.fixture(scope="module")
def fig35():
    pp = PartsProblem(fig35_parts(), KB)
    return pp, pp.table()


def test_fig35_table13_and_the_three_clusters_of_part_1(fig35):
    pp, C = fig35
    # the rebuilt Table 13 of lp.vss.clustering (2-D decision), now by the real §4 decision
    assert np.array_equal(C, cl.fig35_scene().compatible)
    prob = pp.problem()
    got = [tuple(i + 1 for i in c) for c in cl.maximal_proper_clusters(prob, 0)]
    assert sorted(got) == sorted([(1, 2, 3), (1, 5, 10), (1, 2, 5, 7)])


def test_fig35_decision_is_symmetric_in_both_orders(fig35):
    pp, _ = fig35
    assert pp.asymmetric == []
    for i in range(pp.n):
        for j in range(i + 1, pp.n):
            assert pp.decide(i, j).compatible == pp.decide(j, i).compatible, (i + 1, j + 1)


def test_fixture_file_is_fig35():
    a, b = read_parts(FIG35_JSON), fig35_parts()
    assert [p.name for p in a] == [p.name for p in b]
    for p, q in zip(a, b):
        assert [e.edge for e in p.edges] == [e.edge for e in q.edges]
        assert all(np.array_equal(e.p1, f.p1) and np.array_equal(e.p2, f.p2) for e, f in zip(p.edges, q.edges))
        assert all(np.array_equal(v.p, w.p) and v.vertex == w.vertex for v, w in zip(p.vertices, q.vertices))


def test_incompleteness_by_hand(fig35):
    # the rectangle: 4 vertices + 4 edges + 1 face = 9 EOPs
    pp, _ = fig35
    # part 1 = top + left lines with V4: complete are V4 and the face (two lines span its plane)
    assert pp.incompleteness((0,)) == pytest.approx(7 / 9, abs=1e-12)
    # part 2 = the left line with V1: V1 only
    assert pp.incompleteness((1,)) == pytest.approx(8 / 9, abs=1e-12)
    # part 10 = a bottom segment, no vertex: nothing complete (a line alone is no face)
    assert pp.incompleteness((9,)) == 1.0
    # {2, 3} = left line, bottom line, V1, V2: V1, V2, E1 (line and both ends), the face
    assert pp.incompleteness((1, 2)) == pytest.approx(5 / 9, abs=1e-12)
    # {1, 7} = opposite corners: every line, hence every vertex, edge and the face
    assert pp.incompleteness((0, 6)) == 0.0
    # eop_incompleteness agrees with the merged data
    assert eop_incompleteness(KB["rectangle"], pp.merged((1, 2))[0].result) == pytest.approx(5 / 9, abs=1e-12)


def test_centre_without_vertices_is_the_mean_of_extent_points(fig35):
    pp, _ = fig35
    assert np.allclose(pp.centres[9], [45 * 50.0, 0.0, 0.0])                 # part 10: bottom (30..60, 0)
    assert np.allclose(pp.centres[0], [0.0, 5000.0, 0.0])                    # part 1: its vertex V4


def test_parts_of_different_types_are_never_compatible():
    cube = read_models_toml(ROOT / "fixtures" / "vss" / "models.toml")["cube"]
    kb = KnowledgeBase({**KB.models, "cube": cube})
    parts = fig35_parts()[:2] + [ObjectPart("cube", (), (PartVertex(1, np.zeros(3)),), name="c")]
    pp = PartsProblem(parts, kb)
    assert pp.pair(0, 1) and not pp.pair(0, 2) and not pp.pair(1, 2)
    assert pp.n_decisions == 2                         # the rectangle pair, both orders; none for the cube
    res = cluster_parts(parts, kb, 1.0, "exact", pp=pp)
    assert res.cluster_labels() == [["1", "2"], ["c"]]


def test_association_of_a_relabelled_part():
    parts = fig35_parts()
    rot = associations(KB["rectangle"])[2]             # 180°: E1→E3, E2→E4, V2→V4
    p7 = relabel(parts[6], rot)
    assert [e.edge for e in p7.edges] == [3, 4]
    pp = PartsProblem([parts[0], p7], KB)
    assert pp.pair(0, 1)
    res = cluster_parts([parts[0], p7], KB, 1.0, "exact", pp=pp)
    assert res.clusters == ((0, 1),) and res.associations == {0: 1, 1: 3} and res.incompleteness == (0.0,)


def test_exact_equals_exhaustive_and_lazy_greedy_equals_greedy(fig35):
    pp, _ = fig35
    parts = pp.parts
    for w in (0.0, 0.5, 1.0):
        rx = cluster_parts(parts, KB, w, "exact", pp=pp)
        rh = cluster_parts(parts, KB, w, "exhaustive", pp=pp)
        assert rx.objective == pytest.approx(rh.objective, rel=1e-9, abs=1e-12)
    full = cluster_parts(parts, KB, 0.5, "greedy", pp=pp)
    lazy_pp = PartsProblem(parts, KB)
    lazy = cluster_parts(parts, KB, 0.5, "greedy", distance_scale=full.scale, pp=lazy_pp)
    assert lazy.clusters == full.clusters == ((0, 1, 2), (3, 5), (4, 6), (7, 8), (9,))
    assert lazy.objective == pytest.approx(full.objective, rel=1e-12)
    assert lazy.n_decisions < 90                       # the full table alone needs 90 (45 pairs × 2 orders)
    assert any(v is None for v in lazy.table.ravel())


# --- the command --------------------------------------------------------------------------------

def cli(argv, capsys):
    """Run the command as lp.cli.main does: (exit code, stdout, stderr)."""
    p = argparse.ArgumentParser(prog="lp vss cluster")
    vss_cluster.add_arguments(p)
    args = p.parse_args([str(a) for a in argv])
    try:
        code = vss_cluster.run(args)
    except LpError as exc:
        print(f"lp: error: {error_message(exc)}", file=__import__("sys").stderr)
        code = exc.exit_code
    out = capsys.readouterr()
    return code, out.out, out.err


def test_command_outputs(tmp_path, capsys):
    js, ht = tmp_path / "c.json", tmp_path / "c.html"
    code, out, err = cli([FIG35_JSON, "--model", RECT_TOML, "--method", "greedy", "--w", "0.5",
                          "--json", js, "--html", ht], capsys)
    assert code == 0
    lines = out.splitlines()
    i = lines.index("compatibility (x compatible, . not, ? not decided):")
    row1 = lines[i + 2].split()
    assert row1 == ["1", "x", "x", ".", "x", ".", "x", ".", ".", "x"]          # Table 13's row 1
    assert "  1: {1,2,3}  model rectangle  associations 1:1 2:1 3:1  incompleteness 0.0000" in lines
    d = json.loads(js.read_text())
    assert [c["parts"] for c in d["clusters"]] == [["1", "2", "3"], ["4", "6"], ["5", "7"], ["8", "9"], ["10"]]
    assert d["compatibility"][0][1] is True and d["compatibility"][0][3] is False
    assert d["objective"] == pytest.approx(float(lines[-1].split("=")[1]), rel=1e-5)
    page = ht.read_text()
    assert "data:image/png;base64," in page and "{1,2,3}" in page
    assert f"wrote {js}" in err


def test_command_json_to_stdout(tmp_path, capsys):
    code, out, err = cli([FIG35_JSON, "--model", RECT_TOML, "--method", "exact", "--w", "1", "--json", "-"], capsys)
    assert code == 0
    d = json.loads(out)
    assert d["method"] == "exact" and "compatibility" in err


def _parts_file(tmp_path, text, name="p.json"):
    f = tmp_path / name
    f.write_text(text)
    return f


@pytest.mark.parametrize("make, extra, want", [
    (lambda t: _parts_file(t, "{not json"), [], "p.json: line 1: not JSON"),
    (lambda t: _parts_file(t, '{"parts": [{"edges": []}]}'), [], "p.json: parts[0]: missing key 'model'"),
    (lambda t: _parts_file(t, FIG35_JSON.read_text().replace('"rectangle"', '"rectangel"', 1)), [],
     "p.json: parts[0].model: unknown model type 'rectangel'; did you mean 'rectangle'?"),
    (lambda t: _parts_file(t, FIG35_JSON.read_text().replace('"edge": 3', '"edge": 5', 1)), [],
     "p.json: parts[0].edges[0].edge: edge 5 is not an edge of rectangle (1..4)"),
    (lambda t: _parts_file(t, FIG35_JSON.read_text().replace('"vertex": 4', '"vertex": 9', 1)), [],
     "p.json: parts[0].vertices[0].vertex: vertex 9 is not a vertex of rectangle (1..4)"),
    (lambda t: FIG35_JSON, ["--method", "greed"], "--method: unknown method 'greed'; did you mean 'greedy'?"),
    (lambda t: FIG35_JSON, ["--w", "1.5"], "--w: must be a number in [0, 1], not 1.5"),
    (lambda t: FIG35_JSON, ["--distance-scale", "-3"], "--distance-scale: must be a length > 0 mm"),
    (lambda t: _parts_file(t, '{"parts": []}'), [], "p.json: parts: is empty"),
])
def test_command_bad_input(tmp_path, capsys, make, extra, want):
    code, out, err = cli([make(tmp_path), "--model", RECT_TOML, *extra], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and want in err, err
    assert "Traceback" not in err


def test_command_bad_model_file(tmp_path, capsys):
    bad = _parts_file(tmp_path, "x", name="kb.txt")
    code, _, err = cli([FIG35_JSON, "--model", bad], capsys)
    assert code == 2 and "kb.txt: unknown knowledge-base extension '.txt'" in err
    # model.opc holds no rectangle: the parts file and the known types are named
    code, _, err = cli([FIG35_JSON, "--model", ROOT / "fixtures" / "vss" / "model.opc"], capsys)
    assert code == 2 and "fig35_parts.json: parts[0].model: unknown model type 'rectangle' (known: t-stiffener" in err


def test_cluster_parts_bad_method_and_w():
    with pytest.raises(InputError, match="did you mean 'exact'"):
        cluster_parts(fig35_parts(), KB, 0.5, "exakt")
    with pytest.raises(InputError, match="w: must be a number in"):
        cluster_parts(fig35_parts(), KB, 2.0, "greedy")


def test_pairwise_compatible_triple_that_does_not_merge():
    # 1 = A's bottom-left corner, 2 = A's top-right corner (A = x 0..90, y 20..100), 3 = a right
    # segment at x = 40: 1 ~ 3 (a narrower rectangle), 2 ~ 3 (3 read as a left side under the 180°
    # association: x 40..90), 1 ~ 2 (A), but the three make no rectangle
    s = 50.0

    def P(x, y):
        return np.array([x * s, y * s, 0.0])
    from lp.vss.parts import PartEdge
    parts = [ObjectPart("rectangle", (PartEdge(1, P(0, 20), P(27, 20)), PartEdge(4, P(0, 60), P(0, 20))),
                        (PartVertex(1, P(0, 20)),), name="1"),
             ObjectPart("rectangle", (PartEdge(2, P(90, 48), P(90, 100)), PartEdge(3, P(90, 100), P(55, 100))),
                        (PartVertex(3, P(90, 100)),), name="2"),
             ObjectPart("rectangle", (PartEdge(2, P(40, 38), P(40, 57)),), (), name="3")]
    pp = PartsProblem(parts, KB)
    assert pp.table().all()
    assert pp.merged((0, 1, 2)) is None and pp.incompleteness((0, 1, 2)) == 1.0
    assert pp.merged((0, 1)) is not None and pp.merged((1, 2))[1] == {1: 1, 2: 3}
    # Algorithm 2 with compare(M, p2): 3 (nearest) joins 1, then 2 fails against M{1,3}
    res = cluster_parts(parts, KB, 0.5, "greedy", pp=pp)
    assert res.cluster_labels() == [["1", "3"], ["2"]]
    # without compare(M, p2), pair tests alone would take all three
    prob = cl.make_problem(pp.table(), centres=pp.centres, incompleteness=pp.incompleteness)
    assert cl.greedy(prob) == ((0, 1, 2),)
    # the unmergeable cluster is not proper (joint): exact and exhaustive never take it (at w = 1 it
    # would tie with {1,2} + {3})
    assert (0, 1, 2) not in cluster_parts(parts, KB, 1.0, "exact", pp=pp).clusters
    assert (0, 1, 2) not in cluster_parts(parts, KB, 1.0, "exhaustive", pp=pp).clusters
    assert not cl.is_proper(pp.problem(), ((0, 1, 2),))


@pytest.mark.parametrize("seed", (0, 1, 2, 3, 5))
def test_exact_equals_exhaustive_with_joint(seed):
    # clustering's joint (added for the bridge): a random rule that refuses some clusters of 3+
    base = cl.random_problem(8, seed, p_confuse=0.6)
    bad = {c for c in cl.proper_clusters(base) if len(c) == 3 and (sum(c) + seed) % 3 == 0}
    assert bad

    def joint(c):
        return not any(set(b) <= set(c) for b in bad)
    prob = cl.make_problem(base.compatible, distance=base.distance, incompleteness=base.incompleteness_fn,
                           joint=joint)
    for w in (0.5, 1.0):
        px, ph = cl.exact(prob, w), cl.exhaustive(prob, w)
        assert cl.is_proper(prob, px) and cl.is_proper(prob, ph)
        assert cl.objective(prob, px, w) == pytest.approx(cl.objective(prob, ph, w), rel=1e-9, abs=1e-12)
        assert all(not any(set(b) <= set(c) for b in bad) for c in px)


def test_through_lp_cli_main_wired_temporarily(monkeypatch, capsys):
    import lp.cli as lpcli
    monkeypatch.setattr(lpcli, "COMMANDS", lpcli.COMMANDS + ("vss_cluster",))
    assert lpcli.main(["vss_cluster", str(FIG35_JSON), "--model", str(RECT_TOML)]) == 0
    assert "{1,2,3}" in capsys.readouterr().out
    assert lpcli.main(["vss_cluster", str(FIG35_JSON), "--model", str(RECT_TOML), "--method", "exakt"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "lp: error: <input>: --method: unknown method 'exakt'; did you mean 'exact'?"


def test_command_on_a_survey_scene_noise_free(tmp_path, capsys):
    """SCENE.toml in place of PARTS.json: GR per image gives the parts; noise-free, the exact
    clustering puts the images of each true object together and never mixes two objects."""
    root = Path(__file__).resolve().parent.parent
    js = tmp_path / "c.json"
    code, out, err = cli([root / "fixtures" / "vss" / "survey.toml", "--model", root / "fixtures" / "vss" / "model.opc",
                          "--method", "exact", "--w", "0.9", "--noise-free", "--json", js], capsys)
    assert code == 0, err
    clusters = json.loads(js.read_text())["clusters"]
    names = [c["parts"] for c in clusters]
    assert all(len({n.split("@")[0] for n in c}) == 1 for c in names)   # no cluster mixes two objects
    assert sum(len(c) for c in names) >= 15                           # parts of the 20 images reconstructed
    code, _, err = cli([root / "fixtures" / "vss" / "survey.toml", "--model", root / "fixtures" / "vss" / "model.opc",
                        "--seed", "-1"], capsys)
    assert code == 2 and err.count("\n") == 1 and "--seed" in err
