// SPDX-License-Identifier: Apache-2.0
// OpenCL devices: enumeration, selection, and the program source (embedded in the binary, or read
// from a folder for development).
#pragma once
#include <CL/opencl.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace sparkle {

struct DeviceInfo {
    int index = 0;  // position in list_devices(), the index `--devices` takes
    std::string platform, name, vendor, version, driver, type;  // type: cpu, gpu, accelerator
    unsigned compute_units = 0;
    uint64_t global_memory = 0, max_allocation = 0;
    bool fp64 = false;
    cl::Device device;
};

// Every device of every platform; empty when the ICD loader finds no platform at all.
std::vector<DeviceInfo> list_devices();

// Selectors: "all", a device index, a type (cpu, gpu, accelerator) or a name substring
// (case-insensitive). A device is taken once even if several selectors match it. Throws
// std::invalid_argument naming a selector that matches nothing or is empty (blank).
std::vector<DeviceInfo> select_devices(const std::vector<DeviceInfo>& devices,
                                       const std::vector<std::string>& selectors);

// prelude.cl + sparkle_model.h + bake.cl, from `kernel_dir` when it is not empty, else embedded.
std::string program_source(const std::string& kernel_dir);

// prelude.cl + sparkle_model.h + flake_sim.h + flake_sim.cl (embedded): the ground-truth program.
std::string flake_sim_source();

// prelude.cl + sparkle_model.h + flake_sim.h + sum_reference.h + sum_methods.cl (embedded): every law of the sparkle sum.
std::string sum_methods_source();

// Builds `source` for `device` with `options`, from the program's binary in the cache on disk
// (cache_file.hpp) where one was kept for this device, driver, platform, options and source, else
// from the source (and then keeps its binary). Throws what cl::Program::build throws for the
// source.
cl::Program build_program_cached(const cl::Context& context, const cl::Device& device, const std::string& source,
                                 const std::string& options);
// Where build_program_cached keeps that program's binary; empty without a cache folder.
std::string program_cache_path(const cl::Device& device, const std::string& source, const std::string& options);

// build_program_cached with build_options(double_precision); a failed build throws
// std::runtime_error "<what> program build failed:" followed by the build log.
cl::Program build_program(const cl::Context& context, const cl::Device& device, const std::string& source,
                          bool double_precision, const std::string& what);

// "-cl-std=CL1.2" plus SPARKLE_REAL_DOUBLE for double precision.
std::string build_options(bool double_precision);

}  // namespace sparkle
