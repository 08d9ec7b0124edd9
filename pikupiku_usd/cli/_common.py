"""What the subcommands share: argument types, the detail options, warnings and progress on stderr."""

from __future__ import annotations

import argparse
import contextlib
import sys
import warnings
from pathlib import Path
from typing import Iterator

from .. import options as opts
from ..errors import one_line

PROG = "pikupiku-usd"


def error_line(message: object) -> str:
    """``pikupiku-usd: error: MESSAGE`` as the one line, of bounded length, the command prints."""
    return one_line(f"{PROG}: error: {message}")


def checked(parse, ok, expected: str):
    """An argparse ``type=`` that parses with ``parse`` and accepts values where ``ok`` holds."""

    def convert(text: str):
        try:
            value = parse(text)
        except ValueError:
            value = None
        if value is None or value != value or not ok(value):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
        return value

    convert.__name__ = expected  # argparse names the type in its messages
    return convert


class UsageError(Exception):
    """A combination of options argparse cannot check alone: exit 2 with the command's usage line."""


odd_window = checked(int, lambda v: v >= 3 and v % 2 == 1, "an odd whole number >= 3")
unit_interval = checked(float, lambda v: 0.0 <= v <= 1.0, "a number from 0 to 1")
positive_float = checked(float, lambda v: 0.0 < v < float("inf"), "a positive number")
positive_int = checked(int, lambda v: v >= 1, "a whole number >= 1")
whole_number = checked(int, lambda v: v >= 0, "a whole number >= 0")
non_negative_float = checked(float, lambda v: 0.0 <= v < float("inf"), "a number >= 0")
positive_or_off = checked(
    lambda text: opts.OFF if text.strip().lower() == opts.OFF else float(text),
    lambda v: v == opts.OFF or 0.0 < v < float("inf"),
    f"a positive number or '{opts.OFF}'",
)
unit_or_off = checked(
    lambda text: opts.OFF if text.strip().lower() == opts.OFF else float(text),
    lambda v: v == opts.OFF or 0.0 < v <= 1.0,
    f"a number above 0 and at most 1, or '{opts.OFF}'",
)

#: How the CLI spells and checks each sampler option; names, defaults and help come
#: from :class:`pikupiku_usd.options.SamplerOptions`.
_SAMPLER_FLAGS = {
    "window": dict(type=odd_window, metavar="N"),
    "alpha": dict(type=unit_interval, metavar="A"),
    "sigma": dict(type=positive_float, metavar="S"),
    "k": dict(type=positive_int, metavar="K"),
    "mode": dict(choices=opts.MODES),
    "guard": dict(type=whole_number, metavar="G"),
    "range": dict(choices=opts.RANGES),
    "band": dict(type=positive_float, metavar="B"),
    "lively": dict(type=int, choices=opts.LIVELY_VERSIONS),
    "couple_tolerance": dict(type=non_negative_float, metavar="T"),
    "strength": dict(type=unit_interval, metavar="X"),
    "coverage": dict(choices=opts.COVERAGES),
    "max_trace": dict(type=positive_or_off, metavar="E"),
    "max_loops": dict(type=unit_or_off, metavar="P"),
    "couple": dict(choices=opts.COUPLINGS),
    "fallback": dict(choices=opts.FALLBACKS),
}


def _default_text(name: str) -> str:
    default = opts.DEFAULTS[name]
    return "" if default is None else f"; package default {default}"


def add_detail_options(parser: argparse.ArgumentParser) -> None:
    """Every option of the detail job but its files: the map, references, sampler options, outputs' extras."""
    parser.add_argument("--map", required=True, metavar="MAP", help="the blendshape -> action unit table (YAML)")
    parser.add_argument(
        "--reference", action="append", default=[], metavar="FILE",
        help="reference motion file (OpenFace CSV, Live Link Face CSV, MediaPipe .npy, USD, glTF); adds to the map's references; repeatable",
    )
    group = parser.add_argument_group(
        "sampler options", "override the map's defaults: (a channel's own entry in the map still wins)"
    )
    for name in opts.OPTION_NAMES:
        group.add_argument(
            f"--{name.replace('_', '-')}", dest=name, default=None, **_SAMPLER_FLAGS[name],
            help=f"{opts.HELP[name]}{_default_text(name)}",
        )
    group.add_argument(
        "--seed", type=whole_number, default=opts.DEFAULT_SEED, metavar="S",
        help=f"base seed for k > 1; each channel's seed is derived from it and the channel's name (default {opts.DEFAULT_SEED})",
    )
    parser.add_argument("--fps", type=positive_float, metavar="F", help="frame rate to sample the animation at (default: from the file)")
    parser.add_argument("--flatten", action="store_true", help="USD: write one self-contained stage instead of a layer over the input")
    parser.add_argument(
        "--variant", action="store_true",
        help="USD: add a variant set 'pikupiku' (blocked | detailed, detailed selected) to flip between the input and the result in one file",
    )
    parser.add_argument("--allow-missing-reference", action="store_true", help="leave mapped channels without reference data untouched instead of failing")
    parser.add_argument(
        "--allow-external-uris", action="store_true",
        help="glTF: read buffers and images outside the input's folder (refused by default)",
    )
    parser.add_argument("--workers", type=positive_int, metavar="N", help="threads for sampling (default: all cores)")
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress bar, warnings or summary")


def add_review_options(parser) -> None:
    """``--review REVIEW_DIR`` and ``--review-previews``, as the single-file command and the batch take them."""
    parser.add_argument(
        "--review", type=Path, metavar="REVIEW_DIR",
        help="write a review page, REVIEW_DIR/index.html, with its images beside it (created if missing): each shot's "
             "status or error, quality figures against the README's targets, channels left as blocked and plot; "
             "it opens from file:// with no network",
    )
    parser.add_argument(
        "--review-previews", action="store_true",
        help="the review page shows each animation's preview GIF too (a preview per shot: slower)",
    )


def review_request(args: argparse.Namespace):
    """The :class:`pikupiku_usd.pipeline.Review` the review options ask for, or None."""
    from ..pipeline import Review

    if args.review is None:
        if args.review_previews:
            raise UsageError("--review-previews adds the previews to the review page: give --review REVIEW_DIR too")
        return None
    return Review(folder=args.review, previews=args.review_previews)


def sampler_overrides(args: argparse.Namespace) -> dict:
    """The per-channel options given on the command line (those left out are not overrides)."""
    return {name: getattr(args, name) for name in opts.OPTION_NAMES if getattr(args, name, None) is not None}


def run_options(args: argparse.Namespace, **extra):
    """The :class:`pikupiku_usd.pipeline.RunOptions` the detail options describe."""
    from ..pipeline import RunOptions

    return RunOptions(
        sampler=sampler_overrides(args),
        seed=args.seed,
        fps=args.fps,
        flatten=args.flatten,
        variant=args.variant,
        allow_missing_reference=args.allow_missing_reference,
        allow_external_uris=args.allow_external_uris,
        references=tuple(Path(p) for p in args.reference),
        workers=args.workers,
        **extra,
    )


@contextlib.contextmanager
def warnings_to_stderr(quiet: bool) -> Iterator[None]:
    """Show the project's warnings as one ``pikupiku-usd: warning:`` line each (or not at all)."""
    from ..errors import PikupikuWarning

    with warnings.catch_warnings():
        if quiet:
            warnings.simplefilter("ignore", PikupikuWarning)
        else:
            warnings.simplefilter("default", PikupikuWarning)
            original = warnings.showwarning

            def show(message, category, filename, lineno, file=None, line=None):
                if issubclass(category, PikupikuWarning):
                    print(f"{PROG}: warning: {message}", file=sys.stderr)
                else:
                    original(message, category, filename, lineno, file, line)

            warnings.showwarning = show
        yield


class Progress:
    """A tqdm bar on stderr, created on the first report; hidden when stderr is not a terminal."""

    def __init__(self, enabled: bool, *, desc: str = "detailing", unit: str = "channel") -> None:
        self.enabled = enabled and sys.stderr.isatty()
        self.desc = desc
        self.unit = unit
        self.bar = None

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=self.desc, unit=self.unit, file=sys.stderr, leave=False)
        if total != self.bar.total:  # a second pass (the built-in take) adds channels
            self.bar.total = total
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def announce_compile(quiet: bool) -> None:
    """Say once, before a run, that the sampler is being compiled (numba's engine, its first run).

    The C engine (built by ``pip install``) has nothing to compile: nothing is said.
    """
    if quiet:
        return
    from ..sampler import kernels_cached

    if not kernels_cached():
        print(
            f"{PROG}: compiling the sampler with numba (no C extension was built at install, or "
            "PIKUPIKU_SAMPLER_ENGINE=numba): this first run takes a minute or two more; later runs load it "
            "from numba's cache",
            file=sys.stderr,
        )
