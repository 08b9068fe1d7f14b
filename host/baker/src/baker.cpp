// SPDX-License-Identifier: Apache-2.0
#include "sparkle/baker.hpp"
#include "sparkle/resolution_search.hpp"
#include "sparkle/visible_fraction.hpp"

#include <pthread.h>
#include <sys/resource.h>

#include <algorithm>
#include <cstddef>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <deque>
#include <exception>
#include <mutex>
#include <sstream>
#include <thread>

#include "sparkle/bake_setup.hpp"
#include "sparkle/opencl_runtime.hpp"
#include "sparkle/version.hpp"

namespace sparkle {
namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

constexpr size_t kGranule = 64;       // chunk sizes are multiples of this (work-group friendly)
constexpr size_t kFirstChunk = 1024;  // before a device's throughput is known
constexpr size_t kMinChunk = 256;
constexpr size_t kMaxChunk = 1 << 20;
// PoCL 3.1 caches a kernel binary per launch shape and reuses one made for a wider grid, but
// releases by kernel and work-group size alone: with binaries for two grid widths in use (two
// devices, or two chunks in flight) it decrements the wrong one and aborts (assertion in
// pocl_release_dlhandle_cache). So on PoCL every launch has the same width, its chunk capacity,
// and the surplus work-items return at once.
constexpr size_t kPoclMaxChunk = 16384;
constexpr double kChunkSeconds = 0.05;  // target time of one chunk on its device

struct Chunk {
    size_t first = 0, count = 0;
};

// Devices pull chunks of the flattened texel range from one shared cursor (hashcat's dispatcher).
// A chunk's size follows the asking device's measured throughput (about kChunkSeconds of work)
// and shrinks at the tail to its share of half of what remains, so that devices finish together.
// A failed device's chunks go back to the front; a device stops only when nothing is left and
// nothing is in flight (another device may still fail and give work back).
class WorkQueue {
public:
    explicit WorkQueue(size_t total) : total_(total) {}

    // `rate` is the asking device's throughput in texels/s (0 while unknown), `share` its fraction
    // of all devices' known throughput. A device with chunks of its own in flight does not wait
    // (`may_wait` false): it must finish those first. Chunks never exceed `max_chunk`.
    bool next(Chunk& c, double rate, double share, bool may_wait, size_t max_chunk) {
        std::unique_lock<std::mutex> lock(mutex_);
        for (;;) {
            if (!requeued_.empty()) {
                c = requeued_.front();
                requeued_.pop_front();
                ++in_flight_;
                return true;
            }
            if (cursor_ < total_) {
                size_t remaining = total_ - cursor_;
                size_t size = rate > 0 ? size_t(rate * kChunkSeconds) : kFirstChunk;
                size = std::min(size, size_t(0.5 * remaining * std::clamp(share, 0.0, 1.0)) + 1);
                size = std::min(std::max(size / kGranule * kGranule, kMinChunk), max_chunk);
                c = {cursor_, std::min(size, remaining)};
                cursor_ += c.count;
                ++in_flight_;
                return true;
            }
            if (in_flight_ == 0 || !may_wait) return false;
            changed_.wait(lock);
        }
    }
    void finished(const Chunk& c) {
        std::lock_guard<std::mutex> lock(mutex_);
        --in_flight_;
        done_ += c.count;
        changed_.notify_all();
    }
    void give_back(const Chunk& c) {
        std::lock_guard<std::mutex> lock(mutex_);
        --in_flight_;
        requeued_.push_front(c);
        changed_.notify_all();
    }
    bool complete() {
        std::lock_guard<std::mutex> lock(mutex_);
        return done_ == total_;
    }

private:
    std::mutex mutex_;
    std::condition_variable changed_;
    size_t total_, cursor_ = 0, done_ = 0;
    int in_flight_ = 0;
    std::deque<Chunk> requeued_;
};

// Throughput of every device, for the share each may take at the tail.
class RateBoard {
public:
    explicit RateBoard(size_t devices) : rates_(devices, 0.0) {}
    void set(size_t device, double rate) {
        std::lock_guard<std::mutex> lock(mutex_);
        rates_[device] = rate;
    }
    double share(size_t device) {
        std::lock_guard<std::mutex> lock(mutex_);
        double sum = 0;
        size_t known = 0;
        for (double r : rates_) sum += r, known += r > 0;
        if (rates_[device] <= 0 || sum <= 0) return 1.0 / rates_.size();
        // Devices not measured yet count as the average of the measured ones.
        sum += (rates_.size() - known) * sum / known;
        return rates_[device] / sum;
    }

private:
    std::mutex mutex_;
    std::vector<double> rates_;
};

struct Worker {
    DeviceInfo info;
    DeviceReport report;
    size_t slot = 0;  // index on the rate board
    cl::Context context;
    cl::CommandQueue queue;     // kernels, in order
    cl::CommandQueue transfer;  // maps for reading, each waiting for its kernel: overlaps the next kernel
    cl::Kernel kernel;
    cl::Buffer shape;
    cl::Buffer output[2];  // double buffering: one chunk computes while the other is read from its map
    size_t group_size = kGranule;
    size_t max_chunk = kMaxChunk;
    bool fixed_launch_width = false;  // launch max_chunk work-items whatever the chunk (PoCL)
    bool ready = false;
    size_t non_finite = 0;  // non-finite values among the chunks it delivered (counted as copied)
};

// Device threads keep SIGINT and SIGTERM blocked, so that the process's handler runs on the
// caller's thread and, above all, so that the compiler and linker processes an OpenCL driver may
// spawn while building (PoCL runs ld) inherit the block and are not killed by a terminal's
// Ctrl-C half-way, which crashes the driver; the bake then stops at the next chunk.
void block_termination_signals() {
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &set, nullptr);
}

std::string describe(const cl::Error& e) {
    std::ostringstream out;
    out << e.what() << " (OpenCL error " << e.err() << ")";
    return out.str();
}

// The parameter block is passed by value: only `real` and int members, ints last, so that the
// float block has no padding and the double one pads only at its end.
static_assert(sizeof(ref_float::SparkleParams) ==
                  sizeof(float) * (SPK_PARAMS_REAL_COUNT + SPK_PARAMS_FLOAT_COUNT + SPK_PARAMS_INT_COUNT),
              "the float parameter block has padding or members SPK_PARAMS_* do not list");
static_assert(offsetof(ref_double::SparkleParams, overlap_table) == sizeof(double) * SPK_PARAMS_REAL_COUNT &&
                  offsetof(ref_double::SparkleParams, flake_kind) ==
                      sizeof(double) * SPK_PARAMS_REAL_COUNT + sizeof(float) * SPK_PARAMS_FLOAT_COUNT,
              "the double parameter block has padding or members SPK_PARAMS_* do not list");

// Whether the device reads the parameter block as the host writes it: every member of a block
// filled with distinct values (element e of the reals 1 + e/64, of the floats −(1 + e/64), of the
// ints 1000 + e), echoed by echo_params; "" or the first member read otherwise.
template <class Params, class Real>
std::string params_layout_problem(Worker& w, cl::Program& program) {
    Params p;
    std::memset(&p, 0, sizeof p);
    int r = 0, f = 0, n = 0;
#define SPK_FILL_REAL(name, count) \
    for (int e = 0; e < (count); ++e) ((Real*)&p.name)[e] = Real(1 + r++ / 64.0);
#define SPK_FILL_FLOAT(name, count) \
    for (int e = 0; e < (count); ++e) ((float*)&p.name)[e] = -float(1 + f++ / 64.0);
#define SPK_FILL_INT(name, count) \
    for (int e = 0; e < (count); ++e) ((int*)&p.name)[e] = 1000 + n++;
    SPK_PARAMS_REALS(SPK_FILL_REAL)
    SPK_PARAMS_FLOATS(SPK_FILL_FLOAT)
    SPK_PARAMS_INTS(SPK_FILL_INT)
#undef SPK_FILL_REAL
#undef SPK_FILL_FLOAT
#undef SPK_FILL_INT
    cl::Buffer reals(w.context, CL_MEM_WRITE_ONLY, SPK_PARAMS_REAL_COUNT * sizeof(Real));
    cl::Buffer floats(w.context, CL_MEM_WRITE_ONLY, SPK_PARAMS_FLOAT_COUNT * sizeof(float));
    cl::Buffer ints(w.context, CL_MEM_WRITE_ONLY, SPK_PARAMS_INT_COUNT * sizeof(cl_int));
    cl::Kernel echo(program, "echo_params");
    echo.setArg(0, sizeof p, &p);
    echo.setArg(1, reals);
    echo.setArg(2, floats);
    echo.setArg(3, ints);
    w.queue.enqueueNDRangeKernel(echo, cl::NullRange, cl::NDRange(1), cl::NullRange);
    std::vector<Real> got_reals(SPK_PARAMS_REAL_COUNT);
    std::vector<float> got_floats(SPK_PARAMS_FLOAT_COUNT);
    std::vector<cl_int> got_ints(SPK_PARAMS_INT_COUNT);
    w.queue.enqueueReadBuffer(reals, CL_TRUE, 0, got_reals.size() * sizeof(Real), got_reals.data());
    w.queue.enqueueReadBuffer(floats, CL_TRUE, 0, got_floats.size() * sizeof(float), got_floats.data());
    w.queue.enqueueReadBuffer(ints, CL_TRUE, 0, got_ints.size() * sizeof(cl_int), got_ints.data());
    std::string problem;
    r = f = n = 0;
    auto mismatch = [&](const char* name, int e, double wrote, double read) {
        if (problem.empty())
            problem = std::string("member ") + name + "[" + std::to_string(e) + "]: the host wrote " +
                      format_number(wrote) + ", the device read " + format_number(read);
    };
#define SPK_CHECK(kind, got, Type, name, count)       \
    for (int e = 0; e < (count); ++e, ++(kind))       \
        if ((got)[kind] != ((const Type*)&p.name)[e]) \
            mismatch(#name, e, double(((const Type*)&p.name)[e]), double((got)[kind]));
#define SPK_CHECK_REAL(name, count) SPK_CHECK(r, got_reals, Real, name, count)
#define SPK_CHECK_FLOAT(name, count) SPK_CHECK(f, got_floats, float, name, count)
#define SPK_CHECK_INT(name, count) SPK_CHECK(n, got_ints, int, name, count)
    SPK_PARAMS_REALS(SPK_CHECK_REAL)
    SPK_PARAMS_FLOATS(SPK_CHECK_FLOAT)
    SPK_PARAMS_INTS(SPK_CHECK_INT)
#undef SPK_CHECK_REAL
#undef SPK_CHECK_FLOAT
#undef SPK_CHECK_INT
#undef SPK_CHECK
    return problem;
}

// Context, queue and program of one device; a build failure leaves the worker not ready with the
// build log in its report, and so does a device that lays out the parameter block otherwise.
void prepare_worker(Worker& w, std::string source, bool double_precision, int levels, bool inject_build_failure) {
    block_termination_signals();
    if (inject_build_failure) source += "\n#error injected build failure (SPARKLE_INJECT_FAULT)\n";
    try {
        w.context = cl::Context(w.info.device);
        w.queue = cl::CommandQueue(w.context, w.info.device);
        w.transfer = cl::CommandQueue(w.context, w.info.device);
        cl::Program program;
        try {
            program = build_program_cached(w.context, w.info.device, source, build_options(double_precision));
        } catch (const cl::BuildError& e) {
            auto logs = e.getBuildLog();
            std::string log;
            for (const auto& entry : logs) log += entry.second;
            w.report.error = "program build failed; build log:\n" + log;
            return;
        } catch (const cl::Error& e) {
            w.report.error = "program build failed: " + describe(e);
            return;
        }
        // bake_texels's arguments: the parameter block, two buffers and two ints.
        const size_t argument_bytes =
            (double_precision ? sizeof(ref_double::SparkleParams) : sizeof(ref_float::SparkleParams)) +
            2 * size_t(w.info.device.getInfo<CL_DEVICE_ADDRESS_BITS>() / 8) + 2 * sizeof(cl_int);
        const size_t allowed = w.info.device.getInfo<CL_DEVICE_MAX_PARAMETER_SIZE>();
        if (argument_bytes > allowed) {
            w.report.error = "the kernel's arguments take " + std::to_string(argument_bytes) +
                             " bytes and this device allows " + std::to_string(allowed) +
                             " (CL_DEVICE_MAX_PARAMETER_SIZE)" + (double_precision ? "; try --precision float" : "");
            return;
        }
        std::string layout = double_precision ? params_layout_problem<ref_double::SparkleParams, double>(w, program)
                                              : params_layout_problem<ref_float::SparkleParams, float>(w, program);
        if (!layout.empty()) {
            w.report.error = "the device reads the kernels' parameter block otherwise than the host writes it (" +
                             layout + "): its compiler lays the struct out differently";
            return;
        }
        w.kernel = cl::Kernel(program, "bake_texels");
        // The largest power of two <= 64 the kernel allows on this device; 64 divides every chunk.
        size_t limit = w.kernel.getWorkGroupInfo<CL_KERNEL_WORK_GROUP_SIZE>(w.info.device);
        while (w.group_size > 1 && w.group_size > limit) w.group_size /= 2;
        for (auto& b : w.output)
            b = cl::Buffer(w.context, CL_MEM_WRITE_ONLY,
                           size_t(SPK_PLANE_STRIDE(w.max_chunk)) * levels * kChannelCount * sizeof(float));
        w.ready = true;
    } catch (const cl::Error& e) {
        w.report.error = "setup failed: " + describe(e);
    }
}

struct InFlight {
    Chunk chunk;
    int buffer = 0;
    cl::Event read_done;
    float* mapped = nullptr;  // the chunk's results, mapped for reading once read_done completes
};

// Keeps two chunks in flight per device: while the device computes chunk B, chunk A's results
// are mapped (on the transfer queue) and scattered from the map into the planar LUT on the host,
// then unmapped on the kernels' queue, so that the buffer's next kernel runs after it. A map, not
// a read into a host copy: on a CPU device (PoCL) the map is the buffer's own memory and the
// chunk is copied once instead of twice; on a GPU it is the driver's read-back.
// `total` is the number of angular texels (the work units); the LUT has `levels` times as many.
template <class Params>
void run_worker(Worker& w, const Params& params, WorkQueue& work, RateBoard& rates, FloatBuffer& data, size_t total,
                int levels, const BakeOptions& options, std::mutex& progress_mutex, size_t& progress_done) {
    const size_t texel_total = total * levels;
    block_termination_signals();
    std::deque<InFlight> flight;
    int next_buffer = 0;
    Clock::time_point started{};
    bool started_yet = false;
    auto give_back_all = [&] {
        for (auto& f : flight) work.give_back(f.chunk);
        flight.clear();
    };
    try {
        for (;;) {
            while (flight.size() < 2) {
                if (options.cancel && *options.cancel) break;
                double rate = w.report.texels > 0 ? double(w.report.texels) / levels / seconds_since(started) : 0.0;
                Chunk c;
                if (!work.next(c, rate, rates.share(w.slot), flight.empty(), w.max_chunk)) break;
                flight.push_back({c, next_buffer, {}});
                next_buffer ^= 1;
                InFlight& f = flight.back();
                if (w.info.index == options.fail_device && int(w.report.chunks) >= options.fail_after_chunks)
                    throw cl::Error(CL_OUT_OF_RESOURCES, "injected fault: clEnqueueNDRangeKernel");
                if (!started_yet) started = Clock::now(), started_yet = true;
                w.kernel.setArg(0, sizeof(Params), &params);
                w.kernel.setArg(1, w.shape);
                w.kernel.setArg(2, w.output[f.buffer]);
                w.kernel.setArg(3, cl_int(c.first));
                w.kernel.setArg(4, cl_int(c.count));
                size_t global = w.fixed_launch_width ? w.max_chunk : (c.count + kGranule - 1) / kGranule * kGranule;
                // A fixed work-group size: drivers that specialise kernels per launch shape (PoCL
                // does) then compile once, whatever the chunk sizes.
                cl::Event kernel_done;
                w.queue.enqueueNDRangeKernel(w.kernel, cl::NullRange, cl::NDRange(global), cl::NDRange(w.group_size),
                                             nullptr, &kernel_done);
                // On the transfer queue: the next chunk's kernel does not wait for this map. A
                // buffer is only reused once the host has unmapped it (on the kernels' queue).
                std::vector<cl::Event> after_kernel{kernel_done};
                // Up to the last plane's end: its padding would be a GPU's transfer for nothing.
                const size_t floats = size_t(SPK_PLANE_STRIDE(c.count)) * (levels * kChannelCount - 1) + c.count;
                f.mapped = static_cast<float*>(w.transfer.enqueueMapBuffer(
                    w.output[f.buffer], CL_FALSE, CL_MAP_READ, 0, floats * sizeof(float), &after_kernel, &f.read_done));
                w.queue.flush();
                w.transfer.flush();
            }
            if (flight.empty()) break;
            InFlight& f = flight.front();
            f.read_done.wait();
            int status = f.read_done.getInfo<CL_EVENT_COMMAND_EXECUTION_STATUS>();
            if (status < 0) throw cl::Error(status, "chunk failed on the device");
            // A copy: `f` is destroyed by pop_front below, and the progress report after it
            // still needs the chunk (a reference read freed memory once the deque released a block).
            const Chunk c = f.chunk;
            for (int level = 0; level < levels; ++level)
                for (int ch = 0; ch < kChannelCount; ++ch) {
                    const float* src = f.mapped + (size_t(level) * kChannelCount + ch) * SPK_PLANE_STRIDE(c.count);
                    w.non_finite += copy_counting_non_finite(src, c.count,
                                                             data.data() + ch * texel_total + level * total + c.first);
                }
            w.queue.enqueueUnmapMemObject(w.output[f.buffer], f.mapped);
            f.mapped = nullptr;
            w.queue.flush();
            w.report.texels += c.count * levels;
            w.report.chunks += 1;
            w.report.busy_seconds = seconds_since(started);
            rates.set(w.slot, double(w.report.texels) / levels / w.report.busy_seconds);
            work.finished(c);
            flight.pop_front();
            if (options.progress) {
                std::lock_guard<std::mutex> lock(progress_mutex);
                progress_done += c.count * levels;
                options.progress(progress_done, texel_total);
            }
        }
    } catch (const cl::Error& e) {
        w.report.error = describe(e);
        rates.set(w.slot, 0);
        // Every map done (or failed) before its buffer is unmapped; each unmap tried on its own,
        // and the kernels' queue finished whatever they did.
        try {
            w.transfer.finish();
        } catch (const cl::Error&) {
        }
        for (auto& f : flight) {
            if (!f.mapped) continue;
            try {
                w.queue.enqueueUnmapMemObject(w.output[f.buffer], f.mapped);
            } catch (const cl::Error&) {
            }
            f.mapped = nullptr;
        }
        try {
            w.queue.finish();
        } catch (const cl::Error&) {
        }
        give_back_all();
    }
}

// Bytes a field of /proc (kB values: "VmSize:  1234 kB"), or 0 when it is not there.
uint64_t proc_kib_field(const char* file, const char* field) {
    std::FILE* f = std::fopen(file, "r");
    if (!f) return 0;
    char line[256];
    uint64_t value = 0;
    size_t n = std::strlen(field);
    while (std::fgets(line, sizeof line, f))
        if (std::strncmp(line, field, n) == 0 && line[n] == ':') {
            value = std::strtoull(line + n + 1, nullptr, 10) * 1024;
            break;
        }
    std::fclose(f);
    return value;
}

std::string gib(double bytes) {
    char text[32];
    std::snprintf(text, sizeof text, "%.2f GiB", bytes / (1u << 30));
    return text;
}

// Before anything large is allocated: the memory the bake needs (the LUT, each device's two
// chunk buffers and their maps, OpenEXR's write buffers, a margin for the setup and the
// OpenCL driver) against what this process may still use: the room left under RLIMIT_AS and
// RLIMIT_DATA (their soft limits, less what is mapped now) and MemAvailable.
void check_memory(const BakeConfig& c, const std::vector<Worker>& workers) {
    const double lut = double(c.theta_h_res) * c.theta_d_res * c.phi_d_res * c.levels * kChannelCount * sizeof(float);
    double chunks = 0;
    for (const Worker& w : workers) {
        const size_t plane = SPK_PLANE_STRIDE(w.max_chunk);  // whole floats: the division is meant
        chunks += 4.0 * double(plane) * c.levels * kChannelCount * sizeof(float);
    }
    // OpenEXR compresses 16-row ZIP blocks on its threads; 256 rows of every channel in flight, twice.
    const double write = 2.0 * 256 * c.theta_h_res * kChannelCount * sizeof(float) *
                         std::max(1u, std::thread::hardware_concurrency());
    const double margin = 256.0 * (1 << 20);
    const double need = lut + chunks + write + margin;
    double available = std::numeric_limits<double>::infinity();
    std::string limit;
    struct rlimit rl;
    auto consider = [&](double room, const std::string& what) {
        if (room < available) available = room, limit = what;
    };
    if (::getrlimit(RLIMIT_AS, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY)
        consider(double(rl.rlim_cur) - double(proc_kib_field("/proc/self/status", "VmSize")),
                 "the address-space limit (RLIMIT_AS, ulimit -v) of " + gib(double(rl.rlim_cur)) + ", less the " +
                     gib(double(proc_kib_field("/proc/self/status", "VmSize"))) + " mapped now");
    if (::getrlimit(RLIMIT_DATA, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY)
        consider(double(rl.rlim_cur) - double(proc_kib_field("/proc/self/status", "VmData")),
                 "the data limit (RLIMIT_DATA, ulimit -d) of " + gib(double(rl.rlim_cur)) + ", less the " +
                     gib(double(proc_kib_field("/proc/self/status", "VmData"))) + " in use now");
    if (uint64_t mem = proc_kib_field("/proc/meminfo", "MemAvailable"))
        consider(double(mem), "the memory available on this machine (MemAvailable in /proc/meminfo)");
    if (need <= available) return;
    throw BakeError("this bake needs about " + gib(need) + " of memory (the LUT " + gib(lut) +
                    ", the devices' chunk buffers " + gib(chunks) + ", writing " + gib(write) + ", setup and drivers " +
                    gib(margin) + ") but only " + gib(std::max(available, 0.0)) + " is available: " + limit +
                    "; nothing was computed or written. The LUT grows with "
                    "--theta-h-res × --theta-d-res × --phi-d-res × --levels (" +
                    std::to_string(c.theta_h_res) + " × " + std::to_string(c.theta_d_res) + " × " +
                    std::to_string(c.phi_d_res) + " × " + std::to_string(c.levels) +
                    " now): lower them, or raise the limit");
}

// The parameters that most likely drove a channel out of float's range (the probes of
// docs/robustness.md: a very narrow tilt law makes N, P0, mean and var NaN; a tiny source or
// footprint makes the one-sparkle luminance and the variance overflow).
std::vector<const char*> likely_options(int channel) {
    if (channel == SPK_CH_N || channel == SPK_CH_P0)
        return {"tilt-spread", "flake-density", "diameter-mean", "base-texel", "levels"};
    if (channel < SPK_CH_SPARKLE) return {"tilt-spread", "source-diameter", "metal-n", "metal-k", "film-index"};
    if (channel < SPK_CH_QUANTILE)
        return {"base-texel", "source-diameter", "tilt-spread", "flake-density", "diameter-mean"};
    return {"tolerance", "flake-density", "base-texel", "tilt-spread"};
}

// A bake's every value must be finite: a non-finite one is an error naming where it is and the
// options to change, and nothing is returned to be written.
void check_finite(const Lut& lut) {
    NonFiniteValues bad = find_non_finite(lut);
    if (bad.count == 0) return;
    std::string where = describe_texel(lut, bad.texel);
    std::string options;
    for (const char* key : likely_options(bad.channel)) {
        for (const ParamSpec& s : param_specs()) {
            if (key != std::string(s.key)) continue;
            std::string value;
            switch (s.type) {
            case ParamType::Real: value = format_number(lut.config.*s.real_field); break;
            case ParamType::Integer: value = std::to_string(lut.config.*s.int_field); break;
            case ParamType::Choice: value = lut.config.*s.text_field; break;
            case ParamType::Triplet: {
                const auto& v = lut.config.*s.triplet_field;
                value = format_number(v[0]) + " " + format_number(v[1]) + " " + format_number(v[2]);
                break;
            }
            }
            options += (options.empty() ? "--" : ", --") + std::string(key) + " = " + value;
        }
    }
    throw BakeError("the bake computed a non-finite value, channel " + channel_names()[bad.channel] + " = " +
                    format_number(bad.value) + " at texel " + std::to_string(bad.texel) + " (" + where + ")" +
                    (bad.count > 1 ? ", and " + std::to_string(bad.count - 1) + " more non-finite values" : "") +
                    "; nothing was written. These parameters are beyond what the model computes in float "
                    "arithmetic; the likely ones for this channel: " +
                    options);
}

// What a checked request hands on to the phases after it.
struct Request {
    std::vector<DeviceInfo> selected;  // the devices to bake on, in the order selected
    std::string source;                // the kernels' program source
    bool double_precision = false;
    size_t total = 0;  // the work units: angular texels, each carrying every level
    int levels = 0;
};

// The one validation, at the library boundary: the configuration (every problem in one
// BakeError), the devices (some installed, the selection valid) and the kernel source. Hands on
// the selected devices, the source and the shape of the work.
Request validate_request(const BakeConfig& config, const BakeOptions& options) {
    auto errors = validate(config);
    if (!errors.empty()) throw InvalidConfigError(errors);
    auto devices = list_devices();
    if (devices.empty())
        throw BakeError("no OpenCL platform found: install an OpenCL driver (for the CPU: the "
                        "Debian package pocl-opencl-icd) and check `sparkle devices`");
    Request request;
    try {
        request.selected = select_devices(devices, options.devices);
    } catch (const std::invalid_argument& e) {
        throw BakeError(e.what());
    }
    request.double_precision = config.precision == "double";
    try {
        request.source = program_source(options.kernel_dir);
    } catch (const std::exception& e) {
        throw BakeError("--kernel-dir = " + options.kernel_dir + ": " + e.what());
    }
    request.total = size_t(config.theta_h_res) * config.theta_d_res * config.phi_d_res;
    request.levels = config.levels;
    return request;
}

// One worker per selected device with its chunk cap (the platform's, --chunk-texels, the
// device's memory, the bake's size), then the memory check, before anything large is allocated.
// Hands on the workers, none prepared yet.
std::vector<Worker> plan_workers(const BakeConfig& config, const BakeOptions& options, const Request& request) {
    const std::vector<DeviceInfo>& selected = request.selected;
    std::vector<Worker> workers(selected.size());
    for (size_t i = 0; i < selected.size(); ++i) {
        workers[i].info = selected[i];
        workers[i].report.index = selected[i].index;
        workers[i].report.name = selected[i].name;
        bool pocl = selected[i].platform == "Portable Computing Language";
        // PoCL's launches all have the cap's width (kPoclMaxChunk), so a small bake's chunks
        // would run mostly work-items that return at once: there the cap is a sixteenth of each
        // device's share. The default bake's kernels (8192 angular texels, one pthread device):
        // 27 ms at 16384, 18 ms at 1024, 16 ms at 512 (best of 5); 768 x 64 x 32 keeps 16384.
        const size_t share = request.total / (16 * selected.size()) / kGranule * kGranule;
        size_t cap = pocl ? std::min(kPoclMaxChunk, std::max(kMinChunk, share)) : kMaxChunk;
        if (options.chunk_texels) cap = std::max(kGranule, options.chunk_texels / kGranule * kGranule);
        // Each output buffer holds a chunk's every level: at most 64 MiB and a quarter of the
        // device's largest allocation.
        size_t bytes_per_unit = size_t(request.levels) * kChannelCount * sizeof(float);
        size_t memory_cap = std::min<uint64_t>(64u << 20, selected[i].max_allocation / 4) / bytes_per_unit;
        memory_cap = memory_cap > 1040 ? memory_cap - 1040 : 0;  // room for SPK_PLANE_STRIDE's padding
        cap = std::min(cap, std::max(kGranule, memory_cap / kGranule * kGranule));
        workers[i].max_chunk = std::min(cap, (request.total + kGranule - 1) / kGranule * kGranule);
        workers[i].fixed_launch_width = pocl;
    }
    check_memory(config, workers);
    return workers;
}

// The devices build their programs on their threads while this thread computes the shape table
// (`setup`; its failure is rethrown once the builds are done), then each ready device gets the
// shape buffer. A device that cannot run is left out with a warning. Fills report.setup_seconds
// and build_seconds; hands on the setup and how many devices are ready (their rate-board slots
// are 0 to that count).
size_t prepare(std::vector<Worker>& workers, BakeSetup& setup, const BakeConfig& config, const BakeOptions& options,
               const Request& request, BakeReport& report) {
    auto t1 = Clock::now();
    {
        std::vector<std::thread> threads;
        for (Worker& w : workers) {
            if (request.double_precision && !w.info.fp64) {
                w.report.error = "no cl_khr_fp64: cannot run --precision double";
                continue;
            }
            threads.emplace_back(prepare_worker, std::ref(w), request.source, request.double_precision, request.levels,
                                 w.info.index == options.fail_build_device);
        }
        // The shape table is computed on this thread while the devices build their programs.
        auto t_setup = Clock::now();
        std::exception_ptr setup_failure;
        try {
            setup = prepare_bake(config);
        } catch (...) {
            setup_failure = std::current_exception();
        }
        report.setup_seconds = seconds_since(t_setup);
        for (auto& t : threads) t.join();
        if (setup_failure) std::rethrow_exception(setup_failure);
    }
    report.build_seconds = seconds_since(t1);
    for (Worker& w : workers) {
        if (!w.ready) continue;
        try {
            w.shape = cl::Buffer(w.context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                                 setup.shape.values.size() * sizeof(float), (void*)setup.shape.values.data());
        } catch (const cl::Error& e) {
            w.ready = false;
            w.report.error = "setup failed: " + describe(e);
        }
    }
    size_t ready = 0;
    for (Worker& w : workers) {
        if (w.ready) {
            w.slot = ready++;
            continue;
        }
        report.warnings.push_back("device " + std::to_string(w.info.index) + " (" + w.info.name +
                                  ") left out: " + w.report.error);
    }
    return ready;
}

// The LUT's description of itself: its configuration and software, which law of the sum served
// which N (lut.sum_method) and how the source was treated (lut.source_method); a warning for each
// part of the tolerance the shape table does not meet. Leaves lut.data to the computation.
void describe_laws(Lut& lut, const BakeConfig& config, const BakeSetup& setup, BakeReport& report) {
    lut.config = config;
    lut.software = std::string("sparkle ") + kVersion;
    char gaussian[160];
    if (std::isfinite(setup.shape.gaussian_switch_count))
        std::snprintf(gaussian, sizeof gaussian, "2 Gaussian from N = %.4g (worst error there %.2g)",
                      setup.shape.gaussian_switch_count, setup.shape.gaussian_switch_error);
    else
        std::snprintf(gaussian, sizeof gaussian,
                      "2 Gaussian unused (it does not meet the tolerance below this bake's largest N)");
    // Opaque flakes under shared occluders: the table's columns are the simulated law of one
    // visible sparkle at the nodes of Δ (docs/model.md §4).
    const bool simulated = setup.params_double.visible_fraction;
    const char* axis = simulated ? "the separation Delta" : "optical depth";
    char simulated_text[240] = "";
    if (simulated)
        std::snprintf(simulated_text, sizeof simulated_text,
                      ", one sparkle's law that of the visible fraction simulated with %d flakes per node "
                      "(estimated sampling error %.2g of the spread, one standard error)",
                      setup.shape.simulated_flakes, setup.shape.sampling_error);
    char method[1024];
    std::snprintf(method, sizeof method,
                  "per texel, channel `method`: 0 exact compound-Poisson law (lattice FFT, interpolated "
                  "in ln N and %s%s) for N <= %.4g; 1 Cornish-Fisher above (worst quantile error "
                  "there %.2g of the 0.1-0.9 spread); %s; tolerance %.2g; the exact law's own lattice "
                  "error %.2g; every law's quantiles scaled so that their piecewise-linear mean is the exact "
                  "N/(1 - e^-N), the errors above measured after that scaling (the exact rows' scale "
                  "differs from 1 by at most %.2g, at N = %.3g)",
                  axis, simulated_text, setup.shape.switch_count, setup.shape.switch_error, gaussian, config.tolerance,
                  setup.shape.lattice_error, setup.shape.mean_rescale, setup.shape.mean_rescale_count);
    lut.sum_method = method;
    lut.source_method = source_method_text(source_quadrature(config));
    lut.shape = engine_shape_law(setup);
    lut.light = setup.light;
    if (setup.shape.lattice_error > config.tolerance) {
        char text[480];
        if (std::isfinite(setup.shape.lattice_error))
            std::snprintf(text, sizeof text,
                          "--tolerance = %g is not met by the exact law itself at %s %.3g: its "
                          "lattice resolves the sum of a few sparkles to %.2g of the spread only (%s; "
                          "docs/accuracy.md)",
                          config.tolerance, axis, setup.shape.lattice_error_depth, setup.shape.lattice_error,
                          simulated ? "the simulated law's lattice" : "one sparkle's law spans too many decades");
        else
            std::snprintf(text, sizeof text,
                          "--tolerance = %g cannot be verified for the exact law at %s %.3g: no "
                          "lattice of 2^20 points resolves one sparkle's law there (it spans too many "
                          "decades; docs/accuracy.md)",
                          config.tolerance, axis, setup.shape.lattice_error_depth);
        report.warnings.emplace_back(text);
    }
    if (simulated && !(setup.shape.sampling_error <= visible_sampling_target(config.tolerance))) {
        char text[320];
        std::snprintf(text, sizeof text,
                      "--tolerance = %g is not met by the simulated law of one visible sparkle: with %d flakes "
                      "per node (the most) its estimated sampling error is %.2g of the spread, and twice that "
                      "exceeds the tolerance (docs/accuracy.md)",
                      config.tolerance, setup.shape.simulated_flakes, setup.shape.sampling_error);
        report.warnings.emplace_back(text);
    }
    if (setup.shape.switch_error > config.tolerance)
        report.warnings.push_back("--tolerance = " + format_number(config.tolerance) +
                                  " is not met above N = " + format_number(float(setup.shape.switch_count)) +
                                  ", where the exact table ends: Cornish-Fisher's error there is " +
                                  format_number(float(setup.shape.switch_error)));
}

// Sizes `data` for every value and has the `ready` devices' threads pull chunks of it from one
// work queue until none is left (or the bake is cancelled). Fills report.compute_seconds; hands
// on whether every texel was computed.
bool compute(FloatBuffer& data, std::vector<Worker>& workers, size_t ready, const BakeSetup& setup,
             const BakeOptions& options, const Request& request, BakeReport& report) {
    const size_t total = request.total;
    const int levels = request.levels;
    data.resize(setup.texel_count * kChannelCount);  // every value is written below
    WorkQueue work(total);
    RateBoard rates(std::max<size_t>(ready, 1));
    std::mutex progress_mutex;
    size_t progress_done = 0;
    auto t2 = Clock::now();
    {
        std::vector<std::thread> threads;
        for (Worker& w : workers) {
            if (!w.ready) continue;
            threads.emplace_back([&, wp = &w] {
                if (request.double_precision)
                    run_worker(*wp, setup.params_double, work, rates, data, total, levels, options, progress_mutex,
                               progress_done);
                else
                    run_worker(*wp, setup.params_float, work, rates, data, total, levels, options, progress_mutex,
                               progress_done);
            });
        }
        for (auto& t : threads) t.join();
    }
    report.compute_seconds = seconds_since(t2);
    return work.complete();
}

// The devices' reports (a warning for each that failed mid-bake) and lut.devices, handed to the
// caller's report before the bake is judged: interrupted, incomplete (every device failed or
// none could run), or with a non-finite value, it throws BakeError; otherwise the LUT is done.
void collect(Lut& lut, const std::vector<Worker>& workers, size_t ready, bool complete, const BakeOptions& options,
             BakeReport& report, BakeReport* report_out) {
    std::string used;
    for (const Worker& w : workers) {
        if (w.ready && !w.report.error.empty())
            report.warnings.push_back("device " + std::to_string(w.info.index) + " (" + w.info.name +
                                      ") failed mid-bake, its unfinished work went to the others: " + w.report.error);
        if (w.report.texels > 0) used += (used.empty() ? "" : ", ") + w.info.name;
        report.devices.push_back(w.report);
    }
    lut.devices = used;
    if (report_out) *report_out = report;
    if (options.cancel && *options.cancel) throw BakeError("interrupted");
    if (!complete) {
        std::string why;
        for (const auto& w : report.warnings) why += "\n  " + w;
        throw BakeError(ready == 0 ? "no selected OpenCL device could build and run the kernels:" + why
                                   : "every selected OpenCL device failed; no LUT was written:" + why);
    }
    // Every value was counted as its chunk was copied, on the device threads; only a bake that
    // computed a non-finite value scans the LUT, to say where.
    size_t non_finite = 0;
    for (const Worker& w : workers) non_finite += w.non_finite;
    if (non_finite > 0) check_finite(lut);
}

}  // namespace

// The phases in turn; each says above what it does and what it hands on.
Lut bake_given_grid(const BakeConfig& config, const BakeOptions& options, BakeReport* report_out) {
    BakeReport report;
    const Request request = validate_request(config, options);
    std::vector<Worker> workers = plan_workers(config, options, request);
    BakeSetup setup;
    const size_t ready = prepare(workers, setup, config, options, request, report);
    Lut lut;
    describe_laws(lut, config, setup, report);
    const bool complete = compute(lut.data, workers, ready, setup, options, request, report);
    collect(lut, workers, ready, complete, options, report, report_out);
    return lut;
}

Lut bake(const BakeConfig& config, const BakeOptions& options, BakeReport* report_out) {
    // A scene's distances give the levels and the base texel, its camera the pixel angle, its
    // source preset the source diameter (scene_bake_config): validated as given, then baked as
    // derived (which validates again).
    const BakeConfig scene = scene_bake_config(config);
    if (scene.levels != config.levels || scene.base_texel != config.base_texel ||
        scene.pixel_angle != config.pixel_angle || scene.source_diameter != config.source_diameter) {
        const std::vector<std::string> problems = validate(config);
        if (!problems.empty()) throw InvalidConfigError(problems);
    }
    if (scene.interp_tolerance > 0) return bake_to_interp_tolerance(scene, options, report_out);
    return bake_given_grid(scene, options, report_out);
}

}  // namespace sparkle
