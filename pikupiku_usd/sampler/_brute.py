"""The sampler's exhaustive twin: docs/algorithm.md followed literally in NumPy (private).

Every choice computes the distance to every patch, term by term over ``j`` in
ascending order (``d += w[j] * abs(P[j] - W[j])``, over the positions the window
has), and takes the first minimum in ``(r, p)`` order, or for ``k > 1`` ranks the
candidates by a stable sort of their distances. Coupled twins (rule 7) add the two
channels' distances, each summed on its own. It is the reference and test oracle of
the compiled engine (:mod:`pikupiku_usd.sampler`).
"""

from __future__ import annotations

import numpy as np

from pikupiku_usd.sampler._plan import Plan, TwinPlan


def _patches(plan: Plan) -> np.ndarray:
    # Columns of the patch matrix: patches[j, i] is sample j of the i-th patch in (r, p) order.
    return np.ascontiguousarray(
        np.concatenate([np.lib.stride_tricks.sliding_window_view(r, plan.window) for r in plan.references]).T
    )


def _rng(plan: Plan):
    return plan.generator() if plan.k > 1 else None


def run(plan: Plan) -> np.ndarray:
    """The detailed curve of a plan, by exhaustive search."""
    if plan.unchanged:
        return plan.blocked.copy()
    if plan.mode == "paper":
        return _paper(plan, _patches(plan), _rng(plan))
    return _Lively(plan).run()


def run_twins(plan: TwinPlan) -> tuple[np.ndarray, np.ndarray]:
    """The detailed curves of two coupled twins, by exhaustive search."""
    if plan.unchanged:
        return plan.a.blocked.copy(), plan.b.blocked.copy()
    a, b = _Lively(plan.a), _Lively(plan.b)
    h, length = plan.a.half, plan.a.blocked.size
    for t in range(length):
        right = range(t, min(length - 1, t + h) + 1)
        joint = all(abs(plan.a.blocked[u] - plan.b.blocked[u]) <= plan.tolerance for u in right)
        if not joint:
            a.step(t)
            b.step(t)
            continue
        distance = a.distance(t) + b.distance(t)  # each summed on its own, then A's plus B's
        candidates = a.every
        if a.plan.band is not None:
            inside = np.flatnonzero(a.in_band(t) & b.in_band(t))
            if inside.size:
                candidates = inside
        if a.plan.guards[t] > 0:
            fresh = candidates[a.fresh(candidates, t) & b.fresh(candidates, t)]
            if fresh.size:
                candidates = fresh
        best = _pick(distance, candidates, a.plan.k, a.rng)  # one draw, from A's generator
        a.copy(t, best)
        b.copy(t, best)
    return a.s, b.s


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


class _Lively:
    """One channel's lively steps (its patches, output, guard list and generator)."""

    def __init__(self, plan: Plan) -> None:
        self.plan = plan
        self.patches = _patches(plan)
        self.centres = self.patches[plan.half]
        # The reference frame each patch's centre is, numbered over the references end to end.
        starts = np.cumsum([0] + [r.size for r in plan.references[:-1]])
        n, h = plan.window, plan.half
        self.frame = np.concatenate([s + h + np.arange(r.size - n + 1) for s, r in zip(starts, plan.references)])
        self.last_copied = np.full(sum(r.size for r in plan.references), -(plan.blocked.size + 1), dtype=np.int64)
        self.every = np.arange(self.patches.shape[1])
        self.s = np.empty(plan.blocked.size)
        self.rng = _rng(plan)

    def distance(self, t: int) -> np.ndarray:
        """The cut window's distance to every patch at step ``t``.

        Left positions hold ``s[t-h+j]`` when ``t-h+j >= 0``, right ones
        ``blocked[t-h+j]`` when ``t-h+j <= T-1``.
        """
        plan, n, h = self.plan, self.plan.window, self.plan.half
        length = plan.blocked.size
        distance = np.zeros(self.patches.shape[1])
        for j in range(max(0, h - t), min(n, length + h - t)):
            value = self.s[t - h + j] if j < h else plan.blocked[t - h + j]
            distance += plan.weights[j] * np.abs(self.patches[j] - value)
        return distance

    def in_band(self, t: int) -> np.ndarray:
        return np.abs(self.centres - self.plan.blocked[t]) <= self.plan.band

    def fresh(self, candidates: np.ndarray, t: int) -> np.ndarray:
        """Which ``candidates`` the guard leaves: centres not copied at steps ``t-G_t .. t-1``."""
        return self.last_copied[self.frame[candidates]] < t - self.plan.guards[t]

    def copy(self, t: int, best: int) -> None:
        self.s[t] = self.centres[best]
        self.last_copied[self.frame[best]] = t

    def step(self, t: int) -> None:
        """One lively step of this channel alone."""
        distance = self.distance(t)
        candidates = self.every
        if self.plan.band is not None:
            inside = np.flatnonzero(self.in_band(t))
            if inside.size:
                candidates = inside
        if self.plan.guards[t] > 0:
            fresh = candidates[self.fresh(candidates, t)]
            if fresh.size:
                candidates = fresh
        self.copy(t, _pick(distance, candidates, self.plan.k, self.rng))

    def run(self) -> np.ndarray:
        for t in range(self.plan.blocked.size):
            self.step(t)
        return self.s
