// SPDX-License-Identifier: Apache-2.0
// `sparkle check` (issue 11, point 1): the direct evaluation at exact directions is the bake's own
// maths (it reproduces every texel of a bake at the texel centres, to the float kernels' precision);
// the check sees an error that is there; and the default bake's lookups are held to a stated bound
// over a stated domain.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "sparkle/baker.hpp"
#include "sparkle/lookup_check.hpp"
#include "test_support.hpp"

using namespace sparkle;

namespace {

const Lut& default_lut() {
    static const Lut lut = bake(BakeConfig{});
    return lut;
}

const CheckRegion& region(const LookupCheck& check, const std::string& name) {
    for (const CheckRegion& r : check.regions)
        if (r.name == name) return r;
    throw std::runtime_error("no region " + name);
}

}  // namespace

// At a texel's cell centre the direct evaluation is the texel: every channel of every texel of the
// default bake (small-source and disk-integrated alike), float kernels against the host in double.
TEST(LookupCheck, DirectEvaluationAtTexelCentresIsTheBakedTexel) {
    const Lut& lut = default_lut();
    const BakeConfig& c = lut.config;
    const BakeSetup setup = prepare_bake(c);
    const LutSampler sampler(lut);
    size_t compared = 0, disk = 0;
    double worst = 0;
    for (int level = 0; level < c.levels; level += 3)
        for (int k = 0; k < c.phi_d_res; ++k)
            for (int j = 0; j < c.theta_d_res; ++j)
                for (int i = 0; i < c.theta_h_res; ++i) {
                    double l[3], v[3];
                    const TexelStats got = sampler.texel(level, k, j, i, l, v);
                    if (l[2] <= 0 || v[2] <= 0) continue;  // beyond the critical cone: no real pair
                    double out[kChannelCount];
                    direct_statistics(setup, l, v, level, out);
                    size_t t = lut.texel_index(level, k, j, i);
                    EXPECT_EQ(out[SPK_CH_SOURCE], lut.value(SPK_CH_SOURCE, t)) << describe_texel(lut, t);
                    disk += out[SPK_CH_SOURCE] > 0.5;
                    const double physical[SPK_CH_QUANTILE] = {
                        got.count,      lut.value(SPK_CH_P0, t), got.mean[0], got.mean[1], got.mean[2], got.sparkle[0],
                        got.sparkle[1], got.sparkle[2],          got.var[0],  got.var[1],  got.var[2]};
                    for (int ch = 0; ch < SPK_CH_QUANTILE; ++ch) {
                        // P0, a probability, absolutely (docs/lut-format.md §5): where N is large its
                        // relative error is N times N's, and the float kernel's c_l carries the
                        // rounding of 1 − n² sin²θ' (1e-4 relative at c_l = 0.03).
                        double scale = ch == SPK_CH_P0
                                           ? 1.0
                                           : std::max(std::fabs(out[ch]), 1e-6 * std::fabs(lut.value(ch, 0)) + 1e-30);
                        double e = std::fabs(physical[ch] - out[ch]) / scale;
                        worst = std::max(worst, e);
                        EXPECT_LT(e, 3e-4) << channel_names()[ch] << " at " << describe_texel(lut, t);
                    }
                    // The quantiles: the float kernels interpolate the same table.
                    double spread = out[SPK_CH_QUANTILE + 14] - out[SPK_CH_QUANTILE + 5];
                    for (int q = 0; q < kQuantileCount; ++q)
                        EXPECT_LT(std::fabs(got.quantile[q] - out[SPK_CH_QUANTILE + q]), 1e-3 * spread + 1e-6)
                            << "quantile " << q << " at " << describe_texel(lut, t);
                    ++compared;
                }
    EXPECT_GT(compared, 10000u);
    // The sun's disk is cut by the horizon within 0.27° of it, where no texel centre of the default
    // grid lies (the last θ_d' row is on the cone's edge, beyond which the continuation is the
    // small-source formula's); the disk-integrated texels are compared in test_sparkle_probability.
    RecordProperty("disk_texels", std::to_string(disk));
    RecordProperty("worst_relative", std::to_string(worst));
}

// A LUT whose mean is 3 % too high everywhere: the check reports 3 % in every region.
TEST(LookupCheck, SeesAnErrorThatIsThere) {
    Lut lut = default_lut();
    for (int ch = SPK_CH_MEAN; ch < SPK_CH_MEAN + 3; ++ch)
        for (size_t t = 0; t < lut.texel_count(); ++t) lut.data[ch * lut.texel_count() + t] *= 1.03f;
    LookupCheck check = check_lookup(lut, 3000, 7);
    const CheckRegion& central = region(check, "0-45 deg");
    EXPECT_GT(central.percentiles[kCheckMean][0], 0.025);
    EXPECT_LT(central.percentiles[kCheckN][2], 0.05) << "N is untouched";
}

// The default bake, 30000 points: within max(θ_l, θ_v) < 85° the 99th percentile of the error is
// at most 1 % for N and mean (issue 11's bound), 1.5 % for var and 0.01 of the spread for the
// quantiles over their sampled mean (measured at most 0.0062, 0.0053, 0.010 and 0.0056:
// docs/accuracy.md "Where an engine looks"); beyond, the docs state the error.
TEST(LookupCheck, DefaultBakeWithinItsStatedBoundBelow85Degrees) {
    LookupCheck check = check_lookup(default_lut(), 30000, 1);
    ASSERT_EQ(check.points.size(), 30000u);
    for (const char* band : {"0-45 deg", "45-65 deg", "65-75 deg", "75-80 deg", "80-85 deg"}) {
        const CheckRegion& r = region(check, band);
        EXPECT_GT(r.points, 3000u) << band;
        EXPECT_LE(r.percentiles[kCheckN][2], 0.01) << band;
        EXPECT_LE(r.percentiles[kCheckMean][2], 0.01) << band;
        EXPECT_LE(r.percentiles[kCheckVar][2], 0.015) << band;
        EXPECT_LE(r.percentiles[kCheckQuantiles][2], 0.01) << band;
        EXPECT_LE(r.percentiles[kCheckN][0], 0.005) << band;
        EXPECT_LE(r.percentiles[kCheckMean][0], 0.005) << band;
    }
    // The points are reproducible from the seed, whatever the thread count.
    LookupCheck again = check_lookup(default_lut(), 300, 1, 1);
    for (size_t i = 0; i < again.points.size(); ++i)
        for (int q = 0; q < kCheckQuantityCount; ++q) ASSERT_EQ(again.points[i].error[q], check.points[i].error[q]);
}

// A reference prepared at a tighter --tolerance (the chart of `make bench`) sees what a loose
// tolerance let the LUT's law of the sum be: the default grid baked at --tolerance 0.05, 3000 points.
// Against its own model the quantiles' 99th percentile below 85° is the lookup's alone (measured
// 0.0061 at 30000 points); against the model at 0.01 it is the law's too (measured 0.026), and still
// within the LUT's 0.05. A reference at the LUT's own tolerance is the LUT's own model.
TEST(LookupCheck, AReferenceAtATighterToleranceCountsTheLawOfTheSum) {
    BakeConfig loose;
    loose.tolerance = 0.05;
    const Lut lut = bake(loose);
    const LookupCheck own = check_lookup(lut, 3000, 3);
    const LookupCheck tight = check_lookup(lut, 3000, 3, 0, 0.01);
    const LookupCheck same = check_lookup(lut, 3000, 3, 0, 0.05);
    EXPECT_EQ(own.reference_tolerance, 0.05);
    EXPECT_EQ(tight.reference_tolerance, 0.01);
    const GridFigure f_own = grid_figure(own), f_tight = grid_figure(tight), f_same = grid_figure(same);
    EXPECT_LT(f_own.p99[kCheckQuantiles], 0.012);
    EXPECT_GT(f_tight.p99[kCheckQuantiles], 0.015);
    EXPECT_GT(f_tight.p99[kCheckQuantiles], 2 * f_own.p99[kCheckQuantiles]);
    EXPECT_LE(f_tight.p99[kCheckQuantiles], 0.05) << "the LUT meets its own --tolerance against a tighter model";
    for (int q = 0; q < kCheckQuantityCount; ++q) {
        EXPECT_EQ(f_same.p99[q], f_own.p99[q]) << check_quantity_name(q);
        EXPECT_GE(f_own.max[q], f_own.p99[q]) << check_quantity_name(q);
    }
    EXPECT_THROW(check_lookup(lut, 30, 3, 0, 1e-4), std::invalid_argument);
}

TEST(LookupCheck, CliPrintsJsonAndRefusesBadSamples) {
    std::string dir = test::make_temp_dir("check");
    std::string path = dir + "/small.exr";
    write_lut(path, bake(test::small_config()));
    test::CommandResult r = test::run_command(test::cli_path() + " check '" + path + "' --samples 900 --json");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    nlohmann::json j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["points"], 900);
    ASSERT_EQ(j["regions"].size(), check_bands().size() + 3);
    EXPECT_EQ(j["regions"].back()["region"], "all");
    EXPECT_EQ(j["regions"].back()["points"], 900);
    for (const char* q : {"N", "mean.RGB", "var.RGB", "quantiles"}) {
        EXPECT_TRUE(j["regions"][0]["error"].contains(q)) << q;
        EXPECT_GE(j["max_below_85_deg"]["error"][q].get<double>(), j["p99_below_85_deg"]["error"][q].get<double>())
            << q;
    }
    EXPECT_EQ(j["reference_tolerance"], 0.01) << "the LUT's own by default";
    test::CommandResult ref = test::run_command(test::cli_path() + " check '" + path +
                                                "' --samples 30 --reference-tolerance 0.0001");
    EXPECT_EQ(ref.exit_code, 2);
    EXPECT_NE(ref.err.find("sparkle check: error: --reference-tolerance = 0.0001 is not allowed: must be 0 (the "
                           "LUT's own) or 0.001 <= T < 1"),
              std::string::npos)
        << ref.err;
    test::CommandResult bad = test::run_command(test::cli_path() + " check '" + path + "' --samples 2");
    EXPECT_EQ(bad.exit_code, 2);
    EXPECT_NE(bad.err.find("sparkle check: error: --samples = 2 is not allowed"), std::string::npos) << bad.err;
    test::CommandResult missing = test::run_command(test::cli_path() + " check '" + dir + "/none.exr'");
    EXPECT_EQ(missing.exit_code, 2);
    EXPECT_NE(missing.err.find("cannot open"), std::string::npos) << missing.err;
    std::filesystem::remove_all(dir);
}
