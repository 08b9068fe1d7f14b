// SPDX-License-Identifier: Apache-2.0
// The image-level ground truth of `sparkle render --backend flakes` (issue 12, docs/rendering.md
// "Against explicit flakes"): a scene rendered from a fixed paint of explicit flakes instead of
// the LUT. The paint is placed once on the object's surface (FlakePaint: a Poisson process over
// position, normal, depth and diameter, realised cell by cell from counter-based random numbers,
// so the same flakes lie at the same places in every pixel, every frame and every run); each pixel
// sums, with exact geometry, the flakes that project into it and mirror its eye ray into the
// source, each dimmed by its explicit occluders (kernels/flake_sim.h, the paint's own flake law,
// drawn from the flake's identity, so fixed too). Nothing of the LUT's statistics is used: the
// pixel's regular part (base colour and coat) is the reference renderer's, the flakes' light is
// the sum. Internal to the CLI, the tests and the benchmarks (not installed).
#pragma once
#include <array>
#include <cstdint>
#include <vector>

#include "sparkle/config.hpp"
#include "sparkle/flake_simulator.hpp"
#include "sparkle/image.hpp"
#include "sparkle/render.hpp"

namespace sparkle {

// Rec. 709 luminance of linear RGB: the one number the comparisons below take of a pixel.
inline double rec709_luminance(const double rgb[3]) { return 0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]; }

struct FlakeTruthOptions {
    uint32_t seed = 1;                        // the paint's realisation
    Occlusion occlusion = Occlusion::Shared;  // Analytic: the model's e^{−zκ} instead of occluders
    // Points per flake for its visible fraction F: the mean is unbiased at any count; fewer points
    // call slivers hidden and add noise to F (the dark share and the spread).
    int disc_points = 64;
    // mm of clear resin over the flake layer, in which the parts of tilted flakes sticking out of it
    // block (0: the layer's top is the resin surface; docs/accuracy.md: the model does not resolve
    // which). Any coat above the largest flake radius blocks the same.
    double clear_coat = 0;
    std::array<int, 4> window{0, 0, 0, 0};  // x, y, width, height of the pixels rendered; 0 × 0: all
};

struct FlakeTruthImage {
    RgbImage radiance;                 // the window's pixels: regular part + the flakes' sum; the background
    std::vector<uint8_t> mask;         // 1 where the pixel sees the object and the source lights it
    std::vector<float> flakes;         // per pixel, RGB: the flakes' part of the radiance alone
    std::vector<int> sparkles;         // per pixel: flakes that mirror the eye into the source (before occlusion)
    long candidates = 0;               // flakes tested (normal near a pixel's fortunate one)
    long sparkle_total = 0;            // of those, the ones that sparkle
    double largest_cone_fraction = 0;  // largest offset of a sparkling normal / the radius searched (< 1)
    long truncated = 0;                // occluder fields or flake counts cut short (must be 0)
};

// Throws std::invalid_argument for a window off the image or disc_points < 1; RenderCancelled as
// SceneRenderer::render. `paint` is the LUT's configuration (its flakes, resin and source).
FlakeTruthImage render_flake_truth(const SceneRenderer& renderer, const BakeConfig& paint,
                                   const FlakeTruthOptions& options = {}, const RenderOptions& render = {});

// The LUT's render against the truth's over the same window, per band of the view angle θ_v
// (from the paint normal, degrees): the flakes' part of each lit object pixel's radiance (the
// reference consumer's E·mean + E·(sum − mean), the truth's explicit sum), as Rec. 709 luminance.
struct BandComparison {
    double theta_lo = 0, theta_hi = 0;  // the band, degrees
    long pixels = 0;
    double area_mm2 = 0;                               // the pixels' footprints on the paint
    double footprint_mm2 = 0;                          // their median footprint
    double mean_lut = 0, mean_truth = 0, mean_se = 0;  // means; the standard error of their difference
    double mean_lobe = 0;                              // the LUT's E·mean alone (no sparkle term): its table's part
    double sd_lut = 0, sd_truth = 0;                   // standard deviations: the sparkles' contrast
    double dark_lut = 0, dark_truth = 0;  // the share of pixels without a sparkle (flakes' part ≤ 10⁻⁹ of the mean)
    double threshold = 0;                 // `bright_factor` × the truth's mean
    double bright_lut = 0, bright_truth = 0;  // pixels above the threshold per cm² of paint
    double bright_se = 0;                     // the standard error of their difference (Poisson counts)
    double ks = 0, ks_critical = 0;           // two-sample Kolmogorov–Smirnov D; its critical value at 0.1 %
    double ks_shape = 0;                      // D with the LUT's values scaled to the truth's mean: the shape alone
    // D of the lit pixels alone (scaled so), and its critical value at 0.1 %: the sparkles' law
    // apart from how many pixels hold none (dark_lut, dark_truth)
    double ks_lit = 0, ks_lit_critical = 0;
};
std::vector<BandComparison> compare_with_lut(const SceneRenderer& renderer, const FlakeTruthImage& truth,
                                             const std::array<int, 4>& window, const std::vector<double>& band_edges,
                                             double bright_factor = 4, const RenderOptions& render = {});

}  // namespace sparkle
