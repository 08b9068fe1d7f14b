// SPDX-License-Identifier: Apache-2.0
// The `sparkle` command-line tool, run as a real process: parameter validation, configuration
// files, output checks, the success path, inspect, interrupts and device listing.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfOutputFile.h>
#include <sys/mount.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "sparkle/config.hpp"
#include "sparkle/lut.hpp"
#include "sparkle/model.hpp"
#include "sparkle/version.hpp"
#include "test_support.hpp"

namespace {

namespace fs = std::filesystem;
using sparkle::test::cli_path;
using sparkle::test::CommandResult;
using sparkle::test::run_command;

// The small grid every bake here uses (128 texels: well under a second).
const std::vector<std::pair<std::string, std::string>> kGrid = {
    {"theta-h-res", "8"}, {"theta-d-res", "4"}, {"phi-d-res", "2"}, {"levels", "2"}};

// The small grid, leaving out the options named in `skip` (so that a test can give them itself:
// CLI11 refuses an option given twice).
std::string grid(const std::vector<std::string>& skip = {}) {
    std::string args;
    for (const auto& [key, value] : kGrid) {
        bool skipped = false;
        for (const auto& s : skip) skipped = skipped || s == key;
        if (!skipped) args += " --" + key + " " + value;
    }
    return args;
}

// Single-quotes a word for /bin/sh.
std::string quote(const std::string& word) {
    std::string q = "'";
    for (char c : word) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return q + "'";
}

std::string cli() { return quote(cli_path()); }

// `sparkle bake` with the small grid (minus `skip`), quiet, writing `output`.
std::string bake_command(const std::string& extra, const std::string& output,
                         const std::vector<std::string>& skip = {}) {
    return cli() + " bake" + grid(skip) + " -q " + extra + " -o " + quote(output);
}

std::string read_text(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

void write_text(const std::string& path, const std::string& text) {
    std::ofstream out(path, std::ios::binary);
    out << text;
    ASSERT_TRUE(out.good()) << "cannot write " << path;
}

// Every entry of a folder, by name.
std::vector<std::string> entries(const std::string& dir) {
    std::vector<std::string> names;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(dir, ec)) names.push_back(e.path().filename().string());
    return names;
}

// The hidden entries (temporary and probe files of the atomic write start with '.').
std::vector<std::string> hidden_entries(const std::string& dir) {
    std::vector<std::string> names;
    for (const auto& n : entries(dir))
        if (!n.empty() && n[0] == '.') names.push_back(n);
    return names;
}

std::string join(const std::vector<std::string>& v) {
    std::string s;
    for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
    return s;
}

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

const sparkle::ParamSpec& spec(const std::string& key) {
    for (const auto& s : sparkle::param_specs())
        if (key == s.key) return s;
    throw std::invalid_argument("no parameter " + key);
}

// An exit code of a program that refused its input itself (not 0, not killed by a signal).
bool refused(int exit_code) { return exit_code > 0 && exit_code < 128; }

std::string describe(const CommandResult& r) {
    return "exit " + std::to_string(r.exit_code) + "\n--- stdout:\n" + r.out + "\n--- stderr:\n" + r.err;
}

// A fresh temporary folder, removed (with its permissions restored) at the end of the test.
class TempDir {
public:
    explicit TempDir(const std::string& tag) : path_(sparkle::test::make_temp_dir("cli-" + tag)) {}
    ~TempDir() {
        std::error_code ec;
        for (auto it = fs::recursive_directory_iterator(path_, ec); !ec && it != fs::end(it); it.increment(ec))
            if (it->is_directory(ec)) fs::permissions(it->path(), fs::perms::owner_all, fs::perm_options::add, ec);
        fs::permissions(path_, fs::perms::owner_all, fs::perm_options::add, ec);
        fs::remove_all(path_, ec);
    }
    TempDir(const TempDir&) = delete;
    TempDir& operator=(const TempDir&) = delete;
    const std::string& path() const { return path_; }
    std::string operator/(const std::string& name) const { return path_ + "/" + name; }

private:
    std::string path_;
};

// ------------------------------------------------------------------------------------------------
// 1. Parameter validation
// ------------------------------------------------------------------------------------------------

struct BadParameter {
    std::string name;                    // test name
    std::string args;                    // the offending options
    std::string option;                  // the option the message must name, e.g. "--tilt-spread"
    std::string value;                   // the value the message must show ("" for CLI11's own messages)
    std::string range;                   // text the message must contain ("" for CLI11's own messages)
    std::vector<std::string> skip = {};  // grid options the case gives itself
};

std::string range_of(const std::string& key) { return sparkle::allowed_range(spec(key)); }

std::vector<BadParameter> bad_parameters() {
    return {
        {"FlakeDensityZero", "--flake-density 0", "--flake-density", "0", range_of("flake-density")},
        {"FlakeDensityNegative", "--flake-density -100", "--flake-density", "-100", range_of("flake-density")},
        {"DiameterMeanZero", "--diameter-mean 0", "--diameter-mean", "0", range_of("diameter-mean")},
        {"DiameterMeanNegative", "--diameter-mean -3", "--diameter-mean", "-3", range_of("diameter-mean")},
        {"ResinIndexOne", "--resin-index 1", "--resin-index", "1", range_of("resin-index")},
        {"ResinIndexOnePointZero", "--resin-index 1.0", "--resin-index", "1", range_of("resin-index")},
        {"ResinIndexBelowOne", "--resin-index 0.9", "--resin-index", "0.9", range_of("resin-index")},
        {"TiltSpreadZero", "--tilt-spread 0", "--tilt-spread", "0", range_of("tilt-spread")},
        {"TiltSpreadNinety", "--tilt-spread 90", "--tilt-spread", "90", range_of("tilt-spread")},
        {"TiltSpreadNinetyFive", "--tilt-spread 95", "--tilt-spread", "95", range_of("tilt-spread")},
        {"TiltSpreadNan", "--tilt-spread nan", "--tilt-spread", "nan", range_of("tilt-spread")},
        {"ResinIndexNan", "--resin-index NaN", "--resin-index", "nan", range_of("resin-index")},
        {"LayerThicknessInf", "--layer-thickness inf", "--layer-thickness", "inf", range_of("layer-thickness")},
        {"SourceDiameterMinusInf", "--source-diameter -inf", "--source-diameter", "inf", range_of("source-diameter")},
        {"FlakeDensityOverflow", "--flake-density 1e400", "--flake-density", "inf", range_of("flake-density")},
        {"MetalNNan", "--metal-n 1 nan 2", "--metal-n", "nan", range_of("metal-n")},
        {"MetalKNegative", "--metal-k 1 -2 3", "--metal-k", "-2", range_of("metal-k")},
        {"UnknownFlakeKind", "--flake-kind plastic", "--flake-kind", "plastic", range_of("flake-kind")},
        {"UnknownPrecision", "--precision quad", "--precision", "quad", range_of("precision")},
        {"LevelsZero", "--levels 0", "--levels", "0", range_of("levels"), {"levels"}},
        {"LevelsTooMany", "--levels 25", "--levels", "25", range_of("levels"), {"levels"}},
        {"ThetaHResOne", "--theta-h-res 1", "--theta-h-res", "1", range_of("theta-h-res"), {"theta-h-res"}},
        {"FilmIndexBelowResin", "--flake-kind interference --film-index 1.4", "--film-index", "1.4",
         "film-index > resin-index"},
        {"FilmIndexEqualsResin", "--flake-kind interference --resin-index 1.6 --film-index 1.6", "--film-index", "1.6",
         "film-index > resin-index"},
        // CLI11's own parse errors: the option must be named, the exit code non-zero.
        {"NonNumericReal", "--tilt-spread abc", "--tilt-spread", "abc", ""},
        {"TrailingGarbage", "--flake-density 5abc", "--flake-density", "5abc", ""},
        {"FractionalInteger", "--levels 2.5", "--levels", "2.5", "", {"levels"}},
        {"MetalNTwoValues", "--metal-n 1 2", "--metal-n", "", ""},
        {"MetalNFourValues", "--metal-n 1 2 3 4", "--metal-n", "", ""},
    };
}

class BadParameterTest : public ::testing::TestWithParam<BadParameter> {};

TEST_P(BadParameterTest, RefusedWithAMessageAndNoOutput) {
    const BadParameter& p = GetParam();
    TempDir dir("bad-param");
    std::string output = dir / "lut.exr";
    CommandResult r = run_command(bake_command(p.args, output, p.skip));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, p.option)) << "the message should name " << p.option << "\n" << describe(r);
    if (!p.value.empty())
        EXPECT_TRUE(contains(r.err, p.value)) << "the message should show the value " << p.value << "\n" << describe(r);
    if (!p.range.empty())
        EXPECT_TRUE(contains(r.err, p.range)) << "the message should state the allowed range \"" << p.range << "\"\n"
                                              << describe(r);
    EXPECT_FALSE(fs::exists(output)) << "a refused bake must not write " << output;
    EXPECT_TRUE(entries(dir.path()).empty()) << "left behind: " << join(entries(dir.path()));
}

// Printed as its name: gtest_discover_tests turns ".../3  # GetParam() = TiltSpreadZero" into
// the stable ctest name ".../TiltSpreadZero" (a custom name generator or the default byte dump
// would give names that ctest cannot match to their ENVIRONMENT property).
void PrintTo(const BadParameter& p, std::ostream* os) { *os << p.name; }

INSTANTIATE_TEST_SUITE_P(Cli, BadParameterTest, ::testing::ValuesIn(bad_parameters()));

// Every invalid parameter is reported at once, not only the first one.
TEST(CliValidation, ReportsEveryInvalidParameter) {
    TempDir dir("multi");
    std::string output = dir / "lut.exr";
    CommandResult r = run_command(bake_command("--tilt-spread 95 --flake-density 0", output));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "--tilt-spread")) << describe(r);
    EXPECT_TRUE(contains(r.err, "--flake-density")) << describe(r);
    EXPECT_FALSE(fs::exists(output));
}

// An empty value is not a number: it must not silently become 0 (0 is allowed for
// diameter-spread, so the bake would go ahead with a value the user never gave).
TEST(CliValidation, EmptyValueIsRefused) {
    TempDir dir("empty-value");
    std::string output = dir / "lut.exr";
    CommandResult r = run_command(bake_command("--diameter-spread ''", output));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "--diameter-spread")) << describe(r);
    EXPECT_FALSE(fs::exists(output));
}

// A numeric option followed by another option (issue 9): CLI11 took the option as the value and
// said "Could not convert: --tilt-spread = -q", exit 104, not saying what was wrong.
TEST(CliValidation, NumericOptionWithoutAValueIsNamed) {
    TempDir dir("numeric-no-value");
    std::string output = dir / "lut.exr";
    struct Case {
        std::string args, message;
    };
    for (const Case& c : std::vector<Case>{
             {"--tilt-spread= -q", "--tilt-spread needs a value (a number), not the option -q"},
             {"--tilt-spread -q", "--tilt-spread needs a value (a number), not the option -q"},
             {"--flake-density --quiet", "--flake-density needs a value (a number), not the option --quiet"},
             {"--metal-n -q", "--metal-n needs a value (a number), not the option -q"},
             {"--tilt-spread=-q", "--tilt-spread = -q: \"-q\" is not a number"}}) {
        CommandResult r = run_command(bake_command(c.args, output));
        EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << describe(r);
        EXPECT_TRUE(contains(r.err, c.message)) << c.args << "\n" << describe(r);
        EXPECT_FALSE(fs::exists(output));
    }
    CommandResult r = run_command(bake_command("--levels --quiet", output, {"levels"}));
    EXPECT_EQ(r.exit_code, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "--levels needs a value (a whole number), not the option --quiet")) << describe(r);
    EXPECT_TRUE(contains(r.err, range_of("levels"))) << describe(r);
    // A negative number is a value, checked against the range as before.
    r = run_command(bake_command("--tilt-spread -5", output));
    EXPECT_TRUE(contains(r.err, "--tilt-spread = -5 is not allowed")) << describe(r);
}

// A key given twice in a --config file (issue 9): was "tilt-spread = 3, 4: malformed value".
TEST(CliConfig, RepeatedKeyIsNamedWithItsLines) {
    TempDir dir("cfg-repeated");
    std::string output = dir / "lut.exr";
    std::string config = dir / "paint.toml";
    write_text(config, "# paint\ntilt-spread = 3\nlevels = 2\n  tilt-spread = 4\n");
    CommandResult r = run_command(bake_command("--config " + quote(config), output));
    EXPECT_EQ(r.exit_code, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "configuration key tilt-spread is given twice (lines 2 and 4)")) << describe(r);
    EXPECT_TRUE(contains(r.err, config)) << describe(r);
    EXPECT_FALSE(fs::exists(output));
}

TEST(CliValidation, UnknownDeviceIsRefused) {
    TempDir dir("devices");
    std::string output = dir / "lut.exr";
    CommandResult r = run_command(bake_command("--devices no-such-device", output));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "--devices")) << describe(r);
    EXPECT_TRUE(contains(r.err, "no-such-device")) << describe(r);
    EXPECT_FALSE(fs::exists(output));
    EXPECT_TRUE(entries(dir.path()).empty()) << "left behind: " << join(entries(dir.path()));
}

// A kernel folder without the kernel sources is a user error, reported with the option and the
// path, not a crash (std::terminate / abort).
TEST(CliValidation, MissingKernelDirIsReportedNotACrash) {
    TempDir dir("kernel-dir");
    std::string output = dir / "lut.exr";
    std::string kernels = dir / "no-kernels";
    CommandResult r = run_command(bake_command("--kernel-dir " + quote(kernels), output));
    EXPECT_TRUE(refused(r.exit_code)) << "expected a clean error exit, not a crash\n" << describe(r);
    EXPECT_TRUE(contains(r.err, "sparkle bake: error")) << describe(r);
    EXPECT_TRUE(contains(r.err, "--kernel-dir")) << describe(r);
    EXPECT_TRUE(contains(r.err, kernels)) << describe(r);
    EXPECT_FALSE(fs::exists(output));
}

// CLI11 takes the next word as an option's value even when it is another option: `--config -q`
// read "-q" as a file name. A path option's value that starts with '-' is refused as missing.
TEST(CliValidation, PathOptionWithoutAValueIsRefused) {
    TempDir dir("no-value");
    std::string output = dir / "lut.exr";
    struct Case {
        std::string args, option;
    };
    for (const Case& c : std::vector<Case>{{"--config -q -o " + quote(output), "--config"},
                                           {"-q --kernel-dir --levels 2 -o " + quote(output), "--kernel-dir"},
                                           {"-o -q", "--output"},
                                           {"-o --quiet", "--output"}}) {
        SCOPED_TRACE(c.args);
        CommandResult r = run_command("cd " + quote(dir.path()) + " && " + cli() + " bake" + grid({"levels"}) + " " +
                                      c.args);
        EXPECT_TRUE(refused(r.exit_code)) << describe(r);
        EXPECT_TRUE(contains(r.err, c.option + " needs a value")) << describe(r);
        EXPECT_TRUE(contains(r.err, "./-")) << "the message should say how to name such a file\n" << describe(r);
        EXPECT_TRUE(entries(dir.path()).empty()) << "left behind: " << join(entries(dir.path()));
    }
}

TEST(CliValidation, UnknownSubcommandIsNamed) {
    CommandResult r = run_command(cli() + " frobnicate");
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "frobnicate")) << describe(r);
    for (const char* name : {"bake", "inspect", "devices"}) EXPECT_TRUE(contains(r.err, name)) << describe(r);
}

// An empty --devices selected every device (every name contains ""); it is refused, and so is a
// blank one. (CLI11 drops the empty items of a list like "0,", which then means "0".)
TEST(CliValidation, EmptyDevicesIsRefused) {
    TempDir dir("devices-empty");
    std::string output = dir / "lut.exr";
    for (const std::string& value : {std::string("''"), std::string("' '")}) {
        SCOPED_TRACE(value);
        CommandResult r = run_command(bake_command("--devices " + value, output));
        EXPECT_TRUE(refused(r.exit_code)) << describe(r);
        EXPECT_TRUE(contains(r.err, "--devices")) << describe(r);
        EXPECT_TRUE(contains(r.err, "empty")) << describe(r);
        EXPECT_TRUE(contains(r.err, "allowed")) << describe(r);
        EXPECT_FALSE(fs::exists(output));
    }
}

TEST(CliValidation, NoSubcommandIsRefused) {
    CommandResult r = run_command(cli());
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "subcommand")) << describe(r);
    EXPECT_TRUE(contains(r.err, "Usage: sparkle")) << "a bare sparkle prints its usage\n" << describe(r);
    EXPECT_TRUE(r.out.empty()) << describe(r);
}

// One exit status for every error (README, "Exit status"): 2, the reason on stderr, stdout empty —
// CLI11's own parse errors included (they exited 104–114); help and version exit 0.
TEST(CliValidation, EveryErrorExitsWithStatusTwo) {
    TempDir dir("status");
    std::string output = dir / "lut.exr", no_icd = "OCL_ICD_VENDORS=" + quote(dir.path()) + " ";
    const std::vector<std::pair<std::string, std::string>> errors = {
        {cli(), "a subcommand is required"},
        {cli() + " --frob", "--frob"},
        {cli() + " frobnicate", "frobnicate"},
        {cli() + " bake --frob -o " + quote(output),
         "sparkle bake: error: The following argument was not expected: --frob"},
        {cli() + " bake --levels abc -o " + quote(output), "--levels"},
        {cli() + " bake --levels 0 -o " + quote(output), "--levels"},
        {cli() + " bake --levels 1 2 -o " + quote(output), "sparkle bake: error:"},
        {cli() + " inspect", "sparkle inspect: error: FILE is required"},
        {cli() + " inspect " + quote(dir / "missing.exr"), "missing.exr"},
        {cli() + " inspect --method-map", "sparkle inspect: error:"},
        {cli() + " devices --frob", "sparkle devices: error:"},
        {no_icd + cli() + " devices", "sparkle devices: error: no OpenCL platform"},
        {no_icd + bake_command("", output), "no OpenCL platform"},
    };
    for (const auto& [command, message] : errors) {
        CommandResult r = run_command(command);
        EXPECT_EQ(r.exit_code, 2) << command << "\n" << describe(r);
        EXPECT_TRUE(contains(r.err, message)) << command << "\n" << describe(r);
        EXPECT_TRUE(r.out.empty() || contains(command, "OCL_ICD")) << command << "\n" << describe(r);
    }
    EXPECT_FALSE(fs::exists(output));
    for (const std::string& ok : {cli() + " --help", cli() + " --version", cli() + " bake --help"})
        EXPECT_EQ(run_command(ok).exit_code, 0) << ok;
}

// --json: one JSON document on stdout with the facts of the text output (nlohmann/json reads it).
TEST(CliJson, BakeInspectAndDevicesPrintJson) {
    TempDir dir("json");
    std::string output = dir / "lut.exr";
    CommandResult b = run_command(bake_command("--json", output));
    ASSERT_EQ(b.exit_code, 0) << describe(b);
    nlohmann::json bake = nlohmann::json::parse(b.out);  // the whole stdout
    EXPECT_EQ(bake["output"], output);
    const auto& grid = bake["grid"];
    size_t texels = size_t(grid["theta_h"]) * size_t(grid["theta_d"]) * size_t(grid["phi_d"]) * size_t(grid["levels"]);
    EXPECT_EQ(bake["texels"], texels);
    EXPECT_EQ(bake["channels"].size(), sparkle::channel_names().size());
    EXPECT_EQ(bake["levels"].size(), size_t(grid["levels"]));
    double share = 0;
    for (const auto& d : bake["devices"]) share += double(d["texel_share"]);
    EXPECT_NEAR(share, 1.0, 1e-12);
    EXPECT_GT(double(bake["peak"]["max_count"]), 0.0);
    EXPECT_GE(double(bake["time_s"]["total"]), double(bake["time_s"]["kernels"]));
    for (const auto& s : sparkle::param_specs()) EXPECT_TRUE(bake["configuration"].contains(s.key)) << s.key;
    EXPECT_EQ(bake["configuration"]["occlusion"], "shared");

    CommandResult i = run_command(cli() + " inspect --json " + quote(output));
    ASSERT_EQ(i.exit_code, 0) << describe(i);
    nlohmann::json inspect = nlohmann::json::parse(i.out);
    EXPECT_EQ(inspect["format"], sparkle::kLutFormatVersion);
    EXPECT_EQ(inspect["grid"], bake["grid"]);
    EXPECT_EQ(inspect["configuration"], bake["configuration"]);
    EXPECT_EQ(inspect["occlusion"], "shared");
    ASSERT_EQ(inspect["channels"].size(), sparkle::channel_names().size());
    for (const auto& ch : inspect["channels"]) EXPECT_LE(double(ch["min"]), double(ch["max"])) << ch["name"];
    EXPECT_EQ(inspect["channels"][0]["name"], "N");
    EXPECT_FLOAT_EQ(float(double(inspect["channels"][0]["max"])), float(double(bake["peak"]["max_count"])));
    for (const auto& level : inspect["sum_law_share"])
        EXPECT_NEAR(double(level["exact_table"]) + double(level["cornish_fisher"]) + double(level["gaussian"]), 1.0,
                    1e-12);

    CommandResult d = run_command(cli() + " devices --json");
    ASSERT_EQ(d.exit_code, 0) << describe(d);
    nlohmann::json devices = nlohmann::json::parse(d.out);
    ASSERT_TRUE(devices.is_array());
    ASSERT_FALSE(devices.empty());
    EXPECT_EQ(devices[0]["index"], 0);
    EXPECT_EQ(devices[0]["type"], "cpu");
}

// ------------------------------------------------------------------------------------------------
// 2. Configuration files
// ------------------------------------------------------------------------------------------------

TEST(CliConfig, UnknownKeyIsNamed) {
    TempDir dir("cfg-unknown");
    std::string config = dir / "paint.toml", output = dir / "lut.exr";
    write_text(config, "tilt-spread = 20\nbogus-key = 3\n");
    CommandResult r = run_command(bake_command("--config " + quote(config), output));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "bogus-key")) << describe(r);
    EXPECT_TRUE(contains(r.err, "--config")) << describe(r);
    EXPECT_TRUE(contains(r.err, config)) << describe(r);
    EXPECT_FALSE(fs::exists(output));
}

TEST(CliConfig, UnderscoreSpellingIsAnUnknownKey) {
    TempDir dir("cfg-underscore");
    std::string config = dir / "paint.toml", output = dir / "lut.exr";
    write_text(config, "tilt_spread = 20\n");
    CommandResult r = run_command(bake_command("--config " + quote(config), output));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "tilt_spread")) << describe(r);
    EXPECT_FALSE(fs::exists(output));
}

// Keys live at the top level; a [section] is an error whose message names the section or the
// key, readably (not CLI11's internal "paint.++" marker).
TEST(CliConfig, SectionIsRefusedReadably) {
    TempDir dir("cfg-section");
    std::string config = dir / "paint.toml", output = dir / "lut.exr";
    write_text(config, "[paint]\ntilt-spread = 20\n");
    CommandResult r = run_command(bake_command("--config " + quote(config), output));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "paint")) << describe(r);
    EXPECT_FALSE(contains(r.err, "++")) << "internal CLI11 marker in the message\n" << describe(r);
    EXPECT_FALSE(fs::exists(output));
}

TEST(CliConfig, MissingFileNamesOptionAndPath) {
    TempDir dir("cfg-missing");
    std::string config = dir / "no-such.toml", output = dir / "lut.exr";
    CommandResult r = run_command(bake_command("--config " + quote(config), output));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "--config")) << describe(r);
    EXPECT_TRUE(contains(r.err, config)) << describe(r);
    EXPECT_FALSE(fs::exists(output));
    EXPECT_TRUE(entries(dir.path()).empty()) << "left behind: " << join(entries(dir.path()));
}

// Permission bits: only meaningful when not root (root reads a mode-0 file).
TEST(CliConfig, UnreadableFileNamesOptionAndPath) {
    if (geteuid() == 0)
        GTEST_SKIP() << "running as root: permission bits do not stop root from reading; "
                        "CliConfig.FolderIsRefused covers an unreadable --config for root";
    TempDir dir("cfg-unreadable");
    std::string output = dir / "lut.exr";
    std::string config = dir / "secret.toml";
    write_text(config, "tilt-spread = 20\n");
    ASSERT_EQ(::chmod(config.c_str(), 0), 0);
    CommandResult r = run_command(bake_command("--config " + quote(config), output));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "--config")) << describe(r);
    EXPECT_TRUE(contains(r.err, config)) << describe(r);
    EXPECT_FALSE(fs::exists(output));
}

// A folder given as --config must be refused (root or not), not read as an empty file.
TEST(CliConfig, FolderIsRefused) {
    TempDir dir("cfg-folder");
    std::string config = dir / "conf.d", output = dir / "lut.exr";
    fs::create_directory(config);
    CommandResult r = run_command(bake_command("--config " + quote(config), output));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "--config")) << describe(r);
    EXPECT_TRUE(contains(r.err, config)) << describe(r);
    EXPECT_FALSE(fs::exists(output));
}

TEST(CliConfig, MalformedValueIsRefused) {
    TempDir dir("cfg-malformed");
    std::string output = dir / "lut.exr";
    struct Case {
        std::string text, key;
        bool names_file;  // a malformed value is a file error; an out-of-range one names the option
    };
    for (const Case& c : std::vector<Case>{{"tilt-spread = abc\n", "tilt-spread", true},
                                           {"metal-n = [1, 2]\n", "metal-n", true},
                                           {"flake-density = 5abc\n", "flake-density", true},
                                           {"levels = 2.5\n", "levels", true},
                                           {"levels = 1e20\n", "levels", false}}) {
        SCOPED_TRACE(c.text);
        std::string config = dir / "paint.toml";
        write_text(config, c.text);
        CommandResult r = run_command(bake_command("--config " + quote(config), output, {"levels"}));
        EXPECT_TRUE(refused(r.exit_code)) << describe(r);
        EXPECT_TRUE(contains(r.err, c.key)) << describe(r);
        if (c.names_file) EXPECT_TRUE(contains(r.err, config)) << describe(r);
        EXPECT_FALSE(fs::exists(output));
        fs::remove(output);
    }
}

TEST(CliConfig, OutOfRangeValueInFileIsRefused) {
    TempDir dir("cfg-range");
    std::string config = dir / "paint.toml", output = dir / "lut.exr";
    write_text(config, "tilt-spread = 95\n");
    CommandResult r = run_command(bake_command("--config " + quote(config), output));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "--tilt-spread")) << describe(r);
    EXPECT_TRUE(contains(r.err, "95")) << describe(r);
    EXPECT_TRUE(contains(r.err, range_of("tilt-spread"))) << describe(r);
    EXPECT_FALSE(fs::exists(output));
}

// A valid file is used; options given on the command line win over it; `inspect --config`
// prints the effective configuration, which reads back as the same configuration.
// A --config file in the TOML v1.0 forms CLI11's reader refused (issue 10): a multi-line array,
// digit separators, a literal string, a comment after a value; and an unclosed array, which that
// reader baked with its last element lost, refused with its line and nothing written.
TEST(CliConfig, TomlOneZeroFilesAreReadAndBrokenOnesRefused) {
    TempDir dir("cfg-toml");
    std::string config = dir / "paint.toml", broken = dir / "broken.toml", output = dir / "lut.exr";
    write_text(config, "metal-k = [\n  7.5,  # red\n  6.5,\n  5.5,\n]\n"
                       "flake-density = 12_000\nflake-kind = 'metal'\n"
                       "theta-h-res = 8\ntheta-d-res = 4\nphi-d-res = 2\nlevels = 2\n");
    CommandResult r = run_command(cli() + " bake -q --config " + quote(config) + " -o " + quote(output));
    ASSERT_EQ(r.exit_code, 0) << describe(r);
    CommandResult shown = run_command(cli() + " inspect " + quote(output) + " --config");
    ASSERT_EQ(shown.exit_code, 0) << describe(shown);
    EXPECT_TRUE(contains(shown.out, "\nmetal-k = [7.5, 6.5, 5.5] ")) << shown.out;
    EXPECT_TRUE(contains(shown.out, "\nflake-density = 12000 ")) << shown.out;
    write_text(broken, "levels = 2\nmetal-k = [7.5, 6.5, 5.5\n");
    std::string other = dir / "other.exr";
    r = run_command(cli() + " bake -q --config " + quote(broken) + " -o " + quote(other));
    EXPECT_EQ(r.exit_code, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "not valid TOML: line 2 (metal-k = [7.5, 6.5, 5.5)")) << describe(r);
    EXPECT_FALSE(fs::exists(other));
}

TEST(CliConfig, FileIsUsedAndCommandLineWins) {
    TempDir dir("cfg-valid");
    std::string config = dir / "paint.toml", output = dir / "lut.exr";
    write_text(config, "# a custom paint on the small test grid\n"
                       "flake-density = 5000\n"
                       "tilt-spread = 20\n"
                       "metal-n = [1, 2, 3]\n"
                       "metal-k = [4, 5, 6]\n"
                       "flake-kind = \"interference\"\n"
                       "theta-h-res = 8\ntheta-d-res = 4\nphi-d-res = 2\nlevels = 2\n");
    std::string cmd = cli() + " bake -q --config " + quote(config) + " --tilt-spread 33 --metal-n 1.1 1.2 1.3 -o " +
                      quote(output);
    CommandResult r = run_command(cmd);
    ASSERT_EQ(r.exit_code, 0) << describe(r);
    ASSERT_TRUE(fs::exists(output));

    CommandResult shown = run_command(cli() + " inspect " + quote(output) + " --config");
    ASSERT_EQ(shown.exit_code, 0) << describe(shown);
    auto has_line = [&](const std::string& line) {
        return std::regex_search(shown.out, std::regex("(^|\n)" + line + " "));
    };
    EXPECT_TRUE(has_line("flake-density = 5000")) << shown.out;           // from the file
    EXPECT_TRUE(has_line("flake-kind = \"interference\"")) << shown.out;  // from the file
    EXPECT_TRUE(has_line("metal-k = \\[4, 5, 6\\]")) << shown.out;        // from the file
    EXPECT_TRUE(has_line("tilt-spread = 33")) << shown.out;               // command line wins
    EXPECT_TRUE(has_line("metal-n = \\[1.1, 1.2, 1.3\\]")) << shown.out;  // command line wins
    EXPECT_TRUE(has_line("theta-h-res = 8")) << shown.out;
    EXPECT_TRUE(has_line("levels = 2")) << shown.out;
    EXPECT_TRUE(has_line("diameter-mean = 15")) << shown.out;  // default

    // The printed configuration is itself a valid --config file giving the same bake.
    std::string again = dir / "again.toml", output2 = dir / "lut2.exr";
    write_text(again, shown.out);
    CommandResult r2 = run_command(cli() + " bake -q --config " + quote(again) + " -o " + quote(output2));
    ASSERT_EQ(r2.exit_code, 0) << describe(r2);
    CommandResult shown2 = run_command(cli() + " inspect " + quote(output2) + " --config");
    ASSERT_EQ(shown2.exit_code, 0) << describe(shown2);
    EXPECT_EQ(shown2.out, shown.out);
    EXPECT_TRUE(hidden_entries(dir.path()).empty()) << "left behind: " << join(hidden_entries(dir.path()));
}

// Several files: a paint, then a light. Each file sets only its own keys; later files override
// earlier ones; the command line overrides them all.
TEST(CliConfig, SeveralFilesLayerInOrder) {
    TempDir dir("cfg-layers");
    std::string paint = dir / "paint.toml", light = dir / "light.toml", output = dir / "lut.exr";
    write_text(paint, "tilt-spread = 7\nsource-diameter = 1\nlevels = 3\n");
    write_text(light, "source-diameter = 20\n");
    CommandResult r = run_command(cli() + " bake -q --theta-h-res 8 --theta-d-res 4 --phi-d-res 2 --config " +
                                  quote(paint) + " --config " + quote(light) + " --levels 2 -o " + quote(output));
    ASSERT_EQ(r.exit_code, 0) << describe(r);
    CommandResult shown = run_command(cli() + " inspect " + quote(output) + " --config");
    ASSERT_EQ(shown.exit_code, 0) << describe(shown);
    auto has_line = [&](const std::string& line) {
        return std::regex_search(shown.out, std::regex("(^|\n)" + line + " "));
    };
    EXPECT_TRUE(has_line("tilt-spread = 7")) << shown.out;       // only the first file sets it
    EXPECT_TRUE(has_line("source-diameter = 20")) << shown.out;  // the later file wins
    EXPECT_TRUE(has_line("levels = 2")) << shown.out;            // the command line wins
}

// ------------------------------------------------------------------------------------------------
// 3. Output checks
// ------------------------------------------------------------------------------------------------

TEST(CliOutput, NonexistentFolderIsRefused) {
    TempDir dir("out-missing");
    std::string folder = dir / "no-such-folder", output = folder + "/lut.exr";
    CommandResult r = run_command(bake_command("", output));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "--output")) << describe(r);
    EXPECT_TRUE(contains(r.err, output)) << describe(r);
    EXPECT_FALSE(fs::exists(folder)) << "the folder must not be created";
    EXPECT_TRUE(entries(dir.path()).empty()) << "left behind: " << join(entries(dir.path()));
}

// Permission bits: only meaningful when not root (root writes into a 0555 folder).
TEST(CliOutput, ReadOnlyFolderIsRefused) {
    if (geteuid() == 0)
        GTEST_SKIP() << "running as root: permission bits do not stop root from writing; "
                        "CliOutput.ReadOnlyFileSystemIsRefused covers root";
    TempDir dir("out-readonly");
    std::string folder = dir / "ro", output = folder + "/lut.exr";
    fs::create_directory(folder);
    ASSERT_EQ(::chmod(folder.c_str(), 0555), 0);
    CommandResult r = run_command(bake_command("", output));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "--output")) << describe(r);
    EXPECT_TRUE(contains(r.err, "not writable")) << describe(r);
    EXPECT_TRUE(entries(folder).empty()) << "left behind: " << join(entries(folder));
}

// /proc takes no new files, even from root.
TEST(CliOutput, ReadOnlyFileSystemIsRefused) {
    if (!fs::is_directory("/proc/self")) GTEST_SKIP() << "no /proc on this system";
    std::string output = "/proc/sparkle-test-" + std::to_string(getpid()) + ".exr";
    CommandResult r = run_command(bake_command("", output));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "--output")) << describe(r);
    EXPECT_TRUE(contains(r.err, output)) << describe(r);
    EXPECT_TRUE(contains(r.err, "not writable")) << describe(r);
    EXPECT_FALSE(fs::exists(output));
}

// A path below a regular file cannot be written by anyone, root included.
TEST(CliOutput, ParentIsARegularFileIsRefused) {
    TempDir dir("out-parent-file");
    std::string file = dir / "plain.txt", output = file + "/lut.exr";
    write_text(file, "not a folder\n");
    CommandResult r = run_command(bake_command("", output));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "--output")) << describe(r);
    EXPECT_TRUE(contains(r.err, output)) << describe(r);
    EXPECT_EQ(read_text(file), "not a folder\n");
    EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"plain.txt"});
}

TEST(CliOutput, OutputThatIsAFolderIsRefused) {
    TempDir dir("out-is-folder");
    std::string folder = dir / "lut.exr";
    fs::create_directory(folder);
    for (const std::string& output : {folder, folder + "/"}) {
        SCOPED_TRACE(output);
        CommandResult r = run_command(bake_command("", output));
        EXPECT_TRUE(refused(r.exit_code)) << describe(r);
        EXPECT_TRUE(contains(r.err, "--output")) << describe(r);
        EXPECT_TRUE(contains(r.err, "folder")) << describe(r);
        EXPECT_TRUE(fs::is_directory(folder));
        EXPECT_TRUE(entries(folder).empty()) << "left behind: " << join(entries(folder));
        EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"lut.exr"});
    }
}

// What exists at the output path and is not a regular file is not replaced: a FIFO, a symlink (to
// a regular file: both stay as they were), a device node.
TEST(CliOutput, NonRegularOutputIsRefused) {
    TempDir dir("out-nonregular");
    std::string fifo = dir / "fifo.exr", link = dir / "link.exr", target = dir / "target.txt", node = dir / "null.exr";
    ASSERT_EQ(mkfifo(fifo.c_str(), 0644), 0);
    write_text(target, "the symlink's target\n");
    fs::create_symlink("target.txt", link);
    bool have_node = mknod(node.c_str(), S_IFCHR | 0666, makedev(1, 3)) == 0;
    struct Case {
        std::string path, kind;
    };
    std::vector<Case> cases = {{fifo, "FIFO"}, {link, "symbolic link"}};
    if (have_node) cases.push_back({node, "device"});
    for (const Case& c : cases) {
        SCOPED_TRACE(c.path);
        CommandResult r = run_command(bake_command("", c.path));
        EXPECT_TRUE(refused(r.exit_code)) << describe(r);
        EXPECT_TRUE(contains(r.err, "--output")) << describe(r);
        EXPECT_TRUE(contains(r.err, c.path)) << describe(r);
        EXPECT_TRUE(contains(r.err, c.kind)) << describe(r);
        EXPECT_TRUE(contains(r.err, "not a regular file")) << describe(r);
    }
    EXPECT_TRUE(fs::is_fifo(fs::symlink_status(fifo)));
    EXPECT_TRUE(fs::is_symlink(fs::symlink_status(link)));
    if (fs::is_symlink(fs::symlink_status(link))) EXPECT_EQ(fs::read_symlink(link), fs::path("target.txt"));
    EXPECT_EQ(read_text(target), "the symlink's target\n");
    if (have_node) EXPECT_TRUE(fs::is_character_file(fs::symlink_status(node)));
    EXPECT_TRUE(hidden_entries(dir.path()).empty()) << "left behind: " << join(hidden_entries(dir.path()));
}

// `-o -` wrote a file named "-": a LUT cannot go to standard output (it is renamed into place),
// so it is refused, saying how to name such a file.
TEST(CliOutput, DashOutputIsRefused) {
    TempDir dir("out-dash");
    CommandResult r = run_command("cd " + quote(dir.path()) + " && " + cli() + " bake" + grid() + " -q -o -");
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "--output = -")) << describe(r);
    EXPECT_TRUE(contains(r.err, "standard output")) << describe(r);
    EXPECT_TRUE(contains(r.err, "./-")) << describe(r);
    EXPECT_TRUE(entries(dir.path()).empty()) << "left behind: " << join(entries(dir.path()));
}

// A bake killed while writing (SIGKILL) leaves its temporary; the next bake to the same output
// removes it, since its process is gone, and keeps a live process's one.
TEST(CliOutput, StaleTemporaryOfAKilledBakeIsRemoved) {
    TempDir dir("out-stale");
    std::string output = dir / "lut.exr";
    pid_t dead = fork();
    if (dead == 0) _exit(0);
    waitpid(dead, nullptr, 0);
    std::string stale = dir / (".lut.exr.tmp-" + std::to_string(dead)), live = dir / ".lut.exr.tmp-1";
    write_text(stale, "half a LUT");
    write_text(live, "a LUT being written by process 1");
    CommandResult r = run_command(bake_command("", output));
    ASSERT_EQ(r.exit_code, 0) << describe(r);
    EXPECT_FALSE(fs::exists(stale)) << "the killed bake's temporary is still there";
    EXPECT_TRUE(fs::exists(live));
    EXPECT_TRUE(fs::is_regular_file(output));
}

// A file size limit (ulimit -f): SIGXFSZ killed the bake mid-write and left its temporary. Now
// the write fails with EFBIG like a full disk: a message, exit 2, no temporary, the old LUT kept.
// Runs `command` through /bin/sh in a forked child whose address space is limited to `bytes`
// (setrlimit RLIMIT_AS), capturing stderr into `err_path`; returns the exit status.
int run_with_address_limit(const std::string& command, rlim_t bytes, const std::string& err_path) {
    pid_t pid = fork();
    if (pid == 0) {
        struct rlimit rl {
            bytes, bytes
        };
        if (setrlimit(RLIMIT_AS, &rl) != 0) _exit(126);
        std::string line = command + " 2>" + quote(err_path);
        execl("/bin/sh", "sh", "-c", line.c_str(), static_cast<char*>(nullptr));
        _exit(127);
    }
    int status = 0;
    waitpid(pid, &status, 0);
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

// A file of a few kB must not make the reader allocate much: OpenEXR allocates what a header's
// size fields say (a 6.8 kB file found by the fuzzer had it allocate 1.9 GB). Every seed of the
// reader's fuzzer is inspected in a 512 MiB address space (std::bad_alloc would come back as a
// message naming memory); RSS would not show it, since an allocation is not touched.
TEST(CliMemory, FuzzCorpusIsInspectedInASmallAddressSpace) {
#if defined(__SANITIZE_ADDRESS__)
    GTEST_SKIP() << "not under AddressSanitizer: RLIMIT_AS leaves no room for its shadow memory";
#endif
    TempDir dir("corpus");
    std::string err = dir / "err.txt";
    int files = 0;
    for (const auto& entry : fs::directory_iterator(sparkle::test::source_dir() + "/tests/fuzz/corpus/lut")) {
        ++files;
        int rc = run_with_address_limit(cli() + " inspect " + quote(entry.path().string()) + " >/dev/null",
                                        rlim_t(512) << 20, err);
        std::string message = read_text(err);
        EXPECT_TRUE(rc == 0 || rc == 2) << entry.path() << ": exit " << rc << ": " << message;
        EXPECT_FALSE(contains(message, "alloc") || contains(message, "memory")) << entry.path() << ": " << message;
    }
    EXPECT_GE(files, 5);
}

// The largest grids need GiBs: under an address-space limit the bake ended in std::bad_alloc
// after computing (issue 9). It now estimates what it needs before allocating and refuses with
// the estimate, the limit and the options that shrink it; a grid that fits still bakes.
TEST(CliMemory, BakeThatDoesNotFitTheAddressSpaceIsRefusedUpFront) {
#if defined(__SANITIZE_ADDRESS__)
    // AddressSanitizer reserves ~15 TB of shadow address space at start-up, which any RLIMIT_AS
    // forbids: the child could not even start. The Release suite (make test) runs this test.
    GTEST_SKIP() << "not under AddressSanitizer: RLIMIT_AS leaves no room for its shadow memory";
#endif
    TempDir dir("memory");
    std::string output = dir / "lut.exr", err = dir / "err.txt";
    write_text(output, "previous LUT");
    const rlim_t limit = rlim_t(2000) << 20;  // 2000 MiB; the grid below needs 2.06 GiB for its LUT alone
    int rc = run_with_address_limit(cli() +
                                        " bake --theta-h-res 1024 --theta-d-res 1024 --phi-d-res 16 "
                                        "--levels 1 -q -o " +
                                        quote(output),
                                    limit, err);
    std::string message = read_text(err);
    EXPECT_EQ(rc, 2) << message;
    EXPECT_TRUE(contains(message, "this bake needs about")) << message;
    EXPECT_TRUE(contains(message, "RLIMIT_AS")) << message;
    EXPECT_TRUE(contains(message, "1.95 GiB")) << message;  // the limit
    EXPECT_TRUE(contains(message, "--theta-h-res × --theta-d-res × --phi-d-res × --levels")) << message;
    EXPECT_EQ(read_text(output), "previous LUT");
    fs::remove(err);
    EXPECT_EQ(entries(dir.path()).size(), 1u) << join(entries(dir.path()));
    rc = run_with_address_limit(bake_command("", output), limit, err);
    EXPECT_EQ(rc, 0) << read_text(err);
    EXPECT_NE(read_text(output), "previous LUT");
}

TEST(CliOutput, FileSizeLimitIsReportedAndNothingIsLost) {
    TempDir dir("out-fsize");
    std::string output = dir / "lut.exr";
    // 35 MB of LUT; first baked without a limit (it also fills the kernel cache, which the limited
    // run then only reads).
    std::string bake = cli() + " bake --theta-h-res 128 --theta-d-res 32 --phi-d-res 16 --levels 6 -q -o " +
                       quote(output);
    CommandResult first = run_command(bake);
    ASSERT_EQ(first.exit_code, 0) << describe(first);
    std::string before = read_text(output);
    CommandResult r = run_command("ulimit -f 2048; " + bake);  // 1 MiB in 512-byte blocks (dash)
    EXPECT_EQ(r.exit_code, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "writing " + output + " failed")) << describe(r);
    EXPECT_TRUE(contains(r.err, "File too large")) << describe(r);
    EXPECT_TRUE(contains(r.err, "nothing was written")) << describe(r);
    EXPECT_TRUE(read_text(output) == before) << "the previous LUT was changed";
    EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"lut.exr"}) << "left behind: " << join(entries(dir.path()));
}

// A folder that cannot take a new file for another reason than permissions reports the system's
// reason (here a file system with no free inode: "No space left on device").
TEST(CliOutput, FullFolderReportsTheRealError) {
    TempDir dir("out-full");
    std::string mount_point = dir / "full";
    fs::create_directory(mount_point);
    if (mount("tmpfs", mount_point.c_str(), "tmpfs", 0, "size=64k,nr_inodes=1") != 0)
        GTEST_SKIP() << "cannot mount a small tmpfs here (needs CAP_SYS_ADMIN)";
    std::string output = mount_point + "/lut.exr";
    CommandResult r = run_command(bake_command("", output));
    umount(mount_point.c_str());
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "--output")) << describe(r);
    EXPECT_TRUE(contains(r.err, "No space left on device")) << describe(r);
    EXPECT_FALSE(contains(r.err, "not writable")) << describe(r);
}

// A 250-byte file name is valid (the limit is 255): it was refused as "not writable" because the
// probe and temporary names add a prefix and suffix. One over the limit names the real error.
TEST(CliOutput, LongFileNames) {
    TempDir dir("out-long");
    std::string name = std::string(246, 'n') + ".exr";
    CommandResult r = run_command(bake_command("", dir / name));
    EXPECT_EQ(r.exit_code, 0) << describe(r);
    EXPECT_EQ(entries(dir.path()), std::vector<std::string>{name});
    std::string too_long = std::string(252, 'n') + ".exr";
    CommandResult t = run_command(bake_command("", dir / too_long));
    EXPECT_TRUE(refused(t.exit_code)) << describe(t);
    EXPECT_TRUE(contains(t.err, "--output")) << describe(t);
    EXPECT_TRUE(contains(t.err, "File name too long")) << describe(t);
    EXPECT_EQ(entries(dir.path()), std::vector<std::string>{name});
}

// An existing output file is left byte-identical by every failing bake.
TEST(CliOutput, ExistingOutputUntouchedWhenBakeFails) {
    TempDir dir("out-sentinel");
    std::string output = dir / "lut.exr", config = dir / "bad.toml";
    write_text(config, "bogus-key = 1\n");
    const std::string sentinel = std::string("SENTINEL: must survive a failing bake\n\0\xff", 40);
    struct Case {
        std::string name, command;
    };
    std::vector<Case> cases = {
        {"out of range", bake_command("--tilt-spread 95", output)},
        {"not a number", bake_command("--tilt-spread abc", output)},
        {"wrong count", bake_command("--metal-n 1 2", output)},
        {"unknown kind", bake_command("--flake-kind plastic", output)},
        {"bad config", bake_command("--config " + quote(config), output)},
        {"unknown device", bake_command("--devices no-such-device", output)},
        {"every device fails", "SPARKLE_INJECT_FAULT=0:0 " + bake_command("", output)},
    };
    for (const Case& c : cases) {
        SCOPED_TRACE(c.name);
        write_text(output, sentinel);
        CommandResult r = run_command(c.command);
        EXPECT_TRUE(refused(r.exit_code)) << describe(r);
        EXPECT_FALSE(r.err.empty()) << describe(r);
        EXPECT_EQ(read_text(output), sentinel) << "the existing output file was changed";
        EXPECT_TRUE(hidden_entries(dir.path()).empty()) << "left behind: " << join(hidden_entries(dir.path()));
    }
}

// ------------------------------------------------------------------------------------------------
// 4. Success path, inspect, version, help
// ------------------------------------------------------------------------------------------------

TEST(CliBake, SmallBakeWritesTheFileAndNoTemporaries) {
    TempDir dir("bake");
    std::string output = dir / "lut.exr";
    write_text(output, "an older file, replaced by the bake\n");
    CommandResult r = run_command(cli() + " bake" + grid() + " -o " + quote(output));
    ASSERT_EQ(r.exit_code, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "wrote " + output)) << describe(r);
    ASSERT_TRUE(fs::is_regular_file(output));
    EXPECT_GT(fs::file_size(output), 1000u);
    EXPECT_EQ(read_text(output).substr(0, 4), std::string("\x76\x2f\x31\x01", 4)) << "not an OpenEXR file";
    EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"lut.exr"}) << "left behind: " << join(entries(dir.path()));
}

TEST(CliBake, QuietBakePrintsNothing) {
    TempDir dir("bake-quiet");
    std::string output = dir / "lut.exr";
    CommandResult r = run_command(bake_command("", output));
    ASSERT_EQ(r.exit_code, 0) << describe(r);
    EXPECT_TRUE(r.out.empty()) << describe(r);
    EXPECT_TRUE(fs::is_regular_file(output));
    EXPECT_TRUE(hidden_entries(dir.path()).empty()) << "left behind: " << join(hidden_entries(dir.path()));
}

TEST(CliInspect, ListsChannelsAndLevels) {
    TempDir dir("inspect");
    std::string output = dir / "lut.exr";
    CommandResult b = run_command(bake_command("", output));
    ASSERT_EQ(b.exit_code, 0) << describe(b);
    CommandResult r = run_command(cli() + " inspect " + quote(output));
    ASSERT_EQ(r.exit_code, 0) << describe(r);
    for (const std::string& name : sparkle::channel_names())
        EXPECT_TRUE(
            std::regex_search(r.out, std::regex("\n  " + std::regex_replace(name, std::regex("\\."), "\\.") + " ")))
            << "channel " << name << " missing\n"
            << r.out;
    for (const char* name : {"N", "P0", "mean.R", "sparkle.G", "var.B", "quantile.00"})
        EXPECT_TRUE(contains(r.out, std::string("  ") + name + " ")) << name << "\n" << r.out;
    EXPECT_TRUE(contains(r.out, "levels")) << r.out;
    EXPECT_TRUE(std::regex_search(r.out, std::regex("\n +0: footprint"))) << r.out;
    EXPECT_TRUE(std::regex_search(r.out, std::regex("\n +1: footprint"))) << r.out;
    EXPECT_FALSE(std::regex_search(r.out, std::regex("\n +2: footprint"))) << "only 2 levels were baked\n" << r.out;
    EXPECT_TRUE(contains(r.out, "theta_h' 8 texels, theta_h' = 41.81 deg u^")) << r.out;
    EXPECT_TRUE(contains(r.out, std::string("sparkle ") + sparkle::kVersion)) << r.out;
    EXPECT_TRUE(contains(r.out, "configuration:")) << r.out;
    EXPECT_TRUE(contains(r.out, "\nocclusion: shared: ")) << r.out;
    b = run_command(bake_command("--occlusion independent", output));
    ASSERT_EQ(b.exit_code, 0) << describe(b);
    r = run_command(cli() + " inspect " + quote(output));
    EXPECT_TRUE(contains(r.out, "\nocclusion: independent: ")) << r.out;
}

// Which law of the sum served which texel: shares per level and, with --method-map, one level's
// (θ_d × θ_h) map whose letters are the `method` channel; a level or slice out of range is refused.
TEST(CliInspect, ShowsTheSumLawPerTexel) {
    TempDir dir("inspect-methods");
    std::string output = dir / "lut.exr";
    CommandResult b = run_command(bake_command("--base-texel 3", output, {"levels"}) + " --levels 9");
    ASSERT_EQ(b.exit_code, 0) << describe(b);
    sparkle::Lut lut = sparkle::read_lut(output);
    CommandResult r = run_command(cli() + " inspect " + quote(output) + " --method-map 8 --phi-d 1");
    ASSERT_EQ(r.exit_code, 0) << describe(r);
    EXPECT_TRUE(contains(r.out, "sum law per texel")) << r.out;
    std::string expected;
    const char letters[] = "ECG";
    bool all_laws[3] = {false, false, false};
    for (int j = 0; j < lut.config.theta_d_res; ++j) {
        expected += "\n  ";
        for (int i = 0; i < lut.config.theta_h_res; ++i) {
            int m = int(lut.value(SPK_CH_METHOD, lut.texel_index(8, 1, j, i)));
            ASSERT_TRUE(m >= 0 && m < 3) << "method " << m;
            expected += letters[m];
            all_laws[m] = true;
        }
    }
    EXPECT_TRUE(contains(r.out, expected + "\n")) << "expected map:" << expected << "\n" << r.out;
    std::string sources;
    for (int j = 0; j < lut.config.theta_d_res; ++j) {
        sources += "\n  ";
        for (int i = 0; i < lut.config.theta_h_res; ++i)
            sources += lut.value(SPK_CH_SOURCE, lut.texel_index(8, 1, j, i)) > 0.5f ? 'D' : 's';
    }
    EXPECT_TRUE(contains(r.out, "source map") && contains(r.out, sources + "\n")) << "expected source map:" << sources;
    EXPECT_TRUE(all_laws[0] && all_laws[1] && all_laws[2]) << "level 8 at a 3 mm base texel should need all three laws";
    for (const char* bad : {" --method-map 9", " --method-map 2 --phi-d 7"}) {
        CommandResult e = run_command(cli() + " inspect " + quote(output) + bad);
        EXPECT_TRUE(refused(e.exit_code)) << bad << describe(e);
        EXPECT_TRUE(contains(e.err, "allowed")) << bad << describe(e);
    }
}

// --method-map takes a level (0 .. levels - 1): a negative one printed no map and exited 0;
// --phi-d means nothing without --method-map and was ignored.
TEST(CliInspect, MethodMapOptionsAreChecked) {
    TempDir dir("inspect-options");
    std::string output = dir / "lut.exr";
    CommandResult b = run_command(bake_command("", output));
    ASSERT_EQ(b.exit_code, 0) << describe(b);
    struct Case {
        std::string args, option, value, allowed;
    };
    for (const Case& c : std::vector<Case>{{" --method-map -5", "--method-map", "-5", "allowed 0..1"},
                                           {" --phi-d 99", "--phi-d", "99", "--method-map"},
                                           {" --phi-d 0", "--phi-d", "0", "--method-map"},
                                           {" --method-map 0 --phi-d -1", "--phi-d", "-1", "allowed 0..1"}}) {
        SCOPED_TRACE(c.args);
        CommandResult r = run_command(cli() + " inspect " + quote(output) + c.args);
        EXPECT_TRUE(refused(r.exit_code)) << describe(r);
        EXPECT_TRUE(contains(r.err, c.option + " = " + c.value)) << describe(r);
        EXPECT_TRUE(contains(r.err, c.allowed)) << describe(r);
    }
}

// A LUT whose embedded configuration says levels = phi-d-res = -1 (its image 8 rows, which the
// old size check took as (-1)(-1)(8)): inspect overflowed a heap buffer; now it is refused.
TEST(CliInspect, LyingConfigurationIsRefusedNotACrash) {
    TempDir dir("inspect-lie");
    std::string file = dir / "lie.exr";
    std::string text = sparkle::to_toml(sparkle::test::small_config());
    auto set = [&](const std::string& key, const std::string& value) {
        size_t at = text.find("\n" + key + " = ") + key.size() + 4;
        text.replace(at, text.find("    #", at) - at, value);
    };
    set("levels", "-1");
    set("phi-d-res", "-1");
    sparkle::test::write_crafted_lut(file, text, 16, 8);
    for (const char* args : {"", " --config", " --method-map 0"}) {
        SCOPED_TRACE(args);
        CommandResult r = run_command(cli() + " inspect " + quote(file) + args);
        EXPECT_TRUE(refused(r.exit_code)) << describe(r);
        EXPECT_TRUE(contains(r.err, file)) << describe(r);
        EXPECT_TRUE(contains(r.err, "--levels = -1")) << describe(r);
    }
}

// A FIFO blocked inspect forever; a folder or a device is not a LUT either.
TEST(CliInspect, NonRegularFilesAreRefused) {
    TempDir dir("inspect-nonregular");
    std::string fifo = dir / "fifo.exr";
    ASSERT_EQ(mkfifo(fifo.c_str(), 0644), 0);
    struct Case {
        std::string path, kind;
    };
    for (const Case& c : std::vector<Case>{{fifo, "FIFO"}, {dir.path(), "folder"}, {"/dev/null", "device"}}) {
        SCOPED_TRACE(c.path);
        CommandResult r = run_command("timeout 20 " + cli() + " inspect " + quote(c.path));
        EXPECT_NE(r.exit_code, 124) << "inspect blocked";
        EXPECT_TRUE(refused(r.exit_code)) << describe(r);
        EXPECT_TRUE(contains(r.err, c.path)) << describe(r);
        EXPECT_TRUE(contains(r.err, "not a regular file")) << describe(r);
        EXPECT_TRUE(contains(r.err, c.kind)) << describe(r);
    }
}

TEST(CliInspect, TextFileIsRefused) {
    TempDir dir("inspect-text");
    std::string file = dir / "notes.exr";
    write_text(file, "This is a text file, not an OpenEXR LUT.\nSecond line of text.\n");
    CommandResult r = run_command(cli() + " inspect " + quote(file));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "sparkle inspect: error")) << describe(r);
    EXPECT_TRUE(contains(r.err, file)) << describe(r);
}

TEST(CliInspect, MissingAndEmptyFilesAreRefused) {
    TempDir dir("inspect-missing");
    std::string missing = dir / "none.exr", empty = dir / "empty.exr";
    write_text(empty, "");
    for (const std::string& file : {missing, empty}) {
        SCOPED_TRACE(file);
        CommandResult r = run_command(cli() + " inspect " + quote(file));
        EXPECT_TRUE(refused(r.exit_code)) << describe(r);
        EXPECT_TRUE(contains(r.err, file)) << describe(r);
    }
}

// A valid OpenEXR image that was not written by `sparkle bake`.
TEST(CliInspect, PlainExrIsNotALut) {
    TempDir dir("inspect-plain");
    std::string file = dir / "plain.exr";
    {
        Imf::Header header(4, 4);
        header.channels().insert("Y", Imf::Channel(Imf::FLOAT));
        std::vector<float> pixels(16, 0.5f);
        Imf::FrameBuffer frame;
        frame.insert("Y", Imf::Slice(Imf::FLOAT, (char*)pixels.data(), sizeof(float), 4 * sizeof(float)));
        Imf::OutputFile out(file.c_str(), header);
        out.setFrameBuffer(frame);
        out.writePixels(4);
    }
    CommandResult r = run_command(cli() + " inspect " + quote(file));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, "not a sparkle LUT")) << describe(r);
    EXPECT_TRUE(contains(r.err, file)) << describe(r);
}

TEST(CliInspect, TruncatedLutIsRefused) {
    TempDir dir("inspect-truncated");
    std::string output = dir / "lut.exr", cut = dir / "cut.exr";
    CommandResult b = run_command(bake_command("", output));
    ASSERT_EQ(b.exit_code, 0) << describe(b);
    std::string bytes = read_text(output);
    write_text(cut, bytes.substr(0, bytes.size() / 3));
    CommandResult r = run_command(cli() + " inspect " + quote(cut));
    EXPECT_TRUE(refused(r.exit_code)) << describe(r);
    EXPECT_TRUE(contains(r.err, cut)) << describe(r);
}

TEST(CliMisc, VersionPrintsNameAndVersion) {
    CommandResult r = run_command(cli() + " --version");
    ASSERT_EQ(r.exit_code, 0) << describe(r);
    EXPECT_TRUE(std::regex_search(r.out, std::regex("sparkle [0-9]+\\.[0-9]+"))) << describe(r);
    EXPECT_TRUE(contains(r.out, sparkle::kVersion)) << describe(r);
}

TEST(CliMisc, BakeHelpMentionsEveryParameter) {
    CommandResult r = run_command(cli() + " bake --help");
    ASSERT_EQ(r.exit_code, 0) << describe(r);
    ASSERT_FALSE(sparkle::param_specs().empty());
    for (const sparkle::ParamSpec& s : sparkle::param_specs()) {
        std::string option = std::string("--") + s.key;
        EXPECT_TRUE(std::regex_search(r.out, std::regex(option + "[ =\n]"))) << option << " missing from help";
        EXPECT_TRUE(contains(r.out, sparkle::allowed_range(s)))
            << "the range of " << option << " (" << sparkle::allowed_range(s) << ") missing from help";
    }
    for (const char* option : {"--config", "--output", "--devices", "--kernel-dir", "--quiet"})
        EXPECT_TRUE(contains(r.out, option)) << option << " missing from help";
}

// ------------------------------------------------------------------------------------------------
// 5. Interrupts
// ------------------------------------------------------------------------------------------------

// About 5 million texels: several seconds of kernels on a 2-core PoCL machine, so a SIGINT after
// half a second lands in the bake (device setup or kernels), long before it ends.
const std::string kHeavyGrid = " --theta-h-res 256 --theta-d-res 64 --phi-d-res 32 --levels 10";

// Runs `command` in the background, waits until it has installed its SIGINT handler (SigCgt in
// /proc/PID/status), then `delay` seconds more, and sends it SIGINT. A fixed delay from the start
// raced the process's own start: on a loaded machine under ASan a SIGINT at 0.5 s once arrived
// before main and killed the CLI (exit 130, nothing said) instead of interrupting its bake.
CommandResult interrupt_after_start(const std::string& command, double delay) {
    char pause[32];
    std::snprintf(pause, sizeof pause, "%.3f", delay);
    return run_command("( " + command +
                       " & pid=$!; i=0; "
                       "while [ $i -lt 4000 ]; do "
                       "  cgt=$(awk '/^SigCgt:/ {print $2}' /proc/$pid/status 2>/dev/null); "
                       "  if [ -n \"$cgt\" ] && [ $(( 0x$cgt & 2 )) -ne 0 ]; then break; fi; "
                       "  kill -0 $pid 2>/dev/null || break; sleep 0.005; i=$((i+1)); "
                       "done; sleep " +
                       std::string(pause) + "; kill -INT $pid 2>/dev/null; wait $pid )");
}

void expect_interrupted(const CommandResult& r, const TempDir& dir, const std::string& output) {
    EXPECT_NE(r.exit_code, 0) << describe(r);
    EXPECT_TRUE(contains(r.err, "interrupted")) << describe(r);
    EXPECT_FALSE(fs::exists(output)) << "an interrupted bake must not write " << output;
    EXPECT_TRUE(hidden_entries(dir.path()).empty()) << "left behind: " << join(hidden_entries(dir.path()));
}

TEST(CliInterrupt, SigintDuringBakeWritesNothing) {
    TempDir dir("interrupt");
    std::string output = dir / "lut.exr";
    auto start = std::chrono::steady_clock::now();
    CommandResult r = interrupt_after_start(cli() + " bake" + kHeavyGrid + " -q -o " + quote(output), 0.5);
    double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    expect_interrupted(r, dir, output);
    EXPECT_EQ(r.exit_code, 2) << "expected the bake's own error exit\n" << describe(r);
    EXPECT_LT(seconds, 5.0) << "the bake should stop promptly after SIGINT";
    EXPECT_TRUE(entries(dir.path()).empty()) << "left behind: " << join(entries(dir.path()));
}

// `sparkle render` stops at SIGINT too (checked per row): a 4000 x 3000 render (seconds on 2
// cores) interrupted after half a second writes neither image and leaves no temporary.
TEST(CliInterrupt, SigintDuringRenderWritesNothing) {
    TempDir dir("interrupt-render");
    const std::string lut = dir / "lut.exr";
    ASSERT_EQ(run_command(cli() + " bake -q --theta-h-res 16 --theta-d-res 8 --phi-d-res 4 --levels 4 -o " + quote(lut))
                  .exit_code,
              0);
    const std::string output = dir / "frame.exr";
    CommandResult r = interrupt_after_start(
        cli() + " render " + quote(lut) + " -q --width 4000 --height 3000 -o " + quote(output), 0.5);
    EXPECT_EQ(r.exit_code, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "sparkle render: error: interrupted; nothing was written")) << describe(r);
    EXPECT_FALSE(fs::exists(output));
    EXPECT_FALSE(fs::exists(dir / "frame.png"));
    EXPECT_TRUE(hidden_entries(dir.path()).empty()) << "left behind: " << join(hidden_entries(dir.path()));
}

// The explicit-flake backend is interrupted as the consumer's is (a 960 × 540 truth takes tens of
// seconds): nothing written, an existing image untouched.
TEST(CliInterrupt, SigintDuringTheFlakeTruthWritesNothing) {
    TempDir dir("interrupt-flakes");
    const std::string lut = dir / "lut.exr";
    ASSERT_EQ(run_command(cli() + " bake -q --theta-h-res 16 --theta-d-res 8 --phi-d-res 4 --levels 4 -o " + quote(lut))
                  .exit_code,
              0);
    const std::string output = dir / "truth.exr";
    write_text(output, "SENTINEL\n");
    CommandResult r = interrupt_after_start(
        cli() + " render " + quote(lut) + " -q --backend flakes --png none -o " + quote(output), 0.5);
    EXPECT_EQ(r.exit_code, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "sparkle render: error: interrupted; nothing was written")) << describe(r);
    EXPECT_EQ(read_text(output), "SENTINEL\n");
    EXPECT_TRUE(hidden_entries(dir.path()).empty()) << "left behind: " << join(hidden_entries(dir.path()));
}

TEST(CliInterrupt, SigintLeavesExistingOutputUntouched) {
    TempDir dir("interrupt-sentinel");
    std::string output = dir / "lut.exr";
    const std::string sentinel = "SENTINEL: must survive an interrupted bake\n";
    write_text(output, sentinel);
    CommandResult r = interrupt_after_start(cli() + " bake" + kHeavyGrid + " -q -o " + quote(output), 0.5);
    EXPECT_NE(r.exit_code, 0) << describe(r);
    EXPECT_TRUE(contains(r.err, "interrupted")) << describe(r);
    EXPECT_EQ(read_text(output), sentinel) << "the existing output file was changed";
    EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"lut.exr"}) << "left behind: " << join(entries(dir.path()));
}

// SIGINT while the LUT is being written (its temporary file exists): the user asked to stop, so
// the bake must still fail and leave neither the output nor the temporary file behind.
TEST(CliInterrupt, SigintDuringWriteWritesNothing) {
    TempDir dir("interrupt-write");
    std::string output = dir / "lut.exr";
    // ~400k texels: kernels take a fraction of a second, writing the 35 MB file about a second.
    std::string bake = cli() + " bake --theta-h-res 128 --theta-d-res 32 --phi-d-res 16 --levels 6 -q -o " +
                       quote(output);
    std::string temp_glob = quote(dir.path()) + "/.lut.exr.tmp-*";
    std::string script = "( " + bake +
                         " & pid=$!; i=0; "
                         "while [ $i -lt 4000 ]; do "
                         "  for f in " +
                         temp_glob +
                         "; do if [ -e \"$f\" ]; then echo saw-temp; break 2; fi; done; "
                         "  kill -0 $pid 2>/dev/null || break; sleep 0.005; i=$((i+1)); "
                         "done; "
                         "kill -INT $pid 2>/dev/null; wait $pid )";
    CommandResult r = run_command(script);
    ASSERT_TRUE(contains(r.out, "saw-temp")) << "the write phase was not observed\n" << describe(r);
    expect_interrupted(r, dir, output);
}

// A SIGINT before the bake's handler was installed (while the command line and the --config files
// were read) killed the process silently with status 130. Twenty 39 MB configuration files take
// about 3 s to read, so a SIGINT after 0.5 s lands there.
TEST(CliInterrupt, SigintWhileReadingTheConfigurationIsReported) {
    TempDir dir("interrupt-config");
    std::string config = dir / "big.toml", output = dir / "lut.exr";
    {
        std::ofstream out(config);
        for (int i = 0; i < 1000000; ++i) out << "# padding line of a configuration file\n";
        out << "tilt-spread = 12\n";
    }
    std::string configs;
    for (int i = 0; i < 20; ++i) configs += " --config " + quote(config);
    auto start = std::chrono::steady_clock::now();
    CommandResult r = interrupt_after_start(bake_command(configs, output), 0.5);
    double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    EXPECT_EQ(r.exit_code, 2) << describe(r);
    EXPECT_TRUE(contains(r.err, "interrupted")) << describe(r);
    EXPECT_LT(seconds, 2.5) << "the interrupt should stop the reading of the remaining files";
    EXPECT_EQ(entries(dir.path()), std::vector<std::string>{"big.toml"})
        << "left behind: " << join(entries(dir.path()));
}

// ------------------------------------------------------------------------------------------------
// 6. Devices
// ------------------------------------------------------------------------------------------------

TEST(CliDevices, ListsACpuDevice) {
    CommandResult r = run_command(cli() + " devices");
    ASSERT_EQ(r.exit_code, 0) << describe(r);
    EXPECT_TRUE(std::regex_search(r.out, std::regex("(^|\n)[0-9]+: [^\n]*cpu"))) << describe(r);
}

}  // namespace

// No OpenCL platform at all (the ICD loader pointed at an empty vendor list): a clear message and
// a non-zero exit, for `devices` and for `bake`, which writes nothing.
TEST(CliDevices, NoOpenClPlatformIsAClearError) {
    TempDir dir("no-opencl");
    std::string output = dir / "lut.exr";
    std::string no_icd = "OCL_ICD_VENDORS=" + quote(dir.path()) + " ";
    CommandResult devices = run_command(no_icd + cli() + " devices");
    EXPECT_NE(devices.exit_code, 0) << describe(devices);
    EXPECT_TRUE(contains(devices.out + devices.err, "no OpenCL platform")) << describe(devices);
    CommandResult bake = run_command(no_icd + bake_command("", output));
    EXPECT_TRUE(refused(bake.exit_code)) << describe(bake);
    EXPECT_TRUE(contains(bake.err, "no OpenCL platform")) << describe(bake);
    EXPECT_FALSE(fs::exists(output));
}
