"""Object-part clustering (seed 000 §5, lp.vss.clustering): speed, the exact method's limit, and
the heuristics' gap to the optimum.

    .venv/bin/python benchmarks/vss_clustering.py            # everything, about 2-4 min
    .venv/bin/python benchmarks/vss_clustering.py --quick    # fewer scenes and sizes

Prints, with BLAS/OpenMP threads pinned to 1 (threadpoolctl):

1. Fig. 35 rebuilt: the partition each method chooses for w = 0, .25, .5, .75, 1 and its
   objective; Fig. 36: greedy's partition for each input order.
2. greedy (Algorithm 2) on 50, 200 and 500 random parts (median of repeats; goal < 1 s at 50).
3. exact (set-partitioning ILP, scipy.optimize.milp) against n: random scenes of
   ``lp.vss.clustering.random_problem`` (about 3 parts an object, 30 % false compatibilities
   between near parts), and the worst case, every pair compatible (2^n − 1 candidate clusters),
   by the subset DP and (n ≤ 12) the ILP; exhaustive enumeration on the same scene for n ≤ 10.
4. the heuristics' objective against the optimum over random scenes: mean and max relative
   excess (J − J*) / J* and the fraction within 1e-9 of the optimum, per w.
"""
from __future__ import annotations

import argparse
import platform
import time
from itertools import permutations

import numpy as np
import scipy
from threadpoolctl import threadpool_info, threadpool_limits

from lp.errors import InputError
from lp.vss import clustering as cl
from lp.vss.partitions import bell

W_VALUES = (0.0, 0.25, 0.5, 0.75, 1.0)


def _methods(w):
    return {
        "greedy (nearest first)": lambda P: cl.greedy(P),
        "greedy (farthest first, as printed)": lambda P: cl.greedy(P, sort="decreasing"),
        "comprehensive (printed q)": lambda P: cl.comprehensive(P, w),
        "comprehensive (marginal q)": lambda P: cl.comprehensive(P, w, score="marginal"),
        "exact": lambda P: cl.exact(P, w),
    }


def _timed(fn, repeats):
    ts = []
    out = None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts)), out


def fig35():
    P = cl.fig35_scene()
    print(f"## Fig. 35 rebuilt (distance scale L = {P.scale:.1f} mm, the largest compatible distance)")
    for w in W_VALUES:
        print(f"w = {w}")
        ms = _methods(w)
        ms["exhaustive"] = lambda P, w=w: cl.exhaustive(P, w)
        for name, f in ms.items():
            part = f(P)
            print(f"  {name:38s} {cl.format_partition(P, part):40s} J = {cl.objective(P, part, w):.4f}")
    Q = cl.fig36_scene()
    print("## Fig. 36 rebuilt: a~b, b~c, not a~c; greedy by input order (nearest first | farthest first)")
    for o in permutations(range(3)):
        names = "".join(Q.labels[i] for i in o)
        print(f"  {names}: {cl.format_partition(Q, cl.greedy(Q, order=o)):12s} | "
              f"{cl.format_partition(Q, cl.greedy(Q, order=o, sort='decreasing'))}")


def greedy_speed(quick):
    print("## greedy (Algorithm 2), median of 20 runs")
    for n in (50, 200) if quick else (50, 200, 500):
        P = cl.random_problem(n, 5)
        t, _ = _timed(lambda: cl.greedy(P), 20)
        print(f"  n = {n:4d}: {t * 1e3:8.2f} ms")


def exact_speed(quick):
    print("## exact (ILP) against n, median of 3 runs; w = 0.5")
    sizes = (10, 20, 50, 100) if quick else (10, 20, 50, 100, 200, 400, 800, 1600)
    for n in sizes:
        P = cl.random_problem(n, 21)
        ncand = len(cl.proper_clusters(P))
        try:
            t, _ = _timed(lambda: cl.exact(P, 0.5), 3)
        except InputError as e:
            print(f"  random scene n = {n:4d}: refused: {e}")
            break
        extra = ""
        if n <= 10:
            te, _ = _timed(lambda: cl.exhaustive(P, 0.5), 1)
            extra = f"; exhaustive (bell({n}) = {bell(n)}) {te:.3f} s = {te / t:.0f} × exact"
        print(f"  random scene n = {n:4d}: {t:8.3f} s, {ncand} proper clusters{extra}")
    print("## exact, worst case: every pair compatible (2^n − 1 candidates); w = 0.5")
    for n in (8, 10, 12, 14) if quick else (8, 10, 12, 14, 16, 18):
        rng = np.random.default_rng(n)
        covers = [set(np.flatnonzero(rng.random(8) < 0.4).tolist()) for _ in range(n)]
        P = cl.make_problem(np.ones((n, n), bool), centres=rng.uniform(0, 100, (n, 2)),
                            incompleteness=cl.coverage_incompleteness(covers, range(8)))
        t, _ = _timed(lambda: cl.exact(P, 0.5, method="dp", dp_max=18, max_candidates=1 << 20), 1)
        line = f"  complete graph n = {n:3d}: DP {t:8.2f} s"
        if n <= 12:
            ti, _ = _timed(lambda: cl.exact(P, 0.5, method="ilp"), 1)
            line += f", ILP {ti:8.2f} s (ILP / DP = {ti / t:.0f})"
        print(line + f" ({(1 << n) - 1} candidates)")


def gaps(quick):
    n_scenes = 30 if quick else 100
    sizes = (10, 20) if quick else (10, 20, 40)
    print(f"## heuristics against the optimum: {n_scenes} random scenes per n")
    for n in sizes:
        for w in (0.25, 0.5, 0.75, 1.0):
            rows = {}
            for s in range(n_scenes):
                P = cl.random_problem(n, 10_000 + 97 * n + s)
                ms = _methods(w)
                opt = cl.objective(P, ms.pop("exact")(P), w)
                for name, f in ms.items():
                    v = cl.objective(P, f(P), w)
                    rows.setdefault(name, []).append(((v - opt) / opt if opt > 0 else 0.0, v - opt))
            print(f"  n = {n}, w = {w}")
            for name, v in rows.items():
                ex, ab = np.array(v).T
                print(f"    {name:38s} mean excess {100 * ex.mean():6.1f} %, max {100 * ex.max():6.1f} %, "
                      f"optimal {100 * np.mean(ab <= 1e-9):5.1f} %, mean ΔJ {ab.mean():.3f}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer scenes and sizes")
    a = p.parse_args(argv)
    with threadpool_limits(limits=1):
        libs = ", ".join(f"{i['internal_api']} {i.get('num_threads')}" for i in threadpool_info()) or "none"
        print(f"# python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}; "
              f"threads pinned by threadpoolctl: {libs}")
        fig35()
        greedy_speed(a.quick)
        exact_speed(a.quick)
        gaps(a.quick)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
