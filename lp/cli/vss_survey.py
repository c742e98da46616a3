"""``lp vss survey SCENE.toml``: the simulated survey of seed 000 (issue 19 item 4) — images of a
workpiece, GR per labelled part, clustering of the object parts, one fused adjustment per cluster —
printed per object with its precision summary, and the metrics against the truth.

Module contract (every ``lp.cli`` command module): :data:`HELP`, :data:`DESCRIPTION`, :data:`EPILOG`,
:func:`add_arguments` and :func:`run`; the work is done by :mod:`lp.vss.survey`, imported inside
:func:`run`.
"""
from __future__ import annotations

import json
import sys

from lp.errors import EXIT_OK, InputError
from lp.outputs import claim_stdout, write_output

HELP = "simulate a survey scene: GR per image, cluster the object parts, fuse each cluster"

DESCRIPTION = """\
Read SCENE (TOML: the knowledge base, the parts with their type, dimensions and ground pose, the
cameras with position, look-at point, focal length, image size and segment σ; docs/vss.md),
simulate the images (hidden-line removal against every part, the image frame, noise of the scene's
seed), reconstruct every labelled part of every image by GR, cluster the object parts (OPC decision
of every pair; --method greedy, comprehensive or exact, the scene's w) and adjust each cluster's
model over all its images. Prints per object its members, σ0, every parameter with its a priori σ
and its error against the truth; then the image parts GR lost and the metrics: adjusted Rand index
of the clustering, objects recovered and completed, mean and max vertex errors of GR and of the
fused objects (mm).
"""

EPILOG = """\
examples:
  lp vss survey fixtures/vss/survey.toml
  lp vss survey fixtures/vss/survey.toml --method greedy --json out/survey.json
  lp vss survey fixtures/vss/survey.toml --noise-free --json - | python3 -m json.tool

exit codes:
  0  done (whatever the metrics)
  2  error: printed as one line 'lp: error: FILE: KEY: PROBLEM'
"""


def add_arguments(p) -> None:
    """Add the options of ``lp vss survey`` to the argparse parser ``p``."""
    p.add_argument("scene", metavar="SCENE", help="survey scene file (.toml)")
    p.add_argument("--method", choices=("greedy", "comprehensive", "exact"), default=None,
                   help="clustering method (default: the scene's, else exact)")
    p.add_argument("--seed", type=int, default=None, help="noise seed (default: the scene's)")
    p.add_argument("--noise-free", action="store_true", help="exact segments (no noise)")
    p.add_argument("--json", metavar="PATH", help="write the summary as JSON to PATH "
                                                  "('-': stdout, the text then goes to stderr)")
    p.add_argument("--quiet", "-q", action="store_true", help="do not print the text nor the files written")


def run(args) -> int:
    """Run ``lp vss survey`` for the parsed ``args``: load the scene, run the pipeline on one noise
    draw (``numpy.random.default_rng(seed)``; none with --noise-free), print
    :func:`lp.vss.survey.format_summary`, write the JSON summary when asked. Returns
    :data:`lp.errors.EXIT_OK`. Raises :class:`lp.errors.InputError` for a bad scene file or a negative
    seed."""
    import numpy as np

    from lp.vss.survey import format_summary, load_survey, run_survey, survey_summary

    to_stdout = claim_stdout(**{"--json": args.json})
    scene = load_survey(args.scene)
    seed = scene.seed if args.seed is None else args.seed
    if seed < 0:
        raise InputError(None, "--seed", f"must be >= 0, got {seed}")
    rng = None if args.noise_free else np.random.default_rng(seed)
    result = run_survey(scene, rng, args.method)
    summary = survey_summary(result)
    summary["scene"] = str(args.scene)
    summary["seed"] = None if args.noise_free else seed
    if not args.quiet:
        out = sys.stderr if to_stdout else sys.stdout
        out.write(format_summary(summary))
        out.flush()
    if args.json:
        def write(path):
            path.write_text(json.dumps(summary, indent=1, allow_nan=True) + "\n", encoding="utf-8")
        write_output(args.json, write, "JSON survey summary", args.quiet, suffix=".json")
    return EXIT_OK
