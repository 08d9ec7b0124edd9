import json
from pathlib import Path

import pytest

from pikupiku_usd import options as opts
from pikupiku_usd.errors import MappingError
from pikupiku_usd.mapping import load_map, load_schema, normalize_name, parse_map

REPO = Path(__file__).resolve().parents[1]

ISSUE_EXAMPLE = """\
version: 1
defaults:                  # sampler options for every channel
  window: 15
  alpha: 0.9
references:
  - reference/take1.csv
channels:
  browInnerUp: AU01
  mouthSmileLeft: {au: AU12, alpha: 0.85, window: 21}
  eyeBlinkLeft: null       # listed on purpose: left untouched
unmapped: keep
"""


def write(tmp_path, text, name="facs_map.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_shipped_schema_is_the_repository_schema():
    assert load_schema() == json.loads((REPO / "schemas" / "facs_map.schema.json").read_text())


def test_issue_example_loads_and_resolves_references_next_to_the_yaml(tmp_path):
    m = load_map(write(tmp_path, ISSUE_EXAMPLE))
    assert [r.path for r in m.references] == [tmp_path / "reference" / "take1.csv"]
    assert m.channels["browInnerUp"].action_unit == "AU01"
    assert m.channels["eyeBlinkLeft"] is None
    assert dict(m.channels["mouthSmileLeft"].overrides) == {"alpha": 0.85, "window": 21}


def test_plan_precedence_channel_over_cli_over_map_defaults(tmp_path):
    m = load_map(write(tmp_path, ISSUE_EXAMPLE))
    plan = m.plan(["browInnerUp", "mouthSmileLeft", "eyeBlinkLeft", "jawOpen"], cli_options={"alpha": 0.5, "window": None})
    by = {p.channel: p for p in plan.detailed}
    assert by["browInnerUp"].options.alpha == 0.5  # CLI beats map defaults
    assert by["browInnerUp"].options.window == 15  # None on the CLI leaves the map default
    assert by["mouthSmileLeft"].options.alpha == 0.85  # the channel's own entry beats the CLI
    assert by["mouthSmileLeft"].options.window == 21
    assert by["browInnerUp"].strength == opts.DEFAULT_STRENGTH
    assert dict(plan.untouched) == {"eyeBlinkLeft": "null in map", "jawOpen": "not in map"}


def test_package_defaults_apply_without_map_defaults():
    m = parse_map("version: 1\nchannels: {jawOpen: AU26}\n")
    (p,) = m.plan(["jawOpen"]).detailed
    assert (p.options.window, p.options.alpha, p.options.k, p.options.sigma) == (
        opts.DEFAULTS['window'], opts.DEFAULTS['alpha'], opts.DEFAULTS['k'], opts.DEFAULTS['sigma'])


def test_channel_without_au_draws_on_its_own_name():
    m = parse_map("version: 1\nchannels:\n  tongueOut: {strength: 0.5}\n")
    (p,) = m.plan(["tongueOut"]).detailed
    assert p.action_unit is None and p.reference_names() == ("tongueOut",) and p.strength == 0.5


@pytest.mark.parametrize(
    "a, b",
    [
        ("browDownLeft", "browDown_L"),
        ("BrowDownLeft", "browDownLeft"),
        ("mouthSmile_R", "mouthSmileRight"),
        ("Model:Face:jawOpen", "jawOpen"),
        ("eyeBlink.L", "eyeBlinkLeft"),
    ],
)
def test_normalized_names_meet(a, b):
    assert normalize_name(a) == normalize_name(b)


def test_normalization_keeps_distinct_names_apart():
    assert normalize_name("mouthFunnel") != normalize_name("mouthFunne_L")
    assert normalize_name("browDownLeft") != normalize_name("browDownRight")
    assert normalize_name("mouthRollLower") != normalize_name("mouthRollUpper")


def test_exact_matching_does_not_normalize():
    m = parse_map("version: 1\nmatch: exact\nchannels: {browDownLeft: AU04}\n")
    plan = m.plan(["browDown_L"])
    assert not plan.detailed and plan.untouched == (("browDown_L", "not in map"),)


def test_unmapped_error_names_the_channel():
    m = parse_map("version: 1\nunmapped: error\nchannels: {jawOpen: AU26}\n", label="m.yaml")
    with pytest.raises(MappingError, match=r"m.yaml: channel 'tongueOut' .*not in the map"):
        m.plan(["jawOpen", "tongueOut"])


def test_two_input_channels_on_one_entry_is_an_error():
    m = parse_map("version: 1\nchannels: {browDownLeft: AU04}\n", label="m.yaml")
    with pytest.raises(MappingError, match="both match map entry 'browDownLeft'"):
        m.plan(["browDownLeft", "browDown_L"])


def test_map_keys_colliding_under_normalization_is_an_error():
    m = parse_map("version: 1\nchannels: {browDownLeft: AU04, browDown_L: AU04}\n", label="m.yaml")
    with pytest.raises(MappingError, match="same name under 'match: normalized'"):
        m.plan(["jawOpen"])


def test_missing_from_lists_map_keys_absent_from_input():
    m = parse_map("version: 1\nchannels: {browDownLeft: AU04, jawOpen: AU26, tongueOut: null}\n")
    assert m.missing_from(["browDown_L"]) == ["jawOpen"]  # null entries need no channel


@pytest.mark.parametrize(
    "text, expected",
    [
        ("version: 1\nchannels:\n  a: {au: AU12, alhpa: 0.5}\n", r"m.yaml:3: channels.a: unknown key\(s\) 'alhpa'; allowed here: alpha, au"),
        ("version: 1\nchannels:\n  a: AU1\n", r"m.yaml:3: channels.a: 'AU1' is not an action unit name; write 'AU' and two digits"),
        ("version: 1\nchannels:\n  a: {au: au12}\n", r"m.yaml:3: channels.a.au: 'au12' is not an action unit name"),
        ("version: 1\nchannels:\n  a: {au: AU12, window: 4}\n", r"m.yaml:3: channels.a.window: window 4 is even; use an odd"),
        ("version: 1\nchannels:\n  a: {au: AU12, window: 1}\n", r"channels.a.window: 1 is less than the minimum of 3"),
        ("version: 1\ndefaults:\n  alpha: 2\nchannels: {}\n", r"m.yaml:3: defaults.alpha: 2 is greater than the maximum of 1; use a number from 0 to 1"),
        ("version: 1\ndefaults: {au: AU01}\nchannels: {}\n", r"defaults: unknown key\(s\) 'au'"),
        ("version: 1\nchannels:\n  a: {au: AU12, k: 0}\n", r"channels.a.k: 0 is less than the minimum of 1"),
        ("version: 1\nchannels:\n  a: {au: AU12, strength: 1.5}\n", r"channels.a.strength: 1.5 is greater than the maximum of 1"),
        ("version: 1\nchannels:\n  a: 5\n", r"channels.a: 5 is not a channel entry"),
        ("version: 1\nchannels: {}\nunmapped: drop\n", r"m.yaml:3: unmapped: .*use 'keep' or 'error'"),
        ("version: 1\nchannels: {}\nidle_channels: some\n", r"m.yaml:3: idle_channels: .*use 'keep' or 'detail'"),
        ("version: 2\nchannels: {}\n", r"m.yaml:1: version: 1 was expected; write 'version: 1'"),
        ("channels: {}\n", r"'version' is a required property; add it"),
        ("version: 1\nchannels: {}\nfoo: 1\n", r"unknown key\(s\) 'foo'"),
        ("version: 1\nchannels:\n  a: AU01\n  a: AU02\n", r"m.yaml:4: invalid YAML: duplicate key 'a' \(first at line 3\)"),
        ("version: 1\nchannels: [\n", r"m.yaml:\d+: invalid YAML"),
        ("- just\n- a list\n", r"m.yaml: the map must be a YAML mapping"),
        ("version: 1\nreferences: [{path: a.csv, min_confidence: 2}]\nchannels: {}\n", r"references\[0\].min_confidence: 2 is greater"),
        # Found in review: a string window was "even", .nan passed the bounds (a raw
        # ValueError from the model later), and YAML 1.1's 1e-3 is text.
        ("version: 1\nchannels:\n  a: {au: AU12, window: abc}\n", r"m.yaml:3: channels.a.window: 'abc' is not of type 'integer'"),
        ("version: 1\nchannels:\n  a: {au: AU12, window: true}\n", r"channels.a.window: True is not of type 'integer'"),
        ("version: 1\nchannels:\n  a: {au: AU12, strength: .nan}\n", r"m.yaml:3: channels.a.strength: nan is not a finite number; use a number from 0 to 1"),
        ("version: 1\ndefaults:\n  sigma: .inf\nchannels: {}\n", r"m.yaml:3: defaults.sigma: inf is not a finite number; use a positive number"),
        ("version: 1\nreferences: [{path: a.csv, source_fps: .nan}]\nchannels: {}\n", r"m.yaml:2: references\[0\].source_fps: nan is not a finite"),
        ("version: 1\ndefaults:\n  sigma: 1e-3\nchannels: {}\n", r"defaults.sigma: '1e-3' is not of type .*YAML 1.1 reads 1e-3 as text: write 1.0e-3"),
    ],
)
def test_bad_maps_give_one_line_with_file_line_path_and_fix(text, expected):
    with pytest.raises(MappingError, match=expected) as info:
        parse_map(text, label="m.yaml")
    assert "\n" not in str(info.value)


def test_whole_numbers_written_with_a_point_are_integers():
    # Found in review: JSON Schema's integers include 21.0, which the map accepted and
    # the sampler then refused (window=21.0) without naming the map.
    m = parse_map("version: 1\ndefaults: {k: 2.0}\nchannels:\n  a: {au: AU12, window: 21.0}\n")
    (p,) = m.plan(["a"]).detailed
    assert (p.options.window, p.options.k) == (21, 2)
    assert type(p.options.window) is int and type(p.options.k) is int


def test_missing_map_file(tmp_path):
    with pytest.raises(MappingError, match="map file not found; check the --map path"):
        load_map(tmp_path / "nope.yaml")


# ---------------------------------------------------------------------------
# Untrusted YAML: bounded size, depth and alias expansion


def _one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text
    return text


def test_nested_aliases_are_refused_before_they_expand():
    # The "billion laughs" shape: 9 levels of 9 aliases stand for 9**9 values.
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 10):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]")
    text = "version: 1\nchannels: {jawOpen: AU26}\n" + "\n".join(lines) + "\n"
    with pytest.raises(MappingError) as info:
        parse_map(text, label="laughs.yaml")
    message = _one_line(info)
    assert message.startswith("laughs.yaml:") and "anchors and aliases" in message and "100,000" in message


def test_a_few_aliases_are_fine():
    text = "version: 1\ndefaults: &d {window: 21}\nchannels:\n  jawOpen: {au: AU26, <<: *d}\n"
    (plan,) = parse_map(text).plan(["jawOpen"]).detailed
    assert plan.options.window == 21


@pytest.mark.parametrize("opening, closing", [("[", "]"), ("{a: ", "}")])
def test_deep_nesting_is_a_map_error_not_a_recursion_error(opening, closing):
    depth = 20_000
    text = "version: 1\nchannels: {jawOpen: AU26}\nx: " + opening * depth + "1" + closing * depth + "\n"
    with pytest.raises(MappingError) as info:
        parse_map(text, label="deep.yaml")
    message = _one_line(info)
    assert message.startswith("deep.yaml:3:") and "deeper than 64 levels" in message


def test_a_huge_map_file_is_refused_without_reading_it_all(tmp_path):
    path = tmp_path / "huge.yaml"
    path.write_text("version: 1\nchannels: {jawOpen: AU26}\n" + "#" * (2 << 20) + "\n")
    with pytest.raises(MappingError, match="larger than 1024 KiB"):
        load_map(path)


def test_a_folder_as_map_is_a_map_error(tmp_path):
    with pytest.raises(MappingError, match="is a folder"):
        load_map(tmp_path)


# ---------------------------------------------------------------------------
# Did you mean


def test_a_misspelt_map_entry_is_named_with_its_line_and_the_likely_channel():
    m = parse_map("version: 1\nchannels:\n  jawOpen: AU26\n  mouthSmlieLeft: AU12\n", label="m.yaml")
    missing = m.missing_from(["jawOpen", "mouthSmileLeft", "mouthSmileRight"])
    assert missing == ["mouthSmlieLeft"]
    assert m.typos(["jawOpen", "mouthSmileLeft", "mouthSmileRight"], missing) == [("mouthSmlieLeft", "mouthSmileLeft")]
    assert m.line_of("mouthSmlieLeft") == "m.yaml:4"


def test_an_entry_far_from_every_channel_is_not_called_a_typo():
    m = parse_map("version: 1\nchannels:\n  tongueOut: AU19\n")
    assert m.typos(["jawOpen", "mouthSmileLeft"], ["tongueOut"]) == []


def test_unmapped_error_points_at_the_misspelt_entry():
    m = parse_map("version: 1\nunmapped: error\nchannels:\n  jawOpen: AU26\n  mouthSmlieLeft: AU12\n", label="m.yaml")
    with pytest.raises(MappingError) as info:
        m.plan(["jawOpen", "mouthSmileLeft"])
    message = _one_line(info)
    assert "'mouthSmileLeft' is not in the map" in message and "'mouthSmlieLeft' (line 5) looks like a typo" in message


def test_an_action_unit_facs_does_not_define_is_a_warning_with_neighbours():
    from pikupiku_usd.errors import PikupikuWarning

    with pytest.warns(PikupikuWarning, match=r"m.yaml:3: channels.browInnerUp: AU03 is not a FACS action unit; did you mean AU02 or AU04\?"):
        parse_map("version: 1\nchannels:\n  browInnerUp: AU03\n  jawOpen: AU26\n", label="m.yaml")


def test_lively_only_options_with_paper_mode_are_a_map_error():
    m = parse_map("version: 1\ndefaults: {mode: paper}\nchannels:\n  jawOpen: {au: AU26, guard: 4}\n", label="m.yaml")
    with pytest.raises(MappingError, match="channels.jawOpen: guard given with mode paper"):
        m.plan(["jawOpen"])


def test_every_sampler_option_is_in_the_schema():
    # The schema is data: it must name exactly the options SamplerOptions defines.
    spec = load_schema()["$defs"]["options"]["properties"]
    assert set(spec) == set(opts.OPTION_NAMES)
