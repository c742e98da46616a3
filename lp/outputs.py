"""Writing the files the commands produce, and formatting numbers for generated pages.

One implementation for every command (``lp adjust``, ``montecarlo``, ``measure``, ``simulate``,
``calibrate``, ``reproduce``) and for library code that writes its own outputs (the experiments),
so that library code need not import the command line:

* :func:`write_output` writes one output file, or standard output for the path ``-``, and says on
  standard error which file it wrote;
* :func:`claim_stdout` checks that at most one option sends its output to standard output;
* :func:`roundoff` prints a number that is round-off (below a tested tolerance) as ``< bound``, so
  that pages regenerated on another machine do not differ in digits that mean nothing.
"""
from __future__ import annotations

import re
import sys
import tempfile
from pathlib import Path

from lp.errors import InputError

__all__ = ["STDOUT", "write_output", "claim_stdout", "note_written", "roundoff", "bound_str"]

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
