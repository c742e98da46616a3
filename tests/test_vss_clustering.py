"""Clustering of object parts (seed 000 §5, Appendix C): lp.vss.clustering and lp.vss.partitions.

All tests are deterministic (fixed seeds, exact enumeration as the reference)."""
from __future__ import annotations

import numpy as np
import pytest

from lp.errors import InputError
from lp.vss import clustering as cl
from lp.vss.partitions import bell, rgs_to_partition, set_partitions, stirling2


def line_problem(w_scale="none"):
    """Three parts on a line at x = 0, 3, 7 mm, all compatible; part i shows EOPs covers[i] of 4."""
    covers = [{0, 1}, {2}, {2, 3}]
    return cl.make_problem(np.ones((3, 3), bool), centres=[[0.0], [3.0], [7.0]],
                           incompleteness=cl.coverage_incompleteness(covers, range(4)),
                           distance_scale=w_scale)


# --- Appendix C ----------------------------------------------------------------------------------

def test_bell_numbers_are_the_known_sequence():
    assert [bell(n) for n in range(11)] == [1, 1, 2, 5, 15, 52, 203, 877, 4140, 21147, 115975]
    assert bell(12) == 4213597


def test_stirling2_known_values_and_recurrence():
    assert stirling2(4, 2) == 7 and stirling2(5, 3) == 25 and stirling2(10, 5) == 42525
    assert stirling2(0, 0) == 1 and stirling2(3, 0) == 0 and stirling2(3, 5) == 0
    for n in range(1, 13):
        for r in range(1, n + 1):
            assert stirling2(n, r) == r * stirling2(n - 1, r) + stirling2(n - 1, r - 1)
        assert sum(stirling2(n, r) for r in range(1, n + 1)) == bell(n)   # Appendix C's sum


def test_set_partitions_enumerates_each_partition_once():
    for n in range(8):
        seen = {rgs_to_partition(a) for a in set_partitions(n)}
        assert len(seen) == bell(n)
        for P in seen:
            assert sorted(i for c in P for i in c) == list(range(n))
    assert list(set_partitions(3)) == [(0, 0, 0), (0, 0, 1), (0, 1, 0), (0, 1, 1), (0, 1, 2)]


# --- objective and properness --------------------------------------------------------------------

def test_objective_by_hand():
    P = line_problem()
    # {0,1}: incompleteness 1 − 3/4, pair distance 3; {2}: 1 − 2/4, no pair
    w = 0.25
    assert cl.objective(P, [(0, 1), (2,)], w) == pytest.approx(w * 0.25 + (1 - w) * 3 + w * 0.5, rel=1e-12)
    # one cluster: complete; pair sum 3 + 7 + 4 = 14 (the sum over pairs, not the mean)
    assert cl.objective(P, [(0, 1, 2)], w) == pytest.approx((1 - w) * 14, rel=1e-12)
    # singletons: no distance term
    assert cl.objective(P, [(0,), (1,), (2,)], w) == pytest.approx(w * (0.5 + 0.75 + 0.5), rel=1e-12)
    # the default normalisation divides by the largest compatible distance (7)
    Pn = line_problem("max")
    assert Pn.scale == 7.0
    assert cl.objective(Pn, [(0, 1, 2)], w) == pytest.approx((1 - w) * 14 / 7, rel=1e-12)
    Pl = line_problem(2.0)
    assert cl.objective(Pl, [(0, 1, 2)], 0.0) == pytest.approx(7.0, rel=1e-12)


def test_is_proper():
    C = np.array([[1, 1, 0], [1, 1, 1], [0, 1, 1]], bool)
    P = cl.make_problem(C, distance=np.zeros((3, 3)), incompleteness=lambda c: 0.0)
    assert cl.is_proper(P, [(0, 1), (2,)]) and cl.is_proper(P, [(0,), (1, 2)])
    assert not cl.is_proper(P, [(0, 1, 2)]) and not cl.is_proper(P, [(0, 2), (1,)])


def test_unit_of_length_does_not_change_the_choice_with_the_default_scale():
    a = cl.random_problem(8, 3)
    X = np.array([[float(v) for v in r] for r in a.distance])
    b = cl.make_problem(a.compatible, distance=X * 1000.0, incompleteness=a.incompleteness_fn)
    for w in (0.25, 0.5, 0.75):
        assert cl.exact(a, w) == cl.exact(b, w)
        assert cl.comprehensive(a, w) == cl.comprehensive(b, w)


# --- exact = exhaustive, heuristics ≥ optimum ----------------------------------------------------

def _random_cases():
    out = []
    for k in range(60):
        n = 3 + k % 6                                   # 3 … 8 parts
        w = (0.0, 0.2, 0.5, 0.8, 1.0)[k % 5]
        out.append((cl.random_problem(n, 1000 + k, p_confuse=0.4), w))
    return out


def test_exact_equals_exhaustive_and_heuristics_are_not_better_on_60_random_scenes():
    strict = 0
    for P, w in _random_cases():
        ex = cl.exhaustive(P, w)
        opt = cl.objective(P, ex, w)
        # every proper partition's value: the optimum is unique when the runner-up is clearly worse
        vals = sorted(cl.objective(P, rgs_to_partition(a), w) for a in set_partitions(P.n)
                      if cl.is_proper(P, rgs_to_partition(a)))
        assert vals[0] == pytest.approx(opt, abs=1e-12)
        unique = len(vals) == 1 or vals[1] - vals[0] > 1e-6
        strict += unique
        for method in ("ilp", "dp"):
            e = cl.exact(P, w, method=method)
            assert cl.is_proper(P, e)
            assert cl.objective(P, e, w) == pytest.approx(opt, rel=1e-9, abs=1e-12)
            if unique:
                assert e == ex
        for h in (cl.greedy(P), cl.greedy(P, sort="decreasing"), cl.comprehensive(P, w),
                  cl.comprehensive(P, w, score="marginal")):
            assert cl.is_proper(P, h)
            assert cl.objective(P, h, w) >= opt - 1e-12
    assert strict >= 50          # most of the cases are compared partition for partition


def test_heuristics_find_the_optimum_when_compatibility_is_an_equivalence():
    # 4 objects far apart, each seen as 2 parts that show complementary halves of its 8 EOPs
    rng = np.random.default_rng(7)
    centres, covers, owner = [], [], []
    for k in range(4):
        c = np.array([1000.0 * k, 0.0])
        for half in ({0, 1, 2, 3}, {4, 5, 6, 7}):
            centres.append(c + rng.uniform(-10, 10, 2))
            covers.append(half)
            owner.append(k)
    owner = np.array(owner)
    P = cl.make_problem(owner[:, None] == owner[None, :], centres=centres,
                        incompleteness=cl.coverage_incompleteness(covers, range(8)))
    truth = tuple((2 * k, 2 * k + 1) for k in range(4))
    for w in (0.6, 0.8, 1.0):
        assert cl.exact(P, w) == truth
        assert cl.exhaustive(P, w) == truth
        assert cl.comprehensive(P, w, score="marginal") == truth
        if w >= 0.8:
            assert cl.comprehensive(P, w) == truth
    # the printed score weighs {p1} (w · 1/2) against {p1, p2} ((1 − w) · d/L) only: at w = 0.6 the
    # object whose two parts are the farthest apart (d = L) stays split
    split = cl.comprehensive(P, 0.6)
    assert split != truth and cl.objective(P, split, 0.6) > cl.objective(P, truth, 0.6)
    assert cl.greedy(P) == truth and cl.greedy(P, sort="decreasing") == truth


def test_exact_dp_and_ilp_agree_on_a_dense_scene():
    rng = np.random.default_rng(5)
    n = 11
    covers = [set(np.flatnonzero(rng.random(8) < 0.4).tolist()) for _ in range(n)]
    P = cl.make_problem(np.ones((n, n), bool), centres=rng.uniform(0, 100, (n, 2)),
                        incompleteness=cl.coverage_incompleteness(covers, range(8)))
    for w in (0.3, 0.8):
        a, b = cl.exact(P, w, method="dp"), cl.exact(P, w, method="ilp")
        assert cl.objective(P, a, w) == pytest.approx(cl.objective(P, b, w), rel=1e-9)
        assert cl.exact(P, w) == a                     # auto takes the DP here (2047 candidates)


def test_exact_on_50_parts_is_no_worse_than_the_heuristics():
    P = cl.random_problem(50, 11)
    for w in (0.3, 0.7):
        e = cl.objective(P, cl.exact(P, w), w)
        assert e <= cl.objective(P, cl.greedy(P), w) + 1e-12
        assert e <= cl.objective(P, cl.comprehensive(P, w), w) + 1e-12


def test_greedy_honours_the_merged_model_test():
    base = line_problem()
    P = cl.make_problem(base.compatible, distance=base.distance, incompleteness=base.incompleteness_fn,
                        merge_compatible=lambda c, p: len(c) < 2)          # M holds at most 2 parts
    assert cl.greedy(base) == ((0, 1, 2),)
    assert cl.greedy(P) == ((0, 1), (2,))                                  # nearest to part 1 is 2
    assert cl.greedy(P, sort="decreasing") == ((0, 2), (1,))               # farthest first


def test_comprehensive_scores_the_row_of_p1():
    P = line_problem()
    # w = 1: the complete cluster wins; w = 0: distance only, singletons
    assert cl.comprehensive(P, 1.0) == ((0, 1, 2),)
    assert cl.comprehensive(P, 0.0) == ((0,), (1,), (2,))
    # w = 0.5, raw mm: {0,1}: .125 + 1.5; {0}: .25 → {0}; then row {1,2}: {1,2}: .25/2 + 2 = 2.125,
    # {1}: .375 → {1}; {2}
    assert cl.comprehensive(P, 0.5) == ((0,), (1,), (2,))
    # mean compactness: {0,1,2} costs 0 + 0.5 · 14/3; with a distance scale of 100 mm it wins at w = .5
    Q = line_problem(100.0)
    assert cl.comprehensive(Q, 0.5, compactness="mean") == ((0, 1, 2),)


# --- Fig. 35 and Fig. 36 -------------------------------------------------------------------------

TABLE13 = """
1: 2 3 5 7 10
2: 1 3 5 7
3: 1 2
4: 6
5: 1 2 7 10
6: 4
7: 1 2 5
8: 9
9: 8
10: 1 5
"""


def test_fig35_compatibility_table_and_the_three_clusters_with_part_1():
    P = cl.fig35_scene()
    assert P.n == 10 and P.labels == tuple(str(i) for i in range(1, 11))
    rows = {}
    for line in TABLE13.strip().splitlines():
        k, v = line.split(":")
        rows[int(k)] = {int(x) for x in v.split()}
    for i in range(10):
        assert {j + 1 for j in range(10) if j != i and P.compatible[i, j]} == rows[i + 1]
    got = {tuple(x + 1 for x in c) for c in cl.maximal_proper_clusters(P, containing=0)}
    assert got == {(1, 2, 3), (1, 5, 10), (1, 2, 5, 7)}
    # the first row as one cluster is not proper (§5.1)
    row1 = (0, 1, 2, 4, 6, 9)
    assert not cl.is_proper(P, [row1] + [(i,) for i in range(10) if i not in row1])
    # each of the three is a complete rectangle; part 1 alone is 7/8 incomplete
    for c in ((0, 1, 2), (0, 4, 9), (0, 1, 4, 6)):
        assert P.incompleteness(c) == 0.0
    assert P.incompleteness((0,)) == 0.875


def test_fig35_choices():
    P = cl.fig35_scene()
    f = lambda part: cl.format_partition(P, part)   # noqa: E731
    # greedy, nearest first: part 1's nearest compatible part is 3, then 2; 5 and 7 no longer fit
    assert f(cl.greedy(P)) == "{1,2,3} {4,6} {5,7} {8,9} {10}"
    # as the OCR prints (farthest first): 10 first, then 5
    assert f(cl.greedy(P, sort="decreasing")) == "{1,5,10} {2,3} {4,6} {7} {8,9}"
    for w in (0.0, 0.25, 0.5, 0.75, 1.0):
        assert cl.objective(P, cl.exact(P, w), w) == pytest.approx(
            cl.objective(P, cl.exhaustive(P, w), w), abs=1e-12)
    assert f(cl.exact(P, 0.0)) == "{1} {2} {3} {4} {5} {6} {7} {8} {9} {10}"
    assert f(cl.exact(P, 0.5)) == "{1,2,3} {4,6} {5,7} {8,9} {10}"
    assert f(cl.comprehensive(P, 1.0)) == "{1,2,5,7} {3} {4,6} {8,9} {10}"


def test_fig36_greedy_depends_on_the_order():
    P = cl.fig36_scene()
    a, b, c = 0, 1, 2
    assert P.compatible[a, b] and P.compatible[b, c] and not P.compatible[a, c]
    assert P.distance[a, b] < P.distance[b, c]
    assert cl.greedy(P, order=[a, b, c]) == ((a, b), (c,))
    assert cl.greedy(P, order=[c, b, a]) == ((a,), (b, c))
    assert cl.greedy(P, order=[b, a, c]) == ((a, b), (c,))                     # nearest to b is a
    assert cl.greedy(P, order=[b, a, c], sort="decreasing") == ((a,), (b, c))  # farthest is c


# --- bad input -----------------------------------------------------------------------------------

def _one_line_error(fn, *words):
    with pytest.raises(InputError) as e:
        fn()
    msg = str(e.value)
    assert "\n" not in msg
    for wd in words:
        assert wd in msg
    return msg


def test_bad_input_gives_one_line_errors():
    C = np.ones((3, 3), bool)
    C[0, 2] = False
    z = np.zeros((3, 3))
    inc = lambda c: 0.0   # noqa: E731
    _one_line_error(lambda: cl.make_problem(C, distance=z, incompleteness=inc), "not symmetric", "1", "3")
    _one_line_error(lambda: cl.make_problem(np.ones((2, 3)), distance=z, incompleteness=inc), "square")
    _one_line_error(lambda: cl.make_problem(np.ones((3, 3)), incompleteness=inc), "exactly one")
    _one_line_error(lambda: cl.make_problem(np.ones((3, 3)), distance=-np.ones((3, 3)),
                                            incompleteness=inc), "≥ 0")
    _one_line_error(lambda: cl.make_problem(np.ones((3, 3)), distance=z, incompleteness=None), "callable")
    _one_line_error(lambda: cl.make_problem(np.ones((3, 3)), distance=z, incompleteness=inc,
                                            distance_scale=0.0), "distance_scale")
    bad = cl.make_problem(np.ones((3, 3)), distance=z, incompleteness=lambda c: 2.0)
    _one_line_error(lambda: cl.objective(bad, [(0, 1, 2)], 0.5), "incompleteness", "[0, 1]")
    P = line_problem()
    _one_line_error(lambda: cl.objective(P, [(0, 1)], 0.5), "partition")
    _one_line_error(lambda: cl.objective(P, [(0, 1, 2)], 1.5), "w")
    _one_line_error(lambda: cl.greedy(P, order=[0, 0, 1]), "order", "permutation")
    _one_line_error(lambda: cl.greedy(P, sort="up"), "sort")


def test_too_large_problems_are_refused_with_a_clear_error():
    big = cl.make_problem(np.ones((11, 11), bool), distance=np.ones((11, 11)) - np.eye(11),
                          incompleteness=lambda c: 0.0)
    _one_line_error(lambda: cl.exhaustive(big, 0.5), "bell(11) = 678570", "exact")
    _one_line_error(lambda: cl.comprehensive(big, 0.5, max_row=8), "row holds 10", "max_row = 8")
    _one_line_error(lambda: cl.exact(big, 0.5, max_candidates=1000), "max_candidates = 1000")
    _one_line_error(lambda: cl.exact(big, 0.5, method="dp", dp_max=8), "11 parts", "dp_max = 8")
    _one_line_error(lambda: cl.exact(big, 0.5, method="lp"), "method")
    _one_line_error(lambda: cl.comprehensive(big, 0.5, max_row=99), "max_row")


def test_rectangle_model_decision_and_incompleteness_by_hand():
    m = cl.RectangleModel()                     # width, height 20-100 mm, tolerance 0.5 mm
    part = lambda *segs: cl.RectanglePart("p", tuple(segs))   # noqa: E731
    left = part(("left", (0.0, 10.0), (0.0, 50.0)))
    # a bottom segment that starts left of the left edge puts a vertex inside it: contradiction
    assert not m.compatible([left, part(("bottom", (-5.0, 0.0), (40.0, 0.0)))])
    assert m.compatible([left, part(("bottom", (0.3, 0.0), (40.0, 0.0)))])     # within tolerance
    # two left edges 1.2 mm apart contradict, 0.8 mm apart do not (each ± 0.5 mm)
    assert not m.compatible([left, part(("left", (1.2, 60.0), (1.2, 70.0)))])
    assert m.compatible([left, part(("left", (0.8, 60.0), (0.8, 70.0)))])
    # the width bound: a right edge 100 mm away fits, 101 mm does not
    assert m.compatible([left, part(("right", (100.0, 0.0), (100.0, 20.0)))])
    assert not m.compatible([left, part(("right", (101.5, 0.0), (101.5, 20.0)))])
    seg = {e: (e, (0.0, 0.0), (1.0, 0.0)) for e in ("bottom", "right", "top", "left")}
    inc = lambda *es: m.incompleteness([part(*(seg[e] for e in es))])   # noqa: E731
    assert inc("bottom") == 1.0
    assert inc("bottom", "top") == 1.0                       # opposite edges: no vertex
    assert inc("bottom", "left") == 7 / 8                    # one vertex
    assert inc("bottom", "left", "top") == 5 / 8             # two vertices and the left edge
    assert inc("bottom", "left", "top", "right") == 0.0
