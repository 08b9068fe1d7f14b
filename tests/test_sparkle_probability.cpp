// SPDX-License-Identifier: Apache-2.0
// Independent Monte-Carlo check of the sparkle probability of docs/model.md §3,
//
//     Pr = p(h') · A · cos θ_l / (4 n² · cos α · cos θ_l'),
//
// against explicit flake normals traced with exact reflection and refraction against a finite
// source disk.  It shows that the constant is 4 (the slides' OCR reads 8).
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <iostream>
#include <sstream>
#include <string>

#include "sparkle/bake_setup.hpp"
#include "sparkle/baker.hpp"
#include "sparkle/consumer.hpp"
#include "sparkle/model.hpp"
#include "sparkle/paint_laws.hpp"
#include "test_support.hpp"

namespace {

using Vec3 = std::array<double, 3>;

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
constexpr uint64_t kSeed = 0x5eed5a1e2024ULL;

double dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

Vec3 cross(const Vec3& a, const Vec3& b) {
    return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}

Vec3 normalised(const Vec3& a) {
    double len = std::sqrt(dot(a, a));
    return {a[0] / len, a[1] / len, a[2] / len};
}

// Angle between two unit vectors, accurate at small angles (atan2 of |a×b| and a·b).
double angle_between(const Vec3& a, const Vec3& b) {
    Vec3 c = cross(a, b);
    return std::atan2(std::sqrt(dot(c, c)), dot(a, b));
}

// Air unit vector at polar angle theta and azimuth phi (degrees), paint normal +z.
Vec3 air_direction(double theta_deg, double phi_deg) {
    double t = theta_deg * kDeg, p = phi_deg * kDeg;
    return {std::sin(t) * std::cos(p), std::sin(t) * std::sin(p), std::cos(t)};
}

// Exact Snell refraction of an upward air direction into the resin (azimuth kept, sin θ' = sin θ/n).
Vec3 refract_into_resin(const Vec3& a, double n) {
    double tx = a[0] / n, ty = a[1] / n;
    return {tx, ty, std::sqrt(1.0 - (tx * tx + ty * ty))};
}

// Exact Snell refraction of an upward internal direction out into air; false on total internal
// reflection (n sin θ' > 1).
bool refract_out_of_resin(const Vec3& d, double n, Vec3* air) {
    double tx = d[0] * n, ty = d[1] * n;
    double s2 = tx * tx + ty * ty;
    if (s2 >= 1.0) return false;
    *air = {tx, ty, std::sqrt(1.0 - s2)};
    return true;
}

// Mirror reflection of the direction d about the unit normal m: r = 2(d·m)m − d.
Vec3 reflect_about(const Vec3& d, const Vec3& m) {
    double k = 2.0 * dot(d, m);
    return {k * m[0] - d[0], k * m[1] - d[1], k * m[2] - d[2]};
}

// Inclination of a normal: β = angle to +z.
double inclination(const Vec3& m) { return std::atan2(std::hypot(m[0], m[1]), m[2]); }

// Orientation law per steradian, p(m) = exp(−β²/2σ²)/Z (docs/model.md §2).
double tilt_density(double beta, double sigma, double z_norm) {
    return std::exp(-beta * beta / (2.0 * sigma * sigma)) / z_norm;
}

// An orthonormal frame (t, b, w) with w given.
void frame_around(const Vec3& w, Vec3* t, Vec3* b) {
    Vec3 helper = std::fabs(w[2]) < 0.9 ? Vec3{0, 0, 1} : Vec3{1, 0, 0};
    *t = normalised(cross(helper, w));
    *b = cross(w, *t);
}

// A unit vector uniform by solid angle in the cone of half-angle c around w, from two uniforms.
// 1 − cos γ = u1 (1 − cos c), with 1 − cos c = 2 sin²(c/2) to keep precision for tiny cones.
Vec3 sample_cone(const Vec3& w, const Vec3& t, const Vec3& b, double one_minus_cos_c, double u1, double u2) {
    double omc = u1 * one_minus_cos_c;
    double cos_g = 1.0 - omc, sin_g = std::sqrt(omc * (2.0 - omc));
    double ca = std::cos(2 * kPi * u2), sa = std::sin(2 * kPi * u2);
    Vec3 m;
    for (int i = 0; i < 3; ++i) m[i] = cos_g * w[i] + sin_g * (ca * t[i] + sa * b[i]);
    return m;
}

struct Case {
    std::string name;
    double theta_l_deg, phi_l_deg, theta_v_deg, phi_v_deg;  // air directions to source and eye
    double n;                                               // resin index
    double sigma_deg;                                       // tilt spread
    double source_diameter_deg;                             // angular diameter δ of the source disk
};

struct MonteCarloResult {
    double pr = 0, standard_error = 0;
    long hits = 0;
    double max_hit_angle = 0;  // largest angle between a hitting normal and h'
    double cone_half_angle = 0;
};

// Does a flake with unit normal m reflect some point of the source disk into the eye?  The eye ray
// is traced backwards (reciprocity): v refracted into the resin, mirrored about m, refracted out.
bool flake_hits_source(const Vec3& v_internal, const Vec3& m, double n, const Vec3& l, double source_radius) {
    Vec3 r = reflect_about(v_internal, m);
    if (r[2] <= 0.0) return false;  // reflected down into the paint
    Vec3 air;
    if (!refract_out_of_resin(r, n, &air)) return false;  // total internal reflection
    return angle_between(air, l) < source_radius;
}

// Why this check is independent of the model's approximations: the model (§3) assumes a source
// small enough that p is constant over the fortunate normals, and maps the source's solid angle to
// normals with two linearised Jacobians (refraction A' = A cos θ_l /(n² cos θ_l'), half vector
// dω_m = dω_l'/(4 cos α)).  Here no Jacobian is used: normals m are drawn uniformly by solid angle
// in a cone around h' that is several times wider than the fortunate set, each is weighted by the
// exact p(m), and whether it is fortunate is decided by exact Snell refraction and mirror
// reflection against the finite disk (angle to l < δ/2).  h' only centres the cone (any centre
// containing the fortunate set gives the same expectation), and its width is a generous estimate.
//
// Pr_MC = Ω_cone · mean(p(m) · hit(m)), with its standard error from the sample variance.
MonteCarloResult monte_carlo_probability(const Case& c, uint64_t stream, uint32_t samples) {
    const Vec3 l = air_direction(c.theta_l_deg, c.phi_l_deg);
    const Vec3 v = air_direction(c.theta_v_deg, c.phi_v_deg);
    const double sigma = c.sigma_deg * kDeg;
    const double z_norm = sparkle::tilt_normalisation(sigma);
    const double source_radius = 0.5 * c.source_diameter_deg * kDeg;

    const Vec3 li = refract_into_resin(l, c.n), vi = refract_into_resin(v, c.n);
    const Vec3 h = normalised({li[0] + vi[0], li[1] + vi[1], li[2] + vi[2]});
    // The source's internal angular radius is at most δ/(2n); the half vector moves by at most
    // 1/(2 cos α) of that.  Take 3× that bound, so fortunate normals stay within about c/3.
    const double cos_alpha = dot(li, h);
    const double cone = 3.0 * source_radius / (2.0 * c.n * cos_alpha);
    const double one_minus_cos_c = 2.0 * std::sin(0.5 * cone) * std::sin(0.5 * cone);
    const double omega_cone = 2.0 * kPi * one_minus_cos_c;
    Vec3 t, b;
    frame_around(h, &t, &b);

    sparkle::test::CounterRng rng(kSeed);
    MonteCarloResult res;
    res.cone_half_angle = cone;
    double sum = 0, sum2 = 0;
    for (uint32_t i = 0; i < samples; ++i) {
        Vec3 m = sample_cone(h, t, b, one_minus_cos_c, rng.uniform(stream, i, 0), rng.uniform(stream, i, 1));
        if (!flake_hits_source(vi, m, c.n, l, source_radius)) continue;
        double x = omega_cone * tilt_density(inclination(m), sigma, z_norm);
        sum += x;
        sum2 += x * x;
        ++res.hits;
        res.max_hit_angle = std::max(res.max_hit_angle, angle_between(m, h));
    }
    double mean = sum / samples;
    double var = std::max(sum2 / samples - mean * mean, 0.0);
    res.pr = mean;
    res.standard_error = std::sqrt(var / (samples - 1.0));
    return res;
}

// Pr of §3 from the double reference geometry, with the constant as a parameter (4 in the model).
double formula_probability(const Case& c, double constant) {
    const Vec3 l = air_direction(c.theta_l_deg, c.phi_l_deg);
    const Vec3 v = air_direction(c.theta_v_deg, c.phi_v_deg);
    auto g = sparkle::ref_double::spk_geometry(c.n, l[0], l[1], l[2], v[0], v[1], v[2]);
    EXPECT_EQ(g.valid, 1);
    const double sigma = c.sigma_deg * kDeg;
    const double p = tilt_density(g.beta, sigma, sparkle::tilt_normalisation(sigma));
    const double A = sparkle::source_solid_angle(c.source_diameter_deg);
    return p * A * g.cos_l / (constant * c.n * c.n * g.cos_alpha * g.cos_li);
}

// 2·10⁶ cone samples per case (≈ 10 % of them hit, so the relative standard error is ≈ 0.2–0.3 %);
// the tolerance on Pr_MC / Pr_formula is max(4 standard errors, 1 %).
constexpr uint32_t kSamples = 2000000;

double tolerance_of(const MonteCarloResult& mc) { return std::max(4.0 * mc.standard_error / mc.pr, 0.01); }

void check_case(const Case& c, uint64_t stream) {
    MonteCarloResult mc = monte_carlo_probability(c, stream, kSamples);
    double pr4 = formula_probability(c, 4.0);
    ASSERT_GT(mc.hits, 1000) << c.name;
    // The cone really contains every fortunate normal (none near its edge).
    EXPECT_LT(mc.max_hit_angle, 0.8 * mc.cone_half_angle) << c.name;

    double ratio = mc.pr / pr4, tol = tolerance_of(mc);
    double implied_constant = 4.0 * pr4 / mc.pr;
    std::ostringstream msg;
    msg << c.name << ": Pr_MC = " << mc.pr << " ± " << mc.standard_error << " (" << mc.hits << " hits of " << kSamples
        << "), Pr_formula = " << pr4 << ", ratio = " << ratio << ", tolerance = " << tol
        << ", implied constant = " << implied_constant
        << ", max hit angle / cone = " << mc.max_hit_angle / mc.cone_half_angle;
    std::cout << msg.str() << std::endl;
    ::testing::Test::RecordProperty("ratio", std::to_string(ratio));
    ::testing::Test::RecordProperty("implied_constant", std::to_string(implied_constant));
    EXPECT_LT(std::fabs(ratio - 1.0), tol) << msg.str();
}

const Case kSpecular45{"specular 45/45, n 1.5, sun", 45, 0, 45, 180, 1.5, 12, 0.533};
const Case kOffSpecular{"off-specular 30/60, dphi 150", 30, 0, 60, 150, 1.5, 12, 0.533};
const Case kNearNormalView{"near-normal view 20/1, dphi 180", 20, 0, 1, 180, 1.5, 12, 0.533};
const Case kLargeSource{"n 1.6, 2 deg source, 50/35, dphi 170", 50, 0, 35, 170, 1.6, 12, 2.0};

}  // namespace

TEST(SparkleProbability, SpecularPlane45MatchesFormulaAndWorkedNumber) {
    check_case(kSpecular45, 1);
    // docs/model.md §9: Pr ≈ 2.5·10⁻⁵ for this configuration.
    EXPECT_NEAR(formula_probability(kSpecular45, 4.0), 2.5e-5, 0.05 * 2.5e-5);
}

TEST(SparkleProbability, OffSpecularTiltedFlakesMatchFormula) {
    const Vec3 l = air_direction(kOffSpecular.theta_l_deg, kOffSpecular.phi_l_deg);
    const Vec3 v = air_direction(kOffSpecular.theta_v_deg, kOffSpecular.phi_v_deg);
    auto g = sparkle::ref_double::spk_geometry(kOffSpecular.n, l[0], l[1], l[2], v[0], v[1], v[2]);
    ASSERT_GT(g.beta, 5 * kDeg);  // the fortunate flake is clearly tilted: p(h') ≠ p(0)
    check_case(kOffSpecular, 2);
}

TEST(SparkleProbability, NearNormalViewMatchesFormula) { check_case(kNearNormalView, 3); }

TEST(SparkleProbability, HigherIndexAndLargerSourceMatchFormula) { check_case(kLargeSource, 4); }

// The slides' OCR constant 8 halves Pr; the same Monte-Carlo estimate must reject it clearly,
// which shows the comparison above can fail.
TEST(SparkleProbability, ConstantEightIsRejected) {
    for (const Case* c : {&kSpecular45, &kOffSpecular}) {
        MonteCarloResult mc = monte_carlo_probability(*c, 10 + (c == &kOffSpecular), kSamples);
        double ratio8 = mc.pr / formula_probability(*c, 8.0);
        std::cout << c->name << ": Pr_MC / Pr_formula(8) = " << ratio8 << std::endl;
        EXPECT_GT(std::fabs(ratio8 - 1.0), 20 * tolerance_of(mc)) << c->name;
        EXPECT_NEAR(ratio8, 2.0, 0.05) << c->name;
    }
}

// The per-texel choice of the source treatment: where a bake's `source` channel says the
// small-source formula served, its N is within 2·kSourceErrorMax of the disk integrated finely
// (48 rings × 104 azimuths: the reference) — the estimate is a second-order one, so twice its
// bound; where it says the disk, N is the disk's (float kernel: 3e-4). Sources of 2°, 5°, 6.5° (the
// last where the estimate is trusted, ρ = 0.27σ) and 30° with tilt spreads of 12° and 5°, texels
// with N > 1e-9 of the peak's.
TEST(SourceChoice, SmallSourceServesOnlyWhereItMeetsItsBound) {
    using namespace sparkle;
    for (auto [diameter, sigma] :
         {std::pair{2.0, 12.0}, std::pair{5.0, 12.0}, std::pair{6.5, 12.0}, std::pair{30.0, 5.0}}) {
        BakeConfig c = test::small_config();
        c.theta_h_res = 32;
        c.theta_d_res = 16;
        c.levels = 1;
        c.source_diameter = diameter;
        c.tilt_spread = sigma;
        Lut lut = bake(c);
        BakeSetup setup = prepare_bake(c);
        auto fine = setup.params_double;
        fine.source_rings = 48;
        fine.source_azimuths = 104;
        const LutSampler sampler(lut);
        double peak = 0;
        for (size_t t = 0; t < lut.texels_per_level(); ++t) peak = std::max(peak, double(lut.value(SPK_CH_N, t)));
        int small = 0, disk = 0;
        double worst_small = 0;
        for (size_t t = 0; t < lut.texels_per_level(); ++t) {
            int a = int(t);
            int i = a % c.theta_h_res, j = (a / c.theta_h_res) % c.theta_d_res, k = a / (c.theta_h_res * c.theta_d_res);
            double l[3], v[3], out[SPK_CH_QUANTILE], depth[3];
            // The physical N at the texel centre's air directions (none beyond the critical cone).
            const double n_lut = sampler.texel(0, k, j, i, l, v).count;
            if (l[2] <= 0 || v[2] <= 0) continue;
            ref_double::spk_texel_moments_extended(&fine, l, v, fine.base_footprint, out, depth);
            double n_disk = out[SPK_CH_N];
            if (n_disk < 1e-9 * peak) continue;
            double rel = std::fabs(n_lut / n_disk - 1);
            if (lut.value(SPK_CH_SOURCE, t) == 0) {
                ++small;
                worst_small = std::max(worst_small, rel);
                EXPECT_LE(rel, 2 * kSourceErrorMax) << diameter << "° source, texel " << t;
            } else {
                ++disk;
                auto coarse = setup.params_double;
                ref_double::spk_texel_moments_extended(&coarse, l, v, coarse.base_footprint, out, depth);
                EXPECT_NEAR(n_lut / out[SPK_CH_N], 1.0, 3e-4) << diameter << "° source, texel " << t;
            }
        }
        std::cout << diameter << "° source, σ = " << sigma << "°: small-source at " << small << " texels (worst "
                  << worst_small << " off the fine disk), disk at " << disk << "\n";
        if (diameter == 2.0) EXPECT_GT(small, 0);
        if (diameter == 30.0) EXPECT_EQ(small, 0);
    }
}

// sparkle::source_irradiance, the E the LUT is per (docs/lut-format.md §8 step 7), against a direct
// integral of cos θ_s over the disk's directions above the horizon (1000 rings of equal solid angle
// × 2000 azimuths, every direction tested against the horizon): disks of 0.27° to 30° radius,
// centres from the normal to 20° below the horizon.
TEST(SourceIrradiance, ClosedFormIsTheIntegralOverTheDisksPartAboveTheHorizon) {
    for (double radius_deg : {0.2665, 5.0, 15.0, 30.0}) {
        const double rho = radius_deg * M_PI / 180, versine = 1 - std::cos(rho);
        for (double theta_deg : {0.0, 30.0, 60.0, 74.0, 76.0, 80.0, 85.0, 89.9, 90.0, 91.0, 95.0, 104.0, 110.0}) {
            const double th = theta_deg * M_PI / 180;
            const double c[3] = {std::sin(th), 0, std::cos(th)}, t1[3] = {std::cos(th), 0, -std::sin(th)},
                         t2[3] = {0, 1, 0};
            const int rings = 1000, azimuths = 2000;
            const double d_omega = 2 * M_PI * versine / (rings * azimuths);
            double e = 0;
            for (int r = 0; r < rings; ++r) {
                double cr = 1 - versine * (r + 0.5) / rings, sr = std::sqrt(1 - cr * cr);
                for (int a = 0; a < azimuths; ++a) {
                    double psi = 2 * M_PI * (a + 0.5) / azimuths;
                    double z = cr * c[2] + sr * (std::cos(psi) * t1[2] + std::sin(psi) * t2[2]);
                    if (z > 0) e += z * d_omega;
                }
            }
            double closed = sparkle::source_irradiance(rho, std::cos(th));
            double whole = M_PI * std::sin(rho) * std::sin(rho) * std::max(std::cos(th), 0.0);
            EXPECT_NEAR(closed, e, 2e-4 * std::max(e, whole) + 1e-12)
                << "radius " << radius_deg << "°, centre " << theta_deg << "°";
        }
    }
}

// A disk the horizon cuts (docs/model.md §10, docs/lut-format.md §5): the bake's quadrature of the
// disk's part above the horizon against the same integrand over 12× the rings and azimuths, for
// sources of 20° (the overcast example), 30° and 5° (σ = 5°, where every texel integrates the disk),
// centres from where the horizon first touches the disk to on it, views at the mirror direction,
// across it and beside it. N, mean.G and var.G within 3·10⁻⁴, as for an uncut disk (measured:
// at most 1.1·10⁻⁵, 5.5·10⁻⁵ and 9.6·10⁻⁵; nodes that fell below the horizon had put up to
// 0.9 % (N, mean) and 2.2 % (var) into such texels, this test on the code before the change, and midpoints on the cut disk's arcs 0.35 %).
TEST(SourceQuadrature, TheDiskCutByTheHorizonIsIntegratedAccurately) {
    using namespace sparkle;
    for (auto [diameter, sigma] : {std::pair{20.0, 12.0}, std::pair{30.0, 12.0}, std::pair{5.0, 5.0}}) {
        BakeConfig c = test::small_config();
        c.source_diameter = diameter;
        c.tilt_spread = sigma;
        BakeSetup setup = prepare_bake(c);
        const auto coarse = setup.params_double;
        auto fine = coarse;
        fine.source_rings *= 12;
        fine.source_azimuths *= 12;
        const double rho = diameter * M_PI / 360;
        double worst[3] = {0, 0, 0};
        int points = 0;
        for (double above : {1.0, 0.8, 0.5, 0.2, 0.05, 0.0}) {  // the centre's elevation over ρ
            const double tl = M_PI / 2 - above * rho;
            const double l[3] = {std::sin(tl), 0, std::cos(tl)};
            for (auto [tv_deg, pv_deg] : {std::pair{75.0, 180.0}, std::pair{45.0, 180.0}, std::pair{80.0, 150.0},
                                          std::pair{30.0, 90.0}, std::pair{60.0, 0.0}}) {
                const double tv = tv_deg * M_PI / 180, pv = pv_deg * M_PI / 180;
                const double v[3] = {std::sin(tv) * std::cos(pv), std::sin(tv) * std::sin(pv), std::cos(tv)};
                double a[SPK_CH_QUANTILE], b[SPK_CH_QUANTILE], depth[3];
                ref_double::spk_texel_moments_extended(&coarse, l, v, coarse.base_footprint, a, depth);
                ref_double::spk_texel_moments_extended(&fine, l, v, fine.base_footprint, b, depth);
                if (!(b[SPK_CH_N] > 0)) continue;
                ++points;
                const int channels[3] = {SPK_CH_N, SPK_CH_MEAN + 1, SPK_CH_VAR + 1};
                for (int q = 0; q < 3; ++q) {
                    const double rel = std::fabs(a[channels[q]] / b[channels[q]] - 1);
                    worst[q] = std::max(worst[q], rel);
                    EXPECT_LE(rel, 3e-4) << diameter << "° source, centre " << above << "ρ above the horizon, view ("
                                         << tv_deg << "°, " << pv_deg << "°), channel " << channels[q];
                }
            }
        }
        std::cout << diameter << "° source, σ = " << sigma << "°, " << coarse.source_rings << " rings × "
                  << coarse.source_azimuths << " azimuths, " << points << " pairs: worst N " << worst[0] << ", mean.G "
                  << worst[1] << ", var.G " << worst[2] << " off the fine quadrature\n";
        EXPECT_GE(points, 25);
    }
}

// The quadrature's nodes (spk_disk_node) lie on the disk and above the horizon, and its irradiance
// Σ cos θ_s dω_s is the closed form of the visible cosine (itself checked against a brute-force
// integral above): disks of 0.27° to 90° radius, centres from the normal to the horizon, at the
// overcast example's 9 rings × 26 azimuths (within 10⁻³) and at 8× those (within 2·10⁻⁵).
TEST(SourceQuadrature, ItsNodesCoverTheDisksPartAboveTheHorizon) {
    using namespace sparkle;
    for (double radius_deg : {0.2665, 5.0, 10.0, 15.0, 30.0, 60.0, 90.0}) {
        const double rho = radius_deg * M_PI / 180, versine = 1 - std::cos(rho), s2 = std::sin(rho) * std::sin(rho);
        for (double theta_deg : {0.0, 30.0, 60.0, 74.0, 76.0, 80.0, 85.0, 89.0, 89.9, 90.0}) {
            const double th = theta_deg * M_PI / 180, l[3] = {std::sin(th) * 0.6, std::sin(th) * 0.8, std::cos(th)};
            double t1[3], t2[3];
            ref_double::spk_orthonormal_frame(l, t1, t2);
            for (int scale : {1, 8}) {
                const int rings = 9 * scale, azimuths = 26 * scale;
                double e = 0;
                int below = 0, outside = 0;
                for (int r = 0; r < ref_double::spk_disk_rings(l[2], versine, rings); ++r)
                    for (int a = 0; a < azimuths; ++a) {
                        double s[3];
                        const double w = ref_double::spk_disk_node(l, t1, t2, versine, rings, azimuths, r, a, s);
                        below += s[2] <= 0 && w > 0;  // a centre on the horizon: no inner rings
                        outside += s[0] * l[0] + s[1] * l[1] + s[2] * l[2] < std::cos(rho) - 1e-12 ||
                                   std::fabs(s[0] * s[0] + s[1] * s[1] + s[2] * s[2] - 1) > 1e-12;
                        if (s[2] > 0) e += s[2] * w;
                    }
                const double closed = M_PI * s2 * ref_double::spk_source_cosine(s2, std::cos(th));
                EXPECT_EQ(below, 0) << radius_deg << "°, centre " << theta_deg << "°";
                EXPECT_EQ(outside, 0) << radius_deg << "°, centre " << theta_deg << "°";
                EXPECT_NEAR(e / closed, 1.0, scale == 1 ? 1e-3 : 2e-5)
                    << "radius " << radius_deg << "°, centre " << theta_deg << "°, " << rings << " rings";
            }
        }
    }
}
