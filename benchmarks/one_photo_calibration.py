"""Calibration from one photograph by three orthogonal line directions (issue 21's evidence), on the line-rich
rendered scenes of :mod:`lp.calibration.simulate` (a room corner, a box of boxes, a building facade; 640 × 480,
k1 = −0.03, principal point off the centre).

Per scene (``--scenes``):

1. **The --image path, clean.** The rendered photograph through what ``lp calibrate lines --image`` runs: LSD's
   segments (``detect_segments``), unlabelled, clustered into three directions, the linear start and the
   maximum-likelihood refinement with k1 free, σ = 0.5 px a priori (``--sigma-px 0.5``). Printed: segments
   detected, kept per direction, f error (%), principal-point error (px), k1, σ0 and the a priori σ(f) (%),
   σ(u0), σ(v0) (px) at 0.5 px.
2. **0.5 px endpoint noise.** ``--draws`` noise draws: Gaussian 0.5 px added to both coordinates of every kept
   segment endpoint (the directions the clustering found given as labels, so the draws do not re-cluster),
   then the linear start and the refinement with k1 free. Printed per draw and summarised: f error, principal
   point error; the bounds of issue 21 (f 0.5 %, principal point 3 px) in units of the predicted σ, and the
   false-failure probability of "every draw within the bounds" for an unbiased estimator with these σ
   (normal for f; for the principal point the radius of a 2D normal with the predicted covariance, by a
   χ²(2) bound with the larger σ, conservative).
3. **Monte Carlo** (``--trials N``, default 0: off; ``--mc-scene``). Simulated segments on the rendered
   scene's geometry: each kept LSD segment's endpoints moved onto the true (distorted) image of the 3D line
   along its true axis through its midpoint's ray (``--mc-segments M``: a random subset of M of them, 0 =
   all), then N trials of 0.5 px noise, each refined from the truth (Gauss-Newton, k1 free, a priori σ).
   Printed: scatter / mean predicted σ of f, u0, v0, and the two-sided χ²(N − 1) probability that a ratio
   falls outside [0.9, 1.1] for an honest estimator (Šidák over the 3 ratios), and the time per trial.

BLAS is pinned to one thread (threadpoolctl; said in the output). The machine it ran on is printed with the
load average; times are indicative on a shared machine.

    .venv/bin/python benchmarks/one_photo_calibration.py                       # 3 scenes, 3 draws
    .venv/bin/python benchmarks/one_photo_calibration.py --scenes room --draws 10
    .venv/bin/python benchmarks/one_photo_calibration.py --scenes --trials 2000 --mc-segments 150
    .venv/bin/python benchmarks/one_photo_calibration.py --scenes room --draws 0 --overlay out/
"""
from __future__ import annotations

import argparse
import copy
import json
import os
import time

import numpy as np
import scipy.stats
from threadpoolctl import threadpool_info, threadpool_limits

from lp.calibration import simulate as sim
from lp.calibration.data import AXES, CalibrationData, Segment
from lp.calibration.lines import detect_segments
from lp.calibration.vanishing import LineObservation, ViewLines, calibrate_lines_ml, refine_lines
from lp.problem import SolveOptions

SIGMA = 0.5
F_BOUND, PP_BOUND = 0.005, 3.0
OPT = SolveOptions(method="gn", xtol=1e-6, max_iterations=50)


def clean_run(name: str, seed: int = 5, overlay_dir: str | None = None):
    """(camera, segments, result) of the --image path on the rendered scene ``name``; with ``overlay_dir``
    the photograph and its overlay (segments coloured by direction) are written there."""
    cam = sim.line_rich_camera(name)
    img = sim.render_line_rich(name, cam, rng=np.random.default_rng(seed))
    segs = detect_segments(img, view=name, source=f"{name}.png")
    d = CalibrationData(points={}, segments=segs, size=(640, 480), sigma_px=SIGMA)
    res = calibrate_lines_ml(d, terms=("k1",), scale_by_sigma0=False, options=OPT, with_report=False)
    if overlay_dir:
        import cv2

        from lp.calibration.lines import overlay_segments

        os.makedirs(overlay_dir, exist_ok=True)
        cv2.imwrite(os.path.join(overlay_dir, f"{name}.png"), img)
        cv2.imwrite(os.path.join(overlay_dir, f"{name}-overlay.png"),
                    overlay_segments(img, segs, res.details["views"][name]["segments_used"], thickness=1))
    return cam, segs, res


def labelled(segs, res, name: str) -> list:
    """The kept segments with the clustering's direction as their label."""
    out = []
    for a, idx in res.details["views"][name]["segments_used"].items():
        out += [Segment(segs[i].view, segs[i].p1, segs[i].p2, a, None, segs[i].where) for i in idx]
    return out


def errors(intr, cam):
    t = cam.intrinsics
    return 100.0 * (intr.fx - t.fx) / t.fx, float(np.hypot(intr.cx - t.cx, intr.cy - t.cy))


def alpha_bounds(sf_pct: float, su: float, sv: float, draws: int) -> tuple[float, float]:
    """False-failure probabilities of f within 0.5 % and the principal point within 3 px in every one of
    ``draws`` draws, for an unbiased estimator with these σ (f: normal; pp: χ²(2) bound with the larger σ)."""
    a_f = 2 * scipy.stats.norm.sf(100 * F_BOUND / sf_pct)
    a_pp = float(np.exp(-0.5 * (PP_BOUND / max(su, sv)) ** 2))
    return 1 - (1 - a_f) ** draws, 1 - (1 - a_pp) ** draws


def true_axis_segments(segs_lab, cam) -> list:
    """Noise-free simulated segments on the scene's geometry: each segment's endpoints moved onto the true
    distorted image of the 3D line along its true axis (the axis whose vanishing direction fits the
    undistorted segment best) through its midpoint's ray."""
    intr, R, C = cam.intrinsics, cam.pose.R_cam_world, cam.pose.C_world
    out = []
    for s in segs_lab:
        x, y = intr.normalized_from_pixels(np.array([s.p1, s.p2]))
        a = np.column_stack([x, y, np.ones(2)])
        m = a.mean(axis=0)
        l_seg = np.cross(a[0], a[1])
        k = int(np.argmin([abs(l_seg @ R[:, j]) / np.linalg.norm(l_seg) for j in range(3)]))
        line = np.cross(m, R[:, k])  # the image line through the midpoint and the vanishing point
        n = line[:2] / np.linalg.norm(line[:2])
        pts = []
        for p in a:
            q = p[:2] - (p[:2] @ n + line[2] / np.linalg.norm(line[:2])) * n  # foot on the line
            pts.append(cam.project((C + R.T @ np.r_[q, 1.0] * 1000.0)[None, :])[0])
        out.append(Segment(s.view, pts[0], pts[1], AXES[k], None, s.where))
    return out


def monte_carlo(name: str, trials: int, n_seg: int, seed: int = 0) -> dict:
    cam, segs, res = clean_run(name)
    sim_segs = true_axis_segments(labelled(segs, res, name), cam)
    rng = np.random.default_rng(seed)
    if n_seg and n_seg < len(sim_segs):
        sim_segs = [sim_segs[i] for i in sorted(rng.choice(len(sim_segs), n_seg, replace=False))]
    est, pred, t0 = [], [], time.perf_counter()
    for t in range(trials):
        lines = []
        for i, s in enumerate(sim_segs):
            q = np.array([s.p1, s.p2]) + rng.normal(0.0, SIGMA, (2, 2))
            lines.append(LineObservation(s.direction, q, np.array([i, i])))
        rr = refine_lines(cam.intrinsics, [ViewLines(name, cam.pose.R_cam_world, lines)], SIGMA, ("k1",),
                          scale_by_sigma0=False, options=OPT, with_report=False)
        if not rr.refinement.converged:
            raise RuntimeError(f"trial {t} did not converge")
        est.append([rr.intrinsics.fx, rr.intrinsics.cx, rr.intrinsics.cy])
        pred.append([rr.refinement.sigma["fx"], rr.refinement.sigma["cx"], rr.refinement.sigma["cy"]])
        if (t + 1) % 100 == 0 and t + 1 < trials:
            r = np.std(est, axis=0, ddof=1) / np.mean(pred, axis=0)
            print(f"   ... {t + 1} trials: ratios {np.round(r, 3).tolist()} "
                  f"({(time.perf_counter() - t0) / (t + 1):.2f} s a trial)", flush=True)
    dt = (time.perf_counter() - t0) / max(trials, 1)
    est, pred = np.array(est), np.array(pred)
    ratio = np.std(est, axis=0, ddof=1) / pred.mean(axis=0)
    n = len(est)
    # P((n−1) s²/σ² outside [(n−1) 0.81, (n−1) 1.21]) for one ratio, Šidák over three
    p1 = scipy.stats.chi2.cdf((n - 1) * 0.81, n - 1) + scipy.stats.chi2.sf((n - 1) * 1.21, n - 1)
    return {"scene": name, "segments": len(sim_segs), "trials": n, "ratio_f_u0_v0": ratio.round(4).tolist(),
            "predicted_sigma_f_u0_v0": pred.mean(axis=0).round(4).tolist(),
            "bias_f_u0_v0": (est.mean(axis=0) - [cam.intrinsics.fx, cam.intrinsics.cx, cam.intrinsics.cy]).round(4).tolist(),
            "alpha_band_0.9_1.1": float(1 - (1 - p1) ** 3), "seconds_per_trial": round(dt, 3)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="*", default=["room", "boxes", "facade"])
    ap.add_argument("--draws", type=int, default=3)
    ap.add_argument("--trials", type=int, default=0)
    ap.add_argument("--mc-scene", default="room")
    ap.add_argument("--mc-segments", type=int, default=150)
    ap.add_argument("--json", help="write the figures here")
    ap.add_argument("--overlay", help="write each scene's photograph and overlay PNG to this directory")
    a = ap.parse_args(argv)
    out = {"scenes": [], "mc": None}
    with threadpool_limits(1):
        print(f"BLAS threads pinned to 1 ({', '.join(sorted({i['internal_api'] for i in threadpool_info()}))}); "
              f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
        for name in a.scenes:
            t0 = time.perf_counter()
            cam, segs, res = clean_run(name, overlay_dir=a.overlay)
            t1 = time.perf_counter()
            used = res.details["views"][name]["segments_used"]
            sg = res.sigma
            sf = 100 * sg["fx"] / res.intrinsics.fx
            ef, ep = errors(res.intrinsics, cam)
            print(f"\n== {name}: {len(segs)} LSD segments, kept {sum(len(v) for v in used.values())} "
                  f"({' / '.join(f'{k} {len(v)}' for k, v in used.items())}); --image path {t1 - t0:.1f} s")
            print(f"   clean:  f {ef:+.3f} %   pp {ep:.2f} px   k1 {res.intrinsics.k1:+.4f} (true "
                  f"{cam.intrinsics.k1:+.4f})   σ0 {res.refinement.sigma0:.3f} at σ = 0.5 px")
            print(f"   predicted at 0.5 px: σ(f) {sf:.3f} %   σ(u0) {sg['cx']:.2f} px   σ(v0) {sg['cy']:.2f} px;"
                  f"   bounds: f {100 * F_BOUND / sf:.1f} σ, pp {PP_BOUND / max(sg['cx'], sg['cy']):.1f} σ (larger σ)")
            d0 = CalibrationData(points={}, segments=labelled(segs, res, name), size=(640, 480), sigma_px=SIGMA)
            rows = []
            for k in range(a.draws):
                rng = np.random.default_rng(1000 + k)
                d = copy.copy(d0)
                d.segments = [Segment(s.view, s.p1 + rng.normal(0, SIGMA, 2), s.p2 + rng.normal(0, SIGMA, 2), s.direction,
                                      None, s.where) for s in d0.segments]
                t2 = time.perf_counter()
                r = calibrate_lines_ml(d, terms=("k1",), scale_by_sigma0=False, options=OPT, with_report=False)
                e = errors(r.intrinsics, cam)
                rows.append(e)
                print(f"   draw {k}: f {e[0]:+.3f} %   pp {e[1]:.2f} px   k1 {r.intrinsics.k1:+.4f}   "
                      f"σ0 {r.refinement.sigma0:.3f}   {time.perf_counter() - t2:.1f} s")
            rows = np.array(rows).reshape(-1, 2)
            af, ap_ = alpha_bounds(sf, sg["cx"], sg["cy"], max(a.draws, 1))
            if a.draws:
                print(f"   {a.draws} draws: f RMS {np.sqrt(np.mean(rows[:, 0] ** 2)):.3f} % (max {np.abs(rows[:, 0]).max():.3f}), "
                      f"pp RMS {np.sqrt(np.mean(rows[:, 1] ** 2)):.2f} px (max {rows[:, 1].max():.2f}); within 0.5 % / 3 px: "
                      f"{int(np.sum((np.abs(rows[:, 0]) < 100 * F_BOUND) & (rows[:, 1] < PP_BOUND)))} of {a.draws}")
                print(f"   false-failure probability of 'every draw within the bounds' (unbiased, these σ): "
                      f"f {af:.1e}, pp {ap_:.1e}")
            out["scenes"].append({"scene": name, "segments": len(segs), "kept": {k: len(v) for k, v in used.items()},
                                  "clean_f_pct": ef, "clean_pp_px": ep, "k1": res.intrinsics.k1,
                                  "sigma_f_pct": sf, "sigma_u0": sg["cx"], "sigma_v0": sg["cy"],
                                  "draws_f_pct": rows[:, 0].tolist(), "draws_pp_px": rows[:, 1].tolist(),
                                  "alpha_f": af, "alpha_pp": ap_, "seconds_image_path": t1 - t0})
        if a.trials:
            mc = monte_carlo(a.mc_scene, a.trials, a.mc_segments)
            out["mc"] = mc
            print(f"\n== Monte Carlo, {mc['scene']}: {mc['segments']} simulated segments on the scene's geometry, "
                  f"{mc['trials']} trials of 0.5 px, {mc['seconds_per_trial']} s a trial")
            print(f"   scatter / predicted σ: f {mc['ratio_f_u0_v0'][0]:.3f}  u0 {mc['ratio_f_u0_v0'][1]:.3f}  "
                  f"v0 {mc['ratio_f_u0_v0'][2]:.3f}   (predicted σ {mc['predicted_sigma_f_u0_v0']} px; bias "
                  f"{mc['bias_f_u0_v0']} px)")
            print(f"   probability that an honest estimator leaves [0.9, 1.1] in one of the 3 ratios: "
                  f"{mc['alpha_band_0.9_1.1']:.1e}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)
    print(json.dumps({s["scene"]: [round(s["sigma_f_pct"], 4), round(s["sigma_u0"], 3), round(s["sigma_v0"], 3)]
                      for s in out["scenes"]}))


if __name__ == "__main__":
    main()
