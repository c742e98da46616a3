"""lp batch / lp.scene.batch: many scenes as jobs, the same rows with 1 or 2 workers, a bad scene
recorded without stopping the others, one JSON report per scene."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from lp.errors import InputError
from lp.scene.batch import expand_scenes, run_batch
from tests.helpers import run_lp

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"

pytest.importorskip("distributed")


@pytest.fixture()
def scenes(tmp_path):
    for name in ("default.toml", "sphere.toml"):
        shutil.copy(FIXTURES / name, tmp_path / name)
    (tmp_path / "bad.toml").write_text("this is = not [toml\n")
    return tmp_path


def _strip(row):
    d = dict(row.__dict__)
    d.pop("seconds")
    d.pop("report")
    return d


def test_rows_same_for_1_and_2_workers(scenes, tmp_path):
    paths = expand_scenes([str(scenes / "*.toml")])
    assert [Path(p).name for p in paths] == ["bad.toml", "default.toml", "sphere.toml"]
    one = run_batch(paths, tmp_path / "out1", workers=1, progress=False)
    two = run_batch(paths, tmp_path / "out2", workers=2, progress=False)
    assert [_strip(r) for r in one.rows] == [_strip(r) for r in two.rows]
    bad, default, sphere = one.rows
    assert bad.status == "error" and "bad.toml" in bad.error and "TOML" in bad.error
    assert default.status == sphere.status == "ok" and default.converged and sphere.converged
    assert one.counts == {"scenes": 3, "converged": 2, "not_converged": 0, "warnings": 0, "error": 1, "timeout": 0}
    # the reports are lp adjust's JSON, and the rows carry their figures
    rep = json.loads((tmp_path / "out1" / "default.json").read_text())
    assert rep["sigma0"] == pytest.approx(default.sigma0, rel=1e-12)
    assert rep["chi2_test"]["passed"] == default.chi2_passed
    truth_z = [abs(p["error_over_sigma"]) for p in rep["parameters"]
               if not p["fixed"] and p["error_over_sigma"] is not None and not p["held"]]
    assert max(truth_z) == pytest.approx(default.worst_err_sigma)
    assert not (tmp_path / "out1" / "bad.json").exists()
    text = one.summary_text()
    assert "3 scenes: 2 converged (0 with warnings), 0 not converged, 1 failed, 0 timed out" in text


def test_cli_exit_codes_and_summary(scenes, tmp_path, capsys):
    code, out, err = run_lp(capsys, "batch", scenes / "default.toml", "--workers", "1", "--summary", tmp_path / "s.json", "-q")
    assert code == 0, err
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["counts"]["converged"] == 1 and s["scenes"][0]["status"] == "ok"
    code, out, err = run_lp(capsys, "batch", scenes, "--workers", "1", "-q")
    assert code == 1
    code, out, err = run_lp(capsys, "batch", scenes / "bad.toml", "--workers", "1")
    assert code == 1 and "1 failed" in out
    code, out, err = run_lp(capsys, "batch", scenes / "nothing*.toml")
    assert code == 2
    assert err.strip().splitlines() == [f"lp: error: {scenes / 'nothing*.toml'}: matches no scene file"]
    code, out, err = run_lp(capsys, "batch", scenes / "default.toml", "--workers", "0")
    assert code == 2 and "--workers" in err and len(err.strip().splitlines()) == 1


def test_expand_scenes_errors(tmp_path):
    with pytest.raises(InputError, match="matches no scene file"):
        expand_scenes([str(tmp_path / "none.toml")])
