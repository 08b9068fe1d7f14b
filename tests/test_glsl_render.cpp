// SPDX-License-Identifier: Apache-2.0
// shaders/sparkle_lut.glsl run for real (issue 12, point 2): the default scene of `sparkle render`
// shaded by spk_shade in an OpenGL 4.5 fragment shader through headless EGL (Mesa's llvmpipe here),
// the textures uploaded from a `sparkle export` folder as docs/lut-format.md tells an engine,
// against the reference consumer (LutSampler::shade) at the same pixels with the same inputs.
// A context that cannot be made fails the test with the reason: it is not skipped.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "sparkle/baker.hpp"
#include "sparkle/export.hpp"
#include "sparkle/glsl_shader.hpp"
#include "sparkle/lut.hpp"
#include "sparkle/render.hpp"
#include "test_support.hpp"

using namespace sparkle;

namespace {

std::string shader_source() {
    std::ifstream in(test::source_dir() + "/shaders/sparkle_lut.glsl");
    std::ostringstream text;
    text << in.rdbuf();
    return text.str();
}

struct Pixels {
    std::vector<ShadeInput> inputs;
    std::vector<double> cpu_delta, cpu_mean;  // RGB each
    std::vector<char> cpu_outside;            // LutSampler::outside_domain
};

// The default scene's lit object pixels at 320 × 180; the consumer's delta from the same float
// inputs the shader gets.
Pixels scene_pixels(const LutSampler& sampler) {
    RenderScene scene;
    scene.width = 320;
    scene.height = 180;
    const SceneRenderer renderer(sampler, scene);
    Pixels px;
    for (int y = 0; y < scene.height; ++y)
        for (int x = 0; x < scene.width; ++x) {
            const PixelSample s = renderer.sample(x, y);
            if (!s.hit || !(s.irradiance > 0)) continue;
            const ShadeInput in = shade_input(s);
            const double l[3] = {in.l[0], in.l[1], in.l[2]}, v[3] = {in.v[0], in.v[1], in.v[2]};
            const double h[3] = {in.half_object[0], in.half_object[1], in.half_object[2]};
            double delta[3];
            sampler.shade(l, v, h, in.footprint, in.surface_mm[0], in.surface_mm[1], uint32_t(scene.seed), delta);
            const TexelStats stats = sampler.lookup(l, v, 0);
            px.inputs.push_back(in);
            px.cpu_outside.push_back(sampler.outside_domain(l, v));
            for (int k = 0; k < 3; ++k) {
                px.cpu_delta.push_back(delta[k]);
                px.cpu_mean.push_back(stats.mean[k]);
            }
        }
    return px;
}

struct Comparison {
    size_t pixels = 0, sparkles = 0, differing = 0;
    double worst = 0;  // the largest |Δ_glsl − Δ_cpu| / (|Δ_cpu| + mean) over the agreeing pixels
};

// A pixel differs where any channel is off by more than `tolerance` of |Δ_cpu| + mean (a sparkle
// drawn in one and not the other, or another level picked: the float ties of §11). Measured on
// llvmpipe: float textures and the exact filter, 2 of 17944 pixels beyond 10⁻³, the others within
// 5.4·10⁻⁴; the export's default storage and the hardware filter, none beyond 2 %, the others within
// 0.27 % (before the shader took asin and acos through atan: 1358 beyond 10⁻³, docs/lut-format.md §4).
Comparison compare(const Pixels& px, const std::vector<float>& glsl, double tolerance) {
    Comparison c;
    c.pixels = px.inputs.size();
    for (size_t i = 0; i < c.pixels; ++i) {
        double off = 0;
        bool sparkle = false;
        for (int k = 0; k < 3; ++k) {
            const double cpu = px.cpu_delta[3 * i + k], mean = px.cpu_mean[3 * i + k];
            off = std::max(off, std::abs(glsl[3 * i + k] - cpu) / (std::abs(cpu) + mean + 1e-30));
            sparkle = sparkle || cpu + mean > 0;
        }
        c.sparkles += sparkle;
        if (off > tolerance) ++c.differing;
        else c.worst = std::max(c.worst, off);
    }
    return c;
}

}  // namespace

TEST(GlslRender, TheShaderShadesTheSceneAsTheReferenceConsumer) {
    const LutSampler sampler(bake(BakeConfig{}));
    const Pixels px = scene_pixels(sampler);
    ASSERT_GT(px.inputs.size(), 15000u);
    const int width = 256, height = int((px.inputs.size() + width - 1) / width);
    const std::string dir = test::make_temp_dir("glsl-render");
    const std::string source = shader_source();
    ASSERT_FALSE(source.empty());

    // 1. Float textures and the exact filter (float bilinear weights, as the consumer): the same
    //    recipe in float against double.
    ExportOptions float_export;
    float_export.storage = TextureStorage::Float;
    export_engine_textures(sampler.lut(), dir + "/float", float_export);
    std::vector<float> exact;
    {
        std::unique_ptr<GlslShader> shader;
        try {
            shader = std::make_unique<GlslShader>(source, dir + "/float", true);
        } catch (const GlslError& e) {
            FAIL() << "the GLSL could not be run: " << e.what();
        }
        std::cout << "GLSL context: " << shader->renderer() << "\n";
        exact = shader->shade(px.inputs, width, height, 1);
    }
    const Comparison a = compare(px, exact, 1e-3);
    std::cout << "exact filter, float textures: " << a.pixels << " pixels, " << a.sparkles << " with a sparkle, "
              << a.differing << " differ by more than 1e-3 of |delta| + mean; the others within " << a.worst << "\n";
    EXPECT_GT(a.sparkles, a.pixels / 20) << "the scene has sparkles to compare";
    EXPECT_LE(a.worst, 1e-3);
    EXPECT_LE(a.differing, a.pixels / 2000) << "at most 0.05 % of the pixels in another cell, level or draw";

    // 2. As an engine uploads them: the export's default storage (half where it meets the LUT's
    //    tolerance) and the hardware bilinear filter.
    export_engine_textures(sampler.lut(), dir + "/engine");
    std::vector<float> engine;
    {
        GlslShader shader(source, dir + "/engine", false);
        engine = shader.shade(px.inputs, width, height, 1);
    }
    const Comparison b = compare(px, engine, 0.02);
    std::cout << "hardware filter, default storage: " << b.differing << " of " << b.pixels
              << " differ by more than 2 % of |delta| + mean; the others within " << b.worst << "\n";
    EXPECT_LE(b.differing, b.pixels / 1000) << "at most 0.1 % of the pixels";
    std::filesystem::remove_all(dir);
}

// A LUT whose axes the scene's angles cut (docs/lut-format.md §3): the shader reads the ranges from
// the export's JSON and shades the scene as the consumer, and flags the pixels beyond the domain
// (output 3) where the consumer does (both beyond 10⁻³ of an axis); a pair at that margin within
// float rounding may be flagged by one and not the other (measured: none of 17944).
TEST(GlslRender, AScenesCutLutShadesAndFlagsAsTheConsumer) {
    BakeConfig c;
    c.scene_light_angle_max = 65;
    c.scene_view_angle_max = 50;
    const LutSampler sampler(bake(c));
    const Pixels px = scene_pixels(sampler);
    const int width = 256, height = int((px.inputs.size() + width - 1) / width);
    const std::string dir = test::make_temp_dir("glsl-cut");
    ExportOptions float_export;
    float_export.storage = TextureStorage::Float;
    export_engine_textures(sampler.lut(), dir + "/float", float_export);
    std::vector<float> delta, flags;
    try {
        GlslShader shader(shader_source(), dir + "/float", true);
        delta = shader.shade(px.inputs, width, height, 1);
        flags = shader.shade(px.inputs, width, height, 1, nullptr, 3);
    } catch (const GlslError& e) {
        FAIL() << "the GLSL could not be run: " << e.what();
    }
    size_t outside = 0, disagree = 0;
    for (size_t i = 0; i < px.inputs.size(); ++i) {
        outside += px.cpu_outside[i];
        disagree += (flags[4 * i] > 0.5f) != bool(px.cpu_outside[i]);
    }
    const Comparison a = compare(px, delta, 1e-3);
    std::cout << "cut to light <= 65, view <= 50 deg: " << a.pixels << " pixels, " << outside
              << " beyond the domain (consumer), the GLSL's flag disagrees on " << disagree << "; " << a.differing
              << " differ by more than 1e-3 of |delta| + mean, the others within " << a.worst << "\n";
    EXPECT_GT(outside, a.pixels / 50) << "the scene looks beyond the domain";
    EXPECT_LT(outside, a.pixels / 2);
    EXPECT_LE(disagree, a.pixels / 2000);
    EXPECT_LE(a.worst, 1e-3);
    EXPECT_LE(a.differing, a.pixels / 2000);
    std::filesystem::remove_all(dir);
}

// `sparkle render --backend glsl`: the same scene with the sparkle term from the compiled-in GLSL,
// the LUT exported with the default storage and sampled by the hardware filter, as an engine
// does: the image as the consumer's but for the few pixels another cell, level or draw decides;
// and through the CLI, which says which GL it ran on and refuses a backend it does not have.
TEST(GlslRender, TheGlslBackendRendersTheConsumersImage) {
    const LutSampler sampler(bake(BakeConfig{}));
    RenderScene scene;
    scene.width = 320;
    scene.height = 180;
    const SceneRenderer renderer(sampler, scene);
    std::vector<uint8_t> mask;
    const RgbImage cpu = renderer.render({}, &mask);
    const std::string dir = test::make_temp_dir("glsl-backend");
    export_engine_textures(sampler.lut(), dir + "/lut");
    RgbImage gpu;
    double pass = 0;
    try {
        GlslShader shader(embedded_glsl_source(), dir + "/lut", false);
        gpu = render_glsl(renderer, shader, {}, nullptr, &pass);
    } catch (const GlslError& e) {
        FAIL() << "the GLSL could not be run: " << e.what();
    }
    ASSERT_EQ(gpu.rgb.size(), cpu.rgb.size());
    size_t object = 0, differ = 0;
    double worst = 0;
    for (size_t i = 0; i < mask.size(); ++i) {
        if (!mask[i]) {
            for (int k = 0; k < 3; ++k) ASSERT_EQ(gpu.rgb[3 * i + k], cpu.rgb[3 * i + k]) << "background " << i;
            continue;
        }
        ++object;
        double off = 0;
        for (int k = 0; k < 3; ++k)
            off = std::max(off,
                           std::abs(double(gpu.rgb[3 * i + k]) - cpu.rgb[3 * i + k]) / (cpu.rgb[3 * i + k] + 1e-30));
        if (off > 0.02) ++differ;
        else worst = std::max(worst, off);
    }
    std::cout << "--backend glsl against the consumer: " << differ << " of " << object
              << " object pixels differ by more than 2 %, the others within " << worst << " (the pass " << pass
              << " s)\n";
    EXPECT_GT(object, 15000u);
    EXPECT_LE(differ, object / 1000);
    EXPECT_LE(worst, 0.02);

    const std::string lut_path = dir + "/lut.exr";
    write_lut(lut_path, sampler.lut());
    std::filesystem::create_directories(dir + "/scratch");
    const auto run = test::run_command("TMPDIR=" + dir + "/scratch " + test::cli_path() + " render " + lut_path +
                                       " --backend glsl --width 64 --height 36 -o " + dir + "/g.exr --png none --json");
    ASSERT_EQ(run.exit_code, 0) << run.err;
    EXPECT_TRUE(std::filesystem::is_empty(dir + "/scratch")) << "the exported textures are removed after the render";
    EXPECT_NE(run.out.find("\"backend\": \"glsl\""), std::string::npos) << run.out;
    EXPECT_NE(run.out.find("OpenGL 4."), std::string::npos) << run.out;
    EXPECT_TRUE(std::filesystem::exists(dir + "/g.exr"));
    const auto bad = test::run_command(test::cli_path() + " render " + lut_path + " --backend vulkan -o " + dir +
                                       "/v.exr");
    EXPECT_EQ(bad.exit_code, 2);
    EXPECT_NE(bad.err.find("--backend: vulkan not in {consumer,glsl,flakes}"), std::string::npos) << bad.err;
    EXPECT_FALSE(std::filesystem::exists(dir + "/v.exr"));
    // No folder for the textures: a clear error, nothing written.
    const auto no_tmp = test::run_command("TMPDIR=" + dir + "/missing " + test::cli_path() + " render " + lut_path +
                                          " --backend glsl --width 64 --height 36 -o " + dir + "/t.exr");
    EXPECT_EQ(no_tmp.exit_code, 2);
    EXPECT_NE(no_tmp.err.find("--backend glsl: cannot make a folder for the textures in " + dir + "/missing (TMPDIR)"),
              std::string::npos)
        << no_tmp.err;
    EXPECT_FALSE(std::filesystem::exists(dir + "/t.exr"));
    std::filesystem::remove_all(dir);
}
