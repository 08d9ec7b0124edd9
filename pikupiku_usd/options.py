"""Per-channel options, defined once.

Two frozen dataclasses name every option a channel can be given, with its default and
its one-line description: :class:`SamplerOptions`, the keyword arguments of the pure
sampler (:mod:`pikupiku_usd.sampler`), and :class:`ChannelPolicy`, what the pipeline
decides around it (how strongly the result is blended in). The sampler's keyword
defaults, the CLI's flags and help, the map table's ``defaults:`` and per-channel
entries, the provenance and the report all take the names, defaults and descriptions
from their fields. Options are layered (package defaults, the map's ``defaults:``, the
command line, the channel's own entry: later wins) by :func:`layered`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Mapping

#: Divisor of the default Gaussian width: ``sigma = window / 6.4`` (docs/algorithm.md).
SIGMA_DIVISOR = 6.4

#: The sampler's modes: ``lively`` (docs/algorithm.md, "Lively mode") and the paper's four steps.
MODES = ("lively", "paper")
#: ``range`` values: scale the reference up to the blocked curve, or use it as recorded.
RANGES = ("match", "reference")
#: The default of ``range`` in each mode.
RANGE_BY_MODE = {"lively": "match", "paper": "reference"}
#: Versions of lively mode's rules (docs/algorithm.md): 3 (rules 1-8) and 4 (adds rules 9-12: the guard's tenure
#: drawn at every step, drift removal, the roughness match); ``lively: 3`` gives version 3's output bit for bit.
LIVELY_VERSIONS = (3, 4)
#: The default version of lively mode's rules.
LIVELY_DEFAULT = 4
#: Options that only lively mode has; giving one with ``mode: paper`` is an error.
LIVELY_ONLY = ("guard", "band", "lively")
#: Options of coupled twins only (:func:`pikupiku_usd.sampler.detail_twins`), not of one channel.
TWIN_ONLY = ("couple_tolerance",)
#: ``coverage`` values: leave a channel the references do not cover as blocked, or detail it anyway.
COVERAGES = ("skip", "detail")
#: ``couple`` values: detail left/right twins together where their blocking agrees, or each alone.
COUPLINGS = ("twins", "none")
#: The default of ``couple`` in each mode (paper mode details every channel alone).
COUPLE_BY_MODE = {"lively": "twins", "paper": "none"}
#: ``fallback`` values: detail a channel the references leave as blocked against the built-in take, or leave it.
BUILT_IN_FALLBACK = "builtin"
FALLBACKS = (BUILT_IN_FALLBACK, "none")
#: How ``max_trace`` and ``max_loops`` are turned off (in the map and on the command line).
OFF = "none"
#: The options ``none`` (:data:`OFF`) turns off.
OFF_ABLE = ("max_trace", "max_loops")
#: Lively version 4's rule 12: a channel whose worst hold run exceeds ``max_loops`` is drawn at most this many times in all.
MAX_DRAWS = 8

#: Base random seed of a run; per-channel seeds are derived from it and the channel's name.
DEFAULT_SEED = 0


def _option(default: Any, help: str) -> Any:
    return field(default=default, metadata={"help": help})


@dataclass(frozen=True, kw_only=True)
class SamplerOptions:
    """Options of :func:`pikupiku_usd.sampler.detail` for one channel.

    ``None`` in ``sigma``, ``guard``, ``range`` and ``lively`` means "the default that follows from
    the other options" (see :meth:`effective`); ``band`` None is off.
    """

    window: int = _option(15, "sampling window N in frames, odd, >= 3")
    alpha: float = _option(0.9, "weight of the synthesized part of the window, 0..1")
    sigma: float | None = _option(None, "Gaussian falloff width (default window / 6.4)")
    k: int = _option(1, "draw among the k nearest patches (1: the nearest)")
    mode: str = _option("lively", "lively (cut window, guard, level match, twins) or paper (the paper's four steps)")
    guard: int | None = _option(None, "lively: frames during which a copied reference frame is not copied again (default window, 0 off)")
    range: str | None = _option(None, "match (bring the reference to the blocked levels) or reference (default: match in lively, reference in paper)")
    band: float | None = _option(None, "lively: keep patches whose centre is within this of the blocked value (default off)")
    lively: int | None = _option(None, "lively: version of the rules, 4 (randomised guard tenure, drift removal, roughness match) or 3 (version 3 exactly) (default 4)")
    couple_tolerance: float = _option(0.05, "twins: a frame is detailed jointly where the blocked twins are this close over the window ahead")
    seed: int | None = _option(None, "seed of the random draws: k > 1 and lively 4's guard tenure (None: fresh entropy for k > 1 in paper mode and lively 3; 0 in lively 4)")

    def as_kwargs(self) -> dict[str, Any]:
        """The fields as keyword arguments of :func:`pikupiku_usd.sampler.detail` (one channel)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in TWIN_ONLY}

    def twin_kwargs(self) -> dict[str, Any]:
        """The fields as keyword arguments of :func:`pikupiku_usd.sampler.detail_twins`."""
        return self.record()

    def record(self) -> dict[str, Any]:
        """Every field by name (the report, the provenance)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def effective(self, frames: int | None = None) -> "SamplerOptions":
        """The options as the sampler applies them to a curve of ``frames`` frames.

        The window shrinks to the largest odd one that fits a shorter curve; ``sigma``,
        ``guard``, ``range`` and ``lively`` take the defaults that follow from the window and the mode.
        """
        window = self.window
        if frames is not None and frames < window:
            window = max(frames if frames % 2 == 1 else frames - 1, 0)
        return dataclasses.replace(
            self,
            window=window,
            sigma=float(window) / SIGMA_DIVISOR if self.sigma is None else self.sigma,
            guard=(window if self.guard is None else self.guard) if self.mode == "lively" else None,
            range=RANGE_BY_MODE.get(self.mode, "match") if self.range is None else self.range,
            lively=(LIVELY_DEFAULT if self.lively is None else self.lively) if self.mode == "lively" else None,
        )


@dataclass(frozen=True, kw_only=True)
class ChannelPolicy:
    """What the pipeline decides for one channel around the sampler's output (docs/algorithm.md rules 6-8)."""

    strength: float = _option(1.0, "blend of the result: 1 the detailed curve, 0 the blocked curve")
    coverage: str = _option("skip", "skip: leave a channel the references do not move (or need scaled > 3x) as blocked; detail: detail it anyway")
    max_trace: float | None = _option(0.15, "restore a channel whose RMS distance to the blocking exceeds this fraction of its range ('none': off)")
    max_loops: float | None = _option(0.65, f"lively 4: draw again a channel (a coupled twin pair together) whose worst hold run's periodicity exceeds this, with derived seeds, up to {MAX_DRAWS} draws in all, keeping the least periodic ('none': off)")
    couple: str | None = _option(None, "twins: detail left/right twins together where their blocking agrees; none: each alone (default: twins in lively, none in paper)")
    fallback: str = _option(BUILT_IN_FALLBACK, "builtin: detail a channel the references leave as blocked (still, scale, trace) once more against the built-in take; none: leave it")

    def effective(self, mode: str) -> "ChannelPolicy":
        """The policy with ``couple``'s default for ``mode`` resolved."""
        return dataclasses.replace(self, couple=COUPLE_BY_MODE.get(mode, "none") if self.couple is None else self.couple)

    def record(self) -> dict[str, Any]:
        """Every field by name (the report, the provenance)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


_FIELDS = (*dataclasses.fields(SamplerOptions), *dataclasses.fields(ChannelPolicy))
#: The options a map entry, the map's ``defaults:`` and the CLI may set, in field order.
OPTION_NAMES: tuple[str, ...] = tuple(f.name for f in _FIELDS if f.name != "seed")
#: Those of :class:`SamplerOptions` and those of :class:`ChannelPolicy`.
SAMPLER_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(SamplerOptions) if f.name != "seed")
POLICY_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(ChannelPolicy))
#: The package defaults, by name.
DEFAULTS: Mapping[str, Any] = {f.name: f.default for f in _FIELDS}
#: One-line descriptions, by name (CLI help, map hints).
HELP: Mapping[str, str] = {f.name: f.metadata["help"] for f in _FIELDS}
#: Blend of the result: 1 is the sampler's output, 0 the blocked curve.
DEFAULT_STRENGTH = DEFAULTS["strength"]


def layered(*layers: Mapping[str, Any] | None, seed: int | None = None) -> tuple[SamplerOptions, ChannelPolicy]:
    """A channel's options from layers of overrides (None for an empty layer), the later winning.

    Every key present counts, None included (``sigma: null`` in a map asks for the
    default); a caller whose layer uses None for "not given" (the CLI) drops those keys.
    ``max_trace: none`` and ``max_loops: none`` (:data:`OFF`) turn the trace guard and the re-draws off, as None does. Keys not in
    :data:`OPTION_NAMES` are ignored.
    """
    merged: dict[str, Any] = {}
    for layer in layers:
        if layer:
            merged.update({k: v for k, v in layer.items() if k in OPTION_NAMES})
    for name in OFF_ABLE:
        if merged.get(name) == OFF:
            merged[name] = None
    sampler = SamplerOptions(**{k: v for k, v in merged.items() if k in SAMPLER_NAMES}, seed=seed)
    return sampler, ChannelPolicy(**{k: v for k, v in merged.items() if k in POLICY_NAMES})
