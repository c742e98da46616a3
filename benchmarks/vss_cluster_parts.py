"""Clustering real object parts (lp.vss.scenery; issue 19 item 6): the decisions and the methods.

    .venv/bin/python benchmarks/vss_cluster_parts.py           # about 1-2 min
    .venv/bin/python benchmarks/vss_cluster_parts.py --quick   # about 20 s

Scene: k t-stiffeners (Table 1's model, fixtures/vss/models.toml; the design with length 6000 mm
(the design's 3000 mm is the lower bound of distance(1, 2, 3000, 15000), which noise would break),
height 1000 mm, 250 mm flanges) side by side, 2 per row (2000 mm apart across, 8000 mm along),
each seen as 5 object parts built from the true geometry: each part shows 2-4 of the 7 edges
(random subsegments, 50-100 % of the edge) and each end vertex of a shown edge with probability
0.5, every point with 0.5 mm of Gaussian noise (more breaks the 2° direction tolerance on the
250 mm flanges) (seeded; lp labels each part under the
identity association: the parts' labels are the true ones). Prints, with BLAS/OpenMP threads
pinned to 1 (threadpoolctl):

1. one OPC decision (median of 200): a pair of one stiffener (fits), of two neighbouring
   stiffeners (fails), with A inserted once (``data_a``, as the bridge does);
2. greedy clustering of 50 parts (10 stiffeners × 5): with the full table (distance scale "max",
   every pair decided in both orders) and lazily (scale given, only p1's row and compare(M, p2)),
   the decisions counted, time including every decision and insertion; the adjusted Rand index
   against the truth;
3. the exact method (ILP, w = 0.5; the ARI also at w = 1) on 10 … 200 parts (2 … 40
   stiffeners), the table's time apart, and comprehensive and exhaustive where they run.

Goal (issue 19): greedy clustering of 50 parts < 1 s.
"""
from __future__ import annotations

import argparse
import platform
import sys
import time
import timeit
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lp.errors import InputError  # noqa: E402
from lp.vss.compatibility import compatible, insert  # noqa: E402
from lp.vss.models_toml import read_models_toml  # noqa: E402
from lp.vss.parts import ObjectPart, PartEdge, PartVertex  # noqa: E402
from lp.vss.polyhedron import design_vertices  # noqa: E402
from lp.vss.scenery import PartsProblem, cluster_parts  # noqa: E402

KB = read_models_toml(ROOT / "fixtures" / "vss" / "models.toml")
MODEL = KB["t-stiffener"]


def stiffener_parts(k, per, seed, noise=0.5, pitch=(8000.0, 2000.0), length=6000.0):
    """k t-stiffeners (2 per row) seen in ``per`` parts each (module docstring); returns the parts
    and the true object of each."""
    rng = np.random.default_rng(seed)
    true = design_vertices(MODEL, {"length": length})
    parts, owner = [], []
    for s in range(k):
        off = np.array([pitch[0] * (s % 2), pitch[1] * (s // 2), 0.0])
        V = true + off
        for j in range(per):
            ne = int(rng.integers(2, 5))
            edges = sorted(rng.choice(7, ne, replace=False) + 1)
            es, vs = [], {}
            for e in edges:
                a, b = (V[v - 1] for v in MODEL.edge_vertices[e - 1])
                t0 = rng.uniform(0.0, 0.5)
                t1 = min(1.0, t0 + rng.uniform(0.5, 0.9))
                es.append(PartEdge(int(e), a + t0 * (b - a) + rng.normal(0, noise, 3),
                                   a + t1 * (b - a) + rng.normal(0, noise, 3)))
                for v in MODEL.edge_vertices[e - 1]:
                    if v not in vs and rng.random() < 0.5:
                        vs[v] = PartVertex(int(v), V[v - 1] + rng.normal(0, noise, 3))
            parts.append(ObjectPart("t-stiffener", tuple(es), tuple(vs[v] for v in sorted(vs)),
                                    name=f"{s + 1}.{j + 1}"))
            owner.append(s)
    return parts, np.array(owner)


def adjusted_rand(a, b):
    """The adjusted Rand index of two labelings (Hubert and Arabie)."""
    from math import comb
    a, b = np.asarray(a), np.asarray(b)
    ua, ia = np.unique(a, return_inverse=True)
    ub, ib = np.unique(b, return_inverse=True)
    M = np.zeros((len(ua), len(ub)), int)
    np.add.at(M, (ia, ib), 1)
    s = sum(comb(int(x), 2) for x in M.ravel())
    sa = sum(comb(int(x), 2) for x in M.sum(1))
    sb = sum(comb(int(x), 2) for x in M.sum(0))
    e = sa * sb / comb(len(a), 2)
    mx = 0.5 * (sa + sb)
    return 1.0 if mx == e else (s - e) / (mx - e)


def labels_of(res, n):
    lab = np.zeros(n, int)
    for k, c in enumerate(res.clusters):
        lab[list(c)] = k
    return lab


def median_us(fn, repeats):
    """Median wall time (µs) of ``repeats`` calls after a warm-up (timeit, one call per sample)."""
    timeit.repeat(fn, number=1, repeat=min(20, repeats))
    return 1e6 * float(np.median(timeit.repeat(fn, number=1, repeat=repeats)))


def timed(fn, repeats=3):
    """(best wall time, best CPU time of this process, result) of ``repeats`` runs; the CPU time
    is the steadier figure on a shared machine."""
    best, cpu, out = np.inf, np.inf, None
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        best, cpu = min(best, time.perf_counter() - t), min(cpu, time.process_time() - c)
    return best, cpu, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    print(f"# lp vss clustering of real parts (python {platform.python_version()}, numpy {np.__version__}, "
          f"{platform.machine()}; BLAS/OpenMP threads pinned to 1 by threadpoolctl)")
    with threadpool_limits(limits=1):
        parts, owner = stiffener_parts(10, 5, seed=1)
        a, b = parts[0], parts[1]
        c = next(p for p, o in zip(parts, owner) if o == 2)          # the neighbour across, 2000 mm away
        da = insert(MODEL, a)[0]
        assert compatible(MODEL, a, b).compatible and not compatible(MODEL, a, c).compatible
        print("\n## 1. one decision (median of 200, µs)")
        print(f"  same stiffener, fits:             {median_us(lambda: compatible(MODEL, a, b), 200):8.0f}")
        print(f"  same, A inserted once:            {median_us(lambda: compatible(MODEL, a, b, data_a=da), 200):8.0f}")
        print(f"  neighbouring stiffeners, fails:   {median_us(lambda: compatible(MODEL, a, c), 200):8.0f}")
        print(f"  same, A inserted once:            {median_us(lambda: compatible(MODEL, a, c, data_a=da), 200):8.0f}")
        print(f"  insert(A) alone:                  {median_us(lambda: insert(MODEL, a), 200):8.0f}")

        print("\n## 2. greedy on 50 parts (10 t-stiffeners × 5 parts), time incl. every decision; best of 3")
        print(f"  {'seed':>4} {'mode':>6} {'wall s':>7} {'CPU s':>6} {'decisions':>9} {'inserts':>7} {'clusters':>8} {'ARI':>5}")
        for seed in (1, 2, 3) if not args.quick else (1,):
            parts, owner = stiffener_parts(10, 5, seed=seed)
            for mode, scale in (("full", "max"), ("lazy", 3000.0)):
                t, c, res = timed(lambda: cluster_parts(parts, KB, 0.5, "greedy", distance_scale=scale))
                print(f"  {seed:4d} {mode:>6} {t:7.3f} {c:6.3f} {res.n_decisions:9d} {res.n_inserts:7d} {len(res.clusters):8d} "
                      f"{adjusted_rand(labels_of(res, len(parts)), owner):5.2f}")
        print("  goal: < 1 s")

        print("\n## 3. exact (ILP, w = 0.5) and the others, time incl. the table; one run each")
        print(f"  {'n':>4} {'table s':>8} {'decisions':>9} {'exact s':>8} {'ARI':>5} {'compr. s':>8} {'ARI':>5} "
              f"{'exhaust. s':>10} {'ARI w=1':>7}")
        for k in (2, 4, 10, 20) if args.quick else (2, 4, 10, 20, 40):
            parts, owner = stiffener_parts(k, 5, seed=7)
            n = len(parts)
            pp = PartsProblem(parts, KB)
            t0 = time.perf_counter()
            pp.table()
            tt = time.perf_counter() - t0
            t1 = time.perf_counter()
            rx = cluster_parts(parts, KB, 0.5, "exact", pp=pp)
            te = time.perf_counter() - t1
            r1 = cluster_parts(parts, KB, 1.0, "exact", pp=pp)
            t2 = time.perf_counter()
            try:
                rc = cluster_parts(parts, KB, 0.5, "comprehensive", pp=pp)
                tc = f"{time.perf_counter() - t2:8.3f} {adjusted_rand(labels_of(rc, n), owner):5.2f}"
            except InputError:                       # a row of more than max_row = 16 parts
                tc = f"{'row>16':>8} {'-':>5}"
            th = "-"
            if n <= 10:
                t3 = time.perf_counter()
                rh = cluster_parts(parts, KB, 0.5, "exhaustive", pp=pp)
                th = f"{time.perf_counter() - t3:.2f}"
                assert abs(rh.objective - rx.objective) <= 1e-9 * max(1.0, rx.objective)
            print(f"  {n:4d} {tt:8.3f} {pp.n_decisions:9d} {te:8.3f} {adjusted_rand(labels_of(rx, n), owner):5.2f} "
                  f"{tc} {th:>10} "
                  f"{adjusted_rand(labels_of(r1, n), owner):7.2f}")


if __name__ == "__main__":
    main()
