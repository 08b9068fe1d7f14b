// SPDX-License-Identifier: Apache-2.0
#include "sparkle/lookup_check.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <stdexcept>
#include <thread>

namespace sparkle {
namespace {

// splitmix64: uniform numbers in (0, 1) as a pure function of (seed, point, draw), so that the
// points do not depend on the thread count.
double uniform(uint64_t seed, uint64_t point, uint64_t draw) {
    uint64_t z = seed * 0x9e3779b97f4a7c15ull + point * 0xbf58476d1ce4e5b9ull + draw * 0x94d049bb133111ebull;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    z ^= z >> 31;
    return (double(z >> 11) + 0.5) * 0x1.0p-53;
}

// A direction θ from the normal, azimuth φ.
void direction(double theta, double phi, double* w) {
    w[0] = std::sin(theta) * std::cos(phi);
    w[1] = std::sin(theta) * std::sin(phi);
    w[2] = std::cos(theta);
}

double degrees(double z) { return std::acos(std::clamp(z, -1.0, 1.0)) * 180 / M_PI; }

// θ of a direction uniform in cos θ up to `max_deg` from the normal.
double uniform_theta(double u, double max_deg) { return std::acos(1 - (1 - u) * (1 - std::cos(max_deg * M_PI / 180))); }
// θ toward grazing: 65°–89.5° for the whole hemisphere, else the last 24.5° below the maximum.
double grazing_theta(double u, double max_deg) {
    const double hi = std::min(89.5, max_deg), lo = hi == 89.5 ? 65 : std::max(0.0, hi - 24.5);
    return (lo + (hi - lo) * u) * M_PI / 180;
}

// Point `index` of the check: strategy index mod 3 (uniform, specular lobe, grazing), within the
// scene's largest light and view angles (scene-light-angle-max, scene-view-angle-max; the whole
// hemisphere by default); draws again (a new draw index) until both directions are above the
// horizon and within them (the lobe's draws, after 1000 misses, as the uniform ones).
void draw_point(const BakeConfig& c, double light_max, double view_max, uint64_t seed, uint64_t index, LookupPoint& p) {
    const int strategy = int(index % 3);
    const double lobe = std::min(0.49 * M_PI, 2 * c.tilt_spread * M_PI / 180 * c.resin_index);
    const double cos_light = std::cos(light_max * M_PI / 180), cos_view = std::cos(view_max * M_PI / 180);
    for (uint64_t attempt = 0;; ++attempt) {
        auto u = [&](int k) { return uniform(seed, index, attempt * 8 + k); };
        if (strategy == 0 || (strategy == 1 && attempt >= 1000)) {
            direction(uniform_theta(u(0), light_max), 2 * M_PI * u(1), p.l);
            direction(uniform_theta(u(2), view_max), 2 * M_PI * u(3), p.v);
        } else if (strategy == 1) {
            ref_double::spk_texel_directions(lobe * u(0), 0.5 * M_PI * u(1), M_PI * u(2), p.l, p.v);
        } else if (u(4) < 0.5) {
            direction(grazing_theta(u(0), light_max), 2 * M_PI * u(1), p.l);
            direction(uniform_theta(u(2), view_max), 2 * M_PI * u(3), p.v);
        } else {
            direction(grazing_theta(u(0), view_max), 2 * M_PI * u(1), p.v);
            direction(uniform_theta(u(2), light_max), 2 * M_PI * u(3), p.l);
        }
        p.level = std::min(c.levels - 1, int(u(5) * c.levels));
        if (p.l[2] > 1e-6 && p.v[2] > 1e-6 && p.l[2] >= cos_light - 1e-12 && p.v[2] >= cos_view - 1e-12) break;
    }
    p.max_angle_deg = std::max(degrees(p.l[2]), degrees(p.v[2]));
}

double percentile(std::vector<double>& x, double q) {
    if (x.empty()) return 0;
    size_t k = size_t(std::floor(q * double(x.size() - 1)));
    std::nth_element(x.begin(), x.begin() + long(k), x.end());
    return x[k];
}

}  // namespace

void direct_statistics(const BakeSetup& setup, const double l[3], const double v[3], int level,
                       double out[kChannelCount]) {
    const ref_double::SparkleParams& P = setup.params_double;
    double base[SPK_CH_QUANTILE], depth[3];
    int source = ref_double::spk_direction_moments(&P, l, v, base, depth);
    ref_double::spk_level_statistics(&P, setup.shape.values.data(), base, depth, source, level, 1.0, out);
}

const char* check_quantity_name(int quantity) {
    static const char* names[kCheckQuantityCount] = {"N", "mean.RGB", "var.RGB", "quantiles"};
    return names[quantity];
}

const std::vector<std::pair<double, double>>& check_bands() {
    static const std::vector<std::pair<double, double>> bands = {{0, 45},  {45, 65}, {65, 75},
                                                                 {75, 80}, {80, 85}, {85, 90}};
    return bands;
}

LookupCheck check_lookup(const Lut& lut, size_t samples, uint64_t seed, int threads, double reference_tolerance,
                         double light_angle_max, double view_angle_max) {
    using Clock = std::chrono::steady_clock;
    LookupCheck check;
    const BakeConfig& c = lut.config;
    auto t0 = Clock::now();
    // The reference: the model at exact directions, prepared as the LUT's configuration prepares it
    // (the same shape table; the axes' domain enters only through the range of shape coordinates an
    // interference paint's table spans), so that the error is the lookup's alone.
    BakeConfig reference = c;
    if (reference_tolerance != 0) {
        reference.tolerance = reference_tolerance;
        const std::vector<std::string> errors = validate(reference);
        if (!errors.empty()) throw std::invalid_argument("the reference: " + errors.front());
    }
    check.reference_tolerance = reference.tolerance;
    const BakeSetup setup = prepare_bake(reference);
    const LutSampler sampler(lut);
    check.light_angle_max = light_angle_max > 0 ? light_angle_max : c.scene_light_angle_max;
    check.view_angle_max = view_angle_max > 0 ? view_angle_max : c.scene_view_angle_max;
    check.setup_seconds = std::chrono::duration<double>(Clock::now() - t0).count();

    // Per level: the floors of the relative errors and the largest N.
    std::vector<std::array<double, SPK_CH_QUANTILE>> floors(size_t(c.levels));
    const size_t per_level = lut.texels_per_level();
    for (int level = 0; level < c.levels; ++level) {
        floors[level].fill(0);
        for (size_t t = 0; t < per_level; ++t)
            for (int ch = 0; ch < SPK_CH_QUANTILE; ++ch)
                floors[level][ch] = std::max(floors[level][ch], double(lut.value(ch, level * per_level + t)));
    }

    auto t1 = Clock::now();
    samples = std::max<size_t>(3, samples / 3 * 3);
    check.points.resize(samples);
    std::atomic<size_t> next{0};
    auto work = [&] {
        for (size_t i; (i = next.fetch_add(1)) < samples;) {
            LookupPoint& p = check.points[i];
            draw_point(c, check.light_angle_max, check.view_angle_max, seed, i, p);
            double ref[kChannelCount];
            direct_statistics(setup, p.l, p.v, p.level, ref);
            const TexelStats got = sampler.lookup(p.l, p.v, p.level);
            p.outside_domain = got.outside_domain;
            const auto& top = floors[p.level];
            auto relative = [&](double value, double exact, int channel) {
                return std::fabs(value - exact) / std::max(std::fabs(exact), 1e-3 * top[channel]);
            };
            p.peak = ref[SPK_CH_N] >= 0.1 * top[SPK_CH_N];
            p.error[kCheckN] = relative(got.count, ref[SPK_CH_N], SPK_CH_N);
            p.error[kCheckMean] = p.error[kCheckVar] = 0;
            for (int k = 0; k < 3; ++k) {
                p.error[kCheckMean] = std::max(p.error[kCheckMean],
                                               relative(got.mean[k], ref[SPK_CH_MEAN + k], SPK_CH_MEAN + k));
                p.error[kCheckVar] = std::max(p.error[kCheckVar],
                                              relative(got.var[k], ref[SPK_CH_VAR + k], SPK_CH_VAR + k));
            }
            // The quantiles as the draw uses them: over their sampled mean (it draws mean·X/E[X]), so
            // that an N off by 0.3 % at N = 10⁶ (a whole spread of X there) is not counted twice.
            const double* levels = quantile_levels().data();
            const double m_got = ref_double::spk_sampled_mean(levels, got.quantile);
            const double m_exact = ref_double::spk_sampled_mean(levels, ref + SPK_CH_QUANTILE);
            const double unit_got = m_got > 0 ? 1 / m_got : 0, unit_exact = m_exact > 0 ? 1 / m_exact : 0;
            const double spread = (ref[SPK_CH_QUANTILE + 14] - ref[SPK_CH_QUANTILE + 5]) * unit_exact;  // u = 0.9, 0.1
            p.error[kCheckQuantiles] = 0;
            for (int q = 0; q < kQuantileCount; ++q) {
                double exact = ref[SPK_CH_QUANTILE + q] * unit_exact;
                double diff = std::fabs(got.quantile[q] * unit_got - exact);
                p.error[kCheckQuantiles] = std::max(
                    p.error[kCheckQuantiles], spread > 0 ? diff / spread : diff / std::max(std::fabs(exact), 1e-30));
            }
        }
    };
    int n = threads > 0 ? threads : int(std::max(1u, std::thread::hardware_concurrency()));
    std::vector<std::thread> pool;
    for (int k = 1; k < n; ++k) pool.emplace_back(work);
    work();
    for (auto& t : pool) t.join();

    for (const LookupPoint& p : check.points) check.outside_domain += p.outside_domain;
    // The summary.
    auto summarise = [&](const std::string& name, auto&& member) {
        CheckRegion region;
        region.name = name;
        for (int q = 0; q < kCheckQuantityCount; ++q) {
            std::vector<double> x;
            for (const LookupPoint& p : check.points)
                if (member(p)) x.push_back(p.error[q]);
            region.points = x.size();
            region.percentiles[q] = {percentile(x, 0.5), percentile(x, 0.9), percentile(x, 0.99),
                                     x.empty() ? 0 : *std::max_element(x.begin(), x.end())};
        }
        check.regions.push_back(region);
    };
    for (const auto& [lo, hi] : check_bands()) {
        char name[64];
        std::snprintf(name, sizeof name, "%g-%g deg", lo, hi);
        summarise(name,
                  [lo = lo, hi = hi](const LookupPoint& p) { return p.max_angle_deg >= lo && p.max_angle_deg < hi; });
    }
    summarise("peak, < 85 deg", [](const LookupPoint& p) { return p.peak && p.max_angle_deg < kPeakFlankMaxAngle; });
    summarise("flank, < 85 deg", [](const LookupPoint& p) { return !p.peak && p.max_angle_deg < kPeakFlankMaxAngle; });
    summarise("all", [](const LookupPoint&) { return true; });
    check.check_seconds = std::chrono::duration<double>(Clock::now() - t1).count();
    return check;
}

GridFigure grid_figure(const LookupCheck& check) {
    GridFigure f;
    std::array<std::vector<double>, kCheckQuantityCount> errors;
    for (const LookupPoint& p : check.points) {
        if (!(p.max_angle_deg < kPeakFlankMaxAngle)) continue;
        ++f.points;
        for (int q = 0; q < kCheckQuantityCount; ++q) errors[q].push_back(p.error[q]);
    }
    for (int q = 0; q < kCheckQuantityCount; ++q) {
        f.p99[q] = percentile(errors[q], 0.99);  // as the summary's regions take it
        f.worst = std::max(f.worst, f.p99[q]);
        f.max[q] = errors[q].empty() ? 0 : *std::max_element(errors[q].begin(), errors[q].end());
        f.worst_max = std::max(f.worst_max, f.max[q]);
    }
    return f;
}

}  // namespace sparkle
