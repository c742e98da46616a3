"""``lp sweep CASE FIRST STOP``: the accuracy of ``lp measure`` over a range of seeds of a rendered case.

Module contract (every ``lp.cli`` command module): :data:`HELP`, :data:`DESCRIPTION`, :data:`EPILOG`,
:func:`add_arguments` and :func:`run`; the work is :func:`lp.sim.sweep.run_sweep` on
:func:`lp.jobs.run_jobs`, imported inside :func:`run`.
"""
from __future__ import annotations

import ast
import sys

from lp.cli.parallel import add_parallel_arguments, parallel_options
from lp.errors import EXIT_NOT_CONVERGED, EXIT_OK, InputError
from lp.outputs import claim_stdout, write_output

HELP = "accuracy of lp measure over seeds of a rendered case (one job per seed)"

DESCRIPTION = """\
Render the case CASE (a scene of lp.sim.cases with its blur, noise and clutter: the cases of
tests/test_measure.py) once per seed from FIRST to STOP - 1, measure it as lp measure does (the
photometry fitted to each image, the start 3° / 3 % off), and print per seed whether the loop ended
stable, σ0 and the worst z = (estimate − truth) / σ, then the share of seeds with every parameter
within 3 σ and each parameter's mean and sd of z. A seed in which a leaf ends held whole because all
its points were rejected counts as a miss. Seeds run as independent jobs (docs/scale.md); the
figures do not depend on the number of workers.
"""

EPILOG = """\
examples:
  lp sweep cylinder 30 40
  lp sweep "complex cluttered" 18 24 --workers 2 --json out/sweep.json
  lp sweep complex 16 56 --set near_lost_px=None --show frustum.Z0

exit codes:
  0  every seed measured (misses are results, not errors)
  1  some seed failed or timed out
  2  bad input
"""


def add_arguments(p) -> None:
    """Add the options of ``lp sweep`` to the argparse parser ``p``."""
    from lp.sim.cases import CASES

    p.add_argument("case", metavar="CASE", help=f"a rendered case: {', '.join(sorted(CASES))}")
    p.add_argument("first", type=int, metavar="FIRST", help="first seed")
    p.add_argument("stop", type=int, metavar="STOP", help="one past the last seed")
    p.add_argument("--known-photometry", action="store_true",
                   help="correct by synthesis with the renderer's own photometry and blur (not fitted)")
    p.add_argument("--set", action="append", default=[], metavar="OPTION=VALUE",
                   help="a MeasureOptions field for every seed, e.g. --set near_lost_px=None (repeatable)")
    p.add_argument("--show", default="", metavar="LEAF.PARAM,...",
                   help="also print these parameters' z per seed, e.g. frustum.X0,frustum.ax")
    p.add_argument("--json", metavar="PATH", help="write the rows and statistics as JSON to PATH ('-': stdout)")
    p.add_argument("--quiet", "-q", action="store_true", help="no table, no progress bar, no names of files written")
    add_parallel_arguments(p)


def measure_options(items) -> dict:
    """``{"name": value}`` from ``--set NAME=VALUE`` items (values as Python literals; ``inf``
    allowed). Raises :class:`lp.errors.InputError` for an item without ``=``, an unknown
    MeasureOptions field or a value that is not a literal."""
    from dataclasses import fields

    from lp.image.measure import MeasureOptions

    known = {f.name for f in fields(MeasureOptions)}
    out = {}
    for item in items:
        name, eq, value = item.partition("=")
        if not eq or not name:
            raise InputError(None, "--set", f"{item!r} is not OPTION=VALUE")
        if name not in known:
            raise InputError(None, "--set", f"unknown MeasureOptions field {name!r}")
        if value in ("inf", "-inf"):
            out[name] = float(value)
            continue
        try:
            out[name] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            raise InputError(None, "--set", f"{name}: {value!r} is not a value (a number, True/False, None, "
                                            f"a quoted string)") from None
    return out


def run(args) -> int:
    """Run ``lp sweep`` for the parsed ``args``: one job per seed, print the rows and the summary
    (stderr when ``--json -`` takes stdout), write the JSON. Returns :data:`lp.errors.EXIT_OK` when
    every seed was measured, else :data:`lp.errors.EXIT_NOT_CONVERGED`. Raises
    :class:`lp.errors.InputError` for an empty or negative seed range, bad ``--set`` items and
    bad runner options."""
    from lp.sim.sweep import run_sweep

    if args.first < 0 or args.stop <= args.first:
        raise InputError(None, "FIRST STOP", f"need 0 <= FIRST < STOP, not {args.first} {args.stop}")
    options = measure_options(args.set)
    show = [k for k in args.show.split(",") if k]
    to_stdout = claim_stdout(**{"--json": args.json})
    res = run_sweep(args.case, range(args.first, args.stop), options, args.known_photometry,
                    progress=not args.quiet, **parallel_options(args))
    if not args.quiet:
        (sys.stderr if to_stdout else sys.stdout).write(res.summary_text(show))
    if args.json:
        import json

        write_output(args.json, lambda p: p.write_text(json.dumps(res.to_dict(), indent=2, allow_nan=False)),
                     "sweep JSON", args.quiet)
    c = res.counts
    return EXIT_NOT_CONVERGED if c["error"] or c["timeout"] else EXIT_OK
