"""Many Monte-Carlo trials at once (issue 23's figures): the README's main job (fixtures/table11.toml) as
TRIALS trials of ``lp montecarlo``, in this process and on Dask with 1 and 2 workers, against today's
serial loop (another checkout's ``lp``) in the same run.

    .venv/bin/python benchmarks/montecarlo_scale.py                  # 1000 trials
    .venv/bin/python benchmarks/montecarlo_scale.py --trials 200 --baseline /path/to/old/.venv/bin/python

Every mode runs as its own process, the way a user runs it (``lp montecarlo SCENE --trials N -q --json``),
after one warm-up that fills the kernel cache, so no mode pays for compiling:

* ``serial loop (baseline)``: ``--baseline PYTHON``'s ``python -m lp.cli montecarlo`` (a checkout before
  lp.jobs; its own defaults), only when given;
* ``in-process``: ``--workers 1`` (no Dask);
* ``Dask, 1 worker`` and ``Dask, 2 workers``: on local clusters this script starts beforehand and names by
  ``--scheduler``, so the ratio is the trials' scaling alone, without the cluster's start;
* ``lp montecarlo --workers 2``: what a user types, the cluster's start included.

Inside each job BLAS/OpenMP run on one thread (lp.jobs); the in-process mode pins them too (lp's solver does).
Prints wall and CPU seconds, per-trial cost (the median trial, and a worker's first trial, which carries its
set-up: the simulation, the analysis and loading the kernels), the speed-up from 1 to 2 workers, whether the
estimates are bit-identical across modes, and what 1,000,000 trials on 100 workers would take from these
figures. The machine has 2 cores: Dask's scheduler and the client share them with the 2 workers.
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


def run(cmd, env=None):
    """(wall s, CPU s of the children, returncode, stderr tail) of a command, run from a temporary folder
    (so that ``python -m lp.cli`` imports the interpreter's installed lp, not the one in the current folder)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tempfile.gettempdir())
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, out.returncode, out.stderr.strip().splitlines()[-3:]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=1000)
    p.add_argument("--scene", default=str(ROOT / "fixtures" / "table11.toml"), type=lambda x: str(Path(x).resolve()))
    p.add_argument("--baseline", metavar="PYTHON", help="a python whose lp is the checkout to compare with")
    p.add_argument("--repeats", type=int, default=1,
                   help="run the modes this many times, interleaved (the host is noisy); medians are printed")
    args = p.parse_args(argv)

    from importlib.metadata import version

    import logging

    from distributed import LocalCluster

    lp = [sys.executable, "-m", "lp.cli", "montecarlo", args.scene, "--trials", str(args.trials), "-q"]
    print(f"# {args.trials} Monte-Carlo trials of {Path(args.scene).name}; Python {platform.python_version()}, "
          f"{platform.machine()} {platform.processor() or ''}, {os.cpu_count()} CPUs; lp {version('lp-photogrammetry')}, "
          f"numpy {version('numpy')}, dask {version('dask')}, distributed {version('distributed')}; BLAS threads 1 per job")
    tmp = Path(tempfile.mkdtemp(prefix="lp-mc-scale-"))
    warm = run([sys.executable, "-m", "lp.cli", "montecarlo", args.scene, "--trials", "3", "-q", "--workers", "1"])
    print(f"# warm-up (kernel cache): {warm[0]:.1f} s")
    rows, docs = [], {}
    if args.baseline:
        wall, cpu, rc, err = run([args.baseline, "-m", "lp.cli", "montecarlo", args.scene, "--trials",
                                  str(args.trials), "-q", "--json", str(tmp / "base.json")])
        rows.append(("serial loop (baseline)", wall, cpu, rc, err))
        if rc == 0:
            docs["serial loop (baseline)"] = json.loads((tmp / "base.json").read_text())
    modes = [("in-process (--workers 1)", ["--workers", "1"], None)]
    for n in (1, 2):
        modes.append((f"Dask, {n} worker{'s' if n > 1 else ''} (cluster started before)", None, n))
    modes.append(("lp montecarlo --workers 2 (cluster start included)", ["--workers", "2"], None))
    walls: dict = {}
    for rep in range(args.repeats):
        for name, extra, cluster_workers in modes:
            js = tmp / f"{name[:8].replace(' ', '_')}-{rep}.json"
            if cluster_workers is None:
                wall, cpu, rc, err = run(lp + extra + ["--json", str(js)])
            else:
                with LocalCluster(n_workers=cluster_workers, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=logging.ERROR) as cluster:
                    wall, cpu, rc, err = run(lp + ["--scheduler", cluster.scheduler_address, "--json", str(js)])
            walls.setdefault(name, []).append(wall)
            if rep == 0:
                rows.append((name, wall, cpu, rc, err))
            if rc == 0:
                docs[name] = json.loads(js.read_text())
    if args.repeats > 1:
        import statistics

        rows = [(n, statistics.median(walls[n]) if n in walls else w, c, rc, e) for n, w, c, rc, e in rows]
        print("# walls per mode over the repeats (s): "
              + "; ".join(f"{n}: {', '.join(f'{w:.1f}' for w in ws)}" for n, ws in walls.items()))
    print(f"\n| mode | wall s{' (median)' if args.repeats > 1 else ''} | CPU s (client, first run) | per trial, median ms | a worker's first trial s | trials/s |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, wall, cpu, rc, err in rows:
        d = docs.get(name)
        if d is None:
            print(f"| {name} | failed (exit {rc}): {' / '.join(err)} | | | | |")
            continue
        t = d.get("timing") or {}
        med = t.get("trial_s_median")
        first = t.get("trial_s_first")
        print(f"| {name} | {wall:.1f} | {cpu:.1f} | {'' if med is None else f'{1000 * med:.0f}'} | "
              f"{'' if first is None else f'{first:.2f}'} | {args.trials / wall:.1f} |")
    # bit-identical estimates across the modes of this checkout
    ours = [n for n in docs if n != "serial loop (baseline)"]
    same = len({json.dumps([(r["name"], r["empirical_std"], r["bias"]) for r in docs[n]["rows"]]) for n in ours}) == 1 \
        and len({json.dumps(docs[n]["sigma0"]) for n in ours}) == 1
    print(f"\nestimates bit-identical across {len(ours)} modes of this checkout: {'yes' if same else 'NO'}")
    wall = {n: w for n, w, *_ in rows}
    d1, d2 = modes[1][0], modes[2][0]
    if d1 in docs and d2 in docs:
        print(f"speed-up from 1 to 2 Dask workers: {wall[d1] / wall[d2]:.2f}x (goal >= 1.8)")
    cli2 = modes[3][0]
    if cli2 in docs:
        ok = "met" if wall[cli2] < 60 else "not met"
        print(f"`lp montecarlo --trials {args.trials} --workers 2`: {wall[cli2]:.1f} s (goal < 60 s for 1000 trials: {ok})")
    if "serial loop (baseline)" in docs and cli2 in docs:
        print(f"against the baseline's serial loop: {wall['serial loop (baseline)'] / wall[cli2]:.1f}x faster")
    if d2 in docs:
        t = docs[d2]["timing"]
        med, first = t["trial_s_median"], t["trial_s_first"]
        est = first + 1e6 * med / 100
        print(f"1,000,000 trials on 100 workers (this machine's per-trial cost, scaling as from 1 to 2 workers, "
              f"batches of ~{max(1, 1_000_000 // 2000)} trials per task): about {est / 60:.0f} min "
              f"({first:.1f} s set-up per worker + 1e6 x {1000 * med:.0f} ms / 100)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
