// SPDX-License-Identifier: Apache-2.0
// The shape of the sparkle sum X | K >= 1 (host/baker/src/shape_table.cpp) against a direct simulation
// with the continuous laws: K ~ Poisson(N), diameters from the truncated normal by rejection, depths
// uniform, Y = (d²/<d²>)(e^{−zκ}/<e^{−zκ}>) with the exact means. At each stored quantile q_i the
// simulated CDF must equal its level within 4 binomial standard errors plus 2e-4 (the lattice).
// Then the kernels' interpolation in (ln N, Hκ) and the Cornish–Fisher branch
// against the exact method between the table's rows.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "sparkle/bake_setup.hpp"
#include "sparkle/sum_methods.hpp"
#include "sparkle/visible_fraction.hpp"
#include "test_support.hpp"

using namespace sparkle;

namespace {

std::vector<double> levels_vector() { return std::vector<double>(quantile_levels().begin(), quantile_levels().end()); }

// Samples of X given K >= 1 (rejecting K = 0 draws), in units of the mean sparkle.
std::vector<double> simulate_sum(const DiameterLaw& law, double depth, double count, int samples, uint64_t seed) {
    test::CounterRng rng(seed);
    double mean_d2 = law.raw_moment(2);
    double mean_g = ref_double::spk_depth_mean(depth);
    std::vector<double> out;
    out.reserve(samples);
    uint32_t draw = 0;
    while (int(out.size()) < samples) {
        uint32_t k_index = 0;
        int k = rng.poisson(count, 0, draw, k_index++);
        if (k == 0) {
            ++draw;
            continue;
        }
        double x = 0;
        for (int s = 0; s < k; ++s) {
            double d;
            do {
                d = law.mean() + law.spread() * rng.normal(1 + s, draw, k_index);
                k_index += 2;
            } while (d <= 0);
            double z = rng.uniform(1 + s, draw, k_index++);
            x += d * d / mean_d2 * std::exp(-depth * z) / mean_g;
        }
        out.push_back(x);
        ++draw;
    }
    return out;
}

// The simulated CDF must reach the level within tolerance somewhere in [q − 1.5h, q + 1.5h]: a
// lattice of step h cannot place a quantile more finely (this matters where a deep layer piles up
// mass near zero: at Hκ = 20 a third of the sparkles are below 1e-3 mean sparkles).
void expect_quantiles_match(const std::vector<double>& q, double h, std::vector<double> sample, const char* what) {
    std::sort(sample.begin(), sample.end());
    auto cdf = [&](double x) {
        return double(std::upper_bound(sample.begin(), sample.end(), x) - sample.begin()) / sample.size();
    };
    const auto& levels = quantile_levels();
    for (int i = 0; i < kQuantileCount; ++i) {
        double tol = 4 * std::sqrt(levels[i] * (1 - levels[i]) / sample.size()) + 2e-4;
        EXPECT_GE(cdf(q[i] + 1.5 * h), levels[i] - tol) << what << ", quantile " << i << " = " << q[i];
        EXPECT_LE(cdf(q[i] - 1.5 * h), levels[i] + tol) << what << ", quantile " << i << " = " << q[i];
    }
}

}  // namespace

TEST(ShapeTable, ExactQuantilesMatchDirectSimulation) {
    struct Case {
        double d0, sd, depth, count;
        int samples;
    };
    // Diameters in any unit (only d²/<d²> matters); depths: the default opaque paint (Hκ ≈ 5.9),
    // a thin layer, a deep interference-like one.
    const Case cases[] = {{15, 3, 5.88, 1e-3, 100000}, {15, 3, 5.88, 0.05, 100000}, {15, 3, 5.88, 1.0, 100000},
                          {15, 3, 5.88, 3.0, 100000},  {15, 3, 5.88, 30, 40000},    {15, 3, 5.88, 300, 10000},
                          {20, 8, 0.01, 2.0, 100000},  {10, 1, 20.0, 0.5, 100000},  {15, 0, 1.0, 8.0, 60000}};
    uint64_t seed = 1;
    for (const Case& c : cases) {
        DiameterLaw law(c.d0, c.sd);
        SparkleLaw exact = sparkle_law(law);
        auto q = compound_poisson_quantiles(exact, c.depth, c.count, levels_vector());
        std::string what = "N = " + std::to_string(c.count) + ", Hκ = " + std::to_string(c.depth);
        double h = plan_lattice(exact, c.depth, c.count).step;
        expect_quantiles_match(q, h, simulate_sum(law, c.depth, c.count, c.samples, seed++), what.c_str());
    }
}

// One sparkle's exact law on the lattice (spk_sparkle_lattice, used by the FFT and by Panjer):
// masses sum to 1 and have mean 1 (E[Y] = 1 in mean sparkles), at optical depths from 0 to 30
// (either branch of the CDF) and steps from 0.005 (no sub-cells) to 0.3 (30 sub-cells), in double
// and in float. The split keeps the sub-cells' mean; what is left is the first sub-cell's mass
// placed at 0 instead of its own mean, ≤ h_s/2 · P(Y < h_s/2): 1.2e-4 at Hκ = 30, h_s = 0.005.
TEST(ShapeTable, SparkleLatticeHasUnitMassAndMean) {
    SparkleLaw law = sparkle_law(DiameterLaw(15, 3));  // the default paint's law
    SumMethodInputs inputs = sum_method_inputs(BakeConfig{}, nullptr, SumMethodOptions{});
    const ref_float::SumReferenceSetup& sf = inputs.setup_float;
    std::vector<float> table_float(law.integral.begin(), law.integral.end());
    for (double depth : {0.0, 0.3, 0.5, 5.88, 30.0})
        for (double h : {0.005, 0.02, 0.3}) {
            int cells = int(ref_double::spk_sparkle_max(&law.setup, depth) / h) + 2;
            std::vector<double> f(cells);
            std::vector<float> ff(cells);
            ref_double::spk_sparkle_lattice(&law.setup, law.integral.data(), h, depth, cells, f.data());
            ref_float::spk_sparkle_lattice(&sf, table_float.data(), float(h), float(depth), cells, ff.data());
            double mass = 0, mean = 0, mass_f = 0, mean_f = 0;
            for (int k = 0; k < cells; ++k) {
                ASSERT_GE(f[k], 0) << "Hκ = " << depth << ", cell " << k;
                mass += f[k], mean += f[k] * k * h;
                mass_f += ff[k], mean_f += double(ff[k]) * k * h;
            }
            EXPECT_NEAR(mass, 1.0, 1e-9) << "Hκ = " << depth << ", h = " << h;
            EXPECT_NEAR(mean, 1.0, 2e-4) << "Hκ = " << depth << ", h = " << h;
            EXPECT_NEAR(mass_f, 1.0, 1e-5) << "float, Hκ = " << depth << ", h = " << h;
            EXPECT_NEAR(mean_f, 1.0, 3e-4) << "float, Hκ = " << depth << ", h = " << h;
        }
}

// The error measure the tolerance bounds does not take NaN for a match.
TEST(ShapeTable, QuantileErrorOfNonFiniteValuesIsInfinite) {
    SparkleLaw law = sparkle_law(DiameterLaw(15, 3));
    auto exact = compound_poisson_quantiles(law, 5.88, 3.0, levels_vector());
    EXPECT_EQ(quantile_error(exact, exact, 3.0), 0.0);
    auto bad = exact;
    bad[7] = NAN;
    EXPECT_EQ(quantile_error(bad, exact, 3.0), INFINITY);
    EXPECT_EQ(quantile_error(std::vector<double>(kQuantileCount, NAN), exact, 3.0), INFINITY);
}

// The kernels never see the exact method: they interpolate the table between rows (ln N) and
// columns (Hκ), and use Cornish–Fisher above the table's last row, where it meets --tolerance
// (the Gaussian, which these N do not reach, is checked per texel in test_sum_methods). Every law against the exact quantiles, all 20 levels, as a
// fraction of the conditional spread (the distance between the 0.1 and 0.9 quantiles), for the
// default tolerance and two tighter ones (which get denser tables: shape_rows_per_octave).
TEST(ShapeTable, InterpolationAndApproximationsMeetTheTolerance) {
    for (const char* kind : {"interference", "metal"})
        for (double tolerance : {0.01, 0.002, 0.001}) {
            BakeConfig c;
            c.flake_kind = kind;
            c.tolerance = tolerance;
            c.occlusion = "independent";  // the paint's own sparkle law; the simulated one: next test
            BakeSetup setup = prepare_bake(c);
            const auto& p = setup.params_double;
            if (std::string(kind) == "interference") ASSERT_GT(setup.shape.depth_count, 1);
            SparkleLaw law = sparkle_law(DiameterLaw(c.diameter_mean, c.diameter_spread));
            double worst_interp = 0, worst_approx = 0, worst_mean = 0;
            // 26 octaves at 3 points each, none on a table row; three depths, none on a column.
            for (int step = 0; step < 78; ++step) {
                double count = 1.3e-4 * std::pow(2.0, step / 3.0 + 0.137);
                for (double f : {0.06, 0.5, 0.93}) {
                    double depth = setup.shape.depth_min + f * setup.shape.depth_step * (setup.shape.depth_count - 1);
                    double q[kQuantileCount];
                    int method = ref_double::spk_sum_quantiles(&p, setup.shape.values.data(), count, depth, q);
                    auto exact = compound_poisson_quantiles(law, depth, count, levels_vector());
                    // The stored quantiles are scaled so that piecewise-linear sampling keeps the
                    // exact mean N / (1 − e^{−N}); compare like with like.
                    double sampled = ref_double::spk_sampled_mean(quantile_levels().data(), exact.data());
                    double exact_mean = 1 / ref_double::spk_depth_mean(count);
                    worst_mean = std::max(worst_mean, std::fabs(sampled / exact_mean - 1));
                    double err = quantile_error(std::vector<double>(q, q + kQuantileCount), exact, count);
                    double& worst = method == SPK_SUM_EXACT_TABLE ? worst_interp : worst_approx;
                    worst = std::max(worst, err);
                    EXPECT_LE(err, tolerance)
                        << "tolerance " << tolerance << ", N = " << count << ", Hκ = " << depth << ", law " << method;
                }
            }
            std::cout << kind << ", tolerance " << tolerance << ": " << setup.shape.depth_count << " columns, table "
                      << shape_rows_per_octave(tolerance) << " rows per octave to N = " << setup.shape.switch_count
                      << ", worst interpolation error " << worst_interp << ", approximations " << worst_approx
                      << "; largest bias of the uncorrected piecewise-linear mean " << worst_mean << "\n";
        }
}

// Opaque flakes under shared occluders: the table's columns are the simulated law of one visible
// sparkle at the 9 nodes of Δ (visible_sparkle_law). Against the law itself — at the nodes (only
// interpolation in ln N), between them (against the law of a simulation with 4× the nodes and the
// same flakes, whose every 4th node is the bake's) and beyond the table (Cornish–Fisher, the
// Gaussian) — within the tolerance. Between nodes the laws of neighbouring nodes also differ by
// their own sampling noise, which interpolation cannot remove: measured 0.0031 of the spread with
// the bake's 2^20 flakes (0.0054 with 16384, 0.014 with 4096).
TEST(ShapeTable, SimulatedColumnsMeetTheToleranceAtAndBetweenTheirNodes) {
    BakeConfig c;
    ASSERT_EQ(c.occlusion, "shared");
    BakeSetup setup = prepare_bake(c);
    const auto& p = setup.params_double;
    ASSERT_EQ(setup.shape.depth_count, SPK_HIDDEN_NODES);
    EXPECT_EQ(setup.shape.depth_min, 0.0);
    EXPECT_NEAR(setup.shape.depth_step, p.hidden_step, 1e-15);
    double worst_node = 0, worst_between = 0, worst_approx = 0;
    for (int step = 0; step < 39; ++step) {
        double count = 1.3e-4 * std::pow(2.0, 2 * step / 3.0 + 0.137);
        for (int sub = 0; sub < 4 * (SPK_HIDDEN_NODES - 1); sub += 3) {  // nodes and points between
            double separation = sub * p.hidden_step / 4;
            double q[kQuantileCount];
            int method = ref_double::spk_sum_quantiles(&p, setup.shape.values.data(), count, separation, q);
            double err = quantile_error(std::vector<double>(q, q + kQuantileCount),
                                        exact_sum_quantiles(c, separation, count), count);
            bool node = sub % 4 == 0;
            double& worst = method != SPK_SUM_EXACT_TABLE ? worst_approx : node ? worst_node : worst_between;
            worst = std::max(worst, err);
            EXPECT_LE(err, c.tolerance) << "N = " << count << ", Δ = " << separation << ", law " << method;
        }
    }
    std::cout << "simulated columns: table to N = " << setup.shape.switch_count << ", worst error at the nodes "
              << worst_node << ", between them " << worst_between << ", approximations " << worst_approx
              << "; lattice error " << setup.shape.lattice_error << "\n";
}

// The whole-law lattice path of the shared-occlusion columns against the exact law where they
// coincide: a visible-fraction table without occluders (1e-6 flakes per mm²: φ = 1 for every
// flake) gives Y = s, the law at optical depth 0, through the class mixture; and the paint's law
// at Hκ = 2.9 through its exact lattice masses (spk_sparkle_lattice). Measured: at most 2.4e-4 and
// 5.0e-4 of the spread.
TEST(ShapeTable, WholeLawLatticeMatchesTheExactLawWhereTheyCoincide) {
    DiameterLaw diameters(0.015, 0.003);
    SparkleLaw law = sparkle_law(diameters);
    VisibleFractionTable clear = visible_fraction_table(diameters, 1e-6, 0.015, 0.95, 1.8, 2, 4096);
    EXPECT_LT(clear.hidden[0], 1e-9);
    VisibleSparkleLaw sized = visible_sparkle_law(diameters, clear, 1, 0.01);
    EXPECT_NEAR(sized.moment[1], 1.0, 1e-12);
    EXPECT_NEAR(sized.moment[2], diameters.size_moment(2), 2e-4);
    const double depth = 2.9, h = 0.01;
    int cells = int(ref_double::spk_sparkle_max(&law.setup, depth) / h) + 2;
    std::vector<double> masses(cells);
    ref_double::spk_sparkle_lattice(&law.setup, law.integral.data(), h, depth, cells, masses.data());
    for (double count : {1e-3, 0.3, 3.0, 30.0, 3.5e5}) {  // the last in a window far from 0
        double e0 = quantile_error(compound_poisson_quantiles_of_lattice(sized.masses, sized.step, count,
                                                                         levels_vector()),
                                   compound_poisson_quantiles(law, 0.0, count, levels_vector()), count);
        double e1 = quantile_error(compound_poisson_quantiles_of_lattice(masses, h, count, levels_vector()),
                                   compound_poisson_quantiles(law, depth, count, levels_vector()), count);
        EXPECT_LE(e0, 0.003) << "N = " << count;
        EXPECT_LE(e1, 0.003) << "N = " << count;
        std::cout << "N = " << count << ": " << e0 << ", " << e1 << "\n";
    }
}

// --tolerance moves the end of the exact table: Cornish–Fisher takes over at the first two
// consecutive rows (N >= 4) where its worst quantile error, extreme levels included, is within the
// tolerance at every depth; a tighter tolerance keeps the exact law further.
TEST(ShapeTable, ToleranceChoosesWhereCornishFisherTakesOver) {
    DiameterLaw law(15, 3);
    ShapeTable loose = build_shape_table(law, 5.88, 5.88, 1, 0.01);
    ShapeTable tight = build_shape_table(law, 5.88, 5.88, 1, 0.002);
    EXPECT_LE(loose.switch_error, 0.01);
    EXPECT_LE(tight.switch_error, 0.002);
    EXPECT_GT(tight.switch_count, 2 * loose.switch_count);  // measured: 28 and 78
    std::vector<double> levels(quantile_levels().begin(), quantile_levels().end());
    // Just above the switch, at a count between rows, the error is still within the tolerance.
    for (const ShapeTable* t : {&loose, &tight}) {
        double count = t->switch_count * 1.1;
        auto exact = compound_poisson_quantiles(sparkle_law(law), 5.88, count, levels);
        double tolerance = t == &loose ? 0.01 : 0.002;
        EXPECT_LE(approximation_error(SPK_SUM_CORNISH_FISHER, law, 5.88, count, exact), tolerance) << "N = " << count;
    }
    std::cout << "tolerance 0.01: exact up to N = " << loose.switch_count << "; 0.002: up to N = " << tight.switch_count
              << "\n";
}

// A closed-form limit: as N → 0 with no depth attenuation (Hκ = 0), X | K ≥ 1 is one sparkle,
// s = d²/E[d²], whose quantiles are the diameter law's squared. The exact method must place every
// stored level there, the extreme 0.0001 and 0.9999 included: at N = 1e-6 it inverts one
// sparkle's own CDF (the lattice's K ≥ 2 share is 5e-7), so within 5e-4 mean sparkles (measured
// up to 1.5e-4). With the law as 128 × 128 equal-probability atoms, the method before this test,
// the 0.9999 quantile came out at 2.44 instead of 2.94 mean sparkles: half the 0.1–0.9 spread.
TEST(ShapeTable, SingleSparkleLimitIsTheSquaredDiameterLaw) {
    for (auto [mean, spread] : {std::pair{15.0, 3.0}, std::pair{10.0, 6.0}, std::pair{20.0, 1.0}}) {
        DiameterLaw law(mean, spread);
        SparkleLaw exact = sparkle_law(law);
        auto q = compound_poisson_quantiles(exact, 0.0, 1e-6, levels_vector());
        for (int i = 0; i < kQuantileCount; ++i) {
            double d = law.quantile(quantile_levels()[i]);
            EXPECT_NEAR(q[i], d * d / law.raw_moment(2), 5e-4)
                << "d = " << mean << " ± " << spread << ", level " << quantile_levels()[i];
        }
    }
}

// Deep layers crowd one sparkle's law near 0 (at Hκ = 30, 77 % of sparkles are below 0.032 mean
// sparkles), which a lattice resolves badly: the exact law takes one sparkle from its CDF and only
// the sum of two or more from the lattice, and refines the lattice per depth column until a
// quarter of its step agrees. At Hκ = 30 (a paint 5 times denser than the default) the bake's law,
// interpolated between rows, is within the tolerance of the exact law on a lattice of step
// 0.0008 at every level; at Hκ = 110 no lattice of 2^20 points resolves it, and the table says so
// (the bake warns); at Hκ = 8000 not even the check can be made, which counts as a failure.
TEST(ShapeTable, DeepLayersMeetTheToleranceOrSaySo) {
    BakeConfig c;
    c.flake_density = 81600;
    c.occlusion = "independent";  // one column at Hκ = 2D<S>H = 30
    BakeSetup setup = prepare_bake(c);
    ASSERT_NEAR(setup.shape.depth_min, 30, 0.1);
    EXPECT_LE(setup.shape.lattice_error, c.tolerance / 4);
    SparkleLaw law = sparkle_law(DiameterLaw(c.diameter_mean, c.diameter_spread));
    for (double count : {1e-6, 0.047, 0.33, 1.1, 3.3, 9.0}) {
        double q[kQuantileCount];
        ref_double::spk_sum_quantiles(&setup.params_double, setup.shape.values.data(), count, setup.shape.depth_min, q);
        auto fine = compound_poisson_quantiles(law, setup.shape.depth_min, count, levels_vector(), 0.0008);
        EXPECT_LE(quantile_error(std::vector<double>(q, q + kQuantileCount), fine, count), c.tolerance)
            << "N = " << count;
    }
    c.flake_density = 300000;  // Hκ = 110
    BakeSetup deep = prepare_bake(c);
    EXPECT_GT(deep.shape.lattice_error, c.tolerance);
    // Deeper still no finer lattice can be compared with: not verified is infinite, not 0.
    EXPECT_EQ(check_lattice(law, 8000, c.tolerance).error, INFINITY);
}
