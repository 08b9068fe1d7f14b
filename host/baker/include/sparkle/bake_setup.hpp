// SPDX-License-Identifier: Apache-2.0
// Everything a bake computes before the kernels run: the paint's laws in kernel units, the shape
// table of the sparkle sum, and the kernel parameters in both precisions.
#pragma once
#include <cstddef>
#include <string>
#include <vector>

#include "sparkle/config.hpp"
#include "sparkle/lut.hpp"
#include "sparkle/model.hpp"
#include "sparkle/shape_table.hpp"

namespace sparkle {

struct BakeSetup {
    BakeConfig config;
    ShapeTable shape;
    LightTable light;  // light_table(config)
    ref_double::SparkleParams params_double;
    ref_float::SparkleParams params_float;
    size_t texel_count = 0;
    size_t texels_per_level = 0;
    double count_max = 0;  // a bound on any texel's N (every level), ×2 for rounding
};

// How the source is treated, per texel (the LUT's `source` channel): §3's small-source formula
// where its estimated relative error on N is at most kSourceErrorMax, else the disk integrated
// with rings × azimuths directions. small_source_error: the estimate at the specular peak.
constexpr double kSourceErrorMax = 1e-3;
constexpr double kSourceEstimateTrusted = 1e-2;  // above it at the peak: the disk everywhere
struct SourceQuadrature {
    int rings = 0, azimuths = 0;
    double small_source_error = 0;
};
SourceQuadrature source_quadrature(const BakeConfig& config);
// How the source is treated, as text (the sparkleSourceMethod attribute, `sparkle inspect`).
std::string source_method_text(const SourceQuadrature& source);

// The estimated sampling error (a standard error) the simulated law of one visible sparkle is
// held to: half the tolerance, so that twice it is within the tolerance (docs/model.md §4).
inline double visible_sampling_target(double tolerance) { return tolerance / 2; }

// Fill kernel parameters of either precision from a configuration and a shape table.
template <class Params>
Params make_params(const BakeConfig& config, const ShapeTable& shape);

// Validate-free: callers validate first (sparkle::validate). Builds the shape and light tables, or
// reads them from this process's last few or from the cache on disk (cache_file.hpp).
BakeSetup prepare_bake(const BakeConfig& config);

// The LUT's shape law (docs/lut-format.md §5): the law of the sum the bake's kernels use
// (spk_sum_quantiles: exact table, Cornish–Fisher or Gaussian by N) on the shape table's rows of
// ln N, continued with its step up to setup.count_max, and its columns; in double, divided by the
// conditional mean.
ShapeLaw engine_shape_law(const BakeSetup& setup);

// The LUT's light table (docs/lut-format.md §5): τ₁/T(c_l) and τ₂/T(c_l)² at 181 nodes of θ_l
// (θ_l = 90°·(1 − (1 − j/180)²): 1° apart at the normal, 0.003° at the horizon), τ by a
// quadrature of the disk above the horizon, 32 rings of equal solid angle × 64 azimuths, and 64 ×
// 128 where the horizon cuts the disk; for a source under 1° across, T(cos θ_l) and its square
// where the disk is wholly above the horizon (the difference is O(ρ²), below float's precision).
LightTable light_table(const BakeConfig& config);

// The model's exact law of a texel's sum X | K >= 1 (quantiles at quantile_levels(), units of the
// mean sparkle) at shape coordinate `coordinate` — the optical depth Hκ, or for opaque flakes
// under shared occluders the separation Δ — and mean count N: for the paint's sparkle law by
// compound_poisson_quantiles; for the simulated visible-sparkle law, at the node nearest to Δ of
// the bake's own simulation refined `refine` times (the same flakes: its every refine-th node is
// one of the bake's), so that points between the table's columns can be checked.
std::vector<double> exact_sum_quantiles(const BakeConfig& config, double coordinate, double count, int refine = 4);

}  // namespace sparkle
