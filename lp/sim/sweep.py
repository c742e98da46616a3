"""Accuracy sweeps of ``lp measure`` over seeds (``lp sweep``): one rendered case of
:data:`lp.sim.cases.CASES` measured with every seed of a range, one job per seed on
:func:`lp.jobs.run_jobs`.

Per seed: whether the measuring loop ended stable, σ0, the number of free parameters and the worst
z = (estimate − truth) / σ (a posteriori σ); a seed in which a leaf ends held whole because all its
points were rejected counts as a miss (worst |z| = inf: it was in the adjustment but is not
measured). Over the seeds: the share with every parameter within 3 σ, the stable share, the range of
σ0 and each parameter's mean and sd of z. The case's scene (CAD part, cameras) is built once per
worker process (:func:`lp.sim.cases.scene_of` keeps it); each seed renders its own images (the
seed draws the image noise, clutter and start).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lp.jobs import run_jobs

__all__ = ["SweepRow", "SweepResult", "run_sweep", "sweep_seed", "MISS_BOUND"]

#: |z| below which a parameter counts as measured within its σ
MISS_BOUND = 3.0


@dataclass
class SweepRow:
    """One seed. ``status`` ``"ok"`` (measured), ``"error"`` (the measurement raised: ``error``) or
    ``"timeout"``; ``z`` maps ``leaf.param`` to its z; ``worst`` is the key of the largest |z| and
    ``worst_abs_z`` its |z| (inf for a miss, see :attr:`dropped`); ``dropped`` the leaves held whole
    because all their points were rejected."""

    seed: int
    status: str
    stable: bool | None = None
    sigma0: float | None = None
    z: dict = field(default_factory=dict)
    worst: str | None = None
    worst_abs_z: float | None = None
    dropped: list = field(default_factory=list)
    error: str | None = None
    seconds: float | None = None

    def line(self, show=()) -> str:
        """The row as one line of text (with the z of the parameters in ``show``)."""
        if self.status != "ok":
            return f"seed {self.seed}: {self.status}: {self.error}"
        text = (f"seed {self.seed}: {'stable' if self.stable else 'not stable'}, σ0 {self.sigma0:.3f}, "
                f"{len(self.z)} free, worst {self.worst} {self.z[self.worst]:+.2f} σ" if self.worst else
                f"seed {self.seed}: {'stable' if self.stable else 'not stable'}, σ0 {self.sigma0:.3f}, no free parameter")
        text += "".join(f", {name} NOT MEASURED (all its points rejected)" for name in self.dropped)
        text += "".join(f", {key} {self.z[key]:+.2f}" if key in self.z else f", {key} held" for key in show)
        return text


@dataclass
class SweepResult:
    """The rows of a sweep of ``case`` in seed order."""

    case: str
    rows: list

    @property
    def counts(self) -> dict:
        """``{"seeds", "within", "stable", "error", "timeout"}``: seeds with every parameter within
        :data:`MISS_BOUND` σ (and no dropped leaf), stable ones, failed ones."""
        ok = [r for r in self.rows if r.status == "ok"]
        return {"seeds": len(self.rows), "within": sum(r.worst_abs_z is not None and r.worst_abs_z < MISS_BOUND
                                                      for r in ok),
                "stable": sum(bool(r.stable) for r in ok), "error": sum(r.status == "error" for r in self.rows),
                "timeout": sum(r.status == "timeout" for r in self.rows)}

    def z_stats(self) -> dict:
        """``{"leaf.param": (mean z, sd z, n)}`` over the measured seeds (sd nan for one seed)."""
        zs: dict = {}
        for r in self.rows:
            for k, v in r.z.items():
                zs.setdefault(k, []).append(v)
        return {k: (float(np.mean(v)), float(np.std(v, ddof=1)) if len(v) > 1 else math.nan, len(v))
                for k, v in zs.items()}

    def summary_text(self, show=()) -> str:
        """One line per seed, then the sweep's summary (the lines of the former
        benchmarks/measure_seed_sweep.py)."""
        lines = [r.line(show) for r in self.rows]
        c = self.counts
        worst = [r.worst_abs_z if r.status == "ok" and r.worst_abs_z is not None else math.inf for r in self.rows]
        s0 = [r.sigma0 for r in self.rows if r.status == "ok"]
        seeds = [r.seed for r in self.rows]
        span = f"seeds {min(seeds)}-{max(seeds)}" if seeds else "no seeds"
        lines.append(f"{self.case}: {span}: all within {MISS_BOUND:g} σ in {c['within']}/{c['seeds']}, "
                     f"stable {c['stable']}/{c['seeds']}, worst |z| {_f(min(worst, default=math.nan), 1)}-"
                     f"{_f(max(worst, default=math.nan), 1)}, σ0 {_f(min(s0, default=math.nan), 2)}-"
                     f"{_f(max(s0, default=math.nan), 2)}"
                     + (f", {c['error']} failed" if c["error"] else "") + (f", {c['timeout']} timed out" if c["timeout"] else ""))
        stats = self.z_stats()
        if stats:
            lines.append("z over the seeds (mean, sd): " + ", ".join(f"{k} {m:+.2f} {s:.2f}" for k, (m, s, _) in stats.items()))
        return "\n".join(lines) + "\n"

    def to_dict(self) -> dict:
        """A JSON-serialisable dict: case, counts, z statistics and the rows (non-finite numbers as None)."""
        def clean(v):
            if isinstance(v, float) and not math.isfinite(v):
                return None
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            if isinstance(v, (list, tuple)):
                return [clean(x) for x in v]
            return v
        rows = [clean(dict(r.__dict__)) for r in self.rows]
        return {"case": self.case, "counts": self.counts,
                "z": {k: clean({"mean": m, "sd": s, "n": n}) for k, (m, s, n) in self.z_stats().items()},
                "seeds": rows}


def _f(x, nd) -> str:
    return f"{x:.{nd}f}" if math.isfinite(x) else ("inf" if x == math.inf else "nan")


def sweep_seed(index: int, job: tuple) -> SweepRow:
    """The job of one seed: ``job = (case, seed, options, known_photometry)`` with ``options`` the
    :class:`lp.image.measure.MeasureOptions` overrides. Renders and measures the case
    (:func:`lp.sim.cases.run_case`) and returns its :class:`SweepRow`; a failed measurement is a
    row with status ``"error"``."""
    import time

    from lp.errors import one_line
    from lp.sim import cases

    case, seed, options, known = job
    scene, blur, noise, clutter, _ = cases.CASES[case]
    t0 = time.perf_counter()
    synthesize = True
    if known:
        from lp.image.synthesis import rendered_synthesizer

        synthesize = rendered_synthesizer(cases.scene_of(scene)[0], blur)
    try:
        res, truth = cases.run_case(cases.scene_of(scene), blur, noise, clutter, seed, synthesize=synthesize,
                                    **options)
    except Exception as exc:  # a failed measurement is a result of the sweep, not its end
        return SweepRow(seed=seed, status="error", error=one_line(str(exc) or type(exc).__name__),
                        seconds=time.perf_counter() - t0)
    z = {k: float(v) for k, v in cases.z_scores(res, truth).items()}
    dropped = sorted({v.name for v, _, why in res.held if why.startswith("its points were all rejected")
                      and {c for u, c, _ in res.held if u is v} == set(v.tangent_names)})
    worst = max(z, key=lambda k: abs(z[k])) if z else None
    worst_abs = math.inf if dropped else (abs(z[worst]) if worst else None)
    return SweepRow(seed=seed, status="ok", stable=bool(res.stable), sigma0=float(res.solution.sigma0), z=z,
                    worst=worst, worst_abs_z=worst_abs, dropped=dropped, seconds=time.perf_counter() - t0)


def run_sweep(case: str, seeds, options: dict | None = None, known_photometry: bool = False, *,
              workers: int | None = None, scheduler: str | None = None, job_timeout: float | None = None,
              progress: bool = True) -> SweepResult:
    """Measure ``case`` (a key of :data:`lp.sim.cases.CASES`) with every seed of ``seeds``, one job
    each (``workers``, ``scheduler``, ``job_timeout`` as in :func:`lp.jobs.run_jobs`); ``options``
    override MeasureOptions fields for every seed; ``known_photometry`` corrects by synthesis with
    the renderer's own photometry and blur instead of the fitted one. Raises
    :class:`lp.errors.InputError` for an unknown case."""
    from lp.errors import InputError
    from lp.sim import cases

    if case not in cases.CASES:
        raise InputError(None, "CASE", f"unknown case {case!r}; cases: {', '.join(sorted(cases.CASES))}")
    seeds = [int(s) for s in seeds]
    jobs = [(case, s, dict(options or {}), bool(known_photometry)) for s in seeds]
    results = run_jobs(sweep_seed, jobs, workers=workers, scheduler=scheduler, job_timeout=job_timeout,
                       progress=progress, desc=case)
    rows = [r.value if r.ok else SweepRow(seed=s, status=r.status, error=r.error) for r, s in zip(results, seeds)]
    return SweepResult(case, rows)
