"""The public API of lp/__init__.py: every name it lists is the object of the module that defines it,
and `import lp` (with a name of the core) loads no CAD kernel or image library."""
import importlib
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
