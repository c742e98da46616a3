"""The simulated survey (issue 19 item 4, lp.vss.survey) over noise draws: clustering and fusion
against the truth, per clustering method.

    .venv/bin/python benchmarks/vss_survey.py                   # 20 draws, about 30 s
    .venv/bin/python benchmarks/vss_survey.py --draws 50 --figure docs/img/vss_survey.png

The scene is fixtures/vss/survey.toml (a deck plate, three t-stiffeners, two webs; four cameras;
σ 0.5, 0.7, 0.85 and 1 px). Per draw (``numpy.random.default_rng([seed, draw])``) the images and
GR run once; then each method clusters the same object parts and each cluster is fused. Prints,
with BLAS/OpenMP threads pinned to 1 (threadpoolctl), per method: the adjusted Rand index (mean,
min), true objects recovered (exactly one cluster) and completed (recovered, fused, every dimension
determined) out of 6, clusters, and the mean vertex errors (mm) of GR per part and of the fused
objects (all their vertices; and only the vertices GR found, like for like); then the noise-free run
and the time of each stage. ``--figure`` draws the scene (plan view, cameras, the part centres of
draw 0 coloured by the exact method's clusters) and the south-west image.
"""
from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from lp.vss.survey import (METHODS, cluster_and_fuse, image_parts, load_survey, part_polyhedron, run_survey,
                           scene_images, survey_metrics, truth_value)

ROOT = Path(__file__).resolve().parents[1]


def figure(scene, result, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cams, images = scene_images(scene)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 5.2), gridspec_kw={"width_ratios": [1.25, 1]})
    colours = plt.cm.tab10.colors
    for j, p in enumerate(scene.parts):
        poly = part_polyhedron(scene, p)
        V = poly.vertices(truth_value(scene, p))
        for a, b in poly.model.edges:
            ax.plot(V[[a, b], 0], V[[a, b], 1], color="0.55", lw=1.0, zorder=1)
        c = V.mean(axis=0)
        ax.annotate(p.name, c[:2], xytext=(0, -14 if p.type != "plate" else 60), textcoords="offset points",
                    ha="center", fontsize=8, color="0.3")
    for sc in scene.cameras:
        ax.plot(*sc.position[:2], "k^", ms=7)
        ax.annotate(sc.name, sc.position[:2], xytext=(4, 4), textcoords="offset points", fontsize=8)
        ax.plot([sc.position[0], sc.look_at[0]], [sc.position[1], sc.look_at[1]], "k:", lw=0.6)
    markers = "osD^vP*X"
    for ci, c in enumerate(result.clusters):
        for m in c.members:
            ip = result.image_parts[result.parts[m]]
            x = ip.part.centre
            ax.scatter(x[0], x[1], s=46, marker=markers[ip.camera % len(markers)],
                       color=colours[ci % len(colours)], edgecolor="k", linewidth=0.4, zorder=3)
    ax.set_aspect("equal")
    ax.set_xlabel("X (mm)")
    ax.set_ylabel("Y (mm)")
    ax.set_title(f"plan view: part centres of one draw, coloured by {result.method} cluster,\n"
                 "marker = camera (o SW, s SE, D NE, ^ NW)", fontsize=9)
    w, h = scene.cameras[0].size
    for j, segs in images[0].items():
        for k, q0, q1 in segs:
            bx.plot([q0[0], q1[0]], [q0[1], q1[1]], color=colours[j % len(colours)], lw=1.2)
        if segs:
            q = np.mean([s[1] for s in segs], axis=0)
            bx.annotate(scene.parts[j].name, q, fontsize=8, color=colours[j % len(colours)])
    bx.set_xlim(-0.5, w - 0.5)
    bx.set_ylim(h - 0.5, -0.5)
    bx.set_aspect("equal")
    bx.set_title(f"the {scene.cameras[0].name} image ({w} × {h} px): visible segments,\n"
                 "hidden lines removed against all parts, cut by the frame", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default=str(ROOT / "fixtures" / "vss" / "survey.toml"))
    ap.add_argument("--draws", type=int, default=None, help="noise draws (default: the scene's)")
    ap.add_argument("--figure", type=Path, default=None)
    args = ap.parse_args(argv)
    with threadpool_limits(limits=1):
        scene = load_survey(args.scene)
        draws = args.draws or scene.draws
        t0 = time.perf_counter()
        scene_images(scene)
        t_img = time.perf_counter() - t0
        rows = {m: [] for m in METHODS}
        t_gr, t_cf = 0.0, {m: 0.0 for m in METHODS}
        first = None
        for d in range(draws):
            t = time.perf_counter()
            ips = image_parts(scene, np.random.default_rng([scene.seed, d]))
            t_gr += time.perf_counter() - t
            for m in METHODS:
                t = time.perf_counter()
                r = cluster_and_fuse(scene, ips, m)
                t_cf[m] += time.perf_counter() - t
                rows[m].append(survey_metrics(r))
                if d == 0 and m == "exact":
                    first = r
        print(f"survey {Path(args.scene).name}: {len(scene.parts)} objects, {len(scene.cameras)} cameras "
              f"(σ {', '.join(f'{c.sigma_px:g}' for c in scene.cameras)} px), w {scene.w:g}, {draws} draws; "
              f"BLAS threads pinned to 1 (threadpoolctl); {platform.processor() or platform.machine()}")
        n_obj = len(scene.parts)
        print()
        print("| method | ARI mean | ARI min | recovered | completed | clusters | parts (lost) | GR vertex mean | "
              "fused vertex mean | fused, GR's vertices | fused vertex max |")
        print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for m in METHODS:
            R = rows[m]

            def mean(k, R=R):
                x = [r[k] for r in R if np.isfinite(r[k])]
                return float(np.mean(x)) if x else float("nan")
            print(f"| {m} | {mean('ari'):.3f} | {min(r['ari'] for r in R):.3f} | {mean('recovered'):.2f} / {n_obj} | "
                  f"{mean('completed'):.2f} / {n_obj} | {mean('n_clusters'):.2f} | {mean('n_parts'):.1f} ({mean('n_lost'):.1f}) | "
                  f"{mean('gr_vertex_mean'):.1f} mm | {mean('fused_vertex_mean'):.1f} mm | {mean('fused_gr_vertex_mean'):.1f} mm | "
                  f"{max(r['fused_vertex_max'] for r in R):.1f} mm |")
        print()
        t = time.perf_counter()
        nf = {m: survey_metrics(run_survey(scene, None, m)) for m in METHODS}
        t_nf = time.perf_counter() - t
        print("noise-free: " + "; ".join(
            f"{m}: ARI {x['ari']:.3f}, completed {x['completed']}/{n_obj}, fused vertex max {x['fused_vertex_max']:.1e} mm"
            for m, x in nf.items()))
        print(f"time: images (hidden-line removal, once) {t_img:.2f} s; GR of all image parts {t_gr / draws:.2f} s "
              f"per draw; clustering + fusion per draw: " + ", ".join(f"{m} {t_cf[m] / draws:.2f} s" for m in METHODS)
              + f"; noise-free runs {t_nf:.1f} s")
        if args.figure is not None:
            figure(scene, first, args.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
