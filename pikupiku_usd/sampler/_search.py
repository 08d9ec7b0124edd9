"""The compiled exact nearest-patch search of the sampler (private).

This is the one description of how :func:`pikupiku_usd.sampler.detail` finds the
patches an exhaustive search would choose; the synthesis loops that call it, once
per choice, are in :mod:`pikupiku_usd.sampler._kernel`. The references are
concatenated into one array per channel, ``ref[c]``; patch ``q`` of channel ``c`` is
``ref[c, q : q + N]`` and ``valid[q]`` says it does not cross into the next
reference, so index order is the contract's ``(r, p)`` order. One channel is searched
alone (``ref`` has one row, or a search names one row); coupled twins (docs/algorithm.md
rule 7) have two rows with the same positions, and a joint step searches both: its
distance is each channel's distance summed on its own, then added in channel order
(A's plus B's). Lively mode's rules leave some patches out of a step
(:func:`excluded`: the guard, the band, of every channel searched); they are simply
never entered among the k best, which changes no bound below.

The search, per choice
----------------------
1. Seed: the successor ``q + 1`` of the previously chosen patch (``q`` itself at
   the end of a reference; in lively mode, when the guard or the band leaves it
   out, the first candidate of the next few patches, else ``q``, else none) is
   evaluated first. Its left part is the synthesized past itself, so it is nearly
   always the winner, and it gives a tight k-th best distance (the *limit*) at once.
   An inner step with none (and k = 1) takes instead the candidate of least sums bound
   (step 2) among the ``2 * SUM_PROBES`` patches whose left sums are nearest the window's.
2. Part sums band (inner steps: lively's kind 0, the paper's scan; once k patches are
   known): by the triangle inequality a patch's distance is at least
   ``|sum_left - x_left| + |sum_right - x_right|``, the weighted sums of its left part
   (``j < h``) and right part against the window's, in each channel searched. The
   index (:mod:`pikupiku_usd.sampler._index`) keeps each channel's patches sorted by
   their left sum and, apart, by their right sum, the other part's sum beside each;
   for twins, the pair's sums too (each part added over both twins, for joint steps).
   Of these, the band within the limit (give or take the slack below) that holds
   fewest patches is read in order when it holds at most ``1 / BAND_SHARE`` of them;
   the patches whose sums bound passes are visited with early abandoning, and the
   search ends there. This is what keeps the cost of a step from growing as fast as
   the reference: a window that is a piece of real motion has few patches with both
   sums near its own. When the k-th best distance is 0 already (rest against rest),
   only a patch equal to the window can enter, and its sums are the window's bit for
   bit (the index sums them as the search sums the window), so the run of patches
   whose left sum is exactly the window's, sorted by index, is read instead, up to the
   k-th best's index. Otherwise (wide bands: a window near rest whose sums many
   patches share), and for the steps at the ends, the block search below runs.
   The band skips a patch equal to the one before it there that is a candidate: that
   one is as near and first by index (rest, repeated in every copy of a take, makes
   long runs of equal patches that would otherwise each be computed to a tie).
3. Coarse blocks of ``span_coarse`` consecutive starts: a lower bound for each,
   ``sum_j w_j * max(0, lo[j] - W_j, W_j - hi[j])`` from the index's block envelopes
   (sliding minima/maxima of the reference), computed for all blocks at once
   (vectorised over blocks). Blocks past the limit are skipped.
4. Fine blocks of ``span_fine`` starts inside each surviving coarse block: the same
   bound with tighter envelopes, first from the heaviest weights only (which shuts
   out most coarse blocks that get this far), then from all of them.
5. Patches of a surviving fine block: the terms ``head`` of the heaviest weights,
   summed for all patches of the block at once; then the other terms, heaviest
   first, with early abandoning; then the exact distance of what survives.

Exactness argument (why the result is bit-for-bit the brute force's)
-------------------------------------------------------------------
* The distance of every candidate that may be chosen is computed as
  ``d += w[j] * abs(ref[c, q + j] - W[c, j])`` for ``j = 0 .. N-1``, per channel,
  and the channels' sums added in order to 0.0 (for one channel ``0.0 + d == d``):
  the same IEEE operations, in the same order, as the NumPy reference (no
  ``fastmath``, so no reassociation and no FMA contraction).
* Every bound term is <= the matching distance term *in floating point*: IEEE
  rounding is monotone, so ``lo - W <= ref[q+j] - W`` survives rounding, and so on
  through the product. Block bounds and head sums add their terms in ascending
  ``j``, like the distance, each channel on its own and then the channels in order,
  and adding non-negative terms is monotone too, so those bounds are <= the
  computed distance bit for bit. That makes two tests
  safe: ``bound > limit`` (skip), and ``bound >= k-th best distance`` for patches
  whose indices all exceed the k-th best's (at best a tie, which loses on index).
* Early abandoning adds terms in another order, so it only uses
  ``partial > limit``, where ``limit`` is the k-th best distance times
  ``1 + _MARGIN``, plus ``_TINY``; reordering a sum of N non-negative terms moves
  it by a relative ``2N * 2**-53`` at most (two channels), far below the margin (or, among
  subnormal numbers, by a few ``2**-1074``, far below ``_TINY``). The margin is
  kept on the block tests too, as a second line of defence.
* The part sums are summed in ascending j too, but their bound is not a sum of the
  distance's own terms, so it gets an absolute slack instead:
  ``SUM_SLACK * sum_j w_j * (max|ref| + max|window|)`` per channel (plus ``_TINY``).
  Each sum of at most N terms is off by at most ``N * 2**-53`` of
  ``sum_j w_j * max|.|``, the differences and their sum by a few ulps more, and the
  computed distance by a relative ``N * 2**-53`` (covered by the limit's margin); the
  slack is some 200 times all of that.
* When the k-th best distance is exactly 0 no later patch can enter, so the
  search stops there.
* The k best are kept sorted by ``(distance, index)``, the brute force's stable sort.

Lively mode's band, when it holds few patches, is searched on its own instead
(:func:`search_listed`): its patches are found by binary search among the patch
centres sorted by value, then each is visited with early abandoning as above.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pikupiku_usd.sampler._index import SUM_SLACK
from pikupiku_usd.sampler._jit import njit


class Terms(NamedTuple):
    """The weights of each kind of step (one row a kind) and the orders the search visits their terms in.

    Of kind ``v``, with ``n = count[v]`` non-zero weights: ``rows[v, :n]`` in
    ascending j (block bounds, summed like the distance); ``order[v, :n]`` heaviest
    first (early abandoning; in the blocks, after the head); ``head[v, :min(n, H)]``
    the H heaviest in ascending j (summed for whole blocks of patches).
    """

    weights: np.ndarray  # (kinds, N) float64
    rows: np.ndarray  # (kinds, N) int64
    order: np.ndarray  # (kinds, N) int64
    head: np.ndarray  # (kinds, H) int64
    count: np.ndarray  # (kinds,) int64


class Rule(NamedTuple):
    """Which patches lively mode leaves out at a step (:func:`excluded`); paper mode leaves none."""

    last_copied: np.ndarray  # (C, L) int64 per frame of ref[c]: the last step that copied it (very negative: none)
    since: int  # frames copied at steps >= since are guarded (a huge value: no guard)
    centre: int  # h: the centre frame of patch q is ref[c, q + h]
    target: np.ndarray  # (C,) blocked[c, t]: the band is around it
    radius: float  # the band (inf: no band)


def kind_terms(weights):
    """``Terms`` of the rows of ``weights`` (kinds x N, >= 0), for the search."""
    weights = np.ascontiguousarray(weights, dtype=np.float64)
    count = (weights > 0.0).sum(axis=1).astype(np.int64)
    # Heaviest first, ties in ascending j; the zero weights come last.
    order = np.argsort(-weights, axis=1, kind="stable").astype(np.int64)
    rows = np.argsort(weights == 0.0, axis=1, kind="stable").astype(np.int64)  # non-zero ones first, ascending j
    first = order[:, :HEAD]
    used = np.arange(first.shape[1]) < count[:, None]
    head = np.sort(np.where(used, first, weights.shape[1]), axis=1)  # past the count: sorted last
    head = np.where(np.arange(head.shape[1]) < count[:, None], head, 0)
    if head.shape[1] < HEAD:
        head = np.pad(head, ((0, 0), (0, HEAD - head.shape[1])))
    return Terms(weights, rows, order, np.ascontiguousarray(head), count)


#: Relative safety margin on every pruning test (see the module docstring).
_MARGIN = 1e-10
#: Absolute slack on the limit: below the normal range, rounding errors are absolute
#: (up to 2**-1074 an operation), so a relative margin alone would not cover them.
_TINY = 1e-300
#: Visit a band of part sums (and lively mode's band) when it holds at most 1 / BAND_SHARE of the patches.
BAND_SHARE = 8
#: Terms (heaviest weights) summed for whole fine blocks of patches at once.
HEAD = 4
#: Patches each side of the window's left sum tried as the seed of a step that has none.
SUM_PROBES = 16


@njit(cache=True, nogil=True)
def _distance(ref, q, window, weights, c0, c1):
    # The reference summation order: j = 0 .. N-1, one term at a time, per channel;
    # then the channels' sums in order (0.0 + d is d exactly).
    total = 0.0
    for c in range(c0, c1):
        d = 0.0
        for j in range(window.shape[1]):
            d += weights[j] * abs(ref[c, q + j] - window[c, j])
        total += d
    return total


@njit(cache=True, nogil=True)
def _abandons(ref, q, window, weights, order, partial, limit, c0, c1):
    # Early abandoning: add the terms `order` (heaviest first, each of every channel)
    # to `partial` and stop as soon as the sum is past `limit`. Inlined (numba IR), so
    # no call costs.
    if c1 - c0 == 1:  # one channel: the tightest loop
        for o in order:
            partial += weights[o] * abs(ref[c0, q + o] - window[c0, o])
            if partial > limit:
                return True
        return False
    for o in order:
        w = weights[o]
        for c in range(c0, c1):
            partial += w * abs(ref[c, q + o] - window[c, o])
        if partial > limit:
            return True
    return False


@njit(cache=True, nogil=True)
def _channel_bounds(lo, hi, m0, m1, window, weights, rows, out):
    # out[m - m0] = lower bound of one channel's distance for every patch in block
    # m, for m0 <= m < m1, from the terms j in `rows` (ascending, so the bound is <=
    # the distance bit for bit, see the module docstring). Term by term over
    # contiguous rows of the envelopes, so it vectorises.
    count = m1 - m0
    for i in range(count):
        out[i] = 0.0
    for o in rows:
        w = weights[o]
        x = window[o]
        row_lo = lo[o, m0:m1]
        row_hi = hi[o, m0:m1]
        for i in range(count):
            below = row_lo[i] - x
            above = x - row_hi[i]
            gap = below if below > above else above
            gap = gap if gap > 0.0 else 0.0
            out[i] += w * gap


@njit(cache=True, nogil=True)
def _block_bounds(lo, hi, m0, m1, window, weights, rows, out, part, c0, c1):
    # The bound of the channels c0 .. c1-1 together: each channel's on its own
    # (into `part`), then added in channel order, as the distance is.
    if c1 - c0 == 1:
        _channel_bounds(lo[c0], hi[c0], m0, m1, window[c0], weights, rows, out)
        return
    count = m1 - m0
    for i in range(count):
        out[i] = 0.0
    for c in range(c0, c1):
        _channel_bounds(lo[c], hi[c], m0, m1, window[c], weights, rows, part)
        for i in range(count):
            out[i] += part[i]


@njit(cache=True, nogil=True)
def _insert(best_d, best_i, count, k, d, q):
    # Keep the k best sorted by (distance, index); returns the new count.
    if count == k:
        last = k - 1
        if d > best_d[last] or (d == best_d[last] and q > best_i[last]):
            return count
        pos = last
    else:
        pos = count
        count += 1
    while pos > 0 and (best_d[pos - 1] > d or (best_d[pos - 1] == d and best_i[pos - 1] > q)):
        best_d[pos] = best_d[pos - 1]
        best_i[pos] = best_i[pos - 1]
        pos -= 1
    best_d[pos] = d
    best_i[pos] = q
    return count


@njit(cache=True, nogil=True)
def enter(best_d, best_i, count, k, d, q):
    """Offer ``(d, q)`` to the k best; returns ``(count, full, kth_d, kth_i, limit)`` after it."""
    count = _insert(best_d, best_i, count, k, d, q)
    if count < k:
        return count, False, np.inf, 2**62, np.inf
    kth_d = best_d[k - 1]
    return count, True, kth_d, best_i[k - 1], kth_d * (1.0 + _MARGIN) + _TINY


@njit(cache=True, nogil=True)
def _shut_out(bound, first, full, kth_d, kth_i, limit):
    # True if no patch with this lower bound (summed in reference order, so <=
    # its distance bit for bit) and an index >= first can enter the k best: too
    # far, or at best a tie with the k-th that loses on index. Scalars only: an
    # array argument would cost reference counting on every call.
    if bound > limit:
        return True
    return full and bound >= kth_d and first > kth_i


@njit(cache=True, nogil=True)
def excluded(ref, q, rule, c0, c1):
    """True if lively mode's guard or band leaves patch ``q`` out in any channel ``c0 .. c1-1`` (:class:`Rule`)."""
    f = q + rule.centre
    for c in range(c0, c1):
        if rule.last_copied[c, f] >= rule.since or abs(ref[c, f] - rule.target[c]) > rule.radius:
            return True
    return False


@njit(cache=True, nogil=True)
def _exact_ties(ref, window, weights, env, rule, c0, c1, seed_q, k, best_d, best_i, count, x):
    # The k best are at distance 0: only a patch equal to the window (where it weighs)
    # and of a lower index can enter. Its part sums are then the window's bit for bit
    # (the same products of the same values, added in the same order; a weight of 0
    # adds a zero, which changes no sum), so it is among the patches whose left sum is
    # exactly the window's: a run of the sorted sums, in ascending index, read until an
    # index past the k-th best's.
    keys = env.sorted_sums[c0, 0, 0]
    patches = env.by_sum[c0, 0]
    for idx in range(np.searchsorted(keys, x[0, 0], side="left"), keys.size):
        q = patches[idx]
        if keys[idx] != x[0, 0] or q > best_i[k - 1]:
            break
        same = True
        for c in range(c0, c1):
            if env.sums[c, 0, q] != x[c - c0, 0] or env.sums[c, 1, q] != x[c - c0, 1]:
                same = False
        if not same or q == seed_q or excluded(ref, q, rule, c0, c1):
            continue
        d = _distance(ref, q, window, weights, c0, c1)
        if d == 0.0:
            count = _insert(best_d, best_i, count, k, d, q)
    return count


@njit(cache=True, nogil=True)
def _equal(ref, p, q, n, c0, c1):
    # True if patches p and q are equal value for value in every channel c0 .. c1-1.
    for c in range(c0, c1):
        for j in range(n):
            if ref[c, p + j] != ref[c, q + j]:
                return False
    return True


@njit(cache=True, nogil=True)
def _window_sums(window, weights, c):
    # Channel c's weighted sums of the window's left part (before the middle) and right part, in
    # frame order, and its largest absolute value.
    half = (window.shape[1] - 1) // 2
    a = 0.0
    b = 0.0
    top = 0.0
    for j in range(window.shape[1]):
        if j < half:
            a += weights[j] * window[c, j]
        else:
            b += weights[j] * window[c, j]
        top = max(top, abs(window[c, j]))
    return a, b, top


@njit(cache=True, nogil=True)
def _sum_band(ref, window, weights, order, env, rule, c0, c1, seed_q, k, best_d, best_i, count, limit):
    # The part sums' band (step 2): by the triangle inequality a patch's distance is at
    # least |sum_left - x_left| + |sum_right - x_right| (each channel searched, its
    # window's sums x), so within the limit, give or take the slack, each of its sums
    # lies within limit + slack of the window's, in every channel. When that band of the
    # (channel, part) where it is narrowest holds at most 1 / BAND_SHARE of the patches,
    # the patches in it are visited (their sums first, read in order, then early
    # abandoning) and the search is done; else nothing is, and (count, False) is returned.
    # A joint step of twins (two channels) has a third row: the pair's sums, each part's
    # added over both (again at most the distance, by the triangle inequality; narrower
    # than either twin's band when they move alike, for the limit is both distances).
    n_channels = c1 - c0
    pair = n_channels == 2 and env.sums.shape[0] == 3
    x = np.empty((n_channels + 1, 2))
    slack = _TINY
    total = 0.0
    for j in range(window.shape[1]):
        total += weights[j]
    for c in range(c0, c1):
        a, b, top = _window_sums(window, weights, c)
        x[c - c0, 0], x[c - c0, 1] = a, b
        slack += env.sum_slack[c] + SUM_SLACK * total * top
    n_patches = env.by_sum.shape[2]
    if best_d[k - 1] == 0.0:
        return _exact_ties(ref, window, weights, env, rule, c0, c1, seed_q, k, best_d, best_i, count, x), True
    if pair:
        x[2, 0], x[2, 1] = x[0, 0] + x[1, 0], x[0, 1] + x[1, 1]
    radius = limit + slack
    first, last, by, part = 0, n_patches + 1, c0, 0
    for row in range(n_channels + 1 if pair else n_channels):
        c = 2 if row == 2 else c0 + row
        for side in range(2):
            lo = np.searchsorted(env.sorted_sums[c, side, 0], x[row, side] - radius, side="left")
            hi = np.searchsorted(env.sorted_sums[c, side, 0], x[row, side] + radius, side="right")
            if hi - lo < last - first:
                first, last, by, part = lo, hi, c, side
    if (last - first) * BAND_SHARE > n_patches:
        return count, False
    keys = env.sorted_sums[by, part, 0]
    others = env.sorted_sums[by, part, 1]
    patches = env.by_sum[by, part]
    row = 2 if pair and by == 2 else by - c0
    x_key, x_other = x[row, part], x[row, 1 - part]
    for idx in range(first, last):
        bound = abs(keys[idx] - x_key) + abs(others[idx] - x_other)
        if bound > limit + slack:
            continue
        q = patches[idx]
        if row == 2 or n_channels > 1:  # the channels' own sums: a tighter bound
            bound = 0.0
            for c in range(c0, c1):
                bound += abs(env.sums[c, 0, q] - x[c - c0, 0]) + abs(env.sums[c, 1, q] - x[c - c0, 1])
        if bound > limit + slack or q == seed_q:
            continue
        # Equal patches have equal sums bit for bit (the same products added in the same
        # order), so they are neighbours here (ties by index): one equal to the patch
        # before it that is a candidate loses to it (as near, later), and is skipped.
        if k == 1 and idx > first and keys[idx] == keys[idx - 1] and others[idx] == others[idx - 1]:
            p = patches[idx - 1]
            if _equal(ref, p, q, window.shape[1], c0, c1) and not excluded(ref, p, rule, c0, c1):
                continue
        if _abandons(ref, q, window, weights, order, 0.0, limit, c0, c1) or excluded(ref, q, rule, c0, c1):
            continue
        count = _insert(best_d, best_i, count, k, _distance(ref, q, window, weights, c0, c1), q)
        limit = best_d[k - 1] * (1.0 + _MARGIN) + _TINY
    return count, True


@njit(cache=True, nogil=True)
def _seeded(ref, window, terms, kind, c0, c1, seed_q, k, best_d, best_i):
    # The step kind's weights and its terms heaviest first, and the k best after the
    # seed (or -1: none) is entered: (weights, order, count).
    weights = terms.weights[kind]
    order = terms.order[kind, : terms.count[kind]]
    count = 0
    if seed_q >= 0:
        count = _insert(best_d, best_i, count, k, _distance(ref, seed_q, window, weights, c0, c1), seed_q)
    return weights, order, count


@njit(cache=True, nogil=True)
def _probe(ref, window, weights, env, rule, c0, c1):
    # Of the 2 * SUM_PROBES patches whose left sums (channel c0's) are nearest the
    # window's, the candidate of the least sums bound (the first of equal ones); -1: none.
    a, b, _ = _window_sums(window, weights, c0)
    keys = env.sorted_sums[c0, 0, 0]
    others = env.sorted_sums[c0, 0, 1]
    patches = env.by_sum[c0, 0]
    mid = np.searchsorted(keys, a, side="left")
    found = -1
    least = np.inf
    for idx in range(max(0, mid - SUM_PROBES), min(keys.size, mid + SUM_PROBES)):
        bound = abs(keys[idx] - a) + abs(others[idx] - b)
        if bound < least and not excluded(ref, patches[idx], rule, c0, c1):
            least = bound
            found = patches[idx]
    return found


@njit(cache=True, nogil=True)
def seeded_band(ref, valid, window, terms, kind, env, rule, c0, c1, seed_q, k, best_d, best_i):
    """The search's steps 1 and 2: the seed, then the part sums band when it is narrow; returns ``(count, done)``.

    After the seed, an inner step (kind ``env.sums_kind``) with k patches known tries
    the narrowest band of part sums, of the channels searched (:func:`_sum_band`, and
    the module docstring); when it holds at most ``1 / BAND_SHARE`` of the patches, or
    the k best are at distance 0 already, its patches are visited and the search is
    done; otherwise nothing is.
    """
    weights, order, count = _seeded(ref, window, terms, kind, c0, c1, seed_q, k, best_d, best_i)
    # No non-zero weight (a left part whose falloff underflows, sigma < ~0.026, with
    # alpha = 1 or in the finish): every distance is 0, no band to search.
    if order.size == 0 or kind != env.sums_kind:
        return count, False
    if count < k:
        # No seed (lively mode: the guard or the band left out the previous patch's
        # successors), k = 1: a candidate near the window by the part sums instead. Any
        # candidate may be the first entered; should the block search follow, it enters
        # this one again, which leaves the one best as it is.
        if k > 1:
            return count, False
        seed_q = _probe(ref, window, weights, env, rule, c0, c1)
        if seed_q < 0:
            return count, False
        count = _insert(best_d, best_i, count, k, _distance(ref, seed_q, window, weights, c0, c1), seed_q)
    limit = best_d[k - 1] * (1.0 + _MARGIN) + _TINY
    return _sum_band(ref, window, weights, order, env, rule, c0, c1, seed_q, k, best_d, best_i, count, limit)


@njit(cache=True, nogil=True)
def search(ref, valid, window, terms, kind, env, rule, c0, c1, seed_q, k, best_d, best_i, scratch):
    """Fill ``best_d``/``best_i`` with the k nearest patches by (distance, index).

    Patch ``q`` is ``ref[c, q : q + N]`` for the channels ``c0 .. c1-1``, a
    candidate when ``valid[q]`` and not :func:`excluded`; its distance weighs by the
    terms of step kind ``kind``, each channel summed on its own and then added.
    ``seed_q`` (or -1; a candidate) is tried first to give a tight bound at once.
    Then (see the module docstring): the narrowest band of part sums, if it is narrow
    (:func:`seeded_band`); else, in index order, coarse blocks (bounds of all computed at once), fine
    blocks inside each surviving coarse block, the head terms (heaviest weights) of
    each patch of a surviving fine block, the remaining terms with early abandoning,
    and the exact distance of what is left. Returns how many were found.
    """
    n_terms = terms.count[kind]
    weights = terms.weights[kind]
    rows = terms.rows[kind, :n_terms]
    head = terms.head[kind, : min(n_terms, HEAD)]
    tail = terms.order[kind, min(n_terms, HEAD) : n_terms]
    lo_c, hi_c, lo_f, hi_f = env.lo_coarse, env.hi_coarse, env.lo_fine, env.hi_fine
    span_c = env.span_coarse
    span_f = env.span_fine
    per_coarse = span_c // span_f
    n_starts = valid.size
    count, done = seeded_band(ref, valid, window, terms, kind, env, rule, c0, c1, seed_q, k, best_d, best_i)
    if done:
        return count
    n_coarse = lo_c.shape[2]
    n_fine = lo_f.shape[2]
    coarse_bound = scratch[0]
    fine_bound = scratch[1]
    head_sum = scratch[2]
    part = scratch[3]
    _block_bounds(lo_c, hi_c, 0, n_coarse, window, weights, rows, coarse_bound, part, c0, c1)
    full = count == k
    kth_d = best_d[k - 1] if full else np.inf
    kth_i = best_i[k - 1] if full else n_starts
    limit = kth_d * (1.0 + _MARGIN) + _TINY
    for mc in range(n_coarse):
        if kth_d == 0.0 and mc * span_c > kth_i:
            return count
        if _shut_out(coarse_bound[mc], mc * span_c, full, kth_d, kth_i, limit):
            continue
        m0 = mc * per_coarse
        m1 = min(m0 + per_coarse, n_fine)
        if per_coarse > 1:
            # First the heaviest rows only (a lower bound too): most coarse
            # blocks that get here are shut out by them already.
            _block_bounds(lo_f, hi_f, m0, m1, window, weights, head, fine_bound, part, c0, c1)
            open_blocks = 0
            for i in range(m1 - m0):
                if fine_bound[i] <= limit:
                    open_blocks += 1
            if open_blocks == 0:
                continue
            # Then all rows, in the reference's order (for the exact tie test).
            _block_bounds(lo_f, hi_f, m0, m1, window, weights, rows, fine_bound, part, c0, c1)
        for mf in range(m0, m1):
            q0 = mf * span_f
            if per_coarse > 1 and _shut_out(fine_bound[mf - m0], q0, full, kth_d, kth_i, limit):
                continue
            if kth_d == 0.0 and q0 > kth_i:
                return count
            q1 = min(q0 + span_f, n_starts)
            # Head sums: the heaviest terms (ascending j) of every patch of the block,
            # each channel on its own, then added in channel order.
            for i in range(q1 - q0):
                head_sum[i] = 0.0
            for c in range(c0, c1):
                acc = head_sum if c1 - c0 == 1 else part
                if c1 - c0 > 1:
                    for i in range(q1 - q0):
                        acc[i] = 0.0
                for o in head:
                    w = weights[o]
                    x = window[c, o]
                    seg = ref[c, q0 + o : q1 + o]
                    for i in range(q1 - q0):
                        acc[i] += w * abs(seg[i] - x)
                if c1 - c0 > 1:
                    for i in range(q1 - q0):
                        head_sum[i] += acc[i]
            # Written out here rather than in helpers: a call with array arguments
            # costs reference counting on every call, which showed per patch.
            for i in range(q1 - q0):
                # Nearly always true: this tight loop is what most patches cost.
                if head_sum[i] > limit:
                    continue
                q = q0 + i
                if not valid[q] or q == seed_q or _shut_out(head_sum[i], q, full, kth_d, kth_i, limit):
                    continue
                # head_sum holds the head terms of every channel: add the rest, heaviest first
                if full and _abandons(ref, q, window, weights, tail, head_sum[i], limit, c0, c1):
                    continue
                if excluded(ref, q, rule, c0, c1):
                    continue
                count, full, kth_d, kth_i, limit = enter(best_d, best_i, count, k, _distance(ref, q, window, weights, c0, c1), q)
    return count


@njit(cache=True, nogil=True)
def search_listed(ref, window, terms, kind, listed, rule, c0, c1, seed_q, k, best_d, best_i):
    """:func:`search` over the patches ``listed`` only (each valid; those :func:`excluded` skipped).

    Used for a narrow band: early abandoning, heaviest terms first, once k are known.
    """
    weights, order, count = _seeded(ref, window, terms, kind, c0, c1, seed_q, k, best_d, best_i)
    limit = best_d[k - 1] * (1.0 + _MARGIN) + _TINY if count == k else np.inf
    for q in listed:
        if q == seed_q:
            continue
        if count == k and _abandons(ref, q, window, weights, order, 0.0, limit, c0, c1):
            continue
        if excluded(ref, q, rule, c0, c1):
            continue
        count = _insert(best_d, best_i, count, k, _distance(ref, q, window, weights, c0, c1), q)
        if count == k:
            limit = best_d[k - 1] * (1.0 + _MARGIN) + _TINY
    return count
