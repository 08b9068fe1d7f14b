#include "sparkle/shape_table.hpp"

#include <fftw3.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <memory>
#include <mutex>
#include <numeric>

namespace sparkle {
namespace {

constexpr int kLatticeSize = 8192;
constexpr double kShapeNMin = 1e-4;
constexpr double kShapeNMax = 4096;
constexpr int kRowsPerOctave = 8;

// exp(z) − 1 without cancellation: (e^a − 1) cos b − 2 sin²(b/2) + i e^a sin b.
std::complex<double> expm1_complex(std::complex<double> z) {
    double a = z.real(), b = z.imag(), s = std::sin(0.5 * b);
    return {std::expm1(a) * std::cos(b) - 2 * s * s, std::exp(a) * std::sin(b)};
}

// FFTW planning is not thread-safe; plans are made once and executed on any arrays of the size.
struct Fft {
    double* real;
    fftw_complex* spectrum;
    fftw_plan forward, backward;
    Fft() {
        real = fftw_alloc_real(kLatticeSize);
        spectrum = fftw_alloc_complex(kLatticeSize / 2 + 1);
        forward = fftw_plan_dft_r2c_1d(kLatticeSize, real, spectrum, FFTW_ESTIMATE);
        backward = fftw_plan_dft_c2r_1d(kLatticeSize, spectrum, real, FFTW_ESTIMATE);
    }
    ~Fft() {
        fftw_destroy_plan(forward);
        fftw_destroy_plan(backward);
        fftw_free(real);
        fftw_free(spectrum);
    }
};

std::mutex fft_mutex;

}  // namespace

const std::array<double, kQuantileCount>& quantile_levels() {
    static const std::array<double, kQuantileCount> levels = {
        0.0001, 0.001, 0.01, 0.03, 0.06, 0.1, 0.15, 0.2, 0.3, 0.4,
        0.5,    0.6,   0.7,  0.8,  0.9,  0.95, 0.98, 0.995, 0.999, 0.9999};
    return levels;
}

std::vector<double> sparkle_atoms(const DiameterLaw& diameters, double depth) {
    const int n = 128;
    std::vector<double> s(n), g(n);
    for (int i = 0; i < n; ++i) {
        double d = diameters.quantile((i + 0.5) / n);
        s[i] = d * d;
        g[i] = std::exp(-depth * (i + 0.5) / n);
    }
    double s_mean = std::accumulate(s.begin(), s.end(), 0.0) / n;
    double g_mean = std::accumulate(g.begin(), g.end(), 0.0) / n;
    std::vector<double> atoms;
    atoms.reserve(n * n);
    for (double si : s)
        for (double gi : g) atoms.push_back(si / s_mean * gi / g_mean);
    return atoms;
}

std::vector<double> compound_poisson_quantiles(const std::vector<double>& atoms, double count,
                                               const std::vector<double>& levels) {
    double y_max = *std::max_element(atoms.begin(), atoms.end());
    double m2 = 0;
    for (double y : atoms) m2 += y * y;
    m2 /= atoms.size();
    double range = 1.5 * y_max + count + 12 * std::sqrt(count * m2);
    const int M = kLatticeSize;
    double h = range / M;

    static Fft fft;
    std::lock_guard<std::mutex> lock(fft_mutex);
    std::fill(fft.real, fft.real + M, 0.0);
    double w = 1.0 / atoms.size();
    for (double y : atoms) {
        double x = y / h;
        int j = int(x);
        double f = x - j;
        fft.real[j] += w * (1 - f);
        if (j + 1 < M) fft.real[j + 1] += w * f;
    }
    fftw_execute(fft.forward);
    for (int k = 0; k <= M / 2; ++k) {
        std::complex<double> phi(fft.spectrum[k][0], fft.spectrum[k][1]);
        std::complex<double> cond;
        if (count <= 1)
            cond = expm1_complex(count * phi) / std::expm1(count);
        else
            cond = (std::exp(count * (phi - 1.0)) - std::exp(-count)) / -std::expm1(-count);
        fft.spectrum[k][0] = cond.real();
        fft.spectrum[k][1] = cond.imag();
    }
    fftw_execute(fft.backward);

    // Mass m_j spread uniformly over [(j − ½)h, (j + ½)h]; invert the piecewise-linear CDF.
    std::vector<double> cdf(M);
    double total = 0;
    for (int j = 0; j < M; ++j) {
        total += std::max(fft.real[j] / M, 0.0);
        cdf[j] = total;
    }
    std::vector<double> q(levels.size());
    for (size_t i = 0; i < levels.size(); ++i) {
        double p = levels[i] * total;
        int j = int(std::lower_bound(cdf.begin(), cdf.end(), p) - cdf.begin());
        j = std::min(j, M - 1);
        double below = j > 0 ? cdf[j - 1] : 0.0, mass = cdf[j] - below;
        double frac = mass > 0 ? (p - below) / mass : 0.5;
        q[i] = std::max(0.0, (j - 0.5 + frac) * h);
    }
    return q;
}

ShapeTable build_shape_table(const DiameterLaw& diameters, double depth_min, double depth_max,
                             int depth_count) {
    ShapeTable t;
    t.n_count = int(std::ceil(std::log2(kShapeNMax / kShapeNMin) * kRowsPerOctave)) + 1;
    t.log_n_min = std::log(kShapeNMin);
    t.log_n_step = std::log(kShapeNMax / kShapeNMin) / (t.n_count - 1);
    t.depth_count = depth_count;
    t.depth_min = depth_min;
    t.depth_step = depth_count > 1 ? (depth_max - depth_min) / (depth_count - 1) : 1.0;
    t.values.resize(size_t(t.depth_count) * t.n_count * kQuantileCount);
    std::vector<double> levels(quantile_levels().begin(), quantile_levels().end());
    for (int d = 0; d < t.depth_count; ++d) {
        std::vector<double> atoms = sparkle_atoms(diameters, depth_min + d * t.depth_step);
        for (int i = 0; i < t.n_count; ++i) {
            double count = std::exp(t.log_n_min + i * t.log_n_step);
            std::vector<double> q = compound_poisson_quantiles(atoms, count, levels);
            double normaliser = -std::expm1(-count) / count;  // 1 / E[X | K >= 1]
            for (int k = 0; k < kQuantileCount; ++k)
                t.values[(size_t(d) * t.n_count + i) * kQuantileCount + k] = float(q[k] * normaliser);
        }
    }
    return t;
}

}  // namespace sparkle
