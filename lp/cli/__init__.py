"""The ``lp`` command line: every command of the toolkit, and nothing the library imports.

Each command is a module of this package named in :data:`COMMANDS` (in ``lp --help`` order), with
the same contract:

- ``HELP`` (the one-line help of ``lp --help``), ``DESCRIPTION`` and ``EPILOG`` (``None``: none) of
  its ``lp COMMAND --help``, shown with their line breaks unless the module sets ``FORMATTER`` (an
  argparse formatter class) to reflow them;
- ``add_arguments(parser)``: its options on its argparse sub-parser;
- ``run(args) -> int``: the command for the parsed ``args``, returning its exit code.

:func:`main` builds the parser of the chosen command alone (:func:`build_parser` with ``only``): only
that command's module is imported; ``lp --help`` (no command) imports every command module for its
``HELP`` line. The command modules import the heavy modules (solver, CAD, images) inside ``run``
(and what only their options need inside ``add_arguments``), so ``lp --help`` and
``lp COMMAND --help`` stay fast. :func:`main` dispatches and turns every
:class:`lp.errors.LpError` into one line ``lp: error: <message>`` on stderr with exit code 2.

Exit codes (:data:`lp.errors.EXIT_OK`, :data:`lp.errors.EXIT_NOT_CONVERGED`,
:data:`lp.errors.EXIT_ERROR`, :data:`lp.errors.EXIT_NOT_TRUSTWORTHY`): 0 success; 1 the adjustment ran
but did not converge (the report is still printed and written); 2 bad input or an ill-posed problem
(usage errors too, as argparse does); 3 (``lp adjust``, ``lp measure``) the adjustment converged but
its report carries warnings (a false minimum, a weakly determined parameter: lp.diagnostics), each
also on stderr as ``lp: warning: ...``.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from lp.errors import EXIT_ERROR, InputError, LpError, one_line

__all__ = ["main", "build_parser", "chosen_command", "error_message", "printable", "COMMANDS", "PROG"]

PROG = "lp"

#: the commands, in ``lp --help`` order: ``lp NAME`` is the module ``lp.cli.NAME``
COMMANDS = ("adjust", "batch", "montecarlo", "calibrate", "reproduce", "simulate", "measure", "sweep", "recognize", "vss")

DESCRIPTION = """\
Photogrammetric least-squares adjustment of parts made of lines, circles and points seen in
calibrated (or self-calibrated) cameras. A scene file (TOML or YAML, see docs/scene-format.md)
describes cameras, curves, observations (CSV files or simulated) and options.
"""

EPILOG = """\
exit codes:
  0  success
  1  the adjustment did not converge (report still printed / written)
  2  bad input (file, key and problem named), an ill-posed problem (too few observations,
     points behind a camera, undetermined parameters) or a usage error

Run 'lp COMMAND --help' for the options of a command.
"""


def error_message(exc: BaseException, scene_path=None) -> str:
    """The one-line message printed for an error: ``str(exc)`` on one line (the exception's type name
    when empty); an :class:`lp.errors.InputError` already names its file, any other error gets
    ``scene_path: `` in front when ``scene_path`` is given."""
    msg = one_line(str(exc)) or type(exc).__name__
    if scene_path is not None and not isinstance(exc, InputError):
        msg = f"{scene_path}: {msg}"
    return printable(msg)


def printable(text: str) -> str:
    """``text`` with every character that is not printable (control characters such as a carriage
    return, line and paragraph separators, tabs) written as its Python escape (``\\r``, ``\\x01``):
    a message quoting a user's value stays one line on a terminal and for ``splitlines``."""
    return "".join(c if c == " " or c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)


class _VersionAction(argparse.Action):
    """``--version``: the distribution's version, looked up (importlib.metadata) only when asked for."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings=option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"{parser.prog} {_version()}")
        parser.exit()


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("lp-photogrammetry")
    except Exception:  # not installed as a distribution
        return "unknown"


def chosen_command(argv) -> str | None:
    """The command named by the arguments ``argv`` (without the program name): the first argument
    when it is one of :data:`COMMANDS` (the top-level parser has no option taking a value, so a
    command comes first or after ``-h``/``--version``), else None."""
    for arg in argv:
        if not arg.startswith("-"):
            return arg if arg in COMMANDS else None
    return None


def build_parser(only: str | None = None, options: bool = True) -> argparse.ArgumentParser:
    """The argument parser of ``lp`` with a sub-parser for every command of :data:`COMMANDS`, whose
    ``func`` default is that command's ``run``; with ``only`` (a name of :data:`COMMANDS`) the
    sub-parser of that command alone, so that only its module is imported. ``options=False`` leaves
    out the commands' own options (their ``add_arguments``): enough for ``lp --help``, ``lp
    --version`` and a command name that is not one. Raises ValueError for an ``only`` that is not a
    command."""
    if only is not None and only not in COMMANDS:
        raise ValueError(f"no command {only!r}; the commands are {', '.join(COMMANDS)}")
    parser = argparse.ArgumentParser(prog=PROG, description=DESCRIPTION, epilog=EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action=_VersionAction, help="show program's version number and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for name in COMMANDS if only is None else (only,):
        mod = importlib.import_module(f"{__name__}.{name}")
        p = sub.add_parser(name, help=mod.HELP, description=mod.DESCRIPTION, epilog=mod.EPILOG,
                           formatter_class=getattr(mod, "FORMATTER", argparse.RawDescriptionHelpFormatter))
        if options:
            mod.add_arguments(p)
        p.set_defaults(func=mod.run)
    return parser


def main(argv=None) -> int:
    """Run the command line (``argv`` without the program name; default ``sys.argv[1:]``).

    Returns the exit code when called as a function; ``sys.exit`` is done by the console script and
    by ``python -m lp.cli``. Errors of the toolkit (:class:`lp.errors.LpError`) and a missing or
    unreadable scene file print ``lp: error: <message>`` (one line) and give 2; no command prints
    the help on stderr and gives 2; an interrupt (Ctrl-C) prints ``lp: interrupted`` and gives 130.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    command = chosen_command(argv)
    parser = build_parser(command, options=command is not None)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return EXIT_ERROR
    scene_path = getattr(args, "scene", None)
    try:
        return args.func(args)
    except LpError as exc:
        print(f"{PROG}: error: {error_message(exc, scene_path)}", file=sys.stderr)
        return exc.exit_code
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        name = exc.filename if exc.filename is not None else scene_path
        print(f"{PROG}: error: {printable(one_line(f'{name}: {exc.strerror or exc}'))}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
