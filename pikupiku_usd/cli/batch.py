"""``pikupiku-usd batch INPUT... --out-dir DIR --map MAP``: detail many shots, locally or on a Dask cluster."""

from __future__ import annotations

import argparse
import signal
import sys
import warnings
from pathlib import Path

from ..errors import OutputError, PikupikuWarning
from ._common import PROG, Progress, add_detail_options, add_review_options, error_line, positive_int, review_request, run_options

NAME = "batch"
HELP = "detail many animation files (folders, patterns, @list.txt) on all cores or a Dask cluster"
DESCRIPTION = (
    "Detail every input as 'pikupiku-usd IN OUT' would (same bytes), many at once. A failing shot is "
    "reported and the others go on; exit status 1 if any failed. Each output is written atomically: "
    "Ctrl-C drops the shots not started and leaves no partial file."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.allow_abbrev = False  # every option spelled out, so the shots record exactly the detail options typed
    parser.add_argument(
        "inputs", nargs="+", metavar="INPUT",
        help="animation file, folder (searched recursively), glob pattern, or @list.txt (one of those a line)",
    )
    parser.add_argument(
        "--out-dir", required=True, type=Path, metavar="DIR",
        help="outputs keep each input's path relative to the inputs' common folder, under DIR (created if missing)",
    )
    parser.add_argument("--suffix", default="", metavar="TEXT", help="added to each output's name before the extension (e.g. _detailed)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--jobs", "-j", type=positive_int, metavar="N", help="shots at once on this machine (default: one per CPU core)")
    where.add_argument(
        "--scheduler", metavar="ADDRESS",
        help="send the shots to a running Dask cluster (tcp://HOST:8786); needs the dask extra and a shared file system",
    )
    parser.add_argument(
        "--skip-existing", action="store_true",
        help="leave shots whose output records the same input, map, references, options and tool version",
    )
    parser.add_argument("--report", metavar="FILE.json", help="write every shot's status, error, frames and time as JSON")
    add_review_options(parser)
    own = set(parser._actions)
    add_detail_options(parser)
    # option string -> (a detail option?, values it takes), to find the detail options in argv
    options = {s: (a not in own, 0 if a.nargs == 0 else 1) for a in parser._actions for s in a.option_strings}
    parser.set_defaults(option_table=options)


#: detail options whose value is a file: absolute for Dask workers, which do not share the working folder
_PATH_OPTIONS = ("--map", "--reference")


def detail_arguments(options: dict[str, tuple[bool, int]], argv: list[str], *, absolute: bool = False) -> list[str]:
    """The detail options as typed in ``argv``: what each shot records after ``IN OUT``.

    That is the command line of the single-file command that writes the same shot,
    so its output and the batch's have the same bytes. ``options`` maps each option
    string to (whether it is a detail option, how many values it takes). With
    ``absolute`` the files ``--map`` and ``--reference`` name are made absolute, as
    the batch makes them for Dask.
    """
    kept: list[str] = []
    tokens = argv[1:] if argv[:1] == [NAME] else argv
    i = 0
    while i < len(tokens):
        name, eq, _ = tokens[i].partition("=")
        if tokens[i] == "--":
            break
        if name in options:
            is_detail, values = options[name]
            n = 1 + (0 if eq else values)
            if is_detail:
                given = tokens[i : i + n]
                if absolute and name in _PATH_OPTIONS:
                    value = Path(given[0].partition("=")[2] if eq else given[1]).absolute()
                    given = [f"{name}={value}"] if eq else [name, str(value)]
                kept.extend(given)
            i += n
        else:
            i += 1  # an INPUT
    return kept


class _Shots:
    """Prints each failure as it comes, the project warnings once each, and counts the shots."""

    def __init__(self, progress: Progress) -> None:
        self.progress = progress
        self.finished = 0
        self.seen: set[str] = set()

    def _print(self, line: str) -> None:
        if self.progress.bar is not None:
            self.progress.bar.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr)

    def __call__(self, result) -> None:
        self.finished += 1
        for message in result.warnings:
            if message not in self.seen:  # a map warning every shot repeats is shown once
                self.seen.add(message)
                warnings.warn(f"{result.input}: {message}", PikupikuWarning, stacklevel=1)
        if result.error is not None:
            self._print(error_line(result.error_line()))


def run(args: argparse.Namespace, argv: list[str]) -> int:
    from ..mapping import load_map
    from ..pipeline import detail_batch

    if args.report and Path(args.report).suffix.lower() != ".json":
        raise OutputError(f"{args.report}: --report writes JSON; give a file name ending in .json")
    review = review_request(args)
    facs_map = load_map(args.map)
    progress = Progress(enabled=not args.quiet, desc="shots", unit="shot")
    shots = _Shots(progress)
    try:
        summary = detail_batch(
            args.inputs, args.out_dir, facs_map, run_options(args),
            suffix=args.suffix, jobs=args.jobs, scheduler=args.scheduler, skip_existing=args.skip_existing,
            arguments=detail_arguments(args.option_table, argv, absolute=bool(args.scheduler)),
            progress=progress, on_result=shots, review=review,
        )
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM / SIGHUP (Interrupted)
        progress.close()
        print(
            f"{PROG}: interrupted by {getattr(exc, 'name', 'SIGINT')} after {shots.finished} shot(s); the "
            f"outputs written are kept, the shots not started were dropped, no partial file is left",
            file=sys.stderr,
        )
        return 128 + getattr(exc, "signum", signal.SIGINT)
    finally:
        progress.close()
    if not args.quiet:
        print(summary.text(), file=sys.stderr)
    if args.report:  # a report that cannot be written is the run's last line
        from ..results import write_json

        write_json(args.report, summary.as_dict())
    failed = summary.count("failed")
    if failed:
        print(
            error_line(f"{failed} of {len(summary.results)} shot(s) failed ({summary.count('done')} done, "
                       f"{summary.count('skipped')} skipped); see the lines above"),
            file=sys.stderr,
        )
        return 1
    return 0
