"""Benchmark: the calibration methods in-process (issue 22, goal 5: each < 50 ms).

    .venv/bin/python benchmarks/calibration_speed.py                  # 15 repeats, BLAS pinned to 1 thread
    .venv/bin/python benchmarks/calibration_speed.py --repeats 31 --blas-threads 2
    .venv/bin/python benchmarks/calibration_speed.py --baseline /tmp/lp-main   # also another copy of lp

``--baseline DIR``: after this tree's cases, the same cases on a copy of the repository (prepared as
benchmarks/README.md says for startup.py) in a child process with ``PYTHONPATH=DIR`` started from a
temporary directory, and the ratios baseline / this (one invocation, the cases in turn, not
interleaved).

Cases (synthetic, fixed seeds, so every run times the same arithmetic):

- ``zhang``: Zhang with its maximum-likelihood refinement (k1, k2 free), 5 views of a 16 × 16 planar grid
  (256 points each), 640 × 480 px, k1 = -0.2, noise 0.2 px;
- ``dlt``, ``tsai``, ``yakimovsky``: the Heikkilä-size rig, 491 control points on the three visible faces of
  a cube (Table 1's camera), noise 0.1 px;
- ``lines``: the line method on 100 segments of a Manhattan scene (``manhattan_data``), noise 0.3 px.

Each case runs once untimed (imports, kernel compilation, caches), then ``--repeats`` times; the table
gives the median and the fastest in ms. The whole run is inside ``threadpoolctl.threadpool_limits``
(``--blas-threads``; the calibrations pin their own dense algebra to 1 thread with
``lp.threads.blas_threads`` anyway). Before-figures measured in the same run: the DLT's SVD of its
2N × 12 system with ``full_matrices=True`` (the old path) against ``full_matrices=False`` (the new one), and
the whole DLT with the old SVD put back. The header prints the versions, the CPU and the BLAS
libraries with their thread counts. The machine may be shared: compare ratios within one run.
The last line is JSON: ``{"method": median_ms, ...}``.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

from lp.camera import Camera, Intrinsics, Pose
from lp.environment import environment


def zhang_data():
    from lp.calibration.simulate import planar_grid, planar_views

    intr = Intrinsics(800.0, 800.0, 319.5, 239.5, k1=-0.2, width=640, height=480)
    return planar_views(intr, 5, np.random.default_rng(5), grid=planar_grid(16, 16, 10.0), sigma=0.2)


def rig_data():
    from lp.calibration.data import CalibrationData, ViewPoints
    from lp.calibration.simulate import cube_data

    d = cube_data(sigma=0.1, spacing=100.0 / 13.0, rng=np.random.default_rng(7))
    (name, vp), = d.points.items()
    points = {name: ViewPoints(name, vp.X[:491], vp.q[:491])}
    return CalibrationData(points=points, size=d.size, pixel_size=d.pixel_size, truth=d.truth, sigma_px=d.sigma_px)


def lines_data():
    from lp.calibration.data import CalibrationData
    from lp.calibration.simulate import manhattan_data

    cam = Camera(Intrinsics(600.0, 600.0, 319.5, 239.5, k1=-0.05, width=640, height=480),
                 Pose.look_at((2600.0, 2100.0, 1700.0), (500.0, 500.0, 500.0), (0.0, 0.0, 1.0)), name="cam")
    d = manhattan_data(cam, n_per_axis=60, sigma=0.3, rng=np.random.default_rng(3), min_length_px=40.0)
    by_axis = {a: [s for s in d.segments if s.direction == a] for a in "XYZ"}
    segs = [s for group in zip(*by_axis.values()) for s in group][:100]  # X, Y, Z in turn
    if len(segs) < 100:
        raise RuntimeError(f"only {len(segs)} segments")
    return CalibrationData(segments=segs, size=d.size, truth=d.truth, sigma_px=d.sigma_px)


def time_it(fn, repeats: int) -> list[float]:
    fn()
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return out


def old_null_vector(src, dst, what):
    """:func:`lp.calibration.common.projective_null_vector` as it was: the full-matrix SVD."""
    from lp.calibration.common import CalibrationError, projective_system

    _, s, vt = np.linalg.svd(projective_system(src, dst))
    if s[-2] <= 1e-12 * s[0]:
        raise CalibrationError(what)
    return vt[-1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--blas-threads", type=int, default=1, help="threadpoolctl limit around the whole run")
    ap.add_argument("--baseline", metavar="DIR", help="also time the cases on this copy of lp (see above)")
    ap.add_argument("--cases-only", action="store_true", help=argparse.SUPPRESS)  # the baseline's child
    args = ap.parse_args()

    from lp.calibration import dlt as dlt_module
    from lp.calibration.dlt import calibrate_dlt
    from lp.calibration.lines import calibrate_lines
    from lp.calibration.tsai import calibrate_tsai
    from lp.calibration.yakimovsky import calibrate_yakimovsky
    from lp.calibration.zhang import calibrate_zhang

    env = environment()
    print(f"python {env['python']}, numpy {env['packages'].get('numpy')}, scipy {env['packages'].get('scipy')}, "
          f"casadi {env['packages'].get('casadi')}; cpu {env['cpu']}, cores {env['cores']}")
    zd, rd, ld = zhang_data(), rig_data(), lines_data()
    print(f"data: zhang {len(zd.points)} views x {len(next(iter(zd.points.values())).X)} points; "
          f"rig {len(next(iter(rd.points.values())).X)} points; lines {len(ld.segments)} segments")
    rows, figures = [], {}
    with threadpool_limits(limits=args.blas_threads):
        print("BLAS: " + "; ".join(f"{i['internal_api']} {i.get('version')} {i['num_threads']} threads"
                                   for i in threadpool_info()) + f" (threadpoolctl limit {args.blas_threads})")
        cases = [
            ("zhang (5 x 256, refined)", "zhang", lambda: calibrate_zhang(zd)),
            ("dlt (491)", "dlt", lambda: calibrate_dlt(rd)),
            ("tsai (491)", "tsai", lambda: calibrate_tsai(rd)),
            ("yakimovsky (491)", "yakimovsky", lambda: calibrate_yakimovsky(rd)),
            ("lines (100 segments)", "lines", lambda: calibrate_lines(ld)),
        ]
        results = {}
        for label, key, fn in cases:
            ts = time_it(fn, args.repeats)
            results[key] = fn()
            rows.append((label, statistics.median(ts), min(ts)))
            figures[key] = round(1e3 * statistics.median(ts), 2)
        if args.cases_only:
            print(json.dumps(figures))
            return 0
        # the old DLT path, same run
        new = dlt_module.projective_null_vector
        dlt_module.projective_null_vector = old_null_vector
        try:
            ts = time_it(lambda: calibrate_dlt(rd), args.repeats)
            old_res = calibrate_dlt(rd)
        finally:
            dlt_module.projective_null_vector = new
        rows.append(("dlt, old full-matrix SVD", statistics.median(ts), min(ts)))
        figures["dlt_full_matrices"] = round(1e3 * statistics.median(ts), 2)
        vp = next(iter(rd.points.values()))
        A = np.random.default_rng(0).normal(size=(2 * len(vp.X), 12))
        full = time_it(lambda: np.linalg.svd(A), args.repeats)
        thin = time_it(lambda: np.linalg.svd(A, full_matrices=False), args.repeats)
        rows.append((f"svd {A.shape[0]}x12 full_matrices=True", statistics.median(full), min(full)))
        rows.append((f"svd {A.shape[0]}x12 full_matrices=False", statistics.median(thin), min(thin)))
    print(f"\n{'case':<36} {'median ms':>10} {'fastest ms':>11}")
    for label, med, best in rows:
        print(f"{label:<36} {1e3 * med:>10.2f} {1e3 * best:>11.2f}")
    dP = np.max(np.abs(np.array(old_res.details["views"][vp.name]["P"])
                       - np.array(results["dlt"].details["views"][vp.name]["P"])))
    print(f"\nDLT old/new: {figures['dlt_full_matrices'] / figures['dlt']:.1f}x; largest |P_old - P_new| = {dP:.3g}")
    print("over 50 ms: " + (", ".join(k for k, v in figures.items() if v >= 50 and k != "dlt_full_matrices") or "none"))
    print("rms px: " + ", ".join(f"{k} {r.rms_px:.4f}" for k, r in results.items()))
    if args.baseline:
        import os
        import subprocess
        import sys
        import tempfile

        env = dict(os.environ, PYTHONPATH=str(Path(args.baseline).resolve()))
        with tempfile.TemporaryDirectory() as tmp:
            res = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--cases-only", "--repeats",
                                  str(args.repeats), "--blas-threads", str(args.blas_threads)],
                                 capture_output=True, text=True, env=env, cwd=tmp)
        if res.returncode != 0:
            print(res.stderr[-2000:])
            return 1
        base = json.loads(res.stdout.strip().splitlines()[-1])
        print(f"\nbaseline {args.baseline}: {'case':<12} {'baseline ms':>12} {'this ms':>9} {'baseline/this':>14}")
        for k, v in base.items():
            print(f"  {k:<12} {v:>12.2f} {figures[k]:>9.2f} {v / figures[k]:>14.2f}")
        figures = {"this": figures, "baseline": base}
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
