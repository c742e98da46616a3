"""A small declarative CSG tree (seed 002 §4.2 A, GEMS): primitive leaves, transforms and booleans.

Leaves are the solids of docs/primitives.md in their canonical frames (``prim``):

=========================================  ====================================================
leaf                                       canonical frame
=========================================  ====================================================
``Box(name, length, width, height)``       x ∈ [−L/2, L/2], y ∈ [−W/2, W/2], z ∈ [0, H]
``Cylinder(name, radius, height)``         axis +z, base circle at z = 0, top at z = H
``Frustum(name, down_radius, up_radius,    axis +z, radius R1 at z = 0, R2 at z = H
height)``
``Sphere(name, radius)``                   centre at the origin
``Spheroid(name, a, b, c)``                centre at the origin, semi-axes a (x), b (y), c (z)
=========================================  ====================================================

Transforms act on a child node and map the child's coordinates into the parent's
(``p_parent = s R_parent_child p_child + t``, docs/conventions.md):

- ``Translate(node, (x, y, z))``: ``t_parent_child = (x, y, z)``;
- ``Rotate(node, (phi, omega, kappa))`` (degrees): ``R_parent_child = R_y(−φ) R_x(ω) R_z(κ)``, the
  seed's φ–ω–κ matrix (the same formula as the cameras' ``R_world_photo``, docs/conventions.md), so a
  primitive row of the seed's Table 11 (X0, Y0, Z0, φ, ω, κ) is
  ``Translate(Rotate(leaf, (φ, ω, κ)), (X0, Y0, Z0))``;
- ``Rotate(node, axis, angle_deg)``: ``R_parent_child = Exp(angle · axis/|axis|)`` (right-handed);
- ``Scale(node, s)``: uniform scaling about the parent's origin; a 3-tuple ``(sx, sy, sz)`` is accepted
  only directly on a ``Sphere``/``Spheroid`` leaf (its semi-axes are scaled in its own frame).

Booleans: ``Union(a, b)`` (``a | b``), ``Intersection(a, b)`` (``a & b``), ``Difference(a, b)``
(``a - b``). Nodes also have ``.translate(...)``, ``.rotate(...)``, ``.scale(...)``.

``part.leaves()`` flattens the tree: every leaf with its world pose ``T_world_prim = (R, t)`` and its
shape (dimensions after scaling). ``part.variables()`` gives one solid variable per leaf (the
``Var`` classes of :mod:`lp.primitives.solids`) and its initial value, named like the leaf.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lp.rotations import R_world_photo_from_phi_omega_kappa, exp_so3

__all__ = [
    "Node", "Leaf", "Box", "Cylinder", "Frustum", "Sphere", "Spheroid", "Transform", "Translate", "Rotate",
    "Scale", "Boolean", "Union", "Intersection", "Difference", "PlacedLeaf",
    "rotation_from_phi_omega_kappa_deg", "leaf_value", "solid_var_class",
]


def rotation_from_phi_omega_kappa_deg(phi_omega_kappa_deg) -> np.ndarray:
    """``R_parent_child = R_y(−φ) R_x(ω) R_z(κ)`` of three angles in degrees (seed 002's φ–ω–κ system)."""
    a = np.radians(np.asarray(phi_omega_kappa_deg, float).reshape(3))
    return R_world_photo_from_phi_omega_kappa(a[0], a[1], a[2])


@dataclass
class PlacedLeaf:
    """A leaf of a CSG tree with its world placement.

    ``R``, ``t``: the pose ``T_world_prim`` (``p_world = R p_prim + t``); ``shape``: the leaf's
    dimensions after the scalings above it (keys as in the leaf's constructor); ``subtracted``: True if
    the leaf's material is removed from the part (it sits on the right of an odd number of
    differences), so its surfaces face into empty space; ``path``: the operations from the root.
    """

    name: str
    kind: str
    shape: dict
    R: np.ndarray
    t: np.ndarray
    subtracted: bool = False
    path: tuple = ()
    leaf: "Leaf" = field(default=None, repr=False)

    def to_world(self, p_prim) -> np.ndarray:
        """World coordinates of points given in the primitive frame ((3,) or (N, 3))."""
        return np.asarray(p_prim, float) @ self.R.T + self.t


class Node:
    """Base class of CSG nodes (leaves, transforms, booleans)."""

    # ---- operators -------------------------------------------------------------------------
    def __or__(self, other: "Node") -> "Union":
        return Union(self, other)

    def __and__(self, other: "Node") -> "Intersection":
        return Intersection(self, other)

    def __sub__(self, other: "Node") -> "Difference":
        return Difference(self, other)

    def translate(self, xyz) -> "Translate":
        """``Translate(self, xyz)``: this node moved by the 3-vector ``xyz`` (part units, parent frame)."""
        return Translate(self, xyz)

    def rotate(self, *args) -> "Rotate":
        """``Rotate(self, *args)``: ``(phi, omega, kappa)`` in degrees, or ``axis, angle_deg`` (see :class:`Rotate`)."""
        return Rotate(self, *args)

    def scale(self, s) -> "Scale":
        """``Scale(self, s)``: uniform factor ``s`` (> 0), or a 3-tuple on a sphere/spheroid leaf
        (see :class:`Scale`)."""
        return Scale(self, s)

    # ---- flattening ------------------------------------------------------------------------
    def _walk(self, s, R, t, subtracted, path):  # pragma: no cover - abstract
        raise NotImplementedError

    def leaves(self) -> list:
        """Every leaf with its world pose and scaled shape (:class:`PlacedLeaf`), left to right.

        Raises ValueError if two leaves share a name (names key the solid variables).
        """
        out = list(self._walk(1.0, np.eye(3), np.zeros(3), False, ()))
        seen = set()
        for pl in out:
            if pl.name in seen:
                raise ValueError(f"two CSG leaves are named '{pl.name}': leaf names must be unique")
            seen.add(pl.name)
        return out

    def leaf(self, name: str) -> PlacedLeaf:
        """The placed leaf called ``name``."""
        for pl in self.leaves():
            if pl.name == name:
                return pl
        raise KeyError(f"no CSG leaf named '{name}'")

    def variables(self):
        """One solid variable per leaf and the initial values: ``(dict name -> Var, Values)``.

        The variable classes and their ``value_from`` come from :mod:`lp.primitives.solids`
        (box → BoxVar, cylinder → CylinderVar, frustum → FrustumVar, sphere → SphereVar,
        spheroid with a = b → SpheroidVar, otherwise EllipsoidVar).
        """
        from lp.variables import Values

        variables, values = {}, Values()
        for pl in self.leaves():
            var, value = solid_var_and_value(pl)
            variables[pl.name] = var
            values[var] = var.check_value(value)
        return variables, values

    def describe(self, indent: int = 0) -> str:  # pragma: no cover - cosmetic
        """The tree as indented text, ``indent`` blanks deep (for reading, not parsing)."""
        return " " * indent + repr(self)


# ------------------------------------------------------------------------------------------------
# Leaves
# ------------------------------------------------------------------------------------------------


class Leaf(Node):
    """A primitive solid in its canonical frame; ``shape`` holds its dimensions."""

    kind = "leaf"
    dims: tuple = ()

    def __init__(self, name: str, *values):
        if not isinstance(name, str) or not name:
            raise ValueError("a CSG leaf needs a non-empty name")
        if len(values) != len(self.dims):
            raise TypeError(f"{type(self).__name__} takes a name and {len(self.dims)} dimensions {self.dims}")
        self.name = name
        self.shape = {}
        for k, v in zip(self.dims, values):
            v = float(v)
            if not np.isfinite(v) or v < 0 or (v == 0 and k != "up_radius"):
                raise ValueError(f"{type(self).__name__} '{name}': {k} must be positive, got {v}")
            self.shape[k] = v

    def _scaled_shape(self, s):
        return {k: v * s for k, v in self.shape.items()}

    def _walk(self, s, R, t, subtracted, path):
        yield PlacedLeaf(self.name, self.kind, self._scaled_shape(s), R.copy(), t.copy(), subtracted,
                         path + (f"{self.kind} '{self.name}'",), self)

    def __repr__(self):
        args = ", ".join(f"{k}={v:g}" for k, v in self.shape.items())
        return f"{type(self).__name__}('{self.name}', {args})"


class Box(Leaf):
    """Box: length (x), width (y), height (z); x, y centred, z ∈ [0, H]."""

    kind = "box"
    dims = ("length", "width", "height")


class Cylinder(Leaf):
    """Cylinder: radius, height; axis +z, base at z = 0."""

    kind = "cylinder"
    dims = ("radius", "height")


class Frustum(Leaf):
    """Frustum of a cone: down radius (z = 0), up radius (z = H), height; axis +z."""

    kind = "frustum"
    dims = ("down_radius", "up_radius", "height")

    def __init__(self, name, down_radius, up_radius, height):
        super().__init__(name, down_radius, up_radius, height)
        if self.shape["down_radius"] == self.shape["up_radius"]:
            raise ValueError(f"Frustum '{name}': equal radii make a cylinder; use Cylinder")


class Sphere(Leaf):
    """Sphere: radius, centre at the origin."""

    kind = "sphere"
    dims = ("radius",)


class Spheroid(Leaf):
    """Spheroid / tri-axial ellipsoid: semi-axes a (x), b (y), c (z), centre at the origin."""

    kind = "spheroid"
    dims = ("a", "b", "c")


# ------------------------------------------------------------------------------------------------
# Transforms
# ------------------------------------------------------------------------------------------------


class Transform(Node):
    """A node moving its child: ``p_parent = s R p_child + t``."""

    def __init__(self, node: Node):
        if not isinstance(node, Node):
            raise TypeError(f"{type(self).__name__} needs a CSG node, got {type(node).__name__}")
        self.node = node

    def local(self):
        """``(s, R_parent_child, t_parent_child)`` of this transform."""
        raise NotImplementedError

    def _walk(self, s, R, t, subtracted, path):
        s2, R2, t2 = self.local()
        yield from self.node._walk(s * s2, R @ R2, t + s * (R @ t2), subtracted, path + (repr(self),))


class Translate(Transform):
    """``Translate(node, (x, y, z))``: the child's origin at (x, y, z) of the parent."""

    def __init__(self, node, xyz):
        super().__init__(node)
        self.xyz = np.asarray(xyz, float).reshape(3)
        if not np.all(np.isfinite(self.xyz)):
            raise ValueError("Translate: non-finite translation")

    def local(self):
        """``(1, I, xyz)``."""
        return 1.0, np.eye(3), self.xyz

    def __repr__(self):
        return f"Translate({tuple(float(x) for x in self.xyz)})"


class Rotate(Transform):
    """``Rotate(node, (φ, ω, κ))`` in degrees, ``R = R_y(−φ) R_x(ω) R_z(κ)``;
    or ``Rotate(node, axis, angle_deg)``, ``R = Exp(angle · axis/‖axis‖)``."""

    def __init__(self, node, *args):
        super().__init__(node)
        if len(args) == 1:
            self.R = rotation_from_phi_omega_kappa_deg(args[0])
            self.text = f"Rotate(phi_omega_kappa_deg={tuple(float(a) for a in np.ravel(args[0]))})"
        elif len(args) == 2:
            axis = np.asarray(args[0], float).reshape(3)
            n = np.linalg.norm(axis)
            if not n > 0:
                raise ValueError("Rotate: zero rotation axis")
            self.R = exp_so3(np.radians(float(args[1])) * axis / n)
            self.text = f"Rotate(axis={tuple(float(a) for a in axis)}, angle_deg={float(args[1])})"
        else:
            raise TypeError("Rotate(node, (phi, omega, kappa)) or Rotate(node, axis, angle_deg)")

    def local(self):
        """``(1, R_parent_child, 0)``."""
        return 1.0, self.R, np.zeros(3)

    def __repr__(self):
        return self.text


class Scale(Transform):
    """``Scale(node, s)``: uniform scaling about the parent origin; ``(sx, sy, sz)`` only on a Sphere/Spheroid leaf."""

    def __init__(self, node, s):
        super().__init__(node)
        s = np.asarray(s, float).reshape(-1)
        if s.size == 1:
            self.factors = None
            self.s = float(s[0])
        elif s.size == 3:
            if not isinstance(node, (Sphere, Spheroid)):
                raise ValueError("Scale: non-uniform scaling is only allowed directly on a Sphere or Spheroid leaf "
                                 "(it turns it into a spheroid/ellipsoid); other solids would leave their family")
            self.factors = s
            self.s = 1.0
        else:
            raise ValueError("Scale takes one factor or three (sx, sy, sz)")
        if not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise ValueError("Scale factors must be positive")

    def local(self):
        """``(s, I, 0)`` (a per-axis scale acts on the leaf's shape instead, in :meth:`_walk`)."""
        return self.s, np.eye(3), np.zeros(3)

    def _walk(self, s, R, t, subtracted, path):
        if self.factors is None:
            yield from super()._walk(s, R, t, subtracted, path)
            return
        leaf = self.node
        if isinstance(leaf, Sphere):
            a = b = c = leaf.shape["radius"]
        else:
            a, b, c = leaf.shape["a"], leaf.shape["b"], leaf.shape["c"]
        sx, sy, sz = self.factors
        shape = {"a": float(a * sx * s), "b": float(b * sy * s), "c": float(c * sz * s)}
        yield PlacedLeaf(leaf.name, "spheroid", shape, R.copy(), t.copy(), subtracted,
                         path + (repr(self), f"{leaf.kind} '{leaf.name}'"), leaf)

    def __repr__(self):
        return f"Scale({self.s if self.factors is None else tuple(float(f) for f in self.factors)})"


# ------------------------------------------------------------------------------------------------
# Booleans
# ------------------------------------------------------------------------------------------------


class Boolean(Node):
    """A boolean of two nodes ``a``, ``b`` (:class:`Union`, :class:`Intersection`, :class:`Difference`);
    raises TypeError when either is not a :class:`Node`."""

    op = "?"

    def __init__(self, a: Node, b: Node):
        for x in (a, b):
            if not isinstance(x, Node):
                raise TypeError(f"{type(self).__name__} needs CSG nodes, got {type(x).__name__}")
        self.a, self.b = a, b

    def _walk(self, s, R, t, subtracted, path):
        yield from self.a._walk(s, R, t, subtracted, path + (type(self).__name__,))
        flip = isinstance(self, Difference)
        yield from self.b._walk(s, R, t, subtracted != flip, path + (type(self).__name__,))

    def __repr__(self):
        return f"({self.a!r} {self.op} {self.b!r})"


class Union(Boolean):
    """``a ∪ b`` (``a | b``)."""

    op = "|"


class Intersection(Boolean):
    """``a ∩ b`` (``a & b``)."""

    op = "&"


class Difference(Boolean):
    """``a − b`` (``a - b``)."""

    op = "-"


# ------------------------------------------------------------------------------------------------
# Link to lp.primitives.solids
# ------------------------------------------------------------------------------------------------


def solid_var_class(pl: PlacedLeaf):
    """The :mod:`lp.primitives.solids` Var class of a placed leaf."""
    from lp.primitives import solids

    if pl.kind == "spheroid":
        a, b = pl.shape["a"], pl.shape["b"]
        return solids.SpheroidVar if abs(a - b) <= 1e-12 * max(a, b) else solids.EllipsoidVar
    return {"box": solids.BoxVar, "cylinder": solids.CylinderVar, "frustum": solids.FrustumVar,
            "sphere": solids.SphereVar}[pl.kind]


def solid_var_and_value(pl: PlacedLeaf):
    """``(Var, initial ambient value)`` of a placed leaf, through the solid class's ``value_from``."""
    cls = solid_var_class(pl)
    var = cls(pl.name)
    return var, leaf_value(cls, pl)


def leaf_value(cls, pl: PlacedLeaf):
    """Ambient value of the solid variable class ``cls`` for the placed leaf ``pl`` (its world pose
    ``pl.R``, ``pl.t`` and shape parameters, per ``pl.kind``)."""
    sh = pl.shape
    R, t = pl.R, pl.t
    if pl.kind == "box":
        return cls.value_from(R, t, sh["length"], sh["width"], sh["height"])
    if pl.kind == "cylinder":
        return cls.value_from(t, R[:, 2], sh["radius"], sh["height"], R_world_prim=R)
    if pl.kind == "frustum":
        return cls.value_from(t, R[:, 2], sh["down_radius"], sh["up_radius"], sh["height"], R_world_prim=R)
    if pl.kind == "sphere":
        return cls.value_from(t, sh["radius"])
    if cls.__name__ == "SpheroidVar":
        return cls.value_from(t, R[:, 2], sh["a"], sh["c"], R_world_prim=R)
    return cls.value_from(R, t, sh["a"], sh["b"], sh["c"])
