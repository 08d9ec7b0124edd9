"""Lively version 4's rule 12 (docs/algorithm.md): a channel whose worst hold run loops is drawn again.

On the sample (real takes, 77-frame holds), with a limit low enough that several channels loop on
their first draw: those are re-drawn and the report says how often; the limit off gives the first
draw everywhere; the kept draw is the least periodic of the draws, recomputed here draw by draw
from the derived seeds; the result does not depend on the workers; lively 3 ignores the rule; the
option reaches the channels from the command line and the map.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pikupiku_usd import formats, sampler
from pikupiku_usd.cli import main
from pikupiku_usd.errors import MappingError, PikupikuWarning
from pikupiku_usd.mapping import load_map, parse_map
from pikupiku_usd.options import MAX_DRAWS
from pikupiku_usd.pipeline import RunOptions, detail_animations
from pikupiku_usd.pipeline.detail_pass import redraw_seed
from pikupiku_usd.quality import hold_periodicity, worst_periodicity

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "sample_assets" / "blocked_emotions.usda"
MAP = REPO / "sample_assets" / "facs_map.yaml"
#: Low enough that several of the sample's channels loop on their first draw.
LOW = 0.45


def _run(overrides, workers=None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PikupikuWarning)
        animations = formats.read(SAMPLE)
        done = detail_animations(animations, load_map(MAP), RunOptions(sampler=overrides, workers=workers))
    return {a.name: a.fps for a in animations}, {(r.animation, r.channel): r for r in done.results}


def _worst(result) -> float:
    return worst_periodicity(hold_periodicity(result.blocked, result.detailed, result.fps))


@pytest.fixture(scope="module")
def runs():
    return {"off": _run({"max_loops": "none"}), "low": _run({"max_loops": LOW})}


def test_channels_whose_first_draw_loops_are_redrawn_and_the_report_says_so(runs):
    _, first = runs["off"]
    _, low = runs["low"]
    assert first.keys() == low.keys()
    looped = {key for key, r in first.items() if (w := _worst(r)) is not None and w > LOW}
    redrawn = {key for key, r in low.items() if r.draws > 1}
    assert len(looped) >= 3
    # a looping channel (its coupled twin with it) is redrawn; a channel that did not loop, alone, is not
    twins = {(k[0], first[k].twin) for k in looped if first[k].twin is not None}
    assert looped <= redrawn <= looped | twins
    for key in first.keys() - redrawn:
        assert low[key].draws == 1 and low[key].draw == 1
        assert np.array_equal(low[key].detailed, first[key].detailed), key
    for key in redrawn:
        r = low[key]
        assert 1 <= r.draw <= r.draws <= MAX_DRAWS
        assert _worst(r) <= _worst(first[key]) or r.twin is not None  # a pair is judged by its worse channel
        # it stopped early only because it was below the limit, or ran out of draws
        assert r.draws == MAX_DRAWS or max(_worst(r), _worst(low[(key[0], r.twin)]) if r.twin else -1) <= LOW


def test_the_kept_draw_is_the_least_periodic_of_the_draws_recomputed_from_the_derived_seeds(runs):
    fps, low = runs["low"]
    alone = [r for r in low.values() if r.draws > 1 and r.twin is None]
    assert alone, "expected a channel without a twin to be re-drawn on the sample"
    for r in alone:
        scores = []
        for j in range(r.draws):
            seed = r.options.seed if j == 0 else redraw_seed(r.options.seed, j)
            options = replace(r.options, seed=seed)
            sampled = sampler.detail(r.blocked, r.references, **options.as_kwargs())
            curve = sampler.roughness_match(r.blocked, sampled, r.references, fps[r.animation]).curve
            curve = (1.0 - r.strength) * r.blocked + r.strength * curve
            scores.append(worst_periodicity(hold_periodicity(r.blocked, curve, r.fps)))
            if j + 1 == r.draw:
                assert np.array_equal(curve, r.detailed), (r.channel, j)
        assert r.draw - 1 == int(np.argmin(scores))  # the lowest, the earliest of equals
        assert all(s > LOW for s in scores[:-1])  # each draw before the last looped


def test_the_limit_off_gives_the_first_draw(runs):
    _, first = runs["off"]
    assert all(r.draws == 1 and r.draw == 1 for r in first.values())
    _, default = _run({})
    # the default limit (0.65) redraws only what loops above it; everything else is the first draw
    for key, r in default.items():
        if r.draws == 1:
            assert np.array_equal(r.detailed, first[key].detailed)
        else:
            assert _worst(first[key]) > 0.65 or _worst(first[(key[0], r.twin)]) > 0.65


def test_redraws_do_not_depend_on_the_workers(runs):
    _, low = runs["low"]
    _, one = _run({"max_loops": LOW}, workers=1)
    assert low.keys() == one.keys()
    for key in low:
        assert (low[key].draws, low[key].draw) == (one[key].draws, one[key].draw)
        assert low[key].detailed.tobytes() == one[key].detailed.tobytes(), key


def test_lively_3_ignores_the_rule():
    _, off = _run({"lively": 3, "max_loops": "none"})
    _, low = _run({"lively": 3, "max_loops": 0.05})
    assert off.keys() == low.keys()
    for key in off:
        assert low[key].draws == 1 and np.array_equal(low[key].detailed, off[key].detailed)


def test_redraw_seeds_are_derived_exactly():
    expected = int(np.random.SeedSequence([12345, 2]).generate_state(1, np.uint32)[0])
    assert redraw_seed(12345, 2) == expected
    assert redraw_seed(None, 1) == redraw_seed(0, 1)
    assert len({redraw_seed(7, j) for j in range(1, MAX_DRAWS)}) == MAX_DRAWS - 1


def _report(tmp_path, *flags, map_path=MAP):
    report = tmp_path / "r.json"
    code = main([str(SAMPLE), str(tmp_path / "out.usda"), "--map", str(map_path), "-q", "--report", str(report), *flags])
    assert code == 0
    return json.loads(report.read_text())["channels"]


def test_the_option_reaches_the_report_from_the_command_line(tmp_path):
    channels = _report(tmp_path, "--max-loops", str(LOW))
    assert {c["policy"]["max_loops"] for c in channels} == {LOW}
    assert any(c["draws"] > 1 for c in channels)
    channels = _report(tmp_path, "--max-loops", "none")
    assert {c["policy"]["max_loops"] for c in channels} == {None}
    assert {c["draws"] for c in channels} == {1}


@pytest.mark.parametrize("value", ["0", "1.5", "often"])
def test_a_bad_limit_on_the_command_line_is_refused(tmp_path, capsys, value):
    assert main([str(SAMPLE), str(tmp_path / "out.usda"), "--map", str(MAP), "--max-loops", value]) == 2
    assert "--max-loops" in capsys.readouterr().err
    assert not (tmp_path / "out.usda").exists()


def test_the_option_reaches_the_channels_from_the_map(tmp_path):
    lines = MAP.read_text().splitlines(keepends=True)
    at = next(i for i, line in enumerate(lines) if line.startswith("defaults:"))
    text = "".join(lines[: at + 1] + ["  max_loops: none\n"] + lines[at + 1 :])
    path = tmp_path / "map.yaml"
    path.write_text(text)
    (tmp_path / "reference").symlink_to(MAP.parent / "reference")
    channels = _report(tmp_path, map_path=path)
    assert {c["policy"]["max_loops"] for c in channels} == {None}


@pytest.mark.parametrize("value", ["1.5", "0", "often"])
def test_a_bad_limit_in_the_map_names_the_option(value):
    with pytest.raises(MappingError) as error:
        parse_map(f"version: 1\ndefaults:\n  max_loops: {value}\nchannels: {{}}\n", label="m.yaml")
    assert "max_loops" in str(error.value)


def test_redraws_warn_no_more_than_the_first_draw():
    # a window longer than the sample's 151-frame curves makes the sampler warn of every channel
    def warned(limit):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            done = detail_animations(formats.read(SAMPLE), load_map(MAP),
                                     RunOptions(sampler={"window": 161, "max_trace": "none", "max_loops": limit}))
        return [str(w.message) for w in caught], sum(r.draws > 1 for r in done.results)

    once, none_redrawn = warned("none")
    again, redrawn = warned(0.3)
    assert none_redrawn == 0 and redrawn > 0
    assert sum("fewer than window=161" in m for m in once) == 32
    assert again == once
