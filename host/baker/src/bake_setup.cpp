// SPDX-License-Identifier: Apache-2.0
#include "sparkle/bake_setup.hpp"

#include "sparkle/cache_file.hpp"
#include "sparkle/version.hpp"
#include "sparkle/visible_fraction.hpp"
#include "sparkle/visible_fraction_store.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <type_traits>

namespace sparkle {
namespace {

constexpr double kWavelengths[3] = {650.0, 550.0, 450.0};
constexpr double kRec709Luminance[3] = {0.2126, 0.7152, 0.0722};

// The lattice step of the simulated laws of one visible sparkle (units of its mean): the shape
// table's columns are these laws, whole on the lattice (compound_poisson_quantiles_of_lattice),
// whose error is about proportional to the step: 0.0017 of the spread at 0.01 (the default paint),
// within a quarter of the default tolerance; tighter tolerances get a proportionally finer step.
double visible_law_step(double tolerance) { return 0.01 * std::min(1.0, tolerance / 0.01); }

// The simulated visible fractions and, per node, the law of one visible sparkle.
struct VisibleLaws {
    VisibleFractionTable table;
    std::vector<VisibleSparkleLaw> laws;
};

// They depend on the paint alone, and make_params runs for both precisions (and for probes):
// computed once per paint, kept for the process (shared: a cache that forgets old paints does not
// pull them from under a caller still using them) and on disk (visible_fraction_store.hpp).
// refine > 1: refine × (SPK_HIDDEN_NODES − 1) + 1 nodes of the same flakes, for checks between the
// bake's (exact_sum_quantiles). The simulation's sampling error is held to half the tolerance
// (as estimated: a standard error, so that twice it is within the tolerance).
std::shared_ptr<const VisibleLaws> visible_laws_of(const BakeConfig& c, const DiameterLaw& diameters,
                                                   double area_factor, double separation_max, int refine = 1) {
    static std::mutex mutex;
    static std::map<std::array<double, 9>, std::shared_ptr<const VisibleLaws>> cache;
    const double step = visible_law_step(c.tolerance);
    std::array<double, 9> key{c.diameter_mean, c.diameter_spread, c.flake_density, c.layer_thickness,
                              area_factor,     separation_max,    double(refine),  step,
                              c.tolerance};
    std::lock_guard<std::mutex> lock(mutex);
    auto found = cache.find(key);
    if (found != cache.end()) return found->second;
    if (cache.size() > 64) cache.clear();  // long-lived processes that bake many paints
    auto made = std::make_shared<VisibleLaws>();
    VisibleLaws& v = *made;
    const int nodes = refine * (SPK_HIDDEN_NODES - 1) + 1;
    v.table = bake_visible_fraction_table(diameters, c.flake_density, c.layer_thickness * 1e-3, area_factor,
                                          separation_max, visible_sampling_target(c.tolerance), step,
                                          refine > 1 ? nodes : 0, visible_fraction_cache_dir());
    v.laws.resize(nodes);
    std::vector<std::thread> threads;
    const int workers = std::max(1, std::min(nodes, int(std::thread::hardware_concurrency())));
    threads.reserve(workers);
    for (int w = 0; w < workers; ++w)
        threads.emplace_back([&, w] {
            for (int k = w; k < nodes; k += workers) v.laws[k] = visible_sparkle_law(diameters, v.table, k, step);
        });
    for (auto& t : threads) t.join();
    return cache[key] = made;
}

}  // namespace

std::vector<double> exact_sum_quantiles(const BakeConfig& c, double coordinate, double count, int refine) {
    DiameterLaw diameters(c.diameter_mean * 1e-3, c.diameter_spread * 1e-3);
    std::vector<double> levels(quantile_levels().begin(), quantile_levels().end());
    if (c.flake_kind == "metal" && c.occlusion == "shared") {
        double area_factor = tilt_mean_cosine(c.tilt_spread * M_PI / 180.0);
        double separation_max = 2 / std::sqrt(c.resin_index * c.resin_index - 1);
        std::shared_ptr<const VisibleLaws> laws = visible_laws_of(c, diameters, area_factor, separation_max,
                                                                  std::max(1, refine));
        const VisibleLaws& v = *laws;
        int nodes = int(v.laws.size());
        int k = std::clamp(int(std::lround(coordinate / separation_max * (nodes - 1))), 0, nodes - 1);
        return compound_poisson_quantiles_of_lattice(v.laws[k].masses, v.laws[k].step, count, levels);
    }
    return compound_poisson_quantiles(sparkle_law(diameters), coordinate, count, levels);
}

// §3's small-source formula takes p constant over the disk. Over a disk of radius ρ the tilt
// law's relative change is ~ (ρ/2σ)² (a fortunate normal moves by about ρ/2 when the source
// direction moves by ρ), and the formula's relative error at the peak about half of that: the
// bake-wide figure `inspect` reports. Per texel the kernels estimate it from the curvature of the
// integrand (spk_small_source_error) and integrate the disk where it exceeds kSourceErrorMax (or
// everywhere when the peak's figure exceeds kSourceEstimateTrusted), with rings and azimuths that
// resolve σ/2 across it.
SourceQuadrature source_quadrature(const BakeConfig& c) {
    double rho = c.source_diameter * M_PI / 360, sigma = c.tilt_spread * M_PI / 180;
    SourceQuadrature q;
    q.small_source_error = 0.5 * (rho / (2 * sigma)) * (rho / (2 * sigma));
    q.rings = std::clamp(int(std::ceil(4 * rho / sigma)) + 4, 4, 48);
    q.azimuths = 2 * q.rings + 8;
    return q;
}

std::string source_method_text(const SourceQuadrature& source) {
    char text[360];
    if (source.small_source_error > kSourceEstimateTrusted)
        std::snprintf(text, sizeof text,
                      "per texel, channel `source`: 1 the disk integrated with %d rings x %d azimuths at every "
                      "texel (the small-source formula's estimated error at the specular peak, %.2g, is beyond "
                      "where its per-texel estimate is trusted, %.2g)",
                      source.rings, source.azimuths, source.small_source_error, kSourceEstimateTrusted);
    else
        std::snprintf(text, sizeof text,
                      "per texel, channel `source`: 0 small-source formula where its estimated relative error "
                      "on N is at most %.2g (%.2g at the specular peak), 1 the disk integrated with %d rings x "
                      "%d azimuths elsewhere",
                      kSourceErrorMax, source.small_source_error, source.rings, source.azimuths);
    return text;
}

// The parameters travel as one kernel argument. OpenCL 1.2 guarantees 1024 bytes for all of a
// kernel's arguments together: bake_texels's are the block, two buffers and two ints, 1000 + 24
// bytes in double (prepare_worker checks each device's CL_DEVICE_MAX_PARAMETER_SIZE against
// them, and says so where it is smaller).
static_assert(sizeof(ref_double::SparkleParams) + 2 * sizeof(uint64_t) + 2 * sizeof(int32_t) <= 1024,
              "bake_texels's arguments beyond CL_DEVICE_MAX_PARAMETER_SIZE's minimum");

namespace {
// Opaque flakes under shared occluders: per node of Δ the hidden fraction and the visible law's
// moments 2–4 (SparkleParams::visible_law); empty for other paints.
std::vector<float> visible_law_moments(const BakeConfig& c) {
    if (c.flake_kind != "metal" || c.occlusion != "shared") return {};
    DiameterLaw diameters(c.diameter_mean * 1e-3, c.diameter_spread * 1e-3);
    double area_factor = tilt_mean_cosine(c.tilt_spread * M_PI / 180.0);
    double separation_max = 2 / std::sqrt(c.resin_index * c.resin_index - 1);
    std::shared_ptr<const VisibleLaws> laws = visible_laws_of(c, diameters, area_factor, separation_max);
    std::vector<float> moments(4 * size_t(SPK_HIDDEN_NODES));
    for (int k = 0; k < SPK_HIDDEN_NODES; ++k) {
        moments[4 * size_t(k)] = float(laws->laws[k].hidden);
        for (int j = 0; j < 3; ++j) moments[4 * size_t(k) + 1 + j] = float(laws->laws[k].moment[2 + j]);
    }
    return moments;
}

// Opaque flakes under shared occluders: the table of <V>(Δ) that spk_shared_visibility reads,
// values from the panels of spk_visibility_moments, slopes in u by central differences (one-sided
// at the ends) a 64th of a node apart. It spans the separations of the LUT's texels too, whose
// refracted directions beyond the critical cone reach 2θ_c from the normal (l' at θ_h' + θ_d',
// v' at θ_d' − θ_h' on the other side: Δ up to tan 2θ_c, 8.9 at n = 1.5, where Δ_max is 1.8;
// 28 % of the default grid's texels lie beyond Δ_max), 2θ_c capped at 85°. Kept only if the table, read as the kernels read it (its floats), is within 5e-6
// relative of the panels at every interval's quarter points (the panels themselves are held to
// 2e-5 of a fine quadrature, test_model); otherwise the panels serve.
void set_shared_visibility_table(ref_double::SparkleParams& p, const BakeConfig& c, double separation_max) {
    constexpr int kNodes = SPK_VISIBILITY_NODES;
    const double theta_c = std::asin(1 / c.resin_index);
    const double reach = std::fmax(separation_max, std::tan(std::fmin(2 * theta_c, 85 * M_PI / 180)));
    const double scale = std::fmin(0.5 * c.diameter_mean / c.layer_thickness, reach);
    const double range = std::log1p(reach / scale);
    auto panels = [&](double u) {
        double mean = 0, second = 0;
        ref_double::spk_visibility_moments(&p, 1, 1, scale * std::expm1(u * range), &mean, &second);
        return mean;
    };
    const double h = 1.0 / (kNodes - 1), e = h / 64;
    for (int k = 0; k < kNodes; ++k) {
        const double u = k * h;
        const double slope = k == 0            ? (-3 * panels(0) + 4 * panels(e) - panels(2 * e)) / (2 * e)
                             : k == kNodes - 1 ? (3 * panels(1) - 4 * panels(1 - e) + panels(1 - 2 * e)) / (2 * e)
                                               : (panels(u + e) - panels(u - e)) / (2 * e);
        p.visibility_table[2 * size_t(k)] = float(panels(u));
        p.visibility_table[2 * size_t(k) + 1] = float(slope);
    }
    p.visibility_max = reach;
    p.visibility_scale = scale;
    p.visibility_log_range = range;
    double worst = 0;
    for (int k = 0; k + 1 < kNodes; ++k)
        for (double f : {0.25, 0.5, 0.75}) {
            const double u = (k + f) * h, direct = panels(u);
            const double table = ref_double::spk_shared_visibility(&p, scale * std::expm1(u * range));
            const double error = std::fabs(table / direct - 1);
            if (!(error <= worst)) worst = error;  // a NaN stays, and refuses the table
        }
    if (!(worst <= 5e-6)) p.visibility_max = 0;
}

// How params_with fills the shared occluders' <V>(Δ) table: built (in double; float parameters
// round the double ones' table, or `built`'s, double parameters of the same configuration), or
// left out by probes that read neither occlusion nor the sum (visibility_max 0: the panels).
struct VisibilityTableSource {
    const ref_double::SparkleParams* built = nullptr;
    bool skip = false;
};

// make_params with the visible law's moments given (from the cache of prepare_bake's tables).
template <class Params>
Params params_with(const BakeConfig& c, const ShapeTable& shape, const std::vector<float>& visible_law,
                   VisibilityTableSource table = {}) {
    using R = decltype(Params{}.resin_index);
    DiameterLaw diameters(c.diameter_mean * 1e-3, c.diameter_spread * 1e-3);  // mm
    double sigma = c.tilt_spread * M_PI / 180.0;
    Params p{};
    p.flakes_per_area = R(c.flake_density);
    p.mean_flake_area = R(diameters.mean_area());
    p.layer_thickness = R(c.layer_thickness * 1e-3);
    p.resin_index = R(c.resin_index);
    p.tilt_density_norm = R(1.0 / tilt_normalisation(sigma));
    p.inv_two_tilt_var = R(1.0 / (2 * sigma * sigma));
    bool metal = c.flake_kind == "metal";
    for (int i = 0; i < 3; ++i) {
        p.metal_eta[i] = R(c.metal_n[i]);
        p.metal_kappa[i] = R(c.metal_k[i]);
        p.wavelength_nm[i] = R(kWavelengths[i]);
        p.luminance_weight[i] = R(metal ? 1.0 / 3.0 : kRec709Luminance[i]);
    }
    p.film_index = R(c.film_index);
    p.film_thickness_nm = R(c.film_thickness);
    p.source_solid_angle = R(source_solid_angle(c.source_diameter));
    double rho = c.source_diameter * M_PI / 360;
    p.source_versine = R(2 * std::sin(rho / 2) * std::sin(rho / 2));
    SourceQuadrature quadrature = source_quadrature(c);
    p.source_rings = quadrature.rings;
    p.source_azimuths = quadrature.azimuths;
    // The stencil's estimate is second order in ρ/σ; beyond ρ = 0.28σ (a peak estimate of 0.01)
    // it is not trusted and every texel integrates the disk.
    p.source_error_max = R(quadrature.small_source_error <= kSourceEstimateTrusted ? kSourceErrorMax : -1.0);
    for (int k = 0; k <= 4; ++k) p.size_moment[k] = R(diameters.size_moment(k));
    p.base_footprint = R(level_footprint(c, 0));
    p.shape_log_n_min = R(shape.log_n_min);
    p.shape_log_n_step = R(shape.log_n_step);
    p.shape_depth_min = R(shape.depth_min);
    p.shape_depth_step = R(shape.depth_step);
    p.gaussian_switch_count = R(shape.gaussian_switch_count);
    // Shared occlusion (§4): the occluders' mean projected area factor and the overlap table over
    // x = zΔ up to HΔ_max, Δ_max = 2/√(n² − 1) (both refracted ways at the critical angle, opposite
    // azimuths), or only up to the largest diameter, beyond which Ω is constant.
    double area_factor = tilt_mean_cosine(sigma);
    double separation_max = 2 / std::sqrt(c.resin_index * c.resin_index - 1);
    double top = std::sqrt(area_factor) * diameters.quantile(1 - 1e-9);
    double x_max = std::fmin(c.layer_thickness * 1e-3 * separation_max, top);
    std::vector<double> overlap = overlap_table(diameters, area_factor, x_max, SPK_OVERLAP_NODES);
    p.projected_area_factor = R(area_factor);
    p.overlap_step = R(x_max / (SPK_OVERLAP_NODES - 1));
    for (int k = 0; k < 2 * SPK_OVERLAP_NODES; ++k) p.overlap_table[k] = float(overlap[k]);
    // Panels of the visibility moments, in proportion to the coverage D<S>H, which the panels'
    // error grows with; they span at most the depth where E reaches 28 (spk_visibility_moments),
    // so the coverage that counts is capped at 30. Against a fine quadrature the default paint's
    // 18 panels are within 1.1e-5 on <V> and 5.3e-5 on <V²> (tests/test_model.cpp checks 2.9–1800).
    p.visibility_panels = 2 * std::clamp(int(std::ceil(2.8 * std::fmin(c.flake_density * diameters.mean_area(), 30.0))),
                                         8, 84);
    p.occlusion = c.occlusion == "independent" ? SPK_OCCLUSION_INDEPENDENT : SPK_OCCLUSION_SHARED;
    // Opaque flakes under shared occluders: the law of the visible fraction, simulated once per
    // paint (visible_fraction.cpp) at SPK_HIDDEN_NODES separations 0 … Δ_max.
    p.visible_fraction = metal && p.occlusion == SPK_OCCLUSION_SHARED;
    p.hidden_step = R(separation_max / (SPK_HIDDEN_NODES - 1));
    if (p.visible_fraction) {
        if (visible_law.size() != 4 * size_t(SPK_HIDDEN_NODES))
            throw std::logic_error("params_with: the visible law's moments are missing");
        std::copy(visible_law.begin(), visible_law.end(), p.visible_law);
    }
    p.flake_kind = metal ? SPK_FLAKE_METAL : SPK_FLAKE_INTERFERENCE;
    p.res_theta_h = c.theta_h_res;
    const ref_double::SparkleAxes axes = lut_axes(c);
    p.theta_h_warp = R(axes.warp);
    p.theta_h_max = R(axes.theta_h_max);
    p.theta_d_air_max = R(axes.theta_d_air_max);
    p.res_theta_d = c.theta_d_res;
    p.res_phi_d = c.phi_d_res;
    p.levels = c.levels;
    p.shape_n_count = shape.n_count;
    p.shape_depth_count = shape.depth_count;
    p.visibility_max = 0;
    if (p.visible_fraction && !table.skip) {
        if constexpr (std::is_same_v<Params, ref_double::SparkleParams>) {
            set_shared_visibility_table(p, c, separation_max);
        } else {
            const auto d = table.built ? *table.built : params_with<ref_double::SparkleParams>(c, shape, visible_law);
            p.visibility_max = R(d.visibility_max);
            p.visibility_scale = R(d.visibility_scale);
            p.visibility_log_range = R(d.visibility_log_range);
            std::copy(std::begin(d.visibility_table), std::end(d.visibility_table), p.visibility_table);
        }
    }
    return p;
}
}  // namespace

template <class Params>
Params make_params(const BakeConfig& c, const ShapeTable& shape) {
    return params_with<Params>(c, shape, visible_law_moments(c));
}

template ref_double::SparkleParams make_params<ref_double::SparkleParams>(const BakeConfig&, const ShapeTable&);
template ref_float::SparkleParams make_params<ref_float::SparkleParams>(const BakeConfig&, const ShapeTable&);

namespace {
// The largest N any texel can have, which bounds where the Gaussian is worth looking for: both
// refracted directions lie within the critical cone, so cos α and cos θ_l' are at least
// √(1 − 1/n²) and §3's Pr ≤ p(0)·A / (4(n² − 1)); the disk integral obeys the same bound with A
// the disk's solid angle. ×2 for rounding.
double shape_count_max(const BakeConfig& c, const std::vector<float>& visible_law) {
    ShapeTable flat;
    flat.n_count = 1;
    flat.depth_count = 1;
    flat.values.assign(kQuantileCount, 1.0f);
    auto probe = params_with<ref_double::SparkleParams>(c, flat, visible_law, {nullptr, true});
    double n2 = c.resin_index * c.resin_index;
    return 2 * probe.flakes_per_area * level_footprint(c, c.levels - 1) * probe.source_solid_angle *
           probe.tilt_density_norm / (4 * (n2 - 1));
}

// Recent shape and light tables, keyed by what they depend on: the configuration without the
// parts that cannot change them (the grid's angular resolution for metal flakes, whose one optical
// depth or simulated columns do not depend on it; the precision; --interp-tolerance). A bake that
// chooses its grid bakes and checks many grids of one paint (resolution_search.cpp), and `sparkle
// check` prepares the bake it checks again.
std::string shape_table_key(const BakeConfig& c) {
    BakeConfig k = c;
    if (k.flake_kind == "metal") k.theta_h_res = k.theta_d_res = k.phi_d_res = 2;
    k.precision = "float";
    k.interp_tolerance = 0;
    return to_toml(k);
}
// The shape and light tables of a configuration: built together, kept together.
struct BakeTables {
    ShapeTable shape;
    LightTable light;
    std::vector<float> visible_law;  // visible_law_moments
};
struct BakeTablesMemo {
    std::mutex mutex;
    std::vector<std::pair<std::string, std::shared_ptr<const BakeTables>>> recent;  // newest last
};
BakeTablesMemo& bake_tables_memo() {
    static BakeTablesMemo memo;
    return memo;
}
ShapeTable bake_shape_table(const BakeConfig& c);

// The tables on disk (cache_file.hpp): they depend on the code as much as on the configuration,
// so the key holds the build ID of this library; a build without one keeps nothing on disk.
constexpr char kTablesMagic[] = "sparkle shape and light tables 1\n";
std::string bake_tables_payload(const BakeTables& t) {
    const ShapeTable& s = t.shape;
    PayloadWriter out;
    for (double x : {s.log_n_min, s.log_n_step, s.switch_count, s.switch_error, s.gaussian_switch_count,
                     s.gaussian_switch_error, s.lattice_error, s.lattice_error_depth, s.mean_rescale,
                     s.mean_rescale_count, s.depth_min, s.depth_step, s.sampling_error})
        out.put(x);
    for (int32_t n : {s.n_count, s.depth_count, s.simulated_flakes, t.light.nodes}) out.put(n);
    out.put_vector(s.values);
    out.put_vector(t.light.values);
    out.put_vector(t.visible_law);
    return out.bytes();
}
bool read_bake_tables(const std::string& payload, BakeTables& t) {
    ShapeTable& s = t.shape;
    PayloadReader in(payload);
    bool ok = true;
    for (double* x : {&s.log_n_min, &s.log_n_step, &s.switch_count, &s.switch_error, &s.gaussian_switch_count,
                      &s.gaussian_switch_error, &s.lattice_error, &s.lattice_error_depth, &s.mean_rescale,
                      &s.mean_rescale_count, &s.depth_min, &s.depth_step, &s.sampling_error})
        ok = ok && in.get(*x);
    int32_t n_count = 0, depth_count = 0, flakes = 0, light_nodes = 0;
    ok = ok && in.get(n_count) && in.get(depth_count) && in.get(flakes) && in.get(light_nodes);
    ok = ok && n_count > 0 && depth_count > 0 && light_nodes > 0 &&
         in.get_counted_vector(s.values, uint64_t(n_count) * uint64_t(depth_count) * kQuantileCount) &&
         in.get_counted_vector(t.light.values, 2 * uint64_t(light_nodes)) &&
         in.get_counted_vector(t.visible_law, 4 * uint64_t(SPK_HIDDEN_NODES)) && in.done();
    if (!ok || s.values.size() != size_t(n_count) * size_t(depth_count) * kQuantileCount ||
        t.light.values.size() != 2 * size_t(light_nodes))
        return false;
    s.n_count = n_count;
    s.depth_count = depth_count;
    s.simulated_flakes = flakes;
    t.light.nodes = light_nodes;
    return true;
}

// The tables of `c`: from this process's memo, else from the cache on disk, else built (and then
// kept in both).
std::shared_ptr<const BakeTables> memoised_bake_tables(const BakeConfig& c) {
    const std::string key = shape_table_key(c);
    BakeTablesMemo& memo = bake_tables_memo();
    {
        std::lock_guard<std::mutex> lock(memo.mutex);
        for (const auto& [cached_key, tables] : memo.recent)
            if (cached_key == key) return tables;
    }
    // Outside the lock: building takes up to seconds.
    const std::string dir = code_build_id().empty() ? "" : cache_dir();
    const std::string disk_key = "sparkle " + std::string(kVersion) + " build " + code_build_id() + "\n" + key;
    const std::string path = dir.empty() ? "" : cache_file_path(dir, "bake-tables", disk_key);
    auto tables = std::make_shared<BakeTables>();
    std::string payload;
    if (path.empty() || !read_cache_file(path, kTablesMagic, disk_key, payload) ||
        !read_bake_tables(payload, *tables)) {
        tables->shape = bake_shape_table(c);
        tables->light = light_table(c);
        tables->visible_law = visible_law_moments(c);
        if (!path.empty()) write_cache_file(path, kTablesMagic, disk_key, bake_tables_payload(*tables));
    }
    std::lock_guard<std::mutex> lock(memo.mutex);
    memo.recent.emplace_back(key, tables);
    if (memo.recent.size() > 4) memo.recent.erase(memo.recent.begin());
    return tables;
}
}  // namespace

BakeSetup prepare_bake(const BakeConfig& c) {
    BakeSetup s;
    s.config = c;
    s.texels_per_level = size_t(c.theta_h_res) * c.theta_d_res * c.phi_d_res;
    s.texel_count = s.texels_per_level * c.levels;
    const std::shared_ptr<const BakeTables> tables = memoised_bake_tables(c);
    s.shape = tables->shape;
    s.light = tables->light;
    s.params_double = params_with<ref_double::SparkleParams>(c, s.shape, tables->visible_law);
    s.params_float = params_with<ref_float::SparkleParams>(c, s.shape, tables->visible_law, {&s.params_double});
    s.count_max = shape_count_max(c, tables->visible_law);
    return s;
}

namespace {
ShapeTable bake_shape_table(const BakeConfig& c) {
    const size_t texels_per_level = size_t(c.theta_h_res) * c.theta_d_res * c.phi_d_res;
    ShapeTable shape;
    DiameterLaw diameters(c.diameter_mean * 1e-3, c.diameter_spread * 1e-3);
    double coverage = c.flake_density * diameters.mean_area();
    ShapeTable flat;
    flat.n_count = 1;
    flat.depth_count = 1;
    flat.values.assign(kQuantileCount, 1.0f);
    // A probe for the interference depths and the hidden step: no <V> table.
    auto probe = params_with<ref_double::SparkleParams>(c, flat, visible_law_moments(c), {nullptr, true});
    // The optical depth Hκ that shapes a texel's sum does not depend on the level. Metal flakes give
    // one value for every direction (κ = 2D<S>); interference flakes a range, found by evaluating
    // the level-0 grid with the double reference, over which the shape table gets 8 or more columns.
    double depth_min = 2 * coverage, depth_max = 2 * coverage;
    int depth_count = 1;
    const bool simulated = c.flake_kind == "metal" && c.occlusion == "shared";
    if (simulated) {
        // Shared occluders: one column per node of the simulated visible-sparkle law, Δ = 0 … Δ_max
        // (built below).
    } else if (c.flake_kind != "metal") {
        depth_min = INFINITY;
        depth_max = 0;
        const ref_double::SparkleAxes axes = lut_axes(c);
        for (size_t t = 0; t < texels_per_level; ++t) {
            int i = int(t % c.theta_h_res), rest = int(t / c.theta_h_res);
            int j = rest % c.theta_d_res, k = rest / c.theta_d_res;
            double l[3], v[3], depths[3], moments[kChannelCount];
            ref_double::spk_texel_resin_directions(c.resin_index, axes, i, j, k, l, v);
            auto g = ref_double::spk_geometry_resin(c.resin_index, l, v);
            if (!g.valid) continue;
            // The depth is the refracted directions' alone; the texels beyond the critical cone
            // (the continuation, docs/lut-format.md §3) are looked up too.
            ref_double::spk_texel_moments_factored(&probe, g, ref_double::spk_no_air_factors(), probe.base_footprint,
                                                   moments, depths);
            double depth = 0;
            for (int ch = 0; ch < 3; ++ch) depth += probe.luminance_weight[ch] * depths[ch];
            depth_min = std::min(depth_min, depth);
            depth_max = std::max(depth_max, depth);
        }
        if (!(depth_min <= depth_max)) depth_min = depth_max = 0;
        depth_count = depth_max - depth_min > 1e-9 * (1 + depth_max) ? shape_depth_columns(c.tolerance) : 1;
    }
    const double count_max = shape_count_max(c, visible_law_moments(c));
    if (simulated) {
        // The same inputs as make_params's, so that the cached laws are found.
        double area_factor = tilt_mean_cosine(c.tilt_spread * M_PI / 180.0);
        double separation_max = 2 / std::sqrt(c.resin_index * c.resin_index - 1);
        std::shared_ptr<const VisibleLaws> laws = visible_laws_of(c, diameters, area_factor, separation_max);
        const VisibleLaws& visible = *laws;
        auto law_at = [&](int column, double step) {
            return step == visible.laws[column].step ? visible.laws[column]
                                                     : visible_sparkle_law(diameters, visible.table, column, step);
        };
        shape = build_shape_table(law_at, SPK_HIDDEN_NODES, probe.hidden_step, visible_law_step(c.tolerance),
                                  c.tolerance, count_max);
        shape.simulated_flakes = visible.table.flakes;
        shape.sampling_error = visible.table.sampling_error;
    } else {
        shape = build_shape_table(diameters, depth_min, depth_max, depth_count, c.tolerance, count_max);
    }
    return shape;
}
}  // namespace

LightTable light_table(const BakeConfig& c) {
    LightTable table;
    table.nodes = 181;
    table.values.resize(2 * size_t(table.nodes));
    const double n = c.resin_index, rho = c.source_diameter * M_PI / 360, versine = 1 - std::cos(rho);
    const double s2 = std::sin(rho) * std::sin(rho);
    for (int j = 0; j < table.nodes; ++j) {
        const double u = 1 - double(j) / (table.nodes - 1), theta = M_PI / 2 * (1 - u * u), cos_l = std::cos(theta);
        const bool cut = cos_l * cos_l <= s2;
        double tau1, tau2;
        if (!cut && c.source_diameter < 1) {
            tau1 = ref_double::spk_transmittance(n, cos_l);
            tau2 = tau1 * tau1;
        } else {
            const int rings = cut ? 64 : 32, azimuths = cut ? 128 : 64;
            const double l[3] = {std::sin(theta), 0, cos_l};
            double t1[3], t2[3];
            ref_double::spk_orthonormal_frame(l, t1, t2);
            double weight = 0, sum1 = 0, sum2 = 0;
            for (int ring = 0; ring < ref_double::spk_disk_rings(l[2], versine, rings); ++ring)
                for (int az = 0; az < azimuths; ++az) {
                    double s[3];
                    const double d_omega = ref_double::spk_disk_node(l, t1, t2, versine, rings, azimuths, ring, az, s);
                    if (s[2] <= 0) continue;
                    const double t = ref_double::spk_transmittance(n, s[2]);
                    weight += s[2] * d_omega;
                    sum1 += t * s[2] * d_omega;
                    sum2 += t * t * s[2] * d_omega;
                }
            tau1 = weight > 0 ? sum1 / weight : 0;
            tau2 = weight > 0 ? sum2 / weight : 0;
        }
        // Stored over T(c_l) and its square, c_l the visible cosine: 1 wherever the disk is small
        // and wholly above the horizon, and smooth where T itself goes to 0 at the horizon.
        const double t = ref_double::spk_transmittance(n, ref_double::spk_source_cosine(s2, cos_l));
        table.values[2 * size_t(j)] = t > 0 ? float(tau1 / t) : 1.0f;
        table.values[2 * size_t(j) + 1] = t > 0 ? float(tau2 / (t * t)) : 1.0f;
    }
    return table;
}

ShapeLaw engine_shape_law(const BakeSetup& setup) {
    const ShapeTable& t = setup.shape;
    ShapeLaw law;
    law.log_n_min = float(t.log_n_min);
    law.log_n_step = float(t.log_n_step);
    law.coordinate_min = float(t.depth_min);
    law.coordinate_step = float(t.depth_step);
    law.columns = std::max(1, t.depth_count);
    law.rows =
        std::max(2, int(std::ceil((std::log(std::max(setup.count_max, 1e-3)) - law.log_n_min) / law.log_n_step)) + 1);
    law.values.resize(size_t(law.rows) * law.columns * kQuantileCount);
    for (int c = 0; c < law.columns; ++c)
        for (int r = 0; r < law.rows; ++r) {
            // The nodes as a reader computes them from the float attributes.
            const double count = std::exp(double(law.log_n_min) + r * double(law.log_n_step));
            const double coordinate = double(law.coordinate_min) + c * double(law.coordinate_step);
            double q[kQuantileCount];
            ref_double::spk_sum_quantiles(&setup.params_double, t.values.data(), count, coordinate, q);
            const double unit = ref_double::spk_depth_mean(count);  // 1 / E[X | K ≥ 1]
            for (int m = 0; m < kQuantileCount; ++m)
                law.values[(size_t(c) * law.rows + r) * kQuantileCount + m] = float(q[m] * unit);
        }
    return law;
}

}  // namespace sparkle
