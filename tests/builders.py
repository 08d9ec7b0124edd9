"""Shared builders for pipeline-level tests: a reference CSV and a blocked USD stage."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from usd_builders import AnimSpec, sparse_samples, write_stage

CHANNELS = ("jawOpen", "mouthSmileLeft", "eyeBlinkLeft")


def _expressions(rng, frames: int, levels: tuple[float, ...]) -> np.ndarray:
    """Held expressions a face makes: ramps between rest and levels, held with jitter (0..5, OpenFace's scale)."""
    keys_t, keys_v, t = [0], [0.1], 0
    while t < frames:
        t += int(rng.integers(4, 12))  # a ramp
        keys_t.append(t)
        keys_v.append(float(rng.choice(levels)))
        t += int(rng.integers(15, 45))  # a hold
        keys_t.append(t)
        keys_v.append(keys_v[-1])
    curve = np.interp(np.arange(frames), keys_t, keys_v)
    return np.clip(curve + rng.normal(0, 0.06, frames), 0, 5)


def openface_csv(path: Path, frames: int = 400, fps: float = 30.0, seed: int = 7) -> Path:
    """A small OpenFace-style CSV: AU12 and AU26 move between rest and held expressions with jitter,
    two-decimal like OpenFace."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / fps
    au12 = _expressions(rng, frames, (0.1, 1.5, 3.0, 4.2))
    au26 = _expressions(rng, frames, (0.1, 1.0, 3.0))
    lines = ["frame, face_id, timestamp, confidence, success, AU12_r, AU26_r"]
    for i in range(frames):
        lines.append(f"{i + 1}, 0, {float(t[i])!r}, 0.98, 1, {au12[i]:.2f}, {au26[i]:.2f}")
    path.write_text("\n".join(lines) + "\n")
    return path


def blocked_stage(path: Path, *, mesh: bool = False) -> Path:
    """A blocked SkelAnimation of 81 frames (30 fps) of CHANNELS; with ``mesh``, a quad they deform."""
    keys = {
        0: [0.0, 0.0, 0.0],
        15: [0.6, 0.8, 0.0],
        60: [0.6, 0.8, 0.0],
        80: [0.0, 0.0, 0.0],
    }
    spec = AnimSpec(path="/Root/Skel/Anim", blend_shapes=CHANNELS, samples=sparse_samples(keys))
    return write_stage(path, animations=[spec], time_codes_per_second=30, frames_per_second=30, mesh=mesh)


MAP = """\
version: 1
defaults: {window: 9, alpha: 0.9}
references: [ref.csv]
channels:
  jawOpen: AU26
  mouthSmile_L: {au: AU12, alpha: 0.8}
  eyeBlinkLeft: null
"""
