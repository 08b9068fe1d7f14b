// SPDX-License-Identifier: Apache-2.0
#include "sparkle/flake_simulator.hpp"

#include <algorithm>
#include <stdexcept>
#include <cmath>
#include <thread>

#include "sparkle/bake_setup.hpp"
#include "sparkle/opencl_runtime.hpp"

namespace sparkle {
namespace {

using Params = ref_double::SparkleParams;
using Setup = ref_double::FlakeSimSetup;

// The cone of flake normals that can send the eye ray into the source: the reflected direction
// moves by about twice the normal's deviation inside the resin and by a factor up to
// n·cos θ'/cos θ ≤ n... on leaving it, so normals more than ~ρ/(2n cos α) from h' never hit; the
// cone takes three times that (tests check that hits stay well inside it).
double cone_half_angle(double source_radius, double n, double cos_alpha) {
    return std::min(0.5, 3 * source_radius / (2 * n * cos_alpha));
}

// ∫_cone p(m) dω over the normals of the upper hemisphere: Gauss–Legendre in the polar angle
// (fixed 16-point rule on [0, c]) times 64 azimuths; p is smooth on the cone's scale.
double cone_probability(const Params& p, const double axis[3], double c) {
    static const double x[8] = {0.0950125098376374, 0.2816035507792589, 0.4580167776572274, 0.6178762444026438,
                                0.7554044083550030, 0.8656312023878318, 0.9445750230732326, 0.9894009349916499};
    static const double w[8] = {0.1894506104550685, 0.1826034150449236, 0.1691565193950025, 0.1495959888165767,
                                0.1246289712555339, 0.0951585116824928, 0.0622535239386479, 0.0271524594117541};
    double t1[3], t2[3];
    ref_double::spk_orthonormal_frame(axis, t1, t2);
    double sum = 0;
    for (int i = 0; i < 16; ++i) {
        double xi = i < 8 ? -x[7 - i] : x[i - 8], wi = i < 8 ? w[7 - i] : w[i - 8];
        double theta = 0.5 * c * (xi + 1);
        for (int k = 0; k < 64; ++k) {
            double phi = 2 * M_PI * (k + 0.5) / 64;
            double m[3];
            for (int d = 0; d < 3; ++d)
                m[d] = std::cos(theta) * axis[d] + std::sin(theta) * (std::cos(phi) * t1[d] + std::sin(phi) * t2[d]);
            if (m[2] <= 0) continue;
            double beta = std::atan2(std::sqrt(m[0] * m[0] + m[1] * m[1]), m[2]);
            sum += wi * 0.5 * c * std::sin(theta) * (2 * M_PI / 64) * ref_double::spk_tilt_density(&p, beta);
        }
    }
    return sum;
}

// Everything a texel's simulation needs for one (light, view) pair and level.
Setup make_setup(const BakeConfig& config, const Params& p, const double l[3], const double v[3], int level,
                 unsigned seed, const FlakeSimOptions& options) {
    double n = config.resin_index;
    auto g = ref_double::spk_geometry(n, l[0], l[1], l[2], v[0], v[1], v[2]);
    double li[3] = {l[0] / n, l[1] / n, g.cos_li}, vi[3] = {v[0] / n, v[1] / n, g.cos_vi};
    double h[3] = {li[0] + vi[0], li[1] + vi[1], li[2] + vi[2]};
    double hl = std::sqrt(h[0] * h[0] + h[1] * h[1] + h[2] * h[2]);
    Setup s{};
    for (int d = 0; d < 3; ++d) s.l[d] = l[d], s.v[d] = v[d], s.cone_axis[d] = h[d] / hl;
    double rho = config.source_diameter * M_PI / 360;
    double c = cone_half_angle(rho, n, g.cos_alpha);
    s.cone_versine = 2 * std::sin(c / 2) * std::sin(c / 2);
    s.source_chord2 = 4 * std::sin(rho / 2) * std::sin(rho / 2);
    s.footprint = level_footprint(config, level);
    s.cone_flakes = config.flake_density * s.footprint * cone_probability(p, s.cone_axis, c);
    s.cone_density_max = ref_double::spk_tilt_density(&p, std::max(0.0, g.beta - c));
    s.irradiance_per_radiance = M_PI * std::sin(rho) * std::sin(rho) * l[2];
    s.diameter_mean = config.diameter_mean * 1e-3;
    s.diameter_spread = config.diameter_spread * 1e-3;
    s.seed = seed;

    const OccluderOverrides& o = options.occluders;
    double H = config.layer_thickness * 1e-3;
    s.occluders_per_area = o.per_area.value_or(config.flake_density);
    s.occluder_top = o.top.value_or(0.0);
    s.occluder_bottom = o.bottom.value_or(o.top ? s.occluder_top : H);
    double tilt = o.tilt_spread.value_or(config.tilt_spread);
    s.clear_coat = o.clear_coat.value_or(0.0);
    if (!(s.clear_coat >= 0)) throw std::invalid_argument("flake simulation: clear coat out of range");
    if (!(s.occluders_per_area >= 0) || !(s.occluder_bottom >= s.occluder_top) || !(tilt >= 0 && tilt < 90) ||
        options.disc_points < 1)
        throw std::invalid_argument("flake simulation: occluder overrides out of range");
    s.occluder_diameter_max = (config.diameter_mean + 6 * config.diameter_spread) * 1e-3;
    s.occluder_tilt_sigma = tilt * M_PI / 180;
    double var = s.occluder_tilt_sigma * s.occluder_tilt_sigma;
    s.occluder_tilt_cut = tilt > 0 ? -std::expm1(-(M_PI / 2) * (M_PI / 2) / (2 * var)) : 0.0;
    s.occlusion = options.occlusion == Occlusion::Analytic ? SPK_SIM_ANALYTIC
                  : options.occlusion == Occlusion::Shared ? SPK_SIM_SHARED
                                                           : SPK_SIM_INDEPENDENT;
    s.disc_points = options.disc_points;
    return s;
}

// The float copy of a setup (the kernel's argument).
ref_float::FlakeSimSetup to_float(const Setup& d) {
    ref_float::FlakeSimSetup f{};
    for (int i = 0; i < 3; ++i) f.l[i] = float(d.l[i]), f.v[i] = float(d.v[i]), f.cone_axis[i] = float(d.cone_axis[i]);
    f.cone_versine = float(d.cone_versine);
    f.source_chord2 = float(d.source_chord2);
    f.cone_flakes = float(d.cone_flakes);
    f.cone_density_max = float(d.cone_density_max);
    f.irradiance_per_radiance = float(d.irradiance_per_radiance);
    f.footprint = float(d.footprint);
    f.diameter_mean = float(d.diameter_mean);
    f.diameter_spread = float(d.diameter_spread);
    f.occluders_per_area = float(d.occluders_per_area);
    f.occluder_top = float(d.occluder_top);
    f.occluder_bottom = float(d.occluder_bottom);
    f.occluder_diameter_max = float(d.occluder_diameter_max);
    f.occluder_tilt_sigma = float(d.occluder_tilt_sigma);
    f.occluder_tilt_cut = float(d.occluder_tilt_cut);
    f.clear_coat = float(d.clear_coat);
    f.occluder_reach_tan = float(d.occluder_reach_tan);
    f.seed = d.seed;
    f.occlusion = d.occlusion;
    f.disc_points = d.disc_points;
    return f;
}

// The simulation needs no shape table.
template <class P>
P flat_params(const BakeConfig& config) {
    ShapeTable flat;
    flat.n_count = flat.depth_count = 1;
    return make_params<P>(config, flat);
}

void resize(FlakeSimulation& sim, unsigned texels) {
    sim.luminance.resize(texels);
    sim.sparkles.resize(texels);
    sim.visible.resize(texels);
    sim.transmitted.resize(texels);
}

// One texel's outputs (SPK_SIM_*) into the simulation's record.
void store(FlakeSimulation& sim, unsigned t, const double* out) {
    sim.luminance[t] = {out[SPK_SIM_LUMINANCE], out[SPK_SIM_LUMINANCE + 1], out[SPK_SIM_LUMINANCE + 2]};
    sim.sparkles[t] = int(out[SPK_SIM_SPARKLES]);
    sim.visible[t] = int(out[SPK_SIM_VISIBLE]);
    sim.transmitted[t] = out[SPK_SIM_TRANSMITTED];
}

}  // namespace

ref_double::SparkleParams flake_sim_params(const BakeConfig& config) { return flat_params<Params>(config); }

ref_double::FlakeSimSetup flake_sim_setup(const BakeConfig& config, const double l[3], const double v[3], int level,
                                          unsigned seed, const FlakeSimOptions& options) {
    return make_setup(config, flake_sim_params(config), l, v, level, seed, options);
}

FlakeSimulation simulate_flakes(const BakeConfig& config, const double l[3], const double v[3], int level,
                                unsigned texels, unsigned seed, const FlakeSimOptions& options) {
    Params p = flat_params<Params>(config);
    Setup s = make_setup(config, p, l, v, level, seed, options);
    FlakeSimulation sim;
    resize(sim, texels);
    sim.cone_flakes = s.cone_flakes;
    unsigned workers = std::max(1u, std::thread::hardware_concurrency());
    std::vector<double> largest(workers, 0.0);
    std::vector<long> truncated(workers, 0);
    std::vector<std::thread> threads;
    for (unsigned w = 0; w < workers; ++w)
        threads.emplace_back([&, w] {
            for (unsigned t = w; t < texels; t += workers) {
                double out[SPK_SIM_OUTPUTS];
                ref_double::spk_simulate_texel(&p, &s, t, out);
                store(sim, t, out);
                largest[w] = std::max(largest[w], out[SPK_SIM_HIT_ANGLE]);
                truncated[w] += long(out[SPK_SIM_TRUNCATED]);
            }
        });
    for (auto& t : threads) t.join();
    sim.largest_hit_fraction = *std::max_element(largest.begin(), largest.end());
    for (long n : truncated) sim.truncated += n;
    return sim;
}

}  // namespace sparkle

namespace sparkle {

// The same simulation as an OpenCL kernel (float) on the first device `devices` selects: one
// work-item per texel, the same counter-based random numbers.
FlakeSimulation simulate_flakes_opencl(const BakeConfig& config, const double l[3], const double v[3], int level,
                                       unsigned texels, unsigned seed, const std::vector<std::string>& devices,
                                       const FlakeSimOptions& options) {
    auto chosen = select_devices(list_devices(), devices);
    if (chosen.empty()) throw std::runtime_error("no OpenCL device for the flake simulation");
    const cl::Device& device = chosen.front().device;
    Params pd = flat_params<Params>(config);
    Setup sd = make_setup(config, pd, l, v, level, seed, options);
    auto pf = flat_params<ref_float::SparkleParams>(config);
    ref_float::FlakeSimSetup sf = to_float(sd);

    cl::Context context(device);
    cl::CommandQueue queue(context, device);
    cl::Program program = build_program(context, device, flake_sim_source(), false, "flake simulation");
    cl::Kernel kernel(program, "simulate_flakes");
    cl::Buffer out(context, CL_MEM_WRITE_ONLY, size_t(texels) * SPK_SIM_OUTPUTS * sizeof(float));
    kernel.setArg(0, sizeof(pf), &pf);
    kernel.setArg(1, sizeof(sf), &sf);
    kernel.setArg(2, out);
    kernel.setArg(3, cl_int(0));
    kernel.setArg(4, cl_int(texels));
    queue.enqueueNDRangeKernel(kernel, cl::NullRange, cl::NDRange((size_t(texels) + 63) / 64 * 64), cl::NDRange(64));
    std::vector<float> host(size_t(texels) * SPK_SIM_OUTPUTS);
    queue.enqueueReadBuffer(out, CL_TRUE, 0, host.size() * sizeof(float), host.data());

    FlakeSimulation sim;
    sim.cone_flakes = sd.cone_flakes;
    resize(sim, texels);
    for (unsigned t = 0; t < texels; ++t) {
        double values[SPK_SIM_OUTPUTS];
        for (int c = 0; c < SPK_SIM_OUTPUTS; ++c) values[c] = host[c * size_t(texels) + t];
        store(sim, t, values);
        sim.largest_hit_fraction = std::max(sim.largest_hit_fraction, values[SPK_SIM_HIT_ANGLE]);
        sim.truncated += long(values[SPK_SIM_TRUNCATED]);
    }
    return sim;
}

}  // namespace sparkle
