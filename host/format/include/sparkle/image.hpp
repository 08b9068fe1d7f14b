// SPDX-License-Identifier: Apache-2.0
// Rendered images on disk: a linear float RGB OpenEXR and an 8-bit sRGB PNG (libpng), written
// together and atomically as the LUT is (each staged in full beside its target, synced, then
// renamed; a failure leaves every target as it was).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace sparkle {

struct RgbImage {
    int width = 0, height = 0;
    std::vector<float> rgb;  // row-major from the top row, 3 floats a pixel
};

// Writes `linear` to `exr_path` (FLOAT R, G, B, ZIP) and, unless `png_path` is empty, `display`
// (width·height·3 bytes, sRGB-encoded) to `png_path`. Both are staged before either is renamed.
// Throws std::runtime_error naming the file on any failure (nothing is then changed).
void write_images(const std::string& exr_path, const RgbImage& linear, const std::string& png_path,
                  const std::vector<uint8_t>& display);

// The linear image of an EXR file written by write_images (its R, G, B channels).
RgbImage read_exr_image(const std::string& path);

}  // namespace sparkle
