"""One shot: read an animation file, detail its mapped channels, write the new file."""

from __future__ import annotations

import contextlib
import os
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, Sequence

from .. import formats, quality
from .._atomic import check_output_path, output_transaction
from ..errors import OutputError
from ..mapping import FacsMap
from ..model import short_name
from ..reference.library import ReferenceLibrary
from ..results import ChannelResult, RunSummary, report, write_json
from .channels import ProgressCallback, detail_animations
from .provenance import provenance
from .run_options import Extras, Review, RunOptions


def run_record(facs_map: FacsMap, options: RunOptions) -> dict[str, Any]:
    """The run-wide options, as the provenance records them (all that changes the output but the files)."""
    return {
        "seed": options.seed,
        "fps": options.fps,
        "flatten": options.flatten,
        "variant": options.variant,
        "allow_missing_reference": options.allow_missing_reference,
        "allow_external_uris": options.allow_external_uris,
        "command_line": dict(options.sampler),
        "map_defaults": dict(facs_map.defaults),
    }


def detail_file(
    input_path: str | os.PathLike,
    output_path: str | os.PathLike,
    facs_map: FacsMap,
    options: RunOptions = RunOptions(),
    *,
    progress: ProgressCallback | None = None,
    argv: Sequence[str] | None = None,
    extras: Extras = Extras(),
    library: ReferenceLibrary | None = None,
) -> RunSummary:
    """Read ``input_path``, detail its mapped channels, write the new file ``output_path``.

    Parameters
    ----------
    input_path, output_path : path-like
        Animation files of one family (USD or glTF), chosen by extension.
    facs_map : FacsMap
        The loaded map table (:func:`pikupiku_usd.mapping.load_map`).
    options : RunOptions
    progress : callable(done, total), optional
        Called after each channel is detailed.
    argv : sequence of str, optional
        The command line, recorded in the output's provenance.
    extras : Extras, optional
        A plot and a report to write with the output: all the files or none.
    library : ReferenceLibrary, optional
        ``ReferenceLibrary.for_run(facs_map, options.references)``, loaded already.

    Returns
    -------
    RunSummary

    Raises
    ------
    PikupikuError
        On any bad input; nothing is written then.
    """
    started = time.perf_counter()
    input_path, output_path = Path(input_path), Path(output_path)
    formats.check_families(input_path, output_path)
    if options.variant:
        formats.check_variant(output_path)
    for path in (output_path, *extras.paths()):
        check_output_path(input_path, path)
    _check_extras(extras, output_path)
    animations = formats.read(input_path, fps=options.fps, allow_external_uris=options.allow_external_uris)
    done = detail_animations(animations, facs_map, options, progress=progress, library=library)
    record = provenance(
        input_path=input_path,
        facs_map=facs_map,
        reference_paths=done.references,
        run=run_record(facs_map, options),
        results=done.results,
        untouched=done.untouched,
        argv=argv,
    )
    summary = RunSummary(
        input=input_path,
        output=output_path,
        animations=tuple(a.name for a in animations),
        results=done.results,
        untouched=done.untouched,
        frames=sum(a.frame_count for a in animations),
        references=done.references,
        quality=quality.summarize([(f"{short_name(r.animation)}:{r.channel}", r.quality) for r in done.results]),
        twins=done.twins,
        twins_summary=quality.summarize_twins([t.quality for t in done.twins]),
    )
    review = extras.review
    row = None
    if review is not None:
        from ..review import shot_review

        row = shot_review(summary, animations=done.animations, previews=review.previews,
                          allow_external_uris=options.allow_external_uris)
    written: list[Path] = []
    with _review_folder(review), output_transaction():
        chosen = _plotted(extras, done.results)
        formats.write(
            output_path,
            done.animations,
            source=input_path,
            provenance=record,
            flatten=options.flatten,
            variant=options.variant,
            allow_external_uris=options.allow_external_uris,
        )
        if extras.plot is not None:
            from ..plot import plot_results

            plot_results(chosen, extras.plot)
            written.append(extras.plot)
        if extras.report is not None:
            write_json(extras.report, report(summary, record))
            written.append(extras.report)
        if extras.preview is not None:
            from ..preview import write_preview

            written += write_preview(
                input_path, done.animations, extras.preview, allow_external_uris=options.allow_external_uris
            )
        if review is not None and review.folder is not None:
            from ..review import write_review

            written += write_review(review.folder, [row], previews=review.previews)
    return replace(summary, extras=tuple(written), seconds=time.perf_counter() - started, review=row)


def _review_folder(review: Review | None):
    """The review folder, made for the run's transaction and removed again if the run fails."""
    if review is None or review.folder is None:
        return contextlib.nullcontext()
    from ..review import review_folder

    return review_folder(review.folder)


def _check_extras(extras: Extras, output_path: Path) -> None:
    """Refuse extras that cannot be written, before any work."""
    if extras.plot is not None and extras.plot.suffix.lower() != ".png":
        raise OutputError(f"{extras.plot}: --plot writes a PNG; give a file name ending in .png")
    if extras.report is not None and extras.report.suffix.lower() != ".json":
        raise OutputError(f"{extras.report}: --report writes JSON; give a file name ending in .json")
    if extras.preview is not None:
        from ..preview.encode import ENCODERS

        if extras.preview.suffix.lower() not in ENCODERS:
            raise OutputError(f"{extras.preview}: --preview writes {' or '.join(ENCODERS)}; give a file name ending in one of them")
    if extras.review is not None and extras.review.folder is not None:
        from ..review import check_review_folder

        check_review_folder(extras.review.folder)
    paths = [output_path, *extras.paths()]
    if len({p.resolve() for p in paths}) != len(paths):
        raise OutputError(f"{output_path}: the output, --plot and --report must be different files; give each its own name")


def _plotted(extras: Extras, results: Sequence[ChannelResult]) -> list[ChannelResult]:
    if extras.plot is None:
        return []
    from ..plot import choose_results

    return choose_results(results, channels=extras.plot_channels, max_panels=extras.plot_max)
