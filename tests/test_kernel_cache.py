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
