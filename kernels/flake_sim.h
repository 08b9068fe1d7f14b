/* flake_sim.h — the ground truth: a paint patch of explicit flakes evaluated with exact geometry,
 * none of the model's approximations (no small-source formula, no half-vector Jacobian).
 * Included after sparkle_model.h; the same common C++/OpenCL subset.
 *
 * Flakes are a Poisson process of D·H flakes per mm², each with its own normal (the tilt law),
 * diameter (truncated normal) and depth (uniform on [0, H]). Only flakes whose normal lies in a
 * cone around the internal half vector can reflect any point of the source into the eye, and a
 * Poisson process thinned to a region is again Poisson: so each texel draws K ~ Poisson(D·H·Σ·P_cone)
 * flakes, normals from the tilt law restricted to the cone (uniform in the cone by solid angle,
 * accepted with p(m)/p_max), which is exact, not an approximation. For each flake: the eye ray
 * refracted into the resin (Snell), mirrored exactly about the flake normal, refracted out (total
 * internal reflection kills it), and a sparkle if it leaves within the source disk. Its luminance
 * per unit irradiance: T(θ_out) r(α) T(θ_v) e^{−zκ} · S cos α / (Σ cos θ_v') / ∫_disk cos θ dω.
 * Random numbers: Philox4x32-10 keyed by the seed, counter (texel, flake, draw): independent of how
 * texels are split between devices or threads. */

#ifndef SPARKLE_FLAKE_SIM_COMMON
#define SPARKLE_FLAKE_SIM_COMMON
#ifdef __OPENCL_VERSION__
#define SPK_MULHI(a, b) mul_hi((a), (b))
#else
#define SPK_MULHI(a, b) ((unsigned int)(((unsigned long long)(a) * (unsigned long long)(b)) >> 32))
#endif
#define SPK_SIM_MAX_FLAKES 4096
#define SPK_SIM_OUTPUTS 5 /* R, G, B luminance sums per unit irradiance; sparkle count; largest hit angle / cone angle */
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
    unsigned int seed;
    int pad_;
} FlakeSimSetup;

/* Four uniforms in (0, 1) from one Philox block: 24 bits each, the same in float and double. */
SPK_FN void spk_uniforms(const FlakeSimSetup* S, unsigned int texel, unsigned int flake, unsigned int draw,
                         real* u) {
    unsigned int ctr[4], key[2], out[4];
    int i;
    ctr[0] = texel;
    ctr[1] = flake;
    ctr[2] = draw;
    ctr[3] = 0x5EEDu;
    key[0] = S->seed;
    key[1] = 0x51A4C1E5u;
    spk_philox(ctr, key, out);
    for (i = 0; i < 4; ++i) u[i] = ((real)(out[i] >> 8) + RL(0.5)) * RL(5.9604644775390625e-8);
}

SPK_FN void spk_simulate_texel(const SparkleParams* P, const FlakeSimSetup* S, unsigned int texel, real* out) {
    int c;
    for (c = 0; c < SPK_SIM_OUTPUTS; ++c) out[c] = RL(0.0);
    real n = P->resin_index;
    real u[4];
    unsigned int draw = 0;
    /* K ~ Poisson(cone_flakes): a sum of Poisson variables of mean <= 16, each by inversion of
     * its CDF, so that e^{−mean} never underflows (float included). */
    int k = 0;
    real remaining = S->cone_flakes;
    unsigned int part = 0;
    while (remaining > RL(0.0) && k < SPK_SIM_MAX_FLAKES) {
        real mean = fmin(remaining, RL(16.0));
        remaining -= mean;
        spk_uniforms(S, texel, 0xFFFFFFFFu, part++, u);
        real term = exp(-mean), cdf = term;
        int j = 0;
        while (u[0] > cdf && k < SPK_SIM_MAX_FLAKES) {
            ++j;
            ++k;
            term *= mean / (real)j;
            cdf += term;
            if (term == RL(0.0)) break;
        }
    }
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
        for (c = 0; c < 3; ++c) {
            real kappa = density_area * (spk_extinction_factor(P, c, rz) + spk_extinction_factor(P, c, viz));
            real r = spk_flake_reflectance(P, c, vm);
            out[c] += t_out * r * t_v * exp(-depth * kappa) * area * vm /
                      (S->footprint * viz * S->irradiance_per_radiance);
        }
        out[3] += RL(1.0);
        out[4] = fmax(out[4], offset / cone_angle);
    }
}
