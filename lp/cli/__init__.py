"""The ``lp`` command line.

Subcommands are registered by ``_add_<name>(subparsers)`` functions that define their options and
set ``func`` to a ``cmd_<name>(args) -> int`` function; :func:`main` dispatches and turns every
:class:`lp.errors.LpError` into one line ``lp: error: <message>`` on stderr with exit code 2.

Exit codes: 0 success; 1 the adjustment ran but did not converge (the report is still printed and
written); 2 bad input or an ill-posed problem (usage errors too, as argparse does).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lp.errors import InputError, LpError, one_line
from lp.outputs import STDOUT, claim_stdout, note_written, write_output

PROG = "lp"

EXIT_OK = 0
EXIT_NOT_CONVERGED = 1
EXIT_ERROR = 2

DESCRIPTION = """\
Photogrammetric least-squares adjustment of parts made of lines, circles and points seen in
calibrated (or self-calibrated) cameras. A scene file (TOML or YAML, see docs/scene-format.md)
describes cameras, curves, observations (CSV files or simulated) and options.
"""

EPILOG = """\
exit codes:
  0  success
  1  the adjustment did not converge (report still printed / written)
  2  bad input (file, key and problem named), an ill-posed problem (too few observations,
     points behind a camera, undetermined parameters) or a usage error

Run 'lp COMMAND --help' for the options of a command.
"""

ADJUST_DESCRIPTION = """\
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

ADJUST_EPILOG = """\
examples:
  lp adjust fixtures/default.toml
  lp adjust scene.yaml --json out/report.json --html out/report.html --quiet
  lp adjust scene.toml --apriori
  lp adjust fixtures/table11.toml --json out/table11.json --step out/table11.step
  lp adjust fixtures/default.toml --json - | python3 -m json.tool

errors are printed as one line 'lp: error: FILE: KEY: PROBLEM' and exit with code 2.
"""


def error_message(exc: BaseException, scene_path=None) -> str:
    """The one-line message printed for an error (``InputError`` already names its file; other
    errors of a scene are prefixed with the scene path)."""
    msg = one_line(str(exc)) or type(exc).__name__
    if scene_path is not None and not isinstance(exc, InputError):
        msg = f"{scene_path}: {msg}"
    return msg


# ---------------------------------------------------------------------------------------------
# adjust
# ---------------------------------------------------------------------------------------------


def _add_adjust(sub) -> None:
    p = sub.add_parser("adjust", help="solve the adjustment of a scene file and print its report",
                       description=ADJUST_DESCRIPTION, epilog=ADJUST_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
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
    p.set_defaults(func=cmd_adjust)


def _text_stream(to_stdout: bool):
    """Where a command's text goes: stdout, or stderr when a document (--json -) takes stdout."""
    return sys.stderr if to_stdout else sys.stdout


def cmd_adjust(args) -> int:
    """``lp adjust SCENE``: load, analyze, solve, print the report, write JSON/HTML/STEP/STL when asked
    (each file named on stderr); ``-`` as the JSON or HTML path writes it to stdout and the report
    text to stderr."""
    from lp.scene.sections import load_scene

    step, stl = getattr(args, "step", None), getattr(args, "stl", None)
    for key, path in (("--step", step), ("--stl", stl)):
        if path is not None and str(path) == STDOUT:
            raise InputError(None, key, "'-' (standard output) is not supported for CAD files: give a file name")
    to_stdout = claim_stdout(**{"--json": args.json, "--html": args.html})
    scene = load_scene(args.scene)
    if (step or stl) and not scene.parts:
        raise InputError(args.scene, None, f"{'--step' if step else '--stl'}: the scene has no [parts.NAME] to export")
    for w in scene.warnings:
        print(f"{PROG}: warning: {w}", file=sys.stderr)
    solution = scene.solve()
    report = scene.report(solution, scale_by_sigma0=False if args.apriori else None)
    n_res = scene.report_options.n_residuals
    if not args.quiet:
        out = _text_stream(to_stdout)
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
    if not solution.converged:
        print(f"{PROG}: warning: the adjustment did not converge: {solution.message}", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    return EXIT_OK


# ---------------------------------------------------------------------------------------------
# montecarlo
# ---------------------------------------------------------------------------------------------

MONTECARLO_DESCRIPTION = """\
Re-simulate the noise of SCENE (it needs a [simulate] block) TRIALS times with consecutive seeds,
adjust each trial from the scene's initial values, and compare, per free parameter, the empirical
bias, RMSE and standard deviation with the predicted σ (the a priori σ of the adjustment, i.e. the
Cramér-Rao bound of this Gaussian model). The ratio empirical std / predicted σ is given with its
95 % band for the number of converged trials.
"""


def _add_montecarlo(sub) -> None:
    p = sub.add_parser("montecarlo", help="Monte-Carlo study of a simulated scene: predicted σ vs scatter",
                       description=MONTECARLO_DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scene", metavar="SCENE", help="scene file with a [simulate] block")
    p.add_argument("--trials", type=int, default=50, help="number of trials (default 50)")
    p.add_argument("--sigma", type=float, metavar="PX", help="image noise σ in px (default: the scene's)")
    p.add_argument("--seed", type=int, default=1000, help="seed of the first trial (default 1000)")
    p.add_argument("--json", metavar="PATH", help="write the rows as JSON to PATH ('-': stdout, the table then "
                                                  "goes to stderr)")
    p.add_argument("--html", metavar="PATH", help="write an HTML page with histograms to PATH ('-': stdout)")
    p.add_argument("--quiet", "-q", action="store_true",
                   help="no table, no progress bar, no names of the files written")
    p.set_defaults(func=cmd_montecarlo)


def cmd_montecarlo(args) -> int:
    """``lp montecarlo SCENE --trials N [--sigma PX]``: the table (stderr when ``--json -`` or
    ``--html -`` takes stdout), the JSON and HTML files (each named on stderr)."""
    from lp.sim.montecarlo import run_montecarlo

    if args.trials < 3:
        raise InputError(None, "--trials", f"needs at least 3 trials, not {args.trials}")
    if args.sigma is not None and not (args.sigma > 0 and args.sigma < float("inf")):
        raise InputError(None, "--sigma", f"must be a positive number of pixels, not {args.sigma}")
    to_stdout = claim_stdout(**{"--json": args.json, "--html": args.html})
    res = run_montecarlo(args.scene, args.trials, args.sigma, args.seed, progress=not args.quiet)
    if not args.quiet:
        _text_stream(to_stdout).write(res.to_text())
    if args.json:
        write_output(args.json, res.to_json, "Monte-Carlo JSON", args.quiet)
    if args.html:
        write_output(args.html, res.to_html, "Monte-Carlo HTML", args.quiet)
    return EXIT_OK


# ---------------------------------------------------------------------------------------------
# calibrate (issue 6; the work is done in lp/cli/calibrate.py)
# ---------------------------------------------------------------------------------------------


def _add_calibrate(sub) -> None:
    from lp.cli.calibrate import DESCRIPTION as CAL_DESCRIPTION, EPILOG as CAL_EPILOG, add_arguments

    p = sub.add_parser("calibrate", help="calibrate a camera: lines (seed 002), dlt, tsai, zhang, yakimovsky, compare",
                       description=CAL_DESCRIPTION, epilog=CAL_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    p.set_defaults(func=cmd_calibrate)


def cmd_calibrate(args) -> int:
    """``lp calibrate METHOD [INPUT] [options]`` (see lp/cli/calibrate.py and docs/calibration.md)."""
    from lp.cli.calibrate import run

    return run(args)


# ---------------------------------------------------------------------------------------------
# reproduce (issue 4; the experiments are registered in lp/experiments/__init__.py)
# ---------------------------------------------------------------------------------------------


def _add_reproduce(sub) -> None:
    from lp.experiments import EXPERIMENTS

    p = sub.add_parser("reproduce", help="reproduce a seed's published experiment: " + ", ".join(EXPERIMENTS),
                       description="Reproduce a seed's published experiment and write its tables with the "
                                   "paper's values side by side.")
    rsub = p.add_subparsers(dest="experiment", metavar="EXPERIMENT", title="experiments", required=True)
    for name, exp in EXPERIMENTS.items():
        ep = rsub.add_parser(name, help=exp.help, description=exp.description)
        exp.add_arguments(ep)
        ep.set_defaults(func=exp.run)


# ---------------------------------------------------------------------------------------------
# entry point
# ---------------------------------------------------------------------------------------------

#: subcommand registrars, in --help order; later: simulate, reproduce, montecarlo, calibrate, measure.
COMMANDS = (_add_adjust, _add_montecarlo, _add_calibrate, _add_reproduce)


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("lp-photogrammetry")
    except Exception:  # not installed as a distribution
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(prog=PROG, description=DESCRIPTION, epilog=EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for add in COMMANDS:
        add(sub)
    return parser


def main(argv=None) -> int:
    """Run the command line (``argv`` without the program name; default ``sys.argv[1:]``).

    Returns the exit code when called as a function; ``sys.exit`` is done by the console script and
    by ``python -m lp.cli``. Errors of the toolkit (:class:`lp.errors.LpError`) and a missing or
    unreadable scene file print ``lp: error: <message>`` (one line) and give 2.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return EXIT_ERROR
    scene_path = getattr(args, "scene", None)
    try:
        return args.func(args)
    except LpError as exc:
        print(f"{PROG}: error: {error_message(exc, scene_path)}", file=sys.stderr)
        return EXIT_ERROR
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        name = exc.filename if exc.filename is not None else scene_path
        print(f"{PROG}: error: {name}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


# ---------------------------------------------------------------------------------------------
# simulate (issue 4 §1; the work is done in lp/sim/part.py)
# ---------------------------------------------------------------------------------------------


def _add_simulate(sub) -> None:
    from lp.sim.part import CLI_DESCRIPTION, CLI_EPILOG, CLI_HELP, add_arguments

    p = sub.add_parser("simulate", help=CLI_HELP, description=CLI_DESCRIPTION, epilog=CLI_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    p.set_defaults(func=cmd_simulate)


def cmd_simulate(args) -> int:
    """``lp simulate PART CAMERAS --out DIR [options]`` (lp/sim/part.py, docs/simulation.md)."""
    from lp.sim.part import run_cli

    return run_cli(args)


COMMANDS = COMMANDS + (_add_simulate,)


# ---------------------------------------------------------------------------------------------
# measure (issue 5; the work is done in lp/image/measure.py, docs/tutorial-measure.md)
# ---------------------------------------------------------------------------------------------


def _add_measure(sub) -> None:
    from lp.cli.measure import CLI_DESCRIPTION, CLI_EPILOG, CLI_HELP, add_arguments

    p = sub.add_parser("measure", help=CLI_HELP, description=CLI_DESCRIPTION, epilog=CLI_EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    p.set_defaults(func=cmd_measure)


def cmd_measure(args) -> int:
    """``lp measure --part PART --cameras CAMS IMAGE... [--json] [--html] [--out DIR]`` (lp/image/measure.py)."""
    from lp.cli.measure import run_cli

    return run_cli(args)


COMMANDS = COMMANDS + (_add_measure,)


if __name__ == "__main__":
    sys.exit(main())
