// SPDX-License-Identifier: Apache-2.0
// libFuzzer target: config_from_toml on arbitrary text. It may refuse (std::invalid_argument)
// but not crash or throw anything else; a configuration it reads that validate() accepts must
// write (to_toml) and read back to itself exactly.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "sparkle/config.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    std::string text(reinterpret_cast<const char*>(data), size);
    sparkle::BakeConfig config;
    try {
        config = sparkle::config_from_toml(text);
    } catch (const std::invalid_argument&) {
        return 0;
    }
    if (!sparkle::validate(config).empty()) return 0;
    std::string problem = sparkle::toml_round_trip_problem(config);
    if (!problem.empty()) {
        std::fprintf(stderr, "a valid configuration does not read back: %s\n", problem.c_str());
        std::abort();
    }
    return 0;
}
