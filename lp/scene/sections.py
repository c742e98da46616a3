"""Scene files: one TOML or YAML document describing an adjustment (docs/scene-format.md).

A scene names the cameras (intrinsics, pose, what is adjusted), the curves and points of the part
(initial and, in simulations, true values) or CSG parts made of primitives (``[parts.NAME]``,
:mod:`lp.scene.parts`: their B-rep edges and outlines become the curves), the observations (CSV files,
inline rows, or simulated from the true values with :func:`lp.sim.curves.sample_curve` and, for parts,
OpenCascade's hidden-line removal), priors, extra fixed/equal constraints, solver and report options. :func:`load_scene` turns it into a :class:`Scene`, whose
:meth:`Scene.problem`, :meth:`Scene.initial_values` and :meth:`Scene.truth` feed
:class:`lp.problem.Problem` directly.

Every problem with the input raises :class:`lp.errors.InputError` naming the file, the key path
(``curves.rim.initial.radius``, ``observations[2].file``, ``line 7, column 'v'`` for a CSV) and what
is wrong. Errors of the adjustment itself (too few observations, a point behind a camera,
undetermined parameters) are :class:`lp.errors.ProblemError` and come from
:meth:`lp.problem.Problem.analyze` / ``solve``, not from here.
"""
from __future__ import annotations

import csv
import difflib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from lp.camera import INTRINSIC_NAMES, Camera, Intrinsics, Pose
from lp.curves import CircleCurve, Curve, LineCurve
from lp.scene.csvlines import csv_lines
from lp.errors import InputError, one_line
from lp.observations import (ControlPoints, CurvePoints, DistancePrior, ImagedPoints, TiePoints,
                           ValuePrior, View)
from lp.scene.opencv import read_camera_yaml
from lp.problem import Problem, SolveOptions
from lp.sim.curves import sample_curve
from lp.variables import CircleVar, IntrinsicsVar, LineVar, Point3Var, PoseVar, Values, Var

__all__ = [
    "Scene",
    "CameraEntry",
    "CurveEntry",
    "ReportOptions",
    "SimulateOptions",
    "load_scene",
    "ParseContext",
    "read_document",
    "parse_cameras",
    "scene_from_dict",
    "read_csv_table",
    "CURVE_TYPES",
    "OBSERVATION_TYPES",
    "PRIOR_TYPES",
    "SCENE_EXTENSIONS",
]

#: file extensions of scene files and their format.
SCENE_EXTENSIONS = {".toml": "toml", ".yaml": "yaml", ".yml": "yaml"}

#: ``type`` values of ``[curves.NAME]``.
CURVE_TYPES = ("circle", "line")

#: ``type`` values of ``[[observations]]``.
OBSERVATION_TYPES = ("control_points", "curve_points", "imaged_point", "tie_points")

#: ``type`` values of ``[[priors]]``.
PRIOR_TYPES = ("distance", "value")

TOP_KEYS = ("title", "description", "units", "cameras", "curves", "points", "parts", "observations", "simulate",
            "priors", "fixed", "equal", "solver", "report")
INTRINSIC_KEYS = ("f", "fx", "fy", "cx", "cy", "skew", "k1", "k2", "k3", "p1", "p2", "width", "height")
POSE_KEYS = ("rvec", "tvec", "center", "phi_omega_kappa_deg", "look_at", "up")
CAMERA_KEYS = ("file", "shared_intrinsics", "free", "true_pose", "true_intrinsics") + INTRINSIC_KEYS + POSE_KEYS
POSE_TANGENT = PoseVar.tangent_names  # rot_x, rot_y, rot_z, X0, Y0, Z0

#: aliases accepted in ``free`` / ``fixed`` lists, per variable kind, besides the tangent names.
ALIASES = {
    "pose": {"pose": POSE_TANGENT, "rotation": POSE_TANGENT[:3], "position": POSE_TANGENT[3:], "all": POSE_TANGENT},
    "intrinsics": {"intrinsics": INTRINSIC_NAMES, "all": INTRINSIC_NAMES, "f": ("fx", "fy"),
                   "distortion": ("k1", "k2", "k3", "p1", "p2"), "principal_point": ("cx", "cy")},
    "line": {"all": LineVar.tangent_names, "position": ("shift_u", "shift_v"), "direction": ("tilt_u", "tilt_v")},
    "circle": {"all": CircleVar.tangent_names, "center": ("X", "Y", "Z"), "normal": ("tilt_u", "tilt_v")},
    "point": {"all": Point3Var.tangent_names},
}

CURVE_VALUE_KEYS = {"line": ("point", "direction"), "circle": ("center", "normal", "radius")}
CURVE_KEYS = {"line": ("type", "initial", "true", "fixed", "length", "t_range"),
              "circle": ("type", "initial", "true", "fixed", "t_range_deg")}
CSV_COLUMNS = {"curve_points": ("u", "v"), "control_points": ("X", "Y", "Z", "u", "v"),
               "tie_points": ("point", "camera", "u", "v")}
OBS_KEYS = {
    "curve_points": ("type", "camera", "curve", "part", "edge", "file", "rows", "sigma", "label"),
    "control_points": ("type", "camera", "file", "rows", "sigma", "label"),
    "tie_points": ("type", "file", "rows", "sigma", "label"),
    "imaged_point": ("type", "camera", "point", "u", "v", "sigma", "label"),
}
PRIOR_KEYS = {"value": ("type", "variable", "name", "value", "sigma"),
              "distance": ("type", "a", "b", "distance", "sigma")}
SIMULATE_KEYS = ("seed", "sigma_px", "points_per_curve", "cameras", "curves", "parts", "spacing_px", "margin_px")
SOLVER_KEYS = ("method", "max_iterations", "xtol", "ftol", "rank_tol")
REPORT_KEYS = ("scale_by_sigma0", "alpha", "n_residuals")

DEFAULT_SIGMA_PX = 1.0
DEFAULT_LINE_HALF_RANGE = 50.0


# ---------------------------------------------------------------------------------------------
# option records
# ---------------------------------------------------------------------------------------------


@dataclass
class ReportOptions:
    """``[report]``: σ scaling (a posteriori when True), χ² test level, number of listed residuals."""

    scale_by_sigma0: bool = True
    alpha: float = 0.05
    n_residuals: int = 10


@dataclass
class SimulateOptions:
    """``[simulate]``: how curve points were drawn from the true values (kept for the record)."""

    seed: int = 0
    sigma_px: float = 0.3
    points_per_curve: int = 100
    cameras: tuple = ()
    curves: tuple = ()
    margin_px: float = 0.0
    parts: tuple = ()
    spacing_px: float = 5.0


@dataclass
class CameraEntry:
    """One ``[cameras.NAME]``: its view, variables and which components are adjusted."""

    name: str
    view: View
    single_f: bool
    intrinsics_owner: str
    free_pose: tuple = ()
    free_intrinsics: tuple = ()

    @property
    def intrinsics(self) -> IntrinsicsVar:
        """The camera's IntrinsicsVar (shared with its owner when ``shared_intrinsics`` is used)."""
        return self.view.intrinsics

    @property
    def pose(self) -> PoseVar:
        """The camera's PoseVar."""
        return self.view.pose


@dataclass
class CurveEntry:
    """One ``[curves.NAME]``: its type, variable, curve and simulation parameter range."""

    name: str
    type: str
    var: Var
    curve: Curve
    t_range: tuple  # t in mm (line) or radians (circle)


# ---------------------------------------------------------------------------------------------
# the Scene
# ---------------------------------------------------------------------------------------------


@dataclass
class Scene:
    """A loaded scene: everything :class:`lp.problem.Problem` needs, plus initial and true values.

    ``views`` and ``cameras`` are keyed by camera name, ``curves`` and ``points`` by their names, in
    file order; ``parts`` (:class:`lp.scene.parts.PartEntry`) by part name and ``primitives`` (their solid
    variables) by leaf name. ``variables`` maps reference paths (``cameras.left.pose``,
    ``cameras.left.intrinsics``, ``curves.rim``, ``points.P1``, ``parts.P.primitives.cube``) to variables. ``fixed`` and ``equal`` are in the form
    :class:`lp.problem.Problem` takes; :meth:`problem` drops the entries of variables that no
    observation or prior uses (an unobserved camera is simply left out).
    """

    path: Path | None
    title: str
    cameras: dict
    curves: dict
    points: dict
    variables: dict
    initial: Values
    true: Values | None
    observations: list
    priors: list
    fixed: list
    equal: list
    solver: SolveOptions
    report_options: ReportOptions
    simulate: SimulateOptions | None = None
    units: str = "mm"
    #: ``[parts.NAME]`` (lp.scene.parts.PartEntry) by name; their primitives' solid variables by leaf name
    parts: dict = field(default_factory=dict)
    primitives: dict = field(default_factory=dict)
    #: things worth telling the user that are not errors (e.g. a primitive no view sees)
    warnings: list = field(default_factory=list)

    @classmethod
    def load(cls, path) -> "Scene":
        """Same as :func:`load_scene`."""
        return load_scene(path)

    @property
    def views(self) -> dict:
        """View (lp.observations.View) of each camera, by camera name."""
        return {name: cam.view for name, cam in self.cameras.items()}

    def used_variables(self) -> list:
        """The variables that at least one observation or prior depends on, in problem order."""
        return Problem(self.observations, self.priors).variables()

    def problem(self) -> Problem:
        """The adjustment problem (observations, priors, fixed and equal of the used variables)."""
        used = set(self.used_variables())
        fixed = [f for f in self.fixed if (f if isinstance(f, Var) else f[0]) in used]
        equal = [e for e in self.equal if e[0][0] in used and e[1][0] in used]
        return Problem(self.observations, self.priors, fixed=fixed, equal=equal)

    def initial_values(self) -> Values:
        """A copy of the initial values of every variable of the scene."""
        return self.initial.copy()

    def truth(self) -> Values | None:
        """A copy of the true values (simulations, or a scene giving ``true`` values), else None.

        Cameras without ``true_pose`` / ``true_intrinsics`` count as exactly known: their truth is
        their stated value. Curves and points without ``true`` have no truth entry.
        """
        return None if self.true is None else self.true.copy()

    def solve(self):
        """Analyze and solve from the initial values with the scene's solver options; a Solution.

        ProblemError / UndeterminedError from the core propagate.
        """
        return self.problem().analyze().solve(self.initial_values(), self.solver)

    def export_parts(self, solution, step=None, stl=None) -> list:
        """Write the adjusted parts (solution values; primitives the problem left out keep their initial
        value) as STEP and/or STL with cadquery; one part to the path given, several to
        ``PATH-NAME.suffix``. Returns the paths written. InputError if the scene has no parts."""
        from lp.scene.parts import export_parts

        if not self.parts:
            raise InputError(self.path, None, "--step / --stl: the scene has no [parts.NAME] to export")
        sources = (solution.values if solution is not None else None, self.initial)
        out = []
        for path, fmt in ((step, "step"), (stl, "stl")):
            if path is not None:
                out += export_parts(self.parts, sources, path, fmt)
        return out

    def report(self, solution, scale_by_sigma0: bool | None = None):
        """The lp.report.Report of a solution with the scene's truth and report options
        (``scale_by_sigma0`` overrides the scene's ``[report]`` setting when not None)."""
        scale = self.report_options.scale_by_sigma0 if scale_by_sigma0 is None else bool(scale_by_sigma0)
        return solution.report(truth=self.truth(), scale_by_sigma0=scale, alpha=self.report_options.alpha)


# ---------------------------------------------------------------------------------------------
# validation helpers
# ---------------------------------------------------------------------------------------------


def _join(key: str, sub) -> str:
    if isinstance(sub, int):
        return f"{key}[{sub}]"
    return f"{key}.{sub}" if key else str(sub)


def _type_name(v) -> str:
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, int):
        return "an integer"
    if isinstance(v, float):
        return "a number"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, dict):
        return "a table"
    if isinstance(v, list):
        return "an array"
    if v is None:
        return "empty (null)"
    return f"a {type(v).__name__}"


class ParseContext:
    """Parsing context: the scene file's path, for error messages and relative file names."""

    def __init__(self, path: Path | None):
        self.path = path
        self.base = path.parent if path is not None else Path.cwd()

    def error(self, key, problem) -> InputError:
        return InputError(self.path, key, problem)

    def resolve(self, name: str) -> Path:
        p = Path(name).expanduser()
        return p if p.is_absolute() else self.base / p

    # -- typed getters ------------------------------------------------------------------------
    def table(self, v, key) -> dict:
        if not isinstance(v, dict):
            raise self.error(key, f"must be a table, not {_type_name(v)}")
        for k in v:
            if not isinstance(k, str):
                raise self.error(key, f"key {k!r} must be a string")
        return v

    def keys(self, tab: dict, key: str, allowed, what: str = ""):
        for k in tab:
            if k not in allowed:
                close = difflib.get_close_matches(k, allowed, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                where = f" for {what}" if what else ""
                raise self.error(_join(key, k), f"unknown key{where}{hint}; known keys: {', '.join(allowed)}")

    def require(self, tab: dict, key: str, name: str, why: str = ""):
        if name not in tab:
            raise self.error(_join(key, name), "missing" + (f" ({why})" if why else ""))
        return tab[name]

    def number(self, v, key, positive=False, nonnegative=False) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.error(key, f"must be a number, not {_type_name(v)}")
        x = float(v)
        if math.isnan(x):
            raise self.error(key, "is NaN; a finite number is needed")
        if math.isinf(x):
            raise self.error(key, "is infinite; a finite number is needed")
        if positive and not x > 0:
            raise self.error(key, f"must be positive, not {x:g}")
        if nonnegative and x < 0:
            raise self.error(key, f"must not be negative ({x:g})")
        return x

    def integer(self, v, key, minimum=None) -> int:
        if isinstance(v, float) and math.isfinite(v) and v.is_integer():
            v = int(v)
        if isinstance(v, bool) or not isinstance(v, int):
            if isinstance(v, float):
                self.number(v, key)  # NaN / inf message first
            raise self.error(key, f"must be an integer, not {_type_name(v)}")
        if minimum is not None and v < minimum:
            raise self.error(key, f"must be at least {minimum}, not {v}")
        return int(v)

    def boolean(self, v, key) -> bool:
        if not isinstance(v, bool):
            raise self.error(key, f"must be true or false, not {_type_name(v)}")
        return v

    def string(self, v, key) -> str:
        if not isinstance(v, str):
            raise self.error(key, f"must be a string, not {_type_name(v)}")
        if not v.strip():
            raise self.error(key, "must not be empty")
        return v

    def vector(self, v, key, n=3, nonzero=False) -> np.ndarray:
        if not isinstance(v, list):
            raise self.error(key, f"must be an array of {n} numbers, not {_type_name(v)}")
        if len(v) != n:
            raise self.error(key, f"must be an array of {n} numbers, it has {len(v)}")
        out = np.array([self.number(x, _join(key, i)) for i, x in enumerate(v)])
        if nonzero and not np.linalg.norm(out) > 0:
            raise self.error(key, "must not be the zero vector")
        return out

    def strings(self, v, key) -> list:
        if isinstance(v, str):
            raise self.error(key, f"must be an array of strings, e.g. [\"{v}\"], not a string")
        if not isinstance(v, list):
            raise self.error(key, f"must be an array of strings, not {_type_name(v)}")
        return [self.string(x, _join(key, i)) for i, x in enumerate(v)]

    def choice(self, v, key, choices, what) -> str:
        s = self.string(v, key)
        if s not in choices:
            close = difflib.get_close_matches(s, choices, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise self.error(key, f"unknown {what} '{s}'{hint}; known {what}s: {', '.join(choices)}")
        return s


def _expand(ctx: ParseContext, names, key, kind: str, tangent: tuple) -> set:
    """Component names of a free/fixed list (tangent names or aliases) as a set of tangent names."""
    aliases = ALIASES.get(kind, {})
    out = set()
    for i, n in enumerate(names):
        if n in tangent:
            out.add(n)
        elif n in aliases:
            out.update(aliases[n])
        else:
            known = list(tangent) + [a for a in aliases if a not in tangent]
            raise ctx.error(_join(key, i), f"unknown parameter '{n}' of a {kind}; known: {', '.join(known)}")
    return out


# ---------------------------------------------------------------------------------------------
# reading files
# ---------------------------------------------------------------------------------------------


def read_document(path: Path) -> dict:
    """The parsed document (a dict) of the scene file ``path`` (TOML or JSON by its extension).
    Unknown extension, missing file or a parse error raise :class:`lp.errors.InputError`."""
    fmt = SCENE_EXTENSIONS.get(path.suffix.lower())
    if fmt is None:
        raise InputError(path, None, f"unknown scene file extension '{path.suffix}'; expected "
                                     f"{', '.join(SCENE_EXTENSIONS)}")
    if not path.exists():
        raise InputError(path, None, "file not found")
    if not path.is_file():
        raise InputError(path, None, "not a file")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(path, None, f"cannot read the file ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(path, None, f"not UTF-8 text (byte {exc.start})") from None
    if fmt == "toml":
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            msg = one_line(exc)
            m = re.search(r"\s*\(at (line \d+, column \d+)\)\s*$", msg)
            if m:
                raise InputError(path, m.group(1), f"TOML syntax error: {msg[: m.start()]}") from None
            raise InputError(path, None, f"TOML syntax error: {msg}") from None
    else:
        try:
            data = yaml.safe_load(text)
        except yaml.MarkedYAMLError as exc:
            mark = exc.problem_mark or exc.context_mark
            where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else None
            what = one_line(" ".join(s for s in (exc.context, exc.problem) if s)) or "invalid YAML"
            raise InputError(path, where, f"YAML syntax error: {what}") from None
        except yaml.YAMLError as exc:
            raise InputError(path, None, f"YAML syntax error: {one_line(exc)}") from None
        if data is None:
            data = {}
    if not isinstance(data, dict):
        raise InputError(path, None, f"the document must be a table (mapping) at the top, not {_type_name(data)}")
    return data


def read_csv_table(path, columns: tuple, text_columns: tuple = (), optional: tuple = ("sigma",),
                   display=None):
    """Read a CSV observation file with a header row; returns ``{column: list}`` and line numbers.

    ``columns`` must all be present in the header (any order), ``optional`` ones may be, nothing
    else is allowed. Blank lines and lines starting with ``#`` are skipped. Values of
    ``text_columns`` are kept as strings, the others must be finite numbers. Raises InputError
    naming the file, the line and the column of the first bad value, or "no data rows".
    """
    path = Path(path)
    shown = display if display is not None else path
    lines = csv_lines(path, columns, shown)
    reader = csv.reader([ln for _, ln in lines], skipinitialspace=True)
    rows = list(reader)
    header_line, header = lines[0][0], [h.strip() for h in rows[0]]
    allowed = tuple(columns) + tuple(optional)
    for c in header:
        if c not in allowed:
            raise InputError(shown, f"line {header_line}",
                             f"unknown column '{c}' in the header; expected {','.join(columns)}"
                             + (f" (optional: {','.join(optional)})" if optional else ""))
    if len(set(header)) != len(header):
        raise InputError(shown, f"line {header_line}", "a column appears twice in the header")
    for c in columns:
        if c not in header:
            raise InputError(shown, f"line {header_line}",
                             f"missing column '{c}' in the header (found {','.join(header) or 'nothing'}; "
                             f"expected {','.join(columns)})")
    data = {c: [] for c in header}
    numbers = []
    for (lineno, _), fields in zip(lines[1:], rows[1:]):
        if len(fields) != len(header):
            raise InputError(shown, f"line {lineno}", f"{len(fields)} fields, expected {len(header)} ({','.join(header)})")
        for c, s in zip(header, fields):
            s = s.strip()
            if c in text_columns:
                if not s:
                    raise InputError(shown, f"line {lineno}, column '{c}'", "empty")
                data[c].append(s)
                continue
            try:
                x = float(s)
            except ValueError:
                raise InputError(shown, f"line {lineno}, column '{c}'", f"'{s}' is not a number") from None
            if not math.isfinite(x):
                raise InputError(shown, f"line {lineno}, column '{c}'", f"'{s}' is not a finite number")
            data[c].append(x)
        numbers.append(lineno)
    if not numbers:
        raise InputError(shown, None, "no data rows (only the header)")
    return data, numbers


# ---------------------------------------------------------------------------------------------
# cameras
# ---------------------------------------------------------------------------------------------


def _parse_intrinsics(ctx: ParseContext, tab: dict, key: str, base: Intrinsics | None = None):
    """(Intrinsics, single_f) from inline keys; ``base`` gives defaults for every missing key."""
    vals = {}
    single_f = False
    if "f" in tab:
        for k in ("fx", "fy"):
            if k in tab:
                raise ctx.error(_join(key, k), "give either f (fx = fy) or fx and fy, not both")
        vals["fx"] = vals["fy"] = ctx.number(tab["f"], _join(key, "f"), positive=True)
        single_f = True
    elif "fx" in tab or "fy" in tab or base is None:
        for k in ("fx", "fy"):
            if k in tab:
                vals[k] = ctx.number(tab[k], _join(key, k), positive=True)
            elif base is None:
                other = "fy" if k == "fx" else "fx"
                raise ctx.error(_join(key, k), "missing" + (f" (with {other} given)" if other in tab
                                                            else " (give f, or fx and fy)"))
    size = {}
    for k in ("width", "height"):
        if k in tab:
            size[k] = ctx.integer(tab[k], _join(key, k), minimum=1)
        elif base is not None:
            size[k] = getattr(base, k)
        else:
            size[k] = None
    for k, dim in (("cx", "width"), ("cy", "height")):
        if k in tab:
            vals[k] = ctx.number(tab[k], _join(key, k))
        elif base is None:
            if size[dim] is None:
                raise ctx.error(_join(key, k), f"missing (or give {dim} for the image centre)")
            vals[k] = (size[dim] - 1) / 2.0
    for k in ("skew", "k1", "k2", "k3", "p1", "p2"):
        if k in tab:
            vals[k] = ctx.number(tab[k], _join(key, k))
    full = {n: (vals[n] if n in vals else (getattr(base, n) if base is not None else 0.0)) for n in INTRINSIC_NAMES}
    return Intrinsics(**full, width=size["width"], height=size["height"]), single_f


def _parse_pose(ctx: ParseContext, tab: dict, key: str, required: bool, fallback: Pose | None = None) -> Pose | None:
    """Pose from ``rvec``+``tvec``, ``center``+``phi_omega_kappa_deg`` or ``center``+``look_at`` (+``up``)."""
    present = [k for k in POSE_KEYS if k in tab]
    if not present:
        if fallback is not None:
            return fallback
        if required:
            raise ctx.error(key, "missing pose: give rvec and tvec, center and "
                                                "phi_omega_kappa_deg, or center and look_at (or a file with rvec/tvec)")
        return None
    forms = []
    if "rvec" in tab or "tvec" in tab:
        forms.append("rvec/tvec")
    if "phi_omega_kappa_deg" in tab:
        forms.append("phi_omega_kappa_deg")
    if "look_at" in tab:
        forms.append("look_at")
    if len(forms) > 1:
        raise ctx.error(_join(key, present[-1]), f"give one pose form only, found {' and '.join(forms)}")
    if "up" in tab and "look_at" not in tab:
        raise ctx.error(_join(key, "up"), "up is only used with look_at")
    try:
        if forms == ["rvec/tvec"]:
            if "center" in tab:
                raise ctx.error(_join(key, "center"), "give center with phi_omega_kappa_deg or look_at, not with rvec/tvec")
            rvec = ctx.vector(ctx.require(tab, key, "rvec", "with tvec"), _join(key, "rvec"))
            tvec = ctx.vector(ctx.require(tab, key, "tvec", "with rvec"), _join(key, "tvec"))
            return Pose.from_rt(rvec, tvec)
        if not forms:
            raise ctx.error(_join(key, "center"), "center needs phi_omega_kappa_deg or look_at to give the orientation")
        C = ctx.vector(ctx.require(tab, key, "center", f"with {forms[0]}"), _join(key, "center"))
        if forms == ["phi_omega_kappa_deg"]:
            pok = ctx.vector(tab["phi_omega_kappa_deg"], _join(key, "phi_omega_kappa_deg"))
            phi, omega, kappa = np.radians(pok)
            return Pose.from_phi_omega_kappa(phi, omega, kappa, C)
        target = ctx.vector(tab["look_at"], _join(key, "look_at"))
        up = ctx.vector(tab["up"], _join(key, "up"), nonzero=True) if "up" in tab else np.array([0.0, 0.0, 1.0])
        try:
            return Pose.look_at(C, target, up)
        except ValueError as exc:
            raise ctx.error(_join(key, "look_at"), f"{exc} (look_at equal to center, or parallel to up)") from None
    except ValueError as exc:  # from the rotation code
        raise ctx.error(key, str(exc)) from None


def parse_cameras(ctx: ParseContext, data: dict, initial: Values, true: Values, fixed_sets: dict, equal: list):
    """Parse the ``[cameras.NAME]`` tables of ``data`` into camera entries, filling ``initial`` and
    ``true`` with their variables' values and ``fixed_sets`` / ``equal`` with their fixed components
    and equality groups; errors raise :class:`lp.errors.InputError` located with ``ctx``."""
    cams_tab = ctx.table(ctx.require(data, "", "cameras", "at least one [cameras.NAME]"), "cameras")
    if not cams_tab:
        raise ctx.error("cameras", "no camera defined (add a [cameras.NAME] table)")
    parsed = {}
    # pass 1: each camera's own tables
    for name, tab in cams_tab.items():
        key = _join("cameras", name)
        tab = ctx.table(tab, key)
        ctx.keys(tab, key, CAMERA_KEYS, "a camera")
        parsed[name] = tab
    entries = {}
    owners = {}
    # pass 2: cameras that own their intrinsics, then the ones that share them
    order = [n for n in parsed if "shared_intrinsics" not in parsed[n]] + \
            [n for n in parsed if "shared_intrinsics" in parsed[n]]
    for name in order:
        tab, key = parsed[name], _join("cameras", name)
        file_pose = None
        intr_keys = [k for k in INTRINSIC_KEYS if k in tab]
        if "shared_intrinsics" in tab:
            other = ctx.string(tab["shared_intrinsics"], _join(key, "shared_intrinsics"))
            if other not in parsed:
                raise ctx.error(_join(key, "shared_intrinsics"),
                                f"unknown camera '{other}'; cameras: {', '.join(parsed)}")
            if "shared_intrinsics" in parsed[other]:
                raise ctx.error(_join(key, "shared_intrinsics"),
                                f"camera '{other}' shares its intrinsics itself; name the camera that defines them")
            for k in intr_keys + (["file"] if "file" in tab else []) + (["true_intrinsics"] if "true_intrinsics" in tab else []):
                raise ctx.error(_join(key, k), f"the intrinsics are shared from camera '{other}'; give them there")
            owner = entries[other]
            iv, intr, single_f = owner.view.intrinsics, owners[other][0], owner.single_f
            owner_name = other
        else:
            if "file" in tab:
                fkey = _join(key, "file")
                fpath = ctx.resolve(ctx.string(tab["file"], fkey))
                if not fpath.is_file():
                    raise ctx.error(fkey, f"camera file not found: {fpath}")
                for k in intr_keys:
                    raise ctx.error(_join(key, k), "give the intrinsics either in the camera file or inline, not both")
                got = read_camera_yaml(fpath)
                if isinstance(got, Camera):
                    intr, file_pose = got.intrinsics, got.pose
                else:
                    intr = got
                single_f = False
            else:
                intr, single_f = _parse_intrinsics(ctx, tab, key)
            iv = IntrinsicsVar(name)
            initial.set(iv, IntrinsicsVar.value_from(intr))
            true_intr = intr
            if "true_intrinsics" in tab:
                tkey = _join(key, "true_intrinsics")
                ttab = ctx.table(tab["true_intrinsics"], tkey)
                ctx.keys(ttab, tkey, INTRINSIC_KEYS[:11], "true intrinsics")
                if single_f and ("fx" in ttab or "fy" in ttab):
                    raise ctx.error(_join(tkey, "fx" if "fx" in ttab else "fy"),
                                    "this camera has a single f (fx = fy); give f")
                true_intr, _ = _parse_intrinsics(ctx, ttab, tkey, base=intr)
            true.set(iv, IntrinsicsVar.value_from(true_intr))
            owners[name] = (intr, true_intr)
            owner_name = name
        pose = _parse_pose(ctx, tab, key, required=True, fallback=file_pose)
        pv = PoseVar(name)
        initial.set(pv, PoseVar.value_from_pose(pose))
        true_pose = pose
        if "true_pose" in tab:
            tkey = _join(key, "true_pose")
            ttab = ctx.table(tab["true_pose"], tkey)
            ctx.keys(ttab, tkey, POSE_KEYS, "a pose")
            true_pose = _parse_pose(ctx, ttab, tkey, required=True)
        true.set(pv, PoseVar.value_from_pose(true_pose))
        # what is adjusted
        free = ctx.strings(tab.get("free", []), _join(key, "free"))
        free_pose, free_intr = set(), set()
        for i, n in enumerate(free):
            fk = _join(_join(key, "free"), i)
            if n in ALIASES["pose"] or n in POSE_TANGENT:
                free_pose |= _expand(ctx, [n], fk, "pose", POSE_TANGENT)
            elif n in ALIASES["intrinsics"] or n in INTRINSIC_NAMES:
                if "shared_intrinsics" in tab:
                    raise ctx.error(fk, f"the intrinsics are shared from camera '{owner_name}'; "
                                        f"list free intrinsics in its free list")
                comps = _expand(ctx, [n], fk, "intrinsics", INTRINSIC_NAMES)
                if single_f and comps & {"fx", "fy"}:
                    comps |= {"fx", "fy"}
                free_intr |= comps
            else:
                known = ["pose", "rotation", "position", *POSE_TANGENT, "intrinsics", "f", "distortion",
                         "principal_point", *INTRINSIC_NAMES]
                raise ctx.error(fk, f"unknown camera parameter '{n}'; known: {', '.join(known)}")
        view = View(name, iv, pv, intr.width, intr.height)
        entries[name] = CameraEntry(name, view, single_f, owner_name, tuple(sorted(free_pose, key=POSE_TANGENT.index)),
                                    tuple(sorted(free_intr, key=INTRINSIC_NAMES.index)))
        fixed_sets[pv] = set(POSE_TANGENT) - free_pose
        if "shared_intrinsics" not in tab:
            fixed_sets[iv] = set(INTRINSIC_NAMES) - free_intr
            if single_f and "fx" in free_intr:
                equal.append(((iv, "fx"), (iv, "fy")))
    return {n: entries[n] for n in parsed}  # file order


# ---------------------------------------------------------------------------------------------
# curves and points
# ---------------------------------------------------------------------------------------------


def _curve_value(ctx: ParseContext, ctype: str, tab, key: str) -> np.ndarray:
    tab = ctx.table(tab, key)
    names = CURVE_VALUE_KEYS[ctype]
    ctx.keys(tab, key, names, f"a {ctype}")
    if ctype == "line":
        C = ctx.vector(ctx.require(tab, key, "point"), _join(key, "point"))
        d = ctx.vector(ctx.require(tab, key, "direction"), _join(key, "direction"), nonzero=True)
        return LineVar.value_from(C, d)
    c = ctx.vector(ctx.require(tab, key, "center"), _join(key, "center"))
    n = ctx.vector(ctx.require(tab, key, "normal"), _join(key, "normal"), nonzero=True)
    r = ctx.number(ctx.require(tab, key, "radius"), _join(key, "radius"), positive=True)
    return CircleVar.value_from(c, n, r)


def _parse_curves(ctx: ParseContext, data: dict, initial: Values, true: Values, fixed_sets: dict, need_truth: bool):
    out = {}
    tab_all = ctx.table(data.get("curves", {}), "curves")
    for name, tab in tab_all.items():
        key = _join("curves", name)
        tab = ctx.table(tab, key)
        ctype = ctx.choice(ctx.require(tab, key, "type", f"one of {', '.join(CURVE_TYPES)}"), _join(key, "type"),
                           CURVE_TYPES, "curve type")
        ctx.keys(tab, key, CURVE_KEYS[ctype], f"a {ctype}")
        var = LineVar(name) if ctype == "line" else CircleVar(name)
        initial.set(var, _curve_value(ctx, ctype, ctx.require(tab, key, "initial"), _join(key, "initial")))
        if "true" in tab:
            true.set(var, _curve_value(ctx, ctype, tab["true"], _join(key, "true")))
        elif need_truth:
            raise ctx.error(_join(key, "true"), "missing (the [simulate] block draws points from the true values)")
        fixed = ctx.strings(tab.get("fixed", []), _join(key, "fixed"))
        fixed_sets[var] = _expand(ctx, fixed, _join(key, "fixed"), ctype, var.tangent_names)
        if ctype == "line":
            curve = LineCurve(var)
            if "t_range" in tab:
                t_range = tuple(ctx.vector(tab["t_range"], _join(key, "t_range"), n=2))
                if "length" in tab:
                    ctx.number(tab["length"], _join(key, "length"), positive=True)
            elif "length" in tab:
                half = 0.5 * ctx.number(tab["length"], _join(key, "length"), positive=True)
                t_range = (-half, half)
            else:
                t_range = (-DEFAULT_LINE_HALF_RANGE, DEFAULT_LINE_HALF_RANGE)
        else:
            curve = CircleCurve(var)
            t_range = (0.0, 2 * np.pi)
            if "t_range_deg" in tab:
                t_range = tuple(np.radians(ctx.vector(tab["t_range_deg"], _join(key, "t_range_deg"), n=2)))
        if not t_range[1] > t_range[0]:
            rk = "t_range" if ctype == "line" else "t_range_deg"
            raise ctx.error(_join(key, rk), "must be [low, high] with low < high")
        out[name] = CurveEntry(name, ctype, var, curve, t_range)
    return out


def _parse_points(ctx: ParseContext, data: dict, initial: Values, true: Values, fixed_sets: dict):
    out = {}
    for name, tab in ctx.table(data.get("points", {}), "points").items():
        key = _join("points", name)
        tab = ctx.table(tab, key)
        ctx.keys(tab, key, ("initial", "true", "fixed"), "a point")
        var = Point3Var(name)
        initial.set(var, ctx.vector(ctx.require(tab, key, "initial"), _join(key, "initial")))
        if "true" in tab:
            true.set(var, ctx.vector(tab["true"], _join(key, "true")))
        fixed = ctx.strings(tab.get("fixed", []), _join(key, "fixed"))
        fixed_sets[var] = _expand(ctx, fixed, _join(key, "fixed"), "point", var.tangent_names)
        out[name] = var
    return out


# ---------------------------------------------------------------------------------------------
# observations
# ---------------------------------------------------------------------------------------------


def _ref(ctx: ParseContext, tab: dict, key: str, name: str, pool: dict, what: str):
    ref = ctx.string(ctx.require(tab, key, name), _join(key, name))
    if ref not in pool:
        known = ", ".join(pool) if pool else "none defined"
        raise ctx.error(_join(key, name), f"unknown {what} '{ref}'; {what}s: {known}")
    return ref, pool[ref]


def _rows(ctx: ParseContext, tab: dict, key: str, columns: tuple, text_columns: tuple = ()):
    """Columns of an observation set from ``file`` (CSV) or inline ``rows``; plus a where-function."""
    if "file" in tab and "rows" in tab:
        raise ctx.error(_join(key, "rows"), "give either file or rows, not both")
    if "file" in tab:
        fkey = _join(key, "file")
        fname = ctx.string(tab["file"], fkey)
        fpath = ctx.resolve(fname)
        if not fpath.exists():
            raise ctx.error(fkey, f"file not found: {fpath}")
        data, lines = read_csv_table(fpath, columns, text_columns)
        return data, (lambda i, c=None: (fpath, f"line {lines[i]}" + (f", column '{c}'" if c else "")))
    if "rows" not in tab:
        raise ctx.error(_join(key, "file"), f"missing (give a CSV file with header {','.join(columns)}, or rows)")
    rkey = _join(key, "rows")
    rows = tab["rows"]
    if not isinstance(rows, list):
        raise ctx.error(rkey, f"must be an array of rows [{', '.join(columns)}], not {_type_name(rows)}")
    if not rows:
        raise ctx.error(rkey, "is empty: an observation set needs at least one row")
    data = {c: [] for c in columns}
    for i, row in enumerate(rows):
        k = _join(rkey, i)
        if not isinstance(row, list) or len(row) != len(columns):
            raise ctx.error(k, f"must be an array [{', '.join(columns)}]")
        for j, (c, x) in enumerate(zip(columns, row)):
            data[c].append(ctx.string(x, _join(k, j)) if c in text_columns else ctx.number(x, _join(k, j)))
    return data, (lambda i, c=None: (ctx.path, _join(rkey, i) + (f"[{columns.index(c)}]" if c else "")))


def _sigma(ctx: ParseContext, tab: dict, key: str, data: dict | None = None, where=None):
    s = ctx.number(tab["sigma"], _join(key, "sigma"), positive=True) if "sigma" in tab else DEFAULT_SIGMA_PX
    if data is not None and "sigma" in data:
        col = np.asarray(data["sigma"], float)
        for i, x in enumerate(col):
            if not x > 0:
                path, k = where(i, "sigma")
                raise InputError(path, k, f"sigma must be positive, not {x:g}")
        return col
    return s


def _part_edge(ctx: ParseContext, tab: dict, key: str, parts: dict):
    """(label, curve) of a ``curve_points`` set on a part's edge (``part`` and ``edge`` keys)."""
    from lp.scene.parts import part_curve

    if "curve" in tab:
        raise ctx.error(_join(key, "curve"), "give either curve or part and edge, not both")
    pname, entry = _ref(ctx, tab, key, "part", parts, "part")
    ekey = _join(key, "edge")
    label = ctx.string(ctx.require(tab, key, "edge", f"the label of an edge or outline of part '{pname}'"), ekey)
    try:
        return label, part_curve(entry, label)
    except KeyError:
        close = difflib.get_close_matches(label, list(entry.edges), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise ctx.error(ekey, f"part '{pname}' has no edge or outline '{label}'{hint}; "
                              f"known: {', '.join(entry.edges)}") from None


def _parse_observations(ctx: ParseContext, data: dict, cameras: dict, curves: dict, points: dict,
                        parts: dict | None = None) -> list:
    raw = data.get("observations", [])
    if not isinstance(raw, list):
        raise ctx.error("observations", f"must be an array of tables ([[observations]]), not {_type_name(raw)}")
    views = {n: c.view for n, c in cameras.items()}
    out = []
    for i, tab in enumerate(raw):
        key = _join("observations", i)
        tab = ctx.table(tab, key)
        otype = ctx.choice(ctx.require(tab, key, "type", f"one of {', '.join(OBSERVATION_TYPES)}"),
                           _join(key, "type"), OBSERVATION_TYPES, "observation type")
        ctx.keys(tab, key, OBS_KEYS[otype], f"{otype} observations")
        label = ctx.string(tab["label"], _join(key, "label")) if "label" in tab else ""
        try:
            if otype == "curve_points":
                cname, view = _ref(ctx, tab, key, "camera", views, "camera")
                if "part" in tab or "edge" in tab:
                    if "part" not in tab:
                        raise ctx.error(_join(key, "part"), "missing (an edge belongs to a part)")
                    elabel, curve = _part_edge(ctx, tab, key, parts or {})
                    label = label or f"{tab['part']} {elabel} in {cname}"
                else:
                    kname, entry = _ref(ctx, tab, key, "curve", curves, "curve")
                    curve = entry.curve
                cols, where = _rows(ctx, tab, key, CSV_COLUMNS[otype])
                q = np.column_stack([cols["u"], cols["v"]])
                out.append(CurvePoints(view, curve, q, _sigma(ctx, tab, key, cols, where), label=label))
            elif otype == "control_points":
                cname, view = _ref(ctx, tab, key, "camera", views, "camera")
                cols, where = _rows(ctx, tab, key, CSV_COLUMNS[otype])
                P = np.column_stack([cols["X"], cols["Y"], cols["Z"]])
                q = np.column_stack([cols["u"], cols["v"]])
                out.append(ControlPoints(view, P, q, _sigma(ctx, tab, key, cols, where),
                                         label=label or f"control points in {cname}"))
            elif otype == "tie_points":
                cols, where = _rows(ctx, tab, key, CSV_COLUMNS[otype], text_columns=("point", "camera"))
                row_views, index, names = [], [], {}
                for r, (pname, cname) in enumerate(zip(cols["point"], cols["camera"])):
                    if cname not in views:
                        path, k = where(r, "camera")
                        raise InputError(path, k, f"unknown camera '{cname}'; cameras: {', '.join(views)}")
                    row_views.append(views[cname])
                    index.append(names.setdefault(pname, len(names)))
                q = np.column_stack([cols["u"], cols["v"]])
                seen = {}
                for r, (p, v) in enumerate(zip(index, row_views)):
                    if (p, v) in seen:
                        path, k = where(r, "camera")
                        raise InputError(path, k, f"tie point '{cols['point'][r]}' appears twice in camera "
                                                  f"'{v.name}' (first at row {seen[(p, v)] + 1})")
                    seen[(p, v)] = r
                counts = np.bincount(index, minlength=len(names))
                for pname, j in names.items():
                    if counts[j] < 2:
                        path, k = where(index.index(j), "point")
                        raise InputError(path, k, f"tie point '{pname}' is seen in {counts[j]} image; at least 2 are needed")
                out.append(TiePoints(row_views, index, q, _sigma(ctx, tab, key, cols, where),
                                     label=label or "tie points"))
            else:  # imaged_point
                cname, view = _ref(ctx, tab, key, "camera", views, "camera")
                pname, var = _ref(ctx, tab, key, "point", points, "point")
                u = ctx.number(ctx.require(tab, key, "u"), _join(key, "u"))
                v = ctx.number(ctx.require(tab, key, "v"), _join(key, "v"))
                out.append(ImagedPoints(view, var, [[u, v]], _sigma(ctx, tab, key),
                                        label=label or f"point '{pname}' in {cname}"))
        except ValueError as exc:  # a constructor's own check
            raise ctx.error(key, str(exc)) from None
    return out


def _parse_simulate(ctx: ParseContext, tab, cameras: dict, curves: dict, true: Values, parts: dict | None = None):
    key = "simulate"
    parts = parts or {}
    tab = ctx.table(tab, key)
    ctx.keys(tab, key, SIMULATE_KEYS, "[simulate]")
    opt = SimulateOptions()
    if "seed" in tab:
        opt.seed = ctx.integer(tab["seed"], "simulate.seed", minimum=0)
    if "sigma_px" in tab:  # 0: noise-free points, weighted with σ = 1 px
        opt.sigma_px = ctx.number(tab["sigma_px"], "simulate.sigma_px", nonnegative=True)
    if "spacing_px" in tab:
        opt.spacing_px = ctx.number(tab["spacing_px"], "simulate.spacing_px", positive=True)
    if "points_per_curve" in tab:
        opt.points_per_curve = ctx.integer(tab["points_per_curve"], "simulate.points_per_curve", minimum=1)
    if "margin_px" in tab:
        opt.margin_px = ctx.number(tab["margin_px"], "simulate.margin_px", nonnegative=True)
    for name, pool in (("cameras", cameras), ("curves", curves), ("parts", parts)):
        if name in tab:
            sel = ctx.strings(tab[name], f"simulate.{name}")
            for j, s in enumerate(sel):
                if s not in pool:
                    what = name[:-1]
                    raise ctx.error(f"simulate.{name}[{j}]", f"unknown {what} '{s}'; {what}s: {', '.join(pool) or 'none'}")
            setattr(opt, name, tuple(sel))
        else:
            setattr(opt, name, tuple(pool))
    if not opt.curves and not opt.parts:
        raise ctx.error("simulate", "there are no curves or parts to simulate (add [curves.NAME] with true "
                                    "values or [parts.NAME])")
    rng = np.random.default_rng(opt.seed)
    obs = []
    for kname in opt.curves:
        entry = curves[kname]
        values = [true[v] for v in entry.curve.vars]
        n_total = 0
        for cname in opt.cameras:
            cam_e = cameras[cname]
            view = cam_e.view
            intr = Intrinsics.from_vector(true[view.intrinsics], width=view.width, height=view.height)
            R, C = PoseVar.split(true[view.pose])
            cam = Camera(intr, Pose(R, C), name=cname)
            q, _ = sample_curve(cam, entry.curve, values, opt.points_per_curve, opt.sigma_px, rng,
                                t_range=entry.t_range, margin_px=opt.margin_px)
            if len(q):
                obs.append(CurvePoints(view, entry.curve, q, opt.sigma_px if opt.sigma_px > 0 else 1.0))
                n_total += len(q)
        if n_total == 0:
            raise ctx.error(_join("curves", kname), "no simulated point of this curve falls in any image "
                                                    "(in front of the cameras and inside width x height)")
    if opt.parts:
        from lp.scene.parts import simulate_parts

        obs += simulate_parts(ctx, parts, opt.parts, cameras, opt.cameras, true, opt.spacing_px, opt.sigma_px,
                              opt.margin_px, rng)
    return opt, obs


# ---------------------------------------------------------------------------------------------
# priors, fixed, equal, options
# ---------------------------------------------------------------------------------------------


def _var_by_name(ctx: ParseContext, name: str, key: str, cameras, curves, points, quantity: str | None = None,
                 primitives: dict | None = None) -> Var:
    primitives = primitives or {}
    if name in curves:
        return curves[name].var
    if name in points:
        return points[name]
    if name in primitives:
        return primitives[name]
    if name in cameras:
        cam = cameras[name]
        if quantity is None:
            raise ctx.error(key, f"'{name}' is a camera; a distance needs a curve or a point")
        if quantity in PoseVar.present_names:
            return cam.pose
        if quantity in IntrinsicsVar.present_names:
            return cam.intrinsics
        raise ctx.error(key.rsplit(".", 1)[0] + ".name",
                        f"camera '{name}' has no quantity '{quantity}'; it has "
                        f"{', '.join(PoseVar.present_names + IntrinsicsVar.present_names)}")
    known = list(curves) + list(points) + list(primitives) + (list(cameras) if quantity is not None else [])
    raise ctx.error(key, f"unknown variable '{name}'; known: {', '.join(known) or 'none'}")


def _parse_priors(ctx: ParseContext, data: dict, cameras, curves, points, primitives: dict | None = None) -> list:
    raw = data.get("priors", [])
    if not isinstance(raw, list):
        raise ctx.error("priors", f"must be an array of tables ([[priors]]), not {_type_name(raw)}")
    out = []
    for i, tab in enumerate(raw):
        key = _join("priors", i)
        tab = ctx.table(tab, key)
        ptype = ctx.choice(ctx.require(tab, key, "type", f"one of {', '.join(PRIOR_TYPES)}"), _join(key, "type"),
                           PRIOR_TYPES, "prior type")
        ctx.keys(tab, key, PRIOR_KEYS[ptype], f"a {ptype} prior")
        sigma = ctx.number(ctx.require(tab, key, "sigma"), _join(key, "sigma"), positive=True)
        if ptype == "value":
            qname = ctx.string(ctx.require(tab, key, "name"), _join(key, "name"))
            vname = ctx.string(ctx.require(tab, key, "variable"), _join(key, "variable"))
            var = _var_by_name(ctx, vname, _join(key, "variable"), cameras, curves, points, quantity=qname,
                               primitives=primitives)
            if vname in (primitives or {}) and qname not in var.present_names:
                qname = qname.replace("_", " ")  # "down_radius" -> "down radius"
            value = ctx.number(ctx.require(tab, key, "value"), _join(key, "value"))
            try:
                out.append(ValuePrior(var, qname, value, sigma))
            except ValueError as exc:
                raise ctx.error(_join(key, "name"), str(exc)) from None
        else:
            a = _var_by_name(ctx, ctx.string(ctx.require(tab, key, "a"), _join(key, "a")), _join(key, "a"),
                             cameras, curves, points, primitives=primitives)
            b = _var_by_name(ctx, ctx.string(ctx.require(tab, key, "b"), _join(key, "b")), _join(key, "b"),
                             cameras, curves, points, primitives=primitives)
            if a is b:
                raise ctx.error(_join(key, "b"), "a distance needs two different variables")
            d = ctx.number(ctx.require(tab, key, "distance"), _join(key, "distance"), positive=True)
            try:
                out.append(DistancePrior(a, b, d, sigma))
            except ValueError as exc:
                raise ctx.error(key, str(exc)) from None
    return out


def _components(ctx: ParseContext, ref: str, key: str, cameras, curves, points, primitives: dict | None = None) -> list:
    """``NAME`` or ``NAME.PARAM`` -> list of (var, set of tangent names)."""
    primitives = primitives or {}
    name, _, comp = ref.partition(".")
    if name in primitives:
        from lp.scene.parts import expand_components

        v = primitives[name]
        return [(v, expand_components(ctx, [comp or "all"], key, v) if comp else set(v.tangent_names))]
    if name in cameras:
        cam = cameras[name]
        if not comp:
            return [(cam.pose, set(POSE_TANGENT)), (cam.intrinsics, set(INTRINSIC_NAMES))]
        if comp in POSE_TANGENT or comp in ALIASES["pose"]:
            return [(cam.pose, _expand(ctx, [comp], key, "pose", POSE_TANGENT))]
        if comp in INTRINSIC_NAMES or comp in ALIASES["intrinsics"]:
            comps = _expand(ctx, [comp], key, "intrinsics", INTRINSIC_NAMES)
            if cam.single_f and comps & {"fx", "fy"}:
                comps |= {"fx", "fy"}
            return [(cam.intrinsics, comps)]
        raise ctx.error(key, f"camera '{name}' has no parameter '{comp}'; known: pose, intrinsics, "
                             f"{', '.join(POSE_TANGENT + INTRINSIC_NAMES)}")
    if name in curves:
        e = curves[name]
        return [(e.var, _expand(ctx, [comp or "all"], key, e.type, e.var.tangent_names))]
    if name in points:
        v = points[name]
        return [(v, _expand(ctx, [comp or "all"], key, "point", v.tangent_names))]
    known = list(cameras) + list(curves) + list(points) + list(primitives)
    raise ctx.error(key, f"unknown name '{name}'; known: {', '.join(known)}")


def _parse_fixed_equal(ctx: ParseContext, data: dict, cameras, curves, points, fixed_sets: dict, equal: list,
                       primitives: dict | None = None):
    for i, ref in enumerate(ctx.strings(data.get("fixed", []), "fixed")):
        for var, comps in _components(ctx, ref, _join("fixed", i), cameras, curves, points, primitives):
            fixed_sets.setdefault(var, set()).update(comps)
    raw = data.get("equal", [])
    if not isinstance(raw, list):
        raise ctx.error("equal", f"must be an array of pairs [\"a.radius\", \"b.radius\"], not {_type_name(raw)}")
    for i, pair in enumerate(raw):
        key = _join("equal", i)
        pair = ctx.strings(pair, key)
        if len(pair) != 2:
            raise ctx.error(key, f"must be a pair of two names, not {len(pair)}")
        sides = []
        for j, ref in enumerate(pair):
            k = _join(key, j)
            if "." not in ref:
                raise ctx.error(k, f"name a single parameter as NAME.PARAM (e.g. '{ref}.radius')")
            comps = _components(ctx, ref, k, cameras, curves, points, primitives)
            var, names = comps[0]
            if len(comps) != 1 or len(names) != 1:
                raise ctx.error(k, f"'{ref}' names several parameters; name one")
            (comp,) = names
            if var.additive[var.tangent_names.index(comp)] is None:
                additive = [n for n, a in zip(var.tangent_names, var.additive) if a is not None]
                raise ctx.error(k, f"'{comp}' of {var.label} is not an additive parameter and cannot be tied; "
                                   f"tieable: {', '.join(additive) or 'none'}")
            sides.append((var, comp))
        equal.append(tuple(sides))


def _parse_solver(ctx: ParseContext, tab) -> SolveOptions:
    tab = ctx.table(tab, "solver")
    ctx.keys(tab, "solver", SOLVER_KEYS, "[solver]")
    kw = {}
    if "method" in tab:
        kw["method"] = ctx.choice(tab["method"], "solver.method", ("gn", "lm"), "method")
    if "max_iterations" in tab:
        kw["max_iterations"] = ctx.integer(tab["max_iterations"], "solver.max_iterations", minimum=1)
    for k in ("xtol", "ftol", "rank_tol"):
        if k in tab:
            kw[k] = ctx.number(tab[k], f"solver.{k}", positive=True)
    return SolveOptions(**kw)


def _parse_report(ctx: ParseContext, tab) -> ReportOptions:
    tab = ctx.table(tab, "report")
    ctx.keys(tab, "report", REPORT_KEYS, "[report]")
    opt = ReportOptions()
    if "scale_by_sigma0" in tab:
        opt.scale_by_sigma0 = ctx.boolean(tab["scale_by_sigma0"], "report.scale_by_sigma0")
    if "alpha" in tab:
        a = ctx.number(tab["alpha"], "report.alpha", positive=True)
        if not a < 1:
            raise ctx.error("report.alpha", f"must be between 0 and 1, not {a:g}")
        opt.alpha = a
    if "n_residuals" in tab:
        opt.n_residuals = ctx.integer(tab["n_residuals"], "report.n_residuals", minimum=0)
    return opt


def _to_problem_fixed(fixed_sets: dict) -> list:
    out = []
    for var, comps in fixed_sets.items():
        if not comps:
            continue
        if set(comps) >= set(var.tangent_names):
            out.append(var)
        else:
            out.append((var, tuple(n for n in var.tangent_names if n in comps)))
    return out


# ---------------------------------------------------------------------------------------------
# entry points
# ---------------------------------------------------------------------------------------------


def scene_from_dict(data: dict, path=None) -> Scene:
    """Build a :class:`Scene` from an already parsed document (``path``: for messages and relative files)."""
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
    cameras = parse_cameras(ctx, data, initial, true, fixed_sets, equal)
    curves = _parse_curves(ctx, data, initial, true, fixed_sets, need_truth=has_sim)
    points = _parse_points(ctx, data, initial, true, fixed_sets)
    seen = {}
    for group, names in (("cameras", cameras), ("curves", curves), ("points", points)):
        for n in names:
            if n in seen:
                raise ctx.error(_join(group, n), f"the name '{n}' is already used in [{seen[n]}]; names must be unique")
            seen[n] = group
    parts = {}
    if "parts" in data:
        from lp.scene.parts import parse_parts

        parts = parse_parts(ctx, data, initial, true, fixed_sets, seen)
    primitives = {n: v for e in parts.values() for n, v in e.variables.items()}
    observations = _parse_observations(ctx, data, cameras, curves, points, parts)
    sim = None
    if has_sim:
        sim, sim_obs = _parse_simulate(ctx, data["simulate"], cameras, curves, true, parts)
        observations += sim_obs
    priors = _parse_priors(ctx, data, cameras, curves, points, primitives)
    if not observations:
        raise ctx.error("observations", "the scene has no observations: add [[observations]] or a [simulate] block")
    _parse_fixed_equal(ctx, data, cameras, curves, points, fixed_sets, equal, primitives)
    solver = _parse_solver(ctx, data.get("solver", {}))
    report = _parse_report(ctx, data.get("report", {}))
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
        fixed=_to_problem_fixed(fixed_sets), equal=equal, solver=solver, report_options=report,
        simulate=sim, units=units, parts=parts, primitives=primitives,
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
