"""The sampler's exhaustive twin: ALGORITHM.md followed literally in NumPy (private).

Every choice computes the distance to every patch, term by term over ``j`` in
ascending order (``d += w[j] * abs(P[j] - W[j])``, over the positions the window
has), and takes the first minimum in ``(r, p)`` order, or for ``k > 1`` ranks the
candidates by a stable sort of their distances. It is the reference and test oracle
of the compiled engine (:mod:`pikupiku_usd.sampler`).
"""

from __future__ import annotations

import numpy as np

from pikupiku_usd.sampler._plan import Plan


def run(plan: Plan) -> np.ndarray:
    """The detailed curve of a plan, by exhaustive search."""
    if plan.unchanged:
        return plan.blocked.copy()
    # Columns of the patch matrix: patches[j, i] is sample j of the i-th patch in (r, p) order.
    patches = np.ascontiguousarray(
        np.concatenate([np.lib.stride_tricks.sliding_window_view(r, plan.window) for r in plan.references]).T
    )
    rng = np.random.default_rng(plan.seed) if plan.k > 1 else None
    if plan.mode == "paper":
        return _paper(plan, patches, rng)
    return _lively(plan, patches, rng)


def _pick(distance: np.ndarray, candidates: np.ndarray, k: int, rng) -> int:
    """The chosen patch among ``candidates`` (ascending patch indices)."""
    if rng is None:
        return int(candidates[np.argmin(distance[candidates])])  # first minimum: lowest (r, p)
    k_eff = min(k, candidates.size)
    ranked = candidates[np.argsort(distance[candidates], kind="stable")[:k_eff]]
    return int(ranked[rng.integers(k_eff)])


def _paper(plan: Plan, patches: np.ndarray, rng) -> np.ndarray:
    n, h = plan.window, plan.half
    blocked = plan.blocked
    length = blocked.size
    every = np.arange(patches.shape[1])
    w_start, w_scan, w_finish = plan.paper_weights()

    def choose(window: np.ndarray, weights: np.ndarray) -> np.ndarray:
        distance = np.zeros(patches.shape[1])
        for j in range(n):
            distance += weights[j] * np.abs(patches[j] - window[j])
        return patches[:, _pick(distance, every, plan.k, rng)]

    s = np.empty(length)
    patch = choose(blocked[:n].copy(), w_start)
    s[: h + 1] = patch[: h + 1]
    for t in range(h + 1, length - h):
        window = np.concatenate([s[t - h : t], blocked[t : t + h + 1]])
        s[t] = choose(window, w_scan)[h]
    f = length - h
    window = np.concatenate([s[f - h : f], np.zeros(h + 1)])
    s[f:] = choose(window, w_finish)[h : 2 * h]
    return s


def _lively(plan: Plan, patches: np.ndarray, rng) -> np.ndarray:
    n, h = plan.window, plan.half
    blocked = plan.blocked
    length = blocked.size
    centres = patches[h]
    # The reference frame each patch's centre is, numbered over the references end to end.
    starts = np.cumsum([0] + [r.size for r in plan.references[:-1]])
    frame = np.concatenate([s + h + np.arange(r.size - n + 1) for s, r in zip(starts, plan.references)])
    last_copied = np.full(sum(r.size for r in plan.references), -(length + 1), dtype=np.int64)
    every = np.arange(patches.shape[1])
    s = np.empty(length)
    for t in range(length):
        # The cut window: left positions hold s[t-h+j] when t-h+j >= 0, right ones
        # blocked[t-h+j] when t-h+j <= T-1.
        distance = np.zeros(patches.shape[1])
        for j in range(max(0, h - t), min(n, length + h - t)):
            value = s[t - h + j] if j < h else blocked[t - h + j]
            distance += plan.weights[j] * np.abs(patches[j] - value)
        candidates = every
        if plan.band is not None:
            inside = np.flatnonzero(np.abs(centres - blocked[t]) <= plan.band)
            if inside.size:
                candidates = inside
        if plan.guard > 0:
            fresh = candidates[last_copied[frame[candidates]] < t - plan.guard]
            if fresh.size:
                candidates = fresh
        best = _pick(distance, candidates, plan.k, rng)
        s[t] = centres[best]
        last_copied[frame[best]] = t
    return s
