"""Issue 15 (8): the library's imports (tools/check_imports.py): no private name of one module is
used by another, no import circle (lazy imports inside functions count), no module outside lp.cli
imports the command line (but ``python -m lp``, lp/__main__.py), and ``import lp`` loads neither
cadquery, OpenCascade (OCP) nor OpenCV (cv2): they load on first use."""
import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _checker():
    spec = importlib.util.spec_from_file_location("check_imports", ROOT / "tools" / "check_imports.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("check_imports", mod)  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def test_checker_sees_the_library():
    mods = _checker().modules()
    assert {"lp", "lp.problem", "lp.primitives.cad", "lp.calibration.zhang"} <= set(mods)


def test_no_private_imports_across_modules():
    assert _checker().check().private == []


def test_no_import_cycles():
    found = _checker().check()
    assert found.cycles_all == []
    assert found.cycles_top == []


def test_no_library_module_imports_the_command_line():
    found = _checker().check()
    assert found.cli_users == []
    # the check sees such an import: lp/__main__.py is the one allowed, and it is found as an edge
    assert "lp.cli" in found.edges_all["lp.__main__"]


def test_layers_depend_downwards_only():
    """docs/architecture.md's layers: no module imports one of a higher layer (lazily or not)."""
    checker = _checker()
    found = checker.check()
    assert found.upward == []
    # the rule sees such an edge: the command line's imports of the flows are downward, the reverse
    # would be upward
    assert checker.layer("lp.cli.adjust") > checker.layer("lp.sim.part") > checker.layer("lp.scene.parts")
    assert checker.layer("lp.scene.parts") > checker.layer("lp.primitives.cad") > checker.layer("lp.problem")
    assert checker.layer("lp.sim.curves") == checker.layer("lp.problem")


def test_import_lp_is_light():
    code = ("import sys, lp; heavy = sorted(m for m in sys.modules "
            "if m.split('.')[0] in ('cadquery', 'OCP', 'cv2')); print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"
