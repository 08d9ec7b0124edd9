"""USD adapter: ``SkelAnimation`` blendshape weights in, a non-destructive layer out.

Reading
-------
The composed stage is opened (``.usda``, ``.usdc``, ``.usd`` in either encoding,
``.usdz``). Every ``UsdSkel.Animation`` prim reached by the default traversal
(active, loaded, defined, not inside an instance) whose ``blendShapes`` is authored
and whose ``blendShapeWeights`` has time samples is one animation. A
``blendShapeWeights`` that holds only a default (static) value is not an
animation and is skipped; when nothing is left, the error lists every
SkelAnimation prim found and why it was skipped.

Frame grid
    ``tcps`` is the stage's ``timeCodesPerSecond`` (the stage API applies USD's
    fallbacks: ``framesPerSecond`` when only that is authored, else 24). The
    frame rate is the ``fps`` argument, else the authored ``framesPerSecond``,
    else ``tcps`` itself (one frame per time code). The last rule deliberately
    differs from USD's playback fallback of 24 fps: a file that authors
    ``timeCodesPerSecond = 30`` but no ``framesPerSecond`` (the usd-wg
    AnimatedMorphCube) keys every time code, and a 24 fps grid would resample its
    keys off their own times. One frame is ``tcps / fps`` time codes. The grid
    starts at the first authored time sample and steps whole frames up to the
    first frame at or after the last sample, so the whole authored range is
    covered (past the last sample USD holds its value). Every grid frame is
    sampled with ``attr.Get(time)``, i.e. USD's own interpolation (the stage's
    interpolation type, linear by default), so sparse keys become dense curves.
    Authored samples that fall between grid frames (sub-frame keys) are resampled
    like any other curve, with one :class:`~pikupiku_usd.errors.PikupikuWarning`
    per animation that says how many there are and how to keep them (``fps``).

Weights must be finite and fit the schema's ``float[]``: a ``double[]`` value beyond
float range is refused when read (naming the prim, channel and time code), so
``inspect`` and a run agree and nothing unwritable is made. A value USD cannot
decode (a damaged ``.usdc``) is an :class:`~pikupiku_usd.errors.InputError` naming
the attribute, whenever it is read. Reading runs under a memory cap (Linux
``RLIMIT_DATA``: 1 GiB or 64 times the file's size beyond what the process uses), so
a damaged count in a compressed array fails instead of exhausting memory.

``times`` are seconds (time code / tcps). ``location`` keeps the exact time codes
of the grid so the writer authors at exactly the same time codes (no float round
trip through seconds).

Writing
-------
The output is a new root layer that sublayers the input (a path relative to the
output's folder) and authors ``over`` prims down to each SkelAnimation with the
new ``blendShapeWeights`` at every grid frame (full arrays: channels that were not
detailed carry their input values in the animation's weights). The input root
layer's authored stage metadata (:data:`COPIED_METADATA`) is copied, authored
values only: the output root then has the same effective ``timeCodesPerSecond``
as the input root (including USD's fallbacks), so the sublayer is not rescaled
and the new samples land at the input's seconds. Provenance goes into
``customLayerData["pikupiku_usd"]`` (:data:`pikupiku_usd.formats.PROVENANCE_KEY`;
:func:`read_provenance` reads it back).

Weights are written as the schema's ``float[]`` whatever the input authored.

``flatten=True`` writes one self-contained flattened stage instead (the input's
``customLayerData`` is kept beside the provenance). USD's flattening writes asset
paths (textures) as absolute paths and gives schema attributes their schema type;
a ``.usdz`` output packs those assets into the package. A ``.usdz`` output is only
written flattened (a package cannot sublayer a file outside itself); without
``flatten`` it is refused with an :class:`~pikupiku_usd.errors.OutputError`.
A file name USD cannot hold in an asset path (a control character such as a
newline) cannot be sublayered or flattened in: an :class:`~pikupiku_usd.errors.OutputError`
says to rename it; a name that is not UTF-8 cannot be opened at all.
The encoding follows the output's extension: ``.usda`` text, ``.usdc`` and
``.usd`` binary (crate), ``.usdz`` a package holding one ``.usdc``.

``variant=True`` (``--variant``) adds the review variant set ``pikupiku``
(``blocked`` | ``detailed``, detailed selected) to the root prim of each animation,
in the layer output and in the flattened one; the layer output then references the
input's root prims instead of sublayering it, because a sublayer's opinions would
beat the variant (the module ``_usd_variant`` says how and why).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping, Sequence

from .._atomic import check_output_path
from ..errors import InputError, OutputError
from ..model import BlendshapeAnimation
from ._usd_read import read_stage
from ._usd_stage import EXTENSIONS, memory_budget, open_stage, path_text, usd_diagnostics
from ._usd_write import COPIED_METADATA, read_record, write_file

__all__ = ["COPIED_METADATA", "read", "read_provenance", "write"]


def read(path: str | os.PathLike, *, fps: float | None = None, **_: Any) -> list[BlendshapeAnimation]:
    """Read every blendshape weight animation of a USD stage.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.usda``, ``.usdc``, ``.usd`` or ``.usdz`` file.
    fps : float, optional
        Frame rate of the output grid; default the stage's authored
        ``framesPerSecond``, else its ``timeCodesPerSecond``.
    **_
        Options of other adapters (``allow_external_uris``), ignored: a USD stage
        reads the layers it composes.

    Returns
    -------
    list of BlendshapeAnimation
        One per animated ``SkelAnimation``, in stage traversal order; ``name`` is the
        prim path, ``location`` holds the exact time codes of the grid.

    Raises
    ------
    InputError
        The file cannot be opened or a value cannot be read (damaged), it has no
        animated blendshape weights (the message lists the SkelAnimation prims
        found), or a sample has the wrong length, a non-finite weight or one
        beyond float range.

    Warns
    -----
    PikupikuWarning
        Once per animation whose authored samples fall between grid frames, and
        once per distinct warning USD itself reports while reading (such as a
        sublayer it cannot find).
    """
    path = Path(path)
    with usd_diagnostics(path, report=True), memory_budget(path):
        return read_stage(path, fps)


def read_provenance(path: str | os.PathLike) -> dict | None:
    """The provenance record this tool wrote into a USD file, or None.

    None when the file cannot be opened as a USD layer or its root layer's
    ``customLayerData`` has no record under :data:`pikupiku_usd.formats.PROVENANCE_KEY`.
    The record reads back as the JSON value that was written (lists as lists,
    ``None`` as ``None``; numbers in lists as floats).
    """
    path = Path(path)
    try:
        text = path_text(path, error=OutputError, role="output")
    except OutputError:
        return None
    if path.suffix.lower() not in EXTENSIONS or not path.is_file():
        return None
    with usd_diagnostics(path, report=False), memory_budget(path):
        try:
            return read_record(Path(text))
        except InputError:
            return None


def write(
    path: str | os.PathLike,
    animations: Sequence[BlendshapeAnimation],
    *,
    source: str | os.PathLike,
    provenance: Mapping[str, Any],
    flatten: bool = False,
    variant: bool = False,
    **_: Any,
) -> None:
    """Write detailed animations as a new USD layer over ``source``.

    Parameters
    ----------
    path : str or os.PathLike
        The new file: ``.usda`` (text), ``.usdc`` or ``.usd`` (binary), or
        ``.usdz`` (only with ``flatten``). Never the input.
    animations : sequence of BlendshapeAnimation
        Animations returned by :func:`read` of ``source`` (same name, channels,
        frames and location), usually with new ``weights``.
    source : str or os.PathLike
        The input file; it is sublayered (or flattened in), never modified.
    provenance : Mapping
        JSON-compatible record (tool, version, arguments, options, references)
        stored in ``customLayerData["pikupiku_usd"]``; lists that are not all strings
        or all numbers, ``None``, and strings that read as JSON are stored as JSON text.
    flatten : bool
        Write one self-contained flattened stage instead of a layer that
        sublayers ``source``.
    variant : bool
        Author the review variant set ``pikupiku`` (``blocked``: the input's weights,
        ``detailed``: these, selected) on the root prim of each animation; the layer
        output then references the input's root prims instead of sublayering it
        (see the module ``_usd_variant`` for why).

    Raises
    ------
    OutputError
        The output is the input, its folder is missing or not writable, the
        extension is not a USD one, ``.usdz`` without ``flatten``, the animations
        do not match ``source``, USD cannot refer to ``source`` by its name,
        ``variant`` without ``flatten`` on an input whose root prims target each
        other, or writing fails (no partial file is left).
    InputError
        ``source`` cannot be opened or read.
    """
    target = check_output_path(source, path)
    source = Path(source)
    ext = target.suffix.lower()
    if ext not in EXTENSIONS:
        raise OutputError(f"{target}: not a USD output extension {ext or '(none)'!r}; use one of {', '.join(EXTENSIONS)}")
    if ext == ".usdz" and not flatten:
        raise OutputError(
            f"{target}: a .usdz package cannot sublayer the input outside it; pass --flatten or write .usda/.usdc"
        )
    path_text(target, error=OutputError, role="output")
    # USD's warnings about the source were reported when it was read: keep them off stderr.
    with usd_diagnostics(source, report=False), memory_budget(source):
        write_file(target, source, open_stage(source), animations, provenance, flatten, variant)
