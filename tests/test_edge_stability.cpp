// SPDX-License-Identifier: Apache-2.0
// Stability at the edges of the parameter space (issue: ground truth and methods): extreme counts
// N, nearly singular tilt laws, grazing angles, an index barely above 1, optical depths from 1e-8
// to 1e3, an overcast source. Every channel finite, probabilities in [0, 1], quantiles ordered
// and non-negative, and the reference consumer's draws finite with their mean equal to <L>.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "sparkle/baker.hpp"
#include "sparkle/consumer.hpp"
#include "test_support.hpp"

using namespace sparkle;

namespace {

void expect_sane(const BakeConfig& c, const char* what, std::vector<std::string>* warnings = nullptr) {
    ASSERT_TRUE(validate(c).empty()) << what;
    BakeReport report;
    Lut lut = bake(c, BakeOptions{}, &report);
    if (warnings) *warnings = report.warnings;
    size_t n = lut.texel_count();
    double max_count = 0;
    for (size_t t = 0; t < n; ++t) {
        for (int ch = 0; ch < kChannelCount; ++ch)
            ASSERT_TRUE(std::isfinite(lut.value(ch, t))) << what << ": " << channel_names()[ch] << " texel " << t;
        float p0 = lut.value(SPK_CH_P0, t);
        ASSERT_TRUE(p0 >= 0 && p0 <= 1) << what << ": P0 = " << p0;
        ASSERT_GE(lut.value(SPK_CH_N, t), 0) << what;
        for (int q = 0; q < kQuantileCount; ++q) {
            ASSERT_GE(lut.value(SPK_CH_QUANTILE + q, t), 0) << what;
            if (q) ASSERT_GE(lut.value(SPK_CH_QUANTILE + q, t), lut.value(SPK_CH_QUANTILE + q - 1, t)) << what;
        }
        max_count = std::max(max_count, double(lut.value(SPK_CH_N, t)));
    }
    // The draw's mean at the texel with the largest mean luminance, in closed form over u.
    LutSampler sampler(lut);
    size_t best = 0;
    for (size_t t = 0; t < n; ++t)
        if (lut.value(SPK_CH_MEAN + 1, t) > lut.value(SPK_CH_MEAN + 1, best)) best = t;
    test::Texel texel;
    size_t per_level = lut.texels_per_level();
    texel.level = int(best / per_level);
    size_t a = best % per_level;
    texel.i = int(a % c.theta_h_res);
    texel.j = int(a / c.theta_h_res % c.theta_d_res);
    texel.k = int(a / c.theta_h_res / c.theta_d_res);
    double l[3], v[3];
    test::texel_directions(c, texel, l, v);
    TexelStats stats = sampler.lookup(l, v, texel.level);
    const int steps = 200000;
    double sum = 0;
    for (int s = 0; s < steps; ++s) {
        double rgb[3];
        LutSampler::draw(stats, (s + 0.5) / steps, rgb);
        ASSERT_TRUE(std::isfinite(rgb[1])) << what;
        sum += rgb[1] / steps;
    }
    if (stats.mean[1] > 0 && stats.count > 1e-4)  // below that, 2e5 u-steps resolve P(sparkle) coarsely
        EXPECT_NEAR(sum / stats.mean[1], 1.0, 0.01) << what << " (N = " << stats.count << ")";
    std::cout << what << ": max N " << max_count << ", draw mean / <L> at the peak "
              << (stats.mean[1] > 0 ? sum / stats.mean[1] : 0) << " (N = " << stats.count << ")\n";
}

BakeConfig small() {
    BakeConfig c = test::small_config();
    c.theta_h_res = 32;
    c.theta_d_res = 16;
    return c;
}

}  // namespace

TEST(EdgeStability, CountFromZeroToTenMillion) {
    BakeConfig tiny = small();
    tiny.flake_density = 1e-6;  // N ≈ 1e-12 at the peak of level 0
    tiny.levels = 1;
    expect_sane(tiny, "N ~ 1e-12");
    BakeConfig huge = small();
    huge.flake_density = 1e6;
    huge.base_texel = 30;  // 900 mm² per level-0 texel
    huge.levels = 5;       // N up to 6e6 at level 4
    expect_sane(huge, "N ~ 1e7");
}

TEST(EdgeStability, NarrowTiltLaw) {
    BakeConfig c = small();
    c.tilt_spread = 0.5;
    c.theta_h_res = 256;  // the first θ_h cells must resolve a 0.5° law
    expect_sane(c, "tilt 0.5 deg");
}

TEST(EdgeStability, GrazingAngles) {
    BakeConfig c = small();
    c.theta_d_res = 450;  // the last θ_d cell centre is 89.9° from the half vector
    c.levels = 2;
    expect_sane(c, "theta_d up to 89.9 deg");
}

TEST(EdgeStability, IndexBarelyAboveOne) {
    BakeConfig c = small();
    c.resin_index = 1.0001;
    expect_sane(c, "n = 1.0001");
}

TEST(EdgeStability, OpticalDepthFromTinyToHuge) {
    // Where the exact law cannot meet the tolerance (Hκ ≈ 1e3: one sparkle's law spans hundreds of
    // decades) the bake says so; where it can, it does not.
    auto tolerance_warned = [](const std::vector<std::string>& w) {
        for (const auto& line : w)
            if (line.find("is not met by the exact law") != std::string::npos) return true;
        return false;
    };
    std::vector<std::string> warnings;
    BakeConfig thin = small();
    thin.flake_density = 2.7e-5;  // Hκ = 2 D<S>H ≈ 1e-8
    expect_sane(thin, "H kappa ~ 1e-8", &warnings);
    EXPECT_FALSE(tolerance_warned(warnings));
    BakeConfig deep = small();
    deep.flake_density = 2.7e6;  // Hκ ≈ 1e3
    deep.occlusion = "independent";
    expect_sane(deep, "H kappa ~ 1e3", &warnings);
    EXPECT_TRUE(tolerance_warned(warnings));
    // Shared occluders at the same density: only flakes near the top are seen, and one visible
    // sparkle's law is narrow again (the visible-fraction table resolves the top 28/μH of the layer).
    deep.occlusion = "shared";
    expect_sane(deep, "H kappa ~ 1e3, shared occluders");
    BakeConfig pearl = small();
    pearl.flake_kind = "interference";
    pearl.flake_density = 2.7e6;
    expect_sane(pearl, "interference, deep");
}

TEST(EdgeStability, OvercastSource) {
    BakeConfig c = small();
    c.source_diameter = 60;
    c.tilt_spread = 2;
    expect_sane(c, "60 deg source, tilt 2 deg");
}

// The draw's 48-bit uniform and its arrival (docs/lut-format.md §8 steps 4, 6): in the shaders'
// float arithmetic (arrival_float, as spk_arrival), the presence test E < N holds with probability
// p = 1 − e^{−N} to 10⁻⁵ relative (the float logarithm of 1 − u: 2.5·10⁻⁶ at N = 10⁻²) plus the
// uniform's own resolution 2⁻⁴⁸/p, down to N = 10⁻¹²: found by bisection of the 2⁴⁸ uniforms (E is
// non-decreasing in u). A 24-bit u (the draw before) was 19 % high at N = 10⁻⁷ and never sparkled
// below 3·10⁻⁸.
TEST(DrawUniform, PresenceProbabilityIsPDownToTinyN) {
    const double two24 = 16777216.0;
    auto uniform = [&](uint64_t i) {
        DrawUniform u;
        u.coarse = double(i >> 24);
        u.fine = (double(i & 0xffffffu) + 0.5) / two24;
        return u;
    };
    for (double n : {0.5, 1e-2, 1e-3, 9e-4, 1e-5, 1e-6, 1e-7, 3e-8, 1e-9, 1e-12}) {
        const float count = float(n);
        uint64_t lo = 0, hi = uint64_t(1) << 48;  // the first uniform whose arrival is not below N
        while (lo < hi) {
            const uint64_t mid = lo + (hi - lo) / 2;
            if (arrival_float(uniform(mid)) < count) lo = mid + 1;
            else hi = mid;
        }
        const double present = double(lo) / (two24 * two24), p = -std::expm1(-double(count));
        EXPECT_LE(std::fabs(present / p - 1), 1e-5 + 1 / (two24 * two24 * p)) << "N = " << n;
        // What the 24-bit uniform gave.
        const double old = std::ceil(double(float(p)) * two24 - 0.5) / two24;
        if (n == 1e-7) EXPECT_GT(old / p - 1, 0.1);
        if (n == 1e-9) EXPECT_EQ(old, 0.0);
    }
}
