#include <ImfChannelList.h>
#include <ImfFloatAttribute.h>
#include <ImfFloatVectorAttribute.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfIntAttribute.h>
#include <ImfOutputFile.h>
#include <ImfStringAttribute.h>
#include <ImfThreading.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "sparkle/bake_setup.hpp"
#include "sparkle/lut.hpp"
#include "sparkle/shape_table.hpp"

namespace sparkle {
namespace {

const char* kUnits =
    "N: mean sparkle count in the texel footprint (1); P0: probability of no sparkle (1); "
    "mean: <L>/E, mean flake luminance per unit irradiance (sr^-1); sparkle: <L_1>/E, mean "
    "luminance of one sparkle spread over the footprint (sr^-1); var: variance of the texel's "
    "sparkle sum / E^2 (sr^-2); quantile: quantiles of the sum given at least one sparkle, in "
    "units of one mean sparkle (1); method: the law of the sum that served the texel (code: 0 "
    "exact table, 1 Cornish-Fisher, 2 Gaussian); source: how the source entered (code: 0 "
    "small-source formula, 1 disk integrated); footprints: mm^2; distances: m; angles: radians";

const char* kAxes =
    "x: i in [0, thetaHRes), theta_h = (pi/2) ((i + 0.5) / thetaHRes)^2; "
    "y: ((level * phiDRes + k) * thetaDRes + j), theta_d = (pi/2) (j + 0.5) / thetaDRes, "
    "phi_d = pi (k + 0.5) / phiDRes; level: footprint baseFootprint * 4^level, distance ×2 per level";

std::string join(const std::vector<float>& v) {
    std::ostringstream out;
    for (size_t i = 0; i < v.size(); ++i) out << (i ? " " : "") << format_number(v[i]);
    return out.str();
}

template <class A>
const A& attribute(const Imf::Header& h, const char* name, const std::string& path) {
    const A* a = h.findTypedAttribute<A>(name);
    if (!a) throw std::runtime_error(path + ": not a sparkle LUT (missing attribute " + name + ")");
    return *a;
}

}  // namespace

const std::vector<std::string>& channel_names() {
    static const std::vector<std::string> names = [] {
        std::vector<std::string> n = {"N", "P0"};
        for (const char* layer : {"mean", "sparkle", "var"})
            for (const char* c : {"R", "G", "B"}) n.push_back(std::string(layer) + "." + c);
        for (int q = 0; q < kQuantileCount; ++q) {
            char buf[32];
            std::snprintf(buf, sizeof buf, "quantile.%02d", q);
            n.push_back(buf);
        }
        n.push_back("method");
        n.push_back("source");
        return n;
    }();
    return names;
}

void write_lut(const std::string& path, const Lut& lut, const std::atomic<bool>* cancel) {
    const BakeConfig& c = lut.config;
    int width = c.theta_h_res;
    int height = c.levels * c.phi_d_res * c.theta_d_res;
    if (lut.data.size() != lut.texel_count() * channel_names().size())
        throw std::logic_error("write_lut: data size does not match the configuration");

    Imf::Header header(width, height);
    header.compression() = Imf::ZIP_COMPRESSION;
    for (const std::string& name : channel_names()) header.channels().insert(name, Imf::Channel(Imf::FLOAT));
    std::vector<float> footprints, distances, levels;
    std::ostringstream level_text;
    for (int k = 0; k < c.levels; ++k) {
        footprints.push_back(float(level_footprint(c, k)));
        distances.push_back(float(level_distance(c, k)));
        level_text << "level " << k << ": footprint " << format_number(footprints.back())
                   << " mm^2, distance " << format_number(distances.back()) << " m; ";
    }
    for (double q : quantile_levels()) levels.push_back(float(q));
    header.insert("sparkleFormatVersion", Imf::IntAttribute(kLutFormatVersion));
    header.insert("sparkleSoftware", Imf::StringAttribute(lut.software));
    header.insert("sparkleDevices", Imf::StringAttribute(lut.devices));
    header.insert("sparkleSumMethod", Imf::StringAttribute(lut.sum_method));
    header.insert("sparkleThetaHRes", Imf::IntAttribute(c.theta_h_res));
    header.insert("sparkleThetaDRes", Imf::IntAttribute(c.theta_d_res));
    header.insert("sparklePhiDRes", Imf::IntAttribute(c.phi_d_res));
    header.insert("sparkleLevels", Imf::IntAttribute(c.levels));
    header.insert("sparkleAxes", Imf::StringAttribute(kAxes));
    header.insert("sparkleUnits", Imf::StringAttribute(kUnits));
    header.insert("sparkleBaseFootprint", Imf::FloatAttribute(footprints[0]));
    header.insert("sparkleBaseTexel", Imf::FloatAttribute(float(c.base_texel)));
    header.insert("sparklePixelAngleArcmin", Imf::FloatAttribute(float(c.pixel_angle)));
    header.insert("sparkleFootprints", Imf::FloatVectorAttribute(footprints));
    header.insert("sparkleDistances", Imf::FloatVectorAttribute(distances));
    header.insert("sparkleLevelsText", Imf::StringAttribute(level_text.str()));
    header.insert("sparkleQuantileLevels", Imf::FloatVectorAttribute(levels));
    header.insert("sparkleQuantileLevelsText", Imf::StringAttribute(join(levels)));
    header.insert("sparkleConfig", Imf::StringAttribute(to_toml(c)));
    SourceQuadrature source = source_quadrature(c);
    header.insert("sparkleSourceMethod",
                  Imf::StringAttribute(source_method_text(source)));

    Imf::FrameBuffer frame;
    size_t plane = lut.texel_count();
    for (size_t ch = 0; ch < channel_names().size(); ++ch) {
        char* base = (char*)(lut.data.data() + ch * plane);
        frame.insert(channel_names()[ch],
                     Imf::Slice(Imf::FLOAT, base, sizeof(float), sizeof(float) * width));
    }

    // ZIP compression dominates writing large LUTs; OpenEXR compresses blocks on its thread pool.
    static const bool threads_set = [] {
        Imf::setGlobalThreadCount(int(std::max(1u, std::thread::hardware_concurrency())));
        return true;
    }();
    (void)threads_set;

    namespace fs = std::filesystem;
    fs::path target(path);
    fs::path folder = target.has_parent_path() ? target.parent_path() : fs::path(".");
    fs::path temp = folder / ("." + target.filename().string() + ".tmp-" + std::to_string(getpid()));
    try {
        {
            Imf::OutputFile file(temp.string().c_str(), header);
            file.setFrameBuffer(frame);
            // Blocks of 256 rows (16 ZIP blocks for the thread pool): a cancel request is seen
            // within one block.
            for (int y = 0; y < height; y += 256) {
                if (cancel && *cancel) throw LutWriteCancelled();
                file.writePixels(std::min(256, height - y));
            }
        }
        if (cancel && *cancel) throw LutWriteCancelled();
        fs::rename(temp, target);
    } catch (...) {
        std::error_code ignored;
        fs::remove(temp, ignored);
        throw;
    }
}

Lut read_lut(const std::string& path) {
    Imf::InputFile file(path.c_str());
    const Imf::Header& h = file.header();
    int version = attribute<Imf::IntAttribute>(h, "sparkleFormatVersion", path).value();
    if (version != kLutFormatVersion)
        throw std::runtime_error(path + ": LUT format version " + std::to_string(version) +
                                 " is not supported (this build reads version " +
                                 std::to_string(kLutFormatVersion) + ")");
    Lut lut;
    lut.config = config_from_toml(attribute<Imf::StringAttribute>(h, "sparkleConfig", path).value());
    lut.software = attribute<Imf::StringAttribute>(h, "sparkleSoftware", path).value();
    lut.devices = attribute<Imf::StringAttribute>(h, "sparkleDevices", path).value();
    lut.sum_method = attribute<Imf::StringAttribute>(h, "sparkleSumMethod", path).value();
    const BakeConfig& c = lut.config;
    Imath::Box2i window = h.dataWindow();
    int width = window.max.x - window.min.x + 1, height = window.max.y - window.min.y + 1;
    if (width != c.theta_h_res || height != c.levels * c.phi_d_res * c.theta_d_res)
        throw std::runtime_error(path + ": image size does not match its configuration");
    lut.data.assign(lut.texel_count() * channel_names().size(), 0.0f);
    Imf::FrameBuffer frame;
    size_t plane = lut.texel_count();
    for (size_t ch = 0; ch < channel_names().size(); ++ch) {
        const std::string& name = channel_names()[ch];
        const Imf::Channel* channel = h.channels().findChannel(name);
        if (!channel || channel->type != Imf::FLOAT)
            throw std::runtime_error(path + ": channel " + name + " is missing or not FLOAT");
        char* base = (char*)(lut.data.data() + ch * plane) -
                     (window.min.x + size_t(window.min.y) * width) * sizeof(float);
        frame.insert(name, Imf::Slice(Imf::FLOAT, base, sizeof(float), sizeof(float) * width));
    }
    file.setFrameBuffer(frame);
    file.readPixels(window.min.y, window.max.y);
    return lut;
}

}  // namespace sparkle
