"""Writing the files the commands produce, and formatting numbers for generated pages.

One implementation for every command (``lp adjust``, ``montecarlo``, ``measure``, ``simulate``,
``calibrate``, ``reproduce``) and for library code that writes its own outputs (the experiments),
so that library code need not import the command line:

* :func:`write_output` writes one output file, or standard output for the path ``-``, and says on
  standard error which file it wrote;
* :func:`claim_stdout` checks that at most one option sends its output to standard output;
* :func:`safe_stem` and :class:`FileStems` make the file names built from user text (camera, part
  and edge names): one safe component of a path, unique within one output directory;
* :func:`roundoff` prints a number that is round-off (below a tested tolerance) as ``< bound``, so
  that pages regenerated on another machine do not differ in digits that mean nothing.
"""
from __future__ import annotations

import hashlib
import re
import sys
import tempfile
from pathlib import Path

from lp.errors import InputError

__all__ = ["STDOUT", "write_output", "claim_stdout", "note_written", "roundoff", "bound_str", "safe_stem",
           "FileStems", "MAX_STEM"]

#: the path that means "standard output"
STDOUT = "-"


def note_written(path, what: str, quiet: bool = False) -> None:
    """Print ``wrote PATH (WHAT)`` on standard error (one line; nothing when ``quiet``)."""
    if not quiet:
        print(f"wrote {path} ({what})", file=sys.stderr)


def write_output(path, writer, what: str, quiet: bool = False, suffix: str = ""):
    """Write one output with ``writer(pathlib.Path)`` and return the path written.

    ``path`` ``-`` (:data:`STDOUT`) sends the output to standard output instead: ``writer`` writes a
    temporary file (named with ``suffix``, e.g. ``".json"``, for writers that choose the format by
    it), whose content is copied to ``sys.stdout`` and flushed; the return value is then ``None``.
    Otherwise the parent folders are created, the file is written and ``wrote PATH (WHAT)`` is
    printed on standard error unless ``quiet``. ``what`` names the output in messages ("JSON report").
    An ``OSError`` becomes an :class:`lp.errors.InputError` ``PATH: cannot write the WHAT (reason)``.
    """
    if str(path) == STDOUT:
        with tempfile.TemporaryDirectory(prefix="lp-stdout-") as tmp:
            tmp_path = Path(tmp) / f"stdout{suffix}"
            try:
                writer(tmp_path)
                data = tmp_path.read_bytes()
            except OSError as exc:
                raise InputError(None, None, f"cannot write the {what} to standard output ({exc.strerror or exc})") from None
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:  # binary (STL, PNG): bytes to the underlying buffer
            sys.stdout.flush()
            sys.stdout.buffer.write(data)
            sys.stdout.buffer.flush()
        else:
            sys.stdout.write(text)
            sys.stdout.flush()
        return None
    out = Path(path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        writer(out)
    except OSError as exc:
        raise InputError(out, None, f"cannot write the {what} ({exc.strerror or exc})") from None
    note_written(out, what, quiet)
    return out


def claim_stdout(**options) -> bool:
    """Whether one of the output ``options`` (option name with dashes -> path or None, e.g.
    ``claim_stdout(**{"--json": args.json, "--html": args.html})``) is ``-`` (standard output).

    Raises :class:`lp.errors.InputError` naming the second option when two of them are ``-``: only one
    output can go to standard output.
    """
    taken = [k for k, v in options.items() if v is not None and str(v) == STDOUT]
    if len(taken) > 1:
        raise InputError(None, taken[1], f"'-' (standard output) is already taken by {taken[0]}: only one output "
                                         "can go to standard output")
    return bool(taken)


_UNSAFE = re.compile(r"[^A-Za-z0-9_.+-]+")

#: the longest stem :func:`safe_stem` returns (characters, all ASCII): with a suffix and a prefix such
#: as ``overlay_`` it stays far below the 255 bytes a file name may have
MAX_STEM = 100


def safe_stem(*labels, default: str = "set") -> str:
    """A file name stem (no suffix) made from user text, e.g. ``safe_stem("left", "cyl", "top:rim")``
    -> ``left_cyl_top.rim``.

    Each non-empty label is converted, then they are joined with ``_``: ``:`` -> ``.``, ``/`` -> ``__``,
    brackets dropped, every run of other characters outside ``A-Z a-z 0-9 _ . + -`` (path separators,
    control characters, blanks, non-ASCII) -> ``-``. Leading dots and dashes are stripped (no hidden
    file, no option-like name, never ``.`` or ``..``); an empty result is ``default``. A stem longer
    than :data:`MAX_STEM` is cut and ends in ``-`` and 8 hex digits of the SHA-1 of the labels. The
    result is one path component that stays in the directory it is joined to. Different labels can
    give the same stem (``a:b`` and ``a.b``): :class:`FileStems` makes them unique.
    """
    def one(p):
        p = str(p).replace(":", ".").replace("/", "__").replace("(", "").replace(")", "")
        return _UNSAFE.sub("-", p)
    s = "_".join(one(p) for p in labels if str(p) != "").lstrip(".-")
    if len(s) > MAX_STEM:
        digest = hashlib.sha1("\0".join(str(p) for p in labels).encode("utf-8", "surrogatepass")).hexdigest()[:8]
        s = s[:MAX_STEM - 9] + "-" + digest
    return s or default


class FileStems:
    """The stems of the files one command writes into one directory: :meth:`stem` gives
    :func:`safe_stem` of the labels, or, when that stem (compared without case, for case-insensitive
    file systems) is already given or in ``taken``, the stem with ``-2``, ``-3``... appended, so that
    two cameras ``a:b`` and ``a.b`` get ``a.b`` and ``a.b-2``. Deterministic: stems depend only on the
    order of the calls."""

    def __init__(self, taken=()):
        self._used = {str(t).casefold() for t in taken}

    def stem(self, *labels, default: str = "set") -> str:
        """A stem unique among those this object gave (see the class); it is then taken."""
        base = safe_stem(*labels, default=default)
        s, k = base, 1
        while s.casefold() in self._used:
            k += 1
            s = f"{base}-{k}"
        self._used.add(s.casefold())
        return s


def bound_str(bound: float) -> str:
    """A bound as a short power of ten or mantissa-exponent: 1e-09 -> ``1e-9``, 2.5e-07 -> ``2.5e-7``."""
    s = f"{float(bound):.1e}".replace(".0e", "e")
    return re.sub(r"e([+-])0*(\d)", lambda m: f"e{'' if m.group(1) == '+' else '-'}{m.group(2)}", s)


def roundoff(value: float, bound: float, spec: str = ".1e") -> str:
    """``value`` formatted with ``spec``, or ``< BOUND`` (see :func:`bound_str`) when ``|value| < bound``.

    For numbers whose size is round-off, e.g. the errors of a noise-free adjustment, which the tests
    hold below ``bound``: their digits change from machine to machine (4.5e-13 here, 2.3e-13 there),
    the bound does not. Values at or above the bound are printed as before.
    """
    v = float(value)
    if abs(v) < bound:
        return f"< {bound_str(bound)}"
    return format(v, spec)
