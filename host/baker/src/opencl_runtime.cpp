// SPDX-License-Identifier: Apache-2.0
#include "sparkle/opencl_runtime.hpp"

#include <algorithm>
#include <cctype>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "sparkle/cache_file.hpp"
#include "sparkle/version.hpp"

namespace sparkle {

// Generated at build time from kernels/ (cmake/embed_kernels.cmake).
extern const char* const kEmbeddedPrelude;
extern const char* const kEmbeddedModel;
extern const char* const kEmbeddedBake;
extern const char* const kEmbeddedFlakeSimHeader;
extern const char* const kEmbeddedFlakeSim;
extern const char* const kEmbeddedSumReferenceHeader;
extern const char* const kEmbeddedSumMethods;

namespace {

std::string device_type(cl_device_type t) {
    if (t & CL_DEVICE_TYPE_GPU) return "gpu";
    if (t & CL_DEVICE_TYPE_ACCELERATOR) return "accelerator";
    if (t & CL_DEVICE_TYPE_CPU) return "cpu";
    return "other";
}

std::string lower(std::string s) {
    std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
    return s;
}

std::string read_file(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw std::runtime_error("cannot read kernel source " + path);
    std::ostringstream text;
    text << in.rdbuf();
    return text.str();
}

}  // namespace

std::vector<DeviceInfo> list_devices() {
    std::vector<cl::Platform> platforms;
    try {
        cl::Platform::get(&platforms);
    } catch (const cl::Error& e) {
        if (e.err() == CL_PLATFORM_NOT_FOUND_KHR) return {};
        throw;
    }
    std::vector<DeviceInfo> result;
    for (const cl::Platform& platform : platforms) {
        std::vector<cl::Device> devices;
        try {
            platform.getDevices(CL_DEVICE_TYPE_ALL, &devices);
        } catch (const cl::Error& e) {
            if (e.err() == CL_DEVICE_NOT_FOUND) continue;
            throw;
        }
        for (const cl::Device& d : devices) {
            DeviceInfo info;
            info.index = int(result.size());
            info.platform = platform.getInfo<CL_PLATFORM_NAME>();
            info.name = d.getInfo<CL_DEVICE_NAME>();
            info.vendor = d.getInfo<CL_DEVICE_VENDOR>();
            info.version = d.getInfo<CL_DEVICE_VERSION>();
            info.driver = d.getInfo<CL_DRIVER_VERSION>();
            info.type = device_type(d.getInfo<CL_DEVICE_TYPE>());
            info.compute_units = d.getInfo<CL_DEVICE_MAX_COMPUTE_UNITS>();
            info.global_memory = d.getInfo<CL_DEVICE_GLOBAL_MEM_SIZE>();
            info.max_allocation = d.getInfo<CL_DEVICE_MAX_MEM_ALLOC_SIZE>();
            info.fp64 = d.getInfo<CL_DEVICE_EXTENSIONS>().find("cl_khr_fp64") != std::string::npos;
            info.device = d;
            result.push_back(info);
        }
    }
    return result;
}

std::vector<DeviceInfo> select_devices(const std::vector<DeviceInfo>& devices,
                                       const std::vector<std::string>& selectors) {
    std::vector<bool> taken(devices.size(), false);
    for (const std::string& raw : selectors) {
        // An empty selector is a substring of every name: it would select every device.
        if (raw.find_first_not_of(" \t") == std::string::npos)
            throw std::invalid_argument(
                "--devices = \"" + raw + "\" is empty: allowed are all, an index 0.." +
                std::to_string(devices.empty() ? 0 : devices.size() - 1) +
                ", cpu, gpu, accelerator or part of a device name, separated by commas (see `sparkle devices`)");
        std::string sel = lower(raw);
        bool matched = false;
        bool numeric = !sel.empty() && sel.size() < 10 && std::all_of(sel.begin(), sel.end(), ::isdigit);
        size_t index = numeric ? size_t(std::stoul(sel)) : 0;
        for (size_t i = 0; i < devices.size(); ++i) {
            const DeviceInfo& d = devices[i];
            bool hit = sel == "all" || (numeric && index == i) || sel == d.type ||
                       (!numeric && lower(d.name).find(sel) != std::string::npos);
            if (hit) taken[i] = matched = true;
        }
        if (!matched) {
            std::ostringstream msg;
            msg << "--devices = " << raw << " matches no OpenCL device: allowed are all, an index 0.."
                << (devices.empty() ? 0 : devices.size() - 1)
                << ", cpu, gpu, accelerator or part of a device name (see `sparkle devices`)";
            if (devices.empty()) msg.str("--devices = " + raw + ": no OpenCL device is available");
            throw std::invalid_argument(msg.str());
        }
    }
    std::vector<DeviceInfo> chosen;
    for (size_t i = 0; i < devices.size(); ++i)
        if (taken[i]) chosen.push_back(devices[i]);
    return chosen;
}

std::string program_source(const std::string& dir) {
    if (dir.empty()) return std::string(kEmbeddedPrelude) + "\n" + kEmbeddedModel + "\n" + kEmbeddedBake;
    return read_file(dir + "/prelude.cl") + "\n" + read_file(dir + "/sparkle_model.h") + "\n" +
           read_file(dir + "/bake.cl");
}

std::string flake_sim_source() {
    return std::string(kEmbeddedPrelude) + "\n" + kEmbeddedModel + "\n" + kEmbeddedFlakeSimHeader + "\n" +
           kEmbeddedFlakeSim;
}

std::string sum_methods_source() {
    return std::string(kEmbeddedPrelude) + "\n" + kEmbeddedModel + "\n" + kEmbeddedFlakeSimHeader + "\n" +
           kEmbeddedSumReferenceHeader + "\n" + kEmbeddedSumMethods;
}

namespace {
constexpr char kProgramMagic[] = "sparkle program binary 1\n";

// A program's binary depends on the device, its driver and platform, the options and the source.
std::string program_cache_key(const cl::Device& device, const std::string& source, const std::string& options) {
    const cl::Platform platform(device.getInfo<CL_DEVICE_PLATFORM>());
    return "sparkle " + std::string(kVersion) + "\nplatform " + platform.getInfo<CL_PLATFORM_NAME>() + " " +
           platform.getInfo<CL_PLATFORM_VERSION>() + "\ndevice " + device.getInfo<CL_DEVICE_NAME>() + " " +
           device.getInfo<CL_DEVICE_VENDOR>() + " " + device.getInfo<CL_DEVICE_VERSION>() + " driver " +
           device.getInfo<CL_DRIVER_VERSION>() + "\noptions " + options + "\nsource " + content_hash(source) + " of " +
           std::to_string(source.size()) + " bytes";
}
}  // namespace

std::string program_cache_path(const cl::Device& device, const std::string& source, const std::string& options) {
    const std::string dir = cache_dir();
    return dir.empty() ? "" : cache_file_path(dir, "program", program_cache_key(device, source, options));
}

cl::Program build_program_cached(const cl::Context& context, const cl::Device& device, const std::string& source,
                                 const std::string& options) {
    const std::string path = program_cache_path(device, source, options);
    const std::string key = path.empty() ? "" : program_cache_key(device, source, options);
    std::string binary;
    if (!path.empty() && read_cache_file(path, kProgramMagic, key, binary)) {
        try {
            cl::Program program(context, {device}, cl::Program::Binaries{{binary.begin(), binary.end()}});
            program.build({device}, options.c_str());
            // Its kernels too: a binary that builds but whose kernels cannot be made is no good.
            std::vector<cl::Kernel> kernels;
            program.createKernels(&kernels);
            if (!kernels.empty()) return program;
        } catch (const cl::Error&) {
            // A binary the driver refuses (another driver behind the same names): built from source.
        }
    }
    cl::Program program(context, source);
    program.build({device}, options.c_str());
    if (!path.empty()) {
        // Only a cache: a driver that cannot hand its binary back keeps nothing.
        try {
            const auto binaries = program.getInfo<CL_PROGRAM_BINARIES>();
            if (binaries.size() == 1 && !binaries[0].empty())
                write_cache_file(path, kProgramMagic, key, std::string(binaries[0].begin(), binaries[0].end()));
        } catch (const cl::Error&) {
        }
    }
    return program;
}

cl::Program build_program(const cl::Context& context, const cl::Device& device, const std::string& source,
                          bool double_precision, const std::string& what) {
    try {
        return build_program_cached(context, device, source, build_options(double_precision));
    } catch (const cl::BuildError& e) {
        std::string log;
        for (const auto& entry : e.getBuildLog()) log += entry.second;
        throw std::runtime_error(what + " program build failed:\n" + log);
    }
}

std::string build_options(bool double_precision) {
    return double_precision ? "-cl-std=CL1.2 -DSPARKLE_REAL_DOUBLE" : "-cl-std=CL1.2";
}

}  // namespace sparkle
