"""Camera calibration (issue 6): seed 002's line method and the reference methods, all returning the
core's camera (lp.camera), all refinable by the core's bundle adjustment (docs/calibration.md).

| module | what |
| --- | --- |
| :mod:`lp.calibration.lines` | seed 002 §4.1: vanishing points of three orthogonal line families -> R, (u0, v0, f); eq. 13 translation; plumb-line K1, P1, P2 |
| :mod:`lp.calibration.dlt` | 11-parameter DLT, Hartley-normalised, RQ-decomposed |
| :mod:`lp.calibration.tsai` | Tsai's two-stage RAC method (coplanar / non-coplanar) and its nonlinear refinement |
| :mod:`lp.calibration.zhang` | Zhang's planar method: homographies, closed form, refinement |
| :mod:`lp.calibration.yakimovsky` | Yakimovsky-Cunningham linear CAHV calibration |
| :mod:`lp.calibration.refine` | refinement by lp.problem with σ's, correlations (known ones flagged), σ0, per-view RMS |
| :mod:`lp.calibration.compare` | every method on the same data, in the form of seed 002's Tables 1-3 |
| :mod:`lp.calibration.data` | CSV input (points, lines, known 3D lines) and OpenCV pattern detection |
| :mod:`lp.calibration.simulate` | the simulated cube of Table 1, random cameras, planar views, chessboard images |
| :mod:`lp.cli.calibrate` | ``lp calibrate`` |
"""
from lp.calibration.common import CalibrationError, CalibrationResult
from lp.calibration.compare import METHODS, compare, run_method
from lp.calibration.data import CalibrationData, Segment, ViewPoints
from lp.calibration.dlt import calibrate_dlt
from lp.calibration.lines import calibrate_lines
from lp.calibration.refine import refine, refine_result
from lp.calibration.tsai import calibrate_tsai
from lp.calibration.yakimovsky import calibrate_yakimovsky
from lp.calibration.zhang import calibrate_zhang

__all__ = [
    "CalibrationError", "CalibrationResult", "CalibrationData", "Segment", "ViewPoints",
    "calibrate_lines", "calibrate_dlt", "calibrate_tsai", "calibrate_zhang", "calibrate_yakimovsky",
    "refine", "refine_result", "compare", "run_method", "METHODS",
]
