"""The suite's own plumbing (docs/testing.md): collection imports no CAD kernel, and the pins are used."""
import re
import tomllib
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
    assert "lp" not in pins
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    for req in project["dependencies"] + project["optional-dependencies"]["test"]:
        name = re.split(r"[=<>!~ ;\[]", req, maxsplit=1)[0].lower().replace("_", "-")
        assert name in pins, f"{name} (pyproject.toml) is not pinned in constraints.txt"
