#!/usr/bin/env python3
"""Refresh constraints.txt: the exact versions the test suite last passed with.

Creates a fresh virtual environment in a temporary folder, installs ``-e '.[test]'`` there with the
newest versions pyproject.toml's ranges allow (no constraints), runs the README's test command
(``python -m pytest -q -n auto``) with an empty kernel cache (LP_CACHE_DIR in the same temporary folder, so
the kernels are compiled as on a fresh machine), and, if the suite passes, rewrites constraints.txt
from that environment's ``pip list --format=freeze`` (every installed package, transitive ones
included; lp itself, pip and setuptools left out). If the suite fails, it prints the failures and
leaves constraints.txt as it is (exit code 1).

    python3 tools/refresh_pins.py            # install, test, rewrite constraints.txt if green
    python3 tools/refresh_pins.py --dry-run  # the same, but only print the changes
    python3 tools/refresh_pins.py --keep     # leave the temporary environment behind (its path is printed)

Takes as long as the suite with an empty kernel cache plus the installation (about 5-8 min on 2 cores).
docs/testing.md, "Pinned versions", says when to run it.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONSTRAINTS = ROOT / "constraints.txt"
SKIP = {"lp-photogrammetry", "pip", "setuptools", "wheel", "distribute"}
HEADER = """\
# The exact versions the test suite last passed with (every installed package, transitive ones
# included, lp itself left out). Used by the README's two commands and so by .ci/run:
#   .venv/bin/pip install -q -c constraints.txt -e '.[test]'
# pyproject.toml keeps the ranges lp supports. Refresh: python3 tools/refresh_pins.py
# (docs/testing.md, "Pinned versions"). Written by tools/refresh_pins.py on {date}, Python {py}.
"""


def _name(line: str) -> str:
    return re.split(r"[=<>!~ @;\[]", line.strip(), maxsplit=1)[0].lower().replace("_", "-")


def read_pins(path: Path) -> dict[str, str]:
    pins = {}
    if path.exists():
        for line in path.read_text().splitlines():
            line = line.split("#", 1)[0].strip()
            if line:
                pins[_name(line)] = line
    return pins


def run(cmd, **kw):
    print("+", " ".join(str(c) for c in cmd), flush=True)
    return subprocess.run([str(c) for c in cmd], **kw)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--python", default=sys.executable, help="interpreter for the fresh environment (default: this one)")
    ap.add_argument("--dry-run", action="store_true", help="print the new pins, do not write constraints.txt")
    ap.add_argument("--keep", action="store_true", help="keep the temporary environment")
    ap.add_argument("pytest_args", nargs="*", help="extra arguments for pytest (after --)")
    args = ap.parse_args(argv)

    tmp = Path(tempfile.mkdtemp(prefix="lp-pins-"))
    venv = tmp / "venv"
    env = {**os.environ, "LP_CACHE_DIR": str(tmp / "kernels")}
    env.pop("PIP_CONSTRAINT", None)
    try:
        if run([args.python, "-m", "venv", venv]).returncode:
            return 2
        pip = venv / "bin" / "pip"
        # the newest versions pyproject.toml allows: a fresh environment, no -c constraints.txt
        if run([pip, "install", "-q", "-e", ".[test]"], cwd=ROOT, env=env).returncode:
            print("refresh_pins: the installation failed; constraints.txt left as it is", file=sys.stderr)
            return 1
        listed = run([pip, "list", "--format=freeze", "--exclude-editable"], cwd=ROOT, env=env,
                     capture_output=True, text=True, check=True).stdout
        new = {_name(l): l.strip() for l in listed.splitlines() if l.strip() and _name(l) not in SKIP}
        old = read_pins(CONSTRAINTS)
        for name in sorted(set(old) | set(new)):
            if old.get(name) != new.get(name):
                print(f"  {old.get(name, '(none)'):45s} -> {new.get(name, '(removed)')}")
        t0 = time.time()
        py = run([venv / "bin" / "python", "-c", "import platform; print(platform.python_version())"],
                 capture_output=True, text=True).stdout.strip()
        text = HEADER.format(date=time.strftime("%Y-%m-%d"), py=py)
        text += "".join(new[n] + "\n" for n in sorted(new))
        # the suite checks constraints.txt itself (every requirement pinned): it runs with the new pins in
        # place, and the old file comes back if it fails (or with --dry-run)
        previous = CONSTRAINTS.read_text()
        CONSTRAINTS.write_text(text)
        # the README's test command (.ci/run)
        try:
            test = run([venv / "bin" / "python", "-m", "pytest", "-q", "-n", "auto", "-p", "no:cacheprovider",
                        *args.pytest_args], cwd=ROOT, env=env, capture_output=True, text=True)
        except BaseException:
            CONSTRAINTS.write_text(previous)
            raise
        out = test.stdout + test.stderr
        if test.returncode or args.dry_run:
            CONSTRAINTS.write_text(previous)
        if test.returncode:
            failures = [l for l in out.splitlines() if l.startswith(("FAILED", "ERROR"))]
            print("\n".join(failures or out.splitlines()[-60:]))
            print(f"refresh_pins: the suite failed with the newest versions (exit {test.returncode}, "
                  f"{time.time() - t0:.0f} s); constraints.txt left as it is", file=sys.stderr)
            return 1
        lines = out.strip().splitlines()
        warn = [k for k, l in enumerate(lines) if "warnings summary" in l]
        print("\n".join(lines[warn[0]:] if warn else lines[-1:]))  # the warnings too, if any
        if args.dry_run:
            print(text, end="")
        else:
            print(f"refresh_pins: wrote {CONSTRAINTS.relative_to(ROOT)} ({len(new)} pins)")
        return 0
    finally:
        if args.keep:
            print(f"refresh_pins: the environment is kept in {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
