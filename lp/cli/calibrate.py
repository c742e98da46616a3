"""``lp calibrate``: the command-line front end of the calibration package :mod:`lp.calibration`.

    lp calibrate METHOD [INPUT] [--points F] [--lines F] [--lines3d F] [--images GLOB --pattern P]
                 [--size WxH] [--model TERMS] [--json PATH] [--yaml PATH] ...
    lp calibrate compare INPUT [--json PATH] [--html PATH] [--model TERMS]

``METHOD`` is ``lines``, ``dlt``, ``tsai``, ``zhang`` or ``yakimovsky``; ``compare`` runs them all.
``INPUT`` is an optional TOML file naming the data (keys ``points``, ``lines``, ``lines3d``, ``truth``
(an OpenCV camera YAML with rvec/tvec: the true camera of the first view), ``images``, ``pattern``,
``size = [W, H]``, ``pixel_size_mm``, ``sigma_px``, ``model``, ``line_terms``; file names relative to
the TOML file); options given on the command line override it.

Module contract (every ``lp.cli`` command module): :data:`HELP`, :data:`DESCRIPTION`, :data:`EPILOG`,
:func:`add_arguments` and :func:`run`.
"""
from __future__ import annotations

import json
import sys
import tomllib
from pathlib import Path

from lp.errors import EXIT_NOT_CONVERGED, EXIT_OK, InputError

METHOD_CHOICES = ("lines", "dlt", "tsai", "zhang", "yakimovsky", "compare")

HELP = "calibrate a camera: lines (seed 002), dlt, tsai, zhang, yakimovsky, compare"

DESCRIPTION = """\
Calibrate a camera from control points (--points CSV view,X,Y,Z,u,v), image line segments (--lines CSV
view,direction,u1,v1,u2,v2[,line], direction X, Y, Z or empty) or images of a planar pattern (--images
GLOB --pattern chessboard:COLSxROWS:SIZE | circles:... | acircles:...), with one of the methods

  lines       seed 002's linear method: vanishing points of three orthogonal line families give R and
              (u0, v0, f); plumb-line K1, P1, P2; translation from one control point and one known
              length (--points), else reported as not determined
  dlt         11-parameter DLT (Hartley-normalised), decomposed into K, R, t
  tsai        Tsai's two-stage RAC method (coplanar or not) with its nonlinear refinement (f, kappa1, Cx, Cy, sx)
  zhang       Zhang's planar method: homographies, closed form, refinement with k1, k2 (or --model terms)
  yakimovsky  Yakimovsky-Cunningham linear CAHV calibration
  compare     all of them on INPUT, tabulated like seed 002's Tables 1-3 (true values and errors when the
              input names the true camera)

--model TERMS (e.g. k1,k2 or k1,k2,p1,p2) refines the result by the core's bundle adjustment with those
distortion terms free (fx, fy, cx, cy and every pose always free) and prints σ's, σ0, per-view RMS, the
strong correlations (known ones flagged) and the largest residuals. Docs: docs/calibration.md.

Every file written is named on stderr ('wrote PATH (what)'; not with --quiet). --json - (or
--yaml -, --html -) writes that document to stdout instead of a file; the summary then goes to
stderr (--quiet drops it), so stdout holds the document alone.
"""

EPILOG = """\
examples:
  lp calibrate lines --lines fixtures/calibration/cube_lines.csv --points fixtures/calibration/cube_points.csv --size 200x200
  lp calibrate zhang --images 'shots/*.png' --pattern chessboard:9x6:25 --model k1,k2,p1,p2 --yaml cam.yaml
  lp calibrate compare fixtures/calibration/table1.toml --json out/table1.json --html out/table1.html

errors are printed as one line 'lp: error: FILE: line N, column C: PROBLEM' and exit with code 2.
"""


def add_arguments(p) -> None:
    """Add the options of ``lp calibrate`` to the argparse parser ``p``."""
    p.add_argument("method", metavar="METHOD", choices=METHOD_CHOICES,
                   help="lines, dlt, tsai, zhang, yakimovsky or compare")
    p.add_argument("input", metavar="INPUT", nargs="?", help="TOML file naming the data (required for compare "
                   "unless --points/--lines/--images are given)")
    p.add_argument("--points", metavar="FILE", help="control points CSV: view,X,Y,Z,u,v")
    p.add_argument("--lines", metavar="FILE", help="line segments CSV: view,direction,u1,v1,u2,v2[,line]")
    p.add_argument("--lines3d", metavar="FILE", help="known 3D lines CSV: line,X1,Y1,Z1,X2,Y2,Z2 (refinement)")
    p.add_argument("--images", metavar="GLOB", help="images of a planar pattern (quote the glob)")
    p.add_argument("--image", metavar="PHOTO", action="append", help="lines: detect the segments in this photograph "
                   "(OpenCV's LSD) and cluster them into three orthogonal directions; repeat for several photographs "
                   "of one camera (each a view named after its file)")
    p.add_argument("--min-length", metavar="PX", type=float, help="--image: drop segments shorter than this "
                   "(default 3 %% of the image diagonal)")
    p.add_argument("--overlay", metavar="PATH", help="--image: write the segments over the photograph as PNG, "
                   "coloured by direction (X red, Y green, Z blue), rejected ones grey; several photographs: a "
                   "directory of VIEW.png")
    p.add_argument("--pattern", metavar="SPEC", help="chessboard:COLSxROWS:SIZE, circles:COLSxROWS:SIZE or acircles:...")
    p.add_argument("--size", metavar="WxH", help="image size in pixels, e.g. 640x480")
    p.add_argument("--pixel-size", metavar="MM", type=float, help="sensor pixel pitch in mm (Tsai's units)")
    p.add_argument("--sigma-px", metavar="S", type=float, help="a priori σ of the image coordinates (px), default 1")
    p.add_argument("--model", metavar="TERMS", help="refine with these terms free: k1,k2,k3,p1,p2,skew ('none': none)")
    p.add_argument("--line-terms", metavar="TERMS", help="plumb-line terms of the line method (default k1,p1,p2)")
    p.add_argument("--square-pixels", action="store_true", help="refine with fx = fy")
    p.add_argument("--linear", action="store_true", help="lines: the seed's linear method only (no maximum-"
                   "likelihood refinement of f, u0, v0, distortion and R on the segment endpoints)")
    p.add_argument("--fix-principal-point", action="store_true", help="lines: hold the principal point at the "
                   "image centre in the refinement (common for one image)")
    p.add_argument("--truth", metavar="YAML", help="true camera (OpenCV YAML with rvec/tvec) of the first view")
    p.add_argument("--json", metavar="PATH", help="write the result (or the comparison) as JSON "
                                                  "('-': stdout, the summary then goes to stderr)")
    p.add_argument("--yaml", metavar="PATH", help="write the camera and the view's pose (rvec, tvec) as OpenCV "
                   "FileStorage YAML for lp measure --cameras ('-': stdout); several views: a directory of VIEW.yaml")
    p.add_argument("--html", metavar="PATH", help="compare: write the table as HTML ('-': stdout)")
    p.add_argument("--report", action="store_true", help="print the full adjustment report of the refinement")
    p.add_argument("--quiet", "-q", action="store_true", help="print nothing but errors and warnings")


# ----------------------------------------------------------------------------------------------
# input
# ----------------------------------------------------------------------------------------------


def _toml(path: Path) -> dict:
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError(path, None, "file not found") from None
    except OSError as exc:
        raise InputError(path, None, f"cannot read the file ({exc.strerror or exc})") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(path, None, f"not valid TOML ({exc})") from None
    allowed = {"points", "lines", "lines3d", "truth", "images", "pattern", "size", "pixel_size_mm", "sigma_px",
               "model", "line_terms"}
    for k in doc:
        if k not in allowed:
            raise InputError(path, k, f"unknown key; expected one of {', '.join(sorted(allowed))}")
    for k in ("points", "lines", "lines3d", "truth", "images", "pattern", "model", "line_terms"):
        if k in doc and not isinstance(doc[k], str):
            raise InputError(path, k, "must be a string")
    if "size" in doc:
        s = doc["size"]
        if not (isinstance(s, list) and len(s) == 2 and all(isinstance(x, int) and x > 0 for x in s)):
            raise InputError(path, "size", "must be [width, height] in pixels (two positive integers)")
    for k in ("pixel_size_mm", "sigma_px"):
        if k in doc and not (isinstance(doc[k], (int, float)) and doc[k] > 0):
            raise InputError(path, k, "must be a positive number")
    base = path.parent
    for k in ("points", "lines", "lines3d", "truth", "images"):
        if k in doc:
            doc[k] = str(base / doc[k])
    return doc


def load_data(args) -> tuple[CalibrationData, dict]:
    """CalibrationData and the effective options (model, line_terms) from the arguments and INPUT."""
    from lp.calibration.data import CalibrationData, parse_pattern, parse_size, points_from_images, \
        read_lines3d_csv, read_lines_csv, read_points_csv
    from lp.camera import Camera
    from lp.scene.opencv import read_camera_yaml

    doc = _toml(Path(args.input)) if args.input else {}
    opt = {k: getattr(args, k, None) for k in ("points", "lines", "lines3d", "truth", "images", "pattern")}
    for k in opt:
        if opt[k] is None:
            opt[k] = doc.get(k)
    size = parse_size(args.size) if args.size else (tuple(doc["size"]) if "size" in doc else None)
    data = CalibrationData(size=size)
    if opt["images"]:
        if not opt["pattern"]:
            raise InputError(None, "--pattern", "--images needs --pattern chessboard:COLSxROWS:SIZE (or circles:/acircles:)")
        pts, isize, missed = points_from_images(opt["images"], parse_pattern(opt["pattern"]))
        data.points.update(pts)
        if size is None:
            data.size = isize
        if missed:
            print(f"lp: warning: pattern not found in {len(missed)} image(s): {', '.join(missed)}", file=sys.stderr)
    if opt["points"]:
        for k, v in read_points_csv(opt["points"]).items():
            if k in data.points:
                raise InputError(opt["points"], None, f"view '{k}' also comes from the images")
            data.points[k] = v
    if opt["lines"]:
        data.segments = read_lines_csv(opt["lines"])
    photos = {}
    for f in getattr(args, "image", None) or []:
        from lp.calibration.lines import detect_segments
        from lp.cli.inputs import read_image

        path = Path(f)
        img = read_image(path)
        name = path.stem
        if name in photos:
            raise InputError(path, None, f"two photographs named '{name}' (views are named after the file stem)")
        if args.min_length is not None and not args.min_length > 0:
            raise InputError(None, "--min-length", "must be positive")
        segs = detect_segments(img, args.min_length, view=name, source=path.name)
        if not segs:
            raise InputError(path, None, "no line segments detected")
        isize = (img.shape[1], img.shape[0])
        if data.size is None:
            data.size = isize
        elif tuple(data.size) != isize:
            raise InputError(path, None, f"image size {isize[0]}x{isize[1]} differs from {data.size[0]}x{data.size[1]}")
        data.segments = list(data.segments) + segs
        photos[name] = img
    if opt["lines3d"]:
        data.known_lines = read_lines3d_csv(opt["lines3d"])
    if not (data.points or data.segments):
        raise InputError(args.input, None, "no data: give --points, --lines, --image or --images (or an INPUT naming "
                                           "them)")
    ps = args.pixel_size if args.pixel_size is not None else doc.get("pixel_size_mm")
    if ps is not None and not ps > 0:
        raise InputError(None, "--pixel-size", "must be positive")
    data.pixel_size = ps
    sp = args.sigma_px if args.sigma_px is not None else doc.get("sigma_px", 1.0)
    if not sp > 0:
        raise InputError(None, "--sigma-px", "must be positive")
    data.sigma_px = float(sp)
    if opt["truth"]:
        cam = read_camera_yaml(opt["truth"])
        if not isinstance(cam, Camera):
            raise InputError(opt["truth"], "rvec", "the true camera needs rvec and tvec (a posed camera)")
        data.truth = {data.views()[0]: cam}
    model = args.model if args.model is not None else doc.get("model")
    line_terms = args.line_terms if args.line_terms is not None else doc.get("line_terms")
    return data, {"model": model, "line_terms": line_terms, "photos": photos}


# ----------------------------------------------------------------------------------------------
# output
# ----------------------------------------------------------------------------------------------


def _jsonable(x):
    import numpy as np

    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def result_text(res) -> str:
    """The summary printed by ``lp calibrate METHOD``."""
    import numpy as np

    i = res.intrinsics
    s = res.sigma or {}
    out = [f"[[Calibration: {res.method}]]"]
    out.append("    " + "  ".join(f"{k:>10s}" for k in ("fx", "fy", "cx", "cy", "skew")))
    out.append("    " + "  ".join(f"{getattr(i, k):10.4f}" for k in ("fx", "fy", "cx", "cy", "skew")))
    if s:
        out.append("  σ " + "  ".join(f"{s[k]:10.4f}" if s.get(k) is not None else f"{'fixed':>10s}"
                                        for k in ("fx", "fy", "cx", "cy", "skew")))
    out.append("    " + "  ".join(f"{k:>10s}" for k in ("k1", "k2", "k3", "p1", "p2")))
    out.append("    " + "  ".join(f"{getattr(i, k):+10.6f}" for k in ("k1", "k2", "k3", "p1", "p2")))
    if s:
        out.append("  σ " + "  ".join(f"{s[k]:10.6f}" if s.get(k) is not None else f"{'fixed':>10s}"
                                        for k in ("k1", "k2", "k3", "p1", "p2")))
    if i.width:
        out.append(f"    image {i.width} x {i.height} px")
    if res.rms_px is None:
        out.append("    reprojection RMS = n/a")
    elif res.rms_of == "points":
        out.append(f"    reprojection RMS = {res.rms_px:.4f} px (OpenCV's: sqrt(mean |e|²) over points; "
                   f"per coordinate {res.rms_px / np.sqrt(2.0):.4f} px)")
    else:
        out.append(f"    line RMS = {res.rms_px:.4f} px (distance of the segment endpoints to their image lines)")
    out.append("[[Views]]")
    for k, cam in enumerate(res.cameras()):
        phi, om, ka = np.degrees(cam.pose.phi_omega_kappa())
        C = cam.pose.C_world
        where = (f"C = ({C[0]:.3f}, {C[1]:.3f}, {C[2]:.3f})" if res.tvec_known(k)
                 else "C, tvec = not determined (needs a known point and a known length)")
        out.append(f"    {cam.name}: {where}  φ ω κ = ({phi:.4f}°, {om:.4f}°, {ka:.4f}°)"
                   f"  rvec = [{', '.join(f'{x:.6f}' for x in cam.pose.rvec)}]")
    rr = res.refinement
    if rr is not None:
        out.append("[[Refinement by the core's adjustment]]")
        out.append(f"    model = {','.join(rr.model) or 'none'}   σ0 = {rr.sigma0:.4f}   dof = {rr.solution.dof}"
                   f"   converged = {rr.converged}")
        for n, r in rr.view_rms.items():
            out.append(f"    view {n}: RMS {r:.4f} px")
        out.append("  strong correlations (|r| > 0.9):" if rr.correlations else "  no strong correlations of the intrinsics")
        for c in rr.correlations:
            out.append(f"    C({c['a']}, {c['b']}) = {c['r']:+.4f}" + (f"   known: {c['known']}" if c["known"] else ""))
        out.append("  largest standardized residuals:")
        for item in rr.largest[:5]:
            out.append(f"    {item['label']} ({item['image']}): du, dv = {item['residual_px'][0]:+.3f}, "
                       f"{item['residual_px'][1]:+.3f} px  w = {item['w_max']:.2f}")
    mld = res.details.get("ml")
    if mld is not None:
        sf = mld["sigma_f_percent"]
        out.append("[[Maximum-likelihood line refinement (every segment endpoint on its vanishing point's line)]]")
        out.append(f"    σ0 = {mld['sigma0']:.4f}   dof = {mld['dof']}   σ(f) = "
                   + (f"{sf:.3f} % of f" if sf is not None else "n/a")
                   + ("   principal point held at the image centre" if mld["principal_point_fixed"] else ""))
        ang = "; ".join(f"{v}: " + ", ".join(f"{a} {x:.1f}°" for a, x in d.items())
                        for v, d in mld["direction_angle_to_image_plane_deg"].items())
        out.append(f"    directions' angles to the image plane: {ang}")
        ws = {k: v for k, v in mld["segment_w"].items() if v is not None}
        if ws:
            worst = sorted(ws, key=lambda k: -ws[k])[:3]
            where = mld.get("segment_where", {})

            def name(k):
                return where.get(k) or f"segment {k}"
            out.append("    largest Baarda w per segment: " + ", ".join(f"{name(k)} {ws[k]:.2f}" for k in worst)
                       + f"   (critical {mld['w_critical']:.2f}; flagged: "
                       + (", ".join(name(k) for k in mld["flagged_segments"]) or "none") + ")")
    if res.method == "lines":
        for v, d in res.details.get("views", {}).items():
            used = ", ".join(f"{a}: {len(ix)}" for a, ix in d["segments_used"].items())
            out.append(f"[[Lines {v}]] segments used {used}; unused {len(d['segments_unused'])}; "
                       f"axis signs from {d['axis_signs_from']}; {d['iterations']} pass(es)")
    if res.notes:
        out.append("notes:")
        out += [f"  - {n}" for n in res.notes]
    return "\n".join(out) + "\n"


def write_yaml(res, path: str, quiet: bool = False) -> list:
    """Write the calibrated camera(s) of ``res`` as OpenCV camera YAML, readable by ``lp measure --cameras``;
    returns the paths written.

    One view: the file ``path`` (``-``: stdout) with camera_matrix, distortion_coefficients and the view's
    pose ``rvec``/``tvec`` (OpenCV's ``solvePnP`` convention, ``p_cam = R(rvec) p_world + tvec``). Several
    views: ``path`` is a directory (created) with one such file ``VIEW.yaml`` per view, the directory form
    of ``lp measure --cameras DIR`` (one file per image stem). A view whose translation is not determined
    (lines alone) gets its rotation as ``rvec_rotation_only`` and no ``tvec`` (it reads back as intrinsics).
    """
    from lp.outputs import STDOUT, write_output
    from lp.scene.opencv import write_camera_yaml

    cams = res.cameras()
    if len(cams) == 1:
        return [write_output(path, lambda p: write_camera_yaml(p, cams[0], res.tvec_known(0)), "camera YAML", quiet,
                             suffix=".yaml")]
    if path == STDOUT:
        raise InputError(None, "--yaml", f"{len(cams)} views: --yaml needs a directory (one VIEW.yaml per view), "
                                         "not standard output")
    d = Path(path)
    if d.exists() and not d.is_dir():
        raise InputError(d, None, f"{len(cams)} views: --yaml needs a directory (one VIEW.yaml per view), and this "
                                  "is a file")
    out = []
    for k, cam in enumerate(cams):
        out.append(write_output(d / f"{cam.name}.yaml", lambda p, c=cam, k=k: write_camera_yaml(p, c, res.tvec_known(k)),
                                f"camera YAML of view {cam.name}", quiet))
    return out


def write_overlays(res, data, photos: dict, path: str, quiet: bool = False) -> list:
    """Write the segments of each photograph over it as PNG (:func:`lp.calibration.lines.overlay_segments`:
    coloured by the direction they were assigned to, rejected ones grey): the file ``path`` for one
    photograph, else a directory with ``VIEW.png`` each. Returns the paths written."""
    import cv2

    from lp.calibration.lines import overlay_segments
    from lp.outputs import write_output

    if not photos:
        raise InputError(None, "--overlay", "needs --image PHOTO (the segments are drawn over the photograph)")
    views = res.details.get("views", {})
    out = []
    for name, img in photos.items():
        idx = [i for i, s in enumerate(data.segments) if s.view == name]
        local = {i: k for k, i in enumerate(idx)}
        used = {a: [local[i] for i in ix if i in local] for a, ix in views.get(name, {}).get("segments_used", {}).items()}
        pic = overlay_segments(img, [data.segments[i] for i in idx], used)

        png = cv2.imencode(".png", pic)[1].tobytes()  # PNG whatever the path's suffix (cv2.imwrite picks by it)

        def writer(p, png=png):
            p.write_bytes(png)
        target = Path(path) if len(photos) == 1 else Path(path) / f"{name}.png"
        out.append(write_output(str(target), writer, f"overlay of {name}", quiet, suffix=".png"))
    return out


def run(args) -> int:
    """Run ``lp calibrate`` for the parsed ``args``; returns :data:`lp.errors.EXIT_OK`, or
    :data:`lp.errors.EXIT_NOT_CONVERGED` (with a warning on stderr) when a refinement did not
    converge. Bad options and data raise :class:`lp.errors.InputError`."""
    from lp.environment import environment
    from lp.outputs import claim_stdout, write_output

    from lp.calibration.compare import METHODS, compare, run_method

    to_stdout = claim_stdout(**{"--json": args.json, "--yaml": args.yaml, "--html": args.html})
    text_out = sys.stderr if to_stdout else sys.stdout

    if getattr(args, "overlay", None) and not getattr(args, "image", None):
        raise InputError(None, "--overlay", "needs --image PHOTO (the segments are drawn over the photograph)")
    if getattr(args, "min_length", None) is not None and not args.min_length > 0:
        raise InputError(None, "--min-length", "must be positive")
    if args.method == "compare" and not (args.input or args.points or args.lines or args.images):
        raise InputError(None, "compare", "needs INPUT (a TOML file naming the data) or --points/--lines/--images")
    if args.method == "compare" and (args.linear or args.fix_principal_point):
        raise InputError(None, "--linear" if args.linear else "--fix-principal-point",
                         "compare runs the seed's linear line method; give it to 'lp calibrate lines'")
    if args.method == "compare" and args.yaml:
        raise InputError(None, "--yaml", "compare writes no camera file; run one method with --yaml")
    if args.method != "compare" and args.html:
        raise InputError(None, "--html", "only compare writes HTML")
    data, opt = load_data(args)
    if args.method == "compare":
        table = compare(data, METHODS, opt["model"], opt["line_terms"], args.square_pixels)
        if not args.quiet:
            text_out.write(table.to_text())
        if args.json:
            doc = dict(table.to_dict(), environment=environment())
            write_output(args.json, lambda p: p.write_text(json.dumps(doc, indent=2) + "\n"), "JSON comparison",
                         args.quiet)
        if args.html:
            write_output(args.html, lambda p: table.to_html(p), "HTML comparison", args.quiet)
        return EXIT_OK
    if args.method != "lines" and (args.linear or args.fix_principal_point or args.image):
        if args.image:
            raise InputError(None, "--image", "only for the lines method (the segments of a photograph)")
        raise InputError(None, "--linear" if args.linear else "--fix-principal-point", "only for the lines method")
    if args.linear and args.fix_principal_point:
        raise InputError(None, "--fix-principal-point", "the linear method has no refinement to hold it in "
                                                        "(drop --linear)")
    ml = args.method == "lines" and not args.linear
    res = run_method(args.method, data, opt["model"], args.square_pixels, opt["line_terms"], ml=ml,
                     fix_principal_point=args.fix_principal_point)
    for w in res.details.get("ml", {}).get("warnings", []):
        print(f"lp: warning: {w}", file=sys.stderr)
    if not args.quiet:
        text_out.write(result_text(res))
        if args.report and res.refinement is not None:
            text_out.write(res.refinement.to_text())
    if args.json:
        doc = res.to_dict()
        doc["details"] = _jsonable(res.details)
        doc["environment"] = environment()
        write_output(args.json, lambda p: p.write_text(json.dumps(_jsonable(doc), indent=2) + "\n"), "JSON result",
                     args.quiet)
    if args.yaml:
        write_yaml(res, args.yaml, args.quiet)
    if args.overlay:
        write_overlays(res, data, opt["photos"], args.overlay, args.quiet)
    if res.refinement is not None and not res.refinement.converged:
        print(f"lp: warning: the refinement did not converge: {res.refinement.solution.message}", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    return EXIT_OK
