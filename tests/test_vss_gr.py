"""Geometrical Reconstruction (lp.vss.facts, lp.vss.rules, lp.vss.engine): every rule on a
constructed case with a known answer, the contradictions, the §2.6 / Table 2 trace of the partly
visible t-stiffener, noise-free GR of Table 3's t-stiffener and cube, determinism. All
deterministic."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from lp.errors import InputError
from lp.vss import rules
from lp.vss.engine import Contradiction, GROptions, reconstruct, render_table2, trace_rows
from lp.vss.facts import INVALID, SPECIAL, VALID
from lp.vss.knowledge import ObjectModel, Relation, SetParameter
from vss_cases import (C_CUBE, C_T_STIFFENER, CUBE_MODEL, CUBE_TRUE, CUBE_VISIBLE, PAPER_STEPS, T_STIFFENER_MODEL,
                       T_STIFFENER_TRUE, T_STIFFENER_VISIBLE, Plane, paper_table2_rows, planes_from_truth)

TOL = 1e-9  # mm


# --- small constructed models --------------------------------------------------------------------

def _edge_line(e, p, d):
    return SetParameter(2, e, ((1, p[0]), (2, p[1]), (3, p[2]), (4, d[0]), (5, d[1]), (6, d[2])))


def _edge_dir(e, d):
    return SetParameter(2, e, ((4, d[0]), (5, d[1]), (6, d[2])))


def _edge_plane(e, p, v1, v2):
    return SetParameter(2, e, ((11, p[0]), (12, p[1]), (13, p[2]), (14, v1[0]), (15, v1[1]), (16, v1[2]),
                               (17, v2[0]), (18, v2[1]), (19, v2[2])))


def _vertex(v, p):
    return SetParameter(1, v, ((1, p[0]), (2, p[1]), (3, p[2])))


def _pair(set_parameters=(), relations=(), faces=((1, 2),), n_faces=1):
    """Two edges e1 = v1-v2, e2 = v2-v3 meeting at v2."""
    return ObjectModel(name="pair", type_nr=None, n_vertices=3, n_edges=2, n_faces=n_faces,
                       edge_vertices=((1, 2), (2, 3)), face_edges=faces if n_faces else (),
                       vertex_edges=((1,), (1, 2), (2,)), relations=tuple(relations),
                       set_parameters=tuple(set_parameters))


def _triple(set_parameters=(), relations=()):
    """Three edges from a common vertex v1: e1 = v1-v2, e2 = v1-v3, e3 = v1-v4."""
    return ObjectModel(name="triple", type_nr=None, n_vertices=4, n_edges=3, n_faces=0,
                       edge_vertices=((1, 2), (1, 3), (1, 4)), vertex_edges=((1, 2, 3), (1,), (2,), (3,)),
                       relations=tuple(relations), set_parameters=tuple(set_parameters))


def _steps(res, rule):
    return [s for s in res.trace if s.rule == rule]


def _same_line_dir(a, b):
    return abs(abs(float(np.dot(a, b))) - 1.0) < 1e-12


# --- the geometric kernels -----------------------------------------------------------------------

def test_intersect_lines_midpoint_of_shortest_connection():
    mid, gap = rules.intersect_lines((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (5.0, -3.0, 2.0), (0.0, 1.0, 0.0))
    assert np.allclose(mid, (5.0, 0.0, 1.0), atol=TOL) and gap == pytest.approx(2.0, abs=TOL)
    # oblique: the connection is perpendicular to both lines
    d1 = np.array([1.0, 2.0, 2.0]) / 3.0
    d2 = np.array([2.0, -1.0, 0.5]) / np.linalg.norm([2.0, -1.0, 0.5])
    p1, p2 = np.array([1.0, 1.0, 1.0]), np.array([-4.0, 7.0, 3.0])
    mid, gap = rules.intersect_lines(tuple(p1), tuple(d1), tuple(p2), tuple(d2))
    n = np.cross(d1, d2)
    assert gap == pytest.approx(abs(np.dot(p2 - p1, n)) / np.linalg.norm(n), abs=TOL)
    assert rules.intersect_lines((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (-1.0, 0.0, 0.0)) is None
    s = math.sin(math.radians(2.0))
    near = (math.cos(math.radians(1.0)), math.sin(math.radians(1.0)), 0.0)
    assert rules.intersect_lines((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), near, s) is None


def test_intersect_line_plane_and_planes():
    x = rules.intersect_line_plane((1.0, 2.0, 3.0), (0.0, 0.0, 1.0), (0.0, 0.0, 1.0), (7.0, 7.0, 10.0))
    assert np.allclose(x, (1.0, 2.0, 10.0), atol=TOL)
    assert rules.intersect_line_plane((1.0, 2.0, 3.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, 10.0)) is None
    p, d = rules.intersect_planes((1.0, 0.0, 0.0), (1.0, 5.0, 5.0), (0.0, 1.0, 0.0), (9.0, 2.0, -4.0))
    assert _same_line_dir(d, (0.0, 0.0, 1.0)) and np.allclose(p[:2], (1.0, 2.0), atol=TOL)
    n1 = np.array([1.0, 2.0, -1.0]) / math.sqrt(6.0)
    n2 = np.array([0.3, -1.0, 2.0]) / np.linalg.norm([0.3, -1.0, 2.0])
    c1, c2 = np.array([1000.0, -2000.0, 4000.0]), np.array([-3000.0, 250.0, 1000.0])
    p, d = rules.intersect_planes(tuple(n1), tuple(c1), tuple(n2), tuple(c2))
    assert abs(np.dot(n1, np.subtract(p, c1))) < TOL and abs(np.dot(n2, np.subtract(p, c2))) < TOL
    assert abs(np.dot(d, n1)) < 1e-15 and abs(np.dot(d, n2)) < 1e-15
    assert rules.intersect_planes((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 0.0, 5.0)) is None


def test_perpendicular_kernels_and_plane_of_lines():
    assert _same_line_dir(rules.perpendicular_to_both((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)), (0.0, 0.0, 1.0))
    assert rules.perpendicular_to_both((1.0, 0.0, 0.0), (-1.0, 0.0, 0.0)) is None
    # Fig. 14: L2 perpendicular to L1 = x and in the plane z = const -> y
    assert _same_line_dir(rules.perpendicular_in_plane((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)), (0.0, 1.0, 0.0))
    n, p, gap = rules.plane_of_lines((0.0, 0.0, 5.0), (1.0, 0.0, 0.0), (3.0, 0.0, 5.0), (0.0, 1.0, 0.0))
    assert _same_line_dir(n, (0.0, 0.0, 1.0)) and gap < TOL
    n, p, gap = rules.plane_of_lines((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 7.0), (1.0, 0.0, 0.0))
    assert _same_line_dir(n, (0.0, 1.0, 0.0)) and gap == 0.0
    assert rules.line_angle_deg((1.0, 0.0, 0.0), (-math.cos(0.1), math.sin(0.1), 0.0)) == pytest.approx(
        math.degrees(0.1), abs=1e-12)


# --- every rule through the engine on a constructed case ------------------------------------------

def test_rule_1_and_7_lines_meet_in_a_vertex():
    m = _pair([_edge_line(1, (0, 0, 0), (1, 0, 0)), _edge_line(2, (5, -3, 0), (0, 1, 0))], n_faces=0)
    res = reconstruct(m)
    assert res.ok
    assert len(_steps(res, "R7")) == 2
    (s,) = _steps(res, "R1")
    assert res.facts[s.output].element == 2 and {res.facts[i].kind for i in s.inputs} == {"line"}
    assert np.allclose(res.vertices[2], (5, 0, 0), atol=TOL)
    assert res.unknown.vertices == (1, 3)


def test_rule_1_parallel_lines_do_not_intersect():
    m = _pair([_edge_line(1, (0, 0, 0), (1, 0, 0)), _edge_line(2, (0, 3, 0), (-1, 0, 0))], n_faces=0)
    res = reconstruct(m)
    assert res.ok and not _steps(res, "R1") and 2 not in res.vertices
    assert res.unknown.vertices == (1, 2, 3)


def test_rule_2_line_meets_plane():
    m = _pair([_edge_line(1, (0, 0, 0), (1, 0, 0)), _edge_plane(2, (5, 9, 9), (0, 1, 0), (0, 0, 1))], n_faces=0)
    res = reconstruct(m)
    (s,) = _steps(res, "R2")
    assert np.allclose(res.vertices[2], (5, 0, 0), atol=TOL)
    assert sorted(res.facts[i].kind for i in s.inputs) == ["line", "plane"]


def test_rule_3_two_planes_give_the_line():
    m = _pair([_edge_plane(1, (0, 0, 0), (1, 0, 0), (0, 1, 0))], n_faces=0)          # z = 0
    img = [Plane(1, np.array([0.0, 2.0, 0.0]), np.array([-100.0, 30.0, 500.0]))]      # y = 30
    res = reconstruct(m, img)
    (s,) = _steps(res, "R3")
    e = res.edges[1]
    assert e.complete and _same_line_dir(e.direction, (1, 0, 0))
    assert abs(e.point[1] - 30.0) < TOL and abs(e.point[2]) < TOL
    assert res.facts[s.output].source.inputs == s.inputs


@pytest.mark.parametrize("mutual", [True, False])
def test_rule_4_perpendicular_to_two_directions(mutual):
    d2 = (0.0, math.cos(0.3), math.sin(0.3))
    m = _triple([_edge_dir(1, (1, 0, 0)), _edge_dir(2, d2)], [Relation("perpendicular", (1, 2, 3))])
    res = reconstruct(m, options=GROptions(perpendicular3_mutual=mutual))
    (s,) = _steps(res, "R4")
    assert res.facts[s.output].element == 3
    assert _same_line_dir(res.edges[3].direction, np.cross((1, 0, 0), d2))
    # the other argument orders: from 1 and 3 the mutual reading gives 2; the strict one cannot
    m2 = _triple([_edge_dir(1, (1, 0, 0)), _edge_dir(3, np.cross((1, 0, 0), d2))],
                 [Relation("perpendicular", (1, 2, 3))])
    res2 = reconstruct(m2, options=GROptions(perpendicular3_mutual=mutual))
    if mutual:
        assert _same_line_dir(res2.edges[2].direction, d2)
    else:
        assert res2.edges[2].direction is None and 2 in res2.unknown.directions


def test_rule_5_perpendicular_in_a_plane_both_orders():
    for a, b in ((1, 2), (2, 1)):
        m = _pair([_edge_dir(a, (1, 0, 0)), _edge_plane(b, (0, 0, 7), (1, 1, 0), (1, -1, 0))],
                  [Relation("perpendicular", (1, 2))], n_faces=0)
        res = reconstruct(m)
        (s,) = _steps(res, "R5")
        assert res.facts[s.output].element == b
        assert _same_line_dir(res.edges[b].direction, (0, 1, 0))


def test_rule_6_parallel_both_orders_and_rule_8_collinear():
    for a, b in ((1, 2), (2, 1)):
        d = (0.0, 0.6, 0.8)
        res = reconstruct(_pair([_edge_dir(a, d)], [Relation("parallel", (1, 2))], n_faces=0))
        (s,) = _steps(res, "R6")
        assert res.facts[s.output].element == b and _same_line_dir(res.edges[b].direction, d)
    m = ObjectModel(name="c", type_nr=None, n_vertices=4, n_edges=2, n_faces=0, edge_vertices=((1, 2), (3, 4)),
                    relations=(Relation("collinear", (1, 2)),),
                    set_parameters=(_edge_line(1, (1, 2, 3), (0, 0, 1)),))
    res = reconstruct(m)
    assert {res.facts[s.output].kind for s in _steps(res, "R8")} == {"direction", "line"}
    assert res.edges[2].complete and np.allclose(res.edges[2].point[:2], (1, 2), atol=TOL)


def test_rule_9_face_plane_and_face_edge():
    m = _pair([_edge_line(1, (0, 0, 4), (1, 0, 0)), _edge_line(2, (5, -3, 4), (0, 1, 0))])
    res = reconstruct(m)
    (s,) = _steps(res, "R9")
    n, p = res.faces[1]
    assert _same_line_dir(n, (0, 0, 1)) and abs(p[2] - 4) < TOL
    assert len(_steps(res, "face-edge")) == 2 and res.edges[1].planes == 1 and res.edges[2].planes == 1


def test_face_set_parameter_without_face_edges():
    m = _pair([SetParameter(3, 1, tuple((k, float(v)) for k, v in zip(range(1, 10), (0, 0, 5, 1, 0, 0, 0, 1, 0))))],
              faces=())
    res = reconstruct(m)
    assert res.ok and np.allclose(res.faces[1][1], (0, 0, 5)) and not _steps(res, "face-edge")


def test_insert_vertex_into_its_edges():
    res = reconstruct(_pair([_vertex(2, (1, 2, 3))], n_faces=0))
    ins = _steps(res, "insert")
    assert sorted(res.facts[s.output].element for s in ins) == [1, 2]
    assert all(np.allclose(res.facts[s.output].p, (1, 2, 3)) for s in ins)


# --- contradictions -------------------------------------------------------------------------------

def test_contradiction_vertex_within_an_edge():
    m = _pair([_vertex(1, (0, 0, 0)), _vertex(2, (100, 0, 0)), _vertex(3, (50, 0.5, 0))], n_faces=0)
    res = reconstruct(m)
    c = res.contradiction
    assert isinstance(c, Contradiction) and c.rule == "vertex-within-edge"
    ids = {res.facts[i].element for i in c.facts}
    assert ids == {1, 2, 3} and all(res.facts[i].kind == "vertex" for i in c.facts)
    assert c.value == pytest.approx(50.0, abs=0.01) and "vertex 3" in str(c) and "edge 1" in str(c)
    with pytest.raises(Contradiction):
        res.raise_for_contradiction()
    # near an end (within d_margin) it is not within the edge
    ok = reconstruct(_pair([_vertex(1, (0, 0, 0)), _vertex(2, (100, 0, 0)), _vertex(3, (95, 0, 0))], n_faces=0))
    assert ok.ok


def test_contradiction_parallel_edges_that_are_not():
    ang = math.radians(10.0)
    m = _pair([_edge_dir(1, (1, 0, 0)), _edge_dir(2, (math.cos(ang), math.sin(ang), 0))],
              [Relation("parallel", (1, 2))], n_faces=0)
    c = reconstruct(m).contradiction
    assert c.rule == "R6" and c.relation.kind == "parallel" and c.relation.args == (1, 2)
    assert c.value == pytest.approx(10.0, abs=1e-9) and c.threshold == 1.0
    assert set(c.facts) == {0, 1} and "parallel(1, 2)" in str(c)
    assert reconstruct(m, options=GROptions(angle_tol_deg=11.0)).ok


def test_contradiction_lines_that_should_meet_pass_50_mm_apart():
    m = _pair([_edge_line(1, (0, 0, 0), (1, 0, 0)), _edge_line(2, (5, -3, 50), (0, 1, 0))], n_faces=0)
    res = reconstruct(m)
    c = res.contradiction
    assert c.rule == "R1" and c.value == pytest.approx(50.0, abs=TOL) and c.threshold == 10.0
    assert sorted(res.facts[i].element for i in c.facts) == [1, 2]
    assert all(res.facts[i].kind == "line" for i in c.facts)
    loose = reconstruct(m, options=GROptions(meet_distance=60.0))
    assert loose.ok and np.allclose(loose.vertices[2], (5, 0, 25), atol=TOL)


def test_contradiction_distance_outside_its_bounds():
    m = _pair([_vertex(1, (0, 0, 0)), _vertex(2, (100, 0, 0))], [Relation("distance", (1, 2), 200.0, 800.0)],
              n_faces=0)
    c = reconstruct(m).contradiction
    assert c.rule == "check-distance" and c.relation.args == (1, 2) and c.value == pytest.approx(100.0)
    assert set(c.facts) == {0, 1}
    assert reconstruct(m, options=GROptions(distance_margin=100.0)).ok
    far = _pair([_vertex(1, (0, 0, 0)), _vertex(2, (900, 0, 0))], [Relation("distance", (1, 2), 200.0, 800.0)],
                n_faces=0)
    assert reconstruct(far).contradiction.value == pytest.approx(100.0)


def test_contradiction_perpendicular_violated():
    ang = math.radians(80.0)
    m = _pair([_edge_dir(1, (1, 0, 0)), _edge_dir(2, (math.cos(ang), math.sin(ang), 0))],
              [Relation("perpendicular", (1, 2))], n_faces=0)
    c = reconstruct(m).contradiction
    assert c.rule == "check-perpendicular" and c.value == pytest.approx(10.0, abs=1e-9)


def test_contradiction_t_stiffener_with_a_wrong_image_plane():
    """Edge 7's segment seen 100 mm short (its plane through the camera and the edge moved to
    x = 2900): vertex 2 = edge 5 ∩ that plane is 2900 mm from vertex 1, below distance(1, 2, 3000,
    15000)."""
    moved = T_STIFFENER_TRUE.copy()
    moved[[1, 2], 0] -= 100.0
    planes = planes_from_truth(T_STIFFENER_MODEL, T_STIFFENER_TRUE, C_T_STIFFENER, range(1, 7))
    planes += planes_from_truth(T_STIFFENER_MODEL, moved, C_T_STIFFENER, (7,))
    res = reconstruct(T_STIFFENER_MODEL, planes)
    c = res.contradiction
    assert c.rule == "check-distance" and c.relation.args == (1, 2) and c.value == pytest.approx(100.0, abs=1e-6)
    assert sorted(res.facts[i].element for i in c.facts) == [1, 2]
    assert np.allclose(res.vertices[2], (2900, 0, 0), atol=TOL)   # what was known when it stopped


# --- input errors ---------------------------------------------------------------------------------

def test_bad_inputs_raise_input_error():
    with pytest.raises(InputError, match="parameters 4-6"):
        reconstruct(_pair([SetParameter(2, 1, ((4, 0.0), (5, 1.0)), line=7)], n_faces=0))
    with pytest.raises(InputError, match="edge 3 out of"):
        reconstruct(_pair([_edge_dir(3, (1, 0, 0))], n_faces=0))
    with pytest.raises(InputError, match="parallel vectors"):
        reconstruct(_pair([_edge_plane(1, (0, 0, 0), (1, 0, 0), (2, 0, 0))], n_faces=0))
    with pytest.raises(InputError, match="interpretation plane 0"):
        reconstruct(_pair(n_faces=0), [Plane(9, np.array([0.0, 0, 1]), np.zeros(3))])
    with pytest.raises(InputError, match="normal is zero"):
        reconstruct(_pair(n_faces=0), [Plane(1, np.zeros(3), np.zeros(3))])
    with pytest.raises(InputError, match="relation parallel"):
        reconstruct(_pair(relations=[Relation("parallel", (1, 5))], n_faces=0))
    with pytest.raises(ValueError):
        GROptions(meet_distance=-1.0)


# --- the t-stiffener of §2.6 and Table 2 ----------------------------------------------------------

def _t_stiffener(visible=T_STIFFENER_VISIBLE):
    return reconstruct(T_STIFFENER_MODEL, planes_from_truth(T_STIFFENER_MODEL, T_STIFFENER_TRUE, C_T_STIFFENER,
                                                            visible))


def _match_paper_steps(res):
    """Map each of §2.6's steps (vss_cases.PAPER_STEPS) to the engine's facts: the same rule, the
    same derived fact, from premises that are the same facts (by kind, element and origin: the
    model, an image, or the fact matched to an earlier paper step). Returns {(kind, element): id}."""
    facts = res.facts
    origin = {}                   # fact id -> paper step or "model"/"image"
    found = {}
    for step, rule, derived, premises in PAPER_STEPS:
        for kind, el in derived:
            if rule in ("model", "image"):
                hits = [f.id for f in facts if f.kind == kind and f.element == el and f.source.kind == rule]
            else:
                hits = []
                for s in res.trace:
                    f = facts[s.output]
                    if s.rule != rule or f.kind != kind or f.element != el:
                        continue
                    got = sorted((facts[i].kind, facts[i].element, origin.get(i)) for i in s.inputs)
                    if got == sorted(premises):
                        hits.append(f.id)
            assert len(hits) == 1, (step, rule, kind, el, hits)
            origin[hits[0]] = rule if rule in ("model", "image") else step
            found[(kind, el, rule if rule in ("model", "image") else "derived")] = hits[0]
    return found, origin


def test_table2_trace_reproduces_the_ten_steps_as_a_partial_order():
    res = _t_stiffener()
    assert res.ok
    found, origin = _match_paper_steps(res)
    # the engine's order is a linear extension of the paper's dependency order: each matched fact
    # comes after the facts it was derived from (premises of earlier paper steps)
    pos = {s.output: k for k, s in enumerate(res.trace)}
    for s in res.trace:
        assert all(pos[i] < pos[s.output] for i in s.inputs)
    # ...but not the paper's narrative order: R4 derives edge 6's direction (step 7) as soon as
    # edge 5's line exists, before vertex 4 (step 5)
    assert pos[found[("direction", 6, "derived")]] < pos[found[("vertex", 4, "derived")]]
    # what the engine derives beyond the ten steps: the insertions of v1, v4, v5, v6 into their
    # other edges, the lines of edges 3 and 4, the two face planes and their edges' planes
    matched = set(found.values())
    extra = sorted((res.facts[s.output].kind, res.facts[s.output].element, s.rule) for s in res.trace
                   if s.output not in matched)
    assert extra == sorted([
        ("point", 5, "insert"), ("point", 1, "insert"), ("point", 2, "insert"), ("point", 3, "insert"),
        ("point", 2, "insert"), ("point", 4, "insert"), ("line", 3, "R7"), ("line", 4, "R3"),
        ("face", 1, "R9"), ("face", 2, "R9"),
        ("plane", 1, "face-edge"), ("plane", 5, "face-edge"), ("plane", 7, "face-edge"),
        ("plane", 2, "face-edge"), ("plane", 3, "face-edge"), ("plane", 4, "face-edge"),
        ("plane", 6, "face-edge")])
    # the far end stays unknown, as in the paper
    assert sorted(res.vertices) == [1, 4, 5, 6]
    assert res.unknown.vertices == (2, 3, 7, 8) and res.unknown.edges == (6, 7)
    for v, p in res.vertices.items():
        assert np.max(np.abs(p - T_STIFFENER_TRUE[v - 1])) < TOL


def test_table2_final_row_matches_the_paper_up_to_the_listed_extras():
    res = _t_stiffener()
    engine_last = trace_rows(res, 7)[-1][1]
    paper_last = paper_table2_rows()[-1][1]
    # the engine knows more: points on edges 3 and 4 (v5, v6 inserted), the face planes of every edge
    for e in range(1, 8):
        assert paper_last[e] <= engine_last[e]
    extra = {e: engine_last[e] - paper_last[e] for e in range(1, 8)}
    assert extra == {1: set(), 2: set(), 3: {"p"}, 4: {"p"}, 5: set(), 6: {"s"}, 7: {"s"}}
    text = render_table2(trace_rows(res, 7), 7)
    assert text.splitlines()[0].startswith("| step | e1 d p s |") and "R3(0, 7)" in text
    assert render_table2(paper_table2_rows(), 7).count("\n") == 12


def test_t_stiffener_eop_flags():
    res = _t_stiffener()
    ef = res.eop.edge_flags
    assert list(ef[4, 0:6]) == [VALID] * 6                    # edge 5: point 1 and direction
    assert list(ef[4, 6:10]) == [VALID] * 4                   # seen in the image
    assert list(ef[6, 0:3]) == [INVALID] * 3 and list(ef[6, 3:6]) == [VALID] * 3   # edge 7: direction only
    assert list(ef[6, 10:13]) == [SPECIAL] * 3 and list(ef[6, 13:19]) == [VALID] * 6  # ... in face 1's plane
    assert list(ef[6, 6:10]) == [INVALID] * 4                 # not seen
    assert list(ef[1, 10:13]) == [VALID] * 3                  # edge 2: a second point (v5 after v4)
    assert list(res.eop.vertex_flags[:, 0]) == [1, 0, 0, 1, 1, 1, 0, 0]
    assert np.allclose(res.eop.vertex_values[3], (0, 0, 1000), atol=TOL)
    assert list(res.eop.face_flags[:, 0]) == [1, 1]
    assert np.allclose(res.eop.edge_values[0, 3:6] ** 2, (0, 0, 1))
    e7 = res.edges[7]
    assert not e7.complete and e7.point is None and _same_line_dir(e7.direction, (0, 0, 1)) and e7.planes == 1


def test_t_stiffener_fully_visible_recovers_all_vertices():
    res = _t_stiffener(visible=range(1, 8))
    assert res.ok and sorted(res.vertices) == list(range(1, 9))
    err = max(np.max(np.abs(res.vertices[v] - T_STIFFENER_TRUE[v - 1])) for v in res.vertices)
    assert err < TOL
    assert res.unknown == type(res.unknown)((), (), (), ())


def test_cube_of_table_3_recovers_every_vertex():
    res = reconstruct(CUBE_MODEL, planes_from_truth(CUBE_MODEL, CUBE_TRUE, C_CUBE, CUBE_VISIBLE))
    assert res.ok
    # the seven visible vertices, and the hidden v8 (from two of the hidden edges 7, 8, 9, each
    # complete through its visible end vertex and its direction from the parallel relations)
    assert sorted(res.vertices) == list(range(1, 9))
    for v, p in res.vertices.items():
        assert np.max(np.abs(p - CUBE_TRUE[v - 1])) < TOL, v
    assert all(e.complete for e in res.edges.values()) and len(res.faces) == 6
    (s,) = [s for s in res.trace if res.facts[s.output].kind == "vertex" and res.facts[s.output].element == 8]
    assert s.rule == "R1" and {res.facts[i].element for i in s.inputs} < {7, 8, 9}
    assert all(res.facts[i].kind == "line" for i in s.inputs)


def test_determinism():
    planes = planes_from_truth(CUBE_MODEL, CUBE_TRUE, C_CUBE, CUBE_VISIBLE)
    a, b = reconstruct(CUBE_MODEL, planes), reconstruct(CUBE_MODEL, planes)
    assert a.trace == b.trace and a.facts == b.facts
    a, b = _t_stiffener(), _t_stiffener()
    assert a.trace == b.trace and a.facts == b.facts


# --- thresholds that follow the data (kσ tests of the propagated precision) -----------------------

def _noisy_cube(sigma=1.0, trial=0):
    from lp.experiments import breuers as B
    from lp.primitives.polyhedra import noisy_segments

    sc = B.make_scene("cube")
    e, q = noisy_segments(sc.segments, sigma, B.trial_rng(2024, "cube", sigma * sigma, trial))
    return B, sc, e, q


def test_false_alarm_probabilities_of_the_k_sigma_test():
    from lp.vss.precision import false_alarm_probability

    assert false_alarm_probability(5.0, 1) == pytest.approx(5.733e-7, rel=1e-3)
    assert false_alarm_probability(5.0, 2) == pytest.approx(math.exp(-12.5), rel=1e-12)
    assert false_alarm_probability(5.0, 3) == pytest.approx(1.54e-5, rel=1e-2)


def test_k_sigma_honest_input_passes_and_a_20_sigma_defect_is_caught():
    """The cube at σ = 1 px (a fixed draw): GR with the default kσ tests derives every vertex; with
    the old fixed tolerances (k_sigma=None) the same honest data stop on a contradiction. Each of
    the nine segments moved sideways by 20 σ (both endpoints) is a contradiction."""
    B, sc, e, q = _noisy_cube()
    honest = B.gr_reconstruct(sc, e, q, 1.0)
    assert honest.ok and sorted(honest.gr.vertices) == list(range(1, 9))
    assert not B.gr_reconstruct(sc, e, q, 1.0, GROptions(k_sigma=None)).gr.ok
    for j in range(len(e) // 2):
        moved = q.copy()
        t = q[2 * j + 1] - q[2 * j]
        moved[2 * j:2 * j + 2] += 20.0 * np.array([-t[1], t[0]]) / np.linalg.norm(t)
        res = B.gr_reconstruct(sc, e, moved, 1.0)
        c = res.gr.contradiction
        assert isinstance(c, Contradiction) and "sigma" in str(c), (int(e[2 * j]) + 1, res.problem)
        assert c.value > c.threshold > 0


def test_first_order_sensitivities_match_the_rule_chain():
    """The sensitivity of every derived vertex (lp.vss.precision) against re-running GR on planes
    moved along one noise component: agreement to 1e-3 of the largest entry."""
    from lp.vss.precision import Precision

    B, sc, e, q = _noisy_cube(0.7)
    rec = B.gr_reconstruct(sc, e, q, 0.7)
    assert rec.ok
    opt = GROptions()
    P = Precision(rec.gr.base, [pl.cov for pl in rec.planes], opt.k_sigma, opt.floor_mm, opt.floor_rad, opt.sin_min)
    facts = {v: rec.gr.base.vertex[v] for v in rec.gr.vertices}
    S = {v: P.sensitivity(f)[:3] for v, f in facts.items()}
    h = 1e-4
    for col in (0, 5, P.n_z - 1):
        moved = []
        for k, pl in enumerate(rec.planes):
            c0, L = P._blocks[k]
            z = np.zeros(L.shape[1])
            if c0 <= col < c0 + L.shape[1]:
                z[col - c0] = h
            dn = L @ z
            n = pl.normal + dn[:3]
            moved.append(SimpleNamespace(edge=pl.edge, normal=n / np.linalg.norm(n), point=pl.point, cov=pl.cov))
        res = reconstruct(B.KB_MODELS["cube"], moved)      # the same decisions: the same chain
        assert res.ok and [(s.rule, s.inputs) for s in res.trace] == [(s.rule, s.inputs) for s in rec.gr.trace]
        for v in facts:
            fd = (res.vertices[v] - rec.gr.vertices[v]) / h
            scale = max(np.abs(S[v]).max(), 1e-9)
            assert np.abs(fd - S[v][:, col]).max() <= 1e-3 * scale + 1e-6, (v, col)



def _central_jacobian(fn, vals, i, h=1e-6):
    """Central differences of fn (tuple-valued, on (kind, p, d) values) in input i's (p, d)."""
    cols = []
    y0 = np.asarray(fn(vals), float)
    for r in range(6):
        kind, p, d = vals[i]
        if (p if r < 3 else d) is None:
            cols.append(np.zeros_like(y0))
            continue
        ys = []
        for sgn in (1.0, -1.0):
            v = list(vals)
            base = list(p if r < 3 else d)
            step = h * max(1.0, abs(base[r % 3]))
            base[r % 3] += sgn * step
            v[i] = (kind, tuple(base), d) if r < 3 else (kind, p, tuple(base))
            ys.append(np.asarray(fn(v), float))
        cols.append((ys[0] - ys[1]) / (2.0 * step))
    return np.array(cols).T


def test_analytic_kernel_and_discrepancy_jacobians_match_central_differences():
    """lp.vss.precision's analytic Jacobians (kernel_jacobian, and those of the discrepancy
    functions) against central differences of replay / the discrepancy on random non-degenerate
    geometry (fixed seed; coordinates ~100 mm): agreement to 1e-6 (the differences' own error is
    ~1e-8 here)."""
    from lp.vss import precision as P
    from lp.vss.facts import DIRECTION, FACE, LINE, PLANE, POINT, VERTEX

    rng = np.random.default_rng(18)

    def pt():
        return tuple(rng.normal(size=3) * 100.0)

    def un():
        v = rng.normal(size=3)
        return tuple(v / np.linalg.norm(v))

    cases = [("R1", VERTEX, [(LINE, pt(), un()), (LINE, pt(), un())], 0.0),
             ("R2", VERTEX, [(LINE, pt(), un()), (PLANE, pt(), un())], 0.0),
             ("R2", VERTEX, [(PLANE, pt(), un()), (LINE, pt(), un())], 0.0),
             ("R3", LINE, [(PLANE, pt(), un()), (PLANE, pt(), un())], 0.0),
             ("R4", DIRECTION, [(LINE, pt(), un()), (DIRECTION, None, un())], 0.0),
             ("R5", DIRECTION, [(PLANE, pt(), un()), (LINE, pt(), un())], 0.0),
             ("R5", DIRECTION, [(DIRECTION, None, un()), (PLANE, pt(), un())], 0.0),
             ("R6", DIRECTION, [(DIRECTION, None, un())], 0.0), ("R6", LINE, [(LINE, pt(), un())], 0.0),
             ("R8", LINE, [(LINE, pt(), un())], 0.0),
             ("R7", LINE, [(POINT, pt(), None), (DIRECTION, None, un())], 0.0),
             ("R7", LINE, [(LINE, pt(), un()), (POINT, pt(), None)], 0.0),
             ("R9", FACE, [(LINE, pt(), un()), (LINE, pt(), un())], 0.0),
             ("R9", FACE, [(LINE, pt(), un()), (LINE, pt(), un())], 2.0),      # the parallel branch
             ("insert", POINT, [(VERTEX, pt(), None)], 0.0), ("face-edge", PLANE, [(FACE, pt(), un())], 0.0)]
    for rule, kind, vals, sin_min in cases:
        for d_ref in (un(), None):
            def fn(v, rule=rule, kind=kind, d_ref=d_ref, sin_min=sin_min):
                p, d = P.replay(rule, kind, v, None, d_ref, sin_min)
                return (p or (0.0, 0.0, 0.0)) + (d or (0.0, 0.0, 0.0))

            G = P.kernel_jacobian(rule, kind, vals, d_ref, sin_min)
            assert G is not None and len(G) == len(vals), rule
            for i in range(len(vals)):
                fd = _central_jacobian(fn, vals, i)
                assert np.abs(G[i] - fd).max() <= 1e-6, (rule, i, np.abs(G[i] - fd).max())
    for g in (P.direction_gap, P.point_line_gap, P.point_gap, P.point_plane_gap, P.line_line_gap, P.cos_between,
              P.sine_between):
        for _ in range(3):
            vals = [(LINE, pt(), un()), (LINE, pt(), un())]
            G = P.discrepancy_jacobian(g, vals)
            for i in range(2):
                fd = _central_jacobian(g, vals, i)
                assert np.abs(G[i] - fd).max() <= 1e-6, (g.__name__, i)


def test_screened_k_sigma_tests_decide_as_the_exact_ones():
    """Precision.exceeds' shortcuts (the floor screen, the bound before the eigen-decomposition)
    give the same decision as the exact m (limit=0), and a screened m is an upper bound of the
    exact one, on every pair of same-kind facts of a noisy cube's GR (σ = 1 px; deterministic)."""
    from lp.vss.precision import Precision

    B, sc, e, q = _noisy_cube(1.0)
    rec = B.gr_reconstruct(sc, e, q, 1.0)
    opt = GROptions()
    tests = [(Precision.point_gap, "vertex", opt.floor_mm), (Precision.direction_gap, "direction", opt.floor_rad),
             (Precision.point_line_gap, "line", opt.floor_mm)]
    n = 0
    for g, kind, floor in tests:
        facts = [f for f in rec.gr.facts if f.kind == kind]
        for a in facts:
            for b in facts:
                if a.id == b.id:
                    continue
                P1 = Precision(rec.gr.base, [pl.cov for pl in rec.planes], opt.k_sigma, floor, floor)
                P2 = Precision(rec.gr.base, [pl.cov for pl in rec.planes], opt.k_sigma, floor, floor)
                for limit in (opt.k_sigma, 1.0):
                    fast = P1.exceeds(g, (a, b), floor, limit)
                    exact = P2.exceeds(g, (a, b), floor, 0.0)
                    assert (fast[1] > limit) == (exact[1] > limit)
                    assert fast[1] >= exact[1] * (1 - 1e-12)
                    n += 1
    assert n > 100


def test_noise_free_gr_with_covariances_recovers_table_3_to_round_off():
    """Exact segments through the whole pipeline (planes with covariance: the kσ tests at their
    floors) give Table 3's objects to 1e-9 mm, with σ = 1 px and σ = 0."""
    from lp.experiments import breuers as B
    from lp.primitives.polyhedra import noisy_segments

    for obj in ("cube", "t-stiffener", "strut"):
        sc = B.make_scene(obj)
        e, q = noisy_segments(sc.segments, 0.0, None)
        V = sc.poly.vertices(sc.truth)
        for sigma in (1.0, 0.0):
            rec = B.gr_reconstruct(sc, e, q, sigma)
            assert rec.ok, (obj, rec.problem)
            assert max(np.abs(p - V[v - 1]).max() for v, p in rec.gr.vertices.items()) < TOL, obj
            assert np.abs(sc.poly.vertices(rec.start.value) - V).max() < TOL, obj


def test_gr_succeeds_on_noisy_table_3_4_data():
    """Deterministic draws (the reproduction's seed, trials 0-2 of every variance): GR gives a start
    on every one, for the three objects."""
    from lp.experiments import breuers as B
    from lp.primitives.polyhedra import noisy_segments

    for obj in ("cube", "t-stiffener", "strut"):
        sc = B.make_scene(obj)
        for var in B.VARIANCES:
            for k in range(3):
                s = math.sqrt(var)
                e, q = noisy_segments(sc.segments, s, B.trial_rng(2024, obj, var, k))
                rec = B.gr_reconstruct(sc, e, q, s)
                assert rec.ok, (obj, var, k, rec.problem)


def test_dispatch_table_drops_only_rules_without_partners():
    """lp.vss.rules.dispatch_table (the per-model rule table of the engine): the cube has no
    collinear relation, so R8 is dropped everywhere; edge 1 is in no perpendicular relation, so R4,
    R5 and check-perpendicular are dropped for it and kept for edge 12 of perpendicular(12, 4, 3);
    every other rule stays, in DISPATCH order; the t-stiffener's vertex 1 keeps check-distance
    (distance(1, 2, ...)), vertex 3 loses it."""
    table = rules.dispatch_table(rules.Topology(CUBE_MODEL))
    perp = {rules.rule_4, rules.rule_5, rules.check_perpendicular}
    for kind in (rules.DIRECTION, rules.LINE):
        assert table[kind][12] == tuple(r for r in rules.DISPATCH[kind] if r is not rules.rule_8)
        assert table[kind][1] == tuple(r for r in rules.DISPATCH[kind] if r not in perp and r is not rules.rule_8)
    assert table[rules.PLANE][1] == tuple(r for r in rules.DISPATCH[rules.PLANE] if r is not rules.rule_5)
    assert len(table[rules.VERTEX]) == CUBE_MODEL.n_vertices + 1 and len(table[rules.FACE]) == CUBE_MODEL.n_faces + 1
    ts = rules.dispatch_table(rules.Topology(T_STIFFENER_MODEL))
    assert rules.check_distance in ts[rules.VERTEX][1] and rules.check_distance not in ts[rules.VERTEX][3]


def test_model_preparation_is_kept_per_model_and_not_for_a_malformed_one():
    """The engine checks and indexes a model once per model object: a second GR on the same model,
    and GR on an equal copy, give the same trace and vertices; a malformed model raises every time."""
    import dataclasses

    planes = planes_from_truth(CUBE_MODEL, CUBE_TRUE, C_CUBE, CUBE_VISIBLE)
    first = reconstruct(CUBE_MODEL, planes)
    for model in (CUBE_MODEL, dataclasses.replace(CUBE_MODEL)):
        again = reconstruct(model, planes)
        assert [(s.rule, s.inputs) for s in again.trace] == [(s.rule, s.inputs) for s in first.trace]
        assert all(np.array_equal(again.vertices[v], first.vertices[v]) for v in first.vertices)
    bad = dataclasses.replace(CUBE_MODEL, edge_vertices=CUBE_MODEL.edge_vertices[:-1])
    for _ in range(2):
        with pytest.raises(InputError, match="edge-vertex-relation"):
            reconstruct(bad, planes)


def test_noise_blocks_are_computed_only_when_a_sensitivity_needs_them(monkeypatch):
    """lp.vss.precision.Precision computes the planes' noise blocks (an eigen-decomposition per plane)
    on the first sensitivity: GR on the noise-free cube (every kσ test decided by the floor screen)
    never does (and gives the vertices of the fixed tolerances bit for bit), GR on a noisy one does, once."""
    from lp.experiments import breuers as B
    from lp.primitives.polyhedra import noisy_segments
    from lp.vss import precision

    calls = []
    setup = precision.Precision._setup
    monkeypatch.setattr(precision.Precision, "_setup", lambda self: (calls.append(1), setup(self))[1])
    sc = B.make_scene("cube")
    e, q = noisy_segments(sc.segments, 0.0, None)
    clean = B.gr_reconstruct(sc, e, q, 1.0)
    assert clean.ok and sorted(clean.gr.vertices) == list(range(1, 9)) and calls == []
    fixed = B.gr_reconstruct(sc, e, q, 1.0, GROptions(k_sigma=None))
    assert all(np.array_equal(fixed.gr.vertices[v], clean.gr.vertices[v]) for v in range(1, 9))
    _, _, e, q = _noisy_cube(1.0)
    assert B.gr_reconstruct(sc, e, q, 1.0).ok and calls == [1]
