// SPDX-License-Identifier: Apache-2.0
// Samples drawn from a baked LUT, written to EXR and read back, through the reference consumer
// (host/format/src/consumer.cpp, the recipe of docs/lut-format.md), against a direct simulation of the
// per-pixel algorithm of docs/model.md §7 at the same geometry: K ~ Poisson(N), each sparkle with
// its own diameter (truncated normal, by rejection) and depth (uniform), its luminance from the
// single-sparkle formula of §5. Two-sample Kolmogorov–Smirnov on the green channel with n = m =
// 80000 at significance 0.001 (critical D = 0.0097), at small, medium and large N; and the
// sample means against <L> within 4 standard errors.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "sparkle/bake_setup.hpp"
#include "sparkle/baker.hpp"
#include "sparkle/consumer.hpp"
#include "sparkle/visible_fraction.hpp"
#include "test_support.hpp"

using namespace sparkle;

namespace {

constexpr int kSamples = 80000;

// §7 directly: Poisson count, then per sparkle L_1/E = cos α r S V(z) T_l T_v / (A Σ cos θ_l cos θ_v').
std::vector<double> simulate_pixels(const BakeConfig& c, const double l[3], const double v[3], double footprint,
                                    int channel, uint64_t seed) {
    BakeSetup setup = prepare_bake(c);
    const auto& p = setup.params_double;
    auto g = ref_double::spk_geometry(p.resin_index, l[0], l[1], l[2], v[0], v[1], v[2]);
    double moments[kChannelCount], depth[3];
    ref_double::spk_texel_moments(&p, g, footprint, moments, depth);
    double count = moments[SPK_CH_N];
    double kappa = depth[channel] / p.layer_thickness;
    double r = ref_double::spk_flake_reflectance(&p, channel, g.cos_alpha);
    double t = (1 - ref_double::spk_fresnel_dielectric(g.cos_l, p.resin_index)) *
               (1 - ref_double::spk_fresnel_dielectric(g.cos_v, p.resin_index));
    double per_area = g.cos_alpha * r * t / (p.source_solid_angle * footprint * g.cos_l * g.cos_vi);
    // The depth profile V(z) of §4: e^{−zκ}, or with shared occluders exp(−μ[2z − Ω(zΔ)/Δ])
    // (ε = 1), evaluated directly. (Opaque flakes under shared occluders take the pool below.)
    double mu = p.flakes_per_area * p.mean_flake_area * p.projected_area_factor / p.layer_thickness;
    double gap = g.separation;
    auto visibility = [&](double z) {
        if (p.occlusion == SPK_OCCLUSION_INDEPENDENT) return std::exp(-z * kappa);
        double shared = gap > 1e-12 ? ref_double::spk_overlap(&p, z * gap) / gap : z;
        return std::exp(-mu * (2 * z - shared));
    };
    // Opaque flakes under shared occluders: N counts visible sparkles, and each aligned flake shows
    // a random visible fraction φ of its area (§4). The per-pixel algorithm then draws aligned
    // flakes, K ~ Poisson(N/(1 − h)), and each one's φ from its own explicit occluder field
    // (visible_fraction_sample) — through a pool of 2^16 (diameter, depth, φ) draws at this
    // texel's Δ, scaled to the model's mean <V> (the LUT's mean is <V>; the simulation's own
    // mean agrees within its noise: Model.VisibleFractionSimulationHasTheClosedFormMeanVisibility).
    std::vector<std::array<double, 2>> pool;  // (d, φ·<V>/E[sφ]) with z folded in
    if (p.visible_fraction) {
        double hidden, visible_law[3];
        ref_double::spk_visible_law(&p, g.separation, &hidden, visible_law);
        count /= 1 - hidden;
        DiameterLaw law(c.diameter_mean * 1e-3, c.diameter_spread * 1e-3);
        test::CounterRng pool_rng(seed ^ 0xB00Lu);
        double first = 0, mean_d2 = law.raw_moment(2);
        for (uint32_t i = 0; i < 65536; ++i) {
            double d = law.quantile(pool_rng.uniform(0, i, 0));
            double z = p.layer_thickness * pool_rng.uniform(0, i, 1);
            double phi = visible_fraction_sample(law, c.flake_density, p.layer_thickness, p.projected_area_factor, d, z,
                                                 g.separation, uint32_t(seed), i);
            pool.push_back({d, phi});
            first += d * d / mean_d2 * phi / 65536;
        }
        double mean_v, second_v;
        ref_double::spk_visibility_moments(&p, 1, 1, g.separation, &mean_v, &second_v);
        for (auto& e : pool) e[1] *= mean_v / first;
    }
    test::CounterRng rng(seed);
    std::vector<double> out(kSamples);
    for (int s = 0; s < kSamples; ++s) {
        uint32_t draw = 0;
        int k = rng.poisson(count, 0, s, draw++);
        if (!pool.empty()) {
            double sum = 0;
            for (int n = 0; n < k; ++n) {
                const auto& e =
                    pool[std::min<size_t>(pool.size() - 1, size_t(rng.uniform(1 + n, s, draw++) * pool.size()))];
                sum += per_area * (M_PI / 4 * e[0] * e[0]) * e[1];
            }
            out[s] = sum;
            continue;
        }
        double sum = 0;
        for (int n = 0; n < k; ++n) {
            double d;
            do {
                d = (c.diameter_mean + c.diameter_spread * rng.normal(1 + n, s, draw)) * 1e-3;
                draw += 2;
            } while (d <= 0);
            double z = p.layer_thickness * rng.uniform(1 + n, s, draw++);
            sum += per_area * (M_PI / 4 * d * d) * visibility(z);
        }
        out[s] = sum;
    }
    return out;
}

struct Comparison {
    double ks, critical, lut_mean, sim_mean, model_mean, standard_error;
};

Comparison compare_at(const BakeConfig& c, const Lut& baked, int level, double target, uint64_t seed) {
    std::string dir = test::make_temp_dir("dist");
    std::string path = dir + "/lut.exr";
    write_lut(path, baked);
    LutSampler sampler(read_lut(path));
    std::filesystem::remove_all(dir);

    test::Texel texel = test::find_texel(sampler.lut(), level, target);
    double l[3], v[3];
    test::texel_directions(c, texel, l, v);
    TexelStats stats = sampler.lookup(l, v, level);
    EXPECT_NEAR(stats.count / texel.count, 1.0, 1e-5) << "lookup at a texel centre is that texel";
    const int G = 1;
    std::vector<double> from_lut(kSamples);
    for (int s = 0; s < kSamples; ++s) {
        double rgb[3];
        LutSampler::draw(stats, cell_uniform(s % 1000, s / 1000, uint32_t(level), uint32_t(seed)), rgb);
        from_lut[s] = rgb[G];
    }
    auto direct = simulate_pixels(c, l, v, level_footprint(c, level), G, seed + 1);
    Comparison r;
    r.ks = test::ks_statistic(from_lut, direct);
    r.critical = test::ks_critical_001(kSamples, kSamples);
    r.lut_mean = r.sim_mean = 0;
    for (int s = 0; s < kSamples; ++s) r.lut_mean += from_lut[s] / kSamples, r.sim_mean += direct[s] / kSamples;
    r.model_mean = stats.mean[G];
    r.standard_error = std::sqrt(stats.var[G] / kSamples);
    std::cout << "N = " << texel.count << " (level " << level << "): KS D = " << r.ks << " (critical " << r.critical
              << "), means LUT " << r.lut_mean << ", direct " << r.sim_mean << ", model " << r.model_mean << " ± "
              << r.standard_error << "\n";
    return r;
}

void expect_agreement(const Comparison& r) {
    EXPECT_LT(r.ks, r.critical);
    EXPECT_NEAR(r.lut_mean, r.model_mean, 4 * r.standard_error);
    EXPECT_NEAR(r.sim_mean, r.model_mean, 4 * r.standard_error);
}

BakeConfig distribution_config() {
    BakeConfig c;
    c.theta_h_res = 32;
    c.theta_d_res = 8;
    c.phi_d_res = 4;
    c.levels = 9;
    return c;
}

}  // namespace

TEST(Distribution, SmallCountAgreesWithDirectSimulation) {
    BakeConfig c = distribution_config();
    expect_agreement(compare_at(c, bake(c), 2, 0.05, 100));
}

TEST(Distribution, MediumCountAgreesWithDirectSimulation) {
    BakeConfig c = distribution_config();
    c.occlusion = "independent";
    expect_agreement(compare_at(c, bake(c), 5, 3.0, 200));
}

TEST(Distribution, LargeCountAgreesWithDirectSimulation) {
    BakeConfig c = distribution_config();
    expect_agreement(compare_at(c, bake(c), 8, 300.0, 300));
}

BakeConfig coarse_paint() {
    BakeConfig c = distribution_config();
    c.flake_density = 2000;
    c.diameter_mean = 35;
    c.diameter_spread = 10;
    c.tilt_spread = 6;
    c.layer_thickness = 25;
    return c;
}

TEST(Distribution, CoarseSparklyPaintAgreesWithDirectSimulation) {
    BakeConfig c = coarse_paint();
    c.occlusion = "independent";
    expect_agreement(compare_at(c, bake(c), 4, 1.0, 400));
}

// Shared occluders with the random visible fraction, at a few sparkles per footprint: N, P0, the
// mean, the variance and the sum's shape against the per-pixel algorithm with each flake's φ from
// its own explicit occluder field (80000 footprints). The shape comes from the simulated law of φ
// (the shape table's columns over Δ, docs/model.md §4): KS D = 0.0077 at N = 3 and 0.0049 for the
// coarse paint at N = 0.46, below the 0.001 critical value 0.0097. (The exponential profile of
// the same E[g²] that it came from before gave 0.020 and 0.028.)
TEST(Distribution, SharedOcclusionAgreesWithDirectSimulation) {
    BakeConfig c = distribution_config();
    expect_agreement(compare_at(c, bake(c), 5, 3.0, 200));
    BakeConfig coarse = coarse_paint();
    expect_agreement(compare_at(coarse, bake(coarse), 4, 1.0, 400));
}

// A KS test that cannot fail proves nothing: a LUT whose law of the sum (the shape law the consumer
// reads at each lookup, docs/lut-format.md §5) has its quantiles off by 10 % is rejected.
TEST(Distribution, DetectsAWrongShape) {
    BakeConfig c = distribution_config();
    c.occlusion = "independent";  // where the unaltered LUT passes (MediumCount…)
    Lut lut = bake(c);
    for (size_t v = 0; v < lut.shape.values.size(); ++v) lut.shape.values[v] *= (v % kQuantileCount < 10 ? 0.9f : 1.1f);
    Comparison r = compare_at(c, lut, 5, 3.0, 200);
    EXPECT_GT(r.ks, r.critical);
}

// The whole recipe, shade(): over many surface cells at a footprint between two levels the
// pixel's sparkle delta averages to zero (E[L_pixel] = L_paint), with the two levels' arrivals racing.
TEST(Distribution, ShadeIsUnbiasedBetweenLevels) {
    BakeConfig c = distribution_config();
    LutSampler sampler(bake(c));
    test::Texel texel = test::find_texel(sampler.lut(), 5, 3.0);
    double l[3], v[3];
    test::texel_directions(c, texel, l, v);
    double footprint = level_footprint(c, 5) * 2.0;  // level 5.5
    double sum = 0, sum2 = 0;
    int dark = 0;
    const int n = 200000;
    double side = c.base_texel * 64;  // cells of level 6 and finer tile this
    const double half[3] = {l[0] + v[0], l[1] + v[1], l[2] + v[2]};
    for (int s = 0; s < n; ++s) {
        double delta[3];
        sampler.shade(l, v, half, footprint, (s % 500 + 0.5) * side, (s / 500 + 0.5) * side, 7, delta);
        sum += delta[1];
        sum2 += delta[1] * delta[1];
        dark += delta[1] == -sampler.lookup(l, v, 5).mean[1];
    }
    double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
    EXPECT_NEAR(mean, 0.0, 4 * sd / std::sqrt(double(n)));
    // The share of pixels without a sparkle is e^{−N} of the pixel's own N: level 5's texel N
    // times Σ/Σ₅ = 2 (docs/lut-format.md §8 step 5); 4 standard errors of a binomial share. (The
    // mean alone cannot see a wrong N: X/E[X] makes it exact at any N.)
    const double p0 = std::exp(-2 * sampler.lookup(l, v, 5).count);
    EXPECT_NEAR(double(dark) / n, p0, 4 * std::sqrt(p0 * (1 - p0) / n) + 1e-12)
        << "N " << 2 * sampler.lookup(l, v, 5).count;
}

// The pixel's arrival (docs/lut-format.md §8 steps 3–4) is Exp(1) wherever the footprint lies
// between two levels: over 100000 surface cells, at f = 0, 0.3 and 0.9 of a level, one-sample KS
// against 1 − e^{−E} at 0.1 % (critical 1.95/√n). Two racing exponentials of rates 1 − f and f.
TEST(Distribution, ThePixelsArrivalIsExponentialAtAnyFootprint) {
    const LutSampler sampler(bake(test::small_config()));
    const double half[3] = {0.1, -0.2, 1.0};
    const int n = 100000;
    for (double f : {0.0, 0.3, 0.9}) {
        const double footprint = sampler.base_footprint() * std::pow(4.0, 1 + f);  // level 1 + f
        const double side = sampler.base_texel() * 4;                              // level 2's cells
        std::vector<double> e;
        for (int s = 0; s < n; ++s)
            e.push_back(sampler.pixel_arrival(footprint, (s % 400 + 0.5) * side, (s / 400 + 0.5) * side, half, 7));
        std::sort(e.begin(), e.end());
        double d = 0;
        for (int i = 0; i < n; ++i) {
            const double cdf = -std::expm1(-e[size_t(i)]);
            d = std::max({d, std::abs(cdf - double(i) / n), std::abs(cdf - double(i + 1) / n)});
        }
        EXPECT_LT(d, 1.95 / std::sqrt(double(n))) << "f = " << f;
    }
}

// The hand-over between levels is continuous: just below a level boundary the arrival is the
// coarser level's (within the rate's 1/f), and at the boundary it is exactly that level's own; so
// a footprint crossing it changes no pixel's draw. Across 20000 cells the arrival at ℓ = 2 − 10⁻⁶
// is within 2·10⁻⁶ relative of the one at ℓ = 2 wherever the coarser cell's wins the race (the
// finer's A/(1 − f) is 10⁶ A there: all but a few in 10⁶).
TEST(Distribution, TheLevelsHandOverContinuously) {
    const LutSampler sampler(bake(test::small_config()));
    const double half[3] = {-0.3, 0.4, 0.8};
    const double at = sampler.base_footprint() * 16, below = at * std::pow(4.0, -1e-6);
    const double side = sampler.base_texel() * 0.37;  // positions off the cells' edges
    // And the shaded pixel: its statistics are read at level 1 below the boundary and at level 2 on
    // it, scaled to the same footprint: the same delta but for the footprint's 1.4·10⁻⁶, which the
    // quantile function's steepest segments magnify up to ~70× (measured: every cell within 10⁻⁴ of
    // |Δ| + mean; a new draw moves most by far more than the 10⁻³ asserted).
    test::Texel texel = test::find_texel(sampler.lut(), 2, 0.3);
    double l[3], v[3];
    test::texel_directions(sampler.lut().config, texel, l, v);
    int jumps = 0, shade_jumps = 0, lit = 0;
    for (int s = 0; s < 20000; ++s) {
        const double x = (s % 200 + 0.5) * side, y = (s / 200 + 0.5) * side;
        const double e0 = sampler.pixel_arrival(below, x, y, half, 3), e1 = sampler.pixel_arrival(at, x, y, half, 3);
        jumps += std::abs(e0 - e1) > 2e-6 * e1;
        double d0[3], d1[3];
        sampler.shade(l, v, half, below, x, y, 3, d0);
        sampler.shade(l, v, half, at, x, y, 3, d1);
        const TexelStats st = sampler.lookup(l, v, 2);
        shade_jumps += std::abs(d0[1] - d1[1]) > 1e-3 * (std::abs(d1[1]) + st.mean[1]);
        lit += d1[1] > -st.mean[1];
    }
    EXPECT_LE(jumps, 2);
    EXPECT_LE(shade_jumps, 2);
    EXPECT_GT(lit, 1000);  // sparkles to compare
}

// The direction key (docs/lut-format.md §8 step 4): a cell's arrival stays while the object-space
// half vector stays in its lattice cell of side a = (3π/8)·ρ and is new beyond it. Turning the
// half vector by δ = a/10 about a random axis renews a cell with probability about
// 1.5·δ/a = 0.15 (the lattice's mean crossing rate; measured 0.144), by 3a almost always (1.000);
// a zero vector keys cell 0.
TEST(Distribution, TheDirectionKeyRenewsAtTheLatticesRate) {
    const LutSampler sampler(bake(test::small_config()));
    const double rho = double(float(sampler.lut().config.source_diameter * M_PI / 360));
    const double a = direction_cell_side(rho);
    EXPECT_EQ(a, double(1.1780972f * float(rho)));  // 3π/8 in float, times ρ in float (§8 step 4)
    EXPECT_NEAR(a, 3 * M_PI / 8 * rho, 1e-6 * a);
    const double footprint = sampler.base_footprint();  // level 0, f = 0: one cell's arrival
    const test::CounterRng rng(11);
    for (double turn : {0.1, 3.0}) {
        int renewed = 0;
        const int n = 40000;
        for (int s = 0; s < n; ++s) {
            // A random unit half vector and a random direction perpendicular to it (Philox).
            const double r[3] = {rng.uniform(uint64_t(s), 0, 0), rng.uniform(uint64_t(s), 0, 1),
                                 rng.uniform(uint64_t(s), 0, 2)};
            const double z = 2 * r[0] - 1, phi = 2 * M_PI * r[1], rr = std::sqrt(1 - z * z);
            const double h[3] = {rr * std::cos(phi), rr * std::sin(phi), z};
            double t[3] = {-h[1], h[0], 0};
            if (std::abs(h[2]) > 0.9) t[0] = 0, t[1] = -h[2], t[2] = h[1];
            const double tl = std::sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2]);
            double b[3] = {h[1] * t[2] - h[2] * t[1], h[2] * t[0] - h[0] * t[2], h[0] * t[1] - h[1] * t[0]};
            const double psi = 2 * M_PI * r[2], angle = turn * a;
            double turned[3];
            for (int k = 0; k < 3; ++k) {
                const double dir = (std::cos(psi) * t[k] / tl + std::sin(psi) * b[k] / tl);
                turned[k] = std::cos(angle) * h[k] + std::sin(angle) * dir;
            }
            const double x = (s % 200 + 0.5) * sampler.base_texel(), y = (s / 200 + 0.5) * sampler.base_texel();
            renewed += sampler.pixel_arrival(footprint, x, y, h, 5) !=
                       sampler.pixel_arrival(footprint, x, y, turned, 5);
        }
        const double share = double(renewed) / n;
        std::printf("turned by %.1f a: %.4f of %d cells renewed\n", turn, share, n);
        if (turn < 1) EXPECT_NEAR(share, 0.15, 0.03) << "turned by a/10";
        else EXPECT_GT(share, 0.95) << "turned by 3a";
    }
    // One half vector turned one way in every cell: the cells' offsets spread the renewals, so about
    // δ/a of them renew (the turn is along x from the pole: only d_x can change), not none or all.
    {
        const double from[3] = {0, 0, 1}, to[3] = {std::sin(0.1 * a), 0, std::cos(0.1 * a)};
        int renewed = 0;
        const int n = 40000;
        for (int s = 0; s < n; ++s) {
            const double x = (s % 200 + 0.5) * sampler.base_texel(), y = (s / 200 + 0.5) * sampler.base_texel();
            renewed += sampler.pixel_arrival(footprint, x, y, from, 5) != sampler.pixel_arrival(footprint, x, y, to, 5);
        }
        std::printf("one turn by a/10 along x: %.4f of %d cells renewed\n", double(renewed) / n, n);
        EXPECT_NEAR(double(renewed) / n, 0.1, 0.015);
    }
    const double zero[3] = {0, 0, 0};
    int32_t d[3];
    direction_lattice(cell_hash(0, 0, 0, 5), zero, a, d);
    EXPECT_EQ(d[0], 0);
    EXPECT_EQ(d[1], 0);
    EXPECT_EQ(d[2], 0);
}
