// SPDX-License-Identifier: Apache-2.0
// The LUT file: every channel and attribute survives a round trip; the configuration's TOML reads
// back to the same configuration; writing is atomic (a failed write leaves no file and keeps an
// existing one); standard tools (exrheader, oiiotool) read it.
#include <ImfChannelList.h>
#include <ImfFloatAttribute.h>
#include <ImfFloatVectorAttribute.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfIntAttribute.h>
#include <ImfRgbaFile.h>
#include <ImfStringAttribute.h>
#include <gtest/gtest.h>
#include <ImfMultiPartOutputFile.h>
#include <ImfOutputFile.h>
#include <ImfOutputPart.h>
#include <ImfPartType.h>
#include <ImfTiledOutputFile.h>
#include <signal.h>
#include <sys/mount.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <new>

#include "sparkle/bake_setup.hpp"
#include "sparkle/baker.hpp"
#include "sparkle/shape_table.hpp"
#include "test_support.hpp"

using namespace sparkle;
namespace fs = std::filesystem;

namespace {

std::vector<std::string> folder_entries(const std::string& dir) {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
    return names;
}

std::string read_bytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
}

Lut synthetic_lut() {
    Lut lut;
    lut.config = test::small_config();
    lut.config.flake_kind = "interference";
    lut.config.metal_n = {0.1, 0.2, 0.3};
    lut.software = "sparkle test";
    lut.devices = "none";
    lut.data.resize(lut.texel_count() * kChannelCount);
    for (size_t i = 0; i < lut.data.size(); ++i) lut.data[i] = float(std::sin(double(i)) * 1e-7 * (i % 97));
    lut.shape = test::minimal_shape_law();
    lut.light = test::minimal_light_table();
    return lut;
}

// A configuration text with one key's value replaced (the key must be in the text).
std::string with_value(std::string toml, const std::string& key, const std::string& value) {
    size_t at = toml.find("\n" + key + " = ");
    if (at == std::string::npos) throw std::invalid_argument("no key " + key);
    size_t start = at + key.size() + 4, end = toml.find("    #", start);
    return toml.replace(start, end - start, value);
}

// read_lut(path) must throw a std::runtime_error (not std::bad_alloc, not a crash) whose message
// names the file and contains every one of `parts`.
void expect_refused(const std::string& path, const std::vector<std::string>& parts) {
    try {
        Lut lut = read_lut(path);
        ADD_FAILURE() << path << " was read (levels " << lut.config.levels << ", phi-d-res " << lut.config.phi_d_res
                      << ")";
    } catch (const std::bad_alloc&) {
        ADD_FAILURE() << "std::bad_alloc instead of a message";
    } catch (const std::runtime_error& e) {
        std::string what = e.what();
        EXPECT_NE(what.find(path), std::string::npos) << what;
        for (const auto& part : parts)
            EXPECT_NE(what.find(part), std::string::npos) << "no \"" << part << "\" in: " << what;
    } catch (const std::exception& e) {
        ADD_FAILURE() << "not a std::runtime_error (read_lut's contract): " << e.what();
    }
}

long peak_rss_kib() {
    rusage usage{};
    getrusage(RUSAGE_SELF, &usage);
    return usage.ru_maxrss;
}

// A process id that is not running: a child that has exited and been reaped.
pid_t dead_pid() {
    pid_t pid = fork();
    if (pid == 0) _exit(0);
    int status = 0;
    waitpid(pid, &status, 0);
    return pid;
}

}  // namespace

TEST(LutIo, RoundTripOfBakedLutKeepsEveryChannelAndTheConfiguration) {
    BakeConfig c = test::small_config();
    c.tilt_spread = 7.25;
    Lut lut = bake(c);
    std::string dir = test::make_temp_dir("io");
    write_lut(dir + "/a.exr", lut);
    Lut back = read_lut(dir + "/a.exr");
    EXPECT_EQ(back.data, lut.data);  // bit-identical floats, every channel
    EXPECT_EQ(to_toml(back.config), to_toml(c));
    EXPECT_EQ(back.software, lut.software);
    EXPECT_EQ(back.devices, lut.devices);
    EXPECT_EQ(folder_entries(dir), std::vector<std::string>{"a.exr"});  // no temporary left
    fs::remove_all(dir);
}

// A header attribute changed in a copy of a written LUT (its pixels copied raw).
void copy_with_attribute(const std::string& from, const std::string& to, const std::string& name,
                         const Imf::Attribute& value) {
    Imf::InputFile in(from.c_str());
    Imf::Header h = in.header();
    h.insert(name, value);
    Imf::OutputFile out(to.c_str(), h);
    out.copyPixels(in);
}

// Format 4 changed the axes and the meaning of N, mean, sparkle and var (docs/lut-format.md §1):
// an older file is refused with how to re-bake it, not misread; a shape law that is not
// rows × columns × 20 values is refused too.
TEST(LutIo, OlderFormatIsRefusedWithHowToRebakeAndABrokenShapeLawToo) {
    std::string dir = test::make_temp_dir("io-version");
    write_lut(dir + "/a.exr", synthetic_lut());
    copy_with_attribute(dir + "/a.exr", dir + "/old.exr", "sparkleFormatVersion", Imf::IntAttribute(3));
    try {
        read_lut(dir + "/old.exr");
        ADD_FAILURE() << "a version 3 file was read";
    } catch (const std::runtime_error& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find("LUT format version 3 is not supported (this build reads version 5, whose axes are the "
                            "refracted directions'"),
                  std::string::npos)
            << what;
        EXPECT_NE(what.find("Re-bake it"), std::string::npos) << what;
        EXPECT_NE(what.find("sparkle bake --config"), std::string::npos) << what;
    }
    // Version 4: the scene's angles did not cut its axes; read as 5 it would be misread.
    copy_with_attribute(dir + "/a.exr", dir + "/four.exr", "sparkleFormatVersion", Imf::IntAttribute(4));
    try {
        read_lut(dir + "/four.exr");
        ADD_FAILURE() << "a version 4 file was read";
    } catch (const std::runtime_error& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find("LUT format version 4 is not supported (this build reads version 5, whose axes' ranges "
                            "follow the scene's light and view angles"),
                  std::string::npos)
            << what;
        EXPECT_NE(what.find("sparkle bake --config"), std::string::npos) << what;
    }
    copy_with_attribute(dir + "/a.exr", dir + "/law.exr", "sparkleShapeRows", Imf::IntAttribute(3));
    try {
        read_lut(dir + "/law.exr");
        ADD_FAILURE() << "a shape law of the wrong size was read";
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find("shape law (sparkleShapeRows 3"), std::string::npos) << e.what();
    }
    EXPECT_NO_THROW(read_lut(dir + "/a.exr"));
    fs::remove_all(dir);
}

TEST(LutIo, HeaderAttributesDescribeAxesLevelsAndUnits) {
    Lut lut = synthetic_lut();
    std::string dir = test::make_temp_dir("io");
    std::string path = dir + "/a.exr";
    write_lut(path, lut);
    Imf::InputFile file(path.c_str());
    const Imf::Header& h = file.header();
    EXPECT_EQ(h.typedAttribute<Imf::IntAttribute>("sparkleFormatVersion").value(), kLutFormatVersion);
    EXPECT_EQ(h.typedAttribute<Imf::IntAttribute>("sparkleLevels").value(), lut.config.levels);
    EXPECT_EQ(h.typedAttribute<Imf::IntAttribute>("sparkleThetaHRes").value(), lut.config.theta_h_res);
    auto footprints = h.typedAttribute<Imf::FloatVectorAttribute>("sparkleFootprints").value();
    auto distances = h.typedAttribute<Imf::FloatVectorAttribute>("sparkleDistances").value();
    ASSERT_EQ(int(footprints.size()), lut.config.levels);
    for (int k = 0; k < lut.config.levels; ++k) {
        EXPECT_FLOAT_EQ(footprints[k], float(level_footprint(lut.config, k)));
        EXPECT_FLOAT_EQ(distances[k], float(level_distance(lut.config, k)));
        if (k) EXPECT_FLOAT_EQ(footprints[k] / footprints[k - 1], 4.0f);
        if (k) EXPECT_FLOAT_EQ(distances[k] / distances[k - 1], 2.0f);
    }
    EXPECT_FLOAT_EQ(h.typedAttribute<Imf::FloatAttribute>("sparkleBaseTexel").value(), float(lut.config.base_texel));
    auto levels = h.typedAttribute<Imf::FloatVectorAttribute>("sparkleQuantileLevels").value();
    ASSERT_EQ(int(levels.size()), kQuantileCount);
    for (int q = 0; q < kQuantileCount; ++q) EXPECT_FLOAT_EQ(levels[q], float(quantile_levels()[q]));
    for (const char* name : {"sparkleAxes", "sparkleUnits", "sparkleLevelsText", "sparkleQuantileLevelsText"})
        EXPECT_FALSE(h.typedAttribute<Imf::StringAttribute>(name).value().empty()) << name;
    EXPECT_EQ(config_from_toml(h.typedAttribute<Imf::StringAttribute>("sparkleConfig").value()).metal_n,
              lut.config.metal_n);
    for (const std::string& name : channel_names()) {
        const Imf::Channel* ch = h.channels().findChannel(name);
        ASSERT_NE(ch, nullptr) << name;
        EXPECT_EQ(ch->type, Imf::FLOAT) << name;
    }
    fs::remove_all(dir);
}

TEST(LutIo, TomlRoundTripOfRandomConfigurations) {
    test::CounterRng rng(5);
    for (uint32_t i = 0; i < 50; ++i) {
        BakeConfig c;
        c.flake_density = std::exp(20 * rng.uniform(3, i, 0));
        c.tilt_spread = 89.9 * rng.uniform(3, i, 1);
        c.metal_k = {rng.uniform(3, i, 2), 1 / 3.0, M_PI};
        c.levels = 1 + int(20 * rng.uniform(3, i, 3));
        c.precision = rng.uniform(3, i, 4) < 0.5 ? "float" : "double";
        BakeConfig back = config_from_toml(to_toml(c));
        EXPECT_EQ(to_toml(back), to_toml(c));
        EXPECT_EQ(back.flake_density, c.flake_density);
        EXPECT_EQ(back.metal_k, c.metal_k);
    }
}

TEST(LutIo, UnknownOrMalformedTomlKeysAreRejected) {
    EXPECT_THROW(config_from_toml("tilt-sprad = 3\n"), std::invalid_argument);
    EXPECT_THROW(config_from_toml("levels = \"many\"\n"), std::invalid_argument);
    EXPECT_THROW(config_from_toml("metal-n = [1, 2]\n"), std::invalid_argument);
    EXPECT_THROW(config_from_toml("[paint]\ntilt-spread = 3\n"), std::invalid_argument);
    EXPECT_EQ(config_from_toml("tilt-spread = 3\n").tilt_spread, 3.0);
    // A repeated key names the key and both lines (was "malformed value, expected one number").
    try {
        config_from_toml("metal-n = [1, 2, 3]\nlevels = 2\nmetal-n = [1, 2, 3]\n");
        ADD_FAILURE() << "a repeated key was read";
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("configuration key metal-n is given twice (lines 1 and 3)"),
                  std::string::npos)
            << e.what();
    }
    // Not a repetition: a key inside a value, a comment.
    EXPECT_EQ(config_from_toml("# levels = 3\nlevels = 2\n").levels, 2);
}

// TOML v1.0 as it is written (issue 10): CLI11's INI-like reader lost the last element of an
// unclosed array and still baked, refused valid TOML and read invalid TOML.
TEST(LutIo, ConfigurationFilesAreTomlOneZero) {
    // Valid TOML: a multi-line array with a trailing comma and comments, \u escapes, '#' inside a
    // string, digit separators, integers for reals, literal strings.
    BakeConfig c = config_from_toml("metal-n = [\n  1.5,  # red\n  0.5,\n  0.25,\n]\n"
                                    "flake-kind = \"\\u0069nterference\"\n"
                                    "precision = 'double'\n"
                                    "flake-density = 1_000\n"
                                    "tilt-spread = 7\n");
    EXPECT_EQ(c.metal_n, (std::array<double, 3>{1.5, 0.5, 0.25}));
    EXPECT_EQ(c.flake_kind, "interference");
    EXPECT_EQ(c.precision, "double");
    EXPECT_EQ(c.flake_density, 1000.0);
    EXPECT_EQ(c.tilt_spread, 7.0);
    EXPECT_EQ(config_from_toml("flake-kind = \"metal # not a comment\"\n").flake_kind, "metal # not a comment");
    // Invalid TOML, each refused with its line: an unclosed array, a bare word, a ';' comment, a
    // trailing comma after a value, a key with no value, an integer key given a float.
    const std::pair<const char*, const char*> refused[] = {
        {"levels = 2\nmetal-n = [1, 2, 3\n", "line 2"},
        {"flake-kind = metal\n", "line 1"},
        {"levels = 8 ; eight\n", "line 1"},
        {"levels = 8,\n", "line 1"},
        {"tilt-spread =\n", "line 1"},
        {"levels = 2.0\n", "levels = 2.0 (line 1): malformed value, expected a whole number"},
        {"paint.tilt-spread = 3\n", "sections ([paint])"},
        {"[[paint]]\nlevels = 2\n", "sections ([paint])"},
        {"metal-n = [1, \"2\", 3]\n", "metal-n"},
    };
    for (const auto& [text, expected] : refused) {
        try {
            config_from_toml(text);
            ADD_FAILURE() << "read: " << text;
        } catch (const std::invalid_argument& e) {
            EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << text << " -> " << e.what();
        }
    }
}

// The TOML v1.0 specification's own examples of numbers and strings (toml.io/en/v1.0.0), as the
// values of a real, an integer and a choice key: each reads to the value the specification gives.
TEST(LutIo, TomlSpecificationExamplesReadAsSpecified) {
    const std::pair<const char*, double> reals[] = {{"+1.0", 1.0},
                                                    {"3.1415", 3.1415},
                                                    {"-0.01", -0.01},
                                                    {"5e+22", 5e22},
                                                    {"1e06", 1e6},
                                                    {"-2E-2", -0.02},
                                                    {"6.626e-34", 6.626e-34},
                                                    {"224_617.445_991_228", 224617.445991228},
                                                    {"+99", 99},
                                                    {"42", 42},
                                                    {"0", 0},
                                                    {"-17", -17},
                                                    {"1_000", 1000},
                                                    {"5_349_221", 5349221},
                                                    {"53_49_221", 5349221},
                                                    {"1_2_3_4_5", 12345},
                                                    {"0xDEADBEEF", 3735928559.0},
                                                    {"0xdead_beef", 3735928559.0},
                                                    {"0o01234567", 342391},
                                                    {"0o755", 493},
                                                    {"0b11010110", 214},
                                                    {"inf", INFINITY},
                                                    {"+inf", INFINITY},
                                                    {"-inf", -INFINITY}};
    for (const auto& [text, value] : reals)
        EXPECT_EQ(config_from_toml(std::string("tilt-spread = ") + text + "\n").tilt_spread, value) << text;
    EXPECT_TRUE(std::isnan(config_from_toml("tilt-spread = nan\n").tilt_spread));
    EXPECT_TRUE(std::isnan(config_from_toml("tilt-spread = -nan\n").tilt_spread));
    EXPECT_EQ(config_from_toml("levels = +99\n").levels, 99);
    EXPECT_EQ(config_from_toml("levels = 0b1010\n").levels, 10);
    // Strings: basic with escapes, literal, multi-line basic with a line-ending backslash, multi-line
    // literal.
    const std::pair<const char*, const char*> strings[] = {
        {"\"I'm a string. \\\"You can quote me\\\". Tab\\t\"", "I'm a string. \"You can quote me\". Tab\t"},
        {"'C:\\Users\\nodejs\\templates'", "C:\\Users\\nodejs\\templates"},
        {"\"\"\"\nThe quick brown \\\n\n  fox\"\"\"", "The quick brown fox"},
        {"\'\'\'\nThe first newline is\ntrimmed in raw strings.\'\'\'",
         "The first newline is\ntrimmed in raw strings."},
        {"\"\\u00e9\\U0001F600\"", "\u00e9\U0001F600"}};
    for (const auto& [text, value] : strings)
        EXPECT_EQ(config_from_toml(std::string("flake-kind = ") + text + "\n").flake_kind, value) << text;
    // Its invalid examples: a bare key with no value, leading zeros, a separator not between digits.
    for (const char* text : {"tilt-spread = \n", "tilt-spread = 03.14\n", "tilt-spread = 1__2\n", "tilt-spread = _1\n",
                             "tilt-spread = 1.\n", "tilt-spread = .7\n", "tilt-spread = 3.e+20\n"})
        EXPECT_THROW(config_from_toml(text), std::invalid_argument) << text;
}

TEST(LutIo, FailedWriteLeavesNoFileAndKeepsTheExistingOne) {
    std::string dir = test::make_temp_dir("io");
    std::string path = dir + "/a.exr";
    Lut good = synthetic_lut();
    write_lut(path, good);
    std::string before = read_bytes(path);
    Lut broken = good;
    broken.data.pop_back();  // inconsistent with its configuration
    EXPECT_THROW(write_lut(path, broken), std::exception);
    EXPECT_EQ(read_bytes(path), before);
    EXPECT_THROW(write_lut(dir + "/missing/b.exr", good), std::exception);
    EXPECT_EQ(folder_entries(dir), std::vector<std::string>{"a.exr"});
    fs::remove_all(dir);
}

// A full disk: a 64 KiB tmpfs cannot hold the LUT. Needs the right to mount (root in a machine or
// privileged container); skipped, saying so, where that is not allowed.
TEST(LutIo, FullDiskLeavesNoFileAndKeepsTheExistingOne) {
    std::string dir = test::make_temp_dir("full");
    if (mount("tmpfs", dir.c_str(), "tmpfs", 0, "size=64k") != 0) {
        fs::remove_all(dir);
        GTEST_SKIP() << "cannot mount a small tmpfs here (needs CAP_SYS_ADMIN)";
    }
    std::string path = dir + "/a.exr";
    { std::ofstream(path) << "previous LUT"; }
    Lut big = synthetic_lut();
    big.config.theta_h_res = 64;
    big.config.theta_d_res = 32;
    big.data.assign(big.texel_count() * kChannelCount, 0.0f);
    for (size_t i = 0; i < big.data.size(); ++i) big.data[i] = float(std::sin(i * 0.37));
    EXPECT_THROW(write_lut(path, big), std::exception);
    EXPECT_EQ(read_bytes(path), "previous LUT");
    EXPECT_EQ(folder_entries(dir), std::vector<std::string>{"a.exr"});
    umount(dir.c_str());
    fs::remove_all(dir);
}

TEST(LutIo, ReadingSomethingElseFailsClearly) {
    std::string dir = test::make_temp_dir("io");
    std::string rgba = dir + "/plain.exr";
    {
        Imf::Rgba pixel(1, 1, 1, 1);
        Imf::RgbaOutputFile out(rgba.c_str(), 1, 1, Imf::WRITE_RGBA);
        out.setFrameBuffer(&pixel, 1, 1);
        out.writePixels(1);
    }
    try {
        read_lut(rgba);
        FAIL() << "read a plain RGBA file as a LUT";
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find("not a sparkle LUT"), std::string::npos) << e.what();
    }
    { std::ofstream(dir + "/text.exr") << "not an image"; }
    EXPECT_THROW(read_lut(dir + "/text.exr"), std::exception);
    write_lut(dir + "/a.exr", synthetic_lut());
    std::string bytes = read_bytes(dir + "/a.exr");
    { std::ofstream(dir + "/cut.exr", std::ios::binary) << bytes.substr(0, bytes.size() / 2); }
    EXPECT_THROW(read_lut(dir + "/cut.exr"), std::exception);
    fs::remove_all(dir);
}

TEST(LutIo, StandardToolsReadTheFile) {
    std::string dir = test::make_temp_dir("io");
    std::string path = dir + "/a.exr";
    write_lut(path, synthetic_lut());
    auto header = test::run_command("exrheader " + path);
    EXPECT_EQ(header.exit_code, 0) << header.err;
    EXPECT_NE(header.out.find("sparkleConfig"), std::string::npos);
    EXPECT_NE(header.out.find("quantile.19"), std::string::npos);
    auto which = test::run_command("command -v oiiotool");
    if (which.exit_code == 0) {
        auto info = test::run_command("oiiotool --info -v " + path);
        EXPECT_EQ(info.exit_code, 0) << info.err;
        EXPECT_NE(info.out.find(std::to_string(kChannelCount) + " channel"), std::string::npos) << info.out;
    }
    fs::remove_all(dir);
}

// ------------------------------------------------------------------------------------------------
// The reader does not trust the file (issue 9): the embedded configuration is validated, the
// image's structure and size are checked against it before anything is allocated.
// ------------------------------------------------------------------------------------------------

TEST(LutIo, ReaderRefusesAnInvalidEmbeddedConfiguration) {
    std::string dir = test::make_temp_dir("craft");
    const std::string base = test::small_config_text();  // 16 x 8 x 4, 4 levels
    struct Case {
        std::string name, config;
        int width, height;  // the data window, made to agree with the lie where the reader computed it
        std::vector<std::string> parts;
    };
    std::vector<Case> cases = {
        // levels = phi-d-res = -1: the product levels * phi * theta_d is theta_d, the window check
        // passed, and inspect overflowed its buffers.
        {"negative-levels",
         with_value(with_value(base, "levels", "-1"), "phi-d-res", "-1"),
         16,
         8,
         {"--levels = -1", "--phi-d-res = -1", "sparkleConfig"}},
        // 715827883 * 3 * 2 wraps to 2 in 32-bit int: the window check passed, then bad_alloc.
        {"overflowing-levels",
         with_value(with_value(with_value(base, "levels", "715827883"), "phi-d-res", "3"), "theta-d-res", "2"),
         16,
         2,
         {"--levels = 715827883", "sparkleConfig"}},
        {"nan-tilt", with_value(base, "tilt-spread", "nan"), 16, 128, {"--tilt-spread = nan"}},
        {"unknown-kind", with_value(base, "flake-kind", "\"plastic\""), 16, 128, {"--flake-kind", "plastic"}},
        {"negative-theta-h", with_value(base, "theta-h-res", "-16"), 16, 128, {"--theta-h-res = -16"}},
        {"zero-density", with_value(base, "flake-density", "0"), 16, 128, {"--flake-density = 0"}},
        {"unparseable", with_value(base, "levels", "four"), 16, 128, {"sparkleConfig", "levels"}},
    };
    for (const Case& c : cases) {
        SCOPED_TRACE(c.name);
        std::string path = dir + "/" + c.name + ".exr";
        test::write_crafted_lut(path, c.config, c.width, c.height);
        expect_refused(path, c.parts);
    }
    fs::remove_all(dir);
}

// Every single-byte change of a value in the embedded configuration: the file is either refused
// with a message or read as a LUT whose configuration is valid and whose data match its grid.
TEST(LutIo, SingleByteCorruptionsOfTheConfigurationAreReadOnlyWhenValid) {
    std::string dir = test::make_temp_dir("corrupt");
    const std::string base = test::small_config_text();
    size_t tried = 0, refused = 0, invalid = 0, other = 0;
    for (size_t at = 0; at < base.size(); ++at) {
        // Only the values: from after "key = " to the comment.
        size_t line = base.rfind('\n', at == 0 ? 0 : at - 1);
        line = line == std::string::npos ? 0 : line + 1;
        size_t eq = base.find(" = ", line), comment = base.find("    #", line), end = base.find('\n', line);
        if (base[line] == '#' || eq == std::string::npos || eq > end || at < eq + 3 || at >= comment) continue;
        for (char replacement : {'-', '9', '0', 'x', '.', 'e'}) {
            if (base[at] == replacement) continue;
            std::string text = base;
            text[at] = replacement;
            std::string path = dir + "/c.exr";
            test::write_crafted_lut(path, text, 16, 128);
            ++tried;
            try {
                Lut lut = read_lut(path);
                if (!validate(lut.config).empty()) {
                    ++invalid;
                    ADD_FAILURE() << "read an invalid configuration: " << validate(lut.config).front();
                }
                EXPECT_EQ(lut.data.size(), lut.texel_count() * kChannelCount);
            } catch (const std::runtime_error& e) {
                ++refused;
                EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
            } catch (const std::exception& e) {
                ++other;
                ADD_FAILURE() << "not a std::runtime_error (read_lut's contract): " << e.what();
            }
        }
    }
    std::printf("%zu single-byte corruptions: %zu refused, %zu read with an invalid configuration, %zu other "
                "exceptions, %zu read as valid LUTs\n",
                tried, refused, invalid, other, tried - refused - invalid - other);
    EXPECT_GT(tried, 300u);
    EXPECT_GT(refused, 0u);
    fs::remove_all(dir);
}

// A header claiming 2^24 texels (2.2 GB of pixels) in a 38 kB file: a complete offset table
// whose every entry points at the one block of pixel data the file holds. The reader must refuse
// it from its size before it allocates, not zero 2.2 GB and then fail on the second block.
TEST(LutIo, HugeGridInATinyFileIsRefusedBeforeAllocating) {
    std::string dir = test::make_temp_dir("huge");
    BakeConfig c = test::small_config();
    c.theta_h_res = 1024;
    c.theta_d_res = 1024;
    c.phi_d_res = 16;
    c.levels = 1;
    ASSERT_TRUE(validate(c).empty());
    const int width = c.theta_h_res, height = c.levels * c.phi_d_res * c.theta_d_res, chunks = height / 16;
    std::string huge = dir + "/huge.exr", block = dir + "/block.exr", path = dir + "/crafted.exr";
    test::write_crafted_lut(huge, to_toml(c), width, height, false);  // header + zero offset table
    test::write_crafted_lut(block, to_toml(c), width, 16, true);      // one ZIP block of that width
    std::string header = read_bytes(huge), one = read_bytes(block);
    ASSERT_GT(header.size(), size_t(8) * chunks);
    header.resize(header.size() - size_t(8) * chunks);  // the offset table is last
    // Both files have the same header (same configuration, same-sized window attribute): the block
    // file is that header, its one-entry offset table, then the block.
    uint64_t first = 0;
    ASSERT_GT(one.size(), header.size() + 8);
    std::memcpy(&first, one.data() + header.size(), 8);
    ASSERT_EQ(first, header.size() + 8) << "unexpected layout of " << block;
    std::string chunk = one.substr(first);
    uint64_t chunk_at = header.size() + size_t(8) * chunks;
    std::string crafted = header;
    for (int i = 0; i < chunks; ++i) crafted.append(reinterpret_cast<const char*>(&chunk_at), 8);
    crafted += chunk;
    { std::ofstream(path, std::ios::binary) << crafted; }
    ASSERT_LT(fs::file_size(path), 64u * 1024);
    long before = peak_rss_kib();
    expect_refused(path, {});
    long grown_mib = (peak_rss_kib() - before) / 1024;
    EXPECT_LT(grown_mib, 256) << "reading a " << fs::file_size(path) << "-byte file raised the peak memory by "
                              << grown_mib << " MiB";
    fs::remove_all(dir);
}

TEST(LutIo, ReaderRefusesAStructureThatDoesNotMatchTheFormat) {
    std::string dir = test::make_temp_dir("structure");
    Lut lut = synthetic_lut();
    std::string good = dir + "/good.exr";
    write_lut(good, lut);
    Imf::Header header = Imf::InputFile(good.c_str()).header();
    int width = lut.config.theta_h_res, height = int(lut.texel_count() / width);
    std::vector<float> zeros(size_t(width) * height, 0.0f);
    // Zero pixels in the header's own channel types (a zero HALF is two zero bytes).
    auto frame = [&](const Imf::Header& h) {
        Imf::FrameBuffer f;
        const Imath::Box2i& window = h.dataWindow();
        for (auto it = h.channels().begin(); it != h.channels().end(); ++it) {
            size_t size = it.channel().type == Imf::HALF ? 2 : 4;
            char* base = (char*)zeros.data() - (window.min.x + size_t(window.min.y) * width) * size;
            f.insert(it.name(), Imf::Slice(it.channel().type, base, size, size * width));
        }
        return f;
    };
    {  // the right size, shifted: the format's data window starts at (0, 0)
        Imf::Header h = header;
        Imath::Box2i window({5, 7}, {5 + width - 1, 7 + height - 1});
        h.dataWindow() = window;
        std::string path = dir + "/shifted.exr";
        Imf::OutputFile out(path.c_str(), h);
        out.setFrameBuffer(frame(h));
        out.writePixels(height);
    }
    expect_refused(dir + "/shifted.exr", {"data window"});
    {  // an attribute that contradicts the configuration
        Imf::Header h = header;
        h.insert("sparkleLevels", Imf::IntAttribute(lut.config.levels + 1));
        std::string path = dir + "/levels.exr";
        Imf::OutputFile out(path.c_str(), h);
        out.setFrameBuffer(frame(h));
        out.writePixels(height);
    }
    expect_refused(dir + "/levels.exr", {"sparkleLevels"});
    {  // a channel stored as HALF
        Imf::Header h = header;
        h.channels()["mean.G"].type = Imf::HALF;
        std::string path = dir + "/half.exr";
        Imf::OutputFile out(path.c_str(), h);
        out.setFrameBuffer(frame(h));
        out.writePixels(height);
    }
    expect_refused(dir + "/half.exr", {"mean.G", "FLOAT"});
    {  // tiled
        Imf::Header h = header;
        h.setTileDescription(Imf::TileDescription(16, 16, Imf::ONE_LEVEL));
        std::string path = dir + "/tiled.exr";
        Imf::TiledOutputFile out(path.c_str(), h);
        out.setFrameBuffer(frame(h));
        out.writeTiles(0, out.numXTiles() - 1, 0, out.numYTiles() - 1);
    }
    expect_refused(dir + "/tiled.exr", {"tiled"});
    {  // two parts, the first a valid LUT
        Imf::Header a = header, b = header;
        a.setName("lut");
        a.setType(Imf::SCANLINEIMAGE);
        b.setName("other");
        b.setType(Imf::SCANLINEIMAGE);
        std::string path = dir + "/parts.exr";
        Imf::MultiPartOutputFile out(path.c_str(), std::vector<Imf::Header>{a, b}.data(), 2);
        for (int p = 0; p < 2; ++p) {
            Imf::OutputPart part(out, p);
            part.setFrameBuffer(frame(header));
            part.writePixels(height);
        }
    }
    expect_refused(dir + "/parts.exr", {"part"});
    {  // a compression the format does not use, whose size bound the reader does not know
        Imf::Header h = header;
        h.compression() = Imf::PIZ_COMPRESSION;
        std::string path = dir + "/piz.exr";
        Imf::OutputFile out(path.c_str(), h);
        out.setFrameBuffer(frame(h));
        out.writePixels(height);
    }
    expect_refused(dir + "/piz.exr", {"compression", "ZIP"});
    for (Imf::Compression ok : {Imf::NO_COMPRESSION, Imf::RLE_COMPRESSION, Imf::ZIPS_COMPRESSION}) {
        Imf::Header h = header;
        h.compression() = ok;
        std::string path = dir + "/other-compression.exr";
        {
            Imf::FrameBuffer f;
            size_t plane = lut.texel_count();
            for (size_t ch = 0; ch < channel_names().size(); ++ch)
                f.insert(channel_names()[ch], Imf::Slice(Imf::FLOAT, (char*)(lut.data.data() + ch * plane),
                                                         sizeof(float), sizeof(float) * width));
            Imf::OutputFile out(path.c_str(), h);
            out.setFrameBuffer(f);
            out.writePixels(height);
        }
        EXPECT_EQ(read_lut(path).data, lut.data) << "compression " << int(ok);
    }
    // Cut short: its blocks lie past the end of the file.
    std::string bytes = read_bytes(good);
    { std::ofstream(dir + "/cut.exr", std::ios::binary) << bytes.substr(0, bytes.size() - 100); }
    expect_refused(dir + "/cut.exr", {});
    fs::remove_all(dir);
}

TEST(LutIo, ReaderRefusesWhatIsNotARegularFile) {
    std::string dir = test::make_temp_dir("nonregular");
    expect_refused(dir, {"not a regular file", "folder"});
    expect_refused("/dev/null", {"not a regular file", "device"});
    fs::remove_all(dir);
}

TEST(LutIo, ReadCanBeCancelled) {
    std::string dir = test::make_temp_dir("cancel");
    write_lut(dir + "/a.exr", synthetic_lut());
    std::atomic<bool> cancel{true};
    EXPECT_THROW(read_lut(dir + "/a.exr", &cancel), LutReadCancelled);
    fs::remove_all(dir);
}

// ------------------------------------------------------------------------------------------------
// Writing: only a regular file is replaced; temporaries of dead writers are removed; long names.
// ------------------------------------------------------------------------------------------------

TEST(LutIo, WriteRefusesATargetThatIsNotARegularFile) {
    std::string dir = test::make_temp_dir("target");
    Lut lut = synthetic_lut();
    std::string fifo = dir + "/fifo.exr", link = dir + "/link.exr", target = dir + "/target.txt",
                node = dir + "/null.exr";
    ASSERT_EQ(mkfifo(fifo.c_str(), 0644), 0);
    { std::ofstream(target) << "the symlink's target\n"; }
    fs::create_symlink("target.txt", link);
    bool have_node = mknod(node.c_str(), S_IFCHR | 0666, makedev(1, 3)) == 0;
    for (const std::string& path : {fifo, link, node}) {
        if (path == node && !have_node) continue;
        SCOPED_TRACE(path);
        try {
            write_lut(path, lut);
            ADD_FAILURE() << "wrote over " << path;
        } catch (const std::runtime_error& e) {
            EXPECT_NE(std::string(e.what()).find("not a regular file"), std::string::npos) << e.what();
            EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
        }
    }
    EXPECT_TRUE(fs::is_fifo(fs::symlink_status(fifo)));
    EXPECT_TRUE(fs::is_symlink(fs::symlink_status(link)));
    if (fs::is_symlink(fs::symlink_status(link))) EXPECT_EQ(fs::read_symlink(link), fs::path("target.txt"));
    EXPECT_EQ(read_bytes(target), "the symlink's target\n");
    if (have_node) EXPECT_TRUE(fs::is_character_file(fs::symlink_status(node)));
    size_t expected = have_node ? 4 : 3;
    EXPECT_EQ(folder_entries(dir).size(), expected) << "left behind a temporary";
    fs::remove_all(dir);
}

TEST(LutIo, WriteRemovesStaleTemporariesOfDeadWriters) {
    std::string dir = test::make_temp_dir("stale");
    pid_t dead = dead_pid();
    ASSERT_EQ(kill(dead, 0), -1);
    std::string stale = dir + "/.a.exr.tmp-" + std::to_string(dead);
    std::string alive = dir + "/.a.exr.tmp-1";                               // pid 1 runs
    std::string other = dir + "/.b.exr.tmp-" + std::to_string(dead);         // another output's
    std::string unlike = dir + "/.a.exr.tmp-" + std::to_string(dead) + "x";  // not a temporary's name
    for (const std::string& p : {stale, alive, other, unlike}) std::ofstream(p) << "partial LUT";
    write_lut(dir + "/a.exr", synthetic_lut());
    EXPECT_FALSE(fs::exists(stale)) << "the dead writer's temporary is still there";
    EXPECT_TRUE(fs::exists(alive));
    EXPECT_TRUE(fs::exists(other));
    EXPECT_TRUE(fs::exists(unlike));
    EXPECT_EQ(read_lut(dir + "/a.exr").data, synthetic_lut().data);
    fs::remove_all(dir);
}

// Names up to the file system's 255 bytes are written; the temporary's name (".NAME.tmp-PID",
// longer than NAME) is shortened to fit.
TEST(LutIo, LongFileNamesAreWritten) {
    std::string dir = test::make_temp_dir("long");
    for (size_t length : {250u, 255u}) {
        std::string name = std::string(length - 4, 'n') + ".exr";
        write_lut(dir + "/" + name, synthetic_lut());
        EXPECT_EQ(read_lut(dir + "/" + name).data, synthetic_lut().data);
        EXPECT_EQ(folder_entries(dir), std::vector<std::string>{name});
        fs::remove(dir + "/" + name);
    }
    fs::remove_all(dir);
}

// write_lut reports its progress: the share of the pixels written, increasing, ending at 1 (the
// CLI's progress bar covers the write, a third of a large bake).
TEST(LutIo, WriteReportsItsProgress) {
    std::string dir = test::make_temp_dir("progress");
    Lut lut = synthetic_lut();
    lut.config.theta_d_res = 128;  // 4 × 128 rows: two blocks of 256
    lut.config.levels = 1;
    lut.data.assign(lut.texel_count() * kChannelCount, 0.5f);
    ASSERT_GT(lut.texel_count() / lut.config.theta_h_res, 256u);
    std::vector<double> seen;
    write_lut(dir + "/lut.exr", lut, nullptr, [&](double f) { seen.push_back(f); });
    ASSERT_GE(seen.size(), 2u);
    for (size_t i = 1; i < seen.size(); ++i) EXPECT_GT(seen[i], seen[i - 1]);
    EXPECT_GT(seen.front(), 0.0);
    EXPECT_EQ(seen.back(), 1.0);
    fs::remove_all(dir);
}

// OpenEXR reads most attribute types by their own structure, not by their size field; a value
// whose size field disagrees would make OpenEXR read the next attribute from elsewhere than the
// reader's own check (the fuzzer found a chlist with a long size field, then an opaque attribute
// that OpenEXR allocated 1.9 GB for). Each such value is refused before OpenEXR reads it.
TEST(LutIo, AttributeWhoseSizeFieldDisagreesWithItsContentsIsRefused) {
    std::string dir = test::make_temp_dir("sizes");
    std::string good = dir + "/good.exr";
    write_lut(good, synthetic_lut());
    const std::string bytes = read_bytes(good);
    // The file with the size field of attribute `name` (type `type`) grown by `extra` bytes, and
    // `extra` bytes inserted after its value: every attribute still lies within the file.
    auto grown = [&](const std::string& name, const std::string& type, int extra) {
        std::string key = name + std::string(1, '\0') + type + std::string(1, '\0');
        size_t at = bytes.find(key);
        EXPECT_NE(at, std::string::npos) << name;
        if (at == std::string::npos) return std::string();
        int32_t size = 0;
        std::memcpy(&size, bytes.data() + at + key.size(), 4);
        std::string out = bytes;
        int32_t bigger = size + extra;
        std::memcpy(&out[at + key.size()], &bigger, 4);
        out.insert(at + key.size() + 4 + size, std::string(extra, '\x7f'));
        std::string path = dir + "/" + name + "-" + std::to_string(extra) + ".exr";
        std::ofstream(path, std::ios::binary) << out;
        return path;
    };
    expect_refused(grown("channels", "chlist", 17), {"channels", "chlist", "size field"});
    expect_refused(grown("dataWindow", "box2i", 4), {"dataWindow", "box2i", "16"});
    expect_refused(grown("sparkleLevels", "int", 4), {"sparkleLevels", "int", "size field"});
    expect_refused(grown("sparkleDistances", "floatvector", 3), {"sparkleDistances", "whole number of floats"});
    // A grown string is still a string (its reader uses the size field); its value then has
    // trailing bytes, which the configuration check refuses.
    expect_refused(grown("sparkleConfig", "string", 5), {"sparkleConfig"});
    fs::remove_all(dir);
}

// Every seed of the reader's fuzzer (tests/fuzz/corpus/lut: hand-made damage and what the fuzzer
// found) is read or refused with a std::runtime_error; under the sanitizers, without a memory
// error. (That none allocates much: CliMemory.FuzzCorpusIsInspectedInASmallAddressSpace.) The
// seeds named valid-* are read: a format change must re-bake them, or the fuzzer starts from
// files the version check refuses and never reaches the parsing behind it.
TEST(LutIo, FuzzCorpusIsReadOrRefused) {
    int files = 0, valid = 0;
    for (const auto& entry : fs::directory_iterator(test::source_dir() + "/tests/fuzz/corpus/lut")) {
        ++files;
        const bool should_read = entry.path().filename().string().rfind("valid-", 0) == 0;
        valid += should_read;
        try {
            Lut lut = read_lut(entry.path().string());
            EXPECT_TRUE(validate(lut.config).empty()) << entry.path();
        } catch (const std::runtime_error& e) {
            EXPECT_FALSE(should_read) << entry.path() << " is refused: " << e.what();
        } catch (const std::exception& e) {
            ADD_FAILURE() << entry.path() << ": not a std::runtime_error: " << e.what();
        }
    }
    EXPECT_GE(files, 5);
    EXPECT_GE(valid, 1);
}

// --compression: each lossless codec writes a file whose header says it and whose every value reads
// back bit for bit; the CLI refuses another codec with the allowed ones.
TEST(LutIo, EveryCompressionCodecRoundTripsBitForBit) {
    std::string dir = test::make_temp_dir("codecs");
    Lut lut = synthetic_lut();
    const std::pair<LutCompression, Imf::Compression> codecs[] = {{LutCompression::Zip, Imf::ZIP_COMPRESSION},
                                                                  {LutCompression::Zips, Imf::ZIPS_COMPRESSION},
                                                                  {LutCompression::Rle, Imf::RLE_COMPRESSION},
                                                                  {LutCompression::None, Imf::NO_COMPRESSION}};
    for (const auto& [codec, exr] : codecs) {
        std::string path = dir + "/" + compression_name(codec) + ".exr";
        write_lut(path, lut, nullptr, {}, codec);
        EXPECT_EQ(Imf::InputFile(path.c_str()).header().compression(), exr) << compression_name(codec);
        Lut back = read_lut(path);
        ASSERT_EQ(back.data.size(), lut.data.size());
        EXPECT_EQ(std::memcmp(back.data.data(), lut.data.data(), lut.data.size() * sizeof(float)), 0)
            << compression_name(codec);
        EXPECT_EQ(compression_from_name(compression_name(codec)), codec);
    }
    EXPECT_THROW(compression_from_name("piz"), std::invalid_argument);
    test::CommandResult r = test::run_command(test::cli_path() + " bake --compression piz -o '" + dir + "/x.exr'");
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_NE(r.err.find("--compression"), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(dir + "/x.exr"));
    fs::remove_all(dir);
}

// The bake copies each chunk into the LUT with copy_counting_non_finite: every bit of every float
// copied (NaN payloads and the sign of zero included), and the NaNs and infinities counted.
TEST(LutIo, ChunkCopyKeepsEveryBitAndCountsTheNonFinite) {
    const std::vector<uint32_t> bits = {0x00000000u, 0x80000000u, 0x3f800000u, 0x00000001u, 0x7f7fffffu,
                                        0x7f800000u, 0xff800000u, 0x7fc00000u, 0xffc00001u, 0x7f800001u};
    std::vector<float> from(bits.size() * 7), to(from.size() + 2, 42.0f);
    for (size_t i = 0; i < from.size(); ++i) std::memcpy(&from[i], &bits[i % bits.size()], 4);
    const size_t found = copy_counting_non_finite(from.data(), from.size(), to.data() + 1);
    EXPECT_EQ(found, 5u * 7u);  // ±inf, two quiet NaNs, a signalling one: 5 of every 10
    EXPECT_EQ(found, count_non_finite(from.data(), from.size()));
    EXPECT_EQ(std::memcmp(from.data(), to.data() + 1, from.size() * 4), 0);
    EXPECT_EQ(to.front(), 42.0f);  // nothing written outside the range
    EXPECT_EQ(to.back(), 42.0f);
}

// The LUT's memory: a large buffer is aligned to 2 MiB (where transparent huge pages can back it)
// and wholly usable; small ones come from operator new; a FloatBuffer of either size round-trips.
TEST(LutIo, BulkBuffersAreAlignedForHugePagesAndUsable) {
    for (size_t bytes : {size_t(1), size_t(4096), size_t(8) << 20, (size_t(9) << 20) + 12}) {
        auto* p = static_cast<unsigned char*>(allocate_bulk(bytes));
        ASSERT_NE(p, nullptr);
        if (bytes >= (size_t(8) << 20)) EXPECT_EQ(reinterpret_cast<uintptr_t>(p) % (size_t(2) << 20), 0u) << bytes;
        std::memset(p, 0xab, bytes);
        EXPECT_EQ(p[bytes - 1], 0xab);
        free_bulk(p, bytes);
    }
    FloatBuffer large((size_t(12) << 20) / sizeof(float) + 3);
    for (size_t i = 0; i < large.size(); i += 4096) large[i] = float(i);
    large.back() = -1.0f;
    FloatBuffer copy = large;
    EXPECT_EQ(copy[4096], 4096.0f);
    EXPECT_EQ(copy.back(), -1.0f);
}
