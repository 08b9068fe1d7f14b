// SPDX-License-Identifier: Apache-2.0
// shaders/sparkle_lut.glsl run for real: its spk_shade in an OpenGL 4.5 fragment shader, in a
// headless EGL context (Mesa's llvmpipe on a machine without a GPU, the GPU's driver where there is
// one), with the textures uploaded from a `sparkle export` folder exactly as docs/lut-format.md §7
// and §13 tell an engine. Each pixel of the pass reads its shading inputs (the directions, the
// footprint, the surface position: what an engine's G-buffer holds) from a storage buffer and
// writes spk_shade's delta, so that the GLSL and the reference consumer shade the same pixels.
#pragma once
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace sparkle {

// One pixel's shading inputs (docs/lut-format.md §8): l, v unit in the local frame (normal +z),
// the half vector in the object's frame (any length), the footprint Σ in mm², the surface position
// in mm.
struct ShadeInput {
    float l[3], v[3];
    float half_object[3];
    float footprint = 0;
    float surface_mm[2];
};

// The context could not be made, the textures not read or the shader not compiled: the message
// says which and why (the EGL or GL error, the compiler's log).
struct GlslError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

// shaders/sparkle_lut.glsl as this build compiled it in.
const char* embedded_glsl_source();

class GlslShader {
public:
    // `shader_source`: the text of shaders/sparkle_lut.glsl; `export_folder`: what `sparkle
    // export` wrote (sparkle_textures.json and its EXR files, float or half as the JSON says);
    // `exact_filter`: define SPK_LUT_EXACT_FILTER (float bilinear weights, as the consumer).
    GlslShader(const std::string& shader_source, const std::string& export_folder, bool exact_filter);
    ~GlslShader();
    GlslShader(const GlslShader&) = delete;
    GlslShader& operator=(const GlslShader&) = delete;

    // spk_shade's delta (RGB) for each input, as a width × height pass (width · height ≥ the
    // inputs; the rest of the pass is empty); `seconds` (if given): the pass's draw to glFinish.
    // `output` 1, 2 and 3 (four floats a pixel) are diagnostics: spk_lookup at the level spk_shade
    // picks, (mean.RGB, N), (q₀, q₁₀, q₁₉, the level) and (1 outside the LUT's domain else 0, N,
    // the level, 0).
    std::vector<float> shade(const std::vector<ShadeInput>& inputs, int width, int height, unsigned seed,
                             double* seconds = nullptr, int output = 0);
    // GL_RENDERER and GL_VERSION of the context.
    std::string renderer() const;

private:
    struct State;
    std::unique_ptr<State> state_;
};

}  // namespace sparkle
