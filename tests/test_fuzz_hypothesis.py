"""Issue 17: the one-line-error contract under fuzzing, a fixed budget in the suite.

Every fixture (fixtures/*.toml) and the CSV form of one (``lp simulate``'s scene.toml with
observations/*.csv and, here, its first camera's intrinsics in an OpenCV camera file) is mutated by
a ``random.Random`` seeded by hypothesis choosing among the mutations of tools/fuzz_scenes.py (:func:`mutate`: numbers to
extremes, NaN and huge integers, keys deleted or renamed, types swapped, odd strings; for the CSV
form also :func:`mutate_text_file`: rows truncated or dropped, cells garbled, columns removed). Each
case runs ``lp adjust SCENE -q --json REPORT`` in this process and must give:

- an exit code in {0, 1, 2, 3}, never an exception out of ``lp.cli.main`` (a traceback);
- exit 2: exactly one stderr line ``lp: error: ...`` naming a file (the scene, one of its data
  files or a file name the mutation wrote);
- no Python warning (a numpy RuntimeWarning printed before the error line), recorded here with
  ``warnings.catch_warnings`` since pytest would otherwise swallow it;
- exit 0, 1, 3: only ``lp: warning: ...`` lines on stderr, no NaN or infinity in the JSON report;
- not over :data:`CASE_LIMIT_S` seconds (an interval timer, when the test runs in the main thread).

Budget: :data:`BUDGET` examples per base, derandomized (the same cases every run, no example
database): about 130 cases, ~40 s on one core. The long run of the same mutations is
``tools/fuzz_scenes.py`` (docs/testing.md, "Fuzzing").
"""
from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import os
import random
import signal
import tempfile
import threading
import warnings
from functools import lru_cache
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parent.parent

#: seconds one case may take before it counts as a hang (the slowest fixture takes ~2 s)
CASE_LIMIT_S = 60
#: examples per base; the three slow fixtures (1-2 s a run) get fewer
BUDGET = {"table11": 4, "table12": 4, "cylinder_cylinder": 4}
DEFAULT_BUDGET = 10
#: the fixture whose CSV form (and camera file) is fuzzed as well
CSV_BASE = "sphere_sphere"


@lru_cache(maxsize=None)
def fuzz_tool():
    """tools/fuzz_scenes.py as a module (the environment variables it sets for its children restored)."""
    saved = dict(os.environ)
    try:
        spec = importlib.util.spec_from_file_location("fuzz_scenes", ROOT / "tools" / "fuzz_scenes.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    finally:
        os.environ.clear()
        os.environ.update(saved)
    return mod


@lru_cache(maxsize=None)
def bases() -> dict:
    """``{name: (document, {file: text})}`` of every fixture and of the CSV form of :data:`CSV_BASE`."""
    tool = fuzz_tool()
    work = Path(tempfile.mkdtemp(prefix="lp-fuzz-bases-"))
    return {name: (doc, files) for name, doc, files in tool.prepare_bases(work, (CSV_BASE,))}


BASE_NAMES = [p.stem for p in sorted((ROOT / "fixtures").glob("*.toml"))] + [f"{CSV_BASE}_csv"]


class _Hang(Exception):
    pass


@contextlib.contextmanager
def _time_limit(seconds: float):
    """Raise :class:`_Hang` in this thread after ``seconds`` (only in the main thread; else no limit)."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "setitimer"):
        yield
        return

    def on_alarm(signum, frame):
        raise _Hang(f"case ran over {seconds} s")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _file_names(doc) -> set:
    """Every string value of a ``file`` key in ``doc``."""
    out, stack = set(), [doc]
    while stack:
        node = stack.pop()
        items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
        for k, v in items:
            if k == "file" and isinstance(v, str) and v.strip():
                out.add(v)
            elif isinstance(v, (dict, list)):
                stack.append(v)
    return out


def run_case(directory: Path) -> tuple:
    """``(exit code, stderr, stdout, warnings recorded)`` of ``lp adjust`` on the case in ``directory``."""
    from lp.cli import main

    tool = fuzz_tool()
    err, out = io.StringIO(), io.StringIO()
    with warnings.catch_warnings(record=True) as caught, contextlib.redirect_stderr(err), \
            contextlib.redirect_stdout(out), _time_limit(CASE_LIMIT_S):
        warnings.simplefilter("always")
        try:
            code = main(tool.child_argv(directory))
        except SystemExit as exc:  # argparse
            code = exc.code if isinstance(exc.code, int) else 2
    return code, err.getvalue(), out.getvalue(), [str(w.message) for w in caught]


def check_contract(directory: Path, doc: dict, what: list) -> None:
    """Run the case and assert the one-line-error contract (the module docstring)."""
    tool = fuzz_tool()
    code, err, out, caught = run_case(directory)
    shown = f"mutations {what}: exit {code}, stderr {err!r}"
    assert code in (0, 1, 2, 3), shown
    assert "Traceback" not in err, shown
    assert not caught, f"{shown}; Python warnings: {caught}"
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if code == 2:
        assert len(lines) == 1 and lines[0].startswith("lp: error: "), shown
        names = {str(directory)} | _file_names(doc) | {p.name for p in directory.rglob("*") if p.is_file()}
        assert any(n in lines[0] for n in names), f"{shown}: the line names no file"
    else:
        assert all(ln.startswith("lp: warning: ") for ln in lines), shown
        assert not tool._has_nan(directory / "report.json"), f"{shown}: NaN or inf in the JSON report"
        assert "nan" not in out.lower().split(), shown


@pytest.mark.parametrize("base", BASE_NAMES)
def test_mutated_scenes_keep_the_one_line_error_contract(base):
    doc, files = bases()[base]
    tool = fuzz_tool()

    @settings(max_examples=BUDGET.get(base, DEFAULT_BUDGET), deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck), print_blob=True)
    @given(st.integers(0, 2**64 - 1))
    def case(seed):
        # the mutations' choices from a Random seeded by hypothesis: hypothesis's own sampled_from leans
        # to the first elements (every case mutated cameras.left); the seed shown on a failure reruns it
        rng = random.Random(seed)
        choose = rng.choice
        new, what = tool.mutate(doc, choose)
        what.insert(0, f"seed {seed}")
        texts = dict(files)
        if texts and rng.random() < 0.5:
            f = choose(sorted(texts))
            texts[f], how = tool.mutate_text_file(texts[f], choose, csv=not f.endswith(".yml"))
            what.append(f"{f}: {how}")
        with tempfile.TemporaryDirectory(prefix="lp-fuzz-case-") as tmp:
            d = Path(tmp)
            for f, text in texts.items():
                (d / f).parent.mkdir(parents=True, exist_ok=True)
                (d / f).write_text(text, encoding="utf-8")
            tool.write_scene(new, d, choose(("toml", "yaml")))
            check_contract(d, new, what)

    case()


def test_the_contract_check_fails_on_a_traceback_a_second_line_and_nan(tmp_path, monkeypatch):
    """The checks above can fail: a parser that raises a bare ValueError, a warning before the error
    line and a NaN in the report are each caught."""
    import lp.cli.adjust as adjust

    tool = fuzz_tool()
    doc, files = bases()["sphere"]
    tool.write_scene(doc, tmp_path, "toml")

    def boom(args):
        raise ValueError("bare")

    monkeypatch.setattr(adjust, "run", boom)
    with pytest.raises(ValueError, match="bare"):
        check_contract(tmp_path, doc, [])

    def noisy(args):
        warnings.warn("overflow encountered in multiply", RuntimeWarning)
        raise __import__("lp.errors").errors.InputError(tmp_path / "scene.toml", "k", "bad")

    monkeypatch.setattr(adjust, "run", noisy)
    with pytest.raises(AssertionError, match="Python warnings"):
        check_contract(tmp_path, doc, [])

    def nan_report(args):
        (tmp_path / "report.json").write_text(json.dumps({"sigma0": float("nan")}))
        return 0

    monkeypatch.setattr(adjust, "run", nan_report)
    with pytest.raises(AssertionError, match="NaN"):
        check_contract(tmp_path, doc, [])
