"""End to end over every real animation file in ``$PIKUPIKU_REFDATA``: the command line run
in-process on a copy of each file, against real reference recordings, and the output read back.

What must hold, and why (nothing here is copied from the code's own output):

- Exit 0, the input's bytes (and the references' and the map's) are unchanged.
- The output has the input's animations, channels and frame grid.
- Channels the map does not detail keep the input's values (up to float32, the type both
  formats store weights in).
- The sampler copies reference values and never makes new ones (docs/algorithm.md, "What both
  modes share": the choice), so every detailed frame equals a value of the channel's reference curves
  (those named after its AU, and those named after the channel itself), and lies within the
  range of the raw reference columns, read here with :mod:`csv`. It does NOT follow that
  every detailed channel differs from its blocked curve (a curve of reference values could
  come back unchanged); what does follow is that a frame whose blocked value is no reference
  value must change, and that is checked, as is that each file changes somewhere.
- USD: the output root layer sublayers the input by a relative path and holds dense samples
  at exactly the input's time codes; the composed stage returns them (they win over the
  input's), and validation finds nothing the input did not already have.
- glTF: the Khronos glTF-Validator reports 0 errors and no warning code the input lacked.

Expected animations, channels and frames come from ``SOURCES.md`` of the reference data.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import hashlib
import io
import json
import math
import os
import re
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdSkel

from gltf_validator import gltf_validator, new_problems  # noqa: F401  (fixture)
from pikupiku_usd import formats
from pikupiku_usd.cli import main
from pikupiku_usd.errors import PikupikuWarning
from pikupiku_usd.reference import load_reference
from pikupiku_usd.sampler import level_match
from usd_builders import new_validation_errors

pytestmark = pytest.mark.refdata

# Real reference recordings (they stay in $PIKUPIKU_REFDATA; the map names them by absolute path).
OPENFACE_TRUTH = "openface/rldd_trial_truth_004.csv"  # 2443 frames, 29.97 fps, 100 % success
OPENFACE_SEQ = "openface/ofunity_Squence_03.csv"  # 474 frames, 25 fps, 100 % success
LIVE_LINK = "arkit_csv/llf_jmtechart_MySlate_3_Jason_Millers_iPhone.csv"  # 328 rows, 60 fps

#: The 17 intensity columns every OpenFace file has (SOURCES.md, section 1).
OPENFACE_AUS = ("AU01", "AU02", "AU04", "AU05", "AU06", "AU07", "AU09", "AU10", "AU12", "AU14",
                "AU15", "AU17", "AU20", "AU23", "AU25", "AU26", "AU45")

#: ARKit blendshape -> AU, after the public correspondences in issue 2. OpenFace has no AU24
#: intensity, so mouthPress draws only on the Live Link Face curves of the same name.
ARKIT_MAP = {
    "browInnerUp": "AU01",
    "browOuterUpLeft": "AU02", "browOuterUpRight": "AU02",
    "browDownLeft": "AU04", "browDownRight": "AU04",
    "eyeWideLeft": "AU05", "eyeWideRight": "AU05",
    "cheekSquintLeft": "AU06", "cheekSquintRight": "AU06",
    "eyeSquintLeft": "AU07", "eyeSquintRight": "AU07",
    "noseSneerLeft": "AU09", "noseSneerRight": "AU09",
    "mouthUpperUpLeft": "AU10", "mouthUpperUpRight": "AU10",
    "mouthSmileLeft": "AU12", "mouthSmileRight": "AU12",
    "mouthDimpleLeft": "AU14", "mouthDimpleRight": "AU14",
    "mouthFrownLeft": "AU15", "mouthFrownRight": "AU15",
    "mouthShrugLower": "AU17",
    "mouthStretchLeft": "AU20", "mouthStretchRight": "AU20",
    "mouthPressLeft": "AU24", "mouthPressRight": "AU24",
    "jawOpen": "AU26",
    "eyeBlinkLeft": "AU45", "eyeBlinkRight": "AU45",
    "mouthClose": None,  # listed on purpose: left untouched
    "tongueOut": None,
}


@dataclass(frozen=True)
class Case:
    """One real animation file and how the test details it."""

    id: str
    #: the input, relative to $PIKUPIKU_REFDATA; every other file of its folder is copied beside it
    input: str
    output: str
    channels: dict
    references: tuple[str, ...]
    #: (frames, channels) of each animation, from SOURCES.md
    shapes: tuple[tuple[int, int], ...]
    #: regular expressions, one per warning line the run must print (and no other)
    warnings: tuple[str, ...] = ()
    #: copy the input's whole folder (external .bin/.png companions), not only the file
    companions: bool = False


CASES = (
    Case("a2f", "usd/a2f_animation.usd_bsweight.usd", "a2f_detailed.usda", ARKIT_MAP,
         (OPENFACE_TRUTH, OPENFACE_SEQ, LIVE_LINK), ((699, 52),)),
    Case("bakeSkinning", "usd/openusd_bakeSkinning_blendshapes.usda", "bake_detailed.usdc",
         {"targetA": "AU12", "targetB": "AU26", "targetC": "AU45", "targetD": None},
         (OPENFACE_TRUTH,), ((131, 6),)),
    Case("bakeSkinningNormals", "usd/openusd_bakeSkinning_blendshapesWithNormals.usda", "normals_detailed.usda",
         {"twirl_a": "AU01", "twirl_b": "AU04", "twirl_c": None},
         (OPENFACE_SEQ,), ((17, 4),)),
    # 3 frames, shorter than the default window 15: the sampler shrinks it to 3, saying so per
    # channel; targetD is 0 throughout (idle), so it is left as it is and not sampled
    Case("imagingGL", "usd/openusd_imagingGL_blendshapes.usda", "imaging_detailed.usda",
         {"targetA": "AU12", "targetB": "AU26", "targetC": "AU06", "targetD": "AU45"},
         (OPENFACE_TRUTH,), ((3, 6),),
         warnings=tuple(rf"target{c}.*window" for c in "ABC")),
    # namespaced names (AnimatedMorphCube:AnimatedMorphCube_0:blendShape0) meet the map's plain ones
    Case("usdzCube", "usd/usdwg_AnimatedMorphCube.usdz", "cube_detailed.usda",
         {"blendShape0": "AU12"}, (OPENFACE_TRUTH,), ((127, 2),)),
    # browDown_L and the like meet the map's browDownLeft under the default `match: normalized`
    Case("facecap", "gltf/facecap.glb", "facecap_detailed.glb", ARKIT_MAP,
         (OPENFACE_SEQ, LIVE_LINK), ((335, 52),)),
    Case("gltfCube", "gltf/khronos/AnimatedMorphCube/AnimatedMorphCube.gltf", "cube_detailed.gltf",
         {"target_0": "AU12", "target_1": "AU26"}, (OPENFACE_TRUTH,), ((127, 2),), companions=True),
    Case("gltfSphere", "gltf/khronos/AnimatedMorphSphere/AnimatedMorphSphere.gltf", "sphere_detailed.glb",
         {"target_0": "AU01", "target_1": None}, (OPENFACE_SEQ,), ((217, 2),), companions=True),
    Case("morphStress", "gltf/khronos/MorphStressTest/MorphStressTest.gltf", "stress_detailed.gltf",
         {"Key 1": "AU01", "Key 2": "AU02", "Key 3": "AU04", "Key 4": "AU06", "Key 5": "AU12",
          "Key 6": "AU15", "Key 7": "AU26", "Key 8": None},
         (OPENFACE_TRUTH,), ((281, 8), (59, 8), (191, 8)), companions=True),
    # 1 key per second falls on every common frame grid: densified at the fallback 30 fps, silently
    Case("simpleMorph", "gltf/khronos/SimpleMorph/SimpleMorph.gltf", "simple_detailed.gltf",
         {"target_0": "AU12", "target_1": "AU45"}, (OPENFACE_TRUTH,), ((121, 2),), companions=True),
)
USD_CASES = tuple(c for c in CASES if formats.family_of(c.input) == "USD")
GLTF_CASES = tuple(c for c in CASES if formats.family_of(c.input) == "glTF")
ids = lambda c: c.id  # noqa: E731

#: float32 storage: weights of magnitude <= 2 round-trip within this
F32 = 1e-6


def test_every_real_animation_file_has_a_case(refdata):
    found = {str(p.relative_to(refdata)) for p in refdata.rglob("*") if p.suffix.lower() in formats.ADAPTERS}
    assert found == {c.input for c in CASES} | {"gltf/khronos/MorphPrimitivesTest/MorphPrimitivesTest.gltf"}


# ---------------------------------------------------------------------------------------------
# Running a case
# ---------------------------------------------------------------------------------------------


def arkit_spelling(channel: str) -> str:
    """The channel's name as the map and the Live Link Face header spell it (here, not the code's
    normalisation): no USD namespace, facecap's ``_L``/``_R`` as ``Left``/``Right``."""
    name = channel.rsplit(":", 1)[-1]
    return re.sub(r"_L$", "Left", re.sub(r"_R$", "Right", name))


def digests(paths) -> dict[str, str]:
    return {str(p): hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in sorted(paths)}


def map_yaml(case: Case, refdata: Path) -> str:
    lines = ["version: 1", "references:"]
    lines += [f"  - {json.dumps(str(refdata / r))}" for r in case.references]
    lines.append("channels:")
    lines += [f"  {json.dumps(k)}: {v if v else 'null'}" for k, v in case.channels.items()]
    return "\n".join(lines) + "\n"


@dataclass
class Run:
    case: Case
    input: Path
    output: Path
    map: Path
    code: int
    stdout: str
    stderr: str
    seconds: float
    before: dict
    after: dict
    input_files: tuple[str, ...]
    argv: tuple[str, ...] = ()
    report: dict | None = None

    @property
    def left_as_blocked(self) -> dict[tuple[str, str], str]:
        """(animation, channel) -> reason, for the channels docs/algorithm.md rule 6 left as blocked."""
        return {(u["animation"], u["channel"]): u["reason"] for u in (self.report or {}).get("untouched", [])
                if u["reason"] in ("still", "scale", "trace")}

    def detailed(self, anim) -> list[str]:
        """The expected channels of ``anim`` the run detailed (those rule 6 did not leave as blocked)."""
        return [c for c in expected_detailed(self.case, anim) if (anim.name, c) not in self.left_as_blocked]

    def read_input(self):
        return read_expecting(self.input, self.case.warnings)

    def read_output(self):
        return formats.read(self.output)


def read_expecting(path: Path, expected: tuple[str, ...]):
    """``formats.read``, expecting the reader's own warnings of this file (the fps one)."""
    reader_warnings = [w for w in expected if "frame rate" in w]
    if not reader_warnings:
        return formats.read(path)
    with pytest.warns(PikupikuWarning, match=reader_warnings[0]):
        return formats.read(path)


def run_cli(argv: list[str]) -> tuple[int, str, str, float]:
    out, err = io.StringIO(), io.StringIO()
    started = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue(), time.perf_counter() - started


def prepare(case: Case, refdata: Path, folder: Path) -> tuple[Path, Path]:
    source = refdata / case.input
    (folder / "in").mkdir()
    (folder / "out").mkdir()
    for f in (sorted(source.parent.iterdir()) if case.companions else [source]):
        if f.is_file():
            shutil.copyfile(f, folder / "in" / f.name)
    (folder / "map.yaml").write_text(map_yaml(case, refdata))
    return folder / "in" / source.name, folder / "map.yaml"


def run_case(case: Case, refdata: Path, folder: Path, *, output: str | None = None, extra: tuple[str, ...] = ()) -> Run:
    """The CLI on a case, with its ``--report`` beside the out/ folder (read back into ``Run.report``)."""
    src, map_path = prepare(case, refdata, folder)
    out = folder / "out" / (output or case.output)
    watched = [*(folder / "in").iterdir(), map_path, *(refdata / r for r in case.references)]
    before = digests(watched)
    argv = (str(src), str(out), "--map", str(map_path), "--report", str(folder / "report.json"), *extra)
    code, stdout, stderr, seconds = run_cli(list(argv))
    report = json.loads((folder / "report.json").read_text()) if code == 0 else None
    return Run(case, src, out, map_path, code, stdout, stderr, seconds, before, digests(watched),
               tuple(sorted(p.name for p in (folder / "in").iterdir())), argv, report)


#: Version 3's safety off (docs/algorithm.md rule 6): every mapped channel the animator moved is detailed.
UNGUARDED = ("--coverage", "detail", "--max-trace", "none")
#: Version 3: no fallback to the built-in take (rule 8).
NO_FALLBACK = ("--fallback", "none")
#: Version 3 exactly (version 4, the default, smooths the detail after sampling: its values are not copies).
LIVELY_3 = ("--lively", "3")


@pytest.fixture(scope="module")
def runs(refdata, tmp_path_factory):
    """One CLI run per case (and one with rule 6 off, one without rule 8), shared by the checks below."""
    done: dict[tuple[str, bool], Run] = {}

    def get(case: Case, unguarded: bool = False, fallback: bool = True, version: int = 4) -> Run:
        key = (case.id, unguarded, fallback, version)
        if key not in done:
            folder = tmp_path_factory.mktemp(case.id + ("-unguarded" if unguarded else "") + ("" if fallback else "-nofallback")
                                             + ("" if version == 4 else f"-v{version}"))
            extra = (UNGUARDED if unguarded else ()) + (() if fallback else NO_FALLBACK) + (() if version == 4 else LIVELY_3)
            done[key] = run_case(case, refdata, folder, extra=extra)
        return done[key]

    return get


def expected_mapped(case: Case, channels) -> list[str]:
    """Channels the case's map gives an action unit."""
    return [c for c in channels if case.channels.get(arkit_spelling(c))]


def expected_detailed(case: Case, anim) -> list[str]:
    """Mapped channels the animator moved: idle ones (0 throughout) stay as they are."""
    return [c for c in expected_mapped(case, anim.channels) if np.any(anim.channel(c))]


# ---------------------------------------------------------------------------------------------
# Reference values, two ways: as the reader gives them (exact), and from the raw columns (range)
# ---------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=None)
def reference_curves(path: str, fps: float) -> dict:
    return load_reference(path, fps=fps)


def reference_pieces(case: Case, refdata: Path, channel: str, action_unit: str, fps: float) -> list[np.ndarray]:
    """The reference curves the channel may draw on: its AU's and its own name's."""
    names = {action_unit, arkit_spelling(channel)}
    pieces = [seg for r in case.references for n, segs in reference_curves(str(refdata / r), fps).items()
              if n in names for seg in segs]
    assert pieces, f"{channel}: no reference curve named {sorted(names)}"
    return pieces


def allowed_values(case: Case, refdata: Path, channel: str, action_unit: str, fps: float, blocked: np.ndarray) -> np.ndarray:
    """Every value the channel may draw on: the reference curves' values, as lively mode's
    level match (the default) moves them for this blocked curve, and as they are."""
    pieces = reference_pieces(case, refdata, channel, action_unit, fps)
    match = level_match(blocked, pieces)
    return np.unique(np.concatenate(pieces + [match.apply(p) for p in pieces]))


@functools.lru_cache(maxsize=None)
def raw_columns(path: str) -> dict[str, np.ndarray]:
    """Every numeric column of a CSV, by stripped header name (read with csv, not the project's reader)."""
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    header = [h.strip() for h in rows[0]]
    columns = {}
    for i, name in enumerate(header):
        try:
            columns[name] = np.array([float(r[i]) for r in rows[1:] if len(r) > i])
        except ValueError:
            continue
    return columns


def raw_range(case: Case, refdata: Path, channel: str, action_unit: str) -> tuple[float, float]:
    """Min and max of the raw columns behind a channel, in blendshape units, clipped to [0, 1]."""
    values = []
    llf_name = arkit_spelling(channel)[:1].upper() + arkit_spelling(channel)[1:]
    for r in case.references:
        cols = raw_columns(str(refdata / r))
        if f"{action_unit}_r" in cols:  # OpenFace intensity 0-5
            values.append(cols[f"{action_unit}_r"] / 5.0)
        if llf_name in cols:  # Live Link Face, already 0-1
            values.append(cols[llf_name])
    flat = np.clip(np.concatenate(values), 0.0, 1.0)
    return float(flat.min()), float(flat.max())


def nearest_distance(values: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    idx = np.clip(np.searchsorted(allowed, values), 1, len(allowed) - 1)
    return np.minimum(np.abs(values - allowed[idx - 1]), np.abs(values - allowed[idx]))


# ---------------------------------------------------------------------------------------------
# Every animation file
# ---------------------------------------------------------------------------------------------


RANGE_WARNING = re.compile(r"channel\(s\) need their reference scaled by more than 2 to reach the blocking: .*add reference motion")


@pytest.mark.parametrize("case", CASES, ids=ids)
def test_cli_details_real_file(case, runs):
    run = runs(case)
    assert run.code == 0, run.stderr
    assert run.after == run.before, "an input, reference or map file changed"
    assert run.output.is_file()
    lines = run.stderr.splitlines()
    assert "Traceback" not in run.stderr and run.stdout == ""
    summary = [line for line in lines if line.startswith("Detailed ")]
    holds = [line for line in lines if line.startswith("Holds: ")]
    left_lines = [line for line in lines if line.startswith("Left as blocked: ")]
    filled_lines = [line for line in lines if line.startswith("Filled from the built-in take: ")]
    twins = [line for line in lines if line.startswith("Twins: ")]
    notices = [line for line in lines if line.startswith("pikupiku-usd: compiling the sampler")]
    warned = [line for line in lines if line.startswith("pikupiku-usd: warning: ")]
    assert len(summary) == 1 and len(holds) == 1 and len(twins) <= 1 and len(filled_lines) <= 1, run.stderr
    assert len(summary) + len(holds) + len(left_lines) + len(filled_lines) + len(twins) + len(notices) + len(warned) == len(lines), run.stderr
    # docs/algorithm.md rule 8: every channel filled from the built-in take is named on its one line
    built_in = [c["channel"] for c in run.report["channels"] if c["source"] == "built-in"]
    assert len(filled_lines) == bool(built_in)
    for channel in built_in:
        assert f":{channel}," in filled_lines[0] or f":{channel})" in filled_lines[0], (channel, filled_lines)
    # one line per reason rule 6 left channels as blocked, naming each of them
    assert len(left_lines) == len(set(run.left_as_blocked.values())), (left_lines, run.left_as_blocked)
    for (animation, channel), reason in run.left_as_blocked.items():
        assert sum(f":{channel}," in line or f":{channel})" in line for line in left_lines) >= 1, (channel, left_lines)
    left = {channel for _, channel in run.left_as_blocked}
    for pattern in case.warnings:
        # a channel rule 6 leaves as blocked is not sampled: no short-window warning for it
        expected = 0 if any(pattern.startswith(f"{channel}.*") for channel in left) else 1
        assert sum(bool(re.search(pattern, w)) for w in warned) == expected, (pattern, warned)
    # The level match may also say that a reference barely covers some channels (real takes rarely reach 1).
    others = [w for w in warned if not any(re.search(p, w) for p in case.warnings)]
    assert all(RANGE_WARNING.search(w) for w in others), others
    n_detailed = sum(len(run.detailed(a)) for a in run.read_input())
    assert summary[0].startswith(f"Detailed {n_detailed} channel(s) in {len(case.shapes)} animation(s)")
    assert len(run.report["channels"]) == n_detailed


@pytest.mark.parametrize("case", CASES, ids=ids)
def test_input_folder_gets_no_new_file(case, runs, refdata):
    run = runs(case)
    copied = sorted(p.name for p in (refdata / case.input).parent.iterdir()) if case.companions else [run.input.name]
    assert list(run.input_files) == copied


@pytest.mark.parametrize("case", CASES, ids=ids)
def test_output_has_the_input_animations_channels_and_frames(case, runs):
    run = runs(case)
    inputs, outputs = run.read_input(), run.read_output()
    assert [(a.frame_count, len(a.channels)) for a in inputs] == list(case.shapes)
    assert [a.name for a in outputs] == [a.name for a in inputs]
    for a, b in zip(inputs, outputs):
        assert b.channels == a.channels and b.frame_count == a.frame_count and b.fps == a.fps
        np.testing.assert_allclose(b.times, a.times, rtol=0, atol=1e-6)  # glTF stores float32 seconds


@pytest.mark.parametrize("case", CASES, ids=ids)
def test_untouched_channels_keep_their_input_values(case, runs):
    run = runs(case)  # those left as blocked by rule 6 too
    for a, b in zip(run.read_input(), run.read_output()):
        detailed = set(run.detailed(a))
        kept = [i for i, c in enumerate(a.channels) if c not in detailed]
        np.testing.assert_allclose(b.weights[:, kept], a.weights[:, kept], rtol=0, atol=F32)


@pytest.mark.parametrize("case", CASES, ids=ids)
def test_no_detailed_channel_strays_from_its_blocking(case, runs):
    # docs/algorithm.md rule 6: a detailed channel's trace error is at most max_trace (0.15)
    run = runs(case)
    for a, b in zip(run.read_input(), run.read_output()):
        for channel in run.detailed(a):
            i = a.channels.index(channel)
            blocked, detailed = a.weights[:, i], b.weights[:, i]
            error = np.sqrt(np.mean((detailed - blocked) ** 2)) / max(blocked.max() - blocked.min(), 0.1)
            assert error <= 0.15 + F32, (a.name, channel, error)


@pytest.mark.parametrize("case", CASES, ids=ids)
def test_detailed_channels_are_made_of_reference_values(case, runs, refdata):
    # every mapped channel the animator moved is detailed; version 3 copies reference values
    run = runs(case, unguarded=True, version=3)
    assert run.code == 0 and not run.left_as_blocked, run.stderr
    changed = 0
    for a, b in zip(run.read_input(), run.read_output()):
        for channel in expected_detailed(case, a):
            au = case.channels[arkit_spelling(channel)]
            i = a.channels.index(channel)
            blocked, detailed = a.weights[:, i], b.weights[:, i]
            allowed = allowed_values(case, refdata, channel, au, a.fps, blocked)
            assert nearest_distance(detailed, allowed).max() < F32, f"{a.name}:{channel} has a non-reference value"
            low, high = raw_range(case, refdata, channel, au)
            # the level match (rule 5) moves the range to [new_lo, new_hi], floored at 0 and capped at max(1, peak)
            match = level_match(blocked, reference_pieces(case, refdata, channel, au, a.fps))
            moved = match.apply(np.array([low, high]))
            low, high = min(low, moved[0]), max(high, moved[1])
            assert low - F32 <= detailed.min() and detailed.max() <= high + F32, (channel, low, high)
            off_reference = nearest_distance(blocked, allowed) > 1e-4
            assert (np.abs(detailed - blocked)[off_reference] > 0).all()
            changed += bool(np.abs(detailed - blocked).max() > 1e-3)
    assert changed > 0, "no detailed channel changed"


# ---------------------------------------------------------------------------------------------
# USD outputs
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("case", USD_CASES, ids=ids)
def test_usd_output_is_a_layer_over_the_input_that_wins(case, runs):
    run = runs(case)
    layer = Sdf.Layer.FindOrOpen(str(run.output))
    assert list(layer.subLayerPaths) == [Path(os.path.relpath(run.input, run.output.parent)).as_posix()]
    resolved = Sdf.ComputeAssetPathRelativeToLayer(layer, layer.subLayerPaths[0])
    assert Path(resolved).resolve() == run.input.resolve()
    provenance = json.dumps(dict(layer.customLayerData[formats.PROVENANCE_KEY]), default=str)
    assert all(str(Path(r).name) in provenance for r in case.references)

    in_stage, out_stage = Usd.Stage.Open(str(run.input)), Usd.Stage.Open(str(run.output))
    assert out_stage.GetTimeCodesPerSecond() == in_stage.GetTimeCodesPerSecond()
    assert out_stage.GetFramesPerSecond() == in_stage.GetFramesPerSecond()
    overridden = 0
    for anim in run.read_input():
        codes = list(anim.location["time_codes"])
        spec_path = Sdf.Path(anim.name).AppendProperty(UsdSkel.Tokens.blendShapeWeights)
        assert list(layer.ListTimeSamplesForPath(spec_path)) == codes  # dense, at the input's time codes
        composed = UsdSkel.Animation(out_stage.GetPrimAtPath(anim.name)).GetBlendShapeWeightsAttr()
        original = UsdSkel.Animation(in_stage.GetPrimAtPath(anim.name)).GetBlendShapeWeightsAttr()
        for tc in codes:
            written = np.array(layer.QueryTimeSample(spec_path, tc), dtype=np.float64)
            np.testing.assert_array_equal(np.array(composed.Get(tc), dtype=np.float64), written)
            overridden += not np.array_equal(written, np.array(original.Get(tc), dtype=np.float64))
    assert overridden > 0 or not any(run.detailed(a) for a in run.read_input())
    assert new_validation_errors(run.input, run.output) == []


def test_usd_flatten_gives_the_same_weights_in_one_stage(runs, refdata, tmp_path):
    case = next(c for c in USD_CASES if c.id == "bakeSkinningNormals")
    layered = runs(case)
    flat = run_case(case, refdata, tmp_path, output="flat.usda", extra=("--flatten",))
    assert flat.code == 0, flat.stderr
    assert flat.after == flat.before
    layer = Sdf.Layer.FindOrOpen(str(flat.output))
    assert list(layer.subLayerPaths) == []
    assert formats.PROVENANCE_KEY in layer.customLayerData
    # same map, references and seed: the same detailed weights, now self-contained
    (a,), (b,) = layered.read_output(), flat.read_output()
    np.testing.assert_array_equal(b.weights, a.weights)
    shutil.rmtree(flat.input.parent)  # nothing of the input is needed any more
    (c,) = formats.read(flat.output)
    np.testing.assert_array_equal(c.weights, a.weights)
    assert new_validation_errors(layered.input, flat.output) == []  # the same bytes as flat's deleted input


# ---------------------------------------------------------------------------------------------
# glTF outputs
# ---------------------------------------------------------------------------------------------


def counts(report: dict) -> tuple[int, int, int, int]:
    issues = report["issues"]
    return issues["numErrors"], issues["numWarnings"], issues["numInfos"], issues["numHints"]


@pytest.mark.parametrize("case", GLTF_CASES, ids=ids)
def test_gltf_output_passes_the_validator(case, runs, gltf_validator):
    run = runs(case)
    before, after = gltf_validator(run.input), gltf_validator(run.output)
    assert counts(before)[0] == 0, "the real input itself has validator errors"
    assert new_problems(before, after) == {"errors": set(), "new warnings": set()}
    assert counts(after)[0] == 0
    if run.output.suffix == ".gltf":
        assert run.output.with_suffix(".bin").is_file()


def test_glb_input_to_gltf_output(runs, refdata, tmp_path, gltf_validator):
    case = next(c for c in GLTF_CASES if c.id == "facecap")
    as_glb = runs(case)
    as_gltf = run_case(case, refdata, tmp_path, output="facecap_detailed.gltf")
    assert as_gltf.code == 0, as_gltf.stderr
    assert as_gltf.after == as_gltf.before
    assert sorted(p.name for p in as_gltf.output.parent.iterdir()) == ["facecap_detailed.bin", "facecap_detailed.gltf"]
    assert new_problems(gltf_validator(as_gltf.input), gltf_validator(as_gltf.output)) == {"errors": set(), "new warnings": set()}
    (a,), (b,) = as_glb.read_output(), as_gltf.read_output()
    assert b.channels == a.channels
    np.testing.assert_array_equal(b.weights, a.weights)


def test_a_file_without_animation_is_nothing_to_detail(refdata, tmp_path):
    folder = refdata / "gltf" / "khronos" / "MorphPrimitivesTest"
    for f in folder.iterdir():
        shutil.copyfile(f, tmp_path / f.name)
    src = tmp_path / "MorphPrimitivesTest.gltf"
    (tmp_path / "map.yaml").write_text(f"version: 1\nreferences: [{json.dumps(str(refdata / OPENFACE_TRUTH))}]\nchannels: {{target_0: AU12}}\n")
    before = digests(tmp_path.iterdir())
    code, out, err, _ = run_cli([str(src), str(tmp_path / "out.glb"), "--map", str(tmp_path / "map.yaml")])
    assert code == 1 and out == ""
    # (the first run after the sampler's code changed says it compiles; nothing else may come first)
    err = "".join(line for line in err.splitlines(keepends=True) if not line.startswith("pikupiku-usd: compiling the sampler"))
    assert err.startswith("pikupiku-usd: error: ") and err.count("\n") == 1, err
    assert str(src) in err and "nothing to detail" in err
    assert not (tmp_path / "out.glb").exists()
    assert digests(tmp_path.iterdir()) == before
    code, _, err, _ = run_cli(["inspect", str(src), "--json"])
    assert code == 1 and err.count("\n") == 1 and "nothing to detail" in err


# ---------------------------------------------------------------------------------------------
# inspect --json
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("case", CASES, ids=ids)
def test_inspect_json_of_real_animation_file(case, refdata):
    path = refdata / case.input
    code, out, err, _ = run_cli(["inspect", str(path), "--json"])
    assert code == 0, err
    report = json.loads(out)
    assert report["file"] == str(path) and report["kind"] == "animation"
    assert report["format"] == ("USD" if case in USD_CASES else "glTF")
    anims = read_expecting(path, case.warnings)
    assert [(a["frames"], len(a["channels"])) for a in report["animations"]] == list(case.shapes)
    for entry, anim in zip(report["animations"], anims):
        assert set(entry) == {"name", "channels", "frames", "fps", "start_seconds", "end_seconds"}
        assert entry["name"] == anim.name and entry["channels"] == list(anim.channels) and entry["fps"] == anim.fps
        # a uniform grid: the end is (frames - 1) frames after the start
        assert entry["end_seconds"] - entry["start_seconds"] == pytest.approx((entry["frames"] - 1) / entry["fps"], abs=1e-5)


@pytest.mark.parametrize("case", [c for c in CASES if c.channels is ARKIT_MAP], ids=ids)
def test_inspect_json_with_the_map_of_a_real_file(case, refdata, tmp_path, runs):
    src, map_path = prepare(case, refdata, tmp_path)
    code, out, err, _ = run_cli(["inspect", str(src), "--map", str(map_path), "--json"])
    assert code == 0, err
    (entry,) = json.loads(out)["animations"]
    rows = {r["channel"]: r for r in entry["mapping"]}
    assert list(rows) == entry["channels"]
    (anim,) = formats.read(src)
    # inspect says before the run what rule 6's coverage check will leave as blocked (the trace
    # guard is known only after it), without rule 8 (--fallback none) ...
    run, no_fallback = runs(case), runs(case, fallback=False)
    uncovered = {c: why for (_, c), why in no_fallback.left_as_blocked.items() if why in ("still", "scale")}
    assert {c: r["reason"] for c, r in rows.items() if r["reason"] in ("still", "scale")} == uncovered
    # ... and which of those the built-in take will cover (rule 8): every one the run filled, and
    # any other only where the built-in detail then strayed (the trace guard)
    from_built_in = {c for c, r in rows.items() if r["source"] == "built-in"}
    filled = {c["channel"] for c in run.report["channels"] if c["source"] == "built-in"}
    assert from_built_in <= set(uncovered) and filled & set(uncovered) <= from_built_in
    details = {u["channel"]: u["detail"] for u in run.report["untouched"]}
    for channel in from_built_in - filled:
        assert "does not fill it either (trace: " in details[channel], (channel, details[channel])
    assert sorted(c for c, r in rows.items() if r["detailed"]) == sorted(set(expected_detailed(case, anim)) - (set(uncovered) - from_built_in))
    assert all(rows[c]["source"] is None and rows[c]["built_in_coverage"] for c in set(uncovered) - from_built_in)
    mapped = set(expected_mapped(case, anim.channels))
    for channel, row in rows.items():
        assert row["action_unit"] == (case.channels.get(arkit_spelling(channel)) if channel in mapped else None)
        if channel in mapped and not row["detailed"] and channel not in uncovered:
            assert row["reason"] == "idle, 0 throughout" and not np.any(anim.channel(channel))
        elif channel not in uncovered:
            assert (row["reference_frames"] > 0) == row["detailed"]


#: every reference recording in $PIKUPIKU_REFDATA (SOURCES.md, sections 1 and 4)
REFERENCE_FILES = tuple(f"openface/{n}.csv" for n in (
    "emoinfer_changeLighting", "emoinfer_default", "ofunity_SMYLE_AD_GGLM_GG_1_test",
    "ofunity_SMYLE_AD_YAMV_MV_laugh_2", "ofunity_SMYLE_AD_YAMV_MV_pout_ouais_ouais_ouais",
    "ofunity_SMYLE_AN_CGCS_CS_wrinklenose_ca_cest_trop_bien", "ofunity_SMYLE_AN_LTLK_LK_mh_smile",
    "ofunity_SMYLE_AN_LTLK_non_mais_carrement_sourcil", "ofunity_Squence_03", "ofunity_eyebrow_grimace_ouais_nod",
    "pyfeat_OpenFace_Test", "rldd_trial_lie_002", "rldd_trial_truth_004", "rldd_trial_truth_025", "rldd_trial_truth_044",
)) + tuple(f"arkit_csv/{n}.csv" for n in (
    "llf_alexdjulin_alex_rom_3", "llf_jmtechart_MySlate_3_Jason_Millers_iPhone", "llf_neurosync_Angry_MySlate_165_iPhone_cal",
    "llf_neurosync_Fearful_MySlate_161_iPhone_cal", "llf_neurosync_Sad_MySlate_167_iPhone_cal",
))


def test_every_reference_csv_is_listed(refdata):
    found = {str(p.relative_to(refdata)) for folder in ("openface", "arkit_csv") for p in (refdata / folder).glob("*.csv")}
    assert found == set(REFERENCE_FILES)


def usable_runs(path: Path) -> tuple[list[np.ndarray], int, str | None]:
    """Runs of usable rows' times (seconds), rows dropped, and the warning the file must give.

    Parsed here with :mod:`csv`: OpenFace rows are usable with ``success == 1`` and
    ``confidence >= 0.8`` (the documented default), timed by ``timestamp``; Live Link Face
    rows all are, timed by ``HH:MM:SS:FF.fff`` with FF at 60 fps (SOURCES.md, section 4).
    """
    cols = raw_columns(str(path))
    if "timestamp" not in cols:  # Live Link Face
        with open(path, newline="") as handle:
            codes = [row[0] for row in list(csv.reader(handle))[1:]]
        h, m, sec, ff = (np.array([float(c.split(":")[i]) for c in codes]) for i in range(4))
        return [h * 3600 + m * 60 + sec + ff / 60], 0, None
    times, warning = cols["timestamp"], None
    if np.median(np.diff(times)) < 1 / 240:  # py-feat's 0.001 s steps: timed by frame at 30 fps instead
        times, warning = (cols["frame"] - 1) / 30, r"timestamps stepping by 0\.001 s"
    usable = (cols["success"] == 1) & (cols["confidence"] >= 0.8)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], usable.astype(int), [0]])))
    runs = [times[a:b] for a, b in zip(edges[::2], edges[1::2])]
    dropped = int((~usable).sum())
    if dropped:
        warning = rf"dropped {dropped} of {len(usable)} frames"
    return runs, dropped, warning


@pytest.mark.parametrize("name", REFERENCE_FILES, ids=lambda n: Path(n).stem)
def test_inspect_json_of_real_reference(name, refdata):
    path = refdata / name
    code, out, err, _ = run_cli(["inspect", str(path), "--json"])
    assert code == 0, err
    report = json.loads(out)
    assert report["file"] == str(path) and report["kind"] == "reference" and report["fps"] == 30
    with open(path, newline="") as handle:
        header = [h.strip() for h in next(csv.reader(handle))]
    if "timestamp" in header:
        channels = set(OPENFACE_AUS)
    else:  # Live Link Face: its 52 PascalCase columns, in ARKit's camelCase
        channels = {h[0].lower() + h[1:] for h in header[2:54]}
    assert {c["name"] for c in report["channels"]} == channels
    runs, _, warning = usable_runs(path)
    warned = err.splitlines()
    assert len(warned) == (warning is not None) and all(re.search(warning, w) for w in warned), err
    # each run of usable rows is one segment, resampled to 30 fps over its own time span
    expected = [math.floor((t[-1] - t[0]) * 30 + 1e-6) + 1 for t in runs if len(t) > 1]
    for entry in report["channels"]:
        assert set(entry) == {"name", "segments", "frames", "seconds"}
        assert entry["segments"] == len(expected), (path.name, entry)
        assert abs(entry["frames"] - sum(expected)) <= len(expected), (path.name, entry, expected)
        assert entry["seconds"] == pytest.approx(entry["frames"] / 30, abs=1e-3)


def test_inspect_json_of_real_mediapipe_scores(refdata):
    path = refdata / "mediapipe" / "mynalabs_video_coefficients.npy"
    code, out, err, _ = run_cli(["inspect", str(path), "--json"])
    assert code == 0, err
    assert len(err.splitlines()) == 1 and "frame rate" in err  # the file has no timing: 30 fps assumed
    report = json.loads(out)
    names = [str(n) for n in np.load(refdata / "mediapipe" / "mynalabs_blenshape_names.npy")]
    assert [c["name"] for c in report["channels"]] == [n for n in names if n != "_neutral"]
    assert {(c["segments"], c["frames"]) for c in report["channels"]} == {(1, 750)}  # (750, 52) scores at 30 fps


# ---------------------------------------------------------------------------------------------
# Outputs as files
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("case", [c for c in CASES if c.id in ("a2f", "facecap", "morphStress")], ids=ids)
def test_same_command_twice_gives_the_same_bytes(case, runs):
    run = runs(case)
    written = [run.output] + ([run.output.with_suffix(".bin")] if run.output.suffix == ".gltf" else [])
    first = digests(written)
    code, _, err, _ = run_cli(list(run.argv))
    assert code == 0, err
    assert digests(written) == first


@pytest.mark.skipif(os.name != "posix", reason="POSIX permission bits")
@pytest.mark.parametrize("case", CASES, ids=ids)
def test_outputs_are_ordinary_files(case, runs):
    run = runs(case)
    mask = os.umask(0)
    os.umask(mask)
    written = [run.output] + ([run.output.with_suffix(".bin")] if run.output.suffix == ".gltf" else [])
    assert sorted(p.name for p in run.output.parent.iterdir()) == sorted(p.name for p in written)  # no temp files left
    for path in written:
        assert path.stat().st_mode & 0o777 == 0o666 & ~mask, path
