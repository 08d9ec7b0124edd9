"""Writing a glTF file: the source document with new ``weights`` samplers.

The body of :func:`pikupiku_usd.formats.gltf.write` (see that module for the
details of what is written): check the request, point each given channel at a
new dense ``LINEAR`` sampler, drop what only the old samplers used
(:mod:`._gltf_renumber`), lay out the binary data (:mod:`._gltf_buffers`) and
write the ``.glb``, or the ``.gltf`` and its ``.bin``, atomically.
"""

from __future__ import annotations

import json
import os
import urllib.parse
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .._atomic import atomic_outputs, check_output_path, writing
from ..errors import OutputError
from ..model import BlendshapeAnimation
from . import ADAPTERS, PROVENANCE_KEY
from ._gltf_accessors import GltfDocument
from ._gltf_buffers import BufferBuilder
from ._gltf_container import glb_bytes
from ._gltf_read import check_required_extensions, morph_target_count, weights_channels
from ._gltf_renumber import drop_unused


def write_file(
    path: str | os.PathLike,
    animations: Sequence[BlendshapeAnimation],
    *,
    source: str | os.PathLike,
    provenance: Mapping[str, Any],
    allow_external_uris: bool = False,
) -> None:
    """What :func:`pikupiku_usd.formats.gltf.write` does (documented there)."""
    out = check_output_path(source, path)
    suffix = out.suffix.lower()
    if ADAPTERS.get(suffix, ("",))[0] != "glTF":
        extensions = ", ".join(e for e, (family, _) in ADAPTERS.items() if family == "glTF")
        raise OutputError(f"{out}: a glTF output must end in one of {extensions}")
    try:
        provenance_json = json.loads(json.dumps(dict(provenance), sort_keys=False, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise OutputError(f"{out}: provenance is not JSON-compatible ({exc}); pass plain dicts, lists, strings, numbers") from exc
    doc = GltfDocument(source, allow_external_uris=allow_external_uris)
    check_required_extensions(doc)
    targets = [out] if suffix == ".glb" else [out, out.with_suffix(".bin")]
    _refuse_overwriting_resources(doc, targets)
    gltf = json.loads(json.dumps(doc.json))  # a deep copy we can edit
    replaced = _replace_samplers(doc, gltf, animations, out)
    builder = BufferBuilder(doc, gltf)
    for slot, (times, weights) in replaced:
        slot["input"] = builder.add_accessor(times.astype("<f4"), with_bounds=True)
        slot["output"] = builder.add_accessor(weights.astype("<f4").reshape(-1), with_bounds=False)
    bin_name = out.with_suffix(".bin").name
    if suffix == ".glb":
        builder.embed_images()
    else:
        builder.relink_images(out.parent)
    payload = builder.finish(None if suffix == ".glb" else urllib.parse.quote(bin_name))
    _record_provenance(gltf, provenance_json)

    if suffix == ".glb":
        with atomic_outputs([out]) as (tmp,):
            _write_file(tmp, glb_bytes(gltf, payload), out)
    else:
        text = (json.dumps(gltf, indent=2, ensure_ascii=False, allow_nan=False) + "\n").encode("utf-8")
        with atomic_outputs([out, out.with_suffix(".bin")]) as (tmp_gltf, tmp_bin):
            _write_file(tmp_bin, payload, out.with_suffix(".bin"))
            _write_file(tmp_gltf, text, out)


def _resource_files(doc: GltfDocument) -> list[Path]:
    """The external files (buffers, images) a document refers to by relative URI."""
    return [file for kind in ("buffers", "images") for _, _, file in doc.file_uris(kind, to_read=False)]


def _refuse_overwriting_resources(doc: GltfDocument, targets: list[Path]) -> None:
    resources = {p.resolve() for p in _resource_files(doc)}
    for target in targets:
        if target.resolve() in resources:
            raise OutputError(
                f"{target}: writing here would overwrite {target.name}, which the input {doc.path} uses; "
                "choose another output name (the input is never modified)"
            )


def _write_file(tmp: Path, data: bytes, target: Path) -> None:
    with writing(target):
        tmp.write_bytes(data)


def _record_provenance(gltf: dict, provenance: dict) -> None:
    asset = gltf.setdefault("asset", {"version": "2.0"})
    extras = asset.get("extras")
    if extras is None:
        extras = {}
    elif not isinstance(extras, dict):
        extras = {"previous_extras": extras}
    if PROVENANCE_KEY in extras:
        provenance = {**provenance, "previous": extras[PROVENANCE_KEY]}
    asset["extras"] = {**extras, PROVENANCE_KEY: provenance}


def _replace_samplers(
    doc: GltfDocument, gltf: dict, animations: Sequence[BlendshapeAnimation], out: Path
) -> list[tuple[dict, tuple[np.ndarray, np.ndarray]]]:
    """Point every given channel at a sampler slot to fill; drop what is no longer used.

    Returns the sampler dictionaries to fill with new accessors and their data.
    """
    refs = {(r["animation"], r["channel"]): r for r in weights_channels(doc)}
    chosen: dict[tuple[int, int], BlendshapeAnimation] = {}
    for anim in animations:
        loc = anim.location
        key = (loc.get("animation"), loc.get("channel"))
        ref = refs.get(key)
        if ref is None or ref["node"] != loc.get("node"):
            raise OutputError(
                f"{out}: animation {anim.name!r} is not a weights channel of {doc.path} (location {dict(loc)}); "
                "write animations read from the same source file"
            )
        targets, _ = morph_target_count(doc, ref["node"], f"/animations/{key[0]}/channels/{key[1]}/target/node")
        if anim.weights.shape[1] != targets:
            raise OutputError(
                f"{out}: animation {anim.name!r} has {anim.weights.shape[1]} channels but node {ref['node']} has "
                f"{targets} morph targets; keep every channel read from the source"
            )
        if key in chosen:
            raise OutputError(f"{out}: animation {anim.name!r} is given twice; pass each animation once")
        times32 = anim.times.astype("<f4")
        if len(times32) > 1 and not np.all(np.diff(times32) > 0):
            raise OutputError(f"{out}: animation {anim.name!r}: frame times are not increasing in float32; use a lower fps")
        chosen[key] = anim

    old_accessors: set[int] = set()
    claimed: set[tuple[int, int]] = set()
    slots: list[tuple[dict, tuple[np.ndarray, np.ndarray]]] = []
    for (a, c), anim in sorted(chosen.items()):
        animation = gltf["animations"][a]
        channel = animation["channels"][c]
        s = channel["sampler"]
        sampler = animation["samplers"][s]
        old_accessors.update(i for i in (sampler.get("input"), sampler.get("output")) if isinstance(i, int))
        kept_by_others = any(
            other.get("sampler") == s and (a, j) not in chosen for j, other in enumerate(animation["channels"])
        )
        if kept_by_others or (a, s) in claimed:
            # Another channel still needs the old sampler: give this one its own.
            sampler = {}
            animation["samplers"].append(sampler)
            channel["sampler"] = len(animation["samplers"]) - 1
        else:
            claimed.add((a, s))
        sampler["input"] = None
        sampler["output"] = None
        sampler["interpolation"] = "LINEAR"
        slots.append((sampler, (anim.times, anim.weights)))
    drop_unused(gltf, old_accessors)
    return slots

