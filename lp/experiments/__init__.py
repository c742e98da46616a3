"""Reproductions of the seeds' published experiments (``lp reproduce NAME``).

Each entry of :data:`EXPERIMENTS` is one ``lp reproduce`` choice: a help line, a function that adds
its options to its own sub-parser, and a function ``run(args) -> exit code``. The heavy modules are
imported only when the experiment runs, so ``lp --help`` stays fast. Adding ``lp reproduce zhou``
is one more entry here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable


@dataclass(frozen=True)
class Experiment:
    """One ``lp reproduce`` choice."""

    help: str
    description: str
    add_arguments: Callable
    run: Callable


def _breuers_arguments(p) -> None:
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


def _breuers_run(args) -> int:
    from lp.experiments.breuers import cmd_reproduce

    return cmd_reproduce(args)


def _zhou_arguments(p) -> None:
    p.add_argument("--json", metavar="PATH", help="write the rows {table, object, parameter, design, paper, ours, ...} "
                                                  "and the environment as JSON to PATH ('-': stdout, the table then "
                                                  "goes to stderr)")
    p.add_argument("--markdown", metavar="PATH",
                   help="write the Markdown page with Tables 4-11 to PATH, e.g. docs/experiments-zhou.md "
                        "('-': stdout); default: no page")
    p.add_argument("--seed", type=int, default=2024, help="seed of the sampling and of the noise (default 2024)")
    p.add_argument("--tables", metavar="LIST", help="only these tables, e.g. 4,8,11 (default all: 4-11)")
    p.add_argument("--quiet", "-q", action="store_true", help="no table, no progress bar, no names of the files written")


def _zhou_run(args) -> int:
    from lp.experiments.zhou import cmd_reproduce

    return cmd_reproduce(args)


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
        add_arguments=_breuers_arguments,
        run=_breuers_run,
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
        add_arguments=_zhou_arguments,
        run=_zhou_run,
    ),
}
