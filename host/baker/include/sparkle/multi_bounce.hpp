// SPDX-License-Identifier: Apache-2.0
// Ground truth for the light the sparkle model leaves out: a Monte-Carlo tracer of a collimated
// beam through an explicit flake layer, counting flake reflections (docs/model.md §1: only light
// that reaches the eye after exactly one flake reflection sparkles; the rest belongs to the
// paint's regular luminance). benchmarks/multi_bounce.cpp reports it for the default paint.
//
// The layer: a Poisson process of flakes in a laterally periodic box (box_side × box_side × H,
// periodic wrap in x and y), each flake an opaque metal disc with its own diameter (truncated
// normal), normal (tilt law p(m) ∝ exp(−β²/2σ²) per steradian, uniform azimuth) and centre depth
// (uniform on [0, H]). The resin fills 0 < depth < H: the parts of tilted flakes that stick out of
// it above (depth < 0) or below (depth > H) are cut off (clear_coat and substrate_gap move the
// surface and the substrate away from the layer). At depth H lies the substrate, Lambertian with
// the given albedo (0: black, absorbing). Each batch draws its own box.
//
// A photon (RGB weight) enters at a uniform point of the surface: the surface's Fresnel reflection
// F(θ_l) leaves at once (k = 0), the rest refracts in (Snell). It then travels in straight lines:
// the nearest flake it meets (either face) reflects it specularly with the conductor Fresnel
// reflectance at that incidence (per channel); reaching the surface from below it leaves with
// weight 1 − F (unpolarised Fresnel, resin to air) and continues downward with F (total internal
// reflection beyond the critical angle: F = 1); reaching the substrate it is absorbed or
// re-emitted upward by the cosine law. Russian roulette ends photons whose largest channel weight
// falls below 1e-3 (unbiased). Polarisation is not tracked: each interface takes the unpolarised
// reflectance of an unpolarised beam (the scalar approximation the model uses too).
#pragma once
#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include "sparkle/config.hpp"
#include "sparkle/model.hpp"

namespace sparkle {

struct MultiBounceSetup {
    double flakes_per_area = 16000.0;                      // per mm² of paint
    double diameter_mean = 0.015;                          // mm
    double diameter_spread = 0.003;                        // mm
    double tilt_sigma = 12.0 * 3.141592653589793 / 180.0;  // rad; 0: every flake horizontal
    double layer_thickness = 0.015;                        // mm, H
    double resin_index = 1.5;
    std::array<double, 3> metal_n{1.49, 0.96, 0.62};
    std::array<double, 3> metal_k{7.82, 6.69, 5.47};
    double flake_reflectance = -1.0;  // >= 0: every flake reflects this at any incidence (checks)
    double substrate_albedo = 0.0;    // Lambertian substrate; 0: black
    // The resin surface lies clear_coat above the flake layer's top (depth 0), the substrate
    // substrate_gap below its bottom (depth H); flakes are cut by both. 0, 0: the brief's paint,
    // surface at depth 0 and substrate at H, so tilted flakes near either are partly cut off (their
    // parts outside the resin do not exist); a few µm each keep (nearly) every flake whole, as the
    // model's <L> (D<S> of flake area per depth) assumes.
    double clear_coat = 0.0;     // mm
    double substrate_gap = 0.0;  // mm
    double box_side = 0.5;       // mm, the periodic box
    double cell_side = 0.02;     // mm, the lateral grid that finds flakes along a ray
};

// The default paint of a configuration (metal flakes; its interference settings are not used).
MultiBounceSetup multi_bounce_setup(const BakeConfig& config);

// Classes of the energy that leaves: flake reflections k (0, 1, 2, 3+), whether the resin surface
// reflected the photon back down at least once (0/1), whether it met the substrate (0/1), and the
// angle of the exit direction from the mirror direction of the beam (< 5°, 5°–15°, 15°–30°, > 30°).
constexpr int kBounceClasses = 4;
constexpr int kAngleClasses = 4;
constexpr double kAngleEdges[kAngleClasses - 1] = {5.0, 15.0, 30.0};  // degrees
constexpr int kInternalCounts = 16;  // exits tallied by internal reflections j = 0 … 15+

struct MultiBounceTally {
    // energy[k][ir][sub][angle][channel], per unit incident energy
    double energy[kBounceClasses][2][2][kAngleClasses][3] = {};
    double by_internal[kInternalCounts] = {};  // green energy that left after j internal reflections
    double absorbed_flakes[3] = {};            // absorbed by the metal
    double absorbed_substrate[3] = {};
    double reflections = 0;   // flake reflections per photon
    double segments_max = 0;  // longest path in segments (largest over photons)

    // Sum of energy over the classes that pass the filters (−1: any), channel c.
    double sum(int k, int ir, int sub, int angle, int c) const;
};

struct MultiBounceResult {
    MultiBounceTally mean;   // over the batches
    MultiBounceTally error;  // standard error of the mean over batches (each its own box)
    int batches = 0;
    long long photons_per_batch = 0;
    double flakes_per_box = 0;  // mean count of flakes drawn per box
    std::vector<MultiBounceTally> per_batch;

    // Mean over batches and its standard error of any quantity of one batch's tally.
    struct Estimate {
        double value, error;
    };
    Estimate estimate(const std::function<double(const MultiBounceTally&)>& f) const;
};

// The beam comes from the direction θ_l (degrees) in the x–z plane. Deterministic in `seed` for any
// `threads` (each batch has its own random stream and box; batches are summed in order).
MultiBounceResult trace_multi_bounce(const MultiBounceSetup& setup, double theta_l_deg, int batches,
                                     long long photons_per_batch, uint64_t seed, int threads = 0);

// What the model says the tracer's single scatter is: ∫ <L>/E cos θ_v dω_v over the view
// hemisphere, channel `channel` of params (the double reference, spk_texel_moments), by the
// midpoint rule in cos θ_v (mu_steps) and azimuth (phi_steps).
double model_albedo(const ref_double::SparkleParams& params, double theta_l_deg, int channel, int mu_steps = 400,
                    int phi_steps = 720);

}  // namespace sparkle
