"""The suite's own plumbing (docs/testing.md): collection imports no CAD kernel, the pins are used, and
the wheel installs one top-level import name, lp."""
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import conftest

ROOT = Path(__file__).resolve().parents[1]


def test_collection_imports_neither_cadquery_nor_ocp():
    # cadquery + OpenCascade cost 1-2 s per process (27-30 s of collection on a loaded machine): the
    # test files import them inside the tests (tests/conftest.py)
    assert conftest._cad_at_collection == [False]


def test_constraints_pin_every_requirement_exactly():
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version and not any(c in version for c in "<>=!~ ,"), line
            pins[name.lower().replace("_", "-")] = version
    assert tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["name"] == "lp-photogrammetry"
    assert "lp-photogrammetry" not in pins
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    for req in project["dependencies"] + project["optional-dependencies"]["test"]:
        name = re.split(r"[=<>!~ ;\[]", req, maxsplit=1)[0].lower().replace("_", "-")
        assert name in pins, f"{name} (pyproject.toml) is not pinned in constraints.txt"


def test_wheel_has_one_top_level_name_lp(tmp_path):
    """primitives/ and calibration/ install as lp.primitives and lp.calibration (pyproject.toml's
    package-dir): no top-level primitives or calibration to collide with other distributions or be
    shadowed by a user's calibration.py. Built from a copy of the sources (pip builds in the source
    folder); about 4 s (pip's build isolation, as for the README's install)."""
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    for name in ("lp", "primitives", "calibration"):
        shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path / "wheel"
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(out), str(src)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (wheel,) = out.glob("lp_photogrammetry-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/", 1)[0] for n in names}
    dist_info = {t for t in top if t.endswith(".dist-info")}
    assert top - dist_info == {"lp"} and len(dist_info) == 1, sorted(top)
    for folder, package in (("lp", "lp"), ("primitives", "lp/primitives"), ("calibration", "lp/calibration")):
        for p in (ROOT / folder).rglob("*.py"):
            assert f"{package}/{p.relative_to(ROOT / folder).as_posix()}" in names, p
