"""Reading the text of a user's CSV file with one-line errors (file, problem), shared by the scene
loader and the calibration inputs."""
from __future__ import annotations

import os
import stat
from pathlib import Path

from lp.errors import InputError

__all__ = ["MAX_CSV_BYTES", "regular_file", "csv_lines"]

#: the largest CSV file read (bytes).
MAX_CSV_BYTES = 1 << 30


def regular_file(path: Path, shown=None, what: str = "file", max_bytes: int | None = None) -> None:
    """Check, without opening it, that ``path`` is an existing regular file (not a directory, FIFO or
    device: reading those blocks or never ends) of at most ``max_bytes``; else raise InputError naming
    ``shown`` (default the path). ``what`` names the expected file in the message."""
    shown = path if shown is None else shown
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise InputError(shown, None, "file not found") from None
    except OSError as exc:
        raise InputError(shown, None, f"cannot read the file ({exc.strerror or exc})") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(shown, None, f"is a directory, not a {what}")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(shown, None, f"is not a regular file (a pipe or a device?); expected a {what}")
    if max_bytes is not None and st.st_size > max_bytes:
        raise InputError(shown, None, f"is too large ({st.st_size} bytes; at most {max_bytes} are read)")


def csv_lines(path, columns, shown=None) -> list:
    """The non-empty, non-comment lines of a CSV file as (line number, text); ``shown`` is the name used
    in errors (default the path). Raises InputError for a missing, unreadable, non-UTF-8 or empty file,
    and for one that is not a regular file or larger than :data:`MAX_CSV_BYTES` (:func:`regular_file`)."""
    path = Path(path)
    shown = path if shown is None else shown
    regular_file(path, shown, "CSV file", MAX_CSV_BYTES)
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except FileNotFoundError:
        raise InputError(shown, None, "file not found") from None
    except OSError as exc:
        raise InputError(shown, None, f"cannot read the file ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise InputError(shown, None, f"not UTF-8 text (byte {exc.start})") from None
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InputError(shown, None, f"empty file; expected a header line {','.join(columns)}")
    return lines
