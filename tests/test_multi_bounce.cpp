// SPDX-License-Identifier: Apache-2.0
// The multi-bounce tracer (sparkle/multi_bounce.hpp) against closed forms: no flakes over a black
// substrate leaves only the surface's Fresnel reflection; a plane of horizontal perfect mirrors
// under the resin returns after j internal reflections the geometric series (1 − F)² F^j (total 1,
// all in the mirror direction); a thick dense layer of them loses only what percolates down; a lossless layer (r = 1 over a white substrate) returns everything;
// energy is conserved for the default paint; a sparse layer's single scattering is the model's
// single-scatter albedo (where occlusion no longer matters); results do not depend on threads.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "sparkle/bake_setup.hpp"
#include "sparkle/multi_bounce.hpp"
#include "test_support.hpp"

using namespace sparkle;

namespace {

double total(const MultiBounceTally& t, int c = 1) { return t.sum(-1, -1, -1, -1, c); }

double fresnel(double theta_deg, double n) {
    return ref_double::spk_fresnel_dielectric(std::cos(theta_deg * M_PI / 180), n);
}

}  // namespace

TEST(MultiBounce, NoFlakesBlackSubstrateLeavesOnlyTheSurfaceReflection) {
    MultiBounceSetup s;
    s.flakes_per_area = 0;
    for (double theta : {0.0, 45.0, 75.0}) {
        auto r = trace_multi_bounce(s, theta, 2, 1000, 7, 2);
        double F = fresnel(theta, s.resin_index);
        EXPECT_NEAR(total(r.mean), F, 1e-12) << theta;
        EXPECT_NEAR(r.mean.energy[0][0][0][0][1], F, 1e-12);
        EXPECT_NEAR(r.mean.absorbed_substrate[1], 1 - F, 1e-12);
        EXPECT_EQ(r.mean.reflections, 0.0);
    }
}

TEST(MultiBounce, MirrorPlaneUnderTheResinIsTheGeometricSeries) {
    // Horizontal perfect mirrors all at one depth (a 1 nm thin layer) at coverage D<S>H ≈ 37: an
    // opaque mirror plane just under the surface (the light that passes it is e^{−37}).
    MultiBounceSetup s;
    s.flakes_per_area = 200000;
    s.tilt_sigma = 0;
    s.flake_reflectance = 1;
    s.layer_thickness = 1e-6;
    s.substrate_gap = 0.01;
    s.box_side = 0.15;
    for (double theta : {0.0, 30.0, 60.0, 75.0}) {
        auto r = trace_multi_bounce(s, theta, 4, 2000, 11, 2);
        double F = fresnel(theta, s.resin_index);  // the same from inside at the refracted angle
        const auto& m = r.mean;
        // Deterministic weights up to the roulette (weights below 1e-3, from j = 2 or 3 on).
        EXPECT_NEAR(m.by_internal[0], F + (1 - F) * (1 - F), 1e-12) << theta;
        EXPECT_NEAR(m.by_internal[1], (1 - F) * (1 - F) * F, 1e-12) << theta;
        double series = 0;
        for (int j = 0; j < kInternalCounts; ++j) series += m.by_internal[j];
        EXPECT_NEAR(series, 1.0, 2e-4) << theta;
        EXPECT_NEAR(total(m), 1.0, 2e-4) << theta;
        EXPECT_EQ(m.absorbed_substrate[1], 0.0);
        // Everything leaves in the mirror direction, after one flake reflection per internal one.
        EXPECT_NEAR(m.sum(-1, -1, -1, 0, 1), total(m), 1e-12) << theta;
        EXPECT_NEAR(m.sum(1, 0, 0, -1, 1), (1 - F) * (1 - F), 1e-12) << theta;
    }
}

TEST(MultiBounce, DenseHorizontalPerfectMirrorsLoseNothingButWhatPercolates) {
    // The same mirrors spread over H = 15 µm: light trapped between overlapping parallel mirrors
    // zig-zags sideways and, lossless, can percolate down through the layer (thousands of
    // reflections; real flakes absorb ~10 % per reflection). Nothing else is lost.
    MultiBounceSetup s;
    s.flakes_per_area = 200000;
    s.tilt_sigma = 0;
    s.flake_reflectance = 1;
    s.box_side = 0.15;
    for (double theta : {0.0, 30.0, 60.0}) {
        auto r = trace_multi_bounce(s, theta, 4, 2000, 11, 2);
        const auto& m = r.mean;
        EXPECT_NEAR(total(m) + m.absorbed_substrate[1], 1.0, 1e-3) << theta;
        EXPECT_LT(m.absorbed_substrate[1], 5e-3) << theta;
        EXPECT_NEAR(m.sum(-1, -1, -1, 0, 1), total(m), 1e-12) << theta;
    }
}

TEST(MultiBounce, LosslessLayerOverAWhiteSubstrateReturnsEverything) {
    MultiBounceSetup s;
    s.flake_reflectance = 1;
    s.substrate_albedo = 1;
    s.box_side = 0.2;
    auto r = trace_multi_bounce(s, 45, 4, 4000, 3, 2);
    EXPECT_EQ(r.mean.absorbed_flakes[1], 0.0);
    EXPECT_EQ(r.mean.absorbed_substrate[1], 0.0);
    auto left = r.estimate([](const MultiBounceTally& t) { return total(t); });
    EXPECT_NEAR(left.value, 1.0, 4 * left.error + 1e-4);
}

TEST(MultiBounce, DefaultPaintConservesEnergy) {
    MultiBounceSetup s = multi_bounce_setup(BakeConfig{});
    s.box_side = 0.2;
    auto r = trace_multi_bounce(s, 30, 4, 4000, 5, 2);
    for (int c = 0; c < 3; ++c) {
        auto sum = r.estimate(
            [c](const MultiBounceTally& t) { return total(t, c) + t.absorbed_flakes[c] + t.absorbed_substrate[c]; });
        EXPECT_NEAR(sum.value, 1.0, 4 * sum.error + 1e-4) << c;
    }
    // Black substrate: one flake reflection then an internal reflection cannot leave.
    EXPECT_EQ(r.mean.sum(1, 1, -1, -1, 1), 0.0);
}

TEST(MultiBounce, SparseLayerSingleScatterIsTheModelsAlbedo) {
    BakeConfig c;
    c.flake_density = 300;  // coverage 0.055: occlusion ~3 %, multiple scattering ~0.1 % of it
    c.occlusion = "shared";
    ShapeTable flat;
    flat.n_count = 1;
    flat.depth_count = 1;
    flat.values.assign(kQuantileCount, 1.0f);
    auto p = make_params<ref_double::SparkleParams>(c, flat);
    MultiBounceSetup s = multi_bounce_setup(c);
    s.clear_coat = s.substrate_gap = 0.005;  // whole flakes, as the model's <L> counts them
    for (double theta : {0.0, 60.0}) {
        double albedo = model_albedo(p, theta, 1, 200, 360);
        auto r = trace_multi_bounce(s, theta, 8, 20000, 9, 2);
        auto single = r.estimate([](const MultiBounceTally& t) { return t.sum(1, 0, 0, -1, 1); });
        std::printf("θ_l %.0f°: single scatter %.5f ± %.5f, model (shared) %.5f\n", theta, single.value, single.error,
                    albedo);
        EXPECT_NEAR(single.value, albedo, 4 * single.error + 0.01 * albedo) << theta;
    }
}

TEST(MultiBounce, DeterministicForAnyThreadCount) {
    MultiBounceSetup s = multi_bounce_setup(BakeConfig{});
    s.box_side = 0.1;
    auto a = trace_multi_bounce(s, 45, 3, 500, 42, 1);
    auto b = trace_multi_bounce(s, 45, 3, 500, 42, 3);
    for (int k = 0; k < kBounceClasses; ++k)
        for (int c = 0; c < 3; ++c) EXPECT_EQ(a.mean.sum(k, -1, -1, -1, c), b.mean.sum(k, -1, -1, -1, c));
    EXPECT_EQ(a.mean.reflections, b.mean.reflections);
}
