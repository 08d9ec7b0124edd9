"""``pikupiku-usd [detail] IN OUT --map MAP``: detail one animation file (the default command)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._common import (
    Progress, UsageError, add_detail_options, add_review_options, announce_compile, positive_int, review_request, run_options,
)

NAME = "detail"
HELP = "detail one animation file (the default: 'pikupiku-usd IN OUT --map MAP')"
DESCRIPTION = (
    "Add real facial micro-motion to blocked blendshape animation. Reads USD SkelAnimation "
    "or glTF morph-target weights, details every channel the map table assigns to a FACS "
    "action unit against recorded reference motion, and writes a NEW file (the input is never changed)."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="IN", help="input animation (.usda .usdc .usd .usdz .gltf .glb)")
    parser.add_argument("output", metavar="OUT", help="new output file of the same family (USD or glTF)")
    add_detail_options(parser)
    extras = parser.add_argument_group("also written by the run (all or nothing, with OUT)")
    extras.add_argument("--plot", metavar="FILE.png", help="a figure of blocked vs detailed curves")
    extras.add_argument("--plot-channels", metavar="NAMES", help="comma-separated channels to plot (default: the most changed)")
    extras.add_argument("--plot-max", type=positive_int, default=12, metavar="N", help="at most N panels in the plot (default 12)")
    extras.add_argument("--report", metavar="FILE.json", help="per channel: effective options, range scale and quality metrics")
    extras.add_argument(
        "--preview", metavar="OUT.gif",
        help="blocked | detailed face preview (.gif, or .mp4 with the [video] extra); one file per animation, OUT_NAME.gif",
    )
    add_review_options(extras)


def run(args: argparse.Namespace, argv: list[str]) -> int:
    from .. import formats
    from ..mapping import load_map
    from ..pipeline import Extras, detail_file

    if args.variant and formats.ADAPTERS.get(Path(args.output).suffix.lower(), ("USD",))[0] != "USD":
        raise UsageError(f"--variant is for USD outputs (a USD variant set); {args.output} is glTF: write a .usda or .usdc, or leave out --variant")
    plot_channels = [c.strip() for c in args.plot_channels.split(",") if c.strip()] if args.plot_channels else None
    extras = Extras(
        plot=Path(args.plot) if args.plot else None,
        plot_channels=tuple(plot_channels) if plot_channels else None,
        plot_max=args.plot_max,
        report=Path(args.report) if args.report else None,
        preview=Path(args.preview) if args.preview else None,
        review=review_request(args),
    )
    facs_map = load_map(args.map)
    announce_compile(args.quiet)
    progress = Progress(enabled=not args.quiet)
    try:
        summary = detail_file(
            args.input, args.output, facs_map, run_options(args), progress=progress, argv=argv, extras=extras
        )
    finally:
        progress.close()
    if not args.quiet:
        print(summary.text(), file=sys.stderr)
    return 0
