// SPDX-License-Identifier: Apache-2.0
// A bake driven by its scene (issue 11 point 4): the camera's distances give the levels and the
// base texel, its field of view and image height the pixel angle, and the scene's largest light and
// view angles cut the LUT's angular axes and bound where the lookups are measured (sparkle check,
// --interp-tolerance).
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <string>

#include "sparkle/baker.hpp"
#include "sparkle/consumer.hpp"
#include "sparkle/lookup_check.hpp"
#include "sparkle/lut.hpp"
#include "sparkle/resolution_search.hpp"
#include "test_support.hpp"

using namespace sparkle;
namespace fs = std::filesystem;

namespace {

BakeConfig showroom() {
    BakeConfig c;
    c.theta_h_res = 16;
    c.theta_d_res = 8;
    c.phi_d_res = 4;
    c.scene_distance_min = 0.5;
    c.scene_distance_max = 3;
    c.scene_view_angle_max = 80;
    return c;
}

// Level 0 is a pixel's footprint at the nearest distance along the normal; the last level holds a
// pixel's at the farthest distance seen at the largest view angle, and one level fewer would not.
TEST(Scene, DistancesGiveTheLevelsAndTheBaseTexel) {
    for (auto [near, far, view] : {std::array<double, 3>{0.5, 3, 80}, std::array<double, 3>{5, 50, 85},
                                   std::array<double, 3>{5, 50, 90}, std::array<double, 3>{2, 2, 30}}) {
        BakeConfig c = showroom();
        c.scene_distance_min = near;
        c.scene_distance_max = far;
        c.scene_view_angle_max = view;
        ASSERT_TRUE(validate(c).empty()) << validate(c).front();
        const BakeConfig s = scene_bake_config(c);
        const double pixel = c.pixel_angle / 60 * M_PI / 180;
        EXPECT_NEAR(level_distance(s, 0), near, 1e-12 * near);
        EXPECT_NEAR(s.base_texel, near * 1e3 * pixel, 1e-12 * s.base_texel);
        // The farthest pixel's footprint, mm², with the 1/cos θ_v stretch up to 85°.
        const double far_footprint = std::pow(far * 1e3 * pixel, 2) /
                                     std::cos(std::min(view, kSceneStretchAngleMax) * M_PI / 180);
        EXPECT_GE(level_footprint(s, s.levels - 1), far_footprint * (1 - 1e-9)) << near << "-" << far << " m";
        if (s.levels > 1) EXPECT_LT(level_footprint(s, s.levels - 2), far_footprint) << near << "-" << far << " m";
        std::cout << near << "-" << far << " m, view up to " << view << "°: " << s.levels << " levels, base texel "
                  << s.base_texel << " mm\n";
    }
    // The bake takes them, and its header re-bakes: the levels it records are the scene's own.
    const Lut lut = bake(showroom());
    EXPECT_EQ(lut.config.levels, scene_bake_config(showroom()).levels);
    EXPECT_EQ(lut.config.base_texel, scene_bake_config(showroom()).base_texel);
    EXPECT_TRUE(validate(lut.config).empty());
    EXPECT_EQ(bake(lut.config).data, lut.data);
}

// Bad scenes are refused with the options, their values and what is allowed.
TEST(Scene, BadScenesAreRefused) {
    auto first_error = [](const BakeConfig& c) {
        const auto errors = validate(c);
        return errors.empty() ? std::string() : errors.front();
    };
    BakeConfig c = showroom();
    c.scene_distance_max = 0;
    EXPECT_NE(first_error(c).find("--scene-distance-min = 0.5 and --scene-distance-max = 0 are not allowed: give both"),
              std::string::npos)
        << first_error(c);
    c = showroom();
    c.scene_distance_min = 4;
    EXPECT_NE(first_error(c).find("--scene-distance-min = 4 is not allowed: must be <= --scene-distance-max = 3"),
              std::string::npos)
        << first_error(c);
    c = showroom();
    c.levels = 3;
    EXPECT_NE(first_error(c).find("--levels = 3 is not allowed with --scene-distance-min = 0.5 and "
                                  "--scene-distance-max = 3: the scene derives levels = "),
              std::string::npos)
        << first_error(c);
    EXPECT_THROW(bake(c), InvalidConfigError);
    c = showroom();
    c.scene_distance_min = 0.001;
    c.scene_distance_max = 1e4;
    EXPECT_NE(first_error(c).find("levels, must be <= 24"), std::string::npos) << first_error(c);
    // The distances' ends: 1 mm and 10 km bake; just outside is refused with the range.
    for (double end : {0.001, 1e4}) {
        c = showroom();
        c.scene_distance_min = c.scene_distance_max = end;
        ASSERT_TRUE(validate(c).empty()) << end << ": " << first_error(c);
        const Lut lut = bake(c);
        for (float x : lut.data) ASSERT_TRUE(std::isfinite(x)) << end;
        c.scene_distance_min = c.scene_distance_max = end == 0.001 ? std::nextafter(0.001, 0.0)
                                                                   : std::nextafter(1e4, 1e5);
        EXPECT_NE(first_error(c).find("0 or 0.001 <= scene-distance-"), std::string::npos) << first_error(c);
    }
    // Values the ranges refuse reach bake() before its validation: derived without overflow, then refused.
    for (auto [near, far, view] : {std::array<double, 3>{0.5, INFINITY, 80}, std::array<double, 3>{0.5, 3, NAN},
                                   std::array<double, 3>{1e-300, 1e300, 80}}) {
        c = showroom();
        c.scene_distance_min = near;
        c.scene_distance_max = far;
        c.scene_view_angle_max = view;
        EXPECT_THROW(bake(c), InvalidConfigError) << near << " " << far << " " << view;
    }
    c = showroom();
    c.scene_view_angle_max = 0.5;
    EXPECT_NE(first_error(c).find(
                  "--scene-view-angle-max = 0.5 is not allowed: must be 1 <= scene-view-angle-max <= 90"),
              std::string::npos)
        << first_error(c);
}

// The camera as a field of view and an image height: the pixel angle is the centre pixel's, the
// angle between the rays through its two edges (computed here from the rays, not the formula);
// with distances the base texel follows it; the pair is both or neither, and a pixel angle of its
// own beside it is refused unless it is the derived one; the LUT's header re-bakes to itself.
TEST(Scene, TheCameraGivesThePixelAngle) {
    for (auto [fov, height] :
         {std::pair{40.0, 1080}, std::pair{90.0, 720}, std::pair{5.0, 4000}, std::pair{120.0, 20}}) {
        BakeConfig c = showroom();
        c.scene_fov = fov;
        c.scene_image_height = height;
        ASSERT_TRUE(validate(c).empty()) << fov << " " << height << ": " << validate(c).front();
        // The rays through the centre pixel's edges, ±½ pixel on an image plane at distance 1.
        const double half = std::tan(fov * M_PI / 360) / height;
        // The angle between (−half, 0, 1) and (half, 0, 1): atan2(|a × b|, a · b).
        const double edge_angle = std::atan2(2 * half, 1 - half * half) * 180 / M_PI * 60;  // arcmin
        const BakeConfig derived = scene_bake_config(c);
        EXPECT_NEAR(derived.pixel_angle, edge_angle, 1e-9 * edge_angle) << fov << " " << height;
        EXPECT_NEAR(derived.base_texel, c.scene_distance_min * 1e3 * derived.pixel_angle / 60 * M_PI / 180, 1e-12);
    }
    BakeConfig c = showroom();
    c.scene_fov = 40;
    c.scene_image_height = 1080;
    const Lut lut = bake(c);
    EXPECT_EQ(lut.config.pixel_angle, camera_pixel_angle(40, 1080));
    EXPECT_TRUE(validate(lut.config).empty()) << "the header's configuration re-bakes";
    EXPECT_TRUE(config_differences(scene_bake_config(config_from_toml(to_toml(lut.config))), lut.config).empty());
    auto first_error = [](const BakeConfig& b) {
        const auto errors = validate(b);
        return errors.empty() ? std::string() : errors.front();
    };
    c.scene_image_height = 0;
    EXPECT_NE(first_error(c).find("--scene-fov = 40 and --scene-image-height = 0 are not allowed: give both"),
              std::string::npos)
        << first_error(c);
    c.scene_image_height = 1080;
    c.pixel_angle = 2;
    EXPECT_NE(first_error(c).find("--pixel-angle = 2 is not allowed with --scene-fov = 40 and "
                                  "--scene-image-height = 1080: the camera derives pixel-angle = 2.317"),
              std::string::npos)
        << first_error(c);
    EXPECT_THROW(bake(c), InvalidConfigError);
    c.pixel_angle = 1;
    c.scene_fov = 0.005;
    EXPECT_NE(first_error(c).find("--scene-fov = 0.005 is not allowed: must be 0 or 0.01 <= scene-fov"),
              std::string::npos)
        << first_error(c);
}

// The source as a preset: each sets the source diameter (and through it the bake's disk
// integration), the LUT's header records both and re-bakes to itself, and a diameter of its own
// beside a preset is refused unless it is the preset's, by the library and the CLI.
TEST(Scene, TheSourcePresetGivesTheSourceDiameter) {
    for (auto [preset, diameter] :
         {std::pair{"clear-sun", 0.533}, std::pair{"hazy", 5.0}, std::pair{"overcast", 20.0}}) {
        BakeConfig c = showroom();
        c.scene_source = preset;
        ASSERT_TRUE(validate(c).empty()) << preset << ": " << validate(c).front();
        EXPECT_EQ(scene_bake_config(c).source_diameter, diameter) << preset;
    }
    EXPECT_EQ(scene_bake_config(showroom()).source_diameter, BakeConfig{}.source_diameter) << "none: as given";
    BakeConfig c = showroom();
    c.scene_source = "hazy";
    const Lut lut = bake(c);
    EXPECT_EQ(lut.config.source_diameter, 5.0);
    EXPECT_NE(lut.source_method.find("disk"), std::string::npos) << lut.source_method;
    EXPECT_TRUE(validate(lut.config).empty()) << "the header's configuration re-bakes";
    EXPECT_EQ(bake(lut.config).data, lut.data);
    BakeConfig given = showroom();
    given.source_diameter = 5;
    EXPECT_EQ(bake(given).data, lut.data) << "the preset is the diameter, nothing else";
    c.source_diameter = 3;
    ASSERT_FALSE(validate(c).empty());
    EXPECT_NE(validate(c).front().find("--source-diameter = 3 is not allowed with --scene-source = hazy: the preset "
                                       "derives source-diameter = 5; give one or the other"),
              std::string::npos)
        << validate(c).front();
    EXPECT_THROW(bake(c), InvalidConfigError);
    const std::string dir = test::make_temp_dir("scene-source");
    const auto bad = test::run_command(test::cli_path() + " bake -q --scene-source cloudy -o " + dir + "/a.exr");
    EXPECT_EQ(bad.exit_code, 2);
    EXPECT_NE(bad.err.find("cloudy"), std::string::npos) << bad.err;
    EXPECT_NE(bad.err.find("none, clear-sun, hazy, overcast"), std::string::npos) << bad.err;
    EXPECT_FALSE(fs::exists(dir + "/a.exr"));
    fs::remove_all(dir);
}

// The check draws its points in the scene's domain only, and a search over a smaller domain (a
// hood under a high sun, seen from up to 60°) needs no more texels than over the whole hemisphere.
TEST(Scene, TheLookupsAreMeasuredInTheScenesDomain) {
    BakeConfig c = showroom();
    c.scene_light_angle_max = 40;
    c.scene_view_angle_max = 60;
    const Lut lut = bake(c);
    const LookupCheck check = check_lookup(lut, 3000, 1);
    for (const LookupPoint& p : check.points) {
        ASSERT_LE(std::acos(p.l[2]) * 180 / M_PI, 40 + 1e-9);
        ASSERT_LE(std::acos(p.v[2]) * 180 / M_PI, 60 + 1e-9);
    }
    // And reaches the domain's edges: toward grazing means toward them.
    double light_seen = 0, view_seen = 0;
    for (const LookupPoint& p : check.points) {
        light_seen = std::max(light_seen, std::acos(p.l[2]) * 180 / M_PI);
        view_seen = std::max(view_seen, std::acos(p.v[2]) * 180 / M_PI);
    }
    EXPECT_GT(light_seen, 39.5);
    EXPECT_GT(view_seen, 59.5);

    // The CLI check takes the LUT's domain, states it, and takes another one on request.
    const std::string dir = test::make_temp_dir("scene");
    write_lut(dir + "/lut.exr", lut);
    const auto own = test::run_command(test::cli_path() + " check " + dir + "/lut.exr --samples 300");
    EXPECT_EQ(own.exit_code, 0) << own.err;
    EXPECT_NE(own.out.find("domain: light up to 40 deg and view up to 60 deg"), std::string::npos) << own.out;
    const auto bad = test::run_command(test::cli_path() + " check " + dir + "/lut.exr --light-angle-max 95");
    EXPECT_EQ(bad.exit_code, 2);
    EXPECT_NE(bad.err.find("--light-angle-max = 95 is not allowed: must be 1 <= light-angle-max <= 90"),
              std::string::npos)
        << bad.err;
    fs::remove_all(dir);

    BakeConfig whole = showroom(), hood = c;
    whole.theta_h_res = hood.theta_h_res = 64;
    whole.theta_d_res = hood.theta_d_res = 16;
    whole.phi_d_res = hood.phi_d_res = 8;
    whole.interp_tolerance = hood.interp_tolerance = 0.02;
    const Lut a = bake(whole), b = bake(hood);
    std::cout << "whole hemisphere: " << a.resolution_search << "\nhood: " << b.resolution_search << "\n";
    EXPECT_LE(b.texels_per_level(), a.texels_per_level());
    EXPECT_NE(b.resolution_search.find("in the scene's domain (light up to 40, view up to 60 degrees)"),
              std::string::npos);
    const GridFigure figure = grid_figure(check_lookup(b, 30000, 7));
    EXPECT_LE(figure.worst, 0.02);
    EXPECT_GT(b.config.phi_d_res, 1) << "the hood needs phi_d at 2 %";
}

// A scene seen and lit near the normal (a roof from above in a high sun, light and view within 20°)
// does not need φ_d at 2 %: the search drops it (one texel), says so, and the LUT meets the
// tolerance over 30000 fresh points.
TEST(Scene, TheSearchDropsPhiDWhereTheSceneDoesNotNeedIt) {
    BakeConfig c = showroom();
    c.theta_h_res = 64;
    c.theta_d_res = 16;
    c.phi_d_res = 8;
    c.scene_light_angle_max = c.scene_view_angle_max = 20;
    c.interp_tolerance = 0.02;
    ResolutionSearch search;
    const Lut lut = bake_to_interp_tolerance(c, {}, nullptr, &search);
    std::cout << lut.resolution_search << "\n";
    EXPECT_TRUE(search.phi_d_dropped);
    EXPECT_EQ(lut.config.phi_d_res, 1);
    EXPECT_NE(lut.resolution_search.find("phi_d dropped"), std::string::npos);
    EXPECT_LE(grid_figure(check_lookup(lut, 30000, 7)).worst, 0.02);
}

// The scene's angles cut the axes to the pairs they allow and no more: every pair within them
// lies inside (random pairs, and the extreme pairs on the bounds' edges, where the axes' last
// nodes stand), a pair half a degree beyond in the extreme directions lies outside and is flagged,
// the whole hemisphere is never flagged, and the cut LUT's lookups meet the default's figure in
// its domain, against the model at exact directions (the check's reference covers the hemisphere).
TEST(Scene, TheScenesAnglesCutTheAxesToThePairsTheyAllow) {
    BakeConfig c = showroom();
    c.scene_light_angle_max = 40;
    c.scene_view_angle_max = 60;
    const double n = c.resin_index;
    const double half = (std::asin(std::sin(40 * M_PI / 180) / n) + std::asin(std::sin(60 * M_PI / 180) / n)) / 2;
    const AxisDomain cut = axis_domain(c);
    EXPECT_DOUBLE_EQ(cut.theta_h_max, half);
    EXPECT_DOUBLE_EQ(cut.theta_d_air_max, std::asin(n * std::sin(half)));
    const AxisDomain whole = axis_domain(BakeConfig{});
    EXPECT_EQ(whole.theta_h_max, std::asin(1 / n));
    EXPECT_EQ(whole.theta_d_air_max, M_PI / 2);
    std::cout << "light <= 40, view <= 60 deg: theta_h' <= " << cut.theta_h_max * 180 / M_PI << " deg (of "
              << whole.theta_h_max * 180 / M_PI << "), theta_d air <= " << cut.theta_d_air_max * 180 / M_PI
              << " deg (of 90)\n";

    BakeConfig every_angle = showroom();
    every_angle.scene_view_angle_max = 90;
    const Lut lut = bake(c), full = bake(every_angle);
    const LutSampler sampler(lut), hemisphere(full);
    auto direction = [](double theta_deg, double phi, double d[3]) {
        const double t = theta_deg * M_PI / 180;
        d[0] = std::sin(t) * std::cos(phi), d[1] = std::sin(t) * std::sin(phi), d[2] = std::cos(t);
    };
    const test::CounterRng rng(11);
    int inside = 0, beyond = 0, flagged_beyond = 0;
    for (uint32_t i = 0; i < 20000; ++i) {
        double l[3], v[3];
        const double tl = 89.9 * rng.uniform(1, i, 0), tv = 89.9 * rng.uniform(1, i, 1);
        direction(tl, 2 * M_PI * rng.uniform(1, i, 2), l);
        direction(tv, 2 * M_PI * rng.uniform(1, i, 3), v);
        ASSERT_FALSE(hemisphere.outside_domain(l, v)) << tl << ", " << tv;
        const bool flagged = sampler.outside_domain(l, v);
        ASSERT_EQ(sampler.lookup(l, v, 0).outside_domain, flagged);
        if (tl <= 40 && tv <= 60) {
            ++inside;
            ASSERT_FALSE(flagged) << "light " << tl << ", view " << tv << " deg";
        } else {
            ++beyond;
            flagged_beyond += flagged;
        }
    }
    std::cout << inside << " random pairs inside, none flagged; " << flagged_beyond << " of " << beyond
              << " beyond flagged (the others beyond still fall within the axes' box)\n";
    EXPECT_GT(flagged_beyond, beyond / 10);
    // The extreme pairs: light and view at their bounds in one azimuth (the largest θ_h') and in
    // opposite ones (the largest θ_d'), then each half a degree beyond.
    for (double phi : {0.0, M_PI}) {
        double l[3], v[3];
        direction(40, 0, l);
        direction(60, phi, v);
        EXPECT_FALSE(sampler.outside_domain(l, v)) << phi;
        direction(40.5, 0, l);
        direction(60.5, phi, v);
        EXPECT_TRUE(sampler.outside_domain(l, v)) << phi;
    }
    // inspect states the cut axes and the domain.
    const std::string dir = test::make_temp_dir("scene-cut");
    write_lut(dir + "/cut.exr", lut);
    const auto inspect = test::run_command(test::cli_path() + " inspect " + dir + "/cut.exr");
    EXPECT_EQ(inspect.exit_code, 0) << inspect.err;
    EXPECT_NE(inspect.out.find("theta_h' = 30.32 deg u^"), std::string::npos) << inspect.out;
    EXPECT_NE(inspect.out.find("theta_d' = asin(sin(49.22 deg u) / 1.5)"), std::string::npos) << inspect.out;
    EXPECT_NE(inspect.out.find("domain: light up to 40 deg, view up to 60 deg"), std::string::npos) << inspect.out;
    fs::remove_all(dir);
    const GridFigure own = grid_figure(check_lookup(lut, 30000, 7));
    const GridFigure reference = grid_figure(check_lookup(full, 30000, 7, 0, 0, 40, 60));
    std::cout << "lookup figure in the domain: cut " << own.worst << ", whole hemisphere's LUT " << reference.worst
              << " (the same grid)\n";
    EXPECT_LE(own.worst, reference.worst);
}

}  // namespace
