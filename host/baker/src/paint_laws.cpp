// SPDX-License-Identifier: Apache-2.0
#include "sparkle/paint_laws.hpp"

#include <cmath>
#include <vector>

namespace sparkle {

double normal_cdf(double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); }

// Abramowitz & Stegun 26.2.23 (|error| < 4.5e-4) for the tail that holds p, then Halley's method
// on that tail's own probability, 0.5·erfc(∓x/√2) (no cancellation near p = 1): cubic, so two or
// three steps reach double resolution (the bisection it replaces took ~56 erfc per quantile, and
// the visible-fraction simulation draws one per flake).
double normal_quantile(double p) {
    if (p <= 0) return -HUGE_VAL;
    if (p >= 1) return HUGE_VAL;
    const bool upper = p > 0.5;
    const double tail = upper ? 1 - p : p;  // exact for p > 0.5 up to p's own rounding
    double t = std::sqrt(-2 * std::log(tail));
    double x = t - (2.515517 + 0.802853 * t + 0.010328 * t * t) /
                       (1 + 1.432788 * t + 0.189269 * t * t + 0.001308 * t * t * t);
    // x > 0 is the quantile of the upper tail `tail`: solve Φ̄(x) = tail.
    for (int i = 0; i < 6; ++i) {
        double survival = 0.5 * std::erfc(x / std::sqrt(2.0));
        double density = std::exp(-0.5 * x * x) / std::sqrt(2 * M_PI);
        if (!(density > 0)) break;
        double e = (survival - tail) / density;  // Newton's step for Φ̄(x) − tail (Φ̄' = −φ, Φ̄'' = xφ)
        double step = e / (1 - 0.5 * x * e);     // Halley's
        x += step;
        if (std::fabs(step) <= 1e-16 * std::fabs(x)) break;
    }
    return upper ? x : -x;
}

DiameterLaw::DiameterLaw(double mean, double spread)
    : mean_(mean), spread_(spread), cut_(spread > 0 ? normal_cdf(-mean / spread) : 0.0) {}

// Standardised truncated normal Z > a: M_k = a^{k−1} λ + (k − 1) M_{k−2}, λ = φ(a)/(1 − Φ(a)),
// (integration by parts of ∫_a^∞ z^k φ(z) dz); then E[d^k] = Σ_j C(k,j) mean^{k−j} spread^j M_j.
double DiameterLaw::raw_moment(int k) const {
    if (spread_ <= 0) return std::pow(mean_, k);
    double a = -mean_ / spread_;
    double lambda = std::exp(-0.5 * a * a) / std::sqrt(2 * M_PI) / (1.0 - cut_);
    double m[9];
    m[0] = 1.0;
    m[1] = lambda;
    for (int j = 2; j <= k; ++j) m[j] = std::pow(a, j - 1) * lambda + (j - 1) * m[j - 2];
    double sum = 0, binom = 1;
    for (int j = 0; j <= k; ++j) {
        sum += binom * std::pow(mean_, k - j) * std::pow(spread_, j) * m[j];
        binom = binom * (k - j) / (j + 1);
    }
    return sum;
}

double DiameterLaw::mean_area() const { return M_PI / 4 * raw_moment(2); }

double DiameterLaw::size_moment(int k) const { return raw_moment(2 * k) / std::pow(raw_moment(2), k); }

double DiameterLaw::cdf(double d) const {
    if (d <= 0) return 0;
    if (spread_ <= 0) return d >= mean_ ? 1 : 0;
    return (normal_cdf((d - mean_) / spread_) - cut_) / (1.0 - cut_);
}

double DiameterLaw::quantile(double p) const {
    if (spread_ <= 0) return mean_;
    return mean_ + spread_ * normal_quantile(cut_ + p * (1.0 - cut_));
}

namespace {
// Composite Simpson on [0, π/2], with at least 200 steps per σ, of f(β) exp(−β²/2σ²) sin β.
template <class F>
double tilt_integral(double sigma, const F& f) {
    int n = int(std::fmin(2e7, std::fmax(2e4, 200 * (M_PI / 2) / sigma))) / 2 * 2;
    double h = (M_PI / 2) / n, sum = 0;
    for (int i = 0; i <= n; ++i) {
        double b = i * h;
        double w = (i == 0 || i == n) ? 1 : (i % 2 ? 4 : 2);
        sum += w * f(b) * std::exp(-b * b / (2 * sigma * sigma)) * std::sin(b);
    }
    return sum * h / 3;
}
}  // namespace

double tilt_normalisation(double sigma) {
    return 2 * M_PI * tilt_integral(sigma, [](double) { return 1.0; });
}

double tilt_mean_cosine(double sigma) {
    return tilt_integral(sigma, [](double b) { return std::cos(b); }) /
           tilt_integral(sigma, [](double) { return 1.0; });
}

// Λ(x) = ∫₀^x lens(a, s) ds in closed form: with s = 2a t, lens = 2a²(acos t − t√(1 − t²)) and
// ∫₀^T (acos t − t√(1 − t²)) dt = T acos T − √(1 − T²) + 1 + ((1 − T²)^{3/2} − 1)/3, so
// Λ = 4a³ [that], T = min(x/2a, 1) (Λ(∞) = 8a³/3). The mean over the diameter law is a midpoint
// rule in probability (kMidpoints quantiles), normalised by the same rule's <πa²> so that
// Ω'(0) = 1 exactly.
std::vector<double> overlap_table(const DiameterLaw& diameters, double area_factor, double x_max, int nodes) {
    constexpr int kMidpoints = 400;
    std::vector<double> radius(kMidpoints);
    double area = 0;
    for (int i = 0; i < kMidpoints; ++i) {
        radius[i] = 0.5 * std::sqrt(area_factor) * diameters.quantile((i + 0.5) / kMidpoints);
        area += M_PI * radius[i] * radius[i] / kMidpoints;
    }
    std::vector<double> table(2 * size_t(nodes));
    for (int k = 0; k < nodes; ++k) {
        double x = x_max * k / (nodes - 1), integral = 0, lens = 0;
        for (double a : radius) {
            if (!(a > 0)) continue;
            double t = std::fmin(x / (2 * a), 1.0), root = std::sqrt(std::fmax(1 - t * t, 0.0));
            integral += 4 * a * a * a * (t * std::acos(t) - root + 1 + (root * root * root - 1) / 3) / kMidpoints;
            lens += 2 * a * a * (std::acos(t) - t * root) / kMidpoints;
        }
        table[2 * size_t(k)] = integral / area;
        table[2 * size_t(k) + 1] = lens / area;
    }
    return table;
}

double source_solid_angle(double diameter_deg) {
    double half = diameter_deg * M_PI / 360.0;
    return 2 * M_PI * (1 - std::cos(half));
}

}  // namespace sparkle
