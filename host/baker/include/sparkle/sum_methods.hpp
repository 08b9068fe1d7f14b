// SPDX-License-Identifier: Apache-2.0
// Every law of a texel's sparkle sum (kernels/sparkle_model.h and kernels/sum_reference.h) at
// arbitrary points (N, Hκ), on an OpenCL device in float or double and on the host in double:
// what the accuracy and cost map (docs/accuracy.md) and the tests compare against the exact law.
#pragma once
#include <array>
#include <memory>
#include <string>
#include <vector>

#include "sparkle/config.hpp"
#include "sparkle/model.hpp"
#include "sparkle/shape_table.hpp"

namespace sparkle {

// SPK_SUM_* by name: "exact-table", "cornish-fisher", "gaussian", "panjer", "monte-carlo".
const char* sum_method_name(int method);
constexpr int kSumMethodCount = 5;

struct SumPoint {
    double count = 0, depth = 0;  // N and the optical depth Hκ
};
using SumQuantiles = std::array<double, kQuantileCount>;

struct SumMethodOptions {
    int lattice_max = 8192;          // Panjer's lattice and Monte Carlo's samples, reals per point
    int samples = 4096;              // Monte Carlo: sums per point
    double lattice_step_min = 0.02;  // Panjer: finest lattice step, mean sparkles (the FFT's own)
    unsigned seed = 1;
};

// The paint's laws as the kernels take them: params (size moments, quantile levels; the shape
// table's geometry when `table` is given) and the reference setup. One sparkle's law is the
// paint's size law at the point's optical depth, Y = s·e^{−zκ}/<e^{−zκ}>, whatever the
// configuration's occlusion (a table given must have optical-depth columns, not a shared-occlusion
// metal bake's columns over Δ).
struct SumMethodInputs {
    ref_double::SparkleParams params{};
    ref_double::SumReferenceSetup setup{};
    ref_float::SparkleParams params_float{};
    ref_float::SumReferenceSetup setup_float{};
    std::vector<double> cdf_integral;  // one sparkle's exact law (SparkleLaw::integral)
    std::vector<float> table;          // shape table values (empty: no table)
};
SumMethodInputs sum_method_inputs(const BakeConfig& config, const ShapeTable* table, const SumMethodOptions& options);

// The host's double-precision evaluation of one method at one point (single-threaded).
SumQuantiles sum_quantiles_host(const SumMethodInputs& inputs, int method, SumPoint point, unsigned point_index = 0);

// One method at many points on an OpenCL device; `seconds` is the kernel's own time (profiling
// events), the cost column of the map.
class SumMethodKernels {
public:
    // The first device `devices` selects; double precision needs cl_khr_fp64 (throws otherwise).
    SumMethodKernels(const SumMethodInputs& inputs, bool double_precision,
                     const std::vector<std::string>& devices = {"all"});
    SumMethodKernels(const SumMethodKernels&) = delete;
    SumMethodKernels& operator=(const SumMethodKernels&) = delete;
    ~SumMethodKernels();
    struct Result {
        std::vector<SumQuantiles> quantiles;
        double seconds = 0;
    };
    Result evaluate(int method, const std::vector<SumPoint>& points);
    std::string device_name() const;

private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace sparkle
