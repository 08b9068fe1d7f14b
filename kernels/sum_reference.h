// SPDX-License-Identifier: Apache-2.0
/* sum_reference.h — two per-texel methods for the law of a texel's sparkle sum X = Y₁ + … + Y_K
 * given K ≥ 1, K ~ Poisson(N), in units of the mean sparkle: Panjer's exact recursion and a Monte
 * Carlo of the per-pixel algorithm itself. They are references and the slow end of the
 * speed/accuracy chart (docs/accuracy.md), not bake methods: a bake amortises the exact law over
 * every texel in its shape table. Included after sparkle_model.h and flake_sim.h (Philox); the
 * same common C++/OpenCL subset. `scratch` is per texel, `lattice_max` reals. The exact law of one
 * sparkle (spk_sparkle_cdf) is here too: the bake's shape table (host FFT) is built from it. */

typedef struct {
    real diameter_mean;   /* the diameter law (normal truncated to d > 0) in units of √E[d²], */
    real diameter_spread; /* so that s = d² has mean 1                                       */
    real diameter_cut;    /* Φ(−mean/spread), the mass the truncation removes               */
    real cdf_log_min;     /* the table of G(t) = ∫_{−∞}^t F_s(e^τ) dτ at t = log_min + i·step  */
    real cdf_log_step;
    real cdf_log_origin;  /* t at table point cdf_origin_index, the point nearest t = 0: offsets */
                          /* from it keep float's resolution where most sparkles are           */
    real lattice_step_min;/* Panjer: the finest lattice step, mean sparkles                  */
    int cdf_count;        /* points of the G table                                          */
    int cdf_origin_index;
    int lattice_max;      /* scratch reals per texel: Panjer's lattice, Monte Carlo's samples  */
    int samples;          /* Monte Carlo: sums drawn per texel (at most lattice_max)           */
    unsigned int seed;
} SumReferenceSetup;

/* F_s(x) and 1 − F_s(x), s = d²/E[d²] for the truncated normal diameter,
 * F_s = (Φ((√x − μ)/σ) − Φ(−μ/σ)) / (1 − Φ(−μ/σ)); each from erfc directly, so neither cancels. */
SPK_FN real spk_size_cdf(const SumReferenceSetup* S, real x) {
    if (x <= RL(0.0)) return RL(0.0);
    if (S->diameter_spread <= RL(0.0)) return sqrt(x) >= S->diameter_mean ? RL(1.0) : RL(0.0);
    real z = (sqrt(x) - S->diameter_mean) / S->diameter_spread;
    real phi = RL(0.5) * erfc(-z * RL(0.7071067811865476));
    return fmax((phi - S->diameter_cut) / (RL(1.0) - S->diameter_cut), RL(0.0));
}
SPK_FN real spk_size_survival(const SumReferenceSetup* S, real x) {
    if (x <= RL(0.0)) return RL(1.0);
    if (S->diameter_spread <= RL(0.0)) return sqrt(x) >= S->diameter_mean ? RL(0.0) : RL(1.0);
    real z = (sqrt(x) - S->diameter_mean) / S->diameter_spread;
    return fmin(RL(0.5) * erfc(z * RL(0.7071067811865476)) / (RL(1.0) - S->diameter_cut), RL(1.0));
}

/* The table holds, at its points t_i, G(t) = ∫_{−∞}^t F_s(e^τ) dτ, then its complement
 * Ḡ(t) = ∫_t^∞ (1 − F_s(e^τ)) dτ, then F_s(e^t) and 1 − F_s(e^t) (4 × cdf_count reals); G and Ḡ
 * are cubic Hermite interpolants with those exact derivatives, G' = F_s(e^t), Ḡ' = −(1 − F_s(e^t)).
 * Beyond the table F_s is 0 below and 1 above, so G = 0, Ḡ = Ḡ_0 + (t_0 − t) below and
 * G = G_top + (t − t_top), Ḡ = 0 above. */
SPK_FN real spk_size_integral(const SumReferenceSetup* S, SPK_GLOBAL const real* table, real t, int upper) {
    int n = S->cdf_count, last = n - 1;
    SPK_GLOBAL const real* G = upper ? table + n : table;
    SPK_GLOBAL const real* D = upper ? table + 3 * n : table + 2 * n;
    real h = S->cdf_log_step, sign = upper ? RL(-1.0) : RL(1.0);
    real offset = (t - S->cdf_log_origin) / h, whole = floor(offset); /* x = origin index + offset */
    real x = (real)S->cdf_origin_index + offset;
    if (x <= RL(0.0)) return upper ? G[0] - x * h : RL(0.0);
    if (x >= (real)last) return upper ? RL(0.0) : G[last] + (x - (real)last) * h;
    int i = S->cdf_origin_index + (int)whole;
    real u = offset - whole, d0 = sign * D[i] * h, d1 = sign * D[i + 1] * h;
    real u2 = u * u, u3 = u2 * u;
    return (RL(2.0) * u3 - RL(3.0) * u2 + RL(1.0)) * G[i] + (u3 - RL(2.0) * u2 + u) * d0 +
           (RL(-2.0) * u3 + RL(3.0) * u2) * G[i + 1] + (u3 - u2) * d1;
}

/* The law of one sparkle Y = s·g in mean sparkles, exactly (no atoms): g = e^{−w}/m with
 * w = zκ ~ U[0, Hκ] and m = (1 − e^{−Hκ})/Hκ, so with t = ln(y m)
 *     F_Y(y) = (1/Hκ) ∫_0^{Hκ} F_s(y m e^w) dw = [G(t + Hκ) − G(t)] / Hκ,
 *     1 − F_Y(y) = [Ḡ(t) − Ḡ(t + Hκ)] / Hκ   (`upper`: the survival, accurate in the upper tail);
 * below Hκ = 0.5, where those differences would cancel, 8-point Gauss–Legendre on the integral.
 * The lattice FFT of the bake's shape table (host) and Panjer's recursion (here) both take the
 * masses of lattice cells from it; the Monte Carlo draws d and z instead. */
SPK_FN real spk_sparkle_cdf(const SumReferenceSetup* S, SPK_GLOBAL const real* table, real y, real depth,
                            int upper) {
    if (y <= RL(0.0)) return upper ? RL(1.0) : RL(0.0);
    real m = spk_depth_mean(depth), value;
    if (depth >= RL(0.5)) {
        real t = log(y * m);
        real a = spk_size_integral(S, table, t, upper), b = spk_size_integral(S, table, t + depth, upper);
        value = (upper ? a - b : b - a) / depth;
    } else {
        const real node[4] = {RL(0.1834346424956498), RL(0.5255324099163290), RL(0.7966664774136267),
                              RL(0.9602898564975363)};
        const real weight[4] = {RL(0.3626837833783620), RL(0.3137066458778873), RL(0.2223810344533745),
                                RL(0.1012285362903763)};
        real sum = RL(0.0);
        int i;
        for (i = 0; i < 4; ++i) {
            real ea = y * m * exp(RL(0.5) * depth * (RL(1.0) - node[i]));
            real eb = y * m * exp(RL(0.5) * depth * (RL(1.0) + node[i]));
            sum += weight[i] * (upper ? spk_size_survival(S, ea) + spk_size_survival(S, eb)
                                      : spk_size_cdf(S, ea) + spk_size_cdf(S, eb));
        }
        value = RL(0.5) * sum;
    }
    return fmin(fmax(value, RL(0.0)), RL(1.0));
}

/* One sparkle's masses f_k at the lattice points k·h, k = 0 … cells − 1, keeping its mean: the
 * law's masses on a sub-lattice of step h/sub (sub = ⌈h / 0.01⌉, sub-cells of at most 0.01 mean
 * sparkles, [ih_s − h_s/2, ih_s + h_s/2), the first from 0) each split linearly between the two
 * lattice points around it. Rounding to the nearest point instead biases the mean by O(h) where
 * Y's density is ~1/y near 0 (an optical depth of a few), which at N = 1e5 (h ≈ 0.3) put 2 %
 * errors into the spread of the compound law. Each sub-cell edge is evaluated once: masses are
 * differences of the CDF while it is at most ½, of the survival above, so float keeps the tails. */
SPK_FN void spk_sparkle_lattice(const SumReferenceSetup* S, SPK_GLOBAL const real* table, real h, real depth,
                                int cells, SPK_GLOBAL real* f) {
    int k, i, sub = (int)ceil(h / RL(0.01)), upper = 0;
    if (sub < 1) sub = 1;
    real hs = h / (real)sub, below = RL(0.0), above = RL(1.0);
    for (k = 0; k < cells; ++k) f[k] = RL(0.0);
    for (i = 0; i <= (cells - 1) * sub; ++i) {
        real edge = ((real)i + RL(0.5)) * hs, m;
        if (!upper) {
            real cdf = spk_sparkle_cdf(S, table, edge, depth, 0);
            if (cdf <= RL(0.5)) {
                m = fmax(cdf - below, RL(0.0));
                below = cdf;
            } else {
                upper = 1;
                above = RL(1.0) - below;
            }
        }
        if (upper) {
            real survival = spk_sparkle_cdf(S, table, edge, depth, 1);
            m = fmax(above - survival, RL(0.0));
            above = survival;
        }
        int j = i / sub, r = i - j * sub;
        real frac = (real)r / (real)sub;
        f[j] += m * (RL(1.0) - frac);
        if (r > 0) f[j + 1] += m * frac;
    }
}

/* Y's largest value that matters: F_Y = 1 beyond s_top / m, s_top the top of the G table. */
SPK_FN real spk_sparkle_max(const SumReferenceSetup* S, real depth) {
    return exp(S->cdf_log_min + (real)(S->cdf_count - 1) * S->cdf_log_step) / spk_depth_mean(depth);
}

/* Quantiles of a law given as masses w_k at lattice points k·h, k = 0 … size−1, each spread
 * uniformly over [kh − h/2, kh + h/2] (the FFT method's convention, shape_table.cpp): the
 * piecewise-linear CDF inverted at the stored levels, clamped at 0. Levels above ½ are found from
 * the top down, summing the upper tail, so that float resolves them as well as the lower ones. */
SPK_FN void spk_lattice_quantiles(SPK_GLOBAL const real* w, int size, real h, real* q) {
    int i, j, k = 0;
    real total = RL(0.0), below = RL(0.0), above = RL(0.0);
    for (i = 0; i < size; ++i) total += w[i];
    for (i = 0; i < SPK_QUANTILES && spk_quantile_level(i) <= RL(0.5); ++i) {
        real target = spk_quantile_level(i) * total;
        while (k < size - 1 && below + w[k] < target) below += w[k++];
        real frac = w[k] > RL(0.0) ? (target - below) / w[k] : RL(0.5);
        q[i] = fmax(((real)k - RL(0.5) + fmin(fmax(frac, RL(0.0)), RL(1.0))) * h, RL(0.0));
    }
    k = size - 1;
    for (j = SPK_QUANTILES - 1; j >= i; --j) {
        real target = (RL(1.0) - spk_quantile_level(j)) * total;
        while (k > 0 && above + w[k] < target) above += w[k--];
        real frac = w[k] > RL(0.0) ? (target - above) / w[k] : RL(0.5);
        q[j] = fmax(((real)k + RL(0.5) - fmin(fmax(frac, RL(0.0)), RL(1.0))) * h, RL(0.0));
    }
}

/* Panjer (1981): with f_j one sparkle's mass at lattice point j (spk_sparkle_lattice), the
 * compound Poisson probabilities obey
 *     p_0 = e^{−N(1 − f_0)},    p_k = (N/k) Σ_{j=1}^{min(k,J)} j f_j p_{k−j},
 * exact but for rounding; cost O(L·J) for L lattice points and sparkles of at most J points, so
 * O(N) and worse as N grows, and p_0 underflows for N(1 − f_0) > ~87 in float. The recursion is
 * linear, so it starts from p_0 = 1 and rescales what it has stored by 2^−80 whenever a value
 * passes 2^80. Of p_0 the share e^{−N f_0} is K = 0, removed at the end. The lattice spans
 * [0, N + 12σ + 1.5·y_max] with a step of at least lattice_step_min; f_j goes into the tail of
 * the scratch (J + 1 reals), the lattice into its head. */
SPK_FN void spk_sum_panjer(const SparkleParams* P, const SumReferenceSetup* S, SPK_GLOBAL const real* G,
                           real count, real depth, SPK_GLOBAL real* scratch, real* q) {
    int j, k;
    real y_max = spk_sparkle_max(S, depth);
    real sigma = sqrt(count * spk_sparkle_moment(P, 2, depth));
    real width = count + RL(12.0) * sigma + RL(1.5) * y_max;
    /* L + J + 1 <= lattice_max with J = y_max / h + 2. */
    real h = fmax(S->lattice_step_min, (width + y_max) / (real)(S->lattice_max - 8));
    int J = (int)(y_max / h) + 2;
    int L = (int)(width / h) + 2;
    if (L + J + 1 > S->lattice_max) L = S->lattice_max - J - 1;
    SPK_GLOBAL real* p = scratch;
    SPK_GLOBAL real* f = scratch + L;
    spk_sparkle_lattice(S, G, h, depth, J + 1, f);
    if (count <= RL(0.0)) { /* N → 0: X | K ≥ 1 is one sparkle */
        for (k = 0; k < L; ++k) p[k] = k <= J ? f[k] : RL(0.0);
        spk_lattice_quantiles(p, L, h, q);
        spk_scale_to_conditional_mean(count, q);
        return;
    }
    p[0] = RL(1.0);
    for (k = 1; k < L; ++k) {
        real sum = RL(0.0);
        int top = k < J ? k : J;
        for (j = 1; j <= top; ++j) sum += (real)j * f[j] * p[k - j];
        p[k] = count * sum / (real)k;
        if (p[k] > RL(1.2089258196146292e24)) /* 2^80 */
            for (j = 0; j <= k; ++j) p[j] *= RL(8.271806125530277e-25);
    }
    p[0] *= -expm1(-count * f[0]);
    spk_lattice_quantiles(p, L, h, q);
    spk_scale_to_conditional_mean(count, q);
}

/* A uniform in (0, 1) from 24 bits. */
SPK_FN real spk_uniform24(unsigned int bits) {
    return ((real)(bits >> 8) + RL(0.5)) * RL(5.9604644775390625e-8);
}

/* Heap sort of x[0 … n−1], ascending, in place (no recursion, no extra memory). */
SPK_FN void spk_sift_down(SPK_GLOBAL real* x, int root, int n) {
    int child;
    while ((child = 2 * root + 1) < n) {
        if (child + 1 < n && x[child] < x[child + 1]) ++child;
        if (x[root] >= x[child]) return;
        real t = x[root];
        x[root] = x[child];
        x[child] = t;
        root = child;
    }
}
SPK_FN void spk_heap_sort(SPK_GLOBAL real* x, int n) {
    int i;
    for (i = n / 2 - 1; i >= 0; --i) spk_sift_down(x, i, n);
    for (i = n - 1; i > 0; --i) {
        real t = x[0];
        x[0] = x[i];
        x[i] = t;
        spk_sift_down(x, 0, i);
    }
}

/* The per-pixel algorithm of the paper, `samples` times: the count K given K ≥ 1 as the arrivals
 * of a rate-N Poisson process on [0, 1] (the first conditioned to arrive, t₁ = −ln(1 − u(1 −
 * e^{−N}))/N; K = 1 at N = 0), each sparkle a diameter from the truncated normal (Box–Muller, d ≤ 0 redrawn) and
 * a depth z ~ U[0, H], Y = d² e^{−zκ}/<e^{−zκ}>. O(samples·N); the quantiles are those of the
 * sorted sums (linear between order statistics), so their error is ~ √(u(1 − u)/samples) / f(q). */
SPK_FN void spk_sum_monte_carlo(const SumReferenceSetup* S, real count, real depth, unsigned int texel,
                                SPK_GLOBAL real* scratch, real* q) {
    int n = S->samples < S->lattice_max ? S->samples : S->lattice_max, i, s;
    unsigned int key[2], ctr[4], r[4];
    key[0] = S->seed;
    key[1] = 0x53554d53u; /* "SUMS" */
    real depth_norm = RL(1.0) / spk_depth_mean(depth);
    real first_mass = -expm1(-count);
    for (s = 0; s < n; ++s) {
        real sum = RL(0.0), t = RL(0.0);
        unsigned int draw = 0;
        for (;;) {
            ctr[0] = texel; ctr[1] = (unsigned int)s; ctr[2] = draw++; ctr[3] = 0x4d43u;
            spk_philox(ctr, key, r);
            real u = spk_uniform24(r[0]);
            if (draw == 1) t = count > RL(0.0) ? -log1p(-u * first_mass) / count : RL(0.0);
            else t += -log(u) / count; /* N = 0: K = 1, the limit of K | K ≥ 1 */
            if (t > RL(1.0) && draw > 1) break;
            real d = S->diameter_mean + S->diameter_spread * sqrt(RL(-2.0) * log(spk_uniform24(r[1]))) *
                                            cos(RL(6.283185307179586) * spk_uniform24(r[2]));
            unsigned int retry = 0;
            while (d <= RL(0.0)) {
                ctr[3] = 0x52450000u + ++retry;
                spk_philox(ctr, key, r);
                d = S->diameter_mean + S->diameter_spread * sqrt(RL(-2.0) * log(spk_uniform24(r[1]))) *
                                           cos(RL(6.283185307179586) * spk_uniform24(r[2]));
            }
            sum += d * d * exp(-depth * spk_uniform24(r[3])) * depth_norm;
        }
        scratch[s] = sum;
    }
    spk_heap_sort(scratch, n);
    for (i = 0; i < SPK_QUANTILES; ++i) {
        real pos = spk_quantile_level(i) * (real)n - RL(0.5);
        pos = fmin(fmax(pos, RL(0.0)), (real)(n - 1));
        int lo = (int)floor(pos);
        int hi = lo + 1 < n ? lo + 1 : lo;
        q[i] = scratch[lo] + (scratch[hi] - scratch[lo]) * (pos - (real)lo);
    }
    spk_scale_to_conditional_mean(count, q);
}

/* Any of the five laws at one (N, Hκ) point; SPK_SUM_* selects. */
SPK_FN void spk_sum_by_method(const SparkleParams* P, const SumReferenceSetup* S, int method,
                              SPK_GLOBAL const float* shape, SPK_GLOBAL const real* cdf_integral,
                              real count, real depth, unsigned int texel, SPK_GLOBAL real* scratch,
                              real* q) {
    if (method == SPK_SUM_GAUSSIAN) spk_sum_gaussian(P, count, depth, q);
    else if (method == SPK_SUM_CORNISH_FISHER) spk_sum_cornish_fisher(P, count, depth, q);
    else if (method == SPK_SUM_PANJER) spk_sum_panjer(P, S, cdf_integral, count, depth, scratch, q);
    else if (method == SPK_SUM_MONTE_CARLO) spk_sum_monte_carlo(S, count, depth, texel, scratch, q);
    else spk_sum_exact_table(P, shape, count, depth, q);
}
