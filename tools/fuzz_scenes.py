#!/usr/bin/env python3
"""Fuzz ``lp adjust`` with scene files made by mutating the fixtures, and print the outcome classes.

Every case takes one scene of fixtures/ (its ``file`` names made absolute), applies one to three
mutations (:func:`mutate`: a number set to an extreme, a key deleted, a value's type swapped, a
string set to odd text), writes it as TOML or YAML and runs ``lp adjust FILE -q`` in a forked child
(:func:`run_case`) under a time and memory limit. The one-line-error contract (issue 17) is:
exit 0 or 1, or exit 2 with exactly one line ``lp: error: ...`` on stderr; never a traceback, a
crash (a signal), a hang (the time limit) or noise before the error line. :func:`outcome` classes
each run; the classes ``traceback``, ``crash``, ``hang``, ``noisy`` and ``other`` break the contract.

    .venv/bin/python tools/fuzz_scenes.py                    # 10,000 cases, seed 0
    .venv/bin/python tools/fuzz_scenes.py --cases 1000 --seed 3 --timeout 60 --show 5

Prints, per class, the count and up to ``--show`` examples (the mutations and the stderr's last
line); exit code 1 when a case broke the contract. tests/test_fuzz.py runs a small derandomized
budget of the same cases with hypothesis choosing the mutations.
"""
from __future__ import annotations

import argparse
import copy
import multiprocessing
import os
import random
import resource
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = sorted((ROOT / "fixtures").glob("*.toml"))

#: extreme numbers a mutation puts in place of a number (and of any other value)
EXTREME_NUMBERS = (0, -1, 1, 0.0, -0.0, 1e-308, -1e-308, 5e-324, 1e308, -1e308, 1e200, -1e200, 1e20, 1e7 + 1,
                   10**400, -(10**400), 2**63, float("nan"), float("inf"), float("-inf"), 6388.0, -5332.0, 3.2)
#: odd strings a mutation puts in place of a string
ODD_STRINGS = ("", " ", "\t", "x/../../escaped", "/etc/passwd", "/dev/zero", "a:b", "a.b", "\x01\r", "é" * 3,
               "NUL\x00", "(" * 300 + "a" + ")" * 300, "x" * 10_000, "nan", "1e308", "-", "|", "a | | b",
               "../" * 20 + "etc/passwd", "~", ".", "con", "😀")
#: the outcome classes that break the contract
BROKEN = ("traceback", "crash", "hang", "noisy", "other")


def absolute_files(doc, base: Path):
    """``doc`` with every string value of a ``file`` key made an absolute path from ``base`` (in place)."""
    stack = [doc]
    while stack:
        node = stack.pop()
        items = node.items() if isinstance(node, dict) else enumerate(node)
        for k, v in list(items):
            if k == "file" and isinstance(v, str):
                node[k] = str((base / v).resolve())
            elif isinstance(v, (dict, list)):
                stack.append(v)
    return doc


def _paths(doc) -> list:
    """The paths (tuples of keys and indices) of every value of ``doc``, tables and arrays included."""
    out, stack = [], [((), doc)]
    while stack:
        path, node = stack.pop()
        if path:
            out.append(path)
        if isinstance(node, dict):
            stack.extend((path + (k,), v) for k, v in node.items())
        elif isinstance(node, list):
            stack.extend((path + (i,), v) for i, v in enumerate(node))
    out.sort(key=repr)
    return out


def _swap_type(v):
    """A value of another type than ``v`` (number -> string, string -> number, table -> array...)."""
    if isinstance(v, bool):
        return "true"
    if isinstance(v, (int, float)):
        return str(v)
    if isinstance(v, str):
        return [v]
    if isinstance(v, list):
        return {"0": v[0]} if v else {}
    if isinstance(v, dict):
        return list(v.values())
    return 0


def mutate(doc: dict, choose) -> tuple:
    """``(mutated copy of doc, [description of each mutation])``; ``choose(sequence)`` picks one element
    (random.Random.choice, or hypothesis's sampled_from). One to three mutations, each at a value of
    the document: a number (or any value) to an extreme (:data:`EXTREME_NUMBERS`), the value scaled by
    1000 or negated, its key deleted, its type swapped, a string to odd text (:data:`ODD_STRINGS`), or
    a table given an unknown key."""
    doc = copy.deepcopy(doc)
    done = []
    for _ in range(choose((1, 1, 2, 3))):
        paths = _paths(doc)
        if not paths:
            break
        path = choose(paths)
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        key, old = path[-1], parent[path[-1]]
        kinds = ["extreme", "delete", "swap"]
        if isinstance(old, (int, float)) and not isinstance(old, bool):
            kinds += ["extreme", "scale", "negate"]
        if isinstance(old, str):
            kinds += ["odd", "odd"]
        if isinstance(old, dict):
            kinds += ["unknown key"]
        kind = choose(kinds)
        if kind == "delete":
            del parent[key]
            done.append(f"delete {_shown(path)}")
            continue
        if kind == "extreme":
            new = choose(EXTREME_NUMBERS)
        elif kind == "scale":
            new = old * 1000
        elif kind == "negate":
            new = -old
        elif kind == "odd":
            new = choose(ODD_STRINGS)
        elif kind == "unknown key":
            new = dict(old, **{choose(("extra", "fiel", "tpye")): choose(EXTREME_NUMBERS)})
        else:
            new = _swap_type(old)
        parent[key] = new
        done.append(f"{kind} {_shown(path)} = {_shown(new)}")
    return doc, done


def _shown(x) -> str:
    s = ".".join(map(str, x)) if isinstance(x, tuple) else repr(x)
    return s if len(s) <= 60 else s[:57] + "..."


def write_scene(doc: dict, directory: Path, fmt: str) -> Path:
    """Write ``doc`` as ``scene.toml`` (lp.scene.writing.toml_dumps) or ``scene.yaml`` in ``directory``;
    a document the TOML writer cannot hold is written as YAML."""
    import yaml

    if fmt == "toml":
        from lp.scene.writing import toml_dumps

        try:
            text = toml_dumps(doc)
        except Exception:  # noqa: BLE001 - NaN, a huge integer, a non-string key...: YAML holds it
            fmt = "yaml"
        else:
            path = directory / "scene.toml"
            path.write_text(text, encoding="utf-8")
            return path
    path = directory / "scene.yaml"
    path.write_text(yaml.safe_dump(doc, allow_unicode=True, sort_keys=False), encoding="utf-8")
    return path


def _child(path: str, err_path: str, memory_bytes: int) -> None:
    """In the forked child: stdout to /dev/null, stderr (the file descriptor) to ``err_path``, a
    memory limit, then ``lp adjust PATH -q``; exits with its exit code."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    err = os.open(err_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    os.dup2(devnull, 1)
    os.dup2(err, 2)
    sys.stdout = open(1, "w", closefd=False)
    sys.stderr = open(2, "w", closefd=False)
    if memory_bytes:
        resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
    code = 3
    try:
        from lp.cli import main

        code = main(["adjust", path, "-q"])
    except SystemExit as exc:  # argparse
        code = exc.code if isinstance(exc.code, int) else 2
    except BaseException:  # noqa: BLE001 - the traceback is the finding
        import traceback

        traceback.print_exc()
        code = 3
    sys.stderr.flush()
    sys.stdout.flush()
    os._exit(code)


def run_case(path: Path, timeout: float = 60.0, memory_bytes: int = 4 << 30) -> tuple:
    """``(exit code or None on a hang, stderr text, seconds)`` of ``lp adjust PATH -q`` run in a forked
    child of this process (its imports are reused), killed after ``timeout`` seconds; a negative exit
    code is the signal that ended it (-11: a segmentation fault)."""
    ctx = multiprocessing.get_context("fork")
    err_path = str(path) + ".stderr"
    t0 = time.monotonic()
    proc = ctx.Process(target=_child, args=(str(path), err_path, memory_bytes))
    proc.start()
    proc.join(timeout)
    code = proc.exitcode
    if proc.is_alive():
        proc.kill()
        proc.join()
        code = None
    seconds = time.monotonic() - t0
    try:
        err = Path(err_path).read_text(encoding="utf-8", errors="replace")
    except OSError:
        err = ""
    return code, err, seconds


def outcome(code, err: str) -> str:
    """The class of one run: ``ok`` (exit 0), ``not converged`` (exit 1), ``error`` (exit 2, one line
    ``lp: error: ...``), else one of :data:`BROKEN`."""
    lines = err.strip().splitlines()
    if code is None:
        return "hang"
    if code < 0:
        return "crash"
    if "Traceback" in err:
        return "traceback"
    if code == 0:
        return "ok"
    if code == 1:
        return "not converged"
    if code == 2:
        return "error" if len(lines) == 1 and lines[0].startswith("lp: error: ") else "noisy"
    return "other"


def load_fixture(path: Path) -> dict:
    """A fixture's document with its file names absolute."""
    import tomllib

    return absolute_files(tomllib.loads(path.read_text(encoding="utf-8")), path.parent)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds per case (a longer run is a hang)")
    ap.add_argument("--memory-gib", type=float, default=4.0, help="address-space limit per case (0: none)")
    ap.add_argument("--show", type=int, default=3, help="examples printed per class")
    args = ap.parse_args(argv)
    import lp.cli  # noqa: F401 - imported once here, reused by every forked case

    rng = random.Random(args.seed)
    docs = {p: load_fixture(p) for p in FIXTURES}
    counts, examples = Counter(), {}
    slowest = 0.0
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="lp-fuzz-") as tmp:
        for i in range(args.cases):
            fixture = FIXTURES[i % len(FIXTURES)]
            doc, what = mutate(docs[fixture], rng.choice)
            path = write_scene(doc, Path(tmp), rng.choice(("toml", "yaml")))
            code, err, seconds = run_case(path, args.timeout, int(args.memory_gib * (1 << 30)))
            slowest = max(slowest, seconds)
            cls = outcome(code, err)
            counts[cls] += 1
            last = (err.strip().splitlines() or [""])[-1]
            examples.setdefault(cls, []).append(f"{fixture.name}: {'; '.join(what)} -> exit {code}: {last[:200]}")
            if (i + 1) % 100 == 0:
                print(f"{i + 1} cases, {time.monotonic() - t0:.0f} s: {dict(counts)}", file=sys.stderr, flush=True)
    print(f"{args.cases} cases over {len(FIXTURES)} fixtures (seed {args.seed}) in {time.monotonic() - t0:.0f} s, "
          f"slowest case {slowest:.1f} s (limit {args.timeout:g} s)")
    for cls, n in counts.most_common():
        print(f"  {cls:14s} {n:6d}{'  BREAKS THE CONTRACT' if cls in BROKEN else ''}")
        for ex in examples[cls][: args.show]:
            print(f"      {ex}")
    return 1 if any(counts[c] for c in BROKEN) else 0


if __name__ == "__main__":
    sys.exit(main())
