"""What a new user hit (issue 14, items 3 and 5): progress bars only on a terminal, ``lp reproduce``
writes its page only when asked, ``--json -`` writes to stdout (and only the document), round-off
printed as a bound in generated pages, every written file named on stderr, and the ``environment``
record in the JSON outputs."""
from __future__ import annotations

import io
import json
import re
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

from lp import cli
from lp.environment import environment
from lp.outputs import bound_str, claim_stdout, roundoff, write_output
from lp.progress import NoProgress, progress

from helpers import assert_one_line_error
from lp.sim.cases import SMALL_CYLINDER_SCENE

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "fixtures" / "default.toml"
CAL = ROOT / "fixtures" / "calibration"


class FakeTerminal(io.StringIO):
    """A text stream that says it is a terminal."""

    def isatty(self):
        return True


def run(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


# ---------------------------------------------------------------------------------------------
# 1. progress bars only on a terminal
# ---------------------------------------------------------------------------------------------


def test_progress_is_silent_when_stderr_is_not_a_terminal(monkeypatch):
    err = io.StringIO()
    monkeypatch.setattr(sys, "stderr", err)
    bar = progress(range(4), desc="work", unit="step")
    assert isinstance(bar, NoProgress)
    assert list(bar) == [0, 1, 2, 3]
    counted = progress(total=3, desc="work")
    counted.update(2)
    counted.set_postfix(range="4px")
    counted.close()
    assert err.getvalue() == ""


def test_progress_draws_a_bar_on_a_terminal_unless_disabled(monkeypatch):
    tty = FakeTerminal()
    monkeypatch.setattr(sys, "stderr", tty)
    assert list(progress(range(3), desc="work", unit="step")) == [0, 1, 2]
    assert "\r" in tty.getvalue() and "work" in tty.getvalue()
    quiet = FakeTerminal()
    monkeypatch.setattr(sys, "stderr", quiet)
    assert list(progress(range(3), desc="work", enabled=False)) == [0, 1, 2]
    assert quiet.getvalue() == ""


def test_no_module_creates_tqdm_bars_itself():
    """Every bar goes through lp.progress (which alone imports tqdm)."""
    offenders = [str(p.relative_to(ROOT)) for d in ("lp", "calibration", "primitives") for p in (ROOT / d).rglob("*.py")
                 if p.name != "progress.py" and re.search(r"^\s*(from tqdm|import tqdm)", p.read_text(), re.M)]
    assert offenders == []


def test_montecarlo_writes_no_carriage_returns_into_a_log(tmp_path):
    """stderr captured (a pipe, as in a log): no bar frames; stdout keeps the table."""
    proc = subprocess.run([sys.executable, "-m", "lp.cli", "montecarlo", str(DEFAULT), "--trials", "3"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "\r" not in proc.stderr and "Monte-Carlo" not in proc.stderr
    assert "Monte-Carlo:" in proc.stdout


def test_montecarlo_shows_its_bar_on_a_terminal(monkeypatch):
    from lp.sim.montecarlo import run_montecarlo

    tty = FakeTerminal()
    monkeypatch.setattr(sys, "stderr", tty)
    res = run_montecarlo(DEFAULT, 3, progress=True)
    assert res.trials == 3
    assert "\r" in tty.getvalue() and "Monte-Carlo" in tty.getvalue()


# ---------------------------------------------------------------------------------------------
# 2. lp reproduce writes its page only when asked
# ---------------------------------------------------------------------------------------------


def test_reproduce_writes_no_page_unless_asked(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "reproduce", "zhou", "--tables", "5")
    assert code == 0, err
    assert "sphere" in out and list(tmp_path.iterdir()) == []
    code, out, err = run(capsys, "reproduce", "breuers", "--trials", "1", "--quiet")
    assert code == 0, err
    assert list(tmp_path.iterdir()) == []
    code, out, err = run(capsys, "reproduce", "zhou", "--tables", "5", "--markdown", "page.md")
    assert code == 0, err
    assert "### Table 5 " in (tmp_path / "page.md").read_text()
    assert "wrote page.md (Markdown page)" in err and "wrote" not in out
    assert [p.name for p in tmp_path.iterdir()] == ["page.md"]


def test_reproduce_help_says_the_page_is_optional(capsys):
    with pytest.raises(SystemExit):
        cli.main(["reproduce", "zhou", "--help"])
    out = " ".join(capsys.readouterr().out.split())  # argparse wraps at the terminal's width
    assert "default: no page" in out


# ---------------------------------------------------------------------------------------------
# 3. --json - writes the document to stdout, alone
# ---------------------------------------------------------------------------------------------


def test_adjust_json_to_stdout(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "adjust", DEFAULT, "--json", "-")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["converged"] is True and doc["parameters"]
    assert "converged" in err  # the report text went to stderr
    assert not (tmp_path / "-").exists() and list(tmp_path.iterdir()) == []
    code, out, err = run(capsys, "adjust", DEFAULT, "--json", "-", "--quiet")
    assert code == 0 and json.loads(out)["converged"] is True and err == ""


def test_adjust_html_to_stdout(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "adjust", DEFAULT, "--html", "-", "--quiet")
    assert code == 0, err
    assert out.lstrip().lower().startswith("<!doctype html") and list(tmp_path.iterdir()) == []


def test_only_one_output_to_stdout(capsys):
    code, out, err = run(capsys, "adjust", DEFAULT, "--json", "-", "--html", "-")
    assert out == ""
    assert_one_line_error(code, err, "--html", "standard output")
    with pytest.raises(Exception, match="already taken by --json"):
        claim_stdout(**{"--json": "-", "--yaml": "-"})
    assert claim_stdout(**{"--json": "a.json", "--html": None}) is False


def test_montecarlo_json_to_stdout(capsys):
    code, out, err = run(capsys, "montecarlo", DEFAULT, "--trials", "3", "--json", "-")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["trials"] == 3 and doc["rows"] and "ratio" in doc["rows"][0]
    assert "Monte-Carlo:" in err


def test_calibrate_json_and_yaml_to_stdout(capsys, tmp_path):
    code, out, err = run(capsys, "calibrate", "dlt", "--points", CAL / "cube_points.csv", "--size", "200x200",
                         "--json", "-")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["method"] == "dlt" and "[[Calibration: dlt]]" in err
    assert doc["environment"]["packages"]["numpy"] == metadata.version("numpy")
    code, out, err = run(capsys, "calibrate", "dlt", "--points", CAL / "cube_points.csv", "--size", "200x200",
                         "--yaml", "-", "--quiet")
    assert code == 0, err
    assert out.startswith("%YAML") and "camera_matrix" in out
    code, out, err = run(capsys, "calibrate", "compare", CAL / "table1.toml", "--json", "-", "--quiet")
    assert code == 0, err
    doc = json.loads(out)
    assert len(doc["rows"]) == 5 and "environment" in doc


def test_reproduce_json_to_stdout(capsys):
    code, out, err = run(capsys, "reproduce", "zhou", "--tables", "5", "--json", "-")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["experiment"] == "zhou" and {r["table"] for r in doc["rows"]} == {5}
    assert "sphere" in err


def test_write_output_to_stdout_and_errors(capsys, tmp_path):
    assert write_output("-", lambda p: p.write_text('{"a": 1}\n'), "JSON") is None
    out, err = capsys.readouterr()
    assert json.loads(out) == {"a": 1} and err == ""
    target = tmp_path / "sub" / "x.txt"
    assert write_output(target, lambda p: p.write_text("x"), "text file") == target
    out, err = capsys.readouterr()
    assert out == "" and err == f"wrote {target} (text file)\n"
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(Exception, match=r"cannot write the JSON"):
        write_output(blocker / "x.json", lambda p: p.write_text("{}"), "JSON")


# ---------------------------------------------------------------------------------------------
# 4. round-off printed as a bound
# ---------------------------------------------------------------------------------------------


def test_roundoff_prints_the_bound():
    assert roundoff(4.5e-13, 1e-9) == roundoff(2.3e-13, 1e-9) == roundoff(0.0, 1e-9) == "< 1e-9"
    assert roundoff(-3e-10, 1e-9) == "< 1e-9"
    assert roundoff(3.2e-8, 1e-9) == f"{3.2e-8:.1e}" == "3.2e-08"  # above the bound: as before
    assert roundoff(1.4e-10, 1e-6) == "< 1e-6"
    assert bound_str(2.5e-7) == "2.5e-7" and bound_str(1e-9) == "1e-9"


def test_zhou_page_shows_no_roundoff_digits():
    """The regenerated docs/experiments-zhou.md: every noise-free error cell is a bound or 'held'."""
    from lp.experiments import zhou as Z

    assert Z.ROUNDOFF == 1e-9
    page = (ROOT / "docs" / "experiments-zhou.md").read_text()
    rows = [line.split("|") for line in page.splitlines() if line.startswith("| ") and line.count("|") == 11]
    cells = [r[8].strip() for r in rows if r[1].strip() not in ("object", "---")]
    assert cells and all(c in ("< 1e-9", "held") for c in cells), sorted(set(cells))
    assert not re.search(r"\d\.\de-1\d", page)


# ---------------------------------------------------------------------------------------------
# 5. every written file is named on stderr
# ---------------------------------------------------------------------------------------------


def test_adjust_names_the_files_it_wrote(tmp_path, capsys):
    js, ht = tmp_path / "out" / "r.json", tmp_path / "out" / "r.html"
    code, out, err = run(capsys, "adjust", DEFAULT, "--json", js, "--html", ht)
    assert code == 0, err
    assert f"wrote {js} (JSON report)\n" in err and f"wrote {ht} (HTML report)\n" in err
    assert "wrote" not in out and "converged" in out
    code, out, err = run(capsys, "adjust", DEFAULT, "--json", js, "--quiet")
    assert code == 0 and out == "" and err == ""


def test_montecarlo_and_calibrate_name_their_files(tmp_path, capsys):
    js = tmp_path / "mc.json"
    code, out, err = run(capsys, "montecarlo", DEFAULT, "--trials", "3", "--json", js)
    assert code == 0, err
    assert f"wrote {js} (Monte-Carlo JSON)" in err
    cj, cy = tmp_path / "c.json", tmp_path / "c.yaml"
    code, out, err = run(capsys, "calibrate", "dlt", "--points", CAL / "cube_points.csv", "--size", "200x200",
                         "--json", cj, "--yaml", cy)
    assert code == 0, err
    assert f"wrote {cj} (JSON result)" in err and f"wrote {cy} (camera YAML)" in err and "wrote" not in out


CYLINDER = SMALL_CYLINDER_SCENE


def test_simulate_and_measure_name_their_files_and_measure_json_to_stdout(tmp_path, capsys):
    scene = tmp_path / "cyl.toml"
    scene.write_text(CYLINDER)
    sim = tmp_path / "sim"
    code, out, err = run(capsys, "simulate", scene, scene, "--out", sim, "--blur", "1", "--noise", "3")
    assert code == 0, err
    assert f"wrote {sim / 'scene.toml'} (scene for lp adjust)" in err
    assert re.search(rf"wrote {re.escape(str(sim / 'images'))}/ \(2 images\)", err), err
    assert re.search(rf"wrote {re.escape(str(sim / 'observations'))}/ \(\d+ observation CSV files\)", err), err
    images = [sim / "images" / "left.png", sim / "images" / "right.png"]
    out_dir = tmp_path / "m"
    code, out, err = run(capsys, "measure", "--part", scene, "--cameras", scene, *images, "--out", out_dir,
                         "--json", "-")
    assert code in (0, 1, 3), err  # 3: converged with warnings (issue 16; here vᵀPv far above χ², σ0 1.38)
    doc = json.loads(out)
    assert doc["parameters"] and doc["environment"]["packages"]["numpy"] == metadata.version("numpy")
    for name, what in (("report.txt", "report text"), ("cyl.step", "STEP of the adjusted part"),
                       ("overlay_left.png", "overlay left")):
        assert f"wrote {out_dir / name} ({what})" in err, err
    assert "association:" in err  # the text went to stderr with the document on stdout


# ---------------------------------------------------------------------------------------------
# 6. the environment record
# ---------------------------------------------------------------------------------------------


def test_environment_record():
    env = environment()
    assert env["packages"]["numpy"] == metadata.version("numpy")
    assert env["packages"]["scipy"] == metadata.version("scipy")
    assert set(env) >= {"python", "platform", "machine", "cpu", "cores", "blas", "packages"}
    assert set(env["packages"]) >= {"numpy", "scipy", "casadi", "cadquery", "OCP", "opencv", "matplotlib"}
    assert env["python"] == ".".join(map(str, sys.version_info[:3]))
    assert env["cores"]["logical"] >= 1
    assert any(b["user_api"] == "blas" for b in env["blas"])
    keys = [(b["user_api"], b["internal_api"], b["prefix"], b["version"]) for b in env["blas"]]
    assert keys == sorted(keys, key=lambda k: tuple(map(str, k)))  # one order, whatever loaded first
    import os

    from lp.environment import BLAS_VARIABLES

    assert env["blas_variables"] == {k: os.environ[k] for k in BLAS_VARIABLES if k in os.environ}
    json.dumps(env)
    env["packages"]["numpy"] = "changed"
    assert environment()["packages"]["numpy"] == metadata.version("numpy")  # a fresh copy each call


def test_report_json_has_the_environment(tmp_path, capsys):
    js = tmp_path / "r.json"
    code, out, err = run(capsys, "adjust", DEFAULT, "--json", js, "--quiet")
    assert code == 0, err
    doc = json.loads(js.read_text())
    assert doc["environment"]["packages"]["numpy"] == metadata.version("numpy")
    assert doc["environment"]["python"] == ".".join(map(str, sys.version_info[:3]))


def test_library_code_does_not_import_the_cli():
    for p in (ROOT / "lp" / "experiments").glob("*.py"):
        assert not re.search(r"from \.\.cli import|from lp\.cli import", p.read_text()), p.name
