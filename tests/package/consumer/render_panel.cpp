// SPDX-License-Identifier: Apache-2.0
// Renders a small panel from a LUT through sparkle::render and writes it as an EXR and a PNG.
#include <cstdio>

#include "sparkle/render.hpp"

int main(int argc, char** argv) {
    if (argc != 3) return 2;
    const sparkle::LutSampler sampler(sparkle::read_lut(argv[1]));
    sparkle::RenderScene scene;
    scene.object = "panel";
    scene.object_size = 2;
    scene.width = 32;
    scene.height = 24;
    std::vector<uint8_t> mask;
    const sparkle::RgbImage image = sparkle::SceneRenderer(sampler, scene).render({}, &mask);
    const std::string exr = std::string(argv[2]) + ".exr", png = std::string(argv[2]) + ".png";
    sparkle::write_images(exr, image, png, sparkle::tone_map(image, mask, 0).rgb);
    size_t object = 0;
    for (uint8_t m : mask) object += m != 0;
    std::printf("rendered %d x %d, %zu pixels on the panel\n", image.width, image.height, object);
    return object > 0 ? 0 : 1;
}
