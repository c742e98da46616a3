"""lp.experiments.breuers_basin: the convergence-basin harness (small and deterministic: fixed seeds,
a few trials; the figures are benchmarks/breuers_basin.py's)."""
import numpy as np
import pytest

from lp.errors import ProblemError
from lp.experiments.breuers import make_scene
from lp.experiments.breuers_basin import (GR_LEVEL, Level, gr_comparison_table, gr_start, markdown_table,
                                          noisy_true_vertices_start, perturbed_start, run_basin, run_gr_basin,
                                          start_error, visible_vertices)
from lp.problem import SolveOptions


@pytest.fixture(scope="module")
def cube():
    return make_scene("cube")


def test_perturbed_start_has_exactly_the_level_error(cube):
    level = Level(0.3, 30.0)
    poly, truth = cube.poly, cube.truth
    for k in range(5):
        R, t, d = poly.split(perturbed_start(cube, np.random.default_rng(k), level))
        np.testing.assert_allclose(np.abs(d / np.asarray(poly.model.design) - 1.0), 0.3, rtol=1e-12)
        assert abs(np.linalg.norm(t - truth[9:12]) - 0.3 * 500.0) < 1e-9 and t[2] == 0.0
        assert abs(abs(np.degrees(np.arctan2(R[1, 0], R[0, 0]))) - 30.0) < 1e-9
        np.testing.assert_allclose(R[2], [0.0, 0.0, 1.0], atol=1e-15)  # still upright


def test_visible_vertices_of_table_4s_cube(cube):
    # the cube's 12 edges, 9 seen: the far corner v8 is hidden
    assert [v + 1 for v in visible_vertices(cube)] == [1, 2, 3, 4, 5, 6, 7]


def test_vertex_start_is_the_truth_without_noise(cube):
    v = noisy_true_vertices_start(cube, np.random.default_rng(0), Level(0.0, 0.0))
    np.testing.assert_allclose(cube.poly.vertices(v), cube.poly.vertices(cube.truth), atol=1e-8)


def test_small_start_errors_succeed_and_the_run_is_deterministic():
    rows = run_basin(objects=["cube"], levels=(Level(0.01, 2.0),), trials=2)
    assert [(r.provider, r.references, r.converged, r.success) for r in rows] == [
        ("perturbed", 2, 2, 2), ("noisy true vertices", 2, 2, 2)]
    assert rows[0].tolerance_mm > 0
    again = run_basin(objects=["cube"], levels=(Level(0.01, 2.0),), trials=2)
    assert [r.to_dict() for r in rows] == [r.to_dict() for r in again]
    table = markdown_table(rows)
    assert "| cube | 1 % / 2° |" in table and table.count("2/2 (100 %)") == 2


def test_failures_are_counted_by_kind():
    def no_start(scene, rng, level):
        raise ProblemError("no vertices")

    # one iteration cannot bring a 50 % / 60° start home (the reference fits keep their default options)
    rows = run_basin({"none": no_start, "perturbed": perturbed_start}, objects=["cube"], levels=(Level(0.5, 60.0),),
                     trials=2, options=SolveOptions(method="lm", max_iterations=1))
    none, pert = rows
    assert (none.references, none.no_start, none.success) == (2, 2, 0)
    assert (pert.references, pert.success, pert.not_converged + pert.raised) == (2, 0, 2)
    assert markdown_table(rows).count("0/2 (0 %)") == 2
    # with a zero tolerance the same minimum, reached to the solver's stopping tolerance only, counts
    # as another one: the comparison is made, not skipped
    zero = run_basin({"perturbed": perturbed_start}, objects=["cube"], levels=(Level(0.01, 2.0),), trials=2,
                     success_sigmas=0.0)
    assert (zero[0].converged, zero[0].wrong_minimum, zero[0].success) == (2, 2, 0)


def test_gr_start_needs_the_image_and_is_the_truth_without_noise(cube):
    from lp.primitives.polyhedra import noisy_segments

    with pytest.raises(ProblemError):
        gr_start(cube, None, GR_LEVEL)
    e, q = noisy_segments(cube.segments, 0.0, None)
    v = gr_start(cube, None, GR_LEVEL, image=(e, q, 1.0))
    assert start_error(cube, v) < 1e-12 and start_error(cube, cube.truth) == 0.0


def test_gr_basin_rows_and_comparison_table():
    """GR's start on the basin's images (the same as run_basin's for the same seed): it succeeds on
    every counted trial of a small fixed set, and its start errors are recorded."""
    gr = run_gr_basin(objects=["cube", "strut"], trials=2)
    assert [(r.object, r.provider, r.level, r.references, r.success) for r in gr] == [
        ("cube", "GR", GR_LEVEL, 2, 2), ("strut", "GR", GR_LEVEL, 2, 2)]
    assert all(len(r.start_errors) == 2 and 0 < min(r.start_errors) < 0.5 for r in gr)
    pert = run_basin({"perturbed": perturbed_start}, objects=["cube"], levels=(Level(0.01, 2.0),), trials=2)
    table = gr_comparison_table(pert, gr)
    assert "| cube | GR |" in table and "| cube | perturbed 1 % / 2° |" in table and "2/2 (100 %)" in table
