"""The blendshape -> FACS Action Unit map table (``facs_map.yaml``).

The YAML is validated against ``schemas/facs_map.schema.json`` (shipped in the
package and loaded with :mod:`importlib.resources`); errors name the file, the line,
the YAML path and the fix. A loaded :class:`FacsMap` turns the channel names of an
animation into a :class:`ChannelPlan` per channel: which action unit it follows,
which reference curves it may draw on, and the sampler options it uses.

Option precedence, lowest first: the package defaults (:mod:`pikupiku_usd.options`),
the map's ``defaults:``, options given on the command line, a channel's own entry.
"""

from __future__ import annotations

import difflib
import json
import math
import warnings
import os
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import jsonschema
import numpy as np

from . import _safe_yaml, options as opts
from .errors import MappingError, PikupikuWarning
from .options import ChannelPolicy, SamplerOptions

SCHEMA_RESOURCE = "schemas/facs_map.schema.json"

_EXPONENT_RE = re.compile(r"^[-+]?([0-9]+\.?[0-9]*|\.[0-9]+)[eE][-+]?[0-9]+$")
_SIDE_RE = re.compile(r"(?:[_.\-](l|left|r|right)|(left|right))$")


def load_schema() -> dict:
    """The JSON Schema of the map table, as shipped with the package."""
    text = resources.files("pikupiku_usd").joinpath(SCHEMA_RESOURCE).read_text(encoding="utf-8")
    return json.loads(text)


def normalize_name(name: str) -> str:
    """The key under which channel names match in ``match: normalized`` mode.

    Case is ignored, a USD namespace prefix (``Model:Mesh:browDownLeft``) is dropped,
    separators are dropped, and a side suffix is spelled one way, so that ARKit's
    ``browDownLeft``, three.js facecap's ``browDown_L`` and Live Link Face's
    ``BrowDownLeft`` meet. A bare trailing ``l``/``r`` without a separator is left
    alone (``mouthFunnel`` is not a left-side shape).
    """
    base = name.rsplit(":", 1)[-1].lower()
    m = _SIDE_RE.search(base)
    side = ""
    if m:
        word = m.group(1) or m.group(2)
        side = "left" if word in ("l", "left") else "right"
        base = base[: m.start()]
    return re.sub(r"[^0-9a-z]", "", base) + side


@dataclass(frozen=True)
class ChannelEntry:
    """One ``channels:`` entry of the map table (``line``: where it stands in the YAML, if known)."""

    action_unit: str | None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    line: int | None = None


#: The action units FACS defines (Ekman, Friesen & Hager 2002): 1-46 but 3 and 40,
#: head positions 51-58, eye positions 61-66.
FACS_ACTION_UNITS = frozenset(
    [1, 2, *range(4, 40), *range(41, 47), *range(51, 59), *range(61, 67)]
)

#: How close (difflib ratio of normalized names) a name must be to count as a likely typo.
TYPO_CUTOFF = 0.8


def closest(name: str, candidates: Iterable[str], key: Callable[[str], str] = str) -> str | None:
    """The candidate whose ``key`` is nearest ``key(name)`` (a likely typo of it), or None."""
    by_key: dict[str, str] = {}
    for c in candidates:
        by_key.setdefault(key(c), c)
    found = difflib.get_close_matches(key(name), list(by_key), n=1, cutoff=TYPO_CUTOFF)
    return by_key[found[0]] if found else None


def _nearest_action_units(code: int) -> str:
    below = max((a for a in FACS_ACTION_UNITS if a < code), default=None)
    above = min((a for a in FACS_ACTION_UNITS if a > code), default=None)
    return " or ".join(f"AU{a:02d}" for a in (below, above) if a is not None)


@dataclass(frozen=True)
class ReferenceSpec:
    """One reference motion file named by the map or the command line."""

    path: Path
    min_confidence: float | None = None
    source_fps: float | None = None


@dataclass(frozen=True)
class ChannelPlan:
    """How one channel of an animation is detailed."""

    channel: str
    action_unit: str | None
    options: SamplerOptions
    policy: ChannelPolicy
    #: the map key that matched the channel (it may differ in spelling)
    map_key: str

    @property
    def strength(self) -> float:
        return self.policy.strength

    def reference_names(self) -> tuple[str, ...]:
        """Names of reference curves this channel may draw on: its AU and itself."""
        return tuple(n for n in (self.action_unit, self.channel) if n)


@dataclass(frozen=True)
class MapPlan:
    """The map applied to the channel names of one animation."""

    detailed: tuple[ChannelPlan, ...]
    #: channels left as they are, with the reason ("null in map" or "not in map")
    untouched: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class FacsMap:
    """A loaded, validated map table.

    Parameters
    ----------
    path : Path or None
        The YAML file (None for a map built in code).
    channels : Mapping[str, ChannelEntry or None]
        Map keys as written; None means "listed on purpose, left untouched".
    defaults : Mapping[str, Any]
        The ``defaults:`` options (names as in :data:`pikupiku_usd.options.OPTION_NAMES`).
    references : tuple of ReferenceSpec
        Reference files, already resolved relative to the YAML file.
    unmapped : {"keep", "error"}
    match : {"normalized", "exact"}
    idle_channels : {"keep", "detail"}
        Whether mapped channels that stay at 0 throughout are detailed.
    """

    path: Path | None
    channels: Mapping[str, ChannelEntry | None]
    defaults: Mapping[str, Any] = field(default_factory=dict)
    references: tuple[ReferenceSpec, ...] = ()
    unmapped: str = "keep"
    match: str = "normalized"
    idle_channels: str = "keep"

    #: how messages name the map (its path, or "<map>")
    label: str = "<map>"

    def key_of(self, name: str) -> str:
        return normalize_name(name) if self.match == "normalized" else name

    def _index(self) -> dict[str, str]:
        index: dict[str, str] = {}
        for key in self.channels:
            nk = self.key_of(key)
            if nk in index:
                raise MappingError(
                    f"{self.label}: channels {index[nk]!r} and {key!r} are the same name under 'match: normalized'; "
                    f"remove one of them or set 'match: exact'"
                )
            index[nk] = key
        return index

    def plan(
        self, channels: Sequence[str], *, cli_options: Mapping[str, Any] | None = None, animation: str = ""
    ) -> MapPlan:
        """Decide, for the channel names of one animation, what is detailed and how.

        Raises
        ------
        MappingError
            With ``unmapped: error`` and a channel the map does not list, or when two
            input channels fall on one map entry under normalized matching.
        """
        index = self._index()
        given = {k: v for k, v in (cli_options or {}).items() if v is not None}
        detailed: list[ChannelPlan] = []
        untouched: list[tuple[str, str]] = []
        claimed: dict[str, str] = {}
        where = f" in {animation}" if animation else ""
        for channel in channels:
            key = index.get(self.key_of(channel))
            if key is None:
                if self.unmapped == "error":
                    typo = closest(channel, (k for k in self.channels if k not in claimed), key=self.key_of)
                    hint = (
                        f"; the map's {typo!r} (line {self.channels[typo].line if self.channels[typo] else '?'}) "
                        f"looks like a typo of it: correct its spelling"
                        if typo is not None
                        else f"; add '{channel}: AUxx' (or '{channel}: null' to leave it untouched) under channels"
                    )
                    raise MappingError(
                        f"{self.label}: channel {channel!r}{where} is not in the map and 'unmapped: error' is set{hint}"
                    )
                untouched.append((channel, "not in map"))
                continue
            if key in claimed:
                raise MappingError(
                    f"{self.label}: channels {claimed[key]!r} and {channel!r}{where} both match map entry {key!r}; "
                    f"set 'match: exact' and list them separately"
                )
            claimed[key] = channel
            entry = self.channels[key]
            if entry is None:
                untouched.append((channel, "null in map"))
                continue
            options, policy = opts.layered(self.defaults, given, entry.overrides)
            self._check_mode(options, policy, key)
            detailed.append(
                ChannelPlan(channel=channel, action_unit=entry.action_unit, options=options, policy=policy, map_key=key)
            )
        return MapPlan(detailed=tuple(detailed), untouched=tuple(untouched))

    def _check_mode(self, options: SamplerOptions, policy: ChannelPolicy, key: str) -> None:
        """Lively-only options with ``mode: paper`` are an error, said here with the map's words."""
        if options.mode != "paper":
            return
        given = [name for name in opts.LIVELY_ONLY if getattr(options, name) is not None]
        if policy.couple == "twins":
            given.append("couple twins")
        if given:
            raise MappingError(
                f"{self.label}: channels.{key}: {', '.join(given)} given with mode paper (from the map's defaults, "
                f"the command line or the entry); {' and '.join(given)} belong to lively mode: remove them or use mode lively"
            )

    def typos(self, all_channels: Sequence[str], missing: Sequence[str]) -> list[tuple[str, str]]:
        """``(map key, input channel)`` for the ``missing`` keys that look like a misspelt input channel."""
        taken = {self.key_of(k) for k in self.channels}
        free = [c for c in all_channels if self.key_of(c) not in taken]
        pairs = []
        for key in missing:
            near = closest(key, free, key=self.key_of)
            if near is not None:
                pairs.append((key, near))
        return pairs

    def line_of(self, key: str) -> str:
        """``label:line`` of a channel entry, for messages."""
        entry = self.channels.get(key)
        line = entry.line if entry is not None else None
        return f"{self.label}:{line}" if line is not None else self.label

    def missing_from(self, all_channels: Iterable[str]) -> list[str]:
        """Mapped keys that match none of the given channel names (a warning, not an error).

        Entries mapped to null are left out: leaving a channel untouched needs no channel.
        """
        present = {self.key_of(c) for c in all_channels}
        return [key for key, entry in self.channels.items() if entry is not None and self.key_of(key) not in present]


#: why an idle channel is left as it is
IDLE_REASON = "idle, 0 throughout"


def skips_idle(facs_map: FacsMap, blocked: np.ndarray) -> bool:
    """Whether a mapped channel is left alone because the animator never moved it.

    glTF keys every morph target in a weights animation, so most channels of a
    blocked glTF face are 0 throughout; detailing them would make shapes twitch that
    the animator did not ask for. ``idle_channels: detail`` in the map turns this off.
    """
    return facs_map.idle_channels == "keep" and not np.any(blocked)


# --- loading -----------------------------------------------------------------------


def _most_relevant(error: jsonschema.ValidationError) -> jsonschema.ValidationError:
    """Descend into a oneOf failure to the branch meant for the instance's type."""
    while error.validator == "oneOf" and error.context:
        branches: dict[int, list[jsonschema.ValidationError]] = {}
        for sub in error.context:
            branches.setdefault(sub.relative_schema_path[0], []).append(sub)
        meant = [
            errs for errs in branches.values()
            if not any(e.validator == "type" and not e.relative_path for e in errs)
        ]
        if len(meant) != 1:
            break
        # A wrong type first: for a string, 'not multipleOf 2' fails too ("is even").
        error = min(meant[0], key=lambda e: (-len(e.path), e.validator != "type", str(e.validator)))
    return error


_HINTS = {
    "window": f"use an odd whole number of frames, at least 3 (for example {opts.DEFAULTS['window']})",
    "alpha": f"use a number from 0 to 1 (for example {opts.DEFAULTS['alpha']})",
    "strength": "use a number from 0 to 1 (1 = fully detailed, 0 = the blocked curve)",
    "k": "use a whole number, at least 1",
    "sigma": f"use a positive number, or null for window / {opts.SIGMA_DIVISOR:g}",
    "mode": f"use {' or '.join(repr(m) for m in opts.MODES)}",
    "guard": "use a whole number of frames, at least 0 (0 turns the guard off), or null for the window size",
    "range": "use 'match', 'reference', or null for the mode's default",
    "band": "use a positive number (weight units), or null for no band",
    "couple_tolerance": "use a number >= 0 (weight units), for example 0.05",
    "coverage": "use 'skip' or 'detail'",
    "max_trace": "use a positive number (a fraction of the channel's range, for example 0.15), or 'none' to turn the check off",
    "max_loops": "use a number above 0 and at most 1 (a periodicity, for example 0.6), or 'none' to turn the re-draws off",
    "couple": "use 'twins', 'none', or null for the mode's default",
    "fallback": "use 'builtin' (detail what the references leave against the built-in take) or 'none'",
    "unmapped": "use 'keep' or 'error'",
    "match": "use 'normalized' or 'exact'",
    "idle_channels": "use 'keep' or 'detail'",
    "version": "write 'version: 1'",
    "min_confidence": "use a number from 0 to 1",
}


def _describe(error: jsonschema.ValidationError) -> str:
    path = list(error.absolute_path)
    last = path[-1] if path else None
    inst = error.instance
    if error.validator == "pattern" and path[:1] == ["channels"] and last not in opts.OFF_ABLE:
        return f"{inst!r} is not an action unit name; write 'AU' and two digits, for example AU01 or AU12"
    if error.validator in ("additionalProperties", "unevaluatedProperties"):
        allowed = sorted((error.schema.get("properties") or {}).keys())
        if error.validator == "unevaluatedProperties":
            # The options come in through $ref, so they are not in this schema's properties.
            allowed = sorted(set(allowed) | set(load_schema()["$defs"]["options"]["properties"]))
        extra = sorted(set(inst) - set(allowed)) if isinstance(inst, dict) else []
        return f"unknown key(s) {', '.join(map(repr, extra))}; allowed here: {', '.join(allowed)}"
    if error.validator == "required":
        return f"{error.message}; add it"
    if error.validator == "oneOf" and path[:1] == ["channels"]:
        return f"{inst!r} is not a channel entry; write an action unit (AU12), null, or a mapping such as {{au: AU12, alpha: 0.85}}"
    hint = _HINTS.get(str(last), "see schemas/facs_map.schema.json")
    if error.validator == "type" and isinstance(inst, str) and _EXPONENT_RE.match(inst):
        hint += "; YAML 1.1 reads 1e-3 as text: write 1.0e-3 (a point and a signed exponent)"
    if error.validator == "not" and last == "window":
        return f"window {inst!r} is even; {hint}"
    return f"{error.message}; {hint}"


def _parse_yaml(text: str, label: str) -> tuple[Any, Any]:
    def fail(line: int | None, problem: str) -> MappingError:
        return MappingError(f"{label}{'' if line is None else f':{line}'}: {problem}")

    return _safe_yaml.parse(text, fail)


def _non_finite(data: Any, path: tuple = ()) -> tuple[list, float] | None:
    """The YAML path and value of the first .nan or .inf in ``data``, or None."""
    if isinstance(data, float) and not math.isfinite(data):
        return list(path), data
    items = data.items() if isinstance(data, dict) else enumerate(data) if isinstance(data, list) else ()
    for key, value in items:
        found = _non_finite(value, (*path, key))
        if found is not None:
            return found
    return None


def _as_options(values: Mapping[str, Any], schema: dict) -> dict[str, Any]:
    """Options as the sampler takes them: a JSON Schema integer may be written 15.0."""
    spec = schema["$defs"]["options"]["properties"]
    return {k: int(v) if spec.get(k, {}).get("type") == "integer" else v for k, v in values.items()}


def load_map(path: str | os.PathLike) -> FacsMap:
    """Read and validate a map table.

    Parameters
    ----------
    path : path-like
        The YAML file. ``references`` in it are resolved relative to its folder.

    Returns
    -------
    FacsMap

    Raises
    ------
    MappingError
        When the file is missing, is not YAML, or breaks the schema; the message names
        the file, the line, the YAML path and the fix.
    """
    path = Path(path)
    try:
        with open(path, "rb") as stream:  # bounded: the path may name a device or a huge file
            data = stream.read(_safe_yaml.MAX_BYTES + 1)
        text = data.decode("utf-8")
    except FileNotFoundError:
        raise MappingError(f"{path}: map file not found; check the --map path") from None
    except IsADirectoryError:
        raise MappingError(f"{path}: is a folder, not a map file; give the YAML file's path") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MappingError(f"{path}: cannot read the map file ({exc}); give a readable UTF-8 YAML file") from None
    return parse_map(text, label=str(path), base=path.parent, path=path)


def parse_map(text: str, *, label: str = "<map>", base: Path | None = None, path: Path | None = None) -> FacsMap:
    """Validate map-table YAML text (see :func:`load_map`)."""
    data, root = _parse_yaml(text, label)
    if not isinstance(data, dict):
        raise MappingError(f"{label}: the map must be a YAML mapping with 'version: 1' and 'channels:'; see sample_assets/facs_map.yaml")
    schema = load_schema()
    validator = jsonschema.Draft202012Validator(schema)
    errors = sorted(validator.iter_errors(data), key=lambda e: (_safe_yaml.line_of(root, list(e.absolute_path)) or 0, list(map(str, e.absolute_path))))
    if errors:
        error = _most_relevant(errors[0])
        where = list(error.absolute_path)
        line = _safe_yaml.line_of(root, where)
        more = f" (and {len(errors) - 1} more problem(s))" if len(errors) > 1 else ""
        raise MappingError(f"{label}:{line}: {_safe_yaml.yaml_path(where)}: {_describe(error)}{more}")
    found = _non_finite(data)
    if found is not None:
        # .nan passes the schema's bounds (every comparison with nan is false).
        where, value = found
        hint = _HINTS.get(str(where[-1]), "see schemas/facs_map.schema.json")
        raise MappingError(f"{label}:{_safe_yaml.line_of(root, where)}: {_safe_yaml.yaml_path(where)}: {value} is not a finite number; {hint}")

    channels: dict[str, ChannelEntry | None] = {}
    for name, value in data["channels"].items():
        line = _safe_yaml.line_of(root, ["channels", name])
        if value is None:
            channels[str(name)] = None
            continue
        if isinstance(value, str):
            entry = ChannelEntry(action_unit=value, line=line)
        else:
            value = dict(value)
            au = value.pop("au", None)
            entry = ChannelEntry(action_unit=au, overrides=_as_options(value, schema), line=line)
        channels[str(name)] = entry
        if entry.action_unit is not None and int(entry.action_unit[2:]) not in FACS_ACTION_UNITS:
            warnings.warn(
                f"{label}:{line}: channels.{name}: {entry.action_unit} is not a FACS action unit; did you mean "
                f"{_nearest_action_units(int(entry.action_unit[2:]))}? (as written it draws only on reference "
                f"curves named {entry.action_unit} or {name})",
                PikupikuWarning,
                stacklevel=3,
            )

    base = base if base is not None else Path(".")
    references = []
    for item in data.get("references", []) or []:
        spec = {"path": item} if isinstance(item, str) else dict(item)
        ref_path = Path(spec.pop("path"))
        references.append(ReferenceSpec(path=ref_path if ref_path.is_absolute() else base / ref_path, **spec))

    return FacsMap(
        path=path,
        channels=channels,
        defaults=_as_options(data.get("defaults") or {}, schema),
        references=tuple(references),
        unmapped=data.get("unmapped", "keep"),
        match=data.get("match", "normalized"),
        idle_channels=data.get("idle_channels", "keep"),
        label=label,
    )

