"""Derived dimensions with σ: what a designer specifies, computed from adjusted surfaces.

A :class:`Measure` names a kind and the surfaces it is taken between (lp's
:class:`lp.primitives.surfaces.Surface` objects: a face of a box, the side of a cylinder, a free
plane...). :func:`evaluate` computes its value from a :class:`lp.solution.Solution`'s adjusted
values and its σ from the full covariance of every variable it depends on (so correlations between
faces count: the length of a box measured between two free planes is not the root-sum-square of
their σ's), with a 95 % interval and, when a nominal and a tolerance are given, pass or fail.

Kinds (values in mm or degrees):

* ``distance`` between two planes that are parallel within :data:`PARALLEL_TOL_DEG`: the mean of
  the two point-to-plane distances (|(p_B − p_A)·n_A| and |(p_A − p_B)·n_B|);
* ``diameter`` / ``radius`` of a cylinder or a sphere;
* ``spacing`` between two parallel axes (cylinders) or two centres (spheres): the distance of the
  second axis's point from the first axis (or between the centres);
* ``position`` of an axis or a centre from a datum plane: the signed distance along the plane's
  (outward) normal of the axis's point, the axis parallel to the plane within
  :data:`PARALLEL_TOL_DEG` (a sphere's centre: no condition);
* ``angle`` between two planes (their normals, 0-180°), two axes (0-90°, undirected) or an axis and a
  plane (90° minus the axis-normal angle, 0-90°).

σ is propagated linearly: J Σ Jᵀ with J the central-difference derivative of the value with respect
to the tangent components (each variable's own minimal parametrisation, retracted), Σ the
solution's covariance of those components (a posteriori, scaled by σ0², unless asked otherwise). The
values are smooth where the conditions above hold; an angle is not near 0° or 180° where its
derivative vanishes (the σ of an angle of 0.001° is not meaningful: say parallelism by the distance
of the two planes at the feature's ends instead).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Measure", "MeasureResult", "evaluate", "evaluate_all", "KINDS", "PARALLEL_TOL_DEG"]

#: the measure kinds (module docstring)
KINDS = ("distance", "diameter", "radius", "spacing", "position", "angle")

#: two planes (or an axis and a plane, or two axes) count as parallel when their directions are
#: within this angle
PARALLEL_TOL_DEG = 1.0

#: central-difference step per tangent unit (mm and rad): the values are smooth, so 1e-6 loses no digits
#: that the σ's need
STEP = 1e-6


@dataclass(frozen=True)
class Measure:
    """A derived dimension: ``kind`` (one of :data:`KINDS`) over ``surfaces`` (one for diameter and
    radius, two for the others: for ``position`` the feature first, the datum plane second);
    ``nominal`` and ``tol`` (both in the value's unit; ``tol`` a symmetric ± or a pair
    ``(lower, upper)`` of deviations, e.g. ``(-0.1, 0.05)``) for pass/fail."""

    name: str
    kind: str
    surfaces: tuple
    nominal: float | None = None
    tol: object = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"measure {self.name!r}: unknown kind {self.kind!r}; kinds: {', '.join(KINDS)}")
        n = 1 if self.kind in ("diameter", "radius") else 2
        if len(self.surfaces) != n:
            raise ValueError(f"measure {self.name!r}: {self.kind} takes {n} surface(s), not {len(self.surfaces)}")
        _value_function(self)  # checks the surfaces' kinds

    @property
    def unit(self) -> str:
        """``"deg"`` for angles, else ``"mm"``."""
        return "deg" if self.kind == "angle" else "mm"

    @property
    def limits(self):
        """``(lower, upper)`` acceptance limits from nominal and tol, or None."""
        if self.nominal is None or self.tol is None:
            return None
        if isinstance(self.tol, (tuple, list)):
            lo, hi = (float(t) for t in self.tol)
        else:
            lo, hi = -abs(float(self.tol)), abs(float(self.tol))
        return float(self.nominal) + lo, float(self.nominal) + hi


@dataclass(frozen=True)
class MeasureResult:
    """A measure's ``value`` and ``sigma`` (a posteriori unless ``scaled`` is False), its 95 % interval
    ``ci95`` (value ± coverage factor × σ), the acceptance ``limits`` and ``passed`` (None without a
    tolerance; True when the value lies within the limits), and ``depends_on`` (the variables' labels)."""

    name: str
    kind: str
    unit: str
    value: float
    sigma: float
    ci95: tuple
    nominal: float | None
    limits: tuple | None
    passed: bool | None
    depends_on: tuple
    scaled: bool

    @property
    def deviation(self) -> float | None:
        """``value − nominal`` (None without a nominal)."""
        return None if self.nominal is None else self.value - self.nominal

    def to_dict(self) -> dict:
        """JSON-ready dict of the result (non-finite numbers as None)."""
        def f(x):
            return None if x is None or not math.isfinite(x) else float(x)
        return {"name": self.name, "kind": self.kind, "unit": self.unit, "value": f(self.value), "sigma": f(self.sigma),
                "ci95": [f(self.ci95[0]), f(self.ci95[1])], "nominal": f(self.nominal) if self.nominal is not None else None,
                "deviation": f(self.deviation) if self.deviation is not None else None,
                "limits": None if self.limits is None else [f(self.limits[0]), f(self.limits[1])],
                "passed": self.passed, "depends_on": list(self.depends_on), "scaled_by_sigma0": self.scaled}


def _unit(v):
    return v / np.linalg.norm(v)


def _angle_deg(a, b) -> float:
    return math.degrees(math.atan2(np.linalg.norm(np.cross(a, b)), float(a @ b)))


def _direction(s, p):
    return p["normal"] if s.kind == "plane" else p["axis"]


def _value_function(m: Measure):
    """``f(params list) -> float`` for the measure, after checking its surfaces' kinds."""
    kinds = [s.kind for s in m.surfaces]
    bad = ValueError(f"measure {m.name!r}: {m.kind} is not defined for {' and '.join(kinds)}")
    if m.kind in ("diameter", "radius"):
        if kinds[0] not in ("cylinder", "sphere"):
            raise bad
        k = 2.0 if m.kind == "diameter" else 1.0
        return lambda P: k * float(P[0]["radius"])
    if m.kind == "distance":
        if kinds != ["plane", "plane"]:
            raise bad

        def dist(P):
            a, b = P
            _parallel(m, a["normal"], b["normal"])
            return 0.5 * (abs(float((b["point"] - a["point"]) @ a["normal"]))
                          + abs(float((a["point"] - b["point"]) @ b["normal"])))
        return dist
    if m.kind == "spacing":
        if kinds == ["sphere", "sphere"]:
            return lambda P: float(np.linalg.norm(P[1]["center"] - P[0]["center"]))
        if kinds != ["cylinder", "cylinder"]:
            raise bad

        def spacing(P):
            a, b = P
            _parallel(m, a["axis"], b["axis"])
            d = b["point"] - a["point"]
            ax = _unit(a["axis"])
            return float(np.linalg.norm(d - (d @ ax) * ax))
        return spacing
    if m.kind == "position":
        if kinds[1] != "plane" or kinds[0] not in ("cylinder", "cone", "sphere"):
            raise bad

        def position(P):
            f, d = P
            n = _unit(d["normal"])
            if m.surfaces[0].kind == "sphere":
                return float((f["center"] - d["point"]) @ n)
            if abs(_angle_deg(f["axis"], n) - 90.0) > PARALLEL_TOL_DEG:
                raise ValueError(f"measure {m.name!r}: the axis is {_angle_deg(f['axis'], n) - 90.0:+.3g}° off "
                                 f"parallel to the datum plane (more than {PARALLEL_TOL_DEG:g}°)")
            return float((f["point"] - d["point"]) @ n)
        return position
    if m.kind == "angle":
        if any(k in ("sphere", "ellipsoid") for k in kinds):
            raise bad

        def angle(P):
            a, b = (_direction(s, p) for s, p in zip(m.surfaces, P))
            t = _angle_deg(a, b)
            if kinds == ["plane", "plane"]:
                return t
            t = min(t, 180.0 - t)  # undirected axes
            return t if "plane" not in kinds else 90.0 - t
        return angle
    raise bad  # pragma: no cover - KINDS is checked first


def _parallel(m, a, b) -> None:
    t = _angle_deg(a, b)
    t = min(t, 180.0 - t)
    if t > PARALLEL_TOL_DEG:
        raise ValueError(f"measure {m.name!r}: the {m.kind} needs parallel surfaces; they are {t:.3g}° apart "
                         f"(more than {PARALLEL_TOL_DEG:g}°)")


def evaluate(measure: Measure, solution, scale_by_sigma0: bool = True, coverage: float | None = None) -> MeasureResult:
    """The :class:`MeasureResult` of ``measure`` at ``solution`` (a :class:`lp.solution.Solution`).

    ``coverage`` is the factor of the 95 % interval (default: the normal 1.96; a report passes its own,
    Student's t for a posteriori σ). Raises ValueError when the adjusted surfaces break the measure's
    condition (planes not parallel for a distance, an axis not parallel to the datum plane), naming
    the measure."""
    f = _value_function(measure)
    owners = []
    for s in measure.surfaces:
        if s.owner not in owners:
            owners.append(s.owner)
    values = {v: np.asarray(solution.values[v], float) for v in owners}

    def at(vals):
        return f([s.params(vals[s.owner]) for s in measure.surfaces])

    value = at(values)
    idx = np.concatenate([solution.analyzed.full_index(v) for v in owners])
    J = np.zeros(len(idx))
    col = 0
    for v in owners:
        for i in range(v.tangent_dim):
            d = np.zeros(v.tangent_dim)
            d[i] = STEP
            plus, minus = dict(values), dict(values)
            plus[v] = v.retract(values[v], d)
            minus[v] = v.retract(values[v], -d)
            J[col] = (at(plus) - at(minus)) / (2 * STEP)
            col += 1
    C = solution.covariance(scale_by_sigma0)[np.ix_(idx, idx)]
    sigma = float(math.sqrt(max(float(J @ C @ J), 0.0)))
    k = 1.959963984540054 if coverage is None else float(coverage)
    lim = measure.limits
    return MeasureResult(measure.name, measure.kind, measure.unit, float(value), sigma,
                         (value - k * sigma, value + k * sigma), measure.nominal, lim,
                         None if lim is None else bool(lim[0] <= value <= lim[1]),
                         tuple(v.label for v in owners), bool(scale_by_sigma0))


def evaluate_all(measures, solution, scale_by_sigma0: bool = True, coverage: float | None = None) -> list:
    """:func:`evaluate` of each measure, in order."""
    return [evaluate(m, solution, scale_by_sigma0, coverage) for m in measures]
