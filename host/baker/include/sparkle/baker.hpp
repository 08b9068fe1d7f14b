// SPDX-License-Identifier: Apache-2.0
// The library's entry point: bake a LUT from a configuration on a set of OpenCL devices.
#pragma once
#include <atomic>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "sparkle/config.hpp"
#include "sparkle/lut.hpp"

namespace sparkle {

struct BakeOptions {
    std::vector<std::string> devices{"all"};  // selectors, see select_devices
    std::string kernel_dir;                   // read kernels from here; empty: the embedded ones
    // Called from device threads (serialised) with texels done and the total.
    std::function<void(size_t done, size_t total)> progress;
    // Fault injection for tests: the device with this index in list_devices() fails with an
    // enqueue error after completing `fail_after_chunks` chunks.
    int fail_device = -1;
    int fail_after_chunks = 0;
    // Fault injection for tests: the device with this index fails to build the program.
    int fail_build_device = -1;
    size_t chunk_texels = 0;  // the largest chunk; 0: automatic
    // When set and it becomes true (a signal handler), devices stop after their current chunk and
    // bake throws BakeError.
    const std::atomic<bool>* cancel = nullptr;
};

struct DeviceReport {
    int index = 0;
    std::string name;
    size_t texels = 0, chunks = 0;
    double busy_seconds = 0;  // time spent on its chunks
    std::string error;        // why it left the bake, if it did
};

struct BakeReport {
    std::vector<DeviceReport> devices;
    std::vector<std::string> warnings;
    // setup: the shape table, computed while the programs build; build: until every device's
    // program (and the setup) is ready; compute: the kernels and read-backs.
    double setup_seconds = 0, build_seconds = 0, compute_seconds = 0;
};

class BakeError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

// A configuration that validate() refuses: every problem, one per line of what(), and as a list.
class InvalidConfigError : public BakeError {
public:
    explicit InvalidConfigError(std::vector<std::string> problems)
        : BakeError(join(problems)), problems_(std::move(problems)) {}
    const std::vector<std::string>& problems() const { return problems_; }

private:
    static std::string join(const std::vector<std::string>& lines) {
        std::string all;
        for (const auto& line : lines) all += (all.empty() ? "" : "\n") + line;
        return all;
    }
    std::vector<std::string> problems_;
};

// Validates the configuration (InvalidConfigError listing every problem: the one check of a
// configuration at the library's boundary, the CLI's included), builds the program on every
// selected device (a device whose build fails is reported and left out), and evaluates every
// texel; a device that fails mid-bake has its chunk re-queued on the others. The result's pixel
// data do not depend on which devices ran which chunks; Lut::devices names those that did work.
Lut bake(const BakeConfig& config, const BakeOptions& options = {}, BakeReport* report = nullptr);

// The grid exactly as `config` gives it: what bake() does once it has applied the scene keys
// (scene_bake_config) and, with --interp-tolerance, chosen the grid (bake_to_interp_tolerance).
Lut bake_given_grid(const BakeConfig& config, const BakeOptions& options = {}, BakeReport* report = nullptr);

}  // namespace sparkle
