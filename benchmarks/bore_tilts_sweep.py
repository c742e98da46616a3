"""The Table 11 bore with its tilts freed, over simulation seeds: why fixtures/table11.toml holds them.

Only the bore's opening rim is seen, which a tilt changes to second order: the rank check passes
them, but their z (estimate − truth over the adjustment's σ) scatter far more widely than an honest
estimator's unit spread. tests/test_parts.py asserts the deterministic part (the rank check passes,
the solution converges); this prints, per seed of the fixture's [simulate] block, the z of the bore's
free parameters, then their RMS over the seeds (1 for an honest σ).

    .venv/bin/python benchmarks/bore_tilts_sweep.py 11 19      # first seed, one past the last

Seeds 11-18 (Dec 2026): RMS z of ax 2.4, of ay 2.8, of X0 2.3, of Y0 2.7, of radius 1.5; the worst
|z| of a seed 1.6-5.8 (> 4 in seeds 11 and 13 only). About 4 s a seed.
"""
from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

import numpy as np

from lp.scene import scene_from_dict

TABLE11 = Path(__file__).resolve().parent.parent / "fixtures" / "table11.toml"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("first", type=int, help="first seed")
    p.add_argument("stop", type=int, help="one past the last seed")
    args = p.parse_args(argv)
    zs = {}
    for seed in range(args.first, args.stop):
        data = tomllib.loads(TABLE11.read_text(encoding="utf-8"))
        data["parts"]["table11"]["primitives"]["hole"]["fixed"] = ["Z0", "height"]
        data["simulate"]["seed"] = seed
        scene = scene_from_dict(data, TABLE11)
        sol = scene.solve()
        z = {q.name: (q.value - q.true_value) / q.sigma for q in scene.report(sol).parameters
             if q.group == "cylinder 'hole'" and not q.fixed}
        for k, v in z.items():
            zs.setdefault(k, []).append(v)
        print(f"seed {seed}: converged {sol.converged}, " + ", ".join(f"{k} {v:+.2f}" for k, v in z.items()), flush=True)
    print("RMS z over the seeds: " + ", ".join(f"{k} {np.sqrt(np.mean(np.square(v))):.2f}" for k, v in zs.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
