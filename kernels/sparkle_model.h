// SPDX-License-Identifier: Apache-2.0
/* sparkle_model.h — the sparkle model (../docs/model.md, after Ershov, Khodulev and Kolchin 1999),
 * written once in the common subset of C++ and OpenCL C so that the OpenCL kernels and the host's
 * double-precision reference evaluate the very same formulas (the way pbrt-v4 shares maths).
 *
 * OpenCL: `real` is float, or double when SPARKLE_REAL_DOUBLE is defined (fp64 probed by the host).
 * Host:   include inside a namespace after <cmath>, with `typedef float|double real;`, the std maths
 *         functions brought in with `using`, and SPARKLE_REAL_DOUBLE defined or not to match.
 * No vector types, no address-space qualifiers except through SPK_GLOBAL.  Units: lengths in mm,
 * angles in radians, solid angles in sr; every luminance is per unit irradiance E of the paint.
 */

#undef RL
#undef SPK_EPSILON
#ifdef SPARKLE_REAL_DOUBLE
#define RL(x) (x)
#define SPK_EPSILON 2.220446049250313e-16 /* the precision's machine epsilon */
#else
#define RL(x) (x##f)
#define SPK_EPSILON 1.1920929e-07f
#endif

#ifndef SPARKLE_MODEL_COMMON
#define SPARKLE_MODEL_COMMON
#ifdef __OPENCL_VERSION__
#define SPK_FN
#define SPK_GLOBAL __global
#else
#define SPK_FN inline
#define SPK_GLOBAL
#endif

/* The bake's chunk output is planar, plane (level·SPK_CHANNELS + channel) of a chunk of `count`
 * texels at plane·SPK_PLANE_STRIDE(count) floats: a whole number of 4 kiB pages plus one 64-byte
 * cache line, so that the planes a work-item writes start in different cache sets. A CPU device
 * that runs a work-group's work-items one after the other (PoCL) writes one value into each of the
 * texel's planes in turn; at a stride of a power of two (a 16384-texel chunk: 64 kiB) those
 * stores all fall into one set of the L1 cache and evict each other. */
#define SPK_PLANE_STRIDE(count) ((((count) + 1023) / 1024) * 1024 + 16)

/* Layout of one texel's statistics (planar channels of the LUT, docs/lut-format.md). */
#define SPK_QUANTILES 20
#define SPK_CH_N 0
#define SPK_CH_P0 1
#define SPK_CH_MEAN 2     /* 3 channels R, G, B */
#define SPK_CH_SPARKLE 5  /* 3 channels */
#define SPK_CH_VAR 8      /* 3 channels */
#define SPK_CH_QUANTILE 11
#define SPK_CH_METHOD (SPK_CH_QUANTILE + SPK_QUANTILES) /* the sum law that served the texel */
#define SPK_CH_SOURCE (SPK_CH_METHOD + 1) /* 0: small-source formula (§3); 1: the disk integrated */
#define SPK_CH_SHAPE (SPK_CH_SOURCE + 1)  /* the coordinate of the sum's shape: Hκ, or Δ (shared occluders) */
#define SPK_CHANNELS (SPK_CH_SHAPE + 1)

/* Laws of the texel's sparkle sum, cheapest last; the first three serve bakes, chosen per texel
 * (spk_sum_method); the last two are per-texel references (sum_reference.h). */
#define SPK_SUM_EXACT_TABLE 0
#define SPK_SUM_CORNISH_FISHER 1
#define SPK_SUM_GAUSSIAN 2
#define SPK_SUM_PANJER 3
#define SPK_SUM_MONTE_CARLO 4

#define SPK_FLAKE_METAL 0
#define SPK_FLAKE_INTERFERENCE 1

/* Occlusion readings (docs/model.md §4): the way in and the way out share their occluders, or
 * (Ershov et al. 1999) are attenuated independently. */
#define SPK_OCCLUSION_SHARED 0
#define SPK_OCCLUSION_INDEPENDENT 1
#define SPK_OVERLAP_NODES 24   /* nodes of the overlap table Ω (value and slope each) */
#define SPK_HIDDEN_NODES 9     /* nodes in Δ of the visible-sparkle law (hidden share, moments; shape columns) */
#define SPK_VISIBILITY_NODES 34 /* nodes of the shared occluders' <V>(Δ) table (value and slope each) */
#endif

/* Everything a texel evaluation needs; filled by the host (make_params, host/baker/src/bake_setup.cpp).
 * Only `real` and int members, ints last, so the host and OpenCL layouts agree. */
typedef struct {
    real flakes_per_area;     /* D·H, flakes per mm² of paint */
    real mean_flake_area;     /* <S>, mm² (truncated diameter law) */
    real layer_thickness;     /* H, mm */
    real resin_index;         /* n */
    real tilt_density_norm;   /* 1/Z of p(m) = exp(-β²/2σ²)/Z, sr⁻¹ */
    real inv_two_tilt_var;    /* 1/(2σ²), rad⁻² */
    real metal_eta[3];        /* complex index n + ik of the metal, per RGB */
    real metal_kappa[3];
    real film_index;          /* interference flake: film index and thickness (nm) */
    real film_thickness_nm;
    real wavelength_nm[3];    /* RGB sample wavelengths */
    real luminance_weight[3]; /* weights of the optical depth that shapes the sum (interference) */
    real source_solid_angle;  /* A, sr */
    real source_versine;      /* 1 − cos ρ, ρ the source disk's angular radius */
    real size_moment[5];      /* E[s^k], k = 0..4, s = S/<S> */
    real base_footprint;      /* Σ₀, mm², footprint of a level-0 texel; level k has Σ₀·4^k */
    real shape_log_n_min;     /* shape table: ln N of its first row, row step in ln N */
    real shape_log_n_step;
    real shape_depth_min;     /* shape table: its columns' coordinate (Hκ; Δ for visible_fraction), first, step */
    real shape_depth_step;
    real gaussian_switch_count; /* N from which the Gaussian meets the tolerance (inf: nowhere) */
    real source_error_max;    /* the small-source formula serves a texel where its estimate is below */
    real projected_area_factor; /* c̄ = E[cos β]: an occluder's mean footprint is c̄·S (§4) */
    real overlap_step;        /* mm: spacing of the overlap table's nodes in x = zΔ */
    real hidden_step;         /* spacing in Δ of the visible-fraction table's nodes */
    real theta_h_warp;        /* exponent p of the θ_h' axis: θ_h' = θ_h,max (i/(res − 1))^p */
    real theta_h_max;         /* θ_h' of the axis's last node (θ_c over the whole hemisphere) */
    real theta_d_air_max;     /* air angle of the θ_d' axis's last node (π/2 over the whole hemisphere) */
    real visibility_max;      /* Δ of the <V>(Δ) table's last node (make_params); 0: no table (spk_shared_visibility) */
    real visibility_scale;    /* Δ_c of its warp, Δ = Δ_c (e^{uL} − 1) */
    real visibility_log_range; /* L = ln(1 + Δ_max/Δ_c) */
    float overlap_table[2 * SPK_OVERLAP_NODES]; /* Ω(x_k), Ω'(x_k) (§4; overlap_table) */
    float visible_law[4 * SPK_HIDDEN_NODES];    /* h, E[Y²], E[Y³], E[Y⁴] of one visible sparkle at Δ_k (§4; visible_sparkle_law) */
    float visibility_table[2 * SPK_VISIBILITY_NODES]; /* <V>, d<V>/du at u_k = k/(K − 1) (spk_shared_visibility) */
    int flake_kind;
    int occlusion;            /* SPK_OCCLUSION_SHARED or SPK_OCCLUSION_INDEPENDENT */
    int visibility_panels;    /* even number of depth panels of the visibility moments */
    int visible_fraction;     /* 1: metal flakes under shared occluders, whose visible fraction is random */
    int res_theta_h, res_theta_d, res_phi_d, levels;
    int shape_n_count, shape_depth_count;
    int source_rings, source_azimuths; /* the disk's quadrature where the small-source formula fails */
} SparkleParams;

#ifndef SPK_PARAMS_REALS
/* The parameter block's members in declaration order, with their element counts. It is passed to
 * the kernels by value, so the host and every device must lay it out alike; echo_params (bake.cl)
 * returns every member as the device reads it, and the bake refuses a device that reads other
 * values than the host wrote (prepare_worker, host/baker/src/baker.cpp). */
#define SPK_PARAMS_REALS(X) X(flakes_per_area, 1) X(mean_flake_area, 1) X(layer_thickness, 1) \
    X(resin_index, 1) X(tilt_density_norm, 1) X(inv_two_tilt_var, 1) X(metal_eta, 3) X(metal_kappa, 3) \
    X(film_index, 1) X(film_thickness_nm, 1) X(wavelength_nm, 3) X(luminance_weight, 3) \
    X(source_solid_angle, 1) X(source_versine, 1) X(size_moment, 5) X(base_footprint, 1) \
    X(shape_log_n_min, 1) X(shape_log_n_step, 1) X(shape_depth_min, 1) X(shape_depth_step, 1) \
    X(gaussian_switch_count, 1) X(source_error_max, 1) X(projected_area_factor, 1) X(overlap_step, 1) \
    X(hidden_step, 1) X(theta_h_warp, 1) X(theta_h_max, 1) X(theta_d_air_max, 1) X(visibility_max, 1) \
    X(visibility_scale, 1) X(visibility_log_range, 1)
#define SPK_PARAMS_FLOATS(X) X(overlap_table, 2 * SPK_OVERLAP_NODES) X(visible_law, 4 * SPK_HIDDEN_NODES) \
    X(visibility_table, 2 * SPK_VISIBILITY_NODES)
#define SPK_PARAMS_INTS(X) X(flake_kind, 1) X(occlusion, 1) X(visibility_panels, 1) X(visible_fraction, 1) \
    X(res_theta_h, 1) X(res_theta_d, 1) X(res_phi_d, 1) X(levels, 1) X(shape_n_count, 1) \
    X(shape_depth_count, 1) X(source_rings, 1) X(source_azimuths, 1)
#define SPK_PARAMS_COUNT(name, count) + (count)
#define SPK_PARAMS_REAL_COUNT (0 SPK_PARAMS_REALS(SPK_PARAMS_COUNT))
#define SPK_PARAMS_FLOAT_COUNT (0 SPK_PARAMS_FLOATS(SPK_PARAMS_COUNT))
#define SPK_PARAMS_INT_COUNT (0 SPK_PARAMS_INTS(SPK_PARAMS_COUNT))
#endif

/* What the geometry of one (light, view) pair gives; also used by tests and the consumer. */
typedef struct {
    real cos_l, cos_v;        /* air cosines to the normal */
    real cos_li, cos_vi;      /* internal cosines, cos θ' = sqrt(1 - sin²θ / n²) */
    real cos_alpha;           /* incidence on the fortunate flake, l'·h' */
    real beta;                /* its inclination */
    real separation;          /* Δ = |l'_xy/l'_z − v'_xy/v'_z|: lateral gap of the two ways per depth */
    int valid;                /* both directions above the horizon */
} SparkleGeometry;

SPK_FN real spk_sqr(real x) { return x * x; }

/* (1 - e^{-x}) / x without cancellation; the depth factor of §6 and <e^{-zκ}> over z ~ U[0,H]. */
SPK_FN real spk_depth_mean(real x) { return x > RL(0.0) ? -expm1(-x) / x : RL(1.0); }

/* Unpolarised Fresnel reflectance from a medium into one with relative index eta = n_t / n_i. */
SPK_FN real spk_fresnel_dielectric(real cos_i, real eta) {
    real sin2_t = (RL(1.0) - cos_i * cos_i) / (eta * eta);
    if (sin2_t >= RL(1.0)) return RL(1.0);
    real cos_t = sqrt(RL(1.0) - sin2_t);
    real rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    real rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    return RL(0.5) * (rs * rs + rp * rp);
}

/* Unpolarised reflectance of a metal with relative complex index eta + i·kappa (metal / resin):
 * the exact Fresnel equations in their real form, a² + b² = |η̃² − sin²θ|. */
SPK_FN real spk_fresnel_conductor(real cos_i, real eta, real kappa) {
    real cos2 = cos_i * cos_i, sin2 = RL(1.0) - cos2;
    real t0 = eta * eta - kappa * kappa - sin2;
    real a2b2 = sqrt(t0 * t0 + RL(4.0) * eta * eta * kappa * kappa);
    real a = sqrt(fmax(RL(0.5) * (a2b2 + t0), RL(0.0)));
    real t1 = a2b2 + cos2, t2 = RL(2.0) * cos_i * a;
    real rs = (t1 - t2) / (t1 + t2);
    real t3 = cos2 * a2b2 + sin2 * sin2, t4 = t2 * sin2;
    real rp = rs * (t3 - t4) / (t3 + t4);
    return RL(0.5) * (rs + rp);
}

/* Reflectance of a lossless interference flake: a film of index n_f and thickness t immersed in
 * resin (n_r < n_f).  Airy summation with r₂₃ = −r₁₂ = −r: R = 2r²(1 − cos δ)/(1 + r⁴ − 2r² cos δ),
 * δ = 4π n_f t cos θ_f / λ, averaged over s and p.  What is not reflected is transmitted (§4). */
SPK_FN real spk_film_reflectance(real cos_i, real resin, real film, real thickness_nm, real lambda_nm) {
    real sin2_f = (RL(1.0) - cos_i * cos_i) * spk_sqr(resin / film);
    real cos_f = sqrt(RL(1.0) - sin2_f);
    real delta = RL(4.0) * RL(3.14159265358979323846) * film * thickness_nm * cos_f / lambda_nm;
    real cd = cos(delta);
    real rs = (resin * cos_i - film * cos_f) / (resin * cos_i + film * cos_f);
    real rp = (film * cos_i - resin * cos_f) / (film * cos_i + resin * cos_f);
    real s2 = rs * rs, p2 = rp * rp;
    real Rs = RL(2.0) * s2 * (RL(1.0) - cd) / (RL(1.0) + s2 * s2 - RL(2.0) * s2 * cd);
    real Rp = RL(2.0) * p2 * (RL(1.0) - cd) / (RL(1.0) + p2 * p2 - RL(2.0) * p2 * cd);
    return RL(0.5) * (Rs + Rp);
}

/* Flake reflectance r(α) for channel c at incidence cos α inside the resin. */
SPK_FN real spk_flake_reflectance(const SparkleParams* P, int c, real cos_a) {
    if (P->flake_kind == SPK_FLAKE_METAL)
        return spk_fresnel_conductor(cos_a, P->metal_eta[c] / P->resin_index,
                                     P->metal_kappa[c] / P->resin_index);
    return spk_film_reflectance(cos_a, P->resin_index, P->film_index, P->film_thickness_nm,
                                P->wavelength_nm[c]);
}

/* Extinction per unit depth over D<S> for a ray with internal cosine cos θ' (§4): opaque flakes
 * take everything they intercept out of the beam (ε = 1); lossless ones only what they reflect.
 * Projected area and slanted path cancel for nearly horizontal flakes, so there is no 1/cos θ'. */
SPK_FN real spk_extinction_factor(const SparkleParams* P, int c, real cos_internal) {
    if (P->flake_kind == SPK_FLAKE_METAL) return RL(1.0);
    return spk_film_reflectance(cos_internal, P->resin_index, P->film_index, P->film_thickness_nm,
                                P->wavelength_nm[c]);
}

/* Two unit vectors completing the unit vector a to an orthonormal frame (a, t1, t2). */
SPK_FN void spk_orthonormal_frame(const real* a, real* t1, real* t2) {
    if (fabs(a[2]) < RL(0.9)) { t1[0] = -a[1]; t1[1] = a[0]; t1[2] = RL(0.0); }
    else { t1[0] = RL(0.0); t1[1] = -a[2]; t1[2] = a[1]; }
    real len = sqrt(t1[0] * t1[0] + t1[1] * t1[1] + t1[2] * t1[2]);
    t1[0] /= len; t1[1] /= len; t1[2] /= len;
    t2[0] = a[1] * t1[2] - a[2] * t1[1];
    t2[1] = a[2] * t1[0] - a[0] * t1[2];
    t2[2] = a[0] * t1[1] - a[1] * t1[0];
}

/* Orientation law per steradian: p(m) = exp(−β²/2σ²) / Z, a 2-D normal tilt (§2). */
SPK_FN real spk_tilt_density(const SparkleParams* P, real beta) {
    return P->tilt_density_norm * exp(-beta * beta * P->inv_two_tilt_var);
}

/* Geometry of a (light, view) pair given as unit vectors in the resin, l' and v', with the paint
 * normal along z. The fortunate flake normal is the internal half vector h' = (l' + v') / |l' + v'|;
 * β from atan2 stays accurate near 0. The air cosines are those of the directions that refract to
 * l' and v' (spk_air_cosine): 0 beyond the critical cone, where no air direction does, and within
 * the rounding of 1 − n² sin²θ' of its edge (64 ε: below an air cosine of 1e-7 in double, 3.5e-3
 * in float), so that the texels on the edge are beyond it in either precision. */
SPK_FN real spk_air_cosine(real n, const real* r) {
    real s = n * sqrt(r[0] * r[0] + r[1] * r[1]);
    real t = (RL(1.0) - s) * (RL(1.0) + s);
    return t > RL(64.0) * SPK_EPSILON ? sqrt(t) : RL(0.0);
}
SPK_FN SparkleGeometry spk_geometry_resin(real n, const real* l, const real* v) {
    SparkleGeometry g;
    g.valid = (l[2] > RL(0.0) && v[2] > RL(0.0)) ? 1 : 0;
    g.cos_l = spk_air_cosine(n, l);
    g.cos_v = spk_air_cosine(n, v);
    g.cos_li = l[2];
    g.cos_vi = v[2];
    real hx = l[0] + v[0], hy = l[1] + v[1], hz = l[2] + v[2];
    real hlen = sqrt(hx * hx + hy * hy + hz * hz);
    g.cos_alpha = (l[0] * hx + l[1] * hy + l[2] * hz) / hlen;
    g.beta = atan2(sqrt(hx * hx + hy * hy), hz);
    real sx = l[0] / g.cos_li - v[0] / g.cos_vi, sy = l[1] / g.cos_li - v[1] / g.cos_vi;
    g.separation = sqrt(sx * sx + sy * sy);
    return g;
}

/* The refracted direction in the resin of a unit air direction w above the horizon: refraction
 * keeps the azimuth and divides the tangential part by n. */
SPK_FN void spk_refract_in(real n, const real* w, real* r) {
    r[0] = w[0] / n;
    r[1] = w[1] / n;
    r[2] = sqrt(fmax(RL(1.0) - (r[0] * r[0] + r[1] * r[1]), RL(0.0)));
}

/* The same for air unit vectors l, v (the LUT's callers and the tests). */
SPK_FN SparkleGeometry spk_geometry(real n, real lx, real ly, real lz, real vx, real vy, real vz) {
    real l[3] = {lx, ly, lz}, v[3] = {vx, vy, vz}, li[3], vi[3];
    spk_refract_in(n, l, li);
    spk_refract_in(n, v, vi);
    SparkleGeometry g = spk_geometry_resin(n, li, vi);
    g.valid = (lz > RL(0.0) && vz > RL(0.0)) ? 1 : 0;
    g.cos_l = lz;
    g.cos_v = vz;
    return g;
}

/* Fresnel transmittance from air into the resin at air cosine cos θ (either way, by reciprocity). */
SPK_FN real spk_transmittance(real n, real cos_air) { return RL(1.0) - spk_fresnel_dielectric(cos_air, n); }

/* The source's visible cosine: the irradiance per unit radiance of a uniform disk of angular radius
 * ρ (sin²ρ = `sin2_rho`) centred at cos θ from the normal, counting its part above the horizon,
 * over the disk's π sin²ρ. It is cos θ where the disk is wholly above the horizon (cos²θ ≥ sin²ρ),
 * 0 wholly below, and where the horizon cuts it, with x = cot ρ and y = −x cot θ, the closed form
 * for a clipped cap (Lagarde and de Rousiers 2014, "Moving Frostbite to PBR"):
 *   E = (cos θ acos(y) − x sin θ √(1 − y²)) sin²ρ + atan(sin θ √(1 − y²) / x).
 * It is the LUT's light factor (docs/lut-format.md §5): smooth through the horizon, where cos θ is
 * not for a source of finite size. */
SPK_FN real spk_source_cosine(real sin2_rho, real cos_theta) {
    cos_theta = fmin(fmax(cos_theta, RL(-1.0)), RL(1.0));
    if (!(sin2_rho > RL(0.0))) return fmax(cos_theta, RL(0.0));
    if (cos_theta * cos_theta >= sin2_rho) return cos_theta > RL(0.0) ? cos_theta : RL(0.0);
    real sin_theta = sqrt(RL(1.0) - cos_theta * cos_theta);
    real x = sqrt(fmax(RL(1.0) / sin2_rho - RL(1.0), RL(0.0)));
    real y = fmin(fmax(-x * cos_theta / fmax(sin_theta, RL(1e-30)), RL(-1.0)), RL(1.0));
    real root = sin_theta * sqrt(RL(1.0) - y * y);
    real e = (cos_theta * acos(y) - x * root) * sin2_rho + atan2(root, x);
    return fmax(e, RL(0.0)) / (RL(3.14159265358979323846) * sin2_rho);
}
SPK_FN real spk_sin2_rho(const SparkleParams* P) { return P->source_versine * (RL(2.0) - P->source_versine); }

/* The air-side factors of a (light, view) pair (docs/lut-format.md §5): the LUT stores N, mean,
 * sparkle and var divided by them, which leaves functions of the refracted directions alone,
 * smooth through the horizon; the consumer multiplies them back exactly per pixel:
 *   N = N̂ c_l,  mean = mean̂ τ₁ T_v,  sparkle = sparkle̅ τ₁ T_v / c_l,  var = var̂ τ₂ T_v² / c_l
 * with c_l the source's visible cosine, τ₁ and τ₂ the light's transmittances T and T² averaged over
 * the source's disk above the horizon with weights cos θ_s (spk_disk_moments; the LUT's light
 * table) and T_v = T(cos θ_v). The small-source formula takes τ₁ = T(cos θ_l) and τ₂ = τ₁², its
 * own approximation: its texels are the resin-side functions alone. `t_l` is τ₁ (τ₂ = t_l²). */
typedef struct {
    real light, t_l, t_v;
} SparkleAirFactors;
SPK_FN SparkleAirFactors spk_no_air_factors(void) {
    SparkleAirFactors a;
    a.light = a.t_l = a.t_v = RL(1.0);
    return a;
}

/* Shared occluders (docs/model.md §4). A point of a flake at depth z sees the source along l' and
 * is seen along v'. An occluder whose centre lies at height h above the point meets the way in if
 * its centre falls in its footprint around the point + h·l'_xy/l'_z, and the way out likewise
 * around the point + h·v'_xy/v'_z: two copies of one footprint, h·Δ apart. Footprints are taken as
 * discs of the occluder's mean projected area c̄S (a tilted disc projects S|m·w|/w_z along w, whose
 * azimuthal mean is S cos β). An occluder met once transmits 1 − ε_l (or 1 − ε_v), met twice
 * (1 − ε_l)(1 − ε_v); ε = 1 for opaque metal, r for a lossless film. For a Poisson field of D
 * occluders per volume the mean transmittance of both ways is then
 *   V(z) = exp(−E(z)),  E(z) = D ∫₀^z [(ε_l + ε_v) c̄<S> − ε_l ε_v <lens(a, hΔ)>] dh
 *        = μ [(ε_l + ε_v) z − ε_l ε_v Ω(zΔ)/Δ],   μ = D c̄<S>,
 * lens(a, s) the overlap of two discs of radius a = (d/2)√c̄ at distance s, and
 * Ω(x) = ∫₀^x <lens(a, s)> ds / (c̄<S>) (Ω(x) → x for x ≪ d: one way, hot spot; Ω → const for
 * x ≫ d: the two ways independent, E = μ(ε_l + ε_v) z). Ω is tabulated per bake (Hermite, value
 * and slope: make_overlap_table). */
SPK_FN real spk_overlap(const SparkleParams* P, real x) {
    real t = x / P->overlap_step;
    int k = (int)floor(t);
    if (k > SPK_OVERLAP_NODES - 2) k = SPK_OVERLAP_NODES - 2;
    if (k < 0) k = 0;
    real u = t - (real)k, h = P->overlap_step;
    real v0 = (real)P->overlap_table[2 * k], d0 = (real)P->overlap_table[2 * k + 1];
    real v1 = (real)P->overlap_table[2 * k + 2], d1 = (real)P->overlap_table[2 * k + 3];
    if (u > RL(1.0)) return v1 + d1 * h * (u - RL(1.0)); /* beyond the table: Ω' there, ~0 */
    real u2 = u * u, u3 = u2 * u;
    return v0 * (RL(2.0) * u3 - RL(3.0) * u2 + RL(1.0)) + d0 * h * (u3 - RL(2.0) * u2 + u) +
           v1 * (RL(3.0) * u2 - RL(2.0) * u3) + d1 * h * (u3 - u2);
}

/* <V> and <V²> over z ~ U[0, H] for one channel. E is convex and increasing in z; on each of K
 * panels it is taken linear between its ends and e^{−E} (e^{−2E}) integrated exactly, which stays
 * right for any optical depth; the panel rule's error is O(K⁻²) and smooth, so K and K/2 panels
 * are combined (Richardson: (4 I_K − I_{K/2})/3). One expm1 per panel gives both moments:
 * with w = e^{−rise}, (1 − e^{−2 rise})/(2 rise) = (1 − w)/rise · (1 + w)/2. Tests: against a
 * fine quadrature. Independent reading: E = κz, the paper's closed forms. */
/* Hκ of the independent reading, κ = D<S>(ε_l + ε_v). */
SPK_FN real spk_independent_depth(const SparkleParams* P, real eps_l, real eps_v) {
    real density_area = P->flakes_per_area * P->mean_flake_area / P->layer_thickness; /* D<S> */
    return density_area * (eps_l + eps_v) * P->layer_thickness;
}

SPK_FN void spk_panel_step(real rise, real* decay, real* s1, real* s2) {
    real em = expm1(-rise), w = RL(1.0) + em;
    real dm = rise > RL(0.0) ? -em / rise : RL(1.0);
    *s1 += *decay * dm;
    *s2 += *decay * *decay * dm * RL(0.5) * (RL(1.0) + w);
    *decay *= w;
}
SPK_FN void spk_visibility_moments(const SparkleParams* P, real eps_l, real eps_v, real separation,
                                   real* mean, real* second) {
    real cover = P->flakes_per_area * P->mean_flake_area; /* D<S>H */
    if (P->occlusion == SPK_OCCLUSION_INDEPENDENT) {
        real depth = spk_independent_depth(P, eps_l, eps_v);
        *mean = spk_depth_mean(depth);
        *second = spk_depth_mean(RL(2.0) * depth);
        return;
    }
    cover *= P->projected_area_factor;          /* μH */
    real gap = separation * P->layer_thickness; /* HΔ, mm */
    real fine1 = RL(0.0), fine2 = RL(0.0), coarse1 = RL(0.0), coarse2 = RL(0.0);
    real decay = RL(1.0), decay_c = RL(1.0), previous = RL(0.0), previous_c = RL(0.0);
    int i;
    /* E(ζ) ≥ μH(ε_l + ε_v − ε_l ε_v)ζ (Ω(x) ≤ x): beyond ζ = 28/that, e^{−E} < 1e-12. */
    real floor_rate = cover * (eps_l + eps_v - eps_l * eps_v);
    real extent = floor_rate > RL(28.0) ? RL(28.0) / floor_rate : RL(1.0);
    for (i = 1; i <= P->visibility_panels; ++i) {
        real zeta = extent * (real)i / (real)P->visibility_panels;
        real shared = gap > RL(1e-12) ? spk_overlap(P, zeta * gap) / gap : zeta; /* Ω(ζHΔ)/(HΔ) */
        real e = fmax(cover * ((eps_l + eps_v) * zeta - eps_l * eps_v * shared), previous);
        spk_panel_step(e - previous, &decay, &fine1, &fine2);
        previous = e;
        if (i % 2 == 0) {
            spk_panel_step(e - previous_c, &decay_c, &coarse1, &coarse2);
            previous_c = e;
            if (decay < RL(1e-12)) break; /* the rest of the layer adds less than that */
        }
    }
    real k = (real)P->visibility_panels / extent;
    *mean = (RL(4.0) * fine1 / k - RL(2.0) * coarse1 / k) / RL(3.0);
    *second = (RL(4.0) * fine2 / k - RL(2.0) * coarse2 / k) / RL(3.0);
}

/* <V> of opaque flakes under shared occluders (ε_l = ε_v = 1), a function of Δ alone, which every
 * texel and every node of a source disk evaluates (the panels' expm1s were four fifths of an
 * overcast bake): tabulated per bake (make_params) at u_k = k/(K − 1), Δ = Δ_c (e^{uL} − 1),
 * value and slope in u (cubic Hermite). V changes where HΔ is about a flake diameter and is flat
 * beyond, so Δ_c = d/(2H) (at most the table's end) puts the nodes there in thick layers and
 * spreads them evenly in thin ones. It spans the texels' separations beyond the critical cone
 * too: its end is the larger of Δ_max and tan 2θ_c (2θ_c capped at 85°). Used only where make_params verified it against spk_visibility_moments
 * (visibility_max 0 otherwise); beyond its last node the panels serve. */
SPK_FN real spk_shared_visibility(const SparkleParams* P, real separation) {
    if (!(P->visibility_max > RL(0.0)) || separation > P->visibility_max) {
        real mean, second;
        spk_visibility_moments(P, RL(1.0), RL(1.0), separation, &mean, &second);
        return mean;
    }
    real t = log1p(fmax(separation, RL(0.0)) / P->visibility_scale) / P->visibility_log_range *
             (real)(SPK_VISIBILITY_NODES - 1);
    int k = (int)floor(t);
    if (k > SPK_VISIBILITY_NODES - 2) k = SPK_VISIBILITY_NODES - 2;
    if (k < 0) k = 0;
    real u = t - (real)k, h = RL(1.0) / (real)(SPK_VISIBILITY_NODES - 1);
    real v0 = (real)P->visibility_table[2 * k], d0 = (real)P->visibility_table[2 * k + 1];
    real v1 = (real)P->visibility_table[2 * k + 2], d1 = (real)P->visibility_table[2 * k + 3];
    real u2 = u * u, u3 = u2 * u;
    return v0 * (RL(2.0) * u3 - RL(3.0) * u2 + RL(1.0)) + d0 * h * (u3 - RL(2.0) * u2 + u) +
           v1 * (RL(3.0) * u2 - RL(2.0) * u3) + d1 * h * (u3 - u2);
}

/* The optical depth x of the exponential depth profile (the independent reading's) whose g has the
 * same E[g²] as the shared profile: E[g²] = <e^{−2zκ}>/<e^{−zκ}>² = y coth y with y = Hκ/2, an
 * increasing convex function, y ≤ ratio; bisection. The shape table and the approximate sum laws
 * take the sum's shape from that depth (docs/model.md §7). */
SPK_FN real spk_equivalent_depth(real ratio) {
    if (!(ratio > RL(1.0))) return RL(0.0);
    real lo = RL(0.0), hi = ratio;
    int i;
    for (i = 0; i < 48; ++i) {
        real y = RL(0.5) * (lo + hi);
        real e = exp(RL(-2.0) * y);
        real f = y * (RL(1.0) + e) / (-expm1(RL(-2.0) * y)); /* y coth y */
        if (f > ratio) hi = y;
        else lo = y;
    }
    return lo + hi; /* 2y */
}

/* Visibility of the fortunate flakes of one channel: <V> (`mean`), and the optical depth that
 * shapes the sum (returned): Hκ itself in the independent reading, the equivalent depth in the
 * shared one. */
SPK_FN real spk_visibility(const SparkleParams* P, real eps_l, real eps_v, real separation, real* mean,
                           real* second) {
    spk_visibility_moments(P, eps_l, eps_v, separation, mean, second);
    if (P->occlusion == SPK_OCCLUSION_INDEPENDENT) return spk_independent_depth(P, eps_l, eps_v);
    return spk_equivalent_depth(*second / (*mean * *mean));
}

/* The random visible fraction φ of an aligned opaque flake under shared occluders (§4): the share
 * h of aligned flakes that occluders hide wholly and the moments E[Y^k], k = 2 … 4, of one visible
 * sparkle Y = sφ/E[sφ | φ > 0] (size and visible fraction), at separation Δ, linear between the
 * table's nodes. The sum's shape is then looked up by Δ itself: the shape table's columns are the
 * simulated law of Y at the same nodes (shape_table.cpp). */
SPK_FN void spk_visible_law(const SparkleParams* P, real separation, real* hidden, real* moment) {
    real t = separation / P->hidden_step;
    int k = (int)floor(t);
    if (k > SPK_HIDDEN_NODES - 2) k = SPK_HIDDEN_NODES - 2;
    if (k < 0) k = 0;
    real u = fmin(fmax(t - (real)k, RL(0.0)), RL(1.0));
    const float* a = P->visible_law + 4 * k;
    int i;
    *hidden = (real)a[0] + u * ((real)a[4] - (real)a[0]);
    for (i = 0; i < 3; ++i) moment[i] = (real)a[1 + i] + u * ((real)a[5 + i] - (real)a[1 + i]);
}

/* The LUT's axes (docs/lut-format.md §3) are the half/difference angles of the *refracted*
 * directions l', v' (Rusinkiewicz's, in the resin): θ_h' is the fortunate flake's tilt β itself, so
 * the specular peak lies along θ_h' = 0 at every angle of incidence, and the critical cone
 * θ' ≤ θ_c = asin(1/n), into which refraction maps the whole hemisphere above the paint, spans both
 * axes. The texels are the axes' nodes, ends included (no half cell clamped at an edge):
 * θ_h' = θ_h,max·u^p, u = i/(res − 1), texel 0 on the peak, p from 1 (linear) for broad flake laws
 * to 2 (fine steps at the peak) for narrow ones (theta_h_warp, host/format/src/lut_io.cpp);
 * θ_d' = asin(sin(D·j/(res − 1))/n), uniform in the air angle of a direction θ_d' from the
 * normal (at the peak l' and v' are both θ_d' from it), which puts fine steps where the air angles
 * near the horizon crowd into the cone's edge; φ_d' = π·k/(res − 1) (π/2 for one texel). Over the
 * whole hemisphere θ_h,max = θ_c and D = 90°; a scene whose light and view stay within θ_l,max and
 * θ_v,max from the normal needs less (axis_domain, host/format/src/lut_io.cpp). l' is d rotated
 * from the half-vector frame by θ_h' about y; v' is l' mirrored about h'. Texels whose l' or v'
 * lies beyond the critical cone stand for no pair of air directions: they hold the continuation of
 * the same resin-side functions, so that interpolation inside the cone stays right up to its edge
 * (the horizon). */
SPK_FN void spk_texel_directions(real theta_h, real theta_d, real phi_d, real* l, real* v) {
    real sd = sin(theta_d), cd = cos(theta_d);
    real dx = sd * cos(phi_d), dy = sd * sin(phi_d), dz = cd;
    real sh = sin(theta_h), ch = cos(theta_h);
    l[0] = dx * ch + dz * sh;
    l[1] = dy;
    l[2] = -dx * sh + dz * ch;
    real hx = sh, hz = ch;
    real ldoth = l[0] * hx + l[2] * hz;
    v[0] = RL(2.0) * ldoth * hx - l[0];
    v[1] = -l[1];
    v[2] = RL(2.0) * ldoth * hz - l[2];
}

/* The axes of one LUT: its resolutions, θ_h' warp and ranges (SparkleParams' members). */
typedef struct {
    real warp, theta_h_max, theta_d_air_max;
    int res_theta_h, res_theta_d, res_phi_d;
} SparkleAxes;

SPK_FN real spk_theta_h_of_index(int i, int res, real range, real warp) {
    real u = (real)i / (real)(res - 1);
    return range * pow(u, warp);
}
SPK_FN real spk_theta_d_of_index(int j, int res, real n, real air_range) {
    return asin(sin(air_range * (real)j / (real)(res - 1)) / n);
}
SPK_FN real spk_phi_d_of_index(int k, int res) {
    return res > 1 ? RL(3.14159265358979323846) * (real)k / (real)(res - 1) : RL(1.57079632679489661923);
}
/* The refracted directions l', v' of texel (i, j, k)'s cell centre, for resin index n. */
SPK_FN void spk_texel_resin_directions(real n, SparkleAxes axes, int i, int j, int k, real* l, real* v) {
    spk_texel_directions(spk_theta_h_of_index(i, axes.res_theta_h, axes.theta_h_max, axes.warp),
                         spk_theta_d_of_index(j, axes.res_theta_d, n, axes.theta_d_air_max),
                         spk_phi_d_of_index(k, axes.res_phi_d), l, v);
}
SPK_FN SparkleAxes spk_params_axes(const SparkleParams* P) {
    SparkleAxes axes;
    axes.warp = P->theta_h_warp;
    axes.theta_h_max = P->theta_h_max;
    axes.theta_d_air_max = P->theta_d_air_max;
    axes.res_theta_h = P->res_theta_h;
    axes.res_theta_d = P->res_theta_d;
    axes.res_phi_d = P->res_phi_d;
    return axes;
}

/* The per-texel statistics that do not involve the shape of the distribution (§3–§7).
 *   Pr        = p(h') A cos θ_l / (4 n² cos α cos θ_l')                  (small source, §3)
 *   N         = D·H · Σ · Pr
 *   <L>/E     = D<S> r p T_l T_v / (4 n² cos θ_l' cos θ_v') · H <V>                      (§6)
 *   <L_1>/E   = cos α r <S> <V> T_l T_v / (A Σ cos θ_l cos θ_v')           (§5, mean over S, z)
 *   Var       = N <L_1>² E[s²] E[g²],  g = V(z)/<V>,  E[g²] = <V²>/<V>²                   (§7)
 * with V(z) the visibility of §4 (spk_visibility: e^{−zκ} in the independent reading, so that
 * <V> = (1 − e^{−Hκ})/(Hκ)). The air-side factors cos θ_l, T_l and T_v are `air`'s: the air
 * directions' own for the physical values, 1 for the LUT's reduced ones (SparkleAirFactors).
 * `depth_out` receives per channel the optical depth that shapes the sum (Hκ, or its equivalent
 * for shared occluders). Everything is 0 (and P0 = 1) where the geometry is not valid. */
SPK_FN void spk_texel_moments_factored(const SparkleParams* P, SparkleGeometry g, SparkleAirFactors air,
                                       real footprint, real* out, real* depth_out) {
    int c;
    for (c = 0; c < SPK_CH_QUANTILE; ++c) out[c] = RL(0.0);
    out[SPK_CH_P0] = RL(1.0);
    for (c = 0; c < 3; ++c) depth_out[c] = RL(0.0);
    if (!g.valid) return;
    real n = P->resin_index;
    real n2 = n * n;
    real t_l = air.t_l, t_v = air.t_v;
    real p = spk_tilt_density(P, g.beta);
    real A = P->source_solid_angle;
    real prob = p * A * air.light / (RL(4.0) * n2 * g.cos_alpha * g.cos_li);
    real count = P->flakes_per_area * footprint * prob;
    /* Opaque flakes under shared occluders: N counts the visible sparkles, N(1 − h); the mean
     * stays N_aligned·<L₁>, so one visible sparkle is <L₁>/(1 − h), and the variance
     * N(1 − h)·(<L₁>/(1 − h))²·E[Y²]; the sum's shape is looked up at Δ. */
    real hidden = RL(0.0), law[3] = {RL(1.0), RL(1.0), RL(1.0)};
    if (P->visible_fraction) spk_visible_law(P, g.separation, &hidden, law);
    real visible = RL(1.0) - hidden;
    out[SPK_CH_N] = count * visible;
    out[SPK_CH_P0] = exp(-out[SPK_CH_N]);
    real attenuation = RL(1.0), second = RL(1.0), depth = RL(0.0);
    for (c = 0; c < 3; ++c) {
        real r = spk_flake_reflectance(P, c, g.cos_alpha);
        if (P->visible_fraction) { /* metal: every channel the same; the table shapes the sum */
            if (c == 0) attenuation = spk_shared_visibility(P, g.separation);
        } else {
            depth = spk_visibility(P, spk_extinction_factor(P, c, g.cos_li), spk_extinction_factor(P, c, g.cos_vi),
                                   g.separation, &attenuation, &second);
        }
        real mean = P->flakes_per_area * P->mean_flake_area * r * p * t_l * t_v * attenuation /
                    (RL(4.0) * n2 * g.cos_li * g.cos_vi);
        real sparkle = g.cos_alpha * r * P->mean_flake_area * attenuation * t_l * t_v /
                       (A * footprint * air.light * g.cos_vi);
        real g2 = second / (attenuation * attenuation);
        out[SPK_CH_MEAN + c] = mean;
        out[SPK_CH_SPARKLE + c] = sparkle / visible;
        if (P->visible_fraction) {
            out[SPK_CH_VAR + c] = visible > RL(0.0) ? count * sparkle * sparkle * law[0] / visible : RL(0.0);
            depth_out[c] = g.separation;
        } else {
            out[SPK_CH_VAR + c] = count * sparkle * sparkle * P->size_moment[2] * g2;
            depth_out[c] = depth;
        }
    }
}

/* The physical moments: the air factors of g's own air directions. */
SPK_FN void spk_texel_moments(const SparkleParams* P, SparkleGeometry g, real footprint, real* out, real* depth_out) {
    SparkleAirFactors air;
    air.light = g.cos_l;
    air.t_l = spk_transmittance(P->resin_index, g.cos_l);
    air.t_v = spk_transmittance(P->resin_index, g.cos_v);
    spk_texel_moments_factored(P, g, air, footprint, out, depth_out);
}

/* The source disk's quadrature over its part above the horizon (spk_disk_moments, the LUT's light
 * table): rings of equal solid angle around the disk's centre l (midpoints in the versine 1 − cos r)
 * times `azimuths` points on each. Where the horizon cuts the disk (the centre's elevation e below
 * ρ, i.e. 1 − cos e below the disk's versine) the rings are split at r = e: `rings` whole rings
 * inside, 2·`rings` arcs outside (below), each arc's azimuths spread over its part above the horizon,
 * |ψ − ψ_up| < γ with cos γ = −cos r sin e / (sin r cos e) (where the ring meets the horizon; ψ_up
 * the azimuth of the zenith in the frame t1, t2). No node falls below the horizon and the cut is
 * exact in azimuth, so what is left is a (r − e)^{3/2} kink at the split (the nodes that fell
 * below had put up to 0.9 % into N and 2.2 % into var of clipped texels). Ring `ring` < spk_disk_rings(), azimuth
 * `az` < `azimuths`: writes the direction s and returns its solid angle. */
SPK_FN real spk_disk_cut(real lz, real cos_e) { return lz * lz / (RL(1.0) + cos_e); } /* 1 − cos e */
SPK_FN int spk_disk_rings(real lz, real versine, int rings) {
    return spk_disk_cut(lz, sqrt(fmax(RL(1.0) - lz * lz, RL(0.0)))) < versine ? 3 * rings : rings;
}
SPK_FN real spk_disk_node(const real* l, const real* t1, const real* t2, real versine, int rings, int azimuths,
                          int ring, int az, real* s) {
    real cos_e = sqrt(fmax(RL(1.0) - l[2] * l[2], RL(0.0)));
    real cut = spk_disk_cut(l[2], cos_e), hi = cut < versine ? cut : versine;
    real psi = RL(6.283185307179586) * ((real)az + RL(0.5)) / (real)azimuths, cr, sr, d_omega;
    if (ring < rings) {
        real ver = hi * ((real)ring + RL(0.5)) / (real)rings;
        cr = RL(1.0) - ver;
        sr = sqrt(ver * (RL(2.0) - ver));
        d_omega = RL(6.283185307179586) * hi / (real)(rings * azimuths);
    } else {
        /* the arcs, by two-point Gauss–Legendre in r on each of `rings` intervals: near a centre on
         * the horizon the arcs' integral grows as sin²r (cos θ_s ∝ sin r), which midpoints in r
         * put 1/(4·rings²) off (0.35 % at 8) and midpoints in the versine, where it is not
         * smooth, worse */
        real e = atan2(l[2], cos_e), rho = RL(2.0) * asin(sqrt(RL(0.5) * versine));
        int node = ring - rings;
        real r = e + (rho - e) * ((real)(node / 2) + RL(0.5) + (node % 2 ? RL(0.5) : RL(-0.5)) * RL(0.5773502691896258)) /
                         (real)rings;
        cr = cos(r);
        sr = sin(r);
        real arc = acos(fmin(fmax(-cr * l[2] / fmax(sr * cos_e, RL(1e-30)), RL(-1.0)), RL(1.0)));
        /* on the arc two-point Gauss–Legendre too (pairs of azimuths; midpoints if they are odd):
         * the integrand goes to 0 as cos²θ_s at its ends, it is not periodic on the arc */
        real t = azimuths % 2 ? ((real)az + RL(0.5)) / (real)azimuths
                              : ((real)(az / 2) + RL(0.5) + (az % 2 ? RL(0.5) : RL(-0.5)) * RL(0.5773502691896258)) /
                                    (real)(azimuths / 2);
        psi = atan2(t2[2], t1[2]) + arc * (RL(2.0) * t - RL(1.0));
        d_omega = arc * sr * (rho - e) / (real)(rings * azimuths);
    }
    real cp = cos(psi), sp = sin(psi);
    s[0] = cr * l[0] + sr * (cp * t1[0] + sp * t2[0]);
    s[1] = cr * l[1] + sr * (cp * t1[1] + sp * t2[1]);
    s[2] = cr * l[2] + sr * (cp * t1[2] + sp * t2[2]);
    return d_omega;
}

/* A source too large for §3's small-source formula (an overcast sky; chosen in make_params):
 * a uniform disk of angular radius ρ around l, each of its directions s a small source of its own.
 * With E = L_src ∫ cos θ_s dω_s the irradiance of the whole disk, §3, §5 and §6 integrate to
 *   N       = D·H·Σ ∫ p(h'_s) cos θ_s / (4 n² cos α_s cos θ_s') dω_s        (exact: no Jacobian
 *             is linearised, p is not taken constant over the disk)
 *   <L>/E   = ∫ f(s, v) cos θ_s dω_s / ∫ cos θ_s dω_s,  f the flake BRDF of §6 at s
 *   Var/E²  = D·H·Σ ∫ w(s) <L₁(s)>² E[s²] E[g_s²] dω_s / (∫ cos θ_s dω_s)²,  w the integrand of N,
 *             <L₁(s)> = T_s r(α_s) T_v <e^{−zκ_s}> <S> cos α_s / (Σ cos θ_v')  per unit radiance
 * and the optical depth that shapes the sum is w-weighted. Parts of the disk below the horizon
 * do not light the paint. Quadrature: `source_rings` rings of equal solid angle (midpoints in
 * 1 − cos r) times `source_azimuths` azimuths around l. l is the disk's centre in air, v the view
 * direction in the resin (refracted), T_v its transmittance `t_v` (1 for the LUT's reduced values).
 * `transmittance` receives the disk's light transmittances τ₁ = ∫T_s cos θ_s dω / ∫cos θ_s dω and
 * τ₂ (T_s² alike) over its part above the horizon: the light factors of docs/lut-format.md §5. */
SPK_FN void spk_disk_moments(const SparkleParams* P, const real* l, const real* v, real t_v, real footprint,
                             real* out, real* depth_out, real* transmittance) {
    int c, ring, az;
    for (c = 0; c < SPK_CH_QUANTILE; ++c) out[c] = RL(0.0);
    out[SPK_CH_P0] = RL(1.0);
    for (c = 0; c < 3; ++c) depth_out[c] = RL(0.0);
    if (v[2] <= RL(0.0) || l[2] < RL(0.0)) return;
    real n = P->resin_index, n2 = n * n;
    real t1[3], t2[3];
    spk_orthonormal_frame(l, t1, t2);
    real irradiance = RL(0.0), prob = RL(0.0), mean[3], second[3], depth_w[3], tau1 = RL(0.0), tau2 = RL(0.0);
    transmittance[0] = transmittance[1] = RL(0.0);
    for (c = 0; c < 3; ++c) mean[c] = second[c] = depth_w[c] = RL(0.0);
    int rings = spk_disk_rings(l[2], P->source_versine, P->source_rings);
    for (ring = 0; ring < rings; ++ring) {
        for (az = 0; az < P->source_azimuths; ++az) {
            real s[3], si[3];
            real d_omega = spk_disk_node(l, t1, t2, P->source_versine, P->source_rings, P->source_azimuths, ring, az, s);
            real sz = s[2];
            if (sz <= RL(0.0)) continue;
            spk_refract_in(n, s, si);
            SparkleGeometry g = spk_geometry_resin(n, si, v);
            real t_s = spk_transmittance(n, sz);
            real p = spk_tilt_density(P, g.beta);
            real w = p * sz / (RL(4.0) * n2 * g.cos_alpha * g.cos_li) * d_omega;
            real hidden = RL(0.0), law[3] = {RL(1.0), RL(1.0), RL(1.0)};
            if (P->visible_fraction) spk_visible_law(P, g.separation, &hidden, law);
            irradiance += sz * d_omega;
            tau1 += t_s * sz * d_omega;
            tau2 += t_s * t_s * sz * d_omega;
            prob += w * (RL(1.0) - hidden); /* visible sparkles */
            real attenuation = RL(1.0), visible2 = RL(1.0), depth = RL(0.0);
            for (c = 0; c < 3; ++c) {
                real r = spk_flake_reflectance(P, c, g.cos_alpha);
                if (P->visible_fraction) {
                    if (c == 0) attenuation = spk_shared_visibility(P, g.separation);
                } else {
                    depth = spk_visibility(P, spk_extinction_factor(P, c, g.cos_li),
                                           spk_extinction_factor(P, c, g.cos_vi), g.separation, &attenuation,
                                           &visible2);
                }
                mean[c] += P->flakes_per_area * P->mean_flake_area * r * p * t_s * t_v * attenuation /
                           (RL(4.0) * n2 * g.cos_li * g.cos_vi) * sz * d_omega;
                real one = t_s * r * t_v * attenuation * P->mean_flake_area * g.cos_alpha / (footprint * g.cos_vi);
                if (P->visible_fraction) {
                    second[c] += hidden < RL(1.0) ? w * one * one * law[0] / (RL(1.0) - hidden) : RL(0.0);
                    depth_w[c] += w * (RL(1.0) - hidden) * g.separation;
                } else {
                    second[c] += w * one * one * P->size_moment[2] * visible2 / (attenuation * attenuation);
                    depth_w[c] += w * depth;
                }
            }
        }
    }
    if (irradiance <= RL(0.0)) return;
    transmittance[0] = tau1 / irradiance;
    transmittance[1] = tau2 / irradiance;
    real count = P->flakes_per_area * footprint * prob;
    out[SPK_CH_N] = count;
    out[SPK_CH_P0] = exp(-count);
    for (c = 0; c < 3; ++c) {
        out[SPK_CH_MEAN + c] = mean[c] / irradiance;
        out[SPK_CH_SPARKLE + c] = count > RL(0.0) ? out[SPK_CH_MEAN + c] / count : RL(0.0);
        out[SPK_CH_VAR + c] = P->flakes_per_area * footprint * second[c] / (irradiance * irradiance);
        depth_out[c] = prob > RL(0.0) ? depth_w[c] / prob : RL(0.0);
    }
}

/* The same with v in air, physical. */
SPK_FN void spk_texel_moments_extended(const SparkleParams* P, const real* l, const real* v, real footprint, real* out,
                                       real* depth_out) {
    real vi[3];
    spk_refract_in(P->resin_index, v, vi);
    real transmittance[2];
    spk_disk_moments(P, l, vi, v[2] > RL(0.0) ? spk_transmittance(P->resin_index, v[2]) : RL(0.0), footprint, out,
                     depth_out, transmittance);
}

/* E[Y^k] of one sparkle in units of the mean sparkle, k = 2 … 4, at the shape coordinate `depth`:
 * Y = s·g, size and depth independent, E[g^k] = <e^{−kzκ}> / <e^{−zκ}>^k; for opaque flakes under
 * shared occluders (coordinate Δ) the simulated law's moments (spk_visible_law). */
SPK_FN real spk_sparkle_moment(const SparkleParams* P, int k, real depth) {
    if (P->visible_fraction) {
        real hidden, law[3];
        spk_visible_law(P, depth, &hidden, law);
        return law[k - 2];
    }
    real a = spk_depth_mean(depth);
    real gk = spk_depth_mean((real)k * depth);
    int i;
    for (i = 0; i < k; ++i) gk /= a;
    return P->size_moment[k] * gk;
}

/* E[Y²], E[Y³], E[Y⁴] at once: under shared occluders one evaluation of the visible law instead
 * of one per moment; each the value spk_sparkle_moment gives. */
SPK_FN void spk_sparkle_moments(const SparkleParams* P, real depth, real* moment) {
    int k;
    if (P->visible_fraction) {
        real hidden;
        spk_visible_law(P, depth, &hidden, moment);
        return;
    }
    for (k = 2; k <= 4; ++k) moment[k - 2] = spk_sparkle_moment(P, k, depth);
}

/* The probability levels of the stored quantiles (docs/lut-format.md §5; quantile_levels() on the
 * host, which a test holds them to) and the standard normal quantiles of those doubles, the
 * doubles nearest them (40-digit arithmetic). Constants of the format, not parameters: the parameter block
 * keeps its room for the paint's tables. */
SPK_FN real spk_quantile_level(int i) {
    const real u[SPK_QUANTILES] = {RL(0.0001), RL(0.001), RL(0.01), RL(0.03), RL(0.06), RL(0.1), RL(0.15),
                                   RL(0.2),    RL(0.3),   RL(0.4),  RL(0.5),  RL(0.6),  RL(0.7), RL(0.8),
                                   RL(0.9),    RL(0.95),  RL(0.98), RL(0.995), RL(0.999), RL(0.9999)};
    return u[i];
}
SPK_FN real spk_quantile_z(int i) {
    const real z[SPK_QUANTILES] = {RL(-3.7190164854556804), RL(-3.0902323061678136), RL(-2.326347874040841), RL(-1.8807936081512509),
                                   RL(-1.5547735945968535), RL(-1.2815515655446004), RL(-1.0364333894937896), RL(-0.8416212335729142),
                                   RL(-0.5244005127080408), RL(-0.2533471031357997), RL(0.0), RL(0.2533471031357997),
                                   RL(0.5244005127080407), RL(0.8416212335729144), RL(1.2815515655446006), RL(1.6448536269514722),
                                   RL(2.0537489106318225), RL(2.5758293035489004), RL(3.090232306167813), RL(3.7190164854557084)};
    return z[i];
}

/* Mean of the distribution an engine samples from quantiles q at levels u (docs/lut-format.md):
 * the quantile function is linear between nodes and constant beyond the first and last,
 * E = q₀u₀ + Σ (u_{i+1} − u_i)(q_i + q_{i+1})/2 + q_last (1 − u_last). */
SPK_FN real spk_sampled_mean(const real* u, const real* q) {
    int i;
    real mean = q[0] * u[0] + q[SPK_QUANTILES - 1] * (RL(1.0) - u[SPK_QUANTILES - 1]);
    for (i = 0; i + 1 < SPK_QUANTILES; ++i) mean += RL(0.5) * (u[i + 1] - u[i]) * (q[i] + q[i + 1]);
    return mean;
}

/* Scale quantiles q so that the engine's piecewise-linear sampling has exactly the mean
 * E[X | K≥1] = N / (1 − e^{−N}), which keeps E[L_pixel] = L_paint (§7) despite the finite nodes. */
SPK_FN void spk_scale_to_conditional_mean(real count, real* q) {
    int i;
    real levels[SPK_QUANTILES];
    for (i = 0; i < SPK_QUANTILES; ++i) levels[i] = spk_quantile_level(i);
    real sampled = spk_sampled_mean(levels, q);
    if (!(sampled > RL(0.0))) return; /* all zero: nothing to scale */
    real scale = RL(1.0) / (spk_depth_mean(count) * sampled);
    for (i = 0; i < SPK_QUANTILES; ++i) q[i] *= scale;
}

/* Quantiles of X = Σ_{k≤K} Y_k given K ≥ 1, in units of the mean sparkle, by the central limit:
 * X ≈ Normal(N, N E[Y²]); its error is the skewness term of Cornish–Fisher, ~ γ₁(z² − 1)/6. */
SPK_FN void spk_sum_gaussian_of(real count, real m2, real* q) {
    int i;
    real sigma = sqrt(count * m2);
    for (i = 0; i < SPK_QUANTILES; ++i) q[i] = fmax(count + sigma * spk_quantile_z(i), RL(0.0));
    spk_scale_to_conditional_mean(count, q);
}
SPK_FN void spk_sum_gaussian(const SparkleParams* P, real count, real depth, real* q) {
    spk_sum_gaussian_of(count, spk_sparkle_moment(P, 2, depth), q);
}

/* Skew- and kurtosis-corrected: Cornish–Fisher from the compound-Poisson cumulants κ_j = N E[Y^j]
 * (standardised: γ₁ = κ₃/κ₂^{3/2}, γ₂ = κ₄/κ₂²); its error falls as 1/N. */
SPK_FN void spk_sum_cornish_fisher_of(real count, const real* moment, real* q) {
    int i;
    if (!(count > RL(0.0))) { /* no cumulants to expand (the bake serves N = 0 from the table) */
        for (i = 0; i < SPK_QUANTILES; ++i) q[i] = RL(0.0);
        return;
    }
    real m2 = moment[0], m3 = moment[1], m4 = moment[2];
    real sigma = sqrt(count * m2);
    real skew = m3 / (m2 * sqrt(m2 * count)), kurt = m4 / (m2 * m2 * count);
    for (i = 0; i < SPK_QUANTILES; ++i) {
        real z = spk_quantile_z(i), z2 = z * z;
        real w = z + (z2 - RL(1.0)) * skew / RL(6.0) + (z2 * z - RL(3.0) * z) * kurt / RL(24.0) -
                 (RL(2.0) * z2 * z - RL(5.0) * z) * skew * skew / RL(36.0);
        q[i] = fmax(count + sigma * w, RL(0.0));
    }
    spk_scale_to_conditional_mean(count, q);
}
SPK_FN void spk_sum_cornish_fisher(const SparkleParams* P, real count, real depth, real* q) {
    real moment[3] = {RL(0.0), RL(0.0), RL(0.0)};
    if (count > RL(0.0)) spk_sparkle_moments(P, depth, moment);
    spk_sum_cornish_fisher_of(count, moment, q);
}

/* Bilinear lookup in (ln N, coordinate) of a table of quantiles divided by their sampled mean,
 * laid out [column][row][quantile], rows ln N = log_n_min + r·log_n_step, columns
 * coordinate_min + c·coordinate_step, both clamped to the table; times E[X | K ≥ 1] = N/(1 − e^{−N}),
 * so the result has the conditional mean exactly. The bake's exact-law table (spk_sum_exact_table)
 * and the LUT's shape table that the consumer and the shaders read per pixel (docs/lut-format.md §5)
 * are both read this way. */
SPK_FN void spk_shape_table_quantiles(SPK_GLOBAL const float* table, int rows, int columns, real log_n_min,
                                      real log_n_step, real coordinate_min, real coordinate_step, real count,
                                      real coordinate, real* q) {
    int i;
    real x = (log(fmax(count, RL(1e-30))) - log_n_min) / log_n_step;
    x = fmin(fmax(x, RL(0.0)), (real)(rows - 1));
    int i0 = (int)floor(x);
    if (i0 > rows - 2) i0 = rows - 2;
    if (i0 < 0) i0 = 0;
    real fx = rows > 1 ? x - (real)i0 : RL(0.0);
    int i1 = rows > 1 ? i0 + 1 : i0;
    real y = columns > 1 ? (coordinate - coordinate_min) / coordinate_step : RL(0.0);
    y = fmin(fmax(y, RL(0.0)), (real)(columns - 1));
    int j0 = (int)floor(y);
    if (j0 > columns - 2) j0 = columns - 2;
    if (j0 < 0) j0 = 0;
    real fy = columns > 1 ? y - (real)j0 : RL(0.0);
    int j1 = columns > 1 ? j0 + 1 : j0;
    int stride = SPK_QUANTILES, row = rows * SPK_QUANTILES;
    real conditional_mean = RL(1.0) / spk_depth_mean(count); /* N / (1 − e^{−N}) */
    for (i = 0; i < SPK_QUANTILES; ++i) {
        real a = (real)table[j0 * row + i0 * stride + i], b = (real)table[j0 * row + i1 * stride + i];
        real c = (real)table[j1 * row + i0 * stride + i], d = (real)table[j1 * row + i1 * stride + i];
        real lo = a + (b - a) * fx, hi = c + (d - c) * fx;
        q[i] = (lo + (hi - lo) * fy) * conditional_mean;
    }
}

/* The exact law (lattice FFT of the characteristic function, once per bake: shape_table.cpp),
 * bilinear in (ln N, Hκ) between the table's rows and columns; the table stores quantiles divided
 * by their sampled mean (smooth in ln N), so the result has the conditional mean exactly. Below
 * the first row (N = 1e-4) the law is that of one sparkle to O(N) and the first row serves. */
SPK_FN void spk_sum_exact_table(const SparkleParams* P, SPK_GLOBAL const float* shape, real count,
                                real depth, real* q) {
    spk_shape_table_quantiles(shape, P->shape_n_count, P->shape_depth_count, P->shape_log_n_min,
                              P->shape_log_n_step, P->shape_depth_min, P->shape_depth_step, count, depth, q);
}

/* The cheapest law that meets the bake's tolerance at this N (the table's build measured each
 * against the exact law: shape_table.cpp): the Gaussian from gaussian_switch_count, Cornish–Fisher
 * above the table's last row, the exact table below it. */
SPK_FN real spk_sum_table_n_max(const SparkleParams* P) {
    return exp(P->shape_log_n_min + P->shape_log_n_step * (real)(P->shape_n_count - 1));
}
SPK_FN int spk_sum_method_given(const SparkleParams* P, real n_max, real count) {
    if (count >= P->gaussian_switch_count) return SPK_SUM_GAUSSIAN;
    if (count > n_max) return SPK_SUM_CORNISH_FISHER;
    return SPK_SUM_EXACT_TABLE;
}
SPK_FN int spk_sum_method(const SparkleParams* P, real count) {
    return spk_sum_method_given(P, spk_sum_table_n_max(P), count);
}

/* What a texel's levels share in their sums' laws (the footprint scales N alone): the shape
 * coordinate, the table's last N and, once a level's law needs them, the sparkle's moments at that
 * coordinate, computed once for all the levels instead of once for each. */
typedef struct {
    real depth;      /* the shape coordinate */
    real n_max;      /* N of the exact table's last row */
    real moment[3];  /* E[Y²], E[Y³], E[Y⁴], once have_moments */
    int have_moments;
} SparkleSumShared;
SPK_FN SparkleSumShared spk_sum_shared(const SparkleParams* P, real depth) {
    SparkleSumShared s;
    s.depth = depth;
    s.n_max = spk_sum_table_n_max(P);
    s.moment[0] = s.moment[1] = s.moment[2] = RL(0.0);
    s.have_moments = 0;
    return s;
}

/* Quantiles of the sum given K ≥ 1 at count N by the law spk_sum_method chooses; returns its code. */
SPK_FN int spk_sum_quantiles_shared(const SparkleParams* P, SPK_GLOBAL const float* shape, real count,
                                    SparkleSumShared* s, real* q) {
    int method = spk_sum_method_given(P, s->n_max, count);
    if (method == SPK_SUM_EXACT_TABLE) {
        spk_sum_exact_table(P, shape, count, s->depth, q);
        return method;
    }
    if (!s->have_moments) {
        spk_sparkle_moments(P, s->depth, s->moment);
        s->have_moments = 1;
    }
    if (method == SPK_SUM_GAUSSIAN) spk_sum_gaussian_of(count, s->moment[0], q);
    else spk_sum_cornish_fisher_of(count, s->moment, q);
    return method;
}
SPK_FN int spk_sum_quantiles(const SparkleParams* P, SPK_GLOBAL const float* shape, real count,
                             real depth, real* q) {
    SparkleSumShared s = spk_sum_shared(P, depth);
    return spk_sum_quantiles_shared(P, shape, count, &s, q);
}

/* The small-source formula's relative error at one (light, view) pair, from the curvature of the
 * integrand of N over the source disk: over a disk of radius ρ the mean of a smooth w is
 * w(l) + (ρ²/8)∇²w + O(ρ⁴), and on the disk's tangent plane the five-point stencil gives
 * ∇²w ≈ (Σ± w(l ± ρ t_i) − 4 w(l))/ρ², so the error is ≈ |Σ± w − 4 w(l)| / (8 w(l)), with
 * w(s) = p(h'_s) cos θ_s / (cos α_s cos θ_s') (§3 up to constants) and w = 0 below the horizon,
 * which also catches a disk cut by the horizon. For opaque flakes under shared occluders N also
 * has the visible share 1 − h(Δ_s), whose kink at Δ = 0 (the hot spot of a retro-reflecting pair)
 * the disk averages to first order: the same stencil on it, ×4/3 (for a cone the stencil gives
 * ¾ of the disk's mean), is added to the estimate rather than combined with w's, whose curvature
 * can cancel it in the stencil but not in the disk (the small-source formula was 0.2 % off at a
 * retro-reflecting pair under a 2° source while the combined stencil estimated 0.02 %). l in air,
 * v in the resin. */
SPK_FN real spk_source_w(const SparkleParams* P, real sx, real sy, real sz, const real* v, real* visible) {
    *visible = RL(1.0);
    if (sz <= RL(0.0)) return RL(0.0);
    real s[3] = {sx, sy, sz}, si[3];
    spk_refract_in(P->resin_index, s, si);
    SparkleGeometry g = spk_geometry_resin(P->resin_index, si, v);
    if (P->visible_fraction) {
        real hidden, law[3];
        spk_visible_law(P, g.separation, &hidden, law);
        *visible = RL(1.0) - hidden;
    }
    return spk_tilt_density(P, g.beta) * sz / (g.cos_alpha * g.cos_li);
}
SPK_FN real spk_small_source_error(const SparkleParams* P, const real* l, const real* v) {
    real t1[3], t2[3], sum = RL(0.0), sum_visible = RL(0.0), visible0, visible;
    int i;
    spk_orthonormal_frame(l, t1, t2);
    real vers = P->source_versine, cr = RL(1.0) - vers, sr = sqrt(vers * (RL(2.0) - vers));
    real w0 = spk_source_w(P, l[0], l[1], l[2], v, &visible0);
    for (i = 0; i < 4; ++i) {
        real a = (i == 0) ? RL(1.0) : (i == 1 ? RL(-1.0) : RL(0.0));
        real b = (i == 2) ? RL(1.0) : (i == 3 ? RL(-1.0) : RL(0.0));
        sum += spk_source_w(P, cr * l[0] + sr * (a * t1[0] + b * t2[0]), cr * l[1] + sr * (a * t1[1] + b * t2[1]),
                            cr * l[2] + sr * (a * t1[2] + b * t2[2]), v, &visible);
        sum_visible += visible;
    }
    if (!(w0 > RL(0.0))) return sum > RL(0.0) ? RL(1.0) : RL(0.0);
    real error = fabs(sum - RL(4.0) * w0) / (RL(8.0) * w0);
    if (visible0 > RL(0.0)) error += fabs(sum_visible - RL(4.0) * visible0) / (RL(6.0) * visible0);
    return error;
}
SPK_FN int spk_needs_disk(const SparkleParams* P, const real* l, const real* v) {
    return P->source_rings > 0 &&
           (P->source_error_max < RL(0.0) || spk_small_source_error(P, l, v) > P->source_error_max);
}

/* The level-0 moments (channels N … var) at the air directions l, v, physical (air factors
 * included), and the optical depths that shape the sum; every level follows from them
 * (spk_level_statistics, with light factor 1). The cheaper source treatment that meets
 * source_error_max serves: returns 0 for §3's small-source formula, 1 for the integral over the
 * disk (the SPK_CH_SOURCE channel). `sparkle check` calls it at any direction. */
SPK_FN int spk_direction_moments(const SparkleParams* P, const real* l, const real* v, real* base, real* depth) {
    real n = P->resin_index, vi[3];
    spk_refract_in(n, v, vi);
    if (spk_needs_disk(P, l, vi)) {
        real transmittance[2];
        spk_disk_moments(P, l, vi, spk_transmittance(n, v[2]), P->base_footprint, base, depth, transmittance);
        return 1;
    }
    spk_texel_moments(P, spk_geometry(n, l[0], l[1], l[2], v[0], v[1], v[2]), P->base_footprint, base, depth);
    return 0;
}

/* The same, reduced (divided by the air factors of docs/lut-format.md §5), at the cell centre of angular texel
 * a = (k·res_d + j)·res_h + i: what the LUT stores. `light` receives c_l, by which N̂ is multiplied
 * to give the texel's N for its law (0 beyond the critical cone). Small-source texels are the
 * resin-side functions themselves, there and beyond the cone. Disk-integrated ones (the disk's
 * parts in air) are divided by the factors at the disk's centre; beyond the cone, where l' has no
 * air direction, they take the value at elevation ρ (l of the same azimuth) carried along the
 * small-source function (below), and they serve there only where the disk would be needed 2ρ
 * above the horizon. */
SPK_FN int spk_angular_moments(const SparkleParams* P, int a, real* base, real* depth, real* light) {
    int i = a % P->res_theta_h;
    int rest = a / P->res_theta_h;
    int j = rest % P->res_theta_d;
    int k = rest / P->res_theta_d;
    real n = P->resin_index;
    real li[3], vi[3], l[3];
    spk_texel_resin_directions(n, spk_params_axes(P), i, j, k, li, vi);
    SparkleGeometry g = spk_geometry_resin(n, li, vi);
    real cos_l = g.cos_l;
    int disk;
    if (cos_l > RL(0.0)) {
        l[0] = n * li[0];
        l[1] = n * li[1];
        l[2] = cos_l;
        disk = spk_needs_disk(P, l, vi);
        *light = spk_source_cosine(spk_sin2_rho(P), cos_l);
    } else {
        /* beyond the cone: the azimuth of l' at elevation 2ρ (the disk and the stencil's points
         * wholly above the horizon) to choose the treatment, the horizon itself to evaluate the disk */
        real rho_cos = RL(1.0) - P->source_versine, rho_sin = sqrt(spk_sin2_rho(P));
        real up_cos = rho_cos * rho_cos - rho_sin * rho_sin, up_sin = RL(2.0) * rho_sin * rho_cos;
        real axy = sqrt(li[0] * li[0] + li[1] * li[1]);
        real ex = axy > RL(0.0) ? li[0] / axy : RL(1.0), ey = axy > RL(0.0) ? li[1] / axy : RL(0.0);
        real up[3] = {ex * up_cos, ey * up_cos, up_sin};
        disk = P->source_rings > 0 && (P->source_error_max < RL(0.0) || spk_needs_disk(P, up, vi));
        l[0] = ex * rho_cos; /* the disk evaluated at elevation ρ: wholly above, touching the horizon */
        l[1] = ey * rho_cos;
        l[2] = rho_sin;
        *light = RL(0.0);
    }
    if (disk) {
        real transmittance[2];
        spk_disk_moments(P, l, vi, RL(1.0), P->base_footprint, base, depth, transmittance);
        /* reduced by c_l and the disk's own transmittances τ₁, τ₂ (its quadrature's) */
        real c = spk_source_cosine(spk_sin2_rho(P), l[2]), t1 = transmittance[0], t2 = transmittance[1];
        int ch;
        if (c > RL(0.0) && t1 > RL(0.0) && t2 > RL(0.0)) {
            base[SPK_CH_N] /= c;
            for (ch = 0; ch < 3; ++ch) {
                base[SPK_CH_MEAN + ch] /= t1;
                base[SPK_CH_SPARKLE + ch] *= c / t1;
                base[SPK_CH_VAR + ch] *= c / t2;
            }
        }
        if (cos_l <= RL(0.0)) {
            /* Beyond the cone the disk's value at elevation ρ (same azimuth; not at the horizon,
             * where the float and double quadratures keep different slivers of the cut disk) is
             * carried along the small-source formula's resin-side function: times the ratio of that
             * function at l' to it at the refracted anchor (the additive difference for the depths),
             * so that the continuation follows the flake law's variation instead of staying flat. */
            real edge[3];
            spk_refract_in(n, l, edge);
            real at[SPK_CH_QUANTILE], at_depth[3], rim[SPK_CH_QUANTILE], rim_depth[3];
            spk_texel_moments_factored(P, g, spk_no_air_factors(), P->base_footprint, at, at_depth);
            spk_texel_moments_factored(P, spk_geometry_resin(n, edge, vi), spk_no_air_factors(), P->base_footprint,
                                       rim, rim_depth);
            for (ch = 0; ch < SPK_CH_QUANTILE; ++ch)
                if (ch != SPK_CH_P0 && rim[ch] > RL(0.0)) base[ch] *= at[ch] / rim[ch];
            for (ch = 0; ch < 3; ++ch) depth[ch] = fmax(depth[ch] + at_depth[ch] - rim_depth[ch], RL(0.0));
        }
        return 1;
    }
    spk_texel_moments_factored(P, g, spk_no_air_factors(), P->base_footprint, base, depth);
    return 0;
}

/* What a texel's levels share, from its optical depths: the luminance-weighted depth shapes the sum. */
SPK_FN SparkleSumShared spk_level_shared(const SparkleParams* P, const real* depth) {
    return spk_sum_shared(P, P->luminance_weight[0] * depth[0] + P->luminance_weight[1] * depth[1] +
                                 P->luminance_weight[2] * depth[2]);
}

/* Level `level` from the level-0 moments: the footprint is ×4^level, so N ×4^level, <L₁> and the
 * variance (N <L₁>²) ÷4^level, <L> and the optical depth unchanged; then the sum's quantiles, at the
 * texel's own N = N̂·`light` (1 for physical moments), as P0 = e^{−N}. A bake computes `shared`
 * once per texel (spk_level_shared) for all its levels; spk_level_statistics, for one level. */
SPK_FN void spk_level_statistics_shared(const SparkleParams* P, SPK_GLOBAL const float* shape, const real* base,
                                        int source, int level, real light, SparkleSumShared* shared, real* out) {
    int c, lv;
    real scale = RL(1.0);
    for (lv = 0; lv < level; ++lv) scale *= RL(4.0);
    out[SPK_CH_N] = base[SPK_CH_N] * scale;
    real count = out[SPK_CH_N] * light;
    out[SPK_CH_P0] = exp(-count);
    for (c = 0; c < 3; ++c) {
        out[SPK_CH_MEAN + c] = base[SPK_CH_MEAN + c];
        out[SPK_CH_SPARKLE + c] = base[SPK_CH_SPARKLE + c] / scale;
        out[SPK_CH_VAR + c] = base[SPK_CH_VAR + c] / scale;
    }
    out[SPK_CH_METHOD] = (real)spk_sum_quantiles_shared(P, shape, count, shared, out + SPK_CH_QUANTILE);
    out[SPK_CH_SOURCE] = (real)source;
    out[SPK_CH_SHAPE] = shared->depth;
}
SPK_FN void spk_level_statistics(const SparkleParams* P, SPK_GLOBAL const float* shape, const real* base,
                                 const real* depth, int source, int level, real light, real* out) {
    SparkleSumShared shared = spk_level_shared(P, depth);
    spk_level_statistics_shared(P, shape, base, source, level, light, &shared, out);
}

/* All statistics of one texel, the flattened index t = level·(res_φ·res_d·res_h) + angular index. */
SPK_FN void spk_evaluate_texel(const SparkleParams* P, SPK_GLOBAL const float* shape, int t, real* out) {
    int per_level = P->res_theta_h * P->res_theta_d * P->res_phi_d;
    real base[SPK_CH_QUANTILE], depth[3], light;
    int source = spk_angular_moments(P, t % per_level, base, depth, &light);
    spk_level_statistics(P, shape, base, depth, source, t / per_level, light, out);
}
