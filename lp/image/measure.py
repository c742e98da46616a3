"""The measuring loop: a CSG part measured in calibrated images by association and robust adjustment,
coarse to fine.

:func:`measure` takes a CSG part (:mod:`lp.primitives.csg`), its initial values (default: the design),
calibrated and oriented cameras (:class:`lp.camera.Camera`, held fixed), one image per camera and
:class:`MeasureOptions`. Before the first round the part's edge features are identified on the initial
values (:func:`lp.primitives.cad.identify_edges`; re-clipped by the hidden-line removal of the current
shape in every round), their open t-ranges extended by ``t_margin`` (:func:`lp.image.association.extend_features`),
and the edges that lie on two leaves found (:func:`lp.image.leaves.shared_edges`). Round ``k`` searches
within ``ranges_px[k]`` px (the last range repeated) and has four stages:

1. **associate**: in every image the visible edges and outlines of the part at its current values are
   projected and searched for along their normals (:func:`lp.image.association.associate`; at the finest
   range on the previous round's samples, the same curve parameters re-projected). The points of shared
   edges are not used; at the finest range those near a lost leaf are not used either
   (:mod:`lp.image.leaves`), and with ``synthesize`` the points are corrected by synthesis
   (:func:`lp.image.synthesis.correct_by_synthesis`).
2. **hold**: the parameters held at their values, each with a :class:`lp.image.holds.HoldReason`: those
   of ``hold``, every parameter of a leaf of which no point was found (held whole where it is), and with
   ``auto_hold`` those the points do not determine (:func:`lp.image.holds.held_components`, preferring
   the previous round's); ``held_at="design"`` moves the held components to the design's values.
3. **solve**: the points, :class:`lp.observations.CurvePoints` of their features' curves with the a
   priori σ propagated from the image noise, adjust the part's free parameters (cameras and holds fixed)
   by :func:`lp.robust.solve_robust` (``estimator`` by IRLS, Baarda's data snooping at the finest range).
   When the robust stage leaves a parameter undetermined it is held (its points were all rejected) and
   the round solved again. A solution that leaves the part without a valid B-rep is shortened to the
   largest of 1/2 … 1/64 of the step that builds (:attr:`Round.step`).
4. **log**: a :class:`Round` (points found, used, added, dropped and why, moved; σ0; the largest change
   in σ and of which parameter; the holds). The loop stops when the round is **stable** (at the finest
   range, on the same samples as the previous round, at most ``stable_fraction`` of the used points
   changed and the part moved by less than ``stable_sigma`` σ), when ``patience`` finest rounds gave no
   smaller change, or after ``max_rounds``.

**Frozen rounds**: at the finest range, once a round moved the part by less than ``freeze_sigma`` σ
(at once with ``freeze``), every later round keeps the previous round's accept/reject decisions: the
association statuses and positions, the robust stage's rejections (no reweighting; data snooping may
still reject), the holds, and the synthesis correction where the synthetic image shows no edge; with
``average_frozen`` each point and its σ is the mean of its searches since the freeze.

Returns a :class:`MeasureResult`. Raises :class:`MeasureError` when the images do not give a measurement
(their number is not the cameras', there are none, no edge is found in a round, the adjustment fails,
no shortened step builds), when the initial values or ``hold`` name what is not in the part, or when
the part does not build with its initial values; :class:`MeasureOptions` raises ValueError on bad
ranges or estimator.

Why the loop is built so (the cycles it had, the seeds where the part ran away, the variants tried):
docs/measure-notes.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from lp.image.association import AssociationOptions, ImageEvidence, associate, extend_features
from lp.image.holds import Hold, HoldReason, held_components, held_value
from lp.image.leaves import lost_leaves, mark_near_lost, mark_shared, shared_edges
from lp.image.overlays import draw_overlay, model_polylines
from lp.image.synthesis import correct_by_synthesis
from lp.errors import LpError, ProblemError, UndeterminedError
from lp.outputs import FileStems, safe_stem
from lp.problem import Problem, SolveOptions
from lp.variables import Values

__all__ = ["MeasureOptions", "MeasureResult", "MeasureError", "Round", "measure", "perturb_part_values"]


class MeasureError(LpError):
    """The images do not give a measurement (no edge found, nothing determined...)."""


@dataclass
class MeasureOptions:
    """Settings of :func:`measure` (the stages they act on: the module docstring)."""

    #: the coarse-to-fine search ranges (px); the last one is repeated until stable
    ranges_px: tuple = (16.0, 8.0, 4.0)
    #: rounds at most
    max_rounds: int = 10
    #: the edge search settings (its ``range_px`` is set per round)
    association: AssociationOptions = field(default_factory=AssociationOptions)
    #: the robust estimator of every round: "tukey", "huber" or None
    estimator: str | None = "tukey"
    #: Baarda's data snooping at the finest range
    snooping: bool = True
    #: the significance level of the data snooping's w-test
    alpha0: float = 0.001
    #: held by request: ``(leaf name, component)`` or ``(leaf name, [components])`` pairs, or leaf
    #: names (the whole leaf)
    hold: tuple = ()
    #: hold what the visible edges and outlines do not determine (:func:`lp.image.holds.held_components`)
    auto_hold: bool = True
    #: the relative eigenvalue below which a direction counts as undetermined
    hold_rank_tol: float = 1e-9
    #: extension of the features' open t-ranges (:func:`lp.image.association.extend_features`)
    t_margin: float = 0.1
    #: stable: the last round moved the part by less than this many σ ...
    stable_sigma: float = 0.5
    #: the value the held components keep: "initial" (the start's) or "design" (the design value of an
    #: additive component, the design's orientation for an automatically held rotation component)
    held_at: str = "initial"
    #: finest rounds without a smaller change after which the loop stops as not stable
    patience: int = 3
    #: freeze the decisions at the first repeated finest round, whatever the change
    freeze: bool = False
    #: at the finest range, freeze the decisions once a round moved the part by less than this many σ
    freeze_sigma: float = 5.0
    #: in the frozen rounds each point (and its σ) is the mean of its searches since the freeze
    average_frozen: bool = True
    #: ... and at most this fraction of the used points changed (added, dropped or moved)
    stable_fraction: float = 0.01
    #: a point moved when it is this many px across its feature from where the previous round found it
    moved_px: float = 1.0
    #: ``f(camera, values) -> image`` or ``(part_image, alpha)``: the synthesis of the correction
    #: (:func:`lp.image.synthesis.correct_by_synthesis`, at the finest range); None: no correction
    synthesize: object = None
    #: with a ``(part_image, alpha)`` synthesis, reject points whose correction moves by more than this ×
    #: their σ when the background under the part is extended otherwise; None: no test
    background_tolerance: float | None = 0.5
    #: at the finest range, reject the points within the search range plus this many px of a lost leaf's
    #: edges and outlines (:func:`lp.image.leaves.mark_near_lost`); None: no test
    near_lost_px: float | None = 3.0
    #: do not use the points of edges that lie on the surfaces of other leaves too
    #: (:func:`lp.image.leaves.shared_edges`); False: use them as edges of their curve's leaves
    shared_edges: bool = True
    #: the correction is the mean offset found in this many copies of the synthetic image with the
    #: photograph's noise added (0: the noise-free image only)
    synthesis_noise_copies: int = 4
    #: the solver's options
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
        """One sentence per edge not used because it is an edge of other leaves too
        (:func:`lp.image.leaves.shared_edges`)."""
        return [f"{label} is not used: it lies on {' and '.join(repr(n) for n in leaves)} too (coincident "
                f"surfaces), so which leaf it shows cannot be told" for label, leaves in self.shared.items()]

    def images_without_edges(self) -> list:
        """The names of the images none of whose points is used in the final adjustment (no edge of
        the part was found in them, or every point found was rejected), in image order."""
        return [n for i, n in enumerate(self.names) if not len(self.points(i)[0])]

    def warnings(self) -> list:
        """One sentence per image without edges (:meth:`images_without_edges`): the result then rests
        on the other images only."""
        return [f"image '{n}' holds no edge of the part: none of its points is used, the result rests on the "
                "other images" for n in self.images_without_edges()]

    def report(self, truth: Values | None = None, scale_by_sigma0: bool = True):
        """The precision report (:class:`lp.report.Report`); held parameters are listed as undetermined,
        with the edges shared by two leaves (not used) that make some of them so; the message ends
        with the association's and with ``warning: ...`` per sentence of :meth:`warnings`."""
        rep = self.solution.report(truth=truth, scale_by_sigma0=scale_by_sigma0)
        rep.undetermined = list(rep.undetermined) + self.held_sentences() + self.shared_sentences()
        rep.message = "; ".join([f"{rep.message}; association: {self.message}"]
                                + [f"warning: {w}" for w in self.warnings()])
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
        the leaves lost in that view (:func:`lp.image.leaves.lost_leaves`: shown, but not found) are drawn in orange."""
        a = self.associations[view_index]
        lost = lost_leaves(a, a.options.min_points)
        pl = model_polylines(self.part, self.features, self.cameras[view_index], self.values, lost=lost)
        inl, rej = self.points(view_index)
        return draw_overlay(self.images[view_index], pl, inl, rej, scale)

    def summary(self) -> dict:
        """Rounds, association counts (per image also its lost leaves, :func:`lp.image.leaves.lost_leaves`), held
        parameters and :meth:`warnings` as plain data (for JSON)."""
        return {
            "converged": self.converged,
            "stable": self.stable,
            "n_rounds": self.n_rounds,
            "last_changed": self.last_changed,
            "message": self.message,
            "warnings": self.warnings(),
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
        ``measure.json`` (rounds, association, held) into ``out_dir``; returns the paths (keys
        ``overlay NAME``, ``step``, ``summary``). ``<name>`` and ``<stem>`` are
        :class:`lp.outputs.FileStems` stems of the image names and ``stem``: safe (a camera named
        ``x/../../y`` writes ``overlay_x__..__..__y.png`` inside ``out_dir``) and unique."""
        import json

        import cv2

        from lp.primitives.cad import export_step

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths, overlays = {}, FileStems()
        for i, name in enumerate(self.names):
            p = out / f"overlay_{overlays.stem(name)}.png"
            if not cv2.imwrite(str(p), self.overlay(i)):
                raise OSError(f"cannot write {p}")
            paths[f"overlay {name}"] = p
        p = out / f"{safe_stem(stem, default='part')}.step"
        export_step(self.part, self.values, p)
        paths["step"] = p
        p = out / "measure.json"
        p.write_text(json.dumps(self.summary(), indent=2, default=float))
        paths["summary"] = p
        return paths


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


class _Run:
    """One run of :func:`measure`: what stays fixed (part, cameras, evidence, features, the holds by
    request) and the state carried from round to round. :meth:`round` runs one round in its four
    stages, :meth:`associate`, :meth:`hold`, :meth:`solve` and :meth:`log`; :meth:`result` is the
    :class:`MeasureResult` of the rounds run."""

    def __init__(self, part, cameras, images, initial, opt: MeasureOptions, names):
        from lp.primitives import cad

        self.opt = opt
        self.part = part
        self.cameras = list(cameras)
        self.images = list(images)
        if len(self.cameras) != len(self.images):
            raise MeasureError(f"{len(self.images)} images for {len(self.cameras)} cameras: "
                               f"give one camera per image")
        if not self.images:
            raise MeasureError("no images")
        self.names = list(names) if names is not None else [c.name or f"image{i}" for i, c in enumerate(self.cameras)]
        self.variables, self.vals = _part_values(part, initial)
        self.initial = self.vals.copy()
        _, design0 = part.variables()
        self.design = Values({self.variables[v.name]: x for v, x in design0.items()})
        try:
            feats = cad.identify_edges(part, self.vals, strict=False).features
        except ValueError as exc:
            raise MeasureError(f"the part cannot be built with its initial values: {exc}") from None
        self.features = extend_features(feats, opt.t_margin)
        self.shared = shared_edges(self.features) if opt.shared_edges else {}
        self.views, self.cam_vals = _camera_variables(self.cameras, self.names)
        self.cam_fixed = [v.intrinsics for v in self.views] + [v.pose for v in self.views]
        a = opt.association
        self.evidence = [ImageEvidence(im, a.sigma, a.edge_model, a.noise_gray, name=n)
                         for im, n in zip(self.images, self.names)]
        self.requested = self._requested_holds()
        # carried from round to round
        self.rounds = []
        self.solution = None
        self.assocs, self.obs, self.where, self.ids = [], [], [], []
        self.present = set()  # the variables the round's observations involve
        self.held = []  # the round's Holds
        self.fine_changes = []  # change_sigma of the finest rounds
        self.frozen, self.frozen_from = False, None
        self.prev_used, self.prev_rejected = {}, {}
        self.corrections = [None] * len(self.images)  # per image, the synthesis offsets applied
        self.history = {}  # the searches of the frozen rounds (_average_frozen)
        self.converged, self.message = False, f"not stable after {opt.max_rounds} rounds"

    def _requested_holds(self) -> list:
        """The Holds of ``MeasureOptions.hold``; MeasureError for an unknown leaf or parameter."""
        out = []
        for item in self.opt.hold:
            leaf, comps = (item, None) if isinstance(item, str) else (item[0], item[1])
            if leaf not in self.variables:
                raise MeasureError(f"hold: '{leaf}' is not a leaf of the part (leaves: {', '.join(self.variables)})")
            var = self.variables[leaf]
            for c in (var.tangent_names if comps is None else ([comps] if isinstance(comps, str) else comps)):
                if c not in var.tangent_names:
                    raise MeasureError(f"hold: {var.label} has no parameter '{c}' "
                                       f"(it has {', '.join(var.tangent_names)})")
                out.append(Hold(var, c, HoldReason.REQUESTED))
        return out

    def round(self, k: int) -> bool:
        """Run round ``k`` (from 0); returns whether the loop stops after it."""
        opt = self.opt
        R = float(opt.ranges_px[min(k, len(opt.ranges_px) - 1)])
        finest = k >= len(opt.ranges_px) - 1
        same_samples = self.associate(k, R, finest)
        allv, an = self.hold(k)
        sol, change, moved_most, step = self.solve(k, an, allv, finest)
        return self.log(k, R, same_samples, finest, sol, change, moved_most, step)

    def associate(self, k: int, R: float, finest: bool) -> bool:
        """Search every image within ``R`` px (freezing the decisions when due) and make the round's
        observations (``obs``, ``where``, ``ids``: per observation its point keys). Returns whether the
        round searches the previous round's samples."""
        opt = self.opt
        aopt = replace(opt.association, range_px=R)
        prev = self.assocs
        same_samples = bool(finest and prev and all(a.range_px == R for a in prev))
        if same_samples and not self.frozen and (opt.freeze or self.rounds[-1].change_sigma < opt.freeze_sigma):
            self.frozen, self.frozen_from = True, k + 1
        assocs = []
        for j, (ev, cam, n) in enumerate(zip(self.evidence, self.cameras, self.names)):
            anchors = prev[j].anchors() if same_samples else None
            statuses = prev[j].statuses() if self.frozen else None
            positions = prev[j].positions() if self.frozen else None
            a = associate(ev, cam, self.part, self.vals, self.features, aopt, name=n, anchors=anchors,
                          statuses=statuses, positions=positions)
            if self.shared:
                mark_shared(a, self.shared)
            if opt.near_lost_px is not None and finest:
                mark_near_lost(a, lost_leaves(a, aopt.min_points), self.vals, R + opt.near_lost_px)
            if opt.synthesize is not None and finest:
                fallback = self.corrections[j] if self.frozen else None
                self.corrections[j] = correct_by_synthesis(a, opt.synthesize(cam, self.vals), ev, aopt, fallback,
                                                           opt.background_tolerance, opt.synthesis_noise_copies)
            if self.frozen and opt.average_frozen:
                _average_frozen(a, j, self.history)
            assocs.append(a)
        self.assocs = assocs
        obs, where, ids = [], [], []
        for j, (a, view) in enumerate(zip(assocs, self.views)):
            o, w = a.observations(view)
            obs += o
            where += w
            ids += [[(j, tr.key, float(t)) for t in tr.t[idx]] for tr, idx in w]
        if not obs:
            raise MeasureError(f"round {k + 1}: no edge of the part was found in any image within "
                               f"{R:g} px of its projection (are the cameras and initial values right?)")
        self.obs, self.where, self.ids = obs, where, ids
        self.present = {v for o in obs for v in o.global_vars()}
        return same_samples

    def _analyzed(self):
        """The round's problem, cameras and holds fixed (a camera none of whose points survived is
        not in it at all)."""
        fixed = ([v for v in self.cam_fixed if v in self.present]
                 + [(h.var, h.component) for h in self.held if h.var in self.present])
        return Problem(self.obs, fixed=fixed).analyze()

    def hold(self, k: int):
        """The round's holds (``held``; at the design's values with ``held_at="design"``). Returns (the
        values of the part and the cameras, the problem analysed with the holds)."""
        opt = self.opt
        vals = self.vals
        allv = self.cam_vals.copy()
        allv.update(vals)
        auto_before = [(h.var, h.component) for h in self.held if h.reason is HoldReason.UNDETERMINED]
        held = list(self.requested)
        if self.frozen:  # the holds of the previous round stand
            held += [h for h in self.held if h not in held]
        # a leaf none of whose edges and outlines was found is held whole where it is, and said so
        for v in self.variables.values():
            if v not in self.present:
                held += [Hold(v, c, HoldReason.NOT_FOUND) for c in v.tangent_names
                         if not any(h.var is v and h.component == c for h in held)]
        self.held = held
        if opt.held_at == "design" and k == 0:
            for h in self.requested:  # the start's orientation stays (orientation=False)
                vals[h.var] = held_value(h.var, vals[h.var], h.component, self.design[h.var], orientation=False)
                allv[h.var] = vals[h.var]
        an = self._analyzed()
        if opt.auto_hold:
            for _ in range(10):
                new = held_components(an, allv, opt.hold_rank_tol, prefer=auto_before)
                if not new:
                    break
                held += [Hold(v, c, HoldReason.UNDETERMINED) for v, c in new]
                if opt.held_at == "design":
                    for v, c in new:  # a rotation component newly held: the design's orientation
                        vals[v] = held_value(v, vals[v], c, self.design[v], orientation=(v, c) not in auto_before)
                        allv[v] = vals[v]
                an = self._analyzed()
        return allv, an

    def solve(self, k: int, an, allv, finest: bool):
        """Adjust the part (frozen: with the previous round's rejections; else robust, holding what a
        feature whose points were all rejected leaves undetermined) and take the largest step of it that
        builds. Returns (solution, change in σ, the parameter that changed most, step)."""
        from lp.robust import solve_robust

        opt = self.opt
        sol = None
        if self.frozen:
            try:
                sol = _solve_frozen(an, allv, self.obs, self.ids, self.prev_rejected, opt.snooping, opt.alpha0,
                                    opt.solve)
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
                    new = [c for c in exc.components if all(c != (h.var, h.component) for h in self.held)]
                if not new:
                    raise MeasureError(f"round {k + 1}: {exc}") from None
                self.held += [Hold(v, c, HoldReason.ALL_REJECTED) for v, c in new]
                an = self._analyzed()
            except ProblemError as exc:
                raise MeasureError(f"round {k + 1}: {exc}") from None
        change, moved_most = _change_sigma(sol, self.vals, which=True)
        new_vals = self.vals.copy()
        for v in an.vars:
            if v in self.vals:
                new_vals[v] = sol.values[v]
        self.vals, step = _buildable_step(self.part, self.vals, new_vals)
        if step == 0.0:
            raise MeasureError(f"round {k + 1}: the adjustment moved the part to values where it does not "
                               f"give a valid B-rep, and so did every shortened step (down to 1/64)")
        self.solution = sol
        return sol, change, moved_most, step

    def log(self, k: int, R: float, same_samples: bool, finest: bool, sol, change: float, moved_most: str,
            step: float) -> bool:
        """Append the round's :class:`Round` and judge it: returns whether the loop stops (stable, or
        no smaller change in ``patience`` finest rounds), with ``converged`` and ``message`` set."""
        opt = self.opt
        counts = {}
        for a in self.assocs:
            for key, c in a.counts().items():
                counts[key] = counts.get(key, 0) + c
        used, rejected_ids = _used_points(self.obs, self.ids, self.where, sol)
        prev_used = self.prev_used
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
            status = _sample_status(self.assocs)
            for key in dropped:
                r = ("rejected" if key in rejected_ids else
                     "too few points on its feature" if status.get(key) == "found" else
                     status.get(key, "not visible"))
                why[r] = why.get(r, 0) + 1
        self.rounds.append(Round(k + 1, R, sum(len(t.t) for a in self.assocs for t in a.tracks),
                                 sum(o.n for o in self.obs), len(sol.rejected), sol.sigma0, change, counts,
                                 [f"{h.component} of {h.var.label}" for h in self.held],
                                 n_used=len(used), n_added=len(added), n_dropped=len(dropped), n_moved=moved,
                                 dropped_why=why, frozen=self.frozen, moved_most=moved_most, step=step))
        self.prev_used, self.prev_rejected = used, rejected_ids
        last = self.rounds[-1]
        in_words = (f"{last.n_changed} of {last.n_used} points changed in the last round, which moved the part "
                    f"by {change:.2g} σ" + (f"; decisions frozen from round {self.frozen_from}" if self.frozen else ""))
        if same_samples and change < opt.stable_sigma and last.n_changed <= opt.stable_fraction * last.n_used:
            self.converged, self.message = True, f"stable after {k + 1} rounds: {in_words}"
            return True
        self.message = f"not stable after {k + 1} rounds: {in_words}"
        if finest:
            fc = self.fine_changes
            fc.append(change)
            if len(fc) > opt.patience and min(fc[-opt.patience:]) >= min(fc[:-opt.patience]):
                self.message = (f"not stable after {k + 1} rounds (no smaller change in the last {opt.patience}): "
                                f"{in_words}")
                return True
        return False

    def result(self) -> MeasureResult:
        """The :class:`MeasureResult` of the rounds run (``held`` with the reasons in words)."""
        held = [(h.var, h.component, h.reason.sentence(self.opt.held_at)) for h in self.held]
        return MeasureResult(self.part, self.variables, self.initial, self.vals, self.solution, self.cameras,
                             self.views, self.images, self.features, self.assocs, self.obs, self.where, held,
                             self.rounds, self.converged, self.message, self.names, self.shared)


def measure(part, cameras, images, initial=None, options: MeasureOptions | None = None, names=None,
            progress: bool = False) -> MeasureResult:
    """Measure a CSG ``part`` in ``images`` (one per camera of ``cameras``, lp Cameras, held fixed) from
    ``initial`` values (Values matched by leaf name, or {leaf name: ambient value}; default the part's
    design), with ``options`` (default :class:`MeasureOptions`). ``names``: the images' names (default
    the cameras'); ``progress``: a progress bar on a terminal's stderr. The rounds, what it returns
    and raises: the module docstring."""
    run = _Run(part, cameras, images, initial, options or MeasureOptions(), names)
    bar = None
    if progress:  # a bar only when stderr is a terminal (lp.progress)
        from lp.progress import progress as progress_bar

        bar = progress_bar(total=run.opt.max_rounds, desc="measure", unit="round", leave=False)
    try:
        for k in range(run.opt.max_rounds):
            stop = run.round(k)
            if bar is not None:
                r = run.rounds[-1]
                bar.update(1)
                bar.set_postfix(range=f"{r.range_px:g}px", points=r.n_found, sigma0=f"{r.sigma0:.2f}",
                                change=f"{r.change_sigma:.2g}σ")
            if stop:
                break
    finally:
        if bar is not None:
            bar.close()
    return run.result()
