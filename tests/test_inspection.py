"""pikupiku-usd inspect: the report's documented fields, text and JSON."""

from __future__ import annotations

import json

import pytest

from pikupiku_usd.cli import main
from pikupiku_usd.inspection import inspect_file
from builders import MAP, blocked_stage, openface_csv


@pytest.fixture
def files(tmp_path):
    openface_csv(tmp_path / "ref.csv", frames=300)
    blocked_stage(tmp_path / "blocked.usda")
    (tmp_path / "map.yaml").write_text(MAP)
    return tmp_path


def test_animation_report_fields(files):
    report = inspect_file(files / "blocked.usda")
    assert report["kind"] == "animation" and report["format"] == "USD"
    (anim,) = report["animations"]
    assert anim["name"] == "/Root/Skel/Anim"
    assert anim["channels"] == ["jawOpen", "mouthSmileLeft", "eyeBlinkLeft"]
    assert anim["frames"] == 81 and anim["fps"] == 30
    assert anim["start_seconds"] == 0 and anim["end_seconds"] == pytest.approx(80 / 30)
    assert "mapping" not in anim


def test_animation_report_with_map(files):
    report = inspect_file(files / "blocked.usda", map_path=files / "map.yaml")
    rows = {r["channel"]: r for r in report["animations"][0]["mapping"]}
    assert list(rows) == ["jawOpen", "mouthSmileLeft", "eyeBlinkLeft"]
    assert rows["jawOpen"]["action_unit"] == "AU26" and rows["jawOpen"]["detailed"]
    # 300 frames at 30 fps of reference, one segment
    assert rows["jawOpen"]["reference_frames"] == 300 and rows["jawOpen"]["reference_segments"] == 1
    assert rows["mouthSmileLeft"]["alpha"] == 0.8 and rows["mouthSmileLeft"]["window"] == 9
    assert rows["eyeBlinkLeft"] == {
        "channel": "eyeBlinkLeft", "action_unit": None, "detailed": False, "source": None, "reason": "null in map",
        "coverage": None, "built_in_coverage": None, "range_scale": None, "window": None, "alpha": None,
        "strength": None, "reference_segments": 0, "reference_frames": 0,
    }
    assert rows["jawOpen"]["coverage"].startswith("covered") and rows["jawOpen"]["reason"] is None
    assert rows["jawOpen"]["source"] == "references" and rows["jawOpen"]["built_in_coverage"] is None
    assert report["references"] == [str(files / "ref.csv")]


def test_inspect_says_which_channels_the_references_cover(files, capsys):
    # AU12 rests at 0.02 and never moves (still); AU26 moves from 0 to 0.1, so the blocked
    # 0.6 needs it scaled x6.3 (scale); with --fallback none both are then left as blocked,
    # before any run.
    lines = ["frame, face_id, timestamp, confidence, success, AU12_r, AU26_r"]
    lines += [f"{i + 1}, 0, {i / 30!r}, 0.98, 1, 0.10, {0.5 * (i % 60 < 30):.2f}" for i in range(300)]
    (files / "flat.csv").write_text("\n".join(lines) + "\n")
    text = (files / "map.yaml").read_text().replace("ref.csv", "flat.csv")
    (files / "flat.yaml").write_text(text.replace("defaults: {", "defaults: {fallback: none, "))
    report = inspect_file(files / "blocked.usda", map_path=files / "flat.yaml")
    rows = {r["channel"]: r for r in report["animations"][0]["mapping"]}
    assert (rows["mouthSmileLeft"]["detailed"], rows["mouthSmileLeft"]["reason"]) == (False, "still")
    assert "do not move it" in rows["mouthSmileLeft"]["coverage"] and rows["mouthSmileLeft"]["range_scale"] == 1.0
    assert (rows["jawOpen"]["detailed"], rows["jawOpen"]["reason"]) == (False, "scale")
    assert rows["jawOpen"]["range_scale"] == pytest.approx(1.05 * 0.6 / 0.1, rel=1e-6)
    assert all(rows[c]["source"] is None and rows[c]["built_in_coverage"] is None for c in ("jawOpen", "mouthSmileLeft"))
    assert main(["inspect", str(files / "blocked.usda"), "--map", str(files / "flat.yaml")]) == 0
    out = capsys.readouterr().out
    assert "mouthSmileLeft" in out and "left as blocked (still: the references do not move it" in out
    assert "left as blocked (scale: the references would have to be scaled x6.3" in out
    # coverage: detail in the map: both are detailed
    (files / "flat.yaml").write_text((files / "flat.yaml").read_text().replace("defaults: {", "defaults: {coverage: detail, "))
    rows = {r["channel"]: r for r in inspect_file(files / "blocked.usda", map_path=files / "flat.yaml")["animations"][0]["mapping"]}
    assert rows["jawOpen"]["detailed"] and rows["mouthSmileLeft"]["detailed"]


def test_inspect_says_which_channels_the_built_in_take_will_cover(files, capsys):
    # As above, but with the default fallback: the built-in take (a Live Link Face take with
    # jawOpen and mouthSmileLeft by name) moves both, at levels that need no 3x scale.
    lines = ["frame, face_id, timestamp, confidence, success, AU12_r, AU26_r"]
    lines += [f"{i + 1}, 0, {i / 30!r}, 0.98, 1, 0.10, {0.5 * (i % 60 < 30):.2f}" for i in range(300)]
    (files / "flat.csv").write_text("\n".join(lines) + "\n")
    (files / "flat.yaml").write_text((files / "map.yaml").read_text().replace("ref.csv", "flat.csv"))
    rows = {r["channel"]: r for r in inspect_file(files / "blocked.usda", map_path=files / "flat.yaml")["animations"][0]["mapping"]}
    for channel, reason in (("mouthSmileLeft", "still"), ("jawOpen", "scale")):
        row = rows[channel]
        assert (row["detailed"], row["source"], row["reason"]) == (True, "built-in", reason), row
        assert row["built_in_coverage"].startswith("covered")
    assert rows["eyeBlinkLeft"]["source"] is None  # null in the map: nothing to fall back for
    assert main(["inspect", str(files / "blocked.usda"), "--map", str(files / "flat.yaml")]) == 0
    out = capsys.readouterr().out
    assert "from the built-in take (the references leave it: still: the references do not move it" in out
    assert "from the built-in take (the references leave it: scale: " in out
    # fallback: none on one channel's entry: that one stays as blocked
    (files / "flat.yaml").write_text((files / "flat.yaml").read_text().replace("jawOpen: AU26", "jawOpen: {au: AU26, fallback: none}"))
    rows = {r["channel"]: r for r in inspect_file(files / "blocked.usda", map_path=files / "flat.yaml")["animations"][0]["mapping"]}
    assert (rows["jawOpen"]["detailed"], rows["jawOpen"]["source"]) == (False, None)
    assert rows["mouthSmileLeft"]["source"] == "built-in"


def test_reference_report(files):
    report = inspect_file(files / "ref.csv", fps=15)
    assert report["kind"] == "reference" and report["fps"] == 15
    names = {c["name"]: c for c in report["channels"]}
    assert set(names) == {"AU12", "AU26"}
    assert names["AU12"]["segments"] == 1 and names["AU12"]["frames"] == 150
    assert names["AU12"]["seconds"] == pytest.approx(10.0)


def test_cli_inspect_json_and_text(files, capsys):
    assert main(["inspect", str(files / "blocked.usda"), "--map", str(files / "map.yaml"), "--json"]) == 0
    out, _ = capsys.readouterr()
    data = json.loads(out)
    assert data["animations"][0]["mapping"][0]["channel"] == "jawOpen"
    assert main(["inspect", str(files / "blocked.usda"), "--map", str(files / "map.yaml")]) == 0
    out, _ = capsys.readouterr()
    assert "jawOpen" in out and "AU26" in out and "untouched (null in map)" in out


def test_a_file_named_inspect_is_reached_as_dot_slash(files, capsys, monkeypatch):
    monkeypatch.chdir(files)
    (files / "inspect").write_text("")
    code = main(["./inspect", "out.usda", "--map", "map.yaml"])
    _, err = capsys.readouterr()
    assert code == 1 and "unknown file extension" in err


def test_cli_inspect_missing_file(files, capsys):
    assert main(["inspect", str(files / "nope.usda")]) == 1
    _, err = capsys.readouterr()
    assert err.startswith("pikupiku-usd: error: ") and "no such file" in err
