// SPDX-License-Identifier: Apache-2.0
// Google Benchmark of the library: the default bake with its LUT write, the shape table alone, and
// a heavy compute-only bake for the multi-device scaling (run it under POCL_DEVICES=basic and
// POCL_DEVICES="basic basic" with POCL_MAX_PTHREAD_COUNT=1; benchmarks/run.sh does).
//
// Kernel cache: every bake() creates its contexts and builds the program again. PoCL keeps the
// compiled kernels in POCL_CACHE_DIR, so only the very first bake of an empty cache compiles
// (about 0.6 s of build plus the first launch's specialisation); every later one finds them. Each
// bake benchmark does one untimed warm-up bake before its first repetition, so every repetition
// measures a warm kernel cache. The cold cost is what benchmarks/run.sh times with the CLI on an
// empty cache.
//
// Counters (seconds per iteration, from the bake report): setup_s (the shape table, computed while
// the programs build), build_s (contexts, program build, buffers, and the setup it overlaps),
// compute_s (the kernels and the read-back), other_s (the rest of bake(): validation, device
// listing, the LUT allocation and the report), write_s (write_lut).
// BM_HeavyBake adds, per device d: share_d<d> (fraction of texels), chunks_d<d>, busy_d<d> (time
// from its first launch to its last finished chunk).
#include <benchmark/benchmark.h>

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "sparkle/bake_setup.hpp"
#include "sparkle/baker.hpp"
#include "sparkle/lut.hpp"
#include "sparkle/opencl_runtime.hpp"

namespace {

using namespace sparkle;
using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// theta-h-res 768, theta-d-res 64, phi-d-res 32, levels 10: 15.7 M texels (1.6 M angular work
// items), about 4 s on one single-threaded PoCL "basic" device of the 2-core development machine
// (3.3 s of kernels), and a 1.95 GB LUT in memory. SPARKLE_BENCH_HEAVY="TH,TD,PD,LEVELS"
// overrides it.
BakeConfig heavy_config() {
    BakeConfig c;
    c.theta_h_res = 768;
    c.theta_d_res = 64;
    c.phi_d_res = 32;
    c.levels = 10;
    if (const char* s = std::getenv("SPARKLE_BENCH_HEAVY")) {
        int th, td, pd, lv;
        if (std::sscanf(s, "%d,%d,%d,%d", &th, &td, &pd, &lv) == 4)
            c.theta_h_res = th, c.theta_d_res = td, c.phi_d_res = pd, c.levels = lv;
        else std::fprintf(stderr, "SPARKLE_BENCH_HEAVY=%s ignored: expected TH,TD,PD,LEVELS\n", s);
    }
    return c;
}

std::string temp_lut_path() {
    return (std::filesystem::temp_directory_path() / ("sparkle-bench-" + std::to_string(getpid()) + ".exr")).string();
}

// One untimed default bake per process, so that PoCL's kernel cache is warm before timing.
bool warm_up(benchmark::State& state) {
    static bool done = false;
    static std::string error;
    if (!done) {
        done = true;
        try {
            bake(BakeConfig{});
        } catch (const std::exception& e) {
            error = e.what();
        }
    }
    if (!error.empty()) state.SkipWithError(("warm-up bake failed: " + error).c_str());
    return error.empty();
}

struct Totals {
    double setup = 0, build = 0, compute = 0, other = 0, write = 0;
    std::vector<DeviceReport> devices;  // summed over iterations
    size_t texels = 0;

    void add(const BakeReport& r, double bake_seconds) {
        setup += r.setup_seconds;
        build += r.build_seconds;
        compute += r.compute_seconds;
        other += bake_seconds - r.build_seconds - r.compute_seconds;  // setup runs during the build
        if (devices.size() < r.devices.size()) devices.resize(r.devices.size());
        for (size_t i = 0; i < r.devices.size(); ++i) {
            devices[i].texels += r.devices[i].texels;
            devices[i].chunks += r.devices[i].chunks;
            devices[i].busy_seconds += r.devices[i].busy_seconds;
        }
    }
    void report(benchmark::State& state, bool per_device) const {
        using benchmark::Counter;
        state.counters["setup_s"] = Counter(setup, Counter::kAvgIterations);
        state.counters["build_s"] = Counter(build, Counter::kAvgIterations);
        state.counters["compute_s"] = Counter(compute, Counter::kAvgIterations);
        state.counters["other_s"] = Counter(other, Counter::kAvgIterations);
        if (write > 0) state.counters["write_s"] = Counter(write, Counter::kAvgIterations);
        double busy = build + compute + other;  // the bake() calls' wall time (setup is inside build)
        if (busy > 0) state.counters["texels_per_s"] = double(texels) / busy;
        if (!per_device) return;
        size_t all = 0;
        for (const auto& d : devices) all += d.texels;
        state.counters["devices"] = double(devices.size());
        for (size_t i = 0; i < devices.size(); ++i) {
            std::string n = std::to_string(i);
            state.counters["share_d" + n] = all ? double(devices[i].texels) / all : 0.0;
            state.counters["chunks_d" + n] = Counter(double(devices[i].chunks), Counter::kAvgIterations);
            state.counters["busy_d" + n] = Counter(devices[i].busy_seconds, Counter::kAvgIterations);
        }
    }
};

// The library's share of `make bake`: bake() of the default configuration and write_lut to a
// temporary file, without process start (the CLI's own time is measured by benchmarks/run.sh).
void BM_DefaultBake(benchmark::State& state) {
    if (!warm_up(state)) return;
    const BakeConfig config;
    const std::string path = temp_lut_path();
    Totals totals;
    for (auto _ : state) {
        BakeReport report;
        auto t0 = Clock::now();
        Lut lut;
        try {
            lut = bake(config, {}, &report);
        } catch (const std::exception& e) {
            state.SkipWithError(e.what());
            break;
        }
        double bake_seconds = seconds_since(t0);
        auto t1 = Clock::now();
        write_lut(path, lut);
        totals.write += seconds_since(t1);
        totals.add(report, bake_seconds);
        totals.texels += lut.texel_count();
    }
    std::error_code ec;
    std::filesystem::remove(path, ec);
    totals.report(state, false);
}

// write_lut of the default LUT with each codec of `sparkle bake --compression` (the range: 0 zip,
// 1 zips, 2 rle, 3 none): the write's time, and the file's size as the counter `bytes`.
void BM_WriteLut(benchmark::State& state) {
    if (!warm_up(state)) return;
    static const Lut lut = bake(BakeConfig{});
    const auto codec = LutCompression(state.range(0));
    const std::string path = temp_lut_path();
    for (auto _ : state) write_lut(path, lut, nullptr, {}, codec);
    std::error_code ec;
    state.counters["bytes"] = double(std::filesystem::file_size(path, ec));
    state.SetLabel(compression_name(codec));
    std::filesystem::remove(path, ec);
}

// The host-side setup alone: paint laws, kernel parameters and the shape table.
void BM_ShapeTable(benchmark::State& state) {
    const BakeConfig config;
    for (auto _ : state) {
        BakeSetup setup = prepare_bake(config);
        benchmark::DoNotOptimize(setup.shape.values.data());
        benchmark::ClobberMemory();
    }
}

// A compute-only bake heavy enough to take seconds on one single-threaded device: its time under
// one and two equal devices gives the scheduler's speed-up and parallel efficiency.
void BM_HeavyBake(benchmark::State& state) {
    if (!warm_up(state)) return;
    const BakeConfig config = heavy_config();
    Totals totals;
    for (auto _ : state) {
        BakeReport report;
        auto t0 = Clock::now();
        Lut lut;
        try {
            lut = bake(config, {}, &report);
        } catch (const std::exception& e) {
            state.SkipWithError(e.what());
            break;
        }
        totals.add(report, seconds_since(t0));
        benchmark::DoNotOptimize(lut.data.data());
        totals.texels += lut.texel_count();
        // Freeing the LUT (about 0.05 s for 2 GB) is not the bake's work.
        state.PauseTiming();
        lut = Lut{};
        state.ResumeTiming();
    }
    totals.report(state, true);
}

double stat_min(const std::vector<double>& v) { return *std::min_element(v.begin(), v.end()); }
double stat_max(const std::vector<double>& v) { return *std::max_element(v.begin(), v.end()); }

BENCHMARK(BM_DefaultBake)
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true)
    ->ComputeStatistics("min", stat_min)
    ->ComputeStatistics("max", stat_max);
BENCHMARK(BM_WriteLut)
    ->DenseRange(0, 3)
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true)
    ->ComputeStatistics("min", stat_min)
    ->ComputeStatistics("max", stat_max);
BENCHMARK(BM_ShapeTable)
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true)
    ->ComputeStatistics("min", stat_min)
    ->ComputeStatistics("max", stat_max);
// BM_HeavyBake is registered in main: one bake per repetition (each takes seconds), as many
// repetitions as SPARKLE_BENCH_HEAVY_REPS says (default 5; benchmarks/run.sh runs 1 at a time,
// alternating one and two devices, so that a slow spell of the machine hits both alike).
int heavy_repetitions() {
    const char* s = std::getenv("SPARKLE_BENCH_HEAVY_REPS");
    int n = s ? std::atoi(s) : 5;
    return n >= 1 ? n : 5;
}

}  // namespace

int main(int argc, char** argv) {
    // PoCL only, like the tests, unless the caller chose otherwise.
    setenv("OCL_ICD_VENDORS", "/etc/OpenCL/vendors/pocl.icd", 0);
    benchmark::Initialize(&argc, argv);
    if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
    try {
        std::string names;
        for (const auto& d : list_devices()) names += (names.empty() ? "" : "; ") + d.name;
        benchmark::AddCustomContext("opencl_devices", names.empty() ? "(none)" : names);
    } catch (const std::exception& e) {
        benchmark::AddCustomContext("opencl_devices", std::string("(error: ") + e.what() + ")");
    }
    const char* pocl = std::getenv("POCL_DEVICES");
    benchmark::AddCustomContext("POCL_DEVICES", pocl ? pocl : "(unset)");
    int reps = heavy_repetitions();
    auto* heavy = benchmark::RegisterBenchmark("BM_HeavyBake", BM_HeavyBake)
                      ->UseRealTime()
                      ->Unit(benchmark::kMillisecond)
                      ->Iterations(1)
                      ->Repetitions(reps);
    if (reps > 1)
        heavy->ReportAggregatesOnly(true)->ComputeStatistics("min", stat_min)->ComputeStatistics("max", stat_max);
    BakeConfig h = heavy_config();
    benchmark::AddCustomContext("heavy_config", std::to_string(h.theta_h_res) + "x" + std::to_string(h.theta_d_res) +
                                                    "x" + std::to_string(h.phi_d_res) + "x" + std::to_string(h.levels));
    benchmark::RunSpecifiedBenchmarks();
    benchmark::Shutdown();
    return 0;
}
