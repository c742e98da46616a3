"""Seed 000's knowledge base (lp.vss.opc, lp.vss.models_toml, lp.vss.structure, lp.vss.polyhedron):
Table 1 as printed, the six fixtures of Appendix A in both forms, the polyhedra they give, bad files
(docs/vss.md)."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from lp.errors import InputError
from lp.vss.knowledge import Relation
from lp.vss.models_toml import format_toml, load_knowledge_base, models_from_dict, write_knowledge_base
from lp.vss.opc import format_opc, parse_opc
from lp.vss.polyhedron import check_model, design_vertices, polyhedral_model
from lp.vss.structure import face_cycle, format_linear, parse_linear

ROOT = Path(__file__).resolve().parent.parent
OPC = ROOT / "fixtures" / "vss" / "model.opc"
TOML = ROOT / "fixtures" / "vss" / "models.toml"
DATA = ROOT / "tests" / "data" / "vss"
NAMES = ("t-stiffener", "plate", "web", "strut", "l-stiffener", "cube")

# ------------------------------------------------------------------ Table 1 as printed

#: the repairs of Table 1's OCR (docs/vss.md, "Table 1"): name -> ((printed, repaired), ...), why.
#: Each printed string must occur exactly once in the text.
TABLE1_REPAIRS = {
    "model-type": ((("MODEL It-stiffener", "MODEL 1 t-stiffener"),),
                   "the OCR reads 1 as I or l throughout the table and drops spaces; Appendix A gives the "
                   "t-stiffener type number 1: 'MODEL <type_nr> <name>'"),
    "count-names": ((("nr_oCvertices", "nr_of_vertices"), ("nr_oCedges", "nr_of_edges"), ("nr_oCfaces", "nr_of_faces")),
                    "'oC' is the OCR of 'of_'"),
    "faces-equals": ((('"" 2', "= 2"),), "'\"\"' is the OCR of '='"),
    "relation-comma": ((("parallel( 5 . 3 )", "parallel( 5 , 3 )"),), "'.' is the OCR of ','"),
    "one-as-letter": ((("distance( I , 4", "distance( 1 , 4"), ("(l,4)", "(1,4)"), ("(l,2)", "(1,2)"),
                       ("15 I ;", "15 1 ;"), ("6 I\n", "6 1\n")),
                      "'I' and 'l' are the OCR of '1'"),
    "permutation-spaces": ((("1234567\n7643521", "1 2 3 4 5 6 7\n7 6 4 3 5 2 1"), ("12345678\n", "1 2 3 4 5 6 7 8\n")),
                           "the OCR dropped the spaces between the single-digit entries"),
    "vertex-perm-row-2": ((("21427856", "2 1 4 3 7 8 5 6"),),
                          "the printed row repeats 2 in 4th place; the symmetry (x -> L - x, y -> -y, edge "
                          "permutation 7 6 4 3 5 2 1: edge 1 (1,4) -> edge 7 (2,3)) sends vertex 4 to 3"),
    "vertex-8-edges": ((("-167-1", " -1 3 6 -1"),),
                       "vertex 8 ends edges 3 (5,8) and 6 (7,8); the printed '6 7' misses edge 3 and names edge 7 "
                       "(2,3), which neither ends at vertex 8 nor passes through it"),
    "list-spaces": ((("1 57-1", "1 5 7 -1"), ("2346-1", "2 3 4 6 -1"),
                     ("15-157-176-112-1", "1 5 -1 5 7 -1 7 6 -1 1 2 -1"), ("23-124-146", "2 3 -1 2 4 -1 4 6")),
                    "spaces dropped in the -1 terminated lists (every edge number < 10)"),
    "set-spaces": ((("160; 171; 180; 190", "16 0 ; 17 1 ; 18 0 ; 19 0"),),
                   "spaces dropped between parameter numbers and values on the continuation line"),
}


def repair_table1(text: str, skip=()) -> str:
    """Table 1's text with the repairs of :data:`TABLE1_REPAIRS` (those not in ``skip``) applied in order."""
    for name, (pairs, _why) in TABLE1_REPAIRS.items():
        if name in skip:
            continue
        for printed, repaired in pairs:
            assert text.count(printed) == 1, (name, printed)
            text = text.replace(printed, repaired)
    return text


def table1_text() -> str:
    return (DATA / "table1_as_printed.opc").read_text()


def strip(m):
    """A model without its source file and line numbers (the two forms differ only in those)."""
    return dataclasses.replace(
        m, source=None, line=None, relations=tuple(dataclasses.replace(r, line=None) for r in m.relations),
        set_parameters=tuple(dataclasses.replace(s, line=None) for s in m.set_parameters))


def test_table1_as_printed_is_refused_unrepaired():
    with pytest.raises(InputError) as e:
        parse_opc(table1_text(), "table1_as_printed.opc")
    assert str(e.value).startswith("table1_as_printed.opc: line 2: unknown setting 'nr_oCvertices'")


def test_table1_repaired_gives_the_t_stiffener():
    kb = parse_opc(repair_table1(table1_text()), "table1")
    (m,) = kb.models.values()
    assert (m.name, m.type_nr, m.n_vertices, m.n_edges, m.n_faces) == ("t-stiffener", 1, 8, 7, 2)
    assert m.relations == (
        Relation("parallel", (5, 3), line=6), Relation("parallel", (3, 4), line=7), Relation("parallel", (2, 6), line=8),
        Relation("parallel", (1, 7), line=9), Relation("perpendicular", (5, 7, 6), line=10),
        Relation("distance", (1, 2), 3000.0, 15000.0, line=11), Relation("distance", (1, 4), 300.0, 2000.0, line=12),
        Relation("distance", (5, 6), 200.0, 800.0, line=13))
    assert m.edge_perms == ((1, 2, 3, 4, 5, 6, 7), (7, 6, 4, 3, 5, 2, 1))
    assert m.vertex_perms == ((1, 2, 3, 4, 5, 6, 7, 8), (2, 1, 4, 3, 7, 8, 5, 6))
    assert m.edge_vertices == ((1, 4), (5, 6), (5, 8), (6, 7), (1, 2), (7, 8), (2, 3))
    assert m.face_edges == ((1, 5, 7), (2, 3, 4, 6))
    assert m.vertex_edges == ((1, 5), (5, 7), (7, 6), (1, 2), (2, 3), (2, 4), (4, 6), (3, 6))
    assert [(s.eop_type, s.eop, s.values, s.line) for s in m.set_parameters] == [
        (2, 5, ((11, 0.0), (12, 0.0), (13, 0.0), (14, 0.0), (15, 1.0), (16, 0.0), (17, 1.0), (18, 0.0), (19, 0.0)), 41),
        (2, 1, ((4, 0.0), (5, 0.0), (6, 1.0)), 44), (2, 7, ((4, 0.0), (5, 0.0), (6, 1.0)), 45)]
    assert m.dimensions == () and m.vertices == ()
    # the fixture's t-stiffener is Table 1 plus lp's dimension and vertex blocks
    fix = load_knowledge_base(OPC)["t-stiffener"]
    assert strip(dataclasses.replace(fix, dimensions=(), vertices=())) == strip(m)


@pytest.mark.parametrize("name", [n for n in TABLE1_REPAIRS if n != "model-type"])
def test_every_table1_repair_is_needed(name):
    """Leaving out any one repair makes the text unreadable (the model-type one only renames it)."""
    with pytest.raises(InputError):
        parse_opc(repair_table1(table1_text(), skip=(name,)), "table1")


def test_without_the_type_repair_the_name_is_the_ocr_text():
    (m,) = parse_opc(repair_table1(table1_text(), skip=("model-type",))).models.values()
    assert (m.name, m.type_nr) == ("It-stiffener", None)


# ------------------------------------------------------------------ the fixtures


@pytest.fixture(scope="module")
def both():
    return load_knowledge_base(OPC), load_knowledge_base(TOML)


def test_fixtures_hold_the_six_models_of_appendix_a(both):
    opc, toml = both
    assert opc.names() == NAMES and toml.names() == NAMES
    assert [opc[n].type_nr for n in NAMES] == [1, 2, 3, 4, 5, 6]


@pytest.mark.parametrize("name", NAMES)
def test_both_forms_give_equal_models(both, name):
    opc, toml = both
    assert strip(opc[name]) == strip(toml[name])
    assert opc[name].source == str(OPC) and toml[name].source == str(TOML)


@pytest.mark.parametrize("name", NAMES)
def test_fixtures_pass_check_model(both, name):
    for kb in both:
        check_model(kb[name])


@pytest.mark.parametrize("suffix", [".opc", ".toml"])
def test_round_trip(both, tmp_path, suffix):
    kb = both[0]
    p = tmp_path / f"kb{suffix}"
    write_knowledge_base(kb, p)
    back = load_knowledge_base(p)
    assert [strip(back[n]) for n in NAMES] == [strip(kb[n]) for n in NAMES]


def test_text_forms_read_back():
    kb = load_knowledge_base(TOML)
    a = parse_opc(format_opc(kb))
    import tomllib
    b = models_from_dict(tomllib.loads(format_toml(kb)))
    assert [strip(a[n]) for n in NAMES] == [strip(b[n]) for n in NAMES] == [strip(kb[n]) for n in NAMES]


# ------------------------------------------------------------------ polyhedra

# the hand-written models that primitives/polyhedra.py held before the knowledge base (the reference)
OLD = {
    "cube": (("length", "width", "height"), (500.0, 500.0, 500.0),
             lambda L, W, H: [(0, W, 0), (0, W, H), (0, 0, H), (0, 0, 0), (L, 0, 0), (L, 0, H), (L, W, H), (L, W, 0)],
             ((0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 7), (1, 6), (2, 5), (3, 4)),
             ((0, 1, 2, 3), (4, 5, 6, 7), (3, 4, 5, 2), (0, 7, 6, 1), (1, 2, 5, 6), (0, 3, 4, 7))),
    "t-stiffener": (("length", "height", "flange_1", "flange_2"), (3000.0, 1000.0, 250.0, 250.0),
                    lambda L, H, b1, b2: [(0, 0, 0), (L, 0, 0), (L, 0, H), (0, 0, H), (0, b1, H), (0, -b2, H), (L, -b2, H), (L, b1, H)],
                    ((0, 3), (4, 5), (4, 7), (5, 6), (0, 1), (6, 7), (1, 2)), ((0, 1, 2, 3), (4, 5, 6, 7))),
    "strut": (("width", "run", "height"), (50.0, 100.0, 500.0),
              lambda w, run, h: [(0, 0, 0), (w, 0, 0), (w, run, h), (0, run, h)],
              ((0, 1), (1, 2), (2, 3), (3, 0)), ((0, 1, 2, 3),)),
}


def _same_cycle(a, b):
    """Two vertex cycles are the same polygon (any start, either direction)."""
    n = len(a)
    rots = [tuple(b[(i + k) % n] for i in range(n)) for k in range(n)]
    return tuple(a) in rots or tuple(a[::-1]) in rots


@pytest.mark.parametrize("name", sorted(OLD))
def test_polyhedral_model_equals_the_hand_written_one(both, name):
    names, design, fn, edges, faces = OLD[name]
    pm = polyhedral_model(both[0][name])
    assert pm.dim_names == names and pm.design == design and pm.edges == edges
    assert len(pm.faces) == len(faces) and all(_same_cycle(a, b) for a, b in zip(pm.faces, faces))
    rng = np.random.default_rng(5)
    for dims in [design, *(np.asarray(design) * rng.uniform(0.3, 3.0, len(design)) for _ in range(3))]:
        np.testing.assert_array_equal(pm.vertices(dims), np.array(fn(*[float(x) for x in dims]), float))
        # casadi gives the same (the vertex function uses + - * only)
        d = ca.SX.sym("d", len(names))
        f = ca.Function("f", [d], [ca.horzcat(*pm.vertices_sym([d[i] for i in range(len(names))])).T])
        np.testing.assert_array_equal(np.array(f(np.asarray(dims, float))), pm.vertices(dims))


def test_the_t_stiffener_and_strut_keep_their_kernel_key(both):
    """The vertex expressions are symbolically those written by hand: the compiled-kernel key of the
    t-stiffener and strut did not change (the cube's faces start elsewhere, so its key did)."""
    assert polyhedral_model(both[0]["t-stiffener"]).key == "a748d793836b"
    assert polyhedral_model(both[0]["strut"]).key == "b3061faa4dec"


def test_table3_design_vertices(both):
    kb = both[0]
    np.testing.assert_array_equal(design_vertices(kb["cube"])[[0, 4, 2]], [[0, 500, 0], [500, 0, 0], [0, 0, 500]])
    np.testing.assert_array_equal(design_vertices(kb["t-stiffener"])[[3, 4, 5]], [[0, 0, 1000], [0, 250, 1000], [0, -250, 1000]])
    np.testing.assert_array_equal(design_vertices(kb["strut"]), [[0, 0, 0], [50, 0, 0], [50, 100, 500], [0, 100, 500]])


def test_the_other_three_models(both):
    kb = both[0]
    V = design_vertices(kb["web"])
    assert np.all(V[:, 1] == 0) and V[:, 2].max() == 1200 and len(polyhedral_model(kb["web"]).faces[0]) == 6
    np.testing.assert_array_equal(design_vertices(kb["plate"])[:, 2], 0)
    np.testing.assert_array_equal(design_vertices(kb["l-stiffener"], {"flange": 80})[4], [0, 80, 300])


def test_symmetry_holds_only_where_the_dims_allow(both):
    """The t-stiffener's permutation is a symmetry only with equal flange halves."""
    m = both[0]["t-stiffener"]
    dims = tuple(dataclasses.replace(d, design=200.0) if d.name == "flange_2" else d for d in m.dimensions)
    with pytest.raises(InputError, match="vertex permutation 2 .* does not map the design shape onto itself"):
        check_model(dataclasses.replace(m, dimensions=dims))


# ------------------------------------------------------------------ expressions, faces


@pytest.mark.parametrize("text, terms", [
    ("0", ()), ("length", ((1.0, "length"),)), ("-flange_2", ((-1.0, "flange_2"),)),
    ("0.5*length+10", ((0.5, "length"), (10.0, None))), ("2 * a - a + 3e1", ((1.0, "a"), (30.0, None))),
    ("a*-1", None), ("a*b", None), ("a +", None), ("", None), ("a $ b", None), ("__import__('os')", None),
])
def test_parse_linear(text, terms):
    if terms is None:
        with pytest.raises(ValueError):
            parse_linear(text)
    else:
        assert parse_linear(text) == terms
        assert parse_linear(format_linear(terms)) == terms


def test_face_cycle_closes_an_open_chain(both):
    m = both[0]["t-stiffener"]
    assert face_cycle(m, 1) == (1, 2, 3, 4)  # edges 1 5 7: the web's top is hidden in the flange
    assert face_cycle(m, 2) == (5, 6, 7, 8)


def test_decimal_comma_and_continuation():
    """Appendix E's example value '20,3' is 20.3; a ';' at a line's end continues the command."""
    text = ("MODEL bar\nnr_of_vertices = 2\nnr_of_edges = 1\nnr_of_faces = 0\nBEGIN edge-vertex-relation\n(1,2)\nEND\n"
            "BEGIN set-parameters\nset 2 1 : 1 20,3 ;\n 4 30,5\nEND\n")
    (m,) = parse_opc(text).models.values()
    assert m.set_parameters[0].values == ((1, 20.3), (4, 30.5)) and m.set_parameters[0].line == 9


# ------------------------------------------------------------------ bad files

BAD = [
    ("bad_edge_range.opc", "line 25", "edge 2 (5,9): 9 is no vertex (1..8)"),
    ("bad_perm_not_perm.opc", "line 22", "vertex permutation 2 is not a permutation: 2 appears twice"),
    ("bad_perm_identity.opc", "line 17", "the first edge permutation must be the identity 1..7"),
    ("bad_perm_edges.opc", "line 18", "edge permutation 2 sends edge 3 (5,8) to edge 3 (5,8), but vertex permutation 2"),
    ("bad_perm_count.opc", "line 16", "BEGIN edge-perm 3 announces 3 permutations; 2 follow"),
    ("bad_relation_edge.opc", "line 9", "parallel: 12 is no edge (1..7)"),
    ("bad_vertex_edge.opc", "line 34", "vertex 8 must list edge 3, which ends at it"),
    ("bad_set_number.opc", "line 39", "set 2 1: parameter 20 is not an edge parameter (Appendix D: 1..19)"),
    ("bad_set_trailing.opc", "line 40", "the set command ends with ';'"),
    ("bad_distance.opc", "line 13", "distance bounds must satisfy 0 <= min <= max, not min 2000 max 300"),
    ("bad_unknown_dimension.opc", "line 54", "vertex 6: unknown dimension 'flange2'"),
    ("bad_design.opc", "line 45", "dimension flange_1 = 300 mm, but the vertex expressions give |v4 - v6| = 250 mm"),
    ("bad_no_end.opc", "line 6", "block relations has no END before line 15"),
    ("bad_unterminated.opc", "line 31", "face-edge-relation: the last list is not ended by -1"),
    ("bad_expression.opc", "line 51", "vertex 3, z: 'height*length' multiplies two dimensions"),
    ("bad_geometry_parallel.opc", "line 10", "parallel(1, 5) does not hold at the design"),
    ("bad_geometry_set.opc", "line 40", "set 2 7: edge 7 is not along the direction (1.0, 0.0, 0.0)"),
    ("bad_geometry_distance.opc", "line 14", "distance(5, 6, 200, 400) does not hold at the design: the distance is 500 mm"),
    ("bad_geometry_symmetry.opc", "line 2", "vertex permutation 2 (2 1 4 3 7 8 5 6) does not map the design shape onto itself"),
    ("bad_geometry_face.opc", "line 2", "face 1 (vertices 1 2 3 4) is not planar at the design"),
    ("bad_geometry_convex.opc", "line 2", "face 1 (vertices 1 2 3 4) is not convex at the design"),
    ("bad_key.toml", "model[0].vertex_edge", "unknown key for a model (did you mean 'vertex_edges'?)"),
    ("bad_edge_pair.toml", "model[0].edges[0]", "must hold 2 integers, it has 3"),
    ("bad_plane.toml", "model[0].set[0].plane.vectors", "must be an array of two 3-vectors"),
    ("bad_set_element.toml", "model[0].set[1]", "must name exactly one element"),
    ("bad_toml_vertex_edge.toml", "model[0].vertex_edges[7]", "vertex 8 must list edge 3"),
    ("bad_toml_expression.toml", "model[0].vertices[5][1]", "an operand is missing in '-flange_2 +'"),
    ("bad_toml_axis.toml", "model[0].dimensions[0].axis", "unknown axis 'w'; the axes are x, y, z"),
]


def test_every_bad_file_is_tested():
    assert {f for f, _, _ in BAD} == {p.name for p in DATA.glob("bad_*")}


@pytest.mark.parametrize("name, where, problem", BAD)
def test_bad_file(name, where, problem):
    path = DATA / name
    with pytest.raises(InputError) as e:
        for m in load_knowledge_base(path).models.values():
            check_model(m)
    msg = str(e.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: {where}: ") and problem in msg, msg


def test_unknown_suffix_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="unknown knowledge-base extension '.txt'"):
        load_knowledge_base(tmp_path / "kb.txt")
    with pytest.raises(InputError, match="no such file"):
        load_knowledge_base(tmp_path / "kb.opc")


def test_counts_are_bounded():
    """A model has at most MAX_ELEMENTS vertices (check_model compares all vertex pairs)."""
    text = "MODEL x\nnr_of_vertices = 5000\nnr_of_edges = 1\nnr_of_faces = 0\nBEGIN edge-vertex-relation\n(1,2)\nEND\n"
    with pytest.raises(InputError, match=r"^f.opc: line 2: model x: nr_of_vertices = 5000 is more than 1000$"):
        parse_opc(text, "f.opc")
