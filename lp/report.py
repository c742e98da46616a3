"""Precision report of an adjustment, in the style of lmfit's fit report.

The solver fills a :class:`Report` with plain numpy data; this module derives the statistics a
photogrammetrist reads (global χ² test of the variance factor, 95 % intervals, strong correlations,
Baarda's standardized residuals) and renders them three ways:

* :meth:`Report.to_text` — a terminal report, readable at 100 columns (``str(report)`` is the same);
* :meth:`Report.to_dict` / :meth:`Report.to_json` — a JSON document described in
  ``docs/report-json.md`` (``schema_version`` 2, no NaN: non-finite numbers become ``null``);
* :meth:`Report.to_html` — one self-contained HTML file with the tables and embedded PNG figures
  (residual vectors on each image, histogram of standardized residuals, correlation heat map,
  convergence).

Units follow ``docs/conventions.md``: image quantities in pixels (u right, v down, origin at the
centre of the top-left pixel), angles in reports in degrees (the solver converts before building
the report; the row's ``unit`` says which).

σ0 choice: ``Report.sigma0`` is the a posteriori σ0 = sqrt(vᵀPv / dof), the ratio of the a posteriori
to the a priori standard deviation of unit weight. When ``sigma0_scaled`` is True the σ's in
``parameters`` are a priori σ × σ0 and 95 % intervals use Student's t with ``dof`` degrees of
freedom; when it is False they are the a priori σ's and intervals use the normal quantile 1.96.
"""
from __future__ import annotations

import base64
import html
import io
import json
import math
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lp.distributions import chi2_ppf, chi2_sf, norm_pdf, norm_ppf, t_ppf

__all__ = [
    "ParameterRow",
    "ImageRow",
    "IterationRow",
    "Report",
    "SCHEMA_VERSION",
    "BAARDA_ALPHA0",
    "REDUNDANCY_FLOOR",
    "TEXT_WIDTH",
]

#: Version of the JSON layout written by :meth:`Report.to_dict` (2: a curve point has one tested
#: component, along its curve's image normal).
SCHEMA_VERSION = 2
#: Significance level of Baarda's data snooping (per standardized residual, two-sided): 0.1 %,
#: critical value |w| > 3.29. Used only to flag residuals in the renderers.
BAARDA_ALPHA0 = 0.001
#: A residual component whose redundancy number is at most this gets no w: the other observations
#: barely check it (its residual is at most 10 % of its error), and w = e / √r would divide by ~0.
REDUNDANCY_FLOOR = 0.01
#: Target width of the text report.
TEXT_WIDTH = 100


# --------------------------------------------------------------------------------------------
# rows
# --------------------------------------------------------------------------------------------
@dataclass
class ParameterRow:
    """One adjusted (or fixed) parameter.

    ``sigma`` is the standard deviation reported for the parameter: a posteriori (a priori × σ0)
    when the owning report has ``sigma0_scaled`` True, otherwise the a priori one; ``None`` when
    the parameter is fixed. ``true_value`` is known in simulations only. ``held`` names the fixed
    tangent components of its variable that this presented quantity also depends on (a box's κ when
    its ``rot_z`` is fixed; :func:`lp.solution.held_components`): its σ then covers only the free
    components, and it has no err/σ.
    """

    name: str
    group: str
    value: float
    sigma: float | None
    unit: str = ""
    fixed: bool = False
    true_value: float | None = None
    held: tuple = ()

    @property
    def label(self) -> str:
        """``"group name"``, the label used in correlation listings (e.g. ``"circle 'rim' radius"``)."""
        return f"{self.group} {self.name}".strip()

    @property
    def error(self) -> float | None:
        """``value − true_value`` when the truth is known, else ``None``."""
        if self.true_value is None:
            return None
        return float(self.value) - float(self.true_value)

    @property
    def error_over_sigma(self) -> float | None:
        """``(value − true_value) / sigma`` when the truth and a positive finite σ are known, else ``None``.

        In a simulation with correct σ's this is a draw of a standard normal (Student t when
        ``sigma0_scaled``). ``None`` too for a held quantity (its error includes the held components').
        """
        err = self.error
        if err is None or self.fixed or self.held or self.sigma is None:
            return None
        s = float(self.sigma)
        if not math.isfinite(s) or s <= 0.0 or not math.isfinite(err):
            return None
        return err / s


@dataclass
class ImageRow:
    """One image: its name, number of 2D observations ``n``, RMS residual (px) and optional size (px)."""

    name: str
    n: int
    rms_px: float
    width: int | None = None
    height: int | None = None


@dataclass
class IterationRow:
    """One iteration of the solver: cost vᵀPv after the step, step norm, damping (λ), accepted or not;
    or a re-association (``reassociated`` > 0: that many curve points took a t on another part of their
    curve, and ``cost`` is the cost after it)."""

    iteration: int
    cost: float
    step_norm: float
    damping: float
    accepted: bool = True
    reassociated: int = 0


# --------------------------------------------------------------------------------------------
# formatting helpers
# --------------------------------------------------------------------------------------------
def _finite(x) -> bool:
    try:
        return x is not None and math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def _fmt_g(x, sig: int = 6) -> str:
    """``%.{sig}g`` with ``nan``/``inf`` spelled out and ``None`` as an empty string."""
    if x is None:
        return ""
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{sig}g}"


def _sigma_digits(s: float) -> int:
    """Significant digits shown for a σ: 3 when its leading digit is 1, else 2."""
    if not _finite(s) or s == 0:
        return 2
    mant = abs(s) / 10.0 ** math.floor(math.log10(abs(s)))
    return 3 if mant < 2.0 - 1e-12 else 2


def _fmt_sigma(s) -> str:
    """σ with 2–3 significant digits."""
    if s is None:
        return "(fixed)"
    if not _finite(s):
        return _fmt_g(s)
    if s == 0:
        return "0"
    s = float(s)
    txt = f"{s:.{_sigma_digits(s)}g}"
    if "e+" in txt and abs(s) < 1e9:  # 1234 -> "1230" rather than "1.23e+03"
        txt = f"{float(txt):.0f}"
    return txt


def _sigma_last_exp(s: float) -> int:
    """Decimal exponent of the last digit of σ as :func:`_fmt_sigma` shows it (−4 for "0.0019")."""
    txt = _fmt_sigma(s)
    if "e" in txt or "." not in txt:
        return math.floor(math.log10(abs(s))) - (_sigma_digits(s) - 1)
    return -len(txt.split(".")[1])


def _value_digits(value, sigma) -> int:
    """Significant digits for a value so that the last shown digit matches σ's last digit (6..15)."""
    if not _finite(value) or float(value) == 0:
        return 6
    if not _finite(sigma) or float(sigma) <= 0:
        return int(min(15, max(6, math.floor(math.log10(abs(float(value)))) + 1)))
    last = _sigma_last_exp(float(sigma))
    top = math.floor(math.log10(abs(float(value))))
    return int(min(15, max(6, top - last + 1, top + 1)))


def _value_formatter(value, sigma):
    """A formatter for a value and the numbers shown beside it (interval bounds, truth).

    The value gets ``%.{n}g`` with ``n`` from :func:`_value_digits` (at least 6 significant
    digits, enough to reach σ's last digit); when that is plain positional notation all numbers
    are then written with the same number of decimals (at least down to σ's last digit), so an
    interval lines up with its value.
    """
    n = _value_digits(value, sigma)
    if not _finite(value):
        return lambda x: _fmt_g(x, n)
    txt = f"{float(value):.{n}g}"
    if "e" in txt or "E" in txt:
        return lambda x: _fmt_g(x, n)
    dec = len(txt.split(".")[1]) if "." in txt else 0
    if _finite(sigma) and float(sigma) > 0:
        dec = max(dec, -_sigma_last_exp(float(sigma)))
    dec = min(max(dec, 0), 15)
    return lambda x: "" if x is None else (f"{float(x):.{dec}f}" if _finite(x) else _fmt_g(x))


def _fmt_signed(x, fmt: str = "+.2f") -> str:
    if x is None:
        return ""
    if not _finite(x):
        return _fmt_g(x)
    return format(float(x), fmt)


def _truncate(s: str, width: int) -> str:
    s = str(s)
    return s if len(s) <= width else s[: max(0, width - 1)] + "…"


def _text_table(headers: list[str], rows: list[list[str]], align: str, indent: int = 4) -> list[str]:
    """Fixed-width table; ``align`` has one ``<`` or ``>`` per column."""
    ncol = len(headers)
    widths = [len(h) for h in headers]
    for r in rows:
        for j in range(ncol):
            widths[j] = max(widths[j], len(r[j]))
    pad = " " * indent

    def line(cells):
        out = []
        for j, c in enumerate(cells):
            out.append(c.ljust(widths[j]) if align[j] == "<" else c.rjust(widths[j]))
        return (pad + "  ".join(out)).rstrip()

    lines = [line(headers), pad + "  ".join("-" * w for w in widths)]
    lines.extend(line(r) for r in rows)
    return lines


def _jsonable(obj: Any) -> Any:
    """Recursively convert numpy scalars/arrays to Python, non-finite floats to ``None``."""
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return x if math.isfinite(x) else None
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.str_):
        return str(obj)
    return str(obj)


# --------------------------------------------------------------------------------------------
# the report
# --------------------------------------------------------------------------------------------
@dataclass(eq=False, repr=False)
class Report:
    """Precision report of one adjustment (see the module docstring and ``docs/report-json.md``).

    Built by the solver from plain numpy data. Per-observation arrays have one row per 2D image
    observation (``M`` rows) and two columns (u, v) where applicable. ``correlation`` holds the
    correlations of the free parameters, in the order they appear in ``parameters`` with the
    fixed rows skipped. The constructor validates shapes and raises ``ValueError`` on mismatch.
    """

    #: True when the solver met its stopping criterion
    converged: bool
    #: number of iterations taken
    iterations: int
    #: the solver's one-line account of how it stopped
    message: str
    #: a posteriori σ0 = sqrt(vᵀPv / dof) (NaN when dof = 0)
    sigma0: float
    #: redundancy: equations (2 per image observation, plus priors) − free parameters + constraints
    dof: int
    #: vᵀPv, the weighted sum of squared residuals at the solution
    cost: float
    #: True: the σ's of ``parameters`` are a priori σ × σ0 (intervals with Student's t); False: a priori
    sigma0_scaled: bool
    #: every parameter, adjusted or fixed, in the solver's order (angles in degrees)
    parameters: list[ParameterRow]
    #: (F, F) correlations of the F free parameters, in their order in ``parameters``
    correlation: np.ndarray
    #: one row per image (view)
    images: list[ImageRow]
    #: one row per iteration
    iteration_log: list[IterationRow]
    #: (M,) int: index into ``images`` of each of the M image observations
    obs_image: np.ndarray
    #: (M,) str: the observation's kind ("curve point", "control point", "tie point", ...)
    obs_kind: np.ndarray
    #: (M,) str: what was observed, e.g. "line 'edge1' #17"
    obs_label: np.ndarray
    #: (M, 2) observed pixels (px)
    q_obs: np.ndarray
    #: (M, 2) residuals predicted − observed (px)
    residual_px: np.ndarray
    #: (M, 2) redundancy numbers in [0, 1] of the tested components: (r_u, r_v), or (r_n, NaN) for an
    #: observation tested along its ``normal`` (a curve point)
    redundancy: np.ndarray
    #: (M, 2) standardized residuals (Baarda's w, with the a priori σ) of the same components; NaN
    #: where the redundancy is at most :data:`REDUNDANCY_FLOOR` (not tested)
    w_test: np.ndarray
    #: (M,) a priori σ of each observation's test (px): along the normal for a curve point, an
    #: isotropic equivalent otherwise
    sigma_px: np.ndarray
    #: one ``{"label", "residual", "sigma", "w_test"}`` per prior (residual in the prior quantity's unit)
    prior_rows: list[dict] = field(default_factory=list)
    #: one sentence per undetermined direction (empty when the problem is determined)
    undetermined: list[str] = field(default_factory=list)
    #: significance level of the two-sided χ² test of σ0
    alpha: float = 0.05
    #: observations rejected by robust estimation / data snooping: {"label", "w", "reason"}
    rejected: list[dict] = field(default_factory=list)
    #: (M, 2) unit image normal (px) of each observation with one tested component (a curve point:
    #: after its t is eliminated its residual lies across the curve); NaN rows for the observations
    #: tested in u and v. None: every observation is tested in u and v.
    normal: np.ndarray | None = None
    #: why the result is not to be trusted (a false minimum, a weakly determined parameter): objects with
    #: ``code``, ``message`` and ``parameter`` (:class:`lp.diagnostics.Diagnostic`); empty when none
    warnings: list = field(default_factory=list)

    # ---------------------------------------------------------------- validation
    def __post_init__(self):
        self.parameters = list(self.parameters)
        self.images = list(self.images)
        self.iteration_log = list(self.iteration_log)
        self.prior_rows = [dict(r) for r in (self.prior_rows or [])]
        self.warnings = list(self.warnings or [])
        self.undetermined = [str(s) for s in (self.undetermined or [])]
        self.dof = int(self.dof)
        self.iterations = int(self.iterations)

        n_free = len(self.free_parameters)
        if self.correlation is None:
            c = np.full((n_free, n_free), np.nan)
            np.fill_diagonal(c, 1.0)
            self.correlation = c
        self.correlation = np.asarray(self.correlation, dtype=float)
        if n_free == 0 and self.correlation.size == 0:
            self.correlation = self.correlation.reshape(0, 0)
        if self.correlation.shape != (n_free, n_free):
            raise ValueError(
                f"Report: correlation has shape {self.correlation.shape}, expected "
                f"({n_free}, {n_free}) for the {n_free} free parameters"
            )

        self.obs_image = np.asarray(self.obs_image, dtype=int).reshape(-1)
        m = self.obs_image.shape[0]
        self.obs_kind = np.asarray(self.obs_kind).astype(str).reshape(-1)
        self.obs_label = np.asarray(self.obs_label).astype(str).reshape(-1)
        if self.normal is None:
            self.normal = np.full((m, 2), np.nan)
        for name in ("q_obs", "residual_px", "redundancy", "w_test", "normal"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.size == 0 and m == 0:
                a = a.reshape(0, 2)
            if a.shape != (m, 2):
                raise ValueError(f"Report: {name} has shape {a.shape}, expected ({m}, 2)")
            setattr(self, name, a)
        self.sigma_px = np.asarray(self.sigma_px, dtype=float).reshape(-1)
        for name in ("obs_kind", "obs_label", "sigma_px"):
            if getattr(self, name).shape != (m,):
                raise ValueError(
                    f"Report: {name} has shape {getattr(self, name).shape}, expected ({m},)"
                )
        if m and (self.obs_image.min() < 0 or self.obs_image.max() >= len(self.images)):
            raise ValueError(
                f"Report: obs_image indices must lie in [0, {len(self.images)}) (one per ImageRow)"
            )

    def __repr__(self) -> str:
        return (
            f"<Report converged={self.converged} iterations={self.iterations} "
            f"sigma0={_fmt_g(self.sigma0, 4)} dof={self.dof} parameters={len(self.parameters)} "
            f"observations={self.n_observations} images={len(self.images)}>"
        )

    def __str__(self) -> str:
        """The text report, same as :meth:`to_text`."""
        return self.to_text()

    # ---------------------------------------------------------------- basic derived data
    @property
    def n_observations(self) -> int:
        """Number ``M`` of 2D image observations."""
        return int(self.obs_image.shape[0])

    @property
    def one_component(self) -> np.ndarray:
        """(M,) bool: the observation is tested along its ``normal`` alone (a curve point)."""
        return np.all(np.isfinite(self.normal), axis=1)

    @property
    def residual_n(self) -> np.ndarray:
        """(M,) px: the residual along ``normal`` (normal · residual_px); NaN for two-component rows."""
        return np.einsum("ni,ni->n", self.normal, self.residual_px)

    @property
    def n_tests(self) -> int:
        """Number of tested components: one per curve point, two per control or tie point."""
        return int(np.sum(~self.one_component) * 2 + np.sum(self.one_component))

    def untested(self) -> np.ndarray:
        """(M, 2) bool: components that have a redundancy number at most :data:`REDUNDANCY_FLOOR`
        and therefore no w (rejected rows, which carry their prediction test, are not among them)."""
        r = self.redundancy
        with np.errstate(invalid="ignore"):
            return np.isfinite(r) & (r <= REDUNDANCY_FLOOR) & ~np.isfinite(self.w_test)

    def _untested_sentence(self) -> str:
        """One sentence on the components without w, or "" when every component is tested."""
        k = int(self.untested().sum())
        if not k:
            return ""
        return (f"{k} residual component{'' if k == 1 else 's'} with redundancy ≤ {REDUNDANCY_FLOOR:g} "
                f"{'has' if k == 1 else 'have'} no w (—): the other observations barely check "
                f"{'it' if k == 1 else 'them'}, an error there is not seen in its residual")

    @property
    def free_parameters(self) -> list[ParameterRow]:
        """The parameters that are not fixed, in report order (the order of ``correlation``)."""
        return [p for p in self.parameters if not p.fixed]

    @property
    def free_labels(self) -> list[str]:
        """``"group name"`` labels of the free parameters (rows/columns of ``correlation``)."""
        return [p.label for p in self.free_parameters]

    @property
    def groups(self) -> list[str]:
        """Parameter groups in order of first appearance."""
        seen: dict[str, None] = {}
        for p in self.parameters:
            seen.setdefault(p.group, None)
        return list(seen)

    @property
    def coverage_factor(self) -> float:
        """Multiplier k of σ for the two-sided 95 % interval.

        ``t.ppf(0.975, dof)`` (Student) when σ's are scaled by σ0 (σ0 is estimated from ``dof``
        redundancies), ``norm.ppf(0.975)`` ≈ 1.96 otherwise. NaN when scaled and ``dof`` ≤ 0.
        """
        if self.sigma0_scaled:
            if self.dof <= 0:
                return float("nan")
            return t_ppf(0.975, self.dof)
        return norm_ppf(0.975)

    def _param(self, p: int | str | ParameterRow) -> ParameterRow:
        if isinstance(p, ParameterRow):
            return p
        if isinstance(p, (int, np.integer)):
            return self.parameters[int(p)]
        for row in self.parameters:
            if p == row.label:
                return row
        matches = [row for row in self.parameters if row.name == p]
        if len(matches) == 1:
            return matches[0]
        raise KeyError(f"no unique parameter {p!r} (use the 'group name' label or an index)")

    def interval95(self, p: int | str | ParameterRow) -> tuple[float, float] | None:
        """Two-sided 95 % interval ``(lo, hi)`` = value ∓ k·σ of one parameter (k: :attr:`coverage_factor`).

        ``p`` is an index into ``parameters``, a ``"group name"`` label, an unambiguous name, or a
        row. Returns ``None`` for fixed parameters; NaN bounds when σ is not finite.
        """
        row = self._param(p)
        if row.fixed or row.sigma is None:
            return None
        half = self.coverage_factor * float(row.sigma)
        return (float(row.value) - half, float(row.value) + half)

    def intervals95(self) -> list[tuple[float, float] | None]:
        """:meth:`interval95` of every row of ``parameters``, in order."""
        return [self.interval95(p) for p in self.parameters]

    def error_over_sigma(self) -> list[float | None]:
        """``(value − true_value)/σ`` of every row of ``parameters`` (``None`` when unknown or fixed)."""
        return [p.error_over_sigma for p in self.parameters]

    @property
    def any_truth(self) -> bool:
        """True when at least one parameter has a known ``true_value``."""
        return any(p.true_value is not None for p in self.parameters)

    # ---------------------------------------------------------------- statistics
    def chi2_test(self) -> dict:
        """Global test of the variance factor: vᵀPv ~ χ²(dof) under the a priori stochastic model.

        Returns ``{"statistic": cost, "dof", "alpha", "p_value": chi2.sf(cost, dof) (upper tail),
        "lower", "upper": chi2.ppf(alpha/2, dof), chi2.ppf(1 − alpha/2, dof), "passed":
        lower ≤ cost ≤ upper}``. With ``dof`` ≤ 0 the test is not possible: NaN values and
        ``passed`` False.
        """
        a = float(self.alpha)
        cost = float(self.cost)
        if self.dof <= 0 or not math.isfinite(cost):
            nan = float("nan")
            return {"statistic": cost, "dof": self.dof, "alpha": a, "p_value": nan,
                    "lower": nan, "upper": nan, "passed": False}
        lower = chi2_ppf(a / 2.0, self.dof)
        upper = chi2_ppf(1.0 - a / 2.0, self.dof)
        return {
            "statistic": cost,
            "dof": self.dof,
            "alpha": a,
            "p_value": chi2_sf(cost, self.dof),
            "lower": lower,
            "upper": upper,
            "passed": bool(lower <= cost <= upper),
        }

    def strong_correlations(self, threshold: float = 0.9) -> list[tuple[str, str, float]]:
        """Pairs of free parameters with ``|r| > threshold``, as ``(label_i, label_j, r)``, by decreasing |r|.

        Labels are ``"group name"``; each pair appears once (i before j in report order); NaN
        correlations are ignored.
        """
        c = self.correlation
        labels = self.free_labels
        n = len(labels)
        out = []
        for i in range(n):
            for j in range(i + 1, n):
                r = float(c[i, j])
                if math.isfinite(r) and abs(r) > threshold:
                    out.append((labels[i], labels[j], r))
        out.sort(key=lambda t: -abs(t[2]))
        return out

    def w_max(self) -> np.ndarray:
        """(M,) max of |w| over each observation's tested components (|w_n| for a curve point); NaN
        when none is finite."""
        a = np.abs(self.w_test)
        a = np.where(np.isfinite(a), a, np.nan)
        out = np.full(a.shape[0], np.nan)
        ok = ~np.all(np.isnan(a), axis=1) if a.size else np.zeros(0, bool)
        if ok.any():
            out[ok] = np.nanmax(a[ok], axis=1)
        return out

    @property
    def w_critical(self) -> float:
        """Baarda's critical value of |w| for :data:`BAARDA_ALPHA0` (≈ 3.29)."""
        return norm_ppf(1.0 - BAARDA_ALPHA0 / 2.0)

    def largest_residuals(self, k: int = 10) -> list[dict]:
        """The ``k`` observations with the largest standardized residual (:meth:`w_max`), largest first.

        Each item: ``{"index": row in the observation arrays, "label", "image" (name),
        "image_index", "kind", "q_obs": [u, v], "residual_px": [du, dv], "components": ["n"] or
        ["u", "v"], "normal": [nu, nv] or None, "residual_n_px": the residual along the normal or
        None, "sigma_px": the σ of the test, "redundancy": one number per component, "w_test": one
        per component (NaN where untested), "untested": {component: reason} for the components
        without w, "w_max"}``. Observations with no finite w (redundancy at most
        :data:`REDUNDANCY_FLOOR` in every component) are not ranked.
        """
        wm = self.w_max()
        idx = np.flatnonzero(np.isfinite(wm))
        order = idx[np.argsort(-wm[idx], kind="stable")][: max(0, int(k))]
        out = []
        one = self.one_component
        vn = self.residual_n
        untested = self.untested()
        for i in order:
            img = int(self.obs_image[i])
            comps = ["n"] if one[i] else ["u", "v"]
            out.append({
                "index": int(i),
                "label": str(self.obs_label[i]),
                "image": self.images[img].name,
                "image_index": img,
                "kind": str(self.obs_kind[i]),
                "q_obs": [float(x) for x in self.q_obs[i]],
                "residual_px": [float(x) for x in self.residual_px[i]],
                "components": comps,
                "normal": [float(x) for x in self.normal[i]] if one[i] else None,
                "residual_n_px": float(vn[i]) if one[i] else None,
                "sigma_px": float(self.sigma_px[i]),
                "redundancy": [float(self.redundancy[i, j]) for j in range(len(comps))],
                "w_test": [float(self.w_test[i, j]) for j in range(len(comps))],
                "untested": {c: f"redundancy {self.redundancy[i, j]:.2g} ≤ {REDUNDANCY_FLOOR:g}"
                             for j, c in enumerate(comps) if untested[i, j]},
                "w_max": float(wm[i]),
            })
        return out

    # ---------------------------------------------------------------- shared table content
    def _param_columns(self) -> tuple[list[str], str]:
        headers = ["name", "value", "σ", "95% interval", "unit"]
        align = "<>><<"
        if self.any_truth:
            headers += ["truth", "err/σ"]
            align += ">>"
        return headers, align

    def _param_cells(self, p: ParameterRow) -> list[str]:
        fmt = _value_formatter(p.value, None if p.fixed else p.sigma)
        value = fmt(p.value)
        if p.fixed or p.sigma is None:
            cells = [p.name, value, "(fixed)", "", p.unit]
        else:
            iv = self.interval95(p)
            ok = iv is not None and _finite(iv[0]) and _finite(iv[1])
            ivs = f"[{fmt(iv[0])}, {fmt(iv[1])}]" if ok else ""
            cells = [p.name, value, _fmt_sigma(p.sigma), ivs, p.unit]
        if self.any_truth:
            truth = "" if p.true_value is None else fmt(p.true_value)
            eos = p.error_over_sigma
            cells += [truth, "(held)" if p.held else "" if eos is None else _fmt_signed(eos)]
        return cells

    @staticmethod
    def _held_notes(members) -> list[str]:
        """One sentence per held parameter of a group (:attr:`ParameterRow.held`)."""
        return [f"{p.name} depends on the fixed {', '.join(p.held)}: its σ covers only the free "
                f"components{'' if p.true_value is None else ', so no err/σ'}" for p in members if p.held]

    def _scaling_sentence(self) -> str:
        k = self.coverage_factor
        if self.sigma0_scaled:
            return (f"σ's are scaled by σ0 = {_fmt_g(self.sigma0, 5)} (a posteriori); "
                    f"95% interval: value ± t(0.975, {self.dof})·σ = ± {_fmt_g(k, 4)}·σ")
        return ("σ's are a priori, NOT scaled by σ0; "
                f"95% interval: value ± {_fmt_g(k, 4)}·σ (normal quantile)")

    def _chi2_sentence(self) -> str:
        t = self.chi2_test()
        if self.dof <= 0:
            return f"not possible (dof = {self.dof})"
        verdict, where = ("passed", "within") if t["passed"] else ("FAILED", "outside")
        return (f"{verdict}: vᵀPv = {_fmt_g(t['statistic'], 6)} {where} "
                f"[{_fmt_g(t['lower'], 5)}, {_fmt_g(t['upper'], 5)}], "
                f"p = {_fmt_g(t['p_value'], 3)} (upper tail)")

    def _reassociation_note(self) -> str:
        """" (t of N curve points re-chosen on their curves in K passes)", or "" when none moved."""
        moves = [r.reassociated for r in self.iteration_log if r.reassociated]
        if not moves:
            return ""
        return (f" (t of {sum(moves)} curve points re-chosen on their curves in {len(moves)} "
                f"pass{'' if len(moves) == 1 else 'es'})")

    def _summary_items(self) -> list[tuple[str, str]]:
        n_fixed = sum(1 for p in self.parameters if p.fixed)
        m = self.n_observations
        items = [
            ("converged", str(bool(self.converged))),
            ("iterations", str(self.iterations) + self._reassociation_note()),
            ("message", str(self.message)),
            ("observations", f"{m} image points ({2 * m} equations), "
                             f"{len(self.prior_rows)} prior{'' if len(self.prior_rows) == 1 else 's'}"),
            ("unknowns", f"{len(self.free_parameters)} free, {n_fixed} fixed"),
            ("redundancy (dof)", str(self.dof)),
            ("vᵀPv (cost)", _fmt_g(self.cost, 8)),
            ("σ0 (a posteriori)", f"{_fmt_g(self.sigma0, 5)}  (= sqrt(vᵀPv / dof), ratio to a priori σ)"),
            (f"χ² test (α = {_fmt_g(self.alpha, 3)})", self._chi2_sentence()),
        ]
        return items

    def _residual_columns(self) -> tuple[list[str], str]:
        return (["#", "image", "kind", "label", "du px", "dv px", "on", "vn px", "w", "r"],
                ">" + "<<<" + ">>" + "<" + ">>>")

    def _residual_cells(self, rank: int, item: dict, trunc: bool = True) -> list[str]:
        t = (lambda s, w: _truncate(s, w)) if trunc else (lambda s, w: str(s))
        du, dv = item["residual_px"]
        w = " ".join(_fmt_signed(x, "+.2f") if _finite(x) else "—" for x in item["w_test"])
        r = " ".join(_fmt_signed(x, ".2f") for x in item["redundancy"])
        vn = "" if item["residual_n_px"] is None else _fmt_signed(item["residual_n_px"], "+.3f")
        flag = "*" if _finite(item["w_max"]) and item["w_max"] > self.w_critical else ""
        return [f"{flag}{rank}", t(item["image"], 12), t(item["kind"], 13), t(item["label"], 22),
                _fmt_signed(du, "+.3f"), _fmt_signed(dv, "+.3f"), "".join(item["components"]), vn,
                w, r]

    def _residual_note(self) -> str:
        """The legend under the table of largest residuals."""
        s = ("du, dv = predicted − observed; on: a curve point is tested once, along its curve's "
             "image normal n (vn px = the residual along it), a control or tie point in u and v; "
             "r = redundancy number")
        u = self._untested_sentence()
        return s + (". " + u if u else "")

    def _prior_cells(self, r: dict) -> list[str]:
        w = r.get("w_test")
        return [str(r.get("label", "")), _fmt_g(r.get("residual"), 4), _fmt_sigma(r.get("sigma")),
                _fmt_signed(w, "+.2f") if w is None or _finite(w) else "—"]

    # ---------------------------------------------------------------- text
    def to_text(self, n_residuals: int = 10, threshold: float = 0.9) -> str:
        """The report as a terminal table (lmfit-like ``[[Section]]`` headers), ≤ ~100 columns.

        First a ``WARNING: ...`` line (wrapped) per entry of ``warnings``. Sections: summary (convergence, σ0, dof, χ² test, σ scaling), parameters per group (value,
        σ, 95 % interval, unit, and truth / err/σ when any truth is known; fixed rows marked
        ``(fixed)``), strong correlations (``|r| > threshold``), images (n, RMS), the
        ``n_residuals`` largest standardized residuals, priors, undetermined parameters.
        """
        W = TEXT_WIDTH
        L: list[str] = []

        def wrap(text, indent=4, sub=6):
            return textwrap.wrap(str(text), width=W, initial_indent=" " * indent,
                                 subsequent_indent=" " * sub, break_long_words=False) or [" " * indent]

        for w in self.warnings:  # first, before anything else
            L.extend(textwrap.wrap(f"WARNING: {w.message}", width=W, subsequent_indent=" " * 9,
                                   break_long_words=False))
        L.append("[[Adjustment]]")
        items = self._summary_items()
        kw = max(len(k) for k, _ in items)
        for k, v in items:
            head = f"    {k.ljust(kw)} = "
            L.extend(textwrap.wrap(v, width=W, initial_indent=head,
                                   subsequent_indent=" " * len(head), break_long_words=False)
                     or [head.rstrip()])
        L.extend(wrap(self._scaling_sentence()))

        L.append("[[Parameters]]")
        headers, align = self._param_columns()
        for g in self.groups:
            members = [p for p in self.parameters if p.group == g]
            if all(p.fixed for p in members):  # a wholly fixed block in one line
                vals = ", ".join(f"{p.name} {_fmt_g(p.value)}" for p in members)
                L.extend(textwrap.wrap(f"  {g} (fixed): {vals}", width=W, subsequent_indent=" " * 6,
                                       break_long_words=False))
                continue
            L.append(f"  {g}")
            rows = [self._param_cells(p) for p in members]
            L.extend(_text_table(headers, rows, align, indent=4))
            for note in self._held_notes(members):
                L.extend(textwrap.wrap(note, width=W, initial_indent="    ", subsequent_indent="      ",
                                       break_long_words=False))

        L.append(f"[[Strongly correlated (|r|>{_fmt_g(threshold, 3)})]]")
        strong = self.strong_correlations(threshold)
        if not strong:
            L.append("    none")
        for a, b, r in strong:
            L.extend(wrap(f"C({a}, {b}) = {r:+.4f}"))

        L.append("[[Images]]")
        img_rows = []
        for im in self.images:
            size = f"{im.width} x {im.height}" if im.width and im.height else ""
            img_rows.append([im.name, str(im.n), _fmt_g(im.rms_px, 3), size])
        if img_rows:
            L.extend(_text_table(["image", "n", "RMS px", "size px"], img_rows, "<>><", indent=4))
        else:
            L.append("    none")

        largest = self.largest_residuals(n_residuals)
        L.append(f"[[Largest standardized residuals (Baarda w; * |w| > {self.w_critical:.2f}, "
                 f"α0 = {BAARDA_ALPHA0 * 100:g}%)]]")
        if largest:
            headers, align = self._residual_columns()
            rows = [self._residual_cells(i + 1, it) for i, it in enumerate(largest)]
            L.extend(_text_table(headers, rows, align, indent=4))
            L.extend(wrap(self._residual_note()))
        else:
            L.append("    none")
            if self._untested_sentence():
                L.extend(wrap(self._untested_sentence()))

        if self.prior_rows:
            L.append("[[Priors]]")
            rows = [self._prior_cells(r) for r in self.prior_rows]
            L.extend(_text_table(["label", "residual", "σ", "w"], rows, "<>>>", indent=4))

        if self.undetermined:
            L.append("[[Undetermined]]")
            for s in self.undetermined:
                L.extend(wrap("- " + s, indent=4, sub=6))
        if self.rejected:
            L.append(f"[[Rejected observations ({len(self.rejected)}; not in the adjustment, nor in dof)]]")
            rows = [[r["label"], f"{r['w']:.2f}", r["reason"]] for r in self.rejected[:n_residuals]]
            L.extend(_text_table(["label", "|w|", "why"], rows, "<><", indent=4))
            if len(self.rejected) > n_residuals:
                L.append(f"    ... and {len(self.rejected) - n_residuals} more (all in the JSON report)")
        return "\n".join(L) + "\n"

    # ---------------------------------------------------------------- JSON
    def to_dict(self, n_residuals: int = 10, threshold: float = 0.9,
                include_observations: bool = False) -> dict:
        """A JSON-serialisable dict (layout in ``docs/report-json.md``, ``schema_version`` 2).

        Non-finite numbers become ``None``. ``largest_residuals`` holds the ``n_residuals`` largest;
        with ``include_observations`` the full per-observation arrays are added under
        ``"observations"``. ``environment`` records the machine and the software versions
        (:func:`lp.environment.environment`), so that two reports that differ can be told apart.
        """
        from lp.environment import environment

        params = []
        for p in self.parameters:
            iv = self.interval95(p)
            params.append({
                "name": p.name,
                "group": p.group,
                "label": p.label,
                "value": p.value,
                "sigma": None if p.sigma is None else float(p.sigma),
                "unit": p.unit,
                "fixed": bool(p.fixed),
                "ci95": (None if iv is None or not (_finite(iv[0]) and _finite(iv[1]))
                         else [iv[0], iv[1]]),
                "true_value": p.true_value,
                "error_over_sigma": p.error_over_sigma,
                "held": list(p.held),
            })
        d = {
            "schema_version": SCHEMA_VERSION,
            "warnings": [{"code": str(w.code), "message": str(w.message),
                          "parameter": None if w.parameter is None else str(w.parameter)}
                         for w in self.warnings],
            "converged": bool(self.converged),
            "iterations": self.iterations,
            "message": str(self.message),
            "sigma0": self.sigma0,
            "sigma0_scaled": bool(self.sigma0_scaled),
            "dof": self.dof,
            "cost": self.cost,
            "alpha": self.alpha,
            "coverage_factor": self.coverage_factor,
            "n_observations": self.n_observations,
            "chi2_test": self.chi2_test(),
            "parameters": params,
            "correlation": {"names": self.free_labels, "matrix": self.correlation},
            "strong_correlations": [
                {"a": a, "b": b, "r": r} for a, b, r in self.strong_correlations(threshold)
            ],
            "strong_correlation_threshold": threshold,
            "images": [
                {"name": im.name, "n": im.n, "rms_px": im.rms_px, "width": im.width,
                 "height": im.height}
                for im in self.images
            ],
            "iteration_log": [
                {"iteration": it.iteration, "cost": it.cost, "step_norm": it.step_norm,
                 "damping": it.damping, "accepted": bool(it.accepted), "reassociated": int(it.reassociated)}
                for it in self.iteration_log
            ],
            "largest_residuals": self.largest_residuals(n_residuals),
            "priors": [
                {"label": r.get("label"), "residual": r.get("residual"), "sigma": r.get("sigma"),
                 "redundancy": r.get("redundancy"), "w_test": r.get("w_test")}
                for r in self.prior_rows
            ],
            "undetermined": list(self.undetermined),
            "rejected": [dict(r) for r in self.rejected],
            "environment": environment(),
        }
        if include_observations:
            d["observations"] = {
                "image": self.obs_image,
                "kind": self.obs_kind,
                "label": self.obs_label,
                "q_obs": self.q_obs,
                "residual_px": self.residual_px,
                "redundancy": self.redundancy,
                "w_test": self.w_test,
                "normal": self.normal,
                "sigma_px": self.sigma_px,
            }
        return _jsonable(d)

    def to_json(self, path: str | Path | None = None, indent: int | None = 2, **kwargs) -> str:
        """The :meth:`to_dict` document as a JSON string (strict: no NaN); also written to ``path`` if given.

        Extra keyword arguments go to :meth:`to_dict`.
        """
        text = json.dumps(self.to_dict(**kwargs), indent=indent, allow_nan=False, ensure_ascii=False)
        if path is not None:
            Path(path).write_text(text + "\n", encoding="utf-8")
        return text

    # ---------------------------------------------------------------- figures
    @staticmethod
    def _png(fig) -> str:
        buf = io.BytesIO()
        # zlib level 1: the figures are flat colours and text, a few per cent larger than at the default
        # level 6 and encoded several times faster
        fig.savefig(buf, format="png", dpi=90, bbox_inches="tight", pil_kwargs={"compress_level": 1})
        fig.clf()
        return base64.b64encode(buf.getvalue()).decode("ascii")

    @staticmethod
    def _new_figure(w: float, h: float):
        # A bare Figure on an Agg canvas: no pyplot state, no global backend switch, nothing to
        # close in pyplot's registry (the figure is freed once unreferenced).
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(w, h))
        FigureCanvasAgg(fig)
        return fig

    def image_extent(self, i: int) -> tuple[float, float, float, float]:
        """``(u_min, u_max, v_min, v_max)`` of image ``i`` in px.

        With a known size the frame per conventions: ``[−0.5, W − 0.5] × [−0.5, H − 0.5]``;
        otherwise the extent of its observed points with a 5 % margin.
        """
        im = self.images[i]
        if im.width and im.height:
            return (-0.5, im.width - 0.5, -0.5, im.height - 0.5)
        q = self.q_obs[self.obs_image == i]
        q = q[np.all(np.isfinite(q), axis=1)]
        if q.shape[0] == 0:
            return (-0.5, 99.5, -0.5, 99.5)
        lo, hi = q.min(axis=0), q.max(axis=0)
        span = np.maximum(hi - lo, 1.0)
        lo, hi = lo - 0.05 * span, hi + 0.05 * span
        return (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))

    def residual_scale(self, i: int) -> float:
        """Magnification of residual vectors on image ``i``: median |residual| × scale ≈ 2 % of the frame diagonal.

        Rounded to two significant digits; 1 when the median residual is 0 or unknown.
        """
        u0, u1, v0, v1 = self.image_extent(i)
        diag = math.hypot(u1 - u0, v1 - v0)
        r = self.residual_px[self.obs_image == i]
        n = np.hypot(r[:, 0], r[:, 1]) if r.size else np.zeros(0)
        n = n[np.isfinite(n)]
        med = float(np.median(n)) if n.size else 0.0
        if med <= 0.0 or not math.isfinite(med):
            return 1.0
        s = 0.02 * diag / med
        return float(f"{s:.2g}")

    def _kind_colors(self) -> dict[str, Any]:
        from matplotlib import colormaps

        cmap = colormaps["tab10"]
        kinds = list(dict.fromkeys(self.obs_kind.tolist()))
        return {k: cmap(j % 10) for j, k in enumerate(kinds)}

    def _fig_image(self, i: int) -> str:
        im = self.images[i]
        u0, u1, v0, v1 = self.image_extent(i)
        aspect = (v1 - v0) / max(u1 - u0, 1e-9)
        fig = self._new_figure(7.5, min(9.0, max(3.0, 7.5 * aspect)))
        ax = fig.add_subplot(1, 1, 1)
        sel = self.obs_image == i
        q, r, wm = self.q_obs[sel], self.residual_px[sel], self.w_max()[sel]
        kinds = self.obs_kind[sel]
        s = self.residual_scale(i)
        ax.add_patch(_rectangle(u0, v0, u1 - u0, v1 - v0))
        colors = self._kind_colors()
        for kind in dict.fromkeys(kinds.tolist()):
            k = kinds == kind
            ax.plot(q[k, 0], q[k, 1], "o", ms=2.5, color=colors[kind], label=f"{kind} ({k.sum()})",
                    linestyle="none")
            ax.quiver(q[k, 0], q[k, 1], s * r[k, 0], s * r[k, 1], angles="xy", scale_units="xy",
                      scale=1.0, color=colors[kind], width=0.0025)
        bad = np.isfinite(wm) & (wm > self.w_critical)
        if bad.any():
            ax.plot(q[bad, 0], q[bad, 1], "o", ms=9, mfc="none", mec="red", mew=1.2,
                    label=f"|w| > {self.w_critical:.2f} ({bad.sum()})", linestyle="none")
        ax.set_xlim(u0, u1)
        ax.set_ylim(v1, v0)  # v axis points down
        ax.set_aspect("equal")
        ax.set_xlabel("u [px]")
        ax.set_ylabel("v [px] (down)")
        size = "" if (im.width and im.height) else " (size unknown: data extent)"
        ax.set_title(f"{im.name}{size}: {int(sel.sum())} obs, RMS {_fmt_g(im.rms_px, 3)} px — "
                     f"residuals (predicted − observed) ×{s:g}", fontsize=10)
        if sel.any():
            ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=4, fontsize=8,
                      frameon=False)
        return self._png(fig)

    def tested_w(self) -> np.ndarray:
        """The w of every tested component that has one, flat: one per curve point, two per control
        or tie point (what the HTML histogram shows)."""
        w = self.w_test.reshape(-1)
        return w[np.isfinite(w)]

    def _fig_histogram(self) -> str | None:
        w = self.tested_w()
        if w.size == 0:
            return None
        fig = self._new_figure(7.0, 4.0)
        ax = fig.add_subplot(1, 1, 1)
        lim = max(4.0, float(np.max(np.abs(w))) * 1.05)
        # Scott's bin width on a robust spread, so one gross outlier does not coarsen the bins
        spread = 1.4826 * float(np.median(np.abs(w - np.median(w))))
        width = float(np.clip(3.5 * (spread or 1.0) * w.size ** (-1.0 / 3.0), 0.1, 1.0))
        bins = int(np.clip(math.ceil(2.0 * lim / width), 10, 200))
        one = int(self.one_component.sum())
        what = (f"w, {w.size} values: one per curve point ({one}), two per other point"
                if one else f"w, {w.size} components")
        # one filled outline instead of a rectangle per bin (the same bins and densities as ax.hist)
        density, edges = np.histogram(w, bins=bins, range=(-lim, lim), density=True)
        ax.stairs(density, edges, fill=True, color="#7aa6c2", label=what)
        x = np.linspace(-lim, lim, 400)
        ax.plot(x, norm_pdf(x), "k-", lw=1.5, label="N(0, 1)")
        c = self.w_critical
        for xc in (-c, c):
            ax.axvline(xc, color="red", ls="--", lw=0.8)
        ax.set_xlabel("standardized residual w")
        ax.set_ylabel("density")
        ax.set_title(f"Standardized residuals: mean {w.mean():+.3f}, std {w.std():.3f}, "
                     f"{int(np.sum(np.abs(w) > c))} beyond ±{c:.2f}", fontsize=10)
        ax.legend(fontsize=8)
        return self._png(fig)

    def _fig_correlation(self) -> str | None:
        n = len(self.free_parameters)
        if n == 0:
            return None
        from matplotlib import colormaps

        size = float(np.clip(3.0 + 0.2 * n, 5.0, 13.0))
        fig = self._new_figure(size + 1.2, size)
        ax = fig.add_subplot(1, 1, 1)
        cmap = colormaps["RdBu_r"].with_extremes(bad="lightgrey")
        img = ax.imshow(np.ma.masked_invalid(self.correlation), cmap=cmap, vmin=-1.0, vmax=1.0,
                        interpolation="nearest")
        fig.colorbar(img, ax=ax, fraction=0.046, pad=0.04, label="r")
        if n <= 40:
            labels = self.free_labels
            fs = 8 if n <= 20 else 6
            # the parameters' names as plain texts beside the rows and columns: a tick per label costs
            # five artists (two marks, a grid line, two labels) for nothing shown
            ax.set_xticks([])
            ax.set_yticks([])
            below, left = ax.get_xaxis_transform(), ax.get_yaxis_transform()
            for i, label in enumerate(labels):
                ax.text(i, -0.01, label, transform=below, rotation=90, ha="center", va="top", fontsize=fs)
                ax.text(-0.01, i, label, transform=left, ha="right", va="center", fontsize=fs)
        else:
            ax.set_xlabel("free parameter index")
            ax.set_ylabel("free parameter index")
        ax.set_title(f"Correlations of the {n} free parameters", fontsize=10)
        return self._png(fig)

    def _fig_convergence(self) -> str | None:
        log = self.iteration_log
        if not log:
            return None
        it = np.array([r.iteration for r in log], float)
        cost = np.array([r.cost for r in log], float)
        acc = np.array([bool(r.accepted) for r in log])
        fig = self._new_figure(7.0, 3.5)
        ax = fig.add_subplot(1, 1, 1)
        ax.plot(it[acc], cost[acc], "o-", color="C0", ms=4, label="accepted")
        if (~acc).any():
            ax.plot(it[~acc], cost[~acc], "x", color="C3", ms=6, label="rejected")
        if np.all(cost[np.isfinite(cost)] > 0) and np.isfinite(cost).any():
            ax.set_yscale("log")
        ax.set_xlabel("iteration")
        ax.set_ylabel("cost vᵀPv")
        ax.set_title("Convergence", fontsize=10)
        ax.legend(fontsize=8)
        return self._png(fig)

    # ---------------------------------------------------------------- HTML
    def to_html(self, path: str | Path | None = None, n_residuals: int = 10,
                threshold: float = 0.9) -> str:
        """One self-contained HTML page (inline CSS, figures as base64 PNG); written to ``path`` if given.

        Contains the warnings (a framed block under the title, when there are any), the summary and
        parameter tables (same content as :meth:`to_text`), strong correlations, images, largest
        residuals, priors, undetermined parameters, then the figures: per image the frame (v down) with observed points and magnified residual vectors (the
        factor is in the title), a histogram of the standardized residuals (one per curve point, two
        per control or tie point) against the standard normal density, the correlation heat map (−1..1, diverging colours) and the
        convergence plot, and finally the iteration log. Returns the HTML text.
        """
        e = html.escape
        P: list[str] = []

        def table(headers, rows, align=None, cls=""):
            align = align or "<" * len(headers)
            out = [f'<table class="{cls}"><thead><tr>']
            out += [f"<th>{e(h)}</th>" for h in headers]
            out.append("</tr></thead><tbody>")
            for r in rows:
                out.append("<tr>" + "".join(
                    f'<td class="{"r" if a == ">" else "l"}">{e(c)}</td>' for c, a in zip(r, align)
                ) + "</tr>")
            out.append("</tbody></table>")
            return "".join(out)

        def img(b64, alt):
            return (f'<figure><img alt="{e(alt)}" src="data:image/png;base64,{b64}"/>'
                    f"<figcaption>{e(alt)}</figcaption></figure>")

        status = "converged" if self.converged else "NOT converged"
        P.append(f"<h1>Adjustment report — {e(status)}</h1>")
        if self.warnings:
            P.append('<div class="warnings">' + "".join(
                f"<p><strong>WARNING:</strong> {e(w.message)}</p>" for w in self.warnings) + "</div>")
        P.append("<h2>Summary</h2>")
        P.append('<table class="kv"><tbody>' + "".join(
            f"<tr><th>{e(k)}</th><td>{e(v)}</td></tr>" for k, v in self._summary_items()
        ) + "</tbody></table>")
        P.append(f'<p class="note">{e(self._scaling_sentence())}</p>')

        P.append("<h2>Parameters</h2>")
        headers, align = self._param_columns()
        for g in self.groups:
            P.append(f"<h3>{e(g)}</h3>")
            members = [p for p in self.parameters if p.group == g]
            P.append(table(headers, [self._param_cells(p) for p in members], align))
            P.extend(f'<p class="note">{e(note)}</p>' for note in self._held_notes(members))

        P.append(f"<h2>Strongly correlated (|r|&gt;{e(_fmt_g(threshold, 3))})</h2>")
        strong = self.strong_correlations(threshold)
        if strong:
            P.append(table(["parameter", "parameter", "r"],
                           [[a, b, f"{r:+.4f}"] for a, b, r in strong], "<<>"))
        else:
            P.append("<p>none</p>")

        P.append("<h2>Images</h2>")
        P.append(table(["image", "n", "RMS px", "size px"],
                       [[im.name, str(im.n), _fmt_g(im.rms_px, 3),
                         f"{im.width} x {im.height}" if im.width and im.height else ""]
                        for im in self.images], "<>><"))

        P.append(f"<h2>Largest standardized residuals (Baarda w; * |w| &gt; {self.w_critical:.2f})</h2>")
        largest = self.largest_residuals(n_residuals)
        if largest:
            headers, align = self._residual_columns()
            P.append(table(headers, [self._residual_cells(i + 1, it, trunc=False)
                                     for i, it in enumerate(largest)], align))
            P.append(f'<p class="note">{e(self._residual_note())}</p>')
        else:
            P.append("<p>none</p>")
            if self._untested_sentence():
                P.append(f'<p class="note">{e(self._untested_sentence())}</p>')

        if self.prior_rows:
            P.append("<h2>Priors</h2>")
            P.append(table(["label", "residual", "σ", "w"],
                           [self._prior_cells(r) for r in self.prior_rows], "<>>>"))

        if self.undetermined:
            P.append("<h2>Undetermined</h2><ul>" +
                     "".join(f"<li>{e(s)}</li>" for s in self.undetermined) + "</ul>")
        if self.rejected:
            P.append(f"<h2>Rejected observations ({len(self.rejected)})</h2>")
            P.append(table(["label", "|w|", "why"],
                           [[r["label"], f"{r['w']:.2f}", r["reason"]] for r in self.rejected], "<><"))

        P.append("<h2>Residuals on the images</h2>")
        for i, im in enumerate(self.images):
            P.append(img(self._fig_image(i),
                         f"{im.name}: observed points and residual vectors ×{self.residual_scale(i):g}"))
        h = self._fig_histogram()
        P.append("<h2>Standardized residuals</h2>")
        P.append(img(h, "Histogram of standardized residuals vs N(0,1)") if h else "<p>none</p>")
        c = self._fig_correlation()
        P.append("<h2>Correlation matrix</h2>")
        P.append(img(c, "Correlation heat map of the free parameters") if c else "<p>no free parameters</p>")

        P.append("<h2>Iterations</h2>")
        cv = self._fig_convergence()
        if cv:
            P.append(img(cv, "Cost per iteration"))
        P.append(table(["iteration", "cost", "step norm", "damping", "accepted", "re-associated"],
                       [[str(r.iteration), _fmt_g(r.cost, 8), _fmt_g(r.step_norm, 4),
                         _fmt_g(r.damping, 3), "yes" if r.accepted else "no", str(r.reassociated or "")]
                        for r in self.iteration_log], ">>>><>"))

        doc = (
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"/>"
            "<title>Adjustment report</title><style>"
            "body{font-family:sans-serif;margin:1.5em;max-width:1200px;color:#222}"
            "table{border-collapse:collapse;margin:0.4em 0 1em 0;font-size:0.9em}"
            "th,td{border:1px solid #ccc;padding:2px 8px}th{background:#eee;text-align:left}"
            "td.r{text-align:right;font-family:monospace}td.l{text-align:left}"
            "table.kv th{width:14em}.note{color:#555;font-size:0.9em}"
            "figure{margin:0.5em 0 1.5em 0}img{max-width:100%}"
            "figcaption{font-size:0.85em;color:#555}"
            ".warnings{border:2px solid #c00;background:#fee;padding:0.2em 1em;margin:0.5em 0 1em 0}"
            "</style></head><body>\n" + "\n".join(P) + "\n</body></html>\n"
        )
        if path is not None:
            Path(path).write_text(doc, encoding="utf-8")
        return doc


def _rectangle(x, y, w, h):
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), w, h, fill=False, edgecolor="0.3", lw=1.0)
