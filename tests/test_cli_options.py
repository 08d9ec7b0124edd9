"""Every command-line option reaches each channel's effective options (as the --report shows them)."""

from __future__ import annotations

import json

import pytest

from pikupiku_usd.cli import main
from pikupiku_usd.pipeline import channel_seed

from builders import MAP, blocked_stage, openface_csv

ANIM = "/Root/Skel/Anim"


@pytest.fixture
def scene(tmp_path):
    openface_csv(tmp_path / "ref.csv")
    openface_csv(tmp_path / "extra.csv", frames=300, seed=3)
    blocked_stage(tmp_path / "blocked.usda")
    (tmp_path / "map.yaml").write_text(MAP)
    return tmp_path


def report_of(tmp_path, *flags, name="r"):
    """The report's channels by name, and the report. The trace guard is off unless a flag sets it:
    these tests follow options to the channels, which must then all be detailed."""
    out, report = tmp_path / f"{name}.usda", tmp_path / f"{name}.json"
    guard = [] if "--max-trace" in flags else ["--max-trace", "none"]
    code = main([str(tmp_path / "blocked.usda"), str(out), "--map", str(tmp_path / "map.yaml"), "-q", "--report", str(report), *guard, *flags])
    assert code == 0
    document = json.loads(report.read_text())
    return {c["channel"]: c for c in document["channels"]}, document


@pytest.mark.parametrize(
    "flag, value, option, expected",
    [
        ("--window", "11", "window", 11),
        ("--alpha", "0.55", "alpha", 0.55),
        ("--sigma", "1.25", "sigma", 1.25),
        ("--k", "3", "k", 3),
        ("--mode", "paper", "mode", "paper"),
        ("--range", "reference", "range", "reference"),
    ],
)
def test_a_sampler_flag_reaches_every_channel_it_does_not_override(scene, flag, value, option, expected):
    channels, _ = report_of(scene, flag, value)
    # mouthSmileLeft's own entry sets alpha 0.8: the channel's entry wins over the command line
    jaw = channels["jawOpen"]["options"]
    assert jaw[option] == expected
    smile = channels["mouthSmileLeft"]["options"]
    assert smile[option] == (0.8 if option == "alpha" else expected)


def test_without_flags_the_map_defaults_apply(scene):
    channels, _ = report_of(scene)
    assert channels["jawOpen"]["options"]["window"] == 9 and channels["jawOpen"]["options"]["alpha"] == 0.9
    assert channels["jawOpen"]["options"]["sigma"] == pytest.approx(9 / 6.4)


@pytest.mark.parametrize("flag, value, option", [("--guard", "4", "guard"), ("--band", "0.2", "band")])
def test_lively_flags_reach_the_channels(scene, flag, value, option):
    channels, _ = report_of(scene, "--mode", "lively", flag, value)
    assert channels["jawOpen"]["options"][option] == json.loads(value)
    assert channels["jawOpen"]["options"]["mode"] == "lively"


def test_lively_flags_with_paper_mode_are_refused(scene, capsys):
    code = main([str(scene / "blocked.usda"), str(scene / "o.usda"), "--map", str(scene / "map.yaml"), "--mode", "paper", "--guard", "3"])
    err = capsys.readouterr().err
    assert code == 1 and "guard given with mode paper" in err and not (scene / "o.usda").exists()


def test_strength_flag_reaches_every_channel_it_does_not_override(scene):
    (scene / "map.yaml").write_text(MAP.replace("{au: AU12, alpha: 0.8}", "{au: AU12, alpha: 0.8, strength: 0.25}"))
    channels, document = report_of(scene, "--strength", "0.5")
    assert channels["jawOpen"]["strength"] == 0.5 and channels["mouthSmileLeft"]["strength"] == 0.25
    assert document["provenance"]["run"]["command_line"] == {"strength": 0.5, "max_trace": "none"}
    blocked, _ = report_of(scene, "--strength", "0", name="zero")
    assert blocked["jawOpen"]["quality"]["trace_max"] == 0.0  # strength 0 gives back the blocked curve


def test_strength_flag_is_checked(scene, capsys):
    code = main([str(scene / "blocked.usda"), str(scene / "o.usda"), "--map", str(scene / "map.yaml"), "--strength", "1.5"])
    assert code == 2 and "--strength: expected a number from 0 to 1" in capsys.readouterr().err
    assert not (scene / "o.usda").exists()


def test_seed_reaches_each_channel_as_its_derived_seed(scene):
    channels, _ = report_of(scene, "--seed", "41", "--k", "2")
    for name, entry in channels.items():
        assert entry["options"]["seed"] == channel_seed(41, ANIM, name)
    other, _ = report_of(scene, "--seed", "42", "--k", "2", name="r2")
    assert all(other[n]["options"]["seed"] != channels[n]["options"]["seed"] for n in channels)


def test_fps_resamples_the_animation(scene):
    channels, _ = report_of(scene, "--fps", "60")
    # the rate given, exactly: 1 / the median step of 161 frame times would be 60.00000000000021
    assert all(entry["fps"] == 60.0 for entry in channels.values())
    assert channels["jawOpen"]["frames"] == 161  # 0 .. 80 frames at 30 fps is 0 .. 160 at 60


def test_the_report_gives_the_rate_the_file_states(scene):
    channels, _ = report_of(scene)
    # framesPerSecond 30 (81 frame times would say 30.000000000000007)
    assert [entry["fps"] for entry in channels.values()] == [30.0] * len(channels)


def test_reference_adds_to_the_maps_references(scene):
    base, _ = report_of(scene)
    more, document = report_of(scene, "--reference", str(scene / "extra.csv"), name="r2")
    assert [r["path"] for r in document["provenance"]["references"]][-1] == str(scene / "extra.csv")
    assert more["jawOpen"]["reference_frames"] > base["jawOpen"]["reference_frames"]


def test_the_report_records_hashes_and_untouched_channels(scene):
    import hashlib

    _, document = report_of(scene)
    record = document["provenance"]
    assert record["input"]["sha256"] == hashlib.sha256((scene / "blocked.usda").read_bytes()).hexdigest()
    assert record["map"]["sha256"] == hashlib.sha256((scene / "map.yaml").read_bytes()).hexdigest()
    assert document["untouched"] == [{"animation": ANIM, "channel": "eyeBlinkLeft", "reason": "null in map", "detail": ""}]


def test_allow_external_uris_reaches_the_glTF_reader_in_run_and_inspect(tmp_path, capsys):
    from gltf_builders import WeightsTrack, morph_gltf, save
    import numpy as np

    openface_csv(tmp_path / "ref.csv")
    (tmp_path / "map.yaml").write_text("version: 1\nreferences: [ref.csv]\nchannels: {target0: AU12}\n")
    (tmp_path / "in").mkdir()
    values = np.linspace(0.0, 0.6, 40).reshape(-1, 1)
    source = save(morph_gltf(1, [WeightsTrack(times=np.arange(40) / 30.0, values=values)], target_names=["target0"]), tmp_path / "in" / "take.gltf")
    (tmp_path / "in" / "take.bin").rename(tmp_path / "shared.bin")
    document = json.loads(source.read_text())
    document["buffers"][0]["uri"] = "../shared.bin"
    source.write_text(json.dumps(document))
    out = tmp_path / "out.glb"
    run = [str(source), str(out), "--map", str(tmp_path / "map.yaml"), "-q"]
    assert main(run) == 1 and not out.exists()
    assert "--allow-external-uris" in capsys.readouterr().err
    assert main(["inspect", str(source)]) == 1
    capsys.readouterr()
    assert main(["inspect", str(source), "--allow-external-uris"]) == 0
    assert main([*run, "--allow-external-uris"]) == 0 and out.is_file()


def test_a_failed_preview_leaves_nothing_written(scene, capsys):
    # The blocked stage drives no mesh: the preview fails after the output, plot and report
    # were staged, and the run writes none of them.
    out, plot, report, preview = (scene / n for n in ("o.usda", "p.png", "r.json", "v.gif"))
    code = main([str(scene / "blocked.usda"), str(out), "--map", str(scene / "map.yaml"), "-q",
                 "--plot", str(plot), "--report", str(report), "--preview", str(preview)])
    err = capsys.readouterr().err
    assert code == 1 and "drives no mesh" in err and len(err.strip().splitlines()) == 1
    assert not any(p.exists() for p in (out, plot, report, preview))
    assert sorted(p.name for p in scene.iterdir()) == ["blocked.usda", "extra.csv", "map.yaml", "ref.csv"]


def test_preview_is_written_with_the_output(tmp_path, capsys):
    from pathlib import Path

    samples = Path(__file__).resolve().parents[1] / "sample_assets"
    out, preview = tmp_path / "o.glb", tmp_path / "v.gif"
    code = main([str(samples / "blocked_emotions.glb"), str(out), "--map", str(samples / "facs_map.yaml"),
                 "-q", "--preview", str(preview)])
    assert code == 0 and out.is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.glb", "v_angry.gif", "v_happy.gif", "v_sad.gif"]


def test_preview_must_be_gif_or_mp4(scene, capsys):
    code = main([str(scene / "blocked.usda"), str(scene / "o.usda"), "--map", str(scene / "map.yaml"), "--preview", str(scene / "v.png")])
    assert code == 1 and "--preview writes .gif or .mp4" in capsys.readouterr().err
