"""Accuracy sweep of lp measure over seeds: the table of docs/tutorial-measure.md, "Limits".

The tests (tests/test_measure.py) run one seed per rendered case; this script runs a case over a range
of seeds and prints, per seed, whether the loop ended stable, σ0 and the worst |estimate − truth| / σ of
the free parameters, then the share of seeds with every parameter within 3 σ and each parameter's
mean and sd of z over the seeds. A seed in which a leaf ends held whole because its points were all
rejected (it was in the adjustment, but is not measured) counts as a miss. ``--known-photometry``
corrects with the renderer's own photometry and blur instead of the fitted one; ``--show LEAF.PARAM,...`` prints those parameters' z per seed;
``--set OPTION=VALUE`` changes a MeasureOptions field for every seed (a before/after in one run).

    .venv/bin/python benchmarks/measure_seed_sweep.py "cylinder" 30 40
    .venv/bin/python benchmarks/measure_seed_sweep.py "complex cluttered" 18 24
    .venv/bin/python benchmarks/measure_seed_sweep.py complex 16 56 --set near_lost_px=None

Cases: the keys of lp.sim.cases.CASES (those of tests/test_measure.py) (scene, blur, noise, clutter); the photometry is
fitted to each image (lp.image.photometry.FittedShading), the start is 3° / 3 % off. About 5 s a seed for
the cylinder and the sphere, 20 s for the complex object.
"""
from __future__ import annotations

import argparse
import ast

import numpy as np

from lp.sim import cases
from lp.sim.cases import z_scores


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("case", choices=sorted(cases.CASES), help="a rendered case of lp.sim.cases (tests/test_measure.py)")
    p.add_argument("first", type=int, help="first seed")
    p.add_argument("stop", type=int, help="one past the last seed")
    p.add_argument("--known-photometry", action="store_true",
                   help="correct by synthesis with the renderer's own photometry and blur (not fitted)")
    p.add_argument("--set", action="append", default=[], metavar="OPTION=VALUE",
                   help="a MeasureOptions field for every seed, e.g. --set near_lost_px=None (repeatable)")
    p.add_argument("--show", default="", metavar="LEAF.PARAM,...",
                   help="also print these parameters' z per seed, e.g. frustum.X0,frustum.ax")
    args = p.parse_args(argv)
    scene, blur, noise, clutter, _ = cases.CASES[args.case]
    worst, stable, s0, zs = [], 0, [], {}
    shown = [key for key in args.show.split(",") if key]
    options = {}
    for item in args.set:
        name, _, value = item.partition("=")
        options[name] = float(value) if value in ("inf", "-inf") else ast.literal_eval(value)
    synthesize = True  # fitted
    if args.known_photometry:
        from lp.image.synthesis import rendered_synthesizer

        synthesize = rendered_synthesizer(cases.scene_of(scene)[0], blur)
    for seed in range(args.first, args.stop):
        try:
            res, truth = cases.run_case(cases.scene_of(scene), blur, noise, clutter, seed, synthesize=synthesize, **options)
        except Exception as exc:  # a failed measurement is a result of the sweep, not its end
            print(f"seed {seed}: failed: {exc}", flush=True)
            worst.append(np.inf)
            continue
        z = z_scores(res, truth)
        for key, val in z.items():
            zs.setdefault(key, []).append(val)
        k = max(z, key=lambda key: abs(z[key]))
        # a leaf that was in the adjustment and ended held whole because its points were all rejected
        # is not measured at all: the seed counts as a miss (worst |z| = inf)
        dropped = sorted({v.name for v, _, why in res.held if why.startswith("its points were all rejected")
                          and {c for u, c, _ in res.held if u is v} == set(v.tangent_names)})
        worst.append(np.inf if dropped else abs(z[k]))
        stable += bool(res.stable)
        s0.append(res.solution.sigma0)
        print(f"seed {seed}: {'stable' if res.stable else 'not stable'}, σ0 {res.solution.sigma0:.3f}, "
              f"{len(z)} free, worst {k} {z[k]:+.2f} σ"
              + "".join(f", {name} NOT MEASURED (all its points rejected)" for name in dropped)
              + "".join(f", {key} {z[key]:+.2f}" if key in z else f", {key} held" for key in shown), flush=True)
    n = len(worst)
    ok = sum(w < 3.0 for w in worst)
    print(f"{args.case}: seeds {args.first}-{args.stop - 1}: all within 3 σ in {ok}/{n}, stable {stable}/{n}, "
          f"worst |z| {min(worst):.1f}-{max(worst):.1f}, σ0 {min(s0, default=np.nan):.2f}-{max(s0, default=np.nan):.2f}")
    if zs:
        print("z over the seeds (mean, sd): " + ", ".join(f"{key} {np.mean(v):+.2f} {np.std(v, ddof=1) if len(v) > 1 else np.nan:.2f}"
                                                          for key, v in zs.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
