// SPDX-License-Identifier: Apache-2.0
// `sparkle render`: one scene rendered from a LUT by the reference consumer (LutSampler::shade,
// docs/lut-format.md §8), per pixel, on every core: a painted object (a flat panel, a sphere or a
// cylinder lying along x, the curvature that sweeps the sparkle band across a car body), a pinhole
// camera whose pixels' footprints on the paint come from ray differentials, the LUT's source as
// the sun, a uniform sky, and the paint's regular part. The linear radiance goes to an EXR; a
// display PNG shows it through a stated exposure and filmic tone map.
#pragma once
#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "sparkle/consumer.hpp"
#include "sparkle/glsl_shader.hpp"
#include "sparkle/image.hpp"

namespace sparkle {

// Every key is also an option of `sparkle render` (--key value) and a key of its --scene TOML.
// World frame: z up, the ground z = 0; lengths in metres, angles in degrees.
struct RenderScene {
    std::string object = "cylinder";  // panel | sphere | cylinder
    double object_size = 0.3;         // panel: side; sphere, cylinder: radius
    double object_length = 1.2;       // cylinder: its length along x
    std::array<double, 3> camera_position{0.0, -1.6, 0.9};
    std::array<double, 3> camera_target{0.0, 0.0, 0.3};
    double fov = 40;  // vertical field of view
    int width = 960, height = 540;
    double sun_elevation = 30, sun_azimuth = -70;            // the LUT's source: above the horizon, from +x toward +y
    double sun_irradiance = 1;                               // E⊥: the source's irradiance at normal incidence
    std::array<double, 3> sky_radiance{0.02, 0.025, 0.035};  // uniform above the horizon, per unit E⊥
    std::array<double, 3> ground_albedo{0.15, 0.15, 0.15};   // lit by the sun and the sky, seen below the horizon
    std::array<double, 3> base_colour{0.02, 0.02, 0.022};    // the paint's diffuse albedo under the flakes
    std::string coat = "on";                                 // on | off: the resin surface's mirror reflection
    double exposure = 0;                                     // EV added to the display scale (display PNG only)
    double display_scale = 0;  // the display's scale k of linear radiance; 0: automatic (tone_map)
    int seed = 1;              // the paint's seed of the sparkle hash (docs/lut-format.md §8)
};

enum class SceneParamType { Real, Integer, Choice, Triplet };
struct SceneParamSpec {
    const char* key;
    SceneParamType type;
    const char* unit;
    const char* help;
    double lo, hi;  // inclusive; each element of a triplet
    std::vector<std::string> choices;
    double RenderScene::*real_field = nullptr;
    int RenderScene::*int_field = nullptr;
    std::string RenderScene::*text_field = nullptr;
    std::array<double, 3> RenderScene::*triplet_field = nullptr;
};
const std::vector<SceneParamSpec>& scene_param_specs();

// One message per invalid key, naming the option, its value and what is allowed; also a camera at
// its target, a sun below the horizon, or a camera inside the object.
std::vector<std::string> validate(const RenderScene& scene);
// Parses a scene TOML over `base` (the keys it sets appended to `keys`); throws
// std::invalid_argument for an unknown or repeated key or a malformed value.
RenderScene scene_from_toml(const std::string& text, const RenderScene& base = RenderScene{},
                            std::vector<std::string>* keys = nullptr);
std::string to_toml(const RenderScene& scene);

// What a pixel sees (for tests and for the ground truth of issue 12): the hit, its surface frame
// and position, the footprint from ray differentials, and the radiance's parts.
struct PixelSample {
    bool hit = false;
    double t = 0;          // distance along the ray, m
    double position[3]{};  // world, m
    double normal[3]{};    // world
    double tangent[3]{}, bitangent[3]{};
    double surface_mm[2]{};       // the object's parameterisation (docs/lut-format.md §8 step 4)
    double footprint_mm2 = 0;     // |∂p/∂x × ∂p/∂y| of the pixel, mm²
    double surface_dx_mm[2]{};    // ∂p/∂x and ∂p/∂y in surface_mm's coordinates: the footprint's
    double surface_dy_mm[2]{};    // edges on the paint (its tangent and bitangent parts)
    double l[3]{}, v[3]{};        // local (normal +z) directions to the sun and to the eye
    double half_object[3]{};      // their sum in the object's frame (world): the draw's direction key
    double irradiance = 0;        // E: the source's part above the horizon (lut-format §8 step 7)
    double regular[3]{};          // base colour and coat
    double flake_mean[3]{};       // E·mean.RGB
    double sparkle[3]{};          // E·(drawn sum − mean.RGB)
    double radiance[3]{};         // regular + flake_mean + sparkle (or the background where no hit)
    bool outside_domain = false;  // the pair lies beyond a scene-cut LUT's angles (TexelStats)
};

struct RenderOptions {
    int threads = 0;                            // 0: every core
    const std::atomic<bool>* cancel = nullptr;  // checked per row: RenderCancelled
    std::function<void(double)> progress;       // the share of rows done, from one thread at a time
};
struct RenderCancelled : std::runtime_error {
    RenderCancelled() : std::runtime_error("the render was cancelled") {}
};

// fn(y) for every row of `height`, rows spread over options.threads; the progress after each row,
// from one thread at a time; RenderCancelled once `options.cancel` is set (checked per row).
void for_each_row(int height, const RenderOptions& options, const std::function<void(int)>& fn);

class SceneRenderer {
public:
    // Throws std::invalid_argument for a scene validate() refuses.
    SceneRenderer(const LutSampler& sampler, RenderScene scene);
    // The pixel (x, y) from the top left, through its centre; without its sparkle term (sparkle
    // 0) unless `with_sparkle`.
    PixelSample sample(int x, int y, bool with_sparkle = true) const;
    // Every pixel; `object_mask` (if given): 1 where the pixel sees the object, 2 where it does and
    // its (light, view) pair lies beyond the LUT's angular domain (PixelSample::outside_domain), 0
    // elsewhere.
    RgbImage render(const RenderOptions& options = {}, std::vector<uint8_t>* object_mask = nullptr) const;
    const RenderScene& scene() const { return scene_; }

    // The exact inverse of a sample's surface parameterisation: the point of the object's surface
    // at `surface_mm` and its frame (tangent, bitangent, normal), as sample() gives them at a hit.
    // False where surface_mm lies off the object (beyond the panel or the cylinder's ends).
    bool surface_point(const double surface_mm[2], double position[3], double tangent[3], double bitangent[3],
                       double normal[3]) const;
    // Where a world point projects on the image (pixel coordinates from the top left; a pixel's
    // centre at x + ½); false behind the camera.
    bool project(const double world[3], double& px, double& py) const;
    const double* eye() const { return eye_; }
    const double* sun() const { return sun_; }                   // unit vector to the source's centre
    double source_radius() const { return source_radius_; }      // rad
    double source_radiance() const { return source_radiance_; }  // L_src, per unit E⊥

private:
    bool intersect(const double origin[3], const double dir[3], double& t, double normal[3]) const;
    void ray(double px, double py, double dir[3]) const;
    const LutSampler& sampler_;
    RenderScene scene_;
    double eye_[3], forward_[3], right_[3], up_[3], tan_half_;
    double sun_[3], source_radius_, source_radiance_;
};

// A pixel's shading inputs as an engine's G-buffer holds them (float), for GlslShader::shade.
ShadeInput shade_input(const PixelSample& s);

// The same image with the sparkle term shaded by shaders/sparkle_lut.glsl (`shader`, the LUT's
// export uploaded as an engine uploads it) instead of the reference consumer: the rest of each
// pixel from the CPU, then one fragment pass over the lit object pixels' inputs in float.
// `pass_seconds` (if given): the GLSL pass's time. Throws GlslError as GlslShader::shade does.
RgbImage render_glsl(const SceneRenderer& renderer, GlslShader& shader, const RenderOptions& options = {},
                     std::vector<uint8_t>* object_mask = nullptr, double* pass_seconds = nullptr);

// The display image: every pixel's linear radiance × 2^exposure × k, k = `scale` if > 0, else
// 0.18 / the median luminance (Rec. 709 Y) of the pixels that see the object (of every pixel where
// none does), then
// the ACES filmic curve fitted by Narkowicz (2015), x(2.51x + 0.03) / (x(2.43x + 0.59) + 0.14),
// per channel, then the sRGB transfer function, 8 bits. Sparkles far above the paint saturate to
// white points instead of being clipped away with the paint around them.
struct DisplayImage {
    std::vector<uint8_t> rgb;
    double scale = 0;  // k·2^exposure
};
DisplayImage tone_map(const RgbImage& linear, const std::vector<uint8_t>& object_mask, double exposure,
                      double scale = 0);

}  // namespace sparkle
