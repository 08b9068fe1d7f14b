// SPDX-License-Identifier: Apache-2.0
// A bake that chooses its grid (`--interp-tolerance`): the angular resolutions that make lookups
// between texels (the lookup check, lookup_check.hpp) meet a tolerance, found by baking and
// checking a sequence of grids.
#pragma once
#include <array>
#include <string>
#include <vector>

#include "sparkle/baker.hpp"
#include "sparkle/lookup_check.hpp"

namespace sparkle {

// A grid tried, with its figure (grid_figure, lookup_check.hpp).
struct GridTrial {
    int theta_h_res = 0, theta_d_res = 0, phi_d_res = 0;
    GridFigure figure;
    bool chosen = false;  // the search went on from it (or, for the last, took it)
};

struct ResolutionSearch {
    double tolerance = 0;
    double light_angle_max = 90, view_angle_max = 90;  // the domain (the scene's, docs/accuracy.md)
    std::vector<GridTrial> trials;                     // in the order baked
    GridTrial result;                                  // the grid taken, checked again with kFinalSamples points
    bool phi_d_dropped = false;                        // one texel along φ_d met the tolerance
    double seconds = 0;
    std::string text() const;  // the header's sparkleResolutionSearch
};

// The search: from 16 × 6 × 4, each step bakes the grid with each axis 1.5 times finer (the
// configuration's levels and everything else as given) and goes on from the one with the smallest
// figure, until a grid's figure over kSearchSamples check points is at most 0.9 × the tolerance
// (room for the sampling of the 99th percentile). Then the axis the scene may not need is tried
// away: the grid with one texel along φ_d (the statistics at φ_d' = 90°) is taken where it meets
// the same goal, as it does for a narrow domain (light and view within 20° of the normal: 0.012
// against 0.0034 with two texels, the default grid) and not for the hemisphere (0.16 overcast).
// Then that grid's LUT is checked with
// kFinalSamples points and returned, its configuration the chosen grid with interp-tolerance 0
// (re-baking it gives the same LUT) and `resolution_search` saying what was done. Throws BakeError
// if grids up to `max_res` (θ_h, θ_d, φ_d; kSearchMaxRes) do not meet the tolerance.
// It also stops, with a BakeError naming the figure it reached, where the figure has stopped
// falling with resolution (search_stalled): a floor the grid does not set, which finer grids would
// only approach at great cost (the overcast example's figure crawled from 0.0112 to 0.0084 over 24
// more grids and 5.5 minutes).
constexpr int kSearchSamples = 9000, kFinalSamples = 30000;
// The figures of the grids the search went on from, in order: stalled when each of the last
// kSearchStallSteps steps took less than kSearchStallGain off the figure before it.
constexpr int kSearchStallSteps = 3;
constexpr double kSearchStallGain = 0.05;
bool search_stalled(const std::vector<double>& figures);
constexpr std::array<int, 3> kSearchStartRes{16, 6, 4}, kSearchMaxRes{384, 96, 48};
Lut bake_to_interp_tolerance(const BakeConfig& given, const BakeOptions& options = {}, BakeReport* report = nullptr,
                             ResolutionSearch* search = nullptr, const std::array<int, 3>& max_res = kSearchMaxRes);

}  // namespace sparkle
