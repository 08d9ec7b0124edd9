"""Lively mode's versions in a run: ``lively: 3`` is version 3's sampler output, untouched; version 4
(the default) is its sampler output finished by the drift removal and the roughness match.

Each detailed channel of the sample run is recomputed from what the result records (its blocked
curve, references, options and seed, its twin) with the exhaustive twin of the sampler at that
version, so a run that applied the wrong version, or finished version 3's output, fails.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from pikupiku_usd import formats, sampler
from pikupiku_usd.errors import PikupikuWarning
from pikupiku_usd.mapping import load_map
from pikupiku_usd.pipeline import RunOptions, detail_animations

REPO = Path(__file__).resolve().parents[1]


def _run(overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PikupikuWarning)
        animations = formats.read(REPO / "sample_assets" / "blocked_emotions.usda")
        done = detail_animations(animations, load_map(REPO / "sample_assets" / "facs_map.yaml"),
                                 RunOptions(sampler=overrides))
    return animations, done


@pytest.mark.parametrize("version", [3, 4])
def test_a_run_is_the_exhaustive_sampler_at_its_version(version):
    animations, done = _run({} if version == 4 else {"lively": 3})
    fps = {a.name: a.fps for a in animations}
    results = {(r.animation, r.channel): r for r in done.results}
    assert len(results) >= 20
    checked = 0
    for (animation, channel), r in results.items():
        assert r.options.lively == version
        twin = results.get((animation, r.twin)) if r.twin else None
        kwargs = r.options.as_kwargs()
        if twin is not None:
            if channel > twin.channel:  # each pair once, from the name that sorts first
                continue
            pair = sampler.detail_twins_brute_force(
                r.blocked, twin.blocked, r.references, twin.references,
                **(r.options.twin_kwargs() | {"seed": (r.options.seed, twin.options.seed)}),
            )
            # Which is A: the sampler's left twin; try both orders, one must match exactly.
            swapped = sampler.detail_twins_brute_force(
                twin.blocked, r.blocked, twin.references, r.references,
                **(r.options.twin_kwargs() | {"seed": (twin.options.seed, r.options.seed)}),
            )[::-1]
            todo = [(r, (pair[0], swapped[0])), (twin, (pair[1], swapped[1]))]
        else:
            todo = [(r, (sampler.detail_brute_force(r.blocked, r.references, **kwargs),))]
        for result, candidates in todo:
            finished = [
                sampler.roughness_match(result.blocked, s, result.references, fps[animation]).curve if version == 4 else s
                for s in candidates
            ]
            assert any(np.array_equal(result.detailed, f) for f in finished), (animation, result.channel)
            checked += 1
    assert checked == len(results)


def test_versions_differ_on_the_sample():
    _, three = _run({"lively": 3})
    _, four = _run({})
    a = {(r.animation, r.channel): r.detailed for r in three.results}
    b = {(r.animation, r.channel): r.detailed for r in four.results}
    assert a.keys() == b.keys()
    assert all(not np.array_equal(a[key], b[key]) for key in a)
