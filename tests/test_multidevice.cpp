// SPDX-License-Identifier: Apache-2.0
// Multi-device bakes. CTest runs MultiDeviceSet.* once per PoCL device set (POCL_DEVICES =
// pthread | pthread pthread | basic basic basic | pthread basic, POCL_MAX_PTHREAD_COUNT=1), each
// writing its LUT to $SPARKLE_MULTIDEVICE_OUT; MultiDeviceCompare.* then requires every set's LUT
// pixel data to be bit-identical (the sparkleDevices attribute names each set's devices). Within a process: every selected device does work, an injected mid-bake
// failure or build failure of one device changes nothing in the LUT, and a failure of every
// device is a clear error.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>

#include "sparkle/baker.hpp"
#include "sparkle/opencl_runtime.hpp"
#include "test_support.hpp"

using namespace sparkle;
namespace fs = std::filesystem;

namespace {

BakeConfig multidevice_config() {
    BakeConfig c;
    c.flake_kind = "interference";
    c.theta_h_res = 64;
    c.theta_d_res = 32;
    c.phi_d_res = 8;
    c.levels = 4;
    return c;
}

BakeOptions small_chunks() {
    BakeOptions o;
    o.chunk_texels = 32;  // 512 chunks of angular texels: every device gets some, splits differ run to run
    return o;
}

std::string env(const char* name) {
    const char* v = std::getenv(name);
    return v ? v : "";
}

}  // namespace

TEST(MultiDeviceSet, EveryDeviceWorksAndTheLutIsWritten) {
    std::string out = env("SPARKLE_MULTIDEVICE_OUT");
    if (out.empty()) GTEST_SKIP() << "run through ctest (multidevice_set*), which sets SPARKLE_MULTIDEVICE_OUT";
    auto devices = list_devices();
    ASSERT_FALSE(devices.empty());
    BakeReport report;
    Lut lut = bake(multidevice_config(), small_chunks(), &report);
    ASSERT_EQ(report.devices.size(), devices.size()) << "POCL_DEVICES = " << env("POCL_DEVICES");
    for (const auto& d : report.devices) {
        EXPECT_GT(d.texels, 0u) << "device " << d.index << " (" << d.name << ") did no work";
        EXPECT_TRUE(d.error.empty()) << d.error;
    }
    EXPECT_TRUE(report.warnings.empty());
    fs::create_directories(fs::path(out).parent_path());
    write_lut(out, lut);
}

TEST(MultiDeviceSet, InjectedMidBakeFailureIsRecoveredWithAnIdenticalLut) {
    if (env("SPARKLE_MULTIDEVICE_OUT").empty()) GTEST_SKIP() << "run through ctest";
    auto devices = list_devices();
    Lut reference = bake(multidevice_config(), small_chunks());
    BakeOptions failing = small_chunks();
    failing.fail_device = int(devices.size()) - 1;
    failing.fail_after_chunks = 2;
    BakeReport report;
    if (devices.size() == 1) {
        EXPECT_THROW(bake(multidevice_config(), failing, &report), BakeError);
        return;
    }
    Lut lut = bake(multidevice_config(), failing, &report);
    EXPECT_EQ(lut.data, reference.data);
    const DeviceReport& failed = report.devices.back();
    EXPECT_FALSE(failed.error.empty());
    EXPECT_EQ(failed.chunks, 2u);
    ASSERT_FALSE(report.warnings.empty());
    EXPECT_NE(report.warnings.back().find(failed.name), std::string::npos) << report.warnings.back();
    EXPECT_NE(report.warnings.back().find("failed mid-bake"), std::string::npos);
}

TEST(MultiDeviceSet, DeviceThatCannotBuildIsLeftOutWithItsBuildLog) {
    if (env("SPARKLE_MULTIDEVICE_OUT").empty()) GTEST_SKIP() << "run through ctest";
    auto devices = list_devices();
    BakeOptions broken = small_chunks();
    broken.fail_build_device = 0;
    BakeReport report;
    if (devices.size() == 1) {
        try {
            bake(multidevice_config(), broken, &report);
            FAIL() << "a bake with no buildable device succeeded";
        } catch (const BakeError& e) {
            EXPECT_NE(std::string(e.what()).find("injected build failure"), std::string::npos) << e.what();
        }
        return;
    }
    Lut lut = bake(multidevice_config(), broken, &report);
    EXPECT_EQ(lut.data, bake(multidevice_config(), small_chunks()).data);
    EXPECT_EQ(report.devices.front().texels, 0u);
    ASSERT_FALSE(report.warnings.empty());
    EXPECT_NE(report.warnings.front().find("build log"), std::string::npos);
    EXPECT_NE(report.warnings.front().find("injected build failure"), std::string::npos);
}

TEST(MultiDeviceSet, EveryDeviceFailingIsAClearError) {
    if (env("SPARKLE_MULTIDEVICE_OUT").empty()) GTEST_SKIP() << "run through ctest";
    auto devices = list_devices();
    // Each device fails on its first chunk: the injection takes one index, so select it alone.
    BakeOptions o = small_chunks();
    o.devices = {std::to_string(devices.size() - 1)};
    o.fail_device = int(devices.size()) - 1;
    o.fail_after_chunks = 0;
    try {
        bake(multidevice_config(), o);
        FAIL() << "bake succeeded with every device failing";
    } catch (const BakeError& e) {
        EXPECT_NE(std::string(e.what()).find("every selected OpenCL device failed"), std::string::npos) << e.what();
    }
}

TEST(MultiDeviceCompare, AllDeviceSetsGaveBitIdenticalLuts) {
    std::string dir = env("SPARKLE_MULTIDEVICE_DIR");
    if (dir.empty()) GTEST_SKIP() << "run through ctest (multidevice_identical)";
    int sets = std::atoi(env("SPARKLE_MULTIDEVICE_SETS").c_str());
    ASSERT_GT(sets, 1);
    Lut first = read_lut(dir + "/set0.exr");
    for (int i = 1; i < sets; ++i) {
        Lut other = read_lut(dir + "/set" + std::to_string(i) + ".exr");
        EXPECT_EQ(other.data, first.data)
            << "set " << i << " (" << other.devices << ") differs from set 0 (" << first.devices << ")";
    }
}
