"""Reading scene documents: the file (TOML or YAML) into a dict, CSV observation tables, the
:class:`ParseContext` every section parser checks its values with, and the :class:`Section` it
returns (docs/scene-format.md).

Every problem raises :class:`lp.errors.InputError` naming the file, the key path
(``curves.rim.initial.radius``, ``observations[2].file``, ``line 7, column 'v'`` for a CSV) and what
is wrong, in one line.
"""
from __future__ import annotations

import csv
import difflib
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from lp.camera import INTRINSIC_NAMES
from lp.errors import InputError, one_line
from lp.scene.csvlines import csv_lines, regular_file
from lp.variables import CircleVar, LineVar, Point3Var, PoseVar, Values

__all__ = ["SCENE_EXTENSIONS", "ALIASES", "MAX_MAGNITUDE", "MAX_INTEGER", "MIN_DIRECTION_NORM", "MAX_NESTING", "MIN_F_PX", "MAX_F_PX", "MAX_IMAGE_SIZE_PX",
           "MAX_VALUES", "MAX_SCENE_BYTES", "MAX_PATH_BYTES", "MAX_NAME_BYTES", "ParseContext", "Section", "join_key", "type_name", "expand_names",
           "read_document", "read_csv_table"]

#: file extensions of scene files and their format.
SCENE_EXTENSIONS = {".toml": "toml", ".yaml": "yaml", ".yml": "yaml"}

#: the largest magnitude of any number of a scene file (positions and lengths in mm, pixels, f...):
#: beyond it OpenCascade and the solver lose every digit (a CSG leaf at 1e200 mm crashed OpenCascade).
MAX_MAGNITUDE = 1e7
#: physical ranges of the focal length (px) and of the image width and height (px), in scene and camera
#: files (f = 1e-308 broke OpenCascade's hidden-line removal).
MIN_F_PX, MAX_F_PX = 1.0, 1e7
MAX_IMAGE_SIZE_PX = 100_000
#: the largest integer of a scene file (2**53: every integer up to it is exactly a float).
MAX_INTEGER = 2**53
#: the shortest direction or normal vector accepted (a shorter one has no reliable direction).
MIN_DIRECTION_NORM = 1e-9
#: the deepest nesting of arrays and tables in a scene document (and of parentheses in a CSG expression).
MAX_NESTING = 100
#: the most values (array items and table entries) of a scene document, YAML aliases expanded.
MAX_VALUES = 10_000_000
#: the largest scene file read (bytes).
MAX_SCENE_BYTES = 64 << 20
#: the longest file path and path component (bytes) a scene may name (Linux's PATH_MAX and NAME_MAX:
#: the system refuses longer ones with an error, not "not found").
MAX_PATH_BYTES, MAX_NAME_BYTES = 4096, 255

#: aliases accepted in ``free`` / ``fixed`` lists, per variable kind, besides the tangent names.
ALIASES = {
    "pose": {"pose": PoseVar.tangent_names, "rotation": PoseVar.tangent_names[:3],
             "position": PoseVar.tangent_names[3:], "all": PoseVar.tangent_names},
    "intrinsics": {"intrinsics": INTRINSIC_NAMES, "all": INTRINSIC_NAMES, "f": ("fx", "fy"),
                   "distortion": ("k1", "k2", "k3", "p1", "p2"), "principal_point": ("cx", "cy")},
    "line": {"all": LineVar.tangent_names, "position": ("shift_u", "shift_v"), "direction": ("tilt_u", "tilt_v")},
    "circle": {"all": CircleVar.tangent_names, "center": ("X", "Y", "Z"), "normal": ("tilt_u", "tilt_v")},
    "point": {"all": Point3Var.tangent_names},
}


@dataclass
class Section:
    """What a section parser read: its ``entries`` (name -> entry, in file order), the ``initial`` and
    ``true`` values of its variables, the components it holds ``fixed`` (variable -> set of tangent
    names) and the ``equal`` pairs ``((var, name), (var, name))`` it ties; :func:`lp.scene.load_scene`
    merges the sections in file-format order."""

    entries: dict = field(default_factory=dict)
    initial: Values = field(default_factory=Values)
    true: Values = field(default_factory=Values)
    fixed: dict = field(default_factory=dict)
    equal: list = field(default_factory=list)



def join_key(key: str, sub) -> str:
    """The key path of ``sub`` under ``key``: ``key[sub]`` for an index, ``key.sub`` (or ``sub`` at the top)."""
    if isinstance(sub, int):
        return f"{key}[{sub}]"
    return f"{key}.{sub}" if key else str(sub)


def type_name(v) -> str:
    """How an error message names the type of a parsed value ("a string", "an array", "a table", ...)."""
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
        """The InputError (not raised) of ``problem`` at key path ``key`` of this file."""
        return InputError(self.path, key, problem)

    def resolve(self, name: str, key=None) -> Path:
        """A file name of the scene (the value at ``key``) as a path: ``~`` expanded, relative names from
        the scene's directory. InputError at ``key`` for a name the system cannot look up (a NUL
        character, an unknown ``~user``, a name or path component longer than the system accepts):
        asking the system about such a path raises instead of answering "not found"."""
        if "\0" in name:
            raise self.error(key, "the file name contains a NUL character")
        try:
            p = Path(name).expanduser()
        except RuntimeError:  # ~user of no such user
            raise self.error(key, f"cannot expand the '~' of the file name {name[:80]!r}") from None
        p = p if p.is_absolute() else self.base / p
        if len(os.fsencode(p)) >= MAX_PATH_BYTES or any(len(os.fsencode(c)) > MAX_NAME_BYTES for c in p.parts):
            raise self.error(key, f"the file name is too long ({len(name)} characters)")
        return p

    # -- typed getters: each returns the checked value or raises InputError at ``key`` ----------
    def table(self, v, key) -> dict:
        """``v`` as a table (a dict with string keys)."""
        if not isinstance(v, dict):
            raise self.error(key, f"must be a table, not {type_name(v)}")
        for k in v:
            if not isinstance(k, str):
                raise self.error(key, f"key {k!r} must be a string")
        return v

    def keys(self, tab: dict, key: str, allowed, what: str = ""):
        """Check that every key of ``tab`` is in ``allowed`` (an unknown one: error with the closest match)."""
        for k in tab:
            if k not in allowed:
                close = difflib.get_close_matches(k, allowed, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                where = f" for {what}" if what else ""
                raise self.error(join_key(key, k), f"unknown key{where}{hint}; known keys: {', '.join(allowed)}")

    def require(self, tab: dict, key: str, name: str, why: str = ""):
        """``tab[name]``; error "missing (why)" at ``key.name`` when absent."""
        if name not in tab:
            raise self.error(join_key(key, name), "missing" + (f" ({why})" if why else ""))
        return tab[name]

    def number(self, v, key, positive=False, nonnegative=False, minimum=None, maximum=MAX_MAGNITUDE) -> float:
        """``v`` as a finite float (not a boolean) with ``|v| <= maximum`` (default
        :data:`MAX_MAGNITUDE`, the physical range of every number of a scene file), optionally > 0,
        >= 0 or >= ``minimum``."""
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.error(key, f"must be a number, not {type_name(v)}")
        try:
            x = float(v)
        except OverflowError:
            raise self.error(key, f"is out of range (an integer of {len(str(abs(v)))} digits); "
                                  f"|value| <= {maximum:g} is accepted") from None
        if math.isnan(x):
            raise self.error(key, "is NaN; a finite number is needed")
        if math.isinf(x):
            raise self.error(key, "is infinite; a finite number is needed")
        if (positive or (minimum is not None and minimum > 0)) and not x > 0:
            raise self.error(key, f"must be positive, not {x:g}")
        if nonnegative and x < 0:
            raise self.error(key, f"must not be negative ({x:g})")
        if minimum is not None and x < minimum:
            raise self.error(key, f"is out of range ({x:g}); at least {minimum:g} is accepted")
        if abs(x) > maximum:
            bound = f"at most {maximum:g}" if (positive or nonnegative or (minimum is not None and minimum >= 0)) \
                else f"|value| <= {maximum:g}"
            raise self.error(key, f"is out of range ({x:g}); {bound} is accepted")
        return x

    def integer(self, v, key, minimum=None, maximum=MAX_INTEGER) -> int:
        """``v`` as an int (a float with an integer value is accepted), optionally >= ``minimum``, and
        <= ``maximum`` (default :data:`MAX_INTEGER`, the integers a float holds exactly)."""
        if isinstance(v, float) and math.isfinite(v) and v.is_integer():
            v = int(v)
        if isinstance(v, bool) or not isinstance(v, int):
            if isinstance(v, float):
                self.number(v, key, maximum=math.inf)  # NaN / inf message first
            raise self.error(key, f"must be an integer, not {type_name(v)}")
        if minimum is not None and v < minimum:
            raise self.error(key, f"must be at least {minimum}, not {_shown_int(v)}")
        if v > maximum:
            raise self.error(key, f"is out of range ({_shown_int(v)}); at most {maximum} is accepted")
        return int(v)

    def boolean(self, v, key) -> bool:
        """``v`` as true or false."""
        if not isinstance(v, bool):
            raise self.error(key, f"must be true or false, not {type_name(v)}")
        return v

    def string(self, v, key) -> str:
        """``v`` as a non-blank string."""
        if not isinstance(v, str):
            raise self.error(key, f"must be a string, not {type_name(v)}")
        if not v.strip():
            raise self.error(key, "must not be empty")
        return v

    def vector(self, v, key, n=3, nonzero=False, maximum=MAX_MAGNITUDE) -> np.ndarray:
        """``v`` (an array of ``n`` numbers, each ``|x| <= maximum``) as a float array, optionally not
        the zero vector (length > :data:`MIN_DIRECTION_NORM`)."""
        if not isinstance(v, list):
            raise self.error(key, f"must be an array of {n} numbers, not {type_name(v)}")
        if len(v) != n:
            raise self.error(key, f"must be an array of {n} numbers, it has {len(v)}")
        out = np.array([self.number(x, join_key(key, i), maximum=maximum) for i, x in enumerate(v)])
        if nonzero and not np.linalg.norm(out) > MIN_DIRECTION_NORM:
            raise self.error(key, f"must not be the zero vector (its length must exceed {MIN_DIRECTION_NORM:g})")
        return out

    def strings(self, v, key) -> list:
        """``v`` (an array of strings) as a list."""
        if isinstance(v, str):
            raise self.error(key, f"must be an array of strings, e.g. [\"{v}\"], not a string")
        if not isinstance(v, list):
            raise self.error(key, f"must be an array of strings, not {type_name(v)}")
        return [self.string(x, join_key(key, i)) for i, x in enumerate(v)]

    def choice(self, v, key, choices, what) -> str:
        """``v`` as one of ``choices`` (``what`` names them in the message)."""
        s = self.string(v, key)
        if s not in choices:
            close = difflib.get_close_matches(s, choices, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise self.error(key, f"unknown {what} '{s}'{hint}; known {what}s: {', '.join(choices)}")
        return s


def _shown_int(v: int) -> str:
    """An integer for an error message: itself, or its number of digits when it is huge."""
    s = str(abs(v))
    return str(v) if len(s) <= 20 else f"an integer of {len(s)} digits"


def expand_names(ctx: ParseContext, names, key, kind: str, tangent: tuple) -> set:
    """The tangent names a ``free`` / ``fixed`` list ``names`` (at key path ``key``) means: each entry a
    name of ``tangent`` or an alias of :data:`ALIASES` ``[kind]``; an unknown one raises InputError."""
    aliases = ALIASES.get(kind, {})
    out = set()
    for i, n in enumerate(names):
        if n in tangent:
            out.add(n)
        elif n in aliases:
            out.update(aliases[n])
        else:
            known = list(tangent) + [a for a in aliases if a not in tangent]
            raise ctx.error(join_key(key, i), f"unknown parameter '{n}' of a {kind}; known: {', '.join(known)}")
    return out



def read_document(path: Path) -> dict:
    """The parsed document (a dict) of the scene file ``path`` (TOML or YAML by its extension, :data:`SCENE_EXTENSIONS`).
    Unknown extension, a missing file or one that is not a regular file (:func:`lp.scene.csvlines.regular_file`)
    or is larger than :data:`MAX_SCENE_BYTES`, a parse error, nesting deeper than :data:`MAX_NESTING`
    or a YAML alias that makes a value contain itself raise :class:`lp.errors.InputError`."""
    fmt = SCENE_EXTENSIONS.get(path.suffix.lower())
    if fmt is None:
        raise InputError(path, None, f"unknown scene file extension '{path.suffix}'; expected "
                                     f"{', '.join(SCENE_EXTENSIONS)}")
    regular_file(path, None, "scene file", MAX_SCENE_BYTES)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(path, None, f"cannot read the file ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(path, None, f"not UTF-8 text (byte {exc.start})") from None
    try:
        data = _parse_text(path, fmt, text)
    except RecursionError:
        raise InputError(path, None, f"nested too deeply (arrays and tables nest at most {MAX_NESTING} deep)") from None
    if not isinstance(data, dict):
        raise InputError(path, None, f"the document must be a table (mapping) at the top, not {type_name(data)}")
    _check_nesting(path, data)
    return data


def _check_nesting(path, data) -> None:
    """Raise InputError when arrays and tables of ``data`` nest deeper than :data:`MAX_NESTING` (a YAML
    alias that makes a value contain itself nests without end) or hold more than :data:`MAX_VALUES`
    values counted with every YAML alias expanded (iterative: no recursion on the user's depth)."""
    stack = [(data, 1)]
    count = 0
    while stack:
        node, depth = stack.pop()
        if depth > MAX_NESTING:
            raise InputError(path, None, f"nested too deeply (arrays and tables nest at most {MAX_NESTING} deep)")
        count += len(node)
        if count > MAX_VALUES:
            raise InputError(path, None, f"too many values (more than {MAX_VALUES}, YAML aliases expanded)")
        children = node.values() if isinstance(node, dict) else node
        stack.extend((c, depth + 1) for c in children if isinstance(c, (dict, list)))


def _parse_text(path, fmt: str, text: str):
    """The TOML or YAML ``text`` of ``path`` parsed; a syntax error raises InputError."""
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
    return data


_COLUMN_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_ ]{0,31}\Z")


def _shown_field(s: str) -> str:
    """A CSV field for an error message: quoted, cut to 20 characters, control characters escaped."""
    cut = s if len(s) <= 20 else s[:20] + "..."
    return repr(cut) if not cut.isprintable() else f"'{cut}'"


def read_csv_table(path, columns: tuple, text_columns: tuple = (), optional: tuple = ("sigma",),
                   display=None):
    """Read a CSV observation file with a header row; returns ``{column: list}`` and line numbers.

    ``columns`` must all be present in the header (any order), ``optional`` ones may be, nothing
    else is allowed. Blank lines and lines starting with ``#`` are skipped. Values of
    ``text_columns`` are kept as strings, the others must be finite numbers of magnitude at most
    :data:`MAX_MAGNITUDE`. Raises InputError naming the file, the line and the column of the first bad
    value, or "no data rows"; a header naming none of the columns raises "not a CSV observation file"
    and the file's content is not quoted (it may be any file the scene names)."""
    path = Path(path)
    shown = display if display is not None else path
    lines = csv_lines(path, columns, shown)
    reader = csv.reader([ln for _, ln in lines], skipinitialspace=True)
    rows = list(reader)
    header_line, header = lines[0][0], [h.strip() for h in rows[0]]
    allowed = tuple(columns) + tuple(optional)
    expected = f"expected {','.join(columns)}" + (f" (optional: {','.join(optional)})" if optional else "")
    if not any(c in allowed for c in header):
        # not a CSV observation file at all (e.g. a system file): its content is not quoted
        raise InputError(shown, f"line {header_line}", f"not a CSV observation file: the header names no known column; {expected}")
    for j, c in enumerate(header):
        if c not in allowed:
            name = f"'{c}'" if _COLUMN_NAME.match(c) else f"number {j + 1}"
            raise InputError(shown, f"line {header_line}", f"unknown column {name} in the header; {expected}")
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
                raise InputError(shown, f"line {lineno}, column '{c}'", f"{_shown_field(s)} is not a number") from None
            if not math.isfinite(x):
                raise InputError(shown, f"line {lineno}, column '{c}'", f"{_shown_field(s)} is not a finite number")
            if abs(x) > MAX_MAGNITUDE:
                raise InputError(shown, f"line {lineno}, column '{c}'", f"{x:g} is out of range; |value| <= {MAX_MAGNITUDE:g} is accepted")
            data[c].append(x)
        numbers.append(lineno)
    if not numbers:
        raise InputError(shown, None, "no data rows (only the header)")
    return data, numbers

