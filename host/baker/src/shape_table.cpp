// SPDX-License-Identifier: Apache-2.0
#include "sparkle/shape_table.hpp"

#include <fftw3.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <complex>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <numeric>
#include <thread>

#include "sparkle/paint_laws.hpp"

namespace sparkle {
namespace {

constexpr int kMinLatticeSize = 8192;
constexpr int kMaxLatticeSize = 1 << 20;
constexpr double kTargetStep = 0.02;  // in mean sparkles: the lattice adds at most h²/4 of variance per sparkle
constexpr double kShapeNMin = 1e-4;
constexpr double kShapeNMax = 65536;          // rows are only computed up to where Cornish–Fisher suffices
constexpr double kGaussianCheckNMax = 4.2e6;  // the Gaussian is looked for up to here

// exp(z) − 1 without cancellation: (e^a − 1) cos b − 2 sin²(b/2) + i e^a sin b.
std::complex<double> expm1_complex(std::complex<double> z) {
    double a = z.real(), b = z.imag(), s = std::sin(0.5 * b);
    return {std::expm1(a) * std::cos(b) - 2 * s * s, std::exp(a) * std::sin(b)};
}

// FFTW planning is not thread-safe, execution is: plans are made once per size, under the lock,
// and kept; each thread transforms its own arrays (fftw_alloc: the planning arrays' alignment).
struct FftPlans {
    fftw_plan forward, backward;
};

std::mutex fft_mutex;

FftPlans plans_of_size(int n) {
    std::lock_guard<std::mutex> lock(fft_mutex);
    static std::map<int, FftPlans> plans;
    auto found = plans.find(n);
    if (found != plans.end()) return found->second;
    double* real = fftw_alloc_real(n);
    fftw_complex* spectrum = fftw_alloc_complex(n / 2 + 1);
    FftPlans p{fftw_plan_dft_r2c_1d(n, real, spectrum, FFTW_ESTIMATE),
               fftw_plan_dft_c2r_1d(n, spectrum, real, FFTW_ESTIMATE)};
    fftw_free(real);
    fftw_free(spectrum);
    plans[n] = p;
    return p;
}

struct FftBuffers {
    int size = 0;
    double* real = nullptr;
    fftw_complex* spectrum = nullptr;
    FftBuffers() = default;
    FftBuffers(const FftBuffers&) = delete;  // owns its buffers
    FftBuffers& operator=(const FftBuffers&) = delete;
    ~FftBuffers() {
        fftw_free(real);
        fftw_free(spectrum);
    }
    void reserve(int n) {
        if (n <= size) return;
        fftw_free(real);
        fftw_free(spectrum);
        real = fftw_alloc_real(n);
        spectrum = fftw_alloc_complex(n / 2 + 1);
        size = n;
    }
};

// Runs task(k) for k = 0 … count − 1 on up to hardware_concurrency() threads.
template <class Task>
void parallel_for(int count, const Task& task) {
    int workers = std::max(1, std::min(count, int(std::thread::hardware_concurrency())));
    std::atomic<int> next{0};
    std::vector<std::thread> threads;
    for (int w = 1; w < workers; ++w)
        threads.emplace_back([&] {
            for (int k; (k = next++) < count;) task(k);
        });
    for (int k; (k = next++) < count;) task(k);
    for (auto& t : threads) t.join();
}

}  // namespace

SparkleLaw sparkle_law(const DiameterLaw& diameters) {
    SparkleLaw law;
    auto& st = law.setup;
    double rms = std::sqrt(diameters.raw_moment(2));
    st.diameter_mean = diameters.mean() / rms;
    st.diameter_spread = diameters.spread() / rms;
    st.diameter_cut = diameters.spread() > 0 ? normal_cdf(-diameters.mean() / diameters.spread()) : 0.0;
    law.size_moment2 = diameters.size_moment(2);
    double d_top = st.diameter_mean + 8.5 * st.diameter_spread;
    double log_max = 2 * std::log(d_top), log_min = std::log(1e-12);
    const int n = 8192;
    st.cdf_count = n;
    st.cdf_log_min = log_min;
    st.cdf_log_step = (log_max - log_min) / (n - 1);
    st.cdf_origin_index = std::clamp(int(std::lround(-log_min / st.cdf_log_step)), 0, n - 1);
    st.cdf_log_origin = log_min + st.cdf_origin_index * st.cdf_log_step;
    // G(τ_min) from F_s(x) ~ c·√x near 0: ∫ F_s(e^τ) dτ = 2 F_s(e^τ_min); then Simpson per step,
    // upwards for G, downwards for its complement Ḡ (0 at the top, where 1 − F_s < 1e-16).
    auto f = [&](double t) { return ref_double::spk_size_cdf(&st, std::exp(t)); };
    auto fc = [&](double t) { return ref_double::spk_size_survival(&st, std::exp(t)); };
    double h = st.cdf_log_step;
    law.integral.assign(4 * size_t(n), 0.0);
    double* G = law.integral.data();
    double* Gc = G + n;
    for (int i = 0; i < n; ++i) G[2 * n + i] = f(log_min + i * h), G[3 * n + i] = fc(log_min + i * h);
    G[0] = 2 * f(log_min);
    for (int i = 1; i < n; ++i) {
        double t0 = log_min + (i - 1) * h, t1 = t0 + h;
        G[i] = G[i - 1] + h * (f(t0) + 4 * f(0.5 * (t0 + t1)) + f(t1)) / 6;
    }
    Gc[n - 1] = 0;
    for (int i = n - 2; i >= 0; --i) {
        double t0 = log_min + i * h, t1 = t0 + h;
        Gc[i] = Gc[i + 1] + h * (fc(t0) + 4 * fc(0.5 * (t0 + t1)) + fc(t1)) / 6;
    }
    return law;
}

// The window [lo, lo + M h) holds X | K >= 1 but for ~1e-9 of its mass: from 10σ below the mean
// (or 0) to 12σ above it plus 1.5 of the largest sparkle. The transform is circular, so a window
// that does not start at 0 is unwrapped afterwards; lo is a whole number of steps.
LatticePlan plan_lattice(const SparkleLaw& law, double depth, double count, double step_max) {
    double y_max = ref_double::spk_sparkle_max(&law.setup, depth);
    double m2 = law.size_moment2 * ref_double::spk_depth_mean(2 * depth) /
                (ref_double::spk_depth_mean(depth) * ref_double::spk_depth_mean(depth));
    double sigma = std::sqrt(count * m2);
    double lo = std::max(0.0, count - 10 * sigma - 1.5 * y_max);
    double hi = count + 12 * sigma + 1.5 * y_max;
    LatticePlan plan;
    plan.size = kMinLatticeSize;
    // The step: 0.02 mean sparkles, or up to 0.1 where σ/500 is coarser (linear splitting adds at
    // most h²/4 to each sparkle's E[Y²] > 1: 0.25 % at h = 0.1, far below the spread's resolution).
    double target = step_max > 0 ? step_max : std::clamp(sigma / 500, kTargetStep, 0.1);
    while (plan.size < kMaxLatticeSize && (hi - lo) / plan.size > target) plan.size *= 2;
    plan.step = (hi - lo) / plan.size;
    plan.first = std::floor(lo / plan.step);
    return plan;
}

// X | K ≥ 1 is one sparkle with probability w₁ = P(K = 1 | K ≥ 1) = N e^{−N} / (1 − e^{−N}) and a
// sum of two or more otherwise: F_X = w₁ F_Y + (1 − w₁) F_{K≥2}. F_Y is exact (spk_sparkle_cdf);
// only the K ≥ 2 part comes from the lattice, by the transform of its characteristic function
// φ_{K≥2} = (e^{Nφ} − 1 − Nφ) e^{−N} / P(K ≥ 2). A lattice of step h cannot place quantiles of a
// law crowded near 0 (at Hκ = 30, 77 % of sparkles are below 0.032 mean sparkles), and with the
// whole law on the lattice that cost 5 % of the spread at small N; now the lattice's error is
// weighted by 1 − w₁ ≈ N/2 there. The quantiles invert F_X by bisection.
std::vector<double> compound_poisson_quantiles(const SparkleLaw& law, double depth, double count,
                                               const std::vector<double>& levels, double step_max) {
    LatticePlan plan = plan_lattice(law, depth, count, step_max);
    const int M = plan.size;
    const double h = plan.step;
    int cells = std::min(M - 1, int(ref_double::spk_sparkle_max(&law.setup, depth) / h) + 2);
    std::vector<double> masses(cells);
    ref_double::spk_sparkle_lattice(&law.setup, law.integral.data(), h, depth, cells, masses.data());
    FftPlans plans = plans_of_size(M);
    thread_local FftBuffers fft;
    fft.reserve(M);
    std::fill(fft.real, fft.real + M, 0.0);
    std::copy(masses.begin(), masses.end(), fft.real);
    fftw_execute_dft_r2c(plans.forward, fft.real, fft.spectrum);
    // The K ≥ 2 part up to its normalisation P(K ≥ 2), which the CDF below divides out (total).
    double e_n = std::exp(-count), w1 = count * e_n / -std::expm1(-count);
    for (int k = 0; k <= M / 2; ++k) {
        std::complex<double> z = count * std::complex<double>(fft.spectrum[k][0], fft.spectrum[k][1]);
        std::complex<double> cond;  // (e^z − 1 − z) e^{−N}
        if (count > 1) {
            cond = std::exp(z - count) - e_n * (1.0 + z);  // e^{−N} alone may underflow
        } else if (std::abs(z) < 0.5) {
            std::complex<double> term = z, rest = 0.0;
            for (int j = 2; j < 30; ++j) {
                term *= z / double(j);
                rest += term;
            }
            cond = rest * e_n;
        } else {
            cond = (expm1_complex(z) - z) * e_n;
        }
        fft.spectrum[k][0] = cond.real();
        fft.spectrum[k][1] = cond.imag();
    }
    fftw_execute_dft_c2r(plans.backward, fft.spectrum, fft.real);

    // Unwrap: lattice value x = (first + m) h sits at index (first + m) mod M. Its mass is spread
    // uniformly over [x − h/2, x + h/2]: a piecewise-linear CDF of the K ≥ 2 part.
    std::vector<double> cdf(M);
    double total = 0;
    long first = long(plan.first);
    for (int m = 0; m < M; ++m) {
        total += std::max(fft.real[(first + m) % M] / M, 0.0);
        cdf[m] = total;
    }
    auto cdf_rest = [&](double x) {
        double pos = x / h - double(first) + 0.5;  // cell m spans [m, m + 1) in these units
        if (pos <= 0) return 0.0;
        if (pos >= M) return 1.0;
        int m = int(pos);
        double below = m > 0 ? cdf[m - 1] : 0.0;
        return (below + (cdf[m] - below) * (pos - m)) / total;
    };
    auto cdf_x = [&](double x) {
        double single = ref_double::spk_sparkle_cdf(&law.setup, law.integral.data(), x, depth, 0);
        return w1 * single + (total > 0 ? (1 - w1) * cdf_rest(x) : 0.0);
    };
    double top = std::max((double(first) + M) * h, ref_double::spk_sparkle_max(&law.setup, depth));
    std::vector<double> q(levels.size());
    for (size_t i = 0; i < levels.size(); ++i) {
        double lo = 0, hi = top;
        for (int it = 0; it < 100 && hi - lo > 1e-12 * hi; ++it) {
            double mid = 0.5 * (lo + hi);
            (cdf_x(mid) < levels[i] ? lo : hi) = mid;
        }
        q[i] = 0.5 * (lo + hi);
    }
    return q;
}

// The same law for a sparkle given by lattice masses (mass m at m·step): the whole of X | K >= 1
// transformed, φ_{X|K≥1} = (e^{Nφ} − 1)e^{−N} / (1 − e^{−N}), its CDF piecewise linear (each
// lattice point's mass spread over its cell). The window is plan_lattice's, [N − 10σ − 1.5 y_max,
// N + 12σ + 1.5 y_max) (from 0 where that is negative; a circular transform, unwrapped), its step
// the masses' or, where the spread allows, up to σ/500 and at most 0.1 (plan_lattice's: linear
// splitting adds at most h²/4 to one sparkle's E[Y²]) in 2^j steps, coarser only where 2^20
// points would not hold the window.
std::vector<double> compound_poisson_quantiles_of_lattice(const std::vector<double>& masses, double step, double count,
                                                          const std::vector<double>& levels, double step_max) {
    double second = 0;
    for (size_t m = 0; m < masses.size(); ++m) second += masses[m] * (m * step) * (m * step);
    double sigma = std::sqrt(count * second), y_max = masses.size() * step;
    double lo = std::max(0.0, count - 10 * sigma - 1.5 * y_max), hi = count + 12 * sigma + 1.5 * y_max;
    double target = std::max(step, step_max > 0 ? step_max : std::clamp(sigma / 500, step, 0.1));
    double h = step;
    while (2 * h <= target || (hi - lo) / h > kMaxLatticeSize) h *= 2;
    int M = 1024;  // the law is on the lattice whole: no minimum size for an exact K = 1 part
    while (M < kMaxLatticeSize && (hi - lo) / M > h) M *= 2;
    const long first = long(std::floor(lo / h));
    FftPlans plans = plans_of_size(M);
    thread_local FftBuffers fft;
    fft.reserve(M);
    std::fill(fft.real, fft.real + M, 0.0);
    const double ratio = step / h;
    for (size_t m = 0; m < masses.size(); ++m) {  // one sparkle's masses, linearly split onto step h
        double pos = m * ratio;
        long i = long(pos);
        fft.real[i % M] += (i + 1 - pos) * masses[m];
        fft.real[(i + 1) % M] += (pos - i) * masses[m];
    }
    fftw_execute_dft_r2c(plans.forward, fft.real, fft.spectrum);
    double e_n = std::exp(-count), norm = -std::expm1(-count);
    for (int k = 0; k <= M / 2; ++k) {
        std::complex<double> z = count * std::complex<double>(fft.spectrum[k][0], fft.spectrum[k][1]);
        std::complex<double> cond = count > 1 ? std::exp(z - count) - e_n : expm1_complex(z) * e_n;
        cond /= norm;
        fft.spectrum[k][0] = cond.real();
        fft.spectrum[k][1] = cond.imag();
    }
    fftw_execute_dft_c2r(plans.backward, fft.spectrum, fft.real);
    // Unwrap: lattice value (first + i)·h sits at index (first + i) mod M.
    std::vector<double> cdf(M);
    double total = 0;
    for (int i = 0; i < M; ++i) cdf[i] = total += std::max(fft.real[(first + i) % M] / M, 0.0);
    std::vector<double> q(levels.size());
    for (size_t i = 0; i < levels.size(); ++i) {
        double target_mass = levels[i] * total;
        int m = int(std::lower_bound(cdf.begin(), cdf.end(), target_mass) - cdf.begin());
        m = std::min(m, M - 1);
        double below = m > 0 ? cdf[m - 1] : 0.0, cell = cdf[m] - below;
        double frac = cell > 0 ? (target_mass - below) / cell : 0.5;
        q[i] = std::max(0.0, (double(first + m) - 0.5 + frac) * h);
    }
    return q;
}

double quantile_error(const std::vector<double>& q, const std::vector<double>& exact, double count) {
    double mean = 1 / ref_double::spk_depth_mean(count);
    std::vector<double> u(quantile_levels().begin(), quantile_levels().end());
    auto scaled = [&](const std::vector<double>& x) {
        std::vector<double> y = x;
        double sampled = ref_double::spk_sampled_mean(u.data(), x.data());
        if (sampled > 0)
            for (double& v : y) v *= mean / sampled;
        return y;
    };
    std::vector<double> a = scaled(q), b = scaled(exact);
    double spread = b[14] - b[5], worst = 0;
    for (int i = 0; i < kQuantileCount; ++i) {
        double d = std::fabs(a[i] - b[i]) / spread;
        if (!std::isfinite(d)) return INFINITY;  // NaN or a vanished spread is no match
        worst = std::max(worst, d);
    }
    return worst;
}

double approximation_error(int method, const DiameterLaw& diameters, double depth, double count,
                           const std::vector<double>& exact) {
    ref_double::SparkleParams p{};
    for (int k = 0; k <= 4; ++k) p.size_moment[k] = diameters.size_moment(k);
    std::vector<double> q(kQuantileCount);
    if (method == SPK_SUM_GAUSSIAN) ref_double::spk_sum_gaussian(&p, count, depth, q.data());
    else ref_double::spk_sum_cornish_fisher(&p, count, depth, q.data());
    return quantile_error(q, exact, count);
}

double approximation_error_of_moments(int method, const double* moment, double count,
                                      const std::vector<double>& exact) {
    // The kernels' own code with this law's moments: the visible-sparkle law of every node set to them.
    ref_double::SparkleParams p{};
    p.visible_fraction = 1;
    p.hidden_step = 1;
    for (int k = 0; k < SPK_HIDDEN_NODES; ++k)
        for (int j = 0; j < 3; ++j) p.visible_law[4 * k + 1 + j] = float(moment[2 + j]);
    std::vector<double> q(kQuantileCount);
    if (method == SPK_SUM_GAUSSIAN) ref_double::spk_sum_gaussian(&p, count, 0.0, q.data());
    else ref_double::spk_sum_cornish_fisher(&p, count, 0.0, q.data());
    return quantile_error(q, exact, count);
}

// Bilinear interpolation's error falls with the square of the row step: at 4 rows per octave it
// is at most 0.002 of the spread (test_shape_table), so tighter tolerances get more rows.
int shape_rows_per_octave(double tolerance) { return tolerance >= 0.008 ? 4 : tolerance >= 0.002 ? 8 : 16; }
int shape_depth_columns(double tolerance) { return tolerance >= 0.004 ? 8 : 16; }

// The step at N = 0.3 and 1 is compared with a quarter of it and halved (up to 5 times) until
// they agree within tolerance/4. A comparison whose finer lattice is not at least twice as fine
// (2^20 points reached) verifies nothing: if the first one cannot be made, the error is infinite.
LatticeCheck check_lattice(const SparkleLaw& law, double depth, double tolerance) {
    std::vector<double> levels(quantile_levels().begin(), quantile_levels().end());
    LatticeCheck check;
    check.depth = depth;
    check.error = INFINITY;
    double step = 0;
    for (int refine = 0; refine <= 5; ++refine) {
        double err = 0;
        bool verified = true;
        for (double n : {0.3, 1.0}) {
            double h = plan_lattice(law, depth, n, step).step;
            if (plan_lattice(law, depth, n, h / 4).step > 0.5 * h) {
                verified = false;
                break;
            }
            err = std::max(err, quantile_error(compound_poisson_quantiles(law, depth, n, levels, step),
                                               compound_poisson_quantiles(law, depth, n, levels, h / 4), n));
        }
        if (!verified) break;  // the last verified step and error stand
        check.step = step;
        check.error = err;
        if (err <= tolerance / 4) break;
        step = plan_lattice(law, depth, 0.3, step).step / 2;
    }
    return check;
}

namespace {

// One column of the table: its exact law (quantiles at N with a lattice step, 0 for the law's
// own) and the approximations' error against it.
struct ColumnLaw {
    std::function<std::vector<double>(double count, double step)> exact;
    std::function<double(int method, double count, const std::vector<double>& exact)> approximation_error;
    LatticeCheck check;
    bool gaussian_search = true;  // a column the search for the Gaussian's switch beyond the table uses
};

// The rows of §7's table for any columns; see build_shape_table below.
ShapeTable build_table(const std::vector<ColumnLaw>& columns, double depth_min, double depth_step, double tolerance,
                       double count_max) {
    ShapeTable t;
    const int depth_count = int(columns.size());
    const int rows_per_octave = shape_rows_per_octave(tolerance);
    int max_rows = int(std::ceil(std::log2(kShapeNMax / kShapeNMin) * rows_per_octave)) + 1;
    t.log_n_min = std::log(kShapeNMin);
    t.log_n_step = std::log(kShapeNMax / kShapeNMin) / (max_rows - 1);
    t.depth_count = depth_count;
    t.depth_min = depth_min;
    t.depth_step = depth_step;
    std::vector<double> levels(quantile_levels().begin(), quantile_levels().end());
    for (const ColumnLaw& c : columns)
        if (!(c.check.error <= t.lattice_error)) t.lattice_error = c.check.error, t.lattice_error_depth = c.check.depth;
    // Worst errors of Cornish–Fisher and the Gaussian over the columns at row i.
    auto row_errors = [&](int i, std::vector<float>* row) {
        double count = std::exp(t.log_n_min + i * t.log_n_step), cf = 0, gauss = 0;
        for (int d = 0; d < depth_count; ++d) {
            if (!row && !columns[d].gaussian_search) continue;
            double step = count <= 10 ? columns[d].check.step : 0.0;
            std::vector<double> q = columns[d].exact(count, step);
            cf = std::max(cf, columns[d].approximation_error(SPK_SUM_CORNISH_FISHER, count, q));
            gauss = std::max(gauss, columns[d].approximation_error(SPK_SUM_GAUSSIAN, count, q));
            if (!row) continue;
            double normaliser = 1 / ref_double::spk_sampled_mean(levels.data(), q.data());
            double rescale = std::fabs(normaliser / ref_double::spk_depth_mean(count) - 1);
            if (rescale > t.mean_rescale) t.mean_rescale = rescale, t.mean_rescale_count = count;
            for (int k = 0; k < kQuantileCount; ++k) (*row)[size_t(d) * kQuantileCount + k] = float(q[k] * normaliser);
        }
        return std::array<double, 3>{count, cf, gauss};
    };
    std::vector<std::vector<float>> rows;  // [row][depth * kQuantileCount + k]
    int good_rows = 0, good_gauss = 0, i = 0;
    auto track_gaussian = [&](const std::array<double, 3>& e) {
        if (e[2] <= tolerance) {
            if (good_gauss++ == 0) t.gaussian_switch_count = e[0], t.gaussian_switch_error = e[2];
        } else {
            good_gauss = 0;
            t.gaussian_switch_count = INFINITY;
        }
    };
    // Rows are computed a batch at a time on every core (a few rows past the stop are wasted),
    // then taken in order.
    int batch = std::max(1, int(std::thread::hardware_concurrency()));
    bool done = false;
    for (; !done && i < max_rows; i += batch) {
        int n = std::min(batch, max_rows - i);
        std::vector<std::vector<float>> computed(n, std::vector<float>(size_t(depth_count) * kQuantileCount));
        std::vector<std::array<double, 3>> errors(n);
        parallel_for(n, [&](int k) { errors[k] = row_errors(i + k, &computed[k]); });
        for (int k = 0; k < n && !done; ++k) {
            const auto& e = errors[k];
            rows.push_back(std::move(computed[k]));
            t.switch_count = e[0];
            t.switch_error = e[1];
            if (e[0] >= 4) track_gaussian(e);
            good_rows = e[0] >= 4 && e[1] <= tolerance ? good_rows + 1 : 0;
            if (good_rows == 2) {
                done = true;
                i += k;  // the row that ended the table
            }
        }
    }
    if (done) i -= batch;  // undo the loop's increment
    else i = max_rows - 1;
    int max_check = int(std::ceil(std::log2(kGaussianCheckNMax / kShapeNMin) * rows_per_octave));
    std::vector<int> checks;
    for (int r = i + rows_per_octave; r <= max_check; r += rows_per_octave) {
        if (std::exp(t.log_n_min + (r - rows_per_octave) * t.log_n_step) > count_max) break;  // no texel gets there
        checks.push_back(r);
    }
    for (size_t c = 0; good_gauss < 2 && c < checks.size(); c += batch) {
        int n = int(std::min(checks.size() - c, size_t(batch)));
        std::vector<std::array<double, 3>> errors(n);
        parallel_for(n, [&](int k) { errors[k] = row_errors(checks[c + k], nullptr); });
        for (int k = 0; k < n && good_gauss < 2; ++k) track_gaussian(errors[k]);
    }
    if (good_gauss < 2) t.gaussian_switch_count = INFINITY;
    t.n_count = int(rows.size());
    t.values.resize(size_t(depth_count) * t.n_count * kQuantileCount);
    for (int r = 0; r < t.n_count; ++r)
        for (int d = 0; d < depth_count; ++d)
            for (int k = 0; k < kQuantileCount; ++k)
                t.values[(size_t(d) * t.n_count + r) * kQuantileCount + k] = rows[r][size_t(d) * kQuantileCount + k];
    return t;
}

}  // namespace

ShapeTable build_shape_table(const DiameterLaw& diameters, double depth_min, double depth_max, int depth_count,
                             double tolerance, double count_max) {
    std::vector<double> levels(quantile_levels().begin(), quantile_levels().end());
    SparkleLaw law = sparkle_law(diameters);
    double depth_step = depth_count > 1 ? (depth_max - depth_min) / (depth_count - 1) : 1.0;
    std::vector<ColumnLaw> columns(depth_count);
    parallel_for(depth_count, [&](int d) {
        double depth = depth_min + d * depth_step;
        columns[d].check = check_lattice(law, depth, tolerance);
        columns[d].exact = [&law, &levels, depth](double count, double step) {
            return compound_poisson_quantiles(law, depth, count, levels, step);
        };
        columns[d].approximation_error = [&diameters, depth](int method, double count, const std::vector<double>& q) {
            return approximation_error(method, diameters, depth, count, q);
        };
    });
    return build_table(columns, depth_min, depth_step, tolerance, count_max);
}

// The lattice check of a simulated law: its step against half of it, at N = 0.3 and 1, at the
// first, middle and last columns.
ShapeTable build_shape_table(const std::function<VisibleSparkleLaw(int column, double step)>& law_at, int columns_count,
                             double column_step, double step, double tolerance, double count_max) {
    std::vector<double> levels(quantile_levels().begin(), quantile_levels().end());
    std::vector<VisibleSparkleLaw> laws(columns_count);
    std::vector<ColumnLaw> columns(columns_count);
    parallel_for(columns_count, [&](int d) {
        laws[d] = law_at(d, step);
        double err = 0;
        if (d == 0 || d == columns_count / 2 || d == columns_count - 1) {  // the first, middle and last
            VisibleSparkleLaw finer = law_at(d, step / 2);
            for (double n : {0.3, 1.0})
                err = std::max(
                    err, quantile_error(compound_poisson_quantiles_of_lattice(laws[d].masses, step, n, levels),
                                        compound_poisson_quantiles_of_lattice(finer.masses, step / 2, n, levels), n));
        }
        columns[d].check = {d * column_step, 0.0, err};
        const VisibleSparkleLaw* law = &laws[d];
        columns[d].exact = [law, &levels](double count, double step_max) {
            return compound_poisson_quantiles_of_lattice(law->masses, law->step, count, levels, step_max);
        };
        columns[d].approximation_error = [law](int method, double count, const std::vector<double>& q) {
            return approximation_error_of_moments(method, law->moment, count, q);
        };
    });
    // The Gaussian's error beyond the table is its skewness term's, ∝ E[Y³]/E[Y²]^{3/2}: the search
    // for its switch (large N, the costly rows) uses the columns of the largest and smallest
    // skewness and the middle one.
    auto skewness = [&](int d) { return laws[d].moment[3] / std::pow(laws[d].moment[2], 1.5); };
    int most = 0, least = 0;
    for (int d = 1; d < columns_count; ++d) {
        if (skewness(d) > skewness(most)) most = d;
        if (skewness(d) < skewness(least)) least = d;
    }
    for (int d = 0; d < columns_count; ++d)
        columns[d].gaussian_search = d == most || d == least || d == columns_count / 2;
    return build_table(columns, 0.0, column_step, tolerance, count_max);
}

}  // namespace sparkle
