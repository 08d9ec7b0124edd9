"""Encoding preview frames: GIF (Pillow, always available) and MP4 (the optional ``[video]`` extra).

GIF: one global palette of at most 255 colours chosen by median cut over a sample of the frames,
every frame mapped to it through a 32 x 32 x 32 lookup table without dithering (so still parts
of the picture keep the same bytes from frame to frame), and runs of identical frames merged into
one frame whose duration is their sum. GIF delays are whole hundredths of a second; each frame's
delay is the difference of its rounded start and end times, so the total duration stays exact.

MP4: H.264 (``libx264``, ``yuv420p``) by the ffmpeg that ``imageio-ffmpeg`` ships, run here so
that its exit status and its log are ours to read: a full disk or a file-size limit that stops
it is an ``OSError`` like any writer's, and its log does not reach the terminal. An odd frame
height or width is padded by one row or column of the edge pixels.
"""

from __future__ import annotations

import contextlib
import errno
import os
import signal
import subprocess
import threading
from fractions import Fraction
from pathlib import Path
from typing import Sequence

import numpy as np

from .._write_faults import errno_in
from ..errors import OutputError

#: frames sampled (evenly spaced) to choose the GIF palette
PALETTE_SAMPLES = 12
#: colours of the palette; index 255 is kept free as the transparent "unchanged" colour of delta frames
COLORS = 255
_LUT_BITS = 5
VIDEO_EXTRA = "pip install 'pikupiku-usd[video]'"


def merge_repeats(frames: Sequence[np.ndarray]) -> list[tuple[int, int]]:
    """Runs of identical consecutive frames as ``(first index, run length)``."""
    runs: list[tuple[int, int]] = []
    for i, frame in enumerate(frames):
        if runs and np.array_equal(frames[runs[-1][0]], frame):
            runs[-1] = (runs[-1][0], runs[-1][1] + 1)
        else:
            runs.append((i, 1))
    return runs


def gif_durations(runs: Sequence[tuple[int, int]], fps: float) -> list[int]:
    """Milliseconds (multiples of 10) of each run, from its start and end rounded to 1/100 s."""
    durations = []
    for first, length in runs:
        start = round(first * 100 / fps)
        end = round((first + length) * 100 / fps)
        durations.append(max(end - start, 1) * 10)
    return durations


def global_palette(frames: Sequence[np.ndarray]) -> np.ndarray:
    """A palette (N <= 256, 3) uint8 for all ``frames``, by median cut over evenly spaced samples."""
    from PIL import Image

    picks = np.unique(np.linspace(0, len(frames) - 1, min(PALETTE_SAMPLES, len(frames))).round().astype(int))
    sample = Image.fromarray(np.concatenate([frames[i] for i in picks], axis=0))
    quantized = sample.quantize(colors=COLORS, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    return np.asarray(quantized.getpalette()[: 3 * COLORS], dtype=np.uint8).reshape(-1, 3)


def palette_lookup(palette: np.ndarray) -> np.ndarray:
    """For every 5-bit-per-channel colour cell, the index of the nearest palette colour (32, 32, 32)."""
    levels = (np.arange(1 << _LUT_BITS) << (8 - _LUT_BITS)) + (1 << (7 - _LUT_BITS))
    cells = np.stack(np.meshgrid(levels, levels, levels, indexing="ij"), axis=-1).reshape(-1, 1, 3).astype(np.int32)
    best = np.empty(cells.shape[0], dtype=np.uint8)
    pal = palette.astype(np.int32)[None]
    for start in range(0, cells.shape[0], 4096):
        d = ((cells[start : start + 4096] - pal) ** 2).sum(axis=2)
        best[start : start + 4096] = d.argmin(axis=1)
    return best.reshape(1 << _LUT_BITS, 1 << _LUT_BITS, 1 << _LUT_BITS)


def write_gif(path: str | os.PathLike, frames: Sequence[np.ndarray], fps: float) -> None:
    """Write ``frames`` (H, W, 3) uint8 as a looping GIF at ``fps`` to ``path`` (a file to create)."""
    from PIL import Image

    runs = merge_repeats(frames)
    palette = global_palette([frames[i] for i, _ in runs])
    lut = palette_lookup(palette)
    shift = 8 - _LUT_BITS
    flat_palette = palette.reshape(-1).tolist() + [0, 0, 0] * (256 - len(palette))
    images = []
    for first, _ in runs:
        frame = frames[first] >> shift
        image = Image.fromarray(lut[frame[..., 0], frame[..., 1], frame[..., 2]], mode="P")
        image.putpalette(flat_palette)
        images.append(image)
    images[0].save(
        Path(path), format="GIF", save_all=True, append_images=images[1:], duration=gif_durations(runs, fps),
        loop=0, optimize=True, disposal=1, transparency=COLORS,
    )


#: how ffmpeg encodes: H.264 at a fixed quality, one thread, and nothing that varies from run to run
_H264 = ("-vcodec", "libx264", "-pix_fmt", "yuv420p", "-crf", "20", "-threads", "1", "-map_metadata", "-1",
         "-fflags", "+bitexact", "-flags:v", "+bitexact")
#: the end of ffmpeg's log kept for an error message (bytes)
_LOG_KEPT = 1 << 14


def write_mp4(path: str | os.PathLike, frames: Sequence[np.ndarray], fps: float) -> None:
    """Write ``frames`` as an H.264 MP4 at ``fps`` (needs the ``[video]`` extra).

    Raises ``OSError`` when ffmpeg stops on a fault of the machine (a full disk: the
    errno its log names; the file-size limit: ``EFBIG``), :class:`OutputError` otherwise.
    """
    try:
        import imageio_ffmpeg
    except ImportError:
        raise OutputError(
            f"{path}: writing MP4 needs the optional video support (imageio-ffmpeg), which is not installed; "
            f"run {VIDEO_EXTRA}, or write a .gif"
        ) from None
    height, width = frames[0].shape[:2]
    pad = ((0, height % 2), (0, width % 2), (0, 0))
    command = [
        imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-f", "rawvideo", "-vcodec", "rawvideo",
        "-s", f"{width + width % 2}x{height + height % 2}", "-pix_fmt", "rgb24", "-r", str(Fraction(fps).limit_denominator()),
        "-i", "-", "-an", *_H264, "-v", "error", os.fspath(path),
    ]
    # its own process group: Ctrl-C stops this process, which stops ffmpeg and removes the file
    ffmpeg = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, process_group=0)
    log = bytearray()
    reader = threading.Thread(target=_drain, args=(ffmpeg.stderr, log), daemon=True)
    reader.start()
    try:
        try:
            for frame in frames:
                ffmpeg.stdin.write(np.ascontiguousarray(np.pad(frame, pad, mode="edge")))
            ffmpeg.stdin.close()
        except BrokenPipeError:  # ffmpeg stopped early: its status and log say why
            pass
        ffmpeg.wait()
    except BaseException:
        ffmpeg.kill()
        ffmpeg.wait()
        raise
    finally:
        reader.join()
        with contextlib.suppress(BrokenPipeError):  # ffmpeg has stopped reading
            ffmpeg.stdin.close()
    if ffmpeg.returncode != 0:
        raise _failure(path, ffmpeg.returncode, log.decode("utf-8", "replace"))


def _drain(stream, log: bytearray) -> None:
    """Read ffmpeg's log to its end, keeping the last :data:`_LOG_KEPT` bytes."""
    with stream:
        while chunk := stream.read(4096):
            log.extend(chunk)
            del log[:-_LOG_KEPT]


def _failure(path: str | os.PathLike, status: int, log: str) -> Exception:
    """Why ffmpeg failed: a fault of the machine as an ``OSError``, anything else as an OutputError."""
    lines = [" ".join(line.split()) for line in log.splitlines() if line.strip()]
    if status == -getattr(signal, "SIGXFSZ", 0):  # the file-size limit, by its signal's default action
        code = errno.EFBIG
    else:
        code = errno_in(lines)
    if code is not None:
        return OSError(code, os.strerror(code))
    said = f": {'; '.join(dict.fromkeys(lines))}" if lines else ""
    return OutputError(f"{path}: ffmpeg could not write the MP4 (exit status {status}{said}); write a .gif instead")


#: output suffix -> writer
ENCODERS = {".gif": write_gif, ".mp4": write_mp4}
