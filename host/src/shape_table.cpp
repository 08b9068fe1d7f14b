#include "sparkle/shape_table.hpp"

#include <fftw3.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <map>
#include <memory>
#include <mutex>
#include <numeric>

namespace sparkle {
namespace {

constexpr int kMinLatticeSize = 8192;
constexpr int kMaxLatticeSize = 65536;
constexpr double kTargetStep = 0.02;  // in mean sparkles: the lattice adds at most h²/4 of variance per sparkle
constexpr double kShapeNMin = 1e-4;
constexpr double kShapeNMax = 65536;  // rows are only computed up to where Cornish–Fisher suffices
constexpr int kRowsPerOctave = 4;

// exp(z) − 1 without cancellation: (e^a − 1) cos b − 2 sin²(b/2) + i e^a sin b.
std::complex<double> expm1_complex(std::complex<double> z) {
    double a = z.real(), b = z.imag(), s = std::sin(0.5 * b);
    return {std::expm1(a) * std::cos(b) - 2 * s * s, std::exp(a) * std::sin(b)};
}

// FFTW planning is not thread-safe: plans are made once per size, under the lock, and kept.
struct Fft {
    int size;
    double* real;
    fftw_complex* spectrum;
    fftw_plan forward, backward;
    explicit Fft(int n) : size(n) {
        real = fftw_alloc_real(n);
        spectrum = fftw_alloc_complex(n / 2 + 1);
        forward = fftw_plan_dft_r2c_1d(n, real, spectrum, FFTW_ESTIMATE);
        backward = fftw_plan_dft_c2r_1d(n, spectrum, real, FFTW_ESTIMATE);
    }
    ~Fft() {
        fftw_destroy_plan(forward);
        fftw_destroy_plan(backward);
        fftw_free(real);
        fftw_free(spectrum);
    }
};

std::mutex fft_mutex;

Fft& fft_of_size(int n) {
    static std::map<int, std::unique_ptr<Fft>> plans;
    auto& slot = plans[n];
    if (!slot) slot = std::make_unique<Fft>(n);
    return *slot;
}

}  // namespace

// The window [lo, lo + M h) holds X | K >= 1 but for ~1e-9 of its mass: from 10σ below the mean
// (or 0) to 12σ above it plus 1.5 of the largest sparkle. The transform is circular, so a window
// that does not start at 0 is unwrapped afterwards; lo is a whole number of steps.
LatticePlan plan_lattice(const std::vector<double>& atoms, double count) {
    double y_max = *std::max_element(atoms.begin(), atoms.end());
    double m2 = 0;
    for (double y : atoms) m2 += y * y;
    m2 /= atoms.size();
    double sigma = std::sqrt(count * m2);
    double lo = std::max(0.0, count - 10 * sigma - 1.5 * y_max);
    double hi = count + 12 * sigma + 1.5 * y_max;
    LatticePlan plan;
    plan.size = kMinLatticeSize;
    while (plan.size < kMaxLatticeSize && (hi - lo) / plan.size > kTargetStep) plan.size *= 2;
    plan.step = (hi - lo) / plan.size;
    plan.first = std::floor(lo / plan.step);
    return plan;
}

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
    LatticePlan plan = plan_lattice(atoms, count);
    const int M = plan.size;
    const double h = plan.step;
    std::lock_guard<std::mutex> lock(fft_mutex);
    Fft& fft = fft_of_size(M);
    std::fill(fft.real, fft.real + M, 0.0);
    double w = 1.0 / atoms.size();
    for (double y : atoms) {
        double x = y / h;
        int j = int(x);
        double f = x - j;
        fft.real[j % M] += w * (1 - f);
        fft.real[(j + 1) % M] += w * f;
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

    // Unwrap: lattice value x = (first + m) h sits at index (first + m) mod M. Its mass is spread
    // uniformly over [x − h/2, x + h/2]; the quantiles invert that piecewise-linear CDF.
    std::vector<double> cdf(M);
    double total = 0;
    long first = long(plan.first);
    for (int m = 0; m < M; ++m) {
        total += std::max(fft.real[(first + m) % M] / M, 0.0);
        cdf[m] = total;
    }
    std::vector<double> q(levels.size());
    for (size_t i = 0; i < levels.size(); ++i) {
        double p = levels[i] * total;
        int m = int(std::lower_bound(cdf.begin(), cdf.end(), p) - cdf.begin());
        m = std::min(m, M - 1);
        double below = m > 0 ? cdf[m - 1] : 0.0, mass = cdf[m] - below;
        double frac = mass > 0 ? (p - below) / mass : 0.5;
        q[i] = std::max(0.0, (double(first + m) - 0.5 + frac) * h);
    }
    return q;
}

double cornish_fisher_error(const DiameterLaw& diameters, double depth, double count,
                            const std::vector<double>& exact) {
    // The kernels' own branch: a table whose only row is below every count.
    ref_double::SparkleParams p{};
    for (int k = 0; k <= 4; ++k) p.size_moment[k] = diameters.size_moment(k);
    for (int i = 0; i < kQuantileCount; ++i) {
        p.quantile_level[i] = quantile_levels()[i];
        p.quantile_z[i] = normal_quantile(quantile_levels()[i]);
    }
    p.shape_n_count = 1;
    p.shape_log_n_min = -1000;
    p.shape_log_n_step = 1;
    double q[kQuantileCount];
    ref_double::spk_sum_quantiles(&p, nullptr, count, depth, q);
    std::vector<double> scaled = exact;
    double mean = 1 / ref_double::spk_depth_mean(count);
    double sampled = ref_double::spk_sampled_mean(p.quantile_level, exact.data());
    for (double& x : scaled) x *= mean / sampled;
    double spread = scaled[14] - scaled[5], worst = 0;
    for (int i = 0; i < kQuantileCount; ++i) worst = std::max(worst, std::fabs(q[i] - scaled[i]) / spread);
    return worst;
}

ShapeTable build_shape_table(const DiameterLaw& diameters, double depth_min, double depth_max,
                             int depth_count, double tolerance) {
    ShapeTable t;
    int max_rows = int(std::ceil(std::log2(kShapeNMax / kShapeNMin) * kRowsPerOctave)) + 1;
    t.log_n_min = std::log(kShapeNMin);
    t.log_n_step = std::log(kShapeNMax / kShapeNMin) / (max_rows - 1);
    t.depth_count = depth_count;
    t.depth_min = depth_min;
    t.depth_step = depth_count > 1 ? (depth_max - depth_min) / (depth_count - 1) : 1.0;
    std::vector<double> levels(quantile_levels().begin(), quantile_levels().end());
    std::vector<std::vector<double>> atoms(depth_count);
    for (int d = 0; d < depth_count; ++d) atoms[d] = sparkle_atoms(diameters, depth_min + d * t.depth_step);
    std::vector<std::vector<float>> rows;  // [row][depth * kQuantileCount + k]
    int good_rows = 0;
    for (int i = 0; i < max_rows; ++i) {
        double count = std::exp(t.log_n_min + i * t.log_n_step);
        std::vector<float> row(size_t(depth_count) * kQuantileCount);
        double cf_worst = 0;
        for (int d = 0; d < depth_count; ++d) {
            std::vector<double> q = compound_poisson_quantiles(atoms[d], count, levels);
            if (count >= 4)
                cf_worst = std::max(cf_worst, cornish_fisher_error(diameters, depth_min + d * t.depth_step, count, q));
            double normaliser = 1 / ref_double::spk_sampled_mean(levels.data(), q.data());
            for (int k = 0; k < kQuantileCount; ++k) row[size_t(d) * kQuantileCount + k] = float(q[k] * normaliser);
        }
        rows.push_back(row);
        t.switch_count = count;
        t.switch_error = cf_worst;
        good_rows = count >= 4 && cf_worst <= tolerance ? good_rows + 1 : 0;
        if (good_rows == 2) break;
    }
    t.n_count = int(rows.size());
    t.values.resize(size_t(depth_count) * t.n_count * kQuantileCount);
    for (int i = 0; i < t.n_count; ++i)
        for (int d = 0; d < depth_count; ++d)
            for (int k = 0; k < kQuantileCount; ++k)
                t.values[(size_t(d) * t.n_count + i) * kQuantileCount + k] = rows[i][size_t(d) * kQuantileCount + k];
    return t;
}

}  // namespace sparkle
