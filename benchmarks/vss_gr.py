"""Speed of Geometrical Reconstruction (seed 000 §2, lp.vss) per image, against the adjustment on the
same data (issue 18, item 7: goals cube < 1 ms, t-stiffener < 2 ms per image).

    .venv/bin/python benchmarks/vss_gr.py                 # 300 GR runs, 30 adjustments per object
    .venv/bin/python benchmarks/vss_gr.py --repeats 1000 --adjust-repeats 50
    .venv/bin/python benchmarks/vss_gr.py --profile       # cProfile of GR on the noisy cube too
    .venv/bin/python benchmarks/vss_gr.py --compare DIR   # the GR rows against the lp/vss of DIR, same session

``--compare DIR`` (DIR a copy of another tree's ``lp/vss``, e.g. ``git archive main lp/vss | tar -x -C
/tmp/main``, then ``--compare /tmp/main/lp/vss``) runs the GR rows (``--gr-only``) in subprocesses,
alternately with DIR's ``lp.vss`` (the package's ``__path__`` pointed at DIR: the rest of lp is this
tree's) and with this tree's, ``--rounds`` times each, and prints both and the ratios (this / DIR,
from the lowest median and the fastest run over the rounds: the machine may be shared, a ratio in
one session is the figure to trust).

Setup: the Table 3/4 scenes of ``lp reproduce breuers`` (lp.experiments.breuers.make_scene: Table 4's
camera, f = 700 px, 512 × 512 px), the noise-free visible segments of the true object, the model of
fixtures/vss/model.opc. BLAS/OpenMP threads pinned to 1 (threadpoolctl). Timed, median over the
repeats (``time.perf_counter``), after one warm-up call each:

- ``planes``: the interpretation planes of the image (lp.vss.planes.planes_from_segments);
- ``GR``: lp.vss.engine.reconstruct on those planes (planes excluded), with the kσ contradiction
  tests (the default: the planes carry their covariance) and with the fixed tolerances
  (``GROptions(k_sigma=None)``); also on noisy images (σ = 1 px: draws 0 … N−1 of seed 2024 as in
  ``lp reproduce breuers``, ``--noise-draws N``, default 20), where the kσ tests have discrepancies
  to judge (noise-free, all are zero to round-off and the floor screen decides them without
  sensitivities); per draw the median and the fastest of ``--noisy-repeats`` runs, then over the
  draws the median of those medians (the figure the goal is judged on), the median of the fastest
  runs, and the slowest draw's median;
- ``planes + GR``: both (what "GR per image" costs from segments), noise-free and noisy (the goal:
  cube < 1 ms, t-stiffener < 2 ms, judged on both);
- ``pipeline``: lp.vss.reconstruct.reconstruct_views (planes, GR and the fit of the polyhedron to
  GR's vertices, i.e. everything up to the adjustment's start);
- ``adjustment``: the adjustment of the same segments (lp.vss.refine.adjust_reconstruction: points on
  the edges, cameras fixed, Levenberg–Marquardt), from GR's start and from the hand-made start of
  ``lp reproduce breuers`` (lp.experiments.breuers.initial_value), solve only — ``Problem.analyze``
  (kernel building, compiled once and cached) is not timed.

Prints a table per object with the times (ms), the ratio noisy / noise-free, the ratios adjustment /
(planes + GR), and whether the goals are met (noise-free and noisy); the last line is JSON.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

GOALS_MS = {"cube": 1.0, "t-stiffener": 2.0}
OBJECTS = ("cube", "t-stiffener")
#: the GR rows (--gr-only and --compare): key, label
GR_ROWS = (("planes", "planes (noise-free)"), ("gr", "GR, kσ tests, noise-free"),
           ("gr_fixed", "GR, fixed tolerances, noise-free"), ("planes_gr", "planes + GR, kσ, noise-free"),
           ("gr_noisy", "GR, kσ tests, noisy σ = 1 px"), ("planes_gr_noisy", "planes + GR, kσ, noisy σ = 1 px"),
           ("gr_noisy_fixed", "GR, fixed tol., noisy (stops early)"))


def _use_vss(path):
    """Point the lp.vss package at another tree's lp/vss (before any of its modules is imported)."""
    import lp.vss

    lp.vss.__path__[:] = [os.path.abspath(path)]


def _median_ms(fn, repeats):
    fn()  # warm-up
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * float(np.median(ts)), 1e3 * float(np.min(ts))


def _over_draws(per_draw):
    """(median of the per-draw medians, median of the per-draw fastest runs, slowest draw's median)."""
    med = [m for m, _ in per_draw]
    return float(np.median(med)), float(np.median([f for _, f in per_draw])), float(max(med))


def gr_bench(obj, kb, repeats, draws, noisy_repeats):
    """The GR rows of one object (module docstring): noise-free, and over ``draws`` noisy draws."""
    from lp.experiments.breuers import gr_segments, make_scene, trial_rng
    from lp.primitives.polyhedra import noisy_segments
    from lp.vss.engine import GROptions, reconstruct
    from lp.vss.planes import planes_from_segments
    from lp.vss.segments import Segment

    fixed = GROptions(k_sigma=None)
    sc = make_scene(obj)
    model = kb[obj]
    segs = tuple(Segment(k + 1, np.asarray(qa, float), np.asarray(qb, float)) for k, _, _, qa, qb in sc.segments)
    planes = planes_from_segments(sc.camera, segs, 1.0)
    res = reconstruct(model, planes)
    assert res.ok and not res.unknown.vertices, res.contradiction
    err = max(float(np.abs(res.vertices[v] - sc.poly.vertices(sc.truth)[v - 1]).max()) for v in res.vertices)
    out = {"object": obj, "segments": len(segs), "facts": len(res.facts), "vertex_error_mm": err}
    out["planes"] = _median_ms(lambda: planes_from_segments(sc.camera, segs, 1.0), repeats)
    out["gr"] = _median_ms(lambda: reconstruct(model, planes), repeats)
    out["gr_fixed"] = _median_ms(lambda: reconstruct(model, planes, fixed), repeats)
    out["planes_gr"] = _median_ms(lambda: reconstruct(model, planes_from_segments(sc.camera, segs, 1.0)), repeats)
    rows = {"gr_noisy": [], "planes_gr_noisy": [], "gr_noisy_fixed": []}
    ok = []
    for k in range(draws):
        e, q = noisy_segments(sc.segments, 1.0, trial_rng(2024, obj, 1.0, k))
        nsegs = gr_segments(e, q)
        noisy = planes_from_segments(sc.camera, nsegs, 1.0)
        ok.append(reconstruct(model, noisy).ok)
        rows["gr_noisy"].append(_median_ms(lambda: reconstruct(model, noisy), noisy_repeats))
        rows["planes_gr_noisy"].append(
            _median_ms(lambda: reconstruct(model, planes_from_segments(sc.camera, nsegs, 1.0)), noisy_repeats))
        rows["gr_noisy_fixed"].append(_median_ms(lambda: reconstruct(model, noisy, fixed), noisy_repeats))
    for key, per in rows.items():
        out[key] = _over_draws(per)
    out["noisy_ok"] = int(sum(ok))
    out["draws"] = draws
    return out


def adjust_bench(obj, kb, repeats, adjust_repeats):
    """The pipeline and the adjustment's rows of one object (noise-free segments)."""
    from lp.experiments.breuers import initial_value, make_scene
    from lp.primitives.polyhedra import PolyEdgePoints
    from lp.problem import Problem, SolveOptions
    from lp.sim.curves import camera_variables
    from lp.vss.reconstruct import Reconstruction, View, reconstruct_views
    from lp.vss.refine import adjust_reconstruction
    from lp.vss.segments import Segment

    sc = make_scene(obj)
    model = kb[obj]
    segs = tuple(Segment(k + 1, np.asarray(qa, float), np.asarray(qb, float)) for k, _, _, qa, qb in sc.segments)
    view = View(sc.camera, segs, 1.0)
    rec = reconstruct_views(model, [view])
    out = {"pipeline": _median_ms(lambda: reconstruct_views(model, [view]), repeats)}
    opts = SolveOptions(method="lm", max_iterations=100)
    adjust_reconstruction(rec, [view], opts)  # builds and caches the kernel
    hand = Reconstruction(rec.planes, rec.gr, rec.poly, type(rec.start)(initial_value(rec.poly), (), np.zeros((0, 3)),
                                                                         0.0, (), 0), None)

    def prepared(r):
        (ov,), values = camera_variables([sc.camera])
        e = np.repeat([s.edge - 1 for s in segs], 2)
        q = np.array([p for s in segs for p in (s.q1, s.q2)])
        obs = PolyEdgePoints(ov, r.poly, e, q, 1.0)
        an = Problem([obs], fixed=[ov.intrinsics, ov.pose]).analyze()
        values = values.copy()
        values[r.poly] = np.asarray(r.start.value, float)
        return an, values

    its = {}
    for name, r in (("adjust_from_gr", rec), ("adjust_from_hand", hand)):
        an, values = prepared(r)
        s = an.solve(values, opts)
        its[name] = int(s.iterations)
        out[name] = _median_ms(lambda an=an, values=values: an.solve(values, opts), adjust_repeats)
    out["adjust_full"] = _median_ms(lambda: adjust_reconstruction(rec, [view], opts, scale_by_sigma0=False),
                                    max(3, adjust_repeats // 5))
    out["iterations"] = its
    return out


def _fmt(x):
    return f"{x[0]:8.3f} ({x[1]:.3f})"


def _noisy(x):
    return f"{x[0]:8.3f} ({x[1]:.3f}; slowest draw {x[2]:.3f})"


def _goal(x, goal):
    return f"goal < {goal:g} ms: {'met' if x < goal else 'not met'}"


def _threads_line():
    libs = ", ".join(sorted({f"{i['internal_api']} {i['num_threads']}" for i in threadpool_info()})) or "none"
    return f"Python {platform.python_version()}, {platform.machine()}; BLAS/OpenMP threads pinned: {libs}"


def _compare(a, argv_rest):
    """--compare: the GR rows of DIR's lp.vss and of this tree's, alternately in subprocesses."""
    runs = {"base": [], "this": []}
    for _ in range(a.rounds):
        for which in ("base", "this"):
            cmd = [sys.executable, os.path.abspath(__file__), "--gr-only"] + argv_rest
            if which == "base":
                cmd += ["--vss-path", a.compare]
            res = subprocess.run(cmd, capture_output=True, text=True, check=True)
            runs[which].append(json.loads(res.stdout.strip().splitlines()[-1]))
    print(f"# GR rows: this tree against {a.compare} ({a.rounds} alternating rounds each, subprocesses; "
          f"the lowest median of the rounds, the fastest run of the rounds in brackets, ms; ratio = this / base)")
    with threadpool_limits(1):
        print(f"# {_threads_line()}")
    print(f"# noisy rows: over {a.noise_draws} draws of seed 2024 (σ = 1 px), {a.noisy_repeats} runs each: "
          "the median of the per-draw medians (the median of the per-draw fastest)\n")
    for obj in OBJECTS:
        print(f"## {obj}")
        for key, label in GR_ROWS:
            b = [min(r[obj][key][j] for r in runs["base"]) for j in (0, 1)]
            t = [min(r[obj][key][j] for r in runs["this"]) for j in (0, 1)]
            print(f"  {label:38s} base {b[0]:7.3f} ({b[1]:.3f})   this {t[0]:7.3f} ({t[1]:.3f})   "
                  f"ratio {t[0] / b[0]:.2f} ({t[1] / b[1]:.2f})")
        t = min(r[obj]["planes_gr_noisy"][0] for r in runs["this"])
        print(f"  this tree, noisy planes + GR: {_goal(t, GOALS_MS[obj])}\n")
    print(json.dumps(runs))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=300, help="GR runs per noise-free figure (default 300)")
    ap.add_argument("--noise-draws", type=int, default=20, help="noisy draws (σ = 1 px) per object (default 20)")
    ap.add_argument("--noisy-repeats", type=int, default=50, help="GR runs per noisy draw (default 50)")
    ap.add_argument("--adjust-repeats", type=int, default=30, help="adjustments per figure (default 30)")
    ap.add_argument("--profile", action="store_true", help="also print a cProfile of GR (kσ tests) on the noisy cube")
    ap.add_argument("--gr-only", action="store_true", help="the GR rows only, as one JSON line")
    ap.add_argument("--vss-path", help="import lp.vss from this directory (another tree's lp/vss)")
    ap.add_argument("--compare", metavar="DIR", help="the GR rows against DIR's lp/vss (module docstring)")
    ap.add_argument("--rounds", type=int, default=2, help="--compare: alternating rounds (default 2)")
    a = ap.parse_args(argv)
    if a.compare:
        rest = ["--repeats", str(a.repeats), "--noise-draws", str(a.noise_draws), "--noisy-repeats", str(a.noisy_repeats)]
        return _compare(a, rest)
    if a.vss_path:
        _use_vss(a.vss_path)
    from lp.experiments.breuers import KNOWLEDGE_BASE
    from lp.vss.models_toml import load_knowledge_base

    kb = load_knowledge_base(KNOWLEDGE_BASE)
    with threadpool_limits(1):
        if a.gr_only:
            print(json.dumps({obj: gr_bench(obj, kb, a.repeats, a.noise_draws, a.noisy_repeats) for obj in OBJECTS}))
            return None
        print(f"# GR per image vs the adjustment ({_threads_line()})")
        print(f"# noise-free: medians of {a.repeats} GR runs and {a.adjust_repeats} adjustments (fastest in "
              f"brackets), ms; noisy (σ = 1 px): {a.noise_draws} draws of seed 2024, {a.noisy_repeats} runs each: "
              "the median of the per-draw medians (the median of the per-draw fastest; the slowest draw's "
              "median)\n")
        results = []
        for obj in OBJECTS:
            r = gr_bench(obj, kb, a.repeats, a.noise_draws, a.noisy_repeats)
            r.update(adjust_bench(obj, kb, a.repeats, a.adjust_repeats))
            results.append(r)
            goal = GOALS_MS[obj]
            print(f"## {obj}: {r['segments']} segments, {r['facts']} facts, max vertex error "
                  f"{r['vertex_error_mm']:.2g} mm (noise-free)")
            print(f"  planes                         {_fmt(r['planes'])}")
            print(f"  GR, kσ tests (planes excluded) {_fmt(r['gr'])}")
            print(f"  GR, fixed tolerances           {_fmt(r['gr_fixed'])}")
            print(f"  planes + GR (kσ tests)         {_fmt(r['planes_gr'])}   {_goal(r['planes_gr'][0], goal)}")
            print(f"  GR, kσ tests, noisy σ = 1 px   {_noisy(r['gr_noisy'])}   "
                  f"({r['noisy_ok']}/{r['draws']} draws without a contradiction)")
            print(f"  GR, fixed tol., noisy σ = 1 px {_noisy(r['gr_noisy_fixed'])}   (stops early on a contradiction)")
            print(f"  planes + GR, noisy σ = 1 px    {_noisy(r['planes_gr_noisy'])}   "
                  f"{_goal(r['planes_gr_noisy'][0], goal)}")
            print(f"  noisy / noise-free (planes + GR): {r['planes_gr_noisy'][0] / r['planes_gr'][0]:.2f}")
            print(f"  pipeline (planes, GR, fit)     {_fmt(r['pipeline'])}")
            it = r["iterations"]
            print(f"  adjustment solve, GR start     {_fmt(r['adjust_from_gr'])}   ({it['adjust_from_gr']} iterations)")
            print(f"  adjustment solve, hand start   {_fmt(r['adjust_from_hand'])}   ({it['adjust_from_hand']} iterations)")
            print(f"  adjustment incl. analyze       {_fmt(r['adjust_full'])}")
            print(f"  ratio adjustment (hand start) / (planes + GR): {r['adjust_from_hand'][0] / r['planes_gr'][0]:.1f}; "
                  f"(GR start) / (planes + GR): {r['adjust_from_gr'][0] / r['planes_gr'][0]:.1f}\n")
        if a.profile:
            import cProfile
            import pstats

            from lp.experiments.breuers import gr_segments, make_scene, trial_rng
            from lp.primitives.polyhedra import noisy_segments
            from lp.vss.engine import reconstruct
            from lp.vss.planes import planes_from_segments

            sc = make_scene("cube")
            e, q = noisy_segments(sc.segments, 1.0, trial_rng(2024, "cube", 1.0, 0))
            planes = planes_from_segments(sc.camera, gr_segments(e, q), 1.0)
            pr = cProfile.Profile()
            pr.enable()
            for _ in range(200):
                reconstruct(kb["cube"], planes)
            pr.disable()
            pstats.Stats(pr).sort_stats("tottime").print_stats(15)
    print(json.dumps({r["object"]: {k: round(r[k][0], 4) for k in ("planes", "gr", "gr_fixed", "planes_gr", "gr_noisy",
                                                                    "planes_gr_noisy", "gr_noisy_fixed", "pipeline",
                                                                    "adjust_from_hand", "adjust_from_gr")}
                      for r in results}))
    return None


if __name__ == "__main__":
    main()
