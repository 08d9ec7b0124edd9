/* The sampler's compiled kernels, ahead of time (private): the C engine.
 *
 * The same functions as numba's kernels in _kernel.py (paper, lively, twins), _search.py
 * (the exact search they call) and _index.py (part_sums, block_envelopes,
 * coarser_envelopes, keys, unpack), with the same arguments (the same NamedTuples,
 * read by position), the same results bit for bit, and the same draws from the
 * channel's numpy Generator. Built by `pip install` (setup.py, optional: without a
 * compiler the numba kernels run instead); which engine a run uses is chosen in
 * _engine.py. How the search prunes, and why that is exact, is described once, in
 * _search.py; this file follows it function for function (each C function names the
 * Python one it is), so a change there is ported here one function at a time.
 *
 * Floating point: every sum is made in the order the Python source makes it, one IEEE
 * operation at a time; the build turns off FMA contraction (-ffp-contract=off) and
 * never uses fast-math, so no reassociation either.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>
#include <numpy/random/bitgen.h>

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

typedef int64_t i64;

/* _search.py's constants (its module docstring says what they are for). */
#define MARGIN 1e-10
#define TINY 1e-300
#define BAND_SHARE 8
#define HEAD 4
#define SUM_PROBES 16
/* _index.py's SUM_SLACK. */
#define SUM_SLACK 1e-12
/* _kernel.py's _SEED_PROBES, _NO_GUARD. */
#define SEED_PROBES 8
#define NO_GUARD ((i64)1 << 62)

/* ------------------------------------------------------------------------------------
 * The kernels' inputs (views of the NamedTuples of _search.py, _index.py, _kernel.py) */

typedef struct { /* the references: ref[c, i] = ref[c * L + i] */
    const double *ref;
    i64 L;
    const npy_bool *valid; /* (n_starts,) */
    i64 n_starts;
} Refs;

typedef struct { /* _search.Terms */
    const double *weights; /* (kinds, N) */
    const i64 *rows, *order; /* (kinds, N) */
    const i64 *head; /* (kinds, H) */
    const i64 *count; /* (kinds,) */
    i64 n, h_width;
} Terms;

typedef struct { /* _index.Index */
    const double *lo_c, *hi_c, *lo_f, *hi_f; /* (C, N, blocks) */
    i64 n_coarse, n_fine, span_c, span_f, sums_kind;
    const double *sums; /* (R, 2, S) */
    i64 n_rows, n_sums;
    const i64 *by_sum; /* (R, 2, P) */
    const double *sorted_sums; /* (R, 2, 2, P) */
    i64 n_patches;
    const double *sum_slack; /* (C,) */
} Index;

typedef struct { /* _search.Rule */
    const i64 *last_copied; /* (C, L) */
    i64 since, centre;
    const double *target; /* (C,) */
    double radius;
} Rule;

typedef struct { /* the k best, and the block search's rows */
    double *best_d;
    i64 *best_i;
    i64 k;
    double *scratch; /* (4, width) */
    i64 scratch_w;
} Best;

/* ------------------------------------------------------------------------------------
 * numpy's Generator.integers(0, high), scalar int64: random_bounded_uint64_fill of
 * numpy/random/src/distributions/distributions.c for one value (as numba's Generator does
 * it too): the same numbers, the bit generator left in the same state. */

static uint64_t bounded_lemire_uint32(bitgen_t *g, uint32_t rng) {
    const uint32_t rng_excl = rng + 1;
    uint64_t m = (uint64_t)g->next_uint32(g->state) * rng_excl;
    uint32_t leftover = (uint32_t)(m & 0xFFFFFFFFUL);
    if (leftover < rng_excl) {
        const uint32_t threshold = (UINT32_MAX - rng) % rng_excl;
        while (leftover < threshold) {
            m = (uint64_t)g->next_uint32(g->state) * rng_excl;
            leftover = (uint32_t)(m & 0xFFFFFFFFUL);
        }
    }
    return m >> 32;
}

/* a * b as 128 bits: the high half, the low half in *low (numpy's umul128 where no 128-bit type) */
static inline uint64_t mul_128(uint64_t a, uint64_t b, uint64_t *low) {
#ifdef __SIZEOF_INT128__
    const __uint128_t m = (__uint128_t)a * b;
    *low = (uint64_t)m;
    return (uint64_t)(m >> 64);
#else
    const uint64_t a_lo = a & 0xFFFFFFFFULL, a_hi = a >> 32, b_lo = b & 0xFFFFFFFFULL, b_hi = b >> 32;
    const uint64_t lo_lo = a_lo * b_lo, hi_lo = a_hi * b_lo, lo_hi = a_lo * b_hi, hi_hi = a_hi * b_hi;
    const uint64_t cross = (lo_lo >> 32) + (hi_lo & 0xFFFFFFFFULL) + lo_hi;
    *low = (cross << 32) | (lo_lo & 0xFFFFFFFFULL);
    return (hi_lo >> 32) + (cross >> 32) + hi_hi;
#endif
}

static uint64_t bounded_lemire_uint64(bitgen_t *g, uint64_t rng) {
    const uint64_t rng_excl = rng + 1;
    uint64_t leftover;
    uint64_t high = mul_128(g->next_uint64(g->state), rng_excl, &leftover);
    if (leftover < rng_excl) {
        const uint64_t threshold = (UINT64_MAX - rng) % rng_excl;
        while (leftover < threshold)
            high = mul_128(g->next_uint64(g->state), rng_excl, &leftover);
    }
    return high;
}

static i64 integers(bitgen_t *g, i64 high) {
    const uint64_t rng = (uint64_t)(high - 1); /* endpoint excluded */
    if (rng == 0)
        return 0; /* nothing drawn */
    if (rng <= 0xFFFFFFFFUL) {
        if (rng == 0xFFFFFFFFUL)
            return (i64)g->next_uint32(g->state);
        return (i64)bounded_lemire_uint32(g, (uint32_t)rng);
    }
    if (rng == UINT64_MAX)
        return (i64)g->next_uint64(g->state);
    return (i64)bounded_lemire_uint64(g, rng);
}

/* ------------------------------------------------------------------------------------
 * _search.py */

static i64 searchsorted_left(const double *a, i64 n, double x) {
    i64 lo = 0, hi = n;
    while (lo < hi) {
        i64 m = lo + (hi - lo) / 2;
        if (a[m] < x)
            lo = m + 1;
        else
            hi = m;
    }
    return lo;
}

static i64 searchsorted_right(const double *a, i64 n, double x) {
    i64 lo = 0, hi = n;
    while (lo < hi) {
        i64 m = lo + (hi - lo) / 2;
        if (a[m] <= x)
            lo = m + 1;
        else
            hi = m;
    }
    return lo;
}

/* _distance */
static inline double distance(const Refs *r, i64 q, const double *window, i64 n, const double *weights, i64 c0, i64 c1) {
    double total = 0.0;
    for (i64 c = c0; c < c1; c++) {
        const double *row = r->ref + c * r->L + q;
        const double *x = window + c * n;
        double d = 0.0;
        for (i64 j = 0; j < n; j++)
            d += weights[j] * fabs(row[j] - x[j]);
        total += d;
    }
    return total;
}

/* _abandons */
static inline int abandons(const Refs *r, i64 q, const double *window, i64 n, const double *weights, const i64 *order,
                           i64 n_order, double partial, double limit, i64 c0, i64 c1) {
    if (c1 - c0 == 1) {
        const double *row = r->ref + c0 * r->L + q;
        const double *x = window + c0 * n;
        for (i64 i = 0; i < n_order; i++) {
            const i64 o = order[i];
            partial += weights[o] * fabs(row[o] - x[o]);
            if (partial > limit)
                return 1;
        }
        return 0;
    }
    for (i64 i = 0; i < n_order; i++) {
        const i64 o = order[i];
        const double w = weights[o];
        for (i64 c = c0; c < c1; c++)
            partial += w * fabs(r->ref[c * r->L + q + o] - window[c * n + o]);
        if (partial > limit)
            return 1;
    }
    return 0;
}

/* _channel_bounds: lo, hi one channel's (N, n_blocks) */
static void channel_bounds(const double *lo, const double *hi, i64 n_blocks, i64 m0, i64 m1, const double *x,
                           const double *weights, const i64 *rows, i64 n_rows, double *out) {
    const i64 count = m1 - m0;
    for (i64 i = 0; i < count; i++)
        out[i] = 0.0;
    for (i64 r = 0; r < n_rows; r++) {
        const i64 o = rows[r];
        const double w = weights[o];
        const double xo = x[o];
        const double *row_lo = lo + o * n_blocks + m0;
        const double *row_hi = hi + o * n_blocks + m0;
        for (i64 i = 0; i < count; i++) {
            const double below = row_lo[i] - xo;
            const double above = xo - row_hi[i];
            double gap = below > above ? below : above;
            gap = gap > 0.0 ? gap : 0.0;
            out[i] += w * gap;
        }
    }
}

/* _block_bounds: lo, hi (C, N, n_blocks) */
static void block_bounds(const double *lo, const double *hi, i64 n, i64 n_blocks, i64 m0, i64 m1, const double *window,
                         const double *weights, const i64 *rows, i64 n_rows, double *out, double *part, i64 c0, i64 c1) {
    if (c1 - c0 == 1) {
        channel_bounds(lo + c0 * n * n_blocks, hi + c0 * n * n_blocks, n_blocks, m0, m1, window + c0 * n, weights, rows,
                       n_rows, out);
        return;
    }
    const i64 count = m1 - m0;
    for (i64 i = 0; i < count; i++)
        out[i] = 0.0;
    for (i64 c = c0; c < c1; c++) {
        channel_bounds(lo + c * n * n_blocks, hi + c * n * n_blocks, n_blocks, m0, m1, window + c * n, weights, rows,
                       n_rows, part);
        for (i64 i = 0; i < count; i++)
            out[i] += part[i];
    }
}

/* _insert */
static inline i64 insert(double *best_d, i64 *best_i, i64 count, i64 k, double d, i64 q) {
    i64 pos;
    if (count == k) {
        const i64 last = k - 1;
        if (d > best_d[last] || (d == best_d[last] && q > best_i[last]))
            return count;
        pos = last;
    } else {
        pos = count;
        count += 1;
    }
    while (pos > 0 && (best_d[pos - 1] > d || (best_d[pos - 1] == d && best_i[pos - 1] > q))) {
        best_d[pos] = best_d[pos - 1];
        best_i[pos] = best_i[pos - 1];
        pos -= 1;
    }
    best_d[pos] = d;
    best_i[pos] = q;
    return count;
}

typedef struct { /* enter's (count, full, kth_d, kth_i, limit) */
    i64 count;
    int full;
    double kth_d;
    i64 kth_i;
    double limit;
} Kth;

/* enter */
static inline void enter(Kth *s, const Best *b, double d, i64 q) {
    s->count = insert(b->best_d, b->best_i, s->count, b->k, d, q);
    if (s->count < b->k) {
        s->full = 0;
        s->kth_d = INFINITY;
        s->kth_i = NO_GUARD; /* 2**62 */
        s->limit = INFINITY;
        return;
    }
    s->full = 1;
    s->kth_d = b->best_d[b->k - 1];
    s->kth_i = b->best_i[b->k - 1];
    s->limit = s->kth_d * (1.0 + MARGIN) + TINY;
}

/* _shut_out */
static inline int shut_out(double bound, i64 first, const Kth *s) {
    if (bound > s->limit)
        return 1;
    return s->full && bound >= s->kth_d && first > s->kth_i;
}

/* excluded */
static inline int excluded(const Refs *r, i64 q, const Rule *rule, i64 c0, i64 c1) {
    const i64 f = q + rule->centre;
    for (i64 c = c0; c < c1; c++) {
        if (rule->last_copied[c * r->L + f] >= rule->since || fabs(r->ref[c * r->L + f] - rule->target[c]) > rule->radius)
            return 1;
    }
    return 0;
}

#define SORTED(env, row, part, which) ((env)->sorted_sums + ((((row) * 2 + (part)) * 2 + (which)) * (env)->n_patches))
#define BY_SUM(env, row, part) ((env)->by_sum + (((row) * 2 + (part)) * (env)->n_patches))
#define SUMS(env, row, part) ((env)->sums + (((row) * 2 + (part)) * (env)->n_sums))

/* _exact_ties; x[c - c0][part] the window's sums */
static i64 exact_ties(const Refs *r, const double *window, i64 n, const double *weights, const Index *env,
                      const Rule *rule, i64 c0, i64 c1, i64 seed_q, const Best *b, i64 count, double x[3][2]) {
    const double *keys = SORTED(env, c0, 0, 0);
    const i64 *patches = BY_SUM(env, c0, 0);
    const i64 k = b->k;
    for (i64 idx = searchsorted_left(keys, env->n_patches, x[0][0]); idx < env->n_patches; idx++) {
        const i64 q = patches[idx];
        if (keys[idx] != x[0][0] || q > b->best_i[k - 1])
            break;
        int same = 1;
        for (i64 c = c0; c < c1; c++) {
            if (SUMS(env, c, 0)[q] != x[c - c0][0] || SUMS(env, c, 1)[q] != x[c - c0][1])
                same = 0;
        }
        if (!same || q == seed_q || excluded(r, q, rule, c0, c1))
            continue;
        const double d = distance(r, q, window, n, weights, c0, c1);
        if (d == 0.0)
            count = insert(b->best_d, b->best_i, count, k, d, q);
    }
    return count;
}

/* _equal */
static inline int equal(const Refs *r, i64 p, i64 q, i64 n, i64 c0, i64 c1) {
    for (i64 c = c0; c < c1; c++)
        for (i64 j = 0; j < n; j++)
            if (r->ref[c * r->L + p + j] != r->ref[c * r->L + q + j])
                return 0;
    return 1;
}

/* _window_sums: channel c's weighted sums of the window's left part and right part, in frame order,
 * and its largest absolute value */
static inline void window_sums(const double *window, i64 n, const double *weights, i64 c, double *left, double *right,
                               double *top) {
    const i64 half = (n - 1) / 2;
    double a = 0.0, bb = 0.0, m = 0.0;
    for (i64 j = 0; j < n; j++) {
        const double v = window[c * n + j];
        if (j < half)
            a += weights[j] * v;
        else
            bb += weights[j] * v;
        const double f = fabs(v);
        m = f > m ? f : m; /* max(m, f): m unless f is larger */
    }
    *left = a;
    *right = bb;
    *top = m;
}

/* _sum_band: returns the count; *done as its second result */
static i64 sum_band(const Refs *r, const double *window, i64 n, const double *weights, const i64 *order, i64 n_order,
                    const Index *env, const Rule *rule, i64 c0, i64 c1, i64 seed_q, const Best *b, i64 count, double limit,
                    int *done) {
    const i64 n_channels = c1 - c0;
    const int pair = n_channels == 2 && env->n_rows == 3;
    double x[3][2];
    double slack = TINY;
    const i64 k = b->k;
    double total = 0.0;
    for (i64 j = 0; j < n; j++)
        total += weights[j];
    for (i64 c = c0; c < c1; c++) {
        double top;
        window_sums(window, n, weights, c, &x[c - c0][0], &x[c - c0][1], &top);
        slack += env->sum_slack[c] + SUM_SLACK * total * top;
    }
    const i64 n_patches = env->n_patches;
    *done = 1;
    if (b->best_d[k - 1] == 0.0)
        return exact_ties(r, window, n, weights, env, rule, c0, c1, seed_q, b, count, x);
    if (pair) {
        x[2][0] = x[0][0] + x[1][0];
        x[2][1] = x[0][1] + x[1][1];
    }
    const double radius = limit + slack;
    i64 first = 0, last = n_patches + 1, by = c0, part = 0;
    const i64 n_band_rows = pair ? n_channels + 1 : n_channels;
    for (i64 row = 0; row < n_band_rows; row++) {
        const i64 c = row == 2 ? 2 : c0 + row;
        for (i64 side = 0; side < 2; side++) {
            const double *keys = SORTED(env, c, side, 0);
            const i64 lo = searchsorted_left(keys, n_patches, x[row][side] - radius);
            const i64 hi = searchsorted_right(keys, n_patches, x[row][side] + radius);
            if (hi - lo < last - first) {
                first = lo;
                last = hi;
                by = c;
                part = side;
            }
        }
    }
    if ((last - first) * BAND_SHARE > n_patches) {
        *done = 0;
        return count;
    }
    const double *keys = SORTED(env, by, part, 0);
    const double *others = SORTED(env, by, part, 1);
    const i64 *patches = BY_SUM(env, by, part);
    const i64 row = pair && by == 2 ? 2 : by - c0;
    const double x_key = x[row][part], x_other = x[row][1 - part];
    for (i64 idx = first; idx < last; idx++) {
        double bound = fabs(keys[idx] - x_key) + fabs(others[idx] - x_other);
        if (bound > limit + slack)
            continue;
        const i64 q = patches[idx];
        if (row == 2 || n_channels > 1) {
            bound = 0.0;
            for (i64 c = c0; c < c1; c++)
                bound += fabs(SUMS(env, c, 0)[q] - x[c - c0][0]) + fabs(SUMS(env, c, 1)[q] - x[c - c0][1]);
        }
        if (bound > limit + slack || q == seed_q)
            continue;
        /* equal to the patch before it here (equal sums: neighbours), a candidate: loses to it */
        if (k == 1 && idx > first && keys[idx] == keys[idx - 1] && others[idx] == others[idx - 1] &&
            equal(r, patches[idx - 1], q, n, c0, c1) && !excluded(r, patches[idx - 1], rule, c0, c1))
            continue;
        if (abandons(r, q, window, n, weights, order, n_order, 0.0, limit, c0, c1) || excluded(r, q, rule, c0, c1))
            continue;
        count = insert(b->best_d, b->best_i, count, k, distance(r, q, window, n, weights, c0, c1), q);
        limit = b->best_d[k - 1] * (1.0 + MARGIN) + TINY;
    }
    return count;
}

/* _seeded: the count after the seed is entered */
static i64 seeded(const Refs *r, const double *window, const Terms *terms, i64 kind, i64 c0, i64 c1, i64 seed_q,
                  const Best *b) {
    i64 count = 0;
    if (seed_q >= 0)
        count = insert(b->best_d, b->best_i, count, b->k,
                       distance(r, seed_q, window, terms->n, terms->weights + kind * terms->n, c0, c1), seed_q);
    return count;
}

/* _probe */
static i64 probe(const Refs *r, const double *window, i64 n, const double *weights, const Index *env, const Rule *rule,
                 i64 c0, i64 c1) {
    double a, bb, top;
    window_sums(window, n, weights, c0, &a, &bb, &top);
    const double *keys = SORTED(env, c0, 0, 0);
    const double *others = SORTED(env, c0, 0, 1);
    const i64 *patches = BY_SUM(env, c0, 0);
    const i64 mid = searchsorted_left(keys, env->n_patches, a);
    i64 found = -1;
    double least = INFINITY;
    const i64 from = mid - SUM_PROBES > 0 ? mid - SUM_PROBES : 0;
    const i64 to = mid + SUM_PROBES < env->n_patches ? mid + SUM_PROBES : env->n_patches;
    for (i64 idx = from; idx < to; idx++) {
        const double bound = fabs(keys[idx] - a) + fabs(others[idx] - bb);
        if (bound < least && !excluded(r, patches[idx], rule, c0, c1)) {
            least = bound;
            found = patches[idx];
        }
    }
    return found;
}

/* seeded_band */
static i64 seeded_band(const Refs *r, const double *window, const Terms *terms, i64 kind, const Index *env,
                       const Rule *rule, i64 c0, i64 c1, i64 seed_q, const Best *b, int *done) {
    const i64 n = terms->n;
    const double *weights = terms->weights + kind * n;
    const i64 *order = terms->order + kind * n;
    const i64 n_order = terms->count[kind];
    i64 count = seeded(r, window, terms, kind, c0, c1, seed_q, b);
    *done = 0;
    if (n_order == 0 || kind != env->sums_kind)
        return count;
    if (count < b->k) { /* no seed, k = 1: a candidate near the window by the part sums */
        if (b->k > 1)
            return count;
        seed_q = probe(r, window, n, weights, env, rule, c0, c1);
        if (seed_q < 0)
            return count;
        count = insert(b->best_d, b->best_i, count, b->k, distance(r, seed_q, window, n, weights, c0, c1), seed_q);
    }
    const double limit = b->best_d[b->k - 1] * (1.0 + MARGIN) + TINY;
    return sum_band(r, window, n, weights, order, n_order, env, rule, c0, c1, seed_q, b, count, limit, done);
}

/* search */
static i64 search(const Refs *r, const double *window, const Terms *terms, i64 kind, const Index *env, const Rule *rule,
                  i64 c0, i64 c1, i64 seed_q, const Best *b) {
    const i64 n = terms->n;
    const i64 n_terms = terms->count[kind];
    const double *weights = terms->weights + kind * n;
    const i64 *rows = terms->rows + kind * n;
    const i64 n_head = n_terms < HEAD ? n_terms : HEAD;
    const i64 *head = terms->head + kind * terms->h_width;
    const i64 *tail = terms->order + kind * n + n_head;
    const i64 n_tail = n_terms - n_head;
    const i64 span_c = env->span_c, span_f = env->span_f;
    const i64 per_coarse = span_c / span_f;
    const i64 n_starts = r->n_starts;
    const i64 k = b->k;
    int done;
    Kth s;
    s.count = seeded_band(r, window, terms, kind, env, rule, c0, c1, seed_q, b, &done);
    if (done)
        return s.count;
    const i64 n_coarse = env->n_coarse, n_fine = env->n_fine;
    double *coarse_bound = b->scratch;
    double *fine_bound = b->scratch + b->scratch_w;
    double *head_sum = b->scratch + 2 * b->scratch_w;
    double *part = b->scratch + 3 * b->scratch_w;
    block_bounds(env->lo_c, env->hi_c, n, n_coarse, 0, n_coarse, window, weights, rows, n_terms, coarse_bound, part, c0, c1);
    s.full = s.count == k;
    s.kth_d = s.full ? b->best_d[k - 1] : INFINITY;
    s.kth_i = s.full ? b->best_i[k - 1] : n_starts;
    s.limit = s.kth_d * (1.0 + MARGIN) + TINY;
    for (i64 mc = 0; mc < n_coarse; mc++) {
        if (s.kth_d == 0.0 && mc * span_c > s.kth_i)
            return s.count;
        if (shut_out(coarse_bound[mc], mc * span_c, &s))
            continue;
        const i64 m0 = mc * per_coarse;
        const i64 m1 = m0 + per_coarse < n_fine ? m0 + per_coarse : n_fine;
        if (per_coarse > 1) {
            block_bounds(env->lo_f, env->hi_f, n, n_fine, m0, m1, window, weights, head, n_head, fine_bound, part, c0, c1);
            i64 open_blocks = 0;
            for (i64 i = 0; i < m1 - m0; i++)
                if (fine_bound[i] <= s.limit)
                    open_blocks += 1;
            if (open_blocks == 0)
                continue;
            block_bounds(env->lo_f, env->hi_f, n, n_fine, m0, m1, window, weights, rows, n_terms, fine_bound, part, c0, c1);
        }
        for (i64 mf = m0; mf < m1; mf++) {
            const i64 q0 = mf * span_f;
            if (per_coarse > 1 && shut_out(fine_bound[mf - m0], q0, &s))
                continue;
            if (s.kth_d == 0.0 && q0 > s.kth_i)
                return s.count;
            const i64 q1 = q0 + span_f < n_starts ? q0 + span_f : n_starts;
            const i64 width = q1 - q0;
            for (i64 i = 0; i < width; i++)
                head_sum[i] = 0.0;
            for (i64 c = c0; c < c1; c++) {
                double *acc = c1 - c0 == 1 ? head_sum : part;
                if (c1 - c0 > 1)
                    for (i64 i = 0; i < width; i++)
                        acc[i] = 0.0;
                for (i64 hh = 0; hh < n_head; hh++) {
                    const i64 o = head[hh];
                    const double w = weights[o];
                    const double x = window[c * n + o];
                    const double *seg = r->ref + c * r->L + q0 + o;
                    for (i64 i = 0; i < width; i++)
                        acc[i] += w * fabs(seg[i] - x);
                }
                if (c1 - c0 > 1)
                    for (i64 i = 0; i < width; i++)
                        head_sum[i] += acc[i];
            }
            for (i64 i = 0; i < width; i++) {
                if (head_sum[i] > s.limit)
                    continue;
                const i64 q = q0 + i;
                if (!r->valid[q] || q == seed_q || shut_out(head_sum[i], q, &s))
                    continue;
                if (s.full && abandons(r, q, window, n, weights, tail, n_tail, head_sum[i], s.limit, c0, c1))
                    continue;
                if (excluded(r, q, rule, c0, c1))
                    continue;
                enter(&s, b, distance(r, q, window, n, weights, c0, c1), q);
            }
        }
    }
    return s.count;
}

/* search_listed */
static i64 search_listed(const Refs *r, const double *window, const Terms *terms, i64 kind, const i64 *listed,
                         i64 n_listed, const Rule *rule, i64 c0, i64 c1, i64 seed_q, const Best *b) {
    const i64 n = terms->n;
    const double *weights = terms->weights + kind * n;
    const i64 *order = terms->order + kind * n;
    const i64 n_order = terms->count[kind];
    const i64 k = b->k;
    i64 count = seeded(r, window, terms, kind, c0, c1, seed_q, b);
    double limit = count == k ? b->best_d[k - 1] * (1.0 + MARGIN) + TINY : INFINITY;
    for (i64 i = 0; i < n_listed; i++) {
        const i64 q = listed[i];
        if (q == seed_q)
            continue;
        if (count == k && abandons(r, q, window, n, weights, order, n_order, 0.0, limit, c0, c1))
            continue;
        if (excluded(r, q, rule, c0, c1))
            continue;
        count = insert(b->best_d, b->best_i, count, k, distance(r, q, window, n, weights, c0, c1), q);
        if (count == k)
            limit = b->best_d[k - 1] * (1.0 + MARGIN) + TINY;
    }
    return count;
}

/* ------------------------------------------------------------------------------------
 * _kernel.py */

typedef struct { /* _kernel.Centres */
    const double *values; /* (C, P) with a band, else P = 0 */
    i64 n_values;
    const i64 *patches; /* (C, Pn) */
    i64 n_patches;
} Centres;

typedef struct { /* _kernel.Synthesis */
    double *s; /* (C, T) */
    i64 *last_copied; /* (C, L) */
    i64 *copied; /* (C, T) */
    i64 *previous; /* (C,) */
    double *target; /* (C,) */
    double *window; /* (C, N) */
} Synthesis;

typedef struct { /* what every lively step reads */
    Refs r;
    const double *blocked; /* (C, T) */
    i64 length;
    Terms terms;
    Index env;
    Centres centres;
    double band;
    int draw;
    Best b;
    Synthesis out;
    i64 *inside; /* (P,) a joint step's band */
} Lively;

/* band_interval: [*first, *last) */
static void band_interval(const double *values, i64 size, double target, double radius, i64 *first, i64 *last) {
    const i64 mid = searchsorted_left(values, size, target);
    i64 lo = 0, hi = mid;
    while (lo < hi) {
        const i64 m = (lo + hi) / 2;
        if (fabs(values[m] - target) <= radius)
            hi = m;
        else
            lo = m + 1;
    }
    *first = lo;
    lo = mid;
    hi = size;
    while (lo < hi) {
        const i64 m = (lo + hi) / 2;
        if (fabs(values[m] - target) <= radius)
            lo = m + 1;
        else
            hi = m;
    }
    *last = lo;
}

/* _count_guarded */
static i64 count_guarded(const Lively *lv, const i64 *listed, i64 n_listed, int banded, i64 c0, i64 c1, i64 t,
                         i64 since, i64 recent, double radius, i64 h) {
    const Synthesis *out = &lv->out;
    const i64 L = lv->r.L;
    i64 guarded = 0;
    const i64 n_candidates = banded ? n_listed : lv->centres.n_patches;
    if (n_candidates <= recent * (c1 - c0)) {
        for (i64 idx = 0; idx < n_candidates; idx++) {
            const i64 q = banded ? listed[idx] : lv->centres.patches[c0 * lv->centres.n_patches + idx];
            for (i64 c = c0; c < c1; c++) {
                if (out->last_copied[c * L + q + h] >= since) {
                    guarded += 1;
                    break;
                }
            }
        }
        return guarded;
    }
    for (i64 c = c0; c < c1; c++) {
        for (i64 u = t - recent; u < t; u++) {
            const i64 f = out->copied[c * lv->length + u];
            if (out->last_copied[c * L + f] != u)
                continue;
            int seen = 0;
            for (i64 before = c0; before < c; before++)
                if (out->last_copied[before * L + f] >= since)
                    seen = 1;
            int candidate = 1;
            for (i64 other = c0; other < c1; other++)
                if (fabs(lv->r.ref[other * L + f] - out->target[other]) > radius)
                    candidate = 0;
            if (candidate && !seen)
                guarded += 1;
        }
    }
    return guarded;
}

/* _step */
static void step(Lively *lv, i64 guard, bitgen_t *rng, i64 t, i64 c0, i64 c1) {
    const Refs *r = &lv->r;
    Synthesis *out = &lv->out;
    const i64 n = lv->terms.n;
    const i64 h = (n - 1) / 2;
    const i64 length = lv->length;
    const i64 n_starts = r->n_starts;
    const i64 k = lv->b.k;
    const i64 kind = t < h ? h - t : (t > length - 1 - h ? h + t - (length - 1 - h) : 0);
    for (i64 c = c0; c < c1; c++) {
        for (i64 j = 0; j < n; j++) {
            const i64 pos = t - h + j;
            if (j < h)
                out->window[c * n + j] = pos >= 0 ? out->s[c * length + pos] : 0.0;
            else
                out->window[c * n + j] = pos < length ? lv->blocked[c * length + pos] : 0.0;
        }
        out->target[c] = lv->blocked[c * length + t];
    }
    double radius = INFINITY;
    i64 n_candidates = lv->centres.n_patches;
    const i64 *listed = lv->centres.patches + c0 * lv->centres.n_patches;
    i64 n_listed = 0;
    int banded = 0;
    if (lv->band < INFINITY) {
        i64 first, last;
        band_interval(lv->centres.values + c0 * lv->centres.n_values, lv->centres.n_values, out->target[c0], lv->band,
                      &first, &last);
        const i64 *inside;
        i64 m;
        if (c1 - c0 == 1) {
            inside = lv->centres.patches + c0 * lv->centres.n_patches + first;
            m = last - first;
        } else {
            m = 0;
            for (i64 idx = first; idx < last; idx++) {
                const i64 q = lv->centres.patches[c0 * lv->centres.n_patches + idx];
                int keep = 1;
                for (i64 c = c0 + 1; c < c1; c++)
                    if (fabs(r->ref[c * r->L + q + h] - out->target[c]) > lv->band)
                        keep = 0;
                if (keep)
                    lv->inside[m++] = q;
            }
            inside = lv->inside;
        }
        if (m > 0) {
            listed = inside;
            n_listed = m;
            banded = 1;
            radius = lv->band;
            n_candidates = m;
        }
    }
    i64 since = NO_GUARD;
    if (guard > 0 && t > 0) {
        since = t - guard;
        const i64 recent = guard < t ? guard : t;
        if (n_candidates - recent * (c1 - c0) < k) {
            const i64 guarded = count_guarded(lv, listed, n_listed, banded, c0, c1, t, since, recent, radius, h);
            if (guarded == n_candidates)
                since = NO_GUARD;
            else
                n_candidates -= guarded;
        }
    }
    const Rule rule = {out->last_copied, since, h, out->target, radius};
    i64 seed_q = -1;
    const i64 prev_q = out->previous[c0];
    if (prev_q >= 0) {
        const i64 stop = prev_q + 1 + SEED_PROBES < n_starts ? prev_q + 1 + SEED_PROBES : n_starts;
        for (i64 q = prev_q + 1; q < stop; q++) {
            if (!r->valid[q])
                break;
            if (!excluded(r, q, &rule, c0, c1)) {
                seed_q = q;
                break;
            }
        }
        if (seed_q < 0 && !excluded(r, prev_q, &rule, c0, c1))
            seed_q = prev_q;
    }
    if (banded && n_listed * BAND_SHARE <= n_starts)
        search_listed(r, out->window, &lv->terms, kind, listed, n_listed, &rule, c0, c1, seed_q, &lv->b);
    else
        search(r, out->window, &lv->terms, kind, &lv->env, &rule, c0, c1, seed_q, &lv->b);
    const i64 q = lv->draw ? lv->b.best_i[integers(rng, k < n_candidates ? k : n_candidates)] : lv->b.best_i[0];
    const i64 f = q + h;
    for (i64 c = c0; c < c1; c++) {
        out->s[c * length + t] = r->ref[c * r->L + f];
        out->last_copied[c * r->L + f] = t;
        out->copied[c * length + t] = f;
        out->previous[c] = q;
    }
}

/* paper */
static void paper(const Refs *r, const double *blocked, i64 length, const Terms *terms, const Index *env,
                  const Rule *rule, const i64 *draws, const Best *b, double *s, double *window) {
    const i64 n = terms->n;
    const i64 h = (n - 1) / 2;
    const i64 n_starts = r->n_starts;
    for (i64 j = 0; j < n; j++)
        window[j] = blocked[j];
    search(r, window, terms, 0, env, rule, 0, 1, -1, b);
    i64 q = b->best_i[draws[0]];
    for (i64 j = 0; j < h + 1; j++)
        s[j] = r->ref[q + j];
    i64 at = 1;
    for (i64 t = h + 1; t < length - h; t++) {
        for (i64 j = 0; j < h; j++)
            window[j] = s[t - h + j];
        for (i64 j = h; j < n; j++)
            window[j] = blocked[t - h + j];
        const i64 seed_q = q + 1 < n_starts && r->valid[q + 1] ? q + 1 : q;
        search(r, window, terms, 1, env, rule, 0, 1, seed_q, b);
        q = b->best_i[draws[at]];
        at += 1;
        s[t] = r->ref[q + h];
    }
    const i64 f = length - h;
    for (i64 j = 0; j < h; j++)
        window[j] = s[f - h + j];
    for (i64 j = h; j < n; j++)
        window[j] = 0.0;
    const i64 seed_q = q + 1 < n_starts && r->valid[q + 1] ? q + 1 : -1;
    search(r, window, terms, 2, env, rule, 0, 1, seed_q, b);
    q = b->best_i[draws[at]];
    for (i64 j = 0; j < h; j++)
        s[f + j] = r->ref[q + h + j];
}

/* ------------------------------------------------------------------------------------
 * _index.py */

/* block_envelopes: values (C, L); lo, hi (C, window, n_blocks) */
static void block_envelopes(const double *values, i64 channels, i64 length, i64 n_starts, i64 window, i64 span,
                            double *lo, double *hi) {
    const i64 n_blocks = (n_starts + span - 1) / span;
#define ENV(a, c, j, m) (a)[((c) * window + (j)) * n_blocks + (m)]
    for (i64 c = 0; c < channels; c++) {
        const double *row = values + c * length;
        for (i64 m = 0; m < n_blocks; m++) {
            const i64 reach = window - 1 < length - 1 - m * span ? window - 1 : length - 1 - m * span;
            for (i64 rr = reach / span; rr >= 0; rr--) {
                const i64 a = (m + rr) * span;
                const i64 z = a + span < length ? a + span : length;
                double small = INFINITY, large = -INFINITY;
                for (i64 i = z - 1; i >= a; i--) {
                    const double v = row[i];
                    small = v < small ? v : small;
                    large = v > large ? v : large;
                    const i64 j = i - m * span;
                    if (j < window) {
                        ENV(lo, c, j, m) = small;
                        ENV(hi, c, j, m) = large;
                    }
                }
            }
            for (i64 rr = 0; rr < (window - 1) / span + 1; rr++) {
                const i64 a = (m + rr + 1) * span;
                double small = INFINITY, large = -INFINITY;
                for (i64 t = 0; t < span - 1; t++) {
                    const i64 j = rr * span + t + 1;
                    const i64 i = a + t;
                    if (j >= window)
                        break;
                    if (i < length) {
                        const double v = row[i];
                        small = v < small ? v : small;
                        large = v > large ? v : large;
                    }
                    /* min(lo, small), max(hi, large): the first unless the second is beyond it */
                    if (small < ENV(lo, c, j, m))
                        ENV(lo, c, j, m) = small;
                    if (large > ENV(hi, c, j, m))
                        ENV(hi, c, j, m) = large;
                }
            }
        }
    }
#undef ENV
}

/* part_sums: sums (C, 2, n_starts), zeroed */
static void part_sums(const double *ref, i64 channels, i64 length, i64 n_starts, const double *weights, i64 n,
                      i64 half, double *sums) {
    for (i64 c = 0; c < channels; c++) {
        for (i64 j = 0; j < n; j++) {
            const double w = weights[j];
            double *out = sums + (c * 2 + (j < half ? 0 : 1)) * n_starts;
            const double *row = ref + c * length + j;
            for (i64 q = 0; q < n_starts; q++)
                out[q] += w * row[q];
        }
    }
}

/* coarser_envelopes: lo, hi (C, N, n_fine); c_lo, c_hi (C, N, n_coarse) */
static void coarser_envelopes(const double *lo, const double *hi, i64 channels, i64 n, i64 n_fine, i64 per,
                              double *c_lo, double *c_hi) {
    const i64 n_coarse = (n_fine + per - 1) / per;
    for (i64 c = 0; c < channels; c++)
        for (i64 j = 0; j < n; j++)
            for (i64 m = 0; m < n_coarse; m++) {
                double small = INFINITY, large = -INFINITY;
                const i64 end = m * per + per < n_fine ? m * per + per : n_fine;
                for (i64 f = m * per; f < end; f++) {
                    const double l = lo[(c * n + j) * n_fine + f], u = hi[(c * n + j) * n_fine + f];
                    small = l < small ? l : small;
                    large = u > large ? u : large;
                }
                c_lo[(c * n + j) * n_coarse + m] = small;
                c_hi[(c * n + j) * n_coarse + m] = large;
            }
}

/* _keys */
static void sort_keys(const double *values, const i64 *among, i64 size, i64 shift, uint64_t *keys) {
    const uint64_t top = (uint64_t)1 << 63;
    for (i64 i = 0; i < size; i++) {
        const i64 p = among[i];
        uint64_t b = 0;
        if (values[p] != 0.0)
            memcpy(&b, values + p, sizeof b);
        b = (b & top) ? ~b : (b | top);
        keys[i] = ((b >> shift) << shift) | (uint64_t)p;
    }
}

/* _unpack */
static int unpack(const uint64_t *keys, i64 size, const double *values, const double *beside, i64 shift, i64 *order,
                  double *ordered, double *carried, i64 budget) {
    const uint64_t mask = ((uint64_t)1 << shift) - 1;
    for (i64 i = 0; i < size; i++) {
        const i64 p = (i64)(keys[i] & mask);
        order[i] = p;
        ordered[i] = values[p];
        carried[i] = beside[p];
    }
    for (i64 i = 1; i < size; i++) {
        const double v = ordered[i], c = carried[i];
        const i64 p = order[i];
        i64 m = i;
        while (m > 0 && ordered[m - 1] > v) {
            ordered[m] = ordered[m - 1];
            order[m] = order[m - 1];
            carried[m] = carried[m - 1];
            m -= 1;
            budget -= 1;
        }
        if (budget < 0)
            return 0;
        ordered[m] = v;
        order[m] = p;
        carried[m] = c;
    }
    return 1;
}

/* ====================================================================================
 * Python bindings: the arguments are the numba kernels' own, checked here. */

#define MAX_HELD 48

typedef struct {
    PyObject *held[MAX_HELD];
    int n;
} Held;

static void release(Held *held) {
    for (int i = 0; i < held->n; i++)
        Py_DECREF(held->held[i]);
    held->n = 0;
}

static int hold(Held *held, PyObject *o) {
    if (held->n == MAX_HELD) {
        Py_DECREF(o);
        PyErr_SetString(PyExc_RuntimeError, "_ckernel: too many arrays");
        return 0;
    }
    held->held[held->n++] = o;
    return 1;
}

/* A C-contiguous array of `type` and `ndim` dimensions (its shape in dims): read-only ones may be
 * converted (a copy, held), written ones must be exactly that already. NULL with an error set. */
static void *array(Held *held, PyObject *o, int type, int ndim, npy_intp *dims, int writable, const char *name) {
    PyArrayObject *a;
    if (writable) {
        if (!PyArray_Check(o) || PyArray_TYPE((PyArrayObject *)o) != type || !PyArray_IS_C_CONTIGUOUS((PyArrayObject *)o) ||
            !PyArray_ISWRITEABLE((PyArrayObject *)o) || !PyArray_ISALIGNED((PyArrayObject *)o)) {
            PyErr_Format(PyExc_TypeError, "_ckernel: %s must be a writable C-contiguous array of the kernel's dtype", name);
            return NULL;
        }
        a = (PyArrayObject *)o;
    } else {
        a = (PyArrayObject *)PyArray_FROM_OTF(o, type, NPY_ARRAY_IN_ARRAY);
        if (a == NULL || !hold(held, (PyObject *)a))
            return NULL;
    }
    if (PyArray_NDIM(a) != ndim) {
        PyErr_Format(PyExc_ValueError, "_ckernel: %s must have %d dimensions, not %d", name, ndim, PyArray_NDIM(a));
        return NULL;
    }
    for (int i = 0; i < ndim; i++)
        if (dims)
            dims[i] = PyArray_DIM(a, i);
    return PyArray_DATA(a);
}

static PyObject *field(PyObject *tuple, Py_ssize_t i, Py_ssize_t size, const char *name) {
    if (!PyTuple_Check(tuple) || PyTuple_GET_SIZE(tuple) != size) {
        PyErr_Format(PyExc_TypeError, "_ckernel: %s must be a tuple of %zd", name, size);
        return NULL;
    }
    return PyTuple_GET_ITEM(tuple, i);
}

static int as_i64(PyObject *o, i64 *out) {
    if (o == NULL)
        return 0;
    *out = PyLong_AsLongLong(o);
    return !(*out == -1 && PyErr_Occurred());
}

static int as_f64(PyObject *o, double *out) {
    if (o == NULL)
        return 0;
    *out = PyFloat_AsDouble(o);
    return !(*out == -1.0 && PyErr_Occurred());
}

#define GET(ptr, expr) \
    do {               \
        if (!((ptr) = (expr))) \
            goto fail; \
    } while (0)

static int parse_refs(Held *held, PyObject *ref, PyObject *valid, Refs *r, npy_intp *channels) {
    npy_intp d[2], v[1];
    if (!(r->ref = array(held, ref, NPY_FLOAT64, 2, d, 0, "ref")))
        return 0;
    if (!(r->valid = array(held, valid, NPY_BOOL, 1, v, 0, "valid")))
        return 0;
    r->L = d[1];
    r->n_starts = v[0];
    *channels = d[0];
    return 1;
}

static int parse_terms(Held *held, PyObject *o, Terms *t) {
    npy_intp d[2], hd[2];
    PyObject *f;
    if (!(f = field(o, 0, 5, "terms")) || !(t->weights = array(held, f, NPY_FLOAT64, 2, d, 0, "terms.weights")))
        return 0;
    t->n = d[1];
    if (!(t->rows = array(held, PyTuple_GET_ITEM(o, 1), NPY_INT64, 2, NULL, 0, "terms.rows")) ||
        !(t->order = array(held, PyTuple_GET_ITEM(o, 2), NPY_INT64, 2, NULL, 0, "terms.order")) ||
        !(t->head = array(held, PyTuple_GET_ITEM(o, 3), NPY_INT64, 2, hd, 0, "terms.head")) ||
        !(t->count = array(held, PyTuple_GET_ITEM(o, 4), NPY_INT64, 1, NULL, 0, "terms.count")))
        return 0;
    t->h_width = hd[1];
    return 1;
}

static int parse_index(Held *held, PyObject *o, Index *e) {
    npy_intp dc[3], df[3], ds[3], dp[3];
    PyObject *f;
    if (!(f = field(o, 0, 11, "env")) || !(e->lo_c = array(held, f, NPY_FLOAT64, 3, dc, 0, "env.lo_coarse")) ||
        !(e->hi_c = array(held, PyTuple_GET_ITEM(o, 1), NPY_FLOAT64, 3, NULL, 0, "env.hi_coarse")) ||
        !(e->lo_f = array(held, PyTuple_GET_ITEM(o, 2), NPY_FLOAT64, 3, df, 0, "env.lo_fine")) ||
        !(e->hi_f = array(held, PyTuple_GET_ITEM(o, 3), NPY_FLOAT64, 3, NULL, 0, "env.hi_fine")) ||
        !as_i64(PyTuple_GET_ITEM(o, 4), &e->span_c) || !as_i64(PyTuple_GET_ITEM(o, 5), &e->span_f) ||
        !as_i64(PyTuple_GET_ITEM(o, 6), &e->sums_kind) ||
        !(e->sums = array(held, PyTuple_GET_ITEM(o, 7), NPY_FLOAT64, 3, ds, 0, "env.sums")) ||
        !(e->by_sum = array(held, PyTuple_GET_ITEM(o, 8), NPY_INT64, 3, dp, 0, "env.by_sum")) ||
        !(e->sorted_sums = array(held, PyTuple_GET_ITEM(o, 9), NPY_FLOAT64, 4, NULL, 0, "env.sorted_sums")) ||
        !(e->sum_slack = array(held, PyTuple_GET_ITEM(o, 10), NPY_FLOAT64, 1, NULL, 0, "env.sum_slack")))
        return 0;
    e->n_coarse = dc[2];
    e->n_fine = df[2];
    e->n_rows = ds[0];
    e->n_sums = ds[2];
    e->n_patches = dp[2];
    return 1;
}

static int parse_best(Held *held, i64 k, PyObject *scratch, Best *b) {
    npy_intp d[2];
    if (!(b->scratch = array(held, scratch, NPY_FLOAT64, 2, d, 1, "scratch")))
        return 0;
    if (k < 1) {
        PyErr_SetString(PyExc_ValueError, "_ckernel: k must be >= 1");
        return 0;
    }
    b->scratch_w = d[1];
    b->k = k;
    b->best_d = malloc(sizeof(double) * k);
    b->best_i = malloc(sizeof(i64) * k);
    if (!b->best_d || !b->best_i) {
        free(b->best_d);
        free(b->best_i);
        PyErr_NoMemory();
        return 0;
    }
    return 1;
}

static void free_best(Best *b) {
    free(b->best_d);
    free(b->best_i);
}

/* The numpy Generator's bit generator (its capsule is held while the kernel runs). */
static bitgen_t *bit_generator(Held *held, PyObject *rng) {
    PyObject *bg = PyObject_GetAttrString(rng, "bit_generator");
    if (bg == NULL || !hold(held, bg))
        return NULL;
    PyObject *capsule = PyObject_GetAttrString(bg, "capsule");
    if (capsule == NULL || !hold(held, capsule))
        return NULL;
    return (bitgen_t *)PyCapsule_GetPointer(capsule, "BitGenerator");
}

/* paper(ref, valid, blocked, terms, env, rule, draws, k, scratch) -> s */
static PyObject *py_paper(PyObject *self, PyObject *args) {
    PyObject *o_ref, *o_valid, *o_blocked, *o_terms, *o_env, *o_rule, *o_draws, *o_scratch;
    long long k;
    Held held = {{0}, 0};
    Refs r;
    Terms terms;
    Index env;
    Rule rule;
    Best b = {0};
    npy_intp channels, d_blocked[1], d_draws[1];
    const double *blocked;
    const i64 *draws;
    PyObject *f;
    if (!PyArg_ParseTuple(args, "OOOOOOOLO", &o_ref, &o_valid, &o_blocked, &o_terms, &o_env, &o_rule, &o_draws, &k,
                          &o_scratch))
        return NULL;
    if (!parse_refs(&held, o_ref, o_valid, &r, &channels) || !parse_terms(&held, o_terms, &terms) ||
        !parse_index(&held, o_env, &env))
        goto fail;
    GET(blocked, array(&held, o_blocked, NPY_FLOAT64, 1, d_blocked, 0, "blocked"));
    GET(draws, array(&held, o_draws, NPY_INT64, 1, d_draws, 0, "draws"));
    GET(f, field(o_rule, 0, 5, "rule"));
    GET(rule.last_copied, array(&held, f, NPY_INT64, 2, NULL, 0, "rule.last_copied"));
    if (!as_i64(PyTuple_GET_ITEM(o_rule, 1), &rule.since) || !as_i64(PyTuple_GET_ITEM(o_rule, 2), &rule.centre) ||
        !as_f64(PyTuple_GET_ITEM(o_rule, 4), &rule.radius))
        goto fail;
    GET(rule.target, array(&held, PyTuple_GET_ITEM(o_rule, 3), NPY_FLOAT64, 1, NULL, 0, "rule.target"));
    if (channels != 1 || d_blocked[0] < terms.n || d_draws[0] < d_blocked[0] - terms.n + 2) {
        PyErr_SetString(PyExc_ValueError, "_ckernel.paper: one channel, a curve of at least a window, a draw a choice");
        goto fail;
    }
    if (!parse_best(&held, k, o_scratch, &b))
        goto fail;
    npy_intp dims[1] = {d_blocked[0]};
    PyObject *s = PyArray_SimpleNew(1, dims, NPY_FLOAT64);
    double *window = malloc(sizeof(double) * terms.n);
    if (s == NULL || window == NULL) {
        Py_XDECREF(s);
        free(window);
        PyErr_NoMemory();
        free_best(&b);
        goto fail;
    }
    Py_BEGIN_ALLOW_THREADS;
    paper(&r, blocked, d_blocked[0], &terms, &env, &rule, draws, &b, PyArray_DATA((PyArrayObject *)s), window);
    Py_END_ALLOW_THREADS;
    free(window);
    free_best(&b);
    release(&held);
    return s;
fail:
    release(&held);
    return NULL;
}

static int parse_lively(Held *held, PyObject *o_ref, PyObject *o_valid, PyObject *o_blocked, PyObject *o_terms,
                        PyObject *o_env, PyObject *o_centres, double band, i64 k, int draw, PyObject *o_scratch,
                        PyObject *o_out, Lively *lv, i64 *rows) {
    npy_intp channels, d_blocked[2], d_values[2], d_patches[2];
    PyObject *f;
    memset(lv, 0, sizeof *lv);
    if (!parse_refs(held, o_ref, o_valid, &lv->r, &channels) || !parse_terms(held, o_terms, &lv->terms) ||
        !parse_index(held, o_env, &lv->env))
        return 0;
    if (!(lv->blocked = array(held, o_blocked, NPY_FLOAT64, 2, d_blocked, 0, "blocked")))
        return 0;
    if (!(f = field(o_centres, 0, 2, "centres")) ||
        !(lv->centres.values = array(held, f, NPY_FLOAT64, 2, d_values, 0, "centres.values")) ||
        !(lv->centres.patches = array(held, PyTuple_GET_ITEM(o_centres, 1), NPY_INT64, 2, d_patches, 0, "centres.patches")))
        return 0;
    lv->centres.n_values = d_values[1];
    lv->centres.n_patches = d_patches[1];
    lv->length = d_blocked[1];
    lv->band = band;
    lv->draw = draw;
    if (!(f = field(o_out, 0, 6, "out")) || !(lv->out.s = array(held, f, NPY_FLOAT64, 2, NULL, 1, "out.s")) ||
        !(lv->out.last_copied = array(held, PyTuple_GET_ITEM(o_out, 1), NPY_INT64, 2, NULL, 1, "out.last_copied")) ||
        !(lv->out.copied = array(held, PyTuple_GET_ITEM(o_out, 2), NPY_INT64, 2, NULL, 1, "out.copied")) ||
        !(lv->out.previous = array(held, PyTuple_GET_ITEM(o_out, 3), NPY_INT64, 1, NULL, 1, "out.previous")) ||
        !(lv->out.target = array(held, PyTuple_GET_ITEM(o_out, 4), NPY_FLOAT64, 1, NULL, 1, "out.target")) ||
        !(lv->out.window = array(held, PyTuple_GET_ITEM(o_out, 5), NPY_FLOAT64, 2, NULL, 1, "out.window")))
        return 0;
    if (d_blocked[0] != channels || d_patches[0] != channels || (band < INFINITY && d_values[0] != channels)) {
        PyErr_SetString(PyExc_ValueError, "_ckernel: ref, blocked and centres must have a row a channel");
        return 0;
    }
    if (!parse_best(held, k, o_scratch, &lv->b))
        return 0;
    lv->inside = malloc(sizeof(i64) * (lv->centres.n_patches > 0 ? lv->centres.n_patches : 1));
    if (lv->inside == NULL) {
        free_best(&lv->b);
        PyErr_NoMemory();
        return 0;
    }
    *rows = channels;
    return 1;
}

/* lively(ref, valid, blocked, terms, env, centres, guards, band, k, rng, draw, scratch, out) and
 * twins(ref, valid, blocked, joint, terms, env, centres, guards, band, k, rng_a, rng_b, draw, scratch, out):
 * guards[t] is step t's tenure (one for both twins); a joint step of twins draws from rng_a only. */
static PyObject *run_lively(PyObject *args, int twins) {
    PyObject *o_ref, *o_valid, *o_blocked, *o_joint = NULL, *o_terms, *o_env, *o_centres, *o_guards, *o_rng_a,
        *o_rng_b = NULL, *o_scratch, *o_out;
    long long k;
    double band;
    int draw;
    Held held = {{0}, 0};
    Lively lv;
    i64 rows;
    npy_intp d_joint[1] = {0}, d_guards[1];
    const npy_bool *joint = NULL;
    const i64 *guards;
    bitgen_t *rng_a, *rng_b = NULL;
    const int parsed =
        twins ? PyArg_ParseTuple(args, "OOOOOOOOdLOOpOO", &o_ref, &o_valid, &o_blocked, &o_joint, &o_terms, &o_env,
                                 &o_centres, &o_guards, &band, &k, &o_rng_a, &o_rng_b, &draw, &o_scratch, &o_out)
              : PyArg_ParseTuple(args, "OOOOOOOdLOpOO", &o_ref, &o_valid, &o_blocked, &o_terms, &o_env, &o_centres,
                                 &o_guards, &band, &k, &o_rng_a, &draw, &o_scratch, &o_out);
    if (!parsed)
        return NULL;
    if (!(rng_a = bit_generator(&held, o_rng_a)) || (twins && !(rng_b = bit_generator(&held, o_rng_b))))
        goto fail;
    if (twins)
        GET(joint, array(&held, o_joint, NPY_BOOL, 1, d_joint, 0, "joint"));
    GET(guards, array(&held, o_guards, NPY_INT64, 1, d_guards, 0, "guards"));
    if (!parse_lively(&held, o_ref, o_valid, o_blocked, o_terms, o_env, o_centres, band, k, draw, o_scratch, o_out, &lv,
                      &rows))
        goto fail;
    if (d_guards[0] < lv.length || (twins && (rows != 2 || d_joint[0] < lv.length))) {
        free(lv.inside);
        free_best(&lv.b);
        PyErr_SetString(PyExc_ValueError, twins ? "_ckernel.twins: two rows, a joint flag and a guard tenure a step"
                                                : "_ckernel.lively: a guard tenure a step");
        goto fail;
    }
    Py_BEGIN_ALLOW_THREADS;
    for (i64 t = 0; t < lv.length; t++) {
        if (twins && !joint[t]) {
            step(&lv, guards[t], rng_a, t, 0, 1);
            step(&lv, guards[t], rng_b, t, 1, 2);
        } else {
            step(&lv, guards[t], rng_a, t, 0, twins ? 2 : 1);
        }
    }
    Py_END_ALLOW_THREADS;
    free(lv.inside);
    free_best(&lv.b);
    release(&held);
    Py_RETURN_NONE;
fail:
    release(&held);
    return NULL;
}

static PyObject *py_lively(PyObject *self, PyObject *args) {
    return run_lively(args, 0);
}

static PyObject *py_twins(PyObject *self, PyObject *args) {
    return run_lively(args, 1);
}

/* part_sums(ref, n_starts, weights, half) -> sums */
static PyObject *py_part_sums(PyObject *self, PyObject *args) {
    PyObject *o_ref, *o_weights;
    long long n_starts, half;
    Held held = {{0}, 0};
    npy_intp d[2], dw[1];
    const double *ref, *weights;
    if (!PyArg_ParseTuple(args, "OLOL", &o_ref, &n_starts, &o_weights, &half))
        return NULL;
    GET(ref, array(&held, o_ref, NPY_FLOAT64, 2, d, 0, "ref"));
    GET(weights, array(&held, o_weights, NPY_FLOAT64, 1, dw, 0, "weights"));
    if (n_starts < 0 || n_starts + dw[0] - 1 > d[1]) {
        PyErr_SetString(PyExc_ValueError, "_ckernel.part_sums: patches past the reference");
        goto fail;
    }
    npy_intp dims[3] = {d[0], 2, (npy_intp)n_starts};
    PyObject *sums = PyArray_ZEROS(3, dims, NPY_FLOAT64, 0);
    if (sums == NULL)
        goto fail;
    Py_BEGIN_ALLOW_THREADS;
    part_sums(ref, d[0], d[1], n_starts, weights, dw[0], half, PyArray_DATA((PyArrayObject *)sums));
    Py_END_ALLOW_THREADS;
    release(&held);
    return sums;
fail:
    release(&held);
    return NULL;
}

/* block_envelopes(values, n_starts, window, span) -> (lo, hi) */
static PyObject *py_block_envelopes(PyObject *self, PyObject *args) {
    PyObject *o_values;
    long long n_starts, window, span;
    Held held = {{0}, 0};
    npy_intp d[2];
    const double *values;
    if (!PyArg_ParseTuple(args, "OLLL", &o_values, &n_starts, &window, &span))
        return NULL;
    GET(values, array(&held, o_values, NPY_FLOAT64, 2, d, 0, "values"));
    if (span < 1 || window < 1 || n_starts < 0 || (n_starts > 0 && n_starts + window - 1 > d[1])) {
        PyErr_SetString(PyExc_ValueError, "_ckernel.block_envelopes: span, window >= 1, patches inside the values");
        goto fail;
    }
    npy_intp dims[3] = {d[0], (npy_intp)window, (npy_intp)((n_starts + span - 1) / span)};
    PyObject *lo = PyArray_SimpleNew(3, dims, NPY_FLOAT64), *hi = PyArray_SimpleNew(3, dims, NPY_FLOAT64);
    if (lo == NULL || hi == NULL) {
        Py_XDECREF(lo);
        Py_XDECREF(hi);
        goto fail;
    }
    Py_BEGIN_ALLOW_THREADS;
    block_envelopes(values, d[0], d[1], n_starts, window, span, PyArray_DATA((PyArrayObject *)lo),
                    PyArray_DATA((PyArrayObject *)hi));
    Py_END_ALLOW_THREADS;
    release(&held);
    return Py_BuildValue("(NN)", lo, hi);
fail:
    release(&held);
    return NULL;
}

/* coarser_envelopes(lo, hi, per) -> (c_lo, c_hi) */
static PyObject *py_coarser_envelopes(PyObject *self, PyObject *args) {
    PyObject *o_lo, *o_hi;
    long long per;
    Held held = {{0}, 0};
    npy_intp d[3], dh[3];
    const double *lo, *hi;
    if (!PyArg_ParseTuple(args, "OOL", &o_lo, &o_hi, &per))
        return NULL;
    GET(lo, array(&held, o_lo, NPY_FLOAT64, 3, d, 0, "lo"));
    GET(hi, array(&held, o_hi, NPY_FLOAT64, 3, dh, 0, "hi"));
    if (per < 1 || d[0] != dh[0] || d[1] != dh[1] || d[2] != dh[2]) {
        PyErr_SetString(PyExc_ValueError, "_ckernel.coarser_envelopes: per >= 1, lo and hi of one shape");
        goto fail;
    }
    npy_intp dims[3] = {d[0], d[1], (npy_intp)((d[2] + per - 1) / per)};
    PyObject *c_lo = PyArray_SimpleNew(3, dims, NPY_FLOAT64), *c_hi = PyArray_SimpleNew(3, dims, NPY_FLOAT64);
    if (c_lo == NULL || c_hi == NULL) {
        Py_XDECREF(c_lo);
        Py_XDECREF(c_hi);
        goto fail;
    }
    Py_BEGIN_ALLOW_THREADS;
    coarser_envelopes(lo, hi, d[0], d[1], d[2], per, PyArray_DATA((PyArrayObject *)c_lo), PyArray_DATA((PyArrayObject *)c_hi));
    Py_END_ALLOW_THREADS;
    release(&held);
    return Py_BuildValue("(NN)", c_lo, c_hi);
fail:
    release(&held);
    return NULL;
}

/* keys(values, among, shift) -> keys (uint64) */
static PyObject *py_keys(PyObject *self, PyObject *args) {
    PyObject *o_values, *o_among;
    long long shift;
    Held held = {{0}, 0};
    npy_intp dv[1], da[1];
    const double *values;
    const i64 *among;
    if (!PyArg_ParseTuple(args, "OOL", &o_values, &o_among, &shift))
        return NULL;
    GET(values, array(&held, o_values, NPY_FLOAT64, 1, dv, 0, "values"));
    GET(among, array(&held, o_among, NPY_INT64, 1, da, 0, "among"));
    if (shift < 1 || shift > 63) {
        PyErr_SetString(PyExc_ValueError, "_ckernel.keys: shift in 1 .. 63");
        goto fail;
    }
    for (npy_intp i = 0; i < da[0]; i++)
        if (among[i] < 0 || among[i] >= dv[0] || (among[i] >> shift) != 0) {
            PyErr_SetString(PyExc_ValueError, "_ckernel.keys: a position outside the values or the shift");
            goto fail;
        }
    PyObject *keys = PyArray_SimpleNew(1, da, NPY_UINT64);
    if (keys == NULL)
        goto fail;
    sort_keys(values, among, da[0], shift, PyArray_DATA((PyArrayObject *)keys));
    release(&held);
    return keys;
fail:
    release(&held);
    return NULL;
}

/* unpack(keys, values, beside, shift, order, ordered, carried, budget) -> bool */
static PyObject *py_unpack(PyObject *self, PyObject *args) {
    PyObject *o_keys, *o_values, *o_beside, *o_order, *o_ordered, *o_carried;
    long long shift, budget;
    Held held = {{0}, 0};
    npy_intp dk[1], dv[1], db[1], d1[1], d2[1], d3[1];
    const uint64_t *keys;
    const double *values, *beside;
    i64 *order;
    double *ordered, *carried;
    if (!PyArg_ParseTuple(args, "OOOLOOOL", &o_keys, &o_values, &o_beside, &shift, &o_order, &o_ordered, &o_carried,
                          &budget))
        return NULL;
    GET(keys, array(&held, o_keys, NPY_UINT64, 1, dk, 0, "keys"));
    GET(values, array(&held, o_values, NPY_FLOAT64, 1, dv, 0, "values"));
    GET(beside, array(&held, o_beside, NPY_FLOAT64, 1, db, 0, "beside"));
    GET(order, array(&held, o_order, NPY_INT64, 1, d1, 1, "order"));
    GET(ordered, array(&held, o_ordered, NPY_FLOAT64, 1, d2, 1, "ordered"));
    GET(carried, array(&held, o_carried, NPY_FLOAT64, 1, d3, 1, "carried"));
    if (shift < 1 || shift > 63 || d1[0] < dk[0] || d2[0] < dk[0] || d3[0] < dk[0] || db[0] != dv[0]) {
        PyErr_SetString(PyExc_ValueError, "_ckernel.unpack: shift in 1 .. 63, outputs as long as the keys");
        goto fail;
    }
    const uint64_t mask = ((uint64_t)1 << shift) - 1;
    for (npy_intp i = 0; i < dk[0]; i++)
        if ((keys[i] & mask) >= (uint64_t)dv[0]) {
            PyErr_SetString(PyExc_ValueError, "_ckernel.unpack: a key's position outside the values");
            goto fail;
        }
    int sorted = unpack(keys, dk[0], values, beside, shift, order, ordered, carried, budget);
    release(&held);
    return PyBool_FromLong(sorted);
fail:
    release(&held);
    return NULL;
}

/* integers(rng, high, count) -> count draws of rng.integers(0, high), one at a time (for the tests) */
static PyObject *py_integers(PyObject *self, PyObject *args) {
    PyObject *o_rng;
    long long high, count;
    Held held = {{0}, 0};
    bitgen_t *rng;
    if (!PyArg_ParseTuple(args, "OLL", &o_rng, &high, &count))
        return NULL;
    if (high < 1 || count < 0) {
        PyErr_SetString(PyExc_ValueError, "_ckernel.integers: high >= 1, count >= 0");
        return NULL;
    }
    if (!(rng = bit_generator(&held, o_rng))) {
        release(&held);
        return NULL;
    }
    npy_intp dims[1] = {(npy_intp)count};
    PyObject *out = PyArray_SimpleNew(1, dims, NPY_INT64);
    if (out != NULL) {
        i64 *values = PyArray_DATA((PyArrayObject *)out);
        for (i64 i = 0; i < count; i++)
            values[i] = integers(rng, high);
    }
    release(&held);
    return out;
}

static PyMethodDef methods[] = {
    {"integers", py_integers, METH_VARARGS, "Draws of rng.integers(0, high), as the kernels make them."},
    {"paper", py_paper, METH_VARARGS, "The paper's four steps over one channel (see _kernel.paper)."},
    {"lively", py_lively, METH_VARARGS, "Lively mode's steps over one channel (see _kernel.lively)."},
    {"twins", py_twins, METH_VARARGS, "Two coupled twins (see _kernel.twins)."},
    {"part_sums", py_part_sums, METH_VARARGS, "Each patch's part sums (see _index.part_sums)."},
    {"block_envelopes", py_block_envelopes, METH_VARARGS, "Block envelopes (see _index.block_envelopes)."},
    {"coarser_envelopes", py_coarser_envelopes, METH_VARARGS, "Coarser envelopes (see _index.coarser_envelopes)."},
    {"keys", py_keys, METH_VARARGS, "Sort keys of values (see _index._keys)."},
    {"unpack", py_unpack, METH_VARARGS, "The sorted keys' positions and values (see _index._unpack)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_ckernel", "The sampler's kernels, compiled ahead of time.", -1, methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__ckernel(void) {
    import_array();
    return PyModule_Create(&module);
}
