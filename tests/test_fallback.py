"""docs/algorithm.md rule 8: what the references leave as blocked is detailed once more against the built-in take.

The expected output is computed here from the rules' text with the exhaustive sampler
(:func:`detail_brute_force`, :func:`detail_twins_brute_force`) on the curves read straight
from the sample's CSV (tests/test_reference_builtin.py shows the packaged take reads the
same), with rule 6 and the twin pairs written out by hand, and compared bit for bit with
the pipeline's, which uses the compiled search. The scene holds a hand case of each kind:

================  ==================  ===================================================
channels          the take            rule 8
================  ==================  ===================================================
mouthSmile L / R  both flat (still)   both from the built-in take, coupled as twins there
browDown L / R    the left flat       the left from the built-in take, alone; the right
                                      from the take (a pair of two sources, not coupled)
cheekSquint L/R   both move           neither left: twins from the take
jawOpen           moves 0..0.1        scale in the take (x6.3), filled from the built-in
jawLeft           flat (still)        the built-in take's jawLeft would need x13.9: stays
eyeBlinkLeft      moves               max_trace 0.001: trace in both passes, stays
myShape (AU14)    OpenFace, flat      no built-in curve of that name or AU: stays (still)
tongueOut         (no curve)          no reference data at all: no fallback
================  ==================  ===================================================
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pikupiku_usd import formats
from pikupiku_usd.cli import main
from pikupiku_usd.mapping import load_map
from pikupiku_usd.options import SamplerOptions
from pikupiku_usd.pipeline import RunOptions, channel_seed, detail_animations
from pikupiku_usd.reference import load_reference
from pikupiku_usd.sampler import detail_brute_force, detail_twins_brute_force, level_match, roughness_match

from reference_builders import llf_lines, openface_lines, timecode, write
from test_reference_builtin import SAMPLE_TAKE
from usd_builders import AnimSpec, dense_samples, write_stage

ANIM = "/Root/Skel/Anim"
FPS = 30.0
CHANNELS = ("mouthSmileLeft", "mouthSmileRight", "browDownLeft", "browDownRight", "cheekSquintLeft",
            "cheekSquintRight", "jawOpen", "jawLeft", "eyeBlinkLeft", "myShape", "tongueOut")
PAIRS = (("mouthSmileLeft", "mouthSmileRight"), ("browDownLeft", "browDownRight"), ("cheekSquintLeft", "cheekSquintRight"))
MAP = """\
version: 1
defaults: {window: 9, alpha: 0.7, k: 2}
references: [take.csv, openface.csv]
channels:
  mouthSmileLeft: {au: null}
  mouthSmileRight: {au: null}
  browDownLeft: {au: null}
  browDownRight: {au: null}
  cheekSquintLeft: {au: null}
  cheekSquintRight: {au: null}
  jawOpen: {au: null}
  jawLeft: {au: null}
  eyeBlinkLeft: {au: null, max_trace: 0.001}
  myShape: AU14
  tongueOut: {au: null}
"""
#: rule 6's figures, as docs/algorithm.md states them
STILL_SPREAD, MAX_SCALE, MIN_RANGE, MAX_TRACE = 0.02, 3.0, 0.1, 0.15


def held(rng, frames: int, levels, rest: float = 0.0, noise: float = 0.01) -> np.ndarray:
    """Ramps between held levels, as a face (or an animator) holds expressions, with a little jitter."""
    keys_t, keys_v, t = [0], [rest], 0
    while t < frames:
        t += int(rng.integers(4, 10))
        keys_t.append(t)
        keys_v.append(float(rng.choice(levels)))
        t += int(rng.integers(10, 30))
        keys_t.append(t)
        keys_v.append(keys_v[-1])
    return np.clip(np.interp(np.arange(frames), keys_t, keys_v) + rng.normal(0, noise, frames), 0, 1)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fallback")
    rng = np.random.default_rng(20)
    frames = 90
    keys = np.interp(np.arange(frames), [0, 12, 60, 75, 89], [0, 0.6, 0.6, 0.2, 0.2])
    columns = {
        "mouthSmileLeft": keys, "mouthSmileRight": keys, "browDownLeft": keys * 0.8, "browDownRight": keys * 0.8,
        "cheekSquintLeft": keys * 0.7, "cheekSquintRight": keys * 0.7, "jawOpen": keys, "jawLeft": keys * 1.3,
        "eyeBlinkLeft": keys * 0.5, "myShape": keys, "tongueOut": keys * 0.2,
    }
    weights = np.stack([columns[c] for c in CHANNELS], axis=1)
    write_stage(folder / "blocked.usda", animations=[AnimSpec(path=ANIM, blend_shapes=CHANNELS, samples=dense_samples(weights))],
                time_codes_per_second=30, frames_per_second=30)
    # The take: 600 rows at 60 fps (10 s, 300 frames at 30 fps).
    n = 600
    base = held(rng, n, (0.2, 0.5, 0.6))
    take = {
        "MouthSmileLeft": np.full(n, 0.1), "MouthSmileRight": np.full(n, 0.1), "BrowDownLeft": np.full(n, 0.05),
        "BrowDownRight": held(rng, n, (0.3, 0.5)), "CheekSquintLeft": base * 0.8, "CheekSquintRight": base * 0.8 + 0.01,
        "JawOpen": 0.1 * (np.arange(n) % 120 < 60), "JawLeft": np.full(n, 0.02), "EyeBlinkLeft": held(rng, n, (0.2, 0.4)),
    }
    write(folder / "take.csv", llf_lines([timecode(i / 60) for i in range(n)], np.stack(list(take.values()), axis=1),
                                         names=tuple(take)))
    rows = [(i + 1, i / 30, 0.98, 1, (0.5,)) for i in range(300)]
    write(folder / "openface.csv", openface_lines(rows, aus=("AU14",)))
    (folder / "map.yaml").write_text(MAP)
    return folder


# ---------------------------------------------------------------------------
# The definition, written out


def covered(blocked: np.ndarray, curves: list[np.ndarray]) -> bool:
    """Rule 6's coverage (lively, range match): the pooled reference moves, and the level match is at most 3x."""
    match = level_match(blocked, curves)
    return match.spread >= STILL_SPREAD and match.scale <= MAX_SCALE


def trace(blocked: np.ndarray, detailed: np.ndarray) -> float:
    return float(np.sqrt(np.mean((detailed - blocked) ** 2)) / max(blocked.max() - blocked.min(), MIN_RANGE))


def rules_5_to_7(blocked: dict, curves: dict, names, max_trace: dict, version: int) -> dict:
    """One pass: coverage, the pairs in PAIRS both covered as twins, the others alone, version 4's finish
    (rules 10 and 11), then the trace guard."""
    options = SamplerOptions(window=9, alpha=0.7, k=2, lively=version).as_kwargs()
    seed = {c: channel_seed(0, ANIM, c) for c in names}
    todo = [c for c in names if curves.get(c) and covered(blocked[c], curves[c])]
    out = {}
    for a, b in PAIRS:
        if a in todo and b in todo:
            out[a], out[b] = detail_twins_brute_force(blocked[a], blocked[b], curves[a], curves[b],
                                                      **(options | {"seed": (seed[a], seed[b])}))
    for c in todo:
        if c not in out:
            out[c] = detail_brute_force(blocked[c], curves[c], **(options | {"seed": seed[c]}))
    if version == 4:
        out = {c: roughness_match(blocked[c], s, curves[c], FPS).curve for c, s in out.items()}
    return {c: s for c, s in out.items() if trace(blocked[c], s) <= max_trace.get(c, MAX_TRACE)}


def expected(scene, *, fallback: bool, version: int = 4) -> tuple[np.ndarray, dict[str, str]]:
    """The output's weights by the definition, and each detailed channel's source."""
    (anim,) = formats.read(scene / "blocked.usda")
    blocked = {c: anim.channel(c) for c in CHANNELS}
    take = load_reference(scene / "take.csv", fps=FPS)
    openface = load_reference(scene / "openface.csv", fps=FPS)
    own = {c: take.get(c, []) for c in CHANNELS} | {"myShape": openface["AU14"]}
    built_in = load_reference(SAMPLE_TAKE, fps=FPS)  # by name only: the take has no AU curves
    max_trace = {"eyeBlinkLeft": 0.001}
    first = rules_5_to_7(blocked, own, [c for c in CHANNELS if own[c]], max_trace, version)
    left = [c for c in CHANNELS if own[c] and c not in first]
    second = rules_5_to_7(blocked, {c: built_in.get(c, []) for c in left}, left, max_trace, version) if fallback else {}
    weights = np.array(anim.weights, copy=True)
    for c, s in (first | second).items():
        weights[:, CHANNELS.index(c)] = s
    return weights, {c: "references" for c in first} | {c: "built-in" for c in second}


def detailed(scene, **sampler) -> object:
    facs_map = load_map(scene / "map.yaml")
    with pytest.warns(Warning):  # tongueOut has no reference data (allowed), and the like
        return detail_animations(formats.read(scene / "blocked.usda"), facs_map,
                                 RunOptions(sampler=sampler, allow_missing_reference=True))


# ---------------------------------------------------------------------------
# The output is the definition's


@pytest.mark.parametrize("version", [4, 3])
def test_the_output_is_rule_8s_definition(scene, version):
    weights, sources = expected(scene, fallback=True, version=version)
    done = detailed(scene) if version == 4 else detailed(scene, lively=3)
    np.testing.assert_array_equal(done.animations[0].weights, weights)
    assert {r.channel: r.source for r in done.results} == sources
    # the hand cases: both twins left, one, neither; coverage and the trace guard again; no data, no fallback
    assert sources == {
        "mouthSmileLeft": "built-in", "mouthSmileRight": "built-in", "browDownLeft": "built-in",
        "browDownRight": "references", "cheekSquintLeft": "references", "cheekSquintRight": "references",
        "jawOpen": "built-in",
    }
    left = {u.channel: (u.reason, u.detail) for u in done.untouched}
    assert left["jawLeft"][0] == "still" and "does not fill it either (scale: " in left["jawLeft"][1]
    assert left["eyeBlinkLeft"][0] == "trace" and "does not fill it either (trace: trace error" in left["eyeBlinkLeft"][1]
    assert left["myShape"][0] == "still" and "has no curve for it either" in left["myShape"][1]
    assert left["tongueOut"] == ("no reference data", "")
    for channel in ("jawLeft", "eyeBlinkLeft", "myShape", "tongueOut"):  # exactly as blocked
        np.testing.assert_array_equal(done.animations[0].channel(channel), formats.read(scene / "blocked.usda")[0].channel(channel))


def test_twins_left_together_are_coupled_against_the_built_in_take_and_a_twin_left_alone_is_alone(scene):
    done = detailed(scene)
    twins = {(t.a, t.b): t for t in done.twins}
    assert set(twins) == set(PAIRS)
    smiles, brows, cheeks = (twins[p] for p in PAIRS)
    assert smiles.quality.coupled and smiles.note is None and smiles.quality.joint_fraction == 1.0
    assert cheeks.quality.coupled and cheeks.note is None
    assert not brows.quality.coupled and brows.quality.reference_correlation is None
    assert brows.note == "browDownLeft is detailed from the built-in take and browDownRight from the references (rule 8), each alone"
    results = {r.channel: r for r in done.results}
    assert results["mouthSmileLeft"].twin == "mouthSmileRight" and results["browDownLeft"].twin is None
    # coupled for real: with couple none the built-in twins are detailed alone and come out otherwise
    alone = detailed(scene, couple="none")
    a = {r.channel: r.detailed for r in alone.results}
    assert not np.array_equal(a["mouthSmileLeft"], results["mouthSmileLeft"].detailed)


def test_fallback_none_is_rules_5_to_7_alone(scene):
    weights, sources = expected(scene, fallback=False)
    none = detailed(scene, fallback="none")
    np.testing.assert_array_equal(none.animations[0].weights, weights)
    assert {r.channel: r.source for r in none.results} == sources == {c: "references" for c in
                                                                      ("browDownRight", "cheekSquintLeft", "cheekSquintRight")}
    # and the default run differs from it only in the channels it filled from the built-in take
    default = detailed(scene)
    filled = [r.channel for r in default.results if r.source == "built-in"]
    kept = [i for i, c in enumerate(CHANNELS) if c not in filled]
    np.testing.assert_array_equal(default.animations[0].weights[:, kept], none.animations[0].weights[:, kept])
    assert [u.channel for u in none.untouched if u.reason in ("still", "scale", "trace")] == [
        "mouthSmileLeft", "mouthSmileRight", "browDownLeft", "jawOpen", "jawLeft", "myShape", "eyeBlinkLeft"]
    assert all("built-in" not in u.detail for u in none.untouched)


def test_fallback_per_channel_in_the_map(scene, tmp_path):
    (tmp_path / "map.yaml").write_text(MAP.replace("jawOpen: {au: null}", "jawOpen: {au: null, fallback: none}")
                                       .replace("[take.csv, openface.csv]", f"[{scene / 'take.csv'}, {scene / 'openface.csv'}]"))
    (tmp_path / "blocked.usda").write_bytes((scene / "blocked.usda").read_bytes())
    done = detailed(tmp_path)
    sources = {r.channel: r.source for r in done.results}
    assert "jawOpen" not in sources and sources["mouthSmileLeft"] == "built-in"
    assert next(u for u in done.untouched if u.channel == "jawOpen").detail.endswith("to reach its levels")


# ---------------------------------------------------------------------------
# Named in the summary, the report and the provenance


def run(scene, *flags, name="out"):
    out, report = scene / f"{name}.usda", scene / f"{name}.json"
    code = main([str(scene / "blocked.usda"), str(out), "--map", str(scene / "map.yaml"), "--report", str(report),
                 "--allow-missing-reference", *flags])
    return code, out, json.loads(report.read_text()) if code == 0 else None


def test_every_filled_channel_is_named_in_the_summary_the_report_and_the_provenance(scene, capsys):
    code, out, report = run(scene)
    err = capsys.readouterr().err
    assert code == 0
    (line,) = [ln for ln in err.splitlines() if ln.startswith("Filled from the built-in take: ")]
    assert line == (
        "Filled from the built-in take: 4 channel(s) the references leave as blocked (Anim:mouthSmileLeft, "
        "Anim:mouthSmileRight, Anim:browDownLeft, Anim:jawOpen); add a take that moves them, or pass --fallback none "
        "to leave them"
    )
    left = [ln for ln in err.splitlines() if ln.startswith("Left as blocked: ")]
    assert left == [
        "Left as blocked: 2 channel(s) the references do not move (Anim:jawLeft, Anim:myShape); add a take that moves them",
        "Left as blocked: 1 channel(s) whose detail strayed too far from the blocking (max_trace) (Anim:eyeBlinkLeft); "
        "add a take with motion at their levels, or raise --max-trace",
    ]
    channels = {c["channel"]: c for c in report["channels"]}
    assert {c: ch["source"] for c, ch in channels.items()} == expected(scene, fallback=True)[1]
    assert channels["jawOpen"]["policy"]["fallback"] == "builtin"
    record = report["provenance"]
    assert {k.split()[1]: v["source"] for k, v in record["channels"].items()} == expected(scene, fallback=True)[1]
    assert set(record["left_as_blocked"]) == {f"{ANIM} {c}" for c in ("jawLeft", "eyeBlinkLeft", "myShape")}
    import hashlib

    assert record["built_in_take"] == {"name": SAMPLE_TAKE.name, "path": f"pikupiku_usd/reference/built-in/{SAMPLE_TAKE.name}.gz",
                                       "sha256": hashlib.sha256(SAMPLE_TAKE.read_bytes()).hexdigest()}
    # the output file records the same
    layer_record = formats.read_provenance(out)
    assert layer_record["channels"][f"{ANIM} mouthSmileLeft"]["source"] == "built-in"
    assert layer_record["built_in_take"]["sha256"] == record["built_in_take"]["sha256"]


def test_fallback_none_on_the_command_line(scene, capsys):
    code, out, report = run(scene, "--fallback", "none", name="none")
    err = capsys.readouterr().err
    assert code == 0 and "Filled from the built-in take" not in err
    assert {c["source"] for c in report["channels"]} == {"references"}
    weights, _ = expected(scene, fallback=False)
    np.testing.assert_allclose(formats.read(out)[0].weights, weights, rtol=0, atol=1e-7)  # float32 in the file
    code, _, _ = run(scene, "--fallback", "sometimes", name="bad")
    assert code == 2 and "argument --fallback: invalid choice: 'sometimes'" in capsys.readouterr().err


# ---------------------------------------------------------------------------
# The sample with each real take that is not the sample's, alone

SAMPLES = Path(__file__).resolve().parents[1] / "sample_assets"
#: the Live Link Face takes of $PIKUPIKU_REFDATA/arkit_csv other than the sample's (SOURCES.md, section 4)
OTHER_TAKES = ("llf_jmtechart_MySlate_3_Jason_Millers_iPhone", "llf_neurosync_Angry_MySlate_165_iPhone_cal",
               "llf_neurosync_Fearful_MySlate_161_iPhone_cal", "llf_neurosync_Sad_MySlate_167_iPhone_cal")


def made_of(detailed: np.ndarray, blocked: np.ndarray, curves: list[np.ndarray]) -> bool:
    """Every frame is a value of the curves as the level match (rule 5) brings them to this blocking (float32 in the file)."""
    allowed = np.unique(np.concatenate([level_match(blocked, curves).apply(c) for c in curves]))
    idx = np.clip(np.searchsorted(allowed, detailed), 1, len(allowed) - 1)
    return bool(np.minimum(np.abs(detailed - allowed[idx - 1]), np.abs(detailed - allowed[idx])).max() < 1e-6)


@pytest.mark.refdata
@pytest.mark.parametrize("take", OTHER_TAKES)
def test_the_sample_with_another_take_alone_is_filled_from_it_or_the_built_in_take(take, refdata, tmp_path, capsys):
    path = refdata / "arkit_csv" / f"{take}.csv"
    text = (SAMPLES / "facs_map.yaml").read_text()
    (tmp_path / "map.yaml").write_text(text.replace("  - reference/llf_alexdjulin_alex_rom_3.csv", f"  - {json.dumps(str(path))}"))
    outputs = {}
    for name, flags in (("default", ()), ("v3", ("--fallback", "none")), ("lively3", ("--lively", "3"))):
        out, report = tmp_path / f"{name}.usda", tmp_path / f"{name}.json"
        code = main([str(SAMPLES / "blocked_emotions.usda"), str(out), "--map", str(tmp_path / "map.yaml"),
                     "--report", str(report), *flags])
        outputs[name] = (formats.read(out), json.loads(report.read_text()), capsys.readouterr().err)
        assert code == 0, outputs[name][2]
    blocked = formats.read(SAMPLES / "blocked_emotions.usda")
    (detailed, report, err), (v3, v3_report, v3_err) = outputs["default"], outputs["v3"]
    rule_6 = ("still", "scale", "trace")
    assert [u for u in report["untouched"] if u["reason"] in rule_6] == []  # every channel detailed, from one take or the other
    sources = {(c["animation"], c["channel"]): c["source"] for c in report["channels"]}
    built_in = [key for key, source in sources.items() if source == "built-in"]
    assert len(sources) == 32 and built_in  # this take leaves channels to the built-in take
    take_curves, own_curves = load_reference(path, fps=FPS), load_reference(SAMPLE_TAKE, fps=FPS)
    for b, d in zip(blocked, detailed):
        for c in b.channels:
            if (b.name, c) not in sources:
                continue
            before, after = b.channel(c), d.channel(c)
            error = np.sqrt(np.mean((after - before) ** 2)) / max(before.max() - before.min(), 0.1)
            assert error <= 0.15 + 1e-6, (b.name, c, error)  # none off by more than 0.15
    # version 3 copies values: each of its channels is made of the values of the curves it was detailed from
    # (version 4 smooths the detail, rules 10 and 11)
    three, three_report, _ = outputs["lively3"]
    assert [u for u in three_report["untouched"] if u["reason"] in rule_6] == []
    three_sources = {(c["animation"], c["channel"]): c["source"] for c in three_report["channels"]}
    for b, d in zip(blocked, three):
        for (name, c), source in three_sources.items():
            if name == b.name:
                curves = (own_curves if source == "built-in" else take_curves)[c]
                assert made_of(d.channel(c), b.channel(c), curves), (b.name, c, source)
    # every channel from the built-in take named, on one line
    (line,) = [ln for ln in err.splitlines() if ln.startswith("Filled from the built-in take: ")]
    named = line.split(" leave as blocked (", 1)[1].split("); ", 1)[0].split(", ")
    from pikupiku_usd.model import short_name

    assert named == [f"{short_name(a)}:{c}" for a, c in built_in]
    # --fallback none: rules 5-7 alone, which leave exactly those as blocked and details the others alike, bit for bit
    assert {(u["animation"], u["channel"]) for u in v3_report["untouched"] if u["reason"] in rule_6} == set(built_in)
    assert {c["source"] for c in v3_report["channels"]} == {"references"} and "Filled from" not in v3_err
    for b, d, o in zip(blocked, detailed, v3):
        for c in b.channels:
            expected = b.channel(c) if (b.name, c) in built_in or (b.name, c) not in sources else d.channel(c)
            assert o.channel(c).tobytes() == expected.tobytes(), (b.name, c)
