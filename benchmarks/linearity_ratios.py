"""The linearity check of lp.diagnostics on every fixture and on Table 11 with the bore's tilts freed.

For each free parameter the rise of the cost at −2σ and +2σ along its conditional direction over the
quadratic prediction 4 (1 where the linearisation holds); the warning band is
lp.diagnostics.LINEARITY_BAND. Prints, per fixture, the range of the ratios, the parameter farthest
from 1 and the time of lp.diagnostics.linearity_ratios; then, per simulation seed of the bore case,
the ratios of the bore's parameters and the warnings that name them.

    .venv/bin/python benchmarks/linearity_ratios.py              # fixtures, then bore seeds 11-18
    .venv/bin/python benchmarks/linearity_ratios.py --seeds 11 12

Dec 2026 (2 cores, shared): every fixture within 0.975-1.021; the bore case, seeds 11-18, in the table
of docs/solver.md ("Trust"). About 30 s for the fixtures and 4 s a seed.
"""
from __future__ import annotations

import argparse
import math
import time
import tomllib
from pathlib import Path

from lp.diagnostics import LINEARITY_BAND, linearity_ratios, weak_parameters
from lp.scene.sections import load_scene, scene_from_dict

ROOT = Path(__file__).resolve().parent.parent
TABLE11 = ROOT / "fixtures" / "table11.toml"


def bore_scene(seed: int):
    """fixtures/table11.toml with the bore's two tilts freed and the given simulation seed."""
    data = tomllib.loads(TABLE11.read_text(encoding="utf-8"))
    data["parts"]["table11"]["primitives"]["hole"]["fixed"] = ["Z0", "height"]
    data["simulate"]["seed"] = seed
    return scene_from_dict(data, TABLE11)


def _line(name, sol):
    t = time.perf_counter()
    rows = linearity_ratios(sol)
    dt = time.perf_counter() - t
    lo = min(min(r.minus, r.plus) for r in rows)
    hi = max(max(r.minus, r.plus) for r in rows)
    worst = max(rows, key=lambda r: abs(math.log(r.worst)) if r.worst > 0 and math.isfinite(r.worst) else math.inf)
    print(f"{name}: {len(rows)} parameters, ratios {lo:.3f}..{hi:.3f}, farthest {worst.label} "
          f"({worst.minus:.3f} / {worst.plus:.3f}), {dt:.2f} s", flush=True)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, nargs=2, default=(11, 19), metavar=("FIRST", "STOP"),
                   help="bore case seeds, first and one past the last (default 11 19)")
    p.add_argument("--no-fixtures", action="store_true", help="only the bore case")
    args = p.parse_args(argv)
    print(f"band {LINEARITY_BAND[0]:g}-{LINEARITY_BAND[1]:g}")
    if not args.no_fixtures:
        for f in sorted((ROOT / "fixtures").glob("*.toml")):
            sc = load_scene(f)
            _line(f.name, sc.solve())
    for seed in range(*args.seeds):
        sol = bore_scene(seed).solve()
        rows = _line(f"bore tilts freed, seed {seed}", sol)
        print("    " + ", ".join(f"{r.label.split()[-1]} {r.minus:.2f}/{r.plus:.2f}" for r in rows
                                  if r.label.startswith("cylinder 'hole'")))
        print("    warnings name: " + (", ".join(w.parameter for w in weak_parameters(sol)) or "none"), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
