// SPDX-License-Identifier: Apache-2.0
// Where each method breaks and what it costs: writes CSV tables for docs/accuracy.md (plotted by
// benchmarks/plot_accuracy.py).
//   sum_law.csv       the five laws of a texel's sparkle sum X | K >= 1 (SumMethodKernels: OpenCL,
//                     float and double kernels) against the ground truth, the host FFT of the exact
//                     law (compound_poisson_quantiles, an independent algorithm): worst quantile
//                     error over the 20 stored levels as a fraction of the 0.1–0.9 spread
//                     (quantile_error, what --tolerance bounds) and the kernel's own time per point,
//                     over N = 1e-6 … 1e6 (2 per decade) x Hκ in {0, 0.3, 2, the default paint's, 30}.
//   ground_truth.csv  the FFT's lattice (size and step) at each point of the grid.
//   float_double.csv  the same kernels in float against themselves in double (quantile_error).
//   bake_switch.csv   per optical depth, where a bake's shape table ends and where the Gaussian
//                     takes over (build_shape_table at the default --tolerance).
//   mc_samples.csv    Monte Carlo's error against the number of sums drawn per point.
//   reference_check.csv  the ground truth against Panjer's recursion with much finer lattices.
//   small_source.csv  §3's small-source formula against the disk integral (48 rings x 104
//                     azimuths), relative error of N, source diameter x tilt spread, peak and
//                     flank (flake inclination β = 2σ), with the bake's estimates (the
//                     configuration's and the per-texel one) and its choice; host double.
//   grazing_line.csv  along θ_d up to 89.9°: the small-source formula against the disk integral
//                     at the sun and a 2° source, at the peak (θ_h = 0) and on the flank (β = σ,
//                     φ_d = 90°), the bake's per-texel estimate of that error, and the host
//                     float evaluation against the double one (peak).
//   grazing_bake.csv  the default LUT baked with float and with double kernels: the largest
//                     differences per θ_d row and per bin of the more grazing of θ_l and θ_v.
//   occlusion_shape.csv  shared occlusion, opaque flakes: one sparkle's simulated visible-fraction
//                     law as the bake keeps it, and the former equivalent-depth law, against a
//                     4× larger simulation, per node of Δ and N (section 4 below).
// Sections named after DIR run alone: sum_law, small_source, grazing_line, grazing_bake,
// occlusion_shape.
// Costs are measured on one CPU thread: POCL_MAX_PTHREAD_COUNT is set to 1 unless it is set
// already, so that a point's cost does not depend on how many points share a launch.
#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "sparkle/bake_setup.hpp"
#include "sparkle/baker.hpp"
#include "sparkle/consumer.hpp"
#include "sparkle/shape_table.hpp"
#include "sparkle/sum_methods.hpp"
#include "sparkle/visible_fraction.hpp"

using namespace sparkle;
using Params = ref_double::SparkleParams;

namespace {

// A CSV table of the map in `dir` (created if missing); a clear error, not a null FILE*.
FILE* open_csv(const std::string& dir, const std::string& name) {
    std::filesystem::create_directories(dir);
    std::string path = dir + "/" + name;
    FILE* f = std::fopen(path.c_str(), "w");
    if (!f) throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno));
    return f;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// ---- 1. the laws of the sum -------------------------------------------------------------------

constexpr double kMonteCarloMaxCount = 1e3;  // above: ~0.4 s per point per 1e3 sparkles at 4096 sums
constexpr int kCheapReplicas = 4096;         // closed forms: the point repeated, cost = time / 4096

std::vector<double> levels_vector() { return {quantile_levels().begin(), quantile_levels().end()}; }

double default_depth() {
    BakeConfig c;
    DiameterLaw d(c.diameter_mean * 1e-3, c.diameter_spread * 1e-3);
    return 2 * c.flake_density * d.mean_area();  // metal flakes: κ = 2D<S>, Hκ = 2·coverage
}

struct SumRow {
    int method;
    bool dbl;
    double count, depth, error, seconds;
    std::string note;
    std::vector<double> q;
};

void sum_law_maps(const std::string& dir) {
    auto t0 = std::chrono::steady_clock::now();
    const std::vector<double> levels = levels_vector();
    const std::vector<double> depths = {0.0, 0.3, 2.0, default_depth(), 30.0};
    std::vector<double> counts;
    for (int k = -12; k <= 12; ++k) counts.push_back(std::pow(10.0, k / 2.0));
    DiameterLaw diameters(15, 3);  // only d²/<d²> matters: the default paint's law
    SparkleLaw law = sparkle_law(diameters);
    BakeConfig config;  // default paint: d = 15 ± 3 µm

    // Ground truth.
    std::vector<std::vector<std::vector<double>>> exact(depths.size());
    for (size_t d = 0; d < depths.size(); ++d)
        for (double n : counts) exact[d].push_back(compound_poisson_quantiles(law, depths[d], n, levels));
    std::printf("  ground truth (host FFT): %zu points, %.1f s\n", depths.size() * counts.size(), seconds_since(t0));
    FILE* fg = open_csv(dir, "ground_truth.csv");
    std::fprintf(fg, "count,optical_depth,lattice_size,lattice_step\n");
    for (double depth : depths)
        for (double n : counts) {
            LatticePlan plan = plan_lattice(law, depth, n);
            std::fprintf(fg, "%.6g,%.6g,%d,%.6g\n", n, depth, plan.size, plan.step);
        }
    std::fclose(fg);

    // Where a bake would switch, per depth (one-column tables, as a metal-flake bake builds them).
    std::vector<ShapeTable> tables;
    FILE* sw = open_csv(dir, "bake_switch.csv");
    std::fprintf(sw, "optical_depth,table_last_row,cornish_fisher_error_there,gaussian_from,gaussian_error_there,"
                     "table_rows,build_seconds\n");
    for (double depth : depths) {
        auto tb = std::chrono::steady_clock::now();
        tables.push_back(build_shape_table(diameters, depth, depth, 1, config.tolerance));
        const ShapeTable& t = tables.back();
        std::fprintf(sw, "%.6g,%.6g,%.6g,%.6g,%.6g,%d,%.3g\n", depth, t.switch_count, t.switch_error,
                     t.gaussian_switch_count, t.gaussian_switch_error, t.n_count, seconds_since(tb));
    }
    std::fclose(sw);
    std::printf("  shape tables: %.1f s\n", seconds_since(t0));

    SumMethodOptions options;  // lattice_max 8192, 4096 sums
    SumMethodInputs plain = sum_method_inputs(config, nullptr, options);
    std::vector<SumRow> rows;
    std::string device;
    for (bool dbl : {false, true}) {
        auto run = [&](SumMethodKernels& kernels, int method, size_t d, size_t i) {
            SumRow r{method, dbl, counts[i], depths[d], NAN, NAN, "", {}};
            bool cheap = method != SPK_SUM_PANJER && method != SPK_SUM_MONTE_CARLO;
            if (method == SPK_SUM_MONTE_CARLO && counts[i] > kMonteCarloMaxCount) {
                r.note = "not run: O(samples N) cost (~0.44 s per point at N = 1e3 on one thread; x3.2 per step)";
            } else if (method == SPK_SUM_EXACT_TABLE && counts[i] > tables[d].switch_count * (1 + 1e-9)) {
                r.note = "not run: beyond the table's last row";
            } else {
                std::vector<SumPoint> points(cheap ? kCheapReplicas : 1, SumPoint{counts[i], depths[d]});
                auto result = kernels.evaluate(method, points);
                r.q.assign(result.quantiles[0].begin(), result.quantiles[0].end());
                r.error = quantile_error(r.q, exact[d][i], counts[i]);
                r.seconds = result.seconds / double(points.size());
            }
            rows.push_back(r);
        };
        {
            SumMethodKernels kernels(plain, dbl);
            device = kernels.device_name();
            for (int method : {SPK_SUM_CORNISH_FISHER, SPK_SUM_GAUSSIAN, SPK_SUM_PANJER, SPK_SUM_MONTE_CARLO}) {
                auto tm = std::chrono::steady_clock::now();
                for (size_t d = 0; d < depths.size(); ++d)
                    for (size_t i = 0; i < counts.size(); ++i) run(kernels, method, d, i);
                std::printf("  %s %s: %.1f s\n", sum_method_name(method), dbl ? "double" : "float", seconds_since(tm));
            }
        }
        auto tm = std::chrono::steady_clock::now();
        for (size_t d = 0; d < depths.size(); ++d) {
            SumMethodInputs with_table = sum_method_inputs(config, &tables[d], options);
            SumMethodKernels kernels(with_table, dbl);
            for (size_t i = 0; i < counts.size(); ++i) run(kernels, SPK_SUM_EXACT_TABLE, d, i);
        }
        std::printf("  exact-table %s: %.1f s\n", dbl ? "double" : "float", seconds_since(tm));
    }

    FILE* f = open_csv(dir, "sum_law.csv");
    std::fprintf(f, "method,precision,count,optical_depth,error,seconds_per_point,note\n");
    for (const SumRow& r : rows)
        std::fprintf(f, "%s,%s,%.6g,%.6g,%.6g,%.6g,%s\n", sum_method_name(r.method), r.dbl ? "double" : "float",
                     r.count, r.depth, r.error, r.seconds, r.note.c_str());
    std::fclose(f);

    // Float against double, point by point.
    FILE* fd = open_csv(dir, "float_double.csv");
    std::fprintf(fd, "method,count,optical_depth,difference\n");
    for (const SumRow& a : rows) {
        if (a.dbl || a.q.empty()) continue;
        for (const SumRow& b : rows)
            if (b.dbl && b.method == a.method && b.count == a.count && b.depth == a.depth && !b.q.empty())
                std::fprintf(fd, "%s,%.6g,%.6g,%.6g\n", sum_method_name(a.method), a.count, a.depth,
                             quantile_error(a.q, b.q, a.count));
    }
    std::fclose(fd);

    // Monte Carlo's error against its number of sums: 8 independent estimates per setting (the
    // replicas of a point draw different random numbers).
    FILE* fm = open_csv(dir, "mc_samples.csv");
    std::fprintf(fm, "precision,count,optical_depth,samples,replica,error,seconds_per_point\n");
    auto tm = std::chrono::steady_clock::now();
    for (bool dbl : {false, true})
        for (int samples : {256, 1024, 4096, 16384, 65536}) {
            SumMethodOptions o;
            o.samples = samples;
            o.lattice_max = std::max(samples, 8192);
            SumMethodKernels kernels(sum_method_inputs(config, nullptr, o), dbl);
            for (double n : {0.01, 3.0, 30.0}) {
                double depth = default_depth();
                auto truth = compound_poisson_quantiles(law, depth, n, levels);
                std::vector<SumPoint> points(8, SumPoint{n, depth});
                auto result = kernels.evaluate(SPK_SUM_MONTE_CARLO, points);
                for (size_t k = 0; k < points.size(); ++k) {
                    std::vector<double> q(result.quantiles[k].begin(), result.quantiles[k].end());
                    std::fprintf(fm, "%s,%.6g,%.6g,%d,%zu,%.6g,%.6g\n", dbl ? "double" : "float", n, depth, samples, k,
                                 quantile_error(q, truth, n), result.seconds / points.size());
                }
            }
        }
    std::fclose(fm);
    std::printf("  monte-carlo samples scan: %.1f s\n", seconds_since(tm));

    // The ground truth's own resolution: Panjer's recursion on the host with lattice steps far
    // below the FFT's (it converges to the exact law as the step falls), against the FFT and
    // against the exact table (N = 0.05 and 0.0604 straddle the FFT's switch from 16384 to 32768
    // points at Hκ = 30).
    tm = std::chrono::steady_clock::now();
    FILE* fr = open_csv(dir, "reference_check.csv");
    std::fprintf(fr, "count,optical_depth,fft_step,panjer_step,error_vs_fft,table_vs_fft,table_vs_panjer,spread,q_9999,"
                     "sparkles_below_0.032,sparkle_max\n");
    for (size_t d = 0; d < depths.size(); ++d)
        for (double n : {1e-6, 0.05, 0.0604, 1.0, 10.0}) {
            double depth = depths[d];
            if (depth > 10 && n > 1) continue;  // ~16 s at Hκ = 30, N = 10
            for (double step : {0.02, 0.01, 0.0025}) {
                if (step > 0.005 && (n == 0.05 || n == 0.0604)) continue;
                SumMethodOptions o;
                o.lattice_step_min = step;
                o.lattice_max = 1 << 19;
                SumMethodInputs fine = sum_method_inputs(config, nullptr, o);
                auto q = sum_quantiles_host(fine, SPK_SUM_PANJER, {n, depth});
                std::vector<double> v(q.begin(), q.end());
                auto truth = compound_poisson_quantiles(law, depth, n, levels);
                SumMethodInputs with_table = sum_method_inputs(config, &tables[d], options);
                auto tq = sum_quantiles_host(with_table, SPK_SUM_EXACT_TABLE, {n, depth});
                std::vector<double> t(tq.begin(), tq.end());
                // Panjer's quantiles are scaled to the conditional mean already: its spread and top.
                std::fprintf(fr, "%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g\n", n, depth,
                             plan_lattice(law, depth, n).step, step, quantile_error(v, truth, n),
                             quantile_error(t, truth, n), quantile_error(t, v, n), v[14] - v[5], v[19],
                             ref_double::spk_sparkle_cdf(&law.setup, law.integral.data(), 0.032, depth, 0),
                             ref_double::spk_sparkle_max(&law.setup, depth));
            }
        }
    std::fclose(fr);
    std::printf("  ground truth against a finer Panjer (host): %.1f s\n", seconds_since(tm));
    std::printf("sum laws on %s: %.1f s\n", device.c_str(), seconds_since(t0));
}

// ---- 2. the small-source formula --------------------------------------------------------------

ShapeTable flat_table() {
    ShapeTable flat;
    flat.n_count = flat.depth_count = 1;
    return flat;
}

// Kernel parameters with the source treated by `rings` rings (0: the small-source formula).
Params params(const BakeConfig& c, int rings) {
    Params p = make_params<Params>(c, flat_table());
    p.source_rings = rings;
    p.source_azimuths = 2 * rings + 8;
    return p;
}

// l and v at 45° in the specular plane, v rotated so that the internal half vector tilts by β.
void geometry(double beta_target, double n, double l[3], double v[3]) {
    double t = M_PI / 4;
    l[0] = std::sin(t), l[1] = 0, l[2] = std::cos(t);
    // Search the view azimuth offset that gives the wanted β (monotone in the offset).
    double lo = 0, hi = M_PI / 2;
    for (int i = 0; i < 60; ++i) {
        double mid = 0.5 * (lo + hi);
        double vv[3] = {-std::sin(t) * std::cos(mid), std::sin(t) * std::sin(mid), std::cos(t)};
        auto g = ref_double::spk_geometry(n, l[0], l[1], l[2], vv[0], vv[1], vv[2]);
        (g.beta < beta_target ? lo : hi) = mid;
    }
    double a = 0.5 * (lo + hi);
    v[0] = -std::sin(t) * std::cos(a), v[1] = std::sin(t) * std::sin(a), v[2] = std::cos(t);
}

double count(const Params& p, const double l[3], const double v[3]) {
    double out[kChannelCount], depth[3];
    if (p.source_rings > 0) {
        ref_double::spk_texel_moments_extended(&p, l, v, 0.01, out, depth);
    } else {
        auto g = ref_double::spk_geometry(p.resin_index, l[0], l[1], l[2], v[0], v[1], v[2]);
        ref_double::spk_texel_moments(&p, g, 0.01, out, depth);
    }
    return out[SPK_CH_N];
}

void small_source_map(const std::string& dir) {
    auto t0 = std::chrono::steady_clock::now();
    FILE* f = open_csv(dir, "small_source.csv");
    std::fprintf(f,
                 "source_diameter_deg,tilt_spread_deg,where,relative_error,estimate,texel_estimate,bake_integrates\n");
    for (int i = 0; i <= 24; ++i) {
        double diameter = 0.1 * std::pow(900.0, i / 24.0);  // 0.1° .. 90°
        for (int j = 0; j <= 16; ++j) {
            double sigma = 1.0 * std::pow(30.0, j / 16.0);  // 1° .. 30°
            BakeConfig c;
            c.source_diameter = diameter;
            c.tilt_spread = sigma;
            Params exact = params(c, 48), small = params(c, 0);
            for (int where = 0; where < 2; ++where) {
                double l[3], v[3];
                geometry(where * 2 * sigma * M_PI / 180, c.resin_index, l, v);
                double e = count(exact, l, v), s = count(small, l, v);
                // What a bake does at this texel: the per-texel estimate against source_error_max
                // (negative where the configuration's peak estimate is not trusted: the disk
                // everywhere).
                Params baked = make_params<Params>(c, flat_table());
                double texel = ref_double::spk_small_source_error(&baked, l, v);
                std::fprintf(f, "%.6g,%.6g,%s,%.6g,%.6g,%.6g,%d\n", diameter, sigma, where ? "flank" : "peak",
                             e > 0 ? s / e - 1 : 0.0, source_quadrature(c).small_source_error, texel,
                             baked.source_rings > 0 && texel > baked.source_error_max ? 1 : 0);
            }
        }
    }
    std::fclose(f);
    std::printf("small-source map (host double): %.1f s\n", seconds_since(t0));
}

// ---- 3. grazing angles ------------------------------------------------------------------------

// The directions of (θ_h, θ_d, φ_d) in double; false when one is below the horizon.
bool texel_directions(double theta_h, double theta_d, double phi_d, double l[3], double v[3]) {
    ref_double::spk_texel_directions(theta_h, theta_d, phi_d, l, v);
    return l[2] > 0 && v[2] > 0;
}

// θ_h at which the fortunate flake's inclination β reaches `beta` at this θ_d, with φ_d = 90°
// (the half vector tilts across the plane of l and v, so both stay above the horizon up to
// θ_h = 90°); bisection, NAN where β is out of reach.
double theta_h_for_beta(double beta, double theta_d, double n) {
    double lo = 0, hi = M_PI / 2, l[3], v[3];
    for (int i = 0; i < 60; ++i) {
        double mid = 0.5 * (lo + hi);
        bool ok = texel_directions(mid, theta_d, M_PI / 2, l, v);
        double b = ok ? ref_double::spk_geometry(n, l[0], l[1], l[2], v[0], v[1], v[2]).beta : INFINITY;
        (b < beta ? lo : hi) = mid;
    }
    if (!texel_directions(lo, theta_d, M_PI / 2, l, v)) return NAN;
    double b = ref_double::spk_geometry(n, l[0], l[1], l[2], v[0], v[1], v[2]).beta;
    return std::fabs(b - beta) < 1e-6 ? lo : NAN;
}

void grazing_line(const std::string& dir) {
    auto t0 = std::chrono::steady_clock::now();
    FILE* f = open_csv(dir, "grazing_line.csv");
    std::fprintf(f, "theta_d_deg,quantity,value\n");
    std::vector<double> thetas;
    for (int t = 0; t <= 80; t += 5) thetas.push_back(t);
    for (double t : {82.0, 84.0, 85.0, 86.0, 87.0, 88.0, 88.5, 89.0, 89.25, 89.5, 89.75, 89.9}) thetas.push_back(t);
    BakeConfig base;
    for (double theta_deg : thetas) {
        double theta_d = theta_deg * M_PI / 180;
        // The small-source formula against the disk integral, at the peak and on the flank (β = σ).
        for (double diameter : {0.533, 2.0}) {
            BakeConfig c = base;
            c.source_diameter = diameter;
            Params exact = params(c, 48), small = params(c, 0);
            for (int where = 0; where < 2; ++where) {
                double theta_h = where ? theta_h_for_beta(c.tilt_spread * M_PI / 180, theta_d, c.resin_index) : 0.0;
                double l[3], v[3], value = NAN, estimate = NAN;
                if (std::isfinite(theta_h) && texel_directions(theta_h, theta_d, where ? M_PI / 2 : 0.0, l, v)) {
                    double e = count(exact, l, v), s = count(small, l, v);
                    value = e > 0 ? s / e - 1 : NAN;
                    Params baked = make_params<Params>(c, flat_table());
                    estimate = ref_double::spk_small_source_error(&baked, l, v);
                }
                std::fprintf(f, "%.6g,small_source_%s_%gdeg,%.6g\n", theta_deg, where ? "flank" : "peak", diameter,
                             value);
                std::fprintf(f, "%.6g,texel_estimate_%s_%gdeg,%.6g\n", theta_deg, where ? "flank" : "peak", diameter,
                             estimate);
            }
        }
        // The host float evaluation against the double one, at the peak, level 0 and level 9.
        ShapeTable flat;
        flat.n_count = flat.depth_count = 1;
        auto pd = make_params<ref_double::SparkleParams>(base, flat);
        auto pf = make_params<ref_float::SparkleParams>(base, flat);
        double l[3], v[3];
        texel_directions(0.0, theta_d, 0.0, l, v);
        float lf[3] = {float(l[0]), float(l[1]), float(l[2])}, vf[3] = {float(v[0]), float(v[1]), float(v[2])};
        for (int level : {0, 9}) {
            double footprint = level_footprint(base, level);
            double od[kChannelCount], dd[3];
            float of[kChannelCount], df[3];
            ref_double::spk_texel_moments(&pd,
                                          ref_double::spk_geometry(pd.resin_index, l[0], l[1], l[2], v[0], v[1], v[2]),
                                          footprint, od, dd);
            ref_float::spk_texel_moments(
                &pf, ref_float::spk_geometry(pf.resin_index, lf[0], lf[1], lf[2], vf[0], vf[1], vf[2]),
                float(footprint), of, df);
            for (int ch : {SPK_CH_N, SPK_CH_MEAN + 1, SPK_CH_SPARKLE + 1})
                std::fprintf(f, "%.6g,host_float_%s_level%d,%.6g\n", theta_deg,
                             ch == SPK_CH_N          ? "N"
                             : ch == SPK_CH_MEAN + 1 ? "mean.G"
                                                     : "sparkle.G",
                             level, od[ch] > 0 ? std::fabs(of[ch] / od[ch] - 1) : NAN);
        }
    }
    std::fclose(f);
    std::printf("grazing lines (host): %.1f s\n", seconds_since(t0));
}

void grazing_bake(const std::string& dir) {
    auto t0 = std::chrono::steady_clock::now();
    BakeConfig cf, cd;
    cf.precision = "float";
    cd.precision = "double";
    Lut lf = bake(cf), ld = bake(cd);
    const BakeConfig& c = lf.config;
    size_t per_level = lf.texels_per_level(), texels = lf.texel_count();
    // Two ways to bin the texels: by their θ_d row, and by how grazing the more grazing of the
    // light and view directions is (θ = arccos min(cos θ_l, cos θ_v)).
    std::vector<double> grazing_edges = {10, 20, 30, 40, 50, 60, 70, 80, 85, 86, 87, 88, 89, 90};
    struct Bin {
        double angle = 0, n = 0, mean = 0, q = 0, q_same = 0;
        size_t texels = 0, differ = 0, tiny = 0, integrated = 0;
    };
    std::vector<Bin> by_row(c.theta_d_res), by_grazing(grazing_edges.size());
    for (int j = 0; j < c.theta_d_res; ++j)
        by_row[j].angle = ref_double::spk_theta_d_of_index(j, c.theta_d_res, c.resin_index,
                                                           axis_domain(c).theta_d_air_max) *
                          180 / M_PI;
    for (size_t b = 0; b < grazing_edges.size(); ++b) by_grazing[b].angle = grazing_edges[b];
    for (size_t t = 0; t < texels; ++t) {
        size_t a = t % per_level;
        int i = int(a % c.theta_h_res), j = int((a / c.theta_h_res) % c.theta_d_res),
            k = int(a / c.theta_h_res / c.theta_d_res);
        double l[3], v[3];
        if (!texel_air_directions(c, i, j, k, l, v)) continue;  // beyond the critical cone: no real pair
        double grazing = std::acos(std::clamp(std::min(l[2], v[2]), -1.0, 1.0)) * 180 / M_PI;
        size_t b = 0;
        while (b + 1 < grazing_edges.size() && grazing > grazing_edges[b]) ++b;
        if (grazing > 90) continue;  // below the horizon: N = 0 in both
        double dn = -1, dm = -1, dq = -1;
        double nd = ld.value(SPK_CH_N, t), nf = lf.value(SPK_CH_N, t);
        bool tiny = false;
        if (nd > 1e-30) dn = std::fabs(nf / nd - 1);
        else tiny = nd > 0 || nf > 0;
        double md = ld.value(SPK_CH_MEAN + 1, t), mf = lf.value(SPK_CH_MEAN + 1, t);
        if (md > 0) dm = std::fabs(mf / md - 1);
        bool same = lf.value(SPK_CH_METHOD, t) == ld.value(SPK_CH_METHOD, t);
        if (nd > 0) {
            double spread = ld.value(SPK_CH_QUANTILE + 14, t) - ld.value(SPK_CH_QUANTILE + 5, t);
            dq = 0;
            for (int q = 0; q < kQuantileCount; ++q)
                dq = std::max(dq,
                              std::fabs(lf.value(SPK_CH_QUANTILE + q, t) - ld.value(SPK_CH_QUANTILE + q, t)) / spread);
        }
        for (Bin* bin : {&by_row[j], &by_grazing[b]}) {
            ++bin->texels;
            bin->n = std::max(bin->n, dn);
            bin->mean = std::max(bin->mean, dm);
            bin->q = std::max(bin->q, dq);
            if (same) bin->q_same = std::max(bin->q_same, dq);
            else ++bin->differ;
            if (tiny) ++bin->tiny;
            if (ld.value(SPK_CH_SOURCE, t) != 0) ++bin->integrated;
        }
    }
    FILE* f = open_csv(dir, "grazing_bake.csv");
    std::fprintf(f, "axis,angle_deg,texels,N,mean.G,quantiles,quantiles_same_method,method_differs,N_below_1e-30,"
                    "source_integrated\n");
    for (const char* axis : {"theta_d", "grazing"})
        for (const Bin& bin : axis[0] == 't' ? by_row : by_grazing)
            std::fprintf(f, "%s,%.6g,%zu,%.6g,%.6g,%.6g,%.6g,%zu,%zu,%zu\n", axis, bin.angle, bin.texels, bin.n,
                         bin.mean, bin.q, bin.q_same, bin.differ, bin.tiny, bin.integrated);
    std::fclose(f);
    std::printf("grazing: default LUT baked in float and in double: %.1f s\n", seconds_since(t0));
}

// The machine's load average, so that a reader can tell whether the costs had the CPUs alone.
// ---- 4. shared occlusion: the shape of one sparkle's visible flux ------------------------------
// Under shared occluders a metal sparkle's flux is its flake's random visible fraction φ times its
// size. The bake's shape table takes it from the Boolean model simulated with as many flakes per
// node of Δ as hold its estimated sampling error to half the default tolerance
// (bake_visible_fraction_table: 2^20 for both paints; φ histograms in 64 size classes, each
// class's size law exact); before it took the independent-depth law of the same E[Y²] (an
// "equivalent depth"). Both against the same estimator from 4× the bake's flakes: the worst
// quantile error as a fraction of the 0.1–0.9 spread; `noise`: the 2×-flake estimator against the
// 4× one (the reference's own sampling error is about 1/√2 of it). The raw pairs of size and φ are
// not the reference: their size strata end at a quantile of 1 − 1/flakes, whose tail the 0.9999
// level feels (2 % of the spread at N = 0.3 for the independent law), where each class's exact
// size law does not.
void occlusion_shape(const std::string& dir) {
    FILE* f = open_csv(dir, "occlusion_shape.csv");
    std::fprintf(f, "paint,flakes,separation,hidden,count,table_error,equivalent_depth_error,noise\n");
    struct Paint {
        const char* name;
        double density, mean, spread, tilt, thickness;
    };
    BakeConfig defaults;
    const Paint paints[] = {{"default", defaults.flake_density, defaults.diameter_mean, defaults.diameter_spread,
                             defaults.tilt_spread, defaults.layer_thickness},
                            {"coarse", 2000, 35, 8, 6, 30}};
    const std::vector<double> levels = levels_vector();
    const double counts[] = {1e-3, 0.01, 0.03, 0.1, 0.3, 1, 3, 10, 30};
    const int nodes = SPK_HIDDEN_NODES;
    for (const Paint& paint : paints) {
        DiameterLaw diameters(paint.mean * 1e-3, paint.spread * 1e-3);
        double area_factor = tilt_mean_cosine(paint.tilt * M_PI / 180);
        double separation_max = 2 / std::sqrt(defaults.resin_index * defaults.resin_index - 1);
        auto table_of = [&](int flakes) {
            return visible_fraction_table(diameters, paint.density, paint.thickness * 1e-3, area_factor, separation_max,
                                          nodes, flakes);
        };
        VisibleFractionTable baked = bake_visible_fraction_table(diameters, paint.density, paint.thickness * 1e-3,
                                                                 area_factor, separation_max,
                                                                 visible_sampling_target(defaults.tolerance), 0.01);
        VisibleFractionTable half = table_of(2 * baked.flakes), reference = table_of(4 * baked.flakes);
        SparkleLaw law = sparkle_law(diameters);
        for (int k = 0; k < nodes; ++k) {
            VisibleSparkleLaw column = visible_sparkle_law(diameters, baked, k, 0.01);
            VisibleSparkleLaw truth = visible_sparkle_law(diameters, reference, k, 0.01);
            VisibleSparkleLaw halved = visible_sparkle_law(diameters, half, k, 0.01);
            double depth = ref_double::spk_equivalent_depth(baked.ratio[k] * (1 - baked.hidden[k]) /
                                                            diameters.size_moment(2));
            for (double n : counts) {
                auto exact = compound_poisson_quantiles_of_lattice(truth.masses, truth.step, n, levels);
                double table = quantile_error(
                    compound_poisson_quantiles_of_lattice(column.masses, column.step, n, levels), exact, n);
                double equivalent = quantile_error(compound_poisson_quantiles(law, depth, n, levels), exact, n);
                double noise = quantile_error(
                    compound_poisson_quantiles_of_lattice(halved.masses, halved.step, n, levels), exact, n);
                std::fprintf(f, "%s,%d,%.4f,%.5f,%g,%.5g,%.5g,%.5g\n", paint.name, baked.flakes, baked.separation[k],
                             baked.hidden[k], n, table, equivalent, noise);
            }
        }
        std::printf("occlusion shape: %s paint done\n", paint.name);
    }
    std::fclose(f);
}

std::string load_average() {
    FILE* f = std::fopen("/proc/loadavg", "r");
    if (!f) return "unknown";
    char text[128] = {0};
    if (!std::fgets(text, sizeof text, f)) text[0] = 0;
    std::fclose(f);
    std::string s(text);
    return s.substr(0, s.find('\n'));
}

}  // namespace

int main(int argc, char** argv) {
    std::string dir = argc > 1 ? argv[1] : ".";
    std::printf("load average before: %s\n", load_average().c_str());
    if (!std::getenv("POCL_MAX_PTHREAD_COUNT")) setenv("POCL_MAX_PTHREAD_COUNT", "1", 1);
    std::printf("costs on one thread: POCL_MAX_PTHREAD_COUNT=%s\n", std::getenv("POCL_MAX_PTHREAD_COUNT"));
    auto t0 = std::chrono::steady_clock::now();
    try {
        // Sections named after DIR run alone (e.g. `accuracy_map /tmp/acc occlusion_shape`).
        const std::pair<const char*, void (*)(const std::string&)> sections[] = {{"sum_law", sum_law_maps},
                                                                                 {"small_source", small_source_map},
                                                                                 {"grazing_line", grazing_line},
                                                                                 {"grazing_bake", grazing_bake},
                                                                                 {"occlusion_shape", occlusion_shape}};
        for (int a = 2; a < argc; ++a)
            if (std::none_of(std::begin(sections), std::end(sections),
                             [&](const auto& s) { return std::string(argv[a]) == s.first; }))
                throw std::runtime_error(std::string("unknown section ") + argv[a]);
        for (const auto& [name, run] : sections)
            if (argc <= 2 || std::any_of(argv + 2, argv + argc, [&](const char* a) { return std::string(a) == name; }))
                run(dir);
    } catch (const std::exception& e) {
        std::fprintf(stderr, "accuracy_map: %s\n", e.what());
        return 1;
    }
    std::printf("load average after: %s\n", load_average().c_str());
    std::printf("wrote "
                "%s/"
                "{sum_law,ground_truth,float_double,bake_switch,mc_samples,reference_check,small_source,grazing_line,"
                "grazing_bake,occlusion_shape}.csv"
                " in %.1f s\n",
                dir.c_str(), seconds_since(t0));
    return 0;
}
