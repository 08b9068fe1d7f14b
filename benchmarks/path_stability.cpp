// SPDX-License-Identifier: Apache-2.0
// Temporal stability on camera paths (issue 12, point 4; docs/rendering.md "On a camera path"):
// the default paint in sun, the gallery's cylinder, a 1920 × 1080, 40° camera on a dolly from
// 0.5 m to 50 m (120 frames, the distance ×1.039 a frame), on an orbit at 3 m (−40° … 40°, 1°
// a frame) and on a slow orbit (−2° … 2°, 0.1° a frame: the half vector turns by about a third of
// a sun-sized flake's window a frame); 240 points fixed on the surface tracked through the frames, each frame's pixel holding
// a point shaded by the LUT and by the explicit-flake truth (measure_path_stability). Prints the
// summary of each path and a row per frame.
// Usage: path_stability [POINTS_SCALE]   (default 1: 24 × 10 points)
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "sparkle/baker.hpp"
#include "sparkle/path_stability.hpp"

using namespace sparkle;

int main(int argc, char** argv) {
    const double scale = argc > 1 ? std::max(0.05, std::atof(argv[1])) : 1.0;
    const LutSampler sampler(bake(BakeConfig{}));
    RenderScene base;
    base.width = 1920;
    base.height = 1080;
    base.camera_position = {0, -1 / std::sqrt(1.04), 0.3 + 0.2 / std::sqrt(1.04)};
    base.camera_target = {0, 0, 0.3};
    // A grid on the cylinder's face toward the camera: x across ±150 mm, r·α from −30 to 150 mm
    // (the face the camera looks at is about r·atan(0.2) = 59 mm).
    const int nu = std::max(2, int(std::lround(24 * std::sqrt(scale)))),
              nv = std::max(2, int(std::lround(10 * std::sqrt(scale))));
    std::vector<std::array<double, 2>> points;
    for (int j = 0; j < nv; ++j)
        for (int i = 0; i < nu; ++i) points.push_back({-150 + 300.0 * i / (nu - 1), -30 + 180.0 * j / (nv - 1)});
    struct Path {
        const char* name;
        std::vector<RenderScene> frames;
        std::vector<double> coordinate;
        const char* unit;
    } paths[] = {{"dolly 0.5 m to 50 m", dolly_path(base, 0.5, 50, 120), {}, "m"},
                 {"orbit at 3 m, -40 to 40 deg", orbit_path(base, 3, -40, 40, 81), {}, "deg"},
                 {"slow orbit at 3 m, -2 to 2 deg", orbit_path(base, 3, -2, 2, 41), {}, "deg"}};
    for (int f = 0; f < 120; ++f) paths[0].coordinate.push_back(0.5 * std::pow(100.0, f / 119.0));
    for (int f = 0; f < 81; ++f) paths[1].coordinate.push_back(-40 + 1.0 * f);
    for (int f = 0; f < 41; ++f) paths[2].coordinate.push_back(-2 + 0.1 * f);
    for (const Path& p : paths) {
        const PathStability r = measure_path_stability(sampler, p.frames, points);
        std::printf("## %s: %d frames, %d points, %ld pairs seen in both frames\n\n", p.name, r.frames, r.points,
                    r.pairs);
        std::printf("| | LUT | truth |\n|---|---|---|\n");
        std::printf("| flicker, all pairs | %.3f | %.3f |\n", r.flicker_lut, r.flicker_truth);
        std::printf("| flicker, the LUT pixel's level kept (%ld pairs) | %.3f | %.3f |\n", r.pairs - r.level_changes,
                    r.flicker_lut_within_level, r.flicker_truth_within_level);
        std::printf("| flicker, the LUT pixel's level changed (%ld pairs) | %.3f | %.3f |\n", r.level_changes,
                    r.flicker_lut_at_level_change, r.flicker_truth_at_level_change);
        std::printf("| frame-to-frame correlation | %.3f | %.3f |\n\n", r.correlation_lut, r.correlation_truth);
        std::printf("| frame | %s | footprint (mm², median) | mean: LUT | truth | flicker to the next: LUT | truth |\n",
                    p.unit);
        std::printf("|---|---|---|---|---|---|---|\n");
        for (int f = 0; f < r.frames; ++f)
            std::printf("| %d | %.3g | %.3g | %.4f | %.4f | %s | %s |\n", f, p.coordinate[size_t(f)],
                        r.footprint[size_t(f)], r.mean_lut[size_t(f)], r.mean_truth[size_t(f)],
                        f + 1 < r.frames ? std::to_string(r.frame_flicker_lut[size_t(f)]).c_str() : "",
                        f + 1 < r.frames ? std::to_string(r.frame_flicker_truth[size_t(f)]).c_str() : "");
        std::printf("\ntruth truncated: %ld\n\n", r.truncated);
        std::fflush(stdout);
    }
    return 0;
}
