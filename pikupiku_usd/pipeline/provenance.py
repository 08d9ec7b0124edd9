"""What an output records of how it was made, and the content hashes that identify its inputs.

No time stamps and no absolute machine state: the same inputs and seed give the same
record, so outputs stay byte-for-byte reproducible.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any, Sequence

from .. import __version__
from ..mapping import FacsMap
from ..reference import builtin
from ..results import LEFT_AS_BLOCKED, ChannelResult, Untouched

#: read size of the content hashes
_CHUNK = 1 << 20


def sha256_of(path: str | os.PathLike) -> str | None:
    """The SHA-256 of a file's bytes (hex), or None when it cannot be read."""
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as stream:
            while chunk := stream.read(_CHUNK):
                digest.update(chunk)
    except OSError:
        return None
    return digest.hexdigest()


def channel_record(result: ChannelResult) -> dict[str, Any]:
    """A channel's effective options, policy, range scale and twin, as recorded."""
    return {
        "action_unit": result.action_unit,
        "options": result.options.record(),
        "policy": result.policy.record(),
        "strength": result.strength,
        "range_scale": float(result.range_scale),
        "twin": result.twin,
        "source": result.source,
    }


def provenance(
    *,
    input_path: Path,
    facs_map: FacsMap,
    reference_paths: Sequence[str],
    run: dict[str, Any],
    results: Sequence[ChannelResult],
    argv: Sequence[str] | None,
    untouched: Sequence[Untouched] = (),
) -> dict[str, Any]:
    """The provenance record of one output.

    ``input``, ``map`` and each of ``references`` carry the file's path and content
    hash, ``built_in_take`` the built-in take's name, place in the package and content
    hash (docs/algorithm.md rule 8 may draw on it); ``run`` the run-wide options (seed, fps,
    options given on the command line); ``channels`` every detailed channel's effective
    options, range scale and source (``references`` or ``built-in``), keyed
    ``"ANIMATION CHANNEL"``; ``left_as_blocked`` every channel rule 6 left as blocked (and
    rule 8 did not fill), with its reason (``still``, ``scale``, ``trace``), keyed the same way.
    """
    return {
        "tool": "pikupiku-usd",
        "version": __version__,
        "arguments": list(argv) if argv is not None else [],
        "input": {"path": str(input_path), "sha256": sha256_of(input_path)},
        "map": {"path": facs_map.label, "sha256": sha256_of(facs_map.path) if facs_map.path else None},
        "references": [{"path": str(p), "sha256": sha256_of(p)} for p in reference_paths],
        "built_in_take": builtin.record(),
        "run": run,
        "channels": {f"{r.animation} {r.channel}": channel_record(r) for r in results},
        "left_as_blocked": {
            f"{u.animation} {u.channel}": {"reason": u.reason, "detail": u.detail}
            for u in untouched if u.reason in LEFT_AS_BLOCKED
        },
    }
