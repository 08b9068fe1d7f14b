// SPDX-License-Identifier: Apache-2.0
// Every option's allowed range is one the bake can represent (issue 9): at each end of every
// numeric option's range, the smallest and largest allowed values bake into a file that read_lut
// reads back with the identical configuration and finite channels, and the values just outside
// (and subnormals) are refused with a message naming the option and its range. The bake also
// checks its own output: a non-finite value is an error naming the texel and channel, and
// write_lut refuses what read_lut would not read back.
#include <gtest/gtest.h>

#include <cfloat>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include "sparkle/baker.hpp"
#include "sparkle/lut.hpp"
#include "sparkle/model.hpp"
#include "test_support.hpp"

using namespace sparkle;
namespace fs = std::filesystem;

namespace {

const double kInf = std::numeric_limits<double>::infinity();

BakeConfig tiny_grid() {
    BakeConfig c;
    c.theta_h_res = 4;
    c.theta_d_res = 2;
    c.phi_d_res = 1;
    c.levels = 1;
    return c;
}

const ParamSpec& spec_of(const std::string& key) {
    for (const ParamSpec& s : param_specs())
        if (key == s.key) return s;
    throw std::invalid_argument("no option " + key);
}

void set_value(BakeConfig& c, const ParamSpec& s, double x) {
    switch (s.type) {
    case ParamType::Real: c.*s.real_field = x; break;
    case ParamType::Integer: c.*s.int_field = int(x); break;
    case ParamType::Triplet: c.*s.triplet_field = {x, x, x}; break;
    case ParamType::Choice: break;
    }
}

struct Probe {
    double value;
    bool allowed;
};

// The ends of an option's range: the smallest and largest allowed values and those just outside.
std::vector<Probe> probes(const ParamSpec& s) {
    std::vector<Probe> p;
    if (s.type == ParamType::Integer) return {{s.lo, true}, {s.hi, true}, {s.lo - 1, false}, {s.hi + 1, false}};
    if (s.min_nonzero > 0) {
        p = {{0, true},
             {s.min_nonzero, true},
             {std::nextafter(s.min_nonzero, 0.0), false},
             {std::nextafter(0.0, -1.0), false}};
    } else {
        double smallest = s.lo_inclusive ? s.lo : std::nextafter(s.lo, kInf);
        p = {{smallest, true}, {std::nextafter(smallest, -kInf), false}};
    }
    p.push_back({std::numeric_limits<double>::denorm_min(), false});
    p.push_back({1e-308, false});
    double largest = s.hi_inclusive ? s.hi : std::nextafter(s.hi, -kInf);
    p.push_back({largest, true});
    p.push_back({std::nextafter(largest, kInf), false});
    return p;
}

std::string bits(double x) {
    std::ostringstream out;
    out.precision(17);
    out << x;
    return out.str();
}

// An allowed configuration bakes, its every value finite, into a file read back identically.
void expect_bakes_and_reads_back(const BakeConfig& c, const std::string& what) {
    std::vector<std::string> errors = validate(c);
    ASSERT_TRUE(errors.empty()) << what << ": " << errors.front();
    Lut lut;
    try {
        lut = bake(c);
    } catch (const std::exception& e) {
        FAIL() << what << ": an allowed configuration did not bake: " << e.what();
    }
    for (size_t i = 0; i < lut.data.size(); ++i)
        ASSERT_TRUE(std::isfinite(lut.data[i]))
            << what << ": channel " << channel_names()[i / lut.texel_count()] << " = " << lut.data[i];
    std::string dir = test::make_temp_dir("ranges");
    std::string path = dir + "/lut.exr";
    ASSERT_NO_THROW(write_lut(path, lut)) << what;
    Lut back;
    try {
        back = read_lut(path);
    } catch (const std::exception& e) {
        fs::remove_all(dir);
        FAIL() << what << ": read_lut refused the bake's own file: " << e.what();
    }
    fs::remove_all(dir);
    std::vector<std::string> differences = config_differences(c, back.config);
    EXPECT_TRUE(differences.empty()) << what << ": " << differences.front();
}

class RangeEnds : public ::testing::TestWithParam<std::string> {};

TEST_P(RangeEnds, AllowedEndsBakeAndReadBackOutsideIsRefused) {
    const ParamSpec& s = spec_of(GetParam());
    for (const Probe& p : probes(s)) {
        BakeConfig c = tiny_grid();
        set_value(c, s, p.value);
        std::string what = std::string("--") + s.key + " = " + bits(p.value);
        if (p.allowed) {
            expect_bakes_and_reads_back(c, what);
            continue;
        }
        std::vector<std::string> errors = validate(c);
        ASSERT_FALSE(errors.empty()) << what << " should be refused";
        EXPECT_NE(errors.front().find(std::string("--") + s.key + " = "), std::string::npos) << errors.front();
        EXPECT_NE(errors.front().find(allowed_range(s)), std::string::npos) << errors.front();
        EXPECT_THROW(bake(c), BakeError) << what;
    }
}

std::vector<std::string> numeric_keys() {
    std::vector<std::string> keys;
    // --interp-tolerance chooses the grid and the scene's distances and camera come in pairs (their
    // ends: test_resolution_search.cpp, test_scene.cpp).
    for (const ParamSpec& s : param_specs()) {
        const std::string key = s.key;
        if (s.type != ParamType::Choice && key != "interp-tolerance" && key != "scene-distance-min" &&
            key != "scene-distance-max" && key != "scene-fov" && key != "scene-image-height")
            keys.push_back(key);
    }
    return keys;
}

INSTANTIATE_TEST_SUITE_P(Options, RangeEnds, ::testing::ValuesIn(numeric_keys()),
                         [](const ::testing::TestParamInfo<std::string>& info) {
                             std::string name;
                             for (char ch : info.param) name += ch == '-' ? '_' : ch;
                             return name;
                         });

// The film options only act on interference flakes: their ends there, with the resin at its ends.
TEST(RangeEnds, InterferenceFilmEnds) {
    BakeConfig c = tiny_grid();
    c.flake_kind = "interference";
    c.resin_index = spec_of("resin-index").lo;
    c.film_index = std::nextafter(c.resin_index, kInf);
    c.film_thickness = spec_of("film-thickness").lo;
    expect_bakes_and_reads_back(c, "interference, film just above the thinnest resin, thinnest film");
    c.resin_index = spec_of("resin-index").hi;
    c.film_index = spec_of("film-index").hi;
    c.film_thickness = spec_of("film-thickness").hi;
    expect_bakes_and_reads_back(c, "interference, densest resin and film, thickest film");
}

// The issue's cases, through the CLI: refused with the real bound, exit 2, nothing written.
TEST(RangeEnds, TheReportedValuesAreRefusedByTheCli) {
    std::string dir = test::make_temp_dir("ranges-cli");
    for (const std::string args :
         {"--tilt-spread 1e-308", "--base-texel 1e-20 --levels 2", "--diameter-spread 1e-150",
          "--flake-density 4.9e-324", "--metal-n 1e-310 1 1", "--resin-index 1.0000000000000002"}) {
        test::CommandResult r = test::run_command(
            test::cli_path() + " bake --theta-h-res 4 --theta-d-res 2 --phi-d-res 1 -q " +
            (std::string(args).find("--levels") == std::string::npos ? "--levels 1 " : "") + args + " -o " + dir +
            "/lut.exr");
        std::string option = args.substr(0, args.find(' '));
        EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.err;
        EXPECT_NE(r.err.find(option + " = "), std::string::npos) << r.err;
        EXPECT_NE(r.err.find(allowed_range(spec_of(option.substr(2)))), std::string::npos) << r.err;
        EXPECT_FALSE(fs::exists(dir + "/lut.exr")) << args;
    }
    fs::remove_all(dir);
}

// The TOML reader reads every number the writer writes: subnormals (std::stod refused them as out
// of range, so a LUT holding one could not be inspected), the extremes of a double, -0.
TEST(TomlNumbers, EveryDoubleTheWriterWritesReadsBack) {
    for (double x : {std::numeric_limits<double>::denorm_min(), 1e-310, -2.5e-315, DBL_MIN,
                     std::nextafter(DBL_MIN, 0.0), DBL_MAX, -DBL_MAX, 1e-300, 0.0, -0.0}) {
        BakeConfig c;
        c.tilt_spread = x;
        c.metal_k = {x, 1, x};
        BakeConfig back;
        ASSERT_NO_THROW(back = config_from_toml(to_toml(c))) << bits(x);
        EXPECT_EQ(back.tilt_spread, x);
        EXPECT_EQ(std::signbit(back.tilt_spread), std::signbit(x)) << bits(x);
        EXPECT_EQ(back.metal_k[2], x);
        EXPECT_EQ(toml_round_trip_problem(c), "");
    }
    try {
        config_from_toml("tilt-spread = 1e400\n");
        ADD_FAILURE() << "1e400 was read";
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("tilt-spread"), std::string::npos) << e.what();
        EXPECT_NE(std::string(e.what()).find("range of a double"), std::string::npos) << e.what();
    }
}

// Kernel sources whose bake writes +inf into var.G of one texel: the bake's own check must catch
// what the maths cannot represent, whatever parameters lead there.
std::string poisoned_kernel_dir() {
    std::string dir = test::make_temp_dir("poisoned-kernels");
    for (const char* name : {"prelude.cl", "sparkle_model.h", "bake.cl"})
        fs::copy_file(test::source_dir() + "/kernels/" + name, dir + "/" + name);
    std::ifstream in(dir + "/bake.cl");
    std::string text((std::istreambuf_iterator<char>(in)), {});
    const std::string store = "= (float)values[c];";
    size_t at = text.find(store);
    if (at == std::string::npos) throw std::runtime_error("bake.cl no longer stores (float)values[c]");
    text.replace(at, store.size(), "= (c == SPK_CH_VAR + 1 && g == 5) ? INFINITY : (float)values[c];");
    std::ofstream(dir + "/bake.cl") << text;
    return dir;
}

TEST(BakeSelfCheck, NonFiniteValueIsAnErrorNamingTexelAndChannel) {
    std::string kernels = poisoned_kernel_dir();
    BakeOptions options;
    options.kernel_dir = kernels;
    try {
        bake(tiny_grid(), options);
        ADD_FAILURE() << "a bake with an infinite value succeeded";
    } catch (const BakeError& e) {
        std::string m = e.what();
        EXPECT_NE(m.find("var.G = inf"), std::string::npos) << m;
        EXPECT_NE(m.find("texel 5 (level 0, phi_d 0, theta_d 1, theta_h 1)"), std::string::npos) << m;
        EXPECT_NE(m.find("--base-texel = 0.1"), std::string::npos) << m;
        EXPECT_NE(m.find("nothing was written"), std::string::npos) << m;
    }
    // Through the CLI: exit 2, the existing LUT byte-identical, nothing left beside it.
    std::string dir = test::make_temp_dir("self-check-cli");
    std::string output = dir + "/lut.exr";
    std::ofstream(output) << "previous LUT";
    test::CommandResult r = test::run_command(
        test::cli_path() + " bake --theta-h-res 4 --theta-d-res 2 --phi-d-res 1 --levels 1 -q --kernel-dir " + kernels +
        " -o " + output);
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_NE(r.err.find("var.G = inf"), std::string::npos) << r.err;
    std::ifstream in(output);
    EXPECT_EQ(std::string((std::istreambuf_iterator<char>(in)), {}), "previous LUT");
    EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
    fs::remove_all(dir);
    fs::remove_all(kernels);
}

// write_lut (whoever calls it) refuses what read_lut would refuse: a non-finite value, a
// configuration whose TOML reads back to another one. The existing file is kept.
TEST(BakeSelfCheck, WriteLutRefusesWhatCannotBeReadBack) {
    std::string dir = test::make_temp_dir("write-check");
    std::string path = dir + "/lut.exr";
    std::ofstream(path) << "previous LUT";
    Lut lut;
    lut.config = tiny_grid();
    lut.data.assign(lut.texel_count() * kChannelCount, 0.5f);
    lut.shape = test::minimal_shape_law();
    lut.light = test::minimal_light_table();
    lut.data[3 * lut.texel_count() + 2] = std::numeric_limits<float>::quiet_NaN();
    try {
        write_lut(path, lut);
        ADD_FAILURE() << "a NaN was written";
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find("channel mean.G = nan at texel 2"), std::string::npos) << e.what();
    }
    lut.data[3 * lut.texel_count() + 2] = 0.5f;
    lut.config.precision = "float\"\nlevels = 3 #";  // TOML that reads back to another configuration
    try {
        write_lut(path, lut);
        ADD_FAILURE() << "a configuration that does not read back was written";
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find("not stored faithfully"), std::string::npos) << e.what();
    }
    std::ifstream in(path);
    EXPECT_EQ(std::string((std::istreambuf_iterator<char>(in)), {}), "previous LUT");
    EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 1);
    fs::remove_all(dir);
}

}  // namespace
