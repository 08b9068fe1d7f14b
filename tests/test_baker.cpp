// SPDX-License-Identifier: Apache-2.0
// The baker's bookkeeping on one process: many chunks per device with a progress callback (the
// CLI's path), every texel counted once, the progress reaching the total; device selectors.
// Memory errors here (a chunk read after it left the in-flight queue) show under
// `make test-sanitize` (AddressSanitizer), not as a wrong number in a Release build.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <mutex>
#include <stdexcept>

#include "sparkle/baker.hpp"
#include "sparkle/opencl_runtime.hpp"
#include "test_support.hpp"

using namespace sparkle;

// 16 x 8 x 4 = 512 angular texels in chunks of 64: 8 chunks per bake would be too few, so a larger
// grid: 64 x 16 x 8 = 8192 angular texels in chunks of 64 = 128 chunks, well over the 16 that fill
// one block of the in-flight deque (the heap-use-after-free of issue 9 needed >= 16 on a device).
TEST(Baker, ProgressWithManyChunksPerDeviceCountsEveryTexelOnce) {
    BakeConfig c = test::small_config();
    c.theta_h_res = 64;
    c.theta_d_res = 16;
    c.phi_d_res = 8;
    c.levels = 2;
    BakeOptions o;
    o.chunk_texels = 64;
    std::mutex m;
    size_t calls = 0, last = 0, total_seen = 0;
    bool monotone = true;
    o.progress = [&](size_t done, size_t total) {
        std::lock_guard<std::mutex> lock(m);
        ++calls;
        monotone = monotone && done > last;
        last = done;
        total_seen = total;
    };
    BakeReport report;
    Lut lut = bake(c, o, &report);
    size_t chunks = 0;
    for (const auto& d : report.devices) chunks += d.chunks;
    EXPECT_GE(chunks, 128u);
    EXPECT_EQ(calls, chunks);
    EXPECT_TRUE(monotone);
    EXPECT_EQ(total_seen, lut.texel_count());
    EXPECT_EQ(last, lut.texel_count());
}

// An empty selector is a typo (`--devices ""`, `--devices 0,`), not "every device": refused,
// naming the option and what is allowed.
TEST(Baker, EmptyDeviceSelectorIsRefused) {
    auto devices = list_devices();
    ASSERT_FALSE(devices.empty());
    for (const std::vector<std::string>& selectors :
         {std::vector<std::string>{""}, std::vector<std::string>{"0", ""}, std::vector<std::string>{" "}}) {
        try {
            select_devices(devices, selectors);
            FAIL() << "an empty selector selected devices";
        } catch (const std::invalid_argument& e) {
            std::string what = e.what();
            EXPECT_NE(what.find("--devices"), std::string::npos) << what;
            EXPECT_NE(what.find("empty"), std::string::npos) << what;
            EXPECT_NE(what.find("allowed"), std::string::npos) << what;
        }
    }
}

// The parameter block goes to the kernels by value, so a device whose compiler laid the struct
// out otherwise would read every member after the difference from the wrong bytes. Kernel
// sources (--kernel-dir) whose struct swaps two members stand in for such a device: the bake's
// layout check must refuse it, naming the member, and bake nothing.
TEST(Baker, DeviceThatLaysOutTheParameterBlockOtherwiseIsRefused) {
    namespace fs = std::filesystem;
    std::string dir = test::make_temp_dir("swapped-params");
    for (const char* name : {"prelude.cl", "sparkle_model.h", "bake.cl"})
        fs::copy_file(test::source_dir() + "/kernels/" + name, dir + "/" + name);
    std::ifstream in(dir + "/sparkle_model.h");
    std::string text((std::istreambuf_iterator<char>(in)), {});
    const std::string first = "    real overlap_step;", second = "    real hidden_step;";
    size_t a = text.find(first), b = text.find(second);
    ASSERT_NE(a, std::string::npos);
    ASSERT_NE(b, std::string::npos);
    ASSERT_LT(a, b);
    size_t a_end = text.find('\n', a), b_end = text.find('\n', b);
    std::string line_a = text.substr(a, a_end - a), line_b = text.substr(b, b_end - b);
    text.replace(b, line_b.size(), line_a);
    text.replace(a, line_a.size(), line_b);
    std::ofstream(dir + "/sparkle_model.h") << text;
    for (const char* precision : {"float", "double"}) {
        BakeConfig c = test::small_config();
        c.precision = precision;
        BakeOptions options;
        options.kernel_dir = dir;
        try {
            bake(c, options);
            ADD_FAILURE() << precision << ": a bake with a misread parameter block succeeded";
        } catch (const BakeError& e) {
            std::string m = e.what();
            EXPECT_NE(m.find("parameter block"), std::string::npos) << m;
            EXPECT_NE(m.find("member overlap_step[0]"), std::string::npos) << m;
        }
    }
    // The sources as they are pass the same check (every bake runs it).
    BakeOptions options;
    options.kernel_dir = test::source_dir() + "/kernels";
    EXPECT_NO_THROW(bake(test::small_config(), options));
    fs::remove_all(dir);
}
