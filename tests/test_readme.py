"""The README's Python example runs and recovers the circle it simulates; its main job is the Table 11
fixture (run end to end by tests/test_parts.py)."""
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_readme_python_example_runs():
    text = (ROOT / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    assert len([l for l in code.splitlines() if l.strip() and not l.startswith(("import", "from"))]) <= 10
    # the public API: everything the example uses comes from lp itself (lp/__init__.py)
    assert all(l.startswith(("import numpy", "from lp import")) for l in code.splitlines() if l.startswith(("import", "from")))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "converged          = True" in out.stdout
    assert "circle 'rim'" in out.stdout


def test_readme_commands_name_the_table11_fixture_and_the_ci_test_command():
    text = (ROOT / "README.md").read_text()
    main_job = ("python3 -m venv .venv && .venv/bin/pip install -q -c constraints.txt -e '.[test]' && .venv/bin/lp adjust "
                "fixtures/table11.toml --json out/table11.json --html out/table11.html --step out/table11.step")
    assert main_job in text
    assert (ROOT / "fixtures" / "table11.toml").is_file() and (ROOT / "docs" / "table11.md").is_file()
    assert main_job in (ROOT / "docs" / "table11.md").read_text()
    assert ".venv/bin/lp adjust fixtures/default.toml" in text  # the smaller scene is still named
    ci = (ROOT / ".ci" / "run").read_text()
    test_cmd = [l for l in ci.splitlines() if l.startswith("python3 -m venv")][0]
    assert test_cmd in text
