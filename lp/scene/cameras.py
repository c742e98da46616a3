"""The ``[cameras.NAME]`` section of a scene file (docs/scene-format.md, "Cameras"): intrinsics
(inline or an OpenCV camera file), pose (three forms), optional true values, shared intrinsics and
the ``free`` list; :func:`load_cameras` reads it from a file alone (``lp measure``, ``lp simulate``).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lp.camera import INTRINSIC_NAMES, Camera, Intrinsics, Pose
from lp.observations import View
from lp.scene.model import CameraEntry
from lp.scene.camera_formats import camera_file_format, read_camera_file
from lp.scene.reading import (ALIASES, MAX_F_PX, MAX_IMAGE_SIZE_PX, MIN_F_PX, ParseContext, Section, expand_names,
                              join_key, read_document)
from lp.variables import IntrinsicsVar, PoseVar, Values

__all__ = ["CameraSection", "parse_cameras", "parse_intrinsics", "parse_pose", "load_cameras",
           "INTRINSIC_KEYS", "POSE_KEYS", "CAMERA_KEYS", "POSE_TANGENT"]

#: inline intrinsics keys of ``[cameras.NAME]`` (and, without width and height, of ``true_intrinsics``).
INTRINSIC_KEYS = ("f", "fx", "fy", "cx", "cy", "skew", "k1", "k2", "k3", "p1", "p2", "width", "height")
#: pose keys of ``[cameras.NAME]`` and ``true_pose``.
POSE_KEYS = ("rvec", "tvec", "center", "phi_omega_kappa_deg", "look_at", "up")
#: every key of ``[cameras.NAME]``.
CAMERA_KEYS = ("file", "shared_intrinsics", "free", "true_pose", "true_intrinsics") + INTRINSIC_KEYS + POSE_KEYS
#: tangent names of a pose: rot_x, rot_y, rot_z, X0, Y0, Z0.
POSE_TANGENT = PoseVar.tangent_names


@dataclass
class CameraSection(Section):
    """The ``[cameras]`` section: ``entries`` are :class:`lp.scene.model.CameraEntry` by camera name."""

    def cameras(self, which: str = "initial") -> dict:
        """:class:`lp.camera.Camera` of every entry (name -> camera, file order) at the ``"initial"``
        (stated) or ``"true"`` values."""
        if which not in ("initial", "true"):
            raise ValueError(f"which must be 'initial' or 'true', not {which!r}")
        values = self.initial if which == "initial" else self.true
        return {name: e.view.camera(values) for name, e in self.entries.items()}


def parse_intrinsics(ctx: ParseContext, tab: dict, key: str, base: Intrinsics | None = None):
    """``(Intrinsics, single_f)`` from the inline keys of ``tab`` (at key path ``key``): f or fx and fy,
    cx, cy (default: the image centre of width x height), skew, k1..p2, width, height; ``base`` gives
    the value of every missing key (true intrinsics over the stated ones). ``single_f``: f was given
    (fx = fy). Raises InputError."""
    vals = {}
    single_f = False
    if "f" in tab:
        for k in ("fx", "fy"):
            if k in tab:
                raise ctx.error(join_key(key, k), "give either f (fx = fy) or fx and fy, not both")
        vals["fx"] = vals["fy"] = ctx.number(tab["f"], join_key(key, "f"), minimum=MIN_F_PX, maximum=MAX_F_PX)
        single_f = True
    elif "fx" in tab or "fy" in tab or base is None:
        for k in ("fx", "fy"):
            if k in tab:
                vals[k] = ctx.number(tab[k], join_key(key, k), minimum=MIN_F_PX, maximum=MAX_F_PX)
            elif base is None:
                other = "fy" if k == "fx" else "fx"
                raise ctx.error(join_key(key, k), "missing" + (f" (with {other} given)" if other in tab
                                                            else " (give f, or fx and fy)"))
    size = {}
    for k in ("width", "height"):
        if k in tab:
            size[k] = ctx.integer(tab[k], join_key(key, k), minimum=1, maximum=MAX_IMAGE_SIZE_PX)
        elif base is not None:
            size[k] = getattr(base, k)
        else:
            size[k] = None
    for k, dim in (("cx", "width"), ("cy", "height")):
        if k in tab:
            vals[k] = ctx.number(tab[k], join_key(key, k))
        elif base is None:
            if size[dim] is None:
                raise ctx.error(join_key(key, k), f"missing (or give {dim} for the image centre)")
            vals[k] = (size[dim] - 1) / 2.0
    for k in ("skew", "k1", "k2", "k3", "p1", "p2"):
        if k in tab:
            vals[k] = ctx.number(tab[k], join_key(key, k))
    full = {n: (vals[n] if n in vals else (getattr(base, n) if base is not None else 0.0)) for n in INTRINSIC_NAMES}
    return Intrinsics(**full, width=size["width"], height=size["height"]), single_f


def parse_pose(ctx: ParseContext, tab: dict, key: str, required: bool, fallback: Pose | None = None) -> Pose | None:
    """The :class:`lp.camera.Pose` of ``tab`` from ``rvec`` + ``tvec``, ``center`` + ``phi_omega_kappa_deg``
    (degrees) or ``center`` + ``look_at`` (+ ``up``, default +Z). Without any pose key: ``fallback``
    (a camera file's pose) if given, else InputError when ``required``, else None."""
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
        raise ctx.error(join_key(key, present[-1]), f"give one pose form only, found {' and '.join(forms)}")
    if "up" in tab and "look_at" not in tab:
        raise ctx.error(join_key(key, "up"), "up is only used with look_at")
    try:
        if forms == ["rvec/tvec"]:
            if "center" in tab:
                raise ctx.error(join_key(key, "center"), "give center with phi_omega_kappa_deg or look_at, not with rvec/tvec")
            rvec = ctx.vector(ctx.require(tab, key, "rvec", "with tvec"), join_key(key, "rvec"))
            tvec = ctx.vector(ctx.require(tab, key, "tvec", "with rvec"), join_key(key, "tvec"))
            return Pose.from_rt(rvec, tvec)
        if not forms:
            raise ctx.error(join_key(key, "center"), "center needs phi_omega_kappa_deg or look_at to give the orientation")
        C = ctx.vector(ctx.require(tab, key, "center", f"with {forms[0]}"), join_key(key, "center"))
        if forms == ["phi_omega_kappa_deg"]:
            pok = ctx.vector(tab["phi_omega_kappa_deg"], join_key(key, "phi_omega_kappa_deg"))
            phi, omega, kappa = np.radians(pok)
            return Pose.from_phi_omega_kappa(phi, omega, kappa, C)
        target = ctx.vector(tab["look_at"], join_key(key, "look_at"))
        up = ctx.vector(tab["up"], join_key(key, "up"), nonzero=True) if "up" in tab else np.array([0.0, 0.0, 1.0])
        try:
            return Pose.look_at(C, target, up)
        except ValueError as exc:
            raise ctx.error(join_key(key, "look_at"), f"{exc} (look_at equal to center, or parallel to up)") from None
    except ValueError as exc:  # from the rotation code
        raise ctx.error(key, str(exc)) from None


def parse_cameras(ctx: ParseContext, data: dict) -> CameraSection:
    """The ``[cameras.NAME]`` tables of the document ``data`` (at least one is required): a
    :class:`CameraSection` with a :class:`lp.scene.model.CameraEntry` per camera (file order), the
    stated (``initial``) and ``true`` values of their pose and intrinsics variables (a camera without
    ``true_pose`` / ``true_intrinsics`` is its own truth), the components not in ``free`` as ``fixed``
    and fx = fy as an ``equal`` pair for a single free ``f``. Errors raise
    :class:`lp.errors.InputError` located with ``ctx``."""
    initial, true, fixed_sets, equal = Values(), Values(), {}, []
    cams_tab = ctx.table(ctx.require(data, "", "cameras", "at least one [cameras.NAME]"), "cameras")
    if not cams_tab:
        raise ctx.error("cameras", "no camera defined (add a [cameras.NAME] table)")
    parsed = {}
    # pass 1: each camera's own tables
    for name, tab in cams_tab.items():
        key = join_key("cameras", name)
        tab = ctx.table(tab, key)
        ctx.keys(tab, key, CAMERA_KEYS, "a camera")
        parsed[name] = tab
    entries = {}
    owners = {}
    # pass 2: cameras that own their intrinsics, then the ones that share them
    order = [n for n in parsed if "shared_intrinsics" not in parsed[n]] + \
            [n for n in parsed if "shared_intrinsics" in parsed[n]]
    for name in order:
        tab, key = parsed[name], join_key("cameras", name)
        file_pose = None
        intr_keys = [k for k in INTRINSIC_KEYS if k in tab]
        if "shared_intrinsics" in tab:
            other = ctx.string(tab["shared_intrinsics"], join_key(key, "shared_intrinsics"))
            if other not in parsed:
                raise ctx.error(join_key(key, "shared_intrinsics"),
                                f"unknown camera '{other}'; cameras: {', '.join(parsed)}")
            if "shared_intrinsics" in parsed[other]:
                raise ctx.error(join_key(key, "shared_intrinsics"),
                                f"camera '{other}' shares its intrinsics itself; name the camera that defines them")
            for k in intr_keys + (["file"] if "file" in tab else []) + (["true_intrinsics"] if "true_intrinsics" in tab else []):
                raise ctx.error(join_key(key, k), f"the intrinsics are shared from camera '{other}'; give them there")
            owner = entries[other]
            iv, intr, single_f = owner.view.intrinsics, owners[other][0], owner.single_f
            owner_name = other
        else:
            if "file" in tab:
                fkey = join_key(key, "file")
                fpath = ctx.resolve(ctx.string(tab["file"], fkey), fkey)
                if not (fpath.is_file() or camera_file_format(fpath) == "colmap" and fpath.exists()):
                    raise ctx.error(fkey, f"camera file not found: {fpath}")
                for k in intr_keys:
                    raise ctx.error(join_key(key, k), "give the intrinsics either in the camera file or inline, not both")
                got = read_camera_file(fpath, name)
                if isinstance(got, Camera):
                    intr, file_pose = got.intrinsics, got.pose
                else:
                    intr = got
                single_f = False
            else:
                intr, single_f = parse_intrinsics(ctx, tab, key)
            iv = IntrinsicsVar(name)
            initial.set(iv, IntrinsicsVar.value_from(intr))
            true_intr = intr
            if "true_intrinsics" in tab:
                tkey = join_key(key, "true_intrinsics")
                ttab = ctx.table(tab["true_intrinsics"], tkey)
                ctx.keys(ttab, tkey, INTRINSIC_KEYS[:11], "true intrinsics")
                if single_f and ("fx" in ttab or "fy" in ttab):
                    raise ctx.error(join_key(tkey, "fx" if "fx" in ttab else "fy"),
                                    "this camera has a single f (fx = fy); give f")
                true_intr, _ = parse_intrinsics(ctx, ttab, tkey, base=intr)
            true.set(iv, IntrinsicsVar.value_from(true_intr))
            owners[name] = (intr, true_intr)
            owner_name = name
        pose = parse_pose(ctx, tab, key, required=True, fallback=file_pose)
        pv = PoseVar(name)
        initial.set(pv, PoseVar.value_from_pose(pose))
        true_pose = pose
        if "true_pose" in tab:
            tkey = join_key(key, "true_pose")
            ttab = ctx.table(tab["true_pose"], tkey)
            ctx.keys(ttab, tkey, POSE_KEYS, "a pose")
            true_pose = parse_pose(ctx, ttab, tkey, required=True)
        true.set(pv, PoseVar.value_from_pose(true_pose))
        # what is adjusted
        free = ctx.strings(tab.get("free", []), join_key(key, "free"))
        free_pose, free_intr = set(), set()
        for i, n in enumerate(free):
            fk = join_key(join_key(key, "free"), i)
            if n in ALIASES["pose"] or n in POSE_TANGENT:
                free_pose |= expand_names(ctx, [n], fk, "pose", POSE_TANGENT)
            elif n in ALIASES["intrinsics"] or n in INTRINSIC_NAMES:
                if "shared_intrinsics" in tab:
                    raise ctx.error(fk, f"the intrinsics are shared from camera '{owner_name}'; "
                                        f"list free intrinsics in its free list")
                comps = expand_names(ctx, [n], fk, "intrinsics", INTRINSIC_NAMES)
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
    return CameraSection({n: entries[n] for n in parsed}, initial, true, fixed_sets, equal)  # file order



def load_cameras(path, document: dict | None = None) -> CameraSection:
    """The ``[cameras.NAME]`` tables of the scene file ``path`` as a :class:`CameraSection`, ignoring
    the file's other sections (``document``: the file's already parsed document, read again if None).
    Raises :class:`lp.errors.InputError` naming the file and key: no ``cameras`` table, or a bad one."""
    path = Path(path)
    ctx = ParseContext(path)
    doc = ctx.table(read_document(path) if document is None else document, "")
    if "cameras" not in doc:
        raise ctx.error("cameras", "missing (give [cameras.NAME] tables in the scene-file camera format)")
    return parse_cameras(ctx, {"cameras": doc["cameras"]})
