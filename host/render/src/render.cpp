// SPDX-License-Identifier: Apache-2.0
#include "sparkle/render.hpp"

#include <toml++/toml.h>

#include <algorithm>
#include <cmath>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "sparkle/config.hpp"
#include "sparkle/glsl_shader.hpp"

namespace sparkle {
namespace {

constexpr double kDeg = M_PI / 180;

SceneParamSpec real(const char* key, const char* unit, const char* help, double lo, double hi,
                    double RenderScene::*field) {
    SceneParamSpec s{key, SceneParamType::Real, unit, help, lo, hi, {}};
    s.real_field = field;
    return s;
}
SceneParamSpec integer(const char* key, const char* help, int lo, int hi, int RenderScene::*field) {
    SceneParamSpec s{key, SceneParamType::Integer, "", help, double(lo), double(hi), {}};
    s.int_field = field;
    return s;
}
SceneParamSpec choice(const char* key, const char* help, std::vector<std::string> choices,
                      std::string RenderScene::*field) {
    SceneParamSpec s{key, SceneParamType::Choice, "", help, 0, 0, std::move(choices)};
    s.text_field = field;
    return s;
}
SceneParamSpec triplet(const char* key, const char* unit, const char* help, double lo, double hi,
                       std::array<double, 3> RenderScene::*field) {
    SceneParamSpec s{key, SceneParamType::Triplet, unit, help, lo, hi, {}};
    s.triplet_field = field;
    return s;
}

double dot(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
void cross(const double a[3], const double b[3], double out[3]) {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}
void normalise(double a[3]) {
    double n = std::sqrt(dot(a, a));
    for (int k = 0; k < 3; ++k) a[k] /= n;
}

// Unpolarised Fresnel reflectance of a dielectric surface of index n seen from air at cos θ.
double fresnel(double n, double cos_i) {
    cos_i = std::clamp(cos_i, 0.0, 1.0);
    double sin_t2 = (1 - cos_i * cos_i) / (n * n), cos_t = std::sqrt(std::max(0.0, 1 - sin_t2));
    double rs = (cos_i - n * cos_t) / (cos_i + n * cos_t), rp = (n * cos_i - cos_t) / (n * cos_i + cos_t);
    return 0.5 * (rs * rs + rp * rp);
}

std::string range_text(const SceneParamSpec& s) {
    if (s.type == SceneParamType::Choice) {
        std::string all;
        for (const std::string& c : s.choices) all += (all.empty() ? "" : ", ") + c;
        return "one of " + all;
    }
    std::string text = format_number(s.lo) + " <= " + s.key + " <= " + format_number(s.hi);
    if (s.type == SceneParamType::Triplet) text += ", each of 3";
    if (*s.unit) text += std::string(" (") + s.unit + ")";
    return text;
}

bool in_range(const SceneParamSpec& s, double x) { return std::isfinite(x) && x >= s.lo && x <= s.hi; }

}  // namespace

const std::vector<SceneParamSpec>& scene_param_specs() {
    using S = RenderScene;
    static const std::vector<SceneParamSpec> specs = {
        choice("object",
               "the painted object: a flat square panel on the ground (z = 0, facing up), a sphere or a "
               "cylinder lying along x, each resting on the ground",
               {"panel", "sphere", "cylinder"}, &S::object),
        real("object-size", "m", "the panel's side, the sphere's or the cylinder's radius", 0.001, 100,
             &S::object_size),
        real("object-length", "m", "the cylinder's length along x", 0.001, 1000, &S::object_length),
        triplet("camera-position", "m", "the camera's position (x y z)", -1e4, 1e4, &S::camera_position),
        triplet("camera-target", "m", "the point the camera looks at (x y z)", -1e4, 1e4, &S::camera_target),
        real("fov", "degrees", "the camera's vertical field of view", 0.01, 170, &S::fov),
        integer("width", "the image's width in pixels", 1, 16384, &S::width),
        integer("height", "the image's height in pixels", 1, 16384, &S::height),
        real("sun-elevation", "degrees", "the source's (the LUT's light) elevation above the horizon", 0, 90,
             &S::sun_elevation),
        real("sun-azimuth", "degrees", "the source's azimuth, from +x toward +y", -360, 360, &S::sun_azimuth),
        real("sun-irradiance", "",
             "E⊥, the source's irradiance at normal incidence (the image's unit of radiance "
             "is E⊥ per steradian)",
             0, 1e9, &S::sun_irradiance),
        triplet("sky-radiance", "per unit E⊥", "the uniform sky's radiance above the horizon (R G B)", 0, 1e6,
                &S::sky_radiance),
        triplet("ground-albedo", "", "the ground's diffuse albedo (R G B), seen below the horizon", 0, 1,
                &S::ground_albedo),
        triplet("base-colour", "", "the paint's diffuse albedo under the flakes (R G B)", 0, 1, &S::base_colour),
        choice("coat", "the resin surface's mirror reflection of the sun, sky and ground", {"on", "off"}, &S::coat),
        real("exposure", "EV", "added to the display PNG's exposure", -30, 30, &S::exposure),
        real("display-scale", "",
             "the display PNG's scale of linear radiance before --exposure (0: 0.18 / the "
             "object's median luminance; give one value to compare pictures)",
             0, 1e12, &S::display_scale),
        integer("seed", "the paint's seed of the sparkle hash", 0, 2147483647, &S::seed),
    };
    return specs;
}

std::vector<std::string> validate(const RenderScene& scene) {
    std::vector<std::string> errors;
    for (const SceneParamSpec& s : scene_param_specs()) {
        std::string bad;
        switch (s.type) {
        case SceneParamType::Real:
            if (!in_range(s, scene.*s.real_field)) bad = format_number(scene.*s.real_field);
            break;
        case SceneParamType::Integer:
            if (!in_range(s, scene.*s.int_field)) bad = std::to_string(scene.*s.int_field);
            break;
        case SceneParamType::Choice:
            if (std::find(s.choices.begin(), s.choices.end(), scene.*s.text_field) == s.choices.end())
                bad = "\"" + scene.*s.text_field + "\"";
            break;
        case SceneParamType::Triplet: {
            const auto& v = scene.*s.triplet_field;
            if (!(in_range(s, v[0]) && in_range(s, v[1]) && in_range(s, v[2])))
                bad = format_number(v[0]) + " " + format_number(v[1]) + " " + format_number(v[2]);
            break;
        }
        }
        if (!bad.empty())
            errors.push_back("--" + std::string(s.key) + " = " + bad + " is not allowed: " + range_text(s));
    }
    if (!errors.empty()) return errors;
    const auto &eye = scene.camera_position, &at = scene.camera_target;
    double d[3] = {at[0] - eye[0], at[1] - eye[1], at[2] - eye[2]};
    double length = std::sqrt(dot(d, d)), horizontal = std::hypot(d[0], d[1]);
    if (!(length > 1e-9)) errors.emplace_back("--camera-target = --camera-position: the camera must look somewhere");
    else if (horizontal < 1e-6 * length)
        errors.emplace_back("--camera-target is straight above or below --camera-position: the image's up (+z) is "
                            "then undefined; move the target sideways");
    // A camera inside the object sees its inside.
    const double r = scene.object_size;
    if (scene.object == "sphere" && std::hypot(eye[0], eye[1], eye[2] - r) <= r)
        errors.push_back("--camera-position is inside the sphere (radius " + format_number(r) + " m about (0, 0, " +
                         format_number(r) + "))");
    if (scene.object == "cylinder" && std::abs(eye[0]) <= scene.object_length / 2 &&
        std::hypot(eye[1], eye[2] - r) <= r)
        errors.push_back("--camera-position is inside the cylinder (radius " + format_number(r) +
                         " m about y = 0, z = " + format_number(r) + ")");
    return errors;
}

RenderScene scene_from_toml(const std::string& text, const RenderScene& base, std::vector<std::string>* keys) {
    RenderScene scene = base;
    toml::table document;
    try {
        document = toml::parse(text);
    } catch (const toml::parse_error& e) {
        std::ostringstream where;
        where << "line " << e.source().begin.line << ": " << e.description();
        throw std::invalid_argument(where.str());
    }
    for (auto&& [key_view, node] : document) {
        const std::string key(key_view.str());
        const auto spec = std::find_if(scene_param_specs().begin(), scene_param_specs().end(),
                                       [&](const SceneParamSpec& s) { return key == s.key; });
        if (spec == scene_param_specs().end())
            throw std::invalid_argument("unknown key \"" + key +
                                        "\" (the keys are the options of `sparkle render --help`)");
        auto number = [&](const toml::node& n) {
            if (auto v = n.value<double>()) return *v;
            throw std::invalid_argument("key \"" + key + "\" needs a number");
        };
        switch (spec->type) {
        case SceneParamType::Real: scene.*spec->real_field = number(node); break;
        case SceneParamType::Integer: {
            auto v = node.value<int64_t>();
            if (!v || *v < INT32_MIN || *v > INT32_MAX)
                throw std::invalid_argument("key \"" + key + "\" needs a whole number");
            scene.*spec->int_field = int(*v);
            break;
        }
        case SceneParamType::Choice: {
            auto v = node.value<std::string>();
            if (!v) throw std::invalid_argument("key \"" + key + "\" needs a string");
            scene.*spec->text_field = *v;
            break;
        }
        case SceneParamType::Triplet: {
            const toml::array* a = node.as_array();
            if (!a || a->size() != 3) throw std::invalid_argument("key \"" + key + "\" needs an array of 3 numbers");
            for (size_t k = 0; k < 3; ++k) (scene.*spec->triplet_field)[k] = number(*a->get(k));
            break;
        }
        }
        if (keys) keys->push_back(key);
    }
    return scene;
}

std::string to_toml(const RenderScene& scene) {
    std::ostringstream out;
    out << "# sparkle render scene (every key is also a --key option of `sparkle render`)\n";
    for (const SceneParamSpec& s : scene_param_specs()) {
        out << s.key << " = ";
        switch (s.type) {
        case SceneParamType::Real: out << format_number(scene.*s.real_field); break;
        case SceneParamType::Integer: out << scene.*s.int_field; break;
        case SceneParamType::Choice: out << '"' << scene.*s.text_field << '"'; break;
        case SceneParamType::Triplet: {
            const auto& v = scene.*s.triplet_field;
            out << "[" << format_number(v[0]) << ", " << format_number(v[1]) << ", " << format_number(v[2]) << "]";
            break;
        }
        }
        out << "    # " << s.help << "\n";
    }
    return out.str();
}

SceneRenderer::SceneRenderer(const LutSampler& sampler, RenderScene scene)
    : sampler_(sampler), scene_(std::move(scene)) {
    std::vector<std::string> errors = validate(scene_);
    if (!errors.empty()) throw std::invalid_argument(errors.front());
    for (int k = 0; k < 3; ++k) {
        eye_[k] = scene_.camera_position[k];
        forward_[k] = scene_.camera_target[k] - eye_[k];
    }
    normalise(forward_);
    const double z[3] = {0, 0, 1};
    cross(forward_, z, right_);
    normalise(right_);
    cross(right_, forward_, up_);
    tan_half_ = std::tan(scene_.fov * kDeg / 2);
    const double e = scene_.sun_elevation * kDeg, a = scene_.sun_azimuth * kDeg;
    sun_[0] = std::cos(e) * std::cos(a);
    sun_[1] = std::cos(e) * std::sin(a);
    sun_[2] = std::sin(e);
    // The LUT's source, a disk of its angular radius ρ and uniform radiance L_src = E⊥ / (π sin²ρ):
    // the irradiance at normal incidence of the whole disk is E⊥.
    source_radius_ = sampler_.lut().config.source_diameter / 2 * kDeg;
    source_radiance_ = scene_.sun_irradiance / (M_PI * std::pow(std::sin(source_radius_), 2));
}

void SceneRenderer::ray(double px, double py, double dir[3]) const {
    const double aspect = double(scene_.width) / scene_.height;
    const double sx = (2 * px / scene_.width - 1) * tan_half_ * aspect, sy = (1 - 2 * py / scene_.height) * tan_half_;
    for (int k = 0; k < 3; ++k) dir[k] = forward_[k] + sx * right_[k] + sy * up_[k];
    normalise(dir);
}

// The nearest front-facing hit of the object's outer surface at t > 0.
bool SceneRenderer::intersect(const double o[3], const double d[3], double& t, double normal[3]) const {
    const double r = scene_.object_size;
    if (scene_.object == "panel") {
        if (!(d[2] < 0 && o[2] > 0)) return false;
        t = -o[2] / d[2];
        const double x = o[0] + t * d[0], y = o[1] + t * d[1];
        if (std::abs(x) > r / 2 || std::abs(y) > r / 2) return false;
        normal[0] = normal[1] = 0;
        normal[2] = 1;
        return true;
    }
    // Sphere about (0, 0, r); the cylinder about the line y = 0, z = r (its x left out of the quadratic).
    const bool sphere = scene_.object == "sphere";
    const double oc[3] = {sphere ? o[0] : 0, o[1], o[2] - r}, dd[3] = {sphere ? d[0] : 0, d[1], d[2]};
    const double a = dot(dd, dd), b = dot(oc, dd), c = dot(oc, oc) - r * r, disc = b * b - a * c;
    if (!(a > 0) || disc < 0) return false;
    t = (-b - std::sqrt(disc)) / a;  // the outer surface facing the ray
    if (!(t > 0)) return false;
    const double p[3] = {o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]};
    if (!sphere && std::abs(p[0]) > scene_.object_length / 2) return false;
    normal[0] = sphere ? p[0] / r : 0;
    normal[1] = p[1] / r;
    normal[2] = (p[2] - r) / r;
    return true;
}

bool SceneRenderer::surface_point(const double surface_mm[2], double p[3], double t[3], double b[3],
                                  double n[3]) const {
    const double r = scene_.object_size, u = surface_mm[0] / 1000, v = surface_mm[1] / 1000;
    if (scene_.object == "panel") {
        if (std::abs(u) > r / 2 || std::abs(v) > r / 2) return false;
        p[0] = u, p[1] = v, p[2] = 0;
        n[0] = n[1] = 0, n[2] = 1;
        t[0] = 1, t[1] = t[2] = 0;
    } else if (scene_.object == "cylinder") {
        // α = atan2(n_z, −n_y): n = (0, −cos α, sin α).
        const double alpha = v / r;
        if (std::abs(u) > scene_.object_length / 2 || std::abs(alpha) > M_PI) return false;
        n[0] = 0, n[1] = -std::cos(alpha), n[2] = std::sin(alpha);
        t[0] = 1, t[1] = t[2] = 0;
        p[0] = u;
    } else {
        // λ = v/r, φ = u/(r cos λ): n = (cos λ sin φ, −cos λ cos φ, sin λ), t = (cos φ, sin φ, 0).
        const double lambda = v / r;
        if (std::abs(lambda) >= M_PI / 2) return false;
        const double phi = u / (r * std::cos(lambda));
        if (std::abs(phi) > M_PI) return false;
        n[0] = std::cos(lambda) * std::sin(phi), n[1] = -std::cos(lambda) * std::cos(phi), n[2] = std::sin(lambda);
        t[0] = std::cos(phi), t[1] = std::sin(phi), t[2] = 0;
        p[0] = r * n[0];
    }
    if (scene_.object != "panel") {
        p[1] = r * n[1];
        p[2] = r + r * n[2];
    }
    cross(n, t, b);
    return true;
}

bool SceneRenderer::project(const double world[3], double& px, double& py) const {
    const double d[3] = {world[0] - eye_[0], world[1] - eye_[1], world[2] - eye_[2]};
    const double z = dot(d, forward_);
    if (!(z > 0)) return false;
    const double aspect = double(scene_.width) / scene_.height;
    px = (dot(d, right_) / z / (tan_half_ * aspect) + 1) * scene_.width / 2;
    py = (1 - dot(d, up_) / z / tan_half_) * scene_.height / 2;
    return true;
}

PixelSample SceneRenderer::sample(int x, int y, bool with_sparkle) const {
    PixelSample s;
    double d[3];
    ray(x + 0.5, y + 0.5, d);
    // The ground's radiance: Lambert under the sun (E⊥ sin e) and the sky above it (π L_sky).
    double ground[3];
    for (int k = 0; k < 3; ++k)
        ground[k] = scene_.ground_albedo[k] / M_PI *
                    (scene_.sun_irradiance * sun_[2] + M_PI * scene_.sky_radiance[k] * scene_.sun_irradiance);
    // What a direction sees beyond the object: the sky and the ground, and (`with_sun`) the sun's disk.
    auto environment = [&](const double w[3], double out[3], bool with_sun) {
        const bool sun = with_sun && dot(w, sun_) >= std::cos(source_radius_);
        for (int k = 0; k < 3; ++k)
            out[k] = w[2] > 0 ? (sun ? source_radiance_ : 0) + scene_.sky_radiance[k] * scene_.sun_irradiance
                              : ground[k];
    };
    double n[3];
    if (!intersect(eye_, d, s.t, n)) {
        environment(d, s.radiance, true);
        return s;
    }
    s.hit = true;
    for (int k = 0; k < 3; ++k) {
        s.position[k] = eye_[k] + s.t * d[k];
        s.normal[k] = n[k];
    }
    // The surface's frame and its parameterisation in mm (locally without stretch, §8 step 4):
    // the panel (x, y); the cylinder (x, r·α), α the angle about its axis from the side facing −y;
    // the sphere's sinusoidal projection (r·φ·cos λ, r·λ), φ the longitude from −y, λ the
    // latitude: area-true, sheared away from φ = 0, its seam at the back (+y).
    const double r = scene_.object_size;
    if (scene_.object == "panel") {
        s.tangent[0] = 1;
        s.surface_mm[0] = 1000 * s.position[0];
        s.surface_mm[1] = 1000 * s.position[1];
    } else if (scene_.object == "cylinder") {
        s.tangent[0] = 1;
        s.surface_mm[0] = 1000 * s.position[0];
        s.surface_mm[1] = 1000 * r * std::atan2(n[2], -n[1]);
    } else {
        const double phi = std::atan2(n[0], -n[1]), lambda = std::asin(std::clamp(n[2], -1.0, 1.0));
        s.tangent[0] = std::cos(phi);
        s.tangent[1] = std::sin(phi);
        s.tangent[2] = 0;
        s.surface_mm[0] = 1000 * r * phi * std::cos(lambda);
        s.surface_mm[1] = 1000 * r * lambda;
    }
    cross(n, s.tangent, s.bitangent);
    // The footprint by ray differentials: the rays through the pixel's edges (x ± ½, y ± ½) meet
    // the tangent plane at p ± ½∂p/∂x, p ± ½∂p/∂y (central differences: second order in the pixel
    // angle, where one-pixel forward differences were 9 % off at cos θ_v = 0.1);
    // Σ = |∂p/∂x × ∂p/∂y| (it holds the 1/cos θ_v stretch).
    const double to_p[3] = {s.position[0] - eye_[0], s.position[1] - eye_[1], s.position[2] - eye_[2]};
    const double depth = dot(to_p, n);
    // Each edge point also gives the coat's mirror direction there (the object's normal at it), for
    // the sun's image integrated over the pixel below.
    auto on_plane = [&](double sx, double sy, double out[3], double mirror[3]) {
        double w[3];
        ray(sx, sy, w);
        const double t = depth / dot(w, n);
        for (int k = 0; k < 3; ++k) out[k] = eye_[k] + t * w[k];
        double m[3] = {n[0], n[1], n[2]};
        if (scene_.object != "panel") {
            m[0] = scene_.object == "sphere" ? out[0] : 0;
            m[1] = out[1];
            m[2] = out[2] - r;
            normalise(m);
        }
        const double wm = dot(w, m);
        for (int k = 0; k < 3; ++k) mirror[k] = w[k] - 2 * wm * m[k];
    };
    double x0[3], x1[3], y0[3], y1[3], px[3], py[3], rx0[3], rx1[3], ry0[3], ry1[3];
    on_plane(x, y + 0.5, x0, rx0);
    on_plane(x + 1, y + 0.5, x1, rx1);
    on_plane(x + 0.5, y, y0, ry0);
    on_plane(x + 0.5, y + 1, y1, ry1);
    for (int k = 0; k < 3; ++k) {
        px[k] = x1[k] - x0[k];
        py[k] = y1[k] - y0[k];
    }
    double area[3];
    cross(px, py, area);
    s.footprint_mm2 = 1e6 * std::sqrt(dot(area, area));
    s.surface_dx_mm[0] = 1000 * dot(px, s.tangent);
    s.surface_dx_mm[1] = 1000 * dot(px, s.bitangent);
    s.surface_dy_mm[0] = 1000 * dot(py, s.tangent);
    s.surface_dy_mm[1] = 1000 * dot(py, s.bitangent);
    double v[3] = {-d[0], -d[1], -d[2]};
    for (const auto& [world, local] : {std::pair{(const double*)sun_, s.l}, std::pair{(const double*)v, s.v}}) {
        local[0] = dot(world, s.tangent);
        local[1] = dot(world, s.bitangent);
        local[2] = dot(world, n);
    }
    // The draw's direction key: the half vector in the object's frame (world: the objects stand still).
    const double v_length = std::sqrt(dot(v, v));
    for (int k = 0; k < 3; ++k) s.half_object[k] = sun_[k] + v[k] / v_length;
    // The paint's regular part: its diffuse base under the sun and the sky and ground it faces,
    // through the resin surface both ways, and the coat's mirror image of the environment.
    const double resin = sampler_.lut().config.resin_index;
    const double f_v = fresnel(resin, s.v[2]), f_l = fresnel(resin, s.l[2]);
    s.irradiance = scene_.sun_irradiance * source_irradiance(source_radius_, s.l[2]) /
                   (M_PI * std::pow(std::sin(source_radius_), 2));
    double mirror[3], seen[3] = {0, 0, 0};
    const double vn = dot(v, n);
    for (int k = 0; k < 3; ++k) mirror[k] = 2 * vn * n[k] - v[k];
    if (scene_.coat == "on") {
        environment(mirror, seen, false);
        // The sun in the coat, as the pixel sees it: its mirror directions span a patch of solid
        // angle Ω_pix = |∂r/∂x × ∂r/∂y| (the curvature spreads it). Wider than the sun's disk
        // (Ω_sun = π sin²ρ), the pixel holds the sun's whole image when the patch holds its
        // centre: L_src·Ω_sun/Ω_pix on average over the pixel (a curved body's sub-pixel glint,
        // which the centre ray alone would miss); narrower (a flat panel), the centre ray decides.
        double a[3], b[3], ab[3], off[3];
        for (int k = 0; k < 3; ++k) {
            a[k] = rx1[k] - rx0[k];
            b[k] = ry1[k] - ry0[k];
            off[k] = sun_[k] - mirror[k];
        }
        cross(a, b, ab);
        const double omega_pixel = std::sqrt(dot(ab, ab)), omega_sun = M_PI * std::pow(std::sin(source_radius_), 2);
        double sun_seen = 0;
        if (omega_pixel <= omega_sun) {
            sun_seen = dot(mirror, sun_) >= std::cos(source_radius_) ? source_radiance_ : 0;
        } else if (dot(mirror, sun_) > 0) {
            // The sun's centre in the patch's coordinates: off = α a + β b (least squares), inside
            // for |α|, |β| ≤ ½.
            const double aa = dot(a, a), bb = dot(b, b), abd = dot(a, b), det = aa * bb - abd * abd;
            if (det > 0) {
                const double alpha = (bb * dot(off, a) - abd * dot(off, b)) / det;
                const double beta = (aa * dot(off, b) - abd * dot(off, a)) / det;
                if (std::abs(alpha) <= 0.5 && std::abs(beta) <= 0.5)
                    sun_seen = source_radiance_ * omega_sun / omega_pixel;
            }
        }
        for (double& k : seen) k += sun_seen;
    }
    for (int k = 0; k < 3; ++k) {
        const double sky = M_PI * scene_.sky_radiance[k] * scene_.sun_irradiance * (1 + n[2]) / 2;
        const double from_ground = M_PI * ground[k] * (1 - n[2]) / 2;
        s.regular[k] = (1 - f_v) * scene_.base_colour[k] / M_PI * ((1 - f_l) * s.irradiance + sky + from_ground) +
                       f_v * seen[k];
    }
    // The flakes (docs/lut-format.md §8): their lobe E·mean.RGB and the sparkle term E·(sum − mean).
    if (s.irradiance > 0 && s.v[2] > 0) {
        const TexelStats stats = sampler_.lookup(s.l, s.v, 0);  // mean.RGB is the same at every level
        double delta[3] = {0, 0, 0};
        if (with_sparkle)
            sampler_.shade(s.l, s.v, s.half_object, s.footprint_mm2, s.surface_mm[0], s.surface_mm[1],
                           uint32_t(scene_.seed), delta);
        s.outside_domain = stats.outside_domain;
        for (int k = 0; k < 3; ++k) {
            s.flake_mean[k] = s.irradiance * stats.mean[k];
            s.sparkle[k] = s.irradiance * delta[k];
        }
    }
    for (int k = 0; k < 3; ++k) s.radiance[k] = s.regular[k] + s.flake_mean[k] + s.sparkle[k];
    return s;
}

void for_each_row(int height, const RenderOptions& options, const std::function<void(int)>& fn) {
    std::atomic<int> next{0}, done{0};
    std::atomic<bool> cancelled{false};
    std::mutex progress_lock;
    auto work = [&] {
        for (int y; (y = next.fetch_add(1)) < height;) {
            if (cancelled || (options.cancel && *options.cancel)) {
                cancelled = true;
                return;
            }
            fn(y);
            const int finished = ++done;
            if (options.progress) {
                std::lock_guard<std::mutex> lock(progress_lock);
                options.progress(double(finished) / height);
            }
        }
    };
    const int n = options.threads > 0 ? options.threads : int(std::max(1u, std::thread::hardware_concurrency()));
    std::vector<std::thread> pool;
    for (int k = 1; k < n; ++k) pool.emplace_back(work);
    work();
    for (auto& t : pool) t.join();
    if (cancelled) throw RenderCancelled();
}

namespace {

uint8_t mask_value(const PixelSample& s) { return s.hit ? (s.outside_domain ? 2 : 1) : 0; }

}  // namespace

RgbImage SceneRenderer::render(const RenderOptions& options, std::vector<uint8_t>* object_mask) const {
    RgbImage image;
    image.width = scene_.width;
    image.height = scene_.height;
    image.rgb.assign(size_t(image.width) * image.height * 3, 0.0f);
    if (object_mask) object_mask->assign(size_t(image.width) * image.height, 0);
    for_each_row(image.height, options, [&](int y) {
        for (int x = 0; x < image.width; ++x) {
            const PixelSample s = sample(x, y);
            const size_t i = size_t(y) * image.width + x;
            for (int k = 0; k < 3; ++k) image.rgb[3 * i + k] = float(s.radiance[k]);
            if (object_mask) (*object_mask)[i] = mask_value(s);
        }
    });
    return image;
}

ShadeInput shade_input(const PixelSample& s) {
    ShadeInput in;
    for (int k = 0; k < 3; ++k) {
        in.l[k] = float(s.l[k]);
        in.v[k] = float(s.v[k]);
        in.half_object[k] = float(s.half_object[k]);
    }
    in.footprint = float(s.footprint_mm2);
    in.surface_mm[0] = float(s.surface_mm[0]);
    in.surface_mm[1] = float(s.surface_mm[1]);
    return in;
}

// The CPU's part per pixel (everything but the sparkle term), then one GLSL pass over the lit
// object pixels' shading inputs, as an engine's G-buffer would hold them (float), in a pass as
// wide as the image.
RgbImage render_glsl(const SceneRenderer& renderer, GlslShader& shader, const RenderOptions& options,
                     std::vector<uint8_t>* object_mask, double* pass_seconds) {
    const RenderScene& scene = renderer.scene();
    RgbImage image;
    image.width = scene.width;
    image.height = scene.height;
    const size_t pixels = size_t(image.width) * image.height;
    image.rgb.assign(pixels * 3, 0.0f);
    if (object_mask) object_mask->assign(pixels, 0);
    std::vector<float> irradiance(pixels, 0.0f);
    std::vector<uint8_t> lit(pixels, 0);
    std::vector<ShadeInput> inputs(pixels);
    for_each_row(image.height, options, [&](int y) {
        for (int x = 0; x < image.width; ++x) {
            const PixelSample s = renderer.sample(x, y, false);
            const size_t i = size_t(y) * image.width + x;
            for (int k = 0; k < 3; ++k) image.rgb[3 * i + k] = float(s.radiance[k]);
            if (object_mask) (*object_mask)[i] = mask_value(s);
            if (!s.hit || !(s.irradiance > 0) || !(s.v[2] > 0)) continue;
            lit[i] = 1;
            irradiance[i] = float(s.irradiance);
            inputs[i] = shade_input(s);
        }
    });
    std::vector<ShadeInput> packed;
    std::vector<size_t> where;
    for (size_t i = 0; i < pixels; ++i)
        if (lit[i]) {
            packed.push_back(inputs[i]);
            where.push_back(i);
        }
    if (packed.empty()) return image;
    const int height = int((packed.size() + size_t(image.width) - 1) / size_t(image.width));
    const std::vector<float> delta = shader.shade(packed, image.width, height, uint32_t(scene.seed), pass_seconds);
    for (size_t p = 0; p < packed.size(); ++p)
        for (int k = 0; k < 3; ++k) image.rgb[3 * where[p] + k] += irradiance[where[p]] * delta[3 * p + k];
    return image;
}

DisplayImage tone_map(const RgbImage& linear, const std::vector<uint8_t>& object_mask, double exposure, double scale) {
    const size_t pixels = size_t(linear.width) * linear.height;
    std::vector<double> y_object, y_all;
    for (size_t i = 0; i < pixels; ++i) {
        const double y = 0.2126 * linear.rgb[3 * i] + 0.7152 * linear.rgb[3 * i + 1] + 0.0722 * linear.rgb[3 * i + 2];
        (i < object_mask.size() && object_mask[i] ? y_object : y_all).push_back(y);
    }
    std::vector<double>& pool = y_object.empty() ? y_all : y_object;
    double median = 0;
    if (!pool.empty()) {
        std::nth_element(pool.begin(), pool.begin() + long(pool.size() / 2), pool.end());
        median = pool[pool.size() / 2];
    }
    DisplayImage out;
    out.scale = (scale > 0 ? scale : median > 0 ? 0.18 / median : 1) * std::exp2(exposure);
    out.rgb.resize(linear.rgb.size());
    for (size_t i = 0; i < linear.rgb.size(); ++i) {
        const double x = std::max(0.0, double(linear.rgb[i]) * out.scale);
        const double film = std::clamp(x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0);
        const double srgb = film <= 0.0031308 ? 12.92 * film : 1.055 * std::pow(film, 1 / 2.4) - 0.055;
        out.rgb[i] = uint8_t(std::lround(std::clamp(srgb, 0.0, 1.0) * 255));
    }
    return out;
}

}  // namespace sparkle
