// SPDX-License-Identifier: Apache-2.0
// The bake's caches on disk beside the visible fractions' (test_visible_fraction.cpp): the shape
// and light tables, keyed by the configuration and the code's build ID, and the programs'
// binaries, keyed by device, driver, options and source. A warm bake reads them, a corrupt or
// refused file is computed again and replaced, and the LUT is the same byte for byte either way.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cstdlib>
#include <filesystem>

#include "sparkle/baker.hpp"
#include "sparkle/cache_file.hpp"
#include "sparkle/opencl_runtime.hpp"
#include "test_support.hpp"

using namespace sparkle;
using test::read_bytes;
using test::write_bytes;
namespace fs = std::filesystem;

namespace {

// The one file of `dir` whose name starts with `kind`-; empty if none or several.
std::string cache_file_of(const std::string& dir, const std::string& kind) {
    std::string found;
    int count = 0;
    for (const auto& e : fs::directory_iterator(dir))
        if (e.path().filename().string().rfind(kind + "-", 0) == 0) {
            found = e.path().string();
            ++count;
        }
    return count == 1 ? found : "";
}

ino_t inode_of(const std::string& path) {
    struct stat st {};
    return ::stat(path.c_str(), &st) == 0 ? st.st_ino : 0;
}

}  // namespace

TEST(BakeCaches, ThisBuildHasAnIdToKeyTheTablesBy) {
    const std::string id = code_build_id();
    EXPECT_GE(id.size(), 16u) << "no GNU build ID: the shape and light tables would not be kept on disk";
    EXPECT_EQ(id.find_first_not_of("0123456789abcdef"), std::string::npos) << id;
}

// A cold bake keeps the tables and the program; a warm one reads them (the files are not written
// again: a rewrite renames a new file over them) and bakes the same LUT; a corrupt tables file is
// ignored, built again and replaced by the same bytes.
TEST(BakeCaches, TheTablesAndTheProgramAreKeptReadBackAndRebuiltWhenCorrupt) {
    const std::string dir = test::make_temp_dir("bake-caches");
    const std::string cache = dir + "/cache";
    const std::string base = "SPARKLE_CACHE_DIR='" + cache + "' " + test::cli_path() +
                             " bake -q --devices 0 --theta-h-res 8 --theta-d-res 4 --phi-d-res 2 --levels 2 "
                             "--flake-density 11000 -o " +
                             dir + "/";
    auto bake = [&](const std::string& out) {
        test::CommandResult r = test::run_command(base + out);
        EXPECT_EQ(r.exit_code, 0) << r.err;
        EXPECT_EQ(r.err, "");
        return read_bytes(dir + "/" + out);
    };
    const std::string cold = bake("cold.exr");
    const std::string tables = cache_file_of(cache, "bake-tables"), program = cache_file_of(cache, "program");
    ASSERT_FALSE(tables.empty());
    ASSERT_FALSE(program.empty());
    const ino_t tables_inode = inode_of(tables), program_inode = inode_of(program);
    const std::string tables_bytes = read_bytes(tables);

    EXPECT_EQ(bake("warm.exr"), cold);
    EXPECT_EQ(inode_of(tables), tables_inode) << "the warm bake built the tables again";
    EXPECT_EQ(inode_of(program), program_inode) << "the warm bake built the program from source";

    std::string corrupt = tables_bytes;
    corrupt[corrupt.size() / 2] ^= 0x10;
    write_bytes(tables, corrupt);
    EXPECT_EQ(bake("after-corrupt.exr"), cold);
    EXPECT_EQ(read_bytes(tables), tables_bytes) << "the corrupt tables were not replaced";
    fs::remove_all(dir);
}

// A cached binary that the driver refuses (checksum right, contents not a program) does not fail
// the build: the program is built from its source, runs, and its binary replaces the bad one.
TEST(BakeCaches, ABinaryTheDriverRefusesIsBuiltFromSourceAgain) {
    const std::string dir = test::make_temp_dir("program-cache");
    const char* before = std::getenv("SPARKLE_CACHE_DIR");
    const std::string saved = before ? before : "";
    setenv("SPARKLE_CACHE_DIR", dir.c_str(), 1);  // NOLINT(concurrency-mt-unsafe): before any thread of the test
    const std::vector<DeviceInfo> devices = list_devices();
    ASSERT_FALSE(devices.empty());
    const cl::Device device = devices[0].device;
    const cl::Context context(device);
    const std::string source = "__kernel void twice(__global float* x) { x[get_global_id(0)] *= 2.0f; }\n";
    const std::string options = "-cl-std=CL1.2";
    const std::string path = program_cache_path(device, source, options);
    ASSERT_FALSE(path.empty());
    build_program_cached(context, device, source, options);
    const std::string good = read_bytes(path);
    ASSERT_GT(good.size(), 64u);

    // The binary's bytes overwritten, the trailing checksum (FNV-1a of everything before it) made right.
    std::string bad = good;
    const size_t head = bad.find("bytes\n");
    ASSERT_NE(head, std::string::npos);
    for (size_t i = head + 6; i + 8 < bad.size(); ++i) bad[i] = char(0xA5);
    const uint64_t sum = std::strtoull(content_hash(bad.substr(0, bad.size() - 8)).c_str(), nullptr, 16);
    bad.replace(bad.size() - 8, 8, reinterpret_cast<const char*>(&sum), 8);
    write_bytes(path, bad);

    cl::Program program = build_program_cached(context, device, source, options);
    cl::Kernel kernel(program, "twice");
    std::vector<float> x = {1.5f, -2.0f, 3.25f, 0.0f};
    cl::Buffer buffer(context, CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR, x.size() * sizeof(float), x.data());
    kernel.setArg(0, buffer);
    cl::CommandQueue queue(context, device);
    queue.enqueueNDRangeKernel(kernel, cl::NullRange, cl::NDRange(x.size()));
    queue.enqueueReadBuffer(buffer, CL_TRUE, 0, x.size() * sizeof(float), x.data());
    EXPECT_EQ(x, (std::vector<float>{3.0f, -4.0f, 6.5f, 0.0f}));
    EXPECT_NE(read_bytes(path), bad) << "the refused binary was kept";
    // NOLINTBEGIN(concurrency-mt-unsafe): the test's threads are done
    if (before) setenv("SPARKLE_CACHE_DIR", saved.c_str(), 1);
    else unsetenv("SPARKLE_CACHE_DIR");
    // NOLINTEND(concurrency-mt-unsafe)
    fs::remove_all(dir);
}
