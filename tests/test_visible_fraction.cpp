// SPDX-License-Identifier: Apache-2.0
// The simulated law of one visible sparkle under shared occluders (host/baker/src/visible_fraction.cpp):
// its sampling error as the bake estimates it against a much larger simulation, and the cache on
// disk that keeps it (host/baker/src/visible_fraction_store.cpp): exact round trips, anything else
// refused, and bakes that do not depend on whether it was there.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "sparkle/config.hpp"
#include "sparkle/lut.hpp"
#include "sparkle/model.hpp"
#include "sparkle/paint_laws.hpp"
#include "sparkle/shape_table.hpp"
#include "sparkle/visible_fraction.hpp"
#include "sparkle/visible_fraction_store.hpp"
#include "test_support.hpp"

using namespace sparkle;
using test::read_bytes;
using test::write_bytes;
namespace fs = std::filesystem;

namespace {

struct Paint {
    DiameterLaw diameters{15e-3, 3e-3};
    double density = 16000, thickness = 15e-3, area_factor = 0, separation_max = 0;
    Paint() {
        BakeConfig c;
        area_factor = tilt_mean_cosine(c.tilt_spread * M_PI / 180);
        separation_max = 2 / std::sqrt(c.resin_index * c.resin_index - 1);
    }
};

void expect_same_table(const VisibleFractionTable& a, const VisibleFractionTable& b) {
    EXPECT_EQ(a.flakes, b.flakes);
    EXPECT_EQ(a.points, b.points);
    EXPECT_EQ(a.classes, b.classes);
    EXPECT_EQ(a.separation, b.separation);
    EXPECT_EQ(a.hidden, b.hidden);
    EXPECT_EQ(a.ratio, b.ratio);
    EXPECT_EQ(a.mean, b.mean);
    EXPECT_EQ(a.histogram, b.histogram);
    EXPECT_EQ(a.sampling_error, b.sampling_error);
}

}  // namespace

// The bake's table at a tolerance of 0.04 (sampling target 0.02, reached with 2^16 or 2^17
// flakes) against 2^20 flakes of the same simulation: the worst quantile error of the sum at
// N = 0.001, 0.1 and 1 over the 9 nodes is within the tolerance, and the estimate is within a
// factor 3 of it (the estimate is a standard error from 8 replicates; measured ratios of the
// actual worst error to it were 0.3–2.7 at 2^14 … 2^20 flakes for the default and coarse paints).
TEST(VisibleFraction, EstimatedSamplingErrorBoundsTheErrorAgainstALargerSimulation) {
    Paint p;
    const double tolerance = 0.04, step = 0.01;
    VisibleFractionTable bake = bake_visible_fraction_table(p.diameters, p.density, p.thickness, p.area_factor,
                                                            p.separation_max, tolerance / 2, step);
    EXPECT_LE(bake.sampling_error, tolerance / 2);
    VisibleFractionTable reference = visible_fraction_table(p.diameters, p.density, p.thickness, p.area_factor,
                                                            p.separation_max, SPK_HIDDEN_NODES, 1 << 20);
    ASSERT_GE(reference.flakes, 8 * bake.flakes);
    const std::vector<double> levels(quantile_levels().begin(), quantile_levels().end());
    double worst = 0;
    for (int k = 0; k < SPK_HIDDEN_NODES; ++k) {
        VisibleSparkleLaw a = visible_sparkle_law(p.diameters, bake, k, step);
        VisibleSparkleLaw b = visible_sparkle_law(p.diameters, reference, k, step);
        for (double n : {1e-3, 0.1, 1.0})
            worst = std::max(worst,
                             quantile_error(compound_poisson_quantiles_of_lattice(a.masses, a.step, n, levels),
                                            compound_poisson_quantiles_of_lattice(b.masses, b.step, n, levels), n));
    }
    RecordProperty("flakes", bake.flakes);
    std::printf("flakes %d, estimated sampling error %.4f, worst error against 2^20 flakes %.4f\n", bake.flakes,
                bake.sampling_error, worst);
    EXPECT_LE(worst, tolerance);
    EXPECT_LE(worst, 3 * bake.sampling_error);
    EXPECT_GE(worst, bake.sampling_error / 3);
}

TEST(VisibleFraction, StoreRoundTripsExactlyAndRefusesEverythingElse) {
    Paint p;
    std::string dir = test::make_temp_dir("visible-store");
    VisibleFractionTable t = visible_fraction_table(p.diameters, p.density, p.thickness, p.area_factor,
                                                    p.separation_max, 3, 1024, 64, 4);
    t.sampling_error = 0.0123;
    const std::string key = "a key", path = visible_fraction_cache_path(dir + "/nested/deeper", key);
    ASSERT_TRUE(write_visible_fraction_table(path, key, t)) << path;
    VisibleFractionTable back;
    ASSERT_TRUE(read_visible_fraction_table(path, key, back));
    expect_same_table(back, t);
    EXPECT_TRUE(back.replicates.empty());
    EXPECT_FALSE(read_visible_fraction_table(path, "another key", back));
    EXPECT_FALSE(read_visible_fraction_table(path + ".missing", key, back));
    const std::string whole = read_bytes(path);
    // Every shorter file, one byte more, and single flipped bytes throughout.
    for (size_t size = 0; size < whole.size(); size += 1 + size / 7) {
        write_bytes(path, whole.substr(0, size));
        EXPECT_FALSE(read_visible_fraction_table(path, key, back)) << "truncated to " << size;
    }
    write_bytes(path, whole + "x");
    EXPECT_FALSE(read_visible_fraction_table(path, key, back));
    for (size_t at = 0; at < whole.size(); at += 97) {
        std::string bad = whole;
        bad[at] ^= 0x10;
        write_bytes(path, bad);
        EXPECT_FALSE(read_visible_fraction_table(path, key, back)) << "byte " << at;
    }
    // A folder that cannot be made: no file, no temporary left behind.
    write_bytes(dir + "/plain-file", "x");
    EXPECT_FALSE(write_visible_fraction_table(dir + "/plain-file/sub/table.bin", key, t));
    if (geteuid() != 0) {  // root writes into read-only folders
        fs::create_directory(dir + "/read-only");
        chmod((dir + "/read-only").c_str(), 0555);
        EXPECT_FALSE(write_visible_fraction_table(dir + "/read-only/table.bin", key, t));
        EXPECT_TRUE(fs::is_empty(dir + "/read-only"));
        chmod((dir + "/read-only").c_str(), 0755);
    }
    fs::remove_all(dir);
}

// The table read from the cache is the one simulated; a corrupt file is ignored and replaced.
TEST(VisibleFraction, CacheGivesTheSimulatedTableAndReplacesACorruptOne) {
    Paint p;
    std::string dir = test::make_temp_dir("visible-cache");
    auto table = [&](const std::string& cache) {
        return bake_visible_fraction_table(p.diameters, p.density, p.thickness, p.area_factor, p.separation_max, 0.05,
                                           0.01, 0, cache);
    };
    VisibleFractionTable simulated = table("");
    VisibleFractionTable first = table(dir), second = table(dir);
    expect_same_table(first, simulated);
    expect_same_table(second, simulated);
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(dir)) files.push_back(e.path());
    ASSERT_EQ(files.size(), 1u);
    const std::string written = read_bytes(files[0].string());
    std::string bytes = written;
    bytes[bytes.size() / 2] ^= 0x01;
    write_bytes(files[0].string(), bytes);
    VisibleFractionTable third = table(dir);
    expect_same_table(third, simulated);
    EXPECT_EQ(read_bytes(files[0].string()), written) << "the corrupt file was not replaced";
    fs::remove_all(dir);
}

// The CLI's LUT is the same byte for byte without a cache, with a cold one and with a warm one;
// a cache folder that cannot be created does not stop the bake.
TEST(VisibleFraction, BakeIsTheSameWithAndWithoutTheCache) {
    std::string dir = test::make_temp_dir("visible-bake");
    const std::string base = test::cli_path() + " bake -q --theta-h-res 8 --theta-d-res 4 --phi-d-res 2 --levels 2"
                                                " --flake-density 9000 --diameter-mean 18 -o ";
    auto bake = [&](const std::string& cache, const std::string& out) {
        test::CommandResult r = test::run_command("SPARKLE_CACHE_DIR='" + cache + "' " + base + dir + "/" + out);
        EXPECT_EQ(r.exit_code, 0) << r.err;
        EXPECT_EQ(r.err, "") << cache;
        return read_lut(dir + "/" + out);
    };
    write_bytes(dir + "/plain-file", "x");
    Lut none = bake("none", "none.exr"), cold = bake(dir + "/cache", "cold.exr"),
        warm = bake(dir + "/cache", "warm.exr"), blocked = bake(dir + "/plain-file/cache", "blocked.exr");
    EXPECT_FALSE(fs::is_empty(dir + "/cache"));
    for (const Lut* other : {&cold, &warm, &blocked}) {
        EXPECT_TRUE(other->data == none.data);
        EXPECT_EQ(other->sum_method, none.sum_method);
    }
    fs::remove_all(dir);
}
