"""Object-part compatibility (seed 000 §4): lateral and vertex distances on constructed edges, each
kind of contradiction, the worked example of §4.5 (Tables 11-12 as rebuilt), a t-stiffener seen
from two cameras, the parts JSON reader. Deterministic: no noise draws."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from lp.errors import InputError
from lp.vss.compatibility import (OPCOptions, associations, compatible, insert, lateral_distance, merge_extents,
                                  relabel, render_model_data, vertex_within_extent)
from lp.vss.engine import WorldFact, reconstruct
from lp.vss.models_toml import read_models_toml
from lp.vss.polyhedron import check_model
from lp.vss.parts import ObjectPart, PartEdge, PartVertex, parts_from_dict, parts_to_dict, read_parts, write_parts

from vss_cases import C_T_STIFFENER, T_STIFFENER_TRUE, planes_from_truth

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "vss_parts"

KB = read_models_toml(ROOT / "fixtures" / "vss" / "rectangle.toml")
ROT = ((1, 2, 3, 4), (4, 1, 2, 3), (3, 4, 1, 2), (2, 3, 4, 1))


def rectangle(mirrored=False, perms=True):
    """The rectangle of §4.5 (fixtures/vss/rectangle.toml); ``mirrored``: with the 8 associations
    (the fixture's "rectangle-mirrored", named "rectangle" here so that the parts' type matches);
    ``perms=False``: without its tables (the identity only)."""
    m = dataclasses.replace(KB["rectangle-mirrored"], name="rectangle") if mirrored else KB["rectangle"]
    return m if perms else dataclasses.replace(m, edge_perms=(), vertex_perms=())


def test_rectangle_fixture():
    for name in KB.names():
        check_model(KB[name])          # the design maps onto itself under every row
    m = KB["rectangle"]
    assert m.edge_vertices == ((1, 2), (2, 3), (3, 4), (4, 1)) and m.set_parameters == ()
    assert m.edge_perms == ROT == m.vertex_perms                       # Table 8
    assert KB["rectangle-mirrored"].edge_perms[:4] == ROT and len(KB["rectangle-mirrored"].edge_perms) == 8
    assert {(r.kind, r.args) for r in m.relations} == {("parallel", (1, 3)), ("parallel", (2, 4)),
                                                       ("perpendicular", (1, 4))}


def P(*x):
    return np.array(x, float)


# --- geometry --------------------------------------------------------------------------------------

@pytest.mark.parametrize("i, j, want", [
    ((P(0, 0, 0), P(10, 0, 0)), (P(2, 3, 0), P(8, 3, 0)), 3.0),                    # parallel, offset 3
    ((P(0, 0, 0), P(10, 0, 0)), (P(0, 1, 0), P(10, 3, 0)), 3.0),                    # skew: far pair (0,0)-(10,3)
    ((P(0, 0, 0), P(10, 0, 0)), (P(5, 0, 0), P(15, 0, 0)), 0.0),                    # overlapping, collinear
    ((P(0, 0, 0), P(1, 0, 0)), (P(5, 1, 0), P(6, 1, 0)), 1.0),                      # disjoint, offset 1
    ((P(0, 0, 0), P(1, 0, 0)), (P(5, 0, 0), P(6, 0, 0)), 0.0),                      # disjoint, collinear
    ((P(1, 2, 3), P(4, 6, 3)), (P(1, 2, 3), P(4, 6, 3)), 0.0),                      # identical
    ((P(1, 2, 3), P(4, 6, 3)), (P(4, 6, 3), P(1, 2, 3)), 0.0),                      # identical, reversed
    ((P(0, 0, 0), P(10, 0, 0)), (P(0, 0, 4), P(10, 0, 7)), 7.0),                    # skew out of plane
])
def test_lateral_distance_hand_values(i, j, want):
    assert lateral_distance(*i, *j) == pytest.approx(want, abs=1e-12)
    assert lateral_distance(*j, *i) == pytest.approx(want, abs=1e-12)


def test_lateral_distance_skew_second_term():
    # far pair (0,0)-(10,3): |u_i x c| = 3, |u_j x c| = |10*3 - 2*10| / sqrt(104): the max is 3
    c = P(-10, -3, 0)
    uj = P(10, 2, 0) / math.sqrt(104)
    assert np.linalg.norm(np.cross(uj, c)) == pytest.approx(10 / math.sqrt(104))


def test_merge_extents_keeps_farthest_points():
    a, b = merge_extents(P(0, 0, 0), P(3, 0, 0), P(2, 0, 0), P(7, 0, 0))
    assert {tuple(a), tuple(b)} == {(0, 0, 0), (7, 0, 0)}
    a, b = merge_extents(P(0, 0, 0), P(10, 0, 0), P(2, 0, 0), P(8, 0, 0))      # nested: the outer one
    assert {tuple(a), tuple(b)} == {(0, 0, 0), (10, 0, 0)}


def test_vertex_within_extent():
    p1, p2 = P(0, 0, 0), P(100, 0, 0)
    assert vertex_within_extent(P(50, 0, 0), p1, p2, 10, 5) == pytest.approx(50)
    assert vertex_within_extent(P(5, 0, 0), p1, p2, 10, 5) is None          # within d_margin of an end
    assert vertex_within_extent(P(0, 0, 0), p1, p2, 10, 5) is None          # at the end
    assert vertex_within_extent(P(50, 20, 0), p1, p2, 10, 5) is None        # off the line
    assert vertex_within_extent(P(150, 0, 0), p1, p2, 10, 5) is None        # beyond the end


# --- associations ----------------------------------------------------------------------------------

def test_table8_associations():
    rows = associations(rectangle())
    assert len(rows) == 4 and len(associations(rectangle(mirrored=True))) == 8
    assert rows[1].edges == (4, 1, 2, 3) and rows[1].vertices == (4, 1, 2, 3)      # Table 8 row 2
    assert len(associations(rectangle(perms=False))) == 1


def test_relabel_minus_one_not_applicable():
    m = dataclasses.replace(rectangle(), edge_perms=((1, 2, 3, 4), (-1, 1, 2, 3)), vertex_perms=ROT[:2])
    assert associations(m)[1].edges == (-1, 1, 2, 3)
    part = ObjectPart("rectangle", (PartEdge(1, P(0, 0, 0), P(1, 0, 0)),))
    assert isinstance(relabel(part, associations(m)[1]), str)
    d = compatible(m, part, part, stop_at_first=False)
    assert d.attempts[1].contradiction.kind == "not-applicable"


def test_bad_permutation_table():
    m = dataclasses.replace(rectangle(), vertex_perms=ROT[:2])
    with pytest.raises(InputError, match="edge permutations"):
        associations(m)


# --- contradictions --------------------------------------------------------------------------------

def L(e, a, b, name=None):
    return PartEdge(e, P(*a), P(*b), name)


def part(*elements):
    return ObjectPart("rectangle", tuple(x for x in elements if isinstance(x, PartEdge)),
                      tuple(x for x in elements if isinstance(x, PartVertex)))


A1 = part(L(1, (0, 0, 0), (3000, 0, 0)), PartVertex(1, P(0, 0, 0)))
IDENT = rectangle(perms=False)


def kind_of(model, a, b, **kw):
    d = compatible(model, a, b, **kw)
    assert not d.compatible
    return d.attempts[0].contradiction


def test_contradiction_lateral_distance():
    c = kind_of(IDENT, A1, part(L(1, (1000, 40, 0), (2000, 40, 0))))
    assert c.kind == "lateral-distance" and c.value == pytest.approx(40)
    assert compatible(IDENT, A1, part(L(1, (1000, 20, 0), (2000, 20, 0)))).compatible


def test_contradiction_vertex_distance():
    c = kind_of(IDENT, A1, part(PartVertex(1, P(0, 35, 0))))
    assert c.kind == "vertex-distance" and c.value == pytest.approx(35) and c.element == "V1"
    assert compatible(IDENT, A1, part(PartVertex(1, P(0, 25, 0)))).compatible


def test_contradiction_direction():
    t = math.tan(math.radians(3))
    c = kind_of(IDENT, A1, part(L(1, (0, 0, 0), (1000, 1000 * t, 0))))
    assert c.kind == "direction" and c.value == pytest.approx(3)


def test_contradiction_vertex_within_edge():
    # B's V2 at x = -1500 on E1's line puts V1 (0, 0, 0) 1500 mm inside E1's known extent
    c = kind_of(IDENT, A1, part(PartVertex(2, P(-1500, 0, 0))))
    assert c.kind == "vertex-within-edge" and c.element == "V1" and c.value == pytest.approx(1500)
    assert compatible(IDENT, A1, part(PartVertex(2, P(6000, 0, 0)))).compatible


def test_contradiction_relation_violated():
    # A knows E1 only; B gives E4 5 deg off perpendicular: E4's direction is not known after A,
    # so step 2 passes and check-perpendicular (E1, E4) fails in step 3
    s, co = math.sin(math.radians(5)), math.cos(math.radians(5))
    a = part(L(1, (0, 0, 0), (3000, 0, 0)))
    c = kind_of(IDENT, a, part(L(4, (0, 100, 0), (2000 * s, 100 + 2000 * co, 0))))
    assert c.kind == "relation" and c.gr.rule == "check-perpendicular" and c.value == pytest.approx(5)


def test_contradiction_rule_lines_do_not_meet():
    # E1 and E4 meet at V1 by the structure, but B's E4 passes 100 mm above E1 (R1's gap)
    a = part(L(1, (0, 0, 0), (3000, 0, 0)))
    c = kind_of(IDENT, a, part(L(4, (0, 100, 100), (0, 2000, 100))))
    assert c.kind == "rule" and c.gr.rule == "R1" and c.value == pytest.approx(100)


def test_part_contradicting_the_model_alone():
    # A's E1 and E3 are 10 deg from parallel: A fits with nothing, every attempt says why
    t = math.tan(math.radians(10))
    a = part(L(1, (0, 0, 0), (3000, 0, 0)), L(3, (0, 4000, 0), (3000, 4000 + 3000 * t, 0)))
    data, c = insert(rectangle(), a)
    assert c is not None and c.kind == "relation"
    d = compatible(rectangle(), a, A1)
    assert not d.compatible and len(d.attempts) == 4 and all(x.contradiction.message == c.message for x in d.attempts)
    d = compatible(rectangle(), a, A1, data_a=data)
    assert not d.compatible and all(x.contradiction is c for x in d.attempts)


def test_data_a_reused_gives_the_same_decision():
    data, _ = insert(rectangle(), A1)
    b = part(L(1, (2000, 5, 0), (5000, 5, 0)))
    d1, d2 = compatible(rectangle(), A1, b), compatible(rectangle(), A1, b, data_a=data)
    assert d1.compatible and d2.compatible and d1.association.index == d2.association.index == 1
    lo, hi = d1.data.extents[1]
    assert {tuple(lo), tuple(hi)} == {(0, 0, 0), (5000, 5, 0)}      # the merged extent: the far points


def test_part_of_other_type_or_element():
    with pytest.raises(InputError, match="not 'rectangle'"):
        compatible(IDENT, A1, ObjectPart("cube", (), (PartVertex(1, P(0, 0, 0)),)))
    with pytest.raises(InputError, match="edge 5"):
        compatible(IDENT, A1, part(L(5, (0, 0, 0), (1, 0, 0))))


# --- §4.5 ------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def ops():
    return {p.name: p for p in read_parts(DATA / "section45.json")}


def names(assoc, *parts):
    out = {}
    for p in parts:
        for e in p.edges:
            out[("E", assoc.edges[e.edge - 1] if assoc else e.edge)] = f"{p.name} {e.name}"
        for v in p.vertices:
            out[("V", assoc.vertices[v.vertex - 1] if assoc else v.vertex)] = f"{p.name} {v.name}"
    return out


def section45_tables(ops):
    m = rectangle()
    d1, c = insert(m, ops["OP1"])
    d3 = compatible(m, ops["OP1"], ops["OP3"])
    t11 = render_model_data(d1, m, names(None, ops["OP1"]))
    t12 = render_model_data(d3.data, m, {**names(None, ops["OP1"]), **names(d3.association, ops["OP3"])})
    return d1, c, d3, t11, t12


@pytest.mark.parametrize("mirrored", [False, True])
def test_section45_decisions(ops, mirrored):
    m = rectangle(mirrored)
    n = 8 if mirrored else 4
    d2 = compatible(m, ops["OP1"], ops["OP2"])
    assert not d2.compatible and len(d2.attempts) == n
    assert d2.attempts[3].contradiction.kind == "direction" and d2.attempts[3].contradiction.element == "E2"  # e7 is not E2
    d4 = compatible(m, ops["OP1"], ops["OP4"])
    assert not d4.compatible and len(d4.attempts) == n
    c = d4.attempts[2].contradiction                 # e10 -> E3, e11 -> E2: V1 in the middle of E1
    assert c.kind == "vertex-within-edge" and c.element == "V1" and "edge 1" in c.message
    d3 = compatible(m, ops["OP1"], ops["OP3"], stop_at_first=False)
    assert d3.compatible and d3.association.index == 3
    assert [a.contradiction is None for a in d3.attempts] == [i == 2 for i in range(n)]
    a = d3.association
    assert a.edges[1 - 1] == 3 and a.edges[4 - 1] == 2 and a.vertices[1 - 1] == 3   # e9->E3, e8->E2, v7->V3


def test_section45_tables_11_12(ops):
    d1, c, d3, t11, t12 = section45_tables(ops)
    assert c is None
    # after OP1: E2 and E3 get their directions from parallel(E2, E4) and parallel(E1, E3)
    assert np.allclose(abs(d1.edges[3].direction), [1, 0, 0]) and np.allclose(abs(d1.edges[2].direction), [0, 1, 0])
    assert d1.edges[2].extent is None and not d1.edges[2].complete
    # after OP1 + OP3: V2 and V4 deduced (Table 12)
    assert d3.data.given_vertices == {1, 3}
    assert np.allclose(d3.data.vertices[2], [6000, 0, 0], atol=1e-9)
    assert np.allclose(d3.data.vertices[4], [0, 4000, 0], atol=1e-9)
    doc = (ROOT / "docs" / "vss.md").read_text()
    assert t11 in doc and t12 in doc


# --- t-stiffener from two cameras ------------------------------------------------------------------

TS = read_models_toml(ROOT / "fixtures" / "vss" / "models.toml")["t-stiffener"]      # Table 1, two associations
C2 = np.array([5000.0, -2000.0, 4000.0])


@pytest.fixture(scope="module")
def ts_parts():
    r1 = reconstruct(TS, planes_from_truth(TS, T_STIFFENER_TRUE, C_T_STIFFENER, (1, 2, 3, 4, 5)))
    r2 = reconstruct(TS, planes_from_truth(TS, T_STIFFENER_TRUE, C2, (2, 3, 4, 5, 6, 7)))
    return ObjectPart.from_gr(r1, "t-stiffener", camera="c1"), ObjectPart.from_gr(r2, "t-stiffener", camera="c2")


def test_t_stiffener_from_gr(ts_parts):
    a, b = ts_parts
    assert [e.edge for e in a.edges] == [1, 2] and [v.vertex for v in a.vertices] == [1, 4, 5, 6]
    assert [v.vertex for v in b.vertices] == list(range(1, 9))
    for v in a.vertices + b.vertices:
        assert np.allclose(v.p, T_STIFFENER_TRUE[v.vertex - 1], atol=1e-6)


def test_t_stiffener_two_cameras(ts_parts):
    a, b = ts_parts
    d = compatible(TS, a, b)
    assert d.compatible and d.association.index == 1
    for v in range(1, 9):
        assert np.allclose(d.data.vertices[v], T_STIFFENER_TRUE[v - 1], atol=1e-6)
    # B labelled by the other symmetry: it fits under association 2, with the same object
    bm = relabel(b, associations(TS)[1])
    d = compatible(TS, a, bm)
    assert d.compatible and d.association.index == 2 and d.attempts[0].contradiction is not None
    for v in range(1, 9):
        assert np.allclose(d.data.vertices[v], T_STIFFENER_TRUE[v - 1], atol=1e-6)


def test_t_stiffener_shifted_500mm(ts_parts):
    a, b = ts_parts
    s = P(500, 0, 0)
    shifted = ObjectPart("t-stiffener", tuple(dataclasses.replace(e, p1=e.p1 + s, p2=e.p2 + s) for e in b.edges),
                         tuple(dataclasses.replace(v, p=v.p + s) for v in b.vertices))
    d = compatible(TS, a, shifted)
    assert not d.compatible and len(d.attempts) == 2
    assert all(t.contradiction.kind == "lateral-distance" for t in d.attempts)


# --- engine entry with world facts -----------------------------------------------------------------

def test_engine_world_facts():
    res = reconstruct(IDENT, facts=[WorldFact("point", 1, (0, 0, 0)), WorldFact("direction", 1, None, (2, 0, 0)),
                                    ("point", 4, (0, 0, 0), None), ("direction", 4, None, (0, 1, 0))])
    assert res.ok and np.allclose(res.vertices[1], 0) and res.facts[0].source.kind == "part"
    assert "world fact 0" in res.facts[0].source.describe()
    with pytest.raises(InputError, match="world fact 0"):
        reconstruct(IDENT, facts=[("vertex", 5, (0, 0, 0), None)])
    with pytest.raises(InputError, match="kind"):
        reconstruct(IDENT, facts=[("edge", 1, (0, 0, 0), None)])
    with pytest.raises(InputError, match="direction is zero"):
        reconstruct(IDENT, facts=[("direction", 1, None, (0, 0, 0))])


# --- parts JSON ------------------------------------------------------------------------------------

def test_parts_json_round_trip(tmp_path, ops):
    path = tmp_path / "p.json"
    write_parts(path, list(ops.values()))
    back = read_parts(path)
    assert parts_to_dict(back) == parts_to_dict(list(ops.values()))
    assert back[2].edge(1).name == "e9" and np.allclose(back[0].centre, 0)


@pytest.mark.parametrize("name, key, problem", [
    ("bad_coincident.json", "parts[0].edges[0]", "coincide"),
    ("bad_edge_number.json", "parts[0].edges[0].edge", "integer >= 1"),
    ("bad_point.json", "parts[0].vertices[0].p", "three numbers"),
    ("bad_nan.json", "parts[0].vertices[0].p", "finite"),
    ("bad_no_model.json", "parts[0]", "missing key 'model'"),
    ("bad_unknown_key.json", "parts[0]", "unknown key 'colour'"),
    ("bad_empty_part.json", "parts[0]", "no edges and no vertices"),
    ("bad_json.json", "line 2", "not JSON"),
    ("bad_duplicate.json", "parts[0].vertices[1].vertex", "given twice"),
])
def test_bad_parts_files(name, key, problem):
    with pytest.raises(InputError) as ei:
        read_parts(DATA / name)
    msg = str(ei.value)
    assert msg.startswith(str(DATA / name) + ": " + key + ": ") and problem in msg


def test_missing_parts_file(tmp_path):
    with pytest.raises(InputError, match="cannot be read"):
        read_parts(tmp_path / "none.json")
    with pytest.raises(InputError, match="parts: must be a list"):
        parts_from_dict({"parts": 3}, "x.json")
