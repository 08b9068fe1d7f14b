// SPDX-License-Identifier: Apache-2.0
// The model's closed-form checks (docs/model.md §4, §6, §9) on the host's double-precision reference:
// the worked numbers, independence of <L> from A and Σ, N ∝ A·Σ, reciprocity, the thin and
// semi-infinite limits, and the single-scatter albedo of perfect horizontal mirrors: 1/2 in the
// independent reading of occlusion (the paper's), 1 with shared occluders (a dense layer of
// horizontal mirrors is a mirror); the shared reading's hot-spot and independent limits and its
// depth quadrature.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "sparkle/bake_setup.hpp"
#include "sparkle/paint_laws.hpp"
#include "sparkle/visible_fraction.hpp"
#include "test_support.hpp"

using namespace sparkle;
using Params = ref_double::SparkleParams;

namespace {

Params params_for(const BakeConfig& c) {
    ShapeTable flat;
    flat.n_count = 1;
    flat.depth_count = 1;
    return make_params<Params>(c, flat);
}

void direction(double theta_deg, double phi_deg, double out[3]) {
    double t = theta_deg * M_PI / 180, p = phi_deg * M_PI / 180;
    out[0] = std::sin(t) * std::cos(p);
    out[1] = std::sin(t) * std::sin(p);
    out[2] = std::cos(t);
}

struct Moments {
    double values[kChannelCount];
    double depth[3];
};

Moments moments(const Params& p, const double l[3], const double v[3], double footprint) {
    Moments m;
    auto g = ref_double::spk_geometry(p.resin_index, l[0], l[1], l[2], v[0], v[1], v[2]);
    ref_double::spk_texel_moments(&p, g, footprint, m.values, m.depth);
    return m;
}

constexpr int G = 1;  // the green channel

// The paper's reading of occlusion, whose closed forms §6 and §9 state.
BakeConfig independent() {
    BakeConfig c;
    c.occlusion = "independent";
    return c;
}

}  // namespace

// §9: n = 1.5, θ_l = θ_v = 45° in the specular plane, σ = 12°, the sun, d ~ N(15, 3) µm,
// 1.6e4 flakes/mm², H = 15 µm, Σ = 0.030 mm².
TEST(Model, WorkedNumbersOfSection9) {
    BakeConfig c = independent();
    Params p = params_for(c);
    double l[3], v[3];
    direction(45, 0, l);
    direction(45, 180, v);
    Moments m = moments(p, l, v, 0.030);
    EXPECT_NEAR(p.tilt_density_norm, 3.68, 0.01);         // p(0) sr⁻¹
    EXPECT_NEAR(p.source_solid_angle, 6.80e-5, 0.01e-5);  // A
    EXPECT_NEAR(p.flakes_per_area * 0.030, 480, 15);      // ≈ 490 flakes
    double pr = m.values[SPK_CH_N] / (p.flakes_per_area * 0.030);
    EXPECT_NEAR(pr, 2.5e-5, 0.1e-5);
    EXPECT_NEAR(m.values[SPK_CH_N], 0.012, 0.0006);
    EXPECT_NEAR(m.values[SPK_CH_MEAN + G], 0.21, 0.01);  // flake BRDF, sr⁻¹
    // One top-layer sparkle (z = 0, mean area) against a white diffuse surface, L = E/π.
    double top = m.values[SPK_CH_SPARKLE + G] / ref_double::spk_depth_mean(m.depth[G]);
    EXPECT_NEAR(top * 7.7e4, 7.9e6, 0.3e6);  // cd/m² at E = 7.7e4 lx
    EXPECT_NEAR(top * M_PI, 320, 15);
}

TEST(Model, MeanLuminanceIndependentOfSourceAndFootprintAndCountProportional) {
    BakeConfig c;
    double l[3], v[3];
    direction(35, 10, l);
    direction(50, 200, v);
    Params base = params_for(c);
    Moments ref = moments(base, l, v, 0.01);
    for (double diameter : {0.1, 0.533, 2.0}) {
        c.source_diameter = diameter;
        Params p = params_for(c);
        for (double footprint : {1e-3, 0.01, 10.0}) {
            Moments m = moments(p, l, v, footprint);
            for (int ch = 0; ch < 3; ++ch)
                EXPECT_NEAR(m.values[SPK_CH_MEAN + ch] / ref.values[SPK_CH_MEAN + ch], 1.0, 1e-12);
            double scale = p.source_solid_angle * footprint / (base.source_solid_angle * 0.01);
            EXPECT_NEAR(m.values[SPK_CH_N] / (ref.values[SPK_CH_N] * scale), 1.0, 1e-12);
            // N · <L_1> = <L>: the count and the single sparkle carry the same model.
            EXPECT_NEAR(m.values[SPK_CH_N] * m.values[SPK_CH_SPARKLE + G] / m.values[SPK_CH_MEAN + G], 1.0, 1e-12);
        }
    }
}

TEST(Model, ReciprocityOfMeanLuminance) {
    test::CounterRng rng(7);
    for (const char* kind : {"metal", "interference"}) {
        BakeConfig c;
        c.flake_kind = kind;
        Params p = params_for(c);
        for (uint32_t i = 0; i < 200; ++i) {
            double l[3], v[3];
            direction(85 * rng.uniform(1, i, 0), 360 * rng.uniform(1, i, 1), l);
            direction(85 * rng.uniform(1, i, 2), 360 * rng.uniform(1, i, 3), v);
            Moments a = moments(p, l, v, 0.01), b = moments(p, v, l, 0.01);
            for (int ch = 0; ch < 3; ++ch) {
                double x = a.values[SPK_CH_MEAN + ch], y = b.values[SPK_CH_MEAN + ch];
                EXPECT_NEAR(x, y, 1e-12 * std::fabs(x) + 1e-300) << kind << " pair " << i;
            }
        }
    }
}

// Semi-infinite opaque layer: <L>/E → r p T_l T_v / (8 n² cos θ_l' cos θ_v'), density drops out.
// Thin layer: <L>/E → D<S>H r p T T / (4 n² cos cos), linear in density.
TEST(Model, SemiInfiniteAndThinLayerLimits) {
    double l[3], v[3];
    direction(40, 0, l);
    direction(30, 170, v);
    auto limit = [&](const Params& p, double coverage, bool thick) {
        auto g = ref_double::spk_geometry(p.resin_index, l[0], l[1], l[2], v[0], v[1], v[2]);
        double n2 = p.resin_index * p.resin_index;
        double r = ref_double::spk_flake_reflectance(&p, G, g.cos_alpha);
        double t = (1 - ref_double::spk_fresnel_dielectric(g.cos_l, p.resin_index)) *
                   (1 - ref_double::spk_fresnel_dielectric(g.cos_v, p.resin_index));
        double pm = ref_double::spk_tilt_density(&p, g.beta);
        double base = r * pm * t / (4 * n2 * g.cos_li * g.cos_vi);
        return thick ? base / 2 : base * coverage;
    };
    for (double density : {1e5, 1e6}) {  // coverage ≈ 18 and 184: e^{−Hκ} negligible
        BakeConfig c = independent();
        c.flake_density = density;
        Params p = params_for(c);
        EXPECT_NEAR(moments(p, l, v, 0.01).values[SPK_CH_MEAN + G] / limit(p, 0, true), 1.0, 1e-12);
    }
    for (double density : {1.0, 10.0}) {  // coverage 1.8e-4, 1.8e-3: first-order correction Hκ/2
        BakeConfig c = independent();
        c.flake_density = density;
        Params p = params_for(c);
        double coverage = density * p.mean_flake_area;
        double ratio = moments(p, l, v, 0.01).values[SPK_CH_MEAN + G] / limit(p, coverage, false);
        EXPECT_NEAR(ratio, 1.0 - coverage, 2 * coverage * coverage) << density;  // 1 − Hκ/2, Hκ = 2·coverage
    }
}

// ∫ f cos θ_v dω_v over the view hemisphere, f = <L>/E with r = T = 1, for a semi-infinite layer of
// nearly horizontal mirrors (σ = 0.5°), is 1/2 for any incidence whose mirror lobe stays inside
// the escape cone (at 60° the internal angle is 35°, the critical angle 41.8°, 6.5σ away; near
// grazing light the lobe's edge is totally reflected back and the single-scatter albedo is less). r and T are divided out of the
// model's mean; the quadrature is a polar grid centred on the mirror direction, fine enough for
// the ≈ 2° wide peak, plus a coarse grid for the rest (which contributes nothing).
double mirror_albedo(BakeConfig c, double theta_l, int nr = 1500, int nphi = 720) {
    c.tilt_spread = 0.5;
    c.flake_density = 1e7;  // coverage ≈ 1800: semi-infinite
    Params p = params_for(c);
    {
        double l[3];
        direction(theta_l, 0, l);
        double mirror[3] = {-l[0], -l[1], l[2]};
        // Orthonormal frame around the mirror direction.
        double a[3] = {mirror[2], 0, -mirror[0]};  // ⟂ mirror in the xz plane
        double b[3] = {0, 1, 0};
        double sum = 0;
        const double radius = 25 * M_PI / 180;
        for (int ir = 0; ir < nr; ++ir) {
            double rho = (ir + 0.5) * radius / nr;
            for (int ip = 0; ip < nphi; ++ip) {
                double phi = (ip + 0.5) * 2 * M_PI / nphi;
                double v[3];
                for (int k = 0; k < 3; ++k)
                    v[k] = std::cos(rho) * mirror[k] + std::sin(rho) * (std::cos(phi) * a[k] + std::sin(phi) * b[k]);
                if (v[2] <= 0) continue;
                auto g = ref_double::spk_geometry(p.resin_index, l[0], l[1], l[2], v[0], v[1], v[2]);
                Moments m = moments(p, l, v, 0.01);
                double r = ref_double::spk_flake_reflectance(&p, G, g.cos_alpha);
                double t = (1 - ref_double::spk_fresnel_dielectric(g.cos_l, p.resin_index)) *
                           (1 - ref_double::spk_fresnel_dielectric(g.cos_v, p.resin_index));
                double f = m.values[SPK_CH_MEAN + G] / (r * t);
                sum += f * v[2] * std::sin(rho) * (radius / nr) * (2 * M_PI / nphi);
            }
        }
        return sum;
    }
}

TEST(Model, SingleScatterAlbedoOfPerfectHorizontalMirrorsIsOneHalf) {
    for (double theta_l : {0.0, 20.0, 45.0, 60.0})
        EXPECT_NEAR(mirror_albedo(independent(), theta_l), 0.5, 0.005) << "theta_l = " << theta_l;
}

// With shared occluders the reflected ray of a flake at depth z leaves z·Δ from where the light
// came in, far less than a flake's width for the flakes of a dense layer that reflect anything
// (depths ~1/μ): the way out is the way in, open by construction, and the albedo is 1, less only
// the overlap's first-order loss (z Δ/d ~ 1e-3 here) and the tilt factor c̄ ≈ 1 − σ² (σ = 0.5°).
TEST(Model, SingleScatterAlbedoOfPerfectHorizontalMirrorsIsOneWithSharedOccluders) {
    for (double theta_l : {0.0, 20.0, 45.0, 60.0})
        EXPECT_NEAR(mirror_albedo(BakeConfig{}, theta_l, 500, 240), 1.0, 0.01) << "theta_l = " << theta_l;
}

// Shared occluders, closed forms of §4 (metal, ε = 1, μH = c̄ D<S>H):
//   Δ = 0 (light and eye along one direction): one way, <V> = (1 − e^{−μH})/(μH);
//   flakes much smaller than HΔ: the two ways independent, <V> = (1 − e^{−2μH})/(2μH);
//   always between the two, and <V²> likewise with doubled depths.
TEST(Model, SharedOcclusionHotSpotAndIndependentLimits) {
    BakeConfig c;
    Params p = params_for(c);
    double cover = p.flakes_per_area * p.mean_flake_area * p.projected_area_factor;
    double mean, second;
    double depth = ref_double::spk_visibility(&p, 1, 1, 0.0, &mean, &second);
    EXPECT_NEAR(mean / ref_double::spk_depth_mean(cover), 1, 1e-5);
    EXPECT_NEAR(second / ref_double::spk_depth_mean(2 * cover), 1, 1e-5);
    EXPECT_NEAR(depth, cover, 1e-4 * cover);  // an exponential profile is its own equivalent
    for (double sep : {0.3, 1.07, 1.78}) {
        ref_double::spk_visibility(&p, 1, 1, sep, &mean, &second);
        EXPECT_LT(mean, ref_double::spk_depth_mean(cover));
        EXPECT_GT(mean, ref_double::spk_depth_mean(2 * cover));
    }
    BakeConfig tiny = c;  // d = 0.15 µm: HΔ/d = 100 at Δ = 1
    tiny.diameter_mean = 0.15;
    tiny.diameter_spread = 0.03;
    tiny.flake_density = c.flake_density * 1e4;  // the same coverage
    Params q = params_for(tiny);
    double cover_q = q.flakes_per_area * q.mean_flake_area * q.projected_area_factor;
    ref_double::spk_visibility(&q, 1, 1, 1.0, &mean, &second);
    // Ω(∞)/(HΔ) = (8<a³>/3)/(<πa²> HΔ) ≈ 0.85 a/(HΔ): the relative excess is about cover·that.
    EXPECT_NEAR(mean / ref_double::spk_depth_mean(2 * cover_q), 1, 0.02);
    EXPECT_GT(mean, ref_double::spk_depth_mean(2 * cover_q));
}

// The table of <V>(Δ) that every texel and disk node reads for opaque flakes under shared
// occluders (spk_shared_visibility) against the panels it tabulates, at 1000 separations up to
// its end (tan 2θ_c, the texels' largest), in double and in the kernels' float; beyond it, and
// for a layer so thick that the table is refused (H/d = 600), the panels themselves serve.
TEST(Model, SharedVisibilityTableMatchesThePanelsItTabulates) {
    struct Paint {
        double density, diameter, thickness;
        bool tabulated;
    };
    for (const Paint& paint : {Paint{16000, 15, 15, true}, Paint{1000, 15, 60, true}, Paint{200000, 15, 5, true},
                               Paint{16000, 60, 400, true}, Paint{16000, 5, 3000, false}}) {
        BakeConfig c;
        c.flake_density = paint.density;
        c.diameter_mean = paint.diameter;
        c.diameter_spread = paint.diameter / 5;
        c.layer_thickness = paint.thickness;
        ASSERT_TRUE(validate(c).empty());
        ShapeTable flat;
        flat.n_count = 1;
        flat.depth_count = 1;
        const Params p = make_params<Params>(c, flat);
        const auto pf = make_params<ref_float::SparkleParams>(c, flat);
        const double gap_max = std::tan(2 * std::asin(1 / c.resin_index));
        const std::string what = std::to_string(paint.density) + " /mm², d " + std::to_string(paint.diameter) +
                                 " µm, H " + std::to_string(paint.thickness) + " µm";
        ASSERT_EQ(p.visibility_max > 0, paint.tabulated) << what;
        if (paint.tabulated) EXPECT_NEAR(p.visibility_max, gap_max, 1e-12) << what;
        EXPECT_EQ(pf.visibility_max > 0, paint.tabulated) << what;
        double worst = 0, worst_float = 0;
        for (int i = 0; i <= 1000; ++i) {
            const double sep = gap_max * 1.003 * i / 1000;  // the last few beyond Δ_max
            double mean = 0, second = 0;
            ref_double::spk_visibility_moments(&p, 1, 1, sep, &mean, &second);
            const double table = ref_double::spk_shared_visibility(&p, sep);
            if (!paint.tabulated || sep > gap_max) {
                EXPECT_EQ(table, mean) << what << ", Δ " << sep;
                continue;
            }
            worst = std::max(worst, std::fabs(table / mean - 1));
            worst_float = std::max(worst_float,
                                   std::fabs(ref_float::spk_shared_visibility(&pf, float(sep)) / mean - 1));
        }
        EXPECT_LT(worst, 5e-6) << what;
        EXPECT_LT(worst_float, 2e-5) << what;
    }
}

// The quantile levels and normal quantiles the kernels hold as constants are the format's
// (quantile_levels()) and the standard normal quantiles of them (normal_quantile, to 1e-14).
TEST(Model, QuantileConstantsAreTheFormatsLevelsAndTheirNormalQuantiles) {
    for (int i = 0; i < kQuantileCount; ++i) {
        const double level = quantile_levels()[i];
        EXPECT_EQ(ref_double::spk_quantile_level(i), level) << i;
        EXPECT_EQ(ref_float::spk_quantile_level(i), float(level)) << i;
        EXPECT_NEAR(ref_double::spk_quantile_z(i), normal_quantile(level), 1e-14) << i;  // normal_quantile's own error
        EXPECT_EQ(ref_float::spk_quantile_z(i), float(ref_double::spk_quantile_z(i))) << i;
    }
}

// The panel rule of spk_visibility_moments against a 20000-point midpoint rule of the same
// E(z), over separations 0 … Δ_max, for coverages 2.9 (default), 12, 55 and 1800.
TEST(Model, SharedVisibilityQuadratureIsConverged) {
    for (double density : {16000.0, 64000.0, 300000.0, 1e7}) {
        BakeConfig c;
        c.flake_density = density;
        Params p = params_for(c);
        double cover = p.flakes_per_area * p.mean_flake_area * p.projected_area_factor;
        double gap_max = 2 / std::sqrt(p.resin_index * p.resin_index - 1);
        for (double sep = 0; sep <= gap_max; sep += gap_max / 20) {
            double mean, second, r1 = 0, r2 = 0, gap = sep * p.layer_thickness;
            ref_double::spk_visibility_moments(&p, 1, 1, sep, &mean, &second);
            const int M = 20000;
            double extent = std::fmin(1.0, 40 / cover);  // e^{−E} < e^{−40} beyond
            for (int i = 0; i < M; ++i) {
                double z = extent * (i + 0.5) / M;
                double shared = gap > 1e-12 ? ref_double::spk_overlap(&p, z * gap) / gap : z;
                double e = cover * (2 * z - shared);
                r1 += extent * std::exp(-e) / M;
                r2 += extent * std::exp(-2 * e) / M;
            }
            EXPECT_NEAR(mean / r1, 1, 2e-5) << density << " " << sep;
            EXPECT_NEAR(second / r2, 1, 1e-4) << density << " " << sep;
        }
    }
}

// The overlap table's Hermite interpolation (spk_overlap) against Ω evaluated directly at the
// same x (overlap_table with its last node there), between the nodes, for the default and the
// coarse paint and a narrow diameter law.
TEST(Model, OverlapTableInterpolationIsExact) {
    for (int paint = 0; paint < 3; ++paint) {
        BakeConfig c;
        if (paint == 1) c.diameter_mean = 35, c.diameter_spread = 8, c.layer_thickness = 30, c.flake_density = 2000;
        if (paint == 2) c.diameter_spread = 0.3;
        Params p = params_for(c);
        DiameterLaw law(c.diameter_mean * 1e-3, c.diameter_spread * 1e-3);
        double top = p.overlap_step * (SPK_OVERLAP_NODES - 1), omega_max = 0, worst = 0;
        for (int i = 0; i < 200; ++i) {
            double x = top * (i + 0.37) / 200;
            double direct = overlap_table(law, p.projected_area_factor, x, 2)[2];
            omega_max = std::max(omega_max, direct);
            worst = std::max(worst, std::fabs(ref_double::spk_overlap(&p, x) - direct));
        }
        // Ω enters the exponent as μHε²Ω/(HΔ) ≤ μH·Ω/Ω_max: 1e-4 of Ω_max is 3e-4 in the exponent at most.
        EXPECT_LT(worst, 1e-4 * omega_max) << "paint " << paint;
    }
}

// Two derivations of one Boolean model: the visible-fraction simulation (explicit footprints,
// 64 points per flake, 16384 stratified flakes) must have the closed form's mean visibility <V>
// (the lens integral Ω through spk_visibility_moments) at every separation. The simulation's
// standard error is about 0.8 % of <V> here (seen: 1.0 % off at Δ = 0.89 and 1.12, correlated
// across Δ by the common random numbers); 3 % is about 4 of them. The independent reading's
// <V> is 1.5–2× smaller, so a wrong overlap would fail.
TEST(Model, VisibleFractionSimulationHasTheClosedFormMeanVisibility) {
    BakeConfig c;
    Params p = params_for(c);
    DiameterLaw law(c.diameter_mean * 1e-3, c.diameter_spread * 1e-3);
    double separation_max = 2 / std::sqrt(c.resin_index * c.resin_index - 1);
    VisibleFractionTable t = visible_fraction_table(law, c.flake_density, c.layer_thickness * 1e-3,
                                                    p.projected_area_factor, separation_max, 5, 16384);
    for (size_t k = 0; k < t.separation.size(); ++k) {
        double mean, second;
        ref_double::spk_visibility_moments(&p, 1, 1, t.separation[k], &mean, &second);
        EXPECT_NEAR(t.mean[k] / mean, 1, 0.03) << "separation " << t.separation[k];
        EXPECT_GT(t.hidden[k], 0.1);  // occluders do hide whole flakes (0.22 … 0.42 measured)
        EXPECT_LT(t.hidden[k], 0.6);
    }
}
