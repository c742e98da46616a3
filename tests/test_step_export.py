"""STEP out: the part's name as the PRODUCT's name, the adjusted parameter values in the header, and
the file read back by OpenCascade with the adjusted geometry."""
from __future__ import annotations

import re

import numpy as np
import pytest

from lp.scene import load_scene


def test_step_carries_name_and_values(tmp_path):
    cq = pytest.importorskip("cadquery")
    sc = load_scene("fixtures/cylinder.toml")
    sol = sc.solve()
    (path,) = sc.export_parts(sol, step=tmp_path / "out.step")
    text = path.read_text()
    part = next(iter(sc.parts))
    assert re.findall(r"PRODUCT\('([^']*)','([^']*)'", text) == [(part, part)]
    header = text.split("ENDSEC;")[0]
    values = dict(re.findall(r"'(\w+\.\w+) = ([-0-9.e+]+)", header))
    var = sc.parts[part].variables["c"]
    names, _, p, _, _ = sol.presented(var)
    for n, x in zip(names, p):
        assert float(values[f"c.{n}"]) == x  # repr round-trips the float exactly
    shape = cq.importers.importStep(str(path)).val()
    r, h = p[list(names).index("radius")], p[list(names).index("height")]
    assert shape.Volume() == pytest.approx(np.pi * r * r * h, rel=1e-6)
