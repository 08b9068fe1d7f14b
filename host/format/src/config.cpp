// SPDX-License-Identifier: Apache-2.0
#include "sparkle/config.hpp"

#include <toml++/toml.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <limits>
#include <sstream>

namespace sparkle {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

ParamSpec real(const char* key, const char* group, const char* unit, const char* help, double lo, double hi,
               bool lo_inc, bool hi_inc, double BakeConfig::*field) {
    ParamSpec s{key, ParamType::Real, group, unit, help, lo, hi, lo_inc, hi_inc, {}};
    s.real_field = field;
    return s;
}
ParamSpec integer(const char* key, const char* group, const char* help, int lo, int hi, int BakeConfig::*field) {
    ParamSpec s{key, ParamType::Integer, group, "", help, double(lo), double(hi), true, true, {}};
    s.int_field = field;
    return s;
}
ParamSpec choice(const char* key, const char* group, const char* help, std::vector<std::string> choices,
                 std::string BakeConfig::*field) {
    ParamSpec s{key, ParamType::Choice, group, "", help, 0, 0, true, true, std::move(choices)};
    s.text_field = field;
    return s;
}
ParamSpec triplet(const char* key, const char* group, const char* help, double lo, double hi,
                  std::array<double, 3> BakeConfig::*field) {
    ParamSpec s{key, ParamType::Triplet, group, "", help, lo, hi, true, true, {}};
    s.triplet_field = field;
    return s;
}

// Gives a spec with lo = 0 inclusive a gap: 0, or at least `min_nonzero`.
ParamSpec zero_or_from(ParamSpec s, double min_nonzero) {
    s.min_nonzero = min_nonzero;
    return s;
}

bool in_range(const ParamSpec& s, double x) {
    if (!std::isfinite(x)) return false;
    if (s.min_nonzero > 0 && x != 0 && std::fabs(x) < s.min_nonzero) return false;
    bool lo_ok = s.lo_inclusive ? x >= s.lo : x > s.lo;
    bool hi_ok = s.hi_inclusive ? x <= s.hi : x < s.hi;
    return lo_ok && hi_ok;
}

}  // namespace

const std::vector<ParamSpec>& param_specs() {
    using C = BakeConfig;
    static const std::vector<ParamSpec> specs = {
        real("flake-density", "Paint", "flakes/mm²", "flakes per unit paint surface (D·H)", 1e-12, 1e9, true, true,
             &C::flake_density),
        real("diameter-mean", "Paint", "µm", "mean flake diameter", 0.1, 1000, true, true, &C::diameter_mean),
        zero_or_from(real("diameter-spread", "Paint", "µm", "standard deviation of the flake diameter", 0, 1000, true,
                          true, &C::diameter_spread),
                     1e-3),
        real("tilt-spread", "Paint", "degrees", "σ of the flake tilt (2-D normal law of normals)", 0.01, 90, true,
             false, &C::tilt_spread),
        real("layer-thickness", "Paint", "µm", "thickness H of the flake layer", 0.01, 10000, true, true,
             &C::layer_thickness),
        real("resin-index", "Paint", "", "refractive index n of the resin", 1.0001, 3, true, true, &C::resin_index),
        choice("flake-kind", "Paint",
               "metal: opaque flake with a complex index per RGB; interference: lossless thin film",
               {"metal", "interference"}, &C::flake_kind),
        zero_or_from(triplet("metal-n", "Paint", "real part of the metal's index at 650, 550, 450 nm", 0, 100,
                             &C::metal_n),
                     1e-6),
        zero_or_from(triplet("metal-k", "Paint", "imaginary part of the metal's index at 650, 550, 450 nm", 0, 100,
                             &C::metal_k),
                     1e-6),
        real("film-index", "Paint", "", "index of an interference flake's film (> resin-index)", 1, 5, false, true,
             &C::film_index),
        real("film-thickness", "Paint", "nm", "thickness of an interference flake's film", 0.1, 5000, true, true,
             &C::film_thickness),
        choice("occlusion", "Paint",
               "shared: the way in and the way out to a flake are blocked by the same occluding flakes "
               "(docs/model.md section 4); independent: attenuated independently (Ershov et al. 1999)",
               {"shared", "independent"}, &C::occlusion),
        real("source-diameter", "Light", "degrees", "angular diameter of the light source", 0.001, 180, true, false,
             &C::source_diameter),
        integer("theta-h-res", "Grid", "texels along the warped half angle θ_h", 2, 1024, &C::theta_h_res),
        integer("theta-d-res", "Grid", "texels along the difference angle θ_d", 2, 1024, &C::theta_d_res),
        integer("phi-d-res", "Grid", "texels along the difference azimuth φ_d", 1, 1024, &C::phi_d_res),
        integer("levels", "Grid", "distance levels (footprint ×4, distance ×2 per level)", 1, 24, &C::levels),
        real("base-texel", "Grid", "mm", "side of a level-0 texel's square footprint", 1e-4, 1e4, true, true,
             &C::base_texel),
        real("pixel-angle", "Grid", "arcmin", "camera pixel angle used to state each level's distance", 0.001, 600,
             true, true, &C::pixel_angle),
        choice("precision", "Numerics", "kernel arithmetic (double needs cl_khr_fp64)", {"float", "double"},
               &C::precision),
        real("tolerance", "Numerics", "",
             "largest quantile error of the sum's law, as a fraction of its 0.1-0.9 spread, "
             "allowed for the approximate laws (Cornish-Fisher, Gaussian) that replace the exact "
             "table per texel, and for the table's own interpolation (docs/accuracy.md); from 0.001, "
             "about the exact lattice's own resolution",
             0.001, 1, true, false, &C::tolerance),
        zero_or_from(real("scene-distance-min", "Scene", "m",
                          "nearest camera distance of the scene: with scene-distance-max, the bake derives "
                          "base-texel and levels from them and pixel-angle (0: off)",
                          0, 1e4, true, true, &C::scene_distance_min),
                     0.001),
        zero_or_from(real("scene-distance-max", "Scene", "m", "farthest camera distance of the scene (0: off)", 0, 1e4,
                          true, true, &C::scene_distance_max),
                     0.001),
        real("scene-light-angle-max", "Scene", "degrees",
             "largest angle of the light from the paint normal the scene shows: below 90 the LUT's angular "
             "axes cover only the pairs it allows (a lookup beyond is clamped and flagged), and it bounds where "
             "--interp-tolerance and sparkle check measure lookups",
             1, 90, true, true, &C::scene_light_angle_max),
        real("scene-view-angle-max", "Scene", "degrees",
             "largest angle of the view from the paint normal the scene shows: below 90 the LUT's angular "
             "axes cover only the pairs it allows (a lookup beyond is clamped and flagged), it bounds where "
             "--interp-tolerance and sparkle check measure lookups, and the footprint stretch the levels cover",
             1, 90, true, true, &C::scene_view_angle_max),
        zero_or_from(real("scene-fov", "Scene", "degrees",
                          "the camera's vertical field of view: with scene-image-height, the bake derives "
                          "pixel-angle, the centre pixel's angle (0: off)",
                          0, 179, true, true, &C::scene_fov),
                     0.01),
        integer("scene-image-height", "Scene", "the camera's image height in pixels, with scene-fov (0: off)", 0,
                1000000, &C::scene_image_height),
        choice("scene-source", "Scene",
               "the sky as a preset: the bake derives source-diameter from it (clear-sun 0.533, hazy 5: the sun "
               "and its circumsolar aureole, overcast 20 degrees; none: off)",
               {"none", "clear-sun", "hazy", "overcast"}, &C::scene_source),
        zero_or_from(real("interp-tolerance", "Numerics", "",
                          "0: the grid as given; else the bake chooses --theta-h-res, --theta-d-res and --phi-d-res "
                          "(from 16, 6, 4 up) so that lookups between texels (sparkle check) meet it: the 99th "
                          "percentiles of N, mean and var (relative) and of the quantiles (fraction of the spread) "
                          "up to 85 degrees from the normal",
                          0, 0.5, true, true, &C::interp_tolerance),
                     0.002),
    };
    return specs;
}

double camera_pixel_angle(double fov_deg, int image_height) {
    return 2 * std::atan(std::tan(fov_deg * M_PI / 360) / image_height) * 180 / M_PI * 60;
}

double scene_source_diameter(const std::string& preset) {
    return preset == "clear-sun" ? 0.533 : preset == "hazy" ? 5.0 : preset == "overcast" ? 20.0 : 0.0;
}

BakeConfig scene_bake_config(const BakeConfig& config) {
    BakeConfig c = config;
    if (scene_source_diameter(c.scene_source) > 0) c.source_diameter = scene_source_diameter(c.scene_source);
    if (c.scene_fov > 0 && c.scene_fov < 180 && c.scene_image_height > 0)
        c.pixel_angle = camera_pixel_angle(c.scene_fov, c.scene_image_height);
    if (!(c.scene_distance_min > 0 && std::isfinite(c.scene_distance_max) &&
          c.scene_distance_max >= c.scene_distance_min))
        return c;
    const double pixel = c.pixel_angle / 60 * M_PI / 180;  // rad
    c.base_texel = c.scene_distance_min * 1e3 * pixel;     // mm
    // The farthest footprint's side over the nearest's: distance ratio × √(1/cos θ_v) of the stretch.
    const double stretch = 1 / std::cos(std::min(c.scene_view_angle_max, kSceneStretchAngleMax) * M_PI / 180);
    const double ratio = c.scene_distance_max / c.scene_distance_min * std::sqrt(stretch);
    // (Finite and bounded before the conversion: bake() derives before it validates.)
    const double steps = std::ceil(std::log2(ratio) - 1e-9);
    c.levels = 1 + (std::isfinite(steps) ? int(std::clamp(steps, 0.0, 1000.0)) : 0);
    return c;
}

std::string format_number(double value) {
    char buf[64];
    for (int digits = 6; digits <= 17; ++digits) {
        std::snprintf(buf, sizeof buf, "%.*g", digits, value);
        if (std::strtod(buf, nullptr) == value) break;
    }
    return buf;
}

std::string allowed_range(const ParamSpec& s) {
    std::ostringstream out;
    if (s.type == ParamType::Choice) {
        out << "one of";
        for (size_t i = 0; i < s.choices.size(); ++i) out << (i ? ", " : " ") << s.choices[i];
        return out.str();
    }
    if (s.type == ParamType::Integer) {
        out << "an integer " << format_number(s.lo) << " <= " << s.key << " <= " << format_number(s.hi);
        return out.str();
    }
    if (s.type == ParamType::Triplet) out << "three finite numbers, each ";
    if (s.min_nonzero > 0) out << "0 or " << format_number(s.min_nonzero) << " <= " << s.key;
    else out << format_number(s.lo) << (s.lo_inclusive ? " <= " : " < ") << s.key;
    if (std::isfinite(s.hi)) out << (s.hi_inclusive ? " <= " : " < ") << format_number(s.hi);
    if (*s.unit) out << " (" << s.unit << ")";
    return out.str();
}

std::vector<std::string> validate(const BakeConfig& c) {
    std::vector<std::string> errors;
    auto fail = [&](const ParamSpec& s, const std::string& value, const std::string& allowed) {
        errors.push_back("--" + std::string(s.key) + " = " + value + " is not allowed: must be " + allowed);
    };
    for (const ParamSpec& s : param_specs()) {
        switch (s.type) {
        case ParamType::Real:
            if (!in_range(s, c.*s.real_field)) fail(s, format_number(c.*s.real_field), allowed_range(s));
            break;
        case ParamType::Integer:
            if (!in_range(s, c.*s.int_field)) fail(s, std::to_string(c.*s.int_field), allowed_range(s));
            break;
        case ParamType::Choice: {
            bool known = false;
            for (const auto& option : s.choices) known = known || option == c.*s.text_field;
            if (!known) fail(s, "\"" + c.*s.text_field + "\"", allowed_range(s));
            break;
        }
        case ParamType::Triplet: {
            const auto& v = c.*s.triplet_field;
            if (!in_range(s, v[0]) || !in_range(s, v[1]) || !in_range(s, v[2]))
                fail(s, "[" + format_number(v[0]) + ", " + format_number(v[1]) + ", " + format_number(v[2]) + "]",
                     allowed_range(s));
            break;
        }
        }
    }
    const BakeConfig defaults;
    if ((c.scene_fov > 0) != (c.scene_image_height > 0))
        errors.push_back("--scene-fov = " + format_number(c.scene_fov) +
                         " and --scene-image-height = " + std::to_string(c.scene_image_height) +
                         " are not allowed: give both (the camera's vertical field of view and image height) or "
                         "neither");
    else if (c.scene_fov > 0) {
        const double derived = camera_pixel_angle(c.scene_fov, c.scene_image_height);
        if (c.pixel_angle != defaults.pixel_angle && c.pixel_angle != derived)
            errors.push_back("--pixel-angle = " + format_number(c.pixel_angle) +
                             " is not allowed with --scene-fov = " + format_number(c.scene_fov) +
                             " and --scene-image-height = " + std::to_string(c.scene_image_height) +
                             ": the camera derives pixel-angle = " + format_number(derived) +
                             "; give one or the other");
        else if (!(derived >= 0.001 && derived <= 600))
            errors.push_back("--scene-fov = " + format_number(c.scene_fov) + " and --scene-image-height = " +
                             std::to_string(c.scene_image_height) + " are not allowed: the pixel angle would be " +
                             format_number(derived) + " arcmin, must be 0.001 <= pixel-angle <= 600 (arcmin)");
    }
    const double preset = scene_source_diameter(c.scene_source);
    if (preset > 0 && c.source_diameter != defaults.source_diameter && c.source_diameter != preset)
        errors.push_back("--source-diameter = " + format_number(c.source_diameter) +
                         " is not allowed with --scene-source = " + c.scene_source +
                         ": the preset derives source-diameter = " + format_number(preset) + "; give one or the other");
    if ((c.scene_distance_min > 0) != (c.scene_distance_max > 0))
        errors.push_back("--scene-distance-min = " + format_number(c.scene_distance_min) +
                         " and --scene-distance-max = " + format_number(c.scene_distance_max) +
                         " are not allowed: give both (the scene's nearest and farthest distance) or neither");
    else if (c.scene_distance_min > c.scene_distance_max)
        errors.push_back("--scene-distance-min = " + format_number(c.scene_distance_min) +
                         " is not allowed: must be <= --scene-distance-max = " + format_number(c.scene_distance_max));
    else if (c.scene_distance_min > 0 && errors.empty()) {
        const BakeConfig scene = scene_bake_config(c);
        if (scene.levels > 24)
            errors.push_back("--scene-distance-min = " + format_number(c.scene_distance_min) +
                             " and --scene-distance-max = " + format_number(c.scene_distance_max) +
                             " are not allowed: they need " + std::to_string(scene.levels) +
                             " levels, must be <= 24 (distance x2 per level)");
        else if (!(scene.base_texel >= 1e-4 && scene.base_texel <= 1e4))
            errors.push_back("--scene-distance-min = " + format_number(c.scene_distance_min) +
                             " is not allowed with --pixel-angle = " + format_number(c.pixel_angle) +
                             ": the level-0 texel would be " + format_number(scene.base_texel) +
                             " mm, must be 0.0001 <= base-texel <= 10000 (mm)");
        // Levels or base-texel of their own beside a scene: refused unless they are what the scene
        // derives (a LUT's header records both, and re-bakes).
        auto conflict = [&](const char* key, const std::string& given, const std::string& derived) {
            errors.push_back("--" + std::string(key) + " = " + given +
                             " is not allowed with --scene-distance-min = " + format_number(c.scene_distance_min) +
                             " and --scene-distance-max = " + format_number(c.scene_distance_max) +
                             ": the scene derives " + key + " = " + derived + "; give one or the other");
        };
        if (c.levels != defaults.levels && c.levels != scene.levels)
            conflict("levels", std::to_string(c.levels), std::to_string(scene.levels));
        if (c.base_texel != defaults.base_texel && c.base_texel != scene.base_texel)
            conflict("base-texel", format_number(c.base_texel), format_number(scene.base_texel));
    }
    if (c.interp_tolerance > 0 && (c.theta_h_res != defaults.theta_h_res || c.theta_d_res != defaults.theta_d_res ||
                                   c.phi_d_res != defaults.phi_d_res))
        errors.push_back("--interp-tolerance = " + format_number(c.interp_tolerance) +
                         " is not allowed with --theta-h-res = " + std::to_string(c.theta_h_res) +
                         ", --theta-d-res = " + std::to_string(c.theta_d_res) +
                         ", --phi-d-res = " + std::to_string(c.phi_d_res) +
                         ": the tolerance chooses the grid; give one or the other (the grid's defaults are " +
                         std::to_string(defaults.theta_h_res) + ", " + std::to_string(defaults.theta_d_res) + ", " +
                         std::to_string(defaults.phi_d_res) + ")");
    if (c.flake_kind == "interference" && !(c.film_index > c.resin_index))
        errors.push_back("--film-index = " + format_number(c.film_index) +
                         " is not allowed: an interference film must be denser than the resin, "
                         "film-index > resin-index = " +
                         format_number(c.resin_index));
    double texels = double(c.theta_h_res) * c.theta_d_res * c.phi_d_res * c.levels;
    if (texels > 1 << 26)
        errors.push_back("--theta-h-res × --theta-d-res × --phi-d-res × --levels = " + format_number(texels) +
                         " texels is not allowed: must be <= 67108864");
    if (errors.empty()) {
        // What a LUT's header stores must read back: a configuration whose TOML does not is refused.
        std::string problem = toml_round_trip_problem(c);
        if (!problem.empty()) errors.push_back("the configuration is not allowed: " + problem);
    }
    return errors;
}

std::vector<std::string> config_differences(const BakeConfig& a, const BakeConfig& b) {
    std::vector<std::string> out;
    auto differ = [&](const ParamSpec& s, const std::string& x, const std::string& y) {
        out.push_back(std::string(s.key) + ": " + x + " vs " + y);
    };
    auto same = [](double x, double y) { return x == y || (std::isnan(x) && std::isnan(y)); };
    for (const ParamSpec& s : param_specs()) {
        switch (s.type) {
        case ParamType::Real:
            if (!same(a.*s.real_field, b.*s.real_field))
                differ(s, format_number(a.*s.real_field), format_number(b.*s.real_field));
            break;
        case ParamType::Integer:
            if (a.*s.int_field != b.*s.int_field)
                differ(s, std::to_string(a.*s.int_field), std::to_string(b.*s.int_field));
            break;
        case ParamType::Choice:
            if (a.*s.text_field != b.*s.text_field) differ(s, a.*s.text_field, b.*s.text_field);
            break;
        case ParamType::Triplet:
            for (int i = 0; i < 3; ++i)
                if (!same((a.*s.triplet_field)[i], (b.*s.triplet_field)[i])) {
                    differ(s, format_number((a.*s.triplet_field)[i]), format_number((b.*s.triplet_field)[i]));
                    break;
                }
            break;
        }
    }
    return out;
}

std::string toml_round_trip_problem(const BakeConfig& config) {
    std::string text = to_toml(config);
    BakeConfig back;
    try {
        back = config_from_toml(text);
    } catch (const std::exception& e) {
        return std::string("its TOML text does not read back: ") + e.what();
    }
    auto differences = config_differences(config, back);
    if (differences.empty()) return "";
    std::string all;
    for (const auto& d : differences) all += (all.empty() ? "" : "; ") + d;
    return "its TOML text reads back to another configuration (written vs read: " + all + ")";
}

namespace {
// A real in TOML: format_number's text, which reads back exactly (a whole number as an integer,
// which a real key takes), but for −0, which as the integer -0 would lose its sign.
std::string toml_real(double x) {
    std::string text = format_number(x);
    return text == "-0" ? "-0.0" : text;
}
}  // namespace

std::string to_toml(const BakeConfig& c) {
    std::ostringstream out;
    out << "# sparkle bake configuration (every key is also a --key option of `sparkle bake`)\n";
    const char* group = "";
    for (const ParamSpec& s : param_specs()) {
        if (std::string(group) != s.group) {
            group = s.group;
            out << "\n# " << group << "\n";
        }
        out << s.key << " = ";
        switch (s.type) {
        case ParamType::Real: out << toml_real(c.*s.real_field); break;
        case ParamType::Integer: out << c.*s.int_field; break;
        case ParamType::Choice: out << '"' << c.*s.text_field << '"'; break;
        case ParamType::Triplet: {
            const auto& v = c.*s.triplet_field;
            out << "[" << toml_real(v[0]) << ", " << toml_real(v[1]) << ", " << toml_real(v[2]) << "]";
            break;
        }
        }
        out << "    # " << s.help;
        if (*s.unit) out << " (" << s.unit << ")";
        out << "\n";
    }
    return out.str();
}

namespace {

// The line `number` (from 1) of `text`.
std::string line_of(const std::string& text, size_t number) {
    std::istringstream lines(text);
    std::string line;
    for (size_t n = 1; std::getline(lines, line); ++n)
        if (n == number) return line;
    return "";
}

// `key = value` on one line (the key bare, as the options are spelled): the key and the value's
// text up to a comment, or an empty key.
std::pair<std::string, std::string> key_and_value(const std::string& line) {
    size_t start = line.find_first_not_of(" \t");
    if (start == std::string::npos) return {};
    size_t end = line.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-", start);
    if (end == start || end == std::string::npos) return {};
    size_t eq = line.find_first_not_of(" \t", end);
    if (eq == std::string::npos || line[eq] != '=') return {};
    size_t value = line.find_first_not_of(" \t", eq + 1);
    std::string rest = value == std::string::npos ? "" : line.substr(value);
    rest = rest.substr(0, rest.find('#'));
    while (!rest.empty() && (rest.back() == ' ' || rest.back() == '\t' || rest.back() == '\r')) rest.pop_back();
    return {line.substr(start, end - start), rest};
}

// A parse error said in the user's terms where that is clearer than the parser's own words: a key
// given twice (with both lines), a number beyond a double; else the parser's, with line and column.
std::string parse_problem(const std::string& text, const toml::parse_error& e) {
    const auto line = e.source().begin.line;
    const std::string description(e.description());
    if (description.find("cannot redefine") != std::string::npos) {
        auto [key, value] = key_and_value(line_of(text, line));
        std::istringstream lines(text);
        std::string earlier;
        for (size_t n = 1; !key.empty() && n < line && std::getline(lines, earlier); ++n)
            if (key_and_value(earlier).first == key)
                return "configuration key " + key + " is given twice (lines " + std::to_string(n) + " and " +
                       std::to_string(line) + "): TOML allows each key once";
    }
    if (description.find("could not be interpreted") != std::string::npos) {
        auto [key, value] = key_and_value(line_of(text, line));
        std::string digits;
        for (char ch : value)
            if (ch != '_') digits += ch;
        errno = 0;
        char* end = nullptr;
        double x = digits.empty() ? 0 : std::strtod(digits.c_str(), &end);
        if (!key.empty() && errno == ERANGE && std::isinf(x) && end && *end == 0)
            return "configuration key " + key + " = " + value + ": out of the range of a double (magnitude at most " +
                   format_number(std::numeric_limits<double>::max()) + ")";
    }
    std::string quoted = line_of(text, line);
    quoted.erase(0, std::min(quoted.size(), quoted.find_first_not_of(" \t")));
    if (quoted.size() > 80) quoted = quoted.substr(0, 77) + "...";
    const bool bare_word = description.find("could not determine value type") != std::string::npos;
    return "not valid TOML: line " + std::to_string(line) + " (" + quoted + "), column " +
           std::to_string(e.source().begin.column) + ": " + description +
           (bare_word ? " (a word is a string in quotes: flake-kind = \"metal\")" : "");
}

std::string shown(const toml::node& node) {
    std::ostringstream out;
    if (const toml::array* a = node.as_array()) out << *a;
    else if (const toml::table* t = node.as_table()) out << *t;
    else node.visit([&](const auto& v) { out << v; });
    return out.str();
}

}  // namespace

// TOML v1.0 (toml++), the keys the option names at the top level: sections, dotted keys and
// arrays of tables are refused, so are keys that are not options; values are typed (a real takes
// an integer or a float, an integer key a TOML integer, a choice a string, a triplet an array of
// three numbers).
BakeConfig config_from_toml(const std::string& text, const BakeConfig& base, std::vector<std::string>* keys) {
    BakeConfig config = base;
    toml::table document;
    try {
        document = toml::parse(text);
    } catch (const toml::parse_error& e) {
        throw std::invalid_argument(parse_problem(text, e));
    }
    // In the order of the text, so that messages name the first problem a reader meets.
    std::vector<std::pair<toml::source_position, std::string>> order;
    for (auto&& [key, node] : document) order.emplace_back(node.source().begin, std::string(key.str()));
    std::sort(order.begin(), order.end(), [](const auto& a, const auto& b) {
        return a.first.line != b.first.line ? a.first.line < b.first.line : a.first.column < b.first.column;
    });
    for (const auto& entry : order) {
        const toml::source_position& position = entry.first;
        const std::string& key = entry.second;  // not a structured binding: the lambdas below capture it
        const toml::node& node = *document.get(key);
        const std::string at = " (line " + std::to_string(position.line) + ")";
        if (node.is_table() || node.is_array_of_tables())
            throw std::invalid_argument("sections ([" + key + "]) and dotted keys (" + key +
                                        ".…) are not allowed: write every key at the top level" + at);
        const ParamSpec* spec = nullptr;
        for (const ParamSpec& s : param_specs())
            if (key == s.key) spec = &s;
        if (!spec) throw std::invalid_argument("unknown configuration key \"" + key + "\"" + at);
        if (keys) keys->push_back(key);
        auto malformed = [&](const std::string& expected) {
            return std::invalid_argument("configuration key " + key + " = " + shown(node) + at +
                                         ": malformed value, expected " + expected);
        };
        auto number = [&](const toml::node& n) {
            if (const auto* i = n.as_integer()) return double(i->get());
            if (const auto* f = n.as_floating_point()) return f->get();
            throw malformed(spec->type == ParamType::Triplet ? "three numbers [R, G, B]" : "a number");
        };
        switch (spec->type) {
        case ParamType::Real: config.*spec->real_field = number(node); break;
        case ParamType::Integer: {
            const auto* i = node.as_integer();
            if (!i) throw malformed("a whole number (a TOML integer, such as 10)");
            if (!(std::llabs(i->get()) < 2000000000)) throw malformed("a whole number of at most 9 digits");
            config.*spec->int_field = int(i->get());
            break;
        }
        case ParamType::Choice: {
            const auto* str = node.as_string();
            if (!str) throw malformed("a word in quotes (a TOML string, such as \"metal\")");
            config.*spec->text_field = str->get();
            break;
        }
        case ParamType::Triplet: {
            const auto* array = node.as_array();
            if (!array || array->size() != 3) throw malformed("three numbers [R, G, B]");
            for (int i = 0; i < 3; ++i) (config.*spec->triplet_field)[i] = number(*array->get(size_t(i)));
            break;
        }
        }
    }
    return config;
}

}  // namespace sparkle
