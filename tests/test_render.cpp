// SPDX-License-Identifier: Apache-2.0
// `sparkle render` (issue 12, point 1): the pixels' footprints from ray differentials against the
// closed form of a pinhole camera's pixel (solid angle × distance² / cos θ_v), the sparkle term's
// mean against zero over many pixels (the recipe redistributes the flake light, §8 step 7), the
// tone map's stated curve, and the CLI: both images written, bit-identical to the library's
// render, bad input refused with nothing written and nothing overwritten.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "sparkle/baker.hpp"
#include "sparkle/render.hpp"
#include "test_support.hpp"

using namespace sparkle;
namespace fs = std::filesystem;

namespace {

const LutSampler& default_sampler() {
    static const LutSampler sampler(bake(BakeConfig{}));
    return sampler;
}

// The closed form: a pixel of a pinhole camera subtends Ω = (2 tan(fov/2) / height)² · c³, c the
// cosine between its ray and the optical axis; on a plane at distance t seen at cos θ_v its
// footprint is Ω t² / cos θ_v.
double closed_form_footprint_mm2(const RenderScene& scene, const PixelSample& s) {
    double forward[3], to_p[3];
    for (int k = 0; k < 3; ++k) {
        forward[k] = scene.camera_target[k] - scene.camera_position[k];
        to_p[k] = s.position[k] - scene.camera_position[k];
    }
    const double fl = std::sqrt(forward[0] * forward[0] + forward[1] * forward[1] + forward[2] * forward[2]);
    const double c = (forward[0] * to_p[0] + forward[1] * to_p[1] + forward[2] * to_p[2]) / (fl * s.t);
    const double side = 2 * std::tan(scene.fov * M_PI / 360) / scene.height;
    return 1e6 * side * side * c * c * c * s.t * s.t / s.v[2];
}

}  // namespace

// Every hit pixel of a 96 × 72 image of each object: the ray differentials' footprint against the
// closed form, including the 1/cos θ_v stretch toward a silhouette, down to cos θ_v = 0.1 (measured
// at most 0.035 % panel, 0.16 % sphere, 0.15 % cylinder: the central differences' second-order
// error; one-pixel forward differences were 3.6 %, 8.9 % and 8.4 % off).
TEST(Render, FootprintsFromRayDifferentialsMatchThePinholeClosedForm) {
    for (const char* object : {"panel", "sphere", "cylinder"}) {
        RenderScene scene;
        scene.object = object;
        scene.object_size = std::string(object) == "panel" ? 4 : 0.3;
        scene.width = 96;
        scene.height = 72;
        const SceneRenderer renderer(default_sampler(), scene);
        size_t hits = 0;
        double worst = 0, most_stretched = 1;
        for (int y = 0; y < scene.height; ++y)
            for (int x = 0; x < scene.width; ++x) {
                const PixelSample s = renderer.sample(x, y);
                if (!s.hit || s.v[2] < 0.1) continue;
                ++hits;
                const double expected = closed_form_footprint_mm2(scene, s);
                worst = std::max(worst, std::abs(s.footprint_mm2 / expected - 1));
                most_stretched = std::min(most_stretched, s.v[2]);
            }
        EXPECT_GT(hits, 500u) << object;
        EXPECT_LE(worst, 0.005) << object;
        if (std::string(object) != "panel") EXPECT_LT(most_stretched, 0.2) << object << ": reaches the silhouette";
    }
}

// The sparkle term redistributes the flake light: over a panel's pixels its mean is zero within
// 4 standard errors of the pixels' mean (the standard error doubled: neighbouring pixels can share
// a cell), and the radiance is the sum of its parts (measured over 29600 pixels, 41 % of them
// with a sparkle: 2.3·10⁻⁴ against a standard error of 1.6·10⁻⁴ and a flake mean of 0.022; with
// the recipe's draw at the pixel's own footprint, docs/lut-format.md §8 step 5).
TEST(Render, TheSparkleTermAveragesToZeroOverThePanel) {
    RenderScene scene;
    scene.object = "panel";
    scene.object_size = 3;
    scene.camera_position = {0, -1.2, 1.0};
    scene.camera_target = {0, 0, 0};
    scene.sun_azimuth = -90;
    scene.sun_elevation = 50;
    scene.width = 200;
    scene.height = 150;
    const SceneRenderer renderer(default_sampler(), scene);
    double sum = 0, sum2 = 0, mean_sum = 0;
    size_t n = 0, lit = 0;
    for (int y = 0; y < scene.height; ++y)
        for (int x = 0; x < scene.width; ++x) {
            const PixelSample s = renderer.sample(x, y);
            if (!s.hit) continue;
            for (int k = 0; k < 3; ++k) ASSERT_DOUBLE_EQ(s.radiance[k], s.regular[k] + s.flake_mean[k] + s.sparkle[k]);
            ++n;
            sum += s.sparkle[1];
            sum2 += s.sparkle[1] * s.sparkle[1];
            mean_sum += s.flake_mean[1];
            lit += s.sparkle[1] > 0;
        }
    ASSERT_GT(n, 20000u);
    EXPECT_GT(lit, n / 50) << "sparkles are drawn";
    const double mean = sum / n, se = std::sqrt((sum2 / n - mean * mean) / n);
    EXPECT_LE(std::abs(mean), 4 * 2 * se) << "mean sparkle term " << mean << " against the flake mean " << mean_sum / n;
    EXPECT_LT(std::abs(mean), 0.1 * mean_sum / n);
}

// The display curve as stated: the object's median luminance at 0.18 through the filmic fit and
// sRGB; far brighter pixels (sparkles) at 255; exposure doubles the scale per EV.
TEST(Render, ToneMapIsTheStatedCurve) {
    RgbImage image;
    image.width = 3;
    image.height = 1;
    image.rgb = {0.5f, 0.5f, 0.5f, 0.5f, 0.5f, 0.5f, 500.0f, 500.0f, 500.0f};
    const std::vector<uint8_t> mask = {1, 1, 1};
    const DisplayImage d = tone_map(image, mask, 0);
    EXPECT_NEAR(d.scale, 0.18 / 0.5, 1e-9);
    const double x = 0.18, film = x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14);
    EXPECT_EQ(d.rgb[0], uint8_t(std::lround((1.055 * std::pow(film, 1 / 2.4) - 0.055) * 255)));
    EXPECT_EQ(d.rgb[6], 255);
    EXPECT_NEAR(tone_map(image, mask, 1).scale, 2 * d.scale, 1e-12);
    EXPECT_EQ(tone_map(image, mask, 1, 3).scale, 6) << "a given scale, then the exposure";
}

TEST(Render, CliWritesBothImagesAsTheLibraryRendersThem) {
    const std::string dir = test::make_temp_dir("render");
    const std::string lut = dir + "/lut.exr";
    write_lut(lut, default_sampler().lut());
    {
        std::ofstream scene(dir + "/scene.toml");
        scene << "object = \"sphere\"\nwidth = 80\nheight = 60\nfov = 50\n";
    }
    const std::string cli = test::cli_path() + " render '" + lut + "' ";
    test::CommandResult r = test::run_command(cli + "-q --scene '" + dir + "/scene.toml' --fov 35 -o '" + dir +
                                              "/a.exr'");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    ASSERT_TRUE(fs::exists(dir + "/a.png"));
    std::ifstream png(dir + "/a.png", std::ios::binary);
    char signature[8] = {};
    png.read(signature, 8);
    EXPECT_EQ(std::string(signature + 1, 3), "PNG");
    // The same scene through the library: the file's pixels bit for bit (the command line's fov
    // over the file's).
    RenderScene scene;
    scene.object = "sphere";
    scene.width = 80;
    scene.height = 60;
    scene.fov = 35;
    const RgbImage expected = SceneRenderer(default_sampler(), scene).render({1});
    const RgbImage got = read_exr_image(dir + "/a.exr");
    ASSERT_EQ(got.width, 80);
    ASSERT_EQ(got.height, 60);
    EXPECT_EQ(got.rgb, expected.rgb);

    // --png none: the EXR alone.
    r = test::run_command(cli + "-q --width 8 --height 6 --png none -o '" + dir + "/b.exr'");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(fs::exists(dir + "/b.exr"));
    EXPECT_FALSE(fs::exists(dir + "/b.png"));
    std::filesystem::remove_all(dir);
}

TEST(Render, BadInputIsRefusedAndNothingIsWrittenOrOverwritten) {
    const std::string dir = test::make_temp_dir("render-bad");
    const std::string lut = dir + "/lut.exr";
    write_lut(lut, default_sampler().lut());
    const std::string cli = test::cli_path() + " render '" + lut + "' -q ";
    struct Case {
        std::string args, message;
    };
    {
        std::ofstream scene(dir + "/unknown.toml");
        scene << "object = \"panel\"\nzoom = 2\n";
    }
    fs::create_directory(dir + "/folder.png");
    const std::vector<Case> cases = {
        {"--fov 0", "--fov = 0 is not allowed: 0.01 <= fov <= 170 (degrees)"},
        {"--object torus", "--object = \"torus\" is not allowed: one of panel, sphere, cylinder"},
        {"--sky-radiance 1 -1 1", "--sky-radiance = 1 -1 1 is not allowed: 0 <= sky-radiance <= 1e+06, each of 3"},
        {"--object sphere --camera-position 0 0 0.3", "--camera-position is inside the sphere"},
        {"--camera-position 0 0 2 --camera-target 0 0 0", "--camera-target is straight above or below"},
        {"--scene '" + dir + "/unknown.toml'", "--scene = " + dir + "/unknown.toml: unknown key \"zoom\""},
        {"--png '" + dir + "/folder.png'", "--png = " + dir + "/folder.png is a folder"},
    };
    // An existing output stays as it was.
    {
        std::ofstream keep(dir + "/out.exr");
        keep << "keep";
    }
    for (const Case& c : cases) {
        test::CommandResult r = test::run_command(cli + c.args + " -o '" + dir + "/out.exr'");
        EXPECT_EQ(r.exit_code, 2) << c.args;
        EXPECT_NE(r.err.find("sparkle render: error: " + c.message), std::string::npos) << c.args << "\n" << r.err;
        std::ifstream keep(dir + "/out.exr");
        std::string text((std::istreambuf_iterator<char>(keep)), std::istreambuf_iterator<char>());
        EXPECT_EQ(text, "keep") << c.args;
        EXPECT_FALSE(fs::exists(dir + "/out.png")) << c.args;
    }
    test::CommandResult missing = test::run_command(test::cli_path() + " render '" + dir + "/none.exr' -q -o '" + dir +
                                                    "/x.exr'");
    EXPECT_EQ(missing.exit_code, 2);
    EXPECT_FALSE(fs::exists(dir + "/x.exr"));
    std::filesystem::remove_all(dir);
}
