"""``lp recognize --model PART --cameras CAMS LEFT RIGHT``: the command line of
:mod:`lp.recognition` (seed 001): find known parts and their poses in a calibrated stereo pair.

Module contract (every ``lp.cli`` command module): :data:`HELP`, :data:`DESCRIPTION`, :data:`EPILOG`,
:func:`add_arguments` and :func:`run`; the recognition modules are imported inside :func:`run`.
"""
from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

from lp.cli.inputs import cameras_and_images
from lp.errors import EXIT_NOT_TRUSTWORTHY, EXIT_OK, InputError
from lp.outputs import claim_stdout, safe_stem, write_output

HELP = "recognise CAD parts and their poses in a calibrated stereo pair (seed 001)"

DESCRIPTION = """\
Find the parts of each --model in the stereo pair LEFT RIGHT taken by the calibrated, oriented
cameras of CAMS: edges of both images are linked into boundaries, cut into straight, convex and
concave segments and matched along epipolar lines into 3D boundary points; lines and circles fitted
to them give data vertices and arcs; every model vertex (arc) that agrees with a data vertex (arc)
gives a candidate pose, which is verified and refined against all the model's points visible from
the cameras; candidates are ranked by support (matched / visible model points). Several instances
of one model and several models per scene are found (docs/recognition.md).

--model: an lp part file (.toml, .yaml: each [parts.NAME], or the one named by --name), a STEP file
(.step, .stp) or a model saved by --learn (.json); repeatable. --points3d CSV gives the 3D edge
points directly (x,y,z[,segment]); the images are then only drawn on.

Printed: the scene (segments, data points, features), each instance (model, support, pose as a
rotation vector in degrees and a translation in mm) and the time of each stage. Written to --out
DIR (default ./recognize): overlay_CAMERA.png per image with the recognised models' visible edges.
--learn PATH writes the whole observation as a model (the seed's sensor-based modeller) instead.
"""

EPILOG = """\
examples:
  lp recognize --model fixtures/recognition/block.toml --cameras rig.toml left.png right.png
  lp recognize --model part.step --cameras cams/ left.png right.png --json out.json --out out
  lp recognize --cameras rig.toml left.png right.png --learn cardboard.json

exit codes: 0 instances found; 3 none found, or an instance is ambiguous (another pose of the same
model explains the same data about as well): the warnings come first, in the text and on stderr;
2 bad input ('lp: error: FILE: KEY: PROBLEM').
"""


def add_arguments(p) -> None:
    """Add the options of ``lp recognize`` to the argparse parser ``p``."""
    p.add_argument("images", nargs=2, metavar="IMAGE", help="the left and right image")
    p.add_argument("--model", action="append", default=[], metavar="MODEL",
                   help="part file (.toml/.yaml), STEP (.step/.stp) or saved model (.json); repeatable")
    p.add_argument("--name", metavar="NAME", help="which [parts.NAME] of a part file (default: all its parts)")
    p.add_argument("--cameras", required=True, metavar="CAMS",
                   help="scene file with [cameras.NAME], a directory of OpenCV YAMLs, or a comma-separated list")
    p.add_argument("--points3d", metavar="CSV", help="3D edge points x,y,z[,segment] instead of stereo")
    p.add_argument("--spacing", type=float, default=2.0, metavar="MM", help="model point spacing (default 2 mm)")
    p.add_argument("--max-instances", type=int, metavar="N", help="most instances reported (default: the matcher's)")
    p.add_argument("--min-support", type=float, metavar="F", help="least support to accept an instance (0-1)")
    p.add_argument("--out", metavar="DIR", default="recognize", help="output directory (default ./recognize)")
    p.add_argument("--json", metavar="PATH", help="write the result as JSON to PATH ('-': stdout)")
    p.add_argument("--html", metavar="PATH", help="write the result as HTML to PATH ('-': stdout)")
    p.add_argument("--learn", metavar="PATH", help="write the observation as a model (.json) and stop")
    p.add_argument("--learn-name", metavar="NAME", default="learnt", help="the learnt model's name")
    p.add_argument("--quiet", "-q", action="store_true", help="no summary text, no names of the files written")


def _models(paths, name, spacing):
    from lp.recognition.models import load_any

    if not paths:
        raise InputError(None, "--model", "give at least one --model (or --learn PATH)")
    out = []
    for p in paths:
        p = Path(p)
        if name is None and p.suffix.lower() in (".toml", ".yaml", ".yml"):
            from lp.scene.parts import load_parts

            out += [load_any(p, part, spacing) for part in load_parts(p).entries]
        else:
            out.append(load_any(p, name, spacing))
    for m in out:
        if len(m.points) == 0 or not (m.features.vertices or m.features.arcs):
            raise InputError(None, "--model", f"model {m.name!r} ({m.source}) has no edges with vertices or circular "
                                              "arcs (a sphere, a smooth solid): nothing gives a candidate pose")
    names = [m.name for m in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(None, "--model", f"two models are called {dup[0]!r}: give each model once")
    return out


def _html(rec, overlays: dict) -> str:
    import base64
    import html

    e = html.escape
    imgs = ""
    for cam, png in overlays.items():
        b64 = base64.b64encode(png).decode("ascii")
        imgs += f"<h2>{e(cam)}</h2>\n<img alt=\"overlay {e(cam)}\" src=\"data:image/png;base64,{b64}\">\n"
    return ("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>lp recognize</title></head><body>\n"
            f"<h1>Recognition</h1>\n<pre>{e(rec.summary_text())}</pre>\n{imgs}</body></html>\n")


def run(args) -> int:
    """``lp recognize``: read models, cameras and images, recognise, print and write the results;
    the exit code (0 found, 3 none found or ambiguous)."""
    import numpy as np

    import cv2

    from lp.recognition.matching import MatchOptions
    from lp.recognition.pipeline import RecognitionOptions, draw_recognition, recognize_stereo

    images = [Path(p) for p in args.images]
    to_stdout = claim_stdout(**{"--json": args.json, "--html": args.html})
    text_out = sys.stderr if to_stdout else sys.stdout
    if not (args.spacing > 0 and args.spacing < float("inf")):
        raise InputError(None, "--spacing", f"{args.spacing!r} is not a positive length (mm)")
    if args.min_support is not None and not (0.0 <= args.min_support <= 1.0):
        raise InputError(None, "--min-support", f"{args.min_support!r} is not in [0, 1]")
    if args.max_instances is not None and args.max_instances < 1:
        raise InputError(None, "--max-instances", f"{args.max_instances!r} is not a positive count")
    cams, imgs = cameras_and_images(args.cameras, images)
    boundaries = None
    if args.points3d:
        from lp.recognition.stereo import read_points_csv

        boundaries = replace(read_points_csv(Path(args.points3d)),
                             viewpoints=np.array([c.pose.C_world for c in cams[:2]]))
    if args.learn:
        from lp.recognition.models import model_from_stereo, save_model
        from lp.recognition.stereo import stereo_boundaries

        if boundaries is None:
            boundaries = stereo_boundaries(imgs[0], imgs[1], cams[0], cams[1])
        model = model_from_stereo(boundaries, args.learn_name, spacing=args.spacing)
        write_output(args.learn, lambda path: save_model(model, path), "learnt model", args.quiet)
        return EXIT_OK
    models = _models(args.model, args.name, args.spacing)
    mopt = MatchOptions()
    if args.min_support is not None:
        mopt.min_support = float(args.min_support)
    if args.max_instances is not None:
        mopt.max_instances = int(args.max_instances)
    rec = recognize_stereo(models, imgs[0], imgs[1], cams[0], cams[1], RecognitionOptions(matching=mopt),
                           boundaries=boundaries)
    warnings = rec.warnings()
    for w in warnings:
        print(f"lp: warning: {w}", file=sys.stderr)
    if not args.quiet:
        text_out.write(rec.summary_text())
        text_out.flush()
    out = Path(args.out)
    overlays = {}
    for cam, im, path in zip(cams, imgs, images):
        png = cv2.imencode(".png", draw_recognition(im, rec, cam))[1].tobytes()
        overlays[cam.name or path.stem] = png
        write_output(out / f"overlay_{safe_stem(cam.name or path.stem)}.png", lambda target: target.write_bytes(png),
                     "overlay of the recognised models", args.quiet)
    if args.json:
        write_output(args.json, lambda path: path.write_text(json.dumps(rec.to_dict(), indent=1) + "\n"),
                     "JSON result", args.quiet, ".json")
    if args.html:
        write_output(args.html, lambda path: path.write_text(_html(rec, overlays)), "HTML page", args.quiet, ".html")
    return EXIT_NOT_TRUSTWORTHY if warnings else EXIT_OK
