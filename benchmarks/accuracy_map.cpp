// Where each approximation breaks: writes CSV tables for docs/accuracy.md (plotted by
// benchmarks/plot_accuracy.py). Host double precision; no OpenCL.
//   1. §3's small-source formula against the disk integral (48 rings x 104 azimuths), relative
//      error of N, over source diameter x tilt spread, at the specular peak and on the flank
//      (flake inclination β = 2σ).
//   2. Approximations of the law of the texel's sum X | K >= 1 against the exact lattice FFT:
//      the Gaussian (matching conditional mean and variance) and Cornish–Fisher (skew and
//      kurtosis) — largest quantile error over the 20 stored levels, as a fraction of the
//      0.1–0.9 quantile spread, over N x optical depth Hκ.
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "sparkle/bake_setup.hpp"
#include "sparkle/shape_table.hpp"

using namespace sparkle;
using Params = ref_double::SparkleParams;

namespace {

Params params(const BakeConfig& c, int rings) {
    ShapeTable flat;
    flat.n_count = flat.depth_count = 1;
    Params p = make_params<Params>(c, flat);
    p.source_rings = rings;
    p.source_azimuths = 2 * rings + 8;
    return p;
}

// l and v at 45° in the specular plane, v rotated so that the internal half vector tilts by β.
void geometry(double beta_target, double n, double l[3], double v[3]) {
    double t = M_PI / 4;
    l[0] = std::sin(t), l[1] = 0, l[2] = std::cos(t);
    // Search the view azimuth offset that gives the wanted β (monotone in the offset).
    double lo = 0, hi = M_PI / 2;
    for (int i = 0; i < 60; ++i) {
        double mid = 0.5 * (lo + hi);
        double vv[3] = {-std::sin(t) * std::cos(mid), std::sin(t) * std::sin(mid), std::cos(t)};
        auto g = ref_double::spk_geometry(n, l[0], l[1], l[2], vv[0], vv[1], vv[2]);
        (g.beta < beta_target ? lo : hi) = mid;
    }
    double a = 0.5 * (lo + hi);
    v[0] = -std::sin(t) * std::cos(a), v[1] = std::sin(t) * std::sin(a), v[2] = std::cos(t);
}

double count(const Params& p, const double l[3], const double v[3]) {
    double out[kChannelCount], depth[3];
    if (p.source_rings > 0) {
        ref_double::spk_texel_moments_extended(&p, l, v, 0.01, out, depth);
    } else {
        auto g = ref_double::spk_geometry(p.resin_index, l[0], l[1], l[2], v[0], v[1], v[2]);
        ref_double::spk_texel_moments(&p, g, 0.01, out, depth);
    }
    return out[SPK_CH_N];
}

void small_source_map(const char* path) {
    FILE* f = std::fopen(path, "w");
    std::fprintf(f, "source_diameter_deg,tilt_spread_deg,where,relative_error,estimate\n");
    for (int i = 0; i <= 24; ++i) {
        double diameter = 0.1 * std::pow(900.0, i / 24.0);  // 0.1° .. 90°
        for (int j = 0; j <= 16; ++j) {
            double sigma = 1.0 * std::pow(30.0, j / 16.0);  // 1° .. 30°
            BakeConfig c;
            c.source_diameter = diameter;
            c.tilt_spread = sigma;
            Params exact = params(c, 48), small = params(c, 0);
            for (int where = 0; where < 2; ++where) {
                double l[3], v[3];
                geometry(where * 2 * sigma * M_PI / 180, c.resin_index, l, v);
                double e = count(exact, l, v), s = count(small, l, v);
                std::fprintf(f, "%.6g,%.6g,%s,%.6g,%.6g\n", diameter, sigma, where ? "flank" : "peak",
                             e > 0 ? s / e - 1 : 0.0, source_quadrature(c).small_source_error);
            }
        }
    }
    std::fclose(f);
}

void sum_law_map(const char* path) {
    FILE* f = std::fopen(path, "w");
    std::fprintf(f, "count,optical_depth,gaussian_error,cornish_fisher_error\n");
    const auto& u = quantile_levels();
    std::vector<double> levels(u.begin(), u.end());
    DiameterLaw diameters(15, 3);
    SparkleLaw law = sparkle_law(diameters);
    for (int d = 0; d <= 12; ++d) {
        double depth = d == 0 ? 1e-6 : 1e-2 * std::pow(1e5, d / 12.0);  // 0 .. 1e3
        auto moment = [&](int k) {
            double gk = ref_double::spk_depth_mean(k * depth);
            for (int i = 0; i < k; ++i) gk /= ref_double::spk_depth_mean(depth);
            return diameters.size_moment(k) * gk;
        };
        double m2 = moment(2), m3 = moment(3), m4 = moment(4);
        for (int i = 0; i <= 40; ++i) {
            double n = 1e-4 * std::pow(1e8, i / 40.0);  // 1e-4 .. 1e4
            auto exact = compound_poisson_quantiles(law, depth, n, levels);
            double spread = exact[14] - exact[5];
            double any = -std::expm1(-n);
            double mean = n / any, var = n * m2 / any - n * n * std::exp(-n) / (any * any);
            double sigma = std::sqrt(std::max(var, 0.0));
            double skew = m3 / (m2 * std::sqrt(m2 * n)), kurt = m4 / (m2 * m2 * n);
            double gauss = 0, cf = 0;
            for (int k = 0; k < kQuantileCount; ++k) {
                double z = normal_quantile(levels[k]), z2 = z * z;
                double qg = std::max(0.0, mean + sigma * z);
                double w = z + (z2 - 1) * skew / 6 + (z2 * z - 3 * z) * kurt / 24 - (2 * z2 * z - 5 * z) * skew * skew / 36;
                double qc = std::max(0.0, n + std::sqrt(n * m2) * w);
                gauss = std::max(gauss, std::fabs(qg - exact[k]) / spread);
                cf = std::max(cf, std::fabs(qc - exact[k]) / spread);
            }
            std::fprintf(f, "%.6g,%.6g,%.6g,%.6g\n", n, depth, gauss, cf);
        }
    }
    std::fclose(f);
}

}  // namespace

int main(int argc, char** argv) {
    std::string dir = argc > 1 ? argv[1] : ".";
    small_source_map((dir + "/small_source.csv").c_str());
    sum_law_map((dir + "/sum_law.csv").c_str());
    std::printf("wrote %s/small_source.csv and %s/sum_law.csv\n", dir.c_str(), dir.c_str());
    return 0;
}
