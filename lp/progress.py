"""Progress bars that appear only on a terminal.

Every long loop of ``lp`` (Monte-Carlo trials, simulated cameras, measuring rounds, the
reproductions) shows its progress through :func:`progress`. A tqdm bar redraws itself with carriage
returns; written into a log file or a pipe those frames are noise, so the bar is shown only when its
stream (standard error) is a terminal, and never when the caller disables it (``--quiet``).
"""
from __future__ import annotations

import sys

__all__ = ["progress", "NoProgress"]


class NoProgress:
    """The stand-in for a tqdm bar when none is shown: iterating it yields the items of ``iterable``
    unchanged, and the bar methods the toolkit uses (``update``, ``set_postfix``,
    ``set_description``, ``refresh``, ``close``, use as a context manager) do nothing."""

    def __init__(self, iterable=None, total=None):
        self.iterable = iterable
        self.total = total
        self.n = 0

    def __iter__(self):
        if self.iterable is None:
            return iter(())
        return iter(self.iterable)

    def __len__(self):
        if self.total is not None:
            return int(self.total)
        return len(self.iterable) if self.iterable is not None else 0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def update(self, n=1):
        """Count ``n`` more steps (nothing is drawn)."""
        self.n += n

    def set_postfix(self, *args, **kwargs):
        """Nothing (tqdm's bar shows the values after the counter)."""

    def set_description(self, *args, **kwargs):
        """Nothing (tqdm's bar shows it before the counter)."""

    def refresh(self, *args, **kwargs):
        """Nothing."""

    def close(self):
        """Nothing."""


def _is_terminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):  # no isatty, or a closed stream
        return False


def progress(iterable=None, total=None, desc: str | None = None, unit: str = "it", enabled: bool = True,
             leave: bool = True, stream=None):
    """A progress bar over ``iterable`` (or one counted by hand with ``update`` up to ``total``).

    Returns a ``tqdm`` bar writing to ``stream`` (default: ``sys.stderr`` at the time of the call)
    when ``enabled`` is true and that stream is a terminal (``isatty()``); otherwise a
    :class:`NoProgress` with the same interface, which writes nothing. ``desc``, ``unit`` and
    ``leave`` are tqdm's (label, unit of the counter, keep the finished bar on the screen).
    Iterating either object yields the items of ``iterable`` in order.
    """
    stream = sys.stderr if stream is None else stream
    if not enabled or not _is_terminal(stream):
        return NoProgress(iterable, total)
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc=desc, unit=unit, leave=leave, file=stream)
