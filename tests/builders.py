"""Shared builders for pipeline-level tests: a reference CSV and a blocked USD stage."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from usd_builders import AnimSpec, sparse_samples, write_stage

CHANNELS = ("jawOpen", "mouthSmileLeft", "eyeBlinkLeft")


def openface_csv(path: Path, frames: int = 400, fps: float = 30.0, seed: int = 7) -> Path:
    """A small OpenFace-style CSV: AU12 and AU26 wander with jitter, two-decimal like OpenFace."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / fps
    au12 = np.clip(2.5 + 2.2 * np.sin(t * 0.9) + rng.normal(0, 0.15, frames), 0, 5)
    au26 = np.clip(1.5 + 1.4 * np.sin(t * 1.7 + 1) + rng.normal(0, 0.2, frames), 0, 5)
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
