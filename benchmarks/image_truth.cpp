// SPDX-License-Identifier: Apache-2.0
// The LUT's images against the explicit-flake ground truth (issue 12, point 3; docs/rendering.md
// "Against explicit flakes"): the default paint baked for the sun and for an overcast sky (a 20°
// disk), the cylinder of scripts/render_gallery.sh seen by a 1920 × 1080 camera (40°) from 0.5 m,
// 3 m and 12 m; a window of each frame rendered by the reference consumer from the LUT and by
// render_flake_truth from a fixed paint of explicit flakes. Prints, per case and band of the view
// angle, the flakes' mean luminance (and its standard error), their standard deviation, bright
// pixels (above 4× the truth's mean) per cm² and the two-sample KS distance; writes each case's
// window side by side (LUT left, truth right, one display scale, magnified to ~480 pixels a side)
// as OUT/CASE.png and OUT/CASE.exr.
// Usage: image_truth OUT_DIR [SCALE]   SCALE (default 1) multiplies every window's pixel count.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "sparkle/baker.hpp"
#include "sparkle/flake_truth.hpp"

using namespace sparkle;

namespace {

struct Case {
    const char* name;
    bool overcast;
    double distance;    // m, from the target
    int width, height;  // the window, centred on the frame
    int disc_points;    // 64 in sun (P0 matters), 16 under overcast (P0 is 0; thousands of sparkles a pixel)
};

// A window of the LUT's render: the same pixels as the truth's.
RgbImage lut_window(const SceneRenderer& renderer, const std::array<int, 4>& w) {
    RgbImage image;
    image.width = w[2];
    image.height = w[3];
    image.rgb.resize(size_t(w[2]) * w[3] * 3);
    for_each_row(w[3], {}, [&](int row) {
        for (int col = 0; col < w[2]; ++col) {
            const PixelSample s = renderer.sample(w[0] + col, w[1] + row);
            for (int k = 0; k < 3; ++k) image.rgb[3 * (size_t(row) * w[2] + col) + k] = float(s.radiance[k]);
        }
    });
    return image;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc < 2) {
        std::fprintf(stderr, "usage: image_truth OUT_DIR [SCALE]\n");
        return 2;
    }
    const std::string out = argv[1];
    const double scale = argc > 2 ? std::max(0.01, std::atof(argv[2])) : 1.0;
    std::filesystem::create_directories(out);
    BakeConfig sun_config, overcast_config;
    overcast_config.source_diameter = 20;
    const LutSampler sun(bake(sun_config)), overcast(bake(overcast_config));
    const Case cases[] = {
        {"sun-near", false, 0.5, 480, 272, 64}, {"sun-mid", false, 3, 480, 272, 64},
        {"sun-far", false, 12, 240, 96, 64},    {"overcast-near", true, 0.5, 192, 108, 16},
        {"overcast-mid", true, 3, 64, 40, 16},  {"overcast-far", true, 12, 16, 12, 16},
    };
    std::printf("| case | footprint (mm², median) | θ_v | pixels | flakes' mean: LUT | truth, resin top | ± SE | "
                "truth, clear coat | sd: LUT | truth | dark: LUT | truth | bright /cm²: LUT | truth | ± SE | KS D | D, "
                "shape | D at 0.1 %% |\n");
    std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for (const Case& c : cases) {
        RenderScene scene;
        scene.width = 1920;
        scene.height = 1080;
        const double n = std::sqrt(1 + 0.04);
        scene.camera_position = {0, -c.distance / n, 0.3 + c.distance * 0.2 / n};
        scene.camera_target = {0, 0, 0.3};
        if (c.overcast) {
            scene.sun_elevation = 65;
            scene.sun_azimuth = -60;
            scene.sky_radiance = {0.06, 0.06, 0.065};
        }
        const int w = std::max(2, int(std::lround(c.width * std::sqrt(scale))));
        const int h = std::max(2, int(std::lround(c.height * std::sqrt(scale))));
        const std::array<int, 4> window = {(scene.width - w) / 2, (scene.height - h) / 2, w, h};
        const LutSampler& sampler = c.overcast ? overcast : sun;
        const SceneRenderer renderer(sampler, scene);
        // The truth twice: the flake layer's top the resin surface, and under a clear coat
        // (the parts of tilted flakes sticking out of the layer block): the model does not resolve
        // which, and its mean lies between the two (docs/accuracy.md).
        FlakeTruthOptions options;
        options.window = window;
        options.disc_points = c.disc_points;
        options.seed = 7;
        const auto start = std::chrono::steady_clock::now();
        const FlakeTruthImage truth = render_flake_truth(renderer, sampler.lut().config, options);
        const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        options.clear_coat = 0.02;  // above the largest flake radius (16.5 µm): as thick as any
        const FlakeTruthImage coated = render_flake_truth(renderer, sampler.lut().config, options);
        const std::vector<double> edges = {0, 30, 45, 60, 75, 90};
        const std::vector<BandComparison> bands = compare_with_lut(renderer, truth, window, edges);
        const std::vector<BandComparison> coated_bands = compare_with_lut(renderer, coated, window, edges);
        for (size_t k = 0; k < bands.size(); ++k) {
            const BandComparison& b = bands[k];
            if (b.pixels < 16) continue;
            std::printf(
                "| %s | %.3g | %.0f–%.0f° | %ld | %.4g | %.4g | %.2g | %.4g | %.3g | %.3g | %.3f | %.3f | %.3g | "
                "%.3g | %.2g | %.3f | %.3f | %.3f |\n",
                c.name, b.footprint_mm2, b.theta_lo, b.theta_hi, b.pixels, b.mean_lut, b.mean_truth, b.mean_se,
                coated_bands[k].mean_truth, b.sd_lut, b.sd_truth, b.dark_lut, b.dark_truth, b.bright_lut,
                b.bright_truth, b.bright_se, b.ks, b.ks_shape, b.ks_critical);
        }
        std::fprintf(stderr,
                     "%s: window %d x %d at (%d, %d): %ld candidates, %ld sparkles (clear coat: %ld), largest cone "
                     "fraction %.3f, truncated %ld, %.1f s a truth\n",
                     c.name, w, h, window[0], window[1], truth.candidates, truth.sparkle_total, coated.sparkle_total,
                     std::max(truth.largest_cone_fraction, coated.largest_cone_fraction),
                     truth.truncated + coated.truncated, seconds);
        // Side by side, magnified by nearest neighbour to about 480 pixels a side, one display scale
        // (the LUT window's automatic one).
        const RgbImage lut = lut_window(renderer, window);
        const int zoom = std::max(1, 480 / w);
        RgbImage pair;
        pair.width = 2 * w * zoom + zoom;
        pair.height = h * zoom;
        pair.rgb.assign(size_t(pair.width) * pair.height * 3, 0.0f);
        for (int y = 0; y < pair.height; ++y)
            for (int x = 0; x < pair.width; ++x) {
                const int half = x / (w * zoom + zoom);
                const int sx = (x - half * (w * zoom + zoom)) / zoom, sy = y / zoom;
                if (sx >= w) continue;  // the gap between the two
                const RgbImage& from = half ? truth.radiance : lut;
                for (int k = 0; k < 3; ++k)
                    pair.rgb[3 * (size_t(y) * pair.width + x) + k] = from.rgb[3 * (size_t(sy) * w + sx) + k];
            }
        const DisplayImage lut_display = tone_map(lut, truth.mask, 0);
        const DisplayImage display = tone_map(pair, std::vector<uint8_t>(size_t(pair.width) * pair.height, 1), 0,
                                              lut_display.scale);
        write_images(out + "/" + c.name + ".exr", pair, out + "/" + c.name + ".png", display.rgb);
    }
    return 0;
}
