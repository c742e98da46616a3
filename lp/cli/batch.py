"""``lp batch SCENES...``: adjust many scene files at once, one summary table and a JSON report each.

Module contract (every ``lp.cli`` command module): :data:`HELP`, :data:`DESCRIPTION`, :data:`EPILOG`,
:func:`add_arguments` and :func:`run`; the work is :func:`lp.scene.batch.run_batch` on
:func:`lp.jobs.run_jobs`, imported inside :func:`run`.
"""
from __future__ import annotations

import sys

from lp.cli import printable
from lp.cli.parallel import add_parallel_arguments, parallel_options
from lp.errors import EXIT_NOT_CONVERGED, EXIT_NOT_TRUSTWORTHY, EXIT_OK
from lp.outputs import claim_stdout, write_output

HELP = "adjust many scene files at once: a summary table and a JSON report each"

DESCRIPTION = """\
Adjust every scene named by SCENES (files, directories or quoted globs such as 'scenes/*.toml';
'**' searches sub-folders) as lp adjust does, as independent jobs on a local Dask cluster (or an
existing one, or in this process with --workers 1), and print one line per scene: converged,
iterations, σ0, dof, the χ² test of σ0, the largest |err|/σ where the scene knows the truth, the
number of warnings and the time. --json-dir DIR writes each scene's report (the JSON of lp adjust,
docs/report-json.md) to DIR/STEM.json; --summary PATH writes the table as JSON.

A scene that cannot be loaded or solved is a line with its error, and the batch goes on.
"""

EPILOG = """\
examples:
  lp batch 'scenes/*.toml' --json-dir out/
  lp batch fixtures/ --workers 2 --summary out/batch.json
  lp batch 'runs/**/*.toml' --scheduler tcp://10.0.0.5:8786 --job-timeout 600

exit codes:
  0  every scene converged without a warning
  1  some scene did not converge, failed or timed out
  2  bad input (no scene matched, bad option)
  3  every scene converged, some with warnings
"""


def add_arguments(p) -> None:
    """Add the options of ``lp batch`` to the argparse parser ``p``."""
    p.add_argument("scenes", metavar="SCENES", nargs="+", help="scene files, directories or quoted globs")
    p.add_argument("--json-dir", metavar="DIR", help="write each scene's JSON report to DIR/STEM.json")
    p.add_argument("--summary", metavar="PATH", help="write the summary table as JSON to PATH ('-': stdout)")
    p.add_argument("--apriori", action="store_true", help="a priori σ's in the reports (as lp adjust --apriori)")
    p.add_argument("--quiet", "-q", action="store_true", help="no table, no progress bar, no names of files written")
    add_parallel_arguments(p)


def run(args) -> int:
    """Run ``lp batch`` for the parsed ``args``: expand the scenes, adjust them as jobs, print the
    table (stderr when ``--summary -`` takes stdout), write the reports and the summary. Returns
    :data:`lp.errors.EXIT_OK` when every scene converged without warnings,
    :data:`lp.errors.EXIT_NOT_TRUSTWORTHY` when all converged but some have warnings, else
    :data:`lp.errors.EXIT_NOT_CONVERGED`. Raises :class:`lp.errors.InputError` for a pattern that
    matches nothing and for bad runner options."""
    from lp.scene.batch import expand_scenes, run_batch, write_summary

    to_stdout = claim_stdout(**{"--summary": args.summary})
    scenes = expand_scenes(args.scenes)
    result = run_batch(scenes, args.json_dir, apriori=args.apriori, progress=not args.quiet,
                       **parallel_options(args))
    if not args.quiet:
        (sys.stderr if to_stdout else sys.stdout).write(printable_lines(result.summary_text()))
    if args.summary:
        write_output(args.summary, lambda path: write_summary(result, path), "batch summary", args.quiet)
    c = result.counts
    if c["not_converged"] or c["error"] or c["timeout"]:
        return EXIT_NOT_CONVERGED
    return EXIT_NOT_TRUSTWORTHY if c["warnings"] else EXIT_OK


def printable_lines(text: str) -> str:
    """``text`` with every line made printable (:func:`lp.cli.printable`)."""
    return "".join(printable(line) + "\n" for line in text.splitlines())
