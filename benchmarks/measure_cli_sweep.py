"""Accuracy of ``lp measure`` (the command) on the small scene of its CLI test, over render seeds.

tests/test_measure.py::test_cli_measure_writes_report_overlays_and_step measures a cylinder (radius
300, height 400 mm) in two 400 × 320 px views rendered with one noise seed, from the scene file's own
start (9 mm and 1.5° off). This script renders the same scene with other seeds, runs the command
(``--synthesize fitted``) on each pair and prints every free parameter's (estimate − truth) / σ of
radius and height, then their mean and sd over the seeds: how far one seed's result may stray.

    .venv/bin/python benchmarks/measure_cli_sweep.py 5 15

About 10 s a seed.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import tempfile
from pathlib import Path

import numpy as np

from lp.cli import main as lp_main
from lp.scene import load_cameras, load_part
from lp.sim import cases  # the scene and the renderer settings of the test
from lp.sim.render import render

TRUTH = {"radius": 300.0, "height": 400.0}


def one(seed: int, d: Path, synth: list[str]) -> dict:
    scene = d / "cyl.toml"
    scene.write_text(cases.SMALL_CYLINDER_SCENE)
    entry = load_part(scene).entry
    cams = list(load_cameras(scene).cameras().values())  # left, right
    for i, c in enumerate(cams):
        render(entry.node, c, "shaded", values=entry.design, blur_px=1.0, noise_gray=3.0,
               background=cases.BACKGROUND, seed=[seed, i]).write(d / f"{c.name}.png")
    out = d / "out"
    with contextlib.redirect_stdout(io.StringIO()):
        code = lp_main(["measure", "--part", str(scene), "--cameras", str(scene), str(d / "left.png"),
                        str(d / "right.png"), "--out", str(out), "--json", str(out / "report.json"), *synth,
                        "--quiet"])
    if code != 0:
        raise RuntimeError(f"lp measure exited {code}")
    rep = json.loads((out / "report.json").read_text())
    return {p["name"]: (p["value"] - TRUTH[p["name"]]) / p["sigma"] for p in rep["parameters"] if p["name"] in TRUTH}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("first", type=int, help="first render seed (the test uses 5)")
    p.add_argument("stop", type=int, help="one past the last seed")
    p.add_argument("--shaded", action="store_true", help="--synthesize shaded --blur 1 instead of fitted")
    args = p.parse_args(argv)
    synth = ["--synthesize", "shaded", "--blur", "1"] if args.shaded else ["--synthesize", "fitted"]
    zs = {}
    for seed in range(args.first, args.stop):
        with tempfile.TemporaryDirectory() as tmp:
            z = one(seed, Path(tmp), synth)
        for k, v in z.items():
            zs.setdefault(k, []).append(v)
        print(f"seed {seed}: " + ", ".join(f"{k} {v:+.2f} σ" for k, v in z.items()), flush=True)
    print("z over the seeds (mean, sd, max |z|): " + ", ".join(
        f"{k} {np.mean(v):+.2f} {np.std(v, ddof=1) if len(v) > 1 else np.nan:.2f} {np.max(np.abs(v)):.2f}"
        for k, v in zs.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
