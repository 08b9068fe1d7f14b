// SPDX-License-Identifier: Apache-2.0
// Engine-ready textures from a LUT (docs/lut-format.md §7, "Uploading the atlas", and §13,
// "Importing into an engine"): the four four-channel texture arrays of texels and the shape law's
// texture array and the light table's texture that shaders/sparkle_lut.glsl and
// shaders/sparkle_lut.hlsl sample, one OpenEXR
// file per texture, the texels' in float or in half where the error half adds stays within a
// tolerance, and a JSON file of what the shader needs.
#pragma once
#include <array>
#include <atomic>
#include <string>
#include <vector>

#include "sparkle/lut.hpp"

namespace sparkle {

// One engine texture: four LUT channels (indices into channel_names(); -1 = a constant 0).
struct EngineTexture {
    const char* name;  // file stem: "np0", "mean", "sparkle", "var"
    std::array<int, 4> channels;
};
// The §7 packing: 0 (N, P0, shape, 0), 1 mean.RGB, 2 sparkle.RGB, 3 var.RGB.
const std::vector<EngineTexture>& engine_textures();
// The shape law's texture (always float: 5 layers, quantiles 4m … 4m + 3 in layer m).
constexpr const char* kLawFile = "law.exr";
// The light table's texture (float, nodes × 1: τ₁, τ₂ in R, G).
constexpr const char* kLightFile = "light.exr";
constexpr int kLawLayers = 5;

// How much storing a LUT channel as a half float would change it, over every texel:
//   "relative"      |half(x) − x| / |x| (N, mean, sparkle, var: the drawn sparkle's count,
//                   brightness and spread scale with them; 0 stays 0), infinite where half overflows;
//   "absolute"      |half(x) − x| (P0, a probability);
//   "of the law's column step"  |half(x) − x| / coordinate_step (the shape coordinate: where it
//                   falls between the shape law's columns);
//   "of the spread" |half(x) − x| / (q(0.9) − q(0.1)) of the texel (the quantiles: the unit of
//                   --tolerance, docs/accuracy.md); relative where the spread is 0.
struct HalfError {
    std::string channel;
    std::string measure;
    double max_error = 0;  // the worst texel's error
    size_t texel = 0;      // the worst texel (Lut::texel_index order)
    float value = 0;       // its value
};
std::vector<HalfError> half_errors(const Lut& lut, const EngineTexture& texture);

enum class TextureStorage { Auto, Float, Half };

struct ExportOptions {
    TextureStorage storage = TextureStorage::Auto;  // Auto: half per texture where it meets `tolerance`
    double tolerance = -1;                          // the largest half error allowed; < 0: the LUT's own --tolerance
    bool split_layers = false;                      // also one file per layer, DIR/layers/NAME_LLL.exr (importers that
                                                    // build an array from 2D textures, e.g. Unreal)
    std::string source;                             // the LUT's path, recorded in the JSON
    const std::atomic<bool>* cancel = nullptr;
};

struct ExportedTexture {
    std::string name, file;
    bool half = false;
    bool half_allowed = false;  // every channel's half error within the tolerance
    std::vector<HalfError> errors;
};

struct ExportReport {
    std::string folder, json_file;
    double tolerance = 0;
    int layers = 0, width = 0, height = 0;  // per texture: width × (layers · height) pixels
    std::vector<ExportedTexture> textures;
    size_t files = 0;  // files written, JSON included
};

// Writes the textures and `sparkle_textures.json` into `folder` (created if missing; its parent
// must exist). Every file is first written in full to a temporary in the folder, and only when all
// are complete are they renamed into place: on any error (a full disk, a cancel, a texture that
// --storage half cannot store within the tolerance) no file of the folder is changed. Files of the
// folder that the export does not write (an engine's .meta files) are kept. Throws
// std::runtime_error (std::invalid_argument for options), LutWriteCancelled.
ExportReport export_engine_textures(const Lut& lut, const std::string& folder, const ExportOptions& options = {});

// The JSON file's name in the export folder.
constexpr const char* kExportJsonName = "sparkle_textures.json";

}  // namespace sparkle
