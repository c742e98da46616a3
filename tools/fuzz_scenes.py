#!/usr/bin/env python3
"""Fuzz ``lp adjust`` with scenes made by mutating the fixtures, fast, and print the outcome classes.

The base scenes are every ``fixtures/*.toml`` (their ``file`` names made absolute) and, for a few of
them, the CSV version ``lp simulate`` writes of it (``scene.toml`` with ``observations/*.csv``, the
first camera's intrinsics moved to an OpenCV camera file): :func:`prepare_bases`. Every case takes
one base (case ``i`` the base ``i mod n``, its own ``random.Random((seed, i))``: any case can be rerun
alone with ``--only i``), applies one to three mutations to the scene document (:func:`mutate`: a
number set to an extreme, a key deleted or renamed, a value's type swapped, a string set to odd
text) and, for a CSV base, to its CSV and camera files (:func:`mutate_text_file`: rows truncated,
cells garbled, columns dropped, the file emptied), writes the case to its own directory and runs
``lp adjust scene -q --json report.json`` in process in a forked child (:func:`start_case`).

Speed: the parent imports lp and runs every base once before the first fork (imports, casadi's
symbolic kernels memoised in lp.kernels, the compiled kernels on disk in ``LP_CACHE_DIR``), so a
child only parses, simulates and adjusts: a case costs ~0.1-1 s, not ~3 s of interpreter start-up.
Each child has ``RLIMIT_AS`` (``--mem-gib``), one BLAS / kernel thread, its stdout and stderr in
files; the parent keeps ``--jobs`` children running and kills one after ``--timeout`` s (a hang).

Outcome classes (:func:`outcome`; the contract of issue 17 is that only the first two occur):

- ``ok``: exit 0, 1 or 3, stderr empty or ``lp: warning: ...`` lines only;
- ``one-line error``: exit 2, exactly one stderr line ``lp: error: ...``;
- ``traceback``, ``multi-line error`` (exit 2, several ``lp:`` lines), ``noisy`` (other text, e.g. a
  numpy RuntimeWarning, before or around the ``lp:`` lines), ``crash`` (a signal), ``hang`` (the
  time limit), ``memory`` (MemoryError or an allocation refused under the limit), ``nan`` (NaN or inf
  in the JSON report), ``other`` (any other exit code).

    .venv/bin/python tools/fuzz_scenes.py --cases 10000 --seed 0 --jobs 1 --timeout 60 --mem-gib 4 \\
        --json /work/fuzz_run.json --keep fuzz-failures
    .venv/bin/python tools/fuzz_scenes.py --seed 0 --only 1234 --keep /tmp/case   # one case again

Prints the table of counts (with up to ``--show`` examples each), the peak RSS of the children, the
rate and the slowest cases; ``--json`` writes the same (also every 100 cases, so a stopped run keeps
its figures). Every case outside ``ok`` / ``one-line error`` is copied to ``--keep DIR/CLASS/case_I/``
(scene, CSV and camera files, stderr, ``cmd.txt``). Exit code 1 when a case broke the contract.
tests/test_fuzz_hypothesis.py runs a fixed budget of the same mutations under hypothesis.
"""
from __future__ import annotations

import os

# one thread per child before numpy loads: children run side by side and a fork must not copy a BLAS
# thread pool in use
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "LP_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import copy  # noqa: E402
import json  # noqa: E402
import random  # noqa: E402
import resource  # noqa: E402
import shutil  # noqa: E402
import signal  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections import Counter  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = sorted((ROOT / "fixtures").glob("*.toml"))
#: fixtures also fuzzed in their CSV form (lp simulate's scene.toml and observations/*.csv)
CSV_BASES = ("cube", "cylinder", "plane_cylinder", "sphere_sphere", "table11")

#: extreme numbers a mutation puts in place of a number (and of any other value)
EXTREME_NUMBERS = (0, -1, 1, 0.0, -0.0, 1e-308, -1e-308, 5e-324, 1e308, -1e308, 1e200, -1e200, 1e20, 1e7 + 1,
                   10**400, -(10**400), 2**63, float("nan"), float("inf"), float("-inf"), 6388.0, -5332.0, 3.2,
                   -1012.0, 6807.0, 1e-9, 1e6)
#: odd strings a mutation puts in place of a string
ODD_STRINGS = ("", " ", "\t", "x/../../escaped", "/etc/passwd", "/dev/zero", "a:b", "a.b", "\x01\r", "é" * 3,
               "NUL\x00", "(" * 300 + "a" + ")" * 300, "x" * 10_000, "nan", "1e308", "-", "|", "a | | b",
               "../" * 20 + "etc/passwd", "~", ".", "con", "😀")
#: odd CSV cells
ODD_CELLS = ("", "nan", "inf", "-inf", "1e308", "-1e308", "1e-308", "abc", "1,2", '"', "0x10", "1e7", "10" * 200,
             "\x00", "é", " 1 ", "--1")
#: outcome classes that keep the contract; all others break it
GOOD = ("ok", "one-line error")
BROKEN = ("traceback", "multi-line error", "noisy", "crash", "hang", "memory", "nan", "other")
#: the exit code a child uses for an uncaught MemoryError (and 98 for any other uncaught exception)
EXIT_MEMORY, EXIT_UNCAUGHT = 97, 98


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
    1000 or negated, its key deleted or renamed, its type swapped, a string to odd text (:data:`ODD_STRINGS`), or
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
        kinds = ["extreme", "delete", "swap"] + (["rename"] if isinstance(parent, dict) else [])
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
        if kind == "rename":
            new_key = choose((key[:-1] or "_", key + "s", key.upper(), key.replace("_", "-") or "-", "extra"))
            parent[new_key] = parent.pop(key)
            done.append(f"rename {_shown(path)} -> {new_key!r}")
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


def mutate_text_file(text: str, choose, csv: bool = True) -> tuple:
    """``(mutated text, description)`` of a CSV (``csv``) or camera file: rows truncated or dropped, a
    cell (a number of a camera file) set to odd text (:data:`ODD_CELLS`), the header or a column
    removed, a row's fields doubled, the file emptied or cut in the middle of a line."""
    lines = text.splitlines()
    kind = choose(("cell", "cell", "cell", "truncate row", "drop rows", "header", "column", "double row",
                   "empty", "cut", "only header") if csv else ("cell", "cell", "cell", "drop line", "empty", "cut"))
    if kind == "empty" or not lines:
        return "", "emptied"
    if kind == "cut":
        k = choose(range(1, max(2, len(text))))
        return text[:k], f"cut at byte {k}"
    if kind == "only header":
        return lines[0] + "\n", "only the header"
    if kind == "header":
        return "\n".join(lines[1:]) + "\n", "header removed"
    i = choose(range(1, len(lines))) if len(lines) > 1 else 0
    if kind == "drop line":
        return "\n".join(lines[:i] + lines[i + 1:]) + "\n", f"line {i + 1} dropped"
    if kind == "drop rows":
        return "\n".join(lines[:i]) + "\n", f"rows from line {i + 1} dropped"
    if kind == "column":
        j = choose(range(len(lines[0].split(","))))
        out = [",".join(c for k, c in enumerate(ln.split(",")) if k != j) for ln in lines]
        return "\n".join(out) + "\n", f"column {j} removed"
    if kind == "double row":
        lines[i] = lines[i] + "," + lines[i]
        return "\n".join(lines) + "\n", f"line {i + 1} doubled"
    if kind == "truncate row":
        lines[i] = lines[i][: choose(range(max(1, len(lines[i]))))]
        return "\n".join(lines) + "\n", f"line {i + 1} truncated"
    # a cell: a field of a CSV line, a number of a camera file
    cell = choose(ODD_CELLS)
    if csv:
        cells = lines[i].split(",")
        j = choose(range(len(cells)))
        cells[j] = cell
        lines[i] = ",".join(cells)
        return "\n".join(lines) + "\n", f"line {i + 1} cell {j} = {_shown(cell)}"
    import re

    spots = [(ln, m.span()) for ln in range(len(lines)) for m in re.finditer(r"-?\d[\d.eE+-]*", lines[ln])]
    if not spots:
        return text, "unchanged"
    ln, (a, b) = choose(spots)
    lines[ln] = lines[ln][:a] + cell + lines[ln][b:]
    return "\n".join(lines) + "\n", f"line {ln + 1} number = {_shown(cell)}"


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


def load_fixture(path: Path) -> dict:
    """A fixture's document with its file names absolute."""
    import tomllib

    return absolute_files(tomllib.loads(path.read_text(encoding="utf-8")), path.parent)


def _quiet_main(argv) -> int:
    """``lp.cli.main(argv)`` with its stdout and stderr swallowed (the warm-up runs)."""
    import contextlib
    import io

    from lp.cli import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        try:
            return main(argv)
        except SystemExit as exc:
            return exc.code if isinstance(exc.code, int) else 2


def prepare_bases(work: Path, csv_bases=CSV_BASES) -> list:
    """The base scenes: ``(name, document, {relative name: text} of its data files)`` for every fixture
    (file names absolute, no data files) and for the CSV form of each of ``csv_bases`` (``lp simulate``
    run on the fixture into ``work/NAME_csv``, spacing 4 px, σ 0.3 px; the first camera's intrinsics
    moved to the OpenCV camera file ``camera.yml``; the documents' file names relative)."""
    import tomllib

    from lp.camera import Intrinsics
    from lp.scene.opencv import write_camera_yaml

    bases = [(p.stem, load_fixture(p), {}) for p in FIXTURES]
    for name in csv_bases:
        fixture = ROOT / "fixtures" / f"{name}.toml"
        out = work / f"{name}_csv"
        code = _quiet_main(["simulate", str(fixture), str(fixture), "--out", str(out), "--images", "none",
                            "--spacing", "4", "-q"])
        if code != 0:
            print(f"fuzz: lp simulate {name} gave exit {code}; its CSV form is left out", file=sys.stderr)
            continue
        doc = tomllib.loads((out / "scene.toml").read_text(encoding="utf-8"))
        files = {}
        for obs in doc.get("observations", []):
            f = obs.get("file")
            if isinstance(f, str) and f not in files:
                files[f] = (out / f).read_text(encoding="utf-8")
        cams = doc.get("cameras", {})
        first = next((c for c in cams.values() if "f" in c and "shared_intrinsics" not in c), None)
        if first is not None and all(k in first for k in ("cx", "cy")):
            intr = Intrinsics(fx=first["f"], fy=first["f"], cx=first["cx"], cy=first["cy"],
                              **{k: first[k] for k in ("skew", "k1", "k2", "k3", "p1", "p2", "width", "height")
                                 if k in first})
            write_camera_yaml(out / "camera.yml", intr)
            for k in ("f", "cx", "cy", "skew", "k1", "k2", "k3", "p1", "p2", "width", "height"):
                first.pop(k, None)
            first["file"] = "camera.yml"
            files["camera.yml"] = (out / "camera.yml").read_text(encoding="utf-8")
        bases.append((f"{name}_csv", doc, files))
    return bases


class Case:
    """One case: its index, base, directory, the mutations done, and when it ran."""

    def __init__(self, index: int, base: str, directory: Path, what: list):
        self.index, self.base, self.dir, self.what = index, base, directory, what
        self.pid = None
        self.t0 = 0.0


def build_case(index: int, seed: int, bases: list, work: Path) -> Case:
    """Case ``index`` of the run with ``seed``: its own directory under ``work`` with the mutated scene
    and data files (deterministic from ``(seed, index)``)."""
    rng = random.Random(f"{seed}:{index}")
    name, doc, files = bases[index % len(bases)]
    d = work / f"case_{index:06d}"
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    new, what = mutate(doc, rng.choice)
    files = dict(files)
    if files and rng.random() < 0.5:
        for _ in range(rng.choice((1, 1, 2))):
            f = rng.choice(sorted(files))
            files[f], how = mutate_text_file(files[f], rng.choice, csv=not f.endswith(".yml"))
            what.append(f"{f}: {how}")
    for f, text in files.items():
        (d / f).parent.mkdir(parents=True, exist_ok=True)
        (d / f).write_text(text, encoding="utf-8")
    write_scene(new, d, rng.choice(("toml", "yaml")))
    (d / "what.txt").write_text(f"base {name}, seed {seed}, case {index}\n" + "\n".join(what) + "\n", encoding="utf-8")
    return Case(index, name, d, what)


def scene_of(case_dir: Path) -> Path:
    """The scene file of a case directory."""
    return next(p for p in (case_dir / "scene.toml", case_dir / "scene.yaml") if p.exists())


def child_argv(case_dir: Path) -> list:
    """The ``lp`` arguments a case runs."""
    return ["adjust", str(scene_of(case_dir)), "-q", "--json", str(case_dir / "report.json")]


def _child(case_dir: Path, memory_bytes: int, timeout: float) -> None:
    """In the forked child: stdout and stderr (file descriptors and sys objects) to files of the case,
    an address-space limit, warnings shown as a fresh process shows them, then the command in process;
    leaves by ``os._exit`` with its exit code (:data:`EXIT_MEMORY`, :data:`EXIT_UNCAUGHT` for escapes)."""
    code = EXIT_UNCAUGHT
    try:
        out = os.open(case_dir / "stdout.txt", os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        err = os.open(case_dir / "stderr.txt", os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(out, 1)
        os.dup2(err, 2)
        sys.stdout = open(1, "w", encoding="utf-8", errors="backslashreplace", closefd=False)
        sys.stderr = open(2, "w", encoding="utf-8", errors="backslashreplace", closefd=False)
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        import warnings

        warnings.resetwarnings()
        warnings.simplefilter("default")  # also forgets which warnings the warm-up already showed
        import faulthandler

        # the stacks of a hang, in its stderr, shortly before the parent kills it
        faulthandler.dump_traceback_later(max(1.0, timeout - 2.0), exit=False, file=sys.stderr)
        if memory_bytes:
            resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
        from lp.cli import main

        try:
            code = main(child_argv(case_dir))
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 2
        except MemoryError:
            import traceback

            print("fuzz: MemoryError", file=sys.stderr)
            traceback.print_exc()
            code = EXIT_MEMORY
        except BaseException:  # noqa: BLE001 - the traceback is the finding
            import traceback

            traceback.print_exc()
            code = EXIT_UNCAUGHT
    finally:
        try:
            sys.stderr.flush()
            sys.stdout.flush()
        finally:
            os._exit(code if isinstance(code, int) and 0 <= code < 256 else EXIT_UNCAUGHT)


def start_case(case: Case, memory_bytes: int, timeout: float) -> None:
    """Fork the child of ``case`` (sets ``case.pid``, ``case.t0``)."""
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        _child(case.dir, memory_bytes, timeout)
    case.pid, case.t0 = pid, time.monotonic()


def _has_nan(path: Path) -> bool:
    """True when the JSON report holds NaN or ±Infinity (Python's json writes them as bare words)."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return False

    def bad(x):
        raise ValueError(x)

    try:
        json.loads(text, parse_constant=bad)
    except ValueError:
        return True
    return False


def outcome(code, err: str, nan: bool = False) -> str:
    """The class of one run from its exit code (None: killed at the time limit; negative: the signal
    that ended it), its stderr and whether its report held NaN (see the module docstring)."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if code is None:
        return "hang"
    if code == EXIT_MEMORY or (code != 2 and any(m in err for m in ("MemoryError", "bad_alloc", "OutOfMemory"))):
        return "memory"
    if code < 0:
        return "crash"
    if "Traceback" in err or code == EXIT_UNCAUGHT:
        return "traceback"
    if nan:
        return "nan"
    lp_lines = [ln for ln in lines if ln.startswith("lp: ")]
    if len(lp_lines) != len(lines):
        return "noisy"
    if code in (0, 1, 3):
        return "ok" if all(ln.startswith("lp: warning: ") for ln in lines) else "multi-line error"
    if code == 2:
        return "one-line error" if len(lines) == 1 and lines[0].startswith("lp: error: ") else "multi-line error"
    return "other"


def sequential_booleans() -> None:
    """Make cadquery's booleans run on one thread (``SetRunParallel(False)``), in this process and the
    children it forks. OpenCascade's parallel booleans use a thread pool made on first use; a child
    forked after the warm-up made it inherits the pool without its threads and waits on them for ever
    (a "hang" at 0 % CPU in ``Shape._bool_op``). The shapes are the same either way."""
    from cadquery.occ_impl import shapes

    original = shapes.Shape._bool_op
    if getattr(original, "fuzz_sequential", False):
        return

    def _bool_op(self, args, tools, op, parallel=True):
        return original(self, args, tools, op, False)

    _bool_op.fuzz_sequential = True
    shapes.Shape._bool_op = _bool_op


def warm_up(bases: list) -> None:
    """Run every base once in this process (imports, memoised symbolic kernels, compiled kernels on disk)."""
    import tomllib  # noqa: F401

    with tempfile.TemporaryDirectory(prefix="lp-fuzz-warm-") as tmp:
        for name, doc, files in bases:
            d = Path(tmp) / name
            d.mkdir()
            for f, text in files.items():
                (d / f).parent.mkdir(parents=True, exist_ok=True)
                (d / f).write_text(text, encoding="utf-8")
            write_scene(doc, d, "toml")
            _quiet_main(child_argv(d))


def summary(counts, examples, stats, args, done: int, elapsed: float) -> dict:
    """The run's figures as a JSON-able dict."""
    return {
        "cases": done, "seed": args.seed, "jobs": args.jobs, "timeout_s": args.timeout, "mem_gib": args.mem_gib,
        "seconds": round(elapsed, 1), "cases_per_s": round(done / elapsed, 3) if elapsed > 0 else None,
        "counts": dict(counts.most_common()), "broken": sum(counts[c] for c in BROKEN),
        "peak_rss_mib": round(stats["peak_rss_kib"] / 1024, 1), "peak_rss_case": stats["peak_rss_case"],
        "slowest": sorted(stats["times"], reverse=True)[:10],
        "per_base": stats["per_base"],
        "examples": {c: ex[: args.show] for c, ex in examples.items()},
        "failures": stats["failures"],
        "command": " ".join([sys.executable, "tools/fuzz_scenes.py", *sys.argv[1:]]),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=10_000, help="number of cases (default 10000)")
    ap.add_argument("--start", type=int, default=0, help="index of the first case (default 0)")
    ap.add_argument("--only", type=int, nargs="+", help="run only these case indices")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1, help="children run at once (default 1)")
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds per case; a longer one is a hang (60)")
    ap.add_argument("--mem-gib", type=float, default=4.0, help="address-space limit per child, GiB (4; 0: none)")
    ap.add_argument("--json", help="write the figures to this JSON file (also every 100 cases)")
    ap.add_argument("--keep", default="fuzz-failures", help="directory for the cases outside ok / one-line error")
    ap.add_argument("--show", type=int, default=3, help="examples printed per class")
    ap.add_argument("--no-csv", action="store_true", help="fuzz the fixtures only, not their CSV forms")
    ap.add_argument("--no-warm", action="store_true", help="skip the warm-up runs (to measure what they save)")
    args = ap.parse_args(argv)

    import lp.cli  # noqa: F401 - imported once here, reused by every forked case

    sequential_booleans()
    from lp.kernels import cache_dir

    os.environ["LP_CACHE_DIR"] = str(cache_dir())  # every child, and any process it starts, shares it
    keep = Path(args.keep).resolve()
    indices = args.only if args.only else list(range(args.start, args.start + args.cases))
    memory_bytes = int(args.mem_gib * (1 << 30))
    counts, examples = Counter(), {}
    stats = {"peak_rss_kib": 0, "peak_rss_case": None, "times": [], "per_base": {}, "failures": []}
    with tempfile.TemporaryDirectory(prefix="lp-fuzz-") as tmp:
        work = Path(tmp)
        t_prep = time.monotonic()
        bases = prepare_bases(work / "bases", () if args.no_csv else CSV_BASES)
        if not args.no_warm:
            warm_up(bases)
        print(f"fuzz: {len(bases)} bases ({', '.join(b[0] for b in bases)}), prepared and warmed in "
              f"{time.monotonic() - t_prep:.0f} s; kernel cache {os.environ['LP_CACHE_DIR']}", file=sys.stderr, flush=True)
        t0 = time.monotonic()
        todo = list(indices)
        running: dict = {}
        done = 0

        def finish(case: Case, code, rusage) -> None:
            nonlocal done
            seconds = time.monotonic() - case.t0
            err = (case.dir / "stderr.txt").read_text(encoding="utf-8", errors="replace") if (case.dir / "stderr.txt").exists() else ""
            cls = outcome(code, err, _has_nan(case.dir / "report.json"))
            counts[cls] += 1
            pb = stats["per_base"].setdefault(case.base, {})
            pb[cls] = pb.get(cls, 0) + 1
            if rusage is not None and rusage.ru_maxrss > stats["peak_rss_kib"]:
                stats["peak_rss_kib"], stats["peak_rss_case"] = rusage.ru_maxrss, case.index
            stats["times"].append((round(seconds, 2), case.index, case.base))
            stats["times"] = sorted(stats["times"], reverse=True)[:10]
            last = (err.strip().splitlines() or [""])[-1]
            examples.setdefault(cls, []).append(
                f"case {case.index} {case.base}: {'; '.join(case.what)} -> exit {code}: {last[:200]}")
            examples[cls] = examples[cls][:50]
            if cls not in GOOD:
                dest = keep / cls.replace(" ", "-") / f"case_{case.index:06d}"
                if dest.exists():
                    shutil.rmtree(dest)
                shutil.copytree(case.dir, dest)
                (dest / "cmd.txt").write_text(
                    f"cd {dest} && lp {' '.join(child_argv(dest)[:3])}\n"
                    f"# or: python tools/fuzz_scenes.py --seed {args.seed} --only {case.index}\n", encoding="utf-8")
                stats["failures"].append({"case": case.index, "class": cls, "base": case.base, "exit": code,
                                          "what": case.what, "dir": str(dest), "last_line": last[:300]})
            shutil.rmtree(case.dir, ignore_errors=True)
            done += 1
            if done % 100 == 0 or not todo and not running:
                el = time.monotonic() - t0
                print(f"fuzz: {done} cases, {el:.0f} s, {done / el:.2f} cases/s: {dict(counts)}", file=sys.stderr,
                      flush=True)
                if args.json:
                    Path(args.json).write_text(json.dumps(summary(counts, examples, stats, args, done, el), indent=1))

        while todo or running:
            while todo and len(running) < max(1, args.jobs):
                case = build_case(todo.pop(0), args.seed, bases, work)
                start_case(case, memory_bytes, args.timeout)
                running[case.pid] = case
            pid, status, rusage = os.wait4(-1, os.WNOHANG)
            if pid == 0:
                now = time.monotonic()
                for p, case in list(running.items()):
                    if now - case.t0 > args.timeout:
                        os.kill(p, signal.SIGKILL)
                        _, _, ru = os.wait4(p, 0)
                        del running[p]
                        finish(case, None, ru)
                time.sleep(0.005)
                continue
            case = running.pop(pid, None)
            if case is None:
                continue
            code = -os.WTERMSIG(status) if os.WIFSIGNALED(status) else os.WEXITSTATUS(status)
            finish(case, code, rusage)
        elapsed = time.monotonic() - t0
    res = summary(counts, examples, stats, args, done, elapsed)
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
    print(f"{done} cases over {len(bases)} bases (seed {args.seed}, {args.jobs} job(s)) in {elapsed:.0f} s: "
          f"{res['cases_per_s']} cases/s; peak RSS of a child {res['peak_rss_mib']} MiB (case {res['peak_rss_case']}); "
          f"slowest {res['slowest'][:3]} (limit {args.timeout:g} s, {args.mem_gib:g} GiB)")
    print(f"  {'class':18s} {'cases':>7s}")
    for cls, n in counts.most_common():
        print(f"  {cls:18s} {n:7d}{'  BREAKS THE CONTRACT' if cls in BROKEN else ''}")
        for ex in examples[cls][: args.show]:
            print(f"      {ex}")
    if res["broken"]:
        print(f"failing cases kept in {keep}")
    return 1 if res["broken"] else 0


if __name__ == "__main__":
    sys.exit(main())
