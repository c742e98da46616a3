"""Benchmark: the convergence basin of the seed-000 adjustment (issue 18, item 4) on the Table 3/4
setups of ``lp reproduce breuers``: start error against success rate, per start provider
(lp.experiments.breuers_basin; docs/vss.md, "The convergence basin").

    .venv/bin/python benchmarks/breuers_basin.py                 # 40 trials per level, variance 1 px²
    .venv/bin/python benchmarks/breuers_basin.py --trials 100 --variance 2

Prints the trial counts, the BLAS threads (pinned to 1 with threadpoolctl), the markdown table, the
failure counts per row, the basin with and without GR (GR's start on the same images: its start error
against the perturbed levels' and its success rate), the wall time, and as the last line the rows
(perturbed, noisy true vertices, GR) as JSON.
"""
from __future__ import annotations

import argparse
import json
import time

from threadpoolctl import threadpool_info, threadpool_limits

from lp.experiments.breuers_basin import (LEVELS, SUCCESS_SIGMAS, gr_comparison_table, markdown_table, run_basin,
                                          run_gr_basin)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=40, help="trials per object and level (default 40)")
    ap.add_argument("--variance", type=float, default=1.0, help="image noise variance, px² (default 1)")
    ap.add_argument("--seed", type=int, default=1818)
    args = ap.parse_args(argv)
    with threadpool_limits(limits=1):
        blas = ", ".join(f"{i.get('internal_api')} {i.get('num_threads')} thread(s)" for i in threadpool_info())
        print(f"BLAS pinned: {blas}")
        print(f"trials per object and level: {args.trials}; levels: {len(LEVELS)}; image variance {args.variance:g} px²; "
              f"success: converged and every vertex within {SUCCESS_SIGMAS:g} σ_v of the truth-start solution")
        t = time.perf_counter()
        rows = run_basin(trials=args.trials, variance=args.variance, seed=args.seed)
        wall = time.perf_counter() - t
        t = time.perf_counter()
        gr_rows = run_gr_basin(trials=args.trials, variance=args.variance, seed=args.seed)
        wall_gr = time.perf_counter() - t
    print()
    print(markdown_table(rows))
    print("failures (counted trials: no start / adjustment raised / not converged / other minimum):")
    for r in rows:
        other = r.references - r.success
        if other:
            print(f"  {r.object:<12} {r.level.label:<12} {r.provider:<20} {r.no_start} / {r.raised} / "
                  f"{r.not_converged} / {r.wrong_minimum}")
    print("\nwith and without GR (start error: RMS vertex distance from the truth, % of the largest dimension; "
          "GR's start is the polyhedron fitted to GR's vertices on the same images):\n")
    print(gr_comparison_table([r for r in rows if r.provider == "perturbed"], gr_rows))
    for r in gr_rows:
        if r.references - r.success:
            print(f"  GR {r.object}: no start / raised / not converged / other minimum: {r.no_start} / {r.raised} / "
                  f"{r.not_converged} / {r.wrong_minimum}")
    print(f"\nwall time {wall:.1f} s for {sum(r.references for r in rows)} adjustments from provider starts "
          f"(+ {len({r.object for r in rows}) * args.trials} from the truth); GR rows {wall_gr:.1f} s")
    print(json.dumps([r.to_dict() for r in rows + gr_rows]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
