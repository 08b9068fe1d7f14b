// SPDX-License-Identifier: Apache-2.0
// The LUT against the explicit-flake ground truth (kernels/flake_sim.h): flakes as a Poisson
// process with exact reflection, refraction, total internal reflection, the finite source disk,
// Fresnel transmittances and depth attenuation — none of the small-source formula or the
// half-vector Jacobian the LUT's statistics rest on. For each case, 40000 simulated texels at a
// texel centre of the LUT's grid:
//   sparkle count per texel: |mean − N_LUT| <= 4 sqrt(N/40000) + 1 % N;
//   green luminance: |mean − <L>_LUT| <= 4 standard errors + 1 %;
//   the distribution: two-sample KS against 40000 draws through the reference consumer, D below
//   the 0.001 critical value (0.0138).
// Occlusion: the LUT still reads docs/model.md §4 as independent exponentials e^{−zκ} (a
// correction of the model is under way elsewhere), so these comparisons ask the simulation for
// that same reading (Occlusion::Analytic): they check that the LUT agrees with its own reading of
// attenuation and with exact geometry in everything else. The ground truth's explicit occluders
// (Occlusion::Shared) are compared separately (ExplicitOccluders*): they print how far the LUT
// is from them and assert what holds now, that shared occluders let more light through than
// independent ones; tests/test_occluders.cpp checks the occluders against closed forms.
#include <Random123/philox.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "sparkle/bake_setup.hpp"
#include "sparkle/baker.hpp"
#include "sparkle/consumer.hpp"
#include "sparkle/flake_simulator.hpp"
#include "test_support.hpp"

using namespace sparkle;

namespace {

constexpr unsigned kTexels = 40000;

FlakeSimOptions with(Occlusion occlusion) {
    FlakeSimOptions o;
    o.occlusion = occlusion;
    return o;
}
const FlakeSimOptions kAnalytic = with(Occlusion::Analytic);

struct Outcome {
    double count_mean, lut_count, lum_mean, lum_se, lut_mean, ks, critical, largest_hit_fraction;
};

Outcome summarise(const FlakeSimulation& sim, const TexelStats& stats, int level, unsigned seed) {
    const unsigned texels = unsigned(sim.luminance.size());
    const int G = 1;
    std::vector<double> truth(texels), drawn(texels);
    double count = 0, sum = 0, sum2 = 0;
    for (unsigned t = 0; t < texels; ++t) {
        truth[t] = sim.luminance[t][G];
        count += sim.sparkles[t];
        sum += truth[t];
        sum2 += truth[t] * truth[t];
        double rgb[3];
        LutSampler::draw(stats, cell_uniform(int32_t(t % 200), int32_t(t / 200), uint32_t(level), seed), rgb);
        drawn[t] = rgb[G];
    }
    Outcome o;
    o.count_mean = count / texels;
    o.lut_count = stats.count;
    o.lum_mean = sum / texels;
    o.lum_se = std::sqrt(std::max(sum2 / texels - o.lum_mean * o.lum_mean, 0.0) / texels);
    o.lut_mean = stats.mean[G];
    o.ks = test::ks_statistic(truth, drawn);
    o.critical = test::ks_critical_001(texels, texels);
    o.largest_hit_fraction = sim.largest_hit_fraction;
    std::cout << "level " << level << ": sparkles/texel " << o.count_mean << " vs N " << o.lut_count << "; <L>/E "
              << o.lum_mean << " ± " << o.lum_se << " vs " << o.lut_mean << "; KS D " << o.ks << " (critical "
              << o.critical << "); hits within " << o.largest_hit_fraction << " of the cone\n";
    return o;
}

Outcome compare(const BakeConfig& c, int level, double target_count, unsigned seed, const FlakeSimOptions& options) {
    LutSampler sampler(bake(c));
    test::Texel texel = test::find_texel(sampler.lut(), level, target_count);
    double l[3], v[3];
    test::texel_directions(c, texel, l, v);
    FlakeSimulation sim = simulate_flakes(c, l, v, level, kTexels, seed, options);
    EXPECT_EQ(sim.truncated, 0);
    return summarise(sim, sampler.lookup(l, v, level), level, seed);
}

void expect_agreement(const Outcome& o) {
    EXPECT_NEAR(o.count_mean, o.lut_count, 4 * std::sqrt(o.lut_count / kTexels) + 0.01 * o.lut_count);
    EXPECT_NEAR(o.lum_mean, o.lut_mean, 4 * o.lum_se + 0.01 * o.lut_mean);
    EXPECT_LT(o.ks, o.critical);
    EXPECT_LT(o.largest_hit_fraction, 0.8) << "the normal cone is too narrow";
}

// The simulation multiplies each sparkle by e^{−zκ}: the independent reading of occlusion.
BakeConfig grid(BakeConfig c) {
    c.occlusion = "independent";
    c.theta_h_res = 32;
    c.theta_d_res = 8;
    c.phi_d_res = 4;
    c.levels = 8;
    return c;
}

// The coarse sparkly silver of examples/silver-coarse-sparkly.toml.
BakeConfig coarse_paint() {
    BakeConfig c;
    c.flake_density = 2000;
    c.diameter_mean = 35;
    c.diameter_spread = 8;
    c.tilt_spread = 6;
    c.layer_thickness = 30;
    return c;
}

}  // namespace

TEST(GroundTruth, PhiloxKnownAnswersAndRandom123) {
    const unsigned int cases[3][10] = {{0, 0, 0, 0, 0, 0, 0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8},
                                       {~0u, ~0u, ~0u, ~0u, ~0u, ~0u, 0x408f276d, 0x41c83b0e, 0xa20bc7c6, 0x6d5451fd},
                                       {0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344, 0xa4093822, 0x299f31d0,
                                        0xd16cfe09, 0x94fdcceb, 0x5001e420, 0x24126ea1}};
    for (const auto& k : cases) {
        unsigned int out[4];
        ref_double::spk_philox(k, k + 4, out);
        for (int i = 0; i < 4; ++i) EXPECT_EQ(out[i], k[6 + i]);
    }
    r123::Philox4x32 reference;
    for (unsigned int i = 0; i < 1000; ++i) {
        unsigned int ctr[4] = {i, i * 7919u, ~i, 12345u}, key[2] = {i * 31u, 0xdeadbeefu};
        unsigned int out[4];
        ref_double::spk_philox(ctr, key, out);
        auto r = reference({{ctr[0], ctr[1], ctr[2], ctr[3]}}, {{key[0], key[1]}});
        for (int j = 0; j < 4; ++j) ASSERT_EQ(out[j], r[j]);
    }
}

TEST(GroundTruth, SunSmallCount) { expect_agreement(compare(grid(BakeConfig{}), 2, 0.05, 11, kAnalytic)); }
TEST(GroundTruth, SunMediumCount) { expect_agreement(compare(grid(BakeConfig{}), 5, 3.0, 12, kAnalytic)); }
TEST(GroundTruth, SunLargeCount) { expect_agreement(compare(grid(BakeConfig{}), 7, 40.0, 13, kAnalytic)); }

TEST(GroundTruth, CoarseSparklyPaint) {
    BakeConfig c = grid(coarse_paint());
    expect_agreement(compare(c, 4, 1.0, 14, kAnalytic));
}

TEST(GroundTruth, TwoDegreeSourceAndDenserResin) {
    BakeConfig c = grid(BakeConfig{});
    c.source_diameter = 2.0;
    c.resin_index = 1.6;
    expect_agreement(compare(c, 3, 3.0, 15, kAnalytic));
}

TEST(GroundTruth, InterferencePearl) {
    BakeConfig c = grid(BakeConfig{});
    c.flake_kind = "interference";
    c.flake_density = 8000;
    c.diameter_spread = 5;
    c.layer_thickness = 20;
    expect_agreement(compare(c, 5, 2.0, 16, kAnalytic));
}

// The OpenCL kernel (float) and the host (double) run the same flakes and the same occluder
// fields from the same counters, in the default mode (explicit shared occluders). A texel can still
// differ where float and double decide a comparison differently (a flake at the source's edge, a
// rejection-sampling draw at its threshold, after which that texel's draws shift, a disc point at
// an occluder's rim); at most 1 % of texels may (1 of 10000 was seen), and the two samples must be
// one distribution (KS at 0.001). 10000 texels (about 42000 sparkles): the explicit occluders cost several times
// the analytic reading per flake.
TEST(GroundTruth, OpenClKernelAgreesWithHostDouble) {
    BakeConfig c;
    double l[3] = {std::sin(0.7), 0, std::cos(0.7)}, v[3] = {-std::sin(0.75), 0.05, 0};
    v[2] = std::sqrt(1 - v[0] * v[0] - v[1] * v[1]);
    const unsigned texels = 10000;
    FlakeSimulation host = simulate_flakes(c, l, v, 5, texels, 21);
    FlakeSimulation device = simulate_flakes_opencl(c, l, v, 5, texels, 21);
    unsigned differing = 0;
    long sparkles = 0, visible = 0;
    std::vector<double> a(texels), b(texels);
    for (unsigned t = 0; t < texels; ++t) {
        a[t] = host.luminance[t][1];
        b[t] = device.luminance[t][1];
        bool same = host.sparkles[t] == device.sparkles[t] && host.visible[t] == device.visible[t] &&
                    std::fabs(a[t] - b[t]) <= 1e-4 * a[t] + 1e-9;
        differing += !same;
        sparkles += host.sparkles[t];
        visible += host.visible[t];
    }
    EXPECT_LE(differing, texels / 100);
    EXPECT_LT(test::ks_statistic(a, b), test::ks_critical_001(texels, texels));
    EXPECT_EQ(host.truncated, 0);
    EXPECT_EQ(device.truncated, 0);
    EXPECT_LT(visible, sparkles) << "no flake hidden: the occluders are not in effect";
    std::cout << differing << " of " << texels << " texels differ; " << host.cone_flakes * texels
              << " flakes simulated, " << sparkles << " sparkles, " << visible << " visible\n";
}

// c. A thin layer: at D·H = 30 flakes/mm² the optical depth Hκ is 0.011, so every reading of
// occlusion must give the LUT's <L> to within Hκ/2 = 0.55 % (no attenuation at all is the other
// bound): the explicit occluders, shared and independent, as well as the analytic one.
TEST(GroundTruth, ThinLayerEveryOcclusionModeAgreesWithLut) {
    BakeConfig c = grid(BakeConfig{});
    c.flake_density = 30;
    c.levels = 10;
    for (Occlusion mode : {Occlusion::Analytic, Occlusion::Shared, Occlusion::Independent})
        expect_agreement(compare(c, 9, 1.0, 19, with(mode)));
}

namespace {

// The LUT against explicit occluders: each case's flakes in the three modes (same flakes, same
// seed), 10000 texels. Printed: the explicit means against the LUT, and on the same flakes against
// the analytic reading, the visible and fully hidden fractions, P0, the KS distance to the LUT's
// draws. Asserted: shared occluders give more light than independent ones by more than 4
// standard errors (Harris–FKG: both rays' transmittances fall as occluders are added, so they are
// positively correlated in a Poisson field; strictly, since nearby occluders cross both rays).
void explicit_report(const BakeConfig& c, int level, double target_count, unsigned seed) {
    LutSampler sampler(bake(c));
    test::Texel texel = test::find_texel(sampler.lut(), level, target_count);
    double l[3], v[3];
    test::texel_directions(c, texel, l, v);
    TexelStats stats = sampler.lookup(l, v, level);
    const unsigned texels = 10000;
    FlakeSimulation a = simulate_flakes(c, l, v, level, texels, seed, kAnalytic);
    FlakeSimulation s = simulate_flakes(c, l, v, level, texels, seed, with(Occlusion::Shared));
    FlakeSimulation i = simulate_flakes(c, l, v, level, texels, seed, with(Occlusion::Independent));
    EXPECT_EQ(s.truncated + i.truncated, 0);
    std::printf("θ_l %.1f°, θ_v %.1f°, φ %.1f°; shared occluders, ", std::acos(l[2]) * 180 / M_PI,
                std::acos(v[2]) * 180 / M_PI,
                std::fabs(std::remainder(std::atan2(l[1], l[0]) - std::atan2(v[1], v[0]), 2 * M_PI)) * 180 / M_PI);
    std::fflush(stdout);
    Outcome o = summarise(s, stats, level, seed);
    auto green = [](const FlakeSimulation& f) {
        std::vector<double> g(f.luminance.size());
        for (size_t t = 0; t < g.size(); ++t) g[t] = f.luminance[t][1];
        return g;
    };
    test::RatioEstimate sa = test::ratio_of_sums(green(s), green(a)), ia = test::ratio_of_sums(green(i), green(a)),
                        si = test::ratio_of_sums(green(s), green(i));
    long sparkles = 0, visible = 0, dark = 0;
    for (unsigned t = 0; t < texels; ++t) sparkles += s.sparkles[t], visible += s.visible[t], dark += s.visible[t] == 0;
    std::printf("  shared/LUT %.4f ± %.4f; same flakes: shared/analytic %.4f ± %.4f, independent/analytic %.4f ± %.4f, "
                "shared/independent %.4f ± %.4f\n  visible %.4f of the sparkles, fully hidden %.4f; P0 LUT %.4f, "
                "shared %.4f\n",
                o.lum_mean / o.lut_mean, o.lum_se / o.lut_mean, sa.value, sa.se, ia.value, ia.se, si.value, si.se,
                double(visible) / sparkles, 1 - double(visible) / sparkles, stats.p0, double(dark) / texels);
    EXPECT_GT(si.value - 1, 4 * si.se);
}

}  // namespace

TEST(GroundTruth, ExplicitOccludersSunMediumCount) { explicit_report(grid(BakeConfig{}), 5, 3.0, 12); }

TEST(GroundTruth, ExplicitOccludersCoarseSparklyPaint) {
    BakeConfig c = grid(coarse_paint());
    explicit_report(c, 4, 1.0, 14);
}

TEST(GroundTruth, ExplicitOccludersInterferencePearl) {
    BakeConfig c = grid(BakeConfig{});
    c.flake_kind = "interference";
    c.flake_density = 8000;
    c.diameter_spread = 5;
    c.layer_thickness = 20;
    explicit_report(c, 5, 2.0, 16);
}

// N at the texel `compare` picks, with §3's small-source formula instead of the disk's integral.
double small_source_count(const BakeConfig& c, int level, double target) {
    LutSampler sampler(bake(c));
    test::Texel texel = test::find_texel(sampler.lut(), level, target);
    double l[3], v[3], moments[kChannelCount], depth[3];
    test::texel_directions(c, texel, l, v);
    BakeSetup setup = prepare_bake(c);
    auto g = ref_double::spk_geometry(c.resin_index, l[0], l[1], l[2], v[0], v[1], v[2]);
    ref_double::spk_texel_moments(&setup.params_double, g, level_footprint(c, level), moments, depth);
    return moments[SPK_CH_N];
}

// Sources too large for §3's small-source formula, (ρ/2σ)²/2 > 1e-3: the bake integrates the disk
// (source_quadrature) and must still match the exact flakes. Overcast-like, 20° across with
// σ = 12°; and 30° with σ = 5°, where the small-source formula is far off (so the comparison can
// fail: it is checked to).
TEST(GroundTruth, OvercastSourceIsIntegrated) {
    BakeConfig c = grid(BakeConfig{});
    c.source_diameter = 20;
    ASSERT_GT(source_quadrature(c).rings, 0);
    expect_agreement(compare(c, 0, 3.0, 17, kAnalytic));
}

TEST(GroundTruth, WideSourceNarrowTiltWhereTheSmallSourceFormulaFails) {
    BakeConfig c = grid(BakeConfig{});
    c.source_diameter = 30;
    c.tilt_spread = 5;
    Outcome o = compare(c, 0, 2.0, 18, kAnalytic);
    expect_agreement(o);
    double small = small_source_count(c, 0, 2.0);
    std::cout << "small-source N " << small << " vs exact flakes " << o.count_mean << "\n";
    EXPECT_GT(std::fabs(small / o.count_mean - 1), 0.1);
}

namespace {

// The default reading (--occlusion shared) against the ground truth that assumes nothing about
// occlusion: explicit occluders shared by both rays (40000 texels at a texel centre), with the
// flake layer's top the resin surface (parts of tilted flakes sticking out block nothing) and
// under a clear coat (they block). The model counts every occluder's whole footprint and sits
// between the two: benchmarks/occlusion_accuracy measured the truth's mean 3–9 % above the
// model's for the first and 4 % below for the second (docs/accuracy.md). Tolerances, for both:
// the mean within 4 standard errors + 12 %, the visible sparkles per texel within 4 standard
// errors + 10 %, and the drawn sums' KS distance at most 0.02 (the 0.001 critical value is
// 0.0138; the residual mean bias alone gives up to 0.016). The independent reading fails the
// same mean check by far (measured 1.5–1.9×), so the check can fail.
void expect_shared_agreement(BakeConfig c, int level, double theta_l, double theta_v, unsigned seed,
                             bool against_independent) {
    c = grid(c);
    c.occlusion = "shared";
    c.theta_d_res = 9;  // θ_d = 45° and 75° on cell centres
    c.phi_d_res = 8;
    LutSampler sampler(bake(c));
    double l[3], v[3], tl = theta_l * M_PI / 180, tv = theta_v * M_PI / 180;
    double lt[3] = {-std::sin(tl), 0, std::cos(tl)}, vt[3] = {std::sin(tv), 0, std::cos(tv)};  // φ = 180°, h toward +x
    test::Texel texel = test::find_texel_near(sampler.lut(), level, lt, vt);
    test::texel_directions(c, texel, l, v);
    std::printf("texel nearest to %.0f°/%.0f°: %.1f°/%.1f°\n", theta_l, theta_v, std::acos(l[2]) * 180 / M_PI,
                std::acos(v[2]) * 180 / M_PI);
    for (double coat : {0.0, 0.1}) {
        FlakeSimOptions options = with(Occlusion::Shared);
        options.occluders.clear_coat = coat;
        FlakeSimulation sim = simulate_flakes(c, l, v, level, kTexels, seed, options);
        EXPECT_EQ(sim.truncated, 0);
        Outcome o = summarise(sim, sampler.lookup(l, v, level), level, seed);
        double visible = 0;
        for (int n : sim.visible) visible += n;
        visible /= kTexels;
        std::cout << "  " << (coat > 0 ? "clear coat" : "resin top") << ": visible sparkles/texel " << visible
                  << " vs N " << o.lut_count << "; mean truth/LUT " << o.lum_mean / o.lut_mean << "\n";
        EXPECT_NEAR(o.lum_mean, o.lut_mean, 4 * o.lum_se + 0.12 * o.lut_mean);
        EXPECT_NEAR(visible, o.lut_count, 4 * std::sqrt(o.lut_count / kTexels) + 0.10 * o.lut_count);
        EXPECT_LE(o.ks, 0.02);
        if (!against_independent) continue;
        BakeConfig paper = c;
        paper.occlusion = "independent";
        double ratio = o.lum_mean / LutSampler(bake(paper)).lookup(l, v, level).mean[1];
        std::cout << "  the independent reading: truth/LUT " << ratio << "\n";
        EXPECT_GT(ratio, 1.3);
    }
}

}  // namespace

// At the specular peak, off it and toward grazing (the texel centres nearest to 45°/45°, 30°/60°
// and 75°/75° in the specular plane), level 3. The pearl of examples/pearl-interference.toml.
BakeConfig pearl_paint() {
    BakeConfig c;
    c.flake_kind = "interference";
    c.flake_density = 8000;
    c.diameter_spread = 5;
    c.tilt_spread = 10;
    c.layer_thickness = 20;
    return c;
}

TEST(GroundTruth, SharedOcclusionMatchesExplicitOccludersDefaultPaint) {
    expect_shared_agreement(BakeConfig{}, 3, 45, 45, 31, true);
    expect_shared_agreement(BakeConfig{}, 3, 30, 60, 32, false);
    expect_shared_agreement(BakeConfig{}, 3, 75, 75, 33, false);
}

TEST(GroundTruth, SharedOcclusionMatchesExplicitOccludersCoarsePaint) {
    expect_shared_agreement(coarse_paint(), 3, 45, 45, 34, true);
    expect_shared_agreement(coarse_paint(), 3, 30, 60, 35, false);
    expect_shared_agreement(coarse_paint(), 3, 75, 75, 36, false);
}

TEST(GroundTruth, SharedOcclusionMatchesExplicitOccludersPearl) {
    expect_shared_agreement(pearl_paint(), 3, 45, 45, 37, false);
    expect_shared_agreement(pearl_paint(), 3, 30, 60, 38, false);
    expect_shared_agreement(pearl_paint(), 3, 75, 75, 39, false);
}
