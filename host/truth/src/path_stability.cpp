// SPDX-License-Identifier: Apache-2.0
#include "sparkle/path_stability.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace sparkle {
namespace {

// What one frame shows at one tracked point.
struct Seen {
    bool seen = false;
    double lut = 0, truth = 0, footprint = 0;
    int level = -1;
};

// The pixel holding surface point `uv` in the frame, shaded both ways; unseen where the point is
// off the image, behind the object's silhouette (the pixel's centre ray misses it or hits
// elsewhere than the point's side), facing away, or unlit.
Seen look(const SceneRenderer& renderer, const LutSampler& sampler, const BakeConfig& paint,
          const std::array<double, 2>& uv, FlakeTruthOptions truth, long& truncated) {
    Seen out;
    const RenderScene& scene = renderer.scene();
    double p[3], t[3], b[3], n[3], px, py;
    if (!renderer.surface_point(uv.data(), p, t, b, n) || !renderer.project(p, px, py)) return out;
    const int x = int(std::floor(px)), y = int(std::floor(py));
    if (x < 0 || y < 0 || x >= scene.width || y >= scene.height) return out;
    const double* eye = renderer.eye();
    if ((eye[0] - p[0]) * n[0] + (eye[1] - p[1]) * n[1] + (eye[2] - p[2]) * n[2] <= 0) return out;
    const PixelSample s = renderer.sample(x, y);
    if (!s.hit || !(s.irradiance > 0) || !(s.v[2] > 0)) return out;
    // The pixel's hit within a few footprints of the point (not the object's far side or another
    // part seen past a silhouette).
    const double du = s.surface_mm[0] - uv[0], dv = s.surface_mm[1] - uv[1];
    if (du * du + dv * dv > 16 * s.footprint_mm2 + 1e-6) return out;
    double flakes[3];
    for (int k = 0; k < 3; ++k) flakes[k] = s.flake_mean[k] + s.sparkle[k];
    out.lut = rec709_luminance(flakes);
    out.footprint = s.footprint_mm2;
    out.level = int(std::floor(sampler.level_of_footprint(s.footprint_mm2)));
    truth.window = {x, y, 1, 1};
    RenderOptions one;
    one.threads = 1;
    const FlakeTruthImage image = render_flake_truth(renderer, paint, truth, one);
    if (!image.mask[0]) return out;
    const double rgb[3] = {image.flakes[0], image.flakes[1], image.flakes[2]};
    out.truth = rec709_luminance(rgb);
    truncated += image.truncated;
    out.seen = true;
    return out;
}

double pearson(const std::vector<double>& a, const std::vector<double>& b) {
    const double n = double(a.size());
    double ma = 0, mb = 0;
    for (size_t i = 0; i < a.size(); ++i) ma += a[i], mb += b[i];
    ma /= n, mb /= n;
    double sab = 0, saa = 0, sbb = 0;
    for (size_t i = 0; i < a.size(); ++i) {
        sab += (a[i] - ma) * (b[i] - mb);
        saa += (a[i] - ma) * (a[i] - ma);
        sbb += (b[i] - mb) * (b[i] - mb);
    }
    return saa > 0 && sbb > 0 ? sab / std::sqrt(saa * sbb) : 0;
}

// Σ|Δ| / Σ mean of the pairs.
struct FlickerSum {
    double change = 0, level = 0;
    double value() const { return level > 0 ? change / level : 0; }
    void add(double a, double b) {
        change += std::abs(b - a);
        level += 0.5 * (a + b);
    }
};

// The unit vector from the base camera's target to its position.
std::array<double, 3> from_target(const RenderScene& base) {
    std::array<double, 3> dir{};
    double len = 0;
    for (int k = 0; k < 3; ++k) {
        dir[k] = base.camera_position[k] - base.camera_target[k];
        len += dir[k] * dir[k];
    }
    for (double& c : dir) c /= std::sqrt(len);
    return dir;
}

}  // namespace

std::vector<RenderScene> dolly_path(const RenderScene& base, double distance_near, double distance_far, int frames) {
    std::vector<RenderScene> path;
    const std::array<double, 3> dir = from_target(base);
    for (int f = 0; f < frames; ++f) {
        // Distances in geometric steps: the footprint grows by the same factor every frame.
        const double d = distance_near *
                         std::pow(distance_far / distance_near, frames > 1 ? double(f) / (frames - 1) : 0.0);
        RenderScene s = base;
        for (int k = 0; k < 3; ++k) s.camera_position[k] = base.camera_target[k] + dir[k] * d;
        path.push_back(s);
    }
    return path;
}

std::vector<RenderScene> orbit_path(const RenderScene& base, double distance, double azimuth_from, double azimuth_to,
                                    int frames) {
    std::vector<RenderScene> path;
    const std::array<double, 3> dir = from_target(base);
    for (int f = 0; f < frames; ++f) {
        // About the vertical through the target, from the base camera's azimuth.
        const double a = (azimuth_from + (azimuth_to - azimuth_from) * (frames > 1 ? double(f) / (frames - 1) : 0.0)) *
                         M_PI / 180;
        const double x = dir[0], y = dir[1];
        RenderScene s = base;
        s.camera_position = {base.camera_target[0] + distance * (x * std::cos(a) - y * std::sin(a)),
                             base.camera_target[1] + distance * (x * std::sin(a) + y * std::cos(a)),
                             base.camera_target[2] + distance * dir[2]};
        path.push_back(s);
    }
    return path;
}

PathStability measure_path_stability(const LutSampler& sampler, const std::vector<RenderScene>& frames,
                                     const std::vector<std::array<double, 2>>& points_mm,
                                     const FlakeTruthOptions& truth, const RenderOptions& render) {
    if (frames.size() < 2) throw std::invalid_argument("path stability: a path needs at least two frames");
    for (const RenderScene& s : frames)
        if (s.object != frames[0].object || s.object_size != frames[0].object_size ||
            s.object_length != frames[0].object_length)
            throw std::invalid_argument("path stability: every frame must show the same object");
    const size_t F = frames.size(), P = points_mm.size();
    std::vector<Seen> seen(F * P);
    std::vector<long> truncated(P, 0);
    for (size_t f = 0; f < F; ++f) {
        const SceneRenderer renderer(sampler, frames[f]);
        for_each_row(int(P), render, [&](int i) {
            seen[f * P + size_t(i)] = look(renderer, sampler, sampler.lut().config, points_mm[size_t(i)], truth,
                                           truncated[size_t(i)]);
        });
    }
    PathStability r;
    r.frames = int(F);
    r.points = int(P);
    for (long t : truncated) r.truncated += t;
    for (size_t f = 0; f < F; ++f) {
        double ml = 0, mt = 0;
        std::vector<double> fp;
        for (size_t i = 0; i < P; ++i) {
            const Seen& s = seen[f * P + i];
            if (!s.seen) continue;
            ml += s.lut;
            mt += s.truth;
            fp.push_back(s.footprint);
        }
        const double n = double(std::max<size_t>(fp.size(), 1));
        r.mean_lut.push_back(ml / n);
        r.mean_truth.push_back(mt / n);
        std::nth_element(fp.begin(), fp.begin() + fp.size() / 2, fp.end());
        r.footprint.push_back(fp.empty() ? 0 : fp[fp.size() / 2]);
    }
    FlickerSum lut, tru, lut_change, tru_change, lut_kept, tru_kept;
    std::vector<double> a_lut, b_lut, a_tru, b_tru;
    for (size_t f = 0; f + 1 < F; ++f) {
        FlickerSum frame_lut, frame_tru;
        for (size_t i = 0; i < P; ++i) {
            const Seen &a = seen[f * P + i], &b = seen[(f + 1) * P + i];
            if (!a.seen || !b.seen) continue;
            ++r.pairs;
            lut.add(a.lut, b.lut);
            tru.add(a.truth, b.truth);
            frame_lut.add(a.lut, b.lut);
            frame_tru.add(a.truth, b.truth);
            a_lut.push_back(a.lut);
            b_lut.push_back(b.lut);
            a_tru.push_back(a.truth);
            b_tru.push_back(b.truth);
            if (a.level != b.level) {
                ++r.level_changes;
                lut_change.add(a.lut, b.lut);
                tru_change.add(a.truth, b.truth);
            } else {
                lut_kept.add(a.lut, b.lut);
                tru_kept.add(a.truth, b.truth);
            }
        }
        r.frame_flicker_lut.push_back(frame_lut.value());
        r.frame_flicker_truth.push_back(frame_tru.value());
    }
    r.flicker_lut = lut.value();
    r.flicker_truth = tru.value();
    r.flicker_lut_at_level_change = lut_change.value();
    r.flicker_truth_at_level_change = tru_change.value();
    r.flicker_lut_within_level = lut_kept.value();
    r.flicker_truth_within_level = tru_kept.value();
    r.correlation_lut = pearson(a_lut, b_lut);
    r.correlation_truth = pearson(a_tru, b_tru);
    return r;
}

}  // namespace sparkle
