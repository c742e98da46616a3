"""``lp simulate PART CAMERAS --out DIR``: simulated observations and images of CAD parts.

Module contract (every ``lp.cli`` command module): :data:`HELP`, :data:`DESCRIPTION`, :data:`EPILOG`,
:func:`add_arguments` and :func:`run`; the simulation is :func:`lp.sim.part.run_simulate`
(docs/simulation.md).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

from lp.errors import EXIT_OK, InputError

HELP = "simulate observations and images of CAD parts seen by cameras"

DESCRIPTION = """\
Simulate what the cameras of CAMERAS see of the parts of PART (both scene-like TOML/YAML files:
[cameras.NAME] tables in the scene-file camera format, [parts.NAME] tables with csg and
primitives; one file may hold both), from their true values:

  observations  the visible edges and outlines (exact hidden-line removal), a point every SPACING
                px along each projected curve, Gaussian noise SIGMA px, optional gross outliers,
                optional corner vertices (tie points) and line segments of the straight edges;
  images        8-bit grayscale, antialiased: the part shaded or its edges, with optional blur,
                noise and background clutter.

Writes DIR/observations/*.csv (u,v per edge/outline and camera; index.csv and truth.csv give the
labels, true pixels, curve parameters and outlier flags), DIR/images/CAMERA.png and
DIR/scene.toml, which 'lp adjust DIR/scene.toml' runs. Deterministic from --seed.
See docs/simulation.md.
"""

EPILOG = """\
examples:
  lp simulate fixtures/table11.toml fixtures/table11.toml --out out/sim
  lp simulate part.toml cameras.yaml --out out/sim --sigma 0.5 --outliers 0.02 --vertices
  lp simulate part.toml part.toml --out out/sim --images edges --blur 0.8 --noise 2 --clutter 20

errors are printed as one line 'lp: error: FILE: KEY: PROBLEM' and exit with code 2.
"""


def add_arguments(p) -> None:
    """Add the options of ``lp simulate`` to the argparse parser ``p``."""
    from lp.sim.part import DEFAULT_OUTLIER_PX, IMAGE_MODES

    p.add_argument("part", metavar="PART", help="file with [parts.NAME] tables (.toml, .yaml, .yml)")
    p.add_argument("cameras", metavar="CAMERAS", help="file with [cameras.NAME] tables (may be PART itself)")
    p.add_argument("--out", metavar="DIR", required=True, help="output directory")
    p.add_argument("--spacing", type=float, default=5.0, metavar="PX",
                   help="distance between samples along a projected edge (default 5 px)")
    p.add_argument("--sigma", type=float, default=0.3, metavar="PX", help="image noise σ (default 0.3 px; 0: none)")
    p.add_argument("--outliers", type=float, default=0.0, metavar="FRACTION",
                   help="fraction of the points of each image given a gross error (default 0)")
    p.add_argument("--outlier-px", type=float, default=DEFAULT_OUTLIER_PX, metavar="PX",
                   help=f"size of a gross error: length uniform in [0.5, 1] × PX (default {DEFAULT_OUTLIER_PX:g})")
    p.add_argument("--vertices", action="store_true", help="also the visible corner vertices (tie points)")
    p.add_argument("--segments", action="store_true",
                   help="also the visible segments of the straight edges, endpoints with noise σ (segments.csv)")
    p.add_argument("--images", choices=IMAGE_MODES, default="shaded", help="images to render (default shaded)")
    p.add_argument("--blur", type=float, default=0.0, metavar="PX", help="Gaussian blur σ of the images (px)")
    p.add_argument("--noise", type=float, default=0.0, metavar="GRAY", help="image noise σ (gray levels)")
    p.add_argument("--clutter", type=int, default=0, metavar="N", help="random background shapes per image")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bars and no summary")


#: the largest ``--blur`` (px), ``--noise`` (gray levels) and ``--clutter`` (shapes per image).
MAX_BLUR_PX = 1000.0
MAX_NOISE_GRAY = 65535
MAX_CLUTTER = 10_000


def check_numbers(args) -> None:
    """Raise :class:`lp.errors.InputError` naming the option for the first out-of-range number of
    the parsed ``lp simulate`` ``args`` (spacing, sigma, outliers, outlier-px, blur, noise, clutter,
    seed; the physical ranges of docs/scene-format.md "Ranges" and :data:`MAX_BLUR_PX`,
    :data:`MAX_NOISE_GRAY`, :data:`MAX_CLUTTER`); return None when all are in range."""
    from lp.scene.observations import MAX_SIGMA_PX, MIN_SPACING_PX
    from lp.scene.reading import MAX_IMAGE_SIZE_PX

    def bad(opt, msg):
        raise InputError(None, opt, msg)

    if not (math.isfinite(args.spacing) and args.spacing > 0):
        bad("--spacing", f"must be a positive number of pixels, not {args.spacing}")
    if not MIN_SPACING_PX <= args.spacing <= MAX_IMAGE_SIZE_PX:
        bad("--spacing", f"is out of range ({args.spacing:g}); {MIN_SPACING_PX:g} to {MAX_IMAGE_SIZE_PX} px is accepted")
    if not (math.isfinite(args.sigma) and args.sigma >= 0):
        bad("--sigma", f"must be a non-negative number of pixels, not {args.sigma}")
    if args.sigma > MAX_SIGMA_PX:
        bad("--sigma", f"is out of range ({args.sigma:g}); at most {MAX_SIGMA_PX:g} px is accepted")
    if not (math.isfinite(args.outliers) and 0 <= args.outliers <= 1):
        bad("--outliers", f"must be a fraction between 0 and 1, not {args.outliers}")
    if not (math.isfinite(args.outlier_px) and 0 < args.outlier_px <= MAX_IMAGE_SIZE_PX):
        bad("--outlier-px", f"must be a positive number of pixels up to {MAX_IMAGE_SIZE_PX}, not {args.outlier_px}")
    if not (math.isfinite(args.blur) and 0 <= args.blur <= MAX_BLUR_PX):
        bad("--blur", f"must be a number of pixels from 0 to {MAX_BLUR_PX:g}, not {args.blur}")
    if not (math.isfinite(args.noise) and 0 <= args.noise <= MAX_NOISE_GRAY):
        bad("--noise", f"must be a number of gray levels from 0 to {MAX_NOISE_GRAY}, not {args.noise}")
    if not 0 <= args.clutter <= MAX_CLUTTER:
        bad("--clutter", f"must be a count from 0 to {MAX_CLUTTER}, not {args.clutter}")
    if args.seed < 0:
        bad("--seed", f"must be a non-negative integer, not {args.seed}")


def run(args) -> int:
    """Run ``lp simulate`` for the parsed ``args``: check the options (:func:`check_numbers`), run
    :func:`lp.sim.part.run_simulate`, print its warnings and, unless --quiet, the files written (on
    stderr) and a summary (on stdout). Returns :data:`lp.errors.EXIT_OK`; bad input raises
    :class:`lp.errors.InputError`."""
    from lp.outputs import note_written
    from lp.sim.part import run_simulate

    check_numbers(args)
    res = run_simulate(args.part, args.cameras, args.out, spacing_px=args.spacing, sigma=args.sigma,
                       outlier_fraction=args.outliers, outlier_px=args.outlier_px, vertices=args.vertices,
                       images=args.images, blur_px=args.blur, noise_gray=args.noise, clutter=args.clutter,
                       seed=args.seed, segments=args.segments, progress=not args.quiet)
    for w in res.warnings:
        print(f"lp: warning: {w}", file=sys.stderr)
    if not args.quiet:  # which files were written, on stderr (lp.outputs)
        if res.scene is not None:
            note_written(res.scene, "scene for lp adjust")
        for what, files in (("observation CSV files", res.observation_files), ("images", res.images)):
            folders = sorted({str(Path(f).parent) for f in files})
            for folder in folders:
                k = sum(str(Path(f).parent) == folder for f in files)
                note_written(f"{folder}/", f"{k} {what}")
        n = sum(so.n_points for so in res.samples.values())
        k = sum(so.n_outliers for so in res.samples.values())
        print(f"{n} points ({k} outliers) in {len(res.observation_files)} files, {len(res.images)} images"
              + (f", {len(res.segments)} segments" if args.segments else "") + f" -> {args.out}")
        if res.scene is not None:
            print(f"run: lp adjust {res.scene}")
    return EXIT_OK
