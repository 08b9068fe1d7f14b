// SPDX-License-Identifier: Apache-2.0
#include "sparkle/export.hpp"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfIntAttribute.h>
#include <ImfStringAttribute.h>
#include <half.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <system_error>

#include "exr_staging.hpp"

namespace sparkle {
namespace {

constexpr int kChannelN = 0, kChannelP0 = 1, kFirstQuantile = 11;
constexpr int kQuantile10 = kFirstQuantile + 5, kQuantile90 = kFirstQuantile + 14;  // u = 0.1, 0.9

const char* kRgba[4] = {"R", "G", "B", "A"};

std::string channel_label(int channel) { return channel < 0 ? "0" : channel_names()[channel]; }

// The value a half float stores for x (round to nearest even, as OpenEXR converts FLOAT to HALF).
float as_half(float x) { return float(half(x)); }

}  // namespace

const std::vector<EngineTexture>& engine_textures() {
    static const std::vector<EngineTexture> textures = {{"np0", {kChannelN, kChannelP0, SPK_CH_SHAPE, -1}},
                                                        {"mean", {2, 3, 4, -1}},
                                                        {"sparkle", {5, 6, 7, -1}},
                                                        {"var", {8, 9, 10, -1}}};
    return textures;
}

std::vector<HalfError> half_errors(const Lut& lut, const EngineTexture& texture) {
    std::vector<HalfError> errors;
    const size_t texels = lut.texel_count();
    for (int channel : texture.channels) {
        if (channel < 0) continue;
        HalfError e;
        e.channel = channel_names()[channel];
        const bool quantile = channel >= kFirstQuantile && channel < kFirstQuantile + kQuantileCount;
        const bool coordinate = channel == SPK_CH_SHAPE;
        e.measure = quantile                ? "of the spread"
                    : coordinate            ? "of the law's column step"
                    : channel == kChannelP0 ? "absolute"
                                            : "relative";
        const float* x = lut.data.data() + size_t(channel) * texels;
        for (size_t t = 0; t < texels; ++t) {
            const float h = as_half(x[t]);
            double diff = std::fabs(double(h) - double(x[t])), error = diff;
            if (!std::isfinite(h)) {
                error = std::numeric_limits<double>::infinity();
            } else if (diff == 0) {
                error = 0;
            } else if (coordinate) {
                error = diff / double(lut.shape.coordinate_step);
            } else if (quantile) {
                double spread = double(lut.value(kQuantile90, t)) - double(lut.value(kQuantile10, t));
                error = spread > 0 ? diff / spread : diff / std::fabs(double(x[t]));
            } else if (channel != kChannelP0) {
                error = diff / std::fabs(double(x[t]));
            }
            if (error > e.max_error) {
                e.max_error = error;
                e.texel = t;
                e.value = x[t];
            }
        }
        errors.push_back(e);
    }
    return errors;
}

namespace {

// The folder to export into: an existing folder (a symbolic link to one is followed) or a new one
// in an existing parent. Returns whether it was created here.
bool prepare_folder(const std::string& folder, const std::string& option) {
    struct stat st;
    if (::stat(folder.c_str(), &st) == 0) {
        if (!S_ISDIR(st.st_mode))
            throw std::invalid_argument(option + " = " + folder + " is " +
                                        (S_ISREG(st.st_mode) ? std::string("a regular file") : file_kind(st.st_mode)) +
                                        ", not a folder: textures are exported into a folder");
        return false;
    }
    if (errno != ENOENT) throw std::runtime_error(folder + ": " + std::generic_category().message(errno));
    if (::mkdir(folder.c_str(), 0777) != 0)
        throw std::runtime_error("cannot create the folder " + option + " = " + folder + ": " +
                                 std::generic_category().message(errno));
    return true;
}

// One texture (or one layer of it: `first_layer`, `layer_count`) as a four-channel image of
// theta_h_res × (layer_count · theta_d_res) pixels, straight from the LUT's planes (the planar
// layout is already the texture array's, docs/lut-format.md §7).
std::string stage_texture(const Lut& lut, const EngineTexture& texture, bool half_storage, int first_layer,
                          int layer_count, const std::string& path, const std::atomic<bool>* cancel) {
    const BakeConfig& c = lut.config;
    const int width = c.theta_h_res, height = layer_count * c.theta_d_res;
    // A row of zeros read for every row (y stride 0; OpenEXR's copy loops need an x stride).
    const std::vector<float> zeros(size_t(width), 0.0f);
    Imf::Header header(width, height);
    header.compression() = Imf::ZIP_COMPRESSION;
    detail::insert_sparkle_attributes(header, lut);
    std::string contents;
    Imf::FrameBuffer frame;
    const size_t plane = lut.texel_count(), offset = size_t(first_layer) * c.theta_d_res * width;
    const size_t pixels = size_t(width) * height;
    // OpenEXR writes a channel only from a frame buffer of its own type: half channels from a
    // converted copy (round to nearest even, as as_half and half_errors assume).
    std::vector<half> halves;
    if (half_storage) halves.resize(4 * pixels);
    for (int k = 0; k < 4; ++k) {
        header.channels().insert(kRgba[k], Imf::Channel(half_storage ? Imf::HALF : Imf::FLOAT));
        int channel = texture.channels[k];
        contents += std::string(k ? ", " : "") + kRgba[k] + " = " + channel_label(channel);
        const float* values = channel < 0 ? nullptr : lut.data.data() + channel * plane + offset;
        if (half_storage) {
            half* out = halves.data() + k * pixels;
            for (size_t p = 0; p < pixels; ++p) out[p] = half(values ? values[p] : 0.0f);
            frame.insert(kRgba[k], Imf::Slice(Imf::HALF, (char*)out, sizeof(half), sizeof(half) * width));
        } else if (!values) {
            frame.insert(kRgba[k], Imf::Slice(Imf::FLOAT, (char*)zeros.data(), sizeof(float), 0));
        } else {
            frame.insert(kRgba[k], Imf::Slice(Imf::FLOAT, (char*)values, sizeof(float), sizeof(float) * width));
        }
    }
    header.insert("sparkleTexture", Imf::StringAttribute(texture.name));
    header.insert("sparkleTextureChannels", Imf::StringAttribute(contents));
    header.insert("sparkleFirstLayer", Imf::IntAttribute(first_layer));
    header.insert("sparkleLayerCount", Imf::IntAttribute(layer_count));
    header.insert("sparkleLayerLayout",
                  Imf::StringAttribute("texture-array layer L = level * phiDRes + k holds image rows "
                                       "(L - sparkleFirstLayer) * thetaDRes + j, top row first; row j is theta_d "
                                       "index j, column i theta_h index i (docs/lut-format.md sec. 3 and 7)"));
    return detail::stage_exr(path, header, frame, height, cancel);
}

// The shape law as a texture array of 5 layers of rows × columns texels, stored as one float image
// of rows × (5 · columns) pixels: layer m holds quantiles 4m … 4m + 3 in RGBA, its row c the shape
// coordinate's column c, its column r the ln N row r.
std::string stage_law(const Lut& lut, const std::string& path, const std::atomic<bool>* cancel) {
    const ShapeLaw& law = lut.shape;
    const int width = law.rows, height = kLawLayers * law.columns;
    Imf::Header header(width, height);
    header.compression() = Imf::ZIP_COMPRESSION;
    detail::insert_sparkle_attributes(header, lut);
    std::vector<float> planes(size_t(4) * size_t(width) * size_t(height));
    const size_t pixels = size_t(width) * height;
    Imf::FrameBuffer frame;
    for (int k = 0; k < 4; ++k) {
        header.channels().insert(kRgba[k], Imf::Channel(Imf::FLOAT));
        for (int m = 0; m < kLawLayers; ++m)
            for (int c = 0; c < law.columns; ++c)
                for (int r = 0; r < law.rows; ++r)
                    planes[k * pixels + (size_t(m) * law.columns + c) * width + r] =
                        law.values[(size_t(c) * law.rows + r) * kQuantileCount + 4 * size_t(m) + size_t(k)];
        frame.insert(kRgba[k],
                     Imf::Slice(Imf::FLOAT, (char*)(planes.data() + k * pixels), sizeof(float), sizeof(float) * width));
    }
    header.insert("sparkleTexture", Imf::StringAttribute("law"));
    header.insert("sparkleTextureChannels",
                  Imf::StringAttribute("layer m: R, G, B, A = quantiles 4m .. 4m+3 of X given K >= 1 over their "
                                       "conditional mean N / (1 - e^-N)"));
    header.insert("sparkleLayerLayout",
                  Imf::StringAttribute("texture-array layer m (0..4) holds image rows m * sparkleShapeColumns + c, top "
                                       "row first; row c is the shape coordinate's column c, column r the ln N row r "
                                       "(docs/lut-format.md sec. 5 and 7)"));
    return detail::stage_exr(path, header, frame, height, cancel);
}

// The light table as a float image of nodes × 1 pixels: R, G = τ₁, τ₂ at θ_l = 90°·x/(nodes − 1).
std::string stage_light(const Lut& lut, const std::string& path, const std::atomic<bool>* cancel) {
    const LightTable& table = lut.light;
    const int width = table.nodes;
    Imf::Header header(width, 1);
    header.compression() = Imf::ZIP_COMPRESSION;
    detail::insert_sparkle_attributes(header, lut);
    std::vector<float> planes(size_t(4) * size_t(width), 0.0f);
    for (int j = 0; j < width; ++j) {
        planes[size_t(j)] = table.values[2 * size_t(j)];
        planes[size_t(width) + size_t(j)] = table.values[2 * size_t(j) + 1];
    }
    Imf::FrameBuffer frame;
    for (int k = 0; k < 4; ++k) {
        header.channels().insert(kRgba[k], Imf::Channel(Imf::FLOAT));
        frame.insert(kRgba[k], Imf::Slice(Imf::FLOAT, (char*)(planes.data() + size_t(k) * size_t(width)), sizeof(float),
                                          sizeof(float) * size_t(width)));
    }
    header.insert("sparkleTexture", Imf::StringAttribute("light"));
    header.insert("sparkleTextureChannels",
                  Imf::StringAttribute("R, G = the light's transmittances over T(c_l), tau1 / T(c_l) and tau2 / "
                                       "T(c_l)^2 (docs/lut-format.md sec. 5), at theta_l = 90 deg * (1 - (1 - x / "
                                       "(sparkleLightNodes - 1))^2); B, A = 0"));
    return detail::stage_exr(path, header, frame, 1, cancel);
}

nlohmann::ordered_json error_json(const HalfError& e) {
    nlohmann::ordered_json j;
    j["measure"] = e.measure;
    // JSON has no infinity: an overflow is said in words.
    if (std::isfinite(e.max_error)) j["max"] = e.max_error;
    else j["max"] = "overflow";
    j["texel"] = e.texel;
    j["value"] = e.value;
    return j;
}

}  // namespace

ExportReport export_engine_textures(const Lut& lut, const std::string& folder, const ExportOptions& options) {
    const BakeConfig& c = lut.config;
    if (lut.data.size() != lut.texel_count() * channel_names().size())
        throw std::logic_error("export_engine_textures: data size does not match the configuration");
    ExportReport report;
    report.tolerance = options.tolerance < 0 ? c.tolerance : options.tolerance;
    if (!(report.tolerance > 0 && report.tolerance < 1))
        throw std::invalid_argument("--tolerance = " + format_number(report.tolerance) +
                                    " is not a half-float error bound: allowed 0 < t < 1");
    report.folder = folder;
    report.layers = c.levels * c.phi_d_res;
    report.width = c.theta_h_res;
    report.height = c.theta_d_res;

    // Which storage each texture gets, decided before anything is written.
    std::string refused;
    for (const EngineTexture& t : engine_textures()) {
        ExportedTexture out;
        out.name = t.name;
        out.file = std::string(t.name) + ".exr";
        out.errors = half_errors(lut, t);
        out.half_allowed = true;
        const HalfError* worst = nullptr;
        for (const HalfError& e : out.errors)
            if (!(e.max_error <= report.tolerance)) {
                out.half_allowed = false;
                if (!worst || !(e.max_error <= worst->max_error)) worst = &e;
            }
        out.half = options.storage == TextureStorage::Half ||
                   (options.storage == TextureStorage::Auto && out.half_allowed);
        if (options.storage == TextureStorage::Half && worst)
            refused += "\n  " + out.name + ": channel " + worst->channel + " would be off by " +
                       (std::isfinite(worst->max_error) ? format_number(worst->max_error) + " (" + worst->measure + ")"
                                                        : std::string("an overflow (above 65504)")) +
                       " at " + describe_texel(lut, worst->texel) + ", value " + format_number(worst->value);
        report.textures.push_back(out);
    }
    if (!refused.empty())
        throw std::invalid_argument("--storage = half: these textures cannot be stored as half floats within "
                                    "--tolerance = " +
                                    format_number(report.tolerance) + ":" + refused +
                                    "\nallowed: --storage auto (half where it meets the tolerance) or float; "
                                    "nothing was written");

    // The JSON: what a shader needs, how the files are laid out, and probes to check an upload.
    nlohmann::ordered_json j;
    j["format"] = "sparkle engine textures";
    j["formatVersion"] = 1;
    j["lutFormatVersion"] = kLutFormatVersion;
    j["software"] = lut.software;
    j["source"] = options.source;
    j["thetaHRes"] = c.theta_h_res;
    j["thetaDRes"] = c.theta_d_res;
    j["phiDRes"] = c.phi_d_res;
    j["levels"] = c.levels;
    j["layers"] = report.layers;
    j["baseFootprint"] = float(level_footprint(c, 0));
    j["baseTexel"] = float(c.base_texel);
    j["pixelAngleArcmin"] = float(c.pixel_angle);
    std::vector<float> footprints, distances, levels;
    for (int k = 0; k < c.levels; ++k) {
        footprints.push_back(float(level_footprint(c, k)));
        distances.push_back(float(level_distance(c, k)));
    }
    for (double q : quantile_levels()) levels.push_back(float(q));
    j["footprints"] = footprints;
    j["distances"] = distances;
    j["quantileLevels"] = levels;
    j["resinIndex"] = float(c.resin_index);
    j["sourceRadius"] = float(c.source_diameter * M_PI / 360);
    j["thetaHWarp"] = float(theta_h_warp(c));
    j["thetaHMax"] = float(axis_domain(c).theta_h_max);
    j["thetaDAirMax"] = float(axis_domain(c).theta_d_air_max);
    j["layout"] = {
        {"texture", "a 2D texture array of `layers` layers of thetaHRes x thetaDRes texels, stored as one image of "
                    "thetaHRes x (layers * thetaDRes) pixels, layer 0 on top"},
        {"angles", "half/difference angles of the refracted directions (docs/lut-format.md sec. 4), up to "
                   "thetaHMax and asin(sin(thetaDAirMax) / resinIndex) (asin(1 / resinIndex) and pi/2 over the whole "
                   "hemisphere; a lookup beyond is clamped to the edge)"},
        {"layer", "level * phiDRes + k, phi_d' = pi k / (phiDRes - 1)"},
        {"row", "j within the layer, top row first: theta_d' = asin(sin(thetaDAirMax j / (thetaDRes - 1)) / "
                "resinIndex)"},
        {"column", "i: theta_h' = thetaHMax (i / (thetaHRes - 1))^thetaHWarp"},
        {"uv", "((c_h + 0.5) / thetaHRes, (c_d + 0.5) / thetaDRes) with c_h = (theta_h' / thetaHMax)^(1 / "
               "thetaHWarp) (thetaHRes - 1), c_d = asin(resinIndex sin theta_d') / thetaDAirMax (thetaDRes - 1), "
               "v = 0 at the top row of a layer"},
        {"sampler", "linear min and mag filter, no mipmaps, clamp to edge; lerp the two phi_d layers in the shader"}};
    const ShapeLaw& law = lut.shape;
    j["law"] = {{"file", std::string(kLawFile)},
                {"rows", law.rows},
                {"columns", law.columns},
                {"layers", kLawLayers},
                {"logNMin", law.log_n_min},
                {"logNStep", law.log_n_step},
                {"coordinateMin", law.coordinate_min},
                {"coordinateStep", law.coordinate_step},
                {"layout",
                 "a 2D texture array of 5 layers of rows x columns texels, stored as one float image of rows x "
                 "(5 * columns) pixels, layer 0 on top; layer m holds quantiles 4m .. 4m+3 (RGBA) over "
                 "their conditional mean; texel (r, c): ln N = logNMin + r logNStep, shape coordinate "
                 "coordinateMin + c coordinateStep; uv = ((x + 0.5) / rows, (y + 0.5) / columns), x, y "
                 "those coordinates in texels, clamped to [0, rows - 1] and [0, columns - 1]"},
                {"probe", std::vector<float>(law.values.begin(), law.values.begin() + kQuantileCount)}};
    j["light"] = {{"file", std::string(kLightFile)},
                  {"nodes", lut.light.nodes},
                  {"layout",
                   "a 2D texture of nodes x 1 texels, float: R, G = the light's transmittances tau1 / T(c_l), "
                   "tau2 / T(c_l)^2 at theta_l = 90 deg * (1 - (1 - x / (nodes - 1))^2); u = (x + 0.5) / nodes, "
                   "x = (1 - sqrt(1 - theta_l / 90 deg)) (nodes - 1), v = 0.5"},
                  {"probe", std::vector<float>(lut.light.values.begin(), lut.light.values.begin() + 2)}};
    j["tolerance"] = report.tolerance;
    nlohmann::ordered_json textures = nlohmann::ordered_json::array();
    for (size_t i = 0; i < report.textures.size(); ++i) {
        const ExportedTexture& t = report.textures[i];
        nlohmann::ordered_json tj;
        tj["index"] = i;
        tj["name"] = t.name;
        tj["file"] = t.file;
        std::vector<std::string> channels;
        for (int ch : engine_textures()[i].channels) channels.push_back(channel_label(ch));
        tj["channels"] = channels;
        tj["storage"] = t.half ? "half" : "float";
        tj["halfAllowed"] = t.half_allowed;
        nlohmann::ordered_json errors;
        for (const HalfError& e : t.errors) errors[e.channel] = error_json(e);
        tj["halfError"] = errors;
        textures.push_back(tj);
    }
    j["textures"] = textures;
    // Probes: texel values as stored, at positions that tell a flipped, transposed or misordered
    // upload from a right one (the first and last texel, the first texel of layer 1, and the
    // largest N of level 0).
    size_t peak = 0;
    for (size_t t = 0; t < lut.texels_per_level(); ++t)
        if (lut.value(kChannelN, t) > lut.value(kChannelN, peak)) peak = t;
    std::vector<size_t> probe_texels = {0, lut.texel_count() - 1, peak};
    if (report.layers > 1) probe_texels.insert(probe_texels.begin() + 1, size_t(c.theta_d_res) * c.theta_h_res);
    nlohmann::ordered_json probes = nlohmann::ordered_json::array();
    for (size_t t : probe_texels) {
        nlohmann::ordered_json p;
        p["layer"] = t / (size_t(c.theta_d_res) * c.theta_h_res);
        p["row"] = t / c.theta_h_res % c.theta_d_res;
        p["column"] = t % c.theta_h_res;
        for (size_t i = 0; i < report.textures.size(); ++i) {
            std::vector<float> v;
            for (int ch : engine_textures()[i].channels) {
                float x = ch < 0 ? 0.0f : lut.value(ch, t);
                v.push_back(report.textures[i].half ? as_half(x) : x);
            }
            p[report.textures[i].name] = v;
        }
        probes.push_back(p);
    }
    j["probes"] = probes;
    j["config"] = to_toml(c);

    // Everything staged, then renamed into place.
    bool created = prepare_folder(folder, "-o");
    bool created_layers = false;
    const std::string layers_folder = folder + "/layers";
    std::vector<std::pair<std::string, std::string>> staged;  // (temporary, target)
    try {
        if (options.split_layers) created_layers = prepare_folder(layers_folder, "-o (its layers/ folder)");
        for (size_t i = 0; i < report.textures.size(); ++i) {
            const ExportedTexture& t = report.textures[i];
            std::string path = folder + "/" + t.file;
            staged.emplace_back(
                stage_texture(lut, engine_textures()[i], t.half, 0, report.layers, path, options.cancel), path);
            for (int layer = 0; options.split_layers && layer < report.layers; ++layer) {
                char name[64];
                std::snprintf(name, sizeof name, "/%s_%03d.exr", t.name.c_str(), layer);
                std::string layer_path = layers_folder + name;
                staged.emplace_back(
                    stage_texture(lut, engine_textures()[i], t.half, layer, 1, layer_path, options.cancel), layer_path);
            }
        }
        const std::string law_path = folder + "/" + kLawFile;
        staged.emplace_back(stage_law(lut, law_path, options.cancel), law_path);
        const std::string light_path = folder + "/" + kLightFile;
        staged.emplace_back(stage_light(lut, light_path, options.cancel), light_path);
        report.json_file = folder + "/" + kExportJsonName;
        staged.emplace_back(detail::stage_bytes(report.json_file, j.dump(2) + "\n"), report.json_file);
        if (options.cancel && *options.cancel) throw LutWriteCancelled();
        // Every target checked again before the first rename, so that one refused now changes nothing.
        for (const auto& [temp, path] : staged) detail::check_target(path, "an exported texture");
    } catch (...) {
        for (const auto& [temp, path] : staged) ::unlink(temp.c_str());
        if (created_layers) ::rmdir(layers_folder.c_str());
        if (created) ::rmdir(folder.c_str());
        throw;
    }
    for (size_t i = 0; i < staged.size(); ++i) {
        try {
            detail::commit_staged(staged[i].first, staged[i].second, "an exported texture");
        } catch (...) {
            for (size_t k = i + 1; k < staged.size(); ++k) ::unlink(staged[k].first.c_str());
            throw;
        }
    }
    report.files = staged.size();
    return report;
}

}  // namespace sparkle
