#include "sparkle/baker.hpp"

#include <pthread.h>

#include <algorithm>
#include <csignal>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <sstream>
#include <thread>

#include "sparkle/bake_setup.hpp"
#include "sparkle/opencl_runtime.hpp"
#include "sparkle/version.hpp"

namespace sparkle {
namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t) {
    return std::chrono::duration<double>(Clock::now() - t).count();
}

struct Chunk {
    size_t first = 0, count = 0;
};

// Devices pull chunks of the flattened texel range from one cursor; a failed device's chunk goes
// back to the front, and a device only stops when nothing is left and nothing is in flight.
class WorkQueue {
public:
    WorkQueue(size_t total, size_t chunk) : total_(total), chunk_(chunk) {}
    bool next(Chunk& c) {
        std::unique_lock<std::mutex> lock(mutex_);
        for (;;) {
            if (!requeued_.empty()) {
                c = requeued_.front();
                requeued_.pop_front();
                ++in_flight_;
                return true;
            }
            if (cursor_ < total_) {
                c = {cursor_, std::min(chunk_, total_ - cursor_)};
                cursor_ += c.count;
                ++in_flight_;
                return true;
            }
            if (in_flight_ == 0) return false;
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
    size_t total_, chunk_, cursor_ = 0, done_ = 0;
    int in_flight_ = 0;
    std::deque<Chunk> requeued_;
};

struct Worker {
    DeviceInfo info;
    DeviceReport report;
    cl::Context context;
    cl::CommandQueue queue;
    cl::Kernel kernel;
    cl::Buffer shape, output;
    bool ready = false;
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

// Context, queue and program of one device; a build failure leaves the worker not ready with the
// build log in its report.
void prepare_worker(Worker& w, const std::string& source, bool double_precision,
                    const ShapeTable& shape, size_t chunk) {
    block_termination_signals();
    try {
        w.context = cl::Context(w.info.device);
        w.queue = cl::CommandQueue(w.context, w.info.device);
        cl::Program program(w.context, source);
        try {
            program.build({w.info.device}, build_options(double_precision).c_str());
        } catch (const cl::BuildError& e) {
            auto logs = e.getBuildLog();
            std::string log;
            for (const auto& entry : logs) log += entry.second;
            w.report.error = "program build failed: " + log;
            return;
        } catch (const cl::Error& e) {
            std::string log = program.getBuildInfo<CL_PROGRAM_BUILD_LOG>(w.info.device);
            w.report.error = "program build failed: " + describe(e) + "\n" + log;
            return;
        }
        w.kernel = cl::Kernel(program, "bake_texels");
        w.shape = cl::Buffer(w.context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                             shape.values.size() * sizeof(float), (void*)shape.values.data());
        w.output = cl::Buffer(w.context, CL_MEM_WRITE_ONLY, chunk * kChannelCount * sizeof(float));
        w.ready = true;
    } catch (const cl::Error& e) {
        w.report.error = "setup failed: " + describe(e);
    }
}

template <class Params>
void run_worker(Worker& w, const Params& params, WorkQueue& work, std::vector<float>& data,
                size_t total, const BakeOptions& options, std::mutex& progress_mutex,
                size_t& progress_done) {
    block_termination_signals();
    std::vector<float> staging;
    Chunk c;
    while (work.next(c)) {
        if (options.cancel && *options.cancel) {
            work.give_back(c);
            return;
        }
        auto start = Clock::now();
        try {
            if (w.info.index == options.fail_device && int(w.report.chunks) >= options.fail_after_chunks)
                throw cl::Error(CL_OUT_OF_RESOURCES, "injected fault: clEnqueueNDRangeKernel");
            w.kernel.setArg(0, sizeof(Params), &params);
            w.kernel.setArg(1, w.shape);
            w.kernel.setArg(2, w.output);
            w.kernel.setArg(3, cl_int(c.first));
            w.kernel.setArg(4, cl_int(c.count));
            size_t global = (c.count + 63) / 64 * 64;
            w.queue.enqueueNDRangeKernel(w.kernel, cl::NullRange, cl::NDRange(global), cl::NullRange);
            staging.resize(c.count * kChannelCount);
            w.queue.enqueueReadBuffer(w.output, CL_TRUE, 0, staging.size() * sizeof(float),
                                      staging.data());
        } catch (const cl::Error& e) {
            w.report.error = describe(e);
            work.give_back(c);
            return;
        }
        for (int ch = 0; ch < kChannelCount; ++ch)
            std::copy(staging.begin() + ch * c.count, staging.begin() + (ch + 1) * c.count,
                      data.begin() + ch * total + c.first);
        w.report.busy_seconds += seconds_since(start);
        w.report.texels += c.count;
        w.report.chunks += 1;
        work.finished(c);
        if (options.progress) {
            std::lock_guard<std::mutex> lock(progress_mutex);
            progress_done += c.count;
            options.progress(progress_done, total);
        }
    }
}

}  // namespace

Lut bake(const BakeConfig& config, const BakeOptions& options, BakeReport* report_out) {
    BakeReport report;
    auto errors = validate(config);
    if (!errors.empty()) {
        std::string all;
        for (const auto& e : errors) all += (all.empty() ? "" : "\n") + e;
        throw BakeError(all);
    }
    auto t0 = Clock::now();
    auto devices = list_devices();
    if (devices.empty())
        throw BakeError("no OpenCL platform found: install an OpenCL driver (for the CPU: the "
                        "Debian package pocl-opencl-icd) and check `sparkle devices`");
    std::vector<DeviceInfo> selected;
    try {
        selected = select_devices(devices, options.devices);
    } catch (const std::invalid_argument& e) {
        throw BakeError(e.what());
    }
    bool double_precision = config.precision == "double";
    std::string source;
    try {
        source = program_source(options.kernel_dir);
    } catch (const std::exception& e) {
        throw BakeError("--kernel-dir = " + options.kernel_dir + ": " + e.what());
    }
    BakeSetup setup = prepare_bake(config);
    report.setup_seconds = seconds_since(t0);

    size_t total = setup.texel_count;
    size_t chunk = options.chunk_texels;
    if (chunk == 0) chunk = std::clamp<size_t>(total / (8 * selected.size()) / 64 * 64, 1024, 65536);

    std::vector<Worker> workers(selected.size());
    for (size_t i = 0; i < selected.size(); ++i) {
        workers[i].info = selected[i];
        workers[i].report.index = selected[i].index;
        workers[i].report.name = selected[i].name;
    }
    auto t1 = Clock::now();
    {
        std::vector<std::thread> threads;
        for (Worker& w : workers) {
            if (double_precision && !w.info.fp64) {
                w.report.error = "no cl_khr_fp64: cannot run --precision double";
                continue;
            }
            threads.emplace_back(prepare_worker, std::ref(w), std::cref(source), double_precision,
                                 std::cref(setup.shape), chunk);
        }
        for (auto& t : threads) t.join();
    }
    report.build_seconds = seconds_since(t1);
    for (Worker& w : workers)
        if (!w.ready)
            report.warnings.push_back("device " + std::to_string(w.info.index) + " (" + w.info.name +
                                      ") left out: " + w.report.error);

    Lut lut;
    lut.config = config;
    lut.software = std::string("sparkle ") + kVersion;
    lut.data.assign(total * kChannelCount, 0.0f);
    WorkQueue work(total, chunk);
    std::mutex progress_mutex;
    size_t progress_done = 0;
    auto t2 = Clock::now();
    {
        std::vector<std::thread> threads;
        for (Worker& w : workers) {
            if (!w.ready) continue;
            if (double_precision)
                threads.emplace_back([&, wp = &w] {
                    run_worker(*wp, setup.params_double, work, lut.data, total, options,
                               progress_mutex, progress_done);
                });
            else
                threads.emplace_back([&, wp = &w] {
                    run_worker(*wp, setup.params_float, work, lut.data, total, options,
                               progress_mutex, progress_done);
                });
        }
        for (auto& t : threads) t.join();
    }
    report.compute_seconds = seconds_since(t2);
    std::string used;
    for (Worker& w : workers) {
        if (w.ready && !w.report.error.empty())
            report.warnings.push_back("device " + std::to_string(w.info.index) + " (" + w.info.name +
                                      ") failed mid-bake, its work was re-queued: " + w.report.error);
        if (w.report.texels > 0) used += (used.empty() ? "" : ", ") + w.info.name;
        report.devices.push_back(w.report);
    }
    lut.devices = used;
    if (report_out) *report_out = report;
    if (options.cancel && *options.cancel) throw BakeError("interrupted");
    if (!work.complete()) {
        std::string why;
        for (const auto& w : report.warnings) why += "\n  " + w;
        throw BakeError("every selected OpenCL device failed; no LUT was written:" + why);
    }
    return lut;
}

}  // namespace sparkle
