// SPDX-License-Identifier: Apache-2.0
// The LUT's error where an engine looks (`sparkle check`): the reference consumer's lookup at
// random (light, view, level) points against the model evaluated directly at those exact
// directions (kernels/sparkle_model.h on the host in double, with the bake's own source rule and
// shape table), summarised as error percentiles per region.
#pragma once
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "sparkle/bake_setup.hpp"
#include "sparkle/consumer.hpp"
#include "sparkle/lut.hpp"

namespace sparkle {

// The model's statistics of a level-`level` texel at the exact air directions l and v (unit, the
// normal along +z, both above the horizon): every channel in kernel order (SPK_CH_*).
void direct_statistics(const BakeSetup& setup, const double l[3], const double v[3], int level,
                       double out[kChannelCount]);

// The compared quantities: N, mean.RGB, var.RGB (relative errors, with values below 10⁻³ of the
// channel's largest in the LUT's level counted against that floor, so that negligible values do
// not dominate) and the 20 quantiles (each over its set's sampled mean, the shape the draw uses, as
// it draws mean·X/E[X]; the error as a fraction of the exact 0.1–0.9 spread, the unit of
// --tolerance). For RGB and the quantiles a point's error is its worst channel.
enum CheckQuantity { kCheckN, kCheckMean, kCheckVar, kCheckQuantiles, kCheckQuantityCount };
const char* check_quantity_name(int quantity);

// Where the points are drawn, a third each: directions uniform over the hemisphere; half-vectors
// within the specular lobe (θ_h up to twice the tilt spread in air); one direction toward grazing
// (65°–89.5° from the normal).
struct LookupPoint {
    double l[3], v[3];
    int level = 0;
    double max_angle_deg = 0;     // max(θ_l, θ_v)
    bool peak = false;            // the exact N at least a tenth of the largest N of its level
    bool outside_domain = false;  // beyond the LUT's axes (a scene-cut LUT's clamped lookup)
    std::array<double, kCheckQuantityCount> error{};
};

// Regions of the summary: bands of max(θ_l, θ_v) in degrees [lo, hi), then the peak and the flank
// points below max_angle_deg_peak_flank (85°), then every point.
struct CheckRegion {
    std::string name;
    size_t points = 0;
    // Per quantity: median, 90th and 99th percentiles, max.
    std::array<std::array<double, 4>, kCheckQuantityCount> percentiles{};
};

struct LookupCheck {
    double light_angle_max = 90, view_angle_max = 90;  // the points' domain (the LUT's scene keys by default)
    size_t outside_domain = 0;                         // points beyond the LUT's axes (LutSampler::outside_domain)
    double reference_tolerance = 0;                    // the --tolerance the reference was prepared with
    std::vector<LookupPoint> points;
    std::vector<CheckRegion> regions;
    double setup_seconds = 0, check_seconds = 0;
};

// `samples` points (a multiple of 3 is used), reproducible from `seed`; `threads` 0: every core.
// The reference is the model as the LUT's configuration prepares it (its shape table, source rule):
// the error is then the lookup's alone (interpolation, float storage). `reference_tolerance` > 0
// prepares the reference with that --tolerance instead (the shape table of the law of the sum
// finer), so that the error also counts what the LUT's own --tolerance let the sum law be off
// (the speed-against-accuracy chart of `make bench`, docs/accuracy.md). The points lie within `light_angle_max` and
// `view_angle_max` degrees of the normal (0: the LUT's scene-light-angle-max and
// scene-view-angle-max); beyond a scene-cut LUT's domain they measure its clamping.
LookupCheck check_lookup(const Lut& lut, size_t samples = 30000, uint64_t seed = 1, int threads = 0,
                         double reference_tolerance = 0, double light_angle_max = 0, double view_angle_max = 0);

// The figure a grid must meet: the largest of the 99th percentiles of the check's N, mean and var
// (relative) and quantile (fraction of the spread) errors over its points up to kPeakFlankMaxAngle
// from the normal (the domain where docs/accuracy.md states the lookups' bound).
struct GridFigure {
    std::array<double, kCheckQuantityCount> p99{};
    double worst = 0;                               // the largest of p99
    std::array<double, kCheckQuantityCount> max{};  // the largest error over the same points
    double worst_max = 0;                           // the largest of max
    size_t points = 0;
};
GridFigure grid_figure(const LookupCheck& check);

// The bands of max(θ_l, θ_v) the summary uses, degrees.
const std::vector<std::pair<double, double>>& check_bands();
constexpr double kPeakFlankMaxAngle = 85;

}  // namespace sparkle
