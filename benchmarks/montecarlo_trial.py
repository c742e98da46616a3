"""Benchmark: the cost of one Monte-Carlo trial (lp.sim.montecarlo) and the study's fixed cost.

Fixed: :class:`lp.sim.montecarlo.MonteCarloStudy` (the noise-free simulation, the analysis, the kernels;
warm kernel cache) and its first trial. Per trial: :meth:`MonteCarloStudy.trial` (noise draw, pixels
replaced, solve, estimates). Baseline in the same run: the per-trial work before issue 22, a new
Problem analysed for every trial (its kernels memoised, its priors and presented-quantity functions
rebuilt), on the same noise. BLAS threads pinned to 1 (threadpoolctl) and LP_THREADS=1 unless
``--threads`` is given.

    .venv/bin/python benchmarks/montecarlo_trial.py --trials 20
    .venv/bin/python benchmarks/montecarlo_trial.py --scene fixtures/default.toml

The machine may be shared: medians (and the fastest) of the trials are printed. The last line is JSON.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="fixtures/table11.toml")
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1, help="BLAS and kernel threads (default 1)")
    args = ap.parse_args(argv)
    os.environ.setdefault("LP_THREADS", str(args.threads))
    import numpy as np
    import casadi
    import scipy
    from threadpoolctl import threadpool_info, threadpool_limits

    import lp.sim.montecarlo as M
    from lp.problem import Problem

    print(f"python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
          f"casadi {casadi.__version__}, {os.cpu_count()} CPUs, {platform.processor() or platform.machine()}")
    print(f"BLAS threads pinned to {args.threads} (threadpoolctl: "
          f"{', '.join(sorted({i['internal_api'] for i in threadpool_info()}))}), LP_THREADS={os.environ['LP_THREADS']}; "
          "the machine may be shared: medians of the trials")
    with threadpool_limits(args.threads):
        t0 = time.perf_counter()
        study = M.MonteCarloStudy(args.scene)
        t_setup = time.perf_counter() - t0
        t0 = time.perf_counter()
        study.trial(1000)
        t_first = time.perf_counter() - t0
        new, old, diff = [], [], 0.0
        for k in range(args.trials):
            seed = 1001 + k
            t0 = time.perf_counter()
            out = study.trial(seed)
            new.append(time.perf_counter() - t0)
            # baseline: the per-trial work before (a new problem analysed per trial, same noise)
            t0 = time.perf_counter()
            rng = np.random.default_rng(seed)
            obs = [M.renoised(o, None, study.sigma) for o in study.observations]
            for o, q0 in zip(obs, study.clean):
                o.q[...] = q0 + rng.normal(0.0, study.sigma, size=q0.shape)
            prob = Problem(obs, study.problem.priors, fixed=study.problem.fixed, equal=study.problem.equal)
            sol = prob.analyze().solve(study.initial, study.solver)
            from lp.kernels import present_function
            for var in {v for v, *_ in study.layout}:
                chart = var.chart(study.truth[var])
                present_function(var, chart)(sol.values[var])
            old.append(time.perf_counter() - t0)
            if not isinstance(out, M.MonteCarloFailure) and sol.converged:  # the same estimates
                e_old, _ = study.estimates(sol)
                diff = max(diff, float(np.max(np.abs(e_old - out[0]))))
    med_new, med_old = float(np.median(new)), float(np.median(old))
    print(f"scene {args.scene}: fixed {t_setup:.2f} s (study: simulation, analysis) + first trial {t_first:.3f} s")
    print(f"{'per trial':<28} {'median ms':>10} {'fastest ms':>11}")
    print(f"{'MonteCarloStudy.trial':<28} {med_new * 1e3:10.1f} {min(new) * 1e3:11.1f}")
    print(f"{'before (analyze per trial)':<28} {med_old * 1e3:10.1f} {min(old) * 1e3:11.1f}")
    print(f"ratio before / now (same run): {med_old / med_new:.2f}; largest difference of the estimates {diff:.1e}")
    print(json.dumps({"scene": args.scene, "fixed_s": round(t_setup, 3), "first_trial_s": round(t_first, 3),
                      "trial_ms": round(med_new * 1e3, 2), "before_trial_ms": round(med_old * 1e3, 2),
                      "ratio": round(med_old / med_new, 2), "threads": args.threads}))


if __name__ == "__main__":
    main()
