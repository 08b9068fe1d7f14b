// SPDX-License-Identifier: Apache-2.0
// Bake configuration: every parameter of a bake, its default (a silver metallic in sunlight close
// to docs/model.md §9), its allowed range, and one spelling shared by the CLI option (--key) and
// the TOML configuration key (key = value).
#pragma once
#include <array>
#include <string>
#include <vector>

namespace sparkle {

struct BakeConfig {
    // Paint
    double flake_density = 16000.0;                   // flakes per mm² of paint (D·H)
    double diameter_mean = 15.0;                      // µm
    double diameter_spread = 3.0;                     // µm, standard deviation of the diameter
    double tilt_spread = 12.0;                        // degrees, σ of the 2-D normal flake tilt
    double layer_thickness = 15.0;                    // µm, H
    double resin_index = 1.5;                         // n
    std::string flake_kind = "metal";                 // metal | interference
    std::array<double, 3> metal_n{1.49, 0.96, 0.62};  // aluminium at 650, 550, 450 nm
    std::array<double, 3> metal_k{7.82, 6.69, 5.47};
    double film_index = 2.5;           // interference flake: film index (TiO₂-like)
    double film_thickness = 160.0;     // nm
    std::string occlusion = "shared";  // shared | independent (docs/model.md §4)
    // Light
    double source_diameter = 0.533;  // degrees (the sun)
    // Grid
    int theta_h_res = 64;
    int theta_d_res = 16;
    int phi_d_res = 8;
    int levels = 10;
    double base_texel = 0.1;          // mm, side of a level-0 texel's square footprint
    double pixel_angle = 1.0;         // arcmin, camera pixel angle used to state level distances
    std::string precision = "float";  // float | double
    double tolerance = 0.01;          // worst stored-quantile error allowed of an approximate sum law
    // Scene: what the LUT will be seen at (scene_bake_config). Distances in m: both 0 (off), or the
    // camera's nearest and farthest distance, from which (with pixel_angle) the bake derives
    // base_texel and levels. The largest angles of the light and of the view from the paint normal
    // that the scene shows cut the LUT's angular axes to the pairs they allow (axis_domain, lut.hpp)
    // and bound the domain over which --interp-tolerance and `sparkle check` measure the lookups.
    double scene_distance_min = 0, scene_distance_max = 0;
    double scene_light_angle_max = 90, scene_view_angle_max = 90;
    // The camera as a field of view and an image height instead of pixel_angle: both 0 (off), or
    // the vertical field of view (degrees) and the image's height (pixels), from which
    // scene_bake_config derives pixel_angle, the centre pixel's angle 2·atan(tan(fov/2)/height).
    double scene_fov = 0;
    int scene_image_height = 0;
    // The sky as a preset instead of source_diameter: none (off), clear-sun (the sun's 0.533°
    // disk), hazy (a 5° disk: the sun with its circumsolar aureole, the field a pyrheliometer counts
    // as direct sun) or overcast (a 20° disk, examples/light-overcast.toml); scene_bake_config sets
    // source_diameter from it.
    std::string scene_source = "none";
    // > 0: the bake chooses theta-h-res, theta-d-res and phi-d-res so that the lookup check's 99th
    // percentiles below 85° (N, mean, var, quantiles) meet it (resolution_search.hpp); 0: the grid as given.
    double interp_tolerance = 0;
};

enum class ParamType { Real, Integer, Choice, Triplet };

struct ParamSpec {
    const char* key;
    ParamType type;
    const char* group;  // Paint, Light, Grid, Numerics
    const char* unit;
    const char* help;
    double lo, hi;  // allowed range of a number (each element of a triplet)
    bool lo_inclusive, hi_inclusive;
    std::vector<std::string> choices;
    // Where lo is an inclusive 0: 0 itself is allowed, and any other value must be at least this
    // (0 here: no such gap). Values between would not bake (diameter-spread) or are subnormal.
    double min_nonzero = 0;
    double BakeConfig::*real_field = nullptr;
    int BakeConfig::*int_field = nullptr;
    std::string BakeConfig::*text_field = nullptr;
    std::array<double, 3> BakeConfig::*triplet_field = nullptr;
};

// The configuration a bake uses: with scene-fov and scene-image-height set, pixel_angle =
// 2·atan(tan(fov/2)/height) (the centre pixel's, in arcmin); with scene-source set,
// source_diameter = scene_source_diameter(scene_source); with scene distances set,
// base_texel = d_min·(pixel angle), so that level 0 is a pixel's footprint at d_min seen along the
// normal, and the fewest levels whose last footprint holds a pixel's at d_max seen at
// min(scene_view_angle_max, 85°) (the 1/cos θ_v stretch); otherwise `config` itself. validate()
// refuses a scene beside other levels, base-texel, pixel-angle or source-diameter.
BakeConfig scene_bake_config(const BakeConfig& config);
double camera_pixel_angle(double fov_deg, int image_height);  // arcmin
double scene_source_diameter(const std::string& preset);      // degrees; 0 for none
constexpr double kSceneStretchAngleMax = 85;

// Every parameter, in the order of the documentation.
const std::vector<ParamSpec>& param_specs();

// The range a parameter allows, as a user reads it: "0 < tilt-spread < 90 (degrees)".
std::string allowed_range(const ParamSpec& spec);

// One message per invalid parameter, each naming the option, its value and what is allowed.
std::vector<std::string> validate(const BakeConfig& config);

// The full effective configuration as TOML text that `sparkle bake --config` reads back.
std::string to_toml(const BakeConfig& config);

// Shortest decimal text that reads back to the same double.
std::string format_number(double value);

// The keys whose values differ between two configurations, each as "key: A vs B" (reals compared
// exactly); empty when they are the same configuration.
std::vector<std::string> config_differences(const BakeConfig& a, const BakeConfig& b);

// "" when to_toml(config) reads back (config_from_toml) to exactly `config`; otherwise what does
// not, naming the key. A LUT's header must read back to the configuration it was baked with.
std::string toml_round_trip_problem(const BakeConfig& config);

// Parses TOML configuration text (the spelling of to_toml and of `sparkle bake --config`) over
// `base`; the keys it sets are appended to `keys`. Throws std::invalid_argument for an unknown,
// repeated or sectioned key or a malformed value.
BakeConfig config_from_toml(const std::string& text, const BakeConfig& base = BakeConfig{},
                            std::vector<std::string>* keys = nullptr);

}  // namespace sparkle
