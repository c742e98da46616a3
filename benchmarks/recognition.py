"""Recognition (seed 001) on rendered stereo scenes: lp.recognition against two surface-matching peers.

For each scene kind of :mod:`lp.recognition.scenes` ("block", "cluttered", "occluded", "freeform")
and seeds 0 … N−1 it renders the scene, runs each method with every model of the library
(:data:`lp.recognition.scenes.MODEL_NAMES`) and scores the result against the truth:

- **recognised**: a true instance counts when a reported instance of the same model is within
  ``--tol-mm`` (2) of it in position (the model's centre of mass moved by both poses) and
  ``--tol-deg`` (1) in rotation (the angle of ``R_true^T R``); each reported instance matches one
  truth at most; **rate** = recognised / true instances;
- **false positives**: reported instances within the loose tolerance (10 mm, 10°) of no truth of
  their model (so a right object with a 3 mm error is neither recognised nor a false positive; the
  "near" column counts those);
- **pose error**: median and largest position / rotation error of the true instances matched
  within the loose tolerance; **time**: mean seconds of recognition per scene (all models; model
  building and PPF training once, outside);
- **after collinearity adjustment** (``--adjust``): the pose error after lp's adjustment of ours'
  instances (:func:`collinearity_adjustment`, the ``refine`` hook of :func:`run`); "—" without it.

Methods: ``ours`` = lp.recognition (stereo_boundaries → extract_features → recognize; the time split
into the three stages is printed), ``ppf`` = OpenCV's PPF + ICP, ``open3d`` = Open3D FPFH +
RANSAC + ICP (benchmarks/recognition_peers.py; "not available" when Open3D does not import). The
peers get the ideal dense range image of the left camera (:func:`lp.recognition.scenes.scene_point_cloud`,
every 2nd pixel), ours the two images. Overlapping peer instances of different models (sharing
more than 30 % of their explained scene points) are resolved to the one explaining more points.

BLAS is pinned to 1 thread (threadpoolctl), OpenCV to 1 thread, OMP_NUM_THREADS=1 (Open3D); the
machine has 2 cores shared with other jobs, so times are indicative. Ours' stage times are printed as
medians over the scenes with the load average; ``--workers 1 2`` runs ours in one process and with a
pool of 2 worker processes, scene by scene in turn (speed-up printed); ``--baseline CHECKOUT`` also
times that checkout (e.g. main's) and this one in two child processes alike, for ratios in the same
run (benchmarks/recognition_baseline.py).

    .venv/bin/python benchmarks/recognition.py --scenes 20 --json out/recognition.json
    .venv/bin/python benchmarks/recognition.py --scenes 3 --kinds block occluded --methods ppf
    .venv/bin/python benchmarks/recognition.py --kinds cluttered --methods ours --workers 1 2 --baseline /work/main
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402
from threadpoolctl import threadpool_info, threadpool_limits  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import recognition_peers as peers  # noqa: E402

from lp.recognition import scenes as S  # noqa: E402

METHODS = ("ours", "ppf", "open3d")
LOOSE = (10.0, 10.0)  # mm, deg


def rotation_error_deg(Ra, Rb) -> float:
    """The angle of ``Ra^T Rb`` (degrees)."""
    return float(np.degrees(np.arccos(np.clip((np.trace(Ra.T @ Rb) - 1.0) / 2.0, -1.0, 1.0))))


def _centres():
    return {m: np.array(tuple(S.model_shape(m).Center())) for m in S.MODEL_NAMES}


def score_scene(truth, found, centres, tol_mm, tol_deg) -> dict:
    """Match reported ``found`` [(model, R, t)] to ``truth`` [(model, R, t)]: recognised, near,
    false positives and the errors of the matches (greedy by error, one match per instance)."""
    pairs = []
    for i, (mt, Rt, tt) in enumerate(truth):
        for j, (mf, Rf, tf) in enumerate(found):
            if mf != mt:
                continue
            c = centres[mt]
            e_mm = float(np.linalg.norm((Rf @ c + tf) - (Rt @ c + tt)))
            e_deg = rotation_error_deg(Rt, Rf)
            if e_mm <= LOOSE[0] and e_deg <= LOOSE[1]:
                pairs.append((e_mm / tol_mm + e_deg / tol_deg, i, j, e_mm, e_deg))
    pairs.sort()
    ti, fj, errors, good = set(), set(), [], []
    for _, i, j, e_mm, e_deg in pairs:
        if i in ti or j in fj:
            continue
        ti.add(i)
        fj.add(j)
        errors.append((e_mm, e_deg))
        good.append(e_mm <= tol_mm and e_deg <= tol_deg)
    return {"truths": len(truth), "found": len(found), "recognised": int(sum(good)),
            "near": int(len(good) - sum(good)), "false_positives": len(found) - len(fj), "errors": errors,
            "target_recognised": None}


# ------------------------------------------------------------------------------------------------
# the methods
# ------------------------------------------------------------------------------------------------


class Ours:
    """lp.recognition end to end: stereo boundaries, features, models (built once), recognize;
    ``workers`` > 1: the stages share work out to a process pool of that many workers (started here)."""

    name = "ours"

    def __init__(self, options=None, workers=1):
        from lp.recognition import features, matching, models, stereo

        self.options = options  # lp.recognition.matching.MatchOptions, None: its defaults
        self.pool = None
        if workers > 1:
            from concurrent.futures import ProcessPoolExecutor

            self.pool = ProcessPoolExecutor(max_workers=workers)
            list(self.pool.map(time.sleep, [0.2] * workers))     # start every worker now, not in a timing

        self.stereo, self.features, self.matching = stereo, features, matching
        self.stage_times = []       # (stereo, features, matching) s per scene, appended by each call
        self.models = [models.model_from_step(S.model_path(m), name=m) if m == "freeform"
                       else models.model_from_part(S.model_path(m), name=m) for m in S.MODEL_NAMES]

    def __call__(self, scene, cloud):
        left, right = scene.cameras
        t0 = time.perf_counter()
        b = self.stereo.stereo_boundaries(scene.left, scene.right, left, right, pool=self.pool)
        t1 = time.perf_counter()
        f = self.features.extract_features(b, pool=self.pool)
        t2 = time.perf_counter()
        inst = self.matching.recognize(self.models, b, f, self.options, pool=self.pool)
        self.stage_times.append((t1 - t0, t2 - t1, time.perf_counter() - t2))
        return [(i.model, np.asarray(i.R_world_model, float), np.asarray(i.t_world_model, float)) for i in inst], inst


class Baseline:
    """The stage times of a checkout of lp on the same scenes (benchmarks/recognition_baseline.py in a
    child process with ``PYTHONPATH`` = that checkout), for ratios measured in the same run."""

    def __init__(self, path):
        import subprocess

        env = dict(os.environ, PYTHONPATH=str(Path(path).resolve()))
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve().parent / "recognition_baseline.py")],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)

    def times(self, scene):
        """(stereo, features, matching) seconds of the baseline on ``scene``."""
        import pickle

        pickle.dump((scene.left, scene.right, *scene.cameras), self.proc.stdin)
        self.proc.stdin.flush()
        return pickle.load(self.proc.stdout)

    def close(self):
        """End the child."""
        import pickle

        pickle.dump(None, self.proc.stdin)
        self.proc.stdin.flush()
        self.proc.wait()


class Peer:
    """A surface matcher of benchmarks/recognition_peers.py run with every model."""

    def __init__(self, name):
        self.name = name
        self.clouds = {m: peers.sample_model(S.model_mesh(m)) for m in S.MODEL_NAMES}
        if name == "ppf":
            self.detectors = {m: peers.train_ppf(*self.clouds[m]) for m in S.MODEL_NAMES}
        elif not peers.OPEN3D:
            raise RuntimeError(f"not available ({peers.open3d_available()})")

    def __call__(self, scene, cloud):
        P, N = cloud
        C = scene.cameras[0].pose.C_world
        cand = []
        for m in S.MODEL_NAMES:
            mp, mn = self.clouds[m]
            if self.name == "ppf":
                got = peers.ppf_recognize(mp, mn, P, N, C, detector=self.detectors[m])
            else:
                got = peers.open3d_recognize(mp, mn, P, N, C, seed=scene.seed)
            cand += [(m, R, t, s) for R, t, s in got]
        return _resolve(cand, self.clouds, P, C), None


def _resolve(cand, clouds, P, C, share=0.3):
    """Greedy, most explained scene points first: drop an instance more than ``share`` of whose
    explained scene points one taken before (any model) already explains. (Ranking by the explained
    fraction instead let a small model fitted to a face of a larger part displace the right one.)"""
    if not cand:
        return []
    tree = cKDTree(P)
    claimed = np.zeros(len(P), bool)
    out = []
    scored = [(m, R, t, peers.verify(R, t, *clouds[m], tree, C)[1]) for m, R, t, _ in cand]
    for m, R, t, idx in sorted(scored, key=lambda c: -len(c[3])):
        if len(idx) == 0 or claimed[idx].mean() > share:
            continue
        claimed[idx] = True
        out.append((m, R, t))
    return out


# ------------------------------------------------------------------------------------------------


def run(n_scenes=20, kinds=S.SCENE_KINDS, methods=METHODS, tol_mm=2.0, tol_deg=1.0, refine=None, log=print,
        first_seed=0, options=None, workers=(1,), baseline=None) -> dict:
    """The benchmark on seeds ``first_seed`` … ``first_seed + n_scenes − 1`` of each kind; returns
    {"results": {method: {kind: figures}}, "skipped": {method: why}} (figures as in the module docstring).
    ``refine``: the collinearity adjustment hook, ``(scene, instances) -> instances`` applied to ours'
    instances (its errors go to the "after adjustment" figures); None: not run. ``options``: the
    :class:`lp.recognition.matching.MatchOptions` of ours (None: the defaults). ``workers``: ours is run
    once per entry (1: one process; n > 1: a pool of n worker processes), the first entry's results
    scored as "ours", the others' as "ours@n" (same results, their own times). ``baseline``: a path to
    another checkout of lp: after each of ours' scenes, that checkout and this one time the scene in
    two child processes alike (:class:`Baseline`, one process, one thread each), and the ratios of
    their stage times are printed (medians over the scenes)."""
    centres = _centres()
    runners, skipped = {}, {}
    for m in methods:
        try:
            if m == "ours":
                for k, w in enumerate(workers):
                    runners["ours" if k == 0 else f"ours@{w}"] = Ours(options, w)
            else:
                runners[m] = Peer(m)
        except RuntimeError as e:
            skipped[m] = str(e)
    base = mine = None
    if baseline is not None and "ours" in runners:      # two children alike: the same conditions for both
        import lp

        base, mine = Baseline(baseline), Baseline(Path(lp.__file__).resolve().parent.parent)
    for m, why in skipped.items():
        log(f"{m}: {why}")
    out = {m: {} for m in runners}
    for kind in kinds:
        scenes = []
        for seed in range(first_seed, first_seed + n_scenes):
            sc = S.make_scene(kind, seed)
            scenes.append((sc, S.scene_point_cloud(sc, "left", 2)))
        acc = {m: ([], [], []) for m in runners}             # rows, times, after
        base_t, mine_t = [], []
        for sc, cloud in scenes:        # every method on a scene in turn: the same load for each
            for m, run_m in runners.items():
                rows, times, after = acc[m]
                t0 = time.perf_counter()
                found, raw = run_m(sc, cloud)
                times.append(time.perf_counter() - t0)
                if base is not None and m == "ours":
                    base_t.append(base.times(sc))
                    mine_t.append(mine.times(sc))
                r = score_scene(sc.truth, found, centres, tol_mm, tol_deg)
                if kind == "occluded":
                    r["target_recognised"] = score_scene(sc.truth[:1], found, centres, tol_mm, tol_deg)["recognised"] == 1
                rows.append(r)
                if refine is not None and raw is not None and m == "ours":
                    ref = refine(sc, raw)
                    after += score_scene(sc.truth, [(i.model, i.R_world_model, i.t_world_model) for i in ref],
                                         centres, tol_mm, tol_deg)["errors"]
        for m, run_m in runners.items():
            rows, times, after = acc[m]
            out[m][kind] = _summary(rows, times, after if refine is not None and m == "ours" else None)
            if m.startswith("ours"):
                st = np.array(run_m.stage_times[-len(scenes):]).reshape(-1, 3)
                out[m][kind]["stage_time_s_mean"] = dict(zip(STAGES, st.mean(axis=0).tolist()))
                out[m][kind]["stage_time_s_median"] = dict(zip(STAGES + ("total",), np.median(
                    np.column_stack([st, st.sum(axis=1)]), axis=0).tolist()))
                if m != "ours" and "ours" in runners:   # the pool's speed-up, scene by scene
                    s1 = np.array(runners["ours"].stage_times[-len(scenes):]).reshape(-1, 3)
                    q = np.column_stack([s1, s1.sum(axis=1)]) / np.column_stack([st, st.sum(axis=1)])
                    out[m][kind]["speedup_vs_one_process_median"] = dict(zip(STAGES + ("total",),
                                                                             np.median(q, axis=0).tolist()))
                if base_t and m == "ours":
                    bt = np.array(base_t).reshape(-1, 3)
                    mt = np.array(mine_t).reshape(-1, 3)
                    out[m][kind]["baseline_stage_time_s_median"] = dict(zip(STAGES + ("total",), np.median(
                        np.column_stack([bt, bt.sum(axis=1)]), axis=0).tolist()))
                    out[m][kind]["this_child_stage_time_s_median"] = dict(zip(STAGES + ("total",), np.median(
                        np.column_stack([mt, mt.sum(axis=1)]), axis=0).tolist()))
                    ratio = np.column_stack([bt, bt.sum(axis=1)]) / np.column_stack([mt, mt.sum(axis=1)])
                    out[m][kind]["baseline_ratio_median"] = dict(zip(STAGES + ("total",), np.median(ratio, axis=0).tolist()))
            out[m][kind]["load_average_1min"] = os.getloadavg()[0]
            log(_line(m, kind, out[m][kind]) + f"\n        load average (1 min) {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    if base is not None:
        base.close()
        mine.close()
    for r in runners.values():
        if getattr(r, "pool", None) is not None:
            r.pool.shutdown()
    return {"results": out, "skipped": skipped}


STAGES = ("stereo", "features", "matching")


def collinearity_adjustment(scene, instances):
    """The ``refine`` hook of :func:`run`: each instance of an lp part (not the STEP plate) starts lp's
    collinearity adjustment (:func:`lp.image.measure.measure`, shape and pose, cameras fixed, holds at
    the recognised start) on the scene's two images; the adjusted pose is read off the part's first
    primitive with a full rotation: ``R = R_prim,adj R_prim,designᵀ``, ``t = t_prim,adj − R t_prim,design``.
    Instances whose adjustment fails keep the recognised pose (counted, printed at the end)."""
    from dataclasses import replace as dc_replace

    from lp.image.measure import MeasureOptions, measure
    from lp.recognition.handoff import part_values_at
    from lp.scene.parts import load_part

    out = []
    for inst in instances:
        if inst.model == "freeform":
            out.append(inst)
            continue
        entry = load_part(S.model_path(inst.model)).entry
        start = part_values_at(entry.variables.values(), entry.design, inst.R_world_model, inst.t_world_model)
        try:
            res = measure(entry.node, list(scene.cameras), [scene.left, scene.right], start,
                          MeasureOptions(held_at="initial", max_rounds=6))
        except Exception as exc:  # noqa: BLE001 - a failed adjustment keeps the recognised pose
            ADJUST_FAILURES.append(f"{inst.model} in {scene.kind} {scene.seed}: {type(exc).__name__}: {exc}")
            out.append(inst)
            continue
        vals = res.values
        for leaf, var in entry.variables.items():
            if getattr(var, "rotation", "none") == "full":
                R0, t0, _ = var.split(entry.design[var])
                R1, t1, _ = var.split(vals[var])
                R = R1 @ R0.T
                out.append(dc_replace(inst, R_world_model=R, t_world_model=t1 - R @ t0))
                break
        else:
            out.append(inst)
    return out


#: the adjustments :func:`collinearity_adjustment` could not run (one line each)
ADJUST_FAILURES = []


def _summary(rows, times, after) -> dict:
    errs = np.array([e for r in rows for e in r["errors"]]).reshape(-1, 2)
    truths = sum(r["truths"] for r in rows)
    rec = sum(r["recognised"] for r in rows)
    s = {"scenes": len(rows), "truths": truths, "recognised": rec, "rate": rec / truths if truths else 0.0,
         "near": sum(r["near"] for r in rows), "false_positives": sum(r["false_positives"] for r in rows),
         "reported": sum(r["found"] for r in rows),
         "error_mm_median": float(np.median(errs[:, 0])) if len(errs) else None,
         "error_mm_max": float(errs[:, 0].max()) if len(errs) else None,
         "error_deg_median": float(np.median(errs[:, 1])) if len(errs) else None,
         "error_deg_max": float(errs[:, 1].max()) if len(errs) else None,
         "time_s_mean": float(np.mean(times)) if times else None,
         "after_adjustment": None}
    if any(r.get("target_recognised") is not None for r in rows):
        s["target_rate"] = float(np.mean([bool(r["target_recognised"]) for r in rows]))
    if after is not None:
        a = np.array(after).reshape(-1, 2)
        s["after_adjustment"] = {"error_mm_median": float(np.median(a[:, 0])) if len(a) else None,
                                 "error_deg_median": float(np.median(a[:, 1])) if len(a) else None}
    return s


def _fmt(x, f="{:.2f}"):
    return "—" if x is None else f.format(x)


def _line(m, kind, s):
    tgt = f", target {s['target_rate']:.0%}" if "target_rate" in s else ""
    adj = s["after_adjustment"]
    return (f"{m:7s} {kind:9s} scenes {s['scenes']:3d}  recognised {s['recognised']}/{s['truths']} "
            f"({s['rate']:.0%}{tgt})  near {s['near']}  false positives {s['false_positives']} "
            f"(of {s['reported']} reported)  error median {_fmt(s['error_mm_median'])} mm / "
            f"{_fmt(s['error_deg_median'])} deg, max {_fmt(s['error_mm_max'])} mm / {_fmt(s['error_deg_max'])} deg  "
            f"after adjustment {_fmt(adj and adj['error_mm_median'])} mm  time {_fmt(s['time_s_mean'])} s/scene"
            + ("" if "stage_time_s_median" not in s else
               "\n        stage medians over the scenes: " + ", ".join(f"{k} {v:.3f}" for k, v in s["stage_time_s_median"].items())
               + " s")
            + ("" if "speedup_vs_one_process_median" not in s else
               "\n        median speed-up against one process, scene by scene: " + ", ".join(
                   f"{k} {v:.2f}" for k, v in s["speedup_vs_one_process_median"].items()))
            + ("" if "baseline_ratio_median" not in s else
               "\n        in two child processes, scene by scene, medians: baseline " + ", ".join(
                   f"{k} {v:.3f}" for k, v in s["baseline_stage_time_s_median"].items())
               + " s; this " + ", ".join(f"{k} {v:.3f}" for k, v in s["this_child_stage_time_s_median"].items())
               + " s; median ratio baseline / this: "
               + ", ".join(f"{k} {v:.2f}" for k, v in s["baseline_ratio_median"].items())))


def _options(args):
    """Ours' MatchOptions from the command line, None for the defaults."""
    if args.min_support is None:
        return None
    from lp.recognition.matching import MatchOptions

    opt = MatchOptions(min_support=args.min_support)
    opt.check()
    return opt


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", type=int, default=20, help="scenes per kind (seeds 0 … N−1), default 20")
    p.add_argument("--first-seed", type=int, default=0, help="the first seed (default 0)")
    p.add_argument("--kinds", nargs="+", default=list(S.SCENE_KINDS), choices=S.SCENE_KINDS)
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    p.add_argument("--tol-mm", type=float, default=2.0)
    p.add_argument("--tol-deg", type=float, default=1.0)
    p.add_argument("--json", help="write the figures to this file")
    p.add_argument("--min-support", type=float, metavar="F",
                   help="ours' MatchOptions.min_support (default: the matcher's, 0.5)")
    p.add_argument("--workers", type=int, nargs="+", default=[1], metavar="N",
                   help="run ours once per N: 1 = one process, N > 1 = a pool of N worker processes (default 1)")
    p.add_argument("--baseline", metavar="CHECKOUT",
                   help="also time another checkout of lp (e.g. main's) on the same scenes, for ratios")
    p.add_argument("--adjust", action="store_true",
                   help="run lp's collinearity adjustment from each of ours' instances (slow: seconds per part)")
    args = p.parse_args(argv)
    import cv2

    cv2.setNumThreads(1)
    with threadpool_limits(limits=1):
        blas = ", ".join(f"{i.get('internal_api')} {i.get('num_threads')} thread(s)" for i in threadpool_info())
        print(f"BLAS: {blas}; OpenCV threads 1; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}; "
              f"{os.cpu_count()} cores (shared)")
        res = run(args.scenes, args.kinds, args.methods, args.tol_mm, args.tol_deg, first_seed=args.first_seed,
                  refine=collinearity_adjustment if args.adjust else None, options=_options(args),
                  workers=args.workers, baseline=args.baseline)
        for line in ADJUST_FAILURES:
            print(f"adjustment failed: {line}")
    if args.json:
        from lp.environment import environment

        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        res.update({"scenes_per_kind": args.scenes, "first_seed": args.first_seed, "tolerance": {"mm": args.tol_mm, "deg": args.tol_deg},
                    "blas": blas, "environment": environment()})
        path.write_text(json.dumps(res, indent=1, default=float))
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
