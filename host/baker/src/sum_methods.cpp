// SPDX-License-Identifier: Apache-2.0
#include "sparkle/sum_methods.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "sparkle/bake_setup.hpp"
#include "sparkle/opencl_runtime.hpp"
#include "sparkle/paint_laws.hpp"

namespace sparkle {

const char* sum_method_name(int method) {
    switch (method) {
    case SPK_SUM_EXACT_TABLE: return "exact-table";
    case SPK_SUM_CORNISH_FISHER: return "cornish-fisher";
    case SPK_SUM_GAUSSIAN: return "gaussian";
    case SPK_SUM_PANJER: return "panjer";
    case SPK_SUM_MONTE_CARLO: return "monte-carlo";
    default: return "unknown";
    }
}

namespace {

template <class Setup>
Setup make_reference_setup(const SparkleLaw& law, const SumMethodOptions& o) {
    using R = decltype(Setup{}.diameter_mean);
    const auto& l = law.setup;
    Setup s{};
    s.diameter_mean = R(l.diameter_mean);
    s.diameter_spread = R(l.diameter_spread);
    s.diameter_cut = R(l.diameter_cut);
    s.cdf_log_min = R(l.cdf_log_min);
    s.cdf_log_step = R(l.cdf_log_step);
    s.cdf_count = l.cdf_count;
    s.cdf_log_origin = R(l.cdf_log_origin);
    s.cdf_origin_index = l.cdf_origin_index;
    s.lattice_step_min = R(o.lattice_step_min);
    s.lattice_max = o.lattice_max;
    s.samples = std::min(o.samples, o.lattice_max);
    s.seed = o.seed;
    return s;
}

}  // namespace

SumMethodInputs sum_method_inputs(const BakeConfig& config, const ShapeTable* table, const SumMethodOptions& options) {
    if (options.lattice_max < 64) throw std::invalid_argument("lattice_max must be at least 64");
    ShapeTable flat;
    flat.n_count = flat.depth_count = 1;
    flat.values.assign(kQuantileCount, 1.0f);
    const ShapeTable& t = table ? *table : flat;
    SumMethodInputs in;
    in.params = make_params<ref_double::SparkleParams>(config, t);
    in.params_float = make_params<ref_float::SparkleParams>(config, t);
    // The harness's laws are the paint's size law at an optical depth Hκ (SumPoint::depth); the
    // simulated visible-fraction law of a shared-occlusion bake, whose coordinate is Δ, is not one.
    in.params.visible_fraction = in.params_float.visible_fraction = 0;
    SparkleLaw law = sparkle_law(DiameterLaw(config.diameter_mean * 1e-3, config.diameter_spread * 1e-3));
    in.setup = make_reference_setup<ref_double::SumReferenceSetup>(law, options);
    in.setup_float = make_reference_setup<ref_float::SumReferenceSetup>(law, options);
    in.cdf_integral = law.integral;
    in.table = t.values;
    return in;
}

SumQuantiles sum_quantiles_host(const SumMethodInputs& in, int method, SumPoint point, unsigned index) {
    std::vector<double> scratch(size_t(in.setup.lattice_max));
    SumQuantiles q{};
    ref_double::spk_sum_by_method(&in.params, &in.setup, method, in.table.data(), in.cdf_integral.data(), point.count,
                                  point.depth, index, scratch.data(), q.data());
    return q;
}

struct SumMethodKernels::Impl {
    SumMethodInputs inputs;
    bool double_precision;
    DeviceInfo info;
    cl::Context context;
    cl::CommandQueue queue;
    cl::Program program;
    cl::Kernel kernel;
};

SumMethodKernels::SumMethodKernels(const SumMethodInputs& inputs, bool double_precision,
                                   const std::vector<std::string>& devices)
    : impl_(std::make_unique<Impl>()) {
    auto chosen = select_devices(list_devices(), devices);
    if (chosen.empty()) throw std::runtime_error("no OpenCL device for the sum methods");
    Impl& m = *impl_;
    m.inputs = inputs;
    m.double_precision = double_precision;
    m.info = chosen.front();
    if (double_precision && !m.info.fp64)
        throw std::runtime_error(m.info.name + " has no cl_khr_fp64: the double-precision methods cannot run");
    m.context = cl::Context(m.info.device);
    m.queue = cl::CommandQueue(m.context, m.info.device, CL_QUEUE_PROFILING_ENABLE);
    m.program = build_program(m.context, m.info.device, sum_methods_source(), double_precision, "sum-method");
    m.kernel = cl::Kernel(m.program, "sum_quantiles");
}

SumMethodKernels::~SumMethodKernels() = default;

std::string SumMethodKernels::device_name() const { return impl_->info.name; }

SumMethodKernels::Result SumMethodKernels::evaluate(int method, const std::vector<SumPoint>& points) {
    Impl& m = *impl_;
    Result result;
    if (points.empty()) return result;
    size_t n = points.size(), real_size = m.double_precision ? sizeof(double) : sizeof(float);
    std::vector<float> flat(2 * n);
    for (size_t i = 0; i < n; ++i) flat[2 * i] = float(points[i].count), flat[2 * i + 1] = float(points[i].depth);
    const auto& in = m.inputs;
    cl::Buffer table(m.context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, in.table.size() * sizeof(float),
                     const_cast<float*>(in.table.data()));
    std::vector<float> integral_float(in.cdf_integral.begin(), in.cdf_integral.end());
    void* integral = m.double_precision ? (void*)in.cdf_integral.data() : (void*)integral_float.data();
    cl::Buffer atoms(m.context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, in.cdf_integral.size() * real_size, integral);
    cl::Buffer pts(m.context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, flat.size() * sizeof(float), flat.data());
    bool needs_scratch = method == SPK_SUM_PANJER || method == SPK_SUM_MONTE_CARLO;
    cl::Buffer scratch(m.context, CL_MEM_READ_WRITE,
                       (needs_scratch ? n * size_t(in.setup.lattice_max) : 1) * real_size);
    cl::Buffer out(m.context, CL_MEM_WRITE_ONLY, n * kQuantileCount * sizeof(float));
    if (m.double_precision) {
        m.kernel.setArg(0, sizeof(in.params), &in.params);
        m.kernel.setArg(1, sizeof(in.setup), &in.setup);
    } else {
        m.kernel.setArg(0, sizeof(in.params_float), &in.params_float);
        m.kernel.setArg(1, sizeof(in.setup_float), &in.setup_float);
    }
    m.kernel.setArg(2, table);
    m.kernel.setArg(3, atoms);
    m.kernel.setArg(4, pts);
    m.kernel.setArg(5, scratch);
    m.kernel.setArg(6, out);
    m.kernel.setArg(7, cl_int(method));
    m.kernel.setArg(8, cl_int(n));
    cl::Event done;
    m.queue.enqueueNDRangeKernel(m.kernel, cl::NullRange, cl::NDRange(n), cl::NullRange, nullptr, &done);
    std::vector<float> host(n * kQuantileCount);
    m.queue.enqueueReadBuffer(out, CL_TRUE, 0, host.size() * sizeof(float), host.data());
    result.seconds = (done.getProfilingInfo<CL_PROFILING_COMMAND_END>() -
                      done.getProfilingInfo<CL_PROFILING_COMMAND_START>()) *
                     1e-9;
    result.quantiles.resize(n);
    for (size_t i = 0; i < n; ++i)
        for (int k = 0; k < kQuantileCount; ++k) result.quantiles[i][k] = host[i * kQuantileCount + k];
    return result;
}

}  // namespace sparkle
