"""Monte-Carlo precision studies: re-simulate a scene's noise, re-adjust, compare the scatter of the
estimates with the σ the adjustment predicts.

For a Gaussian model with the correct a priori σ, the a priori covariance of a (locally linear)
least-squares estimate is the Cramér-Rao bound, so the empirical standard deviation over N trials
should match the predicted σ: their ratio follows sqrt(χ²(N−1)/(N−1)), whose 95 % band is reported.
"""
from __future__ import annotations

import base64
import html
import io
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy import stats

from lp.errors import LpError
from lp.kernels import present_function
from lp.observations import ControlPoints, CurvePoints, ImagedPoints, TiePoints
from lp.problem import Problem
from lp.solution import held_components

__all__ = [
    "run_montecarlo", "MonteCarloStudy", "scene_sigma_px", "summarize", "trial_job", "MonteCarloResult", "MonteCarloRow", "MonteCarloFailure", "ratio_band", "renoised",
]


@dataclass
class MonteCarloRow:
    """Statistics of one presented parameter over the converged trials."""

    name: str
    group: str
    unit: str
    true_value: float
    predicted_sigma: float
    empirical_std: float
    rmse: float
    bias: float
    ratio: float
    band: tuple
    #: the fixed tangent components this quantity also depends on (:func:`lp.solution.held_components`):
    #: its truth may be out of reach, so its bias and RMSE need not be small against its σ
    held: tuple = ()

    @property
    def inside(self) -> bool:
        """True when the ratio lies inside its 95 % band."""
        return self.band[0] <= self.ratio <= self.band[1]


@dataclass
class MonteCarloFailure:
    """A trial that gave no estimate: its index (its noise is that of :func:`lp.jobs.job_rng` with the
    study's root seed and this index) and why (the error, the solver's message when it did not
    converge, or the runner's record of a job that raised or timed out)."""

    trial: int
    message: str

    def __str__(self) -> str:
        return f"trial {self.trial}: {self.message}"


@dataclass
class MonteCarloResult:
    """All rows, the per-trial estimates (converged trials × parameters) and the trial bookkeeping:
    ``trials`` run with the root ``seed``, ``converged`` of them (their indices ``converged_trials``
    and a posteriori σ0's ``sigma0``, in trial order, one per row of ``estimates``), ``failures`` (one
    :class:`MonteCarloFailure` per other trial), and the cost: ``trial_seconds`` (each trial's own run
    time, in trial order; a worker's first includes its set-up), ``wall_seconds`` of the whole study
    and the number of ``workers``."""

    scene: str
    trials: int
    converged: int
    sigma_px: float
    rows: list
    estimates: np.ndarray
    failures: list
    converged_trials: list
    sigma0: np.ndarray
    seed: int | None = None
    trial_seconds: list = field(default_factory=list)
    wall_seconds: float | None = None
    workers: int = 1
    #: the slowest of the workers' first trials (s): a trial plus the worker's set-up
    first_trial_seconds: float | None = None

    @property
    def sigma0_mean(self) -> float:
        """Mean of the converged trials' σ0 (about 1 when the a priori σ is right)."""
        return float(np.mean(self.sigma0))

    def to_json(self, path=None) -> str:
        """The JSON text of one object (docs/report-json.md#other-json-outputs): ``scene``, ``trials``,
        ``seed`` (the root seed), ``converged``, ``failed`` (one {trial, message} per failed trial),
        ``sigma_px``, ``converged_trials`` and ``sigma0`` (per converged trial, in trial order),
        ``sigma0_mean``, ``rows`` (one {name, group, unit, true_value, predicted_sigma, empirical_std,
        rmse, bias, ratio, band, held} per parameter), ``timing`` ({workers, wall_s, trial_s_median,
        trial_s_first}: the study's wall time, the median trial and the slowest first trial of a worker,
        which carries its set-up) and ``environment`` (:func:`lp.environment.environment`); written to
        ``path`` when given."""
        from lp.environment import environment

        rows = [{"name": r.name, "group": r.group, "unit": r.unit, "true_value": r.true_value,
                 "predicted_sigma": r.predicted_sigma, "empirical_std": r.empirical_std, "rmse": r.rmse,
                 "bias": r.bias, "ratio": r.ratio, "band": list(r.band), "held": list(r.held)} for r in self.rows]
        data = {"scene": str(self.scene), "trials": self.trials, "converged": self.converged,
                "seed": self.seed,
                "failed": [{"trial": int(f.trial), "message": str(f.message)} for f in self.failures],
                "sigma_px": self.sigma_px, "converged_trials": [int(k) for k in self.converged_trials],
                "sigma0": [float(x) for x in self.sigma0], "sigma0_mean": self.sigma0_mean,
                "rows": rows, "timing": self.timing(), "environment": environment()}
        text = json.dumps(data, indent=2)
        if path is not None:
            Path(path).write_text(text + "\n")
        return text

    def timing(self) -> dict:
        """``{"workers", "wall_s", "trial_s_median", "trial_s_first"}`` (None where not measured)."""
        t = [x for x in self.trial_seconds if x is not None and np.isfinite(x)]
        return {"workers": self.workers, "wall_s": self.wall_seconds,
                "trial_s_median": float(np.median(t)) if t else None, "trial_s_first": self.first_trial_seconds}

    def to_text(self) -> str:
        """A terminal table of the rows."""
        lines = [f"Monte-Carlo: {self.scene}, {self.converged}/{self.trials} trials converged "
                 f"(mean σ0 {self.sigma0_mean:.4f}), σ = {self.sigma_px:g} px; ratio = empirical std / predicted σ, 95% band "
                 f"[{self.rows[0].band[0]:.3f}, {self.rows[0].band[1]:.3f}]" if self.rows else "no rows"]
        head = f"{'group':<22} {'name':<12} {'truth':>12} {'bias':>11} {'rmse':>10} {'emp std':>10} {'pred σ':>10} {'ratio':>6}"
        lines += [head, "-" * len(head)]
        for r in self.rows:
            flag = ("" if r.inside else "  *") + (f"  (held by fixed {', '.join(r.held)})" if r.held else "")
            lines.append(f"{r.group[:22]:<22} {r.name[:12]:<12} {r.true_value:>12.6g} {r.bias:>11.3g} "
                         f"{r.rmse:>10.3g} {r.empirical_std:>10.3g} {r.predicted_sigma:>10.3g} {r.ratio:>6.3f}{flag}")
        inside = sum(r.inside for r in self.rows)
        lines.append(f"{inside}/{len(self.rows)} ratios inside the 95% band (* outside)")
        for f in self.failures:
            lines.append(f"trial failed: {f}")
        return "\n".join(lines) + "\n"

    def to_html(self, path) -> None:
        """An HTML page: the table and, per parameter, the histogram of the estimates against the
        normal density the adjustment predicts (centred on the truth)."""
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.figure import Figure

        n = len(self.rows)
        cols = 4
        nrows = max(1, -(-n // cols))
        fig = Figure(figsize=(4 * cols, 2.8 * nrows))
        for k, r in enumerate(self.rows):
            ax = fig.add_subplot(nrows, cols, k + 1)
            x = self.estimates[:, k]
            ax.hist(x, bins=max(5, int(np.sqrt(len(x)))), density=True, color="#8fb3d9", edgecolor="white")
            s = r.predicted_sigma
            g = np.linspace(r.true_value - 4 * s, r.true_value + 4 * s, 200)
            ax.plot(g, stats.norm.pdf(g, r.true_value, s), color="#c0392b", lw=1.5)
            ax.set_title(f"{r.group} {r.name}\nratio {r.ratio:.2f}", fontsize=8)
            ax.tick_params(labelsize=6)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=90)
        img = base64.b64encode(buf.getvalue()).decode()
        red = ' style="color:#c0392b"'
        rows = "".join(
            f"<tr><td>{html.escape(r.group)}</td><td>{html.escape(r.name)}</td><td>{r.true_value:.6g}</td>"
            f"<td>{r.bias:.3g}</td><td>{r.rmse:.3g}</td><td>{r.empirical_std:.3g}</td>"
            f"<td>{r.predicted_sigma:.3g}</td><td{'' if r.inside else red}>{r.ratio:.3f}</td></tr>"
            for r in self.rows)
        page = f"""<!doctype html><html><head><meta charset="utf-8"><title>Monte-Carlo {html.escape(self.scene)}</title>
<style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}td,th{{padding:2px 8px;border-bottom:1px solid #ddd;text-align:right}}</style></head><body>
<h1>Monte-Carlo precision study</h1><p>{html.escape(self.scene)}: {self.converged}/{self.trials} trials converged, σ = {self.sigma_px:g} px.
ratio = empirical std / predicted σ (a priori, the Cramér-Rao bound); 95% band {self.rows[0].band if self.rows else ''}.</p>
<table><tr><th>group</th><th>name</th><th>truth</th><th>bias</th><th>RMSE</th><th>empirical std</th><th>predicted σ</th><th>ratio</th></tr>{rows}</table>
<h2>Estimates against the predicted normal</h2><img src="data:image/png;base64,{img}" alt="histograms"></body></html>"""
        Path(path).write_text(page)


def ratio_band(n_trials: int, level: float = 0.95) -> tuple:
    """Central ``level`` band of std/σ for ``n_trials`` normal samples: sqrt(χ²(n−1)/(n−1)) quantiles."""
    dof = n_trials - 1
    a = (1 - level) / 2
    return (float(np.sqrt(stats.chi2.ppf(a, dof) / dof)), float(np.sqrt(stats.chi2.ppf(1 - a, dof) / dof)))


class MonteCarloStudy:
    """The trial-independent part of a Monte-Carlo study, done once: the scene simulated without noise,
    the problem analysed (kernels built, parameters indexed), the presented quantities laid out.

    :meth:`trial` then does only what changes per trial: draw the noise, put it on the pixels
    (:meth:`lp.problem.AnalyzedProblem.set_pixels`), solve and take the estimates. A trial depends on
    its seed alone (not on the trials before it), so a runner may call trials in any order or in other
    processes, e.g. with seeds spawned by :class:`numpy.random.SeedSequence`; :func:`run_montecarlo`
    runs trial ``k`` with :func:`lp.jobs.job_seed` (seed, k) as a job and :meth:`summarize` turns the outcomes into a
    :class:`MonteCarloResult`.

    Raises :class:`lp.errors.LpError` (its subclass InputError for the scene file) when the scene has
    no ``[simulate]`` block, no truth, or a σ that is not positive.
    """

    def __init__(self, scene_path, sigma_px: float | None = None):
        from lp.scene import load_scene

        self.scene_path = scene_path
        base = load_scene(scene_path, {"sigma_px": 0.0})
        self.sigma = float(sigma_px) if sigma_px is not None else scene_sigma_px(scene_path)
        if not self.sigma > 0:
            raise LpError(f"{scene_path}: simulate.sigma_px must be positive for a Monte-Carlo study")
        self.truth = base.truth()
        if self.truth is None:
            raise LpError(f"{scene_path}: the scene has no true values to compare with")
        problem0 = base.problem()
        # one set of observations, weighted with the study's σ, whose pixels each trial replaces
        self.observations = [renoised(o, None, self.sigma) for o in problem0.observations]
        self.clean = [o.q.copy() for o in self.observations]
        self.problem = Problem(self.observations, problem0.priors, fixed=problem0.fixed, equal=problem0.equal)
        self.analyzed = None
        self.initial = base.initial_values()
        self.solver = base.solver
        self.layout = None
        self._present = {}

    def trial(self, seed, index: int = 0):
        """One trial with noise from ``numpy.random.default_rng(seed)`` (an int or a SeedSequence):
        ``(estimates, predicted σ, σ0)`` of the presented quantities (:attr:`layout` order), or a
        :class:`MonteCarloFailure` (with ``index`` as its trial) when the adjustment failed or did
        not converge."""
        rng = np.random.default_rng(seed)
        if self.analyzed is None:
            self.analyzed = self.problem.analyze()
        for obs, q0 in zip(self.observations, self.clean):
            self.analyzed.set_pixels(obs, q0 + rng.normal(0.0, self.sigma, size=q0.shape))
        try:
            sol = self.analyzed.solve(self.initial, self.solver)
        except LpError as exc:
            return MonteCarloFailure(index, str(exc))
        if not sol.converged:
            return MonteCarloFailure(index, sol.message)
        e, p = self.estimates(sol)
        return e, p, sol.sigma0

    def estimates(self, sol):
        """``(estimates, predicted σ)`` of the presented quantities (:attr:`layout` order, laid out at the
        first call) of a converged solution of this study's problem (or of one with the same variables)."""
        if self.layout is None:
            self.layout = _layout(sol, self.truth, self._present)
        return _estimates(sol, self.layout, self._present)

    def summarize(self, outcomes, trials: int | None = None, **extra) -> MonteCarloResult:
        """The :class:`MonteCarloResult` of trial outcomes (:meth:`trial`'s return values, trial
        ``k`` at position ``k``); ``extra`` sets its bookkeeping fields (seed, trial_seconds,
        wall_seconds, workers). Raises LpError when none converged."""
        return summarize(self.scene_path, self.sigma, self.layout, outcomes, trials, **extra)


def summarize(scene_path, sigma, layout, outcomes, trials: int | None = None, **extra) -> MonteCarloResult:
    """The :class:`MonteCarloResult` of trial outcomes (trial ``k`` at position ``k``: an
    ``(estimates, predicted σ, σ0)`` triple or a :class:`MonteCarloFailure`) with the presented
    quantities' ``layout`` of a study (:attr:`MonteCarloStudy.layout`). Raises LpError when none
    converged."""
    est, pred, failures, ok, sigma0 = [], [], [], [], []
    for k, out in enumerate(outcomes):
        if isinstance(out, MonteCarloFailure):
            failures.append(out)
            continue
        est.append(out[0])
        pred.append(out[1])
        sigma0.append(out[2])
        ok.append(k)
    if not est or layout is None:
        raise LpError(f"{scene_path}: no Monte-Carlo trial converged")
    est, pred = np.array(est), np.array(pred)
    n = len(est)
    band = ratio_band(n)
    rows = []
    for j, (var, k, name, unit, chart, tv, held) in enumerate(layout):
        err = est[:, j] - tv
        ps = float(np.sqrt(np.mean(pred[:, j] ** 2)))
        sd = float(est[:, j].std(ddof=1))
        rows.append(MonteCarloRow(name=name, group=var.label, unit=unit, true_value=float(tv), predicted_sigma=ps,
                                  empirical_std=sd, rmse=float(np.sqrt(np.mean(err ** 2))),
                                  bias=float(err.mean()), ratio=sd / ps if ps > 0 else float("nan"), band=band,
                                  held=held))
    return MonteCarloResult(scene=str(scene_path), trials=len(outcomes) if trials is None else trials,
                            converged=n, sigma_px=sigma, rows=rows, estimates=est, failures=failures,
                            converged_trials=ok, sigma0=np.array(sigma0), **extra)


def trial_job(index: int, job: tuple, study: "MonteCarloStudy"):
    """The job of one trial for :func:`lp.jobs.run_jobs`: ``job = (root_seed,)``, ``study`` the
    :class:`MonteCarloStudy` every job shares (built once by the caller and sent once to each worker;
    its problem is analysed, i.e. its kernels loaded, on a worker's first trial). The trial's noise is
    :func:`lp.jobs.job_seed` (root_seed, index). Returns ``(outcome, layout)``: the layout only from
    the call that laid it out (once per process), else None."""
    from lp.jobs import job_seed

    (root,) = job
    had_layout = study.layout is not None
    out = study.trial(job_seed(root, index), index)
    return out, (study.layout if not had_layout and study.layout is not None else None)


def scene_sigma_px(scene_path) -> float:
    """The ``simulate.sigma_px`` a scene file states (its default when absent), read without simulating.
    Raises InputError for a value that is not a number of pixels in the accepted range."""
    from lp.errors import InputError
    from lp.scene.model import SimulateOptions
    from lp.scene.observations import MAX_SIGMA_PX, MIN_SIGMA_PX
    from lp.scene.reading import read_document

    sim = read_document(Path(scene_path)).get("simulate")
    if not isinstance(sim, dict):
        raise InputError(scene_path, "simulate", "the scene has no [simulate] block to re-simulate")
    value = sim.get("sigma_px", SimulateOptions.sigma_px)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise InputError(scene_path, "simulate.sigma_px", f"must be a number of pixels, not {value!r}")
    if value != 0 and not MIN_SIGMA_PX <= value <= MAX_SIGMA_PX:
        raise InputError(scene_path, "simulate.sigma_px", f"is out of range ({value:g}); 0 or {MIN_SIGMA_PX:g} to "
                                                          f"{MAX_SIGMA_PX:g} px is accepted")
    return float(value)


def run_montecarlo(scene_path, trials: int, sigma_px: float | None = None, seed: int = 1000,
                   progress: bool = True, *, workers: int | None = 1, scheduler: str | None = None,
                   job_timeout: float | None = None, batch_size: int | None = None) -> MonteCarloResult:
    """Monte-Carlo study of ``scene_path`` (it must have a ``[simulate]`` block).

    The scene is simulated once without noise (same sample positions, so hidden-line removal and
    edge identification run once) and analysed once per process (:class:`MonteCarloStudy`); every
    trial ``k`` adds fresh Gaussian noise of σ = ``sigma_px`` (default: the scene's) drawn from
    :func:`lp.jobs.job_rng` (``seed``, k) (SeedSequence spawning), adjusts from the scene's initial
    values, and the scatter of every free presented parameter is compared with its predicted (a
    priori) σ. The trials are jobs of :func:`lp.jobs.run_jobs` (``workers``: 1 in this process,
    N a local Dask cluster, None one per core; ``scheduler`` an existing cluster; ``job_timeout``;
    ``batch_size`` trials per Dask task, default about 20 tasks per worker): the result does not
    depend on the number of workers. A trial whose job raised or timed out counts as failed. With
    ``progress`` a bar counts the trials on stderr, if stderr is a terminal (:func:`lp.progress.progress`).
    Raises LpError for fewer than 3 trials, a scene without simulation or truth, or when no trial
    converged.
    """
    import time

    from lp.jobs import default_workers, run_jobs, scheduler_address

    if trials < 3:
        raise LpError("a Monte-Carlo study needs at least 3 trials")
    sigma = float(sigma_px) if sigma_px is not None else scene_sigma_px(scene_path)
    if not sigma > 0:
        raise LpError(f"{scene_path}: simulate.sigma_px must be positive for a Monte-Carlo study")
    studies: list = []

    def build():  # once, here, while a local cluster starts; shipped to the workers
        studies.append(MonteCarloStudy(scene_path, sigma))
        return studies[0]

    remote = scheduler_address(scheduler) is not None
    n_workers = 1 if workers == 1 and not remote else (workers or default_workers())
    if batch_size is None:
        batch_size = max(1, trials // (20 * max(n_workers, 1)))
    t0 = time.perf_counter()
    results = run_jobs(trial_job, [(int(seed),)] * trials, workers=workers, scheduler=scheduler,
                       job_timeout=job_timeout, progress=progress, desc="Monte-Carlo", batch_size=batch_size,
                       shared=build)
    wall = time.perf_counter() - t0
    layout, outcomes = None, []
    for k, r in enumerate(results):
        if r.ok:
            out, lay = r.value
            layout = layout if layout is not None else lay
            outcomes.append(out)
        else:
            outcomes.append(MonteCarloFailure(k, f"{r.status}: {r.error}"))
    if layout is None and any(not isinstance(o, MonteCarloFailure) for o in outcomes):
        # every worker had laid the study out before (a long-lived cluster's workers): lay it out here
        # from the first converged trial
        from lp.jobs import job_seed

        k = next(i for i, o in enumerate(outcomes) if not isinstance(o, MonteCarloFailure))
        studies[0].trial(job_seed(int(seed), k), k)
        layout = studies[0].layout
    # each trial's own time; a worker's first (its lowest index) carries its set-up
    seconds = [r.seconds for r in results]
    first = {}
    for r in results:
        if r.worker not in first and np.isfinite(r.seconds):
            first[r.worker] = r.seconds
    return summarize(scene_path, sigma, layout, outcomes, trials, seed=int(seed), trial_seconds=seconds,
                     wall_seconds=wall, workers=n_workers if not remote else len(first),
                     first_trial_seconds=max(first.values()) if first else None)


def renoised(obs, rng, sigma):
    """A copy of an image observation batch (curve, imaged, control or tie points) with Gaussian noise
    of σ ``sigma`` px drawn from ``rng`` added to its (noise-free) pixels, weighted with that σ
    (``rng`` None: the pixels unchanged).
    Raises LpError for another observation type."""
    q = obs.q + (rng.normal(0.0, sigma, size=obs.q.shape) if rng is not None else 0.0)
    if isinstance(obs, CurvePoints):
        return CurvePoints(obs.view, obs.curve, q, sigma, label=obs.label)
    if isinstance(obs, ImagedPoints):
        return ImagedPoints(obs.view, obs.point, q, sigma, label=obs.label)
    if isinstance(obs, ControlPoints):
        return ControlPoints(obs.view, obs.p_world, q, sigma, label=obs.label)
    if isinstance(obs, TiePoints):
        return TiePoints(obs.views, obs.point_index, q, sigma, label=obs.label)
    raise LpError(f"cannot re-simulate observations of type {type(obs).__name__}")


def _present(cache, var, chart):
    """present_function(var, chart), built once per variable and chart of a study."""
    key = (var, repr(chart))
    f = cache.get(key)
    if f is None:
        f = cache[key] = present_function(var, chart)
    return f


def _layout(sol, truth, cache):
    """(var, index, name, unit, chart, true value, held components) of every free presented quantity with
    a truth."""
    out = []
    an = sol.analyzed
    for var in an.vars:
        if var not in truth:
            continue
        idx = an.full_index(var)
        free = an.free_col[idx] >= 0
        if not free.any():
            continue
        chart = var.chart(truth[var])
        names, units = var.present_names_for(chart)
        tv, J = _present(cache, var, chart)(truth[var])
        tv, J = np.asarray(tv).reshape(-1), np.asarray(J)
        for k, name in enumerate(names):
            if np.any((np.abs(J[k]) > 1e-15) & free):
                out.append((var, k, name, units[k], chart, float(tv[k]), held_components(var, J[k], free)))
    return out


def _estimates(sol, layout, functions):
    C = sol.covariance(scale_by_sigma0=False)
    by_label = {v.label: v for v in sol.analyzed.vars}  # (a problem of its own may have other variable keys)
    e, p = [], []
    done = {}
    for var0, k, name, unit, chart, tv, _ in layout:
        var = by_label[var0.label]
        if var not in done:
            val, J = _present(functions, var, chart)(sol.values[var])
            idx = sol.analyzed.full_index(var)
            J = np.asarray(J)
            done[var] = (np.asarray(val).reshape(-1), J @ C[np.ix_(idx, idx)] @ J.T)
        val, cov = done[var]
        e.append(val[k])
        p.append(np.sqrt(max(cov[k, k], 0.0)))
    return np.array(e), np.array(p)
