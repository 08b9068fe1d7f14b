// SPDX-License-Identifier: Apache-2.0
// libFuzzer target: read_lut on a file holding the input. It may refuse (std::runtime_error,
// which the reader documents) but not crash, leak, allocate beyond libFuzzer's limits or throw
// anything else; a LUT it reads has a configuration validate() accepts and matching data.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "sparkle/lut.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    static const std::string path = "/tmp/sparkle-fuzz-lut-" + std::to_string(getpid()) + ".exr";
    static const struct Remove {
        ~Remove() { ::unlink(path.c_str()); }  // at libFuzzer's exit (-max_total_time, -runs)
    } remove_at_exit;
    (void)remove_at_exit;
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (!f || std::fwrite(data, 1, size, f) != size || std::fclose(f) != 0) std::abort();
    try {
        sparkle::Lut lut = sparkle::read_lut(path);
        if (!sparkle::validate(lut.config).empty() ||
            lut.data.size() != lut.texel_count() * sparkle::channel_names().size()) {
            std::fprintf(stderr, "read_lut returned an inconsistent LUT\n");
            std::abort();
        }
    } catch (const std::runtime_error&) {
    }
    return 0;
}
