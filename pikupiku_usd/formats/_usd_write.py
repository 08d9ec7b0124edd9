"""Writing USD: the new layer over the input (or one flattened stage), and the provenance record both ways."""

from __future__ import annotations

import json
import os
import shutil
import struct
import tempfile
from pathlib import Path
from typing import Any, Mapping, Sequence

from .._atomic import atomic_output, same_file
from .._write_faults import errno_in, write_error
from ..errors import OutputError
from ..model import BlendshapeAnimation
from . import PROVENANCE_KEY
from ._usd_stage import Sdf, Tf, Usd, UsdSkel, UsdUtils, Vt, blend_shapes, check_asset_path, reading, tf_messages
from . import _usd_variant as review

#: root-layer metadata copied from the input onto the output, when authored
COPIED_METADATA = (
    "timeCodesPerSecond",
    "framesPerSecond",
    "startTimeCode",
    "endTimeCode",
    "upAxis",
    "metersPerUnit",
    "defaultPrim",
)
#: MS-DOS (time, date) written for every member of a ``.usdz``: 1980-01-01 00:00
_ZIP_TIME_DATE = (0, (0 << 9) | (1 << 5) | 1)


def _refuse(constant: str) -> None:
    raise ValueError(constant)


def _as_json(text: str) -> tuple[bool, Any]:
    """``(True, value)`` when ``text`` is strict JSON (no NaN), else ``(False, None)``."""
    try:
        return True, json.loads(text, parse_constant=_refuse)
    except (ValueError, RecursionError):
        return False, None


def _usd_value(value: Any) -> Any:
    """A JSON value as a value USD dictionaries can hold (JSON text where none fits).

    A string that would itself read as JSON text is stored as JSON text too, so
    :func:`_json_value` can tell the two apart and the record reads back exactly.
    """
    if isinstance(value, Mapping):
        return {str(k): _usd_value(v) for k, v in value.items()}
    if isinstance(value, str):
        return json.dumps(value) if _as_json(value)[0] else value
    if isinstance(value, bool):
        return value
    if isinstance(value, int):
        return value if -(2**63) <= value < 2**63 else str(value)
    if isinstance(value, float):
        return value
    if isinstance(value, (list, tuple)):
        if all(isinstance(v, str) for v in value):
            return Vt.StringArray(list(value))
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return Vt.DoubleArray([float(v) for v in value])
    return json.dumps(value, sort_keys=True, default=str)


def json_value(value: Any) -> Any:
    """A value :func:`_usd_value` stored, back as the JSON value it was (arrays as lists)."""
    if isinstance(value, Mapping):
        return {str(k): json_value(v) for k, v in value.items()}
    if isinstance(value, str):
        parsed, decoded = _as_json(value)
        return decoded if parsed else value
    if isinstance(value, (Vt.StringArray, Vt.TokenArray)):
        return [str(v) for v in value]
    if isinstance(value, (Vt.DoubleArray, Vt.FloatArray)):
        return [float(v) for v in value]
    if isinstance(value, (Vt.IntArray, Vt.Int64Array)):
        return [int(v) for v in value]
    return value


def read_record(path: Path) -> dict | None:
    """The provenance record in a USD file's root layer, or None when it has none."""
    try:
        layer = Sdf.Layer.FindOrOpen(os.fspath(path))
    except Tf.ErrorException:
        return None
    if layer is None:
        return None
    record = layer.customLayerData.get(PROVENANCE_KEY)
    return json_value(record) if isinstance(record, Mapping) else None


def _check_animations(path: Path, source: Path, animations: Sequence[BlendshapeAnimation], stage: Usd.Stage) -> None:
    if not animations:
        raise OutputError(f"{path}: no animations to write; pass the animations read from {source}")
    for anim in animations:
        loc = anim.location
        if not {"prim_path", "time_codes"} <= set(loc):
            raise OutputError(
                f"{path}: animation {anim.name!r} was not read by the USD adapter (no prim path/time codes in its "
                f"location); pass the animations read from {source}"
            )
        if anim.source and not same_file(anim.source, source):
            raise OutputError(f"{path}: animation {anim.name!r} was read from {anim.source}, not {source}; pass the matching source")
        if len(loc["time_codes"]) != anim.frame_count:
            raise OutputError(
                f"{path}: animation {anim.name!r} has {anim.frame_count} frames but was read with "
                f"{len(loc['time_codes'])}; keep the frames of the read animation (only change its weights)"
            )
        prim = stage.GetPrimAtPath(loc["prim_path"])
        if not prim or not prim.IsA(UsdSkel.Animation):
            raise OutputError(f"{path}: {source} has no SkelAnimation at {loc['prim_path']}; pass the animations read from it")
        shapes = blend_shapes(source, UsdSkel.Animation(prim))
        if shapes != anim.channels:
            raise OutputError(
                f"{path}: animation {anim.name!r} channels do not match {loc['prim_path']}.blendShapes of {source}; "
                f"keep the channels and their order as read"
            )


def _sublayer_path(source: Path, output: Path) -> str:
    # Lexical paths (abspath, not resolve) because Sdf anchors relative asset paths lexically.
    src = os.path.abspath(source)
    try:
        rel = os.path.relpath(src, os.path.dirname(os.path.abspath(output)))
    except ValueError:  # another drive on Windows: no relative path exists
        return Path(src).as_posix()
    return Path(rel).as_posix()


def _build_layer(
    sublayer: str,
    animations: Sequence[BlendshapeAnimation],
    stage: Usd.Stage,
    provenance: Mapping[str, Any],
    documentation: str,
    variant: bool = False,
) -> Sdf.Layer:
    """The layer over the input at ``sublayer``; with ``variant`` it references the input instead (``_usd_variant``)."""
    layer = Sdf.Layer.CreateAnonymous(".usda")
    src_root = stage.GetRootLayer().pseudoRoot
    for key in COPIED_METADATA:
        if src_root.HasInfo(key):
            layer.pseudoRoot.SetInfo(key, src_root.GetInfo(key))
    layer.documentation = documentation
    layer.customLayerData = {PROVENANCE_KEY: _usd_value(dict(provenance))}
    if variant:
        review.reference_roots(layer, stage, sublayer)
    else:
        layer.subLayerPaths.append(sublayer)
    for anim in animations:
        loc = anim.location
        prim_path = review.variant_path(loc["prim_path"], review.DETAILED) if variant else loc["prim_path"]
        spec = Sdf.CreatePrimInLayer(layer, prim_path)  # overs down to the prim
        # The schema's float[] whatever the input authored: another type fails validation.
        attr = Sdf.AttributeSpec(spec, UsdSkel.Tokens.blendShapeWeights, Sdf.ValueTypeNames.FloatArray)
        for time_code, row in zip(loc["time_codes"], anim.weights):
            layer.SetTimeSample(attr.path, float(time_code), Vt.FloatArray(row.tolist()))
    if variant:
        review.add_variant_sets(layer, [a.location["prim_path"] for a in animations])
    return layer


def _cannot_write(target: Path, what: str, exc: Tf.ErrorException) -> OutputError:
    """usd-core's failure to write ``target``: a fault of the machine as its one line, else its messages once each."""
    messages = tf_messages(exc)
    code = errno_in(messages)
    if code is not None:
        return write_error(target, code)
    return OutputError(f"{target}: cannot write {what} ({'; '.join(messages)}); check the output path")


def _export(layer: Sdf.Layer, tmp: Path, target: Path) -> None:
    args = {"format": "usdc"} if target.suffix.lower() == ".usd" else {}
    try:
        ok = layer.Export(str(tmp), args=args)
    except Tf.ErrorException as exc:
        raise _cannot_write(target, "the USD layer", exc) from None
    if not ok:
        raise OutputError(f"{target}: cannot write the USD layer; check the output path and free space")


def _package_usdz(layer: Sdf.Layer, tmp: Path, target: Path) -> None:
    folder = Path(tempfile.mkdtemp(prefix=".pikupiku.", suffix=".usdz-build", dir=target.parent))
    try:
        # The package's layer is named after the output; a name USD cannot hold gets a plain one.
        name = f"{target.stem}.usdc"
        try:
            Sdf.AssetPath(name)
        except Tf.ErrorException:
            name = "layer.usdc"
        inner = folder / name
        _export(layer, inner, target)
        tmp.unlink()  # the packager refuses to overwrite
        try:
            ok = UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(inner)), str(tmp))
        except Tf.ErrorException as exc:
            raise _cannot_write(target, "the USDZ package", exc) from None
        if not ok or not tmp.is_file():
            raise OutputError(f"{target}: cannot write the USDZ package; check the output path and free space")
        if _cut_short(tmp):
            _raise_write_fault(tmp, inner.stat().st_size)
            raise OutputError(f"{target}: the USDZ package ends before its zip directory; this is a bug, please report it")
        _fix_zip_times(tmp)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _cut_short(path: Path) -> bool:
    """Whether a zip ends anywhere but right after its end-of-directory record (which USD writes last)."""
    data = path.read_bytes()
    end = data.rfind(b"PK\x05\x06")
    return end < 0 or len(data) < end + 22 or end + 22 + struct.unpack_from("<H", data, end + 20)[0] != len(data)


def _raise_write_fault(path: Path, size: int) -> None:
    """Raise the ``OSError`` that stops ``size`` more bytes being written to ``path``, if any.

    usd-core's packager reports success when its writes fail (a full disk, the
    file-size limit) and leaves the package cut short: writing what it could not
    shows why. The file is a temporary one, removed with the failure.
    """
    chunk = bytes(min(size, 1 << 20))
    with open(path, "ab") as stream:
        for _ in range(0, size, len(chunk) or 1):
            stream.write(chunk)
        stream.flush()
        os.fsync(stream.fileno())


def _fix_zip_times(path: Path) -> None:
    """Overwrite the modification times a zip records with a fixed one.

    USD's zip writer stamps members with the time of writing (or a file's mtime),
    which would make two runs differ. The times sit at fixed offsets of the local
    and central headers, so they are patched in place: sizes, offsets and the
    64-byte data alignment USDZ requires stay as USD wrote them.
    """
    data = bytearray(path.read_bytes())
    end = data.rfind(b"PK\x05\x06")
    if end < 0:
        raise OutputError(f"{path}: the USDZ package has no zip directory; this is a bug, please report it")
    count, _, offset = struct.unpack_from("<HII", data, end + 10)
    fixed = struct.pack("<HH", *_ZIP_TIME_DATE)
    for _ in range(count):
        if data[offset : offset + 4] != b"PK\x01\x02":
            raise OutputError(f"{path}: unexpected zip directory entry in the USDZ package; this is a bug, please report it")
        name_len, extra_len, comment_len = struct.unpack_from("<HHH", data, offset + 28)
        (local,) = struct.unpack_from("<I", data, offset + 42)
        data[offset + 12 : offset + 16] = fixed
        data[local + 10 : local + 14] = fixed
        offset += 46 + name_len + extra_len + comment_len
    path.write_bytes(bytes(data))


def _flattened(source: Path, animations: Sequence[BlendshapeAnimation], stage: Usd.Stage, provenance: Mapping[str, Any]) -> Sdf.Layer:
    # Composed in memory, where a relative sublayer would be anchored to the working folder.
    sublayer = Path(os.path.abspath(source)).as_posix()
    over = _build_layer(sublayer, animations, stage, provenance,
                        f"Generated by pikupiku-usd: {source.name} flattened, with detailed blendShapeWeights")
    with reading(source, "the stage to flatten it"):  # flattening reads every value, damaged ones too
        layer = Usd.Stage.Open(over).Flatten(addSourceFileComment=False)
    data = dict(stage.GetRootLayer().customLayerData)
    data[PROVENANCE_KEY] = over.customLayerData[PROVENANCE_KEY]
    layer.customLayerData = data
    return layer


def _flattened_review(source: Path, animations: Sequence[BlendshapeAnimation], stage: Usd.Stage, provenance: Mapping[str, Any]) -> Sdf.Layer:
    """The flattened output with the review variant: each side's weights inside its variant (``_usd_variant``)."""
    layer = _flattened(source, animations, stage, provenance)
    with reading(source, "the stage to flatten it"):
        blocked = stage.Flatten(addSourceFileComment=False)
    review.move_weights_into_variants(layer, blocked, [a.location["prim_path"] for a in animations])
    layer.documentation = (f"Generated by pikupiku-usd: {source.name} flattened, blocked and detailed blendShapeWeights "
                           f"in the variant set {review.VARIANT_SET!r}")
    return layer


def write_file(
    target: Path,
    source: Path,
    stage: Usd.Stage,
    animations: Sequence[BlendshapeAnimation],
    provenance: Mapping[str, Any],
    flatten: bool,
    variant: bool = False,
) -> None:
    """Build the output layer from the opened ``source`` stage and write it to ``target`` atomically.

    ``variant``: with the review variant set (``_usd_variant``).
    """
    _check_animations(target, source, animations, stage)
    sublayer = _sublayer_path(source, target) if not flatten else Path(os.path.abspath(source)).as_posix()
    check_asset_path(sublayer, path=target, source=source)
    if flatten:
        build = _flattened_review if variant else _flattened
        layer = build(source, animations, stage, provenance)
    elif variant:
        review.check_referenceable(source, target, stage, [a.location["prim_path"] for a in animations])
        layer = _build_layer(sublayer, animations, stage, provenance,
                             f"Generated by pikupiku-usd: {source.name} referenced, blocked and detailed blendShapeWeights "
                             f"in the variant set {review.VARIANT_SET!r}", variant=True)
    else:
        layer = _build_layer(sublayer, animations, stage, provenance,
                             f"Generated by pikupiku-usd: detailed blendShapeWeights over {source.name}")
    with atomic_output(target) as tmp:
        if target.suffix.lower() == ".usdz":
            _package_usdz(layer, tmp, target)
        else:
            _export(layer, tmp, target)
