#include "sparkle/paint_laws.hpp"

#include <cmath>

namespace sparkle {

double normal_cdf(double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); }

double normal_quantile(double p) {
    if (p <= 0) return -INFINITY;
    if (p >= 1) return INFINITY;
    double lo = -40, hi = 40;
    for (int i = 0; i < 200 && hi - lo > 1e-15 * (1 + std::fabs(lo)); ++i) {
        double mid = 0.5 * (lo + hi);
        (normal_cdf(mid) < p ? lo : hi) = mid;
    }
    return 0.5 * (lo + hi);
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

double DiameterLaw::size_moment(int k) const {
    return raw_moment(2 * k) / std::pow(raw_moment(2), k);
}

double DiameterLaw::cdf(double d) const {
    if (d <= 0) return 0;
    if (spread_ <= 0) return d >= mean_ ? 1 : 0;
    return (normal_cdf((d - mean_) / spread_) - cut_) / (1.0 - cut_);
}

double DiameterLaw::quantile(double p) const {
    if (spread_ <= 0) return mean_;
    return mean_ + spread_ * normal_quantile(cut_ + p * (1.0 - cut_));
}

// Composite Simpson on [0, π/2], with at least 200 steps per σ.
double tilt_normalisation(double sigma) {
    int n = int(std::fmin(2e7, std::fmax(2e4, 200 * (M_PI / 2) / sigma))) / 2 * 2;
    double h = (M_PI / 2) / n, sum = 0;
    for (int i = 0; i <= n; ++i) {
        double b = i * h;
        double w = (i == 0 || i == n) ? 1 : (i % 2 ? 4 : 2);
        sum += w * std::exp(-b * b / (2 * sigma * sigma)) * std::sin(b);
    }
    return 2 * M_PI * sum * h / 3;
}

double source_solid_angle(double diameter_deg) {
    double half = diameter_deg * M_PI / 360.0;
    return 2 * M_PI * (1 - std::cos(half));
}

}  // namespace sparkle
