// SPDX-License-Identifier: Apache-2.0
// `sparkle export` (docs/lut-format.md §7 and §13): the engine textures hold the LUT's channels in
// the texture-array layout the shaders read, as OpenImageIO (an independent reader) sees them;
// half floats only where the error they add, measured on the file read back, is within the
// tolerance; the JSON's probes match the files; a texture array sampled as a GPU does (texel
// centres, clamp to edge, the φ_d lerp in the shader) gives the reference consumer's lookup; and
// a failed export changes no file.
#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfIntAttribute.h>
#include <gtest/gtest.h>
#include <half.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>

#include "sparkle/baker.hpp"
#include "sparkle/consumer.hpp"
#include "sparkle/export.hpp"
#include "test_support.hpp"

using namespace sparkle;
namespace fs = std::filesystem;

namespace {

const Lut& small_lut() {
    static const Lut lut = bake(test::small_config());
    return lut;
}

// The small LUT as a file, for the CLI; its folder is removed at exit.
struct LutFile {
    std::string folder = test::make_temp_dir("export-lut"), path = folder + "/small.exr";
    LutFile() { write_lut(path, small_lut()); }
    ~LutFile() { fs::remove_all(folder); }
};
const std::string& small_lut_file() {
    static const LutFile file;
    return file.path;
}

struct Image {
    int width = 0, height = 0;
    bool half = false;
    std::vector<float> rgba[4];  // planar, row-major
    float at(int c, int x, int y) const { return rgba[c][size_t(y) * width + x]; }
};

// Reads an exported texture through OpenEXR's converting reader (half channels arrive as float).
Image read_image(const std::string& path) {
    Imf::InputFile file(path.c_str());
    const Imath::Box2i w = file.header().dataWindow();
    Image im;
    im.width = w.max.x - w.min.x + 1;
    im.height = w.max.y - w.min.y + 1;
    const char* names[4] = {"R", "G", "B", "A"};
    Imf::FrameBuffer frame;
    for (int c = 0; c < 4; ++c) {
        const Imf::Channel* ch = file.header().channels().findChannel(names[c]);
        EXPECT_NE(ch, nullptr) << path << " has no channel " << names[c];
        if (ch) im.half = ch->type == Imf::HALF;
        im.rgba[c].assign(size_t(im.width) * im.height, -1.0f);
        frame.insert(names[c],
                     Imf::Slice(Imf::FLOAT, (char*)im.rgba[c].data(), sizeof(float), sizeof(float) * im.width));
    }
    file.setFrameBuffer(frame);
    file.readPixels(w.min.y, w.max.y);
    return im;
}

std::string read_text(const std::string& path) {
    std::ifstream in(path);
    return std::string(std::istreambuf_iterator<char>(in), {});
}

std::string quote(const std::string& s) { return "'" + s + "'"; }

std::string describe(const test::CommandResult& r) {
    return "exit " + std::to_string(r.exit_code) + "\nstdout:\n" + r.out + "\nstderr:\n" + r.err;
}

std::map<std::string, std::string> folder_contents(const std::string& dir) {
    std::map<std::string, std::string> files;
    for (const auto& e : fs::recursive_directory_iterator(dir))
        files[fs::relative(e.path(), dir).string()] = e.is_symlink()        ? "link"
                                                      : e.is_regular_file() ? read_text(e.path())
                                                                            : "dir";
    return files;
}

// The measure of export.hpp, computed here from the values read back from the file.
double stored_error(const Lut& lut, int channel, size_t texel, float stored) {
    const float x = lut.value(channel, texel);
    double diff = std::fabs(double(stored) - double(x));
    if (diff == 0) return 0;
    if (channel >= SPK_CH_QUANTILE && channel < SPK_CH_QUANTILE + kQuantileCount) {
        double spread = double(lut.value(SPK_CH_QUANTILE + 14, texel)) - double(lut.value(SPK_CH_QUANTILE + 5, texel));
        return spread > 0 ? diff / spread : diff / std::fabs(double(x));
    }
    if (channel == SPK_CH_SHAPE) return diff / double(lut.shape.coordinate_step);
    return channel == SPK_CH_P0 ? diff : diff / std::fabs(double(x));
}

}  // namespace

TEST(Export, TexturesAreTheLutChannelsInTheTextureArrayLayout) {
    const Lut& lut = small_lut();
    const BakeConfig& c = lut.config;
    std::string dir = test::make_temp_dir("export-layout") + "/textures";
    ExportOptions options;
    options.storage = TextureStorage::Float;
    options.split_layers = true;
    ExportReport report = export_engine_textures(lut, dir, options);
    const int layers = c.levels * c.phi_d_res;
    EXPECT_EQ(report.layers, layers);
    EXPECT_EQ(report.files, engine_textures().size() * (1 + layers) + 3);  // + the law, the light, the JSON
    ASSERT_EQ(report.textures.size(), 4u);
    for (size_t t = 0; t < engine_textures().size(); ++t) {
        const EngineTexture& tex = engine_textures()[t];
        Image im = read_image(dir + "/" + report.textures[t].file);
        ASSERT_EQ(im.width, c.theta_h_res);
        ASSERT_EQ(im.height, layers * c.theta_d_res);
        EXPECT_FALSE(im.half);
        // Layer L = level·phiDRes + k, its row j, column i: image row L·thetaDRes + j.
        size_t wrong = 0;
        for (int level = 0; level < c.levels; ++level)
            for (int k = 0; k < c.phi_d_res; ++k)
                for (int j = 0; j < c.theta_d_res; ++j)
                    for (int i = 0; i < c.theta_h_res; ++i) {
                        int row = (level * c.phi_d_res + k) * c.theta_d_res + j;
                        size_t texel = lut.texel_index(level, k, j, i);
                        for (int ch = 0; ch < 4; ++ch) {
                            float want = tex.channels[ch] < 0 ? 0.0f : lut.value(tex.channels[ch], texel);
                            wrong += im.at(ch, i, row) != want;
                        }
                    }
        EXPECT_EQ(wrong, 0u) << tex.name;
        // The split layers are the same pixels, a file per layer.
        for (int layer : {0, layers / 2, layers - 1}) {
            char name[64];
            std::snprintf(name, sizeof name, "/layers/%s_%03d.exr", tex.name, layer);
            Image slice = read_image(dir + name);
            ASSERT_EQ(slice.width, c.theta_h_res);
            ASSERT_EQ(slice.height, c.theta_d_res);
            for (int ch = 0; ch < 4; ++ch)
                for (int j = 0; j < c.theta_d_res; ++j)
                    for (int i = 0; i < c.theta_h_res; ++i)
                        ASSERT_EQ(slice.at(ch, i, j), im.at(ch, i, layer * c.theta_d_res + j)) << name;
        }
    }
    // The shape law: layer m, row c (the coordinate's column), column r (the ln N row), RGBA =
    // quantiles 4m … 4m + 3.
    const ShapeLaw& law = lut.shape;
    Image im = read_image(dir + "/" + kLawFile);
    ASSERT_EQ(im.width, law.rows);
    ASSERT_EQ(im.height, kLawLayers * law.columns);
    EXPECT_FALSE(im.half);
    size_t wrong = 0;
    for (int m = 0; m < kLawLayers; ++m)
        for (int col = 0; col < law.columns; ++col)
            for (int r = 0; r < law.rows; ++r)
                for (int ch = 0; ch < 4; ++ch)
                    wrong += im.at(ch, r, m * law.columns + col) !=
                             law.values[(size_t(col) * law.rows + r) * kQuantileCount + 4 * m + ch];
    EXPECT_EQ(wrong, 0u) << "law";
    // The light table: nodes × 1, R, G = τ₁, τ₂.
    Image light = read_image(dir + "/" + kLightFile);
    ASSERT_EQ(light.width, lut.light.nodes);
    ASSERT_EQ(light.height, 1);
    for (int x = 0; x < lut.light.nodes; ++x) {
        EXPECT_EQ(light.at(0, x, 0), lut.light.values[2 * size_t(x)]);
        EXPECT_EQ(light.at(1, x, 0), lut.light.values[2 * size_t(x) + 1]);
        EXPECT_EQ(light.at(2, x, 0), 0.0f);
    }
    fs::remove_all(fs::path(dir).parent_path());
}

// OpenImageIO, a reader independent of OpenEXR's API used by the writer: four channels R, G, B,
// A of the stated type and size, and per-channel extremes equal to the LUT channel's.
TEST(Export, OpenImageIoReadsEachTextureAsStated) {
    ASSERT_EQ(test::run_command("command -v oiiotool").exit_code, 0) << "oiiotool missing (openimageio-tools)";
    const Lut& lut = small_lut();
    std::string dir = test::make_temp_dir("export-oiio") + "/textures";
    ExportReport report = export_engine_textures(lut, dir);
    const int height = lut.config.levels * lut.config.phi_d_res * lut.config.theta_d_res;
    for (size_t t = 0; t < report.textures.size(); ++t) {
        const ExportedTexture& tex = report.textures[t];
        std::string path = dir + "/" + tex.file;
        test::CommandResult info = test::run_command("oiiotool --info -v --stats " + quote(path));
        ASSERT_EQ(info.exit_code, 0) << describe(info);
        std::string header = std::to_string(lut.config.theta_h_res) + " x +" + std::to_string(height) +
                             ", 4 channel, " + (tex.half ? "half" : "float") + " openexr";
        EXPECT_TRUE(std::regex_search(info.out, std::regex(header))) << "expected \"" << header << "\" in\n"
                                                                     << info.out;
        EXPECT_NE(info.out.find("channel list: R, G, B, A"), std::string::npos) << info.out;
        std::smatch m;
        ASSERT_TRUE(std::regex_search(info.out, m, std::regex("Stats Min: ([^\\n(]*)")));
        std::istringstream mins(m[1].str());
        ASSERT_TRUE(std::regex_search(info.out, m, std::regex("Stats Max: ([^\\n(]*)")));
        std::istringstream maxs(m[1].str());
        for (int ch = 0; ch < 4; ++ch) {
            int channel = engine_textures()[t].channels[ch];
            float lo = 0, hi = 0;
            if (channel >= 0) {
                lo = hi = lut.value(channel, 0);
                for (size_t x = 0; x < lut.texel_count(); ++x) {
                    lo = std::min(lo, lut.value(channel, x));
                    hi = std::max(hi, lut.value(channel, x));
                }
            }
            if (tex.half) {
                lo = float(half(lo));
                hi = float(half(hi));
            }
            double oiio_lo, oiio_hi;
            mins >> oiio_lo;
            maxs >> oiio_hi;
            // oiiotool prints six decimals.
            EXPECT_NEAR(oiio_lo, lo, 5e-7 + 1e-6 * std::fabs(lo)) << tex.file << " channel " << ch;
            EXPECT_NEAR(oiio_hi, hi, 5e-7 + 1e-6 * std::fabs(hi)) << tex.file << " channel " << ch;
        }
    }
    fs::remove_all(fs::path(dir).parent_path());
}

// --storage auto: a half texture's every value, read back, is within the tolerance of the LUT's
// by the channel's measure, and the stated worst error is the worst one found; a float texture
// has a channel whose half rounding would exceed it.
TEST(Export, HalfOnlyWhereItsMeasuredErrorIsWithinTheTolerance) {
    const Lut& lut = small_lut();
    std::string dir = test::make_temp_dir("export-half") + "/textures";
    ExportReport report = export_engine_textures(lut, dir);
    EXPECT_DOUBLE_EQ(report.tolerance, lut.config.tolerance);
    size_t halves = 0, floats = 0;
    for (size_t t = 0; t < report.textures.size(); ++t) {
        const ExportedTexture& tex = report.textures[t];
        Image im = read_image(dir + "/" + tex.file);
        EXPECT_EQ(im.half, tex.half) << tex.file;
        (tex.half ? halves : floats)++;
        for (int ch = 0; ch < 4; ++ch) {
            int channel = engine_textures()[t].channels[ch];
            if (channel < 0) continue;
            double worst = 0, worst_if_half = 0;
            for (size_t x = 0; x < lut.texel_count(); ++x) {
                int i = int(x % lut.config.theta_h_res), row = int(x / lut.config.theta_h_res);
                worst = std::max(worst, stored_error(lut, channel, x, im.at(ch, i, row)));
                float h = float(half(lut.value(channel, x)));
                worst_if_half = std::max(worst_if_half, std::isfinite(h) ? stored_error(lut, channel, x, h) : INFINITY);
            }
            const HalfError* stated = nullptr;
            for (const HalfError& e : tex.errors)
                if (e.channel == channel_names()[channel]) stated = &e;
            ASSERT_NE(stated, nullptr);
            EXPECT_DOUBLE_EQ(stated->max_error, worst_if_half) << stated->channel;
            if (tex.half) {
                EXPECT_LE(worst, report.tolerance) << tex.file << " " << stated->channel;
                EXPECT_DOUBLE_EQ(worst, worst_if_half) << stated->channel;
            } else {
                EXPECT_EQ(worst, 0.0) << tex.file << " is float: exact";
            }
        }
        bool any_over = false;
        for (const HalfError& e : tex.errors) any_over |= !(e.max_error <= report.tolerance);
        EXPECT_EQ(tex.half, !any_over) << tex.file;
    }
    EXPECT_GT(halves, 0u) << "the default tolerance: every texel texture of the small LUT fits half";
    // At --tolerance 0.001 both kinds occur: mean, sparkle and var fit half (its rounding is within
    // 2⁻¹¹ = 4.9e-4 relative), np0 does not (the shape coordinate's rounding is up to 2⁻¹⁰ at Δ ≈ 2,
    // 4e-3 of the law's column step).
    ExportOptions tight;
    tight.tolerance = 1e-3;
    ExportReport mixed = export_engine_textures(lut, dir, tight);
    size_t mixed_halves = 0;
    for (const ExportedTexture& tex : mixed.textures) mixed_halves += tex.half;
    EXPECT_FALSE(mixed.textures[0].half) << "np0";
    EXPECT_EQ(mixed_halves, 3u);
    (void)floats;
    fs::remove_all(fs::path(dir).parent_path());
}

TEST(Export, JsonStatesTheLayoutAndItsProbesAreTheFilesTexels) {
    const Lut& lut = small_lut();
    const BakeConfig& c = lut.config;
    std::string dir = test::make_temp_dir("export-json") + "/textures";
    ExportReport report = export_engine_textures(lut, dir);
    nlohmann::json j = nlohmann::json::parse(read_text(dir + "/" + kExportJsonName));
    EXPECT_EQ(j["thetaHRes"], c.theta_h_res);
    EXPECT_EQ(j["thetaDRes"], c.theta_d_res);
    EXPECT_EQ(j["phiDRes"], c.phi_d_res);
    EXPECT_EQ(j["levels"], c.levels);
    EXPECT_EQ(j["layers"], c.levels * c.phi_d_res);
    EXPECT_EQ(float(j["baseFootprint"]), float(c.base_texel * c.base_texel));
    EXPECT_EQ(float(j["baseTexel"]), float(c.base_texel));
    ASSERT_EQ(j["quantileLevels"].size(), size_t(kQuantileCount));
    for (int q = 0; q < kQuantileCount; ++q) EXPECT_EQ(float(j["quantileLevels"][q]), float(quantile_levels()[q]));
    EXPECT_EQ(float(j["resinIndex"]), float(c.resin_index));
    EXPECT_EQ(float(j["sourceRadius"]), float(c.source_diameter * M_PI / 360));
    EXPECT_EQ(float(j["thetaHWarp"]), float(theta_h_warp(c)));
    EXPECT_EQ(float(j["thetaHMax"]), float(axis_domain(c).theta_h_max));
    EXPECT_EQ(float(j["thetaDAirMax"]), float(axis_domain(c).theta_d_air_max));
    ASSERT_EQ(j["textures"].size(), 4u);
    std::map<std::string, Image> images;
    for (size_t t = 0; t < 4; ++t) {
        const auto& tj = j["textures"][t];
        EXPECT_EQ(tj["index"], t);
        EXPECT_EQ(tj["storage"], report.textures[t].half ? "half" : "float");
        images[tj["name"]] = read_image(dir + "/" + std::string(tj["file"]));
        EXPECT_EQ(images[tj["name"]].half, tj["storage"] == "half");
    }
    EXPECT_EQ(j["textures"][0]["channels"], nlohmann::json({"N", "P0", "shape", "0"}));
    const ShapeLaw& law = lut.shape;
    EXPECT_EQ(j["law"]["file"], kLawFile);
    EXPECT_EQ(j["law"]["rows"], law.rows);
    EXPECT_EQ(j["law"]["columns"], law.columns);
    EXPECT_EQ(j["law"]["layers"], kLawLayers);
    EXPECT_EQ(float(j["law"]["logNMin"]), law.log_n_min);
    EXPECT_EQ(float(j["law"]["logNStep"]), law.log_n_step);
    EXPECT_EQ(float(j["law"]["coordinateMin"]), law.coordinate_min);
    EXPECT_EQ(float(j["law"]["coordinateStep"]), law.coordinate_step);
    EXPECT_EQ(j["light"]["file"], kLightFile);
    EXPECT_EQ(j["light"]["nodes"], lut.light.nodes);
    EXPECT_EQ(float(j["light"]["probe"][0]), lut.light.values[0]);
    Image law_image = read_image(dir + "/" + kLawFile);
    for (int q = 0; q < kQuantileCount; ++q)
        EXPECT_EQ(float(j["law"]["probe"][q]), law_image.at(q % 4, 0, (q / 4) * law.columns)) << "law probe " << q;
    ASSERT_GE(j["probes"].size(), 4u);
    for (const auto& p : j["probes"]) {
        int row = int(p["layer"]) * c.theta_d_res + int(p["row"]), column = p["column"];
        for (auto& [name, im] : images)
            for (int ch = 0; ch < 4; ++ch)
                EXPECT_EQ(float(p[name][ch]), im.at(ch, column, row)) << name << " probe " << p.dump();
    }
    EXPECT_EQ(config_from_toml(j["config"]).theta_h_res, c.theta_h_res);
    fs::remove_all(fs::path(dir).parent_path());
}

// The textures as a GPU samples them give the reference consumer's lookup at random directions:
// the recipe of docs/lut-format.md §4, §5 and §8 written here from the document, not from the
// consumer (the refracted directions' half/difference angles, texel coordinates (c + ½)/res with
// texel i at c = i, clamp to edge, bilinear within a layer, the φ_d lerp, the air factors, the law
// of the sum from the law texture at the pixel's N), as shaders/sparkle_lut.glsl and .hlsl do:
// exactly (to float rounding) from float textures, within the half error from half ones.
TEST(Export, TextureArraysSampledAsTheShadersDoGiveTheConsumersLookup) {
    const Lut& lut = small_lut();
    const BakeConfig& c = lut.config;
    std::string dir = test::make_temp_dir("export-sample") + "/textures";
    ExportReport report = export_engine_textures(lut, dir);
    std::vector<Image> images;
    for (const ExportedTexture& t : report.textures) images.push_back(read_image(dir + "/" + t.file));
    const Image law = read_image(dir + "/" + kLawFile);
    const Image light_image = read_image(dir + "/" + kLightFile);
    nlohmann::json j = nlohmann::json::parse(read_text(dir + "/" + kExportJsonName));
    const double n = j["resinIndex"], rho = j["sourceRadius"], warp = j["thetaHWarp"];
    const double theta_h_max = j["thetaHMax"], theta_d_air_max = j["thetaDAirMax"];
    const int rows = j["law"]["rows"], columns = j["law"]["columns"];
    const double log_n_min = j["law"]["logNMin"], log_n_step = j["law"]["logNStep"];
    const double coordinate_min = j["law"]["coordinateMin"], coordinate_step = j["law"]["coordinateStep"];
    LutSampler sampler(lut);
    // Bilinear at continuous texel coordinates (x, y) of a w × h layer starting at image row `base`.
    auto bilinear = [](const Image& im, int ch, double x, double y, int w, int h, int base) {
        x = std::clamp(x, 0.0, double(w - 1));
        y = std::clamp(y, 0.0, double(h - 1));
        int x0 = int(x), y0 = int(y), x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
        double fx = x - x0, fy = y - y0;
        return (im.at(ch, x0, base + y0) * (1 - fx) + im.at(ch, x1, base + y0) * fx) * (1 - fy) +
               (im.at(ch, x0, base + y1) * (1 - fx) + im.at(ch, x1, base + y1) * fx) * fy;
    };
    const int light_nodes = j["light"]["nodes"];
    auto transmittance = [n](double cos_i) {
        double cos_t = std::sqrt(1 - (1 - cos_i * cos_i) / (n * n));
        double rs = (cos_i - n * cos_t) / (cos_i + n * cos_t), rp = (n * cos_i - cos_t) / (n * cos_i + cos_t);
        return 1 - 0.5 * (rs * rs + rp * rp);
    };
    test::CounterRng rng(20261221);
    double worst_float = 0, worst_half = 0, worst_quantile = 0;
    const int samples = 2000;
    for (int s = 0; s < samples; ++s) {
        // Directions uniform over the hemisphere; every level.
        double l[3], v[3], li[3], vi[3];
        for (double* w : {l, v}) {
            double z = rng.uniform(s, w == l ? 0 : 1, 0), phi = 2 * M_PI * rng.uniform(s, w == l ? 0 : 1, 1);
            double r = std::sqrt(1 - z * z);
            w[0] = r * std::cos(phi);
            w[1] = r * std::sin(phi);
            w[2] = z;
        }
        for (int k = 0; k < 2; ++k) {
            li[k] = l[k] / n;
            vi[k] = v[k] / n;
        }
        li[2] = std::sqrt(1 - li[0] * li[0] - li[1] * li[1]);
        vi[2] = std::sqrt(1 - vi[0] * vi[0] - vi[1] * vi[1]);
        int level = s % c.levels;
        TexelStats want = sampler.lookup(l, v, level);
        HalfDiffAngles a = half_diff_angles(li, vi);
        double x = std::pow(a.theta_h / theta_h_max, 1 / warp) * (c.theta_h_res - 1);
        double y = std::asin(std::min(1.0, n * std::sin(a.theta_d))) / theta_d_air_max * (c.theta_d_res - 1);
        double kx = std::clamp(a.phi_d / M_PI * (c.phi_d_res - 1), 0.0, double(c.phi_d_res - 1));
        int k0 = int(kx), k1 = std::min(k0 + 1, c.phi_d_res - 1);
        double f = kx - k0;
        auto sample = [&](size_t t, int ch) {
            return bilinear(images[t], ch, x, y, c.theta_h_res, c.theta_d_res,
                            (level * c.phi_d_res + k0) * c.theta_d_res) *
                       (1 - f) +
                   bilinear(images[t], ch, x, y, c.theta_h_res, c.theta_d_res,
                            (level * c.phi_d_res + k1) * c.theta_d_res) *
                       f;
        };
        // The air factors: the sun's disk is wholly above the horizon here unless within ρ of it;
        // τ₁, τ₂ from the light texture, linear between its texels.
        double light = l[2];
        if (l[2] * l[2] <= std::sin(rho) * std::sin(rho))
            light = source_irradiance(rho, l[2]) / (M_PI * std::sin(rho) * std::sin(rho));
        const double lx = (1 - std::sqrt(1 - std::acos(l[2]) / (M_PI / 2))) * (light_nodes - 1);
        const double t_l = transmittance(light);
        const double tau1 = bilinear(light_image, 0, lx, 0, light_nodes, 1, 0) * t_l;
        const double tau2 = bilinear(light_image, 1, lx, 0, light_nodes, 1, 0) * t_l * t_l;
        const double t_v = transmittance(v[2]), t_lv = tau1 * t_v, t2_lv = tau2 * t_v * t_v;
        double got[4][3];
        got[0][0] = sample(0, 0) * light;
        for (int ch = 0; ch < 3; ++ch) {
            got[1][ch] = sample(1, ch) * t_lv;
            got[2][ch] = sample(2, ch) * t_lv / light;
            got[3][ch] = sample(3, ch) * t2_lv / light;
        }
        const double* ref[4] = {&want.count, want.mean, want.sparkle, want.var};
        for (size_t t = 0; t < 4; ++t)
            for (int ch = 0; ch < (t == 0 ? 1 : 3); ++ch) {
                double error = std::fabs(got[t][ch] - ref[t][ch]) / std::max(std::fabs(ref[t][ch]), 1e-30);
                if (report.textures[t].half) worst_half = std::max(worst_half, error);
                else worst_float = std::max(worst_float, error);
            }
        // The law at this pixel's N and its interpolated shape coordinate.
        const double count = got[0][0], coordinate = sample(0, 2);
        double nx = (std::log(std::max(count, 1e-30)) - log_n_min) / log_n_step;
        double ny = columns > 1 ? (coordinate - coordinate_min) / coordinate_step : 0.0;
        const double conditional = count > 0 ? count / -std::expm1(-count) : 1.0;
        for (int q = 0; q < kQuantileCount; ++q) {
            double value = bilinear(law, q % 4, nx, ny, rows, columns, (q / 4) * columns) * conditional;
            worst_quantile = std::max(worst_quantile, std::fabs(value - want.quantile[q]) /
                                                          std::max(want.quantile[14] - want.quantile[5], 1e-30));
        }
    }
    EXPECT_LT(worst_float, 1e-5) << "float textures against the consumer, " << samples << " lookups";
    // An interpolation of half values is within the largest half error of the corners (a convex
    // combination).
    EXPECT_LT(worst_half, 2 * report.tolerance) << "half textures against the consumer";
    // The law is float; it is read at the N and coordinate of np0, within its half error where np0 is half.
    EXPECT_LT(worst_quantile, report.textures[0].half ? 2 * report.tolerance : 1e-5)
        << "the law texture against the consumer's quantiles (of the spread)";
    fs::remove_all(fs::path(dir).parent_path());
}

TEST(Export, HalfRefusedWhereATextureExceedsTheToleranceAndNothingIsWritten) {
    std::string base = test::make_temp_dir("export-refuse");
    std::string dir = base + "/textures";
    test::CommandResult r = test::run_command(test::cli_path() + " export " + quote(small_lut_file()) + " -o " +
                                              quote(dir) + " --storage half --tolerance 0.001");
    EXPECT_EQ(r.exit_code, 2) << describe(r);
    EXPECT_NE(r.err.find("--storage = half"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("--tolerance = 0.001"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("np0: channel shape"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("nothing was written"), std::string::npos) << r.err;
    EXPECT_TRUE(r.out.empty());
    EXPECT_FALSE(fs::exists(dir)) << "the folder must not be created";
    fs::remove_all(base);
}

TEST(Export, CliReportsAndJsonSummary) {
    std::string base = test::make_temp_dir("export-cli");
    std::string dir = base + "/textures";
    test::CommandResult r = test::run_command(test::cli_path() + " export " + quote(small_lut_file()) + " -o " +
                                              quote(dir) + " --json");
    ASSERT_EQ(r.exit_code, 0) << describe(r);
    nlohmann::json j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["folder"], dir);
    EXPECT_EQ(j["files"], 7);  // four textures, the law, the light and the JSON
    ASSERT_EQ(j["textures"].size(), 4u);
    for (const auto& t : j["textures"]) EXPECT_TRUE(fs::is_regular_file(std::string(t["file"]))) << t["file"];
    test::CommandResult text = test::run_command(test::cli_path() + " export " + quote(small_lut_file()) + " -o " +
                                                 quote(dir) + " --storage float");
    ASSERT_EQ(text.exit_code, 0) << describe(text);
    EXPECT_NE(text.out.find("np0.exr"), std::string::npos) << text.out;
    EXPECT_NE(text.out.find("float"), std::string::npos) << text.out;
    fs::remove_all(base);
}

TEST(Export, BadOptionsAreRefusedWithTheirValue) {
    std::string base = test::make_temp_dir("export-bad");
    std::ofstream(base + "/file") << "x";
    const std::string lut = quote(small_lut_file());
    struct Case {
        std::string args, expect;
    } cases[] = {
        {lut + " -o " + quote(base + "/file"), "is a regular file, not a folder"},
        {lut + " -o " + quote(base + "/missing/textures"), "cannot create the folder -o = "},
        {lut + " -o " + quote(base + "/t") + " --storage quarter", "--storage"},
        {lut + " -o " + quote(base + "/t") + " --tolerance 0", "--tolerance = 0 is not a half-float error bound"},
        {lut + " -o " + quote(base + "/t") + " --tolerance 1", "allowed 0 < t < 1"},
        {quote(base + "/none.exr") + " -o " + quote(base + "/t"), "cannot open"},
        {lut + " -o -", "-o = -"},
        {lut, "-o"},
    };
    for (const Case& c : cases) {
        test::CommandResult r = test::run_command(test::cli_path() + " export " + c.args);
        EXPECT_EQ(r.exit_code, 2) << c.args << "\n" << describe(r);
        EXPECT_NE(r.err.find("sparkle export: error:"), std::string::npos) << c.args << "\n" << r.err;
        EXPECT_NE(r.err.find(c.expect), std::string::npos) << c.args << "\n" << r.err;
        EXPECT_TRUE(r.out.empty()) << c.args;
    }
    EXPECT_FALSE(fs::exists(base + "/t"));
    fs::remove_all(base);
}

// A re-export into an engine's folder replaces the textures and keeps its other files (Unity's
// .meta files hold the import settings); an export that fails — a target that is a symbolic
// link, a cancel, a file size limit like a full disk — changes no file and leaves no temporary.
TEST(Export, FailedExportChangesNoFileAndAReExportKeepsOtherFiles) {
    const Lut& lut = small_lut();
    std::string base = test::make_temp_dir("export-atomic");
    std::string dir = base + "/textures";
    ExportOptions float_storage;
    float_storage.storage = TextureStorage::Float;
    export_engine_textures(lut, dir, float_storage);
    std::ofstream(dir + "/mean.exr.meta") << "fileFormatVersion: 2\n";
    auto before = folder_contents(dir);

    // A symbolic link where a texture goes.
    fs::rename(dir + "/var.exr", base + "/q4");
    fs::create_symlink(base + "/q4", dir + "/var.exr");
    auto with_link = folder_contents(dir);
    try {
        export_engine_textures(lut, dir);
        ADD_FAILURE() << "an export over a symbolic link must fail";
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find("var.exr exists and is a symbolic link"), std::string::npos) << e.what();
    }
    EXPECT_EQ(folder_contents(dir), with_link);
    fs::remove(dir + "/var.exr");
    fs::rename(base + "/q4", dir + "/var.exr");

    // Cancelled.
    std::atomic<bool> cancel{true};
    ExportOptions cancelled;
    cancelled.cancel = &cancel;
    EXPECT_THROW(export_engine_textures(lut, dir, cancelled), LutWriteCancelled);
    EXPECT_EQ(folder_contents(dir), before);

    // A file size limit (EFBIG, as a full disk fails the write): the CLI reports it, exit 2.
    size_t largest = 0;
    for (const auto& [name, bytes] : before) largest = std::max(largest, bytes.size());
    const std::string limit = std::to_string(std::max<size_t>(1, largest / 2 / 1024));  // 1 KiB blocks
    test::CommandResult r = test::run_command("ulimit -f " + limit + "; " + test::cli_path() + " export " +
                                              quote(small_lut_file()) + " -o " + quote(dir) + " --storage float");
    EXPECT_EQ(r.exit_code, 2) << describe(r);
    EXPECT_NE(r.err.find("File too large"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("no file of " + dir + " was changed"), std::string::npos) << r.err;
    EXPECT_EQ(folder_contents(dir), before);

    // A re-export in half: textures replaced, the .meta file kept.
    ExportReport report = export_engine_textures(lut, dir);
    auto after = folder_contents(dir);
    EXPECT_EQ(after.at("mean.exr.meta"), before.at("mean.exr.meta"));
    EXPECT_EQ(after.size(), before.size()) << "no temporaries left";
    for (const ExportedTexture& t : report.textures)
        if (t.half) EXPECT_NE(after.at(t.file), before.at(t.file)) << t.file;
    fs::remove_all(base);
}
