"""Benchmark: the README's main job, ``lp adjust fixtures/table11.toml --json``, cold and warm.

Cold: an empty temporary kernel cache (LP_CACHE_DIR), so every kernel is compiled; warm: the same
cache again. Each run is a fresh subprocess (the user's experience); wall and CPU seconds (user + sys
of the child) are measured, and the child reports its gcc compiles and their summed seconds
and kernels and their summed seconds (``lp.kernels.compile_stats``) and its kernel-building seconds
(``Problem.analyze``). CPU seconds include the gcc processes.

    .venv/bin/python benchmarks/first_run.py --repeats 3
    .venv/bin/python benchmarks/first_run.py --cflags "-O1,-O2,-O3"   # compile levels side by side

The machine may be shared: medians of the repeats are printed with every run's figures. The last
line printed is JSON.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time, atexit
t0 = time.perf_counter()
import lp.kernels as K
import lp.problem as P
_an = P.Problem.analyze
spent = {"analyze_s": 0.0}
def analyze(self):
    t = time.perf_counter()
    try:
        return _an(self)
    finally:
        spent["analyze_s"] += time.perf_counter() - t
P.Problem.analyze = analyze
def report():
    st = K.compile_stats()
    sys.stderr.write("FIRST_RUN " + json.dumps({**st, **spent, "in_process_s": time.perf_counter() - t0}) + "\n")
atexit.register(report)
from lp.cli import main
sys.argv = ["lp"] + sys.argv[1:]
try:
    code = main()
except SystemExit as e:
    code = e.code
sys.exit(code)
"""


def run_child(args, env):
    t0 = time.perf_counter()
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.run([sys.executable, "-c", CHILD, *args], env=env, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)  # includes the child's gcc processes
    if p.returncode not in (0, 1):
        raise SystemExit(f"lp failed ({p.returncode}): {p.stderr[-2000:]}")
    stats = {}
    for line in p.stderr.splitlines():
        if line.startswith("FIRST_RUN "):
            stats = json.loads(line[len("FIRST_RUN "):])
    return {"wall_s": wall, "cpu_s": cpu, **stats}


def median(xs):
    xs = sorted(xs)
    n = len(xs)
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="fixtures/table11.toml")
    ap.add_argument("--repeats", type=int, default=3, help="cold and warm runs each (medians printed)")
    ap.add_argument("--cflags", default=None,
                    help="comma-separated LP_CFLAGS values to compare (default: lp's own default)")
    args = ap.parse_args(argv)
    import lp.kernels

    print(f"python {platform.python_version()}, {platform.platform()}, {os.cpu_count()} CPUs, "
          f"{platform.processor() or platform.machine()}")
    try:
        import casadi
        import numpy
        print(f"numpy {numpy.__version__}, casadi {casadi.__version__}, gcc: "
              + subprocess.run([os.environ.get('CC', 'gcc'), '--version'], capture_output=True, text=True).stdout.splitlines()[0])
    except Exception:  # pragma: no cover
        pass
    print("the machine may be shared with other work: wall times swing, CPU seconds less so")
    levels = args.cflags.split(",") if args.cflags else [None]  # None: lp's own choice
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        json_out = str(Path(tmp, "report.json"))
        job = ["adjust", args.scene, "--json", json_out]
        for lev in levels:
            cold, warm = [], []
            for k in range(args.repeats):
                cache = Path(tmp, f"cache_{(lev or 'default').strip('-').replace(' ', '_')}_{k}")
                env = {**os.environ, "LP_CACHE_DIR": str(cache)}
                env.pop("LP_CFLAGS", None)
                if lev is not None:
                    env["LP_CFLAGS"] = lev
                cold.append(run_child(job, env))
                warm.append(run_child(job, env))
            print(f"\nLP_CFLAGS={lev or '(unset: lp default ' + ' '.join(lp.kernels.cflags()) + ')'}: lp {' '.join(job[:2])} --json (runs: " + ", ".join(
                f"cold {c['wall_s']:.2f}/{w['wall_s']:.2f} warm" for c, w in zip(cold, warm)) + " s)")
            print(f"{'':6} {'wall s':>8} {'CPU s':>8} {'gcc runs':>9} {'kernels':>8} {'gcc s (sum)':>12} {'analyze s':>10}")
            for name, runs in (("cold", cold), ("warm", warm)):
                print(f"{name:6} {median([r['wall_s'] for r in runs]):8.2f} {median([r['cpu_s'] for r in runs]):8.2f} "
                      f"{median([r.get('compiles', 0) for r in runs]):9.0f} {median([r.get('kernels', 0) for r in runs]):8.0f} "
                      f"{median([r.get('seconds', 0.0) for r in runs]):12.2f} "
                      f"{median([r.get('analyze_s', 0.0) for r in runs]):10.2f}")
            out[lev or "default"] = {name: {key: round(median([r.get(key, 0.0) for r in runs]), 3)
                               for key in ("wall_s", "cpu_s", "compiles", "kernels", "seconds", "analyze_s")}
                        for name, runs in (("cold", cold), ("warm", warm))}
    print("(medians of the runs; gcc s is the summed wall time of the compiles, which run in parallel)")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
