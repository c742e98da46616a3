"""Benchmark: the skew cylinders of lp.sim.cases.SKEW_CYLINDERS_SCENE, noise-free, in five camera pairs,
solved with and without the global re-association of the curve points' t (issue 16; docs/solver.md,
"Re-association of t"). Prints per pair the cost and iterations with max_reassociations = 0 and with
the default, and the points moved.

    .venv/bin/python benchmarks/reassociation_starts.py
"""
from __future__ import annotations

import tempfile
from pathlib import Path

from lp.problem import SolveOptions
from lp.scene import load_scene
from lp.sim.cases import SKEW_CYLINDERS_SCENE

#: (camera a centre, camera b centre) in mm; the first pair is the scene's own
PAIRS = [
    ((-900.0, -500.0, 600.0), (200.0, -1050.0, 300.0)),
    ((-700.0, -750.0, 380.0), (300.0, -1000.0, 420.0)),
    ((-1000.0, -300.0, 300.0), (-400.0, -1000.0, 650.0)),
    ((600.0, -900.0, 500.0), (1000.0, -300.0, 400.0)),
    ((-300.0, -1050.0, 500.0), (700.0, -800.0, 300.0)),
]


def main() -> int:
    print(f"{'camera a':>22} {'camera b':>22} {'cost local':>12} {'it':>3} {'cost global':>12} {'it':>3} {'moved':>5}")
    own_a, own_b = PAIRS[0]
    with tempfile.TemporaryDirectory() as tmp:
        for a, b in PAIRS:
            text = (SKEW_CYLINDERS_SCENE.replace(f"center = {list(own_a)}", f"center = {list(a)}")
                    .replace(f"center = {list(own_b)}", f"center = {list(b)}"))
            path = Path(tmp) / "skew.toml"
            path.write_text(text)
            scene = load_scene(path, {"sigma_px": 0.0})
            out = []
            for passes in (0, 10):
                sol = scene.problem().analyze().solve(scene.initial_values(),
                                                     SolveOptions(max_reassociations=passes, xtol=1e-10))
                out.append((sol.cost, sol.iterations, sum(line.reassociated for line in sol.log)))
            (c0, i0, _), (c1, i1, moved) = out
            print(f"{str(a):>22} {str(b):>22} {c0:12.4g} {i0:3d} {c1:12.4g} {i1:3d} {moved:5d}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
