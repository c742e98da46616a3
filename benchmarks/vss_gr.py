"""Speed of Geometrical Reconstruction (seed 000 §2, lp.vss) per image, against the adjustment on the
same data (issue 18, item 7: goals cube < 1 ms, t-stiffener < 2 ms per image).

    .venv/bin/python benchmarks/vss_gr.py                 # 300 GR runs, 30 adjustments per object
    .venv/bin/python benchmarks/vss_gr.py --repeats 1000 --adjust-repeats 50
    .venv/bin/python benchmarks/vss_gr.py --profile       # cProfile of GR on the noisy cube too

Setup: the Table 3/4 scenes of ``lp reproduce breuers`` (lp.experiments.breuers.make_scene: Table 4's
camera, f = 700 px, 512 × 512 px), the noise-free visible segments of the true object, the model of
fixtures/vss/model.opc. BLAS/OpenMP threads pinned to 1 (threadpoolctl). Timed, median over the
repeats (``time.perf_counter``), after one warm-up call each:

- ``planes``: the interpretation planes of the image (lp.vss.planes.planes_from_segments);
- ``GR``: lp.vss.engine.reconstruct on those planes (planes excluded), with the kσ contradiction
  tests (the default: the planes carry their covariance) and with the fixed tolerances
  (``GROptions(k_sigma=None)``); also on one noisy image (σ = 1 px, draw 0 of seed 2024 as in
  ``lp reproduce breuers``), where the kσ tests have discrepancies to judge (noise-free, most are
  zero and the floor screen decides them without sensitivities);
- ``planes + GR``: both (what "GR per image" costs from segments);
- ``pipeline``: lp.vss.reconstruct.reconstruct_views (planes, GR and the fit of the polyhedron to
  GR's vertices, i.e. everything up to the adjustment's start);
- ``adjustment``: the adjustment of the same segments (lp.vss.refine.adjust_reconstruction: points on
  the edges, cameras fixed, Levenberg–Marquardt), from GR's start and from the hand-made start of
  ``lp reproduce breuers`` (lp.experiments.breuers.initial_value), solve only — ``Problem.analyze``
  (kernel building, compiled once and cached) is not timed.

Prints a table per object with the times (ms) and the ratios adjustment / (planes + GR), and
whether the goal is met; the last line is JSON.
"""
from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

from lp.experiments.breuers import KNOWLEDGE_BASE, gr_segments, initial_value, make_scene, trial_rng
from lp.primitives.polyhedra import noisy_segments
from lp.problem import SolveOptions
from lp.vss.engine import GROptions, reconstruct
from lp.vss.models_toml import load_knowledge_base
from lp.vss.planes import planes_from_segments
from lp.vss.reconstruct import Reconstruction, View, reconstruct_views
from lp.vss.refine import adjust_reconstruction
from lp.vss.segments import Segment

GOALS_MS = {"cube": 1.0, "t-stiffener": 2.0}
FIXED = GROptions(k_sigma=None)


def _median_ms(fn, repeats):
    fn()  # warm-up
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * float(np.median(ts)), 1e3 * float(np.min(ts))


def bench(obj, kb, repeats, adjust_repeats):
    """The timings (ms) of one object (module docstring)."""
    sc = make_scene(obj)
    model = kb[obj]
    segs = tuple(Segment(k + 1, np.asarray(qa, float), np.asarray(qb, float)) for k, _, _, qa, qb in sc.segments)
    view = View(sc.camera, segs, 1.0)
    planes = planes_from_segments(sc.camera, segs, 1.0)
    rec = reconstruct_views(model, [view])
    assert rec.ok and not rec.gr.unknown.vertices, rec.problem
    err = max(float(np.abs(rec.gr.vertices[v] - sc.poly.vertices(sc.truth)[v - 1]).max()) for v in rec.gr.vertices)
    out = {"object": obj, "segments": len(segs), "facts": len(rec.gr.facts), "vertex_error_mm": err}
    out["planes"] = _median_ms(lambda: planes_from_segments(sc.camera, segs, 1.0), repeats)
    out["gr"] = _median_ms(lambda: reconstruct(model, planes), repeats)
    out["gr_fixed"] = _median_ms(lambda: reconstruct(model, planes, FIXED), repeats)
    e, q = noisy_segments(sc.segments, 1.0, trial_rng(2024, obj, 1.0, 0))
    noisy = planes_from_segments(sc.camera, gr_segments(e, q), 1.0)
    out["noisy_ok"] = (reconstruct(model, noisy).ok, reconstruct(model, noisy, FIXED).ok)
    out["gr_noisy"] = _median_ms(lambda: reconstruct(model, noisy), repeats)
    out["gr_noisy_fixed"] = _median_ms(lambda: reconstruct(model, noisy, FIXED), repeats)
    out["planes_gr"] = _median_ms(lambda: reconstruct(model, planes_from_segments(sc.camera, segs, 1.0)), repeats)
    out["pipeline"] = _median_ms(lambda: reconstruct_views(model, [view]), repeats)
    opts = SolveOptions(method="lm", max_iterations=100)
    sol, _ = adjust_reconstruction(rec, [view], opts)  # builds and caches the kernel
    hand = Reconstruction(rec.planes, rec.gr, rec.poly, type(rec.start)(initial_value(rec.poly), (), np.zeros((0, 3)),
                                                                         0.0, (), 0), None)

    def solve_only(r):
        from lp.primitives.polyhedra import PolyEdgePoints  # noqa: F401  (imported by adjust_reconstruction)

        return adjust_reconstruction(r, [view], opts, scale_by_sigma0=False)

    # the adjustment's solve alone: analyze once, then time solve
    problem_solution = {}

    def prepared(r):
        from lp.problem import Problem
        from lp.primitives.polyhedra import PolyEdgePoints
        from lp.sim.curves import camera_variables

        (ov,), values = camera_variables([sc.camera])
        e = np.repeat([s.edge - 1 for s in segs], 2)
        q = np.array([p for s in segs for p in (s.q1, s.q2)])
        obs = PolyEdgePoints(ov, r.poly, e, q, 1.0)
        an = Problem([obs], fixed=[ov.intrinsics, ov.pose]).analyze()
        values = values.copy()
        values[r.poly] = np.asarray(r.start.value, float)
        return an, values

    for name, r in (("adjust_from_gr", rec), ("adjust_from_hand", hand)):
        an, values = prepared(r)
        s = an.solve(values, opts)
        problem_solution[name] = (bool(s.converged), int(s.iterations))
        out[name] = _median_ms(lambda an=an, values=values: an.solve(values, opts), adjust_repeats)
    out["adjust_full"] = _median_ms(lambda: solve_only(rec), max(3, adjust_repeats // 5))
    out["iterations"] = problem_solution
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=300, help="GR runs per figure (default 300)")
    ap.add_argument("--adjust-repeats", type=int, default=30, help="adjustments per figure (default 30)")
    ap.add_argument("--profile", action="store_true", help="also print a cProfile of GR (kσ tests) on the noisy cube")
    a = ap.parse_args(argv)
    kb = load_knowledge_base(KNOWLEDGE_BASE)
    with threadpool_limits(1):
        libs = ", ".join(sorted({f"{i['internal_api']} {i['num_threads']}" for i in threadpool_info()})) or "none"
        print(f"# GR per image vs the adjustment (Python {platform.python_version()}, {platform.machine()}; "
              f"BLAS/OpenMP threads pinned: {libs})")
        print(f"# medians of {a.repeats} GR runs and {a.adjust_repeats} adjustments (fastest in brackets), ms\n")
        results = []
        for obj in ("cube", "t-stiffener"):
            r = bench(obj, kb, a.repeats, a.adjust_repeats)
            results.append(r)
            goal = GOALS_MS[obj]
            f = lambda k: f"{r[k][0]:8.3f} ({r[k][1]:.3f})"  # noqa: E731
            print(f"## {obj}: {r['segments']} segments, {r['facts']} facts, max vertex error "
                  f"{r['vertex_error_mm']:.2g} mm")
            print(f"  planes                         {f('planes')}")
            ok = lambda b: "" if b else "  (stops on a contradiction)"  # noqa: E731
            print(f"  GR, kσ tests (planes excluded) {f('gr')}")
            print(f"  GR, fixed tolerances           {f('gr_fixed')}")
            print(f"  GR, kσ tests, noisy σ = 1 px   {f('gr_noisy')}{ok(r['noisy_ok'][0])}")
            print(f"  GR, fixed tol., noisy σ = 1 px {f('gr_noisy_fixed')}{ok(r['noisy_ok'][1])}")
            print(f"  planes + GR (kσ tests)         {f('planes_gr')}   goal < {goal:g} ms: "
                  f"{'met' if r['planes_gr'][0] < goal else 'MISSED'}")
            print(f"  pipeline (planes, GR, fit)     {f('pipeline')}")
            it = r["iterations"]
            print(f"  adjustment solve, GR start     {f('adjust_from_gr')}   ({it['adjust_from_gr'][1]} iterations)")
            print(f"  adjustment solve, hand start   {f('adjust_from_hand')}   ({it['adjust_from_hand'][1]} iterations)")
            print(f"  adjustment incl. analyze       {f('adjust_full')}")
            print(f"  ratio adjustment (hand start) / (planes + GR): {r['adjust_from_hand'][0] / r['planes_gr'][0]:.1f}; "
                  f"(GR start) / (planes + GR): {r['adjust_from_gr'][0] / r['planes_gr'][0]:.1f}\n")
        if a.profile:
            import cProfile
            import pstats

            sc = make_scene("cube")
            e, q = noisy_segments(sc.segments, 1.0, trial_rng(2024, "cube", 1.0, 0))
            planes = planes_from_segments(sc.camera, gr_segments(e, q), 1.0)
            pr = cProfile.Profile()
            pr.enable()
            for _ in range(200):
                reconstruct(kb["cube"], planes)
            pr.disable()
            pstats.Stats(pr).sort_stats("tottime").print_stats(15)
    print(json.dumps({r["object"]: {"planes_gr_ms": round(r["planes_gr"][0], 4), "gr_ms": round(r["gr"][0], 4),
                                    "gr_fixed_ms": round(r["gr_fixed"][0], 4), "gr_noisy_ms": round(r["gr_noisy"][0], 4),
                                    "gr_noisy_fixed_ms": round(r["gr_noisy_fixed"][0], 4),
                                    "pipeline_ms": round(r["pipeline"][0], 4),
                                    "adjust_hand_ms": round(r["adjust_from_hand"][0], 4),
                                    "adjust_gr_ms": round(r["adjust_from_gr"][0], 4)} for r in results}))


if __name__ == "__main__":
    main()
