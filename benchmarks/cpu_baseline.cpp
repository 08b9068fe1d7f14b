// SPDX-License-Identifier: Apache-2.0
// The OpenCL bake against a plain C++ port of the same per-texel maths (kernels/sparkle_model.h
// compiled on the host, OpenMP over angular texels, -O3 -march=native -ffp-contract=off), in
// alternating rounds on one grid: texels/s of each, the ratio, the FLOPs per texel (counted by
// running the model on a counting float, flop_count.hpp), and the fraction of the CPU's FP32 peak
// and of its memory bandwidth (both measured here: an FMA loop, a streaming write).
//
// Usage: cpu_baseline [TH,TD,PD,LEVELS] [ROUNDS]   (default 768,64,32,10 and 3)
// Prints a Markdown report on stdout.
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "flop_count.hpp"
#include "sparkle/bake_setup.hpp"
#include "sparkle/baker.hpp"
#include "sparkle/model.hpp"

namespace flop_count {
using real = Counted;
#include "sparkle_model.h"
}  // namespace flop_count

using namespace sparkle;
using Clock = std::chrono::steady_clock;

namespace {

double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// The bake's per-texel work as the kernel bake_texels does it (kernels/bake.cl): the angular
// moments once, then every level, into the LUT's planar layout data[channel·texels + texel],
// texel = level·per_level + angular index.
template <class Params, class Real, class Angular, class Shared, class Level>
void bake_on_host(const BakeSetup& s, const Params& p, float* out, Angular angular, Shared shared_of, Level level) {
    const size_t per_level = s.texels_per_level, texels = s.texel_count;
    const int levels = s.config.levels;
    const float* shape = s.shape.values.data();
#pragma omp parallel for schedule(dynamic, 256)
    for (size_t a = 0; a < per_level; ++a) {
        Real base[SPK_CH_QUANTILE], depth[3], light, values[SPK_CHANNELS];
        const int source = angular(&p, int(a), base, depth, &light);
        auto shared = shared_of(&p, depth);
        for (int lv = 0; lv < levels; ++lv) {
            level(&p, shape, base, source, lv, light, &shared, values);
            for (int c = 0; c < SPK_CHANNELS; ++c)
                out[size_t(c) * texels + size_t(lv) * per_level + a] = float(values[c]);
        }
    }
}

void bake_float(const BakeSetup& s, float* data) {
    bake_on_host<ref_float::SparkleParams, float>(s, s.params_float, data, ref_float::spk_angular_moments,
                                                  ref_float::spk_level_shared, ref_float::spk_level_statistics_shared);
}
void bake_double(const BakeSetup& s, float* data) {
    bake_on_host<ref_double::SparkleParams, double>(s, s.params_double, data, ref_double::spk_angular_moments,
                                                    ref_double::spk_level_shared,
                                                    ref_double::spk_level_statistics_shared);
}

// Operations per texel of the float model, counted on the default grid's every texel.
flop_count::Tally count_operations(const BakeConfig& grid, double& texels) {
    BakeConfig c = grid;
    c.theta_h_res = 64, c.theta_d_res = 16, c.phi_d_res = 8;
    const BakeSetup s = prepare_bake(c);
    flop_count::SparkleParams p{};
    const auto& f = s.params_float;
#define SPK_COPY_REAL(name, count) \
    for (int e = 0; e < (count); ++e) ((flop_count::Counted*)&p.name)[e] = ((const float*)&f.name)[e];
#define SPK_COPY_PLAIN(name, count) std::memcpy(&p.name, &f.name, sizeof f.name);
    SPK_PARAMS_REALS(SPK_COPY_REAL)
    SPK_PARAMS_FLOATS(SPK_COPY_PLAIN)
    SPK_PARAMS_INTS(SPK_COPY_PLAIN)
#undef SPK_COPY_REAL
#undef SPK_COPY_PLAIN
    flop_count::tally = {};
    flop_count::Counted base[SPK_CH_QUANTILE], depth[3], light, values[SPK_CHANNELS];
    for (size_t a = 0; a < s.texels_per_level; ++a) {
        const int source = flop_count::spk_angular_moments(&p, int(a), base, depth, &light);
        flop_count::SparkleSumShared shared = flop_count::spk_level_shared(&p, depth);
        for (int lv = 0; lv < c.levels; ++lv)
            flop_count::spk_level_statistics_shared(&p, s.shape.values.data(), base, source, lv, light, &shared,
                                                    values);
    }
    texels = double(s.texel_count);
    return flop_count::tally;
}

// FP32 FMA throughput of all threads: independent accumulators the compiler vectorises.
double fma_peak_flops() {
    constexpr int kLanes = 64, kIterations = 1 << 22;
    double best = 0;
    for (int round = 0; round < 3; ++round) {
        const auto t0 = Clock::now();
        double sink = 0;
#pragma omp parallel reduction(+ : sink)
        {
            float acc[kLanes], x = 1.0000001f, y = 0.9999999f;
            for (int k = 0; k < kLanes; ++k) acc[k] = float(k) * 1e-3f;
            for (int i = 0; i < kIterations; ++i) {
#pragma omp simd
                for (int k = 0; k < kLanes; ++k) acc[k] = std::fma(acc[k], x, y);
            }
            for (float a : acc) sink += a;
        }
        const double flops = 2.0 * kLanes * double(kIterations) * omp_get_max_threads();
        best = std::max(best, flops / seconds_since(t0));
        if (sink == 42) std::puts("");
    }
    return best;
}

// Streaming write bandwidth of all threads into a 1 GiB buffer (touched first, so no page faults).
double write_bandwidth() {
    const size_t n = size_t(1) << 28;
    std::vector<float> buffer(n, 1.0f);
    double best = 0;
    for (int round = 0; round < 3; ++round) {
        const auto t0 = Clock::now();
#pragma omp parallel for schedule(static)
        for (size_t i = 0; i < n; ++i) buffer[i] = float(i & 1023);
        best = std::max(best, double(n * sizeof(float)) / seconds_since(t0));
    }
    return best;
}

struct Spread {
    double median, min, max;
};
Spread spread(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    const size_t m = v.size();
    return {m % 2 ? v[m / 2] : 0.5 * (v[m / 2 - 1] + v[m / 2]), v.front(), v.back()};
}

}  // namespace

int main(int argc, char** argv) {
    setenv("OCL_ICD_VENDORS", "/etc/OpenCL/vendors/pocl.icd", 0);
    BakeConfig c;
    c.theta_h_res = 768, c.theta_d_res = 64, c.phi_d_res = 32, c.levels = 10;
    if (argc > 1 && std::sscanf(argv[1], "%d,%d,%d,%d", &c.theta_h_res, &c.theta_d_res, &c.phi_d_res, &c.levels) != 4) {
        std::fprintf(stderr, "cpu_baseline: expected TH,TD,PD,LEVELS, got %s\n", argv[1]);
        return 2;
    }
    const int rounds = argc > 2 ? std::max(1, std::atoi(argv[2])) : 3;
    if (const std::vector<std::string> problems = validate(c); !problems.empty()) {
        for (const std::string& p : problems) std::fprintf(stderr, "cpu_baseline: %s\n", p.c_str());
        return 2;
    }
    const BakeSetup setup = prepare_bake(c);
    const double texels = double(setup.texel_count);
    bake(BakeConfig{});  // warm: the kernels built, the caches read

    std::vector<double> t_cl, t_float, t_double, t_fresh;
    std::vector<float> host(setup.texel_count * kChannelCount);
    double max_rel_float = 0, max_rel_double = 0, codes_float = 0, codes_double = 0;
    for (int r = 0; r < rounds; ++r) {
        BakeReport report;
        Lut lut = bake(c, {}, &report);
        t_cl.push_back(report.compute_seconds);
        auto t0 = Clock::now();
        bake_float(setup, host.data());
        t_float.push_back(seconds_since(t0));
        {
            // As the bake does: into a LUT allocated for it (its pages touched first here).
            t0 = Clock::now();
            FloatBuffer fresh(setup.texel_count * kChannelCount);
            bake_float(setup, fresh.data());
            t_fresh.push_back(seconds_since(t0));
        }
        // Per channel, the largest difference as a fraction of the channel's largest magnitude,
        // over the texels whose law of the sum and source treatment agree; those codes (which flip
        // where float and double fall on two sides of a switch) as the share of texels that differ.
        auto compare = [&](double& worst, double& codes) {
            const size_t n = setup.texel_count;
            std::vector<char> same(n, 1);
            size_t differ = 0;
            for (int ch : {SPK_CH_METHOD, SPK_CH_SOURCE})
                for (size_t i = 0; i < n; ++i)
                    if (same[i] && host[size_t(ch) * n + i] != lut.data[size_t(ch) * n + i]) {
                        same[i] = 0;
                        ++differ;
                    }
            codes = double(differ) / texels;
            for (int ch = 0; ch < kChannelCount; ++ch) {
                if (ch == SPK_CH_METHOD || ch == SPK_CH_SOURCE) continue;
                double range = 0, difference = 0;
                for (size_t i = 0; i < n; ++i) {
                    const size_t at = size_t(ch) * n + i;
                    range = std::max(range, double(std::fabs(lut.data[at])));
                    if (same[i]) difference = std::max(difference, double(std::fabs(host[at] - lut.data[at])));
                }
                if (range > 0) worst = std::max(worst, difference / range);
            }
        };
        if (r == 0) compare(max_rel_float, codes_float);
        t0 = Clock::now();
        bake_double(setup, host.data());
        t_double.push_back(seconds_since(t0));
        if (r == 0) compare(max_rel_double, codes_double);
    }
    double counted_texels = 0;
    const flop_count::Tally ops = count_operations(c, counted_texels);
    const double add = double(ops.add) / counted_texels, mul = double(ops.mul) / counted_texels,
                 div = double(ops.div) / counted_texels;
    const double flops = add + mul + div;
    const double peak = fma_peak_flops(), bandwidth = write_bandwidth();
    const double bytes_per_texel = double(kChannelCount) * sizeof(float);

    const Spread cl = spread(t_cl), fl = spread(t_float), db = spread(t_double), fr = spread(t_fresh);
    std::printf("Grid %d x %d x %d x %d = %.0f texels, %d alternating rounds, %d OpenMP threads.\n\n", c.theta_h_res,
                c.theta_d_res, c.phi_d_res, c.levels, texels, rounds, omp_get_max_threads());
    std::printf("| bake | median s | min – max s | texels/s | OpenCL ÷ this |\n|---|---|---|---|---|\n");
    auto row = [&](const char* name, const Spread& s) {
        std::printf("| %s | %.3f | %.3f – %.3f | %.3g | %.2f |\n", name, s.median, s.min, s.max, texels / s.median,
                    s.median / cl.median);
    };
    row("OpenCL (every device of OCL_ICD_VENDORS; PoCL unless set), float: the kernels' compute time", cl);
    row("C++ port, OpenMP, float, into a buffer it reuses (its pages touched before)", fl);
    row("C++ port, OpenMP, float, into a LUT allocated for it, as the OpenCL bake's", fr);
    row("C++ port, OpenMP, double", db);
    std::printf("\nOpenCL ÷ best CPU baseline, as a speed: **%.2f×** (the baseline %s).\n",
                std::min(fl.median, db.median) / cl.median,
                fl.median <= db.median ? "in float, into a reused buffer" : "in double");
    std::printf("OpenCL ÷ the float port writing a new LUT, the same work as the bake's: **%.2f×**.\n",
                fr.median / cl.median);
    // The machine's speed drifts between rounds (a VM: by tens of percent within minutes); a round's
    // bakes run back to back, so the ratio within each round is steadier than the ratio of medians.
    std::vector<double> per_round_reused, per_round_fresh;
    for (size_t r = 0; r < t_cl.size(); ++r) {
        per_round_reused.push_back(std::min(t_float[r], t_double[r]) / t_cl[r]);
        per_round_fresh.push_back(t_fresh[r] / t_cl[r]);
    }
    const Spread rr = spread(per_round_reused), rf = spread(per_round_fresh);
    std::printf("Within each round (the same machine state): OpenCL ÷ the faster port into a reused buffer median "
                "%.2f× (%.2f – %.2f), ÷ the float port into a new LUT median %.2f× (%.2f – %.2f).\n",
                rr.median, rr.min, rr.max, rf.median, rf.min, rf.max);
    std::printf("The port against the OpenCL LUT: largest difference in any channel, as a fraction of that "
                "channel's largest value, %.3g (float), %.3g (double; the kernels compute in float), over the "
                "texels whose law of the sum and source treatment agree; texels where they differ: %.2g (float), "
                "%.2g (double).\n\n",
                max_rel_float, max_rel_double, codes_float, codes_double);
    std::printf("Operations per texel, counted on the float model over the 64 x 16 x 8 x %d grid (every "
                "texel; the angular part shared by the levels): %.1f add/sub, %.1f mul, %.1f div (%.1f "
                "arithmetic FLOPs), %.1f compares and fmin/fmax; calls: %.2f sqrt, %.2f exp/expm1/erfc, %.2f "
                "log, %.2f sin/cos, %.2f asin/acos/atan2.\n",
                c.levels, add, mul, div, flops, double(ops.compare) / counted_texels, double(ops.sqrt) / counted_texels,
                double(ops.exp) / counted_texels, double(ops.log) / counted_texels, double(ops.trig) / counted_texels,
                double(ops.inverse_trig) / counted_texels);
    std::printf("FP32 peak measured by an FMA loop on every thread: %.1f GFLOP/s; streaming write bandwidth: %.1f "
                "GB/s.\n",
                peak * 1e-9, bandwidth * 1e-9);
    auto share = [&](const char* name, const Spread& s) {
        const double rate = texels / s.median;
        std::printf("- %s: %.2f GFLOP/s arithmetic = %.2f %% of that peak; %.0f B written per texel at %.2f GB/s "
                    "= %.1f %% of that bandwidth\n",
                    name, rate * flops * 1e-9, 100 * rate * flops / peak, bytes_per_texel,
                    rate * bytes_per_texel * 1e-9, 100 * rate * bytes_per_texel / bandwidth);
    };
    share("OpenCL", cl);
    share("C++ port, float (reused buffer)", fl);
    share("C++ port, float (new LUT)", fr);
    share("C++ port, double", db);
    return 0;
}
