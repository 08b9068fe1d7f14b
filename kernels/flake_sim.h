// SPDX-License-Identifier: Apache-2.0
/* flake_sim.h — the ground truth: a paint patch of explicit flakes evaluated with exact geometry,
 * none of the model's approximations (no small-source formula, no half-vector Jacobian, and by
 * default no assumption about occlusion). Included after sparkle_model.h; the same common
 * C++/OpenCL subset.
 *
 * Flakes are a Poisson process of D·H flakes per mm², each with its own normal (the tilt law),
 * diameter (truncated normal) and depth (uniform on [0, H]). Only flakes whose normal lies in a
 * cone around the internal half vector can reflect any point of the source into the eye, and a
 * Poisson process thinned to a region is again Poisson: so each texel draws K ~ Poisson(D·H·Σ·P_cone)
 * flakes, normals from the tilt law restricted to the cone (uniform in the cone by solid angle,
 * accepted with p(m)/p_max), which is exact, not an approximation. For each flake: the eye ray
 * refracted into the resin (Snell), mirrored exactly about the flake normal, refracted out (total
 * internal reflection kills it), and a sparkle if it leaves within the source disk. Its luminance
 * per unit irradiance: T(θ_out) r(α) T(θ_v) · F · cos α / (Σ cos θ_v') / ∫_disk cos θ dω, where F is
 * the flake's visible flux (per unit of the unoccluded flux per area), by the setup's `occlusion`:
 *   SPK_SIM_ANALYTIC:    F = S e^{−zκ}, the model's own reading (§4), κ = D<S>(ε_l + ε_v);
 *   SPK_SIM_SHARED:      F = S · mean over points of the flake of the transmittance of the
 *                              exact rays toward the source and the eye through ONE field of
 *                              explicit occluders (spk_candidate_transmittance), the default;
 *   SPK_SIM_INDEPENDENT: the same with two independent fields, one per ray (the limit in
 *                              which §4's product of two exponentials is the right reading).
 * Random numbers: Philox4x32-10 keyed by the seed, counter (texel, flake, draw, stream): independent
 * of how texels are split between devices or threads. The candidate flakes use the same counters
 * in every mode, so the modes can be compared flake by flake. */

#ifndef SPARKLE_FLAKE_SIM_COMMON
#define SPARKLE_FLAKE_SIM_COMMON
#ifdef __OPENCL_VERSION__
#define SPK_MULHI(a, b) mul_hi((a), (b))
#else
#define SPK_MULHI(a, b) ((unsigned int)(((unsigned long long)(a) * (unsigned long long)(b)) >> 32))
#endif
#define SPK_SIM_MAX_FLAKES 4096
#define SPK_SIM_MAX_OCCLUDERS 256 /* occluders kept per flake (those that can touch a ray) */
/* Outputs per texel. */
#define SPK_SIM_LUMINANCE 0   /* R, G, B luminance sums per unit irradiance */
#define SPK_SIM_SPARKLES 3    /* aligned flakes that send the eye ray into the source */
#define SPK_SIM_HIT_ANGLE 4   /* largest angle of such a flake's normal from the cone axis / cone angle */
#define SPK_SIM_VISIBLE 5     /* of those, the ones with green flux > 0 (not fully hidden) */
#define SPK_SIM_TRANSMITTED 6 /* sum over the sparkles of the green visible fraction F / S */
#define SPK_SIM_TRUNCATED 7   /* flakes whose occluder field was cut short (SPK_SIM_MAX_OCCLUDERS, a draw
                                 budget): must stay 0 */
#define SPK_SIM_OUTPUTS 8
#define SPK_SIM_ANALYTIC 0
#define SPK_SIM_SHARED 1
#define SPK_SIM_INDEPENDENT 2
/* Philox streams (the counter's last word): the candidate flakes, an occluder field's count and
 * its occluders (field k adds 16·k), the points on a candidate. */
#define SPK_STREAM_FLAKES 0x5EEDu
#define SPK_STREAM_FIELD_COUNT 0x0CC10000u
#define SPK_STREAM_FIELD_OCCLUDERS 0x0CC10001u
#define SPK_STREAM_POINTS 0x0CC1F000u
#endif

/* Philox4x32-10 (Salmon et al. 2011): ten rounds of the 4×32 bijection, Weyl-bumped key. */
SPK_FN void spk_philox(const unsigned int* counter, const unsigned int* key, unsigned int* out) {
    unsigned int c0 = counter[0], c1 = counter[1], c2 = counter[2], c3 = counter[3];
    unsigned int k0 = key[0], k1 = key[1];
    int round;
    for (round = 0; round < 10; ++round) {
        unsigned int hi0 = SPK_MULHI(0xD2511F53u, c0), lo0 = 0xD2511F53u * c0;
        unsigned int hi1 = SPK_MULHI(0xCD9E8D57u, c2), lo1 = 0xCD9E8D57u * c2;
        c0 = hi1 ^ c1 ^ k0;
        c1 = lo1;
        c2 = hi0 ^ c3 ^ k1;
        c3 = lo0;
        k0 += 0x9E3779B9u;
        k1 += 0xBB67AE85u;
    }
    out[0] = c0;
    out[1] = c1;
    out[2] = c2;
    out[3] = c3;
}

typedef struct {
    real l[3], v[3];             /* air unit vectors to the source centre and to the eye */
    real cone_axis[3];           /* internal half vector h' of the source centre */
    real cone_versine;           /* 1 − cos c, c the cone's half-angle (not cos c: float cancels) */
    real source_chord2;          /* 4 sin²(ρ/2): squared chord of the source disk's angular radius ρ */
    real cone_flakes;            /* D·H·Σ·P(cone): mean flakes per texel with a normal in the cone */
    real cone_density_max;       /* max of p(m) over the cone */
    real irradiance_per_radiance;/* ∫_disk cos θ dω = π sin²ρ cos θ_l */
    real footprint;              /* Σ, mm² */
    real diameter_mean, diameter_spread; /* mm */
    /* The occluder field (defaults: the paint itself; tests override it, FlakeSimOptions): centres
     * uniform in depth on [occluder_top, occluder_bottom] (mm; equal: one plane), occluders_per_area
     * of them per mm² of paint; diameters from the paint's law truncated to (0, occluder_diameter_max]
     * (the mean + 6 spreads: the mass cut off above is Φ(−6) = 1.0e−9); normals from the tilt law
     * of spread occluder_tilt_sigma (rad; 0: horizontal) over the whole hemisphere. */
    real occluders_per_area;
    real occluder_top, occluder_bottom;
    real occluder_diameter_max;
    real occluder_tilt_sigma;
    real occluder_tilt_cut;      /* 1 − exp(−(π/2)²/2σ²): the Rayleigh mass on [0, π/2] */
    real clear_coat;             /* mm of clear resin above the flake layer, in which the parts of
                                  * tilted flakes that stick out of the layer still block (0: the
                                  * layer's top is the resin surface, and they do not) */
    real occluder_reach_tan;     /* 0: each candidate's field is drawn as far as its own two rays
                                  * reach; > 0: as far as any ray up to this tangent of its angle
                                  * from the normal reaches (tan asin(1/n) holds every refracted
                                  * ray), so that a flake's occluders do not depend on the rays: a
                                  * fixed paint seen from anywhere (host/truth) */
    unsigned int seed;
    int occlusion;               /* SPK_SIM_* */
    int disc_points;             /* points per candidate flake (shared and independent modes) */
    int pad_;
} FlakeSimSetup;

/* Four uniforms in (0, 1) from one Philox block: 24 bits each, the same in float and double. */
SPK_FN void spk_uniforms_stream(const FlakeSimSetup* S, unsigned int texel, unsigned int flake, unsigned int draw,
                                unsigned int stream, real* u) {
    unsigned int ctr[4], key[2], out[4];
    int i;
    ctr[0] = texel;
    ctr[1] = flake;
    ctr[2] = draw;
    ctr[3] = stream;
    key[0] = S->seed;
    key[1] = 0x51A4C1E5u;
    spk_philox(ctr, key, out);
    for (i = 0; i < 4; ++i) u[i] = ((real)(out[i] >> 8) + RL(0.5)) * RL(5.9604644775390625e-8);
}
SPK_FN void spk_uniforms(const FlakeSimSetup* S, unsigned int texel, unsigned int flake, unsigned int draw,
                         real* u) {
    spk_uniforms_stream(S, texel, flake, draw, SPK_STREAM_FLAKES, u);
}

/* Poisson(mean) as a sum of Poisson variables of mean <= 16, each by inversion of its CDF, so that
 * e^{−mean} never underflows (float included); one Philox block (texel, flake, part, stream) per
 * part. At most `cap`; *truncated is raised when the cap or the 2^16 parts stop it early. */
SPK_FN int spk_poisson(const FlakeSimSetup* S, unsigned int texel, unsigned int flake, unsigned int stream,
                       real mean_total, int cap, int* truncated) {
    real u[4];
    int k = 0;
    real remaining = mean_total;
    unsigned int part = 0;
    while (remaining > RL(0.0) && k < cap && part < 65536u) {
        real mean = fmin(remaining, RL(16.0));
        remaining -= mean;
        spk_uniforms_stream(S, texel, flake, part++, stream, u);
        real term = exp(-mean), cdf = term;
        int j = 0;
        while (u[0] > cdf && k < cap) {
            ++j;
            ++k;
            term *= mean / (real)j;
            cdf += term;
            if (term == RL(0.0)) break;
        }
    }
    if (remaining > RL(0.0) || k >= cap) *truncated += 1;
    return k;
}

/* One occluder: a disc with centre o = (x, y, height; height = −depth), unit normal n, radius² b²;
 * n·o, and for each ray k whose swept volume it can reach (bit k of mask) n·w_k and, for a lossless
 * interference flake, its transmittance 1 − R_film(|n·w_k|) per channel (transmit[3k + c]). */
typedef struct {
    real o[3], n[3];
    real radius2, no;
    real nw[2];
    real transmit[6];
    int mask, pad_;
} SpkOccluder;

/* The occluders of one candidate flake (centre C = centre[0..2] as (x, y, height), radius a, its
 * deepest point at depth `reach`) that can touch the upward unit rays w[0..2] (k = 0, to the source)
 * and w[3..5] (k = 1, to the eye) for the rays in `rays` (bit k); appended to occ[count..], returns
 * the new count. Field `field` is an independent realisation (its own Philox streams).
 *
 * By Slivnyak's theorem the other flakes, given one at C, are the same Poisson process: centres
 * occluders_per_area per mm² of paint, uniform in depth on the slab [top, bottom], independent
 * diameters and normals. Which can matter: a ray from a point q of the candidate (|q − C| <= a,
 * depth(q) <= reach) meets the resin surface after a length depth(q)/w_z <= L = reach/w_z, and an
 * occluder of radius b centred at o touches it only if o + u = q + t w for some |u| <= b,
 * 0 < t <= L, i.e. only if o lies within a + b of the segment {C + t w : 0 <= t <= L} (the cull).
 * All such centres lie within a + b_max + L·|w_xy| of C horizontally (b_max = occluder_diameter_max/2)
 * and no deeper than reach + b_max: the field is drawn exactly (Poisson restricted to a region is
 * Poisson) in that cylinder, and kept where the cull passes.
 * Per occluder j, Philox blocks (texel, flake, 32j + b, stream): b = 0 the position (radius R√u,
 * uniform angle), depth and azimuth of the normal; b = 1..15 the diameter (Box–Muller, both normals
 * of a block tried, rejected outside (0, d_max]); b = 16..31 the tilt: β from the density
 * ∝ exp(−β²/2σ²) sin β on [0, π/2], proposed from the Rayleigh law truncated to [0, π/2] by
 * inversion (density ∝ β exp(−β²/2σ²)) and accepted with sin β / β >= 2/π, which is exact. Marks
 * are drawn only as far as the cull needs them (fixed counters: skipping draws shifts nothing). */
SPK_FN int spk_occluder_field(const SparkleParams* P, const FlakeSimSetup* S, unsigned int texel,
                              unsigned int flake, int field, const real* centre, real radius, real reach,
                              const real* w, int rays, SpkOccluder* occ, int count, int* truncated) {
    real u[4], len[2];
    real b_max = RL(0.5) * S->occluder_diameter_max;
    real spread = RL(0.0);
    int k;
    for (k = 0; k < 2; ++k) {
        len[k] = (reach + S->clear_coat) / w[3 * k + 2];
        if (rays & (1 << k))
            spread = fmax(spread, len[k] * sqrt(w[3 * k] * w[3 * k] + w[3 * k + 1] * w[3 * k + 1]));
    }
    if (S->occluder_reach_tan > RL(0.0)) spread = fmax(spread, (reach + S->clear_coat) * S->occluder_reach_tan);
    real region = radius + b_max + spread;
    real top = S->occluder_top, bottom = fmin(S->occluder_bottom, reach + b_max);
    if (bottom < top) return count;
    real slab = S->occluder_bottom - S->occluder_top;
    real fraction = slab > RL(0.0) ? (bottom - top) / slab : RL(1.0);
    real mean = S->occluders_per_area * fraction * RL(3.141592653589793) * region * region;
    unsigned int stream_count = SPK_STREAM_FIELD_COUNT + 16u * (unsigned int)field;
    unsigned int stream = SPK_STREAM_FIELD_OCCLUDERS + 16u * (unsigned int)field;
    int total = spk_poisson(S, texel, flake, stream_count, mean, 1 << 22, truncated);
    real sigma = S->occluder_tilt_sigma;
    int j;
    for (j = 0; j < total; ++j) {
        unsigned int draw0 = 32u * (unsigned int)j;
        spk_uniforms_stream(S, texel, flake, draw0, stream, u);
        real pr = region * sqrt(u[0]), pa = RL(6.283185307179586) * u[1];
        real o[3];
        o[0] = centre[0] + pr * cos(pa);
        o[1] = centre[1] + pr * sin(pa);
        o[2] = -(top + (bottom - top) * u[2]);
        real azimuth = RL(6.283185307179586) * u[3];
        /* The diameter, then the cull: within radius + b of a ray's segment, and not wholly below
         * every ray's origin (its shallowest point is at depth −o_z − b sin β >= −o_z − b). */
        real d = RL(-1.0);
        unsigned int b;
        for (b = 1; b < 16u && d < RL(0.0); ++b) {
            spk_uniforms_stream(S, texel, flake, draw0 + b, stream, u);
            real gr = sqrt(RL(-2.0) * log(u[0])), ga = RL(6.283185307179586) * u[1];
            real g1 = S->diameter_mean + S->diameter_spread * gr * cos(ga);
            real g2 = S->diameter_mean + S->diameter_spread * gr * sin(ga);
            if (g1 > RL(0.0) && g1 <= S->occluder_diameter_max) d = g1;
            else if (g2 > RL(0.0) && g2 <= S->occluder_diameter_max) d = g2;
        }
        if (d < RL(0.0)) { /* beyond the draw budget: 30 proposals, each accepted with >= 1/2 */
            *truncated += 1;
            continue;
        }
        real radius_o = RL(0.5) * d;
        if (-o[2] - radius_o > reach) continue;
        real reach2 = spk_sqr(radius + radius_o);
        int mask = 0;
        for (k = 0; k < 2; ++k) {
            if (!(rays & (1 << k))) continue;
            real dv[3], t = RL(0.0), e2 = RL(0.0);
            int i;
            for (i = 0; i < 3; ++i) {
                dv[i] = o[i] - centre[i];
                t += dv[i] * w[3 * k + i];
            }
            t = fmin(fmax(t, RL(0.0)), len[k]);
            for (i = 0; i < 3; ++i) e2 += spk_sqr(dv[i] - t * w[3 * k + i]);
            if (e2 <= reach2) mask |= 1 << k;
        }
        if (!mask) continue;
        /* The tilt, two proposals per block; then the exact vertical extent. */
        real beta = RL(0.0);
        int tilted = sigma > RL(0.0) ? 0 : 1;
        for (b = 16; b < 32u && !tilted; ++b) {
            spk_uniforms_stream(S, texel, flake, draw0 + b, stream, u);
            int h;
            for (h = 0; h < 2 && !tilted; ++h) {
                real bt = sigma * sqrt(RL(-2.0) * log1p(-u[2 * h] * S->occluder_tilt_cut));
                if (u[2 * h + 1] * bt <= sin(bt)) {
                    beta = bt;
                    tilted = 1;
                }
            }
        }
        if (!tilted) { /* beyond the draw budget: 32 proposals, each accepted with >= 2/π */
            *truncated += 1;
            continue;
        }
        real sb = sin(beta), n[3];
        if (-o[2] - radius_o * sb > reach) continue;
        n[0] = sb * cos(azimuth);
        n[1] = sb * sin(azimuth);
        n[2] = cos(beta);
        if (count >= SPK_SIM_MAX_OCCLUDERS) {
            *truncated += 1;
            continue;
        }
        SpkOccluder* q = occ + count;
        int i;
        for (i = 0; i < 3; ++i) {
            q->o[i] = o[i];
            q->n[i] = n[i];
        }
        q->radius2 = RL(0.25) * d * d;
        q->no = n[0] * o[0] + n[1] * o[1] + n[2] * o[2];
        for (k = 0; k < 2; ++k) {
            q->nw[k] = n[0] * w[3 * k] + n[1] * w[3 * k + 1] + n[2] * w[3 * k + 2];
            for (i = 0; i < 3; ++i)
                q->transmit[3 * k + i] =
                    P->flake_kind == SPK_FLAKE_METAL
                        ? RL(0.0)
                        : RL(1.0) - spk_film_reflectance(fabs(q->nw[k]), P->resin_index, P->film_index,
                                                         P->film_thickness_nm, P->wavelength_nm[i]);
        }
        q->mask = mask;
        q->pad_ = 0;
        ++count;
    }
    return count;
}

/* Multiplies T[0..2] by the transmittance of the ray p + t·wk, t > 0, up to height `ceiling`
 * (0: the resin surface; the clear coat's top), through the occluders serving ray k: the exact ray–disc intersection
 * t = (n·o − n·p)/(n·w), hit inside the resin and within the disc. An opaque (metal) occluder
 * blocks; an interference one transmits 1 − R_film(|n·w|) per channel (lossless film). */
SPK_FN void spk_ray_transmittance(const SparkleParams* P, const SpkOccluder* occ, int count, int k,
                                  const real* p, const real* wk, real ceiling, real* T) {
    int j, c;
    for (j = 0; j < count; ++j) {
        const SpkOccluder* q = occ + j;
        if (!(q->mask & (1 << k))) continue;
        real nw = q->nw[k];
        if (nw == RL(0.0)) continue;
        real t = (q->no - (q->n[0] * p[0] + q->n[1] * p[1] + q->n[2] * p[2])) / nw;
        if (!(t > RL(0.0))) continue;
        real hz = p[2] + t * wk[2];
        if (hz > ceiling) continue; /* above the resin (ceiling 0) or the clear coat */
        real dx = p[0] + t * wk[0] - q->o[0], dy = p[1] + t * wk[1] - q->o[1], dz = hz - q->o[2];
        if (dx * dx + dy * dy + dz * dz > q->radius2) continue;
        if (P->flake_kind == SPK_FLAKE_METAL) {
            T[0] = T[1] = T[2] = RL(0.0);
            return;
        }
        for (c = 0; c < 3; ++c) T[c] *= q->transmit[3 * k + c];
    }
}

/* The visible fraction F/S per channel of a candidate flake (centre C, unit normal m, radius a)
 * whose exact rays to the source and the eye are w[0..2] and w[3..5]: the mean over
 * S->disc_points points of the disc of the product of both rays' transmittances, through one
 * occluder field (SPK_SIM_SHARED) or one per ray (SPK_SIM_INDEPENDENT). A point above
 * the resin surface (a tilted flake near it) is unoccluded.
 * Points: point i of N at radius a·√((i + u)/N), angle 2π·frac(u' + i·φ⁻²) (φ the golden ratio),
 * with u, u' uniform, one pair per flake. Each point is then uniform over its own annulus of area
 * S/N (its r² is uniform in the annulus' range, its angle uniform and independent of it), so the
 * mean over points is an unbiased estimate of the disc's mean: stratified in radius, the golden
 * angle spreading the points in azimuth. With a = 0 and N = 1 it is one point. Whether a flake is
 * visible at all (F > 0) is judged at the points: one that shows only a sliver narrower than their
 * spacing counts as hidden (default paint at the peak, same flakes: 0.340, 0.304, 0.288, 0.280 of
 * the sparkles hidden at 64, 256, 1024, 4096 points), while the mean does not depend on N.
 * Each candidate draws its own field: exact for each flake's flux (Slivnyak), so for <L>; left
 * out is the coupling of two candidates of one texel through common occluders, which needs a
 * second candidate within a field's reach (~30 µm: under the sun at level 3, 0.26 per 0.64 mm²,
 * about 1e-3 of one). */
SPK_FN void spk_candidate_transmittance(const SparkleParams* P, const FlakeSimSetup* S, unsigned int texel,
                                        unsigned int flake, const real* centre, const real* m, real radius,
                                        const real* w, real* trans, int* truncated) {
    SpkOccluder occ[SPK_SIM_MAX_OCCLUDERS];
    real u[4], e1[3], e2[3];
    int c, i;
    real reach = -centre[2] + radius * sqrt(fmax(RL(1.0) - m[2] * m[2], RL(0.0)));
    int count = 0;
    if (S->occlusion == SPK_SIM_INDEPENDENT) {
        count = spk_occluder_field(P, S, texel, flake, 0, centre, radius, reach, w, 1, occ, count, truncated);
        count = spk_occluder_field(P, S, texel, flake, 1, centre, radius, reach, w, 2, occ, count, truncated);
    } else {
        count = spk_occluder_field(P, S, texel, flake, 0, centre, radius, reach, w, 3, occ, count, truncated);
    }
    spk_uniforms_stream(S, texel, flake, 0, SPK_STREAM_POINTS, u);
    spk_orthonormal_frame(m, e1, e2);
    int N = S->disc_points > 0 ? S->disc_points : 1;
    for (c = 0; c < 3; ++c) trans[c] = RL(0.0);
    for (i = 0; i < N; ++i) {
        real rho = radius * sqrt(((real)i + u[0]) / (real)N);
        real turn = u[1] + (real)i * RL(0.3819660112501051);
        turn -= floor(turn);
        real ang = RL(6.283185307179586) * turn;
        real ca = cos(ang), sa = sin(ang), p[3], T[3];
        for (c = 0; c < 3; ++c) {
            p[c] = centre[c] + rho * (ca * e1[c] + sa * e2[c]);
            T[c] = RL(1.0);
        }
        if (p[2] < S->clear_coat) {
            spk_ray_transmittance(P, occ, count, 0, p, w, S->clear_coat, T);
            if (T[0] > RL(0.0) || T[1] > RL(0.0) || T[2] > RL(0.0))
                spk_ray_transmittance(P, occ, count, 1, p, w + 3, S->clear_coat, T);
        }
        for (c = 0; c < 3; ++c) trans[c] += T[c];
    }
    for (c = 0; c < 3; ++c) trans[c] /= (real)N;
}

SPK_FN void spk_simulate_texel(const SparkleParams* P, const FlakeSimSetup* S, unsigned int texel, real* out) {
    int c;
    for (c = 0; c < SPK_SIM_OUTPUTS; ++c) out[c] = RL(0.0);
    real n = P->resin_index;
    real u[4];
    unsigned int draw = 0;
    /* K ~ Poisson(cone_flakes). */
    int cut_k = 0;
    int k = spk_poisson(S, texel, 0xFFFFFFFFu, SPK_STREAM_FLAKES, S->cone_flakes, SPK_SIM_MAX_FLAKES, &cut_k);
    /* A frame around the cone axis. */
    real ax = S->cone_axis[0], ay = S->cone_axis[1], az = S->cone_axis[2];
    real t1[3], t2[3];
    spk_orthonormal_frame(S->cone_axis, t1, t2);
    /* The eye ray inside the resin. */
    real vix = S->v[0] / n, viy = S->v[1] / n;
    real viz = sqrt(RL(1.0) - (vix * vix + viy * viy));
    real t_v = RL(1.0) - spk_fresnel_dielectric(S->v[2], n);
    real density_area = P->flakes_per_area * P->mean_flake_area / P->layer_thickness;
    real cone_angle = RL(2.0) * asin(sqrt(RL(0.5) * S->cone_versine));
    int f;
    for (f = 0; f < k; ++f) {
        draw = 0;
        /* Normal: uniform in the cone, accepted with p(m) / p_max (bounded number of tries). */
        real mx = ax, my = ay, mz = az, offset = RL(0.0);
        int tries;
        for (tries = 0; tries < 256; ++tries) {
            spk_uniforms(S, texel, (unsigned int)f, draw++, u);
            /* Uniform by solid angle: 1 − cos θ uniform on [0, 1 − cos c], without cancellation. */
            real versine = u[0] * S->cone_versine;
            real ct = RL(1.0) - versine;
            real st = sqrt(versine * (RL(2.0) - versine));
            real ph = RL(6.283185307179586) * u[1];
            real cp = cos(ph), sp = sin(ph);
            mx = ct * ax + st * (cp * t1[0] + sp * t2[0]);
            my = ct * ay + st * (cp * t1[1] + sp * t2[1]);
            mz = ct * az + st * (cp * t1[2] + sp * t2[2]);
            real beta = atan2(sqrt(mx * mx + my * my), mz);
            offset = RL(2.0) * asin(sqrt(RL(0.5) * versine));
            if (mz > RL(0.0) && u[2] * S->cone_density_max <= spk_tilt_density(P, beta)) break;
        }
        if (tries == 256) continue;
        /* Diameter: truncated normal by rejection (Box–Muller); depth uniform. */
        real d = S->diameter_mean;
        for (tries = 0; tries < 64; ++tries) {
            spk_uniforms(S, texel, (unsigned int)f, draw++, u);
            real gauss = sqrt(RL(-2.0) * log(u[0])) * cos(RL(6.283185307179586) * u[1]);
            d = S->diameter_mean + S->diameter_spread * gauss;
            if (d > RL(0.0)) break;
        }
        if (d <= RL(0.0)) continue;
        real depth = P->layer_thickness * u[2];
        /* Exact mirror reflection of the eye ray, then refraction out. */
        real vm = vix * mx + viy * my + viz * mz;
        if (vm <= RL(0.0)) continue;
        real rx = RL(2.0) * vm * mx - vix, ry = RL(2.0) * vm * my - viy, rz = RL(2.0) * vm * mz - viz;
        if (rz <= RL(0.0)) continue;
        real sin2_out = n * n * (rx * rx + ry * ry);
        if (sin2_out >= RL(1.0)) continue; /* total internal reflection */
        real ox = n * rx, oy = n * ry, oz = sqrt(RL(1.0) - sin2_out);
        /* Inside the disk when the chord to its centre is shorter than its radius' chord. */
        real dx = ox - S->l[0], dy = oy - S->l[1], dz = oz - S->l[2];
        if (dx * dx + dy * dy + dz * dz >= S->source_chord2) continue;
        real t_out = RL(1.0) - spk_fresnel_dielectric(oz, n);
        real area = RL(0.7853981633974483) * d * d;
        real trans[3];
        if (S->occlusion == SPK_SIM_ANALYTIC) {
            for (c = 0; c < 3; ++c)
                trans[c] = exp(-depth * density_area *
                               (spk_extinction_factor(P, c, rz) + spk_extinction_factor(P, c, viz)));
        } else {
            real centre[3], m[3], w[6];
            int truncated = 0;
            centre[0] = RL(0.0);
            centre[1] = RL(0.0);
            centre[2] = -depth;
            m[0] = mx;
            m[1] = my;
            m[2] = mz;
            w[0] = rx;
            w[1] = ry;
            w[2] = rz;
            w[3] = vix;
            w[4] = viy;
            w[5] = viz;
            spk_candidate_transmittance(P, S, texel, (unsigned int)f, centre, m, RL(0.5) * d, w, trans, &truncated);
            out[SPK_SIM_TRUNCATED] += (real)truncated;
        }
        for (c = 0; c < 3; ++c) {
            real r = spk_flake_reflectance(P, c, vm);
            out[SPK_SIM_LUMINANCE + c] += t_out * r * t_v * trans[c] * area * vm /
                                          (S->footprint * viz * S->irradiance_per_radiance);
        }
        out[SPK_SIM_SPARKLES] += RL(1.0);
        out[SPK_SIM_HIT_ANGLE] = fmax(out[SPK_SIM_HIT_ANGLE], offset / cone_angle);
        if (trans[1] > RL(0.0)) out[SPK_SIM_VISIBLE] += RL(1.0);
        out[SPK_SIM_TRANSMITTED] += trans[1];
    }
    out[SPK_SIM_TRUNCATED] += (real)cut_k;
}
