"""The kernel cache (lp.kernels) under concurrent compilation: pytest-xdist workers and batch jobs on an
empty cache compile the same kernels at the same moment."""
import os
import subprocess
import sys

SCRIPT = """
import warnings, casadi as ca
warnings.simplefilter("error")
from lp.kernels import maybe_compile
x = ca.SX.sym("x", 3)
f = maybe_compile(ca.Function("cache_race_probe", [x], [ca.sin(x) * ca.dot(x, x)]))
print(float(f([1.0, 2.0, 3.0])[0]))
"""


def test_processes_compiling_one_kernel_at_once_each_load_a_whole_file(tmp_path):
    env = {**os.environ, "LP_CACHE_DIR": str(tmp_path), "LP_COMPILE": "1"}
    procs = [subprocess.Popen([sys.executable, "-c", SCRIPT], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(4)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err  # a warning ("running kernel ... interpreted") is an error here
        assert abs(float(out) - 14.0 * 0.8414709848078965) < 1e-12
    names = sorted(os.listdir(tmp_path))
    assert len(names) == 1 and names[0].startswith("cache_race_probe_") and names[0].endswith(".so"), names


ROWS_SCRIPT = """
import warnings, casadi as ca, numpy as np
warnings.simplefilter("error")
from lp.kernels import RowFunction, compile_stats
x = ca.SX.sym("x", 2)
y = ca.SX.sym("y", 1)
f = RowFunction(ca.Function("cache_rows_a", [x, y], [ca.sin(y) * x[0] + x[1]]), shared=[0], reduce=[0])
g = RowFunction(ca.Function("cache_rows_b", [x, y], [ca.cos(y) * x[1]]), shared=[0])
out_f, out_g = np.zeros(1), np.zeros((3, 1))
x0, y0 = np.array([2.0, 0.5]), np.array([0.1, 0.2, 0.3])
f(3, [x0, y0], [out_f])
g(3, [x0, y0], [out_g])
print(repr((float(out_f[0]), [float(v) for v in out_g[:, 0]], compile_stats()["kernels"])))
"""


def test_kernels_compiled_together_are_installed_whole_under_each_name(tmp_path):
    """Kernels asked for before one is needed are compiled in one gcc run (one library installed under
    every kernel's cache name); processes doing so at once each load whole files that compute right."""
    import numpy as np

    env = {**os.environ, "LP_CACHE_DIR": str(tmp_path), "LP_COMPILE": "1"}
    procs = [subprocess.Popen([sys.executable, "-c", ROWS_SCRIPT], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(3)]
    y0 = np.array([0.1, 0.2, 0.3])
    for p in procs:
        out, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
        total, rows, kernels = eval(out)
        assert abs(total - float(np.sum(np.sin(y0) * 2.0 + 0.5))) < 1e-14
        assert np.allclose(rows, np.cos(y0) * 0.5, rtol=1e-15, atol=0) and kernels in (0, 2)
    names = sorted(os.listdir(tmp_path))
    assert len(names) == 2 and names[0].startswith("cache_rows_a_") and names[1].startswith("cache_rows_b_"), names
    assert all(n.endswith(".so") for n in names)
