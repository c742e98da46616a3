"""``lp montecarlo SCENE``: Monte-Carlo study of a simulated scene, predicted σ against the scatter.

Module contract (every ``lp.cli`` command module): :data:`HELP`, :data:`DESCRIPTION`, :data:`EPILOG`,
:func:`add_arguments` and :func:`run`; the study is :func:`lp.sim.montecarlo.run_montecarlo`,
imported inside :func:`run`.
"""
from __future__ import annotations

import sys

from lp.cli.parallel import add_parallel_arguments, parallel_options
from lp.errors import EXIT_OK, InputError
from lp.outputs import claim_stdout, write_output

HELP = "Monte-Carlo study of a simulated scene: predicted σ vs scatter"

DESCRIPTION = """\
Re-simulate the noise of SCENE (it needs a [simulate] block) TRIALS times (trial k's noise from
numpy's SeedSequence(SEED) child k, so the figures do not depend on the number of workers; the
trials run as jobs on a local Dask cluster, an existing one, or in this process: docs/scale.md),
adjust each trial from the scene's initial values, and compare, per free parameter, the empirical
bias, RMSE and standard deviation with the predicted σ (the a priori σ of the adjustment, i.e. the
Cramér-Rao bound of this Gaussian model). The ratio empirical std / predicted σ is given with its
95 % band for the number of converged trials.
"""

EPILOG = None

#: the most trials of one study.
MAX_TRIALS = 100_000


def add_arguments(p) -> None:
    """Add the options of ``lp montecarlo`` to the argparse parser ``p``."""
    p.add_argument("scene", metavar="SCENE", help="scene file with a [simulate] block")
    p.add_argument("--trials", type=int, default=50, help="number of trials (default 50)")
    p.add_argument("--sigma", type=float, metavar="PX", help="image noise σ in px (default: the scene's)")
    p.add_argument("--seed", type=int, default=1000,
                   help="root seed: trial k draws from SeedSequence(SEED) child k (default 1000)")
    p.add_argument("--json", metavar="PATH", help="write the rows as JSON to PATH ('-': stdout, the table then "
                                                  "goes to stderr)")
    p.add_argument("--html", metavar="PATH", help="write an HTML page with histograms to PATH ('-': stdout)")
    p.add_argument("--quiet", "-q", action="store_true",
                   help="no table, no progress bar, no names of the files written")
    add_parallel_arguments(p)


def run(args) -> int:
    """Run ``lp montecarlo SCENE --trials N [--sigma PX]`` for the parsed ``args``: print the table
    (stderr when ``--json -`` or ``--html -`` takes stdout), write the JSON and HTML files (each named
    on stderr). Returns :data:`lp.errors.EXIT_OK`; raises :class:`lp.errors.InputError` for fewer
    than 3 or more than :data:`MAX_TRIALS` trials, a σ outside the physical range of
    :data:`lp.scene.observations.MAX_SIGMA_PX` or a negative seed."""
    from lp.scene.observations import MAX_SIGMA_PX, MIN_SIGMA_PX
    from lp.sim.montecarlo import run_montecarlo

    if args.trials < 3:
        raise InputError(None, "--trials", f"needs at least 3 trials, not {args.trials}")
    if args.trials > MAX_TRIALS:
        raise InputError(None, "--trials", f"is out of range ({args.trials}); at most {MAX_TRIALS} trials are run")
    if args.sigma is not None and not (args.sigma > 0 and args.sigma < float("inf")):
        raise InputError(None, "--sigma", f"must be a positive number of pixels, not {args.sigma}")
    if args.sigma is not None and not MIN_SIGMA_PX <= args.sigma <= MAX_SIGMA_PX:
        raise InputError(None, "--sigma", f"is out of range ({args.sigma:g}); {MIN_SIGMA_PX:g} to {MAX_SIGMA_PX:g} px "
                                          f"is accepted")
    if args.seed < 0:
        raise InputError(None, "--seed", f"must be a non-negative integer, not {args.seed}")
    to_stdout = claim_stdout(**{"--json": args.json, "--html": args.html})
    res = run_montecarlo(args.scene, args.trials, args.sigma, args.seed, progress=not args.quiet,
                         **parallel_options(args))
    if not args.quiet:
        (sys.stderr if to_stdout else sys.stdout).write(res.to_text())
    if args.json:
        write_output(args.json, res.to_json, "Monte-Carlo JSON", args.quiet)
    if args.html:
        write_output(args.html, res.to_html, "Monte-Carlo HTML", args.quiet)
    return EXIT_OK
