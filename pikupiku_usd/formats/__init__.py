"""Format adapters, dispatched by file extension.

Each adapter module has ``read(path, *, fps=None) -> list[BlendshapeAnimation]``,
``write(path, animations, *, source, provenance, flatten=False) -> None`` (the glTF
adapter also takes ``allow_external_uris``) and ``read_provenance(path) -> dict | None``.
Only the adapters import ``pxr``; they are imported lazily, so a glTF run does not pay
for loading USD.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

from ..errors import InputError, OutputError
from ..model import BlendshapeAnimation

if TYPE_CHECKING:
    from ..mesh import BlendshapeMesh

#: Key of the provenance record in an output (USD ``customLayerData``, glTF ``asset.extras``).
PROVENANCE_KEY = "pikupiku_usd"

#: extension -> (family, adapter module); the one list of supported extensions
ADAPTERS: dict[str, tuple[str, str]] = {
    ".usda": ("USD", "usd"),
    ".usdc": ("USD", "usd"),
    ".usd": ("USD", "usd"),
    ".usdz": ("USD", "usd"),
    ".gltf": ("glTF", "gltf"),
    ".glb": ("glTF", "gltf"),
}


#: leading bytes of the files the adapters read -> family (a .gltf is JSON: nothing to sniff)
MAGIC: tuple[tuple[bytes, str], ...] = (
    (b"PXR-USDC", "USD"),
    (b"#usda", "USD"),
    (b"PK\x03\x04", "USD"),  # usdz is a zip archive
    (b"glTF", "glTF"),
)


def supported_extensions() -> str:
    return ", ".join(ADAPTERS)


def sniff_family(head: bytes) -> str | None:
    """The family ("USD" or "glTF") a file's first bytes show, or None (for a hint when its extension is unknown)."""
    return next((family for magic, family in MAGIC if head.startswith(magic)), None)


def family_of(path: str | os.PathLike, *, error: type = InputError) -> str:
    """The format family ("USD" or "glTF") of a path, by its extension."""
    ext = Path(path).suffix.lower()
    if ext not in ADAPTERS:
        raise error(
            f"{path}: unknown file extension {ext or '(none)'!r}; supported: {supported_extensions()}"
        )
    return ADAPTERS[ext][0]


def _adapter(path: str | os.PathLike, *, error: type = InputError):
    family_of(path, error=error)
    return importlib.import_module(f".{ADAPTERS[Path(path).suffix.lower()][1]}", __name__)


def _uri_options(path: str | os.PathLike, allow_external_uris: bool) -> dict[str, Any]:
    # glTF buffers and images named by uri; USD resolves its own references. (path's extension is known.)
    return {"allow_external_uris": allow_external_uris} if ADAPTERS[Path(path).suffix.lower()][0] == "glTF" else {}


def read(path: str | os.PathLike, *, fps: float | None = None, allow_external_uris: bool = False) -> list[BlendshapeAnimation]:
    """Read every blendshape weight animation of a file.

    ``allow_external_uris``: read glTF buffers and images outside the file's folder
    and files that are not regular files (ignored for USD).
    """
    if not Path(path).is_file():
        raise InputError(f"{path}: no such file; check the path")
    return _adapter(path).read(path, fps=fps, **_uri_options(path, allow_external_uris))


def read_meshes(
    path: str | os.PathLike, animations: Sequence[BlendshapeAnimation] | None = None, *, allow_external_uris: bool = False
) -> "list[BlendshapeMesh]":
    """The meshes (rest points, triangles, colours, blend shapes) that the file's animations drive.

    ``animations`` are those :func:`read` gave for ``path`` (read again when omitted); each mesh
    names the ones that drive it. A file without such a mesh gives an empty list.
    """
    if animations is None:
        animations = read(path, allow_external_uris=allow_external_uris)
    family = family_of(path)
    module = importlib.import_module(f".{'usd' if family == 'USD' else 'gltf'}_mesh", __name__)
    return module.read_meshes(path, list(animations), **_uri_options(path, allow_external_uris))


def read_provenance(path: str | os.PathLike) -> dict | None:
    """The provenance record this tool wrote into a file (under :data:`PROVENANCE_KEY`), or None.

    None as well when the file does not exist, has an extension no adapter reads,
    cannot be parsed, or its adapter cannot read provenance.
    """
    if Path(path).suffix.lower() not in ADAPTERS or not Path(path).is_file():
        return None
    reader = getattr(_adapter(path), "read_provenance", None)
    return reader(path) if reader is not None else None


def check_families(source: str | os.PathLike, path: str | os.PathLike) -> None:
    """Refuse an output of another format family than its input (USD in, glTF out)."""
    in_family = family_of(source)
    out_family = family_of(path, error=OutputError)
    if out_family != in_family:
        raise OutputError(
            f"{path}: cannot write a {out_family} file from the {in_family} input {source} (converting between "
            f"families is not supported); give an output with a {in_family} extension "
            f"({', '.join(e for e, (f, _) in ADAPTERS.items() if f == in_family)})"
        )


def check_variant(path: str | os.PathLike) -> None:
    """Refuse the review variant (``write(..., variant=True)``) for an output that is not USD."""
    family = family_of(path, error=OutputError)
    if family != "USD":
        raise OutputError(
            f"{path}: --variant authors a USD variant set and a {family} file has none; "
            f"write a USD output ({', '.join(e for e, (f, _) in ADAPTERS.items() if f == 'USD')}) or leave out --variant"
        )


def write(path: str | os.PathLike, animations: Sequence[BlendshapeAnimation], *, source: str | os.PathLike, **options: Any) -> None:
    """Write ``animations`` (as read from ``source``, with new weights) to a new file ``path``.

    ``options`` are the adapters' keyword arguments: ``provenance`` (a JSON-compatible
    mapping recorded in the output), ``flatten`` (USD: one self-contained stage),
    ``variant`` (USD: the review variant set, refused for glTF by :func:`check_variant`)
    and ``allow_external_uris`` (glTF: as in :func:`read`; ignored for USD).
    """
    check_families(source, path)
    if options.pop("variant", False):
        check_variant(path)
        options["variant"] = True
    options.update(_uri_options(path, bool(options.pop("allow_external_uris", False))))
    _adapter(path, error=OutputError).write(path, animations, source=source, **options)
