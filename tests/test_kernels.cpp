// SPDX-License-Identifier: Apache-2.0
// The OpenCL kernels against the host's double-precision evaluation of the same formulas
// (kernels/sparkle_model.h compiled as C++) at random configurations, every texel and channel.
// Float kernels: |kernel − reference| <= 3e-4·|reference| + 1e-6·max|channel| (float's 1.2e-7
// relative precision, amplified by exp(−β²/2σ²) with β²/2σ² up to ~100 and by the quantile
// interpolation's ln N); quantiles in mean sparkles get an absolute floor of 1e-6 of their
// conditional mean instead of the channel's maximum. Double kernels (when the device has fp64),
// whose output is rounded to float like the reference: 2.5e-7 relative (two float roundings).
#include <gtest/gtest.h>

#include <cfloat>

#include <algorithm>
#include <cmath>

#include "sparkle/bake_setup.hpp"
#include "sparkle/baker.hpp"
#include "sparkle/opencl_runtime.hpp"
#include "test_support.hpp"

using namespace sparkle;

namespace {

BakeConfig random_config(const test::CounterRng& rng, uint32_t i) {
    auto u = [&](uint32_t k) { return rng.uniform(2, i, k); };
    BakeConfig c = test::small_config();
    c.flake_density = std::pow(10.0, 2 + 4 * u(0));
    c.diameter_mean = 5 + 35 * u(1);
    c.diameter_spread = c.diameter_mean * 0.4 * u(2);
    c.tilt_spread = 2 + 28 * u(3);
    c.layer_thickness = 5 + 45 * u(4);
    c.resin_index = 1.3 + 0.5 * u(5);
    c.flake_kind = u(6) < 0.5 ? "metal" : "interference";
    c.film_index = c.resin_index + 0.2 + u(7);
    c.film_thickness = 80 + 300 * u(8);
    c.source_diameter = 0.3 + 5 * u(9);
    c.base_texel = std::pow(10.0, -2 + 2 * u(10));
    c.levels = 3;
    return c;
}

struct Mismatch {
    double worst = 0;  // the largest error as a fraction of its tolerance
    std::string where;
    size_t ties = 0;  // texels where float and double chose a different law or source treatment
};

Mismatch compare(const Lut& lut, const BakeSetup& setup, double relative, double absolute) {
    Mismatch m;
    size_t n = lut.texel_count();
    std::vector<double> all(n * kChannelCount);
    for (size_t t = 0; t < n; ++t)
        ref_double::spk_evaluate_texel(&setup.params_double, setup.shape.values.data(), int(t),
                                       &all[t * kChannelCount]);
    // A texel whose N (or small-source estimate) sits on a switch point may take the other law in
    // float than in double; both meet the tolerance there, so such ties are counted, not compared.
    std::vector<bool> tie(n, false);
    for (size_t t = 0; t < n; ++t)
        for (int ch : {SPK_CH_METHOD, SPK_CH_SOURCE})
            if (lut.value(ch, t) != float(all[t * kChannelCount + ch])) tie[t] = true;
    m.ties = size_t(std::count(tie.begin(), tie.end(), true));
    std::vector<double> counts(n);
    std::vector<bool> continued_disk(n, false);
    for (size_t t = 0; t < n; ++t) {
        double base[SPK_CH_QUANTILE], depth[3], light;
        int source = ref_double::spk_angular_moments(&setup.params_double, int(t % lut.texels_per_level()), base, depth,
                                                     &light);
        counts[t] = all[t * kChannelCount + SPK_CH_N] * light;
        continued_disk[t] = source == 1 && light == 0;
    }
    for (int ch = 0; ch < kChannelCount; ++ch) {
        std::vector<double> reference(n);
        double scale = 0;
        for (size_t t = 0; t < n; ++t) {
            reference[t] = all[t * kChannelCount + ch];
            scale = std::max(scale, std::fabs(reference[t]));
        }
        for (size_t t = 0; t < n; ++t) {
            if (tie[t]) continue;
            // Quantiles are in mean sparkles: their natural scale is E[X | K >= 1] = N/(1 − e^{−N}),
            // N the texel's own (the stored one times c_l). The shape coordinate is read against the
            // law's columns: its scale is their step (near Δ = 0 its relative error is large).
            double count = counts[t];
            double local = ch == SPK_CH_SHAPE                            ? setup.shape.depth_step
                           : ch >= SPK_CH_QUANTILE && ch < SPK_CH_METHOD ? 1 / ref_double::spk_depth_mean(count)
                                                                         : scale;
            // The shape coordinate of interference flakes under shared occluders is the optical
            // depth x whose E[g²] = 1 + x²/12 + … matches: from a ratio <V²>/<V>² known to 4ε (its
            // sums, a product and a quotient) it is known to √(48ε) only (2.4e-3 in float; at such
            // depths the law is one sparkle's to O(x²)).
            const double epsilon = absolute > 1e-9 ? double(FLT_EPSILON) : DBL_EPSILON;
            double tol = ch == SPK_CH_SHAPE ? relative * (std::fabs(reference[t]) + local) + std::sqrt(48 * epsilon)
                                            : relative * std::fabs(reference[t]) + absolute * local;
            // A disk-integrated texel whose l' is beyond the critical cone stands for no real pair:
            // it continues the disk's value at elevation ρ along the small-source function, a ratio
            // of values near the cone's edge whose float rounding reaches 2 % (docs/lut-format.md
            // §3); it is held to 5 % in float, and to the strict bound in double.
            if (continued_disk[t] && absolute > 1e-9) tol = std::max(tol, 0.05 * std::fabs(reference[t]));
            double err = std::fabs(lut.value(ch, t) - reference[t]);
            if (!(err <= tol) && m.worst < 1e300) {  // NaN counts as a failure
                m.worst = std::isfinite(err) ? std::max(m.worst, err / tol) : 1e300;
                m.where = channel_names()[ch] + " texel " + std::to_string(t) + ": kernel " +
                          test::format_precise(lut.value(ch, t)) + ", reference " + test::format_precise(reference[t]) +
                          ", tolerance " + test::format_precise(tol);
            }
        }
    }
    return m;
}

}  // namespace

TEST(Kernels, FloatMatchesDoubleReferenceAtRandomConfigurations) {
    test::CounterRng rng(11);
    for (uint32_t i = 0; i < 12; ++i) {
        BakeConfig c = random_config(rng, i);
        ASSERT_TRUE(validate(c).empty()) << to_toml(c);
        Lut lut = bake(c);
        BakeSetup setup = prepare_bake(c);
        Mismatch m = compare(lut, setup, 3e-4, 1e-6);
        EXPECT_EQ(m.worst, 0) << "configuration " << i << ": " << m.where << "\n" << to_toml(c);
        EXPECT_LE(m.ties, std::max<size_t>(1, lut.texel_count() / 1000)) << "configuration " << i;
    }
}

TEST(Kernels, DoubleMatchesDoubleReference) {
    auto devices = list_devices();
    bool any_fp64 = std::any_of(devices.begin(), devices.end(), [](const DeviceInfo& d) { return d.fp64; });
    if (!any_fp64) GTEST_SKIP() << "no device with cl_khr_fp64";
    test::CounterRng rng(12);
    for (uint32_t i = 0; i < 4; ++i) {
        BakeConfig c = random_config(rng, i);
        c.precision = "double";
        Lut lut = bake(c, BakeOptions{{"all"}});
        Mismatch m = compare(lut, prepare_bake(c), 2.5e-7, 1e-12);
        EXPECT_EQ(m.worst, 0) << "configuration " << i << ": " << m.where;
    }
}

TEST(Kernels, NoNonFiniteValuesAtGrazingAndHorizon) {
    BakeConfig c = test::small_config();
    c.theta_h_res = 64;
    c.theta_d_res = 64;
    Lut lut = bake(c);
    for (int ch = 0; ch < kChannelCount; ++ch)
        for (size_t t = 0; t < lut.texel_count(); ++t)
            ASSERT_TRUE(std::isfinite(lut.value(ch, t))) << channel_names()[ch] << " texel " << t;
}

TEST(Kernels, KernelSourcesFromFolderMatchEmbedded) {
    BakeConfig c = test::small_config();
    BakeOptions from_folder;
    from_folder.kernel_dir = test::source_dir() + "/kernels";
    EXPECT_EQ(bake(c).data, bake(c, from_folder).data);
}
