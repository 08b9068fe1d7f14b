// SPDX-License-Identifier: Apache-2.0
// The explicit-flake ground truth (kernels/flake_sim.h) on the host in double precision: the
// empirical per-texel sparkle luminance for one (light, view) pair at one level.
#pragma once
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "sparkle/config.hpp"
#include "sparkle/model.hpp"

namespace sparkle {

// How an aligned flake's light is occluded on its way down and back up (kernels/flake_sim.h).
enum class Occlusion {
    Analytic,     // the model's own reading: e^{−zκ}, κ = D<S>(ε_l + ε_v) (docs/model.md §4)
    Shared,       // explicit occluders, one field for both exact rays (the ground truth)
    Independent,  // explicit occluders, an independent field for each ray (§4's independent limit)
};

// The occluder field differs from the paint's own flakes only where a test asks (closed-form
// checks): unset members take the paint's values.
struct OccluderOverrides {
    std::optional<double> tilt_spread;  // degrees, σ of the occluders' tilt law; 0: horizontal
    std::optional<double> per_area;     // occluder centres per mm² of paint (default D·H)
    std::optional<double> top, bottom;  // mm, depth range of the centres (default [0, H]); top
                                        // alone, or top == bottom: all centres in that one plane.
                                        // top < 0 puts centres above the resin surface too, where
                                        // only the part of a disc inside the resin blocks: with
                                        // top = −(largest occluder radius) the field near the
                                        // surface is that of an unbounded layer (no edge effect)
    std::optional<double> clear_coat;   // mm of clear resin above the flake layer (default 0): the
                                        // parts of tilted flakes sticking out of the layer block
                                        // inside it, as in a base coat under a clear coat
};

struct FlakeSimOptions {
    Occlusion occlusion = Occlusion::Shared;
    int disc_points = 64;  // points per flake in the explicit modes
    OccluderOverrides occluders;
};

struct FlakeSimulation {
    std::vector<std::array<double, 3>> luminance;  // per texel: RGB sparkle sum per unit irradiance
    std::vector<int> sparkles;                     // per texel: aligned flakes that reflect the eye ray into the source
    std::vector<int> visible;                      // per texel: of those, the ones with green flux > 0
    std::vector<double> transmitted;               // per texel: sum over its sparkles of the green visible fraction
    double cone_flakes = 0;                        // mean flakes per texel simulated (normal inside the cone)
    double largest_hit_fraction = 0;               // largest (hit normal's angle from the axis) / cone angle
    long truncated = 0;                            // flakes whose occluder field was cut short (must be 0)
};

// `texels` independent texels of footprint level_footprint(config, level); `l` and `v` are air
// unit vectors (normal +z) to the source's centre and to the eye. Deterministic in `seed`.
FlakeSimulation simulate_flakes(const BakeConfig& config, const double l[3], const double v[3], int level,
                                unsigned texels, unsigned seed, const FlakeSimOptions& options = {});

// The same in float on an OpenCL device (the first one `devices` selects): fast, for large runs.
FlakeSimulation simulate_flakes_opencl(const BakeConfig& config, const double l[3], const double v[3], int level,
                                       unsigned texels, unsigned seed,
                                       const std::vector<std::string>& devices = {"all"},
                                       const FlakeSimOptions& options = {});

// What one texel's simulation is given (tests call the kernel header's functions with them):
// the paint's parameters and the setup for one (light, view) pair and level. Throws
// std::invalid_argument for overrides out of range.
ref_double::SparkleParams flake_sim_params(const BakeConfig& config);
ref_double::FlakeSimSetup flake_sim_setup(const BakeConfig& config, const double l[3], const double v[3], int level,
                                          unsigned seed, const FlakeSimOptions& options = {});

}  // namespace sparkle
