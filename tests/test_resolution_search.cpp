// SPDX-License-Identifier: Apache-2.0
// A bake that chooses its grid (--interp-tolerance, issue 11 point 3): the grid it takes meets the
// tolerance on lookups it was not chosen on, a tighter tolerance takes a finer grid, the LUT says
// what was done and re-bakes from its own header, and the option's bad values are refused.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <string>

#include "sparkle/baker.hpp"
#include "sparkle/lookup_check.hpp"
#include "sparkle/lut.hpp"
#include "sparkle/resolution_search.hpp"
#include "test_support.hpp"

using namespace sparkle;
namespace fs = std::filesystem;

namespace {

BakeConfig two_levels(double interp_tolerance) {
    BakeConfig c;
    c.levels = 2;
    c.interp_tolerance = interp_tolerance;
    return c;
}

// The chosen grid against 30000 check points of another seed: each 99th percentile up to 85°
// within the tolerance (the search aims at 0.9 of it on its own 9000 points). The first grid
// (16 × 6 × 4) misses it by far, so the search had to refine, and re-baking the LUT's own
// configuration (the chosen grid, interp-tolerance 0) gives the same pixels.
TEST(ResolutionSearch, TheChosenGridMeetsTheToleranceOnPointsItWasNotChosenOn) {
    const double tolerance = 0.02;
    ResolutionSearch search;
    const Lut lut = bake_to_interp_tolerance(two_levels(tolerance), {}, nullptr, &search);
    std::cout << search.text() << "\n";
    ASSERT_GE(search.trials.size(), 4u);
    EXPECT_GT(search.trials.front().figure.worst, 2 * tolerance);
    EXPECT_EQ(lut.config.theta_h_res, search.result.theta_h_res);
    EXPECT_EQ(lut.config.theta_d_res, search.result.theta_d_res);
    EXPECT_EQ(lut.config.phi_d_res, search.result.phi_d_res);
    EXPECT_EQ(lut.config.interp_tolerance, 0.0);
    EXPECT_LE(search.result.figure.worst, tolerance);
    const GridFigure other = grid_figure(check_lookup(lut, 30000, 7));
    for (int q = 0; q < kCheckQuantityCount; ++q) EXPECT_LE(other.p99[q], tolerance) << check_quantity_name(q);
    EXPECT_GT(other.points, 20000u);

    const Lut again = bake(lut.config);
    EXPECT_EQ(again.data, lut.data);
    EXPECT_TRUE(again.resolution_search.empty());

    // The header says how the grid was chosen, and reads back.
    const std::string dir = test::make_temp_dir("search");
    write_lut(dir + "/lut.exr", lut);
    const Lut back = read_lut(dir + "/lut.exr");
    fs::remove_all(dir);
    EXPECT_EQ(back.resolution_search, lut.resolution_search);
    EXPECT_NE(back.resolution_search.find("--interp-tolerance 0.02: chose " + std::to_string(lut.config.theta_h_res) +
                                          " x " + std::to_string(lut.config.theta_d_res) + " x " +
                                          std::to_string(lut.config.phi_d_res)),
              std::string::npos)
        << back.resolution_search;
}

// Half the tolerance takes more texels, and bake() itself runs the search.
TEST(ResolutionSearch, ATighterToleranceTakesAFinerGrid) {
    const Lut loose = bake(two_levels(0.04));
    const Lut tight = bake(two_levels(0.02));
    std::cout << loose.resolution_search << "\n" << tight.resolution_search << "\n";
    EXPECT_FALSE(loose.resolution_search.empty());
    EXPECT_GT(tight.texels_per_level(), loose.texels_per_level());
    // The loose grid does not meet the tight tolerance: the comparison above is not luck.
    EXPECT_GT(grid_figure(check_lookup(loose, 9000, 1)).worst, 0.02);
}

// The option's values: 0 (off) or 0.002 to 0.5; refused outside, with the option, the value and the
// range; refused beside an explicit grid, naming both. The largest, 0.5, is met by the first grid.
TEST(ResolutionSearch, BadValuesAndAnExplicitGridAreRefused) {
    for (double bad : {-0.01, 0.001, 0.51, 1e-310}) {
        BakeConfig c = two_levels(bad);
        const auto errors = validate(c);
        ASSERT_FALSE(errors.empty()) << bad;
        EXPECT_NE(errors.front().find("--interp-tolerance = "), std::string::npos) << errors.front();
        EXPECT_NE(errors.front().find("0 or 0.002 <= interp-tolerance <= 0.5"), std::string::npos) << errors.front();
        EXPECT_THROW(bake(c), InvalidConfigError) << bad;
    }
    BakeConfig c = two_levels(0.01);
    c.theta_d_res = 32;
    const auto errors = validate(c);
    ASSERT_EQ(errors.size(), 1u);
    EXPECT_NE(errors.front().find("--interp-tolerance = 0.01 is not allowed with --theta-h-res = 64, --theta-d-res = "
                                  "32, --phi-d-res = 8"),
              std::string::npos)
        << errors.front();
    EXPECT_THROW(bake(c), InvalidConfigError);

    ResolutionSearch search;
    const Lut lut = bake_to_interp_tolerance(two_levels(0.5), {}, nullptr, &search);
    ASSERT_EQ(search.trials.size(), 2u) << "the start grid, then it with one texel along phi_d";
    EXPECT_EQ(search.trials[1].phi_d_res, 1);
    EXPECT_EQ(lut.config.theta_h_res, kSearchStartRes[0]);
    EXPECT_EQ(lut.config.phi_d_res, search.phi_d_dropped ? 1 : kSearchStartRes[2]);
    EXPECT_TRUE(validate(two_levels(0.002)).empty());

    // A tolerance the largest grid does not meet stops the search with an error naming that grid
    // (the search's own largest grid, 384 × 96 × 48, would bake for minutes: a smaller one here).
    try {
        bake_to_interp_tolerance(two_levels(0.01), {}, nullptr, nullptr, {24, 9, 6});
        ADD_FAILURE() << "a tolerance beyond the largest grid was not refused";
    } catch (const BakeError& e) {
        EXPECT_NE(std::string(e.what()).find("--interp-tolerance = 0.01 is not met by grids up to 24 x 9 x 6"),
                  std::string::npos)
            << e.what();
    }
}

// The search gives up where the figure has stopped falling: three steps in a row each taking less
// than 5 % off (the overcast example crawled 0.0112 → 0.0104 → 0.0101 → 0.0095 → 0.0095 …).
TEST(ResolutionSearch, StallsWhereResolutionNoLongerHelps) {
    EXPECT_FALSE(search_stalled({0.2}));
    EXPECT_FALSE(search_stalled({0.2, 0.1, 0.05, 0.03}));
    EXPECT_FALSE(search_stalled({0.0112, 0.0104, 0.0101, 0.0095}));                     // 7 %, 3 %, 6 %
    EXPECT_FALSE(search_stalled({0.0112, 0.0104, 0.0101, 0.00954, 0.00951, 0.00923}));  // 5.5 %, 0.3 %, 3 %
    EXPECT_TRUE(search_stalled({0.0104, 0.0101, 0.0099, 0.0098}));
    EXPECT_TRUE(search_stalled({0.05, 0.0101, 0.0102, 0.0100, 0.0099}));  // worse, then 2 %, 1 %
    EXPECT_FALSE(search_stalled({0.0101, 0.0102, 0.0100, 0.0080}));       // the last step 20 %
}

// The CLI: the chosen grid is what `bake` reports and writes; a bad value exits 2 naming it.
TEST(ResolutionSearch, CliReportsTheChosenGrid) {
    const std::string dir = test::make_temp_dir("search-cli");
    const auto ok = test::run_command(test::cli_path() + " bake --interp-tolerance 0.04 --levels 2 -o " + dir +
                                      "/lut.exr");
    ASSERT_EQ(ok.exit_code, 0) << ok.err;
    const Lut lut = read_lut(dir + "/lut.exr");
    const std::string grid = std::to_string(lut.config.theta_h_res) + " x " + std::to_string(lut.config.theta_d_res) +
                             " x " + std::to_string(lut.config.phi_d_res);
    EXPECT_NE(ok.out.find("wrote " + dir + "/lut.exr: " + grid + " (theta_h, theta_d, phi_d)"), std::string::npos)
        << ok.out;
    EXPECT_NE(ok.out.find("grid: --interp-tolerance 0.04: chose " + grid), std::string::npos) << ok.out;
    const auto bad = test::run_command(test::cli_path() + " bake --interp-tolerance 0.001 -o " + dir + "/bad.exr");
    EXPECT_EQ(bad.exit_code, 2);
    EXPECT_NE(bad.err.find("--interp-tolerance = 0.001 is not allowed"), std::string::npos) << bad.err;
    EXPECT_FALSE(fs::exists(dir + "/bad.exr"));
    fs::remove_all(dir);
}

}  // namespace
