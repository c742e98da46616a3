"""Exceptions of the toolkit.

Every error a user can cause by bad input is an :class:`LpError`; the CLI prints its one-line
message and exits with code 2. Anything else is a bug and keeps its traceback.
"""
from __future__ import annotations

import re

__all__ = [
    "LpError", "InputError", "ProblemError", "UndeterminedError", "DivergedError", "one_line",
    "EXIT_OK", "EXIT_NOT_CONVERGED", "EXIT_ERROR", "EXIT_NOT_TRUSTWORTHY",
]

#: exit codes of the ``lp`` commands (lp.cli): success; the adjustment ran but did not converge (the
#: report is still printed and written); bad input or an ill-posed problem (an :class:`LpError`) or
#: a usage error, as argparse gives; the adjustment converged but the result is not to be trusted
#: (:func:`lp.diagnostics.diagnose`: a false minimum, a weakly determined parameter; in lp measure also
#: an image that holds no edge of the part), each reason also written to stderr as ``lp: warning: ...``
#: (the report is still printed and written).
EXIT_OK = 0
EXIT_NOT_CONVERGED = 1
EXIT_ERROR = 2
EXIT_NOT_TRUSTWORTHY = 3


class LpError(Exception):
    """Base class of the errors the CLI reports in one line, with exit code ``exit_code`` (2)."""

    #: the exit code of the ``lp`` command that stops with this error.
    exit_code = EXIT_ERROR


class InputError(LpError):
    """Bad user input: names the file, the key and the problem; the CLI prints str(e) and exits 2."""

    def __init__(self, path, key, problem):
        self.path = str(path) if path is not None else None
        self.key, self.problem = key, problem
        where = self.path or "<input>"
        super().__init__(f"{where}: {key}: {problem}" if key else f"{where}: {problem}")


class ProblemError(LpError):
    """The adjustment problem is ill-posed as stated (too few observations, a point behind a camera...)."""


class UndeterminedError(ProblemError):
    """Some parameters cannot be determined from the observations (rank or datum defect).

    ``sentences`` holds one plain-language sentence per null-space direction, e.g.
    "the X0 of camera 'left' is not determined by these observations"; ``components`` the
    ``(variable, component name)`` that leads each direction (empty when not known).
    """

    def __init__(self, sentences, components=()):
        self.sentences = list(sentences)
        self.components = list(components)
        super().__init__("undetermined parameters: " + "; ".join(self.sentences))


class DivergedError(ProblemError):
    """The adjustment diverged: the iterations reached values at which the normal equations are not
    finite or cannot be decomposed. Not bad input as such (the start was valid), so the CLI exits
    with :data:`EXIT_NOT_CONVERGED` (1), like a run that did not converge; the message starts with
    "the adjustment diverged: "."""

    exit_code = EXIT_NOT_CONVERGED

    def __init__(self, problem):
        super().__init__(f"the adjustment diverged: {problem}")


def one_line(text) -> str:
    """``str(text)`` on one line: every line break with the blanks around it becomes one space,
    and the ends are stripped (for error messages printed on one line)."""
    return re.sub(r"\s*\n\s*", " ", str(text)).strip()
