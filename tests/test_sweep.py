"""lp sweep / lp.sim.sweep: seeds of a rendered case as jobs, the same rows whatever the number of
workers, and the command line's bad inputs."""
from __future__ import annotations

import json

import pytest

from lp.sim.sweep import run_sweep
from tests.helpers import run_lp

pytest.importorskip("distributed")


def _strip(row):
    d = dict(row.__dict__)
    d.pop("seconds")
    return d


def test_sweep_same_for_1_and_2_workers():
    one = run_sweep("sphere", [30, 31], workers=1, progress=False)
    two = run_sweep("sphere", [30, 31], workers=2, progress=False)
    assert [_strip(r) for r in one.rows] == [_strip(r) for r in two.rows]
    assert [r.seed for r in one.rows] == [30, 31] and all(r.status == "ok" for r in one.rows)
    r = one.rows[0]
    assert r.worst in r.z and r.worst_abs_z == pytest.approx(max(abs(v) for v in r.z.values()))
    text = one.summary_text(show=["sphere.R"] if "sphere.R" in r.z else ())
    assert "sphere: seeds 30-31: all within 3 σ in" in text


def test_cli(tmp_path, capsys):
    code, out, err = run_lp(capsys, "sweep", "sphere", "30", "31", "--workers", "1", "--json", tmp_path / "s.json", "-q")
    assert code == 0, err
    d = json.loads((tmp_path / "s.json").read_text())
    assert d["case"] == "sphere" and d["counts"]["seeds"] == 1 and d["seeds"][0]["seed"] == 30
    for argv, key in ((["nope", "1", "2"], "unknown case"), (["sphere", "5", "5"], "FIRST STOP"),
                      (["sphere", "1", "2", "--set", "bogus=1"], "unknown MeasureOptions field"),
                      (["sphere", "1", "2", "--set", "max_rounds"], "is not OPTION=VALUE"),
                      (["sphere", "1", "2", "--set", "max_rounds=x y"], "is not a value")):
        code, out, err = run_lp(capsys, "sweep", *argv)
        assert code == 2, argv
        assert len(err.strip().splitlines()) == 1 and key in err, err
