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
#include <sys/mount.h>

#include <cmath>
#include <filesystem>
#include <fstream>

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
    return lut;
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
