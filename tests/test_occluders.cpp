// SPDX-License-Identifier: Apache-2.0
// The ground truth's explicit occluders (kernels/flake_sim.h: spk_occluder_field,
// spk_ray_transmittance, spk_candidate_transmittance) against closed forms, and what they measure
// against the LUT's independent exponential (docs/model.md §4).
//   a. one plane of horizontal occluders: P(one ray clear) = exp(−ρ<S>), P(both clear) =
//      exp(−ρ E[2πa² − lens(a, s)]) for two rays s apart at the plane; 100000 fields per
//      separation, each probability within 4 binomial standard errors;
//   b. the independent limit (one field per ray) from a point at depth z: metal with horizontal
//      occluders exp(−2zD<S>), metal with the paint's tilt law exp(−Λ_l − Λ_v) with
//      Λ = D[<S>E[cos β] z − (2/3)E[b³]E[sin β cos β]] (the second term vanishes when centres
//      also lie above the surface, also checked), interference with horizontal occluders
//      exp(−zD<S>(R(θ_l') + R(θ_v'))) per channel; 100000 fields each, within 4 standard errors;
//      and the whole simulation in that limit with horizontal occluders against the analytic mode
//      on the same flakes, ratio within 4 standard errors of 1;
//   d. at the specular peak, shared occluders give more light than independent ones (Harris–FKG:
//      both rays' transmittances decrease as occluders are added, so they are positively correlated
//      under a Poisson field), by more than 4 standard errors; and the measured ratios to the LUT.
// (c, the thin layer, is GroundTruth.ThinLayerEveryOcclusionModeAgreesWithLut.)
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <sstream>

#include "sparkle/baker.hpp"
#include "sparkle/consumer.hpp"
#include "sparkle/flake_simulator.hpp"
#include "test_support.hpp"

using namespace sparkle;
using ref_double::SpkOccluder;

namespace {

constexpr unsigned kFields = 100000;

// E[f(d)] over the occluders' diameter law, Normal(d₀, σ_d) truncated to (0, d₀ + 6σ_d] (mm):
// composite Simpson, 4000 steps over [max(0, d₀ − 10σ_d), d₀ + 6σ_d].
double diameter_mean_of(const BakeConfig& c, const std::function<double(double)>& f) {
    double m = c.diameter_mean * 1e-3, s = c.diameter_spread * 1e-3;
    double lo = std::max(0.0, m - 10 * s), hi = m + 6 * s;
    const int n = 4000;
    double h = (hi - lo) / n, num = 0, den = 0;
    for (int i = 0; i <= n; ++i) {
        double d = lo + i * h, w = (i == 0 || i == n) ? 1 : (i % 2 ? 4 : 2);
        double p = std::exp(-0.5 * (d - m) * (d - m) / (s * s));
        num += w * p * f(d);
        den += w * p;
    }
    return num / den;
}

// E[f(β)] over the tilt law per steradian ∝ exp(−β²/2σ²), i.e. β ∝ exp(−β²/2σ²) sin β on
// [0, π/2]: composite Simpson with 20000 steps.
double tilt_mean_of(double sigma_deg, const std::function<double(double)>& f) {
    double s = sigma_deg * M_PI / 180;
    const int n = 20000;
    double h = (M_PI / 2) / n, num = 0, den = 0;
    for (int i = 0; i <= n; ++i) {
        double b = i * h, w = (i == 0 || i == n) ? 1 : (i % 2 ? 4 : 2);
        double p = std::exp(-b * b / (2 * s * s)) * std::sin(b);
        num += w * p * f(b);
        den += w * p;
    }
    return num / den;
}

// Area of the intersection of two discs of radius a whose centres are s apart.
double lens(double a, double s) {
    if (s >= 2 * a) return 0;
    return 2 * a * a * std::acos(s / (2 * a)) - 0.5 * s * std::sqrt(4 * a * a - s * s);
}

// Internal (refracted) unit direction of an air direction at polar angle θ and azimuth φ.
void internal_direction(double n, double theta_deg, double phi_deg, double w[3]) {
    double t = theta_deg * M_PI / 180, p = phi_deg * M_PI / 180;
    double s = std::sin(t) / n;
    w[0] = s * std::cos(p);
    w[1] = s * std::sin(p);
    w[2] = std::sqrt(1 - s * s);
}

// A setup whose occluder field the checks drive directly (the pair of directions is irrelevant to
// the field; the rays are passed explicitly).
ref_double::FlakeSimSetup field_setup(const BakeConfig& c, const FlakeSimOptions& o, unsigned seed) {
    double l[3] = {std::sin(0.5), 0, std::cos(0.5)}, v[3] = {-std::sin(0.5), 0, std::cos(0.5)};
    return flake_sim_setup(c, l, v, 0, seed, o);
}

double binomial_se(double p, unsigned n) { return std::sqrt(p * (1 - p) / n); }

BakeConfig example(const std::string& name) {
    std::ifstream in(test::source_dir() + "/examples/" + name);
    std::stringstream s;
    s << in.rdbuf();
    return config_from_toml(s.str());
}

double elapsed_s(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

// a. Horizontal occluders (σ = 0) whose centres all lie in one plane at depth 10 µm, ρ per mm²,
// seen from a point h = 50 µm below it by two rays tilted ∓Δ/2 in x: they cross the plane
// s = hΔ apart. A horizontal disc of radius a blocks a ray iff its centre lies within a of the
// crossing point, so the number blocking one ray is Poisson(ρπa²) averaged over a, and the number
// blocking either is Poisson(ρ·area of the union of two discs, 2πa² − lens(a, s)). s = 0: both
// rays the same (exp(−ρ<S>)); s = 40 µm > d_max = 33 µm: disjoint (exp(−2ρ<S>)).
TEST(Occluders, OneHorizontalLayerClosedForms) {
    auto t0 = std::chrono::steady_clock::now();
    BakeConfig c;
    const double plane = 0.010, h = 0.050, rho = 2500;  // mm, mm, per mm²
    FlakeSimOptions o;
    o.occluders.tilt_spread = 0.0;
    o.occluders.top = plane;
    o.occluders.per_area = rho;
    ref_double::SparkleParams P = flake_sim_params(c);
    ref_double::FlakeSimSetup S = field_setup(c, o, 31);
    double mean_area = diameter_mean_of(c, [](double d) { return M_PI * d * d / 4; });
    double one = std::exp(-rho * mean_area);
    const double separations_um[] = {0, 4, 8, 15, 25, 40};
    std::vector<SpkOccluder> occ(SPK_SIM_MAX_OCCLUDERS);
    int field_index = 0;
    for (double s_um : separations_um) {
        double s = s_um * 1e-3, delta = s / h;
        double w[6] = {-delta / 2, 0, 1, delta / 2, 0, 1};
        for (int k = 0; k < 2; ++k) {
            double len = std::sqrt(w[3 * k] * w[3 * k] + 1);
            for (int i = 0; i < 3; ++i) w[3 * k + i] /= len;
        }
        double both = std::exp(-rho * diameter_mean_of(c, [&](double d) {
            double a = d / 2;
            return 2 * M_PI * a * a - lens(a, s);
        }));
        double centre[3] = {0, 0, -(plane + h)};
        unsigned clear[2] = {0, 0}, clear_both = 0;
        int truncated = 0;
        for (unsigned f = 0; f < kFields; ++f) {
            int count = ref_double::spk_occluder_field(&P, &S, f, unsigned(field_index), 0, centre, 0.0, plane + h, w,
                                                       3, occ.data(), 0, &truncated);
            bool ok[2];
            for (int k = 0; k < 2; ++k) {
                double T[3] = {1, 1, 1};
                ref_double::spk_ray_transmittance(&P, occ.data(), count, k, centre, w + 3 * k, 0.0, T);
                ok[k] = T[1] > 0;
                clear[k] += ok[k];
            }
            clear_both += ok[0] && ok[1];
        }
        ++field_index;
        EXPECT_EQ(truncated, 0);
        double p_both = double(clear_both) / kFields;
        std::printf("s = %4.0f µm: P(ray clear) %.5f, %.5f vs %.5f; P(both clear) %.5f vs %.5f (%+.2f se)\n", s_um,
                    double(clear[0]) / kFields, double(clear[1]) / kFields, one, p_both, both,
                    (p_both - both) / binomial_se(both, kFields));
        for (int k = 0; k < 2; ++k)
            EXPECT_NEAR(double(clear[k]) / kFields, one, 4 * binomial_se(one, kFields)) << "s = " << s_um << " µm";
        EXPECT_NEAR(p_both, both, 4 * binomial_se(both, kFields)) << "s = " << s_um << " µm";
    }
    std::printf("%.2f s\n", elapsed_s(t0));
}

// b. The independent limit, from a point (a candidate of radius 0, one disc point) at depth z,
// through spk_candidate_transmittance in SPK_SIM_INDEPENDENT: E[T_l T_v] = E[T_l] E[T_v],
// E[T] = exp(−Λ) for opaque occluders, Λ the mean number of occluders a ray meets.
// Λ for a ray w from depth z to the surface: the centres o of discs (radius b, normal n) that the
// segment meets are o = q − u, q = p + t w on the segment, u in the disc: a volume
// ∫dt ∫dA |n·w| = (z/w_z)|n·w| S, and averaged over the normal's azimuth φ,
// E_φ|n·w| = E_φ(w_z cos β + |w_xy| sin β cos φ) = w_z cos β as long as n·w keeps its sign, i.e.
// β + θ' < 90° (for rays within ~45° of the normal and the tilt law's β ≲ 45°; its mass beyond
// 90° − θ' is checked negligible below): Λ = zD<S>E[cos β], the model's §4 with <S>_proj =
// <S>E[cos β]. Exact, but for one edge: centres lie inside the resin (depth >= 0) while the part
// of a tilted disc below its centre reaches depth −u_z; the centres lost above the surface are
// those with hit depth < −u_z, a volume (|n·w|/w_z)∫_disc (−u_z)₊ dA = cos β · (2/3) b³ sin β (for
// z >= b_max; and a slab reaching far below the point so that none is lost at the bottom):
//   Λ = D[<S> E[cos β] z − (2/3) E[b³] E[sin β cos β]].
// Horizontal occluders: Λ = zD<S> exactly (each plane crossed once), for any direction; lossless
// interference occluders crossed at |n·w| = cos θ' transmit (1 − R) each: E[(1 − R)^K] = exp(−ΛR).
namespace {

struct PointStats {
    double mean[3], se[3];
    long truncated;
};

PointStats point_transmittance(const BakeConfig& c, const FlakeSimOptions& o, double depth, const double w[6],
                               unsigned seed) {
    ref_double::SparkleParams P = flake_sim_params(c);
    ref_double::FlakeSimSetup S = field_setup(c, o, seed);
    double centre[3] = {0, 0, -depth}, m[3] = {0, 0, 1};
    double sum[3] = {0, 0, 0}, sum2[3] = {0, 0, 0};
    int truncated = 0;
    for (unsigned f = 0; f < kFields; ++f) {
        double T[3];
        ref_double::spk_candidate_transmittance(&P, &S, f, 0, centre, m, 0.0, w, T, &truncated);
        for (int ch = 0; ch < 3; ++ch) sum[ch] += T[ch], sum2[ch] += T[ch] * T[ch];
    }
    PointStats r;
    for (int ch = 0; ch < 3; ++ch) {
        r.mean[ch] = sum[ch] / kFields;
        r.se[ch] = std::sqrt(std::max(sum2[ch] / kFields - r.mean[ch] * r.mean[ch], 0.0) / kFields);
    }
    r.truncated = truncated;
    return r;
}

FlakeSimOptions independent_options(int points = 1) {
    FlakeSimOptions o;
    o.occlusion = Occlusion::Independent;
    o.disc_points = points;
    return o;
}

}  // namespace

TEST(Occluders, IndependentLimitHorizontalMetal) {
    auto t0 = std::chrono::steady_clock::now();
    BakeConfig c;
    FlakeSimOptions o = independent_options();
    o.occluders.tilt_spread = 0.0;
    double w[6];
    internal_direction(c.resin_index, 30, 0, w);
    internal_direction(c.resin_index, 60, 180, w + 3);
    double D = c.flake_density / (c.layer_thickness * 1e-3);
    double mean_area = diameter_mean_of(c, [](double d) { return M_PI * d * d / 4; });
    for (double z_um : {2.5, 5.0}) {
        double z = z_um * 1e-3;
        PointStats r = point_transmittance(c, o, z, w, 41);
        double expected = std::exp(-2 * z * D * mean_area);
        std::printf("z = %.1f µm: E[T_l T_v] %.5f ± %.5f vs exp(-2zD<S>) %.5f (%+.2f se)\n", z_um, r.mean[1], r.se[1],
                    expected, (r.mean[1] - expected) / r.se[1]);
        EXPECT_NEAR(r.mean[1], expected, 4 * binomial_se(expected, kFields));
        EXPECT_EQ(r.truncated, 0);
    }
    std::printf("%.2f s\n", elapsed_s(t0));
}

TEST(Occluders, IndependentLimitTiltedMetal) {
    auto t0 = std::chrono::steady_clock::now();
    BakeConfig c;
    // The paint's tilt law, at an eighth of its density so that E[T] stays near 0.4, in a slab
    // reaching 1 mm down (no centre is missing below the point); z = 20 µm >= b_max = 16.5 µm.
    double D = c.flake_density / (c.layer_thickness * 1e-3) / 8;
    FlakeSimOptions o = independent_options();
    o.occluders.top = 0.0;
    o.occluders.bottom = 1.0;
    o.occluders.per_area = D * 1.0;
    double w[6];
    internal_direction(c.resin_index, 45, 0, w);
    internal_direction(c.resin_index, 45, 180, w + 3);
    double theta_i = std::acos(w[2]);
    double flip_mass = tilt_mean_of(c.tilt_spread, [&](double b) { return b > M_PI / 2 - theta_i ? 1.0 : 0.0; });
    ASSERT_LT(flip_mass, 1e-4) << "n·w changes sign for part of the tilt law: E_φ|n·w| != w_z cos β";
    double cos_b = tilt_mean_of(c.tilt_spread, [](double b) { return std::cos(b); });
    double sin_cos_b = tilt_mean_of(c.tilt_spread, [](double b) { return std::sin(b) * std::cos(b); });
    double mean_area = diameter_mean_of(c, [](double d) { return M_PI * d * d / 4; });
    double mean_b3 = diameter_mean_of(c, [](double d) { return d * d * d / 8; });
    const double z = 0.020;
    double bulk = D * mean_area * cos_b * z, edge = D * (2.0 / 3) * mean_b3 * sin_cos_b;
    double expected = std::exp(-2 * (bulk - edge)), without_edge = std::exp(-2 * bulk);
    PointStats r = point_transmittance(c, o, z, w, 42);
    std::printf("E[cos b] %.5f, E[sin b cos b] %.5f, tilt mass beyond %.1f deg %.2e; Lambda per ray %.5f - edge %.5f\n"
                "E[T_l T_v] %.5f ± %.5f vs %.5f (%+.2f se); without the edge term %.5f (%+.2f se)\n",
                cos_b, sin_cos_b, 90 - theta_i * 180 / M_PI, flip_mass, bulk, edge, r.mean[1], r.se[1], expected,
                (r.mean[1] - expected) / r.se[1], without_edge, (r.mean[1] - without_edge) / r.se[1]);
    EXPECT_NEAR(r.mean[1], expected, 4 * binomial_se(expected, kFields));
    EXPECT_EQ(r.truncated, 0);
    // Centres also in [−b_max, 0), above the surface, at the same density: every centre whose disc
    // can reach into the resin is there, nothing is lost, Λ = D<S>E[cos β]z exactly.
    double b_max = (c.diameter_mean + 6 * c.diameter_spread) * 0.5e-3;
    o.occluders.top = -b_max;
    o.occluders.per_area = D * (1.0 + b_max);
    PointStats u = point_transmittance(c, o, z, w, 44);
    std::printf("centres from -b_max: E[T_l T_v] %.5f ± %.5f vs exp(-2zD<S>E[cos b]) %.5f (%+.2f se)\n", u.mean[1],
                u.se[1], without_edge, (u.mean[1] - without_edge) / u.se[1]);
    EXPECT_NEAR(u.mean[1], without_edge, 4 * binomial_se(without_edge, kFields));
    EXPECT_EQ(u.truncated, 0);
    std::printf("%.2f s\n", elapsed_s(t0));
}

TEST(Occluders, IndependentLimitHorizontalInterference) {
    auto t0 = std::chrono::steady_clock::now();
    BakeConfig c = example("pearl-interference.toml");
    ASSERT_EQ(c.flake_kind, "interference");
    FlakeSimOptions o = independent_options();
    o.occluders.tilt_spread = 0.0;
    double w[6];
    internal_direction(c.resin_index, 30, 0, w);
    internal_direction(c.resin_index, 60, 180, w + 3);
    ref_double::SparkleParams P = flake_sim_params(c);
    double D = c.flake_density / (c.layer_thickness * 1e-3);
    double mean_area = diameter_mean_of(c, [](double d) { return M_PI * d * d / 4; });
    const double z = 0.015;
    PointStats r = point_transmittance(c, o, z, w, 43);
    for (int ch = 0; ch < 3; ++ch) {
        double R = ref_double::spk_film_reflectance(w[2], P.resin_index, P.film_index, P.film_thickness_nm,
                                                    P.wavelength_nm[ch]) +
                   ref_double::spk_film_reflectance(w[5], P.resin_index, P.film_index, P.film_thickness_nm,
                                                    P.wavelength_nm[ch]);
        double expected = std::exp(-z * D * mean_area * R);
        std::printf("channel %d: E[T_l T_v] %.5f ± %.5f vs exp(-zD<S>(r_l + r_v)) %.5f (%+.2f se)\n", ch, r.mean[ch],
                    r.se[ch], expected, (r.mean[ch] - expected) / r.se[ch]);
        EXPECT_NEAR(r.mean[ch], expected, 4 * r.se[ch]);
    }
    EXPECT_EQ(r.truncated, 0);
    std::printf("%.2f s\n", elapsed_s(t0));
}

namespace {

BakeConfig grid(BakeConfig c) {  // the grid of tests/test_ground_truth.cpp
    c.theta_h_res = 32;
    c.theta_d_res = 8;
    c.phi_d_res = 4;
    c.levels = 8;
    return c;
}

using test::RatioEstimate;

std::vector<double> green(const FlakeSimulation& s) {
    std::vector<double> g(s.luminance.size());
    for (size_t t = 0; t < g.size(); ++t) g[t] = s.luminance[t][1];
    return g;
}

// Σx/Σy of the green luminance over texels of two runs on the same flakes.
RatioEstimate paired_ratio(const FlakeSimulation& x, const FlakeSimulation& y) {
    return test::ratio_of_sums(green(x), green(y));
}

struct Mean {
    double value, se;
};
Mean mean_green(const FlakeSimulation& s) {
    double sum = 0, sum2 = 0;
    size_t n = s.luminance.size();
    for (const auto& L : s.luminance) sum += L[1], sum2 += L[1] * L[1];
    double m = sum / n;
    return {m, std::sqrt(std::max(sum2 / n - m * m, 0.0) / n)};
}

double zero_fraction(const std::vector<int>& counts) {
    size_t zero = 0;
    for (int k : counts) zero += k == 0;
    return double(zero) / counts.size();
}

struct Direction {
    const char* name;
    double theta_l, theta_v;  // degrees, specular plane (φ = π)
};

}  // namespace

// b (whole simulation). With horizontal occluders each ray's transmittance from depth z is
// exp(−zD<S>ε) whatever its direction, and at the specular peak the candidates are horizontal to
// within the cone (0.3°), so their points lie at their centre's depth to 0.04 µm: in the
// independent limit the mean flux is the analytic mode's e^{−zκ} exactly. Same flakes in both runs.
TEST(Occluders, IndependentLimitOfTheSimulationIsTheAnalyticReading) {
    auto t0 = std::chrono::steady_clock::now();
    double l[3] = {std::sqrt(0.5), 0, std::sqrt(0.5)}, v[3] = {-std::sqrt(0.5), 0, std::sqrt(0.5)};
    for (const char* name : {"default", "pearl-interference.toml"}) {
        BakeConfig c = std::string(name) == "default" ? BakeConfig{} : example(name);
        FlakeSimOptions analytic, independent = independent_options(64);
        analytic.occlusion = Occlusion::Analytic;
        independent.occluders.tilt_spread = 0.0;
        const unsigned texels = 20000;
        FlakeSimulation a = simulate_flakes(c, l, v, 4, texels, 51, analytic);
        FlakeSimulation b = simulate_flakes(c, l, v, 4, texels, 51, independent);
        RatioEstimate q = paired_ratio(b, a);
        std::printf("%s: independent horizontal / analytic %.5f ± %.5f (%+.2f se), %ld truncated\n", name, q.value,
                    q.se, (q.value - 1) / q.se, b.truncated);
        EXPECT_NEAR(q.value, 1.0, 4 * q.se) << name;
        EXPECT_EQ(b.truncated, 0);
    }
    std::printf("%.2f s\n", elapsed_s(t0));
}

// d. Shared against independent occluders at the specular peak θ_l = θ_v = 45°, level 3, and the
// measured ratios to the LUT (printed; the LUT still reads §4 as independent exponentials), for
// off the peak and at grazing angles too, and for the default paint with the occluders' centres
// reaching above the surface (top = −b_max: the surface's edge effect removed; what the
// independent limit then gains is only the tilted occluders' smaller footprint, 1/E[cos β]).
// 40000 texels per run (N ≈ 0.26 at the peak: about 10000 sparkles).
TEST(Occluders, SharedOccludersGiveMoreLightThanIndependentAtThePeak) {
    auto t0 = std::chrono::steady_clock::now();
    const Direction directions[] = {{"peak 45/45", 45, 45}, {"off-peak 30/60", 30, 60}, {"grazing 80/80", 80, 80}};
    const int level = 3;
    const unsigned texels = 40000;
    for (const char* name : {"default", "silver-coarse-sparkly.toml", "pearl-interference.toml"}) {
        bool paint_default = std::string(name) == "default";
        BakeConfig c = grid(paint_default ? BakeConfig{} : example(name));
        LutSampler sampler(bake(c));
        double H = c.layer_thickness * 1e-3, b_max = (c.diameter_mean + 6 * c.diameter_spread) * 0.5e-3;
        for (const Direction& d : directions) {
            bool peak = d.theta_l == 45 && d.theta_v == 45;
            double tl = d.theta_l * M_PI / 180, tv = d.theta_v * M_PI / 180;
            double l[3] = {std::sin(tl), 0, std::cos(tl)}, v[3] = {-std::sin(tv), 0, std::cos(tv)};
            TexelStats lut = sampler.lookup(l, v, level);
            FlakeSimOptions analytic, shared, independent;
            analytic.occlusion = Occlusion::Analytic;
            independent.occlusion = Occlusion::Independent;
            FlakeSimulation a = simulate_flakes(c, l, v, level, texels, 61, analytic);
            FlakeSimulation s = simulate_flakes(c, l, v, level, texels, 61, shared);
            FlakeSimulation i = simulate_flakes(c, l, v, level, texels, 61, independent);
            EXPECT_EQ(s.truncated + i.truncated, 0);
            Mean ma = mean_green(a), ms = mean_green(s), mi = mean_green(i);
            RatioEstimate si = paired_ratio(s, i), sa = paired_ratio(s, a), ia = paired_ratio(i, a);
            double sparkles = 0, visible = 0, transmitted = 0, analytic_transmitted = 0;
            for (unsigned t = 0; t < texels; ++t) {
                sparkles += s.sparkles[t];
                visible += s.visible[t];
                transmitted += s.transmitted[t];
                analytic_transmitted += a.transmitted[t];
            }
            std::printf("%s, %s, level %d: N_LUT %.4f, sparkles/texel %.4f\n"
                        "  <L>/E: LUT %.5f; analytic %.5f ± %.5f, independent %.5f ± %.5f, shared %.5f ± %.5f\n"
                        "  shared/LUT %.4f ± %.4f; independent/LUT %.4f ± %.4f; analytic/LUT %.4f ± %.4f\n"
                        "  same flakes: shared/analytic %.4f ± %.4f, independent/analytic %.4f ± %.4f, "
                        "shared/independent %.4f ± %.4f\n"
                        "  mean visible fraction per sparkle: shared %.4f, analytic e^-zk %.4f\n"
                        "  visible sparkles %.4f of the aligned ones, fully hidden %.4f; P0: LUT %.4f, "
                        "analytic %.4f, shared (no visible sparkle) %.4f\n",
                        name, d.name, level, lut.count, sparkles / texels, lut.mean[1], ma.value, ma.se, mi.value,
                        mi.se, ms.value, ms.se, ms.value / lut.mean[1], ms.se / lut.mean[1], mi.value / lut.mean[1],
                        mi.se / lut.mean[1], ma.value / lut.mean[1], ma.se / lut.mean[1], sa.value, sa.se, ia.value,
                        ia.se, si.value, si.se, transmitted / sparkles, analytic_transmitted / sparkles,
                        visible / sparkles, 1 - visible / sparkles, lut.p0, zero_fraction(a.sparkles),
                        zero_fraction(s.visible));
            if (paint_default && peak) {
                EXPECT_GT(si.value - 1, 4 * si.se);
                FlakeSimOptions s2 = shared, i2 = independent;
                for (FlakeSimOptions* o : {&s2, &i2}) {
                    o->occluders.top = -b_max;
                    o->occluders.bottom = H;
                    o->occluders.per_area = c.flake_density / H * (H + b_max);
                }
                FlakeSimulation su = simulate_flakes(c, l, v, level, texels, 61, s2);
                FlakeSimulation iu = simulate_flakes(c, l, v, level, texels, 61, i2);
                RatioEstimate sua = paired_ratio(su, a), iua = paired_ratio(iu, a), sui = paired_ratio(su, iu);
                double vis = 0;
                for (unsigned t = 0; t < texels; ++t) vis += su.visible[t];
                std::printf("  centres from -b_max (no surface edge): shared/analytic %.4f ± %.4f, "
                            "independent/analytic %.4f ± %.4f, shared/independent %.4f ± %.4f; fully hidden %.4f, "
                            "P0 %.4f\n",
                            sua.value, sua.se, iua.value, iua.se, sui.value, sui.se, 1 - vis / sparkles,
                            zero_fraction(su.visible));
                EXPECT_GT(sui.value - 1, 4 * sui.se);
                // "Visible" is flux > 0 at the disc's points: a flake showing only a sliver narrower
                // than the points' spacing counts as hidden, so the hidden fraction at 64 points is
                // an upper bound that falls with more points; the mean is unbiased at any number.
                for (int points : {1024}) {
                    FlakeSimOptions fine = shared;
                    fine.disc_points = points;
                    FlakeSimulation sf = simulate_flakes(c, l, v, level, texels, 61, fine);
                    double vf = 0;
                    for (unsigned t = 0; t < texels; ++t) vf += sf.visible[t];
                    RatioEstimate q = paired_ratio(sf, s);
                    std::printf("  shared, %d points per flake: fully hidden %.4f, P0 %.4f; <L> / (64 points) %.4f ± "
                                "%.4f\n",
                                points, 1 - vf / sparkles, zero_fraction(sf.visible), q.value, q.se);
                }
            }
        }
    }
    std::printf("%.2f s\n", elapsed_s(t0));
}
