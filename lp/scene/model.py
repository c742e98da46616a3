"""The records a scene file is read into (docs/scene-format.md): :class:`Scene` and its entries
(:class:`CameraEntry`, :class:`CurveEntry`) and option records (:class:`ReportOptions`,
:class:`SimulateOptions`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from lp.curves import Curve
from lp.errors import InputError
from lp.observations import View
from lp.problem import Problem, SolveOptions
from lp.variables import IntrinsicsVar, PoseVar, Values, Var

__all__ = ["Scene", "CameraEntry", "CurveEntry", "ReportOptions", "SimulateOptions"]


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
    #: ``[measures.NAME]``: derived dimensions (lp.primitives.measures.Measure), in file order
    measures: list = field(default_factory=list)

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

    def measure_results(self, solution, scale_by_sigma0: bool | None = None) -> list:
        """The :class:`lp.primitives.measures.MeasureResult` of each ``[measures.NAME]`` at ``solution``
        (σ a posteriori unless the scene's ``[report]`` or ``scale_by_sigma0`` says otherwise). A
        measure whose condition the adjusted surfaces break (planes no longer parallel) raises
        :class:`lp.errors.ProblemError` naming it."""
        from lp.errors import ProblemError
        from lp.primitives.measures import evaluate

        scale = self.report_options.scale_by_sigma0 if scale_by_sigma0 is None else bool(scale_by_sigma0)
        out = []
        for m in self.measures:
            try:
                out.append(evaluate(m, solution, scale))
            except ValueError as exc:
                raise ProblemError(f"{self.path or 'scene'}: measures.{m.name}: {str(exc).split(': ', 1)[-1]}") from None
        return out

    def report(self, solution, scale_by_sigma0: bool | None = None):
        """The lp.report.Report of a solution with the scene's truth and report options
        (``scale_by_sigma0`` overrides the scene's ``[report]`` setting when not None)."""
        scale = self.report_options.scale_by_sigma0 if scale_by_sigma0 is None else bool(scale_by_sigma0)
        return solution.report(truth=self.truth(), scale_by_sigma0=scale, alpha=self.report_options.alpha)
