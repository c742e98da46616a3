"""Holds of the measuring loop (:func:`lp.image.measure.measure`): which parameters of a part are held, why,
and at what value.

- :func:`held_components` names the free parameters that the observations do not determine (the null
  space of the reduced normal matrix, one leading parameter per direction), :func:`pivot_order` is
  the pivoted QR it chooses them by;
- :class:`HoldReason` says why a parameter is held, :class:`Hold` is one held parameter;
- :func:`held_value` is the value a held component takes (the design's, for ``held_at="design"``),
  :func:`with_rotation_of` the rotation part of that.

How the choices came about (the seeds where the part ran away, the ties round-off decided):
docs/measure-notes.md.
"""
from __future__ import annotations

from enum import Enum
from typing import NamedTuple

import numpy as np

__all__ = ["HoldReason", "Hold", "held_components", "pivot_order", "held_value", "with_rotation_of",
           "WEAK_SENSITIVITY", "PIVOT_MARGIN"]


class HoldReason(Enum):
    """Why a parameter is held; the value is the sentence of the report (with ``{held_at}``:
    :attr:`lp.image.measure.MeasureOptions.held_at`)."""

    #: listed in :attr:`lp.image.measure.MeasureOptions.hold`
    REQUESTED = "by request; {held_at} value"
    #: in the null space of the visible edges and outlines (:func:`held_components`)
    UNDETERMINED = "not determined by the visible edges and outlines; {held_at} value"
    #: a leaf none of whose edges and outlines was found in the round: held whole where it is
    NOT_FOUND = "no edge or outline of it was found; value of the previous round"
    #: the robust stage rejected every point that determined it
    ALL_REJECTED = "its points were all rejected as outliers; value of the previous round"

    def sentence(self, held_at: str) -> str:
        """The reason in words, as :attr:`lp.image.measure.MeasureResult.held` gives it."""
        return self.value.format(held_at=held_at)


class Hold(NamedTuple):
    """One held parameter: the leaf's variable, the tangent component's name, and why."""

    var: object
    component: str
    reason: HoldReason


def held_value(var, value, component: str, design, orientation: bool = True):
    """``value`` (the ambient value of ``var``) with ``component`` held at ``design``'s: an additive
    component (a length, a position) takes the design's coordinate (on a copy); a rotation component,
    when ``orientation``, takes the design's whole orientation (:func:`with_rotation_of`), otherwise
    ``value`` is returned as it is. :func:`lp.image.measure.measure` passes ``orientation=False`` for
    the holds by request, which keep the start's orientation."""
    j = var.additive[var.tangent_names.index(component)]
    if j is not None:
        value = value.copy()
        value[j] = design[j]
        return value
    return with_rotation_of(var, value, design) if orientation else value


#: :func:`held_components` holds a parameter whose sensitivity per length (angles × the leaf's size)
#: is below this fraction of the best-determined parameter of the same leaf (touched by round-off only).
WEAK_SENSITIVITY = 1e-6


def _physical_scale(var, value) -> np.ndarray:
    """Per tangent component of ``var``, the length (mm) that one unit of it stands for: 1 for a
    length, the leaf's largest dimension for an angle (rad), so that a tilt and a shift are compared
    by how far they move the leaf's surface. Components of other units: 1."""
    units = tuple(getattr(var, "tangent_units", ())) or ("",) * len(var.tangent_names)
    size = 1.0
    lengths = [j for j, u in zip(var.additive, units) if u == "mm" and j is not None]
    s_off = getattr(var, "s_off", None)
    if s_off is not None:
        dims = [abs(float(value[j])) for j in lengths if j >= s_off]
        size = max(dims, default=1.0) or 1.0
    return np.array([size if u == "rad" else 1.0 for u in units])


#: :func:`held_components` treats parameters whose part in the null space is within this fraction of
#: the largest as tied, and takes the first listed of them (:func:`pivot_order`).
PIVOT_MARGIN = 1e-6


def pivot_order(X, margin: float = PIVOT_MARGIN) -> list:
    """The column order (a list of column indices of ``X``) of a QR decomposition of ``X`` with
    column pivoting: at each step the column with the largest norm after removing the columns taken
    before, except that columns within ``margin`` (relative) of the largest norm count as tied and
    the first of them (the lowest index) is taken, so that round-off does not choose between tied
    columns. Columns left when the rest is below 1e-12 of the largest norm follow in their order."""
    X = np.array(X, float)
    m = X.shape[1]
    left = list(range(m))
    order = []
    ref = float(np.linalg.norm(X, axis=0).max()) if X.size else 0.0
    for _ in range(min(X.shape)):
        nrm = np.linalg.norm(X[:, left], axis=0)
        best = float(nrm.max())
        if not best > 1e-12 * ref:
            break
        k = left[int(np.flatnonzero(nrm >= (1.0 - margin) * best)[0])]
        order.append(k)
        left.remove(k)
        q = X[:, k] / np.linalg.norm(X[:, k])
        for _ in range(2):  # Gram-Schmidt, twice for orthogonality
            X -= np.outer(q, q @ X)
    return order + left


def held_components(analyzed, values, rank_tol: float = 1e-9, prefer=()) -> list:
    """``(var, component name)`` of the free parameters of ``analyzed`` (an analysed
    :class:`lp.problem.Problem`) to hold at ``values`` so that the problem is determined:
    parameters no observation touches, or only round-off does (sensitivity per length below
    :data:`WEAK_SENSITIVITY` of the best of the same leaf), and one leading parameter per direction
    of the null space of the Jacobi-scaled reduced normal matrix (relative eigenvalue below
    ``rank_tol``), in the order of :func:`pivot_order` (ties within :data:`PIVOT_MARGIN` go to the
    first listed). Returns ``[]`` when the problem is determined.

    ``prefer``: ``(var, component name)`` pairs taken first, as long as each removes one more
    direction of the null space (:func:`lp.image.measure.measure` passes the components held in the
    previous round, so that the same null space is held by the same parameters each round). When
    there are more of them than directions, those that take the largest part in the null motions
    *measured in lengths* (angles scaled by the leaf's size, :func:`_physical_scale`) go first, not
    those listed first. Why both rules: docs/measure-notes.md, "Holds"."""
    an = analyzed
    x = an.check_values(values)
    lat = an.initial_latents(x)
    S, s, _ = an.linearize(x, lat)
    S_f, _ = an._reduce(S, s)
    d = np.sqrt(np.clip(np.diag(S_f), 0, None))
    out = []
    zero = d <= 1e-300 + 1e-14 * (d.max() if d.size else 0.0)
    # a parameter a million times less sensitive, per length, than the best of its leaf is touched
    # only by round-off (a vertical cylinder's Z0 seen by its outlines alone: 2e-8 against 2.5)
    scales = {v: _physical_scale(v, x[v]) for v in {v for v, _ in an.free_components}}
    dp = d / np.array([scales[v][i] for v, i in an.free_components])
    best = {}
    for (v, _), g in zip(an.free_components, dp):
        best[v] = max(best.get(v, 0.0), g)
    zero |= dp < WEAK_SENSITIVITY * np.array([best[v] for v, _ in an.free_components])
    for j in np.flatnonzero(zero):
        out.append(an.free_components[j])
    keep = np.flatnonzero(~zero)
    if keep.size:
        A = S_f[np.ix_(keep, keep)] / np.outer(d[keep], d[keep])
        w, V = np.linalg.eigh(A)
        null = V[:, w < rank_tol * max(w.max(), 1e-300)]
        if null.shape[1]:
            comps = [an.free_components[j] for j in keep]
            names = {(v, v.tangent_names[i]): r for r, (v, i) in enumerate(comps)}
            pref = list(dict.fromkeys(r for r in (names.get(tuple(key)) for key in prefer) if r is not None))
            chosen = []
            if pref:  # the preferred ones, most involved in the null motions measured in lengths first
                phys = null / d[keep][:, None] * np.array([scales[v][i] for v, i in comps])[:, None]
                piv = pivot_order(np.linalg.qr(phys)[0][pref, :].T)
                for r in (pref[p] for p in piv):
                    if len(chosen) == null.shape[1]:
                        break
                    if np.linalg.matrix_rank(null[chosen + [r], :], tol=1e-6) > len(chosen):
                        chosen.append(r)
            rest = null
            if chosen:  # the directions the chosen parameters leave free
                _, sv, Vt = np.linalg.svd(null[chosen, :])
                rest = null @ Vt[len(chosen):].T
            if rest.shape[1]:
                chosen += [int(p) for p in pivot_order(rest.T) if p not in chosen][: rest.shape[1]]
            for r in chosen:
                out.append(comps[r])
    return [(v, v.tangent_names[i]) for v, i in out]


def with_rotation_of(var, value, design):
    """``value`` with the rotation (the non-additive part of the ambient value) of ``design``."""
    out = np.asarray(design, float).copy()
    for j in range(var.tangent_dim):
        k = var.additive[j]
        if k is not None:
            out[k] = value[k]
    return var.check_value(out)
