"""``lp adjust SCENE``: load a scene file, solve its adjustment, print and write its precision report.

Module contract (every ``lp.cli`` command module): :data:`HELP`, :data:`DESCRIPTION`, :data:`EPILOG`,
:func:`add_arguments` and :func:`run`; the work is done by :mod:`lp.scene.sections` (the scene),
:mod:`lp.solution` and :mod:`lp.report`, imported inside :func:`run`.
"""
from __future__ import annotations

import sys
from pathlib import Path

from lp.cli import printable
from lp.errors import EXIT_NOT_CONVERGED, EXIT_NOT_TRUSTWORTHY, EXIT_OK, InputError, one_line
from lp.outputs import STDOUT, claim_stdout, note_written, write_output

HELP = "solve the adjustment of a scene file and print its report"

DESCRIPTION = """\
Load SCENE, analyze and solve the least-squares adjustment and print the precision report
(summary with σ0, dof and χ² test; every parameter with σ, 95 % interval, and truth and err/σ when
the scene knows the true values; strong correlations; per-image RMS; largest standardized
residuals; priors).

σ's are a posteriori (a priori σ × σ0) unless --apriori is given or the scene sets
[report] scale_by_sigma0 = false.

The scene file has the tables [cameras.NAME], [curves.NAME] (type "line" or "circle"),
[points.NAME], [parts.NAME] (CSG parts: csg = "(a | b) - c" over [parts.NAME.primitives.LEAF] of
type box, cylinder, frustum, sphere or spheroid), [[observations]] (curve_points, control_points,
tie_points, imaged_point; from CSV files or inline rows), [simulate] (curve points drawn from the
true values; for parts, the visible edges and outlines after hidden-line removal), [[priors]]
(value, distance), top-level fixed = [...] and equal = [[a, b], ...], [solver] and [report]; file
names are relative to the scene file. Every key, type, default and unit: docs/scene-format.md.

--step / --stl write the adjusted parts (cadquery) with the estimated primitive parameters; with
several parts, PATH gets -NAME before its suffix.

Every file written is named on stderr ('wrote PATH (what)'; not with --quiet). --json - (or
--html -) writes that document to stdout instead of a file; the report text then goes to stderr
(--quiet drops it), so stdout holds the document alone.
"""

EPILOG = """\
examples:
  lp adjust fixtures/default.toml
  lp adjust scene.yaml --json out/report.json --html out/report.html --quiet
  lp adjust scene.toml --apriori
  lp adjust fixtures/table11.toml --json out/table11.json --step out/table11.step
  lp adjust fixtures/default.toml --json - | python3 -m json.tool

exit codes:
  0  converged, no warning
  1  the adjustment did not converge (report still printed and written)
  2  error: printed as one line 'lp: error: FILE: KEY: PROBLEM'
  3  converged but not to be trusted: the report starts with WARNING lines (also one line each on
     stderr as 'lp: warning: ...', and "warnings" in the JSON): vᵀPv far above its χ² distribution
     (upper-tail probability < 1e-6) or curve points off their curve while it passes near them (a
     false minimum), or a parameter's σ not to be trusted (the cost at ±2σ far from the quadratic
     prediction; docs/solver.md). σ0 below 1 (the χ² test failing low) gives no warning.
"""


def add_arguments(p) -> None:
    """Add the options of ``lp adjust`` to the argparse parser ``p``."""
    p.add_argument("scene", metavar="SCENE", help="scene file (.toml, .yaml or .yml)")
    p.add_argument("--json", metavar="PATH", help="write the report as JSON (docs/report-json.md) to PATH "
                                                  "('-': stdout, the report text then goes to stderr)")
    p.add_argument("--html", metavar="PATH", help="write the report as a self-contained HTML page to PATH "
                                                  "('-': stdout, the report text then goes to stderr)")
    p.add_argument("--apriori", action="store_true",
                   help="report a priori σ's (no scaling by σ0); 95%% intervals then use the normal quantile")
    p.add_argument("--step", metavar="PATH", help="write the adjusted CSG part(s) as STEP to PATH")
    p.add_argument("--stl", metavar="PATH", help="write the adjusted CSG part(s) as STL to PATH")
    p.add_argument("--quiet", "-q", action="store_true",
                   help="do not print the report text nor the names of the files written")


def run(args) -> int:
    """Run ``lp adjust`` for the parsed ``args``: load, analyze, solve, print the report, write
    JSON/HTML/STEP/STL when asked (each file named on stderr); ``-`` as the JSON or HTML path writes
    it to stdout and the report text to stderr.

    Returns :data:`lp.errors.EXIT_OK`, :data:`lp.errors.EXIT_NOT_CONVERGED` (with a warning on
    stderr) when the adjustment did not converge, or :data:`lp.errors.EXIT_NOT_TRUSTWORTHY` when it
    converged but the report has warnings (each written to stderr as one line ``lp: warning: ...``,
    with or without --quiet). Raises :class:`lp.errors.InputError` for ``-`` as a
    CAD path, for --step/--stl on a scene without parts and for an unwritable CAD file; the errors of
    loading and solving the scene propagate.
    """
    from lp.scene import load_scene

    step, stl = getattr(args, "step", None), getattr(args, "stl", None)
    for key, path in (("--step", step), ("--stl", stl)):
        if path is not None and str(path) == STDOUT:
            raise InputError(None, key, "'-' (standard output) is not supported for CAD files: give a file name")
    to_stdout = claim_stdout(**{"--json": args.json, "--html": args.html})
    scene = load_scene(args.scene)
    if (step or stl) and not scene.parts:
        raise InputError(args.scene, None, f"{'--step' if step else '--stl'}: the scene has no [parts.NAME] to export")
    solution = scene.solve()
    # the scene's warnings once the adjustment ran: an error stops with its one line alone
    for w in scene.warnings:
        print(f"lp: warning: {printable(one_line(w))}", file=sys.stderr)
    report = scene.report(solution, scale_by_sigma0=False if args.apriori else None)
    n_res = scene.report_options.n_residuals
    if not args.quiet:
        out = sys.stderr if to_stdout else sys.stdout
        out.write(report.to_text(n_residuals=n_res))
        out.flush()
    if args.json:
        write_output(args.json, lambda p: report.to_json(p, n_residuals=n_res), "JSON report", args.quiet)
    if args.html:
        write_output(args.html, lambda p: report.to_html(p, n_residuals=n_res), "HTML report", args.quiet)
    if step or stl:
        try:
            written = scene.export_parts(solution, step=step, stl=stl)
        except OSError as exc:
            raise InputError(step or stl, None, f"cannot write the part ({exc.strerror or exc})") from None
        for path in written:
            note_written(path, f"{Path(path).suffix.lstrip('.').upper() or 'CAD'} of the adjusted part", args.quiet)
    for w in report.warnings:
        print(f"lp: warning: {printable(one_line(w.message))}", file=sys.stderr)
    if not solution.converged:
        print(f"lp: warning: the adjustment did not converge: {solution.message}", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    return EXIT_NOT_TRUSTWORTHY if report.warnings else EXIT_OK
