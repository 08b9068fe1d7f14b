// SPDX-License-Identifier: Apache-2.0
// The shape of a texel's sparkle sum. In units of the mean sparkle, one sparkle is Y = s·g with
// s = S/<S> and g = e^{−zκ}/<e^{−zκ}>, z ~ U[0, H]; the texel's sum is X = Y₁ + … + Y_K with
// K ~ Poisson(N). Its law depends only on N, the optical depth Hκ and the diameter law (§7), so it
// is computed once per bake on a (ln N, Hκ) grid, exactly up to discretisation, and the kernels
// interpolate it per texel.
#pragma once
#include <array>
#include <cmath>
#include <functional>
#include <vector>

#include "sparkle/lut.hpp"
#include "sparkle/model.hpp"
#include "sparkle/paint_laws.hpp"
#include "sparkle/visible_fraction.hpp"

namespace sparkle {

// One sparkle's exact law (kernels/sum_reference.h, spk_sparkle_cdf): the diameter law in
// units of √E[d²] and the tables of G(t) = ∫_{−∞}^t F_s(e^τ) dτ and of its complement, from which
// F_Y and 1 − F_Y at any optical depth follow. The table spans s from 1e-12 to where F_s = 1 in double (d = mean + 8.5 spread).
struct SparkleLaw {
    ref_double::SumReferenceSetup setup{};  // the diameter and table fields only
    std::vector<double> integral;           // G, its complement Ḡ, F_s and 1 − F_s at the table's points
    double size_moment2 = 1;                // E[s²]
};
SparkleLaw sparkle_law(const DiameterLaw& diameters);

// The lattice of the exact method: `size` points of spacing `step`, the first at first·step.
struct LatticePlan {
    int size = 0;
    double step = 0, first = 0;
};
// step_max > 0 asks for a step of at most that (within 2^20 points): for convergence checks.
LatticePlan plan_lattice(const SparkleLaw& law, double depth, double count, double step_max = 0);

// Quantiles of X | K >= 1 at the given probability levels, by the discrete Fourier transform of
// the compound Poisson law on a lattice: φ_X = exp(N(φ_Y − 1)); the K = 0 atom is removed in the
// transform, φ_{X|K≥1} = (e^{Nφ_Y} − 1) e^{−N} / (1 − e^{−N}), with a complex expm1 for small N.
// One sparkle's lattice masses come from its exact CDF (spk_sparkle_lattice: mean kept exactly).
// The lattice (plan_lattice) spans all but ~1e-9 of the mass with a step of 0.02 mean sparkles,
// up to 0.1 where σ/500 is coarser, within 2^20 points.
std::vector<double> compound_poisson_quantiles(const SparkleLaw& law, double depth, double count,
                                               const std::vector<double>& levels, double step_max = 0);

// The same quantiles for a sparkle law given by lattice masses (mass m at m·step, E[Y] = 1), the
// whole law on the lattice: the exact law of a law known only by simulation (shared occlusion's
// visible fractions, visible_sparkle_law).
std::vector<double> compound_poisson_quantiles_of_lattice(const std::vector<double>& masses, double step, double count,
                                                          const std::vector<double>& levels, double step_max = 0);

struct ShapeTable {
    double log_n_min = 0, log_n_step = 1;
    int n_count = 0;
    double switch_count = 0;                  // the last row's N: above it the kernels use Cornish–Fisher
    double switch_error = 0;                  // Cornish–Fisher's worst quantile error there (fraction of spread)
    double gaussian_switch_count = INFINITY;  // from here on the Gaussian meets the tolerance
    double gaussian_switch_error = 0;         // the Gaussian's worst quantile error there
    double lattice_error = 0;                 // the exact law's own discretisation error (check_lattice), worst
    double lattice_error_depth = 0;           // column; infinite where no finer lattice could verify it
    // The exact rows are scaled so that the piecewise-linear quantile function's mean is the exact
    // E[X | K ≥ 1] (docs/lut-format.md §5): every quantile moves by the factor. The largest
    // |factor − 1| over the rows and columns, and the N of its row.
    double mean_rescale = 0, mean_rescale_count = 0;
    double depth_min = 0, depth_step = 1;
    int depth_count = 0;
    int simulated_flakes = 0;   // columns from simulated laws (shared occlusion): flakes per node
    double sampling_error = 0;  // and their estimated sampling error (visible_law_sampling_error)
    std::vector<float> values;  // [depth][n][quantile], quantiles divided by their sampled mean
};

// Where one sparkle's law is crowded near 0 (deep layers, Hκ ≳ 40) the automatic lattice step
// does not resolve the sum of a few sparkles. check_lattice finds the step (0: automatic) that
// agrees within tolerance/4 with a lattice 4 times finer at N = 0.3 and 1; build_shape_table uses it
// for a column's rows up to N = 10 (above, the sum is spread out and the automatic step suffices).
// error: that agreement, infinite where 2^20 points cannot give a finer lattice to compare with.
struct LatticeCheck {
    double depth = 0, step = 0, error = 0;
};
LatticeCheck check_lattice(const SparkleLaw& law, double depth, double tolerance);

// Rows per octave of N and depth columns (where the optical depth varies) that keep the table's
// own interpolation error within `tolerance`: 4 and 8 at the default 0.01, up to 16 and 16.
int shape_rows_per_octave(double tolerance);
int shape_depth_columns(double tolerance);

// Rows from N = 1e-4, shape_rows_per_octave(tolerance) per octave, up to the first of two consecutive rows (N >= 4) where
// Cornish–Fisher's worst quantile error is within `tolerance` of the 0.1–0.9 spread at every
// depth column, and at most to N = 65536; depth_count columns from depth_min to depth_max.
// Beyond the table, exact check rows one octave apart (not stored) find where the Gaussian meets
// the tolerance at two consecutive rows: gaussian_switch_count (infinite if not by N = 4.2e6, or
// not below count_max, the largest N the bake can meet: the search stops an octave above it).
ShapeTable build_shape_table(const DiameterLaw& diameters, double depth_min, double depth_max, int depth_count,
                             double tolerance, double count_max = INFINITY);

// The same table whose columns are simulated laws of one sparkle (opaque flakes under shared
// occluders: law_at(column, step), the column's visible-sparkle law on a lattice of `step`, at the
// coordinate column·column_step, Δ). Its lattice error is its step against half of it (N = 0.3, 1).
ShapeTable build_shape_table(const std::function<VisibleSparkleLaw(int column, double step)>& law_at, int columns,
                             double column_step, double step, double tolerance, double count_max = INFINITY);

// The worst quantile error, as a fraction of the exact 0.1–0.9 spread, of an approximate law
// (SPK_SUM_GAUSSIAN or SPK_SUM_CORNISH_FISHER, as the kernels compute it) against exact quantiles.
double approximation_error(int method, const DiameterLaw& diameters, double depth, double count,
                           const std::vector<double>& exact);
// The same for a law given by its moments E[Y^k], k = 0 … 4 (moment[2 … 4] are used).
double approximation_error_of_moments(int method, const double* moment, double count, const std::vector<double>& exact);

// The worst quantile error of q against exact, as a fraction of exact's 0.1–0.9 spread, after
// both are scaled to the conditional mean N / (1 − e^{−N}) as the kernels scale theirs; infinite
// when any value is not finite or the spread vanishes.
double quantile_error(const std::vector<double>& q, const std::vector<double>& exact, double count);

}  // namespace sparkle
