"""The compiled synthesis loops of :func:`pikupiku_usd.sampler.detail` (private).

Each mode's whole loop over a channel's frames (or a pair of twins' frames) runs in
one numba function that releases the GIL, so :func:`pikupiku_usd.sampler.detail_many`
can run channels on several threads; every choice, a joint twin step's too, is one call
of the exact search of :mod:`pikupiku_usd.sampler._search` (described there). :func:`run` and
:func:`run_twins` build the kernels' inputs from a plan and run it.

Lively mode with ``k > 1`` draws ``rng.integers(k_eff)`` at every frame, and
``k_eff`` depends on how many candidates the guard leaves, which depends on the
frames chosen so far; so the kernel makes the draws itself, from the channel's
``numpy.random.Generator`` (numba's ``Generator.integers(0, k_eff)`` is NumPy's
algorithm on the same bit generator: the same numbers, the same state after). Twins
each have a generator; a joint step draws from A's only.

The same kernels, and those of :mod:`pikupiku_usd.sampler._search` and
:mod:`pikupiku_usd.sampler._index`, are compiled ahead of time in ``_ckernel.c`` (the C
engine, built by ``pip install``); :func:`run` and :func:`run_twins` call the engine's
(:func:`kernels`), so a change to a kernel here is made there too,
function for function, and ``tests/test_sampler_engines.py`` holds both to the brute force.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import NamedTuple

import numpy as np

from pikupiku_usd.sampler._choice import chosen
from pikupiku_usd.sampler._plan import Plan, TwinPlan, joint_steps, lively_step_weights
from pikupiku_usd.sampler._index import ENTRY_KERNELS as INDEX_KERNELS, Index, build, by_value
from pikupiku_usd.sampler._jit import njit
from pikupiku_usd.sampler._search import BAND_SHARE, Rule, excluded, kind_terms, search, search_listed

#: Patches after the previous one tried as the seed of a lively step.
_SEED_PROBES = 8
#: "Never copied" and "no guard" for Rule.
_NEVER = -(2**62)
_NO_GUARD = 2**62


class Centres(NamedTuple):
    """The valid patches of each channel; with lively mode's band, sorted by the value of their centre."""

    values: np.ndarray  # (C, patches) ref[c, q + h], ascending in each row (with no band: none, (C, 0))
    patches: np.ndarray  # (C, patches) q


class Synthesis(NamedTuple):
    """What lively steps write, one row a channel: the output and the guard's memory."""

    s: np.ndarray  # (C, T) the output
    last_copied: np.ndarray  # (C, L) int64 per frame of ref[c]: the last step that copied it
    copied: np.ndarray  # (C, T) int64 per step: the frame it copied
    previous: np.ndarray  # (C,) int64 the patch the last step chose (-1: none)
    target: np.ndarray  # (C,) the blocked values of the current step
    window: np.ndarray  # (C, N) the current step's window


@njit(cache=True, nogil=True)
def band_interval(values, target, radius):
    """``[first, last)``: the sorted ``values`` with ``abs(value - target) <= radius``.

    ``fl(value - target)`` is monotone in ``value`` (rounding is), so the test holds
    on one run of the sorted values, found by binary search with the test itself.
    """
    mid = np.searchsorted(values, target, side="left")
    lo, hi = 0, mid
    while lo < hi:  # below target: the test goes false .. true
        m = (lo + hi) // 2
        if abs(values[m] - target) <= radius:
            hi = m
        else:
            lo = m + 1
    first = lo
    lo, hi = mid, values.size
    while lo < hi:  # from target on: true .. false
        m = (lo + hi) // 2
        if abs(values[m] - target) <= radius:
            lo = m + 1
        else:
            hi = m
    return first, lo


def _scratch(env: Index) -> np.ndarray:
    """The block search's rows."""
    return np.empty((4, max(env.lo_coarse.shape[2], env.span_coarse // env.span_fine, env.span_fine)))


@njit(cache=True, nogil=True)
def paper(ref, valid, blocked, terms, env, rule, draws, k, scratch):
    """The paper's four steps (docs/algorithm.md) over one channel (``ref`` one row); returns ``s``.

    Terms kinds: 0 the start, 1 a scan frame, 2 the finish. ``draws[i]`` is the rank
    (0-based, < min(k, number of patches)) picked at the i-th choice, in the order
    start, scan frames, finish.
    """
    n = terms.weights.shape[1]
    h = (n - 1) // 2
    length = blocked.size
    s = np.empty(length)
    window = np.empty((1, n))
    best_d = np.empty(k)
    best_i = np.empty(k, np.int64)
    n_starts = valid.size

    # Start: right part only, over frames 0 .. 2h of the blocked curve.
    for j in range(n):
        window[0, j] = blocked[j]
    search(ref, valid, window, terms, 0, env, rule, 0, 1, -1, k, best_d, best_i, scratch)
    q = best_i[draws[0]]
    for j in range(h + 1):
        s[j] = ref[0, q + j]

    step = 1
    for t in range(h + 1, length - h):
        for j in range(h):
            window[0, j] = s[t - h + j]
        for j in range(h, n):
            window[0, j] = blocked[t - h + j]
        seed_q = q + 1 if q + 1 < n_starts and valid[q + 1] else q  # at a reference end: q itself
        search(ref, valid, window, terms, 1, env, rule, 0, 1, seed_q, k, best_d, best_i, scratch)
        q = best_i[draws[step]]
        step += 1
        s[t] = ref[0, q + h]

    # Finish: left part only; the right part would run one frame past the end.
    f = length - h
    for j in range(h):
        window[0, j] = s[f - h + j]
    for j in range(h, n):
        window[0, j] = 0.0
    seed_q = q + 1 if q + 1 < n_starts and valid[q + 1] else -1
    search(ref, valid, window, terms, 2, env, rule, 0, 1, seed_q, k, best_d, best_i, scratch)
    q = best_i[draws[step]]
    for j in range(h):
        s[f + j] = ref[0, q + h + j]
    return s


@njit(cache=True, nogil=True)
def _count_guarded(ref, centres, listed, banded, out, c0, c1, t, since, recent, radius, h):
    # How many candidates the guard holds (a frame copied at steps >= since by any
    # channel c0 .. c1-1): over the candidates or over the guarded steps, whichever
    # are fewer.
    guarded = 0
    n_candidates = listed.size if banded else centres.patches.shape[1]
    if n_candidates <= recent * (c1 - c0):
        for idx in range(n_candidates):
            q = listed[idx] if banded else centres.patches[c0, idx]
            for c in range(c0, c1):
                if out.last_copied[c, q + h] >= since:
                    guarded += 1
                    break
        return guarded
    for c in range(c0, c1):
        for u in range(t - recent, t):
            f = out.copied[c, u]
            if out.last_copied[c, f] != u:
                continue  # counted at its last copy
            seen = False
            for before in range(c0, c):
                if out.last_copied[before, f] >= since:
                    seen = True  # counted for an earlier channel
            candidate = True
            for other in range(c0, c1):
                if abs(ref[other, f] - out.target[other]) > radius:
                    candidate = False
            if candidate and not seen:
                guarded += 1
    return guarded


@njit(cache=True, nogil=True)
def _step(ref, valid, blocked, terms, env, centres, guard, band, k, rng, draw, scratch, out, best_d, best_i, t, c0, c1):
    # One lively step (docs/algorithm.md "Lively mode", rule 7) of the channels c0 .. c1-1
    # searched together: one channel alone, or a joint step of twins.
    n = terms.weights.shape[1]
    h = (n - 1) // 2
    length = blocked.shape[1]
    n_starts = valid.size
    kind = h - t if t < h else (h + t - (length - 1 - h) if t > length - 1 - h else 0)
    for c in range(c0, c1):
        for j in range(n):
            pos = t - h + j
            if j < h:
                out.window[c, j] = out.s[c, pos] if pos >= 0 else 0.0
            else:
                out.window[c, j] = blocked[c, pos] if pos < length else 0.0
        out.target[c] = blocked[c, t]
    radius = np.inf
    n_candidates = centres.patches.shape[1]
    listed = centres.patches[c0, 0:0]  # with a band: the candidates it leaves
    banded = False
    if band < np.inf:
        first, last = band_interval(centres.values[c0], out.target[c0], band)
        if c1 - c0 == 1:
            inside = centres.patches[c0, first:last]
        else:  # in the band of every channel
            inside = np.empty(last - first, np.int64)
            m = 0
            for idx in range(first, last):
                q = centres.patches[c0, idx]
                keep = True
                for c in range(c0 + 1, c1):
                    if abs(ref[c, q + h] - out.target[c]) > band:
                        keep = False
                if keep:
                    inside[m] = q
                    m += 1
            inside = inside[:m]
        if inside.size > 0:  # else the band is ignored
            listed = inside
            banded = True
            radius = band
            n_candidates = inside.size
    since = _NO_GUARD
    if guard > 0 and t > 0:
        since = t - guard
        # At most min(guard, t) frames a channel are guarded: count them only when
        # that could leave no candidate, or fewer than k.
        recent = min(guard, t)
        if n_candidates - recent * (c1 - c0) < k:
            guarded = _count_guarded(ref, centres, listed, banded, out, c0, c1, t, since, recent, radius, h)
            if guarded == n_candidates:
                since = _NO_GUARD  # it would leave none: ignored at this step
            else:
                n_candidates -= guarded
    rule = Rule(out.last_copied, since, h, out.target, radius)
    # The seed: the previous patch's successor, or when the guard or the band leaves it
    # out (a loop), the next patch after it that is a candidate, among a few.
    seed_q = -1
    prev_q = out.previous[c0]
    if prev_q >= 0:
        for q in range(prev_q + 1, min(prev_q + 1 + _SEED_PROBES, n_starts)):
            if not valid[q]:
                break
            if not excluded(ref, q, rule, c0, c1):
                seed_q = q
                break
        if seed_q < 0 and not excluded(ref, prev_q, rule, c0, c1):
            seed_q = prev_q
    if banded and listed.size * BAND_SHARE <= n_starts:
        search_listed(ref, out.window, terms, kind, listed, rule, c0, c1, seed_q, k, best_d, best_i)
    else:
        search(ref, valid, out.window, terms, kind, env, rule, c0, c1, seed_q, k, best_d, best_i, scratch)
    q = best_i[rng.integers(0, min(k, n_candidates))] if draw else best_i[0]
    f = q + h
    for c in range(c0, c1):
        out.s[c, t] = ref[c, f]
        out.last_copied[c, f] = t
        out.copied[c, t] = f
        out.previous[c] = q


@njit(cache=True, nogil=True)
def lively(ref, valid, blocked, terms, env, centres, guards, band, k, rng, draw, scratch, out):
    """Lively mode's steps (docs/algorithm.md, "Lively mode") over one channel (one row); fills ``out``.

    Terms kinds are the rows of :func:`pikupiku_usd.sampler._plan.lively_step_weights`.
    ``band`` is inf when off; ``guards[t]`` is step t's guard tenure (0: off at that
    step; version 3: the guard at every step). With ``draw`` (k > 1), each step
    picks rank ``rng.integers(k_eff)`` among its k nearest; else the nearest.
    """
    best_d = np.empty(k)
    best_i = np.empty(k, np.int64)
    for t in range(blocked.shape[1]):
        _step(ref, valid, blocked, terms, env, centres, guards[t], band, k, rng, draw, scratch, out, best_d, best_i, t, 0, 1)


@njit(cache=True, nogil=True)
def twins(ref, valid, blocked, joint, terms, env, centres, guards, band, k, rng_a, rng_b, draw, scratch, out):
    """Two coupled twins (docs/algorithm.md rule 7; rows 0 = A and 1 = B); fills ``out``.

    At a ``joint`` step both rows are searched together (A's generator draws); otherwise
    A's step and then B's, each alone with its own generator. ``guards[t]``: step t's
    guard tenure, one for both twins.
    """
    best_d = np.empty(k)
    best_i = np.empty(k, np.int64)
    for t in range(blocked.shape[1]):
        guard = guards[t]
        if joint[t]:
            _step(ref, valid, blocked, terms, env, centres, guard, band, k, rng_a, draw, scratch, out, best_d, best_i, t, 0, 2)
        else:
            _step(ref, valid, blocked, terms, env, centres, guard, band, k, rng_a, draw, scratch, out, best_d, best_i, t, 0, 1)
            _step(ref, valid, blocked, terms, env, centres, guard, band, k, rng_b, draw, scratch, out, best_d, best_i, t, 1, 2)


#: The compiled functions a run calls from Python (what numba's cache must hold; the C engine,
#: ``_ckernel.c``, has them by the names in :data:`pikupiku_usd.sampler._choice.KERNELS`).
ENTRY_KERNELS = (paper, lively, twins, *INDEX_KERNELS)


def kernels():
    """This module's kernels in the engine a run uses (:func:`pikupiku_usd.sampler._choice.chosen`)."""
    return chosen(lambda: SimpleNamespace(paper=paper, lively=lively, twins=twins))


# ---------------------------------------------------------------------------
# Inputs, and the driver


def _stacked(plans: tuple[Plan, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The channels' references end to end, one row each, and which patch starts are valid."""
    n = plans[0].window
    ref = np.ascontiguousarray(np.vstack([np.concatenate(p.references) for p in plans]))
    valid = np.zeros(ref.shape[1] - n + 1, dtype=np.bool_)
    start = 0
    for r in plans[0].references:
        valid[start : start + r.size - n + 1] = True  # no patch crosses into the next reference
        start += r.size
    return ref, valid


def run(plan: Plan) -> np.ndarray:
    """The detailed curve of a plan, by the compiled exact search."""
    if plan.unchanged:
        return plan.blocked.copy()
    n = plan.window
    ref, valid = _stacked((plan,))
    # The k nearest of fewer than k patches are all of them: size the buffers by that.
    k = min(plan.k, int(valid.sum()))
    # The part sums are of the inner steps: lively's kind 0, the paper's scan (kind 1).
    env = build(ref, valid, n, plan.weights, 0 if plan.mode == "lively" else 1)
    if plan.mode == "lively":
        return _run_lively((plan,), ref, valid, env, k)[0]
    n_choices = plan.blocked.size - n + 2  # start, T - N scan frames, finish
    if plan.k == 1:
        draws = np.zeros(n_choices, dtype=np.int64)
    else:
        rng = np.random.default_rng(plan.seed)
        # Scalar calls, exactly as the reference makes them (a size= call may use another stream).
        draws = np.array([rng.integers(k) for _ in range(n_choices)], dtype=np.int64)
    rule = Rule(np.full(ref.shape, _NEVER, np.int64), _NO_GUARD, plan.half, np.zeros(1), np.inf)
    terms = kind_terms(np.vstack(plan.paper_weights()))
    return kernels().paper(ref, valid, plan.blocked, terms, env, rule, draws, k, _scratch(env))


def run_twins(plan: TwinPlan) -> tuple[np.ndarray, np.ndarray]:
    """The detailed curves of two coupled twins, by the compiled exact search."""
    if plan.unchanged:
        return plan.a.blocked.copy(), plan.b.blocked.copy()
    ref, valid = _stacked((plan.a, plan.b))
    k = min(plan.a.k, int(valid.sum()))
    env = build(ref, valid, plan.a.window, plan.a.weights, 0)
    joint = joint_steps(plan.a.blocked, plan.b.blocked, plan.a.window, plan.tolerance)
    a, b = _run_lively((plan.a, plan.b), ref, valid, env, k, joint)
    return a, b


def _run_lively(plans: tuple[Plan, ...], ref: np.ndarray, valid: np.ndarray, env: Index, k: int, joint=None):
    first = plans[0]
    h = first.half
    length = first.blocked.size
    rows = len(plans)
    patches = np.flatnonzero(valid)
    if first.band is None:  # the candidates, in any order (the guard counts them)
        centres = Centres(np.empty((rows, 0)), np.ascontiguousarray(np.broadcast_to(patches, (rows, patches.size))))
    else:  # the patches by the value of their centre, for the band
        by_centre = [by_value(ref[c, h : h + valid.size], patches) for c in range(rows)]
        centres = Centres(np.vstack([values for _, values in by_centre]), np.vstack([at for at, _ in by_centre]))
    band = np.inf if first.band is None else first.band
    terms = kind_terms(lively_step_weights(first))
    blocked = np.ascontiguousarray(np.vstack([p.blocked for p in plans]))
    out = Synthesis(
        np.empty((rows, length)),
        np.full(ref.shape, _NEVER, np.int64),
        np.zeros((rows, length), np.int64),
        np.full(rows, -1, np.int64),
        np.zeros(rows),
        np.zeros((rows, first.window)),
    )
    # With k == 1 no generator is used (nor made from the seed); the kernel needs one of the type.
    rngs = [p.generator() if p.k > 1 else np.random.default_rng(0) for p in plans]
    draw = first.k > 1
    guards = np.ascontiguousarray(first.guards, dtype=np.int64)  # one tenure a step (twins: A's, for both)
    engine = kernels()
    if joint is None:
        engine.lively(ref, valid, blocked, terms, env, centres, guards, band, k, rngs[0], draw, _scratch(env), out)
    else:
        engine.twins(ref, valid, blocked, joint, terms, env, centres, guards, band, k, rngs[0], rngs[1], draw,
              _scratch(env), out)
    return tuple(out.s[c].copy() for c in range(rows))
