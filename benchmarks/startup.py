"""Benchmark: what a user waits for at the command line (issue 22, goals 1 and 7).

    .venv/bin/python benchmarks/startup.py                 # 5 repeats of everything
    .venv/bin/python benchmarks/startup.py --repeats 9 --no-step
    .venv/bin/python benchmarks/startup.py --baseline /tmp/lp-main   # the same, against another copy of lp

``--baseline DIR``: a copy of the repository (``git archive main | tar -x -C DIR``, then
``ln -s ../primitives DIR/lp/primitives`` and ``ln -s ../calibration DIR/lp/calibration``, as the
package's ``package-dir`` maps them) run by the same interpreter with ``PYTHONPATH=DIR``, each
measurement alternating with this tree's, so that the ratio ``baseline / this`` comes from one run.
Every process runs in a temporary directory (absolute paths), so that the current directory does not
decide which ``lp`` is imported.

Each figure is the median (and the fastest) of ``--repeats`` fresh processes, wall seconds:

- ``lp --help``, ``lp COMMAND --help`` for every command, ``python -c "import lp"``, ``import lp.solution``,
  ``import lp.cli`` (goal: each ``--help`` < 0.5 s);
- the README main job warm (kernel cache filled by one untimed run first):
  ``lp adjust fixtures/table11.toml --json J --html H --step S`` (``--no-step``: without the STEP file),
  as a whole (goal ≤ 3 s) and split, in one fresh process per repeat that does what ``lp adjust`` does
  with a clock between the stages: imports (the modules ``lp adjust`` ends up using: CLI, scene, solver,
  cadquery/OpenCascade, matplotlib), scene load without the simulation, HLR sampling (the scene's
  ``[simulate]``: hidden-line removal and the visible samples), kernels (``Problem.analyze()``: building
  and loading the compiled kernels), solve, report (the report, its text, JSON and HTML; goal HTML
  ≤ 0.5 s, printed on its own) and the STEP export. The stage times come from the process's own clock
  (``time.perf_counter``); the modules stay as lazy as they are in ``lp adjust``, so the "imports" line
  holds what each stage would otherwise import on first use.

The run is under ``OPENBLAS_NUM_THREADS``/``OMP_NUM_THREADS`` as the caller set them (printed), like a
user's shell; lp pins its own small algebra with ``lp.threads.blas_threads``. The header prints the
versions, the CPU and the load average: the machine may be shared with other jobs, so compare figures
of one run (the ``--help`` lines against ``python -c pass``, the stages against each other). The last
line is JSON with every median.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = ("adjust", "montecarlo", "calibrate", "reproduce", "simulate", "measure", "recognize", "vss")

#: the staged README job, run with ``python -c`` in a fresh process; prints one JSON line of stage seconds
STAGED = r'''
import json, sys, time
t0 = time.perf_counter()
marks = {}
def mark(name):
    global t0
    t = time.perf_counter(); marks[name] = marks.get(name, 0.0) + t - t0; t0 = t
from lp.scene import load_scene
import lp.cli.adjust, lp.scene.sections, lp.problem, lp.solution, lp.report
import lp.primitives.cad                                   # cadquery / OpenCascade
from matplotlib.figure import Figure                       # noqa: F401  the HTML's figures
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: F401
mark("imports")
import lp.scene.parts as parts
import lp.scene.observations as observations
inner = parts.simulate_parts
def timed_simulate(*a, **k):
    mark("scene load")
    out = inner(*a, **k)
    mark("HLR sampling")
    return out
parts.simulate_parts = timed_simulate
scene = load_scene(sys.argv[1])
mark("scene load")
analyzed = scene.problem().analyze()
mark("kernels")
sol = analyzed.solve(scene.initial_values(), scene.solver)
mark("solve")
rep = scene.report(sol)
rep.to_text(); rep.to_json(sys.argv[2])
mark("report (text, JSON)")
rep.to_html(sys.argv[3])
mark("report HTML")
if len(sys.argv) > 4:
    scene.export_parts(sol, step=sys.argv[4])
    mark("STEP")
print(json.dumps(marks))
'''


def environ(pythonpath: str | None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    return env


def timed(cmd, repeats: int, envs: dict, cwd) -> dict[str, list[float]]:
    """Wall seconds of ``repeats`` runs of ``cmd`` under each environment of ``envs``, alternating."""
    out = {k: [] for k in envs}
    for _ in range(repeats):
        for k, env in envs.items():
            t = time.perf_counter()
            subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False, env=env, cwd=cwd)
            out[k].append(time.perf_counter() - t)
    return out


def header() -> None:
    from lp.environment import environment

    env = environment()
    pk = env["packages"]
    print(f"python {env['python']}; numpy {pk.get('numpy')}, scipy {pk.get('scipy')}, casadi {pk.get('casadi')}, "
          f"cadquery {pk.get('cadquery')}, matplotlib {pk.get('matplotlib')}")
    print(f"cpu {env['cpu']}, cores {env['cores']}; load average {os.getloadavg()}")
    print("BLAS: " + "; ".join(f"{b['internal_api']} {b.get('version')} {b['num_threads']} threads" for b in env["blas"])
          + f"; OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, "
            f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}")
    print("the machine may be shared: compare the figures of one run")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-step", action="store_true", help="the README job without --step")
    ap.add_argument("--baseline", metavar="DIR", help="another copy of the repository to compare with (see above)")
    args = ap.parse_args()
    header()
    py = sys.executable
    lp_bin = str(Path(py).with_name("lp"))
    lp_cmd = [lp_bin] if Path(lp_bin).exists() else [py, "-m", "lp.cli"]
    envs = {"this": environ(None)}
    if args.baseline:
        envs["baseline"] = environ(str(Path(args.baseline).resolve()))
    rows, figures = [], {}

    def row(label, ts: dict):
        rows.append((label, {k: (statistics.median(v), min(v)) for k, v in ts.items()}))
        figures[label] = {k: round(statistics.median(v), 3) for k, v in ts.items()}

    scene = str(ROOT / "fixtures" / "table11.toml")
    with tempfile.TemporaryDirectory() as tmp:
        row("python -c pass", timed([py, "-c", "pass"], args.repeats, envs, tmp))
        for mod in ("lp", "lp.solution", "lp.cli"):
            row(f"import {mod}", timed([py, "-c", f"import {mod}"], args.repeats, envs, tmp))
        row("lp --help", timed(lp_cmd + ["--help"], args.repeats, envs, tmp))
        for c in COMMANDS:
            row(f"lp {c} --help", timed(lp_cmd + [c, "--help"], args.repeats, envs, tmp))

        out = {k: str(Path(tmp) / f"table11.{k}") for k in ("json", "html", "step")}
        job = lp_cmd + ["adjust", scene, "--quiet", "--json", out["json"], "--html", out["html"]]
        if not args.no_step:
            job += ["--step", out["step"]]
        for env in envs.values():  # fills the kernel cache
            subprocess.run(job, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp, env=env)
        row("README job (warm)", timed(job, args.repeats, envs, tmp))
        staged = [py, "-c", STAGED, scene, out["json"], out["html"]] + ([] if args.no_step else [out["step"]])
        stages: dict[str, dict[str, list[float]]] = {}
        for _ in range(args.repeats):
            for k, env in envs.items():
                res = subprocess.run(staged, capture_output=True, text=True, cwd=tmp, env=env)
                if res.returncode != 0:
                    print(res.stderr[-2000:], file=sys.stderr)
                    return 1
                marks = json.loads(res.stdout.strip().splitlines()[-1])
                marks["stages, sum"] = sum(marks.values())
                for stage, v in marks.items():
                    stages.setdefault(stage, {e: [] for e in envs}).setdefault(k, []).append(v)
        for stage, ts in stages.items():
            row(f"  stage: {stage}", ts)

    names = list(envs)
    head = f"{'what':<36}" + "".join(f" {n + ' median s':>18} {n + ' fastest':>15}" for n in names)
    print("\n" + head + (f" {'baseline/this':>14}" if len(names) > 1 else ""))
    for label, per in rows:
        line = f"{label:<36}" + "".join(f" {per[n][0]:>18.3f} {per[n][1]:>15.3f}" for n in names if n in per)
        if len(names) > 1 and all(n in per for n in names):
            line += f" {per['baseline'][0] / per['this'][0]:>14.2f}"
        print(line)
    this = {k: v["this"] for k, v in figures.items() if "this" in v}
    helps = [v for k, v in this.items() if k.endswith("--help")]
    print(f"\nthis tree: slowest --help {max(helps):.3f} s (goal < 0.5 s); README job warm "
          f"{this['README job (warm)']:.3f} s (goal <= 3 s); HTML {this.get('  stage: report HTML', float('nan')):.3f} s "
          f"(goal <= 0.5 s)")
    print(json.dumps(figures))
    return 0

if __name__ == "__main__":
    raise SystemExit(main())
