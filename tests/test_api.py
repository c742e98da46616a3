"""The public API of lp/__init__.py: every name it lists is the object of the module that defines it,
and `import lp` (with a name of the core) loads no CAD kernel or image library; every name in the
``__all__`` of the core, calibration and primitives modules exists, is public and has a docstring."""
import importlib
import inspect
import subprocess
import sys

import pytest

import lp


def test_every_public_name_is_its_modules_object():
    assert len(lp.__all__) >= 25 and lp.__all__ == sorted(set(lp.__all__))
    for name in lp.__all__:
        module = importlib.import_module(lp._API[name])
        assert getattr(lp, name) is getattr(module, name), name
        assert getattr(module, name).__doc__, f"{name} has no docstring"
    assert set(dir(lp)) >= set(lp.__all__)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'Nothing'"):
        lp.Nothing  # noqa: B018


def test_submodules_are_still_modules():
    import lp.image.measure as M  # `import a.b as c` takes the attribute: the module's name must stay the module's

    assert M.__name__ == "lp.image.measure" and callable(M.measure)


def test_import_lp_and_the_core_load_no_cad_kernel_or_image_library():
    code = ("import sys, lp; lp.Problem; lp.CircleVar; lp.Camera; "
            "print(sorted(m for m in ('cadquery', 'OCP', 'cv2', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", out.stdout


#: the modules whose ``__all__`` is their public contract (issue 15): the core, the simulation and image
#: flows that stay stable, the calibration methods and the CAD-free primitives
CONTRACT_MODULES = [
    "lp.variables", "lp.rotations", "lp.camera", "lp.curves", "lp.kernels", "lp.observations", "lp.problem",
    "lp.solution", "lp.report", "lp.robust", "lp.errors", "lp.environment", "lp.outputs", "lp.progress",
    "lp.sim.curves", "lp.sim.montecarlo", "lp.image.features", "lp.image.initial", "lp.image.photometry",
    "lp.calibration", "lp.calibration.common", "lp.calibration.compare", "lp.calibration.data",
    "lp.calibration.dlt", "lp.calibration.lines", "lp.calibration.refine", "lp.calibration.simulate",
    "lp.calibration.tsai", "lp.calibration.yakimovsky", "lp.calibration.zhang",
    "lp.primitives", "lp.primitives.csg", "lp.primitives.curves", "lp.primitives.outlines",
    "lp.primitives.solidbase", "lp.primitives.solids", "lp.primitives.surfaces",
]


def _own_doc(obj) -> str:
    """The docstring ``obj`` was written with: not a base class's (a method may inherit its contract, a
    class may not), and not the signature a dataclass without one gets."""
    doc = (obj.__dict__.get("__doc__") if inspect.isclass(obj) else inspect.getdoc(obj)) or ""
    if inspect.isclass(obj) and doc.startswith(f"{obj.__name__}("):
        return ""
    return doc.strip()


@pytest.mark.parametrize("name", CONTRACT_MODULES)
def test_every_name_in_a_modules_all_exists_is_public_and_documented(name):
    module = importlib.import_module(name)
    assert (module.__doc__ or "").strip(), f"{name} has no module docstring"
    names = module.__all__
    assert names and len(names) == len(set(names)), name
    undocumented = []
    for public in names:
        assert not public.startswith("_"), f"{name}.{public} is private"
        assert hasattr(module, public), f"{name}.__all__ lists {public!r}, which the module lacks"
        obj = getattr(module, public)
        if not (inspect.isfunction(obj) or inspect.isclass(obj)):
            continue
        if not _own_doc(obj):
            undocumented.append(public)
        if inspect.isclass(obj):
            for attr, raw in vars(obj).items():
                if attr.startswith("_") or not isinstance(raw, (staticmethod, classmethod, property))\
                        and not inspect.isfunction(raw):
                    continue
                if not (inspect.getdoc(getattr(obj, attr)) or "").strip():
                    undocumented.append(f"{public}.{attr}")
    assert not undocumented, f"{name}: no docstring on {undocumented}"


def test_the_issues_names_are_in_lps_api():
    wanted = {"Problem", "SolveOptions", "Values", "Var", "IntrinsicsVar", "PoseVar", "Point3Var", "LineVar",
              "CircleVar", "View", "CurvePoints", "ControlPoints", "ImagedPoints", "TiePoints", "ValuePrior",
              "DistancePrior", "Camera", "Intrinsics", "Pose", "Solution", "Report", "load_scene", "measure",
              "solve_robust", "LpError", "InputError", "ProblemError", "UndeterminedError"}
    assert wanted <= set(lp.__all__), sorted(wanted - set(lp.__all__))
    for name in lp.__all__:
        if lp._API[name] in CONTRACT_MODULES:
            assert name in importlib.import_module(lp._API[name]).__all__, name
