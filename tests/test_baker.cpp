// SPDX-License-Identifier: Apache-2.0
// The baker's bookkeeping on one process: many chunks per device with a progress callback (the
// CLI's path), every texel counted once, the progress reaching the total; device selectors.
// Memory errors here (a chunk read after it left the in-flight queue) show under
// `make test-sanitize` (AddressSanitizer), not as a wrong number in a Release build.
#include <gtest/gtest.h>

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
