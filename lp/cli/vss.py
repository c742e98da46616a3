"""``lp vss SUBCOMMAND``: the Eindhoven Vision Survey System of seed 000 (knowledge base, GR, GR → GM).

Module contract (every ``lp.cli`` command module): :data:`HELP`, :data:`DESCRIPTION`, :data:`EPILOG`,
:func:`add_arguments` and :func:`run`. ``lp vss`` is a group: each entry of :data:`SUBCOMMANDS` is one
sub-command with its own sub-parser (today ``reconstruct``). The work is done by :mod:`lp.vss`
(:mod:`lp.vss.models_toml`, :mod:`lp.vss.reconstruct`, :mod:`lp.vss.refine`), imported inside
:func:`run_reconstruct`, so ``lp --help`` stays fast.
"""
from __future__ import annotations

import argparse
import difflib
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from lp.errors import EXIT_ERROR, EXIT_NOT_CONVERGED, EXIT_NOT_TRUSTWORTHY, EXIT_OK, InputError, ProblemError, one_line
from lp.outputs import claim_stdout, write_output
from lp.cli import vss_cluster, vss_survey

__all__ = ["HELP", "DESCRIPTION", "EPILOG", "SUBCOMMANDS", "Subcommand", "add_arguments", "run",
           "reconstruct_arguments", "run_reconstruct"]


@dataclass(frozen=True)
class Subcommand:
    """One ``lp vss`` sub-command: its ``help`` line, ``description`` and ``epilog``,
    ``add_arguments(parser)`` and ``run(args) -> exit code``."""

    help: str
    description: str
    epilog: str
    add_arguments: Callable
    run: Callable


def reconstruct_arguments(p) -> None:
    """Add the options of ``lp vss reconstruct`` to the argparse parser ``p``."""
    p.add_argument("--model", metavar="MODEL", required=True,
                   help="knowledge base: a model.opc file (seed 000 Table 1 form) or a .toml file (docs/vss.md)")
    p.add_argument("--type", metavar="NAME", required=True, dest="type_name",
                   help="the object type (model name) in MODEL, e.g. t-stiffener, cube")
    p.add_argument("--camera", metavar="CAMERA", action="append", required=True,
                   help="camera file of one image (scene-file camera format, one [cameras.NAME]; "
                        "docs/scene-format.md); repeat for several images, paired in order with --segments")
    p.add_argument("--segments", metavar="SEGMENTS", action="append", required=True,
                   help="segments CSV of that image: edge,u1,v1,u2,v2[,sigma] with the model's 1-based edge "
                        "numbers; repeat for several images")
    p.add_argument("--sigma", metavar="PX", type=float, default=1.0,
                   help="σ (px) of the segment endpoints where the CSV gives none (default 1)")
    p.add_argument("--pose", choices=("ground", "free"), default="ground",
                   help="pose of the fitted polyhedron: 'ground' (X0, Y0, heading on the ground plane, "
                        "default) or 'free' (position and rotation)")
    p.add_argument("--trace", action="store_true",
                   help="print GR's trace (rule, input facts -> new fact) and the Table 2 matrix")
    p.add_argument("--adjust", action="store_true",
                   help="refine by the adjustment from GR's start (segment endpoints as points on the "
                        "edges, cameras fixed) and print its precision report")
    p.add_argument("--apriori", action="store_true",
                   help="--adjust: report a priori σ's (no scaling by σ0; e.g. for noise-free segments)")
    p.add_argument("--json", metavar="PATH",
                   help="write vertices, dimensions, pose, trace, contradiction, what GR could not derive "
                        "(and the adjustment's report with --adjust) as JSON ('-': stdout, the text then goes to stderr)")
    p.add_argument("--html", metavar="PATH", help="write a self-contained HTML page ('-': stdout)")
    p.add_argument("--out", metavar="DIR",
                   help="write DIR/vss.json and DIR/vss.html (and DIR/report.txt with --adjust)")
    p.add_argument("--quiet", "-q", action="store_true", help="no text, no names of the files written")


def _model(path, name):
    """The object model ``name`` of the knowledge base file ``path`` (InputError with "did you mean")."""
    from lp.vss.models_toml import load_knowledge_base

    kb = load_knowledge_base(path)
    names = kb.names() if callable(kb.names) else kb.names
    if name not in names:
        close = difflib.get_close_matches(name, names, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise InputError(path, "--type", f"no object type {name!r} (types: {', '.join(names)}){hint}")
    return kb[name]


def run_reconstruct(args) -> int:
    """Run ``lp vss reconstruct`` for the parsed ``args``: read the model and the views, run GR and
    the fit of the polyhedron (:func:`lp.vss.reconstruct.reconstruct_views`), print what GR found,
    with ``--trace`` the trace and Table 2, with ``--adjust`` the adjustment's report; write
    ``--json`` / ``--html`` / ``--out``.

    Returns :data:`lp.errors.EXIT_NOT_TRUSTWORTHY` when GR stopped on a contradiction (its sentence
    first, also on stderr as ``lp: warning: ...``) or the adjustment's report has warnings,
    :data:`lp.errors.EXIT_NOT_CONVERGED` when the adjustment did not converge, else
    :data:`lp.errors.EXIT_OK`. Raises :class:`lp.errors.InputError` for bad input (files, type,
    edge numbers, unequal numbers of --camera and --segments) and :class:`lp.errors.ProblemError`
    for --adjust without a start."""
    from lp.vss.engine import render_table2, trace_rows
    from lp.vss.reconstruct import reconstruct_views
    from lp.vss.refine import adjust_reconstruction, html_page, read_view, result_dict, summary_text, trace_lines

    outs = {"--json": args.json, "--html": args.html}
    to_stdout = claim_stdout(**outs)
    cams, segs = args.camera or [], args.segments or []
    if len(cams) != len(segs):
        raise InputError(None, "--camera/--segments",
                         f"{len(cams)} --camera and {len(segs)} --segments: give one camera file per segments file")
    def check_file(p):
        if not Path(p).is_file():
            raise InputError(p, None, "file not found" if not Path(p).exists() else "not a regular file")

    check_file(args.model)
    model = _model(args.model, args.type_name)
    for p in [*cams, *segs]:
        check_file(p)
    views = [read_view(c, s, model.n_edges, args.sigma) for c, s in zip(cams, segs)]
    rec = reconstruct_views(model, views, pose=args.pose)
    gr = rec.gr
    out = sys.stderr if to_stdout else sys.stdout
    text = summary_text(model, rec)
    table2 = render_table2(trace_rows(gr, model.n_edges), model.n_edges)
    if args.trace:
        text += "\ntrace (fact  rule(input facts) -> new fact):\n" + "\n".join(trace_lines(gr)) + "\n"
        text += "\nTable 2 (per edge: d direction, p point, s plane; x known, + new, . unknown):\n" + table2
    report = solution = None
    if not args.quiet:  # GR's result first: it stands even when the adjustment is ill-posed
        out.write(text)
        out.flush()
    if args.adjust and gr.contradiction is None:
        if rec.start is None:
            raise ProblemError(f"--adjust: no start for the adjustment: {rec.problem}")
        solution, report = adjust_reconstruction(rec, views, scale_by_sigma0=not args.apriori)
        if not args.quiet:
            out.write("\nadjustment from GR's start:\n" + report.to_text())
            out.flush()
    doc = result_dict(model, rec, report)
    doc["views"] = [{"camera": str(c), "segments": str(s)} for c, s in zip(cams, segs)]
    page = html_page(model, rec, report, table2 if args.trace else None)

    def dump(path):
        import json

        Path(path).write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n", encoding="utf-8")

    if args.json:
        write_output(args.json, dump, "JSON result", args.quiet, suffix=".json")
    if args.html:
        write_output(args.html, lambda p: Path(p).write_text(page, encoding="utf-8"), "HTML page", args.quiet)
    if args.out:
        d = Path(args.out)
        if d.exists() and not d.is_dir():
            raise InputError(d, "--out", "exists and is not a directory")
        write_output(d / "vss.json", dump, "JSON result", args.quiet)
        write_output(d / "vss.html", lambda p: Path(p).write_text(page, encoding="utf-8"), "HTML page", args.quiet)
        if report is not None:
            write_output(d / "report.txt", lambda p: Path(p).write_text(report.to_text(), encoding="utf-8"),
                         "report text", args.quiet)
    if gr.contradiction is not None:
        print(f"lp: warning: {one_line(str(gr.contradiction))}", file=sys.stderr)
        return EXIT_NOT_TRUSTWORTHY
    if report is not None:
        for w in report.warnings:
            print(f"lp: warning: {one_line(w.message)}", file=sys.stderr)
        if not solution.converged:
            print(f"lp: warning: the adjustment did not converge: {solution.message}", file=sys.stderr)
            return EXIT_NOT_CONVERGED
        if report.warnings:
            return EXIT_NOT_TRUSTWORTHY
    return EXIT_OK


RECONSTRUCT_DESCRIPTION = """\
Geometrical Reconstruction (GR, seed 000 §2) of one object part from labelled line segments in one or
more calibrated images: each segment and its camera give an interpretation plane; the production
rules derive the part's vertices from those planes and the model's a priori facts (set-parameters,
relations); the model's variable-dimension polyhedron is fitted to the vertices found, which gives
its dimensions and pose. Prints GR's vertices (world mm), the dimensions and pose of the fit and what
GR could not derive. A contradiction (a vertex within an edge, a relation violated beyond its
tolerance, lines that should meet but do not) stops GR: its sentence (rule, facts, numbers) comes
first and the exit code is 3.

--adjust refines the result by the adjustment (the polyhedron's dimensions and pose from the segment
endpoints as points on the edges' lines, cameras fixed), starting from GR's fit, and prints the usual
precision report per dimension.

The segments CSV has a header row and the columns edge,u1,v1,u2,v2 and optionally sigma (px); the
edge numbers are the model's (1-based), as Structural Matching delivers them; several rows per edge
are allowed. Formats and API: docs/vss.md.
"""

RECONSTRUCT_EPILOG = """\
examples:
  lp vss reconstruct --model fixtures/vss/model.opc --type t-stiffener \\
      --camera fixtures/vss/examples/t-stiffener_camera.yaml \\
      --segments fixtures/vss/examples/t-stiffener_segments.csv --adjust
  lp vss reconstruct --model fixtures/vss/models.toml --type cube \\
      --camera fixtures/vss/examples/cube_camera.yaml \\
      --segments fixtures/vss/examples/cube_segments.csv --trace --json out/cube.json

exit codes:
  0  success
  1  --adjust: the adjustment did not converge (report still printed and written)
  2  error: printed as one line 'lp: error: FILE: KEY: PROBLEM'
  3  not to be trusted: GR stopped on a contradiction, or the adjustment's report has warnings
"""

#: the ``lp vss`` sub-commands, in --help order
SUBCOMMANDS = {
    "reconstruct": Subcommand(
        help="GR of an object part from labelled segments in calibrated images (optionally refined by the adjustment)",
        description=RECONSTRUCT_DESCRIPTION, epilog=RECONSTRUCT_EPILOG,
        add_arguments=reconstruct_arguments, run=run_reconstruct,
    ),
    "cluster": Subcommand(
        help=vss_cluster.HELP, description=vss_cluster.DESCRIPTION, epilog=vss_cluster.EPILOG,
        add_arguments=vss_cluster.add_arguments, run=vss_cluster.run,
    ),
    "survey": Subcommand(
        help=vss_survey.HELP, description=vss_survey.DESCRIPTION, epilog=vss_survey.EPILOG,
        add_arguments=vss_survey.add_arguments, run=vss_survey.run,
    ),
}

HELP = "seed 000's Vision Survey System: " + ", ".join(SUBCOMMANDS) + " (GR, OPC clustering, fused adjustment)"

DESCRIPTION = """\
Seed 000's Eindhoven Vision Survey System: object models in a knowledge base (model.opc or TOML),
Geometrical Reconstruction (GR) by production rules from labelled line segments, and GR's result
as the start of the adjustment (GR -> GM); object-part compatibility (OPC) and clustering of parts
seen from several viewpoints; the survey pipeline of a simulated workpiece, fused by one adjustment
per object. docs/vss.md (its OPC, clustering and survey parts too).
"""

EPILOG = """\
Run 'lp vss SUBCOMMAND --help' for the options of a sub-command.
"""


def add_arguments(p) -> None:
    """Add the sub-commands of ``lp vss`` (:data:`SUBCOMMANDS`) to the argparse parser ``p``."""
    sub = p.add_subparsers(dest="vss_command", metavar="SUBCOMMAND", title="sub-commands")
    for name, sc in SUBCOMMANDS.items():
        sp = sub.add_parser(name, help=sc.help, description=sc.description, epilog=sc.epilog,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
        sc.add_arguments(sp)


def run(args) -> int:
    """Run the ``lp vss`` sub-command of the parsed ``args``; without one, print the usage on stderr
    and return :data:`lp.errors.EXIT_ERROR`."""
    name = getattr(args, "vss_command", None)
    if name is None:
        print("lp vss: give a sub-command: " + ", ".join(SUBCOMMANDS) + " ('lp vss --help')", file=sys.stderr)
        return EXIT_ERROR
    return SUBCOMMANDS[name].run(args)
