// SPDX-License-Identifier: Apache-2.0
// The five laws of a texel's sparkle sum against the exact law (the lattice FFT of shape_table.cpp,
// an independent algorithm): Panjer's recursion, the Monte Carlo of the per-pixel algorithm, and
// the kernels (float and double) against the host's double evaluation of the same code.
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>

#include "sparkle/bake_setup.hpp"
#include "sparkle/baker.hpp"
#include "sparkle/sum_methods.hpp"
#include "test_support.hpp"

using namespace sparkle;

namespace {

std::vector<double> levels_vector() { return {quantile_levels().begin(), quantile_levels().end()}; }

std::vector<double> exact(const BakeConfig& c, SumPoint p) {
    DiameterLaw law(c.diameter_mean * 1e-3, c.diameter_spread * 1e-3);
    return compound_poisson_quantiles(sparkle_law(law), p.depth, p.count, levels_vector());
}

std::vector<double> as_vector(const SumQuantiles& q) { return {q.begin(), q.end()}; }

}  // namespace

// Panjer's recursion and the FFT share one sparkle's exact law but nothing else: a recursion in
// the value domain over the whole law on one lattice (step 0.02 here) against the transform of the
// sum of two or more sparkles added to one sparkle's exact CDF. They agree to 3e-3 of the spread,
// all 20 levels, for N = 1e-6 … 300 and Hκ = 0 … 5.88. Deep layers (Hκ = 30) are left out: there
// Panjer's single lattice is what is not converged (6 % at step 0.02, 0.7 % at 0.0025; the FFT is
// converged to 1.7e-3, docs/accuracy.md), and a finer Panjer costs minutes.
TEST(SumMethods, PanjerMatchesTheFft) {
    BakeConfig c;
    SumMethodOptions o;
    o.lattice_max = 32768;
    auto in = sum_method_inputs(c, nullptr, o);
    double worst = 0;
    for (double count : {1e-6, 0.01, 0.5, 3.0, 20.0, 300.0})
        for (double depth : {0.0, 2.0, 5.88}) {
            SumPoint p{count, depth};
            auto panjer = sum_quantiles_host(in, SPK_SUM_PANJER, p);
            double e = quantile_error(as_vector(panjer), exact(c, p), count);
            EXPECT_LE(e, 3e-3) << "N = " << count << ", Hκ = " << depth;
            worst = std::max(worst, e);
        }
    std::cout << "Panjer vs FFT: worst quantile error " << worst << " of the spread\n";
}

// Cornish–Fisher and the Gaussian where the bake uses them, against the FFT, for the default
// configuration (shared occluders: the harness must still give the paint's law at Hκ, not the
// bake's simulated law, whose moments the kernels would otherwise look up at "Δ" = Hκ — a mistake
// that once put the accuracy map's approximations 0.3–1 of the spread off) and interference flakes.
TEST(SumMethods, ApproximationsMatchTheFftWhereTheBakeUsesThem) {
    for (const char* kind : {"metal", "interference"}) {
        BakeConfig c;
        c.flake_kind = kind;
        auto in = sum_method_inputs(c, nullptr, SumMethodOptions{});
        for (double depth : {0.0, 2.0, 5.88}) {
            for (double count : {300.0, 3000.0}) {
                SumPoint p{count, depth};
                EXPECT_LE(quantile_error(as_vector(sum_quantiles_host(in, SPK_SUM_CORNISH_FISHER, p)), exact(c, p),
                                         count),
                          0.01)
                    << kind << ": Cornish–Fisher at N = " << count << ", Hκ = " << depth;
            }
            SumPoint p{3e5, depth};
            EXPECT_LE(quantile_error(as_vector(sum_quantiles_host(in, SPK_SUM_GAUSSIAN, p)), exact(c, p), p.count),
                      0.01)
                << kind << ": Gaussian at N = 3e5, Hκ = " << depth;
        }
    }
}

// The per-pixel algorithm draws K, diameters (from the truncated normal itself) and depths. Each
// sample quantile is within 5 standard errors √(u(1−u)/S)/f of the exact one, f the exact density
// from neighbouring quantiles, plus 1.5 lattice steps (the exact law cannot place a quantile more
// finely); S = 20000 sums, levels 0.01 … 0.99 (the extreme levels have too few samples at this S).
TEST(SumMethods, MonteCarloMatchesTheFftWithinItsStatisticalError) {
    BakeConfig c;
    SumMethodOptions o;
    o.lattice_max = o.samples = 20000;
    auto in = sum_method_inputs(c, nullptr, o);
    const auto& u = quantile_levels();
    for (SumPoint p :
         {SumPoint{1e-9, 5.88}, SumPoint{1e-3, 0.0}, SumPoint{0.2, 5.88}, SumPoint{3, 5.88}, SumPoint{30, 0.5}}) {
        auto q = sum_quantiles_host(in, SPK_SUM_MONTE_CARLO, p);
        auto e = exact(c, p);
        double lattice_step =
            plan_lattice(sparkle_law(DiameterLaw(c.diameter_mean, c.diameter_spread)), p.depth, p.count).step;
        // Compare at the exact conditional mean, as the kernels scale both.
        double mean = 1 / ref_double::spk_depth_mean(p.count);
        double se = ref_double::spk_sampled_mean(quantile_levels().data(), e.data());
        for (double& x : e) x *= mean / se;
        for (int i = 2; i + 2 < kQuantileCount; ++i) {
            double density = (u[i + 1] - u[i - 1]) / (e[i + 1] - e[i - 1]);
            double standard_error = std::sqrt(u[i] * (1 - u[i]) / o.samples) / density;
            EXPECT_NEAR(q[i], e[i], 5 * standard_error + 1.5 * lattice_step)
                << "N = " << p.count << ", Hκ = " << p.depth << ", level " << u[i];
        }
    }
}

// The OpenCL kernels run the same code as the host: in double they agree to rounding; in float
// the closed forms to 1e-5 of the spread (measured ≤ 5e-7), Panjer and Monte Carlo, which sum
// thousands of terms, to 2e-4 (measured ≤ 5e-5; Monte Carlo draws the same random numbers, so
// the same samples).
TEST(SumMethods, KernelsMatchTheHostReference) {
    BakeConfig c;
    c.flake_kind = "interference";
    BakeSetup setup = prepare_bake(c);
    SumMethodOptions o;
    o.lattice_max = 4096;
    o.samples = 2048;
    auto in = sum_method_inputs(c, &setup.shape, o);
    std::vector<SumPoint> points;
    for (double count : {1e-5, 0.3, 4.0, 60.0})
        points.push_back({count, setup.shape.depth_min + 0.4 * (setup.shape.depth_count - 1) * setup.shape.depth_step});
    for (bool dbl : {false, true}) {
        std::unique_ptr<SumMethodKernels> kernels;
        try {
            kernels = std::make_unique<SumMethodKernels>(in, dbl);
        } catch (const std::runtime_error& e) {
            if (dbl) GTEST_SKIP() << e.what();
            throw;
        }
        for (int method = 0; method < kSumMethodCount; ++method) {
            auto result = kernels->evaluate(method, points);
            for (size_t i = 0; i < points.size(); ++i) {
                auto host = sum_quantiles_host(in, method, points[i], unsigned(i));
                double e = quantile_error(as_vector(result.quantiles[i]), as_vector(host), points[i].count);
                double bound = dbl ? 1e-6 : (method == SPK_SUM_PANJER || method == SPK_SUM_MONTE_CARLO ? 2e-4 : 1e-5);
                EXPECT_LE(e, bound) << sum_method_name(method) << (dbl ? " double" : " float")
                                    << " N = " << points[i].count;
            }
        }
    }
}

// At N = 1e7 Panjer's lattice is too coarse for its cap and Monte Carlo too slow; the fast laws
// stay finite, ordered and centred, and Panjer's p_0 = e^{−N(1−f_0)}, which would underflow, is
// not formed.
TEST(SumMethods, LargeCountsStayFinite) {
    BakeConfig c;
    SumMethodOptions o;
    o.lattice_max = 2048;
    auto in = sum_method_inputs(c, nullptr, o);
    for (int method : {SPK_SUM_GAUSSIAN, SPK_SUM_CORNISH_FISHER, SPK_SUM_PANJER})
        for (double count : {1e3, 1e5, 1e7}) {
            auto q = sum_quantiles_host(in, method, {count, 5.88});
            for (int i = 0; i < kQuantileCount; ++i) {
                ASSERT_TRUE(std::isfinite(q[i])) << sum_method_name(method) << " N = " << count;
                if (i) ASSERT_GE(q[i], q[i - 1]) << sum_method_name(method) << " N = " << count;
            }
            // Panjer's capped lattice (2048 points: a step of ~50 mean sparkles at N = 1e5) rounds
            // every sparkle to 0 there: finite but wrong, the failure the accuracy map shows.
            if (method != SPK_SUM_PANJER) EXPECT_NEAR(q[10], count, 0.05 * count) << sum_method_name(method);
        }
}

// The bake's per-texel choice: each texel records in its `method` channel the law that served it,
// that law is the one spk_sum_method names for its N, and its quantiles are within --tolerance of
// the exact law at the texel's own N and optical depth (float LUT: + 1e-4). A base texel of 2 mm
// and 10 levels span N from 0 to ~5e5, so all three bake laws serve; up to 12 texels of each,
// spread over the range of N each law serves, are checked against the FFT.
// Both occlusion readings: with independent occluders against the paint's exact law at the
// texel's optical depth; with shared ones (opaque flakes) against the simulated law at the
// texel's Δ (exact_sum_quantiles: the nearest node of a simulation with 4× the bake's nodes).
TEST(SumMethods, EveryTexelMeetsTheToleranceWithTheLawItRecords) {
    for (const char* occlusion : {"independent", "shared"}) {
        BakeConfig c = test::small_config();
        c.levels = 10;
        c.base_texel = 2;
        c.occlusion = occlusion;
        Lut lut = bake(c);
        BakeSetup setup = prepare_bake(c);
        ASSERT_TRUE(std::isfinite(setup.shape.gaussian_switch_count));
        size_t per_level = lut.texels_per_level();
        // The texel's own N, by which its law was chosen: the stored N times c_l (0 where l' is
        // beyond the critical cone, docs/lut-format.md §5).
        std::vector<double> physical(lut.texel_count());
        for (size_t t = 0; t < lut.texel_count(); ++t) {
            double base[SPK_CH_QUANTILE], depth[3], light;
            ref_double::spk_angular_moments(&setup.params_double, int(t % per_level), base, depth, &light);
            physical[t] = lut.value(SPK_CH_N, t) * light;
        }
        std::vector<size_t> served[3];
        for (size_t t = 0; t < lut.texel_count(); ++t) {
            float m = lut.value(SPK_CH_METHOD, t);
            ASSERT_TRUE(m == 0 || m == 1 || m == 2) << "texel " << t << ": method " << m;
            double count = physical[t];
            // The float kernel's N differs from this one in its last bits: a texel at the switch may
            // go either way.
            const int by_double = ref_float::spk_sum_method(&setup.params_float, float(count));
            const int lower = ref_float::spk_sum_method(&setup.params_float, float(count * (1 - 1e-5)));
            const int upper = ref_float::spk_sum_method(&setup.params_float, float(count * (1 + 1e-5)));
            ASSERT_TRUE(int(m) == by_double || int(m) == lower || int(m) == upper)
                << "texel " << t << ", N = " << count;
            if (count > 0) served[int(m)].push_back(t);
        }
        for (int m = 0; m < 3; ++m) {
            ASSERT_FALSE(served[m].empty()) << sum_method_name(m) << " served no texel";
            std::sort(served[m].begin(), served[m].end(),
                      [&](size_t a, size_t b) { return physical[a] < physical[b]; });
            size_t picks = std::min<size_t>(12, served[m].size());
            double worst = 0, bound = c.tolerance + 1e-4;
            for (size_t k = 0; k < picks; ++k) {
                size_t t = served[m][k * (served[m].size() - 1) / std::max<size_t>(picks - 1, 1)];
                double base[SPK_CH_QUANTILE], depth[3], light;
                ref_double::spk_angular_moments(&setup.params_double, int(t % per_level), base, depth, &light);
                double shaping = 0;
                for (int ch = 0; ch < 3; ++ch) shaping += setup.params_double.luminance_weight[ch] * depth[ch];
                double count = physical[t];
                std::vector<double> q(kQuantileCount);
                for (int i = 0; i < kQuantileCount; ++i) q[i] = lut.value(SPK_CH_QUANTILE + i, t);
                double e = quantile_error(q, exact_sum_quantiles(c, shaping, count), count);
                EXPECT_LE(e, bound) << occlusion << ": " << sum_method_name(m) << " at texel " << t
                                    << ", N = " << count;
                worst = std::max(worst, e);
            }
            std::cout << occlusion << " occluders, " << sum_method_name(m) << ": " << served[m].size() << " texels, N "
                      << physical[served[m].front()] << " .. " << physical[served[m].back()] << ", worst error of "
                      << picks << " checked " << worst << " of the spread\n";
        }
    }
}

// N = 0 (texels no sparkle reaches): given K ≥ 1 the law is one sparkle's, the N → 0 limit, for
// Panjer as for the FFT at N = 1e-9 (3e-3 of the spread, as above) and finite for every method.
TEST(SumMethods, ZeroCountIsTheOneSparkleLimit) {
    BakeConfig c;
    SumMethodOptions o;
    o.lattice_max = 32768;
    auto in = sum_method_inputs(c, nullptr, o);
    auto panjer = sum_quantiles_host(in, SPK_SUM_PANJER, {0.0, 5.88});
    EXPECT_LE(quantile_error(as_vector(panjer), exact(c, {1e-9, 5.88}), 1e-9), 3e-3);
    for (int method = 0; method < kSumMethodCount; ++method)
        for (double q : sum_quantiles_host(in, method, {0.0, 5.88}))
            ASSERT_TRUE(std::isfinite(q)) << sum_method_name(method);
}
