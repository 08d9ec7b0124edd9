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
from pikupiku_usd.pipeline.detail_pass import redraw_seed

REPO = Path(__file__).resolve().parents[1]


def _seed(result) -> int:
    """The seed of the draw a result kept (rule 12: draw j > 1 uses redraw_seed(seed, j - 1))."""
    return result.options.seed if result.draw == 1 else redraw_seed(result.options.seed, result.draw - 1)


def _run(overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PikupikuWarning)
        animations = formats.read(REPO / "sample_assets" / "blocked_emotions.usda")
        done = detail_animations(animations, load_map(REPO / "sample_assets" / "facs_map.yaml"),
                                 RunOptions(sampler=overrides))
    return animations, done


@pytest.mark.parametrize("version, overrides", [(3, {"lively": 3}), (4, {}), (4, {"max_loops": 0.5})])
def test_a_run_is_the_exhaustive_sampler_at_its_version(version, overrides):
    # max_loops 0.5 re-draws several channels (rule 12): each is the exhaustive twin at its kept draw's seed
    animations, done = _run(overrides)
    fps = {a.name: a.fps for a in animations}
    results = {(r.animation, r.channel): r for r in done.results}
    assert len(results) >= 20
    checked = 0
    for (animation, channel), r in results.items():
        assert r.options.lively == version
        twin = results.get((animation, r.twin)) if r.twin else None
        kwargs = r.options.as_kwargs() | {"seed": _seed(r)}
        if twin is not None:
            if channel > twin.channel:  # each pair once, from the name that sorts first
                continue
            pair = sampler.detail_twins_brute_force(
                r.blocked, twin.blocked, r.references, twin.references,
                **(r.options.twin_kwargs() | {"seed": (_seed(r), _seed(twin))}),
            )
            # Which is A: the sampler's left twin; try both orders, one must match exactly.
            swapped = sampler.detail_twins_brute_force(
                twin.blocked, r.blocked, twin.references, r.references,
                **(r.options.twin_kwargs() | {"seed": (_seed(twin), _seed(r))}),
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
    if "max_loops" in overrides:  # the case is only a test of rule 12 if it re-drew, and kept a later draw
        assert any(r.draw > 1 for r in results.values())


def test_versions_differ_on_the_sample():
    _, three = _run({"lively": 3})
    _, four = _run({})
    a = {(r.animation, r.channel): r.detailed for r in three.results}
    b = {(r.animation, r.channel): r.detailed for r in four.results}
    assert a.keys() == b.keys()
    assert all(not np.array_equal(a[key], b[key]) for key in a)
