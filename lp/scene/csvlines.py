"""Reading the text of a user's CSV file with one-line errors (file, problem), shared by the scene
loader and the calibration inputs."""
from __future__ import annotations

from pathlib import Path

from lp.errors import InputError


def csv_lines(path, columns, shown=None) -> list:
    """The non-empty, non-comment lines of a CSV file as (line number, text); ``shown`` is the name used
    in errors (default the path). Raises InputError for a missing, unreadable, non-UTF-8 or empty file."""
    path = Path(path)
    shown = path if shown is None else shown
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except FileNotFoundError:
        raise InputError(shown, None, "file not found") from None
    except IsADirectoryError:
        raise InputError(shown, None, "is a directory, not a CSV file") from None
    except OSError as exc:
        raise InputError(shown, None, f"cannot read the file ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise InputError(shown, None, f"not UTF-8 text (byte {exc.start})") from None
    lines = [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InputError(shown, None, f"empty file; expected a header line {','.join(columns)}")
    return lines
