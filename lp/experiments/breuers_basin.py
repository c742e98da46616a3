"""The convergence basin of the seed-000 adjustment (issue 18, item 4): start error against success
rate on the Table 3/4 setups of ``lp reproduce breuers`` (:mod:`lp.experiments.breuers`).

For each object, each start-error :class:`Level` and each trial: one noisy image (the segments of
:func:`lp.experiments.breuers.make_scene` with N(0, σ²) endpoint noise; the same image for every level
and every start provider of a trial, so the comparison is paired), the *reference* adjustment from the
truth, and the adjustment from the start each provider gives. A start provider is a function
``start_fn(scene, rng, level) -> ambient value`` of the polyhedron; two come with this module:

- :func:`perturbed_start`: the truth moved by the level's error (every dimension off by the level's
  fraction, up or down at random; the position by that fraction of the largest dimension in a random
  horizontal direction; the heading by the level's angle, left or right at random);
- :func:`noisy_true_vertices_start`: :func:`lp.vss.start.polyhedron_start` from the true vertices that
  the image shows (the ends of visible edge runs), each coordinate disturbed by N(0, (f·size)²/3) so
  the RMS vertex displacement is the level's fraction f of the object's size. It is a **stand-in for
  GR** that tests the vertices → start plumbing; it is not GR (GR's vertices come from the image);
- :func:`gr_start`: GR itself (:func:`lp.experiments.breuers.gr_reconstruct`) on the trial's noisy
  image, and the polyhedron fitted to its vertices. It needs the image (its attribute ``needs_image``:
  :func:`run_basin` then passes ``image=(edge_index, q, sigma)``) and does not depend on the level:
  :func:`run_gr_basin` runs it once per trial.

Every row also keeps each start's error (:func:`start_error`: the RMS distance of its vertices from the
true ones as a fraction of the object's largest dimension), so GR's start errors can be set against
the perturbed levels' (:func:`gr_comparison_table`).

**Success** of a trial: the adjustment from the provider's start converged and every vertex lies within
:data:`SUCCESS_SIGMAS` × σ_v of the reference solution's, σ_v the largest vertex standard deviation
(√trace of its 3 × 3 covariance) the adjustment predicts at the truth for this noise. Why: two starts in
the same basin end at the same minimum up to the solver's stopping tolerance (steps below 1e-3 σ in the
whitened residuals), orders of magnitude inside 3 σ_v, while another local minimum (a flipped heading,
a dimension traded for a position) is many σ_v away; and it measures the start against the best the
data allow, not against the truth, so the noise of the image does not count as a failure. A trial
whose reference does not converge is not counted (``references`` says how many did).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lp.errors import LpError
from lp.errors import ProblemError
from lp.experiments.breuers import (OBJECTS, fit, gr_reconstruct, make_scene, noisy_segments, truth_covariance,
                                    vertex_jacobian)
from lp.rotations import Rz, exp_so3
from lp.vss.start import polyhedron_start

__all__ = ["Level", "LEVELS", "GR_LEVEL", "SUCCESS_SIGMAS", "VARIANCE", "BasinRow", "perturbed_start",
           "noisy_true_vertices_start", "gr_start", "start_error", "visible_vertices", "vertex_sigma_max", "run_basin",
           "run_gr_basin", "markdown_table", "gr_comparison_table"]


@dataclass(frozen=True)
class Level:
    """A start error: ``size_fraction`` of the dimensions and of the largest dimension for the position,
    ``heading_deg`` for the heading (degrees)."""

    size_fraction: float
    heading_deg: float

    @property
    def label(self) -> str:
        """"f % / h°", the level as the tables show it."""
        return f"{100 * self.size_fraction:g} % / {self.heading_deg:g}°"


#: the start-error levels of the basin (size fraction, heading)
LEVELS = (Level(0.01, 2.0), Level(0.03, 5.0), Level(0.10, 15.0), Level(0.30, 30.0), Level(0.50, 60.0))
#: success: every vertex within this many σ_v of the reference (truth-start) solution
SUCCESS_SIGMAS = 3.0
#: the image noise variance (px²) of the basin runs (Tables 5-7's middle row)
VARIANCE = 1.0


def perturbed_start(scene, rng: np.random.Generator, level: Level) -> np.ndarray:
    """The truth with the level's error (module docstring): dimensions × (1 ± f), position moved by
    f × the largest dimension in a random direction (horizontal for the ground pose), heading ± the
    level's angle (for the free pose: a rotation by that angle about a random axis)."""
    poly, truth = scene.poly, scene.truth
    R, t, d = poly.split(truth)
    f = level.size_fraction
    d = d * (1.0 + f * rng.choice([-1.0, 1.0], size=d.size))
    size = float(np.max(poly.model.design))
    if poly.pose == "ground":
        a = rng.uniform(0.0, 2 * np.pi)
        t = t + f * size * np.array([np.cos(a), np.sin(a), 0.0])
        R = R @ Rz(np.radians(level.heading_deg) * rng.choice([-1.0, 1.0]))
    else:
        u = rng.normal(size=3)
        t = t + f * size * u / np.linalg.norm(u)
        w = rng.normal(size=3)
        R = R @ exp_so3(np.radians(level.heading_deg) * w / np.linalg.norm(w))
    return poly.value_from(R, t, d)


#: the level GR's rows carry (GR's start does not depend on a level)
GR_LEVEL = Level(0.0, 0.0)


def gr_start(scene, rng: np.random.Generator, level: Level, image=None) -> np.ndarray:
    """GR's start on the trial's noisy image ``image = (edge_index, q, sigma)``: the polyhedron fitted
    to the vertices GR derives (:func:`lp.experiments.breuers.gr_reconstruct`); ``rng`` and ``level`` are
    not used. Raises :class:`lp.errors.ProblemError` when GR gives no start (a contradiction, too few
    vertices), or without an image."""
    if image is None:
        raise ProblemError("gr_start needs the trial's image")
    e, q, sigma = image
    rec = gr_reconstruct(scene, e, q, sigma)
    if not rec.ok:
        raise ProblemError(rec.problem)
    return rec.start.value


gr_start.needs_image = True


def start_error(scene, value) -> float:
    """The error of a start: the RMS distance (over all vertices) of its vertices from the true ones,
    as a fraction of the object's largest design dimension."""
    d = np.linalg.norm(scene.poly.vertices(value) - scene.poly.vertices(scene.truth), axis=1)
    return float(np.sqrt(np.mean(d**2)) / np.max(scene.poly.model.design))


def visible_vertices(scene, tol: float = 1e-6) -> list:
    """The 0-based vertices at the ends of the visible edge runs of the scene's image (a vertex is
    seen when a visible run of one of its edges reaches it)."""
    out = set()
    for k, t0, t1, _, _ in scene.segments:
        a, b = scene.poly.model.edges[k]
        if t0 <= tol:
            out.add(a)
        if t1 >= 1.0 - tol:
            out.add(b)
    return sorted(out)


def noisy_true_vertices_start(scene, rng: np.random.Generator, level: Level) -> np.ndarray:
    """:func:`lp.vss.start.polyhedron_start` from the visible true vertices (:func:`visible_vertices`)
    with N(0, (f·size)²/3) noise per coordinate, f the level's size fraction (a stand-in for GR's
    vertices; module docstring). The heading of the level is not used."""
    V = scene.poly.vertices(scene.truth)
    size = float(np.max(scene.poly.model.design))
    s = level.size_fraction * size / np.sqrt(3.0)
    return polyhedron_start(scene.poly, {k + 1: V[k] + rng.normal(0.0, s, 3) for k in visible_vertices(scene)})


def vertex_sigma_max(scene, sigma: float) -> float:
    """The largest vertex standard deviation √trace(J_k C J_kᵀ) (mm) of the adjustment at the truth
    with image σ ``sigma`` (px)."""
    C = truth_covariance(scene, sigma)
    J = vertex_jacobian(scene.poly, scene.truth)
    return float(np.sqrt(np.einsum("kin,nm,kim->k", J, C, J)).max())


@dataclass
class BasinRow:
    """One object, level and start provider: ``trials`` run, ``references`` (truth-start fits that
    converged: the trials counted), ``converged`` and ``success`` (of those), ``no_start`` (the provider
    raised), ``wrong_minimum`` (converged elsewhere), ``tolerance_mm`` (SUCCESS_SIGMAS · σ_v) and the
    ``iterations`` of the successful runs."""

    object: str
    level: Level
    provider: str
    trials: int
    references: int = 0
    converged: int = 0
    success: int = 0
    no_start: int = 0
    raised: int = 0
    not_converged: int = 0
    wrong_minimum: int = 0
    tolerance_mm: float = 0.0
    iterations: list = field(default_factory=list)
    start_errors: list = field(default_factory=list)

    @property
    def success_rate(self) -> float:
        """success / references (NaN without references)."""
        return self.success / self.references if self.references else float("nan")

    def to_dict(self) -> dict:
        """The row as plain data."""
        return {"object": self.object, "size_fraction": self.level.size_fraction, "heading_deg": self.level.heading_deg,
                "provider": self.provider, "trials": self.trials, "references": self.references,
                "converged": self.converged, "success": self.success, "success_rate": self.success_rate,
                "no_start": self.no_start, "raised": self.raised, "not_converged": self.not_converged,
                "wrong_minimum": self.wrong_minimum, "tolerance_mm": self.tolerance_mm,
                "iterations_median": float(np.median(self.iterations)) if self.iterations else None,
                "start_error_median": float(np.median(self.start_errors)) if self.start_errors else None,
                "start_error_max": float(np.max(self.start_errors)) if self.start_errors else None}


def run_basin(start_fns: dict | None = None, objects=None, levels=LEVELS, trials: int = 20, variance: float = VARIANCE,
              seed: int = 1818, options=None, reference_options=None, success_sigmas: float = SUCCESS_SIGMAS) -> list:
    """Basin rows (:class:`BasinRow`) for every object × level × start provider (module docstring).

    ``start_fns``: {name: ``start_fn(scene, rng, level)``}, default ``{"perturbed": perturbed_start,
    "noisy true vertices": noisy_true_vertices_start}``; ``objects`` default all of Table 3, ``trials``
    per level, image noise ``variance`` (px²). The image of trial i of an object is drawn from
    ``(seed, object, i)`` alone (shared by levels and providers), the start of a provider from
    ``(seed, object, level, i, provider)``: any subset reproduces the same numbers. ``options``: the
    SolveOptions of the adjustments from the providers' starts, ``reference_options`` those of the
    reference (both default to :func:`lp.experiments.breuers.fit`'s); ``success_sigmas``: the success
    tolerance in σ_v (default :data:`SUCCESS_SIGMAS`)."""
    start_fns = start_fns or {"perturbed": perturbed_start, "noisy true vertices": noisy_true_vertices_start}
    objects = list(objects or OBJECTS)
    sigma = float(np.sqrt(variance))
    rows = []
    for obj in objects:
        oi = list(OBJECTS).index(obj)
        scene = make_scene(obj)
        tol = success_sigmas * vertex_sigma_max(scene, sigma)
        images, refs = [], []
        for i in range(trials):
            e, q = noisy_segments(scene.segments, sigma, np.random.default_rng([seed, oi, i]))
            images.append((e, q))
            try:
                ref = fit(scene, e, q, sigma, start=scene.truth, options=reference_options)
                refs.append(scene.poly.vertices(ref.values[scene.poly]) if ref.converged else None)
            except LpError:
                refs.append(None)
        for li, level in enumerate(levels):
            for pi, (name, start_fn) in enumerate(start_fns.items()):
                row = BasinRow(obj, level, name, trials, tolerance_mm=tol)
                for i, ((e, q), ref) in enumerate(zip(images, refs)):
                    if ref is None:
                        continue
                    row.references += 1
                    try:
                        srng = np.random.default_rng([seed, oi, li, i, pi])
                        if getattr(start_fn, "needs_image", False):
                            start = start_fn(scene, srng, level, image=(e, q, sigma))
                        else:
                            start = start_fn(scene, srng, level)
                    except LpError:
                        row.no_start += 1
                        continue
                    row.start_errors.append(start_error(scene, start))
                    try:
                        sol = fit(scene, e, q, sigma, start=start, options=options)
                    except LpError:
                        row.raised += 1
                        continue
                    if not sol.converged:
                        row.not_converged += 1
                        continue
                    row.converged += 1
                    dist = np.linalg.norm(scene.poly.vertices(sol.values[scene.poly]) - ref, axis=1).max()
                    if dist <= tol:
                        row.success += 1
                        row.iterations.append(sol.iterations)
                    else:
                        row.wrong_minimum += 1
                rows.append(row)
    return rows


def markdown_table(rows: list) -> str:
    """The basin as a markdown table: one line per object and level, one success column per start
    provider (successes / counted trials, and the rate)."""
    providers = list(dict.fromkeys(r.provider for r in rows))
    keyed = {(r.object, r.level, r.provider): r for r in rows}
    lines = ["| object | start error (size / heading) | tolerance [mm] | "
             + " | ".join(f"{p}: success" for p in providers) + " |",
             "| --- | --- | ---: |" + " ---: |" * len(providers)]
    for obj, level in dict.fromkeys((r.object, r.level) for r in rows):
        cells = []
        for p in providers:
            r = keyed.get((obj, level, p))
            cells.append("–" if r is None else f"{r.success}/{r.references} ({100 * r.success_rate:.0f} %)"
                         if r.references else "–")
        tol = next(r.tolerance_mm for r in rows if r.object == obj)
        lines.append(f"| {obj} | {level.label} | {tol:.1f} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def run_gr_basin(objects=None, trials: int = 20, variance: float = VARIANCE, seed: int = 1818, options=None,
                 reference_options=None, success_sigmas: float = SUCCESS_SIGMAS) -> list:
    """GR's start (:func:`gr_start`) on the images of :func:`run_basin` (same ``seed``, ``trials``,
    ``variance``: trial i sees the same image): one :class:`BasinRow` per object, at :data:`GR_LEVEL`."""
    return run_basin({"GR": gr_start}, objects, (GR_LEVEL,), trials, variance, seed, options, reference_options,
                     success_sigmas)


def gr_comparison_table(perturbed_rows: list, gr_rows: list) -> str:
    """Markdown: per object, the perturbed starts' error (median of :func:`start_error`, % of the size)
    and success at each level, then GR's start error (median and max) and success — the basin with and
    without GR."""
    lines = ["| object | start | start error, median (max) [% of size] | success |", "| --- | --- | ---: | ---: |"]
    for obj in dict.fromkeys(r.object for r in perturbed_rows + gr_rows):
        for r in [x for x in perturbed_rows if x.object == obj] + [x for x in gr_rows if x.object == obj]:
            name = "GR" if r.level == GR_LEVEL else f"{r.provider} {r.level.label}"
            err = (f"{100 * np.median(r.start_errors):.1f} ({100 * np.max(r.start_errors):.1f})" if r.start_errors
                   else "–")
            ok = f"{r.success}/{r.references} ({100 * r.success_rate:.0f} %)" if r.references else "–"
            lines.append(f"| {obj} | {name} | {err} | {ok} |")
    return "\n".join(lines) + "\n"
