"""Parametric geometry of CAD-defined parts: surfaces, solids (as adjustment variables), the curves
of their edges and intersections, and their outlines (docs/primitives.md).

The names of :data:`__all__` are loaded from their modules on first use (PEP 562), so that importing
one module of this package (``lp.primitives.visibility``, ``lp.primitives.csg``) does not import the
others and casadi with them.
"""
from __future__ import annotations

from lp.lazy import lazy_names

_MODULES = {
    "lp.primitives.surfaces": ("KINDS", "REF_DIRECTION", "Surface", "gradient", "implicit"),
    "lp.primitives.solids": ("BoxVar", "CylinderVar", "EllipsoidVar", "FrustumVar", "PlaneVar", "SphereVar",
                             "SpheroidVar", "angles_from_rotation", "rotation_from_angles"),
    "lp.primitives.curves": ("CylinderCylinderCurve", "CylinderCylinderVar", "EllipseCurve", "EllipseVar",
                             "PlaneConeCurve", "PlaneCylinderCurve", "PlaneCylinderVar", "PlanePlaneLine",
                             "PlaneSphereCircle", "SphereSphereCircle", "SurfaceCurve"),
    "lp.primitives.outlines": ("ConeOutline", "CylinderOutline", "EllipsoidOutline", "SphereOutline"),
}
#: public name -> the module of this package that defines it
_API = {name: module for module, names in _MODULES.items() for name in names}

__all__ = [
    "KINDS", "REF_DIRECTION", "Surface", "gradient", "implicit",
    "BoxVar", "CylinderVar", "FrustumVar", "SphereVar", "EllipsoidVar", "SpheroidVar", "PlaneVar",
    "rotation_from_angles", "angles_from_rotation",
    "SurfaceCurve", "PlanePlaneLine", "PlaneCylinderCurve", "PlaneConeCurve", "PlaneSphereCircle",
    "SphereSphereCircle", "CylinderCylinderCurve", "EllipseCurve",
    "EllipseVar", "PlaneCylinderVar", "CylinderCylinderVar",
    "SphereOutline", "EllipsoidOutline", "CylinderOutline", "ConeOutline",
]


__getattr__, __dir__ = lazy_names(__name__, _API, __all__)
