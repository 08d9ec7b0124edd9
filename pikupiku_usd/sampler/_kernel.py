"""The compiled synthesis loops of :func:`pikupiku_usd.sampler.detail` (private).

Each mode's whole loop over a channel's frames runs in one numba function that
releases the GIL, so :func:`pikupiku_usd.sampler.detail_many` can run channels on
several threads; every choice is one call of the exact search of
:mod:`pikupiku_usd.sampler._search` (described there). :func:`run` builds the
kernels' inputs from a plan and runs the plan's mode.

Lively mode with ``k > 1`` draws ``rng.integers(k_eff)`` at every frame, and
``k_eff`` depends on how many candidates the guard leaves, which depends on the
frames chosen so far; so the kernel makes the draws itself, from the channel's
``numpy.random.Generator`` (numba's ``Generator.integers(0, k_eff)`` is NumPy's
algorithm on the same bit generator: the same numbers, the same state after).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from pikupiku_usd.sampler._plan import Plan, lively_step_weights
from pikupiku_usd.sampler._search import (
    BAND_SHARE,
    Envelopes,
    Rule,
    block_envelopes,
    excluded,
    kind_terms,
    search,
    search_listed,
)

# Block sizes of the levels of lower bounds in the compiled search. Any
# positive sizes give the same result; these were tuned on the benchmark.
SPANS = (256, 16)  # coarse, fine; coarse a multiple of fine
#: Patches after the previous one tried as the seed of a lively step.
_SEED_PROBES = 8
#: "Never copied" and "no guard" for Rule.
_NEVER = -(2**62)
_NO_GUARD = 2**62


class Centres(NamedTuple):
    """The centres of the valid patches, sorted by value (the band)."""

    values: np.ndarray  # ref[q + h], ascending
    patches: np.ndarray  # q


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


def _scratch(env: Envelopes) -> np.ndarray:
    return np.empty((3, max(env.lo_coarse.shape[1], env.span_coarse // env.span_fine, env.span_fine)))


@njit(cache=True, nogil=True)
def paper(ref, valid, blocked, terms, env, rule, draws, k, scratch):
    """The paper's four steps (ALGORITHM.md) over one channel; returns ``s``.

    Terms kinds: 0 the start, 1 a scan frame, 2 the finish. ``draws[i]`` is the rank
    (0-based, < min(k, number of patches)) picked at the i-th choice, in the order
    start, scan frames, finish.
    """
    n = terms.weights.shape[1]
    h = (n - 1) // 2
    length = blocked.size
    s = np.empty(length)
    window = np.empty(n)
    best_d = np.empty(k)
    best_i = np.empty(k, np.int64)
    n_starts = valid.size

    # Start: right part only, over frames 0 .. 2h of the blocked curve.
    for j in range(n):
        window[j] = blocked[j]
    search(ref, valid, window, terms, 0, env, rule, -1, k, best_d, best_i, scratch)
    q = best_i[draws[0]]
    for j in range(h + 1):
        s[j] = ref[q + j]

    step = 1
    for t in range(h + 1, length - h):
        for j in range(h):
            window[j] = s[t - h + j]
        for j in range(h, n):
            window[j] = blocked[t - h + j]
        seed_q = q + 1 if q + 1 < n_starts and valid[q + 1] else q  # at a reference end: q itself
        search(ref, valid, window, terms, 1, env, rule, seed_q, k, best_d, best_i, scratch)
        q = best_i[draws[step]]
        step += 1
        s[t] = ref[q + h]

    # Finish: left part only; the right part would run one frame past the end.
    f = length - h
    for j in range(h):
        window[j] = s[f - h + j]
    for j in range(h, n):
        window[j] = 0.0
    seed_q = q + 1 if q + 1 < n_starts and valid[q + 1] else -1
    search(ref, valid, window, terms, 2, env, rule, seed_q, k, best_d, best_i, scratch)
    q = best_i[draws[step]]
    for j in range(h):
        s[f + j] = ref[q + h + j]
    return s


@njit(cache=True, nogil=True)
def lively(ref, valid, blocked, terms, env, centres, guard, band, k, rng, draw, scratch):
    """Lively mode's steps (ALGORITHM.md, "Lively mode") over one channel; returns ``s``.

    Terms kinds are the rows of :func:`pikupiku_usd.sampler._plan.lively_step_weights`.
    ``band`` is inf when off, ``guard`` 0 when off. With ``draw`` (k > 1), each step
    picks rank ``rng.integers(k_eff)`` among its k nearest; else the nearest.
    """
    n = terms.weights.shape[1]
    h = (n - 1) // 2
    length = blocked.size
    n_starts = valid.size
    n_patches = centres.values.size
    s = np.empty(length)
    last_copied = np.full(ref.size, _NEVER, np.int64)  # per frame of ref: the last step that copied it
    copied = np.zeros(length, np.int64)  # per step: the frame it copied
    prev_q = -1
    window = np.zeros(n)
    best_d = np.empty(k)
    best_i = np.empty(k, np.int64)
    for t in range(length):
        kind = h - t if t < h else (h + t - (length - 1 - h) if t > length - 1 - h else 0)
        for j in range(n):
            pos = t - h + j
            if j < h:
                window[j] = s[pos] if pos >= 0 else 0.0
            else:
                window[j] = blocked[pos] if pos < length else 0.0
        target = blocked[t]
        radius = np.inf
        n_candidates = n_patches
        first, last = 0, n_patches  # the candidates, as a run of the centres by value
        if band < np.inf:
            inside, end = band_interval(centres.values, target, band)
            if end > inside:  # else the band is ignored
                first, last = inside, end
                radius = band
                n_candidates = last - first
        since = _NO_GUARD
        if guard > 0 and t > 0:
            since = t - guard
            # At most min(guard, t) frames are guarded: count them only when that could
            # leave no candidate, or fewer than k; over the candidates or the guarded
            # steps, whichever are fewer.
            recent = min(guard, t)
            if n_candidates - recent < k:
                guarded = 0
                if n_candidates <= recent:
                    for idx in range(first, last):
                        if last_copied[centres.patches[idx] + h] >= since:
                            guarded += 1
                else:
                    for u in range(t - recent, t):
                        f = copied[u]
                        if last_copied[f] == u and abs(ref[f] - target) <= radius:
                            guarded += 1  # each frame once: at its last copy
                if guarded == n_candidates:
                    since = _NO_GUARD  # it would leave none: ignored at this step
                else:
                    n_candidates -= guarded
        rule = Rule(last_copied, since, h, target, radius)
        # The seed: the previous patch's successor, or when the guard or the band leaves it
        # out (a loop), the next patch after it that is a candidate, among a few.
        seed_q = -1
        if prev_q >= 0:
            for q in range(prev_q + 1, min(prev_q + 1 + _SEED_PROBES, n_starts)):
                if not valid[q]:
                    break
                if not excluded(ref, q, rule):
                    seed_q = q
                    break
            if seed_q < 0 and not excluded(ref, prev_q, rule):
                seed_q = prev_q
        if radius < np.inf and (last - first) * BAND_SHARE <= n_starts:
            search_listed(ref, window, terms, kind, centres.patches[first:last], rule, seed_q, k, best_d, best_i)
        else:
            search(ref, valid, window, terms, kind, env, rule, seed_q, k, best_d, best_i, scratch)
        q = best_i[rng.integers(0, min(k, n_candidates))] if draw else best_i[0]
        f = q + h
        s[t] = ref[f]
        last_copied[f] = t
        copied[t] = f
        prev_q = q
    return s


# ---------------------------------------------------------------------------
# Inputs, and the driver


def _envelopes(ref: np.ndarray, n_starts: int, window: int) -> Envelopes:
    span_coarse, span_fine = SPANS
    by_value = np.argsort(ref).astype(np.int64)  # the order of equal values does not matter
    return Envelopes(
        *block_envelopes(ref, n_starts, window, span_coarse),
        *block_envelopes(ref, n_starts, window, span_fine),
        span_coarse,
        span_fine,
        np.ascontiguousarray(ref[by_value]),
        by_value,
    )


def run(plan: Plan) -> np.ndarray:
    """The detailed curve of a plan, by the compiled exact search."""
    if plan.unchanged:
        return plan.blocked.copy()
    n = plan.window
    ref = np.ascontiguousarray(np.concatenate(plan.references))
    valid = np.zeros(ref.size - n + 1, dtype=np.bool_)
    start = 0
    for r in plan.references:
        valid[start : start + r.size - n + 1] = True  # no patch crosses into the next reference
        start += r.size
    # The k nearest of fewer than k patches are all of them: size the buffers by that.
    n_patches = int(valid.sum())
    k = min(plan.k, n_patches)
    env = _envelopes(ref, valid.size, n)
    if plan.mode == "lively":
        return _run_lively(plan, ref, valid, env, k)
    n_choices = plan.blocked.size - n + 2  # start, T - N scan frames, finish
    if plan.k == 1:
        draws = np.zeros(n_choices, dtype=np.int64)
    else:
        rng = np.random.default_rng(plan.seed)
        # Scalar calls, exactly as the reference makes them (a size= call may use another stream).
        draws = np.array([rng.integers(k) for _ in range(n_choices)], dtype=np.int64)
    rule = Rule(np.full(ref.size, _NEVER, np.int64), _NO_GUARD, plan.half, 0.0, np.inf)
    terms = kind_terms(np.vstack(plan.paper_weights()))
    return paper(ref, valid, plan.blocked, terms, env, rule, draws, k, _scratch(env))


def _run_lively(plan: Plan, ref: np.ndarray, valid: np.ndarray, env: Envelopes, k: int) -> np.ndarray:
    h = plan.half
    length = plan.blocked.size
    # The patches' centres by value: the samples by value (env) that are a valid patch's centre.
    q = env.sorted_pos - h
    q = q[(q >= 0) & (q < valid.size)]
    q = np.ascontiguousarray(q[valid[q]])
    centres = Centres(np.ascontiguousarray(ref[q + h]), q)
    band = np.inf if plan.band is None else plan.band
    terms = kind_terms(lively_step_weights(plan))
    # With k == 1 no generator is used (nor made from the seed); the kernel needs one of the type.
    rng = np.random.default_rng(plan.seed if plan.k > 1 else 0)
    return lively(ref, valid, plan.blocked, terms, env, centres, plan.guard, band, k, rng, plan.k > 1, _scratch(env))
