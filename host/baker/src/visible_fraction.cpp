// SPDX-License-Identifier: Apache-2.0
#include "sparkle/visible_fraction.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <thread>

#include "sparkle/model.hpp"
#include "sparkle/shape_table.hpp"
#include "sparkle/version.hpp"
#include "sparkle/visible_fraction_store.hpp"

namespace sparkle {
namespace {

constexpr double kGoldenAngle = 2.399963229728653;  // π(3 − √5)

struct Occluder {
    double x, y, height, radius;
};

// The Boolean model, in the frame where the two copies of an occluder's footprint lie on the x
// axis: an occluder centred at c, height h above the flake, blocks the way in for the flake's
// points within its radius of c − h·t_l and the way out within its radius of c − h·t_v. Shifting
// every centre by h(t_l + t_v)/2 keeps a Poisson field Poisson, so the copies sit at c ∓ (hΔ/2)x̂.
// The occluders that can touch a flake of radius a at depth z at any Δ ≤ Δ_max lie in the box
// |x| ≤ zΔ_max/2 + r, |y| ≤ r, 0 < h < z, r = a + the largest occluder radius (diameter mean + 6
// spreads: the law beyond it has mass 1e-9).
class BooleanModel {
public:
    BooleanModel(const DiameterLaw& diameters, double flakes_per_area, double layer_thickness, double area_factor,
                 int points)
        : diameters_(diameters), density_(flakes_per_area / layer_thickness), shrink_(0.5 * std::sqrt(area_factor)),
          largest_(shrink_ * (diameters.mean() + 6 * diameters.spread())), points_(std::clamp(points, 1, 64)) {
        for (int i = 0; i < points_; ++i) {
            double rho = std::sqrt((i + 0.5) / points_), angle = i * kGoldenAngle;
            unit_x_[i] = rho * std::cos(angle);
            unit_y_[i] = rho * std::sin(angle);
        }
        for (int i = 0; i <= kRadiusSteps; ++i)
            radius_table_[i] = shrink_ * diameters.quantile(double(i) / kRadiusSteps);
    }

    int points() const { return points_; }

    // The flake's points: a sunflower pattern of equal-area points turned by `turn`; the occluders
    // of stream (key, index) for a flake of radius a at depth z, up to separation Δ_max.
    void place(double a, double z, double separation_max, double turn, uint32_t key, uint32_t index) {
        a_ = a;
        const double ct = std::cos(turn), st = std::sin(turn);
        for (int i = 0; i < points_; ++i) {  // the unit pattern (unit_x_, unit_y_) turned and scaled
            px_[i] = float(a * (unit_x_[i] * ct - unit_y_[i] * st));
            py_[i] = float(a * (unit_x_[i] * st + unit_y_[i] * ct));
        }
        double u[4];
        uint32_t draw = 1;
        double reach = a + largest_, half_x = 0.5 * z * separation_max + reach;
        double expected = density_ * 2 * half_x * 2 * reach * z;
        // Poisson(expected) by inversion in parts of mean <= 64 (e^{−64} stays normal): part p has
        // mean min(expected − 64p, 64), for p < ⌈expected/64⌉ (64p and the difference are exact).
        int count = 0;
        const long long parts = expected > 0 ? (long long)std::ceil(expected / 64) : 0;
        for (long long part = 0; part < parts; ++part) {
            double m = std::min(expected - 64.0 * double(part), 64.0), term = std::exp(-m), cdf = term;
            uniforms(key, index, draw++, u);
            for (int j = 1; u[0] > cdf && j < 100000; ++j) {
                term *= m / j;
                cdf += term;
                ++count;
            }
        }
        occluders_.clear();
        for (int o = 0; o < count; ++o) {
            uniforms(key, index, draw++, u);
            occluders_.push_back({(2 * u[0] - 1) * half_x, (2 * u[1] - 1) * reach, z * u[2], radius_of(u[3])});
        }
    }

    // Points of the placed flake that no footprint covers at separation Δ. The point test runs on
    // all 64 slots in float, branch-free, so that the compiler vectorises it (slots beyond
    // points() start blocked); whether every point is blocked is checked every 8 occluders. On
    // x86-64 it is also built for AVX2 (without FMA, so that every clone rounds alike) and chosen
    // at load time: the simulation runs 1.3× faster than with SSE2's four lanes.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
    __attribute__((target_clones("avx2", "default")))
#endif
    int seen(double separation) const {
        alignas(64) int32_t blocked[64];
        for (int i = 0; i < 64; ++i) blocked[i] = i < points_ ? 0 : -1;
        int since_check = 0;
        for (const Occluder& c : occluders_) {
            double reach2 = (a_ + c.radius) * (a_ + c.radius);
            const float r2 = float(c.radius * c.radius);
            for (double side : {-1.0, 1.0}) {
                double cx = c.x + side * 0.5 * c.height * separation, cy = c.y;
                if (cx * cx + cy * cy >= reach2) continue;
                const float fx = float(cx), fy = float(cy);
                for (int i = 0; i < 64; ++i) {
                    float dx = px_[i] - fx, dy = py_[i] - fy;
                    blocked[i] |= -int32_t(dx * dx + dy * dy < r2);
                }
            }
            if (++since_check == 8) {
                since_check = 0;
                int32_t all = -1;
                for (int32_t b : blocked) all &= b;
                if (all) return 0;
            }
        }
        int count = 0;
        for (int32_t b : blocked) count += b == 0;
        return count;
    }

    // Four uniforms in (0, 1) from Philox4x32-10, counter (index, draw), keyed apart from every
    // other stream of the project.
    static void uniforms(uint32_t key, uint32_t index, uint32_t draw, double* u) {
        unsigned int counter[4] = {index, draw, 0x0CC1u, 0x5EEDu}, k[2] = {0x7A11F1A4u ^ key, 0x0B5C0DE5u}, out[4];
        ref_double::spk_philox(counter, k, out);
        for (int i = 0; i < 4; ++i) u[i] = (double(out[i] >> 8) + 0.5) * 5.9604644775390625e-8;
    }

private:
    // An occluder's footprint radius from a uniform u: the diameter law's quantile, interpolated
    // linearly in a table of 4096 steps inside [1/64, 1 − 1/64] (relative error at most 3.6e-6
    // for the default law, measured against the exact quantile at 8 points per step; 9e-3 if the
    // table reached 1/4096, where the quantile curves fast) and exact outside.
    static constexpr int kRadiusSteps = 4096;
    double radius_of(double u) const {
        double x = u * kRadiusSteps;
        int i = int(x);
        if (i < kRadiusSteps / 64 || i >= kRadiusSteps - kRadiusSteps / 64) return shrink_ * diameters_.quantile(u);
        return radius_table_[i] + (x - i) * (radius_table_[i + 1] - radius_table_[i]);
    }

    // Largest alignment first (optin.performance.Padding).
    alignas(64) float px_[64] = {}, py_[64] = {};
    double a_ = 0, unit_x_[64] = {}, unit_y_[64] = {}, radius_table_[kRadiusSteps + 1] = {};
    const DiameterLaw diameters_;
    double density_, shrink_, largest_;
    std::vector<Occluder> occluders_;
    int points_;
};

// Depths are stratified over [0, z_max], z_max = H·min(1, 28/μH): deeper flakes are hidden but
// for e^{−28} (a point's visibility is at most e^{−μz}, §4), and count as hidden; diameters are
// stratified by an odd-multiplier permutation of the same strata.
struct SimulatedFlakes {
    double extent = 1;  // z_max / H
    int flakes = 0, points = 0;
    std::vector<double> separation;
    std::vector<double> size;       // s = d²/<d²> per flake
    std::vector<uint32_t> stratum;  // the flake's diameter stratum [stratum, stratum + 1)/flakes
    std::vector<int> visible;       // [node][flake]: points seen
};

SimulatedFlakes simulate_flakes(const DiameterLaw& diameters, double flakes_per_area, double layer_thickness,
                                double area_factor, double separation_max, int nodes, int flakes, int points) {
    SimulatedFlakes sim;
    int power = 1;
    while (power < flakes) power *= 2;  // the diameter strata permute by an odd multiplier mod 2^k
    sim.flakes = flakes = power;
    sim.points = std::clamp(points, 1, 64);
    for (int k = 0; k < nodes; ++k) sim.separation.push_back(separation_max * k / std::max(1, nodes - 1));
    double cover = flakes_per_area * diameters.mean_area() * area_factor;  // μH
    sim.extent = cover > 28 ? 28 / cover : 1.0;
    double mean_d2 = diameters.raw_moment(2);
    sim.visible.assign(size_t(nodes) * flakes, 0);
    sim.size.assign(flakes, 0.0);
    sim.stratum.assign(flakes, 0);
    // The odd multiplier nearest flakes·(√5 − 1)/2: a Fibonacci-like lattice pairs the depth and
    // diameter strata evenly at every power of two (a fixed 0x9E3779B1 mod 2^k does not: at 2^17 its
    // ratio is 0.738, and the laws' error there was twice that at 2^16 and 2^18).
    const uint32_t multiplier = uint32_t(std::floor(flakes * 0.6180339887498949 / 2)) * 2 + 1;
    int workers = std::max(1, std::min(int(std::thread::hardware_concurrency()), flakes));
    std::vector<std::thread> threads;
    threads.reserve(workers);
    for (int w = 0; w < workers; ++w)
        threads.emplace_back([&, w] {
            BooleanModel model(diameters, flakes_per_area, layer_thickness, area_factor, points);
            for (int f = w; f < flakes; f += workers) {
                double u[4];
                BooleanModel::uniforms(0, uint32_t(f), 0, u);
                double z = sim.extent * layer_thickness * (f + u[0]) / flakes;
                uint32_t strata = uint32_t(uint64_t(f) * multiplier % uint32_t(flakes));
                double d = diameters.quantile((strata + u[1]) / flakes);
                sim.size[f] = d * d / mean_d2;
                sim.stratum[f] = strata;
                model.place(0.5 * d, z, separation_max, 2 * M_PI * u[2], 0, uint32_t(f));
                for (int k = 0; k < nodes; ++k) sim.visible[size_t(k) * flakes + f] = model.seen(sim.separation[k]);
            }
        });
    for (auto& th : threads) th.join();
    return sim;
}

}  // namespace

namespace {

// The table of the simulated flakes f ≡ part (mod parts), or of all of them for parts = 1: the
// flakes are in depth order, so every part is itself stratified over the whole depth range.
VisibleFractionTable summarise(const SimulatedFlakes& sim, int part, int parts) {
    VisibleFractionTable t;
    const int nodes = int(sim.separation.size());
    const int count = (sim.flakes - part + parts - 1) / parts;  // flakes in the part
    t.flakes = count;
    t.points = sim.points;
    t.separation = sim.separation;
    t.classes = std::min(kVisibleFractionClasses, sim.flakes);
    t.histogram.assign(size_t(nodes) * t.classes * t.points, 0.0);
    const double extent = sim.extent;
    // Sums in a fixed order: the table does not depend on the number of threads.
    for (int k = 0; k < nodes; ++k) {
        double hidden = 0, first = 0, second = 0;
        for (int f = part; f < sim.flakes; f += parts) {
            int seen = sim.visible[size_t(k) * sim.flakes + f];
            double phi = double(seen) / t.points;
            hidden += seen == 0;
            first += sim.size[f] * phi;
            second += sim.size[f] * sim.size[f] * phi * phi;
            if (seen == 0) continue;
            int c = int(uint64_t(sim.stratum[f]) * t.classes / sim.flakes);
            t.histogram[(size_t(k) * t.classes + c) * t.points + seen - 1] += extent / count;
        }
        t.hidden.push_back(1 - extent + extent * hidden / count);
        t.mean.push_back(extent * first / count);
        t.ratio.push_back(first > 0 ? second * count / (extent * first * first) : 1.0);
    }
    return t;
}

}  // namespace

VisibleFractionTable visible_fraction_table(const DiameterLaw& diameters, double flakes_per_area,
                                            double layer_thickness, double area_factor, double separation_max,
                                            int nodes, int flakes, int points, int replicates) {
    SimulatedFlakes sim = simulate_flakes(diameters, flakes_per_area, layer_thickness, area_factor, separation_max,
                                          nodes, flakes, points);
    VisibleFractionTable t = summarise(sim, 0, 1);
    for (int r = 0; r < replicates; ++r) t.replicates.push_back(summarise(sim, r, replicates));
    return t;
}

// E[d²; lo < d < hi] under the untruncated normal law of the diameters, X = μ + σZ:
// μ²ΔΦ + 2μσ(φ(α) − φ(β)) + σ²(ΔΦ + αφ(α) − βφ(β)), α, β the bounds in units of σ.
static double partial_second_moment(const DiameterLaw& law, double lo, double hi) {
    double mu = law.mean(), sigma = law.spread();
    double a = (lo - mu) / sigma, b = (hi - mu) / sigma;
    auto pdf = [](double x) { return std::isfinite(x) ? std::exp(-0.5 * x * x) / std::sqrt(2 * M_PI) : 0.0; };
    auto xpdf = [&](double x) { return std::isfinite(x) ? x * pdf(x) : 0.0; };
    double mass = normal_cdf(b) - normal_cdf(a);
    return mu * mu * mass + 2 * mu * sigma * (pdf(a) - pdf(b)) + sigma * sigma * (mass + xpdf(a) - xpdf(b));
}

VisibleSparkleLaw visible_sparkle_law(const DiameterLaw& diameters, const VisibleFractionTable& table, int node,
                                      double step) {
    VisibleSparkleLaw law;
    law.hidden = table.hidden[node];
    law.step = step;
    const int C = table.classes, P = table.points;
    const double mean_d2 = diameters.raw_moment(2);
    const bool fixed = !(diameters.spread() > 0);
    // Each class's diameter bounds and E[s | c].
    std::vector<double> bound(C + 1), class_mean(C, 1.0);
    for (int c = 0; c <= C; ++c) bound[c] = c == 0 ? 0.0 : c == C ? INFINITY : diameters.quantile(double(c) / C);
    if (!fixed) {
        double cut = normal_cdf(-diameters.mean() / diameters.spread());
        for (int c = 0; c < C; ++c)
            class_mean[c] = C * partial_second_moment(diameters, bound[c], bound[c + 1]) / (1 - cut) / mean_d2;
    }
    const double* w = table.histogram.data() + size_t(node) * C * P;
    double visible = 0, first = 0;
    for (int c = 0; c < C; ++c)
        for (int k = 1; k <= P; ++k) {
            visible += w[c * P + k - 1];
            first += w[c * P + k - 1] * class_mean[c] * k / P;
        }
    if (!(visible > 0)) {  // every aligned flake hidden: one sparkle of the mean, never drawn (N = 0)
        law.masses = {0.0, 1.0};
        for (int j = 0; j <= 4; ++j) law.moment[j] = 1;
        return law;
    }
    const double norm = first / visible;  // E[sφ | φ > 0]
    // Up to 6.5 spreads above the mean diameter: the mass beyond is 4e-11.
    const double d_top = fixed ? diameters.mean() : diameters.mean() + 6.5 * diameters.spread();
    const double y_top = d_top * d_top / mean_d2 / norm;
    const int cells = int(std::ceil(y_top / step)) + 2;
    // F_Y at the cell edges e_m = (m − ½)·step, m = 0 … cells: each class and count adds its
    // share times F_{s|c}(e·norm·P/k) where that lies within the class, all of it above.
    std::vector<double> cdf(cells + 1, 0.0), above(cells + 2, 0.0);
    for (int c = 0; c < C; ++c)
        for (int k = 1; k <= P; ++k) {
            double share = w[c * P + k - 1];
            if (!(share > 0)) continue;
            double scale = norm * P / k;  // s = y·scale
            if (fixed) {
                int m = std::min(cells, int(std::floor(1.0 / scale / step + 0.5)) + 1);
                above[m] += share;
                continue;
            }
            double s_lo = bound[c] * bound[c] / mean_d2, s_hi = bound[c + 1] * bound[c + 1] / mean_d2;
            int m_lo = std::max(0, int(std::ceil(s_lo / scale / step + 0.5)));
            int m_hi = std::isfinite(s_hi) ? std::min(cells, int(std::floor(s_hi / scale / step + 0.5))) : cells;
            for (int m = m_lo; m <= m_hi; ++m) {
                double s = std::max(0.0, (m - 0.5) * step * scale);
                double f = std::clamp(C * diameters.cdf(std::sqrt(s * mean_d2)) - c, 0.0, 1.0);
                cdf[m] += share * f;
            }
            above[m_hi + 1] += share;
        }
    double running = 0;
    for (int m = 0; m <= cells; ++m) cdf[m] += running += above[m];
    law.masses.resize(cells);
    double moment[5] = {};
    for (int m = 0; m < cells; ++m) {
        double mass = std::max(0.0, cdf[m + 1] - cdf[m]) / visible;
        law.masses[m] = mass;
        double lo = std::max(0.0, (m - 0.5)), hi = m + 0.5;  // the cell, in steps (the first starts at 0)
        for (int j = 0; j <= 4; ++j)
            moment[j] += mass * (std::pow(hi, j + 1) - std::pow(lo, j + 1)) / ((j + 1) * (hi - lo)) * std::pow(step, j);
    }
    for (int j = 0; j <= 4; ++j) law.moment[j] = moment[j] / moment[0] / std::pow(moment[1] / moment[0], j);
    return law;
}

double visible_law_sampling_error(const DiameterLaw& diameters, const VisibleFractionTable& table, double step) {
    const int parts = int(table.replicates.size()), nodes = int(table.separation.size());
    if (parts < 2) return INFINITY;
    const std::vector<double> levels(quantile_levels().begin(), quantile_levels().end());
    const double count = 1e-3;
    std::vector<double> worst(nodes, 0.0);
    std::vector<std::thread> threads;
    const int workers = std::max(1, std::min(nodes, int(std::thread::hardware_concurrency())));
    threads.reserve(workers);
    for (int w = 0; w < workers; ++w)
        threads.emplace_back([&, w] {
            for (int k = w; k < nodes; k += workers) {
                auto quantiles_of = [&](const VisibleFractionTable& t) {
                    VisibleSparkleLaw law = visible_sparkle_law(diameters, t, k, step);
                    return compound_poisson_quantiles_of_lattice(law.masses, law.step, count, levels);
                };
                std::vector<double> pooled = quantiles_of(table);
                std::vector<std::vector<double>> parts_q;
                for (const VisibleFractionTable& r : table.replicates) parts_q.push_back(quantiles_of(r));
                const double spread = pooled[14] - pooled[5];
                for (size_t i = 0; i < levels.size(); ++i) {
                    double mean = 0, square = 0;
                    for (const auto& q : parts_q) mean += q[i] / parts;
                    for (const auto& q : parts_q) square += (q[i] - mean) * (q[i] - mean);
                    double error = std::sqrt(square / (parts - 1) / parts) / spread;
                    worst[k] = std::max(worst[k], std::isfinite(error) ? error : INFINITY);
                }
            }
        });
    for (auto& t : threads) t.join();
    return *std::max_element(worst.begin(), worst.end());
}

// The simulation's own revision: a change to it (its random numbers, strata, sizes or estimate)
// must change the cache's keys.
constexpr int kVisibleFractionRevision = 2;

VisibleFractionTable bake_visible_fraction_table(const DiameterLaw& diameters, double flakes_per_area,
                                                 double layer_thickness, double area_factor, double separation_max,
                                                 double sampling_target, double step, int nodes_refined,
                                                 const std::string& cache_dir) {
    auto key_of = [&](int nodes) {
        char key[640];
        std::snprintf(key, sizeof key,
                      "sparkle %s revision %d; diameter %.17g %.17g; flakes_per_area %.17g; layer %.17g; "
                      "area_factor %.17g; separation_max %.17g; sampling_target %.17g; step %.17g; nodes %d; "
                      "refined %d; flakes %d..%d..%d, occluders %.17g; replicates %d; classes %d; points 64",
                      kVersion, kVisibleFractionRevision, diameters.mean(), diameters.spread(), flakes_per_area,
                      layer_thickness, area_factor, separation_max, sampling_target, step, SPK_HIDDEN_NODES, nodes,
                      kVisibleFractionFlakesLeast, kVisibleFractionFlakesFirst, kVisibleFractionFlakesMost,
                      kVisibleFractionOccluderBudget, kVisibleFractionReplicates, kVisibleFractionClasses);
        return std::string(key);
    };
    auto cached = [&](int nodes, const auto& simulate) {
        const std::string key = key_of(nodes);
        const std::string path = cache_dir.empty() ? "" : visible_fraction_cache_path(cache_dir, key);
        VisibleFractionTable t;
        if (!path.empty() && read_visible_fraction_table(path, key, t)) return t;
        t = simulate();
        t.replicates.clear();
        if (!path.empty()) write_visible_fraction_table(path, key, t);
        return t;
    };
    // The cost is that of the occluders placed: per flake at depth z, D·(zΔ_max + 2r)·2r·z in the
    // box of BooleanModel::place (r = the mean flake radius + the largest footprint radius), on
    // average D·2r·(Δ_max z_max²/3 + r·z_max) over the stratified depths. Thick layers with few
    // occluders touching (the box grows as z², the flake's chance of meeting them does not) get
    // fewer flakes rather than minutes.
    const double cover = flakes_per_area * diameters.mean_area() * area_factor;
    const double z_max = layer_thickness * (cover > 28 ? 28 / cover : 1.0);
    const double reach = 0.5 * diameters.mean() +
                         0.5 * std::sqrt(area_factor) * (diameters.mean() + 6 * diameters.spread());
    const double per_flake = flakes_per_area / layer_thickness * 2 * reach *
                             (separation_max * z_max * z_max / 3 + reach * z_max);
    int most = kVisibleFractionFlakesMost;
    while (most > kVisibleFractionFlakesLeast && most * per_flake > kVisibleFractionOccluderBudget) most /= 2;
    VisibleFractionTable bake = cached(0, [&] {
        int flakes = std::min(kVisibleFractionFlakesFirst, most);
        for (;;) {
            VisibleFractionTable t = visible_fraction_table(diameters, flakes_per_area, layer_thickness, area_factor,
                                                            separation_max, SPK_HIDDEN_NODES, flakes, 64,
                                                            kVisibleFractionReplicates);
            t.sampling_error = visible_law_sampling_error(diameters, t, step);
            if (!(t.sampling_error > sampling_target) || flakes >= most) return t;
            // The error falls as 1/√flakes: enough for the target with a tenth to spare, at least
            // twice as many.
            double wanted = flakes * 1.1 * std::pow(t.sampling_error / sampling_target, 2);
            while (flakes < wanted && flakes < most) flakes *= 2;
        }
    });
    if (nodes_refined <= 0) return bake;
    return cached(nodes_refined, [&] {
        VisibleFractionTable t = visible_fraction_table(diameters, flakes_per_area, layer_thickness, area_factor,
                                                        separation_max, nodes_refined, bake.flakes, 64);
        t.sampling_error = bake.sampling_error;
        return t;
    });
}

double visible_fraction_sample(const DiameterLaw& diameters, double flakes_per_area, double layer_thickness,
                               double area_factor, double diameter, double depth, double separation, uint32_t key,
                               uint32_t index, int points) {
    // One model per thread and paint: building its radius table costs 4097 quantiles, and tests
    // draw tens of thousands of single flakes of one paint.
    struct Cached {
        std::array<double, 6> paint;
        std::unique_ptr<BooleanModel> model;
    };
    static thread_local Cached cached;
    const std::array<double, 6> paint{diameters.mean(), diameters.spread(), flakes_per_area,
                                      layer_thickness,  area_factor,        double(points)};
    if (!cached.model || cached.paint != paint) {
        cached.model = std::make_unique<BooleanModel>(diameters, flakes_per_area, layer_thickness, area_factor, points);
        cached.paint = paint;
    }
    BooleanModel& model = *cached.model;
    double u[4];
    BooleanModel::uniforms(key, index, 0, u);
    model.place(0.5 * diameter, depth, separation, 2 * M_PI * u[2], key, index);
    return double(model.seen(separation)) / model.points();
}

}  // namespace sparkle
