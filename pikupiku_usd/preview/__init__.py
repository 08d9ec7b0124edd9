"""Previews: the face moving, blocked | detailed side by side, as a GIF or an MP4.

:func:`write_preview` reads the blocked file's animations and the meshes they drive
(:func:`pikupiku_usd.formats.read_meshes`), takes the detailed weights from the detailed file (or
from animations in memory), deforms the meshes by both at every frame, draws them without a GPU
or a display (:mod:`.render`) and encodes the frames (:mod:`.encode`). ``curves=True`` draws an
animated curve view instead, which also serves files without a mesh (:mod:`.curves`).
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .. import formats
from .._atomic import atomic_outputs, check_output_path, writing
from ..errors import InputError, OutputError
from .. import model
from ..model import BlendshapeAnimation
from .encode import ENCODERS

#: frame size limits (pixels)
MIN_SIZE, MAX_SIZE = (64, 48), (3840, 2160)
#: a preview holds at most this many frame pixels (frames x width x height, 3 bytes each) in memory
MAX_PIXELS = 300_000_000
#: GIF delays are hundredths of a second: above 100 fps frames would collapse
MAX_FPS = 100.0

Progress = Callable[[int, int], None]


def short_name(animation: BlendshapeAnimation) -> str:
    """A readable name: a USD prim's last component, or the glTF animation's name."""
    return model.short_name(animation.name)


def _file_part(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("._") or "animation"


def preview_names(animations: Sequence[BlendshapeAnimation]) -> list[str]:
    """One distinct, file-name-safe name per animation (the node's name or an index added where needed)."""
    short = [_file_part(short_name(a)) for a in animations]
    names = list(short)
    for i, anim in enumerate(animations):
        found = re.findall(r"\(([^()]*)\)", anim.name)
        if short.count(short[i]) > 1 and len(found) > 1:
            names[i] = _file_part("-".join(found))
    seen: dict[str, int] = {}
    for i, name in enumerate(names):
        if names.count(name) > 1:
            seen[name] = seen.get(name, 0) + 1
            names[i] = f"{name}-{seen[name]}"
    return names


def check_size(size: tuple[int, int]) -> tuple[int, int]:
    width, height = (int(v) for v in size)
    if not (MIN_SIZE[0] <= width <= MAX_SIZE[0] and MIN_SIZE[1] <= height <= MAX_SIZE[1]):
        raise OutputError(
            f"--size {width}x{height}: a preview is {MIN_SIZE[0]}x{MIN_SIZE[1]} to {MAX_SIZE[0]}x{MAX_SIZE[1]} pixels; "
            "give for example --size 480x270"
        )
    return width, height


def _pick(animations: list[BlendshapeAnimation], animation: str | None, path: str | os.PathLike) -> list[BlendshapeAnimation]:
    if animation is None:
        return animations
    names = preview_names(animations)
    chosen = [a for a, n in zip(animations, names) if animation in (a.name, n, short_name(a))]
    if not chosen:
        raise InputError(
            f"{path}: no animation named {animation!r}; --animation takes one of {', '.join(names)} "
            f"(or the full names {', '.join(a.name for a in animations)})"
        )
    exact = [a for a in chosen if a.name == animation]
    if len(chosen) > 1 and not exact:
        raise InputError(
            f"{path}: --animation {animation!r} names {len(chosen)} animations; pick one of "
            f"{', '.join(n for a, n in zip(animations, names) if a in chosen)}"
        )
    return exact[:1] or chosen


def _targets(out_path: Path, names: list[str]) -> list[Path]:
    if len(names) == 1:
        return [out_path]
    return [out_path.with_name(f"{out_path.stem}_{name}{out_path.suffix}") for name in names]


def frame_times(blocked: BlendshapeAnimation, detailed: BlendshapeAnimation, fps: float) -> np.ndarray:
    """Preview frame times (seconds) covering both animations at ``fps``."""
    start = float(min(blocked.times[0], detailed.times[0]))
    end = float(max(blocked.times[-1], detailed.times[-1]))
    count = int(math.floor((end - start) * fps + 1e-6)) + 1
    return start + np.arange(count) / fps


def weights_at(animation: BlendshapeAnimation, channels: Sequence[str], times: np.ndarray) -> np.ndarray:
    """(len(times), len(channels)) weights, linearly interpolated; channels it lacks are 0."""
    out = np.zeros((len(times), len(channels)))
    for c, name in enumerate(channels):
        if name in animation.channels:
            out[:, c] = np.interp(times, animation.times, animation.channel(name))
    return out


def write_preview(
    blocked_path: str | os.PathLike,
    detailed: str | os.PathLike | Sequence[BlendshapeAnimation],
    out_path: str | os.PathLike,
    *,
    animation: str | None = None,
    size: tuple[int, int] = (480, 270),
    fps: float | None = None,
    curves: bool = False,
    progress: Progress | None = None,
    allow_external_uris: bool = False,
) -> list[Path]:
    """Write a blocked | detailed preview of every animation (or the one named) of a blocked file.

    Parameters
    ----------
    blocked_path : path-like
        The blocked (input) animation file; its meshes are drawn.
    detailed : path-like or sequence of BlendshapeAnimation
        The detailed file, or its animations in memory (named as in the blocked file).
    out_path : path-like
        ``.gif`` or ``.mp4``. With several animations and no ``animation``, one file per
        animation: ``OUT_<name>.gif``.
    animation : str, optional
        Only this animation: its short name (``happy``), its file-name form or its full name.
    size : (int, int)
        Frame width and height in pixels.
    fps : float, optional
        Preview frame rate; default the blocked animation's.
    curves : bool
        Draw the animated weight curves instead of the mesh (works without a mesh).
    progress : callable, optional
        Called as ``progress(frames_done, frames_total)``.
    allow_external_uris : bool
        glTF: read buffers outside the files' folders (refused by default), as :func:`pikupiku_usd.formats.read`.

    Returns
    -------
    list of Path
        The files written (all or none: they are moved into place together at the end).

    Raises
    ------
    InputError
        A file cannot be read, an animation is missing from the detailed file, or (without
        ``curves``) no mesh is driven by the animation.
    OutputError
        The output cannot be written, its extension is not .gif or .mp4, MP4 without the
        ``[video]`` extra, or a size or frame rate outside the limits.
    """
    out_path = Path(out_path)
    suffix = out_path.suffix.lower()
    if suffix not in ENCODERS:
        raise OutputError(f"{out_path}: a preview is written as .gif or .mp4, not {suffix or '(no extension)'!r}; give OUT.gif or OUT.mp4")
    size = check_size(size)
    if fps is not None and not (math.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise OutputError(f"--fps {fps}: a preview's frame rate is above 0 and at most {MAX_FPS:g}; give for example --fps 30")
    check_output_path(blocked_path, out_path)
    blocked_all = formats.read(blocked_path, allow_external_uris=allow_external_uris)
    detailed_all = list(formats.read(detailed, allow_external_uris=allow_external_uris)) if isinstance(detailed, (str, os.PathLike)) else list(detailed)
    detailed_name = detailed if isinstance(detailed, (str, os.PathLike)) else "the detailed animations"
    chosen = _pick(blocked_all, animation, blocked_path)
    by_name = {a.name: a for a in detailed_all}
    missing = [a.name for a in chosen if a.name not in by_name]
    if missing:
        raise InputError(
            f"{detailed_name}: has no animation {missing[0]!r} of {blocked_path} (it has {', '.join(by_name) or 'none'}); "
            "give the file detailed from this blocked file"
        )
    names = preview_names(blocked_all)
    names = [n for a, n in zip(blocked_all, names) if a in chosen]
    targets = _targets(out_path, names)
    for target in targets:
        check_output_path(blocked_path, target)
        if isinstance(detailed, (str, os.PathLike)):
            check_output_path(detailed, target)
    meshes = [] if curves else formats.read_meshes(blocked_path, blocked_all, allow_external_uris=allow_external_uris)
    jobs = []
    for anim in chosen:
        rate = float(fps or anim.fps)
        times = frame_times(anim, by_name[anim.name], min(rate, MAX_FPS))
        if len(times) * size[0] * size[1] > MAX_PIXELS:
            raise OutputError(
                f"{out_path}: the preview of {anim.name} would have {len(times)} frames of {size[0]}x{size[1]} pixels, "
                f"more than {MAX_PIXELS:,} pixels in all; pass a lower --fps or a smaller --size"
            )
        drawn = [m for m in meshes if anim.name in m.animations]
        if not curves and not drawn:
            raise InputError(
                f"{blocked_path}: {anim.name} drives no mesh (a Mesh bound in its SkelRoot, or the glTF node's mesh "
                "with morph targets), so there is no face to draw; pass --curves for an animated curve view"
            )
        jobs.append((anim, by_name[anim.name], drawn, times, min(rate, MAX_FPS)))
    total = sum(len(job[3]) for job in jobs)
    done = 0
    rendered = []
    for anim, detailed_anim, drawn, times, rate in jobs:
        frames = []
        for _ in _frames(anim, detailed_anim, drawn, times, rate, size, curves, frames):
            done += 1
            if progress is not None:
                progress(done, total)
        rendered.append((frames, rate))
    with atomic_outputs(targets) as temporaries:
        for tmp, target, (frames, rate) in zip(temporaries, targets, rendered):
            with writing(target):
                ENCODERS[suffix](tmp, frames, rate)
    return targets


def _frames(blocked, detailed, meshes, times, rate, size, curves, out: list):
    """Render every frame into ``out``, yielding after each."""
    channels = list(dict.fromkeys([*blocked.channels, *detailed.channels]))
    blocked_rows = weights_at(blocked, channels, times)
    detailed_rows = weights_at(detailed, channels, times)
    label = short_name(blocked)
    if curves:
        from .curves import CurveFrames

        frames = CurveFrames(label, channels, times, blocked_rows, detailed_rows, size)
    else:
        from .render import MeshFrames

        frames = MeshFrames(meshes, size)
    last = len(times) - 1
    for i, t in enumerate(times):
        caption = f"{label}   frame {i}/{last}   {t:.2f} s   ({rate:g} fps)"
        out.append(frames.frame(channels, blocked_rows[i], detailed_rows[i], caption, index=i))
        yield
