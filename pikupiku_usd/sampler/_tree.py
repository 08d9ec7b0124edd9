"""The compiled exact search of a joint twin step: a tree of boxes over the twins' patches (private).

A joint step (ALGORITHM.md rule 7) ranks positions by ``dA + dB``. The block search of
:mod:`pikupiku_usd.sampler._search` groups patches by their place in the recording;
for two channels at once its envelopes are loose, because nearby patches of one twin
need not be nearby in the other. This search groups them by shape instead:

The index
---------
Built once per pair of twins and reference set (:func:`build_tree`): a k-d tree over the
valid positions, each node holding the *box* of its patches (per channel and window
position ``j``, the lowest and highest sample, ``lo`` and ``hi``) and its lowest patch
index. A node is split on the (channel, position) whose spread, weighted by the heaviest
weight any step gives that position, is largest (estimated on a sample of the node's
patches), at the midpoint of that spread; a split that would leave one side with less
than ``1 / _MIN_SIDE`` of the patches is made at the median instead, so the depth stays
logarithmic. A node of at most ``LEAF`` patches is a leaf, and so is a node whose patches
are all the same values (a *flat* leaf: rest, holds of a quantised recording), whatever
its size. A leaf lists its patches in ascending index.

The search, per joint step
--------------------------
1. The seed and the value band as in :func:`pikupiku_usd.sampler._search.search`
   (:func:`~pikupiku_usd.sampler._search.seeded_band`): when the band of the twin whose
   samples there are fewest is narrow, its patches are visited and the search ends.
2. Else depth first from the root, the nearer child first: a node is entered only when
   its box bound ``sum_j w_j * max(0, lo_j - W_j, W_j - hi_j)`` (the ``HEAD`` heaviest
   terms of the step's kind for an inner node, all of them for a leaf; per channel, then
   the channels added) is within the limit, and when it is not at best a tie that loses
   on index (its lowest index above the k-th best's, its bound at least the k-th best
   distance). With a band, a node whose centre samples all lie outside it is skipped.
3. In a leaf, patches in ascending index: early abandoning heaviest terms first, then
   the exact distance of what survives. In a flat leaf one distance serves all its
   patches: they are taken in index order until one cannot enter the k best.

Exactness, beyond what :mod:`pikupiku_usd.sampler._search` argues for its bounds: every
sample of a node lies in its box, so the box bound is <= the computed distance of every
patch of the node, bit for bit (the same monotone terms, in ascending ``j``, each channel
on its own and then the channels in order; leaving out a term only lowers it). The band
test on a box is the band's own test on the box's ends (rounding is monotone). In a flat
leaf every patch has the same samples, so the same distance, bit for bit; its patches and
a leaf's come in ascending index, so once one cannot enter (or the k-th best distance is
0), the later ones can at best tie and lose.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from pikupiku_usd.sampler._search import (
    HEAD,
    _MARGIN,
    _TINY,
    _abandons,
    _distance,
    enter,
    excluded,
    seeded_band,
)

#: A leaf holds at most this many patches (but for a flat one).
LEAF = 24
#: Patches of a node sampled to choose its split.
_SAMPLE = 24
#: A midpoint split leaving a side with less than 1 / _MIN_SIDE of the patches is made at the median.
_MIN_SIDE = 16


class Tree(NamedTuple):
    """A tree of boxes over the valid patches of the channels ``c0 .. c0 + C - 1`` (:func:`build_tree`)."""

    patches: np.ndarray  # (n,) int64 patch starts; each leaf's a run, ascending
    start: np.ndarray  # (nodes,) int64 a leaf's run in patches
    end: np.ndarray
    left: np.ndarray  # (nodes,) int64 children (right = left + 1); -1 for a leaf
    lo: np.ndarray  # (nodes, C, N) the box: sample j of channel c of every patch lies in [lo, hi]
    hi: np.ndarray
    first: np.ndarray  # (nodes,) int64 the lowest patch index in the node
    flat: np.ndarray  # (nodes,) bool a leaf whose patches all have the same samples
    c0: int  # the first channel of ref the tree is over
    depth: int  # the deepest node's depth (the search's stack)


# ---------------------------------------------------------------------------
# Building the tree


@njit(cache=True, nogil=True)
def _split_dim(ref, patches, a, z, c0, c1, dim_weights, exact):
    # The (channel, position) of the widest weighted spread over the patches
    # patches[a:z] (a sample of them unless exact), with the spread's ends.
    step = 1 if exact else max(1, (z - a) // _SAMPLE)
    best_c, best_j, best, low, high = c0, 0, -1.0, 0.0, 0.0
    for c in range(c0, c1):
        for j in range(dim_weights.size):
            small = np.inf
            large = -np.inf
            for i in range(a, z, step):
                v = ref[c, patches[i] + j]
                small = min(small, v)
                large = max(large, v)
            spread = (large - small) * dim_weights[j]
            if spread > best or (best <= 0.0 and large > small):
                best_c, best_j, best, low, high = c, j, spread, small, large
    return best_c, best_j, low, high


@njit(cache=True, nogil=True)
def _median_split(ref, patches, a, z, c, j):
    # Sort patches[a:z] by sample j of channel c; the cut at the middle.
    values = np.empty(z - a)
    for i in range(a, z):
        values[i - a] = ref[c, patches[i] + j]
    order = np.argsort(values, kind="mergesort")
    run = patches[a:z].copy()
    for i in range(z - a):
        patches[a + i] = run[order[i]]
    return (a + z) // 2


@njit(cache=True, nogil=True)
def _grow(start, end, left, level):
    size = 2 * start.size
    grown = (np.empty(size, np.int64), np.empty(size, np.int64), np.full(size, -1, np.int64), np.zeros(size, np.int64))
    grown[0][: start.size] = start
    grown[1][: start.size] = end
    grown[2][: start.size] = left
    grown[3][: start.size] = level
    return grown


@njit(cache=True, nogil=True)
def build_tree(ref, valid, c0, c1, window, dim_weights):
    """The tree of boxes over the valid patches of channels ``c0 .. c1-1`` (see the module docstring).

    ``dim_weights[j]``: the heaviest weight any step gives position j (split choice only).
    """
    patches = np.flatnonzero(valid).astype(np.int64)
    n = patches.size
    cap = 4 * (n // LEAF + 1) + 1
    start = np.empty(cap, np.int64)
    end = np.empty(cap, np.int64)
    left = np.full(cap, -1, np.int64)
    level = np.zeros(cap, np.int64)
    start[0], end[0] = 0, n
    n_nodes = 1
    pending = [0]
    depth = 0
    while len(pending) > 0:
        node = pending.pop()
        a, z = start[node], end[node]
        depth = max(depth, level[node])
        if z - a <= LEAF:
            continue
        c, j, low, high = _split_dim(ref, patches, a, z, c0, c1, dim_weights, False)
        if not high > low:  # the sample is flat: is the node?
            c, j, low, high = _split_dim(ref, patches, a, z, c0, c1, dim_weights, True)
            if not high > low:
                continue  # a flat leaf, however many patches
        middle = 0.5 * low + 0.5 * high
        i, k = a, z - 1
        while i <= k:  # values below the middle to the left
            if ref[c, patches[i] + j] < middle:
                i += 1
            else:
                patches[i], patches[k] = patches[k], patches[i]
                k -= 1
        cut = i
        if (cut - a) * _MIN_SIDE < z - a or (z - cut) * _MIN_SIDE < z - a:
            cut = _median_split(ref, patches, a, z, c, j)
        if n_nodes + 2 > cap:
            start, end, left, level = _grow(start, end, left, level)
            cap = start.size
        left[node] = n_nodes
        start[n_nodes], end[n_nodes], start[n_nodes + 1], end[n_nodes + 1] = a, cut, cut, z
        level[n_nodes] = level[n_nodes + 1] = level[node] + 1
        pending.append(n_nodes)
        pending.append(n_nodes + 1)
        n_nodes += 2
    # Boxes bottom-up (a child's id is above its parent's): leaves from their patches,
    # sorted by index, the others from their children's boxes.
    lo = np.empty((n_nodes, c1 - c0, window))
    hi = np.empty((n_nodes, c1 - c0, window))
    first = np.empty(n_nodes, np.int64)
    flat = np.zeros(n_nodes, np.bool_)
    for node in range(n_nodes - 1, -1, -1):
        child = left[node]
        if child < 0:
            a, z = start[node], end[node]
            patches[a:z] = np.sort(patches[a:z])
            first[node] = patches[a]
            same = True
            for c in range(c0, c1):
                for j in range(window):
                    small, large = np.inf, -np.inf
                    for i in range(a, z):
                        v = ref[c, patches[i] + j]
                        small = min(small, v)
                        large = max(large, v)
                    lo[node, c - c0, j], hi[node, c - c0, j] = small, large
                    same = same and small == large
            flat[node] = same
        else:
            first[node] = min(first[child], first[child + 1])
            for c in range(c1 - c0):
                for j in range(window):
                    lo[node, c, j] = min(lo[child, c, j], lo[child + 1, c, j])
                    hi[node, c, j] = max(hi[child, c, j], hi[child + 1, c, j])
    return Tree(patches, start[:n_nodes].copy(), end[:n_nodes].copy(), left[:n_nodes].copy(), lo, hi, first,
                flat, c0, depth)


# ---------------------------------------------------------------------------
# The search


@njit(cache=True, nogil=True)
def _box_bound(tree, node, window, weights, rows, c0, c1):
    # Lower bound of the distance of every patch of the node: per channel the gaps to
    # its box, ascending j, then the channels added (<= the distance bit for bit).
    total = 0.0
    for c in range(c0, c1):
        b = 0.0
        for o in rows:
            x = window[c, o]
            below = tree.lo[node, c - tree.c0, o] - x
            above = x - tree.hi[node, c - tree.c0, o]
            gap = below if below > above else above
            if gap > 0.0:
                b += weights[o] * gap
        total += b
    return total


@njit(cache=True, nogil=True)
def _outside_band(tree, node, rule, c0, c1):
    # True when every centre of the node is out of the band in some channel.
    if rule.radius == np.inf:
        return False
    for c in range(c0, c1):
        t = rule.target[c]
        if tree.lo[node, c - tree.c0, rule.centre] - t > rule.radius or t - tree.hi[node, c - tree.c0, rule.centre] > rule.radius:
            return True
    return False


@njit(cache=True, nogil=True)
def search_tree(ref, valid, window, terms, kind, tree, env, rule, c0, c1, seed_q, k, best_d, best_i, stack, bounds):
    """Fill ``best_d``/``best_i`` with the k nearest patches by (distance, index), in the tree.

    As :func:`pikupiku_usd.sampler._search.search` (the same arguments, with the tree and
    its stack, room for ``2 * tree.depth + 2`` nodes and their bounds, for the blocks'
    scratch), for the channels ``c0 .. c1-1`` the tree is over. Returns how many were found.
    """
    n_terms = terms.count[kind]
    weights = terms.weights[kind]
    rows = terms.rows[kind, :n_terms]
    order = terms.order[kind, :n_terms]
    head = terms.head[kind, : min(n_terms, HEAD)]
    count, done = seeded_band(ref, valid, window, terms, kind, env, rule, c0, c1, seed_q, k, best_d, best_i)
    if done:
        return count
    full = count == k
    kth_d = best_d[k - 1] if full else np.inf
    kth_i = best_i[k - 1] if full else 2**62
    limit = kth_d * (1.0 + _MARGIN) + _TINY
    stack[0] = 0
    bounds[0] = _box_bound(tree, 0, window, weights, head, c0, c1)
    top = 1
    while top > 0:
        top -= 1
        node = stack[top]
        bound = bounds[top]
        if bound > limit or (full and bound >= kth_d and tree.first[node] > kth_i) or _outside_band(tree, node, rule, c0, c1):
            continue
        child = tree.left[node]
        if child >= 0:
            near = _box_bound(tree, child, window, weights, head if tree.left[child] >= 0 else rows, c0, c1)
            far = _box_bound(tree, child + 1, window, weights, head if tree.left[child + 1] >= 0 else rows, c0, c1)
            if near <= far:  # the nearer child on top, visited first
                stack[top], bounds[top], stack[top + 1], bounds[top + 1] = child + 1, far, child, near
            else:
                stack[top], bounds[top], stack[top + 1], bounds[top + 1] = child, near, child + 1, far
            top += 2
            continue
        a, z = tree.start[node], tree.end[node]
        if tree.flat[node]:
            d = _distance(ref, tree.patches[a], window, weights, c0, c1)  # the same for all of them
            for i in range(a, z):
                q = tree.patches[i]
                if full and (d > kth_d or (d == kth_d and q > kth_i)):
                    break
                if q == seed_q or excluded(ref, q, rule, c0, c1):
                    continue
                count, full, kth_d, kth_i, limit = enter(best_d, best_i, count, k, d, q)
            continue
        for i in range(a, z):
            q = tree.patches[i]
            if q == seed_q:
                continue
            if full:
                if kth_d == 0.0 and q > kth_i:
                    break
                if _abandons(ref, q, window, weights, order, 0.0, limit, c0, c1):
                    continue
            if excluded(ref, q, rule, c0, c1):
                continue
            count, full, kth_d, kth_i, limit = enter(best_d, best_i, count, k, _distance(ref, q, window, weights, c0, c1), q)
    return count
