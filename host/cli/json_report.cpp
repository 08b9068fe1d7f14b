// SPDX-License-Identifier: Apache-2.0
#include "json_report.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "sparkle/bake_setup.hpp"
#include "sparkle/model.hpp"

namespace sparkle::cli {
namespace {

using nlohmann::json;

json grid_json(const BakeConfig& c) {
    return {{"theta_h", c.theta_h_res},
            {"theta_d", c.theta_d_res},
            {"phi_d", c.phi_d_res},
            {"levels", c.levels},
            {"atlas", {c.theta_h_res, c.levels * c.phi_d_res * c.theta_d_res}}};
}

json levels_json(const BakeConfig& c) {
    json levels = json::array();
    for (int k = 0; k < c.levels; ++k)
        levels.push_back({{"level", k},
                          {"footprint_mm2", level_footprint(c, k)},
                          {"side_mm", std::sqrt(level_footprint(c, k))},
                          {"distance_m", level_distance(c, k)}});
    return levels;
}

// Per level, the share of its texels each law of the sum served (the `method` channel).
json sum_law_shares(const Lut& lut) {
    json shares = json::array();
    size_t per_level = lut.texels_per_level();
    for (int level = 0; level < lut.config.levels; ++level) {
        size_t counts[3] = {0, 0, 0};
        for (size_t t = 0; t < per_level; ++t) {
            int m = int(lut.value(SPK_CH_METHOD, level * per_level + t));
            if (m >= 0 && m < 3) ++counts[m];
        }
        shares.push_back({{"level", level},
                          {"exact_table", double(counts[0]) / per_level},
                          {"cornish_fisher", double(counts[1]) / per_level},
                          {"gaussian", double(counts[2]) / per_level}});
    }
    return shares;
}

}  // namespace

json config_json(const BakeConfig& c) {
    json out = json::object();
    for (const ParamSpec& s : param_specs()) {
        switch (s.type) {
        case ParamType::Real: out[s.key] = c.*s.real_field; break;
        case ParamType::Integer: out[s.key] = c.*s.int_field; break;
        case ParamType::Choice: out[s.key] = c.*s.text_field; break;
        case ParamType::Triplet: {
            const auto& v = c.*s.triplet_field;
            out[s.key] = {v[0], v[1], v[2]};
            break;
        }
        }
    }
    return out;
}

json devices_json(const std::vector<DeviceInfo>& devices) {
    json out = json::array();
    for (const auto& d : devices)
        out.push_back({{"index", d.index},
                       {"name", d.name},
                       {"type", d.type},
                       {"platform", d.platform},
                       {"vendor", d.vendor},
                       {"compute_units", d.compute_units},
                       {"global_memory_bytes", d.global_memory},
                       {"max_allocation_bytes", d.max_allocation},
                       {"fp64", d.fp64},
                       {"version", d.version},
                       {"driver", d.driver}});
    return out;
}

json bake_json(const std::string& output, const Lut& lut, const BakeReport& report, double seconds) {
    const BakeConfig& c = lut.config;
    float n_max = 0, mean_max = 0;
    size_t plane = lut.texel_count();
    for (size_t t = 0; t < plane; ++t) {
        n_max = std::max(n_max, lut.value(SPK_CH_N, t));
        mean_max = std::max(mean_max, lut.value(SPK_CH_MEAN + 1, t));
    }
    json devices = json::array();
    for (const auto& d : report.devices)
        devices.push_back({{"index", d.index},
                           {"name", d.name},
                           {"texel_share", plane ? double(d.texels) / plane : 0.0},
                           {"chunks", d.chunks},
                           {"texels_per_s", d.busy_seconds > 0 ? d.texels / d.busy_seconds : 0.0},
                           {"failed", !d.error.empty()},
                           {"error", d.error}});
    return {{"output", output},
            {"grid", grid_json(c)},
            {"texels", plane},
            {"channels", channel_names()},
            {"levels", levels_json(c)},
            {"peak", {{"mean_green_per_sr", mean_max}, {"max_count", n_max}}},
            {"time_s",
             {{"total", seconds},
              {"setup", report.setup_seconds},
              {"ready", report.build_seconds},
              {"kernels", report.compute_seconds}}},
            {"devices", devices},
            {"warnings", report.warnings},
            {"sum_method", lut.sum_method},
            {"resolution_search", lut.resolution_search.empty() ? json(nullptr) : json(lut.resolution_search)},
            {"configuration", config_json(c)}};
}

json inspect_json(const std::string& path, const Lut& lut) {
    const BakeConfig& c = lut.config;
    SourceQuadrature source = source_quadrature(c);
    size_t disk = 0, per_level = lut.texels_per_level(), plane = lut.texel_count();
    for (size_t t = 0; t < per_level; ++t) disk += lut.value(SPK_CH_SOURCE, t) > 0.5f;
    json channels = json::array();
    for (size_t ch = 0; ch < channel_names().size(); ++ch) {
        float lo = std::numeric_limits<float>::infinity(), hi = -lo;
        for (size_t t = 0; t < plane; ++t) {
            lo = std::min(lo, lut.value(int(ch), t));
            hi = std::max(hi, lut.value(int(ch), t));
        }
        channels.push_back({{"name", channel_names()[ch]}, {"min", lo}, {"max", hi}});
    }
    return {{"file", path},
            {"format", kLutFormatVersion},
            {"software", lut.software},
            {"devices", lut.devices},
            {"grid", grid_json(c)},
            {"axes",
             {{"theta_h_max_deg", axis_domain(c).theta_h_max * 180 / M_PI},
              {"theta_h_warp", theta_h_warp(c)},
              {"theta_d_air_max_deg", axis_domain(c).theta_d_air_max * 180 / M_PI},
              {"domain", {{"light_angle_max", c.scene_light_angle_max}, {"view_angle_max", c.scene_view_angle_max}}}}},
            {"levels", levels_json(c)},
            {"source",
             {{"diameter_deg", c.source_diameter},
              {"method", source_method_text(source)},
              {"disk_integrated_share", per_level ? double(disk) / per_level : 0.0}}},
            {"occlusion", c.occlusion},
            {"sum_method", lut.sum_method},
            {"sum_law_share", sum_law_shares(lut)},
            {"channels", channels},
            {"configuration", config_json(c)}};
}

json export_json(const ExportReport& report) {
    json textures = json::array();
    for (const ExportedTexture& t : report.textures) {
        json errors = json::object();
        for (const HalfError& e : t.errors)
            errors[e.channel] = {{"measure", e.measure},
                                 {"max", std::isfinite(e.max_error) ? json(e.max_error) : json("overflow")}};
        textures.push_back({{"name", t.name},
                            {"file", report.folder + "/" + t.file},
                            {"storage", t.half ? "half" : "float"},
                            {"half_allowed", t.half_allowed},
                            {"half_error", errors}});
    }
    return {{"folder", report.folder},       {"json", report.json_file}, {"files", report.files},
            {"tolerance", report.tolerance}, {"layers", report.layers},  {"layer_size", {report.width, report.height}},
            {"textures", textures}};
}

json check_json(const std::string& path, const LookupCheck& check) {
    json regions = json::array();
    for (const CheckRegion& r : check.regions) {
        json quantities = json::object();
        for (int q = 0; q < kCheckQuantityCount; ++q)
            quantities[check_quantity_name(q)] = {{"median", r.percentiles[q][0]},
                                                  {"p90", r.percentiles[q][1]},
                                                  {"p99", r.percentiles[q][2]},
                                                  {"max", r.percentiles[q][3]}};
        regions.push_back({{"region", r.name}, {"points", r.points}, {"error", quantities}});
    }
    const GridFigure figure = grid_figure(check);
    json p99 = json::object(), max = json::object();
    for (int q = 0; q < kCheckQuantityCount; ++q) {
        p99[check_quantity_name(q)] = figure.p99[q];
        max[check_quantity_name(q)] = figure.max[q];
    }
    return {{"lut", path},
            {"points", check.points.size()},
            {"domain", {{"light_angle_max", check.light_angle_max}, {"view_angle_max", check.view_angle_max}}},
            {"outside_lut_domain", check.outside_domain},
            {"reference_tolerance", check.reference_tolerance},
            {"p99_below_85_deg", {{"points", figure.points}, {"worst", figure.worst}, {"error", p99}}},
            {"max_below_85_deg", {{"points", figure.points}, {"worst", figure.worst_max}, {"error", max}}},
            {"time_s", {{"setup", check.setup_seconds}, {"check", check.check_seconds}}},
            {"regions", regions}};
}

}  // namespace sparkle::cli
