"""lp.kernels.RowFunction: a compiled row function runs over exactly the rows it is given (no padding to
a chunk), adds its summed outputs block by block in a fixed order (the same with any number of threads),
and gives what casadi's interpreter gives."""
import casadi as ca
import numpy as np
import pytest

import lp.kernels as K


def _probe(name):
    g = ca.SX.sym("g", 2)
    y = ca.SX.sym("y", 3)
    # per row: y·g0 + g1 (reduced: summed), and (y0², y1 y2) (per row)
    return ca.Function(name, [g, y], [ca.dot(y, ca.vertcat(g[0], g[0], g[0])) + g[1],
                                      ca.vertcat(y[0] ** 2, y[1] * y[2])])


@pytest.mark.parametrize("n", [1, 7, K.BLOCK_ROWS + 3])
def test_rows_are_evaluated_exactly_and_match_the_interpreter(n, tmp_path, monkeypatch):
    monkeypatch.setenv("LP_CACHE_DIR", str(tmp_path))
    rng = np.random.default_rng(n)
    g = np.array([1.5, -0.25])
    y = rng.normal(size=(n, 3))
    for compiled in ("1", "0"):
        monkeypatch.setenv("LP_COMPILE", compiled)
        f = K.RowFunction(_probe(f"rows_probe_{n}"), shared=[0], reduce=[0])
        assert f.compiled == (compiled == "1")
        total = np.array([10.0])  # reduced outputs are added onto what is there
        per_row = np.full((n, 2), np.nan)
        f(n, [g, y], [total, per_row])
        assert total[0] == pytest.approx(10.0 + 1.5 * y.sum() - 0.25 * n, rel=1e-13)
        assert np.allclose(per_row, np.column_stack([y[:, 0] ** 2, y[:, 1] * y[:, 2]]), rtol=1e-15, atol=0)


def test_a_binding_of_the_wrong_size_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv("LP_CACHE_DIR", str(tmp_path))
    f = K.RowFunction(_probe("rows_probe_size"), shared=[0], reduce=[0])
    with pytest.raises(ValueError, match="input 1"):
        f.bind(4, [np.zeros(2), np.zeros((3, 3))], [np.zeros(1), np.zeros((4, 2))])
    with pytest.raises(ValueError, match="output 1"):
        f.bind(4, [np.zeros(2), np.zeros((4, 3))], [np.zeros(1), np.zeros((4, 2), np.float32)])


def test_batch_sums_do_not_depend_on_the_number_of_threads(tmp_path, monkeypatch):
    """The fused sums of a batch larger than THREAD_MIN_ROWS, run on 1 and on 2 threads: bit for bit equal,
    and equal to the sums of the blocks (BLOCK_ROWS rows each) added in order."""
    monkeypatch.setenv("LP_CACHE_DIR", str(tmp_path))
    n = K.THREAD_MIN_ROWS + 1234
    rng = np.random.default_rng(3)
    y = rng.normal(size=(n, 3)) * 10.0 ** rng.integers(-8, 8, size=(n, 1))  # round-off shows any reordering
    g = np.array([1.0 / 3.0, 0.1])
    f = K.RowFunction(_probe("rows_probe_threads"), shared=[0], reduce=[0])
    blocks = [slice(i, min(i + K.BLOCK_ROWS, n)) for i in range(0, n, K.BLOCK_ROWS)]
    sums = {}
    for threads in ("1", "2"):
        monkeypatch.setenv("LP_THREADS", threads)
        parts = np.zeros((len(blocks), 1))
        rows = np.zeros((n, 2))
        K.run_buffers([f.bind(sl.stop - sl.start, [g, y[sl]], [parts[i], rows[sl]]) for i, sl in enumerate(blocks)])
        sums[threads] = parts.sum(0)
    assert np.array_equal(sums["1"], sums["2"])
    one = np.zeros(1)
    for sl in blocks:
        part = np.zeros(1)
        f(sl.stop - sl.start, [g, y[sl]], [part, np.zeros((sl.stop - sl.start, 2))])
        one += part
    assert np.array_equal(one, sums["1"])


def test_a_batch_runner_holds_exactly_its_rows():
    """No padding: the arrays a batch binds have its number of rows (table11 evaluated 19,456 rows for
    1,077 points in 512-row chunks)."""
    from lp.observations import ControlPoints, View
    from lp.problem import Problem
    from lp.variables import IntrinsicsVar, PoseVar

    view = View("cam", IntrinsicsVar("cam"), PoseVar("cam"), 1000, 1000)
    q = np.random.default_rng(0).uniform(100, 900, size=(37, 2))
    p = np.column_stack([q / 10.0, np.full(37, 500.0)])
    an = Problem([ControlPoints(view, p, q, 0.5)]).analyze()
    (_, run, _), = an.parts
    assert run.n == 37 and run.data.shape[0] == 37 and run.L.shape[0] == 37 and sum(b.n for b in run.fused_buffers()) == 37
