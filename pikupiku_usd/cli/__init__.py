"""The ``pikupiku-usd`` command line: a thin layer over :mod:`pikupiku_usd.pipeline`.

Subcommands, one module each with ``NAME``, ``HELP``, ``DESCRIPTION``,
``add_arguments(parser)`` and ``run(args, argv) -> int``:
``detail`` (the default: ``pikupiku-usd IN OUT --map MAP``), ``inspect``, ``preview``, ``batch``,
``blender-addon``.
Exit status: 0 success, 1 bad input (one line ``pikupiku-usd: error: ...``), 2 bad usage,
128 + n when stopped by signal n (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP), with nothing written.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from typing import Sequence

from .. import __version__, _signals
from ..errors import PikupikuError
from . import batch, blender_addon, detail, inspect, preview
from ._common import PROG, UsageError, error_line, warnings_to_stderr

#: The subcommands, in the order ``--help`` lists them; the first is the default.
COMMANDS = (detail, inspect, preview, batch, blender_addon)
DEFAULT_COMMAND = "detail"


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    """The top-level parser and each subcommand's parser, by name."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        usage=f"{PROG} [COMMAND] ...   (without COMMAND: {PROG} IN OUT --map MAP [options])",
        description=(
            "Add real facial micro-motion (piku piku) to blocked blendshape animation in USD and glTF files. "
            f"Without a command, the arguments are those of '{PROG} detail'."
        ),
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    subparsers = parser.add_subparsers(title="commands", dest="command", metavar="COMMAND")
    parsers = {}
    for command in COMMANDS:
        sub = subparsers.add_parser(
            command.NAME, prog=f"{PROG} {command.NAME}", help=command.HELP, description=command.DESCRIPTION
        )
        command.add_arguments(sub)
        sub.set_defaults(run=command.run)
        parsers[command.NAME] = sub
    return parser, parsers


def _with_command(argv: list[str], commands) -> list[str]:
    """``argv`` with the default command put first when it names none."""
    if argv and (argv[0] in commands or argv[0] in ("-h", "--help", "--version")):
        return argv
    return [DEFAULT_COMMAND, *argv]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status."""
    _signals.install()  # SIGTERM and SIGHUP stop a run as Ctrl-C does, cleaning up
    try:
        return _main(list(sys.argv[1:] if argv is None else argv))
    except KeyboardInterrupt as exc:  # Interrupted (SIGINT, SIGTERM, SIGHUP) or a plain Ctrl-C
        return _interrupted(exc)
    except Exception as exc:  # a signal that landed where Python wraps what is raised
        stop = _signals.interruption(exc)
        if stop is None:
            raise
        return _interrupted(stop)


def _interrupted(exc: KeyboardInterrupt) -> int:
    print(f"{PROG}: interrupted by {getattr(exc, 'name', 'SIGINT')}; nothing written", file=sys.stderr)
    return 128 + getattr(exc, "signum", signal.SIGINT)


def _main(argv: list[str]) -> int:
    parser, parsers = build_parser()
    try:
        args = parser.parse_args(_with_command(argv, parsers))
    except SystemExit as exc:  # argparse: 2 for bad usage, 0 for --help/--version
        return int(exc.code or 0)
    try:
        with warnings_to_stderr(args.quiet):
            return args.run(args, argv)
    except UsageError as exc:
        try:
            parsers[args.command].error(str(exc))  # the usage line and the message, as argparse does
        except SystemExit as exit_:
            return int(exit_.code or 2)
    except PikupikuError as exc:
        print(error_line(exc), file=sys.stderr)
        return 1
    except BrokenPipeError:
        # stdout's reader went away (``inspect ... | head``): stop quietly, as SIGPIPE would.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
