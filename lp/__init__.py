"""lp: photogrammetric least-squares adjustment of CAD-defined parts from images.

The public API: every name in :data:`__all__` can be imported from ``lp`` directly
(``from lp import Problem, CircleVar``). The names are loaded on first use (PEP 562), so that
``import lp`` stays light: it imports neither casadi's kernels nor cadquery, OpenCascade or OpenCV
until a name that needs them is used. Where each name lives is :data:`_API`'s value; the module's own
documentation is the contract.

- problem and solution: :class:`Problem` (``analyze()`` then ``solve()``), :class:`SolveOptions`,
  :class:`Solution`, :class:`Report`, :func:`solve_robust`, :class:`Huber`, :class:`Tukey`;
- variables (typed keys; values live in :class:`Values`): :class:`Var`, :class:`IntrinsicsVar`,
  :class:`PoseVar`, :class:`Point3Var`, :class:`LineVar`, :class:`CircleVar`;
- curves and observations: :class:`LineCurve`, :class:`CircleCurve`, :class:`View`,
  :class:`CurvePoints`, :class:`ControlPoints`, :class:`ImagedPoints`, :class:`TiePoints`,
  :class:`ValuePrior`, :class:`DistancePrior`;
- cameras: :class:`Camera`, :class:`Intrinsics`, :class:`Pose`;
- scenes and images: :func:`load_scene`, :class:`MeasureOptions` (the measuring loop itself is
  ``lp.image.measure.measure``: the module's name is taken by the module);
- synthetic data: :func:`stereo_cameras`, :func:`camera_variables`, :func:`curve_observations`;
- errors: :class:`LpError`, :class:`InputError`, :class:`ProblemError`, :class:`UndeterminedError`.
"""
from __future__ import annotations

from lp.lazy import lazy_names

#: public name -> the module that defines it
_API = {
    "Problem": "lp.problem", "SolveOptions": "lp.problem",
    "Solution": "lp.solution", "Report": "lp.report",
    "solve_robust": "lp.robust", "Huber": "lp.robust", "Tukey": "lp.robust",
    "Values": "lp.variables", "Var": "lp.variables", "IntrinsicsVar": "lp.variables", "PoseVar": "lp.variables",
    "Point3Var": "lp.variables", "LineVar": "lp.variables", "CircleVar": "lp.variables",
    "LineCurve": "lp.curves", "CircleCurve": "lp.curves",
    "View": "lp.observations", "CurvePoints": "lp.observations", "ControlPoints": "lp.observations",
    "ImagedPoints": "lp.observations", "TiePoints": "lp.observations", "ValuePrior": "lp.observations",
    "DistancePrior": "lp.observations",
    "Camera": "lp.camera", "Intrinsics": "lp.camera", "Pose": "lp.camera",
    "load_scene": "lp.scene",
    "MeasureOptions": "lp.image.measure", "measure": "lp.image.measure",
    "stereo_cameras": "lp.sim.curves", "camera_variables": "lp.sim.curves", "curve_observations": "lp.sim.curves",
    "LpError": "lp.errors", "InputError": "lp.errors", "ProblemError": "lp.errors",
    "UndeterminedError": "lp.errors",
}

__all__ = sorted(_API)


__getattr__, __dir__ = lazy_names(__name__, _API, __all__)
