// SPDX-License-Identifier: Apache-2.0
// Monte-Carlo tracer of an explicit flake layer (sparkle/multi_bounce.hpp).
#include "sparkle/multi_bounce.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <thread>
#include <utility>

#include "sparkle/model.hpp"

namespace sparkle {

namespace {

constexpr double kPi = 3.141592653589793;
constexpr double kRouletteWeight = 1e-3;
constexpr int kMaxSegments = 100000;

struct Disc {
    double c[3];  // centre (x, y, height; height = −depth), in the frame of the cell it is stored in
    double m[3];  // unit normal
    double radius2;
    int id;
};

struct Box {
    double side = 0, cell = 0;
    int cells = 0;
    std::vector<int> start;  // cells·cells + 1 offsets into discs
    std::vector<Disc> discs;
    size_t flakes = 0;
};

long long floor_div(long long a, long long b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

// β from the density ∝ exp(−β²/2σ²) sin β on [0, π/2]: Rayleigh truncated to [0, π/2] by
// inversion, accepted with sin β / β.
double draw_tilt(double sigma, std::mt19937_64& rng) {
    if (sigma <= 0) return 0.0;
    std::uniform_real_distribution<double> U(0.0, 1.0);
    double cut = -std::expm1(-(kPi / 2) * (kPi / 2) / (2 * sigma * sigma));
    for (;;) {
        double beta = std::sqrt(-2 * sigma * sigma * std::log1p(-U(rng) * cut));
        if (beta == 0 || U(rng) * beta <= std::sin(beta)) return beta;
    }
}

Box make_box(const MultiBounceSetup& s, std::mt19937_64& rng) {
    Box box;
    box.side = s.box_side;
    box.cells = std::max(1, int(std::ceil(s.box_side / s.cell_side)));
    box.cell = s.box_side / box.cells;
    std::uniform_real_distribution<double> U(0.0, 1.0);
    std::normal_distribution<double> G(0.0, 1.0);
    std::poisson_distribution<long long> count(s.flakes_per_area * s.box_side * s.box_side);
    long long n = count(rng);
    box.flakes = size_t(n);
    std::vector<std::vector<Disc>> cells(size_t(box.cells) * box.cells);
    for (long long f = 0; f < n; ++f) {
        Disc d;
        double x = U(rng) * s.box_side, y = U(rng) * s.box_side;
        d.c[2] = -U(rng) * s.layer_thickness;
        double diameter;
        do diameter = s.diameter_mean + s.diameter_spread * G(rng);
        while (diameter <= 0);
        double beta = draw_tilt(s.tilt_sigma, rng), phi = 2 * kPi * U(rng);
        d.m[0] = std::sin(beta) * std::cos(phi);
        d.m[1] = std::sin(beta) * std::sin(phi);
        d.m[2] = std::cos(beta);
        double a = diameter / 2;
        d.radius2 = a * a;
        d.id = int(f);
        // Every cell that the disc's lateral bounding square overlaps (unwrapped indices), the
        // centre moved to the periodic image next to that cell.
        long long i0 = (long long)std::floor((x - a) / box.cell), i1 = (long long)std::floor((x + a) / box.cell);
        long long j0 = (long long)std::floor((y - a) / box.cell), j1 = (long long)std::floor((y + a) / box.cell);
        for (long long i = i0; i <= i1; ++i)
            for (long long j = j0; j <= j1; ++j) {
                long long wi = floor_div(i, box.cells), wj = floor_div(j, box.cells);
                Disc e = d;
                e.c[0] = x - double(wi) * s.box_side;
                e.c[1] = y - double(wj) * s.box_side;
                cells[size_t((i - wi * box.cells) * box.cells + (j - wj * box.cells))].push_back(e);
            }
    }
    box.start.assign(cells.size() + 1, 0);
    for (size_t k = 0; k < cells.size(); ++k) box.start[k + 1] = box.start[k] + int(cells[k].size());
    box.discs.reserve(size_t(box.start.back()));
    for (auto& c : cells) box.discs.insert(box.discs.end(), c.begin(), c.end());
    return box;
}

// Nearest flake along p + t·w, 0 < t < t_max, other than `skip`, whose hit lies inside the resin
// (bottom < height < top). Walks the lateral grid cell by cell (Amanatides–Woo), with periodic images.
// Returns the flake's index in box.discs (−1: none) and its t.
int nearest_flake(const Box& box, double top, double bottom, const double* p, const double* w, double t_max, int skip,
                  double* t_hit) {
    double cell = box.cell;
    long long ci = (long long)std::floor(p[0] / cell), cj = (long long)std::floor(p[1] / cell);
    int step_i = w[0] > 0 ? 1 : -1, step_j = w[1] > 0 ? 1 : -1;
    const double inf = std::numeric_limits<double>::infinity();
    double next_i = w[0] != 0 ? ((double(ci) + (w[0] > 0 ? 1 : 0)) * cell - p[0]) / w[0] : inf;
    double next_j = w[1] != 0 ? ((double(cj) + (w[1] > 0 ? 1 : 0)) * cell - p[1]) / w[1] : inf;
    double delta_i = w[0] != 0 ? cell / std::fabs(w[0]) : inf, delta_j = w[1] != 0 ? cell / std::fabs(w[1]) : inf;
    double best = t_max;
    int found = -1;
    for (;;) {
        long long wi = floor_div(ci, box.cells), wj = floor_div(cj, box.cells);
        size_t k = size_t((ci - wi * box.cells) * box.cells + (cj - wj * box.cells));
        double ox = double(wi) * box.side, oy = double(wj) * box.side;
        for (int e = box.start[k]; e < box.start[k + 1]; ++e) {
            const Disc& d = box.discs[size_t(e)];
            if (d.id == skip) continue;
            double mw = d.m[0] * w[0] + d.m[1] * w[1] + d.m[2] * w[2];
            if (mw == 0) continue;
            double qx = d.c[0] + ox - p[0], qy = d.c[1] + oy - p[1], qz = d.c[2] - p[2];
            double t = (d.m[0] * qx + d.m[1] * qy + d.m[2] * qz) / mw;
            if (!(t > 0) || t >= best) continue;
            double hz = p[2] + t * w[2];
            if (hz >= top || hz <= bottom) continue;
            double dx = t * w[0] - qx, dy = t * w[1] - qy, dz = t * w[2] - qz;
            if (dx * dx + dy * dy + dz * dz > d.radius2) continue;
            best = t;
            found = e;
        }
        double exit = std::min(next_i, next_j);
        if (best <= exit || exit >= t_max) break;
        if (next_i < next_j) {
            ci += step_i;
            next_i += delta_i;
        } else {
            cj += step_j;
            next_j += delta_j;
        }
    }
    *t_hit = best;
    return found;
}

void trace_batch(const MultiBounceSetup& s, double theta_l, long long photons, uint64_t seed, int batch,
                 MultiBounceTally& tally, double& flakes) {
    std::seed_seq seq{uint32_t(seed), uint32_t(seed >> 32), uint32_t(batch), 0x6D42u};
    std::mt19937_64 rng(seq);
    std::uniform_real_distribution<double> U(0.0, 1.0);
    Box box = make_box(s, rng);
    flakes = double(box.flakes);
    const double n = s.resin_index, top = s.clear_coat, bottom = -(s.layer_thickness + s.substrate_gap);
    const double sl = std::sin(theta_l), cl = std::cos(theta_l);
    const double mirror[3] = {-sl, 0.0, cl};
    double cos_edges[kAngleClasses - 1];
    for (int a = 0; a < kAngleClasses - 1; ++a) cos_edges[a] = std::cos(kAngleEdges[a] * kPi / 180);
    const double F0 = ref_double::spk_fresnel_dielectric(cl, n);
    const double wz_in = -std::sqrt(1 - sl * sl / (n * n));
    auto reflectance = [&](int c, double cos_a) {
        if (s.flake_reflectance >= 0) return s.flake_reflectance;
        return ref_double::spk_fresnel_conductor(cos_a, s.metal_n[size_t(c)] / n, s.metal_k[size_t(c)] / n);
    };
    double scale = 1.0 / double(photons);
    for (int c = 0; c < 3; ++c) tally.energy[0][0][0][0][c] += F0;  // the surface, in the mirror direction
    tally.by_internal[0] += F0;
    for (long long ph = 0; ph < photons; ++ph) {
        double wgt[3] = {(1 - F0) * scale, (1 - F0) * scale, (1 - F0) * scale};
        double p[3] = {U(rng) * s.box_side, U(rng) * s.box_side, top};
        double w[3] = {-sl / n, 0.0, wz_in};
        int k = 0, internal = 0, sub = 0, skip = -1, segments = 0;
        for (; segments < kMaxSegments; ++segments) {
            double t_max = w[2] < 0 ? (bottom - p[2]) / w[2] : w[2] > 0 ? (top - p[2]) / w[2] : 1e3;
            double t;
            int e = nearest_flake(box, top, bottom, p, w, t_max, skip, &t);
            for (int i = 0; i < 3; ++i) p[i] += t * w[i];
            if (e >= 0) {
                const Disc& d = box.discs[size_t(e)];
                double mw = d.m[0] * w[0] + d.m[1] * w[1] + d.m[2] * w[2];
                double cos_a = std::min(std::fabs(mw), 1.0);
                for (int c = 0; c < 3; ++c) {
                    double r = reflectance(c, cos_a);
                    tally.absorbed_flakes[c] += wgt[c] * (1 - r);
                    wgt[c] *= r;
                }
                for (int i = 0; i < 3; ++i) w[i] -= 2 * mw * d.m[i];
                double len = std::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
                for (double& wi : w) wi /= len;
                skip = d.id;
                ++k;
                tally.reflections += scale;
            } else if (w[2] > 0) {  // the resin surface from below
                p[2] = top;
                double F = ref_double::spk_fresnel_dielectric(w[2], 1 / n);
                if (F < 1) {
                    double ox = n * w[0], oy = n * w[1];
                    double oz = std::sqrt(std::max(1 - ox * ox - oy * oy, 0.0));
                    double cm = ox * mirror[0] + oy * mirror[1] + oz * mirror[2];
                    int a = 0;
                    while (a < kAngleClasses - 1 && cm <= cos_edges[a]) ++a;
                    int kc = std::min(k, kBounceClasses - 1);
                    for (int c = 0; c < 3; ++c) tally.energy[kc][internal > 0][sub][a][c] += wgt[c] * (1 - F);
                    tally.by_internal[std::min(internal, kInternalCounts - 1)] += wgt[1] * (1 - F);
                    for (double& wc : wgt) wc *= F;
                }
                w[2] = -w[2];
                ++internal;
                skip = -1;
            } else if (w[2] < 0) {  // the substrate
                p[2] = bottom;
                for (int c = 0; c < 3; ++c) {
                    tally.absorbed_substrate[c] += wgt[c] * (1 - s.substrate_albedo);
                    wgt[c] *= s.substrate_albedo;
                }
                if (s.substrate_albedo <= 0) break;
                double u = U(rng), phi = 2 * kPi * U(rng);  // cosine law
                double st = std::sqrt(u);
                w[0] = st * std::cos(phi);
                w[1] = st * std::sin(phi);
                w[2] = std::sqrt(1 - u);
                sub = 1;
                skip = -1;
            } else {
                break;  // exactly horizontal, no flake within 1 m: leaves the tally (never seen)
            }
            p[0] -= s.box_side * std::floor(p[0] / s.box_side);
            p[1] -= s.box_side * std::floor(p[1] / s.box_side);
            double top = std::max(wgt[0], std::max(wgt[1], wgt[2]));
            if (top < kRouletteWeight * scale) {
                double survive = top / (kRouletteWeight * scale);
                if (U(rng) >= survive) break;
                for (double& wc : wgt) wc /= survive;
            }
        }
        tally.segments_max = std::max(tally.segments_max, double(segments));
    }
}

constexpr size_t kTallyValues = sizeof(MultiBounceTally) / sizeof(double);
static_assert(sizeof(MultiBounceTally) == kTallyValues * sizeof(double), "tally is doubles only");

double* values(MultiBounceTally& t) { return reinterpret_cast<double*>(&t); }

}  // namespace

double MultiBounceTally::sum(int k, int ir, int sub, int angle, int c) const {
    double total = 0;
    for (int a = 0; a < kBounceClasses; ++a)
        for (int b = 0; b < 2; ++b)
            for (int d = 0; d < 2; ++d)
                for (int e = 0; e < kAngleClasses; ++e)
                    if ((k < 0 || k == a) && (ir < 0 || ir == b) && (sub < 0 || sub == d) && (angle < 0 || angle == e))
                        total += energy[a][b][d][e][c];
    return total;
}

MultiBounceSetup multi_bounce_setup(const BakeConfig& c) {
    MultiBounceSetup s;
    s.flakes_per_area = c.flake_density;
    s.diameter_mean = c.diameter_mean * 1e-3;
    s.diameter_spread = c.diameter_spread * 1e-3;
    s.tilt_sigma = c.tilt_spread * kPi / 180;
    s.layer_thickness = c.layer_thickness * 1e-3;
    s.resin_index = c.resin_index;
    s.metal_n = c.metal_n;
    s.metal_k = c.metal_k;
    return s;
}

MultiBounceResult trace_multi_bounce(const MultiBounceSetup& setup, double theta_l_deg, int batches,
                                     long long photons_per_batch, uint64_t seed, int threads) {
    std::vector<MultiBounceTally> tallies(size_t(std::max(batches, 0)));
    std::vector<double> flakes(tallies.size(), 0.0);
    if (threads <= 0) threads = int(std::max(1u, std::thread::hardware_concurrency()));
    threads = std::max(1, std::min(threads, batches));
    double theta = theta_l_deg * kPi / 180;
    std::vector<std::thread> pool;
    pool.reserve(threads);
    for (int t = 0; t < threads; ++t)
        pool.emplace_back([&, t] {
            for (int b = t; b < batches; b += threads)
                trace_batch(setup, theta, photons_per_batch, seed, b, tallies[size_t(b)], flakes[size_t(b)]);
        });
    for (auto& th : pool) th.join();
    MultiBounceResult r;
    r.batches = batches;
    r.photons_per_batch = photons_per_batch;
    double* mean = values(r.mean);
    double* err = values(r.error);
    for (size_t b = 0; b < tallies.size(); ++b) {
        const double* v = values(tallies[b]);
        for (size_t i = 0; i < kTallyValues; ++i) mean[i] += v[i] / batches;
        r.flakes_per_box += flakes[b] / batches;
    }
    for (MultiBounceTally& tally : tallies) {
        const double* v = values(tally);
        for (size_t i = 0; i < kTallyValues; ++i) err[i] += (v[i] - mean[i]) * (v[i] - mean[i]);
    }
    for (size_t i = 0; i < kTallyValues; ++i)
        err[i] = batches > 1 ? std::sqrt(err[i] / (double(batches - 1) * batches)) : 0.0;
    // segments_max is a maximum, not a mean
    r.mean.segments_max = 0;
    for (auto& t : tallies) r.mean.segments_max = std::max(r.mean.segments_max, t.segments_max);
    r.error.segments_max = 0;
    r.per_batch = std::move(tallies);
    return r;
}

MultiBounceResult::Estimate MultiBounceResult::estimate(const std::function<double(const MultiBounceTally&)>& f) const {
    double mean = 0, var = 0;
    size_t b = per_batch.size();
    for (const auto& t : per_batch) mean += f(t) / double(b);
    for (const auto& t : per_batch) var += (f(t) - mean) * (f(t) - mean);
    return {mean, b > 1 ? std::sqrt(var / (double(b - 1) * double(b))) : 0.0};
}

double model_albedo(const ref_double::SparkleParams& p, double theta_l_deg, int channel, int mu_steps, int phi_steps) {
    double t = theta_l_deg * M_PI / 180;
    double l[3] = {std::sin(t), 0.0, std::cos(t)};
    double sum = 0;
    for (int i = 0; i < mu_steps; ++i) {
        double mu = (i + 0.5) / mu_steps, s = std::sqrt(1 - mu * mu);
        for (int j = 0; j < phi_steps; ++j) {
            double phi = 2 * M_PI * (j + 0.5) / phi_steps;
            auto g = ref_double::spk_geometry(p.resin_index, l[0], l[1], l[2], s * std::cos(phi), s * std::sin(phi),
                                              mu);
            double out[kChannelCount], depth[3];
            ref_double::spk_texel_moments(&p, g, p.base_footprint, out, depth);
            sum += out[SPK_CH_MEAN + channel] * mu;
        }
    }
    return sum * (1.0 / mu_steps) * (2 * M_PI / phi_steps);
}

}  // namespace sparkle
