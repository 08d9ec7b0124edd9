"""Read the command's output GLB: the detailed weights of one node, checked before Blender is touched.

Only what ``pikupiku-usd`` writes for a Blender export is read: a GLB whose weights
channel has a ``LINEAR`` sampler of float32 time and weight accessors (a dense key per
frame), and whose mesh names its morph targets in ``extras.targetNames``, as Blender's
exporter does. Anything else is a :class:`ResultError`.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

_FLOAT = 5126
_GLB_MAGIC, _JSON_CHUNK, _BIN_CHUNK = 0x46546C67, 0x4E4F534A, 0x004E4942


class ResultError(Exception):
    """The command's output is not what the add-on expects: one line to show."""


@dataclass(frozen=True)
class Weights:
    """The detailed animation of one node: its keys' frames and each morph target's values."""

    frames: np.ndarray
    values: dict[str, np.ndarray]
    tool_version: str | None


def _chunks(data: bytes, path: Path) -> tuple[dict, bytes]:
    if len(data) < 20 or struct.unpack_from("<I", data, 0)[0] != _GLB_MAGIC:
        raise ResultError(f"{path.name} is not a GLB file")
    gltf, binary, offset = None, b"", 12
    while offset + 8 <= len(data):
        length, kind = struct.unpack_from("<II", data, offset)
        body = data[offset + 8 : offset + 8 + length]
        if kind == _JSON_CHUNK:
            gltf = json.loads(body.decode("utf-8"))
        elif kind == _BIN_CHUNK:
            binary = body
        offset += 8 + length
    if gltf is None:
        raise ResultError(f"{path.name} has no JSON chunk")
    return gltf, binary


def _floats(gltf: dict, binary: bytes, index: int, where: str) -> np.ndarray:
    accessor = gltf["accessors"][index]
    if accessor.get("componentType") != _FLOAT or accessor.get("type") != "SCALAR" or "sparse" in accessor:
        raise ResultError(f"{where}: expected a dense float32 SCALAR accessor, found {accessor.get('componentType')} {accessor.get('type')}")
    view = gltf["bufferViews"][accessor["bufferView"]]
    if view.get("buffer", 0) != 0 or view.get("byteStride", 4) != 4:
        raise ResultError(f"{where}: expected tightly packed data in the GLB's own buffer")
    start = view.get("byteOffset", 0) + accessor.get("byteOffset", 0)
    count = accessor["count"]
    if start + 4 * count > len(binary):
        raise ResultError(f"{where}: the accessor runs past the end of the buffer")
    return np.frombuffer(binary, dtype="<f4", count=count, offset=start).astype(np.float64)


def read_weights(path: Path, node_name: str, fps: float) -> Weights:
    """The detailed weights of the node named ``node_name``, keyed at frames (time x ``fps``).

    Raises
    ------
    ResultError
        The file cannot be read, has no single weights channel for that node, or holds
        values that are not finite or do not fit the node's morph targets.
    """
    try:
        gltf, binary = _chunks(Path(path).read_bytes(), Path(path))
        nodes = [i for i, n in enumerate(gltf.get("nodes", [])) if n.get("name") == node_name]
        channels = [
            (animation, channel)
            for animation in gltf.get("animations", [])
            for channel in animation.get("channels", [])
            if channel.get("target", {}).get("path") == "weights" and channel["target"].get("node") in nodes
        ]
        if len(channels) != 1:
            raise ResultError(f"expected one weights animation of the node {node_name!r}, found {len(channels)}")
        animation, channel = channels[0]
        node = gltf["nodes"][channel["target"]["node"]]
        names = gltf["meshes"][node["mesh"]].get("extras", {}).get("targetNames")
        sampler = animation["samplers"][channel["sampler"]]
        if sampler.get("interpolation", "LINEAR") != "LINEAR":
            raise ResultError(f"expected a LINEAR sampler, found {sampler.get('interpolation')}")
        times = _floats(gltf, binary, sampler["input"], "key times")
        weights = _floats(gltf, binary, sampler["output"], "weights")
        version = gltf.get("asset", {}).get("extras", {}).get("pikupiku_usd", {}).get("version")
    except (KeyError, IndexError, TypeError, ValueError, OSError) as exc:
        raise ResultError(f"cannot read the command's output {Path(path).name} ({type(exc).__name__}: {exc})") from None
    if not isinstance(names, list) or not names:
        raise ResultError(f"the mesh of {node_name!r} names no morph targets (extras.targetNames)")
    if times.size == 0 or weights.size != times.size * len(names):
        raise ResultError(f"{weights.size} weights for {times.size} keys and {len(names)} morph targets")
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(weights))) or np.any(np.diff(times) <= 0):
        raise ResultError("the output holds key times or weights that are not finite, or times that do not increase")
    frames = times * fps
    whole = np.round(frames)
    frames = np.where(np.abs(frames - whole) < 1e-3, whole, frames)  # the export keyed whole frames
    table = weights.reshape(times.size, len(names))
    return Weights(frames=frames, values={name: table[:, i] for i, name in enumerate(names)}, tool_version=version)


def read_report(path: Path) -> list[str]:
    """The channels the command left as blocked, as ``name (why)``, from its ``--report`` file."""
    try:
        report = json.loads(Path(path).read_text(encoding="utf-8"))
        return [f"{item['channel']} ({item['reason']})" for item in report.get("untouched", [])]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ResultError(f"cannot read the command's report {Path(path).name} ({exc})") from None
