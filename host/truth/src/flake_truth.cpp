// SPDX-License-Identifier: Apache-2.0
#include "sparkle/flake_truth.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <mutex>
#include <stdexcept>
#include <string>
#include <vector>

#include "sparkle/model.hpp"
#include "sparkle/statistics.hpp"

namespace sparkle {
namespace {

using Params = ref_double::SparkleParams;
using Setup = ref_double::FlakeSimSetup;

double dot(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

// The paint's Philox key (its second word apart from the flake simulation's 0x51A4C1E5, so that
// the paint's own draws and its flakes' occluder fields never share a block).
constexpr uint32_t kPaintKey = 0x9A17F1A4u;

// The fixed paint. Flakes are a Poisson process over (position on the surface, normal, depth,
// diameter) of intensity D·p(m) per mm² and per steradian of normal (D = flake-density, p the tilt
// law), depth uniform on [0, H], diameter the truncated normal law. Restricted to disjoint regions
// a Poisson process is independent Poisson processes, so the paint is realised region by region,
// each region from its own counters, and any pixel can draw just the regions it needs and find
// the same flakes as every other: cells of `cell` mm on the surface × bins of `bin` in the
// normal's projection (m_x, m_y), where dω = dm_x dm_y / m_z. A (cell, bin) draws
// K ~ Poisson(D·cell²·bin²·g_max) candidates uniform in the cell and the bin, each kept with
// g(m)/g_max, g = p(β)/m_z (thinning: exact). The bin is the sun's cone of fortunate normals (or
// a quarter of the tilt spread, whichever is smaller: g varies little across it) and the cell is
// sized to hold ~4 candidates per bin at the law's peak.
class FlakePaint {
public:
    FlakePaint(const BakeConfig& config, uint32_t seed) : params_(flake_sim_params(config)), seed_(seed) {
        const double n = config.resin_index, rho = config.source_diameter * M_PI / 360;
        bin_ = std::min(3 * rho / (2 * n), config.tilt_spread * M_PI / 180 / 4);
        density_ = config.flake_density;
        cell_ = std::sqrt(4 / (density_ * bin_ * bin_ * ref_double::spk_tilt_density(&params_, 0.0)));
        depth_ = config.layer_thickness * 1e-3;
        diameter_mean_ = config.diameter_mean * 1e-3;
        diameter_spread_ = config.diameter_spread * 1e-3;
    }
    struct Flake {
        double u, v;             // surface position, mm
        double m[3];             // normal in the surface's local frame
        double depth, diameter;  // mm
        uint32_t texel, id;      // its identity: the counters of its occluder field
    };
    double cell() const { return cell_; }
    double bin() const { return bin_; }
    const Params& params() const { return params_; }

    // Every flake of cells overlapping [u0, u1] × [v0, v1] (mm) with a normal in the bins that meet
    // the disc of radius `radius` about (hx, hy) in the normal's projection; fn(flake). `truncated`
    // counts (cell, bin)s whose count passed the identity's room (never at ~4 a bin).
    template <class Fn>
    void for_each(double u0, double u1, double v0, double v1, double hx, double hy, double radius, long& truncated,
                  Fn&& fn) const {
        const long i0 = long(std::floor(u0 / cell_)), i1 = long(std::floor(u1 / cell_));
        const long j0 = long(std::floor(v0 / cell_)), j1 = long(std::floor(v1 / cell_));
        const long bx0 = long(std::floor((hx - radius) / bin_)), bx1 = long(std::floor((hx + radius) / bin_));
        const long by0 = long(std::floor((hy - radius) / bin_)), by1 = long(std::floor((hy + radius) / bin_));
        for (long by = by0; by <= by1; ++by)
            for (long bx = bx0; bx <= bx1; ++bx) {
                // The bin's square [bx, bx+1]·bin × [by, by+1]·bin: skipped beyond the disc; g's
                // bound from its nearest (p decreases in β) and farthest (1/m_z grows) points.
                const double x0 = bx * bin_, x1 = x0 + bin_, y0 = by * bin_, y1 = y0 + bin_;
                const double ex = std::max({x0 - hx, 0.0, hx - x1}), ey = std::max({y0 - hy, 0.0, hy - y1});
                if (ex * ex + ey * ey > radius * radius) continue;
                const double nx = std::max({x0, 0.0, -x1}), ny = std::max({y0, 0.0, -y1});
                const double fx = std::max(std::abs(x0), std::abs(x1)), fy = std::max(std::abs(y0), std::abs(y1));
                const double far2 = fx * fx + fy * fy;
                if (far2 >= 0.98) continue;  // β > 82°: no such normal is ever fortunate (h' ≤ asin 1/n)
                const double g_max = ref_double::spk_tilt_density(&params_, std::asin(std::sqrt(nx * nx + ny * ny))) /
                                     std::sqrt(1 - far2);
                const double mean = density_ * cell_ * cell_ * bin_ * bin_ * g_max;
                const uint32_t bin_id = (uint32_t(bx) & 0x7FFu) | ((uint32_t(by) & 0x7FFu) << 11);
                for (long j = j0; j <= j1; ++j)
                    for (long i = i0; i <= i1; ++i)
                        cell_flakes(i, j, bin_id, x0, y0, mean, g_max, u0, u1, v0, v1, truncated, fn);
            }
    }

private:
    void uniforms(uint32_t c0, uint32_t c1, uint32_t c2, uint32_t c3, double u[4]) const {
        const uint32_t counter[4] = {c0, c1, c2, c3}, key[2] = {seed_, kPaintKey};
        uint32_t out[4];
        ref_double::spk_philox(counter, key, out);
        for (int k = 0; k < 4; ++k) u[k] = (double(out[k] >> 8) + 0.5) * 5.9604644775390625e-8;
    }
    template <class Fn>
    void cell_flakes(long i, long j, uint32_t bin_id, double x0, double y0, double mean, double g_max, double u0,
                     double u1, double v0, double v1, long& truncated, Fn& fn) const {
        const uint32_t ci = uint32_t(i), cj = uint32_t(j);
        double u[4], w[4];
        // K by inversion of the Poisson CDF (mean ≲ 5: e^{−mean} is far from underflow).
        uniforms(ci, cj, bin_id, 0, u);
        int count = 0;
        for (double term = std::exp(-mean), cdf = term; u[0] > cdf && count < 1023;) {
            term *= mean / ++count;
            cdf += term;
        }
        if (count == 1023) ++truncated;
        for (int k = 0; k < count; ++k) {
            uniforms(ci, cj, bin_id, 1 + 2 * uint32_t(k), u);
            Flake f;
            f.u = (double(i) + u[0]) * cell_;
            f.v = (double(j) + u[1]) * cell_;
            if (f.u < u0 || f.u > u1 || f.v < v0 || f.v > v1) continue;
            f.m[0] = x0 + u[2] * bin_;
            f.m[1] = y0 + u[3] * bin_;
            const double r2 = f.m[0] * f.m[0] + f.m[1] * f.m[1];
            if (r2 >= 1) continue;
            f.m[2] = std::sqrt(1 - r2);
            uniforms(ci, cj, bin_id, 2 + 2 * uint32_t(k), w);
            const double beta = std::atan2(std::sqrt(r2), f.m[2]);
            if (w[0] * g_max > ref_double::spk_tilt_density(&params_, beta) / f.m[2]) continue;
            f.depth = depth_ * w[1];
            // The diameter: the normal law truncated to d > 0 (Box–Muller, redrawn from further
            // counters while d ≤ 0: at the default 15 ± 3 µm, never).
            f.diameter = diameter_mean_ + diameter_spread_ * std::sqrt(-2 * std::log(w[2])) * std::cos(2 * M_PI * w[3]);
            for (uint32_t t = 0; f.diameter <= 0 && t < 64; ++t) {
                uniforms(ci, cj, bin_id, 0x80000000u + 64 * uint32_t(k) + t, w);
                f.diameter = diameter_mean_ +
                             diameter_spread_ * std::sqrt(-2 * std::log(w[0])) * std::cos(2 * M_PI * w[1]);
            }
            if (f.diameter <= 0) continue;
            f.texel = (ci & 0xFFFFu) | (cj << 16);
            f.id = (bin_id << 10) | uint32_t(k);
            fn(f);
        }
    }

    Params params_;
    uint32_t seed_;
    double bin_, cell_, density_, depth_, diameter_mean_, diameter_spread_;
};

// A direction in the surface's local frame (tangent, bitangent, normal).
void to_local(const double w[3], const double t[3], const double b[3], const double n[3], double out[3]) {
    out[0] = dot(w, t);
    out[1] = dot(w, b);
    out[2] = dot(w, n);
}

// The internal half vector h' = (l' + v')/|l' + v'| of air directions l, v (local frame), l', v'
// refracted into the resin; false beyond the critical cone.
bool internal_half(double n, const double l[3], const double v[3], double h[3], double* cos_alpha = nullptr) {
    double li[3] = {l[0] / n, l[1] / n, 0}, vi[3] = {v[0] / n, v[1] / n, 0};
    const double sl = 1 - li[0] * li[0] - li[1] * li[1], sv = 1 - vi[0] * vi[0] - vi[1] * vi[1];
    if (!(l[2] > 0 && v[2] > 0 && sl > 0 && sv > 0)) return false;
    li[2] = std::sqrt(sl);
    vi[2] = std::sqrt(sv);
    for (int k = 0; k < 3; ++k) h[k] = li[k] + vi[k];
    const double len = std::sqrt(dot(h, h));
    for (int k = 0; k < 3; ++k) h[k] /= len;
    if (cos_alpha) *cos_alpha = dot(vi, h);
    return true;
}

}  // namespace

FlakeTruthImage render_flake_truth(const SceneRenderer& renderer, const BakeConfig& paint,
                                   const FlakeTruthOptions& options, const RenderOptions& render) {
    const RenderScene& scene = renderer.scene();
    std::array<int, 4> win = options.window;
    if (win[2] == 0 && win[3] == 0) win = {0, 0, scene.width, scene.height};
    if (win[0] < 0 || win[1] < 0 || win[2] < 1 || win[3] < 1 || win[0] + win[2] > scene.width ||
        win[1] + win[3] > scene.height)
        throw std::invalid_argument("flake truth: the window " + std::to_string(win[0]) + "," + std::to_string(win[1]) +
                                    "," + std::to_string(win[2]) + "," + std::to_string(win[3]) +
                                    " is not inside the " + std::to_string(scene.width) + " x " +
                                    std::to_string(scene.height) + " image");
    if (options.disc_points < 1) throw std::invalid_argument("flake truth: disc_points must be at least 1");

    const FlakePaint flakes(paint, options.seed);
    const Params& P = flakes.params();
    const double n = paint.resin_index;
    // The occluder fields' setup (kernels/flake_sim.h): the paint's own flakes as occluders, each
    // field drawn as far as any refracted ray reaches (tan asin(1/n) = 1/√(n² − 1)), so that a
    // flake's occluders are the same whatever the pixel and the frame.
    FlakeSimOptions sim;
    sim.occlusion = options.occlusion;
    sim.disc_points = options.disc_points;
    sim.occluders.clear_coat = options.clear_coat;
    const double up[3] = {0, 0, 1};
    Setup S = flake_sim_setup(paint, up, up, 0, options.seed, sim);
    S.occluder_reach_tan = 1 / std::sqrt(n * n - 1);
    const double source_chord2 = 4 * std::pow(std::sin(renderer.source_radius() / 2), 2);
    const double density_area = P.flakes_per_area * P.mean_flake_area / P.layer_thickness;
    const double* eye = renderer.eye();
    const double* sun = renderer.sun();

    FlakeTruthImage out;
    out.radiance.width = win[2];
    out.radiance.height = win[3];
    const size_t pixels = size_t(win[2]) * win[3];
    out.radiance.rgb.assign(3 * pixels, 0.0f);
    out.flakes.assign(3 * pixels, 0.0f);
    out.mask.assign(pixels, 0);
    out.sparkles.assign(pixels, 0);
    std::atomic<long> candidates{0}, sparkles{0}, truncated{0};
    double largest = 0;
    std::mutex largest_lock;

    for_each_row(win[3], render, [&](int row) {
        long row_candidates = 0, row_sparkles = 0, row_truncated = 0;
        double row_largest = 0;
        for (int col = 0; col < win[2]; ++col) {
            const int x = win[0] + col, y = win[1] + row;
            const size_t o = size_t(row) * win[2] + col;
            const PixelSample s = renderer.sample(x, y, false);
            for (int k = 0; k < 3; ++k) out.radiance.rgb[3 * o + k] = float(s.hit ? s.regular[k] : s.radiance[k]);
            if (!s.hit || !(s.irradiance > 0) || !(s.v[2] > 0)) continue;
            out.mask[o] = 1;
            // The normals to search: the cone of the flake simulation (three times the normals'
            // reach into the source, cone_half_angle) about the centre's h', widened by how far
            // h' moves over the footprint (the eye's direction and the surface's frame at its
            // corners).
            double hc[3], cos_alpha;
            if (!internal_half(n, s.l, s.v, hc, &cos_alpha)) continue;
            double shift = 0;
            for (const double cx : {-0.5, 0.5})
                for (const double cy : {-0.5, 0.5}) {
                    const double uv[2] = {s.surface_mm[0] + cx * s.surface_dx_mm[0] + cy * s.surface_dy_mm[0],
                                          s.surface_mm[1] + cx * s.surface_dx_mm[1] + cy * s.surface_dy_mm[1]};
                    double p[3], t[3], b[3], nn[3], v[3], lv[3], vv[3], h[3];
                    if (!renderer.surface_point(uv, p, t, b, nn)) continue;
                    for (int k = 0; k < 3; ++k) v[k] = eye[k] - p[k];
                    const double len = std::sqrt(dot(v, v));
                    for (double& c : v) c /= len;
                    to_local(sun, t, b, nn, lv);
                    to_local(v, t, b, nn, vv);
                    if (internal_half(n, lv, vv, h)) shift = std::max(shift, std::hypot(h[0] - hc[0], h[1] - hc[1]));
                }
            const double radius = std::min(0.5, 3 * renderer.source_radius() / (2 * n * cos_alpha)) + 1.5 * shift;
            // The footprint's box on the surface, a quarter wider than the parallelogram's: each
            // flake found is kept only by the pixel it projects into, so the boxes may overlap.
            const double hu = 0.625 * (std::abs(s.surface_dx_mm[0]) + std::abs(s.surface_dy_mm[0])) + 1e-4;
            const double hv = 0.625 * (std::abs(s.surface_dx_mm[1]) + std::abs(s.surface_dy_mm[1])) + 1e-4;
            double sum[3] = {0, 0, 0};
            int count = 0;
            flakes.for_each(
                s.surface_mm[0] - hu, s.surface_mm[0] + hu, s.surface_mm[1] - hv, s.surface_mm[1] + hv, hc[0], hc[1],
                radius, row_truncated, [&](const FlakePaint::Flake& f) {
                    ++row_candidates;
                    const double uv[2] = {f.u, f.v};
                    double p[3], t[3], b[3], nn[3], px, py;
                    if (!renderer.surface_point(uv, p, t, b, nn) || !renderer.project(p, px, py)) return;
                    if (int(std::floor(px)) != x || int(std::floor(py)) != y) return;
                    double v[3], vl[3], ll[3];
                    for (int k = 0; k < 3; ++k) v[k] = eye[k] - p[k];
                    const double len = std::sqrt(dot(v, v));
                    for (double& c : v) c /= len;
                    to_local(v, t, b, nn, vl);
                    to_local(sun, t, b, nn, ll);
                    if (!(vl[2] > 0)) return;
                    // The flake simulation's exact path (kernels/flake_sim.h, spk_simulate_texel):
                    // the eye ray refracted in, mirrored about m, refracted out, a sparkle if it
                    // leaves within the source's disk (and above the world's horizon, where the
                    // source is).
                    const double vi[3] = {vl[0] / n, vl[1] / n,
                                          std::sqrt(1 - (vl[0] * vl[0] + vl[1] * vl[1]) / (n * n))};
                    const double vm = dot(vi, f.m);
                    if (vm <= 0) return;
                    const double r[3] = {2 * vm * f.m[0] - vi[0], 2 * vm * f.m[1] - vi[1], 2 * vm * f.m[2] - vi[2]};
                    if (r[2] <= 0) return;
                    const double sin2_out = n * n * (r[0] * r[0] + r[1] * r[1]);
                    if (sin2_out >= 1) return;
                    const double e[3] = {n * r[0], n * r[1], std::sqrt(1 - sin2_out)};
                    const double dx = e[0] - ll[0], dy = e[1] - ll[1], dz = e[2] - ll[2];
                    if (dx * dx + dy * dy + dz * dz >= source_chord2) return;
                    if (e[0] * t[2] + e[1] * b[2] + e[2] * nn[2] <= 0) return;
                    ++count;
                    row_largest = std::max(row_largest, std::hypot(f.m[0] - hc[0], f.m[1] - hc[1]) / radius);
                    double trans[3];
                    if (options.occlusion == Occlusion::Analytic) {
                        for (int c = 0; c < 3; ++c)
                            trans[c] = std::exp(-f.depth * density_area *
                                                (ref_double::spk_extinction_factor(&P, c, r[2]) +
                                                 ref_double::spk_extinction_factor(&P, c, vi[2])));
                    } else {
                        const double centre[3] = {0, 0, -f.depth}, w[6] = {r[0], r[1], r[2], vi[0], vi[1], vi[2]};
                        int cut = 0;
                        ref_double::spk_candidate_transmittance(&P, &S, f.texel, f.id, centre, f.m, 0.5 * f.diameter, w,
                                                                trans, &cut);
                        row_truncated += cut;
                    }
                    const double t_out = 1 - ref_double::spk_fresnel_dielectric(e[2], n);
                    const double t_v = 1 - ref_double::spk_fresnel_dielectric(vl[2], n);
                    const double area = M_PI / 4 * f.diameter * f.diameter;
                    for (int c = 0; c < 3; ++c)
                        sum[c] += renderer.source_radiance() * t_out * ref_double::spk_flake_reflectance(&P, c, vm) *
                                  t_v * trans[c] * area * vm / (s.footprint_mm2 * vi[2]);
                });
            out.sparkles[o] = count;
            row_sparkles += count;
            for (int k = 0; k < 3; ++k) {
                out.flakes[3 * o + k] = float(sum[k]);
                out.radiance.rgb[3 * o + k] = float(s.regular[k] + sum[k]);
            }
        }
        candidates += row_candidates;
        sparkles += row_sparkles;
        truncated += row_truncated;
        std::lock_guard<std::mutex> lock(largest_lock);
        largest = std::max(largest, row_largest);
    });
    out.candidates = candidates;
    out.sparkle_total = sparkles;
    out.truncated = truncated;
    out.largest_cone_fraction = largest;
    return out;
}

namespace {

void mean_sd(const std::vector<double>& x, double& mean, double& sd) {
    mean = 0;
    for (double v : x) mean += v;
    mean /= double(x.size());
    double ss = 0;
    for (double v : x) ss += (v - mean) * (v - mean);
    sd = x.size() > 1 ? std::sqrt(ss / double(x.size() - 1)) : 0;
}

}  // namespace

std::vector<BandComparison> compare_with_lut(const SceneRenderer& renderer, const FlakeTruthImage& truth,
                                             const std::array<int, 4>& window, const std::vector<double>& band_edges,
                                             double bright_factor, const RenderOptions& render) {
    std::array<int, 4> win = window;
    const RenderScene& scene = renderer.scene();
    if (win[2] == 0 && win[3] == 0) win = {0, 0, scene.width, scene.height};
    if (truth.radiance.width != win[2] || truth.radiance.height != win[3])
        throw std::invalid_argument("compare_with_lut: the truth image is not the window's size");
    const size_t pixels = size_t(win[2]) * win[3];
    std::vector<double> lut(pixels), lobe(pixels), theta(pixels), footprint(pixels);
    for_each_row(win[3], render, [&](int row) {
        for (int col = 0; col < win[2]; ++col) {
            const size_t o = size_t(row) * win[2] + col;
            if (!truth.mask[o]) continue;
            const PixelSample s = renderer.sample(win[0] + col, win[1] + row);
            double flakes[3];
            for (int k = 0; k < 3; ++k) flakes[k] = s.flake_mean[k] + s.sparkle[k];
            lut[o] = rec709_luminance(flakes);
            lobe[o] = rec709_luminance(s.flake_mean);
            theta[o] = std::acos(std::clamp(s.v[2], -1.0, 1.0)) * 180 / M_PI;
            footprint[o] = s.footprint_mm2;
        }
    });
    std::vector<BandComparison> bands;
    for (size_t b = 0; b + 1 < band_edges.size(); ++b) {
        BandComparison c;
        c.theta_lo = band_edges[b];
        c.theta_hi = band_edges[b + 1];
        std::vector<double> a, t, f;
        for (size_t o = 0; o < pixels; ++o) {
            if (!truth.mask[o] || theta[o] < c.theta_lo || theta[o] >= c.theta_hi) continue;
            const double rgb[3] = {truth.flakes[3 * o], truth.flakes[3 * o + 1], truth.flakes[3 * o + 2]};
            a.push_back(lut[o]);
            c.mean_lobe += lobe[o];
            t.push_back(rec709_luminance(rgb));
            f.push_back(footprint[o]);
            c.area_mm2 += footprint[o];
        }
        c.pixels = long(a.size());
        if (c.pixels < 2) {
            bands.push_back(c);
            continue;
        }
        std::nth_element(f.begin(), f.begin() + f.size() / 2, f.end());
        c.footprint_mm2 = f[f.size() / 2];
        mean_sd(a, c.mean_lut, c.sd_lut);
        c.mean_lobe /= double(c.pixels);
        mean_sd(t, c.mean_truth, c.sd_truth);
        c.mean_se = std::sqrt((c.sd_lut * c.sd_lut + c.sd_truth * c.sd_truth) / double(c.pixels));
        c.threshold = bright_factor * c.mean_truth;
        long above_lut = 0, above_truth = 0, dark_lut = 0, dark_truth = 0;
        for (size_t k = 0; k < a.size(); ++k) {
            above_lut += a[k] > c.threshold;
            above_truth += t[k] > c.threshold;
            dark_lut += a[k] <= 1e-9 * c.mean_truth;
            dark_truth += t[k] <= 1e-9 * c.mean_truth;
        }
        c.dark_lut = double(dark_lut) / double(c.pixels);
        c.dark_truth = double(dark_truth) / double(c.pixels);
        const double per_cm2 = 100 / c.area_mm2;
        c.bright_lut = above_lut * per_cm2;
        c.bright_truth = above_truth * per_cm2;
        c.bright_se = std::sqrt(double(above_lut + above_truth)) * per_cm2;
        c.ks = ks_statistic(a, t);
        if (c.mean_lut > 0)
            for (double& x : a) x *= c.mean_truth / c.mean_lut;
        c.ks_shape = ks_statistic(a, t);
        c.ks_critical = ks_critical_001(size_t(c.pixels), size_t(c.pixels));
        std::vector<double> lit_lut, lit_truth;
        for (size_t k = 0; k < a.size(); ++k) {
            if (a[k] > 1e-9 * c.mean_truth) lit_lut.push_back(a[k]);
            if (t[k] > 1e-9 * c.mean_truth) lit_truth.push_back(t[k]);
        }
        if (lit_lut.size() > 1 && lit_truth.size() > 1) {
            c.ks_lit = ks_statistic(lit_lut, lit_truth);
            c.ks_lit_critical = ks_critical_001(lit_lut.size(), lit_truth.size());
        }
        bands.push_back(c);
    }
    return bands;
}

}  // namespace sparkle
