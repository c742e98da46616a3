"""``lp vss cluster PARTS.json --model MODEL``: cluster object parts into objects (seed 000 §5).

Module contract (every ``lp.cli`` command module): :data:`HELP`, :data:`DESCRIPTION`, :data:`EPILOG`,
:func:`add_arguments` and :func:`run`; the work is :func:`lp.vss.scenery.cluster_parts`. The text,
JSON and HTML renderings of its result are here (:func:`render_text`, :func:`render_json`,
:func:`render_html`).
"""
from __future__ import annotations

import base64
import html
import io
import json
import math
import sys
from pathlib import Path

from lp.errors import EXIT_OK, InputError
from lp.outputs import claim_stdout, write_output

__all__ = ["HELP", "DESCRIPTION", "EPILOG", "add_arguments", "run", "render_text", "render_json", "render_html", "scene_parts"]

HELP = "cluster object parts into objects (OPC decisions, seed 000 §5)"

DESCRIPTION = """\
Decide the compatibility of the object parts of PARTS.json (seed 000 §4: each pair in both orders,
parts of different types never compatible) and cluster them into objects by the chosen method:
greedy (Algorithm 2, nearest compatible part first), comprehensive (Algorithm 3), exact (the
optimum of §5.2's objective, integer program) or exhaustive (every partition, at most 10 parts).
Prints the compatibility table (Table 13: x = compatible), the clusters with their parts, the
association each part joined under, each cluster's incompleteness (incomplete EOPs / all EOPs of
the object it makes) and the objective J = Σ w·incompleteness + (1 − w)·Σ pair distances / L.
"""

EPILOG = """\
example:
  lp vss cluster fixtures/vss/fig35_parts.json --model fixtures/vss/rectangle.toml --method exact --w 1

The parts file: {"parts": [{"name", "model", "edges": [{"edge", "p1", "p2"}], "vertices": [{"vertex", "p"}]}]}
(world mm; docs/vss.md). Exit 2 on bad input (file, key and problem named).
"""


def add_arguments(p) -> None:
    """Add the options of ``lp vss cluster`` to the argparse parser ``p``."""
    p.add_argument("parts", metavar="PARTS.json|SCENE.toml",
                   help="the object parts (lp.vss.parts JSON), or a survey scene (lp.vss.survey TOML) whose "
                        "images GR turns into parts first")
    p.add_argument("--model", required=True, metavar="MODEL.opc|.toml", help="the knowledge base")
    p.add_argument("--w", type=float, default=0.5, help="weight of incompleteness against distance, 0..1 (default 0.5)")
    p.add_argument("--method", default="greedy", help="greedy (default), comprehensive, exact or exhaustive")
    p.add_argument("--distance-scale", default="max", metavar="L",
                   help="L of the objective: 'max' (default: the largest distance of two compatible parts), "
                        "'none' (raw mm) or a length in mm (then greedy decides only the pairs it needs)")
    p.add_argument("--seed", type=int, default=0,
                   help="SCENE.toml only: the seed of the segment-noise draw (default 0)")
    p.add_argument("--noise-free", action="store_true", help="SCENE.toml only: segments without noise")
    p.add_argument("--json", metavar="PATH", help="write the result as JSON to PATH ('-': stdout)")
    p.add_argument("--html", metavar="PATH", help="write an HTML page with a plot to PATH ('-': stdout)")
    p.add_argument("--quiet", "-q", action="store_true", help="no table, no names of the files written")


def _scale(text):
    if text in ("max", "none"):
        return text
    try:
        v = float(text)
    except ValueError:
        raise InputError(None, "--distance-scale", f"must be 'max', 'none' or a length in mm, not {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise InputError(None, "--distance-scale", f"must be a length > 0 mm, not {text!r}")
    return v


def render_text(res) -> str:
    """The text report: Table 13 style compatibility crosses, then one line per cluster."""
    n = len(res.labels)
    wd = max(2, max(len(x) for x in res.labels))
    lines = [f"# {n} object parts, method {res.method}, w = {res.w:g}, L = {res.scale:.6g} mm; "
             f"{res.n_decisions} decisions, {res.n_inserts} insertions",
             "compatibility (x compatible, . not, ? not decided):",
             " " * wd + " " + " ".join(f"{x:>{wd}}" for x in res.labels)]
    for i in range(n):
        cells = []
        for j in range(n):
            v = res.table[i, j]
            cells.append(" " if i == j else "?" if v is None else "x" if v else ".")
        lines.append(f"{res.labels[i]:>{wd}} " + " ".join(f"{c:>{wd}}" for c in cells))
    lines.append("clusters:")
    for k, c in enumerate(res.clusters):
        parts = ",".join(res.labels[i] for i in c)
        assoc = " ".join(f"{res.labels[i]}:{'-' if res.associations.get(i) is None else res.associations[i]}"
                         for i in c)
        lines.append(f"  {k + 1}: {{{parts}}}  model {res.models[c[0]]}  associations {assoc}  "
                     f"incompleteness {res.incompleteness[k]:.4f}")
    lines.append(f"objective J = {res.objective:.6g}")
    if res.asymmetric:
        lines.append("pairs whose two orders disagreed (taken as not compatible): "
                     + ", ".join(f"{res.labels[i - 1]}-{res.labels[j - 1]}" for i, j in res.asymmetric))
    return "\n".join(lines) + "\n"


def render_json(res, path) -> None:
    """Write the result's :meth:`lp.vss.scenery.ClusterResult.to_dict` as JSON to ``path``."""
    Path(path).write_text(json.dumps(res.to_dict(), indent=1) + "\n", encoding="utf-8")


def render_html(res, path, title="", parts=None) -> None:
    """Write an HTML page: the text report and a plot (embedded PNG) of the parts' centres coloured
    by cluster (with ``parts``, the :class:`lp.vss.parts.ObjectPart` list, also their edges'
    extents), on the two world axes along which the centres spread most."""
    import matplotlib

    matplotlib.use("Agg")
    import numpy as np
    from matplotlib.figure import Figure

    X = np.asarray(res.centres, float)
    ax_i = sorted(np.argsort(-(X.max(axis=0) - X.min(axis=0)))[:2]) if len(X) else [0, 1]
    fig = Figure(figsize=(6.5, 5))
    ax = fig.add_subplot(1, 1, 1)
    cmap = matplotlib.colormaps["tab10" if len(res.clusters) <= 10 else "tab20"]
    for k, c in enumerate(res.clusters):
        pts = X[list(c)]
        col = cmap(k % cmap.N)
        ax.scatter(pts[:, ax_i[0]], pts[:, ax_i[1]], color=col, s=40, label=f"{k + 1}", zorder=3)
        if len(c) > 1:
            m = pts.mean(axis=0)
            for p in pts:
                ax.plot([m[ax_i[0]], p[ax_i[0]]], [m[ax_i[1]], p[ax_i[1]]], color=col, lw=0.8, zorder=2)
        for i in c:
            if parts is not None:
                for e in parts[i].edges:
                    ax.plot([e.p1[ax_i[0]], e.p2[ax_i[0]]], [e.p1[ax_i[1]], e.p2[ax_i[1]]], color=col, lw=2.5,
                            alpha=0.6, zorder=1)
            ax.annotate(res.labels[i], (X[i, ax_i[0]], X[i, ax_i[1]]), fontsize=8, xytext=(3, 3),
                        textcoords="offset points")
    names = "xyz"
    ax.set_xlabel(f"{names[ax_i[0]]} (mm)")
    ax.set_ylabel(f"{names[ax_i[1]]} (mm)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"part centres (dots) and edges by cluster ({res.method}, w = {res.w:g})", fontsize=9)
    if len(res.clusters) <= 20:
        ax.legend(title="cluster", fontsize=7, title_fontsize=7, loc="best")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    img = base64.b64encode(buf.getvalue()).decode()
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>lp vss cluster {html.escape(title)}</title>
<style>body{{font-family:sans-serif;margin:2em}}pre{{background:#f6f6f6;padding:1em}}</style></head><body>
<h1>Clustering of object parts</h1><p>{html.escape(title)}</p>
<pre>{html.escape(render_text(res))}</pre>
<img src="data:image/png;base64,{img}" alt="part centres coloured by cluster"></body></html>
"""
    Path(path).write_text(page, encoding="utf-8")


def scene_parts(path, seed: int, noise_free: bool = False) -> list:
    """The object parts of a survey scene (:func:`lp.vss.survey.load_survey`): GR of every labelled
    part in every image (:func:`lp.vss.survey.image_parts`, one noise draw from ``seed`` unless
    ``noise_free``); parts GR could not reconstruct are left out. Raises InputError for a bad scene
    file or seed."""
    import numpy as np

    from lp.vss.survey import image_parts, load_survey

    if not 0 <= seed < 2**63:
        raise InputError(None, "--seed", f"must be an integer in [0, 2**63), not {seed}")
    scene = load_survey(path)
    rng = None if noise_free else np.random.default_rng(seed)
    return [ip.part for ip in image_parts(scene, rng) if ip.part is not None]


def run(args) -> int:
    """Run ``lp vss cluster`` for the parsed ``args``: print the report (stderr when ``--json -``
    or ``--html -`` takes stdout), write the JSON and HTML files. Returns
    :data:`lp.errors.EXIT_OK`; raises :class:`lp.errors.InputError` (exit 2) for a bad parts file,
    knowledge base, part type ("did you mean"), element number, ``--w``, ``--method`` or
    ``--distance-scale``."""
    from lp.vss.models_toml import load_knowledge_base
    from lp.vss.parts import read_parts
    from lp.vss.scenery import METHODS, cluster_parts

    if not (isinstance(args.w, float) and 0.0 <= args.w <= 1.0):
        raise InputError(None, "--w", f"must be a number in [0, 1], not {args.w}")
    if args.method not in METHODS:
        import difflib

        close = difflib.get_close_matches(args.method, METHODS, n=1)
        raise InputError(None, "--method", f"unknown method {args.method!r}"
                         + (f"; did you mean {close[0]!r}?" if close else f" (one of {', '.join(METHODS)})"))
    scale = _scale(args.distance_scale)
    to_stdout = claim_stdout(**{"--json": args.json, "--html": args.html})
    kb = load_knowledge_base(args.model)
    if Path(args.parts).suffix.lower() == ".toml":
        parts = scene_parts(args.parts, args.seed, args.noise_free)
    else:
        parts = read_parts(args.parts)
    res = cluster_parts(parts, kb, args.w, args.method, distance_scale=scale, path=args.parts)
    if not args.quiet:
        (sys.stderr if to_stdout else sys.stdout).write(render_text(res))
    if args.json:
        write_output(args.json, lambda p: render_json(res, p), "clusters JSON", args.quiet, suffix=".json")
    if args.html:
        write_output(args.html, lambda p: render_html(res, p, str(args.parts), parts), "clusters HTML", args.quiet,
                     suffix=".html")
    return EXIT_OK
