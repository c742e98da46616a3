"""Adjust many scene files at once (``lp batch``): one job per scene on :func:`lp.jobs.run_jobs`,
a JSON report per scene, and one summary table.

Each job loads its scene, solves it, writes ``<json_dir>/<stem>.json`` (the report of
``lp adjust --json``, docs/report-json.md) when a directory is given, and returns a
:class:`BatchRow` of the figures a reader scans first: converged, σ0, the χ² test, the largest
|err|/σ over the parameters whose truth the scene knows, the report's warnings. A scene that cannot
be loaded or solved is a row with its one-line error; the batch goes on.
"""
from __future__ import annotations

import glob as globmod
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

from lp.errors import InputError
from lp.jobs import run_jobs

__all__ = ["BatchRow", "BatchResult", "expand_scenes", "run_batch", "adjust_one", "write_summary"]

#: the scene file suffixes ``expand_scenes`` takes from a directory
SCENE_SUFFIXES = (".toml", ".yaml", ".yml")


@dataclass
class BatchRow:
    """One scene of a batch. ``status`` is ``"ok"`` (it was solved; ``converged`` says whether the
    adjustment converged), ``"error"`` (not loaded or not solved: ``error`` has the one line) or
    ``"timeout"``. ``worst_err_sigma`` is max |estimate − truth| / σ over the free parameters with a
    known truth (None without truth); ``chi2_passed`` the two-sided χ² test of σ0 at the report's α
    and ``chi2_verdict`` ``"pass"``, ``"low"`` (σ0 below its band: no warning, as in lp adjust) or
    ``"high"``;
    ``report`` the JSON file written (None when none was asked or the scene failed)."""

    scene: str
    status: str
    converged: bool | None = None
    iterations: int | None = None
    sigma0: float | None = None
    dof: int | None = None
    chi2_passed: bool | None = None
    chi2_verdict: str | None = None
    chi2_p_value: float | None = None
    worst_err_sigma: float | None = None
    n_warnings: int | None = None
    warnings: list = field(default_factory=list)
    report: str | None = None
    seconds: float | None = None
    error: str | None = None

    @property
    def trustworthy(self) -> bool:
        """Solved, converged and without warnings."""
        return self.status == "ok" and bool(self.converged) and not self.n_warnings


@dataclass
class BatchResult:
    """The rows of a batch in the order of its scenes, and their counts."""

    rows: list

    @property
    def counts(self) -> dict:
        """``{"scenes", "converged", "not_converged", "warnings", "error", "timeout"}``."""
        c = {"scenes": len(self.rows), "converged": 0, "not_converged": 0, "warnings": 0, "error": 0, "timeout": 0}
        for r in self.rows:
            if r.status != "ok":
                c[r.status] += 1
            elif not r.converged:
                c["not_converged"] += 1
            else:
                c["converged"] += 1
                c["warnings"] += bool(r.n_warnings)
        return c

    def to_dict(self) -> dict:
        """A JSON-serialisable dict: ``{"counts": ..., "scenes": [row, ...]}``."""
        return {"counts": self.counts, "scenes": [{k: _finite_or_none(v) for k, v in asdict(r).items()}
                                                  for r in self.rows]}

    def summary_text(self) -> str:
        """The summary table (one line per scene) and the counts, as text."""
        head = ["scene", "status", "conv", "iter", "σ0", "dof", "χ² test", "max|err|/σ", "warn", "s"]
        lines = []
        for r in self.rows:
            if r.status != "ok":
                lines.append([r.scene, r.status, "", "", "", "", "", "", "", _num(r.seconds, 1)])
                continue
            chi = "" if r.chi2_verdict is None else r.chi2_verdict if r.chi2_verdict == "pass" else \
                f"{r.chi2_verdict} (p {r.chi2_p_value:.2g})"
            lines.append([r.scene, "ok", "yes" if r.converged else "NO", str(r.iterations), _num(r.sigma0, 4),
                          str(r.dof), chi, _num(r.worst_err_sigma, 2), str(r.n_warnings), _num(r.seconds, 1)])
        widths = [max(len(h), *(len(row[i]) for row in lines)) if lines else len(h) for i, h in enumerate(head)]
        out = ["  ".join(h.ljust(w) for h, w in zip(head, widths))]
        out += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in lines]
        for r in self.rows:
            if r.error:  # the toolkit's errors name the file already
                named = Path(r.scene).name in r.error.split(": ", 1)[0]
                out.append(r.error if named else f"{r.scene}: {r.error}")
        c = self.counts
        out.append(f"{c['scenes']} scenes: {c['converged']} converged ({c['warnings']} with warnings), "
                   f"{c['not_converged']} not converged, {c['error']} failed, {c['timeout']} timed out")
        return "\n".join(out) + "\n"


def _finite_or_none(v):
    return None if isinstance(v, float) and not math.isfinite(v) else v


def _num(x, nd) -> str:
    return "" if x is None or not math.isfinite(x) else f"{x:.{nd}f}"


def expand_scenes(patterns) -> list:
    """The scene files named by ``patterns`` (paths, globs such as ``'scenes/*.toml'``, ``**``
    allowed, or directories, whose .toml/.yaml/.yml files are taken), in sorted order per pattern,
    each once. Raises :class:`lp.errors.InputError` for a pattern that matches no scene file."""
    out, seen = [], set()
    for pat in patterns:
        p = Path(pat)
        if p.is_dir():
            found = sorted(str(f) for f in p.iterdir() if f.suffix.lower() in SCENE_SUFFIXES and f.is_file())
        elif any(ch in str(pat) for ch in "*?["):
            found = sorted(f for f in globmod.glob(str(pat), recursive=True) if Path(f).is_file())
        else:
            found = [str(p)] if p.is_file() else []
        if not found:
            raise InputError(pat, None, "matches no scene file")
        for f in found:
            if f not in seen:
                seen.add(f)
                out.append(f)
    return out


def _report_names(paths) -> list:
    """A distinct JSON file name per scene: its stem, with the parent folders' names prefixed where
    two scenes share a stem."""
    stems = [Path(p).stem for p in paths]
    names = []
    for p, s in zip(paths, stems):
        if stems.count(s) > 1:
            s = "-".join(Path(p).with_suffix("").parts[-3:]).replace("..", "_")
        names.append(s + ".json")
    return names


def adjust_one(index: int, job: tuple) -> BatchRow:
    """The job of one scene: ``job = (scene_path, json_path or None, apriori)``. Loads and solves the
    scene, writes its JSON report, and returns its :class:`BatchRow`; an error of the toolkit or of
    reading a file becomes a row with status ``"error"`` (other exceptions propagate, and
    :func:`lp.jobs.run_jobs` records them)."""
    import time

    from lp.errors import LpError, one_line
    from lp.scene import load_scene

    path, json_path, apriori = job
    t0 = time.perf_counter()
    try:
        scene = load_scene(path)
        solution = scene.solve()
        report = scene.report(solution, scale_by_sigma0=False if apriori else None)
        if json_path is not None:
            n_res = scene.report_options.n_residuals
            Path(json_path).parent.mkdir(parents=True, exist_ok=True)
            report.to_json(json_path, n_residuals=n_res)
    except (LpError, OSError) as exc:
        return BatchRow(scene=str(path), status="error", error=one_line(str(exc)), seconds=time.perf_counter() - t0)
    test = report.chi2_test()
    verdict = None if not math.isfinite(test["lower"]) else "pass" if test["passed"] else \
        "low" if test["statistic"] < test["lower"] else "high"
    errs = [abs(p.error_over_sigma) for p in report.parameters
            if not p.fixed and p.error_over_sigma is not None and not p.held]
    warnings = [one_line(str(w.message)) for w in report.warnings] + [one_line(str(w)) for w in scene.warnings]
    return BatchRow(scene=str(path), status="ok", converged=bool(solution.converged), iterations=report.iterations,
                    sigma0=report.sigma0, dof=report.dof, chi2_passed=test.get("passed"), chi2_verdict=verdict,
                    chi2_p_value=test.get("p_value"), worst_err_sigma=max(errs) if errs else None,
                    n_warnings=len(warnings), warnings=warnings,
                    report=None if json_path is None else str(json_path), seconds=time.perf_counter() - t0)


def run_batch(scenes, json_dir=None, *, apriori: bool = False, workers: int | None = None,
              scheduler: str | None = None, job_timeout: float | None = None, progress: bool = True) -> BatchResult:
    """Adjust every scene of ``scenes`` (paths, already expanded: :func:`expand_scenes`) as one
    job each on :func:`lp.jobs.run_jobs` (``workers``, ``scheduler``, ``job_timeout`` as there) and
    write their JSON reports into ``json_dir`` (created) when given. Returns the
    :class:`BatchResult`; a job that failed outside the toolkit, timed out or lost its workers is a
    row with its status and error."""
    paths = [str(Path(s).resolve()) for s in scenes]
    shown = [str(s) for s in scenes]
    names = _report_names(shown)
    json_paths = [None] * len(paths) if json_dir is None else [str(Path(json_dir).resolve() / n) for n in names]
    jobs = [(p, j, bool(apriori)) for p, j in zip(paths, json_paths)]
    results = run_jobs(adjust_one, jobs, workers=workers, scheduler=scheduler, job_timeout=job_timeout,
                       progress=progress, desc="scenes")
    rows = []
    for r, s in zip(results, shown):
        if r.ok:
            row = r.value
            row.scene = s
        else:
            row = BatchRow(scene=s, status=r.status, error=r.error,
                           seconds=None if r.seconds != r.seconds else r.seconds)
        rows.append(row)
    return BatchResult(rows)


def write_summary(result: BatchResult, path) -> None:
    """Write ``result.to_dict()`` as JSON to ``path``."""
    Path(path).write_text(json.dumps(result.to_dict(), indent=2, allow_nan=False))
