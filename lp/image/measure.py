"""From images to measurements: association and robust adjustment of a CAD part, coarse to fine.

:func:`measure` takes a CSG part (:mod:`lp.primitives.csg`) with its initial (design) values, calibrated
and oriented cameras and one image per camera, and iterates

1. **association** (:func:`lp.image.association.associate`): the visible edges and outlines of the part at
   its current values are projected and searched for along their normals within the round's range;
2. **adjustment** (:func:`lp.robust.solve_robust`): the found points become
   :class:`lp.observations.CurvePoints` of the features' curves (their t started at the model
   samples'), with the a priori σ propagated from the image noise; the part's solid variables are
   adjusted with the cameras held; Tukey's biweight by IRLS in every round, Baarda's data snooping
   in the rounds at the finest range;

with the search range shrinking over ``ranges_px`` (coarse to fine) and then repeated at the finest
range on the same samples (the same curve parameters, re-projected) until the assignment is
**stable**: in two consecutive rounds the same points are used (at most ``stable_fraction``, 1 %,
added, dropped or moved across their feature by more than ``moved_px``) and the adjustment moves
the part by less than ``stable_sigma`` (0.5) σ between the values it was associated with and its
solution. :class:`Round` logs per round the points added, dropped (and why) and moved, the change
in σ (and which parameter), σ0; :attr:`MeasureResult.message` says stable or not, after how many
rounds and how many points changed in the last one.

Why the loop cycled, and what settles it (measured on the rendered cases of tests/test_measure.py).
Decisions taken afresh each round flip for points at a threshold, and each flip moves the part by
about a σ, which flips them back: a point at Tukey's or the w-test's limit rejected and readmitted
in alternate rounds (the cluttered Table 11 object, 1.4 σ per round), samples crossing the crowding
distance, the ambiguity ratio, the image border or the fewest points of a feature, and the
automatic holds: the pivoted QR chose a different parameter of the same null space from round to
round (a barely visible cylinder), so the part moved along an undetermined direction. Hence:

- **holds** keep the parameters held in the previous round when they still span the null space
  (:func:`held_components` ``prefer``); a held rotation component takes the design's orientation
  (with ``held_at="design"``) rather than the start's, which is 3° off and biases what stays free;
- **freezing**: at the finest range, once a round moved the part by less than ``freeze_sigma``
  (5) σ, the association keeps the previous round's accept/reject decisions (samples rejected as
  crowded, ambiguous or without an edge stay rejected; found ones stay found while they have a peak
  and track the peak nearest to where they were found), the robust stage keeps its rejections
  (no reweighting; data snooping may still reject a point that now fails its w-test) and the holds
  stand; where the synthesised image shows no edge, the previous correction is kept;
- what remains iterating is the peak positions and the adjustment, a fixed-point iteration. It is
  not contracting everywhere: the subpixel parabola and the propagated σ depend on where the 1 px
  samples along the normal fall, and a peak crossing a midpoint between samples changes σ by up
  to 50 % and the position by 0.07 px (the boss of the Table 11 object alternated by 1 σ between two
  states with no point changing). In the frozen rounds each point (and its σ) is therefore the mean
  of its searches since the freeze (``average_frozen``): the same pixels, so no noise is averaged
  away and the σ is kept, only the dependence on the sampling phase; the change then shrinks like
  1/rounds.

The edge features are identified once, on the initial values (:func:`lp.primitives.cad.identify_edges`),
their open t-ranges extended a little (:func:`lp.image.association.extend_features`), and re-clipped by the
hidden-line removal of the current shape in every round: independent leaves of a CSG part stop being
exactly flush as soon as they are adjusted, and re-identifying the B-rep would then add sliver faces
and edges that no image shows.

A round's solution that leaves the part without a valid B-rep (a leaf moved so far at a coarse range
that a boolean fails) is not taken whole: the largest of 1/2, 1/4, ... 1/64 of the step that still
builds is (:func:`_buildable_step`, :attr:`Round.step`); the run ends with a :class:`MeasureError`
only when none does.

Parameters that the visible edges do not determine (a cylinder whose bottom rim is hidden cannot give
both its height and its axial position) are **held** at their initial values: the null space of the
reduced normal matrix at the start, one leading parameter per direction (pivoted QR), is named in the
report. ``MeasureOptions.hold`` holds more by hand. Two traps of that test, both met by cylinder 1
of the Table 11 object, seen by a sliver of one outline (:func:`held_components`): a parameter that
only round-off touches (an upright cylinder's Z0 under its outlines) is blown up by the Jacobi
scaling into a direction of noise that passes as determined, so a parameter less sensitive per
length than a millionth of its leaf's best one is held (:data:`WEAK_SENSITIVITY`); and when fewer
parameters need holding than in the previous round, the ones kept held are those that take the
largest part in the null motions measured in lengths, not the first listed (a Z0 that would carry
a shift across the outline through a 3° tilt, 19 times magnified, stays held). In seeds 31 and 49
the cylinder had run 648 and 427 mm down its axis in one round, been lost, and left its model next
to the frustum and the boss.

**Lost leaves.** A leaf none of whose edges and outlines was found in a round (a bore seen only from
the other side, or a cylinder whose only outline lies beyond the search range of its start) is in no
observation: it stays where it is, held whole, and the report names it. Where the image shows such a
leaf's model (at least 3 of its samples searched with no edge, fewer than ``min_points`` found:
:func:`lost_leaves`), the model is drawn where the photograph has nothing, and the leaf still shapes
the hidden-line removal, the search windows and the synthesis of its neighbours. At the finest range
the found points of other features within ``range_px + near_lost_px`` of any of its edges and
outlines (of the leaf alone, hidden or not: the part's edges there include ones that are no feature,
such as the part of a rim that another leaf no longer covers) are therefore rejected, status "near a
lost leaf" (:func:`_mark_near_lost`). On the Table 11 object, cylinder 1 (under the frustum, of its
bottom radius) lost at its 3 %-off start moved the frustum's Z0 by −4.0 σ in seed 24; with the test,
seeds 16-55 of benchmarks/measure_seed_sweep.py end with every parameter within 3 σ in 30 of 40
against 27 without. Moving lost leaves to their design values instead was tried and did not help
(docs/tutorial-measure.md, "Limits").

**Shared edges.** An edge of the initial B-rep that also lies on the surfaces of a leaf its curve
does not involve (:attr:`lp.primitives.cad.EdgeFeature.on`, coincident surfaces included) is an edge of
that leaf as well: the Table 11 frustum stands on cylinder 1, of its bottom radius, so its whole base
circle is cylinder 1's top rim too (edges 5 and 6 where the box's top meets the cone, edge 17, the
frustum's own bottom rim, where cylinder 1 bulges out of the box). Which leaf such a crease shows
cannot be told, and as the frustum's bottom rim a few points of it pinned the frustum's Z0, height
and position in a B-rep that changes topology with every small offset of either leaf. Its samples
are searched (so that they still crowd their neighbours) but not used, status "shared by two
leaves" (:func:`shared_edges`, ``MeasureOptions.shared_edges``); the report names them, and what
they leave undetermined (here the frustum's Z0) is held by the rank check. The test is made on the
initial values, where a design's coincident surfaces coincide (a start from adjusted values, whose
leaves were moved independently, no longer shows them as shared: start from the design's layout).

``MeasureOptions.synthesize`` (optional; :class:`lp.image.photometry.FittedShading` fits the photometry to
the photographs, docs/photometry.md) corrects the photometric bias of the edge locator by analysis by
synthesis: an image of the model at
its current values is synthesised, searched at the same samples, and the offsets found there (where
the true edge is the model's) are subtracted from those found in the photograph. Shaded renderings
lit from the camera need it: the intensity of a curved surface rises like √d from its outline, which
moves the gradient maximum by 0.2-0.6 px (inwards when the outline is brighter than the background,
outwards when darker; docs/photometry.md). The background under the part's blurred rim is not
seen, only extended from the free pixels around it; next to background texture the correction then
depends on how it is extended, by up to half a pixel along a whole stretch of an outline. A point
whose correction moves by more than ``background_tolerance`` (0.5) × its σ when the background is
extended 1.5 or 6 px wide instead of 3 is rejected ("background"). The strongest peak of a noisy
response leans into the shaded ramp on the part's side of an outline (−0.09 and +0.07 px at blur
2 px, noise 5), which a noise-free synthesis does not show: the correction is therefore the mean
offset found in ``synthesis_noise_copies`` (4) copies of the synthetic image with the photograph's
noise σ added (antithetic pairs, the same draws in every round). With a synthesis, each point's σ
is propagated through the synthetic (noise-free) response at its sample rather than through the
photograph's noisy one, whose σ depends on the noise that moved the point and so tilts the weights
(docs/photometry.md).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from lp.image.association import (BACKGROUND, FOUND, NEAR_LOST, NO_EDGE, SHARED, AssociationOptions, ImageEvidence, associate,
                          extend_features, search, visible)
from lp.errors import LpError, ProblemError, UndeterminedError
from lp.problem import Problem, SolveOptions
from lp.variables import Values

__all__ = ["MeasureOptions", "MeasureResult", "MeasureError", "Round", "measure", "held_components", "lost_leaves",
           "shared_edges", "WEAK_SENSITIVITY",
           "perturb_part_values", "model_polylines", "draw_overlay", "with_rotation_of"]


class MeasureError(LpError):
    """The images do not give a measurement (no edge found, nothing determined...)."""


@dataclass
class MeasureOptions:
    """Settings of :func:`measure` (see the module docstring).

    ``ranges_px``: the coarse-to-fine search ranges (the last one is repeated until stable);
    ``max_rounds``; ``association``: the edge search settings (its ``range_px`` is set per round);
    ``estimator``: "tukey", "huber" or None; ``snooping`` and ``alpha0``: data snooping at the finest
    range; ``hold``: ``(leaf name, component)`` pairs or leaf names held at their initial values;
    ``auto_hold``: hold what the visible edges do not determine; ``t_margin``: extension of the
    features' t-ranges; ``stable_sigma`` and ``stable_fraction``: the stopping criterion (stable: two
    consecutive rounds at the finest range on the same samples, at most ``stable_fraction`` of the
    used points changed — added, dropped, or moved across their feature by more than ``moved_px`` —
    and the part moved by less than ``stable_sigma`` σ); ``freeze_sigma``: at the finest range, once
    a round moved the part by less than this many σ, the accept/reject decisions are frozen (module
    docstring); ``freeze``: freeze at the first repeated finest round whatever the change;
    ``average_frozen``: in the frozen rounds each point is the mean of its searches since the freeze;
    ``patience``: finest rounds without a smaller change after which the loop stops as not stable;
    ``held_at``: "initial" or "design" —
    the value automatically held components keep (the design value of an additive component, the
    design's orientation for a rotation component: what the CAD model says where the images say
    nothing); ``synthesize``: ``f(camera,
    values) -> image`` for the photometric bias correction (with it, each point's σ is propagated
    through the synthetic response); ``background_tolerance``: with a synthesis
    that returns ``(part_image, alpha)``, reject points whose correction moves by more than this × their
    σ when the background under the part is extended otherwise (:func:`_correct_by_synthesis`; None:
    no test); ``near_lost_px``: at the finest range, reject the points within the search range plus
    this many px of a lost leaf's edges and outlines (module docstring, "Lost leaves"; None: no
    test); ``shared_edges``: do not use the points of edges that lie on the surfaces of other leaves
    too (module docstring, "Shared edges"; False: use them as edges of their curve's leaves);
    ``synthesis_noise_copies``: the correction is the mean offset found in this many copies
    of the synthetic image with the photograph's noise added (0: the noise-free image only);
    ``solve``: the solver's options.
    """

    ranges_px: tuple = (16.0, 8.0, 4.0)
    max_rounds: int = 10
    association: AssociationOptions = field(default_factory=AssociationOptions)
    estimator: str | None = "tukey"
    snooping: bool = True
    alpha0: float = 0.001
    hold: tuple = ()
    auto_hold: bool = True
    hold_rank_tol: float = 1e-9
    t_margin: float = 0.1
    stable_sigma: float = 0.5
    held_at: str = "initial"
    patience: int = 3
    freeze: bool = False
    freeze_sigma: float = 5.0
    average_frozen: bool = True
    stable_fraction: float = 0.01
    moved_px: float = 1.0
    synthesize: object = None
    background_tolerance: float | None = 0.5
    near_lost_px: float | None = 3.0
    shared_edges: bool = True
    synthesis_noise_copies: int = 4
    solve: SolveOptions = field(default_factory=lambda: SolveOptions(method="lm"))

    def __post_init__(self):
        if not self.ranges_px or any(not (r > 0) for r in self.ranges_px):
            raise ValueError("ranges_px must be a non-empty sequence of positive ranges")
        if self.estimator not in (None, "tukey", "huber"):
            raise ValueError(f"estimator must be 'tukey', 'huber' or None, not {self.estimator!r}")


@dataclass
class Round:
    """One association + adjustment round.

    ``n_found``: points found by the search (observations of the adjustment); ``n_rejected``: of those,
    rejected by the robust stage; ``change_sigma``: the largest move of a free parameter, in its σ,
    between the values the round associated with and its solution; ``n_used``: points used (found and
    not rejected); ``n_added``, ``n_dropped``, ``n_moved``: points used in this round and not in the
    previous one, used in the previous one and not in this one, and used in both but more than
    ``MeasureOptions.moved_px`` apart (the search latched onto another edge); a point is a sample of
    a feature in an image at one curve parameter, so these counts are only meaningful between rounds
    that reuse the samples (at the finest range); ``dropped_why``: why the dropped points were
    dropped (an association status, "rejected" by the robust stage, or "not visible"); ``frozen``:
    the accept/reject decisions of the previous round were kept; ``moved_most``: the parameter
    (``leaf.parameter``) that moved by ``change_sigma``; ``step``: the fraction of the adjustment's
    step that was taken (1, or 1/2, 1/4, ... where the full step left the part without a valid
    B-rep: :func:`_buildable_step`).
    """

    index: int
    range_px: float
    n_samples: int
    n_found: int
    n_rejected: int
    sigma0: float
    change_sigma: float
    counts: dict
    held: list
    n_used: int = 0
    n_added: int = 0
    n_dropped: int = 0
    n_moved: int = 0
    dropped_why: dict = field(default_factory=dict)
    frozen: bool = False
    moved_most: str = ""
    step: float = 1.0

    @property
    def n_changed(self) -> int:
        """Points whose assignment changed since the previous round (added, dropped or moved)."""
        return self.n_added + self.n_dropped + self.n_moved


def _estimator(name):
    from lp.robust import Huber, Tukey

    return {None: None, "tukey": Tukey(), "huber": Huber()}[name]


#: :func:`held_components` holds a parameter whose sensitivity per length (angles × the leaf's size)
#: is below this fraction of the best-determined parameter of the same leaf.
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
#: the largest as tied, and takes the first listed of them (:func:`_pivot_order`).
PIVOT_MARGIN = 1e-6


def _pivot_order(X, margin: float = PIVOT_MARGIN) -> list:
    """The column order of a QR decomposition of ``X`` with column pivoting (at each step the column
    with the largest norm after removing the columns taken before), except that columns within
    ``margin`` of the largest norm count as tied and the first of them (the lowest index) is taken.
    LAPACK's pivoting takes whichever of exactly tied columns round-off makes the larger: on the
    Table 11 object a hidden cylinder's X0, Y0, Z0 and radius each take 0.75 of the null space
    after the Jacobi scaling, its two tilts 0.5 each, and a 1e-9 px shift of the cameras held its
    radius and tilt_y instead of its Z0 and tilt_x (and the next rank check then one more
    parameter)."""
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
    """``(var, component name)`` of the free parameters to hold so that the problem is determined:
    parameters no observation touches (or only round-off does: :data:`WEAK_SENSITIVITY`), and one
    leading parameter (pivoted QR) per direction of the null space of the Jacobi-scaled reduced
    normal matrix (relative eigenvalue below ``rank_tol``).

    ``prefer``: ``(var, component name)`` pairs taken first, as long as each removes one more
    direction of the null space (:func:`measure` passes the components held in the previous round,
    so that the same null space is not held by a different choice of parameters each round). When
    there are more of them than directions, those that take the largest part in the null motions
    *measured in lengths* go first (pivoted QR with the angles scaled by the leaf's size,
    :func:`_physical_scale`), not those listed first. One outline of a cylinder tilted by 3° fixes
    the line it projects to; its shift across the line can be carried by X0 or, through the tilt,
    by a 19 times larger Z0. The cylinder held whole in one round and determined by that line in
    the next used to release the last-listed Z0 and ran 648 mm down its axis (Table 11, seed 31);
    now X0 or another shift is released and Z0 stays held. Parameters that take the same part in
    the null space (within :data:`PIVOT_MARGIN`) are taken in the order listed, not as round-off
    ranks them (:func:`_pivot_order`)."""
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
                piv = _pivot_order(np.linalg.qr(phys)[0][pref, :].T)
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
                chosen += [int(p) for p in _pivot_order(rest.T) if p not in chosen][: rest.shape[1]]
            for r in chosen:
                out.append(comps[r])
    return [(v, v.tangent_names[i]) for v, i in out]


def _presented(var, value, chart):
    from lp.kernels import present_function

    p, _ = present_function(var, chart)(np.asarray(value, float))
    return np.asarray(p, float).reshape(-1)


def _change_sigma(sol, old: Values, which: bool = False):
    """Largest |presented(new) − presented(old)| / σ over the free presented quantities (with
    ``which``: and the name ``"leaf.parameter"`` of that quantity)."""
    worst, name = 0.0, ""
    an = sol.analyzed
    for var in an.vars:
        if var not in old or not np.any(an.free_col[an.full_index(var)] >= 0):
            continue
        names, units, p, C, _ = sol.presented(var, scale_by_sigma0=True)
        q = _presented(var, old[var], var.chart(sol.values[var]))
        sd = np.sqrt(np.clip(np.diag(C), 0, None))
        ok = sd > 0
        if ok.any():
            z = np.where(ok, np.abs(p - q) / np.where(ok, sd, 1.0), 0.0)
            j = int(np.argmax(z))
            if z[j] > worst:
                worst, name = float(z[j]), f"{var.name}.{names[j]}"
    return (worst, name) if which else worst


def _buildable_step(part, old: Values, new: Values, halvings: int = 6):
    """``(values, step)``: ``new`` (step 1) when the part gives a valid B-rep with it, else the values
    a fraction 1/2, 1/4, ... of the way from ``old`` to ``new`` (ambient values interpolated linearly,
    rotations re-orthonormalised by the variable) for the largest fraction that does; ``(old, 0)``
    when none of ``halvings`` does. A round far from the images' edges (coarse range, poor start)
    can move a leaf so far that the booleans fail (a frustum 25 % off ate through its neighbour);
    the next round's association then starts from the shortened step instead of ending the run."""
    from lp.primitives import cad

    def builds(vals):
        try:
            cad.build_solid(part, vals)
            return True
        except ValueError:
            return False

    if builds(new):
        return new, 1.0
    f = 1.0
    for _ in range(int(halvings)):
        f *= 0.5
        trial = old.copy()
        for v in new:
            if v in old:
                trial[v] = v.check_value(np.asarray(old[v], float) + f * (np.asarray(new[v], float) - np.asarray(old[v], float)))
        if builds(trial):
            return trial, f
    return old, 0.0


def _part_values(part, initial):
    """(variables by leaf name, Values of every leaf) from the design and ``initial`` (Values, matched
    by leaf name, or {leaf name: ambient value})."""
    variables, design = part.variables()
    vals = Values({v: design[v].copy() for v in design})
    if initial is not None:
        for k, x in initial.items():
            name = getattr(k, "name", k)
            if name not in variables:
                raise MeasureError(f"initial values name '{name}', which is not a leaf of the part "
                                   f"(leaves: {', '.join(variables)})")
            v = variables[name]
            if not isinstance(k, str) and type(k) is type(v):  # keep the caller's variable
                del vals[v]
                variables[name] = v = k
            try:
                vals[v] = v.check_value(np.asarray(x, float))
            except ValueError as exc:
                raise MeasureError(f"initial value of '{name}': {exc}") from None
    return variables, vals


def perturb_part_values(part, values, rng, angle_deg: float = 3.0, fraction: float = 0.03, center=None,
                        rigid: bool = True):
    """Starting values a given amount off: the whole part turned by ``angle_deg`` about a random axis
    through ``center`` (default: the mean of the leaves' origins), moved by ``fraction`` × its size in a
    random direction and scaled by 1 ± ``fraction`` — the same rigid motion and scale for every leaf
    when ``rigid`` (flush faces stay flush, the B-rep keeps its topology), or independent per leaf.
    Returns Values keyed by the same variables."""
    from lp.primitives import cad, csg
    from lp.rotations import exp_so3

    leaves = cad.resolve_leaves(part, values)
    size = float(cad.Topology(cad.build_solid(part, values)).size())
    origin = np.mean([lf.t for lf in leaves], axis=0) if center is None else np.asarray(center, float)

    def motion():
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        return exp_so3(np.radians(angle_deg) * axis), fraction * size * d, 1.0 + fraction * rng.choice([-1.0, 1.0])

    Rg, dg, sg = motion()
    out = Values()
    for lf in leaves:
        if not rigid:
            Rg, dg, sg = motion()
            origin_l = lf.t
        else:
            origin_l = origin
        R = Rg @ lf.R
        t = origin_l + sg * (Rg @ (lf.t - origin_l)) + dg
        shape = {k: sg * v for k, v in lf.shape.items()}
        pl = csg.PlacedLeaf(lf.placed.name, lf.kind, shape, R, t, lf.placed.subtracted, lf.placed.path, lf.placed.leaf)
        cls = type(lf.var)
        val = csg.leaf_value(cls, pl)
        out[lf.var] = lf.var.check_value(val)
    return out


# ================================================================================================
# Overlays
# ================================================================================================


def _chains(q, key, step):
    o = np.argsort(key, kind="stable")
    q = q[o]
    if len(q) < 2:
        return []
    cut = np.flatnonzero(np.linalg.norm(np.diff(q, axis=0), axis=1) > step) + 1
    return [c for c in np.split(q, cut) if len(c) >= 2]


def model_polylines(part, features, camera, values, spacing_px: float = 2.0, lost=()) -> dict:
    """``{"edges": [...], "outlines": [...], "lost": [...]}`` image polylines (K, 2) of the visible
    model; the edges and outlines of the ``lost`` leaves (variables; :func:`lost_leaves`) go to
    "lost"."""
    vis = visible(part, features, camera, spacing_px, values, check_rays=True)
    lost = set(lost)
    out = {"edges": [], "outlines": [], "lost": []}
    for fs in vis.edges:
        if len(fs.t) >= 2:
            key = "lost" if lost & set(fs.feature.curve.vars) else "edges"
            out[key] += _chains(np.asarray(fs.q), np.asarray(fs.t), 2.5 * spacing_px)
    for o in vis.outlines:
        if len(o.q) >= 2:
            key = "lost" if o.curve is not None and lost & set(o.curve.vars) else "outlines"
            out[key] += _chains(np.asarray(o.q), np.arange(len(o.q)), 2.5 * spacing_px)
    return out


def draw_overlay(image, polylines: dict, inliers=None, rejected=None, scale: int = 1):
    """A BGR uint8 overlay: the image (gray), model edges in green, outlines in cyan, the edges and
    outlines of lost leaves (``polylines["lost"]``) in orange, inlier points as small blue dots and
    rejected points as red crosses (all with subpixel precision)."""
    import cv2

    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    if scale != 1:
        img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    sh = 4
    F = 1 << sh

    def fx(q):
        return np.round(((np.asarray(q, float) + 0.5) * scale - 0.5) * F).astype(np.int32)

    for key, color in (("edges", (60, 220, 60)), ("outlines", (230, 200, 40)), ("lost", (0, 140, 255))):
        pts = [fx(pl).reshape(-1, 1, 2) for pl in polylines.get(key, [])]
        if pts:
            cv2.polylines(img, pts, False, color, 1, cv2.LINE_AA, sh)
    if inliers is not None:
        for p in fx(inliers):
            cv2.circle(img, (int(p[0]), int(p[1])), int(1.5 * F * max(1, scale) / 2), (255, 120, 0), -1, cv2.LINE_AA, sh)
    if rejected is not None:
        r = int(3 * F * max(1, scale) / 2)
        for p in fx(rejected):
            x, y = int(p[0]), int(p[1])
            cv2.line(img, (x - r, y - r), (x + r, y + r), (0, 0, 255), 1, cv2.LINE_AA, sh)
            cv2.line(img, (x - r, y + r), (x + r, y - r), (0, 0, 255), 1, cv2.LINE_AA, sh)
    return img


# ================================================================================================
# The loop
# ================================================================================================


@dataclass
class MeasureResult:
    """What :func:`measure` found.

    ``values``: the adjusted part (Values of every leaf's variable; leaves the images do not touch
    keep their initial values); ``initial``; ``variables`` (leaf name → Var); ``solution`` (the
    final :class:`lp.solution.Solution`, ``solution.rejected`` the rejected points); ``associations``
    (per image, the last round's :class:`lp.image.association.ViewAssociation`); ``observations`` and
    ``where`` (per observation the track and sample indices it came from); ``held``
    (``(var, component)`` held at the initial value, and why); ``rounds`` (:class:`Round`);
    ``converged``: the loop ended stable (:attr:`stable`); ``message`` says so, in how many rounds,
    how many points changed in the last round and how far it moved the part.
    """

    part: object
    variables: dict
    initial: Values
    values: Values
    solution: object
    cameras: list
    views: list
    images: list
    features: list
    associations: list
    observations: list
    where: list
    held: list
    rounds: list
    converged: bool
    message: str
    names: list
    shared: dict = field(default_factory=dict)

    @property
    def stable(self) -> bool:
        """The association and adjustment ended stable (see :class:`MeasureOptions`)."""
        return bool(self.converged)

    @property
    def n_rounds(self) -> int:
        """Rounds run."""
        return len(self.rounds)

    @property
    def last_changed(self) -> int:
        """Points whose assignment changed in the last round (added, dropped or moved)."""
        return self.rounds[-1].n_changed if self.rounds else 0

    def held_sentences(self) -> list:
        """One sentence per held parameter: which, of which leaf, and why (one for the whole leaf when
        all its parameters are held for the same reason)."""
        out, whole = [], set()
        for var, comp, why in self.held:
            same = {c for v, c, w in self.held if v is var and w == why}
            if same == set(var.tangent_names):
                if (id(var), why) not in whole:
                    whole.add((id(var), why))
                    out.append(f"{var.label} is held whole ({why})")
            else:
                out.append(f"{comp} of {var.label} is held ({why})")
        return out

    def shared_sentences(self) -> list:
        """One sentence per edge not used because it is an edge of other leaves too (:func:`shared_edges`)."""
        return [f"{label} is not used: it lies on {' and '.join(repr(n) for n in leaves)} too (coincident "
                f"surfaces), so which leaf it shows cannot be told" for label, leaves in self.shared.items()]

    def report(self, truth: Values | None = None, scale_by_sigma0: bool = True):
        """The precision report (:class:`lp.report.Report`); held parameters are listed as undetermined,
        with the edges shared by two leaves (not used) that make some of them so."""
        rep = self.solution.report(truth=truth, scale_by_sigma0=scale_by_sigma0)
        rep.undetermined = list(rep.undetermined) + self.held_sentences() + self.shared_sentences()
        rep.message = f"{rep.message}; association: {self.message}"
        return rep

    def points(self, view_index: int):
        """(inlier points, rejected points) (K, 2) of one image in the final adjustment."""
        rejected = {(id(r.observation), r.row) for r in getattr(self.solution, "rejected", [])}
        inl, rej = [], []
        view = self.views[view_index]
        for obs in self.observations:
            if obs.view is not view:
                continue
            for i in range(obs.n):
                (rej if (id(obs), i) in rejected else inl).append(obs.q[i])
        return np.array(inl).reshape(-1, 2), np.array(rej).reshape(-1, 2)

    def overlay(self, view_index: int, scale: int = 1):
        """BGR overlay of the adjusted model on image ``view_index`` with the used and rejected points;
        the leaves lost in that view (:func:`lost_leaves`: shown, but not found) are drawn in orange."""
        a = self.associations[view_index]
        lost = lost_leaves(a, a.options.min_points)
        pl = model_polylines(self.part, self.features, self.cameras[view_index], self.values, lost=lost)
        inl, rej = self.points(view_index)
        return draw_overlay(self.images[view_index], pl, inl, rej, scale)

    def summary(self) -> dict:
        """Rounds, association counts (per image also its lost leaves, :func:`lost_leaves`) and held
        parameters as plain data (for JSON)."""
        return {
            "converged": self.converged,
            "stable": self.stable,
            "n_rounds": self.n_rounds,
            "last_changed": self.last_changed,
            "message": self.message,
            "rounds": [{"round": r.index, "range_px": r.range_px, "samples": r.n_samples, "found": r.n_found,
                        "rejected": r.n_rejected, "used": r.n_used, "added": r.n_added, "dropped": r.n_dropped,
                        "moved": r.n_moved, "dropped_why": r.dropped_why, "frozen": r.frozen,
                        "sigma0": r.sigma0, "change_sigma": r.change_sigma, "moved_most": r.moved_most,
                        "step": r.step, "status": r.counts} for r in self.rounds],
            "images": [{"name": n, "noise_gray": a.noise_gray, "status": a.counts(),
                        "lost_leaves": sorted(v.name for v in lost_leaves(a, a.options.min_points)),
                        "features": [{"feature": t.label, "kind": t.kind, **t.counts()} for t in a.tracks]}
                       for n, a in zip(self.names, self.associations)],
            "held": self.held_sentences(),
            "shared_edges": {label: list(leaves) for label, leaves in self.shared.items()},
            "rejected": len(getattr(self.solution, "rejected", [])),
        }

    def write(self, out_dir, stem: str = "part") -> dict:
        """Write per image ``overlay_<name>.png``, the adjusted part ``<stem>.step`` and
        ``measure.json`` (rounds, association, held) into ``out_dir``; returns the paths."""
        import json

        import cv2

        from lp.primitives.cad import export_step

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths = {}
        for i, name in enumerate(self.names):
            p = out / f"overlay_{name}.png"
            if not cv2.imwrite(str(p), self.overlay(i)):
                raise OSError(f"cannot write {p}")
            paths[f"overlay {name}"] = p
        p = out / f"{stem}.step"
        export_step(self.part, self.values, p)
        paths["step"] = p
        p = out / "measure.json"
        p.write_text(json.dumps(self.summary(), indent=2, default=float))
        paths["summary"] = p
        return paths


def background_under(image, alpha, sigma_px: float = 3.0, free: float = 0.02):
    """The background of an image extended under a foreground of coverage ``alpha`` (0..1):
    normalised convolution (Gaussian of ``sigma_px``) of the pixels with alpha below ``free``."""
    import cv2

    m = (np.asarray(alpha, float) < free).astype(float)
    num = cv2.GaussianBlur(np.asarray(image, float) * m, (0, 0), sigma_px, borderType=cv2.BORDER_REPLICATE)
    den = cv2.GaussianBlur(m, (0, 0), sigma_px, borderType=cv2.BORDER_REPLICATE)
    out = np.where(den > 1e-6, num / np.maximum(den, 1e-6), 0.0)
    return np.where(m > 0, image, out)


#: The widths (px) of the normalised convolutions that extend the background under the part: the
#: correction uses the middle one; the other two are the alternatives of the background test.
BACKGROUND_WIDTHS = (1.5, 3.0, 6.0)


def _noisy_offsets(synthetic, observed: ImageEvidence, opt: AssociationOptions, tracks, copies: int):
    """{track key: (mean offset, copies found) per found sample} of the samples searched in ``copies``
    copies of the synthetic image with white noise of the photograph's σ added (antithetic pairs, the
    same draws every call: a fixed-point iteration must not see new noise each round)."""
    rng = np.random.default_rng(20261212)
    sums = {tr.key: np.zeros(int(tr.found.sum())) for tr in tracks}
    counts = {tr.key: np.zeros(int(tr.found.sum())) for tr in tracks}
    noise = None
    for k in range(copies):
        if k % 2 == 0:
            noise = rng.normal(0.0, observed.noise_gray, size=np.shape(synthetic))
        ev = ImageEvidence(synthetic + (noise if k % 2 == 0 else -noise), opt.sigma, opt.edge_model,
                           noise_gray=observed.noise_gray)
        for tr in tracks:
            ok = tr.found
            if not ok.any():
                continue
            st, _, off, _, _ = search(ev, tr.q_model[ok], tr.normal[ok], options=opt)
            f = st == FOUND
            sums[tr.key][f] += off[f]
            counts[tr.key][f] += 1
    return {key: (np.where(counts[key] > 0, sums[key] / np.maximum(counts[key], 1), np.nan), counts[key])
            for key in sums}


def _correct_by_synthesis(assoc, synthetic, observed: ImageEvidence, opt: AssociationOptions, fallback=None,
                          background_tolerance: float | None = None, noisy_copies: int = 0):
    """Subtract the offsets found at the same samples in an image synthesised from the model.

    ``synthetic``: an image, or ``(part_image, alpha)``: the part alone on black and its (blurred)
    coverage, composited over the observed image (``part_image + (1 − alpha) · observed``) so that the
    synthetic edges have the photograph's own background next to them. ``fallback``: {(track key,
    t): offset} of an earlier round, used where the synthetic image shows no edge (otherwise such a
    sample is rejected with the synthetic status). Returns {(track key, t): offset} as applied.

    ``background_tolerance`` (with a ``(part_image, alpha)`` synthesis): the background under the
    blurred rim of the part is not seen, only extended from the free pixels around it
    (:func:`background_under`, width 3 px). The samples are searched again in two composites whose
    background is extended 1.5 and 6 px wide; a point whose correction changes by more than
    ``background_tolerance`` × its σ between them is rejected with the status "background" (in the
    frozen rounds, a point accepted earlier — in ``fallback`` — is kept). On a plain background the
    three agree; next to background texture they differ by up to half a pixel, an error the point's
    σ does not contain and which is common to a whole stretch of an outline.

    ``noisy_copies``: the offset subtracted is the mean of those found in that many noisy copies of
    the synthetic image (:func:`_noisy_offsets`) where at least half of them found the edge (the
    noise-free offset elsewhere): the locator's bias is that of a noisy image.

    Each point's σ becomes the one propagated (from the photograph's noise σ) through the synthetic,
    noise-free response at its sample, where that image shows the edge. The σ propagated through the
    photograph's own noisy response depends on the noise that also moved the point: on the sphere of
    tests/test_measure.py (blur 1, noise 3) points found further inwards had the smaller σ
    (correlation of offset and weight −0.09 and −0.19 in its two views), which pulled the weighted
    adjustment inwards by 0.007-0.015 px and the sphere's radius by −1 σ
    (benchmarks/point_weights.py)."""
    fallback = fallback or {}
    applied = {}
    alternatives = []
    if isinstance(synthetic, tuple):
        part_img, alpha = (np.asarray(x, float) for x in synthetic)
        lo, mid, hi = BACKGROUND_WIDTHS
        synthetic = part_img + (1.0 - alpha) * background_under(observed.gray, alpha, mid)
        if background_tolerance is not None:
            alternatives = [ImageEvidence(part_img + (1.0 - alpha) * background_under(observed.gray, alpha, w),
                                          opt.sigma, opt.edge_model, noise_gray=observed.noise_gray) for w in (lo, hi)]
    ev = ImageEvidence(synthetic, opt.sigma, opt.edge_model, noise_gray=observed.noise_gray)
    noisy = _noisy_offsets(synthetic, observed, opt, assoc.tracks, noisy_copies) if noisy_copies > 0 else {}
    for tr in assoc.tracks:
        ok = tr.found
        if not ok.any():
            continue
        st, q, off, _, sig_syn = search(ev, tr.q_model[ok], tr.normal[ok], options=opt)
        # the point's σ from the noise-free synthetic response (see the docstring)
        tr.sigma_px[np.flatnonzero(ok)[st == FOUND]] = sig_syn[st == FOUND]
        if tr.key in noisy:  # the noisy copies' mean offset, where most of them found the edge
            mean, n = noisy[tr.key]
            use = (st == FOUND) & (n >= 0.5 * noisy_copies)
            off = np.where(use, mean, off)
        idx = np.flatnonzero(ok)
        spread = np.zeros(len(idx))
        for alt in alternatives:
            st_a, _, off_a, _, _ = search(alt, tr.q_model[ok], tr.normal[ok], options=opt)
            both = (st == FOUND) & (st_a == FOUND)
            spread = np.maximum(spread, np.where(both, np.abs(off_a - off), 0.0))
        for m, i in enumerate(idx):
            key = (tr.key, float(tr.t[i]))
            if st[m] != FOUND and key in fallback:
                st[m], off[m] = FOUND, fallback[key]
            elif (st[m] == FOUND and alternatives and key not in fallback
                  and spread[m] > background_tolerance * tr.sigma_px[i]):
                st[m] = BACKGROUND
            if st[m] == FOUND:
                applied[key] = float(off[m])
        good = st == FOUND
        tr.q[idx[good]] -= off[good, None] * tr.normal[idx[good]]
        tr.offset[idx[good]] -= off[good]
        tr.status[idx[~good]] = st[~good]
    return applied


def lost_leaves(assoc, min_points: int, min_no_edge: int = 3) -> set:
    """The leaves (variables) that ``assoc`` (one view) shows but did not find: none of the tracks
    that involve the leaf has ``min_points`` found points, and together they have at least
    ``min_no_edge`` samples searched with no edge there (crowded or ambiguous samples are no evidence
    either way). The model of such a leaf is not where the photograph has it."""
    leaves = {}
    for tr in assoc.tracks:
        for v in tr.curve.vars:
            f, n = leaves.get(v, (0, 0))
            leaves[v] = (max(f, int(tr.found.sum())), n + int(np.sum(tr.status == NO_EDGE)))
    return {v for v, (f, n) in leaves.items() if f < min_points and n >= min_no_edge}


def _leaf_curves_px(var, value, camera, n: int = 1000) -> np.ndarray:
    """Image points (K, 2) along all the edges and outlines of the leaf alone (no hidden-line
    removal: the CSG part's visible edges of a misplaced leaf include ones that are no feature, such
    as the uncovered part of a rim under another leaf)."""
    C = camera.pose.C_world
    out = []
    for curve in list(var.edges()) + list(var.outlines()):
        try:
            lo, hi = curve.t_range([value], center=C)
        except ValueError:  # a curve without bounds
            continue
        if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
            continue
        P = curve.points_np([value], np.linspace(lo, hi, n), center=C)
        front = camera.pose.to_cam(P)[:, 2] > 0
        if front.any():
            out.append(camera.project(P[front]))
    return np.concatenate(out) if out else np.zeros((0, 2))


def _mark_near_lost(assoc, lost: set, values, distance: float) -> int:
    """Reject (status "near a lost leaf") the found samples of the tracks not involving a ``lost``
    leaf that lie within ``distance`` px of any edge or outline of a lost leaf (:func:`_leaf_curves_px`):
    their search window and, with a synthesis, the synthetic image around them show a leaf drawn where
    the photograph has none. Returns the number rejected."""
    if not lost:
        return 0
    pts = np.concatenate([_leaf_curves_px(v, values[v], assoc.camera) for v in lost])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if not len(pts):
        return 0
    from scipy.spatial import cKDTree

    tree = cKDTree(pts)
    n = 0
    for tr in assoc.tracks:
        if lost & set(tr.curve.vars) or not tr.found.any():
            continue
        idx = np.flatnonzero(tr.found)
        d, _ = tree.query(tr.q_model[idx], distance_upper_bound=distance)
        bad = idx[d < distance]
        tr.status[bad] = NEAR_LOST
        tr.q[bad] = np.nan
        n += len(bad)
    return n


def shared_edges(features) -> dict:
    """{feature label: names of the other leaves} of the edges that also lie on the surfaces of
    leaves their curve does not involve (:attr:`lp.primitives.cad.EdgeFeature.on`: coincident surfaces
    included). The frustum of Table 11 stands on cylinder 1 with the same radius: its base circle is
    cylinder 1's top rim as well, and the crease there is as much a measure of the cylinder as of the
    frustum's base. Such an edge cannot be attributed to one leaf."""
    out = {}
    for f in features:
        mine = {v.name for v in f.curve.vars}
        others = sorted({getattr(s.owner, "name", None) for s in getattr(f, "on", ())} - mine - {None})
        if others:
            out[f.label] = others
    return out


def _mark_shared(assoc, shared: dict) -> int:
    """Reject (status "shared by two leaves") the found samples of the tracks of ``shared`` edges."""
    n = 0
    for tr in assoc.tracks:
        if tr.key in shared and tr.found.any():
            idx = np.flatnonzero(tr.found)
            tr.status[idx] = SHARED
            tr.q[idx] = np.nan
            n += len(idx)
    return n


def _camera_variables(cameras, names):
    from lp.observations import View
    from lp.variables import IntrinsicsVar, PoseVar

    views, vals = [], Values()
    for cam, n in zip(cameras, names):
        iv, pv = IntrinsicsVar(n), PoseVar(n)
        vals[iv] = IntrinsicsVar.value_from(cam.intrinsics)
        vals[pv] = PoseVar.value_from_pose(cam.pose)
        views.append(View(n, iv, pv, cam.intrinsics.width, cam.intrinsics.height))
    return views, vals


def _used_points(obs, ids, where, sol):
    """({point key: (found position, search normal)} of the points the solution used, {key: reason}
    of the rejected points)."""
    rej = {(id(r.observation), r.row): r.reason for r in getattr(sol, "rejected", [])}
    used, rejected = {}, {}
    for o, keys, (tr, idx) in zip(obs, ids, where):
        for i, key in enumerate(keys):
            if (id(o), i) in rej:
                rejected[key] = rej[(id(o), i)]
            else:
                used[key] = (np.asarray(o.q[i], float), np.asarray(tr.normal[idx[i]], float))
    return used, rejected


def _sample_status(assocs) -> dict:
    """{point key: association status name} of every sample of every track."""
    from lp.image.association import STATUS

    out = {}
    for j, a in enumerate(assocs):
        for tr in a.tracks:
            for t, st in zip(tr.t, tr.status):
                out[(j, tr.key, float(t))] = STATUS[int(st)]
    return out


def _average_frozen(assoc, j: int, history: dict) -> None:
    """In the frozen rounds, each found point (and its σ) becomes the mean of what the searches of
    the frozen rounds so far found for it (``history``: {point key: [Σ q, Σ σ, count]}, updated)."""
    for tr in assoc.tracks:
        for i in np.flatnonzero(tr.found):
            key = (j, tr.key, float(tr.t[i]))
            h = history.setdefault(key, [np.zeros(2), 0.0, 0])
            h[0] = h[0] + tr.q[i]
            h[1] += float(tr.sigma_px[i])
            h[2] += 1
            q = h[0] / h[2]
            tr.offset[i] += float(np.dot(q - tr.q[i], tr.normal[i]))
            tr.q[i] = q
            tr.sigma_px[i] = h[1] / h[2]


def _solve_frozen(an, values, obs, ids, rejected_keys, snooping: bool, alpha0: float, options):
    """The adjustment of a frozen round: the points rejected in the previous round (``rejected_keys``,
    {key: reason}) stay rejected (weight 0), the others start accepted (weight 1; no reweighting, so the decisions
    cannot flip back), and data snooping may still reject a point whose w-test now fails. Returns the
    Solution with ``rejected`` as :func:`lp.robust.solve_robust` gives it."""
    from lp.robust import Rejection, row_statistics, baarda_critical, snoop

    weights = {}
    for o, keys in zip(obs, ids):
        weights[o] = np.array([0.0 if key in rejected_keys else 1.0 for key in keys])
        an.set_weights(o, weights[o])
    sol = an.solve(values, options)
    crit = baarda_critical(alpha0)
    new = []
    if snooping:
        limit = sum(o.n for o in obs) // 2 - sum(int((w == 0).sum()) for w in weights.values())
        sol, new = snoop(an, sol, weights, crit, limit, options)
    owners, rows, w, labels = row_statistics(sol)
    stat = {(id(o), int(r)): (float(x), str(lb)) for o, r, x, lb in zip(owners, rows, w, labels)}
    kept = []
    for o, keys in zip(obs, ids):
        for i in np.flatnonzero(weights[o] == 0):
            if any(r.observation is o and r.row == i for r in new):
                continue
            x, lb = stat.get((id(o), int(i)), (float("nan"), o.label))
            why = rejected_keys[keys[i]]
            kept.append(Rejection(o, int(i), lb, x, why if why.endswith("(decision kept)") else f"{why} (decision kept)"))
    sol.rejected = kept + new
    return sol


def measure(part, cameras, images, initial=None, options: MeasureOptions | None = None, names=None,
            progress: bool = False) -> MeasureResult:
    """Measure a CSG ``part`` in ``images`` (one per camera of ``cameras``, lp Cameras, held fixed)
    from ``initial`` values (default: the part's design). See the module docstring."""
    from lp.primitives import cad
    from lp.robust import solve_robust

    opt = options or MeasureOptions()
    cameras = list(cameras)
    images = list(images)
    if len(cameras) != len(images):
        raise MeasureError(f"{len(images)} images for {len(cameras)} cameras: give one camera per image")
    if not images:
        raise MeasureError("no images")
    names = list(names) if names is not None else [c.name or f"image{i}" for i, c in enumerate(cameras)]
    variables, vals = _part_values(part, initial)
    initial_vals = vals.copy()
    _, design0 = part.variables()
    design = Values({variables[v.name]: x for v, x in design0.items()})
    try:
        feats = cad.identify_edges(part, vals, strict=False).features
    except ValueError as exc:
        raise MeasureError(f"the part cannot be built with its initial values: {exc}") from None
    feats = extend_features(feats, opt.t_margin)
    shared = shared_edges(feats) if opt.shared_edges else {}
    views, cam_vals = _camera_variables(cameras, names)
    cam_fixed = [v.intrinsics for v in views] + [v.pose for v in views]
    aopt0 = opt.association
    evid = [ImageEvidence(im, aopt0.sigma, aopt0.edge_model, aopt0.noise_gray, name=n) for im, n in zip(images, names)]
    requested = []
    for item in opt.hold:
        leaf, comps = (item, None) if isinstance(item, str) else (item[0], item[1])
        if leaf not in variables:
            raise MeasureError(f"hold: '{leaf}' is not a leaf of the part (leaves: {', '.join(variables)})")
        var = variables[leaf]
        for c in (var.tangent_names if comps is None else ([comps] if isinstance(comps, str) else comps)):
            if c not in var.tangent_names:
                raise MeasureError(f"hold: {var.label} has no parameter '{c}' (it has {', '.join(var.tangent_names)})")
            requested.append((var, c, f"by request; {opt.held_at} value"))
    rounds, sol, assocs, obs, where, fine_changes, held = [], None, [], [], [], [], []
    converged, message = False, f"not stable after {opt.max_rounds} rounds"
    frozen, frozen_from, prev_used, prev_rejected = False, None, {}, {}
    corrections, history = [None] * len(images), {}
    bar = None
    if progress:  # a bar only when stderr is a terminal (lp.progress)
        from lp.progress import progress as progress_bar

        bar = progress_bar(total=opt.max_rounds, desc="measure", unit="round", leave=False)
    try:
        for k in range(opt.max_rounds):
            R = float(opt.ranges_px[min(k, len(opt.ranges_px) - 1)])
            finest = k >= len(opt.ranges_px) - 1
            aopt = replace(aopt0, range_px=R)
            prev = assocs
            assocs = []
            same_samples = bool(finest and prev and all(a.range_px == R for a in prev))
            if same_samples and not frozen and (opt.freeze or rounds[-1].change_sigma < opt.freeze_sigma):
                frozen, frozen_from = True, k + 1
            for j, (ev, cam, n) in enumerate(zip(evid, cameras, names)):
                anchors = prev[j].anchors() if same_samples else None
                statuses = prev[j].statuses() if frozen else None
                positions = prev[j].positions() if frozen else None
                a = associate(ev, cam, part, vals, feats, aopt, name=n, anchors=anchors, statuses=statuses,
                              positions=positions)
                if shared:
                    _mark_shared(a, shared)
                if opt.near_lost_px is not None and finest:
                    _mark_near_lost(a, lost_leaves(a, aopt.min_points), vals, R + opt.near_lost_px)
                if opt.synthesize is not None and finest:
                    fallback = corrections[j] if frozen else None
                    corrections[j] = _correct_by_synthesis(a, opt.synthesize(cam, vals), ev, aopt, fallback,
                                                           opt.background_tolerance, opt.synthesis_noise_copies)
                if frozen and opt.average_frozen:
                    _average_frozen(a, j, history)
                assocs.append(a)
            obs, where, ids = [], [], []
            for j, (a, view) in enumerate(zip(assocs, views)):
                o, w = a.observations(view)
                obs += o
                where += w
                ids += [[(j, tr.key, float(t)) for t in tr.t[idx]] for tr, idx in w]
            if not obs:
                raise MeasureError(f"round {k + 1}: no edge of the part was found in any image within "
                                   f"{R:g} px of its projection (are the cameras and initial values right?)")
            allv = cam_vals.copy()
            allv.update(vals)

            present = {v for o in obs for v in o.global_vars()}

            def analyzed():
                # a camera none of whose points survived is not in the problem at all
                fixed = [v for v in cam_fixed if v in present] + [(v, c) for v, c, _ in held if v in present]
                return Problem(obs, fixed=fixed).analyze()

            auto_before = [(v, c) for v, c, why in held if why.startswith("not determined")]
            held = list(requested)
            if frozen:  # the holds of the previous round stand
                held += [(v, c, why) for v, c, why in rounds_held if (v, c, why) not in held]
            # a leaf none of whose edges and outlines was found is held whole where it is, and said so
            for v in variables.values():
                if v not in present:
                    held += [(v, c, "no edge or outline of it was found; value of the previous round")
                             for c in v.tangent_names if not any(h[0] is v and h[1] == c for h in held)]
            if opt.held_at == "design" and k == 0:
                for v, c, _ in requested:
                    j = v.additive[v.tangent_names.index(c)]
                    if j is not None:
                        vals[v] = vals[v].copy()
                        vals[v][j] = design[v][j]
                        allv[v] = vals[v]
            an = analyzed()
            if opt.auto_hold:
                for _ in range(10):
                    new = held_components(an, allv, opt.hold_rank_tol, prefer=auto_before)
                    if not new:
                        break
                    held += [(v, c, f"not determined by the visible edges and outlines; {opt.held_at} value")
                             for v, c in new]
                    if opt.held_at == "design":
                        for v, c in new:
                            j = v.additive[v.tangent_names.index(c)]
                            if j is not None:
                                vals[v] = vals[v].copy()
                                vals[v][j] = design[v][j]
                            elif (v, c) not in auto_before:  # a rotation component: the design's orientation
                                vals[v] = with_rotation_of(v, vals[v], design[v])
                            allv[v] = vals[v]
                    an = analyzed()
            sol = None
            if frozen:
                try:
                    sol = _solve_frozen(an, allv, obs, ids, prev_rejected, opt.snooping, opt.alpha0, opt.solve)
                except UndeterminedError:
                    sol = None  # a feature lost its last used point: judge this round afresh
            for attempt in range(0 if sol is not None else 5):
                try:
                    sol = solve_robust(an, allv, _estimator(opt.estimator), snooping=opt.snooping and finest,
                                       alpha0=opt.alpha0, options=opt.solve)
                    break
                except UndeterminedError as exc:
                    # the robust stage rejected every point of a feature: hold what that leaves undetermined
                    new = held_components(an, allv, opt.hold_rank_tol) if attempt < 4 else []
                    if not new and attempt < 4:  # undetermined only with the robust weights
                        new = [c for c in exc.components if all(c != (v, n) for v, n, _ in held)]
                    if not new:
                        raise MeasureError(f"round {k + 1}: {exc}") from None
                    held += [(v, c, "its points were all rejected as outliers; value of the previous round")
                             for v, c in new]
                    an = analyzed()
                except ProblemError as exc:
                    raise MeasureError(f"round {k + 1}: {exc}") from None
            change, moved_most = _change_sigma(sol, vals, which=True)
            new_vals = vals.copy()
            for v in an.vars:
                if v in vals:
                    new_vals[v] = sol.values[v]
            vals, step = _buildable_step(part, vals, new_vals)
            if step == 0.0:
                raise MeasureError(f"round {k + 1}: the adjustment moved the part to values where it does not "
                                   f"give a valid B-rep, and so did every shortened step (down to 1/64)")
            counts = {}
            for a in assocs:
                for key, c in a.counts().items():
                    counts[key] = counts.get(key, 0) + c
            rounds_held = list(held)
            used, rejected_ids = _used_points(obs, ids, where, sol)
            if same_samples:
                added = [key for key in used if key not in prev_used]
                dropped = [key for key in prev_used if key not in used]
                # another edge: the point moved across its feature (along it, its sample slides with the model)
                moved = sum(1 for key, (q, nrm) in used.items()
                            if key in prev_used and abs(float(np.dot(q - prev_used[key][0], nrm))) > opt.moved_px)
            else:  # new samples: every point is new
                added, dropped, moved = list(used), list(prev_used), 0
            why = {}
            if same_samples:
                status = _sample_status(assocs)
                for key in dropped:
                    r = ("rejected" if key in rejected_ids else
                         "too few points on its feature" if status.get(key) == "found" else
                         status.get(key, "not visible"))
                    why[r] = why.get(r, 0) + 1
            rounds.append(Round(k + 1, R, sum(len(t.t) for a in assocs for t in a.tracks), sum(o.n for o in obs),
                                len(sol.rejected), sol.sigma0, change, counts, [f"{c} of {v.label}" for v, c, _ in held],
                                n_used=len(used), n_added=len(added), n_dropped=len(dropped), n_moved=moved,
                                dropped_why=why, frozen=frozen, moved_most=moved_most, step=step))
            prev_used, prev_rejected = used, rejected_ids
            last = rounds[-1]
            if bar is not None:
                bar.update(1)
                bar.set_postfix(range=f"{R:g}px", points=rounds[-1].n_found, sigma0=f"{sol.sigma0:.2f}",
                                change=f"{change:.2g}σ")
            in_words = (f"{last.n_changed} of {last.n_used} points changed in the last round, which moved the part "
                        f"by {change:.2g} σ" + (f"; decisions frozen from round {frozen_from}" if frozen else ""))
            if same_samples and change < opt.stable_sigma and last.n_changed <= opt.stable_fraction * last.n_used:
                converged, message = True, f"stable after {k + 1} rounds: {in_words}"
                break
            message = f"not stable after {k + 1} rounds: {in_words}"
            if finest:
                fine_changes.append(change)
                if len(fine_changes) > opt.patience and min(fine_changes[-opt.patience:]) >= min(fine_changes[:-opt.patience]):
                    message = (f"not stable after {k + 1} rounds (no smaller change in the last {opt.patience}): "
                               f"{in_words}")
                    break
    finally:
        if bar is not None:
            bar.close()
    return MeasureResult(part, variables, initial_vals, vals, sol, cameras, views, images, feats, assocs, obs, where,
                         held, rounds, converged, message, names, shared)


def with_rotation_of(var, value, design):
    """``value`` with the rotation (the non-additive part of the ambient value) of ``design``."""
    out = np.asarray(design, float).copy()
    for j in range(var.tangent_dim):
        k = var.additive[j]
        if k is not None:
            out[k] = value[k]
    return var.check_value(out)
