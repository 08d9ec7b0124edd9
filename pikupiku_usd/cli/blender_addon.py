"""``pikupiku-usd blender-addon OUT.zip``: write the Blender extension that drives this command."""

from __future__ import annotations

import argparse
import sys

from ._common import PROG

NAME = "blender-addon"
HELP = "write the Blender extension (.zip) that details shape-key actions with this command"
DESCRIPTION = (
    "Write the Piku Piku Blender extension (4.2+ format, id pikupiku_usd) of this package; install it with Edit > Preferences > "
    "Get Extensions > Install from Disk. Its 'Detail with Piku Piku' (Shape Keys panel, Dope Sheet > Key) runs this command."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("output", metavar="OUT.zip", help="the extension file to write")
    parser.add_argument("--quiet", "-q", action="store_true", help="no closing line")


def run(args: argparse.Namespace, argv: list[str]) -> int:
    from ..blender_extension import write_extension

    size = write_extension(args.output)
    if not args.quiet:
        print(
            f"wrote {args.output} ({size / 1024:.1f} KB): in Blender, Edit > Preferences > Get Extensions > "
            "Install from Disk; the add-on's preference Executable names this pikupiku-usd if it is not on PATH",
            file=sys.stderr,
        )
    return 0
