"""``pikupiku-usd inspect``: describe an animation or reference file."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

from . import formats
from .errors import InputError

#: frame rate reference files are resampled to when --fps is not given
DEFAULT_REFERENCE_FPS = 30.0


def inspect_file(
    path: str | os.PathLike,
    *,
    map_path: str | os.PathLike | None = None,
    fps: float | None = None,
    references: Sequence[str | os.PathLike] = (),
    allow_external_uris: bool = False,
) -> dict[str, Any]:
    """A JSON-compatible description of ``path``.

    Animation files (by extension) give ``kind: "animation"`` with, per animation,
    its channels, frame count, frame rate and time range; with ``map_path`` each
    channel also gets its action unit, whether it would be detailed, the frames of
    reference data it would draw on, whether those references cover it (docs/algorithm.md
    rule 6: they move it, and the level match scales them at most 3x; the trace guard is
    only known after a run) and, where they do not, whether the built-in take will
    (rule 8): ``source`` is ``references``, ``built-in`` or None (left as blocked), and
    ``reason`` says why the references leave it. Any other file is read as reference motion
    and gives ``kind: "reference"`` with its channels, segments and frames at ``fps``.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file; check the path")
    if path.suffix.lower() in formats.ADAPTERS:
        return _inspect_animation(path, map_path=map_path, fps=fps, references=references, allow_external_uris=allow_external_uris)
    return _inspect_reference(path, fps=fps or DEFAULT_REFERENCE_FPS)


def _inspect_animation(path, *, map_path, fps, references, allow_external_uris) -> dict[str, Any]:
    animations = formats.read(path, fps=fps, allow_external_uris=allow_external_uris)
    report: dict[str, Any] = {
        "file": str(path),
        "kind": "animation",
        "format": formats.family_of(path),
        "animations": [],
    }
    facs_map = library = None
    if map_path is not None:
        from .mapping import load_map
        from .reference.library import ReferenceLibrary

        facs_map = load_map(map_path)
        library = ReferenceLibrary.for_run(facs_map, references)
        report["map"] = facs_map.label
        report["references"] = list(library.labels)
    for anim in animations:
        entry: dict[str, Any] = {
            "name": anim.name,
            "channels": list(anim.channels),
            "frames": anim.frame_count,
            "fps": anim.fps,
            "start_seconds": float(anim.times[0]) if anim.frame_count else None,
            "end_seconds": float(anim.times[-1]) if anim.frame_count else None,
        }
        if facs_map is not None:
            plan = facs_map.plan(anim.channels, animation=anim.name)
            rows = [_mapping_row(anim, ch, facs_map, library) for ch in plan.detailed]
            for channel, why in plan.untouched:
                rows.append({
                    "channel": channel, "action_unit": None, "detailed": False, "source": None, "reason": why,
                    "coverage": None, "built_in_coverage": None, "range_scale": None, "window": None, "alpha": None,
                    "strength": None, "reference_segments": 0, "reference_frames": 0,
                })
            order = {c: i for i, c in enumerate(anim.channels)}
            entry["mapping"] = sorted(rows, key=lambda r: order[r["channel"]])
        report["animations"].append(entry)
    return report


def _mapping_row(anim, ch, facs_map, library) -> dict[str, Any]:
    """What a run would do with one mapped channel, before the trace guard (rules 6 and 8)."""
    from .mapping import IDLE_REASON, skips_idle
    from .options import BUILT_IN_FALLBACK
    from .pipeline.coverage import coverage
    from .reference.library import ReferenceLibrary
    from .results import BUILT_IN, REFERENCES

    segments = library.for_channel(ch, anim.fps)
    blocked = anim.channel(ch.channel)
    policy = ch.policy.effective(ch.options.mode)
    found = coverage(blocked, segments, ch.options, policy) if segments else None
    reason = IDLE_REASON if skips_idle(facs_map, blocked) else ("no reference data" if found is None else found.reason)
    source, built_in = (REFERENCES if reason is None else None), None
    if found is not None and not found.covered and reason == found.reason and policy.fallback == BUILT_IN_FALLBACK:
        take = ReferenceLibrary.built_in(facs_map).for_channel(ch, anim.fps)
        again = coverage(blocked, take, ch.options, policy) if take else None
        built_in = again.detail() if again is not None else "the built-in take has no curve for it"
        source = BUILT_IN if again is not None and again.covered else None
    return {
        "channel": ch.channel,
        "action_unit": ch.action_unit,
        "detailed": source is not None,
        "source": source,
        "reason": reason,
        "coverage": found.detail() if found is not None else None,
        "built_in_coverage": built_in,
        "range_scale": found.scale if found is not None else None,
        "window": ch.options.window,
        "alpha": ch.options.alpha,
        "strength": ch.strength,
        "reference_segments": len(segments),
        "reference_frames": int(sum(len(s) for s in segments)),
    }


def _inspect_reference(path: Path, *, fps: float) -> dict[str, Any]:
    from .reference import load_reference

    curves = load_reference(path, fps=fps)
    return {
        "file": str(path),
        "kind": "reference",
        "fps": fps,
        "channels": [
            {
                "name": name,
                "segments": len(segments),
                "frames": int(sum(len(s) for s in segments)),
                "seconds": round(sum(len(s) for s in segments) / fps, 3),
            }
            for name, segments in curves.items()
        ],
    }


def format_report(report: dict[str, Any]) -> str:
    """The human-readable form of :func:`inspect_file`'s report."""
    lines = [f"{report['file']}: {report['kind']}" + (f" ({report['format']})" if "format" in report else "")]
    if report["kind"] == "reference":
        lines.append(f"  resampled to {report['fps']:g} fps; {len(report['channels'])} channel(s)")
        for ch in report["channels"]:
            lines.append(f"  {ch['name']:<24} {ch['segments']:>3} segment(s) {ch['frames']:>7} frames {ch['seconds']:>9.2f} s")
        return "\n".join(lines)
    if "map" in report:
        lines.append(f"  map: {report['map']}; references: {', '.join(report['references'])}")
    for anim in report["animations"]:
        lines.append(
            f"  {anim['name']}: {len(anim['channels'])} channel(s), {anim['frames']} frames at {anim['fps']:g} fps, "
            f"{anim['start_seconds']:.3f}-{anim['end_seconds']:.3f} s"
        )
        if "mapping" in anim:
            for row in anim["mapping"]:
                built_in = f"; the built-in take: {row['built_in_coverage']}" if row["built_in_coverage"] else ""
                if row["source"] == "references":
                    lines.append(
                        f"    {row['channel']:<28} -> {row['action_unit'] or '(by name)':<9} "
                        f"N={row['window']} alpha={row['alpha']:g} reference {row['reference_frames']} frames "
                        f"in {row['reference_segments']} segment(s); {row['coverage']}"
                    )
                elif row["detailed"]:
                    lines.append(
                        f"    {row['channel']:<28} -> {row['action_unit'] or '(by name)':<9} "
                        f"N={row['window']} alpha={row['alpha']:g} from the built-in take (the references leave it: "
                        f"{row['reason']}: {row['coverage']}){built_in}"
                    )
                elif row["coverage"] is not None:
                    lines.append(f"    {row['channel']:<28}    left as blocked ({row['reason']}: {row['coverage']}){built_in}")
                else:
                    lines.append(f"    {row['channel']:<28}    untouched ({row['reason']})")
        else:
            lines.append("    " + ", ".join(anim["channels"]))
    return "\n".join(lines)
