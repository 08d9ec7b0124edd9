"""The non-parametric sampler: re-synthesise a blocked curve from reference motion.

A pure function of curves and options (no paths, no printing), implementing
``docs/algorithm.md`` (the paper's section 3, lively mode and its version 3 rules 5 and 7):
every run of ``window`` consecutive reference frames is a patch, and each frame of the
output is copied from the patch nearest (Gaussian-weighted L1, ``alpha`` on the
synthesized left part, ``1 - alpha`` on the blocked right part) to the window around it.

* ``mode='lively'`` (the default): every frame ``t = 0 .. T-1`` is one step whose
  window is cut at the curve's ends; a patch whose centre frame was copied in the
  last ``guard`` steps is not a candidate, nor (with ``band``) one whose centre is
  farther than ``band`` from the blocked value, unless that would leave none; with
  ``range='match'`` (the default here) the references are first brought to the
  blocked curve's levels by :func:`level_match`.
* ``mode='paper'``: the paper's four steps, a start patch chosen on the right part
  of the first window, a scan, and a finish patch chosen on the left part.
* Twins (:func:`detail_twins`, rule 7): two lively channels, left and right, share
  one patch position at the steps where their blocking agrees.

* Version 4 (``lively=4``, the default; ``lively=3`` is version 3 exactly): the guard's
  tenure is drawn at every step, ``G_t = min(G + r_t, T)`` with ``r_t`` uniform in
  ``0 .. 12 G`` from the channel's generator (one vector draw before any ``k`` draw; twins:
  the left twin's, for both). After sampling, :func:`roughness_match` removes the detail's
  slow drift and smooths it just enough to bring its hold jerk to the take's; the pipeline
  applies it, per channel, before the strength blend.

Which channels are detailed at all (coverage, the trace guard, which twins pair) is
the pipeline's policy, not the sampler's.

Each function has an exhaustive twin, plain NumPy, the reference and test oracle
(:mod:`pikupiku_usd.sampler._brute`): :func:`detail_brute_force` and
:func:`detail_twins_brute_force`. The default path is a compiled exact search with
pruning that returns bit-for-bit the same frames; how it prunes, and why that is
exact, is described once, in :mod:`pikupiku_usd.sampler._search`.

Random choice among the k nearest (``k > 1``), one exact rule shared by both:
every choice (paper: start, each scan frame in order, finish; lively: each frame in
order) ranks the candidates by ``(distance, r, p)`` (a stable sort of the distances
in patch order), keeps the first ``k_eff = min(k, number of candidates)``, and
takes the one at rank ``rng.integers(k_eff)``, one scalar draw per choice from a
single ``numpy.random.default_rng(seed)`` made for the channel (a joint twin step
draws once, from the left twin's); in version 4 those draws follow the channel's ``T``
tenure values. With ``k == 1`` no rank is drawn, and in paper mode and version 3
``seed`` is then unused (version 4: ``seed`` None is 0).
"""

from __future__ import annotations

from pikupiku_usd.sampler._engine import compile_kernels, engine, kernels_cached
from pikupiku_usd.sampler._entry import detail, detail_brute_force, detail_twins, detail_twins_brute_force
from pikupiku_usd.sampler._many import ChannelJob, detail_many
from pikupiku_usd.sampler._plan import gaussian_falloff, joint_steps
from pikupiku_usd.sampler.levels import LevelMatch, level_match
from pikupiku_usd.sampler.roughness import DRIFT_WIDTH, ROUGHNESS_LADDER, ROUGHNESS_TARGET, RoughnessMatch, roughness_match, smooth

__all__ = [
    "DRIFT_WIDTH",
    "ROUGHNESS_LADDER",
    "ROUGHNESS_TARGET",
    "ChannelJob",
    "LevelMatch",
    "RoughnessMatch",
    "compile_kernels",
    "detail",
    "detail_brute_force",
    "detail_many",
    "detail_twins",
    "detail_twins_brute_force",
    "engine",
    "gaussian_falloff",
    "joint_steps",
    "kernels_cached",
    "level_match",
    "roughness_match",
    "smooth",
]
