"""A scene file read into a :class:`lp.scene.model.Scene` (docs/scene-format.md): the document's
sections, each read by its own module, merged.

A scene names the cameras (:mod:`lp.scene.cameras`), the curves and points of the part
(:mod:`lp.scene.geometry`) or CSG parts made of primitives (:mod:`lp.scene.parts`), the observations
(CSV files, inline rows, or simulated from the true values; :mod:`lp.scene.observations`), priors and
extra fixed/equal constraints (:mod:`lp.scene.constraints`), solver and report options
(:mod:`lp.scene.options`). :func:`load_scene` turns a file into a Scene, whose
:meth:`~lp.scene.model.Scene.problem`, :meth:`~lp.scene.model.Scene.initial_values` and
:meth:`~lp.scene.model.Scene.truth` feed :class:`lp.problem.Problem` directly.

Every problem with the input raises :class:`lp.errors.InputError` naming the file, the key path
(``curves.rim.initial.radius``, ``observations[2].file``, ``line 7, column 'v'`` for a CSV) and what
is wrong. Errors of the adjustment itself (too few observations, a point behind a camera,
undetermined parameters) are :class:`lp.errors.ProblemError` and come from
:meth:`lp.problem.Problem.analyze` / ``solve``, not from here.
"""
from __future__ import annotations

from pathlib import Path

from lp.errors import InputError
from lp.scene.cameras import parse_cameras
from lp.scene.constraints import parse_fixed_equal, parse_priors, problem_fixed
from lp.scene.geometry import parse_curves, parse_points
from lp.scene.model import Scene
from lp.scene.observations import parse_observations, parse_simulate
from lp.scene.options import parse_report, parse_solver
from lp.scene.parts import parse_parts
from lp.scene.measures import parse_measures
from lp.scene.reading import ParseContext, Section, join_key, read_document
from lp.variables import Values

__all__ = ["TOP_KEYS", "scene_from_dict", "load_scene"]

#: top-level keys of a scene document.
TOP_KEYS = ("title", "description", "units", "cameras", "curves", "points", "parts", "observations", "simulate",
            "priors", "fixed", "equal", "solver", "report", "measures")


def scene_from_dict(data: dict, path=None) -> Scene:
    """The :class:`lp.scene.model.Scene` of an already parsed scene document ``data`` (``path``: the
    file, for messages and relative file names; None: relative to the working directory).

    Each section is read by its parser (cameras, curves, points, parts, observations, simulate,
    priors, fixed/equal, solver, report), which returns what it read; their initial and true values,
    fixed components and equal pairs are merged in that order. Names must be unique across cameras,
    curves, points, parts and primitives. Raises :class:`lp.errors.InputError` for any bad input."""
    ctx = ParseContext(Path(path) if path is not None else None)
    data = ctx.table(data, "")
    ctx.keys(data, "", TOP_KEYS, "a scene")
    title = ctx.string(data["title"], "title") if "title" in data else (ctx.path.stem if ctx.path else "scene")
    if "description" in data:
        ctx.string(data["description"], "description")
    units = ctx.string(data["units"], "units") if "units" in data else "mm"
    has_sim = "simulate" in data
    initial, true = Values(), Values()
    fixed_sets: dict = {}
    equal: list = []

    def merge(section: Section) -> dict:
        initial.update(section.initial)
        true.update(section.true)
        for var, comps in section.fixed.items():
            fixed_sets.setdefault(var, set()).update(comps)
        equal.extend(section.equal)
        return section.entries

    cameras = merge(parse_cameras(ctx, data))
    curves = merge(parse_curves(ctx, data, need_truth=has_sim))
    points = merge(parse_points(ctx, data))
    seen = {}
    for group, names in (("cameras", cameras), ("curves", curves), ("points", points)):
        for n in names:
            if n in seen:
                raise ctx.error(join_key(group, n), f"the name '{n}' is already used in [{seen[n]}]; names must be unique")
            seen[n] = group
    parts = merge(parse_parts(ctx, data, seen)) if "parts" in data else {}
    primitives = {n: v for e in parts.values() for n, v in e.variables.items()}
    observations = parse_observations(ctx, data, cameras, curves, points, parts)
    sim = None
    if has_sim:
        sim, sim_obs = parse_simulate(ctx, data["simulate"], cameras, curves, true, parts)
        observations += sim_obs
    priors = parse_priors(ctx, data, cameras, curves, points, primitives)
    if not observations:
        raise ctx.error("observations", "the scene has no observations: add [[observations]] or a [simulate] block")
    merge(parse_fixed_equal(ctx, data, cameras, curves, points, primitives))
    solver = parse_solver(ctx, data.get("solver", {}))
    report = parse_report(ctx, data.get("report", {}))
    measures = parse_measures(ctx, data, primitives) if "measures" in data else []
    variables = {}
    for n, c in cameras.items():
        variables[f"cameras.{n}.intrinsics"] = c.intrinsics
        variables[f"cameras.{n}.pose"] = c.pose
    for n, e in curves.items():
        variables[f"curves.{n}"] = e.var
    for n, v in points.items():
        variables[f"points.{n}"] = v
    for pn, e in parts.items():
        for n, v in e.variables.items():
            variables[f"parts.{pn}.primitives.{n}"] = v
    prim_tables = [lt for pt in data.get("parts", {}).values() for lt in pt.get("primitives", {}).values()]
    any_truth = has_sim or any(
        "true" in t for t in list(data.get("curves", {}).values()) + list(data.get("points", {}).values())
        + prim_tables
    ) or any("true_pose" in t or "true_intrinsics" in t for t in data["cameras"].values())
    scene = Scene(
        path=ctx.path, title=title, cameras=cameras, curves=curves, points=points, variables=variables,
        initial=initial, true=true if any_truth else None, observations=observations, priors=priors,
        fixed=problem_fixed(fixed_sets), equal=equal, solver=solver, report_options=report,
        simulate=sim, units=units, parts=parts, primitives=primitives, measures=measures,
    )
    if parts:
        used = set(scene.used_variables())
        for pn, e in parts.items():
            for n, v in e.variables.items():
                if v not in used:
                    scene.warnings.append(f"primitive '{n}' of part '{pn}' is not observed in any image "
                                          f"(no visible edge or outline, no observation): it is not adjusted")
            if e.skipped:
                scene.warnings.append(f"part '{pn}': {len(e.skipped)} unsupported edge(s) left out "
                                      f"(skip_unsupported): {'; '.join(e.skipped)}")
    return scene


def load_scene(path, simulate_overrides: dict | None = None) -> Scene:
    """Load a scene file (``.toml`` with tomllib, ``.yaml``/``.yml`` with yaml.safe_load).

    ``simulate_overrides`` replaces keys of the ``[simulate]`` block (e.g. ``{"seed": 7,
    "sigma_px": 0.5}``), as Monte-Carlo runs do; it is an error for a scene without one.
    Raises :class:`lp.errors.InputError` (file, key path, problem) for any bad input; see
    docs/scene-format.md for the schema.
    """
    path = Path(path)
    data = read_document(path)
    if simulate_overrides:
        if not isinstance(data.get("simulate"), dict):
            raise InputError(path, "simulate", "the scene has no [simulate] block to re-simulate")
        data["simulate"] = {**data["simulate"], **simulate_overrides}
    return scene_from_dict(data, path)
