"""Writing scene files (docs/scene-format.md, docs/simulation.md): the TOML text of a scene
document, the ``[cameras.NAME]`` table of a camera entry, and the ``scene.toml`` and CSV files
``lp simulate`` writes.
"""
from __future__ import annotations

import copy
import csv
import math
import re
from pathlib import Path

import numpy as np

from lp.camera import INTRINSIC_NAMES, Intrinsics, Pose
from lp.errors import InputError
from lp.scene.parts import POSE_KEYS, PRIMITIVE_TYPES
from lp.variables import PoseVar

__all__ = ["format_number", "write_csv", "camera_table", "parts_with_truth", "write_simulated_scene", "toml_dumps"]


def format_number(x) -> str:
    """``x`` as CSV text: ``repr`` of the float (round-trips exactly), ``nan`` for NaN or inf."""
    x = float(x)
    return "nan" if not math.isfinite(x) else repr(x)


def write_csv(path: Path, header, rows) -> None:
    """Write a CSV file: the ``header`` row, then ``rows`` (already formatted, e.g. with
    :func:`format_number`). InputError naming the file when it cannot be written."""
    try:
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            w.writerows(rows)
    except OSError as exc:
        raise InputError(path, None, f"cannot write ({exc.strerror or exc})") from None


def camera_table(entry, initial, true) -> dict:
    """The ``[cameras.NAME]`` table (a dict for :func:`toml_dumps`) of a
    :class:`lp.scene.model.CameraEntry` at the ``initial`` values: inline intrinsics (or
    ``shared_intrinsics``), ``rvec`` / ``tvec``, ``true_intrinsics`` / ``true_pose`` where the ``true``
    values differ, and its ``free`` list; read back by :func:`lp.scene.load_cameras` to the same values."""
    view = entry.view
    tab = {}
    if entry.intrinsics_owner != entry.name:
        tab["shared_intrinsics"] = entry.intrinsics_owner
    else:
        I0 = Intrinsics.from_vector(initial[view.intrinsics], width=view.width, height=view.height)
        It = Intrinsics.from_vector(true[view.intrinsics], width=view.width, height=view.height)

        def intr_keys(I):
            d = {}
            if entry.single_f:
                d["f"] = I.fx
            else:
                d["fx"], d["fy"] = I.fx, I.fy
            for k in INTRINSIC_NAMES[2:]:
                d[k] = getattr(I, k)
            return d

        tab.update(intr_keys(I0))
        if I0.width:
            tab["width"] = I0.width
        if I0.height:
            tab["height"] = I0.height
        d0, dt = intr_keys(I0), intr_keys(It)
        diff = {k: v for k, v in dt.items() if v != d0[k]}
        if diff:
            tab["true_intrinsics"] = diff
    R0, C0 = PoseVar.split(initial[view.pose])
    Rt, Ct = PoseVar.split(true[view.pose])
    p0, pt = Pose(R0, C0), Pose(Rt, Ct)
    tab["rvec"], tab["tvec"] = [float(x) for x in p0.rvec], [float(x) for x in p0.tvec]
    if not (np.array_equal(R0, Rt) and np.array_equal(C0, Ct)):
        tab["true_pose"] = {"rvec": [float(x) for x in pt.rvec], "tvec": [float(x) for x in pt.tvec]}
    free = list(entry.free_pose) + list(entry.free_intrinsics)
    if entry.single_f and "fx" in free:
        free = [x for x in free if x not in ("fx", "fy")] + ["f"]
    if free:
        tab["free"] = free
    return tab


def parts_with_truth(parts_tab: dict) -> dict:
    """A copy of the [parts] tables where every primitive without ``true`` gets ``true`` = its design
    (the values simulated from), so that ``lp adjust`` reports truth and err/σ."""
    out = copy.deepcopy(parts_tab)
    for ptab in out.values():
        for ltab in (ptab.get("primitives") or {}).values():
            if isinstance(ltab, dict) and "true" not in ltab:
                keys = PRIMITIVE_TYPES.get(ltab.get("type"), ()) + POSE_KEYS
                ltab["true"] = {k: ltab[k] for k in keys if k in ltab}
    return out


def write_simulated_scene(path: Path, part_doc, parts, cam_entries, initial, true, observations, part_path,
                          cameras_path, settings) -> None:
    """Write the ``scene.toml`` of ``lp simulate`` to ``path``: a title and description naming the
    inputs and ``settings`` (spacing_px, sigma, outlier_fraction, seed), the units, solver and report of
    ``part_doc`` (the part file's document), one :func:`camera_table` per entry of ``cam_entries`` (at
    ``initial`` / ``true``), the part file's ``[parts]`` with the design as truth
    (:func:`parts_with_truth`; ``parts`` names them) and the ``observations`` tables.
    InputError naming the file when it cannot be written."""
    doc = {
        "title": f"simulated: {', '.join(parts)} in {', '.join(cam_entries)}",
        "description": (f"lp simulate {part_path} {cameras_path}: spacing {settings['spacing_px']:g} px, "
                        f"sigma {settings['sigma']:g} px, outliers {settings['outlier_fraction']:g}, "
                        f"seed {settings['seed']}"),
        "units": part_doc.get("units", "mm") if isinstance(part_doc.get("units"), str) else "mm",
        "cameras": {n: camera_table(e, initial, true) for n, e in cam_entries.items()},
        "parts": parts_with_truth(part_doc["parts"]),
        "observations": observations,
    }
    for k in ("solver", "report"):
        if isinstance(part_doc.get(k), dict):
            doc[k] = part_doc[k]
    text = "# written by lp simulate (docs/simulation.md); run: lp adjust " + str(path.name) + "\n" + toml_dumps(doc)
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise InputError(path, None, f"cannot write ({exc.strerror or exc})") from None


_BARE = re.compile(r"[A-Za-z0-9_-]+\Z")


def _toml_key(k: str) -> str:
    """A key as written: bare when it can be, else quoted."""
    return k if _BARE.match(k) else _toml_str(k)


_TOML_ESCAPES = {"\\": "\\\\", '"': '\\"', "\n": "\\n", "\t": "\\t", "\r": "\\r", "\b": "\\b", "\f": "\\f"}
_TOML_SPECIAL = re.compile(r'[\\"\x00-\x1f\x7f]')


def _toml_str(s: str) -> str:
    """A basic TOML string: quotes, backslashes and every control character (U+0000-U+001F, U+007F,
    which TOML does not allow raw) escaped, so that ``tomllib`` reads ``s`` back."""
    out = _TOML_SPECIAL.sub(lambda m: _TOML_ESCAPES.get(m.group(), f"\\u{ord(m.group()):04x}"), s)
    return f'"{out}"'


def _toml_value(v) -> str:
    """An inline TOML value of a bool, int, float (finite), str, list/tuple/array or dict."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        x = float(v)
        if not math.isfinite(x):
            raise ValueError("TOML cannot hold NaN or inf here")
        r = repr(x)
        return r if ("." in r or "e" in r or "n" in r) else r + ".0"
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def toml_dumps(doc: dict) -> str:
    """The TOML text of a scene document (``tomllib.loads`` gives ``doc`` back): scalars and arrays as ``key = value``; a dict as a
    ``[table]`` at the first two levels (``[cameras.left]``) or when it holds a dict, else inline; a
    list of dicts as ``[[array of tables]]``. Tables with only sub-tables get no header line."""
    lines = []

    def is_table_array(v):
        return isinstance(v, list) and len(v) > 0 and all(isinstance(x, dict) for x in v)

    def as_table(v, depth):
        return isinstance(v, dict) and (depth <= 2 or any(isinstance(x, dict) for x in v.values()))

    def emit(tab: dict, name: str, depth: int, header: str | None):
        simple = [(k, v) for k, v in tab.items() if not as_table(v, depth + 1) and not is_table_array(v)]
        if header is not None and (simple or not tab):
            lines.append("")
            lines.append(header)
        for k, v in simple:
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        for k, v in tab.items():
            sub = f"{name}.{_toml_key(k)}" if name else _toml_key(k)
            if as_table(v, depth + 1):
                emit(v, sub, depth + 1, f"[{sub}]")
            elif is_table_array(v):
                for item in v:
                    lines.append("")
                    lines.append(f"[[{sub}]]")
                    emit(item, sub, depth + 1, None)

    emit(doc, "", 0, None)
    return "\n".join(lines).lstrip("\n") + "\n"
