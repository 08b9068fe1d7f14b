// The explicit-flake ground truth (kernels/flake_sim.h) on the host in double precision: the
// empirical per-texel sparkle luminance for one (light, view) pair at one level.
#pragma once
#include <array>
#include <string>
#include <vector>

#include "sparkle/config.hpp"

namespace sparkle {

struct FlakeSimulation {
    std::vector<std::array<double, 3>> luminance;  // per texel: RGB sparkle sum per unit irradiance
    std::vector<int> sparkles;                     // per texel: number of sparkles
    double cone_flakes = 0;      // mean flakes per texel simulated (normal inside the cone)
    double largest_hit_fraction = 0;  // largest (hit normal's angle from the axis) / cone angle
};

// `texels` independent texels of footprint level_footprint(config, level); `l` and `v` are air
// unit vectors (normal +z) to the source's centre and to the eye. Deterministic in `seed`.
FlakeSimulation simulate_flakes(const BakeConfig& config, const double l[3], const double v[3],
                                int level, unsigned texels, unsigned seed);

// The same in float on an OpenCL device (the first one `devices` selects): fast, for large runs.
FlakeSimulation simulate_flakes_opencl(const BakeConfig& config, const double l[3], const double v[3],
                                       int level, unsigned texels, unsigned seed,
                                       const std::vector<std::string>& devices = {"all"});

}  // namespace sparkle
