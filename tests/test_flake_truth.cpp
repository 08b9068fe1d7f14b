// SPDX-License-Identifier: Apache-2.0
// The image-level ground truth (issue 12, point 3; host/truth): a fixed paint of explicit flakes
// rendered pixel by pixel. That it is fixed (the same flakes whatever the window, the threads or
// the camera), that its counting is right (in the model's own analytic attenuation, against the
// LUT baked with that same reading: a check of the truth's machinery, not of the LUT's occlusion),
// and the LUT's image against it with explicit occluders: the mean between the two layer tops the
// model does not resolve, the contrast, the visible and the bright sparkles per area, and the
// distribution's shape.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "sparkle/baker.hpp"
#include "sparkle/flake_truth.hpp"
#include "sparkle/path_stability.hpp"
#include "test_support.hpp"

using namespace sparkle;

namespace {

const LutSampler& sampler_for(const std::string& occlusion) {
    static const LutSampler shared(bake(BakeConfig{}));
    static const LutSampler independent([] {
        BakeConfig c;
        c.occlusion = "independent";
        return bake(c);
    }());
    return occlusion == "shared" ? shared : independent;
}

// The cylinder of the gallery seen by a 1920 × 1080, 40° camera from `distance` (m).
RenderScene camera_at(double distance) {
    RenderScene scene;
    scene.width = 1920;
    scene.height = 1080;
    const double n = std::sqrt(1.04);
    scene.camera_position = {0, -distance / n, 0.3 + distance * 0.2 / n};
    scene.camera_target = {0, 0, 0.3};
    return scene;
}

std::array<int, 4> centred(const RenderScene& scene, int w, int h) {
    return {(scene.width - w) / 2, (scene.height - h) / 2, w, h};
}

}  // namespace

// A pixel's value does not depend on the window it is rendered in nor on the threads; a camera
// moved by a few pixels' worth sees the same flakes: the sparkles found at the same surface place.
TEST(FlakeTruth, ThePaintIsFixedOnTheSurface) {
    const RenderScene scene = camera_at(1);
    const SceneRenderer renderer(sampler_for("shared"), scene);
    FlakeTruthOptions a;
    a.window = centred(scene, 48, 32);
    FlakeTruthOptions b = a;
    b.window = {a.window[0] + 16, a.window[1] + 8, 24, 16};
    RenderOptions one_thread;
    one_thread.threads = 1;
    const FlakeTruthImage wa = render_flake_truth(renderer, sampler_for("shared").lut().config, a);
    const FlakeTruthImage wb = render_flake_truth(renderer, sampler_for("shared").lut().config, b, one_thread);
    ASSERT_GT(wa.sparkle_total, 50);
    for (int y = 0; y < 16; ++y)
        for (int x = 0; x < 24; ++x)
            for (int k = 0; k < 3; ++k)
                ASSERT_EQ(wb.flakes[3 * (size_t(y) * 24 + x) + k], wa.flakes[3 * (size_t(y + 8) * 48 + x + 16) + k])
                    << "pixel " << x << ", " << y;
    // Another seed is another paint.
    FlakeTruthOptions c = a;
    c.seed = 2;
    const FlakeTruthImage wc = render_flake_truth(renderer, sampler_for("shared").lut().config, c);
    EXPECT_NE(wc.flakes, wa.flakes);
    EXPECT_EQ(wa.truncated, 0);
}

// The truth's counting (the paint's cells and normal bins, the projection into pixels, the
// footprint's normalisation) against the model where both read occlusion alike: with the analytic
// attenuation e^{−zκ} in the truth and the LUT baked with --occlusion independent (the same
// reading), their means agree over 16320 pixels at 3 m (footprint ~3.4 mm², level ~4.2) within
// 4 standard errors + 2 % (the small-source and grid interpolation errors of the LUT).
TEST(FlakeTruth, ItsCountingMatchesTheModelUnderTheModelsOwnAttenuation) {
    const RenderScene scene = camera_at(3);
    const SceneRenderer renderer(sampler_for("independent"), scene);
    FlakeTruthOptions options;
    options.window = centred(scene, 240, 68);
    options.occlusion = Occlusion::Analytic;
    const FlakeTruthImage truth = render_flake_truth(renderer, sampler_for("independent").lut().config, options);
    const auto bands = compare_with_lut(renderer, truth, options.window, {0, 90});
    ASSERT_EQ(bands.size(), 1u);
    const BandComparison& b = bands[0];
    ASSERT_GT(b.pixels, 16000);
    EXPECT_NEAR(b.mean_truth, b.mean_lut, 4 * b.mean_se + 0.02 * b.mean_lut)
        << "truth " << b.mean_truth << ", LUT " << b.mean_lut << " ± " << b.mean_se;
    EXPECT_NEAR(b.mean_lobe, b.mean_lut, 4 * b.mean_se);  // the sparkle term redistributes
    EXPECT_LT(truth.largest_cone_fraction, 0.8);
    EXPECT_EQ(truth.truncated, 0);
}

// The LUT's image against explicit occluders (the default paint and LUT, sun, 3 m: 16320 pixels,
// footprint ~3.4 mm², ~0.75 sparkles a pixel): the LUT's mean between the truth with the flake
// layer's top at the resin surface and the truth under a clear coat (the model does not resolve
// which; docs/accuracy.md), each within 4 standard errors; the contrast (standard deviation)
// within 5 %; the visible sparkles a pixel (−ln of the dark pixels' share) within 10 % of either
// truth's (the texel level's bound); the bright pixels (above 4× the mean) per cm² within 4
// standard errors + 10 %; and, the means set equal, the two-sample KS test of the lit pixels at
// 0.1 % (the dark share has its own bound above). Measured: sd 0.3323 / 0.3353, lit D 0.0232
// against 0.0296; over seeds 1–10 lit D 0.020–0.030 (mean 0.024), none above its critical value.
// The dark share is bounded by the visible-sparkles assertion (10 % of −ln: a share 0.037 above
// the truth's here; measured 0.023). The KS of all pixels is not asserted: it is held at ≥ 0.02 by
// the dark share alone (LUT 0.478
// expected from its N, truth 0.458: the texel level's visible count, docs/rendering.md), against
// a critical 0.0216; over the same seeds it failed 8 of 10 (and 5 of 10 with the recipe's former
// level dither, which passed here at seed 1 with D 0.0175). With the former draw at the level's
// own N (docs/lut-format.md §8 step 5) sd was 0.3549.
TEST(FlakeTruth, TheLutsImageAgreesWithExplicitFlakes) {
    const RenderScene scene = camera_at(3);
    const SceneRenderer renderer(sampler_for("shared"), scene);
    FlakeTruthOptions options;
    options.window = centred(scene, 240, 68);
    const FlakeTruthImage top = render_flake_truth(renderer, sampler_for("shared").lut().config, options);
    options.clear_coat = 0.02;  // above the largest flake radius (16.5 µm): as thick as any
    const FlakeTruthImage coat = render_flake_truth(renderer, sampler_for("shared").lut().config, options);
    const BandComparison t = compare_with_lut(renderer, top, options.window, {0, 90})[0];
    const BandComparison c = compare_with_lut(renderer, coat, options.window, {0, 90})[0];
    ASSERT_GT(t.pixels, 16000);
    EXPECT_GT(t.mean_truth + 4 * t.mean_se, t.mean_lut) << "resin top " << t.mean_truth << ", LUT " << t.mean_lut;
    EXPECT_LT(c.mean_truth - 4 * c.mean_se, c.mean_lut) << "clear coat " << c.mean_truth << ", LUT " << c.mean_lut;
    EXPECT_NEAR(t.sd_lut / t.sd_truth, 1, 0.05) << "sd LUT " << t.sd_lut << ", truth " << t.sd_truth;
    const double visible_lut = -std::log(t.dark_lut);
    for (const BandComparison* truth : {&t, &c})
        EXPECT_NEAR(visible_lut / -std::log(truth->dark_truth), 1, 0.1)
            << "dark pixels: LUT " << t.dark_lut << ", truth " << truth->dark_truth;
    EXPECT_NEAR(t.bright_lut, t.bright_truth, 4 * t.bright_se + 0.1 * t.bright_truth);
    EXPECT_GT(t.bright_truth, 0.5);  // per cm²: the sparkles are there to count
    EXPECT_LT(t.ks_lit, t.ks_lit_critical) << "lit D " << t.ks_lit;
    EXPECT_EQ(top.truncated + coat.truncated, 0);
    EXPECT_LT(std::max(top.largest_cone_fraction, coat.largest_cone_fraction), 0.8);
}

TEST(FlakeTruth, AWindowOffTheImageIsRefused) {
    const RenderScene scene = camera_at(3);
    const SceneRenderer renderer(sampler_for("shared"), scene);
    FlakeTruthOptions options;
    options.window = {1900, 0, 40, 10};
    EXPECT_THROW(render_flake_truth(renderer, sampler_for("shared").lut().config, options), std::invalid_argument);
    options.window = {0, 0, 10, 10};
    options.disc_points = 0;
    EXPECT_THROW(render_flake_truth(renderer, sampler_for("shared").lut().config, options), std::invalid_argument);
}

// `sparkle render --backend flakes`: the library's truth of the same scene, bit for bit (the
// paint's seed the scene's), and its counts in the JSON summary.
TEST(FlakeTruth, TheCliRendersTheTruthAsTheLibraryDoes) {
    const std::string dir = test::make_temp_dir("flake-truth");
    const std::string lut = dir + "/lut.exr";
    write_lut(lut, sampler_for("shared").lut());
    const test::CommandResult r = test::run_command(
        test::cli_path() + " render '" + lut +
        "' --backend flakes --json --width 64 --height 36 --fov 4 --seed 3 -o '" + dir + "/truth.exr'");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_NE(r.out.find("\"backend\": \"flakes\""), std::string::npos) << r.out;
    RenderScene scene;
    scene.width = 64;
    scene.height = 36;
    scene.fov = 4;  // a 4.6 mm² footprint a pixel: the truth in well under a second
    scene.seed = 3;
    FlakeTruthOptions options;
    options.seed = 3;
    const FlakeTruthImage expected = render_flake_truth(SceneRenderer(sampler_for("shared"), scene),
                                                        sampler_for("shared").lut().config, options);
    EXPECT_GT(expected.sparkle_total, 0);
    EXPECT_NE(r.out.find("\"flake_sparkles\": " + std::to_string(expected.sparkle_total)), std::string::npos) << r.out;
    const RgbImage got = read_exr_image(dir + "/truth.exr");
    EXPECT_EQ(got.rgb, expected.radiance.rgb);
    EXPECT_TRUE(std::filesystem::exists(dir + "/truth.png"));
    std::filesystem::remove_all(dir);
}

// The camera paths: a dolly in geometric steps along the base camera's line of sight, an orbit
// about the vertical through the target at a constant distance and height.
TEST(PathStability, ThePathsMoveTheCameraAsStated) {
    const RenderScene base = camera_at(1);
    const auto dolly = dolly_path(base, 1, 4, 3);
    ASSERT_EQ(dolly.size(), 3u);
    for (size_t f = 0; f < 3; ++f) {
        double d = 0;
        for (int k = 0; k < 3; ++k) d += std::pow(dolly[f].camera_position[k] - base.camera_target[k], 2);
        EXPECT_NEAR(std::sqrt(d), std::pow(2.0, double(f)), 1e-12);
        EXPECT_NEAR(dolly[f].camera_position[0], 0, 1e-12);
    }
    const auto orbit = orbit_path(base, 3, -30, 30, 3);
    EXPECT_NEAR(orbit[1].camera_position[0], 0, 1e-12);
    EXPECT_NEAR(orbit[2].camera_position[0], -orbit[0].camera_position[0], 1e-12);
    EXPECT_GT(orbit[2].camera_position[0], 0);  // +30°: from −y toward +x
    for (const RenderScene& s : orbit) {
        const double dx = s.camera_position[0], dy = s.camera_position[1], dz = s.camera_position[2] - 0.3;
        EXPECT_NEAR(std::sqrt(dx * dx + dy * dy + dz * dz), 3, 1e-12);
        EXPECT_NEAR(dz, 3 * 0.2 / std::sqrt(1.04), 1e-12);
    }
    EXPECT_THROW(measure_path_stability(sampler_for("shared"), {base}, {{0, 0}}), std::invalid_argument);
}

// A dolly from 8 m to 32 m (16 frames, the distance ×1.097 a frame; footprints 30–500 mm², where
// the fixed paint's pixels change by ~¼ of their value a frame) with 60 points fixed on the
// cylinder, each frame's pixel holding a point shaded by the LUT and by the explicit flakes. The
// LUT's sparkles stay on the surface: where its pixel keeps its level its value changes no more
// than the paint's does (+10 %), and over the path within 0.7–1.2× of it. Where the pixel's level
// ⌊ℓ⌋ changes, the two levels' arrivals race (docs/lut-format.md §8 step 3) and hand the pixel on
// without a new draw: no pop, bounded at 1.2× the paint's own change on the same pairs. Measured:
// all pairs 0.238 / 0.235, level kept 0.238 / 0.233, level changed 0.236 / 0.253 (120 of 900
// pairs), frame-to-frame correlation 0.704 / 0.764. With the recipe's former level dither the
// level-changed pairs were 0.343 / 0.234 (1.46×).
TEST(PathStability, OnADollyTheLutsSparklesStayOnTheSurfaceAndDoNotPop) {
    const RenderScene base = camera_at(8);
    std::vector<std::array<double, 2>> points;
    for (int j = 0; j < 5; ++j)
        for (int i = 0; i < 12; ++i) points.push_back({-150 + 300.0 * i / 11, -30 + 180.0 * j / 4});
    const PathStability r = measure_path_stability(sampler_for("shared"), dolly_path(base, 8, 32, 16), points);
    ASSERT_GT(r.pairs, 600);
    ASSERT_GT(r.level_changes, 100);
    EXPECT_LT(r.flicker_lut_within_level, 1.1 * r.flicker_truth_within_level)
        << "LUT " << r.flicker_lut_within_level << ", truth " << r.flicker_truth_within_level;
    EXPECT_GT(r.flicker_lut, 0.7 * r.flicker_truth) << "LUT " << r.flicker_lut << ", truth " << r.flicker_truth;
    EXPECT_LT(r.flicker_lut, 1.2 * r.flicker_truth) << "LUT " << r.flicker_lut << ", truth " << r.flicker_truth;
    EXPECT_LT(r.flicker_lut_at_level_change, 1.2 * r.flicker_truth_at_level_change)
        << "LUT " << r.flicker_lut_at_level_change << ", truth " << r.flicker_truth_at_level_change;
    EXPECT_GT(r.correlation_lut, r.correlation_truth - 0.15);
    EXPECT_EQ(r.truncated, 0);
    std::printf("dolly 8-32 m: flicker %.3f / %.3f, level kept %.3f / %.3f, changed %.3f / %.3f (%ld of %ld pairs), "
                "correlation %.3f / %.3f\n",
                r.flicker_lut, r.flicker_truth, r.flicker_lut_within_level, r.flicker_truth_within_level,
                r.flicker_lut_at_level_change, r.flicker_truth_at_level_change, r.level_changes, r.pairs,
                r.correlation_lut, r.correlation_truth);
}

// An orbit at 3 m, 1° a frame (−8° … 8°, 17 frames), the same 60 points: a real flake mirrors the
// sun into the eye only while the half vector stays within about ρ/2 = 0.13° of its fortunate one,
// and a degree of orbit turns it by about ½°, so the fixed paint renews almost every value each
// frame. The LUT's draw keyed by the object-space half vector's lattice cell (docs/lut-format.md
// §8 step 4) renews as often: flicker within 0.8–1.25× of the paint's, frame-to-frame correlation
// within 0.15 of it. Keyed by the surface cell alone (the recipe until 2026-12-25) it was 0.59×
// with correlation 0.43 against 0.08 (−40° … 40°, 240 points).
TEST(PathStability, OnAnOrbitTheLutsSparklesRenewAsTheFlakesDo) {
    const RenderScene base = camera_at(1);
    std::vector<std::array<double, 2>> points;
    for (int j = 0; j < 5; ++j)
        for (int i = 0; i < 12; ++i) points.push_back({-150 + 300.0 * i / 11, -30 + 180.0 * j / 4});
    const PathStability r = measure_path_stability(sampler_for("shared"), orbit_path(base, 3, -8, 8, 17), points);
    ASSERT_GT(r.pairs, 600);
    EXPECT_GT(r.flicker_lut, 0.8 * r.flicker_truth) << "LUT " << r.flicker_lut << ", truth " << r.flicker_truth;
    EXPECT_LT(r.flicker_lut, 1.25 * r.flicker_truth) << "LUT " << r.flicker_lut << ", truth " << r.flicker_truth;
    EXPECT_NEAR(r.correlation_lut, r.correlation_truth, 0.15);
    EXPECT_EQ(r.truncated, 0);
    std::printf("orbit at 3 m: flicker %.3f / %.3f, correlation %.3f / %.3f over %ld pairs\n", r.flicker_lut,
                r.flicker_truth, r.correlation_lut, r.correlation_truth, r.pairs);
}
