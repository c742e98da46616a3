"""Parametric geometry of CAD-defined parts: surfaces, solids (as adjustment variables), the curves
of their edges and intersections, and their outlines (docs/primitives.md)."""
from lp.primitives.surfaces import KINDS, REF_DIRECTION, Surface, gradient, implicit
from lp.primitives.solids import (BoxVar, CylinderVar, EllipsoidVar, FrustumVar, PlaneVar, SphereVar, SpheroidVar,
                     angles_from_rotation, rotation_from_angles)
from lp.primitives.curves import (CylinderCylinderCurve, CylinderCylinderVar, EllipseCurve, EllipseVar, PlaneConeCurve,
                     PlaneCylinderCurve, PlaneCylinderVar, PlanePlaneLine, PlaneSphereCircle, SphereSphereCircle,
                     SurfaceCurve)
from lp.primitives.outlines import ConeOutline, CylinderOutline, EllipsoidOutline, SphereOutline

__all__ = [
    "KINDS", "REF_DIRECTION", "Surface", "gradient", "implicit",
    "BoxVar", "CylinderVar", "FrustumVar", "SphereVar", "EllipsoidVar", "SpheroidVar", "PlaneVar",
    "rotation_from_angles", "angles_from_rotation",
    "SurfaceCurve", "PlanePlaneLine", "PlaneCylinderCurve", "PlaneConeCurve", "PlaneSphereCircle",
    "SphereSphereCircle", "CylinderCylinderCurve", "EllipseCurve",
    "EllipseVar", "PlaneCylinderVar", "CylinderCylinderVar",
    "SphereOutline", "EllipsoidOutline", "CylinderOutline", "ConeOutline",
]
