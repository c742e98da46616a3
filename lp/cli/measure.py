"""``lp measure --part PART --cameras CAMS IMAGE...``: the command line of :mod:`lp.image.measure`
(reading the part, cameras and images, writing the report, overlays and STEP). The measurement
itself is :func:`lp.image.measure.measure`.

Module contract (every ``lp.cli`` command module): :data:`HELP`, :data:`DESCRIPTION`, :data:`EPILOG`,
:func:`add_arguments` and :func:`run`; the measurement modules are imported inside :func:`run`.
"""
from __future__ import annotations

from pathlib import Path

from lp.cli.inputs import cameras_and_images
from lp.errors import EXIT_NOT_CONVERGED, EXIT_NOT_TRUSTWORTHY, EXIT_OK, one_line

HELP = "measure a CAD part in images: association of edges, robust adjustment, overlays, STEP"

DESCRIPTION = """\
Measure the part of PART (a scene file with [parts.NAME] tables: its CSG expression, design
dimensions and, as `initial`, the starting values) in the IMAGEs taken by the calibrated and oriented
cameras of CAMS (held fixed). Each round projects the visible edges and outlines of the part at its
current values (hidden lines removed), searches each image along their normals within the round's
range for the best edge response, and adjusts the part robustly (Tukey IRLS; Baarda data snooping
at the finest range); the range shrinks coarse to fine (--ranges) until the assignment is stable.

CAMS: a scene file with [cameras.NAME] tables (PART itself is fine), a directory of OpenCV camera
YAML files (with rvec and tvec) named like the images, or a comma-separated list of such files in
the order of the images. With a scene file each image goes to the camera named like its file stem,
or, if no camera has that name, to the cameras in file order.

Written to --out DIR (default ./measure): report.txt, overlay_CAMERA.png per image (CAMERA made safe
for a file name, lp.outputs.safe_stem; adjusted model
edges in green, outlines in cyan, points used in blue, rejected points as red crosses, leaves shown
but not found in orange), PART.step
(the adjusted part) and measure.json (rounds, association counts, held parameters). σ's are a
posteriori unless --apriori; the a priori σ of each point comes from the image noise measured in
its image. Parameters the images do not determine are held at their design values and listed; a
leaf none of whose edges is found stays where the part file starts it, held whole and listed.

Every file written is named on stderr ('wrote PATH (what)'; not with --quiet). --json - (or --html -)
writes that report to stdout instead of a file; the report text then goes to stderr (--quiet drops
it), so stdout holds the document alone.
"""

EPILOG = """\
examples:
  lp simulate fixtures/cylinder.toml fixtures/cylinder.toml --out sim --blur 1 --noise 3
  lp measure --part fixtures/cylinder.toml --cameras fixtures/cylinder.toml --synthesize fitted \\
      sim/images/left.png sim/images/right.png
  lp measure --part part.toml --cameras cams/ img/left.png img/right.png --json out/report.json --out out

errors are printed as one line 'lp: error: FILE: KEY: PROBLEM' and exit with code 2; exit code 1:
the final adjustment did not converge; 3: it converged but the result is not to be trusted: an image
holds no edge of the part, --init recognize found the part's pose ambiguous, or the report starts
with WARNING lines (a false minimum, a weakly
determined parameter); each warning also on stderr as 'lp: warning: ...', as lp adjust.
"""


def add_arguments(p) -> None:
    """Add the options of ``lp measure`` to the argparse parser ``p``."""
    p.add_argument("images", nargs="+", metavar="IMAGE", help="one image per camera (PNG, JPEG, TIFF...)")
    p.add_argument("--part", required=True, metavar="PART", help="scene file with [parts.NAME] (.toml, .yaml, .yml)")
    p.add_argument("--name", metavar="NAME", help="which [parts.NAME] (needed when PART has several)")
    p.add_argument("--cameras", required=True, metavar="CAMS",
                   help="scene file with [cameras.NAME], a directory of OpenCV YAMLs, or a comma-separated list of them")
    p.add_argument("--out", metavar="DIR", default="measure", help="output directory (default ./measure)")
    p.add_argument("--json", metavar="PATH", help="write the report as JSON to PATH ('-': stdout, the report "
                                                  "text then goes to stderr)")
    p.add_argument("--html", metavar="PATH", help="write the report as HTML to PATH ('-': stdout, the report "
                                                  "text then goes to stderr)")
    p.add_argument("--ranges", default="16,8,4", metavar="PX,PX,...",
                   help="coarse-to-fine search ranges along the normals (default 16,8,4 px)")
    p.add_argument("--edges", choices=("step", "ridge"), default="step",
                   help="edge model: step (photographs, shaded images; default) or ridge (line drawings)")
    p.add_argument("--filter-sigma", type=float, default=1.0, metavar="PX", help="derivative filter scale (default 1 px)")
    p.add_argument("--noise", type=float, metavar="GRAY", help="image noise σ in gray levels (default: measured)")
    p.add_argument("--spacing", type=float, metavar="PX", help="sample spacing along the edges (default: 2 × filter support)")
    p.add_argument("--estimator", choices=("tukey", "huber", "none"), default="tukey", help="M-estimator (default tukey)")
    p.add_argument("--no-snooping", action="store_true", help="no Baarda data snooping")
    p.add_argument("--alpha", type=float, default=0.001, help="level of the w-test of data snooping (default 0.001)")
    p.add_argument("--hold", default="", metavar="LEAF.PARAM,...",
                   help="parameters held at their design values, e.g. hole.tilt_x,hole.tilt_y (or a whole LEAF)")
    p.add_argument("--max-rounds", type=int, default=10, metavar="N", help="most association rounds (default 10)")
    p.add_argument("--synthesize", choices=("none", "fitted", "shaded"), default="none",
                   help="correct the edge locator's photometric bias of shaded outlines by analysis by synthesis: "
                        "'fitted' fits a Lambert model's gain, offset and blur to each photograph (lp.image.photometry, "
                        "docs/photometry.md); 'shaded' uses lp.sim.render's default photometry and --blur")
    p.add_argument("--blur", type=float, default=0.0, metavar="PX",
                   help="blur σ of the images, for --synthesize shaded")
    p.add_argument("--apriori", action="store_true", help="report a priori σ's (no scaling by σ0)")
    p.add_argument("--quiet", "-q", action="store_true",
                   help="no report text, no progress bar, no names of the files written")
    p.add_argument("--init", choices=("start", "detect", "recognize"), default="start",
                   help="initial values: the part file's (start; default), improved from ellipses and line "
                        "segments detected in the images for cylinders, spheres and boxes (detect; lp.image.initial), "
                        "or the pose of the part recognised among others in the first two images, a stereo pair "
                        "(recognize; lp.recognition, docs/recognition.md)")


def _synthesizer(kind: str, part, cams, imgs, blur_px: float):
    """The ``synthesize`` of :class:`lp.image.measure.MeasureOptions` for ``lp measure --synthesize KIND``."""
    if kind == "fitted":
        from lp.image.photometry import FittedShading

        return FittedShading(part, {c.name: im for c, im in zip(cams, imgs)})
    if kind == "shaded":
        from lp.image.synthesis import rendered_synthesizer

        return rendered_synthesizer(part, blur_px)
    return None


def run(args) -> int:
    """Run ``lp measure`` for the parsed ``args``: read the inputs, run
    :func:`lp.image.measure.measure`, write the report, overlays and STEP (each file named on
    stderr); ``-`` as the JSON or HTML path writes that report to stdout and the text to stderr.

    Returns :data:`lp.errors.EXIT_OK`, :data:`lp.errors.EXIT_NOT_CONVERGED` (with a warning on
    stderr) when the final adjustment did not converge, or :data:`lp.errors.EXIT_NOT_TRUSTWORTHY` when
    it converged but an image holds no edge of the part (:meth:`lp.image.measure.MeasureResult.warnings`)
    or its report has warnings (each on stderr as ``lp: warning: ...``); bad options, files and images raise
    :class:`lp.errors.InputError`.
    """
    import sys

    import numpy as np

    from lp.errors import InputError
    from lp.variables import Values
    from lp.image.association import AssociationOptions
    from lp.image.holds import with_rotation_of
    from lp.image.measure import MeasureOptions, measure
    from lp.outputs import claim_stdout, note_written, write_output

    to_stdout = claim_stdout(**{"--json": args.json, "--html": args.html})
    text_out = sys.stderr if to_stdout else sys.stdout

    images = [Path(p) for p in args.images]
    try:
        ranges = tuple(float(x) for x in str(args.ranges).split(",") if x.strip())
    except ValueError:
        raise InputError(None, "--ranges", f"must be comma-separated numbers of pixels, not {args.ranges!r}") from None
    if not ranges or any(not (r > 0 and np.isfinite(r)) for r in ranges):
        raise InputError(None, "--ranges", f"must be positive numbers of pixels, not {args.ranges!r}")
    for key, v in (("--filter-sigma", args.filter_sigma), ("--blur", args.blur)):
        if not (np.isfinite(v) and v >= 0):
            raise InputError(None, key, f"must be a non-negative number, not {v}")
    if args.noise is not None and not (np.isfinite(args.noise) and args.noise > 0):
        raise InputError(None, "--noise", f"must be a positive number of gray levels, not {args.noise}")
    if args.spacing is not None and not (np.isfinite(args.spacing) and args.spacing > 0):
        raise InputError(None, "--spacing", f"must be a positive number of pixels, not {args.spacing}")
    if args.max_rounds < 1:
        raise InputError(None, "--max-rounds", f"must be at least 1, not {args.max_rounds}")
    if not (0 < args.alpha < 1):
        raise InputError(None, "--alpha", f"must be in (0, 1), not {args.alpha}")
    from lp.scene import load_part

    part = load_part(Path(args.part), args.name)
    entry, initial, truth = part.entry, part.initial, part.true
    cams, imgs = cameras_and_images(args.cameras, images)
    aopt = AssociationOptions(sigma=args.filter_sigma, edge_model=args.edges, noise_gray=args.noise,
                              spacing_px=args.spacing)
    opt = MeasureOptions(ranges_px=ranges, max_rounds=args.max_rounds, association=aopt,
                         estimator=None if args.estimator == "none" else args.estimator,
                         snooping=not args.no_snooping, alpha0=args.alpha, held_at="design",
                         synthesize=_synthesizer(args.synthesize, entry.node, cams, imgs, args.blur))
    if args.init == "detect":  # lp.image.initial: detected ellipses and segments give the start (docs/initial-values.md)
        from lp.image.initial import initial_values

        start = Values({v: initial[v] if v in initial else entry.design[v] for v in entry.variables.values()})
        det = initial_values(entry.node, cams, imgs, start)
        initial = Values({v: det.values[v] for v in start})
        if not args.quiet:
            for leaf, note in det.notes.items():
                print(f"initial values of {leaf}: {note}", file=text_out)
    start_warnings = []
    if args.init == "recognize":  # lp.recognition: the part found in the stereo pair moves the start rigidly
        from lp.recognition.handoff import recognized_start

        start = Values({v: initial[v] if v in initial else entry.design[v] for v in entry.variables.values()})
        initial, rec = recognized_start(entry, start, cams, imgs)
        opt.held_at = "initial"  # the design's pose is not where the part was found: hold at the recognised start
        for w in rec.warnings():
            start_warnings.append(f"--init recognize: {w}")
            print(f"lp: warning: --init recognize: {w}", file=sys.stderr)
        if not args.quiet:
            best = rec.instances[0]
            print(f"initial values of {entry.name}: recognised with support {best.support:.3f} "
                  f"({best.matched}/{best.visible} model points) in {rec.times['total']:.2f} s", file=text_out)
    hold = []
    for item in [x.strip() for x in str(args.hold).split(",") if x.strip()]:
        leaf, _, comp = item.partition(".")
        if leaf not in entry.variables:
            raise InputError(None, "--hold", f"'{leaf}' is not a primitive of part '{entry.name}' "
                                             f"(primitives: {', '.join(entry.variables)})")
        var = entry.variables[leaf]
        if comp and comp not in var.tangent_names:
            raise InputError(None, "--hold", f"{var.label} has no parameter '{comp}' (it has {', '.join(var.tangent_names)})")
        hold.append((leaf, comp) if comp else leaf)
    opt.hold = tuple(hold)
    if hold:  # the design value, not the start, for what is held by request
        design = entry.design
        for leaf_comp in hold:
            leaf, comp = (leaf_comp, None) if isinstance(leaf_comp, str) else leaf_comp
            var = entry.variables[leaf]
            comps = var.tangent_names if comp is None else (comp,)
            for c in comps:
                j = var.additive[var.tangent_names.index(c)]
                if j is None and var in initial and not np.allclose(initial[var], design[var]):
                    initial[var] = with_rotation_of(var, initial[var], design[var])
    names = [c.name or p.stem for c, p in zip(cams, images)]
    res = measure(entry.node, cams, imgs, initial, opt, names=names, progress=not args.quiet)
    report = res.report(truth=truth, scale_by_sigma0=not args.apriori)
    text = report.to_text()
    if not args.quiet:
        text_out.write(text)
        text_out.write(f"association: {res.message}; {sum(o.n for o in res.observations)} points, "
                       f"{len(res.solution.rejected)} rejected\n")
        text_out.flush()
    out = Path(args.out)
    try:
        paths = res.write(out, stem=entry.name)
        (out / "report.txt").write_text(text)
    except OSError as exc:
        raise InputError(getattr(exc, "filename", None) or out, None, f"cannot write the results ({exc.strerror or exc})") from None
    paths["report text"] = out / "report.txt"
    what = {"step": "STEP of the adjusted part", "summary": "rounds and association, JSON"}
    for k, p in paths.items():
        note_written(p, what.get(k, k), args.quiet)
    if args.json:
        write_output(args.json, report.to_json, "JSON report", args.quiet)
    if args.html:
        write_output(args.html, report.to_html, "HTML report", args.quiet)
    if not res.converged:
        print(f"lp: warning: {res.message}", file=sys.stderr)
    for w in res.warnings():
        print(f"lp: warning: {one_line(w)}", file=sys.stderr)
    for w in report.warnings:
        print(f"lp: warning: {one_line(w.message)}", file=sys.stderr)
    if not res.solution.converged:
        print(f"lp: warning: the adjustment did not converge: {res.solution.message}", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    return EXIT_NOT_TRUSTWORTHY if (report.warnings or res.warnings() or start_warnings) else EXIT_OK
