// SPDX-License-Identifier: Apache-2.0
// Temporal stability on a camera path (issue 12, point 4; docs/rendering.md "On a camera path"):
// points fixed on the object's surface tracked through the frames of a path, each frame's pixel
// that holds a point shaded by the LUT (the reference consumer) and by the explicit-flake truth
// (render_flake_truth, the same fixed paint in every frame). The LUT's sparkles are attached to
// the surface where its value at a tracked point changes from frame to frame as the truth's does;
// a pop is a change the truth does not make, measured where the LUT's pixel takes another level.
#pragma once
#include <array>
#include <vector>

#include "sparkle/flake_truth.hpp"

namespace sparkle {

// A camera path: one scene per frame (the same object and light; the camera moves).
std::vector<RenderScene> dolly_path(const RenderScene& base, double distance_near, double distance_far, int frames);
std::vector<RenderScene> orbit_path(const RenderScene& base, double distance, double azimuth_from, double azimuth_to,
                                    int frames);

struct PathStability {
    int frames = 0, points = 0;
    long pairs = 0;  // (point, consecutive frames) seen, lit and front-facing in both
    // Flicker: Σ|v_{f+1} − v_f| / Σ (v_f + v_{f+1})/2 over the pairs, v the flakes' part of the
    // pixel holding the point (Rec. 709 luminance); the LUT's and the truth's.
    double flicker_lut = 0, flicker_truth = 0;
    double correlation_lut = 0, correlation_truth = 0;  // Pearson's r of (v_f, v_{f+1}) over the pairs
    long level_changes = 0;                             // pairs whose LUT pixel took another level
    double flicker_lut_at_level_change = 0, flicker_truth_at_level_change = 0;
    double flicker_lut_within_level = 0, flicker_truth_within_level = 0;
    std::vector<double> mean_lut, mean_truth;  // per frame: the mean over the points seen
    std::vector<double> footprint;             // per frame: the median footprint of their pixels, mm²
    std::vector<double> frame_flicker_lut, frame_flicker_truth;  // per consecutive pair of frames
    long truncated = 0;                                          // of the truth (must be 0)
};

// `points_mm`: positions in the object's surface parameterisation (PixelSample::surface_mm).
// Throws std::invalid_argument for fewer than two frames or scenes that differ in the object.
PathStability measure_path_stability(const LutSampler& sampler, const std::vector<RenderScene>& frames,
                                     const std::vector<std::array<double, 2>>& points_mm,
                                     const FlakeTruthOptions& truth = {}, const RenderOptions& render = {});

}  // namespace sparkle
