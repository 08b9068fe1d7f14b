// The shape of a texel's sparkle sum. In units of the mean sparkle, one sparkle is Y = s·g with
// s = S/<S> and g = e^{−zκ}/<e^{−zκ}>, z ~ U[0, H]; the texel's sum is X = Y₁ + … + Y_K with
// K ~ Poisson(N). Its law depends only on N, the optical depth Hκ and the diameter law (§7), so it
// is computed once per bake on a (ln N, Hκ) grid, exactly up to discretisation, and the kernels
// interpolate it per texel.
#pragma once
#include <array>
#include <vector>

#include "sparkle/model.hpp"
#include "sparkle/paint_laws.hpp"

namespace sparkle {

// Probability levels of the stored quantiles of X given K >= 1 (docs/lut-format.md).
const std::array<double, kQuantileCount>& quantile_levels();

// One sparkle's law as equal-weight atoms: a product of 128 equal-probability diameters and 128
// equal-probability depths, each factor rescaled to mean 1.
std::vector<double> sparkle_atoms(const DiameterLaw& diameters, double optical_depth);

// The lattice of the exact method: `size` points of spacing `step`, the first at first·step.
struct LatticePlan {
    int size = 0;
    double step = 0, first = 0;
};
LatticePlan plan_lattice(const std::vector<double>& atoms, double count);

// Quantiles of X | K >= 1 at the given probability levels, by the discrete Fourier transform of
// the compound Poisson law on a lattice: φ_X = exp(N(φ_Y − 1)); the K = 0 atom is removed in the
// transform, φ_{X|K≥1} = (e^{Nφ_Y} − 1) e^{−N} / (1 − e^{−N}), with a complex expm1 for small N.
// The lattice (plan_lattice) spans all but ~1e-9 of the mass with a step of at most 0.02 mean
// sparkles where 65536 points allow; atoms are split linearly between lattice points, which keeps
// the mean exact.
std::vector<double> compound_poisson_quantiles(const std::vector<double>& atoms, double count,
                                               const std::vector<double>& levels);

struct ShapeTable {
    double log_n_min = 0, log_n_step = 1;
    int n_count = 0;
    double switch_count = 0;   // the last row's N: above it the kernels use Cornish–Fisher
    double switch_error = 0;   // Cornish–Fisher's worst quantile error there (fraction of spread)
    double depth_min = 0, depth_step = 1;
    int depth_count = 0;
    std::vector<float> values;  // [depth][n][quantile], quantiles divided by their sampled mean
};

// Rows from N = 1e-4, 4 per octave, up to the first of two consecutive rows (N >= 4) where
// Cornish–Fisher's worst quantile error is within `tolerance` of the 0.1–0.9 spread at every
// depth column, and at most to N = 65536; depth_count columns from depth_min to depth_max.
ShapeTable build_shape_table(const DiameterLaw& diameters, double depth_min, double depth_max,
                             int depth_count, double tolerance);

// Cornish–Fisher's worst quantile error against exact quantiles, as the kernels compute it.
double cornish_fisher_error(const DiameterLaw& diameters, double depth, double count,
                            const std::vector<double>& exact);

}  // namespace sparkle
