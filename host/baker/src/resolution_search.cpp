// SPDX-License-Identifier: Apache-2.0
#include "sparkle/resolution_search.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "sparkle/config.hpp"

namespace sparkle {

std::string ResolutionSearch::text() const {
    char head[768];
    const GridFigure& f = result.figure;
    char domain[160] = "";
    if (light_angle_max < 90 || view_angle_max < 90)
        std::snprintf(domain, sizeof domain, " in the scene's domain (light up to %g, view up to %g degrees)",
                      light_angle_max, view_angle_max);
    std::snprintf(head, sizeof head,
                  "--interp-tolerance %g: chose %d x %d x %d (theta_h x theta_d x phi_d); 99th percentiles up to "
                  "%g degrees%s over %zu of %d check points (seed 1): N %.3g, mean %.3g, var %.3g, quantiles %.3g; "
                  "%zu grids baked and checked with %d points in %.1f s:",
                  tolerance, result.theta_h_res, result.theta_d_res, result.phi_d_res, kPeakFlankMaxAngle, domain,
                  f.points, kFinalSamples, f.p99[kCheckN], f.p99[kCheckMean], f.p99[kCheckVar], f.p99[kCheckQuantiles],
                  trials.size(), kSearchSamples, seconds);
    std::string out = head;
    if (phi_d_dropped) out.insert(out.find(';'), " (phi_d dropped: one texel along it meets the tolerance here)");
    for (const GridTrial& t : trials) {
        char line[128];
        std::snprintf(line, sizeof line, " %dx%dx%d %.3g%s;", t.theta_h_res, t.theta_d_res, t.phi_d_res, t.figure.worst,
                      t.chosen ? " (on)" : "");
        out += line;
    }
    out.back() = '.';
    return out;
}

bool search_stalled(const std::vector<double>& figures) {
    if (figures.size() < size_t(kSearchStallSteps) + 1) return false;
    for (size_t i = figures.size() - kSearchStallSteps; i < figures.size(); ++i)
        if (!(figures[i] > (1 - kSearchStallGain) * figures[i - 1])) return false;
    return true;
}

namespace {

struct Baked {
    Lut lut;
    BakeReport report;
    GridTrial trial;
};

Baked bake_grid(const BakeConfig& base, const std::array<int, 3>& res, const BakeOptions& options, int samples) {
    Baked b;
    BakeConfig c = base;
    c.interp_tolerance = 0;
    c.theta_h_res = res[0];
    c.theta_d_res = res[1];
    c.phi_d_res = res[2];
    b.lut = bake_given_grid(c, options, &b.report);
    b.trial.theta_h_res = res[0];
    b.trial.theta_d_res = res[1];
    b.trial.phi_d_res = res[2];
    b.trial.figure = grid_figure(check_lookup(b.lut, size_t(samples), 1));
    return b;
}

}  // namespace

Lut bake_to_interp_tolerance(const BakeConfig& given, const BakeOptions& options, BakeReport* report,
                             ResolutionSearch* search_out, const std::array<int, 3>& max_res) {
    const std::vector<std::string> problems = validate(given);
    if (!problems.empty()) throw InvalidConfigError(problems);
    if (!(given.interp_tolerance > 0)) throw std::invalid_argument("bake_to_interp_tolerance: no tolerance");
    const BakeConfig config = scene_bake_config(given);
    const auto t0 = std::chrono::steady_clock::now();
    ResolutionSearch search;
    search.tolerance = config.interp_tolerance;
    search.light_angle_max = config.scene_light_angle_max;
    search.view_angle_max = config.scene_view_angle_max;
    const double goal = 0.9 * config.interp_tolerance;
    std::array<int, 3> res = kSearchStartRes;
    Baked current = bake_grid(config, res, options, kSearchSamples);
    search.trials.push_back(current.trial);
    std::vector<double> path{current.trial.figure.worst};
    while (current.trial.figure.worst > goal) {
        if (search_stalled(path)) {
            char text[480];
            std::snprintf(text, sizeof text,
                          "--interp-tolerance = %g is not met: the lookups' 99th percentile stopped falling with "
                          "resolution at %.3g (%d x %d x %d; each of the last %d steps took less than %g %% off): "
                          "allow a larger tolerance",
                          config.interp_tolerance, current.trial.figure.worst, res[0], res[1], res[2],
                          kSearchStallSteps, 100 * kSearchStallGain);
            throw BakeError(text);
        }
        // Each axis 1.5 times finer (at least one texel more), within the search's largest grid.
        Baked best;
        bool any = false;
        for (int axis = 0; axis < 3; ++axis) {
            std::array<int, 3> finer = res;
            finer[axis] = std::min(max_res[axis], std::max(res[axis] + 1, int(std::ceil(1.5 * res[axis]))));
            if (finer[axis] == res[axis]) continue;
            Baked trial = bake_grid(config, finer, options, kSearchSamples);
            search.trials.push_back(trial.trial);
            if (!any || trial.trial.figure.worst < best.trial.figure.worst) best = std::move(trial), any = true;
        }
        if (!any) {
            char text[400];
            std::snprintf(text, sizeof text,
                          "--interp-tolerance = %g is not met by grids up to %d x %d x %d (their lookups' 99th "
                          "percentile reached %.3g): allow a larger tolerance",
                          config.interp_tolerance, max_res[0], max_res[1], max_res[2], current.trial.figure.worst);
            throw BakeError(text);
        }
        for (GridTrial& t : search.trials)
            if (t.theta_h_res == res[0] && t.theta_d_res == res[1] && t.phi_d_res == res[2]) t.chosen = true;
        res = {best.trial.theta_h_res, best.trial.theta_d_res, best.trial.phi_d_res};
        current = std::move(best);
        path.push_back(current.trial.figure.worst);
    }
    // φ_d dropped where the scene does not need it (the grid it is tried from marked as gone on from).
    if (res[2] > 1) {
        for (GridTrial& t : search.trials)
            if (t.theta_h_res == res[0] && t.theta_d_res == res[1] && t.phi_d_res == res[2]) t.chosen = true;
        Baked flat = bake_grid(config, {res[0], res[1], 1}, options, kSearchSamples);
        search.trials.push_back(flat.trial);
        if (flat.trial.figure.worst <= goal) {
            res[2] = 1;
            current = std::move(flat);
            search.phi_d_dropped = true;
        }
    }
    for (GridTrial& t : search.trials)
        if (t.theta_h_res == res[0] && t.theta_d_res == res[1] && t.phi_d_res == res[2]) t.chosen = true;
    search.result = current.trial;
    search.result.chosen = true;
    search.result.figure = grid_figure(check_lookup(current.lut, kFinalSamples, 1));
    search.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    current.lut.resolution_search = search.text();
    if (report) *report = current.report;
    if (search_out) *search_out = search;
    return std::move(current.lut);
}

}  // namespace sparkle
