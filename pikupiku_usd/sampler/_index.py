"""The search's index: what it knows of each channel's reference beyond its samples (private).

Built once per channel (or pair of twins) and reference set, before the synthesis loop
(:func:`build`): block envelopes (the min and max of each window position over runs of
consecutive patch starts, two sizes) and the part sums of every patch (the weighted sums
of its left and right part), sorted by each, for the search of
:mod:`pikupiku_usd.sampler._search`, which says how it uses them and why that is exact.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import NamedTuple

import numpy as np

from pikupiku_usd.sampler._choice import chosen
from pikupiku_usd.sampler._jit import njit

# Block sizes of the levels of lower bounds in the compiled search. Any
# positive sizes give the same result; these were tuned on the benchmark.
SPANS = (256, 16)  # coarse, fine; coarse a multiple of fine
#: Relative slack on the part sums' bound, of sum_j w_j * (max|ref| + max|window|): their
#: rounding is at most a few times (N + 4) * 2**-53 of that (see :mod:`pikupiku_usd.sampler._search`).
SUM_SLACK = 1e-12


class Index(NamedTuple):
    """What the search knows of each channel's reference beyond its samples (one row a channel; :func:`build`)."""

    lo_coarse: np.ndarray  # (C, N, blocks) block_envelopes over coarse blocks
    hi_coarse: np.ndarray
    lo_fine: np.ndarray  # ... over fine blocks
    hi_fine: np.ndarray
    span_coarse: int  # patch starts a block, coarse a multiple of fine
    span_fine: int
    sums_kind: int  # the step kind the part sums are of (-1: none)
    sums: np.ndarray  # (R, 2, starts) sum_j w_j ref[c, q + j] of each patch q over its left part (j < h), its right part;
    # R = C, but for twins (C = 2) a third row: the two channels' sums added (the pair's)
    by_sum: np.ndarray  # (R, 2, patches) the valid patches q by their left sum, by their right sum (ascending, ties by q)
    sorted_sums: np.ndarray  # (R, 2, 2, patches) [r, part, i]: in the order by_sum[r, part], the sum of that part, the other's
    sum_slack: np.ndarray  # (C,) SUM_SLACK * sum_j w_j * max|ref[c]|: the sums' rounding, and more


@njit(cache=True, nogil=True)
def block_envelopes(values, n_starts, window, span):
    """Envelopes of blocks of ``span`` consecutive patch starts, per channel, laid out block-major.

    ``lo[c, j, m] = min(values[c, m*span + j : m*span + j + span])`` (cut at the
    end), so sample j of every patch of channel c starting in block m lies in
    ``[lo[c, j, m], hi[c, j, m]]``, and a row ``lo[c, j]`` is contiguous over blocks
    (the bound loop vectorises).

    Van Herk / Gil-Werman: the ``span`` samples from ``i`` are the rest of ``i``'s
    aligned run of ``span`` (a running min/max from the run's end back) and the start of
    the next run up to ``i + span - 1`` (one from its start on); so a block's envelopes
    come from one pass back over its run and one forward over the next run's first
    ``window - 1`` samples, a few comparisons a sample whatever the span. Exact: a min or
    max of the same samples.
    """
    n_blocks = (n_starts + span - 1) // span
    length = values.shape[1]
    lo = np.empty((values.shape[0], window, n_blocks))
    hi = np.empty((values.shape[0], window, n_blocks))
    for c in range(values.shape[0]):
        row = values[c]
        for m in range(n_blocks):
            # j lies in run m + j // span, at offset j % span. Back over the runs that
            # hold some j: each j's suffix in its run (every j < window gets one).
            for r in range(min(window - 1, length - 1 - m * span) // span, -1, -1):
                a = (m + r) * span
                z = min(a + span, length)
                small, large = np.inf, -np.inf
                for i in range(z - 1, a - 1, -1):
                    v = row[i]
                    small = v if v < small else small
                    large = v if v > large else large
                    j = i - m * span
                    if j < window:
                        lo[c, j, m], hi[c, j, m] = small, large
            # Forward over the run after each j's: j's prefix there ends at j + span - 1.
            for r in range((window - 1) // span + 1):
                a = (m + r + 1) * span
                small, large = np.inf, -np.inf
                for t in range(span - 1):
                    j = r * span + t + 1
                    i = a + t
                    if j >= window:
                        break
                    if i < length:  # else j's window is cut at the end: the prefix so far
                        v = row[i]
                        small = v if v < small else small
                        large = v if v > large else large
                    lo[c, j, m] = min(lo[c, j, m], small)
                    hi[c, j, m] = max(hi[c, j, m], large)
    return lo, hi


@njit(cache=True, nogil=True)
def part_sums(ref, n_starts, weights, half):
    """``sums[c, 0, q]`` and ``sums[c, 1, q]``: ``sum_j w_j ref[c, q + j]`` over j < half and over j >= half.

    Per channel and patch start q, summed in ascending j from 0.0, as the search sums its
    window's parts (so a patch equal to the window, where it weighs, has the same sums
    bit for bit); the search allows for their rounding with ``SUM_SLACK``.
    """
    sums = np.zeros((ref.shape[0], 2, n_starts))
    for c in range(ref.shape[0]):
        for j in range(weights.size):  # j outer: each pass runs over all q (it vectorises)
            w = weights[j]
            out = sums[c, 0] if j < half else sums[c, 1]
            row = ref[c, j : j + n_starts]
            for q in range(n_starts):
                out[q] += w * row[q]
    return sums


@njit(cache=True, nogil=True)
def coarser_envelopes(lo, hi, per):
    """Envelopes of blocks of ``per`` consecutive blocks of ``lo``/``hi`` (:func:`block_envelopes`'s layout).

    Sample j of every patch starting in a coarse block lies in the envelopes of its
    fine blocks, so in their min / max: a bound as safe as the coarse block's own
    (equal but at the reference's end, where it can only be tighter).
    """
    n_fine = lo.shape[2]
    n_coarse = (n_fine + per - 1) // per
    c_lo = np.empty((lo.shape[0], lo.shape[1], n_coarse))
    c_hi = np.empty((lo.shape[0], lo.shape[1], n_coarse))
    for c in range(lo.shape[0]):
        for j in range(lo.shape[1]):
            for m in range(n_coarse):
                small, large = np.inf, -np.inf
                for f in range(m * per, min(m * per + per, n_fine)):
                    small = min(small, lo[c, j, f])
                    large = max(large, hi[c, j, f])
                c_lo[c, j, m], c_hi[c, j, m] = small, large
    return c_lo, c_hi


def by_value(values: np.ndarray, among: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(order, values[order])``: the positions (of ``among``, default all) in ascending order of value, equal values by position.

    ``values`` is 1-D and finite, ``among`` ascending. See :func:`_sort_into`.
    """
    among = np.arange(values.size) if among is None else among
    order, ordered = np.empty(among.size, np.int64), np.empty(among.size)
    _sort_into(values, among, values, order, ordered, np.empty(among.size))
    return order, ordered


def _sort_into(values, among, beside, order, ordered, carried) -> None:
    """Fill ``order`` with the positions ``among`` by ascending ``values`` (ties by position), ``ordered``
    with their values and ``carried`` with ``beside`` at them.

    NumPy's argsort slows down on many equal values (rest in a recording: 4.9 ms for
    61,000 samples, 70 % of them one value, against 0.24 ms for a plain sort), so keys
    are sorted instead: each value's bits made an order-keeping unsigned integer, its
    lowest bits replaced by the position. Values that differ only in those bits (a
    relative 1e-10 or less) come out by position, not value, next to each other; a
    stable insertion sort puts them right at about one comparison a value.
    """
    shift = max(1, int(among[-1]).bit_length()) if among.size else 1
    if shift <= 40:
        engine = kernels()
        keys = engine.keys(values, among, shift)
        keys.sort()
        if engine.unpack(keys, values, beside, shift, order, ordered, carried, 8 * among.size):
            return
    # Many near-equal values far apart (or positions past 2**40): no shortcut.
    order[:] = among[np.argsort(values[among], kind="stable")]
    ordered[:] = values[order]
    carried[:] = beside[order]


@njit(cache=True, nogil=True)
def _keys(values, among, shift):
    # Order-keeping integers of the values' bits (0.0 for -0.0), the lowest `shift`
    # replaced by the position.
    bits = values.view(np.uint64)
    keys = np.empty(among.size, np.uint64)
    top = np.uint64(1) << np.uint64(63)
    cut = np.uint64(shift)
    for i in range(among.size):
        p = among[i]
        b = bits[p] if values[p] != 0.0 else np.uint64(0)
        b = ~b if b & top else b | top
        keys[i] = ((b >> cut) << cut) | np.uint64(p)
    return keys


@njit(cache=True, nogil=True)
def _unpack(keys, values, beside, shift, order, ordered, carried, budget):
    # The sorted keys' positions, their values and `beside` at them; then a stable
    # insertion sort by value of the three together (the values the keys left out of
    # order are few and near their place). False, the arrays left half sorted, past
    # `budget` moves.
    mask = (np.uint64(1) << np.uint64(shift)) - np.uint64(1)
    for i in range(keys.size):
        p = np.int64(keys[i] & mask)
        order[i] = p
        ordered[i] = values[p]
        carried[i] = beside[p]
    for i in range(1, keys.size):
        v, p, c = ordered[i], order[i], carried[i]
        m = i
        while m > 0 and ordered[m - 1] > v:
            ordered[m] = ordered[m - 1]
            order[m] = order[m - 1]
            carried[m] = carried[m - 1]
            m -= 1
            budget -= 1
        if budget < 0:
            return False
        ordered[m], order[m], carried[m] = v, p, c
    return True


def _by_sums(sums: np.ndarray, patches: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``Index.by_sum`` and ``Index.sorted_sums`` of the rows of ``sums`` (valid ``patches`` only)."""
    by_sum = np.empty((sums.shape[0], 2, patches.size), np.int64)
    sorted_sums = np.empty((sums.shape[0], 2, 2, patches.size))
    for r in range(sums.shape[0]):
        for part in range(2):
            _sort_into(sums[r, part], patches, sums[r, 1 - part], by_sum[r, part], sorted_sums[r, part, 0], sorted_sums[r, part, 1])
    return by_sum, sorted_sums


def build(ref: np.ndarray, valid: np.ndarray, window: int, weights: np.ndarray, sums_kind: int) -> Index:
    """What the search knows of ``ref``; the part sums are of the weights of step kind ``sums_kind``.

    For twins (two rows) a third row of sums, the pair's (each part added over both).
    """
    span_coarse, span_fine = SPANS
    n_starts = valid.size
    patches = np.flatnonzero(valid)
    engine = kernels()
    sums = engine.part_sums(ref, n_starts, weights, (window - 1) // 2)
    if ref.shape[0] == 2:  # twins: the pair's sums too, for joint steps
        sums = np.concatenate([sums, sums[:1] + sums[1:]])
    lo, hi = engine.block_envelopes(ref, n_starts, window, span_fine)
    by_sum, sorted_sums = _by_sums(sums, patches)
    return Index(
        *engine.coarser_envelopes(lo, hi, span_coarse // span_fine),
        lo,
        hi,
        span_coarse,
        span_fine,
        sums_kind,
        sums,
        by_sum,
        sorted_sums,
        SUM_SLACK * weights.sum() * np.abs(ref).max(axis=1),
    )


#: The index's compiled functions that are called from Python (what numba's cache must hold; the C
#: engine's are these names, :data:`pikupiku_usd.sampler._choice.KERNELS`).
ENTRY_KERNELS = (part_sums, block_envelopes, coarser_envelopes, _keys, _unpack)


def kernels():
    """This module's kernels in the engine a run uses (:func:`pikupiku_usd.sampler._choice.chosen`)."""
    return chosen(lambda: SimpleNamespace(part_sums=part_sums, block_envelopes=block_envelopes, coarser_envelopes=coarser_envelopes,
        keys=_keys, unpack=_unpack))
