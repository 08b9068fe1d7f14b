// SPDX-License-Identifier: Apache-2.0
// The statistical laws of a paint (docs/model.md §2) in double precision: flake diameter, flake
// tilt, light source size, and the standard normal functions they need.
#pragma once
#include <array>
#include <vector>

namespace sparkle {

double normal_cdf(double x);
// Inverse of normal_cdf by bisection on erfc: exact to double resolution, fast enough for setup.
double normal_quantile(double p);

// Flake diameter d ~ Normal(mean, spread) truncated to d > 0; s = S/<S> = d²/<d²>.
class DiameterLaw {
public:
    DiameterLaw(double mean, double spread);
    double raw_moment(int k) const;   // E[d^k], exact for the truncated law, k <= 8
    double mean_area() const;         // <S> = (π/4) E[d²]
    double size_moment(int k) const;  // E[s^k] = E[d^{2k}] / E[d²]^k
    double quantile(double p) const;  // inverse CDF of d
    double cdf(double d) const;
    double mean() const { return mean_; }
    double spread() const { return spread_; }

private:
    double mean_, spread_;
    double cut_;  // Φ(−mean/spread): the probability mass removed by the truncation
};

// Z = 2π ∫₀^{π/2} exp(−β²/2σ²) sin β dβ, the normalisation of p(m) per steradian.
double tilt_normalisation(double sigma_rad);

// c̄ = E[cos β] under the tilt law: an occluder's mean projected footprint is c̄·S (docs/model.md §4).
double tilt_mean_cosine(double sigma_rad);

// The overlap function of shared occlusion (docs/model.md §4) at `nodes` equally spaced
// x_k = x_max·k/(nodes − 1): pairs Ω(x_k), Ω'(x_k), with Ω(x) = ∫₀^x <lens(a, s)> ds / <πa²>,
// lens(a, s) the overlap of two discs of radius a at distance s, a = (d/2)√area_factor over the
// diameter law. Ω'(0) = 1, Ω → <8a³/3>/<πa²> for x beyond the largest diameter.
std::vector<double> overlap_table(const DiameterLaw& diameters, double area_factor, double x_max, int nodes);

// Solid angle of a disk of the given angular diameter: A = 2π (1 − cos(δ/2)).
double source_solid_angle(double diameter_deg);

}  // namespace sparkle
