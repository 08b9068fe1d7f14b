// SPDX-License-Identifier: Apache-2.0
// The cost of a 1920 × 1080 frame's sparkle shading (issue 12, point 6): the default scene's
// object pixels, their inputs from the reference renderer, shaded by shaders/sparkle_lut.glsl in
// the headless EGL pass (GlslShader; llvmpipe without a GPU) and by the reference consumer on every
// core (LutSampler::shade), RUNS times each, alternating. Prints one line per path: median, min,
// max of the shading alone (the GLSL: the draw to glFinish; the consumer: the threads' work).
// Usage: glsl_frame SHADER_FILE [RUNS]   (benchmarks/run.sh passes shaders/sparkle_lut.glsl)
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <unistd.h>

#include "sparkle/baker.hpp"
#include "sparkle/export.hpp"
#include "sparkle/glsl_shader.hpp"
#include "sparkle/render.hpp"

using namespace sparkle;

int main(int argc, char** argv) {
    if (argc < 2) {
        std::fprintf(stderr, "usage: glsl_frame SHADER_FILE [RUNS]\n");
        return 2;
    }
    const int runs = argc > 2 ? std::max(1, std::atoi(argv[2])) : 5;
    std::ifstream in(argv[1]);
    std::ostringstream source;
    source << in.rdbuf();
    const LutSampler sampler(bake(BakeConfig{}));
    const std::string folder = std::filesystem::temp_directory_path() /
                               ("sparkle-glsl-frame-" + std::to_string(getpid()));
    export_engine_textures(sampler.lut(), folder);
    RenderScene scene;
    scene.width = 1920;
    scene.height = 1080;
    const SceneRenderer renderer(sampler, scene);
    std::vector<ShadeInput> inputs;
    for (int y = 0; y < scene.height; ++y)
        for (int x = 0; x < scene.width; ++x) {
            const PixelSample s = renderer.sample(x, y);
            if (!s.hit || !(s.irradiance > 0)) continue;
            inputs.push_back(shade_input(s));
        }
    GlslShader shader(source.str(), folder, false);
    std::filesystem::remove_all(folder);
    const int width = 1920, height = int((inputs.size() + width - 1) / width);
    std::vector<double> glsl, cpu;
    const unsigned threads = std::max(1u, std::thread::hardware_concurrency());
    for (int r = 0; r < runs; ++r) {
        double t = 0;
        shader.shade(inputs, width, height, 1, &t);
        glsl.push_back(t);
        const auto start = std::chrono::steady_clock::now();
        std::atomic<size_t> next{0};
        std::vector<float> out(inputs.size() * 3);
        auto work = [&] {
            for (size_t i; (i = next.fetch_add(4096)) < inputs.size();)
                for (size_t j = i; j < std::min(inputs.size(), i + 4096); ++j) {
                    const ShadeInput& p = inputs[j];
                    const double l[3] = {p.l[0], p.l[1], p.l[2]}, v[3] = {p.v[0], p.v[1], p.v[2]};
                    const double h[3] = {p.half_object[0], p.half_object[1], p.half_object[2]};
                    double d[3];
                    sampler.shade(l, v, h, p.footprint, p.surface_mm[0], p.surface_mm[1], 1, d);
                    for (int k = 0; k < 3; ++k) out[3 * j + k] = float(d[k]);
                }
        };
        std::vector<std::thread> pool;
        for (unsigned k = 1; k < threads; ++k) pool.emplace_back(work);
        work();
        for (auto& th : pool) th.join();
        cpu.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    }
    auto line = [&](const char* what, std::vector<double> t) {
        std::sort(t.begin(), t.end());
        const double median = t.size() % 2 ? t[t.size() / 2] : (t[t.size() / 2 - 1] + t[t.size() / 2]) / 2;
        std::printf("%s|%.4f|%.4f|%.4f\n", what, median, t.front(), t.back());
    };
    std::printf("pixels|%zu\nrenderer|%s\n", inputs.size(), shader.renderer().c_str());
    line("glsl", glsl);
    line("consumer", cpu);
    return 0;
}
