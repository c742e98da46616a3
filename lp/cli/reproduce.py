"""``lp reproduce EXPERIMENT``: reproduce a seed's published experiment and print / write its tables.

Module contract (every ``lp.cli`` command module): :data:`HELP`, :data:`DESCRIPTION`, :data:`EPILOG`,
:func:`add_arguments` and :func:`run`; this command's description is reflowed by argparse
(:data:`FORMATTER`). Each entry of :data:`EXPERIMENTS` is one ``lp reproduce`` choice with its own
sub-parser; the experiments themselves (:mod:`lp.experiments.breuers`, :mod:`lp.experiments.zhou`)
are library modules that return rows, results and pages, imported only when one runs, so
``lp --help`` stays fast. Adding an experiment is one more entry here.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from typing import Callable

from lp.cli.parallel import add_parallel_arguments, parallel_options
from lp.errors import EXIT_OK, InputError
from lp.outputs import claim_stdout, write_output


@dataclass(frozen=True)
class Experiment:
    """One ``lp reproduce`` choice: the ``help`` line and ``description`` of its sub-parser,
    ``add_arguments(parser)`` adding its options and ``run(args) -> exit code``."""

    help: str
    description: str
    add_arguments: Callable
    run: Callable


#: trials per object and start-error level of the basin table on the breuers page (at most --trials)
BASIN_PAGE_TRIALS = 20


def breuers_arguments(p) -> None:
    """Add the options of ``lp reproduce breuers`` to the argparse parser ``p``."""
    p.add_argument("--json", metavar="PATH", help="write the rows (one per table, object and variance) and the "
                                                  "environment as JSON to PATH ('-': stdout, the table then goes to stderr)")
    p.add_argument("--markdown", metavar="PATH",
                   help="write the Markdown page with Tables 5-7 (and the other reading of the noise, run for it) to "
                        "PATH, e.g. docs/experiments-breuers.md ('-': stdout); default: no page")
    p.add_argument("--trials", type=int, default=25, help="noise trials per object and variance (default 25, as the seed)")
    p.add_argument("--seed", type=int, default=2024, help="seed of the noise (default 2024)")
    p.add_argument("--noise", choices=("variance", "std"), default="variance",
                   help="read the tables' noise numbers as variances in px² (sigma = sqrt, default) or as "
                        "standard deviations in px; the Markdown page shows both")
    p.add_argument("--quiet", "-q", action="store_true", help="no table, no progress bar, no names of the files written")
    add_parallel_arguments(p)


def run_breuers(args) -> int:
    """Run ``lp reproduce breuers`` for the parsed ``args``: the main tables with ``--noise``
    (default: variance) on stdout (stderr when an output goes to stdout), the Markdown page only with
    ``--markdown PATH`` (the other reading of the noise is run for it too), the JSON rows of the main
    tables with ``--json PATH`` (``-``: stdout); each file written is named on stderr. Returns
    :data:`lp.errors.EXIT_OK`; raises :class:`lp.errors.InputError` for fewer than 1 trial."""
    from lp.experiments.breuers import markdown_page, run_experiment, text_summary, write_json

    to_stdout = claim_stdout(**{"--json": args.json, "--markdown": args.markdown})

    if args.trials < 1:
        raise InputError(None, "--trials", f"needs at least 1 trial, not {args.trials}")
    noise = getattr(args, "noise", "variance")
    par = parallel_options(args)
    rows = run_experiment(trials=args.trials, seed=args.seed, progress=not args.quiet, noise=noise, **par)
    if not args.quiet:
        out = sys.stderr if to_stdout else sys.stdout
        out.write(f"noise: {noise} reading (sigma = {'sqrt(number)' if noise == 'variance' else 'number'} px)\n")
        out.write(text_summary(rows))
        out.flush()
    if args.markdown:
        other = "std" if noise == "variance" else "variance"
        alt = run_experiment(trials=args.trials, seed=args.seed, progress=not args.quiet, noise=other, **par)
        from lp.experiments.breuers_basin import gr_comparison_table, perturbed_start, run_basin, run_gr_basin

        n_basin = min(BASIN_PAGE_TRIALS, args.trials)
        basin = gr_comparison_table(run_basin({"perturbed": perturbed_start}, trials=n_basin, seed=args.seed),
                                    run_gr_basin(trials=n_basin, seed=args.seed))
        page = markdown_page(rows, args.trials, args.seed, alt, noise, gr_basin=basin)
        write_output(args.markdown, lambda p: p.write_text(page), "Markdown page", args.quiet)
    if args.json:
        write_output(args.json, lambda p: write_json(rows, p, args.seed), "JSON rows", args.quiet)
    return EXIT_OK


def zhou_arguments(p) -> None:
    """Add the options of ``lp reproduce zhou`` to the argparse parser ``p``."""
    p.add_argument("--json", metavar="PATH", help="write the rows {table, object, parameter, design, paper, ours, ...} "
                                                  "and the environment as JSON to PATH ('-': stdout, the table then "
                                                  "goes to stderr)")
    p.add_argument("--markdown", metavar="PATH",
                   help="write the Markdown page with Tables 4-11 to PATH, e.g. docs/experiments-zhou.md "
                        "('-': stdout); default: no page")
    p.add_argument("--seed", type=int, default=2024, help="seed of the sampling and of the noise (default 2024)")
    p.add_argument("--tables", metavar="LIST", help="only these tables, e.g. 4,8,11 (default all: 4-11)")
    p.add_argument("--quiet", "-q", action="store_true", help="no table, no progress bar, no names of the files written")
    add_parallel_arguments(p)


def run_zhou(args) -> int:
    """Run ``lp reproduce zhou`` for the parsed ``args``: the summary table (stderr when an output
    goes to stdout), the Markdown page only with ``--markdown PATH``, the JSON rows with ``--json
    PATH`` (``-``: stdout); each file written is named on stderr. Returns :data:`lp.errors.EXIT_OK`;
    raises :class:`lp.errors.InputError` when ``--tables`` is not a comma-separated list of tables of
    :data:`lp.experiments.zhou.TABLES`."""
    from lp.experiments.zhou import TABLES, markdown_page, run_experiment, text_summary, write_json

    to_stdout = claim_stdout(**{"--json": args.json, "--markdown": args.markdown})

    tables = TABLES
    if getattr(args, "tables", None):
        try:
            tables = tuple(int(x) for x in str(args.tables).split(",") if x.strip())
        except ValueError:
            raise InputError(None, "--tables", f"expected a comma-separated list of table numbers, not {args.tables!r}")
        bad = [t for t in tables if t not in TABLES]
        if bad or not tables:
            raise InputError(None, "--tables",
                             f"tables must be among {', '.join(map(str, TABLES))}, not {args.tables!r}")
    results = run_experiment(tables, seed=args.seed, progress=not args.quiet, **parallel_options(args))
    if not args.quiet:
        (sys.stderr if to_stdout else sys.stdout).write(text_summary(results))
    if args.markdown:
        page = markdown_page(results, args.seed)
        write_output(args.markdown, lambda p: p.write_text(page), "Markdown page", args.quiet)
    if args.json:
        write_output(args.json, lambda p: write_json(results, p, args.seed), "JSON rows", args.quiet)
    return EXIT_OK


#: the ``lp reproduce`` choices, in --help order
EXPERIMENTS = {
    "breuers": Experiment(
        help="seed 000 §2.8: geometrical matching of a cube, a t-stiffener and a strut (Tables 5-7)",
        description=(
            "Seed 000 (Breuers, Eindhoven VSS) §2.8: line-segment images of a cube, a t-stiffener and a "
            "strut (Tables 3-4, 512 x 512 px) with endpoint noise of variance 2, 1, 0.5 and 0.25 px², "
            "TRIALS trials each; each trial fits the variable-dimension polyhedral model (dimensions + "
            "pose on the ground plane) to the segment endpoints as points on the edge lines. Prints "
            "Tables 5-7 with the paper's GM and GR values side by side; --markdown PATH writes the page "
            "(docs/experiments-breuers.md is: lp reproduce breuers --markdown docs/experiments-breuers.md)."
        ),
        add_arguments=breuers_arguments,
        run=run_breuers,
    ),
    "zhou": Experiment(
        help="seed 002 §4.2 C: CAD-based line photogrammetry of simulated stereo pairs (Tables 4-11)",
        description=(
            "Seed 002 (Zhou) §4.2 C: a cube, a sphere, a cylinder, a spheroid, plane ∩ cylinder, sphere ∩ "
            "sphere, cylinder ∩ cylinder and a complex CSG object, each seen by a stereo pair of 200 x 200 px "
            "cameras (50 um pixels, f = 320 px); their shape and pose adjusted from points on the visible edges, "
            "intersection curves and outlines, noise-free, with pixel-quantised coordinates and with 0.3 px "
            "noise. Prints Tables 4-11 with the paper's values side by side; --markdown PATH writes the page "
            "(docs/experiments-zhou.md is: lp reproduce zhou --markdown docs/experiments-zhou.md)."
        ),
        add_arguments=zhou_arguments,
        run=run_zhou,
    ),
}

HELP = "reproduce a seed's published experiment: " + ", ".join(EXPERIMENTS)

DESCRIPTION = "Reproduce a seed's published experiment and write its tables with the paper's values side by side."

EPILOG = None

#: argparse reflows this command's description (the others keep their line breaks)
FORMATTER = argparse.HelpFormatter


def add_arguments(p) -> None:
    """Add one sub-parser per entry of :data:`EXPERIMENTS` to the argparse parser ``p``, each with
    its options and its ``run`` as ``func``."""
    rsub = p.add_subparsers(dest="experiment", metavar="EXPERIMENT", title="experiments", required=True)
    for name, exp in EXPERIMENTS.items():
        ep = rsub.add_parser(name, help=exp.help, description=exp.description)
        exp.add_arguments(ep)
        ep.set_defaults(func=exp.run)


def run(args) -> int:
    """Run the chosen experiment (the parsed ``args`` of ``lp reproduce EXPERIMENT``); its exit code."""
    return EXPERIMENTS[args.experiment].run(args)
